"""Flyable connectors from the vehicle's measured pose onto the kinematic planner's lattice.

The kinematic MDP (:mod:`uavcosim.planner.kinematic`) plans from a lattice state: a cell centre and one of eight
headings. The vehicle is almost never on one: it may be up to 21 m from its cell's centre and 22.5 deg from the
nearer lattice heading. Planning from the cell it is in, as if it were at the centre, starts every such plan up to
a cell away from the aircraft, and the offset never decays: the reference follows the plan's geometry at the
aircraft's speed, so an along-track offset stays and a cross-track one decays only as fast as the guidance law
pulls it in (measured: the flown path 20 m off its plan from t = 0 on Case 1, growing to 33 m at t = 10 s).

A connector removes that offset. It is a curve the aircraft can fly from its exact pose, turning at radius
``radius_m`` >= R_min, that ends on a lattice state: the line through cell centres along a lattice heading is
joined by a straight along the measured heading and one arc when that reaches it, else by two opposite arcs (a
straight between them when the arcs alone cannot reach that line), and then followed straight to the next cell
centre on it. The plan then starts from that landing, at the time the aircraft
gets there, exactly as a plan continued from the landing of the primitive in flight (``uavcosim.sim``).

Geometry, in the frame of the target line (x along the lattice heading psi_h, y to the +psi side): the vehicle is
at (0, e) with heading delta = psi - psi_h. An arc of radius R from heading a to heading b moves it by
Delta y = sgn(b - a) R (cos a - cos b) and Delta x = sgn(b - a) R (sin b - sin a). The connector turns from delta
to an intermediate heading theta, then from theta back to 0, and needs e + Delta y_1 + Delta y_2 = 0: a
non-decreasing function of theta, solved by bisection on [-theta_max, theta_max]; past theta_max a straight at
theta_max covers the rest. When the single arc delta -> 0 ends short of the line, on the side a straight along
delta approaches it from, the straight of length -(e + sgn(delta) R (1 - cos delta)) / sin(delta) comes first
instead, and there is no counter-turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Connector", "lattice_connectors", "CONNECTOR_MAX_S", "CONNECTOR_THETA_MAX_RAD"]

CONNECTOR_THETA_MAX_RAD = math.radians(60.0)
"""The largest heading (rad) a connector takes relative to its target line."""
CONNECTOR_MAX_S = 16.0
"""Connectors longer than this (s) are not offered: the vehicle would be committed to them too long."""
NEIGHBOUR_HEADINGS = 2
"""Connectors are offered onto the lattice heading nearest the measured one and this many on either side."""
EARLY_TURN_FRACTIONS = (0.5, 0.75)
"""Connectors that turn one way only: the fractions of the turn made at once, before the straight (besides the
turn made after it)."""
NEIGHBOUR_LINES = 2
"""For each heading, the lines of cell centres offered: this many on either side of where a single arc from the
measured heading would end."""
_MIN_SEGMENT_M = 1e-3   # shorter arcs and straights (m) are rounding, not part of the shape
_SAMPLE_M = 5.0   # spacing (m) of the connector's points, as the plans' thinned curves
_LATTICE = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))


@dataclass(frozen=True, slots=True)
class Connector:
    """A flyable curve from the measured pose to a lattice state.

    Attributes:
        points_m: (n, 2) world positions (m), the first the vehicle's, the last the landing cell's centre.
        times_s: (n,) time (s) from the start of the connector at each point (arc length over the speed).
        cell: (i, j) the landing cell.
        heading: the landing's lattice heading index (psi = heading * 45 deg).
        duration_s: the time to fly it (s).
        reversals: how many times its turn changes direction (1 for an S-curve, 0 for straight and one arc).
        radius_m: the radius (m) of its arcs.
    """

    points_m: np.ndarray
    times_s: np.ndarray
    cell: tuple[int, int]
    heading: int
    duration_s: float
    reversals: int
    radius_m: float


def _lateral_shift(e: float, delta: float, theta: float, r: float) -> float:
    """e + Delta y of the two arcs delta -> theta -> 0 (see the module docstring)."""
    return (e + math.copysign(1.0, theta - delta) * r * (math.cos(delta) - math.cos(theta))
            + math.copysign(1.0, theta) * r * (1.0 - math.cos(theta)))


def _shapes(e: float, delta: float, r: float) -> list[list[tuple[float, float]]]:
    """The connector shapes that take (0, e, delta) onto the line y = 0, heading 0: lists of (curvature 1/m,
    length m) segments.

    When one arc delta -> 0 alone falls short of the line, on the side a straight along delta approaches it from,
    the shapes turn one way only: a straight along delta then the arc (the turn made late), and, for each
    fraction f of :data:`EARLY_TURN_FRACTIONS`, f of the turn at once, a straight at (1 - f) delta, then the rest
    (the turn begun at once keeps nearer the measured position: a corner close ahead may allow only that).
    Otherwise the two-arc S-curve of :func:`_segments`."""
    if abs(math.sin(delta)) > 1e-6:
        y_arc = e + math.copysign(r * (1.0 - math.cos(delta)), delta)
        late = -y_arc / math.sin(delta)
        if late >= 0.0:
            k = math.copysign(1.0 / r, -delta)
            out = [[(0.0, late), (k, r * abs(delta))]]
            for f in EARLY_TURN_FRACTIONS:
                out.append([(k, f * abs(delta) * r), (0.0, -y_arc / math.sin((1.0 - f) * delta)),
                            (k, (1.0 - f) * abs(delta) * r)])
            return out
    return [_segments(e, delta, r)]


def _segments(e: float, delta: float, r: float) -> list[tuple[float, float]]:
    """(curvature 1/m, length m) of the two opposite arcs (and a straight between them past theta_max) that take
    (0, e, delta) onto the line y = 0, heading 0."""
    lo, hi = -CONNECTOR_THETA_MAX_RAD, CONNECTOR_THETA_MAX_RAD
    f_lo, f_hi = _lateral_shift(e, delta, lo, r), _lateral_shift(e, delta, hi, r)
    straight = 0.0
    if f_hi < 0.0:       # even theta_max does not reach the line: a straight at theta_max covers the rest
        theta, straight = hi, -f_hi / math.sin(hi)
    elif f_lo > 0.0:
        theta, straight = lo, -f_lo / math.sin(lo)
    else:
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if _lateral_shift(e, delta, mid, r) < 0.0:
                lo = mid
            else:
                hi = mid
        theta = 0.5 * (lo + hi)
    segs = []
    if r * abs(theta - delta) > _MIN_SEGMENT_M:
        segs.append((math.copysign(1.0 / r, theta - delta), r * abs(theta - delta)))
    if straight > _MIN_SEGMENT_M:
        segs.append((0.0, straight))
    if r * abs(theta) > _MIN_SEGMENT_M:
        segs.append((math.copysign(1.0 / r, -theta), r * abs(theta)))
    return segs


def _fly(x: float, y: float, psi: float, segs: list[tuple[float, float]]) -> tuple[np.ndarray, float, float,
                                                                                    float, float]:
    """Dense points (n, 2) along the segments from pose (x, y, psi), and the end pose and total length. Each
    segment's samples in closed form (an arc of curvature kappa from psi: x + (sin(psi + kappa s) - sin psi) /
    kappa, y + (cos psi - cos(psi + kappa s)) / kappa), vectorised: the first plan tries ~80 connectors."""
    chunks = [np.array([[x, y]])]
    total = 0.0
    for kappa, length in segs:
        n = max(1, int(math.ceil(length / _SAMPLE_M)))
        s = (length / n) * np.arange(1, n + 1)
        if kappa == 0.0:
            xs = x + s * math.cos(psi)
            ys = y + s * math.sin(psi)
        else:
            p = psi + kappa * s
            xs = x + (np.sin(p) - math.sin(psi)) / kappa
            ys = y + (math.cos(psi) - np.cos(p)) / kappa
            psi = float(p[-1])
        chunks.append(np.column_stack([xs, ys]))
        x, y = float(xs[-1]), float(ys[-1])
        total += length
    return np.vstack(chunks), x, y, psi, total


def lattice_connectors(xy_m: np.ndarray, yaw_rad: float, cell_m: float, radius_m: float, speed_mps: float,
                       grid_shape: tuple[int, int], lead_m: float = 0.0) -> list[Connector]:
    """Connectors from the pose (``xy_m`` m, ``yaw_rad`` rad) onto the lattice, the shortest first.

    Candidates: the lattice heading nearest ``yaw_rad`` and :data:`NEIGHBOUR_HEADINGS` on either side, each with
    the :data:`NEIGHBOUR_LINES` lines of cell centres along it on either side of where a single arc from ``yaw_rad``
    onto that heading would end (a neighbouring heading gives a connector that turns one way only, onto a plan that
    turns on that way). Those that land outside the grid (``grid_shape`` cells) or take longer than
    :data:`CONNECTOR_MAX_S` are left out.

    Args:
        xy_m: the vehicle's position (m).
        yaw_rad: its heading (rad, from +x toward +y).
        cell_m: the grid's cell size (m).
        radius_m: the connector's turn radius (m), at least R_min.
        speed_mps: the vehicle's speed (m/s): the connector's clock.
        grid_shape: (nx, ny) cells.
        lead_m: a straight (m) along ``yaw_rad`` before any turn: the roll the first arc needs takes time to build
            (the reference's roll filter lags its command by about 2 / omega_n), and an arc begun at once would
            be flown outside its curve.

    Returns:
        The connectors, sorted by duration.

    Raises:
        ValueError: non-finite input or a non-positive cell size, radius or speed.
    """
    x0, y0 = (float(v) for v in np.asarray(xy_m, dtype=float).reshape(2))
    vals = (x0, y0, float(yaw_rad), cell_m, radius_m, speed_mps, lead_m)
    if not all(math.isfinite(v) for v in vals) or min(cell_m, radius_m, speed_mps) <= 0.0 or lead_m < 0.0:
        raise ValueError(f"lattice_connectors: bad input {vals!r}")
    px, py = x0 + lead_m * math.cos(yaw_rad), y0 + lead_m * math.sin(yaw_rad)
    n_lead = int(math.ceil(lead_m / _SAMPLE_M))
    lead_pts = np.column_stack([x0 + np.linspace(0.0, lead_m, n_lead + 1)[:-1] * math.cos(yaw_rad),
                                y0 + np.linspace(0.0, lead_m, n_lead + 1)[:-1] * math.sin(yaw_rad)])
    step = math.pi / 4.0
    k_near = round(yaw_rad / step)
    out: list[Connector] = []
    c0 = (np.floor(np.array([px, py]) / cell_m) + 0.5) * cell_m
    for k in range(k_near - NEIGHBOUR_HEADINGS, k_near + NEIGHBOUR_HEADINGS + 1):
        h = k % 8
        psi_h = h * step
        u = np.array([math.cos(psi_h), math.sin(psi_h)])
        nrm = np.array([-u[1], u[0]])
        along = cell_m * math.hypot(*_LATTICE[h])
        lat_step = cell_m if h % 2 == 0 else cell_m / math.sqrt(2.0)
        w = next(np.array(v, dtype=float) for v in ((1, 0), (0, 1), (-1, 0), (0, -1))
                 if abs(float(nrm @ np.array(v)) * cell_m - lat_step) < 1e-9)
        e0 = float(nrm @ (np.array([px, py]) - c0))
        delta = math.remainder(yaw_rad - psi_h, 2.0 * math.pi)
        # the lines nearest where a single arc from the measured heading onto psi_h would end
        e_arc = e0 + math.copysign(radius_m * (1.0 - math.cos(delta)), delta)
        m_lo = math.floor(e_arc / lat_step)
        for m in range(m_lo - NEIGHBOUR_LINES + 1, m_lo + NEIGHBOUR_LINES + 1):
            c_line = c0 + m * cell_m * w          # a cell centre on this line
            e = e0 - m * lat_step                 # the vehicle's offset from it (m, toward +psi)
            for segs in _shapes(e, delta, radius_m):
                _add(out, lead_pts, segs, px, py, yaw_rad, c_line, u, along, cell_m, speed_mps, grid_shape, h)
    out.sort(key=lambda c: c.duration_s)
    return out


def _add(out: list[Connector], lead_pts: np.ndarray, segs: list[tuple[float, float]], px: float, py: float,
         yaw_rad: float,
         c_line: np.ndarray, u: np.ndarray, along: float, cell_m: float, speed_mps: float,
         grid_shape: tuple[int, int], h: int) -> None:
    """Fly ``segs`` from the pose after the lead straight (``lead_pts``), on to the next cell centre of the line,
    and append the connector if it lands in the grid within :data:`CONNECTOR_MAX_S`."""
    pts, x1, y1, _, length = _fly(px, py, yaw_rad, segs)
    if len(lead_pts):
        length += float(np.hypot(*(pts[0] - lead_pts[0])))
        pts = np.vstack([lead_pts, pts])
    a_end = float(u @ (np.array([x1, y1]) - c_line))
    extra = (math.ceil(a_end / along - 1e-9)) * along - a_end
    if extra > 1e-9:
        n = max(1, int(math.ceil(extra / _SAMPLE_M)))
        tail = np.array([x1, y1])[None, :] + np.linspace(extra / n, extra, n)[:, None] * u[None, :]
        pts = np.vstack([pts, tail])
        length += extra
    land = pts[-1]
    cell = tuple(int(v) for v in np.floor(land / cell_m))
    duration = length / speed_mps
    if not (0 <= cell[0] < grid_shape[0] and 0 <= cell[1] < grid_shape[1]) or duration > CONNECTOR_MAX_S:
        return
    pts[-1] = (np.array(cell) + 0.5) * cell_m   # exact: remove float drift from the landing
    seg_len = np.hypot(*np.diff(pts, axis=0).T)
    times = np.concatenate([[0.0], np.cumsum(seg_len)]) / speed_mps
    signs = [math.copysign(1.0, kap) for kap, _ in segs if kap != 0.0]
    rev = sum(1 for a, b in zip(signs, signs[1:], strict=False) if a != b)
    radius = min((1.0 / abs(k) for k, _ in segs if k != 0.0), default=math.inf)
    out.append(Connector(pts, times, (cell[0], cell[1]), h, float(times[-1]), rev, radius))
