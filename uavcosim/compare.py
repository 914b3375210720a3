"""Simplified plant against JSBSim on the same reference: the gap table users pin in regression tests.

Both plants fly one reference: the plan made at t = 0 from the scenario's start, tracked without replanning
(``simulate(..., replan=False)``) and without sensor noise, so the difference is the plants' alone. The gap is
taken tick by tick over the time both runs last: horizontal position, heading (wrapped) and roll.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavcosim.io.results import SimResult
from uavcosim.scenario import Scenario, replace

__all__ = ["PlantGap", "CompareReport", "plant_gap", "compare_plants"]


@dataclass(frozen=True)
class PlantGap:
    """Maximum differences between two runs over their common ticks."""

    max_position_m: float
    max_heading_deg: float
    max_roll_deg: float
    rms_position_m: float
    common_s: float

    def to_dict(self) -> dict[str, float]:
        """The gap as JSON-ready numbers.

        Returns:
            Field name -> value, rounded to 4 decimals.
        """
        return {k: round(float(v), 4) for k, v in self.__dict__.items()}


def plant_gap(a: SimResult, b: SimResult) -> PlantGap:
    """Tick-by-tick gap between runs ``a`` and ``b`` (same control rate).

    Args:
        a: the reference plant's run.
        b: the other plant's run.

    Returns:
        The :class:`PlantGap` over their common ticks (m, deg, s).
    """
    n = min(len(a["t_s"]), len(b["t_s"]))
    dpos = np.hypot(a["x_m"][:n] - b["x_m"][:n], a["y_m"][:n] - b["y_m"][:n])
    dyaw = (a["yaw_deg"][:n] - b["yaw_deg"][:n] + 180.0) % 360.0 - 180.0
    droll = a["roll_deg"][:n] - b["roll_deg"][:n]
    return PlantGap(float(dpos.max()), float(np.abs(dyaw).max()), float(np.abs(droll).max()),
                    float(np.sqrt(np.mean(dpos**2))), float(a["t_s"][n - 1]))


@dataclass(frozen=True)
class CompareReport:
    """Two plants flying one reference: the runs and their gap (``uavcosim compare``)."""

    scenario: Scenario
    runs: dict[str, SimResult]
    gap: PlantGap

    @property
    def all_success(self) -> bool:
        return all(r.success for r in self.runs.values())

    def to_dict(self) -> dict[str, Any]:
        """``compare.json``: the scenario, how the reference was made, the gap and each run's summary.

        Returns:
            A JSON-ready dict.
        """
        return {"scenario": self.scenario.name, "reference": "plan at t = 0, no replanning, no noise",
                "gap": self.gap.to_dict(),
                "runs": {k: r.summary.to_dict() for k, r in self.runs.items()}}

    def to_markdown(self) -> str:
        """``compare.md``: the gap table and one line per run.

        Returns:
            Markdown text.
        """
        g = self.gap
        rows = [f"| {self.scenario.name} | {g.max_position_m:.2f} | {g.rms_position_m:.2f} | {g.max_heading_deg:.2f} "
                f"| {g.max_roll_deg:.2f} | {g.common_s:.1f} |"]
        head = ("| scenario | max position gap (m) | rms position gap (m) | max heading gap (deg) | max roll gap (deg) "
                "| compared over (s) |\n|---|---|---|---|---|---|")
        outcome = "\n".join(f"- {k}: {r.summary.outcome}, max roll {r.summary.max_abs_roll_deg:.1f} deg, "
                            f"max roll error {r.summary.max_abs_roll_error_deg:.2f} deg, max yaw error "
                            f"{r.summary.max_abs_yaw_error_deg:.2f} deg" for k, r in self.runs.items())
        return head + "\n" + "\n".join(rows) + "\n\n" + outcome + "\n"

    def write(self, out_dir: str | Path, plots: bool = True, figure_format: str = "png") -> list[Path]:
        """Write ``compare.json``, ``compare.md``, each run's time series and (with ``plots``) the overlays.

        Args:
            out_dir: the output directory; written as one set (:func:`uavcosim.io.atomic.output_dir`).
            plots: also draw the overlay figures (skipped with one warning line if they fail).
            figure_format: their format, ``png``, ``svg`` or ``pdf``.

        Returns:
            The files written.

        Raises:
            UsageError: ``out_dir`` cannot receive outputs.
        """
        from uavcosim.io.atomic import draw_figures, output_dir

        out = Path(out_dir)
        with output_dir(out) as tmp:
            names = ["compare.json", "compare.md"]
            (tmp / names[0]).write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")
            (tmp / names[1]).write_text(self.to_markdown(), encoding="utf-8")
            for name, r in self.runs.items():
                names.append(r.to_csv(tmp / f"timeseries_{name}.csv").name)
            if plots:
                names += draw_figures(tmp, lambda: _plot_overlay(self, tmp, figure_format))
        return [out / n for n in names]


def compare_plants(sc: Scenario, plants: tuple[str, str] = ("simplified", "jsbsim"), *,
                   plant_options: Mapping[str, Mapping[str, Any]] | None = None) -> CompareReport:
    """Fly ``sc``'s first plan, without noise, on two registered plants; returns the gap report.

    Args:
        sc: the scenario.
        plants: the two plant kinds (``uavcosim.plants.plant_kinds()``), the reference plant first: the paper's
            simplified model against JSBSim by default.
        plant_options: options for a kind's factory, by kind (``{"jsbsim": {"aircraft_dirs": [...]}}``); None for
            none.

    Returns:
        The :class:`CompareReport` (both runs and their :class:`PlantGap`).

    Raises:
        SetupError: a kind is not registered.
    """
    from uavcosim.plants import plant_spec
    from uavcosim.sim import simulate

    for k in plants:
        plant_spec(k)
    quiet = replace(sc, **{"noise.enabled": False})
    options = plant_options or {}
    runs = {k: simulate(quiet, plant=k, replan=False, progress=False,
                        plant_factory=_factory(k, options[k]) if options.get(k) else None) for k in plants}
    return CompareReport(sc, runs, plant_gap(runs[plants[0]], runs[plants[1]]))


def _factory(kind: str, options: Mapping[str, Any]):
    from uavcosim.plants import make_plant

    return lambda s: make_plant(kind, s, **options)


def _plot_overlay(report: CompareReport, out: Path, figure_format: str = "png") -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uavcosim.io.plots import draw_world, escape_mathtext, save_figure

    paths = []
    fig, ax = plt.subplots(figsize=(10, 6))
    draw_world(ax, report.scenario)
    first = next(iter(report.runs.values()))
    ax.plot(first["x_ref_m"], first["y_ref_m"], "k--", lw=0.8, label="reference")
    for (name, r), c in zip(report.runs.items(), ("b", "r"), strict=False):
        ax.plot(r["x_m"], r["y_m"], c, lw=1.2, label=name)
    ax.legend(fontsize=8)
    ax.set_title(f"{escape_mathtext(report.scenario.name)}: max position gap {report.gap.max_position_m:.1f} m")
    paths.append(save_figure(fig, out / "overlay_trajectory.png", figure_format))

    fig, axs = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for (name, r), c in zip(report.runs.items(), ("b", "r"), strict=False):
        axs[0].plot(r["t_s"], r["roll_deg"], c, lw=1, label=name)
        axs[1].plot(r["t_s"], np.unwrap(np.radians(r["yaw_deg"])) * 180 / np.pi, c, lw=1, label=name)
        axs[2].plot(r["t_s"], r["aileron_deg"], c, lw=1, label=f"{name} aileron")
        axs[2].plot(r["t_s"], r["rudder_deg"], c + ":", lw=1, label=f"{name} rudder")
    axs[0].plot(first["t_s"], first["roll_ref_deg"], "k--", lw=0.8, label="reference")
    axs[0].set_ylabel("roll (deg)")
    axs[1].set_ylabel("yaw (deg)")
    axs[2].set_ylabel("deflection (deg)")
    axs[2].set_xlabel("t (s)")
    for a in axs:
        a.legend(fontsize=7)
        a.grid(True, alpha=0.3)
    axs[0].set_title(f"{escape_mathtext(report.scenario.name)}: attitude and deflections, both plants")
    paths.append(save_figure(fig, out / "overlay_attitude.png", figure_format))
    return paths
