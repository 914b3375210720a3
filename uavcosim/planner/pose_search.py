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

from uavcosim.planner.intruders import predict_tracks
from uavcosim.planner.occupancy import ARC_MAX_TURN_RAD

__all__ = ["SearchResult", "search_path", "intruder_tracks"]


@dataclass(frozen=True)
class SearchResult:
    """A :func:`search_path` answer.

    Attributes:
        found: Whether a path reaches the target disc.
        points_m: (n, 2) the path's points (m), at most ``check_m`` apart, from the start; (0, 2) when none.
        length_m: The path's length (m; inf when none).
        expanded: Poses expanded (the search's cost).
        exhausted: Whether the search stopped on its expansion budget rather than on an answer.
    """

    found: bool
    points_m: np.ndarray
    length_m: float
    expanded: int
    exhausted: bool


def intruder_tracks(pos_m: np.ndarray, vel_mps: np.ndarray, turn_rps: np.ndarray | None,
                    times_s: np.ndarray) -> np.ndarray | None:
    """The predicted intruder positions a search checks: (T, M, 2) m at ``times_s`` (s from now), a column per
    intruder along its constant-velocity line (Eq. 7) and one more per turning intruder along its arc (rolled out
    after :data:`~uavcosim.planner.occupancy.ARC_MAX_TURN_RAD`, as the MDP's occupancy); None without intruders.

    Args:
        pos_m: (K, 2) positions now (m); ``vel_mps`` (K, 2) velocities (m/s).
        turn_rps: (K,) estimated turn rates (rad/s) or None.
        times_s: (T,) times from now (s).
    """
    p = np.asarray(pos_m, dtype=float).reshape(-1, 2)
    if not len(p):
        return None
    v = np.asarray(vel_mps, dtype=float).reshape(-1, 2)
    tau = np.asarray(times_s, dtype=float).reshape(-1)
    tracks = p[None, :, :] + tau[:, None, None] * v[None, :, :]
    if turn_rps is not None and np.any(np.asarray(turn_rps) != 0.0):
        w = np.asarray(turn_rps, dtype=float).reshape(-1)
        k = np.flatnonzero(w != 0.0)
        tracks = np.concatenate([tracks, predict_tracks(p[k], v[k], w[k], tau, max_turn_rad=ARC_MAX_TURN_RAD)], axis=1)
    return tracks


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
    """A* over (x, y, heading) bins. Returns (goal node or -1, nodes' x, y, heading, parent, expanded, exhausted);
    the goal node's arc ends where it first enters the target disc."""
    ds = radius * 2.0 * math.pi / n_head
    two_pi = 2.0 * math.pi
    res = ds / bins_per_step
    dpsi = two_pi / n_head
    nx = int((hi_x - lo_x) / res) + 1
    ny = int((hi_y - lo_y) / res) + 1
    best = np.full((nx, ny, n_head), np.inf, np.float32)
    cap = 1 << 14
    px = np.empty(cap)
    py = np.empty(cap)
    pp = np.empty(cap)
    pg = np.empty(cap)
    par = np.empty(cap, np.int64)
    hf = np.empty(cap)
    hi = np.empty(cap, np.int64)
    n_sub = max(1, int(math.ceil(ds / check)))
    r2 = r_cap * r_cap
    rs2 = r_safe * r_safe
    px[0], py[0], pp[0], pg[0], par[0] = x0, y0, psi0, 0.0, -1
    n_nodes = 1
    if not (_free(x0, y0, rects, lo_x, lo_y, hi_x, hi_y)):
        return -1, px[:1], py[:1], pp[:1], par[:1], 0, False
    if (x0 - tx) ** 2 + (y0 - ty) ** 2 <= r2:
        return 0, px[:1], py[:1], pp[:1], par[:1], 0, False
    n_heap = 0
    _heap_push(hf, hi, n_heap, max(0.0, math.hypot(x0 - tx, y0 - ty) - r_cap), 0)
    n_heap = 1
    expanded = 0
    while n_heap > 0:
        f, node = _heap_pop(hf, hi, n_heap)
        n_heap -= 1
        x, y, p, g = px[node], py[node], pp[node], pg[node]
        bi = int((x - lo_x) / res)
        bj = int((y - lo_y) / res)
        bh = int(round((p - psi0) / dpsi)) % n_head
        if node > 0 and g > best[bi, bj, bh] + 1e-2:   # float32 bins: a stale entry, not a rounding
            continue
        expanded += 1
        if expanded > budget:
            return -1, px[:n_nodes], py[:n_nodes], pp[:n_nodes], par[:n_nodes], expanded, True
        for a in range(3):
            k = (a - 1.0) / radius
            ok = True
            reached = False
            xe, ye, pe = x, y, p
            u = 0.0
            for s in range(1, n_sub + 1):
                u = ds * s / n_sub
                xe, ye, pe = _pose_at(x, y, p, k, u)
                if not _free(xe, ye, rects, lo_x, lo_y, hi_x, hi_y) or \
                        not _clear_of_intruders(xe, ye, (g + u) / speed, tracks, dt, rs2):
                    ok = False
                    break
                if (xe - tx) ** 2 + (ye - ty) ** 2 <= r2:
                    reached = True
                    break
            if not ok:
                continue
            ge = g + u
            if not reached:
                i = int((xe - lo_x) / res)
                j = int((ye - lo_y) / res)
                hb = int(round((pe - psi0) / dpsi)) % n_head
                if ge > best[i, j, hb] - 1e-2:   # not shorter by a centimetre: float32 bins round up as often as down
                    continue
                best[i, j, hb] = ge
            if n_nodes == px.shape[0]:
                n2 = 2 * n_nodes
                px2, py2, pp2, pg2, par2 = np.empty(n2), np.empty(n2), np.empty(n2), np.empty(n2), \
                    np.empty(n2, np.int64)
                px2[:n_nodes], py2[:n_nodes], pp2[:n_nodes], pg2[:n_nodes], par2[:n_nodes] = px, py, pp, pg, par
                px, py, pp, pg, par = px2, py2, pp2, pg2, par2
                hf2, hi2 = np.empty(n2), np.empty(n2, np.int64)
                hf2[:n_heap], hi2[:n_heap] = hf[:n_heap], hi[:n_heap]
                hf, hi = hf2, hi2
            px[n_nodes], py[n_nodes], pp[n_nodes], pg[n_nodes], par[n_nodes] = xe, ye, pe, ge, node
            if reached:
                return n_nodes, px[:n_nodes + 1], py[:n_nodes + 1], pp[:n_nodes + 1], par[:n_nodes + 1], \
                    expanded, False
            _heap_push(hf, hi, n_heap, ge + max(0.0, math.hypot(xe - tx, ye - ty) - r_cap), n_nodes)
            n_heap += 1
            n_nodes += 1
    return -1, px[:n_nodes], py[:n_nodes], pp[:n_nodes], par[:n_nodes], expanded, False


def search_path(start_xy: np.ndarray, yaw_rad: float, target_xy: np.ndarray, capture_m: float, radius_m: float,
                rects: np.ndarray, bounds_m: tuple[float, float, float, float], *, speed_mps: float,
                tracks_m: np.ndarray | None = None, track_dt_s: float = 0.25, safety_m: float = 0.0,
                headings: int = 72, check_m: float = 2.0, bins_per_step: float = 4.0,
                budget: int = 2_000_000) -> SearchResult:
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
            bins lose the extreme (hardest-turning) poses (at 1.5 a wall 124 m ahead, which a hard turn clears
            from 135 m on, was found unavoidable up to 135 m; at 4 up to 124 m), finer ones cost time and memory
            (a float32 per bin).
        budget: Most poses expanded before the search gives up (``exhausted``).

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
    x0, y0 = (float(c) for c in np.asarray(start_xy, dtype=float).reshape(2))
    tx, ty = (float(c) for c in np.asarray(target_xy, dtype=float).reshape(2))
    goal, px, py, pp, par, expanded, exhausted = _search(
        x0, y0, float(yaw_rad), tx, ty, float(capture_m), float(radius_m), rects, lo_x, lo_y, hi_x, hi_y,
        int(headings), float(check_m), float(speed_mps), tracks, float(track_dt_s), float(safety_m), int(budget),
        float(bins_per_step))
    if goal < 0:
        return SearchResult(False, np.zeros((0, 2)), math.inf, int(expanded), bool(exhausted))
    chain = []
    n = int(goal)
    while n >= 0:
        chain.append(n)
        n = int(par[n])
    chain.reverse()
    ds = radius_m * 2.0 * math.pi / headings
    pts = [np.array([x0, y0])]
    length = 0.0
    for a, b in zip(chain[:-1], chain[1:], strict=True):
        # the arc from node a to node b: its curvature from the heading change, its length from the step
        dpsi = math.remainder(pp[b] - pp[a], 2.0 * math.pi)
        seg = ds
        if b == goal:   # the last arc may stop early, where it enters the target disc
            seg = _arc_length_to(px[a], py[a], pp[a], px[b], py[b], dpsi, ds, radius_m)
        k = 0.0 if abs(dpsi) < 1e-9 else math.copysign(1.0 / radius_m, dpsi)
        n_sub = max(1, math.ceil(seg / check_m))
        for s in range(1, n_sub + 1):
            x, y, _ = _pose_at(px[a], py[a], pp[a], k, seg * s / n_sub)
            pts.append(np.array([x, y]))
        length += seg
    return SearchResult(True, np.array(pts), length, int(expanded), False)


def _arc_length_to(xa, ya, pa, xb, yb, dpsi, ds, radius_m):
    """Length of the arc from pose a that ends at (xb, yb): the chord for a straight arc, R |dpsi| for a turn."""
    if abs(dpsi) < 1e-9:
        return math.hypot(xb - xa, yb - ya)
    return min(ds, radius_m * abs(dpsi))
