#!/usr/bin/env python3
"""Fly random cluttered scenarios and count outcomes: a quick robustness probe (not the campaign feature).

Each scenario: a grid of 30-60 x 20-50 cells, start in the first 15 % of x with a heading within +-60 deg of
+x, target in the last 25 %, 0-6 random rectangles between them, 0-2 intruders at 30 m/s in random directions.
Scenarios that fail validation (start or target in a rectangle, intruder too close) are drawn again.

Each row also says whether the scenario can be flown at all (``uavcosim.flyability.flyable``, a bank-limited path
search that knows nothing of the planner): ``flyable`` at the aircraft's roll limit (``controller.max_roll_deg``),
the rectangles themselves, the grid's edge 2R away, a roll-in of 0.5 s; ``flyable_at_reference`` at the planner's
own limits (``controller.reference_max_roll_deg``, the 5 m tracking margin, inside the grid, the connectors' roll-in
lead). ``--flyable-only`` draws a scenario that is not ``flyable`` again: no aircraft of that speed and bank could
avoid its blocks, so it tests no planner.

    python tools/random_sweep.py --n 60 --seed 5 --plant simplified
    python tools/random_sweep.py --n 60 --seed 5 --model kinematic --out runs/sweep_s5.json
    python tools/random_sweep.py --n 60 --seed 7 --flyable-only

``--model`` sets ``planner.model`` of every scenario (default: the scenario schema's default); ``--out`` writes the
command, the counts and one row per scenario as JSON.
"""

from __future__ import annotations

import argparse
import collections
import datetime
import json
import math
import sys
import time

import numpy as np

from uavcosim import replace, simulate
from uavcosim.flyability import flyable
from uavcosim.planner.flatness import DEFAULT_ROLL_SETTLING_S, omega_from_settling_time
from uavcosim.plants import plant_kinds
from uavcosim.scenario import PlannerModel, ScenarioError, parse_scenario

ROLL_IN_S = 0.5
"""The roll-in the ``flyable`` column allows (s): 60 deg/s to 30 deg of bank."""


def random_document(rng: np.random.Generator) -> dict:
    nx, ny = int(rng.integers(30, 60)), int(rng.integers(20, 50))
    w, h = nx * 30.0, ny * 30.0
    rects = []
    for _ in range(int(rng.integers(0, 7))):
        x0, y0 = float(rng.uniform(0.25 * w, 0.7 * w)), float(rng.uniform(0.0, h - 90.0))
        rects.append({"min_m": [x0, y0], "max_m": [x0 + float(rng.uniform(60, 200)), y0 + float(rng.uniform(60, 300))]})
    intruders = []
    for _ in range(int(rng.integers(0, 3))):
        ang = rng.uniform(0.0, 2.0 * np.pi)
        intruders.append({"position_m": [float(rng.uniform(0.4 * w, w)), float(rng.uniform(0.0, h))],
                          "velocity_mps": [30.0 * float(np.cos(ang)), 30.0 * float(np.sin(ang))]})
    return {"duration_s": 200.0, "seed": int(rng.integers(1, 1000)), "grid": {"size": [nx, ny]},
            "uav": {"position_m": [float(rng.uniform(30.0, 0.15 * w)), float(rng.uniform(60.0, h - 60.0))],
                    "heading_deg": float(rng.uniform(-60.0, 60.0))},
            "target": {"position_m": [float(rng.uniform(0.75 * w, w - 30.0)), float(rng.uniform(60.0, h - 60.0))]},
            "forbidden": rects, "intruders": intruders}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=60)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--plant", choices=plant_kinds(standalone=True), default="simplified")
    ap.add_argument("--model", choices=[m.value for m in PlannerModel], default=None,
                    help="planner.model of every scenario (default: the schema's default)")
    ap.add_argument("--out", help="write the counts and one row per scenario as JSON")
    ap.add_argument("--flyable-only", action="store_true",
                    help="draw again a scenario that no aircraft at its roll limit could fly (see above)")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    counts: collections.Counter = collections.Counter()
    rows: list[dict] = []
    t_start = time.perf_counter()
    done = 0
    skipped = 0
    while done < args.n:
        doc = random_document(rng)
        try:
            sc = parse_scenario(doc, source=f"random[{done}]")
        except ScenarioError:
            continue
        if args.model is not None:
            sc = replace(sc, **{"planner.model": PlannerModel(args.model)})
        v = sc.uav.speed_mps
        can = flyable(sc, lead_m=v * ROLL_IN_S / 2.0)
        if args.flyable_only and not can.reachable:
            skipped += 1
            continue
        can_ref = flyable(sc, roll_deg=sc.controller.reference_max_roll_deg, margin_m=5.0, outside_m=0.0,
                          lead_m=v * 2.0 / omega_from_settling_time(DEFAULT_ROLL_SETTLING_S))
        done += 1
        t0 = time.perf_counter()
        s = simulate(sc, plant=args.plant, progress=False).summary
        counts[(s.outcome, s.collision_free)] += 1
        rows.append({"index": done, "outcome": s.outcome, "collision_free": s.collision_free,
                     "flyable": can.reachable, "flyable_at_reference": can_ref.reachable,
                     "search_s": s.search_s,
                     "min_forbidden_clearance_m": s.min_forbidden_clearance_m,
                     "min_intruder_separation_m": s.min_intruder_separation_m,
                     "planner_failures": s.planner_failures, "replans": s.replans,
                     "time_to_target_s": s.time_to_target_s, "wall_s": time.perf_counter() - t0,
                     "document": doc})
        if not (s.outcome == "reached_target" and s.collision_free):
            print(f"#{done}: {s.outcome}, collision_free={s.collision_free}, clearance "
                  f"{s.min_forbidden_clearance_m}, separation {s.min_intruder_separation_m}, "
                  f"planner failures {s.planner_failures}, flyable {can.reachable}, at the reference limits "
                  f"{can_ref.reachable}")
    for (outcome, free), k in sorted(counts.items()):
        print(f"{outcome:<16} collision_free={str(free):<5} {k:>4} of {done}")
    n_fly = sum(r["flyable"] for r in rows)
    print(f"flyable {n_fly} of {done}; at the reference limits {sum(r['flyable_at_reference'] for r in rows)}"
          + (f"; {skipped} unflyable drawn again" if args.flyable_only else ""))
    if args.out:
        def clean(v):
            return None if isinstance(v, float) and not math.isfinite(v) else v
        out = {"command": "python tools/random_sweep.py " + " ".join(sys.argv[1:]),
               "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
               "n": args.n, "seed": args.seed, "plant": args.plant, "model": args.model,
               "flyable_only": args.flyable_only, "unflyable_drawn_again": skipped,
               "wall_s": time.perf_counter() - t_start,
               "counts": [{"outcome": o, "collision_free": f, "count": k} for (o, f), k in sorted(counts.items())],
               "rows": [{k: clean(v) for k, v in r.items()} for r in rows]}
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=1)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
