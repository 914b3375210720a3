"""The paper's flatness reference (Sec. 3.4, Eq. 25-39; ``controller.reference = "paper"``): the Eq. 27 heading
transitions timed by Eq. 35, roll by Eq. 25-26, the Eq. 37 position polynomials, the roll bound over overlapping
transitions, the start, and the closed loop on Case 1."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.test_flatness import _straight_turn_straight, grid_path  # the flatness tests' paths
from uavcosim.airframe import G_MPS2
from uavcosim.planner.flatness import (
    EQ31_CONSTANT,
    FlatnessError,
    ReferenceStart,
    eq27_profile,
    eq33_peak_roll,
    eq35_min_settling_time,
)
from uavcosim.planner.paper_reference import MAX_STRETCH, MAX_TAIL_S, MIN_SETTLING_S, build_paper_reference

V = 30.0
PHI_MAX = math.radians(30.0)
CELL = 30.0   # tests.test_flatness.grid_path's cell
LEVEL = ReferenceStart(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


CORNER90 = np.array([[0.0, 0.0], [600.0, 0.0], [600.0, 600.0]])


def dense(ref, dt=0.005):
    return ref.sample_many(np.arange(ref.t0_s, ref.t_end_s, dt))


# ------------------------------------------------------------------------------------ Eq. 27-35 on one corner
def test_single_90_deg_corner_peaks_at_the_roll_limit_by_eq33_at_eq35():
    """One 90-deg corner: one transition, t_s = Eq. 35 at the roll limit (no stretch), its peak roll is Eq. 33 at
    that t_s, i.e. the limit itself (Eq. 34 with equality), reached t_s / 5.83 after the transition starts."""
    ref = build_paper_reference(CORNER90, 0.0, LEVEL, V, PHI_MAX)
    tr = ref.transitions
    assert len(tr["amplitude_rad"]) == 1
    R, ts, tau = tr["amplitude_rad"][0], tr["settling_s"][0], tr["start_s"][0]
    assert R == pytest.approx(math.pi / 2)
    assert ts == pytest.approx(eq35_min_settling_time(R, V, PHI_MAX), rel=1e-12)
    s = dense(ref, 0.001)
    i = int(np.argmax(np.abs(s.roll_rad)))
    assert abs(s.roll_rad[i] - eq33_peak_roll(R, ts, V)) <= 1e-3
    assert abs(s.roll_rad[i] - PHI_MAX) <= 1e-3
    assert np.max(np.abs(s.roll_rad)) <= PHI_MAX + 1e-12
    assert s.t_s[i] - tau == pytest.approx(ts / EQ31_CONSTANT, abs=0.01)
    assert tr["peak_roll_rad"][0] == pytest.approx(PHI_MAX, abs=1e-9)


def test_heading_is_eq27_and_settles_within_5_percent_at_ts():
    """The heading of the corner is exactly Eq. 27 with omega_n = 5.83 / t_s (Eq. 31): within 5 % of the final
    heading at t_s (Eq. 30; 5.83 is in fact the 2 % band), and not yet at 0.6 t_s."""
    ref = build_paper_reference(CORNER90, 0.0, LEVEL, V, PHI_MAX)
    tr = ref.transitions
    R, ts, tau = tr["amplitude_rad"][0], tr["settling_s"][0], tr["start_s"][0]
    t = ref.grid_times_s
    t = t[(t >= tau) & (t <= tau + 2.0 * ts)]
    f, fd, fdd = eq27_profile(t - tau, R, EQ31_CONSTANT / ts)
    s = ref.sample_many(t)
    np.testing.assert_allclose(s.yaw_rad, f, atol=1e-12)
    np.testing.assert_allclose(s.yaw_rate_rps, fd, atol=1e-12)
    np.testing.assert_allclose(s.yaw_acc_rps2, fdd, atol=1e-12)
    assert abs(ref.sample(tau + ts).yaw_rad - R) <= 0.05 * R
    assert abs(ref.sample(tau + 0.6 * ts).yaw_rad - R) > 0.05 * R


def test_yaw_rate_is_the_true_derivative_of_eq27_not_eq28_as_printed():
    """Eq. 28 as printed (w^2 R e^(-w t)) is not the derivative of Eq. 27; the reference uses the true one
    (w^2 R t e^(-w t)), which is zero when the transition starts and agrees with the heading's slope."""
    ref = build_paper_reference(CORNER90, 0.0, LEVEL, V, PHI_MAX, dt_s=0.005)
    tau = ref.transitions["start_s"][0]
    s = dense(ref, 0.005)
    num = np.gradient(s.yaw_rad, s.t_s)
    np.testing.assert_allclose(s.yaw_rate_rps[1:-1], num[1:-1], atol=2e-4)
    assert abs(ref.sample(tau + 0.005).yaw_rate_rps) < 1e-3


def test_roll_is_eq25_and_its_rates_are_eq26_and_its_derivative():
    """phi = atan(V psi_dot / g) (Eq. 25) at every grid point; phi_dot (Eq. 26) and phi_ddot agree with the slopes
    of phi and phi_dot (away from the transition starts, where Eq. 27's psi_ddot jumps)."""
    w = grid_path(0, [(6, 1), (6, 1), (8, -2), (8, 0)])
    ref = build_paper_reference(w, 0.0, ReferenceStart(0.0, 5.0, 0.1, 0.0, 0.2, 0.0), V, PHI_MAX, dt_s=0.002)
    g = ref.grid_times_s
    s = ref.sample_many(g)
    np.testing.assert_allclose(s.roll_rad, np.arctan(V * s.yaw_rate_rps / G_MPS2), atol=1e-12)
    near_start = np.min(np.abs(g[:, None] - ref.transitions["start_s"][None, :]), axis=1) < 0.01
    ok = ~near_start
    ok[[0, -1]] = False
    np.testing.assert_allclose(s.roll_rate_rps[ok], np.gradient(s.roll_rad, g)[ok], atol=2e-3)
    np.testing.assert_allclose(s.roll_acc_rps2[ok], np.gradient(s.roll_rate_rps, g)[ok], atol=5e-3)


def test_corner_transition_is_centred_on_the_corner():
    """The transition's yaw-rate centroid (2 / omega_n after its start) is at the time the path reaches the corner
    at V, so the heading-integrated flight leaves a 45-deg corner on the next leg's line (to first order in R3:
    measured 3.8 m off, against 69 m if the transition started at the corner)."""
    w = grid_path(0, [(20, 1), (30, 0)])
    ref = build_paper_reference(w, 0.0, LEVEL, V, PHI_MAX)
    tr = ref.transitions
    wn = EQ31_CONSTANT / tr["settling_s"][0]
    assert tr["start_s"][0] + 2.0 / wn == pytest.approx(tr["corner_s"][0], abs=1e-9)
    assert tr["corner_s"][0] == pytest.approx(20 * CELL / V)
    s = dense(ref, 0.01)
    x = np.concatenate([[0.0], np.cumsum(V * np.cos(s.yaw_rad[:-1]) * 0.01)])
    y = np.concatenate([[0.0], np.cumsum(V * np.sin(s.yaw_rad[:-1]) * 0.01)])
    after = s.t_s > tr["start_s"][0] + 2.0 * tr["settling_s"][0]
    corner = w[20]
    off = np.abs((x[after] - corner[0]) - (y[after] - corner[1])) / math.sqrt(2.0)   # distance to the NE leg line
    assert np.max(off) < 6.0, np.max(off)


# ------------------------------------------------------------------------------------------- Eq. 36-39
def test_position_polynomials_meet_the_mdp_points_with_continuous_velocity():
    """x(t), y(t) pass through every MDP point at its time (Eq. 38-39: arc length at V); the velocity is continuous
    at every point (the two pieces share it); the fifth condition: each piece starts with the coordinated-turn
    acceleration V psi_dot_r of the heading reference there, normal to psi_r."""
    w = grid_path(0, [(3, 1), (2, 1), (4, -2), (3, 0)])
    dt = 0.0002
    ref = build_paper_reference(w, 0.0, ReferenceStart(0.0, 0.0, 0.3, 0.0, 0.1, 0.0), V, PHI_MAX, dt_s=dt)
    P, tp = ref.points_m, ref.point_times_s
    np.testing.assert_allclose(P[0], [0.0, 0.0])     # the start, the join point 3 s ahead, the path's points after it
    np.testing.assert_allclose(P[2:], w[4:])
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(P[1:], axis=0).T))])
    np.testing.assert_allclose(tp[1:] - tp[1], arc / V)
    s = ref.sample_many(tp)
    np.testing.assert_allclose(np.column_stack([s.x_m, s.y_m]), P, atol=1e-9)
    worst = 0.0
    for tk in tp[1:-1]:
        a = ref.sample_many(np.array([tk - 3 * dt, tk - 2 * dt, tk - dt, tk, tk + dt, tk + 2 * dt, tk + 3 * dt]))
        xy = np.column_stack([a.x_m, a.y_m])
        v_left, v_right = (xy[3] - xy[2]) / dt, (xy[4] - xy[3]) / dt
        g = math.ceil((tk - ref.t0_s) / dt - 1e-9) * dt + ref.t0_s     # grid points: no interpolation
        b = ref.sample_many(np.array([g, g + dt, g + 2 * dt]))
        acc_right = np.array([b.x_m[2] - 2 * b.x_m[1] + b.x_m[0], b.y_m[2] - 2 * b.y_m[1] + b.y_m[0]]) / dt**2
        assert np.hypot(*(v_left - v_right)) < 0.2, (tk, v_left, v_right)
        r = ref.sample(tk)
        want = V * r.yaw_rate_rps * np.array([-math.sin(r.yaw_rad), math.cos(r.yaw_rad)])
        assert np.hypot(*(acc_right - want)) < 0.2, (tk, acc_right, want)
        worst = max(worst, float(np.hypot(*want)))
    assert worst > 1.0   # the condition is not trivially zero
    # the start: the vehicle's position and velocity along its yaw
    a = ref.sample_many(np.array([0.0, dt]))
    v0 = np.array([a.x_m[1] - a.x_m[0], a.y_m[1] - a.y_m[0]]) / dt
    np.testing.assert_allclose(v0, V * np.array([math.cos(0.3), math.sin(0.3)]), atol=0.05)


def test_positions_stay_near_a_long_zigzag():
    """The fifth condition does not accumulate: on a 40-corner E/NE zigzag the polynomials stay within 5 m of
    the polyline after the join point (measured 3.1 m; the first piece, start to join point 90 m ahead, is a chord
    across the zigzag: 7.5 m)."""
    from uavcosim.planner.flatness import cross_track_m

    w = grid_path(0, [(1, 1), (1, -1)] * 20)
    ref = build_paper_reference(w, 0.0, LEVEL, V, PHI_MAX)
    s = ref.sample_many(np.arange(ref.point_times_s[1], ref.t_path_end_s, 0.05))
    assert np.max(cross_track_m(np.column_stack([s.x_m, s.y_m]), w)) < 5.0


# --------------------------------------------------------------------------------------- roll bound, overlap
def test_straight_path_has_zero_roll():
    w = np.column_stack([np.arange(0.0, 900.0, 30.0), np.full(30, 120.0)])
    ref = build_paper_reference(w, 5.0, ReferenceStart(0.0, 120.0, 0.0, 0.0, 0.0, 0.0), V, PHI_MAX)
    s = dense(ref, 0.01)
    assert np.max(np.abs(s.roll_rad)) == 0.0 and np.max(np.abs(s.yaw_rad)) == 0.0
    np.testing.assert_allclose(s.y_m, 120.0, atol=1e-9)


def test_overlapping_transitions_are_stretched_to_the_limit_not_beyond():
    """A U-turn of two 90-deg corners two cells apart: the summed Eq. 27 transitions would exceed the roll limit;
    their settling times are stretched until the sum peaks at the limit (within 2 %: the stretch is not
    excessive)."""
    w = grid_path(0, [(10, 2), (2, 2), (10, 0)])
    ref = build_paper_reference(w, 0.0, LEVEL, V, PHI_MAX)
    tr = ref.transitions
    assert np.all(tr["stretched"]) and ref.stretch_passes > 0
    assert np.all(tr["settling_s"] > tr["eq35_s"])
    s = dense(ref, 0.005)
    peak = np.max(np.abs(s.roll_rad))
    assert peak <= PHI_MAX + 1e-12
    assert peak >= 0.98 * PHI_MAX, math.degrees(peak)
    assert np.all(tr["peak_roll_rad"] <= PHI_MAX + 1e-12)   # each transition alone: Eq. 33 <= phi_max (Eq. 34)


@settings(max_examples=60, deadline=None)
@given(h0=st.integers(0, 7), legs=st.lists(st.tuples(st.integers(1, 6), st.integers(-2, 2)), min_size=1, max_size=8),
       dx=st.floats(-15, 15), dy=st.floats(-15, 15), dpsi=st.floats(-1.0, 1.0), roll=st.floats(-0.6, 0.6),
       limit_deg=st.sampled_from([20.0, 25.0, 30.0]), horizon=st.sampled_from([None, 10.0]))
def test_roll_within_the_limit_on_any_grid_path_and_start(h0, legs, dx, dy, dpsi, roll, limit_deg, horizon):
    """Any 8-connected grid path (turns up to 90 deg between legs of 1-6 cells), any start near it (offset, heading
    error, bank up to 34 deg, beyond the limit included): |phi_r| <= phi_max everywhere, |psi_dot| <= g tan phi_max
    / V, the start values are the vehicle's (roll clipped to the limit), and the final heading is the path's."""
    w = grid_path(h0, legs)
    lim = math.radians(limit_deg)
    h = math.atan2(w[1, 1] - w[0, 1], w[1, 0] - w[0, 0])
    start = ReferenceStart(dx, dy, h + dpsi, 0.0, roll, 0.0)
    ref = build_paper_reference(w, 3.0, start, V, lim, horizon_s=horizon)
    s = ref.sample_many(np.arange(3.0, ref.t_end_s + 1.0, 0.01))
    assert np.max(np.abs(s.roll_rad)) <= lim + 1e-12
    if not ref.roll_limited:   # else the stretch hit MAX_STRETCH and the roll is clipped: the test below
        assert np.max(np.abs(s.yaw_rate_rps)) <= G_MPS2 * math.tan(lim) / V * (1 + 1e-6)
    # bounded, however slowly it settles: at most MAX_TAIL_S after the path's length flown at V (the cap is measured
    # from the start's projection; t_path_end_s, when the Eq. 37 pieces reach the last point, can come ~1 s earlier)
    t_cap = 3.0 + float(np.sum(np.hypot(*np.diff(w, axis=0).T))) / V + MAX_TAIL_S
    assert ref.t_end_s <= t_cap + 0.02
    a = ref.sample(3.0)
    assert (a.x_m, a.y_m, a.yaw_rad) == pytest.approx((dx, dy, h + dpsi), abs=1e-9)
    assert a.roll_rad == pytest.approx(min(max(roll, -lim), lim), abs=1e-9)
    assert ref.start_projected == (abs(roll) > lim)
    settled = ref.t_end_s < ref.t_path_end_s + MAX_TAIL_S - 2.0   # not cut at MAX_TAIL_S with a transition under way
    if horizon is None and not ref.roll_limited and settled:
        d = w[-1] - w[-2]
        assert math.remainder(ref.sample(ref.t_end_s).yaw_rad - math.atan2(d[1], d[0]), 2 * math.pi) == \
            pytest.approx(0.0, abs=1e-4)


# ----------------------------------------------------------------------------------------------- the start
def test_banked_start_keeps_its_roll_and_turns_onto_the_path():
    """A vehicle banked at 20 deg, 10 m left of a straight path and 0.4 rad off its heading: the reference starts at
    its position, yaw and roll (Eq. 25 at the initial yaw rate); the first transition turns from its yaw toward the
    join point 3 s (90 m) ahead, a second one at the join point turns back onto the path's heading, and the
    initial-rate term has no net heading change (the final heading is the path's)."""
    w = np.column_stack([np.arange(0.0, 1500.0, 30.0), np.zeros(50)])
    start = ReferenceStart(0.0, 10.0, 0.4, 0.0, math.radians(20.0), 0.0)
    ref = build_paper_reference(w, 0.0, start, V, PHI_MAX)
    tr = ref.transitions
    a = ref.sample(0.0)
    assert (a.x_m, a.y_m, a.yaw_rad, a.roll_rad) == pytest.approx((0.0, 10.0, 0.4, math.radians(20.0)), abs=1e-12)
    assert tr["rate0_rps"][0] == pytest.approx(G_MPS2 * math.tan(math.radians(20.0)) / V)
    pull = math.atan2(10.0, 90.0)
    assert tr["amplitude_rad"][0] == pytest.approx(-pull - 0.4)
    assert tr["amplitude_rad"][1] == pytest.approx(pull) and tr["corner_s"][1] == pytest.approx(3.0)
    np.testing.assert_allclose(ref.points_m[1], [90.0, 0.0])
    assert ref.sample(ref.t_end_s).yaw_rad == pytest.approx(0.0, abs=1e-6)
    s = dense(ref, 0.01)
    assert np.max(np.abs(s.roll_rad)) <= PHI_MAX + 1e-12


@pytest.mark.parametrize("path", ["grid45", "arc"])
def test_rebuild_mid_turn_continues_the_transitions_under_way(path):
    """Rebuilt mid-turn from its own state on the rest of its plan (as the loop does every replan: the plan from the
    vehicle's cell on), the reference continues the corners' transitions already under way (their remaining part,
    timed as before) instead of restarting the turn: the new reference is the old one (measured < 1e-4 deg; with
    the under-way transitions restarted at the rebuild instead, 18 deg of roll on the 45-deg grid corner)."""
    w = grid_path(0, [(20, 1), (30, 0)]) if path == "grid45" else _straight_turn_straight()
    lim = math.radians(25.0)
    ref = build_paper_reference(w, 0.0, LEVEL, V, lim)
    for t1 in (14.0, 17.0, 20.0) if path == "grid45" else (8.0, 10.0, 12.0):
        a = ref.sample(t1)
        k = int(np.argmin(np.hypot(w[:, 0] - a.x_m, w[:, 1] - a.y_m)))
        start = ReferenceStart(a.x_m, a.y_m, a.yaw_rad, a.yaw_rate_rps, a.roll_rad, a.roll_rate_rps)
        ref2 = build_paper_reference(w[max(k - 1, 0):], t1, start, V, lim)
        ts = np.arange(t1, t1 + 3.0, 0.05)
        s1, s2 = ref.sample_many(ts), ref2.sample_many(ts)
        assert np.max(np.abs(np.degrees(s1.roll_rad - s2.roll_rad))) < 0.01, t1
        assert np.max(np.abs(np.degrees(s1.yaw_rad - s2.yaw_rad))) < 0.01, t1


def test_horizon_limits_the_build_and_single_waypoint_flies_straight():
    w = grid_path(0, [(60, 1), (60, 0)])
    ref = build_paper_reference(w, 7.0, LEVEL, V, PHI_MAX, horizon_s=10.0)
    assert ref.t_end_s == pytest.approx(17.0)
    full = build_paper_reference(w, 7.0, LEVEL, V, PHI_MAX)
    assert full.t_end_s > full.t_path_end_s > 7.0 + 60 * CELL / V
    one = build_paper_reference(np.array([[5.0, 5.0]]), 0.0, ReferenceStart(0, 0, 1.0, 0, 0, 0), V, PHI_MAX)
    s = dense(one, 0.05)
    assert np.max(np.abs(s.roll_rad)) == 0.0 and np.allclose(s.yaw_rad, 1.0)


@pytest.mark.parametrize("kw", [dict(speed_mps=0.0), dict(speed_mps=-3.0), dict(speed_mps=math.nan),
                                dict(max_roll_rad=0.0), dict(max_roll_rad=math.radians(85.0)),
                                dict(t0_s=math.inf), dict(horizon_s=0.0), dict(horizon_s=math.nan),
                                dict(start=ReferenceStart(math.nan, 0, 0, 0, 0, 0)),
                                dict(start=ReferenceStart(0, 0, 0, 0, math.inf, 0)),
                                dict(waypoints_m=np.array([[0.0, math.nan], [1.0, 1.0]])),
                                dict(waypoints_m=np.zeros((3, 3))), dict(waypoints_m=np.zeros((0, 2)))])
def test_bad_input_raises_flatness_error(kw):
    args = dict(waypoints_m=CORNER90, t0_s=0.0, start=LEVEL, speed_mps=V, max_roll_rad=PHI_MAX)
    args.update(kw)
    horizon = args.pop("horizon_s", None)
    with pytest.raises(FlatnessError):
        build_paper_reference(args["waypoints_m"], args["t0_s"], args["start"], args["speed_mps"],
                              args["max_roll_rad"], horizon_s=horizon)


def test_small_heading_changes_use_the_settling_floor():
    """Eq. 35 scales with R3; a 5-deg change at its Eq. 35 bound would still hit the roll limit within 0.2 s.
    The floor keeps t_s >= MIN_SETTLING_S (peak roll then Eq. 33 at the floor, well below the limit)."""
    w = np.array([[0.0, 0.0], [600.0, 0.0], [600.0 + 600.0 * math.cos(0.087), 600.0 * math.sin(0.087)]])
    ref = build_paper_reference(w, 0.0, LEVEL, V, PHI_MAX)
    tr = ref.transitions
    assert tr["eq35_s"][0] < MIN_SETTLING_S == tr["settling_s"][0]
    peak = np.max(np.abs(dense(ref, 0.005).roll_rad))
    assert peak == pytest.approx(eq33_peak_roll(0.087, MIN_SETTLING_S, V), abs=1e-3)
    assert peak < 0.5 * PHI_MAX


def test_build_time_of_a_loop_reference():
    """The loop builds a 10-s reference every replan (1 s): a few ms on a dense kinematic plan (445 points)."""
    r = 205.0
    s = np.arange(0, 400, 5.0)
    a = np.arange(0, math.pi / 2, 5 / r)
    s2 = np.arange(0, 1500, 5.0)
    w = np.vstack([np.column_stack([s, 0 * s]), np.column_stack([400 + r * np.sin(a), r * (1 - np.cos(a))]),
                   np.column_stack([400 + r + 0 * s2, r + s2])])
    start = ReferenceStart(1.0, 2.0, 0.05, 0.0, 0.1, 0.0)
    build_paper_reference(w, 0.0, start, V, math.radians(25.0), horizon_s=10.0)
    times = []
    for _ in range(15):
        t = time.perf_counter()
        build_paper_reference(w, 0.0, start, V, math.radians(25.0), horizon_s=10.0)
        times.append(time.perf_counter() - t)
    assert np.median(times) < 0.015, np.median(times)


def test_registered_as_paper_and_guidance_stays_the_default():
    from uavcosim.planner.references import reference_builder
    from uavcosim.scenario import ControllerSpec, ReferenceKind

    assert reference_builder("paper") is build_paper_reference
    assert ControllerSpec().reference is ReferenceKind.GUIDANCE


# ----------------------------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
def test_case1_closed_loop_with_the_paper_reference(plant):
    """``controller.reference = "paper"`` on Case 1 (kinematic planner model): the target is reached collision-free,
    within the roll limit (30 deg) and the deflection limits; the reference's roll within its own limit (25 deg).
    Measured (simplified / jsbsim): roll 24.8 / 24.5 deg, aileron 1.9 / 1.9 deg, rudder 5.2 / 5.4 deg; the roll
    tracking error is 1.5 / 1.7 deg (the guidance reference: 0.23 / 0.25 deg), from the Eq. 27 roll-rate steps."""
    from uavcosim import load_scenario, replace, simulate
    from uavcosim.resources import scenario_path

    sc = replace(load_scenario(scenario_path("case1_static")), **{"controller.reference": "paper"})
    r = simulate(sc, plant=plant, progress=False)
    s, c = r.summary, sc.controller
    assert s.outcome == "reached_target" and s.collision_free, (s.outcome, s.reason)
    assert s.max_abs_roll_deg <= c.max_roll_deg
    assert s.max_abs_aileron_deg <= c.max_aileron_deg + 1e-9 and s.max_abs_rudder_deg <= c.max_rudder_deg + 1e-9
    assert np.max(np.abs(r["roll_ref_deg"])) <= c.reference_max_roll_deg + 1e-9


# ------------------------------------------------------------------------------------ where the aircraft flies
def test_flown_positions_are_the_heading_integral_and_cut_the_corner_the_polynomial_keeps():
    """flown_xy_many is the integral of V (cos psi_r, sin psi_r) (the aircraft tracking the reference's heading);
    on a grid path's 90-deg corner it cuts inside the corner by tens of metres, while the Eq. 37 positions pass
    through the corner's cell centres."""
    w = grid_path(0, [(10, 2), (10, 0)])               # east 300 m, then north
    ref = build_paper_reference(w, 0.0, LEVEL, V, math.radians(25.0))
    ts = np.arange(0.0, ref.t_end_s, 0.01)
    s = ref.sample_many(ts)
    ex = np.concatenate([[0.0], np.cumsum(0.01 * V * np.cos(s.yaw_rad[:-1]))])
    ey = np.concatenate([[0.0], np.cumsum(0.01 * V * np.sin(s.yaw_rad[:-1]))])
    flown = ref.flown_xy_many(ts)
    assert np.max(np.hypot(flown[:, 0] - ex, flown[:, 1] - ey)) < 1.0   # Euler at 10 ms against the trapezoid
    corner = np.array([300.0, 0.0])
    poly = ref.xy_many(ts)
    assert np.min(np.hypot(*(poly - corner).T)) < 5.0                   # Eq. 37 passes the corner
    assert np.min(np.hypot(*(flown - corner).T)) > 30.0                  # the aircraft does not


def test_the_paper_models_plan_check_tests_where_the_aircraft_flies():
    """A rectangle inside the corner that the heading cuts but the Eq. 37 positions avoid: the plan-check of the
    paper model (GridReplanner._violation) must see it."""
    from uavcosim import load_scenario, replace
    from uavcosim.planner.grid_replanner import GridReplanner
    from uavcosim.resources import scenario_path
    from uavcosim.scenario import Rect

    w = grid_path(0, [(10, 2), (10, 0)])
    ref = build_paper_reference(w, 0.0, LEVEL, V, math.radians(25.0))
    ts = np.arange(0.0, 10.0, 0.25)
    flown, poly = ref.flown_xy_many(ts), ref.xy_many(ts)
    # a small block where the flown path passes and the polynomial does not
    k = int(np.argmax(np.hypot(*(flown - poly).T)))
    cx, cy = flown[k]
    rect = Rect(min_m=(cx - 5.0, cy - 5.0), max_m=(cx + 5.0, cy + 5.0))
    from uavcosim.world import rect_clearance
    assert np.min(rect_clearance((rect,), poly)) > 5.0
    sc = replace(load_scenario(scenario_path("case1_static")), forbidden=(rect,),
                 **{"planner.model": "paper", "controller.reference": "paper"})
    assert GridReplanner(sc)._violation(ref, 0.0) is not None


def test_a_path_the_stretch_cannot_fix_gives_a_bounded_reference_with_the_roll_clipped():
    """Found by a search like the property test's: a start banked at 30 deg against a 20 deg limit, on a path of
    90-deg corners one to two legs apart, is a sum the stretch does not bring within the limit. Uncapped, the
    settling times grew to hours and the build asked for gigabytes. Now the stretch stops at MAX_STRETCH, the flag
    says so, the roll is clipped to the limit and the reference stays short (it is built in well under a second)."""
    w = grid_path(6, [(6, 1), (4, 1), (4, 2), (6, 2), (6, 1), (3, -2)])
    start = ReferenceStart(14.6, 5.4, -2.3107963267948968, 0.0, 0.52, 0.0)
    lim = math.radians(20.0)
    t = time.perf_counter()
    ref = build_paper_reference(w, 3.0, start, V, lim)
    assert time.perf_counter() - t < 5.0
    assert ref.roll_limited
    assert np.max(ref.transitions["settling_s"] / np.maximum(ref.transitions["eq35_s"], MIN_SETTLING_S)) <= \
        MAX_STRETCH * (1 + 1e-9)
    s = ref.sample_many(ref.grid_times_s)
    assert np.max(np.abs(s.roll_rad)) <= lim + 1e-12
    assert ref.t_end_s <= ref.t_path_end_s + MAX_TAIL_S + 1.0
    assert ref.grid_times_s.size < 60_000
