"""One exception hierarchy for the whole package (after python-control's ``exception.py``).

Every error uavcosim raises on purpose derives from :class:`UavcosimError`, in one of three branches:

- :class:`InputError` (also a ``ValueError``): the input is wrong: a scenario file, a command-line option, an
  aircraft name, a condition the aircraft cannot be trimmed at, a planner called with a non-finite state. The CLI
  prints its one-line message and exits 2; nothing is flown.
- :class:`RunFailure` (also a ``RuntimeError``): something failed while a run was flying: the plant left its
  envelope (:class:`PlantDiverged`, outcome ``diverged``), or the controller, the reference or the noise could not
  go on (outcome ``failed``). The closed loop catches it, ends the run and writes complete outputs with the reason.
- :class:`PlantStateError` (also a ``RuntimeError``): a plant was used out of order: ``step`` before ``reset``,
  or after ``close``. Every plant raises this same type for the same misuse (:func:`uavcosim.plants.check_plant`
  checks it).

Each class is defined here once; the modules that raise them import them from here (and re-export the names
they always had, so ``from uavcosim.scenario import ScenarioError`` keeps working).
"""

from __future__ import annotations

__all__ = [
    "UavcosimError",
    "InputError",
    "ScenarioError",
    "SetupError",
    "PlantSetupError",
    "UsageError",
    "PlannerInputError",
    "CampaignError",
    "RunFailure",
    "PlantDiverged",
    "ControllerError",
    "FlatnessError",
    "NoiseError",
    "PlantStateError",
    "EncounterError",
]


class UavcosimError(Exception):
    """Base of every error uavcosim raises on purpose."""


class InputError(UavcosimError, ValueError):
    """Bad input, found before anything is flown: the CLI prints one line and exits 2."""


class ScenarioError(InputError):
    """A scenario file or a :func:`uavcosim.replace` override is invalid; the message names the field."""


class SetupError(InputError):
    """A run cannot be set up from valid-looking input (an unknown plant kind, a component that refuses the
    scenario)."""


class PlantSetupError(SetupError):
    """A plant cannot be built or trimmed for the requested aircraft and condition (an unknown aircraft, an
    untrimmable altitude or speed, a refused FlightGear output)."""


class UsageError(InputError):
    """A command-line usage error (a bad option value or combination)."""


class PlannerInputError(InputError):
    """The planner was called with an invalid state (a non-finite position)."""


class EncounterError(InputError):
    """Encounter parameters that admit no encounter (a miss distance above the safety distance, no admissible
    draw)."""


class CampaignError(InputError):
    """A campaign file is invalid, or an output directory holds another campaign's results; the message names the
    field."""


class RunFailure(UavcosimError, RuntimeError):
    """A failure while flying: the run ends there with complete outputs; ``outcome`` names how it is reported."""

    outcome = "failed"

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


class PlantDiverged(RunFailure):
    """Raised by ``Plant.step`` when the physics leaves its valid envelope (NaN state, ground contact, stall,
    overspeed, ...); ``reason`` is a short human-readable text. The run's outcome is ``diverged``."""

    outcome = "diverged"


class ControllerError(RunFailure, ValueError):
    """The PBC (Eq. 42) cannot produce a command: non-finite input, a singular input matrix, a non positive
    definite inertia, or invalid gains."""


class FlatnessError(RunFailure, ValueError):
    """A reference cannot be built from the given path or parameters (Sec. 3.4)."""


class NoiseError(RunFailure, ValueError):
    """The sensor noise was given invalid settings or asked for a time before its last sample."""


class PlantStateError(UavcosimError, RuntimeError):
    """A plant was used out of order: ``step``/``model_terms`` before ``reset``, or any call after ``close``."""
