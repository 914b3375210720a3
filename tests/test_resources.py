"""Shipped files found from the installed package, not the checkout: scenarios by name on the command line, the
aircraft search path (``--aircraft-dir``, ``UAVCOSIM_AIRCRAFT_PATH``), and the first-run compile notice.

(The wheel itself is checked by ``.ci/run``: built, installed in a fresh venv, Case 1 flown from an empty
directory.)"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest

from tests.conftest import SCENARIOS, scenario_file
from uavcosim import jitcache
from uavcosim.cli import main
from uavcosim.errors import InputError, PlantSetupError, ScenarioError
from uavcosim.plants.jsbsim import PROJECT_AIRCRAFT_DIR, resolve_aircraft
from uavcosim.resources import (
    AIRCRAFT_PATH_ENV,
    SHIPPED_AIRCRAFT_DIR,
    SHIPPED_SCENARIO_DIR,
    aircraft_dirs,
    scenario_names,
    scenario_path,
)

NAMES = tuple(p.stem for p in SCENARIOS)


def _short(tmp_path, name="case1_static", duration="2.0", aircraft=None):
    """A copy of a shipped scenario, ``duration`` s long, flying ``aircraft``."""
    text = scenario_file(name).read_text().replace("duration_s = 160.0", f"duration_s = {duration}")
    if aircraft:
        text = text.replace("[uav]\n", f'[uav]\naircraft = "{aircraft}"\n', 1)
    p = tmp_path / "short.toml"
    p.write_text(text)
    return p


def _myuav(tmp_path):
    """The shipped aerosonde copied under the new name ``myuav`` in ``tmp_path/ac``."""
    shutil.copytree(PROJECT_AIRCRAFT_DIR / "aerosonde", tmp_path / "ac" / "myuav")
    (tmp_path / "ac" / "myuav" / "aerosonde.xml").rename(tmp_path / "ac" / "myuav" / "myuav.xml")
    return tmp_path / "ac"


# ------------------------------------------------------------------------------------------------ scenarios


def test_the_package_ships_the_checkouts_scenarios_and_aircraft():
    assert scenario_names() == NAMES and len(NAMES) >= 5
    assert SHIPPED_SCENARIO_DIR == scenario_file("case1_static").parent
    assert scenario_path("case1_static") == scenario_path("case1_static.toml") == scenario_file("case1_static")
    assert PROJECT_AIRCRAFT_DIR == SHIPPED_AIRCRAFT_DIR
    assert (SHIPPED_AIRCRAFT_DIR / "aerosonde" / "aerosonde.xml").is_file()
    with pytest.raises(ScenarioError, match="shipped: case1_static, case2_tracking"):
        scenario_path("case9")


def test_validate_takes_shipped_names_from_any_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["validate", *NAMES]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in out] == list(NAMES) and all(": ok (" in line for line in out)


def test_an_existing_file_wins_over_a_shipped_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "case1_static").write_text(scenario_file("case2_tracking").read_text())
    assert main(["validate", "case1_static"]) == 0
    assert "ok (case2_tracking:" in capsys.readouterr().out


def test_an_unknown_name_is_one_line_exit_2_listing_the_shipped_names(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for argv in (["run", "case9", "--out", "o"], ["plan", "case9", "--out", "o"], ["compare", "case9", "--out", "o"],
                 ["run", "scenarios/case1_static.toml", "--out", "o"]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and err[0].startswith("uavcosim: error: ") and ", ".join(NAMES) in err[0], err
    assert main(["validate", "case9", "case1_static"]) == 2
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("case9: error: ") and ", ".join(NAMES) in lines[0] and lines[1].endswith(")")
    assert not (tmp_path / "o").exists()


def test_scenarios_lists_every_shipped_scenario(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = {line.split()[0]: line for line in out[1:-1]}
    assert tuple(rows) == NAMES
    assert "80x20, 30 m" in rows["case1_static"] and "Paper Case 1" in rows["case1_static"]
    assert all(len(line) < 160 for line in out)


def test_run_by_name_from_another_directory(tmp_path, monkeypatch):
    """What the README's quick start does, on the fast plant and a shipped name, from an empty directory."""
    r = subprocess.run([sys.executable, "-m", "uavcosim", "run", "case1_static", "--plant", "simplified", "--out",
                        "x", "--no-plots", "--quiet"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "x" / "summary.json").read_text())
    assert doc["scenario"] == "case1_static" and doc["outcome"] == "reached_target"
    assert "plant set-up and flight loop" in r.stdout


# ------------------------------------------------------------------------------------------------ aircraft


def test_aircraft_search_order(tmp_path, monkeypatch):
    a, b, c = (tmp_path / n for n in "abc")
    monkeypatch.setenv(AIRCRAFT_PATH_ENV, os.pathsep.join([str(b), "", str(c)]))
    assert aircraft_dirs([a]) == (a, b, c, SHIPPED_AIRCRAFT_DIR)
    monkeypatch.delenv(AIRCRAFT_PATH_ENV)
    monkeypatch.chdir(tmp_path)
    assert aircraft_dirs(["rel"]) == (tmp_path / "rel", SHIPPED_AIRCRAFT_DIR)   # absolute: JSBSim needs it
    assert aircraft_dirs() == (SHIPPED_AIRCRAFT_DIR,)
    assert resolve_aircraft("aerosonde") == SHIPPED_AIRCRAFT_DIR
    assert resolve_aircraft("c172x").name == "aircraft"   # JSBSim's own, last


def test_a_copied_model_is_found_by_aircraft_dir_and_by_the_environment(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv(AIRCRAFT_PATH_ENV, raising=False)
    _myuav(tmp_path)
    sc = _short(tmp_path, aircraft="myuav")
    monkeypatch.chdir(tmp_path)
    for i, extra in enumerate((["--aircraft-dir", "ac"], ["--aircraft-dir", "nothing-here", "--aircraft-dir", "ac"],
                               [])):
        if not extra:
            monkeypatch.setenv(AIRCRAFT_PATH_ENV, os.pathsep.join([str(tmp_path / "elsewhere"), "ac"]))
        if "nothing-here" in extra:
            (tmp_path / "nothing-here").mkdir()
        rc = main(["run", str(sc), "--out", f"o{i}", "--no-plots", "--quiet", *extra])
        assert rc in (0, 1), capsys.readouterr().err   # 2 s: a timeout, but flown
        assert json.loads((tmp_path / f"o{i}" / "summary.json").read_text())["aircraft"] == "myuav"
    monkeypatch.delenv(AIRCRAFT_PATH_ENV)
    assert main(["compare", str(sc), "--out", "cmp", "--no-plots", "--aircraft-dir", "ac"]) in (0, 1)
    assert json.loads((tmp_path / "cmp" / "compare.json").read_text())["runs"]["jsbsim"]["aircraft"] == "myuav"


def test_an_unknown_aircraft_is_one_line_exit_2(tmp_path, monkeypatch, capsys):
    assert issubclass(PlantSetupError, InputError)
    monkeypatch.delenv(AIRCRAFT_PATH_ENV, raising=False)
    sc = _short(tmp_path, aircraft="myuav")
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    for extra in ([], ["--aircraft-dir", str(tmp_path)]):
        assert main(["run", str(sc), "--out", "o", "--no-plots", *extra]) == 2
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and "aircraft 'myuav': no myuav/myuav.xml in" in err[0] and "--aircraft-dir" in err[0]
    assert main(["run", str(sc), "--out", "o", "--aircraft-dir", "missing"]) == 2
    assert capsys.readouterr().err.strip() == "uavcosim: error: --aircraft-dir missing: not a directory"
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------------------------ first run


def test_the_compile_notice_is_one_line_only_when_the_cache_is_cold_and_never_quiet(tmp_path, monkeypatch, capsys):
    sc = str(_short(tmp_path))
    calls = []
    for cold in (True, False):
        monkeypatch.setattr(jitcache, "kernels_cold", lambda *a, cold=cold, **k: calls.append(a) or cold)
        for quiet in (False, True):
            rc = main(["run", sc, "--plant", "simplified", "--out", str(tmp_path / "o"), "--no-plots",
                       *(["--quiet"] if quiet else [])])
            assert rc in (0, 1)
            err = capsys.readouterr().err
            assert err.count("uavcosim: compiling") == (1 if cold and not quiet else 0), err
            assert (jitcache.COMPILE_NOTICE in err.splitlines()) is (cold and not quiet)
    assert calls[0] == ("kinematic", ("simplified",), True)
    monkeypatch.setattr(jitcache, "kernels_cold", lambda *a, **k: True)
    assert main(["plan", sc, "--out", str(tmp_path / "p"), "--no-plots"]) == 0
    assert capsys.readouterr().err.splitlines() == [jitcache.COMPILE_NOTICE]


def test_every_representative_kernel_is_a_cached_numba_kernel():
    import importlib

    for names in jitcache.KERNELS.values():
        for name in names:
            mod, _, attr = name.partition(":")
            fn = getattr(importlib.import_module(mod), attr)
            assert fn._cache._cache_path, name   # cache=True: an on-disk cache numba will look in


def test_the_cache_is_warm_after_a_run_and_cold_in_an_empty_cache_dir(tmp_path):
    from uavcosim import load_scenario, replace, simulate

    for model in ("kinematic", "paper"):
        sc = replace(load_scenario(_short(tmp_path, duration="1.0")), **{"planner.model": model})
        simulate(sc, plant="simplified", progress=False)
        assert not jitcache.kernels_cold(model, ("simplified",)), model
    code = "from uavcosim.jitcache import kernels_cold; print(kernels_cold('kinematic', ('jsbsim',)))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty-cache")})
    assert r.stdout.strip() == "True", r.stderr


# ------------------------------------------------------------------------------------------------ README and CI


def test_ci_runs_the_readmes_test_command_verbatim_and_the_quick_start_names_exist(root):
    import re

    readme = (root / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)\n```", readme, re.DOTALL)
    test_cmd = 'python3 -m venv .venv && . .venv/bin/activate && python -m pip install -e ".[test]" && python -m pytest'
    assert blocks[1] == test_cmd and test_cmd in blocks   # quick start and Development
    assert test_cmd in (root / ".ci" / "run").read_text().splitlines()
    run = blocks[0].split(" && ")
    assert run[:3] == ["python3 -m venv .venv", ". .venv/bin/activate", "python -m pip install -e ."]
    assert run[3].split()[:2] == ["uavcosim", "run"] and run[3].split()[2] in NAMES
    assert "python3-venv" in readme
