"""World motion: intruders fly straight lines and exact arcs between maneuvers, clearance to rectangles is a signed
distance; the maneuver keys of scenario files."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from uavcosim.scenario import IntruderSpec, Maneuver, Rect, ScenarioError, parse_scenario, to_document, validate
from uavcosim.world import World, intruder_state, rect_clearance


def test_intruder_with_two_maneuvers_is_piecewise_linear():
    it = IntruderSpec((100.0, 0.0), (-30.0, 0.0), (Maneuver(10.0, (0.0, 20.0)), Maneuver(15.0, (10.0, -10.0))))
    t = np.array([0.0, 5.0, 10.0, 12.0, 15.0, 20.0])
    pos, vel = intruder_state(it, t)
    expected = np.array([[100, 0], [-50, 0], [-200, 0], [-200, 40], [-200, 100], [-150, 50]], dtype=float)
    np.testing.assert_allclose(pos, expected, atol=1e-9)
    np.testing.assert_allclose(vel[[0, 3, 5]], [[-30, 0], [0, 20], [10, -10]])
    # continuous at the maneuver times, and the velocity is the position's slope
    eps = 1e-6
    for tm in (10.0, 15.0):
        a, _ = intruder_state(it, tm - eps)
        b, _ = intruder_state(it, tm + eps)
        assert np.hypot(*(a - b)) < 1e-4
    p1, v1 = intruder_state(it, 17.0)
    p2, _ = intruder_state(it, 17.5)
    np.testing.assert_allclose((p2 - p1) / 0.5, v1, atol=1e-9)


@pytest.mark.parametrize(("xy", "d"), [((5.0, 5.0), -5.0), ((1.0, 5.0), -1.0), ((13.0, 5.0), 3.0),
                                       ((13.0, 14.0), 5.0), ((10.0, 10.0), 0.0)])
def test_rect_clearance_is_signed_distance(xy, d):
    assert rect_clearance((Rect((0.0, 0.0), (10.0, 10.0)),), np.array(xy)) == pytest.approx(d)


def test_rect_clearance_takes_the_nearest_rectangle_and_no_rectangles_is_infinite():
    rects = (Rect((0.0, 0.0), (10.0, 10.0)), Rect((20.0, 0.0), (30.0, 10.0)))
    np.testing.assert_allclose(rect_clearance(rects, np.array([[16.0, 5.0], [25.0, 5.0]])), [4.0, -5.0])
    assert np.isinf(rect_clearance((), np.array([1.0, 2.0])))


def test_world_target_moves_at_constant_velocity():
    sc = parse_scenario({"uav": {"position_m": [60.0, 300.0]},
                         "target": {"position_m": [900.0, 300.0], "velocity_mps": [6.0, -2.0]}})
    w = World(sc)
    np.testing.assert_allclose(w.target_at(10.0), [960.0, 280.0])
    np.testing.assert_allclose(w.target_at(np.array([0.0, 5.0])), [[900.0, 300.0], [930.0, 290.0]])
    assert w.intruders_at(3.0)[0].shape == (0, 2)


# --------------------------------------------------------------------------- turning intruders


def _legacy_piecewise_linear(spec, t):
    """The formula of intruder_state before turns existed (velocity changes only), as it was."""
    t = np.asarray(t, dtype=float)
    pos = np.asarray(spec.position_m, dtype=float) + t[..., None] * np.asarray(spec.velocity_mps, dtype=float)
    vel = np.broadcast_to(np.asarray(spec.velocity_mps, dtype=float), pos.shape).copy()
    v_prev = np.asarray(spec.velocity_mps, dtype=float)
    for m in spec.maneuvers:
        v_new = np.asarray(m.velocity_mps, dtype=float)
        after = t >= m.at_s
        pos = pos + np.where(after[..., None], (t - m.at_s)[..., None] * (v_new - v_prev), 0.0)
        vel = np.where(after[..., None], v_new, vel)
        v_prev = v_new
    return pos, vel


def test_velocity_only_maneuvers_are_bit_for_bit_the_old_formula():
    it = IntruderSpec((1600.0, 900.0), (0.0, 10.0), (Maneuver(11.5, (-29.75, -20.75)), Maneuver(40.0, (3.0, 1.0))))
    t = np.arange(0, 6001) * 0.02
    for got, want in zip(intruder_state(it, t), _legacy_piecewise_linear(it, t), strict=True):
        np.testing.assert_array_equal(got, want)


def test_quarter_circle_turn_at_known_radius_and_constant_speed():
    w_deg = 6.0
    w = math.radians(w_deg)
    r = 30.0 / w                                                  # 286.5 m
    it = IntruderSpec((0.0, 0.0), (30.0, 0.0), (Maneuver(10.0, None, w_deg),))
    t_q = 10.0 + (math.pi / 2) / w
    pos, vel = intruder_state(it, np.array([10.0, t_q]))
    np.testing.assert_allclose(pos, [[300.0, 0.0], [300.0 + r, r]], atol=1e-9)
    np.testing.assert_allclose(vel, [[30.0, 0.0], [0.0, 30.0]], atol=1e-12)
    t = np.linspace(0.0, 80.0, 4001)
    pos, vel = intruder_state(it, t)
    np.testing.assert_allclose(np.hypot(*vel.T), 30.0, rtol=1e-12)
    turning = t >= 10.0
    np.testing.assert_allclose(np.hypot(pos[turning, 0] - 300.0, pos[turning, 1] - r), r, atol=1e-9)
    # the velocity is the position's derivative (central differences on the arc)
    h = 1e-4
    for tc in (12.0, 33.3, 70.0):
        (p1, _), (p2, _), (_, vc) = intruder_state(it, tc - h), intruder_state(it, tc + h), intruder_state(it, tc)
        np.testing.assert_allclose((p2 - p1) / (2 * h), vc, atol=1e-5)


def test_turn_changes_are_continuous_and_a_stop_continues_on_the_tangent():
    # turn right, turn left harder, then straight: position and velocity continuous at every change
    it = IntruderSpec((500.0, 500.0), (-20.0, 15.0),
                      (Maneuver(5.0, None, 4.0), Maneuver(20.0, None, -9.0), Maneuver(31.0, None, 0.0)))
    eps = 1e-7
    for tm in (5.0, 20.0, 31.0):
        (a, va), (b, vb) = intruder_state(it, tm - eps), intruder_state(it, tm + eps)
        assert np.hypot(*(a - b)) < 1e-5
        assert np.hypot(*(va - vb)) < 1e-5
    p31, v31 = intruder_state(it, 31.0)
    p50, v50 = intruder_state(it, 50.0)
    np.testing.assert_allclose(p50, p31 + 19.0 * v31, atol=1e-9)
    np.testing.assert_allclose(v50, v31, atol=1e-12)
    # heading at the stop: the initial course plus the turned angles
    psi = math.atan2(15.0, -20.0) + math.radians(4.0 * 15.0 - 9.0 * 11.0)
    np.testing.assert_allclose(v31, 25.0 * np.array([math.cos(psi), math.sin(psi)]), atol=1e-9)


def test_a_velocity_and_turn_maneuver_jumps_then_turns_and_shapes_follow_t():
    it = IntruderSpec((0.0, 0.0), (30.0, 0.0), (Maneuver(10.0, (0.0, 20.0), -10.0),))
    w = math.radians(-10.0)
    p, v = intruder_state(it, 10.0)
    assert p.shape == v.shape == (2,)
    np.testing.assert_allclose(p, [300.0, 0.0])
    np.testing.assert_allclose(v, [0.0, 20.0])
    tau = 7.0
    p, v = intruder_state(it, 10.0 + tau)
    # from (300, 0) heading +y turning toward +x (w < 0): centre (300 + 20/|w|, 0)
    r = 20.0 / abs(w)
    np.testing.assert_allclose(p, [300.0 + r - r * math.cos(abs(w) * tau), r * math.sin(abs(w) * tau)], atol=1e-9)
    grid = np.linspace(0.0, 30.0, 12).reshape(3, 4)
    p, v = intruder_state(it, grid)
    assert p.shape == v.shape == (3, 4, 2)
    np.testing.assert_array_equal(p[1, 2], intruder_state(it, grid[1, 2])[0])


# --------------------------------------------------------------------------- maneuver keys in scenario files


def _with_maneuvers(*mans):
    return {"uav": {"position_m": [60.0, 300.0]}, "target": {"position_m": [2000.0, 300.0]},
            "intruders": [{"position_m": [1500.0, 300.0], "velocity_mps": [-30.0, 0.0], "maneuvers": list(mans)}]}


def test_maneuver_keys_parse_and_round_trip():
    sc = parse_scenario(_with_maneuvers({"at_s": 5.0, "turn_rate_deg_s": 4},
                                        {"at_s": 9.0, "velocity_mps": [0.0, 30.0], "turn_rate_deg_s": -3.5},
                                        {"at_s": 12.0, "velocity_mps": [10.0, 10.0]},
                                        {"at_s": 20.0, "turn_rate_deg_s": 0.0}))
    m = sc.intruders[0].maneuvers
    assert m == (Maneuver(5.0, None, 4.0), Maneuver(9.0, (0.0, 30.0), -3.5), Maneuver(12.0, (10.0, 10.0), 0.0),
                 Maneuver(20.0, None, 0.0))
    assert m[0].turn_rate_rps == pytest.approx(math.radians(4.0))
    doc = to_document(sc)
    assert parse_scenario(doc) == sc
    written = doc["intruders"][0]["maneuvers"]
    assert written[2] == {"at_s": 12.0, "velocity_mps": [10.0, 10.0]}   # a pure velocity change, as before
    assert "velocity_mps" not in written[0]


@pytest.mark.parametrize(("man", "match"), [
    ({"at_s": 5.0}, r"maneuvers\[0\]: give velocity_mps, turn_rate_deg_s or both"),
    ({"at_s": 5.0, "turn_rate_deg_s": float("nan")}, r"maneuvers\[0\]\.turn_rate_deg_s: must be finite"),
    ({"at_s": 5.0, "turn_rate_deg_s": float("inf")}, r"turn_rate_deg_s: must be finite"),
    ({"at_s": 5.0, "turn_rate_deg_s": 30.5}, r"turn_rate_deg_s: must be finite with magnitude <= 30 deg/s"),
    ({"at_s": 5.0, "turn_rate_deg_s": -31}, r"turn_rate_deg_s: must be finite with magnitude <= 30"),
    ({"at_s": 5.0, "turn_rate_deg_s": "3"}, r"turn_rate_deg_s: expected a number"),
    ({"turn_rate_deg_s": 3.0}, r"maneuvers\[0\]\.at_s: required key is missing"),
    ({"at_s": 5.0, "turn_rate_deg": 3.0}, r"did you mean 'turn_rate_deg_s'"),
])
def test_bad_maneuvers_are_clear_errors(man, match):
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(_with_maneuvers(man))


def test_a_turn_rate_at_the_bound_is_accepted_and_code_built_scenarios_are_checked_too():
    sc = parse_scenario(_with_maneuvers({"at_s": 5.0, "turn_rate_deg_s": -30.0}))
    assert sc.intruders[0].maneuvers[0].turn_rate_deg_s == -30.0
    bad = dataclasses.replace(sc, intruders=(IntruderSpec((1500.0, 300.0), (-30.0, 0.0),
                                                          (Maneuver(5.0, None, 45.0),)),))
    with pytest.raises(ScenarioError, match=r"intruders\[0\]\.maneuvers\[0\]\.turn_rate_deg_s"):
        validate(bad)
