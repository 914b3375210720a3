"""planner.detection_range_m (issue 14): an intruder is known to the planner only while it is within range of the
UAV; the true tracks are logged whatever the range. Case 3 ships with a 600 m range so that the intruder is met
mid-flight, as in the paper (Sec. 5.2.1, Fig. 12)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavcosim import load_scenario, replace, simulate
from uavcosim.planner.intruders import IntruderTracker
from uavcosim.planner.protocol import make_planner
from uavcosim.resources import scenario_path


class SpyPlanner:
    """The scenario's planner, recording how many intruders each replan is told of."""

    def __init__(self, sc):
        self.inner = make_planner(sc.planner.model.value, sc)
        self.seen: list[tuple[float, int]] = []

    def plan(self, sensed, world):
        self.seen.append((sensed.t_s, len(world.intruder_pos_m)))
        assert world.intruder_turn_rps is None or len(world.intruder_turn_rps) == len(world.intruder_pos_m)
        return self.inner.plan(sensed, world)

    def review(self, plan, reference, start, world, build):
        return self.inner.review(plan, reference, start, world, build)


def _head_on(range_m):
    """Open field, head-on intruder 1500 m ahead closing at 60 m/s, noise off (positions exact)."""
    sc = load_scenario(scenario_path("case1_static"))
    return replace(sc, forbidden=(), **{"noise.enabled": False, "planner.detection_range_m": range_m,
                                        "planner.model": "paper", "duration_s": 30.0}), 1500.0


def test_the_planner_learns_of_an_intruder_when_it_comes_within_range():
    from uavcosim.scenario import IntruderSpec
    sc, d0 = _head_on(900.0)
    (x0, y0) = sc.uav.position_m
    sc = replace(sc, intruders=(IntruderSpec(position_m=(x0 + d0, y0), velocity_mps=(-30.0, 0.0)),))
    spy = SpyPlanner(sc)
    r = simulate(sc, plant="simplified", planner=spy, progress=False)
    first = next(t for t, n in spy.seen if n == 1)
    # closing at 60 m/s (both fly 30 m/s straight until the intruder is known): 1500 - 60 t = 900 at t = 10 s;
    # the loop replans on a new conflict at the 10 Hz conflict check, so it is known within 0.1 s.
    assert 10.0 - 1e-9 <= first <= 10.0 + 0.1 + 1e-9, spy.seen[:15]
    assert all(n == 0 for t, n in spy.seen if t < first)
    d = np.hypot(r["intruder0_x_m"] - r["x_m"], r["intruder0_y_m"] - r["y_m"])
    assert d[0] == pytest.approx(d0)          # the true track is logged before it is known
    assert r.summary.min_intruder_separation_m >= sc.planner.safety_distance_m


def test_an_unlimited_range_knows_every_intruder_from_the_start():
    from uavcosim.scenario import IntruderSpec
    sc, d0 = _head_on(None)
    (x0, y0) = sc.uav.position_m
    sc = replace(sc, intruders=(IntruderSpec(position_m=(x0 + d0, y0), velocity_mps=(-30.0, 0.0)),),
                 duration_s=3.0)
    spy = SpyPlanner(sc)
    simulate(sc, plant="simplified", planner=spy, progress=False)
    assert spy.seen and all(n == 1 for _, n in spy.seen)


def test_case3_flies_as_if_there_were_no_intruder_until_it_is_detected():
    """Case 3 (600 m): up to the detection (the UAV and intruder 600 m apart, t = 20 s) the run is the run without
    the intruder, sample for sample; afterwards the UAV turns away and keeps its separation."""
    sc = load_scenario(scenario_path("case3_cluttered"))
    rng = sc.planner.detection_range_m
    assert rng == 600.0
    with_intr = simulate(sc, plant="simplified", progress=False)
    without = simulate(replace(sc, intruders=()), plant="simplified", progress=False)
    d = np.hypot(with_intr["intruder0_x_m"] - with_intr["x_m"], with_intr["intruder0_y_m"] - with_intr["y_m"])
    k_det = int(np.argmax(d <= rng + 1.0))     # measured position noise is ~1 m
    t_det = with_intr["t_s"][k_det]
    assert 18.0 < t_det < 22.0                  # after the first column of blocks (x = 450-570 m)
    assert with_intr["x_m"][k_det] > 570.0
    k_before = k_det - 10                       # a margin of 0.2 s for the measured position's noise
    for ch in ("x_m", "y_m", "roll_deg", "aileron_deg"):
        np.testing.assert_array_equal(with_intr[ch][:k_before], without[ch][:k_before], err_msg=ch)
    after = slice(k_det, k_det + 500)
    assert np.max(np.abs(with_intr["y_m"][after] - without["y_m"][after])) > 30.0   # it turned away
    assert with_intr.summary.min_intruder_separation_m >= sc.planner.safety_distance_m
    assert with_intr.summary.collision_free and with_intr.success


def test_an_intruder_out_of_range_restarts_its_turn_rate_window():
    tr = IntruderTracker(1)
    pos = np.zeros((1, 2))
    w = math.radians(5.0)
    for i in range(50):
        t = 0.1 * i
        tr.observe(t, pos, np.array([[30.0 * math.cos(w * t), 30.0 * math.sin(w * t)]]))
    assert tr.turn_rates_rps()[0] == pytest.approx(w, rel=1e-3)
    tr.observe(5.0, pos, np.array([[30.0, 0.0]]), seen=np.array([False]))
    assert tr.turn_rates_rps()[0] == 0.0        # nothing known of it now
    for i in range(51, 80):
        t = 0.1 * i
        tr.observe(t, pos, np.array([[30.0 * math.cos(w * t), 30.0 * math.sin(w * t)]]), seen=np.array([True]))
    assert tr.turn_rates_rps()[0] == pytest.approx(w, rel=1e-3)   # estimated again from the new samples only
    assert tr.window_start_s[0] == pytest.approx(5.1)


def test_detection_range_is_validated():
    from uavcosim.scenario import ScenarioError
    sc = load_scenario(scenario_path("case1_static"))
    for bad in (0.0, -5.0, math.inf, 2e6):
        with pytest.raises(ScenarioError, match="detection_range_m"):
            replace(sc, **{"planner.detection_range_m": bad})
