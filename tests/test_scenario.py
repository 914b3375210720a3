"""Scenario files: every file loads, values round-trip, defaults are the paper's, bad input is rejected."""

from __future__ import annotations

import math
import tomllib

import pytest
from hypothesis import HealthCheck, assume, event, example, given, settings
from hypothesis import strategies as st

from tests.conftest import SCENARIOS
from uavcosim.scenario import (
    ControllerSpec,
    PlannerSpec,
    ScenarioError,
    TerminalValue,
    load_scenario,
    parse_scenario,
    planner_memory_bytes,
    replace,
    to_document,
    validate,
)

MINIMAL = {"uav": {"position_m": [60.0, 300.0]}, "target": {"position_m": [2340.0, 300.0]}}


def test_there_are_the_paper_cases():
    names = {p.stem for p in SCENARIOS}
    assert {"case1_static", "case2_tracking", "case3_cluttered"} <= names


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_scenario_loads_and_round_trips(path):
    sc = load_scenario(path)
    assert sc.description.strip(), "every scenario says what it exercises"
    assert sc.name == path.stem
    again = parse_scenario(to_document(sc), source=str(path))
    assert again == sc
    doc = tomllib.loads(path.read_text())
    # values read are the values written
    assert sc.uav.position_m == tuple(float(v) for v in doc["uav"]["position_m"])
    assert sc.target.position_m == tuple(float(v) for v in doc["target"]["position_m"])
    assert len(sc.forbidden) == len(doc.get("forbidden", []))


def test_paper_cases_initial_conditions_table_2():
    c1 = load_scenario("uavcosim/scenarios/case1_static.toml")
    c2 = load_scenario("uavcosim/scenarios/case2_tracking.toml")
    c3 = load_scenario("uavcosim/scenarios/case3_cluttered.toml")
    assert (c1.uav.position_m, c1.uav.heading_deg, c1.target.position_m) == ((60, 300), 0, (2340, 300))
    assert (c2.uav.position_m, c2.uav.heading_deg) == ((30, 30), 45)
    assert math.hypot(*c2.target.velocity_mps) == pytest.approx(6.0)
    assert math.hypot(*c2.intruders[0].velocity_mps) == pytest.approx(30.0, abs=1e-3)
    assert (c3.uav.position_m, c3.uav.heading_deg, c3.target.position_m) == ((30, 750), 0, (1450, 750))
    assert len(c3.forbidden) >= 8
    for sc in (c1, c2, c3):
        assert sc.uav.speed_mps == 30.0


def test_case2_intruder_would_pass_within_safety_distance_near_13s():
    sc = load_scenario("uavcosim/scenarios/case2_tracking.toml")
    h = math.radians(sc.uav.heading_deg)
    best = min((math.dist((sc.uav.position_m[0] + sc.uav.speed_mps * t * math.cos(h),
                           sc.uav.position_m[1] + sc.uav.speed_mps * t * math.sin(h)),
                          (sc.intruders[0].position_m[0] + sc.intruders[0].velocity_mps[0] * t,
                           sc.intruders[0].position_m[1] + sc.intruders[0].velocity_mps[1] * t)), t)
               for t in [k * 0.1 for k in range(400)])
    assert best[0] < sc.planner.safety_distance_m
    assert 11.0 <= best[1] <= 15.0


def test_defaults_are_the_papers_tables():
    sc = parse_scenario(MINIMAL)
    p, c = sc.planner, sc.controller
    # Table 1
    assert sc.uav.speed_mps == 30.0
    assert c.max_roll_deg == 30.0
    assert (p.reward_step, p.reward_target, p.reward_obstacle) == (-1e-10, 20.0, -20.0)
    assert (c.max_aileron_deg, c.max_rudder_deg) == (25.0, 30.0)
    assert p.safety_distance_m == 50.0
    assert p.step_s == 1.0
    # Sec. 3.2 and 5.2.1
    assert p.discount == 0.6
    assert p.p_forward == 0.9
    assert sc.grid.cell_m == 30.0
    assert sc.noise.enabled
    assert p == PlannerSpec() and c == ControllerSpec()


def test_replace_revalidates_and_supports_dotted_keys():
    sc = parse_scenario(MINIMAL)
    assert replace(sc, seed=7).seed == 7
    r = replace(sc, **{"planner.terminal_value": TerminalValue.ZERO, "planner.backtracking": False})
    assert r.planner.terminal_value is TerminalValue.ZERO and not r.planner.backtracking
    with pytest.raises(ScenarioError, match="planner.discount"):
        replace(sc, **{"planner.discount": 1.5})


def test_memory_estimate_is_cells_times_layers():
    """The paper model's fast solver: value (8) + policy (1) + occupancy (4) bytes per cell and layer; the
    kinematic model holds the new and the previous solution, 8 headings over T + D padded layers (D: the
    primitives' longest span, 12 at 30 m/s, 25 deg and 30 m cells) of 8-byte values (float64, what
    ``planner.value_dtype = "auto"`` solves in beyond float32's reach; 4 bytes with ``"float32"``), and 40 bytes of
    occupancy and masks."""
    sc = parse_scenario({**MINIMAL, "grid": {"size": [100, 50]}, "planner": {"horizon_steps": 99, "model": "paper"}})
    assert planner_memory_bytes(sc) == 100 * 50 * 100 * (9 + 4)
    kin = parse_scenario({**MINIMAL, "grid": {"size": [100, 50]}, "planner": {"horizon_steps": 99}})
    padded = 116 * 58   # 8 rows above and below, 8 columns after each row (shared with the next row)
    assert planner_memory_bytes(kin) == (2 * ((99 + 12) * 8 * padded * 8 + 99 * 8 * 100 * 50)
                                         + 100 * 100 * 50 * 40 + 100 * padded)
    k32 = parse_scenario({**MINIMAL, "grid": {"size": [100, 50]},
                          "planner": {"horizon_steps": 99, "value_dtype": "float32"}})
    assert planner_memory_bytes(k32) == (2 * ((99 + 12) * 8 * padded * 4 + 99 * 8 * 100 * 50)
                                         + 100 * 100 * 50 * 40 + 100 * padded)


def test_missing_file_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "nope.toml")


# ---------------------------------------------------------------- hypothesis: mutations never crash

VALID = tomllib.loads(open("uavcosim/scenarios/case2_tracking.toml").read()) if SCENARIOS else MINIMAL

_values = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                    st.text(max_size=8), st.lists(st.floats(-1e4, 1e4), max_size=3),
                    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2))


def _paths(doc, prefix=()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for n, v in enumerate(doc):
            yield prefix + (n,)
            yield from _paths(v, prefix + (n,))


ALL_PATHS = list(_paths(VALID))


def _mutate(doc, path, value, delete):
    import copy
    d = copy.deepcopy(doc)
    node = d
    for k in path[:-1]:
        node = node[k]
    if delete:
        del node[path[-1]]
    elif value is None:
        if isinstance(node, dict):
            node[str(path[-1]) + "_typo"] = 1
    else:
        node[path[-1]] = value
    return d


# a problem reported under the first section may be caused by a change in the second (cross-checks of validate)
_COUPLED = {("uav", "grid"), ("target", "grid"), ("grid", "planner"), ("plant", "controller"),
            ("planner", "controller"), ("forbidden", "uav"), ("forbidden", "target"), ("intruders", "uav"),
            ("intruders", "planner"),
            # the kinematic tables' memory grows with the layers (planner.step_s, planner.horizon_steps) and the
            # primitives' length (uav.speed_mps): the memory problem names uav.speed_mps (a CI run found
            # planner.step_s = 1.2e-22 reported that way)
            ("uav", "planner")}


def _top(key) -> str:
    return str(key).split(".")[0].split("[")[0]


def _doc_within(doc, full) -> bool:
    """Every value of ``doc`` is in ``full`` (the loaded scenario's document): values read are values written."""
    if isinstance(doc, dict):
        # (an empty array of tables is left out of the document: no intruders, no maneuvers)
        return isinstance(full, dict) and all((k in full and _doc_within(v, full[k])) or (v == [] and k not in full)
                                              for k, v in doc.items())
    if isinstance(doc, list):
        return isinstance(full, list) and len(doc) == len(full) and all(map(_doc_within, doc, full))
    return doc == full


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutations=st.lists(st.tuples(st.sampled_from(ALL_PATHS), _values, st.booleans()), min_size=1, max_size=3))
@example(mutations=[(("planner", "step_s"), 1.237975942197784e-22, False)])
def test_random_mutations_load_or_raise_scenario_error(mutations):
    """Any mutation of a valid document either loads into a valid scenario holding the values written, or raises
    a ScenarioError whose every problem names a key the mutations touched (or one that a touched key is
    cross-checked with)."""
    doc, touched = VALID, set()
    for path, value, delete in mutations:
        try:
            doc = _mutate(doc, path, value, delete)
        except (KeyError, IndexError, TypeError):
            continue
        touched |= {str(path[0]), f"{path[0]}_typo"}   # _mutate's typo at the top level adds "<key>_typo"
    assume(doc != VALID)   # a mutation that changed nothing tests nothing
    try:
        sc = parse_scenario(doc, source="mutated.toml")
    except ScenarioError as e:
        event("rejected")
        assert str(e).startswith("mutated.toml: ")
        assert e.problems
        for key, msg in e.problems:
            assert msg and "\n" not in msg
            assert not key or _top(key) in touched or any((_top(key), t) in _COUPLED for t in touched), (
                key, msg, touched)
    else:
        event("loaded")
        assert validate(sc) is sc
        assert parse_scenario(to_document(sc), source="mutated.toml") == sc
        assert _doc_within({k: v for k, v in doc.items()}, to_document(sc))
        w, h = sc.grid.extent_m
        assert sc.uav.speed_mps > 0 and 0 <= sc.uav.position_m[0] < w and 0 <= sc.target.position_m[1] < h
        assert 0 < sc.planner.discount < 1 and 0 < sc.planner.p_forward <= 1
