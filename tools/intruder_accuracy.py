#!/usr/bin/env python3
"""Measure the intruder turn-rate estimator: steady error and time to converge after a turn starts.

An intruder at 30 m/s flies straight for 10 s, then turns at ω; the tracker observes it at 10 Hz with Gaussian
noise on the course of the measured velocity and on the position. Per (ω, noise, window), over ``--seeds``
noise seeds: the largest steady error (from 10 + window + 1 s to 60 s), the standard deviation of the estimate
there, and the worst time from the turn's start after which the estimate stays within 10 % of ω (0.1°/s for
ω = 0). Prints a Markdown table (docs/intruder-prediction.md).

    python tools/intruder_accuracy.py --seeds 20
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from uavcosim.planner.intruders import IntruderTracker
from uavcosim.scenario import IntruderSpec, Maneuver
from uavcosim.world import intruder_state

ONSET_S, END_S, DT_S = 10.0, 60.0, 0.1


def run(w_deg: float, course_deg: float, pos_m: float, window_s: float, seed: int) -> tuple[float, float, float]:
    """(max steady error deg/s, steady std deg/s, time to converge s) of one noisy run."""
    rng = np.random.default_rng(seed)
    spec = IntruderSpec((0.0, 0.0), (30.0, 0.0), (Maneuver(ONSET_S, None, w_deg),))
    ts = np.arange(0.0, END_S, DT_S)
    pos, vel = intruder_state(spec, ts)
    tracker = IntruderTracker(1, window_s)
    est = np.empty(len(ts))
    for n, (t, p, v) in enumerate(zip(ts, pos, vel, strict=True)):
        c = math.atan2(v[1], v[0]) + math.radians(course_deg) * rng.standard_normal()
        tracker.observe(t, (p + pos_m * rng.standard_normal(2))[None], 30.0 * np.array([[math.cos(c), math.sin(c)]]))
        est[n] = math.degrees(tracker.turn_rates_rps()[0])
    steady = est[ts >= ONSET_S + window_s + 1.0] - w_deg
    tol = max(0.1 * abs(w_deg), 0.1)
    bad = np.flatnonzero((ts >= ONSET_S) & (np.abs(est - w_deg) > tol))
    t_conv = (ts[bad[-1]] + DT_S - ONSET_S) if len(bad) else 0.0
    return float(np.abs(steady).max()), float(steady.std()), float(t_conv)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    print("| true ω (°/s) | course noise (°) | position noise (m) | window (s) | max steady error (°/s) "
          "| steady std (°/s) | time to within 10 % (s, worst) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for w in (0.0, 3.0, 6.0, 10.0, 25.0):
        for course, pos in ((0.0, 0.0), (0.1, 1.0), (0.5, 1.0)):
            for window in (2.0, 4.0):
                rs = [run(w, course, pos, window, s) for s in range(args.seeds)]
                err = max(r[0] for r in rs)
                std = float(np.mean([r[1] for r in rs]))
                conv = max(r[2] for r in rs)
                conv_s = "-" if w == 0.0 else f"{conv:.1f}"
                print(f"| {w:g} | {course:g} | {pos:g} | {window:g} | {err:.3f} | {std:.3f} | {conv_s} |")


if __name__ == "__main__":
    main()
