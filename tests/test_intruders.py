"""The planner's intruder belief: arc prediction, turn-rate estimation from the observed track, hypotheses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavcosim.planner.intruders import (
    MAX_TURN_RATE_RPS,
    MIN_TURN_RATE_RPS,
    IntruderTracker,
    hypotheses,
    predict_tracks,
)
from uavcosim.scenario import IntruderSpec, Maneuver, load_scenario
from uavcosim.world import intruder_state

RATE_HZ = 10.0   # the loop observes intruders at 10 Hz
DT = 1.0 / RATE_HZ

# measured accuracy (docs/intruder-prediction.md): 0.1 deg course noise, 4 s window -> std 0.013 deg/s, max 0.04
TOL_NOISY_DEG_S = 0.1         # estimate error bound with 0.1 deg course and 1 m position noise, steady turn
STRAIGHT_BOUND_DEG_S = 0.1    # |estimate| bound for a straight intruder with that noise
CONVERGE_S = 2.5              # after a turn starts the estimate is within 10 % of the truth by then (measured <= 1.7)
SETTLE_S = 4.5                # ... and within TOL_NOISY_DEG_S once the window holds only the turn (4 s window)


def fly(spec: IntruderSpec, t_end_s: float, *, course_noise_deg: float = 0.0, pos_noise_m: float = 0.0,
        window_s: float = 4.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray, IntruderTracker]:
    """Observe one intruder's true track at 10 Hz with noise; the estimate (deg/s) after each sample."""
    rng = np.random.default_rng(seed)
    tracker = IntruderTracker(1, window_s)
    ts = np.arange(0.0, t_end_s, DT)
    pos, vel = intruder_state(spec, ts)
    est = []
    for t, p, v in zip(ts, pos, vel, strict=True):
        speed = math.hypot(*v)
        course = math.atan2(v[1], v[0]) + math.radians(course_noise_deg) * rng.standard_normal()
        p_meas = p + pos_noise_m * rng.standard_normal(2)
        tracker.observe(t, p_meas[None, :], np.array([[speed * math.cos(course), speed * math.sin(course)]]))
        est.append(math.degrees(tracker.turn_rates_rps()[0]))
    return ts, np.array(est), tracker


# --------------------------------------------------------------------------- predict_tracks


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_quarter_circle_ends_at_the_radius(sign):
    v, w = 30.0, sign * math.radians(9.0)
    r = v / abs(w)                                            # 191 m
    t_quarter = (math.pi / 2) / abs(w)
    ts = np.linspace(0.0, t_quarter, 401)
    tr = predict_tracks(np.array([[100.0, 200.0]]), np.array([[v, 0.0]]), np.array([w]), ts)
    assert tr.shape == (401, 1, 2)
    # heading +x, turning toward +y (w > 0) or -y (w < 0): a quarter circle about (100, 200 + sign r)
    np.testing.assert_allclose(tr[-1, 0], [100.0 + r, 200.0 + sign * r], atol=1e-9)
    centre = np.array([100.0, 200.0 + sign * r])
    np.testing.assert_allclose(np.hypot(*(tr[:, 0] - centre).T), r, atol=1e-9)
    # constant speed: chord lengths of equal time steps are equal (2 r sin(w dt / 2))
    chords = np.hypot(*np.diff(tr[:, 0], axis=0).T)
    np.testing.assert_allclose(chords, 2 * r * math.sin(abs(w) * (ts[1] - ts[0]) / 2), rtol=1e-9)


def test_straight_line_and_small_turn_rate_limit():
    p, v = np.array([[0.0, 0.0], [50.0, -20.0]]), np.array([[20.0, 5.0], [-3.0, 30.0]])
    ts = np.arange(0.0, 61.0)
    line = p[None] + ts[:, None, None] * v[None]
    np.testing.assert_array_equal(predict_tracks(p, v, np.zeros(2), ts), line)
    for w in (1e-15, 1e-9, -1e-7):   # no 0/0 and no cancellation near w = 0: the line to within w V t^2 / 2
        tr = predict_tracks(p, v, np.full(2, w), ts)
        assert np.all(np.isfinite(tr))
        assert np.max(np.abs(tr - line)) <= abs(w) * 31.0 * 60.0**2 / 2 + 1e-9


def test_predict_tracks_equals_the_world_of_a_turning_intruder_over_30_s():
    spec = IntruderSpec((1500.0, 300.0), (-25.0, 10.0), (Maneuver(5.0, None, -4.0),))
    t_now = 8.0
    p0, v0 = intruder_state(spec, t_now)
    ts = np.linspace(0.0, 30.0, 301)
    pred = predict_tracks(p0[None], v0[None], np.array([math.radians(-4.0)]), ts)[:, 0]
    truth, _ = intruder_state(spec, t_now + ts)
    assert np.max(np.hypot(*(pred - truth).T)) < 1e-6


def test_predict_tracks_rejects_bad_shapes():
    with pytest.raises(ValueError, match="turn_rate_rps"):
        predict_tracks(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(3), np.arange(3.0))


# --------------------------------------------------------------------------- the estimator


@pytest.mark.parametrize("w_deg", [3.0, -6.0, 20.0])
def test_estimator_recovers_a_steady_turn_exactly_without_noise(w_deg):
    spec = IntruderSpec((0.0, 0.0), (30.0, 0.0), (Maneuver(10.0, None, w_deg),))
    ts, est, _ = fly(spec, 40.0)
    np.testing.assert_allclose(est[ts >= 15.0], w_deg, atol=1e-6)
    assert np.all(est[ts < 10.0] == 0.0)


@pytest.mark.parametrize("w_deg", [3.0, -6.0, 20.0])
def test_estimator_recovers_a_turn_with_course_and_position_noise(w_deg):
    spec = IntruderSpec((0.0, 0.0), (30.0, 0.0), (Maneuver(10.0, None, w_deg),))
    for seed in range(5):
        ts, est, _ = fly(spec, 60.0, course_noise_deg=0.1, pos_noise_m=1.0, seed=seed)
        err = np.abs(est - w_deg)
        # quickly within 10 % (the recent half of the window), then within the noise bound
        assert err[ts >= 10.0 + CONVERGE_S].max() <= 0.1 * abs(w_deg), (seed, err[ts >= 10.0 + CONVERGE_S].max())
        assert err[ts >= 10.0 + SETTLE_S].max() <= TOL_NOISY_DEG_S, (seed, err[ts >= 10.0 + SETTLE_S].max())


def test_estimator_tracks_a_turn_through_the_course_wrap():
    # heading 180 deg turning +5 deg/s crosses atan2's +-pi seam at once (the turning_intruder scenario)
    spec = IntruderSpec((2000.0, 850.0), (-30.0, 0.0), (Maneuver(0.0, None, 5.0),))
    ts, est, tracker = fly(spec, 30.0, course_noise_deg=0.1, seed=1)
    assert np.all(np.abs(est[ts >= 4.0] - 5.0) <= TOL_NOISY_DEG_S)
    assert tracker.jumps[0] == 0


def test_a_straight_intruder_reads_as_straight():
    spec = IntruderSpec((0.0, 0.0), (-21.0, 21.0))
    ts, est, tracker = fly(spec, 120.0, course_noise_deg=0.1, pos_noise_m=1.0, seed=5)
    assert np.max(np.abs(est)) <= STRAIGHT_BOUND_DEG_S
    assert tracker.jumps[0] == 0


@pytest.mark.parametrize("new_vel", [(0.0, -30.0), (29.5, 5.2), (-30.0, 0.0)])   # 90, 10 and 180 deg jumps
def test_a_velocity_jump_is_not_read_as_a_turn(new_vel):
    spec = IntruderSpec((0.0, 0.0), (30.0, 0.0), (Maneuver(10.0, new_vel),))
    ts, est, tracker = fly(spec, 30.0, course_noise_deg=0.1, pos_noise_m=1.0, seed=2)
    assert np.max(np.abs(est)) <= STRAIGHT_BOUND_DEG_S
    assert tracker.jumps[0] == 1
    assert tracker.window_start_s[0] == pytest.approx(10.0)


def test_a_jump_into_a_turn_is_read_as_the_new_turn():
    spec = IntruderSpec((0.0, 0.0), (30.0, 0.0), (Maneuver(10.0, (0.0, 30.0), -8.0),))
    ts, est, tracker = fly(spec, 30.0, course_noise_deg=0.1, seed=4)
    assert tracker.jumps[0] == 1
    assert np.max(np.abs(est[ts < 10.0])) <= STRAIGHT_BOUND_DEG_S
    assert np.all(np.abs(est[ts >= 10.0 + CONVERGE_S] + 8.0) <= TOL_NOISY_DEG_S)   # a fresh window: no lag


def test_slow_or_new_intruders_estimate_zero_and_clip_and_reset():
    tracker = IntruderTracker(3)
    w_true = math.radians(40.0)   # beyond the physical bound: clipped
    for n in range(60):
        t = n * DT
        c = w_true * t
        vel = np.array([[30 * math.cos(c), 30 * math.sin(c)],                  # turning at 40 deg/s
                        [0.5 * math.cos(c), 0.5 * math.sin(c)],                # too slow for a course
                        [20 * math.cos(0.1 * c), 20 * math.sin(0.1 * c)]])     # 4 deg/s
        tracker.observe(t, np.zeros((3, 2)), vel)
        if n < 5:   # too few samples / too short a span yet
            assert np.all(tracker.turn_rates_rps() == 0.0)
    w = tracker.turn_rates_rps()
    assert w[0] == pytest.approx(MAX_TURN_RATE_RPS)
    assert w[1] == 0.0
    assert w[2] == pytest.approx(0.1 * w_true, abs=1e-9)
    tracker.reset()
    assert np.all(tracker.turn_rates_rps() == 0.0)
    tracker.observe(0.0, np.zeros((3, 2)), np.ones((3, 2)))   # time may start again after a reset


def test_tracker_rejects_bad_input():
    tracker = IntruderTracker(2)
    with pytest.raises(ValueError, match=r"\(2, 2\)"):
        tracker.observe(0.0, np.zeros((3, 2)), np.zeros((3, 2)))
    tracker.observe(1.0, np.zeros((2, 2)), np.ones((2, 2)))
    with pytest.raises(ValueError, match="increase"):
        tracker.observe(1.0, np.zeros((2, 2)), np.ones((2, 2)))
    with pytest.raises(ValueError, match="window_s"):
        IntruderTracker(1, window_s=0.0)
    assert IntruderTracker(0).turn_rates_rps().shape == (0,)


def test_estimator_on_the_turning_intruder_scenario_sees_the_turn_early():
    sc = load_scenario("uavcosim/scenarios/turning_intruder.toml")
    spec = sc.intruders[0]
    t_turn = spec.maneuvers[0].at_s
    ts, est, _ = fly(spec, 40.0, course_noise_deg=0.1, pos_noise_m=1.0, seed=sc.seed)
    converged = ts[(np.abs(est - 5.0) <= 0.5) & (ts >= t_turn)][0]
    assert converged - t_turn <= CONVERGE_S


# --------------------------------------------------------------------------- hypotheses


def test_hypotheses_are_every_line_and_the_arcs_of_turning_intruders():
    p = np.array([[0.0, 0.0], [500.0, 0.0], [0.0, 500.0]])
    v = np.array([[30.0, 0.0], [-30.0, 0.0], [0.0, -20.0]])
    w = np.array([0.0, math.radians(5.0), 0.5 * MIN_TURN_RATE_RPS])   # only intruder 1 turns enough
    ts = np.arange(0.0, 61.0)
    tracks, owner, turning = hypotheses(p, v, w, ts)
    assert tracks.shape == (61, 4, 2)
    np.testing.assert_array_equal(owner, [0, 1, 2, 1])
    np.testing.assert_array_equal(turning, [False, False, False, True])
    np.testing.assert_array_equal(tracks[:, :3], p[None] + ts[:, None, None] * v[None])   # Eq. 7-10's lines
    np.testing.assert_array_equal(tracks[:, 3], predict_tracks(p[1:2], v[1:2], w[1:2], ts, math.pi)[:, 0])
    free = hypotheses(p, v, w, ts, max_turn_rad=None).tracks_m[:, 3]
    np.testing.assert_array_equal(free, predict_tracks(p[1:2], v[1:2], w[1:2], ts)[:, 0])
    # with no turning intruder: the lines only; a zero threshold adds an arc for every non-zero rate
    assert hypotheses(p, v, np.zeros(3), ts).tracks_m.shape == (61, 3, 2)
    np.testing.assert_array_equal(hypotheses(p, v, w, ts, min_turn_rps=0.0).intruder, [0, 1, 2, 1, 2])
    assert hypotheses(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), ts).tracks_m.shape == (61, 0, 2)


def test_moving_the_running_sums_reference_does_not_change_the_estimate(monkeypatch):
    """The running sums are kept relative to a reference that moves every 30 s or 8 rad (precision over long
    runs); moving it every sample must give the same estimates and jumps."""
    spec = IntruderSpec((0.0, 0.0), (30.0, 0.0), (Maneuver(10.0, None, 12.0), Maneuver(30.0, (0.0, 30.0), 0.0)))
    ts, est, tr = fly(spec, 60.0, course_noise_deg=0.1, seed=8)
    monkeypatch.setattr("uavcosim.planner.intruders._Track.REBASE_S", 0.05)
    monkeypatch.setattr("uavcosim.planner.intruders._Track.REBASE_RAD", 0.01)
    _, est_moved, tr_moved = fly(spec, 60.0, course_noise_deg=0.1, seed=8)
    np.testing.assert_allclose(est_moved, est, atol=1e-7)
    np.testing.assert_array_equal(tr_moved.jumps, tr.jumps)


def test_an_arc_that_rolls_out_continues_on_its_tangent():
    v, w = 30.0, math.radians(5.0)
    r = v / w
    ts = np.arange(0.0, 121.0)
    p0, v0 = np.array([[0.0, 0.0]]), np.array([[v, 0.0]])
    free = predict_tracks(p0, v0, np.array([w]), ts)
    capped = predict_tracks(p0, v0, np.array([w]), ts, max_turn_rad=math.pi / 2)
    t_roll = (math.pi / 2) / w                                        # 18 s
    before = ts <= t_roll
    np.testing.assert_array_equal(capped[before], free[before])
    # after a quarter turn from heading +x: at (r, r), heading +y, then straight along +y
    after = ts > t_roll
    np.testing.assert_allclose(capped[after, 0, 0], r, atol=1e-9)
    np.testing.assert_allclose(capped[after, 0, 1], r + v * (ts[after] - t_roll), atol=1e-9)
    # the same from heading 30 deg turning left by 60 deg: then straight at heading -30 deg
    c30, s30 = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    p1, v1 = np.array([[10.0, 20.0]]), np.array([[v * c30, v * s30]])
    t60 = math.radians(60.0) / w
    out = predict_tracks(p1, v1, np.array([-w]), ts, max_turn_rad=math.radians(60.0))[:, 0]
    at_roll = predict_tracks(p1, v1, np.array([-w]), np.array([t60]))[0, 0]
    late = ts > t60
    np.testing.assert_allclose(out[late], at_roll + (ts[late] - t60)[:, None] * v * np.array([c30, -s30]), atol=1e-9)
    # straight intruders are unaffected; the default hypotheses stop turning after a half turn
    np.testing.assert_array_equal(predict_tracks(p0, v0, np.zeros(1), ts, max_turn_rad=0.1),
                                  predict_tracks(p0, v0, np.zeros(1), ts))
    arc = hypotheses(p0, v0, np.array([w]), ts).tracks_m[:, 1]
    np.testing.assert_allclose(arc, predict_tracks(p0, v0, np.array([w]), ts, max_turn_rad=math.pi)[:, 0])
    assert np.max(np.abs(arc - free[:, 0])) > r    # the free arc circles back, the capped one flies away
    with pytest.raises(ValueError, match="max_turn_rad"):
        predict_tracks(p0, v0, np.array([w]), ts, max_turn_rad=-1.0)


def test_turning_intruder_scenario_loses_separation_unavoided_and_only_the_arc_sees_it_early():
    sc = load_scenario("uavcosim/scenarios/turning_intruder.toml")
    spec, t_turn = sc.intruders[0], sc.intruders[0].maneuvers[0].at_s
    u0 = np.asarray(sc.uav.position_m)
    u_vel = sc.uav.speed_mps * np.array([math.cos(sc.uav.heading_rad), math.sin(sc.uav.heading_rad)])
    ts = np.arange(0.0, 80.0, 0.01)
    intr, _ = intruder_state(spec, ts)
    sep = np.hypot(*(intr - (u0 + ts[:, None] * u_vel)).T)
    assert sep.min() < 10.0 < sc.planner.safety_distance_m          # 3.5 m at t = 32.7 s
    t_cpa = ts[sep.argmin()]
    assert 12.0 <= t_cpa - t_turn <= 16.0                            # the turn starts ~14 s before
    # just after the turn starts: the line (Eq. 7-10) misses by far, the arc at the true rate does not
    lead = np.arange(0.0, 40.0, 0.1)
    p, v = intruder_state(spec, t_turn + 0.5)
    u_now = u0 + (t_turn + 0.5) * u_vel
    own = u_now + lead[:, None] * u_vel
    line = predict_tracks(p[None], v[None], np.zeros(1), lead)[:, 0]
    arc = predict_tracks(p[None], v[None], np.array([spec.maneuvers[0].turn_rate_rps]), lead)[:, 0]
    assert np.hypot(*(line - own).T).min() > 4 * sc.planner.safety_distance_m
    assert np.hypot(*(arc - own).T).min() < 10.0
