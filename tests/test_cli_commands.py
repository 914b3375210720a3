"""The CLI's other subcommands end to end: plan, compare, bench, flags, --version/--help."""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import pytest

from uavcosim import __version__
from uavcosim.cli import main


def _run(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "uavcosim", *args], capture_output=True, text=True, timeout=timeout)


def test_version_and_help():
    r = _run("--version")
    assert r.returncode == 0 and __version__ in r.stdout
    h = _run("--help")
    assert h.returncode == 0 and "examples:" in h.stdout and "uavcosim run" in h.stdout


def test_plan_flags_override_the_scenario(tmp_path):
    plain = tmp_path / "plain"
    r = _run("plan", "uavcosim/scenarios/local_minimum.toml", "--out", str(plain), "--no-backtracking", "--no-plots",
             "--model", "paper")
    assert r.returncode == 0, r.stderr
    doc = json.loads((plain / "plan.json").read_text())
    assert doc["reached_target"] is False and doc["status"] in ("oscillation", "stall")
    ctg = tmp_path / "ctg"
    r = _run("plan", "uavcosim/scenarios/local_minimum.toml", "--out", str(ctg), "--no-backtracking", "--model",
             "paper", "--terminal", "cost-to-go", "--solver", "policy-iteration")
    assert r.returncode == 0, r.stderr
    doc = json.loads((ctg / "plan.json").read_text())
    assert doc["reached_target"] is True
    assert doc["settings"]["terminal_value"] == "cost-to-go" and doc["settings"]["solver"] == "policy-iteration"
    assert (ctg / "path.png").exists() and (ctg / "policy.png").exists()
    assert all(len(step) == 3 for step in doc["grid_path"])
    # case 1's start is 76 layers of flight from its target, beyond 0.8 of float32's reach: auto solves in float64
    for dt, used in (("float64", "float64"), ("float32", "float32"), ("auto", "float64")):
        out = tmp_path / dt
        r = _run("plan", "uavcosim/scenarios/case1_static.toml", "--out", str(out), "--no-plots", "--value-dtype", dt)
        assert r.returncode == 0, r.stderr
        doc = json.loads((out / "plan.json").read_text())
        assert doc["settings"]["value_dtype"] == dt and doc["value_dtype"] == used, doc["value_dtype"]
    r = _run("plan", "uavcosim/scenarios/case1_static.toml", "--out", str(tmp_path / "bad"), "--value-dtype", "float16")
    assert r.returncode == 2 and "float16" in r.stderr


def test_compare_writes_table_and_overlays(tmp_path):
    out = tmp_path / "cmp"
    # the paper model: its one plan from the start reaches (the kinematic model's, at this scenario's pinned 20-layer
    # horizon and zero terminal value, does not: it needs the replans; docs/planner.md)
    r = _run("compare", "uavcosim/scenarios/local_minimum.toml", "--out", str(out), "--model", "paper")
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "compare.json").read_text())
    # measured 1.07 m, 0.63 deg, 0.06 deg over 32.6 s of common flight: about 2x margin on each
    gap = doc["gap"]
    assert gap["max_position_m"] <= 2.2 and gap["max_heading_deg"] <= 1.3 and gap["max_roll_deg"] <= 0.15, gap
    assert gap["common_s"] >= 30.0
    assert set(doc["runs"]) == {"simplified", "jsbsim"}
    assert "max position gap" in (out / "compare.md").read_text()
    for f in ("overlay_trajectory.png", "overlay_attitude.png", "timeseries_jsbsim.csv", "timeseries_simplified.csv"):
        assert (out / f).stat().st_size > 0


def test_bench_loop_quick(tmp_path):
    out = tmp_path / "loop.json"
    r = _run("bench", "loop", "--quick", "--out", str(out))
    assert r.returncode == 0, r.stderr
    rows = json.loads(out.read_text())
    assert [row["case"] for row in rows] == ["case1_static", "case2_tracking", "case3_cluttered", "local_minimum"]
    for row in rows:
        # --quick flies 5 s of each case once: a timeout with a replan every second
        assert row["outcome"] == "timeout" and row["sim_time_s"] == 5.0 and row["repeats"] == 1
        assert row["replans"] >= 5
        # the reported ratios are of the reported times (no timing is asserted: that is the bench's job), to
        # the rounding of the report: times to 1e-4 s, loop/bare to 0.01, the real-time factor to 0.1
        loop, bare = row["loop_wall_s"], row["bare_jsbsim_wall_s"]
        ratio = loop / bare
        assert abs(row["loop_over_bare"] - ratio) <= 0.005 + ratio * (5e-5 / loop + 5e-5 / bare) + 1e-9, row
        rt = row["sim_time_s"] / loop
        assert abs(row["realtime_factor"] - rt) <= 0.05 + rt * 5e-5 / loop + 1e-9, row
        assert sum(row["wall_time_breakdown_s"].values()) >= row["loop_wall_s"] * 0.5
        # JSBSim's own steps are part of the plant's time in the loop, and the reported ratio is theirs over bare
        engine = row["jsbsim_in_loop_s"]
        assert 0.0 < engine <= row["wall_time_breakdown_s"]["plant"] + 1e-4, row
        assert abs(row["jsbsim_in_loop_over_bare"] - engine / bare) <= 0.005 + engine / bare * (5e-5 / engine
                                                                                              + 5e-5 / bare), row
    assert "loop/bare" in r.stdout and "reference build" in r.stdout and "JSBSim in loop/bare" in r.stdout


@pytest.mark.parametrize("flag", [["--flightgear", "localhost:99999"], ["--flightgear", "nohost"]])
def test_bad_flightgear_flag_is_bad_input(tmp_path, flag, capsys):
    rc = main(["run", "uavcosim/scenarios/case1_static.toml", "--out", str(tmp_path / "o"), *flag])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert "--flightgear" in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_mavlink_stream_during_a_run(tmp_path):
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.5)
    port = rx.getsockname()[1]
    sc = tmp_path / "short.toml"
    sc.write_text(open("uavcosim/scenarios/case1_static.toml").read().replace("duration_s = 160.0", "duration_s = 2.0"))
    rc = main(["run", str(sc), "--plant", "simplified", "--out", str(tmp_path / "o"), "--no-plots", "--quiet",
               "--mavlink", f"udpout:127.0.0.1:{port}", "--mavlink-format", "actuators"])
    assert rc == 1  # 2 s is a timeout, and the outputs are written
    from pymavlink.dialects.v20 import common as mav

    parser, kinds = mav.MAVLink(None), []
    try:
        while True:
            data, _ = rx.recvfrom(4096)
            kinds += [m.get_type() for m in parser.parse_buffer(data) or []]
    except TimeoutError:
        pass
    rx.close()
    assert kinds.count("SET_ACTUATOR_CONTROL_TARGET") == 100   # one per 50 Hz tick for 2 s
    assert "HEARTBEAT" in kinds
