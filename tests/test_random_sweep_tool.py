"""tools/random_sweep.py, the random-clutter probe: it runs, says per scenario whether the scenario can be flown at
all (``flyable``), and ``--flyable-only`` draws an unflyable scenario again."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from uavcosim.flyability import flyable
from uavcosim.scenario import parse_scenario

ROOT = Path(__file__).resolve().parents[1]


def test_the_sweep_reports_flyability_and_draws_unflyable_scenarios_again(tmp_path):
    out = tmp_path / "sweep.json"
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "random_sweep.py"), "--n", "3", "--seed", "5",
                        "--flyable-only", "--out", str(out)], capture_output=True, text=True, timeout=600,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(out.read_text())
    assert d["n"] == 3 and d["flyable_only"] and len(d["rows"]) == 3
    for row in d["rows"]:
        assert row["flyable"] is True and isinstance(row["flyable_at_reference"], bool)
        assert row["search_s"] >= 0.0
        # the column is the oracle's answer for the scenario flown
        assert flyable(parse_scenario(row["document"], "row"), lead_m=30.0 * 0.5 / 2.0).reachable
    assert sum(c["count"] for c in d["counts"]) == 3
    assert "flyable 3 of 3" in r.stdout


def test_flyable_only_draws_the_unflyable_again(tmp_path, monkeypatch):
    """Unflyable draws are rare (none among the first three of 199 seeds), so the oracle is made to refuse the
    first scenario: it is drawn again, counted, and not flown."""
    import dataclasses
    import importlib.util

    spec = importlib.util.spec_from_file_location("random_sweep", ROOT / "tools" / "random_sweep.py")
    rs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rs)
    calls = []

    def first_refused(sc, **kw):
        got = flyable(sc, **kw)
        calls.append(sc)
        return dataclasses.replace(got, reachable=False) if len(calls) == 1 else got

    monkeypatch.setattr(rs, "flyable", first_refused)
    out = tmp_path / "sweep.json"
    monkeypatch.setattr(sys, "argv", ["random_sweep.py", "--n", "1", "--seed", "5", "--flyable-only",
                                      "--out", str(out)])
    assert rs.main() == 0
    d = json.loads(out.read_text())
    assert d["unflyable_drawn_again"] == 1 and len(d["rows"]) == 1
    flown = d["rows"][0]["document"]
    assert tuple(flown["target"]["position_m"]) != calls[0].target.position_m   # another scenario was flown
