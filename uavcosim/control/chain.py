"""The surface controller's per-tick chain in one compiled call: the PBC of Eq. 42 and the longitudinal holds.

:class:`uavcosim.sim.SurfaceController` calls :func:`surface_chain` once a control tick. It is
:func:`uavcosim.control.pbc.pbc_core` followed by :func:`uavcosim.control.holds.holds_core`, the same two
implementations that :class:`~uavcosim.control.pbc.PBCController` and
:class:`~uavcosim.control.holds.LongitudinalHolds` run, so the commands are the same to the bit; one call instead
of two Python methods and their result objects is what it saves (``docs/performance.md``).
"""

from __future__ import annotations

from numba import njit

from uavcosim.control.holds import holds_core
from uavcosim.control.pbc import PBC_OK, pbc_core

__all__ = ["surface_chain"]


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
