"""Longitudinal holds: signs, feed-forward, anti-windup (pure logic, no plant)."""

from __future__ import annotations

import math

import pytest

from uavcosim.airframe import AEROSONDE
from uavcosim.control.holds import HoldGains, LongitudinalHolds, elevator_per_g
from uavcosim.plants.base import Command, VehicleState

TRIM = Command(0.0, 0.0, -0.0774, 0.59)
THETA0 = 0.0404


def state(h=300.0, v=30.0, roll=0.0, pitch=THETA0, q=0.0, hdot=0.0) -> VehicleState:
    return VehicleState(0.0, 0.0, 0.0, h, v, 0.0, roll, 0.0, 0.0, 0.0, pitch, q, hdot)


def holds(**kw) -> LongitudinalHolds:
    return LongitudinalHolds(300.0, 30.0, TRIM, 0.02, theta_trim_rad=THETA0, **kw)


def test_on_reference_gives_the_trim():
    e, t = holds().command(state())
    assert e == pytest.approx(TRIM.elevator_rad) and t == pytest.approx(TRIM.throttle)


def test_too_low_pulls_up_and_too_slow_adds_throttle():
    e, _ = holds().command(state(h=290.0))
    assert e < TRIM.elevator_rad            # negative elevator = nose up (C_m_delta_e < 0)
    e, _ = holds().command(state(h=310.0))
    assert e > TRIM.elevator_rad
    _, t = holds().command(state(v=28.0))
    assert t > TRIM.throttle
    _, t = holds().command(state(v=32.0))
    assert t < TRIM.throttle


def test_pitch_rate_damps():
    e_up, _ = holds().command(state(q=0.2))   # pitching up -> push (more positive elevator)
    assert e_up > TRIM.elevator_rad


def test_turn_feed_forward_is_the_load_factor_of_eq3():
    g = HoldGains()
    e, _ = holds().command(state(roll=math.radians(30.0)))
    n = 1.0 / math.cos(math.radians(30.0))
    expected = TRIM.elevator_rad + g.elevator_per_g_rad * (n - 1) - g.k_theta * g.alpha_per_g_rad * (n - 1)
    assert e == pytest.approx(expected, rel=1e-9)
    assert e < TRIM.elevator_rad             # more lift: nose up


def test_elevator_per_g_from_the_books_static_balance():
    de, da = elevator_per_g(AEROSONDE, 30.0)
    c_l = AEROSONDE.mass_kg * 9.80665 / (0.5 * AEROSONDE.rho_kgpm3 * 900.0 * AEROSONDE.wing_area_m2)
    assert da == pytest.approx(c_l / AEROSONDE.c_l_alpha)
    assert AEROSONDE.c_m_alpha * da + AEROSONDE.c_m_delta_e * de == pytest.approx(0.0, abs=1e-12)
    g = HoldGains()
    assert (g.elevator_per_g_rad, g.alpha_per_g_rad) == pytest.approx((de, da), rel=2e-3)


def test_gains_for_airframe_carry_its_feed_forward():
    g = HoldGains.for_airframe(AEROSONDE, 25.0, k_v=0.2)
    assert (g.elevator_per_g_rad, g.alpha_per_g_rad) == pytest.approx(elevator_per_g(AEROSONDE, 25.0))
    assert g.k_v == 0.2 and g.k_h == HoldGains().k_h


def test_throttle_anti_windup():
    """Saturated at full throttle for a long time: the integrator stops, recovery is immediate."""
    h = holds()
    for _ in range(5000):
        _, t = h.command(state(v=20.0))
    assert t == 1.0
    _, t = h.command(state(v=31.0))          # over speed now: throttle leaves saturation at once
    assert t < 1.0


def test_altitude_anti_windup_and_pitch_limit():
    h = holds()
    for _ in range(5000):
        e, _ = h.command(state(h=200.0))      # 100 m low for 100 s
    g = h.gains
    # pitch command saturated at theta_max: elevator = trim - k_theta * theta_max (pitch at trim)
    assert e == pytest.approx(TRIM.elevator_rad - g.k_theta * g.theta_max_rad, rel=1e-9)
    e, _ = h.command(state(h=305.0))          # above now: the nose goes down within one tick
    assert e > TRIM.elevator_rad - g.k_theta * g.theta_max_rad


def test_bad_inputs():
    with pytest.raises(ValueError):
        LongitudinalHolds(300.0, 30.0, TRIM, 0.0)
    with pytest.raises(ValueError):
        LongitudinalHolds(300.0, -1.0, TRIM, 0.02)
    with pytest.raises(ValueError):
        HoldGains(k_h=-1.0)
