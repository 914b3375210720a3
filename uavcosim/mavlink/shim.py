"""MAVLink shim: the controller's commands in the messages autopilots expect (it knows no physics).

Three formats, chosen with :class:`MavlinkFormat`:

- ``attitude``: ``SET_ATTITUDE_TARGET`` with the flatness reference's roll and yaw (quaternion, pitch 0) and
  the throttle as thrust; body rates ignored (type_mask bits 0-2). What ArduPlane (GUIDED) and PX4 (offboard)
  accept as an attitude setpoint.
- ``actuators``: ``SET_ACTUATOR_CONTROL_TARGET``, control group 0 normalised as PX4 mixes it: [roll, pitch,
  yaw, throttle] in [-1, 1] / [0, 1], roll positive right wing down, yaw positive nose right.
- ``rc-override``: ``RC_CHANNELS_OVERRIDE``, ArduPlane's default channel map (1 roll, 2 pitch, 3 throttle,
  4 yaw), PWM 1100-1900 µs around 1500.

Sign mapping (the only place it happens): a positive project aileron rolls right wing down, so it maps to a
positive roll channel; the project's positive rudder is the book's (nose left, ``uavcosim.airframe``), so the
yaw channel gets its negative; elevator positive trailing-edge down (nose down) maps to a negative pitch
channel (stick back = nose up = positive). Deflections are normalised by their limits.

Messages are built with pymavlink's MAVLink 2 ``common`` dialect and sent through
``pymavlink.mavutil.mavlink_connection`` (``udpout:HOST:PORT``, ``tcp:HOST:PORT``, a serial device, or a
``.tlog`` file path), with a ``HEARTBEAT`` once a second so autopilots keep the link.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

__all__ = ["MavlinkFormat", "MavlinkShim", "Setpoint", "normalised_controls", "pwm"]


class MavlinkFormat(enum.Enum):
    ATTITUDE = "attitude"
    ACTUATORS = "actuators"
    RC_OVERRIDE = "rc-override"


@dataclass(frozen=True, slots=True)
class Setpoint:
    """One tick's commands: deflections (rad) with their limits (rad), throttle 0..1, references (rad)."""

    t_s: float
    aileron_rad: float
    rudder_rad: float
    elevator_rad: float
    throttle: float
    max_aileron_rad: float
    max_rudder_rad: float
    max_elevator_rad: float
    roll_ref_rad: float
    yaw_ref_rad: float


def _clip(v: float, lo: float = -1.0, hi: float = 1.0) -> float:
    return min(hi, max(lo, v))


def normalised_controls(sp: Setpoint) -> tuple[float, float, float, float]:
    """[roll, pitch, yaw, throttle]: roll + right-wing-down, pitch + nose-up, yaw + nose-right, throttle 0..1."""
    roll = _clip(sp.aileron_rad / sp.max_aileron_rad)
    pitch = _clip(-sp.elevator_rad / sp.max_elevator_rad)
    yaw = _clip(-sp.rudder_rad / sp.max_rudder_rad)
    return roll, pitch, yaw, _clip(sp.throttle, 0.0, 1.0)


def pwm(x: float, *, unipolar: bool = False) -> int:
    """RC PWM (µs): bipolar [-1, 1] -> 1100..1900 around 1500; unipolar [0, 1] -> 1100..1900."""
    if unipolar:
        return int(round(1100 + 800 * _clip(x, 0.0, 1.0)))
    return int(round(1500 + 400 * _clip(x)))


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the ZYX Euler angles (rad), MAVLink's order."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


class MavlinkShim:
    """Streams :class:`Setpoint` s to ``url`` in ``fmt``; use as a context manager."""

    def __init__(self, url: str, fmt: MavlinkFormat | str = MavlinkFormat.ATTITUDE, *, target_system: int = 1,
                 target_component: int = 1, source_system: int = 255, source_component: int = 190):
        from pymavlink import mavutil

        self.fmt = MavlinkFormat(fmt)
        self.url = url
        self.target = (target_system, target_component)
        try:
            self._conn = mavutil.mavlink_connection(url, source_system=source_system,
                                                    source_component=source_component, write=True)
        except Exception as e:  # pymavlink raises many kinds for a bad URL
            raise ValueError(f"MAVLink URL {url!r}: cannot open ({e})") from None
        self._mav = self._conn.mav
        self._last_heartbeat = -math.inf
        self.sent = 0

    def send(self, sp: Setpoint) -> None:
        from pymavlink.dialects.v20 import common as mav

        if sp.t_s - self._last_heartbeat >= 1.0:
            self._mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
            self._last_heartbeat = sp.t_s
        roll, pitch, yaw, thr = normalised_controls(sp)
        ts, tc = self.target
        if self.fmt is MavlinkFormat.ATTITUDE:
            q = euler_to_quaternion(sp.roll_ref_rad, 0.0, sp.yaw_ref_rad)
            self._mav.set_attitude_target_send(int(sp.t_s * 1000), ts, tc, 0b00000111, q, 0.0, 0.0, 0.0, thr)
        elif self.fmt is MavlinkFormat.ACTUATORS:
            self._mav.set_actuator_control_target_send(int(sp.t_s * 1e6), 0, ts, tc,
                                                       [roll, pitch, yaw, thr, 0.0, 0.0, 0.0, 0.0])
        else:
            self._mav.rc_channels_override_send(ts, tc, pwm(roll), pwm(pitch), pwm(thr, unipolar=True), pwm(yaw),
                                                0, 0, 0, 0)
        self.sent += 1

    def close(self) -> None:
        conn, self._conn = getattr(self, "_conn", None), None
        if conn is not None:
            conn.close()

    def __enter__(self) -> MavlinkShim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
