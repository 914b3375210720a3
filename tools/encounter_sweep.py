#!/usr/bin/env python3
"""Manoeuvring-intruder sweep (issue 10): fly the same generated encounters under several planner configurations.

Every encounter conflicts by construction: an intruder whose closest approach with the straight-flying UAV is
inside the safety distance changes course 5-20 s before that closest approach, after a course on which the
constant-velocity prediction showed no conflict (``uavcosim.encounters``, ``docs/encounter-sweep.md``).
Each encounter is flown under each configuration; the minimum separation is recomputed from the logged
channels against the intruder's true track (a disagreement with the run's summary is flagged), and the
outcomes are tabulated per configuration.

    python tools/encounter_sweep.py --n 60 --seed 1 --plant simplified --configs all --out sweep.json
    python tools/encounter_sweep.py --n 10 --seed 1 --configs paper --turns     # turns: needs the turn schema

Configurations: ``paper`` (planner.model = "paper"; other keys at the schema defaults), ``kinematic`` (model
"kinematic" with turning_intruders, keep_side and the least-risk fallback on), and the kinematic model with
one of these switched off: ``kin-no-turning``, ``kin-no-keep-side``, ``kin-hold`` (fallback = "hold").
``--configs`` picks them: ``all``, ``kinematic`` (the kinematic model and its three ablations), ``paper``, or
``kinematic-only`` (the kinematic model alone, for a quick re-measurement).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from uavcosim import simulate
from uavcosim.encounters import TURN_RATE_KEY, EncounterParams, flight_metrics, generate
from uavcosim.plants import plant_kinds
from uavcosim.scenario import ScenarioError, parse_scenario

NMAC_M = 30.0
"""Near mid-air collision threshold (m), about 100 ft."""
SEP_TOLERANCE_M = 0.5
"""Largest accepted difference (m) between the recomputed and the summary's minimum separation."""

_KIN = {"model": "kinematic", "turning_intruders": True, "keep_side": True, "fallback": "least-risk"}
CONFIGS: dict[str, dict[str, Any]] = {
    "paper": {"model": "paper"},
    "kinematic": dict(_KIN),
    "kin-no-turning": {**_KIN, "turning_intruders": False},
    "kin-no-keep-side": {**_KIN, "keep_side": False},
    "kin-hold": {**_KIN, "fallback": "hold"},
}
"""Planner keys ([planner] of the scenario) of each configuration."""
CONFIG_SETS = {"all": list(CONFIGS), "kinematic": [c for c in CONFIGS if c != "paper"], "paper": ["paper"],
               "kinematic-only": ["kinematic"]}
OPTIONAL_SUMMARY_KEYS = ("roll_reversals_in_conflict", "fallback_s")
"""Summary fields read when the loop provides them (``getattr(summary, name, None)``)."""


class TurnSchemaMissing(RuntimeError):
    """The scenario schema does not accept turn manoeuvres (``turn_rate_deg_s``) yet."""


def with_config(doc: dict[str, Any], config: str) -> dict[str, Any]:
    """A copy of an encounter document with the configuration's planner keys."""
    out = dict(doc)
    out["planner"] = {**doc.get("planner", {}), **CONFIGS[config]}
    return out


def fly(doc: dict[str, Any], config: str, plant: str, nmac_m: float = NMAC_M) -> dict[str, Any]:
    """Fly one encounter under one configuration; returns its row (metrics recomputed from the channels)."""
    d = with_config(doc, config)
    try:
        sc = parse_scenario(d, source=d.get("name", "encounter"))
    except ScenarioError as e:
        if TURN_RATE_KEY in str(e):
            raise TurnSchemaMissing(str(e)) from None
        raise
    t0 = time.perf_counter()
    res = simulate(sc, plant=plant, progress=False)
    wall = time.perf_counter() - t0
    s = res.summary
    m = flight_metrics(d, res.channels, nmac_m=nmac_m)
    summary_sep = s.min_intruder_separation_m
    check = "ok"
    if m["min_sep_m"] is not None and (summary_sep is None or abs(m["min_sep_m"] - summary_sep) > SEP_TOLERANCE_M):
        check = "mismatch"
    row = {"config": config, "outcome": s.outcome, "reached": s.outcome == "reached_target",
           **m, "summary_min_sep_m": summary_sep, "sep_check": check,
           "collision_free": s.collision_free, "planner_failures": s.planner_failures, "replans": s.replans,
           "time_to_target_s": s.time_to_target_s, "sim_time_s": s.sim_time_s, "wall_s": wall}
    for key in OPTIONAL_SUMMARY_KEYS:
        row[key] = getattr(s, key, None)
    return row


def run_sweep(params: EncounterParams, seed: int, n: int, plant: str, configs: Sequence[str],
              log: Callable[[str], None] | None = None, start: int = 0) -> list[dict[str, Any]]:
    """Fly encounters ``start`` .. ``start + n - 1`` of ``seed`` under each configuration; one row per run."""
    rows: list[dict[str, Any]] = []
    for k in range(start, start + n):
        enc = generate(params, seed, k)
        inf = enc.info
        geo = {"k": k, "lead_s": inf.lead_s, "t_cpa_s": inf.t_cpa_s, "miss_distance_m": inf.miss_distance_m,
               "crossing_angle_deg": inf.crossing_angle_deg, "course_change_deg": inf.course_change_deg,
               "turn_rate_deg_s": inf.turn_rate_deg_s, "closing_speed_mps": inf.closing_speed_mps,
               "unavoided_min_sep_m": inf.unavoided_min_sep_m, "has_block": inf.has_block}
        for c in configs:
            try:
                row = fly(enc.document, c, plant)
            except TurnSchemaMissing:
                raise
            except Exception as e:  # a failing run is recorded, never stops the sweep
                row = {"config": c, "outcome": f"error: {type(e).__name__}: {e}", "reached": False,
                       "min_sep_m": None, "lost_separation": False, "nmac": False, "incursion": False,
                       "sep_check": "error", "wall_s": 0.0}
            row = {**geo, **row}
            rows.append(row)
            if log is not None and (row["sep_check"] != "ok" or row["lost_separation"] or row["incursion"]
                                    or not row["reached"]):
                log(f"k={k:<3} {c:<17} {row['outcome']}, min sep {_f(row.get('min_sep_m'))} m "
                    f"(summary {_f(row.get('summary_min_sep_m'))}), clearance {_f(row.get('min_clearance_m'))}, "
                    f"planner failures {row.get('planner_failures')}, sep check {row['sep_check']}")
    return rows


def _f(v: Any, nd: int = 1) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


def _mean(vals: list[Any]) -> float | None:
    v = [x for x in vals if x is not None]
    return statistics.fmean(v) if v else None


def aggregate(rows: list[dict[str, Any]], configs: Sequence[str]) -> list[dict[str, Any]]:
    """One summary per configuration."""
    out = []
    for c in configs:
        rs = [r for r in rows if r["config"] == c]
        seps = [r["min_sep_m"] for r in rs if r.get("min_sep_m") is not None]
        walls = [r["wall_s"] for r in rs]
        out.append({
            "config": c, "n": len(rs),
            "lost_separation": sum(r["lost_separation"] for r in rs), "nmac": sum(r["nmac"] for r in rs),
            "reached": sum(r["reached"] for r in rs), "incursions": sum(r["incursion"] for r in rs),
            "errors": sum(str(r["outcome"]).startswith("error") for r in rs),
            "sep_mismatches": sum(r["sep_check"] == "mismatch" for r in rs),
            "median_min_sep_m": statistics.median(seps) if seps else None, "min_min_sep_m": min(seps, default=None),
            "mean_planner_failures": _mean([r.get("planner_failures") for r in rs]),
            "mean_roll_reversals_in_conflict": _mean([r.get("roll_reversals_in_conflict") for r in rs]),
            "mean_roll_reversals_est": _mean([r.get("roll_reversals_est") for r in rs]),
            "mean_fallback_s": _mean([r.get("fallback_s") for r in rs]),
            "wall_s": sum(walls), "wall_per_encounter_s": statistics.fmean(walls) if walls else None,
        })
    return out


def _signature(r: dict[str, Any]) -> tuple:
    return (r["outcome"], None if r.get("min_sep_m") is None else round(r["min_sep_m"], 6), r.get("replans"),
            r.get("planner_failures"), r.get("time_to_target_s"))


def no_effect_notes(rows: list[dict[str, Any]], configs: Sequence[str]) -> list[str]:
    """Configurations whose every run is identical to the paper's (or, for an ablation, the kinematic one's)."""
    by = {c: {r["k"]: _signature(r) for r in rows if r["config"] == c} for c in configs}
    notes = []
    for c in configs:
        if c == "paper":
            continue
        for ref in ("paper", "kinematic"):
            if ref == c or ref not in by or not by[c]:
                continue
            if by[c] == by[ref]:
                keys = ", ".join(f"{k}={v!r}" for k, v in CONFIGS[c].items() if CONFIGS[ref].get(k) != v)
                notes.append(f"note: '{c}' flew exactly as '{ref}' on all {len(by[c])} encounters: "
                             f"{keys} seems to have no effect in this checkout (not wired yet?)")
                break
    return notes


def markdown_table(agg: list[dict[str, Any]], safety_m: float, nmac_m: float = NMAC_M) -> str:
    head = (f"| config | lost sep. (< {safety_m:g} m) | NMAC (< {nmac_m:g} m) | reached | incursions "
            "| min sep. median / min (m) | planner failures (mean) | roll reversals in conflict (summary / est.) "
            "| fallback s (mean) | wall s (total, per enc.) |")
    lines = [head, "|" + " --- |" * 10]
    for a in agg:
        n = a["n"]
        extra = []
        if a["errors"]:
            extra.append(f"{a['errors']} errors")
        if a["sep_mismatches"]:
            extra.append(f"{a['sep_mismatches']} sep. mismatches")
        name = a["config"] + (f" ({', '.join(extra)})" if extra else "")
        lines.append(
            f"| {name} | {a['lost_separation']}/{n} | {a['nmac']}/{n} | {a['reached']}/{n} | {a['incursions']}/{n} "
            f"| {_f(a['median_min_sep_m'])} / {_f(a['min_min_sep_m'])} | {_f(a['mean_planner_failures'], 2)} "
            f"| {_f(a['mean_roll_reversals_in_conflict'], 2)} / {_f(a['mean_roll_reversals_est'], 2)} "
            f"| {_f(a['mean_fallback_s'], 2)} | {a['wall_s']:.1f}, {_f(a['wall_per_encounter_s'], 2)} |")
    return "\n".join(lines)


def _clean(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    return v


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=60, help="encounters (default 60)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--start", type=int, default=0, help="first encounter index k (default 0)")
    ap.add_argument("--plant", choices=plant_kinds(standalone=True), default="simplified")
    ap.add_argument("--configs", choices=list(CONFIG_SETS), default="all")
    ap.add_argument("--turns", action="store_true", help="course changes as constant-rate turns (turn_rate_deg_s)")
    ap.add_argument("--clutter", action="store_true", help="one forbidden rectangle near the UAV's line")
    ap.add_argument("--out", help="write the rows and the table as JSON")
    ap.add_argument("--quiet", action="store_true", help="no per-run lines for lost separation and failures")
    args = ap.parse_args(argv)

    params = EncounterParams(turns=args.turns, clutter=args.clutter)
    configs = CONFIG_SETS[args.configs]
    cmd = "python tools/encounter_sweep.py " + " ".join(sys.argv[1:] if argv is None else argv)
    date = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    t0 = time.perf_counter()
    try:
        rows = run_sweep(params, args.seed, args.n, args.plant, configs, log=None if args.quiet else print,
                         start=args.start)
    except TurnSchemaMissing as e:
        print(f"--turns: this checkout's scenario schema does not accept turn manoeuvres "
              f"(intruders[k].maneuvers[m].{TURN_RATE_KEY}) yet: {e}", file=sys.stderr)
        return 2
    total = time.perf_counter() - t0
    agg = aggregate(rows, configs)
    notes = no_effect_notes(rows, configs)
    table = markdown_table(agg, params.safety_distance_m)
    print(f"\n`{cmd}` ({date}; {args.plant} plant; encounters {args.start}..{args.start + args.n - 1} of seed "
          f"{args.seed}; {'turns' if args.turns else 'velocity jumps'}{'; clutter' if args.clutter else ''}; "
          f"{total:.0f} s)\n")
    print(table)
    for line in notes:
        print(line)
    if any(a["sep_mismatches"] for a in agg):
        print("warning: the recomputed minimum separation disagrees with the summary's on some runs "
              "(sep_check = mismatch in the rows)")
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(_clean({"command": cmd, "date": date, "plant": args.plant, "seed": args.seed, "n": args.n,
                              "start": args.start, "configs": {c: CONFIGS[c] for c in configs},
                              "params": params.to_dict(), "nmac_m": NMAC_M, "wall_s": total, "table": agg,
                              "notes": notes, "rows": rows}), fh, indent=1)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
