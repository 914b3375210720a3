"""The simplified lateral plant (Eq. 1, 4, 5, 6): derivatives by hand, coordinated turn, signs, protocol."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavcosim.airframe import AEROSONDE, G_MPS2
from uavcosim.plants.base import (
    Command,
    InitialCondition,
    Limits,
    Plant,
    PlantDiverged,
    PlantSetupError,
    PlantStateError,
)
from uavcosim.plants.lateral import lateral_model_terms
from uavcosim.plants.simplified import SimplifiedParams, SimplifiedPlant, simplified_dynamics

AF = AEROSONDE
V = 30.0
LIM = Limits(math.radians(25), math.radians(30))
PARAMS = SimplifiedParams(AF, V, AF.rho_kgpm3, LIM)


def ic(heading=0.0):
    return InitialCondition(100.0, 200.0, heading, V, 300.0)


@pytest.mark.parametrize("x,u", [
    ([0, 0, 0, 0, 0, 0, 0], [0, 0]),
    ([10, -5, 0.3, 0.2, 0.1, 0.25, 0.05], [0.02, -0.01]),
    ([0, 0, -2.0, -0.4, -0.3, -2.05, -0.1], [-0.1, 0.2]),
    ([0, 0, 3.1, 0.1, 0.0, -3.1, 0.0], [0, 0]),   # beta wraps across +-pi: chi - psi = 6.2 -> -0.083
])
def test_derivatives_by_hand(x, u):
    xd = simplified_dynamics(0.0, np.array(x, float), np.array(u, float), PARAMS)
    _, _, chi, phi, phid, psi, psid = x
    beta = math.remainder(chi - psi, 2 * math.pi)
    assert xd[0] == pytest.approx(V * math.cos(chi))          # Eq. 1, theta = 0, along the course
    assert xd[1] == pytest.approx(V * math.sin(chi))
    qbar = 0.5 * AF.rho_kgpm3 * V * V
    side = qbar * AF.wing_area_m2 * AF.c_y_beta * beta / (AF.mass_kg * V)
    assert xd[2] == pytest.approx(G_MPS2 * math.tan(phi) / V + side)   # Eq. 4 + side-force relaxation
    assert xd[3] == pytest.approx(phid)
    assert xd[5] == pytest.approx(psid)
    t = lateral_model_terms(AF, phi, phid, psid, beta, V, AF.rho_kgpm3)
    acc = np.linalg.solve(t.inertia, t.input_matrix @ np.array(u) - t.dissipation)   # Eq. 5
    assert xd[4] == pytest.approx(acc[0])
    assert xd[6] == pytest.approx(acc[1])


def test_level_unforced_is_equilibrium():
    xd = simplified_dynamics(0.0, np.array([0, 0, 0.7, 0, 0, 0.7, 0.0]), np.zeros(2), PARAMS)
    np.testing.assert_allclose(xd[2:], 0.0, atol=1e-15)


def test_deflections_saturated_in_dynamics():
    x = np.array([0, 0, 0, 0.1, 0, 0, 0.0])
    a = simplified_dynamics(0.0, x, np.array([5.0, -5.0]), PARAMS)
    b = simplified_dynamics(0.0, x, np.array([LIM.max_aileron_rad, -LIM.max_rudder_rad]), PARAMS)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("phi_deg", [10.0, 25.0, -20.0])
def test_coordinated_turn_circle(phi_deg):
    """Constant bank, trimmed deflections: psi_dot = g tan(phi)/V and a circle of radius V^2/(g tan(phi))."""
    phi = math.radians(phi_deg)
    rate = G_MPS2 * math.tan(phi) / V
    radius = V * V / (G_MPS2 * abs(math.tan(phi)))
    with SimplifiedPlant(limits=LIM) as p:
        p.reset(ic())
        p.set_raw_state(np.array([0.0, 0.0, 0.0, phi, 0.0, 0.0, rate]))
        terms = lateral_model_terms(AF, phi, 0.0, rate, 0.0, V, AF.rho_kgpm3)
        u = np.linalg.solve(terms.input_matrix, terms.dissipation)   # M u = dF: no angular acceleration
        centre = np.array([0.0, math.copysign(radius, phi)])          # right of the velocity for a right bank
        for _ in range(100):
            s = p.step(Command(float(u[0]), float(u[1])), 0.2)
            assert s.roll_rad == pytest.approx(phi, abs=1e-9)
            assert s.yaw_rate_rps == pytest.approx(rate, rel=1e-9)
            assert math.hypot(s.x_m - centre[0], s.y_m - centre[1]) == pytest.approx(radius, rel=1e-6)
        assert s.t_s == pytest.approx(20.0)
        # heading after 20 s is the integrated yaw rate; course equals heading (no sideslip)
        assert math.remainder(s.yaw_rad - rate * 20.0, 2 * math.pi) == pytest.approx(0.0, abs=1e-8)
        assert math.remainder(s.course_rad - s.yaw_rad, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_positive_aileron_rolls_right():
    with SimplifiedPlant() as p:
        p.reset(ic())
        for _ in range(25):
            s = p.step(Command(math.radians(2.0), 0.0), 0.02)
        assert s.roll_rad > math.radians(2.0) and s.roll_rate_rps > 0
        for _ in range(100):
            s = p.step(Command(0.0, 0.0), 0.02)
        assert s.yaw_rate_rps > 0 and s.course_rad > 0   # a right bank turns right (Eq. 4)


def test_weathercock_aligns_nose_with_velocity():
    """Sideslip decays with no control: C_n_beta > 0 with beta = chi - psi is stable."""
    with SimplifiedPlant() as p:
        p.reset(ic())
        p.set_raw_state(np.array([0, 0, 0.0, 0.0, 0.0, -math.radians(5), 0.0]))   # nose 5 deg left of velocity
        betas = []
        for _ in range(150):
            s = p.step(Command(0.0, 0.0), 0.02)
            betas.append(math.remainder(s.course_rad - s.yaw_rad, 2 * math.pi))
        assert abs(betas[-1]) < 0.1 * math.radians(5)
        assert max(abs(b) for b in betas) <= math.radians(5.5)


def test_rk4_converged_at_200hz():
    def fly(rate):
        with SimplifiedPlant(rate_hz=rate) as p:
            p.reset(ic())
            for k in range(200):
                s = p.step(Command(0.05 * math.sin(0.1 * k), -0.03), 0.02)
            return np.array([s.x_m, s.y_m, s.roll_rad, s.yaw_rad, s.yaw_rate_rps])
    np.testing.assert_allclose(fly(200.0), fly(1000.0), rtol=1e-6, atol=1e-6)


def test_protocol_and_reset():
    p = SimplifiedPlant()
    assert isinstance(p, Plant)
    assert p.name == "simplified" and p.aircraft == "aerosonde"
    assert p.trim_command == Command(0.0, 0.0, 0.0, 0.0)
    s = p.reset(InitialCondition(5.0, 6.0, 1.0, 25.0, 150.0))
    assert (s.x_m, s.y_m, s.yaw_rad, s.course_rad, s.speed_mps, s.altitude_m) == (5.0, 6.0, 1.0, 1.0, 25.0, 150.0)
    assert s.roll_rad == 0.0 and s.roll_rate_rps == 0.0 and s.yaw_rate_rps == 0.0 and s.t_s == 0.0
    # wings level, no rates, no sideslip: no dissipative moment; the inertia is the airframe's; a right
    # aileron rolls right and a positive (book) rudder yaws left
    t0 = p.model_terms(s)
    np.testing.assert_array_equal(t0.dissipation, [0.0, 0.0])
    np.testing.assert_array_equal(t0.inertia, np.diag([AEROSONDE.jx, AEROSONDE.jz]))
    assert t0.input_matrix[0, 0] > 0 and t0.input_matrix[1, 1] < 0
    s = p.step(Command(0.1, 0.0), 0.1)
    assert s.altitude_m == 150.0 and s.speed_mps == 25.0 and s.t_s == pytest.approx(0.1)
    assert s.roll_rad > 0 and s.roll_rate_rps > 0
    # rolling right: roll damping (C_ell_p < 0) opposes it, so the roll row of dF/dUpsilon_dot is positive
    assert p.model_terms(s).dissipation[0] > 0


def test_non_integer_substeps_rejected():
    with SimplifiedPlant(rate_hz=200.0) as p:
        p.reset(ic())
        with pytest.raises(PlantSetupError, match="integer number"):
            p.step(Command(0, 0), 0.0125)   # 2.5 substeps


def test_misuse_is_a_plant_state_error():
    p = SimplifiedPlant()
    with pytest.raises(PlantStateError, match="before reset"):
        p.step(Command(0, 0), 0.02)
    s = p.reset(ic())
    with pytest.raises(PlantStateError, match="before reset"):
        SimplifiedPlant().model_terms(s)
    p.close()
    p.close()
    for call in (lambda: p.step(Command(0, 0), 0.02), lambda: p.model_terms(s), lambda: p.reset(ic()),
                 lambda: p.raw_state):
        with pytest.raises(PlantStateError, match="after close"):
            call()


def test_yaw_and_course_are_wrapped():
    """Heading through south: yaw and course stay in (-pi, pi] (the VehicleState convention)."""
    with SimplifiedPlant() as p:
        s = p.reset(ic(heading=3 * math.pi - 0.01))
        assert s.yaw_rad == pytest.approx(math.pi - 0.01) and s.course_rad == pytest.approx(math.pi - 0.01)
        p.set_raw_state(np.array([0.0, 0.0, math.pi - 0.01, 0.3, 0.0, math.pi - 0.01, 0.1]))
        yaws = [p.step(Command(0.0, 0.0), 0.02).yaw_rad for _ in range(20)]
    assert min(yaws) < -3.0 and all(-math.pi < y <= math.pi for y in yaws)


def test_bad_constructor_input_is_a_setup_error():
    for kw in ({"rate_hz": 0.0}, {"limits": Limits(0.0, 0.1)}, {"rho_kgpm3": -1.0}):
        with pytest.raises(PlantSetupError):
            SimplifiedPlant(**kw)


def test_diverges_beyond_80_deg_roll():
    with SimplifiedPlant() as p:
        p.reset(ic())
        with pytest.raises(PlantDiverged) as e:
            for _ in range(500):
                p.step(Command(1.0, 0.0), 0.02)   # saturated to +25 deg aileron
        assert "roll" in e.value.reason
