"""The campaign's encounter model: encounter k of a campaign, as a pure function of (campaign, k).

Geometry (``docs/campaigns.md``; headings from +x toward +y, as in scenario files):

1. The UAV flies from its start S along a course drawn from ``uav_heading_deg`` at ``uav_speed_mps``.
2. Each of the ``intruders`` intruders gets its own closest point of approach (CPA) with that straight line: a
   time from ``t_cpa_s``, a crossing angle (random side), a speed and a miss distance. With probability
   ``maneuver_probability`` it changes course ``maneuver_lead_s`` before its CPA by ``course_change_deg``
   (random sign), as a constant-rate turn (probability ``turn_probability``) or a velocity jump; its track is
   built backward from the CPA (:func:`uavcosim.encounters.build_intruder`), so that the straight-flying UAV
   misses it by exactly the drawn distance, below the safety distance.
3. The target lies ``after_cpa_s`` of UAV flight past the last CPA, on the line. A moving target (probability
   ``target_moving_probability``) flies at constant velocity and is placed so that the straight line is the
   UAV's collision course to it: the geometry of step 2 holds for it too. Its track stays in the grid until the
   encounter's time limit (step 5's placement).
4. Static clutter: a Poisson number of rectangles (mean ``blocks_per_km`` per km of the line) near the line,
   clear of the start, the target and every CPA position of the UAV, each of which the UAV can turn away from at
   the reference roll limit after ``reaction_s`` (:func:`_can_turn_away`).
5. A draw is admitted when every intruder starts at least ``min_start_separation_m`` (and the safety distance)
   away and within ``start_margin_m`` of the grid, lies at a bearing within ``bearing_deg``, and, for a
   manoeuvring intruder with ``surprise``, shows no conflict before its manoeuvre (Eq. 7-10); with
   ``require_avoidable`` a hard turn at the reference roll limit after each intruder's manoeuvre (or at t =
   ``reaction_s`` for a straight one) keeps the safety distance from it. Otherwise the same generator draws again.

The picture (the start, the straight line, the target's track to the time limit, the intruders' tracks near their
CPAs) is translated to a random place where it fits the grid. Encounter ``k`` of ``campaign.seed`` draws from
``numpy.random.default_rng([seed, k])`` alone: any encounter can be regenerated, flown and exported by itself.
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavcosim.airframe import G_MPS2
from uavcosim.campaign.spec import Campaign
from uavcosim.encounters import (
    _advance,
    build_intruder,
    cv_prediction,
    hard_turn_best_sep,
    intruder_track,
)
from uavcosim.errors import CampaignError, ScenarioError
from uavcosim.planner.occupancy import TRACKING_ALLOWANCE_M

__all__ = ["EncounterDraw", "REFUSALS", "draw_encounter", "encounter_scenarios", "straight_reference"]

REFUSALS: dict[str, str] = {
    "geometry": "a manoeuvre before t = 0 (encounter.maneuver_lead_s against encounter.t_cpa_s)",
    "closing-speed": "an intruder closing slower than encounter.min_closing_speed_mps",
    "limits": "the tracks do not fit in the grid less encounter.edge_margin_m, or an intruder starts more than "
              "encounter.start_margin_m outside it (encounter.grid_size, encounter.cell_m, encounter.uav_speed_mps, "
              "encounter.t_cpa_s, encounter.after_cpa_s)",
    "start-separation": "an intruder starts nearer than encounter.min_start_separation_m or the safety distance",
    "bearing": "an intruder starts outside encounter.bearing_deg",
    "surprise": "a conflict is predicted before the manoeuvre (encounter.surprise)",
    "unavoidable": "no hard turn after the manoeuvre keeps the safety distance (encounter.require_avoidable, "
                   "encounter.reaction_s)",
    "no-conflict": "the straight-flying UAV keeps the safety distance",
}
"""What each of the draw's checks refuses (the names in an encounter's ``geometry.refused``), and the campaign
keys that govern it: a campaign with no admissible draw names them in its error."""


@dataclass(frozen=True)
class EncounterDraw:
    """Encounter ``k`` of a campaign.

    Attributes:
        k: its index.
        document: the scenario document flown with avoidance on (``parse_scenario`` reads it).
        geometry: what it was drawn from, JSON-ready: per intruder (``intruders``: CPA time, crossing angle,
            manoeuvre time and size, ...), the straight line's length and time, the number of blocks, whether the
            target moves, the draws taken.
    """

    k: int
    document: dict[str, Any]
    geometry: dict[str, Any]

    def avoidance_off(self) -> dict[str, Any]:
        """The same encounter with the intruders ignored by the planner.

        Returns:
            A new scenario document: ``planner.avoid_intruders = false``, the name suffixed ``_off``.
        """
        doc = copy.deepcopy(self.document)
        doc["name"] = f"{doc['name']}_off"
        doc["planner"]["avoid_intruders"] = False
        return doc


def _u(rng: np.random.Generator, lohi: tuple[float, float]) -> float:
    lo, hi = lohi
    return lo if hi <= lo else float(rng.uniform(lo, hi))


def _sign(rng: np.random.Generator) -> float:
    return 1.0 if rng.random() < 0.5 else -1.0


def _unit(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def _rect_dist(lo: np.ndarray, hi: np.ndarray, q: np.ndarray) -> float:
    d = np.maximum(np.maximum(lo - q, q - hi), 0.0)
    return float(np.hypot(*d))


def _can_turn_away(lo: np.ndarray, hi: np.ndarray, own_v: np.ndarray, roll_deg: float, reaction_s: float,
                   clearance_m: float = TRACKING_ALLOWANCE_M, dt_s: float = 0.1) -> bool:
    """Whether the UAV, starting at the origin with velocity ``own_v`` (m/s), can keep ``clearance_m`` (m) from the
    rectangle ``lo``..``hi`` (m): straight for ``reaction_s`` (s), then a turn at the reference roll limit
    ``roll_deg`` (deg) to the left or to the right through 90 degrees, then straight on for a turn radius; one side
    that stays clear is enough. (A block the start flies into whichever way it turns is the generator's collision,
    not the planner's: both arms of two standard encounters crossed one 140 m ahead of the start.)"""
    v = float(np.hypot(*own_v))
    w = G_MPS2 * math.tan(math.radians(roll_deg)) / v
    t_turn = 0.5 * math.pi / w
    t = np.arange(0.0, reaction_s + t_turn + 1.0 / w + dt_s, dt_s)
    tau = np.clip(t - reaction_s, 0.0, t_turn)
    after = np.clip(t - reaction_s - t_turn, 0.0, None)
    for sign in (1.0, -1.0):
        p, vel = _advance(reaction_s * own_v, own_v, sign * w, tau)
        pts = np.where((t < reaction_s)[:, None], t[:, None] * own_v, p) + after[:, None] * vel
        d = np.maximum(np.maximum(lo - pts, pts - hi), 0.0)
        if float(np.min(np.hypot(d[:, 0], d[:, 1]))) >= clearance_m:
            return True
    return False


def _scenario_section(c: Campaign, name: str) -> dict[str, Any]:
    return copy.deepcopy((c.scenario or {}).get(name, {}))


def _draw_once(c: Campaign, rng: np.random.Generator) -> tuple[str, dict[str, Any] | None]:
    """One candidate, or the name of the check that refused it."""
    e = c.encounter
    planner = c.planner()
    r_safe, lookahead = planner.safety_distance_m, planner.lookahead_s
    roll_deg = c.controller().reference_max_roll_deg
    vu = e.uav_speed_mps
    psi = math.radians(_u(rng, e.uav_heading_deg))
    u_hat = _unit(psi)
    own_v = vu * u_hat
    m = int(rng.integers(e.intruders[0], e.intruders[1] + 1))
    local: list[dict[str, Any]] = []
    geo: list[dict[str, Any]] = []
    for _ in range(m):
        t_cpa = _u(rng, e.t_cpa_s)
        cross = math.radians(_u(rng, e.crossing_angle_deg)) * _sign(rng)
        si = _u(rng, e.intruder_speed_mps)
        miss = _u(rng, e.miss_distance_m)
        side = _sign(rng)
        maneuver = bool(rng.random() < e.maneuver_probability)
        lead, dchi, w_deg = math.nan, 0.0, None
        if maneuver:
            lead = _u(rng, e.maneuver_lead_s)
            dchi = math.radians(_u(rng, e.course_change_deg)) * _sign(rng)
            if rng.random() < e.turn_probability:
                w_deg = _u(rng, e.turn_rate_deg_s) * math.copysign(1.0, dchi)
        t_m = t_cpa - lead if maneuver else math.nan
        if maneuver and t_m <= 0.0:
            return "geometry", None
        built = build_intruder(own_v, psi, t_cpa, t_m if maneuver else 0.0, cross, si, miss, side, dchi, w_deg,
                               min_closing_speed_mps=e.min_closing_speed_mps)
        if built is None:
            return "closing-speed", None
        intr, closing = built
        local.append(intr)
        geo.append({"t_cpa_s": t_cpa, "crossing_angle_deg": math.degrees(cross), "speed_mps": si,
                    "miss_distance_m": miss, "closing_speed_mps": closing, "maneuver": maneuver,
                    "t_maneuver_s": t_m if maneuver else None, "lead_s": lead if maneuver else None,
                    "course_change_deg": math.degrees(dchi) if maneuver else None, "turn_rate_deg_s": w_deg})
    t_last = max(g["t_cpa_s"] for g in geo)
    t_int = t_last + _u(rng, e.after_cpa_s)
    meet = t_int * own_v                       # where the UAV meets the target, flying straight
    moving = bool(rng.random() < e.target_moving_probability)
    v_t = _u(rng, e.target_speed_mps) * _unit(float(rng.uniform(-math.pi, math.pi))) if moving else np.zeros(2)
    target0 = meet - t_int * v_t
    duration_s = float(math.ceil(e.duration_factor * t_int + e.duration_extra_s))

    # placement in the grid (a moving target's whole track up to the time limit: one that left the grid could
    # not be planned to, and the run timed out)
    w, h = e.grid_size[0] * e.cell_m, e.grid_size[1] * e.cell_m
    pts = [np.zeros(2), meet, target0, target0 + duration_s * v_t]
    for g, it in zip(geo, local, strict=True):
        t_from = g["t_maneuver_s"] if g["maneuver"] else max(0.0, g["t_cpa_s"] - 10.0)
        ip, _ = intruder_track(it["position_m"], it["velocity_mps"], it["maneuvers"],
                               np.linspace(t_from, g["t_cpa_s"], 8))
        pts.extend(ip)
    arr = np.array(pts)
    lo, hi = arr.min(axis=0), arr.max(axis=0)
    slack = np.array([w, h]) - 2.0 * e.edge_margin_m - (hi - lo)
    if np.any(slack < 0.0):
        return "limits", None
    off = e.edge_margin_m - lo + rng.uniform(0.0, 1.0, 2) * slack
    start = off
    intruders = []
    for g, it in zip(geo, local, strict=True):
        p0 = np.asarray(it["position_m"]) + off
        if not (-e.start_margin_m <= p0[0] <= w + e.start_margin_m and -e.start_margin_m <= p0[1] <= h +
                e.start_margin_m):
            return "limits", None
        g["start_separation_m"] = math.dist(p0, start)
        if g["start_separation_m"] < max(e.min_start_separation_m, r_safe):
            return "start-separation", None
        g["bearing_deg"] = _wrap_deg(math.degrees(math.atan2(p0[1] - start[1], p0[0] - start[0]) - psi))
        if not e.bearing_deg[0] <= g["bearing_deg"] <= e.bearing_deg[1]:
            return "bearing", None
        entry = {"position_m": [float(x) for x in p0], "velocity_mps": [float(x) for x in it["velocity_mps"]]}
        if it["maneuvers"]:
            entry["maneuvers"] = [{k: (float(v) if k != "velocity_mps" else [float(x) for x in v])
                                   for k, v in man.items()} for man in it["maneuvers"]]
        intruders.append(entry)

    # clutter
    length = float(np.hypot(*meet))
    blocks = []
    cpa_points = [start + g["t_cpa_s"] * own_v for g in geo]
    keep_clear = [start, start + meet, target0 + off, *cpa_points]
    n_blocks = int(rng.poisson(e.blocks_per_km * length / 1000.0)) if e.blocks_per_km > 0.0 else 0
    n_hat = np.array([-u_hat[1], u_hat[0]])
    for _ in range(n_blocks):
        for _try in range(50):
            cen = start + float(rng.uniform(0.1, 0.9)) * meet + _u(rng, e.block_offset_m) * n_hat
            sx, sy = _u(rng, e.block_size_m), _u(rng, e.block_size_m)
            blo = np.array([max(0.0, cen[0] - sx / 2), max(0.0, cen[1] - sy / 2)])
            bhi = np.array([min(w, cen[0] + sx / 2), min(h, cen[1] + sy / 2)])
            if np.any(bhi - blo < e.cell_m) or min(_rect_dist(blo, bhi, q) for q in keep_clear) < \
                    e.block_clearance_m or not _can_turn_away(blo - start, bhi - start, own_v, roll_deg, e.reaction_s):
                continue
            blocks.append({"min_m": [round(float(blo[0]), 3), round(float(blo[1]), 3)],
                           "max_m": [round(float(bhi[0]), 3), round(float(bhi[1]), 3)]})
            break

    # checks on the document's own tracks
    own_t = np.arange(0.0, t_int + 0.02, 0.02)
    own = start + own_t[:, None] * own_v
    for g, it in zip(geo, intruders, strict=True):
        ip, _ = intruder_track(it["position_m"], it["velocity_mps"], it.get("maneuvers", []), own_t)
        sep = np.hypot(*(ip - own).T)
        i = int(np.argmin(sep))
        g["unavoided_min_sep_m"], g["unavoided_t_min_s"] = float(sep[i]), float(own_t[i])
        mans = it.get("maneuvers", [])
        if g["maneuver"] and e.surprise:
            t_m = g["t_maneuver_s"]
            p_m, _ = intruder_track(it["position_m"], it["velocity_mps"], mans, t_m)
            pre_miss, pre_t = cv_prediction(start + t_m * own_v, own_v, p_m, it["velocity_mps"])
            if pre_miss <= r_safe and 0.0 <= pre_t <= lookahead:
                return "surprise", None
            before = own_t < t_m
            if np.any(before) and float(np.min(sep[before])) <= r_safe:
                return "surprise", None
        g["best_hard_turn_sep_m"] = None
        if e.require_avoidable:
            t_turn = (g["t_maneuver_s"] if g["maneuver"] else 0.0) + e.reaction_s
            best = hard_turn_best_sep(roll_deg, start, own_v, it, t_turn, min(t_int, g["t_cpa_s"] + 20.0))
            g["best_hard_turn_sep_m"] = best
            if best < r_safe:
                return "unavoidable", None
    if not min(g["unavoided_min_sep_m"] for g in geo) < r_safe:   # pragma: no cover - built to conflict
        return "no-conflict", None
    t_straight = t_int
    doc: dict[str, Any] = {
        "duration_s": duration_s,
        "seed": int(rng.integers(1, 2**31 - 1)),
        "grid": {"cell_m": e.cell_m, "size": [int(e.grid_size[0]), int(e.grid_size[1])]},
        "uav": {"position_m": [float(x) for x in start], "heading_deg": math.degrees(psi), "speed_mps": vu},
        "target": {"position_m": [float(x) for x in target0 + off]},
        "intruders": intruders,
        "planner": {**_scenario_section(c, "planner"), "safety_distance_m": r_safe, "lookahead_s": lookahead},
    }
    if moving:
        doc["target"]["velocity_mps"] = [float(x) for x in v_t]
    if blocks:
        doc["forbidden"] = blocks
    for name in ("controller", "noise", "plant"):
        if _scenario_section(c, name):
            doc[name] = _scenario_section(c, name)
    geometry = {"intruders": geo, "straight_length_m": length, "straight_time_s": t_straight,
                "blocks": len(blocks), "target_moving": moving,
                "target_speed_mps": float(np.hypot(*v_t)), "uav_course_deg": math.degrees(psi),
                "unavoided_min_sep_m": min(g["unavoided_min_sep_m"] for g in geo)}
    return "", {"document": doc, "geometry": geometry}


def draw_encounter(c: Campaign, k: int) -> EncounterDraw:
    """Encounter ``k`` of the campaign: a pure function of ``(c, k)``.

    Args:
        c: the campaign.
        k: the index, 0 <= k < ``c.campaign.n`` (any non-negative k is drawn; the campaign flies the first n).

    Returns:
        The :class:`EncounterDraw`.

    Raises:
        CampaignError: no admissible draw within ``encounter.max_draws`` (the distributions admit almost no
            encounter: widen them or the grid).
    """
    if k < 0:
        raise CampaignError(f"encounter index must be >= 0, got {k}")
    seed = c.campaign.seed
    rng = np.random.default_rng([int(seed), int(k)])
    refused: dict[str, int] = {}
    for draw in range(1, c.encounter.max_draws + 1):
        why, cand = _draw_once(c, rng)
        if cand is None:
            refused[why] = refused.get(why, 0) + 1
            continue
        doc = cand["document"]
        doc = {"name": f"{c.campaign.name}_k{k}"[:200],
               "description": f"Encounter k={k} of campaign {c.campaign.name!r} (seed {seed}): "
                              f"{len(doc['intruders'])} intruder(s), unavoided minimum separation "
                              f"{cand['geometry']['unavoided_min_sep_m']:.1f} m.", **doc}
        geometry = {**cand["geometry"], "draws": draw, "refused": dict(sorted(refused.items()))}
        return EncounterDraw(k=int(k), document=doc, geometry=geometry)
    top = max(refused, key=lambda w: (refused[w], w))
    raise CampaignError(f"{c.source}: encounter {k}: no admissible draw in {c.encounter.max_draws} "
                        f"(refused: {', '.join(f'{n} {w}' for w, n in sorted(refused.items()))}); most often "
                        f"{top}: {REFUSALS.get(top, 'see docs/campaigns.md')}; widen the distributions or the grid")


def encounter_scenarios(c: Campaign, k: int) -> tuple[Any, Any | None, EncounterDraw]:
    """Encounter ``k`` parsed as scenarios: avoidance on, avoidance off (None when the campaign does not fly it).

    Args:
        c: the campaign.
        k: the index.

    Returns:
        ``(on, off, draw)``: two :class:`~uavcosim.scenario.Scenario` (or ``off`` None) and the draw.

    Raises:
        CampaignError: no admissible draw, or the scenario refuses the encounter (a merged ``[scenario]`` key that
            contradicts the geometry); the message names encounter k and the scenario's key.
    """
    from uavcosim.scenario import parse_scenario

    d = draw_encounter(c, k)
    try:
        on = parse_scenario(d.document, source=f"{c.source}#encounter{k}")
        off = parse_scenario(d.avoidance_off(), source=f"{c.source}#encounter{k}-off") \
            if c.campaign.avoidance_off else None
    except ScenarioError as err:
        problems = getattr(err, "problems", None)
        if not problems:
            raise CampaignError(_campaign_keys(str(err))) from None
        text = "; ".join(f"{_campaign_keys(key)}: {_campaign_keys(m)}" if key else _campaign_keys(m)
                         for key, m in problems)
        raise CampaignError(f"{err.source}: {text}") from None
    return on, off, d


_DRAWN_KEYS = {"uav.speed_mps": "encounter.uav_speed_mps", "uav.heading_deg": "encounter.uav_heading_deg",
               "grid.cell_m": "encounter.cell_m", "grid.size": "encounter.grid_size",
               "target.velocity_mps": "encounter.target_speed_mps",
               "duration_s": "encounter.duration_factor and encounter.duration_extra_s"}
"""Scenario keys the encounter model sets, and the campaign keys they come from."""
_KEY = re.compile(r"(?<![\w.])(uav\.speed_mps|uav\.heading_deg|grid\.cell_m|grid\.size|target\.velocity_mps|duration_s|"
                  r"(?:controller|planner|noise|plant)\.[a-z_]+)(?![\w.])")


def _campaign_keys(text: str) -> str:
    """``text`` (a scenario's error about a drawn encounter) with each scenario key named as the campaign's key it
    comes from: ``uav.speed_mps`` as ``encounter.uav_speed_mps``, ``controller.x`` as ``scenario.controller.x``."""
    return _KEY.sub(lambda m: _DRAWN_KEYS.get(m.group(1), f"scenario.{m.group(1)}"), text)


def straight_reference(sc: Any) -> tuple[float, float]:
    """The unobstructed straight flight to the target: its time (s) and path length (m), to capture.

    A static target: the straight line from the start, less the capture radius. A moving target: the collision
    course at the UAV's speed (the campaign's targets are placed on it), to the capture radius.

    Args:
        sc: the :class:`~uavcosim.scenario.Scenario`.

    Returns:
        ``(time_s, length_m)``.
    """
    v = sc.uav.speed_mps
    d = np.asarray(sc.target.position_m, dtype=float) - np.asarray(sc.uav.position_m, dtype=float)
    vt = np.asarray(sc.target.velocity_mps, dtype=float)
    cap = sc.target.capture_radius_m
    # the first t >= 0 with |d + vt t| = v t + cap: the UAV, on the collision course, is within cap of the target
    a = float(vt @ vt) - v * v
    b = 2.0 * float(d @ vt) - 2.0 * v * cap
    cc = float(d @ d) - cap * cap
    if cc <= 0.0:
        return 0.0, 0.0
    if abs(a) < 1e-12:
        t = -cc / b if b < 0.0 else math.inf
    else:
        disc = b * b - 4.0 * a * cc
        roots = [] if disc < 0.0 else [(-b - math.sqrt(disc)) / (2.0 * a), (-b + math.sqrt(disc)) / (2.0 * a)]
        pos = [r for r in roots if r >= 0.0]
        t = min(pos) if pos else math.inf
    return t, v * t
