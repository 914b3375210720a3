"""Closed loop on the simplified plant: every scenario flies, outputs as docs/architecture.md fixes them."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from tests.closed_loop import (
    assert_closed_loop_bounds,
    detection_times_s,
    expected_verdict,
    intruder_xy,
    plan_timing_errors_m,
    tracking_errors_deg,
    tracks_within,
)
from tests.conftest import SCENARIOS
from uavcosim import load_scenario, replace, simulate
from uavcosim.planner.backtrack import PlanStatus

SUMMARY_KEYS = {"scenario", "plant", "aircraft", "seed", "outcome", "reason", "collision_free",
                "min_intruder_separation_m", "min_forbidden_clearance_m", "time_to_target_s", "max_abs_roll_deg",
                "max_abs_aileron_deg", "max_abs_rudder_deg", "max_abs_roll_error_deg", "max_abs_yaw_error_deg",
                "replans", "mean_replan_ms", "max_replan_ms", "sim_time_s", "wall_time_s", "realtime_factor"}
CSV_KEYS = {"t_s", "x_m", "y_m", "altitude_m", "speed_mps", "roll_deg", "roll_ref_deg", "yaw_deg", "yaw_ref_deg",
            "aileron_deg", "rudder_deg", "target_x_m", "target_y_m"}


def assert_invariants(result):
    """Checked on every closed-loop acceptance run: finite channels, deflections within the Eq. 6 limits, roll
    and yaw tracked within the paper's 3 deg (recomputed from the channels: ``tests/closed_loop.py``)."""
    assert_closed_loop_bounds(result)


@pytest.fixture(scope="module")
def runs():
    return {p.stem: simulate(load_scenario(p), plant="simplified", progress=False) for p in SCENARIOS}


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_scenario_flies_on_the_simplified_plant(runs, path):
    r = runs[path.stem]
    s = r.summary
    assert_invariants(r)
    assert s.outcome == "reached_target", (s.outcome, s.reason)
    assert s.collision_free, (s.min_forbidden_clearance_m, s.min_intruder_separation_m)
    clear, sep, free = expected_verdict(r.scenario, r["t_s"], r["x_m"], r["y_m"])
    assert free, (clear, sep)
    assert s.max_abs_roll_deg <= r.scenario.controller.max_roll_deg
    assert s.time_to_target_s is not None and s.time_to_target_s <= r.scenario.duration_s
    # the run really ended at the target
    d = math.hypot(r["x_m"][-1] - r["target_x_m"][-1], r["y_m"][-1] - r["target_y_m"][-1])
    assert d <= r.scenario.target.capture_radius_m


@pytest.mark.parametrize("name", ["case1_static", "case2_tracking", "case3_cluttered"])
def test_every_plan_of_cases_1_to_3_is_flown_on_its_clock(runs, name):
    """The kinematic plan's layers are the aircraft's clock: for every replan, over the plan's first 20 s, the flown
    position at each layer time is within one cell of the plan (measured at most 3.7, 2.8 and 2.5 m; the plans
    started at the cell centre and followed by the look-ahead law were up to 62, 49 and 53 m off)."""
    r = runs[name]
    err = plan_timing_errors_m(r, surprises_s=detection_times_s(r))
    assert len(err) >= 0.9 * r.summary.replans, (len(err), r.summary.replans)
    assert err.max() <= r.scenario.grid.cell_m, err.max()


def test_local_minimum_needs_backtracking_in_closed_loop():
    sc = replace(load_scenario("uavcosim/scenarios/local_minimum.toml"), **{"planner.model": "paper"})   # Fig. 13
    plain = simulate(replace(sc, **{"planner.backtracking": False}), plant="simplified", progress=False)
    assert_invariants(plain)
    # without backtracking the plain MDP leads into the U and the vehicle is carried into it, then circles
    # inside it until the time runs out (measured: clearance -30 m, timeout at 150 s)
    s = plain.summary
    assert s.outcome == "timeout" and not s.collision_free and not plain.success
    clear, _, free = expected_verdict(sc, plain["t_s"], plain["x_m"], plain["y_m"])
    assert not free and s.min_forbidden_clearance_m == pytest.approx(clear, abs=1e-6) and clear < -10.0


def test_outputs_as_design_fixes_them(tmp_path, runs):
    r = runs["case2_tracking"]
    r.write(tmp_path, plots=True)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert SUMMARY_KEYS <= summary.keys()
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert CSV_KEYS <= set(header)
    assert {"intruder0_x_m", "intruder0_y_m"} <= set(header)
    for fig in ("trajectory.png", "separation.png", "attitude.png", "deflections.png"):
        assert (tmp_path / fig).stat().st_size > 10_000
    # the CSV holds the run's channels (9 significant digits), and the true positions in it give the summary's
    # separation when the intruder is placed from the scenario itself, not from the CSV
    data = np.genfromtxt(tmp_path / "timeseries.csv", delimiter=",", names=True)
    for name in ("t_s", "x_m", "y_m", "roll_deg", "aileron_deg", "intruder0_x_m"):
        np.testing.assert_allclose(data[name], r[name], rtol=1e-8, atol=1e-6)
    it = r.scenario.intruders[0]
    sep = min(math.dist(intruder_xy(it, t), (x, y)) for t, x, y in zip(data["t_s"], data["x_m"], data["y_m"],
                                                                       strict=True))
    assert sep == pytest.approx(summary["min_intruder_separation_m"], abs=1e-3)
    assert summary["collision_free"] is (sep >= r.scenario.planner.safety_distance_m)


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path):
    sc = replace(load_scenario("uavcosim/scenarios/case1_static.toml"), duration_s=20.0)
    a = simulate(sc, plant="simplified", progress=False).to_csv(tmp_path / "a.csv").read_bytes()
    b = simulate(sc, plant="simplified", progress=False).to_csv(tmp_path / "b.csv").read_bytes()
    c = simulate(replace(sc, seed=99), plant="simplified", progress=False).to_csv(tmp_path / "c.csv").read_bytes()
    assert a == b
    assert a != c


def test_run_cli_exit_codes(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "uavcosim", "run", "uavcosim/scenarios/case1_static.toml", "--plant",
                         "simplified", "--out", str(tmp_path / "ok"), "--no-plots"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "ok" / "summary.json").exists()
    short = tmp_path / "short.toml"
    short.write_text(open("uavcosim/scenarios/case1_static.toml").read().replace("duration_s = 160.0",
                                                                                 "duration_s = 5.0"))
    to = subprocess.run([sys.executable, "-m", "uavcosim", "run", str(short), "--plant", "simplified", "--out",
                         str(tmp_path / "to"), "--no-plots"], capture_output=True, text=True)
    assert to.returncode == 1, to.stderr
    s = json.loads((tmp_path / "to" / "summary.json").read_text())
    assert s["outcome"] == "timeout" and s["reason"]
    assert (tmp_path / "to" / "timeseries.csv").exists()


def test_new_conflict_from_a_maneuver_triggers_an_immediate_replan():
    """An intruder that turns toward the UAV at t = 11.5 s makes a new conflict; the loop replans within the
    10 Hz check, not at the next 5 s replan period; the logged intruder track follows the maneuver."""
    from uavcosim.scenario import parse_scenario

    doc = {"duration_s": 25.0, "grid": {"size": [80, 40]},
           "uav": {"position_m": [60.0, 600.0], "heading_deg": 0.0},
           "target": {"position_m": [2300.0, 600.0]},
           "intruders": [{"position_m": [1600.0, 900.0], "velocity_mps": [0.0, 10.0],
                          "maneuvers": [{"at_s": 11.5, "velocity_mps": [-29.75, -20.75]}]}],
           "planner": {"replan_period_s": 5.0}, "noise": {"enabled": False}}
    sc = parse_scenario(doc)
    r = simulate(sc, plant="simplified", progress=False)
    times = [p.t_s for p in r.plans]
    off_period = [t for t in times if abs(t / 5.0 - round(t / 5.0)) > 1e-9]
    assert off_period, times
    assert 11.5 <= off_period[0] <= 11.6 + 1e-9
    k = int(round(15.0 * sc.controller.rate_hz))
    assert r["intruder0_x_m"][k] == pytest.approx(1600.0 - 29.75 * 3.5)
    assert r["intruder0_y_m"][k] == pytest.approx(900.0 + 10.0 * 11.5 - 20.75 * 3.5)
    assert r.summary.collision_free
    assert expected_verdict(sc, r["t_s"], r["x_m"], r["y_m"])[2]
    assert_invariants(r)


class _FakeClock:
    """Stands in for the ``time`` module in ``uavcosim.sim``: the wall clock advances by ``cost_s`` per reading
    (the loop's own work) and by exactly what is slept."""

    def __init__(self, cost_s: float):
        self.now, self.cost_s, self.slept = 0.0, cost_s, []

    def perf_counter(self) -> float:
        self.now += self.cost_s
        return self.now

    def sleep(self, s: float) -> None:
        assert s > 0.0
        self.slept.append(s)
        self.now += s


@pytest.mark.parametrize(("cost_s", "keeps_up"), [(1e-3, True), (5e-3, False)])
def test_realtime_pacing_never_runs_ahead_of_the_wall_clock(monkeypatch, cost_s, keeps_up):
    """A deterministic clock instead of the machine's (each clock reading costs ``cost_s``; the loop reads it
    5-7 times per 20 ms tick): the loop sleeps just enough that simulated time never runs ahead of the wall
    clock, and not at all when it is slower than real time. (Wall-clock timings live in ``uavcosim bench``.)"""
    import uavcosim.sim as sim_module

    sc = replace(load_scenario("uavcosim/scenarios/case1_static.toml"), duration_s=1.0)
    clock = _FakeClock(cost_s)
    monkeypatch.setattr(sim_module, "time", clock)
    r = simulate(sc, plant="simplified", progress=False, realtime=True)
    assert r.summary.sim_time_s == pytest.approx(1.0)
    assert r.summary.wall_time_s >= 1.0                  # never ahead of the wall clock
    if keeps_up:
        assert len(clock.slept) == 50                    # it waited on every one of the 50 ticks
        assert r.summary.wall_time_s <= 1.0 + 10 * cost_s  # and only until the tick was due
    else:
        assert not clock.slept
        assert r.summary.wall_time_s >= 50 * 5 * cost_s


def test_plan_origin_keeps_the_plans_cell_near_its_edge():
    from uavcosim.sim import plan_origin

    path = np.array([[45.0, 735.0], [75.0, 735.0], [105.0, 735.0]])
    # just across the edge y = 750 into the neighbouring row: the plan's cell is kept
    np.testing.assert_array_equal(plan_origin(np.array([80.0, 751.0]), path, 30.0), [75.0, 735.0])
    # on the edge between two of the plan's cells: the one ahead
    np.testing.assert_array_equal(plan_origin(np.array([90.0, 740.0]), path, 30.0), [105.0, 735.0])
    # really elsewhere: the measured position
    np.testing.assert_array_equal(plan_origin(np.array([80.0, 770.0]), path, 30.0), [80.0, 770.0])
    np.testing.assert_array_equal(plan_origin(np.array([1.0, 2.0]), None, 30.0), [1.0, 2.0])


def test_case3_first_replans_agree_and_the_roll_reference_does_not_dither():
    """Case 3 starts on a cell edge (y = 750 m), where plans from either cell are equally good. The first replans
    must agree: each continues the one before, so the vehicle flies the first plan (within 10 m over its first
    10 s), and the roll reference changes sign at most once in those seconds (the connector onto the lattice may
    be an S-curve; the paper-era loop swung -5, +13, -22 deg from replans that disagreed)."""
    from uavcosim.sim import roll_reversals
    # with the intruder known from t = 0, as when the dither was seen (the shipped 600 m range changes the route)
    sc = replace(load_scenario("uavcosim/scenarios/case3_cluttered.toml"), **{"planner.detection_range_m": None})
    r = simulate(sc, plant="simplified", progress=False)
    first = r.plans[0]
    lay = np.arange(0.0, 10.0 + 1e-9, 1.0)
    px = np.interp(lay, first.plan_times_s, first.plan_points_m[:, 0])
    py = np.interp(lay, first.plan_times_s, first.plan_points_m[:, 1])
    dev = np.hypot(px - np.interp(lay, r["t_s"], r["x_m"]), py - np.interp(lay, r["t_s"], r["y_m"]))
    assert dev.max() < 10.0, dev
    early = r["t_s"] <= 10.0
    assert roll_reversals(r["roll_ref_deg"][early], np.ones(int(early.sum()), dtype=bool)) <= 1
    assert_invariants(r)


@pytest.mark.parametrize("escape", [True, False])
def test_a_vehicle_carried_off_the_grid_heads_back_for_the_target(escape, monkeypatch):
    """Starting 45 m from the grid's edge heading straight out, the turn radius (~200 m) carries the vehicle off
    the grid. Boxed in by the edge, the kinematic planner's escape plans the excursion and the way back (a searched
    path up to a turn radius outside the grid); without the escape there is no plan off the grid (``off-grid``), so
    the loop heads back for the nearest free cell. Either way it re-enters and arrives."""
    from uavcosim.planner import lattice_replanner
    from uavcosim.scenario import parse_scenario

    if not escape:
        monkeypatch.setattr(lattice_replanner, "SEARCH_ESCAPE_ROLL_MARGIN_DEG", 2.5)
    sc = parse_scenario({"duration_s": 200.0, "grid": {"size": [50, 20]},
                         "uav": {"position_m": [300.0, 45.0], "heading_deg": -90.0},
                         "target": {"position_m": [1200.0, 300.0]}, "noise": {"enabled": False}})
    r = simulate(sc, plant="simplified", progress=False)
    assert r["y_m"].min() < 0.0                       # it really left the grid
    if escape:
        assert r.summary.search_s > 0.0
    else:
        assert any(p.status is PlanStatus.OFF_GRID for p in r.plans)
    assert r.summary.outcome == "reached_target", r.summary.reason
    assert r.success
    assert_invariants(r)


def test_plan_check_repair_keeps_the_flown_path_out_of_a_block():
    """tests/data/turn_repair.json: the grid path turns faster than the aircraft can beside a block. Without the
    repair the smoothed path cuts 37 m into it; with it the loop avoids the turn it cannot fly and stays clear."""
    import json

    from uavcosim.planner.grid_replanner import GridReplanner
    from uavcosim.scenario import parse_scenario

    sc = parse_scenario(json.loads(open("tests/data/turn_repair.json").read()), "tests/data/turn_repair.json")
    sc = replace(sc, **{"planner.model": "paper"})   # the repair is the paper model's patch
    repaired = simulate(sc, plant="simplified", progress=False)
    assert repaired.summary.outcome == "reached_target" and repaired.summary.collision_free
    clear, _, free = expected_verdict(sc, repaired["t_s"], repaired["x_m"], repaired["y_m"])
    assert free and clear >= 0.0 and repaired.summary.min_forbidden_clearance_m == pytest.approx(clear, abs=1e-6)
    assert_invariants(repaired)
    plain = simulate(sc, plant="simplified", progress=False, planner=GridReplanner(sc, repair_attempts=0))
    s = plain.summary
    # it still arrives, but through the block: a failure, and the verdict says so
    assert s.outcome == "reached_target" and not s.collision_free and not plain.success
    clear, _, free = expected_verdict(sc, plain["t_s"], plain["x_m"], plain["y_m"])
    assert not free and clear < -30.0                     # measured -37.3 m
    assert s.min_forbidden_clearance_m == pytest.approx(clear, abs=1e-6)


def test_divergence_ends_the_run_with_its_reason_and_complete_outputs(tmp_path):
    """A plant that diverges (here: a simplified plant that reports a stall after 2 s) ends the run as
    'diverged' with the plant's reason; summary, time series and figures are still written."""
    from uavcosim.plants.base import PlantDiverged
    from uavcosim.plants.simplified import SimplifiedPlant

    class StallsAfterTwoSeconds(SimplifiedPlant):
        def step(self, cmd, dt_s):
            state = super().step(cmd, dt_s)
            if state.t_s > 2.0:
                raise PlantDiverged(f"stall: alpha 20.0 deg > 15.0 deg at t = {state.t_s:.2f} s")
            return state

    sc = replace(load_scenario("uavcosim/scenarios/case1_static.toml"), duration_s=20.0)
    r = simulate(sc, plant="simplified", progress=False, plant_factory=lambda s: StallsAfterTwoSeconds())
    assert r.summary.outcome == "diverged" and r.summary.reason.startswith("stall")
    assert not r.success
    assert 1.9 <= r.summary.sim_time_s <= 2.1   # the last logged tick is the one whose step diverged
    r.write(tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text())["outcome"] == "diverged"
    assert len((tmp_path / "timeseries.csv").read_text().splitlines()) == len(r["t_s"]) + 1
    assert (tmp_path / "trajectory.png").exists()


@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
def test_saturation_scenario_drives_both_surfaces_to_their_limits(plant):
    """tests/data/saturation.toml (Case 2 with 1.4 deg aileron and 2 deg rudder limits): both surfaces sit on
    their limits for dozens of ticks (measured: ~76 aileron and 26-38 rudder ticks), so the limit check can
    fail; the saturation holds them there exactly and the aircraft still tracks within 3 deg (measured
    <= 1.2 deg) and arrives collision-free."""
    r = simulate(load_scenario("tests/data/saturation.toml"), plant=plant, progress=False)
    c = r.scenario.controller
    at_aileron_limit = np.abs(r["aileron_deg"]) >= c.max_aileron_deg - 1e-9
    at_rudder_limit = np.abs(r["rudder_deg"]) >= c.max_rudder_deg - 1e-9
    assert at_aileron_limit.sum() >= 20 and at_rudder_limit.sum() >= 10, (at_aileron_limit.sum(),
                                                                         at_rudder_limit.sum())
    assert_invariants(r)
    assert r.success, (r.summary.outcome, r.summary.reason)


@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
@pytest.mark.parametrize("surface", ["aileron", "rudder"])
def test_a_flipped_surface_sign_fails_the_tracking_bound(monkeypatch, surface, plant):
    """The tracking predicate of the acceptance tests is not vacuous: with the controller's aileron (or rudder)
    sign flipped, Case 1 no longer tracks within 3 deg, although the run may still reach the target."""
    import uavcosim.sim

    sc = load_scenario("uavcosim/scenarios/case1_static.toml")
    good = simulate(sc, plant=plant, progress=False)
    assert tracks_within(good)
    original = uavcosim.sim.surface_chain   # the surface controller's compiled PBC + holds

    def flipped(*args):
        status, da, dr, de, th = original(*args)
        return (status, -da, dr, de, th) if surface == "aileron" else (status, da, -dr, de, th)

    monkeypatch.setattr(uavcosim.sim, "surface_chain", flipped)
    bad = simulate(sc, plant=plant, progress=False, compiled_ticks=False)   # the compiled ticks have their own call
    assert not tracks_within(bad), tracking_errors_deg(bad)
