"""Monte Carlo encounter campaigns (``uavcosim campaign FILE --out DIR``; ``docs/campaigns.md``).

A campaign file (:mod:`uavcosim.campaign.spec`) defines distributions over encounters
(:mod:`uavcosim.campaign.model`); every encounter is flown with avoidance on and off and measured
(:mod:`uavcosim.campaign.fly`), on a local process pool or a Dask cluster, streamed to ``encounters.jsonl`` and
resumable (:mod:`uavcosim.campaign.execute`), and aggregated with confidence intervals and risk ratios
(:mod:`uavcosim.campaign.report`, :mod:`uavcosim.campaign.stats`) into ``campaign.json`` and figures::

    from uavcosim.campaign import load_campaign, run
    doc = run(load_campaign("campaign_smoke.toml"), "runs/smoke", workers=2)
    print(doc["risk_ratio"])
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from uavcosim.campaign.execute import JSONL, RunStats, read_records, run_campaign
from uavcosim.campaign.model import EncounterDraw, draw_encounter, encounter_scenarios
from uavcosim.campaign.report import TIMING_KEYS, aggregate
from uavcosim.campaign.spec import Campaign, load_campaign, parse_campaign

__all__ = ["Campaign", "EncounterDraw", "RunStats", "load_campaign", "parse_campaign", "draw_encounter",
           "encounter_scenarios", "run", "export_encounter", "dump_campaign", "read_records", "aggregate",
           "TIMING_KEYS", "JSONL"]


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def dump_campaign(c: Campaign) -> str:
    """The TOML text of a campaign, every field written (``load_campaign`` reads it back as the same campaign).

    Args:
        c: the campaign.

    Returns:
        The text.
    """
    from uavcosim.io.scenario_toml import _key, _value

    lines: list[str] = []

    def table(path: str, d: dict[str, Any]) -> None:
        lines.extend(["", f"[{path}]"])
        lines.extend(f"{_key(k)} = {_value(v)}" for k, v in d.items() if not isinstance(v, dict) and v is not None)
        for k, v in d.items():
            if isinstance(v, dict):
                table(f"{path}.{_key(k)}", v)

    for name, d in c.document().items():
        table(name, d)
    return "\n".join(lines).strip() + "\n"


def run(c: Campaign, out: str | Path, *, workers: int | None = None, dask: str | None = None,
        progress: bool | None = None, plots: bool = True, figure_format: str = "png",
        only: list[int] | None = None) -> dict[str, Any]:
    """Fly a campaign (or resume it) and write its outputs into ``out``.

    ``encounters.jsonl`` grows as encounters finish; ``campaign.json``, ``campaign.toml`` (the campaign as
    flown) and the figures are written when the run ends, each file replaced whole.

    Args:
        c: the campaign.
        out: the output directory.
        workers: local processes (default: the usable CPUs; 1: in this process).
        dask: a Dask scheduler address, instead of the local pool.
        progress: a progress bar on stderr (default: when stderr is a terminal).
        plots: draw the figures.
        figure_format: ``png``, ``svg`` or ``pdf``.
        only: fly only these indices.

    Returns:
        The ``campaign.json`` document.

    Raises:
        CampaignError: ``out`` holds another campaign's records.
        UsageError: bad options, or an unreachable Dask scheduler.
        KeyboardInterrupt: interrupted: every finished encounter is recorded; rerun to resume.
    """
    from uavcosim.io.atomic import draw_figures
    out = Path(out)
    records, stats = run_campaign(c, out, workers=workers, dask=dask, progress=progress, only=only)
    doc = aggregate(c, records, stats)
    _write_atomic(out / "campaign.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
    _write_atomic(out / "campaign.toml", dump_campaign(c))
    if plots and records:
        from uavcosim.campaign.plots import plot_campaign

        doc["figures"] = draw_figures(out, lambda: [out / n for n in plot_campaign(doc, records, out,
                                                                                    figure_format)])
    return doc


def file_stem(name: str) -> str:
    """``name`` as a file name inside a directory: every character but letters, digits, ``-``, ``_`` and ``.``
    replaced by ``_``, and leading dots too (a campaign's name is free text: ``../x`` or ``/tmp/x`` must not write
    outside ``--out``).

    Args:
        name: a scenario's or a campaign's name.

    Returns:
        A non-empty file stem without a path separator, never ``.`` or ``..``.
    """
    stem = "".join(ch if (ch.isascii() and ch.isalnum()) or ch in "-_." else "_" for ch in name)
    stripped = stem.lstrip(".")
    return "_" * (len(stem) - len(stripped)) + stripped if stripped else "_" * max(1, len(stem))


def export_encounter(c: Campaign, k: int, out: str | Path) -> list[Path]:
    """Write encounter ``k`` as ordinary scenario files: ``<name>_k<K>.toml`` (avoidance on) and
    ``<name>_k<K>_off.toml`` (the intruders ignored), which ``uavcosim run`` flies as the campaign does; the name
    made a file name by :func:`file_stem`, so the files are always inside ``out``.

    Args:
        c: the campaign.
        k: the index.
        out: the directory (created).

    Returns:
        The files written.

    Raises:
        CampaignError: no admissible draw, or the scenario refuses the encounter.
    """
    from uavcosim.io.scenario_toml import dump_scenario

    on, off, d = encounter_scenarios(c, k)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for sc in (on, off):
        if sc is None:
            continue
        path = out / f"{file_stem(sc.name)}.toml"
        _write_atomic(path, dump_scenario(sc))
        written.append(path)
    return written
