"""Hostile and careless input (issue 11 item 6): one line on stderr, exit 2, nothing written.

Every class of input that used to pass validation and then end in a traceback, a hang or gigabytes of memory is
refused by the loader (:func:`uavcosim.scenario.validate`) as a :class:`ScenarioError` naming the field, so that
``uavcosim validate``, ``uavcosim run`` and the Python API (``load_scenario``, ``parse_scenario``, ``replace``)
all refuse it; a condition only the plant can judge (an untrimmable altitude or speed, an unknown aircraft) is a
:class:`PlantSetupError`, which ``uavcosim run`` reports the same way. docs/reliability.md lists the classes, the
messages and the bounds.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import subprocess
import sys
import time
import tomllib
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from tests.conftest import SCENARIOS, scenario_file
from uavcosim.errors import InputError
from uavcosim.scenario import (
    MAX_TURN_RADIUS_CELLS,
    MEMORY_LIMIT_BYTES,
    Rect,
    ScenarioError,
    load_scenario,
    memory_estimate,
    parse_scenario,
    planner_memory_bytes,
    replace,
    to_document,
)

CASE1_TEXT = scenario_file("case1_static").read_text()
CASE1 = tomllib.loads(CASE1_TEXT)


def _doc(**changes) -> dict:
    """case1's document with ``section.key`` (or top-level) values replaced."""
    d = copy.deepcopy(CASE1)
    for key, value in changes.items():
        node = d
        *head, last = key.split(".")
        for k in head:
            node = node.setdefault(k, {})
        node[last] = value
    return d


def _deep_list(n: int) -> list:
    v: list = []
    for _ in range(n):
        v = [v]
    return v


def _deep_table(n: int) -> dict:
    v: dict = {"a": 1}
    for _ in range(n):
        v = {"a": v}
    return v


def _rects(n: int) -> list[dict]:
    """``n`` small rectangles clear of case1's start and target."""
    return [{"min_m": [100.0 + (k % 70) * 30.0, 5.0 + (k // 70) * 0.01], "max_m": [101.0 + (k % 70) * 30.0, 6.0]}
            for k in range(n)]


def _intruders(n: int) -> list[dict]:
    return [{"position_m": [2000.0, 10.0 + k], "velocity_mps": [-10.0, 0.0]} for k in range(n)]


# (id, the document, the key path the error names, words of the message)
DOC_CASES = [
    ("int-300-digits", _doc(seed=10**300), "seed", "an integer of 301 digits"),
    ("int-5000-digits", _doc(seed=-(10**5000)), "seed", "an integer of 5001 digits"),
    ("int-speed-400-digits", _doc(**{"uav.speed_mps": 10**400}), "uav.speed_mps", "must be finite"),
    ("speed-1e300", _doc(**{"uav.speed_mps": 1e300}), "uav.speed_mps", "<= 1000"),
    ("cell-1e300", _doc(**{"grid.cell_m": 1e300}), "grid.cell_m", "<= 1000"),
    ("grid-cells", _doc(**{"grid.size": [80, 10**30]}), "grid.size", "at most 10000 cells"),
    ("horizon", _doc(**{"planner.horizon_steps": 10**12}), "planner.horizon_steps", "in [1, 10000]"),
    ("reward-1e308", _doc(**{"planner.reward_target": 1e308}), "planner.reward_target", "<= 1e+06"),
    ("coordinate-1e300", _doc(forbidden=[{"min_m": [-1e300, 0.0], "max_m": [10.0, 10.0]}]), "forbidden[0].min_m",
     "within [-1e+07, 1e+07] m"),
    ("nested-list-5000", _doc(x=_deep_list(5000)), "x", "nested deeper than 16"),
    ("nested-table-5000", _doc(planner=_deep_table(5000)), "planner.a.a", "nested deeper than 16"),
    ("nested-in-value", _doc(**{"uav.position_m": [_deep_list(40), 1.0]}), "uav.position_m", "nested deeper"),
    ("seed-2**63", _doc(seed=2**63), "seed", ">= 0 and < 2**63"),
    ("seed-negative", _doc(seed=-1), "seed", ">= 0 and < 2**63"),
    ("latitude-89.5", _doc(plant={"origin_lat_deg": 89.5}), "plant.origin_lat_deg", "in [-89, 89]"),
    ("latitude-minus-90", _doc(plant={"origin_lat_deg": -90.0}), "plant.origin_lat_deg", "in [-89, 89]"),
    ("longitude-180.5", _doc(plant={"origin_lon_deg": 180.5}), "plant.origin_lon_deg", "in [-180, 180]"),
    ("plant-rate-4000", _doc(plant={"rate_hz": 4000.0}), "plant.rate_hz", "<= 2000"),
    ("noise-sample-1e-300", _doc(**{"noise.sample_time_s": 1e-300}), "noise.sample_time_s",
     "at least one control period"),
    ("noise-sample-below-period", _doc(**{"noise.sample_time_s": 0.019}), "noise.sample_time_s",
     "(1/50 Hz = 0.02 s)"),
    ("name-2MB", _doc(name="n" * 2_000_000), "name", "at most 200 characters, got 2000000"),
    ("name-newline", _doc(name="two\nlines"), "name", "U+000A"),
    ("name-control", _doc(name="bell\x07"), "name", "U+0007"),
    ("aircraft-2MB", _doc(**{"uav.aircraft": "a" * 2_000_000}), "uav.aircraft", "at most 200"),
    ("description-too-long", _doc(description="d" * 10_001), "description", "at most 10000"),
    ("rectangles-20000", _doc(forbidden=_rects(20_000)), "forbidden", "at most 1000 are allowed"),
    ("intruders-200", _doc(intruders=_intruders(200)), "intruders", "at most 100 are allowed"),
    ("maneuvers-2000", _doc(intruders=[{**_intruders(1)[0], "maneuvers": [{"at_s": 1.0 + k, "turn_rate_deg_s": 1.0}
                                                                          for k in range(2000)]}]),
     "intruders[0].maneuvers", "at most 1000"),
    ("intruder-speed-1e300", _doc(intruders=[{"position_m": [2000.0, 300.0], "velocity_mps": [1e300, 0.0]}]),
     "intruders[0].velocity_mps", "within [-1000, 1000] m/s"),
    ("maneuver-speed-1e300", _doc(intruders=[{**_intruders(1)[0], "maneuvers": [{"at_s": 1.0,
                                                                                  "velocity_mps": [0.0, -1e300]}]}]),
     "intruders[0].maneuvers[0].velocity_mps", "within [-1000, 1000] m/s"),
    ("target-speed-1e300", _doc(**{"target.velocity_mps": [0.0, 1e300]}), "target.velocity_mps", "m/s on each axis"),
    ("duration-1e6", _doc(duration_s=1e6), "duration_s", "<= 86400"),
    ("duration-24h-at-50Hz", _doc(duration_s=86_400.0), "duration_s", "per-tick logs and ground truth"),
    ("memory-policy-iteration-400x400x300",
     _doc(grid={"cell_m": 30.0, "size": [400, 400]},
          planner={"horizon_steps": 300, "solver": "policy-iteration", "model": "paper"}),
     "grid.size", "policy iteration's flattened MDP"),
    ("memory-kinematic-400x400x300", _doc(grid={"cell_m": 30.0, "size": [400, 400]}, planner={"horizon_steps": 300}),
     "grid.size", "kinematic value and policy tables"),
    ("kinematic-turn-radius", _doc(**{"uav.speed_mps": 40.0}), "uav.speed_mps", "fit only up to 9.65 cells"),
    ("kinematic-crawl", _doc(**{"uav.speed_mps": 1e-5}), "uav.speed_mps", "layers a primitive spans at 1e-05 m/s"),
    ("kinematic-crawl-5e-324", _doc(**{"uav.speed_mps": 5e-324}), "uav.speed_mps", "more than 1e+300 GiB"),
    ("not-a-table", [1, 2, 3], "", "expected a table"),
    ("non-string-key", {**CASE1, 7: 1}, "7", "keys must be strings"),
    ("unknown-key-2MB", _doc(**{"k" * 2_000_000: 1}), "'kkkkkkkk", "unknown key"),
]


def _problem_keys(e: ScenarioError) -> list[str]:
    return [k for k, _ in e.problems]


def _one_short_line(text: str) -> None:
    assert "\n" not in text and "Traceback" not in text
    assert len(text) < 2000, len(text)


@pytest.mark.parametrize(("doc", "key", "words"), [c[1:] for c in DOC_CASES], ids=[c[0] for c in DOC_CASES])
def test_parse_scenario_refuses_naming_the_field(doc, key, words):
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc, source="hostile.toml")
    assert time.perf_counter() - t0 < 10.0
    e = info.value
    assert isinstance(e, InputError)
    assert any(k.startswith(key) for k in _problem_keys(e)), e.problems
    assert words in str(e), str(e)[:500]
    assert str(e).startswith("hostile.toml: ")
    _one_short_line(str(e))


def test_a_dollar_or_any_printable_name_is_accepted_and_escaped_in_figures():
    """A name that would break matplotlib's mathtext is valid; the figures escape it (io.plots.escape_mathtext)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uavcosim.io.plots import _title

    for name in ("cost $x^2$ {a} \\", "$", "a $\\frac{1}{$", "naïve – ünïcode ✈", "x" * 200):
        sc = parse_scenario(_doc(name=name))
        assert sc.name == name
        fig, ax = plt.subplots()
        ax.set_title(_title(sc, "trajectory"))
        fig.canvas.draw()   # raises ValueError on bad mathtext
        assert ax.get_title() == _title(sc, "trajectory")
        plt.close(fig)


def test_the_default_name_of_a_strange_file_is_printable(tmp_path):
    f = tmp_path / ("x" * 230 + "\x01.toml")
    f.write_text(CASE1_TEXT.replace('name = "case1_static"\n', ""))
    sc = load_scenario(f)
    assert sc.name.isprintable() and len(sc.name) == 200


# ---------------------------------------------------------------- the file path: tomllib and the file itself

FILE_CASES = [
    ("int-5000-digits", CASE1_TEXT.replace("seed = 1", "seed = " + "9" * 5000), "",
     "line 5: an integer of 5000 digits"),
    ("inline-array-5000", CASE1_TEXT + "x = " + "[" * 5000 + "]" * 5000 + "\n", "", "nested too deeply"),
    ("inline-table-5000", CASE1_TEXT.replace("seed = 1", "seed = 1\nx = " + "{a = " * 5000 + "1" + "}" * 5000),
     "", "nested too deeply"),
    ("dotted-key-5000", CASE1_TEXT.replace("seed = 1", "seed = 1\n" + "a." * 5000 + "b = 1"), "a.a.a",
     "nested deeper than 16"),
    ("table-header-3000", CASE1_TEXT + "\n[" + ".".join(["a"] * 3000) + "]\nb = 1\n", "a.a.a", "nested deeper"),
    ("float-1e400", CASE1_TEXT.replace("speed_mps = 30.0", "speed_mps = 1e400"), "uav.speed_mps", "finite"),
    ("huge-file", CASE1_TEXT + "#" * (17 * 1024**2) + "\n", "", "larger than 16 MiB"),
]


@pytest.mark.parametrize(("text", "key", "words"), [c[1:] for c in FILE_CASES], ids=[c[0] for c in FILE_CASES])
def test_load_scenario_refuses_a_hostile_file(tmp_path, text, key, words):
    f = tmp_path / "hostile.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(f)
    assert words in str(info.value), str(info.value)[:300]
    assert any(k.startswith(key) for k in _problem_keys(info.value))
    _one_short_line(str(info.value))


def test_a_device_that_never_ends_is_refused_by_size():
    with pytest.raises(ScenarioError, match="larger than 16 MiB"):
        load_scenario("/dev/zero")


# ---------------------------------------------------------------- the Python API: replace and validate

def test_replace_refuses_what_the_loader_refuses():
    sc = load_scenario(scenario_file("case1_static"))
    for key, value, words in (
        ("seed", 2**63, "< 2**63"), ("seed", 10**5000, "an integer of 5001 digits"),
        ("uav.speed_mps", 1e300, "<= 1000"), ("plant.origin_lat_deg", 89.9, "[-89, 89]"),
        ("plant.rate_hz", 2050.0, "<= 2000"), ("noise.sample_time_s", 1e-300, "one control period"),
        ("name", "n" * 2_000_000, "at most 200"), ("name", "a\u2028b", "U+2028"),
        ("duration_s", 1e6, "<= 86400"), ("uav.position_m", (_deep_list(5000), 1.0), "two numbers"),
        ("forbidden", tuple(Rect((100.0 + k, 5.0), (100.5 + k, 6.0)) for k in range(20_000)), "at most 1000"),
        ("planner.horizon_steps", 10**400, "in [1, 10000]"),
        ("source", "s" * 5000, "at most 4096"),
    ):
        with pytest.raises(ScenarioError) as info:
            replace(sc, **{key: value})
        assert key in _problem_keys(info.value) and words in str(info.value), (key, str(info.value)[:300])
        _one_short_line(str(info.value))


@pytest.mark.parametrize(("key", "hint"), [("planner.discont", "did you mean 'discount'"),
                                           ("plannr.discount", "did you mean 'planner'"),
                                           ("sed", "did you mean 'seed'"),
                                           ("noise.sample_time", "did you mean 'sample_time_s'"),
                                           ("k" * 100_000, "unknown key")])
def test_replace_suggests_the_key_meant(key, hint):
    sc = load_scenario(scenario_file("case1_static"))
    with pytest.raises(ScenarioError) as info:
        replace(sc, **{key: 1.0})
    assert hint in str(info.value)
    _one_short_line(str(info.value))


def test_a_cyclic_document_is_refused_as_too_deep():
    d = _doc()
    d["planner"]["loop"] = d["planner"]
    with pytest.raises(ScenarioError, match="nested deeper than 16"):
        parse_scenario(d)


def test_at_most_20_problems_are_written_and_all_are_kept():
    d = _doc(forbidden=[{"min_m": [1.0, 1.0], "max_m": [0.0, 0.0]}] * 1000)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(d)
    assert len(info.value.problems) == 1000
    assert "and 980 more problems" in str(info.value)
    _one_short_line(str(info.value))


def test_every_bound_at_once_still_loads():
    """The largest valid document: 1000 rectangles, 100 intruders with 1000 maneuvers each, every number at its
    bound; it loads in a few seconds and round-trips."""
    d = _doc(forbidden=_rects(996) + CASE1["forbidden"], duration_s=3600.0, seed=2**63 - 1,
             intruders=[{**it, "maneuvers": [{"at_s": 0.5 * m, "turn_rate_deg_s": 30.0 * (-1) ** m}
                                             for m in range(1000)]} for it in _intruders(100)],
             plant={"rate_hz": 2000.0, "origin_lat_deg": -89.0, "origin_lon_deg": 180.0},
             name="$" * 200, description="d" * 10_000)
    d["controller"]["rate_hz"] = 50.0
    t0 = time.perf_counter()
    sc = parse_scenario(d)
    assert time.perf_counter() - t0 < 20.0
    assert len(sc.forbidden) == 1000 and len(sc.intruders) == 100 and sc.seed == 2**63 - 1
    assert parse_scenario(to_document(sc)) == sc


# ---------------------------------------------------------------- the kinematic model's turn radius

def test_the_turn_radius_bound_keeps_every_primitive_inside_the_solver_padding():
    """MAX_TURN_RADIUS_CELLS against the planner's own primitives and padding: at the bound every primitive ends
    within PAD - 1 cells (the landing plus one sideward cell fit the padding); just above the measured threshold
    4 (1 + sqrt 2) one does not. The primitives' span in layers is within the memory estimate's bound."""
    from uavcosim.planner.kinematic import PAD
    from uavcosim.planner.primitives import build_primitives
    from uavcosim.scenario import KINEMATIC_PAD_CELLS, _kinematic_extra_layers

    assert PAD == KINEMATIC_PAD_CELLS
    for rho, fits in ((MAX_TURN_RADIUS_CELLS, True), (4 * (1 + math.sqrt(2)) + 1e-3, False)):
        ps = build_primitives(30.0, 30.0, 1.0, rho * 30.0)
        reach = max(int(np.abs(ps.di).max()), int(np.abs(ps.dj).max())) + 1
        assert (reach <= PAD) is fits, (rho, reach)
        if fits:   # the speed that gives this radius at the default reference roll
            v = math.sqrt(rho * 30.0 * 9.80665 * math.tan(math.radians(25.0)))
            sc = parse_scenario(_doc(**{"uav.speed_mps": v * (1 - 1e-9)}))
            assert ps.max_layers <= _kinematic_extra_layers(sc) < ps.max_layers + 12


def test_the_paper_model_has_no_turn_radius_bound():
    sc = parse_scenario(_doc(**{"uav.speed_mps": 40.0, "planner.model": "paper"}))
    assert sc.uav.speed_mps == 40.0
    with pytest.raises(ScenarioError) as info:
        replace(sc, **{"planner.model": "kinematic"})
    assert _problem_keys(info.value) == ["uav.speed_mps"]


# ---------------------------------------------------------------- the memory estimate against measurements

def _planner_doc(n: int, steps: int, planner: dict) -> dict:
    return {"duration_s": 10.0, "grid": {"cell_m": 30.0, "size": [n, n]},
            "uav": {"position_m": [45.0, 45.0]}, "target": {"position_m": [30.0 * n - 45.0, 30.0 * n - 45.0]},
            "intruders": [{"position_m": [15.0 * n, 45.0], "velocity_mps": [-10.0, 0.0]}],
            "planner": {"horizon_steps": steps, **planner}}


def _plan_peak_bytes(sc, warm) -> int:
    """tracemalloc's peak over building the planner and two plans that solve afresh (an intruder moved)."""
    from uavcosim.planner.api import Planner

    w = Planner(warm)   # compile (or load) every kernel the plans use outside the measurement: a cold numba cache
    wi = np.array([warm.intruders[0].position_m]), np.array([warm.intruders[0].velocity_mps])   # compiles in it
    w.plan(0.0, np.array(warm.uav.position_m), 0.0, *wi, np.array(warm.target.position_m), np.zeros(2))
    tracemalloc.start()
    try:
        pl = Planner(sc)
        ip, iv = np.array([sc.intruders[0].position_m]), np.array([sc.intruders[0].velocity_mps])
        for k in range(2):
            pl.plan(float(k), np.array(sc.uav.position_m), 0.0, ip + k * np.array([[-60.0, 30.0]]), iv,
                    np.array(sc.target.position_m), np.zeros(2))
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize(("n", "steps", "planner"), [
    (150, 60, {"model": "paper"}),
    (80, 40, {"model": "paper", "heading_in_state": True}),
    (40, 30, {"model": "paper", "solver": "policy-iteration"}),
    (80, 40, {}),
    (80, 40, {"value_dtype": "float64"}),
    (12, 10, {"solver": "policy-iteration"}),
], ids=["paper-fast", "paper-heading", "paper-policy-iteration", "kinematic-fast", "kinematic-fast-float64",
        "kinematic-policy-iteration"])
def test_the_planner_estimate_covers_what_the_planner_allocates(n, steps, planner, monkeypatch):
    import functools

    import uavcosim.planner.api as api

    monkeypatch.setattr(api, "build_primitives", functools.lru_cache(api.build_primitives))   # built once: 2.5 s
    sc = parse_scenario(_planner_doc(n, steps, planner))
    peak = _plan_peak_bytes(sc, parse_scenario(_planner_doc(10, 4, planner)))
    est = planner_memory_bytes(sc)
    assert peak <= est <= 1.8 * peak + 8e6, (peak, est)


def test_the_estimate_names_its_largest_part_and_the_key_to_change():
    sc = parse_scenario(_doc())
    terms = memory_estimate(sc)
    assert [t.bytes for t in terms] == sorted((t.bytes for t in terms), reverse=True)
    assert {t.key for t in terms} == {"grid.size", "duration_s", "planner.model"}   # the model: the capped search
    long = dataclasses.replace(sc, duration_s=86_400.0)
    assert memory_estimate(long)[0].name == "per-tick logs and ground truth"
    pi = dataclasses.replace(sc, grid=dataclasses.replace(sc.grid, size=(400, 400)), planner=dataclasses.replace(
        sc.planner, horizon_steps=300, solver=sc.planner.solver.POLICY_ITERATION, model=sc.planner.model.PAPER))
    # 400 x 400 x 301 layers: 48 million states of about 1.1 kB (it was estimated at 700 B and allocated more)
    assert 48e9 < planner_memory_bytes(pi) < 60e9
    assert sum(t.bytes for t in memory_estimate(sc)) < MEMORY_LIMIT_BYTES


def test_the_per_tick_estimate_covers_a_run():
    """A simplified-plant run: what the logs, the ground truth, the summary and the outputs take per tick."""
    from uavcosim.sim import simulate

    sc = load_scenario(scenario_file("case2_tracking"))
    base = replace(sc, **{"planner.model": "paper", "target.capture_radius_m": 1e-3, "duration_s": 5.0})
    simulate(base, plant="simplified", replan=False, progress=False)
    peaks = {}
    for dur in (40.0, 80.0):
        run = replace(base, duration_s=dur)
        tracemalloc.start()
        try:
            r = simulate(run, plant="simplified", replan=False, progress=False)
            r.to_csv(_tmp_csv())
            peaks[dur] = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
    ticks = 40.0 * run.controller.rate_hz
    measured = (peaks[80.0] - peaks[40.0]) / ticks

    def logs(dur: float) -> float:
        return next(t.bytes for t in memory_estimate(replace(base, duration_s=dur))
                    if t.name == "per-tick logs and ground truth")

    estimated = (logs(80.0) - logs(40.0)) / ticks
    assert measured <= estimated <= 2.0 * measured, (measured, estimated)


def _tmp_csv():
    import tempfile
    from pathlib import Path

    return Path(tempfile.mkdtemp()) / "t.csv"


# ---------------------------------------------------------------- the summary's clearance in linear memory

def _clearance_at_once(rects, xy):
    """rect_clearance as it was: one (points x rectangles) array."""
    xy = np.asarray(xy, dtype=float)
    lo = np.array([r.min_m for r in rects])
    hi = np.array([r.max_m for r in rects])
    p = xy[..., None, :]
    d_out = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    outside = np.hypot(d_out[..., 0], d_out[..., 1])
    inside = np.minimum(np.minimum(p - lo, hi - p)[..., 0], np.minimum(p - lo, hi - p)[..., 1])
    return np.where(outside > 0, outside, -inside).min(axis=-1)


def test_rect_clearance_is_chunked_bit_for_bit_and_in_linear_memory():
    from uavcosim.world import rect_clearance

    rng = np.random.default_rng(3)
    for n_rects in (1, 7, 1000):
        corners = rng.uniform(-500.0, 2000.0, (n_rects, 2))
        rects = tuple(Rect(tuple(c), tuple(c + rng.uniform(1.0, 300.0, 2))) for c in corners)
        for shape in ((2,), (9, 2), (70_001 if n_rects < 10 else 301, 2), (3, 50, 2), (0, 2)):
            xy = rng.uniform(-600.0, 2500.0, shape)
            if len(shape) == 2 and shape[0] > 10:
                xy[3] = np.nan
                xy[4] = corners[0]
            got, want = rect_clearance(rects, xy), _clearance_at_once(rects, xy)
            assert type(got) is type(want) and np.shape(got) == np.shape(want)
            assert np.asarray(got).tobytes() == np.asarray(want).tobytes()
    # 20 000 rectangles x 15 000 points: 45 GB at once; chunked, a few MB
    rects = tuple(Rect((float(k), 0.0), (k + 0.5, 0.5)) for k in range(20_000))
    xy = rng.uniform(0.0, 2000.0, (15_000, 2))
    tracemalloc.start()
    try:
        rect_clearance(rects, xy[:300])
        assert tracemalloc.get_traced_memory()[1] < 32e6
    finally:
        tracemalloc.stop()


# ---------------------------------------------------------------- the command line: exit 2, one line, no output

def _run(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "uavcosim", *args], capture_output=True, text=True,
                          timeout=timeout)


def _toml(value) -> str:
    if isinstance(value, str):
        import json
        return json.dumps(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else
                                                         ("inf" if value > 0 else "-inf"))
    return str(value)


def _dump(doc: dict) -> str:
    """A minimal TOML writer for case1-like documents (top-level scalars, tables, arrays of inline tables)."""
    lines = [f"{k} = {_toml(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{kk} = {_toml(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


CLI_CASES = [c for c in DOC_CASES if c[0] in {
    "int-300-digits", "speed-1e300", "seed-2**63", "latitude-89.5", "plant-rate-4000", "noise-sample-1e-300",
    "name-2MB", "rectangles-20000", "intruders-200", "intruder-speed-1e300", "duration-1e6",
    "duration-24h-at-50Hz", "memory-policy-iteration-400x400x300", "memory-kinematic-400x400x300",
    "kinematic-turn-radius"}]
CLI_FILES = [c for c in FILE_CASES if c[0] in {"int-5000-digits", "inline-array-5000", "inline-table-5000"}]


def _check_refused(r, out, key, words):
    assert r.returncode == 2, r.stdout + r.stderr[-2000:]
    assert r.stdout == ""
    line = r.stderr.rstrip("\n")
    assert line.count("\n") == 0, r.stderr[-3000:]
    assert line.startswith("uavcosim: error: ") and key in line and words in line, line[:500]
    assert len(line) < 2000
    assert not out.exists()


@pytest.mark.parametrize(("doc", "key", "words"), [c[1:] for c in CLI_CASES], ids=[c[0] for c in CLI_CASES])
def test_cli_run_refuses_with_one_line_and_writes_nothing(tmp_path, doc, key, words):
    f = tmp_path / "hostile.toml"
    f.write_text(_dump(doc))
    out = tmp_path / "out"
    _check_refused(_run("run", str(f), "--out", str(out), "--plant", "simplified", "--quiet"), out, key, words)


@pytest.mark.parametrize(("text", "key", "words"), [c[1:] for c in CLI_FILES], ids=[c[0] for c in CLI_FILES])
def test_cli_run_refuses_a_hostile_file(tmp_path, text, key, words):
    f = tmp_path / "hostile.toml"
    f.write_text(text)
    out = tmp_path / "out"
    _check_refused(_run("run", str(f), "--out", str(out), "--plant", "simplified", "--quiet"), out, key, words)
    r = _run("validate", str(f))
    assert r.returncode == 2 and r.stdout.count("\n") == 1 and words in r.stdout and "Traceback" not in r.stderr


# the plant judges these: JSBSim's trim (its own messages go into the one-line error), its aircraft directories
# (PlantSetupError, an InputError)
PLANT_CASES = [
    pytest.param({"uav.altitude_m": 15_000.0}, "JSBSim trim failed", id="altitude-untrimmable"),
    pytest.param({"uav.speed_mps": 70.0, "planner.model": "paper"}, "JSBSim trim failed", id="speed-untrimmable"),
    pytest.param({"uav.aircraft": "no_such_plane"}, "no_such_plane", id="aircraft-unknown"),
]   # (an aircraft name that is a path is refused by the loader itself: tests/test_cli_bad_input.py)


@pytest.mark.parametrize(("changes", "words"), PLANT_CASES)
def test_cli_run_reports_a_plant_setup_error_as_one_line(tmp_path, changes, words):
    doc = _doc(**{"duration_s": 5.0, **changes})
    parse_scenario(doc)   # valid for the loader: only the plant can tell
    f = tmp_path / "plant.toml"
    f.write_text(_dump(doc))
    out = tmp_path / "out"
    _check_refused(_run("run", str(f), "--out", str(out), "--quiet"), out, "", words)


def test_the_python_api_raises_the_plant_setup_error():
    from uavcosim.errors import PlantSetupError
    from uavcosim.sim import simulate

    sc = replace(load_scenario(scenario_file("case1_static")), **{"uav.aircraft": "no_such_plane",
                                                                    "duration_s": 1.0})
    with pytest.raises(PlantSetupError):
        simulate(sc, progress=False)


def test_a_strange_name_flies_and_draws(tmp_path):
    """Any printable name is a valid name: the run writes its figures (escaped) and its resolved scenario."""
    name = 'cost $x^2$ {a} \\ "quoted" ✈'
    doc = _doc(name=name, duration_s=5.0)
    f = tmp_path / "strange.toml"
    f.write_text(_dump(doc))
    out = tmp_path / "out"
    r = _run("run", str(f), "--out", str(out), "--plant", "simplified", "--quiet", timeout=300)
    assert r.returncode in (0, 1), r.stderr[-2000:]
    assert list(out.glob("*.png"))
    assert load_scenario(out / "scenario.toml").name == name


# ---------------------------------------------------------------- hypothesis: extreme values never crash

VALID_DOCS = [tomllib.loads(p.read_text()) for p in SCENARIOS]

_extreme = st.one_of(
    st.sampled_from([10**20, -(10**20), 10**400, -(10**5000), 2**63, 2**63 - 1, -1, 0, 1e308, -1e308, 1e-300,
                     -1e-300, 5e-324, math.nan, math.inf, -math.inf, -0.0, 0.0, -1.0, -30.0, 1e6, 86_401.0]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.builds(_deep_list, st.integers(15, 3000)),
    st.builds(_deep_table, st.integers(15, 3000)),
    st.builds(lambda n: "x" * n, st.sampled_from([0, 201, 10_001, 300_000])),
    st.lists(st.sampled_from([1e308, -1e308, math.nan, 10**400, 2.0]), min_size=1, max_size=3),
)


def _value_paths(doc, prefix=()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield prefix + (k,)
            yield from _value_paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for n, v in enumerate(doc):
            yield prefix + (n,)
            yield from _value_paths(v, prefix + (n,))


PATHS = [(n, p) for n, d in enumerate(VALID_DOCS) for p in _value_paths(d)]


@settings(max_examples=200, deadline=2000, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(picks=st.lists(st.tuples(st.sampled_from(PATHS), _extreme), min_size=1, max_size=3))
def test_extreme_values_at_random_keys_load_or_raise_scenario_error(picks):
    """Extreme numbers and deep nesting anywhere in a shipped scenario's document: the document loads into a
    scenario within the memory budget, or raises a ScenarioError with one short line; never anything else."""
    doc_n = picks[0][0][0]
    doc = copy.deepcopy(VALID_DOCS[doc_n])
    for (n, path), value in picks:
        if n != doc_n:
            continue
        node = doc
        try:
            for k in path[:-1]:
                node = node[k]
            node[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue
    try:
        sc = parse_scenario(doc, source="extreme.toml")
    except ScenarioError as e:
        event("refused")
        assert str(e).startswith("extreme.toml: ") and e.problems
        _one_short_line(str(e))
    else:
        event("loaded")
        assert sum(t.bytes for t in memory_estimate(sc)) <= MEMORY_LIMIT_BYTES
        assert parse_scenario(to_document(sc), source="extreme.toml") == sc
