"""A pymavlink peer on 127.0.0.1 that plays an autopilot's link for the tests.

It sends HEARTBEATs (a fixed-wing ArduPilot or PX4, system 7, component 1) to whoever talks to it, signs them when
given a key, acknowledges (or refuses) DO_SET_MODE, and keeps and checks every frame it receives. Real UDP sockets on
loopback; a daemon thread that stops with :meth:`Peer.close`."""

from __future__ import annotations

import socket
import threading
import time

from pymavlink.dialects.v20 import common as mav


class Peer:
    def __init__(self, *, key: bytes | None = None, heartbeat_hz: float = 10.0, stop_heartbeat_after_s: float | None
                 = None, system: int = 7, component: int = 1, autopilot: int = mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                 refuse_modes: bool = False, keep_times: bool = False):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.02)
        self.port = self.sock.getsockname()[1]
        self.gcs: tuple[str, int] | None = None
        self.mav = mav.MAVLink(self, srcSystem=system, srcComponent=component)
        if key is not None:
            self.mav.signing.secret_key, self.mav.signing.sign_outgoing = key, True
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        self.rx = mav.MAVLink(None)   # checks what it receives with the same key
        if key is not None:
            self.rx.signing.secret_key = key
            self.rx.signing.timestamp = self.mav.signing.timestamp
        self.received: list = []
        self.times: list[float] = []   # wall clock (monotonic) of each frame received, with keep_times
        self.bad = 0
        self.heartbeat_hz, self.stop_after = heartbeat_hz, stop_heartbeat_after_s
        del keep_times   # the times are always kept
        self.autopilot, self.refuse_modes, self.custom_mode = autopilot, refuse_modes, 0
        self._run = True
        self.t0 = time.monotonic()
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def write(self, buf: bytes) -> None:
        if self.gcs is not None:
            self.sock.sendto(buf, self.gcs)

    def send_raw(self, buf: bytes) -> None:
        """Inject a frame as it is (an unsigned or wrongly signed one)."""
        self.write(buf)

    def _loop(self) -> None:
        last = 0.0
        while self._run:
            try:
                data, addr = self.sock.recvfrom(65535)
                self.gcs = addr
                for m in self.rx.parse_buffer(data) or []:
                    if m.get_type() == "BAD_DATA":
                        self.bad += 1
                    else:
                        self.received.append(m)
                        self.times.append(time.monotonic())
                        if m.get_type() == "COMMAND_LONG" and m.command == mav.MAV_CMD_DO_SET_MODE:
                            ok = not self.refuse_modes
                            if ok:
                                self.custom_mode = int(m.param2)
                            self.mav.command_ack_send(m.command, mav.MAV_RESULT_ACCEPTED if ok else
                                                      mav.MAV_RESULT_DENIED)
            except (TimeoutError, BlockingIOError):
                pass
            now = time.monotonic()
            beating = self.stop_after is None or now - self.t0 < self.stop_after
            if beating and self.gcs is not None and now - last >= 1.0 / self.heartbeat_hz:
                self.mav.heartbeat_send(mav.MAV_TYPE_FIXED_WING, self.autopilot, 0, self.custom_mode,
                                        mav.MAV_STATE_ACTIVE)
                last = now

    def close(self) -> None:
        self._run = False
        self.thread.join(timeout=5)
        self.sock.close()


class SimPeer(Peer):
    """The peer as an autopilot with a simulator: it integrates the simplified plant (``SimplifiedPlant``) from what
    it receives and answers with telemetry, as SITL does.

    - ``rc-override`` / ``actuators``: the surfaces go straight to the plant (a MANUAL passthrough); the PWM is read
      back through the same :class:`~uavcosim.mavlink.shim.RcMap`.
    - ``attitude``: its own attitude loop (the project's PBC, on the target's angles only) flies the
      ``SET_ATTITUDE_TARGET`` roll and yaw.

    The simulator holds the start until the first command arrives, then runs at ``speed`` x the wall clock (its
    ``--speedup``), with ATTITUDE at ``attitude_hz`` and GLOBAL_POSITION_INT at ``position_hz`` of simulated time.
    ``stop_telemetry_after_s`` (simulated) silences the telemetry and the heartbeat (a lost link).
    ``no_fix_for_s`` (wall clock from the peer's start; ``math.inf``: never) sends GLOBAL_POSITION_INT at
    latitude and longitude 0, as ArduPilot does before its GPS has a fix."""

    def __init__(self, sc, *, fmt: str = "rc-override", speed: float = 1.0, attitude_hz: float = 25.0,
                 position_hz: float = 10.0, start_offset_m: float = 0.0, stop_telemetry_after_s: float | None = None,
                 no_fix_for_s: float = 0.0,
                 rc_map=None, **kw):
        import math

        from uavcosim.control.pbc import PBCController
        from uavcosim.mavlink.shim import RcMap
        from uavcosim.plants.base import InitialCondition
        from uavcosim.plants.geo import LocalTangentPlane
        from uavcosim.plants.registry import limits_of
        from uavcosim.plants.simplified import SimplifiedPlant

        self.sc, self.fmt, self.speed = sc, fmt, float(speed)
        self.limits = limits_of(sc)
        self.plane = LocalTangentPlane(sc.plant.origin_lat_deg, sc.plant.origin_lon_deg)
        self.plant = SimplifiedPlant(rate_hz=200.0, limits=self.limits)
        self.state = self.plant.reset(InitialCondition(sc.uav.position_m[0] + start_offset_m, sc.uav.position_m[1],
                                                       sc.uav.heading_rad, sc.uav.speed_mps, sc.uav.altitude_m))
        self.pbc = PBCController(sc.controller, self.limits)
        from uavcosim.control.pbc import Measurement
        from uavcosim.planner.flatness import RefSample
        from uavcosim.plants.base import Command

        warm = SimplifiedPlant(rate_hz=200.0, limits=self.limits)   # compile before the clock runs
        ws = warm.reset(InitialCondition(0.0, 0.0, 0.0, sc.uav.speed_mps, sc.uav.altitude_m))
        warm.step(Command(0.0, 0.0), 0.005)
        self.pbc.command(Measurement(0.0, 0.0, 0.0, 0.0), RefSample(0.0, 0, 0, 0, 0, 0, 0, 0, 0),
                         warm.model_terms(ws))
        self.rc_map = rc_map or RcMap()
        self.surfaces = (0.0, 0.0)       # aileron, rudder (rad) applied
        self.target = None               # (roll, yaw) of the last attitude target
        self.target_rates = (0.0, 0.0)   # an angle-only target: no rate feed-forward, as ArduPlane takes it
        self.t_sim = 0.0
        self.running_since: float | None = None   # wall clock of the first command
        self.applied: list[tuple[float, float, float]] = []   # (t_sim, aileron, rudder) of each command received
        self.att_period, self.pos_period = 1.0 / attitude_hz, 1.0 / position_hz
        self._next_att = self._next_pos = 0.0
        self.stop_telemetry_after_s = stop_telemetry_after_s
        self.no_fix_for_s = float(no_fix_for_s)
        self._math = math
        import gc

        gc.collect()
        gc.freeze()   # the test process's older objects out of the collector's way: no 50 ms pauses at --speed 20
        super().__init__(**kw)
        self.sock.settimeout(0.0005)
        self.silent = False
        self._idle_sent = 0.0

    def _command(self, m) -> None:
        import math

        kind = m.get_type()
        if kind == "RC_CHANNELS_OVERRIDE" and self.fmt == "rc-override":
            chans = [m.chan1_raw, m.chan2_raw, m.chan3_raw, m.chan4_raw, m.chan5_raw, m.chan6_raw, m.chan7_raw,
                     m.chan8_raw]
            roll, _pitch, yaw, _thr = self.rc_map.controls(chans)
        elif kind == "SET_ACTUATOR_CONTROL_TARGET" and self.fmt == "actuators":
            roll, yaw = m.controls[0], m.controls[2]
        elif kind == "SET_ATTITUDE_TARGET" and self.fmt == "attitude":
            w, x, y, z = m.q
            roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
            yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
            self.target = (roll, yaw)
            self._started()
            return
        else:
            return
        self.surfaces = (roll * self.limits.max_aileron_rad, -yaw * self.limits.max_rudder_rad)
        self.applied.append((self.t_sim, *self.surfaces))
        self._started()

    def _started(self) -> None:
        if self.running_since is None:
            self.running_since = time.monotonic()

    def _autopilot(self):
        """The surfaces this tick: the passthrough's, or the attitude loop's for the target."""
        from uavcosim.control.pbc import Measurement
        from uavcosim.planner.flatness import RefSample

        if self.fmt != "attitude" or self.target is None:
            return self.surfaces
        s = self.state
        ref = RefSample(self.t_sim, 0.0, 0.0, self.target[1], self.target_rates[1], 0.0, self.target[0],
                        self.target_rates[0], 0.0)
        yaw_ref = s.yaw_rad + self._math.remainder(self.target[1] - s.yaw_rad, 2 * self._math.pi)
        ref = ref._replace(yaw_rad=yaw_ref)
        out = self.pbc.command(Measurement(s.roll_rad, s.roll_rate_rps, s.yaw_rad, s.yaw_rate_rps), ref,
                               self.plant.model_terms(s))
        return out.aileron_rad, out.rudder_rad

    def _telemetry(self) -> None:
        import math

        if self.gcs is None:
            return
        if self.stop_telemetry_after_s is not None and self.t_sim >= self.stop_telemetry_after_s:
            self.silent = True   # the autopilot is gone: no telemetry, no heartbeat, no simulation
            self.running_since = None
            return
        s = self.state
        if self.t_sim >= self._next_att:
            p = s.roll_rate_rps
            q = math.sin(s.roll_rad) * s.yaw_rate_rps
            r = math.cos(s.roll_rad) * s.yaw_rate_rps
            self.mav.attitude_send(int(self.t_sim * 1000), s.roll_rad, 0.0, s.yaw_rad, p, q, r)
            self._next_att += self.att_period
        if self.t_sim >= self._next_pos:
            lat, lon = self.plane.to_geodetic(s.x_m, s.y_m)
            if time.monotonic() - self.t0 < self.no_fix_for_s:
                lat = lon = 0.0   # no GPS fix yet: ArduPilot reports 0, 0
            vn, ve = s.speed_mps * math.cos(s.course_rad), s.speed_mps * math.sin(s.course_rad)
            self.mav.global_position_int_send(int(self.t_sim * 1000), int(round(math.degrees(lat) * 1e7)),
                                              int(round(math.degrees(lon) * 1e7)), int(round(s.altitude_m * 1000)),
                                              int(round(s.altitude_m * 1000)), int(round(vn * 100)),
                                              int(round(ve * 100)), 0, int(math.degrees(s.yaw_rad) % 360 * 100))
            self._next_pos += self.pos_period

    def _loop(self) -> None:
        from uavcosim.plants.base import Command

        last = 0.0
        h = 0.02   # the simulator's frame: 4 RK4 substeps of the 200 Hz plant, the commands held over it
        while self._run:
            try:
                while True:
                    data, addr = self.sock.recvfrom(65535)
                    self.gcs = addr
                    for m in self.rx.parse_buffer(data) or []:
                        if m.get_type() == "BAD_DATA":
                            self.bad += 1
                            continue
                        self.received.append(m)
                        self.times.append(time.monotonic())
                        if m.get_type() == "COMMAND_LONG" and m.command == mav.MAV_CMD_DO_SET_MODE:
                            self.custom_mode = int(m.param2)
                            self.mav.command_ack_send(m.command, mav.MAV_RESULT_ACCEPTED)
                        self._command(m)
                    self.sock.settimeout(0.0)
            except (TimeoutError, BlockingIOError):
                pass
            self.sock.settimeout(0.0005)
            now = time.monotonic()
            if self.running_since is not None:
                goal = (now - self.running_since) * self.speed
                while self.t_sim + h <= goal + 1e-12:
                    da, dr = self._autopilot()
                    self.state = self.plant.step(Command(da, dr), h)
                    self.t_sim += h
                    self._telemetry()
            elif not self.silent and now - self._idle_sent >= 0.02:   # before the first command: the start, 50 Hz
                self._next_att = self._next_pos = 0.0
                self._telemetry()
                self._idle_sent = now
            if not self.silent and self.gcs is not None and now - last >= 1.0 / self.heartbeat_hz:
                self.mav.heartbeat_send(mav.MAV_TYPE_FIXED_WING, self.autopilot, 0, self.custom_mode,
                                        mav.MAV_STATE_ACTIVE)
                last = now
