"""A bank-limited path search over continuous poses (hybrid A*), clear of rectangles and of predicted intruder discs.

The kinematic MDP's lattice has eight headings and primitives that end on cell centres. Some places are out of its
reach although an aircraft can fly there: a pocket whose entry needs a 90° turn placed to within a cell, a one-cell
corridor along the grid's edge, a start close in front of a block from which no connector lands on a state with a
path. :func:`search_path` answers those: the shortest path from a pose to a target disc whose curvature never
exceeds 1/R, found by A* over continuous poses.

* Poses advance by exact arcs at three curvatures (−1/R, 0, 1/R). The arc length, R · 2π / ``headings``, turns the
  heading by exactly one heading bin. A shorter turning step would stay in its parent's heading bin and, 0.1 m
  beside the straight step, in its position bin too, and be pruned: the search could not turn.
* Each arc is checked every ``check_m`` or closer against the rectangles, the region's edge and, at the time the
  vehicle would be there (arc length / V from the start), every predicted intruder position within
  ``safety_m``.
* A pose is kept when it reaches its (x, y, heading) bin (side step / ``bins_per_step``; the heading exactly, as
  a whole number of turns) by a shorter path than any before it (best-cost pruning); the heuristic is the
  straight-line distance to the target disc.

Like every hybrid search it is not complete: a path that exists only through a bin that a shorter, dead-ended path
took first is missed. It is used twice: by the kinematic planner as its last resort before the least-risk fallback
(:mod:`uavcosim.planner.lattice_replanner`), and, without intruders and on the aircraft's roll limit, by
:func:`uavcosim.flyability.flyable`, which asks whether a scenario can be flown at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from uavcosim.planner.intruders import hypotheses
from uavcosim.planner.occupancy import ARC_MAX_TURN_RAD, ROLL_OUT_FAN_STEP_RAD, ROLL_OUT_FAN_WINDOW_S

__all__ = ["SearchResult", "search_path", "intruder_tracks", "inflate_rects"]


@dataclass(frozen=True)
class SearchResult:
    """A :func:`search_path` answer.

    Attributes:
        found: Whether a path reaches the target disc.
        points_m: (n, 2) the path's points (m), at most ``check_m`` apart, from the start; (0, 2) when none.
        length_m: The path's length (m; inf when none).
        expanded: Poses expanded (the search's cost).
        exhausted: Whether the search stopped on its expansion budget (or its region did not fit ``max_bins``)
            rather than on an answer.
        bins_per_step: The position bins per step it used (below the one asked for when the region was large).
    """

    found: bool
    points_m: np.ndarray
    length_m: float
    expanded: int
    exhausted: bool
    bins_per_step: float


def intruder_tracks(pos_m: np.ndarray, vel_mps: np.ndarray, turn_rps: np.ndarray | None,
                    times_s: np.ndarray) -> np.ndarray | None:
    """The predicted intruder positions a search checks: (T, M, 2) m at ``times_s`` (s from now), a column per
    intruder along its constant-velocity line (Eq. 7), one more per turning intruder along its arc (rolled out
    after :data:`~uavcosim.planner.occupancy.ARC_MAX_TURN_RAD`, as the MDP's occupancy), and its roll-outs in between
    over the next :data:`~uavcosim.planner.occupancy.ROLL_OUT_FAN_WINDOW_S`; None without intruders.
    (:func:`~uavcosim.planner.intruders.hypotheses`: every non-zero turn rate an arc, a rate above
    :data:`~uavcosim.planner.intruders.MIN_TURN_RATE_RPS` its roll-outs too.)

    Args:
        pos_m: (K, 2) positions now (m); ``vel_mps`` (K, 2) velocities (m/s).
        turn_rps: (K,) estimated turn rates (rad/s) or None.
        times_s: (T,) times from now (s).
    """
    p = np.asarray(pos_m, dtype=float).reshape(-1, 2)
    if not len(p):
        return None
    w = np.zeros(len(p)) if turn_rps is None else np.asarray(turn_rps, dtype=float).reshape(-1)
    return hypotheses(p, vel_mps, w, np.asarray(times_s, dtype=float).reshape(-1), min_turn_rps=0.0,
                      max_turn_rad=ARC_MAX_TURN_RAD, fan_step_rad=ROLL_OUT_FAN_STEP_RAD,
                      fan_window_s=ROLL_OUT_FAN_WINDOW_S).tracks_m


def inflate_rects(rects, margin_m: float) -> np.ndarray:
    """Forbidden rectangles as the (R, 4) ``[x_min, y_min, x_max, y_max]`` array :func:`search_path` takes, grown by
    ``margin_m`` (m) on every side."""
    return np.array([[r.min_m[0] - margin_m, r.min_m[1] - margin_m, r.max_m[0] + margin_m, r.max_m[1] + margin_m]
                     for r in rects], dtype=float).reshape(-1, 4)


@njit(cache=True)
def _free(x, y, rects, lo_x, lo_y, hi_x, hi_y):
    if x < lo_x or y < lo_y or x > hi_x or y > hi_y:
        return False
    for k in range(rects.shape[0]):
        if rects[k, 0] <= x <= rects[k, 2] and rects[k, 1] <= y <= rects[k, 3]:
            return False
    return True


@njit(cache=True)
def _clear_of_intruders(x, y, t, tracks, dt, r2):
    n_t = tracks.shape[0]
    if n_t == 0:
        return True
    k = int(t / dt + 0.5)
    if k >= n_t:
        return True
    for m in range(tracks.shape[1]):
        if (x - tracks[k, m, 0]) ** 2 + (y - tracks[k, m, 1]) ** 2 < r2:
            return False
    return True


@njit(cache=True)
def _pose_at(x, y, p, k, u):
    if k == 0.0:
        return x + u * math.cos(p), y + u * math.sin(p), p
    pe = p + k * u
    return x + (math.sin(pe) - math.sin(p)) / k, y + (math.cos(p) - math.cos(pe)) / k, pe


@njit(cache=True)
def _heap_push(hf, hi, n, f, i):
    c = n
    hf[c] = f
    hi[c] = i
    while c > 0:
        par = (c - 1) // 2
        if hf[par] <= hf[c]:
            break
        hf[par], hf[c] = hf[c], hf[par]
        hi[par], hi[c] = hi[c], hi[par]
        c = par


@njit(cache=True)
def _heap_pop(hf, hi, n):
    f, i = hf[0], hi[0]
    n -= 1
    hf[0], hi[0] = hf[n], hi[n]
    c = 0
    while True:
        a = 2 * c + 1
        if a >= n:
            break
        b = a + 1
        m = b if b < n and hf[b] < hf[a] else a
        if hf[c] <= hf[m]:
            break
        hf[c], hf[m] = hf[m], hf[c]
        hi[c], hi[m] = hi[m], hi[c]
        c = m
    return f, i


@njit(cache=True)
def _search(x0, y0, psi0, tx, ty, r_cap, radius, rects, lo_x, lo_y, hi_x, hi_y, n_head, check, speed,
            tracks, dt, r_safe, budget, bins_per_step):
    """A* over (x, y, heading) bins. Returns (goal node or -1, the last arc's length, the nodes' x, y, heading turns
    from the start, parent; expanded, exhausted): a node's heading is psi0 + turns * 2 pi / n_head exactly, its path
    length steps * ds; the goal node's arc ends where it first enters the target disc."""
    ds = radius * 2.0 * math.pi / n_head
    res = ds / bins_per_step
    nx = int((hi_x - lo_x) / res) + 1
    ny = int((hi_y - lo_y) / res) + 1
    best = np.full((nx, ny, n_head), np.inf, np.float32)
    max_nodes = 3 * budget + 2
    cap = min(1 << 14, max_nodes)
    qx = np.empty(cap)
    qy = np.empty(cap)
    qk = np.empty(cap, np.int32)     # heading: whole turns of 2 pi / n_head from psi0
    qs = np.empty(cap, np.int32)     # path length: whole steps of ds
    par = np.empty(cap, np.int32)
    hf = np.empty(cap)
    hi = np.empty(cap, np.int32)
    n_sub = max(1, int(math.ceil(ds / check)))
    r2 = r_cap * r_cap
    rs2 = r_safe * r_safe
    dpsi = 2.0 * math.pi / n_head
    qx[0], qy[0], qk[0], qs[0], par[0] = x0, y0, 0, 0, -1
    n_nodes = 1
    if not (_free(x0, y0, rects, lo_x, lo_y, hi_x, hi_y)):
        return -1, 0.0, qx[:1], qy[:1], qk[:1], par[:1], 0, False
    if (x0 - tx) ** 2 + (y0 - ty) ** 2 <= r2:
        return 0, 0.0, qx[:1], qy[:1], qk[:1], par[:1], 0, False
    _heap_push(hf, hi, 0, max(0.0, math.hypot(x0 - tx, y0 - ty) - r_cap), 0)
    n_heap = 1
    expanded = 0
    while n_heap > 0:
        f, node = _heap_pop(hf, hi, n_heap)
        n_heap -= 1
        x, y, kk, g = qx[node], qy[node], qk[node], qs[node] * ds
        if node > 0 and g > best[int((x - lo_x) / res), int((y - lo_y) / res), kk % n_head] + 1e-2:
            continue   # a stale entry (float32 bins: not a rounding)
        expanded += 1
        if expanded > budget:
            return -1, 0.0, qx[:n_nodes], qy[:n_nodes], qk[:n_nodes], par[:n_nodes], expanded, True
        p = psi0 + kk * dpsi
        for a in range(3):
            k = (a - 1.0) / radius
            ok = True
            reached = False
            xe, ye = x, y
            u = 0.0
            for s in range(1, n_sub + 1):
                u = ds * s / n_sub
                xe, ye, _ = _pose_at(x, y, p, k, u)
                if not _free(xe, ye, rects, lo_x, lo_y, hi_x, hi_y) or \
                        not _clear_of_intruders(xe, ye, (g + u) / speed, tracks, dt, rs2):
                    ok = False
                    break
                if (xe - tx) ** 2 + (ye - ty) ** 2 <= r2:
                    reached = True
                    break
            if not ok:
                continue
            ke = kk + a - 1
            if not reached:
                ge = g + ds
                i = int((xe - lo_x) / res)
                j = int((ye - lo_y) / res)
                if ge > best[i, j, ke % n_head] - 1e-2:   # not shorter by 1 cm (float32 rounds up as often as down)
                    continue
                best[i, j, ke % n_head] = ge
            if n_nodes == qx.shape[0]:
                n2 = min(2 * n_nodes, max_nodes)
                qx2, qy2, qk2, qs2, par2 = np.empty(n2), np.empty(n2), np.empty(n2, np.int32), \
                    np.empty(n2, np.int32), np.empty(n2, np.int32)
                qx2[:n_nodes], qy2[:n_nodes], qk2[:n_nodes], qs2[:n_nodes], par2[:n_nodes] = qx, qy, qk, qs, par
                qx, qy, qk, qs, par = qx2, qy2, qk2, qs2, par2
                hf2, hi2 = np.empty(n2), np.empty(n2, np.int32)
                hf2[:n_heap], hi2[:n_heap] = hf[:n_heap], hi[:n_heap]
                hf, hi = hf2, hi2
            qx[n_nodes], qy[n_nodes], qk[n_nodes], qs[n_nodes], par[n_nodes] = xe, ye, ke, qs[node] + 1, node
            if reached:
                return n_nodes, u, qx[:n_nodes + 1], qy[:n_nodes + 1], qk[:n_nodes + 1], par[:n_nodes + 1], \
                    expanded, False
            _heap_push(hf, hi, n_heap, g + ds + max(0.0, math.hypot(xe - tx, ye - ty) - r_cap), n_nodes)
            n_heap += 1
            n_nodes += 1
    return -1, 0.0, qx[:n_nodes], qy[:n_nodes], qk[:n_nodes], par[:n_nodes], expanded, False


def search_path(start_xy: np.ndarray, yaw_rad: float, target_xy: np.ndarray, capture_m: float, radius_m: float,
                rects: np.ndarray, bounds_m: tuple[float, float, float, float], *, speed_mps: float,
                tracks_m: np.ndarray | None = None, track_dt_s: float = 0.25, safety_m: float = 0.0,
                headings: int = 72, check_m: float = 2.0, bins_per_step: float = 4.0,
                max_bins: int = 8_000_000, budget: int = 2_000_000) -> SearchResult:
    """The shortest path of curvature at most 1/``radius_m`` from a pose to a target disc (hybrid A*).

    Args:
        start_xy: Start position (m); ``yaw_rad`` start heading (rad, from +x toward +y).
        target_xy: Target position (m); ``capture_m`` the disc's radius (m).
        radius_m: The smallest turn radius (m).
        rects: (R, 4) obstacles ``[x_min, y_min, x_max, y_max]`` (m), already inflated by any margin wanted.
        bounds_m: ``(x_min, y_min, x_max, y_max)`` the region the path must stay in (m).
        speed_mps: Speed (m/s) along the path: a point s metres on is reached s / speed_mps seconds after the start.
        tracks_m: (T, M, 2) predicted intruder positions (m) at times 0, ``track_dt_s``, ... from the start (every
            intruder and hypothesis a column); beyond the last time none is checked. None: no intruders.
        safety_m: The distance (m) the path keeps from every predicted intruder position.
        headings: Heading bins per turn (at least 8).
        check_m: Largest spacing (m) of the points checked (and returned) along an arc.
        bins_per_step: Position bins per step length (a bin of 4.4 m for R = 200 m, 72 headings and 4). Poses
            that share a bin and heading are pruned to the shortest, which then stands for the others: coarser
            bins lose the extreme (hardest-turning) poses (a wall that a hard turn clears from 124.4 m ahead was
            found unavoidable up to 135 m at 1.5, with the headings then binned by rounding, and up to 124 m at
            4), finer ones cost time and memory (a float32 per bin).
        max_bins: Most (position, heading) bins (4 bytes each); a region that needs more at ``bins_per_step`` is
            binned more coarsely to fit (``SearchResult.bins_per_step``), and not searched (``exhausted``) when even
            1.5 bins per step do not fit.
        budget: Most poses expanded before the search gives up (``exhausted``); its nodes take 40 bytes each, at
            most three per expansion.

    Returns:
        The :class:`SearchResult`.

    Raises:
        ValueError: A non-positive radius, speed, capture radius or check spacing, fewer than 8 headings, empty
            bounds, or arrays of the wrong shape.
    """
    rects = np.asarray(rects, dtype=float).reshape(-1, 4)
    tracks = np.zeros((0, 0, 2)) if tracks_m is None else np.asarray(tracks_m, dtype=float)
    lo_x, lo_y, hi_x, hi_y = (float(b) for b in bounds_m)
    if not (radius_m > 0 and speed_mps > 0 and capture_m > 0 and check_m > 0 and headings >= 8 and track_dt_s > 0
            and bins_per_step >= 1.5 and hi_x > lo_x and hi_y > lo_y and tracks.ndim == 3 and tracks.shape[-1] == 2):
        raise ValueError(f"search_path: need positive radius, speed, capture radius, check spacing and track step, "
                         f"at least 8 headings, bins_per_step >= 1.5 (a step must leave its bin), non-empty bounds "
                         f"and (T, M, 2) tracks; got radius_m={radius_m}, bins_per_step={bins_per_step}, "
                         f"speed_mps={speed_mps}, capture_m={capture_m}, check_m={check_m}, headings={headings}, "
                         f"bounds_m={bounds_m}, tracks {tracks.shape}")
    ds = radius_m * 2.0 * math.pi / headings

    def n_bins(b: float) -> float:
        res = ds / b
        return (int((hi_x - lo_x) / res) + 1.0) * (int((hi_y - lo_y) / res) + 1.0) * headings

    bins = float(bins_per_step)
    if n_bins(bins) > max_bins:
        bins = ds * math.sqrt(max_bins / (headings * (hi_x - lo_x) * (hi_y - lo_y)))
        while bins >= 1.5 and n_bins(bins) > max_bins:
            bins *= 0.97
        if bins < 1.5:
            return SearchResult(False, np.zeros((0, 2)), math.inf, 0, True, bins)
    x0, y0 = (float(c) for c in np.asarray(start_xy, dtype=float).reshape(2))
    tx, ty = (float(c) for c in np.asarray(target_xy, dtype=float).reshape(2))
    goal, u_goal, px, py, pk, par, expanded, exhausted = _search(
        x0, y0, float(yaw_rad), tx, ty, float(capture_m), float(radius_m), rects, lo_x, lo_y, hi_x, hi_y,
        int(headings), float(check_m), float(speed_mps), tracks, float(track_dt_s), float(safety_m), int(budget),
        float(bins))
    if goal < 0:
        return SearchResult(False, np.zeros((0, 2)), math.inf, int(expanded), bool(exhausted), bins)
    chain = []
    n = int(goal)
    while n >= 0:
        chain.append(n)
        n = int(par[n])
    chain.reverse()
    dpsi = 2.0 * math.pi / headings
    pts = [np.array([x0, y0])]
    length = 0.0
    for a, b in zip(chain[:-1], chain[1:], strict=True):
        turn = int(pk[b]) - int(pk[a])           # -1, 0 or +1: the arc's curvature is turn / R
        seg = float(u_goal) if b == goal else ds  # the last arc stops where it enters the target disc
        n_sub = max(1, math.ceil(seg / check_m))
        p_a = float(yaw_rad) + int(pk[a]) * dpsi
        for s_ in range(1, n_sub + 1):
            x, y, _ = _pose_at(float(px[a]), float(py[a]), p_a, turn / radius_m, seg * s_ / n_sub)
            pts.append(np.array([x, y]))
        length += seg
    return SearchResult(True, np.array(pts), length, int(expanded), False, bins)

