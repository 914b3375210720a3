"""Results of a closed-loop run: named channels, a summary, and their files.

``SimResult`` follows python-control's ``TimeResponseData``: named channels (numpy arrays, one sample per
control tick) plus a :class:`Summary`, with :meth:`SimResult.to_csv` and :meth:`SimResult.write`. The files
are fixed by ``docs/architecture.md``: ``summary.json`` and ``timeseries.csv`` (true, not noisy, positions).
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from uavcosim.planner.backtrack import PlanStatus
    from uavcosim.scenario import Scenario

__all__ = ["Outcome", "Summary", "SimResult", "PlanRecord", "BASE_CHANNELS"]


class Outcome(enum.Enum):
    """How a run ended (``summary.outcome``); every outcome but ``reached_target`` comes with a reason."""

    REACHED = "reached_target"
    TIMEOUT = "timeout"          # duration_s elapsed
    DIVERGED = "diverged"        # the plant left its envelope (PlantDiverged)
    FAILED = "failed"            # the controller, the reference or the noise failed (a RunFailure)
    TERMINATED = "terminated"    # the caller's terminate condition ended it


BASE_CHANNELS = ("t_s", "x_m", "y_m", "altitude_m", "speed_mps", "roll_deg", "roll_ref_deg", "yaw_deg",
                 "yaw_ref_deg", "aileron_deg", "rudder_deg", "elevator_deg", "throttle", "x_ref_m", "y_ref_m",
                 "target_x_m", "target_y_m")


@dataclass(frozen=True)
class Summary:
    """The keys of ``summary.json`` (``docs/architecture.md``); angles in degrees, times in seconds."""

    scenario: str
    plant: str
    aircraft: str
    seed: int
    outcome: str
    reason: str
    collision_free: bool
    min_intruder_separation_m: float | None
    min_forbidden_clearance_m: float | None
    time_to_target_s: float | None
    max_abs_roll_deg: float
    max_abs_aileron_deg: float
    max_abs_rudder_deg: float
    max_abs_roll_error_deg: float
    max_abs_yaw_error_deg: float
    replans: int
    mean_replan_ms: float
    max_replan_ms: float
    sim_time_s: float
    wall_time_s: float
    realtime_factor: float
    max_abs_altitude_error_m: float = 0.0
    max_abs_speed_error_mps: float = 0.0
    planner_failures: int = 0
    roll_reversals_in_conflict: int = 0   # sign reversals of the roll reference while an intruder is in conflict
    fallback_s: float = 0.0               # seconds flown on a fallback reference (no free path was found)
    search_s: float = 0.0                 # seconds flown on the kinematic model's last-resort searched path
    mavlink_sent: int = 0                 # MAVLink frames sent (--mavlink; heartbeats included)
    mavlink_dropped: int = 0              # MAVLink frames that could not go out (no peer, a refused port, full)
    mavlink_received: int = 0             # MAVLink frames received and accepted
    mavlink_rejected: int = 0             # MAVLink frames received and refused (unsigned, wrongly signed, corrupt)
    mavlink_link_lost_s: float = 0.0      # seconds without the autopilot's heartbeat, after it was first heard
    mavlink_max_lag_s: float = 0.0        # --plant mavlink: most simulated seconds the loop fell behind the autopilot
    mavlink_max_telemetry_age_s: float = 0.0   # --plant mavlink: oldest telemetry a state came from (simulated s)
    wall_time_breakdown_s: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """``summary.json``: every field, floats rounded to 6 decimals and non-finite ones as null.

        Returns:
            A JSON-ready dict.
        """
        def clean(v: Any) -> Any:
            if isinstance(v, float):
                return None if not math.isfinite(v) else round(v, 6)
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            return v
        return {k: clean(v) for k, v in dataclasses.asdict(self).items()}


_CSV_FORMATS = {"lat_deg": ".12g", "lon_deg": ".12g"}


@dataclass(frozen=True, eq=False)
class PlanRecord:
    """One plan the loop flew (``SimResult.plans``).

    Attributes:
        t_s: when it was planned (s).
        waypoints_m: (N, 2) the path its reference was built from (m).
        status: how the planner's path extraction ended (:class:`~uavcosim.planner.backtrack.PlanStatus`).
        plan_points_m: (M, 2) the plan's timed curve (m), or None for an untimed plan (the paper model, a fallback).
        plan_times_s: (M,) its times (s), or None.
    """

    t_s: float
    waypoints_m: np.ndarray
    status: PlanStatus
    plan_points_m: np.ndarray | None = None
    plan_times_s: np.ndarray | None = None

    @property
    def timed(self) -> bool:
        """The plan carries its own clock (``plan_points_m``, ``plan_times_s``)."""
        return self.plan_times_s is not None


@dataclass(frozen=True)
class SimResult:
    """A closed-loop run: ``channels`` (name -> array over ticks), ``summary``, the scenario and the plans flown."""

    summary: Summary
    channels: dict[str, np.ndarray]
    scenario: Scenario
    plans: tuple[PlanRecord, ...] = ()
    run_info: dict[str, Any] = field(default_factory=dict)   # plant kind, aircraft, aircraft file (run.json)

    @property
    def success(self) -> bool:
        """Reached the target without a collision (exit code 0)."""
        return self.summary.outcome == Outcome.REACHED.value and self.summary.collision_free

    def __getitem__(self, name: str) -> np.ndarray:
        return self.channels[name]

    def to_csv(self, path: str | Path) -> Path:
        """One row per control tick; floats printed with 9 significant digits (byte-stable for a seed), 12 for
        latitude and longitude (9 would round a longitude to about 10 cm).

        Args:
            path: the CSV file.

        Returns:
            ``path``.
        """
        path = Path(path)
        names = list(self.channels)
        cols = [self.channels[n] for n in names]
        fmts = [_CSV_FORMATS.get(n, ".9g") for n in names]
        lines = [",".join(names)]
        for row in zip(*cols, strict=True):
            lines.append(",".join(format(float(v), f) for v, f in zip(row, fmts, strict=True)))
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        return path

    def write(self, out_dir: str | Path, plots: bool = True, *, figure_format: str = "png",
              argv: list[str] | None = None, extra: dict[str, Path] | None = None) -> list[Path]:
        """Write the run's outputs as one set (:func:`uavcosim.io.atomic.output_dir`).

        ``summary.json``, ``timeseries.csv``, ``scenario.toml`` (the resolved scenario: flying it again reproduces
        the run), ``run.json`` (:func:`uavcosim.io.run_record.run_record`) and, unless ``plots=False``, the
        figures. If plotting fails, the figures are skipped with one warning line on stderr and the rest is
        written: the run is not lost.

        Args:
            out_dir: the output directory; the files a previous run wrote there are replaced as a set, the
                user's other files are kept.
            plots: draw the figures.
            figure_format: ``png``, ``svg`` or ``pdf``.
            argv: the command line to record (default ``sys.argv``).
            extra: more files of the run, by the name they take in the set (``{"mavlink.tlog": path}``): moved
                into it (copied when they are on another file system).

        Returns:
            The files written (in ``out_dir``).

        Raises:
            UsageError: ``out_dir`` cannot receive outputs.
            OSError: the outputs could not be written (the previous set is then untouched).
        """
        from uavcosim.io.atomic import draw_figures, output_dir
        from uavcosim.io.run_record import run_record
        from uavcosim.io.scenario_toml import dump_scenario

        out = Path(out_dir)
        with output_dir(out) as tmp:
            names = [self.to_csv(tmp / "timeseries.csv").name]
            (tmp / "summary.json").write_text(json.dumps(self.summary.to_dict(), indent=2) + "\n",
                                              encoding="utf-8")
            (tmp / "scenario.toml").write_text(dump_scenario(self.scenario), encoding="utf-8")
            (tmp / "run.json").write_text(json.dumps(run_record(self.run_info, argv), indent=2) + "\n",
                                          encoding="utf-8")
            names += ["summary.json", "scenario.toml", "run.json"]
            for name, src in (extra or {}).items():
                shutil.copyfile(src, tmp / name)
                names.append(name)
            if plots:
                from uavcosim.io import plots as _plots

                names += draw_figures(tmp, lambda: _plots.plot_run(self, tmp, figure_format=figure_format))
        return [out / n for n in names]
