"""Time-space occupancy of the planner grid (paper Sec. 3.2, Remark 3).

Layer t = 0..T lies t * step_s after the plan's start time. For each layer the blocked cells (nx, ny) are:

* forbidden rectangles inflated by :func:`forbidden_margin_m` (static, computed once per scenario): a cell is
  blocked when the cell square comes closer than the margin to a rectangle, so every point of the cell is
  outside the inflated region when the cell is free;
* each intruder's predicted position (constant velocity from its CURRENT state: Sec. 3.1's assumption; the
  paper does not say how intruders enter the grid), every known intruder, in conflict or not, inflated
  by ``planner.safety_distance_m`` plus half a cell diagonal, tested at the cell centre (the half diagonal
  makes the centre test conservative for every point of the cell);
* everything off the grid (handled by the solvers as a blocked neighbour).

The target's predicted cell per layer (moving target, Sec. 3.2) is returned alongside; ``-1`` marks a
layer where the predicted target is off the grid.

Cell (i, j) covers [i, i+1)*cell_m along x times [j, j+1)*cell_m along y; its centre is
((i + 0.5) cell_m, (j + 0.5) cell_m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from uavcosim.airframe import G_MPS2
from uavcosim.planner.intruders import MIN_TURN_RATE_RPS, hypotheses
from uavcosim.scenario import Rect, Scenario

__all__ = [
    "TRACKING_ALLOWANCE_M",
    "forbidden_margin_m",
    "intruder_disc_radius_m",
    "turn_radius_m",
    "static_blocked",
    "cell_of",
    "cell_centre",
    "Occupancy",
    "build_occupancy",
]

ARC_MAX_TURN_RAD = math.pi / 2.0
"""A turning intruder's arc hypothesis turns at most this far (rad) and then goes straight: manoeuvres are course
changes (a quarter turn covers the encounter model's 30-120 deg), not orbits; a longer arc would close off a
disc of radius V / omega for the whole horizon."""
ROLL_OUT_FAN_STEP_RAD = math.radians(10.0)
"""A turning intruder also occupies its roll-outs after every this much turn (rad) between its line and its arc
(:func:`~uavcosim.planner.intruders.hypotheses`' fan), over :data:`ROLL_OUT_FAN_WINDOW_S`."""
ROLL_OUT_FAN_WINDOW_S = 15.0
"""How far ahead (s) the roll-out fan is its own tracks; beyond it, only the line and the arc."""
TRACKING_ALLOWANCE_M = 5.0
"""Cross-track allowance (m) for the controller and sensing: 3 sigma of the 1 m position noise (3 m) plus the
drift of a 3 deg yaw tracking error (paper Sec. 5.2.2) over one 1 s planner step at 30 m/s (1.6 m), rounded up."""


def turn_radius_m(speed_mps: float, max_roll_rad: float) -> float:
    """Coordinated-turn radius R = V^2 / (g tan(phi)) (m) at the reference roll limit."""
    return speed_mps**2 / (G_MPS2 * math.tan(max_roll_rad))


def intruder_disc_radius_m(safety_m: float, cell_m: float) -> float:
    """The radius (m) of an intruder's occupied disc: the safety distance plus half a cell diagonal, since a cell
    is tested at its centre."""
    return safety_m + 0.5 * math.sqrt(2.0) * cell_m


def forbidden_margin_m(sc: Scenario) -> float:
    """Inflation (m) of the forbidden rectangles.

    The flatness reference rounds each 45 deg corner of the grid path with an arc of radius at least R
    (``controller.reference_max_roll_deg``); the arc cuts the inside of the corner by R (1/cos(22.5 deg) - 1)
    (about 16 m for R = 197 m at 30 m/s and 25 deg). Adding :data:`TRACKING_ALLOWANCE_M` gives about 21 m.
    """
    r = turn_radius_m(sc.uav.speed_mps, math.radians(sc.controller.reference_max_roll_deg))
    return r * (1.0 / math.cos(math.radians(22.5)) - 1.0) + TRACKING_ALLOWANCE_M


def static_blocked(rects: tuple[Rect, ...], nx: int, ny: int, cell_m: float, margin_m: float) -> np.ndarray:
    """(nx, ny) bool: cells whose square comes closer than ``margin_m`` to any rectangle (or overlaps it)."""
    out = np.zeros((nx, ny), dtype=bool)
    if not rects:
        return out
    x0 = np.arange(nx) * cell_m
    y0 = np.arange(ny) * cell_m
    for r in rects:
        gx = np.maximum(np.maximum(r.min_m[0] - (x0 + cell_m), x0 - r.max_m[0]), 0.0)   # (nx,)
        gy = np.maximum(np.maximum(r.min_m[1] - (y0 + cell_m), y0 - r.max_m[1]), 0.0)   # (ny,)
        dist = np.hypot(gx[:, None], gy[None, :])
        # strictly inside the inflated region; a cell merely touching the rectangle's edge at margin 0 is blocked
        out |= (dist < margin_m) | ((gx[:, None] == 0.0) & (gy[None, :] == 0.0))
    return out


def cell_of(xy: np.ndarray, cell_m: float) -> np.ndarray:
    """Integer cell indices (..., 2) of points (..., 2) in m (floor; may lie off the grid)."""
    return np.floor(np.asarray(xy, dtype=float) / cell_m).astype(np.int64)


def cell_centre(ij: np.ndarray, cell_m: float) -> np.ndarray:
    """Centres (..., 2) in m of cells (..., 2)."""
    return (np.asarray(ij, dtype=float) + 0.5) * cell_m


@njit(cache=True)
def _stamp_discs(blocked: np.ndarray, centres: np.ndarray, radius_m: float, cell_m: float) -> None:
    """Mark cells whose centre lies within ``radius_m`` of centres[t, k] in layer t (in place)."""
    n_layers, nx, ny = blocked.shape
    r2 = radius_m * radius_m
    for t in range(n_layers):
        for k in range(centres.shape[1]):
            cx = centres[t, k, 0]
            cy = centres[t, k, 1]
            i0 = max(0, int(math.floor((cx - radius_m) / cell_m - 0.5)))
            i1 = min(nx - 1, int(math.ceil((cx + radius_m) / cell_m - 0.5)))
            j0 = max(0, int(math.floor((cy - radius_m) / cell_m - 0.5)))
            j1 = min(ny - 1, int(math.ceil((cy + radius_m) / cell_m - 0.5)))
            for i in range(i0, i1 + 1):
                dx = (i + 0.5) * cell_m - cx
                for j in range(j0, j1 + 1):
                    dy = (j + 0.5) * cell_m - cy
                    if dx * dx + dy * dy <= r2:
                        blocked[t, i, j] = True


@dataclass(frozen=True, eq=False)
class Occupancy:
    """Blocked cells per layer and the target's cell per layer.

    ``blocked`` (T+1, nx, ny) bool; ``target_ij`` (T+1, 2) int64, (-1, -1) when off the grid;
    ``intruder_xy`` (T+1, M, 2) m: the predicted intruder tracks, every line and arc (M = K plus one arc per
    turning intruder; the roll-outs between them are in ``blocked`` but not here, which is a record for the plan
    figures); ``target_xy`` (T+1, 2) m.
    """

    blocked: np.ndarray
    target_ij: np.ndarray
    intruder_xy: np.ndarray
    target_xy: np.ndarray
    static: np.ndarray          # (nx, ny) the static part (inflated forbidden rectangles)
    intruder_radius_m: float


def build_occupancy(static: np.ndarray, n_layers: int, step_s: float, cell_m: float,
                    intr_pos: np.ndarray, intr_vel: np.ndarray, safety_m: float,
                    target_xy: np.ndarray, target_vel: np.ndarray,
                    intr_turn_rps: np.ndarray | None = None) -> Occupancy:
    """Occupancy for ``n_layers`` (= T + 1) layers, from the current measured intruder and target states.

    ``intr_turn_rps`` (K,), optional: estimated turn rates; an intruder turning faster than
    :data:`~uavcosim.planner.intruders.MIN_TURN_RATE_RPS` occupies its arc as well as its constant-velocity line,
    and its roll-outs between them over the next :data:`ROLL_OUT_FAN_WINDOW_S`
    (:func:`~uavcosim.planner.intruders.hypotheses`); ``intruder_xy`` then holds the lines and the arcs
    (T+1, M, 2).
    """
    nx, ny = static.shape
    times = np.arange(n_layers, dtype=float) * step_s
    p = np.asarray(intr_pos, dtype=float).reshape(-1, 2)
    v = np.asarray(intr_vel, dtype=float).reshape(-1, 2)
    if intr_turn_rps is not None and p.shape[0] and np.any(np.abs(intr_turn_rps) > MIN_TURN_RATE_RPS):
        tracks = hypotheses(p, v, np.asarray(intr_turn_rps, dtype=float), times, max_turn_rad=ARC_MAX_TURN_RAD,
                            fan_step_rad=ROLL_OUT_FAN_STEP_RAD, fan_window_s=ROLL_OUT_FAN_WINDOW_S).tracks_m
        recorded = tracks[:, :len(p) + int(np.count_nonzero(np.abs(intr_turn_rps) > MIN_TURN_RATE_RPS))]
    else:
        tracks = recorded = p[None, :, :] + times[:, None, None] * v[None, :, :]        # (T+1, K, 2)
    blocked = np.empty((n_layers, nx, ny), dtype=bool)
    blocked[:] = static[None, :, :]
    radius = intruder_disc_radius_m(safety_m, cell_m)
    if p.shape[0]:
        _stamp_discs(blocked, np.ascontiguousarray(tracks), radius, cell_m)
    txy = np.asarray(target_xy, dtype=float).reshape(2) + times[:, None] * np.asarray(target_vel,
                                                                                        dtype=float).reshape(2)
    tij = cell_of(txy, cell_m)
    off = (tij[:, 0] < 0) | (tij[:, 0] >= nx) | (tij[:, 1] < 0) | (tij[:, 1] >= ny)
    tij[off] = -1
    return Occupancy(blocked=blocked, target_ij=tij, intruder_xy=recorded, target_xy=txy, static=static,
                     intruder_radius_m=radius)
