"""Longitudinal holds: elevator and throttle keep the scenario's altitude and airspeed.

The paper's controller (Sec. 4, Eq. 42) is lateral only: it assumes theta = 0 and V constant
(Eq. 1-4). On the six-degree-of-freedom JSBSim plant something has to make that true, so these two
loops fly the longitudinal axis around the trim point (successive loop closure, as Beard & McLain
2012 Ch. 6):

- **altitude hold** -> pitch command -> elevator:
  theta_c = theta_trim + sat(k_h e_h + k_hi int(e_h) - k_hd h_dot, +-theta_max),  e_h = h_ref - h,
  delta_e = delta_e_trim + delta_e_turn(phi) - k_theta (theta_c - theta) + k_q q.
  Positive elevator is nose down (the book's sign, C_m_delta_e < 0), hence the minus sign on the
  pitch error and the plus sign on the pitch-rate damping.
- **turn feed-forward**: in a level coordinated turn at bank phi the lift must grow by the load
  factor n = 1/cos(phi) (Eq. 3); the elevator is moved ahead by elevator_per_g (n - 1), the elevator
  change per extra g from the aircraft's static pitch balance (see :func:`elevator_per_g`), and
  theta_c is raised by alpha_per_g (n - 1) so that the pitch loop does not fight the larger alpha.
- **airspeed hold**: throttle = throttle_trim + k_v e_v + k_vi int(e_v), e_v = V_ref - V, in 0..1.

Anti-windup: each integrator is frozen when its loop output is saturated in the direction the error
would push it (conditional integration), and clamped to a bound that alone could saturate the loop.
Documented with measured performance in docs/jsbsim-plant.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavcosim.airframe import G_MPS2, Airframe
from uavcosim.control.laws import holds_core
from uavcosim.plants.base import Command, VehicleState


@dataclass(frozen=True, slots=True)
class HoldGains:
    """Gains of :class:`LongitudinalHolds` (SI, radians). Defaults tuned on the JSBSim aerosonde."""

    k_h: float = 0.012           # rad of pitch per m of altitude error
    k_hi: float = 0.0015         # rad per (m s)
    k_hd: float = 0.025          # rad per (m/s) of climb rate
    theta_max_rad: float = math.radians(12.0)
    k_theta: float = 0.8         # rad of elevator per rad of pitch error
    k_q: float = 0.12            # rad of elevator per rad/s of pitch rate
    k_v: float = 0.12            # throttle per (m/s) of airspeed error
    k_vi: float = 0.03           # throttle per (m/s s)
    elevator_max_rad: float = math.radians(25.0)
    elevator_per_g_rad: float = -0.09292  # aerosonde at 30 m/s, see elevator_per_g
    alpha_per_g_rad: float = 0.12226      # aerosonde at 30 m/s, see elevator_per_g

    @classmethod
    def for_airframe(cls, af: Airframe, speed_mps: float, rho_kgpm3: float | None = None, **kw: float) -> HoldGains:
        """Default gains with the turn feed-forward of ``af`` at ``speed_mps`` (see :func:`elevator_per_g`)."""
        de, da = elevator_per_g(af, speed_mps, rho_kgpm3)
        return cls(elevator_per_g_rad=de, alpha_per_g_rad=da, **kw)

    def __post_init__(self) -> None:
        for name in ("k_h", "k_hi", "k_hd", "theta_max_rad", "k_theta", "k_q", "k_v", "k_vi", "elevator_max_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"HoldGains.{name} = {v}: must be a finite non-negative number")


def elevator_per_g(af: Airframe, speed_mps: float, rho_kgpm3: float | None = None) -> tuple[float, float]:
    """(elevator per extra g, alpha per extra g) in rad from the airframe's static pitch balance.

    One extra g of load factor needs Delta C_L = C_L_trim = m g / (q S); attached-flow lift gives
    Delta alpha = Delta C_L / C_L_alpha (the elevator's own lift neglected) and the pitch balance
    C_m_alpha Delta alpha + C_m_delta_e Delta delta_e = 0 gives Delta delta_e = -C_m_alpha/C_m_delta_e
    Delta alpha. Aerosonde at 30 m/s (rho 1.2682): (-0.0929, 0.1223) rad.
    """
    rho = af.rho_kgpm3 if rho_kgpm3 is None else rho_kgpm3
    if not (speed_mps > 0.0 and rho > 0.0):
        raise ValueError(f"elevator_per_g: speed {speed_mps} m/s and density {rho} must be positive")
    c_l = af.mass_kg * G_MPS2 / (0.5 * rho * speed_mps**2 * af.wing_area_m2)
    d_alpha = c_l / af.c_l_alpha
    return -af.c_m_alpha / af.c_m_delta_e * d_alpha, d_alpha


class LongitudinalHolds:
    """Altitude and airspeed holds around a trim point; :meth:`command` once per control tick.

    ``trim`` is the plant's trimmed :class:`Command` (elevator_rad, throttle feed-forward), ``dt_s``
    the control period. ``theta_trim_rad`` is the trimmed pitch attitude (the first state's pitch
    when None).
    """

    def __init__(
        self,
        altitude_ref_m: float,
        speed_ref_mps: float,
        trim: Command,
        dt_s: float,
        gains: HoldGains | None = None,
        theta_trim_rad: float | None = None,
    ):
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s {dt_s}: must be positive")
        if not (math.isfinite(speed_ref_mps) and speed_ref_mps > 0.0):
            raise ValueError(f"speed_ref_mps {speed_ref_mps}: must be positive")
        if not math.isfinite(altitude_ref_m):
            raise ValueError(f"altitude_ref_m {altitude_ref_m}: must be finite")
        self.altitude_ref_m = altitude_ref_m
        self.speed_ref_mps = speed_ref_mps
        self.trim = trim
        self.dt_s = dt_s
        self.gains = gains or HoldGains()
        self.theta_trim_rad = theta_trim_rad
        self.integrators = np.zeros(2)   # altitude (m s) and airspeed (m) error integrals
        self._const: np.ndarray | None = None

    def constants(self) -> np.ndarray:
        """What :func:`holds_core` reads besides the state: the gains, the references, the trim and the period, as
        a float64 (16,) array, built on first use (the holds' settings are fixed once they fly)."""
        if self._const is None:
            g, tr = self.gains, self.trim
            self._const = np.array([g.k_h, g.k_hi, g.k_hd, g.theta_max_rad, g.k_theta, g.k_q, g.k_v, g.k_vi,
                                    g.elevator_max_rad, g.elevator_per_g_rad, g.alpha_per_g_rad, self.altitude_ref_m,
                                    self.speed_ref_mps, tr.elevator_rad, tr.throttle, self.dt_s],
                                   dtype=np.float64)
        return self._const

    def command(self, state: VehicleState) -> tuple[float, float]:
        """(elevator_rad, throttle 0..1) for the next control period (:func:`holds_core`)."""
        if self.theta_trim_rad is None:
            self.theta_trim_rad = state.pitch_rad
        return holds_core(state.altitude_m, state.roll_rad, state.climb_rate_mps, state.pitch_rad,
                          state.pitch_rate_rps, state.speed_mps, self.theta_trim_rad, self.constants(),
                          self.integrators)
