"""The planner stack (Sec. 3 of the paper): conflict prediction, the time-space MDP, its solvers, path extraction,
the flatness reference, and the planner models the closed loop flies.

The registry lines of the built-in planner models are below: a new model is one module plus one line here (or
one :func:`register_planner` call from outside the package). See :mod:`uavcosim.planner.protocol`.
"""

from uavcosim.planner.protocol import (
    Plan,
    ReplanningPlanner,
    Sensed,
    WorldView,
    make_planner,
    planner_models,
    register_planner,
    unregister_planner,
)

register_planner("paper", "uavcosim.planner.grid_replanner:make",
                 description="the paper's 8-action grid MDP (Sec. 3) with start-cell hysteresis and plan-check-repair")
register_planner("kinematic", "uavcosim.planner.lattice_replanner:make",
                 description="the time-space MDP of motion primitives, heading in the state, flown on its clock")

__all__ = ["Plan", "ReplanningPlanner", "Sensed", "WorldView", "make_planner", "planner_models", "register_planner",
           "unregister_planner"]
