"""The measurements behind docs/reproduction.md's claims table (uavcosim.claims): each on small synthetic channels
whose answer is known, then the paper's Fig. 11 and Fig. 12 stories on two closed-loop runs on the simplified plant.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavcosim import claims, load_scenario, replace, simulate
from uavcosim.resources import scenario_path
from uavcosim.world import Rect

T = np.arange(0.0, 20.0 + 1e-9, 0.1)


def test_minimum_at_gives_the_first_minimum_and_its_time():
    d = (T - 13.0) ** 2 + 60.0
    m = claims.minimum_at(T, d)
    assert (m.t_s, m.value) == (pytest.approx(13.0), pytest.approx(60.0))
    d2 = np.where(T >= 15.0, 60.0, d)            # a tie later on: the first one counts
    d2[:3] = np.nan                               # NaN samples are ignored
    assert claims.minimum_at(T, d2).t_s == pytest.approx(13.0)
    with pytest.raises(ValueError):
        claims.minimum_at(T[:2], np.array([np.nan, np.nan]))


def test_largest_rise_and_fall_measure_the_departure_from_monotonic():
    falling = 1000.0 - 40.0 * T
    assert claims.largest_rise_m(falling) == (0.0, 0)
    bumped = falling.copy()
    bumped[50:60] += np.linspace(0.0, 45.0, 10)   # rises above its running minimum by 45 - 4 * 9 = 9 m at most
    rise, k = claims.largest_rise_m(bumped)
    assert rise == pytest.approx(9.0) and k == 59
    assert claims.largest_fall_m(-bumped) == (pytest.approx(9.0), 59)
    assert claims.largest_fall_m(T) == (0.0, 0)


def test_approach_profile_falls_to_the_minimum_then_rises():
    v = np.abs(T - 13.0) * 30.0 + 60.0
    p = claims.approach_profile(T, v)
    assert p.minimum.t_s == pytest.approx(13.0)
    assert p.rise_before_m == 0.0 and p.fall_after_m == 0.0 and p.approaches_then_recedes()
    wobble = v - np.where(T >= 16.0, 10.0, 0.0)   # a 10 m step down after the minimum: 10 - 3 m below the peak
    p = claims.approach_profile(T, wobble)
    assert p.rise_before_m == 0.0 and p.fall_after_m == pytest.approx(7.0)
    assert not p.approaches_then_recedes(tol_m=1.0)


def test_same_horizontal_line_reports_the_offset_and_since_when():
    target_y = np.full_like(T, 700.0)
    uav_y = 700.0 - 200.0 * np.exp(-T / 2.0)     # within 15 m from t = 2 ln(200/15) = 5.18 s
    m = claims.same_horizontal_line(T, uav_y, target_y, tol_m=15.0)
    assert m.offset_end_m == pytest.approx(uav_y[-1] - 700.0) and m.target_y_end_m == 700.0
    assert m.since_s == pytest.approx(2.0 * math.log(200.0 / 15.0), abs=0.1)
    away = claims.same_horizontal_line(T, 670.0 + 0.0 * T, target_y, tol_m=15.0)
    assert away.since_s is None and away.offset_end_m == pytest.approx(-30.0)
    assert claims.same_horizontal_line(T, target_y, target_y, 15.0).since_s == 0.0


def test_first_within_a_detection_range():
    d = 1800.0 - 60.0 * T                          # closing at 60 m/s: within 600 m from t = 20 s
    e = claims.first_within(T, d, 600.0)
    assert e.t_s == pytest.approx(20.0) and e.value <= 600.0
    assert claims.first_within(T, d, None).index == 0
    assert claims.first_within(T, d, 10.0) is None


def test_path_deviation_is_the_distance_to_the_nearest_segment():
    path = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]])
    pts = np.array([[50.0, 7.0], [120.0, 50.0], [-30.0, 40.0], [100.0, 0.0]])
    assert claims.path_deviation_m(pts, path) == pytest.approx([7.0, 20.0, 50.0, 0.0])
    assert claims.path_deviation_m(pts[:1], path[:1]) == pytest.approx([math.hypot(50.0, 7.0)])


@pytest.mark.parametrize("sign, side", [(1.0, "left"), (-1.0, "right")])
def test_turn_away_times_the_reaction_and_the_departure(sign, side):
    base_xy = np.column_stack([30.0 * T, np.zeros_like(T)])            # straight along +x
    base_roll = np.zeros_like(T)
    # the run: the same until it banks at t = 12 s (roll reference 8 deg, above the 5 deg tolerance) and curves off
    roll = np.where(T >= 12.0, sign * 8.0, 0.0)
    y = np.where(T >= 12.0, sign * 2.0 * (T - 12.0) ** 2, 0.0)         # 10 m off at t = 12 + sqrt(5) = 14.24 s
    xy = np.column_stack([30.0 * T, y])
    tw = claims.turn_away(T, xy, roll, T, base_xy, base_roll, after_s=10.0)
    assert tw.reaction_t_s == pytest.approx(12.0)
    assert tw.t_s == pytest.approx(12.0 + math.sqrt(5.0), abs=0.1)
    assert tw.side == side and tw.y_m == pytest.approx(sign * 10.0, abs=1.0)
    assert tw.max_deviation_m == pytest.approx(2.0 * 64.0, abs=1.0)
    # a roll reference within the tolerance of the reference run's is no reaction
    assert claims.turn_away(T, xy, 0.5 * roll, T, base_xy, base_roll, after_s=10.0).reaction_t_s is None
    # before after_s nothing counts; a run that never departs has no turn
    assert claims.turn_away(T, xy, roll, T, base_xy, base_roll, after_s=16.0).reaction_t_s == pytest.approx(16.0)
    same = claims.turn_away(T, base_xy, base_roll, T, base_xy, base_roll, after_s=0.0)
    assert same.t_s is None and same.reaction_t_s is None and same.max_deviation_m == pytest.approx(0.0)


def test_back_and_forth_counts_retreats_of_at_least_the_swing():
    assert claims.back_and_forth(1000.0 - 40.0 * T, 30.0) == 0
    osc = 300.0 + 100.0 * np.cos(2.0 * np.pi * T / 5.0)                  # 4 periods: retreats after each minimum
    assert claims.back_and_forth(osc, 30.0) == 4
    assert claims.back_and_forth(osc, 250.0) == 0
    assert claims.back_and_forth(np.array([10.0, 5.0, 0.0, 6.0, 12.0, 3.0, 0.0, 8.0, 1.0]), 5.0) == 2


def test_unavoided_course_geometry():
    # Case 2's start: the UAV's course and the intruder cross near (306, 306) at t = 13 s
    t, d = claims.closest_approach((30.0, 30.0), (21.2132, 21.2132), (581.7, 30.3), (-21.2132, 21.2132))
    assert t == pytest.approx(13.0, abs=0.05) and d < 1.0
    t, d = claims.closest_approach((0.0, 0.0), (30.0, 0.0), (0.0, 100.0), (30.0, 0.0))   # parallel, same speed
    assert (t, d) == (0.0, pytest.approx(100.0))
    assert claims.closest_approach((0.0, 0.0), (0.0, 0.0), (100.0, 0.0), (10.0, 0.0)) == (0.0, pytest.approx(100.0))
    rects = (Rect((100.0, -10.0), (200.0, 40.0)), Rect((300.0, 50.0), (400.0, 90.0)))
    assert claims.rectangles_crossed((0.0, 0.0), (500.0, 0.0), rects) == 1
    assert claims.rectangles_crossed((0.0, 0.0), (500.0, 140.0), rects) == 2
    assert [claims.blocks_passed(rects, x) for x in (50.0, 150.0, 250.0, 450.0)] == [0, 0, 1, 2]


def test_intercept_time_is_the_straight_line_bound():
    assert claims.intercept_time_s((0.0, 0.0), 30.0, (900.0, 0.0), (0.0, 0.0), 30.0) == pytest.approx(29.0)
    assert claims.intercept_time_s((0.0, 0.0), 30.0, (900.0, 0.0), (6.0, 0.0)) == pytest.approx(900.0 / 24.0)
    assert claims.intercept_time_s((0.0, 0.0), 30.0, (900.0, 0.0), (40.0, 0.0)) is None
    assert claims.intercept_time_s((0.0, 0.0), 30.0, (10.0, 0.0), (0.0, 0.0), 30.0) == 0.0


def test_rates_limits_and_slopes():
    t = np.arange(0.0, 10.0, 0.02)
    yaw = 5.0 * t + np.where(t >= 4.0, 0.3, 0.0)          # 5 deg/s, a 0.3 deg step at a replan
    assert claims.max_abs_rate_per_s(t, yaw) == pytest.approx(5.0 + 0.3 / 0.02)
    assert claims.max_abs_rate_per_s(t, yaw, window_s=1.0) == pytest.approx(5.3)
    assert claims.max_abs_rate_per_s(t, yaw, window_s=0.5) == pytest.approx(5.6)
    wrapped = (yaw + 180.0) % 360.0 - 180.0
    assert claims.max_abs_rate_per_s(t, wrapped, window_s=1.0) == pytest.approx(5.3)
    assert claims.yaw_rate_limit_deg_s(30.0, 25.0) == pytest.approx(8.74, abs=0.01)
    n = np.array([1e3, 1e4, 1e5])
    assert claims.loglog_slope(n, 3.0 * n) == pytest.approx(1.0)
    assert claims.loglog_slope(n, n ** 2) == pytest.approx(2.0)
    assert claims.loglog_slope(n, np.exp(n / 1e3)) > 3.0   # exponential growth: the slope runs away
    with pytest.raises(ValueError):
        claims.loglog_slope([1.0], [1.0])


# ------------------------------------------------------------------------------------ closed loop (simplified)
def _scenario(name: str, model: str):
    return replace(load_scenario(scenario_path(name)), **{"planner.model": model})


def test_case2_fig11_curves_on_the_paper_model():
    """Fig. 11: the separation falls to its minimum before the 13th second and rises after it, the distance to
    the moving target only falls, and the UAV ends on the target's horizontal line."""
    r = simulate(_scenario("case2_tracking", "paper"), plant="simplified", progress=False)
    p = claims.approach_profile(r["t_s"], r["intruder0_separation_m"])
    assert 10.0 < p.minimum.t_s < 13.0
    assert p.minimum.value >= r.scenario.planner.safety_distance_m
    assert p.approaches_then_recedes(tol_m=1.0)
    rise, _ = claims.largest_rise_m(np.hypot(r["target_x_m"] - r["x_m"], r["target_y_m"] - r["y_m"]))
    assert rise <= 1.0
    line = claims.same_horizontal_line(r["t_s"], r["y_m"], r["target_y_m"], tol_m=15.0)
    assert abs(line.offset_end_m) < 5.0 and line.since_s is not None and line.since_s < r["t_s"][-1] - 1.0


def test_case3_story_on_the_kinematic_model():
    """Fig. 12: the intruder becomes known once the first column of blocks is behind (600 m range), the UAV turns
    away within a few seconds, and the separation stays above the safety distance."""
    sc = _scenario("case3_cluttered", "kinematic")
    assert sc.planner.detection_range_m == 600.0
    r = simulate(sc, plant="simplified", progress=False)
    base = simulate(replace(sc, intruders=()), plant="simplified", progress=False)
    s = claims.case3_story(r, base)
    assert 19.0 < s.detection_t_s < 21.5 and s.blocks_passed == 3
    assert s.detection_t_s <= s.turn.reaction_t_s <= s.turn.t_s <= s.detection_t_s + 6.0
    assert s.min_separation.value >= sc.planner.safety_distance_m
    assert s.min_separation.t_s > s.turn.t_s
    assert s.time_to_target_s is not None and s.min_clearance_m > 0.0


def test_a_grid_corner_demands_its_heading_change_within_one_layer():
    """Fig. 10's raw grid path: a 45-deg corner flown in one 1-s layer is 45 deg/s of yaw rate for that second,
    centred on the corner (30 m at 30 m/s: t = 1 s), and atan(V psi_dot / g) = 67.4 deg of roll; zero elsewhere."""
    wp = np.array([[0.0, 0.0], [30.0, 0.0], [60.0, 30.0], [90.0, 60.0]])
    t = np.arange(0.0, 4.0, 0.01)
    roll, rate = claims.grid_path_demand(wp, 30.0, 1.0, t)
    on = np.abs(t - 1.0) < 0.5
    np.testing.assert_allclose(np.degrees(rate[on]), 45.0)
    np.testing.assert_allclose(rate[~on], 0.0)
    assert math.degrees(roll.max()) == pytest.approx(math.degrees(math.atan(30.0 * math.radians(45.0) / 9.80665)))
    assert math.degrees(roll.max()) == pytest.approx(67.4, abs=0.05)
