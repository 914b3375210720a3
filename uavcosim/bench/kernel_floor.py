"""The load floor of the kinematic solver's kernel: its memory streams with almost no arithmetic.

:func:`~uavcosim.planner.kinematic._backward_kin` reads, for each state (t, h, cell), the landing terms Y, Z of
layers t + f and t + f + 1 at each of the five primitives' end cells and end headings (20 loads), the state's two
move masks, and writes its value and primitive; then it computes the layer's own landing terms. :func:`floor_sweep`
walks the same arrays in the same order, at the same offsets, and replaces the arithmetic of Q (the products, the
target and obstacle selections, the running maximum and its argument) by one sum of the loads. Its time is what
the kernel's loads, stores and loop cost on this machine before any of the Bellman arithmetic: a solver with this
memory layout, in float64 and on one core, cannot run faster (``uavcosim bench planner``, row
``kinematic-load-floor``; ``docs/performance.md``). Nothing here is used by the planner.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from uavcosim.jitcache import cache_with
from uavcosim.planner import kinematic
from uavcosim.planner.kinematic import (
    PAD,
    KinematicModel,
    _interior,
    _kernel,
    _layer_masks,
    _padded_blocked,
    _padded_values,
)

__all__ = ["floor_solve", "kernel_solve", "solver_arrays"]


@njit(cache=True)
def floor_sweep(sm, dm, tm, di_t, dj_t, h1_t, fl_t, tie, p, q, V, pol, pad, resident):
    """The kernel's loops over (t, h, cell) with its streams (see the module); ``resident`` puts every primitive's
    streams at one offset of one ring slot (the data then stays in the nearest caches: the floor of the loads
    themselves). Returns a checksum so that nothing is optimised away."""
    T = pol.shape[0]
    H = pol.shape[1]
    nx = pol.shape[2]
    ny = pol.shape[3]
    R = V.shape[0] - T + 1
    n1 = V.shape[3]
    N = V.shape[2] * n1
    Vf = V.reshape((V.shape[0], H, N))
    LY = np.zeros((R, H, N))
    LZ = np.zeros((R, H, N), dtype=np.uint8)
    D = nx * n1
    base = pad * n1
    M = np.zeros(D, dtype=np.uint64)
    TM = np.zeros(D, dtype=np.uint64)
    arg = np.empty(D, dtype=np.int8)
    off = np.empty(5, dtype=np.int64)
    u0 = np.empty(5, dtype=np.int64)
    h1 = np.empty(5, dtype=np.int64)
    total = 0.0
    for t in range(T - 1, -1, -1):
        _layer_masks(sm, dm, tm, t, n1, M, TM)   # the kernel's own
        for h in range(H):
            for k in range(5):
                b = tie[k]
                off[k] = 0 if resident else (di_t[h, b] + pad) * n1 + dj_t[h, b]
                h1[k] = 0 if resident else h1_t[h, b]
                u0[k] = 0 if resident else t + fl_t[h, b]
            Ya0, Za0 = LY[u0[0] % R, h1[0], off[0]:off[0] + D], LZ[u0[0] % R, h1[0], off[0]:off[0] + D]
            Ya1, Za1 = LY[(u0[0] + 1) % R, h1[0], off[0]:off[0] + D], LZ[(u0[0] + 1) % R, h1[0], off[0]:off[0] + D]
            Yb0, Zb0 = LY[u0[1] % R, h1[1], off[1]:off[1] + D], LZ[u0[1] % R, h1[1], off[1]:off[1] + D]
            Yb1, Zb1 = LY[(u0[1] + 1) % R, h1[1], off[1]:off[1] + D], LZ[(u0[1] + 1) % R, h1[1], off[1]:off[1] + D]
            Yc0, Zc0 = LY[u0[2] % R, h1[2], off[2]:off[2] + D], LZ[u0[2] % R, h1[2], off[2]:off[2] + D]
            Yc1, Zc1 = LY[(u0[2] + 1) % R, h1[2], off[2]:off[2] + D], LZ[(u0[2] + 1) % R, h1[2], off[2]:off[2] + D]
            Yd0, Zd0 = LY[u0[3] % R, h1[3], off[3]:off[3] + D], LZ[u0[3] % R, h1[3], off[3]:off[3] + D]
            Yd1, Zd1 = LY[(u0[3] + 1) % R, h1[3], off[3]:off[3] + D], LZ[(u0[3] + 1) % R, h1[3], off[3]:off[3] + D]
            Ye0, Ze0 = LY[u0[4] % R, h1[4], off[4]:off[4] + D], LZ[u0[4] % R, h1[4], off[4]:off[4] + D]
            Ye1, Ze1 = LY[(u0[4] + 1) % R, h1[4], off[4]:off[4] + D], LZ[(u0[4] + 1) % R, h1[4], off[4]:off[4] + D]
            Vo = Vf[t, h, base:base + D]
            for d in range(D):
                g = TM[d] | M[d]
                s = ((Ya0[d] + Ya1[d] + Za0[d] + Za1[d]) + (Yb0[d] + Yb1[d] + Zb0[d] + Zb1[d])
                     + (Yc0[d] + Yc1[d] + Zc0[d] + Zc1[d]) + (Yd0[d] + Yd1[d] + Zd0[d] + Zd1[d])
                     + (Ye0[d] + Ye1[d] + Ze0[d] + Ze1[d]))
                Vo[d] = s if g == 0 else 0.0
                arg[d] = np.int8(g & np.uint64(7))
            for i in range(nx):
                pr = pol[t, h, i]
                ar = arg[i * n1:i * n1 + ny]
                for j in range(ny):
                    pr[j] = ar[j]
            lo = n1 + 1
            n = N - 2 * n1 - 2
            Yw = LY[t % R, h, lo:lo + n]
            V0 = Vf[t, h, lo:lo + n]
            Va = Vf[t, h, lo + 1:lo + 1 + n]
            Vc = Vf[t, h, lo + n1:lo + n1 + n]
            for k in range(n):
                Yw[k] = p * V0[k] + q * (Va[k] + Vc[k])
            total += Vo[0]
    return total


cache_with(floor_sweep, kinematic)


def solver_arrays(model: KinematicModel) -> tuple[np.ndarray, ...]:
    """``(bp, sm, dm, tm, Vp, pol)``: the arrays :func:`~uavcosim.planner.kinematic.solve_kinematic` allocates for
    ``model`` (padded blocked layers, move masks, padded values with the terminal layers set, policy), allocated once
    so that a timing loop sees the kernel without the page faults of a fresh 30 MB (as the planner's
    :class:`~uavcosim.planner.kinematic.TailSolver`, which keeps its arrays, does)."""
    sm, dm, tm = model.masks()
    T = model.horizon
    nx, ny = model.shape
    Vp = _padded_values(T, model.prims.max_layers, model.n_headings, nx, ny, model.value_dtype)
    _interior(Vp, nx, ny)[T:] = model.terminal[None, None]
    pol = np.empty((T, model.n_headings, nx, ny), dtype=np.int8)
    return _padded_blocked(model.blocked, PAD), sm, dm, tm, Vp, pol


def kernel_solve(model: KinematicModel, arrays: tuple[np.ndarray, ...]) -> None:
    """The solver's own kernel (:func:`~uavcosim.planner.kinematic._backward_kin`, every layer) on ``arrays``
    (:func:`solver_arrays`)."""
    bp, sm, dm, tm, Vp, pol = arrays
    _kernel(model, bp, sm, dm, tm, Vp, pol, 0, model.horizon)


def floor_solve(model: KinematicModel, arrays: tuple[np.ndarray, ...], resident: bool = False) -> float:
    """:func:`floor_sweep` on ``model`` and ``arrays`` (:func:`solver_arrays`). Returns the checksum."""
    _, sm, dm, tm, Vp, pol = arrays
    ps = model.prims
    return floor_sweep(sm, dm, tm, ps.di, ps.dj, ps.h1, ps.floor_layers, ps.tie_order, model.p_forward,
                       0.5 * (1.0 - model.p_forward), Vp, pol, PAD, bool(resident))
