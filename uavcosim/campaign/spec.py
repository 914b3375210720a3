"""Campaign files: a Monte Carlo encounter campaign, declared once as frozen dataclasses and validated at load.

A campaign file (TOML, ``docs/campaigns.md``) has three tables::

    [campaign]            # what to run: n encounters of a base seed, on a plant, with the NMAC radius
    [encounter]           # the distributions every encounter is drawn from (uavcosim.campaign.model)
    [scenario.planner]    # scenario keys merged into every encounter: [scenario.planner], [scenario.controller],
                          # [scenario.noise], [scenario.plant] (validated as the scenario's own sections)

Each field is declared once, with the scenario module's :func:`~uavcosim.scenario.spec`, so that the file's
validation, its error messages (every problem, each naming its key path) and its documentation come from one
place. Ranges are ``[lo, hi]`` lists drawn uniformly; integer ranges are drawn with both ends included.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uavcosim.errors import CampaignError
from uavcosim.scenario import (
    MAX_FILE_BYTES,
    MAX_NAME_CHARS,
    MAX_NESTING,
    MAX_TEXT_CHARS,
    SEED_LIMIT,
    ControllerSpec,
    NoiseSpec,
    PlannerSpec,
    PlantSpec,
    _bool,
    _check_section,
    _convert_table,
    _default_name,
    _error,
    _float,
    _int,
    _Problems,
    _show,
    _text,
    _too_deep,
    _vec2,
    apply_overrides,
    section,
    spec,
)

__all__ = ["Campaign", "CampaignSection", "EncounterModel", "load_campaign", "parse_campaign", "MAX_ENCOUNTERS",
           "MAX_INTRUDERS_PER_ENCOUNTER"]

MAX_ENCOUNTERS = 1_000_000
"""Largest ``campaign.n``: a million encounters is days on a cluster; more is a typo."""

MAX_INTRUDERS_PER_ENCOUNTER = 8
"""Largest ``encounter.intruders``: every intruder is built to conflict with the UAV's straight line."""

SCENARIO_SECTIONS: dict[str, type] = {"planner": PlannerSpec, "controller": ControllerSpec, "noise": NoiseSpec,
                                      "plant": PlantSpec}
"""The scenario sections a campaign may set for every encounter (the geometry is the encounter model's)."""


def _range(default: tuple[float, float], doc: str, *, lo: float | None = None, hi: float | None = None) -> Any:
    return spec(default, convert=_vec2, lo=lo, hi=hi, doc=f"[lo, hi]: {doc}")


def _ints2(v: Any, key: str, pr: _Problems) -> tuple[int, int] | None:
    if (not isinstance(v, list) or len(v) != 2
            or not all(isinstance(e, int) and not isinstance(e, bool) for e in v)):
        pr.add(key, f"expected a list of two integers [lo, hi], got {_show(v)}")
        return None
    return (v[0], v[1])


def _probability(default: float, doc: str) -> Any:
    return spec(default, convert=_float, lo=0.0, hi=1.0, doc=doc)


def _plant_kind(v: Any, key: str, pr: _Problems) -> str | None:
    from uavcosim.plants import plant_kinds

    kinds = plant_kinds(standalone=True)
    if not isinstance(v, str) or v not in kinds:
        pr.add(key, f"expected one of {', '.join(repr(k) for k in kinds)}, got {_show(v)}")
        return None
    return v


@dataclass(frozen=True, slots=True)
class CampaignSection:
    """``[campaign]``: what to run."""

    n: int = spec(convert=_int, lo=1, hi=MAX_ENCOUNTERS, rule=f"in [1, {MAX_ENCOUNTERS:_}]".replace("_", ","),
                  doc="number of encounters (k = 0 .. n-1)")
    seed: int = spec(1, convert=_int, lo=0, hi=SEED_LIMIT, hi_open=True, rule=">= 0 and < 2**63",
                     doc="base seed: encounter k draws from numpy.random.default_rng([seed, k]) alone")
    name: str = spec("campaign", convert=_text(MAX_NAME_CHARS), doc="name; a file's default is its stem")
    description: str = spec("", convert=_text(MAX_TEXT_CHARS, lines=True), doc="what the campaign measures")
    plant: str = spec("simplified", convert=_plant_kind, doc="the registered plant every encounter is flown on")
    nmac_m: float = spec(30.0, convert=_float, lo=0.0, lo_open=True, hi=10_000.0,
                         doc="near mid-air collision: a separation below this (m; 30 m is about 100 ft)")
    avoidance_off: bool = spec(True, convert=_bool,
                               doc="also fly every encounter with the intruders ignored (the risk ratio's "
                                   "denominator)")


@dataclass(frozen=True, slots=True)
class EncounterModel:
    """``[encounter]``: the distributions of one encounter (``uavcosim.campaign.model``). Every intruder is built
    backward from its own closest point of approach (CPA) with the UAV's straight line to the target."""

    uav_speed_mps: float = spec(30.0, convert=_float, lo=5.0, hi=100.0, doc="the UAV's airspeed")
    uav_heading_deg: tuple[float, float] = _range((-180.0, 180.0), "course of the UAV's straight line",
                                                  lo=-360.0, hi=360.0)
    cell_m: float = spec(30.0, convert=_float, lo=1.0, hi=1000.0, doc="grid cell side")
    grid_size: tuple[int, int] = spec((80, 50), convert=_ints2, lo=10, hi=400, doc="cells along x and y")
    intruders: tuple[int, int] = spec((1, 1), convert=_ints2, lo=1, hi=MAX_INTRUDERS_PER_ENCOUNTER,
                                      doc="[lo, hi]: number of intruders, both ends included")
    bearing_deg: tuple[float, float] = _range((-180.0, 180.0), "the intruder's bearing from the UAV at t = 0, "
                                              "relative to its course (a filter: the geometry follows from the "
                                              "other draws; draws outside are drawn again)", lo=-180.0, hi=180.0)
    crossing_angle_deg: tuple[float, float] = _range((0.0, 180.0), "angle between the courses at the CPA "
                                                     "(0 overtaking, 180 head-on), random side", lo=0.0, hi=180.0)
    intruder_speed_mps: tuple[float, float] = _range((20.0, 35.0), "intruder speed", lo=1.0, hi=300.0)
    miss_distance_m: tuple[float, float] = _range((0.0, 30.0), "miss distance at the CPA, flown straight; below "
                                                  "planner.safety_distance_m", lo=0.0, hi=10_000.0)
    t_cpa_s: tuple[float, float] = _range((25.0, 40.0), "time of the CPA", lo=1.0, hi=3600.0)
    min_closing_speed_mps: float = spec(10.0, convert=_float, lo=0.0, hi=300.0,
                                        doc="least relative speed at the CPA (excludes slow overtaking)")
    maneuver_probability: float = _probability(1.0, "probability that an intruder changes course before its CPA")
    maneuver_lead_s: tuple[float, float] = _range((5.0, 20.0), "when: this long before the CPA", lo=0.0, hi=3600.0)
    course_change_deg: tuple[float, float] = _range((30.0, 120.0), "by how much (random sign)", lo=0.0, hi=180.0)
    turn_probability: float = _probability(0.5, "a course change is a constant-rate turn (else a velocity jump)")
    turn_rate_deg_s: tuple[float, float] = _range((3.0, 12.0), "turn rate of a turning course change",
                                                  lo=0.1, hi=30.0)
    surprise: bool = spec(True, convert=_bool, doc="a manoeuvring intruder's constant-velocity prediction just "
                                                    "before its manoeuvre shows no conflict")
    require_avoidable: bool = spec(True, convert=_bool, doc="a hard constant-bank turn started reaction_s after "
                                                             "each intruder's manoeuvre keeps the safety distance "
                                                             "from it")
    reaction_s: float = spec(1.0, convert=_float, lo=0.0, hi=60.0, doc="delay of that hard turn")
    after_cpa_s: tuple[float, float] = _range((15.0, 30.0), "the target lies this far (UAV time) past the last "
                                              "CPA", lo=0.0, hi=3600.0)
    min_start_separation_m: float = spec(200.0, convert=_float, lo=0.0, hi=100_000.0,
                                         doc="least distance of every intruder from the UAV at t = 0")
    start_margin_m: float = spec(1500.0, convert=_float, lo=0.0, hi=100_000.0,
                                 doc="an intruder may start this far outside the grid")
    edge_margin_m: float = spec(90.0, convert=_float, lo=0.0, hi=10_000.0,
                                doc="the UAV's line and each intruder's track near its CPA stay this far inside "
                                    "the grid")
    blocks_per_km: float = spec(0.0, convert=_float, lo=0.0, hi=20.0,
                                doc="static clutter density: forbidden rectangles near the line, a Poisson count "
                                    "with this mean per km of the straight line")
    block_size_m: tuple[float, float] = _range((60.0, 200.0), "side of a rectangle", lo=30.0, hi=10_000.0)
    block_offset_m: tuple[float, float] = _range((-150.0, 150.0), "centre's offset from the line",
                                                 lo=-10_000.0, hi=10_000.0)
    block_clearance_m: float = spec(120.0, convert=_float, lo=0.0, hi=10_000.0,
                                    doc="a rectangle keeps this far from the start, the target and the UAV's "
                                        "straight-line position at every CPA")
    target_moving_probability: float = _probability(0.0, "probability that the target moves (constant velocity)")
    target_speed_mps: tuple[float, float] = _range((5.0, 15.0), "a moving target's speed (random course)",
                                                   lo=0.0, hi=100.0)
    duration_factor: float = spec(1.5, convert=_float, lo=1.0, hi=10.0,
                                  doc="duration_s = factor x the straight-line time + duration_extra_s")
    duration_extra_s: float = spec(60.0, convert=_float, lo=0.0, hi=3600.0, doc="see duration_factor")
    max_draws: int = spec(2000, convert=_int, lo=1, hi=20_000, rule="in [1, 20,000]",
                          doc="draws of one encounter before the campaign is refused as inadmissible (a draw takes "
                              "about 0.5 ms: encounter 0 is drawn at load)")


def _scenario_table(v: Any, key: str, pr: _Problems) -> dict[str, Any] | None:
    """``[scenario]``: only the sections of :data:`SCENARIO_SECTIONS`, each valid as the scenario's own."""
    if not isinstance(v, dict):
        pr.add(key, f"expected a table, got {_show(v)}")
        return None
    n = len(pr.items)
    for name, table in v.items():
        cls = SCENARIO_SECTIONS.get(name)
        if cls is None:
            pr.add(f"{key}.{name}", f"not a section a campaign sets (allowed: {', '.join(SCENARIO_SECTIONS)}; the "
                                    f"geometry is drawn by [encounter])")
            continue
        obj = _convert_table(cls, table, f"{key}.{name}", pr)
        if obj is not None:   # the section's own bounds, as a scenario checks them
            bounds = _Problems()
            _check_section(obj, f"{key}.{name}", _Problems(), bounds)
            pr.items += bounds.items
    return json.loads(json.dumps(v)) if len(pr.items) == n else None


@dataclass(frozen=True, slots=True)
class Campaign:
    """A whole campaign file. Build with :func:`load_campaign` or :func:`parse_campaign`."""

    campaign: CampaignSection = section(CampaignSection, required=True, doc="what to run")
    encounter: EncounterModel = section(EncounterModel, doc="the distributions")
    scenario: dict[str, Any] = spec(None, convert=_scenario_table, doc="scenario sections merged into every "
                                                                        "encounter")
    source: str = spec("<campaign>", convert=_text(4096, printable=False), in_file=False, doc="the file read")

    def planner(self) -> PlannerSpec:
        """The planner settings every encounter flies with.

        Returns:
            The :class:`~uavcosim.scenario.PlannerSpec`: ``[scenario.planner]``, the scenario's defaults elsewhere.
        """
        return PlannerSpec(**_section_values(PlannerSpec, (self.scenario or {}).get("planner", {})))

    def controller(self) -> ControllerSpec:
        """The controller settings every encounter flies with.

        Returns:
            The :class:`~uavcosim.scenario.ControllerSpec`: ``[scenario.controller]``, the defaults elsewhere.
        """
        return ControllerSpec(**_section_values(ControllerSpec, (self.scenario or {}).get("controller", {})))

    def document(self) -> dict[str, Any]:
        """The campaign as a plain document.

        Returns:
            The TOML-ready dict of every field (``source`` left out); :func:`parse_campaign` reads it back.
        """
        out: dict[str, Any] = {"campaign": _plain(dataclasses.asdict(self.campaign)),
                               "encounter": _plain(dataclasses.asdict(self.encounter))}
        if self.scenario:
            out["scenario"] = json.loads(json.dumps(self.scenario))
        return out

    def digest(self) -> str:
        """SHA-256 of the canonical document: two campaigns with the same digest draw and fly the same
        encounter k for every k (``n``, ``name`` and ``description`` are not part of it: a campaign extended to
        more encounters resumes into the same directory).

        Returns:
            64 hexadecimal digits.
        """
        doc = self.document()
        doc["campaign"] = {k: v for k, v in doc["campaign"].items() if k not in ("n", "name", "description")}
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _plain(d: dict[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def _section_values(cls: type, raw: dict[str, Any]) -> dict[str, Any]:
    pr = _Problems()
    obj = _convert_table(cls, raw, "", pr)
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(cls)}


def _cross_checks(c: Campaign, pr: _Problems) -> None:
    """Relations between fields: ranges ordered, the NMAC distance and the miss below the safety distance, the
    avoidance left to the arms, the encounter inside the grid."""
    e = c.encounter
    for f in dataclasses.fields(EncounterModel):
        v = getattr(e, f.name)
        if f.name != "grid_size" and isinstance(v, tuple) and v[0] > v[1]:
            pr.add(f"encounter.{f.name}", f"[lo, hi] must have lo <= hi, got {list(v)}")
    r_safe = c.planner().safety_distance_m
    if c.campaign.nmac_m > r_safe:
        pr.add("campaign.nmac_m", f"must not exceed planner.safety_distance_m ({r_safe:g} m): a near mid-air "
                                  f"collision is a loss of separation, got {c.campaign.nmac_m:g}")
    if "avoid_intruders" in (c.scenario or {}).get("planner", {}):
        pr.add("scenario.planner.avoid_intruders", "is set by the campaign for each arm (true with avoidance on, "
                                                   "false off); remove it")
    if not e.miss_distance_m[1] < r_safe:
        pr.add("encounter.miss_distance_m", f"must stay below planner.safety_distance_m ({r_safe:g} m) for the "
                                            f"straight-flying UAV to lose separation, got {list(e.miss_distance_m)}")
    if e.maneuver_probability > 0.0 and e.maneuver_lead_s[0] >= e.t_cpa_s[1]:
        pr.add("encounter.maneuver_lead_s", f"a manoeuvre must come after t = 0: lo must be below t_cpa_s's hi "
                                            f"({e.t_cpa_s[1]:g} s), got {list(e.maneuver_lead_s)}")
    if e.target_moving_probability > 0.0 and e.target_speed_mps[1] >= e.uav_speed_mps:
        pr.add("encounter.target_speed_mps", f"a moving target must be slower than the UAV "
                                             f"({e.uav_speed_mps:g} m/s), got {list(e.target_speed_mps)}")
    length_m = e.uav_speed_mps * (e.t_cpa_s[0] + e.after_cpa_s[0])
    room_m = math.hypot(*e.grid_size) * e.cell_m - 2.0 * e.edge_margin_m
    if length_m > room_m:
        pr.add("encounter.grid_size", f"the shortest straight line ({length_m:.0f} m) does not fit in the grid's "
                                      f"diagonal less the edge margins ({room_m:.0f} m)")


def parse_campaign(doc: dict[str, Any], source: str = "<campaign>") -> Campaign:
    """Build and validate a :class:`Campaign` from a parsed TOML document.

    Every problem is reported at once, each naming its key path; encounter 0 is then drawn and parsed as a
    scenario, so that a campaign whose encounters no scenario would accept is refused before anything is flown.

    Args:
        doc: the document (as ``tomllib`` returns it).
        source: names the document in errors; a file's stem is the default ``campaign.name``.

    Returns:
        The campaign.

    Raises:
        CampaignError: the document is invalid (an unknown key, a value of the wrong type or out of bounds, an
            unordered range, a miss distance not below the safety distance, no admissible encounter).
    """
    source = str(source)
    if not isinstance(doc, dict):
        raise _error(source, [("", f"expected a table of keys and values, got {_show(doc)}")], CampaignError)
    deep = _too_deep(doc)
    if deep is not None:
        raise _error(source, [(deep, f"nested deeper than {MAX_NESTING} levels")], CampaignError)
    pr = _Problems()
    raw = dict(doc)
    name = _default_name(Path(source).stem) if source and not source.startswith("<") else "campaign"
    table = raw.get("campaign")
    if isinstance(table, dict) and "name" not in table:
        raw["campaign"] = {**table, "name": name}
    c = _convert_table(Campaign, raw, "", pr, defaults={"source": source})
    if c is not None:
        bounds = _Problems()
        _check_section(c, "", pr, bounds)
        pr.items += bounds.items
        if not pr.items:
            _cross_checks(c, pr)
    if pr.items or c is None:
        raise _error(source, pr.items or [("", "incomplete campaign")], CampaignError)
    from uavcosim.campaign.model import encounter_scenarios  # checks that encounter 0 is a valid scenario

    encounter_scenarios(c, 0)
    return c


def load_campaign(path: str | Path, overrides: dict[str, Any] | None = None) -> Campaign:
    """Read, parse and validate a campaign file.

    Args:
        path: the TOML file.
        overrides: dotted keys set in the document before it is validated (``{"scenario.planner.model":
            "paper"}``: the command line's ``--model``), so that the campaign is checked as it will be flown.

    Returns:
        The campaign (``source`` is ``str(path)``).

    Raises:
        CampaignError: the file cannot be read, is not UTF-8 TOML, or :func:`parse_campaign` refuses it.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise _error(str(path), [("", f"cannot read file: {e.strerror or e}")], CampaignError) from None
    if len(data) > MAX_FILE_BYTES:
        raise _error(str(path), [("", "too large for a campaign file")], CampaignError)
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise _error(str(path), [("", f"not UTF-8 text: {e.reason} at byte {e.start}")], CampaignError) from None
    except (tomllib.TOMLDecodeError, RecursionError, ValueError) as e:
        raise _error(str(path), [("", f"TOML syntax error: {e}")], CampaignError) from None
    return parse_campaign(apply_overrides(doc, overrides), source=str(path))
