"""The closed loop: sense, replan when due, control, step the plant, log (Sec. 5 of the paper).

Only this module wires planner, reference, controller and plant together (``docs/architecture.md``). Each control
tick (``controller.rate_hz``):

1. sense: the plant's true state plus band-limited noise on roll, yaw and position (Sec. 5.1);
2. predict conflicts with every intruder from its current state (Eq. 7-10, checked at 10 Hz); replan every
   ``planner.replan_period_s`` and at once when a new conflict appears; a plan becomes a flatness
   reference (Sec. 3.4) that starts from the vehicle's current state, checked 10 s ahead against the
   forbidden rectangles and repaired when it would cut one (:func:`_repair`);
3. the PBC (Eq. 42) turns the reference into aileron and rudder, saturated to Eq. 6; the longitudinal
   holds give elevator and throttle;
4. the plant advances one control period.

The run ends on capture (``target.capture_radius_m``), timeout (``duration_s``) or divergence; the outputs
are complete in every case. Nothing here branches on which plant it flies.

When a replan finds no path, its deepest admissible partial path is flown if it has one, else the previous
reference is kept (it was planned around what was known); when the vehicle is outside
the planner's grid (a turn radius near an edge can carry it out), the reference heads for the nearest cell free
of forbidden regions, and the planner takes over again from there.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavcosim.airframe import G_MPS2
from uavcosim.angles import wrap_pi
from uavcosim.control.holds import HoldGains, LongitudinalHolds
from uavcosim.control.noise import SensorNoise
from uavcosim.control.pbc import Measurement, PBCController
from uavcosim.io.results import Outcome, SimResult, Summary
from uavcosim.mavlink.shim import Setpoint
from uavcosim.planner.api import Planner, PlanStatus
from uavcosim.planner.connector import lattice_connectors
from uavcosim.planner.fallback import least_risk_path
from uavcosim.planner.flatness import (DEFAULT_ROLL_SETTLING_S, FOLLOW_MIN_CHORD_M, ReferenceStart, build_reference,
                                      omega_from_settling_time, thin_polyline)
from uavcosim.planner.intruders import IntruderTracker, predict_tracks
from uavcosim.planner.occupancy import ARC_MAX_TURN_RAD
from uavcosim.planner.predict import predict_conflicts
from uavcosim.plants.base import Command, InitialCondition, Limits, Plant, PlantDiverged
from uavcosim.scenario import Fallback, Scenario
from uavcosim.world import World, intruder_state, rect_clearance

__all__ = ["PlantKind", "make_plant", "simulate", "limits_of", "plan_origin"]

ROLL_REVERSAL_DEADBAND_DEG = 2.0
"""A roll-reference reversal counts only between signs beyond this magnitude (deg): noise around 0 is not one."""
REFERENCE_HORIZON_S = 10.0
"""Length (s) of each reference built while replanning."""
CONFLICT_CHECK_HZ = 10.0
"""Rate (Hz) of the closest-approach check that triggers an immediate replan on a new conflict."""
_MAX_ELEVATOR_RAD = math.radians(25.0)  # elevator range used to normalise the MAVLink pitch channel


class PlantKind(enum.Enum):
    JSBSIM = "jsbsim"
    SIMPLIFIED = "simplified"


def limits_of(sc: Scenario) -> Limits:
    """Deflection limits of Eq. 6 from the scenario (rad)."""
    return Limits(math.radians(sc.controller.max_aileron_deg), math.radians(sc.controller.max_rudder_deg))


def make_plant(kind: PlantKind | str, sc: Scenario, flightgear: str | None = None) -> Plant:
    """Build (not yet reset) the plant of ``kind`` for ``sc``; use it as a context manager."""
    kind = PlantKind(kind)
    if kind is PlantKind.SIMPLIFIED:
        from uavcosim.plants.simplified import SimplifiedPlant

        if flightgear:
            raise ValueError("--flightgear needs the JSBSim plant")
        return SimplifiedPlant(rate_hz=sc.plant.rate_hz, limits=limits_of(sc))
    from uavcosim.plants.jsbsim import JSBSimPlant

    return JSBSimPlant(aircraft=sc.uav.aircraft, rate_hz=sc.plant.rate_hz, origin_lat_deg=sc.plant.origin_lat_deg,
                       origin_lon_deg=sc.plant.origin_lon_deg, limits=limits_of(sc), flightgear=flightgear)


START_CELL_HYSTERESIS = 0.6
"""A replan starts from a cell of the current plan while the vehicle is within this many cell sizes (Chebyshev)
of its centre, i.e. up to a tenth of a cell (3 m of 30: three standard deviations of the default position noise)
past its edge."""


def plan_origin(meas_xy: np.ndarray, current_path_m: np.ndarray | None, cell_m: float) -> np.ndarray:
    """Where a replan starts from: the measured position, or the centre of the current plan's cell nearest to it
    while the vehicle is within :data:`START_CELL_HYSTERESIS` of that centre.

    Without it, a vehicle flying along a cell boundary (Case 3 flies y = 750 m, a boundary of 30 m cells) flips
    between the two cells from one replan to the next under 1 m of position noise, and each flip may choose a
    different way around the next obstacle: the roll reference reverses for nothing. The hysteresis keeps the
    plan's cell while the vehicle is near it; once the vehicle has really left it, the containing cell is used.
    """
    if current_path_m is None or len(current_path_m) == 0:
        return meas_xy
    d = np.max(np.abs(np.asarray(current_path_m, dtype=float) - meas_xy), axis=1)
    k = len(d) - 1 - int(np.argmin(d[::-1]))   # on a tie (on a cell edge) the cell ahead
    if d[k] <= START_CELL_HYSTERESIS * cell_m:
        return np.asarray(current_path_m[k], dtype=float).copy()
    return meas_xy


class _Progress:
    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled, self.last = total, enabled, -1

    def update(self, k: int) -> None:
        if not self.enabled:
            return
        pct = int(100 * k / max(1, self.total))
        if pct != self.last:
            self.last = pct
            bar = "#" * (pct // 4)
            print(f"\r[{bar:<25}] {pct:3d}%", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled:
            print(file=sys.stderr)


REPAIR_ATTEMPTS = 3
"""Replans tried when the reference of a plan would cut into a forbidden rectangle."""
REPAIR_CHECK_S = 10.0
"""How far ahead (s) a new reference is checked against the forbidden rectangles."""
REPAIR_CLEARANCE_M = 5.0
"""Clearance (m) the reference must keep from every rectangle (the tracking allowance of the planner margin)."""


def _violation(reference, t_s: float, sc: Scenario) -> np.ndarray | None:
    """The first point of ``reference`` within :data:`REPAIR_CHECK_S` that comes closer than
    :data:`REPAIR_CLEARANCE_M` to a forbidden rectangle, or None."""
    xy = reference.xy_many(t_s + np.arange(0.0, REPAIR_CHECK_S, 0.25))
    bad = np.flatnonzero(rect_clearance(sc.forbidden, xy) < REPAIR_CLEARANCE_M)
    return xy[bad[0]] if bad.size else None


def _repair(reference, wp, t_s, start, sc, planner, origin, yaw, intr_pos, intr_vel, target_xy, target_vel,
            ref_roll_max, ref_horizon_s):
    """Plan-check-repair: the grid path may turn faster than the aircraft can, and its smoothed reference then
    cuts into a rectangle. While it does, the path cells next to where it leaves the path (the turn it cannot
    fly) are avoided and the planner asked again, up to :data:`REPAIR_ATTEMPTS` times; the first reference that
    keeps clear is flown, else the original (the next replan tries again)."""
    hit = _violation(reference, t_s, sc)
    if hit is None:
        return reference, wp
    avoid = np.zeros(sc.grid.size, dtype=bool)
    cur = wp
    for _ in range(REPAIR_ATTEMPTS):
        m = int(np.argmin(np.hypot(*(cur - hit).T)))
        for w in cur[max(1, m - 1): m + 2]:   # never the start cell
            i, j = (w // sc.grid.cell_m).astype(int)
            avoid[i, j] = True
        alt = planner.plan(t_s, origin, yaw, intr_pos, intr_vel, target_xy, target_vel, avoid=avoid)
        if not alt.reached_target or len(alt.waypoints_m) < 2:
            break
        cur = np.asarray(alt.waypoints_m, dtype=float)
        ref2 = build_reference(cur, t_s, start, sc.uav.speed_mps, ref_roll_max, horizon_s=ref_horizon_s)
        hit = _violation(ref2, t_s, sc)
        if hit is None:
            return ref2, cur
    return reference, wp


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
    """The path keeps the safety distance from every intruder hypothesis (line, and arc when turning) and the
    margin from every forbidden rectangle."""
    dt = times - t
    preds = [intr_pos[None, :, :] + dt[:, None, None] * intr_vel[None, :, :]]
    if omega is not None and np.any(omega != 0.0):
        preds.append(predict_tracks(intr_pos, intr_vel, omega, dt, max_turn_rad=ARC_MAX_TURN_RAD))
    for pr in preds:
        d = np.hypot(pr[..., 0] - points[:, None, 0], pr[..., 1] - points[:, None, 1])
        if len(intr_pos) and np.min(d) <= r_safe:
            return False
    return not rects or bool(np.min(rect_clearance(rects, points)) >= margin_m)


def _keep_side(flown, res, prefix, t, intr_pos, intr_vel, omega, r_safe, rects, margin_m):
    """planner.keep_side: (PlanResult, prefix, flown) to fly, the plan being flown kept when the new one would pass
    an intruder on the other side and is not :data:`KEEP_SIDE_MARGIN_S` faster, while the old one stays clear."""
    if flown is None or not flown.reached or not len(intr_pos):
        return None
    keep = flown.times_s >= t - 1e-9
    old_pts, old_t = flown.points_m[keep], flown.times_s[keep]
    if len(old_pts) < 2:
        return None
    new_pts = res.waypoints_m if prefix is None else np.vstack([prefix, res.waypoints_m])
    new_t = res.times_s if prefix is None else np.concatenate([np.linspace(t, res.t_s, len(prefix)), res.times_s])
    s_old = _passing_sides(old_pts, old_t, t, intr_pos, intr_vel, r_safe)
    s_new = _passing_sides(new_pts, new_t, t, intr_pos, intr_vel, r_safe)
    if not np.any(s_old * s_new < 0):
        return None
    if res.reached_target and new_t[-1] < old_t[-1] - KEEP_SIDE_MARGIN_S:
        return None
    if not _clear(old_pts, old_t, t, intr_pos, intr_vel, omega, r_safe, rects, margin_m):
        return None
    kept = dataclasses.replace(res, waypoints_m=old_pts, times_s=old_t)
    return kept, None, flown


def _plan_kinematic(planner, flown, t, meas_xy, meas_yaw, intr_pos, intr_vel, target_xy, target_vel, r_safe,
                    omega=None):
    """:func:`_plan_kinematic_new`, then ``planner.keep_side`` (:func:`_keep_side`) when the new plan reaches."""
    res, prefix, new_flown = _plan_kinematic_new(planner, flown, t, meas_xy, meas_yaw, intr_pos, intr_vel,
                                                 target_xy, target_vel, r_safe, omega)
    sc = planner.scenario
    if sc.planner.keep_side and (res.reached_target or res.status is PlanStatus.HORIZON):
        kept = _keep_side(flown, res, prefix, t, intr_pos, intr_vel, omega, r_safe, sc.forbidden, planner.margin_m)
        if kept is not None:
            return kept
    return res, prefix, new_flown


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
        ang = omega * lead
        c, s_ = np.cos(ang), np.sin(ang)
        iv = np.column_stack([c * intr_vel[:, 0] - s_ * intr_vel[:, 1], s_ * intr_vel[:, 0] + c * intr_vel[:, 1]])
    else:
        ip, iv = intr_pos + lead * intr_vel, intr_vel
    res = planner.plan(float(t_land), start_xy, heading * math.pi / 4.0, ip, iv, target_xy + lead * target_vel,
                       target_vel, intr_turn_rps=omega)
    if res.reached_target or res.status is PlanStatus.HORIZON:
        return res, prefix, _flown(res, prefix_t[:-1], prefix[:-1])
    return None


def _plan_kinematic_new(planner, flown, t, meas_xy, meas_yaw, intr_pos, intr_vel, target_xy, target_vel, r_safe,
                        omega=None):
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
    :data:`CONNECTOR_TIGHT_PENALTY_S` for the tighter radius. When none gives a path, the planner starts from the measured state: its cell, with
    the nearer of the two lattice headings around the measured one (the farther one when only that one finds a
    path).
    """
    if flown is not None and len(flown.landing_times_s) >= 1:
        lt = flown.landing_times_s
        ahead = np.flatnonzero(lt > t + 1e-9)
        tw = flown.times_s
        if ahead.size and tw[0] <= t:
            kk = int(ahead[0])
            # the curve from now to the landing: its point now, the samples between, the landing
            inner = (tw > t + 1e-9) & (tw < lt[kk] - 1e-9)
            ends = np.array([t, lt[kk]])
            ends_xy = np.column_stack([np.interp(ends, tw, flown.points_m[:, 0]),
                                       np.interp(ends, tw, flown.points_m[:, 1])])
            prefix = np.vstack([ends_xy[:1], flown.points_m[inner], ends_xy[1:]])
            prefix_t = np.concatenate([ends[:1], tw[inner], ends[1:]])
            near = math.hypot(*(ends_xy[0] - meas_xy)) <= COMMIT_TOLERANCE_M
            if near:
                # the curve's direction now: from its point now to a sample at least a few metres on
                j = min(int(np.searchsorted(tw, t + 0.2, side="left")), len(tw) - 1)
                d = flown.points_m[j] - ends_xy[0] if tw[j] > t + 1e-9 else prefix[-1] - prefix[0]
                near = abs(wrap_pi(math.atan2(d[1], d[0]) - meas_yaw)) <= COMMIT_HEADING_TOLERANCE_RAD
            if near and _clear(prefix, prefix_t, t, intr_pos, intr_vel, omega, r_safe, (), 0.0):
                got = _plan_from_landing(planner, lt[kk], flown.cells[kk], int(flown.headings[kk]), prefix, prefix_t,
                                         t, intr_pos, intr_vel, target_xy, target_vel, omega)
                if got is not None:
                    return got
    sc = planner.scenario
    lead_m = sc.uav.speed_mps * 2.0 / omega_from_settling_time(DEFAULT_ROLL_SETTLING_S)
    conns = sorted((c for f in CONNECTOR_RADIUS_FACTORS
                    for c in lattice_connectors(meas_xy, meas_yaw, planner.cell_m, f * planner.r_min_m,
                                                sc.uav.speed_mps, (planner.nx, planner.ny), lead_m=lead_m)),
                   key=lambda c: c.duration_s)
    tried, best, best_key = 0, None, None
    for cn in conns:
        if tried >= CONNECTOR_TRIES:
            break
        pts, pt = cn.points_m, t + cn.times_s
        if planner.static[cn.cell] or not _clear(pts, pt, t, intr_pos, intr_vel, omega, r_safe, sc.forbidden,
                                                 planner.margin_m):
            continue
        tried += 1
        got = _plan_from_landing(planner, t + cn.duration_s, cn.cell, cn.heading, pts, pt, t, intr_pos, intr_vel,
                                 target_xy, target_vel, omega)
        if got is not None:
            rev = _path_reversals(np.vstack([pts, got[0].waypoints_m]), sc.uav.speed_mps, CONNECTOR_SCORE_S)
            tight = cn.radius_m < CONNECTOR_RADIUS_FACTORS[0] * planner.r_min_m - 1e-6
            key = (not got[0].reached_target, float(got[0].times_s[-1]) + CONNECTOR_REVERSAL_PENALTY_S * rev
                   + CONNECTOR_TIGHT_PENALTY_S * tight)
            if best_key is None or key < best_key:
                best, best_key = got, key
    if best is not None:
        return best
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
    ok = len(res.waypoints_m) >= 2 and res.landing_times_s is not None
    return res, None, (_flown(res, np.zeros(0), np.zeros((0, 2))) if ok else None)


def simulate(sc: Scenario, plant: PlantKind | str = PlantKind.JSBSIM, *, flightgear: str | None = None,
             progress: bool | None = None, plant_factory: Callable[[Scenario], Plant] | None = None,
             replan: bool = True, mavlink: Any | None = None, realtime: bool = False) -> SimResult:
    """Fly ``sc`` in closed loop on ``plant``; returns a :class:`SimResult` (outputs complete on every path).

    ``replan=False`` plans once at t = 0 from the scenario's nominal start (not the plant's reported state) and
    tracks that one reference to the end: the plant comparison uses it so that both plants fly the same
    reference. ``mavlink``: a :class:`~uavcosim.mavlink.MavlinkShim` that
    receives every tick's commands (the optional stream to SITL or hardware). ``realtime`` paces the loop to the
    wall clock (a live FlightGear view, SITL): it sleeps so that simulated time never runs ahead of real time.
    """
    kind = PlantKind(plant)
    rng = np.random.default_rng(sc.seed)
    world = World(sc)
    dt = 1.0 / sc.controller.rate_hz
    n_ticks = int(round(sc.duration_s * sc.controller.rate_hz))
    replan_every = int(round(sc.planner.replan_period_s * sc.controller.rate_hz))
    ref_roll_max = math.radians(sc.controller.reference_max_roll_deg)
    r_safe = sc.planner.safety_distance_m
    n_intr = len(sc.intruders)
    check_every = max(1, int(round(sc.controller.rate_hz / CONFLICT_CHECK_HZ)))
    # a replanning loop uses each reference for one replan period; build it long enough to outlast a few
    # failed replans, not the whole path
    ref_horizon_s = max(REFERENCE_HORIZON_S, 10.0 * sc.planner.replan_period_s) if replan else None
    # ground truth of the moving parts at every tick, computed once (vectorised)
    t_grid = np.arange(n_ticks + 1) * dt
    if n_intr:
        tracks = [intruder_state(it, t_grid) for it in sc.intruders]
        intr_pos_all = np.stack([tr[0] for tr in tracks], axis=1)   # (ticks, K, 2)
        intr_vel_all = np.stack([tr[1] for tr in tracks], axis=1)
    else:
        intr_pos_all = intr_vel_all = np.zeros((n_ticks + 1, 0, 2))
    target_all = world.target_at(t_grid)

    planner = Planner(sc)   # loads (or compiles) the planner's numba kernels
    build_reference(np.array([[0.0, 0.0], [100.0, 0.0]]), 0.0, ReferenceStart(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                    sc.uav.speed_mps, ref_roll_max, horizon_s=1.0)  # and the reference's, outside the timing
    free_ij = np.argwhere(~planner.static)   # cells free of (inflated) forbidden regions: where to re-enter the grid
    free_centres = (free_ij + 0.5) * sc.grid.cell_m if len(free_ij) else np.asarray([sc.target.position_m])
    lim = limits_of(sc)
    controller = PBCController(sc.controller, lim)
    noise = SensorNoise(sc.noise, rng)

    # per tick: the true state, then (when a command was computed) the reference and the commands
    state_rows: list[tuple[float, ...]] = []
    cmd_rows: list[tuple[float, ...]] = []
    flag_rows: list[tuple[bool, bool]] = []   # per commanded tick: an intruder in conflict (Eq. 10), on fallback
    plans: list[dict] = []
    replan_ms: list[float] = []
    wall = {"setup": 0.0, "planner": 0.0, "reference": 0.0, "controller": 0.0, "plant": 0.0}
    outcome, reason, t_reached = Outcome.TIMEOUT, f"target not reached within {sc.duration_s:g} s", None
    failures = 0
    bar = _Progress(n_ticks, sys.stderr.isatty() if progress is None else progress)

    t_wall0 = time.perf_counter()
    factory = plant_factory or (lambda s: make_plant(kind, s, flightgear))
    with factory(sc) as p:
        ic = InitialCondition(sc.uav.position_m[0], sc.uav.position_m[1], sc.uav.heading_rad, sc.uav.speed_mps,
                              sc.uav.altitude_m)
        state = p.reset(ic)
        gains = HoldGains.for_airframe(p.airframe, sc.uav.speed_mps) if p.airframe is not None else None
        holds = LongitudinalHolds(sc.uav.altitude_m, sc.uav.speed_mps, p.trim_command, dt, gains=gains)
        reference = None
        flown = None   # the kinematic plan being flown (its primitive in flight is kept: _plan_kinematic)
        on_fallback = False   # the reference flown is the least-risk fallback (or a held one): no free path
        tracker = (IntruderTracker(n_intr) if planner.kinematic and sc.planner.turning_intruders and n_intr
                   else None)
        in_conflict = np.zeros(n_intr, dtype=bool)
        k_last = 0
        target_x, target_y = target_all[:, 0].tolist(), target_all[:, 1].tolist()
        capture_m = sc.target.capture_radius_m
        t_loop0 = time.perf_counter()
        wall["setup"] = t_loop0 - t_wall0  # building the plant, initial conditions, trim
        for k in range(n_ticks + 1):
            t = k * dt
            k_last = k
            state_rows.append((state.x_m, state.y_m, state.altitude_m, state.speed_mps, state.roll_rad,
                               state.yaw_rad))
            if math.hypot(state.x_m - target_x[k], state.y_m - target_y[k]) <= capture_m:
                outcome, reason, t_reached = Outcome.REACHED, "", t
                break
            if k == n_ticks:
                break
            # -- sense
            d_roll, d_yaw, d_x, d_y = noise.sample(t)
            meas_x, meas_y = state.x_m + d_x, state.y_m + d_y
            meas_yaw = wrap_pi(state.yaw_rad + d_yaw)
            meas_roll = state.roll_rad + d_roll
            # -- predict and replan
            t0 = time.perf_counter()
            new_conflict = False
            if n_intr and k % check_every == 0:
                intr_pos, intr_vel = intr_pos_all[k], intr_vel_all[k]
                if tracker is not None:
                    tracker.observe(t, intr_pos, intr_vel)
                pred = predict_conflicts(np.array([meas_x, meas_y]), state.velocity_mps, intr_pos, intr_vel, r_safe,
                                         sc.planner.lookahead_s)
                new_conflict = bool(np.any(pred.conflict & ~in_conflict))
                in_conflict = pred.conflict
            if reference is None or (replan and (k % replan_every == 0 or new_conflict)):
                if not replan:  # the single plan is the scenario's: the same for every plant
                    (meas_x, meas_y), meas_yaw, meas_roll = sc.uav.position_m, sc.uav.heading_rad, 0.0
                meas_xy = np.array([meas_x, meas_y])
                if planner.kinematic:
                    omega = tracker.turn_rates_rps() if tracker is not None else None
                    result, prefix, new_flown = _plan_kinematic(planner, flown, t, meas_xy, meas_yaw,
                                                                intr_pos_all[k], intr_vel_all[k], target_all[k],
                                                                world.target_velocity(), r_safe, omega)
                    if result.reached_target or result.status is PlanStatus.HORIZON:
                        flown, on_fallback = new_flown, False
                    else:
                        failures += 1
                        on_fallback = True
                        if sc.planner.fallback is Fallback.LEAST_RISK:
                            fb, _ = least_risk_path(planner.prims, meas_xy, meas_yaw, intr_pos_all[k],
                                                    intr_vel_all[k], omega, sc.forbidden, r_safe, planner.margin_m)
                            result = dataclasses.replace(result, waypoints_m=fb)
                            flown = None
                else:
                    origin = plan_origin(meas_xy, plans[-1]["waypoints_m"] if plans else None, sc.grid.cell_m)
                    result = planner.plan(t, origin, meas_yaw, intr_pos_all[k], intr_vel_all[k], target_all[k],
                                          world.target_velocity())
                    prefix = None
                t1 = time.perf_counter()
                replan_ms.append((t1 - t0) * 1e3)
                wall["planner"] += t1 - t0
                wp = np.asarray(result.waypoints_m, dtype=float)
                off_grid = str(getattr(result, "status", "")) == "off-grid"
                if len(wp) < 2 and not planner.kinematic:
                    failures += 1
                if len(wp) >= 2 or reference is None or off_grid:
                    if off_grid:  # outside the planner's grid: back to the nearest free cell, then plan again
                        wp = np.array([meas_xy, free_centres[np.argmin(np.hypot(*(free_centres - meas_xy).T))]])
                    elif len(wp) < 2:  # no admissible path yet: hold the heading until the next replan
                        wp = np.array([meas_xy, meas_xy + 300.0 * np.array([math.cos(meas_yaw), math.sin(meas_yaw)])])
                    if prefix is not None and len(prefix):
                        wp = np.vstack([prefix, wp])
                    start = ReferenceStart(float(meas_xy[0]), float(meas_xy[1]), meas_yaw, state.yaw_rate_rps,
                                           meas_roll, state.roll_rate_rps)
                    reference = build_reference(wp, t, start, sc.uav.speed_mps, ref_roll_max,
                                                horizon_s=ref_horizon_s,
                                                curvature_feedforward=planner.kinematic and not on_fallback)
                    if replan and len(result.waypoints_m) >= 2 and sc.forbidden and not planner.kinematic:
                        reference, wp = _repair(reference, wp, t, start, sc, planner, origin, meas_yaw,
                                                intr_pos_all[k], intr_vel_all[k], target_all[k],
                                                world.target_velocity(), ref_roll_max, ref_horizon_s)
                    rec = {"t_s": t, "waypoints_m": wp, "status": str(getattr(result, "status", ""))}
                    if planner.kinematic and flown is not None and not on_fallback:   # the plan, timed
                        rec.update(plan_points_m=flown.points_m, plan_times_s=flown.times_s)
                    plans.append(rec)
                wall["reference"] += time.perf_counter() - t1
            # -- control
            t2 = time.perf_counter()
            ref = reference.sample(t)
            terms = p.model_terms(state)
            out = controller.command(Measurement(meas_roll, state.roll_rate_rps, meas_yaw, state.yaw_rate_rps),
                                     ref, terms)
            elevator, throttle = holds.command(state)
            cmd = Command(out.aileron_rad, out.rudder_rad, elevator, throttle)
            cmd_rows.append((ref.roll_rad, ref.yaw_rad, ref.x_m, ref.y_m, out.aileron_rad, out.rudder_rad, elevator,
                             throttle))
            flag_rows.append((bool(in_conflict.any()), on_fallback))
            if mavlink is not None:
                mavlink.send(Setpoint(t, out.aileron_rad, out.rudder_rad, elevator, throttle, lim.max_aileron_rad,
                                      lim.max_rudder_rad, _MAX_ELEVATOR_RAD, ref.roll_rad, ref.yaw_rad))
            t3 = time.perf_counter()
            wall["controller"] += t3 - t2
            try:
                state = p.step(cmd, dt)
            except PlantDiverged as e:
                outcome, reason = Outcome.DIVERGED, e.reason
                wall["plant"] += time.perf_counter() - t3
                break
            wall["plant"] += time.perf_counter() - t3
            bar.update(k)
            if realtime:
                ahead = (t + dt) - (time.perf_counter() - t_loop0)
                if ahead > 0.0:
                    time.sleep(ahead)
        aircraft = p.aircraft
        plant_name = p.name
    bar.close()
    wall_s = time.perf_counter() - t_wall0

    n = k_last + 1
    st = np.array(state_rows, dtype=float).reshape(n, 6)
    cm = np.array(cmd_rows, dtype=float).reshape(-1, 8)
    if len(cm) < n:  # the last row has no command when the run ended on it: the previous one is held
        cm = np.vstack([cm, cm[-1:] if len(cm) else np.full((1, 8), np.nan)])
    deg = np.degrees
    ch = {"t_s": t_grid[:n], "x_m": st[:, 0], "y_m": st[:, 1], "altitude_m": st[:, 2], "speed_mps": st[:, 3],
          "roll_deg": deg(st[:, 4]), "roll_ref_deg": deg(cm[:, 0]), "yaw_deg": deg(st[:, 5]),
          "yaw_ref_deg": deg(cm[:, 1]), "aileron_deg": deg(cm[:, 4]), "rudder_deg": deg(cm[:, 5]),
          "elevator_deg": deg(cm[:, 6]), "throttle": cm[:, 7], "x_ref_m": cm[:, 2], "y_ref_m": cm[:, 3],
          "target_x_m": target_all[:n, 0], "target_y_m": target_all[:n, 1]}
    for j in range(n_intr):
        ch[f"intruder{j}_x_m"] = intr_pos_all[:n, j, 0]
        ch[f"intruder{j}_y_m"] = intr_pos_all[:n, j, 1]
    flags = np.array(flag_rows, dtype=bool).reshape(-1, 2)
    summary = _summarise(sc, ch, outcome, reason, t_reached, plant_name, aircraft, replan_ms, wall, wall_s,
                         failures, n_intr, flags)
    return SimResult(summary=summary, channels=ch, scenario=sc, plans=tuple(plans))


def roll_reversals(roll_ref_deg: np.ndarray, active: np.ndarray, deadband_deg: float = ROLL_REVERSAL_DEADBAND_DEG
                   ) -> int:
    """Sign reversals of the roll reference while ``active`` (per-sample bool): a reversal is a change of sign
    between two samples beyond +-``deadband_deg``, counted only within one stretch of active samples."""
    count, last = 0, 0
    for r, a in zip(roll_ref_deg, active, strict=True):
        if not a:
            last = 0
            continue
        sgn = 1 if r > deadband_deg else -1 if r < -deadband_deg else 0
        if sgn and last and sgn != last:
            count += 1
        if sgn:
            last = sgn
    return count


def _summarise(sc, ch, outcome, reason, t_reached, plant_name, aircraft, replan_ms, wall, wall_s, failures,
               n_intr, flags) -> Summary:
    xy = np.column_stack([ch["x_m"], ch["y_m"]])
    min_sep = None
    if n_intr:
        seps = [np.hypot(ch[f"intruder{j}_x_m"] - ch["x_m"], ch[f"intruder{j}_y_m"] - ch["y_m"]) for j in range(n_intr)]
        min_sep = float(np.min(np.concatenate(seps)))
    min_clear = float(np.min(rect_clearance(sc.forbidden, xy))) if sc.forbidden else None
    collision_free = (min_clear is None or min_clear >= 0.0) and (min_sep is None or
                                                                  min_sep >= sc.planner.safety_distance_m)
    roll_err = ch["roll_deg"] - ch["roll_ref_deg"]
    yaw_err = (ch["yaw_deg"] - ch["yaw_ref_deg"] + 180.0) % 360.0 - 180.0

    def amax(a: np.ndarray) -> float:
        a = a[np.isfinite(a)]
        return float(np.max(np.abs(a))) if a.size else 0.0

    sim_time = float(ch["t_s"][-1])
    return Summary(
        scenario=sc.name, plant=plant_name, aircraft=aircraft, seed=sc.seed, outcome=outcome.value, reason=reason,
        collision_free=bool(collision_free), min_intruder_separation_m=min_sep, min_forbidden_clearance_m=min_clear,
        time_to_target_s=t_reached, max_abs_roll_deg=amax(ch["roll_deg"]), max_abs_aileron_deg=amax(ch["aileron_deg"]),
        max_abs_rudder_deg=amax(ch["rudder_deg"]), max_abs_roll_error_deg=amax(roll_err),
        max_abs_yaw_error_deg=amax(yaw_err), replans=len(replan_ms),
        mean_replan_ms=float(np.mean(replan_ms)) if replan_ms else 0.0,
        max_replan_ms=float(np.max(replan_ms)) if replan_ms else 0.0, sim_time_s=sim_time, wall_time_s=wall_s,
        realtime_factor=sim_time / wall_s if wall_s > 0 else math.inf,
        max_abs_altitude_error_m=amax(ch["altitude_m"] - sc.uav.altitude_m),
        max_abs_speed_error_mps=amax(ch["speed_mps"] - sc.uav.speed_mps), planner_failures=failures,
        wall_time_breakdown_s={k: round(v, 4) for k, v in wall.items()},
        roll_reversals_in_conflict=roll_reversals(ch["roll_ref_deg"][:len(flags)], flags[:, 0]),
        fallback_s=float(np.count_nonzero(flags[:, 1])) / sc.controller.rate_hz,
    )


