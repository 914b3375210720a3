"""Flatness reference (Sec. 3.4): roll bound, start continuity, flat consistency, Eq. 27-35, path following."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavcosim.airframe import G_MPS2
from uavcosim.planner.flatness import (
    FlatnessError,
    ReferenceStart,
    build_reference,
    cross_track_m,
    eq27_profile,
    eq33_peak_roll,
    eq35_min_settling_time,
    omega_from_settling_time,
)

V = 30.0
PHI_MAX = math.radians(25.0)
CELL = 30.0
R_MIN = V * V / (G_MPS2 * math.tan(PHI_MAX))   # 197 m
DIRS = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]


def grid_path(h0: int, legs: list[tuple[int, int]]) -> np.ndarray:
    """Cell-centre polyline: each leg is (cells, turn in 45-deg units applied after it)."""
    h, p, pts = h0, np.zeros(2), [np.zeros(2)]
    for n, turn in legs:
        for _ in range(n):
            p = p + CELL * np.array(DIRS[h % 8], dtype=float)
            pts.append(p.copy())
        h += turn
    return np.array(pts)


def corner90() -> np.ndarray:
    return grid_path(0, [(19, 2), (19, 0)])


def zigzag(n: int = 40) -> np.ndarray:
    """E, NE, E, NE, ...: a 45-deg turn at every 1-s step."""
    pts, p = [np.zeros(2)], np.zeros(2)
    for k in range(n):
        p = p + CELL * np.array([1.0, 1.0 if k % 2 == 0 else 0.0])
        pts.append(p.copy())
    return np.array(pts)


def on_path_start(w: np.ndarray) -> ReferenceStart:
    return ReferenceStart(float(w[0, 0]), float(w[0, 1]), math.atan2(w[1, 1] - w[0, 1], w[1, 0] - w[0, 0]), 0.0, 0.0,
                          0.0)


def dense(ref, t_to=None, dt=0.005):
    return ref.sample_many(np.arange(ref.t0_s, ref.t_end_s if t_to is None else t_to, dt))


def path_ct(ref, w):
    s = dense(ref, ref.t_path_end_s, 0.01)
    return cross_track_m(np.column_stack([s.x_m, s.y_m]), w)


# ------------------------------------------------------------------------------------------- the paper
def test_eq27_to_35_single_transition():
    """Eq. 27 with t_s from Eq. 35 peaks at exactly phi_max (Eq. 33) at t = t_s / 5.83 and then settles."""
    r3 = math.pi / 2
    ts = eq35_min_settling_time(r3, V, PHI_MAX)
    assert ts == pytest.approx(5.83 * V * r3 * math.exp(-1) / (G_MPS2 * math.tan(PHI_MAX)))
    w = omega_from_settling_time(ts)
    t = np.linspace(0, 3 * ts, 300001)
    psi, psid, psidd = eq27_profile(t, r3, w)
    roll = np.arctan(V * psid / G_MPS2)                       # Eq. 25
    assert roll.max() == pytest.approx(PHI_MAX, abs=1e-6)     # Eq. 34 met with equality
    assert t[np.argmax(roll)] == pytest.approx(ts / 5.83, rel=1e-3)
    assert eq33_peak_roll(r3, ts, V) == pytest.approx(PHI_MAX)
    # 5.83 is the 2 % band of (1 + w t) e^(-w t) (the paper's Eq. 30 says 5 %): settled to 2 % at t_s
    assert abs(np.interp(ts, t, psi) - r3) / r3 == pytest.approx(0.0201, abs=1e-3)
    # a slower transition (t_s above the Eq. 35 bound) keeps the roll strictly inside
    _, psid2, _ = eq27_profile(t, r3, omega_from_settling_time(1.2 * ts))
    assert np.arctan(V * psid2 / G_MPS2).max() < PHI_MAX
    np.testing.assert_allclose(np.gradient(psi, t)[1:-1], psid[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(psid, t)[1:-1], psidd[1:-1], atol=1e-6)


def test_heading_change_time_vs_eq35():
    """A 90-deg corner: the reference's heading reaches 95 % of the change no sooner than R / psi_dot_max (the
    bound of any profile with |phi| <= phi_max) and sooner than the paper's Eq. 27 shape with the Eq. 35 settling
    time, which reaches phi_max only for an instant; the roll bound holds throughout."""
    w = corner90()
    ref = build_reference(w, 0.0, on_path_start(w), V, PHI_MAX)
    s = dense(ref, dt=0.01)
    turning = s.t_s[np.abs(s.yaw_rate_rps) > 1e-4]
    t_on = turning[0]
    t_95 = s.t_s[np.nonzero(s.yaw_rad >= 0.95 * math.pi / 2)[0][0]]
    psi_dot_max = G_MPS2 * math.tan(PHI_MAX) / V
    assert t_95 - t_on >= 0.95 * (math.pi / 2) / psi_dot_max
    _, psid, _ = eq27_profile(np.linspace(0, 60, 60001), math.pi / 2,
                              omega_from_settling_time(eq35_min_settling_time(math.pi / 2, V, PHI_MAX)))
    psi_eq27 = np.cumsum(psid) * 1e-3
    t95_eq27 = np.nonzero(psi_eq27 >= 0.95 * math.pi / 2)[0][0] * 1e-3
    assert t_95 - t_on < t95_eq27
    assert np.max(np.abs(s.roll_rad)) <= PHI_MAX


# ------------------------------------------------------------------------------------------- roll bound
@st.composite
def paths_and_starts(draw):
    h0 = draw(st.integers(0, 7))
    legs = draw(st.lists(st.tuples(st.integers(1, 8), st.integers(-2, 2)), min_size=1, max_size=8))
    w = grid_path(h0, legs)
    d0 = math.atan2(w[1, 1] - w[0, 1], w[1, 0] - w[0, 0])
    start = ReferenceStart(draw(st.floats(-15, 15)), draw(st.floats(-15, 15)), d0 + draw(st.floats(-math.pi, math.pi)),
                           draw(st.floats(-0.3, 0.3)), draw(st.floats(-PHI_MAX, PHI_MAX)), draw(st.floats(-1.0, 1.0)))
    return w, start


@settings(max_examples=60, deadline=None)
@given(ps=paths_and_starts(), t0=st.floats(0, 500))
def test_roll_bound_dense_sampling(ps, t0):
    """|phi_r| <= phi_max everywhere, for any grid path and any start (nonzero roll and rates included)."""
    w, start = ps
    ref = build_reference(w, t0, start, V, PHI_MAX)
    s = dense(ref, ref.t_end_s + 5.0, 0.003)
    assert np.max(np.abs(s.roll_rad)) <= PHI_MAX
    late = s.t_s > t0 + 8.0   # once the yaw-rate start blend has decayed (< 1e-6 rad/s), the Eq. 4 rate limit
    assert np.all(np.abs(s.yaw_rate_rps[late]) <= G_MPS2 * math.tan(PHI_MAX) / V + 1e-5)
    for t in np.linspace(t0 - 1.0, ref.t_end_s + 1.0, 97):                                         # the scalar path
        assert abs(ref.sample(float(t)).roll_rad) <= PHI_MAX


@settings(max_examples=40, deadline=None)
@given(ps=paths_and_starts())
def test_start_continuity(ps):
    """An admissible start (the usual case) is reproduced exactly: position, heading, roll and both rates."""
    w, start = ps
    ref = build_reference(w, 12.0, start, V, PHI_MAX)
    s0 = ref.sample(12.0)
    if not ref.start_projected:
        assert (s0.x_m, s0.y_m, s0.yaw_rad, s0.yaw_rate_rps, s0.roll_rad, s0.roll_rate_rps) == pytest.approx(
            (start.x_m, start.y_m, start.yaw_rad, start.yaw_rate_rps, start.roll_rad, start.roll_rate_rps), abs=1e-12)
    else:   # roll rate pushing out of the envelope: roll kept, rate projected onto the admissible interval
        assert (s0.x_m, s0.y_m, s0.yaw_rad, s0.yaw_rate_rps) == pytest.approx(
            (start.x_m, start.y_m, start.yaw_rad, start.yaw_rate_rps), abs=1e-12)
        assert s0.roll_rad == pytest.approx(start.roll_rad, abs=1e-12)
        assert abs(s0.roll_rate_rps) < abs(start.roll_rate_rps)
    # continuous just after the start (no jump inside the first grid step)
    s1 = ref.sample(12.0 + 1e-3)
    assert abs(s1.roll_rad - s0.roll_rad) < 2e-3 and abs(s1.yaw_rad - s0.yaw_rad) < 2e-3


def test_admissible_start_reproduced_near_limit():
    """The reference's own trajectory is admissible: a start at 24 deg rolling outward at 1.5 deg/s is kept."""
    w = corner90()
    start = ReferenceStart(0.0, 0.0, 0.0, 0.1, math.radians(24.0), math.radians(1.5))
    ref = build_reference(w, 0.0, start, V, PHI_MAX)
    assert not ref.start_projected
    assert ref.sample(0.0).roll_rate_rps == pytest.approx(math.radians(1.5))
    assert np.max(np.abs(dense(ref).roll_rad)) <= PHI_MAX


def test_start_beyond_limit_is_clipped():
    ref = build_reference(corner90(), 0.0, ReferenceStart(0.0, 0.0, 0.0, 0.0, math.radians(28.0), 0.0), V, PHI_MAX)
    assert ref.start_projected and ref.sample(0.0).roll_rad == pytest.approx(PHI_MAX)


# ------------------------------------------------------------------------------------------- consistency
def test_flat_consistency():
    """Derivatives are consistent, the position integrates V (cos psi, sin psi) (Eq. 1) and Eq. 25 holds."""
    w = zigzag()
    ref = build_reference(w, 3.0, ReferenceStart(0.0, 0.0, 0.3, 0.05, 0.1, -0.05), V, PHI_MAX)
    s = dense(ref, dt=0.02)
    t = s.t_s
    for f, fd, tol in ((s.roll_rad, s.roll_rate_rps, 2e-3), (s.yaw_rad, s.yaw_rate_rps, 1e-4),
                       (s.yaw_rate_rps, s.yaw_acc_rps2, 2e-3)):
        np.testing.assert_allclose(np.gradient(f, t)[2:-2], fd[2:-2], atol=tol)
    # roll_acc_rps2 may jump where the guidance command does (finite, by design): compare forward differences
    np.testing.assert_allclose(np.diff(s.roll_rate_rps) / np.diff(t), s.roll_acc_rps2[:-1], rtol=0.1, atol=1e-2)
    np.testing.assert_allclose(np.gradient(s.x_m, t)[2:-2], V * np.cos(s.yaw_rad[2:-2]), atol=5e-3)
    np.testing.assert_allclose(np.gradient(s.y_m, t)[2:-2], V * np.sin(s.yaw_rad[2:-2]), atol=5e-3)
    late = t > 3.0 + 8.0   # once the yaw-rate start blend has decayed
    np.testing.assert_allclose(s.roll_rad[late], np.arctan(V * s.yaw_rate_rps[late] / G_MPS2), atol=1e-5)


def test_coordinated_start_obeys_eq25_everywhere():
    phi0 = math.radians(10)
    start = ReferenceStart(0.0, 0.0, 0.0, G_MPS2 * math.tan(phi0) / V, phi0, 0.0)
    ref = build_reference(corner90(), 0.0, start, V, PHI_MAX)
    s = dense(ref)
    np.testing.assert_allclose(s.roll_rad, np.arctan(V * s.yaw_rate_rps / G_MPS2), atol=1e-5)   # interpolation only
    g = ref.sample_many(ref.grid_times_s)                                                    # exact on the grid
    np.testing.assert_allclose(g.roll_rad, np.arctan(V * g.yaw_rate_rps / G_MPS2), atol=1e-12)


def test_straight_after_end():
    ref = build_reference(corner90(), 0.0, on_path_start(corner90()), V, PHI_MAX)
    end = ref.sample(ref.t_end_s)
    assert abs(end.roll_rad) < 1e-3
    late = ref.sample(ref.t_end_s + 10.0)
    assert late.roll_rad == 0.0 and late.yaw_rate_rps == 0.0 and late.yaw_rad == end.yaw_rad
    assert (late.x_m - end.x_m, late.y_m - end.y_m) == pytest.approx(
        (10 * V * math.cos(end.yaw_rad), 10 * V * math.sin(end.yaw_rad)), abs=1e-9)
    assert ref.t_path_end_s <= ref.t_end_s


def test_single_waypoint_flies_straight_on():
    ref = build_reference(np.array([[5.0, 5.0]]), 0.0, ReferenceStart(0.0, 0.0, 0.5, 0.0, 0.0, 0.0), V, PHI_MAX)
    s = ref.sample(10.0)
    assert s.yaw_rad == pytest.approx(0.5, abs=1e-9) and s.x_m == pytest.approx(300 * math.cos(0.5), abs=1e-6)


@pytest.mark.parametrize("bad", [np.zeros((0, 2)), np.zeros((3, 3)), np.array([[0.0, np.nan], [1.0, 1.0]])])
def test_bad_waypoints(bad):
    with pytest.raises(FlatnessError):
        build_reference(bad, 0.0, ReferenceStart(0, 0, 0, 0, 0, 0), V, PHI_MAX)


def test_bad_speed_and_roll():
    w = corner90()
    with pytest.raises(FlatnessError):
        build_reference(w, 0.0, ReferenceStart(0, 0, 0, 0, 0, 0), 0.0, PHI_MAX)
    with pytest.raises(FlatnessError):
        build_reference(w, 0.0, ReferenceStart(0, 0, 0, 0, 0, 0), V, 0.0)


# ------------------------------------------------------------------------------------------- the path
def test_cross_track_90_deg_corner_near_geometric_limit():
    """A 90-deg grid corner cannot be flown closer than 0.293 R_min (58 m) at phi_max; we stay within 65 m."""
    w = corner90()
    ct = path_ct(build_reference(w, 0.0, on_path_start(w), V, PHI_MAX), w)
    assert 0.29 * R_MIN <= ct.max() <= 65.0


def test_cross_track_zigzag_within_a_cell():
    """45-deg turns at every 1-s step: the reference averages them, within one cell of the polyline."""
    w = zigzag()
    ref = build_reference(w, 0.0, ReferenceStart(0.0, 0.0, math.atan2(1, 2), 0.0, 0.0, 0.0), V, PHI_MAX)
    assert path_ct(ref, w).max() <= CELL


@settings(max_examples=40, deadline=None)
@given(h0=st.integers(0, 7), legs=st.lists(st.tuples(st.integers(5, 12), st.sampled_from([-1, 1, 0])),
                                            min_size=1, max_size=6))
def test_cross_track_bounded_on_45_deg_paths(h0, legs):
    """Paths with 45-deg turns and legs of >= 5 cells: within two cells of the polyline."""
    w = grid_path(h0, legs)
    assert path_ct(build_reference(w, 0.0, on_path_start(w), V, PHI_MAX), w).max() <= 2 * CELL


def test_xy_many_equals_sample_many_positions():
    import numpy as np

    from uavcosim.planner.flatness import ReferenceStart, build_reference

    wp = np.array([[15.0, 15.0], [315.0, 15.0], [615.0, 315.0]])
    ref = build_reference(wp, 2.0, ReferenceStart(15.0, 15.0, 0.0, 0.0, 0.0, 0.0), 30.0, np.radians(25.0),
                          horizon_s=20.0)
    ts = np.linspace(1.0, 40.0, 333)   # before the start, inside, and past the end of the built reference
    full = ref.sample_many(ts)
    np.testing.assert_allclose(ref.xy_many(ts), np.column_stack([full.x_m, full.y_m]), rtol=0, atol=1e-12)


def _straight_turn_straight(radius_m: float = 205.0) -> np.ndarray:
    """200 m east, a 90 deg turn toward +y on ``radius_m``, 300 m north: a kinematic plan's shape, every 5 m."""
    s = np.arange(0.0, 200.0, 5.0)
    a = np.arange(0.0, math.pi / 2, 5.0 / radius_m)
    s2 = np.arange(0.0, 300.0, 5.0)
    return np.vstack([np.column_stack([s, 0 * s]),
                      np.column_stack([200 + radius_m * np.sin(a), radius_m * (1 - np.cos(a))]),
                      np.column_stack([200 + radius_m + 0 * s2, radius_m + s2])])


@pytest.mark.parametrize("y0_m", [0.0, 15.0])
def test_curvature_feedforward_follows_a_flyable_turn_the_look_ahead_law_cuts(y0_m):
    """A kinematic plan is flyable: the reference follows its turn (R = 205 m, 1.04 R_min) within 1 m once the start
    offset has decayed (10 s), where the look-ahead law, built for the paper's 45-deg-a-second polylines, cuts it
    by 14 m (measured 0.66 / 1.49 m against 14.2 / 16.3 m). The roll bound holds either way."""
    w = _straight_turn_straight()
    start = ReferenceStart(0.0, y0_m, 0.0, 0.0, 0.0, 0.0)
    ts = np.arange(0.0, 25.0, 0.1)
    ct = {}
    for ff in (False, True):
        ref = build_reference(w, 0.0, start, 30.0, math.radians(25.0), curvature_feedforward=ff, horizon_s=40.0)
        s = ref.sample_many(ts)
        assert np.max(np.abs(s.roll_rad)) <= math.radians(25.0) + 1e-12
        ct[ff] = cross_track_m(np.column_stack([s.x_m, s.y_m]), w)[ts >= 10.0].max()
    assert ct[True] <= 2.0 and ct[False] >= 10.0, ct
