"""Checks shared by the closed-loop tests, written independently of the code under test.

Everything here is recomputed from a run's logged channels (true, not noisy, positions and attitudes) and the
scenario's geometry, with plain Python / numpy; nothing calls ``uavcosim.world`` or ``uavcosim.sim`` helpers.
"""

from __future__ import annotations

import math

import numpy as np

from uavcosim.io.results import BASE_CHANNELS

TRACKING_BOUND_DEG = 3.0   # the paper's +-3 deg roll and yaw tracking
LIMIT_SLACK_DEG = 1e-9     # the saturation is exact up to rounding


def tracking_errors_deg(result) -> tuple[float, float]:
    """(max |roll - roll_ref|, max |wrapped yaw - yaw_ref|) over the run (deg)."""
    roll = np.asarray(result["roll_deg"]) - np.asarray(result["roll_ref_deg"])
    yaw = np.asarray(result["yaw_deg"]) - np.asarray(result["yaw_ref_deg"])
    yaw = np.array([math.remainder(float(v), 360.0) for v in yaw])
    return float(np.max(np.abs(roll))), float(np.max(np.abs(yaw)))


def tracks_within(result, bound_deg: float = TRACKING_BOUND_DEG) -> bool:
    """The tracking predicate of every closed-loop acceptance test."""
    roll, yaw = tracking_errors_deg(result)
    return roll <= bound_deg and yaw <= bound_deg


def deflections_within_limits(result) -> bool:
    """Aileron and rudder within the scenario's Eq. 6 limits at every tick."""
    c = result.scenario.controller
    return bool(np.all(np.abs(result["aileron_deg"]) <= c.max_aileron_deg + LIMIT_SLACK_DEG)
                and np.all(np.abs(result["rudder_deg"]) <= c.max_rudder_deg + LIMIT_SLACK_DEG))


def assert_closed_loop_bounds(result, bound_deg: float = TRACKING_BOUND_DEG) -> None:
    """Finite channels, deflections within limits, roll and yaw tracked within ``bound_deg``."""
    for name in BASE_CHANNELS:
        assert np.all(np.isfinite(result[name])), name
    c = result.scenario.controller
    assert deflections_within_limits(result), (np.max(np.abs(result["aileron_deg"])), c.max_aileron_deg,
                                               np.max(np.abs(result["rudder_deg"])), c.max_rudder_deg)
    roll, yaw = tracking_errors_deg(result)
    assert roll <= bound_deg and yaw <= bound_deg, (roll, yaw)


# ----------------------------------------------------------------------------- independent verdict


def signed_clearance_m(rect, x: float, y: float) -> float:
    """Distance from (x, y) to an axis-aligned rectangle; inside, minus the depth to its nearest edge."""
    (x0, y0), (x1, y1) = rect.min_m, rect.max_m
    if x0 <= x <= x1 and y0 <= y <= y1:
        return -min(x - x0, x1 - x, y - y0, y1 - y)
    dx = max(x0 - x, 0.0, x - x1)
    dy = max(y0 - y, 0.0, y - y1)
    return math.hypot(dx, dy)


def _leg(x, y, vx, vy, w, dt):
    """Position and velocity after ``dt`` s of a leg at turn rate ``w`` (rad/s, from +x toward +y): exact arcs."""
    if w == 0.0:
        return x + vx * dt, y + vy * dt, vx, vy
    s, c = math.sin(w * dt), math.cos(w * dt)
    return (x + (vx * s - vy * (1.0 - c)) / w, y + (vx * (1.0 - c) + vy * s) / w, c * vx - s * vy, s * vx + c * vy)


def intruder_xy(spec, t_s: float) -> tuple[float, float]:
    """Position of an intruder at ``t_s``, written apart from uavcosim.world: legs between maneuvers, each
    maneuver setting the velocity (when given) and the turn rate (straight when 0)."""
    x, y = spec.position_m
    vx, vy = spec.velocity_mps
    w, t_prev = 0.0, 0.0
    for m in spec.maneuvers:
        if m.at_s >= t_s:
            break
        x, y, vx, vy = _leg(x, y, vx, vy, w, m.at_s - t_prev)
        t_prev = m.at_s
        if m.velocity_mps is not None:
            vx, vy = m.velocity_mps
        w = math.radians(getattr(m, "turn_rate_deg_s", 0.0))
    x, y, _, _ = _leg(x, y, vx, vy, w, t_s - t_prev)
    return x, y


def expected_verdict(sc, t_s, x_m, y_m) -> tuple[float | None, float | None, bool]:
    """(min clearance to the forbidden rectangles, min separation to the intruders, collision_free) from the
    logged true positions and the scenario geometry."""
    clear = None
    if sc.forbidden:
        clear = min(signed_clearance_m(r, float(x), float(y)) for r in sc.forbidden for x, y in zip(x_m, y_m,
                                                                                                   strict=True))
    sep = None
    if sc.intruders:
        sep = min(math.dist(intruder_xy(it, float(t)), (float(x), float(y)))
                  for it in sc.intruders for t, x, y in zip(t_s, x_m, y_m, strict=True))
    free = (clear is None or clear >= 0.0) and (sep is None or sep >= sc.planner.safety_distance_m)
    return clear, sep, free


def plan_timing_errors_m(result, horizon_s: float = 20.0, surprises_s: tuple[float, ...] = ()) -> np.ndarray:
    """For each kinematic plan the loop flew: the largest distance (m) between the flown position and the plan's
    position at each whole second (a layer time) over the plan's first ``horizon_s``, both read from the records
    (``plan_points_m`` / ``plan_times_s``) and the logged channels, not from the planner. A plan made before one of
    the ``surprises_s`` (s; an intruder first detected, ``planner.detection_range_m``) is compared only up to it:
    from then on the vehicle flies plans made for a world its plan did not know."""
    t, x, y = result["t_s"], result["x_m"], result["y_m"]
    out = []
    for p in result.plans:
        if not p.timed:
            continue
        pt, pp = p.plan_times_s, p.plan_points_m
        end_s = min([p.t_s + horizon_s, t[-1], pt[-1]] + [s for s in surprises_s if s > p.t_s])
        lay = np.arange(math.ceil(p.t_s), end_s + 1e-9, 1.0)
        if not len(lay):
            continue
        d = np.hypot(np.interp(lay, pt, pp[:, 0]) - np.interp(lay, t, x),
                     np.interp(lay, pt, pp[:, 1]) - np.interp(lay, t, y))
        out.append(float(d.max()))
    return np.asarray(out)


def detection_times_s(result) -> tuple[float, ...]:
    """When each intruder first came within ``planner.detection_range_m`` of the true position (s); () with an
    unlimited range. The loop detects from the measured position, within the noise (~1 m) of these."""
    rng = result.scenario.planner.detection_range_m
    if rng is None:
        return ()
    t, out = result["t_s"], []
    for i in range(len(result.scenario.intruders)):
        near = np.hypot(result[f"intruder{i}_x_m"] - result["x_m"], result[f"intruder{i}_y_m"] - result["y_m"]) <= rng
        if near.any():
            out.append(float(t[int(np.argmax(near))]))
    return tuple(out)
