"""The ONE mapping of project commands onto JSBSim (uavcosim.plants.jsbsim.surface_norms) gives the
book's signs on the aerosonde and on JSBSim's shipped c172x: positive aileron rolls right wing down,
positive rudder yaws nose left (C_n_delta_r < 0) and rolls right (C_ell_delta_r > 0), positive
elevator pitches nose down."""

from __future__ import annotations

import math

import pytest

from uavcosim.airframe import AEROSONDE
from uavcosim.plants.base import Command, InitialCondition, Limits
from uavcosim.plants.jsbsim import NOMINAL_SCALE, JSBSimPlant, surface_norms
from uavcosim.plants.jsbsim_props import P

CASES = [("aerosonde", 30.0), ("c172x", 50.0)]


def _trimmed(name: str, speed: float) -> JSBSimPlant:
    plant = JSBSimPlant(name)
    plant.reset(InitialCondition(0.0, 0.0, 0.0, speed, 300.0))
    return plant


def test_surface_norms_saturate_at_eq6_and_keep_sign():
    lim = Limits(math.radians(25.0), math.radians(30.0))
    a, e, r, t = surface_norms(Command(1.0, -1.0, 0.1, 1.7), lim, NOMINAL_SCALE)
    assert a == pytest.approx(1.0) and r == pytest.approx(-1.0)      # 57 deg -> 25 deg, -57 -> -30 deg
    assert e == pytest.approx(0.1 / math.radians(25.0)) and t == 1.0
    a, _, r, _ = surface_norms(Command(math.radians(10.0), math.radians(6.0)), lim, NOMINAL_SCALE)
    assert a == pytest.approx(0.4) and r == pytest.approx(0.2)


@pytest.mark.parametrize(("name", "speed"), CASES)
def test_positive_aileron_rolls_right_wing_down(name, speed):
    with _trimmed(name, speed) as p:
        cmd = Command(math.radians(5.0), 0.0, p.trim_command.elevator_rad, p.trim_command.throttle)
        s = p.step(cmd, 0.1)
        assert s.roll_rate_rps > 0.0
        s = p.step(cmd, 0.4)
        assert s.roll_rad > 0.0 and s.roll_rate_rps > 0.0


@pytest.mark.parametrize(("name", "speed"), CASES)
def test_positive_rudder_gives_the_books_moment_signs(name, speed):
    with _trimmed(name, speed) as p:
        n0, l0 = p.read(P.YAW_MOMENT_AERO), p.read(P.ROLL_MOMENT_AERO)
        cmd = Command(0.0, math.radians(5.0), p.trim_command.elevator_rad, p.trim_command.throttle)
        s = p.step(cmd, 1.0 / p.rate_hz)   # one JSBSim step: the moment of the deflection alone
        dn, dl = p.read(P.YAW_MOMENT_AERO) - n0, p.read(P.ROLL_MOMENT_AERO) - l0
        assert dn < 0.0            # C_n_delta_r delta_r < 0: nose left
        if name == "aerosonde":
            assert dl > 0.0        # C_ell_delta_r delta_r > 0
        s = p.step(cmd, 0.2)
        assert s.yaw_rate_rps < 0.0


def test_aerosonde_control_moments_are_the_books_numbers():
    """One JSBSim step after a deflection: Delta L = q S b C_ell_da da, Delta N = q S b C_n_da da (aileron)."""
    with _trimmed("aerosonde", 30.0) as p:
        qsb = p.read(P.QBAR) * AEROSONDE.wing_area_m2 * AEROSONDE.span_m
        n0, l0 = p.read(P.YAW_MOMENT_AERO), p.read(P.ROLL_MOMENT_AERO)
        da = math.radians(4.0)
        p.step(Command(da, 0.0, p.trim_command.elevator_rad, p.trim_command.throttle), 1.0 / p.rate_hz)
        # the aero moments are evaluated before the step integrates the state: the deflection alone
        assert p.read(P.ROLL_MOMENT_AERO) - l0 == pytest.approx(qsb * AEROSONDE.c_ell_delta_a * da, rel=2e-3)
        assert p.read(P.YAW_MOMENT_AERO) - n0 == pytest.approx(qsb * AEROSONDE.c_n_delta_a * da, rel=2e-3)


def test_positive_elevator_pitches_nose_down():
    with _trimmed("aerosonde", 30.0) as p:
        cmd = Command(0.0, 0.0, p.trim_command.elevator_rad + math.radians(2.0), p.trim_command.throttle)
        s = p.step(cmd, 0.2)
        assert s.pitch_rate_rps < 0.0
