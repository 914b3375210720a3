"""Scenario files: TOML (``tomllib``) into frozen, validated dataclasses.

This is the only module that reads scenario files. Every problem found is reported in one
:class:`ScenarioError` whose message names the file, the key path (``forbidden[2].max_m``) and what is
wrong; the CLI prints it as one line and exits 2. Omitted sections take the paper's values
(Tables 1 and 2 of the paper; see ``docs/scenarios.md``). Units are in the key names; angles in degrees
in the file, radians in code (the ``*_rad`` properties).
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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


class ScenarioError(ValueError):
    """A scenario is invalid. ``problems`` lists ``(key_path, message)``; ``source`` names the file."""

    def __init__(self, source: str, problems: list[tuple[str, str]]):
        self.source = source
        self.problems = list(problems)
        text = "; ".join(f"{k}: {m}" if k else m for k, m in self.problems)
        super().__init__(f"{source}: {text}")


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


@dataclass(frozen=True, slots=True)
class GridSpec:
    """Planner grid: cell (i, j) covers [i, i+1)*cell_m along x times [j, j+1)*cell_m along y."""

    cell_m: float = 30.0
    size: tuple[int, int] = (80, 40)

    @property
    def extent_m(self) -> tuple[float, float]:
        return (self.size[0] * self.cell_m, self.size[1] * self.cell_m)


@dataclass(frozen=True, slots=True)
class UavSpec:
    position_m: tuple[float, float]
    heading_deg: float = 0.0
    speed_mps: float = 30.0
    altitude_m: float = 300.0
    aircraft: str | None = None   # None: the project's default model

    @property
    def heading_rad(self) -> float:
        return math.radians(self.heading_deg)


@dataclass(frozen=True, slots=True)
class TargetSpec:
    position_m: tuple[float, float]
    velocity_mps: tuple[float, float] = (0.0, 0.0)
    capture_radius_m: float = 30.0

    @property
    def moving(self) -> bool:
        return self.velocity_mps != (0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Rect:
    """Axis-aligned forbidden rectangle (m)."""

    min_m: tuple[float, float]
    max_m: tuple[float, float]

    def contains(self, x: float, y: float) -> bool:
        return self.min_m[0] <= x <= self.max_m[0] and self.min_m[1] <= y <= self.max_m[1]


MAX_INTRUDER_TURN_RATE_DEG_S = 30.0
"""Largest |turn_rate_deg_s| of an intruder maneuver (deg/s); a small fixed wing at 30 m/s and 60 deg of bank
turns at about 33 deg/s."""


@dataclass(frozen=True, slots=True)
class Maneuver:
    """From ``at_s`` on: velocity ``velocity_mps`` (None: keep the current one), then a coordinated turn at
    constant speed at ``turn_rate_deg_s`` (deg/s, positive from +x toward +y; 0: straight) until the next one."""

    at_s: float
    velocity_mps: tuple[float, float] | None = None
    turn_rate_deg_s: float = 0.0

    @property
    def turn_rate_rps(self) -> float:
        return math.radians(self.turn_rate_deg_s)


@dataclass(frozen=True, slots=True)
class IntruderSpec:
    """An intruder flying at constant velocity, changing velocity and turn rate at its maneuver times."""

    position_m: tuple[float, float]
    velocity_mps: tuple[float, float]
    maneuvers: tuple[Maneuver, ...] = ()


@dataclass(frozen=True, slots=True)
class PlannerSpec:
    """Planner settings (paper Table 1 and Sec. 3.2 as defaults)."""

    step_s: float = 1.0
    horizon_steps: int = 120
    discount: float = 0.6
    p_forward: float = 0.9
    reward_target: float = 20.0
    reward_obstacle: float = -20.0
    reward_step: float = -1e-10
    safety_distance_m: float = 50.0
    backtracking: bool = True
    terminal_value: TerminalValue = TerminalValue.COST_TO_GO
    replan_period_s: float = 1.0
    solver: Solver = Solver.FAST
    lookahead_s: float = 60.0        # conflict prediction window (t_cpa in [0, lookahead_s])
    heading_in_state: bool = False   # state (cell, heading, t): heading continuity by construction
    model: PlannerModel = PlannerModel.KINEMATIC
    headings: int = 8                # kinematic model: number of discrete headings (8: the lattice built)
    turning_intruders: bool = True   # also predict each intruder along an arc at its estimated turn rate
    keep_side: bool = True           # keep the side an intruder is passed on unless the other is clearly better
    fallback: Fallback = Fallback.LEAST_RISK


@dataclass(frozen=True, slots=True)
class ControllerSpec:
    """Lateral controller (Sec. 4) and the limits of Eq. 6 and Table 1."""

    rate_hz: float = 50.0
    max_roll_deg: float = 30.0
    reference_max_roll_deg: float = 25.0   # the flatness reference keeps this margin below max_roll_deg
    max_aileron_deg: float = 25.0
    max_rudder_deg: float = 30.0
    roll_natural_freq_rps: float = 10.0
    yaw_natural_freq_rps: float = 4.0
    damping_ratio: float = 1.0


@dataclass(frozen=True, slots=True)
class PlantSpec:
    """Plant integration rate and the tangent-plane origin for JSBSim's latitude/longitude."""

    rate_hz: float = 200.0
    origin_lat_deg: float = 37.4
    origin_lon_deg: float = -122.1


@dataclass(frozen=True, slots=True)
class NoiseSpec:
    """Band-limited white noise on the measured roll, yaw and position (Sec. 5.1)."""

    enabled: bool = True
    roll_std_deg: float = 0.1
    yaw_std_deg: float = 0.1
    position_std_m: float = 1.0
    sample_time_s: float = 0.1   # zero-order-held samples, as Simulink's band-limited white noise


@dataclass(frozen=True, slots=True)
class Scenario:
    """A whole scenario. Build from a file with :func:`load_scenario`, or in code and :func:`validate`."""

    uav: UavSpec
    target: TargetSpec
    name: str = "scenario"
    description: str = ""
    duration_s: float = 300.0
    seed: int = 1
    grid: GridSpec = field(default_factory=GridSpec)
    forbidden: tuple[Rect, ...] = ()
    intruders: tuple[IntruderSpec, ...] = ()
    planner: PlannerSpec = field(default_factory=PlannerSpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    plant: PlantSpec = field(default_factory=PlantSpec)
    noise: NoiseSpec = field(default_factory=NoiseSpec)
    source: str = "<scenario>"


# --------------------------------------------------------------------------- parsing


class _Problems:
    def __init__(self) -> None:
        self.items: list[tuple[str, str]] = []

    def add(self, key: str, msg: str) -> None:
        self.items.append((key, msg))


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


def _enum(cls: type[enum.Enum]) -> Callable[[Any, str, _Problems], Any]:
    def conv(v: Any, key: str, pr: _Problems) -> Any:
        names = [m.value for m in cls]
        if not isinstance(v, str) or v not in names:
            pr.add(key, f"expected one of {', '.join(repr(n) for n in names)}, got {v!r}")
            return None
        return cls(v)
    return conv


_Conv = Callable[[Any, str, _Problems], Any]

_SECTION_KEYS: dict[str, dict[str, _Conv]] = {
    "grid": {"cell_m": _float, "size": _size2},
    "uav": {"position_m": _vec2, "heading_deg": _float, "speed_mps": _float, "altitude_m": _float,
            "aircraft": _str},
    "target": {"position_m": _vec2, "velocity_mps": _vec2, "capture_radius_m": _float},
    "forbidden": {"min_m": _vec2, "max_m": _vec2},
    "intruders": {"position_m": _vec2, "velocity_mps": _vec2, "maneuvers": None},  # type: ignore[dict-item]
    "maneuvers": {"at_s": _float, "velocity_mps": _vec2, "turn_rate_deg_s": _float},
    "planner": {
        "step_s": _float, "horizon_steps": _int, "discount": _float, "p_forward": _float,
        "reward_target": _float, "reward_obstacle": _float, "reward_step": _float,
        "safety_distance_m": _float, "backtracking": _bool, "terminal_value": _enum(TerminalValue),
        "replan_period_s": _float, "solver": _enum(Solver), "lookahead_s": _float,
        "heading_in_state": _bool, "model": _enum(PlannerModel), "headings": _int,
        "turning_intruders": _bool, "keep_side": _bool, "fallback": _enum(Fallback),
    },
    "controller": {k: _float for k in (
        "rate_hz", "max_roll_deg", "reference_max_roll_deg", "max_aileron_deg", "max_rudder_deg",
        "roll_natural_freq_rps", "yaw_natural_freq_rps", "damping_ratio")},
    "plant": {"rate_hz": _float, "origin_lat_deg": _float, "origin_lon_deg": _float},
    "noise": {"enabled": _bool, "roll_std_deg": _float, "yaw_std_deg": _float, "position_std_m": _float,
              "sample_time_s": _float},
}
_REQUIRED: dict[str, tuple[str, ...]] = {
    "uav": ("position_m",), "target": ("position_m",), "forbidden": ("min_m", "max_m"),
    "intruders": ("position_m", "velocity_mps"), "maneuvers": ("at_s",),
}
_TOP_KEYS: dict[str, _Conv] = {"name": _str, "description": _str, "duration_s": _float, "seed": _int}
_TOP_SECTIONS = ("grid", "uav", "target", "forbidden", "intruders", "planner", "controller", "plant",
                 "noise")


def _unknown(key: str, allowed: list[str]) -> str:
    close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
    hint = f" (did you mean {close[0]!r}?)" if close else f" (known keys: {', '.join(sorted(allowed))})"
    return f"unknown key{hint}"


def _table(raw: Any, path: str, section: str, pr: _Problems) -> dict[str, Any] | None:
    """Convert one table by its spec; returns converted values (only those that were valid)."""
    if not isinstance(raw, dict):
        pr.add(path, f"expected a table, got {_typename(raw)}")
        return None
    spec = _SECTION_KEYS[section]
    out: dict[str, Any] = {}
    for k, v in raw.items():
        kp = f"{path}.{k}"
        if k not in spec:
            pr.add(kp, _unknown(k, list(spec)))
            continue
        conv = spec[k]
        if conv is None:
            out[k] = v
            continue
        c = conv(v, kp, pr)
        if c is not None:
            out[k] = c
    for k in _REQUIRED.get(section, ()):
        if k not in raw:
            pr.add(f"{path}.{k}", "required key is missing")
    return out


def _array(raw: Any, path: str, section: str, pr: _Problems) -> list[dict[str, Any] | None]:
    if not isinstance(raw, list):
        pr.add(path, f"expected an array of tables ([[{path}]]), got {_typename(raw)}")
        return []
    return [_table(item, f"{path}[{n}]", section, pr) for n, item in enumerate(raw)]


def parse_scenario(doc: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    """Build and validate a :class:`Scenario` from a parsed TOML document."""
    pr = _Problems()
    top: dict[str, Any] = {}
    for k, v in doc.items():
        if k in _TOP_KEYS:
            c = _TOP_KEYS[k](v, k, pr)
            if c is not None:
                top[k] = c
        elif k not in _TOP_SECTIONS:
            pr.add(k, _unknown(k, list(_TOP_KEYS) + list(_TOP_SECTIONS)))
    for sec in ("uav", "target"):
        if sec not in doc:
            pr.add(sec, f"required section [{sec}] is missing")

    kwargs: dict[str, Any] = {"source": source}
    if "name" not in top:
        top["name"] = Path(source).stem if source and not source.startswith("<") else "scenario"
    kwargs.update(top)

    complete = True
    for sec, cls in (("grid", GridSpec), ("planner", PlannerSpec), ("controller", ControllerSpec),
                     ("plant", PlantSpec), ("noise", NoiseSpec), ("uav", UavSpec), ("target", TargetSpec)):
        if sec in doc:
            vals = _table(doc[sec], sec, sec, pr)
            if vals is None:
                complete = False
                continue
            try:
                kwargs[sec] = cls(**vals)
            except TypeError:  # a required key missing or invalid: already reported
                complete = False
        elif sec in ("uav", "target"):
            complete = False

    if "forbidden" in doc:
        rects = []
        for vals in _array(doc["forbidden"], "forbidden", "forbidden", pr):
            if vals is not None and {"min_m", "max_m"} <= vals.keys():
                rects.append(Rect(**vals))
            else:
                complete = False
        kwargs["forbidden"] = tuple(rects)

    if "intruders" in doc:
        intr = []
        for n, vals in enumerate(_array(doc["intruders"], "intruders", "intruders", pr)):
            if vals is None:
                complete = False
                continue
            mans = []
            if "maneuvers" in vals:
                raw_mans = vals.pop("maneuvers")
                for m_n, m in enumerate(_array(raw_mans, f"intruders[{n}].maneuvers", "maneuvers", pr)):
                    if m is None:
                        complete = False
                        continue
                    raw = raw_mans[m_n]
                    if not {"velocity_mps", "turn_rate_deg_s"} & raw.keys():
                        pr.add(f"intruders[{n}].maneuvers[{m_n}]",
                               "give velocity_mps, turn_rate_deg_s or both")
                        complete = False
                    elif "at_s" in m and {"velocity_mps", "turn_rate_deg_s"} & raw.keys() <= m.keys():
                        mans.append(Maneuver(**m))
                    else:  # a key missing or invalid: already reported
                        complete = False
            if {"position_m", "velocity_mps"} <= vals.keys():
                intr.append(IntruderSpec(maneuvers=tuple(mans), **vals))
            else:
                complete = False
        kwargs["intruders"] = tuple(intr)

    if pr.items or not complete:
        if not pr.items:  # pragma: no cover - every incomplete path records a problem
            pr.add("", "incomplete scenario")
        raise ScenarioError(source, pr.items)
    sc = Scenario(**kwargs)
    validate(sc)
    return sc


def load_scenario(path: str | Path) -> Scenario:
    """Read, parse and validate a scenario file; raises :class:`ScenarioError`."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise ScenarioError(str(path), [("", f"cannot read file: {e.strerror or e}")]) from None
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise ScenarioError(str(path), [("", f"not UTF-8 text: {e.reason} at byte {e.start}")]) from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(str(path), [("", f"TOML syntax error: {e}")]) from None
    return parse_scenario(doc, source=str(path))


# --------------------------------------------------------------------------- semantic checks


def _is_integer_ratio(a: float, b: float) -> bool:
    r = a / b
    return abs(r - round(r)) <= 1e-9 * max(1.0, abs(r)) and round(r) >= 1


BYTES_PER_STATE_PI = 700
"""Policy iteration's bytes per state of the flattened MDP: successors and probabilities per action (int64 and
float64), rewards, and the sparse matrices built from them (measured about 600 on the paper model)."""


def planner_memory_bytes(sc: Scenario) -> int:
    """Estimated bytes of the planner's tables: cells x layers (x headings when the heading is in the state),
    times the bytes per state of the solver (policy iteration flattens the MDP: :data:`BYTES_PER_STATE_PI`)."""
    nx, ny = sc.grid.size
    layers = sc.planner.horizon_steps + 1
    per_state = BYTES_PER_STATE_PI if sc.planner.solver is Solver.POLICY_ITERATION else BYTES_PER_STATE
    if sc.planner.model is PlannerModel.KINEMATIC:
        mult = sc.planner.headings
    else:
        mult = 8 if sc.planner.heading_in_state else 1
    return nx * ny * layers * mult * per_state


def _non_finite(obj: Any, path: str, pr: _Problems) -> None:
    """Every float of a built scenario (sections, rectangles, intruders and their maneuvers) must be finite:
    a scenario built in code or by :func:`replace` has not been through the file parser's checks."""
    if isinstance(obj, float):
        if not math.isfinite(obj):
            pr.add(path, f"must be finite, got {obj!r}")
    elif isinstance(obj, tuple):
        for n, v in enumerate(obj):
            _non_finite(v, f"{path}[{n}]" if dataclasses.is_dataclass(v) else path, pr)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            _non_finite(getattr(obj, f.name), f"{path}.{f.name}" if path else f.name, pr)


def validate(sc: Scenario) -> Scenario:
    """Check ranges, geometry and rates of a built :class:`Scenario`; raises :class:`ScenarioError`."""
    pr = _Problems()
    _non_finite(sc, "", pr)
    if pr.items:  # the range checks below would misreport NaN and infinity
        raise ScenarioError(sc.source, pr.items)
    if isinstance(sc.seed, bool) or not isinstance(sc.seed, int) or sc.seed < 0:
        pr.add("seed", f"must be an integer >= 0 (numpy's seed), got {sc.seed!r}")
    size = sc.grid.size
    if len(size) != 2 or any(isinstance(n, bool) or not isinstance(n, int) or n < 2 for n in size):
        pr.add("grid.size", f"grid needs at least 2 cells along each axis, got {list(size)!r}")
        raise ScenarioError(sc.source, pr.items)
    pos = [("duration_s", sc.duration_s), ("grid.cell_m", sc.grid.cell_m), ("uav.speed_mps", sc.uav.speed_mps),
           ("planner.step_s", sc.planner.step_s), ("planner.replan_period_s", sc.planner.replan_period_s),
           ("planner.lookahead_s", sc.planner.lookahead_s), ("controller.rate_hz", sc.controller.rate_hz),
           ("plant.rate_hz", sc.plant.rate_hz), ("target.capture_radius_m", sc.target.capture_radius_m),
           ("controller.max_roll_deg", sc.controller.max_roll_deg),
           ("controller.reference_max_roll_deg", sc.controller.reference_max_roll_deg),
           ("controller.max_aileron_deg", sc.controller.max_aileron_deg),
           ("controller.max_rudder_deg", sc.controller.max_rudder_deg),
           ("controller.roll_natural_freq_rps", sc.controller.roll_natural_freq_rps),
           ("controller.yaw_natural_freq_rps", sc.controller.yaw_natural_freq_rps),
           ("controller.damping_ratio", sc.controller.damping_ratio),
           ("noise.sample_time_s", sc.noise.sample_time_s)]
    for k, v in pos:
        if not v > 0:
            pr.add(k, f"must be > 0, got {v!r}")
    if sc.planner.horizon_steps < 1:
        pr.add("planner.horizon_steps", f"must be >= 1, got {sc.planner.horizon_steps}")
    if not 0 < sc.planner.p_forward <= 1:
        pr.add("planner.p_forward", f"must be in (0, 1], got {sc.planner.p_forward!r}")
    if not 0 < sc.planner.discount < 1:
        pr.add("planner.discount", f"must be in (0, 1), got {sc.planner.discount!r}")
    if sc.planner.headings != 8:
        pr.add("planner.headings", f"must be 8 (the only heading lattice built: k * 45 deg), got "
                                   f"{sc.planner.headings!r}")
    if sc.planner.safety_distance_m < 0:
        pr.add("planner.safety_distance_m", f"must be >= 0, got {sc.planner.safety_distance_m!r}")
    if sc.planner.reward_target <= 0:
        pr.add("planner.reward_target", f"must be > 0, got {sc.planner.reward_target!r}")
    if sc.planner.reward_obstacle >= 0:
        pr.add("planner.reward_obstacle", f"must be < 0, got {sc.planner.reward_obstacle!r}")
    for k in ("roll_std_deg", "yaw_std_deg", "position_std_m"):
        if getattr(sc.noise, k) < 0:
            pr.add(f"noise.{k}", f"must be >= 0, got {getattr(sc.noise, k)!r}")
    c = sc.controller
    if c.max_roll_deg >= 90:
        pr.add("controller.max_roll_deg", f"must be < 90, got {c.max_roll_deg!r}")
    if c.reference_max_roll_deg > c.max_roll_deg:
        pr.add("controller.reference_max_roll_deg",
               f"must not exceed controller.max_roll_deg ({c.max_roll_deg}), got {c.reference_max_roll_deg}")
    if sc.uav.altitude_m <= 0:
        pr.add("uav.altitude_m", f"must be > 0 (above ground), got {sc.uav.altitude_m!r}")
    if not -90.0 < sc.plant.origin_lat_deg < 90.0:
        pr.add("plant.origin_lat_deg", f"must be in (-90, 90), got {sc.plant.origin_lat_deg!r}")
    if not -180.0 <= sc.plant.origin_lon_deg <= 180.0:
        pr.add("plant.origin_lon_deg", f"must be in [-180, 180], got {sc.plant.origin_lon_deg!r}")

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
        last = -math.inf
        for m, man in enumerate(it.maneuvers):
            if man.at_s < 0 or man.at_s <= last:
                pr.add(f"intruders[{n}].maneuvers[{m}].at_s",
                       f"must be >= 0 and increasing, got {man.at_s:g}")
            last = man.at_s
            w = man.turn_rate_deg_s
            if not math.isfinite(w) or abs(w) > MAX_INTRUDER_TURN_RATE_DEG_S:
                pr.add(f"intruders[{n}].maneuvers[{m}].turn_rate_deg_s",
                       f"must be finite with magnitude <= {MAX_INTRUDER_TURN_RATE_DEG_S:g} deg/s, got {w!r}")
            if man.velocity_mps is not None and not all(math.isfinite(v) for v in man.velocity_mps):
                pr.add(f"intruders[{n}].maneuvers[{m}].velocity_mps", f"must be finite, got {man.velocity_mps!r}")

    mem = planner_memory_bytes(sc)
    if mem > MEMORY_LIMIT_BYTES:
        pr.add("grid.size", f"grid {sc.grid.size[0]}x{sc.grid.size[1]} x {sc.planner.horizon_steps + 1} layers "
                            f"needs about {mem / 1024**3:.1f} GiB of planner tables, more than the "
                            f"{MEMORY_LIMIT_BYTES / 1024**3:.0f} GiB limit; reduce grid.size or "
                            f"planner.horizon_steps")
    if pr.items:
        raise ScenarioError(sc.source, pr.items)
    return sc


def replace(sc: Scenario, **changes: Any) -> Scenario:
    """A copy of ``sc`` with fields replaced (``seed=7``, ``planner=...``), checked as the loader checks them.

    Nested sections can be changed with dotted names: ``replace(sc, **{"planner.backtracking": False})``.
    A dotted value goes through the same converter as the file's key (so ``"planner.model": "kinematic"``
    and ``PlannerModel.KINEMATIC`` are the same; an unknown key gets a did-you-mean).

    Raises:
        ScenarioError: an unknown key, a value of the wrong type, or a scenario that fails :func:`validate`.
    """
    pr = _Problems()
    top: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for k, v in changes.items():
        if "." in k:
            sec, key = k.split(".", 1)
            spec = _SECTION_KEYS.get(sec) if sec in _TOP_SECTIONS else None
            if spec is None or key not in spec or spec[key] is None:
                pr.add(k, _unknown(key, list(spec) if spec else list(_TOP_SECTIONS)))
                continue
            raw = v.value if isinstance(v, enum.Enum) else list(v) if isinstance(v, tuple) else v
            conv = spec[key](raw, k, pr)
            if conv is not None:
                nested.setdefault(sec, {})[key] = conv
        else:
            top[k] = v
    if pr.items:
        raise ScenarioError(sc.source, pr.items)
    for sec, vals in nested.items():
        base = top.get(sec, getattr(sc, sec))
        top[sec] = dataclasses.replace(base, **vals)
    return validate(dataclasses.replace(sc, **top))


def to_document(sc: Scenario) -> dict[str, Any]:
    """The TOML document (plain dict, file units) that parses back into ``sc``: ``parse_scenario(to_document(sc))``."""

    def plain(obj: Any) -> Any:
        if isinstance(obj, enum.Enum):
            return obj.value
        if isinstance(obj, tuple):
            return [plain(o) for o in obj]
        if dataclasses.is_dataclass(obj):
            return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                    if getattr(obj, f.name) is not None}
        return obj

    doc = plain(sc)
    doc.pop("source", None)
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
