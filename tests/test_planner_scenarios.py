"""Planner on the scenario files: local minimum (Fig. 13), Case 2 tracking, Case 3 head-on intruder; outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from uavcosim.io.plan_output import write_plan
from uavcosim.planner.api import plan_scenario
from uavcosim.planner.backtrack import PlanStatus
from uavcosim.planner.occupancy import forbidden_margin_m
from uavcosim.scenario import Solver, TerminalValue, load_scenario, replace

SCEN = Path(__file__).resolve().parents[1] / "uavcosim" / "scenarios"


def load(name: str):
    """The shipped scenario, planned by the paper's grid MDP: this file tests the paper model (Sec. 3, Fig. 13);
    the kinematic model has tests/test_planner_kinematic.py."""
    p = SCEN / f"{name}.toml"
    if not p.exists():
        pytest.skip(f"{p.name} is not in this checkout (written by the scenario owner)")
    return replace(load_scenario(p), **{"planner.model": "paper"})


def in_forbidden(sc, xy) -> bool:
    return any(r.contains(float(x), float(y)) for r in sc.forbidden for x, y in np.atleast_2d(xy))


def test_local_minimum_scenario_pins_the_paper_terminal_value():
    sc = load("local_minimum")
    assert sc.planner.terminal_value is TerminalValue.ZERO
    assert sc.description and len(sc.forbidden) == 3


def test_local_minimum_greedy_oscillates():
    sc = replace(load("local_minimum"), **{"planner.backtracking": False})
    res = plan_scenario(sc)
    assert not res.reached_target
    assert res.status is PlanStatus.OSCILLATION and res.revisited
    cells = [(i, j) for i, j, _ in res.grid_path]
    assert len(set(cells)) < len(cells)      # back and forth: some cell entered twice
    # the oscillation happens inside the U (between the arms, in front of the back wall)
    last = np.asarray(res.waypoints_m[-4:])
    assert np.all((last[:, 0] > 390) & (last[:, 0] < 690) & (last[:, 1] > 390) & (last[:, 1] < 540))


@pytest.mark.parametrize("solver", [Solver.FAST, Solver.POLICY_ITERATION])
def test_local_minimum_backtracking_reaches(solver):
    sc = replace(load("local_minimum"), **{"planner.solver": solver})
    res = plan_scenario(sc)
    assert res.reached_target and res.status is PlanStatus.REACHED
    wp = np.asarray(res.waypoints_m)
    assert not in_forbidden(sc, wp)
    # a sensible path: it does not go into the U's slot and is not much longer than the detour
    assert not np.any((wp[:, 0] > 390) & (wp[:, 0] < 690) & (wp[:, 1] > 390) & (wp[:, 1] < 540))
    assert len(res.grid_path) - 1 <= 40


def test_local_minimum_cost_to_go_reaches_without_backtracking():
    sc = replace(load("local_minimum"), **{"planner.backtracking": False,
                                           "planner.terminal_value": TerminalValue.COST_TO_GO})
    res = plan_scenario(sc)
    assert res.reached_target and res.status is PlanStatus.REACHED and not res.revisited
    assert not in_forbidden(sc, np.asarray(res.waypoints_m))


def test_case2_moving_target_is_reached():
    sc = load("case2_tracking")
    assert sc.target.moving
    res = plan_scenario(sc)
    assert res.reached_target
    i, j, t = res.grid_path[-1]
    T = sc.planner.horizon_steps
    # the last cell is where the moving target is predicted to be at that layer, not where it started
    pos_t = np.asarray(sc.target.position_m) + np.asarray(sc.target.velocity_mps) * min(t, T) * sc.planner.step_s
    assert (i, j) == tuple(np.floor(pos_t / sc.grid.cell_m).astype(int))
    assert (i, j) != tuple(np.floor(np.asarray(sc.target.position_m) / sc.grid.cell_m).astype(int))
    assert not in_forbidden(sc, np.asarray(res.waypoints_m))


def test_case3_plan_avoids_the_head_on_intruder_zone():
    sc = load("case3_cluttered")
    res = plan_scenario(sc)
    assert res.reached_target
    wp = np.asarray(res.waypoints_m)
    T = sc.planner.horizon_steps
    n = min(len(wp), T + 1)
    for it in sc.intruders:
        pred = np.asarray(it.position_m) + np.asarray(it.velocity_mps) * np.arange(n)[:, None] * sc.planner.step_s
        sep = np.hypot(*(wp[:n] - pred).T)
        assert sep.min() > sc.planner.safety_distance_m
    # and the straight line would not have: the intruder is really in the way
    straight = np.asarray(sc.uav.position_m) + np.array([sc.uav.speed_mps, 0.0]) * np.arange(n)[:, None]
    pred = np.asarray(sc.intruders[0].position_m) + np.asarray(sc.intruders[0].velocity_mps) * np.arange(n)[:, None]
    assert np.hypot(*(straight - pred).T).min() < sc.planner.safety_distance_m
    assert not in_forbidden(sc, wp)


def test_margin_derivation():
    sc = load("case3_cluttered")
    # R = 30^2 / (9.80665 tan 25 deg) = 196.8 m; R (1/cos 22.5 deg - 1) = 16.2 m; + 5 m tracking allowance
    assert forbidden_margin_m(sc) == pytest.approx(21.2, abs=0.05)


def test_write_plan(tmp_path):
    sc = load("local_minimum")
    res = plan_scenario(sc)
    files = write_plan(sc, res, tmp_path / "out", plots=True)
    names = {p.name for p in files}
    assert {"plan.json", "policy.png", "path.png"} <= names
    doc = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert doc["grid_path"][0] == [5, 15, 0] and doc["reached_target"] is True and doc["status"] == "reached"
    assert len(doc["waypoints_m"]) == len(doc["grid_path"])
    assert doc["waypoints_m"][0] == [165.0, 465.0]
    assert doc["settings"]["terminal_value"] == "zero" and doc["settings"]["solver"] == "fast"
    assert isinstance(doc["solve_ms"], float)
    files = write_plan(sc, res, tmp_path / "np", plots=False)
    assert [p.name for p in files] == ["plan.json"]


def test_static_world_reuses_the_solution_exactly():
    """No intruders and a still target: every replan poses the same MDP; the reused solution gives exactly the
    path a fresh solve gives, and a world with an intruder is re-solved."""
    from uavcosim.planner.api import Planner

    sc = load("case1_static")
    planner = Planner(sc)
    none = np.zeros((0, 2))
    tgt, still = np.asarray(sc.target.position_m), np.zeros(2)
    first = planner.plan(0.0, np.array([60.0, 300.0]), 0.0, none, none, tgt, still)
    second = planner.plan(1.0, np.array([95.0, 310.0]), 0.1, none, none, tgt, still)
    fresh = Planner(sc).plan(1.0, np.array([95.0, 310.0]), 0.1, none, none, tgt, still)
    assert not first.reused_solution and second.reused_solution and not fresh.reused_solution
    assert second.grid_path == fresh.grid_path
    np.testing.assert_array_equal(second.policy0, fresh.policy0)
    intr = np.array([[1500.0, 300.0]])
    third = planner.plan(2.0, np.array([125.0, 310.0]), 0.0, intr, np.array([[-30.0, 0.0]]), tgt, still)
    assert not third.reused_solution
