"""Closed-loop benchmark: the whole loop (planner + reference + controller + JSBSim) against bare JSBSim.

For each case, in one run (best of 5, loop and bare interleaved): the closed loop's wall time and real-time
factor, and the wall time of bare JSBSim
stepping of the same aircraft for the same simulated duration at the same rate (``JSBSimPlant.bare_steps``,
no Python per step beyond the call). Both exclude the setup (loading the model, initial conditions, trim),
which the loop reports separately as ``setup``. The ratio of the two is what the loop adds; both are measured
in the same process, interleaved, so machine noise affects both alike. Reported as ratios, never asserted in
tests.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

from uavcosim.plants.base import InitialCondition
from uavcosim.scenario import load_scenario, replace

__all__ = ["run_loop_bench", "LOOP_CASES"]

ROOT = Path(__file__).resolve().parents[1]
LOOP_CASES = ("case1_static", "case2_tracking", "case3_cluttered", "local_minimum")


def _bare_seconds(sc, sim_time_s: float) -> float:
    from uavcosim.sim import PlantKind, make_plant

    with make_plant(PlantKind.JSBSIM, sc) as p:
        p.reset(InitialCondition(sc.uav.position_m[0], sc.uav.position_m[1], sc.uav.heading_rad, sc.uav.speed_mps,
                                 sc.uav.altitude_m))
        n = int(round(sim_time_s * sc.plant.rate_hz))
        t0 = time.perf_counter()
        p.bare_steps(n)
        return time.perf_counter() - t0


def run_loop_bench(out_json: str | Path, quick: bool = False, repeats: int = 5) -> list[dict]:
    """Time every case ``repeats`` times, loop and bare interleaved; the ratio is of the best (minimum) times,
    the usual estimate of a computation's own cost on a noisy machine (medians are reported too). Writes the
    rows to ``out_json`` and prints a table."""
    from uavcosim.sim import simulate

    rows = []
    for case in LOOP_CASES:
        sc = load_scenario(ROOT / "scenarios" / f"{case}.toml")
        if quick:
            sc = replace(sc, duration_s=5.0)
        loops, bares, results = [], [], []
        for _ in range(1 if quick else repeats):
            r = simulate(sc, plant="jsbsim", progress=False)
            results.append(r)
            loops.append(r.summary.wall_time_s - r.summary.wall_time_breakdown_s["setup"])
            bares.append(_bare_seconds(sc, r.summary.sim_time_s))
        loop, bare = min(loops), min(bares)
        s = results[loops.index(loop)].summary
        rows.append({"case": case, "outcome": s.outcome, "sim_time_s": s.sim_time_s, "loop_wall_s": round(loop, 4),
                     "realtime_factor": round(s.sim_time_s / loop, 1),
                     "realtime_factor_with_setup": round(s.sim_time_s / (loop + s.wall_time_breakdown_s["setup"]), 1),
                     "bare_jsbsim_wall_s": round(bare, 4),
                     "loop_over_bare": round(loop / bare, 2),
                     "median_loop_over_bare": round(statistics.median(loops) / statistics.median(bares), 2),
                     "repeats": len(loops), "replans": s.replans,
                     "mean_replan_ms": round(s.mean_replan_ms, 3), "wall_time_breakdown_s": s.wall_time_breakdown_s})
    Path(out_json).parent.mkdir(parents=True, exist_ok=True)
    Path(out_json).write_text(json.dumps(rows, indent=2) + "\n")
    print(f"{'case':<18}{'sim s':>8}{'loop s':>9}{'x real time':>13}{'bare s':>9}{'loop/bare':>11}{'(median)':>10}"
          "  breakdown of the best loop (s)")
    for r in rows:
        b = ", ".join(f"{k} {v:.3f}" for k, v in r["wall_time_breakdown_s"].items())
        print(f"{r['case']:<18}{r['sim_time_s']:>8.1f}{r['loop_wall_s']:>9.3f}{r['realtime_factor']:>13.0f}"
              f"{r['bare_jsbsim_wall_s']:>9.3f}{r['loop_over_bare']:>11.2f}{r['median_loop_over_bare']:>10.2f}  {b}")
    return rows
