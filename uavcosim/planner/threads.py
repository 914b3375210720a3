"""How many threads a planner solve may use: numba's thread count by default, 1 inside a campaign's encounters.

A solver that can split its work (the kinematic backward induction sweeps the headings of a layer on numba's
threads, :func:`uavcosim.planner.kinematic._backward_kin_threads`) asks :func:`solve_threads` how many threads to
use and holds :func:`parallel_slot` while it runs. The result of a solve never depends on either: only its speed
does.

* :func:`solver_threads` sets the count for the calling thread while a block runs (thread-local, so the threads of
  a Dask worker each keep their own). A campaign flies its encounters with 1: its worker processes already use the
  machine's cores, and a second thread per process would only compete with them.
* numba's default threading layer (workqueue) must not be entered by two threads at once. The kernels hold the GIL
  (they are not ``nogil``), so today two Python threads cannot be inside them together; :func:`parallel_slot`
  still lets only one parallel solve in at a time, and tells any other to sweep on its own thread, so that a kernel
  made ``nogil`` later, or a free-threaded interpreter, cannot abort the process.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

import numba

from uavcosim.errors import UsageError

__all__ = ["solver_threads", "default_solver_threads", "solve_threads", "parallel_slot", "PARALLEL_MIN_STATES"]

PARALLEL_MIN_STATES = 1_000
"""Layers of fewer states (headings x cells) than this are swept on the calling thread. Measured (kinematic kernel,
2 threads against 1 on a 2-core machine): already 1.7x faster at 12 x 12 cells x 8 headings (a parallel launch costs
a few microseconds a layer), so only toy grids stay serial."""

_local = threading.local()
_lock = threading.Lock()


def default_solver_threads() -> int:
    """The threads a solve uses outside :func:`solver_threads`: numba's thread count (``NUMBA_NUM_THREADS``, by
    default the machine's cores)."""
    return int(numba.config.NUMBA_NUM_THREADS)


@contextlib.contextmanager
def solver_threads(n: int) -> Iterator[None]:
    """Solve with at most ``n`` threads on the calling thread while the block runs (other threads keep theirs).

    Args:
        n: threads, >= 1 (more than numba's thread count are not used).

    Raises:
        UsageError: ``n`` is not a positive integer.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise UsageError(f"solver threads must be a positive integer, got {n!r}")
    old = getattr(_local, "n", None)
    _local.n = n
    try:
        yield
    finally:
        _local.n = old


def solve_threads(n_states: int) -> int:
    """The threads for a solve whose layers have ``n_states`` states: the calling thread's :func:`solver_threads`
    (else :func:`default_solver_threads`), capped at numba's thread count; 1 below :data:`PARALLEL_MIN_STATES`."""
    n = getattr(_local, "n", None)
    n = default_solver_threads() if n is None else n
    return 1 if n_states < PARALLEL_MIN_STATES else max(1, min(n, int(numba.config.NUMBA_NUM_THREADS)))


@contextlib.contextmanager
def parallel_slot(n: int, wait: bool = False) -> Iterator[bool]:
    """Hold the process's one parallel-solve slot, with numba set to ``n`` threads on this thread meanwhile.

    Args:
        n: threads for the parallel kernel.
        wait: wait for the slot (a kernel's first call, :func:`uavcosim.planner.kinematic.compile_kernels`, with
            ``n`` = 1); otherwise take it only if it is free and ``n`` > 1.

    Yields:
        True when the slot is held (run the parallel kernel), False otherwise (run the serial one).
    """
    if not (wait or (n > 1 and _lock.acquire(blocking=False))):
        yield False
        return
    if wait:
        _lock.acquire()
    old = numba.get_num_threads()
    try:
        if old != n:
            numba.set_num_threads(n)
        yield True
    finally:
        if numba.get_num_threads() != old:
            numba.set_num_threads(old)
        _lock.release()
