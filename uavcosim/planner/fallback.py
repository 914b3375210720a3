"""Least-risk fallback: what to fly when the kinematic planner finds no path that avoids every occupied cell.

Before this, the loop kept flying its previous reference, which had been planned around intruder tracks it no
longer believed (the manoeuvring-intruder sweep: every lost separation had failed replans flown that way). The
fallback instead scores short manoeuvres, flown as the aircraft would fly them, against what the loop believes
*now* and flies the best:

* candidates: roll programs (:func:`roll_programs`): a bank held for a while, a second bank, then wings level,
  the banks at fractions of the reference's roll limit (the one the primitives' R_min is built on);
* each is flown from the measured position, heading, roll and roll rate (:func:`fly_roll_programs`): the roll
  follows the program through the reference's roll shaping (Eq. 27 with Eq. 31's natural frequency, critically
  damped), the heading turns at g tan(roll) / V, at the scenario's speed. A reversal from a bank the other way,
  or a turn from wings level, costs the seconds it takes;
* score: the smaller of (the least predicted separation to any intruder hypothesis, lines, arcs and roll-outs,
  minus the safety distance) and (the least clearance to the forbidden rectangles minus ``margin_m``); the highest
  score is flown (ties: the earlier candidate, straight first).

It is a local, myopic choice by design: it runs only when the MDP has no admissible path, and the next replan
(one period later) tries the MDP again.
"""

from __future__ import annotations

import math

import numpy as np

from uavcosim.airframe import G_MPS2
from uavcosim.planner.flatness import DEFAULT_ROLL_SETTLING_S, omega_from_settling_time
from uavcosim.planner.pose_search import intruder_tracks
from uavcosim.planner.primitives import PrimitiveSet
from uavcosim.scenario import Rect
from uavcosim.world import rect_clearance

__all__ = ["least_risk_path", "risk_score", "roll_programs", "fly_roll_programs"]

FIRST_BANKS = (0.0, 1.0, -1.0, 0.5, -0.5)
"""The first phase's banks, as fractions of the reference's roll limit (positive: the yaw increasing)."""
FIRST_HOLDS_S = (3.0, 6.0, 10.0, 15.0, 30.0)
"""How long (s) the first bank is commanded."""
SECOND_BANKS = (0.0, 1.0, -1.0)
"""The second phase's banks (fractions of the limit), commanded for :data:`SECOND_HOLD_S`, then wings level."""
SECOND_HOLD_S = 6.0
STEP_M = 5.0
"""Spacing (m) of the flown candidates' points (the reference's waypoints)."""


def risk_score(points_m: np.ndarray, times_s: np.ndarray, intr_pos: np.ndarray, intr_vel: np.ndarray,
               intr_turn_rps: np.ndarray | None, rects: tuple[Rect, ...], safety_m: float, margin_m: float) -> float:
    """The least-risk score of a path flown through ``points_m`` (n, 2) at ``times_s`` (n,) s from now: the
    smaller of (the least predicted separation to any intruder hypothesis, lines, arcs and roll-outs, minus
    ``safety_m``) and (the least clearance to ``rects`` minus ``margin_m``), in metres; inf with neither."""
    return float(_scores(np.asarray(points_m, dtype=float)[None], np.asarray(times_s, dtype=float), intr_pos,
                         intr_vel, intr_turn_rps, rects, safety_m, margin_m)[0])


def _scores(points_m: np.ndarray, times_s: np.ndarray, intr_pos, intr_vel, intr_turn_rps, rects, safety_m: float,
            margin_m: float) -> np.ndarray:
    """:func:`risk_score` of each of P paths, ``points_m`` (P, n, 2) flown at the shared ``times_s`` (n,): (P,) m."""
    score = np.full(points_m.shape[0], math.inf)
    tracks = intruder_tracks(intr_pos, intr_vel, intr_turn_rps, times_s)
    if tracks is not None:   # (n, M, 2)
        sep = np.hypot(tracks[None, :, :, 0] - points_m[:, :, None, 0], tracks[None, :, :, 1] - points_m[:, :, None, 1])
        score = sep.min(axis=(1, 2)) - safety_m
    if rects:
        clear = rect_clearance(rects, points_m.reshape(-1, 2)).reshape(points_m.shape[:2])
        score = np.minimum(score, clear.min(axis=1) - margin_m)
    return score


def roll_programs(max_roll_rad: float) -> np.ndarray:
    """The candidates' roll programs: (P, 4) rows (first bank rad, its duration s, second bank rad, its duration s),
    straight flight first (:data:`FIRST_BANKS`, :data:`FIRST_HOLDS_S`, :data:`SECOND_BANKS`)."""
    rows = [(a * max_roll_rad, t1, b * max_roll_rad, SECOND_HOLD_S)
            for a in FIRST_BANKS for t1 in FIRST_HOLDS_S for b in SECOND_BANKS]
    return np.array(rows, dtype=float)


def fly_roll_programs(start_xy: np.ndarray, yaw_rad: float, roll_rad: float, roll_rate_rps: float, speed_mps: float,
                      programs: np.ndarray, window_s: float, omega_n_rps: float, dt_s: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Fly each roll program from the measured state: (points (P, n, 2) m, times (n,) s from now).

    The roll follows the commanded bank through the critically damped second-order shaping of Eq. 27 (natural
    frequency ``omega_n_rps``), discretised exactly for a bank held over each step of ``dt_s`` s, from ``roll_rad``
    and ``roll_rate_rps``; the yaw rate is g tan(roll) / V (a coordinated turn at constant speed), integrated by
    the trapezoid rule, and the position along the mean heading of each step.

    Args:
        start_xy: position (m); ``yaw_rad`` heading (rad, from +x toward +y).
        roll_rad: roll now (rad, right wing down positive; a positive roll turns the yaw positive, Eq. 4).
        roll_rate_rps: roll rate now (rad/s).
        speed_mps: airspeed (m/s).
        programs: (P, 4) from :func:`roll_programs`.
        window_s: how long to fly (s).
        omega_n_rps: the roll shaping's natural frequency (rad/s).
        dt_s: the step (s).
    """
    n = int(math.floor(window_s / dt_s + 1e-9)) + 1
    t = np.arange(n) * dt_s
    p = np.asarray(programs, dtype=float)
    P = len(p)
    cmd = np.where(t[None, :-1] < p[:, 1:2], p[:, 0:1],
                   np.where(t[None, :-1] < p[:, 1:2] + p[:, 3:4], p[:, 2:3], 0.0))   # (P, n-1) held over each step
    w = omega_n_rps
    e = math.exp(-w * dt_s)
    # x' = A x + B u, A = [[0, 1], [-w^2, -2w]], B = [0, w^2]: exact for a bank held over the step
    a11, a12 = e * (1.0 + w * dt_s), e * dt_s
    a21, a22 = -w * w * e * dt_s, e * (1.0 - w * dt_s)
    b1, b2 = 1.0 - a11, -a21
    phi = np.empty((P, n))
    phi[:, 0] = roll_rad
    rate = np.full(P, float(roll_rate_rps))
    for k in range(n - 1):
        x = phi[:, k]
        phi[:, k + 1] = a11 * x + a12 * rate + b1 * cmd[:, k]
        rate = a21 * x + a22 * rate + b2 * cmd[:, k]
    yaw_rate = G_MPS2 * np.tan(phi) / speed_mps   # Eq. 4: a positive roll turns the yaw positive
    yaw = yaw_rad + np.concatenate([np.zeros((P, 1)), np.cumsum(0.5 * dt_s * (yaw_rate[:, 1:] + yaw_rate[:, :-1]),
                                                                 axis=1)], axis=1)
    mid = 0.5 * (yaw[:, 1:] + yaw[:, :-1])
    step = speed_mps * dt_s
    pts = np.empty((P, n, 2))
    pts[:, 0] = np.asarray(start_xy, dtype=float)
    pts[:, 1:, 0] = pts[:, :1, 0] + np.cumsum(step * np.cos(mid), axis=1)
    pts[:, 1:, 1] = pts[:, :1, 1] + np.cumsum(step * np.sin(mid), axis=1)
    return pts, t


def least_risk_path(prims: PrimitiveSet, start_xy: np.ndarray, yaw_rad: float, intr_pos: np.ndarray,
                    intr_vel: np.ndarray, intr_turn_rps: np.ndarray | None, rects: tuple[Rect, ...],
                    safety_m: float, margin_m: float, window_s: float = 30.0, *, roll_rad: float = 0.0,
                    roll_rate_rps: float = 0.0, roll_settling_s: float = DEFAULT_ROLL_SETTLING_S
                    ) -> tuple[np.ndarray, np.ndarray, float]:
    """The least-risk manoeuvre from the measured state: (points (n, 2) m every :data:`STEP_M`, their times (n,) s
    from now, score m).

    Args:
        prims: the scenario's primitive set (its speed, and its R_min: the roll limit the candidates bank to).
        start_xy: measured position (m); ``yaw_rad`` measured heading (rad).
        intr_pos, intr_vel: (K, 2) intruder positions (m) and velocities (m/s) now.
        intr_turn_rps: (K,) estimated turn rates (rad/s) or None; arcs are scored beside the lines.
        rects: the forbidden rectangles; ``safety_m`` the safety distance; ``margin_m`` the clearance wanted.
        window_s: how far ahead (s) each candidate is flown and scored.
        roll_rad: measured roll (rad); ``roll_rate_rps`` its rate (rad/s): where each candidate's roll starts.
        roll_settling_s: the reference's roll shaping settling time (s, Eq. 31).

    Returns:
        The chosen path's points, their times and its score (m; >= 0 means it keeps both margins over the window).
    """
    v = prims.speed_mps
    max_roll = math.atan(v * v / (G_MPS2 * prims.r_min_m))
    progs = roll_programs(max_roll)
    pts, tms = fly_roll_programs(start_xy, yaw_rad, roll_rad, roll_rate_rps, v, progs, window_s,
                                 omega_from_settling_time(roll_settling_s), STEP_M / v)
    if len(np.asarray(intr_pos).reshape(-1, 2)) or rects:
        score = _scores(pts, tms, intr_pos, intr_vel, intr_turn_rps, rects, safety_m, margin_m)
    else:
        score = np.full(len(progs), math.inf)
    best = int(np.argmax(score))   # the first of the highest
    return pts[best], tms, float(score[best])
