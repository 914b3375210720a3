"""Closed-loop benchmark: the whole loop (planner + reference + controller + JSBSim) against bare JSBSim.

For each case, in one run (best of 5, loop and bare interleaved): the closed loop's wall time and real-time
factor, and the wall time of bare JSBSim
stepping of the same aircraft for the same simulated duration at the same rate (``JSBSimPlant.bare_steps``,
no Python per step beyond the call). Both exclude the setup (loading the model, initial conditions, trim),
which the loop reports separately as ``setup``. The ratio of the two is what the loop adds; both are measured
in the same process, interleaved, so machine noise affects both alike. Reported as ratios, never asserted in
tests.

Beside them, JSBSim's own time inside the loop (``JSBSimPlant.engine_wall_s``: the ``FGFDMExec.run()`` calls of
the loop's steps) over bare stepping: inside a loop the same steps cost more (the manoeuvre, and the loop's work
between the steps evicting JSBSim's code and data from the caches), so the loop over bare cannot fall below it.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

from uavcosim.plants.base import InitialCondition
from uavcosim.resources import scenario_path
from uavcosim.scenario import load_scenario, replace

__all__ = ["run_loop_bench", "reference_timing", "LOOP_CASES"]

LOOP_CASES = ("case1_static", "case2_tracking", "case3_cluttered", "local_minimum")


def _kept(plants: list, sc):
    """A JSBSim plant for ``sc``, kept in ``plants`` so that its ``engine_wall_s`` can be read after the run."""
    from uavcosim.plants import make_plant

    p = make_plant("jsbsim", sc)
    plants.append(p)
    return p


def _bare_seconds(sc, sim_time_s: float) -> float:
    from uavcosim.plants import make_plant

    with make_plant("jsbsim", sc) as p:
        p.reset(InitialCondition.of_scenario(sc))
        n = int(round(sim_time_s * sc.plant.rate_hz))
        t0 = time.perf_counter()
        p.bare_steps(n)
        return time.perf_counter() - t0


REFERENCE_BUDGET = {"build_ms": 5.0, "sample_us": 20.0}
"""Budgets of the flatness reference (built at every replan, sampled at 50 Hz): reported against, not asserted."""


def reference_timing(repeats: int = 20) -> dict[str, float]:
    """Best-of-``repeats`` wall time to build a flatness reference along a 100-waypoint zigzag of 45-deg turns
    (ms), and of one ``sample()`` (us, best of 5 x 4000). Moved here from the suite: a loaded machine is slow."""
    import math

    import numpy as np

    from uavcosim.planner.flatness import ReferenceStart, build_reference

    cell, pts, h, p = 30.0, [np.zeros(2)], 0, np.zeros(2)
    dirs = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]
    for n, turn in ((20, 1), (20, -1), (20, 1), (20, -1), (19, 0)):
        for _ in range(n):
            p = p + cell * np.array(dirs[h % 8], dtype=float)
            pts.append(p.copy())
        h += turn
    w = np.array(pts)
    start = ReferenceStart(0.0, 0.0, math.atan2(w[1, 1] - w[0, 1], w[1, 0] - w[0, 0]), 0.0, 0.0, 0.0)
    phi_max = math.radians(25.0)
    build_reference(w, 0.0, start, 30.0, phi_max)   # compile / load the numba cache
    builds = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ref = build_reference(w, 0.0, start, 30.0, phi_max)
        builds.append(time.perf_counter() - t0)
    samples = []
    for rep in range(5):
        t0 = time.perf_counter()
        for k in range(4000):
            ref.sample(rep + k * 0.005)
        samples.append((time.perf_counter() - t0) / 4000 * 1e6)
    return {"waypoints": len(w), "build_ms": min(builds) * 1e3, "sample_us": min(samples)}


def run_loop_bench(out_json: str | Path, quick: bool = False, repeats: int = 5) -> list[dict]:
    """Time every case ``repeats`` times, loop and bare interleaved; the ratio is of the best (minimum) times,
    the usual estimate of a computation's own cost on a noisy machine (medians are reported too). Writes the
    rows to ``out_json`` and prints a table."""
    from uavcosim.sim import simulate

    rows = []
    for case in LOOP_CASES:
        sc = load_scenario(scenario_path(case))
        if quick:
            sc = replace(sc, duration_s=5.0)
        loops, bares, results, engines = [], [], [], []
        for _ in range(1 if quick else repeats):
            plants = []
            r = simulate(sc, progress=False, plant_factory=lambda s_, plants=plants: _kept(plants, s_))
            results.append(r)
            loops.append(r.summary.wall_time_s - r.summary.wall_time_breakdown_s["setup"])
            engines.append(plants[0].engine_wall_s)
            bares.append(_bare_seconds(sc, r.summary.sim_time_s))
        loop, bare = min(loops), min(bares)
        best = loops.index(loop)
        s = results[best].summary
        rows.append({"case": case, "outcome": s.outcome, "sim_time_s": s.sim_time_s, "loop_wall_s": round(loop, 4),
                     "realtime_factor": round(s.sim_time_s / loop, 1),
                     "realtime_factor_with_setup": round(s.sim_time_s / (loop + s.wall_time_breakdown_s["setup"]), 1),
                     "bare_jsbsim_wall_s": round(bare, 4),
                     "loop_over_bare": round(loop / bare, 2),
                     "jsbsim_in_loop_s": round(engines[best], 4),
                     "jsbsim_in_loop_over_bare": round(engines[best] / bare, 2),
                     "median_loop_over_bare": round(statistics.median(loops) / statistics.median(bares), 2),
                     "repeats": len(loops), "replans": s.replans,
                     "mean_replan_ms": round(s.mean_replan_ms, 3), "wall_time_breakdown_s": s.wall_time_breakdown_s})
    Path(out_json).parent.mkdir(parents=True, exist_ok=True)
    Path(out_json).write_text(json.dumps(rows, indent=2) + "\n")
    print(f"{'case':<18}{'sim s':>8}{'loop s':>9}{'x real time':>13}{'bare s':>9}{'loop/bare':>11}{'(median)':>10}"
          f"{'JSBSim in loop/bare':>21}  breakdown of the best loop (s)")
    for r in rows:
        b = ", ".join(f"{k} {v:.3f}" for k, v in r["wall_time_breakdown_s"].items())
        print(f"{r['case']:<18}{r['sim_time_s']:>8.1f}{r['loop_wall_s']:>9.3f}{r['realtime_factor']:>13.0f}"
              f"{r['bare_jsbsim_wall_s']:>9.3f}{r['loop_over_bare']:>11.2f}{r['median_loop_over_bare']:>10.2f}"
              f"{r['jsbsim_in_loop_over_bare']:>21.2f}  {b}")
    ref = reference_timing(5 if quick else 20)
    print(f"flatness reference build {ref['build_ms']:.2f} ms ({ref['waypoints']} waypoints; budget "
          f"{REFERENCE_BUDGET['build_ms']:g} ms), sample {ref['sample_us']:.2f} us (budget "
          f"{REFERENCE_BUDGET['sample_us']:g} us)")
    return rows
