"""The kinematic time-space MDP (planner.model = "kinematic"): primitives, exact solver, extraction invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavcosim.planner.kinematic import (
    KinematicModel,
    TailSolver,
    extract_kinematic,
    kinematic_terminal_values,
    q_kinematic,
    solve_kinematic,
    solve_kinematic_pi,
    step_reward,
)
from uavcosim.planner.primitives import build_primitives, min_turn_radius_m
from uavcosim.scenario import TerminalValue


@pytest.mark.parametrize("speed_mps, roll_deg, cell_m", [(30.0, 25.0, 30.0), (20.0, 30.0, 25.0), (40.0, 20.0, 50.0)])
def test_primitives_fly_at_or_above_the_minimum_radius(speed_mps, roll_deg, cell_m):
    r_min = min_turn_radius_m(speed_mps, math.radians(roll_deg))
    ps = build_primitives(cell_m, speed_mps, 1.0, r_min)
    for row in ps.prims:
        for p in row:
            # the dense curve: spacing V dt, curvature <= 1 / R_min everywhere (discrete heading change per metre)
            seg = np.diff(p.samples_m, axis=0)
            step = np.hypot(*seg.T)
            # (times are arc length / V; a 1 m chord of an arc is shorter by ds^2 / (24 R^2) < 1e-4)
            assert np.allclose(np.diff(p.samples_t) * speed_mps, step, rtol=1e-4, atol=1e-9)
            hd = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
            curvature = np.abs(np.diff(hd)) / step[1:]
            assert np.max(curvature) <= 1.0 / r_min * (1 + 1e-6) + 1e-9
            # ends on the lattice cell centre it claims, with the heading it claims, after length / V
            assert np.allclose(p.samples_m[-1], np.array([p.di, p.dj]) * cell_m, atol=1e-6)
            # the last chord's heading lags the end heading by half a sample's turn (1 m / R)
            err = (hd[-1] - p.h1 * math.pi / 4 + math.pi) % (2 * math.pi) - math.pi
            assert abs(err) <= 1.0 / r_min + 1e-9
            assert math.isclose(p.duration_s, p.length_m / speed_mps)
            if p.b != 2:
                assert p.radius_m >= r_min - 1e-6
            assert (p.h1 - p.h0) % 8 == {0: 1, 4: 7}.get(p.b, 0)
            if p.b in (1, 3):   # a sidestep ends one cell to the side of its lattice line
                step = np.array([[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1]][p.h0])
                side = np.array([p.di, p.dj]) - step * (np.dot([p.di, p.dj], step) // np.dot(step, step))
                assert np.array_equal(side, np.array([-step[1], step[0]]) * (1 if p.b == 1 else -1))


def _turn_primitive_by_exhaustive_search(h0, sigma, cell_m, r_min_m, window=40):
    """The turn search as first written: every candidate end cell solved with ``np.linalg.solve``, in order."""
    dpsi = math.pi / 4.0
    psi0 = h0 * dpsi
    u0 = np.array([math.cos(psi0), math.sin(psi0)])
    u1 = np.array([math.cos(psi0 + sigma * dpsi), math.sin(psi0 + sigma * dpsi)])
    psi1 = psi0 + sigma * dpsi
    a = sigma * np.array([math.sin(psi1) - math.sin(psi0), -math.cos(psi1) + math.cos(psi0)])
    best = None
    for di in range(-window, window + 1):
        for dj in range(-window, window + 1):
            d = np.array([di, dj], dtype=float) * cell_m
            for straight_first, u in ((True, u0), (False, u1)):
                m = np.column_stack([u, a])
                if abs(np.linalg.det(m)) < 1e-12:
                    continue
                s, r = np.linalg.solve(m, d)
                if s < -1e-9 or r < r_min_m - 1e-9:
                    continue
                s = max(float(s), 0.0)
                key = (round(s + float(r) * dpsi, 9), not straight_first)
                if best is None or key < best[0]:
                    best = (key, (di, dj, s, float(r), straight_first))
    return best[1]


@pytest.mark.parametrize(("cell_m", "r_min_m"), [(30.0, 193.0), (30.0, 55.0), (12.5, 80.0), (55.0, 300.0)])
def test_the_vectorised_turn_search_decides_as_the_exhaustive_one(cell_m, r_min_m):
    """The turn search solves every candidate at once to shortlist the shortest, then decides among the shortlist
    as the exhaustive search does: the same end cell, straight length and radius, to the bit."""
    from uavcosim.planner.primitives import turn_primitive

    for h0 in range(8):
        for sigma in (1, -1):
            assert turn_primitive(h0, sigma, cell_m, r_min_m) == _turn_primitive_by_exhaustive_search(
                h0, sigma, cell_m, r_min_m)


def test_primitive_sets_are_shared_and_read_only():
    r = min_turn_radius_m(30.0, math.radians(25.0))
    a, b = build_primitives(30.0, 30.0, 1.0, r), build_primitives(30, 30.0, 1, r)
    assert a is b
    with pytest.raises(ValueError, match="read-only"):
        a.di[0, 0] = 7
    with pytest.raises(ValueError, match="read-only"):
        a.prims[0][0].samples_m[0, 0] = 1.0


def test_diagonal_steps_take_their_true_time():
    ps = build_primitives(30.0, 30.0, 1.0, min_turn_radius_m(30.0, math.radians(25.0)))
    assert ps.duration_layers[0, 2] == pytest.approx(1.0)               # axis step: 30 m in 1 s
    assert ps.duration_layers[1, 2] == pytest.approx(math.sqrt(2.0))    # diagonal: 42.4 m in 1.414 s, not 1 s
    # expected landing time of the two-layer lottery equals the true duration
    exp = ps.floor_layers + ps.frac
    assert np.allclose(exp, ps.duration_layers)


def _random_model(rng, nx=14, ny=12, T=14, moving=False):
    ps = build_primitives(30.0, 30.0, 1.0, min_turn_radius_m(30.0, math.radians(25.0)))
    static = rng.random((nx, ny)) < 0.08
    tgt = (int(rng.integers(nx // 2, nx)), int(rng.integers(0, ny)))
    static[tgt] = False
    blocked = np.repeat(static[None], T + 1, axis=0)
    ci, cj = int(rng.integers(2, nx - 2)), int(rng.integers(2, ny - 2))
    blocked[3:8, ci - 1:ci + 2, cj - 1:cj + 2] = True   # an "intruder" occupying a few layers
    tij = np.tile(np.array(tgt), (T + 1, 1))
    if moving:
        tij[:, 1] = np.clip(tgt[1] - np.arange(T + 1) // 4, 0, ny - 1)
    term = kinematic_terminal_values(TerminalValue.COST_TO_GO, static, tgt, 20.0, 0.6, 1.0)
    return KinematicModel(blocked, static, tij.astype(np.int64), term, ps)


def _masks_by_definition(blocked, static, target_ij, ps):
    """The dynamic and target move masks from their definition, shift by shift (independent of the compiled
    marking): bit h*B+b of (t, i, j) is set when a cell that primitive (h, b) sweeps from (i, j) at layer t, taken
    at the layer t + dl it is passed (the last layer for any later one), is an intruder's (dynamic) or the target's
    cell of that layer (a target cell blocked at its layer is no target)."""
    Tp1, nx, ny = blocked.shape
    T = Tp1 - 1
    H, B = ps.sweep_start.shape
    dyn = blocked & ~static[None]
    tgt = np.zeros_like(blocked)
    for L in range(Tp1):
        ti, tj = target_ij[L]
        if ti >= 0 and not blocked[L, ti, tj]:
            tgt[L, ti, tj] = True
    out = [np.zeros((T, nx, ny), dtype=np.uint64) for _ in range(2)]
    t = np.arange(T)[:, None, None]
    i = np.arange(nx)[None, :, None]
    j = np.arange(ny)[None, None, :]
    for h in range(H):
        for b in range(B):
            bit = np.uint64(1 << (h * B + b))
            s0 = int(ps.sweep_start[h, b])
            for s in range(s0, s0 + int(ps.sweep_len[h, b])):
                a, c = i + int(ps.sweep_di[s]), j + int(ps.sweep_dj[s])
                on = (a >= 0) & (a < nx) & (c >= 0) & (c < ny)
                lay = np.minimum(t + int(ps.sweep_dl[s]), T)
                for k, occ in enumerate((dyn, tgt)):
                    hit = on & occ[lay, np.clip(a, 0, nx - 1), np.clip(c, 0, ny - 1)]
                    out[k][hit] |= bit
    return out


@pytest.mark.parametrize("seed", range(4))
def test_move_masks_are_their_definition(seed):
    """The compiled, grouped marking (:func:`dynamic_masks`, :func:`layer_masks`) against the masks' definition:
    intruder cells on every layer (the last one too, which stands for the layers beyond it) and on the grid's
    edges, a moving target that is blocked on some layers."""
    rng = np.random.default_rng(700 + seed)
    m = _random_model(rng, nx=11, ny=9, T=12, moving=True)
    blocked = m.blocked.copy()
    blocked |= rng.random(blocked.shape) < 0.03
    blocked[:, 0, :] |= rng.random((blocked.shape[0], 9)) < 0.3
    blocked[-1, -1, :] = True
    tij = m.target_ij.copy()
    tij[-2:] = -1                                            # the target leaves the grid
    blocked[4, tij[4, 0], tij[4, 1]] = True                  # and is blocked at one layer
    model = KinematicModel(blocked, m.static, tij, m.terminal, m.prims)
    _, dm, tm = model.masks()
    want_dm, want_tm = _masks_by_definition(blocked, m.static, tij, m.prims)
    assert dm.any() and tm.any()
    assert np.array_equal(dm, want_dm)
    assert np.array_equal(tm, want_tm)


@pytest.mark.parametrize("first, last", [(2, 6), (0, 16), (5, 5), (0, -1), (9, 14)])
def test_the_dynamic_extent_is_the_last_intruder_layer_and_the_last_marked_one(first, last):
    """:meth:`KinematicModel.dynamic_extent` comes from the marking scan; here from its definition: the last layer
    with a blocked cell the static world leaves free, and the last layer of the move masks with a bit set (the
    tail solver's L rests on both; -1 when there is no intruder)."""
    rng = np.random.default_rng(40 + first)
    m = _tail_model(rng, _tail_world(rng), first, last)
    dyn = m.blocked & ~m.static[None]
    want_cell = int(np.flatnonzero(dyn.any(axis=(1, 2)))[-1]) if dyn.any() else -1
    dm = m.masks()[1]
    want_mark = int(np.flatnonzero(dm.any(axis=(1, 2)))[-1]) if dm.any() else -1
    assert m.dynamic_extent() == (want_cell, want_mark)
    assert (want_cell == -1) == (last < first)


@pytest.mark.parametrize("seed", range(6))
def test_fast_solver_equals_policy_iteration(seed):
    m = _random_model(np.random.default_rng(seed), moving=seed % 2 == 1)
    a, b = solve_kinematic(m), solve_kinematic_pi(m)
    assert np.max(np.abs(a.value - b.value)) < 1e-9
    # policies agree wherever the best action is not tied (ties resolve differently by design)
    for t in range(m.horizon):
        for h in range(8):
            if np.array_equal(a.policy[t, h], b.policy[t, h]):
                continue
            for i in range(m.shape[0]):
                for j in range(m.shape[1]):
                    if a.policy[t, h, i, j] != b.policy[t, h, i, j]:
                        q = q_kinematic(m, a.value, t, h, i, j)
                        assert abs(q[a.policy[t, h, i, j]] - q[b.policy[t, h, i, j]]) <= 1e-12 * max(1, abs(q).max())


def test_value_is_the_bellman_fixed_point():
    m = _random_model(np.random.default_rng(11))
    sol = solve_kinematic(m)
    rng = np.random.default_rng(0)
    for _ in range(50):
        t, h = int(rng.integers(0, m.horizon)), int(rng.integers(0, 8))
        i, j = int(rng.integers(0, m.shape[0])), int(rng.integers(0, m.shape[1]))
        q = q_kinematic(m, sol.value, t, h, i, j)
        assert sol.value[t, h, i, j] == pytest.approx(q.max(), rel=1e-12, abs=1e-300)
        assert q[sol.policy[t, h, i, j]] == pytest.approx(q.max(), rel=1e-12, abs=1e-300)


def _free_along(path, model):
    """True positions of the dense plan never enter a cell blocked at the layer (rounded true time) they are in."""
    T = model.horizon
    nx, ny = model.shape
    cells = np.floor(path.points_m / model.prims.cell_m).astype(int)
    layers = np.minimum(np.rint(path.times_s / model.prims.step_s).astype(int), T)
    on = (cells[:, 0] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] >= 0) & (cells[:, 1] < ny)
    if path.reached:   # past the capture point the last primitive may run on: check up to the target
        tgt = (cells[:, 0] == model.target_ij[layers, 0]) & (cells[:, 1] == model.target_ij[layers, 1])
        first = int(np.argmax(tgt)) if tgt.any() else len(cells)
        cells, layers, on = cells[:first], layers[:first], on[:first]
    assert on.all()
    return not model.blocked[layers, cells[:, 0], cells[:, 1]][1:].any()


@pytest.mark.parametrize("seed", range(12))
def test_backtracking_plans_never_pass_an_occupied_cell_at_the_time_they_pass_it(seed):
    rng = np.random.default_rng(100 + seed)
    m = _random_model(rng, nx=30, ny=24, T=40)
    sol = solve_kinematic(m)
    start = (int(rng.integers(0, 5)), int(rng.integers(3, 21)))
    if m.blocked[0][start]:
        pytest.skip("start drawn in a blocked cell")
    path = extract_kinematic(m, sol.value, start, int(rng.integers(0, 8)), backtracking=True)
    assert len(path.prims) >= 1 or path.status.value == "no-admissible-path"
    assert _free_along(path, m)
    # time-true: dense times are arc length / V, so the plan's clock is the aircraft's
    seg = np.hypot(*np.diff(path.points_m, axis=0).T)
    assert np.allclose(np.diff(path.times_s) * m.prims.speed_mps, seg, rtol=1e-4, atol=1e-6)


def test_a_blocked_gap_is_avoided_and_an_open_one_used():
    """A wall with one gap: the plan goes through the gap, and never through the wall."""
    ps = build_primitives(30.0, 30.0, 1.0, min_turn_radius_m(30.0, math.radians(25.0)))
    nx, ny, T = 40, 30, 60
    static = np.zeros((nx, ny), dtype=bool)
    static[20, :] = True
    static[20, 20:24] = False           # the gap, off the direct line (y = 15)
    blocked = np.repeat(static[None], T + 1, axis=0)
    tgt = (35, 15)
    term = kinematic_terminal_values(TerminalValue.COST_TO_GO, static, tgt, 20.0, 0.6, 1.0)
    m = KinematicModel(blocked, static, np.tile(np.array(tgt), (T + 1, 1)), term, ps, discount=0.9)
    sol = solve_kinematic(m)
    path = extract_kinematic(m, sol.value, (3, 15), 0, backtracking=True)
    assert path.reached
    assert _free_along(path, m)
    x_cross = np.flatnonzero(np.floor(path.points_m[:, 0] / 30.0).astype(int) == 20)
    assert x_cross.size and np.all((path.points_m[x_cross, 1] >= 600.0) & (path.points_m[x_cross, 1] < 720.0))


def test_a_target_beside_a_block_is_reachable_though_its_cell_overlaps_the_margin():
    """A static target 14 m below a block: its cell overlaps the block's 5 m margin. Blocked, it could never be
    reached (the random sweep's seed 7 #56 orbited for 200 s); kept free, the plan reaches it and no point of the
    plan comes within the margin of the block before the capture radius."""
    from uavcosim.planner.api import Planner
    from uavcosim.scenario import parse_scenario
    from uavcosim.world import rect_clearance
    doc = {"grid": {"size": [30, 32]}, "uav": {"position_m": [100.0, 700.0], "heading_deg": 0.0},
           "target": {"position_m": [687.0, 724.0]},
           "forbidden": [{"min_m": [564.0, 738.0], "max_m": [672.0, 946.0]}]}
    sc = parse_scenario(doc, "beside_a_block")
    pl = Planner(sc)
    i, j = int(687.0 // 30), int(724.0 // 30)
    assert not pl.static[i, j] and pl.static[i, j + 1]
    res = pl.plan(0.0, np.array([115.0, 705.0]), 0.0, np.zeros((0, 2)), np.zeros((0, 2)), np.array([687.0, 724.0]),
                  np.zeros(2))
    assert res.reached_target
    pts = res.waypoints_m
    before = np.hypot(pts[:, 0] - 687.0, pts[:, 1] - 724.0) > sc.target.capture_radius_m
    assert np.min(rect_clearance(sc.forbidden, pts[before])) >= pl.margin_m


def _tail_world(rng, nx=14, ny=12, T=16):
    ps = build_primitives(30.0, 30.0, 1.0, min_turn_radius_m(30.0, math.radians(25.0)))
    static = rng.random((nx, ny)) < 0.08
    tgt = (int(rng.integers(nx // 2, nx)), int(rng.integers(0, ny)))
    static[tgt] = False
    term = kinematic_terminal_values(TerminalValue.COST_TO_GO, static, tgt, 20.0, 0.6, 1.0)
    return ps, static, tgt, term


def _tail_model(rng, world, first, last, moving=False, on_target=False):
    """The world with an "intruder" (a 2x2 block at a random cell, shifting each layer) at layers [first, last]."""
    ps, static, tgt, term = world
    nx, ny = static.shape
    T = 16
    blocked = np.repeat(static[None], T + 1, axis=0)
    ci, cj = int(rng.integers(0, nx - 1)), int(rng.integers(0, ny - 1))
    for t in range(first, last + 1):
        i = (ci + t - first) % (nx - 1)
        blocked[t, i:i + 2, cj:cj + 2] = True
    if on_target and last >= first:
        blocked[last, tgt[0], tgt[1]] = True      # the target's cell occupied at one layer: tm differs there
    tij = np.tile(np.array(tgt), (T + 1, 1))
    if moving:
        tij[:, 1] = np.clip(tgt[1] - np.arange(T + 1) // 4, 0, ny - 1)
        tij[-4:] = tgt       # the moving target ends in the static target's cell (same terminal)
    return KinematicModel(blocked, static, tij.astype(np.int64), term, ps)


@pytest.mark.parametrize("seed", range(3))
def test_tail_solver_equals_the_full_solve_bit_for_bit(seed):
    """TailSolver (the planner's kinematic solver) reuses the intruder-free layers above the last intruder
    layer across solves: on one static world, with the intruders' last layer growing and shrinking, none, on the
    target's cell, a moving target, another static world and back, every layer of V and the policy equals a full
    solve exactly."""
    rng = np.random.default_rng(100 + seed)
    world = _tail_world(rng)
    other = _tail_world(rng)
    ts = TailSolver()
    # (world, first intruder layer, last, moving target, intruder on the target's cell)
    seq = [(world, 2, 6, False, False), (world, 0, 9, False, False), (world, 1, 3, False, False),
           (world, 0, -1, False, False), (world, 4, 12, False, True), (world, 0, 2, False, False),
           (world, 0, 16, False, False), (world, 3, 5, False, False), (world, 0, 5, True, False),
           (world, 2, 4, False, False), (other, 1, 7, False, False), (other, 0, 3, False, False),
           (world, 5, 8, False, False), (world, 0, 1, False, False), (world, 6, 10, False, False),
           (world, 0, 0, False, False)]
    tails = []
    for wd, first, last, moving, on_target in seq:
        m = _tail_model(rng, wd, first, last, moving, on_target)
        full, tail = solve_kinematic(m), ts.solve(m)
        assert np.array_equal(full.value, tail.value), (first, last, ts.last_tail_layer)
        assert np.array_equal(full.policy, tail.policy), (first, last, ts.last_tail_layer)
        tails.append(ts.last_tail_layer)
    # the sequence exercises what it should: no intruder (L = 0), up to the horizon (L = T), L rising and falling
    T = 16
    assert 0 in tails and T in tails
    steps = np.diff(tails)
    assert np.any(steps > 0) and np.any(steps < 0)
    assert ts.last_layers_computed < T


def test_planner_tail_solves_equal_full_solves_over_a_replan_sequence():
    """A Planner with the tail reuse and one without re-solve the same replans (intruders whose velocity changes
    every plan, so nothing is reused; one leaves, one appears) to identical values, policies and plans."""
    from uavcosim.bench.planner import _replan_scenario
    from uavcosim.planner.api import Planner
    from uavcosim.scenario import replace

    side, T = 20, 40
    sc = replace(_replan_scenario(side, T, "kinematic"), **{"target.velocity_mps": (0.0, 0.0)})
    ext = side * 30.0
    a, b = Planner(sc), Planner(sc, tail_solve=False)
    assert a._tail is not None and b._tail is None
    uav, tgt, zero = np.array(sc.uav.position_m), np.array(sc.target.position_m), np.zeros(2)
    tails = []
    for k in range(10):
        t = float(k)
        ip = np.array([[0.9 * ext - 30.0 * t, 0.5 * ext], [0.3 * ext, (0.95 - 0.1 * (k % 3)) * ext]])
        iv = np.array([[-30.0, 0.5 * (-1) ** k], [0.0, -15.0 - 5.0 * (k % 4)]])
        if k in (4, 5):
            ip, iv = ip[:1], iv[:1]
        if k == 7:
            ip, iv = ip[:0], iv[:0]
        ra = a.plan(t, uav + [20.0 * t, 0.0], 0.0, ip, iv, tgt, zero)
        rb = b.plan(t, uav + [20.0 * t, 0.0], 0.0, ip, iv, tgt, zero)
        sa, sb = a._kin_last["sol"], b._kin_last["sol"]
        assert np.array_equal(sa.value, sb.value) and np.array_equal(sa.policy, sb.policy), k
        assert np.array_equal(ra.waypoints_m, rb.waypoints_m) and np.array_equal(ra.times_s, rb.times_s), k
        assert ra.reused_solution == rb.reused_solution
        tails.append(a._tail.last_tail_layer)
    assert min(tails) < max(tails) < T or max(tails) == T
    assert np.any(np.diff(tails) < 0) and np.any(np.diff(tails) > 0)


def test_the_kept_shortest_time_field_is_the_fresh_one_and_follows_the_world():
    """The cost-to-go terminal value keeps its Dijkstra fields: a repeat gives the fresh answer, and a changed
    static world, target or axis time is solved again (a stale field would route through a new block)."""
    from uavcosim.planner import kinematic as kin

    free = np.ones((30, 20), dtype=bool)
    free[10:12, 0:15] = False
    fresh = kin._dijkstra(free.copy(), 25, 5, 1.0)
    assert np.array_equal(kin._shortest_times(free, 25, 5, 1.0), fresh)
    assert np.array_equal(kin._shortest_times(free, 25, 5, 1.0), fresh)
    free[10:12, 15:19] = False   # the wall now reaches y = 19: the way round is longer
    again = kin._shortest_times(free, 25, 5, 1.0)
    assert np.array_equal(again, kin._dijkstra(free.copy(), 25, 5, 1.0)) and again[0, 5] > fresh[0, 5]
    assert np.array_equal(kin._shortest_times(free, 24, 5, 1.0), kin._dijkstra(free.copy(), 24, 5, 1.0))
    assert np.array_equal(kin._shortest_times(free, 25, 5, 1.5), kin._dijkstra(free.copy(), 25, 5, 1.5))


def test_the_step_reward_is_discounted_as_the_layers_elapse():
    """Analytic: one layer is r_step; whole layers sum r_step gamma^k; a primitive's reward is that of the same
    time flown in two parts (so a turn costs what the same seconds of straight flight cost)."""
    r, g = -1e-10, 0.6
    assert step_reward(r, g, 1.0) == pytest.approx(r, rel=1e-12)
    assert step_reward(r, g, 3.0) == pytest.approx(r * (1 + g + g * g), rel=1e-12)
    for d1, d2 in ((1.0, 4.53), (1.414, 1.414), (2.5, 3.61)):
        assert step_reward(r, g, d1 + d2) == pytest.approx(step_reward(r, g, d1) + g ** d1 * step_reward(r, g, d2),
                                                           rel=1e-12)


def test_a_target_behind_the_vehicle_is_reached_by_turning_round():
    """A target 1016 m behind the vehicle, near the grid's bottom edge, nothing in the way: the vehicle turns round.
    With the step reward charged undiscounted at a primitive's start (a turn then cost more than the same seconds
    of straight flight, by more than the target's reward 61 s away is worth) the plan put its turns off and flew
    west and north along the grid's edges: 118 s and 3.5 km instead of 61 s and 1.8 km."""
    from uavcosim.scenario import parse_scenario
    from uavcosim.sim import simulate

    sc = parse_scenario({"duration_s": 150.0, "grid": {"cell_m": 30.0, "size": [80, 50]},
                         "uav": {"position_m": [699.0, 283.0], "heading_deg": 180.0, "speed_mps": 30.0},
                         "target": {"position_m": [1714.0, 230.0]}, "noise": {"enabled": False}}, "behind")
    s = simulate(sc, plant="simplified", progress=False).summary
    r_min = min_turn_radius_m(30.0, math.radians(sc.controller.reference_max_roll_deg))
    assert s.outcome == "reached_target"
    assert s.time_to_target_s <= (math.hypot(1714.0 - 699.0, 230.0 - 283.0) + 2.0 * math.pi * r_min) / 30.0


def test_shortest_times_are_octile_distances_and_detour_round_a_wall():
    """Analytic cases of the cost-to-go field (compiled Dijkstra): on a free grid the flight time from a cell to the
    target is the octile distance, axis (|di| + |dj|) + (sqrt 2 - 2) axis min(|di|, |dj|); a wall with one gap
    makes the far side's times the detour through the gap; a cell walled in is unreachable (inf)."""
    from uavcosim.planner import kinematic as kin

    nx, ny, ti, tj, axis = 24, 17, 6, 11, 0.8
    free = np.ones((nx, ny), dtype=bool)
    di = np.abs(np.arange(nx)[:, None] - ti)
    dj = np.abs(np.arange(ny)[None, :] - tj)
    octile = axis * (di + dj) + (math.sqrt(2.0) - 2.0) * axis * np.minimum(di, dj)
    np.testing.assert_allclose(kin._dijkstra(free, ti, tj, axis), octile, rtol=1e-12, atol=1e-12)

    free[12, :] = False            # a wall across x = 12 with one gap at y = 0
    free[12, 0] = True
    free[20:23, 3:6] = False       # a ring of blocks round (21, 4)
    free[21, 4] = True
    d = kin._dijkstra(free, ti, tj, axis)
    assert np.isinf(d[21, 4])
    gap = octile[12, 0]            # the near side is unchanged; beyond the wall the way runs through the gap
    np.testing.assert_allclose(d[:12], octile[:12], rtol=1e-12)
    far = axis * (np.arange(nx)[:, None] - 12 + np.arange(ny)[None, :]) + (math.sqrt(2.0) - 2.0) * axis * np.minimum(
        np.arange(nx)[:, None] - 12, np.arange(ny)[None, :])
    assert d[18, 1] == pytest.approx(gap + far[18, 1], rel=1e-12)
    assert d[23, 16] == pytest.approx(gap + far[23, 16], rel=1e-12)
