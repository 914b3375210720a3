"""A simplified lateral model in the form of the paper's Sec. 2.2 (Eq. 1-6; terms derived from the Aerosonde
data, course and heading separate: docs/simplified-model.md) as a pure ODE and a fixed-step RK4 plant.

State ``x = [x_m, y_m, course_rad, roll_rad, roll_rate_rps, yaw_rad, yaw_rate_rps]`` (x north, y east):

- Eq. 1 with theta = 0: the position moves along the velocity direction (course chi) at constant V;
- Eq. 4: chi_dot = g tan(phi) / V (coordinated turn), plus the side-force relaxation
  qbar S C_Y_beta beta / (m V) which is zero in a coordinated turn (beta = 0) and turns the velocity toward
  the nose when the aircraft sideslips (so heading and course cannot drift apart without bound);
- Eq. 5: I Upsilon_ddot + dF/dUpsilon_dot = M u for Upsilon = [phi, psi], terms from
  :func:`uavcosim.plants.lateral.lateral_model_terms` with the sideslip beta = wrap(chi - psi);
- Eq. 6: deflections saturated to the limits.

Sideslip sign: beta > 0 when the velocity is to the right of the nose (chi > psi), the book's convention;
with C_n_beta > 0 the weathercock moment then yaws the nose right, toward the velocity (stable). (The
brief's ``beta = psi - chi`` has the opposite sign and would make the weathercock mode unstable.)

Speed and altitude are constant by construction; elevator and throttle are ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from uavcosim.airframe import AEROSONDE, Airframe
from uavcosim.angles import wrap_pi
from uavcosim.errors import InputError, SetupError
from uavcosim.plants.base import (
    Command,
    CommandLevel,
    InitialCondition,
    Limits,
    ModelTerms,
    PlantDiverged,
    PlantSetupError,
    PlantStateError,
    VehicleState,
)
from uavcosim.plants.lateral import (
    SimplifiedTicks,
    airframe_constants,
    lateral_model_terms,
    simplified_rhs_core,
    simplified_rk4_run,
)
from uavcosim.plants.registry import limits_of

if TYPE_CHECKING:
    from uavcosim.scenario import Scenario

__all__ = ["SimplifiedParams", "simplified_dynamics", "SimplifiedPlant", "MAX_ROLL_RAD",
           "STATE_NAMES"]

MAX_ROLL_RAD = math.radians(80.0)
"""|roll| beyond this raises :class:`PlantDiverged` (the model's envelope)."""

STATE_NAMES = ("x_m", "y_m", "course_rad", "roll_rad", "roll_rate_rps", "yaw_rad", "yaw_rate_rps")


@dataclass(frozen=True, slots=True)
class SimplifiedParams:
    """Parameters of :func:`simplified_dynamics`: airframe, constant airspeed (m/s), density (kg/m^3), limits."""

    airframe: Airframe
    speed_mps: float
    rho_kgpm3: float
    limits: Limits


def _saturate(u0: float, u1: float, lim: Limits) -> tuple[float, float]:
    return (min(max(u0, -lim.max_aileron_rad), lim.max_aileron_rad),
            min(max(u1, -lim.max_rudder_rad), lim.max_rudder_rad))


def _rhs(x: np.ndarray | list[float], da: float, dr: float, p: SimplifiedParams) -> list[float]:
    _, _, chi, phi, phi_dot, psi, psi_dot = (float(v) for v in x)
    return list(simplified_rhs_core(airframe_constants(p.airframe), chi, phi, phi_dot, psi, psi_dot, float(da),
                                    float(dr), float(p.speed_mps), float(p.rho_kgpm3)))


def simplified_dynamics(t: float, x: np.ndarray, u: np.ndarray, params: SimplifiedParams) -> np.ndarray:
    """Time derivative of the state (Eq. 1, 4, 5 with the deflections saturated by Eq. 6).

    ``t`` (s) is unused (the model is time invariant) and kept for the ``f(t, x, u, params)`` form;
    ``x`` the 7-state above (SI, rad); ``u = [delta_a, delta_r]`` (rad). Returns ``xdot`` (7,).
    """
    da, dr = _saturate(float(u[0]), float(u[1]), params.limits)
    return np.array(_rhs(x, da, dr, params))


class SimplifiedPlant:
    """Fixed-step RK4 integration of :func:`simplified_dynamics`, implementing the ``SurfacePlant`` protocol.

    ``step(cmd, dt_s)`` takes ``dt_s * rate_hz`` substeps, which must be an integer (the integer rate ratios of
    docs/architecture.md). The command is held (zero-order hold) over the step and saturated to ``limits``.
    The applied deflections are not observable; saturation shows as identical states for any command beyond the
    limits. ``step``/``model_terms`` before :meth:`reset`, and any call after :meth:`close`, raise
    :class:`~uavcosim.errors.PlantStateError` (as on every plant; :func:`uavcosim.plants.check.check_plant`).

    Args:
        airframe: the aircraft's data (the aerosonde of Beard & McLain by default).
        rate_hz: the RK4 integration rate (Hz), > 0.
        limits: the deflection limits of Eq. 6 (rad), > 0.
        rho_kgpm3: air density (kg/m^3), > 0; None uses the airframe's.

    Raises:
        PlantSetupError: a non-positive or non-finite rate, a non-positive limit or density.
    """

    name = "simplified"
    command_level = CommandLevel.SURFACE

    def __init__(self, airframe: Airframe = AEROSONDE, rate_hz: float = 200.0,
                 limits: Limits = Limits(math.radians(25.0), math.radians(30.0)),  # noqa: B008 (frozen)
                 rho_kgpm3: float | None = None):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise PlantSetupError(f"simplified plant: rate_hz must be > 0, got {rate_hz!r}")
        if limits.max_aileron_rad <= 0 or limits.max_rudder_rad <= 0:
            raise PlantSetupError(f"simplified plant: deflection limits must be > 0, got {limits!r}")
        rho = airframe.rho_kgpm3 if rho_kgpm3 is None else float(rho_kgpm3)
        if not rho > 0:
            raise PlantSetupError(f"simplified plant: air density must be > 0, got {rho_kgpm3!r}")
        self.airframe = airframe
        self.aircraft = airframe.name
        self.rate_hz = float(rate_hz)
        self.limits = limits
        self.rho_kgpm3 = rho
        self.trim_command = Command(0.0, 0.0, 0.0, 0.0)
        self._params: SimplifiedParams | None = None
        self._x: np.ndarray | None = None
        self._t = 0.0
        self._altitude = 0.0
        self._closed = False

    def _misuse(self, what: str) -> PlantStateError:
        """The :class:`PlantStateError` for ``what`` called before reset or after close."""
        when = "after close()" if self._closed else "before reset()"
        return PlantStateError(f"simplified plant ({self.aircraft}): {what} {when}")

    # -- protocol ----------------------------------------------------------------------------------------
    def reset(self, ic: InitialCondition) -> VehicleState:
        """Wings level, no rates, heading = course = ``ic.heading_rad`` at ``ic``'s position; t = 0.

        Args:
            ic: the initial condition; speed and altitude are then held constant by construction.

        Returns:
            The state at t = 0 (yaw and course wrapped to (-pi, pi]).

        Raises:
            PlantSetupError: a speed below 1 m/s or non-finite.
            PlantStateError: the plant is closed.
        """
        if self._closed:
            raise self._misuse("reset()")
        if not (math.isfinite(ic.speed_mps) and ic.speed_mps >= 1.0):
            raise PlantSetupError(f"simplified plant: speed must be >= 1 m/s, got {ic.speed_mps!r}")
        self._params = SimplifiedParams(self.airframe, float(ic.speed_mps), self.rho_kgpm3, self.limits)
        h = float(ic.heading_rad)
        self._x = np.array([ic.x_m, ic.y_m, h, 0.0, 0.0, h, 0.0], dtype=float)
        self._t = 0.0
        self._altitude = float(ic.altitude_m)
        return self._state()

    def step(self, cmd: Command, dt_s: float) -> VehicleState:
        """Hold ``cmd`` (saturated, Eq. 6) for ``dt_s`` seconds with RK4 substeps at ``rate_hz``.

        Args:
            cmd: aileron and rudder (rad; elevator and throttle are ignored), saturated to ``limits``.
            dt_s: the control period (s), a whole number of ``1 / rate_hz`` substeps.

        Returns:
            The state at ``t + dt_s``.

        Raises:
            PlantDiverged: a non-finite command or state, or |roll| beyond :data:`MAX_ROLL_RAD`.
            PlantSetupError: ``dt_s`` is not a whole number of substeps (also a ``ValueError``).
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._x is None or self._params is None:
            raise self._misuse("step()")
        n_f = dt_s * self.rate_hz
        n = int(round(n_f))
        if n < 1 or abs(n_f - n) > 1e-9 * max(1.0, n_f):
            raise PlantSetupError(f"simplified plant: dt_s={dt_s!r} is not an integer number of "
                                  f"{1.0 / self.rate_hz:g} s substeps (rate {self.rate_hz:g} Hz)")
        da, dr = _saturate(float(cmd.aileron_rad), float(cmd.rudder_rad), self.limits)
        if not (math.isfinite(da) and math.isfinite(dr)):
            raise PlantDiverged(f"non-finite command aileron={cmd.aileron_rad!r} rudder={cmd.rudder_rad!r}")
        p = self._params
        x, code, i = simplified_rk4_run(airframe_constants(p.airframe), self._x, da, dr, p.speed_mps, p.rho_kgpm3,
                                        dt_s / n, n, MAX_ROLL_RAD)
        if code == 1:
            raise PlantDiverged(f"simplified plant: non-finite state at t={self._t + i * dt_s / n:.3f} s")
        if code == 2:
            raise PlantDiverged(f"simplified plant: |roll| {math.degrees(x[3]):.1f} deg exceeds "
                                f"{math.degrees(MAX_ROLL_RAD):.0f} deg at t={self._t + i * dt_s / n:.3f} s")
        self._x = x
        self._t += dt_s
        return self._state()

    def simplified_ticks(self, dt_s: float) -> SimplifiedTicks | None:
        """This plant as the loop's compiled ticks integrate it (:mod:`uavcosim.compiled_ticks`) for a control period
        of ``dt_s``: its constants, substeps and limits, and its state and clock now (the state array itself: the
        compiled ticks copy it). None for a subclass that overrides :meth:`step`, :meth:`model_terms` or the state
        it reports: its ticks are not this arithmetic.

        Raises:
            PlantSetupError: ``dt_s`` is not a whole number of substeps (as :meth:`step`).
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._x is None or self._params is None:
            raise self._misuse("simplified_ticks()")
        if any(getattr(type(self), m) is not getattr(SimplifiedPlant, m) for m in _TICK_METHODS):
            return None
        n_f = dt_s * self.rate_hz
        n = int(round(n_f))
        if n < 1 or abs(n_f - n) > 1e-9 * max(1.0, n_f):
            raise PlantSetupError(f"simplified plant: dt_s={dt_s!r} is not an integer number of "
                                  f"{1.0 / self.rate_hz:g} s substeps (rate {self.rate_hz:g} Hz)")
        p = self._params
        return SimplifiedTicks(airframe_constants(p.airframe), float(p.speed_mps), float(p.rho_kgpm3),
                               self._altitude, n, dt_s / n, MAX_ROLL_RAD, float(self.limits.max_aileron_rad),
                               float(self.limits.max_rudder_rad), self._x, self._t)

    def commit_raw(self, x: np.ndarray, t_s: float) -> VehicleState:
        """Take the 7-state ``x`` and clock ``t_s`` that the compiled ticks flew to (no checks: they are
        :meth:`step`'s own arithmetic). Returns the state reported there.

        Raises:
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._x is None:
            raise self._misuse("commit_raw()")
        self._x = x
        self._t = t_s
        return self._state()

    def model_terms(self, state: VehicleState) -> ModelTerms:
        """Eq. 5 terms at ``state`` for the PBC of Eq. 42, evaluated at zero sideslip as Appendix A does.

        The sideslip (weathercock) moment C_n_beta beta is a passive restoring moment that turns the nose
        toward the velocity; the controller should not cancel it (cancelling it exactly makes the yaw loop
        depend on knowing C_n_beta precisely: with 30 % error the uncancelled moment exceeds the yaw stiffness k2
        (measured at the first default, omega_yaw = 2) and the nose diverges from the velocity, see
        ``docs/pbc.md``). :meth:`exact_model_terms` gives the terms the plant integrates.

        Args:
            state: the state the terms are evaluated at (roll, rates, speed).

        Returns:
            :class:`ModelTerms`.

        Raises:
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._x is None:
            raise self._misuse("model_terms()")
        return lateral_model_terms(self.airframe, state.roll_rad, state.roll_rate_rps, state.yaw_rate_rps, 0.0,
                                   state.speed_mps, self.rho_kgpm3)

    def exact_model_terms(self, state: VehicleState) -> ModelTerms:
        """Eq. 5 terms exactly as the plant integrates them (sideslip = wrap(course - yaw)).

        Args:
            state: the state the terms are evaluated at.

        Returns:
            :class:`ModelTerms`.

        Raises:
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._x is None:
            raise self._misuse("exact_model_terms()")
        beta = wrap_pi(state.course_rad - state.yaw_rad)
        return lateral_model_terms(self.airframe, state.roll_rad, state.roll_rate_rps, state.yaw_rate_rps, beta,
                                   state.speed_mps, self.rho_kgpm3)

    def close(self) -> None:
        """End the plant: every later call raises :class:`PlantStateError`; closing again does nothing."""
        self._x = None
        self._params = None
        self._closed = True

    def __enter__(self) -> SimplifiedPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals ---------------------------------------------------------------------------------------
    @property
    def raw_state(self) -> np.ndarray:
        """A copy of the 7-state (see :data:`STATE_NAMES`); yaw and course as integrated (not wrapped).

        Raises:
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._x is None:
            raise self._misuse("raw_state")
        return self._x.copy()

    def set_raw_state(self, x: np.ndarray) -> VehicleState:
        """Set the 7-state directly (tests and analyses: e.g. start in a steady turn).

        Args:
            x: the 7-state (:data:`STATE_NAMES`; SI, rad).

        Returns:
            The state it reports (yaw and course wrapped), at the current t.

        Raises:
            InputError: ``x`` is not 7 finite numbers (also a ``ValueError``).
            PlantStateError: before :meth:`reset` or after :meth:`close`.
        """
        if self._params is None:
            raise self._misuse("set_raw_state()")
        x = np.asarray(x, dtype=float)
        if x.shape != (7,) or not np.all(np.isfinite(x)):
            raise InputError(f"simplified plant: state must be 7 finite numbers, got {x!r}")
        self._x = x.copy()
        return self._state()

    def _state(self) -> VehicleState:
        if self._x is None or self._params is None:
            raise self._misuse("state")
        x = self._x
        return VehicleState(t_s=self._t, x_m=float(x[0]), y_m=float(x[1]), altitude_m=self._altitude,
                            speed_mps=self._params.speed_mps, course_rad=wrap_pi(float(x[2])),
                            roll_rad=float(x[3]), roll_rate_rps=float(x[4]), yaw_rad=wrap_pi(float(x[5])),
                            yaw_rate_rps=float(x[6]))


_TICK_METHODS = ("step", "model_terms", "_state", "commit_raw")
"""What :meth:`SimplifiedPlant.simplified_ticks` stands for: a subclass that overrides one has other ticks."""


def from_scenario(sc: Scenario, **options: object) -> SimplifiedPlant:
    """The registry's factory (:func:`uavcosim.plants.make_plant`): the simplified plant at ``sc.plant.rate_hz``
    with the scenario's deflection limits.

    Args:
        sc: the scenario.
        **options: none are taken (a FlightGear view needs the JSBSim plant).

    Returns:
        The plant, not yet reset.

    Raises:
        SetupError: an option was given.
    """
    if options:
        what = "--flightgear needs the JSBSim plant" if "flightgear" in options else \
            f"the simplified plant takes no options, got {sorted(options)}"
        raise SetupError(what)
    return SimplifiedPlant(rate_hz=sc.plant.rate_hz, limits=limits_of(sc))
