"""A stop asked for by a signal, kept until a safe point honours it.

The CLI's SIGINT and SIGTERM handlers raise ``KeyboardInterrupt`` where the signal lands. When it lands inside a
weakref callback, a ``__del__`` or another place whose exceptions Python reports as "ignored", the interrupt would
be lost and the run would go on. The handlers therefore also :func:`request` a stop; the loop's tick and the output
writer's swap call :func:`check`, which raises ``KeyboardInterrupt`` again at a point where it unwinds cleanly.
"""

from __future__ import annotations

_requested = False


def request() -> None:
    """Ask for a stop (called by a signal handler)."""
    global _requested
    _requested = True


def requested() -> bool:
    """Whether a stop has been asked for and not yet cleared."""
    return _requested


def clear() -> None:
    """Forget a stop request (the CLI clears it when it starts and once it has answered it)."""
    global _requested
    _requested = False


def check() -> None:
    """Honour a stop request at a safe point.

    Raises:
        KeyboardInterrupt: a stop was asked for.
    """
    if _requested:
        raise KeyboardInterrupt


def interrupted(e: BaseException) -> bool:
    """Whether exception ``e`` is an interrupt in disguise: a stop was asked for, or a ``KeyboardInterrupt`` is in
    its chain. A signal that lands while a compiled (numba) function runs leaves the interrupt pending when the
    function returns, and Python raises ``SystemError: ... returned a result with an exception set`` from it (the
    interrupt as its cause); such an error is the stop, not a failure of the run or the encounter.

    Args:
        e: the exception caught.

    Returns:
        True when the caller should stop as for a ``KeyboardInterrupt``.
    """
    seen: set[int] = set()
    x: BaseException | None = e
    while x is not None and id(x) not in seen:
        if isinstance(x, KeyboardInterrupt):
            return True
        seen.add(id(x))
        x = x.__cause__ or x.__context__
    return requested()
