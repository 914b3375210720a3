"""Outputs of ``uavcosim plan``: ``plan.json`` and the figures of :mod:`uavcosim.io.plan_plots`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["write_plan", "plan_to_dict"]


def plan_to_dict(scenario, result) -> dict:
    """The JSON document of a plan: path (cells and metres), outcome, timings and the settings used."""
    return {
        "scenario": scenario.name,
        "status": str(result.status),
        "message": result.message,
        "reached_target": bool(result.reached_target),
        "grid_path": [[int(i), int(j), int(t)] for i, j, t in result.grid_path],
        "waypoints_m": [[float(x), float(y)] for x, y in np.asarray(result.waypoints_m)],
        "times_s": [float(t) for t in np.asarray(result.times_s)],
        "start_action": int(result.start_action),
        "solve_ms": float(result.solve_ms),
        "total_ms": float(result.total_ms),
        "occupancy_ms": float(result.occupancy_ms),
        "extract_ms": float(result.extract_ms),
        "expansions": int(result.expansions),
        "revisited": bool(result.revisited),
        "settings": dict(result.settings),
    }


def write_plan(scenario, result, out_dir: str | Path, plots: bool = True) -> list[Path]:
    """Write ``out_dir/plan.json`` (and ``policy.png``, ``path.png`` unless ``plots`` is false)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    p = out / "plan.json"
    p.write_text(json.dumps(plan_to_dict(scenario, result), indent=1) + "\n")
    written = [p]
    if plots:
        from uavcosim.io.plan_plots import plot_plan

        written += plot_plan(scenario, result, out)
    return written
