"""Outputs of ``uavcosim plan``: ``plan.json`` and the figures of :mod:`uavcosim.io.plan_plots`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["write_plan", "plan_to_dict"]


def plan_to_dict(scenario, result) -> dict:
    """The JSON document of a plan (``plan.json``).

    Args:
        scenario: the scenario planned.
        result: the :class:`~uavcosim.planner.api.PlanResult`.

    Returns:
        The path (cells and metres), outcome, timings, the precision the values were solved in (``value_dtype``:
        what ``planner.value_dtype = "auto"`` chose) and the settings used, JSON-ready.
    """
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
        "value_dtype": str(np.asarray(result.value0).dtype),
        "settings": dict(result.settings),
    }


def write_plan(scenario, result, out_dir: str | Path, plots: bool = True, figure_format: str = "png") -> list[Path]:
    """Write ``out_dir/plan.json`` and, unless ``plots`` is false, the figures ``policy`` and ``path``.

    Args:
        scenario: the scenario planned.
        result: the :class:`~uavcosim.planner.api.PlanResult`.
        out_dir: the directory; written as one set (:func:`uavcosim.io.atomic.output_dir`).
        plots: draw the figures.
        figure_format: their format, ``png``, ``svg`` or ``pdf``. A figure that fails is skipped with one
            warning line on stderr; ``plan.json`` is kept.

    Returns:
        The files written.
    """
    from uavcosim.io.atomic import draw_figures, output_dir

    out = Path(out_dir)
    with output_dir(out) as tmp:
        (tmp / "plan.json").write_text(json.dumps(plan_to_dict(scenario, result), indent=1) + "\n",
                                       encoding="utf-8")
        names = ["plan.json"]
        if plots:
            from uavcosim.io import plan_plots

            names += draw_figures(tmp, lambda: plan_plots.plot_plan(scenario, result, tmp, figure_format=figure_format))
    return [out / n for n in names]
