"""How many threads a planner solve may use (1 unless asked for more), and whether threads pay right now.

A solver that can split its work (the kinematic backward induction sweeps the headings of a layer on numba's
threads, :func:`uavcosim.planner.kinematic._backward_kin_threads`) asks :func:`solve_threads` how many threads it
may use, runs inside :func:`parallel_slot`, which says whether to run the threaded kernel or the serial one, and
reports its time with :func:`record_pace`. The result of a solve never depends on any of this: only its speed does.

* **Threads are asked for, never assumed.** A solve uses 1 thread unless the environment variable
  ``UAVCOSIM_SOLVER_THREADS`` (:data:`THREADS_ENV`) or :func:`solver_threads` asks for more. Two reasons:
  the threaded kernel gains only on numba's OpenMP layer (on 2 idle cores, 50 x 50 x 121 x 8 cells: 0.6-0.7x the
  serial time on OpenMP; the same time as serial on numba's own workqueue layer, whose launch costs as much as a
  layer's work), and GNU OpenMP is not fork-safe: once a process has run a parallel kernel on it, a process it
  forks is killed ("Terminating: fork() called from a process already using GNU OpenMP"), and fork is how Python's
  ``multiprocessing`` starts processes on Linux. A run that never asks for threads never starts numba's threading
  layer, so a user's own pool after it works. Ask for threads in a process that will not fork afterwards (or whose
  pools use ``spawn``, as the campaign's does).
* :func:`solver_threads` sets the count for the calling thread while a block runs (thread-local, so the threads of
  a Dask worker each keep their own). A campaign flies its encounters with 1 whatever the environment: its worker
  processes already use the machine's cores.
* Threads pay only on idle cores. The threaded kernel meets its threads at the end of every layer (121 times a
  solve at 50 x 50 cells), so one thread that shares its core with another process holds all of them up: measured
  at 50 x 50 x 121 x 8 on 2 cores, 2 threads took 0.6x the serial time on an idle machine and 1.4-1.6x with one busy
  process beside them. So the choice is measured as it goes (:func:`prefer_parallel`): a moving average of each
  kernel's seconds per state, the faster one chosen, the other tried every :data:`EXPLORE_EVERY` th solve so that
  a change of load is noticed.
* numba's workqueue layer must not be entered by two threads at once. The kernels hold the GIL
  (they are not ``nogil``), so today two Python threads cannot be inside them together; :func:`parallel_slot`
  still lets only one parallel solve in at a time, and tells any other to sweep on its own thread, so that a kernel
  made ``nogil`` later, or a free-threaded interpreter, cannot abort the process.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
from collections.abc import Iterator

import numba

from uavcosim.errors import UsageError

__all__ = ["solver_threads", "default_solver_threads", "solve_threads", "THREADS_ENV", "parallel_slot", "record_pace",
           "prefer_parallel", "PARALLEL_MIN_STATES", "EXPLORE_EVERY", "PACE_WEIGHT", "PACE_MIN_LAYERS",
           "PACE_MIN_SAMPLES"]

PARALLEL_MIN_STATES = 1_000
"""Layers of fewer states (headings x cells) than this are swept on the calling thread. Measured (kinematic kernel,
2 threads against 1 on an idle 2-core machine): already 1.7x faster at 12 x 12 cells x 8 headings (a parallel launch
costs a few microseconds a layer), so only toy grids stay serial."""

EXPLORE_EVERY = 10
"""Every this many choices between the kernels, the slower one (by the moving average) is run again."""

PACE_WEIGHT = 0.3
"""Weight of the newest solve in each kernel's moving average of seconds per state."""

PACE_MIN_LAYERS = 20
"""Solves of fewer layers than this do not enter the moving averages (:func:`record_pace`)."""

PACE_MIN_SAMPLES = 3
"""Each kernel is timed this many times before the faster is chosen; its pace is the fastest of those (a first call
may pay for starting numba's threads, or land on a busy moment), then the moving average."""

THREADS_ENV = "UAVCOSIM_SOLVER_THREADS"
"""The environment variable that asks for more than one solver thread (a positive integer; unset: 1)."""

_local = threading.local()
_lock = threading.Lock()
_pace = {False: math.nan, True: math.nan}   # seconds per state-layer, serial and threaded kernel
_samples = {False: 0, True: 0}               # timed solves of each kernel
_choices = [0]


def default_solver_threads() -> int:
    """The threads a solve uses outside :func:`solver_threads`: ``UAVCOSIM_SOLVER_THREADS`` (:data:`THREADS_ENV`),
    1 when it is unset or empty.

    Raises:
        UsageError: the variable is set to something other than a positive integer.
    """
    raw = os.environ.get(THREADS_ENV, "").strip()
    if not raw:
        return 1
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise UsageError(f"{THREADS_ENV} must be a positive integer (the planner's solver threads), got {raw!r}")
    return n


@contextlib.contextmanager
def solver_threads(n: int, adaptive: bool = True) -> Iterator[None]:
    """Solve with at most ``n`` threads on the calling thread while the block runs (other threads keep theirs).

    Args:
        n: threads, >= 1 (more than numba's thread count are not used).
        adaptive: choose between the threaded and the serial kernel by their measured pace
            (:func:`prefer_parallel`); False: always the threaded one when ``n`` > 1 (tests, benchmarks).

    Raises:
        UsageError: ``n`` is not a positive integer.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise UsageError(f"solver threads must be a positive integer, got {n!r}")
    old = getattr(_local, "n", None), getattr(_local, "adaptive", True)
    _local.n, _local.adaptive = n, bool(adaptive)
    try:
        yield
    finally:
        _local.n, _local.adaptive = old


def solve_threads(n_states: int) -> int:
    """The threads for a solve whose layers have ``n_states`` states: the calling thread's :func:`solver_threads`
    (else :func:`default_solver_threads`), capped at numba's thread count; 1 below :data:`PARALLEL_MIN_STATES`."""
    n = getattr(_local, "n", None)
    n = default_solver_threads() if n is None else n
    return 1 if n_states < PARALLEL_MIN_STATES else max(1, min(n, int(numba.config.NUMBA_NUM_THREADS)))


def prefer_parallel() -> bool:
    """Whether the next solve should run the threaded kernel: while either kernel has fewer than
    :data:`PACE_MIN_SAMPLES` timed solves, the one with fewer (the threaded one first); then the one whose moving
    average of seconds per state is lower, except every :data:`EXPLORE_EVERY` th call, which runs the other one, so
    that the averages follow the machine's load."""
    _choices[0] += 1
    if min(_samples.values()) < PACE_MIN_SAMPLES:
        return _samples[True] <= _samples[False]
    faster = _pace[True] < _pace[False]
    return (not faster) if _choices[0] % EXPLORE_EVERY == 0 else faster


def record_pace(parallel: bool, seconds: float, states: int, layers: int) -> None:
    """Add one solve to its kernel's moving average (:data:`PACE_WEIGHT`): ``seconds`` for ``states`` state-layers
    (headings x cells x ``layers`` layers computed). Solves of fewer than :data:`PACE_MIN_LAYERS` layers are not
    counted: their fixed cost (the kernel's set-up fills landing terms for as many layers as a primitive lasts)
    would be spread over few layers and make whichever kernel ran them look slow."""
    if layers < PACE_MIN_LAYERS or states <= 0 or not math.isfinite(seconds) or seconds < 0.0:
        return
    x = seconds / states
    k = bool(parallel)
    old = _pace[k]
    _samples[k] += 1
    if math.isnan(old) or _samples[k] <= PACE_MIN_SAMPLES:   # the first ones: the fastest (a first call may pay
        _pace[k] = x if math.isnan(old) else min(old, x)     # for starting numba's threads)
    else:
        _pace[k] = old + PACE_WEIGHT * (x - old)


def reset_pace() -> None:
    """Forget the measured paces (tests)."""
    _pace[False] = _pace[True] = math.nan
    _samples[False] = _samples[True] = 0
    _choices[0] = 0


@contextlib.contextmanager
def parallel_slot(n: int, wait: bool = False) -> Iterator[bool]:
    """Decide between the threaded and the serial kernel, and hold the process's one parallel-solve slot (with numba
    set to ``n`` threads on this thread) while the threaded one runs.

    Args:
        n: threads for the threaded kernel.
        wait: wait for the slot and take it whatever the pace (a kernel's first call,
            :func:`uavcosim.planner.kinematic.warm_threaded_kernel`, with ``n`` = 1). Otherwise the threaded kernel runs
            only if ``n`` > 1, the calling thread's choice is not adaptive or :func:`prefer_parallel` says so, and
            the slot is free.

    Yields:
        True when the slot is held (run the threaded kernel), False otherwise (run the serial one).
    """
    if not wait:
        want = n > 1 and (not getattr(_local, "adaptive", True) or prefer_parallel())
        if not (want and _lock.acquire(blocking=False)):
            yield False
            return
    else:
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
