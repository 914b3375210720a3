"""The time-space MDP of the paper (Sec. 3.2, Fig. 5-6, Eq. 11-21, Appendix B) and its two solvers.

Model. A state is (cell, t) with cell (i, j) of the grid and t = 0..T the layer (t * step_s after the plan's
start). Action k in 0..7 heads k * 45 deg from +x toward +y (k = 0 is +x, k = 2 is +y); it moves one cell
to the neighbour in its heading with probability ``p_forward`` and into the neighbours of the two adjacent
headings with (1 - p_forward) / 2 each (Fig. 6), and always advances one layer. The reward is collected on
entering the cell at layer t + 1:

* off the grid or a blocked (cell, t + 1): ``reward_obstacle`` (-U), absorbing (the episode ends; absorbing
  obstacles and the grid edge as an obstacle are not in the paper: docs/design-notes.md);
* the target's cell at layer t + 1: ``reward_target`` (+U), absorbing;
* otherwise ``reward_step`` and the episode continues from (cell', t + 1), discounted by ``discount``.

At the horizon layer T the value is a selectable terminal value (:class:`TerminalValue`): zero (zero value at the
finite horizon; the paper's horizon is infinite, it has none),
U * discount ** (Euclidean distance to the target in cells), or U * discount ** (shortest 8-connected path
length over the static grid), which has no local minima by construction.

Solvers (same model, same answer):

* :func:`solve_fast`: backward induction over the layers, exact on this time-expanded DAG: V_T is given and
  V_t(c) = max_a sum_k P_k [r_k + gamma V_{t+1}(c_k)] (Eq. 15-16, 20). Compiled with numba, the eight
  neighbours unrolled over a padded copy of the next layer (padding = off-grid = obstacle), float64 values,
  int8 policy (T, nx, ny). :func:`solve_fast_numpy` is the same sweep in numpy (for tests and the benchmark).
* :func:`solve_policy_iteration`: Appendix B as written on the flattened MDP (all (cell, t) plus one
  absorbing "done" state): policy evaluation by sweeps until the largest change is below theta, then greedy
  policy improvement, until the policy is stable. Slow, the reference.

Ties in argmax go to the lowest action index in both solvers.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit

from uavcosim.scenario import PlannerSpec, TerminalValue

__all__ = [
    "N_ACTIONS",
    "DI",
    "DJ",
    "Model",
    "Solution",
    "FlatMDP",
    "terminal_values",
    "bfs_steps",
    "solve_fast",
    "solve_fast_numpy",
    "solve_policy_iteration",
    "solve_fast_heading",
    "flatten",
    "q_values",
    "heading_to_action",
    "policy_iteration_flat",
]

N_ACTIONS = 8
DI = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int64)   # x step of action k (heading k * 45 deg)
DJ = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)   # y step


def heading_to_action(heading_rad: float) -> int:
    """The action whose heading (k * 45 deg from +x toward +y) is nearest to ``heading_rad``."""
    return int(round(heading_rad / (math.pi / 4.0))) % N_ACTIONS


_REAL_FIELDS = ("p_forward", "discount", "reward_target", "reward_obstacle", "reward_step")


def as_floats(model: object) -> None:
    """Store a model's probability, discount and rewards as floats (a frozen dataclass, in place).

    Built with integer rewards, the compiled solvers were specialised on integers and their value arithmetic
    truncated (up to 1.4 in V on a 7x7 grid); as floats every solver computes the same values.

    Args:
        model: a :class:`Model` or a kinematic model.
    """
    for name in _REAL_FIELDS:
        object.__setattr__(model, name, float(getattr(model, name)))


@dataclass(frozen=True, eq=False)
class Model:
    """One time-expanded MDP: occupancy per layer, the target cell per layer, terminal values, rewards."""

    blocked: np.ndarray      # (T+1, nx, ny) bool
    target_ij: np.ndarray    # (T+1, 2) int64, -1 where the target is off the grid
    terminal: np.ndarray     # (nx, ny) float64, V at layer T
    p_forward: float = 0.9
    discount: float = 0.6
    reward_target: float = 20.0
    reward_obstacle: float = -20.0
    reward_step: float = -1e-10

    def __post_init__(self) -> None:
        as_floats(self)

    @property
    def horizon(self) -> int:
        return self.blocked.shape[0] - 1

    @property
    def shape(self) -> tuple[int, int]:
        return (self.blocked.shape[1], self.blocked.shape[2])

    @property
    def n_state_actions(self) -> int:
        """Decision state-actions: T * nx * ny * 8."""
        return self.horizon * self.shape[0] * self.shape[1] * N_ACTIONS

    @classmethod
    def from_spec(cls, blocked: np.ndarray, target_ij: np.ndarray, terminal: np.ndarray,
                  spec: PlannerSpec) -> Model:
        return cls(blocked=blocked, target_ij=target_ij, terminal=terminal, p_forward=spec.p_forward,
                   discount=spec.discount, reward_target=spec.reward_target,
                   reward_obstacle=spec.reward_obstacle, reward_step=spec.reward_step)


@dataclass(frozen=True, eq=False)
class Solution:
    """Values (T+1, nx, ny) float64 (layer T = terminal), policy (T, nx, ny) int8, solver, iterations."""

    value: np.ndarray
    policy: np.ndarray
    solver: str
    iterations: int = 0
    solve_ms: float = 0.0


# --------------------------------------------------------------------------- terminal values


@njit(cache=True)
def _bfs(free: np.ndarray, ti: int, tj: int) -> np.ndarray:
    nx, ny = free.shape
    dist = np.full((nx, ny), -1, dtype=np.int32)
    qi = np.empty(nx * ny, dtype=np.int32)
    qj = np.empty(nx * ny, dtype=np.int32)
    head = 0
    tail = 0
    dist[ti, tj] = 0
    qi[tail] = ti
    qj[tail] = tj
    tail += 1
    while head < tail:
        i = qi[head]
        j = qj[head]
        head += 1
        d = dist[i, j] + 1
        for di in range(-1, 2):
            for dj in range(-1, 2):
                if di == 0 and dj == 0:
                    continue
                a = i + di
                b = j + dj
                if 0 <= a < nx and 0 <= b < ny and free[a, b] and dist[a, b] < 0:
                    dist[a, b] = d
                    qi[tail] = a
                    qj[tail] = b
                    tail += 1
    return dist


def bfs_steps(static_blocked: np.ndarray, target_ij: tuple[int, int]) -> np.ndarray:
    """Fewest moves (8-connected, one per layer) from each cell to the target over free cells; -1 unreachable."""
    free = ~np.asarray(static_blocked, dtype=bool)
    return _bfs(np.ascontiguousarray(free), int(target_ij[0]), int(target_ij[1]))


def terminal_values(kind: TerminalValue, static_blocked: np.ndarray, target_ij: tuple[int, int],
                    reward_target: float, discount: float) -> np.ndarray:
    """V at the horizon layer (nx, ny): zero, U * discount**d_euclid, or U * discount**d_path (0 unreachable)."""
    nx, ny = static_blocked.shape
    ti, tj = int(target_ij[0]), int(target_ij[1])
    if kind is TerminalValue.ZERO or ti < 0:
        return np.zeros((nx, ny))
    if kind is TerminalValue.EUCLIDEAN:
        d = np.hypot(np.arange(nx)[:, None] - ti, np.arange(ny)[None, :] - tj)
        return reward_target * discount**d
    if kind is TerminalValue.COST_TO_GO:
        steps = bfs_steps(static_blocked, (ti, tj))
        return np.where(steps >= 0, reward_target * discount ** np.maximum(steps, 0).astype(float), 0.0)
    raise ValueError(f"unknown terminal value {kind!r}")


# --------------------------------------------------------------------------- fast solver (numba)


@njit(cache=True)
def _fill_entry(R: np.ndarray, blocked_next: np.ndarray, V_next: np.ndarray, ti: int, tj: int,
                r_tgt: float, r_obs: float, r_step: float, gamma: float) -> None:
    """Padded entry rewards of layer t+1: R[i+1, j+1] = reward (+ discounted value) of entering (i, j)."""
    nx, ny = blocked_next.shape
    for i in range(nx):
        for j in range(ny):
            if blocked_next[i, j]:
                R[i + 1, j + 1] = r_obs
            else:
                R[i + 1, j + 1] = r_step + gamma * V_next[i, j]
    if ti >= 0 and not blocked_next[ti, tj]:
        R[ti + 1, tj + 1] = r_tgt


@njit(cache=True)
def _backward(blocked: np.ndarray, target_ij: np.ndarray, terminal: np.ndarray, p: float, q: float,
              r_tgt: float, r_obs: float, r_step: float, gamma: float, V: np.ndarray, pol: np.ndarray) -> None:
    n_layers, nx, ny = blocked.shape
    T = n_layers - 1
    V[T] = terminal
    R = np.full((nx + 2, ny + 2), r_obs)
    for t in range(T - 1, -1, -1):
        _fill_entry(R, blocked[t + 1], V[t + 1], target_ij[t + 1, 0], target_ij[t + 1, 1],
                    r_tgt, r_obs, r_step, gamma)
        Vt = V[t]
        Pt = pol[t]
        for i in range(nx):
            I = i + 1
            for j in range(ny):
                J = j + 1
                r0 = R[I + 1, J]
                r1 = R[I + 1, J + 1]
                r2 = R[I, J + 1]
                r3 = R[I - 1, J + 1]
                r4 = R[I - 1, J]
                r5 = R[I - 1, J - 1]
                r6 = R[I, J - 1]
                r7 = R[I + 1, J - 1]
                best = p * r0 + q * (r7 + r1)
                a = 0
                v = p * r1 + q * (r0 + r2)
                if v > best:
                    best = v
                    a = 1
                v = p * r2 + q * (r1 + r3)
                if v > best:
                    best = v
                    a = 2
                v = p * r3 + q * (r2 + r4)
                if v > best:
                    best = v
                    a = 3
                v = p * r4 + q * (r3 + r5)
                if v > best:
                    best = v
                    a = 4
                v = p * r5 + q * (r4 + r6)
                if v > best:
                    best = v
                    a = 5
                v = p * r6 + q * (r5 + r7)
                if v > best:
                    best = v
                    a = 6
                v = p * r7 + q * (r6 + r0)
                if v > best:
                    best = v
                    a = 7
                Vt[i, j] = best
                Pt[i, j] = a


def _allocate(model: Model) -> tuple[np.ndarray, np.ndarray]:
    T = model.horizon
    nx, ny = model.shape
    return np.empty((T + 1, nx, ny), dtype=np.float64), np.empty((T, nx, ny), dtype=np.int8)


def solve_fast(model: Model, out: tuple[np.ndarray, np.ndarray] | None = None) -> Solution:
    """Exact backward induction, compiled (numba). ``out`` = (value, policy) buffers to reuse, optional."""
    t0 = time.perf_counter()
    V, pol = out if out is not None else _allocate(model)
    q = 0.5 * (1.0 - model.p_forward)
    _backward(np.ascontiguousarray(model.blocked), np.ascontiguousarray(model.target_ij, dtype=np.int64),
              np.ascontiguousarray(model.terminal, dtype=np.float64), model.p_forward, q,
              model.reward_target, model.reward_obstacle, model.reward_step, model.discount, V, pol)
    return Solution(V, pol, "fast", iterations=1, solve_ms=(time.perf_counter() - t0) * 1e3)


@njit(cache=True)
def _backward_heading(blocked: np.ndarray, target_ij: np.ndarray, terminal: np.ndarray, p: float, q: float,
                      r_tgt: float, r_obs: float, r_step: float, gamma: float, V: np.ndarray,
                      pol: np.ndarray) -> None:
    n_layers, nx, ny = blocked.shape
    T = n_layers - 1
    for h in range(8):
        V[T, h] = terminal
    R = np.full((8, nx + 2, ny + 2), r_obs)     # R[a]: entering a cell of layer t+1 with heading a
    Q = np.empty(8)
    for t in range(T - 1, -1, -1):
        for a in range(8):
            _fill_entry(R[a], blocked[t + 1], V[t + 1, a], target_ij[t + 1, 0], target_ij[t + 1, 1],
                        r_tgt, r_obs, r_step, gamma)
        for i in range(nx):
            I = i + 1
            for j in range(ny):
                J = j + 1
                for a in range(8):
                    am = (a + 7) % 8
                    ap = (a + 1) % 8
                    Q[a] = (p * R[a, I + DI[a], J + DJ[a]]
                            + q * (R[a, I + DI[am], J + DJ[am]] + R[a, I + DI[ap], J + DJ[ap]]))
                for h in range(8):
                    best_a = (h + 7) % 8      # candidates h-1, h, h+1; ties to the lowest index
                    best = Q[best_a]
                    for a in (h, (h + 1) % 8):
                        if Q[a] > best or (Q[a] == best and a < best_a):
                            best = Q[a]
                            best_a = a
                    V[t, h, i, j] = best
                    pol[t, h, i, j] = best_a


def solve_fast_heading(model: Model) -> Solution:
    """Backward induction with the heading in the state: (cell, heading h, t), actions h-1, h, h+1 only.

    The heading is the last commanded action (Remark 4's |a1 - a2| <= 1 holds by construction). Entering a
    cell with action a sets the heading to a. Values (T+1, 8, nx, ny), policy (T, 8, nx, ny) int8. Costs
    8x the memory of :func:`solve_fast` and about 3x the arithmetic (24 state-actions per cell and layer).
    """
    t0 = time.perf_counter()
    T = model.horizon
    nx, ny = model.shape
    V = np.empty((T + 1, 8, nx, ny))
    pol = np.empty((T, 8, nx, ny), dtype=np.int8)
    _backward_heading(np.ascontiguousarray(model.blocked), np.ascontiguousarray(model.target_ij, dtype=np.int64),
                      np.ascontiguousarray(model.terminal, dtype=np.float64), model.p_forward,
                      0.5 * (1.0 - model.p_forward), model.reward_target, model.reward_obstacle,
                      model.reward_step, model.discount, V, pol)
    return Solution(V, pol, "fast-heading", iterations=1, solve_ms=(time.perf_counter() - t0) * 1e3)


def solve_fast_numpy(model: Model) -> Solution:
    """The same backward induction vectorised with numpy (one layer at a time); same arithmetic order."""
    t0 = time.perf_counter()
    V, pol = _allocate(model)
    T = model.horizon
    nx, ny = model.shape
    p, q, g = model.p_forward, 0.5 * (1.0 - model.p_forward), model.discount
    V[T] = model.terminal
    R = np.full((nx + 2, ny + 2), model.reward_obstacle)
    Q = np.empty((N_ACTIONS, nx, ny))
    for t in range(T - 1, -1, -1):
        inner = model.reward_step + g * V[t + 1]
        R[1:-1, 1:-1] = np.where(model.blocked[t + 1], model.reward_obstacle, inner)
        ti, tj = model.target_ij[t + 1]
        if ti >= 0 and not model.blocked[t + 1, ti, tj]:
            R[ti + 1, tj + 1] = model.reward_target
        r = [R[1 + DI[k]:1 + DI[k] + nx, 1 + DJ[k]:1 + DJ[k] + ny] for k in range(N_ACTIONS)]
        for a in range(N_ACTIONS):
            Q[a] = p * r[a] + q * (r[(a - 1) % 8] + r[(a + 1) % 8])
        pol[t] = np.argmax(Q, axis=0)
        V[t] = np.max(Q, axis=0)
    return Solution(V, pol, "fast-numpy", iterations=1, solve_ms=(time.perf_counter() - t0) * 1e3)


def q_values(model: Model, V: np.ndarray, t: int, i: int, j: int) -> np.ndarray:
    """Q(cell (i, j), layer t, a) for the eight actions (8,), from V of layer t + 1 (Eq. 20)."""
    T = model.horizon
    nx, ny = model.shape
    tn = t + 1
    ti, tj = model.target_ij[tn]
    r = np.empty(N_ACTIONS)
    for k in range(N_ACTIONS):
        a, b = i + DI[k], j + DJ[k]
        if not (0 <= a < nx and 0 <= b < ny) or model.blocked[tn, a, b]:
            r[k] = model.reward_obstacle
        elif a == ti and b == tj:
            r[k] = model.reward_target
        else:
            r[k] = model.reward_step + model.discount * V[tn, a, b]
    del T
    p, q = model.p_forward, 0.5 * (1.0 - model.p_forward)
    return np.array([p * r[a] + q * (r[(a - 1) % 8] + r[(a + 1) % 8]) for a in range(N_ACTIONS)])


# --------------------------------------------------------------------------- flattened MDP, policy iteration


@dataclass(frozen=True, eq=False)
class FlatMDP:
    """The time-expanded MDP flattened: S = (T+1) nx ny + 1 states (the last is the absorbing "done").

    State index s = t * nx * ny + i * ny + j. ``cols``/``probs`` (A, S, 3): successors and probabilities
    (entries may repeat the done state and have zero probability); ``reward`` (S, A): expected immediate reward.
    Layer-T states move to done with reward V_T (the terminal value); done loops with reward 0.
    """

    cols: np.ndarray
    probs: np.ndarray
    reward: np.ndarray
    discount: float
    n_layers: int
    shape: tuple[int, int]

    @property
    def n_states(self) -> int:
        return self.reward.shape[0]

    def transition_matrices(self) -> list[sp.csr_matrix]:
        """One (S, S) CSR matrix per action, duplicates summed, zeros dropped."""
        A, S, M = self.cols.shape
        mats = []
        for a in range(A):
            m = sp.csr_matrix((self.probs[a].ravel(), self.cols[a].ravel(), np.arange(0, M * S + 1, M)),
                              shape=(S, S))
            m.sum_duplicates()
            m.eliminate_zeros()
            mats.append(m)
        return mats

    def unflatten(self, v: np.ndarray) -> np.ndarray:
        nx, ny = self.shape
        return np.asarray(v)[: self.n_layers * nx * ny].reshape(self.n_layers, nx, ny)


def flatten(model: Model) -> FlatMDP:
    """Build the flattened MDP of ``model`` (vectorised)."""
    T = model.horizon
    nx, ny = model.shape
    N = nx * ny
    S = (T + 1) * N + 1
    done = S - 1
    p, q = model.p_forward, 0.5 * (1.0 - model.p_forward)
    cols = np.full((N_ACTIONS, S, 3), done, dtype=np.int64)
    probs = np.zeros((N_ACTIONS, S, 3))
    probs[:, T * N:, 0] = 1.0                      # layer T and done: to done with probability 1
    reward = np.zeros((S, N_ACTIONS))
    reward[T * N:(T + 1) * N, :] = model.terminal.reshape(N)[:, None]
    tt, ii, jj = np.meshgrid(np.arange(T), np.arange(nx), np.arange(ny), indexing="ij")
    tt, ii, jj = tt.ravel(), ii.ravel(), jj.ravel()
    src = tt * N + ii * ny + jj
    ti = model.target_ij[tt + 1, 0]
    tj = model.target_ij[tt + 1, 1]
    for a in range(N_ACTIONS):
        for slot, (k, w) in enumerate((((a - 1) % 8, q), (a, p), ((a + 1) % 8, q))):
            ni, nj = ii + DI[k], jj + DJ[k]
            on = (ni >= 0) & (ni < nx) & (nj >= 0) & (nj < ny)
            nic, njc = np.clip(ni, 0, nx - 1), np.clip(nj, 0, ny - 1)
            obs = ~on | model.blocked[tt + 1, nic, njc]
            tgt = ~obs & (nic == ti) & (njc == tj)
            r = np.where(obs, model.reward_obstacle, np.where(tgt, model.reward_target, model.reward_step))
            cols[a, src, slot] = np.where(obs | tgt, done, (tt + 1) * N + nic * ny + njc)
            probs[a, src, slot] = w
            reward[src, a] += w * r
    return FlatMDP(cols=cols, probs=probs, reward=reward, discount=model.discount, n_layers=T + 1,
                   shape=(nx, ny))


def policy_iteration_flat(flat: FlatMDP, theta: float = 1e-300, max_iter: int = 100_000,
                          initial_action: int = 0) -> tuple[np.ndarray, np.ndarray, int]:
    """Appendix B on any flattened MDP: returns (V (S,), policy (S,) int64, policy-improvement rounds).

    ``flat.cols``/``flat.probs`` (A, S, M): M successors per state and action (probabilities may carry extra
    discount factors, as the kinematic model's multi-layer moves do). Ties keep the current action (an action
    is replaced only when strictly better by more than 1e-14 relative), so the iteration cannot cycle.
    """
    A, S, M = flat.cols.shape
    g = flat.discount
    mats = flat.transition_matrices()
    rows = np.arange(S)
    pi = np.full(S, initial_action, dtype=np.int64)
    V = np.zeros(S)
    indptr = np.arange(0, M * S + 1, M)
    it = 0
    while True:
        it += 1
        P_pi = sp.csr_matrix((flat.probs[pi, rows].ravel(), flat.cols[pi, rows].ravel(), indptr), shape=(S, S))
        R_pi = flat.reward[rows, pi]
        while True:
            V_new = R_pi + g * (P_pi @ V)
            delta = float(np.max(np.abs(V_new - V)))
            V = V_new
            if delta < theta:
                break
        Q = np.empty((A, S))
        for a in range(A):
            Q[a] = flat.reward[:, a] + g * (mats[a] @ V)
        best = np.argmax(Q, axis=0)
        q_cur = Q[pi, rows]
        better = Q[best, rows] > q_cur + 1e-14 * np.abs(q_cur)
        if not better.any() or it >= max_iter:
            break
        pi = np.where(better, best, pi)
    return V, pi, it


def solve_policy_iteration(model: Model, theta: float = 1e-300, max_iter: int = 100_000,
                           flat: FlatMDP | None = None) -> Solution:
    """Policy iteration exactly as Appendix B, on the flattened MDP (the reference solver; slow).

    1. Initialisation: V = 0, pi = action 0 everywhere.
    2. Policy evaluation: repeat V(s) <- sum_s' P^pi [R + gamma V(s')] over all s (a synchronous sweep) until
       the largest change theta_k < ``theta``. The default 1e-300 means "until nothing changes": on the
       time-expanded DAG that happens after T + 1 sweeps, and it keeps the far-from-target values (as small
       as 20 * 0.6**d) exact instead of cutting them off at an absolute tolerance.
    3. Policy improvement: pi(s) <- argmax_a sum_s' P^a [R + gamma V(s')]; an action is replaced only when
       the new one is strictly better (by more than 1e-14 relative), so ties cannot make it cycle; stop when
       no action changed, else go to 2.
    """
    t0 = time.perf_counter()
    flat = flat if flat is not None else flatten(model)
    V, pi, it = policy_iteration_flat(flat, theta=theta, max_iter=max_iter)
    T = model.horizon
    value = flat.unflatten(V).copy()
    policy = flat.unflatten(pi)[:T].astype(np.int8)
    return Solution(value, policy, "policy-iteration", iterations=it,
                    solve_ms=(time.perf_counter() - t0) * 1e3)
