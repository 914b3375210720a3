"""The one contract every plant implements (JSBSim and the simplified lateral model).

Modelled on Gymnasium's ``Env.reset/step``: the closed loop in :mod:`uavcosim.sim` talks to a plant
only through :class:`Plant`, and nothing upstream branches on which plant it is. Units are SI and
radians; frames as ``docs/architecture.md``: x north, y east (m), altitude up (m), heading from +x toward +y,
roll positive right wing down.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from uavcosim.airframe import Airframe
from uavcosim.errors import PlantDiverged, PlantSetupError, PlantStateError

__all__ = ["InitialCondition", "VehicleState", "Command", "AttitudeCommand", "Limits", "ModelTerms", "CommandLevel",
           "Plant", "SurfacePlant", "AttitudePlant", "PlantDiverged", "PlantSetupError", "PlantStateError"]


@dataclass(frozen=True, slots=True)
class InitialCondition:
    """Where and how the vehicle starts: local position (m), heading (rad), speed (m/s), altitude (m)."""

    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    altitude_m: float

    @classmethod
    def of_scenario(cls, sc: Any) -> InitialCondition:
        """The scenario's start (``sc.uav``: position, heading, speed, altitude).

        Args:
            sc: a :class:`~uavcosim.scenario.Scenario`.

        Returns:
            Its initial condition.
        """
        u = sc.uav
        return cls(u.position_m[0], u.position_m[1], u.heading_rad, u.speed_mps, u.altitude_m)


class VehicleState(NamedTuple):
    """True vehicle state as the plant reports it after a step (SI, radians).

    Fields (frames as the module docstring: x north, y east, altitude up; angles from +x toward +y):

    - ``t_s``: time since :meth:`Plant.reset` (s); 0 at reset, advanced by each step's ``dt_s``.
    - ``x_m``, ``y_m``: local position north and east of the scenario's origin (m).
    - ``altitude_m``: altitude above mean sea level (m).
    - ``speed_mps``: true airspeed (m/s; no wind is modelled, so also the ground speed).
    - ``course_rad``: direction of the horizontal velocity (rad), **wrapped to (-pi, pi]**.
    - ``roll_rad``: bank phi (rad), positive right wing down; ``roll_rate_rps``: d(phi)/dt (rad/s).
    - ``yaw_rad``: heading psi (rad), **wrapped to (-pi, pi]** on every plant (as
      :func:`uavcosim.angles.wrap_pi`): it jumps by 2 pi when the vehicle turns through south, so take
      differences of yaws with ``wrap_pi`` (the controller does) and ``numpy.unwrap`` a logged trace before
      plotting it; ``yaw_rate_rps``: d(psi)/dt (rad/s), continuous.
    - ``pitch_rad``: pitch theta (rad), positive nose up; ``pitch_rate_rps``: d(theta)/dt (rad/s); both 0 on a
      plant that holds altitude by construction.
    - ``climb_rate_mps``: d(altitude)/dt (m/s), 0 on such a plant.

    A NamedTuple rather than a dataclass: one is made per control tick, and its construction is a
    measurable part of the loop's cost.
    """

    t_s: float                # s since reset
    x_m: float                # m north
    y_m: float                # m east
    altitude_m: float         # m up
    speed_mps: float          # m/s true airspeed (no wind modelled)
    course_rad: float         # rad, direction of the horizontal velocity, wrapped to (-pi, pi]
    roll_rad: float           # rad, phi, positive right wing down
    roll_rate_rps: float      # rad/s, d(phi)/dt
    yaw_rad: float            # rad, heading psi, wrapped to (-pi, pi]
    yaw_rate_rps: float       # rad/s, d(psi)/dt
    pitch_rad: float = 0.0    # rad, theta, positive nose up
    pitch_rate_rps: float = 0.0   # rad/s, d(theta)/dt
    climb_rate_mps: float = 0.0   # m/s, d(altitude)/dt

    @property
    def velocity_mps(self) -> np.ndarray:
        """Horizontal velocity [vx, vy] in m/s."""
        return np.array([self.speed_mps * np.cos(self.course_rad), self.speed_mps * np.sin(self.course_rad)])


@dataclass(frozen=True, slots=True)
class Command:
    """Actuator commands for one control period.

    ``aileron_rad`` positive rolls right wing down; ``rudder_rad`` in the sign of
    :mod:`uavcosim.airframe` (positive: nose left); ``elevator_rad`` positive trailing edge down (nose down,
    the book's sign) and ``throttle`` (0..1) come from the longitudinal
    holds and are ignored by plants that hold altitude and speed by construction (the simplified one).
    """

    aileron_rad: float
    rudder_rad: float
    elevator_rad: float = 0.0
    throttle: float = 0.0


@dataclass(frozen=True, slots=True)
class Limits:
    """Deflection limits (rad), Eq. 6 of the paper by default."""

    max_aileron_rad: float
    max_rudder_rad: float


class ModelTerms:
    """The lateral model terms of Eq. 5 at the current state, as the PBC (Eq. 42) needs them.

    ``inertia`` I (2x2, kg m^2), ``dissipation`` dF/dUpsilon_dot (2,, N m) and ``input_matrix`` M (2x2,
    N m per rad) in  I * Upsilon_ddot + dF/dUpsilon_dot = M u,  Upsilon = [phi, psi], u = [da, dr].

    Immutable. Stored as ten floats (:attr:`scalars`, row-major I, dF, M) because the terms are made and used
    once per control tick, where building three small numpy arrays costs more than the arithmetic; the array
    views are made on access.
    """

    __slots__ = ("_s",)

    def __init__(self, inertia: np.ndarray, dissipation: np.ndarray, input_matrix: np.ndarray):
        i = np.asarray(inertia, dtype=float)
        d = np.asarray(dissipation, dtype=float)
        m = np.asarray(input_matrix, dtype=float)
        if i.shape != (2, 2) or d.shape != (2,) or m.shape != (2, 2):
            raise ValueError(f"ModelTerms: shapes must be (2, 2), (2,), (2, 2); got {i.shape}, {d.shape}, {m.shape}")
        object.__setattr__(self, "_s", tuple(i.ravel().tolist() + d.tolist() + m.ravel().tolist()))

    @classmethod
    def from_scalars(cls, i00: float, i01: float, i10: float, i11: float, d0: float, d1: float, m00: float,
                     m01: float, m10: float, m11: float) -> ModelTerms:
        """Build from floats without any array (the per-tick path)."""
        obj = object.__new__(cls)
        object.__setattr__(obj, "_s", (i00, i01, i10, i11, d0, d1, m00, m01, m10, m11))
        return obj

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("ModelTerms is immutable")

    @property
    def scalars(self) -> tuple[float, ...]:
        """(I00, I01, I10, I11, dF0, dF1, M00, M01, M10, M11)."""
        return self._s

    @property
    def inertia(self) -> np.ndarray:
        return np.array(self._s[0:4]).reshape(2, 2)

    @property
    def dissipation(self) -> np.ndarray:
        return np.array(self._s[4:6])

    @property
    def input_matrix(self) -> np.ndarray:
        return np.array(self._s[6:10]).reshape(2, 2)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ModelTerms) and self._s == other._s

    def __hash__(self) -> int:
        return hash(self._s)

    def __repr__(self) -> str:
        return (f"ModelTerms(inertia={self.inertia.tolist()}, dissipation={self.dissipation.tolist()}, "
                f"input_matrix={self.input_matrix.tolist()})")


class CommandLevel(enum.StrEnum):
    """What a plant takes each control period.

    ``SURFACE``: a :class:`Command` of surface deflections (aileron and rudder from the PBC of Eq. 42, elevator and
    throttle from the longitudinal holds); such a plant also gives the Eq. 5 model terms the PBC needs.
    ``ATTITUDE``: an :class:`AttitudeCommand` of roll and yaw references; the plant closes its own loop (an
    autopilot), so the loop runs no PBC and no holds for it.
    """

    SURFACE = "surface"
    ATTITUDE = "attitude"


@dataclass(frozen=True, slots=True)
class AttitudeCommand:
    """The references an attitude plant (an autopilot) tracks for one control period.

    ``roll_rad`` positive right wing down; ``yaw_rad`` heading from +x toward +y, wrapped to (-pi, pi] as
    :attr:`VehicleState.yaw_rad`;
    ``roll_rate_rps`` and ``yaw_rate_rps`` their feed-forward rates; ``altitude_m`` and ``speed_mps`` the
    scenario's hold values.
    """

    roll_rad: float
    yaw_rad: float
    roll_rate_rps: float
    yaw_rate_rps: float
    altitude_m: float
    speed_mps: float


@runtime_checkable
class Plant(Protocol):
    """What every plant gives, whatever it takes: a vehicle the closed loop can fly.

    Use as a context manager (``with make_plant(...) as p:``) so that resources (JSBSim's static state, a link)
    are released on every path. ``step`` before ``reset`` and any call after ``close`` raise
    :class:`~uavcosim.errors.PlantStateError`; ``close`` is idempotent; the states reported are
    :class:`VehicleState` with yaw and course wrapped to (-pi, pi]. :func:`uavcosim.plants.check.check_plant`
    checks the whole contract.
    """

    name: str                     # the registry name ("jsbsim", "simplified", ...)
    aircraft: str                 # model name
    command_level: CommandLevel   # what step() takes

    def reset(self, ic: InitialCondition) -> VehicleState:
        """Place (and trim) the vehicle at ``ic``; returns the state at t = 0."""
        ...

    def step(self, cmd: Command | AttitudeCommand, dt_s: float) -> VehicleState:
        """Hold ``cmd`` for ``dt_s`` seconds (one control period); raises :class:`PlantDiverged`."""
        ...

    def close(self) -> None: ...

    def __enter__(self) -> Plant: ...

    def __exit__(self, *exc: object) -> None: ...


@runtime_checkable
class SurfacePlant(Plant, Protocol):
    """A plant driven by surface deflections (``command_level = CommandLevel.SURFACE``).

    It enforces its deflection ``limits`` (Eq. 6), gives the trimmed elevator and throttle (feed-forward of the
    longitudinal holds) and the lateral model terms of Eq. 5 for the PBC.
    """

    airframe: Airframe | None  # the aircraft's data (mass, inertia, derivatives) when known
    limits: Limits             # deflection limits the plant enforces
    trim_command: Command      # trimmed elevator/throttle (feed-forward of the longitudinal holds)

    def step(self, cmd: Command, dt_s: float) -> VehicleState:
        """Hold ``cmd`` for ``dt_s`` seconds (one control period); raises :class:`PlantDiverged`."""
        ...

    def model_terms(self, state: VehicleState) -> ModelTerms:
        """I, dF/dUpsilon_dot and M of Eq. 5 at ``state`` (for the PBC of Eq. 42)."""
        ...


@runtime_checkable
class AttitudePlant(Plant, Protocol):
    """A plant that takes roll and yaw references and closes its own loop (``command_level =
    CommandLevel.ATTITUDE``): an autopilot, in SITL or in the air."""

    def step(self, cmd: AttitudeCommand, dt_s: float) -> VehicleState:
        """Track ``cmd`` for ``dt_s`` seconds (one control period); raises :class:`PlantDiverged`."""
        ...
