"""Each scenario field is declared once, on its dataclass: converter, bounds and doc in ``field(metadata=...)``.

The known keys, the type conversion and the bound checks of the loader, of :func:`validate` and of
:func:`replace` are all derived from those declarations; these tests pin that, and that the values loaded are
bit for bit the values loaded before the declarations moved.

``tests/data/scenario_values.json`` holds the values of every ``uavcosim/scenarios/*.toml`` and
``tests/data/*.toml`` file (and of a few :func:`replace` calls the package makes), as the module loaded them
before this refactor. It was written by running this file as a script with the original
``uavcosim/scenario.py``::

    /work/venv/bin/python tests/test_scenario_fields.py   # writes tests/data/scenario_values.json

Regenerate it only after a deliberate change of defaults or of a scenario file.
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if __name__ == "__main__":   # run as a script: import the package from this checkout
    sys.path.insert(0, str(ROOT))

import pytest  # noqa: E402

from uavcosim.scenario import (  # noqa: E402
    PlannerModel,
    Scenario,
    ScenarioError,
    Solver,
    TerminalValue,
    load_scenario,
    parse_scenario,
    replace,
    to_document,
    validate,
)

FIXTURE = ROOT / "tests" / "data" / "scenario_values.json"
FILES = sorted((ROOT / "uavcosim" / "scenarios").glob("*.toml")) + sorted((ROOT / "tests" / "data").glob("*.toml"))
MINIMAL = {"uav": {"position_m": [60.0, 300.0]}, "target": {"position_m": [2340.0, 300.0]}}


def encode(obj):
    """A JSON-able image of a scenario value that keeps types: ``300`` and ``300.0`` differ, a tuple is not a list,
    an enum keeps its class. JSON writes floats with ``repr``, so they read back bit for bit."""
    if isinstance(obj, enum.Enum):
        return {"__enum__": type(obj).__name__, "value": obj.value}
    if dataclasses.is_dataclass(obj):
        return {"__class__": type(obj).__name__,
                **{f.name: encode(getattr(obj, f.name)) for f in dataclasses.fields(obj)}}
    if isinstance(obj, tuple):
        return {"__tuple__": [encode(v) for v in obj]}
    assert obj is None or type(obj) in (bool, int, float, str), (type(obj), obj)
    return obj


def current_values() -> dict[str, object]:
    """What the module loads today: every file (``source`` made relative to the checkout), the defaults, and the
    :func:`replace` calls of ``uavcosim.golden``, ``uavcosim.cli`` and ``tools/reproduce.py``."""
    out: dict[str, object] = {}
    for p in FILES:
        rel = p.relative_to(ROOT).as_posix()
        enc = encode(load_scenario(p))
        enc["source"] = rel
        out[rel] = enc
    out["<defaults>"] = encode(parse_scenario(MINIMAL))
    case1 = parse_scenario({**MINIMAL}, source="<case1>")
    for p in FILES:
        if p.stem == "case1_static":
            case1 = load_scenario(p)
    calls = {
        "golden_run": dict(duration_s=min(case1.duration_s, 60.0),
                           **{"noise.enabled": False, "planner.model": "paper"}),
        "closed_loop_golden_run": dict(duration_s=min(case1.duration_s, 60.0),
                                       **{"planner.model": PlannerModel.PAPER}),
        "cli_overrides": {"planner.backtracking": False, "planner.solver": Solver.POLICY_ITERATION,
                          "planner.terminal_value": TerminalValue.ZERO, "planner.model": "kinematic", "seed": 7},
    }
    for name, changes in calls.items():
        enc = encode(replace(case1, **changes))
        enc["source"] = "uavcosim/scenarios/case1_static.toml"
        out[f"replace:{name}"] = enc
    return out


def _first_difference(a, b, path="") -> str | None:
    """The path of the first difference between two encoded values, comparing types too (``1 != 1.0``)."""
    if type(a) is not type(b):
        return f"{path}: {a!r} ({type(a).__name__}) != {b!r} ({type(b).__name__})"
    if isinstance(a, dict):
        if a.keys() != b.keys():
            return f"{path}: keys {sorted(a.keys() ^ b.keys())} differ"
        for k in a:
            d = _first_difference(a[k], b[k], f"{path}.{k}" if path else k)
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{path}: length {len(a)} != {len(b)}"
        for n, (x, y) in enumerate(zip(a, b, strict=True)):
            d = _first_difference(x, y, f"{path}[{n}]")
            if d:
                return d
        return None
    if isinstance(a, float) and (a != b or math.copysign(1.0, a) != math.copysign(1.0, b)):
        return f"{path}: {a!r} != {b!r}"
    return None if a == b else f"{path}: {a!r} != {b!r}"


# ---------------------------------------------------------------- the values loaded are the values before


def test_every_file_loads_the_values_it_loaded_before():
    """Every scenario file, the defaults and the package's replace() calls give bit for bit the values saved
    in tests/data/scenario_values.json (types included: an int is not a float, an enum keeps its class)."""
    saved = json.loads(FIXTURE.read_text())
    now = current_values()
    assert now.keys() == saved.keys(), "a scenario file was added or removed: regenerate the fixture"
    for name in saved:
        assert _first_difference(now[name], saved[name], name) is None


# ---------------------------------------------------------------- one declaration per field

BASE_DOC = {
    **MINIMAL, "grid": {"size": [80, 20]},
    "forbidden": [{"min_m": [600.0, 0.0], "max_m": [700.0, 100.0]}],
    "intruders": [{"position_m": [900.0, 300.0], "velocity_mps": [-30.0, 0.0],
                   "maneuvers": [{"at_s": 1.0, "turn_rate_deg_s": 1.0}]}]}


@pytest.fixture(scope="module")
def base():
    """A scenario with every kind of section (parsed when used: a broken declaration fails tests, not the
    collection of this file)."""
    return parse_scenario(BASE_DOC)


def _sections(cls=Scenario, path=""):
    """Every section class reachable from Scenario, with its key path (arrays as ``forbidden[]``)."""
    yield path, cls
    for f in dataclasses.fields(cls):
        sub = f.metadata.get("section")
        if sub is not None:
            yield from _sections(sub, f"{path}.{f.name}".lstrip(".") + ("[]" if f.metadata["array"] else ""))


SECTIONS = list(_sections())
ALL_FIELDS = [(f"{p}.{f.name}".lstrip("."), cls, f) for p, cls in SECTIONS for f in dataclasses.fields(cls)]
VALUE_FIELDS = [(key, cls, f) for key, cls, f in ALL_FIELDS if f.metadata.get("section") is None]


def test_the_sections_are_all_found():
    assert {cls.__name__ for _, cls in SECTIONS} == {
        "Scenario", "GridSpec", "UavSpec", "TargetSpec", "Rect", "IntruderSpec", "Maneuver", "PlannerSpec",
        "ControllerSpec", "PlantSpec", "NoiseSpec"}
    assert len(VALUE_FIELDS) >= 50


@pytest.mark.parametrize(("key", "cls", "f"), ALL_FIELDS, ids=[k for k, _, _ in ALL_FIELDS])
def test_every_field_is_declared_with_a_converter_and_a_doc(key, cls, f):
    """A field added without spec() or section() has no metadata: the loader could not convert it."""
    meta = f.metadata
    assert callable(meta.get("convert")), f"{key}: declare it with spec(..., convert=...) or section(...)"
    assert meta.get("doc"), f"{key}: say what it means (doc=...)"
    for k in ("lo", "hi", "lo_open", "hi_open", "allowed", "rule", "note", "in_file", "section", "array"):
        assert k in meta, (key, k)


@pytest.mark.parametrize(("key", "cls", "f"), VALUE_FIELDS, ids=[k for k, _, _ in VALUE_FIELDS])
def test_every_default_passes_its_own_converter_and_bounds(key, cls, f):
    if f.default is dataclasses.MISSING or f.default is None:
        return
    problems = []

    class _Pr:
        def add(self, k, m):
            problems.append((k, m))

    raw = list(f.default) if isinstance(f.default, tuple) else f.default
    raw = raw.value if isinstance(raw, enum.Enum) else raw
    assert f.metadata["convert"](raw, key, _Pr()) == f.default and not problems, problems
    lo, hi = f.metadata["lo"], f.metadata["hi"]
    for v in f.default if isinstance(f.default, tuple) else (f.default,):   # a vector's bounds: per component
        assert lo is None or (v > lo if f.metadata["lo_open"] else v >= lo)
        assert hi is None or (v < hi if f.metadata["hi_open"] else v <= hi)
    assert f.metadata["allowed"] is None or f.default in f.metadata["allowed"]


def _unknown_key_message(path: str) -> str:
    """The error for an unknown key written in the table at ``path`` ("" the top level)."""
    doc = copy.deepcopy(MINIMAL)
    bad = {"zzqx": 1}
    intruder = {"position_m": [900.0, 300.0], "velocity_mps": [-30.0, 0.0]}
    if path == "":
        doc.update(bad)
    elif path == "intruders[].maneuvers[]":
        doc["intruders"] = [{**intruder, "maneuvers": [{"at_s": 1.0, "turn_rate_deg_s": 1.0, **bad}]}]
    elif path == "intruders[]":
        doc["intruders"] = [{**intruder, **bad}]
    elif path.endswith("[]"):
        doc[path[:-2]] = [bad]
    else:
        doc[path] = {**doc.get(path, {}), **bad}
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    msgs = [m for k, m in info.value.problems if k.endswith("zzqx")]
    assert len(msgs) == 1, info.value
    return msgs[0]


@pytest.mark.parametrize(("path", "cls"), SECTIONS, ids=[p or "<top>" for p, _ in SECTIONS])
def test_the_known_keys_of_each_table_are_its_fields(path, cls):
    """An unknown key lists the known ones: exactly the fields a file writes (all but ``source``)."""
    msg = _unknown_key_message(path)
    known = msg.split("(known keys: ")[1].rstrip(")").split(", ")
    expected = sorted(f.name for f in dataclasses.fields(cls) if f.name != "source")
    assert known == expected


@pytest.mark.parametrize(("key", "cls", "f"), [v for v in VALUE_FIELDS if v[0] != "source"],
                         ids=[k for k, _, _ in VALUE_FIELDS if k != "source"])
def test_every_key_is_read_from_a_file(key, cls, f, base):
    """Each field is a key of its table: written with a value, it is not refused as unknown."""
    doc = to_document(base)
    node, *rest = key.replace("[]", "").split(".")
    table = doc if not rest else doc.setdefault(node, {}) if not isinstance(doc.get(node), list) else doc[node][0]
    for part in rest[:-1]:
        table = table[part][0]
    table[rest[-1] if rest else node] = {"not": "a value"}   # no converter accepts a table
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    (k, msg), = info.value.problems
    assert k.replace("[0]", "") == key.replace("[]", "") and "unknown key" not in msg, (k, msg)


# ---------------------------------------------------------------- replace() checks as the loader checks


@pytest.mark.parametrize(("key", "value", "words"), [
    ("planner.discont", 0.5, "did you mean 'discount'"),
    ("planer.discount", 0.5, "did you mean 'planner'"),
    ("seeed", 3, "did you mean 'seed'"),
    ("forbidden.min_m", [1.0, 2.0], "unknown key"),          # an array of tables has no dotted fields
    ("planner.discount", math.nan, "must be finite"),
    ("planner.discount", math.inf, "must be finite"),
    ("duration_s", -math.inf, "must be finite"),
    ("uav.position_m", (math.nan, 1.0), "must be finite"),
    ("planner.discount", "0.5", "expected a number"),
    ("planner.discount", True, "expected a number"),
    ("seed", 1.0, "expected an integer"),
    ("seed", "7", "expected an integer"),
    ("planner.horizon_steps", 10.0, "expected an integer"),
    ("planner.backtracking", 0, "expected true or false"),
    ("planner.model", "papr", "expected one of"),
    ("planner.model", Solver.FAST, "expected one of"),
    ("name", 3, "expected a string"),
    ("uav.position_m", (1.0,), "two numbers"),
    ("grid.size", (1, 10), "at least 2 cells"),
    ("planner", {"discount": 0.5}, "expected a PlannerSpec"),
    ("forbidden", [1.0], "expected a tuple of Rect"),
    ("planner.discount", 1.0, "must be in (0, 1)"),
    ("planner.p_forward", 0.0, "must be in (0, 1]"),
    ("duration_s", 0, "must be > 0"),
    ("seed", -1, "must be >= 0"),
    ("planner.headings", 16, "must be 8"),
    ("planner.reward_obstacle", 0.0, "must be < 0"),
    ("plant.origin_lon_deg", 180.5, "must be in [-180, 180]"),
    ("controller.max_roll_deg", 80.0, "must be in (0, 80)"),
    ("noise.position_std_m", -1.0, "must be >= 0"),
])
def test_replace_refuses_what_a_file_may_not_hold_naming_the_key(key, value, words, base):
    with pytest.raises(ScenarioError) as info:
        replace(base, **{key: value})
    hits = [m for k, m in info.value.problems if k == key]
    assert hits and any(words in m for m in hits), info.value
    assert key in str(info.value)
    if not isinstance(value, dict | list | enum.Enum) and words != "unknown key" and "did you" not in words:
        assert repr(list(value) if isinstance(value, tuple) else value) in str(info.value)


@pytest.mark.parametrize(("key", "cls", "f"),
                         [v for v in VALUE_FIELDS if v[0].count(".") <= 1 and "[]" not in v[0]
                          and (v[2].metadata.get("lo") is not None or v[2].metadata.get("hi") is not None)],
                         ids=lambda v: v if isinstance(v, str) else "")
def test_replace_refuses_a_value_just_beyond_each_declared_bound(key, cls, f, base):
    """Derived from the declarations: every bound of every top-level or section field is enforced by
    replace(), naming the field."""
    meta = f.metadata
    conv = float if meta["convert"].__name__ in ("_float", "_vec2") else int
    vector = isinstance(f.default, tuple) or meta["convert"].__name__ in ("_vec2", "_size2")
    for bound, is_open, toward in ((meta["lo"], meta["lo_open"], -math.inf), (meta["hi"], meta["hi_open"], math.inf)):
        if bound is None:
            continue
        bad = conv(bound) if is_open else (math.nextafter(bound, toward) if conv is float else bound + (
            1 if toward > 0 else -1))
        if vector:   # the bound of a vector holds for each component: one component beyond it
            ok = getattr(base, key.split(".")[0]) if "." in key else base
            good = list(getattr(ok, key.split(".")[-1]))
            bad = (bad, good[1])
        with pytest.raises(ScenarioError) as info:
            replace(base, **{key: bad})
        assert key in [k for k, _ in info.value.problems], (key, bad, info.value)


def test_replace_converts_as_the_loader_does(base):
    r = replace(base, duration_s=60, **{"planner.model": "paper", "planner.discount": 1 / 2,
                                        "uav.position_m": (90, 300), "planner.solver": Solver.POLICY_ITERATION})
    assert type(r.duration_s) is float and r.duration_s == 60.0
    assert r.planner.model is PlannerModel.PAPER and r.planner.solver is Solver.POLICY_ITERATION
    assert r.uav.position_m == (90.0, 300.0) and all(type(v) is float for v in r.uav.position_m)
    assert r == parse_scenario({**to_document(base), "duration_s": 60, "uav": {"position_m": [90, 300]},
                                "planner": {**to_document(base)["planner"], "model": "paper", "discount": 0.5,
                                            "solver": "policy-iteration"}})
    assert replace(base) == base
    assert replace(base, planner=dataclasses.replace(base.planner, discount=0.5),
                   **{"planner.p_forward": 0.8}).planner.discount == 0.5


def test_validate_checks_a_code_built_scenario_field_by_field(base):
    """dataclasses.replace bypasses replace(): validate still applies every field's converter."""
    for section_name, changes, key in (
        ("planner", {"horizon_steps": "10"}, "planner.horizon_steps"),
        ("noise", {"enabled": 1}, "noise.enabled"),
        ("uav", {"aircraft": 3}, "uav.aircraft"),
        (None, {"seed": True}, "seed"),
        (None, {"grid": None}, "grid"),
    ):
        bad = (dataclasses.replace(base, **changes) if section_name is None else
               dataclasses.replace(base, **{section_name: dataclasses.replace(getattr(base, section_name), **changes)}))
        with pytest.raises(ScenarioError) as info:
            validate(bad)
        assert key in [k for k, _ in info.value.problems], info.value
    it = dataclasses.replace(base.intruders[0], maneuvers=(dataclasses.replace(base.intruders[0].maneuvers[0],
                                                                                at_s=-1.0),))
    with pytest.raises(ScenarioError) as info:
        validate(dataclasses.replace(base, intruders=(it,)))
    assert "intruders[0].maneuvers[0].at_s" in [k for k, _ in info.value.problems]


if __name__ == "__main__":
    FIXTURE.write_text(json.dumps(current_values(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {FIXTURE}")
