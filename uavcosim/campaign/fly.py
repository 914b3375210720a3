"""One campaign encounter flown twice, avoidance on and off, and measured: the record ``encounters.jsonl`` holds.

A record is a JSON-ready dict::

    {"k": 7, "status": "ok" | "error", "reason": "",
     "geometry": {...},             # uavcosim.campaign.model.EncounterDraw.geometry
     "on": {...}, "off": {...},     # the metrics of each arm (off: None when the campaign does not fly it)
     "timing": {...}}               # wall-clock times: the only part that differs between two runs

Everything outside ``timing`` is a deterministic function of (campaign, k): the same on any executor, worker count
or machine with the same libraries. A failure (an exception while drawing, building or flying) never escapes: the
record says ``"status": "error"`` and why, and the campaign goes on.
"""

from __future__ import annotations

import math
import time
import traceback
from typing import Any

import numpy as np

from uavcosim import stop
from uavcosim.campaign.model import EncounterDraw, encounter_scenarios, straight_reference
from uavcosim.campaign.spec import Campaign
from uavcosim.encounters import flight_metrics
from uavcosim.planner.threads import solver_threads

__all__ = ["fly_encounter", "arm_metrics", "RECORD_VERSION"]

RECORD_VERSION = 1
"""Bumped when a record's meaning changes: a resumed campaign refuses records of another version."""


def _finite(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    return v


def arm_metrics(result: Any, doc: dict[str, Any], nmac_m: float) -> dict[str, Any]:
    """The metrics of one flown arm.

    Args:
        result: the :class:`~uavcosim.io.results.SimResult`.
        doc: the scenario document flown (its true intruder tracks are measured against the flown path).
        nmac_m: the NMAC radius (m).

    Returns:
        ``outcome``, ``reached``, ``min_sep_m`` (against the true intruder tracks, recomputed from the document),
        ``lost_separation`` (below ``planner.safety_distance_m``), ``nmac``, ``min_clearance_m`` and ``incursion``
        (forbidden regions), ``time_s`` and ``path_m`` (to the target, or flown when it was not reached),
        ``time_overhead_s`` and ``path_overhead_m`` (over the unobstructed straight flight; None when the target
        was not reached), ``max_roll_deg``, ``max_aileron_deg``, ``max_rudder_deg``, ``replans``,
        ``planner_failures``, ``roll_reversals`` and ``fallback_s``.
    """
    s = result.summary
    ch = result.channels
    m = flight_metrics(doc, ch, nmac_m=nmac_m)
    xy = np.column_stack([ch["x_m"], ch["y_m"]])
    path_m = float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0
    t_ref, l_ref = straight_reference(result.scenario)
    reached = s.outcome == "reached_target"
    return {
        "outcome": s.outcome,
        "reached": reached,
        "min_sep_m": _finite(m["min_sep_m"]),
        "lost_separation": m["lost_separation"],
        "nmac": m["nmac"],
        "min_clearance_m": _finite(m["min_clearance_m"]),
        "incursion": m["incursion"],
        "time_s": float(s.time_to_target_s) if reached else float(ch["t_s"][-1]),
        "path_m": path_m,
        "time_overhead_s": float(s.time_to_target_s) - t_ref if reached else None,
        "path_overhead_m": path_m - l_ref if reached else None,
        "max_roll_deg": s.max_abs_roll_deg,
        "max_aileron_deg": s.max_abs_aileron_deg,
        "max_rudder_deg": s.max_abs_rudder_deg,
        "replans": s.replans,
        "planner_failures": s.planner_failures,
        "roll_reversals": s.roll_reversals_in_conflict,
        "fallback_s": s.fallback_s,
    }


def _fly(sc: Any, doc: dict[str, Any], plant: str, nmac_m: float) -> tuple[dict[str, Any], dict[str, Any]]:
    from uavcosim.sim import simulate

    t0 = time.perf_counter()
    res = simulate(sc, plant=plant, progress=False)
    s = res.summary
    timing = {"wall_s": time.perf_counter() - t0, "mean_replan_ms": _finite(s.mean_replan_ms),
              "max_replan_ms": _finite(s.max_replan_ms), "breakdown_s": dict(s.wall_time_breakdown_s)}
    return arm_metrics(res, doc, nmac_m), timing


def fly_encounter(c: Campaign, k: int) -> dict[str, Any]:
    """Draw encounter ``k``, fly it with avoidance on (and off, unless the campaign says not to), and measure it.

    Args:
        c: the campaign.
        k: the encounter's index.

    Returns:
        The record (module docstring). Never raises for a failing encounter: the record carries the reason.

    Raises:
        KeyboardInterrupt: interrupted (also when the interrupt landed in compiled code and surfaced as another
            exception, :func:`uavcosim.stop.interrupted`): the encounter is not recorded, and is flown on resume.
    """
    t0 = time.perf_counter()
    rec: dict[str, Any] = {"v": RECORD_VERSION, "k": int(k), "status": "ok", "reason": "", "geometry": None,
                           "on": None, "off": None, "timing": {}}
    stage = "drawing"
    try:
        on, off, d = encounter_scenarios(c, k)
        rec["geometry"] = d.geometry
        with solver_threads(1):   # the campaign's workers already use the cores
            stage = "flying with avoidance on"
            rec["on"], rec["timing"]["on"] = _fly(on, d.document, c.campaign.plant, c.campaign.nmac_m)
            if off is not None:
                stage = "flying with avoidance off"
                rec["off"], rec["timing"]["off"] = _fly(off, EncounterDraw.avoidance_off(d), c.campaign.plant,
                                                        c.campaign.nmac_m)
    except Exception as e:   # an encounter must never stop a campaign: record why and go on
        if stop.interrupted(e):   # a Ctrl-C in compiled code: the campaign stops, the encounter has not failed
            raise KeyboardInterrupt from e
        rec["status"] = "error"
        last = traceback.extract_tb(e.__traceback__)[-1] if e.__traceback__ else None
        where = f" ({last.filename.rsplit('/', 1)[-1]}:{last.lineno})" if last else ""
        rec["reason"] = f"{stage}: {type(e).__name__}: {e}{where}"[:2000]
    rec["timing"]["total_s"] = time.perf_counter() - t0
    return rec
