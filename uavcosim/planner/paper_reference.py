"""The paper's own flatness reference (Sec. 3.4, Eq. 25-39): ``controller.reference = "paper"``.

:func:`build_paper_reference` takes the same arguments and returns the same :class:`Reference` as
:func:`uavcosim.planner.flatness.build_reference` (the default, ``"guidance"``), built the way Sec. 3.4 describes:

- **Heading (F3) by Eq. 27.** Every heading change R3 of the path (every corner of the polyline through the MDP
  points, and the turn from the vehicle's heading onto the path) is one Eq. 27 transition
  psi(t) = psi0 + R3 [1 - (1 + w t) e^(-w t)], w = 5.83 / t_s (Eq. 31), with t_s the shortest settling time that
  keeps its roll within the limit, Eq. 35 at ``max_roll_rad``, and at least :data:`MIN_SETTLING_S`. Yaw rate and
  yaw acceleration are its true derivatives: Eq. 28 as printed (w^2 R3 e^(-w t)) is not the derivative of Eq. 27,
  which is w^2 R3 t e^(-w t); Eq. 29 and Eq. 33 agree with the true one, so we use it.
- **Roll by Eq. 25-26.** phi = atan(V psi_dot / g), phi_dot = V psi_ddot / g * g^2 / (g^2 + V^2 psi_dot^2) and
  its derivative. The peak roll of each transition alone is Eq. 33 <= max_roll_rad (Eq. 34).
- **Timing and overlap** (the paper is silent). A corner's transition is placed so that its mean time (the
  centroid of its yaw-rate pulse, 2 / w after its start) falls at the time the path reaches the corner at speed
  V, counted from the start's projection on the path; to first order in R3 the reference then leaves the corner
  on the next leg's line. Transitions of corners near or behind the projection may thus have started before
  ``t0_s``: they are *under way* and only their remaining part is flown. Overlapping transitions are summed; where
  the sum exceeds the roll limit, the settling times of the transitions that add up there are stretched (Eq. 35
  is a lower bound) until it does not.
- **Start** (the paper is silent). The reference starts at the vehicle's position, yaw and roll. The path's
  corners give its heading plan Theta(t) (the first segment's heading plus the corners' transitions); the first
  transition (starting at ``t0_s``) turns from ``start.yaw_rad`` to Theta(t0) + Delta, the direction toward the
  path: Delta = -atan(e / L) for a lateral offset e from the path and a join point L = V * :data:`JOIN_S` ahead,
  and a second transition of -Delta, centred at the join point, turns back onto the path's heading there. The
  vehicle may be banked: the first transition is the critically damped response of Eq. 27's second-order system
  from the initial yaw rate g tan(phi0) / V (Eq. 25 at the measured roll) less the path plan's own rate at t0,
  i.e. Eq. 27 plus r0 t e^(-w t), which has no net heading change. So the reference's roll equals the vehicle's
  at t0, and a vehicle rebuilt mid-turn on its plan continues the turn under way instead of restarting it.
- **Positions (F1, F2) by Eq. 36-39.** x(t) and y(t) are degree-4 polynomials in time between consecutive points
  of: the start, the join point, and the path's MDP points after it, at times given by arc length at speed V;
  the five conditions of each piece: the two end positions (Eq. 38-39), the velocities at both ends along the
  polyline's tangent there (central differences, Catmull-Rom; at the start the vehicle's velocity V along its
  yaw), and the acceleration at the piece's start: the coordinated-turn acceleration V psi_dot_r normal to psi_r
  of the heading reference at that time (so the flat outputs x, y agree with F3 at the MDP points; continuity of
  acceleration with the previous piece instead was tried and drifts, 90 m on a 40-corner zigzag). Positions and
  velocities are continuous; accelerations jump at the points. Past the last point they go straight on at V
  along the last chord. They are *not* the integral of V (cos psi, sin psi): the paper's x, y pass through the MDP
  points, while the heading reference (what the controller tracks) cuts the corners; ``docs/flatness.md``
  measures the difference.

``horizon_s`` limits how long the reference is built for (None: the whole path until every transition has
settled); ``curvature_feedforward`` is accepted for the builder interface and ignored (the paper's construction
is the same for every path). Beyond ``t_end_s`` the reference flies straight at its last heading (the
:class:`Reference` contract). Everything is evaluated in closed form, vectorised with numpy.
"""

from __future__ import annotations

import math

import numpy as np

from uavcosim.airframe import G_MPS2
from uavcosim.errors import FlatnessError
from uavcosim.planner.flatness import (
    EQ31_CONSTANT,
    Reference,
    ReferenceStart,
    clean_waypoints,
    eq33_peak_roll,
    eq35_min_settling_time,
    thin_polyline,
)

__all__ = ["build_paper_reference", "PaperReference", "MIN_SETTLING_S", "JOIN_S", "DEFAULT_DT_S"]

DEFAULT_DT_S = 0.02
MIN_SETTLING_S = 2.5
"""Floor (s) on the settling time of a transition. Eq. 35 is a lower bound and scales with R3: a heading change
of a few hundredths of a radian at exactly the Eq. 35 bound would still reach the roll limit, for a fraction of a
second. 2.5 s is the guidance reference's roll settling time; it binds only for heading changes below
MIN_SETTLING_S g tan(phi_max) / (5.83 V e^-1) (0.22 rad = 12.7 deg at 30 m/s and 30 deg; 0.18 rad at 25 deg)."""
JOIN_S = 3.0
"""The join point is this many seconds of flight (V * 3 s = 90 m at 30 m/s) of arc ahead of the start's projection
on the path: the pull-in aims there."""
MIN_CHORD_M = 2.0
"""MDP points closer than this to the previous one are dropped (a chord of centimetres has no direction)."""
STRETCH_ITERATIONS = 200
"""Passes of the overlap stretch (each multiplies the settling times that add up beyond the limit)."""
MAX_STRETCH = 20.0
"""No transition's settling time is stretched beyond 20 times its Eq. 35 value (or floor). Some sums cannot be
brought within the limit by stretching (a banked start at the limit with a same-signed turn under way); without a
cap the stretch grew without bound (settling times of hours, references of gigabytes). At the cap the roll
reference is clipped to the limit and ``PaperReference.roll_limited`` is set."""
MAX_TAIL_S = 600.0
"""A reference built without a horizon ends at most this long (s) after the path's end, however slowly its last
transitions settle."""
STRETCH_MARGIN = 1.01
"""Each stretch overshoots the factor the overlap needs by 1 % (the stretch also moves the transitions)."""
_WINDOW_U = 25.0     # beyond w t = 25 a transition has settled: (1 + 25) e^-25 = 4e-10
_CHUNK = 512         # grid points evaluated together


class PaperReference(Reference):
    """A :class:`Reference` built by :func:`build_paper_reference`, with its construction.

    Attributes:
        transitions: dict of arrays, one entry per Eq. 27 transition: ``corner_s`` (the time the path reaches its
            corner; ``t0_s`` for the first), ``start_s`` (when it starts), ``amplitude_rad`` (R3),
            ``settling_s`` (t_s, after any stretch), ``eq35_s`` (Eq. 35 at the roll limit), ``rate0_rps`` (the
            initial yaw rate of the first transition, 0 for the others), ``peak_roll_rad`` (Eq. 33 for R3, t_s:
            the transition's own peak roll), ``stretched`` (bool).
        points_m: (M, 2) the points the position polynomials pass through: the start, the join point, the MDP points
            after it.
        point_times_s: (M,) their times (s).
        stretch_passes: how many overlap-stretch passes were needed.
        roll_limited: the stretch could not keep the summed yaw rate within g tan(phi_max) / V everywhere
            (:data:`MAX_STRETCH`): the roll reference is clipped to the limit where it would exceed it.
        flown_grid_m: (n, 2) where the aircraft flies on the grid's times (:meth:`flown_xy_many`).
    """

    transitions: dict[str, np.ndarray]
    points_m: np.ndarray
    point_times_s: np.ndarray
    stretch_passes: int
    roll_limited: bool          # the stretch reached MAX_STRETCH: the roll reference is clipped to the limit there
    flown_grid_m: np.ndarray   # (n, 2) the integral of V (cos psi_r, sin psi_r) from the start, on the grid

    def flown_xy_many(self, ts: np.ndarray) -> np.ndarray:
        """Where the aircraft flies (m) when it tracks the Eq. 27 heading at V: the integral of
        V (cos psi_r, sin psi_r) from the start, shape (n, 2), straight on after the end. The Eq. 37 positions
        (:meth:`xy_many`) pass through the MDP points, but the roll and yaw the controller tracks do not follow
        them (the aircraft cuts a grid path's corners, up to ~250 m on Case 3's paper-model plans): the plan-check
        must test where the aircraft goes."""
        ts = np.asarray(ts, dtype=float)
        tg = self.grid_times_s
        fg = self.flown_grid_m
        xy = np.column_stack([np.interp(ts, tg, fg[:, 0]), np.interp(ts, tg, fg[:, 1])])
        after = ts > self.t_end_s
        if np.any(after):
            psi_end = float(self._grid[-1, 2])
            d = (ts[after] - self.t_end_s) * self.speed_mps
            xy[after, 0] = fg[-1, 0] + d * math.cos(psi_end)
            xy[after, 1] = fg[-1, 1] + d * math.sin(psi_end)
        return xy


# ------------------------------------------------------------------------------------------ the transitions
def _chunks(n: int):
    for lo in range(0, n, _CHUNK):
        yield lo, min(n, lo + _CHUNK)


def _yaw_rate(T: np.ndarray, tau: np.ndarray, w: np.ndarray, R: np.ndarray, r0: np.ndarray) -> np.ndarray:
    """(K, n) yaw-rate contribution of each transition at the times T."""
    dt = T[None, :] - tau[:, None]
    u = w[:, None] * dt
    on = dt >= 0.0
    u = np.where(on, u, 0.0)
    e = np.where(on, np.exp(-u), 0.0)
    return (R * w)[:, None] * u * e + r0[:, None] * (1.0 - u) * e


def _heading(T: np.ndarray, tau: np.ndarray, w: np.ndarray, R: np.ndarray, r0: np.ndarray, psi0: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """psi and its first three derivatives at the times T: psi0 + sum of the transitions (Eq. 27 and its true
    derivatives; the first transition with its initial-rate term r0 t e^(-w t))."""
    n = len(T)
    psi = np.full(n, float(psi0))
    d1, d2, d3 = np.zeros(n), np.zeros(n), np.zeros(n)
    settle_t = tau + _WINDOW_U / w
    for lo, hi in _chunks(n):
        t_lo, t_hi = T[lo], T[hi - 1]
        psi[lo:hi] += np.sum(R[settle_t < t_lo])           # settled before the chunk: their whole step
        act = (tau <= t_hi) & (settle_t >= t_lo)
        if not np.any(act):
            continue
        ta, wa, Ra, ra = tau[act], w[act], R[act], r0[act]
        dt = T[None, lo:hi] - ta[:, None]
        on = dt >= 0.0
        u = np.where(on, wa[:, None] * dt, 0.0)
        e = np.where(on, np.exp(-u), 0.0)
        Rc, rc, wc = Ra[:, None], ra[:, None], wa[:, None]
        F = np.where(on, 1.0 - (1.0 + u) * e, 0.0)
        psi[lo:hi] += np.sum(Rc * F + rc * dt * e, axis=0)
        d1[lo:hi] += np.sum(Rc * wc * u * e + rc * (1.0 - u) * e, axis=0)
        d2[lo:hi] += np.sum(Rc * wc**2 * (1.0 - u) * e + rc * wc * (u - 2.0) * e, axis=0)
        d3[lo:hi] += np.sum(Rc * wc**3 * (u - 2.0) * e + rc * wc**2 * (3.0 - u) * e, axis=0)
    return psi, d1, d2, d3


def _stretch_factors(T: np.ndarray, tau: np.ndarray, w: np.ndarray, R: np.ndarray, r0: np.ndarray,
                     rate_max: float) -> np.ndarray | None:
    """Per transition, the factor its settling time must grow by so that the sum stays within ``rate_max`` on T,
    or None when it already does.

    At a time where |sum| > rate_max, with S the same-signed contributions and O the rest (<= 0 along that sign),
    dividing the same-signed ones by f = S / (rate_max - O) would bring it back; each transition takes the largest
    f of the times it adds up at (a stretch also moves and reshapes a transition, hence the passes)."""
    out = np.ones(len(tau))
    any_bad = False
    settle_t = tau + _WINDOW_U / w
    for lo, hi in _chunks(len(T)):   # a chunk at a time, with the transitions under way in it (as _heading)
        act = np.flatnonzero((tau <= T[hi - 1]) & (settle_t >= T[lo]))
        if not act.size:
            continue
        C = _yaw_rate(T[lo:hi], tau[act], w[act], R[act], r0[act])
        tot = C.sum(axis=0)
        bad = np.abs(tot) > rate_max * (1.0 + 1e-9)
        if not np.any(bad):
            continue
        any_bad = True
        Cb = C[:, bad] * np.sign(tot[bad])[None, :]
        same = Cb > 1e-12 * rate_max
        s = np.sum(np.where(same, Cb, 0.0), axis=0)
        o = np.sum(np.where(same, 0.0, Cb), axis=0)
        f = s / (rate_max - np.minimum(o, 0.0))
        out[act] = np.maximum(out[act], np.max(np.where(same, f[None, :], 1.0), axis=1))
    return out if any_bad else None


# ------------------------------------------------------------------------------------------- the positions
def _quartic_pieces(P: np.ndarray, tp: np.ndarray, v0: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """(M-1, 5, 2) coefficients (local time from each piece's start) of the Eq. 37 pieces through P at tp.

    Conditions of piece k (Eq. 38-39 and the choices of the module docstring): p(0) = P_k, p(h) = P_k+1,
    p'(0) = v_k, p'(h) = v_k+1 (``v0`` at the start, central differences inside, the last chord at the end) and
    p''(0) = acc_k, the coordinated-turn acceleration of the heading reference at t_k."""
    m = len(P)
    vel = np.empty_like(P)
    vel[0] = v0
    if m > 2:
        vel[1:-1] = (P[2:] - P[:-2]) / (tp[2:] - tp[:-2])[:, None]
    vel[-1] = (P[-1] - P[-2]) / (tp[-1] - tp[-2])
    h = (tp[1:] - tp[:-1])[:, None]
    c0, c1, c2 = P[:-1], vel[:-1], 0.5 * acc[:-1]
    D = P[1:] - c0 - c1 * h - c2 * h * h           # = c3 h^3 + c4 h^4
    E = vel[1:] - c1 - 2.0 * c2 * h                # = 3 c3 h^2 + 4 c4 h^3
    c4 = (E - 3.0 * D / h) / h**3
    c3 = (D - c4 * h**4) / h**3
    return np.stack([c0, c1, c2, c3, c4], axis=1)


def _positions(T: np.ndarray, P: np.ndarray, tp: np.ndarray, coef: np.ndarray, speed: float) -> np.ndarray:
    """(n, 2) the Eq. 37 positions at T; straight on at ``speed`` along the last chord past the last point."""
    k = np.clip(np.searchsorted(tp, T, side="right") - 1, 0, len(tp) - 2)
    s = (T - tp[k])[:, None]
    c = coef[k]
    xy = c[:, 0] + s * (c[:, 1] + s * (c[:, 2] + s * (c[:, 3] + s * c[:, 4])))
    past = T > tp[-1]
    if np.any(past):
        d = P[-1] - P[-2]
        u = d / max(float(np.hypot(*d)), 1e-12)
        xy[past] = P[-1] + (T[past] - tp[-1])[:, None] * speed * u
    return xy


# -------------------------------------------------------------------------------------------- the path
def _project(w: np.ndarray, p0: np.ndarray) -> tuple[float, float, float]:
    """The start's projection on the closest of the path's first three segments (the last one extended beyond the
    path's end): (arc length s_p (m), signed lateral offset e (m, > 0 left of the path), the segment's heading)."""
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(w, axis=0).T))])
    best = None
    for k in range(min(3, len(w) - 1)):
        a, b = w[k], w[k + 1]
        ab = b - a
        f = float(np.clip(np.dot(p0 - a, ab) / np.dot(ab, ab), 0.0, 1.0 if k < len(w) - 2 else np.inf))
        d = float(np.hypot(*(p0 - a - f * ab)))
        if best is None or d < best[0] - 1e-9:
            ln = float(np.hypot(*ab))
            e = float(ab[0] * (p0[1] - a[1]) - ab[1] * (p0[0] - a[0])) / ln
            best = (d, cum[k] + f * ln, e, math.atan2(ab[1], ab[0]))
    return best[1], best[2], best[3]


def _point_at(w: np.ndarray, cum: np.ndarray, s: float) -> np.ndarray:
    """The point at arc length s on the path, extended straight beyond its end."""
    k = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(w) - 2))
    d = w[k + 1] - w[k]
    return w[k] + (s - cum[k]) / float(np.hypot(*d)) * d


def _wrap(a):
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def _eq27_state(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, dF/du) of the unit Eq. 27 step at u = w t >= 0."""
    e = np.exp(-u)
    return 1.0 - (1.0 + u) * e, u * e


class _Layout:
    """The transitions of one build, given their stretch factors: the turn onto the path at t0 (index 0), the
    pull-in's return at the join point (index 1) and one per corner of the path (2...)."""

    def __init__(self, V, t0, psi0, rate0, theta_first, R_corner, t_corner, delta, t_join, phi_max, floor):
        self.V, self.t0, self.psi0, self.rate0 = V, t0, psi0, rate0
        self.theta_first, self.R_corner, self.t_corner = theta_first, R_corner, t_corner
        self.delta, self.t_join, self.phi_max, self.floor = delta, t_join, phi_max, floor
        self.eq35_corner = np.array([eq35_min_settling_time(r, V, phi_max) for r in R_corner])

    def settle(self, R: np.ndarray, eq35: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        if eq35 is None:
            eq35 = np.array([eq35_min_settling_time(r, self.V, self.phi_max) for r in R])
        return np.maximum(eq35, self.floor), eq35

    def build(self, stretch: np.ndarray):
        """(tau, w, R, r0, t_s, Eq. 35 t_s, heading offset, corner times) of every transition."""
        t0 = self.t0
        base_c, _ = self.settle(self.R_corner, self.eq35_corner)
        ts_c = stretch[2:] * base_c
        w_c = EQ31_CONSTANT / ts_c
        tau_c = self.t_corner - 2.0 / w_c                       # the yaw-rate centroid at the corner
        u0 = np.maximum(w_c * (t0 - tau_c), 0.0)
        F0, dF0 = _eq27_state(u0)
        Theta0 = self.theta_first + float(np.sum(self.R_corner * F0))          # the path's heading plan at t0
        Theta_dot0 = float(np.sum(self.R_corner * w_c * dF0))
        R0 = float(_wrap(Theta0 + self.delta - self.psi0))
        r0 = self.rate0 - Theta_dot0
        (base0, base1), (e0, e1) = self.settle(np.array([R0, self.delta]))
        ts0, ts1 = stretch[0] * base0, stretch[1] * base1
        w0, w1 = EQ31_CONSTANT / ts0, EQ31_CONSTANT / ts1
        tau1 = max(t0, self.t_join - 2.0 / w1)
        tau = np.concatenate([[t0, tau1], tau_c])
        w = np.concatenate([[w0, w1], w_c])
        R = np.concatenate([[R0, -self.delta], self.R_corner])
        rr = np.zeros(len(R))
        rr[0] = r0
        ts = np.concatenate([[ts0, ts1], ts_c])
        eq35 = np.concatenate([[e0, e1], self.eq35_corner])
        corner = np.concatenate([[t0, self.t_join], self.t_corner])
        offset = self.psi0 - float(np.sum(self.R_corner * F0))  # psi(t0) = psi0: the part already due is dropped
        return tau, w, R, rr, ts, eq35, offset, corner


def build_paper_reference(waypoints_m: np.ndarray, t0_s: float, start: ReferenceStart, speed_mps: float,
                          max_roll_rad: float, *, horizon_s: float | None = None, curvature_feedforward: bool = False,
                          dt_s: float = DEFAULT_DT_S, min_settling_s: float = MIN_SETTLING_S,
                          join_s: float = JOIN_S, roll_settling_time_s: float | None = None) -> PaperReference:
    """The paper's reference (Sec. 3.4, Eq. 25-39) along ``waypoints_m`` from ``start`` at ``t0_s``.

    Args:
        waypoints_m: (N, 2) the MDP points (m); one point (or all equal): fly straight on at the start heading.
        t0_s: start time (s).
        start: the vehicle's measured state; its position, yaw and roll are the reference's initial values (the
            initial yaw rate is g tan(roll) / V, Eq. 25; ``yaw_rate_rps`` and ``roll_rate_rps`` are not used).
        speed_mps: V (m/s), constant.
        max_roll_rad: the roll limit of Eq. 34-35 (rad).
        horizon_s: build only this long (s); None: until every transition has settled past the path's end.
        curvature_feedforward: ignored (the builder interface's flag; the paper's construction is the same for
            every path).
        dt_s: grid step (s).
        min_settling_s: floor on each transition's settling time (s), :data:`MIN_SETTLING_S`.
        join_s: the join point's distance ahead of the start's projection, in seconds of flight at V,
            :data:`JOIN_S`.
        roll_settling_time_s: the builder interface's roll-shaping settling time (s), asked for by the loop for a
            path that needs a faster roll-in (the last-resort search's escape); when given, it replaces
            ``min_settling_s`` as the floor.

    Returns:
        The :class:`PaperReference` (``start_projected`` is set when the start roll had to be clipped to the
        limit).

    Raises:
        FlatnessError: a non-finite or out-of-range input, or a malformed ``waypoints_m``.
    """
    del curvature_feedforward
    if roll_settling_time_s is not None:
        min_settling_s = roll_settling_time_s
    vals = (t0_s, start.x_m, start.y_m, start.yaw_rad, start.roll_rad, speed_mps, max_roll_rad, dt_s,
            min_settling_s, join_s)
    if not all(math.isfinite(float(v)) for v in vals):
        raise FlatnessError(f"build_paper_reference: non-finite input {vals!r}")
    if speed_mps <= 0:
        raise FlatnessError(f"build_paper_reference: speed must be > 0, got {speed_mps!r}")
    if not 0 < max_roll_rad < math.radians(80.0):
        raise FlatnessError(f"build_paper_reference: max_roll_rad must be in (0, 80 deg), got {max_roll_rad!r}")
    if dt_s <= 0 or min_settling_s <= 0 or join_s <= 0:
        raise FlatnessError("build_paper_reference: dt_s, min_settling_s and join_s must be > 0")
    if horizon_s is not None and not (math.isfinite(horizon_s) and horizon_s > 0):
        raise FlatnessError(f"build_paper_reference: horizon_s must be > 0, got {horizon_s!r}")
    V, t0, psi0 = float(speed_mps), float(t0_s), float(start.yaw_rad)
    L = join_s * V
    p0 = np.array([start.x_m, start.y_m], dtype=float)
    w = clean_waypoints(waypoints_m)
    if len(w) > 1:
        w = thin_polyline(w, MIN_CHORD_M)
    if len(w) == 1 or (len(w) == 2 and np.hypot(*(w[1] - w[0])) < MIN_CHORD_M):
        w = np.vstack([p0, p0 + 10.0 * L * np.array([math.cos(psi0), math.sin(psi0)])])
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(w, axis=0).T))])
    s_p, e_lat, _ = _project(w, p0)
    # -- the path's heading plan: one Eq. 27 transition per corner, at the time the path reaches it at V
    theta = np.arctan2(np.diff(w[:, 1]), np.diff(w[:, 0]))
    R_c = _wrap(np.diff(theta))
    t_c = t0 + (cum[1:-1] - s_p) / V
    keep = np.abs(R_c) > 1e-9
    R_c, t_c = R_c[keep], t_c[keep]
    # -- the start: roll clipped to the limit, the pull-in toward the join point L ahead, and back on the path there
    phi0 = min(max(float(start.roll_rad), -max_roll_rad), max_roll_rad)
    projected = phi0 != float(start.roll_rad)
    delta = -math.atan2(e_lat, L)
    layout = _Layout(V, t0, psi0, G_MPS2 * math.tan(phi0) / V, float(theta[0]), R_c, t_c, delta, t0 + L / V,
                     max_roll_rad, min_settling_s)
    rate_max = G_MPS2 * math.tan(max_roll_rad) / V
    stretch = np.ones(len(R_c) + 2)

    t_path = max(cum[-1] - s_p, 0.0) / V

    def t_end_of(tau_, w_) -> float:
        t_full = min(max(t0 + t_path, float(np.max(tau_ + _WINDOW_U / w_))), t0 + t_path + MAX_TAIL_S)
        return min(t_full, t0 + horizon_s) if horizon_s is not None else t_full

    passes, limited = 0, False
    for it in range(STRETCH_ITERATIONS):
        tau, w_k, R, r0, ts, eq35, offset, corner = layout.build(stretch)
        t_end = t_end_of(tau, w_k)
        T = t0 + dt_s * np.arange(int(math.ceil((t_end - t0) / dt_s - 1e-9)) + 1)
        rel = (tau <= T[-1]) & ((np.abs(R) > 0) | (r0 != 0))
        f = _stretch_factors(T, tau[rel], w_k[rel], R[rel], r0[rel], rate_max)
        if f is None:
            break
        if it >= STRETCH_ITERATIONS // 2:
            f = np.full_like(f, np.max(f))
        new = np.minimum(stretch[rel] * f * STRETCH_MARGIN, MAX_STRETCH)
        if np.all(new <= stretch[rel]):   # every transition that adds up there is at the cap
            limited = True
            break
        stretch[rel] = new
        passes += 1
    else:
        limited = True
    live = (np.abs(R) > 0) | (r0 != 0)
    tau, w_k, R, r0, ts, eq35, corner = tau[live], w_k[live], R[live], r0[live], ts[live], eq35[live], corner[live]
    psi, psid, psidd, psiddd = _heading(T, tau, w_k, R, r0, offset)
    a = V / G_MPS2
    q = 1.0 + (a * psid) ** 2
    roll = np.arctan(a * psid)
    roll_rate = a * psidd / q
    roll_acc = a * psiddd / q - 2.0 * a**3 * psid * psidd**2 / q**2
    np.clip(roll, -max_roll_rad, max_roll_rad, out=roll)     # rounding only: the stretch keeps |phi| <= phi_max
    # -- the positions: Eq. 37 pieces through the start, the join point and the path's points after it
    s_j = s_p + L
    after = np.flatnonzero(cum > s_j + MIN_CHORD_M)
    P = np.vstack([p0, _point_at(w, cum, s_j), w[after]])
    tp = t0 + np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(P, axis=0).T))]) / V
    psi_p, psid_p, _, _ = _heading(tp, tau, w_k, R, r0, offset)
    acc_p = V * psid_p[:, None] * np.column_stack([-np.sin(psi_p), np.cos(psi_p)])
    coef = _quartic_pieces(P, tp, V * np.array([math.cos(psi0), math.sin(psi0)]), acc_p)
    xy = _positions(T, P, tp, coef, V)
    grid = np.column_stack([xy[:, 0], xy[:, 1], psi, psid, psidd, roll, roll_rate, roll_acc])
    reached = float(tp[-1]) if len(after) else t0 + max(cum[-1] - s_p, 0.0) / V
    ref = PaperReference(t0, dt_s, grid, V, P, start, projected, max_roll_rad, min(reached, float(T[-1])))
    ref.transitions = {
        "corner_s": corner, "start_s": tau, "amplitude_rad": R, "settling_s": ts, "eq35_s": eq35, "rate0_rps": r0,
        "peak_roll_rad": np.array([eq33_peak_roll(r, t, V) for r, t in zip(R, ts, strict=True)]),
        "stretched": ts > np.maximum(eq35, min_settling_s) * (1.0 + 1e-12),
    }
    ref.points_m = P
    ref.point_times_s = tp
    vx, vy = V * np.cos(psi), V * np.sin(psi)
    half = 0.5 * dt_s
    ref.flown_grid_m = np.column_stack([
        p0[0] + np.concatenate([[0.0], np.cumsum(half * (vx[1:] + vx[:-1]))]),
        p0[1] + np.concatenate([[0.0], np.cumsum(half * (vy[1:] + vy[:-1]))])])
    ref.stretch_passes = passes
    ref.roll_limited = limited
    return ref
