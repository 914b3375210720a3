"""A kinematic plan that passes near its target before it reaches it, or loops, is searched into the capture disc.

The lattice cannot always steer into the target's cell on a pass (45-degree turns on R_min from cell centres,
one-cell sidesteps). ``tests/data/near_pass_40mps.toml`` (a generated encounter at 40 m/s on 40 m cells, R_min
350 m) passed its target 68 m off, inside the turn circle, after avoiding its intruder; every plan then reached the
target's cell only on a second lap, 63 s later, and the run timed out. ``NEAR_PASS_RADII``
(:func:`uavcosim.planner.lattice_replanner.first_near_pass`) sends such a plan to the path search while the pass is
still ahead, and the searched path is kept in flight unless a plan is shorter.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import uavcosim.planner.lattice_replanner as lattice
from uavcosim.campaign.model import encounter_scenarios
from uavcosim.campaign.spec import load_campaign
from uavcosim.planner.lattice_replanner import first_near_pass
from uavcosim.resources import SHIPPED_SCENARIO_DIR
from uavcosim.scenario import load_scenario
from uavcosim.sim import simulate

NEAR_PASS = Path(__file__).parent / "data" / "near_pass_40mps.toml"
STANDARD = SHIPPED_SCENARIO_DIR / "campaigns" / "campaign_standard.toml"


def _line(y_m: float, x0_m: float, x1_m: float, n: int = 201) -> np.ndarray:
    return np.column_stack([np.linspace(x0_m, x1_m, n), np.full(n, y_m)])


def test_the_first_of_two_passes_is_found_when_the_second_is_nearer():
    # past the target at 60 m, out to x = 400, back through it: the first pass's closest point is at x = 0
    out, back = _line(60.0, -200.0, 400.0), _line(0.0, 400.0, -200.0)
    pts = np.vstack([out, back])
    times = np.arange(len(pts)) * 0.1
    t = first_near_pass(pts, times, np.zeros(2), np.zeros(2), 0.0, near_m=100.0, capture_m=25.0)
    assert t == pytest.approx(times[int(np.argmin(np.abs(out[:, 0])))])


@pytest.mark.parametrize("pass_y_m, near_m, capture_m", [
    (60.0, 50.0, 25.0),    # the pass is farther than the pass radius
    (20.0, 100.0, 25.0),   # the pass already captures
])
def test_no_pass_is_reported_outside_the_radius_or_inside_the_capture_disc(pass_y_m, near_m, capture_m):
    pts = np.vstack([_line(pass_y_m, -200.0, 400.0), _line(0.0, 400.0, -200.0)])
    times = np.arange(len(pts)) * 0.1
    assert first_near_pass(pts, times, np.zeros(2), np.zeros(2), 0.0, near_m, capture_m) is None


def test_a_single_pass_that_is_the_closest_is_not_a_near_pass():
    pts = _line(60.0, -200.0, 200.0)
    times = np.arange(len(pts)) * 0.1
    assert first_near_pass(pts, times, np.zeros(2), np.zeros(2), 0.0, near_m=100.0, capture_m=25.0) is None


def test_a_moving_target_is_met_where_it_will_be():
    # the vehicle waits at (100, 0) while the target runs from (0, 0) along +x at 10 m/s, passes under it and then
    # along y = 0; a second lap brings the vehicle nearer later: the pass is where the target is, at t = 10 s
    t_s = np.linspace(0.0, 40.0, 401)
    pts = np.column_stack([np.full_like(t_s, 100.0), np.where(t_s < 20.0, 40.0, 0.0)])
    pts[t_s >= 20.0, 0] = 10.0 * t_s[t_s >= 20.0]
    t = first_near_pass(pts, t_s, np.zeros(2), np.array([10.0, 0.0]), 0.0, near_m=50.0, capture_m=25.0)
    assert t == pytest.approx(10.0, abs=0.11)


def _fly(plant: str):
    return simulate(load_scenario(NEAR_PASS), plant=plant, progress=False).summary


@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
def test_a_target_passed_inside_the_turn_circle_is_captured_on_the_first_pass(plant):
    s = _fly(plant)
    assert s.outcome == "reached_target", s.reason
    # the first pass is at about 64 s; the second lap would arrive after 120 s
    assert s.time_to_target_s < 70.0, s.time_to_target_s
    assert s.min_intruder_separation_m >= 50.0


def test_without_the_near_pass_search_the_target_waits_for_a_second_lap(monkeypatch):
    monkeypatch.setattr(lattice, "NEAR_PASS_RADII", 0.0)
    s = _fly("simplified")
    assert s.outcome != "reached_target" or s.time_to_target_s > 100.0, (s.outcome, s.time_to_target_s)


def test_a_searched_near_pass_path_in_flight_is_kept_against_a_longer_plan(monkeypatch):
    """Marked as an ordinary searched path (kept only against a plan twice its length), the path searched for the
    near pass gives way to the next plan, whose end is again only the target's cell, and the target is missed."""
    real = lattice._as_searched
    monkeypatch.setattr(lattice, "_as_searched", lambda res, *a, near_pass=False: real(res, *a, near_pass=False))
    s = _fly("simplified")
    assert s.outcome != "reached_target" or s.time_to_target_s > 100.0, (s.outcome, s.time_to_target_s)


def test_a_loop_of_three_times_the_distance_gives_way_to_the_search(monkeypatch):
    """Standard campaign encounter 6: after avoiding an intruder 250 m away, the plan became a 4.3 km loop to the
    grid's edge and back, 3.4 times the distance to the target, under the old loop threshold of 3x (plus a turn
    circle); the vehicle flew it and timed out at 153 s. With the threshold at 2x the searched path, under half as
    long, is flown; back at 3x the timeout returns."""
    c = load_campaign(STANDARD)
    on, _, _ = encounter_scenarios(c, 6)
    s = simulate(on, plant="simplified", progress=False).summary
    assert s.outcome == "reached_target" and s.time_to_target_s < 80.0, (s.outcome, s.time_to_target_s)
    assert s.min_intruder_separation_m >= 50.0
    monkeypatch.setattr(lattice, "LOOP_LENGTH_FACTOR", 3.0)
    assert simulate(on, plant="simplified", progress=False).summary.outcome == "timeout"


def test_a_loop_a_turn_circle_longer_than_the_searched_path_gives_way_to_it(monkeypatch):
    """Standard campaign encounter 254: its intruder turned across the UAV's path and rolled out; every plan after
    that reached the target by a 4 km loop, and the searched path was 0.51-0.55 of its length, just over the half
    that alone let it replace a loop. The run timed out at 159 s. A searched path a turn circle (2 pi R_min, 1.24 km
    here) shorter replaces the loop too: the target is captured after about 115 s; with that rule off, the timeout
    returns."""
    c = load_campaign(STANDARD)
    on, _, _ = encounter_scenarios(c, 254)
    s = simulate(on, plant="simplified", progress=False).summary
    assert s.outcome == "reached_target" and s.time_to_target_s < 130.0, (s.outcome, s.time_to_target_s)
    assert s.min_intruder_separation_m >= 50.0
    monkeypatch.setattr(lattice, "LOOP_SHORTER_BY_TURNS", 1e9)   # the half alone
    assert simulate(on, plant="simplified", progress=False).summary.outcome == "timeout"


def _polyline_distance_m(w: np.ndarray, p: np.ndarray) -> float:
    a, d = w[:-1], np.diff(w, axis=0)
    u = np.clip(((p - a) * d).sum(axis=1) / np.maximum((d**2).sum(axis=1), 1e-12), 0.0, 1.0)
    return float(np.min(np.hypot(*(a + u[:, None] * d - p).T)))


def test_a_plan_ended_by_a_chord_to_the_target_keeps_the_target_point(monkeypatch):
    """A reaching plan whose curve misses the capture disc's inner half, when the terminal search does not act, ends
    with a chord to the target and 60 m on (``Planner._plan_kinematic``). The plan's waypoints are its dense curve
    thinned to every fifth point; the thinning dropped the chord's target point four times in five, and the
    polyline then cut from the curve to the chord's end, passing the target as far off as the curve did (standard
    campaign encounter 1685: a plan 26.7 m off, flown 36.9 m off, a 30 m capture radius missed, a timeout). Targets
    at 16 offsets from their cell's centre, straight ahead of case 1's start; the terminal search switched off."""
    import dataclasses
    import math

    import uavcosim.planner.api as api
    from uavcosim.resources import scenario_path
    from uavcosim.scenario import replace

    monkeypatch.setattr(api, "TERMINAL_SEARCH_WITHIN_S", -1.0)
    sc = load_scenario(scenario_path("case1_static"))
    chords = 0
    for dx in (-13.0, -9.0, 9.0, 13.0):
        for dy in (-13.0, -6.0, 6.0, 13.0):
            tgt = np.array([2055.0 + dx, 315.0 + dy])   # cell (68, 10) of 30 m cells, off its centre
            s2 = replace(sc, target=dataclasses.replace(sc.target, position_m=tuple(tgt)))
            r = api.Planner(s2).plan(0.0, np.array(s2.uav.position_m), math.radians(s2.uav.heading_deg),
                                     np.zeros((0, 2)), np.zeros((0, 2)), tgt, np.zeros(2))
            assert r.reached_target
            w = r.waypoints_m
            if abs(math.hypot(*(w[-1] - tgt)) - 60.0) < 1e-9:   # the chord's end: 60 m on from the target
                chords += 1
                assert _polyline_distance_m(w, tgt) < 1e-6, (dx, dy, _polyline_distance_m(w, tgt))
            else:   # the curve kept: it passes within half the capture radius
                assert _polyline_distance_m(w, tgt) <= api.TERMINAL_CAPTURE_FRACTION * s2.target.capture_radius_m
    assert chords >= 4, chords


def test_standard_encounter_1685_is_captured_on_its_first_pass():
    """The encounter of the chord's dropped target point: it timed out at 146 s after missing its target by 6.9 m
    at 109 s and starting a lap; with the point kept it is captured at about 109 s."""
    on, _, _ = encounter_scenarios(load_campaign(STANDARD), 1685)
    s = simulate(on, plant="simplified", progress=False).summary
    assert s.outcome == "reached_target" and s.time_to_target_s < 115.0, (s.outcome, s.time_to_target_s)
    assert s.min_intruder_separation_m >= 50.0
