"""Can any bank-limited aircraft reach the target at all? An oracle for the scenario's static world.

A random scenario can put the vehicle 90 m in front of a wall that no aircraft at this speed and bank could turn
away from. Such a start tells nothing about a planner: every planner fails it. :func:`flyable` decides, for a
scenario's static world (forbidden rectangles and a static target; intruders ignored, a moving target taken where
it starts), whether a path of curvature at most 1/R, R = V² / (g tan φ_max) the coordinated-turn radius at the
aircraft's roll limit, leads from the start pose into the target's capture disc without entering a rectangle.

The path may leave the planner's grid by up to ``outside_m`` (default 2R): the question is what an aircraft can
do, not what the planner's world holds. The search (:func:`uavcosim.planner.pose_search.search_path`, hybrid A*
over continuous poses) shares nothing with the kinematic MDP: no cells, no lattice, no primitives. It is
optimistic where the aircraft is not ideal: roll is instantaneous and the tracking error zero, so ``reachable =
False`` means that no such aircraft can do it. Like every hybrid search it prunes, and can miss a path that exists
only through a bin that a shorter, dead-ended path took first. Position bins of a quarter step keep that loss
small: a wall across the track is found avoidable from 125 m ahead on, where a hard turn clears it from 124.4 m
(the test suite checks that threshold at 48 and 72 headings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavcosim.planner.occupancy import turn_radius_m
from uavcosim.planner.pose_search import inflate_rects, search_path
from uavcosim.scenario import Scenario

__all__ = ["Flyability", "flyable"]

@dataclass(frozen=True)
class Flyability:
    """The oracle's answer.

    Attributes:
        reachable: Whether a bank-limited path reaches the target's capture disc.
        path_length_m: The shortest such path found (m; inf when none).
        turn_radius_m: The radius flown at the roll limit (m).
        poses_expanded: Poses the search expanded (its cost).
    """

    reachable: bool
    path_length_m: float
    turn_radius_m: float
    poses_expanded: int


def flyable(sc: Scenario, *, roll_deg: float | None = None, margin_m: float = 0.0, outside_m: float | None = None,
            lead_m: float = 0.0, headings: int = 72,
            max_bins: int = 32_000_000) -> Flyability:
    """Whether a path with roll at most ``roll_deg`` reaches the scenario's target clear of its forbidden regions.

    Args:
        sc: The scenario: its grid, start pose, speed, forbidden rectangles and target are used.
        roll_deg: The roll limit (deg); default ``controller.max_roll_deg`` (the aircraft's limit, not the
            planner's reference limit).
        margin_m: Distance (m) by which the rectangles are inflated (0: the rectangles themselves).
        outside_m: How far (m) the path may leave the grid; default twice the turn radius.
        lead_m: A straight (m) flown along the start heading before the first turn: the roll-in (a roll ramped
            linearly to the limit over T seconds lags the heading as much as V T / 2 of straight flight).
        headings: Heading bins per turn (a search step turns by one: R · 2π / ``headings`` long, 13.9 m at
            R = 159 m).
        max_bins: Most search bins (4 bytes each: 128 MB); a larger region is binned more coarsely, which loses
            some of the hardest turns.

    Returns:
        The :class:`Flyability` answer.

    Raises:
        ValueError: A roll limit outside (0°, 90°), a negative margin, outside distance or lead, or fewer than 8
            headings.
    """
    roll = sc.controller.max_roll_deg if roll_deg is None else float(roll_deg)
    if not (0.0 < roll < 90.0 and margin_m >= 0 and (outside_m is None or outside_m >= 0) and lead_m >= 0
            and headings >= 8):
        raise ValueError(f"flyable: need 0 < roll_deg < 90, margin_m, outside_m and lead_m >= 0 and headings >= 8; "
                         f"got roll_deg={roll}, margin_m={margin_m}, outside_m={outside_m}, lead_m={lead_m}, "
                         f"headings={headings}")
    radius = turn_radius_m(sc.uav.speed_mps, math.radians(roll))
    out = 2.0 * radius if outside_m is None else float(outside_m)
    w, h = sc.grid.extent_m
    rects = inflate_rects(sc.forbidden, margin_m)
    bounds = (-out, -out, w + out, h + out)
    yaw = sc.uav.heading_rad
    start = np.array(sc.uav.position_m, dtype=float)
    lead = start + np.linspace(0.0, lead_m, max(2, math.ceil(lead_m / 2.0) + 1))[:, None] * np.array(
        [math.cos(yaw), math.sin(yaw)])
    inside = (np.all(lead >= np.array(bounds[:2])) and np.all(lead <= np.array(bounds[2:]))
              and not any(np.any((lead[:, 0] >= r[0]) & (lead[:, 0] <= r[2]) & (lead[:, 1] >= r[1])
                                 & (lead[:, 1] <= r[3])) for r in rects))
    if not inside:
        return Flyability(reachable=False, path_length_m=math.inf, turn_radius_m=radius, poses_expanded=0)
    res = search_path(lead[-1], yaw, np.array(sc.target.position_m), sc.target.capture_radius_m, radius, rects,
                      bounds, speed_mps=sc.uav.speed_mps, headings=headings, max_bins=max_bins,
                      budget=50_000_000)
    return Flyability(reachable=res.found, path_length_m=res.length_m + lead_m, turn_radius_m=radius,
                      poses_expanded=res.expanded)
