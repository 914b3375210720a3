"""An autopilot as the plant (``--plant mavlink``): ArduPilot or PX4, SITL or hardware, over a MAVLink link.

The autopilot's own simulator (or the aircraft) is the physics; this plant sends each control period's command
through a :class:`~uavcosim.mavlink.shim.MavlinkShim` and reads the vehicle's state back from its telemetry:

- ``GLOBAL_POSITION_INT``: latitude and longitude, converted to the scenario's local x north / y east through the
  same WGS-84 tangent plane as the JSBSim plant (:class:`~uavcosim.plants.geo.LocalTangentPlane` at
  ``plant.origin_lat_deg``, ``plant.origin_lon_deg``); altitude above mean sea level; the NED ground velocity
  gives the speed, the course and the climb rate. The position is carried forward from the message's arrival
  to the tick on that velocity (telemetry comes at 4-50 Hz, the loop ticks at 50 Hz).
- ``ATTITUDE``: roll, pitch and yaw (NED, so yaw is already a heading from north toward east, as here), and the
  body rates p, q, r turned into Euler rates (:func:`euler_rates`).

Two command levels, chosen by the link's format (nothing upstream branches on it: the loop reads
``command_level``):

- ``attitude``: an :class:`~uavcosim.plants.base.AttitudePlant`; ``SET_ATTITUDE_TARGET`` carries the reference's
  roll and yaw and the autopilot's own attitude loop flies them (ArduPlane GUIDED, PX4 OFFBOARD).
- ``rc-override`` or ``actuators``: a :class:`~uavcosim.plants.base.SurfacePlant`; the PBC's aileron and rudder
  (and the holds' elevator and throttle) go through the autopilot's MANUAL passthrough. The PBC's model terms are
  the simplified model's (Eq. 5, Appendix A) for the airframe given (the aerosonde by default), since an
  autopilot's aircraft does not expose its own.

Time: the plant is the clock. ``step(cmd, dt_s)`` sends the command, then waits until ``dt_s / speed`` of wall
clock has passed since reset for each period flown (reading the link meanwhile) and returns the latest state, so
the run goes at ``speed`` simulated seconds per wall second (``--speed``). The schedule is fixed, as the autopilot's
clock is: a late tick is not waited for, the next ones catch up. The autopilot's simulator must run at the same
speed (``sim_vehicle.py --speedup``).

``reset(ic)`` cannot place the vehicle: it waits for telemetry and checks that the vehicle is where the scenario
starts it (within ``start_tolerance_m`` and ``start_heading_tolerance_deg``), else
:class:`~uavcosim.errors.PlantSetupError` says where it is and the ``sim_vehicle.py -l`` location that puts it
there. A link that goes quiet mid-run (no telemetry for ``telemetry_timeout_s`` of simulated time), or a loop that falls
more than ``max_lag_s`` behind the autopilot's clock (a ``--speed`` the machine cannot keep), ends the run as
``failed`` with that reason (:class:`~uavcosim.errors.RunFailure`), its outputs complete.
"""

from __future__ import annotations

import math
import time
from typing import Any

from uavcosim.airframe import AEROSONDE, Airframe
from uavcosim.angles import wrap_pi
from uavcosim.errors import PlantDiverged, PlantSetupError, PlantStateError, RunFailure, SetupError
from uavcosim.plants.base import (
    AttitudeCommand,
    Command,
    CommandLevel,
    InitialCondition,
    Limits,
    ModelTerms,
    VehicleState,
)
from uavcosim.plants.geo import LocalTangentPlane

__all__ = ["MavlinkPlant", "euler_rates", "state_from_telemetry", "sitl_location", "has_fix", "from_scenario"]


MAX_CARRY_S = 0.5
"""The longest (simulated s) a position is carried forward on its velocity: telemetry older than that is stale, and
is reported where it was rather than extrapolated further."""


def euler_rates(roll_rad: float, pitch_rad: float, p_rps: float, q_rps: float, r_rps: float) -> tuple[float, float,
                                                                                                        float]:
    """Euler-angle rates from body rates (ZYX angles): phi' = p + tan(theta) (q sin(phi) + r cos(phi)),
    theta' = q cos(phi) - r sin(phi), psi' = (q sin(phi) + r cos(phi)) / cos(theta).

    Args:
        roll_rad: phi.
        pitch_rad: theta (|theta| < pi/2).
        p_rps: body roll rate (rad/s), as ``ATTITUDE.rollspeed``.
        q_rps: body pitch rate (rad/s).
        r_rps: body yaw rate (rad/s).

    Returns:
        (d(phi)/dt, d(theta)/dt, d(psi)/dt) in rad/s.
    """
    sp, cp = math.sin(roll_rad), math.cos(roll_rad)
    ct = math.cos(pitch_rad)
    qr = q_rps * sp + r_rps * cp
    return p_rps + math.tan(pitch_rad) * qr, q_rps * cp - r_rps * sp, qr / ct


def state_from_telemetry(att: Any, gpi: Any, plane: LocalTangentPlane, t_s: float, carry_s: float = 0.0
                         ) -> VehicleState:
    """The :class:`VehicleState` of an ``ATTITUDE`` and a ``GLOBAL_POSITION_INT`` message.

    Args:
        att: the ATTITUDE message (roll, pitch, yaw in rad; rollspeed, pitchspeed, yawspeed body rates in rad/s).
        gpi: the GLOBAL_POSITION_INT message (lat, lon in 1e-7 deg; alt in mm above MSL; vx, vy, vz in cm/s NED).
        plane: the tangent plane of the scenario's origin.
        t_s: the time to report (s since reset).
        carry_s: how long ago (s, simulated) the position was valid: it is carried forward on the velocity.

    Returns:
        The state (yaw and course wrapped to (-pi, pi]; speed is the ground speed, no wind being modelled).
    """
    x, y = plane.to_local(math.radians(gpi.lat * 1e-7), math.radians(gpi.lon * 1e-7))
    vn, ve, vd = gpi.vx * 0.01, gpi.vy * 0.01, gpi.vz * 0.01
    roll, pitch = float(att.roll), float(att.pitch)
    droll, dpitch, dyaw = euler_rates(roll, pitch, att.rollspeed, att.pitchspeed, att.yawspeed)
    return VehicleState(t_s=t_s, x_m=x + vn * carry_s, y_m=y + ve * carry_s,
                        altitude_m=gpi.alt * 1e-3 - vd * carry_s, speed_mps=math.hypot(vn, ve),
                        course_rad=wrap_pi(math.atan2(ve, vn)) if (vn or ve) else wrap_pi(float(att.yaw)),
                        roll_rad=roll, roll_rate_rps=droll, yaw_rad=wrap_pi(float(att.yaw)), yaw_rate_rps=dyaw,
                        pitch_rad=pitch, pitch_rate_rps=dpitch, climb_rate_mps=-vd)


def has_fix(gpi: Any) -> bool:
    """Whether a GLOBAL_POSITION_INT holds a position: ArduPilot (and PX4) send latitude and longitude 0 before the
    GPS or the EKF has one; the point (0, 0) itself is taken as no fix.

    Args:
        gpi: the message (lat, lon in 1e-7 deg).

    Returns:
        False for latitude and longitude both 0.
    """
    return not (gpi.lat == 0 and gpi.lon == 0)


def sitl_location(plane: LocalTangentPlane, ic: InitialCondition) -> str:
    """``LAT,LON,ALT,HEADING`` for ``sim_vehicle.py -l``: the scenario's start as SITL's start location.

    Args:
        plane: the scenario's tangent plane.
        ic: the start.

    Returns:
        The location string (degrees, metres above MSL, heading in degrees from north).
    """
    lat, lon = plane.to_geodetic(ic.x_m, ic.y_m)
    return (f"{math.degrees(lat):.7f},{math.degrees(lon):.7f},{ic.altitude_m:.1f},"
            f"{math.degrees(ic.heading_rad) % 360.0:.1f}")


class MavlinkPlant:
    """The autopilot behind a MAVLink link as a plant (module docstring).

    Args:
        link: an open :class:`~uavcosim.mavlink.shim.MavlinkShim` (its format sets the command level; the
            caller opens and closes it, and waits for the heartbeat and sets the mode when asked).
        origin_lat_deg, origin_lon_deg: the scenario's geodetic origin (deg).
        limits: the deflection limits the surface commands are normalised by (rad).
        speed: simulated seconds per wall-clock second (the autopilot simulator's speed-up).
        airframe: the airframe whose simplified model terms (Eq. 5) the PBC uses in surface mode.
        telemetry_timeout_s: simulated seconds without ATTITUDE or GLOBAL_POSITION_INT that end the run (the state
            is stale: the link is lost; ``mavlink_max_telemetry_age_s`` reports the oldest state flown on).
        start_tolerance_m: how far from the scenario's start the vehicle may be at reset (m).
        start_heading_tolerance_deg: how far its heading may be from the scenario's (deg).
        wait_s: how long reset waits for the first telemetry (s, wall clock).
        max_lag_s: how far (simulated s) the loop may fall behind the autopilot's clock before the run ends.

    Raises:
        PlantSetupError: a speed or a tolerance that is not a positive number.
    """

    name = "mavlink"

    def __init__(self, link: Any, *, origin_lat_deg: float, origin_lon_deg: float, limits: Limits,
                 speed: float = 1.0, airframe: Airframe = AEROSONDE, telemetry_timeout_s: float = 1.0,
                 start_tolerance_m: float = 60.0, start_heading_tolerance_deg: float = 20.0, wait_s: float = 10.0,
                 max_lag_s: float = 3.0):
        from uavcosim.mavlink.shim import MavlinkFormat

        for what, v in (("speed", speed), ("telemetry_timeout_s", telemetry_timeout_s),
                        ("start_tolerance_m", start_tolerance_m), ("wait_s", wait_s), ("max_lag_s", max_lag_s),
                        ("start_heading_tolerance_deg", start_heading_tolerance_deg)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise PlantSetupError(f"mavlink plant: {what} must be a positive number, got {v!r}")
        self.link = link
        self.plane = LocalTangentPlane(origin_lat_deg, origin_lon_deg)
        self.command_level = (CommandLevel.ATTITUDE if MavlinkFormat(link.fmt) is MavlinkFormat.ATTITUDE
                              else CommandLevel.SURFACE)
        self.airframe = airframe
        self.aircraft = f"autopilot at {link.url}"
        self.limits = limits
        self.trim_command = Command(0.0, 0.0, 0.0, 0.5)
        self.speed = float(speed)
        self.telemetry_timeout_s = float(telemetry_timeout_s)
        self.start_tolerance_m = float(start_tolerance_m)
        self.start_heading_tolerance_rad = math.radians(start_heading_tolerance_deg)
        self.wait_s = float(wait_s)
        self.max_telemetry_age_s = 0.0   # oldest telemetry a tick's state came from (simulated s)
        self.max_lag_s = 0.0      # most simulated seconds a tick came after its time on the autopilot's clock
        self.max_lag_s_allowed = float(max_lag_s)
        self._t: float | None = None
        self._wall0: float | None = None
        self._closed = False

    def _misuse(self, what: str) -> PlantStateError:
        return PlantStateError(f"mavlink plant: {what} {'after close()' if self._closed else 'before reset()'}")

    def _state(self, t_s: float, carry: bool = True) -> VehicleState | None:
        """The state at ``t_s`` from the latest telemetry (carried forward to now unless not ``carry``), or None
        when there is none yet."""
        tel = self.link.telemetry
        if "ATTITUDE" not in tel or "GLOBAL_POSITION_INT" not in tel:
            return None
        (_, att), (t_rx, gpi) = tel["ATTITUDE"], tel["GLOBAL_POSITION_INT"]
        if not has_fix(gpi):
            return None
        carry_s = min(max(0.0, time.monotonic() - t_rx) * self.speed, MAX_CARRY_S) if carry else 0.0
        return state_from_telemetry(att, gpi, self.plane, t_s, carry_s)

    def reset(self, ic: InitialCondition) -> VehicleState:
        """Wait for the autopilot's telemetry and check that the vehicle is at the scenario's start; t = 0.

        Args:
            ic: the scenario's start (the vehicle is not moved: it is checked).

        Returns:
            The measured state at t = 0.

        Raises:
            PlantSetupError: no ATTITUDE and GLOBAL_POSITION_INT with a position fix (:func:`has_fix`) within
                ``wait_s``, or the vehicle too far from
                ``ic`` (the message gives the ``sim_vehicle.py -l`` location of the start).
            PlantStateError: the plant is closed.
        """
        if self._closed:
            raise self._misuse("reset()")
        end = time.monotonic() + self.wait_s
        self.link.telemetry.clear()
        while (st := self._state(0.0, carry=False)) is None:   # as measured: the clock starts with the first step
            if time.monotonic() >= end:
                tel = self.link.telemetry
                if "GLOBAL_POSITION_INT" in tel and not has_fix(tel["GLOBAL_POSITION_INT"][1]):
                    raise PlantSetupError(f"mavlink plant: the autopilot at {self.link.url} has no position fix "
                                          f"within {self.wait_s:g} s (GLOBAL_POSITION_INT at latitude and longitude 0: "
                                          f"wait for its GPS, or EKF origin, before starting the run)")
                raise PlantSetupError(f"mavlink plant: no ATTITUDE and GLOBAL_POSITION_INT from {self.link.url} "
                                      f"within {self.wait_s:g} s (are the autopilot's telemetry streams on?)")
            self.link.poll()
            time.sleep(0.01)
        off_m = math.hypot(st.x_m - ic.x_m, st.y_m - ic.y_m)
        off_rad = abs(wrap_pi(st.yaw_rad - ic.heading_rad))
        if off_m > self.start_tolerance_m or off_rad > self.start_heading_tolerance_rad:
            raise PlantSetupError(
                f"mavlink plant: the vehicle is at x={st.x_m:.0f} m, y={st.y_m:.0f} m, heading "
                f"{math.degrees(st.yaw_rad):.0f} deg, {off_m:.0f} m and {math.degrees(off_rad):.0f} deg from the "
                f"scenario's start (tolerance {self.start_tolerance_m:g} m, "
                f"{math.degrees(self.start_heading_tolerance_rad):g} deg); start SITL there: sim_vehicle.py -l "
                f"{sitl_location(self.plane, ic)}")
        self._t = 0.0
        self._wall0: float | None = None
        self.max_telemetry_age_s = 0.0
        self.max_lag_s = 0.0
        return st

    def _setpoint(self, t_s: float, cmd: Command | AttitudeCommand):
        from uavcosim.mavlink.shim import MAX_ELEVATOR_RAD, Setpoint

        lim = self.limits
        if isinstance(cmd, Command):
            return Setpoint(t_s, cmd.aileron_rad, cmd.rudder_rad, cmd.elevator_rad, cmd.throttle, lim.max_aileron_rad,
                            lim.max_rudder_rad, MAX_ELEVATOR_RAD, 0.0, 0.0)
        return Setpoint(t_s, 0.0, 0.0, 0.0, self.trim_command.throttle, lim.max_aileron_rad, lim.max_rudder_rad,
                        MAX_ELEVATOR_RAD, cmd.roll_rad, cmd.yaw_rad)

    def step(self, cmd: Command | AttitudeCommand, dt_s: float) -> VehicleState:
        """Send ``cmd``, wait until ``dt_s / speed`` of wall clock has passed since the last step, and return the
        state the telemetry gives.

        Args:
            cmd: a :class:`Command` (surface formats) or an :class:`AttitudeCommand` (``attitude``).
            dt_s: the control period (s).

        Returns:
            The state at ``t + dt_s``.

        Raises:
            PlantDiverged: a non-finite command.
            RunFailure: no telemetry for ``telemetry_timeout_s`` (the link is lost), the position fix lost
                (:func:`has_fix`), or the loop more than ``max_lag_s`` behind the autopilot's clock.
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._t is None:
            raise self._misuse("step()")
        vals = ((cmd.aileron_rad, cmd.rudder_rad, cmd.elevator_rad, cmd.throttle) if isinstance(cmd, Command)
                else (cmd.roll_rad, cmd.yaw_rad))
        if not all(math.isfinite(v) for v in vals):
            raise PlantDiverged(f"mavlink plant: non-finite command {cmd!r}")
        t1 = self._t + dt_s
        if self._wall0 is None:   # the clock starts with the first command (not at reset: the first plan is slow)
            self._wall0 = time.monotonic() - self._t / self.speed
        self.link.send(self._setpoint(self._t, cmd))
        due = self._wall0 + t1 / self.speed   # a fixed schedule: the autopilot's clock does not wait for ours
        while (wait := due - time.monotonic()) > 0.0:
            time.sleep(min(wait, 0.002))
            self.link.poll()
        self.link.poll()
        now = time.monotonic()
        tel = self.link.telemetry
        age_s = (now - min(tel["ATTITUDE"][0], tel["GLOBAL_POSITION_INT"][0])) * self.speed
        if age_s > self.telemetry_timeout_s:
            raise RunFailure(f"mavlink plant: no telemetry from {self.link.url} for {age_s:.1f} s at t = {t1:.2f} s "
                             f"(the state is stale: the link is lost)")
        self.max_telemetry_age_s = max(self.max_telemetry_age_s, age_s)
        lag_s = (now - due) * self.speed
        self.max_lag_s = max(self.max_lag_s, lag_s)
        if lag_s > self.max_lag_s_allowed:
            raise RunFailure(f"mavlink plant: the loop fell {lag_s:.2f} s behind the autopilot's clock at t = "
                             f"{t1:.2f} s (--speed {self.speed:g} is more than this machine keeps up with)")
        self._t = t1
        st = self._state(t1)
        if st is None:
            raise RunFailure(f"mavlink plant: the autopilot at {self.link.url} lost its position fix at t = {t1:.2f} s "
                             f"(GLOBAL_POSITION_INT at latitude and longitude 0)")
        return st

    def model_terms(self, state: VehicleState) -> ModelTerms:
        """The simplified model's Eq. 5 terms at ``state`` for the airframe given (zero sideslip, as the simplified
        plant gives them to the PBC).

        Args:
            state: the measured state.

        Returns:
            :class:`ModelTerms`.

        Raises:
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._t is None:
            raise self._misuse("model_terms()")
        from uavcosim.plants.lateral import MIN_SPEED_MPS, lateral_model_terms

        return lateral_model_terms(self.airframe, state.roll_rad, state.roll_rate_rps, state.yaw_rate_rps, 0.0,
                                   max(state.speed_mps, MIN_SPEED_MPS), self.airframe.rho_kgpm3)

    def summary_fields(self) -> dict[str, Any]:
        """The link's counters for the run's summary (as the MAVLink output gives them).

        Returns:
            ``mavlink_sent``, ``mavlink_dropped``, ``mavlink_received``, ``mavlink_rejected``,
            ``mavlink_link_lost_s``, and the plant's ``mavlink_max_lag_s`` and ``mavlink_max_telemetry_age_s``.
        """
        from uavcosim.sim import MavlinkOutput

        return {**MavlinkOutput.counters(self.link), "mavlink_max_lag_s": round(self.max_lag_s, 4),
                "mavlink_max_telemetry_age_s": round(self.max_telemetry_age_s, 4)}

    def close(self) -> None:
        """End the plant (the link stays open: its owner closes it); closing again does nothing."""
        self._t = None
        self._closed = True

    def __enter__(self) -> MavlinkPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def from_scenario(sc: Any, *, mavlink_link: Any = None, speed: float = 1.0, **options: Any) -> MavlinkPlant:
    """The registry's factory: the autopilot behind ``mavlink_link`` for ``sc`` (its origin and limits).

    Args:
        sc: the scenario.
        mavlink_link: the open :class:`~uavcosim.mavlink.shim.MavlinkShim` (``--mavlink URL``).
        speed: simulated seconds per wall-clock second (``--speed``).
        **options: none other are taken.

    Returns:
        The plant, not yet reset.

    Raises:
        SetupError: no link, or an option it does not take.
    """
    from uavcosim.plants.registry import limits_of

    if options:
        raise SetupError(f"the mavlink plant takes no options {sorted(options)}")
    if mavlink_link is None:
        raise SetupError("the mavlink plant needs a link: give --mavlink URL")
    return MavlinkPlant(mavlink_link, origin_lat_deg=sc.plant.origin_lat_deg, origin_lon_deg=sc.plant.origin_lon_deg,
                        limits=limits_of(sc), speed=speed)
