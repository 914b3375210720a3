"""uavcosim: MDP collision avoidance for fixed-wing UAVs, co-simulated on JSBSim.

The top level offers the Python API of ``docs/architecture.md``, the same path the CLI takes::

    import uavcosim
    sc = uavcosim.load_scenario(uavcosim.scenario_path("case2_tracking"))   # a shipped scenario, validated
    sc = uavcosim.replace(sc, seed=7)
    plan = uavcosim.plan(sc)                                        # PlanResult: grid path, waypoints
    result = uavcosim.simulate(sc, plant="jsbsim")                  # SimResult: summary, channels
    result.write("runs/case2")                                      # summary.json, timeseries.csv, figures
"""

from __future__ import annotations

from typing import Any

from uavcosim.resources import scenario_names, scenario_path
from uavcosim.scenario import Scenario, ScenarioError, load_scenario, replace

__version__ = "0.1.0"

__all__ = ["Scenario", "ScenarioError", "load_scenario", "replace", "plan", "simulate", "scenario_names",
           "scenario_path", "__version__"]


def plan(sc: Scenario) -> Any:
    """Plan once from the scenario's start state (``uavcosim plan``).

    Args:
        sc: the scenario.

    Returns:
        The :class:`~uavcosim.planner.api.PlanResult`.
    """
    from uavcosim.planner.api import plan_scenario

    return plan_scenario(sc)


def simulate(sc: Scenario, plant: str = "jsbsim", **kwargs: Any) -> Any:
    """Fly ``sc`` in closed loop (``uavcosim run``): :func:`uavcosim.sim.simulate`.

    Args:
        sc: the scenario.
        plant: a registered plant kind (``uavcosim.plants.plant_kinds()``).
        **kwargs: the keyword arguments of :func:`uavcosim.sim.simulate`.

    Returns:
        The :class:`~uavcosim.io.results.SimResult`.
    """
    from uavcosim.sim import simulate as _simulate

    return _simulate(sc, plant, **kwargs)
