"""Motion primitives of the kinematic time-space MDP: moves a fixed-wing aircraft can fly, timed on its clock.

The paper's grid MDP (Sec. 3.2, Fig. 6) lets a path turn 45 deg per one-second step and moves a diagonal cell
(42 m) in the same step as an axis cell (30 m). The kinematic model keeps the grid and the time layers, adds the
heading to the state, and replaces the eight one-cell moves by five primitives per heading:

* ``S``: straight on for one lattice step, (1, 0) cells on an axis heading, (1, 1) on a diagonal;
* ``L``, ``R``: a 45 deg turn toward -psi / +psi, made of a straight segment and a circular arc of radius
  R >= R_min = V^2 / (g tan phi_ref) (the coordinated turn of Eq. 4 at the reference roll limit), ending on a
  cell centre with the next heading;
* ``SL``, ``SR``: a sidestep of one cell toward -psi / +psi at the same heading, an S-curve of two equal arcs of
  radius >= R_min (a 45 deg turn moves the path two rows sideways; without the sidestep a one-row offset, such as
  the paper's sideward slip, could never be corrected).

Headings are k * 45 deg from +x toward +y (k = 0..7), as the paper's actions. Each primitive lasts
``length / V``; in layers of ``step_s`` that is ``duration_layers`` (not an integer in general: a diagonal step
is 1.414 layers). Every primitive carries its dense samples (position relative to the start cell centre, time)
so that occupancy is checked along the swept curve, and its *sweep*: the (cell offset, layer offset) pairs the
curve passes, layer offsets rounded to the nearest layer.

The turn geometry is found, not tabulated: among lattice end points within a window, the straight+arc or
arc+straight curve with R >= R_min and the shortest length (:func:`turn_primitive`). At 30 m/s, 25 deg and
30 m cells that is 5 m straight then an arc of 205 m radius, ending (5, 2) cells ahead: 166 m, 5.5 s.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from uavcosim.airframe import G_MPS2

__all__ = ["N_HEADINGS", "N_PRIMITIVES", "PRIM_NAMES", "STRAIGHT", "TIE_ORDER", "Primitive", "PrimitiveSet",
           "turn_primitive", "sidestep_primitive", "build_primitives", "min_turn_radius_m"]

N_HEADINGS = 8
N_PRIMITIVES = 5
PRIM_NAMES = ("R", "SR", "S", "SL", "L")
"""Primitive index b: 0 = R (heading k -> k + 1, +psi), 1 = SR (one cell toward +psi), 2 = S (straight),
3 = SL (one cell toward -psi), 4 = L (heading k -> k - 1, -psi)."""
STRAIGHT = 2
TIE_ORDER = (2, 1, 3, 0, 4)
"""Preference among primitives of equal value: straight, the sidesteps, then the turns."""

_LATTICE = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))   # lattice step of heading k
_SAMPLE_M = 1.0   # arc-length spacing (m) of the dense samples


def min_turn_radius_m(speed_mps: float, roll_rad: float) -> float:
    """R_min = V^2 / (g tan phi) (m): the coordinated turn (Eq. 4 with psi_dot = g tan(phi) / V)."""
    return speed_mps**2 / (G_MPS2 * math.tan(roll_rad))


@dataclass(frozen=True, eq=False)
class Primitive:
    """One primitive from heading ``h0``: end cell offset ``(di, dj)``, end heading ``h1``, geometry and timing.

    ``samples_m`` (n, 2): points along the curve relative to the start cell's centre, every ~1 m, the end point
    last; ``samples_t`` (n,): their times (s) from the primitive's start. ``sweep`` (m, 3) int: unique
    (di, dj, layer offset) the curve passes (the start cell at offset 0 excluded: the state itself).
    ``radius_m`` is inf for a straight primitive.
    """

    h0: int
    b: int
    h1: int
    di: int
    dj: int
    length_m: float
    duration_s: float
    radius_m: float
    straight_m: float
    samples_m: np.ndarray
    samples_t: np.ndarray
    sweep: np.ndarray


def _heading_vec(psi: float) -> np.ndarray:
    return np.array([math.cos(psi), math.sin(psi)])


def _arc_unit(psi0: float, sigma: float, dpsi: float) -> np.ndarray:
    """Displacement of an arc of unit radius from heading psi0 turning by sigma * dpsi (sigma = +-1)."""
    psi1 = psi0 + sigma * dpsi
    return sigma * np.array([math.sin(psi1) - math.sin(psi0), -math.cos(psi1) + math.cos(psi0)])


def turn_primitive(h0: int, sigma: int, cell_m: float, r_min_m: float, window: int = 40
                   ) -> tuple[int, int, float, float, bool]:
    """The shortest 45 deg turn from heading ``h0`` by ``sigma`` (+1: +psi, -1: -psi) ending on a cell centre.

    Candidates: end offsets (di, dj) within ``window`` cells; curves straight-then-arc and arc-then-straight,
    solved exactly for the straight length s >= 0 and the radius R >= ``r_min_m``.

    Returns:
        (di, dj, straight_m, radius_m, straight_first).

    Raises:
        ValueError: no candidate within the window (a turn radius much larger than the window of cells).
    """
    dpsi = math.pi / 4.0
    psi0 = h0 * dpsi
    psi1 = psi0 + sigma * dpsi
    u0, u1 = _heading_vec(psi0), _heading_vec(psi1)
    a = _arc_unit(psi0, sigma, dpsi)
    # Every candidate solved at once (Cramer's rule) to find the shortest length; the few within 1e-6 m of it are
    # then solved one by one in the search order below, which decides exactly as a search over all of them.
    cells = np.arange(-window, window + 1)
    di_all, dj_all = np.repeat(cells, cells.size), np.tile(cells, cells.size)
    dx, dy = di_all * cell_m, dj_all * cell_m
    lengths = []
    for u in (u0, u1):
        det = u[0] * a[1] - a[0] * u[1]
        if abs(det) < 1e-12:
            lengths.append(np.full(di_all.size, np.inf))
            continue
        s_all, r_all = (dx * a[1] - a[0] * dy) / det, (u[0] * dy - dx * u[1]) / det
        ok = (s_all >= -1e-9) & (r_all >= r_min_m - 1e-9)
        lengths.append(np.where(ok, np.maximum(s_all, 0.0) + r_all * dpsi, np.inf))
    both = np.column_stack(lengths)   # [candidate, straight_first True / False]
    shortest = float(np.min(both))
    near = {(int(di_all[i]), int(dj_all[i])) for i in np.flatnonzero(np.any(both <= shortest + 1e-6, axis=1))}
    best = None
    for di in range(-window, window + 1):
        for dj in range(-window, window + 1):
            if (di, dj) not in near:
                continue
            d = np.array([di, dj], dtype=float) * cell_m
            for straight_first, u in ((True, u0), (False, u1)):
                m = np.column_stack([u, a])
                det = np.linalg.det(m)
                if abs(det) < 1e-12:
                    continue
                s, r = np.linalg.solve(m, d)
                if s < -1e-9 or r < r_min_m - 1e-9:
                    continue
                s = max(float(s), 0.0)
                length = s + float(r) * dpsi
                key = (round(length, 9), not straight_first)
                if best is None or key < best[0]:
                    best = (key, (di, dj, s, float(r), straight_first))
    if best is None:
        raise ValueError(f"no 45 deg turn primitive with R >= {r_min_m:.0f} m ends within {window} cells of "
                         f"{cell_m:g} m")
    return best[1]


def sidestep_primitive(h0: int, cell_m: float, r_min_m: float, max_steps: int = 60) -> tuple[int, float, float]:
    """The shortest S-curve from heading ``h0`` that ends one cell sideways, n lattice steps ahead, same heading.

    Two equal arcs of radius R turning by +theta then -theta: lateral 2 R (1 - cos theta), forward 2 R sin theta,
    so tan(theta / 2) = lateral / forward and R = forward / (2 sin theta); n is the least with R >= ``r_min_m``.

    Returns:
        (n, theta_rad, radius_m).

    Raises:
        ValueError: no n up to ``max_steps`` gives R >= ``r_min_m``.
    """
    step = math.hypot(*_LATTICE[h0]) * cell_m
    for n in range(1, max_steps + 1):
        fwd = n * step
        theta = 2.0 * math.atan(step / fwd)   # the lateral offset is one lattice step turned by 90 deg
        r = fwd / (2.0 * math.sin(theta))
        if r >= r_min_m - 1e-9:
            return n, theta, r
    raise ValueError(f"no sidestep with R >= {r_min_m:.0f} m within {max_steps} steps of {step:g} m")


def _sidestep_samples(h0: int, sigma: int, theta: float, radius_m: float, speed_mps: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    psi0 = h0 * math.pi / 4.0
    arc = radius_m * theta
    n = max(3, int(math.ceil(2.0 * arc / _SAMPLE_M)) + 1)
    s = np.linspace(0.0, 2.0 * arc, n)
    pts = np.empty((n, 2))
    mid = radius_m * _arc_unit(psi0, sigma, theta)
    for k, sk in enumerate(s):
        if sk <= arc:
            pts[k] = radius_m * _arc_unit(psi0, sigma, sk / radius_m)
        else:
            pts[k] = mid + radius_m * _arc_unit(psi0 + sigma * theta, -sigma, (sk - arc) / radius_m)
    return pts, s / speed_mps


def _samples(h0: int, sigma: int, straight_m: float, radius_m: float, straight_first: bool, speed_mps: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """Dense samples (n, 2) m and times (n,) s of a straight+arc (sigma = 0: straight only) primitive."""
    dpsi = math.pi / 4.0
    psi0 = h0 * dpsi
    arc_len = 0.0 if sigma == 0 else radius_m * dpsi
    total = straight_m + arc_len
    n = max(2, int(math.ceil(total / _SAMPLE_M)) + 1)
    s = np.linspace(0.0, total, n)
    pts = np.empty((n, 2))
    u0 = _heading_vec(psi0)
    for k, sk in enumerate(s):
        if sigma == 0:
            pts[k] = sk * u0
            continue
        if straight_first:
            if sk <= straight_m:
                pts[k] = sk * u0
            else:
                pts[k] = straight_m * u0 + radius_m * _arc_unit(psi0, sigma, (sk - straight_m) / radius_m)
        else:
            if sk <= arc_len:
                pts[k] = radius_m * _arc_unit(psi0, sigma, sk / radius_m)
            else:
                psi1 = psi0 + sigma * dpsi
                pts[k] = radius_m * _arc_unit(psi0, sigma, dpsi) + (sk - arc_len) * _heading_vec(psi1)
    return pts, s / speed_mps


def _sweep(samples_m: np.ndarray, samples_t: np.ndarray, cell_m: float, step_s: float) -> np.ndarray:
    """Unique (di, dj, layer offset) of the samples; the start cell at layer offset 0 is the state itself."""
    cells = np.floor(samples_m / cell_m + 0.5).astype(np.int64)   # offsets from the start cell (its centre at 0)
    layers = np.rint(samples_t / step_s).astype(np.int64)
    trip = np.unique(np.column_stack([cells, layers]), axis=0)
    keep = ~((trip[:, 0] == 0) & (trip[:, 1] == 0) & (trip[:, 2] == 0))
    return np.ascontiguousarray(trip[keep])


@dataclass(frozen=True, eq=False)
class PrimitiveSet:
    """All primitives of a scenario: ``prims[h][b]`` and the same data as arrays for the compiled solver.

    Arrays (indexed [h, b]): ``di``, ``dj``, ``h1`` int64; ``duration_layers`` float64; ``floor_layers`` int64
    and ``frac`` float64 (the duration's integer part and fraction: a primitive lands ``floor`` layers later with
    probability ``1 - frac`` and one layer more with ``frac``, so the expected landing time is the true one).
    ``sweep_*``: all sweeps concatenated, ``sweep_start[h, b]`` .. ``sweep_start[h, b] + sweep_len[h, b]``.
    ``max_layers`` the most layers a primitive can span (floor + 1). ``lat_i``, ``lat_j`` (H, 2): the two lateral
    cell offsets of heading h (the lattice step turned by +90 and -90 deg), where the paper's sideward slip lands.
    """

    prims: tuple[tuple[Primitive, ...], ...]
    cell_m: float
    step_s: float
    speed_mps: float
    r_min_m: float
    di: np.ndarray
    dj: np.ndarray
    h1: np.ndarray
    duration_layers: np.ndarray
    floor_layers: np.ndarray
    frac: np.ndarray
    sweep_di: np.ndarray
    sweep_dj: np.ndarray
    sweep_dl: np.ndarray
    sweep_start: np.ndarray
    sweep_len: np.ndarray
    max_layers: int
    lat_i: np.ndarray
    lat_j: np.ndarray
    tie_order: np.ndarray

    @property
    def n_headings(self) -> int:
        return len(self.prims)


def build_primitives(cell_m: float, speed_mps: float, step_s: float, r_min_m: float) -> PrimitiveSet:
    """The primitive set for a grid of ``cell_m`` (m), flown at ``speed_mps`` (m/s), layers of ``step_s`` (s),
    turning on radii of at least ``r_min_m`` (m).

    A pure function of its arguments, and the most expensive part of building a kinematic planner (seconds: the
    turn search solves a 2 x 2 system for every candidate end cell): the sets are kept (the last
    :data:`PRIMITIVE_CACHE_SIZE`), so that every planner of the same geometry in a process (a campaign's thousands
    of encounters) shares one. Its arrays are read-only.

    Raises:
        ValueError: a non-positive or non-finite argument, or no turn primitive fits (see :func:`turn_primitive`).
    """
    for name, v in (("cell_m", cell_m), ("speed_mps", speed_mps), ("step_s", step_s), ("r_min_m", r_min_m)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"build_primitives: {name} must be finite and > 0, got {v!r}")
    return _build_primitives(float(cell_m), float(speed_mps), float(step_s), float(r_min_m))


PRIMITIVE_CACHE_SIZE = 16
"""Primitive sets kept per process (one per distinct cell size, speed, step and turn radius)."""


@functools.lru_cache(maxsize=PRIMITIVE_CACHE_SIZE)
def _build_primitives(cell_m: float, speed_mps: float, step_s: float, r_min_m: float) -> PrimitiveSet:
    rows = []
    for h0 in range(N_HEADINGS):
        row = []
        lat = (-_LATTICE[h0][1], _LATTICE[h0][0])   # the lattice step turned by +90 deg: the +psi side
        for b, (kind, sigma) in enumerate((("turn", +1), ("side", +1), ("straight", 0), ("side", -1),
                                           ("turn", -1))):
            if kind == "straight":
                di, dj = _LATTICE[h0]
                s_m = math.hypot(di, dj) * cell_m
                r_m, h1 = math.inf, h0
                pts, ts = _samples(h0, 0, s_m, r_m, True, speed_mps)
                length = s_m
            elif kind == "turn":
                di, dj, s_m, r_m, sf = turn_primitive(h0, sigma, cell_m, r_min_m)
                h1 = (h0 + sigma) % N_HEADINGS
                pts, ts = _samples(h0, sigma, s_m, r_m, sf, speed_mps)
                length = s_m + r_m * math.pi / 4.0
            else:
                n, theta, r_m = sidestep_primitive(h0, cell_m, r_min_m)
                di = n * _LATTICE[h0][0] + sigma * lat[0]
                dj = n * _LATTICE[h0][1] + sigma * lat[1]
                s_m, h1 = 0.0, h0
                pts, ts = _sidestep_samples(h0, sigma, theta, r_m, speed_mps)
                length = 2.0 * r_m * theta
            end = pts[-1] / cell_m
            if np.max(np.abs(end - (di, dj))) > 1e-6:   # pragma: no cover - a geometry bug, not an input error
                raise AssertionError(f"primitive h{h0} {PRIM_NAMES[b]} ends at {end}, not ({di}, {dj})")
            row.append(Primitive(h0=h0, b=b, h1=h1, di=di, dj=dj, length_m=length, duration_s=length / speed_mps,
                                 radius_m=r_m, straight_m=s_m, samples_m=pts, samples_t=ts,
                                 sweep=_sweep(pts, ts, cell_m, step_s)))
        rows.append(tuple(row))
    H, B = N_HEADINGS, N_PRIMITIVES
    di = np.array([[p.di for p in r] for r in rows], dtype=np.int64)
    dj = np.array([[p.dj for p in r] for r in rows], dtype=np.int64)
    h1 = np.array([[p.h1 for p in r] for r in rows], dtype=np.int64)
    dur = np.array([[p.duration_s / step_s for p in r] for r in rows], dtype=np.float64)
    fl = np.floor(dur + 1e-9).astype(np.int64)
    fl = np.maximum(fl, 1)   # a primitive always advances at least one layer
    frac = np.clip(dur - fl, 0.0, 1.0)
    frac[frac < 1e-9] = 0.0
    sweeps = [rows[h][b].sweep for h in range(H) for b in range(B)]
    lens = np.array([len(s) for s in sweeps], dtype=np.int64).reshape(H, B)
    starts = np.concatenate([[0], np.cumsum(lens.ravel())[:-1]]).astype(np.int64).reshape(H, B)
    cat = np.concatenate(sweeps, axis=0)
    out = PrimitiveSet(prims=tuple(rows), cell_m=float(cell_m), step_s=float(step_s), speed_mps=float(speed_mps),
                        r_min_m=float(r_min_m), di=di, dj=dj, h1=h1, duration_layers=dur, floor_layers=fl,
                        frac=frac, sweep_di=np.ascontiguousarray(cat[:, 0]),
                        sweep_dj=np.ascontiguousarray(cat[:, 1]), sweep_dl=np.ascontiguousarray(cat[:, 2]),
                        sweep_start=starts, sweep_len=lens, max_layers=int(np.max(fl + (frac > 0))),
                        lat_i=np.array([[-_LATTICE[h][1], _LATTICE[h][1]] for h in range(H)], dtype=np.int64),
                        lat_j=np.array([[_LATTICE[h][0], -_LATTICE[h][0]] for h in range(H)], dtype=np.int64),
                        tie_order=np.array(TIE_ORDER, dtype=np.int64))
    for v in [*vars(out).values(), *(getattr(q, f) for r in rows for q in r for f in vars(q))]:
        if isinstance(v, np.ndarray):
            v.flags.writeable = False   # shared by every planner of this geometry (the cache)
    return out
