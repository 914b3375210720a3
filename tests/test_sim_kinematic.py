"""The kinematic planner in the closed loop: what the paper model could not fly, flown (issue: flyable plans)."""

from __future__ import annotations

import numpy as np
import pytest
from closed_loop import assert_closed_loop_bounds as assert_invariants
from closed_loop import expected_verdict

from uavcosim import load_scenario, simulate
from uavcosim.scenario import parse_scenario

TURN_CIRCLE = {"duration_s": 60.0, "grid": {"size": [40, 30]},
               "uav": {"position_m": [300.0, 300.0], "heading_deg": 0.0},
               "target": {"position_m": [400.0, 450.0]}}
"""A target beside the vehicle, inside its 197 m turn circle (docs/reproduction.md: the paper model orbits it)."""


@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
def test_a_target_inside_the_turn_circle_is_captured(plant):
    r = simulate(parse_scenario(TURN_CIRCLE, "turn_circle"), plant=plant, progress=False)
    assert_invariants(r)
    # measured 43.6 s (simplified) and 43.7 s (JSBSim): the plan flies out and back in on R >= R_min
    assert r.summary.outcome == "reached_target" and r.summary.time_to_target_s <= 60.0, r.summary.reason
    paper = simulate(parse_scenario({**TURN_CIRCLE, "planner": {"model": "paper"}}, "turn_circle"), plant=plant,
                     progress=False)
    assert paper.summary.outcome == "timeout"   # the contrast: the 8-move grid plan orbits the target


@pytest.mark.parametrize("value_dtype", ["float32", "float64"])
@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
def test_the_turning_intruder_is_avoided_without_dithering(plant, value_dtype):
    """uavcosim/scenarios/turning_intruder.toml: the intruder turns toward the UAV 14 s before the encounter. Separation
    recomputed from the true tracks >= the safety distance, and at most two sign reversals of the roll reference
    while the intruder is in conflict (measured: 156.4 m and 0 on the simplified plant, 156.2 m and 0 on JSBSim;
    the paper model, 69 m), with the solver's values in either precision (``planner.value_dtype``)."""
    sc = load_scenario("uavcosim/scenarios/turning_intruder.toml", {"planner.value_dtype": value_dtype})
    assert sc.planner.value_dtype.value == value_dtype
    r = simulate(sc, plant=plant, progress=False)
    assert_invariants(r)
    clear, sep, free = expected_verdict(sc, r["t_s"], r["x_m"], r["y_m"])
    assert free and sep >= sc.planner.safety_distance_m, (clear, sep)
    assert r.summary.roll_reversals_in_conflict <= 2
    assert r.summary.outcome == "reached_target"


FALLBACK = {"duration_s": 40.0, "seed": 3, "grid": {"size": [40, 30]},
            "uav": {"position_m": [150.0, 450.0], "heading_deg": 0.0},
            "target": {"position_m": [1100.0, 450.0]},
            "intruders": [{"position_m": [400.0, 455.0], "velocity_mps": [-30.0, 0.0]}]}
"""A head-on intruder 250 m ahead, closing at 60 m/s: for the first seconds no path avoids every occupied cell
(4 s to the encounter; a turn at the roll limit moves the aircraft about 30 m sideways in that time)."""


def test_with_no_free_path_the_least_risk_fallback_turns_away():
    lr = simulate(parse_scenario(FALLBACK, "fallback"), plant="simplified", progress=False)
    assert lr.summary.planner_failures >= 1 and lr.summary.fallback_s > 0.0
    # it turns away from the intruder's line (y = 455 m, the vehicle starts at 450 m): south, within 5 s
    assert lr["y_m"][int(5.0 * 50)] < 430.0
    # and gets about what the turn rate allows (measured 28.9 m; flying on, a stale reference, gives 5 m)
    _, sep_lr, _ = expected_verdict(lr.scenario, lr["t_s"], lr["x_m"], lr["y_m"])
    assert sep_lr > 25.0, sep_lr


@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
def test_off_the_grid_the_fallback_is_not_overridden_by_a_way_back_into_the_intruder(monkeypatch, plant):
    """Turning encounter k = 22 (seed 1): the intruder turns 51 deg toward the UAV 8 s before a 6.5 m closest
    approach; no path is free for 20 s and the fallback leaves the grid. The way back onto the grid, which knows no
    intruder, then overrode the fallback and turned the UAV into the intruder (5.3 m, an NMAC). Scored as flown, the
    way back now gives way to the fallback when it would lose separation.

    With the turn seen sooner (the loop's 0.5 s tracker span and its replan on a detected turn) JSBSim no longer
    needs the fallback here (1 s of it, no longer off the grid), so the case is flown as it was found: the tracker on
    its 1 s span and no turn-triggered replans. With today's settings it keeps the safety distance too. Since the
    fallback flies from the measured roll (session 13) the case no longer leaves the grid (72.9 m / 70.2 m, 17-18 s on
    the fallback): the off-grid decision itself is held by
    ``tests/test_fallback.py::test_off_the_grid_the_way_back_gives_way_to_the_fallback_only_when_it_would_lose_separation``.
    With the roll-out fan (session 17) the fallback flies 17 s on the simplified plant and 9 s on JSBSim (75.5 m and
    94.7 m)."""
    import math

    import uavcosim.sim
    from uavcosim.encounters import EncounterParams, generate

    sc = parse_scenario(generate(EncounterParams(turns=True), 1, 22).document, "encounter k=22")
    now = simulate(sc, plant=plant, progress=False).summary
    assert now.outcome == "reached_target" and now.min_intruder_separation_m > 50.0, now.min_intruder_separation_m
    monkeypatch.setattr(uavcosim.sim, "TRACKER_MIN_SPAN_S", 1.0)
    monkeypatch.setattr(uavcosim.sim, "MIN_TURN_RATE_RPS", math.inf)
    s = simulate(sc, plant=plant, progress=False).summary
    assert s.outcome == "reached_target"
    assert s.fallback_s > 5.0                                    # the case is the fallback's
    assert s.min_intruder_separation_m > 50.0, s.min_intruder_separation_m   # measured 63 m


def test_kinematic_plans_are_recorded_with_their_true_times():
    """Each plan the loop flies carries its dense curve and the true time at every point: consecutive points are
    V dt apart (the plan's clock is the aircraft's), and the first plan starts at the run's start."""
    sc = load_scenario("uavcosim/scenarios/case1_static.toml")
    r = simulate(sc, plant="simplified", progress=False)
    timed = [p for p in r.plans if p.timed]
    assert len(timed) >= 0.9 * len(r.plans)
    for p in timed[:10]:
        pts, ts = p.plan_points_m, p.plan_times_s
        # (the last two segments join the curve to the target point and run on through it: chords, not arcs)
        step = np.hypot(*np.diff(pts, axis=0).T)[:-2]
        dt = np.diff(ts)[:-2]
        ok = dt > 1e-9
        assert np.allclose(step[ok] / dt[ok], sc.uav.speed_mps, rtol=0.02)
    assert timed[0].plan_times_s[0] == pytest.approx(0.0)


def test_the_flown_check_flies_no_fallback_that_comes_nearer_to_another_hypothesis(monkeypatch):
    """Turning encounter seed 3, k = 36, on JSBSim: the intruder turns at 9.7 deg/s toward the UAV 7 s before a
    24 m closest approach. At 21.6 s the plan's reference, flown from a 22.5 deg bank, came within 23 m of one of
    the intruder's hypotheses (its plan, on its own clock, kept 131 m); the least-risk manoeuvre scored 12 m better
    against its own nearest hypothesis, but came nearer to another one, the one the intruder flew. The flown check
    flies the plan (74.4 m); flying the manoeuvre lost separation (45.8 m)."""
    import uavcosim.planner.lattice_replanner as LR
    from uavcosim.encounters import EncounterParams, generate

    sc = parse_scenario(generate(EncounterParams(turns=True), 3, 36).document, "encounter seed 3 k=36")
    assert simulate(sc, plant="jsbsim", progress=False).summary.min_intruder_separation_m >= 50.0
    monkeypatch.setattr(LR.LatticeReplanner, "_dominates", lambda *a: True)
    assert simulate(sc, plant="jsbsim", progress=False).summary.min_intruder_separation_m < 50.0
