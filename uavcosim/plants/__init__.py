"""Plants: physics only (no planner, no controller). See :mod:`uavcosim.plants.base`."""

from uavcosim.plants.base import (
    Command,
    InitialCondition,
    Limits,
    ModelTerms,
    Plant,
    PlantDiverged,
    PlantSetupError,
    VehicleState,
)

__all__ = [
    "Command",
    "InitialCondition",
    "Limits",
    "ModelTerms",
    "Plant",
    "PlantDiverged",
    "PlantSetupError",
    "VehicleState",
]
