"""Outputs that never lie, and runs that record themselves (issue 11 items 4 and 5).

- ``scenario.toml`` in a run directory reproduces the run byte for byte; ``run.json`` says what produced it.
- A run's files appear as one set: the previous run's set is replaced whole, the user's other files are kept, and an
  interruption while writing (or flying) leaves the previous set as it was.
- ``--out`` is checked before flying; a figure that fails does not lose the run.
- The ground truth is computed as the flight reaches it (memory follows the flight, not ``duration_s``), and a
  state that is not finite ends the run as ``diverged``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import ROOT
from uavcosim import simulate
from uavcosim.io.atomic import MANIFEST
from uavcosim.scenario import IntruderSpec, parse_scenario

SHORT = {"name": "short", "duration_s": 12.0, "grid": {"size": [40, 20]},
         "uav": {"position_m": [100.0, 300.0], "heading_deg": 0.0}, "target": {"position_m": [1000.0, 420.0]},
         "forbidden": [{"min_m": [400.0, 400.0], "max_m": [500.0, 500.0]}],
         "intruders": [{"position_m": [900.0, 300.0], "velocity_mps": [-20.0, 0.0]}], "seed": 3}
RUN_FILES = {"timeseries.csv", "summary.json", "scenario.toml", "run.json", MANIFEST}


def _cli(*args: str, **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "uavcosim", *args], capture_output=True, text=True, env=env,
                          timeout=300, **kw)


def _complete_set(d: Path) -> dict:
    """The run directory holds one complete set: every file of its manifest, a summary that parses and a time
    series whose last row is the summary's last time."""
    names = set(json.loads((d / MANIFEST).read_text())["files"])
    assert RUN_FILES - {MANIFEST} <= names
    for n in names:
        assert (d / n).is_file(), n
    summary = json.loads((d / "summary.json").read_text())
    rows = (d / "timeseries.csv").read_text().splitlines()
    assert float(rows[-1].split(",")[0]) == pytest.approx(summary["sim_time_s"], abs=1e-6)
    return summary


@pytest.fixture(scope="module")
def short_file(tmp_path_factory) -> Path:
    from uavcosim.io.scenario_toml import dump_scenario

    f = tmp_path_factory.mktemp("sc") / "short.toml"
    f.write_text(dump_scenario(parse_scenario(SHORT, "short")))
    return f


def test_scenario_toml_reproduces_the_run_byte_for_byte(tmp_path, short_file):
    a, b = tmp_path / "a", tmp_path / "b"
    r1 = _cli("run", str(short_file), "--plant", "simplified", "--out", str(a), "--no-plots", "--quiet",
              "--seed", "11")
    assert r1.returncode in (0, 1), r1.stderr
    # the resolved scenario holds the --seed override: flying it again needs no flag
    r2 = _cli("run", str(a / "scenario.toml"), "--plant", "simplified", "--out", str(b), "--no-plots", "--quiet")
    assert r2.returncode == r1.returncode, r2.stderr
    assert (a / "timeseries.csv").read_bytes() == (b / "timeseries.csv").read_bytes()
    assert (a / "scenario.toml").read_text().split("\n", 1)[1] == (b / "scenario.toml").read_text().split("\n", 1)[1]
    assert json.loads((a / "summary.json").read_text())["seed"] == 11


def test_every_shipped_scenario_round_trips_through_its_toml(tmp_path):
    import tomllib

    from tests.conftest import SCENARIOS
    from uavcosim.io.scenario_toml import dump_scenario
    from uavcosim.scenario import load_scenario

    assert SCENARIOS
    for f in SCENARIOS:
        sc = load_scenario(f)
        back = parse_scenario(tomllib.loads(dump_scenario(sc)), str(f))
        assert dataclasses.replace(back, source=sc.source) == sc, f


def test_run_json_records_version_commit_command_libraries_and_aircraft(tmp_path):
    from uavcosim import __version__

    sc = parse_scenario(SHORT, "short")
    r = simulate(sc, plant="jsbsim", progress=False)
    r.write(tmp_path, plots=False, argv=["uavcosim", "run", "short.toml"])
    rec = json.loads((tmp_path / "run.json").read_text())
    assert rec["uavcosim_version"] == __version__ and rec["command"] == ["uavcosim", "run", "short.toml"]
    assert set(rec["libraries"]) >= {"jsbsim", "numpy", "numba", "scipy", "pymavlink", "python"}
    import jsbsim
    import numpy

    assert rec["libraries"]["numpy"] == numpy.__version__ and rec["libraries"]["jsbsim"] == jsbsim.__version__
    if (ROOT / ".git").exists():
        assert len(rec["git"]["commit"]) == 40 and isinstance(rec["git"]["dirty"], bool)
    import hashlib

    assert rec["plant"] == "jsbsim" and rec["aircraft"] == "aerosonde"   # the default aircraft
    assert Path(rec["aircraft_file"]).name == "aerosonde.xml"
    assert rec["aircraft_sha256"] == hashlib.sha256(Path(rec["aircraft_file"]).read_bytes()).hexdigest()


def test_a_new_run_replaces_the_previous_set_and_keeps_the_users_files(tmp_path):
    sc = parse_scenario(SHORT, "short")
    out = tmp_path / "run"
    simulate(sc, plant="simplified", progress=False).write(out, plots=True)
    figs = {p.name for p in out.glob("*.png")}
    assert figs
    (out / "notes.txt").write_text("mine")
    (out / "mine").mkdir()
    (out / "mine" / "data.csv").write_text("1,2\n")
    sc2 = dataclasses.replace(sc, duration_s=6.0)
    simulate(sc2, plant="simplified", progress=False).write(out, plots=False)
    summary = _complete_set(out)
    assert summary["sim_time_s"] == pytest.approx(6.0)
    assert not list(out.glob("*.png"))                       # the old figures went with the old set
    assert (out / "notes.txt").read_text() == "mine" and (out / "mine" / "data.csv").read_text() == "1,2\n"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".uavcosim-tmp-")]


@pytest.mark.parametrize("where", ["uavcosim.io.results.SimResult.to_csv", "uavcosim.io.plots.plot_run",
                                   "uavcosim.io.scenario_toml.dump_scenario"])
def test_an_interrupt_while_writing_leaves_the_previous_set(tmp_path, monkeypatch, where):
    sc = parse_scenario(SHORT, "short")
    out = tmp_path / "run"
    simulate(sc, plant="simplified", progress=False).write(out, plots=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    second = simulate(dataclasses.replace(sc, duration_s=6.0), plant="simplified", progress=False)

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    mod, _, attr = where.rpartition(".")
    import importlib

    try:
        target = importlib.import_module(mod)
    except ImportError:
        mod, _, cls = mod.rpartition(".")
        target = getattr(importlib.import_module(mod), cls)
    monkeypatch.setattr(target, attr, interrupted)
    with pytest.raises(KeyboardInterrupt):
        second.write(out, plots=True)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".uavcosim-tmp-")]


@pytest.mark.parametrize(("sig", "delay_s", "plant"), [(signal.SIGTERM, 0.0, "simplified"),
                                                       (signal.SIGINT, 6.0, "simplified"),
                                                       (signal.SIGTERM, 5.0, "jsbsim")])
def test_a_signal_at_any_time_leaves_a_complete_set(tmp_path, short_file, sig, delay_s, plant):
    """A real ``uavcosim run`` killed by SIGTERM or SIGINT at several moments (import, set-up and compile, flight,
    writing): the directory then holds the previous complete set (a first run made beforehand) or a complete new
    one, never a mix; no temporary directory or JSBSim scratch directory is left."""
    out = tmp_path / "run"
    first = _cli("run", str(short_file), "--plant", "simplified", "--out", str(out), "--quiet")
    assert first.returncode in (0, 1), first.stderr
    prev = (out / "summary.json").read_bytes()
    env = dict(os.environ, MPLBACKEND="Agg", TMPDIR=str(tmp_path))
    proc = subprocess.Popen([sys.executable, "-m", "uavcosim", "run", str(short_file), "--out", str(out), "--quiet",
                             "--seed", "5", "--plant", plant], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    time.sleep(delay_s)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert "Traceback" not in err, err
    summary = _complete_set(out)
    # one run's set, never a mix: the summary, the resolved scenario and the record agree on the seed
    import tomllib

    seed = tomllib.loads((out / "scenario.toml").read_text())["seed"]
    command = json.loads((out / "run.json").read_text())["command"]
    assert summary["seed"] == seed == (5 if "5" in command else 3), (summary["seed"], seed, command)
    if seed == 3:   # the previous set, untouched
        assert (out / "summary.json").read_bytes() == prev
    assert proc.returncode in (0, 1, 130, -sig), (proc.returncode, err)   # -sig: killed before the CLI's handler
    if proc.returncode in (0, 1):   # it finished: the new set is in place
        assert seed == 5
    assert not [p for p in tmp_path.iterdir() if p.name.startswith((".uavcosim-tmp-", "uavcosim-jsbsim-"))]


@pytest.mark.parametrize("where", ["uavcosim.sim.ClosedLoop.pace", "uavcosim.io.plots.plot_run"])
def test_an_interrupt_python_swallows_still_stops_the_run(tmp_path, short_file, monkeypatch, capsys, where):
    """SIGINT landing in a weakref callback (or any code whose exceptions Python reports as "ignored") loses its
    KeyboardInterrupt; the kept stop request ends the run at the next safe point (the loop's tick, the output
    swap) before the patched step runs again: exit 130, the previous set untouched, and no traceback printed (a CI run
    saw one, and the run went on)."""
    import importlib
    import weakref

    from uavcosim import cli

    out = tmp_path / "run"
    assert cli.main(["run", str(short_file), "--plant", "simplified", "--out", str(out), "--quiet", "--no-plots"]) \
        in (0, 1)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    mod, _, attr = where.rpartition(".")
    try:
        owner = importlib.import_module(mod)
    except ImportError:
        mod, _, cls = mod.rpartition(".")
        owner = getattr(importlib.import_module(mod), cls)
    original, fired = getattr(owner, attr), []

    def swallowed(*a, **k):
        fired.append(1)
        if len(fired) == 1:

            class Doomed:
                pass

            doomed = Doomed()
            ref = weakref.ref(doomed, lambda _: cli._interrupt(signal.SIGINT, None))
            del doomed   # the callback's KeyboardInterrupt is "ignored" by Python
            assert ref() is None
        return original(*a, **k)

    monkeypatch.setattr(owner, attr, swallowed)
    capsys.readouterr()
    code = cli.main(["run", str(short_file), "--plant", "simplified", "--out", str(out), "--quiet", "--seed", "5"])
    err = capsys.readouterr().err
    assert code == 130, err
    assert len(fired) == 1, f"{len(fired) - 1} more calls after the interrupt: the run went on"
    assert "Traceback" not in err and "ignored" not in err, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def _interrupt_in_compiled_code():
    """What Python raises when SIGINT lands inside a numba call: the interrupt is pending when the call returns."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as ki:
        raise SystemError("CPUDispatcher(<function _path_curve>) returned a result with an exception set") from ki


def test_an_interrupt_inside_compiled_code_stops_the_run_as_an_interrupt(tmp_path, short_file, monkeypatch,
                                                                         capsys):
    """A campaign once recorded a Ctrl-C as a failed encounter ("SystemError: CPUDispatcher(_path_curve) returned a
    result with an exception set"), and a run would end with a traceback: both are an interrupt (exit 130)."""
    from uavcosim import cli, stop
    from uavcosim.sim import ClosedLoop

    assert stop.interrupted(SystemError("x").with_traceback(None)) is False
    try:
        _interrupt_in_compiled_code()
    except SystemError as e:
        assert stop.interrupted(e)
    calls = []

    def pace(self, t):
        calls.append(t)
        if len(calls) == 3:
            _interrupt_in_compiled_code()

    monkeypatch.setattr(ClosedLoop, "pace", pace)
    out = tmp_path / "run"
    code = cli.main(["run", str(short_file), "--plant", "simplified", "--out", str(out), "--quiet", "--no-plots"])
    err = capsys.readouterr().err
    assert code == 130, err
    assert "Traceback" not in err and "interrupted" in err, err
    assert len(calls) == 3
    monkeypatch.setattr(ClosedLoop, "pace", lambda self, t: (_ for _ in ()).throw(SystemError("a real failure")))
    with pytest.raises(SystemError, match="a real failure"):   # not an interrupt: not turned into one
        cli.main(["run", str(short_file), "--plant", "simplified", "--out", str(out), "--quiet", "--no-plots"])


def test_a_failing_figure_does_not_lose_the_run(tmp_path, monkeypatch, capsys):
    import uavcosim.io.plots as plots

    def broken(*a, **k):
        (Path(a[1]) / "half.png").write_bytes(b"\x89PNG")   # a figure half written before the failure
        raise RuntimeError("mathtext\nparse error")

    monkeypatch.setattr(plots, "plot_run", broken)
    r = simulate(parse_scenario(SHORT, "short"), plant="simplified", progress=False)
    written = r.write(tmp_path / "run", plots=True)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("uavcosim: warning: figures skipped") and "mathtext parse" in err[0]
    assert not (tmp_path / "run" / "half.png").exists()
    assert {p.name for p in written} == RUN_FILES - {MANIFEST}
    _complete_set(tmp_path / "run")


@pytest.mark.parametrize("out", ["", "   "])
def test_an_empty_out_is_refused_in_one_line(tmp_path, short_file, out):
    r = _cli("run", str(short_file), "--plant", "simplified", "--out", out, cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--out" in r.stderr, r.stderr
    assert not list(tmp_path.iterdir())


def test_an_out_under_a_file_is_refused_before_flying(tmp_path, short_file):
    f = tmp_path / "afile"
    f.write_text("x")
    t0 = time.perf_counter()
    r = _cli("run", str(short_file), "--plant", "simplified", "--out", str(f / "sub"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "is a file" in r.stderr, r.stderr
    assert time.perf_counter() - t0 < 30.0   # refused at once, not after the flight
    assert f.read_text() == "x"


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes everywhere")
def test_an_unwritable_out_is_refused_in_one_line(tmp_path, short_file):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        r = _cli("run", str(short_file), "--plant", "simplified", "--out", str(ro / "run"))
    finally:
        ro.chmod(0o700)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "not writable" in r.stderr, r.stderr


def test_argparse_errors_fit_on_one_line():
    r = _cli("run", "--bogus")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--help" in r.stderr, r.stderr


def test_a_full_stdout_is_no_traceback(short_file):
    with open(os.devnull if not Path("/dev/full").exists() else "/dev/full", "w") as full:
        r = subprocess.run([sys.executable, "-m", "uavcosim", "validate", str(short_file)], stdout=full,
                           stderr=subprocess.PIPE, text=True, timeout=120)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr


def test_the_ground_truth_is_computed_as_the_flight_reaches_it(monkeypatch):
    """Chunks of 7 ticks give the same channels, bit for bit, as the default chunks; and a duration 10 000 times the
    flight computes (and holds) only the chunks the flight reached (before: every tick of the duration, ~1 GB)."""
    from uavcosim.sim import ClosedLoop, GroundTruth

    sc = parse_scenario(dict(SHORT, duration_s=300.0), "short")
    ref = simulate(sc, plant="simplified", progress=False)
    assert ref.summary.outcome == "reached_target"
    monkeypatch.setattr(GroundTruth, "CHUNK_TICKS", 7)
    small = simulate(sc, plant="simplified", progress=False)
    for k, v in ref.channels.items():
        np.testing.assert_array_equal(small[k], v, err_msg=k)
    monkeypatch.undo()

    loop = ClosedLoop(dataclasses.replace(sc, duration_s=300_000.0), "simplified", progress=False)
    long = loop.run()
    flown = len(long["t_s"])
    held = sum(len(chunk[0]) for chunk in loop.truth._done)
    assert flown < held <= flown + 10_000, (flown, held, loop.n_ticks)   # 10 000 ticks: 200 s at 50 Hz
    assert loop.n_ticks > 1000 * held


def test_a_state_that_is_not_finite_ends_the_run_as_diverged():
    sc = parse_scenario(SHORT, "short")
    # built in code past validation: an intruder so fast that its position overflows after 1 s
    fast = dataclasses.replace(sc, intruders=(IntruderSpec((900.0, 300.0), (-1.7e308, 0.0)),))
    with np.errstate(over="ignore", invalid="ignore"):
        r = simulate(fast, plant="simplified", progress=False)
    assert r.summary.outcome == "diverged" and "not finite" in r.summary.reason, r.summary
    assert not r.success

    from uavcosim.plants.simplified import SimplifiedPlant

    class GoesNaN(SimplifiedPlant):
        def step(self, cmd, dt_s):
            s = super().step(cmd, dt_s)
            return s._replace(x_m=float("nan")) if s.t_s > 2.0 else s

    r = simulate(sc, plant="simplified", progress=False, plant_factory=lambda s: GoesNaN())
    assert r.summary.outcome == "diverged" and "not finite" in r.summary.reason
    assert 1.9 <= r.summary.sim_time_s <= 2.1   # the last logged tick is the one whose step gave the NaN


@pytest.mark.parametrize("rel", [".", "..", "/"])
def test_an_out_that_would_replace_the_working_directory_or_a_root_is_refused(tmp_path, monkeypatch, rel):
    from uavcosim.errors import UsageError
    from uavcosim.io.atomic import check_output_dir

    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    with pytest.raises(UsageError, match="working directory|root or mount point"):
        check_output_dir(rel)


def test_a_symlinked_out_writes_into_its_target_and_stays_a_link(tmp_path):
    target = tmp_path / "real"
    target.mkdir()
    (target / "mine.txt").write_text("kept")
    link = tmp_path / "link"
    link.symlink_to(target)
    simulate(parse_scenario(SHORT, "short"), plant="simplified", progress=False).write(link, plots=False)
    assert link.is_symlink() and (target / "summary.json").is_file() and (target / "mine.txt").read_text() == "kept"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".uavcosim-")]


def test_without_renameat2_the_swap_still_keeps_a_complete_set(tmp_path, monkeypatch):
    """Where renameat2 is missing the swap is two renames; a failure of the second puts the previous set back."""
    import uavcosim.io.atomic as atomic

    monkeypatch.setattr(atomic, "_exchange", lambda a, b: False)
    sc = parse_scenario(SHORT, "short")
    out = tmp_path / "run"
    simulate(sc, plant="simplified", progress=False).write(out, plots=False)
    (out / "mine.txt").write_text("kept")
    r6 = simulate(dataclasses.replace(sc, duration_s=6.0), plant="simplified", progress=False)
    r6.write(out, plots=False)
    assert _complete_set(out)["sim_time_s"] == pytest.approx(6.0) and (out / "mine.txt").read_text() == "kept"
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real_rename, calls = os.rename, []

    def second_fails(a, b):
        calls.append((a, b))
        if len(calls) == 2:
            raise OSError("disk gone")
        return real_rename(a, b)

    monkeypatch.setattr(atomic.os, "rename", second_fails)
    with pytest.raises(OSError, match="disk gone"):
        simulate(sc, plant="simplified", progress=False).write(out, plots=False)
    monkeypatch.setattr(atomic.os, "rename", real_rename)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".uavcosim-")]


def test_leftovers_of_killed_runs_are_cleaned_and_a_live_runs_are_not(tmp_path):
    from uavcosim.io.atomic import _TMP_PREFIX

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True,
                          check=True).stdout.strip()
    out = tmp_path / "run"
    stale = tmp_path / f"{_TMP_PREFIX}tmp~{dead}~run~abc"
    live = tmp_path / f"{_TMP_PREFIX}tmp~{os.getpid()}~run~def"
    other = tmp_path / f"{_TMP_PREFIX}tmp~{dead}~run-2~ghi"
    aside = tmp_path / f"{_TMP_PREFIX}old~{dead}~run~jkl"   # a previous set moved aside by a killed two-rename swap
    for d in (stale, live, other, aside):
        d.mkdir()
    (aside / "summary.json").write_text("{}")
    from uavcosim.io.atomic import _leftovers

    _leftovers(out)
    assert not stale.exists() and live.exists() and other.exists()
    assert (out / "summary.json").read_text() == "{}" and not aside.exists()   # put back, not deleted


def test_the_directory_keeps_its_mode(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    out.chmod(0o750)
    simulate(parse_scenario(SHORT, "short"), plant="simplified", progress=False).write(out, plots=False)
    assert out.stat().st_mode & 0o777 == 0o750


def test_an_export_into_the_run_directory_goes_with_its_set(tmp_path):
    from uavcosim.io.export import write_geojson

    sc = parse_scenario(SHORT, "short")
    out = tmp_path / "run"
    simulate(sc, plant="simplified", progress=False).write(out, plots=False)
    write_geojson(out)
    assert (out / "track.geojson").is_file()
    simulate(dataclasses.replace(sc, duration_s=6.0), plant="simplified", progress=False).write(out, plots=False)
    assert not (out / "track.geojson").exists()   # it described the previous flight


def test_a_closed_loop_flies_once_and_leaves_a_callers_plant_open():
    from uavcosim.errors import SetupError
    from uavcosim.plants.simplified import SimplifiedPlant
    from uavcosim.sim import ClosedLoop

    sc = parse_scenario(dict(SHORT, duration_s=2.0), "short")
    plant = SimplifiedPlant()
    loop = ClosedLoop(sc, plant, progress=False)
    loop.run()
    assert not plant._closed                  # not closed: still the caller's
    plant.close()
    with pytest.raises(SetupError, match="flies once"):
        loop.run()
