"""The kinematic time-space MDP: (cell, heading, layer) states, flyable primitives, solved exactly.

This is the paper's time-space MDP (Sec. 3.2, Eq. 11-21) with a motion model the aircraft can fly
(``docs/planner.md``, "The kinematic model"; the departures are listed in ``docs/design-notes.md``):

* state (i, j, h, t): cell (i, j), heading h * 45 deg, layer t (t * step_s after the plan's start);
* actions: the five primitives of heading h (:mod:`uavcosim.planner.primitives`): R (+45 deg turn), SR
  (sidestep one cell toward +psi), S (straight), SL, L (-45 deg turn), all on radii >= R_min;
* stochastic transitions adapted from the paper's (Fig. 6: "the UAV moves toward the front grid with 0.9 probability ...
  the movement may lead to the UAV stepping into both sideward grids"): the primitive lands in its end cell with
  probability ``p_forward`` and in each of that cell's two sideward neighbours (perpendicular to the end heading:
  (0, +-1) on an axis heading, (-+1, +-1) on a diagonal) with (1 - p_forward) / 2, with the same heading; a
  sideward landing in a blocked or off-grid cell is an obstacle;
* time on the aircraft's clock: a primitive of d layers (d = length / (V step_s), 1.414 for a diagonal
  step, 5.53 for a turn at 30 m/s) lands floor(d) layers later with probability 1 - frac(d) and one layer
  more with frac(d), so its expected duration is the true one; the discount is gamma per layer elapsed;
* rewards on the swept curve: ``reward_obstacle`` (absorbing) when any cell the primitive passes is blocked at
  the layer it is passed (or off the grid), else ``reward_target`` (absorbing) when it passes the target's cell
  of that layer, else ``reward_step`` per layer flown, discounted as the layers elapse (:func:`step_reward`);
* beyond the horizon layer T the value is the terminal value (layers > T repeat it).

:func:`solve_kinematic` is exact backward induction over the layers (compiled); :func:`solve_kinematic_pi`
is Appendix B's policy iteration on the same MDP flattened (the reference, for small instances).
:func:`extract_kinematic` rolls the policy out on the true clock: the path's time is the sum of the true
primitive durations and every lookup and occupancy check uses it (rounded to the nearest layer), so the plan
never runs ahead of the flight.
"""

from __future__ import annotations

import collections
import functools
import hashlib
import heapq
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit, prange

from uavcosim.planner.backtrack import PlanStatus
from uavcosim.planner.mdp import FlatMDP, Solution, as_floats, policy_iteration_flat
from uavcosim.planner.primitives import N_PRIMITIVES, TIE_ORDER, PrimitiveSet
from uavcosim.planner.threads import PARALLEL_MIN_STATES, parallel_slot, record_pace, solve_threads
from uavcosim.scenario import PlannerSpec, TerminalValue

__all__ = ["KinematicModel", "KinematicPath", "TailSolver", "solve_kinematic", "solve_kinematic_pi",
           "flatten_kinematic", "extract_kinematic", "kinematic_terminal_values", "static_masks", "layer_masks",
           "dynamic_masks", "sweep_groups", "q_kinematic", "warm_threaded_kernel"]


# --------------------------------------------------------------------------- masks of blocked / capturing moves


@njit(cache=True)
def step_reward(r_step: float, gamma: float, dur_layers: float) -> float:
    """The step reward of a primitive of ``dur_layers`` layers: ``r_step`` per layer flown, discounted as the layers
    elapse, r_step (1 - gamma^d) / (1 - gamma) (the sum over the layers 0 .. d - 1 for a whole d).

    Charged undiscounted as r_step d at the primitive's start, a 5.5-layer turn cost 5.5 r_step where the same
    seconds of straight flight cost 2.35 r_step at gamma = 0.6: with the default r_step = -1e-10 that difference
    outweighed the target's reward 20 gamma^T for any target more than about 37 s away, and the policy put every
    turn off as long as it could (a target 1 km away behind the vehicle was reached by a 3.5 km detour along the
    grid's edges). Discounted per layer, the step reward depends only on the time elapsed, as in the paper's grid
    MDP where every action lasts one layer (d = 1 gives r_step exactly).
    """
    return r_step * (1.0 - gamma ** dur_layers) / (1.0 - gamma)


@njit(cache=True)
def _static_masks(static, sweep_di, sweep_dj, sweep_start, sweep_len, out):
    nx, ny = static.shape
    H, B = sweep_start.shape
    for i in range(nx):
        for j in range(ny):
            m = np.uint64(0)
            for h in range(H):
                for b in range(B):
                    s0 = sweep_start[h, b]
                    for s in range(s0, s0 + sweep_len[h, b]):
                        a = i + sweep_di[s]
                        c = j + sweep_dj[s]
                        if a < 0 or a >= nx or c < 0 or c >= ny or static[a, c]:
                            m |= np.uint64(1) << np.uint64(h * B + b)
                            break
            out[i, j] = m


def static_masks(static: np.ndarray, ps: PrimitiveSet) -> np.ndarray:
    """(nx, ny) uint64: bit h*B+b set when primitive (h, b) from the cell sweeps a static-blocked or off-grid cell
    (B = 5 primitives, 8 headings: 40 bits)."""
    out = np.zeros(static.shape, dtype=np.uint64)
    _static_masks(np.ascontiguousarray(static, dtype=np.bool_), ps.sweep_di, ps.sweep_dj, ps.sweep_start,
                  ps.sweep_len, out)
    return out


@njit(cache=True, inline="always")
def _mark_cell(L, ci, cj, T, g_dl, g_di, g_dj, g_bits, max_dl, out):
    """Set, for the blocked (layer L, cell (ci, cj)), the bits of every (start layer, start cell) whose primitive
    sweeps it: the sweep offsets grouped by (layer, cell) offset (:func:`sweep_groups`), each group's bits at once.
    A mark at layer T also stands for the layers beyond T (occupancy is held at its last layer). Returns the
    highest start layer marked (-1 if none)."""
    n_layers, nx, ny = out.shape
    top = L if L < T else T + max_dl
    hi = -1
    for LL in range(L, top + 1):
        for g in range(g_dl.shape[0]):
            t = LL - g_dl[g]
            if t < 0 or t >= n_layers:
                continue
            i = ci - g_di[g]
            j = cj - g_dj[g]
            if 0 <= i < nx and 0 <= j < ny:
                out[t, i, j] |= g_bits[g]
                hi = max(hi, t)
    return hi


@njit(cache=True)
def _mark_layers(cells_t, cells_i, cells_j, T, g_dl, g_di, g_dj, g_bits, max_dl, out):
    """:func:`_mark_cell` for each listed (layer, cell)."""
    for n in range(cells_t.shape[0]):
        _mark_cell(cells_t[n], cells_i[n], cells_j[n], T, g_dl, g_di, g_dj, g_bits, max_dl, out)


@njit(cache=True)
def _mark_dynamic(blocked, static, T, g_dl, g_di, g_dj, g_bits, max_dl, out):
    """:func:`_mark_cell` for each cell of ``blocked`` (T+1, nx, ny) that ``static`` (nx, ny) does not block, found
    by one compiled scan (the same marks as listing the cells first: the bits are OR-ed, in any order). Returns
    (the last layer with such a cell, the last layer of ``out`` marked), -1 for none."""
    last_cell = -1
    last_mark = -1
    for L in range(blocked.shape[0]):
        bl = blocked[L]
        for ci in range(bl.shape[0]):
            for cj in range(bl.shape[1]):
                if bl[ci, cj] and not static[ci, cj]:
                    last_cell = L
                    last_mark = max(last_mark, _mark_cell(L, ci, cj, T, g_dl, g_di, g_dj, g_bits, max_dl, out))
    return last_cell, last_mark


@functools.lru_cache(maxsize=32)
def sweep_groups(ps: PrimitiveSet) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """The primitives' sweeps grouped by offset: (dl, di, dj) int64 and bits uint64 (G,), one entry per distinct
    (layer, cell) offset of a swept cell from its primitive's start, ``bits`` the OR of the primitives (bit h*B+b)
    that sweep it; and the largest layer offset. 195 groups for the 422 swept cells at 30 m/s, 25 deg and 30 m
    cells: a blocked cell marks each group once. Cached per primitive set (sets are kept per geometry)."""
    H, B = ps.sweep_start.shape
    groups: dict[tuple[int, int, int], int] = {}
    for h in range(H):
        for b in range(B):
            s0 = int(ps.sweep_start[h, b])
            for s in range(s0, s0 + int(ps.sweep_len[h, b])):
                key = (int(ps.sweep_dl[s]), int(ps.sweep_di[s]), int(ps.sweep_dj[s]))
                groups[key] = groups.get(key, 0) | (1 << (h * B + b))
    keys = sorted(groups)
    off = np.array(keys, dtype=np.int64).reshape(-1, 3)
    bits = np.array([groups[k] for k in keys], dtype=np.uint64)
    return (np.ascontiguousarray(off[:, 0]), np.ascontiguousarray(off[:, 1]), np.ascontiguousarray(off[:, 2]), bits,
            int(ps.sweep_dl.max()))


def layer_masks(cells_tij: np.ndarray, n_layers: int, shape: tuple[int, int], ps: PrimitiveSet) -> np.ndarray:
    """(T, nx, ny) uint64 masks of the primitives starting at (layer, cell) whose sweep passes one of
    ``cells_tij`` (n, 3) = (layer, i, j); T = n_layers - 1 (no decision at the last layer)."""
    T = n_layers - 1
    out = np.zeros((T, shape[0], shape[1]), dtype=np.uint64)
    c = np.asarray(cells_tij, dtype=np.int64).reshape(-1, 3)
    if len(c):
        _mark_layers(np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(c[:, 1]), np.ascontiguousarray(c[:, 2]),
                     T, *sweep_groups(ps), out)
    return out


def dynamic_masks(blocked: np.ndarray, static: np.ndarray, ps: PrimitiveSet) -> np.ndarray:
    """(T, nx, ny) uint64 masks of the primitives whose sweep passes a cell of ``blocked`` (T+1, nx, ny) that
    ``static`` (nx, ny) leaves free (the intruders' cells): :func:`layer_masks` of those cells, without listing
    them."""
    return _dynamic_masks(blocked, static, ps)[0]


def _dynamic_masks(blocked: np.ndarray, static: np.ndarray, ps: PrimitiveSet) -> tuple[np.ndarray, int, int]:
    """:func:`dynamic_masks`, and from the same scan the last layer of ``blocked`` with an intruder cell and the
    last layer of the masks marked (-1 for none): what :meth:`TailSolver.tail_layer` needs, without scanning
    the layers again."""
    T = blocked.shape[0] - 1
    out = np.zeros((T, blocked.shape[1], blocked.shape[2]), dtype=np.uint64)
    last_cell, last_mark = _mark_dynamic(np.ascontiguousarray(blocked, dtype=np.bool_),
                                         np.ascontiguousarray(static, dtype=np.bool_), T, *sweep_groups(ps), out)
    return out, int(last_cell), int(last_mark)


# --------------------------------------------------------------------------- the model


def kinematic_terminal_values(kind: TerminalValue, static: np.ndarray, target_ij: tuple[int, int],
                              reward_target: float, discount: float, axis_layers: float) -> np.ndarray:
    """V beyond the horizon (nx, ny): zero; U gamma^(straight-line time); or U gamma^(shortest path time).

    Times are in layers of flight: an axis cell takes ``axis_layers`` (cell_m / (V step_s)), a diagonal one
    sqrt(2) times that (the paper model's :func:`~uavcosim.planner.mdp.terminal_values` counts both as one).
    The shortest path is 8-connected over the free cells (Dijkstra); the heading is not part of it.
    """
    nx, ny = static.shape
    ti, tj = int(target_ij[0]), int(target_ij[1])
    if kind is TerminalValue.ZERO or ti < 0:
        return np.zeros((nx, ny))
    if kind is TerminalValue.EUCLIDEAN:
        d = np.hypot(np.arange(nx)[:, None] - ti, np.arange(ny)[None, :] - tj) * axis_layers
        return reward_target * discount**d
    if kind is TerminalValue.COST_TO_GO:
        d = _shortest_times(np.ascontiguousarray(~np.asarray(static, dtype=bool)), ti, tj, float(axis_layers))
        return np.where(np.isfinite(d), reward_target * discount ** np.where(np.isfinite(d), d, 0.0), 0.0)
    raise ValueError(f"unknown terminal value {kind!r}")


_SHORTEST: collections.OrderedDict[tuple, np.ndarray] = collections.OrderedDict()
SHORTEST_CACHE_SIZE = 8
"""Shortest-time fields kept: a replan with the same static world and target cell (most of them) reuses one."""


def _shortest_times(free: np.ndarray, ti: int, tj: int, axis: float) -> np.ndarray:
    """:func:`_dijkstra`, kept for the last :data:`SHORTEST_CACHE_SIZE` (free cells, target, axis time): a pure
    function, and the largest part of a re-solve after the backward induction. Read-only."""
    key = (hashlib.blake2b(free.tobytes(), digest_size=16).digest(), free.shape, ti, tj, axis)
    hit = _SHORTEST.get(key)
    if hit is not None:
        _SHORTEST.move_to_end(key)
        return hit
    d = _dijkstra(free, ti, tj, axis)
    d.flags.writeable = False
    _SHORTEST[key] = d
    while len(_SHORTEST) > SHORTEST_CACHE_SIZE:
        _SHORTEST.popitem(last=False)
    return d


@njit(cache=True)
def _dijkstra(free: np.ndarray, ti: int, tj: int, axis: float) -> np.ndarray:
    """Shortest 8-connected flight times (layers) from every free cell to (ti, tj); inf where unreachable.
    Compiled (numba's heapq on (time, i, j) tuples, the same order as Python's): 32-36 ms a 120² field in Python,
    1.7 ms compiled."""
    nx, ny = free.shape
    dist = np.full((nx, ny), np.inf)
    dist[ti, tj] = 0.0
    heap = [(0.0, ti, tj)]
    diag = axis * math.sqrt(2.0)
    while heap:
        d, i, j = heapq.heappop(heap)
        if d > dist[i, j]:
            continue
        for a in range(-1, 2):
            for b in range(-1, 2):
                if a == 0 and b == 0:
                    continue
                w = diag if a != 0 and b != 0 else axis
                u, v = i + a, j + b
                if 0 <= u < nx and 0 <= v < ny and free[u, v] and d + w < dist[u, v]:
                    dist[u, v] = d + w
                    heapq.heappush(heap, (d + w, u, v))
    return dist


@dataclass(frozen=True, eq=False)
class KinematicModel:
    """One kinematic time-space MDP.

    ``blocked`` (T+1, nx, ny) bool per layer (static and intruders); ``static`` (nx, ny) the static part;
    ``target_ij`` (T+1, 2) int64 (-1 off the grid); ``terminal`` (nx, ny) V beyond the horizon; ``prims`` the
    primitive set; the rewards and probabilities of the paper (Table 1); ``value_dtype`` the solver's value
    precision, float64 or float32 (``planner.value_dtype``: :func:`solve_kinematic`). The masks
    (:func:`static_masks`, :func:`layer_masks`) are built on demand and cached.
    """

    blocked: np.ndarray
    static: np.ndarray
    target_ij: np.ndarray
    terminal: np.ndarray
    prims: PrimitiveSet
    p_forward: float = 0.9
    discount: float = 0.6
    reward_target: float = 20.0
    reward_obstacle: float = -20.0
    reward_step: float = -1e-10
    static_mask: np.ndarray | None = None   # precomputed static_masks(static, prims), optional
    value_dtype: Any = np.float64
    _masks: list = field(default_factory=list, repr=False)   # cache of masks() and dynamic_extent()

    def __post_init__(self) -> None:
        as_floats(self)
        dt = np.dtype(self.value_dtype)
        if dt not in VALUE_DTYPES:
            raise ValueError(f"value_dtype must be float64 or float32, not {dt}")
        object.__setattr__(self, "value_dtype", dt)

    @property
    def horizon(self) -> int:
        return self.blocked.shape[0] - 1

    @property
    def shape(self) -> tuple[int, int]:
        return (self.blocked.shape[1], self.blocked.shape[2])

    @property
    def n_headings(self) -> int:
        return self.prims.n_headings

    @property
    def n_state_actions(self) -> int:
        """Decision state-actions: T * nx * ny * headings * primitives."""
        return self.horizon * self.shape[0] * self.shape[1] * self.n_headings * N_PRIMITIVES

    @classmethod
    def from_spec(cls, blocked: np.ndarray, static: np.ndarray, target_ij: np.ndarray, terminal: np.ndarray,
                  prims: PrimitiveSet, spec: PlannerSpec, static_mask: np.ndarray | None = None,
                  value_dtype: Any = None) -> KinematicModel:
        """The model of ``spec``'s rewards and probabilities; ``value_dtype`` None: the spec's
        (``planner.value_dtype``; ``"auto"`` without a start to judge by is float64)."""
        if value_dtype is None:
            value_dtype = "float64" if spec.value_dtype.value == "auto" else spec.value_dtype.value
        return cls(blocked=blocked, static=static, target_ij=target_ij, terminal=terminal, prims=prims,
                   p_forward=spec.p_forward, discount=spec.discount, reward_target=spec.reward_target,
                   reward_obstacle=spec.reward_obstacle, reward_step=spec.reward_step, static_mask=static_mask,
                   value_dtype=value_dtype)

    def masks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(static (nx, ny), dynamic (T, nx, ny), target (T, nx, ny)) uint64 move masks (computed once)."""
        if not self._masks:
            sm = self.static_mask if self.static_mask is not None else static_masks(self.static, self.prims)
            dm, last_cell, last_mark = _dynamic_masks(self.blocked, self.static, self.prims)
            self._masks.append((sm, dm, self.target_masks(), last_cell, last_mark))
        return self._masks[0][:3]

    def dynamic_extent(self) -> tuple[int, int]:
        """(the last layer with an intruder cell, the last layer of the intruder move masks marked), -1 for none:
        from the scan that built :meth:`masks`."""
        self.masks()
        return self._masks[0][3:]

    def target_masks(self) -> np.ndarray:
        """(T, nx, ny) uint64: the moves whose sweep enters the target's cell at the layer it is there (the third
        of :meth:`masks`; computed afresh)."""
        tl = np.flatnonzero(self.target_ij[:, 0] >= 0)
        tc = np.column_stack([tl, self.target_ij[tl]]) if tl.size else np.zeros((0, 3), dtype=np.int64)
        # a target cell that is blocked at its layer is no target there (the obstacle comes first)
        if tc.size:
            tc = tc[~self.blocked[tc[:, 0], tc[:, 1], tc[:, 2]]]
        return layer_masks(tc, self.horizon + 1, self.shape, self.prims)


# --------------------------------------------------------------------------- backward induction (compiled)


FLOAT32_REACH_FRACTION = 0.8
"""``planner.value_dtype = "auto"`` solves in float32 when the vehicle's shortest flight time to the target is at
most this fraction of :func:`float32_reach_layers` (a margin for detours round intruders and a moving target),
in float64 otherwise."""


def float32_reach_layers(reward_target: float, reward_step: float, discount: float) -> float:
    """Layers of flight from the target within which float32 values still tell neighbouring cells apart.

    Far from the target every value is about the step reward's offset, |r_step| / (1 - gamma) (2.5e-10 at the
    defaults), and two cells a layer apart at k layers from the target differ by about the target's pull
    U gamma^k (1 - gamma). Beyond k = ln(U (1 - gamma) / (half a float32 ulp of the offset)) / ln(1 / gamma) the
    pull is below float32's resolution, the values are flat, and the policy is the tie order: about 80 layers at
    the defaults (float64: about 120). With no step reward the floor is float32's smallest normal number.

    Args:
        reward_target: U (> 0).
        reward_step: r_step per layer.
        discount: gamma, in (0, 1).

    Returns:
        The reach in layers.
    """
    pull = reward_target * (1.0 - discount)
    floor = max(abs(reward_step) / (1.0 - discount) * 2.0**-24, float(np.finfo(np.float32).tiny))
    return math.log(pull / floor) / math.log(1.0 / discount)


VALUE_DTYPES = (np.dtype(np.float64), np.dtype(np.float32))
"""The value precisions of the kinematic solver. In float32 every value and landing term of the backward induction
is single precision and so is its arithmetic (its scalars are cast, so numba compiles a float32 kernel): a sweep
of 8 AVX2 lanes (16 on AVX-512) instead of 4 (8), with half the bytes. Policy iteration stays float64."""

PAD = 8
"""Cells of padding in the solver's value and occupancy arrays (>= the largest landing offset plus one sideward
cell), so that the compiled sweep needs no bounds tests: the padding is blocked. PAD rows above and below the grid,
and PAD columns after each row only: in the flat layout a row's padding columns are also the next row's padding
before it (a cell PAD columns left of column 0 is the previous row's first padding column), so that the sweeps run
over rows of ny + PAD cells, not ny + 2 PAD (12 % fewer at 80 x 50 cells)."""


@njit(cache=True)
def _landing_terms(Vf, bpf, lat_i, lat_j, p, q, u, last, LY, LZ, s, n1, h_lo, h_hi):
    """The landing terms of layer u, for the end headings h1 in [h_lo, h_hi) and every padded cell c (flat index;
    rows of n1 cells), in ring slot s: LY[s, h1, c] = Y = p V[u, h1, c] + q (sum of V[u, h1, c + lat] over the two
    sideward neighbours free at layer u) and LZ[s, h1, c] = Z, the number of those neighbours blocked at u (uint8:
    an eighth of the bytes a float would stream); the blocked layer is clipped to ``last``. Every inner loop reads
    slices by a non-negative index, so that numba adds no wrap-around test and the loop vectorises; a blocked
    neighbour is selected out (not multiplied by 0: the same sum, up to the sign of a zero, and one multiply less)."""
    N = Vf.shape[2]
    zero = p - p                     # 0 in the values' precision
    b = min(u, last)
    Bu = bpf[b]
    for h1 in range(h_lo, h_hi):
        oa = lat_i[h1, 0] * n1 + lat_j[h1, 0]
        oc = lat_i[h1, 1] * n1 + lat_j[h1, 1]
        lo = n1 + 1
        n = N - 2 * n1 - 2
        V0 = Vf[u, h1, lo:lo + n]
        Va = Vf[u, h1, lo + oa:lo + oa + n]
        Vc = Vf[u, h1, lo + oc:lo + oc + n]
        Ba = Bu[lo + oa:lo + oa + n]
        Bc = Bu[lo + oc:lo + oc + n]
        Yd = LY[s, h1, lo:lo + n]
        Zd = LZ[s, h1, lo:lo + n]
        for k in range(n):
            ba = Ba[k]
            bc = Bc[k]
            xa = zero if ba else Va[k]
            xc = zero if bc else Vc[k]
            Yd[k] = p * V0[k] + q * (xa + xc)
            Zd[k] = np.uint8(ba) + np.uint8(bc)


@njit(cache=True, inline="always")
def _layer_masks(sm, dm, tm, t, n1, M, TM):
    """Layer t's move masks into the flat rows of the padded width: M = static | dynamic, TM = target (the columns
    >= ny of each row are left as they are)."""
    nx, ny = sm.shape
    for i in range(nx):
        mr = M[i * n1:i * n1 + ny]
        tr = TM[i * n1:i * n1 + ny]
        sr = sm[i]
        dr = dm[t, i]
        gr = tm[t, i]
        for j in range(ny):
            mr[j] = sr[j] | dr[j]
            tr[j] = gr[j]


@njit(cache=True, inline="always")
def _landing_slices(LY, LZ, u, h1, off, D):
    """The landing terms Y, Z of layers u and u + 1 (ring slots) for end heading h1, from flat offset ``off``."""
    R = LY.shape[0]
    return (LY[u % R, h1, off:off + D], LZ[u % R, h1, off:off + D], LY[(u + 1) % R, h1, off:off + D],
            LZ[(u + 1) % R, h1, off:off + D])


@njit(cache=True, inline="always")
def _keep_max(v, best, arg, k):
    """The running maximum over the primitives in tie order: (v, k) when v is strictly larger, else (best, arg)."""
    better = v > best
    return (v if better else best), (k if better else arg)


@njit(cache=True, inline="always")
def _q_landed(Y0, Z0, Y1, Z1, d, rs, z0, z1, c0, c1, g, m, bit, r_tgt, r_obs):
    """Q of one primitive at destination d (see :func:`_backward_kin`): the landing terms, then the target, then
    the obstacle override (an obstacle wins over the target on the same sweep)."""
    v = rs + z0 * Z0[d] + z1 * Z1[d] + c0 * Y0[d] + c1 * Y1[d]
    v = r_tgt if (g & bit) != 0 else v
    return r_obs if (m & bit) != 0 else v


@njit(cache=True)
def _sweep_heading(LY, LZ, Vf, bpf, M, TM, ci, cf, bits, tie, lat_i, lat_j, p, q, r_tgt, r_obs, pol, pad, last, n1,
                   t, h, arg):
    """Layer t, heading h of :func:`_backward_kin`: the five primitives' Q at every cell with a running maximum,
    the value into V[t, h] (through its flat view ``Vf``) and the argument into pol[t, h], then the landing terms
    of V[t, h] into ring slot t (while they are in cache). Reads only the layers above t and writes only heading
    h's slices of layer t, so the headings of a layer can be swept in any order or at once
    (:func:`_backward_kin_threads`). ``arg`` is a scratch row of V's flat layer width."""
    nx = pol.shape[2]
    ny = pol.shape[3]
    R = LY.shape[0]
    D = nx * n1                      # destination cells in rows of the padded width (columns >= ny unused)
    base = pad * n1                  # flat index of interior cell (0, 0) in V's padded layer
    off, h1, fl = ci[0, h], ci[1, h], ci[2, h]
    c0, c1, z0, z1, rs = cf[0, h], cf[1, h], cf[2, h], cf[3, h], cf[4, h]
    bit = bits[h]
    u0 = (t + fl[0], t + fl[1], t + fl[2], t + fl[3], t + fl[4])
    Ya0, Za0, Ya1, Za1 = _landing_slices(LY, LZ, u0[0], h1[0], off[0], D)
    Yb0, Zb0, Yb1, Zb1 = _landing_slices(LY, LZ, u0[1], h1[1], off[1], D)
    Yc0, Zc0, Yc1, Zc1 = _landing_slices(LY, LZ, u0[2], h1[2], off[2], D)
    Yd0, Zd0, Yd1, Zd1 = _landing_slices(LY, LZ, u0[3], h1[3], off[3], D)
    Ye0, Ze0, Ye1, Ze1 = _landing_slices(LY, LZ, u0[4], h1[4], off[4], D)
    ra, rb, rc, rd, re = rs[0], rs[1], rs[2], rs[3], rs[4]
    ga, gb, gc, gd, ge = c0[0], c0[1], c0[2], c0[3], c0[4]
    ka, kb, kc, kd, ke = c1[0], c1[1], c1[2], c1[3], c1[4]
    ya, yb, yc, yd, ye = z0[0], z0[1], z0[2], z0[3], z0[4]
    wa, wb, wc, wd, we = z1[0], z1[1], z1[2], z1[3], z1[4]
    ba, bb, bc, bd, be = bit[0], bit[1], bit[2], bit[3], bit[4]
    pa, pb, pc, pd, pe = (np.int8(tie[0]), np.int8(tie[1]), np.int8(tie[2]), np.int8(tie[3]),
                          np.int8(tie[4]))
    Vo = Vf[t, h, base:base + D]
    for d in range(D):
        g = TM[d]
        m = M[d]
        best = _q_landed(Ya0, Za0, Ya1, Za1, d, ra, ya, wa, ga, ka, g, m, ba, r_tgt, r_obs)
        a = pa
        best, a = _keep_max(_q_landed(Yb0, Zb0, Yb1, Zb1, d, rb, yb, wb, gb, kb, g, m, bb, r_tgt, r_obs), best,
                            a, pb)
        best, a = _keep_max(_q_landed(Yc0, Zc0, Yc1, Zc1, d, rc, yc, wc, gc, kc, g, m, bc, r_tgt, r_obs), best,
                            a, pc)
        best, a = _keep_max(_q_landed(Yd0, Zd0, Yd1, Zd1, d, rd, yd, wd, gd, kd, g, m, bd, r_tgt, r_obs), best,
                            a, pd)
        Vo[d], arg[d] = _keep_max(_q_landed(Ye0, Ze0, Ye1, Ze1, d, re, ye, we, ge, ke, g, m, be, r_tgt, r_obs),
                                  best, a, pe)
    for i in range(nx):
        pr = pol[t, h, i]
        ar = arg[i * n1:i * n1 + ny]
        for j in range(ny):
            pr[j] = ar[j]
    _landing_terms(Vf, bpf, lat_i, lat_j, p, q, t, last, LY, LZ, t % R, n1, h, h + 1)  # V[t, h] in cache


@njit(cache=True)
def _prim_constants(di_t, dj_t, h1_t, fl_t, fr_t, dur_t, tie, q, r_obs, r_step, gamma, pad, n1, like):
    """The constants of :func:`_sweep_heading` per heading h and primitive in tie order k: ci (3, H, 5) int64
    [the flat offset of the end cell, the end heading, floor(d)], cf (5, H, 5) [the landing coefficients
    c0 = (1 - fr) gamma^f and c1 = fr gamma^(f+1), the blocked-neighbour coefficients z0, z1, the step reward rs]
    and the move-mask bits (H, 5) uint64. cf is in the precision of ``like`` (the values); c0, c1 and rs are
    computed in float64 and rounded, z0 and z1 from the rounded rs and the cast r_obs."""
    H = di_t.shape[0]
    B = di_t.shape[1]
    ci = np.empty((3, H, 5), dtype=np.int64)
    cf = np.empty((5, H, 5), dtype=like.dtype)
    bit = np.empty((H, 5), dtype=np.uint64)
    off, h1, fl = ci[0], ci[1], ci[2]
    c0, c1, z0, z1, rs = cf[0], cf[1], cf[2], cf[3], cf[4]
    for h in range(H):
        for k in range(5):       # in tie order
            b = tie[k]
            off[h, k] = (di_t[h, b] + pad) * n1 + dj_t[h, b]
            h1[h, k] = h1_t[h, b]
            f = fl_t[h, b]
            fl[h, k] = f
            fr = fr_t[h, b]
            c0[h, k] = (1.0 - fr) * gamma**f
            c1[h, k] = fr * gamma ** (f + 1)
            rs[h, k] = step_reward(r_step, gamma, dur_t[h, b])
            ro = r_obs - rs[h, k]
            z0[h, k] = (1.0 - fr) * ro * q   # times the blocked count: q n exactly as q (n = 1) or 2 q (n = 2)
            z1[h, k] = fr * ro * q
            bit[h, k] = np.uint64(1) << np.uint64(h * B + b)
    return ci, cf, bit


@njit(cache=True)
def _kin_setup(bp, V, pol, di_t, dj_t, h1_t, fl_t, fr_t, dur_t, lat_i, lat_j, tie, p, q, r_obs, r_step, gamma, pad,
               t_top):
    """What :func:`_backward_kin` and :func:`_backward_kin_threads` share before their layer loop: the flat views,
    the landing-term ring (filled for the layers at and above ``t_top``), the primitives' constants
    (:func:`_prim_constants`) and the two mask rows; the top layer computed is ``top``."""
    if di_t.shape[1] != 5:
        raise ValueError("the fused kinematic kernel takes exactly five primitives per heading")
    T = pol.shape[0]
    H = pol.shape[1]
    last = bp.shape[0] - 1
    R = V.shape[0] - T + 1
    n1 = V.shape[3]
    N = V.shape[2] * n1
    Vf = V.reshape((V.shape[0], H, N))
    bpf = bp.reshape((bp.shape[0], N))
    LY = np.zeros((R, H, N), dtype=V.dtype)
    LZ = np.zeros((R, H, N), dtype=np.uint8)
    top = min(t_top, T)
    for u in range(top, min(top + R, V.shape[0])):
        _landing_terms(Vf, bpf, lat_i, lat_j, p, q, u, last, LY, LZ, u % R, n1, 0, H)
    ci, cf, bits = _prim_constants(di_t, dj_t, h1_t, fl_t, fr_t, dur_t, tie, q, r_obs, r_step, gamma, pad, n1, V)
    D = pol.shape[2] * n1
    M = np.zeros(D, dtype=np.uint64)
    TM = np.zeros(D, dtype=np.uint64)
    return Vf, bpf, LY, LZ, last, n1, top, ci, cf, bits, M, TM


@njit(cache=True)
def _backward_kin(bp, sm, dm, tm, di_t, dj_t, h1_t, fl_t, fr_t, dur_t, lat_i, lat_j, tie, p, q, r_tgt, r_obs,
                  r_step, gamma, V, pol, pad, t_bot, t_top):
    """Backward induction on padded arrays (:data:`PAD`): V (T+D, H, nx+2P, ny+P) with V[t_top:] (interior)
    already set (V[T:] = terminal), bp (T+1, nx+2P, ny+P) blocked with the padding blocked; fills V[t_bot:t_top] and
    pol[t_bot:t_top] (pol (T, H, nx, ny)), layer t_top - 1 first. Layer t reads only dm[t], tm[t], bp[t + f],
    bp[t + f + 1] and V[t + f], V[t + f + 1] (1 <= f, f + 1 <= max_layers): the layers above t.

    Q[b](i, j) = p W + q (W_side1 + W_side2): W the outcome of flying primitive b of heading h from (i, j) at
    layer t into its end cell (obstacle, target, or the step reward plus the discounted landing value), W_side the
    same flight landing in a sideward neighbour of the end cell (an obstacle when that cell is blocked). The
    landing lasts f = floor(d) layers with probability 1 - fr, one more with fr = frac(d). Collected by landing
    layer u and end heading h1, with rs = :func:`step_reward` of d, g_k = gamma^k and p + 2 q = 1:

        Q = rs + (r_obs - rs) q ((1 - fr) Z_{t+f} + fr Z_{t+f+1}) + (1 - fr) g_f Y_{t+f} + fr g_{f+1} Y_{t+f+1}

    at the end cell, with Y and the blocked-neighbour count Z the landing terms of :func:`_landing_terms`, computed
    once per layer (a ring of max_layers + 1 layers) instead of once per state-action: four loads per
    state-action instead of ten. The five primitives (:data:`~uavcosim.planner.primitives.PRIM_NAMES`) are taken
    in tie order with a running maximum (ties go to the earliest), so no Q table is kept.

    Speed: the sweeps run over flat rows of the padded width (the columns >= ny are computed into V's padding,
    where nothing reads them unmasked: a landing there is off the grid, an obstacle in the masks, and a sideward
    neighbour there is blocked), each array read through a slice at the primitive's offset, so that every index is
    a non-negative loop counter: numba then adds no wrap-around test and the loop vectorises. All five primitives
    of a heading are fused into one sweep, so the maximum and its argument stay in registers and the masks are
    loaded once per state (2.1x faster than one sweep per primitive with the maximum kept in memory)."""
    Vf, bpf, LY, LZ, last, n1, top, ci, cf, bits, M, TM = _kin_setup(bp, V, pol, di_t, dj_t, h1_t, fl_t, fr_t, dur_t,
                                                                     lat_i, lat_j, tie, p, q, r_obs, r_step, gamma,
                                                                     pad, t_top)
    H = pol.shape[1]
    D = M.shape[0]
    arg = np.empty(D, dtype=np.int8)
    for t in range(top - 1, t_bot - 1, -1):
        _layer_masks(sm, dm, tm, t, n1, M, TM)
        for h in range(H):
            _sweep_heading(LY, LZ, Vf, bpf, M, TM, ci, cf, bits, tie, lat_i, lat_j, p, q, r_tgt, r_obs, pol, pad, last,
                           n1, t, h, arg)


@njit(cache=True, parallel=True)
def _backward_kin_threads(bp, sm, dm, tm, di_t, dj_t, h1_t, fl_t, fr_t, dur_t, lat_i, lat_j, tie, p, q, r_tgt,
                          r_obs, r_step, gamma, V, pol, pad, t_bot, t_top):
    """:func:`_backward_kin` with the headings of each layer swept on numba's threads (``prange``): the same
    arithmetic in the same order for every state, so the values and the policy are the same to the bit; only the
    order in which the headings of a layer are done differs, and no heading reads another's layer."""
    Vf, bpf, LY, LZ, last, n1, top, ci, cf, bits, M, TM = _kin_setup(bp, V, pol, di_t, dj_t, h1_t, fl_t, fr_t, dur_t,
                                                                     lat_i, lat_j, tie, p, q, r_obs, r_step, gamma,
                                                                     pad, t_top)
    H = pol.shape[1]
    D = M.shape[0]
    args = np.empty((H, D), dtype=np.int8)
    for t in range(top - 1, t_bot - 1, -1):
        _layer_masks(sm, dm, tm, t, n1, M, TM)
        for h in prange(H):
            _sweep_heading(LY, LZ, Vf, bpf, M, TM, ci, cf, bits, tie, lat_i, lat_j, p, q, r_tgt, r_obs, pol, pad, last,
                           n1, t, h, args[h])


def _padded_blocked(blocked: np.ndarray, pad: int) -> np.ndarray:
    """(T+1, nx+2P, ny+P) bool: ``blocked`` (T+1, nx, ny), or (nx, ny) for every layer, with the padding blocked
    (:data:`PAD`: P rows above and below, P columns after each row)."""
    nx, ny = blocked.shape[-2:]
    bp = np.ones((blocked.shape[0] if blocked.ndim == 3 else 1, nx + 2 * pad, ny + pad), dtype=np.bool_)
    bp[:, pad:pad + nx, :ny] = blocked
    return bp


def _padded_shape(T: int, D: int, H: int, nx: int, ny: int) -> tuple[int, int, int, int]:
    """The padded value array's shape (T+D, H, nx+2P, ny+P) (:data:`PAD`); a layer's interior is [P:P+nx, :ny]."""
    return (T + D, H, nx + 2 * PAD, ny + PAD)


def _padded_values(T: int, D: int, H: int, nx: int, ny: int, dtype: Any = np.float64) -> np.ndarray:
    """Zeroed padded values of :func:`_padded_shape`, in ``dtype`` (:data:`VALUE_DTYPES`)."""
    return np.zeros(_padded_shape(T, D, H, nx, ny), dtype=dtype)


def _interior(Vp: np.ndarray, nx: int, ny: int) -> np.ndarray:
    """The view of the padded values ``Vp`` (:func:`_padded_values`) on the grid's cells."""
    return Vp[:, :, PAD:PAD + nx, :ny]


def _kernel(model: KinematicModel, bp: np.ndarray, sm: np.ndarray, dm: np.ndarray, tm: np.ndarray, Vp: np.ndarray,
            pol: np.ndarray, t_bot: int, t_top: int) -> None:
    """Layers [t_bot, t_top) of the backward induction, on the threaded or the serial kernel as
    :mod:`uavcosim.planner.threads` decides (by the threads allowed and the kernels' measured pace; the same result
    either way), its time reported back to that choice."""
    args = _kernel_args(model, bp, sm, dm, tm, Vp, pol, t_bot, t_top)
    n_states = model.n_headings * model.shape[0] * model.shape[1]
    with parallel_slot(solve_threads(n_states)) as parallel:
        t0 = time.perf_counter()
        (_backward_kin_threads if parallel else _backward_kin)(*args)
        layers = min(t_top, model.horizon) - t_bot
        record_pace(parallel, time.perf_counter() - t0, n_states * layers, layers)


def _kernel_args(model: KinematicModel, bp: np.ndarray, sm: np.ndarray, dm: np.ndarray, tm: np.ndarray,
                 Vp: np.ndarray, pol: np.ndarray, t_bot: int, t_top: int) -> tuple:
    """The arguments of :func:`_backward_kin` and :func:`_backward_kin_threads` for ``model``: the probabilities
    and the target and obstacle rewards in the values' precision (``Vp``'s), so that the kernel's arithmetic is."""
    ps = model.prims
    p, q, r_tgt, r_obs = model.p_forward, 0.5 * (1.0 - model.p_forward), model.reward_target, model.reward_obstacle
    if Vp.dtype != np.float64:
        p, q, r_tgt, r_obs = (Vp.dtype.type(x) for x in (p, q, r_tgt, r_obs))
    return (bp, sm, dm, tm, ps.di, ps.dj, ps.h1, ps.floor_layers, ps.frac, ps.duration_layers, ps.lat_i, ps.lat_j,
            ps.tie_order, p, q, r_tgt, r_obs, model.reward_step, model.discount, Vp, pol, PAD, int(t_bot), int(t_top))


def warm_threaded_kernel(model: KinematicModel) -> None:
    """Load (or compile) the threaded backward-induction kernel on ``model`` (a small one), when the calling thread
    may use more than one thread (:mod:`uavcosim.planner.threads`); otherwise nothing: a process that never asks for
    threads never starts numba's threading layer (GNU OpenMP's kills a forked child). The serial kernel is loaded
    by the first solve."""
    if solve_threads(PARALLEL_MIN_STATES) <= 1:
        return
    sm, dm, tm = model.masks()
    nx, ny = model.shape
    T = model.horizon
    Vp = _padded_values(T, model.prims.max_layers, model.n_headings, nx, ny, model.value_dtype)
    pol = np.empty((T, model.n_headings, nx, ny), dtype=np.int8)
    with parallel_slot(1, wait=True):   # one thread: this may be one of a campaign's workers
        _backward_kin_threads(*_kernel_args(model, _padded_blocked(model.blocked, PAD), sm, dm, tm, Vp, pol, 0, T))


def solve_kinematic(model: KinematicModel) -> Solution:
    """Exact backward induction (compiled). Values (T+D, H, nx, ny) in ``model.value_dtype``: layers >= T hold the
    terminal value (a view into the solver's padded array); policy (T, H, nx, ny) int8, the primitive index
    (:data:`~uavcosim.planner.primitives.PRIM_NAMES`). In float32 the induction is exact in single precision: the
    values are within about 1e-6 of float64's and the policy differs where two primitives' Q are that close
    (``tests/test_value_dtype.py``)."""
    t0 = time.perf_counter()
    sm, dm, tm = model.masks()
    ps = model.prims
    T = model.horizon
    nx, ny = model.shape
    Vp = _padded_values(T, ps.max_layers, model.n_headings, nx, ny, model.value_dtype)
    _interior(Vp, nx, ny)[T:] = model.terminal[None, None]
    pol = np.empty((T, model.n_headings, nx, ny), dtype=np.int8)
    _kernel(model, _padded_blocked(model.blocked, PAD), sm, dm, tm, Vp, pol, 0, T)
    return Solution(_interior(Vp, nx, ny), pol, "kinematic", iterations=1,
                    solve_ms=(time.perf_counter() - t0) * 1e3)


@njit(cache=True)
def _last_differing_layer(masks, other):
    """The last layer t of ``masks`` (T, nx, ny) uint64 with a cell != ``other[t]``; -1 if none. Scanned from the
    top."""
    for t in range(masks.shape[0] - 1, -1, -1):
        mt = masks[t]
        ot = other[t]
        for i in range(mt.shape[0]):
            for j in range(mt.shape[1]):
                if mt[i, j] != ot[i, j]:
                    return t
    return -1


class TailSolver:
    """:func:`solve_kinematic`, bit for bit, computing only the layers that see the intruders (the planner's solver).

    Layer t of the backward induction reads only the layers above it (:func:`_backward_kin`): dm[t], tm[t], the
    blocked layers t + 1 .. t + D and V there. Let L (:meth:`tail_layer`) be the lowest layer from which the model
    is its static world: no intruder cell at a layer >= L, no intruder mask dm[t >= L], and the target mask
    tm[t >= L] that of the static target at the last layer's cell. From L up, V and the policy are those of W, the
    same MDP without intruders and with that static target (same static cells, terminal, horizon, rewards,
    primitives), whatever the intruders do below L.

    One padded value array (and policy) is kept across solves; its layers >= ``tail_from`` hold W of the current
    static world (:meth:`_world`: static cells, the target's last cell, the terminal value, the parameters). A
    solve with tail layer L runs the induction with the model's own arrays over the layers [0, max(L, tail_from)):
    from L up the model's masks are W's and the blocked layers it reads there are static, so the layers
    [L, tail_from) it computes are W's (completed in place when L fell below tail_from: a layer above L is never
    recomputed, a layer below tail_from of W only when an L falls below it), and the layers below L are the
    model's. One call, not one for W's layers and one for the model's: the kernel's set-up (its landing-term ring,
    8 layers deep) is paid once. The first solve of a static world costs one full solve (the layers above L are
    W's); a later one costs L layers plus the layers by which L fell. A moving target (tm differs from W's up to
    the last layers) gives L = T: a full solve, without the allocation.

    The returned :class:`~uavcosim.planner.mdp.Solution` is a view of the kept arrays: it is valid until the next
    :meth:`solve` (the :class:`~uavcosim.planner.api.Planner` holds only its last solution).
    """

    def __init__(self) -> None:
        self._world_key: tuple | None = None
        self._w: dict | None = None       # the static world: static, target, terminal, tm of W
        self._V: np.ndarray | None = None  # padded values (T+D, H, nx+2P, ny+P)
        self._pol: np.ndarray | None = None
        self.tail_from = 0                 # layers >= tail_from of the kept arrays are W's
        self.last_tail_layer = 0           # L of the last solve
        self.last_layers_computed = 0      # layers the last solve computed (W's and the model's)

    @staticmethod
    def _params(model: KinematicModel) -> tuple:
        return (model.horizon, model.shape, model.n_headings, model.p_forward, model.discount,
                model.reward_target, model.reward_obstacle, model.reward_step, model.value_dtype)

    def _same_world(self, model: KinematicModel) -> bool:
        w = self._w
        T = model.horizon
        return (w is not None and w["params"] == self._params(model) and w["prims"] is model.prims
                and tuple(model.target_ij[T]) == w["target"] and np.array_equal(w["static"], model.static)
                and np.array_equal(w["terminal"], model.terminal))

    def _new_world(self, model: KinematicModel, sm: np.ndarray) -> None:
        T = model.horizon
        nx, ny = model.shape
        static = np.array(model.static, dtype=bool)
        target = np.tile(np.asarray(model.target_ij[T], dtype=np.int64), (T + 1, 1))
        wm = KinematicModel(np.broadcast_to(static, (T + 1, nx, ny)), static, target, model.terminal, model.prims,
                            p_forward=model.p_forward, discount=model.discount, reward_target=model.reward_target,
                            reward_obstacle=model.reward_obstacle, reward_step=model.reward_step, static_mask=sm,
                            value_dtype=model.value_dtype)
        tmw = wm.target_masks()
        self._w = {"params": self._params(model), "prims": model.prims, "target": tuple(model.target_ij[T]),
                   "static": static, "terminal": np.array(model.terminal, dtype=float),
                   "tm": tmw}
        if (self._V is None or self._V.dtype != model.value_dtype
                or self._V.shape != _padded_shape(T, model.prims.max_layers, model.n_headings, nx, ny)):
            self._V = self._pol = None
            self._V = _padded_values(T, model.prims.max_layers, model.n_headings, nx, ny, model.value_dtype)
            self._pol = np.empty((T, model.n_headings, nx, ny), dtype=np.int8)
        _interior(self._V, nx, ny)[T:] = model.terminal[None, None]
        self.tail_from = T

    def tail_layer(self, model: KinematicModel) -> int:
        """L: the lowest layer from which ``model`` is its static world (see the class); T if there is none.
        Requires the static world of ``model`` to be the kept one."""
        T = model.horizon
        tm = model.masks()[2]
        a, last_mark = model.dynamic_extent()
        a = max(a, 0)                                             # bp[t + f >= t + 1] static for t >= a
        return min(T, max(a, last_mark + 1, _last_differing_layer(tm, self._w["tm"]) + 1))

    def solve(self, model: KinematicModel) -> Solution:
        t0 = time.perf_counter()
        sm, dm, tm = model.masks()
        if not self._same_world(model):
            self._new_world(model, sm)
        L = self.tail_layer(model)
        V, pol = self._V, self._pol
        top = self.tail_from
        # From L up the model's masks are W's and the blocked layers it reads are static: one induction over
        # [0, max(L, top)) on the model's arrays completes W down to L (when L < top) and solves the layers below
        _kernel(model, _padded_blocked(model.blocked, PAD), sm, dm, tm, V, pol, 0, max(L, top))
        self.tail_from = L
        self.last_tail_layer = L
        self.last_layers_computed = L + max(0, top - L)
        nx, ny = model.shape
        return Solution(_interior(V, nx, ny), pol, "kinematic", iterations=1,
                        solve_ms=(time.perf_counter() - t0) * 1e3)


def q_kinematic(model: KinematicModel, V: np.ndarray, t: int, h: int, i: int, j: int) -> np.ndarray:
    """Q(cell (i, j), heading h, layer t, b) for the primitives (B,), from V (plain Python, for tests)."""
    sm, dm, tm = model.masks()
    ps = model.prims
    g = model.discount
    nx, ny = model.shape
    T = model.horizon
    p, q = model.p_forward, 0.5 * (1.0 - model.p_forward)
    B = N_PRIMITIVES
    out = np.empty(B)
    for b in range(B):
        bit = 1 << (h * B + b)
        if (int(sm[i, j]) | int(dm[t, i, j])) & bit:
            out[b] = model.reward_obstacle
            continue
        if int(tm[t, i, j]) & bit:
            out[b] = model.reward_target
            continue
        f, fr = int(ps.floor_layers[h, b]), float(ps.frac[h, b])
        h1 = int(ps.h1[h, b])
        rs = step_reward(model.reward_step, model.discount, ps.duration_layers[h, b])
        a, c = i + int(ps.di[h, b]), j + int(ps.dj[h, b])

        def land(u: int, v: int, side: bool, f: int = f, fr: float = fr, rs: float = rs, h1: int = h1) -> float:
            val = 0.0
            for lay, pw in ((t + f, 1.0 - fr), (t + f + 1, fr)):
                if pw == 0.0:
                    continue
                if side and (not (0 <= u < nx and 0 <= v < ny) or model.blocked[min(lay, T), u, v]):
                    val += pw * model.reward_obstacle
                else:
                    val += pw * (rs + g ** (lay - t) * V[lay, h1, u, v])
            return val

        sides = [land(a + int(ps.lat_i[h1, k]), c + int(ps.lat_j[h1, k]), True) for k in range(2)]
        out[b] = p * land(a, c, False) + q * sum(sides)
    return out


# --------------------------------------------------------------------------- policy iteration (the reference)


def flatten_kinematic(model: KinematicModel) -> FlatMDP:
    """The kinematic MDP flattened for Appendix B's policy iteration.

    States: s = ((t * H + h) * nx + i) * ny + j for t = 0..T+D-1 (layers >= T terminal: to "done" with reward
    V_T), plus one absorbing "done" state. Actions: the primitives; each has up to 6 successors (3 lateral
    outcomes x 2 landing layers).
    """
    T = model.horizon
    nx, ny = model.shape
    H = model.n_headings
    ps = model.prims
    B = N_PRIMITIVES
    D = ps.max_layers
    L = T + D
    N = H * nx * ny
    S = L * N + 1
    done = S - 1
    sm, dm, tm = model.masks()
    p, q = model.p_forward, 0.5 * (1.0 - model.p_forward)
    A, M = B, 6
    cols = np.full((A, S, M), done, dtype=np.int64)
    probs = np.zeros((A, S, M))
    probs[:, T * N:, 0] = 1.0
    reward = np.zeros((S, A))
    reward[T * N:L * N, :] = np.tile(model.terminal.reshape(-1), (L - T) * H)[:, None]
    tt, hh, ii, jj = np.meshgrid(np.arange(T), np.arange(H), np.arange(nx), np.arange(ny), indexing="ij")
    tt, hh, ii, jj = tt.ravel(), hh.ravel(), ii.ravel(), jj.ravel()
    src = ((tt * H + hh) * nx + ii) * ny + jj
    g = model.discount
    for a in range(A):
        bit = np.left_shift(1, hh * B + a)
        swept_obs = ((sm[ii, jj].astype(np.int64) | dm[tt, ii, jj].astype(np.int64)) & bit) != 0
        swept_tgt = ~swept_obs & ((tm[tt, ii, jj].astype(np.int64) & bit) != 0)
        f, fr = ps.floor_layers[hh, a], ps.frac[hh, a]
        nh = ps.h1[hh, a]
        rs = step_reward(model.reward_step, model.discount, ps.duration_layers[hh, a])
        ei, ej = ii + ps.di[hh, a], jj + ps.dj[hh, a]
        slot = 0
        for k, w in enumerate((p, q, q)):
            ni = ei + (0 if k == 0 else ps.lat_i[nh, k - 1])
            nj = ej + (0 if k == 0 else ps.lat_j[nh, k - 1])
            on = (ni >= 0) & (ni < nx) & (nj >= 0) & (nj < ny)
            nic, njc = np.clip(ni, 0, nx - 1), np.clip(nj, 0, ny - 1)
            for m, (lay, pw) in enumerate(((f, 1.0 - fr), (f + 1, fr))):
                land_obs = (k > 0) & (~on | model.blocked[np.minimum(tt + lay, T), nic, njc])
                tgt = swept_tgt                      # the target is passed before the landing
                obs = swept_obs | (land_obs & ~tgt)
                absorbed = obs | tgt
                r = np.where(obs, model.reward_obstacle, np.where(tgt, model.reward_target, rs))
                reward[src, a] += w * pw * r
                dst = (((tt + lay) * H + nh) * nx + nic) * ny + njc
                cols[a, src, slot + m] = np.where(absorbed, done, dst)
                # discount per layer: a landing `lay` layers later carries gamma^(lay - 1) beyond the solver's
                probs[a, src, slot + m] = np.where(absorbed, w * pw, w * pw * g ** (lay - 1))
            slot += 2
    return FlatMDP(cols=cols, probs=probs, reward=reward, discount=g, n_layers=L, shape=(H, nx, ny))


def solve_kinematic_pi(model: KinematicModel, theta: float = 1e-300, max_iter: int = 100_000) -> Solution:
    """Appendix B's policy iteration on :func:`flatten_kinematic` (slow; for small instances and tests)."""
    t0 = time.perf_counter()
    flat = flatten_kinematic(model)
    V, pi, it = policy_iteration_flat(flat, theta=theta, max_iter=max_iter, initial_action=TIE_ORDER[0])
    T = model.horizon
    H = model.n_headings
    nx, ny = model.shape
    value = V[:-1].reshape(flat.n_layers, H, nx, ny).copy()
    policy = pi[:-1].reshape(flat.n_layers, H, nx, ny)[:T].astype(np.int8)
    return Solution(value, policy, "kinematic-policy-iteration", iterations=it,
                    solve_ms=(time.perf_counter() - t0) * 1e3)


# --------------------------------------------------------------------------- time-true extraction (compiled)


@njit(cache=True)
def _sweep_true(blocked, target_ij, sx, sy, st, s0, s1, i, j, tau, step, cell):
    """The primitive's dense samples from cell (i, j) at true time tau (layers): 1 if one passes a blocked (or
    off-grid) cell at its layer (rounded), 2 if one passes the target's cell, else 0."""
    T = blocked.shape[0] - 1
    nx = blocked.shape[1]
    ny = blocked.shape[2]
    x0 = (i + 0.5) * cell
    y0 = (j + 0.5) * cell
    for s in range(s0 + 1, s1):
        ci = int(math.floor((x0 + sx[s]) / cell))
        cj = int(math.floor((y0 + sy[s]) / cell))
        lay = int(math.floor(tau + st[s] / step + 0.5))
        if lay > T:
            lay = T
        if ci < 0 or ci >= nx or cj < 0 or cj >= ny or blocked[lay, ci, cj]:
            return 1
        if ci == target_ij[lay, 0] and cj == target_ij[lay, 1]:
            return 2
    return 0


@njit(cache=True)
def _land_true(blocked, V, a, c, h1, tau, dur, rs, gamma, r_obs, side):
    """rs (:func:`step_reward`) + gamma^d V at a landing in (a, c) at true time tau + dur, V interpolated between
    the two layers around it (a sideward landing in a blocked or off-grid cell: the obstacle)."""
    T = blocked.shape[0] - 1
    nx = blocked.shape[1]
    ny = blocked.shape[2]
    nL = V.shape[0]
    land = tau + dur
    lo = int(math.floor(land))
    w = land - lo
    if side and (a < 0 or a >= nx or c < 0 or c >= ny):
        return r_obs
    val = 0.0
    for k in range(2):
        lay = lo + k
        pw = 1.0 - w if k == 0 else w
        if pw == 0.0:
            continue
        if side and blocked[min(lay, T), a, c]:
            val += pw * r_obs
        else:
            val += pw * (rs + gamma ** (lay - tau) * V[min(lay, nL - 1), h1, a, c])
    return val


@njit(cache=True)
def _q_true(blocked, target_ij, V, sx, sy, st, ss, sl, di_t, dj_t, h1_t, dur_t, lat_i, lat_j, i, j, h, tau, step,
            cell, p, q, r_tgt, r_obs, r_step, gamma, out_q, out_code):
    """Q of the primitives from (i, j, h) at true time tau (layers), as the solver's but on the true clock."""
    for b in range(di_t.shape[1]):
        s0 = ss[h, b]
        code = _sweep_true(blocked, target_ij, sx, sy, st, s0, s0 + sl[h, b], i, j, tau, step, cell)
        out_code[b] = code
        if code == 1:
            out_q[b] = r_obs
            continue
        if code == 2:
            out_q[b] = r_tgt
            continue
        h1 = h1_t[h, b]
        a = i + di_t[h, b]
        c = j + dj_t[h, b]
        rs = step_reward(r_step, gamma, dur_t[h, b])
        w = _land_true(blocked, V, a, c, h1, tau, dur_t[h, b], rs, gamma, r_obs, False)
        side = 0.0
        for k in range(2):
            side += _land_true(blocked, V, a + lat_i[h1, k], c + lat_j[h1, k], h1, tau, dur_t[h, b], rs, gamma,
                               r_obs, True)
        out_q[b] = p * w + q * side


@njit(cache=True)
def _copy_path(si, sj, sh, stau, sb, di, dj, dh, dtau, db, n):
    """Copy a path of n steps (n + 1 landings, n primitives) from the s* arrays into the d* arrays."""
    for m in range(n + 1):
        di[m] = si[m]
        dj[m] = sj[m]
        dh[m] = sh[m]
        dtau[m] = stau[m]
        if m < n:
            db[m] = sb[m]


@njit(cache=True)
def _extract(blocked, target_ij, V, sx, sy, st, ss, sl, di_t, dj_t, h1_t, dur_t, lat_i, lat_j, tie, i0, j0, h0,
             tau0, step, cell, p, q,
             r_tgt, r_obs, r_step, gamma, max_steps, backtrack, path_i, path_j, path_h, path_b, path_tau):
    """Greedy (backtrack False) or depth-first backtracking (Remark 4's collision check on the true clock: the
    primitive's curve free at the layers it passes them; and the paper model's no-revisit check, not in Remark 4)
    from (i0, j0, h0) at tau = 0.
    Returns (status code, length, expansions); status 0 reached, 1 oscillation, 2 stall, 3 no admissible path,
    4 step limit. On failure of the search the deepest admissible partial path is returned."""
    nx = blocked.shape[1]
    ny = blocked.shape[2]
    H = di_t.shape[0]
    on_path = np.zeros((nx, ny), dtype=np.bool_)
    tried = np.zeros((nx, ny, H), dtype=np.bool_)
    B = di_t.shape[1]
    order = np.empty((max_steps + 1, B), dtype=np.int64)
    codes = np.empty((max_steps + 1, B), dtype=np.int64)
    nxt = np.zeros(max_steps + 1, dtype=np.int64)
    qv = np.empty(B)
    cd = np.empty(B, dtype=np.int64)
    best_i = np.empty(max_steps + 1, dtype=np.int64)
    best_j = np.empty(max_steps + 1, dtype=np.int64)
    best_h = np.empty(max_steps + 1, dtype=np.int64)
    best_b = np.empty(max_steps + 1, dtype=np.int64)
    best_tau = np.empty(max_steps + 1)
    best_len = 0
    best_i[0] = i0
    best_j[0] = j0
    best_h[0] = h0
    best_tau[0] = tau0
    path_i[0] = i0
    path_j[0] = j0
    path_h[0] = h0
    path_tau[0] = tau0
    on_path[i0, j0] = True
    n = 0
    expansions = 0
    fresh = True
    while True:
        if fresh:
            _q_true(blocked, target_ij, V, sx, sy, st, ss, sl, di_t, dj_t, h1_t, dur_t, lat_i, lat_j, path_i[n],
                    path_j[n], path_h[n], path_tau[n], step, cell, p, q, r_tgt, r_obs, r_step, gamma, qv, cd)
            # order by Q descending; ties in tie_order (insertion sort, stable)
            for k in range(B):
                order[n, k] = tie[k]
            for k in range(1, B):
                m = k
                while m > 0 and qv[order[n, m]] > qv[order[n, m - 1]]:
                    order[n, m], order[n, m - 1] = order[n, m - 1], order[n, m]
                    m -= 1
            for k in range(B):
                codes[n, k] = cd[order[n, k]]
            nxt[n] = 0
            fresh = False
        if not backtrack:
            b = order[n, 0]
            code = codes[n, 0]
            if code == 1:
                return 2, n, expansions
            h = path_h[n]
            ci = path_i[n] + di_t[h, b]
            cj = path_j[n] + dj_t[h, b]
            path_b[n] = b
            path_i[n + 1] = ci
            path_j[n + 1] = cj
            path_h[n + 1] = h1_t[h, b]
            path_tau[n + 1] = path_tau[n] + dur_t[h, b]
            n += 1
            expansions += 1
            if code == 2:
                return 0, n, expansions
            if on_path[ci, cj] and tried[ci, cj, path_h[n]]:
                return 1, n, expansions
            on_path[ci, cj] = True
            tried[ci, cj, path_h[n]] = True
            if n >= max_steps:
                return 4, n, expansions
            fresh = True
            continue
        if nxt[n] >= B:
            if n == 0:
                _copy_path(best_i, best_j, best_h, best_tau, best_b, path_i, path_j, path_h, path_tau, path_b,
                           best_len)
                return 3, best_len, expansions
            n -= 1
            on_path[path_i[n + 1], path_j[n + 1]] = False
            continue
        k = nxt[n]
        nxt[n] += 1
        b = order[n, k]
        code = codes[n, k]
        if code == 1:
            continue
        h = path_h[n]
        ci = path_i[n] + di_t[h, b]
        cj = path_j[n] + dj_t[h, b]
        hn = h1_t[h, b]
        if code != 2:   # a capturing primitive may land off the grid: its landing cell is never looked up
            if on_path[ci, cj] or tried[ci, cj, hn]:
                continue
            tried[ci, cj, hn] = True
        expansions += 1
        path_b[n] = b
        path_i[n + 1] = ci
        path_j[n + 1] = cj
        path_h[n + 1] = hn
        path_tau[n + 1] = path_tau[n] + dur_t[h, b]
        n += 1
        if code == 2:
            return 0, n, expansions
        on_path[ci, cj] = True
        if n > best_len:
            best_len = n
            _copy_path(path_i, path_j, path_h, path_tau, path_b, best_i, best_j, best_h, best_tau, best_b, n)
        if n >= max_steps:
            return 4, n, expansions
        fresh = True


_STATUS = (PlanStatus.REACHED, PlanStatus.OSCILLATION, PlanStatus.STALL, PlanStatus.NO_ADMISSIBLE_PATH,
           PlanStatus.HORIZON)


@dataclass(frozen=True, eq=False)
class KinematicPath:
    """An extracted kinematic path.

    ``cells`` (n+1, 2) the landing cells (the start cell first), ``headings`` (n+1,), ``prims`` (n,) primitive
    indices (:data:`~uavcosim.planner.primitives.PRIM_NAMES`), ``tau_layers`` (n+1,) the true time of each landing
    in layers; ``points_m`` (m, 2) and ``times_s`` (m,) the dense curve (about every metre) with its true times
    from the plan's start.
    """

    cells: np.ndarray
    headings: np.ndarray
    prims: np.ndarray
    tau_layers: np.ndarray
    points_m: np.ndarray
    times_s: np.ndarray
    status: PlanStatus
    expansions: int

    @property
    def reached(self) -> bool:
        return self.status is PlanStatus.REACHED


def _sample_tables(ps: PrimitiveSet):
    H = ps.n_headings
    B = N_PRIMITIVES
    flat = [ps.prims[h][b] for h in range(H) for b in range(B)]
    lens = np.array([len(p.samples_t) for p in flat], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
    sx = np.concatenate([p.samples_m[:, 0] for p in flat])
    sy = np.concatenate([p.samples_m[:, 1] for p in flat])
    st = np.concatenate([p.samples_t for p in flat])
    return sx, sy, st, starts.reshape(H, B), lens.reshape(H, B)


_TABLES: dict[int, tuple] = {}


def extract_kinematic(model: KinematicModel, V: np.ndarray, start_ij: tuple[int, int], start_heading: int,
                      backtracking: bool = True, max_steps: int | None = None, tau0: float = 0.0) -> KinematicPath:
    """Roll out the optimal primitives from ``start_ij`` with heading index ``start_heading`` at layer ``tau0``
    (a true time in layers: a later start on the same MDP, see :class:`~uavcosim.planner.api.Planner`).
    ``tau_layers`` and ``times_s`` of the result count from the start (tau0 subtracted).

    Each step recomputes Q on the true clock (:func:`_q_true`) instead of reading the policy table at a rounded
    layer: both agree at integer times. With ``backtracking`` the candidates are tried in order of Q and a
    candidate is admissible when its swept curve is free at the layers it passes (rounded true time) and its
    landing cell is new to the path (Remark 4's collision check and our no-revisit check, on primitives).
    ``max_steps`` bounds the primitives (default: 3 horizons' worth of straight steps).
    """
    ps = model.prims
    key = id(ps)
    tabs = _TABLES.get(key)
    if tabs is None or tabs[0] is not ps:
        if len(_TABLES) > 16:
            _TABLES.clear()
        tabs = (ps,) + _sample_tables(ps)
        _TABLES[key] = tabs
    _, sx, sy, st, ss, sl = tabs
    T = model.horizon
    max_steps = int(max_steps if max_steps is not None else 3 * (T + 1))
    pi_ = np.empty(max_steps + 1, dtype=np.int64)
    pj = np.empty(max_steps + 1, dtype=np.int64)
    ph = np.empty(max_steps + 1, dtype=np.int64)
    pb = np.empty(max_steps + 1, dtype=np.int64)
    pt = np.empty(max_steps + 1)
    code, n, exp = _extract(model.blocked, np.ascontiguousarray(model.target_ij, dtype=np.int64), V, sx, sy, st,
                            ss, sl, ps.di, ps.dj, ps.h1, ps.duration_layers, ps.lat_i, ps.lat_j, ps.tie_order,
                            int(start_ij[0]),
                            int(start_ij[1]),
                            int(start_heading), float(tau0), ps.step_s, ps.cell_m, model.p_forward,
                            0.5 * (1.0 - model.p_forward), model.reward_target, model.reward_obstacle,
                            model.reward_step, model.discount, max_steps, bool(backtracking), pi_, pj, ph, pb, pt)
    cells = np.column_stack([pi_[:n + 1], pj[:n + 1]])
    heads, prims, taus = ph[:n + 1].copy(), pb[:n].copy(), pt[:n + 1].copy() - float(tau0)
    pts, tms = _path_curve(cells, heads, prims, taus, sx, sy, st, ss, sl, ps.cell_m, ps.step_s)
    return KinematicPath(cells=cells, headings=heads, prims=prims, tau_layers=taus, points_m=pts, times_s=tms,
                         status=_STATUS[code], expansions=int(exp))


@njit(cache=True)
def _path_curve(cells, heads, prims, taus, sx, sy, st, ss, sl, cell, step):
    """The timed curve of a primitive path: the first cell's centre at time 0, then each primitive's samples after
    its first (which is the previous one's last), offset to its start cell's centre and start time (m, s)."""
    n = prims.shape[0]
    m = 1
    for k in range(n):
        m += sl[heads[k], prims[k]] - 1
    pts = np.empty((m, 2))
    tms = np.empty(m)
    pts[0, 0] = (cells[0, 0] + 0.5) * cell
    pts[0, 1] = (cells[0, 1] + 0.5) * cell
    tms[0] = 0.0
    r = 1
    for k in range(n):
        cx = (cells[k, 0] + 0.5) * cell
        cy = (cells[k, 1] + 0.5) * cell
        t0 = taus[k] * step
        s0 = ss[heads[k], prims[k]]
        for s in range(s0 + 1, s0 + sl[heads[k], prims[k]]):
            pts[r, 0] = cx + sx[s]
            pts[r, 1] = cy + sy[s]
            tms[r] = t0 + st[s]
            r += 1
    return pts, tms
