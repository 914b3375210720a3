"""Collision prediction by the closest point of approach (paper Sec. 3.1, Eq. 7-10).

For each intruder, with the relative position d = p_intruder - p_own (m) and the relative velocity
V_r = V_2 - V_1 = v_intruder - v_own (m/s, Eq. 9), the predicted miss vector is (Eq. 7, 8)

    d_m = V̂_r × (d × V̂_r) = d - (d · V̂_r) V̂_r,

the component of d perpendicular to the relative motion, i.e. the relative position at the closest
point of approach (CPA), reached at t_cpa = -d · V_r / |V_r|^2 (s). A conflict is declared when the miss
distance is within the safety separation, |d_m| <= r_safe (Eq. 10; the prose of Sec. 3.1 states the test
the wrong way round, see docs/planner.md), AND the CPA lies ahead within the look-ahead window,
0 <= t_cpa <= lookahead_s. When |V_r| -> 0 the separation never changes: the miss distance is the current
distance and t_cpa = 0.

The prediction uses only the current measured states (constant velocity), never future truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Prediction", "predict_conflicts", "predict_conflict_scalar", "REL_SPEED_EPS_MPS"]

REL_SPEED_EPS_MPS = 1e-9
"""Below this relative speed (m/s) the relative motion is treated as zero (separation constant)."""


@dataclass(frozen=True, eq=False)
class Prediction:
    """Per-intruder closest-approach prediction: miss distance (m), time of CPA (s), conflict flag."""

    miss_m: np.ndarray     # (K,) |d_m| of Eq. 7
    t_cpa_s: np.ndarray    # (K,) time of closest approach from now (negative: already past)
    conflict: np.ndarray   # (K,) bool: Eq. 10 and 0 <= t_cpa <= lookahead


def predict_conflicts(own_pos: np.ndarray, own_vel: np.ndarray, intr_pos: np.ndarray, intr_vel: np.ndarray,
                      r_safe_m: float, lookahead_s: float) -> Prediction:
    """Closest-approach prediction for K intruders at once (Eq. 7-10), vectorised.

    ``own_pos``, ``own_vel``: (2,) m and m/s; ``intr_pos``, ``intr_vel``: (K, 2). ``r_safe_m``: safety
    separation (m); ``lookahead_s``: only closest approaches within [0, lookahead_s] count as conflicts.
    """
    p1 = np.asarray(own_pos, dtype=float).reshape(2)
    v1 = np.asarray(own_vel, dtype=float).reshape(2)
    p2 = np.asarray(intr_pos, dtype=float).reshape(-1, 2)
    v2 = np.asarray(intr_vel, dtype=float).reshape(-1, 2)
    if p2.shape != v2.shape:
        raise ValueError(f"intr_pos {p2.shape} and intr_vel {v2.shape} must have the same shape (K, 2)")
    if len(p2) <= SMALL_K:
        return _predict_few(p1.tolist(), v1.tolist(), p2.tolist(), v2.tolist(), r_safe_m, lookahead_s)
    d = p2 - p1                                   # relative position of the intruder (m)
    vr = v2 - v1                                  # Eq. 9 (m/s)
    vx, vy = vr[:, 0], vr[:, 1]                   # columns: cheaper than einsum for the few intruders of a tick
    vr2 = vx * vx + vy * vy
    moving = vr2 > REL_SPEED_EPS_MPS**2
    safe_vr2 = np.where(moving, vr2, 1.0)
    t_cpa = np.where(moving, -(d[:, 0] * vx + d[:, 1] * vy) / safe_vr2, 0.0)
    # Eq. 7 in 2-D: d_m = d - (d . V̂r) V̂r = d + t_cpa * Vr (the relative position at the CPA)
    dm = d + t_cpa[:, None] * vr
    miss = np.hypot(dm[:, 0], dm[:, 1])
    conflict = (miss <= r_safe_m) & (t_cpa >= 0.0) & (t_cpa <= lookahead_s)
    return Prediction(miss_m=miss, t_cpa_s=t_cpa, conflict=conflict)


SMALL_K = 8
"""Up to this many intruders the same formulas run on floats: numpy's per-call cost (~1 us an operation
here) exceeds the arithmetic for a handful of intruders, and the loop checks conflicts at 10 Hz."""


def _predict_few(p1: list[float], v1: list[float], p2: list[list[float]], v2: list[list[float]], r_safe_m: float,
                 lookahead_s: float) -> Prediction:
    miss, tc, conf = [], [], []
    for (px, py), (wx, wy) in zip(p2, v2, strict=True):
        dx, dy = px - p1[0], py - p1[1]
        vx, vy = wx - v1[0], wy - v1[1]
        vr2 = vx * vx + vy * vy
        t = -(dx * vx + dy * vy) / vr2 if vr2 > REL_SPEED_EPS_MPS**2 else 0.0
        m = math.hypot(dx + t * vx, dy + t * vy)
        miss.append(m)
        tc.append(t)
        conf.append(m <= r_safe_m and 0.0 <= t <= lookahead_s)
    return Prediction(miss_m=np.array(miss, dtype=float), t_cpa_s=np.array(tc, dtype=float),
                      conflict=np.array(conf, dtype=bool))


def predict_conflict_scalar(own_pos: tuple[float, float], own_vel: tuple[float, float],
                            intr_pos: tuple[float, float], intr_vel: tuple[float, float],
                            r_safe_m: float, lookahead_s: float) -> tuple[float, float, bool]:
    """Reference for one intruder, written literally from Eq. 7-10 with 3-D cross products.

    Returns ``(miss_m, t_cpa_s, conflict)``. Used by the tests to check :func:`predict_conflicts`.
    """
    d = (intr_pos[0] - own_pos[0], intr_pos[1] - own_pos[1], 0.0)
    vr = (intr_vel[0] - own_vel[0], intr_vel[1] - own_vel[1], 0.0)
    speed = math.sqrt(vr[0] ** 2 + vr[1] ** 2)
    if speed <= REL_SPEED_EPS_MPS:
        miss = math.hypot(d[0], d[1])
        return float(miss), 0.0, bool(miss <= r_safe_m)

    def cross(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
        return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])

    vhat = (vr[0] / speed, vr[1] / speed, 0.0)            # Eq. 8
    dm = cross(vhat, cross(d, vhat))                      # Eq. 7
    miss = math.sqrt(dm[0] ** 2 + dm[1] ** 2 + dm[2] ** 2)
    t_cpa = -(d[0] * vr[0] + d[1] * vr[1]) / speed**2
    conflict = bool(miss <= r_safe_m and 0.0 <= t_cpa <= lookahead_s)   # Eq. 10 + look-ahead window
    return float(miss), float(t_cpa), conflict
