"""The registry of plant kinds (after Gymnasium's ``register``/``make``).

A plant kind is a name and an entry point: a callable ``factory(scenario, **options) -> Plant`` that builds the
plant (not yet reset) for a scenario, given as the callable itself or as a ``"module:attribute"`` string that is
imported only when the kind is made (so that listing the kinds never imports JSBSim). The CLI's ``--plant``
choices, ``compare`` and the tools read :func:`plant_kinds`; adding a plant is one module plus one
:func:`register_plant` line (the built-in ones are in :mod:`uavcosim.plants`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from uavcosim.entry_points import load_entry_point
from uavcosim.errors import SetupError

if TYPE_CHECKING:
    from uavcosim.plants.base import Plant
    from uavcosim.scenario import Scenario

__all__ = ["PlantSpec", "register_plant", "unregister_plant", "plant_kinds", "plant_spec", "make_plant", "limits_of"]

PlantFactory = Callable[..., "Plant"]


@dataclass(frozen=True)
class PlantSpec:
    """One registered plant kind: its ``name``, its ``entry_point`` (a factory or ``"module:attribute"``), a
    one-line ``description`` for ``--help``, ``cross_check`` (True for a plant that ``uavcosim compare`` flies by
    default), the ``options`` its factory takes (``"flightgear"``, ``"aircraft_dirs"``, ...), and ``standalone``
    (False for a plant that needs something outside the process, such as an autopilot's link: campaigns and the
    contract's test make only standalone kinds)."""

    name: str
    entry_point: str | PlantFactory
    description: str = ""
    cross_check: bool = True
    options: tuple[str, ...] = ()
    standalone: bool = True

    def options_for(self, given: dict[str, Any]) -> dict[str, Any]:
        """The options in ``given`` (None values dropped) that this kind takes.

        Args:
            given: option name -> value.

        Returns:
            The subset this kind's factory takes.
        """
        return {k: v for k, v in given.items() if v is not None and k in self.options}

    def refuse_others(self, given: dict[str, Any]) -> None:
        """Refuse the options in ``given`` (None values ignored) that this kind does not take.

        Args:
            given: option name -> value.

        Raises:
            SetupError: an option this kind does not take (the message names the kinds that do).
        """
        for k, v in given.items():
            if v is not None and k not in self.options:
                takers = [n for n, s in _REGISTRY.items() if k in s.options]
                raise SetupError(f"the {self.name} plant does not take {k!r}"
                                 + (f" (only {', '.join(takers)} does)" if takers else ""))

    def factory(self) -> PlantFactory:
        """The factory callable (imports the entry point's module the first time).

        Returns:
            ``factory(scenario, **options) -> Plant``.

        Raises:
            SetupError: the entry point cannot be imported or is not callable.
        """
        return load_entry_point(self.entry_point, f"plant {self.name!r}")


_REGISTRY: dict[str, PlantSpec] = {}


def register_plant(name: str, entry_point: str | PlantFactory, *, description: str = "", cross_check: bool = True,
                   options: tuple[str, ...] = (), standalone: bool = True, replace: bool = False) -> PlantSpec:
    """Register a plant kind under ``name``.

    Args:
        name: the kind's name (``--plant NAME``): lower case letters, digits, ``-`` and ``_``.
        entry_point: ``factory(scenario, **options) -> Plant`` or ``"module:attribute"`` naming it. The factory
            builds the plant for the scenario without resetting it; options it does not support (a FlightGear
            address for a plant without a view) raise :class:`~uavcosim.errors.SetupError`.
        description: one line for ``--help``.
        cross_check: whether ``uavcosim compare`` flies this kind by default.
        options: the keyword options the factory takes (the CLI refuses the others for this kind).
        standalone: whether the factory builds the plant from the scenario alone (False: it needs a link).
        replace: allow replacing an existing kind of the same name.

    Returns:
        The registered :class:`PlantSpec`.

    Raises:
        SetupError: a bad name, or the name is taken and ``replace`` is False.
    """
    if not name or not name.isascii() or not all(c.isalnum() or c in "-_" for c in name) or name != name.lower():
        raise SetupError(f"plant name {name!r}: use lower case letters, digits, '-' and '_'")
    if name in _REGISTRY and not replace:
        raise SetupError(f"plant {name!r} is already registered")
    spec = PlantSpec(name, entry_point, description, cross_check, tuple(options), standalone)
    _REGISTRY[name] = spec
    return spec


def unregister_plant(name: str) -> None:
    """Remove a registered kind (a test's toy plant); unknown names are ignored.

    Args:
        name: the kind's name.
    """
    _REGISTRY.pop(name, None)


def plant_kinds(*, standalone: bool | None = None) -> tuple[str, ...]:
    """The registered plant kinds.

    Args:
        standalone: True: only the kinds that fly on their own (not ``mavlink``, which needs a link); False: only
            those that do not; None: all.

    Returns:
        The names, in registration order.
    """
    return tuple(k for k, spec in _REGISTRY.items() if standalone is None or spec.standalone == standalone)


def plant_spec(name: str) -> PlantSpec:
    """The :class:`PlantSpec` of ``name``.

    Args:
        name: a plant kind.

    Returns:
        Its spec.

    Raises:
        SetupError: no kind of that name is registered (the message lists the known ones).
    """
    try:
        return _REGISTRY[str(getattr(name, "value", name))]
    except KeyError:
        raise SetupError(f"unknown plant {name!r}; known: {', '.join(_REGISTRY)}") from None


def make_plant(name: str, sc: Scenario, **options: Any) -> Plant:
    """Build (not yet reset) the plant of kind ``name`` for ``sc``; use it as a context manager.

    Args:
        name: a registered kind (:func:`plant_kinds`).
        sc: the scenario (aircraft, rates, limits, origin).
        **options: passed to the kind's factory (``flightgear="HOST:PORT"`` for JSBSim); ``None`` values are
            dropped, so that callers can pass an option only some kinds take.

    Returns:
        The plant, not yet reset.

    Raises:
        SetupError: an unknown kind, an option the kind does not take, or a plant that cannot be built
            (:class:`~uavcosim.errors.PlantSetupError`).
    """
    return plant_spec(name).factory()(sc, **{k: v for k, v in options.items() if v is not None})


def limits_of(sc: Scenario):
    """Deflection limits of Eq. 6 from the scenario (rad): ``controller.max_aileron_deg`` and
    ``controller.max_rudder_deg``.

    Args:
        sc: the scenario.

    Returns:
        :class:`~uavcosim.plants.base.Limits`.
    """
    import math

    from uavcosim.plants.base import Limits

    return Limits(math.radians(sc.controller.max_aileron_deg), math.radians(sc.controller.max_rudder_deg))
