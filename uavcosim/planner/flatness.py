"""Flyable reference from the planner's grid path (paper Sec. 3.4, Eq. 25-39).

The planner gives waypoints (cell centres, 30 m apart, turning up to 45 deg per 1-s step); the aircraft at
30 m/s and 25 deg roll turns on a ~197 m radius. :func:`build_reference` turns the waypoints into a
reference x_r, y_r, psi_r, psi_dot_r, psi_ddot_r, phi_r, phi_dot_r, phi_ddot_r(t) that

- is *flat-consistent*: the positions integrate V (cos psi_r, sin psi_r) (Eq. 1, theta = 0) and the roll
  is phi_r = atan(V psi_dot_r / g) (Eq. 25), so it is exactly the coordinated-turn flight of Eq. 4;
- keeps |phi_r| <= max_roll_rad everywhere, hence |psi_dot_r| <= g tan(phi_max) / V;
- has roll transitions shaped by Eq. 27 applied to the flat output F_3 = phi (the paper's own choice of
  flat outputs x, y, phi): the roll is the output of the critically damped second-order filter whose step
  response is Eq. 27, with natural frequency omega_n = 5.83 / t_s (Eq. 31). Its kernel is non-negative
  with unit mass, so phi_r is a weighted mean of bounded commands: the roll bound holds for *any* sequence
  of transitions (Eq. 35 guarantees it only for one isolated heading step). phi_r, phi_dot_r are
  continuous, phi_ddot_r finite;
- follows the polyline's geometry: the roll command is an L1 / look-ahead guidance law
  (a = 2 V^2 sin(eta) / L1 toward a point ``lookahead_m`` ahead on the polyline), clipped to max_roll_rad;
- starts continuous with the vehicle: position, heading, roll and roll rate equal the ReferenceStart, and
  psi_dot_r(t0) equals the measured yaw rate through a decaying blend c(t) = c0 (1 + a t) e^(-a t)
  (Eq. 25 holds exactly once the blend has decayed, a few seconds).

It is computed once per build on a fine time grid (exact propagation of the roll filter, Simpson for
heading and position, compiled with numba) and sampled by linear interpolation, which keeps the roll
bound (a convex combination of grid values). Beyond ``t_end_s`` the reference flies straight at the last
heading. Why this replaces the paper's degree-4 polynomials (Eq. 37-39) and what it achieves:
``docs/flatness.md``. :func:`eq27_profile`, :func:`eq33_peak_roll` and :func:`eq35_min_settling_time`
give the paper's single-transition formulas (used in the tests and the docs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from uavcosim.airframe import G_MPS2
from uavcosim.errors import FlatnessError

__all__ = ["ReferenceStart", "RefSample", "RefSamples", "Reference", "build_reference", "FlatnessError",
           "eq27_profile", "eq33_peak_roll", "eq35_min_settling_time", "omega_from_settling_time",
           "EQ31_CONSTANT", "cross_track_m", "thin_polyline"]

EQ31_CONSTANT = 5.83
"""omega_n t_s of Eq. 31 as the paper prints it. Note (1 + 5.83) e^(-5.83) = 0.020: 5.83 is the 2 % band;
Eq. 30's 5 % band would give 4.74. We keep the paper's 5.83 (the more conservative, slower shaping)."""

DEFAULT_DT_S = 0.02
DEFAULT_ROLL_SETTLING_S = 2.5     # Eq. 31: omega_n = 5.83 / 2.5 = 2.33 rad/s for the roll shaping filter
DEFAULT_LOOKAHEAD_S = 3.0         # look-ahead >= V * 3 s ...
DEFAULT_LOOKAHEAD_TURN_RADII = 1.0  # ... and >= this many minimum turn radii (197 m at 30 m/s, 25 deg)
DEFAULT_BLEND_RATE = 2.0          # rad/s, decay of the yaw-rate start blend
CARROT_SPEED_FRACTION = 0.5       # the look-ahead point advances at least at this fraction of V
FOLLOW_OMEGA_RPS = 0.4            # curvature feed-forward: natural frequency (rad/s) of the cross-track error ...
FOLLOW_ZETA = 0.8                 # ... and its damping
FOLLOW_MIN_CHORD_M = 2.0          # waypoints closer than this to the previous one are dropped (a tangent from a
                                  # chord of a few cm, where a prefix joins its plan, would point anywhere)


@dataclass(frozen=True, slots=True)
class ReferenceStart:
    """The vehicle's current (measured) state, where a new reference starts (m, rad, rad/s)."""

    x_m: float
    y_m: float
    yaw_rad: float
    yaw_rate_rps: float
    roll_rad: float
    roll_rate_rps: float


class RefSample(NamedTuple):
    """The reference at one time: x_r, y_r (m), psi_r (rad, unwrapped), its rates, phi_r and its rates.

    A NamedTuple: one is made per control tick."""

    t_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    yaw_rate_rps: float
    yaw_acc_rps2: float
    roll_rad: float
    roll_rate_rps: float
    roll_acc_rps2: float


@dataclass(frozen=True, slots=True)
class RefSamples:
    """:class:`RefSample` fields as arrays (for plots and tests)."""

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    yaw_rad: np.ndarray
    yaw_rate_rps: np.ndarray
    yaw_acc_rps2: np.ndarray
    roll_rad: np.ndarray
    roll_rate_rps: np.ndarray
    roll_acc_rps2: np.ndarray


_CHUNK_ROWS = 64  # rows converted to lists at a time by Reference.sample (1.3 s of reference at 0.02 s)
_COLS = ("x_m", "y_m", "yaw_rad", "yaw_rate_rps", "yaw_acc_rps2", "roll_rad", "roll_rate_rps", "roll_acc_rps2")


class Reference:
    """A reference on a uniform time grid from ``t0_s`` to ``t_end_s``; straight flight after the end."""

    def __init__(self, t0_s: float, dt_s: float, grid: np.ndarray, speed_mps: float, waypoints_m: np.ndarray,
                 start: ReferenceStart, start_projected: bool, max_roll_rad: float, t_path_end_s: float):
        self.t0_s = float(t0_s)
        self.dt_s = float(dt_s)
        self._grid = grid                     # (n, 8) in the order of _COLS
        self._chunk_lo = 0                    # rows [lo, lo + len(_chunk)) as lists: sample() interpolates
        self._chunk: list[list[float]] = []   # in floats, converting only the window it reads
        self._first = grid[0].tolist()
        self._last = grid[-1].tolist()
        self._n = grid.shape[0]
        self.t_end_s = self.t0_s + (self._n - 1) * self.dt_s
        self.speed_mps = float(speed_mps)
        self.waypoints_m = waypoints_m
        self.start = start
        self.start_projected = start_projected   # True if the start roll/rate had to be made admissible
        self.max_roll_rad = float(max_roll_rad)
        self.t_path_end_s = float(t_path_end_s)  # when the reference passes the last waypoint (<= t_end_s)

    def sample(self, t_s: float) -> RefSample:
        """The reference at ``t_s`` (s); before t0 the start values, after t_end straight flight."""
        u = (t_s - self.t0_s) / self.dt_s
        if u <= 0.0:
            r = self._first
            return RefSample(t_s, r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7])
        i = int(u)
        if i >= self._n - 1:
            r = self._last
            d = (t_s - self.t_end_s) * self.speed_mps
            c, s = math.cos(r[2]), math.sin(r[2])
            return RefSample(t_s, r[0] + d * c, r[1] + d * s, r[2], 0.0, 0.0, 0.0, 0.0, 0.0)
        f = u - i
        j = i - self._chunk_lo
        if j < 0 or j + 1 >= len(self._chunk):
            self._chunk_lo, j = i, 0
            self._chunk = self._grid[i:i + _CHUNK_ROWS].tolist()
        a, b = self._chunk[j], self._chunk[j + 1]
        return RefSample(t_s, a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]),
                         a[3] + f * (b[3] - a[3]), a[4] + f * (b[4] - a[4]), a[5] + f * (b[5] - a[5]),
                         a[6] + f * (b[6] - a[6]), a[7] + f * (b[7] - a[7]))

    def table(self) -> tuple[float, float, np.ndarray, float, float] | None:
        """What :meth:`sample` reads: ``(t0_s, dt_s, grid, speed_mps, t_end_s)``, the grid (n, 8) in the order of
        ``x_m, y_m, yaw_rad, yaw_rate_rps, yaw_acc_rps2, roll_rad, roll_rate_rps, roll_acc_rps2`` (the loop's
        compiled ticks sample it with the same arithmetic); None for a subclass with its own :meth:`sample`."""
        if type(self).sample is not Reference.sample:
            return None
        return self.t0_s, self.dt_s, self._grid, self.speed_mps, self.t_end_s

    def xy_many(self, ts: np.ndarray) -> np.ndarray:
        """Reference positions (m) at the times ``ts`` (s), shape (n, 2): :meth:`sample_many`'s x and y only
        (the loop checks every new reference against the forbidden rectangles with it)."""
        ts = np.asarray(ts, dtype=float)
        tg = self.t0_s + self.dt_s * np.arange(self._n)
        xy = np.column_stack([np.interp(ts, tg, self._grid[:, 0]), np.interp(ts, tg, self._grid[:, 1])])
        after = ts > self.t_end_s
        if np.any(after):
            last = self._grid[-1]
            d = (ts[after] - self.t_end_s) * self.speed_mps
            xy[after, 0] = last[0] + d * math.cos(last[2])
            xy[after, 1] = last[1] + d * math.sin(last[2])
        return xy

    def flown_xy_many(self, ts: np.ndarray) -> np.ndarray:
        """Where the aircraft flies (m) at the times ``ts`` (s) when it tracks this reference's heading at V, shape
        (n, 2): the plan-check tests these points. Here the reference's positions are that integral already, so it
        is :meth:`xy_many`; a reference whose positions are not (the paper's Eq. 37 polynomials) overrides it."""
        return self.xy_many(ts)

    def sample_many(self, ts: np.ndarray) -> RefSamples:
        """Vectorised :meth:`sample` for an array of times (s)."""
        ts = np.asarray(ts, dtype=float)
        tg = self.t0_s + self.dt_s * np.arange(self._n)
        out = {c: np.interp(ts, tg, self._grid[:, j]) for j, c in enumerate(_COLS)}
        after = ts > self.t_end_s
        if np.any(after):
            last = self._grid[-1]
            d = (ts[after] - self.t_end_s) * self.speed_mps
            out["x_m"][after] = last[0] + d * math.cos(last[2])
            out["y_m"][after] = last[1] + d * math.sin(last[2])
            for c in ("yaw_rate_rps", "yaw_acc_rps2", "roll_rad", "roll_rate_rps", "roll_acc_rps2"):
                out[c][after] = 0.0
        return RefSamples(t_s=ts, **out)

    @property
    def grid_times_s(self) -> np.ndarray:
        return self.t0_s + self.dt_s * np.arange(self._n)


# ---------------------------------------------------------------------------------------------- the paper
def omega_from_settling_time(t_s: float) -> float:
    """Eq. 31: natural frequency (rad/s) whose Eq. 27 response settles within 5 % at ``t_s`` (s)."""
    return EQ31_CONSTANT / t_s


def eq27_profile(t: np.ndarray, amplitude: float, omega_n: float, initial: float = 0.0
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 27-29: F = [1 - (1 + w t) e^(-w t)] R + R0 and its first two time derivatives."""
    t = np.asarray(t, dtype=float)
    e = np.exp(-omega_n * t)
    f = (1.0 - (1.0 + omega_n * t) * e) * amplitude + initial
    fd = omega_n**2 * amplitude * t * e
    fdd = omega_n**2 * amplitude * e * (1.0 - omega_n * t)
    return f, fd, fdd


def eq33_peak_roll(amplitude_rad: float, settling_time_s: float, speed_mps: float) -> float:
    """Eq. 33: peak roll (rad) of an Eq. 27 heading change of ``amplitude_rad`` settling in ``settling_time_s``."""
    return math.atan(EQ31_CONSTANT * speed_mps * abs(amplitude_rad) * math.exp(-1.0) / (G_MPS2 * settling_time_s))


def eq35_min_settling_time(amplitude_rad: float, speed_mps: float, max_roll_rad: float) -> float:
    """Eq. 35: the shortest settling time (s) of an Eq. 27 heading change keeping |phi| <= max_roll_rad."""
    return EQ31_CONSTANT * speed_mps * abs(amplitude_rad) * math.exp(-1.0) / (G_MPS2 * math.tan(max_roll_rad))


def cross_track_m(points_xy: np.ndarray, waypoints_m: np.ndarray) -> np.ndarray:
    """Distance (m) of each point (K, 2) to the polyline through ``waypoints_m`` (N, 2)."""
    p = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    w = np.asarray(waypoints_m, dtype=float).reshape(-1, 2)
    if len(w) == 1:
        return np.hypot(p[:, 0] - w[0, 0], p[:, 1] - w[0, 1])
    a, b = w[:-1], w[1:]
    ab = b - a
    l2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    ap = p[:, None, :] - a[None, :, :]
    s = np.clip(np.sum(ap * ab[None], axis=2) / l2[None], 0.0, 1.0)
    d = ap - s[..., None] * ab[None]
    return np.sqrt(np.min(np.sum(d * d, axis=2), axis=1))


# ---------------------------------------------------------------------------------------------- the kernel
@numba.njit(cache=True)
def _seg_proj(px, py, ax, ay, bx, by):
    dx, dy = bx - ax, by - ay
    l2 = dx * dx + dy * dy
    s = ((px - ax) * dx + (py - ay) * dy) / l2
    sc = min(max(s, 0.0), 1.0)
    ex, ey = px - (ax + sc * dx), py - (ay + sc * dy)
    return s, math.sqrt(ex * ex + ey * ey)


@numba.njit(cache=True)
def _point_at(wx, wy, cum, s):
    """Point at arc length s on the polyline, extended straight beyond both ends."""
    n = wx.shape[0]
    if s >= cum[n - 1]:
        k = n - 2
    else:
        k = 0
        while k < n - 2 and cum[k + 1] <= s:
            k += 1
    seg = cum[k + 1] - cum[k]
    f = (s - cum[k]) / seg
    return wx[k] + f * (wx[k + 1] - wx[k]), wy[k] + f * (wy[k + 1] - wy[k])


@numba.njit(cache=True)
def _arc_lengths(wx, wy):
    """Cumulative arc length (m) at each waypoint of the polyline."""
    n = wx.shape[0]
    cum = np.zeros(n)
    for k in range(n - 1):
        cum[k + 1] = cum[k] + math.hypot(wx[k + 1] - wx[k], wy[k + 1] - wy[k])
    return cum


@numba.njit(cache=True)
def _initial_segment(x0, y0, wx, wy):
    """The start's projection: (segment, fraction along it) on the closest of the first three segments."""
    n = wx.shape[0]
    seg = 0
    best = 1e300
    s0 = 0.0
    for k in range(min(3, n - 1)):
        sk, d = _seg_proj(x0, y0, wx[k], wy[k], wx[k + 1], wy[k + 1])
        if d < best - 1e-9:
            best = d
            seg = k
            s0 = sk
    return seg, s0


@numba.njit(cache=True)
def _simulate(wx, wy, x0, y0, psi0, phi0, phid0, c0, v, phi_max, omega, lookahead, carrot_speed, blend, dt,
              max_steps, out):
    """Fly the reference model on the grid; fills ``out`` (max_steps, 8); returns (rows, row where the
    projection passed the last waypoint or -1)."""
    g = 9.80665
    n = wx.shape[0]
    cum = _arc_lengths(wx, wy)
    total = cum[n - 1]
    seg, s0 = _initial_segment(x0, y0, wx, wy)
    s_here = cum[seg] + min(max(s0, 0.0), 1.0) * (cum[seg + 1] - cum[seg])
    s_carrot = s_here + lookahead
    a00, a01, a10, a11, b00, b01 = _filter_coefficients(omega, dt)
    x, y, psi, phi, phid = x0, y0, psi0, phi0, phid0
    gv = g / v
    passed_end = False
    i_end = -1
    rows = 0
    for i in range(max_steps):
        t = i * dt
        # -- progress: the closest segment between the current one and the carrot's (monotone), so loops
        #    tighter than the turn radius are cut instead of orbited
        k_c = seg
        while k_c < n - 2 and cum[k_c + 1] <= s_carrot:
            k_c += 1
        best = 1e300
        k_best = seg
        s_best = 0.0
        for k in range(seg, k_c + 1):
            sk, d = _seg_proj(x, y, wx[k], wy[k], wx[k + 1], wy[k + 1])
            if d < best - 1e-9:
                best = d
                k_best = k
                s_best = sk
        seg = k_best
        if seg == n - 2:
            s_new = cum[seg] + max(s_best, 0.0) * (cum[seg + 1] - cum[seg])   # extension beyond the end
        else:
            s_new = cum[seg] + min(max(s_best, 0.0), 1.0) * (cum[seg + 1] - cum[seg])
        s_here = max(s_here, s_new)
        if s_here >= total and not passed_end:
            passed_end = True
            i_end = i
        # -- the carrot: look-ahead ahead of the projection, and never slower than carrot_speed
        s_carrot = max(s_here + lookahead, s_carrot + carrot_speed * dt)
        lx, ly = _point_at(wx, wy, cum, s_carrot)
        l1 = math.hypot(lx - x, ly - y)
        eta = math.atan2(ly - y, lx - x) - psi
        eta = math.pi - (math.pi - eta) % (2.0 * math.pi)
        if abs(eta) < 0.5 * math.pi:
            se = math.sin(eta)
        else:
            se = 1.0 if eta > 0 else -1.0
        acc = 2.0 * v * v * se / max(l1, 1e-6)
        phic = math.atan(acc / g)
        phic = min(max(phic, -phi_max), phi_max)
        # -- the row, with the blend of the yaw rate (start continuity) and its derivative
        psid = _store(out, i, x, y, psi, phi, phid, phic, t, c0, blend, omega, gv)
        rows = i + 1
        if passed_end and abs(phi) < 1e-3 and abs(phid) < 1e-3 and abs(phic) < 1e-3:
            break
        x, y, psi, phi, phid = _advance(x, y, psi, phi, phid, psid, phic, t, c0, blend, gv, v, dt, a00, a01, a10,
                                        a11, b00, b01)
    return rows, i_end


@numba.njit(cache=True)
def _filter_coefficients(omega, dt):
    """The exact transition of the critically damped roll filter z = [phi - phi_c, phi_dot] over dt (a00..a11)
    and its first row over dt / 2 (b00, b01)."""
    e1 = math.exp(-omega * dt)
    h = 0.5 * dt
    e2 = math.exp(-omega * h)
    return (e1 * (1 + omega * dt), e1 * dt, -e1 * omega * omega * dt, e1 * (1 - omega * dt), e2 * (1 + omega * h),
            e2 * h)


@numba.njit(cache=True)
def _store(out, i, x, y, psi, phi, phid, phic, t, c0, blend, omega, gv):
    """Row i of the reference grid; returns psi_dot (the Eq. 25 yaw rate plus the start blend)."""
    eb = math.exp(-blend * t)
    c = c0 * (1.0 + blend * t) * eb
    cd = -c0 * blend * blend * t * eb
    phidd = omega * omega * (phic - phi) - 2.0 * omega * phid
    cphi = math.cos(phi)
    psid = gv * math.tan(phi) + c
    psidd = gv * phid / (cphi * cphi) + cd
    out[i, 0] = x
    out[i, 1] = y
    out[i, 2] = psi
    out[i, 3] = psid
    out[i, 4] = psidd
    out[i, 5] = phi
    out[i, 6] = phid
    out[i, 7] = phidd
    return psid


@numba.njit(cache=True)
def _advance(x, y, psi, phi, phid, psid, phic, t, c0, blend, gv, v, dt, a00, a01, a10, a11, b00, b01):
    """One step: the roll filter propagated exactly with the held command phic, heading and position by
    Simpson's rule over the step; returns (x, y, psi, phi, phi_dot) at t + dt."""
    h = 0.5 * dt
    z0 = phi - phic
    phi_m = phic + b00 * z0 + b01 * phid
    phi_1 = phic + a00 * z0 + a01 * phid
    phid_1 = a10 * z0 + a11 * phid
    ebm = math.exp(-blend * (t + h))
    eb1 = math.exp(-blend * (t + dt))
    psid_m = gv * math.tan(phi_m) + c0 * (1.0 + blend * (t + h)) * ebm
    psid_1 = gv * math.tan(phi_1) + c0 * (1.0 + blend * (t + dt)) * eb1
    psi_m = psi + h * (5.0 * psid + 8.0 * psid_m - psid_1) / 12.0
    psi_1 = psi + dt * (psid + 4.0 * psid_m + psid_1) / 6.0
    x += v * dt * (math.cos(psi) + 4.0 * math.cos(psi_m) + math.cos(psi_1)) / 6.0
    y += v * dt * (math.sin(psi) + 4.0 * math.sin(psi_m) + math.sin(psi_1)) / 6.0
    return x, y, psi_1, phi_1, phid_1


@numba.njit(cache=True)
def _simulate_ff(wx, wy, kv, hv, x0, y0, psi0, phi0, phid0, c0, v, phi_max, omega, lead_s, omega_c, zeta, blend,
                 dt, max_steps, out):
    """Fly the reference model along a flyable curve (kinematic plans); fills ``out`` (max_steps, 8); returns
    (rows, row where the projection passed the last waypoint or -1).

    The roll command is the curve's own coordinated-turn roll, read ``lead_s`` ahead of the projection (the roll
    filter's mean delay, 2 / omega), plus a linear path-following correction: lateral acceleration
    a = V^2 kappa - omega_c^2 e_y - 2 zeta omega_c V e_psi, which makes the small cross-track error e_y a
    second-order system with natural frequency omega_c and damping zeta. ``kv`` and ``hv`` are the curvature
    (1/m) and the tangent heading (rad, unwrapped) at each waypoint."""
    g = 9.80665
    n = wx.shape[0]
    cum = _arc_lengths(wx, wy)
    total = cum[n - 1]
    seg, _ = _initial_segment(x0, y0, wx, wy)
    a00, a01, a10, a11, b00, b01 = _filter_coefficients(omega, dt)
    x, y, psi, phi, phid = x0, y0, psi0, phi0, phid0
    gv = g / v
    passed_end = False
    i_end = -1
    rows = 0
    s_here = 0.0
    window = 2.0 * v
    for i in range(max_steps):
        t = i * dt
        # -- progress: the closest segment between the current one and 2 s of flight further on (monotone)
        best = 1e300
        k_best = seg
        s_best = 0.0
        k = seg
        while k < n - 1 and cum[k] <= cum[seg] + window + (cum[seg + 1] - cum[seg]):
            sk, d = _seg_proj(x, y, wx[k], wy[k], wx[k + 1], wy[k + 1])
            if d < best - 1e-9:
                best = d
                k_best = k
                s_best = sk
            k += 1
        seg = k_best
        f = max(s_best, 0.0) if seg == n - 2 else min(max(s_best, 0.0), 1.0)
        s_here = max(s_here, cum[seg] + f * (cum[seg + 1] - cum[seg]))
        if s_here >= total and not passed_end:
            passed_end = True
            i_end = i
        # -- the curve's tangent and signed cross-track at the projection, its curvature lead_s ahead
        fs = min(f, 1.0)
        dx, dy = wx[seg + 1] - wx[seg], wy[seg + 1] - wy[seg]
        ln = max(math.hypot(dx, dy), 1e-12)
        e_y = (dx * (y - wy[seg]) - dy * (x - wx[seg])) / ln
        psi_p = hv[seg] + fs * (hv[seg + 1] - hv[seg])
        e_psi = psi - psi_p
        e_psi = math.pi - (math.pi - e_psi) % (2.0 * math.pi)
        s_ff = s_here + v * lead_s
        kap = 0.0
        if s_ff < total:
            kf = seg
            while kf < n - 2 and cum[kf + 1] <= s_ff:
                kf += 1
            u = (s_ff - cum[kf]) / max(cum[kf + 1] - cum[kf], 1e-12)
            kap = kv[kf] + u * (kv[kf + 1] - kv[kf])
        acc = v * v * kap - omega_c * omega_c * e_y - 2.0 * zeta * omega_c * v * math.sin(e_psi)
        phic = math.atan(acc / g)
        phic = min(max(phic, -phi_max), phi_max)
        psid = _store(out, i, x, y, psi, phi, phid, phic, t, c0, blend, omega, gv)
        rows = i + 1
        if passed_end and abs(phi) < 1e-3 and abs(phid) < 1e-3 and abs(phic) < 1e-3:
            break
        x, y, psi, phi, phid = _advance(x, y, psi, phi, phid, psid, phic, t, c0, blend, gv, v, dt, a00, a01, a10,
                                        a11, b00, b01)
    return rows, i_end


def clean_waypoints(waypoints_m: np.ndarray) -> np.ndarray:
    """``waypoints_m`` as an (N, 2) float array without repeated points (closer than 1e-6 m to the previous one).

    Raises:
        FlatnessError: not an (N >= 1, 2) array, or a non-finite value.
    """
    w = np.asarray(waypoints_m, dtype=float)
    if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] < 1:
        raise FlatnessError(f"waypoints_m must be an (N, 2) array with N >= 1, got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise FlatnessError("waypoints_m contains non-finite values")
    keep = np.ones(len(w), dtype=bool)
    keep[1:] = np.hypot(*(w[1:] - w[:-1]).T) > 1e-6
    return w[keep]


@numba.njit(cache=True)
def _thin_indices(w, min_chord_m):
    n = w.shape[0]
    keep = np.empty(n, dtype=np.int64)
    keep[0] = 0
    m = 1
    last = 0
    for k in range(1, n - 1):
        if math.hypot(w[k, 0] - w[last, 0], w[k, 1] - w[last, 1]) >= min_chord_m:
            keep[m] = k
            m += 1
            last = k
    if n > 1:
        if m > 1 and math.hypot(w[n - 1, 0] - w[last, 0], w[n - 1, 1] - w[last, 1]) < min_chord_m:
            m -= 1
        keep[m] = n - 1
        m += 1
    return keep[:m]


def thin_polyline(w: np.ndarray, min_chord_m: float) -> np.ndarray:
    """The waypoints without those closer than ``min_chord_m`` to the last one kept (the last is always kept;
    compiled: a plan's dense curve has hundreds of points and every candidate plan is thinned)."""
    w = np.asarray(w, dtype=float)
    if len(w) == 0:
        return w
    return w[_thin_indices(np.ascontiguousarray(w), float(min_chord_m))]


def _tangent_and_curvature(w: np.ndarray, max_kappa: float) -> tuple[np.ndarray, np.ndarray]:
    """(tangent heading rad, unwrapped; curvature 1/m, clipped to +-max_kappa) at each waypoint of a polyline."""
    d = np.diff(w, axis=0)
    th = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    ln = np.hypot(d[:, 0], d[:, 1])
    hv = np.empty(len(w))
    kv = np.zeros(len(w))
    hv[0], hv[-1] = th[0], th[-1]
    hv[1:-1] = 0.5 * (th[:-1] + th[1:])
    kv[1:-1] = np.clip((th[1:] - th[:-1]) / (0.5 * (ln[:-1] + ln[1:])), -max_kappa, max_kappa)
    return np.ascontiguousarray(hv), np.ascontiguousarray(kv)


def build_reference(waypoints_m: np.ndarray, t0_s: float, start: ReferenceStart, speed_mps: float,
                    max_roll_rad: float, *, dt_s: float = DEFAULT_DT_S,
                    roll_settling_time_s: float = DEFAULT_ROLL_SETTLING_S, lookahead_m: float | None = None,
                    blend_rate_rps: float = DEFAULT_BLEND_RATE, horizon_s: float | None = None,
                    curvature_feedforward: bool = False) -> Reference:
    """A flyable reference along ``waypoints_m`` (N x 2, m) starting at time ``t0_s`` (s) from ``start``.

    ``speed_mps`` V (constant), ``max_roll_rad`` the reference's roll bound phi_max. Options:
    ``dt_s`` the grid step, ``roll_settling_time_s`` t_s of the Eq. 27 roll shaping (omega_n = 5.83/t_s,
    Eq. 31), ``lookahead_m`` the guidance look-ahead (default max(V * 3 s, V^2 / (g tan phi_max)), the minimum turn
    radius), ``blend_rate_rps`` the decay of the
    yaw-rate start blend, ``horizon_s`` how long to build it for (default: the whole path and a minute
    more; the closed loop, which replans every second, asks for less). Past its end the reference goes
    straight on. A single waypoint (or all equal) means: fly straight on at the start heading.

    The start roll and roll rate are used as given when admissible, |phi0| <= phi_max and
    -omega_n (phi_max + phi0) <= phi_dot0 <= omega_n (phi_max - phi0) (then the filter cannot overshoot
    phi_max); otherwise they are projected onto that set (``Reference.start_projected``).

    ``curvature_feedforward``: the waypoints are a flyable curve (a kinematic plan: arcs of radius >= R_min and
    straights, sampled densely) to be followed, not averaged. The roll command is then the curve's own
    coordinated-turn roll atan(V^2 kappa / g), read 2 / omega_n ahead (the roll filter's mean delay), plus a
    linear correction of the cross-track and heading errors (natural frequency :data:`FOLLOW_OMEGA_RPS`, damping
    :data:`FOLLOW_ZETA`), instead of the look-ahead law, which cuts every turn by starting it a look-ahead early.
    The curvature at each waypoint is the turn of the tangent over the mean of the adjacent chords, clipped to
    g tan(phi_max) / V^2.
    """
    vals = (t0_s, start.x_m, start.y_m, start.yaw_rad, start.yaw_rate_rps, start.roll_rad, start.roll_rate_rps,
            speed_mps, max_roll_rad, dt_s, roll_settling_time_s, blend_rate_rps)
    if not all(math.isfinite(float(v)) for v in vals):
        raise FlatnessError(f"build_reference: non-finite input {vals!r}")
    if speed_mps <= 0:
        raise FlatnessError(f"build_reference: speed must be > 0, got {speed_mps!r}")
    if not 0 < max_roll_rad < math.radians(80.0):
        raise FlatnessError(f"build_reference: max_roll_rad must be in (0, 80 deg), got {max_roll_rad!r}")
    if dt_s <= 0 or roll_settling_time_s <= 0 or blend_rate_rps <= 0:
        raise FlatnessError("build_reference: dt_s, roll_settling_time_s and blend_rate_rps must be > 0")
    r_min = speed_mps**2 / (G_MPS2 * math.tan(max_roll_rad))
    la = (max(DEFAULT_LOOKAHEAD_S * speed_mps, DEFAULT_LOOKAHEAD_TURN_RADII * r_min) if lookahead_m is None
          else float(lookahead_m))
    if not (math.isfinite(la) and la > 0):
        raise FlatnessError(f"build_reference: lookahead_m must be > 0, got {lookahead_m!r}")
    w = clean_waypoints(waypoints_m)
    if len(w) == 1:  # nothing to follow: straight on from the start along its heading
        p0 = np.array([start.x_m, start.y_m])
        w = np.vstack([p0, p0 + 10.0 * la * np.array([math.cos(start.yaw_rad), math.sin(start.yaw_rad)])])
    omega = omega_from_settling_time(roll_settling_time_s)
    phi0 = min(max(float(start.roll_rad), -max_roll_rad), max_roll_rad)
    phid0 = min(max(float(start.roll_rate_rps), -omega * (max_roll_rad + phi0)), omega * (max_roll_rad - phi0))
    projected = phi0 != start.roll_rad or phid0 != start.roll_rate_rps
    c0 = float(start.yaw_rate_rps) - G_MPS2 * math.tan(phi0) / speed_mps
    length = float(np.sum(np.hypot(*np.diff(w, axis=0).T)))
    dist0 = float(np.min(np.hypot(w[:, 0] - start.x_m, w[:, 1] - start.y_m)))
    t_max = 2.0 * (length + dist0) / speed_mps + 60.0
    if horizon_s is not None:
        if not (math.isfinite(horizon_s) and horizon_s > 0):
            raise FlatnessError(f"build_reference: horizon_s must be > 0, got {horizon_s!r}")
        t_max = min(t_max, float(horizon_s))
    max_steps = int(t_max / dt_s) + 2
    out = np.empty((max_steps, 8))
    if curvature_feedforward and len(w) >= 2:
        w = thin_polyline(w, FOLLOW_MIN_CHORD_M)
        hv, kv = _tangent_and_curvature(w, 1.0 / r_min)
        rows, i_end = _simulate_ff(np.ascontiguousarray(w[:, 0]), np.ascontiguousarray(w[:, 1]), kv, hv,
                                   float(start.x_m), float(start.y_m), float(start.yaw_rad), phi0, phid0, c0,
                                   float(speed_mps), float(max_roll_rad), omega, 2.0 / omega, FOLLOW_OMEGA_RPS,
                                   FOLLOW_ZETA, float(blend_rate_rps), float(dt_s), max_steps, out)
    else:
        rows, i_end = _simulate(np.ascontiguousarray(w[:, 0]), np.ascontiguousarray(w[:, 1]), float(start.x_m),
                                float(start.y_m), float(start.yaw_rad), phi0, phid0, c0, float(speed_mps),
                                float(max_roll_rad), omega, la, CARROT_SPEED_FRACTION * float(speed_mps),
                                float(blend_rate_rps), float(dt_s), max_steps, out)
    grid = out[:rows].copy()
    # exact in continuous time; remove float rounding only (|phi| <= phi_max is the contract)
    np.clip(grid[:, 5], -max_roll_rad, max_roll_rad, out=grid[:, 5])
    t_path_end = t0_s + (i_end if i_end >= 0 else rows - 1) * dt_s
    return Reference(t0_s, dt_s, grid, speed_mps, w, start, projected, max_roll_rad, t_path_end)
