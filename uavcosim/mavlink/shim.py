"""MAVLink shim: the controller's commands in the messages autopilots expect (it knows no physics).

Three formats, chosen with :class:`MavlinkFormat`:

- ``attitude``: ``SET_ATTITUDE_TARGET`` with the flatness reference's roll and yaw (quaternion, pitch 0) and
  the throttle as thrust. The type mask depends on the autopilot heard (:func:`attitude_type_mask`): to ArduPlane
  (GUIDED), roll only, so that its TECS keeps holding altitude and airspeed with pitch and throttle; to PX4
  (offboard) and any other, the standard mask, attitude and thrust with the body rates ignored.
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
wall-clock time (from its own thread) so autopilots keep the link. ``sent`` and ``dropped`` count the frames
(heartbeats included).
"""

from __future__ import annotations

import contextlib
import enum
import hashlib
import math
import socket
import struct
import threading
import time
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["MavlinkFormat", "MavlinkShim", "Setpoint", "RcChannel", "RcMap", "normalised_controls", "pwm",
           "signing_key_from_file", "MODES", "TELEMETRY",
           "attitude_type_mask"]

TELEMETRY = ("ATTITUDE", "GLOBAL_POSITION_INT", "SERVO_OUTPUT_RAW")
"""The autopilot's telemetry the link keeps the latest of (:attr:`MavlinkShim.telemetry`)."""

MAX_ELEVATOR_RAD = math.radians(25.0)
"""The elevator deflection that maps to a full pitch channel (rad): the normalisation of the pitch commands."""

RC_IGNORE = 65535
"""RC_CHANNELS_OVERRIDE channels 1-8: UINT16_MAX leaves a channel as it is (0 would release it to the radio)."""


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


HEARTBEAT_PERIOD_S = 1.0   # our GCS heartbeat's period (s of wall clock, whatever --speed)


ATTITUDE_MASK_STANDARD = 0b00000111
"""SET_ATTITUDE_TARGET type_mask as the MAVLink spec reads it: body rates ignored (bits 0-2), thrust (bit 6) and
attitude (bit 7) used. PX4 flies the quaternion's roll, pitch and yaw and takes the thrust as the throttle."""

ATTITUDE_MASK_ARDUPLANE_ROLL = 0b01000110
"""SET_ATTITUDE_TARGET type_mask for ArduPlane: roll only. ArduPlane reads the mask inverted and, when the attitude
is used, takes bits 0-2 clear as "this Euler angle is included" (GCS_MAVLINK_Plane's SET_ATTITUDE_TARGET
handler); bit 0 clear and bits 1-2 set give the roll alone, and bit 6 set leaves the throttle to it. With the
standard mask it would also force pitch 0 and the trim thrust, overriding TECS's altitude and airspeed hold."""


def attitude_type_mask(autopilot: int | None) -> int:
    """The SET_ATTITUDE_TARGET type_mask for an autopilot.

    Args:
        autopilot: its ``MAV_AUTOPILOT`` (from its HEARTBEAT), or None when none was heard.

    Returns:
        :data:`ATTITUDE_MASK_ARDUPLANE_ROLL` for ArduPilot (``MAV_AUTOPILOT_ARDUPILOTMEGA``, 3), else
        :data:`ATTITUDE_MASK_STANDARD`.
    """
    return ATTITUDE_MASK_ARDUPLANE_ROLL if autopilot == 3 else ATTITUDE_MASK_STANDARD


def _beat(ref: weakref.ref, stop: threading.Event) -> None:
    """The heartbeat thread: our HEARTBEAT when due until the shim is closed or collected (it holds only a weak
    reference, so an unclosed shim does not live on)."""
    while not stop.is_set():
        shim = ref()
        if shim is None:
            return
        try:
            wait_s = shim._heartbeat_if_due()
        except Exception:   # the link closed under it
            return
        del shim
        stop.wait(min(max(wait_s, 0.005), HEARTBEAT_PERIOD_S))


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


@dataclass(frozen=True, slots=True)
class RcChannel:
    """One RC output: its channel number (1-8) and PWM (µs) at -1 (``low_us``), 0 (``trim_us``) and +1
    (``high_us``) of the normalised control; a reversed channel has ``low_us > high_us``. For the throttle
    (unipolar, 0..1) ``low_us`` is 0 and ``high_us`` full throttle; its trim is not used."""

    channel: int
    low_us: int = 1100
    trim_us: int = 1500
    high_us: int = 1900

    def pwm(self, x: float, *, unipolar: bool = False) -> int:
        """The PWM (µs) of the normalised control ``x`` (clipped to [-1, 1], or [0, 1] when ``unipolar``)."""
        if unipolar:
            return int(round(self.low_us + (self.high_us - self.low_us) * _clip(x, 0.0, 1.0)))
        x = _clip(x)
        return int(round(self.trim_us + (self.high_us - self.trim_us) * x if x >= 0.0
                         else self.trim_us + (self.trim_us - self.low_us) * x))

    def value(self, us: float, *, unipolar: bool = False) -> float:
        """The normalised control of a PWM (µs): :meth:`pwm`'s inverse, to within its 1 µs quantisation."""
        if unipolar:
            return (us - self.low_us) / (self.high_us - self.low_us)
        return ((us - self.trim_us) / (self.high_us - self.trim_us) if (us - self.trim_us) * (self.high_us -
                self.trim_us) >= 0.0 else (us - self.trim_us) / (self.trim_us - self.low_us))


@dataclass(frozen=True, slots=True)
class RcMap:
    """The ``rc-override`` channel map: ArduPilot's RCMAP defaults (1 roll, 2 pitch, 3 throttle, 4 yaw) and
    1100-1500-1900 µs; the other channels of 1-8 are sent as :data:`RC_IGNORE`.

    ``RcMap.parse("yaw=4:1900:1500:1100,roll=1:1000:1520:2000")`` changes the named functions only (a
    reversed yaw, a wider roll); the form is ``FUNC=CH[:LOW:TRIM:HIGH]``.
    """

    roll: RcChannel = RcChannel(1)
    pitch: RcChannel = RcChannel(2)
    throttle: RcChannel = RcChannel(3, 1100, 1100, 1900)
    yaw: RcChannel = RcChannel(4)

    @classmethod
    def parse(cls, text: str) -> RcMap:
        """An RcMap from ``FUNC=CH[:LOW:TRIM:HIGH],...`` (FUNC one of roll, pitch, throttle, yaw).

        Args:
            text: the map.

        Returns:
            The defaults with the named functions changed.

        Raises:
            UsageError: a malformed item, an unknown function, a channel outside 1-8, a PWM outside
                800-2200 µs, a trim outside its range, equal ends, or two functions on one channel.
        """
        from uavcosim.errors import UsageError

        fields = {k: getattr(cls(), k) for k in ("roll", "pitch", "throttle", "yaw")}
        for item in filter(None, (i.strip() for i in text.split(","))):
            name, eq, spec = item.partition("=")
            if not eq or name.strip() not in fields:
                raise UsageError(f"--mavlink-rc {item!r}: expected FUNC=CH[:LOW:TRIM:HIGH] with FUNC one of "
                                 f"roll, pitch, throttle, yaw")
            parts = spec.split(":")
            try:
                nums = [int(v) for v in parts]
            except ValueError:
                raise UsageError(f"--mavlink-rc {item!r}: channel and PWM must be integers") from None
            if len(nums) not in (1, 4):
                raise UsageError(f"--mavlink-rc {item!r}: give CH or CH:LOW:TRIM:HIGH")
            old = fields[name.strip()]
            ch = RcChannel(nums[0], *(nums[1:] or (old.low_us, old.trim_us, old.high_us)))
            if not 1 <= ch.channel <= 8:
                raise UsageError(f"--mavlink-rc {item!r}: channel must be 1-8 (RC_CHANNELS_OVERRIDE's first eight)")
            ends = (ch.low_us, ch.trim_us, ch.high_us)
            if not all(800 <= v <= 2200 for v in ends) or ch.low_us == ch.high_us or \
                    not min(ch.low_us, ch.high_us) <= ch.trim_us <= max(ch.low_us, ch.high_us):
                raise UsageError(f"--mavlink-rc {item!r}: PWM within 800-2200 us, LOW != HIGH, TRIM between them")
            fields[name.strip()] = ch
        chans = [c.channel for c in fields.values()]
        if len(set(chans)) != len(chans):
            raise UsageError(f"--mavlink-rc {text!r}: two functions on one channel ({chans})")
        return cls(**fields)

    def channels(self, roll: float, pitch: float, yaw: float, throttle: float) -> list[int]:
        """The eight ``RC_CHANNELS_OVERRIDE`` values (µs) for normalised controls; undriven ones :data:`RC_IGNORE`."""
        out = [RC_IGNORE] * 8
        out[self.roll.channel - 1] = self.roll.pwm(roll)
        out[self.pitch.channel - 1] = self.pitch.pwm(pitch)
        out[self.yaw.channel - 1] = self.yaw.pwm(yaw)
        out[self.throttle.channel - 1] = self.throttle.pwm(throttle, unipolar=True)
        return out

    def controls(self, chans: list[int]) -> tuple[float, float, float, float]:
        """(roll, pitch, yaw, throttle) normalised, read back from eight channel values: :meth:`channels`'s
        inverse (the test peer uses it as an autopilot's MANUAL passthrough does)."""
        return (self.roll.value(chans[self.roll.channel - 1]), self.pitch.value(chans[self.pitch.channel - 1]),
                self.yaw.value(chans[self.yaw.channel - 1]),
                self.throttle.value(chans[self.throttle.channel - 1], unipolar=True))


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the ZYX Euler angles (rad), MAVLink's order."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


MODES: dict[int, dict[str, tuple[int, int]]] = {
    3: {"MANUAL": (0, 0), "GUIDED": (15, 0)},           # MAV_AUTOPILOT_ARDUPILOTMEGA: ArduPlane's mode numbers
    12: {"MANUAL": (1, 0), "OFFBOARD": (6, 0)},         # MAV_AUTOPILOT_PX4: main modes (custom_mode = main << 16)
}
"""Flight modes by MAV_AUTOPILOT: (param2, param3) of ``MAV_CMD_DO_SET_MODE``: ArduPlane's mode number, or PX4's main
and sub mode. MANUAL passes RC overrides to the surfaces; GUIDED (ArduPlane) and OFFBOARD (PX4) take attitude
targets."""


def signing_key_from_file(path: str | Path) -> bytes:
    """A MAVLink 2 signing key from a file: its 32 bytes as they are, or a passphrase (the file's text, stripped),
    hashed with SHA-256 as MAVProxy's ``signing setup`` does. The key is never given on the command line.

    Args:
        path: the file.

    Returns:
        The 32-byte key.

    Raises:
        UsageError: the file cannot be read, or holds an empty passphrase.
    """
    from uavcosim.errors import UsageError

    try:
        data = Path(path).read_bytes()[:4097]
    except OSError as e:
        raise UsageError(f"--mavlink-signing-key {path}: cannot read ({e.strerror or e})") from None
    if len(data) == 32:
        return data
    text = data.strip()
    if not text or len(data) > 4096:
        raise UsageError(f"--mavlink-signing-key {path}: expected 32 bytes or a passphrase (1-4096 bytes)")
    return hashlib.sha256(text).digest()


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
        tlog: a binary file object open for writing: every frame sent or received goes into it as a standard tlog
            record (the 8-byte big-endian wall-clock time in microseconds, then the frame), which pymavlink's
            ``mavlink_connection`` and ``mavlogdump.py`` read back. The caller opens and closes it.
        signing_key: a 32-byte MAVLink 2 signing key (:func:`signing_key_from_file`): outgoing frames are signed,
            incoming unsigned or wrongly signed ones rejected and counted in ``rejected``.
        link_timeout_s: the link is lost once the autopilot's heartbeat has not been heard for this long.
        rc_map: the ``rc-override`` channel map, trims, spans and reversals (:class:`RcMap`; ArduPilot's defaults).
        rate_hz: the command rate (Hz of simulated time): a tick's commands go out when at least ``1 / rate_hz``
            has passed since the last that did; None sends every tick (the control rate).

    Raises:
        UsageError: the URL is refused (:func:`~uavcosim.mavlink.transport.check_link`).
        ValueError: pymavlink cannot open it.
    """

    def __init__(self, url: str, fmt: MavlinkFormat | str = MavlinkFormat.ATTITUDE, *, target_system: int = 1,
                 target_component: int = 1, source_system: int = 255, source_component: int = 190,
                 allow_remote: bool = False, tlog: Any = None, signing_key: bytes | None = None,
                 link_timeout_s: float = 3.0, rc_map: RcMap | None = None, rate_hz: float | None = None):
        from pymavlink import mavutil
        from pymavlink.dialects.v20 import common as mav2

        from uavcosim.mavlink.transport import check_link

        self.link = check_link(url, allow_remote=allow_remote)
        self.fmt = MavlinkFormat(fmt)
        self.url = url
        self.target = (target_system, target_component)
        self.rc_map = rc_map if rc_map is not None else RcMap()
        if rate_hz is not None and not (math.isfinite(rate_hz) and 0.0 < rate_hz <= 1000.0):
            raise ValueError(f"MAVLink command rate {rate_hz!r} Hz: must be in (0, 1000]")
        self.rate_hz = rate_hz
        self._next_command_t = -math.inf
        self.commands = 0          # command messages sent (or dropped), heartbeats not counted
        self.telemetry: dict[str, tuple[float, Any]] = {}   # type -> (monotonic wall time received, message)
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
        self.heartbeats = 0        # GCS heartbeats sent (or dropped) while streaming
        self.received = 0          # frames received and accepted
        self.rejected = 0          # frames received and refused (unsigned, wrongly signed, corrupt)
        self.autopilot: tuple[int, int] | None = None   # (system, component) of the first autopilot heartbeat
        self.link_lost_s = 0.0     # wall-clock seconds without the autopilot's heartbeat, after the first
        self.link_timeout_s = float(link_timeout_s)
        self._heard = None         # wall clock of the last autopilot heartbeat
        self._autopilot_kind: int | None = None   # its MAV_AUTOPILOT
        self._acks: dict[int, int] = {}           # command -> MAV_RESULT of the last COMMAND_ACK
        self._polled = None
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ValueError("a MAVLink 2 signing key has 32 bytes")
            sg = self._mav.signing
            sg.secret_key, sg.link_id, sg.sign_outgoing = bytes(signing_key), 0, True
            sg.timestamp = int((time.time() - 1420070400) * 100_000)   # 10 us since 2015-01-01, as the spec says
            self._mav.signing.allow_unsigned_callback = None           # unsigned frames are rejected
        # Our heartbeat goes out from a thread, so that it keeps its 1 Hz while the loop is busy elsewhere (the
        # plant's set-up and compilation, a slow replan) and the autopilot's GCS failsafe does not trip. One lock
        # covers every send, read and tlog record, so that frames and records never interleave.
        self._lock = threading.RLock()
        pack_and_send = self._mav.send

        def locked_send(msg: Any, force_mavlink1: bool = False) -> None:
            with self._lock:
                pack_and_send(msg, force_mavlink1=force_mavlink1)

        self._mav.send = locked_send
        self._stop = threading.Event()
        self._beat = threading.Thread(target=_beat, args=(weakref.ref(self), self._stop), daemon=True,
                                      name="uavcosim-mavlink-heartbeat")
        self._beat.start()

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

    def poll(self) -> int:
        """Read every frame waiting on the link (never blocks): count, record and check them; track the autopilot's
        heartbeat and the time the link is lost.

        Returns:
            The frames accepted by this call.
        """
        with self._lock:
            return self._poll()

    def _poll(self) -> int:
        from pymavlink.dialects.v20 import common as mav

        now = time.monotonic()
        got = 0
        sock = getattr(self._conn, "port", None) if self._udp else None
        while sock is not None:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:   # an ICMP "port unreachable" for a frame that went out: refused
                self.sent, self.dropped = self.sent - 1, self.dropped + 1
                continue
            except OSError:   # another error reported on the socket
                break
            if self._conn.udp_server and addr not in self._conn.clients:
                self._conn.clients.add(addr)
                self._conn.clients_last_alive[addr] = time.time()
                self._conn.last_address = addr
            try:
                msgs = self._mav.parse_buffer(data) or []
            except mav.MAVError:
                self.rejected += 1
                continue
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    self.rejected += 1
                    continue
                got += 1
                if self._tlog is not None:
                    self._tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(m.get_msgbuf()))
                kind = m.get_type()
                if kind in TELEMETRY and (m.get_srcSystem(), m.get_srcComponent()) == (self.autopilot or
                                                                                      self.target):
                    self.telemetry[kind] = (now, m)
                if kind == "COMMAND_ACK":
                    self._acks[m.command] = m.result
                if m.get_type() == "HEARTBEAT" and m.type != mav.MAV_TYPE_GCS:
                    if self.autopilot is None:
                        self.autopilot = (m.get_srcSystem(), m.get_srcComponent())
                        self._autopilot_kind = m.autopilot
                    if (m.get_srcSystem(), m.get_srcComponent()) == self.autopilot:
                        self._heard = now
        self.received += got
        if self._heard is not None and self._polled is not None:
            silent_from = max(self._heard + self.link_timeout_s, self._polled)
            if now > silent_from:
                self.link_lost_s += now - silent_from
        self._polled = now
        return got

    @property
    def link_lost(self) -> bool:
        """The autopilot was heard, and has not been for ``link_timeout_s``."""
        return self._heard is not None and time.monotonic() - self._heard > self.link_timeout_s

    def wait_heartbeat(self, timeout_s: float) -> tuple[int, int]:
        """Wait for the autopilot's HEARTBEAT (ours goes out meanwhile, from its thread), then target its ids.

        Args:
            timeout_s: how long to wait (s, wall clock).

        Returns:
            The autopilot's (system, component).

        Raises:
            SetupError: none within ``timeout_s``.
        """

        from uavcosim.errors import SetupError

        end = time.monotonic() + timeout_s
        while self.autopilot is None:
            if time.monotonic() >= end:
                raise SetupError(f"--mavlink {self.url}: no HEARTBEAT from an autopilot within {timeout_s:g} s (is "
                                 f"SITL running and sending to this link?)")
            self.poll()
            time.sleep(0.02)
        self.target = self.autopilot
        return self.autopilot

    def set_mode(self, name: str, first: Setpoint | None = None, timeout_s: float = 5.0) -> int:
        """Put the autopilot in a flight mode with ``COMMAND_LONG`` ``MAV_CMD_DO_SET_MODE`` and check its
        ``COMMAND_ACK``. Needs the autopilot's heartbeat (:meth:`wait_heartbeat`): its ``autopilot`` field says
        whose mode numbers to use (:data:`MODES`). For PX4's OFFBOARD, ``first`` is streamed at 10 Hz for 1 s
        before the command, as PX4 requires setpoints at >= 2 Hz before it enters offboard.

        Args:
            name: ``MANUAL`` (for RC override), ``GUIDED`` (ArduPlane, attitude targets) or ``OFFBOARD`` (PX4).
            first: the setpoint streamed before OFFBOARD (required for it).
            timeout_s: how long to wait for the acknowledgement (s).

        Returns:
            The custom mode number sent.

        Raises:
            SetupError: no heartbeat yet, a mode this autopilot does not have, no acknowledgement within
                ``timeout_s``, or a refusal (the ``MAV_RESULT`` is named).
        """
        from pymavlink.dialects.v20 import common as mav

        from uavcosim.errors import SetupError

        if self.autopilot is None or self._autopilot_kind is None:
            raise SetupError("--mavlink-mode: the autopilot's HEARTBEAT has not been heard (give --mavlink-wait-s)")
        table = MODES.get(self._autopilot_kind)
        if table is None or name not in table:
            known = ", ".join(sorted(table)) if table else "none"
            raise SetupError(f"--mavlink-mode {name}: not a mode of this autopilot (MAV_AUTOPILOT "
                             f"{self._autopilot_kind}; modes: {known})")
        main, sub = table[name]
        if name == "OFFBOARD":
            if first is None:
                raise SetupError("--mavlink-mode OFFBOARD: PX4 needs setpoints streaming before it enters offboard")
            for _ in range(10):
                self.send(first)
                time.sleep(0.1)
        self._acks.pop(mav.MAV_CMD_DO_SET_MODE, None)
        self._mav.command_long_send(*self.target, mav.MAV_CMD_DO_SET_MODE, 0,
                                    mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub, 0, 0, 0, 0)
        end = time.monotonic() + timeout_s
        while mav.MAV_CMD_DO_SET_MODE not in self._acks:
            if time.monotonic() >= end:
                raise SetupError(f"--mavlink-mode {name}: no COMMAND_ACK within {timeout_s:g} s")
            self.poll()
            time.sleep(0.01)
        result = self._acks[mav.MAV_CMD_DO_SET_MODE]
        if result != mav.MAV_RESULT_ACCEPTED:
            names = {v: k for k, v in vars(mav).items() if k.startswith("MAV_RESULT_") and isinstance(v, int)}
            raise SetupError(f"--mavlink-mode {name}: refused by the autopilot ({names.get(result, result)})")
        return main


    def _heartbeat_if_due(self) -> float:
        """Our HEARTBEAT, at 1 Hz of wall-clock time whatever ``--speed`` (the heartbeat thread calls this: one
        schedule for the wait, the set-up and the run).

        Returns:
            The wall-clock seconds until the next one is due.
        """
        from pymavlink.dialects.v20 import common as mav

        with self._lock:
            now = time.monotonic()
            if self._conn is not None and now - self._last_heartbeat >= HEARTBEAT_PERIOD_S:
                self._mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
                self._last_heartbeat = now
                self.heartbeats += 1
            return self._last_heartbeat + HEARTBEAT_PERIOD_S - now

    def send(self, sp: Setpoint) -> bool:
        """Read the link and send ``sp`` as the format's message when the command rate allows (:attr:`rate_hz`);
        the heartbeat has its own thread.

        Args:
            sp: this tick's commands.

        Returns:
            Whether a command message was sent (or dropped) for this tick.
        """
        self.poll()
        if self.rate_hz is not None:
            if sp.t_s < self._next_command_t - 1e-9:
                return False
            period = 1.0 / self.rate_hz   # a fixed schedule (50 Hz ticks, 20 Hz commands: every 2.5 ticks)
            nxt = self._next_command_t + period
            self._next_command_t = nxt if math.isfinite(nxt) and nxt > sp.t_s - 1e-9 else sp.t_s + period
        self.commands += 1
        roll, pitch, yaw, thr = normalised_controls(sp)
        ts, tc = self.target
        if self.fmt is MavlinkFormat.ATTITUDE:
            q = euler_to_quaternion(sp.roll_ref_rad, 0.0, sp.yaw_ref_rad)
            self._mav.set_attitude_target_send(int(sp.t_s * 1000), ts, tc, attitude_type_mask(self._autopilot_kind),
                                               q, 0.0, 0.0, 0.0, thr)
        elif self.fmt is MavlinkFormat.ACTUATORS:
            self._mav.set_actuator_control_target_send(int(sp.t_s * 1e6), 0, ts, tc,
                                                       [roll, pitch, yaw, thr, 0.0, 0.0, 0.0, 0.0])
        else:
            self._mav.rc_channels_override_send(ts, tc, *self.rc_map.channels(roll, pitch, yaw, thr))
        return True

    def close(self) -> None:
        """Stop the heartbeat and close the link (idempotent)."""
        stop = getattr(self, "_stop", None)
        if stop is not None:
            stop.set()
            if self._beat is not threading.current_thread():
                self._beat.join(timeout=2.0)
        lock = getattr(self, "_lock", None)
        with lock if lock is not None else contextlib.nullcontext():
            conn, self._conn = getattr(self, "_conn", None), None
        if conn is not None:
            conn.close()

    def __enter__(self) -> MavlinkShim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
