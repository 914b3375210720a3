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

Messages are packed as MAVLink 2 frames by pymavlink's ``v20`` ``common`` dialect and sent through the link
``pymavlink.mavutil.mavlink_connection`` opens for an admitted URL (:mod:`uavcosim.mavlink.transport`: UDP or TCP on
loopback unless allowed otherwise, or a serial device; never a file), with a ``HEARTBEAT`` once a second of
simulated time so autopilots keep the link. ``sent`` and ``dropped`` count the frames (heartbeats included).
"""

from __future__ import annotations

import enum
import math
import socket
import struct
import time
from dataclasses import dataclass
from typing import Any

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
    """Streams :class:`Setpoint` s to ``url`` in ``fmt``; use as a context manager.

    The URL is admitted by :func:`~uavcosim.mavlink.transport.check_link` first (network URLs and serial devices
    only, loopback unless ``allow_remote``). Frames are MAVLink 2 whatever pymavlink's default dialect: messages are
    packed by the ``v20`` ``common`` dialect. UDP sends never block the loop: the socket is non-blocking, and a
    message that cannot go out (no peer yet, a refused port, a full buffer) is counted in ``dropped``.

    Args:
        url: the link (``udpout:127.0.0.1:14550``).
        fmt: the message format.
        target_system: the autopilot's system id.
        target_component: the autopilot's component id.
        source_system: our (GCS) system id.
        source_component: our component id.
        allow_remote: admit a non-loopback host.
        tlog: a binary file object open for writing: every frame sent goes into it as a standard tlog record (the
            8-byte big-endian wall-clock time in microseconds, then the frame), which pymavlink's
            ``mavlink_connection`` and ``mavlogdump.py`` read back. The caller opens and closes it.

    Raises:
        UsageError: the URL is refused (:func:`~uavcosim.mavlink.transport.check_link`).
        ValueError: pymavlink cannot open it.
    """

    def __init__(self, url: str, fmt: MavlinkFormat | str = MavlinkFormat.ATTITUDE, *, target_system: int = 1,
                 target_component: int = 1, source_system: int = 255, source_component: int = 190,
                 allow_remote: bool = False, tlog: Any = None):
        from pymavlink import mavutil
        from pymavlink.dialects.v20 import common as mav2

        from uavcosim.mavlink.transport import check_link

        self.link = check_link(url, allow_remote=allow_remote)
        self.fmt = MavlinkFormat(fmt)
        self.url = url
        self.target = (target_system, target_component)
        self.sent = 0
        self.dropped = 0
        self._tlog = tlog
        try:
            self._conn = mavutil.mavlink_connection(self.link.url, source_system=source_system,
                                                    source_component=source_component)
        except Exception as e:  # pymavlink raises many kinds for a bad URL
            raise ValueError(f"MAVLink URL {url!r}: cannot open ({e})") from None
        self._udp = isinstance(self._conn, mavutil.mavudp)
        if self._udp:
            self._conn.port.setblocking(False)
            if not self._conn.udp_server:   # connected: a refused port (ICMP) is reported and counted
                host, port = self._conn.destination_addr
                self._dest = (socket.gethostbyname(host), port)
                self._conn.port.connect(self._dest)
        self._mav = mav2.MAVLink(self, srcSystem=source_system, srcComponent=source_component)
        self._last_heartbeat = -math.inf

    def write(self, buf: bytes) -> None:
        """Send one packed frame (pymavlink's ``MAVLink`` calls this); counts what could not go out, and records
        what went out in the tlog."""
        if self._send(buf) and self._tlog is not None:
            self._tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(buf))

    def _send(self, buf: bytes) -> bool:
        if not self._udp:
            self._conn.write(buf)
            self.sent += 1
            return True
        c = self._conn
        try:
            if c.udp_server:   # udpin / udp: to the peers heard from; none yet: nowhere to send
                peers = list(c.clients) or ([c.last_address] if c.last_address else [])
                if not peers:
                    self.dropped += 1
                    return False
                for a in peers:
                    c.port.sendto(buf, a)
            else:
                c.port.send(buf)
            self.sent += 1
            return True
        except OSError:   # BlockingIOError (full), ConnectionRefusedError (no listener), unreachable
            self.dropped += 1
            return False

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

    def close(self) -> None:
        conn, self._conn = getattr(self, "_conn", None), None
        if conn is not None:
            conn.close()

    def __enter__(self) -> MavlinkShim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
