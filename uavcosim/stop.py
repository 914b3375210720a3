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
