"""Bad input: each case exits 2 with one line naming the file and the key, no traceback, nothing written."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

GOOD = textwrap.dedent("""\
    name = "t"
    duration_s = 60.0
    [grid]
    cell_m = 30.0
    size = [40, 20]
    [uav]
    position_m = [60.0, 300.0]
    heading_deg = 0.0
    speed_mps = 30.0
    [target]
    position_m = [1000.0, 300.0]
    [[forbidden]]
    min_m = [400.0, 210.0]
    max_m = [520.0, 420.0]
    [[forbidden]]
    min_m = [700.0, 30.0]
    max_m = [800.0, 120.0]
    [[intruders]]
    position_m = [900.0, 300.0]
    velocity_mps = [-30.0, 0.0]
    [planner]
    discount = 0.6
    p_forward = 0.9
    safety_distance_m = 50.0
    [controller]
    rate_hz = 50.0
    """)

# (id, how to break GOOD: (old, new) replacement or a callable, expected key path, expected words)
CASES = [
    ("syntax", ("size = [40, 20]", "size = [40, 20"), "", "line"),
    ("unknown-key", ("discount = 0.6", "discont = 0.6"), "planner.discont", "did you mean 'discount'"),
    ("unknown-top", ('name = "t"', 'name = "t"\nseeed = 3'), "seeed", "did you mean 'seed'"),
    ("unknown-section", ("[controller]", "[controler]"), "controler", "did you mean 'controller'"),
    ("wrong-type", ("speed_mps = 30.0", 'speed_mps = "fast"'), "uav.speed_mps", "expected a number"),
    ("wrong-type-bool", ("cell_m = 30.0", "cell_m = true"), "grid.cell_m", "expected a number"),
    ("missing-uav", ("[uav]\nposition_m = [60.0, 300.0]\nheading_deg = 0.0\nspeed_mps = 30.0\n", ""), "uav",
     "missing"),
    ("missing-target", ("[target]\nposition_m = [1000.0, 300.0]\n", ""), "target", "missing"),
    ("speed-nonpositive", ("speed_mps = 30.0", "speed_mps = 0.0"), "uav.speed_mps", "> 0"),
    ("cell-nonpositive", ("cell_m = 30.0", "cell_m = -30.0"), "grid.cell_m", "> 0"),
    ("p-forward-range", ("p_forward = 0.9", "p_forward = 1.2"), "planner.p_forward", "(0, 1]"),
    ("p-forward-zero", ("p_forward = 0.9", "p_forward = 0.0"), "planner.p_forward", "(0, 1]"),
    ("discount-one", ("discount = 0.6", "discount = 1.0"), "planner.discount", "(0, 1)"),
    ("safety-negative", ("safety_distance_m = 50.0", "safety_distance_m = -1.0"), "planner.safety_distance_m",
     ">= 0"),
    ("duration-zero", ("duration_s = 60.0", "duration_s = 0.0"), "duration_s", "> 0"),
    ("speed-negative", ("speed_mps = 30.0", "speed_mps = -30.0"), "uav.speed_mps", "> 0"),
    # numpy refuses a negative seed: `run` used to end in its traceback
    ("seed-negative", ('name = "t"', 'name = "t"\nseed = -1'), "seed", ">= 0"),
    ("start-outside", ("position_m = [60.0, 300.0]", "position_m = [60.0, 900.0]"), "uav.position_m",
     "outside the grid"),
    ("target-outside", ("position_m = [1000.0, 300.0]", "position_m = [1300.0, 300.0]"), "target.position_m",
     "outside the grid"),
    ("start-in-forbidden", ("min_m = [400.0, 210.0]", "min_m = [30.0, 210.0]"), "forbidden[0]", "start"),
    ("target-in-forbidden", ("max_m = [800.0, 120.0]", "max_m = [1100.0, 320.0]"), "forbidden[1]", "target"),
    ("rect-min-max", ("max_m = [520.0, 420.0]", "max_m = [380.0, 420.0]"), "forbidden[0].max_m",
     "must exceed min_m"),
    ("intruder-too-close", ("position_m = [900.0, 300.0]", "position_m = [90.0, 300.0]"),
     "intruders[0].position_m", "safety distance"),
    ("rate-not-integer", ("discount = 0.6", "discount = 0.6\nstep_s = 1.01"), "planner.step_s", "integer number"),
    ("plant-rate-ratio", ("[controller]", "[plant]\nrate_hz = 120.0\n[controller]"), "plant.rate_hz",
     "integer multiple"),
    ("memory", ("size = [40, 20]", "size = [4000, 2000]"), "grid.size", "GiB"),
    ("vec-shape", ("position_m = [60.0, 300.0]", "position_m = [60.0]"), "uav.position_m", "two numbers"),
    ("enum", ("discount = 0.6", 'discount = 0.6\nterminal_value = "far"'), "planner.terminal_value",
     "expected one of"),
    # the aircraft is looked up as <dir>/<name>/<name>.xml: a path or an empty name is not a model's name
    ("aircraft-path", ("speed_mps = 30.0", 'speed_mps = 30.0\naircraft = "../../etc/passwd"'), "uav.aircraft",
     "model name"),
    ("aircraft-empty", ("speed_mps = 30.0", 'speed_mps = 30.0\naircraft = ""'), "uav.aircraft", "model name"),
    # the flatness reference bounds its roll below 80 deg: both limits at 80 used to validate and then fail the run
    ("roll-limit-80", ("rate_hz = 50.0", "rate_hz = 50.0\nmax_roll_deg = 80.0\nreference_max_roll_deg = 80.0"),
     "controller.reference_max_roll_deg", "(0, 80)"),
]


def _write(tmp_path, case):
    _, (old, new), _, _ = case
    assert old in GOOD, f"test case does not apply: {old!r}"
    f = tmp_path / "bad.toml"
    f.write_text(GOOD.replace(old, new, 1))
    return f


def _run(*args):
    return subprocess.run([sys.executable, "-m", "uavcosim", *args], capture_output=True, text=True, timeout=120)


def test_good_document_is_valid(tmp_path):
    f = tmp_path / "good.toml"
    f.write_text(GOOD)
    r = _run("validate", str(f))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "ok" in r.stdout


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_validate(tmp_path, case):
    f = _write(tmp_path, case)
    r = _run("validate", str(f))
    assert r.returncode == 2
    line = r.stdout.strip()
    assert "\n" not in line and "Traceback" not in r.stdout + r.stderr
    assert str(f) in line
    assert case[2] in line
    assert case[3] in line


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_run_writes_nothing(tmp_path, case):
    f = _write(tmp_path, case)
    out = tmp_path / "out"
    r = _run("run", str(f), "--plant", "simplified", "--out", str(out), "--no-plots")
    assert r.returncode == 2, r.stderr
    err = r.stderr.strip()
    assert "\n" not in err and "Traceback" not in err
    assert str(f) in err and case[2] in err and case[3] in err
    assert not out.exists()
