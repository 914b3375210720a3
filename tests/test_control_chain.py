"""The compiled surface-controller chain (PBC of Eq. 42 + longitudinal holds) is the Python laws to the bit.

:func:`uavcosim.control.laws.surface_chain` replaces two Python methods per tick. These tests hold it to
(a) a plain-Python transcription of the control laws (the matrix form of Eq. 42 with the Eq. 6 scaling, and the
holds' conditional integration), on random ticks that cross every branch: saturated and unsaturated PBC, the
altitude loop saturated both ways, the throttle at both ends; (b) the per-component methods; (c) the failure
contract: a non-finite input or a singular M raises ``ControllerError`` and leaves the integrators as they were.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavcosim.airframe import AEROSONDE
from uavcosim.angles import wrap_pi
from uavcosim.control.holds import HoldGains, LongitudinalHolds
from uavcosim.control.pbc import ControllerError, Measurement, PBCController, pbc_core
from uavcosim.planner.flatness import RefSample
from uavcosim.plants.base import Command, InitialCondition, Limits, ModelTerms, VehicleState
from uavcosim.plants.lateral import lateral_model_terms
from uavcosim.resources import scenario_path
from uavcosim.scenario import ControllerSpec, load_scenario
from uavcosim.sim import Measured, SurfaceController, make_plant


def python_pbc(meas, ref, terms, spec: ControllerSpec, lim: Limits):
    """Eq. 42 in matrix form with the direction-preserving scaling of Eq. 6 (diagonal I: k2 = I W^2,
    k1 = 2 zeta I W)."""
    i = terms.inertia
    w = np.array([spec.roll_natural_freq_rps, spec.yaw_natural_freq_rps])
    k1 = np.diag(2.0 * spec.damping_ratio * np.diag(i) * w)
    k2 = np.diag(np.diag(i) * w**2)
    e = np.array([meas.roll_rad - ref.roll_rad, wrap_pi(meas.yaw_rad - ref.yaw_rad)])
    ed = np.array([meas.roll_rate_rps - ref.roll_rate_rps, meas.yaw_rate_rps - ref.yaw_rate_rps])
    u = np.linalg.solve(terms.input_matrix, i @ np.array([ref.roll_acc_rps2, ref.yaw_acc_rps2])
                        + terms.dissipation - k1 @ ed - k2 @ e)
    ratio = max(abs(u[0]) / lim.max_aileron_rad, abs(u[1]) / lim.max_rudder_rad)
    return u / ratio if ratio > 1.0 else u


class PythonHolds:
    """The holds' laws (module docstring of ``uavcosim.control.holds``), transcribed in plain Python."""

    def __init__(self, g: HoldGains, trim: Command, theta_trim: float, dt: float, h_ref: float, v_ref: float):
        self.g, self.trim, self.theta_trim, self.dt, self.h_ref, self.v_ref = g, trim, theta_trim, dt, h_ref, v_ref
        self.int_h = self.int_v = 0.0

    def command(self, s: VehicleState) -> tuple[float, float]:
        g = self.g
        e_h = self.h_ref - s.altitude_m
        n1 = 1.0 / max(math.cos(s.roll_rad), 0.2) - 1.0
        raw = g.k_h * e_h + g.k_hi * self.int_h - g.k_hd * s.climb_rate_mps
        dtheta = min(max(raw, -g.theta_max_rad), g.theta_max_rad)
        if not (dtheta != raw and (raw > 0.0) == (e_h > 0.0)):
            b = g.theta_max_rad / g.k_hi
            self.int_h = min(max(self.int_h + e_h * self.dt, -b), b)
        theta_c = self.theta_trim + dtheta + g.alpha_per_g_rad * n1
        de = (self.trim.elevator_rad + g.elevator_per_g_rad * n1 - g.k_theta * (theta_c - s.pitch_rad)
              + g.k_q * s.pitch_rate_rps)
        e_v = self.v_ref - s.speed_mps
        t_raw = self.trim.throttle + g.k_v * e_v + g.k_vi * self.int_v
        th = min(max(t_raw, 0.0), 1.0)
        if not (t_raw != th and (t_raw > th) == (e_v > 0.0)):
            b = 1.0 / g.k_vi
            self.int_v = min(max(self.int_v + e_v * self.dt, -b), b)
        return min(max(de, -g.elevator_max_rad), g.elevator_max_rad), th


def random_tick(rng):
    """A state, measurement, reference sample and terms spread over the branches of both laws."""
    s = VehicleState(0.0, 0.0, 0.0, 300.0 + rng.normal(0.0, 40.0), 30.0 + rng.normal(0.0, 6.0), 0.0,
                     rng.uniform(-0.6, 0.6), rng.normal(0.0, 0.5), rng.uniform(-math.pi, math.pi),
                     rng.normal(0.0, 0.3), rng.normal(0.03, 0.08), rng.normal(0.0, 0.2), rng.normal(0.0, 4.0))
    meas = Measured(0.0, 0.0, wrap_pi(s.yaw_rad + rng.normal(0.0, 0.02)), s.roll_rad + rng.normal(0.0, 0.02))
    ref = RefSample(0.0, 0.0, 0.0, rng.uniform(-4.0, 4.0), rng.normal(0.0, 0.3), rng.normal(0.0, 0.5),
                    rng.uniform(-0.6, 0.6), rng.normal(0.0, 0.5), rng.normal(0.0, 2.0))
    terms = lateral_model_terms(AEROSONDE, s.roll_rad, s.roll_rate_rps, s.yaw_rate_rps, 0.0, s.speed_mps,
                                AEROSONDE.rho_kgpm3)
    return s, meas, ref, terms


class TermsPlant:
    """Stands in for a plant where only ``model_terms`` is read (the terms of the tick under test)."""

    terms: ModelTerms

    def model_terms(self, state):
        return self.terms


@pytest.fixture
def controller():
    sc = load_scenario(scenario_path("case1_static"))
    c = SurfaceController(sc)
    with make_plant("simplified", sc) as p:
        c.start(p, p.reset(InitialCondition.of_scenario(sc)))
    return c


def test_the_chain_is_the_python_laws_and_the_component_methods_on_random_ticks(controller):
    rng = np.random.default_rng(20261224)
    holds = controller.holds
    holds.theta_trim_rad = 0.04
    trim = holds.trim
    ref_holds = PythonHolds(holds.gains, trim, holds.theta_trim_rad, holds.dt_s, holds.altitude_ref_m,
                            holds.speed_ref_mps)
    pbc = PBCController(controller.scenario.controller, controller.pbc.limits)
    twin = LongitudinalHolds(holds.altitude_ref_m, holds.speed_ref_mps, trim, holds.dt_s, gains=holds.gains,
                             theta_trim_rad=holds.theta_trim_rad)
    plant = TermsPlant()
    seen = {"saturated": 0, "alt_sat": 0, "throttle_0": 0, "throttle_1": 0}
    for _ in range(3000):
        s, meas, ref, terms = random_tick(rng)
        plant.terms = terms
        cmd, rec = controller.command(meas, s, ref, plant)
        assert rec == (cmd.aileron_rad, cmd.rudder_rad, cmd.elevator_rad, cmd.throttle)
        out = pbc.command(Measurement(meas.roll_rad, s.roll_rate_rps, meas.yaw_rad, s.yaw_rate_rps), ref, terms)
        e, t = twin.command(s)
        assert (cmd.aileron_rad, cmd.rudder_rad, cmd.elevator_rad, cmd.throttle) == (out.aileron_rad,
                                                                                     out.rudder_rad, e, t)
        np.testing.assert_array_equal(holds.integrators, twin.integrators)
        u = python_pbc(Measurement(meas.roll_rad, s.roll_rate_rps, meas.yaw_rad, s.yaw_rate_rps), ref, terms,
                       controller.scenario.controller, controller.pbc.limits)
        np.testing.assert_allclose([cmd.aileron_rad, cmd.rudder_rad], u, rtol=1e-9, atol=1e-12)
        pe, pt = ref_holds.command(s)
        assert (cmd.elevator_rad, cmd.throttle) == pytest.approx((pe, pt), rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(holds.integrators, [ref_holds.int_h, ref_holds.int_v], rtol=1e-12, atol=1e-12)
        seen["saturated"] += out.saturated
        seen["alt_sat"] += abs(ref_holds.g.k_h * (ref_holds.h_ref - s.altitude_m)) > ref_holds.g.theta_max_rad
        seen["throttle_0"] += t == 0.0
        seen["throttle_1"] += t == 1.0
    assert min(seen.values()) >= 50, seen   # every branch was crossed many times


def test_the_chains_yaw_wrap_is_wrap_pi():
    g = np.array([1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 10.0, 10.0])
    for d in (math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 1e-17, -1e-17, 7.5, -7.5, 1e6, -1e6, 2 * math.pi):
        # with I = 0, dF = 0, M = 1 and unit gains, the aileron command is -e0 - ed0 and the rudder -e1
        _, _, rudder, _, _, _ = pbc_core(0.0, 0.0, d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                         0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, g)
        assert rudder == -wrap_pi(d)


@pytest.mark.parametrize("bad", ["nan_roll", "inf_ref", "singular"])
def test_a_failing_tick_raises_and_leaves_the_integrators(controller, bad):
    rng = np.random.default_rng(3)
    plant = TermsPlant()
    for _ in range(20):   # wind the integrators up a little first
        s, meas, ref, plant.terms = random_tick(rng)
        controller.command(meas, s, ref, plant)
    before = controller.holds.integrators.copy()
    s, meas, ref, plant.terms = random_tick(rng)
    if bad == "nan_roll":
        meas = meas._replace(roll_rad=math.nan)
    elif bad == "inf_ref":
        ref = ref._replace(yaw_rate_rps=math.inf)
    else:
        plant.terms = ModelTerms(plant.terms.inertia, plant.terms.dissipation, np.array([[1.0, 2.0], [2.0, 4.0]]))
    with pytest.raises(ControllerError, match="singular" if bad == "singular" else "non-finite"):
        controller.command(meas, s, ref, plant)
    np.testing.assert_array_equal(controller.holds.integrators, before)
