"""``--plant mavlink``: the autopilot behind a MAVLink link as the plant, flown against the simulating test peer
(``tests/mavlink_peer.py``: the simplified plant behind a real UDP socket on 127.0.0.1, with an ArduPilot's
heartbeat, mode acknowledgements and telemetry at 25 Hz ATTITUDE and 10 Hz GLOBAL_POSITION_INT), and the pieces
it is made of: the telemetry conversion, the RC channel map and the command rate."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from uavcosim import load_scenario
from uavcosim.errors import UsageError
from uavcosim.mavlink.shim import RC_IGNORE, MavlinkShim, RcChannel, RcMap, Setpoint
from uavcosim.plants.base import InitialCondition
from uavcosim.plants.geo import LocalTangentPlane
from uavcosim.plants.mavlink import euler_rates, sitl_location, state_from_telemetry

CASE1 = "uavcosim/scenarios/case1_static.toml"
SPEED = "20"
# measured at --speed 20: rc-override 1.6-2.0 m (4-13 m with another job on the cores), attitude 18.2-18.4 m (the
# peer's attitude loop takes the angles without the reference's rate feed-forward, as ArduPlane does, and lags)
AGREE_M = 30.0


# --------------------------------------------------------------------------- pure pieces


@pytest.mark.parametrize("roll, pitch", [(0.0, 0.0), (0.4, 0.0), (-0.5, 0.1), (0.3, -0.2)])
def test_euler_rates_invert_the_body_rates_of_known_euler_rates(roll, pitch):
    dphi, dtheta, dpsi = 0.2, -0.05, 0.3
    # body rates of the ZYX Euler rates (the kinematic equations' inverse)
    p = dphi - math.sin(pitch) * dpsi
    q = math.cos(roll) * dtheta + math.sin(roll) * math.cos(pitch) * dpsi
    r = -math.sin(roll) * dtheta + math.cos(roll) * math.cos(pitch) * dpsi
    assert euler_rates(roll, pitch, p, q, r) == pytest.approx((dphi, dtheta, dpsi), abs=1e-12)


def test_telemetry_maps_through_the_scenarios_tangent_plane_to_within_its_quantisation():
    plane = LocalTangentPlane(37.4, -122.1)
    x, y, course, v = 812.0, -433.0, math.radians(-150.0), 30.0
    lat, lon = plane.to_geodetic(x, y)
    gpi = SimpleNamespace(lat=round(math.degrees(lat) * 1e7), lon=round(math.degrees(lon) * 1e7), alt=301_500,
                          vx=round(v * math.cos(course) * 100), vy=round(v * math.sin(course) * 100), vz=-120)
    att = SimpleNamespace(roll=0.3, pitch=0.05, yaw=math.radians(-148.0), rollspeed=0.0, pitchspeed=0.0,
                          yawspeed=0.1)
    s = state_from_telemetry(att, gpi, plane, 2.5)
    assert (s.x_m, s.y_m) == pytest.approx((x, y), abs=0.02)   # 1e-7 deg is 1.1 cm of latitude
    assert s.speed_mps == pytest.approx(v, abs=0.01) and s.course_rad == pytest.approx(course, abs=1e-3)
    assert s.altitude_m == 301.5 and s.climb_rate_mps == pytest.approx(1.2) and s.t_s == 2.5
    assert s.yaw_rad == pytest.approx(math.radians(-148.0))
    moved = state_from_telemetry(att, gpi, plane, 2.5, carry_s=0.5)   # carried forward on the velocity
    assert moved.x_m - s.x_m == pytest.approx(gpi.vx * 0.005) and moved.y_m - s.y_m == pytest.approx(gpi.vy * 0.005)
    assert moved.altitude_m == pytest.approx(s.altitude_m + 0.6)


def test_the_sitl_location_is_the_scenarios_start():
    plane = LocalTangentPlane(37.4, -122.1)
    loc = sitl_location(plane, InitialCondition(100.0, 200.0, -math.pi / 2, 30, 300))
    lat, lon, alt, hdg = map(float, loc.split(","))
    x, y = plane.to_local(math.radians(lat), math.radians(lon))
    assert (x, y) == pytest.approx((100.0, 200.0), abs=0.02) and alt == 300.0 and hdg == 270.0


def test_the_rc_map_round_trips_within_one_microsecond_and_ignores_the_undriven_channels():
    m = RcMap.parse("yaw=6:1900:1500:1100,roll=1:1000:1520:2000")
    assert m.yaw.channel == 6 and m.pitch == RcChannel(2) and m.roll == RcChannel(1, 1000, 1520, 2000)
    rng = np.random.default_rng(3)
    for roll, pitch, yaw, thr in rng.uniform([-1, -1, -1, 0], [1, 1, 1, 1], size=(200, 4)):
        chans = m.channels(roll, pitch, yaw, thr)
        assert chans[3] == chans[4] == chans[6] == chans[7] == RC_IGNORE   # 4, 5, 7, 8 are not driven
        back = m.controls(chans)
        spans = (480.0, 400.0, 400.0, 800.0)   # the larger half-span of each: 1 us is at most 1/span
        for want, got, span in zip((roll, pitch, yaw, thr), back, spans, strict=True):
            assert abs(want - got) <= 0.5 / span + 1e-12
    assert m.channels(1.0, 0, 0, 0)[0] == 2000 and m.channels(-1.0, 0, 0, 0)[0] == 1000
    assert m.channels(0, 0, 1.0, 0)[5] == 1100   # reversed: +1 is the low end


@pytest.mark.parametrize("text", ["roll", "wing=1", "roll=9", "roll=1:1100:1500", "roll=a", "roll=1:700:1500:1900",
                                  "roll=1:1100:2000:1900", "roll=1:1500:1500:1500", "yaw=1"])
def test_a_bad_rc_map_is_refused(text):
    with pytest.raises(UsageError):
        RcMap.parse(text)


def test_the_command_rate_decimates_the_ticks_on_simulated_time():
    import socket

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    with MavlinkShim(f"udpout:127.0.0.1:{rx.getsockname()[1]}", "rc-override", rate_hz=20.0) as sh:
        sent = [sh.send(Setpoint(k / 50, 0.1, 0.0, 0.0, 0.5, 0.4, 0.5, 0.4, 0.0, 0.0)) for k in range(500)]
    rx.close()
    assert sum(sent) == 200 and sh.commands == 200   # 10 simulated s at 20 Hz, from 50 Hz ticks
    gaps = np.diff(np.flatnonzero(sent))
    assert set(gaps.tolist()) <= {2, 3}


# --------------------------------------------------------------------------- the plant against the peer


def _fly(tmp_path, peer_kw=None, *extra, plant="mavlink", name="o", fmt="rc-override", speed=SPEED, timeout=180):
    from tests.mavlink_peer import SimPeer

    sc = load_scenario(CASE1)
    peer = SimPeer(sc, fmt=fmt, speed=float(speed), **(peer_kw or {})) if plant == "mavlink" else None
    link = ("--mavlink", f"udpout:127.0.0.1:{peer.port}", "--mavlink-format", fmt, "--speed", speed) if peer else ()
    try:
        r = subprocess.run([sys.executable, "-m", "uavcosim", "run", CASE1, "--plant", plant, "--out",
                            str(tmp_path / name), "--no-plots", "--quiet", *link, *extra], capture_output=True,
                           text=True, timeout=timeout, env=dict(os.environ, MPLBACKEND="Agg"))
    finally:
        if peer is not None:
            peer.close()
    return r, peer


def _channels(d):
    rows = list(csv.DictReader(open(d / "timeseries.csv")))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


@pytest.fixture(scope="module")
def simplified_case1(tmp_path_factory):
    d = tmp_path_factory.mktemp("simplified")
    r, _ = _fly(d, plant="simplified")
    assert r.returncode == 0, r.stderr
    return _channels(d / "o")


@pytest.mark.parametrize("fmt", ["rc-override", "attitude"])
def test_case1_flown_on_the_autopilot_reaches_the_target_and_agrees_with_the_simplified_plant(tmp_path, fmt,
                                                                                             simplified_case1):
    r, peer = _fly(tmp_path, None, fmt=fmt)
    assert r.returncode == 0, r.stderr + r.stdout
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["plant"] == "mavlink" and s["outcome"] == "reached_target" and s["collision_free"], s
    assert s["mavlink_received"] > 1000 and s["mavlink_rejected"] == 0 and s["mavlink_max_lag_s"] < 1.0, s
    a, b = _channels(tmp_path / "o"), simplified_case1
    n = min(len(a["t_s"]), len(b["t_s"]))
    gap = np.hypot(a["x_m"][:n] - b["x_m"][:n], a["y_m"][:n] - b["y_m"][:n])
    assert gap.max() < AGREE_M, f"{fmt}: the trajectories differ by up to {gap.max():.1f} m"
    assert abs(a["t_s"][-1] - b["t_s"][-1]) < 1.0
    kinds = {m.get_type() for m in peer.received}
    cmd = {"rc-override": "RC_CHANNELS_OVERRIDE", "attitude": "SET_ATTITUDE_TARGET"}[fmt]
    got = [m for m in peer.received if m.get_type() == cmd]
    assert cmd in kinds and {(m.target_system, m.target_component) for m in got} == {(7, 1)}   # the peer's ids
    assert len(got) == len(a["t_s"]) - 1   # one command per tick flown
    if fmt == "attitude":   # the autopilot flies the reference: no surfaces are logged, the roll target is sent
        assert np.all(np.isnan(a["aileron_deg"]))
        assert s["max_abs_aileron_deg"] is None and s["max_abs_rudder_deg"] is None   # not measured, not 0
        assert {m.type_mask for m in got} == {0b01000110}   # the peer is an ArduPilot: roll only
        roll_sent = [math.atan2(2 * (m.q[0] * m.q[1] + m.q[2] * m.q[3]), 1 - 2 * (m.q[1] ** 2 + m.q[2] ** 2))
                     for m in got]
        assert np.allclose(np.degrees(roll_sent), a["roll_ref_deg"][:-1], atol=1e-4)
    else:   # the PWM maps back to the logged deflections within its 1 us quantisation
        lim_a = math.radians(load_scenario(CASE1).controller.max_aileron_deg)
        ail = np.array([(m.chan1_raw - 1500) / 400 * lim_a for m in got])
        assert np.all(np.abs(np.degrees(ail) - a["aileron_deg"][:-1]) <= math.degrees(0.5 / 400 * lim_a) + 1e-9)
        assert {m.chan5_raw for m in got} == {RC_IGNORE}
        assert s["max_abs_aileron_deg"] == pytest.approx(np.nanmax(np.abs(a["aileron_deg"])), abs=1e-6)


def test_telemetry_lost_mid_run_ends_it_failed_with_the_reason_and_complete_outputs(tmp_path):
    # at --speed 5: with the vehicle's state frozen the planner re-solves at every replan, which --speed 20 cannot
    # afford on two shared cores (the run would end on the clock instead, as it should)
    r, _ = _fly(tmp_path, {"stop_telemetry_after_s": 10.0}, speed="5")
    assert r.returncode == 1, r.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["outcome"] == "failed" and "no telemetry" in s["reason"], s
    t = _channels(tmp_path / "o")["t_s"]
    assert 10.0 <= t[-1] < 13.0   # it flew to the loss and ended about the 1 s (simulated) timeout after it
    assert (tmp_path / "o" / "timeseries.csv").stat().st_size > 0 and (tmp_path / "o" / "run.json").exists()


def test_before_a_position_fix_the_plant_waits_and_without_one_it_says_so():
    """ArduPilot sends GLOBAL_POSITION_INT at latitude and longitude 0 until its GPS has a fix: that is no position
    (else the vehicle would be refused as thousands of kilometres from the start). reset waits through it; with no
    fix within its wait it is a PlantSetupError that says so; a fix lost mid-run ends the run (RunFailure)."""
    from tests.mavlink_peer import SimPeer
    from uavcosim.errors import PlantSetupError, RunFailure
    from uavcosim.plants.mavlink import MavlinkPlant, has_fix
    from uavcosim.plants.registry import limits_of

    assert not has_fix(SimpleNamespace(lat=0, lon=0)) and has_fix(SimpleNamespace(lat=0, lon=1))
    sc = load_scenario(CASE1)
    ic = InitialCondition.of_scenario(sc)
    for no_fix_s, expect in ((1.0, "start"), (math.inf, "no position fix")):
        peer = SimPeer(sc, fmt="rc-override", no_fix_for_s=no_fix_s)
        try:
            with MavlinkShim(f"udpout:127.0.0.1:{peer.port}", "rc-override") as shim:
                shim.wait_heartbeat(10.0)
                plant = MavlinkPlant(shim, origin_lat_deg=sc.plant.origin_lat_deg,
                                     origin_lon_deg=sc.plant.origin_lon_deg, limits=limits_of(sc), wait_s=2.5)
                if expect == "start":
                    st = plant.reset(ic)   # waited through the second without a fix
                    assert math.hypot(st.x_m - ic.x_m, st.y_m - ic.y_m) < 1.0
                    peer.no_fix_for_s = math.inf   # the fix is lost: the next step's state has none
                    with pytest.raises(RunFailure, match="lost its position fix"):
                        for _ in range(100):
                            plant.step(plant.trim_command, 0.02)
                else:
                    with pytest.raises(PlantSetupError, match="no position fix"):
                        plant.reset(ic)
        finally:
            peer.close()


def test_a_vehicle_away_from_the_start_is_refused_with_the_sitl_location(tmp_path):
    """The refusal names where SITL must start, and ``uavcosim mavlink location`` prints the same place before any
    SITL runs (stdout: the ``-l`` string alone; a bad scenario is exit 2, one line)."""
    r, _ = _fly(tmp_path, {"start_offset_m": 500.0})
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "500 m" in r.stderr and "sim_vehicle.py -l" in r.stderr
    assert not (tmp_path / "o").exists()
    loc = subprocess.run([sys.executable, "-m", "uavcosim", "mavlink", "location", CASE1], capture_output=True,
                         text=True, timeout=60)
    assert loc.returncode == 0 and r.stderr.strip().endswith(loc.stdout.strip()), (loc.stdout, r.stderr)
    lat, lon, alt, hdg = map(float, loc.stdout.strip().split(","))
    sc = load_scenario(CASE1)
    x, y = LocalTangentPlane(sc.plant.origin_lat_deg, sc.plant.origin_lon_deg).to_local(math.radians(lat),
                                                                                        math.radians(lon))
    assert (x, y) == pytest.approx(tuple(sc.uav.position_m), abs=0.02) and alt == sc.uav.altitude_m
    bad = subprocess.run([sys.executable, "-m", "uavcosim", "mavlink", "location", str(tmp_path / "nope.toml")],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and not bad.stdout, bad.stderr


def test_the_mavlink_plant_needs_a_link_and_campaigns_refuse_it(tmp_path):
    r = subprocess.run([sys.executable, "-m", "uavcosim", "run", CASE1, "--plant", "mavlink", "--out",
                        str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--mavlink URL" in r.stderr and not (tmp_path / "o").exists()
    from uavcosim.campaign.spec import parse_campaign
    from uavcosim.errors import CampaignError

    with pytest.raises(CampaignError, match="plant"):
        parse_campaign({"campaign": {"n": 2, "plant": "mavlink"}}, source="t")
    parse_campaign({"campaign": {"n": 2, "plant": "simplified"}}, source="t")


# --------------------------------------------------------------------------- replay


def test_replay_streams_a_runs_commands_on_its_schedule_to_the_autopilots_ids(tmp_path):
    from pymavlink import mavutil

    from tests.mavlink_peer import Peer

    r, _ = _fly(tmp_path, plant="simplified", name="run")
    assert r.returncode == 0, r.stderr
    run = _channels(tmp_path / "run")
    peer = Peer()
    try:
        rp = subprocess.run([sys.executable, "-m", "uavcosim", "mavlink", "replay", str(tmp_path / "run"), "--to",
                             f"udpout:127.0.0.1:{peer.port}", "--mavlink-format", "rc-override", "--speed", "10",
                             "--mavlink-wait-s", "5", "--tlog", str(tmp_path / "replay.tlog")],
                            capture_output=True, text=True, timeout=120)
    finally:
        peer.close()
    assert rp.returncode == 0, rp.stderr
    got = [m for m in peer.received if m.get_type() == "RC_CHANNELS_OVERRIDE"]
    times = [t for m, t in zip(peer.received, peer.times, strict=True) if m.get_type() == "RC_CHANNELS_OVERRIDE"]
    assert len(got) == len(run["t_s"]) and {(m.target_system, m.target_component) for m in got} == {(7, 1)}
    lim_a = math.radians(load_scenario(CASE1).controller.max_aileron_deg)
    ail = np.degrees([(m.chan1_raw - 1500) / 400 * lim_a for m in got])
    assert np.all(np.abs(ail - run["aileron_deg"]) <= math.degrees(0.5 / 400 * lim_a) + 1e-9)
    span = run["t_s"][-1] - run["t_s"][0]
    # paced at 10x: never ahead of the schedule (no burst), and far from 1x; a loaded machine only makes it later
    # (each tick more than half a period late moves the schedule on: a CI run took 9.8 s for 7.9)
    assert 0.9 * span / 10 <= times[-1] - times[0] <= 3.0 * span / 10, (times[-1] - times[0], span / 10)
    m = mavutil.mavlink_connection(str(tmp_path / "replay.tlog"))
    n = 0
    while m.recv_match(type="RC_CHANNELS_OVERRIDE") is not None:
        n += 1
    assert n == len(got)


def test_replay_refuses_what_it_cannot_stream(tmp_path):
    def replay(d, *extra):
        return subprocess.run([sys.executable, "-m", "uavcosim", "mavlink", "replay", str(d), "--to",
                               "udpout:127.0.0.1:14550", *extra], capture_output=True, text=True, timeout=60)

    r = replay(tmp_path)
    assert r.returncode == 2 and "no timeseries.csv" in r.stderr
    d = tmp_path / "att"
    d.mkdir()
    (d / "scenario.toml").write_text(open(CASE1).read())
    (d / "timeseries.csv").write_text("t_s,aileron_deg,rudder_deg,elevator_deg,throttle,roll_ref_deg,yaw_ref_deg\n"
                                      "0.0,nan,nan,nan,nan,1.0,2.0\n0.02,nan,nan,nan,nan,1.0,2.0\n")
    r = replay(d, "--mavlink-format", "rc-override")
    assert r.returncode == 2 and "attitude plant" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert replay(d, "--mavlink-format", "attitude", "--speed", "50").returncode == 0
    r = replay(d, "--to", str(tmp_path / "victim.toml"))
    assert r.returncode == 2 and not (tmp_path / "victim.toml").exists()
