"""Lateral model terms of Eq. 5, derived from the airframe data (paper Appendix A's form).

The paper writes the roll/yaw dynamics in the generalised coordinates Upsilon = [phi, psi] as

    I * Upsilon_ddot + dF/dUpsilon_dot = M u,      u = [delta_a, delta_r]            (Eq. 5)

Appendix A prints closed-form constants for dF/dUpsilon_dot and M, but they are garbled (phi and psi
mixed, moments depending on the heading psi, rate terms and V^2 terms added inside one bracket, so the
dimensions do not agree). We keep the *form* and derive the terms from the rigid-body equations and the
Aerosonde aerodynamic derivatives (:mod:`uavcosim.airframe`) at pitch theta = 0 (level turn), so that the
simplified plant and the JSBSim model describe one aircraft. Derivation: ``docs/simplified-model.md``.

Summary (theta = 0): body rates p = phi_dot, q = psi_dot sin(phi), r = psi_dot cos(phi). With
J2 = [[Jx, -Jxz], [-Jxz, Jz]], D = diag(Jx, Jz) J2^-1 (exact decoupling of the Jxz product of inertia),
T = diag(1, 1/cos(phi)) (maps r_dot to psi_ddot) and qSb = 1/2 rho V^2 S b:

    I  = diag(Jx, Jz)                                           (constant, symmetric positive definite)
    M  = qSb T D [[C_ell_da, C_ell_dr], [C_n_da, C_n_dr]]
    dF = -T ( D [L_a - g_L, N_a - g_N] + [0, Jz psi_dot phi_dot sin(phi)] )

with the aerodynamic moments L_a = qSb (C_ell_beta beta + C_ell_p p b/2V + C_ell_r r b/2V), N_a likewise
with the C_n derivatives, and the gyroscopic terms g_L = (Jz - Jy) q r - Jxz p q,
g_N = (Jy - Jx) p q + Jxz q r. This is the exact rigid-body roll/yaw dynamics at theta = 0, rewritten in
the paper's form; nothing is linearised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from uavcosim.airframe import G_MPS2, Airframe
from uavcosim.plants.base import ModelTerms

__all__ = ["lateral_model_terms", "lateral_terms_scalar", "airframe_constants", "terms_core", "MIN_SPEED_MPS",
           "MAX_ROLL_FOR_TERMS_RAD", "simplified_rhs_core", "simplified_rk4_run", "SimplifiedTicks"]

MIN_SPEED_MPS = 1.0
"""Below this airspeed (m/s) the aerodynamic model is meaningless; :func:`lateral_model_terms` refuses."""

MAX_ROLL_FOR_TERMS_RAD = math.radians(85.0)
"""|roll| beyond this makes the psi coordinate singular (1/cos(phi)); refused."""


# indices of airframe_constants(); the compiled kernels read the airframe through this array
_JX, _JY, _JZ, _JXZ, _S, _B = 0, 1, 2, 3, 4, 5
_CLB, _CLP, _CLR, _CLDA, _CLDR = 6, 7, 8, 9, 10
_CNB, _CNP, _CNR, _CNDA, _CNDR = 11, 12, 13, 14, 15
_MASS, _CYB = 16, 17


_BY_ID: dict[int, tuple[Airframe, np.ndarray]] = {}


def airframe_constants(af: Airframe) -> np.ndarray:
    """The airframe numbers the Eq. 5 terms use, as a float64 array for the compiled kernels (read-only).

    Kept per airframe object (by identity, the object kept beside its array so that its id is not reused), since
    the loop asks twice a tick: hashing the frozen dataclass for an ``lru_cache`` cost 1.6 us a call. An equal
    airframe built anew gets its own (equal) array."""
    hit = _BY_ID.get(id(af))
    if hit is not None and hit[0] is af:
        return hit[1]
    c = np.array([af.jx, af.jy, af.jz, af.jxz, af.wing_area_m2, af.span_m,
                  af.c_ell_beta, af.c_ell_p, af.c_ell_r, af.c_ell_delta_a, af.c_ell_delta_r,
                  af.c_n_beta, af.c_n_p, af.c_n_r, af.c_n_delta_a, af.c_n_delta_r, af.mass_kg, af.c_y_beta],
                 dtype=np.float64)
    c.setflags(write=False)
    if len(_BY_ID) >= 64:
        _BY_ID.clear()
    _BY_ID[id(af)] = (af, c)
    return c


@njit(cache=True)
def terms_core(c, phi, p, psi_dot, beta, v, rho):
    """The Eq. 5 terms from airframe_constants ``c``: (Ix, Iz, dF_phi, dF_psi, M00, M01, M10, M11).

    The one implementation of the formulas in the module docstring; compiled, because the simplified plant
    evaluates it four times per RK4 substep.
    """
    jx, jy, jz, jxz = c[_JX], c[_JY], c[_JZ], c[_JXZ]
    sphi, cphi = math.sin(phi), math.cos(phi)
    q = psi_dot * sphi
    r = psi_dot * cphi
    qsb = 0.5 * rho * v * v * c[_S] * c[_B]
    k = c[_B] / (2.0 * v)
    # aerodynamic (non-control) moments, N m
    l_a = qsb * (c[_CLB] * beta + c[_CLP] * k * p + c[_CLR] * k * r)
    n_a = qsb * (c[_CNB] * beta + c[_CNP] * k * p + c[_CNR] * k * r)
    # gyroscopic terms of omega x (J omega), roll and yaw rows
    g_l = (jz - jy) * q * r - jxz * p * q
    g_n = (jy - jx) * p * q + jxz * q * r
    # D = diag(Jx, Jz) J2^-1 with J2 = [[Jx, -Jxz], [-Jxz, Jz]]
    det = jx * jz - jxz * jxz
    d00 = jx * jz / det
    d01 = jx * jxz / det
    d10 = jz * jxz / det
    d11 = jz * jx / det
    a_l = l_a - g_l
    a_n = n_a - g_n
    inv_c = 1.0 / cphi
    df_phi = -(d00 * a_l + d01 * a_n)
    df_psi = -(d10 * a_l + d11 * a_n + jz * psi_dot * p * sphi) * inv_c
    b00, b01, b10, b11 = c[_CLDA], c[_CLDR], c[_CNDA], c[_CNDR]
    m00 = qsb * (d00 * b00 + d01 * b10)
    m01 = qsb * (d00 * b01 + d01 * b11)
    m10 = qsb * (d10 * b00 + d11 * b10) * inv_c
    m11 = qsb * (d10 * b01 + d11 * b11) * inv_c
    return jx, jz, df_phi, df_psi, m00, m01, m10, m11


def lateral_terms_scalar(af: Airframe, roll_rad: float, roll_rate_rps: float, yaw_rate_rps: float,
                         sideslip_rad: float, speed_mps: float, rho_kgpm3: float
                         ) -> tuple[float, float, float, float, float, float, float, float]:
    """The Eq. 5 terms as plain floats: ``(Ix, Iz, dF_phi, dF_psi, M00, M01, M10, M11)``.

    I = diag(Ix, Iz) (kg m^2), dF (N m), M (N m per rad). See the module docstring for the formulas. No
    validation (callers validate).
    """
    return terms_core(airframe_constants(af), float(roll_rad), float(roll_rate_rps), float(yaw_rate_rps),
                      float(sideslip_rad), float(speed_mps), float(rho_kgpm3))


def lateral_model_terms(af: Airframe, roll_rad: float, roll_rate_rps: float, yaw_rate_rps: float,
                        sideslip_rad: float, speed_mps: float, rho_kgpm3: float) -> ModelTerms:
    """I, dF/dUpsilon_dot and M of Eq. 5 at one flight condition (SI units, radians).

    ``roll_rad`` phi, ``roll_rate_rps`` phi_dot, ``yaw_rate_rps`` psi_dot (Euler rates, theta = 0),
    ``sideslip_rad`` beta (positive: air from the right, i.e. velocity to the right of the nose),
    ``speed_mps`` true airspeed V, ``rho_kgpm3`` air density. Used by the simplified plant with its own
    state and by the JSBSim plant with JSBSim's measured speed, density and sideslip.

    Raises ValueError for non-finite input, V < :data:`MIN_SPEED_MPS`, rho <= 0 or |phi| beyond
    :data:`MAX_ROLL_FOR_TERMS_RAD` (where the psi coordinate is singular).
    """
    if not math.isfinite(roll_rad + roll_rate_rps + yaw_rate_rps + sideslip_rad + speed_mps + rho_kgpm3):
        vals = (roll_rad, roll_rate_rps, yaw_rate_rps, sideslip_rad, speed_mps, rho_kgpm3)
        raise ValueError(f"lateral_model_terms: non-finite input {vals!r}")
    if speed_mps < MIN_SPEED_MPS:
        raise ValueError(f"lateral_model_terms: airspeed {speed_mps!r} m/s below {MIN_SPEED_MPS} m/s")
    if rho_kgpm3 <= 0.0:
        raise ValueError(f"lateral_model_terms: air density must be > 0, got {rho_kgpm3!r}")
    if abs(roll_rad) > MAX_ROLL_FOR_TERMS_RAD:
        raise ValueError(f"lateral_model_terms: |roll| {math.degrees(roll_rad):.1f} deg is beyond the model's "
                         f"{math.degrees(MAX_ROLL_FOR_TERMS_RAD):.0f} deg")
    ix, iz, df0, df1, m00, m01, m10, m11 = lateral_terms_scalar(af, roll_rad, roll_rate_rps, yaw_rate_rps,
                                                                sideslip_rad, speed_mps, rho_kgpm3)
    return ModelTerms.from_scalars(ix, 0.0, 0.0, iz, df0, df1, m00, m01, m10, m11)


@njit(cache=True)
def simplified_rhs_core(c, chi, phi, phi_dot, psi, psi_dot, da, dr, v, rho):
    """xdot of the simplified plant's 7-state (Eq. 1, 4, 5; ``uavcosim.plants.simplified``) from
    airframe_constants ``c`` (compiled: four calls per RK4 substep). Here, beside :func:`terms_core`, because numba's
    on-disk cache keys a compiled function on its own file only: in the plant's module its cached copy would keep
    the old terms after an edit of this one."""
    beta = math.pi - (math.pi - (chi - psi)) % (2.0 * math.pi)   # wrap to (-pi, pi]
    ix, iz, df0, df1, m00, m01, m10, m11 = terms_core(c, phi, phi_dot, psi_dot, beta, v, rho)
    phi_dd = (m00 * da + m01 * dr - df0) / ix
    psi_dd = (m10 * da + m11 * dr - df1) / iz
    side = 0.5 * rho * v * v * c[4] * c[17] * beta / (c[16] * v)    # S, C_Y_beta, mass
    chi_dot = G_MPS2 * math.tan(phi) / v + side
    return v * math.cos(chi), v * math.sin(chi), chi_dot, phi_dot, phi_dd, psi_dot, psi_dd


@njit(cache=True)
def simplified_rk4_run(c, x, da, dr, v, rho, h, n, max_roll):
    """``n`` RK4 substeps of ``h`` s from ``x`` (7,) holding (da, dr). Returns (x, code, substep): code 0 ok,
    1 non-finite state, 2 |roll| beyond ``max_roll``, at ``substep`` (0-based)."""
    y = x.copy()
    k1 = np.empty(7)
    k2 = np.empty(7)
    k3 = np.empty(7)
    k4 = np.empty(7)
    t = np.empty(7)
    for i in range(n):
        r = simplified_rhs_core(c, y[2], y[3], y[4], y[5], y[6], da, dr, v, rho)
        for m in range(7):
            k1[m] = r[m]
            t[m] = y[m] + 0.5 * h * k1[m]
        r = simplified_rhs_core(c, t[2], t[3], t[4], t[5], t[6], da, dr, v, rho)
        for m in range(7):
            k2[m] = r[m]
            t[m] = y[m] + 0.5 * h * k2[m]
        r = simplified_rhs_core(c, t[2], t[3], t[4], t[5], t[6], da, dr, v, rho)
        for m in range(7):
            k3[m] = r[m]
            t[m] = y[m] + h * k3[m]
        r = simplified_rhs_core(c, t[2], t[3], t[4], t[5], t[6], da, dr, v, rho)
        for m in range(7):
            k4[m] = r[m]
        finite = True
        for m in range(7):
            y[m] = y[m] + (h / 6.0) * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m])
            if not math.isfinite(y[m]):
                finite = False
        if not finite:
            return y, 1, i
        if abs(y[3]) > max_roll:
            return y, 2, i
    return y, 0, n


@dataclass(frozen=True)
class SimplifiedTicks:
    """What the loop's compiled ticks (:func:`uavcosim.compiled_ticks.fly_ticks`) need of a plant whose dynamics are
    the simplified model of this module (SI units, rad).

    Attributes:
        constants: :func:`~uavcosim.plants.lateral.airframe_constants` of its airframe.
        speed_mps: the constant airspeed; ``rho_kgpm3`` the air density; ``altitude_m`` the constant altitude.
        substeps: RK4 substeps per control period, of ``substep_s`` seconds each.
        max_roll_rad: the roll beyond which it diverges.
        max_aileron_rad, max_rudder_rad: the deflection limits it saturates the command to (Eq. 6).
        x: its 7-state now (:data:`~uavcosim.plants.simplified.STATE_NAMES`); ``t_s`` its clock.
    """

    constants: np.ndarray
    speed_mps: float
    rho_kgpm3: float
    altitude_m: float
    substeps: int
    substep_s: float
    max_roll_rad: float
    max_aileron_rad: float
    max_rudder_rad: float
    x: np.ndarray
    t_s: float
