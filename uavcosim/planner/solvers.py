"""The registry of MDP solvers: each planner model's state layout and the solvers that solve it exactly.

``solve(layout, name, model, buffers)`` replaces an if/elif chain: a layout is how the MDP's states are laid out
(``"grid"``, the paper's cells x time; ``"grid-heading"``, with the heading in the state (ours: Remark 4's
condition 1 by construction);
``"lattice"``, the kinematic model's cells x headings x time), and each registers the solvers it has under the
``planner.solver`` names. Adding a solver is one function plus one :func:`register_solver` line.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from uavcosim.errors import SetupError
from uavcosim.planner.kinematic import solve_kinematic, solve_kinematic_pi
from uavcosim.planner.mdp import solve_fast, solve_fast_heading, solve_policy_iteration

__all__ = ["register_solver", "solver_for", "solvers_of"]

SolverFn = Callable[[Any, Any], Any]
_REGISTRY: dict[tuple[str, str], SolverFn] = {}


def register_solver(layout: str, name: str, fn: SolverFn, *, replace: bool = False) -> None:
    """Register ``fn(model, buffers) -> solution`` as solver ``name`` of the MDP ``layout``.

    Args:
        layout: the state layout the solver takes (``"grid"``, ``"grid-heading"``, ``"lattice"``).
        name: the ``planner.solver`` value it answers to.
        fn: the solver; ``buffers`` are the planner's preallocated arrays (or None).
        replace: allow replacing a registered solver.

    Raises:
        SetupError: the (layout, name) pair is taken and ``replace`` is False.
    """
    if (layout, name) in _REGISTRY and not replace:
        raise SetupError(f"solver {name!r} of layout {layout!r} is already registered")
    _REGISTRY[(layout, name)] = fn


def solvers_of(layout: str) -> tuple[str, ...]:
    """The solver names registered for ``layout``.

    Args:
        layout: a state layout.

    Returns:
        The names.
    """
    return tuple(n for lay, n in _REGISTRY if lay == layout)


def solver_for(layout: str, name: str) -> tuple[str, SolverFn]:
    """(the name of the solver used, the solver) for ``planner.solver = name`` on ``layout``.

    A layout without that solver uses its ``"fast"`` one (the heading-in-state grid has no policy-iteration
    variant); the name returned says which ran (``PlanResult.settings["solver_used"]``).

    Args:
        layout: the MDP's state layout.
        name: the ``planner.solver`` value.

    Returns:
        (name used, solver).

    Raises:
        SetupError: the layout has neither.
    """
    fn = _REGISTRY.get((layout, name))
    if fn is not None:
        return name, fn
    fn = _REGISTRY.get((layout, "fast"))
    if fn is None:
        raise SetupError(f"no solver {name!r} (nor 'fast') for the MDP layout {layout!r}")
    return "fast", fn


register_solver("grid", "fast", lambda model, buffers: solve_fast(model, out=buffers))
register_solver("grid", "policy-iteration", lambda model, buffers: solve_policy_iteration(model))
register_solver("grid-heading", "fast", lambda model, buffers: solve_fast_heading(model))
register_solver("lattice", "fast", lambda model, buffers: solve_kinematic(model))
register_solver("lattice", "policy-iteration", lambda model, buffers: solve_kinematic_pi(model))
