"""The world of a scenario as functions of time: intruder and target motion, forbidden clearance.

Intruders fly straight or along circular arcs (coordinated turns at constant speed) and change velocity
and turn rate at their maneuver times; positions are exact (closed-form arcs, no integration). The target moves
at constant velocity. Everything is vectorised over time with numpy.
The planner never calls these with future times: it only sees the current measured state (Sec. 3.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavcosim.scenario import IntruderSpec, Rect, Scenario

__all__ = ["World", "intruder_state", "rect_clearance"]


def intruder_state(spec: IntruderSpec, t_s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and velocity (m/s) of an intruder at time(s) ``t_s``.

    The intruder starts at ``spec.position_m`` with ``spec.velocity_mps`` at t = 0 and flies straight (also
    before t = 0). At each maneuver time its velocity becomes the maneuver's ``velocity_mps`` (if given; else
    it keeps the velocity it has there) and it then turns at the maneuver's constant turn rate ω at constant
    speed until the next maneuver. Along a segment that starts at time t_k with p_k, v_k (τ = t - t_k, J the
    rotation by +90°, i.e. J (vx, vy) = (-vy, vx)):

        v(t) = R(ωτ) v_k,    p(t) = p_k + sin(ωτ)/ω · v_k + (1 - cos ωτ)/ω · J v_k,

    written with sinc so that ω → 0 is the straight line p_k + τ v_k. Position is continuous everywhere;
    velocity is continuous across a maneuver that only changes the turn rate.

    Args:
        spec: the intruder.
        t_s: time or array of times (s), any shape.

    Returns:
        ``(position_m, velocity_mps)``, each of shape ``t_s.shape + (2,)``.
    """
    t = np.asarray(t_s, dtype=float)
    if all(m.turn_rate_deg_s == 0.0 and m.velocity_mps is not None for m in spec.maneuvers):
        return _piecewise_linear_state(spec, t)
    # segment start states (scalars, in order), then every time evaluated on its segment at once
    starts = [0.0]
    p_k = [np.asarray(spec.position_m, dtype=float)]
    v_k = [np.asarray(spec.velocity_mps, dtype=float)]
    w_k = [0.0]
    for m in spec.maneuvers:
        p_end, v_end = _arc(p_k[-1], v_k[-1], w_k[-1], np.asarray(m.at_s - starts[-1]))
        starts.append(m.at_s)
        p_k.append(p_end)
        v_k.append(v_end if m.velocity_mps is None else np.asarray(m.velocity_mps, dtype=float))
        w_k.append(m.turn_rate_rps)
    seg = np.searchsorted(np.asarray(starts[1:]), t, side="right")   # 0 before the first maneuver
    tau = t - np.asarray(starts)[seg]
    return _arc(np.stack(p_k)[seg], np.stack(v_k)[seg], np.asarray(w_k)[seg], tau)


def _arc(p0: np.ndarray, v0: np.ndarray, w_rps: float | np.ndarray, tau_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact constant-speed, constant-turn-rate motion: state ``tau_s`` after (p0, v0) at turn rate ``w_rps``."""
    tau = np.asarray(tau_s, dtype=float)
    th = np.asarray(w_rps, dtype=float) * tau
    a = tau * np.sinc(th / np.pi)                       # sin(th)/w
    b = tau * 0.5 * th * np.sinc(th / (2 * np.pi))**2   # (1 - cos th)/w = 2 sin^2(th/2)/w
    c, s = np.cos(th), np.sin(th)
    vx, vy = v0[..., 0], v0[..., 1]
    pos = np.stack([p0[..., 0] + a * vx - b * vy, p0[..., 1] + a * vy + b * vx], axis=-1)
    vel = np.stack([c * vx - s * vy, s * vx + c * vy], axis=-1)
    return pos, vel


def _piecewise_linear_state(spec: IntruderSpec, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Straight segments only (every maneuver a velocity change without turn): the original formula, kept
    operation for operation so that existing scenarios and golden traces are reproduced bit for bit."""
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


CLEARANCE_CHUNK_PAIRS = 1 << 16
"""(point, rectangle) pairs evaluated at once by :func:`rect_clearance`: its temporaries stay at a few MB (about
150 bytes a pair) whatever the number of points (a run's ticks) and rectangles."""


def rect_clearance(rects: tuple[Rect, ...], xy: np.ndarray) -> np.ndarray:
    """Signed distance (m) from points ``xy`` (..., 2) to the nearest rectangle; negative inside.

    Evaluated over chunks of points (:data:`CLEARANCE_CHUNK_PAIRS`), so memory stays linear in the points; each
    value is computed by the same operations as at once, bit for bit."""
    xy = np.asarray(xy, dtype=float)
    if not rects:
        return np.full(xy.shape[:-1], np.inf)
    lo = np.array([r.min_m for r in rects])   # (R, 2)
    hi = np.array([r.max_m for r in rects])
    flat = xy.reshape(-1, 2)
    out = np.empty(flat.shape[0])
    step = max(1, CLEARANCE_CHUNK_PAIRS // len(rects))
    for k in range(0, flat.shape[0], step):
        p = flat[k:k + step, None, :]         # (n, 1, 2)
        d_out = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        outside = np.hypot(d_out[..., 0], d_out[..., 1])
        inside = np.minimum(np.minimum(p - lo, hi - p)[..., 0], np.minimum(p - lo, hi - p)[..., 1])
        signed = np.where(outside > 0, outside, -inside)
        out[k:k + step] = signed.min(axis=-1)
    return out.reshape(xy.shape[:-1]) if xy.ndim > 1 else out[0]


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
