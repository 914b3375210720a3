"""Entry points of the registries (plants, planner models): a callable, or ``"module:attribute"`` imported only
when it is first needed (so that listing the plants never imports JSBSim)."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from uavcosim.errors import SetupError

__all__ = ["load_entry_point"]


def load_entry_point(entry_point: str | Callable[..., Any], what: str) -> Callable[..., Any]:
    """The callable an entry point names.

    Args:
        entry_point: a callable, or ``"module:attribute"``.
        what: what it is, for the error (``"plant 'jsbsim'"``).

    Returns:
        The callable.

    Raises:
        SetupError: the module or attribute cannot be loaded, or it is not callable.
    """
    if callable(entry_point):
        return entry_point
    mod_name, _, attr = entry_point.partition(":")
    try:
        fn = getattr(importlib.import_module(mod_name), attr)
    except (ImportError, AttributeError) as e:
        raise SetupError(f"{what}: entry point {entry_point!r} cannot be loaded: {e}") from e
    if not callable(fn):
        raise SetupError(f"{what}: entry point {entry_point!r} is not callable")
    return fn
