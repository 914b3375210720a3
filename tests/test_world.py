"""World motion: intruders with maneuvers are piecewise linear, clearance to rectangles is a signed distance."""

from __future__ import annotations

import numpy as np
import pytest

from uavcosim.scenario import IntruderSpec, Maneuver, Rect, parse_scenario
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
