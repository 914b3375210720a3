"""Scenario files: TOML (``tomllib``) into frozen, validated dataclasses.

This is the only module that reads scenario files. Every problem found is reported in one
:class:`ScenarioError` whose message names the file, the key path (``forbidden[2].max_m``) and what is
wrong; the CLI prints it as one line and exits 2. Omitted sections take the paper's values
(Tables 1 and 2 of the paper; see ``docs/scenarios.md``). Units are in the key names; angles in degrees
in the file, radians in code (the ``*_rad`` properties).

Each key is declared once, as a field of its section's dataclass, with :func:`spec` (a value) or
:func:`section` (a table or an array of tables): the field's metadata holds its converter, its bounds and its
doc. The known keys of a table, the conversion of a file's values, the bound checks of :func:`validate` and the
overrides of :func:`replace` are all derived from ``dataclasses.fields()``; :func:`validate` adds only the
checks that involve more than one field (rates, geometry, memory).
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from uavcosim.errors import ScenarioError

__all__ = [
    "ScenarioError",
    "Scenario",
    "GridSpec",
    "UavSpec",
    "TargetSpec",
    "Rect",
    "Maneuver",
    "MAX_INTRUDER_TURN_RATE_DEG_S",
    "IntruderSpec",
    "PlannerSpec",
    "ControllerSpec",
    "PlantSpec",
    "NoiseSpec",
    "TerminalValue",
    "Solver",
    "PlannerModel",
    "Fallback",
    "load_scenario",
    "parse_scenario",
    "replace",
    "validate",
    "to_document",
    "planner_memory_bytes",
    "MEMORY_LIMIT_BYTES",
]

MEMORY_LIMIT_BYTES = 4 * 1024**3
"""Refuse planner problems whose tables would need more than this (bytes)."""

BYTES_PER_STATE = 10
"""Planner bytes per (cell, layer): value float64 + policy int8 + occupancy bool."""


def _error(source: str, problems: list[tuple[str, str]]) -> ScenarioError:
    """One :class:`ScenarioError` for all ``problems`` (``(key_path, message)``) of ``source``: the message is
    ``"<source>: <key>: <message>; ..."``; ``source`` and ``problems`` are kept as attributes."""
    problems = list(problems)
    text = "; ".join(f"{k}: {m}" if k else m for k, m in problems)
    err = ScenarioError(f"{source}: {text}")
    err.source = source
    err.problems = problems
    return err


class TerminalValue(enum.Enum):
    """Value assigned to states at the planning horizon."""

    ZERO = "zero"              # the paper
    EUCLIDEAN = "euclidean"    # reward_target * discount ** (straight-line distance in cells)
    COST_TO_GO = "cost-to-go"  # reward_target * discount ** (shortest obstacle-free path length)


class PlannerModel(enum.Enum):
    """Motion model of the time-space MDP."""

    PAPER = "paper"            # the paper's grid MDP: 8 moves of one cell, one layer each (Sec. 3.2, Fig. 6)
    KINEMATIC = "kinematic"    # (cell, heading, t) with flyable motion primitives timed on the aircraft's clock


class Fallback(enum.Enum):
    """What the loop flies when a replan finds no free path."""

    LEAST_RISK = "least-risk"  # the plan that maximises the smallest predicted separation and clearance
    HOLD = "hold"              # the deepest partial path, else the previous reference (before least-risk existed)


class Solver(enum.Enum):
    """MDP solver."""

    POLICY_ITERATION = "policy-iteration"  # Appendix B, the reference
    FAST = "fast"                          # exact backward induction over the time-expanded DAG


# --------------------------------------------------------------------------- converters
#
# A converter takes a value as written in the file (or given to ``replace``), the key path and the problem
# list; it returns the value in code form, or None after recording a problem naming the key path.


class _Problems:
    def __init__(self) -> None:
        self.items: list[tuple[str, str]] = []

    def add(self, key: str, msg: str) -> None:
        self.items.append((key, msg))


_Conv = Callable[[Any, str, _Problems], Any]


def _typename(v: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a table"}.get(type(v), type(v).__name__)


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _float(v: Any, key: str, pr: _Problems) -> float | None:
    if not _is_num(v):
        pr.add(key, f"expected a number, got {_typename(v)} {v!r}")
        return None
    f = float(v)
    if not math.isfinite(f):
        pr.add(key, f"must be finite, got {v!r}")
        return None
    return f


def _int(v: Any, key: str, pr: _Problems) -> int | None:
    if isinstance(v, bool) or not isinstance(v, int):
        pr.add(key, f"expected an integer, got {_typename(v)} {v!r}")
        return None
    return v


def _bool(v: Any, key: str, pr: _Problems) -> bool | None:
    if not isinstance(v, bool):
        pr.add(key, f"expected true or false, got {_typename(v)} {v!r}")
        return None
    return v


def _str(v: Any, key: str, pr: _Problems) -> str | None:
    if not isinstance(v, str):
        pr.add(key, f"expected a string, got {_typename(v)} {v!r}")
        return None
    return v


def _vec2(v: Any, key: str, pr: _Problems) -> tuple[float, float] | None:
    if not isinstance(v, list) or len(v) != 2 or not all(_is_num(e) for e in v):
        pr.add(key, f"expected a list of two numbers [x, y], got {v!r}")
        return None
    if not all(math.isfinite(float(e)) for e in v):
        pr.add(key, f"must be finite, got {v!r}")
        return None
    return (float(v[0]), float(v[1]))


def _size2(v: Any, key: str, pr: _Problems) -> tuple[int, int] | None:
    if (not isinstance(v, list) or len(v) != 2
            or not all(isinstance(e, int) and not isinstance(e, bool) for e in v)):
        pr.add(key, f"expected a list of two integers [nx, ny], got {v!r}")
        return None
    if v[0] < 2 or v[1] < 2:
        pr.add(key, f"grid needs at least 2 cells along each axis, got {v!r}")
        return None
    return (v[0], v[1])


def _enum(cls: type[enum.Enum]) -> _Conv:
    """A converter to ``cls``: from its value as written in a file, or a member of ``cls`` as given in code."""
    def conv(v: Any, key: str, pr: _Problems) -> Any:
        if isinstance(v, cls):
            return v
        names = [m.value for m in cls]
        if not isinstance(v, str) or v not in names:
            pr.add(key, f"expected one of {', '.join(repr(n) for n in names)}, got {v!r}")
            return None
        return cls(v)
    return conv


# --------------------------------------------------------------------------- field declarations


def spec(default: Any = MISSING, *, convert: _Conv, lo: float | None = None, hi: float | None = None,
         lo_open: bool = False, hi_open: bool = False, allowed: tuple[Any, ...] | None = None,
         rule: str | None = None, note: str = "", doc: str = "", in_file: bool = True) -> Any:
    """Declare a scenario value: its default, converter, bounds and doc, in one ``dataclasses.field``.

    Args:
        default: The value when the key is omitted; omitted: the key is required. ``None`` as the default also
            lets a built scenario hold ``None`` (no such value; the file cannot write it).
        convert: The converter ``(value, key_path, problems) -> value or None`` applied to a file's value and to
            a :func:`replace` override, and by :func:`validate` to a built scenario's value.
        lo: Lower bound checked by :func:`validate` (None: none); ``lo_open`` makes it strict (``> lo``).
        hi: Upper bound checked by :func:`validate` (None: none); ``hi_open`` makes it strict (``< hi``).
        lo_open: See ``lo``.
        hi_open: See ``hi``.
        allowed: The only values accepted, checked by :func:`validate` (None: any).
        rule: Wording of the bounds in the error (``"must be <rule>, got <value>"``) instead of the generated
            one.
        note: Why the bound holds, appended to the error in parentheses.
        doc: What the key means (units are in the key's name).
        in_file: False for a field a scenario file does not write (the file's name, ``source``).

    Returns:
        A ``dataclasses.field`` whose read-only ``metadata`` holds ``convert``, ``lo``, ``hi``, ``lo_open``,
        ``hi_open``, ``allowed``, ``rule``, ``note``, ``doc``, ``in_file`` and ``section`` (None).
    """
    meta = {"convert": convert, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "allowed": allowed,
            "rule": rule, "note": note, "doc": doc, "in_file": in_file, "section": None, "array": False}
    return field(default=default, metadata=MappingProxyType(meta))


def section(cls: type, *, array: bool = False, required: bool = False, doc: str = "") -> Any:
    """Declare a nested section: a table (``[grid]``) or an array of tables (``[[forbidden]]``) of ``cls``.

    Args:
        cls: The section's dataclass, itself declared with :func:`spec` and :func:`section`.
        array: An array of tables (a tuple of ``cls`` in code; default empty) instead of one table.
        required: The section must be given; else one table takes ``cls()``'s defaults.
        doc: What the section holds.

    Returns:
        A ``dataclasses.field`` whose metadata holds the table converter (``convert``), ``section`` (``cls``),
        ``array``, ``doc`` and ``in_file`` (True), with no bounds.
    """
    if array:
        def convert(v: Any, key: str, pr: _Problems) -> Any:
            return _convert_array(cls, v, key, pr)
    else:
        def convert(v: Any, key: str, pr: _Problems) -> Any:
            return _convert_table(cls, v, key, pr)
    meta = {"convert": convert, "lo": None, "hi": None, "lo_open": False, "hi_open": False, "allowed": None,
            "rule": None, "note": "", "doc": doc, "in_file": True, "section": cls, "array": array}
    if required:
        return field(metadata=MappingProxyType(meta))
    if array:
        return field(default=(), metadata=MappingProxyType(meta))
    return field(default_factory=cls, metadata=MappingProxyType(meta))


def _positive(default: float, doc: str, note: str = "") -> Any:
    return spec(default, convert=_float, lo=0.0, lo_open=True, note=note, doc=doc)


# --------------------------------------------------------------------------- the sections


@dataclass(frozen=True, slots=True)
class GridSpec:
    """Planner grid: cell (i, j) covers [i, i+1)*cell_m along x times [j, j+1)*cell_m along y."""

    cell_m: float = _positive(30.0, "side of a square cell")
    size: tuple[int, int] = spec((80, 40), convert=_size2, doc="cells along x and y, at least 2 each")

    @property
    def extent_m(self) -> tuple[float, float]:
        """The grid's width and height (m)."""
        return (self.size[0] * self.cell_m, self.size[1] * self.cell_m)


@dataclass(frozen=True, slots=True)
class UavSpec:
    """The UAV's initial state and its aircraft model."""

    position_m: tuple[float, float] = spec(convert=_vec2, doc="start position, on the grid")
    heading_deg: float = spec(0.0, convert=_float, doc="initial heading, from +x toward +y")
    speed_mps: float = _positive(30.0, "airspeed")
    altitude_m: float = _positive(300.0, "flight altitude", note="above ground")
    aircraft: str | None = spec(None, convert=_str, doc="aircraft model; None: the project's default model")

    @property
    def heading_rad(self) -> float:
        """The initial heading (rad)."""
        return math.radians(self.heading_deg)


@dataclass(frozen=True, slots=True)
class TargetSpec:
    """The target: a point, or one moving at constant velocity."""

    position_m: tuple[float, float] = spec(convert=_vec2, doc="initial position, on the grid")
    velocity_mps: tuple[float, float] = spec((0.0, 0.0), convert=_vec2, doc="constant velocity")
    capture_radius_m: float = _positive(30.0, "reached within this distance")

    @property
    def moving(self) -> bool:
        """Whether the target moves (a non-zero velocity)."""
        return self.velocity_mps != (0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Rect:
    """Axis-aligned forbidden rectangle (m)."""

    min_m: tuple[float, float] = spec(convert=_vec2, doc="lower-left corner")
    max_m: tuple[float, float] = spec(convert=_vec2, doc="upper-right corner, beyond min_m on both axes")

    def contains(self, x: float, y: float) -> bool:
        """Whether the point ``(x, y)`` (m) lies in the closed rectangle.

        Args:
            x: Coordinate along x (m).
            y: Coordinate along y (m).

        Returns:
            True on the rectangle or inside it.
        """
        return self.min_m[0] <= x <= self.max_m[0] and self.min_m[1] <= y <= self.max_m[1]


MAX_INTRUDER_TURN_RATE_DEG_S = 30.0
"""Largest |turn_rate_deg_s| of an intruder maneuver (deg/s); a small fixed wing at 30 m/s and 60 deg of bank
turns at about 33 deg/s."""


@dataclass(frozen=True, slots=True)
class Maneuver:
    """From ``at_s`` on: velocity ``velocity_mps`` (None: keep the current one), then a coordinated turn at
    constant speed at ``turn_rate_deg_s`` (deg/s, positive from +x toward +y; 0: straight) until the next one."""

    at_s: float = spec(convert=_float, lo=0.0, doc="start time; the maneuvers of an intruder are increasing")
    velocity_mps: tuple[float, float] | None = spec(None, convert=_vec2,
                                                    doc="new velocity; None: keep the current one")
    turn_rate_deg_s: float = spec(0.0, convert=_float, lo=-MAX_INTRUDER_TURN_RATE_DEG_S,
                                  hi=MAX_INTRUDER_TURN_RATE_DEG_S,
                                  rule=f"finite with magnitude <= {MAX_INTRUDER_TURN_RATE_DEG_S:g} deg/s",
                                  doc="turn rate, positive from +x toward +y; 0: straight")

    @property
    def turn_rate_rps(self) -> float:
        """The turn rate (rad/s)."""
        return math.radians(self.turn_rate_deg_s)


_ONE_OF: dict[type, tuple[str, ...]] = {Maneuver: ("velocity_mps", "turn_rate_deg_s")}
"""Tables of a file that must give at least one of these keys."""


@dataclass(frozen=True, slots=True)
class IntruderSpec:
    """An intruder flying at constant velocity, changing velocity and turn rate at its maneuver times."""

    position_m: tuple[float, float] = spec(convert=_vec2, doc="initial position, outside the safety distance")
    velocity_mps: tuple[float, float] = spec(convert=_vec2, doc="initial velocity")
    maneuvers: tuple[Maneuver, ...] = section(Maneuver, array=True, doc="velocity and turn-rate changes")


@dataclass(frozen=True, slots=True)
class PlannerSpec:
    """Planner settings (paper Table 1 and Sec. 3.2 as defaults)."""

    step_s: float = _positive(1.0, "time of one layer; an integer number of control periods")
    horizon_steps: int = spec(120, convert=_int, lo=1, doc="layers after the first")
    discount: float = spec(0.6, convert=_float, lo=0.0, hi=1.0, lo_open=True, hi_open=True, doc="MDP discount")
    p_forward: float = spec(0.9, convert=_float, lo=0.0, hi=1.0, lo_open=True,
                            doc="probability that a move goes where it is meant to")
    reward_target: float = spec(20.0, convert=_float, lo=0.0, lo_open=True, doc="reward at the target")
    reward_obstacle: float = spec(-20.0, convert=_float, hi=0.0, hi_open=True, doc="reward in an obstacle")
    reward_step: float = spec(-1e-10, convert=_float, doc="reward of every other step")
    safety_distance_m: float = spec(50.0, convert=_float, lo=0.0, doc="separation kept from intruders")
    backtracking: bool = spec(True, convert=_bool, doc="moves that go back are allowed")
    terminal_value: TerminalValue = spec(TerminalValue.COST_TO_GO, convert=_enum(TerminalValue),
                                         doc="value at the horizon")
    replan_period_s: float = _positive(1.0, "time between replans; an integer number of control periods")
    solver: Solver = spec(Solver.FAST, convert=_enum(Solver), doc="MDP solver")
    lookahead_s: float = _positive(60.0, "conflict prediction window (t_cpa in [0, lookahead_s])")
    heading_in_state: bool = spec(False, convert=_bool,
                                  doc="state (cell, heading, t): heading continuity by construction")
    model: PlannerModel = spec(PlannerModel.KINEMATIC, convert=_enum(PlannerModel), doc="motion model")
    headings: int = spec(8, convert=_int, allowed=(8,), note="the only heading lattice built: k * 45 deg",
                         doc="kinematic model: number of discrete headings")
    turning_intruders: bool = spec(True, convert=_bool,
                                   doc="also predict each intruder along an arc at its estimated turn rate")
    keep_side: bool = spec(True, convert=_bool,
                           doc="keep the side an intruder is passed on unless the other is clearly better")
    fallback: Fallback = spec(Fallback.LEAST_RISK, convert=_enum(Fallback), doc="what to fly with no free path")


@dataclass(frozen=True, slots=True)
class ControllerSpec:
    """Lateral controller (Sec. 4) and the limits of Eq. 6 and Table 1."""

    rate_hz: float = _positive(50.0, "control rate; divides plant.rate_hz")
    max_roll_deg: float = spec(30.0, convert=_float, lo=0.0, hi=90.0, lo_open=True, hi_open=True,
                               doc="roll limit")
    reference_max_roll_deg: float = _positive(25.0, "the flatness reference keeps this margin below max_roll_deg")
    max_aileron_deg: float = _positive(25.0, "aileron limit")
    max_rudder_deg: float = _positive(30.0, "rudder limit")
    roll_natural_freq_rps: float = _positive(10.0, "roll loop natural frequency")
    yaw_natural_freq_rps: float = _positive(4.0, "yaw loop natural frequency")
    damping_ratio: float = _positive(1.0, "damping ratio of both loops")


@dataclass(frozen=True, slots=True)
class PlantSpec:
    """Plant integration rate and the tangent-plane origin for JSBSim's latitude/longitude."""

    rate_hz: float = _positive(200.0, "integration rate; an integer multiple of controller.rate_hz")
    origin_lat_deg: float = spec(37.4, convert=_float, lo=-90.0, hi=90.0, lo_open=True, hi_open=True,
                                 doc="latitude of the grid's origin")
    origin_lon_deg: float = spec(-122.1, convert=_float, lo=-180.0, hi=180.0, doc="longitude of the grid's origin")


@dataclass(frozen=True, slots=True)
class NoiseSpec:
    """Band-limited white noise on the measured roll, yaw and position (Sec. 5.1)."""

    enabled: bool = spec(True, convert=_bool, doc="noise on")
    roll_std_deg: float = spec(0.1, convert=_float, lo=0.0, doc="roll standard deviation")
    yaw_std_deg: float = spec(0.1, convert=_float, lo=0.0, doc="yaw standard deviation")
    position_std_m: float = spec(1.0, convert=_float, lo=0.0, doc="position standard deviation")
    sample_time_s: float = _positive(0.1, "zero-order-held samples, as Simulink's band-limited white noise")


@dataclass(frozen=True, slots=True)
class Scenario:
    """A whole scenario. Build from a file with :func:`load_scenario`, or in code and :func:`validate`."""

    uav: UavSpec = section(UavSpec, required=True, doc="the UAV")
    target: TargetSpec = section(TargetSpec, required=True, doc="the target")
    name: str = spec("scenario", convert=_str, doc="name; a file's default is its stem")
    description: str = spec("", convert=_str, doc="what the scenario exercises")
    duration_s: float = _positive(300.0, "simulated time")
    seed: int = spec(1, convert=_int, lo=0, note="numpy's seed", doc="seed of the noise")
    grid: GridSpec = section(GridSpec, doc="the planner grid")
    forbidden: tuple[Rect, ...] = section(Rect, array=True, doc="forbidden rectangles")
    intruders: tuple[IntruderSpec, ...] = section(IntruderSpec, array=True, doc="intruders")
    planner: PlannerSpec = section(PlannerSpec, doc="planner settings")
    controller: ControllerSpec = section(ControllerSpec, doc="controller settings")
    plant: PlantSpec = section(PlantSpec, doc="plant settings")
    noise: NoiseSpec = section(NoiseSpec, doc="sensor noise")
    source: str = spec("<scenario>", convert=_str, in_file=False, doc="the file read, or a label")


# --------------------------------------------------------------------------- derived from the declarations


def _fields(cls: type) -> dict[str, dataclasses.Field]:
    """The fields of a section class that a scenario file may write, by name."""
    return {f.name: f for f in dataclasses.fields(cls) if f.metadata["in_file"]}


def _required(f: dataclasses.Field) -> bool:
    return f.default is MISSING and f.default_factory is MISSING


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _unknown(key: str, allowed: list[str]) -> str:
    close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
    hint = f" (did you mean {close[0]!r}?)" if close else f" (known keys: {', '.join(sorted(allowed))})"
    return f"unknown key{hint}"


def _rule(meta: Mapping[str, Any]) -> str:
    """The bounds of a field as the error states them: ``> 0``, ``in (0, 1]``, ``8``."""
    if meta["rule"]:
        text = meta["rule"]
    elif meta["allowed"] is not None:
        text = " or ".join(f"{a!r}" for a in meta["allowed"])
    else:
        lo, hi = meta["lo"], meta["hi"]
        if lo is not None and hi is not None:
            text = f"in {'(' if meta['lo_open'] else '['}{lo:g}, {hi:g}{')' if meta['hi_open'] else ']'}"
        elif lo is not None:
            text = f"{'>' if meta['lo_open'] else '>='} {lo:g}"
        else:
            text = f"{'<' if meta['hi_open'] else '<='} {hi:g}"
    return f"{text} ({meta['note']})" if meta["note"] else text


def _in_bounds(meta: Mapping[str, Any], v: Any) -> bool:
    lo, hi = meta["lo"], meta["hi"]
    if meta["allowed"] is not None and v not in meta["allowed"]:
        return False
    if lo is not None and not (v > lo if meta["lo_open"] else v >= lo):
        return False
    return hi is None or (v < hi if meta["hi_open"] else v <= hi)


def _check_field(f: dataclasses.Field, v: Any, key: str, types: _Problems, bounds: _Problems) -> None:
    """Check one value of a built section against its declaration: its converter (type, shape, finiteness:
    into ``types``), then its bounds (into ``bounds``)."""
    if v is None and f.default is None:
        return
    n = len(types.items)
    c = f.metadata["convert"](list(v) if isinstance(v, tuple) else v, key, types)
    if len(types.items) == n and c is not None and not _in_bounds(f.metadata, c):
        bounds.add(key, f"must be {_rule(f.metadata)}, got {v!r}")


def _check_section(obj: Any, path: str, types: _Problems, bounds: _Problems) -> None:
    """Check every field of a built section, and of the sections it holds, against its declaration."""
    for f in dataclasses.fields(obj):
        v, key, cls = getattr(obj, f.name), _join(path, f.name), f.metadata["section"]
        if cls is None:
            _check_field(f, v, key, types, bounds)
        elif f.metadata["array"]:
            if not isinstance(v, tuple) or not all(isinstance(e, cls) for e in v):
                types.add(key, f"expected a tuple of {cls.__name__}, got {v!r}")
                continue
            for n, e in enumerate(v):
                _check_section(e, f"{key}[{n}]", types, bounds)
        elif not isinstance(v, cls):
            types.add(key, f"expected a {cls.__name__}, got {_typename(v)} {v!r}")
        else:
            _check_section(v, key, types, bounds)


# --------------------------------------------------------------------------- parsing


def _convert_table(cls: type, raw: Any, path: str, pr: _Problems,
                   defaults: Mapping[str, Any] | None = None) -> Any:
    """Convert one table of a file into ``cls`` by its fields' converters; None after recording problems."""
    if not isinstance(raw, dict):
        pr.add(path, f"expected a table, got {_typename(raw)}")
        return None
    fields = _fields(cls)
    n = len(pr.items)
    vals: dict[str, Any] = dict(defaults or {})
    for k, v in raw.items():
        f = fields.get(k)
        if f is None:
            pr.add(_join(path, k), _unknown(k, list(fields)))
            continue
        c = f.metadata["convert"](v, _join(path, k), pr)
        if c is not None:
            vals[k] = c
    for k, f in fields.items():
        if _required(f) and k not in raw:
            pr.add(_join(path, k), f"required section [{k}] is missing" if f.metadata["section"] else
                   "required key is missing")
    if cls in _ONE_OF and not set(_ONE_OF[cls]) & raw.keys():
        pr.add(path, f"give {', '.join(_ONE_OF[cls])} or both")
    return cls(**vals) if len(pr.items) == n else None


def _convert_array(cls: type, raw: Any, path: str, pr: _Problems) -> tuple[Any, ...] | None:
    """Convert an array of tables of a file into a tuple of ``cls``; None after recording problems."""
    if not isinstance(raw, list):
        pr.add(path, f"expected an array of tables ([[{path}]]), got {_typename(raw)}")
        return None
    items = [_convert_table(cls, item, f"{path}[{n}]", pr) for n, item in enumerate(raw)]
    return None if any(it is None for it in items) else tuple(items)


def parse_scenario(doc: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    """Build and validate a :class:`Scenario` from a parsed TOML document.

    Args:
        doc: The document, as ``tomllib`` returns it (plain dicts, lists and scalars, in file units).
        source: Names the document in errors and becomes ``Scenario.source``; a file's stem is the default
            ``name``.

    Returns:
        The scenario, checked by :func:`validate`.

    Raises:
        ScenarioError: Every problem found (an unknown key, a value of the wrong type, a missing required key or
            section, a bound or cross-check of :func:`validate`), each naming its key path.
    """
    pr = _Problems()
    name = Path(source).stem if source and not source.startswith("<") else "scenario"
    sc = _convert_table(Scenario, dict(doc), "", pr, defaults={"source": source, "name": name})
    if pr.items or sc is None:
        if not pr.items:  # pragma: no cover - every incomplete path records a problem
            pr.add("", "incomplete scenario")
        raise _error(source, pr.items)
    return validate(sc)


def load_scenario(path: str | Path) -> Scenario:
    """Read, parse and validate a scenario file.

    Args:
        path: The TOML file.

    Returns:
        The scenario (``source`` is ``str(path)``; ``name`` defaults to the file's stem).

    Raises:
        ScenarioError: The file cannot be read, is not UTF-8 or not TOML, or :func:`parse_scenario` refuses it.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise _error(str(path), [("", f"cannot read file: {e.strerror or e}")]) from None
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise _error(str(path), [("", f"not UTF-8 text: {e.reason} at byte {e.start}")]) from None
    except tomllib.TOMLDecodeError as e:
        raise _error(str(path), [("", f"TOML syntax error: {e}")]) from None
    return parse_scenario(doc, source=str(path))


# --------------------------------------------------------------------------- semantic checks


def _is_integer_ratio(a: float, b: float) -> bool:
    r = a / b
    return abs(r - round(r)) <= 1e-9 * max(1.0, abs(r)) and round(r) >= 1


BYTES_PER_STATE_PI = 700
"""Policy iteration's bytes per state of the flattened MDP: successors and probabilities per action (int64 and
float64), rewards, and the sparse matrices built from them (measured about 600 on the paper model)."""


def planner_memory_bytes(sc: Scenario) -> int:
    """Estimated bytes of the planner's tables.

    Cells x layers (x headings when the heading is in the state), times the bytes per state of the solver
    (policy iteration flattens the MDP: :data:`BYTES_PER_STATE_PI`).

    Args:
        sc: The scenario (its grid size, horizon, solver and model are used).

    Returns:
        The estimate in bytes.
    """
    nx, ny = sc.grid.size
    layers = sc.planner.horizon_steps + 1
    per_state = BYTES_PER_STATE_PI if sc.planner.solver is Solver.POLICY_ITERATION else BYTES_PER_STATE
    if sc.planner.model is PlannerModel.KINEMATIC:
        mult = sc.planner.headings
    else:
        mult = 8 if sc.planner.heading_in_state else 1
    return nx * ny * layers * mult * per_state


def validate(sc: Scenario) -> Scenario:
    """Check a built :class:`Scenario`: every field against its declaration, then rates, geometry and memory.

    A scenario built in code or by :func:`replace` has not been through the file parser, so every field's
    converter is applied again (types, shapes, finiteness: these problems alone are reported if any), then its
    declared bounds, then the checks across fields (the reference roll limit, integer rate ratios, the start,
    the target, the rectangles, the intruders and their maneuvers, the planner's memory).

    Args:
        sc: The scenario.

    Returns:
        ``sc`` itself, unchanged.

    Raises:
        ScenarioError: Every problem found, each naming its key path (``planner.discount``,
            ``intruders[0].maneuvers[1].at_s``).
    """
    types, pr = _Problems(), _Problems()
    _check_section(sc, "", types, pr)
    if types.items:  # the checks below would misreport a wrong type, a NaN or an infinity
        raise _error(str(sc.source), types.items)

    c = sc.controller
    if c.reference_max_roll_deg > c.max_roll_deg:
        pr.add("controller.reference_max_roll_deg",
               f"must not exceed controller.max_roll_deg ({c.max_roll_deg}), got {c.reference_max_roll_deg}")

    # rates: integer ratios (docs/architecture.md), never rounded
    if sc.plant.rate_hz > 0 and c.rate_hz > 0 and not _is_integer_ratio(sc.plant.rate_hz, c.rate_hz):
        pr.add("plant.rate_hz", f"must be an integer multiple of controller.rate_hz ({c.rate_hz:g} Hz), "
                                f"got {sc.plant.rate_hz:g} Hz")
    for k, period in (("planner.step_s", sc.planner.step_s), ("planner.replan_period_s",
                                                             sc.planner.replan_period_s)):
        if period > 0 and c.rate_hz > 0 and not _is_integer_ratio(period * c.rate_hz, 1.0):
            pr.add(k, f"must be an integer number of control periods (1/{c.rate_hz:g} s), got {period:g} s")

    # geometry
    w, h = sc.grid.extent_m

    def inside_grid(p: tuple[float, float]) -> bool:
        return 0 <= p[0] < w and 0 <= p[1] < h

    if not inside_grid(sc.uav.position_m):
        pr.add("uav.position_m", f"{list(sc.uav.position_m)} is outside the grid [0, {w:g}) x [0, {h:g}) m")
    if not inside_grid(sc.target.position_m):
        pr.add("target.position_m",
               f"{list(sc.target.position_m)} is outside the grid [0, {w:g}) x [0, {h:g}) m")
    for n, r in enumerate(sc.forbidden):
        if r.min_m[0] >= r.max_m[0] or r.min_m[1] >= r.max_m[1]:
            pr.add(f"forbidden[{n}].max_m", f"must exceed min_m on both axes, got min {list(r.min_m)} "
                                            f"max {list(r.max_m)}")
            continue
        if r.contains(*sc.uav.position_m):
            pr.add(f"forbidden[{n}]", f"the start {list(sc.uav.position_m)} lies inside this rectangle")
        if r.contains(*sc.target.position_m):
            pr.add(f"forbidden[{n}]", f"the target {list(sc.target.position_m)} lies inside this rectangle")
    for n, it in enumerate(sc.intruders):
        d = math.dist(it.position_m, sc.uav.position_m)
        if d <= sc.planner.safety_distance_m:
            pr.add(f"intruders[{n}].position_m", f"starts {d:.1f} m from the UAV, inside the safety distance "
                                                 f"({sc.planner.safety_distance_m:g} m)")
        for m in range(1, len(it.maneuvers)):
            before, at = it.maneuvers[m - 1].at_s, it.maneuvers[m].at_s
            if at <= before:
                pr.add(f"intruders[{n}].maneuvers[{m}].at_s",
                       f"must be after the previous maneuver's ({before:g} s), got {at:g}")

    mem = planner_memory_bytes(sc)
    if mem > MEMORY_LIMIT_BYTES:
        pr.add("grid.size", f"grid {sc.grid.size[0]}x{sc.grid.size[1]} x {sc.planner.horizon_steps + 1} layers "
                            f"needs about {mem / 1024**3:.1f} GiB of planner tables, more than the "
                            f"{MEMORY_LIMIT_BYTES / 1024**3:.0f} GiB limit; reduce grid.size or "
                            f"planner.horizon_steps")
    if pr.items:
        raise _error(str(sc.source), pr.items)
    return sc


def _override(f: dataclasses.Field, v: Any, key: str, pr: _Problems) -> tuple[bool, Any]:
    """An override of :func:`replace` for field ``f``: ``(True, value in code form)``, or ``(False, None)`` after
    recording a problem naming ``key``."""
    cls = f.metadata["section"]
    if cls is not None:
        if f.metadata["array"]:
            if isinstance(v, tuple | list) and all(isinstance(e, cls) for e in v):
                return True, tuple(v)
            pr.add(key, f"expected a tuple of {cls.__name__}, got {v!r}")
        elif isinstance(v, cls):
            return True, v
        else:
            pr.add(key, f"expected a {cls.__name__}, got {_typename(v)} {v!r}")
        return False, None
    if v is None and f.default is None:
        return True, None
    n = len(pr.items)
    c = f.metadata["convert"](list(v) if isinstance(v, tuple) else v, key, pr)
    return len(pr.items) == n and c is not None, c


def replace(sc: Scenario, **changes: Any) -> Scenario:
    """A copy of ``sc`` with fields replaced, each converted and checked as the loader converts and checks it.

    A top-level field takes its value in code form (``seed=7``, ``duration_s=60.0``, ``planner=PlannerSpec()``,
    ``forbidden=(Rect(...),)``). A field of a section is named with a dot:
    ``replace(sc, **{"planner.backtracking": False})``; its value goes through the same converter as the file's
    key (so ``"planner.model": "kinematic"`` and ``PlannerModel.KINEMATIC`` are the same; an integer for a
    number becomes a float, as in a file). Dotted overrides apply on top of a replaced section.

    Args:
        sc: The scenario to copy.
        **changes: Field name (``seed``) or dotted section field (``planner.discount``) to its new value.

    Returns:
        The new scenario, checked by :func:`validate`.

    Raises:
        ScenarioError: An unknown key (with a did-you-mean), a value of the wrong type, a NaN or an infinity,
            or a new scenario that fails :func:`validate` (a value out of its bounds, a failed cross-check); each
            problem names the key.
    """
    pr = _Problems()
    fields = {f.name: f for f in dataclasses.fields(Scenario)}
    sections = [k for k, f in fields.items() if f.metadata["section"] and not f.metadata["array"]]
    top: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for k, v in changes.items():
        sec, dot, key = k.partition(".")
        if not dot:
            if k not in fields:
                pr.add(k, _unknown(k, list(fields)))
                continue
            ok, c = _override(fields[k], v, k, pr)
            if ok:
                top[k] = c
            continue
        if sec not in sections:
            pr.add(k, _unknown(sec, sections))
            continue
        sub = {f.name: f for f in dataclasses.fields(fields[sec].metadata["section"]) if not f.metadata["section"]}
        if key not in sub:
            pr.add(k, _unknown(key, list(sub)))
            continue
        ok, c = _override(sub[key], v, k, pr)
        if ok:
            nested.setdefault(sec, {})[key] = c
    if pr.items:
        raise _error(str(sc.source), pr.items)
    for sec, vals in nested.items():
        top[sec] = dataclasses.replace(top.get(sec, getattr(sc, sec)), **vals)
    return validate(dataclasses.replace(sc, **top))


def to_document(sc: Scenario) -> dict[str, Any]:
    """The TOML document of a scenario: ``parse_scenario(to_document(sc), sc.source) == sc``.

    Args:
        sc: The scenario.

    Returns:
        A plain dict in file units (enums as their values, tuples as lists); fields a file does not write
        (``source``), None values and empty arrays of tables are left out.
    """

    def plain(obj: Any) -> Any:
        if isinstance(obj, enum.Enum):
            return obj.value
        if isinstance(obj, tuple):
            return [plain(o) for o in obj]
        if dataclasses.is_dataclass(obj):
            return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                    if f.metadata["in_file"] and getattr(obj, f.name) is not None}
        return obj

    doc = plain(sc)
    for key in ("forbidden", "intruders"):
        if not doc[key]:
            doc.pop(key)
    for it in doc.get("intruders", []):
        if not it["maneuvers"]:
            it.pop("maneuvers")
        for man in it.get("maneuvers", []):
            if "velocity_mps" in man and man["turn_rate_deg_s"] == 0.0:
                man.pop("turn_rate_deg_s")   # a pure velocity change, written as before turns existed
    return doc
