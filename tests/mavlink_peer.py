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
