"""Eq. 5 model terms against hand computation and against the full rigid-body equations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavcosim.airframe import AEROSONDE, G_MPS2
from uavcosim.plants.lateral import lateral_model_terms

AF = AEROSONDE
RHO = AF.rho_kgpm3


def rigid_body_accels(phi, phid, psid, beta, v, rho, u):
    """Independent route: 3-axis Euler equations J w_dot + w x J w = m at theta = 0, solved for the Euler
    accelerations (phi_ddot, psi_ddot). Pitch is constrained (theta = 0), so only roll and yaw rows are used."""
    p, q, r = phid, psid * math.sin(phi), psid * math.cos(phi)
    j = np.array([[AF.jx, 0, -AF.jxz], [0, AF.jy, 0], [-AF.jxz, 0, AF.jz]])
    w = np.array([p, q, r])
    gyro = np.cross(w, j @ w)
    qsb = 0.5 * rho * v * v * AF.wing_area_m2 * AF.span_m
    k = AF.span_m / (2 * v)
    ell = qsb * (AF.c_ell_beta * beta + AF.c_ell_p * k * p + AF.c_ell_r * k * r + AF.c_ell_delta_a * u[0]
                 + AF.c_ell_delta_r * u[1])
    n = qsb * (AF.c_n_beta * beta + AF.c_n_p * k * p + AF.c_n_r * k * r + AF.c_n_delta_a * u[0]
               + AF.c_n_delta_r * u[1])
    j2 = np.array([[AF.jx, -AF.jxz], [-AF.jxz, AF.jz]])
    pdot, rdot = np.linalg.solve(j2, np.array([ell - gyro[0], n - gyro[2]]))
    # r = psi_dot cos(phi)  =>  r_dot = psi_ddot cos(phi) - psi_dot phi_dot sin(phi)
    return pdot, (rdot + psid * phid * math.sin(phi)) / math.cos(phi)


def test_level_flight_hand_values():
    """At phi = beta = 0 and no rates: dF = 0, I = diag(Jx, Jz), M = qSb D B (numbers worked by hand)."""
    t = lateral_model_terms(AF, 0.0, 0.0, 0.0, 0.0, 30.0, RHO)
    np.testing.assert_allclose(t.inertia, [[0.8244, 0.0], [0.0, 1.759]])
    np.testing.assert_allclose(t.dissipation, [0.0, 0.0], atol=1e-12)
    # qSb = 0.5 * 1.2682 * 900 * 0.55 * 2.8956 = 908.87 N m; det J2 = 1.435624
    # D = [[1.010098, 0.069140], [0.147522, 1.010098]]
    qsb = 908.87
    m_hand = qsb * np.array([[1.010098 * 0.08 + 0.069140 * 0.06, 1.010098 * 0.105 + 0.069140 * -0.032],
                             [0.147522 * 0.08 + 1.010098 * 0.06, 0.147522 * 0.105 + 1.010098 * -0.032]])
    np.testing.assert_allclose(t.input_matrix, m_hand, rtol=2e-4)
    assert t.input_matrix[0, 0] == pytest.approx(77.21, abs=0.01)


def test_damping_hand_value():
    """Pure roll rate p at level flight: dF_phi = -qSb (D00 C_ell_p + D01 C_n_p) p b/2V."""
    p = 0.3
    t = lateral_model_terms(AF, 0.0, p, 0.0, 0.0, 30.0, RHO)
    k = AF.span_m / 60.0
    expect_phi = -908.87 * (1.010098 * -0.26 + 0.069140 * 0.022) * p * k
    expect_psi = -908.87 * (0.147522 * -0.26 + 1.010098 * 0.022) * p * k
    np.testing.assert_allclose(t.dissipation, [expect_phi, expect_psi], rtol=2e-4)
    assert t.dissipation[0] > 0  # roll damping opposes the roll rate


def test_signs():
    """Positive aileron rolls right; sideslip beta > 0 (velocity right of the nose) yaws the nose right."""
    t = lateral_model_terms(AF, 0.0, 0.0, 0.0, 0.0, 30.0, RHO)
    assert t.input_matrix[0, 0] > 0
    t = lateral_model_terms(AF, 0.0, 0.0, 0.0, math.radians(5), 30.0, RHO)
    psi_ddot = -t.dissipation[1] / t.inertia[1, 1]
    assert psi_ddot > 0  # weathercock stability C_n_beta > 0


def test_dynamic_pressure_scaling():
    """M scales with V^2 and rho (dynamic pressure)."""
    a = lateral_model_terms(AF, 0.1, 0.0, 0.05, 0.0, 30.0, RHO).input_matrix
    b = lateral_model_terms(AF, 0.1, 0.0, 0.05, 0.0, 60.0, RHO / 2).input_matrix
    np.testing.assert_allclose(b, 2.0 * a)


def test_coordinated_turn_trim_is_small():
    """Holding a 25 deg coordinated turn needs only a few degrees of aileron and rudder."""
    phi = math.radians(25)
    t = lateral_model_terms(AF, phi, 0.0, G_MPS2 * math.tan(phi) / 30.0, 0.0, 30.0, RHO)
    u = np.linalg.solve(t.input_matrix, t.dissipation)
    assert np.all(np.abs(np.degrees(u)) < 3.0)


@settings(max_examples=200, deadline=None)
@given(phi=st.floats(-1.2, 1.2), phid=st.floats(-2, 2), psid=st.floats(-1, 1), beta=st.floats(-0.3, 0.3),
       v=st.floats(15, 60), da=st.floats(-0.4, 0.4), dr=st.floats(-0.5, 0.5))
def test_equals_rigid_body_equations(phi, phid, psid, beta, v, da, dr):
    """I^-1 (M u - dF) equals the Euler accelerations of the full rigid-body equations (exact, no linearisation)."""
    t = lateral_model_terms(AF, phi, phid, psid, beta, v, RHO)
    acc = np.linalg.solve(t.inertia, t.input_matrix @ np.array([da, dr]) - t.dissipation)
    ref = rigid_body_accels(phi, phid, psid, beta, v, RHO, (da, dr))
    np.testing.assert_allclose(acc, ref, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("args", [
    (0.0, 0.0, 0.0, 0.0, 0.5, RHO),         # below the minimum speed
    (0.0, 0.0, 0.0, 0.0, 30.0, 0.0),        # no air
    (1.6, 0.0, 0.0, 0.0, 30.0, RHO),        # beyond 85 deg roll
    (float("nan"), 0.0, 0.0, 0.0, 30.0, RHO),
])
def test_bad_input(args):
    with pytest.raises(ValueError):
        lateral_model_terms(AF, *args)
