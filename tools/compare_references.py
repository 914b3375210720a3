#!/usr/bin/env python3
"""Fly every shipped scenario with both flatness references (``controller.reference = "guidance"`` and
``"paper"``, Sec. 3.4) on both plants and print a markdown table (``docs/flatness.md``).

    python tools/compare_references.py                       # planner.model = kinematic (the default)
    python tools/compare_references.py --model paper         # the paper's grid planner model
    python tools/compare_references.py --model kinematic paper --plants simplified

Columns: the run's outcome and collision freedom; the largest roll and yaw tracking errors (summary); the largest
aileron and rudder deflections (summary); the largest |roll| and |yaw rate| flown (from the logged true roll
and yaw, the yaw rate by central differences of the unwrapped yaw); the largest cross-track distance of the flown
path from the plan being flown (each position against the waypoints of the plan in force at that tick,
``uavcosim.planner.flatness.cross_track_m``); the smallest clearance from the forbidden regions and the smallest
separation from an intruder; the time to the target.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time

import numpy as np

from uavcosim import load_scenario, replace, simulate
from uavcosim.planner.flatness import cross_track_m
from uavcosim.resources import scenario_path

CASES = ("case1_static", "case2_tracking", "case3_cluttered", "local_minimum", "turning_intruder")
PLANTS = ("simplified", "jsbsim")
REFERENCES = ("guidance", "paper")

HEADER = ("| scenario | plant | model | reference | outcome | collision-free | max roll err (°) | max yaw err (°) "
          "| max aileron (°) | max rudder (°) | max roll (°) | max yaw rate (°/s) | max cross-track (m) "
          "| min clearance (m) | min separation (m) | t target (s) |")


def max_yaw_rate_dps(result) -> float:
    """Largest |yaw rate| (deg/s) flown: central differences of the unwrapped logged (true) yaw."""
    t = np.asarray(result["t_s"])
    yaw = np.unwrap(np.radians(np.asarray(result["yaw_deg"])))
    return float(np.degrees(np.max(np.abs(np.gradient(yaw, t)))))


def max_cross_track_m(result) -> float:
    """Largest distance (m) of the flown position from the waypoints of the plan in force at that tick."""
    t = np.asarray(result["t_s"])
    xy = np.column_stack([result["x_m"], result["y_m"]])
    plans = result.plans
    worst = 0.0
    for i, p in enumerate(plans):
        t_next = plans[i + 1].t_s if i + 1 < len(plans) else math.inf
        sel = (t >= p.t_s) & (t < t_next)
        if np.any(sel) and len(p.waypoints_m) >= 1:
            worst = max(worst, float(np.max(cross_track_m(xy[sel], np.asarray(p.waypoints_m)))))
    return worst


def _f(v, fmt=".1f") -> str:
    return "–" if v is None else format(v, fmt)


def row(case: str, plant: str, model: str, reference: str) -> str:
    """One table row: fly ``case`` on ``plant`` with ``planner.model = model`` and ``controller.reference``."""
    sc = replace(load_scenario(scenario_path(case)), **{"planner.model": model, "controller.reference": reference})
    r = simulate(sc, plant=plant, progress=False)
    s = r.summary
    out = s.outcome if s.outcome != "reached_target" else "reached"
    return (f"| {case} | {plant} | {model} | {reference} | {out} | {'yes' if s.collision_free else 'no'} "
            f"| {s.max_abs_roll_error_deg:.2f} | {s.max_abs_yaw_error_deg:.2f} | {s.max_abs_aileron_deg:.1f} "
            f"| {s.max_abs_rudder_deg:.1f} | {s.max_abs_roll_deg:.1f} | {max_yaw_rate_dps(r):.1f} "
            f"| {max_cross_track_m(r):.1f} | {_f(s.min_forbidden_clearance_m)} | {_f(s.min_intruder_separation_m)} "
            f"| {_f(s.time_to_target_s)} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", nargs="+", default=["kinematic"], choices=["kinematic", "paper"])
    ap.add_argument("--plants", nargs="+", default=list(PLANTS), choices=list(PLANTS))
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    args = ap.parse_args(argv)
    print(HEADER)
    print("|" + "---|" * (HEADER.count("|") - 1))
    t0 = time.perf_counter()
    for model, case, plant, ref in itertools.product(args.model, args.cases, args.plants, REFERENCES):
        print(row(case, plant, model, ref), flush=True)
    print(f"\n({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
