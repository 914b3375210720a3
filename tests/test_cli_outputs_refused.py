"""Output paths and campaign inputs that used to end in a traceback, write outside ``--out`` or be silently
accepted: each is now refused before any work with exit 2 and one line, or written where it belongs."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

from uavcosim.campaign import file_stem
from uavcosim.encounters import build_intruder
from uavcosim.errors import UsageError
from uavcosim.io.atomic import check_output_dir, check_output_file, check_target_dir

CAMPAIGN = textwrap.dedent("""\
    [campaign]
    n = 2
    seed = 3
    {extra}
    [encounter]
    t_cpa_s = [20.0, 25.0]
    after_cpa_s = [5.0, 10.0]
    {encounter}
    """)


def _run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "uavcosim", *args], capture_output=True, text=True, timeout=120,
                          cwd=cwd)


def _one_line_error(r, *words):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in lines[0], lines[0]


def _campaign(tmp_path, extra="", encounter=""):
    f = tmp_path / "c.toml"
    f.write_text(CAMPAIGN.format(extra=extra, encounter=encounter))
    return f


@pytest.mark.parametrize("name", ["../../evil", "/tmp/uavcosim-abs", "a/b/../../../c", "..", ".hidden"])
def test_an_exported_encounter_is_written_inside_out_whatever_the_campaigns_name(tmp_path, name):
    c = _campaign(tmp_path / "", extra=f"name = {name!r}".replace("'", '"'))
    work = tmp_path / "work"
    work.mkdir()
    r = _run("campaign", str(c), "--out", "exp", "--export", "0", cwd=work)
    assert r.returncode == 0, r.stderr
    written = sorted(p.relative_to(work) for p in work.rglob("*.toml"))
    assert [p.parent.as_posix() for p in written] == ["exp", "exp"], written
    assert not list(tmp_path.glob("evil*")) and not list((tmp_path.parent).glob("uavcosim-abs*"))


def test_file_stem_has_no_separator_and_no_leading_dot():
    for name in ("../../x", "/abs/y", "a\\b", "..", ".", "", "é k", "ok_k1"):
        s = file_stem(name)
        assert s and "/" not in s and "\\" not in s and not s.startswith(".") and s not in (".", ".."), (name, s)
    assert file_stem("campaign_standard_k17") == "campaign_standard_k17"


@pytest.mark.parametrize("extra, scenario, key", [
    ("nmac_m = 60.0", "", "campaign.nmac_m"),     # above the 50 m safety distance: NMAC would not imply a loss
    ("", "[scenario.planner]\navoid_intruders = false", "scenario.planner.avoid_intruders"),
])
def test_campaign_inputs_that_would_skew_the_risk_ratio_are_refused(tmp_path, extra, scenario, key):
    f = tmp_path / "c.toml"
    f.write_text(CAMPAIGN.format(extra=extra, encounter="") + scenario + "\n")
    _one_line_error(_run("campaign", str(f), "--out", str(tmp_path / "o"), "--workers", "1"), key)
    assert not (tmp_path / "o").exists()


def test_max_draws_is_bounded_so_that_loading_cannot_take_minutes(tmp_path):
    f = _campaign(tmp_path, encounter="max_draws = 1000000")
    _one_line_error(_run("campaign", str(f), "--out", str(tmp_path / "o")),
                    "encounter.max_draws", "20,000")


def test_model_override_is_applied_before_validation(tmp_path):
    """40 m/s at 25 deg needs R_min = 350 m, more than the kinematic primitives fit at 30 m cells: valid only as a paper
    model scenario, which ``--model paper`` makes it."""
    sc = tmp_path / "s.toml"
    sc.write_text(textwrap.dedent("""\
        duration_s = 5.0
        [grid]
        cell_m = 30.0
        size = [30, 20]
        [uav]
        position_m = [60.0, 300.0]
        speed_mps = 40.0
        [target]
        position_m = [800.0, 300.0]
        """))
    r = _run("validate", str(sc))
    assert r.returncode == 2 and "uav.speed_mps" in r.stdout + r.stderr
    r = _run("plan", str(sc), "--model", "paper", "--out", str(tmp_path / "p"))
    assert r.returncode == 0, r.stderr
    import json

    assert json.loads((tmp_path / "p" / "plan.json").read_text())["status"] in ("reached", "horizon")


def test_export_output_paths(tmp_path):
    run = tmp_path / "run"
    r = _run("run", "case1_static", "--plant", "simplified", "--out", str(run), "--no-plots", "--quiet")
    assert r.returncode == 0, r.stderr
    (tmp_path / "afile").write_text("x")
    _one_line_error(_run("export", str(run), "--geojson", str(tmp_path)), "--geojson", "directory")
    _one_line_error(_run("export", str(run), "--kml", str(tmp_path / "afile" / "x.kml")), "--kml", "not a directory")
    _one_line_error(_run("export", str(run), "--every", "inf"), "--every inf")
    deep = tmp_path / "new" / "deep" / "x.kml"
    r = _run("export", str(run), "--kml", str(deep), "--every", "1e-300")   # below a tick: every sample
    assert r.returncode == 0 and deep.is_file(), r.stderr


def test_campaign_export_and_bench_check_out_before_working(tmp_path):
    c = _campaign(tmp_path)
    (tmp_path / "afile").write_text("x")
    _one_line_error(_run("campaign", str(c), "--out", str(tmp_path / "afile" / "x"), "--export", "0"), "--out")
    (tmp_path / "e" / "c_k0.toml").mkdir(parents=True)
    _one_line_error(_run("campaign", str(c), "--out", str(tmp_path / "e"), "--export", "0"), "c_k0.toml")
    _one_line_error(_run("bench", "planner", "--out", str(tmp_path), "--quick"), "--out", "directory")
    _one_line_error(_run("bench", "loop", "--out", str(tmp_path / "afile" / "x.json"), "--quick"), "--out")


def test_output_checks_refuse_unresolvable_links_and_unwritable_places(tmp_path):
    (tmp_path / "l1").symlink_to(tmp_path / "l2")
    (tmp_path / "l2").symlink_to(tmp_path / "l1")
    for check in (check_output_dir, check_target_dir):
        with pytest.raises(UsageError, match="symbolic link"):
            check(tmp_path / "l1")
    with pytest.raises(UsageError, match="symbolic link"):
        check_output_file(tmp_path / "l1" / "x.json")
    with pytest.raises(UsageError, match="not writable"):
        check_output_dir("/proc/uavcosim-x")
    assert check_target_dir(tmp_path / "a" / "b") == (tmp_path / "a" / "b").resolve()
    assert not (tmp_path / "a").exists()   # checked, not created
    assert check_output_file(tmp_path / "f.json").name == "f.json"


def test_an_intruder_with_no_relative_motion_is_no_draw_and_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = build_intruder(np.array([30.0, 0.0]), 0.0, 20.0, 10.0, 0.0, 30.0, 10.0, 1.0, 0.0, None,
                             min_closing_speed_mps=0.0)
    assert got is None
