"""The local minimum of Fig. 13, honestly (issue 14 item 5; tools/local_minimum_study.py, docs/reproduction.md).

The plain rollout of the paper's MDP (zero terminal value, Table 1 rewards, discount 0.6, p_forward 0.9) fails
exactly when the horizon does not cover the detour: the start is then blind (its values are the no-target values
bit for bit), the eight Q tie and the argmax takes action 0. A horizon that covers the detour with a few steps of
slack, or the cost-to-go terminal value, reaches the target along strictly increasing values.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import replace as dc_replace
from pathlib import Path

import numpy as np
import pytest

from uavcosim.planner.api import plan_scenario
from uavcosim.planner.backtrack import PlanStatus
from uavcosim.planner.mdp import bfs_steps
from uavcosim.scenario import TerminalValue

ROOT = Path(__file__).resolve().parents[1]
ZERO, EUCLID, CTG = TerminalValue.ZERO, TerminalValue.EUCLIDEAN, TerminalValue.COST_TO_GO


def _load_study():
    spec = importlib.util.spec_from_file_location("local_minimum_study", ROOT / "tools" / "local_minimum_study.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


S = _load_study()


def plan(path: Path, T: int, tv: TerminalValue, bt: bool):
    return plan_scenario(S.scenario(path, T, tv, bt))


def in_slot(xy: np.ndarray) -> np.ndarray:
    """Inside local_minimum.toml's U: between the arms, in front of the back wall."""
    return (xy[:, 0] > 390) & (xy[:, 0] < 690) & (xy[:, 1] > 390) & (xy[:, 1] < 540)


def test_plain_rollout_fails_exactly_when_the_horizon_is_shorter_than_the_detour():
    static, s, t = S.static_world(S.LOCAL_MINIMUM)
    assert int(bfs_steps(static, t)[s]) == 29
    for T in (10, 20, 28):
        res = plan(S.LOCAL_MINIMUM, T, ZERO, False)
        assert res.status is PlanStatus.OSCILLATION, T
        assert np.all(in_slot(np.asarray(res.waypoints_m[-4:]))), T    # back and forth inside the U
    for T in (29, 40, 120):
        res = plan(S.LOCAL_MINIMUM, T, ZERO, False)
        assert res.reached_target and len(res.grid_path) - 1 == 29, T
    for tv in (EUCLID, CTG):     # an informative terminal value reaches at the scenario's own horizon
        assert plan(S.LOCAL_MINIMUM, 20, tv, False).reached_target


def test_backtracking_reaches_where_the_plain_rollout_fails():
    """On blind values the candidates tie and the distance tie-break orders them: 29 steps (118 expansions). Without
    it the depth-first search still finds the target, by exhausting cells: 31 steps after 278 expansions."""
    for T in (10, 20, 28):
        res = plan(S.LOCAL_MINIMUM, T, ZERO, True)
        assert res.reached_target and len(res.grid_path) - 1 == 29, T
        assert not np.any(in_slot(np.asarray(res.waypoints_m))), T


@pytest.mark.parametrize("T, reaches", [(20, False), (28, False), (29, True), (40, True)])
def test_values_along_the_rollout_are_blind_where_it_fails_and_increase_where_it_reaches(T, reaches):
    static, s, t = S.static_world(S.LOCAL_MINIMUM)
    model, sol, ext = S.mdp_run(static, s, t, T, ZERO, False)
    assert ext.reached is reaches
    tr = S.rollout_trace(model, sol, ext)
    if reaches:
        # the target's share of the value, V - V_no-target, is positive and grows at every step (gamma < 1)
        assert tr["gain_increasing"] and not tr["blind"].any()
    else:
        # every value inside the horizon is the no-target value bit for bit: the target never enters the recursion
        assert tr["blind"].all()
        # in open space the eight Q tie exactly, and the argmax takes the lowest index, action 0 (+x, into the U)
        assert tr["tied"].sum() >= 0.75 * tr["steps"]
        assert np.all(tr["actions"][tr["tied"]] == 0)


def test_which_way_the_ties_go_decides_the_zero_terminal_failure():
    """The same U turned: with the target toward +y the action-0 walk (+x) passes beside the U and the rollout
    reaches the target at T = 20; toward +x, -x and -y it ends in the U. The Euclidean terminal value has no ties
    and reaches in all four."""
    static, s, t = S.static_world(S.LOCAL_MINIMUM)
    for to in S.ROTATIONS:
        b, s2, t2 = S.rotate(static, s, t, to)
        assert int(bfs_steps(b, t2)[s2]) == 29
        assert S.mdp_run(b, s2, t2, 20, ZERO, False)[2].reached is (to == "+y"), to
        assert S.mdp_run(b, s2, t2, 20, EUCLID, False)[2].reached, to


def test_no_pocket_traps_a_horizon_that_covers_the_detour():
    """384 U-shaped pockets: with T >= d* + 3 no plain rollout fails, for any terminal value, and its values rise
    at every step; the cost-to-go terminal value never fails; a horizon without slack (T = d*) can fail (the shortest
    path passes a corner where a 5 % slip is a crash, so the optimal move leaves it and falls out of reach)."""
    fails, runs, n, inc = S.pocket_sweep()
    assert n == 384
    for tv in S.TVS:
        assert all(fails[(tv, m)] == 0 for m in S.MARGINS if m >= 3), tv
    assert all(fails[(CTG, m)] == 0 for m in S.MARGINS)
    assert inc["reached"] == 3 * 384 * sum(m >= 3 for m in S.MARGINS) and inc["increasing"] == inc["reached"]
    assert fails[(ZERO, -1)] > n // 2 and fails[(ZERO, 0)] > 0 and fails[(EUCLID, -3)] > 0


def test_without_slips_a_horizon_equal_to_the_detour_is_enough(monkeypatch):
    """p_forward = 1 (no slips): the exact policy follows a shortest path, so T = d* always reaches."""
    monkeypatch.setattr(S, "SPEC", dc_replace(S.SPEC, p_forward=1.0))
    monkeypatch.setattr(S, "MARGINS", (0,))
    fails, runs, n, _ = S.pocket_sweep()
    assert fails[(ZERO, 0)] == 0 and runs[(ZERO, 0)] == n


def test_the_deep_pocket_traps_over_a_range_of_horizons_and_terminal_values():
    static, s, t = S.static_world(S.TRAP)
    assert int(bfs_steps(static, t)[s]) == 86
    for T in (20, 40, 60, 80):
        # Euclidean terminal value: the rollout ends going back and forth at the back wall, the Euclidean minimum
        res = plan(S.TRAP, T, EUCLID, False)
        end = np.asarray(res.waypoints_m[-6:])
        assert res.status is PlanStatus.OSCILLATION and np.all((end[:, 0] < 480.0) & (end[:, 1] > 330)
                                                                & (end[:, 1] < 600)), T
        # zero: blind, the tied argmax walks +x (action 0) for T steps, and past the horizon the distance tie-break
        # turns it back toward the target, into cells it has visited
        res = plan(S.TRAP, T, ZERO, False)
        cells = [(i, j) for i, j, _ in res.grid_path]
        assert res.status is PlanStatus.OSCILLATION and len(cells) == T + 2 and cells[-1] in cells[:-1], T
        assert cells[-1][0] < cells[-2][0], T
        if T <= 60:
            assert all(b[0] == a[0] + 1 for a, b in zip(cells[:T], cells[1:T + 1], strict=True)), T
    for tv in (ZERO, EUCLID):
        for T in (89, 120):
            assert plan(S.TRAP, T, tv, False).reached_target, (tv, T)
    for T in (20, 60, 120):
        assert plan(S.TRAP, T, CTG, False).reached_target, T
        assert plan(S.TRAP, T, ZERO, True).reached_target, T
    # whichever way the ties go: every rotation of the world fails at T = 60 with both terminal values
    for to in S.ROTATIONS:
        b, s2, t2 = S.rotate(static, s, t, to)
        for tv in (ZERO, EUCLID):
            assert not S.mdp_run(b, s2, t2, 60, tv, False)[2].reached, (to, tv)


def test_float64_blinds_a_target_beyond_about_122_moves_for_every_terminal_value():
    """20 * 0.6**d drops below the ulp of the step-cost offset (about 2.5e-10) beyond d ~ 122: the start's values
    are the no-target values bit for bit, at any horizon, with any terminal value, and the argmax ties to +x."""
    bound = math.log(np.spacing(2.5e-10) / 20.0) / math.log(0.6)
    assert 119 < bound < 123
    for tv in S.TVS:
        assert S.float64_row(120, "-x", 120, tv) == (True, False), tv
        assert S.float64_row(125, "-x", 200, tv) == (False, True), tv
        assert S.float64_row(125, "+x", 200, tv) == (True, True), tv    # reached only because +x is action 0


def test_closed_loop_replanning_resets_the_horizon():
    """In closed loop every replan has the full horizon again. local_minimum at T = 28: the plan from the start is
    blind and oscillates, but after the first second the vehicle is within 28 moves and the loop reaches the target;
    at T = 20 it is carried into the U (test_sim_simplified). The deep pocket at T = 20 never sees the target: the
    action-0 walk carries the vehicle out of the mouth and away, and the run times out clear of the rectangles."""
    from uavcosim import simulate

    r = simulate(S.scenario(S.LOCAL_MINIMUM, 28, ZERO, False), plant="simplified", progress=False)
    assert plan(S.LOCAL_MINIMUM, 28, ZERO, False).status is PlanStatus.OSCILLATION
    assert r.summary.outcome == "reached_target" and r.summary.collision_free
    r = simulate(S.scenario(S.TRAP, 20, ZERO, False), plant="simplified", progress=False)
    assert r.summary.outcome == "timeout" and r.summary.collision_free
    assert float(np.max(r["x_m"])) > 1500.0
