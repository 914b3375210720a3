"""The world of a scenario as functions of time: intruder and target motion, forbidden clearance.

Intruders fly at constant velocity and change velocity at their maneuver times (piecewise-linear
position); the target moves at constant velocity. Everything is vectorised over time with numpy.
The planner never calls these with future times: it only sees the current measured state (Sec. 3.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavcosim.scenario import IntruderSpec, Rect, Scenario

__all__ = ["World", "intruder_state", "rect_clearance"]


def intruder_state(spec: IntruderSpec, t_s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and velocity (m/s) of an intruder at time(s) ``t_s``; shapes (..., 2)."""
    t = np.asarray(t_s, dtype=float)
    pos = np.asarray(spec.position_m, dtype=float) + t[..., None] * np.asarray(spec.velocity_mps, dtype=float)
    vel = np.broadcast_to(np.asarray(spec.velocity_mps, dtype=float), pos.shape).copy()
    v_prev = np.asarray(spec.velocity_mps, dtype=float)
    for m in spec.maneuvers:  # each maneuver adds the velocity change times the time since it
        v_new = np.asarray(m.velocity_mps, dtype=float)
        after = t >= m.at_s
        pos = pos + np.where(after[..., None], (t - m.at_s)[..., None] * (v_new - v_prev), 0.0)
        vel = np.where(after[..., None], v_new, vel)
        v_prev = v_new
    return pos, vel


def rect_clearance(rects: tuple[Rect, ...], xy: np.ndarray) -> np.ndarray:
    """Signed distance (m) from points ``xy`` (..., 2) to the nearest rectangle; negative inside."""
    xy = np.asarray(xy, dtype=float)
    if not rects:
        return np.full(xy.shape[:-1], np.inf)
    lo = np.array([r.min_m for r in rects])   # (R, 2)
    hi = np.array([r.max_m for r in rects])
    p = xy[..., None, :]                      # (..., 1, 2)
    d_out = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    outside = np.hypot(d_out[..., 0], d_out[..., 1])
    inside = np.minimum(np.minimum(p - lo, hi - p)[..., 0], np.minimum(p - lo, hi - p)[..., 1])
    signed = np.where(outside > 0, outside, -inside)
    return signed.min(axis=-1)


@dataclass(frozen=True)
class World:
    """Ground truth of a scenario's moving parts."""

    scenario: Scenario

    def intruders_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities of all intruders at ``t_s``: arrays (K, 2), (K, 2)."""
        if not self.scenario.intruders:
            return np.zeros((0, 2)), np.zeros((0, 2))
        states = [intruder_state(it, t_s) for it in self.scenario.intruders]
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def target_at(self, t_s: float | np.ndarray) -> np.ndarray:
        """Target position (m) at time(s) ``t_s``; shape (..., 2)."""
        t = np.asarray(t_s, dtype=float)
        tg = self.scenario.target
        return np.asarray(tg.position_m) + t[..., None] * np.asarray(tg.velocity_mps)

    def target_velocity(self) -> np.ndarray:
        return np.asarray(self.scenario.target.velocity_mps, dtype=float)
