"""The collision verdict on runs that really fail, on both plants, through the summary, the Python API and the
CLI's exit code.

``tests/data/verdict_*.toml``: one run flies through a forbidden rectangle and one passes 30 m from an intruder
(both still reach the target: only the collision makes them fail), and one times out collision-free. The
summary's ``collision_free``, ``min_forbidden_clearance_m`` and ``min_intruder_separation_m`` are checked
against a recomputation (``tests/closed_loop.py``) from the logged true positions and the scenario geometry.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import uavcosim
from tests.closed_loop import assert_closed_loop_bounds, expected_verdict

DATA = Path(__file__).parent / "data"

# case: (outcome, collision_free)
CASES = {
    "block": ("reached_target", False),
    "intruder": ("reached_target", False),
    "timeout": ("timeout", True),
}
PLANTS = ("simplified", "jsbsim")


def _path(case: str) -> Path:
    return DATA / f"verdict_{case}.toml"


@pytest.fixture(scope="module")
def runs():
    return {(case, plant): uavcosim.simulate(uavcosim.load_scenario(_path(case)), plant=plant, progress=False)
            for case in CASES for plant in PLANTS}


def _check_figures(sc, summary: dict, t_s, x_m, y_m):
    clear, sep, free = expected_verdict(sc, t_s, x_m, y_m)
    assert summary["collision_free"] is free
    if clear is None:
        assert summary["min_forbidden_clearance_m"] is None
    else:
        assert summary["min_forbidden_clearance_m"] == pytest.approx(clear, abs=1e-5)
    if sep is None:
        assert summary["min_intruder_separation_m"] is None
    else:
        assert summary["min_intruder_separation_m"] == pytest.approx(sep, abs=1e-5)
    return clear, sep, free


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("case", list(CASES))
def test_verdict_through_the_python_api(runs, case, plant):
    r = runs[case, plant]
    outcome, free = CASES[case]
    s = r.summary
    assert s.outcome == outcome, (s.outcome, s.reason)
    assert not r.success
    clear, sep, got_free = _check_figures(r.scenario, s.to_dict(), r["t_s"], r["x_m"], r["y_m"])
    assert got_free is free
    if case == "block":     # really inside: ~15 m deep in a 30 m block
        assert clear < -10.0
    if case == "intruder":  # really inside the 50 m safety distance (~30 m)
        assert sep < 0.7 * r.scenario.planner.safety_distance_m
    if case == "timeout":
        assert s.time_to_target_s is None and s.sim_time_s == pytest.approx(r.scenario.duration_s)
        assert clear > 100.0 and sep > 100.0
    else:                   # it did reach the target: the collision alone makes the run fail
        d = np.hypot(r["x_m"][-1] - r["target_x_m"][-1], r["y_m"][-1] - r["target_y_m"][-1])
        assert d <= r.scenario.target.capture_radius_m
    assert_closed_loop_bounds(r)


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("case", list(CASES))
def test_verdict_through_the_cli_exit_code(tmp_path, case, plant):
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "uavcosim", "run", str(_path(case)), "--plant", plant, "--out",
                        str(out), "--no-plots", "--quiet"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, (p.returncode, p.stderr)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == CASES[case][0]
    data = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    sc = uavcosim.load_scenario(_path(case))
    _, _, free = _check_figures(sc, summary, data["t_s"], data["x_m"], data["y_m"])
    assert free is CASES[case][1]


def test_success_is_exit_zero_and_collision_free_by_recomputation(tmp_path):
    """The contrast: the block case with the block moved 240 m aside is a success, exit 0."""
    toml = tmp_path / "clear.toml"
    toml.write_text(_path("block").read_text().replace("min_m = [100.0, 240.0]", "min_m = [100.0, 540.0]")
                    .replace("max_m = [130.0, 360.0]", "max_m = [130.0, 580.0]"))
    moved = uavcosim.load_scenario(toml)
    assert moved.forbidden[0].min_m == (100.0, 540.0)
    r = uavcosim.simulate(moved, plant="simplified", progress=False)
    assert r.success
    clear, _, free = _check_figures(moved, r.summary.to_dict(), r["t_s"], r["x_m"], r["y_m"])
    assert free and clear > 100.0
    p = subprocess.run([sys.executable, "-m", "uavcosim", "run", str(toml), "--plant", "simplified", "--out",
                        str(tmp_path / "o"), "--no-plots", "--quiet"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
