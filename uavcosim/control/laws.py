"""The compiled control laws: the PBC of Eq. 42 with the saturation of Eq. 6, the longitudinal holds, and the two
in one call for the surface controller.

The three functions share this one module on purpose. numba's on-disk cache keys a compiled function on its own
source file only: a cached :func:`surface_chain` in another module would keep the old arithmetic of an edited
:func:`pbc_core` (found by the mutation check, whose flipped aileron sign flew unnoticed). Here any edit to any of
them invalidates all three.

:class:`~uavcosim.control.pbc.PBCController` and :class:`~uavcosim.control.holds.LongitudinalHolds` call
:func:`pbc_core` and :func:`holds_core`; :class:`uavcosim.sim.SurfaceController` calls :func:`surface_chain`, so a
tick's commands are the same to the bit whichever way they are computed (``tests/test_control_chain.py``).
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["pbc_core", "holds_core", "surface_chain", "PBC_OK", "PBC_NOT_FINITE", "PBC_SINGULAR"]

PBC_OK, PBC_NOT_FINITE, PBC_SINGULAR = 0, 1, 2
"""The status codes of :func:`pbc_core`."""


@njit(cache=True)
def pbc_core(roll_rad, roll_rate_rps, yaw_rad, yaw_rate_rps, r_roll_rad, r_roll_rate_rps, r_roll_acc_rps2, r_yaw_rad,
             r_yaw_rate_rps, r_yaw_acc_rps2, i00, i01, i10, i11, d0, d1, m00, m01, m10, m11, g):
    """Eq. 42 with the saturation of Eq. 6, in floats: the one implementation of the control law.

    Args:
        roll_rad, roll_rate_rps, yaw_rad, yaw_rate_rps: the measurement (rad, rad/s).
        r_*: the reference sample: roll, its rate and acceleration; yaw, its rate and acceleration.
        i00..m11: the Eq. 5 terms, row-major I (kg m^2), dF (N m), M (N m/rad).
        g: :meth:`PBCController.gain_array` (k1, k2 row-major; the aileron and rudder limits, rad).

    Returns:
        (status, aileron_rad, rudder_rad, unsaturated aileron_rad, unsaturated rudder_rad, saturated):
        status :data:`PBC_OK`, :data:`PBC_NOT_FINITE` (a non-finite error) or :data:`PBC_SINGULAR` (M singular),
        the deflections zero unless OK.
    """
    e0 = roll_rad - r_roll_rad
    e1 = math.pi - (math.pi - (yaw_rad - r_yaw_rad)) % (2.0 * math.pi)   # wrap_pi
    ed0 = roll_rate_rps - r_roll_rate_rps
    ed1 = yaw_rate_rps - r_yaw_rate_rps
    if not (math.isfinite(e0) and math.isfinite(e1) and math.isfinite(ed0) and math.isfinite(ed1)):
        return PBC_NOT_FINITE, 0.0, 0.0, 0.0, 0.0, False
    tau0 = i00 * r_roll_acc_rps2 + i01 * r_yaw_acc_rps2 + d0 - (g[0] * ed0 + g[1] * ed1) - (g[4] * e0 + g[5] * e1)
    tau1 = i10 * r_roll_acc_rps2 + i11 * r_yaw_acc_rps2 + d1 - (g[2] * ed0 + g[3] * ed1) - (g[6] * e0 + g[7] * e1)
    det = m00 * m11 - m01 * m10
    scale = max(abs(m00), abs(m01), abs(m10), abs(m11)) ** 2
    if not math.isfinite(det) or abs(det) <= 1e-12 * scale:
        return PBC_SINGULAR, 0.0, 0.0, 0.0, 0.0, False
    u0 = (m11 * tau0 - m01 * tau1) / det
    u1 = (m00 * tau1 - m10 * tau0) / det
    la, lr = g[8], g[9]
    ratio = max(abs(u0) / la, abs(u1) / lr)
    if ratio > 1.0:
        s0 = min(la, max(-la, u0 / ratio))  # the clip only removes rounding (<= 1 ulp)
        s1 = min(lr, max(-lr, u1 / ratio))
        return PBC_OK, s0, s1, u0, u1, True
    return PBC_OK, u0, u1, u0, u1, False


@njit(cache=True)
def holds_core(altitude_m, roll_rad, climb_rate_mps, pitch_rad, pitch_rate_rps, speed_mps, theta_trim_rad, c, integ):
    """One tick of the altitude and airspeed holds (the module docstring's laws): the one implementation.

    Args:
        altitude_m, roll_rad, climb_rate_mps, pitch_rad, pitch_rate_rps, speed_mps: the vehicle's state.
        theta_trim_rad: the trimmed pitch attitude (rad).
        c: :meth:`LongitudinalHolds.constants`.
        integ: (2,) the altitude and airspeed integrators (m s, m), updated in place.

    Returns:
        (elevator_rad, throttle 0..1).
    """
    k_h, k_hi, k_hd, theta_max, k_theta, k_q, k_v, k_vi = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
    elevator_max, elevator_per_g, alpha_per_g = c[8], c[9], c[10]
    altitude_ref, speed_ref, trim_elevator, trim_throttle, dt = c[11], c[12], c[13], c[14], c[15]
    # --- altitude -> pitch command
    e_h = altitude_ref - altitude_m
    n_minus_1 = 1.0 / max(math.cos(roll_rad), 0.2) - 1.0
    raw = k_h * e_h + k_hi * integ[0] - k_hd * climb_rate_mps
    dtheta = min(max(raw, -theta_max), theta_max)
    saturated = dtheta != raw
    if not (saturated and (raw > 0.0) == (e_h > 0.0)):
        integ[0] += e_h * dt
        if k_hi > 0.0:
            bound = theta_max / k_hi
            integ[0] = min(max(integ[0], -bound), bound)
    theta_c = theta_trim_rad + dtheta + alpha_per_g * n_minus_1
    # --- pitch loop -> elevator (positive elevator = nose down)
    de_raw = trim_elevator + elevator_per_g * n_minus_1 - k_theta * (theta_c - pitch_rad) + k_q * pitch_rate_rps
    elevator = min(max(de_raw, -elevator_max), elevator_max)
    # --- airspeed -> throttle
    e_v = speed_ref - speed_mps
    t_raw = trim_throttle + k_v * e_v + k_vi * integ[1]
    throttle = min(max(t_raw, 0.0), 1.0)
    if not (t_raw != throttle and (t_raw > throttle) == (e_v > 0.0)):
        integ[1] += e_v * dt
        if k_vi > 0.0:
            bound = 1.0 / k_vi
            integ[1] = min(max(integ[1], -bound), bound)
    return elevator, throttle


@njit(cache=True)
def surface_chain(roll_m_rad, roll_rate_rps, yaw_m_rad, yaw_rate_rps, r_roll_rad, r_roll_rate_rps, r_roll_acc_rps2,
                  r_yaw_rad, r_yaw_rate_rps, r_yaw_acc_rps2, i00, i01, i10, i11, d0, d1, m00, m01, m10, m11, gains,
                  altitude_m, roll_rad, climb_rate_mps, pitch_rad, pitch_rate_rps, speed_mps, theta_trim_rad,
                  hold_constants, integrators):
    """One tick of the surface controller.

    Args:
        roll_m_rad, roll_rate_rps, yaw_m_rad, yaw_rate_rps: the PBC's measurement (rad, rad/s).
        r_*: the reference sample (roll, its rate and acceleration; yaw, its rate and acceleration).
        i00..m11: the plant's Eq. 5 terms; gains: :meth:`~uavcosim.control.pbc.PBCController.gain_array`.
        altitude_m, roll_rad, climb_rate_mps, pitch_rad, pitch_rate_rps, speed_mps: the true state the holds fly.
        theta_trim_rad, hold_constants, integrators: the holds' trimmed pitch, constants and integrators
            (:func:`~uavcosim.control.holds.holds_core`; the integrators are updated in place).

    Returns:
        (status, aileron_rad, rudder_rad, elevator_rad, throttle): status as :func:`pbc_core`'s; when it is not
        OK nothing else is computed and the integrators are left as they were.
    """
    status, aileron, rudder, _, _, _ = pbc_core(roll_m_rad, roll_rate_rps, yaw_m_rad, yaw_rate_rps, r_roll_rad,
                                                r_roll_rate_rps, r_roll_acc_rps2, r_yaw_rad, r_yaw_rate_rps,
                                                r_yaw_acc_rps2, i00, i01, i10, i11, d0, d1, m00, m01, m10, m11, gains)
    if status != PBC_OK:
        return status, 0.0, 0.0, 0.0, 0.0
    elevator, throttle = holds_core(altitude_m, roll_rad, climb_rate_mps, pitch_rad, pitch_rate_rps, speed_mps,
                                    theta_trim_rad, hold_constants, integrators)
    return status, aileron, rudder, elevator, throttle
