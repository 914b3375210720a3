"""Connectors from the measured pose onto the kinematic lattice (uavcosim.planner.connector)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavcosim.planner.connector import CONNECTOR_MAX_S, lattice_connectors

CELL_M, SPEED_MPS, RADIUS_M, LEAD_M = 30.0, 30.0, 236.5, 25.7


def _headings(pts):
    d = np.diff(pts, axis=0)
    return np.unwrap(np.arctan2(d[:, 1], d[:, 0])), np.hypot(d[:, 0], d[:, 1])


@pytest.mark.parametrize("seed", range(4))
def test_every_connector_is_flyable_and_lands_on_a_lattice_state(seed):
    rng = np.random.default_rng(seed)
    n = 0
    for _ in range(200):
        xy = rng.uniform(200.0, 1000.0, 2)
        yaw = float(rng.uniform(-math.pi, math.pi))
        for c in lattice_connectors(xy, yaw, CELL_M, RADIUS_M, SPEED_MPS, (40, 40), lead_m=LEAD_M):
            n += 1
            p = c.points_m
            th, ln = _headings(p)
            # starts at the vehicle, along its heading, straight for the lead
            assert np.allclose(p[0], xy)
            assert abs(math.remainder(th[0] - yaw, 2 * math.pi)) < 1e-9
            s = np.concatenate([[0.0], np.cumsum(ln)])
            assert np.allclose(np.diff(th[s[1:] <= LEAD_M - 1e-6]), 0.0, atol=1e-9)
            # never tighter than the radius (the turn of each chord over the chords around it)
            kappa = np.abs(np.diff(th)) / (0.5 * (ln[1:] + ln[:-1]))
            assert kappa.max() <= 1.0 / RADIUS_M * 1.02 + 1e-9
            # ends at the centre of its landing cell, along its lattice heading
            assert np.allclose(p[-1], (np.array(c.cell) + 0.5) * CELL_M, atol=1e-6)
            assert abs(math.remainder(th[-1] - c.heading * math.pi / 4, 2 * math.pi)) < 1e-6
            # timed on the aircraft's clock, no gap in the samples
            assert np.allclose(c.times_s, s / SPEED_MPS)
            assert ln.max() <= 5.0 + 1e-9 and c.duration_s <= CONNECTOR_MAX_S
    assert n > 1000


def test_on_a_lattice_state_the_shortest_connector_flies_straight_to_the_next_centre():
    cs = lattice_connectors(np.array([315.0, 315.0]), 0.0, CELL_M, RADIUS_M, SPEED_MPS, (40, 40), lead_m=LEAD_M)
    c = cs[0]
    assert c.cell == (11, 10) and c.heading == 0 and c.reversals == 0
    assert c.duration_s == pytest.approx(1.0)
    assert np.allclose(c.points_m[:, 1], 315.0)


def test_a_lateral_offset_on_the_heading_is_an_s_curve_and_a_heading_offset_a_single_turn():
    # 15 m off the row of centres, on its heading: onto that row only by an S-curve (one reversal)
    cs = lattice_connectors(np.array([315.0, 330.0]), 0.0, CELL_M, RADIUS_M, SPEED_MPS, (40, 40), lead_m=LEAD_M)
    on_heading = [c for c in cs if c.heading == 0]
    assert on_heading and all(c.reversals == 1 for c in on_heading)
    # 20 deg off: onto the nearer lattice heading there is one that turns one way only
    cs = lattice_connectors(np.array([315.0, 315.0]), math.radians(20.0), CELL_M, RADIUS_M, SPEED_MPS, (40, 40),
                            lead_m=LEAD_M)
    assert any(c.heading == 0 and c.reversals == 0 for c in cs)
    # the sum of the turns is the heading change: 20 deg, turned toward -psi
    c = next(c for c in cs if c.heading == 0 and c.reversals == 0)
    th, _ = _headings(c.points_m)
    assert th[-1] - th[0] == pytest.approx(-math.radians(20.0), abs=1e-6)


def test_landings_outside_the_grid_are_not_offered():
    cs = lattice_connectors(np.array([1185.0, 600.0]), 0.0, CELL_M, RADIUS_M, SPEED_MPS, (40, 40), lead_m=LEAD_M)
    assert all(0 <= c.cell[0] < 40 and 0 <= c.cell[1] < 40 for c in cs)
    assert not any(c.heading == 0 for c in cs)   # 15 m from the east edge, heading east: no room


@pytest.mark.parametrize("bad", [dict(cell_m=0.0), dict(radius_m=-1.0), dict(speed_mps=math.nan),
                                 dict(lead_m=-1.0), dict(yaw_rad=math.inf)])
def test_bad_input_is_refused(bad):
    kw = dict(xy_m=np.array([300.0, 300.0]), yaw_rad=0.0, cell_m=CELL_M, radius_m=RADIUS_M, speed_mps=SPEED_MPS,
              grid_shape=(40, 40), lead_m=LEAD_M)
    kw.update(bad)
    with pytest.raises(ValueError):
        lattice_connectors(**kw)
