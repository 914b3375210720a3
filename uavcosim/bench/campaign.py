"""Campaign throughput benchmark (``uavcosim bench campaign``): encounters per minute on each plant, the scaling
from one worker process to two, where an encounter's time goes, and the loop's cost over bare JSBSim.

Everything is measured in one run, on the same encounters (the first ``n`` of ``campaign_smoke``, each flown with
avoidance on and off): a local pool of 1 process, then of 2, twice interleaved (the best rate of each), for each
plant. The rates include the pool's start
(spawning the processes, importing, loading the compiled kernels), as a user's campaign pays it; the per-encounter
breakdown comes from the loop's own wall-time accounting. Targets are reported beside the measurements, never
asserted in tests: the machines are shared and noisy.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
import time
from pathlib import Path
from typing import Any

__all__ = ["run_campaign_bench", "TARGETS"]

TARGETS = {"simplified_per_min": 2000.0, "jsbsim_per_min": 600.0, "efficiency_1_to_2": 0.85, "loop_over_bare": 2.0}
"""The campaign issue's throughput targets on a 2-core machine (60 s encounters, both arms)."""


def _rate(c: Any, workers: int) -> tuple[float, float, list[dict[str, Any]]]:
    from uavcosim.campaign.execute import run_campaign

    with tempfile.TemporaryDirectory(prefix="uavcosim-bench-") as d:
        t0 = time.perf_counter()
        recs, _ = run_campaign(c, d, workers=workers, progress=False, pool=True)
        wall = time.perf_counter() - t0
    return len(recs) / wall * 60.0, wall, recs


def run_campaign_bench(out_json: str | Path, quick: bool = False) -> dict[str, Any]:
    """Measure, print a table and write the rows to ``out_json``.

    Args:
        out_json: the JSON file.
        quick: 2 encounters per measurement and a 5 s loop case (a smoke test of the bench itself).

    Returns:
        The rows: per plant, encounters/min on 1 and 2 processes, the efficiency from 1 to 2, the mean seconds per
        encounter by part (setup, planner, reference, controller, plant), and the loop over bare JSBSim ratio.
    """
    from uavcosim.bench.loop import _bare_seconds
    from uavcosim.campaign.spec import load_campaign
    from uavcosim.resources import SHIPPED_SCENARIO_DIR, scenario_path
    from uavcosim.scenario import load_scenario, replace
    from uavcosim.sim import simulate

    base = load_campaign(SHIPPED_SCENARIO_DIR / "campaigns" / "campaign_smoke.toml")
    n = 2 if quick else 20
    rows: list[dict[str, Any]] = []
    for plant in ("simplified", "jsbsim"):
        c = dataclasses.replace(base, campaign=dataclasses.replace(base.campaign, n=n, plant=plant))
        ones, twos = [], []
        for _ in range(1 if quick else 2):   # interleaved, best of each: the machine's noise hits both alike
            ones.append(_rate(c, 1))
            twos.append(_rate(c, 2))
        r1, w1, recs = max(ones, key=lambda x: x[0])
        r2, w2, _ = max(twos, key=lambda x: x[0])
        parts: dict[str, float] = {}
        sim_s = 0.0
        for rec in recs:
            for arm in ("on", "off"):
                t = rec["timing"].get(arm) or {}
                for k, v in (t.get("breakdown_s") or {}).items():
                    parts[k] = parts.get(k, 0.0) + v / len(recs)
                sim_s += (rec[arm] or {}).get("time_s", 0.0) / len(recs)
        rows.append({"plant": plant, "encounters": n, "per_min_1": round(r1, 1), "per_min_2": round(r2, 1),
                     "wall_s_1": round(w1, 2), "wall_s_2": round(w2, 2), "efficiency_1_to_2": round(r2 / r1 / 2, 3),
                     "target_per_min": TARGETS[f"{plant}_per_min"], "sim_s_per_encounter": round(sim_s, 1),
                     "seconds_per_encounter_by_part": {k: round(v, 3) for k, v in parts.items()}})
    sc = load_scenario(scenario_path("case1_static"))
    if quick:
        sc = replace(sc, duration_s=5.0)
    loops, bares = [], []
    for _ in range(1 if quick else 3):
        s = simulate(sc, plant="jsbsim", progress=False).summary
        loops.append(s.wall_time_s - s.wall_time_breakdown_s["setup"])
        bares.append(_bare_seconds(sc, s.sim_time_s))
    loop_row = {"case": "case1_static", "loop_over_bare": round(min(loops) / min(bares), 2),
                "target": TARGETS["loop_over_bare"]}
    out = {"campaign": rows, "loop": loop_row, "targets": TARGETS}
    Path(out_json).parent.mkdir(parents=True, exist_ok=True)
    Path(out_json).write_text(json.dumps(out, indent=2) + "\n")
    print(f"{'plant':<12}{'n':>4}{'1 proc /min':>13}{'2 procs /min':>14}{'efficiency':>12}{'target /min':>13}"
          "  seconds per encounter (both arms) by part")
    for r in rows:
        parts_s = ", ".join(f"{k} {v:.2f}" for k, v in r["seconds_per_encounter_by_part"].items())
        print(f"{r['plant']:<12}{r['encounters']:>4}{r['per_min_1']:>13.1f}{r['per_min_2']:>14.1f}"
              f"{r['efficiency_1_to_2']:>12.2f}{r['target_per_min']:>13.0f}  {parts_s}")
    print(f"closed loop over bare JSBSim ({loop_row['case']}): {loop_row['loop_over_bare']:.2f} (target <= "
          f"{loop_row['target']:g})")
    return out
