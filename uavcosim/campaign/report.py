"""A campaign's aggregate, ``campaign.json``: rates with 95 % intervals, the risk ratios, overheads and extremes.

Rates are over the encounters whose record is ``"ok"``, with Wilson score intervals
(:func:`uavcosim.campaign.stats.wilson`; the Clopper-Pearson interval is given beside it for the safety-critical
rates). The risk ratios are P(event | avoidance on) / P(event | avoidance off) over the encounters flown both ways,
with the paired MOVER-Wilson interval (:func:`uavcosim.campaign.stats.risk_ratio_paired`). Everything but
``encounters_per_min`` and ``timing`` is a function of the records alone, sorted by k: it is the same whatever the
executor and the number of workers.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from uavcosim.campaign.spec import Campaign
from uavcosim.campaign.stats import clopper_pearson, risk_ratio_paired, wilson

__all__ = ["aggregate", "TIMING_KEYS", "CAMPAIGN_JSON_VERSION"]

CAMPAIGN_JSON_VERSION = 1
TIMING_KEYS = ("encounters_per_min", "timing")
"""The keys of ``campaign.json`` that are wall-clock measurements (they differ between two runs)."""


def _rate(flags: list[bool], exact: bool = False) -> dict[str, Any]:
    k, n = int(sum(flags)), len(flags)
    out = {"k": k, "n": n, **wilson(k, n).to_dict()}
    if exact:
        cp = clopper_pearson(k, n)
        out["clopper_pearson"] = [cp.low, cp.high]
    return out


def _spread(values: list[float]) -> dict[str, Any] | None:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return None
    return {"n": int(v.size), "mean": float(v.mean()), "median": float(np.median(v)),
            "p95": float(np.quantile(v, 0.95)), "max": float(v.max()), "min": float(v.min())}


def _ratio(on: list[bool], off: list[bool]) -> dict[str, Any]:
    iv = risk_ratio_paired(on, off)
    d = iv.to_dict()
    if d["high"] is not None and not math.isfinite(d["high"]):
        d["high"] = None   # unbounded: JSON has no infinity
        d["unbounded"] = True
    return {"on_events": int(sum(on)), "off_events": int(sum(off)), "pairs": len(on), **d}


def aggregate(c: Campaign, records: list[dict[str, Any]], stats: Any = None) -> dict[str, Any]:
    """The ``campaign.json`` document of a campaign's records.

    Args:
        c: the campaign.
        records: its records (any order; those with k >= n are ignored).
        stats: the :class:`~uavcosim.campaign.execute.RunStats` of the run that finished it (for ``timing``).

    Returns:
        A JSON-ready dict: ``n`` (encounters recorded), ``complete``, ``failed`` (with their reasons),
        ``loss_of_separation_rate``, ``nmac_rate``, ``incursion_rate``, ``reached_rate`` (avoidance on), the
        same rates of the avoidance-off arm under ``avoidance_off``, ``risk_ratio`` (NMAC) and
        ``risk_ratio_loss_of_separation``, ``overhead`` (time and path over the straight flight, when reached),
        ``extremes`` (roll, aileron, rudder, roll reversals), ``encounters_per_min`` and ``timing``.
    """
    n = c.campaign.n
    recs = sorted((r for r in records if r["k"] < n), key=lambda r: r["k"])
    ok = [r for r in recs if r["status"] == "ok"]
    failed = [{"k": r["k"], "reason": r["reason"]} for r in recs if r["status"] != "ok"]
    on = [r["on"] for r in ok]
    paired = [r for r in ok if r.get("off") is not None]
    planner = c.planner()
    doc: dict[str, Any] = {
        "version": CAMPAIGN_JSON_VERSION,
        "campaign": {"name": c.campaign.name, "source": c.source, "digest": c.digest(), "n": n,
                     "seed": c.campaign.seed, "plant": c.campaign.plant, "planner_model": planner.model.value,
                     "safety_distance_m": planner.safety_distance_m, "nmac_m": c.campaign.nmac_m},
        "n": len(recs),
        "complete": len(recs) == n,
        "ok": len(ok),
        "failed": failed[:200],
        "n_failed": len(failed),
        "interval_method": "wilson (score), 95 %; clopper_pearson: exact, 95 %",
        "loss_of_separation_rate": _rate([m["lost_separation"] for m in on], exact=True),
        "nmac_rate": _rate([m["nmac"] for m in on], exact=True),
        "incursion_rate": _rate([m["incursion"] for m in on]),
        "reached_rate": _rate([m["reached"] for m in on]),
        "collision_free_reached_rate": _rate([m["reached"] and not m["lost_separation"] and not m["incursion"]
                                              for m in on]),
    }
    if paired:
        off = [r["off"] for r in paired]
        doc["avoidance_off"] = {
            "loss_of_separation_rate": _rate([m["lost_separation"] for m in off], exact=True),
            "nmac_rate": _rate([m["nmac"] for m in off], exact=True),
            "reached_rate": _rate([m["reached"] for m in off]),
        }
        doc["risk_ratio_method"] = "paired MOVER with Wilson score limits (Tang, Li & Tang 2012), 95 %"
        doc["risk_ratio"] = _ratio([r["on"]["nmac"] for r in paired], [r["off"]["nmac"] for r in paired])
        doc["risk_ratio_loss_of_separation"] = _ratio([r["on"]["lost_separation"] for r in paired],
                                                      [r["off"]["lost_separation"] for r in paired])
    else:
        doc["risk_ratio"] = None
        doc["risk_ratio_loss_of_separation"] = None
    doc["min_separation_m"] = _spread([m["min_sep_m"] for m in on])
    doc["overhead"] = {"time_s": _spread([m["time_overhead_s"] for m in on]),
                       "path_m": _spread([m["path_overhead_m"] for m in on])}
    doc["extremes"] = {"max_roll_deg": _spread([m["max_roll_deg"] for m in on]),
                       "max_aileron_deg": _spread([m["max_aileron_deg"] for m in on]),
                       "max_rudder_deg": _spread([m["max_rudder_deg"] for m in on]),
                       "roll_reversals": _spread([float(m["roll_reversals"]) for m in on]),
                       "planner_failures": _spread([float(m["planner_failures"]) for m in on]),
                       "fallback_s": _spread([m["fallback_s"] for m in on])}
    replan = [r["timing"]["on"] for r in ok if "on" in r.get("timing", {})]
    timing: dict[str, Any] = {
        "replan_ms_mean": _spread([t["mean_replan_ms"] for t in replan]),
        "replan_ms_max": _spread([t["max_replan_ms"] for t in replan]),
        "encounter_wall_s": _spread([r["timing"].get("total_s") for r in recs if r.get("timing")]),
    }
    per_min = None
    if stats is not None:
        timing.update({"executor": stats.executor, "workers": stats.workers, "wall_s": stats.wall_s,
                       "flown_by_this_run": stats.flown, "resumed_with": stats.done_before,
                       "worker_restarts": stats.worker_restarts, **stats.extra})
        per_min = stats.per_min
    doc["encounters_per_min"] = per_min
    doc["timing"] = timing
    return doc
