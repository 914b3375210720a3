"""Replay a finished run's commands over MAVLink (``uavcosim mavlink replay RUN_DIR --to URL [--speed F]``).

The commands are read back from the run directory's ``timeseries.csv`` (one row per control tick: the deflections,
throttle and the flatness reference's roll and yaw) with the limits of its ``scenario.toml``, and streamed through a
:class:`~uavcosim.mavlink.shim.MavlinkShim` on the run's own schedule: row k goes out at ``t_k / speed`` of wall
clock after the first, with the GCS heartbeat at 1 Hz and the link read back as in a run. Nothing is flown: the
autopilot (or a recorder) gets the same command stream the run sent, or would have sent, with ``--mavlink``.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uavcosim import stop
from uavcosim.errors import UsageError

__all__ = ["load_commands", "replay", "ReplayStats"]

_SURFACE = ("aileron_deg", "rudder_deg", "elevator_deg", "throttle")
_ATTITUDE = ("roll_ref_deg", "yaw_ref_deg")


def load_commands(run_dir: str | Path, fmt: str) -> tuple[Any, list[Any]]:
    """The scenario and the command of every tick of a finished run.

    Args:
        run_dir: the run's output directory (``timeseries.csv`` and ``scenario.toml``).
        fmt: the MAVLink format to stream (``attitude`` needs the references, the others the deflections).

    Returns:
        (the :class:`~uavcosim.scenario.Scenario`, the :class:`~uavcosim.mavlink.shim.Setpoint` of each tick).

    Raises:
        UsageError: not a run directory, a file missing or unreadable, a column missing, a value that is not a
            finite number (a run flown on an attitude plant has no deflections to replay as surfaces), times that
            do not increase.
    """
    from uavcosim.errors import ScenarioError
    from uavcosim.mavlink.shim import MAX_ELEVATOR_RAD, Setpoint
    from uavcosim.plants.registry import limits_of
    from uavcosim.scenario import load_scenario

    d = Path(run_dir)
    ts, sc_file = d / "timeseries.csv", d / "scenario.toml"
    for f in (ts, sc_file):
        if not f.is_file():
            raise UsageError(f"mavlink replay {d}: no {f.name} (give the output directory of a finished run)")
    try:
        sc = load_scenario(sc_file)
    except ScenarioError as e:
        raise UsageError(f"mavlink replay {d}: {e}") from None
    need = ("t_s", *(_ATTITUDE if fmt == "attitude" else _SURFACE), *_ATTITUDE)
    lim = limits_of(sc)
    out: list[Any] = []
    try:
        with ts.open(newline="") as fh:
            rows = csv.DictReader(fh)
            missing = [c for c in need if c not in (rows.fieldnames or ())]
            if missing:
                raise UsageError(f"mavlink replay {d}: timeseries.csv has no column {missing[0]}")
            for line, row in enumerate(rows, start=2):
                try:
                    v = {c: float(row[c]) for c in need}
                except (TypeError, ValueError):
                    raise UsageError(f"mavlink replay {d}: timeseries.csv line {line}: not a number") from None
                if not all(math.isfinite(x) for x in v.values()):
                    bad = next(c for c in need if not math.isfinite(v[c]))
                    why = (" (the run was flown on an attitude plant: replay it with --mavlink-format attitude)"
                           if bad in _SURFACE else "")
                    raise UsageError(f"mavlink replay {d}: timeseries.csv line {line}: {bad} is {row[bad]}{why}")
                if out and v["t_s"] <= out[-1].t_s:
                    raise UsageError(f"mavlink replay {d}: timeseries.csv line {line}: t_s does not increase")
                surf = [math.radians(v.get(c, 0.0)) for c in _SURFACE[:3]]
                out.append(Setpoint(v["t_s"], *surf, v.get("throttle", 0.5), lim.max_aileron_rad, lim.max_rudder_rad,
                                    MAX_ELEVATOR_RAD, math.radians(v["roll_ref_deg"]),
                                    math.radians(v["yaw_ref_deg"])))
    except OSError as e:
        raise UsageError(f"mavlink replay {d}: cannot read timeseries.csv ({e.strerror or e})") from None
    except UnicodeDecodeError:
        raise UsageError(f"mavlink replay {d}: timeseries.csv is not text") from None
    if not out:
        raise UsageError(f"mavlink replay {d}: timeseries.csv holds no ticks")
    return sc, out


@dataclass(frozen=True)
class ReplayStats:
    """What a replay did: command messages sent (or dropped), frames sent and dropped, heartbeats, the
    simulated span (s) and the wall-clock time it took (s)."""

    commands: int
    sent: int
    dropped: int
    received: int
    span_s: float
    wall_s: float


def replay(shim: Any, setpoints: list[Any], speed: float = 1.0) -> ReplayStats:
    """Stream ``setpoints`` through ``shim`` on their own schedule (``t / speed`` of wall clock after the first).

    A late tick is sent at once and the schedule moves on from there (no burst to catch up), as in a paced run.

    Args:
        shim: an open :class:`~uavcosim.mavlink.shim.MavlinkShim`.
        setpoints: the ticks' commands, in time order.
        speed: simulated seconds per wall-clock second.

    Returns:
        :class:`ReplayStats`.

    Raises:
        KeyboardInterrupt: a stop was requested (:mod:`uavcosim.stop`).
    """
    t0 = setpoints[0].t_s
    period_s = (setpoints[1].t_s - t0) / speed if len(setpoints) > 1 else 0.0
    start = wall0 = time.monotonic()
    commands = 0
    for sp in setpoints:
        stop.check()
        due = wall0 + (sp.t_s - t0) / speed
        while (wait := due - time.monotonic()) > 0.0:
            time.sleep(min(wait, 0.01))
            shim.poll()
        if -wait > 0.5 * period_s:
            wall0 -= wait   # late: the schedule moves on from here
        commands += bool(shim.send(sp))
    return ReplayStats(commands, shim.sent, shim.dropped, shim.received, setpoints[-1].t_s - t0,
                       time.monotonic() - start)
