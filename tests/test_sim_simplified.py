"""Closed loop on the simplified plant: every scenario flies, outputs as DESIGN.md fixes them, determinism."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import SCENARIOS
from uavcosim import load_scenario, replace, simulate
from uavcosim.io.results import BASE_CHANNELS

SUMMARY_KEYS = {"scenario", "plant", "aircraft", "seed", "outcome", "reason", "collision_free",
                "min_intruder_separation_m", "min_forbidden_clearance_m", "time_to_target_s", "max_abs_roll_deg",
                "max_abs_aileron_deg", "max_abs_rudder_deg", "max_abs_roll_error_deg", "max_abs_yaw_error_deg",
                "replans", "mean_replan_ms", "max_replan_ms", "sim_time_s", "wall_time_s", "realtime_factor"}
CSV_KEYS = {"t_s", "x_m", "y_m", "altitude_m", "speed_mps", "roll_deg", "roll_ref_deg", "yaw_deg", "yaw_ref_deg",
            "aileron_deg", "rudder_deg", "target_x_m", "target_y_m"}


def assert_invariants(result):
    """Checked on every run: deflections within Eq. 6 limits, finite channels."""
    sc = result.scenario
    assert np.all(np.abs(result["aileron_deg"]) <= sc.controller.max_aileron_deg + 1e-9)
    assert np.all(np.abs(result["rudder_deg"]) <= sc.controller.max_rudder_deg + 1e-9)
    for name in BASE_CHANNELS:
        assert np.all(np.isfinite(result[name])), name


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
    assert s.max_abs_roll_deg <= r.scenario.controller.max_roll_deg
    assert s.time_to_target_s is not None and s.time_to_target_s <= r.scenario.duration_s
    # the run really ended at the target
    d = math.hypot(r["x_m"][-1] - r["target_x_m"][-1], r["y_m"][-1] - r["target_y_m"][-1])
    assert d <= r.scenario.target.capture_radius_m


def test_local_minimum_needs_backtracking_in_closed_loop():
    sc = load_scenario("scenarios/local_minimum.toml")
    plain = simulate(replace(sc, **{"planner.backtracking": False}), plant="simplified", progress=False)
    assert_invariants(plain)
    assert plain.summary.outcome != "reached_target" or not plain.summary.collision_free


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
    # the true positions: the separation in the CSV is the summary's
    data = np.genfromtxt(tmp_path / "timeseries.csv", delimiter=",", names=True)
    sep = np.hypot(data["intruder0_x_m"] - data["x_m"], data["intruder0_y_m"] - data["y_m"]).min()
    assert sep == pytest.approx(summary["min_intruder_separation_m"], abs=1e-3)


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path):
    sc = replace(load_scenario("scenarios/case1_static.toml"), duration_s=20.0)
    a = simulate(sc, plant="simplified", progress=False).to_csv(tmp_path / "a.csv").read_bytes()
    b = simulate(sc, plant="simplified", progress=False).to_csv(tmp_path / "b.csv").read_bytes()
    c = simulate(replace(sc, seed=99), plant="simplified", progress=False).to_csv(tmp_path / "c.csv").read_bytes()
    assert a == b
    assert a != c


def test_run_cli_exit_codes(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "uavcosim", "run", "scenarios/case1_static.toml", "--plant",
                         "simplified", "--out", str(tmp_path / "ok"), "--no-plots"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "ok" / "summary.json").exists()
    short = tmp_path / "short.toml"
    short.write_text(open("scenarios/case1_static.toml").read().replace("duration_s = 160.0", "duration_s = 5.0"))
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
    times = [p["t_s"] for p in r.plans]
    off_period = [t for t in times if abs(t / 5.0 - round(t / 5.0)) > 1e-9]
    assert off_period, times
    assert 11.5 <= off_period[0] <= 11.6 + 1e-9
    k = int(round(15.0 * sc.controller.rate_hz))
    assert r["intruder0_x_m"][k] == pytest.approx(1600.0 - 29.75 * 3.5)
    assert r["intruder0_y_m"][k] == pytest.approx(900.0 + 10.0 * 11.5 - 20.75 * 3.5)
    assert r.summary.collision_free


def test_realtime_pacing_never_runs_ahead_of_the_wall_clock():
    sc = replace(load_scenario("scenarios/case1_static.toml"), duration_s=1.0)
    r = simulate(sc, plant="simplified", progress=False, realtime=True)
    assert r.summary.sim_time_s == pytest.approx(1.0)
    assert r.summary.wall_time_s >= 0.98    # a lower bound only: a loaded machine may be slower, never faster
    assert r.summary.realtime_factor <= 1.02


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


def test_case3_roll_reference_does_not_reverse_in_the_first_seconds():
    """Case 3 starts on a cell edge (y = 750 m); with the start-cell hysteresis the first replans agree, so the
    roll reference does not swing one way and back before the first real turn (it did: -5 deg, +13 deg, -22 deg)."""
    r = simulate(load_scenario("scenarios/case3_cluttered.toml"), plant="simplified", progress=False)
    early = r["roll_ref_deg"][r["t_s"] <= 8.0]
    assert not (early.max() > 5.0 and early.min() < -5.0), (early.min(), early.max())


def test_a_vehicle_carried_off_the_grid_heads_back_for_the_target():
    """Starting 45 m from the grid's edge heading straight out, the turn radius (~200 m) carries the vehicle off
    the grid; off the grid there is no plan, so it heads for the target, re-enters, and arrives."""
    from uavcosim.scenario import parse_scenario

    sc = parse_scenario({"duration_s": 200.0, "grid": {"size": [50, 20]},
                         "uav": {"position_m": [300.0, 45.0], "heading_deg": -90.0},
                         "target": {"position_m": [1200.0, 300.0]}, "noise": {"enabled": False}})
    r = simulate(sc, plant="simplified", progress=False)
    assert r["y_m"].min() < 0.0                       # it really left the grid
    assert any(p["status"] == "off-grid" for p in r.plans)
    assert r.summary.outcome == "reached_target", r.summary.reason


def test_plan_check_repair_keeps_the_flown_path_out_of_a_block(monkeypatch):
    """tests/data/turn_repair.json: the grid path turns faster than the aircraft can beside a block. Without the
    repair the smoothed path cuts 37 m into it; with it the loop avoids the turn it cannot fly and stays clear."""
    import json

    import uavcosim.sim as sim_module
    from uavcosim.scenario import parse_scenario

    sc = parse_scenario(json.loads(open("tests/data/turn_repair.json").read()), "tests/data/turn_repair.json")
    repaired = simulate(sc, plant="simplified", progress=False)
    assert repaired.summary.outcome == "reached_target" and repaired.summary.collision_free
    monkeypatch.setattr(sim_module, "REPAIR_ATTEMPTS", 0)
    plain = simulate(sc, plant="simplified", progress=False)
    assert plain.summary.min_forbidden_clearance_m < 0.0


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

    sc = replace(load_scenario("scenarios/case1_static.toml"), duration_s=20.0)
    r = simulate(sc, plant="simplified", progress=False, plant_factory=lambda s: StallsAfterTwoSeconds())
    assert r.summary.outcome == "diverged" and r.summary.reason.startswith("stall")
    assert not r.success
    assert 1.9 <= r.summary.sim_time_s <= 2.1   # the last logged tick is the one whose step diverged
    r.write(tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text())["outcome"] == "diverged"
    assert len((tmp_path / "timeseries.csv").read_text().splitlines()) == len(r["t_s"]) + 1
    assert (tmp_path / "trajectory.png").exists()
