"""What a run measured: the summary of a closed-loop run from its channels (``summary.json``), and the roll
reference's sign reversals (issue 10's consistency count)."""

from __future__ import annotations

import math

import numpy as np

from uavcosim.io.results import Outcome, Summary
from uavcosim.scenario import Scenario
from uavcosim.world import rect_clearance

__all__ = ["ROLL_REVERSAL_DEADBAND_DEG", "roll_reversals", "summarise"]

ROLL_REVERSAL_DEADBAND_DEG = 2.0
"""A roll-reference reversal counts only between signs beyond this magnitude (deg): noise around 0 is not one."""


def roll_reversals(roll_ref_deg: np.ndarray, active: np.ndarray, deadband_deg: float = ROLL_REVERSAL_DEADBAND_DEG
                   ) -> int:
    """Sign reversals of the roll reference while ``active``.

    A reversal is a change of sign between two samples beyond +-``deadband_deg``, counted only within one stretch
    of active samples.

    Args:
        roll_ref_deg: (N,) roll reference (deg).
        active: (N,) bool, the samples that count (an intruder in conflict).
        deadband_deg: magnitude (deg) below which a sample has no sign.

    Returns:
        The number of reversals.
    """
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


def summarise(sc: Scenario, ch: dict[str, np.ndarray], outcome: Outcome, reason: str, t_reached: float | None,
              plant_name: str, aircraft: str, replan_ms: list[float], wall: dict[str, float], wall_s: float,
              failures: int, n_intr: int, flags: np.ndarray) -> Summary:
    """The :class:`~uavcosim.io.results.Summary` of a run.

    Args:
        sc: the scenario flown.
        ch: the run's channels (``SimResult.channels``).
        outcome: how the run ended; ``reason`` says why when it did not reach the target.
        t_reached: capture time (s), or None.
        plant_name: the plant's registry name; ``aircraft`` its model.
        replan_ms: the wall time of every replan (ms).
        wall: wall time per part of the loop (s); ``wall_s`` the whole run's (s).
        failures: replans that found no path.
        n_intr: number of intruders.
        flags: (ticks, 3) bool per commanded tick: an intruder in conflict (Eq. 10), flying a fallback, flying the
            kinematic model's last-resort searched path.

    Returns:
        The summary.
    """
    xy = np.column_stack([ch["x_m"], ch["y_m"]])
    min_sep = None
    if n_intr:
        seps = [ch.get(f"intruder{j}_separation_m") for j in range(n_intr)]
        seps = [np.hypot(ch[f"intruder{j}_x_m"] - ch["x_m"], ch[f"intruder{j}_y_m"] - ch["y_m"]) if d is None else d
                for j, d in enumerate(seps)]
        min_sep = float(np.min(np.concatenate(seps)))
    clear = ch.get("forbidden_clearance_m")
    if clear is None and sc.forbidden:
        clear = rect_clearance(sc.forbidden, xy)
    min_clear = float(np.min(clear)) if sc.forbidden else None
    collision_free = (min_clear is None or min_clear >= 0.0) and (min_sep is None or
                                                                  min_sep >= sc.planner.safety_distance_m)
    roll_err = ch["roll_deg"] - ch["roll_ref_deg"]
    yaw_err = (ch["yaw_deg"] - ch["yaw_ref_deg"] + 180.0) % 360.0 - 180.0

    def amax(a: np.ndarray) -> float:
        """The largest magnitude; NaN (null in summary.json) when nothing was measured (an attitude plant's
        deflections are the autopilot's, not ours)."""
        a = a[np.isfinite(a)]
        return float(np.max(np.abs(a))) if a.size else math.nan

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
        search_s=float(np.count_nonzero(flags[:, 2])) / sc.controller.rate_hz,
    )


