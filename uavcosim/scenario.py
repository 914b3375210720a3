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
checks that involve more than one field (rates, geometry, the kinematic turn radius, memory).

Hostile and careless input is refused here too, before anything is built (``docs/reliability.md``): every number
has a range, texts a length, arrays of tables a count; a document nested deeper than :data:`MAX_NESTING` or a
file larger than :data:`MAX_FILE_BYTES` is refused before it is walked; :func:`memory_estimate` sums every large
array a run allocates against :data:`MEMORY_LIMIT_BYTES`; messages show values shortened.
"""

from __future__ import annotations

import builtins
import dataclasses
import difflib
import enum
import math
import re
import reprlib
import sys
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from uavcosim.airframe import G_MPS2
from uavcosim.errors import InputError, ScenarioError
from uavcosim.resources import is_model_name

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
    "ValueDtype",
    "PlannerModel",
    "Fallback",
    "ReferenceKind",
    "MAX_DETECTION_RANGE_M",
    "load_scenario",
    "parse_scenario",
    "replace",
    "validate",
    "to_document",
    "planner_memory_bytes",
    "memory_estimate",
    "MemoryTerm",
    "MEMORY_LIMIT_BYTES",
]

MEMORY_LIMIT_BYTES = 4 * 1024**3
"""Refuse scenarios whose run would need more than this (bytes): :func:`memory_estimate`, every large array."""

# --------------------------------------------------------------------------- bounds against hostile input
#
# Each bound keeps a value far from where the code stops working (float overflow, int64 cell indices, arrays
# that do not fit, loops that do not end) while leaving every sensible scenario valid; docs/reliability.md
# gives the reasons. A value beyond one is refused naming its key, before anything is built.

MAX_FILE_BYTES = 16 * 1024**2
"""Largest scenario file read: the largest valid scenario (1000 rectangles, 100 intruders of 1000 maneuvers)
is about 9 MB of TOML and loads in about 3.5 s."""

MAX_NESTING = 16
"""Deepest nesting of tables and arrays in a document (a scenario nests at most 6 deep:
``intruders[0].maneuvers[0].velocity_mps[0]``); checked before the document is walked."""

MAX_NAME_CHARS = 200
"""Longest ``name`` and ``uav.aircraft`` (they appear in figure titles, file headers and messages)."""

MAX_TEXT_CHARS = 10_000
"""Longest ``description``."""

MAX_SOURCE_CHARS = 4096
"""Longest ``source`` (a path: Linux's PATH_MAX)."""

SEED_LIMIT = 2**63
"""Seeds are in [0, 2**63): non-negative for numpy, and within int64 for the summary and ``--seed``."""

MAX_DURATION_S = 86_400.0
"""Longest ``duration_s`` (24 h, beyond any small UAV's endurance); also bounds ``lookahead_s`` and maneuver
times. The memory estimate may refuse less (the per-tick logs of a long run at a high control rate)."""

MAX_RATE_HZ = 2000.0
"""Highest ``plant.rate_hz`` (and so ``controller.rate_hz``, which divides it): JSBSim's usual rates are 60 to
1200 Hz; a faster step only multiplies the work."""

MAX_PERIOD_S = 3600.0
"""Longest ``planner.step_s``, ``planner.replan_period_s`` and ``noise.sample_time_s``."""

MAX_GRID_CELLS = 10_000
"""Most cells along a grid axis (the memory estimate refuses much less for a full square grid)."""

MAX_CELL_M = 1000.0
"""Largest ``grid.cell_m``: with :data:`MAX_GRID_CELLS` a grid spans at most :data:`MAX_COORD_M`."""

MAX_HORIZON_STEPS = 10_000
"""Most ``planner.horizon_steps`` (the memory estimate refuses much less on a large grid)."""

MAX_COORD_M = 1e7
"""Largest magnitude of a coordinate (m): 10 000 km, the largest grid; keeps cell indices within int64."""

MAX_SPEED_MPS = 1000.0
"""Largest speed and velocity component (m/s), about Mach 3: faster than anything that shares a small UAV's
airspace; with :data:`MAX_DURATION_S` a track stays within float and cell-index range."""

MAX_ALTITUDE_M = 20_000.0
"""Highest ``uav.altitude_m``: above any small UAV's ceiling (the JSBSim plant refuses an altitude its
aircraft cannot be trimmed at, lower than this, as a set-up error)."""

MAX_REWARD = 1e6
"""Largest magnitude of an MDP reward: only the rewards' ratios matter, and a few summed must stay finite."""

MAX_SAFETY_DISTANCE_M = 10_000.0
"""Largest ``planner.safety_distance_m``."""

MAX_FORBIDDEN = 1000
"""Most forbidden rectangles: the occupancy, the clearance checks of every replan and the summary's clearance
take time in proportion to rectangles x points."""

MAX_INTRUDERS = 100
"""Most intruders: conflict prediction and occupancy stamping run per intruder at every replan, the per-tick
logs hold 2 columns per intruder."""

MAX_MANEUVERS = 1000
"""Most maneuvers of one intruder (its track is evaluated per maneuver at every tick)."""

MAX_LATITUDE_DEG = 89.0
"""Largest |plant.origin_lat_deg|: the tangent plane's east axis degenerates at a pole."""

MAX_TURN_RADIUS_CELLS = 9.65
"""The kinematic model's largest minimum turn radius, in cells of ``grid.cell_m``: up to it every motion
primitive ends within 7 cells of its start, which the compiled solver's padding of 8 cells
(``uavcosim.planner.kinematic.PAD``: the landing cell plus one sideward cell) holds; beyond it (measured:
4 (1 + sqrt 2) = 9.657 cells) a primitive ends 8 cells away and the solver would read outside its arrays."""


MAX_PROBLEMS_SHOWN = 20
"""Most problems written in an error's message (all are kept in its ``problems``)."""


def _clip(text: str, n: int = 200) -> str:
    """``text`` shortened to about ``n`` characters for a message."""
    return text if len(text) <= n else f"{text[:n // 2]}...({len(text)} characters)"


def _error(source: str, problems: list[tuple[str, str]], cls: type[InputError] = ScenarioError) -> Any:
    """One ``cls`` error (a :class:`ScenarioError` by default) for all ``problems`` (``(key_path, message)``) of
    ``source``: the message is ``"<source>: <key>: <message>; ..."``; ``source`` and ``problems`` are kept as
    attributes."""
    problems = list(problems)
    text = "; ".join(f"{k}: {m}" if k else m for k, m in problems[:MAX_PROBLEMS_SHOWN])
    if len(problems) > MAX_PROBLEMS_SHOWN:
        text += f"; and {len(problems) - MAX_PROBLEMS_SHOWN} more problems"
    err = cls(f"{_clip(str(source))}: {text}")
    err.source = source
    err.problems = problems
    return err


class TerminalValue(enum.Enum):
    """Value assigned to states at the planning horizon."""

    ZERO = "zero"              # zero at the horizon (the paper's horizon is infinite: it has no terminal value)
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


class ReferenceKind(enum.Enum):
    """How the flatness stage turns a plan into the controller's roll and yaw references (Sec. 3.4)."""

    GUIDANCE = "guidance"      # a look-ahead guidance law (curvature feed-forward on kinematic plans), simulated
    PAPER = "paper"            # the paper's Eq. 27-39: Eq. 27 heading transitions timed by Eq. 35, Eq. 37 positions


class ValueDtype(enum.Enum):
    """Precision of the kinematic solver's value table (``planner.value_dtype``)."""

    AUTO = "auto"              # float32 while the target is well within float32's reach of the vehicle, else float64
    FLOAT64 = "float64"        # double precision: the values and policy of the policy-iteration reference
    FLOAT32 = "float32"        # single precision: a 1.4x faster solve, half the memory, near-ties decided in float32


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


class _Shown(reprlib.Repr):
    """``repr`` for messages: short whatever the value (a 2 MB string, a list of 20 000 items, a list nested 5000
    deep, an integer of 5000 digits, which ``repr`` itself refuses beyond 4300 digits)."""

    def __init__(self) -> None:
        super().__init__()
        self.maxlevel, self.maxlist, self.maxtuple, self.maxdict = 3, 6, 6, 6
        self.maxstring, self.maxother, self.maxlong = 60, 80, 40

    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 128:
            return f"an integer of {_digits(x)} digits"
        return super().repr_int(x, level)

    def repr_str(self, x: str, level: int) -> str:
        if len(x) > self.maxstring:
            return f"{builtins.repr(x[:40])}... ({len(x)} characters)"
        return builtins.repr(x)


def _digits(x: int) -> int:
    """The number of decimal digits of ``x`` (without converting it to a string)."""
    x = abs(x)
    d = max(1, math.floor((x.bit_length() - 1) * math.log10(2)) + 1)   # exact or one short
    return d + 1 if x >= 10**d else d


_show = _Shown().repr


def _typename(v: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a table"}.get(type(v), type(v).__name__)


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _too_large(v: Any) -> bool:
    """An integer beyond any float (``float(v)`` would raise OverflowError); far beyond every bound anyway."""
    return isinstance(v, int) and v.bit_length() > 1000


def _float(v: Any, key: str, pr: _Problems) -> float | None:
    if not _is_num(v):
        pr.add(key, f"expected a number, got {_typename(v)} {_show(v)}")
        return None
    if _too_large(v):
        pr.add(key, f"must be finite, got {_show(v)}")
        return None
    f = float(v)
    if not math.isfinite(f):
        pr.add(key, f"must be finite, got {_show(v)}")
        return None
    return f


def _int(v: Any, key: str, pr: _Problems) -> int | None:
    if isinstance(v, bool) or not isinstance(v, int):
        pr.add(key, f"expected an integer, got {_typename(v)} {_show(v)}")
        return None
    return v


def _bool(v: Any, key: str, pr: _Problems) -> bool | None:
    if not isinstance(v, bool):
        pr.add(key, f"expected true or false, got {_typename(v)} {_show(v)}")
        return None
    return v


def _str(v: Any, key: str, pr: _Problems) -> str | None:
    if not isinstance(v, str):
        pr.add(key, f"expected a string, got {_typename(v)} {_show(v)}")
        return None
    return v


def _text(max_chars: int, *, lines: bool = False, printable: bool = True) -> _Conv:
    """A converter to a string of at most ``max_chars`` characters; ``printable``: every character printable
    (``str.isprintable``; ``lines`` also allows newlines and tabs)."""
    def conv(v: Any, key: str, pr: _Problems) -> str | None:
        s = _str(v, key, pr)
        if s is None:
            return None
        if len(s) > max_chars:
            pr.add(key, f"must be at most {max_chars} characters, got {len(s)}")
            return None
        if printable:
            bad = next((n for n, ch in enumerate(s) if not (ch.isprintable() or (lines and ch in "\n\t"))), None)
            if bad is not None:
                pr.add(key, f"must be printable text, got the character U+{ord(s[bad]):04X} at position {bad}")
                return None
        return s
    return conv


def _model_name(v: Any, key: str, pr: _Problems) -> str | None:
    """An aircraft model's name: ``<dir>/<name>/<name>.xml`` is looked up by it, so no path separator, no leading dot
    and not empty (``docs/aircraft.md``)."""
    s = _text(MAX_NAME_CHARS)(v, key, pr)
    if s is None:
        return None
    if not is_model_name(s):
        pr.add(key, f"must be a model name (a directory name: no '/' or '\\', no leading '.', not empty), got {s!r}")
        return None
    return s


def _vec2(v: Any, key: str, pr: _Problems) -> tuple[float, float] | None:
    if not isinstance(v, list) or len(v) != 2 or not all(_is_num(e) for e in v):
        pr.add(key, f"expected a list of two numbers [x, y], got {_show(v)}")
        return None
    if not all(not _too_large(e) and math.isfinite(float(e)) for e in v):
        pr.add(key, f"must be finite, got {_show(v)}")
        return None
    return (float(v[0]), float(v[1]))


def _size2(v: Any, key: str, pr: _Problems) -> tuple[int, int] | None:
    if (not isinstance(v, list) or len(v) != 2
            or not all(isinstance(e, int) and not isinstance(e, bool) for e in v)):
        pr.add(key, f"expected a list of two integers [nx, ny], got {_show(v)}")
        return None
    if not all(e <= MAX_GRID_CELLS for e in v):   # before any arithmetic: an integer beyond any float
        pr.add(key, f"must be at most {MAX_GRID_CELLS} cells along each axis, got {_show(v)}")
        return None
    if v[0] < 2 or v[1] < 2:
        pr.add(key, f"grid needs at least 2 cells along each axis, got {_show(v)}")
        return None
    return (v[0], v[1])


def _enum(cls: type[enum.Enum]) -> _Conv:
    """A converter to ``cls``: from its value as written in a file, or a member of ``cls`` as given in code."""
    def conv(v: Any, key: str, pr: _Problems) -> Any:
        if isinstance(v, cls):
            return v
        names = [m.value for m in cls]
        if not isinstance(v, str) or v not in names:
            pr.add(key, f"expected one of {', '.join(repr(n) for n in names)}, got {_show(v)}")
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
        lo: Lower bound checked by :func:`validate` (None: none); ``lo_open`` makes it strict (``> lo``). The
            bounds of a vector (a tuple) hold for each of its components.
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
        ``hi_open``, ``allowed``, ``rule``, ``note``, ``doc``, ``in_file``, ``section`` (None), ``array`` (False)
        and ``max_items`` (None).
    """
    meta = {"convert": convert, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "allowed": allowed,
            "rule": rule, "note": note, "doc": doc, "in_file": in_file, "section": None, "array": False,
            "max_items": None}
    return field(default=default, metadata=MappingProxyType(meta))


def section(cls: type, *, array: bool = False, required: bool = False, max_items: int | None = None,
            note: str = "", doc: str = "") -> Any:
    """Declare a nested section: a table (``[grid]``) or an array of tables (``[[forbidden]]``) of ``cls``.

    Args:
        cls: The section's dataclass, itself declared with :func:`spec` and :func:`section`.
        array: An array of tables (a tuple of ``cls`` in code; default empty) instead of one table.
        required: The section must be given; else one table takes ``cls()``'s defaults.
        max_items: The most tables an array may hold (checked before they are converted); None: no limit.
        note: Why ``max_items`` holds, appended to the error in parentheses.
        doc: What the section holds.

    Returns:
        A ``dataclasses.field`` whose metadata holds the table converter (``convert``), ``section`` (``cls``),
        ``array``, ``max_items``, ``note``, ``doc`` and ``in_file`` (True), with no bounds.
    """
    if array:
        def convert(v: Any, key: str, pr: _Problems) -> Any:
            return _convert_array(cls, v, key, pr, max_items, note)
    else:
        def convert(v: Any, key: str, pr: _Problems) -> Any:
            return _convert_table(cls, v, key, pr)
    meta = {"convert": convert, "lo": None, "hi": None, "lo_open": False, "hi_open": False, "allowed": None,
            "rule": None, "note": note, "doc": doc, "in_file": True, "section": cls, "array": array,
            "max_items": max_items}
    if required:
        return field(metadata=MappingProxyType(meta))
    if array:
        return field(default=(), metadata=MappingProxyType(meta))
    return field(default_factory=cls, metadata=MappingProxyType(meta))


def _positive(default: float, doc: str, note: str = "", *, hi: float) -> Any:
    """A number > 0 and <= ``hi``."""
    return spec(default, convert=_float, lo=0.0, lo_open=True, hi=hi, rule=f"> 0 and <= {hi:g}", note=note,
                doc=doc)


def _nonnegative(default: float, doc: str, note: str = "", *, hi: float) -> Any:
    """A number >= 0 and <= ``hi``."""
    return spec(default, convert=_float, lo=0.0, hi=hi, rule=f">= 0 and <= {hi:g}", note=note, doc=doc)


def _point(doc: str) -> Any:
    """A required position (m), each coordinate within :data:`MAX_COORD_M`."""
    return spec(convert=_vec2, lo=-MAX_COORD_M, hi=MAX_COORD_M,
                rule=f"within [-{MAX_COORD_M:g}, {MAX_COORD_M:g}] m on each axis", doc=doc)


def _velocity(default: Any, doc: str) -> Any:
    """A velocity (m/s), each component within :data:`MAX_SPEED_MPS`."""
    return spec(default, convert=_vec2, lo=-MAX_SPEED_MPS, hi=MAX_SPEED_MPS,
                rule=f"within [-{MAX_SPEED_MPS:g}, {MAX_SPEED_MPS:g}] m/s on each axis", doc=doc)


# --------------------------------------------------------------------------- the sections


@dataclass(frozen=True, slots=True)
class GridSpec:
    """Planner grid: cell (i, j) covers [i, i+1)*cell_m along x times [j, j+1)*cell_m along y."""

    cell_m: float = _positive(30.0, "side of a square cell", hi=MAX_CELL_M)
    size: tuple[int, int] = spec((80, 40), convert=_size2, hi=MAX_GRID_CELLS,
                                 rule=f"at most {MAX_GRID_CELLS} cells along each axis",
                                 doc="cells along x and y, at least 2 each")

    @property
    def extent_m(self) -> tuple[float, float]:
        """The grid's width and height (m)."""
        return (self.size[0] * self.cell_m, self.size[1] * self.cell_m)


@dataclass(frozen=True, slots=True)
class UavSpec:
    """The UAV's initial state and its aircraft model."""

    position_m: tuple[float, float] = _point("start position, on the grid")
    heading_deg: float = spec(0.0, convert=_float, lo=-360.0, hi=360.0, doc="initial heading, from +x toward +y")
    speed_mps: float = _positive(30.0, "airspeed", hi=MAX_SPEED_MPS)
    altitude_m: float = _positive(300.0, "flight altitude", note="above ground", hi=MAX_ALTITUDE_M)
    aircraft: str | None = spec(None, convert=_model_name,
                                doc="aircraft model; None: the project's default model")

    @property
    def heading_rad(self) -> float:
        """The initial heading (rad)."""
        return math.radians(self.heading_deg)


@dataclass(frozen=True, slots=True)
class TargetSpec:
    """The target: a point, or one moving at constant velocity."""

    position_m: tuple[float, float] = _point("initial position, on the grid")
    velocity_mps: tuple[float, float] = _velocity((0.0, 0.0), "constant velocity")
    capture_radius_m: float = _positive(30.0, "reached within this distance", hi=MAX_COORD_M)

    @property
    def moving(self) -> bool:
        """Whether the target moves (a non-zero velocity)."""
        return self.velocity_mps != (0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Rect:
    """Axis-aligned forbidden rectangle (m)."""

    min_m: tuple[float, float] = _point("lower-left corner")
    max_m: tuple[float, float] = _point("upper-right corner, beyond min_m on both axes")

    def contains(self, x: float, y: float) -> bool:
        """Whether the point ``(x, y)`` (m) lies in the closed rectangle.

        Args:
            x: Coordinate along x (m).
            y: Coordinate along y (m).

        Returns:
            True on the rectangle or inside it.
        """
        return self.min_m[0] <= x <= self.max_m[0] and self.min_m[1] <= y <= self.max_m[1]


MAX_DETECTION_RANGE_M = 1e6
"""Largest ``planner.detection_range_m`` (m); beyond any grid (omit the key for an unlimited range)."""

MAX_INTRUDER_TURN_RATE_DEG_S = 30.0
"""Largest |turn_rate_deg_s| of an intruder maneuver (deg/s); a small fixed wing at 30 m/s and 60 deg of bank
turns at about 33 deg/s."""


@dataclass(frozen=True, slots=True)
class Maneuver:
    """From ``at_s`` on: velocity ``velocity_mps`` (None: keep the current one), then a coordinated turn at
    constant speed at ``turn_rate_deg_s`` (deg/s, positive from +x toward +y; 0: straight) until the next one."""

    at_s: float = spec(convert=_float, lo=0.0, hi=MAX_DURATION_S,
                       doc="start time; the maneuvers of an intruder are increasing")
    velocity_mps: tuple[float, float] | None = _velocity(None, "new velocity; None: keep the current one")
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

    position_m: tuple[float, float] = _point("initial position, outside the safety distance")
    velocity_mps: tuple[float, float] = _velocity(MISSING, "initial velocity")
    maneuvers: tuple[Maneuver, ...] = section(Maneuver, array=True, max_items=MAX_MANEUVERS,
                                              note="the track is evaluated per maneuver at every tick",
                                              doc="velocity and turn-rate changes")


@dataclass(frozen=True, slots=True)
class PlannerSpec:
    """Planner settings (paper Table 1 and Sec. 3.2 as defaults)."""

    step_s: float = _positive(1.0, "time of one layer; an integer number of control periods", hi=MAX_PERIOD_S)
    horizon_steps: int = spec(120, convert=_int, lo=1, hi=MAX_HORIZON_STEPS, doc="layers after the first")
    discount: float = spec(0.6, convert=_float, lo=0.0, hi=1.0, lo_open=True, hi_open=True, doc="MDP discount")
    p_forward: float = spec(0.9, convert=_float, lo=0.0, hi=1.0, lo_open=True,
                            doc="probability that a move goes where it is meant to")
    reward_target: float = _positive(20.0, "reward at the target", hi=MAX_REWARD)
    reward_obstacle: float = spec(-20.0, convert=_float, lo=-MAX_REWARD, hi=0.0, hi_open=True,
                                  rule=f"< 0 and >= -{MAX_REWARD:g}", doc="reward in an obstacle")
    reward_step: float = spec(-1e-10, convert=_float, lo=-MAX_REWARD, hi=MAX_REWARD,
                              doc="reward of every other step")
    safety_distance_m: float = _nonnegative(50.0, "separation kept from intruders", hi=MAX_SAFETY_DISTANCE_M)
    backtracking: bool = spec(True, convert=_bool,
                              doc="the backtracking path search (Remark 4's checks); false: greedy rollout")
    terminal_value: TerminalValue = spec(TerminalValue.COST_TO_GO, convert=_enum(TerminalValue),
                                         doc="value at the horizon")
    replan_period_s: float = _positive(1.0, "time between replans; an integer number of control periods",
                                       hi=MAX_PERIOD_S)
    solver: Solver = spec(Solver.FAST, convert=_enum(Solver), doc="MDP solver")
    lookahead_s: float = _positive(60.0, "conflict prediction window (t_cpa in [0, lookahead_s])",
                                   hi=MAX_DURATION_S)
    heading_in_state: bool = spec(False, convert=_bool,
                                  doc="state (cell, heading, t): heading continuity by construction")
    model: PlannerModel = spec(PlannerModel.KINEMATIC, convert=_enum(PlannerModel), doc="motion model")
    headings: int = spec(8, convert=_int, allowed=(8,), note="the only heading lattice built: k * 45 deg",
                         doc="kinematic model: number of discrete headings")
    value_dtype: ValueDtype = spec(ValueDtype.AUTO, convert=_enum(ValueDtype),
                                   doc="kinematic model: precision of the solver's value table")
    turning_intruders: bool = spec(True, convert=_bool,
                                   doc="also predict each intruder along an arc at its estimated turn rate")
    keep_side: bool = spec(True, convert=_bool,
                           doc="keep the side an intruder is passed on unless the other is clearly better")
    fallback: Fallback = spec(Fallback.LEAST_RISK, convert=_enum(Fallback), doc="what to fly with no free path")
    detection_range_m: float | None = spec(None, convert=_float, lo=0.0, lo_open=True, hi=MAX_DETECTION_RANGE_M,
                                           rule=f"> 0 and <= {MAX_DETECTION_RANGE_M:g}",
                                           doc="an intruder is known to the planner only while it is within "
                                               "this distance of the UAV; omitted: unlimited")
    avoid_intruders: bool = spec(True, convert=_bool,
                                 doc="false: the planner ignores the intruders (they still fly and are logged): "
                                     "the avoidance-off arm of a campaign's risk ratio")


MAX_ROLL_LIMIT_DEG = 80.0
"""Roll limits (``controller.max_roll_deg``, ``reference_max_roll_deg``) must stay below this (deg): the flatness
reference's coordinated-turn roll is bounded below it (:func:`uavcosim.planner.flatness.build_reference`), and so
are the last-resort search's emergency and escape limits, which lie between the two."""


@dataclass(frozen=True, slots=True)
class ControllerSpec:
    """Lateral controller (Sec. 4) and the limits of Eq. 6 and Table 1."""

    rate_hz: float = _positive(50.0, "control rate; divides plant.rate_hz", hi=MAX_RATE_HZ)
    max_roll_deg: float = spec(30.0, convert=_float, lo=0.0, hi=MAX_ROLL_LIMIT_DEG, lo_open=True, hi_open=True,
                               doc="roll limit")
    reference_max_roll_deg: float = spec(25.0, convert=_float, lo=0.0, hi=MAX_ROLL_LIMIT_DEG, lo_open=True,
                                         hi_open=True,
                                         doc="the flatness reference keeps this margin below max_roll_deg")
    max_aileron_deg: float = _positive(25.0, "aileron limit", hi=90.0)
    max_rudder_deg: float = _positive(30.0, "rudder limit", hi=90.0)
    roll_natural_freq_rps: float = _positive(10.0, "roll loop natural frequency", hi=1000.0)
    yaw_natural_freq_rps: float = _positive(4.0, "yaw loop natural frequency", hi=1000.0)
    damping_ratio: float = _positive(1.0, "damping ratio of both loops", hi=100.0)
    reference: ReferenceKind = spec(ReferenceKind.GUIDANCE, convert=_enum(ReferenceKind),
                                    doc="the flatness reference: a guidance law, or the paper's Eq. 27-39")


@dataclass(frozen=True, slots=True)
class PlantSpec:
    """Plant integration rate and the tangent-plane origin for JSBSim's latitude/longitude."""

    rate_hz: float = _positive(200.0, "integration rate; an integer multiple of controller.rate_hz",
                               hi=MAX_RATE_HZ)
    origin_lat_deg: float = spec(37.4, convert=_float, lo=-MAX_LATITUDE_DEG, hi=MAX_LATITUDE_DEG,
                                 note="the tangent plane degenerates at a pole",
                                 doc="latitude of the grid's origin")
    origin_lon_deg: float = spec(-122.1, convert=_float, lo=-180.0, hi=180.0, doc="longitude of the grid's origin")


@dataclass(frozen=True, slots=True)
class NoiseSpec:
    """Band-limited white noise on the measured roll, yaw and position (Sec. 5.1)."""

    enabled: bool = spec(True, convert=_bool, doc="noise on")
    roll_std_deg: float = _nonnegative(0.1, "roll standard deviation", hi=90.0)
    yaw_std_deg: float = _nonnegative(0.1, "yaw standard deviation", hi=90.0)
    position_std_m: float = _nonnegative(1.0, "position standard deviation", hi=1000.0)
    sample_time_s: float = _positive(0.1, "zero-order-held samples, as Simulink's band-limited white noise; at "
                                          "least one control period", hi=MAX_PERIOD_S)


@dataclass(frozen=True, slots=True)
class Scenario:
    """A whole scenario. Build from a file with :func:`load_scenario`, or in code and :func:`validate`."""

    uav: UavSpec = section(UavSpec, required=True, doc="the UAV")
    target: TargetSpec = section(TargetSpec, required=True, doc="the target")
    name: str = spec("scenario", convert=_text(MAX_NAME_CHARS),
                     doc="name (printable); a file's default is its stem")
    description: str = spec("", convert=_text(MAX_TEXT_CHARS, lines=True), doc="what the scenario exercises")
    duration_s: float = _positive(300.0, "simulated time", hi=MAX_DURATION_S)
    seed: int = spec(1, convert=_int, lo=0, hi=SEED_LIMIT, hi_open=True, rule=">= 0 and < 2**63",
                     note="numpy's seed, an int64", doc="seed of the noise")
    grid: GridSpec = section(GridSpec, doc="the planner grid")
    forbidden: tuple[Rect, ...] = section(Rect, array=True, max_items=MAX_FORBIDDEN,
                                          note="occupancy and clearance take time per rectangle and point",
                                          doc="forbidden rectangles")
    intruders: tuple[IntruderSpec, ...] = section(IntruderSpec, array=True, max_items=MAX_INTRUDERS,
                                                  note="prediction and occupancy run per intruder at every replan",
                                                  doc="intruders")
    planner: PlannerSpec = section(PlannerSpec, doc="planner settings")
    controller: ControllerSpec = section(ControllerSpec, doc="controller settings")
    plant: PlantSpec = section(PlantSpec, doc="plant settings")
    noise: NoiseSpec = section(NoiseSpec, doc="sensor noise")
    source: str = spec("<scenario>", convert=_text(MAX_SOURCE_CHARS, printable=False), in_file=False,
                       doc="the file read, or a label")


# --------------------------------------------------------------------------- derived from the declarations


def _fields(cls: type) -> dict[str, dataclasses.Field]:
    """The fields of a section class that a scenario file may write, by name."""
    return {f.name: f for f in dataclasses.fields(cls) if f.metadata["in_file"]}


def _required(f: dataclasses.Field) -> bool:
    return f.default is MISSING and f.default_factory is MISSING


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _unknown(key: str, allowed: list[str]) -> str:
    close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6) if len(key) <= 100 else []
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
    if isinstance(v, tuple):   # a vector: the bounds hold for each component
        return all(_in_bounds(meta, e) for e in v)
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
        bounds.add(key, f"must be {_rule(f.metadata)}, got {_show(v)}")


def _check_section(obj: Any, path: str, types: _Problems, bounds: _Problems) -> None:
    """Check every field of a built section, and of the sections it holds, against its declaration."""
    for f in dataclasses.fields(obj):
        v, key, cls = getattr(obj, f.name), _join(path, f.name), f.metadata["section"]
        if cls is None:
            _check_field(f, v, key, types, bounds)
        elif f.metadata["array"]:
            if not isinstance(v, tuple) or not all(isinstance(e, cls) for e in v):
                types.add(key, f"expected a tuple of {cls.__name__}, got {_show(v)}")
                continue
            if _too_many(f.metadata, v, key, bounds):
                continue
            for n, e in enumerate(v):
                _check_section(e, f"{key}[{n}]", types, bounds)
        elif not isinstance(v, cls):
            types.add(key, f"expected a {cls.__name__}, got {_typename(v)} {_show(v)}")
        else:
            _check_section(v, key, types, bounds)


# --------------------------------------------------------------------------- parsing


def _too_many(meta: Mapping[str, Any], items: Any, key: str, pr: _Problems) -> bool:
    """Whether an array of tables holds more than its declared ``max_items`` (recorded as a problem)."""
    most = meta["max_items"]
    if most is None or len(items) <= most:
        return False
    note = f" ({meta['note']})" if meta["note"] else ""
    pr.add(key, f"at most {most} are allowed{note}, got {len(items)}")
    return True


def _key_text(k: Any) -> str:
    """A key of a document as a message shows it: itself when short and printable, else its short repr."""
    return k if isinstance(k, str) and len(k) <= 60 and k.isprintable() else _show(k)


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
        f = fields.get(k) if isinstance(k, str) else None
        if f is None:
            pr.add(_join(path, _key_text(k)),
                   _unknown(k, list(fields)) if isinstance(k, str) else "keys must be strings")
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


def _convert_array(cls: type, raw: Any, path: str, pr: _Problems, max_items: int | None = None,
                   note: str = "") -> tuple[Any, ...] | None:
    """Convert an array of tables of a file into a tuple of ``cls``; None after recording problems (an array
    longer than ``max_items`` is refused before its tables are converted)."""
    if not isinstance(raw, list):
        pr.add(path, f"expected an array of tables ([[{path}]]), got {_typename(raw)}")
        return None
    if _too_many({"max_items": max_items, "note": note}, raw, path, pr):
        return None
    items = [_convert_table(cls, item, f"{path}[{n}]", pr) for n, item in enumerate(raw)]
    return None if any(it is None for it in items) else tuple(items)


def _too_deep(doc: Any) -> str | None:
    """The key path of the first table or array of ``doc`` nested deeper than :data:`MAX_NESTING`, or None.

    Iterative, with one iterator per level: memory in proportion to the depth walked (at most the bound), whatever
    the document's size, and no recursion (a cyclic document is refused as too deep)."""
    def children(node: Any) -> Any:
        return iter(node.items()) if isinstance(node, dict) else iter(enumerate(node))

    keys: list[Any] = []
    stack = [children(doc)]
    while stack:
        for k, v in stack[-1]:
            if isinstance(v, dict | list | tuple):
                keys.append(k)
                if len(stack) >= MAX_NESTING:
                    path = ""
                    for key in keys[:MAX_NESTING + 1]:
                        path = f"{path}[{key}]" if isinstance(key, int) else _join(path, _key_text(key))
                    return path
                stack.append(children(v))
                break
        else:
            stack.pop()
            if keys:
                keys.pop()
    return None


def _default_name(stem: str) -> str:
    """A file's stem as a default ``name``: non-printable characters replaced by ``_``, at most
    :data:`MAX_NAME_CHARS`."""
    return "".join(ch if ch.isprintable() else "_" for ch in stem[:MAX_NAME_CHARS]) or "scenario"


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
            section, a bound or cross-check of :func:`validate`), each naming its key path; a document nested
            deeper than :data:`MAX_NESTING` is refused before it is walked.
    """
    source = str(source)
    if not isinstance(doc, Mapping):
        raise _error(source, [("", f"expected a table of keys and values, got {_typename(doc)}")])
    doc = dict(doc)
    deep = _too_deep(doc)
    if deep is not None:
        raise _error(source, [(deep, f"tables and arrays nested deeper than {MAX_NESTING} levels (a scenario "
                                     f"nests at most 6)")])
    pr = _Problems()
    name = _default_name(Path(source).stem) if source and not source.startswith("<") else "scenario"
    sc = _convert_table(Scenario, doc, "", pr, defaults={"source": source, "name": name})
    if pr.items or sc is None:
        if not pr.items:  # pragma: no cover - every incomplete path records a problem
            pr.add("", "incomplete scenario")
        raise _error(source, pr.items)
    return validate(sc)


def apply_overrides(doc: Mapping[str, Any], overrides: Mapping[str, Any] | None) -> Mapping[str, Any]:
    """A parsed document with ``overrides`` (dotted keys: ``"planner.model"``, ``"seed"``,
    ``"scenario.planner.model"``; values in file form) set in it, so that the document is validated once, as it will
    be flown (an option such as ``--model paper`` can make a file valid that is not valid as written). A table on the
    way that is not a table is left for the parser to refuse.

    Args:
        doc: the document, as ``tomllib`` returns it.
        overrides: the keys to set (None or empty: ``doc`` itself).

    Returns:
        A copy of ``doc`` with the keys set, the tables on their paths copied (``doc`` itself when there are none).
    """
    if not overrides or not isinstance(doc, Mapping):
        return doc
    out = dict(doc)
    for key, value in overrides.items():
        *head, last = key.split(".")
        node = out
        for part in head:
            sub = node.get(part, {})
            if not isinstance(sub, Mapping):
                break
            node[part] = sub = dict(sub)
            node = sub
        else:
            node[last] = value
    return out


def load_scenario(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read, parse and validate a scenario file.

    Args:
        path: The TOML file.
        overrides: keys set in the document before it is validated (:func:`apply_overrides`: the command line's
            ``--model``, ``--seed`` ...).

    Returns:
        The scenario (``source`` is ``str(path)``; ``name`` defaults to the file's stem).

    Raises:
        ScenarioError: The file cannot be read, is not UTF-8 or not TOML, or :func:`parse_scenario` refuses it.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise _error(str(path), [("", f"cannot read file: {e.strerror or e}")]) from None
    if len(data) > MAX_FILE_BYTES:
        raise _error(str(path), [("", f"larger than {MAX_FILE_BYTES // 1024**2} MiB: not a scenario file")])
    try:
        text = data.decode("utf-8")
        doc = tomllib.loads(text)
    except UnicodeDecodeError as e:
        raise _error(str(path), [("", f"not UTF-8 text: {e.reason} at byte {e.start}")]) from None
    except tomllib.TOMLDecodeError as e:
        raise _error(str(path), [("", f"TOML syntax error: {e}")]) from None
    except RecursionError:   # tomllib parses nested arrays and inline tables recursively
        raise _error(str(path), [("", f"arrays or inline tables nested too deeply for the TOML parser (a "
                                      f"scenario nests at most 6 levels, {MAX_NESTING} are allowed)")]) from None
    except ValueError as e:   # an integer longer than Python converts (sys.get_int_max_str_digits)
        raise _error(str(path), [("", _parse_failure(text, e))]) from None
    return parse_scenario(apply_overrides(doc, overrides), source=str(path))


def _parse_failure(text: str, e: ValueError) -> str:
    """The message of a value the TOML parser could not convert (``tomllib`` raises a bare ValueError for an
    integer longer than ``sys.get_int_max_str_digits()``): the line of the first such integer."""
    limit = sys.get_int_max_str_digits()
    m = re.search(rf"[0-9][0-9_]{{{max(limit - 1, 1)},}}", text) if limit else None
    if m is not None:
        line = text.count("\n", 0, m.start()) + 1
        return f"line {line}: an integer of {len(m.group().replace('_', ''))} digits (at most {limit} are read)"
    return f"cannot read a value: {_clip(' '.join(str(e).split()))}"


# --------------------------------------------------------------------------- semantic checks


def _is_integer_ratio(a: float, b: float) -> bool:
    r = a / b
    if not math.isfinite(r):   # bounded values never get here; they are refused besides
        return False
    return abs(r - round(r)) <= 1e-9 * max(1.0, abs(r)) and round(r) >= 1


# Bytes of each large array a run allocates, measured with tracemalloc and the process's peak RSS on the
# planner at several grid sizes and horizons and on simplified-plant runs of several durations (docs/reliability.md
# gives the measurements). The estimate is their sum against MEMORY_LIMIT_BYTES.

GRID_FAST_BYTES_PER_CELL_LAYER = 9
"""The paper model's fast solver: the value (float64) and policy (int8) tables, preallocated once and reused."""

GRID_HEADING_BYTES_PER_CELL_LAYER = 156
"""The paper model with ``heading_in_state``: value (float64) and policy (int8) tables of 8 headings, allocated
per solve: the new and the previous solution are held together, and the solver's temporaries (measured 156 to
157 with the occupancy)."""

BYTES_PER_STATE_PI = 1150
"""Policy iteration on the paper model, per state of the flattened MDP: successors (int64) and probabilities
(float64) of 3 outcomes for each of 8 actions, the rewards, 8 sparse transition matrices, the policy's matrix and
the Q table, and the flattening's temporaries (measured 1021 with tracemalloc, 1096 as peak RSS)."""

BYTES_PER_STATE_KINEMATIC_PI = 1300
"""Policy iteration on the kinematic model, per state (cell x heading x layer, the primitives' extra layers
included): 6 outcomes for each of 5 primitives (measured 1210 to 1250)."""

GRID_OCCUPANCY_BYTES_PER_CELL_LAYER = 4
"""The paper model's occupancy: the blocked layers of the new plan and of the one held, and their temporaries."""

KINEMATIC_OCCUPANCY_BYTES_PER_CELL_LAYER = 40
"""The kinematic model's occupancy: blocked layers (bool) and the per-layer move masks of the dynamic obstacles
and of the target (two uint64 arrays), for the new model and the one held for reuse, and their temporaries."""
KINEMATIC_SEARCH_BYTES = 4 * 4_000_000 + 40 * (3 * 200_000 + 2)
"""The kinematic model's last-resort path search at its largest: a float32 table of at most
``lattice_replanner.SEARCH_MAX_BINS`` bins and 40-byte nodes, at most three per expansion of its
``SEARCH_BUDGET`` (the test suite checks these numbers against the planner's)."""

KINEMATIC_PAD_CELLS = 8
"""Cells of padding on each side of the kinematic solver's value and occupancy arrays."""

BYTES_PER_TICK = 1300
"""Per control tick: the logged state, reference, command and flag rows, the time and the target's track, the
channels built from them, the summary's temporaries and the CSV written (measured 1100 to 1260)."""

BYTES_PER_TICK_INTRUDER = 150
"""Per control tick and intruder: the ground-truth track (position and velocity, 2 x 2 float64), its channels,
the separation computed for the summary and its CSV columns (measured 135)."""

BYTES_PER_PLAN_POINT = 40
"""Per point of a plan kept in the run's plan records: the waypoint and the timed curve's point and time."""

CLEARANCE_CHUNK_BYTES = 16 * 1024**2
"""The summary's forbidden clearance is computed in chunks of points (``uavcosim.world.rect_clearance``): its
temporaries stay below about this whatever the number of ticks and rectangles."""


@dataclass(frozen=True, slots=True)
class MemoryTerm:
    """One part of :func:`memory_estimate`: what it is, its bytes, the key to change to shrink it, the sizes it
    follows and what to change."""

    name: str
    bytes: float
    key: str
    detail: str
    advice: str


def _kinematic_extra_layers(sc: Scenario) -> float:
    """An upper bound of the kinematic primitives' longest span in layers (``PrimitiveSet.max_layers``).

    Below :data:`MAX_TURN_RADIUS_CELLS` no primitive is longer than 4 + R_min/cell_m cells (measured over the
    turn radii up to the bound: at most 8.6 cells, 7.3 at the defaults); it lasts that length over the speed,
    in layers of ``planner.step_s``, plus one layer for the fractional landing."""
    rho = _turn_radius_m(sc) / sc.grid.cell_m
    layers = (4.0 + min(rho, MAX_TURN_RADIUS_CELLS)) * sc.grid.cell_m / (sc.uav.speed_mps * sc.planner.step_s)
    return math.ceil(layers) + 1.0 if layers < 1e15 else layers


def _turn_radius_m(sc: Scenario) -> float:
    """The kinematic model's minimum turn radius V^2 / (g tan phi_ref) (m; inf for a vanishing roll)."""
    tan = math.tan(math.radians(sc.controller.reference_max_roll_deg))
    return sc.uav.speed_mps**2 / (G_MPS2 * tan) if tan > 0 else math.inf


def memory_estimate(sc: Scenario) -> tuple[MemoryTerm, ...]:
    """Estimated bytes of every large array a run of ``sc`` allocates, as terms.

    The planner's tables (per solver and model: values and policies, or policy iteration's flattened MDP), the
    occupancy layers (T+1, nx, ny) with the kinematic model's move masks, the per-tick logs with each intruder's
    ground truth (ticks x intruders x 2 x 2 floats) and the summary's clearance, and the plan records (one per
    replan). The constants are measured (see their docs).

    Args:
        sc: The scenario.

    Returns:
        The terms, largest first (bytes as floats: a hostile scenario may need more than any integer type).
    """
    nx, ny = sc.grid.size
    p = sc.planner
    T = float(p.horizon_steps)
    L = T + 1.0
    N = float(nx) * float(ny)
    shape = f"grid {nx}x{ny} x {p.horizon_steps + 1} layers"
    grid_advice = "reduce grid.size or planner.horizon_steps"
    pi = p.solver is Solver.POLICY_ITERATION
    terms = []
    if p.model is PlannerModel.KINEMATIC:
        H = float(p.headings)
        D = _kinematic_extra_layers(sc)
        padded = (nx + 2.0 * KINEMATIC_PAD_CELLS) * (ny + KINEMATIC_PAD_CELLS)   # rows share their padding
        key, advice, span = "grid.size", grid_advice, ""
        if D > L:   # a slow aircraft on large cells: a primitive spans more layers than the horizon
            key, advice = "uav.speed_mps", "raise uav.speed_mps or planner.step_s, or lower grid.cell_m"
            span = f" + {D:.3g} layers a primitive spans at {sc.uav.speed_mps:g} m/s"
        if pi:
            states = (T + D) * H * N
            terms.append(MemoryTerm("policy iteration's flattened MDP", states * BYTES_PER_STATE_KINEMATIC_PI,
                                    key, f"{shape}{span} x {p.headings} headings: {states:.3g} states",
                                    advice + ', or planner.solver = "fast"'))
        else:   # the new and the held solution: padded values over T + D layers, policies over T
            value_bytes = 4.0 if p.value_dtype is ValueDtype.FLOAT32 else 8.0   # auto: float64 at worst
            tables = 2.0 * ((T + D) * H * padded * value_bytes + T * H * N)
            terms.append(MemoryTerm("kinematic value and policy tables", tables, key,
                                    f"{shape}{span} x {p.headings} headings, new and held", advice))
        occ = L * N * KINEMATIC_OCCUPANCY_BYTES_PER_CELL_LAYER + L * padded
        terms.append(MemoryTerm("occupancy layers and move masks", occ, "grid.size", shape, grid_advice))
        terms.append(MemoryTerm("the last-resort path search", float(KINEMATIC_SEARCH_BYTES), "planner.model",
                                "a capped table and node budget, whatever the grid", 'planner.model = "paper"'))
    else:
        if p.heading_in_state:   # the heading-in-state grid has only the fast solver
            terms.append(MemoryTerm("value and policy tables of 8 headings", L * N * GRID_HEADING_BYTES_PER_CELL_LAYER,
                                    "grid.size", f"{shape} x 8 headings, new and held", grid_advice))
        elif pi:
            states = L * N
            terms.append(MemoryTerm("policy iteration's flattened MDP", states * BYTES_PER_STATE_PI, "grid.size",
                                    f"{shape}: {states:.3g} states", grid_advice + ', or planner.solver = "fast"'))
        else:
            terms.append(MemoryTerm("value and policy tables", L * N * GRID_FAST_BYTES_PER_CELL_LAYER, "grid.size",
                                    shape, grid_advice))
        terms.append(MemoryTerm("occupancy layers", L * N * GRID_OCCUPANCY_BYTES_PER_CELL_LAYER, "grid.size", shape,
                                grid_advice))
    ticks = math.floor(sc.duration_s * sc.controller.rate_hz) + 2.0
    k = len(sc.intruders)
    terms.append(MemoryTerm("per-tick logs and ground truth",
                            ticks * (BYTES_PER_TICK + k * BYTES_PER_TICK_INTRUDER) + CLEARANCE_CHUNK_BYTES,
                            "duration_s", f"{ticks:.0f} ticks at {sc.controller.rate_hz:g} Hz, {k} intruders",
                            "reduce duration_s or controller.rate_hz"))
    replans = math.floor(sc.duration_s / p.replan_period_s) + 1.0
    points = T + 2.0   # the paper model: the grid path's cells
    if p.model is PlannerModel.KINEMATIC:   # the timed curve every 5 m, at most T primitives of the horizon's time
        rho = min(_turn_radius_m(sc) / sc.grid.cell_m, MAX_TURN_RADIUS_CELLS)
        points += min(T * p.step_s * sc.uav.speed_mps, T * (4.0 + rho) * sc.grid.cell_m) / 5.0
    terms.append(MemoryTerm("plan records", replans * points * BYTES_PER_PLAN_POINT, "duration_s",
                            f"{replans:.0f} replans of up to {points:.0f} points",
                            "reduce duration_s or raise planner.replan_period_s"))
    return tuple(sorted(terms, key=lambda t: -t.bytes))


def planner_memory_bytes(sc: Scenario) -> int:
    """Estimated bytes of the planner: its tables and its occupancy (the planner's terms of
    :func:`memory_estimate`).

    Args:
        sc: The scenario (its grid size, horizon, solver, model, speed, step and roll limit are used).

    Returns:
        The estimate in bytes (``sys.maxsize`` beyond it).
    """
    total = sum(t.bytes for t in memory_estimate(sc) if t.key in ("grid.size", "uav.speed_mps"))
    return int(total) if total < sys.maxsize else sys.maxsize


def _gib(b: float) -> str:
    """``b`` bytes in GiB for a message: ``about 9.0``, ``about 4.94e+298``, ``more than 1e+300``."""
    g = b / 1024**3
    return f"about {g:.1f}" if g < 1e5 else f"about {g:.3g}" if g < 1e300 else "more than 1e+300"


def validate(sc: Scenario) -> Scenario:
    """Check a built :class:`Scenario`: every field against its declaration, then rates, geometry and memory.

    A scenario built in code or by :func:`replace` has not been through the file parser, so every field's
    converter is applied again (types, shapes, finiteness: these problems alone are reported if any), then its
    declared bounds, then the checks across fields (the reference roll limit, integer rate ratios, the noise's
    sample time, the start, the target, the rectangles, the intruders and their maneuvers), and, when every value
    is within its bounds, the kinematic model's turn radius and the run's memory (:func:`memory_estimate`).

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
    bounded = not pr.items   # the turn-radius and memory checks divide by, and multiply, bounded values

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
    if c.rate_hz > 0 and sc.noise.sample_time_s * c.rate_hz < 1.0 - 1e-9:
        pr.add("noise.sample_time_s", f"must be at least one control period (1/{c.rate_hz:g} Hz = "
                                      f"{1.0 / c.rate_hz:g} s), got {sc.noise.sample_time_s:g} s")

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

    if not bounded:
        raise _error(str(sc.source), pr.items)

    # the kinematic model's primitives must fit the solver's padding (MAX_TURN_RADIUS_CELLS)
    if sc.planner.model is PlannerModel.KINEMATIC:
        r_min = _turn_radius_m(sc)
        if not r_min <= MAX_TURN_RADIUS_CELLS * sc.grid.cell_m:
            pr.add("uav.speed_mps",
                   f"the kinematic planner turns on R_min = V^2 / (g tan(controller.reference_max_roll_deg)) = "
                   f"{r_min:.4g} m at {sc.uav.speed_mps:g} m/s, {r_min / sc.grid.cell_m:.3g} cells of "
                   f"{sc.grid.cell_m:g} m; its motion primitives fit only up to {MAX_TURN_RADIUS_CELLS:g} cells: "
                   f"lower uav.speed_mps, raise controller.reference_max_roll_deg or grid.cell_m, or use "
                   f'planner.model = "paper"')

    terms = memory_estimate(sc)
    total = sum(t.bytes for t in terms)
    if not total <= MEMORY_LIMIT_BYTES:
        big = terms[0]
        pr.add(big.key, f"the run needs {_gib(total)} GiB of memory, more than the "
                        f"{MEMORY_LIMIT_BYTES / 1024**3:.0f} GiB limit; the largest part is {big.name}, "
                        f"{_gib(big.bytes)} GiB ({big.detail}); {big.advice}")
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
            pr.add(key, f"expected a tuple of {cls.__name__}, got {_show(v)}")
        elif isinstance(v, cls):
            return True, v
        else:
            pr.add(key, f"expected a {cls.__name__}, got {_typename(v)} {_show(v)}")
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
                pr.add(_key_text(k), _unknown(k, list(fields)))
                continue
            ok, c = _override(fields[k], v, k, pr)
            if ok:
                top[k] = c
            continue
        if sec not in sections:
            pr.add(_key_text(k), _unknown(sec, sections))
            continue
        sub = {f.name: f for f in dataclasses.fields(fields[sec].metadata["section"]) if not f.metadata["section"]}
        if key not in sub:
            pr.add(_key_text(k), _unknown(key, list(sub)))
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
