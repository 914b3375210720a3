"""Plants: physics only (no planner, no controller). See :mod:`uavcosim.plants.base` for the contract and
:mod:`uavcosim.plants.registry` for the registry; :func:`check_plant` checks a plant against the contract.

The registry lines of the built-in plants are below: a new plant is one module plus one line here (or one
:func:`register_plant` call from outside the package).
"""

from uavcosim.plants.base import (
    AttitudeCommand,
    AttitudePlant,
    Command,
    CommandLevel,
    InitialCondition,
    Limits,
    ModelTerms,
    Plant,
    PlantDiverged,
    PlantSetupError,
    PlantStateError,
    SurfacePlant,
    VehicleState,
)
from uavcosim.plants.check import CHECK_RULES, check_plant
from uavcosim.plants.registry import (
    PlantSpec,
    limits_of,
    make_plant,
    plant_kinds,
    plant_spec,
    register_plant,
    unregister_plant,
)

register_plant("jsbsim", "uavcosim.plants.jsbsim:from_scenario", options=("flightgear", "aircraft_dirs"),
               description="a JSBSim fixed-wing model (the scenario's uav.aircraft), in process")
register_plant("simplified", "uavcosim.plants.simplified:from_scenario",
               description="the paper's simplified lateral model (Eq. 1-6), the cross-check plant")
register_plant("mavlink", "uavcosim.plants.mavlink:from_scenario", options=("mavlink_link", "speed"),
               cross_check=False, standalone=False,
               description="an autopilot (ArduPilot or PX4 SITL, or hardware) over --mavlink URL: its telemetry is the "
                           "state")

__all__ = [
    "CHECK_RULES",
    "check_plant",
    "AttitudeCommand",
    "AttitudePlant",
    "Command",
    "CommandLevel",
    "InitialCondition",
    "Limits",
    "ModelTerms",
    "Plant",
    "PlantDiverged",
    "PlantSetupError",
    "PlantSpec",
    "PlantStateError",
    "SurfacePlant",
    "VehicleState",
    "limits_of",
    "make_plant",
    "plant_kinds",
    "plant_spec",
    "register_plant",
    "unregister_plant",
]
