"""Measurements of the paper's claims (Sec. 5, the captions of Figs. 9-16, the conclusion) on a run's channels.

Each function takes plain arrays (a run's channels, ``SimResult.channels``) or a
:class:`~uavcosim.io.results.SimResult` and returns numbers, so that the claims table of ``docs/reproduction.md``
(printed by ``tools/reproduce.py --claims``) and the tests compute them the same way. Times are in seconds,
distances in metres, angles in degrees; every name says its unit.

The measurements, by claim:

- Fig. 11: :func:`minimum_at` (the minimum separation and when), :func:`approach_profile` (does the distance only
  fall before the minimum and only rise after it, and by how much it departs from that), :func:`largest_rise_m`
  ("their distance decreases continually": by how much it ever increases);
- Sec. 5.2.1 on Fig. 10 ("arriving at the same horizontal line"): :func:`same_horizontal_line`;
- Fig. 12 (Case 3's intruder met mid-flight): :func:`first_within`, :func:`blocks_passed`, :func:`turn_away`,
  combined for two runs in :func:`case3_story`;
- Fig. 13 ("move back and forth around the obstacle"): :func:`back_and_forth`;
- Sec. 5.1 ("If the UAV continues flying without appropriate collision avoidance maneuvers, the collision will
  take place"): :func:`closest_approach`, :func:`rectangles_crossed`;
- Sec. 3.4 and Fig. 10 (roll and yaw-rate limits): :func:`max_abs_rate_per_s`, :func:`yaw_rate_limit_deg_s`;
- Sec. 5.2.1 ("the computation cost will increase exponentially as the planning space grows"):
  :func:`loglog_slope`, :func:`solver_times_ms`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from uavcosim.airframe import G_MPS2
from uavcosim.world import Rect, rect_clearance

__all__ = ["G_MPS2", "Extremum", "ApproachProfile", "SameLine", "TurnAway", "Case3Story", "minimum_at",
           "largest_rise_m", "largest_fall_m", "approach_profile", "same_horizontal_line", "first_within",
           "blocks_passed", "path_deviation_m", "turn_away", "case3_story", "back_and_forth", "closest_approach",
           "rectangles_crossed", "intercept_time_s", "max_abs_rate_per_s", "yaw_rate_limit_deg_s", "loglog_slope",
           "solver_times_ms", "grid_path_demand", "fig10_histories"]



@dataclass(frozen=True)
class Extremum:
    """A sample of a channel: where a minimum (or a first crossing) is.

    Attributes:
        index: the sample's index.
        t_s: its time (s).
        value: the channel's value there (the channel's unit).
    """

    index: int
    t_s: float
    value: float


@dataclass(frozen=True)
class ApproachProfile:
    """The shape of a distance curve around its minimum (paper Fig. 11: "approaches ... and then the distance
    between them increases").

    Attributes:
        minimum: the minimum (its time and value, m).
        rise_before_m: the largest increase of the distance before the minimum (0: it only falls up to it).
        fall_after_m: the largest decrease after the minimum (0: it only rises after it).
    """

    minimum: Extremum
    rise_before_m: float
    fall_after_m: float

    def approaches_then_recedes(self, tol_m: float = 1.0) -> bool:
        """Falls to the minimum and rises after it, within ``tol_m``.

        Args:
            tol_m: the largest departure from monotonic that still counts (m).

        Returns:
            Both departures are at most ``tol_m``.
        """
        return self.rise_before_m <= tol_m and self.fall_after_m <= tol_m


@dataclass(frozen=True)
class SameLine:
    """How the UAV ends up relative to the target's horizontal line (y = const; paper Sec. 5.2.1 on Fig. 10).

    Attributes:
        uav_y_end_m: the UAV's y at the last sample (m).
        target_y_end_m: the target's y then (m).
        offset_end_m: ``uav_y_end_m - target_y_end_m`` (m).
        since_s: the earliest time from which |offset| stays within the tolerance to the end (s), or None when
            it is outside at the end.
    """

    uav_y_end_m: float
    target_y_end_m: float
    offset_end_m: float
    since_s: float | None


@dataclass(frozen=True)
class TurnAway:
    """When and where the UAV's flight departs from a reference run (the run without the intruder).

    Attributes:
        reaction_t_s: first time at or after ``after_s`` that the roll reference differs from the reference run's
            at the same time by more than the roll tolerance (s), or None.
        t_s: first time at or after ``after_s`` that the flown path is farther than the path tolerance from the
            reference run's path (s), or None.
        x_m: the UAV's x then (m), or None.
        y_m: the UAV's y then (m), or None.
        side: ``"left"`` or ``"right"`` of the reference path, seen along its direction (None without a turn).
        max_deviation_m: the largest distance from the reference run's path after ``after_s`` (m).
    """

    reaction_t_s: float | None
    t_s: float | None
    x_m: float | None
    y_m: float | None
    side: str | None
    max_deviation_m: float


@dataclass(frozen=True)
class Case3Story:
    """Paper Fig. 12 measured: the intruder met mid-flight and the turn away from it.

    Attributes:
        detection_t_s: the first time the intruder is within the detection range (0 without a range) (s).
        detection_x_m: the UAV's x then (m).
        detection_y_m: the UAV's y then (m).
        blocks_passed: forbidden rectangles entirely behind the UAV (their far x edge below its x) then.
        turn: the departure from the run without the intruder (:class:`TurnAway`).
        min_separation: the minimum separation to the intruder (time, value in m).
        min_clearance_m: the minimum signed clearance to the forbidden rectangles (m).
        time_to_target_s: the capture time (s), or None.
        planner_failures: replans that found no path (``summary.planner_failures``).
    """

    detection_t_s: float | None
    detection_x_m: float | None
    detection_y_m: float | None
    blocks_passed: int | None
    turn: TurnAway
    min_separation: Extremum
    min_clearance_m: float | None
    time_to_target_s: float | None
    planner_failures: int


def minimum_at(t_s: np.ndarray, values: np.ndarray) -> Extremum:
    """The minimum of a channel and its time (the first sample on a tie; NaN samples ignored).

    Args:
        t_s: (N,) times (s).
        values: (N,) the channel.

    Returns:
        The :class:`Extremum`.

    Raises:
        ValueError: no finite sample.
    """
    v = np.asarray(values, dtype=float)
    if not np.isfinite(v).any():
        raise ValueError("minimum_at: the channel has no finite sample")
    k = int(np.nanargmin(v))
    return Extremum(k, float(np.asarray(t_s)[k]), float(v[k]))


def largest_rise_m(values: np.ndarray) -> tuple[float, int]:
    """By how much a curve ever rises above its running minimum ("decreases continually" holds for 0).

    Args:
        values: (N,) the curve (e.g. the distance to the target, m).

    Returns:
        (the largest ``values[k] - min(values[:k+1])``, its index k); (0.0, 0) for a curve that never rises.
    """
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return 0.0, 0
    rise = v - np.minimum.accumulate(v)
    k = int(np.argmax(rise))
    return float(rise[k]), k


def largest_fall_m(values: np.ndarray) -> tuple[float, int]:
    """By how much a curve ever falls below its running maximum (0 for a curve that never falls).

    Args:
        values: (N,) the curve (m).

    Returns:
        (the largest ``max(values[:k+1]) - values[k]``, its index k).
    """
    rise, k = largest_rise_m(-np.asarray(values, dtype=float))
    return rise, k


def approach_profile(t_s: np.ndarray, distance_m: np.ndarray) -> ApproachProfile:
    """The minimum of a distance curve and how far the curve departs from "falls, then rises".

    Args:
        t_s: (N,) times (s).
        distance_m: (N,) the distance (m).

    Returns:
        The :class:`ApproachProfile`.
    """
    d = np.asarray(distance_m, dtype=float)
    m = minimum_at(t_s, d)
    rise, _ = largest_rise_m(d[: m.index + 1])
    fall, _ = largest_fall_m(d[m.index:])
    return ApproachProfile(m, rise, fall)


def same_horizontal_line(t_s: np.ndarray, uav_y_m: np.ndarray, target_y_m: np.ndarray, tol_m: float) -> SameLine:
    """Whether, and since when, the UAV flies on the target's horizontal line (|y_uav − y_target| ≤ ``tol_m``).

    Args:
        t_s: (N,) times (s).
        uav_y_m: (N,) the UAV's y (m).
        target_y_m: (N,) the target's y (m).
        tol_m: the largest |offset| that counts as on the line (m).

    Returns:
        The :class:`SameLine`.
    """
    t = np.asarray(t_s, dtype=float)
    off = np.asarray(uav_y_m, dtype=float) - np.asarray(target_y_m, dtype=float)
    inside = np.abs(off) <= tol_m
    since = None
    if inside[-1]:
        outside = np.flatnonzero(~inside)
        since = float(t[outside[-1] + 1]) if len(outside) else float(t[0])
    return SameLine(float(uav_y_m[-1]), float(target_y_m[-1]), float(off[-1]), since)


def first_within(t_s: np.ndarray, distance_m: np.ndarray, range_m: float | None) -> Extremum | None:
    """The first sample at which a distance is within a range (a detection range; None: the first sample).

    Args:
        t_s: (N,) times (s).
        distance_m: (N,) the distance (m).
        range_m: the range (m), or None for an unlimited one.

    Returns:
        The :class:`Extremum` of that sample, or None when the distance never comes within the range.
    """
    d = np.asarray(distance_m, dtype=float)
    if range_m is None:
        return Extremum(0, float(np.asarray(t_s)[0]), float(d[0]))
    hit = np.flatnonzero(d <= range_m)
    if not len(hit):
        return None
    k = int(hit[0])
    return Extremum(k, float(np.asarray(t_s)[k]), float(d[k]))


def blocks_passed(rects: Sequence[Rect], x_m: float) -> int:
    """Forbidden rectangles entirely behind a UAV flying toward +x (their far edge below ``x_m``).

    Args:
        rects: the rectangles.
        x_m: the UAV's x (m).

    Returns:
        How many.
    """
    return sum(1 for r in rects if r.max_m[0] < x_m)


def path_deviation_m(xy_m: np.ndarray, path_xy_m: np.ndarray) -> np.ndarray:
    """Distance from each point to a polyline (the nearest point of any of its segments).

    Args:
        xy_m: (N, 2) the points (m).
        path_xy_m: (M, 2) the polyline (m), M ≥ 1.

    Returns:
        (N,) the distances (m).
    """
    p = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    q = np.asarray(path_xy_m, dtype=float).reshape(-1, 2)
    if len(q) == 1:
        return np.hypot(*(p - q[0]).T)
    a, b = q[:-1], q[1:]
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    out = np.empty(len(p))
    step = max(1, 2_000_000 // len(a))
    for k in range(0, len(p), step):
        pk = p[k:k + step, None, :]                                        # (n, 1, 2)
        s = np.clip(np.einsum("nmj,mj->nm", pk - a, ab) / L2, 0.0, 1.0)    # (n, M-1)
        near = a + s[..., None] * ab
        out[k:k + step] = np.min(np.hypot(*(pk - near).transpose(2, 0, 1)), axis=1)
    return out


def turn_away(t_s: np.ndarray, xy_m: np.ndarray, roll_ref_deg: np.ndarray, base_t_s: np.ndarray,
              base_xy_m: np.ndarray, base_roll_ref_deg: np.ndarray, after_s: float, *, path_tol_m: float = 10.0,
              roll_tol_deg: float = 5.0, decimate: int = 5) -> TurnAway:
    """When and where the flight departs from a reference run (the same scenario without the intruder).

    Two times: the *reaction* (the roll reference first differs from the reference run's at the same time by more
    than ``roll_tol_deg``: the planner's new plan reaches the command) and the *turn away* (the flown path first
    leaves the reference run's flown path by more than ``path_tol_m``). Both at or after ``after_s`` (the
    detection time); the two runs share the noise seed, so they are identical until the planner reacts.

    Args:
        t_s: (N,) the run's times (s).
        xy_m: (N, 2) its flown positions (m).
        roll_ref_deg: (N,) its roll reference (deg).
        base_t_s: (M,) the reference run's times (s).
        base_xy_m: (M, 2) its positions (m).
        base_roll_ref_deg: (M,) its roll reference (deg).
        after_s: look from this time on (s).
        path_tol_m: the path tolerance (m).
        roll_tol_deg: the roll-reference tolerance (deg).
        decimate: use every ``decimate``-th sample of the reference path as the polyline (the path is smooth).

    Returns:
        The :class:`TurnAway`.
    """
    t = np.asarray(t_s, dtype=float)
    bt = np.asarray(base_t_s, dtype=float)
    xy = np.asarray(xy_m, dtype=float)
    bxy = np.asarray(base_xy_m, dtype=float)
    late = t >= after_s - 1e-9
    # the roll reference at the same time in the reference run (it may end earlier: compare where both exist)
    both = late & (t <= bt[-1] + 1e-9)
    broll = np.interp(t[both], bt, np.asarray(base_roll_ref_deg, dtype=float))
    diff = np.flatnonzero(np.abs(np.asarray(roll_ref_deg, dtype=float)[both] - broll) > roll_tol_deg)
    reaction = float(t[both][diff[0]]) if len(diff) else None

    poly = np.vstack([bxy[::max(1, decimate)], bxy[-1:]])
    idx = np.flatnonzero(late)
    dev = path_deviation_m(xy[idx], poly)
    max_dev = float(dev.max()) if len(dev) else 0.0
    out = np.flatnonzero(dev > path_tol_m)
    if not len(out):
        return TurnAway(reaction, None, None, None, None, max_dev)
    k = int(idx[out[0]])
    # the side: the sign of the cross product of the reference path's direction at its nearest point with the
    # offset of the UAV from it
    j = int(np.argmin(np.hypot(*(bxy - xy[k]).T)))
    j0, j1 = max(0, j - 1), min(len(bxy) - 1, j + 1)
    d = bxy[j1] - bxy[j0]
    off = xy[k] - bxy[j]
    cross = d[0] * off[1] - d[1] * off[0]
    # x right, y up (the paper's figures): positive cross = counter-clockwise = to the left
    return TurnAway(reaction, float(t[k]), float(xy[k, 0]), float(xy[k, 1]), "left" if cross > 0 else "right",
                    max_dev)


def case3_story(result, baseline, range_m: float | None = None, intruder: int = 0) -> Case3Story:
    """Paper Fig. 12 measured on a run: detection, turn away, separation, clearance, time to target.

    Args:
        result: the run (a :class:`~uavcosim.io.results.SimResult`).
        baseline: the same scenario flown without intruders (``replace(sc, intruders=())``), same plant and seed.
        range_m: the detection range (m; None: ``result.scenario.planner.detection_range_m``).
        intruder: the intruder's index.

    Returns:
        The :class:`Case3Story`.
    """
    ch, b = result.channels, baseline.channels
    rng = result.scenario.planner.detection_range_m if range_m is None else range_m
    sep = np.asarray(ch[f"intruder{intruder}_separation_m"], dtype=float)
    det = first_within(ch["t_s"], sep, rng)
    xy = np.column_stack([ch["x_m"], ch["y_m"]])
    after = det.t_s if det is not None else float(ch["t_s"][-1])
    turn = turn_away(ch["t_s"], xy, ch["roll_ref_deg"], b["t_s"], np.column_stack([b["x_m"], b["y_m"]]),
                     b["roll_ref_deg"], after)
    s = result.summary
    return Case3Story(
        detection_t_s=None if det is None else det.t_s,
        detection_x_m=None if det is None else float(xy[det.index, 0]),
        detection_y_m=None if det is None else float(xy[det.index, 1]),
        blocks_passed=None if det is None else blocks_passed(result.scenario.forbidden, float(xy[det.index, 0])),
        turn=turn, min_separation=minimum_at(ch["t_s"], sep), min_clearance_m=s.min_forbidden_clearance_m,
        time_to_target_s=s.time_to_target_s, planner_failures=int(s.planner_failures))


def back_and_forth(distance_m: np.ndarray, min_swing_m: float) -> int:
    """How often a distance to the destination turns from falling to rising by at least ``min_swing_m`` (paper
    Fig. 13: "move back and forth around the obstacle").

    Counts the retreats: each time the distance rises ``min_swing_m`` above its lowest value since the start or
    the end of the last retreat. A retreat ends when the distance falls ``min_swing_m`` below its highest value
    during the retreat.

    Args:
        distance_m: (N,) the distance to the destination (m).
        min_swing_m: the smallest rise that counts (m).

    Returns:
        The number of retreats (0 for a distance that only falls, within ``min_swing_m``).
    """
    count = 0
    low, high = math.inf, -math.inf
    retreating = False
    for v in np.asarray(distance_m, dtype=float):
        if retreating:
            high = max(high, v)
            if v <= high - min_swing_m:
                retreating, low = False, v
            continue
        low = min(low, v)
        if v >= low + min_swing_m:
            count += 1
            retreating, high = True, v
    return count


def closest_approach(p0_m: Sequence[float], v0_mps: Sequence[float], q0_m: Sequence[float],
                     w0_mps: Sequence[float]) -> tuple[float, float]:
    """The closest approach of two points moving at constant velocity (the unavoided course, Sec. 3.1 Eq. 7-9).

    Args:
        p0_m: (2,) the first point's position at t = 0 (m).
        v0_mps: (2,) its velocity (m/s).
        q0_m: (2,) the second point's position (m).
        w0_mps: (2,) its velocity (m/s).

    Returns:
        (the time of closest approach, ≥ 0 (s); the distance then (m)).
    """
    d = np.asarray(q0_m, dtype=float) - np.asarray(p0_m, dtype=float)
    vr = np.asarray(w0_mps, dtype=float) - np.asarray(v0_mps, dtype=float)
    vv = float(vr @ vr)
    t = 0.0 if vv < 1e-18 else max(0.0, -float(d @ vr) / vv)
    return t, float(np.hypot(*(d + t * vr)))


def rectangles_crossed(a_m: Sequence[float], b_m: Sequence[float], rects: Sequence[Rect], step_m: float = 1.0
                       ) -> int:
    """How many rectangles the straight segment from ``a_m`` to ``b_m`` enters.

    Args:
        a_m: (2,) start (m).
        b_m: (2,) end (m).
        rects: the rectangles.
        step_m: the sampling step along the segment (m).

    Returns:
        The number of rectangles with a sample inside (or on the edge).
    """
    a, b = np.asarray(a_m, dtype=float), np.asarray(b_m, dtype=float)
    n = max(2, int(math.ceil(np.hypot(*(b - a)) / step_m)) + 1)
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    return sum(1 for r in rects if bool((rect_clearance((r,), pts) <= 0.0).any()))


def intercept_time_s(p0_m: Sequence[float], speed_mps: float, target_m: Sequence[float],
                     target_vel_mps: Sequence[float], capture_radius_m: float = 0.0) -> float | None:
    """The earliest time a vehicle at ``speed_mps`` flying straight from ``p0_m`` can come within
    ``capture_radius_m`` of a target moving at constant velocity (a lower bound on the time to target).

    Args:
        p0_m: (2,) the vehicle's start (m).
        speed_mps: its speed (m/s).
        target_m: (2,) the target at t = 0 (m).
        target_vel_mps: (2,) the target's velocity (m/s).
        capture_radius_m: the capture radius (m).

    Returns:
        The time (s), or None when the target cannot be caught.
    """
    d = np.asarray(target_m, dtype=float) - np.asarray(p0_m, dtype=float)
    w = np.asarray(target_vel_mps, dtype=float)
    # |d + w t| = V t + r  ->  (w.w - V^2) t^2 + 2 (d.w - V r) t + (d.d - r^2) = 0
    a = float(w @ w) - speed_mps ** 2
    bq = 2.0 * (float(d @ w) - speed_mps * capture_radius_m)
    c = float(d @ d) - capture_radius_m ** 2
    if c <= 0.0:
        return 0.0
    if abs(a) < 1e-12:
        return -c / bq if bq < 0 else None
    disc = bq * bq - 4 * a * c
    if disc < 0:
        return None
    roots = sorted(((-bq - math.sqrt(disc)) / (2 * a), (-bq + math.sqrt(disc)) / (2 * a)))
    pos = [r for r in roots if r >= 0.0]
    return pos[0] if pos else None


def max_abs_rate_per_s(t_s: np.ndarray, angle_deg: np.ndarray, *, window_s: float = 0.0, unwrap: bool = True
                       ) -> float:
    """The largest |d angle / dt| of a sampled angle (deg/s), e.g. the reference's yaw rate.

    With ``window_s`` > 0 the rate is the mean over each window, (a(t + w) − a(t)) / w: a reference rebuilt at a
    replan from the measured (noisy) heading steps by a fraction of a degree within one tick, which a per-sample
    difference turns into a spurious rate of many degrees per second.

    Args:
        t_s: (N,) times (s).
        angle_deg: (N,) the angle (deg).
        window_s: the averaging window (s); 0 for sample-to-sample differences.
        unwrap: unwrap the angle first (a heading).

    Returns:
        The largest rate magnitude (deg/s); 0 with fewer than two samples (or a window longer than the record).
    """
    a = np.asarray(angle_deg, dtype=float)
    if unwrap:
        a = np.degrees(np.unwrap(np.radians(a)))
    t = np.asarray(t_s, dtype=float)
    if window_s > 0.0:
        start = t[t <= t[-1] - window_s + 1e-9]
        if not len(start):
            return 0.0
        return float(np.max(np.abs(np.interp(start + window_s, t, a) - np.interp(start, t, a))) / window_s)
    dt = np.diff(t)
    ok = dt > 0
    return float(np.max(np.abs(np.diff(a)[ok] / dt[ok]))) if ok.any() else 0.0


def yaw_rate_limit_deg_s(speed_mps: float, max_roll_deg: float) -> float:
    """The yaw rate of a coordinated turn at the roll limit, ψ̇_max = g tan φ_max / V (Eq. 25 solved for ψ̇).

    Args:
        speed_mps: the airspeed V (m/s).
        max_roll_deg: the roll limit (deg).

    Returns:
        ψ̇_max (deg/s).
    """
    return math.degrees(G_MPS2 * math.tan(math.radians(max_roll_deg)) / speed_mps)


def loglog_slope(sizes: Sequence[float], times: Sequence[float]) -> float:
    """The slope of log(time) against log(size): 1 for a cost linear in the size, growing without bound for an
    exponential one.

    Args:
        sizes: the problem sizes (e.g. cells × layers).
        times: the times (any unit).

    Returns:
        The least-squares slope.

    Raises:
        ValueError: fewer than two sizes.
    """
    if len(sizes) < 2:
        raise ValueError("loglog_slope: at least two sizes")
    return float(np.polyfit(np.log(np.asarray(sizes, dtype=float)), np.log(np.asarray(times, dtype=float)), 1)[0])


def solver_times_ms(model: str, sides: Sequence[int] = (25, 50, 100), repeats: int = 3) -> list[tuple[int, float]]:
    """The best-of-``repeats`` solve time of the planner's MDP on square grids (``uavcosim bench planner``'s
    worlds: :func:`~uavcosim.bench.planner.bench_model` for the paper model, the replan scenario's kinematic MDP
    for the kinematic model), layers :func:`~uavcosim.bench.planner.layers_for`.

    Args:
        model: ``"paper"`` or ``"kinematic"``.
        sides: the grid sides (cells).
        repeats: timed solves per size (after one untimed solve that compiles).

    Returns:
        [(cells × layers, ms)] per side.

    Raises:
        ValueError: an unknown model.
    """
    from uavcosim.bench.planner import _replan_scenario, bench_model, layers_for

    out = []
    for side in sides:
        layers = layers_for(side)
        if model == "paper":
            from uavcosim.planner.mdp import solve_fast

            m = bench_model(side, layers)

            def solve(m=m):
                return solve_fast(m)
        elif model == "kinematic":
            from uavcosim.planner.api import Planner
            from uavcosim.planner.kinematic import solve_kinematic

            sc = _replan_scenario(side, layers, "kinematic")
            planner = Planner(sc)
            ext = side * sc.grid.cell_m
            _, km = planner._kinematic_world(0.0, planner.static, np.array([[0.9 * ext, 0.5 * ext]]),
                                             np.array([[-30.0, 0.0]]), np.array(sc.target.position_m),
                                             np.array([0.0, 6.0]), np.zeros(1))
            km.masks()

            def solve(km=km):
                return solve_kinematic(km)
        else:
            raise ValueError(f"solver_times_ms: unknown model {model!r}")
        solve()
        best = math.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            solve()
            best = min(best, (time.perf_counter() - t0) * 1e3)
        out.append((side * side * layers, best))
    return out


def grid_path_demand(waypoints_m: np.ndarray, speed_mps: float, layer_s: float, t_s: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The roll and yaw rate a raw grid path demands (Fig. 10's black line): the polyline flown at ``speed_mps``,
    each corner's heading change spread evenly over one layer (``layer_s``, the paper's basic action) centred on
    the corner, roll atan(V ψ̇ / g) (Eq. 25).

    Args:
        waypoints_m: (N, 2) the path's points (m), from its start.
        speed_mps: V (m/s).
        layer_s: the time of one layer (s).
        t_s: (n,) times from the path's start (s).

    Returns:
        (roll rad, yaw rate rad/s), each (n,).
    """
    d = np.diff(np.asarray(waypoints_m, dtype=float), axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    keep = seg > 1e-9
    d, seg = d[keep], seg[keep]
    th = np.arctan2(d[:, 1], d[:, 0])
    dpsi = (np.diff(th) + math.pi) % (2 * math.pi) - math.pi
    t_corner = np.cumsum(seg)[:-1] / speed_mps
    t_s = np.asarray(t_s, dtype=float)
    rate = np.zeros_like(t_s)
    for tc, dp in zip(t_corner, dpsi, strict=True):
        rate[np.abs(t_s - tc) < 0.5 * layer_s] += dp / layer_s
    return np.arctan(speed_mps * rate / G_MPS2), rate


def fig10_histories(sc, waypoints_m: np.ndarray, dt_s: float = 0.01
                    ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Fig. 10's three histories along one plan from the scenario's start (level): the raw grid path
    (:func:`grid_path_demand`), the paper reference and the guidance reference, both built at the reference roll
    limit (``controller.reference_max_roll_deg``).

    Args:
        sc: the scenario (its speed, start, layer time and reference roll limit).
        waypoints_m: (N, 2) the plan's points (m).
        dt_s: sample time (s).

    Returns:
        ``{"raw grid path" | "paper reference" | "guidance reference": (t s, roll rad, yaw rate rad/s)}``.
    """
    from uavcosim.planner.flatness import ReferenceStart, build_reference
    from uavcosim.planner.paper_reference import build_paper_reference

    V = sc.uav.speed_mps
    lim = math.radians(sc.controller.reference_max_roll_deg)
    (x0, y0), h0 = sc.uav.position_m, sc.uav.heading_rad
    start = ReferenceStart(float(x0), float(y0), float(h0), 0.0, 0.0, 0.0)
    wp = np.asarray(waypoints_m, dtype=float)
    t_path = float(np.sum(np.hypot(*np.diff(wp, axis=0).T))) / V
    t = np.arange(0.0, t_path + 10.0, dt_s)
    out = {"raw grid path": (t, *grid_path_demand(wp, V, sc.planner.step_s, t))}
    for name, ref in (("paper reference", build_paper_reference(wp, 0.0, start, V, lim)),
                      ("guidance reference", build_reference(wp, 0.0, start, V, lim))):
        s = ref.sample_many(t)
        out[name] = (t, s.roll_rad, s.yaw_rate_rps)
    return out
