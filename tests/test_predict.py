"""Closest-approach prediction (paper Sec. 3.1, Eq. 7-10): analytic cases and vectorised == scalar."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavcosim.planner.predict import predict_conflict_scalar, predict_conflicts

R_SAFE = 50.0
LOOK = 60.0


def one(own_p, own_v, p, v, r=R_SAFE, look=LOOK):
    pred = predict_conflicts(np.array(own_p), np.array(own_v), np.array([p]), np.array([v]), r, look)
    return float(pred.miss_m[0]), float(pred.t_cpa_s[0]), bool(pred.conflict[0])


def test_head_on_zero_miss():
    miss, t, c = one((0, 0), (30, 0), (1000, 0), (-30, 0))
    assert miss == pytest.approx(0.0, abs=1e-9)
    assert t == pytest.approx(1000 / 60)
    assert c


@pytest.mark.parametrize("offset, conflict", [(40.0, True), (50.0, True), (60.0, False)])
def test_head_on_offset_uses_eq10_direction(offset, conflict):
    """Eq. 10: a conflict when the miss distance is AT MOST r_safe (the prose of Sec. 3.1 says the reverse)."""
    miss, t, c = one((0, 0), (30, 0), (1000, offset), (-30, 0))
    assert miss == pytest.approx(offset)
    assert t == pytest.approx(1000 / 60)
    assert c is conflict


def test_crossing_same_point_same_time():
    # own reaches (300, 0) at t = 10; the intruder flying +y reaches it at the same time
    miss, t, c = one((0, 0), (30, 0), (300, -300), (0, 30))
    assert miss == pytest.approx(0.0, abs=1e-9)
    assert t == pytest.approx(10.0)
    assert c


def test_crossing_late_intruder_misses_by_geometry():
    # d = (300, -390), Vr = (-30, 30): t_cpa = 20700 / 1800 = 11.5 s, d_m = (-45, -45)
    miss, t, c = one((0, 0), (30, 0), (300, -390), (0, 30))
    assert t == pytest.approx(11.5)
    assert miss == pytest.approx(45 * math.sqrt(2))
    assert not c


def test_parallel_same_velocity_keeps_distance():
    miss, t, c = one((0, 0), (30, 0), (0, 40), (30, 0))
    assert (miss, t) == (pytest.approx(40.0), 0.0)
    assert c   # already inside the safety distance and staying there
    miss, t, c = one((0, 0), (30, 0), (0, 80), (30, 0))
    assert miss == pytest.approx(80.0) and not c


def test_diverging_closest_approach_in_the_past():
    # the intruder is behind and flies away: closest approach was 10 s ago, no conflict although miss = 0
    miss, t, c = one((0, 0), (30, 0), (-300, 0), (0, 0))
    assert t == pytest.approx(-10.0)
    assert miss == pytest.approx(0.0, abs=1e-9)
    assert not c


def test_beyond_lookahead_is_no_conflict():
    miss, t, c = one((0, 0), (30, 0), (6000, 0), (-30, 0))
    assert t == pytest.approx(100.0) and miss == pytest.approx(0.0, abs=1e-9)
    assert not c
    assert one((0, 0), (30, 0), (6000, 0), (-30, 0), look=120.0)[2]


def test_cpa_is_the_minimum_of_the_sampled_separation():
    rng = np.random.default_rng(5)
    for _ in range(50):
        p1, v1, p2, v2 = rng.normal(0, 500, 2), rng.normal(0, 30, 2), rng.normal(0, 500, 2), rng.normal(0, 30, 2)
        miss, t, _ = one(p1, v1, p2, v2)
        ts = np.linspace(t - 5, t + 5, 2001)
        sep = np.hypot(*((p2 - p1)[:, None] + (v2 - v1)[:, None] * ts[None, :]))
        assert miss == pytest.approx(sep.min(), rel=1e-6, abs=1e-6)
        assert ts[np.argmin(sep)] == pytest.approx(t, abs=0.01)


def test_vectorised_equals_scalar():
    rng = np.random.default_rng(7)
    K = 200
    own_p, own_v = rng.normal(0, 300, 2), rng.normal(0, 30, 2)
    pos, vel = rng.normal(0, 600, (K, 2)), rng.normal(0, 30, (K, 2))
    vel[:5] = own_v          # zero relative velocity
    pos[5:10] = own_p + rng.normal(0, 30, (5, 2))
    pred = predict_conflicts(own_p, own_v, pos, vel, 150.0, 20.0)
    assert pred.miss_m.shape == pred.t_cpa_s.shape == pred.conflict.shape == (K,)
    for k in range(K):
        m, t, c = predict_conflict_scalar(tuple(own_p), tuple(own_v), tuple(pos[k]), tuple(vel[k]), 150.0, 20.0)
        assert pred.miss_m[k] == pytest.approx(m, rel=1e-9, abs=1e-9)
        assert pred.t_cpa_s[k] == pytest.approx(t, rel=1e-9, abs=1e-12)
        assert bool(pred.conflict[k]) is c
    assert pred.conflict.any() and not pred.conflict.all()


def test_no_intruders_and_shape_errors():
    pred = predict_conflicts(np.zeros(2), np.ones(2), np.zeros((0, 2)), np.zeros((0, 2)), 50.0, 60.0)
    assert pred.miss_m.shape == (0,)
    with pytest.raises(ValueError):
        predict_conflicts(np.zeros(2), np.ones(2), np.zeros((2, 2)), np.zeros((3, 2)), 50.0, 60.0)


def test_few_intruder_path_equals_vectorised_path():
    """Up to SMALL_K intruders the floats path runs; it must give the vectorised path's numbers."""
    from uavcosim.planner.predict import SMALL_K

    rng = np.random.default_rng(11)
    K = 64
    own_p, own_v = rng.normal(0, 300, 2), rng.normal(0, 30, 2)
    pos, vel = rng.normal(0, 600, (K, 2)), rng.normal(0, 30, (K, 2))
    vel[:3] = own_v
    whole = predict_conflicts(own_p, own_v, pos, vel, 150.0, 20.0)
    for lo in range(0, K, SMALL_K):
        part = predict_conflicts(own_p, own_v, pos[lo:lo + SMALL_K], vel[lo:lo + SMALL_K], 150.0, 20.0)
        np.testing.assert_allclose(part.miss_m, whole.miss_m[lo:lo + SMALL_K], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(part.t_cpa_s, whole.t_cpa_s[lo:lo + SMALL_K], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(part.conflict, whole.conflict[lo:lo + SMALL_K])
