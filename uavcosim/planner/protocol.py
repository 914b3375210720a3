"""What the closed loop asks of a planner, and the registry of planner models (after Gymnasium's ``register``).

A planner model turns what the loop has sensed (:class:`Sensed`) and what it knows of the world
(:class:`WorldView`) into a :class:`Plan`: the path the reference is built from, how to build it, and what
happened. The loop (:class:`uavcosim.sim.ClosedLoop`) knows nothing else about it: it does not branch on which
model it flies. The two built-in models are registered in :mod:`uavcosim.planner`:

- ``"paper"``: the paper's 8-action grid MDP (Sec. 3), :class:`uavcosim.planner.grid_replanner.GridReplanner`;
- ``"kinematic"``: the time-space MDP of motion primitives with the heading in the state,
  :class:`uavcosim.planner.lattice_replanner.LatticeReplanner`.

``scenario.planner.model`` names the model; adding one is a module with a class that satisfies
:class:`ReplanningPlanner` plus one :func:`register_planner` line. The MDP solvers of each model are a second
registry, :mod:`uavcosim.planner.solvers`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from uavcosim.entry_points import load_entry_point
from uavcosim.errors import SetupError

if TYPE_CHECKING:
    from uavcosim.io.results import PlanRecord
    from uavcosim.planner.backtrack import PlanStatus
    from uavcosim.planner.flatness import Reference, ReferenceStart
    from uavcosim.scenario import Scenario

__all__ = ["Sensed", "WorldView", "Plan", "ReplanningPlanner", "ReferenceBuilder", "register_planner",
           "unregister_planner", "planner_models", "make_planner"]


@dataclass(frozen=True, eq=False)
class Sensed:
    """What the loop measured at one tick (noisy where the sensors are, Sec. 5.1).

    Attributes:
        t_s: time (s).
        xy_m: (2,) measured position (m), x north, y east.
        yaw_rad: measured heading (rad), wrapped to (-pi, pi].
        roll_rad: measured roll (rad), positive right wing down.
        yaw_rate_rps: heading rate (rad/s).
        roll_rate_rps: roll rate (rad/s).
        velocity_mps: (2,) horizontal velocity (m/s).
    """

    t_s: float
    xy_m: np.ndarray
    yaw_rad: float
    roll_rad: float
    yaw_rate_rps: float
    roll_rate_rps: float
    velocity_mps: np.ndarray


@dataclass(frozen=True, eq=False)
class WorldView:
    """What the loop knows of the moving world at one tick.

    Attributes:
        t_s: time (s).
        intruder_pos_m: (K, 2) intruder positions (m).
        intruder_vel_mps: (K, 2) intruder velocities (m/s).
        intruder_turn_rps: (K,) turn rates estimated from the observed tracks (rad/s), or None when the loop does
            not estimate them (``planner.turning_intruders`` off, or no intruder).
        target_xy_m: (2,) target position (m).
        target_vel_mps: (2,) target velocity (m/s).
    """

    t_s: float
    intruder_pos_m: np.ndarray
    intruder_vel_mps: np.ndarray
    intruder_turn_rps: np.ndarray | None
    target_xy_m: np.ndarray
    target_vel_mps: np.ndarray


@dataclass(frozen=True, eq=False)
class Plan:
    """One plan, as the loop flies it (the typed plan record of ``SimResult.plans``).

    Attributes:
        t_s: when it was planned (s).
        waypoints_m: (N >= 2, 2) the path the reference follows (m), from the vehicle on.
        status: the planner's :class:`~uavcosim.planner.backtrack.PlanStatus`.
        failed: the planner found no path it would fly (counted in ``summary.planner_failures``).
        hold: no new path at all: the loop keeps the reference it flies, and flies ``waypoints_m`` (a heading hold)
            only when it has none yet.
        fallback: the path is a fallback flown because no free path was found (counted in
            ``summary.fallback_s``). The kinematic model sets it (least-risk path, or the reference held); the
            paper model flies its deepest partial path, a heading hold or the way back onto the grid without
            setting it, as it always has.
        curvature_feedforward: build the reference with the path's curvature feed-forward (a flyable, timed path)
            rather than the look-ahead law (``build_reference``).
        times_s: (N,) the plan's own clock at each point of ``waypoints_m`` (s), or None when the path is untimed
            (or is a recovery path).
        timed_points_m: (M, 2) the timed curve the plan's clock refers to (m), or None (recorded for the
            plan-timing figures and tests).
        timed_times_s: (M,) its times (s), or None.
        searched: the path is the kinematic model's last-resort path search (no lattice plan was found from the
            vehicle's state; counted in ``summary.search_s``).
        max_roll_rad: the reference's roll bound for this path (rad); None: ``controller.reference_max_roll_deg``.
            The last-resort search sets a larger one when no path exists at the reference limit.
        roll_settling_s: the settling time (s) of the reference's roll shaping for this path (Eq. 31); None: the
            reference's default. The last-resort search's escape sets a shorter one (a faster roll-in).
        result: the planner's own result (a :class:`~uavcosim.planner.api.PlanResult` for the MDP models).
    """

    t_s: float
    waypoints_m: np.ndarray
    status: PlanStatus
    failed: bool = False
    hold: bool = False
    fallback: bool = False
    curvature_feedforward: bool = False
    times_s: np.ndarray | None = None
    timed_points_m: np.ndarray | None = None
    timed_times_s: np.ndarray | None = None
    searched: bool = False
    max_roll_rad: float | None = None
    roll_settling_s: float | None = None
    result: Any = field(default=None, repr=False)

    def record(self) -> PlanRecord:
        """The entry of ``SimResult.plans`` for this plan (without the planner's own, large, result).

        Returns:
            The :class:`~uavcosim.io.results.PlanRecord`.
        """
        from uavcosim.io.results import PlanRecord

        return PlanRecord(self.t_s, self.waypoints_m, self.status, self.timed_points_m, self.timed_times_s)


ReferenceBuilder = Callable[..., "Reference"]
"""``build(waypoints_m, t_s, start, *, curvature_feedforward, max_roll_rad=None, roll_settling_s=None) -> Reference``:
how the loop turns a path into a reference (:func:`uavcosim.sim.default_reference_builder`)."""


@runtime_checkable
class ReplanningPlanner(Protocol):
    """A planner model the closed loop can fly.

    ``plan`` is called at every replan; it may keep state between calls (the plan in flight, a solution to reuse).
    ``review`` is called on the reference the loop built from the plan, and may return another plan and reference
    (the paper model's plan-check-repair); a model with nothing to review returns its arguments.

    Optional: a model whose plans use ``WorldView.intruder_turn_rps`` sets ``predicts_turns = True``, and the loop
    then also replans when it first detects an intruder's turn (the kinematic model); without it the loop replans on
    the 1 Hz schedule and on new conflicts only (the paper model, whose grid predicts straight lines).
    """

    def plan(self, sensed: Sensed, world: WorldView) -> Plan:
        """The plan to fly from ``sensed`` in ``world``."""
        ...

    def review(self, plan: Plan, reference: Reference, start: ReferenceStart, world: WorldView,
               build: ReferenceBuilder) -> tuple[Plan, Reference]:
        """The plan and reference to fly, given the reference built from ``plan``."""
        ...


PlannerFactory = Callable[..., ReplanningPlanner]


@dataclass(frozen=True)
class _Entry:
    name: str
    entry_point: str | PlannerFactory
    description: str

    def factory(self) -> PlannerFactory:
        return load_entry_point(self.entry_point, f"planner model {self.name!r}")


_REGISTRY: dict[str, _Entry] = {}


def register_planner(name: str, entry_point: str | PlannerFactory, *, description: str = "",
                     replace: bool = False) -> None:
    """Register a planner model under ``name``.

    Args:
        name: the model's name (``planner.model`` in a scenario, or the ``planner=`` argument of
            :func:`uavcosim.sim.simulate`).
        entry_point: ``factory(scenario) -> ReplanningPlanner``, or ``"module:attribute"`` naming it.
        description: one line for people.
        replace: allow replacing an existing model of the same name.

    Raises:
        SetupError: the name is empty or taken and ``replace`` is False.
    """
    if not name:
        raise SetupError("planner model name must not be empty")
    if name in _REGISTRY and not replace:
        raise SetupError(f"planner model {name!r} is already registered")
    _REGISTRY[name] = _Entry(name, entry_point, description)


def unregister_planner(name: str) -> None:
    """Remove a registered model (a test's toy planner); unknown names are ignored.

    Args:
        name: the model's name.
    """
    _REGISTRY.pop(name, None)


def planner_models() -> tuple[str, ...]:
    """The registered planner model names.

    Returns:
        The names, in registration order.
    """
    return tuple(_REGISTRY)


def make_planner(name: str, sc: Scenario) -> ReplanningPlanner:
    """Build the planner model ``name`` for ``sc``.

    Args:
        name: a registered model (:func:`planner_models`).
        sc: the scenario.

    Returns:
        The planner, ready to plan.

    Raises:
        SetupError: no model of that name is registered.
    """
    try:
        entry = _REGISTRY[str(getattr(name, "value", name))]
    except KeyError:
        raise SetupError(f"unknown planner model {name!r}; known: {', '.join(_REGISTRY)}") from None
    return entry.factory()(sc)
