"""The time-space MDP: fast solver == policy iteration (Appendix B) == pymdptoolbox; analytic values."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from uavcosim.planner.mdp import (
    DI,
    DJ,
    Model,
    bfs_steps,
    flatten,
    q_values,
    solve_fast,
    solve_fast_heading,
    solve_fast_numpy,
    solve_policy_iteration,
    terminal_values,
)
from uavcosim.planner.occupancy import build_occupancy
from uavcosim.scenario import TerminalValue

KINDS = [TerminalValue.ZERO, TerminalValue.EUCLIDEAN, TerminalValue.COST_TO_GO]


def random_world(seed: int, nx: int = 9, ny: int = 7, T: int = 10) -> Model:
    """Static random blocks + 1-2 moving intruder discs + a (possibly moving) target."""
    rng = np.random.default_rng(seed)
    cell = 30.0
    static = rng.random((nx, ny)) < 0.12
    k = int(rng.integers(1, 3))
    pos = rng.uniform(0, [nx * cell, ny * cell], (k, 2))
    vel = rng.normal(0, 25, (k, 2))
    tgt = rng.uniform(0, [nx * cell, ny * cell])
    tvel = rng.normal(0, 6, 2) if seed % 2 else np.zeros(2)
    occ = build_occupancy(static, T + 1, 1.0, cell, pos, vel, float(rng.uniform(5, 30)), tgt, tvel)
    last = occ.target_ij[-1] if occ.target_ij[-1, 0] >= 0 else (-1, -1)
    term = terminal_values(KINDS[seed % 3], static, tuple(last), 20.0, 0.6)
    return Model(occ.blocked, occ.target_ij, term, p_forward=float(rng.choice([0.9, 0.8, 1.0])), discount=0.6,
                 reward_target=20.0, reward_obstacle=-20.0, reward_step=float(rng.choice([-1e-10, -0.1])))


def rel_close(a: np.ndarray, b: np.ndarray, rel: float = 1e-9) -> bool:
    return bool(np.all(np.abs(a - b) <= rel * np.maximum(np.abs(a), np.abs(b)) + 1e-300))


def assert_policies_equal_up_to_ties(model: Model, sol: object, pol_other: np.ndarray, rel: float = 1e-9) -> None:
    diff = np.argwhere(sol.policy != pol_other)
    for t, i, j in diff:
        q = q_values(model, sol.value, int(t), int(i), int(j))
        qa, qb = q[sol.policy[t, i, j]], q[pol_other[t, i, j]]
        assert abs(qa - qb) <= rel * max(abs(qa), abs(qb)) + 1e-300, (t, i, j, q)


@pytest.mark.parametrize("seed", range(24))
def test_fast_equals_policy_iteration(seed):
    model = random_world(seed)
    fast = solve_fast(model)
    ref = solve_policy_iteration(model, theta=1e-13)
    assert rel_close(fast.value, ref.value)
    assert_policies_equal_up_to_ties(model, fast, ref.policy)
    # the fast value is the fixed point of Eq. 16 with the max of Eq. 15: V_t = max_a Q_t(a)
    T = model.horizon
    for t in (0, T - 1):
        for i, j in ((0, 0), (4, 3)):
            q = q_values(model, fast.value, t, i, j)
            assert fast.value[t, i, j] == q.max()
            assert fast.policy[t, i, j] == int(np.argmax(q))


@pytest.mark.parametrize("seed", range(6))
def test_numba_equals_numpy(seed):
    model = random_world(100 + seed, nx=13, ny=11, T=15)
    a, b = solve_fast(model), solve_fast_numpy(model)
    assert np.array_equal(a.value, b.value)
    assert np.array_equal(a.policy, b.policy)


def test_analytic_values_open_grid_deterministic():
    """p_forward = 1, no obstacles inside: reaching the target d moves away (Chebyshev) is worth
    sum_{k<d-1} gamma^k r_step + gamma^(d-1) U, if the horizon allows."""
    nx, ny, T = 11, 9, 20
    blocked = np.zeros((T + 1, nx, ny), dtype=bool)
    tij = np.tile([[7, 4]], (T + 1, 1))
    g, U, rs = 0.6, 20.0, -0.1
    m = Model(blocked, tij, np.zeros((nx, ny)), p_forward=1.0, discount=g, reward_target=U,
              reward_obstacle=-U, reward_step=rs)
    sol = solve_fast(m)
    for i, j in ((0, 0), (3, 4), (10, 8), (7, 1), (6, 4)):
        d = max(abs(i - 7), abs(j - 4))
        expect = rs * (1 - g ** (d - 1)) / (1 - g) + g ** (d - 1) * U
        assert sol.value[0, i, j] == pytest.approx(expect, rel=1e-12)
        # the chosen move reduces the Chebyshev distance by one
        a = sol.policy[0, i, j]
        assert max(abs(i + DI[a] - 7), abs(j + DJ[a] - 4)) == d - 1


def test_obstacle_and_target_are_absorbing_single_step():
    nx, ny = 3, 3
    blocked = np.zeros((2, nx, ny), dtype=bool)
    blocked[1, 2, 2] = True
    tij = np.array([[2, 1], [2, 1]])
    p, U = 0.9, 20.0
    m = Model(blocked, tij, np.full((nx, ny), 5.0), p_forward=p, discount=0.5, reward_target=U,
              reward_obstacle=-U, reward_step=-1.0)
    sol = solve_fast(m)
    q = q_values(m, sol.value, 0, 1, 1)
    free = -1.0 + 0.5 * 5.0
    # action 0 (+x) enters the target with p, sideways (2,2) blocked and (2,0) free
    assert q[0] == pytest.approx(p * U + 0.05 * (-U) + 0.05 * free)
    assert sol.policy[0, 1, 1] == 0
    # from a corner every off-grid neighbour counts as an obstacle: action 4 (-x) from (0, 1)
    q = q_values(m, sol.value, 0, 0, 1)
    assert q[4] == pytest.approx(-U)


def test_terminal_values():
    static = np.zeros((10, 8), dtype=bool)
    static[5, 0:7] = True        # a wall with a gap at the top (j = 7)
    ctg = terminal_values(TerminalValue.COST_TO_GO, static, (8, 2), 20.0, 0.6)
    steps = bfs_steps(static, (8, 2))
    assert steps[8, 2] == 0 and steps[9, 3] == 1
    assert steps[2, 2] == 10                 # 5 diagonal-ish moves up to the gap at (5, 7), 5 down again
    assert ctg[2, 2] == pytest.approx(20.0 * 0.6**10)
    assert np.all(steps[static] == -1) and np.all(ctg[static] == 0.0)
    euc = terminal_values(TerminalValue.EUCLIDEAN, static, (8, 2), 20.0, 0.6)
    assert euc[2, 2] == pytest.approx(20.0 * 0.6**6)
    assert np.all(terminal_values(TerminalValue.ZERO, static, (8, 2), 20.0, 0.6) == 0.0)
    # the cost-to-go value falls with every step farther from the target, on the free cells
    free = ~static & (steps > 0)
    assert np.all(ctg[free] == pytest.approx(20.0 * 0.6 ** steps[free]))


def _toolbox_matrices(model):
    flat = flatten(model)
    P = flat.transition_matrices()
    return flat, P, flat.reward


@pytest.mark.filterwarnings("ignore::scipy.sparse.SparseEfficiencyWarning")
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_agrees_with_pymdptoolbox(seed):
    mdptoolbox = pytest.importorskip("mdptoolbox.mdp")
    model = random_world(200 + seed, nx=5, ny=4, T=5)
    flat, P, R = _toolbox_matrices(model)
    for m in P:
        assert np.allclose(np.asarray(m.sum(axis=1)).ravel(), 1.0)
    vi = mdptoolbox.ValueIteration(P, R, model.discount, epsilon=1e-13, max_iter=1000)
    vi.run()
    pi = mdptoolbox.PolicyIteration([m.toarray() for m in P], R, model.discount, max_iter=1000, eval_type=0)
    pi.run()
    fast = solve_fast(model)
    v_vi = flat.unflatten(np.array(vi.V))
    v_pi = flat.unflatten(np.array(pi.V))
    assert np.allclose(v_vi, fast.value, rtol=1e-9, atol=1e-12)
    assert np.allclose(v_pi, fast.value, rtol=1e-9, atol=1e-12)
    assert_policies_equal_up_to_ties(model, fast, flat.unflatten(np.array(vi.policy))[:-1], rel=1e-6)


def test_flat_model_is_stochastic_and_sparse():
    model = random_world(3)
    flat = flatten(model)
    for m in flat.transition_matrices():
        assert sp.issparse(m) and m.shape == (flat.n_states, flat.n_states)
        assert m.nnz <= 3 * flat.n_states
        assert np.allclose(np.asarray(m.sum(axis=1)).ravel(), 1.0)


@pytest.mark.parametrize("seed", range(4))
def test_heading_in_state(seed):
    """Restricting actions to h-1, h, h+1 can only lower the value; the unrestricted optimum is attained
    by the best heading; V_T does not depend on the heading."""
    model = random_world(300 + seed, nx=8, ny=7, T=8)
    free = solve_fast(model)
    hs = solve_fast_heading(model)
    assert hs.value.shape == (model.horizon + 1, 8) + model.shape
    assert np.all(hs.value <= free.value[:, None] + 1e-12 * np.abs(free.value[:, None]))
    # every heading can take the unrestricted optimal action a* when h in {a*-1, a*, a*+1}
    T = model.horizon
    for t in (T - 1,):   # at the last decision layer the successor values do not depend on the heading
        a_star = free.policy[t]
        for h in range(8):
            ok = (np.abs(((a_star - h + 4) % 8) - 4) <= 1)
            assert np.allclose(hs.value[t, h][ok], free.value[t][ok], rtol=1e-12, atol=0)
    d = np.abs(((hs.policy.astype(int) - np.arange(8)[None, :, None, None] + 4) % 8) - 4)
    assert d.max() <= 1


def test_integer_rewards_give_the_same_values_as_floats():
    """A Model built in code with integer rewards (TOML input is always float) used to make the compiled solvers
    truncate (V off by 1.38 on this 7x7 grid); the rewards, probability and discount are stored as floats now."""
    from uavcosim.planner.kinematic import KinematicModel
    from uavcosim.planner.mdp import solve_fast_heading, solve_fast_numpy

    T, n = 6, 7
    blocked = np.zeros((T + 1, n, n), dtype=bool)
    blocked[:, 3, 2:5] = True
    tij = np.tile(np.array([[6, 6]]), (T + 1, 1))
    term = np.zeros((n, n))
    real = Model(blocked, tij, term, p_forward=0.9, discount=0.6, reward_target=20.0, reward_obstacle=-20.0,
                 reward_step=-1.0)
    ints = Model(blocked, tij, term, p_forward=0.9, discount=0.6, reward_target=20, reward_obstacle=-20,
                 reward_step=-1)
    for solve in (solve_fast, solve_fast_numpy, solve_fast_heading, solve_policy_iteration):
        np.testing.assert_array_equal(solve(ints).value, solve(real).value, err_msg=solve.__name__)
    km = KinematicModel(blocked, blocked[0], tij, term, None, reward_target=20, reward_obstacle=-20, reward_step=-1)
    assert all(type(getattr(km, f)) is float for f in ("reward_target", "reward_obstacle", "reward_step",
                                                       "p_forward", "discount"))
