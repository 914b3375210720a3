#!/usr/bin/env python3
"""Fly every shipped scenario on both plants (default seeds, noise on) and print the tables of
docs/reproduction.md: the per-run summary and the seed-robustness sweep.

    python tools/reproduce.py                 # the summary table, both planner models
    python tools/reproduce.py --model paper   # one model only
    python tools/reproduce.py --seeds 20      # also seeds 1..20 per scenario, plant and model
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from uavcosim import load_scenario, replace, simulate
from uavcosim.resources import scenario_path

CASES = ("case1_static", "case2_tracking", "case3_cluttered", "local_minimum", "turning_intruder")
MODELS = ("paper", "kinematic")


def _f(v, fmt=".2f"):
    return "–" if v is None else format(v, fmt)


def summary_rows(models=MODELS) -> list[str]:
    rows = ["| run | model | outcome | collision free | min sep (m) (at t s) | min clearance (m) | t target (s) "
            "| max roll (°) | max aileron (°) | max rudder (°) | max roll err (°) | max yaw err (°) | max alt err (m) "
            "| max speed err (m/s) | replans | mean / max replan (ms) | × real time |",
            "|" + "---|" * 17]
    for plant, model, case in itertools.product(("simplified", "jsbsim"), models, CASES):
        if True:   # one level, as before the model loop
            sc = replace(load_scenario(scenario_path(case)), **{"planner.model": model})
            variants = [(case, sc)]
            if case == "local_minimum":
                variants.append((f"{case}, no backtracking", replace(sc, **{"planner.backtracking": False})))
            for label, s_ in variants:
                r = simulate(s_, plant=plant, progress=False)
                s = r.summary
                sep = "–"
                if s.min_intruder_separation_m is not None:
                    d = np.hypot(r["intruder0_x_m"] - r["x_m"], r["intruder0_y_m"] - r["y_m"])
                    sep = f"{s.min_intruder_separation_m:.1f} ({r['t_s'][int(np.argmin(d))]:.1f})"
                alt = _f(s.max_abs_altitude_error_m) if plant == "jsbsim" else "–"
                spd = _f(s.max_abs_speed_error_mps) if plant == "jsbsim" else "–"
                rows.append(
                    f"| {plant} {label} | {model} | {s.outcome} | {'yes' if s.collision_free else 'no'} | {sep} "
                    f"| {_f(s.min_forbidden_clearance_m, '.1f')} | {_f(s.time_to_target_s, '.1f')} "
                    f"| {s.max_abs_roll_deg:.1f} | {s.max_abs_aileron_deg:.2f} | {s.max_abs_rudder_deg:.2f} "
                    f"| {s.max_abs_roll_error_deg:.2f} | {s.max_abs_yaw_error_deg:.2f} | {alt} | {spd} | {s.replans} "
                    f"| {s.mean_replan_ms:.2f} / {s.max_replan_ms:.2f} | {s.realtime_factor:.0f} |")
    return rows


def seed_rows(n: int, models=MODELS) -> list[str]:
    rows = ["| plant | model | scenario | runs | reached, collision-free | min clearance (m) | min separation (m) "
            "| max roll (°) |",
            "|---|---|---|---|---|---|---|---|"]
    for plant, model, case in itertools.product(("simplified", "jsbsim"), models, CASES):
        if True:   # one level, as before the model loop
            sc = replace(load_scenario(scenario_path(case)), **{"planner.model": model})
            res = [simulate(replace(sc, seed=k), plant=plant, progress=False) for k in range(1, n + 1)]
            ok = sum(r.success for r in res)
            clears = [c for c in (r.summary.min_forbidden_clearance_m for r in res) if c is not None]
            clear = min(clears) if clears else None
            seps = [r.summary.min_intruder_separation_m for r in res if r.summary.min_intruder_separation_m is not None]
            roll = max(r.summary.max_abs_roll_deg for r in res)
            sep = _f(min(seps) if seps else None, ".1f")
            rows.append(f"| {plant} | {model} | {case} | {n} | {ok} | {_f(clear, '.1f')} | {sep} | {roll:.1f} |")
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=0, help="also sweep seeds 1..N")
    ap.add_argument("--model", choices=["both", *MODELS], default="both")
    args = ap.parse_args()
    models = MODELS if args.model == "both" else (args.model,)
    print("\n".join(summary_rows(models)))
    if args.seeds:
        print()
        print("\n".join(seed_rows(args.seeds, models)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
