"""Acceptance on JSBSim (the default plant): every scenario reached, collision-free, within the holds' bounds."""

from __future__ import annotations

import numpy as np
import pytest

from tests.closed_loop import assert_closed_loop_bounds, detection_times_s, expected_verdict, plan_timing_errors_m
from tests.conftest import SCENARIOS
from tests.test_sim_simplified import assert_invariants
from uavcosim import load_scenario, replace, simulate

ALTITUDE_BOUND_M = 10.0
SPEED_BOUND_MPS = 2.0
TRACKING_BOUND_DEG = 3.0   # the paper's +-3 deg


@pytest.fixture(scope="module")
def runs():
    return {p.stem: simulate(load_scenario(p), plant="jsbsim", progress=False) for p in SCENARIOS}


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_scenario_flies_on_jsbsim(runs, path):
    r = runs[path.stem]
    s = r.summary
    assert s.plant == "jsbsim" and s.aircraft == "aerosonde"
    assert_invariants(r)
    assert s.outcome == "reached_target", (s.outcome, s.reason)
    assert s.collision_free, (s.min_forbidden_clearance_m, s.min_intruder_separation_m)
    clear, sep, free = expected_verdict(r.scenario, r["t_s"], r["x_m"], r["y_m"])
    assert free, (clear, sep)
    assert s.max_abs_roll_deg <= r.scenario.controller.max_roll_deg
    assert np.max(np.abs(r["altitude_m"] - r.scenario.uav.altitude_m)) <= ALTITUDE_BOUND_M
    assert np.max(np.abs(r["speed_mps"] - r.scenario.uav.speed_mps)) <= SPEED_BOUND_MPS
    assert s.max_abs_roll_error_deg <= TRACKING_BOUND_DEG
    assert s.max_abs_yaw_error_deg <= TRACKING_BOUND_DEG


@pytest.mark.parametrize("name", ["case1_static", "case2_tracking", "case3_cluttered"])
def test_every_plan_of_cases_1_to_3_is_flown_on_its_clock_on_jsbsim(runs, name):
    """As on the simplified plant (``test_sim_simplified``): within one cell of every plan over its first 20 s
    (measured at most 4.7, 3.4 and 5.9 m)."""
    r = runs[name]
    err = plan_timing_errors_m(r, surprises_s=detection_times_s(r))
    assert len(err) >= 0.9 * r.summary.replans, (len(err), r.summary.replans)
    assert err.max() <= r.scenario.grid.cell_m, err.max()


def test_local_minimum_without_backtracking_fails_on_jsbsim():
    sc = replace(load_scenario("uavcosim/scenarios/local_minimum.toml"),
                 **{"planner.backtracking": False, "planner.model": "paper"})   # Fig. 13, the paper model
    r = simulate(sc, plant="jsbsim", progress=False)
    assert_invariants(r)
    # as on the simplified plant: carried into the U, circling in it until the time runs out (measured: -30 m)
    assert not r.success
    assert r.summary.outcome == "timeout" and not r.summary.collision_free
    clear, _, free = expected_verdict(sc, r["t_s"], r["x_m"], r["y_m"])
    assert not free and clear < -10.0 and r.summary.min_forbidden_clearance_m == pytest.approx(clear, abs=1e-6)


def test_c172x_flies_case1_by_name():
    sc = load_scenario("uavcosim/scenarios/case1_static.toml")
    sc = replace(sc, duration_s=30.0, **{"uav.aircraft": "c172x"})
    r = simulate(sc, plant="jsbsim", progress=False)
    assert r.summary.aircraft == "c172x"
    # The Cessna at the scenario's 30 m/s is a few m/s above its stall speed: in the plan's S-reversal at t = 17 s
    # its aileron (25 deg) and rudder (30 deg) saturate together and the roll lags its reference by 3.5 deg
    # (Eq. 48 does not hold while saturated, docs/design-notes.md). The Aerosonde keeps the paper's 3 deg.
    assert_closed_loop_bounds(r, bound_deg=4.0)
    assert r.summary.outcome in ("timeout", "reached_target")   # 30 s is not enough to arrive; it must fly
    assert np.max(np.abs(r["altitude_m"] - sc.uav.altitude_m)) <= ALTITUDE_BOUND_M


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
def test_outcome_is_robust_to_the_noise_seed(path, plant):
    """Three other noise seeds: the same outcome (reached, collision-free by the recomputed verdict, tracked within
    3 deg). The broad check is ``tools/reproduce.py --seeds 20`` (docs/reproduction.md); three seeds keep the
    suite's time (five took 50 runs, about a quarter of it)."""
    sc = load_scenario(path)
    for seed in (101, 303, 505):
        r = simulate(replace(sc, seed=seed), plant=plant, progress=False)
        assert r.success, (seed, r.summary.outcome, r.summary.reason, r.summary.min_forbidden_clearance_m)
        clear, sep, free = expected_verdict(r.scenario, r["t_s"], r["x_m"], r["y_m"])
        assert free, (seed, clear, sep)
        assert_invariants(r)   # roll and yaw within 3 deg (measured <= 0.6), deflections within limits
