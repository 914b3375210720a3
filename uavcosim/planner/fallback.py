"""Least-risk fallback: what to fly when the kinematic planner finds no path that avoids every occupied cell.

Before this, the loop kept flying its previous reference, which had been planned around intruder tracks it no
longer believed (the manoeuvring-intruder sweep: every lost separation had failed replans flown that way). The
fallback instead scores short flyable manoeuvres against what the loop believes *now* and flies the best:

* candidates: every sequence of two primitives (:mod:`uavcosim.planner.primitives`, 5 x 5 = 25) from the
  measured position, turned onto the measured heading, then straight on, over ``window_s`` seconds;
* score: the smaller of (the least predicted separation to any intruder hypothesis, lines and arcs, minus the
  safety distance) and (the least clearance to the forbidden rectangles minus ``margin_m``); the highest score is
  flown (ties: the earlier candidate, straight first).

It is a local, myopic choice by design: it runs only when the MDP has no admissible path, and the next replan
(one period later) tries the MDP again.
"""

from __future__ import annotations

import math

import numpy as np

from uavcosim.planner.pose_search import intruder_tracks
from uavcosim.planner.primitives import TIE_ORDER, PrimitiveSet
from uavcosim.scenario import Rect
from uavcosim.world import rect_clearance

__all__ = ["least_risk_path", "risk_score"]


def _rot(xy: np.ndarray, ang: float) -> np.ndarray:
    c, s = math.cos(ang), math.sin(ang)
    return np.column_stack([c * xy[:, 0] - s * xy[:, 1], s * xy[:, 0] + c * xy[:, 1]])


def risk_score(points_m: np.ndarray, times_s: np.ndarray, intr_pos: np.ndarray, intr_vel: np.ndarray,
               intr_turn_rps: np.ndarray | None, rects: tuple[Rect, ...], safety_m: float, margin_m: float) -> float:
    """The least-risk score of a path flown through ``points_m`` (n, 2) at ``times_s`` (n,) s from now: the
    smaller of (the least predicted separation to any intruder hypothesis, lines and arcs, minus ``safety_m``) and
    (the least clearance to ``rects`` minus ``margin_m``), in metres; inf with neither."""
    score = math.inf
    tracks = intruder_tracks(intr_pos, intr_vel, intr_turn_rps, times_s)
    if tracks is not None:
        sep = np.hypot(tracks[..., 0] - points_m[:, None, 0], tracks[..., 1] - points_m[:, None, 1])
        score = float(np.min(sep)) - safety_m
    if rects:
        score = min(score, float(np.min(rect_clearance(rects, points_m))) - margin_m)
    return score


def least_risk_path(prims: PrimitiveSet, start_xy: np.ndarray, yaw_rad: float, intr_pos: np.ndarray,
                    intr_vel: np.ndarray, intr_turn_rps: np.ndarray | None, rects: tuple[Rect, ...],
                    safety_m: float, margin_m: float, window_s: float = 30.0) -> tuple[np.ndarray, float]:
    """The least-risk manoeuvre from the measured state: (points (n, 2) m every ~5 m, score m).

    Args:
        prims: the scenario's primitive set.
        start_xy: measured position (m); ``yaw_rad`` measured heading (rad).
        intr_pos, intr_vel: (K, 2) intruder positions (m) and velocities (m/s) now.
        intr_turn_rps: (K,) estimated turn rates (rad/s) or None; arcs are scored beside the lines.
        rects: the forbidden rectangles; ``safety_m`` the safety distance; ``margin_m`` the clearance wanted.
        window_s: how far ahead (s) each candidate is scored.

    Returns:
        The chosen path's points and its score (m; >= 0 means it keeps both margins over the window).
    """
    step = math.pi / 4.0
    h = int(round(yaw_rad / step)) % prims.n_headings
    rot = yaw_rad - h * step
    v = prims.speed_mps
    k_intr = len(np.asarray(intr_pos).reshape(-1, 2))
    best_pts, best_score = None, -math.inf
    order = [(a, b) for a in TIE_ORDER for b in TIE_ORDER]
    for a, b in order:
        p1 = prims.prims[h][a]
        p2 = prims.prims[p1.h1][b]
        pts = np.vstack([p1.samples_m, p1.samples_m[-1] + p2.samples_m[1:]])
        tms = np.concatenate([p1.samples_t, p1.duration_s + p2.samples_t[1:]])
        t_end = tms[-1]
        if t_end < window_s:   # straight on at the last heading
            d = pts[-1] - pts[-2]
            d = d / max(np.hypot(*d), 1e-9)
            extra_t = np.arange(1.0, window_s - t_end + 1.0, 1.0)
            pts = np.vstack([pts, pts[-1] + (extra_t * v)[:, None] * d[None, :]])
            tms = np.concatenate([tms, t_end + extra_t])
        pts = np.asarray(start_xy, dtype=float) + _rot(pts, rot)
        keep = tms <= window_s
        pts, tms = pts[keep], tms[keep]
        score = risk_score(pts, tms, intr_pos, intr_vel, intr_turn_rps, rects, safety_m, margin_m) if k_intr or rects \
            else math.inf
        if score > best_score:
            best_score, best_pts = score, pts
    return best_pts[::5] if len(best_pts) > 10 else best_pts, best_score
