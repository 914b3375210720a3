"""The kinematic planner model in the closed loop (``planner.model = "kinematic"``): the time-space MDP of motion
primitives (:mod:`uavcosim.planner.kinematic`) flown on its own clock.

Each replan either continues the plan being flown from the landing of the primitive in flight
(:func:`_plan_kinematic_new`), or starts at the end of a connector from the measured pose onto the lattice
(:mod:`uavcosim.planner.connector`); ``planner.keep_side`` keeps the side on which an intruder is passed
(:func:`_keep_side`), and ``planner.fallback = "least-risk"`` flies the least-risk path
(:mod:`uavcosim.planner.fallback`) when no free path exists. The plan carries its true times, so the reference
feeds its curvature forward (``build_reference(curvature_feedforward=True)``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from uavcosim.airframe import G_MPS2
from uavcosim.angles import wrap_pi
from uavcosim.metrics import roll_reversals
from uavcosim.planner.api import Planner, PlanStatus
from uavcosim.planner.connector import lattice_connectors
from uavcosim.planner.fallback import least_risk_path, risk_score
from uavcosim.planner.flatness import (
    DEFAULT_ROLL_SETTLING_S,
    EQ31_CONSTANT,
    FOLLOW_MIN_CHORD_M,
    omega_from_settling_time,
    thin_polyline,
)
from uavcosim.planner.grid_replanner import free_cell_centres, recovery_waypoints
from uavcosim.planner.intruders import predict_tracks
from uavcosim.planner.occupancy import ARC_MAX_TURN_RAD, TRACKING_ALLOWANCE_M, intruder_disc_radius_m, turn_radius_m
from uavcosim.planner.pose_search import inflate_rects, intruder_tracks, search_path
from uavcosim.planner.protocol import Plan, ReferenceBuilder, Sensed, WorldView
from uavcosim.scenario import Fallback, Scenario
from uavcosim.world import rect_clearance

__all__ = ["LatticeReplanner", "COMMIT_TOLERANCE_M", "COMMIT_HEADING_TOLERANCE_RAD", "KEEP_SIDE_MARGIN_S",
           "CONNECTOR_TRIES", "CLEARANCE_ALLOWANCE_M"]


COMMIT_TOLERANCE_M = 30.0
"""A kinematic replan continues the plan being flown (from the landing of the primitive in flight) while the vehicle
is within this distance of where that plan has it now; farther off, it plans from the measured state."""
COMMIT_HEADING_TOLERANCE_RAD = math.radians(30.0)


@dataclass(frozen=True, eq=False)
class _Flown:
    """The kinematic plan being flown: its dense curve with true times (the prefix of the primitive that was in
    flight when it was planned, then the plan), and its landings (time, cell, heading)."""

    times_s: np.ndarray
    points_m: np.ndarray
    landing_times_s: np.ndarray
    cells: np.ndarray
    headings: np.ndarray
    reached: bool


def _flown(result, prefix_t, prefix_xy) -> _Flown:
    cells = np.array([g[:2] for g in result.grid_path], dtype=np.int64).reshape(-1, 2)
    return _Flown(np.concatenate([prefix_t, result.times_s]), np.vstack([prefix_xy, result.waypoints_m]),
                  np.asarray(result.landing_times_s), cells, np.asarray(result.headings), bool(result.reached_target))


KEEP_SIDE_MARGIN_S = 3.0
"""planner.keep_side: a replan that would pass an intruder on the other side than the plan being flown replaces
it only when it reaches the target this much earlier (s), or when the plan being flown is no longer clear."""
ENCOUNTER_RANGE_FACTOR = 3.0
"""An intruder is "passed on a side" by a plan when the plan comes within this many safety distances of it."""


def _passing_sides(points, times, t, intr_pos, intr_vel, r_safe) -> np.ndarray:
    """(K,) the side (+1 / -1, 0 when not met) on which the path passes each intruder's constant-velocity track:
    the sign of v_intruder x (uav - intruder) at the closest approach."""
    dt = times - t
    out = np.zeros(len(intr_pos), dtype=np.int64)
    for k, (p, v) in enumerate(zip(intr_pos, intr_vel, strict=True)):
        d = points - (p[None, :] + dt[:, None] * v[None, :])
        m = int(np.argmin(np.hypot(d[:, 0], d[:, 1])))
        if math.hypot(*d[m]) <= ENCOUNTER_RANGE_FACTOR * r_safe:
            out[k] = 1 if v[0] * d[m, 1] - v[1] * d[m, 0] > 0 else -1
    return out


def _clear(points, times, t, intr_pos, intr_vel, omega, r_safe, rects, margin_m) -> bool:
    """The path keeps the safety distance from every intruder hypothesis (line, and arc and roll-outs when
    turning: :func:`~uavcosim.planner.pose_search.intruder_tracks`) and the margin from every forbidden rectangle."""
    tracks = intruder_tracks(intr_pos, intr_vel, omega, times - t)
    if tracks is not None and np.min(np.hypot(tracks[..., 0] - points[:, None, 0],
                                              tracks[..., 1] - points[:, None, 1])) <= r_safe:
        return False
    return not rects or bool(np.min(rect_clearance(rects, points)) >= margin_m)


def _with_prefix(res, prefix, t):
    """The plan with the rest of the primitive in flight before it: (points (n, 2) m, times (n,) s), the prefix's
    points spread evenly in time from ``t`` to the plan's start."""
    if prefix is None or not len(prefix):
        return np.asarray(res.waypoints_m, dtype=float), np.asarray(res.times_s, dtype=float)
    return (np.vstack([prefix, res.waypoints_m]),
            np.concatenate([np.linspace(t, res.t_s, len(prefix)), res.times_s]))


def _keep_side(flown, res, prefix, t, intr_pos, intr_vel, omega, r_safe, rects, margin_m):
    """planner.keep_side: (PlanResult, prefix, flown) to fly, the plan being flown kept when the new one would pass
    an intruder on the other side and is not :data:`KEEP_SIDE_MARGIN_S` faster, while the old one stays clear of the
    intruders by the safety distance plus :data:`CLEARANCE_ALLOWANCE_M` (kept while clear by the safety distance
    alone, a plan passing 0.2 m outside it was flown 8 m inside)."""
    if flown is None or not flown.reached or not len(intr_pos):
        return None
    keep = flown.times_s >= t - 1e-9
    old_pts, old_t = flown.points_m[keep], flown.times_s[keep]
    if len(old_pts) < 2:
        return None
    new_pts, new_t = _with_prefix(res, prefix, t)
    s_old = _passing_sides(old_pts, old_t, t, intr_pos, intr_vel, r_safe)
    s_new = _passing_sides(new_pts, new_t, t, intr_pos, intr_vel, r_safe)
    if not np.any(s_old * s_new < 0):
        return None
    if res.reached_target and new_t[-1] < old_t[-1] - KEEP_SIDE_MARGIN_S:
        return None
    if not _clear(old_pts, old_t, t, intr_pos, intr_vel, omega, r_safe + CLEARANCE_ALLOWANCE_M, rects, margin_m):
        return None
    kept = dataclasses.replace(res, waypoints_m=old_pts, times_s=old_t)
    return kept, None, flown


def _plan_kinematic(planner, flown, t, meas_xy, meas_yaw, intr_pos, intr_vel, target_xy, target_vel, r_safe,
                    omega=None, searched=None, least_risk=None):
    """:func:`_plan_kinematic_new`, then ``planner.keep_side`` (:func:`_keep_side`) when the new plan reaches, then
    the loop check (:func:`_unloop`) on a reaching plan."""
    res, prefix, new_flown = _plan_kinematic_new(planner, flown, t, meas_xy, meas_yaw, intr_pos, intr_vel,
                                                 target_xy, target_vel, r_safe, omega, searched, least_risk)
    sc = planner.scenario
    if sc.planner.keep_side and (res.reached_target or res.status is PlanStatus.HORIZON):
        kept = _keep_side(flown, res, prefix, t, intr_pos, intr_vel, omega, r_safe, sc.forbidden, planner.margin_m)
        if kept is not None:
            res, prefix, new_flown = kept
    if res.reached_target and not res.settings.get("searched"):
        unlooped = _unloop(planner, res, prefix, t, meas_xy, meas_yaw, intr_pos, intr_vel, omega, target_xy, r_safe,
                           searched, target_vel)
        if unlooped is not None:
            return unlooped, None, None
    return res, prefix, new_flown


LOOP_LENGTH_FACTOR = 2.0
"""A reaching plan longer than this many times the straight distance to the target, plus one turn circle, loops:
:func:`_unloop` then tries the path search (whose path must be under half as long, or a turn circle shorter:
:data:`LOOP_SHORTER_BY_TURNS`). It was 3 until session 16:
after an avoidance a plan flew a 4.3 km loop to the grid's edge and back (3.4 times the distance) and timed out
(standard campaign encounter 6). At 2, over the standard campaign's 2000 encounters, 7 captures came sooner by more
than 1 s (6 from a timeout, three by 45-50 s), none later, with the same separations lost
(``docs/kinematic-planner.md``, "Near passes and long loops")."""
LOOP_SHORTER_FRACTION = 0.5
"""The searched path replaces a looping plan when it is at most this fraction of the plan's length."""
LOOP_SHORTER_BY_TURNS = 1.0
"""... or when it is shorter by at least this many turn circles (2 pi R_min each): a lap the aircraft need not fly.
After an intruder turned across its way, every plan of standard campaign encounter 254 reached the target by a 4.1 km
loop and the searched path was 0.51-0.55 of it; the plans shrank by the distance flown, the ratio never fell under
a half, and the run timed out. With this rule it is captured at 114.6 s; over the standard campaign's 2000
encounters one other capture changed by more than 1 s (3.4 s sooner), and none came later
(``docs/kinematic-planner.md``, "A loop a turn circle longer than the searched path")."""
NEAR_PASS_RADII = 0.5
"""A reaching plan that passes within this many minimum turn radii of the target, outside its capture disc, before it
reaches it (:func:`first_near_pass`) also gets the path search (:func:`_unloop`). The lattice cannot always steer
into the target's cell on a pass (45-degree turns on R_min from cell centres, one-cell sidesteps): an encounter at
40 m/s on 40 m cells passed its target 68 m off, then planned a second pass 63 s later and timed out; a point inside
the turn circle is out of reach once it is near, so the search starts from the vehicle while the pass is ahead."""
NEAR_PASS_GAIN_S = 5.0
"""The searched path replaces a plan with such a pass when it reaches the target at least this long (s) sooner."""
NEAR_PASS_WITHIN_S = 30.0
"""Only a pass at most this far ahead (s) is searched for. Farther ahead, later replans often find a quicker
plan themselves, and the searched path, kept once in flight, pre-empts them: of the six encounters at 40 m/s that
the rule changed, with 60 s one arrived 9 s later (54.7 to 63.8 s) and one 3 s later; with 30 s none arrived later
and the timeout still became a capture (``docs/kinematic-planner.md``, "Near passes and long loops")."""


def first_near_pass(points_m: np.ndarray, times_s: np.ndarray, target_xy: np.ndarray, target_vel: np.ndarray,
                    t_s: float, near_m: float, capture_m: float) -> float | None:
    """The time (s) of a path's first pass within ``near_m`` of the target, when that pass misses the capture disc
    (``capture_m``) and the path comes nearer to the target later; else None.

    Args:
        points_m: (n, 2) the path (m).
        times_s: (n,) their times (s).
        target_xy: the target's position at ``t_s`` (m).
        target_vel: its velocity (m/s).
        t_s: now (s).
        near_m: the pass radius (m).
        capture_m: the radius within which a pass captures (m).

    Returns:
        The time of the pass's closest point, or None.
    """
    txy = np.asarray(target_xy, dtype=float)[None, :] + (times_s - t_s)[:, None] * np.asarray(target_vel)[None, :]
    dist = np.hypot(*(points_m - txy).T)
    idx = np.flatnonzero(dist <= near_m)
    if not idx.size:
        return None
    gaps = np.flatnonzero(np.diff(idx) > 1)
    i0, i1 = int(idx[0]), int(idx[gaps[0]] if gaps.size else idx[-1])
    m = i0 + int(np.argmin(dist[i0:i1 + 1]))
    if dist[m] <= capture_m or dist[m] <= float(np.min(dist[i1 + 1:], initial=math.inf)):
        return None
    return float(times_s[m])


def _unloop(planner, res, prefix, t, meas_xy, meas_yaw, intr_pos, intr_vel, omega, target_xy, r_safe, searched,
            target_vel=(0.0, 0.0)):
    """A reaching plan that loops: the searched path (:func:`_continue_search`, else :func:`_search_rescue`) as the
    plan, when it is less than :data:`LOOP_SHORTER_FRACTION` of the plan's length or shorter by
    :data:`LOOP_SHORTER_BY_TURNS` turn circles; else None. A searched path in flight (:func:`_continue_search`) is
    kept on the same condition whether the new plan loops or not. A plan that passes near the target before it
    reaches it (:data:`NEAR_PASS_RADII`) is searched too, and the searched path replaces it when it reaches the
    target :data:`NEAR_PASS_GAIN_S` sooner.

    The MDP's slip into a blocked neighbour is an obstacle, and with the paper's discount (0.6 per second) a route
    through a gap one or two cells wide is worth less than a loop that never gets there: a target behind gaps of
    40-50 m was circled for 200 s with every plan "reaching" it by a loop of about 5 km (random_sweep seed 16 #28).
    The search, deterministic and clear of the margins, flies through."""
    pts, times = _with_prefix(res, prefix, t)
    if len(pts) < 2:
        return None
    length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
    straight = math.hypot(*(np.asarray(target_xy, dtype=float) - np.asarray(meas_xy, dtype=float)))
    looping = length > LOOP_LENGTH_FACTOR * straight + 2.0 * math.pi * planner.r_min_m
    # a searched path in flight is kept against any plan twice its length (or a lap longer), loop or not: the loop
    # test alone let a 5 km plan take over again as soon as it fell under 3x the distance, and the vehicle circled
    limit = max(LOOP_SHORTER_FRACTION * length, length - LOOP_SHORTER_BY_TURNS * 2.0 * math.pi * planner.r_min_m)
    sc = planner.scenario
    t_pass = first_near_pass(pts, times, target_xy, target_vel, t, NEAR_PASS_RADII * planner.r_min_m,
                             sc.target.capture_radius_m - TRACKING_ALLOWANCE_M)
    near = t_pass is not None and t_pass - t <= NEAR_PASS_WITHIN_S
    if near:   # a loop or not, a near pass ahead: searched, and flown when NEAR_PASS_GAIN_S sooner
        looping = True
        limit = max(limit, length - NEAR_PASS_GAIN_S * sc.uav.speed_mps)
    got = _continue_search(planner, searched, t, meas_xy, meas_yaw, intr_pos, intr_vel, omega, r_safe, target_xy,
                           target_vel)
    if got is not None and searched[4]:
        # a searched path into the capture disc in flight, begun for a near pass: kept unless the plan is shorter
        # (the plan's next pass may again miss the disc: a reaching plan's end is only its target's cell)
        near, limit = True, max(limit, length)
    if got is None and not looping:
        return None
    if got is None:
        got = _search_rescue(planner, t, meas_xy, meas_yaw, intr_pos, intr_vel, omega, target_xy, r_safe, target_vel)
    if got is None:
        return None
    g_pts = got[0]
    if float(np.sum(np.hypot(*np.diff(g_pts, axis=0).T))) > limit:
        return None
    return _as_searched(res, *got, near_pass=near)


def _as_searched(res, points_m, times_s, roll_rad, settling_s, near_pass=False):
    """``res`` carrying a searched path instead of its own (reached; ``settings["searched"]``, and the roll bound
    and roll-shaping settling time its reference keeps, None for the scenario's and the default;
    ``settings["searched_near_pass"]`` when it was searched for a pass near the target, :data:`NEAR_PASS_RADII`)."""
    return dataclasses.replace(res, waypoints_m=points_m, times_s=times_s, reached_target=True,
                               status=PlanStatus.REACHED,
                               settings={**res.settings, "searched": True, "searched_max_roll_rad": roll_rad,
                                         "searched_roll_settling_s": settling_s, "searched_near_pass": near_pass})


CONNECTOR_RADIUS_FACTORS = (1.2, 1.05)
"""Connectors (:mod:`uavcosim.planner.connector`) turn on these many minimum turn radii: the first keeps the
reference roll authority to correct while it flies it; the second, about the primitives' own radius, is for a
start that allows no wider turn (a block close ahead) and costs :data:`CONNECTOR_TIGHT_PENALTY_S`."""
CONNECTOR_TIGHT_PENALTY_S = 2.0
"""Arrival-time penalty (s) of a connector on the tighter radius when connectors' plans are compared."""
CONNECTOR_TRIES = 24
"""How many connectors (the shortest first, clear of intruders and forbidden regions) a replan from the measured
state plans from; the plan that reaches the target first is flown. Only when none finds a path does the planner
start from the vehicle's cell as if it were at its centre. (The later landings reuse the first one's solution,
:meth:`~uavcosim.planner.api.Planner.plan`: one solve and up to 24 roll-outs.)"""

CLEARANCE_ALLOWANCE_M = 10.0
"""The rest of the primitive in flight, the connectors and the plan kept on its side (``planner.keep_side``) are
checked against the predicted intruders at the safety distance plus this allowance (m) first, and at the safety
distance alone only when nothing clears the allowance. Checked at the safety distance itself, the paths accepted
passed the intruders 0.2-2.7 m outside it and were flown 1-12 m closer (the tracking error of a connector or a
turn, and the vehicle up to :data:`COMMIT_TOLERANCE_M` off the plan it continues): in 9 of the standard campaign's
24 losses of separation the closest point lay on such a path, and switching the allowance off alone brought 4 of
them back (measured with a since-dropped rule also on; ``docs/kinematic-planner.md``, "Late manoeuvres").
Required outright, the allowance left fewer connectors and sent more replans to the plan from the vehicle's cell,
which lost separation in encounters that had kept it."""

CONNECTOR_REVERSAL_PENALTY_S = 3.0
"""Among the connectors' plans, each reversal of the turn direction (the connector's S-curve, or a turn one way and
then the other in the plan) over their first :data:`CONNECTOR_SCORE_S` costs this many seconds of arrival time: a
plan with one reversal more must reach the target this much earlier to be flown."""
CONNECTOR_SCORE_S = 10.0
"""The stretch (s) of connector and plan over which turn reversals are counted."""


def _path_reversals(points: np.ndarray, speed_mps: float, horizon_s: float) -> int:
    """Reversals of the turn direction along the first ``horizon_s`` of a dense curve flown at ``speed_mps``: the
    sign changes of its coordinated-turn roll atan(V^2 kappa / g), beyond the reversal deadband."""
    pts = thin_polyline(np.asarray(points, dtype=float), FOLLOW_MIN_CHORD_M)
    d = np.diff(pts, axis=0)
    ln = np.hypot(d[:, 0], d[:, 1])
    keep = np.concatenate([[True], np.cumsum(ln)[:-1] <= speed_mps * horizon_s])
    th = np.unwrap(np.arctan2(d[keep, 1], d[keep, 0]))
    if len(th) < 2:
        return 0
    kappa = np.diff(th) / (0.5 * (ln[keep][1:] + ln[keep][:-1]))
    roll_deg = np.degrees(np.arctan(speed_mps**2 * kappa / G_MPS2))
    return roll_reversals(roll_deg, np.ones(len(roll_deg), dtype=bool))


def _plan_from_landing(planner, t_land, cell, heading, prefix, prefix_t, t, intr_pos, intr_vel, target_xy,
                       target_vel, omega):
    """Plan from a lattice state the vehicle will reach at ``t_land`` along ``prefix``: (PlanResult, prefix, _Flown),
    or None when that plan neither reaches the target nor fills the horizon. The intruders and the target are
    predicted to ``t_land``."""
    lead = float(t_land - t)
    start_xy = (np.asarray(cell, dtype=float) + 0.5) * planner.cell_m
    if omega is not None and np.any(omega != 0.0):   # the intruders where they will be at the landing
        ip = predict_tracks(intr_pos, intr_vel, omega, np.array([lead]), max_turn_rad=ARC_MAX_TURN_RAD)[0]
        ang = np.clip(omega * lead, -ARC_MAX_TURN_RAD, ARC_MAX_TURN_RAD)   # rolled out with the position
        c, s_ = np.cos(ang), np.sin(ang)
        iv = np.column_stack([c * intr_vel[:, 0] - s_ * intr_vel[:, 1], s_ * intr_vel[:, 0] + c * intr_vel[:, 1]])
    else:
        ip, iv = intr_pos + lead * intr_vel, intr_vel
    res = planner.plan(float(t_land), start_xy, heading * math.pi / 4.0, ip, iv, target_xy + lead * target_vel,
                       target_vel, intr_turn_rps=omega)
    if res.reached_target or res.status is PlanStatus.HORIZON:
        return res, prefix, _flown(res, prefix_t[:-1], prefix[:-1])
    return None


def _continuation(flown, t, meas_xy, meas_yaw):
    """The rest of the primitive in flight of the plan being flown: (prefix (n, 2) m, its times (n,) s, the index of
    the landing it ends at), while the vehicle is within :data:`COMMIT_TOLERANCE_M` and
    :data:`COMMIT_HEADING_TOLERANCE_RAD` of where that plan has it now; else None."""
    if flown is None or len(flown.landing_times_s) < 1:
        return None
    lt = flown.landing_times_s
    ahead = np.flatnonzero(lt > t + 1e-9)
    tw = flown.times_s
    if not (ahead.size and tw[0] <= t):
        return None
    kk = int(ahead[0])
    # the curve from now to the landing: its point now, the samples between, the landing
    inner = (tw > t + 1e-9) & (tw < lt[kk] - 1e-9)
    ends = np.array([t, lt[kk]])
    ends_xy = np.column_stack([np.interp(ends, tw, flown.points_m[:, 0]), np.interp(ends, tw, flown.points_m[:, 1])])
    prefix = np.vstack([ends_xy[:1], flown.points_m[inner], ends_xy[1:]])
    prefix_t = np.concatenate([ends[:1], tw[inner], ends[1:]])
    if math.hypot(*(ends_xy[0] - meas_xy)) > COMMIT_TOLERANCE_M:
        return None
    # the curve's direction now: from its point now to a sample at least a few metres on
    j = min(int(np.searchsorted(tw, t + 0.2, side="left")), len(tw) - 1)
    d = flown.points_m[j] - ends_xy[0] if tw[j] > t + 1e-9 else prefix[-1] - prefix[0]
    if abs(wrap_pi(math.atan2(d[1], d[0]) - meas_yaw)) > COMMIT_HEADING_TOLERANCE_RAD:
        return None
    return prefix, prefix_t, kk


def _plan_kinematic_new(planner, flown, t, meas_xy, meas_yaw, intr_pos, intr_vel, target_xy, target_vel, r_safe,
                        omega=None, searched=None, least_risk=None):
    """A kinematic replan at ``t``: (PlanResult, prefix (n, 2) m or None, the new :class:`_Flown` or None).

    A lattice plan is a chain of primitives; restarting it from the vehicle's cell every second would restart the
    turn in flight each time (a 5.5 s turn never completes, and the path through a gap moves 30 m a second). So
    while the vehicle flies the previous plan (within :data:`COMMIT_TOLERANCE_M` and 30 deg of it), the new plan
    starts where the primitive in flight lands, at its landing time, with the intruders and the target predicted
    to that time; the rest of that primitive is the ``prefix`` of the new reference. The prefix is kept only if it
    stays clear of every predicted intruder disc.

    Otherwise (the first plan, or the vehicle off its plan) the plan starts at the end of a *connector*
    (:func:`~uavcosim.planner.connector.lattice_connectors`): a flyable curve from the measured pose onto a lattice
    state, which is then the prefix; the shortest :data:`CONNECTOR_TRIES` connectors clear of the intruders and the
    forbidden regions are planned from, and the plan that reaches the target first is flown, counting
    :data:`CONNECTOR_REVERSAL_PENALTY_S` per turn reversal over its first :data:`CONNECTOR_SCORE_S` and
    :data:`CONNECTOR_TIGHT_PENALTY_S` for the tighter radius. When none gives a path, the last resort is a
    bank-limited path search from the measured pose (:func:`_search_rescue`; the previous replan's searched path,
    ``searched`` = (points, times, roll bound, settling time, begun for a near pass), is kept while the vehicle is
    on it and it stays clear). Only when that finds nothing does the planner start from the measured state: its
    cell, with the nearer of the two lattice headings around the measured one (the farther one when only that one
    finds a path). With an intruder known, such a plan on a heading more than
    :data:`CELL_PLAN_MAX_HEADING_ERROR_RAD` off the measured one is failed when the least-risk fallback
    (``least_risk``: a call giving :func:`least_risk_path` from the measured state, None when the scenario has no
    such fallback) scores at least :data:`CELL_PLAN_FALLBACK_MIN_SCORE_M`: the fallback then flies instead.
    """
    continuation = _continuation(flown, t, meas_xy, meas_yaw)
    sc = planner.scenario
    conns = None
    planned: dict = {}   # the plans from the continuation and the connectors' landings (the same at either clearance)
    best = None
    # the intruders are checked with the allowance first, at the safety distance only when nothing clears that
    for r_check in ((r_safe + CLEARANCE_ALLOWANCE_M, r_safe) if len(intr_pos) else (r_safe,)):
        if continuation is not None:
            prefix, prefix_t, kk = continuation
            if _clear(prefix, prefix_t, t, intr_pos, intr_vel, omega, r_check, (), 0.0):
                if "continuation" not in planned:
                    planned["continuation"] = _plan_from_landing(
                        planner, flown.landing_times_s[kk], flown.cells[kk], int(flown.headings[kk]), prefix,
                        prefix_t, t, intr_pos, intr_vel, target_xy, target_vel, omega)
                if planned["continuation"] is not None:
                    return planned["continuation"]
        if conns is None:
            lead_m = sc.uav.speed_mps * 2.0 / omega_from_settling_time(DEFAULT_ROLL_SETTLING_S)
            conns = sorted((c for f in CONNECTOR_RADIUS_FACTORS
                            for c in lattice_connectors(meas_xy, meas_yaw, planner.cell_m, f * planner.r_min_m,
                                                        sc.uav.speed_mps, (planner.nx, planner.ny), lead_m=lead_m)),
                           key=lambda c: c.duration_s)
        tried, best, best_key = 0, None, None
        for n, cn in enumerate(conns):
            if tried >= CONNECTOR_TRIES:
                break
            pts, pt = cn.points_m, t + cn.times_s
            if planner.static[cn.cell] or not _clear(pts, pt, t, intr_pos, intr_vel, omega, r_check, sc.forbidden,
                                                     planner.margin_m):
                continue
            tried += 1
            if n not in planned:
                got = _plan_from_landing(planner, t + cn.duration_s, cn.cell, cn.heading, pts, pt, t, intr_pos,
                                         intr_vel, target_xy, target_vel, omega)
                key = None
                if got is not None:
                    rev = _path_reversals(np.vstack([pts, got[0].waypoints_m]), sc.uav.speed_mps, CONNECTOR_SCORE_S)
                    tight = cn.radius_m < CONNECTOR_RADIUS_FACTORS[0] * planner.r_min_m - 1e-6
                    key = (not got[0].reached_target, float(got[0].times_s[-1]) + CONNECTOR_REVERSAL_PENALTY_S * rev
                           + CONNECTOR_TIGHT_PENALTY_S * tight)
                planned[n] = (got, key)
            got, key = planned[n]
            if got is not None and (best_key is None or key < best_key):
                best, best_key = got, key
        if best is not None:
            break
    if best is not None:
        return best
    rescued = _continue_search(planner, searched, t, meas_xy, meas_yaw, intr_pos, intr_vel, omega, r_safe, target_xy,
                               target_vel)
    if rescued is None:
        rescued = _search_rescue(planner, t, meas_xy, meas_yaw, intr_pos, intr_vel, omega, target_xy, r_safe,
                                 target_vel)
    step = math.pi / 4.0
    lo = math.floor(meas_yaw / step) * step
    near_first = (lo, lo + step) if meas_yaw - lo <= 0.5 * step else (lo + step, lo)
    res = None
    for heading in near_first:
        r = planner.plan(t, meas_xy, heading, intr_pos, intr_vel, target_xy, target_vel, intr_turn_rps=omega)
        if res is None or (r.reached_target and not res.reached_target):
            res = r
        if res.reached_target:
            break
    if rescued is not None:
        return _as_searched(res, *rescued), None, None
    if (least_risk is not None and len(intr_pos) and (res.reached_target or res.status is PlanStatus.HORIZON)
            and abs(wrap_pi(heading - meas_yaw)) > CELL_PLAN_MAX_HEADING_ERROR_RAD
            and least_risk()[2] >= CELL_PLAN_FALLBACK_MIN_SCORE_M):
        res = dataclasses.replace(res, reached_target=False, status=PlanStatus.NO_ADMISSIBLE_PATH)
    ok = len(res.waypoints_m) >= 2 and res.landing_times_s is not None
    return res, None, (_flown(res, np.zeros(0), np.zeros((0, 2))) if ok else None)


CELL_PLAN_MAX_HEADING_ERROR_RAD = math.radians(22.5)
"""A plan from the vehicle's cell centre starts on a lattice heading up to 45 deg off the vehicle's (the farther of
the two around it when only that one finds a path), a cell's half diagonal away: the vehicle cannot fly its start.
With an intruder known, one more than this far off gives way to the least-risk fallback when that scores at
least :data:`CELL_PLAN_FALLBACK_MIN_SCORE_M`. In the standard campaign such plans were flown 50-130 m off within
5 s in four of its losses of separation (``docs/kinematic-planner.md``, "Late manoeuvres")."""
CELL_PLAN_FALLBACK_MIN_SCORE_M = -CLEARANCE_ALLOWANCE_M
"""The least-risk fallback replaces an unflyable plan from the cell centre (:data:`CELL_PLAN_MAX_HEADING_ERROR_RAD`)
only when its best manoeuvre is predicted to keep the safety distance less this (m, the clearance allowance):
unconditionally, the fallback flew encounter 1109 to 16.4 m where the plan from the cell kept 62.4 m; at 0 m it
cleared fewer (1153, an NMAC at 20.5 m, stayed one); at -10 m 1153 keeps 77.8 m and 1109 55.7 m."""

SEARCH_HORIZON_S = 60.0
"""How far ahead (s) the last-resort search (:func:`_search_rescue`) checks the predicted intruders."""
SEARCH_TRACK_DT_S = 0.25
"""Spacing (s) of the predicted intruder positions the search checks against."""
SEARCH_RADIUS_FACTORS = (1.05, 1.0)
"""The radii (in minimum turn radii) the last-resort search tries first, in turn: the connectors' tighter one, then
R_min itself (the reference roll limit, no authority left to correct)."""
SEARCH_EMERGENCY_ROLL_FRACTION = 0.5
"""When no path exists at the reference roll limit, the search tries once more on the turn radius of an emergency
roll limit this fraction of the way from ``controller.reference_max_roll_deg`` to ``controller.max_roll_deg``
(27.5° for 25° and 30°), and the reference of that path is bounded by it plus :data:`SEARCH_EMERGENCY_TRACKING_DEG`
(``Plan.max_roll_rad``): the tracking margin is halved rather than the block hit."""
SEARCH_EMERGENCY_TRACKING_DEG = 1.5
"""The emergency path's reference may bank this far (deg) beyond the emergency limit whose radius the path turns on
(29° for 27.5°, never beyond ``controller.max_roll_deg`` less :data:`SEARCH_ESCAPE_ROLL_MARGIN_DEG`), so that it keeps
roll to correct its tracking error with, as the escape does (:data:`SEARCH_ESCAPE_TRACKING_DEG`). Bounded at the
emergency limit itself, the reference ran wide in the turns: an emergency path 5.1 m from a forbidden region was
flown 1.7 m into it (a stress campaign's encounter, three intruders in dense clutter; ``docs/kinematic-planner.md``,
"An emergency path's tracking authority"). With 1° it passed 0.4 m outside, with 1.5° 1.5 m (JSBSim 1.8 m)."""
SEARCH_ESCAPE_ROLL_MARGIN_DEG = 1.0
"""When the emergency limit finds no path either and the vehicle is boxed in (:func:`_boxed_in`), the search tries
an *escape*: roll up to this far below ``controller.max_roll_deg`` (29° for 30°), a faster roll-in
(:data:`SEARCH_ESCAPE_SETTLING_S`) and up to one turn radius outside the planner's grid (checked against every
forbidden region of the scenario, inside the grid or not). The margin keeps the flown roll within the limit (with
a 30° bound the plants overshot it by 0.03° and 0.2°)."""
SEARCH_ESCAPE_TRACKING_DEG = 1.0
"""The escape's path turns no tighter than the radius of this far below its roll bound (28° for 29°): the
reference keeps that much roll to correct the tracking error with (searched at the bound itself, a path that
looped back to a target 190 m away was flown 30 m off, missed the target and lost)."""
SEARCH_ESCAPE_SETTLING_S = 1.0
"""Settling time (s) of the escape path's roll shaping (Eq. 31: omega_n = 5.83 rad/s, a roll-in lead of 10.3 m at
30 m/s instead of 25.7 m), or 1.5 times the roll loop's own settling time (5.83 / ``roll_natural_freq_rps``) when
that is slower, so that the loop can still track it."""
SEARCH_SAFETY_FACTOR = 2.0
"""The last-resort search keeps this many safety distances, plus the MDP's half cell diagonal, from every predicted
intruder position: it is a deterministic shortest path, which hugs whatever disc it is given (at the MDP's own disc
a turning encounter lost separation, 45.6 m), and a conflict it cannot clear that widely is the least-risk
fallback's to fly."""
SEARCH_HEADINGS = (72, 48)
"""Heading bins of the last-resort search (a step of R * 2 pi / 72, 18 m at R = 207 m), and of a coarser one (27 m)
tried when the first runs out of budget (a pocket behind a wall of blocks took more than 200 000 expansions at 72
and 4 at 48; the coarser path hugs its margins more: a corner was cut by 0.3 m with it alone)."""
SEARCH_BINS_PER_STEP = 3.0
"""Position bins per search step (``search_path``'s ``bins_per_step``): coarser than the oracle's 4, which costs a
few metres of the hardest turns and keeps a search within its budget in a cluttered grid."""
SEARCH_BUDGET = 200_000
"""Most poses the last-resort search expands (about 0.1 s; its nodes take at most 24 MB); beyond it the replan goes
on without it."""
SEARCH_MAX_BINS = 4_000_000
"""Most bins of the last-resort search's table (16 MB): a large grid is binned more coarsely to fit."""


def _continue_search(planner, searched, t, meas_xy, meas_yaw, intr_pos, intr_vel, omega, r_safe, target_xy=None,
                     target_vel=None):
    """The rest of the previous searched path (points, times re-based to ``t``), while the vehicle is within
    :data:`COMMIT_TOLERANCE_M` and :data:`COMMIT_HEADING_TOLERANCE_RAD` of it and it stays clear of the intruders
    and the forbidden regions, and, for a moving target (``target_vel``), while it still ends within the capture
    radius of where the target is predicted at its end; else None. (Searched again from a pose that lags it, the
    path would start with a straight roll-in lead each time and could find the turn it is in the middle of
    infeasible.)"""
    if searched is None:
        return None
    pts, _, roll, settle, _ = searched
    if len(pts) < 3:
        return None
    d = np.hypot(pts[:, 0] - meas_xy[0], pts[:, 1] - meas_xy[1])
    j = int(np.argmin(d[:-1]))
    seg = pts[j + 1] - pts[j]
    if d[j] > COMMIT_TOLERANCE_M or abs(wrap_pi(math.atan2(seg[1], seg[0]) - meas_yaw)) > COMMIT_HEADING_TOLERANCE_RAD:
        return None
    rest = np.vstack([meas_xy, pts[j + 1:]])
    times = t + np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(rest, axis=0).T))]) / planner.scenario.uav.speed_mps
    if len(rest) < 2 or not _clear(rest, times, t, intr_pos, intr_vel, omega, r_safe, planner.scenario.forbidden,
                                   planner.margin_m):
        return None
    if target_vel is not None and np.any(np.asarray(target_vel) != 0.0):
        end = np.asarray(target_xy, dtype=float) + (times[-1] - t) * np.asarray(target_vel, dtype=float)
        if math.hypot(*(rest[-1] - end)) > planner.scenario.target.capture_radius_m:
            return None
    return rest, times, roll, settle


BOXED_IN_TURN_RAD = math.pi / 2.0
"""The escape's condition (:func:`_boxed_in`): the turn (rad) that meets a block or the grid's edge either way."""


def _boxed_in(xy, yaw_rad, lead_m, radius_m, rects, bounds, step_m=4.0) -> bool:
    """Whether the vehicle is boxed in: after a straight ``lead_m`` (m), a turn of :data:`BOXED_IN_TURN_RAD` at
    ``radius_m`` to the left, one to the right, and straight flight as long, all meet a rectangle of ``rects``
    ((R, 4) m, already inflated by the margin) or leave ``bounds`` (x_min, y_min, x_max, y_max m).

    The escape (:data:`SEARCH_ESCAPE_ROLL_MARGIN_DEG`) is for that case only: where the vehicle can still turn away,
    a failed search is a failure to reach the target (a sharp capture, an intruder), which the plan from the cell
    or the least-risk fallback handles without flying at the limit (flown at the escape's limit, a path that looped
    back to a target 190 m away was tracked 30 m off, missed the target and left the grid for 90 s)."""
    s = np.arange(0.0, lead_m + radius_m * BOXED_IN_TURN_RAD + step_m, step_m)
    u = np.array([math.cos(yaw_rad), math.sin(yaw_rad)])
    n = np.array([-u[1], u[0]])
    a = np.clip(s - lead_m, 0.0, None) / radius_m
    along = np.minimum(s, lead_m) + radius_m * np.sin(a)
    side = radius_m * (1.0 - np.cos(a))
    x0, y0 = float(xy[0]), float(xy[1])
    for sign in (1.0, -1.0, 0.0):
        px = x0 + (along if sign else s) * u[0] + sign * side * n[0]
        py = y0 + (along if sign else s) * u[1] + sign * side * n[1]
        out = (px < bounds[0]) | (py < bounds[1]) | (px > bounds[2]) | (py > bounds[3])
        for r in rects:
            out |= (px >= r[0]) & (px <= r[2]) & (py >= r[1]) & (py <= r[3])
        if not out.any():
            return False
    return True


MOVING_TARGET_SEARCHES = 2
"""How many times the last-resort search (:func:`_search_rescue`) aims at a moving target: at it now, then at where
it is predicted when the first path arrives, each time into :data:`MOVING_TARGET_CAPTURE_FRACTION` of its capture
radius. Aimed at the target now alone, a searched path for a target moving at 7.3 m/s arrived 44 m from it and the
run timed out (standard campaign encounter 141, as a first version of the flown check had changed its avoidance)."""
MOVING_TARGET_CAPTURE_FRACTION = 0.5
"""A path searched for a moving target ends within this fraction of the capture radius of the point aimed at: it
arrives at the disc's edge, and the target moves on meanwhile (into the capture radius less the tracking allowance,
a path for a target moving across it at 8 m/s ended 27 m from it)."""


def _search_rescue(planner, t, meas_xy, meas_yaw, intr_pos, intr_vel, omega, target_xy, r_safe, target_vel=None):
    """:func:`_search_rescue_at` the target; a moving one (``target_vel``, m/s) is aimed at where it is predicted
    when the path arrives (:data:`MOVING_TARGET_SEARCHES`), and the path that ends nearest the target's predicted
    position is returned."""
    tv = np.zeros(2) if target_vel is None else np.asarray(target_vel, dtype=float)
    target_xy = np.asarray(target_xy, dtype=float)
    if not np.any(tv != 0.0):
        return _search_rescue_at(planner, t, meas_xy, meas_yaw, intr_pos, intr_vel, omega, target_xy, r_safe)
    aim, best, best_miss = target_xy, None, math.inf
    capture = planner.scenario.target.capture_radius_m - TRACKING_ALLOWANCE_M
    for _ in range(MOVING_TARGET_SEARCHES):
        got = _search_rescue_at(planner, t, meas_xy, meas_yaw, intr_pos, intr_vel, omega, aim, r_safe,
                                MOVING_TARGET_CAPTURE_FRACTION * planner.scenario.target.capture_radius_m)
        if got is None:
            break
        pts, times = got[0], got[1]
        arrive = target_xy + (times[-1] - t) * tv
        miss = math.hypot(*(pts[-1] - arrive))
        if miss < best_miss:
            best, best_miss = got, miss
        if miss <= capture:
            break
        aim = arrive
    return best


def _search_rescue_at(planner, t, meas_xy, meas_yaw, intr_pos, intr_vel, omega, target_xy, r_safe, capture_m=None):
    """The last resort when no connector lands on a lattice state with a path: the shortest bank-limited path from
    the measured pose into the target's capture disc (less the tracking allowance), clear of the forbidden regions
    by ``planner.margin_m``, inside the grid, and :data:`SEARCH_SAFETY_FACTOR` times ``r_safe`` plus half a cell
    diagonal from every predicted intruder position (the line and, when the intruder turns, the arc and the
    roll-outs between them) at the time it passes there (:func:`~uavcosim.planner.pose_search.search_path`, on
    :data:`SEARCH_RADIUS_FACTORS`), after the
    connectors' straight roll-in lead, then on an emergency roll limit (:data:`SEARCH_EMERGENCY_ROLL_FRACTION`),
    then as an escape (:data:`SEARCH_ESCAPE_ROLL_MARGIN_DEG`: nearly the aircraft's limit, a faster roll-in, and up
    to a turn radius outside the grid).

    Returns:
        (points (n, 2) m, times (n,) s, the reference's roll bound (rad) or None for the scenario's, the roll
        shaping's settling time (s) or None for the reference's default), or None.
    """
    sc = planner.scenario
    margin = planner.margin_m
    rects = inflate_rects(sc.forbidden, margin)
    ip = np.asarray(intr_pos, dtype=float).reshape(-1, 2)
    w, h = planner.nx * planner.cell_m, planner.ny * planner.cell_m
    capture = (max(sc.target.capture_radius_m - TRACKING_ALLOWANCE_M, 0.5 * sc.target.capture_radius_m)
               if capture_m is None else capture_m)
    u = np.array([math.cos(meas_yaw), math.sin(meas_yaw)])
    c = sc.controller
    # (radius, roll bound, settling time, how far outside the grid) in turn
    tries = [(f * planner.r_min_m, None, None, 0.0) for f in SEARCH_RADIUS_FACTORS]
    if c.max_roll_deg > c.reference_max_roll_deg:
        emergency = math.radians(c.reference_max_roll_deg
                                 + SEARCH_EMERGENCY_ROLL_FRACTION * (c.max_roll_deg - c.reference_max_roll_deg))
        r_em = turn_radius_m(sc.uav.speed_mps, emergency)
        em_bound = max(emergency, min(emergency + math.radians(SEARCH_EMERGENCY_TRACKING_DEG),
                                      math.radians(c.max_roll_deg - SEARCH_ESCAPE_ROLL_MARGIN_DEG)))
        tries.append((r_em, em_bound, None, 0.0))
        escape = math.radians(c.max_roll_deg - SEARCH_ESCAPE_ROLL_MARGIN_DEG)
        if escape > emergency and _boxed_in(meas_xy, meas_yaw, sc.uav.speed_mps * 2.0
                                            / omega_from_settling_time(DEFAULT_ROLL_SETTLING_S),
                                            r_em, rects, (0.0, 0.0, w, h)):
            settle = max(SEARCH_ESCAPE_SETTLING_S, 1.5 * EQ31_CONSTANT / c.roll_natural_freq_rps)
            radius = turn_radius_m(sc.uav.speed_mps, escape - math.radians(SEARCH_ESCAPE_TRACKING_DEG))
            tries.append((radius, escape, settle, radius))
    safety_m = intruder_disc_radius_m(SEARCH_SAFETY_FACTOR * r_safe, planner.cell_m)
    leads: dict = {}
    for radius, bound, settle, outside in tries:
        if settle not in leads:
            lead_m = sc.uav.speed_mps * 2.0 / omega_from_settling_time(DEFAULT_ROLL_SETTLING_S if settle is None
                                                                       else settle)
            lead = np.asarray(meas_xy, dtype=float) + np.linspace(0.0, lead_m, 8)[:, None] * u
            clear = _clear(lead, t + np.linspace(0.0, lead_m, 8) / sc.uav.speed_mps, t, ip, intr_vel, omega, r_safe,
                           sc.forbidden, margin)
            # the search's clock starts at the lead's end
            leads[settle] = (lead, intruder_tracks(ip, intr_vel, omega, lead_m / sc.uav.speed_mps
                                                   + np.arange(0.0, SEARCH_HORIZON_S + 1e-9, SEARCH_TRACK_DT_S))
                             ) if clear else None
        if leads[settle] is None:
            continue
        lead, tracks = leads[settle]
        for headings in SEARCH_HEADINGS:   # a coarser search only where the finer one ran out of budget
            found = search_path(lead[-1], meas_yaw, target_xy, capture, radius, rects,
                                (-outside, -outside, w + outside, h + outside),
                                speed_mps=sc.uav.speed_mps, tracks_m=tracks, track_dt_s=SEARCH_TRACK_DT_S,
                                safety_m=safety_m, headings=headings, bins_per_step=SEARCH_BINS_PER_STEP,
                                max_bins=SEARCH_MAX_BINS, budget=SEARCH_BUDGET)
            if found.found or not found.exhausted:
                break
        if found.found and len(found.points_m) >= 2:
            pts = np.vstack([lead[:-1], found.points_m])
            d = np.hypot(*np.diff(pts, axis=0).T)
            return pts, t + np.concatenate([[0.0], np.cumsum(d)]) / sc.uav.speed_mps, bound, settle
    return None


FALLBACK_WINDOW_S = 30.0
"""The window (s) over which the least-risk fallback scores its candidates, and the way back onto the grid."""


FLOWN_CHECK_S = FALLBACK_WINDOW_S
"""The longest window (s) over which the flown check (:meth:`LatticeReplanner.review`) scores a plan's reference:
the reference's own span when shorter (the loop's 10 s; past its end a reference goes straight on, where the
next replans will have flown the plan's turns)."""
FLOWN_CHECK_DT_S = 0.25
"""Spacing (s) of the reference's points the flown check scores."""
FLOWN_CHECK_MARGIN_M = 5.0
"""The flown check's margin (m): it acts on a reference that scores this much worse than its plan on the plan's own
clock, and the least-risk manoeuvre replaces it only when it scores this much better. (Acting on every reference
that lost separation, it also replaced plans that came as close on their own clock, where the MDP had weighed the
intruder's hypotheses: a turning encounter of the sweeps went from 73.7 to 45.7 m.)"""


FALLBACK_SWITCH_MARGIN_M = 5.0
"""While the least-risk fallback flies, the rest of its path is kept unless a new candidate scores this much (m)
better. Chosen afresh every replan, a manoeuvre that starts with a few seconds of straight flight (a turn that is
best begun later) was put off again at each replan and never flown: encounter 1109 of the standard campaign,
with no turn for 2 s while every choice was "straight for 3 s, then turn"."""


def _fallback_rest(kept, t, meas_xy, world, omega, sc, margin_m):
    """The rest of the least-risk path being flown, ``kept`` = (points, absolute times), from ``t`` on, run on
    straight to :data:`FALLBACK_WINDOW_S` ahead and scored as a new candidate is: (points, times from now, score);
    None when there is none or the vehicle is more than :data:`COMMIT_TOLERANCE_M` from where it has it now."""
    if kept is None:
        return None
    pts, tms = kept
    ahead = np.flatnonzero(tms > t + 1e-9)
    if not ahead.size or tms[0] > t or len(pts) < 2:
        return None
    now = np.array([np.interp(t, tms, pts[:, 0]), np.interp(t, tms, pts[:, 1])])
    if math.hypot(*(now - np.asarray(meas_xy, dtype=float))) > COMMIT_TOLERANCE_M:
        return None
    rest = np.vstack([now, pts[ahead]])
    rest_t = np.concatenate([[0.0], tms[ahead] - t])
    dt = float(np.median(np.diff(tms)))
    if rest_t[-1] < FALLBACK_WINDOW_S - 1e-9:   # on straight along its last direction
        d = pts[-1] - pts[-2]
        d = d / max(float(np.hypot(*d)), 1e-9)
        extra = np.arange(dt, FALLBACK_WINDOW_S - rest_t[-1] + 1e-9, dt)
        rest = np.vstack([rest, rest[-1] + (extra * sc.uav.speed_mps)[:, None] * d[None, :]])
        rest_t = np.concatenate([rest_t, rest_t[-1] + extra])
    score = risk_score(rest, rest_t, world.intruder_pos_m, world.intruder_vel_mps, omega, sc.forbidden,
                       sc.planner.safety_distance_m, margin_m)
    return rest, rest_t, score


def _fallback_beats_recovery(score, meas_xy, meas_yaw, free_centres, world, omega, sc, r_min_m, margin_m) -> bool:
    """Off the grid with no plan: the way back to the nearest free cell centre is flown unless it would lose
    separation (a negative least-risk score) and the least-risk manoeuvre scores better. The way back is scored as
    the vehicle would fly it: turning at the minimum radius onto the bearing of the centre, then on. (It knows no
    intruder: a turning encounter that had left the grid was flown straight back into the intruder, 5 m; scored as
    a straight line from the vehicle, a way back that began with a 180 degree turn toward the intruder looked
    safe.)"""
    back, _ = recovery_waypoints(np.zeros((0, 2)), True, meas_xy, meas_yaw, free_centres)
    v, dt = sc.uav.speed_mps, 0.5
    w_max = v / r_min_m * dt
    xy, yaw = np.array(meas_xy, dtype=float), float(meas_yaw)
    tms = np.arange(0.0, FALLBACK_WINDOW_S + 1e-9, dt)
    pts = np.empty((len(tms), 2))
    for k in range(len(tms)):
        pts[k] = xy
        d = back[1] - xy
        if math.hypot(*d) > 1e-6:
            yaw += min(max(wrap_pi(math.atan2(d[1], d[0]) - yaw), -w_max), w_max)
        xy = xy + v * dt * np.array([math.cos(yaw), math.sin(yaw)])
    r = risk_score(pts, tms, world.intruder_pos_m, world.intruder_vel_mps, omega, sc.forbidden,
                   sc.planner.safety_distance_m, margin_m)
    return r < 0.0 and score > r


class LatticeReplanner:
    """The kinematic time-space MDP (:class:`~uavcosim.planner.api.Planner` with ``planner.model = "kinematic"``)
    as a closed-loop planner model. It keeps the plan being flown between calls.

    Args:
        sc: the scenario.
        core: the MDP planner to use (built from ``sc`` when None).
    """

    predicts_turns = True
    """It predicts turning intruders along their arcs: the loop replans when a turn is first detected."""

    def __init__(self, sc: Scenario, *, core: Planner | None = None):
        self.scenario = sc
        self.core = core if core is not None else Planner(sc)
        self._free_centres = free_cell_centres(self.core, sc)
        self._flown: _Flown | None = None   # the plan being flown (its primitive in flight is kept)
        # the last-resort path being flown: (points, times, roll bound, settling time, begun for a near pass)
        self._searched: tuple | None = None
        self._fallback: tuple | None = None   # the least-risk path being flown: (points, absolute times)
        self._least_risk_now: tuple = (math.nan, None)   # (t, the cached least-risk call of the last plan)

    def plan(self, sensed: Sensed, world: WorldView) -> Plan:
        """Continue the plan in flight, or connect onto the lattice; the least-risk path when nothing is free."""
        sc, core = self.scenario, self.core
        r_safe = sc.planner.safety_distance_m
        omega = world.intruder_turn_rps
        meas_xy, meas_yaw = sensed.xy_m, sensed.yaw_rad
        # the least-risk manoeuvre from the measured state, computed at most once a replan (the cell-plan rule and
        # the fallback both ask for it)
        # (kept in self._least_risk_now: it must not hold self, or every planner would sit in a reference cycle)
        fallback_path = functools.cache(lambda: _least_risk_from(core, meas_xy, meas_yaw, sensed.roll_rad,
                                                                 sensed.roll_rate_rps, world))
        with_least_risk = sc.planner.fallback is Fallback.LEAST_RISK
        self._least_risk_now = (sensed.t_s, fallback_path)   # the flown check (review) asks for the same
        result, prefix, new_flown = _plan_kinematic(core, self._flown, sensed.t_s, meas_xy, meas_yaw,
                                                    world.intruder_pos_m, world.intruder_vel_mps, world.target_xy_m,
                                                    world.target_vel_mps, r_safe, omega, self._searched,
                                                    fallback_path if with_least_risk else None)
        searched = bool(result.settings.get("searched"))
        self._searched = ((result.waypoints_m, result.times_s, result.settings["searched_max_roll_rad"],
                           result.settings["searched_roll_settling_s"], result.settings["searched_near_pass"])
                          if searched else None)
        failed = not (result.reached_target or result.status is PlanStatus.HORIZON)
        off_grid = result.status is PlanStatus.OFF_GRID
        least_risk = False
        if not failed:
            self._flown = new_flown
            self._fallback = None
        elif with_least_risk:
            fb, score = self._least_risk(sensed.t_s, meas_xy, world, fallback_path())
            result = dataclasses.replace(result, waypoints_m=fb)
            self._flown = None
            least_risk = not off_grid or _fallback_beats_recovery(score, meas_xy, meas_yaw, self._free_centres,
                                                                  world, omega, sc, core.r_min_m, core.margin_m)
        wp, hold = recovery_waypoints(np.asarray(result.waypoints_m, dtype=float), off_grid and not least_risk,
                                      meas_xy, meas_yaw, self._free_centres)
        if prefix is not None and len(prefix):
            wp = np.vstack([prefix, wp])
        timed = self._flown is not None and not failed
        return Plan(t_s=sensed.t_s, waypoints_m=wp, status=result.status, failed=failed, hold=hold, fallback=failed,
                    curvature_feedforward=not failed or least_risk, times_s=None,
                    timed_points_m=self._flown.points_m if timed else None,
                    timed_times_s=self._flown.times_s if timed else None, searched=searched,
                    max_roll_rad=result.settings.get("searched_max_roll_rad"),
                    roll_settling_s=result.settings.get("searched_roll_settling_s"), result=result)

    def _least_risk(self, t_s, meas_xy, world: WorldView, candidate):
        """The least-risk path to fly now: the rest of the one being flown while it scores within
        :data:`FALLBACK_SWITCH_MARGIN_M` of ``candidate`` (points, times from now, score: :func:`least_risk_path`),
        else the candidate; kept as the path being flown. Returns (points (n, 2) m, score m)."""
        sc = self.scenario
        fb, fb_t, score = candidate
        kept = _fallback_rest(self._fallback, t_s, meas_xy, world, world.intruder_turn_rps, sc, self.core.margin_m)
        if kept is not None and kept[2] >= score - FALLBACK_SWITCH_MARGIN_M:
            fb, fb_t, score = kept
        self._fallback = (fb, t_s + fb_t)
        return fb, score

    def review(self, plan: Plan, reference, start, world: WorldView, build: ReferenceBuilder):
        """The flown check (``planner.fallback = "least-risk"``): a plan is flown from the aircraft's own state, and
        its reference (built from that state: position, heading, roll and roll rate) is where the aircraft will be.
        A plan from the vehicle's cell starts up to half a cell diagonal and 45 deg from it, a continuation up to
        :data:`COMMIT_TOLERANCE_M` and :data:`COMMIT_HEADING_TOLERANCE_RAD`, and the reference may not converge onto
        the plan in time: after an intruder's late course change a plan from the cell passed the intruder 106 m off
        on its own clock where the aircraft, flying it, would have come within 15 m.

        When the reference comes within the safety distance of a predicted intruder (its line, arc or roll-outs)
        over its span (at most :data:`FLOWN_CHECK_S`), scored by :func:`~uavcosim.planner.fallback.risk_score`, and
        scores at least :data:`FLOWN_CHECK_MARGIN_M` worse than the plan itself on its own clock (the loss comes from
        flying it from where the aircraft is; a plan that comes as close on its own clock is the MDP's choice among
        the hypotheses, which the myopic fallback does not improve on), the least-risk manoeuvre from the same state
        is flown instead when it scores that margin better over its own, longer, window and comes no nearer than
        the reference to any one hypothesis (:meth:`_dominates`), as when no path was found (``Plan.failed`` and
        ``Plan.fallback``). ``docs/kinematic-planner.md``, "The flown check".

        Returns:
            (plan, reference) to fly.
        """
        sc = self.scenario
        if (plan.failed or sc.planner.fallback is not Fallback.LEAST_RISK or not len(world.intruder_pos_m)
                or len(plan.waypoints_m) < 2):
            return plan, reference
        flown = self._flown_score(reference, plan.t_s, world, with_rects=False)
        if flown >= 0.0 or flown >= self._own_score(plan, reference, world) - FLOWN_CHECK_MARGIN_M:
            return plan, reference
        score = self._flown_score(reference, plan.t_s, world)
        t_now, fallback_path = self._least_risk_now
        xy0 = np.array([start.x_m, start.y_m])
        # the same call as the plan's own when reviewing the plan this planner just made
        candidate = (fallback_path() if t_now == plan.t_s else
                     _least_risk_from(self.core, xy0, start.yaw_rad, start.roll_rad, start.roll_rate_rps, world))
        if candidate[2] < score + FLOWN_CHECK_MARGIN_M or not self._dominates(candidate, reference, plan.t_s, world):
            return plan, reference
        fb, _ = self._least_risk(plan.t_s, xy0, world, candidate)
        self._flown = None
        self._searched = None
        plan = dataclasses.replace(plan, waypoints_m=fb, failed=True, fallback=True, curvature_feedforward=True,
                                   timed_points_m=None, timed_times_s=None, searched=False, max_roll_rad=None,
                                   roll_settling_s=None, hold=False)
        return plan, build(fb, plan.t_s, start, curvature_feedforward=True)

    def _dominates(self, candidate, reference, t_s: float, world: WorldView) -> bool:
        """Whether the least-risk ``candidate`` (points, times from now, score) comes no nearer than ``reference``
        to any intruder hypothesis inside the safety distance over the reference's span: per hypothesis, the least
        separation less the safety distance, capped at 0, is no lower. (A worst case over several hypotheses is
        not a prediction: a candidate that scored 12 m better than the reference against its nearest hypothesis
        came nearer to another one, which the intruder flew, and a turning encounter went from 74.4 to 45.8 m.)"""
        pts, tms, _ = candidate
        ts = tms[tms <= min(FLOWN_CHECK_S, reference.t_end_s - t_s) + 1e-9]
        tracks = intruder_tracks(world.intruder_pos_m, world.intruder_vel_mps, world.intruder_turn_rps, ts)
        gaps = []
        for xy in (reference.flown_xy_many(t_s + ts), pts[:len(ts)]):
            sep = np.hypot(tracks[..., 0] - xy[:, None, 0], tracks[..., 1] - xy[:, None, 1]).min(axis=0)
            gaps.append(np.minimum(sep - self.scenario.planner.safety_distance_m, 0.0))
        return bool(np.all(gaps[1] >= gaps[0]))

    def _own_score(self, plan: Plan, reference, world: WorldView) -> float:
        """The intruder part of :func:`~uavcosim.planner.fallback.risk_score` of ``plan`` on its own clock (its timed
        curve, or a searched path's times) over its reference's span (m); inf when it has no clock."""
        if plan.timed_points_m is not None:
            pts, tms = plan.timed_points_m, plan.timed_times_s
        elif plan.searched and plan.result is not None and plan.result.times_s is not None:
            pts, tms = np.asarray(plan.result.waypoints_m, dtype=float), np.asarray(plan.result.times_s, dtype=float)
        else:
            return math.inf
        ts = _check_times(reference, plan.t_s)
        if ts is None or len(pts) < 2:
            return math.inf
        xy = np.column_stack([np.interp(plan.t_s + ts, tms, pts[:, 0]), np.interp(plan.t_s + ts, tms, pts[:, 1])])
        return risk_score(xy, ts, world.intruder_pos_m, world.intruder_vel_mps, world.intruder_turn_rps, (),
                          self.scenario.planner.safety_distance_m, 0.0)

    def _flown_score(self, reference, t_s: float, world: WorldView, with_rects: bool = True) -> float:
        """:func:`~uavcosim.planner.fallback.risk_score` of where the aircraft flies on ``reference`` from ``t_s``
        over its span (at most :data:`FLOWN_CHECK_S`), against the intruders alone or with the forbidden regions
        (m; inf for a reference with no span left)."""
        sc = self.scenario
        ts = _check_times(reference, t_s)
        if ts is None:
            return math.inf
        xy = reference.flown_xy_many(t_s + ts)
        return risk_score(xy, ts, world.intruder_pos_m, world.intruder_vel_mps, world.intruder_turn_rps,
                          sc.forbidden if with_rects else (), sc.planner.safety_distance_m,
                          self.core.margin_m if with_rects else 0.0)


def _least_risk_from(core: Planner, xy_m, yaw_rad: float, roll_rad: float, roll_rate_rps: float, world: WorldView):
    """:func:`least_risk_path` from this state in ``world`` for ``core``'s scenario, over :data:`FALLBACK_WINDOW_S`."""
    sc = core.scenario
    return least_risk_path(core.prims, xy_m, yaw_rad, world.intruder_pos_m, world.intruder_vel_mps,
                           world.intruder_turn_rps, sc.forbidden, sc.planner.safety_distance_m, core.margin_m,
                           window_s=FALLBACK_WINDOW_S, roll_rad=roll_rad, roll_rate_rps=roll_rate_rps)


def _check_times(reference, t_s: float) -> np.ndarray | None:
    """The times (s from ``t_s``, every :data:`FLOWN_CHECK_DT_S`) at which the flown check scores: the reference's
    span, at most :data:`FLOWN_CHECK_S`; None when none is left."""
    span_s = min(FLOWN_CHECK_S, reference.t_end_s - t_s)
    return np.arange(0.0, span_s + 1e-9, FLOWN_CHECK_DT_S) if span_s > 0.0 else None


def make(sc: Scenario) -> LatticeReplanner:
    """The registry's factory for ``"kinematic"``."""
    return LatticeReplanner(sc)
