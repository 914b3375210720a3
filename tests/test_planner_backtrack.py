"""Path extraction (Remark 4, Fig. 16): invariants of backtracking paths; greedy failure modes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from uavcosim.planner.api import Planner, PlannerInputError
from uavcosim.planner.backtrack import PlanStatus, extract_path
from uavcosim.planner.mdp import DI, DJ, Model, solve_fast, solve_fast_heading
from uavcosim.scenario import (
    GridSpec,
    IntruderSpec,
    PlannerModel,
    PlannerSpec,
    Rect,
    Scenario,
    ScenarioError,
    TargetSpec,
    TerminalValue,
    UavSpec,
    validate,
)

CELL = 30.0
NX, NY = 24, 16


def cyc(a: int, b: int) -> int:
    d = abs(a - b) % 8
    return min(d, 8 - d)


def check_path(res, uav_heading_rad: float) -> None:
    """Remark 4's two checks and the no-revisit check on a returned plan, plus geometry of the steps."""
    path = res.grid_path
    cells = [(i, j) for i, j, _ in path]
    inner = cells[:-1] if res.reached_target else cells   # the target may be re-entered (start in its cell)
    assert len(set(inner)) == len(inner) and (not res.reached_target or cells[-1] not in cells[1:-1]), \
        "revisits a cell"
    T = res.blocked.shape[0] - 1
    a_prev = int(round(uav_heading_rad / (math.pi / 4))) % 8
    for n in range(1, len(path)):
        (i0, j0, t0), (i1, j1, t1) = path[n - 1], path[n]
        assert t1 == t0 + 1 == n
        di, dj = i1 - i0, j1 - j0
        assert max(abs(di), abs(dj)) == 1
        a = [k for k in range(8) if DI[k] == di and DJ[k] == dj][0]
        assert cyc(a, a_prev) <= 1, f"heading jump at step {n}"
        a_prev = a
        assert 0 <= i1 < NX and 0 <= j1 < NY
        assert not res.blocked[min(t1, T), i1, j1], f"enters blocked ({i1}, {j1}) at layer {t1}"
    if res.reached_target:
        i, j, t = path[-1]
        assert tuple(res.target_cells[min(t, T)]) == (i, j)
    wp = np.asarray(res.waypoints_m)
    assert np.allclose(wp, (np.array(cells) + 0.5) * CELL)


rect_st = st.tuples(st.floats(0, NX * CELL - 60), st.floats(0, NY * CELL - 60), st.floats(30, 200),
                    st.floats(30, 200))
intr_st = st.tuples(st.floats(0, NX * CELL), st.floats(0, NY * CELL), st.floats(-30, 30), st.floats(-30, 30))


def make_scenario(rects, intruders, heading_deg, terminal, horizon=30) -> Scenario | None:
    sc = Scenario(
        uav=UavSpec(position_m=(45.0, 45.0), heading_deg=heading_deg),
        target=TargetSpec(position_m=(NX * CELL - 45.0, NY * CELL - 45.0)),
        grid=GridSpec(cell_m=CELL, size=(NX, NY)),
        forbidden=tuple(Rect((x, y), (min(x + w, NX * CELL), min(y + h, NY * CELL))) for x, y, w, h in rects),
        intruders=tuple(IntruderSpec((x, y), (vx, vy)) for x, y, vx, vy in intruders),
        planner=PlannerSpec(horizon_steps=horizon, terminal_value=terminal, backtracking=True,
                            model=PlannerModel.PAPER),   # the paper model's backtracking (Remark 4)
    )
    try:
        return validate(sc)
    except ScenarioError:
        return None


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(rects=st.lists(rect_st, max_size=5), intruders=st.lists(intr_st, max_size=3),
       heading=st.sampled_from([0.0, 45.0, 90.0, 180.0, -135.0, 22.0]),
       terminal=st.sampled_from(list(TerminalValue)), heading_state=st.booleans())
def test_backtracking_paths_are_admissible(rects, intruders, heading, terminal, heading_state):
    sc = make_scenario(rects, intruders, heading, terminal)
    assume(sc is not None)   # rectangles over the start or target, an intruder inside the safety distance
    if heading_state:
        from uavcosim.scenario import replace

        sc = replace(sc, **{"planner.heading_in_state": True})
    planner = Planner(sc)
    ip = np.array([it.position_m for it in sc.intruders]).reshape(-1, 2)
    iv = np.array([it.velocity_mps for it in sc.intruders]).reshape(-1, 2)
    res = planner.plan(0.0, np.array(sc.uav.position_m), math.radians(heading), ip, iv,
                       np.array(sc.target.position_m), np.zeros(2))
    assert res.status in (PlanStatus.REACHED, PlanStatus.NO_ADMISSIBLE_PATH, PlanStatus.HORIZON)
    assert res.reached_target == (res.status is PlanStatus.REACHED)
    check_path(res, math.radians(heading))


def _open_model(T=12, nx=8, ny=8):
    blocked = np.zeros((T + 1, nx, ny), dtype=bool)
    return blocked, np.tile([[6, 6]], (T + 1, 1))


def test_no_admissible_path_is_reported():
    blocked, tij = _open_model()
    # the start (1, 1) is walled in from layer 1 on: every move enters a blocked cell
    blocked[1:, 0:3, 0:3] = True
    blocked[1:, 1, 1] = False
    m = Model(blocked, tij, np.zeros((8, 8)))
    sol = solve_fast(m)
    ext = extract_path(m, sol.value, sol.policy, (1, 1), 0, backtracking=True)
    assert ext.status is PlanStatus.NO_ADMISSIBLE_PATH and not ext.reached
    assert ext.cells.shape == (1, 2)
    g = extract_path(m, sol.value, sol.policy, (1, 1), 0, backtracking=False)
    assert g.status is PlanStatus.STALL


def test_heading_continuity_forbids_turning_back():
    """Target straight behind the vehicle: the first step may not turn by more than 45 degrees, so the path
    has to loop around; the greedy rollout (no checks) turns on the spot."""
    T = 30
    blocked = np.zeros((T + 1, 15, 15), dtype=bool)
    tij = np.tile([[3, 7]], (T + 1, 1))
    m = Model(blocked, tij, np.zeros((15, 15)))
    sol = solve_fast(m)
    bt = extract_path(m, sol.value, sol.policy, (7, 7), 0, backtracking=True)
    assert bt.reached
    assert cyc(int(bt.actions[0]), 0) <= 1
    assert all(cyc(int(a), int(b)) <= 1 for a, b in zip(bt.actions[:-1], bt.actions[1:], strict=True))
    assert len(bt.cells) - 1 > 4          # longer than the straight 4 moves back
    g = extract_path(m, sol.value, sol.policy, (7, 7), 0, backtracking=False)
    assert g.reached and len(g.cells) - 1 == 4 and g.actions[0] == 4
    hs = solve_fast_heading(m)
    h = extract_path(m, hs.value, hs.policy, (7, 7), 0, backtracking=False, heading_in_state=True)
    with pytest.raises(ValueError, match="heading_in_state"):   # the caller must say which layout it solved
        extract_path(m, hs.value, hs.policy, (7, 7), 0, backtracking=False)
    assert h.reached
    assert all(cyc(int(a), int(b)) <= 1 for a, b in zip(np.r_[0, h.actions[:-1]], h.actions, strict=True))


def test_stop_at_horizon():
    blocked, tij = _open_model(T=3, nx=12, ny=12)
    tij[:] = (11, 11)
    m = Model(blocked, tij, np.zeros((12, 12)))
    sol = solve_fast(m)
    ext = extract_path(m, sol.value, sol.policy, (0, 0), 1, backtracking=True, max_steps=3)
    assert ext.status is PlanStatus.HORIZON and len(ext.cells) == 4
    ext = extract_path(m, sol.value, sol.policy, (0, 0), 1, backtracking=True)
    assert ext.reached


def test_moving_intruder_blocks_cells_at_their_layer_only():
    """A wall that exists only at layers 3..5 across the direct line: the path must not be inside it then."""
    T = 20
    blocked = np.zeros((T + 1, 14, 9), dtype=bool)
    blocked[3:6, 4, :] = True
    tij = np.tile([[12, 4]], (T + 1, 1))
    m = Model(blocked, tij, np.zeros((14, 9)))
    sol = solve_fast(m)
    for bt in (True, False):
        ext = extract_path(m, sol.value, sol.policy, (1, 4), 0, backtracking=bt)
        assert ext.reached
        for n, (i, j) in enumerate(ext.cells):
            assert not blocked[min(n, T), i, j]


def test_planner_off_grid_and_bad_input():
    sc = validate(Scenario(uav=UavSpec(position_m=(45.0, 45.0)), target=TargetSpec(position_m=(600.0, 300.0)),
                           grid=GridSpec(cell_m=CELL, size=(NX, NY))))
    planner = Planner(sc)
    res = planner.plan(0.0, np.array([-10.0, 5.0]), 0.0, np.zeros((0, 2)), np.zeros((0, 2)),
                       np.array([600.0, 300.0]), np.zeros(2))
    assert res.status is PlanStatus.OFF_GRID and not res.reached_target and res.waypoints_m.shape == (1, 2)
    with pytest.raises(PlannerInputError):
        planner.plan(0.0, np.array([np.nan, 5.0]), 0.0, np.zeros((0, 2)), np.zeros((0, 2)),
                     np.array([600.0, 300.0]), np.zeros(2))


def test_target_in_the_start_cell_can_be_re_entered():
    """The UAV is in the target's cell but outside the capture radius: the path leaves and comes back."""
    T = 12
    blocked = np.zeros((T + 1, 9, 9), dtype=bool)
    tij = np.tile([[4, 4]], (T + 1, 1))
    m = Model(blocked, tij, np.zeros((9, 9)))
    sol = solve_fast(m)
    ext = extract_path(m, sol.value, sol.policy, (4, 4), 0, backtracking=True)
    assert ext.reached and tuple(ext.cells[-1]) == (4, 4) and tuple(ext.cells[0]) == (4, 4)
    inner = [tuple(c) for c in ext.cells[1:-1]]
    assert len(set(inner)) == len(inner) and (4, 4) not in inner


def test_a_walled_off_target_gives_a_partial_path_that_never_revisits_a_cell():
    """Deterministic companion of the property test above: the target is sealed off, so the search explores the
    open pocket around the start exhaustively and returns its deepest partial path. Heading-continuous moves can
    close a loop (an octagon returns to its first cell); the no-revisit check (ours, not Remark 4's) must keep it
    out."""
    nx = ny = 12
    T = 40
    blocked = np.zeros((T + 1, nx, ny), dtype=bool)
    blocked[:, 8:, :] = True            # a wall across the grid ...
    blocked[:, 9:12, 4:7] = False       # ... with the target in a sealed pocket behind it
    blocked[:, 10, 5] = False
    tij = np.tile([[10, 5]], (T + 1, 1))
    m = Model(blocked, tij, np.zeros((nx, ny)))
    sol = solve_fast(m)
    ext = extract_path(m, sol.value, sol.policy, (3, 5), 0, backtracking=True)
    assert not ext.reached and ext.status is PlanStatus.NO_ADMISSIBLE_PATH
    cells = [tuple(c) for c in ext.cells]
    assert len(cells) > 8                       # it explored a real path, long enough to have looped
    assert len(set(cells)) == len(cells), "the partial path revisits a cell"
