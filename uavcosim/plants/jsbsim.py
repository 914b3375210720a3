"""JSBSim six-degree-of-freedom plant behind the :class:`~uavcosim.plants.base.Plant` protocol.

The PBC of Sec. 4 (Eq. 42) drives aileron and rudder of a full nonlinear JSBSim model in place of
the simplified lateral model of Sec. 2.2 (Eq. 1-6); elevator and throttle come from the
longitudinal holds (:mod:`uavcosim.control.holds`). What this module does:

- resolves the aircraft by name, ``<dir>/<name>/<name>.xml`` in the first directory of
  :func:`uavcosim.resources.aircraft_dirs` that has it (the ``aircraft_dirs`` option / ``--aircraft-dir``, then
  ``UAVCOSIM_AIRCRAFT_PATH``, then the models shipped in ``uavcosim/aircraft``), then JSBSim's own data root
  (:func:`jsbsim.get_default_root_dir`), so ``"c172x"`` flies by name; never a home directory;
- places the vehicle through a WGS-84 tangent plane at a configurable origin (:mod:`.geo`) and trims
  it with JSBSim's trim (full trim, else longitudinal trim; a failure is a
  :class:`~uavcosim.plants.base.PlantSetupError` naming the aircraft and the condition);
- maps a project :class:`~uavcosim.plants.base.Command` onto JSBSim's ``fcs/*-cmd-norm`` in ONE place
  (:func:`surface_norms`), reads and writes only through the typed catalog
  :mod:`.jsbsim_props`, and reports true SI states;
- detects divergence (NaN, ground proximity, stall alpha, overspeed, attitude upset) and raises
  :class:`~uavcosim.plants.base.PlantDiverged` with the reason;
- gives the lateral model terms of Eq. 5 at the current dynamic pressure from the aircraft's own
  data (:meth:`JSBSimPlant.model_terms`): the book constants a model in ``uavcosim/aircraft/`` declares
  (``aero/book/*``), or, for JSBSim's shipped models, derivatives identified from JSBSim's own
  aerodynamics at the trim point (:meth:`JSBSimPlant.identify_airframe`);
- routes JSBSim's console messages into Python logging (:class:`JSBSimLogBridge`) and can stream
  FlightGear native-FDM packets over UDP (``flightgear="HOST:PORT"``).

Trim tabs: after trim the roll/yaw trim of the solution is moved to JSBSim's
``fcs/roll-trim-cmd-norm`` / ``fcs/yaw-trim-cmd-norm`` (for a symmetric model they are zero), so
``Command.aileron_rad = rudder_rad = 0`` is the trimmed state and the PBC commands deviations; the
elevator is commanded in absolute terms and ``trim_command.elevator_rad`` is its trimmed value
(the feed-forward of the holds).
"""

from __future__ import annotations

import contextlib
import ipaddress
import logging
import math
import re
import tempfile
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING

import jsbsim
import numpy as np

from uavcosim.airframe import Airframe
from uavcosim.angles import wrap_pi
from uavcosim.plants.base import (
    Command,
    CommandLevel,
    InitialCondition,
    Limits,
    ModelTerms,
    PlantDiverged,
    PlantSetupError,
    PlantStateError,
    VehicleState,
)
from uavcosim.plants.geo import LocalTangentPlane
from uavcosim.plants.jsbsim_props import BOOK_PREFIX, FT_M, SLUGFT2_KGM2, P, Prop
from uavcosim.plants.lateral import lateral_model_terms
from uavcosim.plants.registry import limits_of
from uavcosim.resources import SHIPPED_AIRCRAFT_DIR, is_model_name
from uavcosim.resources import aircraft_dirs as _aircraft_search

if TYPE_CHECKING:
    from uavcosim.scenario import Scenario

DEFAULT_AIRCRAFT = "aerosonde"
"""The project's UAV (``uavcosim/aircraft/aerosonde``), Beard & McLain (2012) Appendix E."""

PROJECT_AIRCRAFT_DIR = SHIPPED_AIRCRAFT_DIR
"""The aircraft models shipped in the package: :data:`uavcosim.resources.SHIPPED_AIRCRAFT_DIR`."""

# Sign of each JSBSim fcs/*-cmd-norm per positive project command. JSBSim's convention is the
# book's (verified on JSBSim's c172x: +aileron-cmd-norm -> p > 0, right wing down; +rudder-cmd-norm
# -> r < 0, nose left; +elevator-cmd-norm -> q < 0, nose down), and the project's Command uses the
# book's signs (uavcosim.airframe), so all three are +1.  tests/test_jsbsim_signs.py checks both
# the aerosonde and c172x against the book's moment signs.
AILERON_SIGN = +1.0
ELEVATOR_SIGN = +1.0
RUDDER_SIGN = +1.0


_LOG = logging.getLogger("uavcosim.jsbsim")
_JSBSIM_LEVELS = {0: logging.DEBUG, 1: logging.DEBUG, 2: logging.INFO, 3: logging.WARNING, 4: logging.ERROR,
                  5: logging.CRITICAL, 6: logging.INFO}
_BENIGN = ("unable to open the file", "Output to this file is disabled")
_SOCKET_ERROR = "Socket error"   # JSBSim's FGfdmSocket, on every packet nothing receives


class JSBSimLogBridge(jsbsim.FGLogger):
    """Routes JSBSim's log records into Python's :mod:`logging` (logger ``uavcosim.jsbsim``).

    JSBSim prints to stdout by default; the closed loop's outputs must stay clean. One known benign
    record is demoted to DEBUG: JSBSim re-opens a model's own CSV output on every ``run_ic`` and
    reports that it cannot (c172x declares one), although output is disabled.

    A record is logged the first time its text is seen; its repeats are counted, not logged, and
    :meth:`report_repeats` (called when the plant closes) logs each repeated record once with its count.
    Streaming to FlightGear when nothing listens makes JSBSim report a socket error on every packet
    (60 a second): the log shows it once, at WARNING with a hint, and its count at the end.
    """

    MAX_TRACKED = 256
    """Distinct texts counted at most (beyond them, a new text is logged every time)."""

    def __init__(self) -> None:
        super().__init__()
        self._level = logging.INFO
        self._parts: list[str] = []
        self._seen: dict[str, list[int]] = {}   # text -> [level, times seen]
        self._captured: list[str] | None = None   # while capturing (a trim attempt), records go here

    @contextlib.contextmanager
    def capture(self):
        """Collect the records instead of logging them, for the duration of the block.

        Yields:
            The list the records' texts are appended to (a failed trim puts them into its error; a trim that
            succeeds at the second attempt logs the first attempt's at DEBUG).
        """
        previous, self._captured = self._captured, []
        try:
            yield self._captured
        finally:
            self._captured = previous

    def set_level(self, level) -> None:
        self._level = _JSBSIM_LEVELS.get(int(level), logging.INFO)
        self._parts = []

    def file_location(self, filename: str, line: int) -> None:
        self._parts.append(f"{filename}:{line}: ")

    def message(self, message: str) -> None:
        self._parts.append(message)

    def format(self, format) -> None:  # noqa: A002 (JSBSim's name)
        pass

    def flush(self) -> None:
        text = "".join(self._parts).strip()
        self._parts = []
        if not text:
            return
        if self._captured is not None:
            self._captured.append(text)
            return
        level = logging.DEBUG if any(b in text for b in _BENIGN) else self._level
        seen = self._seen.get(text)
        if seen is not None:
            seen[1] += 1
            return
        hint = ""
        if _SOCKET_ERROR in text:
            level = min(level, logging.WARNING)
            hint = " (is FlightGear running and listening? repeats are counted, not shown)"
        if len(self._seen) < self.MAX_TRACKED:
            self._seen[text] = [level, 1]
        _LOG.log(level, "%s%s", text, hint)

    def report_repeats(self) -> int:
        """Log each record that repeated since the last report once, with its count, and forget the counts.

        Returns:
            The number of distinct records that repeated.
        """
        repeated = [(text, level, n) for text, (level, n) in self._seen.items() if n > 1]
        self._seen = {}
        for text, level, n in repeated:
            _LOG.log(level, "%s (%d times in all)", text, n)
        return len(repeated)


def _install_log_bridge() -> None:
    """Make JSBSim log through :class:`JSBSimLogBridge` in this thread (idempotent)."""
    if not isinstance(jsbsim.get_logger(), JSBSimLogBridge):
        jsbsim.set_logger(JSBSimLogBridge())


def _report_log_repeats() -> None:
    """Log the counts of the JSBSim records that repeated (:meth:`JSBSimLogBridge.report_repeats`)."""
    bridge = jsbsim.get_logger()
    if isinstance(bridge, JSBSimLogBridge):
        bridge.report_repeats()


@dataclass(frozen=True, slots=True)
class SurfaceScale:
    """Deflection (rad) that a normalised command of 1 produces, per surface.

    Models in ``uavcosim/aircraft/`` declare theirs (``fcs/<surface>-max-rad``); for JSBSim's shipped
    aircraft the nominal scale is used, so a command there is a servo command normalised by 25 deg
    (aileron, elevator) or 30 deg (rudder), not the true deflection of that airframe.
    """

    aileron_rad: float
    elevator_rad: float
    rudder_rad: float


_RHO_SI = P.RHO.to_si(1.0)
_MAX_ROLL_RAD = math.radians(85.0)
_MAX_PITCH_RAD = math.radians(60.0)

NOMINAL_SCALE = SurfaceScale(math.radians(25.0), math.radians(25.0), math.radians(30.0))


def surface_norms(cmd: Command, limits: Limits, scale: SurfaceScale) -> tuple[float, float, float, float]:
    """THE mapping of a project :class:`Command` onto JSBSim's (aileron, elevator, rudder, throttle) norms.

    Aileron and rudder are first saturated at ``limits`` (Eq. 6), then divided by the surface scale
    and multiplied by the sign constants above; the elevator is saturated at its full scale and the
    throttle at 0..1.
    """
    da = min(max(cmd.aileron_rad, -limits.max_aileron_rad), limits.max_aileron_rad)
    dr = min(max(cmd.rudder_rad, -limits.max_rudder_rad), limits.max_rudder_rad)
    de = min(max(cmd.elevator_rad, -scale.elevator_rad), scale.elevator_rad)
    dt = min(max(cmd.throttle, 0.0), 1.0)
    return (
        AILERON_SIGN * da / scale.aileron_rad,
        ELEVATOR_SIGN * de / scale.elevator_rad,
        RUDDER_SIGN * dr / scale.rudder_rad,
        dt,
    )


_HOST_LABEL = re.compile(r"^[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?$")


def _is_host(host: str) -> bool:
    """``host`` is an IPv4 address or a host name (RFC 1123 labels), 253 characters at most."""
    try:
        ipaddress.IPv4Address(host)
        return True
    except ValueError:
        pass
    return 0 < len(host) <= 253 and all(_HOST_LABEL.match(label) for label in host.split("."))


def parse_flightgear(spec: str) -> tuple[str, int]:
    """Parse a FlightGear address.

    Args:
        spec: ``"HOST:PORT"``, ``"HOST"`` or ``":PORT"``.

    Returns:
        (host, port); loopback and 5550 by default.

    Raises:
        PlantSetupError: the host is not a host name or an IPv4 address, or the port is not an integer in
            1..65535 (also a ``ValueError``).
    """
    host, _, port_s = spec.strip().rpartition(":") if ":" in spec else (spec.strip(), "", "")
    host = host or "127.0.0.1"
    if not _is_host(host):   # it is written into JSBSim's output directive: a host name or an address, nothing else
        raise PlantSetupError(f"flightgear {spec!r}: {host!r} is not a host name or an IP address")
    if not port_s:
        return host, 5550
    try:
        port = int(port_s)
    except ValueError:
        raise PlantSetupError(f"flightgear {spec!r}: port {port_s!r} is not an integer") from None
    if not 0 < port < 65536:
        raise PlantSetupError(f"flightgear {spec!r}: port {port} is outside 1..65535")
    return host, port


def resolve_aircraft(name: str, search: Path | Sequence[Path] | None = None) -> Path:
    """The aircraft path JSBSim must use for ``name``: the first search directory holding the model, else
    JSBSim's own ``aircraft/``.

    Args:
        name: the model name (``<name>/<name>.xml``), no path separators.
        search: the directories searched first, in order (one directory or several); None for
            :func:`uavcosim.resources.aircraft_dirs` (``UAVCOSIM_AIRCRAFT_PATH``, then the shipped models).

    Returns:
        The directory that holds ``<name>/<name>.xml``.

    Raises:
        PlantSetupError: not a model name, or no such model in any of the directories nor in JSBSim's.
    """
    if not is_model_name(name):
        raise PlantSetupError(f"aircraft {name!r}: not a model name")
    dirs = _aircraft_search() if search is None else (Path(search),) if isinstance(search, str | Path) else tuple(
        Path(d) for d in search)
    jsbsim_dir = Path(jsbsim.get_default_root_dir()) / "aircraft"
    for base in (*dirs, jsbsim_dir):
        if (base / name / f"{name}.xml").is_file():
            return base.absolute()   # JSBSim reads a relative path from its own root directory
    raise PlantSetupError(
        f"aircraft {name!r}: no {name}/{name}.xml in {', '.join(str(d) for d in dirs)} "
        f"nor in JSBSim's {jsbsim_dir} (add a directory with --aircraft-dir or UAVCOSIM_AIRCRAFT_PATH)"
    )


class JSBSimPlant:
    """A JSBSim aircraft flown by the project's commands (the :class:`Plant` protocol).

    ``rate_hz`` is JSBSim's integration rate; :meth:`step` accepts only whole numbers of JSBSim
    steps. Divergence bounds: ``min_altitude_m`` above ground, ``max_alpha_rad``,
    ``max_speed_factor`` times the trim speed, roll beyond 85 deg or pitch beyond 60 deg.
    ``step``/``model_terms`` before :meth:`reset`, and any call after :meth:`close`, raise
    :class:`~uavcosim.errors.PlantStateError` (as on every plant). The applied deflections are not read back:
    commands are saturated at ``limits`` in :func:`surface_norms` before JSBSim sees them.

    ``engine_wall_s`` is the wall time (s) spent inside ``FGFDMExec.run()`` by :meth:`step` since the last
    :meth:`reset`: JSBSim's own share of the plant's time in a loop, which ``uavcosim bench loop`` sets beside bare
    stepping (inside a loop JSBSim's steps cost more than bare, ``docs/performance.md``).

    Args:
        aircraft: the model name (:func:`resolve_aircraft`); None for :data:`DEFAULT_AIRCRAFT`.
        rate_hz: JSBSim's integration rate (Hz), > 0.
        origin_lat_deg, origin_lon_deg: geodetic origin of the local frame (deg).
        limits: the deflection limits of Eq. 6 (rad), > 0.
        aircraft_dir: one more directory searched first for the model (before ``aircraft_dirs``), or None.
        flightgear: ``HOST:PORT`` of a FlightGear native-FDM view, or None.
        min_altitude_m, max_alpha_rad, max_speed_factor: the divergence bounds above.
        aircraft_dirs: directories searched for the model before ``UAVCOSIM_AIRCRAFT_PATH`` and the shipped models
            (:func:`uavcosim.resources.aircraft_dirs`); JSBSim's own aircraft are searched last.

    Raises:
        PlantSetupError: a non-positive rate or limit, an unknown or unloadable aircraft, a bad FlightGear
            address or one JSBSim refuses.
    """

    name = "jsbsim"
    command_level = CommandLevel.SURFACE

    @property
    def aircraft_file(self) -> Path:
        """The aircraft's JSBSim XML file that is flown (``run.json`` records its sha256)."""
        return Path(self._path) / self.aircraft / f"{self.aircraft}.xml"

    def __init__(
        self,
        aircraft: str | None = None,
        rate_hz: float = 200.0,
        origin_lat_deg: float = 37.4,
        origin_lon_deg: float = -122.1,
        limits: Limits = Limits(math.radians(25.0), math.radians(30.0)),  # noqa: B008 (frozen)
        aircraft_dir: Path | None = None,
        flightgear: str | None = None,
        *,
        min_altitude_m: float = 10.0,
        max_alpha_rad: float = math.radians(20.0),
        max_speed_factor: float = 2.0,
        aircraft_dirs: Sequence[str | Path] | None = None,
    ):
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise PlantSetupError(f"jsbsim plant: rate_hz {rate_hz}: must be a positive number")
        if not (limits.max_aileron_rad > 0.0 and limits.max_rudder_rad > 0.0):
            raise PlantSetupError(f"jsbsim plant: limits {limits}: deflection limits must be positive")
        self.aircraft = aircraft or DEFAULT_AIRCRAFT
        self.rate_hz = float(rate_hz)
        self.limits = limits
        self.min_altitude_m = min_altitude_m
        self.max_alpha_rad = max_alpha_rad
        self.max_speed_factor = max_speed_factor
        self.trim_command = Command(0.0, 0.0, 0.0, 0.0)
        self.trim_alpha_rad = math.nan
        self.trim_mode = ""
        try:
            self.geo = LocalTangentPlane(origin_lat_deg, origin_lon_deg)
        except ValueError as exc:
            raise PlantSetupError(f"jsbsim plant: {exc}") from exc
        self._fdm = None
        self._tmp: tempfile.TemporaryDirectory | None = None
        self._ic: InitialCondition | None = None
        self._dxy = (0.0, 0.0)  # IC round-off correction, set at reset
        self.engine_wall_s = 0.0

        first = [aircraft_dir] if aircraft_dir is not None else []
        self._path = resolve_aircraft(self.aircraft, _aircraft_search([*first, *(aircraft_dirs or ())]))
        self._flightgear_spec = flightgear
        # the model's own <output> files (c172x opens a CSV even with output disabled) go to a temp dir
        self._tmp = tempfile.TemporaryDirectory(prefix="uavcosim-jsbsim-")
        self._used = False  # an FGFDMExec that has been reset once is rebuilt at the next reset (see reset)
        self._load()

    def _load(self) -> None:
        """Build the FGFDMExec and load the model (the constructor, and :meth:`reset` after the first one)."""
        _install_log_bridge()
        jsbsim.FGJSBBase().debug_lvl = 0  # JSBSim's static console level: no start-up banner
        fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
        fdm.set_debug_level(0)
        fdm.set_aircraft_path(str(self._path))
        fdm.set_output_path(self._tmp.name)
        bridge = jsbsim.get_logger()
        capture = bridge.capture() if isinstance(bridge, JSBSimLogBridge) else contextlib.nullcontext([])
        with capture as said:   # a model that does not load: JSBSim's messages go into the one-line error
            try:
                ok = fdm.load_model(self.aircraft)
            except jsbsim.BaseError as exc:
                raise PlantSetupError(f"aircraft {self.aircraft!r}: JSBSim could not load it: {exc}") from exc
            if not ok:
                raise PlantSetupError(f"aircraft {self.aircraft!r}: JSBSim could not load {self._path / self.aircraft}"
                                      + (f" [JSBSim: {' / '.join(said)}]" if said else ""))
        for text in said:
            _LOG.info("loading %s: %s", self.aircraft, text)
        self._fdm = fdm
        fdm.set_dt(1.0 / self.rate_hz)
        self._pm = fdm.get_property_manager()
        self._nodes: dict[str, object] = {}
        self.scale = SurfaceScale(
            self._optional(P.AILERON_MAX, NOMINAL_SCALE.aileron_rad),
            self._optional(P.ELEVATOR_MAX, NOMINAL_SCALE.elevator_rad),
            self._optional(P.RUDDER_MAX, NOMINAL_SCALE.rudder_rad),
        )
        self.airframe: Airframe | None = self._airframe_from_model()
        self.airframe_source = "model" if self.airframe is not None else "none"
        if self._flightgear_spec is not None:
            self._setup_flightgear(self._flightgear_spec)
        else:
            fdm.disable_output()  # no files from the model's own <output> directives
        n = self._node
        self._w_cmd = (n(P.AILERON_CMD), n(P.ELEVATOR_CMD), n(P.RUDDER_CMD), n(P.THROTTLE_CMD))
        self._beta, self._rho = n(P.BETA), n(P.RHO)
        self._r = tuple(
            n(p)
            for p in (
                P.SIM_TIME, P.LAT, P.LON, P.H_SL, P.H_AGL, P.VT, P.V_NORTH, P.V_EAST, P.H_DOT,
                P.PHI, P.THETA, P.PSI, P.PHIDOT, P.THETADOT, P.PSIDOT, P.ALPHA,
            )
        )

    # -- properties -------------------------------------------------------------------------
    def _node(self, prop: Prop):
        node = self._nodes.get(prop.name)
        if node is None:
            node = self._pm.get_node(prop.name)
            if node is None:
                raise PlantSetupError(f"aircraft {self.aircraft!r}: JSBSim has no property {prop.name}")
            self._nodes[prop.name] = node
        return node

    def _optional(self, prop: Prop, default: float) -> float:
        if self._pm.hasNode(prop.name):
            return prop.to_si(self._pm.get_node(prop.name).get_double_value())
        return default

    def _get(self, prop: Prop) -> float:
        """Read ``prop`` in SI."""
        return prop.to_si(self._node(prop).get_double_value())

    def _misuse(self, what: str) -> PlantStateError:
        """The :class:`PlantStateError` for ``what`` called before reset or after close."""
        when = "after close() (the plant is closed)" if self._fdm is None else "before reset()"
        return PlantStateError(f"jsbsim plant ({self.aircraft!r}): {what} {when}")

    def read(self, prop: Prop) -> float:
        """The current value of a catalog property in SI (diagnostics and tests).

        Args:
            prop: a property of :mod:`.jsbsim_props`.

        Returns:
            Its value in SI units.

        Raises:
            PlantStateError: the plant is closed.
        """
        if self._fdm is None:
            raise self._misuse("read()")
        return self._get(prop)

    def _set(self, prop: Prop, value_si: float) -> None:
        """Write ``prop`` given in SI."""
        self._node(prop).set_double_value(prop.from_si(value_si))

    def _airframe_from_model(self) -> Airframe | None:
        """The model's own Airframe data if it declares every ``aero/book/*`` constant, else None.

        Mass, inertia and geometry come from JSBSim (its inertia matrix is the book's
        [[Jx, 0, -Jxz], [0, Jy, 0], [-Jxz, 0, Jz]]); the derivatives from the declared properties.
        """
        names = [f.name for f in fields(Airframe)]
        aero = [nm for nm in names if nm.startswith("c_")]
        book = {}
        for nm in aero + ["rho_kgpm3"]:
            key = BOOK_PREFIX + ("rho-kgpm3" if nm == "rho_kgpm3" else _book_name(nm))
            if not self._pm.hasNode(key):
                return None
            book[nm] = self._pm.get_node(key).get_double_value()
        self._fdm.run_ic()  # evaluates the mass balance so that get_J is filled
        return self._airframe_with(self._get(P.WING_AREA), self._get(P.SPAN), self._get(P.CHORD), **book)

    def _setup_flightgear(self, spec: str) -> None:
        host, port = parse_flightgear(spec)
        out = Path(self._tmp.name) / "flightgear.xml"
        out.write_text(
            '<?xml version="1.0"?>\n'
            f'<output name="{host}" type="FLIGHTGEAR" port="{port}" protocol="UDP" rate="60"/>\n'
        )
        if not self._fdm.set_output_directive(str(out)):
            raise PlantSetupError(f"flightgear {spec!r}: JSBSim refused the output directive")
        self.flightgear = (host, port)

    # -- protocol ---------------------------------------------------------------------------
    def _apply_ic(self, ic: InitialCondition) -> None:
        lat, lon = self.geo.to_geodetic(ic.x_m, ic.y_m)
        self._set(P.IC_TERRAIN, 0.0)
        self._set(P.IC_LAT, lat)
        self._set(P.IC_LON, lon)
        self._set(P.IC_H_SL, ic.altitude_m)
        self._set(P.IC_VT, ic.speed_mps)
        self._set(P.IC_PSI, ic.heading_rad)
        for p in (P.IC_PHI, P.IC_GAMMA, P.IC_BETA, P.IC_P, P.IC_Q, P.IC_R):
            self._set(p, 0.0)
        for p in (P.AILERON_CMD, P.RUDDER_CMD, P.ROLL_TRIM, P.YAW_TRIM, P.ELEVATOR_CMD, P.PITCH_TRIM):
            self._set(p, 0.0)
        self._set(P.THROTTLE_CMD, 0.5)
        self._fdm.run_ic()
        self._set(P.SET_RUNNING, -1.0)

    def reset(self, ic: InitialCondition) -> VehicleState:
        """Place the vehicle at ``ic`` in level flight, trim it, and return the state at t = 0.

        JSBSim's full trim (mode 1) is tried first, then the longitudinal trim (mode 0): a
        symmetric model without propeller torque (the aerosonde) needs only the latter, and JSBSim's
        full trim does not converge for its very small inertias away from the equator. Every reset after the
        first rebuilds JSBSim's FGFDMExec (a few ms; a shipped model is identified again), so that a reset flies
        exactly as the first reset of a new plant.

        Args:
            ic: position (m), heading (rad, any value: the state reports it wrapped), speed (m/s), altitude (m).

        Returns:
            The state at t = 0.

        Raises:
            PlantSetupError: the aircraft cannot be trimmed at ``ic`` (the plant then stays un-reset).
            PlantStateError: the plant is closed.
        """
        if self._fdm is None:
            raise self._misuse("reset()")
        self._ic = None  # a failed reset leaves the plant un-reset, not in the half-placed state
        if self._used:
            # JSBSim's initial-condition object keeps the last run's velocities (and a round-off wind); trimming
            # from them lands ~1e-15 away from a fresh model's trim. A rebuilt FGFDMExec (a few ms) makes every
            # reset fly exactly as the first reset of a new plant (check_plant's determinism rule).
            self._load()
        self._used = True
        if not (ic.speed_mps > 0.0 and ic.altitude_m > self.min_altitude_m):
            raise PlantSetupError(
                f"aircraft {self.aircraft!r}: cannot trim at speed {ic.speed_mps} m/s, altitude "
                f"{ic.altitude_m} m (need speed > 0 and altitude > {self.min_altitude_m} m)"
            )
        self._trim(ic)
        if self.airframe_source != "model":
            # no book data in the model: identify the derivatives at this trim point, then trim again
            self.airframe = self.identify_airframe(ic)
            self.airframe_source = "identified"
            self._trim(ic)
        # move the trim solution: roll/yaw into the trim tabs, elevator into the absolute command
        a = self._get(P.AILERON_CMD) + self._get(P.ROLL_TRIM)
        r = self._get(P.RUDDER_CMD) + self._get(P.YAW_TRIM)
        e = self._get(P.ELEVATOR_CMD) + self._get(P.PITCH_TRIM)
        self._set(P.ROLL_TRIM, a)
        self._set(P.AILERON_CMD, 0.0)
        self._set(P.YAW_TRIM, r)
        self._set(P.RUDDER_CMD, 0.0)
        self._set(P.PITCH_TRIM, 0.0)
        self._set(P.ELEVATOR_CMD, e)
        self.trim_tabs_norm = (a, r)
        self.trim_alpha_rad = self._get(P.ALPHA)
        self.trim_command = Command(
            aileron_rad=0.0,
            rudder_rad=0.0,
            elevator_rad=ELEVATOR_SIGN * e * self.scale.elevator_rad,
            throttle=self._get(P.THROTTLE_CMD),
        )
        self._ic = ic
        self._t0 = self._r[0].get_double_value()
        # JSBSim keeps the position as float64 latitude/longitude: reading the IC back gives it with
        # ~1e-9 m of round-off, which moves a start on a grid-cell boundary (case 3: y = 750 m = 25
        # cells) into the neighbouring cell. Remove that constant offset so t = 0 is the IC exactly.
        self._dxy = (0.0, 0.0)
        x0, y0 = self.geo.to_local(self._r[1].get_double_value(), self._r[2].get_double_value())
        self._dxy = (ic.x_m - x0, ic.y_m - y0)
        self._max_speed_mps = self.max_speed_factor * ic.speed_mps
        self.engine_wall_s = 0.0
        return self._read_state()

    def _trim(self, ic: InitialCondition) -> None:
        errors = []
        bridge = jsbsim.get_logger()
        for mode, label in ((1, "full"), (0, "longitudinal")):
            self._apply_ic(ic)
            capture = bridge.capture() if isinstance(bridge, JSBSimLogBridge) else contextlib.nullcontext([])
            with capture as said:   # JSBSim's own trim messages go into the error, not onto the console
                try:
                    self._fdm.do_trim(mode)
                except jsbsim.BaseError as exc:
                    errors.append(f"{label}: {exc}" + (f" [JSBSim: {' / '.join(said)}]" if said else ""))
                    continue
            for text in said:
                _LOG.debug("trim (%s): %s", label, text)
            if self._trimmed_state_ok():
                self.trim_mode = label
                return
            errors.append(f"{label}: trimmed state not finite / not level")
        raise PlantSetupError(
            f"aircraft {self.aircraft!r}: JSBSim trim failed for level flight at "
            f"{ic.speed_mps:.1f} m/s, altitude {ic.altitude_m:.0f} m ({'; '.join(errors)})"
        )

    def identify_airframe(self, ic: InitialCondition) -> Airframe:
        """Identify an :class:`Airframe` from JSBSim's own aerodynamics at the current trim point.

        Call right after a successful trim at ``ic``. Each derivative is a central difference of
        JSBSim's aerodynamic forces/moments about the CG for a perturbation of one variable (alpha,
        beta, p, q, r, or one control command in project radians), every other variable at trim;
        each evaluation is JSBSim's ``run_ic`` repeated until the surface actuators (lags, rate
        limits) have settled. Control derivatives are per project command radian (they include the
        model's FCS gain), as the PBC's M needs them. Longitudinal values complete the dataclass:
        c_l_0/c_m_0 from the trim point, c_d_p = c_d at trim. See docs/jsbsim-plant.md.

        Args:
            ic: the condition the plant was just trimmed at.

        Returns:
            The identified :class:`Airframe`.

        Raises:
            PlantStateError: the plant is closed.
        """
        if self._fdm is None:
            raise self._misuse("identify_airframe()")
        fdm = self._fdm
        lat, lon = self.geo.to_geodetic(ic.x_m, ic.y_m)
        alpha_t = self._get(P.ALPHA)
        base = {p: self._node(p).get_double_value() for p in (P.AILERON_CMD, P.ELEVATOR_CMD, P.RUDDER_CMD)}
        de_t = (base[P.ELEVATOR_CMD] + self._get(P.PITCH_TRIM)) * self.scale.elevator_rad * ELEVATOR_SIGN
        out = [
            self._node(q)
            for q in (P.FX_AERO, P.FY_AERO, P.FZ_AERO, P.ROLL_MOMENT_AERO, P.PITCH_MOMENT_AERO, P.YAW_MOMENT_AERO)
        ]

        def evaluate(alpha=alpha_t, beta=0.0, p=0.0, q=0.0, r=0.0, da=0.0, de=0.0, dr=0.0):
            self._set(P.IC_LAT, lat)
            self._set(P.IC_LON, lon)
            self._set(P.IC_H_SL, ic.altitude_m)
            self._set(P.IC_VT, ic.speed_mps)
            self._set(P.IC_PSI, ic.heading_rad)
            self._set(P.IC_PHI, 0.0)
            self._set(P.IC_GAMMA, 0.0)
            self._set(P.IC_ALPHA, alpha)
            self._set(P.IC_BETA, beta)
            self._set(P.IC_P, p)
            self._set(P.IC_Q, q)
            self._set(P.IC_R, r)
            sc = self.scale
            self._node(P.AILERON_CMD).set_double_value(base[P.AILERON_CMD] + AILERON_SIGN * da / sc.aileron_rad)
            self._node(P.ELEVATOR_CMD).set_double_value(base[P.ELEVATOR_CMD] + ELEVATOR_SIGN * de / sc.elevator_rad)
            self._node(P.RUDDER_CMD).set_double_value(base[P.RUDDER_CMD] + RUDDER_SIGN * dr / sc.rudder_rad)
            prev: list[float] = []
            for _ in range(200):  # run_ic until lags/rate limits of the actuators have settled
                fdm.run_ic()
                vals = [node.get_double_value() for node in out]
                tol = 1e-9 * (1.0 + max(map(abs, vals)))
                if prev and max(abs(a - b) for a, b in zip(vals, prev, strict=True)) <= tol:
                    break
                prev = vals
            fx, fy, fz = (P.FX_AERO.to_si(v) for v in vals[:3])
            l_, m_, n_ = (P.ROLL_MOMENT_AERO.to_si(v) for v in vals[3:])
            ca, sa = math.cos(alpha), math.sin(alpha)
            return (-(fx * ca + fz * sa), fy, -(-fx * sa + fz * ca), l_, m_, n_)   # drag, side, lift, L, M, N

        rho = self._get(P.RHO)
        v = ic.speed_mps
        s, b, c = (self._get(pp) for pp in (P.WING_AREA, P.SPAN, P.CHORD))
        qs = 0.5 * rho * v * v * s
        k_b, k_c = b / (2.0 * v), c / (2.0 * v)

        def d(index: int, scale: float, **pert: float) -> float:
            ((name, h),) = pert.items()
            plus = evaluate(**{name: h})[index]
            minus = evaluate(**{name: -h})[index]
            return (plus - minus) / (2.0 * h * scale)

        D, Y, L, RL, PM, YM = range(6)  # noqa: N806 (indices of evaluate's result)
        da, dr, dee = 0.5 * self.scale.aileron_rad, 0.5 * self.scale.rudder_rad, 0.2 * self.scale.elevator_rad
        trim = evaluate()
        # longitudinal (alpha perturbation about the trim alpha)
        def d_alpha(index: int, scale: float) -> float:
            h = 0.01
            return (evaluate(alpha=alpha_t + h)[index] - evaluate(alpha=alpha_t - h)[index]) / (2.0 * h * scale)

        c_l_alpha = d_alpha(L, qs)
        c_d_alpha = d_alpha(D, qs)
        c_m_alpha = d_alpha(PM, qs * c)
        c_l_de = d(L, qs, de=dee)
        c_m_de = d(PM, qs * c, de=dee)
        c_l_t, c_d_t, c_m_t = trim[L] / qs, trim[D] / qs, trim[PM] / (qs * c)
        fields_ = dict(
            c_l_0=c_l_t - c_l_alpha * alpha_t - c_l_de * de_t,
            c_l_alpha=c_l_alpha,
            c_l_delta_e=c_l_de,
            c_d_0=c_d_t - c_d_alpha * alpha_t,
            c_d_alpha=c_d_alpha,
            c_d_p=c_d_t,
            c_m_0=c_m_t - c_m_alpha * alpha_t - c_m_de * de_t,
            c_m_alpha=c_m_alpha,
            c_m_q=d(PM, qs * c * k_c, q=0.05),
            c_m_delta_e=c_m_de,
            c_y_beta=d(Y, qs, beta=0.02),
            c_y_delta_r=d(Y, qs, dr=dr),
            c_ell_beta=d(RL, qs * b, beta=0.02),
            c_ell_p=d(RL, qs * b * k_b, p=0.05),
            c_ell_r=d(RL, qs * b * k_b, r=0.05),
            c_ell_delta_a=d(RL, qs * b, da=da),
            c_ell_delta_r=d(RL, qs * b, dr=dr),
            c_n_beta=d(YM, qs * b, beta=0.02),
            c_n_p=d(YM, qs * b * k_b, p=0.05),
            c_n_r=d(YM, qs * b * k_b, r=0.05),
            c_n_delta_a=d(YM, qs * b, da=da),
            c_n_delta_r=d(YM, qs * b, dr=dr),
        )
        for p_ in (P.AILERON_CMD, P.ELEVATOR_CMD, P.RUDDER_CMD):
            self._node(p_).set_double_value(base[p_])
        return self._airframe_with(s, b, c, rho_kgpm3=rho, **fields_)

    def _airframe_with(self, wing_area_m2: float, span_m: float, chord_m: float, **aero: float) -> Airframe:
        """An :class:`Airframe` of the loaded model's mass and inertia (book axes: Jxz = -JSBSim's ixz entry)
        with the given geometry and aerodynamic data."""
        j = self._inertia_si()
        return Airframe(name=self.aircraft, mass_kg=self._get(P.MASS), jx=float(j[0, 0]), jy=float(j[1, 1]),
                        jz=float(j[2, 2]), jxz=float(-j[0, 2]), wing_area_m2=wing_area_m2, span_m=span_m,
                        chord_m=chord_m, **aero)

    def _inertia_si(self) -> np.ndarray:
        with warnings.catch_warnings():  # JSBSim returns a numpy.matrix
            warnings.simplefilter("ignore", PendingDeprecationWarning)
            return np.asarray(self._fdm.get_mass_balance().get_J()) * SLUGFT2_KGM2

    def _trimmed_state_ok(self) -> bool:
        vals = [node.get_double_value() for node in self._r]
        return all(math.isfinite(v) for v in vals) and abs(self._get(P.PHI)) < math.radians(5.0)

    def step(self, cmd: Command, dt_s: float) -> VehicleState:
        """Hold ``cmd`` for ``dt_s`` and return the new state.

        Args:
            cmd: the surface commands (rad; aileron and rudder saturated at ``limits``, elevator at its full
                scale) and throttle (0..1).
            dt_s: the control period (s), a whole number of JSBSim steps of ``1 / rate_hz``.

        Returns:
            The state at ``t + dt_s``.

        Raises:
            PlantDiverged: the vehicle left the envelope (NaN, ground, stall, overspeed, attitude upset).
            PlantSetupError: ``dt_s`` is not a whole number of JSBSim steps (also a ``ValueError``).
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._ic is None:
            raise self._misuse("step()")
        steps_f = dt_s * self.rate_hz
        steps = round(steps_f)
        if steps < 1 or abs(steps_f - steps) > 1e-6 * max(1.0, steps_f):
            raise PlantSetupError(
                f"jsbsim plant: dt_s {dt_s} s is not a whole number of JSBSim steps of {1.0 / self.rate_hz:g} s "
                f"(rate {self.rate_hz:g} Hz)"
            )
        a, e, r, t = surface_norms(cmd, self.limits, self.scale)
        wa, we, wr, wt = self._w_cmd
        wa.set_double_value(a)
        we.set_double_value(e)
        wr.set_double_value(r)
        wt.set_double_value(t)
        run = self._fdm.run
        t0 = time.perf_counter()
        for _ in range(steps):
            run()
        self.engine_wall_s += time.perf_counter() - t0
        return self._read_state(check=True)

    def _read_state(self, check: bool = False) -> VehicleState:
        (t, lat, lon, h, agl, vt, vn, ve, hdot, phi, theta, psi, phidot, thetadot, psidot, alpha) = [
            node.get_double_value() for node in self._r
        ]
        x, y = self.geo.to_local(lat, lon)
        x += self._dxy[0]
        y += self._dxy[1]
        # the project's convention (VehicleState): yaw and course wrapped to (-pi, pi]; JSBSim's psi is in
        # [0, 2 pi), so the common case is exact (no rounding of a value already in range)
        yaw = psi if -math.pi < psi <= math.pi else wrap_pi(psi)
        course = math.atan2(ve, vn)
        if course == -math.pi:  # atan2(-0.0, vn < 0)
            course = math.pi
        state = VehicleState(
            t_s=t - self._t0,
            x_m=x,
            y_m=y,
            altitude_m=h * FT_M,
            speed_mps=vt * FT_M,
            course_rad=course,
            roll_rad=phi,
            roll_rate_rps=phidot,
            yaw_rad=yaw,
            yaw_rate_rps=psidot,
            pitch_rad=theta,
            pitch_rate_rps=thetadot,
            climb_rate_mps=hdot * FT_M,
        )
        if check:
            agl_m = agl * FT_M
            # cheap envelope test first; the reason is worked out only when something is off
            if not (
                math.isfinite(x + y + h + vt + phi + theta + psi + alpha + agl)
                and agl_m >= self.min_altitude_m
                and alpha <= self.max_alpha_rad
                and state.speed_mps <= self._max_speed_mps
                and abs(phi) <= _MAX_ROLL_RAD
                and abs(theta) <= _MAX_PITCH_RAD
            ):
                raise PlantDiverged(self._divergence(state, agl_m, alpha))
        return state

    def _divergence(self, s: VehicleState, agl_m: float, alpha: float) -> str:
        vals = (s.x_m, s.y_m, s.altitude_m, s.speed_mps, s.roll_rad, s.yaw_rad, s.pitch_rad, agl_m, alpha)
        if not all(math.isfinite(v) for v in vals):
            return f"NaN/inf in the JSBSim state at t = {s.t_s:.2f} s"
        if agl_m < self.min_altitude_m:
            return (
                f"ground: {agl_m:.1f} m above ground (< {self.min_altitude_m:g} m floor) "
                f"at t = {s.t_s:.2f} s"
            )
        if alpha > self.max_alpha_rad:
            return (
                f"stall: alpha {math.degrees(alpha):.1f} deg > {math.degrees(self.max_alpha_rad):.1f} deg "
                f"at t = {s.t_s:.2f} s"
            )
        if s.speed_mps > self._max_speed_mps:
            return f"overspeed: {s.speed_mps:.1f} m/s > {self._max_speed_mps:.1f} m/s at t = {s.t_s:.2f} s"
        if abs(s.roll_rad) > _MAX_ROLL_RAD or abs(s.pitch_rad) > _MAX_PITCH_RAD:
            return (
                f"attitude upset: roll {math.degrees(s.roll_rad):.0f} deg, pitch "
                f"{math.degrees(s.pitch_rad):.0f} deg at t = {s.t_s:.2f} s"
            )
        return f"left the envelope at t = {s.t_s:.2f} s"

    def model_terms(self, state: VehicleState) -> ModelTerms:
        """I, dF/dUpsilon_dot and M of Eq. 5 for the controller, at the current q-bar and zero sideslip.

        Zero sideslip is Appendix A's own assumption (beta = 0) and the simplified plant's choice too: if the
        controller also cancelled the weathercock moment C_n_beta*beta, a weaker real weathercock would leave
        the nose unheld (docs/pbc.md). :meth:`exact_model_terms` includes JSBSim's measured sideslip.

        Args:
            state: the state the terms are evaluated at (roll, rates, speed); q-bar is JSBSim's current one.

        Returns:
            :class:`ModelTerms`.

        Raises:
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._ic is None:
            raise self._misuse("model_terms()")
        return self._terms(state, 0.0)

    def exact_model_terms(self, state: VehicleState) -> ModelTerms:
        """Eq. 5 terms with the sideslip JSBSim has now (what JSBSim's own accelerations follow).

        Args:
            state: the state the terms are evaluated at.

        Returns:
            :class:`ModelTerms`.

        Raises:
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._ic is None:
            raise self._misuse("exact_model_terms()")
        return self._terms(state, self._beta.get_double_value())

    def _terms(self, state: VehicleState, sideslip_rad: float) -> ModelTerms:
        """The airframe is the model's own (``aero/book/*``) or, for JSBSim's shipped models, identified at
        :meth:`reset` (:meth:`identify_airframe`), which the callers have checked. See docs/jsbsim-plant.md."""
        if self.airframe is None:  # not reachable after a successful reset
            raise self._misuse("model_terms()")
        return lateral_model_terms(self.airframe, state.roll_rad, state.roll_rate_rps, state.yaw_rate_rps,
                                   sideslip_rad, state.speed_mps, self._rho.get_double_value() * _RHO_SI)

    def bare_steps(self, n: int) -> None:
        """Advance JSBSim ``n`` steps holding the current commands (benchmark of bare stepping).

        Args:
            n: the number of JSBSim steps.

        Raises:
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._ic is None:
            raise self._misuse("bare_steps()")
        run = self._fdm.run
        for _ in range(n):
            run()

    def close(self) -> None:
        """Release the FGFDMExec (JSBSim holds static state); safe to call more than once. Every later call
        except ``close`` raises :class:`PlantStateError`."""
        self._w_cmd = ()
        self._r = ()
        self._beta = self._rho = None
        self._nodes = {}
        self._pm = None
        self._fdm = None
        self._ic = None
        _report_log_repeats()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> JSBSimPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001, S110 (interpreter shutdown)
            pass


def _book_name(field_name: str) -> str:
    """Airframe field -> property suffix: ``c_l_alpha`` -> ``C_L_alpha``, ``c_ell_p`` -> ``C_ell_p``."""
    head, _, rest = field_name[2:].partition("_")
    head = head.upper() if head in ("l", "d", "y") else head
    return f"C_{head}_{rest}"


def from_scenario(sc: Scenario, flightgear: str | None = None,
                  aircraft_dirs: Sequence[str | Path] | None = None) -> JSBSimPlant:
    """The registry's factory (:func:`uavcosim.plants.make_plant`): the scenario's aircraft at
    ``sc.plant.rate_hz``, its geodetic origin and its deflection limits.

    Args:
        sc: the scenario.
        flightgear: ``HOST:PORT`` of a FlightGear view fed by JSBSim's native output, or None.
        aircraft_dirs: directories searched first for the scenario's aircraft (``--aircraft-dir``), before
            ``UAVCOSIM_AIRCRAFT_PATH``, the shipped models and JSBSim's own; None for none.

    Returns:
        The plant, not yet reset.

    Raises:
        PlantSetupError: the aircraft cannot be loaded.
    """
    return JSBSimPlant(aircraft=sc.uav.aircraft, rate_hz=sc.plant.rate_hz, origin_lat_deg=sc.plant.origin_lat_deg,
                       origin_lon_deg=sc.plant.origin_lon_deg, limits=limits_of(sc), flightgear=flightgear,
                       aircraft_dirs=aircraft_dirs)
