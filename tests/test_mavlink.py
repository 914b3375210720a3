"""MAVLink shim: messages on a real loopback UDP socket, decoded by pymavlink, carry the commands."""

from __future__ import annotations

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
