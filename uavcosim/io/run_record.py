"""What a run records about itself (``run.json``): enough to know what produced it and to fly it again.

The package version and, when it runs from a git checkout, the commit with a dirty flag; the command line; the
versions of the libraries that shape the numbers (JSBSim, numpy, numba, scipy, pymavlink, matplotlib) and of
Python; the plant and the sha256 of the aircraft file flown. The resolved scenario itself is ``scenario.toml``
(:mod:`uavcosim.io.scenario_toml`).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = ["run_record", "git_state", "library_versions", "sha256_of"]

LIBRARIES = ("jsbsim", "numpy", "numba", "scipy", "pymavlink", "matplotlib")
_GIT_TIMEOUT_S = 3.0


def library_versions() -> dict[str, str | None]:
    """The installed versions of :data:`LIBRARIES` and of Python.

    Returns:
        Name -> version (None when not installed).
    """
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in LIBRARIES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_state(path: Path | None = None) -> dict[str, Any] | None:
    """The git commit of the checkout the package runs from, and whether it has uncommitted changes.

    Args:
        path: a directory inside the checkout (default: the package's parent directory).

    Returns:
        ``{"commit": sha, "dirty": bool}``, or None when the package does not run from a git checkout (an
        installed wheel) or git is not available.
    """
    root = Path(path) if path is not None else Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return None
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=_GIT_TIMEOUT_S, check=True).stdout.strip()
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=_GIT_TIMEOUT_S, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": sha, "dirty": bool(status.strip())}


def sha256_of(path: str | Path | None) -> str | None:
    """The sha256 (hex) of a file's bytes, or None when there is no file.

    Args:
        path: the file.

    Returns:
        The digest, or None.
    """
    if path is None:
        return None
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def run_record(run_info: dict[str, Any], argv: list[str] | None = None) -> dict[str, Any]:
    """The content of ``run.json``.

    Args:
        run_info: what the loop knows of the run (``SimResult.run_info``: plant kind, aircraft, aircraft file).
        argv: the command line (default ``sys.argv``).

    Returns:
        A JSON-ready dict: ``uavcosim_version``, ``git``, ``command``, ``libraries``, ``platform``, ``plant``,
        ``aircraft``, ``aircraft_file``, ``aircraft_sha256``, ``scenario_file`` (``scenario.toml``).
    """
    from uavcosim import __version__

    aircraft_file = run_info.get("aircraft_file")
    return {
        "uavcosim_version": __version__,
        "git": git_state(),
        "command": list(sys.argv if argv is None else argv),
        "libraries": library_versions(),
        "platform": platform.platform(),
        "plant": run_info.get("plant"),
        "aircraft": run_info.get("aircraft"),
        "aircraft_file": None if aircraft_file is None else str(aircraft_file),
        "aircraft_sha256": sha256_of(aircraft_file),
        "scenario_file": "scenario.toml",
    }
