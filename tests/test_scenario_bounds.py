"""Boundary values of every key that ``uavcosim.scenario.validate`` checks: below, at and above each bound
(negative, zero, the bound itself, just inside and just outside), NaN and infinity.

Each case is tried twice: on a built scenario through :func:`uavcosim.replace` (the Python API, which only
``validate`` guards) and through a document (:func:`parse_scenario`, the file path). A rejection must name the
key; an acceptance must keep the value.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import pytest

from uavcosim.scenario import (
    MEMORY_LIMIT_BYTES,
    IntruderSpec,
    Maneuver,
    Rect,
    Scenario,
    ScenarioError,
    memory_estimate,
    parse_scenario,
    planner_memory_bytes,
    replace,
    to_document,
)

# grid 600 x 300 m; the start, the target, one block and one intruder 455 m from the start
BASE_DOC = {
    "duration_s": 100.0, "seed": 1,
    "grid": {"cell_m": 30.0, "size": [20, 10]},
    "uav": {"position_m": [45.0, 45.0]},
    "target": {"position_m": [555.0, 255.0]},
    "forbidden": [{"min_m": [200.0, 100.0], "max_m": [300.0, 200.0]}],
    "intruders": [{"position_m": [500.0, 45.0], "velocity_mps": [-10.0, 0.0],
                   "maneuvers": [{"at_s": 5.0, "velocity_mps": [0.0, 10.0]}]}],
}
BASE = parse_scenario(BASE_DOC)
W, H = BASE.grid.extent_m
up, down = (lambda v: math.nextafter(v, math.inf)), (lambda v: math.nextafter(v, -math.inf))
EPS = 1e-9

# "just inside/outside" are one ulp or 1e-9 from the bound.
STRICTLY_POSITIVE = {   # key: the smallest value that is valid in BASE's context (0 < it)
    "duration_s": EPS, "planner.lookahead_s": EPS, "target.capture_radius_m": EPS,
    "controller.max_aileron_deg": EPS, "controller.max_rudder_deg": EPS,
    "controller.reference_max_roll_deg": 17.7,    # the kinematic model's turn radius must fit its primitives
    "controller.roll_natural_freq_rps": EPS,
    "controller.yaw_natural_freq_rps": EPS, "controller.damping_ratio": EPS,
    "noise.sample_time_s": 0.02,                  # one control period at 50 Hz
    "uav.altitude_m": EPS,
    "uav.speed_mps": 0.5,                         # the kinematic primitives' span in layers: memory grows as 1/V
}
# key: [(value, True if accepted, False if rejected naming the key, or the key the rejection names)]
CASES: dict[str, list[tuple[object, bool | str]]] = {
    key: [(-1.0, False), (-EPS, False), (-0.0, False), (0.0, False), (small, True)]
    for key, small in STRICTLY_POSITIVE.items()
}
CASES.update({
    # upper bounds against hostile input (docs/reliability.md): at the bound, and one ulp beyond
    **{key: [(hi, True), (up(hi), False), (1e300, False)] for key, hi in (
("planner.lookahead_s", 86_400.0), ("controller.max_aileron_deg", 90.0),
        ("controller.max_rudder_deg", 90.0), ("controller.roll_natural_freq_rps", 1000.0),
        ("controller.yaw_natural_freq_rps", 1000.0), ("controller.damping_ratio", 100.0),
        ("noise.roll_std_deg", 90.0), ("noise.yaw_std_deg", 90.0), ("noise.position_std_m", 1000.0),
        ("noise.sample_time_s", 3600.0), ("uav.altitude_m", 20_000.0), ("target.capture_radius_m", 1e7),
        ("planner.reward_target", 1e6), ("planner.reward_step", 1e6))},
    # 24 h is the bound; at 50 Hz the per-tick logs and plan records of more than about 12 h exceed the memory limit
    "duration_s": [(30_000.0, True), (86_400.0, "duration_s"), (up(86_400.0), False), (1e300, False)],
    "uav.heading_deg": [(-1e300, False), (down(-360.0), False), (-360.0, True), (360.0, True), (up(360.0), False)],
    "planner.reward_step": [(-1e300, False), (down(-1e6), False), (-1e6, True), (1e6, True), (up(1e6), False)],
    "target.velocity_mps": [((1000.0, -1000.0), True), ((up(1000.0), 0.0), False), ((0.0, down(-1000.0)), False),
                            ((1e300, 0.0), False)],
    "uav.speed_mps": [(1e300, False), (up(1000.0), False)],   # a speed of 1000 m/s refused by the turn radius
    # the integer number of control periods (50 Hz: 0.02 s) of step and replan period
    "planner.step_s": [(-0.02, False), (0.0, False), (0.01, False), (0.02, True), (0.03, False), (1.0, True),
                       (3600.0, True), (3600.02, False)],
    "planner.replan_period_s": [(-1.0, False), (0.0, False), (0.01, False), (0.02, True), (0.021, False),
                                (5.0, True), (3600.0, True), (3600.02, False)],
    # controller rate: divides the 200 Hz plant rate, and the 1 s step is a whole number of its periods
    # (the noise's 0.1 s sample time must be one control period at least: 10 Hz)
    "controller.rate_hz": [(-50.0, False), (0.0, False), (0.5, "planner.step_s"), (1.0, "noise.sample_time_s"),
                           (10.0, True), (50.0, True), (200.0, True), (400.0, "plant.rate_hz"),
                           (49.99, "plant.rate_hz"), (2000.0, "plant.rate_hz"), (up(2000.0), False)],
    "plant.rate_hz": [(-200.0, False), (0.0, False), (25.0, False), (49.99, False), (50.0, True), (75.0, False),
                      (100.0, True),
                      (up(200.0), True),                       # ratios are integers to 1e-9, never rounded
                      (200.001, False), (2000.0, True), (2050.0, False), (1e300, False)],
    "controller.max_roll_deg": [(-30.0, False), (0.0, False), (down(25.0), "controller.reference_max_roll_deg"),
                                (25.0, True), (60.0, True),
                                # below 80: the flatness reference and the search's emergency limits stay under it
                                (down(80.0), True), (80.0, False), (85.0, False), (up(90.0), False), (180.0, False)],
    "planner.horizon_steps": [(-1, False), (0, False), (1, True), (120, True), (10_001, False),
                              (10**400, False)],
    "planner.p_forward": [(-0.5, False), (0.0, False), (EPS, True), (0.9, True), (1.0, True), (up(1.0), False),
                          (2.0, False)],
    "planner.discount": [(-0.5, False), (0.0, False), (EPS, True), (down(1.0), True), (1.0, False),
                         (up(1.0), False)],
    "planner.headings": [(-8, False), (0, False), (7, False), (8, True), (9, False), (15, False), (16, False),
                         (17, False), (32, False)],
    "planner.reward_target": [(-20.0, False), (-EPS, False), (0.0, False), (EPS, True), (20.0, True)],
    "planner.reward_obstacle": [(20.0, False), (EPS, False), (0.0, False), (-0.0, False), (-EPS, True),
                                (-20.0, True)],
    "noise.roll_std_deg": [(-1.0, False), (-EPS, False), (0.0, True), (EPS, True), (5.0, True)],
    "noise.yaw_std_deg": [(-1.0, False), (-EPS, False), (0.0, True), (EPS, True), (5.0, True)],
    "noise.position_std_m": [(-1.0, False), (-EPS, False), (0.0, True), (EPS, True), (30.0, True)],
    "plant.origin_lat_deg": [(-100.0, False), (-90.0, False), (down(-89.0), False), (-89.0, True), (0.0, True),
                             (89.0, True), (up(89.0), False), (90.0, False), (100.0, False)],
    "plant.origin_lon_deg": [(-200.0, False), (down(-180.0), False), (-180.0, True), (0.0, True), (180.0, True),
                             (up(180.0), False), (360.0, False)],
    "seed": [(-(2**40), False), (-1, False), (0, True), (1, True), (2**63 - 1, True), (2**63, False),
             (10**400, False), (-(10**5000), False)],
    # the grid must hold the target (555, 255) in [0, 20 cell) x [0, 10 cell): cell > 27.75 m
    "grid.cell_m": [(-30.0, False), (0.0, False), (EPS, "target.position_m"), (27.75, "target.position_m"),
                    (up(27.75), True), (30.0, True), (1000.0, True), (up(1000.0), False)],
    # ... and at least 2 cells a side; 18 x 30 m and 8 x 30 m no longer hold the target
    "grid.size": [((-20, 10), False), ((0, 10), False), ((1, 10), False), ((18, 10), "target.position_m"),
                  ((19, 10), True), ((20, 8), "target.position_m"), ((20, 9), True), ((400, 400), True),
                  ((5000, 10), True), ((10_001, 10), False), ((20, 10**400), False)],
    # on the grid: [0, W) x [0, H), and outside the block [200, 300] x [100, 200] (closed)
    "uav.position_m": [((-EPS, 45.0), False), ((0.0, 0.0), True), ((45.0, -EPS), False), ((down(W), 45.0), True),
                       ((W, 45.0), False), ((45.0, down(H)), True), ((45.0, H), False),
                       ((200.0, 150.0), "forbidden[0]"), ((down(200.0), 150.0), True),
                       ((250.0, 200.0), "forbidden[0]"), ((250.0, up(200.0)), True)],
    "target.position_m": [((-1.0, 255.0), False), ((0.0, 0.0), True), ((down(W), down(H)), True),
                          ((W, 255.0), False), ((555.0, H), False), ((300.0, 100.0), "forbidden[0]"),
                          ((up(300.0), 100.0), True)],
})
# the reference roll limit may equal the roll limit (30 deg), not exceed it
CASES["controller.reference_max_roll_deg"] += [(30.0, True), (up(30.0), False), (40.0, False)]


def _set_doc(doc: dict, key: str, value) -> None:
    node = doc
    *head, last = key.split(".")
    for k in head:
        node = node.setdefault(k, {})
    node[last] = list(value) if isinstance(value, tuple) else value


def _api(key: str, value) -> Scenario:
    return replace(BASE, **{key: value})


def _file(key: str, value) -> Scenario:
    doc = copy.deepcopy(BASE_DOC)
    _set_doc(doc, key, value)
    return parse_scenario(doc, source="bounds.toml")


def _keys(e: ScenarioError) -> list[str]:
    return [k for k, _ in e.problems]


def _value(sc: Scenario, key: str):
    sec, _, name = key.rpartition(".")
    return getattr(getattr(sc, sec) if sec else sc, name)


ALL = [(k, v, ok) for k, cases in CASES.items() for v, ok in cases]


def _id(v) -> str:
    """A test id for a value (an integer of 400 digits as its size: repr refuses beyond 4300 digits)."""
    if isinstance(v, int) and abs(v) > 10**20:
        return f"{'-' if v < 0 else ''}1e{len(str(abs(v))) - 1 if abs(v).bit_length() < 14000 else 'huge'}"
    return repr(tuple(_id(e) for e in v)) if isinstance(v, tuple) else repr(v)


@pytest.mark.parametrize("build", [_api, _file], ids=["api", "file"])
@pytest.mark.parametrize(("key", "value", "ok"), ALL, ids=[f"{k}={_id(v)}" for k, v, _ in ALL])
def test_bound(build, key, value, ok):
    if ok is True:
        sc = build(key, value)
        got = _value(sc, key)
        assert got == value or (isinstance(value, tuple) and tuple(got) == value)
    else:
        with pytest.raises(ScenarioError) as info:
            build(key, value)
        assert (key if ok is False else ok) in _keys(info.value), info.value


FLOAT_KEYS = sorted({f"{sec}.{f.name}" for sec in ("grid", "uav", "target", "planner", "controller", "plant", "noise")
                     for f in dataclasses.fields(getattr(BASE, sec))
                     if isinstance(getattr(getattr(BASE, sec), f.name), float)} | {"duration_s"})
VEC_KEYS = ["uav.position_m", "target.position_m", "target.velocity_mps"]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("key", FLOAT_KEYS + VEC_KEYS)
def test_nan_and_infinity_are_rejected_everywhere(key, bad):
    """Every number of a scenario (every one has a range now, against hostile input): a NaN or an infinity is an
    error that names the key and says it is not finite (not merely out of range), through the API and a file."""
    value = (bad, 1.0) if key in VEC_KEYS else bad
    for build in (_api, _file):
        with pytest.raises(ScenarioError) as info:
            build(key, value)
        assert key in _keys(info.value), (build.__name__, info.value)
        assert any(k == key and "must be finite" in m for k, m in info.value.problems), (build.__name__, info.value)


def test_float_keys_cover_the_checked_sections():
    assert {"uav.heading_deg", "uav.speed_mps", "planner.reward_step", "plant.origin_lat_deg",
            "noise.sample_time_s", "controller.damping_ratio"} <= set(FLOAT_KEYS)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
def test_nan_and_infinity_in_rectangles_intruders_and_maneuvers(bad):
    it = BASE.intruders[0]
    for changes, key in (
        ({"forbidden": (Rect((200.0, bad), (300.0, 200.0)),)}, "forbidden[0].min_m"),
        ({"forbidden": (Rect((200.0, 100.0), (bad, 200.0)),)}, "forbidden[0].max_m"),
        ({"intruders": (dataclasses.replace(it, position_m=(bad, 45.0)),)}, "intruders[0].position_m"),
        ({"intruders": (dataclasses.replace(it, velocity_mps=(0.0, bad)),)}, "intruders[0].velocity_mps"),
        ({"intruders": (dataclasses.replace(it, maneuvers=(Maneuver(at_s=bad, velocity_mps=(0.0, 1.0)),)),)},
         "intruders[0].maneuvers[0].at_s"),
        ({"intruders": (dataclasses.replace(it, maneuvers=(Maneuver(at_s=1.0, velocity_mps=(bad, 1.0)),)),)},
         "intruders[0].maneuvers[0].velocity_mps"),
    ):
        with pytest.raises(ScenarioError) as info:
            replace(BASE, **changes)
        assert key in _keys(info.value), info.value
        doc = to_document(dataclasses.replace(BASE, **changes))   # the same values through a file
        with pytest.raises(ScenarioError) as info:
            parse_scenario(doc)
        assert key in _keys(info.value), info.value


@pytest.mark.parametrize(("min_m", "max_m", "ok"), [
    ((200.0, 100.0), (200.0, 200.0), False),            # zero width
    ((200.0, 100.0), (300.0, 100.0), False),            # zero height
    ((300.0, 100.0), (200.0, 200.0), False),            # inverted
    ((200.0, 100.0), (up(200.0), up(100.0)), True),     # just wider than zero
])
def test_rectangle_extent_bounds(min_m, max_m, ok):
    changes = {"forbidden": (Rect(min_m, max_m),)}
    if ok:
        assert replace(BASE, **changes).forbidden[0].max_m == max_m
    else:
        with pytest.raises(ScenarioError) as info:
            replace(BASE, **changes)
        assert "forbidden[0].max_m" in _keys(info.value)


D_INTRUDER_M = math.dist(BASE.intruders[0].position_m, BASE.uav.position_m)   # 455 m


@pytest.mark.parametrize(("safety", "ok"), [(D_INTRUDER_M + 100.0, False), (up(D_INTRUDER_M), False),
                                            (D_INTRUDER_M, False), (down(D_INTRUDER_M), True)])
def test_intruder_start_distance_bound(safety, ok):
    """An intruder must start outside the safety distance: at it is rejected, just beyond it accepted."""
    assert D_INTRUDER_M == pytest.approx(455.0)
    _accepted_or_named(safety, ok, "intruders[0].position_m")


@pytest.mark.parametrize(("safety", "ok"), [(-1.0, False), (-EPS, False), (-0.0, True), (0.0, True), (EPS, True),
                                            (50.0, True)])
def test_safety_distance_lower_bound(safety, ok):
    _accepted_or_named(safety, ok, "planner.safety_distance_m")


def _accepted_or_named(safety: float, ok: bool, error_key: str) -> None:
    """``planner.safety_distance_m = safety`` through the API and a file: kept as given, or refused naming
    ``error_key``."""
    for build in (_api, _file):
        if ok:
            assert build("planner.safety_distance_m", safety).planner.safety_distance_m == safety
        else:
            with pytest.raises(ScenarioError) as info:
                build("planner.safety_distance_m", safety)
            assert error_key in _keys(info.value)


@pytest.mark.parametrize(("times", "ok"), [((-EPS,), False), ((0.0,), True), ((5.0, 5.0), False),
                                           ((5.0, up(5.0)), True), ((5.0, 4.0), False), ((0.0, 1.0, 2.0), True)])
def test_maneuver_times_bounds(times, ok):
    """Maneuver times are >= 0 and strictly increasing."""
    mans = tuple(Maneuver(at_s=t, velocity_mps=(0.0, 10.0)) for t in times)
    changes = {"intruders": (IntruderSpec(BASE.intruders[0].position_m, BASE.intruders[0].velocity_mps,
                                          maneuvers=mans),)}
    if ok:
        assert tuple(m.at_s for m in replace(BASE, **changes).intruders[0].maneuvers) == times
    else:
        with pytest.raises(ScenarioError) as info:
            replace(BASE, **changes)
        assert any(k.startswith("intruders[0].maneuvers[") and k.endswith("].at_s") for k in _keys(info.value))


def test_memory_limit_bound():
    """The memory estimate may reach the limit, not exceed it (nothing is allocated to check): the largest
    horizon within the limit is accepted, one layer more is refused naming grid.size with the estimate."""
    big = replace(BASE, **{"grid.size": (300, 300)})   # 16 MB a layer: the limit falls near 250 layers

    def total(steps: int) -> float:
        sc = dataclasses.replace(big, planner=dataclasses.replace(big.planner, horizon_steps=steps))
        return sum(t.bytes for t in memory_estimate(sc))

    lo, hi = 1, 10_000
    assert total(lo) <= MEMORY_LIMIT_BYTES < total(hi)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if total(mid) <= MEMORY_LIMIT_BYTES else (lo, mid)
    assert 150 < lo < 400
    at = replace(big, **{"planner.horizon_steps": lo})
    assert planner_memory_bytes(at) <= MEMORY_LIMIT_BYTES
    with pytest.raises(ScenarioError) as info:
        replace(big, **{"planner.horizon_steps": hi})
    assert "grid.size" in _keys(info.value) and "GiB" in str(info.value)
