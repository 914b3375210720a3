"""The flatness references (Sec. 3.4) by name: ``controller.reference`` picks the builder that turns a plan's
waypoints into the controller's roll and yaw references.

A builder is ``build(waypoints_m, t0_s, start, speed_mps, max_roll_rad, *, horizon_s=None,
curvature_feedforward=False, roll_settling_time_s=...) -> Reference`` (:class:`uavcosim.planner.flatness.Reference`;
``roll_settling_time_s`` is passed only for a path that asks for a faster roll-in than the builder's default).
Adding one is one module and one :func:`register_reference` line; the loop does not branch on which one it flies.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from uavcosim.entry_points import load_entry_point
from uavcosim.errors import SetupError

__all__ = ["register_reference", "reference_kinds", "reference_builder"]

_REGISTRY: dict[str, str | Callable[..., Any]] = {}


def register_reference(name: str, builder: str | Callable[..., Any], *, replace: bool = False) -> None:
    """Register a reference builder as ``controller.reference = name``.

    Args:
        name: the name it answers to.
        builder: the builder, or ``"module:attribute"`` imported when first used.
        replace: allow replacing a registered builder.

    Raises:
        SetupError: ``name`` is taken and ``replace`` is False.
    """
    if name in _REGISTRY and not replace:
        raise SetupError(f"reference {name!r} is already registered")
    _REGISTRY[name] = builder


def reference_kinds() -> tuple[str, ...]:
    """The registered reference names.

    Returns:
        The names, in registration order.
    """
    return tuple(_REGISTRY)


def reference_builder(name: str) -> Callable[..., Any]:
    """The builder registered as ``name``.

    Args:
        name: a registered reference name.

    Returns:
        The builder.

    Raises:
        SetupError: no builder is registered as ``name``, or its entry point cannot be loaded.
    """
    try:
        entry = _REGISTRY[name]
    except KeyError:
        raise SetupError(f"unknown reference {name!r}; registered: {', '.join(_REGISTRY)}") from None
    return load_entry_point(entry, f"reference {name!r}")


register_reference("guidance", "uavcosim.planner.flatness:build_reference")
register_reference("paper", "uavcosim.planner.paper_reference:build_paper_reference")
