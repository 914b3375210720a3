"""MAVLink shim: messages on a real loopback UDP socket, decoded by pymavlink, carry the commands."""

from __future__ import annotations

import dataclasses
import math
import socket

import pytest
from pymavlink.dialects.v20 import common as mav

from uavcosim.mavlink.shim import MavlinkFormat, MavlinkShim, Setpoint, euler_to_quaternion, pwm

SP = Setpoint(t_s=2.5, aileron_rad=math.radians(12.5), rudder_rad=math.radians(-15.0), elevator_rad=math.radians(-5),
              throttle=0.4, max_aileron_rad=math.radians(25), max_rudder_rad=math.radians(30),
              max_elevator_rad=math.radians(25), roll_ref_rad=math.radians(20), yaw_ref_rad=math.radians(90))


def _receive(fmt):
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(5)
    port = rx.getsockname()[1]
    parser = mav.MAVLink(None)
    msgs = []
    with MavlinkShim(f"udpout:127.0.0.1:{port}", fmt) as shim:
        shim.send(SP)
        while len(msgs) < 2:
            data, _ = rx.recvfrom(4096)
            msgs += parser.parse_buffer(data) or []
    rx.close()
    return {m.get_type(): m for m in msgs}


def test_attitude_target_carries_the_reference():
    m = _receive(MavlinkFormat.ATTITUDE)
    assert "HEARTBEAT" in m
    a = m["SET_ATTITUDE_TARGET"]
    assert a.time_boot_ms == 2500 and a.thrust == pytest.approx(0.4)
    w, x, y, z = a.q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert math.degrees(roll) == pytest.approx(20, abs=1e-3)
    assert math.degrees(yaw) == pytest.approx(90, abs=1e-3)


def test_actuator_controls_are_normalised_with_signs():
    c = _receive(MavlinkFormat.ACTUATORS)["SET_ACTUATOR_CONTROL_TARGET"].controls
    assert c[0] == pytest.approx(0.5)    # +12.5 of 25 deg aileron: half right roll
    assert c[1] == pytest.approx(0.2)    # -5 deg elevator (trailing edge up): nose up
    assert c[2] == pytest.approx(0.5)    # -15 deg book rudder (nose right): half right yaw
    assert c[3] == pytest.approx(0.4)


def test_rc_override_pwm():
    r = _receive(MavlinkFormat.RC_OVERRIDE)["RC_CHANNELS_OVERRIDE"]
    assert (r.chan1_raw, r.chan2_raw, r.chan3_raw, r.chan4_raw) == (1700, 1580, 1420, 1700)
    assert pwm(5.0) == 1900 and pwm(-5.0) == 1100


def _rot(q):
    w, x, y, z = q
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def _zyx(roll, pitch, yaw):
    """Body-to-NED rotation R = Rz(yaw) Ry(pitch) Rx(roll), written out element by element."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw),
                              math.sin(yaw))
    return [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr]]


@pytest.mark.parametrize("angles", [(0.3, -0.2, 2.0), (-1.2, 0.7, -2.9), (0.0, 0.0, math.pi / 2)])
def test_quaternion_is_the_zyx_rotation(angles):
    q = euler_to_quaternion(*angles)
    assert sum(v * v for v in q) == pytest.approx(1.0)
    for row_q, row_e in zip(_rot(q), _zyx(*angles), strict=True):
        assert row_q == pytest.approx(row_e, abs=1e-12)
    # a pure 90-deg yaw: (cos 45, 0, 0, sin 45); a pure 90-deg roll: (cos 45, sin 45, 0, 0)
    assert euler_to_quaternion(0.0, 0.0, math.pi / 2) == pytest.approx((math.sqrt(0.5), 0, 0, math.sqrt(0.5)))
    assert euler_to_quaternion(math.pi / 2, 0.0, 0.0) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5), 0, 0))


def test_bad_url_is_value_error():
    with pytest.raises(ValueError, match="MAVLink URL"):
        MavlinkShim("tcp:127.0.0.1:1")  # nothing listens: connection refused


# --------------------------------------------------------------------------- the link: what may be opened


def _cli_run(tmp_path, *extra, timeout=120):
    import os
    import subprocess
    import sys

    sc = tmp_path / "short.toml"
    if not sc.exists():
        sc.write_text(open("uavcosim/scenarios/case1_static.toml").read().replace("duration_s = 160.0",
                                                                                 "duration_s = 2.0"))
    return subprocess.run([sys.executable, "-m", "uavcosim", "run", str(sc), "--plant", "simplified", "--out",
                           str(tmp_path / "o"), "--no-plots", "--quiet", *extra], capture_output=True, text=True,
                          timeout=timeout, env=dict(os.environ, MPLBACKEND="Agg"))


def _victims(tmp_path):
    """A file pymavlink would truncate into a log, and a script under a /bin/ directory that it would run (which
    would create ``marker``): (victim, evil, marker)."""
    victim = tmp_path / "victim.toml"
    victim.write_text("name = 'precious'\n")
    (tmp_path / "bin").mkdir()
    marker = tmp_path / "ran"
    evil = tmp_path / "bin" / "evil"
    evil.write_text(f"#!/bin/sh\ntouch {marker}\n")
    evil.chmod(0o755)
    return victim, evil, marker


def test_every_refused_link_is_exit_2_one_line_and_touches_no_file(tmp_path):
    """A file path (which pymavlink would truncate into a log), a path with /bin/ (which it would run), a new .tlog
    path (which it would take for a serial port), other schemes, bad ports, a missing device, a remote host
    without --mavlink-allow-remote and the wildcard address: each is refused before anything is opened."""
    victim, evil, marker = _victims(tmp_path)
    refused = [str(victim), str(evil), str(tmp_path / "new.tlog"), "file:" + str(victim), "http://127.0.0.1:80",
               "udpout:127.0.0.1:0", "udpout:127.0.0.1:99999", "udpout:127.0.0.1", "tcp:localhost:x",
               "udpout:203.0.113.7:14550", "udpin:0.0.0.0:14550", "tcpin:[::]:5760", "/dev/no-such-tty",
               "/dev/../etc/passwd", "COM0", ""]
    before = sorted(p.name for p in tmp_path.iterdir())
    for url in refused:
        r = _cli_run(tmp_path, "--mavlink", url)
        assert r.returncode == 2, (url, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and "--mavlink" in r.stderr, (url, r.stderr)
    assert victim.read_text() == "name = 'precious'\n"
    assert not marker.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == before + [] or \
        sorted(p.name for p in tmp_path.iterdir()) == sorted(before + ["short.toml"])


def test_the_shim_itself_refuses_a_file_or_program_path_and_touches_nothing(tmp_path):
    """The API checks the URL too (the CLI's flags are checked before, so a script or a notebook is what this
    guards): a file path, a /bin/ program and a new .tlog path are a UsageError before pymavlink sees them."""
    from uavcosim.errors import UsageError

    victim, evil, marker = _victims(tmp_path)
    for url in (str(victim), str(evil), str(tmp_path / "new.tlog")):
        with pytest.raises(UsageError):
            MavlinkShim(url)
    assert victim.read_text() == "name = 'precious'\n" and not marker.exists()
    assert not (tmp_path / "new.tlog").exists()


def test_check_link_admits_the_documented_forms():
    from uavcosim.errors import UsageError
    from uavcosim.mavlink.transport import check_link

    for url in ("udpout:127.0.0.1:14550", "udpin:127.0.0.1:14550", "udp:localhost:14550", "tcp:127.0.0.1:5760",
                "tcpin:[::1]:5760", "udpout:127.8.9.10:1", "COM3", "COM12,57600", "/dev/null"):
        assert check_link(url).url == url
    link = check_link("udpout:203.0.113.7:14550", allow_remote=True)
    assert (link.kind, link.host, link.port) == ("udpout", "203.0.113.7", 14550)
    assert check_link("udpin:0.0.0.0:14550", allow_remote=True).kind == "udpin"
    with pytest.raises(UsageError, match="--mavlink-allow-remote"):
        check_link("udpout:203.0.113.7:14550")


def test_frames_are_mavlink2_whatever_pymavlinks_default(monkeypatch):
    """pymavlink picks MAVLink 1 unless MAVLINK20 is set when it is imported: the shim packs with the v20 dialect
    itself, so every datagram starts with the MAVLink 2 magic 0xFD."""
    monkeypatch.delenv("MAVLINK20", raising=False)
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(5)
    with MavlinkShim(f"udpout:127.0.0.1:{rx.getsockname()[1]}", MavlinkFormat.RC_OVERRIDE) as shim:
        for k in range(3):
            shim.send(dataclasses.replace(SP, t_s=k * 1.0))
        frames = [rx.recvfrom(4096)[0] for _ in range(4)]   # a heartbeat (1 Hz of wall clock) and 3 overrides
    rx.close()
    assert all(f[0] == 0xFD for f in frames), [hex(f[0]) for f in frames]
    assert (shim.sent, shim.dropped, shim.heartbeats) == (4, 0, 1)


def test_with_no_peer_the_run_completes_and_counts_what_was_dropped(tmp_path):
    """udpin with nobody connected: nowhere to send, every frame dropped, the run completes; udpout to a closed
    loopback port: refused (ICMP) and counted. sent + dropped is every frame: 100 commands and the heartbeats."""
    for scheme in ("udpin", "udpout"):
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind(("127.0.0.1", 0))
        url = f"{scheme}:127.0.0.1:{probe.getsockname()[1]}"
        probe.close()   # a free port: nobody listens or sends there
        r = _cli_run(tmp_path, "--mavlink", url, "--speed", "4")
        assert r.returncode == 1, r.stderr   # 2 s: a timeout, outputs written
        s = __import__("json").loads((tmp_path / "o" / "summary.json").read_text())
        frames = s["mavlink_sent"] + s["mavlink_dropped"]
        assert 101 <= frames <= 103, s   # 100 commands and 1 heartbeat a second of the ~0.5 s run
        assert s["mavlink_dropped"] >= (frames if url.startswith("udpin") else 1), s


def test_a_mavlink_run_is_paced_to_the_wall_clock_times_speed(tmp_path):
    """With --mavlink the loop is paced to wall-clock time x --speed: 2 s of commands at --speed 2 take about a
    second to arrive, at about one per 10 ms."""
    import time as _time

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.2)
    port = rx.getsockname()[1]
    import subprocess
    import sys

    sc = tmp_path / "short.toml"
    sc.write_text(open("uavcosim/scenarios/case1_static.toml").read().replace("duration_s = 160.0",
                                                                             "duration_s = 2.0"))
    proc = subprocess.Popen([sys.executable, "-m", "uavcosim", "run", str(sc), "--plant", "simplified", "--out",
                             str(tmp_path / "o"), "--no-plots", "--quiet", "--mavlink", f"udpout:127.0.0.1:{port}",
                             "--mavlink-format", "actuators", "--speed", "2"])
    parser, got = mav.MAVLink(None), []
    deadline = _time.monotonic() + 120
    while _time.monotonic() < deadline and (proc.poll() is None or got == [] or len(got) < 100):
        try:
            data, _ = rx.recvfrom(4096)
        except TimeoutError:
            if proc.poll() is not None:
                break
            continue
        now = _time.monotonic()
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET":
                got.append((m.time_usec * 1e-6, now))
    proc.wait(timeout=60)
    rx.close()
    assert len(got) == 100
    # unpaced, the 100 commands go out within a few milliseconds; paced at --speed 2 they span about 1 s (the first
    # may come late, after the first plan, and the loop then catches up: a loaded machine only shortens the span
    # by that delay)
    span = got[-1][1] - got[0][1]
    gaps = sorted(b[1] - a[1] for a, b in zip(got, got[1:], strict=False))
    assert span >= 0.5 * (got[-1][0] - got[0][0]) / 2.0, span
    assert gaps[len(gaps) // 2] >= 0.5 * 0.02 / 2.0, gaps[len(gaps) // 2]   # median gap: half the 10 ms period


def test_the_tlog_reads_back_with_pymavlink_and_holds_the_commands_of_the_timeseries(tmp_path):
    """By default the run directory gets mavlink.tlog: pymavlink's reader and mavlogdump read it, its timestamps do
    not go back, and its actuator targets are the logged deflections normalised by their limits."""
    import csv
    import subprocess
    import sys

    from pymavlink import mavutil

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    r = _cli_run(tmp_path, "--mavlink", f"udpout:127.0.0.1:{rx.getsockname()[1]}", "--mavlink-format", "actuators",
                 "--speed", "8")
    rx.close()
    assert r.returncode == 1, r.stderr
    tlog = tmp_path / "o" / "mavlink.tlog"
    m = mavutil.mavlink_connection(str(tlog))
    msgs, stamps = [], []
    while (msg := m.recv_match()) is not None:
        msgs.append(msg)
        stamps.append(msg._timestamp)
    assert stamps == sorted(stamps) and stamps[-1] - stamps[0] > 0.1
    acts = [x for x in msgs if x.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]
    heartbeats = sum(x.get_type() == "HEARTBEAT" for x in msgs)
    assert len(acts) == 100 and heartbeats >= 1 and len(msgs) == 100 + heartbeats
    rows = list(csv.DictReader((tmp_path / "o" / "timeseries.csv").open()))
    for a, row in zip(acts, rows, strict=False):
        assert a.time_usec == round(float(row["t_s"]) * 1e6)
        assert a.controls[0] == pytest.approx(float(row["aileron_deg"]) / 25.0, abs=1e-6)
        assert a.controls[2] == pytest.approx(-float(row["rudder_deg"]) / 30.0, abs=1e-6)
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "HEARTBEAT", str(tlog)],
                          capture_output=True, text=True, timeout=60)
    assert dump.returncode == 0 and dump.stdout.count("HEARTBEAT") == heartbeats, (dump.stdout, dump.stderr)


def test_tlog_refuses_to_overwrite_unless_forced(tmp_path):
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    url = f"udpout:127.0.0.1:{rx.getsockname()[1]}"
    kept = tmp_path / "kept.tlog"
    kept.write_bytes(b"mine")
    r = _cli_run(tmp_path, "--mavlink", url, "--tlog", str(kept), "--speed", "8")
    assert r.returncode == 2 and "--force" in r.stderr and kept.read_bytes() == b"mine", r.stderr
    assert _cli_run(tmp_path, "--tlog", str(tmp_path / "x.tlog")).returncode == 2   # no --mavlink
    r = _cli_run(tmp_path, "--mavlink", url, "--tlog", str(kept), "--force", "--speed", "8")
    rx.close()
    assert r.returncode == 1, r.stderr
    assert kept.stat().st_size > 100 * 20 and not (tmp_path / "o" / "mavlink.tlog").exists()
    assert not (tmp_path / "x.tlog").exists()


# --------------------------------------------------------------------------- two ways: heartbeat, signing, link loss


def test_the_run_waits_for_the_autopilots_heartbeat_and_targets_its_ids(tmp_path):
    from tests.mavlink_peer import Peer

    peer = Peer()
    try:
        r = _cli_run(tmp_path, "--mavlink", f"udpout:127.0.0.1:{peer.port}", "--mavlink-format", "rc-override",
                     "--mavlink-wait-s", "10", "--speed", "4")
    finally:
        peer.close()
    assert r.returncode == 1, r.stderr   # 2 s: a timeout, outputs written
    ovr = [m for m in peer.received if m.get_type() == "RC_CHANNELS_OVERRIDE"]
    assert len(ovr) == 100 and {(m.target_system, m.target_component) for m in ovr} == {(7, 1)}
    s = __import__("json").loads((tmp_path / "o" / "summary.json").read_text())
    assert s["mavlink_received"] >= 3 and s["mavlink_rejected"] == 0 and s["mavlink_link_lost_s"] == 0.0, s


def test_no_heartbeat_within_the_timeout_is_a_clear_error_and_writes_nothing(tmp_path):
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    r = _cli_run(tmp_path, "--mavlink", f"udpout:127.0.0.1:{port}", "--mavlink-wait-s", "0.5",
                 "--tlog", str(tmp_path / "t.tlog"))
    probe.close()
    assert r.returncode == 2 and "no HEARTBEAT" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "o").exists() and not (tmp_path / "t.tlog").exists()


def test_signing_both_ways_and_injections_rejected_and_counted():
    """With the same key on both sides every frame of ours verifies at the peer and the peer's are accepted; unsigned
    frames and frames signed with another key, injected into the link, are rejected and counted."""
    import hashlib

    key = hashlib.sha256(b"correct horse battery staple").digest()
    other = mav.MAVLink(None, srcSystem=7, srcComponent=1)
    other.signing.secret_key, other.signing.sign_outgoing = hashlib.sha256(b"wrong").digest(), True
    other.signing.timestamp = 10**12
    unsigned = mav.MAVLink(None, srcSystem=7, srcComponent=1)
    hb = (mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, mav.MAV_STATE_ACTIVE)
    frames = [unsigned.heartbeat_encode(*hb).pack(unsigned) for _ in range(3)] + \
             [other.heartbeat_encode(*hb).pack(other) for _ in range(2)]
    from tests.mavlink_peer import Peer
    from uavcosim import simulate
    from uavcosim.scenario import load_scenario, replace

    sc = replace(load_scenario("uavcosim/scenarios/case1_static.toml"), duration_s=2.0)
    peer = Peer(key=key)
    try:
        shim = MavlinkShim(f"udpout:127.0.0.1:{peer.port}", MavlinkFormat.ATTITUDE, signing_key=key)
        shim.wait_heartbeat(10.0)
        for f in frames:
            peer.send_raw(f)
        s = simulate(sc, plant="simplified", progress=False, mavlink=shim, realtime=True, speed=4.0).summary
        shim.close()
    finally:
        peer.close()
    assert peer.bad == 0 and sum(m.get_type() == "SET_ATTITUDE_TARGET" for m in peer.received) == 100
    assert s.mavlink_rejected == 5 and s.mavlink_received >= 3, s


def test_link_loss_mid_run_is_reported():
    from tests.mavlink_peer import Peer
    from uavcosim import simulate
    from uavcosim.scenario import load_scenario, replace

    sc = replace(load_scenario("uavcosim/scenarios/case1_static.toml"), duration_s=3.0)
    peer = Peer(stop_heartbeat_after_s=0.5)
    try:
        shim = MavlinkShim(f"udpout:127.0.0.1:{peer.port}", MavlinkFormat.ATTITUDE, link_timeout_s=0.5)
        shim.wait_heartbeat(10.0)
        s = simulate(sc, plant="simplified", progress=False, mavlink=shim, realtime=True, speed=1.0).summary
        shim.close()
    finally:
        peer.close()
    # heartbeats stop 0.5 s after the peer started; lost 0.5 s later; the 3 s run goes on: about 2 s lost
    assert 1.0 < s.mavlink_link_lost_s < 3.0, s.mavlink_link_lost_s


def test_signing_keys_come_from_a_file_as_mavproxy_makes_them(tmp_path):
    import hashlib

    from uavcosim.errors import UsageError
    from uavcosim.mavlink.shim import signing_key_from_file

    raw = bytes(range(32))
    (tmp_path / "raw.key").write_bytes(raw)
    (tmp_path / "pass.key").write_text("correct horse battery staple\n")
    (tmp_path / "empty.key").write_text("  \n")
    assert signing_key_from_file(tmp_path / "raw.key") == raw
    assert signing_key_from_file(tmp_path / "pass.key") == hashlib.sha256(b"correct horse battery staple").digest()
    for bad in ("empty.key", "missing.key"):
        with pytest.raises(UsageError, match="--mavlink-signing-key"):
            signing_key_from_file(tmp_path / bad)
    r = _cli_run(tmp_path, "--mavlink", "udpout:127.0.0.1:14550", "--mavlink-signing-key", str(tmp_path / "nope"))
    assert r.returncode == 2 and "--mavlink-signing-key" in r.stderr, r.stderr
    r = _cli_run(tmp_path, "--mavlink-signing-key", str(tmp_path / "raw.key"))
    assert r.returncode == 2 and "give it with --mavlink" in r.stderr, r.stderr


@pytest.mark.parametrize(("autopilot", "mode", "number", "fmt"), [(3, "GUIDED", 15, "attitude"),
                                                                  (3, "MANUAL", 0, "rc-override"),
                                                                  (12, "OFFBOARD", 6, "attitude")])
def test_the_mode_is_set_and_acknowledged_before_flying(tmp_path, autopilot, mode, number, fmt):
    """DO_SET_MODE with the autopilot's own mode numbers (ArduPlane's, PX4's main modes), its COMMAND_ACK waited
    for; PX4's OFFBOARD only after setpoints have streamed at 10 Hz (it needs >= 2 Hz)."""
    from tests.mavlink_peer import Peer

    peer = Peer(autopilot=autopilot)
    try:
        r = _cli_run(tmp_path, "--mavlink", f"udpout:127.0.0.1:{peer.port}", "--mavlink-format", fmt,
                     "--mavlink-wait-s", "10", "--mavlink-mode", mode, "--speed", "8")
    finally:
        peer.close()
    assert r.returncode == 1, r.stderr
    kinds = [m.get_type() for m in peer.received]
    cmd = [m for m in peer.received if m.get_type() == "COMMAND_LONG"]
    assert len(cmd) == 1 and cmd[0].command == 176 and cmd[0].param1 == 1 and cmd[0].param2 == number
    assert (cmd[0].target_system, cmd[0].target_component) == (7, 1) and peer.custom_mode == number
    before = kinds[:kinds.index("COMMAND_LONG")]
    if mode == "OFFBOARD":
        assert before.count("SET_ATTITUDE_TARGET") >= 5
    else:
        assert "SET_ATTITUDE_TARGET" not in before and "RC_CHANNELS_OVERRIDE" not in before


def test_a_refused_or_unknown_mode_is_a_clear_error(tmp_path):
    from tests.mavlink_peer import Peer

    for kwargs, mode, words in (({"refuse_modes": True}, "GUIDED", "MAV_RESULT_DENIED"),
                                ({"autopilot": 12}, "GUIDED", "not a mode of this autopilot")):
        peer = Peer(**kwargs)
        try:
            r = _cli_run(tmp_path, "--mavlink", f"udpout:127.0.0.1:{peer.port}", "--mavlink-wait-s", "10",
                         "--mavlink-mode", mode)
        finally:
            peer.close()
        assert r.returncode == 2 and words in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert not (tmp_path / "o").exists()
    r = _cli_run(tmp_path, "--mavlink", "udpout:127.0.0.1:14550", "--mavlink-mode", "MANUAL")
    assert r.returncode == 2 and "--mavlink-wait-s" in r.stderr, r.stderr


@pytest.mark.parametrize("rate_hz, expect_hz", [(None, 50.0), (20.0, 20.0)])
def test_heartbeats_and_commands_go_out_at_their_wall_clock_rates(rate_hz, expect_hz):
    """At --speed 1: our HEARTBEAT at 1 Hz of wall clock (each gap 1.0 s, +10 % for a late tick), the attitude
    targets at the configured rate (--mavlink-rate-hz; by default the 50 Hz control rate), the count over the run's
    wall time within 10 %."""
    from tests.mavlink_peer import Peer
    from uavcosim import simulate
    from uavcosim.scenario import load_scenario, replace

    sc = replace(load_scenario("uavcosim/scenarios/case1_static.toml"), duration_s=3.5)
    peer = Peer(keep_times=True)
    try:
        shim = MavlinkShim(f"udpout:127.0.0.1:{peer.port}", MavlinkFormat.ATTITUDE, rate_hz=rate_hz)
        shim.wait_heartbeat(10.0)
        simulate(sc, plant="simplified", progress=False, mavlink=shim, realtime=True, speed=1.0)
        shim.close()
    finally:
        peer.close()
    hb = [t for m, t in zip(peer.received, peer.times, strict=True) if m.get_type() == "HEARTBEAT"]
    gaps = [b - a for a, b in zip(hb, hb[1:], strict=False)]
    assert len(hb) >= 4 and all(0.98 <= g <= 1.1 for g in gaps), gaps
    att = [t for m, t in zip(peer.received, peer.times, strict=True) if m.get_type() == "SET_ATTITUDE_TARGET"]
    rate = (len(att) - 1) / (att[-1] - att[0])
    assert 0.9 * expect_hz <= rate <= 1.1 * expect_hz, rate


def test_our_heartbeat_keeps_its_rate_while_the_loop_is_busy_elsewhere():
    """The GCS heartbeat comes from its own thread: while the caller sends nothing (a plant being set up and
    compiled, a slow replan) it still goes out once a second, so the autopilot's GCS failsafe does not trip; closing
    the shim stops it."""
    import time as _time

    from tests.mavlink_peer import Peer

    peer = Peer(keep_times=True)
    try:
        shim = MavlinkShim(f"udpout:127.0.0.1:{peer.port}", MavlinkFormat.ATTITUDE)
        shim.wait_heartbeat(10.0)
        _time.sleep(3.6)   # busy elsewhere: no send, no poll
        shim.close()
        closed = _time.monotonic()
        _time.sleep(1.3)
    finally:
        peer.close()
    hb = [t for m, t in zip(peer.received, peer.times, strict=True) if m.get_type() == "HEARTBEAT"]
    gaps = [b - a for a, b in zip(hb, hb[1:], strict=False)]
    assert len(hb) >= 4 and all(0.98 <= g <= 1.1 for g in gaps), gaps
    assert hb[-1] <= closed


def _arduplane_reads(type_mask: int) -> set[str]:
    """What ArduPlane's GCS_MAVLINK_Plane SET_ATTITUDE_TARGET handler forces from a type_mask: it inverts the mask,
    takes bit 7 (attitude) with bits 0-2 as "roll / pitch / yaw included" (all three when none is), and bit 6 as
    the throttle."""
    inv = type_mask ^ 0xFF
    att = inv & 0b10000111
    forced = {name for bit, name in ((0b1, "roll"), (0b10, "pitch"), (0b100, "yaw"))
              if (att & (0b10000000 | bit)) == (0b10000000 | bit) or att == 0b10000000}
    return forced | ({"throttle"} if inv & 0b01000000 else set())


@pytest.mark.parametrize(("autopilot", "mask", "forced"), [
    (3, 0b01000110, {"roll"}),                                # ArduPlane: roll only, TECS keeps pitch and throttle
    (12, 0b00000111, None)])                                  # PX4: the standard mask, attitude and thrust
def test_the_attitude_type_mask_suits_the_autopilot_heard(autopilot, mask, forced):
    """SET_ATTITUDE_TARGET to ArduPlane carries the roll alone (with the standard mask it would force pitch 0 and
    the trim throttle over its TECS); to PX4, or before any heartbeat is heard, the standard mask with the body
    rates ignored."""
    import time as _time

    from tests.mavlink_peer import Peer
    from uavcosim.mavlink.shim import attitude_type_mask

    assert attitude_type_mask(None) == 0b00000111
    peer = Peer(autopilot=autopilot)
    try:
        with MavlinkShim(f"udpout:127.0.0.1:{peer.port}", MavlinkFormat.ATTITUDE) as shim:
            shim.wait_heartbeat(10.0)
            for k in range(5):
                shim.send(dataclasses.replace(SP, t_s=k * 0.02))
            deadline = _time.monotonic() + 5.0
            while _time.monotonic() < deadline and sum(
                    m.get_type() == "SET_ATTITUDE_TARGET" for m in list(peer.received)) < 5:
                _time.sleep(0.01)
    finally:
        peer.close()
    got = [m for m in peer.received if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert len(got) == 5 and {m.type_mask for m in got} == {mask}
    if forced is not None:
        assert _arduplane_reads(mask) == forced
    assert _arduplane_reads(0b00000111) == {"roll", "pitch", "yaw", "throttle"}   # what the standard mask would do
