"""JSBSim six-degree-of-freedom plant behind the :class:`~uavcosim.plants.base.Plant` protocol.

The PBC of Sec. 4 (Eq. 42) drives aileron and rudder of a full nonlinear JSBSim model in place of
the simplified lateral model of Sec. 2.2 (Eq. 1-6); elevator and throttle come from the
longitudinal holds (:mod:`uavcosim.control.holds`). What this module does:

- resolves the aircraft by name: the project's ``aircraft/<name>/<name>.xml`` first (the package's
  parent directory, overridable by ``aircraft_dir``), then JSBSim's own data root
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
  data (:meth:`JSBSimPlant.model_terms`).

Trim tabs: after trim the roll/yaw trim of the solution is moved to JSBSim's
``fcs/roll-trim-cmd-norm`` / ``fcs/yaw-trim-cmd-norm`` (for a symmetric model they are zero), so
``Command.aileron_rad = rudder_rad = 0`` is the trimmed state and the PBC commands deviations; the
elevator is commanded in absolute terms and ``trim_command.elevator_rad`` is its trimmed value
(the feed-forward of the holds).
"""

from __future__ import annotations

import math
import tempfile
import warnings
from dataclasses import dataclass, fields
from pathlib import Path

import jsbsim
import numpy as np

import uavcosim
from uavcosim.airframe import Airframe
from uavcosim.plants.base import (
    Command,
    InitialCondition,
    Limits,
    ModelTerms,
    PlantDiverged,
    PlantSetupError,
    VehicleState,
)
from uavcosim.plants.geo import LocalTangentPlane
from uavcosim.plants.jsbsim_props import BOOK_PREFIX, FT_M, SLUGFT2_KGM2, P, Prop

DEFAULT_AIRCRAFT = "aerosonde"
"""The project's UAV (``aircraft/aerosonde``), Beard & McLain (2012) Appendix E."""

PROJECT_AIRCRAFT_DIR = Path(uavcosim.__file__).resolve().parents[1] / "aircraft"
"""``aircraft/`` of this repository, found from the package location."""

# Sign of each JSBSim fcs/*-cmd-norm per positive project command. JSBSim's convention is the
# book's (verified on JSBSim's c172x: +aileron-cmd-norm -> p > 0, right wing down; +rudder-cmd-norm
# -> r < 0, nose left; +elevator-cmd-norm -> q < 0, nose down), and the project's Command uses the
# book's signs (uavcosim.airframe), so all three are +1.  tests/test_jsbsim_signs.py checks both
# the aerosonde and c172x against the book's moment signs.
AILERON_SIGN = +1.0
ELEVATOR_SIGN = +1.0
RUDDER_SIGN = +1.0


@dataclass(frozen=True, slots=True)
class SurfaceScale:
    """Deflection (rad) that a normalised command of 1 produces, per surface.

    Models in ``aircraft/`` declare theirs (``fcs/<surface>-max-rad``); for JSBSim's shipped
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


def parse_flightgear(spec: str) -> tuple[str, int]:
    """``"HOST:PORT"``, ``"HOST"`` or ``":PORT"`` -> (host, port); loopback and 5550 by default."""
    host, _, port_s = spec.strip().rpartition(":") if ":" in spec else (spec.strip(), "", "")
    host = host or "127.0.0.1"
    if not port_s:
        return host, 5550
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"flightgear {spec!r}: port {port_s!r} is not an integer") from None
    if not 0 < port < 65536:
        raise ValueError(f"flightgear {spec!r}: port {port} is outside 1..65535")
    return host, port


def resolve_aircraft(name: str, aircraft_dir: Path) -> Path:
    """The aircraft path JSBSim must use for ``name``: ``aircraft_dir`` or JSBSim's own aircraft/."""
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise PlantSetupError(f"aircraft {name!r}: not a model name")
    for base in (aircraft_dir, Path(jsbsim.get_default_root_dir()) / "aircraft"):
        if (base / name / f"{name}.xml").is_file():
            return base
    raise PlantSetupError(
        f"aircraft {name!r}: no {name}/{name}.xml in the project's {aircraft_dir} "
        f"nor in JSBSim's {Path(jsbsim.get_default_root_dir()) / 'aircraft'}"
    )


class JSBSimPlant:
    """A JSBSim aircraft flown by the project's commands (the :class:`Plant` protocol).

    ``rate_hz`` is JSBSim's integration rate; :meth:`step` accepts only whole numbers of JSBSim
    steps. Divergence bounds: ``min_altitude_m`` above ground, ``max_alpha_rad``,
    ``max_speed_factor`` times the trim speed, roll beyond 85 deg or pitch beyond 60 deg.
    """

    name = "jsbsim"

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
    ):
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz {rate_hz}: must be a positive number")
        if limits.max_aileron_rad <= 0.0 or limits.max_rudder_rad <= 0.0:
            raise ValueError(f"limits {limits}: deflection limits must be positive")
        self.aircraft = aircraft or DEFAULT_AIRCRAFT
        self.rate_hz = float(rate_hz)
        self.limits = limits
        self.min_altitude_m = min_altitude_m
        self.max_alpha_rad = max_alpha_rad
        self.max_speed_factor = max_speed_factor
        self.trim_command = Command(0.0, 0.0, 0.0, 0.0)
        self.trim_alpha_rad = math.nan
        self.trim_mode = ""
        self.geo = LocalTangentPlane(origin_lat_deg, origin_lon_deg)
        self._fdm = None
        self._tmp: tempfile.TemporaryDirectory | None = None
        self._ic: InitialCondition | None = None

        adir = Path(aircraft_dir) if aircraft_dir is not None else PROJECT_AIRCRAFT_DIR
        path = resolve_aircraft(self.aircraft, adir)
        jsbsim.FGJSBBase().debug_lvl = 0  # JSBSim's static console level: no start-up banner
        fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
        fdm.set_debug_level(0)
        fdm.set_aircraft_path(str(path))
        # the model's own <output> files (c172x opens a CSV even with output disabled) go to a temp dir
        self._tmp = tempfile.TemporaryDirectory(prefix="uavcosim-jsbsim-")
        fdm.set_output_path(self._tmp.name)
        try:
            ok = fdm.load_model(self.aircraft)
        except jsbsim.BaseError as exc:
            raise PlantSetupError(f"aircraft {self.aircraft!r}: JSBSim could not load it: {exc}") from exc
        if not ok:
            raise PlantSetupError(f"aircraft {self.aircraft!r}: JSBSim could not load {path / self.aircraft}")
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
        if flightgear is not None:
            self._setup_flightgear(flightgear)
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

    def read(self, prop: Prop) -> float:
        """The current value of a catalog property in SI (diagnostics and tests)."""
        if self._fdm is None:
            raise PlantSetupError(f"aircraft {self.aircraft!r}: plant is closed")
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
        fdm = self._fdm
        fdm.run_ic()  # evaluates mass balance so that get_J is filled
        with warnings.catch_warnings():  # JSBSim returns a numpy.matrix
            warnings.simplefilter("ignore", PendingDeprecationWarning)
            j = np.asarray(fdm.get_mass_balance().get_J()) * SLUGFT2_KGM2
        return Airframe(
            name=self.aircraft,
            mass_kg=fdm["inertia/mass-slugs"] * 14.593902937206364,
            jx=float(j[0, 0]),
            jy=float(j[1, 1]),
            jz=float(j[2, 2]),
            jxz=float(-j[0, 2]),
            wing_area_m2=fdm["metrics/Sw-sqft"] * FT_M**2,
            span_m=fdm["metrics/bw-ft"] * FT_M,
            chord_m=fdm["metrics/cbarw-ft"] * FT_M,
            **book,
        )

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
        full trim does not converge for its very small inertias away from the equator.
        """
        if self._fdm is None:
            raise PlantSetupError(f"aircraft {self.aircraft!r}: plant is closed")
        if not (ic.speed_mps > 0.0 and ic.altitude_m > self.min_altitude_m):
            raise PlantSetupError(
                f"aircraft {self.aircraft!r}: cannot trim at speed {ic.speed_mps} m/s, altitude "
                f"{ic.altitude_m} m (need speed > 0 and altitude > {self.min_altitude_m} m)"
            )
        errors = []
        for mode, label in ((1, "full"), (0, "longitudinal")):
            self._apply_ic(ic)
            try:
                self._fdm.do_trim(mode)
            except jsbsim.BaseError as exc:
                errors.append(f"{label}: {exc}")
                continue
            if self._trimmed_state_ok():
                self.trim_mode = label
                break
            errors.append(f"{label}: trimmed state not finite / not level")
        else:
            raise PlantSetupError(
                f"aircraft {self.aircraft!r}: JSBSim trim failed for level flight at "
                f"{ic.speed_mps:.1f} m/s, altitude {ic.altitude_m:.0f} m ({'; '.join(errors)})"
            )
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
        self._yaw_prev = ic.heading_rad
        self._max_speed_mps = self.max_speed_factor * ic.speed_mps
        return self._read_state()

    def _trimmed_state_ok(self) -> bool:
        vals = [node.get_double_value() for node in self._r]
        return all(math.isfinite(v) for v in vals) and abs(self._get(P.PHI)) < math.radians(5.0)

    def step(self, cmd: Command, dt_s: float) -> VehicleState:
        """Hold ``cmd`` for ``dt_s`` (a whole number of JSBSim steps) and return the new state."""
        if self._ic is None:
            raise PlantSetupError(f"aircraft {self.aircraft!r}: step() before reset()")
        steps_f = dt_s * self.rate_hz
        steps = round(steps_f)
        if steps < 1 or abs(steps_f - steps) > 1e-6 * max(1.0, steps_f):
            raise ValueError(
                f"dt_s {dt_s} s is not a whole number of JSBSim steps of {1.0 / self.rate_hz:g} s "
                f"(rate {self.rate_hz:g} Hz)"
            )
        a, e, r, t = surface_norms(cmd, self.limits, self.scale)
        wa, we, wr, wt = self._w_cmd
        wa.set_double_value(a)
        we.set_double_value(e)
        wr.set_double_value(r)
        wt.set_double_value(t)
        run = self._fdm.run
        for _ in range(steps):
            run()
        return self._read_state(check=True)

    def _read_state(self, check: bool = False) -> VehicleState:
        (t, lat, lon, h, agl, vt, vn, ve, hdot, phi, theta, psi, phidot, thetadot, psidot, alpha) = [
            node.get_double_value() for node in self._r
        ]
        x, y = self.geo.to_local(lat, lon)
        # continuous yaw: unwrap JSBSim's psi (0..2 pi) against the previous sample
        yaw = self._yaw_prev + ((psi - self._yaw_prev + math.pi) % (2.0 * math.pi) - math.pi)
        self._yaw_prev = yaw
        state = VehicleState(
            t_s=t - self._t0,
            x_m=x,
            y_m=y,
            altitude_m=h * FT_M,
            speed_mps=vt * FT_M,
            course_rad=math.atan2(ve, vn),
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
        """I, dF/dUpsilon_dot and M of Eq. 5 from the aircraft's own data at the current q-bar.

        Uses :func:`uavcosim.plants.lateral.lateral_model_terms` with the speed of ``state``, the
        sideslip and the air density JSBSim has now. Raises ``NotImplementedError`` for an aircraft
        without ``aero/book/*`` data (JSBSim's shipped models); see docs/jsbsim-plant.md.
        """
        if self.airframe is None:
            raise NotImplementedError(
                f"aircraft {self.aircraft!r}: no aero/book/* data in the model, so no Eq. 5 model terms"
            )
        from uavcosim.plants.lateral import lateral_model_terms  # noqa: PLC0415 (sibling written in parallel)

        return lateral_model_terms(
            self.airframe,
            state.roll_rad,
            state.roll_rate_rps,
            state.yaw_rate_rps,
            self._beta.get_double_value(),
            state.speed_mps,
            self._rho.get_double_value() * _RHO_SI,
        )

    def bare_steps(self, n: int) -> None:
        """Advance JSBSim ``n`` steps holding the current commands (benchmark of bare stepping)."""
        run = self._fdm.run
        for _ in range(n):
            run()

    def close(self) -> None:
        """Release the FGFDMExec (JSBSim holds static state); safe to call more than once."""
        self._w_cmd = ()
        self._r = ()
        self._beta = self._rho = None
        self._nodes = {}
        self._pm = None
        self._fdm = None
        self._ic = None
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
