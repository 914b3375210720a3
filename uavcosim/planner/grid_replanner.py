"""The paper's planner model in the closed loop (``planner.model = "paper"``): the 8-action grid MDP of Sec. 3,
replanned from the measured state, with the two patches its motion model needs.

- Start-cell hysteresis (:func:`plan_origin`): a replan starts from the current plan's cell while the vehicle is
  near it, so that position noise on a cell edge does not flip the plan from one side of an obstacle to the other.
- Plan-check-repair (:meth:`GridReplanner.review`): the grid path turns 45 deg per step, faster than the aircraft;
  when its smoothed reference would cut a forbidden rectangle within :data:`REPAIR_CHECK_S`, the cells where it
  leaves the path are avoided and the planner asked again, up to ``repair_attempts`` times.

Both are departures from the paper (``docs/design-notes.md``); the kinematic model
(:mod:`uavcosim.planner.lattice_replanner`) needs neither.
"""

from __future__ import annotations

import math

import numpy as np

from uavcosim.planner.api import Planner, PlanStatus
from uavcosim.planner.protocol import Plan, ReferenceBuilder, Sensed, WorldView
from uavcosim.scenario import Scenario
from uavcosim.world import rect_clearance

__all__ = ["GridReplanner", "plan_origin", "recovery_waypoints", "START_CELL_HYSTERESIS", "REPAIR_ATTEMPTS",
           "REPAIR_CHECK_S", "REPAIR_CLEARANCE_M", "HOLD_LENGTH_M"]

START_CELL_HYSTERESIS = 0.6
"""A replan starts from a cell of the current plan while the vehicle is within this many cell sizes (Chebyshev)
of its centre, i.e. up to a tenth of a cell (3 m of 30: three standard deviations of the default position noise)
past its edge."""
REPAIR_ATTEMPTS = 3
"""Replans tried (by default) when the reference of a plan would cut into a forbidden rectangle."""
REPAIR_CHECK_S = 10.0
"""How far ahead (s) a new reference is checked against the forbidden rectangles."""
REPAIR_CLEARANCE_M = 5.0
"""Clearance (m) the reference must keep from every rectangle (the tracking allowance of the planner margin)."""
HOLD_LENGTH_M = 300.0
"""Length (m) of the straight line flown on the current heading when a first plan finds no path."""


def plan_origin(meas_xy: np.ndarray, current_path_m: np.ndarray | None, cell_m: float) -> np.ndarray:
    """Where a replan starts from: the measured position, or the centre of the current plan's cell nearest to it
    while the vehicle is within :data:`START_CELL_HYSTERESIS` of that centre.

    Without it, a vehicle flying along a cell boundary (Case 3 flies y = 750 m, a boundary of 30 m cells) flips
    between the two cells from one replan to the next under 1 m of position noise, and each flip may choose a
    different way around the next obstacle: the roll reference reverses for nothing. The hysteresis keeps the
    plan's cell while the vehicle is near it; once the vehicle has really left it, the containing cell is used.

    Args:
        meas_xy: (2,) measured position (m).
        current_path_m: (N, 2) the waypoints flown (cell centres, m), or None before the first plan.
        cell_m: cell size (m).

    Returns:
        (2,) the start position (m).
    """
    if current_path_m is None or len(current_path_m) == 0:
        return meas_xy
    d = np.max(np.abs(np.asarray(current_path_m, dtype=float) - meas_xy), axis=1)
    k = len(d) - 1 - int(np.argmin(d[::-1]))   # on a tie (on a cell edge) the cell ahead
    if d[k] <= START_CELL_HYSTERESIS * cell_m:
        return np.asarray(current_path_m[k], dtype=float).copy()
    return meas_xy


def recovery_waypoints(wp: np.ndarray, off_grid: bool, meas_xy: np.ndarray, meas_yaw: float,
                       free_centres: np.ndarray) -> tuple[np.ndarray, bool]:
    """The path to fly when a plan has none: (waypoints (N, 2) m, hold).

    Off the planner's grid, back to the nearest cell centre free of forbidden regions (the planner takes over
    again from there). Otherwise, with fewer than two waypoints, a :data:`HOLD_LENGTH_M` line on the current
    heading, with ``hold`` True: the loop keeps the reference it flies, if it has one, and flies the line only on
    a first plan.

    Args:
        wp: (N, 2) the plan's waypoints (m).
        off_grid: the vehicle is outside the planner's grid.
        meas_xy: (2,) measured position (m).
        meas_yaw: measured heading (rad).
        free_centres: (F, 2) centres of the free cells (m).

    Returns:
        (waypoints, hold).
    """
    if off_grid:
        return np.array([meas_xy, free_centres[np.argmin(np.hypot(*(free_centres - meas_xy).T))]]), False
    if len(wp) < 2:
        return np.array([meas_xy, meas_xy + HOLD_LENGTH_M * np.array([math.cos(meas_yaw), math.sin(meas_yaw)])]), True
    return wp, False


def free_cell_centres(planner: Planner, sc: Scenario) -> np.ndarray:
    """(F, 2) centres (m) of the cells free of (inflated) forbidden regions: where to re-enter the grid (the
    target when there is none)."""
    free_ij = np.argwhere(~planner.static)
    return (free_ij + 0.5) * sc.grid.cell_m if len(free_ij) else np.asarray([sc.target.position_m])


class GridReplanner:
    """The paper's grid MDP (:class:`~uavcosim.planner.api.Planner`) as a closed-loop planner model.

    Args:
        sc: the scenario (``planner.model = "paper"`` settings).
        repair_attempts: replans tried by plan-check-repair (0 switches the repair off).
        core: the MDP planner to use (built from ``sc`` when None).
    """

    def __init__(self, sc: Scenario, *, repair_attempts: int = REPAIR_ATTEMPTS, core: Planner | None = None):
        self.scenario = sc
        self.core = core if core is not None else Planner(sc)
        self.repair_attempts = int(repair_attempts)
        self._free_centres = free_cell_centres(self.core, sc)
        self._flown_wp: np.ndarray | None = None   # the waypoints of the reference flown (start-cell hysteresis)
        self._origin: np.ndarray | None = None

    def plan(self, sensed: Sensed, world: WorldView) -> Plan:
        """Solve the grid MDP from :func:`plan_origin` (Sec. 3, Appendix B; backtracking, Remark 4)."""
        sc = self.scenario
        origin = plan_origin(sensed.xy_m, self._flown_wp, sc.grid.cell_m)
        self._origin = origin
        result = self.core.plan(sensed.t_s, origin, sensed.yaw_rad, world.intruder_pos_m, world.intruder_vel_mps,
                                world.target_xy_m, world.target_vel_mps)
        raw = np.asarray(result.waypoints_m, dtype=float)
        failed = len(raw) < 2
        wp, hold = recovery_waypoints(raw, result.status is PlanStatus.OFF_GRID, sensed.xy_m, sensed.yaw_rad,
                                      self._free_centres)
        return Plan(t_s=sensed.t_s, waypoints_m=wp, status=result.status, failed=failed, hold=hold,
                    times_s=np.asarray(result.times_s) if wp is raw else None, result=result)

    def review(self, plan: Plan, reference, start, world: WorldView, build: ReferenceBuilder):
        """Plan-check-repair: the grid path may turn faster than the aircraft can, and its smoothed reference
        then cuts into a rectangle. While it does, the path cells next to where it leaves the path (the turn it
        cannot fly) are avoided and the planner asked again, up to ``repair_attempts`` times; the first reference
        that keeps clear is flown, else the original (the next replan tries again).

        Returns:
            (plan, reference) to fly.
        """
        sc = self.scenario
        result = plan.result
        if result is not None and len(result.waypoints_m) >= 2 and sc.forbidden:
            plan, reference = self._repair(plan, reference, start, world, build)
        self._flown_wp = plan.waypoints_m
        return plan, reference

    def _violation(self, reference, t_s: float) -> np.ndarray | None:
        """The first point the aircraft flies on ``reference``
        (:meth:`~uavcosim.planner.flatness.Reference.flown_xy_many`) within :data:`REPAIR_CHECK_S` that comes
        closer than :data:`REPAIR_CLEARANCE_M` to a forbidden rectangle, or None."""
        xy = reference.flown_xy_many(t_s + np.arange(0.0, REPAIR_CHECK_S, 0.25))
        bad = np.flatnonzero(rect_clearance(self.scenario.forbidden, xy) < REPAIR_CLEARANCE_M)
        return xy[bad[0]] if bad.size else None

    def _repair(self, plan: Plan, reference, start, world: WorldView, build: ReferenceBuilder):
        sc, t_s = self.scenario, plan.t_s
        hit = self._violation(reference, t_s)
        if hit is None:
            return plan, reference
        avoid = np.zeros(sc.grid.size, dtype=bool)
        cur = plan.waypoints_m
        for _ in range(self.repair_attempts):
            m = int(np.argmin(np.hypot(*(cur - hit).T)))
            for w in cur[max(1, m - 1): m + 2]:   # never the start cell
                i, j = (w // sc.grid.cell_m).astype(int)
                avoid[i, j] = True
            alt = self.core.plan(t_s, self._origin, start.yaw_rad, world.intruder_pos_m, world.intruder_vel_mps,
                                 world.target_xy_m, world.target_vel_mps, avoid=avoid)
            if not alt.reached_target or len(alt.waypoints_m) < 2:
                break
            cur = np.asarray(alt.waypoints_m, dtype=float)
            ref2 = build(cur, t_s, start, curvature_feedforward=False)
            hit = self._violation(ref2, t_s)
            if hit is None:
                return _replace_path(plan, cur, alt), ref2
        return plan, reference


def _replace_path(plan: Plan, wp: np.ndarray, result) -> Plan:
    import dataclasses

    return dataclasses.replace(plan, waypoints_m=wp, times_s=np.asarray(result.times_s), result=result)


def make(sc: Scenario) -> GridReplanner:
    """The registry's factory for ``"paper"``."""
    return GridReplanner(sc)
