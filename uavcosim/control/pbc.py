"""Passivity-based lateral controller (paper Sec. 4, Eq. 40-48).

With Upsilon = [phi, psi] and the model terms of Eq. 5 (I, dF/dUpsilon_dot, M, supplied as
:class:`~uavcosim.plants.base.ModelTerms` by whichever plant is flown), the control law is

    u = M^-1 [ I Upsilon_ddot_r + dF/dUpsilon_dot - k1 e_dot - k2 e ],   e = Upsilon - Upsilon_r   (Eq. 42)

which turns the closed loop into I e_ddot + k1 e_dot + k2 e = 0 (Eq. 44-45), with the storage function
H = 1/2 e^T k2 e + 1/2 e_dot^T I e_dot (Eq. 46) and H_dot = -e_dot^T k1 e_dot <= 0 (Eq. 48).

Gains (:meth:`PBCController.gains_for`): k2 = S W^2 S, k1 = 2 zeta S W S with S = I^(1/2) and
W = diag(w_roll, w_yaw). For the diagonal I of :mod:`uavcosim.plants.lateral` this is k2 = I W^2,
k1 = 2 zeta I W, i.e. each error axis is a second-order system of natural frequency w and damping zeta.

Saturation (Eq. 6) and anti-windup: the law has no integrator, so there is no state to wind up; once the
demand is back inside the limits the output is exactly Eq. 42 again. When the demand exceeds a limit the
whole deflection vector is scaled by one factor s in (0, 1] (direction-preserving), so the applied
generalised moment is M (s u) = s * (the designed moment): the roll/yaw moment ratio that the M^-1
decoupling computed is kept. Per-axis clipping would instead change the moment's direction (M couples
aileron and rudder strongly: rolling without yawing needs rudder), turning a roll demand into an unwanted
yaw moment. Details: ``docs/pbc.md``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from uavcosim.angles import wrap_pi
from uavcosim.control.laws import PBC_NOT_FINITE, pbc_core
from uavcosim.errors import ControllerError
from uavcosim.plants.base import Limits, ModelTerms
from uavcosim.scenario import ControllerSpec

__all__ = ["Measurement", "ControlOutput", "PBCController", "pbc_core", "storage_function", "wrap_pi",
           "ControllerError"]


class Measurement(NamedTuple):
    """Measured lateral state: roll phi (rad), phi_dot (rad/s), yaw psi (rad), psi_dot (rad/s)."""

    roll_rad: float
    roll_rate_rps: float
    yaw_rad: float
    yaw_rate_rps: float


class ControlOutput(NamedTuple):
    """Saturated aileron and rudder (rad), the unsaturated Eq. 42 demand (2,) and whether it was scaled."""

    aileron_rad: float
    rudder_rad: float
    unsaturated: np.ndarray
    saturated: bool


def _sqrtm_spd(a: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh(0.5 * (a + a.T))
    if np.any(w <= 0):
        raise ControllerError(f"inertia matrix is not positive definite: eigenvalues {w!r}")
    return (v * np.sqrt(w)) @ v.T


def storage_function(err: np.ndarray, err_dot: np.ndarray, terms: ModelTerms, k2: np.ndarray) -> float:
    """Stored energy H of Eq. 46: 1/2 e^T k2 e + 1/2 e_dot^T I e_dot (J, with e in rad, e_dot in rad/s)."""
    e = np.asarray(err, dtype=float)
    ed = np.asarray(err_dot, dtype=float)
    return float(0.5 * e @ (k2 @ e) + 0.5 * ed @ (terms.inertia @ ed))


class PBCController:
    """The PBC of Eq. 42 with the gains of :meth:`gains_for` and the saturation of Eq. 6.

    Sees the vehicle only through :class:`ModelTerms` (per call) and :class:`Limits`; holds no state
    between calls (no integrator), so the same controller serves any plant and any number of replans.

    Args:
        spec: the scenario's controller settings (natural frequencies, damping ratio).
        limits: the deflection limits of Eq. 6 (rad).

    Raises:
        ControllerError: a non-positive or non-finite frequency or damping ratio, or a non-positive limit.
    """

    def __init__(self, spec: ControllerSpec, limits: Limits):
        for name in ("roll_natural_freq_rps", "yaw_natural_freq_rps", "damping_ratio"):
            v = getattr(spec, name)
            if not (math.isfinite(v) and v > 0):
                raise ControllerError(f"controller.{name} must be > 0, got {v!r}")
        if not (limits.max_aileron_rad > 0 and limits.max_rudder_rad > 0):
            raise ControllerError(f"deflection limits must be > 0, got {limits!r}")
        self.spec = spec
        self.limits = limits
        self._w = np.array([spec.roll_natural_freq_rps, spec.yaw_natural_freq_rps])
        self._zeta = spec.damping_ratio
        self._lim = np.array([limits.max_aileron_rad, limits.max_rudder_rad])
        self._lim_f = (float(limits.max_aileron_rad), float(limits.max_rudder_rad))
        self._gain_cache: dict[tuple[float, ...], tuple[float, ...]] = {}
        self._gain_key: tuple[float, ...] | None = None
        self._gain_arr = np.zeros(10)

    def gains_for(self, terms: ModelTerms) -> tuple[np.ndarray, np.ndarray]:
        """(k1, k2), both symmetric positive definite: k2 = S W^2 S, k1 = 2 zeta S W S, S = I^(1/2).

        Args:
            terms: the model terms; only the inertia I is used.

        Returns:
            (k1, k2), 2x2 arrays (N m s/rad and N m/rad).

        Raises:
            ControllerError: I is not positive definite.
        """
        inertia = np.asarray(terms.inertia, dtype=float)
        if inertia[0, 1] == 0.0 and inertia[1, 0] == 0.0:  # the usual diagonal I: no eigendecomposition
            d = np.diag(inertia)
            if np.any(d <= 0):
                raise ControllerError(f"inertia matrix is not positive definite: {inertia!r}")
            return np.diag(2.0 * self._zeta * d * self._w), np.diag(d * self._w**2)
        s = _sqrtm_spd(inertia)
        wm = np.diag(self._w)
        return 2.0 * self._zeta * s @ wm @ s, s @ wm @ wm @ s

    def errors(self, meas: Measurement, ref) -> tuple[np.ndarray, np.ndarray]:
        """Tracking error e = Upsilon - Upsilon_r (Eq. 40; yaw wrapped to (-pi, pi]) and its rate (rad, rad/s)."""
        e = np.array([meas.roll_rad - ref.roll_rad, wrap_pi(meas.yaw_rad - ref.yaw_rad)])
        ed = np.array([meas.roll_rate_rps - ref.roll_rate_rps, meas.yaw_rate_rps - ref.yaw_rate_rps])
        return e, ed

    def _gains_scalar(self, key: tuple[float, ...]) -> tuple[float, ...]:
        """(k1 00, 01, 10, 11, k2 00, 01, 10, 11) for the inertia ``key`` (I00, I01, I10, I11), cached: I is
        constant for a rigid airframe."""
        g = self._gain_cache.get(key)
        if g is None:
            k1, k2 = self.gains_for(ModelTerms(np.array(key).reshape(2, 2), np.zeros(2), np.eye(2)))
            g = tuple(k1.ravel().tolist()) + tuple(k2.ravel().tolist())
            if len(self._gain_cache) > 64:
                self._gain_cache.clear()
            self._gain_cache[key] = g
        return g

    def cached_gains(self) -> tuple[tuple[float, ...], np.ndarray] | None:
        """The inertia (I00, I01, I10, I11) the last :meth:`gain_array` was computed for, and that array; None before
        the first (the loop's compiled ticks reuse it while the inertia stays the same)."""
        return None if self._gain_key is None else (self._gain_key, self._gain_arr)

    def gain_array(self, terms: ModelTerms) -> np.ndarray:
        """The gains and limits :func:`pbc_core` reads, for the inertia of ``terms``: (k1 row-major, k2 row-major,
        aileron limit, rudder limit) as a float64 (10,) array, cached (I is constant for a rigid airframe).

        Raises:
            ControllerError: I is not positive definite.
        """
        s = terms.scalars
        key = (s[0], s[1], s[2], s[3])
        if key != self._gain_key:
            self._gain_arr = np.array(self._gains_scalar(key) + self._lim_f, dtype=np.float64)
            self._gain_key = key
        return self._gain_arr

    def command(self, meas: Measurement, ref, terms: ModelTerms) -> ControlOutput:
        """Eq. 42 for the reference sample ``ref`` (a ``RefSample``: roll_rad, roll_rate_rps, roll_acc_rps2, yaw_rad,
        yaw_rate_rps, yaw_acc_rps2), saturated by direction-preserving scaling to the Eq. 6 limits.

        The arithmetic is :func:`pbc_core` (compiled: called at the control rate, where numpy's per-call overhead on
        2x2 arrays is ten times the arithmetic); ``tests/test_pbc.py`` checks it against the matrix form.

        Args:
            meas: the measured roll, roll rate, yaw, yaw rate (rad, rad/s); the yaw error is wrapped.
            ref: the reference sample at this tick.
            terms: Eq. 5 terms of the plant at this state.

        Returns:
            :class:`ControlOutput`: aileron and rudder (rad) within the limits, the unsaturated demand and
            whether it was scaled.

        Raises:
            ControllerError: a non-finite measurement or reference, a singular input matrix M, or an inertia
                that is not positive definite.
        """
        i00, i01, i10, i11, d0, d1, m00, m01, m10, m11 = terms.scalars
        status, s0, s1, u0, u1, saturated = pbc_core(
            meas.roll_rad, meas.roll_rate_rps, meas.yaw_rad, meas.yaw_rate_rps, ref.roll_rad, ref.roll_rate_rps,
            ref.roll_acc_rps2, ref.yaw_rad, ref.yaw_rate_rps, ref.yaw_acc_rps2, i00, i01, i10, i11, d0, d1, m00, m01,
            m10, m11, self.gain_array(terms))
        if status:
            raise self.failure(status, meas, ref, terms)
        return ControlOutput(s0, s1, np.array([u0, u1]), saturated)

    @staticmethod
    def failure(status: int, meas, ref, terms: ModelTerms) -> ControllerError:
        """The :class:`ControllerError` of a non-zero :func:`pbc_core` status."""
        if status == PBC_NOT_FINITE:
            return ControllerError(f"non-finite measurement or reference: {meas!r}, {ref!r}")
        return ControllerError(f"input matrix M is singular: {terms.input_matrix!r}")
