"""A campaign's figures: the CDF of minimum separation with and without avoidance, outcome against the geometry,
and the rates and risk ratios with their intervals."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["plot_campaign"]


def _primary(rec: dict[str, Any]) -> dict[str, Any]:
    """The intruder the straight-flying UAV comes closest to: the encounter's defining conflict."""
    return min(rec["geometry"]["intruders"], key=lambda g: g["unavoided_min_sep_m"])


def plot_campaign(doc: dict[str, Any], records: list[dict[str, Any]], out: str | Path,
                  figure_format: str = "png") -> list[str]:
    """Draw the campaign's figures into ``out``.

    Args:
        doc: the ``campaign.json`` document (:func:`uavcosim.campaign.report.aggregate`).
        records: the encounters' records.
        out: the directory.
        figure_format: ``png``, ``svg`` or ``pdf``.

    Returns:
        The names of the files written: ``separation_cdf``, ``outcome_geometry`` and ``risk_ratio``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    ok = [r for r in records if r["status"] == "ok"]
    r_safe = doc["campaign"]["safety_distance_m"]
    nmac = doc["campaign"]["nmac_m"]
    names = []

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for arm, label, style in (("on", "avoidance on", "-"), ("off", "avoidance off", "--")):
        v = np.sort([r[arm]["min_sep_m"] for r in ok if r.get(arm) and r[arm]["min_sep_m"] is not None])
        if v.size:
            ax.step(v, np.arange(1, v.size + 1) / v.size, style, where="post", label=f"{label} (n={v.size})")
    ax.axvline(r_safe, color="tab:red", lw=1, label=f"safety distance {r_safe:g} m")
    ax.axvline(nmac, color="k", lw=1, ls=":", label=f"NMAC {nmac:g} m")
    ax.set_xlabel("minimum separation (m)")
    ax.set_ylabel("fraction of encounters")
    ax.set_title(f"{doc['campaign']['name']}: minimum separation")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    name = f"separation_cdf.{figure_format}"
    fig.savefig(out / name, dpi=110, bbox_inches="tight")
    plt.close(fig)
    names.append(name)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    sep = np.array([r["on"]["min_sep_m"] if r["on"]["min_sep_m"] is not None else np.nan for r in ok])
    prim = [_primary(r) for r in ok]
    cross = np.array([abs(g["crossing_angle_deg"]) for g in prim])
    lead = np.array([g["lead_s"] if g["lead_s"] is not None else np.nan for g in prim])
    colour = np.where(sep < nmac, "k", np.where(sep < r_safe, "tab:red", "tab:green"))
    for ax, x, label in ((axes[0], cross, "crossing angle at the CPA (deg)"),
                         (axes[1], lead, "manoeuvre before the CPA (s); straight intruders left out")):
        ax.scatter(x, sep, c=list(colour), s=14)
        ax.axhline(r_safe, color="tab:red", lw=1)
        ax.axhline(nmac, color="k", lw=1, ls=":")
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("minimum separation, avoidance on (m)")
    fig.suptitle(f"{doc['campaign']['name']}: outcome against the geometry (green kept, red lost separation, "
                 f"black NMAC)", fontsize=10)
    name = f"outcome_geometry.{figure_format}"
    fig.savefig(out / name, dpi=110, bbox_inches="tight")
    plt.close(fig)
    names.append(name)

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    rows = [("loss of separation", doc["loss_of_separation_rate"], (doc.get("avoidance_off") or {}).get(
        "loss_of_separation_rate")), ("NMAC", doc["nmac_rate"], (doc.get("avoidance_off") or {}).get("nmac_rate")),
            ("reached", doc["reached_rate"], (doc.get("avoidance_off") or {}).get("reached_rate"))]
    for i, (_, on_r, off_r) in enumerate(rows):
        for dx, r, col, arm in ((-0.15, on_r, "tab:blue", "on"), (0.15, off_r, "tab:gray", "off")):
            if r and r["estimate"] is not None:
                ax1.errorbar(i + dx, r["estimate"], yerr=[[r["estimate"] - r["low"]], [r["high"] - r["estimate"]]],
                             fmt="o", color=col, capsize=4, label=f"avoidance {arm}" if i == 0 else None)
    ax1.set_xticks(range(len(rows)), [r[0] for r in rows])
    ax1.set_ylabel("rate (95 % Wilson interval)")
    ax1.set_ylim(-0.02, 1.02)
    ax1.grid(alpha=0.3)
    if ax1.get_legend_handles_labels()[0]:   # no interval at all when every encounter failed
        ax1.legend(fontsize=8)
    for i, (_, key) in enumerate((("NMAC", "risk_ratio"), ("loss of separation",
                                                                 "risk_ratio_loss_of_separation"))):
        rr = doc.get(key)
        if rr and rr["estimate"] is not None:
            hi = rr["high"] if rr["high"] is not None else max(1.5, rr["estimate"] * 2)
            ax2.errorbar(i, rr["estimate"], yerr=[[rr["estimate"] - rr["low"]], [hi - rr["estimate"]]], fmt="s",
                         capsize=5, color="tab:purple")
            ax2.annotate(f"{rr['estimate']:.3f} [{rr['low']:.3f}, "
                         f"{rr['high'] if rr['high'] is not None else float('inf'):.3f}]",
                         (i, rr["estimate"]), textcoords="offset points", xytext=(8, 6), fontsize=8)
        else:
            ax2.annotate("undefined: no event without avoidance", (i, 0.5), ha="center", fontsize=8)
    ax2.axhline(1.0, color="k", lw=1, ls=":")
    ax2.set_xticks([0, 1], ["risk ratio (NMAC)", "risk ratio (loss of sep.)"])
    ax2.set_xlim(-0.5, 1.5)
    ax2.set_ylabel("P(event | on) / P(event | off), 95 % interval")
    ax2.grid(alpha=0.3)
    fig.suptitle(f"{doc['campaign']['name']}: {doc['ok']} encounters flown both ways", fontsize=10)
    name = f"risk_ratio.{figure_format}"
    fig.savefig(out / name, dpi=110, bbox_inches="tight")
    plt.close(fig)
    names.append(name)
    return names
