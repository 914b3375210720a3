"""Encounters that conflict by construction, with an intruder that manoeuvres shortly before the encounter.

An encounter is an ordinary scenario document (the dict :func:`uavcosim.scenario.parse_scenario` reads, and
that a TOML writer can save as a scenario file), built as a pure function of ``(params, seed, k)``::

    from uavcosim.encounters import EncounterParams, make_encounter
    doc = make_encounter(EncounterParams(), seed=1, k=7)      # the same dict every time
    enc = generate(EncounterParams(), seed=1, k=7)             # the same, plus its geometry (enc.info)

Geometry (``docs/encounter-sweep.md``). Angles are headings from +x toward +y, as in scenario files.

1. The UAV flies from its start S toward a static target T along a straight line at ``uav_speed_mps``;
   its position is ``P_u(t) = S + V_u t``.
2. The closest point of approach (CPA) is chosen first: a time ``t_cpa``, a crossing angle between the
   UAV's course and the intruder's course *at* the CPA (either side), an intruder speed and a miss distance
   below the safety distance. The intruder's position at ``t_cpa`` is ``P_u(t_cpa)`` plus the miss distance
   perpendicular to the relative velocity, on a random side.
3. The intruder's track is built backward from there. It changes course ``lead`` s before the CPA
   (``t_m = t_cpa - lead``), by a course change drawn from ``course_change_deg`` (random sign):
   either instantaneously (a velocity jump, the ``{at_s, velocity_mps}`` manoeuvre) or, with
   ``turns=True``, as a constant-rate turn starting at ``t_m`` (``{at_s, turn_rate_deg_s}``, ended by a
   ``{at_s, velocity_mps}`` manoeuvre when the course change is complete, which may be after the CPA).
4. The draw is verified numerically and drawn again (same generator, so still deterministic) unless:
   the unavoided minimum separation (straight UAV against the true intruder track, until the UAV reaches
   the target) is below the safety distance; the constant-velocity prediction (Eq. 7-10) made just
   before the manoeuvre shows *no* conflict within the look-ahead and the separation stays above the safety
   distance until the manoeuvre (``surprise=True``); the intruder starts
   at least ``min_start_separation_m`` away and within the limits; and, with ``require_avoidable=True``,
   a hard constant-bank turn of the UAV started ``reaction_s`` after the manoeuvre (best of left or right,
   best turn duration) would keep the safety distance: encounters no aircraft could resolve are excluded.
5. With ``clutter=True`` one forbidden rectangle is placed near the line (possibly across it), clear of the
   start, the target and the UAV's position at the CPA.

Finally the whole picture is rotated to a random UAV course and translated to a random place where the
UAV's line and the intruder's track from the manoeuvre to the CPA fit inside the grid.

Nothing here uses global random state: encounter ``k`` of ``seed`` draws from
``numpy.random.default_rng([seed, k])`` alone, so any encounter can be regenerated (and rerun) by itself.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavcosim.errors import EncounterError

__all__ = [
    "EncounterParams",
    "EncounterInfo",
    "Encounter",
    "EncounterError",
    "generate",
    "make_encounter",
    "make_encounters",
    "intruder_track",
    "build_intruder",
    "hard_turn_best_sep",
    "straight_uav_track",
    "cv_prediction",
    "min_unavoided_separation",
    "flight_metrics",
    "rect_clearance_m",
    "TURN_RATE_KEY",
    "G_MPS2",
]

G_MPS2 = 9.80665
TURN_RATE_KEY = "turn_rate_deg_s"
"""Manoeuvre key of a constant-rate turn (``{at_s, turn_rate_deg_s}``); positive turns toward +heading."""


@dataclass(frozen=True)
class EncounterParams:
    """Distributions of a manoeuvring-intruder encounter. Ranges ``(lo, hi)`` are drawn uniformly.

    All distances in m, speeds in m/s, times in s, angles in degrees.
    """

    uav_speed_mps: float = 30.0
    cell_m: float = 30.0
    grid_size: tuple[int, int] = (80, 50)
    safety_distance_m: float = 50.0          # the scenario's planner.safety_distance_m
    lookahead_s: float = 60.0                # the scenario's planner.lookahead_s (the surprise test uses it)
    uav_heading_deg: tuple[float, float] = (-30.0, 30.0)   # course of the UAV's line (before translation)
    intruder_speed_mps: tuple[float, float] = (20.0, 35.0)
    miss_distance_m: tuple[float, float] = (0.0, 30.0)     # at the CPA, < safety_distance_m
    t_cpa_s: tuple[float, float] = (25.0, 40.0)
    crossing_angle_deg: tuple[float, float] = (0.0, 180.0)  # 0: same course (overtaking), 180: head-on
    min_closing_speed_mps: float = 10.0      # |V_intruder - V_uav| at the CPA: excludes slow overtaking
    lead_s: tuple[float, float] = (5.0, 20.0)              # manoeuvre time before the CPA
    course_change_deg: tuple[float, float] = (30.0, 120.0)  # magnitude, random sign
    turns: bool = False                      # course change as a constant-rate turn, not a velocity jump
    turn_rate_deg_s: tuple[float, float] = (3.0, 12.0)      # magnitude of the turn rate when turns=True
    after_cpa_s: tuple[float, float] = (15.0, 30.0)         # the target lies this far past the CPA (UAV time)
    min_start_separation_m: float = 200.0
    start_margin_m: float = 1500.0           # the intruder may start this far outside the grid
    edge_margin_m: float = 90.0              # the UAV's line and the intruder from manoeuvre to CPA stay this
    #                                          far inside the grid
    surprise: bool = True                    # the prediction just before the manoeuvre shows no conflict
    require_avoidable: bool = True           # a hard turn after the manoeuvre would keep the safety distance
    reaction_s: float = 1.0                  # delay of that hard turn after the manoeuvre
    reference_max_roll_deg: float = 25.0     # bank of that hard turn (the scenario's reference roll limit)
    clutter: bool = False
    block_size_m: tuple[float, float] = (60.0, 200.0)      # each side of the rectangle
    block_offset_m: tuple[float, float] = (-150.0, 150.0)  # centre's offset from the line
    block_along: tuple[float, float] = (0.25, 0.85)        # centre's position along the line (fraction)
    block_clearance_m: float = 120.0         # from start, target and the UAV's position at the CPA
    duration_factor: float = 1.5             # duration_s = factor x straight-line time + duration_extra_s
    duration_extra_s: float = 60.0
    noise: bool = True                       # the scenario's noise.enabled (its seed is drawn per encounter)
    planner: tuple[tuple[str, Any], ...] = ()   # extra [planner] keys of every encounter, as (key, value) pairs
    max_draws: int = 2000

    def replace(self, **changes: Any) -> EncounterParams:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EncounterParams:
        """The inverse of :meth:`to_dict` (lists become tuples), e.g. from a campaign file's table.

        Args:
            d: field name -> value, as :meth:`to_dict` gives it (lists accepted for tuples).

        Returns:
            The parameters.

        Raises:
            EncounterError: an unknown key (also a ``ValueError``).
        """
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise EncounterError(f"unknown encounter parameter(s): {', '.join(unknown)}")

        def tup(v: Any) -> Any:
            return tuple(tup(x) for x in v) if isinstance(v, list | tuple) else v

        return cls(**{k: tup(v) for k, v in d.items()})


@dataclass(frozen=True)
class EncounterInfo:
    """The geometry an encounter was built from (not part of the scenario document)."""

    seed: int
    k: int
    draws: int                     # draws until one was admitted (1: the first)
    t_cpa_s: float
    t_maneuver_s: float
    lead_s: float
    miss_distance_m: float         # chosen miss at t_cpa
    crossing_angle_deg: float      # signed, intruder course at the CPA minus UAV course
    course_change_deg: float       # signed
    turn_rate_deg_s: float | None  # signed, turns only
    intruder_speed_mps: float
    closing_speed_mps: float       # |relative velocity| at the CPA
    unavoided_min_sep_m: float     # straight UAV vs the true intruder track
    unavoided_t_min_s: float
    pre_maneuver_miss_m: float     # constant-velocity prediction just before the manoeuvre
    pre_maneuver_t_cpa_s: float    # from t_maneuver
    pre_maneuver_conflict: bool
    best_hard_turn_sep_m: float    # the avoidability check's best separation
    start_separation_m: float
    has_block: bool
    rejections: tuple[tuple[str, int], ...] = ()   # draws refused before this one, by check

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Encounter:
    document: dict[str, Any]
    info: EncounterInfo


# --------------------------------------------------------------------------- kinematics (independent of uavcosim.world)


def _unit(heading_rad: float) -> np.ndarray:
    return np.array([math.cos(heading_rad), math.sin(heading_rad)])


def intruder_track(position_m: Any, velocity_mps: Any, maneuvers: list[dict[str, Any]],
                   t_s: Any) -> tuple[np.ndarray, np.ndarray]:
    """Positions (..., 2) and velocities (..., 2) of an intruder document entry at times ``t_s``.

    Manoeuvres, in increasing ``at_s``: ``{at_s, velocity_mps}`` sets the velocity from ``at_s`` on (and ends
    a turn); ``{at_s, turn_rate_deg_s[, velocity_mps]}`` turns the velocity at a constant rate from ``at_s``
    until the next manoeuvre (from ``velocity_mps`` if given, else from the current velocity). Exact
    (piecewise lines and arcs); written independently of :mod:`uavcosim.world` so that it can check it.
    """
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    pos = np.empty(t.shape + (2,))
    vel = np.empty(t.shape + (2,))
    p = np.asarray(position_m, dtype=float).copy()
    v = np.asarray(velocity_mps, dtype=float).copy()
    t0, w = 0.0, 0.0   # start of the current segment, its turn rate (rad/s)
    bounds = [float(m["at_s"]) for m in maneuvers] + [math.inf]
    for n, t1 in enumerate(bounds):
        sel = (t >= t0) & (t < t1) if n else (t < t1)
        if np.any(sel):
            pos[sel], vel[sel] = _advance(p, v, w, t[sel] - t0)
        if t1 == math.inf:
            break
        p, v = (x[0] for x in _advance(p, v, w, np.array([t1 - t0])))
        m = maneuvers[n]
        if "velocity_mps" in m:
            v = np.asarray(m["velocity_mps"], dtype=float).copy()
        w = math.radians(float(m.get(TURN_RATE_KEY, 0.0)))
        t0 = t1
    if np.ndim(t_s) == 0:
        return pos[0], vel[0]
    return pos, vel


def _advance(p: np.ndarray, v: np.ndarray, w: float, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """State after ``dt`` (array) of straight flight (w = 0) or a constant-rate turn (w rad/s)."""
    dt = np.asarray(dt, dtype=float)
    if abs(w) < 1e-12:
        return p + dt[:, None] * v, np.broadcast_to(v, dt.shape + (2,)).copy()
    c, s = np.cos(w * dt), np.sin(w * dt)
    vx, vy = v
    v_t = np.stack([c * vx - s * vy, s * vx + c * vy], axis=-1)
    # integral of R(w tau) v over [0, dt]: (1/w) [[sin, cos-1], [1-cos, sin]] v
    disp = np.stack([(s * vx + (c - 1.0) * vy) / w, ((1.0 - c) * vx + s * vy) / w], axis=-1)
    return p + disp, v_t


def straight_uav_track(doc: dict[str, Any], t_s: Any) -> np.ndarray:
    """The unavoided UAV: from ``uav.position_m`` at ``uav.speed_mps`` along ``uav.heading_deg``, (..., 2)."""
    u = doc["uav"]
    t = np.asarray(t_s, dtype=float)
    return np.asarray(u["position_m"], dtype=float) + t[..., None] * (
        float(u.get("speed_mps", 30.0)) * _unit(math.radians(float(u.get("heading_deg", 0.0)))))


def cv_prediction(own_p: Any, own_v: Any, intr_p: Any, intr_v: Any) -> tuple[float, float]:
    """Constant-velocity closest approach: ``(miss_m, t_cpa_s)`` from now (Eq. 7-10 in 2-D)."""
    d = np.asarray(intr_p, dtype=float) - np.asarray(own_p, dtype=float)
    vr = np.asarray(intr_v, dtype=float) - np.asarray(own_v, dtype=float)
    vr2 = float(vr @ vr)
    t = -float(d @ vr) / vr2 if vr2 > 1e-18 else 0.0
    return float(np.hypot(*(d + t * vr))), t


def min_unavoided_separation(doc: dict[str, Any], dt_s: float = 0.02) -> tuple[float, float]:
    """Minimum separation (m) and its time (s) of the straight UAV against every intruder's true track, from
    t = 0 until the straight UAV reaches the target's capture radius (or ``duration_s``)."""
    u_speed = float(doc["uav"].get("speed_mps", 30.0))
    length = math.dist(doc["uav"]["position_m"], doc["target"]["position_m"])
    t_end = min(float(doc.get("duration_s", 300.0)),
                max(0.0, length - float(doc["target"].get("capture_radius_m", 30.0))) / u_speed)
    t = np.arange(0.0, t_end + dt_s, dt_s)
    own = straight_uav_track(doc, t)
    best, t_best = math.inf, math.nan
    for it in doc.get("intruders", []):
        pos, _ = intruder_track(it["position_m"], it["velocity_mps"], it.get("maneuvers", []), t)
        sep = np.hypot(*(pos - own).T)
        i = int(np.argmin(sep))
        if sep[i] < best:
            best, t_best = float(sep[i]), float(t[i])
    return best, t_best


# --------------------------------------------------------------------------- the generator


def _rot(v: np.ndarray, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _uniform(rng: np.random.Generator, lohi: tuple[float, float]) -> float:
    lo, hi = float(lohi[0]), float(lohi[1])
    return lo if hi <= lo else float(rng.uniform(lo, hi))


def hard_turn_best_sep(roll_deg: float, own0: np.ndarray, own_v: np.ndarray, intr: dict[str, Any],
                       t_turn: float, t_end: float) -> float:
    """Best minimum separation over a UAV that flies straight until ``t_turn``, then turns left or right at the
    reference bank for T s (T = 0, 1, ... up to the rest of the run) and flies straight again."""
    dt = 0.1
    t = np.arange(0.0, t_end + dt, dt)
    ipos, _ = intruder_track(intr["position_m"], intr["velocity_mps"], intr.get("maneuvers", []), t)
    v = float(np.hypot(*own_v))
    w = G_MPS2 * math.tan(math.radians(roll_deg)) / v
    pre = t < t_turn
    p_turn = own0 + t_turn * own_v
    tau = np.maximum(t - t_turn, 0.0)
    best = 0.0
    for sign in (-1.0, 1.0):
        for dur in np.arange(0.0, t_end - t_turn + 1.0, 1.0):
            ta = np.minimum(tau, dur)
            pos_a, vel_a = _advance(p_turn, own_v, sign * w, ta)
            own = pos_a + (tau - ta)[:, None] * vel_a
            own[pre] = own0 + t[pre, None] * own_v
            best = max(best, float(np.min(np.hypot(*(ipos - own).T))))
    return best


def build_intruder(own_v: np.ndarray, psi: float, t_cpa: float, t_m: float, cross: float, si: float, miss: float,
                   side: float, dchi: float, w_deg: float | None, *,
                   min_closing_speed_mps: float = 0.0) -> tuple[dict[str, Any], float] | None:
    """An intruder's document entry (local frame: the UAV starts at the origin with velocity ``own_v``) built
    backward from its closest point of approach; no random draws.

    Args:
        own_v: the UAV's velocity (m/s), along ``psi``.
        psi: the UAV's course (rad).
        t_cpa: the time of the closest point of approach (s).
        t_m: the time of the intruder's manoeuvre (s); ignored when ``dchi`` is 0 (no manoeuvre).
        cross: the signed crossing angle at the CPA, intruder course minus UAV course (rad).
        si: the intruder's speed (m/s).
        miss: the miss distance at the CPA (m).
        side: +1 or -1, the side of the relative velocity the intruder passes on.
        dchi: the signed course change of the manoeuvre (rad); 0: no manoeuvre, a constant-velocity track.
        w_deg: the signed turn rate (deg/s) of a constant-rate turn; None: an instantaneous course change.
        min_closing_speed_mps: the least relative speed at the CPA admitted.

    Returns:
        ``(entry, closing_speed_mps)``, or None when the closing speed is below ``min_closing_speed_mps``.
    """
    v_cpa = si * _unit(psi + cross)          # intruder velocity at the CPA
    vr = v_cpa - own_v
    closing = float(np.hypot(*vr))
    if closing < min_closing_speed_mps or closing < 1e-9:   # no relative motion: no CPA to build from
        return None
    n_hat = np.array([-vr[1], vr[0]]) / closing
    own_cpa = t_cpa * own_v
    p_cpa = own_cpa + side * miss * n_hat

    # backward from the CPA: the intruder's course before the manoeuvre, and its manoeuvres
    v_pre = _rot(v_cpa, -dchi) if (w_deg is None or dchi == 0.0) else None
    if w_deg is not None and dchi != 0.0:
        w = math.radians(w_deg)
        t_turn = abs(dchi / w)              # duration of the turn
        t_end_turn = t_m + t_turn
        # heading at the CPA = heading before + w * (min(t_cpa, t_end_turn) - t_m)
        v_pre = _rot(v_cpa, -w * (min(t_cpa, t_end_turn) - t_m))
        mans: list[dict[str, Any]] = [{"at_s": t_m, TURN_RATE_KEY: w_deg}]
        v_after = _rot(v_pre, dchi)
        mans.append({"at_s": t_end_turn, "velocity_mps": v_after.tolist()})
    else:
        mans = [{"at_s": t_m, "velocity_mps": v_cpa.tolist()}] if dchi != 0.0 else []
    # the displacement from t = 0 to t_cpa of a track starting at the origin, then shift it onto p_cpa
    disp, _ = intruder_track([0.0, 0.0], v_pre, mans, t_cpa)
    p0 = p_cpa - disp
    intr = {"position_m": p0.tolist(), "velocity_mps": v_pre.tolist(), "maneuvers": mans}
    return intr, closing


def _draw(p: EncounterParams, rng: np.random.Generator) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """One candidate in a local frame (UAV starts at the origin along its course), or None if inadmissible."""
    vu = p.uav_speed_mps
    psi = math.radians(_uniform(rng, p.uav_heading_deg))
    u_hat = _unit(psi)
    own_v = vu * u_hat
    t_cpa = _uniform(rng, p.t_cpa_s)
    lead = _uniform(rng, p.lead_s)
    t_m = t_cpa - lead
    if t_m <= 0.0:
        return None
    cross = math.radians(_uniform(rng, p.crossing_angle_deg)) * (1.0 if rng.random() < 0.5 else -1.0)
    si = _uniform(rng, p.intruder_speed_mps)
    miss = _uniform(rng, p.miss_distance_m)
    side = 1.0 if rng.random() < 0.5 else -1.0
    dchi = math.radians(_uniform(rng, p.course_change_deg)) * (1.0 if rng.random() < 0.5 else -1.0)
    w_deg = _uniform(rng, p.turn_rate_deg_s) * math.copysign(1.0, dchi) if p.turns else None
    after = _uniform(rng, p.after_cpa_s)

    built = build_intruder(own_v, psi, t_cpa, t_m, cross, si, miss, side, dchi, w_deg,
                           min_closing_speed_mps=p.min_closing_speed_mps)
    if built is None:
        return None
    intr, closing = built
    geo = {"psi": psi, "t_cpa": t_cpa, "t_m": t_m, "lead": lead, "miss": miss, "cross": cross, "dchi": dchi,
           "w_deg": w_deg, "si": si, "closing": closing, "after": after, "own_v": own_v, "intr": intr}
    return intr, geo


def _place(p: EncounterParams, rng: np.random.Generator, geo: dict[str, Any]) -> np.ndarray | None:
    """A random translation (m) that puts the local picture inside the grid, or None if it cannot fit."""
    w, h = p.grid_size[0] * p.cell_m, p.grid_size[1] * p.cell_m
    own_v, t_cpa = geo["own_v"], geo["t_cpa"]
    length = p.uav_speed_mps * (t_cpa + geo["after"])
    pts = [np.zeros(2), length * own_v / p.uav_speed_mps]
    it = geo["intr"]
    ts = np.linspace(geo["t_m"], t_cpa, 8)
    ipos, _ = intruder_track(it["position_m"], it["velocity_mps"], it["maneuvers"], ts)
    pts.extend(ipos)
    pts_a = np.array(pts)
    lo, hi = pts_a.min(axis=0), pts_a.max(axis=0)
    m = p.edge_margin_m
    slack = np.array([w - 2 * m, h - 2 * m]) - (hi - lo)
    if np.any(slack < 0):
        return None
    off = np.array([m, m]) - lo + rng.uniform(0.0, 1.0, 2) * slack
    start = off
    p0 = np.asarray(it["position_m"]) + off
    if not (-p.start_margin_m <= p0[0] <= w + p.start_margin_m and -p.start_margin_m <= p0[1] <= h + p.start_margin_m):
        return None
    if math.dist(p0, start) < p.min_start_separation_m:
        return None
    return off


def _block(p: EncounterParams, rng: np.random.Generator, start: np.ndarray, target: np.ndarray,
           own_cpa: np.ndarray) -> dict[str, Any] | None:
    w, h = p.grid_size[0] * p.cell_m, p.grid_size[1] * p.cell_m
    line = target - start
    u = line / float(np.hypot(*line))
    n = np.array([-u[1], u[0]])
    for _ in range(50):
        c = start + _uniform(rng, p.block_along) * line + _uniform(rng, p.block_offset_m) * n
        sx, sy = _uniform(rng, p.block_size_m), _uniform(rng, p.block_size_m)
        lo = np.array([max(0.0, c[0] - sx / 2), max(0.0, c[1] - sy / 2)])
        hi = np.array([min(w, c[0] + sx / 2), min(h, c[1] + sy / 2)])
        if np.any(hi - lo < 30.0):
            continue
        if min(_rect_dist(lo, hi, q) for q in (start, target, own_cpa)) < p.block_clearance_m:
            continue
        return {"min_m": [round(float(lo[0]), 3), round(float(lo[1]), 3)],
                "max_m": [round(float(hi[0]), 3), round(float(hi[1]), 3)]}
    return None


def _rect_dist(lo: np.ndarray, hi: np.ndarray, q: np.ndarray) -> float:
    d = np.maximum(np.maximum(lo - q, q - hi), 0.0)
    return float(np.hypot(*d))


def _round_doc_vectors(intr: dict[str, Any], off: np.ndarray) -> dict[str, Any]:
    out = {"position_m": [float(x) for x in np.asarray(intr["position_m"]) + off],
           "velocity_mps": [float(x) for x in intr["velocity_mps"]]}
    mans = [{k: (float(v) if k != "velocity_mps" else [float(x) for x in v]) for k, v in m.items()}
            for m in intr["maneuvers"]]
    if mans:
        out["maneuvers"] = mans
    return out


def generate(params: EncounterParams, seed: int, k: int) -> Encounter:
    """Encounter ``k`` of ``seed``: its scenario document and geometry. A pure function of its arguments.

    Args:
        params: the distributions (:class:`EncounterParams`).
        seed: the campaign's seed.
        k: the encounter's index; it draws from ``numpy.random.default_rng([seed, k])`` alone.

    Returns:
        The :class:`Encounter` (``document`` and ``info``).

    Raises:
        EncounterError: the parameters admit no encounter (a miss distance not below the safety distance, or no
            admissible draw within ``params.max_draws``); an :class:`~uavcosim.errors.InputError`.
    """
    p = params
    if not p.miss_distance_m[1] < p.safety_distance_m:
        raise EncounterError(f"miss_distance_m {p.miss_distance_m} must stay below safety_distance_m "
                             f"{p.safety_distance_m:g}")
    rng = np.random.default_rng([int(seed), int(k)])
    r_safe = p.safety_distance_m
    rejected: dict[str, int] = {}

    def reject(why: str) -> None:
        rejected[why] = rejected.get(why, 0) + 1

    for draw in range(1, p.max_draws + 1):
        cand = _draw(p, rng)
        if cand is None:
            reject("geometry")
            continue
        intr_local, geo = cand
        off = _place(p, rng, geo)
        if off is None:
            reject("limits")
            continue
        own_v = geo["own_v"]
        start = off.copy()
        target = start + p.uav_speed_mps * (geo["t_cpa"] + geo["after"]) * own_v / p.uav_speed_mps
        intr = _round_doc_vectors(intr_local, off)
        t_straight = float(np.hypot(*(target - start))) / p.uav_speed_mps
        planner = {"safety_distance_m": r_safe, "lookahead_s": p.lookahead_s, **dict(p.planner)}
        doc: dict[str, Any] = {
            "name": f"encounter_s{seed}_k{k}",
            "duration_s": float(math.ceil(p.duration_factor * t_straight + p.duration_extra_s)),
            "seed": int(rng.integers(1, 2**31 - 1)),
            "grid": {"cell_m": p.cell_m, "size": [int(p.grid_size[0]), int(p.grid_size[1])]},
            "uav": {"position_m": [float(x) for x in start], "heading_deg": math.degrees(geo["psi"]),
                    "speed_mps": p.uav_speed_mps},
            "target": {"position_m": [float(x) for x in target]},
            "intruders": [intr],
            "planner": planner,
            "controller": {"reference_max_roll_deg": p.reference_max_roll_deg},
            "noise": {"enabled": bool(p.noise)},
        }
        block = None
        if p.clutter:
            block = _block(p, rng, start, target, start + geo["t_cpa"] * own_v)
            if block is None:
                reject("block")
                continue
            doc["forbidden"] = [block]
        # verification, on the document itself
        sep, t_min = min_unavoided_separation(doc)
        if not sep < r_safe:
            reject("no-conflict")
            continue
        start_sep = math.dist(intr["position_m"], start)
        if start_sep < max(p.min_start_separation_m, r_safe):
            reject("start-separation")
            continue
        t_m = geo["t_m"]
        p_m, _ = intruder_track(intr["position_m"], intr["velocity_mps"], intr.get("maneuvers", []), t_m)
        v_before = np.asarray(intr["velocity_mps"], dtype=float)   # the course flown until the manoeuvre
        pre_miss, pre_t = cv_prediction(start + t_m * own_v, own_v, p_m, v_before)
        pre_conflict = pre_miss <= r_safe and 0.0 <= pre_t <= p.lookahead_s
        if p.surprise:
            if pre_conflict:
                reject("surprise")
                continue
            tp = np.arange(0.0, t_m, 0.05)
            ip, _ = intruder_track(intr["position_m"], intr["velocity_mps"], intr.get("maneuvers", []), tp)
            if tp.size and float(np.min(np.hypot(*(ip - (start + tp[:, None] * own_v)).T))) <= r_safe:
                reject("surprise")
                continue
        best = math.nan
        if p.require_avoidable:
            best = hard_turn_best_sep(p.reference_max_roll_deg, start, own_v, intr, t_m + p.reaction_s,
                                      min(t_straight, geo["t_cpa"] + 20.0))
            if best < r_safe:
                reject("unavoidable")
                continue
        doc["description"] = (
            f"Generated encounter k={k} of seed {seed}: the intruder "
            f"{'turns' if p.turns else 'changes course'} by {math.degrees(geo['dchi']):+.0f} deg at "
            f"t={t_m:.1f} s, {geo['lead']:.1f} s before a CPA at t={geo['t_cpa']:.1f} s with a "
            f"{geo['miss']:.1f} m miss and a {math.degrees(geo['cross']):+.0f} deg crossing angle; "
            f"unavoided minimum separation {sep:.1f} m.")
        info = EncounterInfo(
            seed=int(seed), k=int(k), draws=draw, t_cpa_s=geo["t_cpa"], t_maneuver_s=t_m, lead_s=geo["lead"],
            miss_distance_m=geo["miss"], crossing_angle_deg=math.degrees(geo["cross"]),
            course_change_deg=math.degrees(geo["dchi"]), turn_rate_deg_s=geo["w_deg"],
            intruder_speed_mps=geo["si"], closing_speed_mps=geo["closing"], unavoided_min_sep_m=sep,
            unavoided_t_min_s=t_min, pre_maneuver_miss_m=pre_miss, pre_maneuver_t_cpa_s=pre_t,
            pre_maneuver_conflict=bool(pre_conflict), best_hard_turn_sep_m=best, start_separation_m=start_sep,
            has_block=block is not None, rejections=tuple(sorted(rejected.items())))
        return Encounter(document=doc, info=info)
    raise EncounterError(f"no admissible encounter for seed {seed}, k {k} in {p.max_draws} draws; "
                         f"widen the ranges or the grid")


def make_encounter(params: EncounterParams, seed: int, k: int) -> dict[str, Any]:
    """Encounter ``k`` of ``seed`` as a scenario document (a fresh dict; pure in its arguments).

    Args:
        params: the distributions.
        seed: the campaign's seed.
        k: the encounter's index.

    Returns:
        The scenario document (:func:`uavcosim.scenario.parse_scenario` reads it).

    Raises:
        EncounterError: as :func:`generate`.
    """
    return generate(params, seed, k).document


def make_encounters(params: EncounterParams, seed: int, n: int, start: int = 0) -> list[Encounter]:
    """Encounters ``start`` .. ``start + n - 1`` of ``seed``.

    Args:
        params: the distributions.
        seed: the campaign's seed.
        n: how many.
        start: the first index.

    Returns:
        The encounters, in index order.

    Raises:
        EncounterError: as :func:`generate`.
    """
    return [generate(params, seed, k) for k in range(start, start + n)]


# --------------------------------------------------------------------------- metrics of a flown encounter


def rect_clearance_m(rects: list[dict[str, Any]], xy: np.ndarray) -> np.ndarray:
    """Signed distance (m) from points (N, 2) to the nearest rectangle of a document's ``forbidden`` list;
    negative inside (independent of :func:`uavcosim.world.rect_clearance`)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    out = np.full(len(xy), np.inf)
    for r in rects:
        lo, hi = np.asarray(r["min_m"], dtype=float), np.asarray(r["max_m"], dtype=float)
        d = np.maximum(np.maximum(lo - xy, xy - hi), 0.0)
        outside = np.hypot(d[:, 0], d[:, 1])
        inside = np.minimum(xy - lo, hi - xy).min(axis=1)
        out = np.minimum(out, np.where(outside > 0, outside, -inside))
    return out


def flight_metrics(doc: dict[str, Any], channels: dict[str, np.ndarray], nmac_m: float = 30.0,
                   roll_deadband_deg: float = 1.0) -> dict[str, Any]:
    """Safety metrics of a flown encounter, recomputed from the logged channels.

    ``min_sep_m``: the flown UAV (``x_m``, ``y_m``) against the intruders' true tracks computed here from the
    document (:func:`intruder_track`); ``min_sep_logged_m``: against the logged ``intruder{k}_*`` channels;
    ``intruder_track_error_m``: the largest distance between the two intruder tracks (non-zero means that the
    simulator moves intruders differently from the document's meaning). ``roll_reversals_est``: sign changes of
    ``roll_ref_deg`` (ignoring |roll_ref| <= ``roll_deadband_deg``) at the ticks where the constant-velocity
    prediction from the true states shows a conflict (Eq. 7-10, ``planner.lookahead_s``).
    """
    planner = doc.get("planner", {})
    r_safe = float(planner.get("safety_distance_m", 50.0))
    lookahead = float(planner.get("lookahead_s", 60.0))
    t = np.asarray(channels["t_s"], dtype=float)
    own = np.column_stack([channels["x_m"], channels["y_m"]])
    yaw = np.radians(np.asarray(channels["yaw_deg"], dtype=float))
    spd = np.asarray(channels["speed_mps"], dtype=float)
    own_v = np.column_stack([spd * np.cos(yaw), spd * np.sin(yaw)])
    sep_truth, sep_logged, track_err = math.inf, math.inf, 0.0
    conflict = np.zeros(len(t), dtype=bool)
    for j, it in enumerate(doc.get("intruders", [])):
        ipos, ivel = intruder_track(it["position_m"], it["velocity_mps"], it.get("maneuvers", []), t)
        sep_truth = min(sep_truth, float(np.min(np.hypot(*(ipos - own).T))))
        kx, ky = f"intruder{j}_x_m", f"intruder{j}_y_m"
        if kx in channels:
            logged = np.column_stack([channels[kx], channels[ky]])
            sep_logged = min(sep_logged, float(np.min(np.hypot(*(logged - own).T))))
            track_err = max(track_err, float(np.max(np.hypot(*(logged - ipos).T))))
        d, vr = ipos - own, ivel - own_v
        vr2 = np.einsum("ij,ij->i", vr, vr)
        tc = np.where(vr2 > 1e-18, -np.einsum("ij,ij->i", d, vr) / np.where(vr2 > 1e-18, vr2, 1.0), 0.0)
        miss = np.hypot(*(d + tc[:, None] * vr).T)
        conflict |= (miss <= r_safe) & (tc >= 0.0) & (tc <= lookahead)
    rr = np.asarray(channels["roll_ref_deg"], dtype=float)
    sgn = np.where(rr > roll_deadband_deg, 1, np.where(rr < -roll_deadband_deg, -1, 0))[conflict & np.isfinite(rr)]
    sgn = sgn[sgn != 0]
    reversals = int(np.count_nonzero(np.diff(sgn))) if sgn.size > 1 else 0
    rects = doc.get("forbidden", [])
    clear = float(np.min(rect_clearance_m(rects, own))) if rects else None
    has_intr = bool(doc.get("intruders"))
    return {
        "min_sep_m": sep_truth if has_intr else None,
        "min_sep_logged_m": sep_logged if has_intr and math.isfinite(sep_logged) else None,
        "intruder_track_error_m": track_err if has_intr else None,
        "lost_separation": bool(has_intr and sep_truth < r_safe),
        "nmac": bool(has_intr and sep_truth < nmac_m),
        "min_clearance_m": clear,
        "incursion": bool(clear is not None and clear < 0.0),
        "conflict_s": float(np.count_nonzero(conflict) * (t[1] - t[0])) if len(t) > 1 else 0.0,
        "roll_reversals_est": reversals,
    }
