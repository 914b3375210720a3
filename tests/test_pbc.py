"""PBC lateral controller (Sec. 4, Eq. 40-48) on the simplified plant."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavcosim.airframe import AEROSONDE
from uavcosim.control.noise import SensorNoise
from uavcosim.control.pbc import ControllerError, Measurement, PBCController, storage_function, wrap_pi
from uavcosim.planner.flatness import ReferenceStart, RefSample, build_reference
from uavcosim.plants.base import Command, InitialCondition, Limits, ModelTerms
from uavcosim.plants.lateral import lateral_model_terms
from uavcosim.plants.simplified import SimplifiedPlant
from uavcosim.scenario import ControllerSpec, NoiseSpec

LIM = Limits(math.radians(25), math.radians(30))
SPEC = ControllerSpec()
V = 30.0


def terms_at(phi=0.0, phid=0.0, psid=0.0, beta=0.0):
    return lateral_model_terms(AEROSONDE, phi, phid, psid, beta, V, AEROSONDE.rho_kgpm3)


def ref_const(roll=0.0, yaw=0.0):
    return RefSample(0.0, 0.0, 0.0, yaw, 0.0, 0.0, roll, 0.0, 0.0)


def meas_of(s):
    return Measurement(s.roll_rad, s.roll_rate_rps, s.yaw_rad, s.yaw_rate_rps)


def test_gains_diagonal():
    c = PBCController(SPEC, LIM)
    k1, k2 = c.gains_for(terms_at())
    jx, jz = AEROSONDE.jx, AEROSONDE.jz
    wr, wy, z = SPEC.roll_natural_freq_rps, SPEC.yaw_natural_freq_rps, SPEC.damping_ratio
    np.testing.assert_allclose(k2, np.diag([jx * wr**2, jz * wy**2]))
    np.testing.assert_allclose(k1, np.diag([2 * z * jx * wr, 2 * z * jz * wy]))


def test_gains_general_inertia_give_the_specified_modes():
    """For a non-diagonal SPD inertia, k1, k2 are SPD and I e'' + k1 e' + k2 e = 0 has its poles at -w (zeta = 1)."""
    inertia = np.array([[0.9, 0.2], [0.2, 1.7]])
    terms = ModelTerms(inertia, np.zeros(2), np.eye(2))
    k1, k2 = PBCController(SPEC, LIM).gains_for(terms)
    for k in (k1, k2):
        np.testing.assert_allclose(k, k.T, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(k) > 0)
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(inertia, k2), -np.linalg.solve(inertia, k1)]])
    ev = np.sort(np.linalg.eigvals(a).real)
    wr, wy = SPEC.roll_natural_freq_rps, SPEC.yaw_natural_freq_rps
    np.testing.assert_allclose(ev, sorted([-wr, -wr, -wy, -wy]), atol=1e-4)


def test_exact_inverse_when_unsaturated():
    """Unsaturated, M u equals the Eq. 42 generalised force."""
    c = PBCController(SPEC, LIM)
    t = terms_at(0.2, 0.1, 0.05, 0.01)
    meas = Measurement(0.25, 0.05, 0.1, 0.06)
    ref = RefSample(0.0, 0.0, 0.0, 0.08, 0.05, 0.01, 0.2, 0.1, 0.3)
    out = c.command(meas, ref, t)
    k1, k2 = c.gains_for(t)
    e, ed = np.array([0.05, 0.02]), np.array([-0.05, 0.01])
    tau = t.inertia @ np.array([0.3, 0.01]) + t.dissipation - k1 @ ed - k2 @ e
    assert not out.saturated
    np.testing.assert_allclose(t.input_matrix @ [out.aileron_rad, out.rudder_rad], tau, rtol=1e-12)


def test_yaw_error_wrapped():
    c = PBCController(SPEC, LIM)
    a = c.command(Measurement(0, 0, math.pi - 0.01, 0), ref_const(yaw=-math.pi + 0.01), terms_at())
    b = c.command(Measurement(0, 0, -0.02, 0), ref_const(yaw=0.0), terms_at())
    assert (a.aileron_rad, a.rudder_rad) == pytest.approx((b.aileron_rad, b.rudder_rad), abs=1e-12)
    assert wrap_pi(math.pi) == pytest.approx(math.pi) and wrap_pi(-math.pi) == pytest.approx(math.pi)


def test_storage_function_value():
    t = terms_at()
    k2 = np.diag([3.0, 5.0])
    h = storage_function(np.array([0.1, -0.2]), np.array([0.3, 0.4]), t, k2)
    assert h == pytest.approx(0.5 * (3 * 0.01 + 5 * 0.04) + 0.5 * (AEROSONDE.jx * 0.09 + AEROSONDE.jz * 0.16))


@settings(max_examples=300, deadline=None)
@given(phi=st.floats(-1.2, 1.2), phid=st.floats(-3, 3), psid=st.floats(-1, 1), beta=st.floats(-0.5, 0.5),
       v=st.floats(15, 60), err=st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-5, 5), st.floats(-5, 5)),
       acc=st.tuples(st.floats(-20, 20), st.floats(-20, 20)), w_roll=st.floats(0.5, 30), w_yaw=st.floats(0.2, 10))
def test_deflections_never_exceed_limits(phi, phid, psid, beta, v, err, acc, w_roll, w_yaw):
    """Any state, reference and gains: |da| <= 25 deg, |dr| <= 30 deg; a saturated output keeps the direction."""
    spec = dataclasses.replace(SPEC, roll_natural_freq_rps=w_roll, yaw_natural_freq_rps=w_yaw)
    c = PBCController(spec, LIM)
    t = lateral_model_terms(AEROSONDE, phi, phid, psid, beta, v, AEROSONDE.rho_kgpm3)
    ref = RefSample(0.0, 0.0, 0.0, 0.3, 0.0, acc[1], 0.1, 0.0, acc[0])
    out = c.command(Measurement(0.1 + err[0], err[2], 0.3 + err[1], err[3]), ref, t)
    assert abs(out.aileron_rad) <= LIM.max_aileron_rad and abs(out.rudder_rad) <= LIM.max_rudder_rad
    u = np.array([out.aileron_rad, out.rudder_rad])
    if out.saturated:
        ratio = np.abs(out.unsaturated) / [LIM.max_aileron_rad, LIM.max_rudder_rad]
        assert ratio.max() > 1.0
        np.testing.assert_allclose(u * ratio.max(), out.unsaturated, rtol=1e-9, atol=1e-12)   # same direction
    else:
        np.testing.assert_array_equal(u, out.unsaturated)


def test_storage_function_non_increasing_closed_loop():
    """Eq. 48: noise-free, unsaturated, H(e, e_dot) never increases and dH/dt = -e_dot^T k1 e_dot.

    The control is recomputed every 1 ms (a continuous-time approximation of Eq. 42) on the simplified plant
    with the exact model terms (sideslip included, the premise of Eq. 43-48); the reference is analytic with
    exact derivatives, starting from an initial error."""
    c = PBCController(SPEC, LIM)
    dt = 1e-3

    def ref_at(t):
        a, w1, b, w2 = 0.3, 0.6, 0.5, 0.25
        return RefSample(t, 0.0, 0.0, b * math.sin(w2 * t), b * w2 * math.cos(w2 * t), -b * w2 * w2 * math.sin(w2 * t),
                         a * math.sin(w1 * t), a * w1 * math.cos(w1 * t), -a * w1 * w1 * math.sin(w1 * t))

    with SimplifiedPlant(rate_hz=1000.0, limits=LIM) as p:
        p.reset(InitialCondition(0.0, 0.0, 0.0, V, 300.0))
        s = p.set_raw_state(np.array([0.0, 0.0, 0.1, 0.15, -0.2, 0.12, 0.1]))
        hs, hdot_pred = [], []
        for k in range(6000):
            t = k * dt
            terms = p.exact_model_terms(s)
            r = ref_at(t)
            out = c.command(meas_of(s), r, terms)
            assert not out.saturated
            e, ed = c.errors(meas_of(s), r)
            k1, k2 = c.gains_for(terms)
            hs.append(storage_function(e, ed, terms, k2))
            hdot_pred.append(-ed @ k1 @ ed)
            s = p.step(Command(out.aileron_rad, out.rudder_rad), dt)
    hs = np.array(hs)
    assert hs[0] > 0.01
    assert np.all(np.diff(hs) <= 1e-6 * hs[0])          # non-increasing (to the ZOH / round-off level)
    assert hs[-1] < 1e-6 * hs[0]                          # and converging
    hdot = np.diff(hs) / dt
    hp = np.array(hdot_pred)
    np.testing.assert_allclose(hdot, 0.5 * (hp[:-1] + hp[1:]), rtol=1e-2, atol=1e-3 * abs(hp.min()))   # 1-ms ZOH


def fly_reference(waypoints, noise_on, seed=1, heading=0.0, spec=SPEC, replan_every_s=None, plant_airframe=AEROSONDE):
    """Closed loop at 50 Hz on the simplified plant (200 Hz) along a flatness reference; returns the errors.

    The controller's model terms always come from the nominal airframe (``SimplifiedPlant.model_terms`` of a
    nominal plant), the flown plant may be a perturbed one (model mismatch)."""
    dt = 0.02
    ctl = PBCController(spec, LIM)
    noise = SensorNoise(NoiseSpec(enabled=noise_on), np.random.default_rng(seed))
    phi_max = math.radians(spec.reference_max_roll_deg)
    errs, defl = [], []
    nominal = SimplifiedPlant(limits=LIM)
    with SimplifiedPlant(airframe=plant_airframe, limits=LIM) as p:
        s = p.reset(InitialCondition(float(waypoints[0, 0]), float(waypoints[0, 1]), heading, V, 300.0))
        nominal.reset(InitialCondition(0.0, 0.0, 0.0, V, 300.0))
        ref = build_reference(waypoints, 0.0, ReferenceStart(s.x_m, s.y_m, s.yaw_rad, 0.0, 0.0, 0.0), V, phi_max)
        for k in range(int((ref.t_path_end_s + 5.0) / dt)):
            t = k * dt
            d_roll, d_yaw, d_x, d_y = noise.sample(t)
            m = Measurement(s.roll_rad + d_roll, s.roll_rate_rps, wrap_pi(s.yaw_rad + d_yaw), s.yaw_rate_rps)
            if replan_every_s and k > 0 and k % int(round(replan_every_s / dt)) == 0:
                ref = build_reference(waypoints, t, ReferenceStart(s.x_m + d_x, s.y_m + d_y, m.yaw_rad, m.yaw_rate_rps,
                                                                   m.roll_rad, m.roll_rate_rps), V, phi_max)
            r = ref.sample(t)
            out = ctl.command(m, r, nominal.model_terms(s))
            errs.append((s.roll_rad - r.roll_rad, wrap_pi(s.yaw_rad - r.yaw_rad), s.roll_rad))
            defl.append((out.aileron_rad, out.rudder_rad))
            s = p.step(Command(out.aileron_rad, out.rudder_rad), dt)
    return np.degrees(np.abs(np.array(errs))).max(axis=0), np.degrees(np.abs(np.array(defl))).max(axis=0)


def corner(turn_deg=90.0):
    a = np.array([[30.0 * i, 0.0] for i in range(20)])
    d = np.array([math.cos(math.radians(turn_deg)), math.sin(math.radians(turn_deg))])
    return np.vstack([a, a[-1] + 30.0 * np.arange(1, 20)[:, None] * d])


def zigzag(n=40):
    pts, p = [np.zeros(2)], np.zeros(2)
    for k in range(n):
        p = p + 30.0 * np.array([1.0, 1.0 if k % 2 == 0 else 0.0])
        pts.append(p.copy())
    return np.array(pts)


@pytest.mark.parametrize("noise_on", [False, True])
def test_tracks_90_deg_turn_within_3_deg(noise_on):
    (roll_err, yaw_err, roll_max), (ail, rud) = fly_reference(corner(90.0), noise_on)
    assert roll_err <= 3.0 and yaw_err <= 3.0
    assert roll_max <= 30.0 and ail <= 25.0 and rud <= 30.0
    if not noise_on:
        assert roll_err < 0.5 and yaw_err < 0.5   # the model is exact: only the 50 Hz zero-order hold remains


def test_tracks_zigzag_with_replanning_within_3_deg():
    (roll_err, yaw_err, roll_max), _ = fly_reference(zigzag(), True, heading=math.atan2(1, 2), replan_every_s=1.0)
    assert roll_err <= 3.0 and yaw_err <= 3.0 and roll_max <= 30.0


PERTURBED = dataclasses.replace(AEROSONDE, c_ell_p=AEROSONDE.c_ell_p * 1.3, c_n_r=AEROSONDE.c_n_r * 0.7,
                                c_n_beta=AEROSONDE.c_n_beta * 0.7, c_ell_delta_a=AEROSONDE.c_ell_delta_a * 0.8,
                                c_n_delta_r=AEROSONDE.c_n_delta_r * 0.8, jx=AEROSONDE.jx * 1.2, jz=AEROSONDE.jz * 1.2)


@pytest.mark.parametrize("path", ["corner", "zigzag"])
def test_robust_to_model_mismatch(path):
    """Plant derivatives, control power and inertia 20-30 % off the controller's model: still within 3 deg."""
    w, h = (corner(90.0), 0.0) if path == "corner" else (zigzag(), math.atan2(1, 2))
    (roll_err, yaw_err, roll_max), (ail, rud) = fly_reference(w, True, heading=h, replan_every_s=1.0,
                                                              plant_airframe=PERTURBED)
    assert roll_err <= 3.0 and yaw_err <= 3.0 and roll_max <= 30.0
    # and the deflections stay small against the limits (measured: aileron <= 1.7 deg, rudder <= 3.5 deg, about
    # as nominal): the mismatch is absorbed without leaning on the saturation
    assert ail <= 3.0 and rud <= 5.0, (ail, rud)


def test_saturation_recovers_without_windup():
    """Stiff gains and a 40-deg roll error saturate the aileron; the error still converges, and once inside the
    limits the output is Eq. 42 again (no stored state)."""
    spec = dataclasses.replace(SPEC, roll_natural_freq_rps=20.0)
    c = PBCController(spec, LIM)
    with SimplifiedPlant(limits=LIM) as p:
        p.reset(InitialCondition(0.0, 0.0, 0.0, V, 300.0))
        s = p.set_raw_state(np.array([0.0, 0.0, 0.0, math.radians(40), 0.0, 0.0, 0.0]))
        sat, errs = [], []
        for _ in range(300):
            out = c.command(meas_of(s), ref_const(), p.model_terms(s))
            sat.append(out.saturated)
            errs.append(s.roll_rad)
            assert abs(out.aileron_rad) <= LIM.max_aileron_rad and abs(out.rudder_rad) <= LIM.max_rudder_rad
            s = p.step(Command(out.aileron_rad, out.rudder_rad), 0.02)
    assert sat[0] and not sat[-1]
    assert abs(errs[-1]) < math.radians(0.5)
    assert min(errs) > -math.radians(10)   # no large overshoot after leaving saturation


def test_bad_spec():
    with pytest.raises(ControllerError):
        PBCController(dataclasses.replace(SPEC, damping_ratio=0.0), LIM)
    with pytest.raises(ControllerError):
        PBCController(SPEC, Limits(0.0, 0.1))
