"""Files shipped inside the package: the scenarios and the JSBSim aircraft models.

Both live in the package (``uavcosim/scenarios/*.toml``, ``uavcosim/aircraft/<name>/<name>.xml``) and are found
with :mod:`importlib.resources`, so an installed wheel works from any directory, with no repository checkout.

- :func:`scenario_names`, :func:`scenario_path`: the shipped scenarios by name (``"case1_static"``);
- :func:`aircraft_dirs`: where the JSBSim plant looks for an aircraft model, in order: the directories given
  (``--aircraft-dir``), then ``UAVCOSIM_AIRCRAFT_PATH`` (:data:`os.pathsep`-separated), then the shipped models.
  JSBSim's own aircraft directory is the last fallback, added by
  :func:`uavcosim.plants.jsbsim.resolve_aircraft`.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from importlib import resources
from pathlib import Path

from uavcosim.errors import ScenarioError

__all__ = ["AIRCRAFT_PATH_ENV", "SHIPPED_AIRCRAFT_DIR", "SHIPPED_SCENARIO_DIR", "scenario_names", "scenario_path",
           "aircraft_dirs", "is_model_name"]

AIRCRAFT_PATH_ENV = "UAVCOSIM_AIRCRAFT_PATH"
"""Environment variable: extra aircraft directories, separated by :data:`os.pathsep`, searched before the shipped
models."""


def _shipped(sub: str) -> Path:
    """The package's data directory ``sub`` on the file system (pip always installs packages unzipped)."""
    root = resources.files("uavcosim") / sub
    return root if isinstance(root, Path) else Path(str(root))


SHIPPED_AIRCRAFT_DIR = _shipped("aircraft")
"""The JSBSim aircraft models shipped in the package (``uavcosim/aircraft``)."""

SHIPPED_SCENARIO_DIR = _shipped("scenarios")
"""The scenarios shipped in the package (``uavcosim/scenarios``)."""


def scenario_names() -> tuple[str, ...]:
    """The shipped scenarios' names: the stems of ``uavcosim/scenarios/*.toml``.

    Returns:
        The names, sorted (``("case1_static", "case2_tracking", ...)``).
    """
    return tuple(sorted(p.stem for p in SHIPPED_SCENARIO_DIR.glob("*.toml") if p.is_file()))


def scenario_path(name: str) -> Path:
    """The file of the shipped scenario ``name``.

    Args:
        name: a shipped scenario's name (:func:`scenario_names`), with or without ``.toml``.

    Returns:
        The path of its TOML file inside the installed package.

    Raises:
        ScenarioError: no shipped scenario has that name (the message lists the shipped names).
    """
    stem = name.removesuffix(".toml")
    if stem in scenario_names():
        return SHIPPED_SCENARIO_DIR / f"{stem}.toml"
    raise ScenarioError(f"{name}: no such file, nor a shipped scenario (shipped: {', '.join(scenario_names())})")


def is_model_name(name: str) -> bool:
    """Whether ``name`` can name an aircraft model: it is looked up as ``<dir>/<name>/<name>.xml``, so it must be a
    plain directory name (not empty, no ``/`` or ``\\``, no leading ``.``).

    Args:
        name: the aircraft's name.

    Returns:
        True when it is one.
    """
    return bool(name.strip()) and not any(c in name for c in "/\\") and not name.startswith(".")


def aircraft_dirs(extra: Iterable[str | os.PathLike[str]] | None = None) -> tuple[Path, ...]:
    """The directories searched for an aircraft model ``<name>/<name>.xml``, first match wins.

    Args:
        extra: directories searched first, in order (the CLI's ``--aircraft-dir`` entries); None for none.

    Returns:
        ``extra``, then the entries of ``UAVCOSIM_AIRCRAFT_PATH`` (empty entries skipped), made absolute (JSBSim
        reads a relative aircraft path from its own root), then :data:`SHIPPED_AIRCRAFT_DIR`. JSBSim's own
        aircraft are not included: the plant adds them last.
    """
    env = os.environ.get(AIRCRAFT_PATH_ENV, "")
    dirs = [Path(d) for d in (extra or ())]
    dirs += [Path(d) for d in env.split(os.pathsep) if d]
    return (*(d.expanduser().absolute() for d in dirs), SHIPPED_AIRCRAFT_DIR)
