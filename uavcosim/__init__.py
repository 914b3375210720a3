"""uavcosim: MDP collision avoidance for fixed-wing UAVs, co-simulated on JSBSim.

The top level offers the Python API of ``DESIGN.md`` (what the CLI itself uses)::

    import uavcosim
    sc = uavcosim.load_scenario("scenarios/case2_tracking.toml")
    sc = uavcosim.replace(sc, seed=7)
"""

from uavcosim.scenario import Scenario, ScenarioError, load_scenario, replace

__version__ = "0.1.0"

__all__ = ["Scenario", "ScenarioError", "load_scenario", "replace", "__version__"]
