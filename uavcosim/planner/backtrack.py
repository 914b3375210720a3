"""Path extraction from the MDP policy: plain greedy rollout, or backtracking (our search, built from Remark 4's
two conditions; the paper's Appendix C is only the caption of Fig. 16).

Both start at the current state (cell, layer 0). Step n goes from layer n to layer n + 1.

Backtracking (Remark 4's conditions 1 and 2, plus check 3 of ours): before each step the candidate action must satisfy

1. heading continuity: it differs from the previous action by at most one 45 deg step, cyclically (the first
   step: within one step of the action nearest to the vehicle's current heading);
2. the cell entered is free at the layer it is entered (and on the grid);
3. the cell was not visited before on the path (no revisits).

The candidates are tried in order of Q (recomputed from V of the next layer; no Q table is stored), ties
broken by the Euclidean distance from the entered cell to the target and then by the smaller turn (a
tie-break Remark 4 does not have). When no
candidate is admissible the search backs up one step and tries that step's next candidate (depth-first,
recursive in effect). A global set of tried (cell entered, action) pairs bounds the search to at most
8 nx ny expansions, so it stays linear in the grid. When the search backs up past the start, no admissible
path exists and that is reported with the deepest partial path found.

Beyond the last layer T the search may continue (``max_steps`` > T) with a stationary heuristic: layer T's
occupancy and target cell, and Q from the terminal value V_T. A path ends when it enters the target's cell of
the layer at which it is entered.

Greedy rollout (no backtracking): follow pi(cell, n) from the table (beyond T: argmax of the heuristic Q,
ties as above); no checks. It stops when it reaches the target, when the policy drives it off the grid or into
a blocked cell ("stall"), or when it revisits a cell beyond the horizon (a certain cycle); a path that revisited
cells without reaching the target is reported as "oscillation".
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from uavcosim.planner.mdp import DI, DJ, Model

__all__ = ["PlanStatus", "Extraction", "extract_path"]


class PlanStatus(enum.Enum):
    """How a path extraction ended."""

    REACHED = "reached"                        # the path enters the target cell
    OSCILLATION = "oscillation"                # greedy rollout revisited cells (back and forth) without reaching
    STALL = "stall"                            # greedy rollout: the policy drives into a blocked cell / off the grid
    NO_ADMISSIBLE_PATH = "no-admissible-path"  # backtracking exhausted every admissible branch
    HORIZON = "horizon"                        # the step limit ended an admissible path short of the target
    OFF_GRID = "off-grid"                      # the vehicle is outside the planner grid: no plan

    def __str__(self) -> str:
        return self.value


_CODES = (PlanStatus.REACHED, PlanStatus.OSCILLATION, PlanStatus.STALL, PlanStatus.NO_ADMISSIBLE_PATH,
          PlanStatus.HORIZON)


@dataclass(frozen=True, eq=False)
class Extraction:
    """The extracted path: cells (N+1, 2) including the start, actions (N,), status, whether it revisits."""

    cells: np.ndarray
    actions: np.ndarray
    status: PlanStatus
    revisited: bool
    expansions: int

    @property
    def reached(self) -> bool:
        return self.status is PlanStatus.REACHED


@njit(cache=True)
def _q_of(blocked, target_ij, V, T, p, q, r_tgt, r_obs, r_step, gamma, n, i, j, a):
    """Q of action a at (i, j) on step n (layer n -> min(n+1, T)); beyond T from V_T (stationary heuristic).

    V is (T+1, H, nx, ny): H = 1, or H = 8 when the heading is part of the state (entering with heading a).
    """
    nx = blocked.shape[1]
    ny = blocked.shape[2]
    tn = min(n + 1, T)
    ti = target_ij[tn, 0]
    tj = target_ij[tn, 1]
    total = 0.0
    for s in range(3):
        k = (a + s - 1) % 8
        w = p if s == 1 else q
        ci = i + DI[k]
        cj = j + DJ[k]
        if ci < 0 or ci >= nx or cj < 0 or cj >= ny or blocked[tn, ci, cj]:
            r = r_obs
        elif ci == ti and cj == tj:
            r = r_tgt
        else:
            r = r_step + gamma * V[tn, a if V.shape[1] == 8 else 0, ci, cj]
        total += w * r
    return total


@njit(cache=True)
def _dist_key(target_ij, T, n, ci, cj):
    tn = min(n + 1, T)
    ti = target_ij[tn, 0]
    if ti < 0:
        return 0.0
    dx = ci - ti
    dy = cj - target_ij[tn, 1]
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def _order(blocked, target_ij, V, T, p, q, r_tgt, r_obs, r_step, gamma, n, i, j, prev, acts, nacts, out):
    """Sort candidate actions acts[:nacts] by (-Q, distance to target, turn) into out[:nacts]."""
    keys_q = np.empty(nacts)
    keys_d = np.empty(nacts)
    keys_t = np.empty(nacts, dtype=np.int64)
    for m in range(nacts):
        a = acts[m]
        keys_q[m] = -_q_of(blocked, target_ij, V, T, p, q, r_tgt, r_obs, r_step, gamma, n, i, j, a)
        keys_d[m] = _dist_key(target_ij, T, n, i + DI[a], j + DJ[a])
        d = abs(a - prev) % 8
        keys_t[m] = min(d, 8 - d) if prev >= 0 else 0
        out[m] = a
    # insertion sort (nacts <= 8)
    for m in range(1, nacts):
        m2 = m
        while m2 > 0:
            x, y = m2 - 1, m2
            swap = False
            if keys_q[y] < keys_q[x]:
                swap = True
            elif keys_q[y] == keys_q[x]:
                if keys_d[y] < keys_d[x]:
                    swap = True
                elif keys_d[y] == keys_d[x] and keys_t[y] < keys_t[x]:
                    swap = True
            if not swap:
                break
            keys_q[x], keys_q[y] = keys_q[y], keys_q[x]
            keys_d[x], keys_d[y] = keys_d[y], keys_d[x]
            keys_t[x], keys_t[y] = keys_t[y], keys_t[x]
            out[x], out[y] = out[y], out[x]
            m2 -= 1


@njit(cache=True)
def _candidates(prev, continuity, acts):
    """Fill ``acts`` with the actions check (1) admits after ``prev`` (all 8 without it); returns how many."""
    if continuity:
        for m in range(3):
            acts[m] = (prev + m - 1) % 8
        return 3
    for m in range(8):
        acts[m] = m
    return 8


@njit(cache=True)
def _backtrack(blocked, target_ij, V, p, q, r_tgt, r_obs, r_step, gamma, i0, j0, a0, max_steps, continuity,
               path_i, path_j, path_a, best_i, best_j, best_a):
    """Depth-first search with checks (1)-(3). Returns (status code, length, best length, expansions)."""
    T = blocked.shape[0] - 1
    nx = blocked.shape[1]
    ny = blocked.shape[2]
    on_path = np.zeros((nx, ny), dtype=np.bool_)
    tried = np.zeros((nx, ny, 8), dtype=np.bool_)
    cand = np.empty((max_steps + 1, 8), dtype=np.int64)
    ncand = np.zeros(max_steps + 1, dtype=np.int64)
    nxt = np.zeros(max_steps + 1, dtype=np.int64)
    acts = np.empty(8, dtype=np.int64)
    path_i[0] = i0
    path_j[0] = j0
    path_a[0] = a0
    on_path[i0, j0] = True
    best_len = 0
    best_i[0] = i0
    best_j[0] = j0
    best_a[0] = a0
    expansions = 0
    n = 0
    # candidates of depth 0
    na = _candidates(a0, continuity, acts)
    _order(blocked, target_ij, V, T, p, q, r_tgt, r_obs, r_step, gamma, 0, i0, j0, a0, acts, na, cand[0])
    ncand[0] = na
    nxt[0] = 0
    while True:
        if nxt[n] < ncand[n]:
            a = cand[n, nxt[n]]
            nxt[n] += 1
            ci = path_i[n] + DI[a]
            cj = path_j[n] + DJ[a]
            tn = min(n + 1, T)
            if ci < 0 or ci >= nx or cj < 0 or cj >= ny:
                continue
            is_target = ci == target_ij[tn, 0] and cj == target_ij[tn, 1]
            # never revisit a cell, except to enter the target (a target still in the start cell)
            if blocked[tn, ci, cj] or (on_path[ci, cj] and not is_target) or tried[ci, cj, a]:
                continue
            tried[ci, cj, a] = True
            expansions += 1
            n += 1
            path_i[n] = ci
            path_j[n] = cj
            path_a[n] = a
            on_path[ci, cj] = True
            if n > best_len:
                best_len = n
                for m in range(n + 1):
                    best_i[m] = path_i[m]
                    best_j[m] = path_j[m]
                    best_a[m] = path_a[m]
            if is_target:
                return 0, n, best_len, expansions
            if n >= max_steps:
                return 4, n, best_len, expansions
            na = _candidates(a, continuity, acts)
            _order(blocked, target_ij, V, T, p, q, r_tgt, r_obs, r_step, gamma, n, ci, cj, a, acts, na, cand[n])
            ncand[n] = na
            nxt[n] = 0
        else:
            if n == 0:
                return 3, 0, best_len, expansions
            on_path[path_i[n], path_j[n]] = False
            n -= 1


@njit(cache=True)
def _greedy(blocked, target_ij, V, policy, p, q, r_tgt, r_obs, r_step, gamma, i0, j0, a0, max_steps,
            path_i, path_j, path_a):
    """Plain rollout of the policy. Returns (status code, length, revisited)."""
    T = blocked.shape[0] - 1
    nx = blocked.shape[1]
    ny = blocked.shape[2]
    seen = np.zeros((nx, ny), dtype=np.bool_)
    path_i[0] = i0
    path_j[0] = j0
    path_a[0] = -1
    seen[i0, j0] = True
    revisited = False
    acts = np.arange(8)
    order = np.empty(8, dtype=np.int64)
    heading = policy.shape[1] == 8
    h = a0
    i = i0
    j = j0
    for n in range(max_steps):
        if n < T:
            a = policy[n, h if heading else 0, i, j]
        elif heading:
            for m in range(3):
                acts[m] = (h + m - 1) % 8
            _order(blocked, target_ij, V, T, p, q, r_tgt, r_obs, r_step, gamma, n, i, j, h, acts, 3, order)
            a = order[0]
        else:
            _order(blocked, target_ij, V, T, p, q, r_tgt, r_obs, r_step, gamma, n, i, j, -1, acts, 8, order)
            a = order[0]
        h = a
        ci = i + DI[a]
        cj = j + DJ[a]
        tn = min(n + 1, T)
        if ci < 0 or ci >= nx or cj < 0 or cj >= ny or blocked[tn, ci, cj]:
            return 2, n, revisited
        path_i[n + 1] = ci
        path_j[n + 1] = cj
        path_a[n + 1] = a
        if ci == target_ij[tn, 0] and cj == target_ij[tn, 1]:
            return 0, n + 1, revisited
        if seen[ci, cj]:
            revisited = True
            if n + 1 > T:
                return 1, n + 1, revisited
        seen[ci, cj] = True
        i = ci
        j = cj
    return (1 if revisited else 4), max_steps, revisited


@njit(cache=True)
def _action_between(di, dj):
    for c in range(8):
        if DI[c] == di and DJ[c] == dj:
            return c
    return -1


@njit(cache=True)
def _shortcut(blocked, target_ij, cells_i, cells_j, acts, n, a0, reached, out_i, out_j, out_a):
    """Straighten the path a depth-first search returns (string pulling along the 8 headings).

    From each kept cell k, replace the sub-path up to the farthest later path cell m that lies on a straight
    line from k along one of the 8 headings by that straight run of L <= m - k moves, when: the run's heading
    is within one 45 deg step of the action before k and of the action leaving m; every run cell is on the
    grid, free at the layer it is now entered, and on no other kept or later cell of the path; every later
    cell, now entered L - (m - k) layers earlier, is still free then; and the target is still entered at its
    layer. Checks (1)-(3) (Remark 4's two and the no-revisit check) therefore hold
    on the result. Returns the new length.
    """
    T = blocked.shape[0] - 1
    nx = blocked.shape[1]
    ny = blocked.shape[2]
    used = np.zeros((nx, ny), dtype=np.int64)     # how many cells of (kept prefix + remaining old path) are here
    for r in range(n + 1):
        used[cells_i[r], cells_j[r]] += 1
    out_i[0] = cells_i[0]
    out_j[0] = cells_j[0]
    out_a[0] = a0
    k = 0        # old index of the last kept cell
    m_new = 0    # its new index
    while k < n:
        prev = out_a[m_new]
        best_m = -1
        best_a = -1
        best_len = 0
        for m in range(n, k + 1, -1):
            di = cells_i[m] - cells_i[k]
            dj = cells_j[m] - cells_j[k]
            L = max(abs(di), abs(dj))
            if L == 0 or L > m - k or not (di == 0 or dj == 0 or abs(di) == abs(dj)):
                continue
            a = _action_between(di // L, dj // L)
            d = abs(a - prev) % 8
            if min(d, 8 - d) > 1:
                continue
            if m < n:
                d = abs(acts[m + 1] - a) % 8
                if min(d, 8 - d) > 1:
                    continue
            ok = True
            # the old cells k+1..m-1 leave the path: run cells may reuse them, nothing else
            for r in range(k + 1, m):
                used[cells_i[r], cells_j[r]] -= 1
            for s in range(1, L):
                ci = cells_i[k] + s * DI[a]
                cj = cells_j[k] + s * DJ[a]
                if used[ci, cj] > 0 or blocked[min(m_new + s, T), ci, cj]:
                    ok = False
                    break
            shift = (m - k) - L
            if ok:
                for r in range(m, n + 1):
                    if blocked[min(r - (k - m_new) - shift, T), cells_i[r], cells_j[r]]:
                        ok = False
                        break
            if ok and reached:
                layer = min(n - (k - m_new) - shift, T)
                if target_ij[layer, 0] != cells_i[n] or target_ij[layer, 1] != cells_j[n]:
                    ok = False
            if ok:
                best_m = m
                best_a = a
                best_len = L
                break
            for r in range(k + 1, m):
                used[cells_i[r], cells_j[r]] += 1
        if best_m < 0:
            m_new += 1
            out_i[m_new] = cells_i[k + 1]
            out_j[m_new] = cells_j[k + 1]
            out_a[m_new] = acts[k + 1]
            k += 1
            continue
        for s in range(1, best_len + 1):
            m_new += 1
            out_i[m_new] = cells_i[k] + s * DI[best_a]
            out_j[m_new] = cells_j[k] + s * DJ[best_a]
            out_a[m_new] = best_a
            if s < best_len:
                used[out_i[m_new], out_j[m_new]] += 1
        k = best_m
    return m_new


def extract_path(model: Model, value: np.ndarray, policy: np.ndarray, start_ij: tuple[int, int],
                 start_action: int, backtracking: bool, max_steps: int | None = None,
                 continuity: bool = True, shortcut: bool = True, *, heading_in_state: bool = False) -> Extraction:
    """Extract the path from ``start_ij`` at layer 0 (see the module docstring).

    ``value`` (T+1, nx, ny) and ``policy`` (T, nx, ny), or, with ``heading_in_state``, with a heading axis after
    the layer axis: (T+1, 8, nx, ny) / (T, 8, nx, ny) (the caller says which layout it solved; a shape that does
    not match it is a ValueError). ``max_steps``: longest path in steps;
    default T + nx * ny (continue beyond the horizon with the terminal value as heuristic). Pass T to stop
    at the horizon. ``continuity``: check (1) (backtracking only). ``shortcut``: remove the detours a
    depth-first search leaves in its path (backtracking only; every shortcut keeps checks (1)-(3)).
    """
    T = model.horizon
    nx, ny = model.shape
    steps = T + nx * ny if max_steps is None else int(max_steps)
    if steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {steps}")
    i0, j0 = int(start_ij[0]), int(start_ij[1])
    if not (0 <= i0 < nx and 0 <= j0 < ny):
        raise ValueError(f"start cell {start_ij} is off the {nx}x{ny} grid")
    pi = np.empty(steps + 1, dtype=np.int64)
    pj = np.empty(steps + 1, dtype=np.int64)
    pa = np.empty(steps + 1, dtype=np.int64)
    want = 4 if heading_in_state else 3
    if value.ndim != want or policy.ndim != want or (heading_in_state and (value.shape[1], policy.shape[1]) != (8, 8)):
        raise ValueError(f"extract_path: heading_in_state={heading_in_state} needs value (T+1{', 8' * heading_in_state}"
                         f", nx, ny) and policy (T{', 8' * heading_in_state}, nx, ny); got {value.shape}, "
                         f"{policy.shape}")
    val4 = value if heading_in_state else value[:, None, :, :]   # the kernels take one heading axis: H = 8 or 1
    pol4 = policy if heading_in_state else policy[:, None, :, :]
    args = (np.ascontiguousarray(model.blocked), np.ascontiguousarray(model.target_ij, dtype=np.int64),
            np.ascontiguousarray(val4), model.p_forward, 0.5 * (1.0 - model.p_forward), model.reward_target,
            model.reward_obstacle, model.reward_step, model.discount)
    if backtracking:
        bi = np.empty(steps + 1, dtype=np.int64)
        bj = np.empty(steps + 1, dtype=np.int64)
        ba = np.empty(steps + 1, dtype=np.int64)
        code, n, best, expansions = _backtrack(*args, i0, j0, int(start_action) % 8, steps, continuity,
                                               pi, pj, pa, bi, bj, ba)
        if code == 3:   # no admissible path: hand back the deepest admissible partial path
            pi, pj, pa, n = bi, bj, ba, best
        if shortcut and n > 1:
            oi = np.empty(n + 1, dtype=np.int64)
            oj = np.empty(n + 1, dtype=np.int64)
            oa = np.empty(n + 1, dtype=np.int64)
            n = _shortcut(args[0], args[1], pi, pj, pa, n, int(start_action) % 8, code == 0, oi, oj, oa)
            pi, pj, pa = oi, oj, oa
        revisited = False
    else:
        code, n, revisited = _greedy(*args[:3], np.ascontiguousarray(pol4), *args[3:], i0, j0,
                                     int(start_action) % 8, steps, pi, pj, pa)
        expansions = n
    cells = np.stack([pi[: n + 1], pj[: n + 1]], axis=1)
    return Extraction(cells=cells, actions=pa[1: n + 1].copy(), status=_CODES[code], revisited=bool(revisited),
                      expansions=int(expansions))
