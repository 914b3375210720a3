"""Is numba's on-disk cache cold? The CLI prints one line before a first run's silent compile.

The planner, reference and plant kernels are ``@njit(cache=True)``: the first run compiles them (10-30 s) and
numba stores them on disk, in ``__pycache__`` next to the module, or in its user cache directory when the package
is read-only, or in ``NUMBA_CACHE_DIR``; later runs load them in well under a second.

:func:`kernels_cold` asks numba's own cache of one representative kernel per part that the command will compile
whether its index holds a compiled version for the current source. That is the check numba itself makes before
compiling, so it is right whichever cache directory numba picked, and it also notices a cache that an upgrade made
stale (numba keys the index on the source file's timestamp and size), which a marker file written after a first
run would not. It costs one small file read per kernel (well under a millisecond), after importing the modules
that the run imports anyway. It reads numba internals (``Dispatcher._cache``); if they change, it answers "warm"
(no notice) rather than fail.
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = ["KERNELS", "kernels_cold", "kernel_names", "COMPILE_NOTICE", "DEPENDENT_KERNELS", "cache_with"]

COMPILE_NOTICE = ("uavcosim: compiling the planner and plant kernels with numba (first run only, 10-30 s; "
                  "later runs load them from the cache)...")
"""The one line the CLI prints on stderr before a cold compile."""

KERNELS: dict[str, tuple[str, ...]] = {
    "planner": ("uavcosim.planner.mdp:_backward", "uavcosim.planner.backtrack:_backtrack",
                "uavcosim.planner.occupancy:_stamp_discs"),
    "model:kinematic": ("uavcosim.planner.kinematic:_backward_kin",),
    "model:paper": (),
    "reference:kinematic": ("uavcosim.planner.flatness:_simulate_ff",),
    "reference:paper": ("uavcosim.planner.flatness:_simulate",),
    "plant:jsbsim": ("uavcosim.plants.lateral:terms_core",),
    "plant:simplified": ("uavcosim.plants.lateral:simplified_rk4_run", "uavcosim.plants.lateral:terms_core"),
}
"""One representative compiled kernel (``"module:function"``) per part a command compiles: the planner's
common kernels, the planner model's, the reference's (per model; flying only) and each plant's."""


def kernel_names(model: str, plants: Iterable[str] = (), fly: bool = True) -> tuple[str, ...]:
    """The representative kernels a command compiles.

    Args:
        model: the planner model (``"kinematic"`` or ``"paper"``; another name adds nothing).
        plants: the plant kinds flown (kinds without compiled kernels add nothing).
        fly: the command flies the loop (and so builds references), not only plans.

    Returns:
        ``"module:function"`` names, without repeats.
    """
    parts = ["planner", f"model:{model}", *([f"reference:{model}"] if fly else []), *(f"plant:{p}" for p in plants)]
    return tuple(dict.fromkeys(k for part in parts for k in KERNELS.get(part, ())))


def _index_empty(name: str) -> bool:
    mod, _, attr = name.partition(":")
    cache = getattr(importlib.import_module(mod), attr)._cache
    return not cache._cache_file._load_index()   # {} when absent, stale or another numba version's


def kernels_cold(model: str, plants: Iterable[str] = (), fly: bool = True) -> bool:
    """Whether numba will compile any of the command's kernels (:func:`kernel_names`) rather than load it.

    Args:
        model: the planner model.
        plants: the plant kinds flown.
        fly: the command flies the loop, not only plans.

    Returns:
        True when the on-disk cache of at least one representative kernel is empty or stale; False when all are
        cached, or when numba's cache cannot be inspected.
    """
    try:
        return any(_index_empty(k) for k in kernel_names(model, plants, fly))
    except Exception:   # numba internals moved, an unreadable index: no notice rather than a failed run
        return False


DEPENDENT_KERNELS: dict[str, tuple[str, ...]] = {}
"""Cached kernels (``"module:function"``) that call compiled functions of other modules, with those modules
(:func:`cache_with`): ``tests/test_jit_cache_deps.py`` allows their calls into these modules only."""


def cache_with(dispatcher: Any, *modules: ModuleType) -> None:
    """Key the on-disk cache of ``dispatcher`` (an ``@njit(cache=True)`` function) on the sources of ``modules`` as
    well as on its own.

    numba keys a cached function on its own source file only, so that a kernel which calls (and inlines) compiled
    functions of another module would keep their old machine code after that module is edited. Here the key becomes a
    hash of numba's own key and of every byte of the modules' sources: an edit of any of them compiles the kernel
    afresh. numba's key lives in its internals (``FunctionCache._cache_file._source_stamp``, numba 0.5x-0.6x); if
    they have moved, the kernel is not cached on disk at all (compiled once per process), which is slow but never
    stale.

    Args:
        dispatcher: the cached kernel.
        modules: the modules whose compiled functions it calls.
    """
    py = getattr(dispatcher, "py_func", dispatcher)   # a plain function under NUMBA_DISABLE_JIT
    DEPENDENT_KERNELS[f"{py.__module__}:{py.__name__}"] = tuple(m.__name__ for m in modules)
    if not hasattr(dispatcher, "_cache"):
        return
    try:
        cache_file = dispatcher._cache._cache_file
        h = hashlib.sha256(repr(cache_file._source_stamp).encode())
        for m in modules:
            h.update(Path(m.__file__).read_bytes())
        cache_file._source_stamp = h.hexdigest()
    except Exception:   # numba internals moved, an unreadable source: no disk cache rather than a stale kernel
        from numba.core.caching import NullCache

        dispatcher._cache = NullCache()
