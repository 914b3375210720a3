"""A turning intruder's roll-outs between its line and its arc (the fan of ``hypotheses``).

An intruder seen turning is predicted along its constant-velocity line (a roll-out now) and its arc (a roll-out
after ``ARC_MAX_TURN_RAD``). One that rolls out in between flies between the two and can be farther from both than
the safety distance within seconds. ``tests/data/rollout_fan_headon.toml`` (a generated encounter) has an intruder
that turns head-on and rolls out 8 degrees after the line's heading, 5 s before its closest approach: with the line
and the arc alone, the plan kept clear of both and the intruder passed 45.7 m off. The fan adds the roll-outs after
every ``ROLL_OUT_FAN_STEP_RAD`` over the next ``ROLL_OUT_FAN_WINDOW_S``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import uavcosim.planner.occupancy as occupancy
import uavcosim.planner.pose_search as pose_search
from uavcosim.planner.intruders import hypotheses, predict_tracks
from uavcosim.scenario import load_scenario
from uavcosim.sim import simulate

HEADON = Path(__file__).parent / "data" / "rollout_fan_headon.toml"


def _intruders():
    p = np.array([[0.0, 0.0], [800.0, 300.0], [-400.0, 900.0]])
    v = np.array([[30.0, 0.0], [-20.0, 25.0], [0.0, -35.0]])
    w = np.array([math.radians(8.0), 0.0, -math.radians(14.0)])   # intruders 0 and 2 turn
    return p, v, w


def test_the_fan_adds_each_turning_intruders_roll_outs_and_leaves_the_rest_as_they_were():
    p, v, w = _intruders()
    ts = np.arange(0.0, 61.0)
    step, window = math.radians(10.0), 15.0
    base = hypotheses(p, v, w, ts, max_turn_rad=math.pi / 2)
    fan = hypotheses(p, v, w, ts, max_turn_rad=math.pi / 2, fan_step_rad=step, fan_window_s=window)
    n_fan = 8                                                   # roll-outs after 10, 20, ..., 80 deg; 90 is the arc
    assert fan.tracks_m.shape == (61, 3 + 2 + 2 * n_fan, 2)
    np.testing.assert_array_equal(fan.tracks_m[:, :5], base.tracks_m)        # the lines and arcs unchanged
    np.testing.assert_array_equal(fan.intruder, [0, 1, 2, 0, 2] + [0] * n_fan + [2] * n_fan)
    np.testing.assert_array_equal(fan.turning, [False] * 3 + [True] * (2 + 2 * n_fan))
    early, late = ts <= window, ts > window
    for m, kk in enumerate((0, 2)):
        arc = base.tracks_m[:, 3 + m]
        for f in range(n_fan):
            got = fan.tracks_m[:, 5 + m * n_fan + f]
            want = predict_tracks(p[kk:kk + 1], v[kk:kk + 1], w[kk:kk + 1], ts, (f + 1) * step)[:, 0]
            np.testing.assert_array_equal(got[early], want[early])
            np.testing.assert_array_equal(got[late], arc[late])   # beyond the window: the arc itself
    # no turning intruder: no fan; a step that does not divide the turn still ends on the arc
    assert hypotheses(p, v, np.zeros(3), ts, max_turn_rad=math.pi / 2, fan_step_rad=step,
                      fan_window_s=window).tracks_m.shape == (61, 3, 2)
    # an intruder turning below MIN_TURN_RATE_RPS gets an arc (with a zero threshold) but no roll-outs
    slow = hypotheses(p, v, np.array([1e-14, 0.0, w[2]]), ts, min_turn_rps=0.0, max_turn_rad=math.pi / 2,
                      fan_step_rad=step, fan_window_s=window)
    np.testing.assert_array_equal(slow.intruder, [0, 1, 2, 0, 2] + [2] * n_fan)
    np.testing.assert_array_equal(slow.tracks_m[late, 5:], np.repeat(slow.tracks_m[late][:, 4:5], n_fan, axis=1))
    odd = hypotheses(p, v, w, ts, max_turn_rad=math.pi / 2, fan_step_rad=math.radians(25.0), fan_window_s=window)
    assert odd.tracks_m.shape == (61, 5 + 2 * 3, 2)                          # 25, 50, 75; then the arc at 90


@pytest.mark.parametrize("rate_deg_s", [4.0, 14.0, -9.0])
def test_every_roll_out_within_the_window_stays_near_a_hypothesis(rate_deg_s):
    """Whatever turn the intruder rolls out after (0 to the arc's), its track over the window stays within
    V tau step / 2 of the nearest of the line, the arc and the fan's roll-outs; without the fan it can be far."""
    speed, w = 35.0, math.radians(rate_deg_s)
    p, v = np.array([[100.0, -50.0]]), np.array([[0.0, speed]])
    step, window = math.radians(10.0), 15.0
    ts = np.arange(0.0, window + 1e-9, 0.25)
    fan = hypotheses(p, v, np.array([w]), ts, max_turn_rad=math.pi / 2, fan_step_rad=step,
                     fan_window_s=window).tracks_m
    two = hypotheses(p, v, np.array([w]), ts, max_turn_rad=math.pi / 2).tracks_m
    worst_fan = worst_two = 0.0
    for turn in np.linspace(0.0, math.pi / 2, 91):
        actual = predict_tracks(p, v, np.array([w]), ts, turn)[:, 0]
        d_fan = np.hypot(*(fan - actual[:, None, :]).transpose(2, 0, 1)).min(axis=1)
        d_two = np.hypot(*(two - actual[:, None, :]).transpose(2, 0, 1)).min(axis=1)
        assert np.all(d_fan <= speed * ts * step / 2 + 1e-6), (turn, float(np.max(d_fan - speed * ts * step / 2)))
        worst_fan, worst_two = max(worst_fan, d_fan.max()), max(worst_two, d_two.max())
    assert worst_fan <= speed * window * step / 2 + 1e-6
    assert worst_two > 3.0 * worst_fan


def test_a_bad_fan_is_refused():
    p, v, w = _intruders()
    ts = np.arange(0.0, 5.0)
    with pytest.raises(ValueError, match="fan_step_rad"):
        hypotheses(p, v, w, ts, max_turn_rad=math.pi / 2, fan_step_rad=0.0)
    with pytest.raises(ValueError, match="fan_step_rad"):
        hypotheses(p, v, w, ts, max_turn_rad=None, fan_step_rad=0.1)
    for window in (None, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="fan_window_s"):
            hypotheses(p, v, w, ts, max_turn_rad=math.pi / 2, fan_step_rad=0.1, fan_window_s=window)
    with pytest.raises(ValueError, match="max_turn_rad"):
        predict_tracks(p, v, w, ts, np.ones((3, 1)))


def _fly(plant: str):
    return simulate(load_scenario(HEADON), plant=plant, progress=False).summary


@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
def test_an_intruder_rolling_out_between_its_line_and_its_arc_is_avoided(plant):
    s = _fly(plant)
    assert s.outcome == "reached_target", s.reason
    assert s.min_intruder_separation_m >= 50.0, s.min_intruder_separation_m


def test_without_the_fan_the_roll_out_between_line_and_arc_loses_separation(monkeypatch):
    for mod in (occupancy, pose_search):
        monkeypatch.setattr(mod, "ROLL_OUT_FAN_WINDOW_S", 0.0)   # every roll-out is the arc: line and arc alone
    s = _fly("simplified")
    assert s.min_intruder_separation_m < 50.0, s.min_intruder_separation_m


def test_the_fans_known_loss_in_the_standard_campaign_stays_above_an_nmac():
    """Standard campaign encounter 1153, the fan's cost: the intruder's turn is detected 6 s before its closest
    approach with the UAV heading into it, the roll-outs cover everything ahead, and the least-risk fallback turns
    to the side the intruder then turns to. Measured 42.2 m (77.8 m without the fan; ``docs/kinematic-planner.md``,
    "Roll-outs between the line and the arc"). Held here above the NMAC distance, so that it cannot slide further
    unnoticed."""
    from uavcosim.campaign.fly import arm_metrics
    from uavcosim.campaign.model import encounter_scenarios
    from uavcosim.campaign.spec import load_campaign
    from uavcosim.resources import SHIPPED_SCENARIO_DIR

    c = load_campaign(SHIPPED_SCENARIO_DIR / "campaigns" / "campaign_standard.toml")
    on, _, d = encounter_scenarios(c, 1153)
    m = arm_metrics(simulate(on, plant="simplified", progress=False), d.document, c.campaign.nmac_m)
    assert m["reached"] and not m["nmac"], m
    assert m["min_sep_m"] > 40.0, m["min_sep_m"]
