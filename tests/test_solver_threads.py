"""The kinematic solve on numba's threads: the same values and policy to the bit as on one thread, safe when two
Python threads solve at once, and one thread inside a campaign's encounters (uavcosim.planner.threads)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from tests.conftest import ROOT
from tests.test_planner_kinematic import _random_model, _tail_model, _tail_world
from uavcosim.errors import UsageError
from uavcosim.planner import kinematic as K
from uavcosim.planner import threads

# Runs in a child process with NUMBA_NUM_THREADS=4, so that the threaded kernel really splits the headings over
# several threads whatever the machine's cores (numba allows more threads than cores).
_CHILD = textwrap.dedent("""
    import sys, threading
    import numpy as np
    import numba
    from uavcosim.planner import kinematic as K
    from uavcosim.planner.threads import solver_threads
    from tests.test_planner_kinematic import _random_model

    assert numba.config.NUMBA_NUM_THREADS == 4
    models = [_random_model(np.random.default_rng(s), nx=30, ny=26, T=30, moving=s % 2 == 1) for s in range(4)]
    with solver_threads(1):
        want = [K.solve_kinematic(m) for m in models]
    with solver_threads(4, adaptive=False):
        got = [K.solve_kinematic(m) for m in models]
    same = all(np.array_equal(a.value, b.value) and np.array_equal(a.policy, b.policy) for a, b in zip(want, got))
    print("threaded", same)

    # two Python threads solving at once: one gets the parallel kernel, the other sweeps on its own thread
    bad = []
    def run(i):
        with solver_threads(4, adaptive=False):
            for _ in range(15):
                s = K.solve_kinematic(models[i])
                if not (np.array_equal(s.value, want[i].value) and np.array_equal(s.policy, want[i].policy)):
                    bad.append(i)
    ts = [threading.Thread(target=run, args=(i,)) for i in (0, 1, 2)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    print("concurrent", not bad)
""")


_FORK_CHILD = textwrap.dedent("""
    import multiprocessing as mp
    import numpy as np
    import numba
    from uavcosim.planner import kinematic as K
    from tests.test_planner_kinematic import _random_model

    m = _random_model(np.random.default_rng(0), nx=30, ny=26, T=30)
    K.warm_threaded_kernel(_random_model(np.random.default_rng(1)))   # as every Planner does
    a = K.solve_kinematic(m)
    try:
        layer = numba.threading_layer()
    except ValueError:   # no threading layer was ever started
        layer = "none"

    def child(q):
        b = K.solve_kinematic(m)
        q.put(bool(np.array_equal(b.value, a.value) and np.array_equal(b.policy, a.policy)))

    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=child, args=(q,))
    p.start()
    p.join(120)
    print(layer, p.exitcode, q.get(timeout=10) if p.exitcode == 0 else None)
""")


def test_a_run_that_asks_for_no_threads_starts_no_threading_layer_and_may_fork():
    """GNU OpenMP, numba's threading layer where it is found, kills a process forked after a parallel call: a user's
    own multiprocessing pool (fork on Linux) after a run would die. Without UAVCOSIM_SOLVER_THREADS no parallel
    kernel runs, not even to warm up, and a forked child solves."""
    env = {k: v for k, v in os.environ.items() if k != threads.THREADS_ENV}
    env["NUMBA_NUM_THREADS"] = "2"
    r = subprocess.run([sys.executable, "-c", _FORK_CHILD], capture_output=True, text=True, timeout=300, env=env,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split() == ["none", "0", "True"], (r.stdout, r.stderr[-2000:])


def test_threads_are_asked_for_in_the_environment(monkeypatch):
    monkeypatch.delenv(threads.THREADS_ENV, raising=False)
    assert threads.default_solver_threads() == 1
    monkeypatch.setenv(threads.THREADS_ENV, " 3 ")
    assert threads.default_solver_threads() == 3
    for bad in ("0", "-2", "two", "1.5"):
        monkeypatch.setenv(threads.THREADS_ENV, bad)
        with pytest.raises(UsageError, match=threads.THREADS_ENV):
            threads.default_solver_threads()


def test_the_threaded_solve_equals_the_serial_one_and_two_python_threads_may_solve_at_once():
    env = {**os.environ, "NUMBA_NUM_THREADS": "4"}
    r = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, timeout=300, env=env,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split() == ["threaded", "True", "concurrent", "True"], (r.stdout, r.stderr[-3000:])


@pytest.mark.parametrize("seed", range(3))
def test_both_kernels_give_the_same_solution_in_this_process(seed):
    m = _random_model(np.random.default_rng(seed), nx=22, ny=18, T=20, moving=seed == 1)
    sm, dm, tm = m.masks()
    nx, ny = m.shape
    out = []
    for kern in (K._backward_kin, K._backward_kin_threads):
        Vp = K._padded_values(m.horizon, m.prims.max_layers, 8, nx, ny)
        K._interior(Vp, nx, ny)[m.horizon:] = m.terminal[None, None]
        pol = np.empty((m.horizon, 8, nx, ny), dtype=np.int8)
        kern(*K._kernel_args(m, K._padded_blocked(m.blocked, K.PAD), sm, dm, tm, Vp, pol, 0, m.horizon))
        out.append((K._interior(Vp, nx, ny).copy(), pol))
    assert np.array_equal(out[0][0], out[1][0])
    assert np.array_equal(out[0][1], out[1][1])


def test_tail_solves_on_threads_equal_full_serial_solves():
    rng = np.random.default_rng(7)
    world = _tail_world(rng, nx=24, ny=20, T=24)
    tail = K.TailSolver()
    for first, last in ((4, 9), (2, 6), (6, 14)):
        m = _tail_model(rng, world, first, last)
        with threads.solver_threads(2, adaptive=False):
            a = tail.solve(m)
            a = (a.value.copy(), a.policy.copy())
        with threads.solver_threads(1):
            b = K.solve_kinematic(m)
        assert np.array_equal(a[0], b.value) and np.array_equal(a[1], b.policy)


def test_the_thread_count_follows_the_block_caps_at_numbas_and_leaves_toy_grids_serial():
    import numba

    big = threads.PARALLEL_MIN_STATES
    assert threads.solve_threads(big) == min(threads.default_solver_threads(), numba.config.NUMBA_NUM_THREADS)
    with threads.solver_threads(1):
        assert threads.solve_threads(big) == 1
        with threads.solver_threads(64):
            assert threads.solve_threads(big) == numba.config.NUMBA_NUM_THREADS
        assert threads.solve_threads(big) == 1
    assert threads.solve_threads(big - 1) == 1


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2", None])
def test_a_bad_thread_count_is_refused(bad):
    with pytest.raises(UsageError, match="solver threads"):
        with threads.solver_threads(bad):
            pass


def test_the_slot_is_taken_by_one_parallel_solve_at_a_time():
    with threads.solver_threads(2, adaptive=False):
        with threads.parallel_slot(2) as first:
            with threads.parallel_slot(2) as second:
                assert first and not second
        with threads.parallel_slot(1) as one:
            assert not one
        with threads.parallel_slot(2) as again:
            assert again


@pytest.fixture
def fresh_pace():
    threads.reset_pace()
    yield
    threads.reset_pace()


def _timed(threaded_s, serial_s, n=threads.PACE_MIN_SAMPLES):
    for _ in range(n):
        threads.record_pace(True, threaded_s, 1_000_000, 100)
        threads.record_pace(False, serial_s, 1_000_000, 100)


def test_both_kernels_are_timed_alternately_before_either_is_preferred(fresh_pace):
    picks = []
    for _ in range(2 * threads.PACE_MIN_SAMPLES):
        p = threads.prefer_parallel()
        picks.append(p)
        threads.record_pace(p, 1e-3 if p else 9e-3, 1_000_000, 100)   # the threaded one much faster
    assert picks == [True, False] * threads.PACE_MIN_SAMPLES
    assert threads.prefer_parallel()


def test_a_slow_first_call_does_not_condemn_a_kernel(fresh_pace):
    threads.record_pace(True, 50e-3, 1_000_000, 100)   # the first threaded call starts numba's threads
    threads.record_pace(False, 6e-3, 1_000_000, 100)
    _timed(4e-3, 6e-3, threads.PACE_MIN_SAMPLES - 1)
    assert threads.prefer_parallel()


@pytest.mark.parametrize("threaded_faster", [True, False])
def test_the_faster_kernel_is_chosen_and_the_other_tried_every_tenth_time(fresh_pace, threaded_faster):
    _timed(4e-3 if threaded_faster else 9e-3, 6e-3)
    picks = [threads.prefer_parallel() for _ in range(40)]
    others = [k for k, p in enumerate(picks) if p != threaded_faster]
    assert len(others) == 4 and set(np.diff(others)) == {threads.EXPLORE_EVERY}


def test_the_pace_follows_a_change_of_load(fresh_pace):
    _timed(4e-3, 6e-3)
    assert threads.prefer_parallel()
    for _ in range(4):                          # a busy core: the threaded kernel slows to 1.6x the serial time
        threads.record_pace(True, 9.6e-3, 1_000_000, 100)
    assert not threads.prefer_parallel()
    threads.record_pace(True, float("nan"), 1_000_000, 100)   # ignored, as are a solve of no states and a short one
    threads.record_pace(True, 1e-9, 0, 100)
    threads.record_pace(True, 1e-9, 1_000_000, threads.PACE_MIN_LAYERS - 1)
    assert not threads.prefer_parallel()
    threads.record_pace(True, 1e-9, 1_000_000, threads.PACE_MIN_LAYERS)
    assert threads.prefer_parallel()


def test_an_adaptive_solve_runs_the_kernel_the_pace_prefers(fresh_pace, monkeypatch):
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread here: every solve is serial")
    ran = []
    for name in ("_backward_kin", "_backward_kin_threads"):
        real = getattr(K, name)
        monkeypatch.setattr(K, name, lambda *a, _r=real, _n=name: (ran.append(_n), _r(*a))[1])
    m = _random_model(np.random.default_rng(3))
    _timed(9e-3, 6e-3)
    with threads.solver_threads(2):
        K.solve_kinematic(m)
        assert ran[-1] == "_backward_kin"
        with threads.solver_threads(2, adaptive=False):
            K.solve_kinematic(m)
            assert ran[-1] == "_backward_kin_threads"


def test_a_campaigns_encounters_solve_on_one_thread(monkeypatch, tmp_path):
    """Each worker process of a campaign already has a core: the solves inside fly_encounter ask for 1 thread."""
    from uavcosim.campaign.fly import fly_encounter
    from uavcosim.campaign.spec import load_campaign

    asked: list[int | None] = []   # the calling thread's requested count at each solve (None: not set)
    real = K.solve_threads

    def spy(n_states):
        asked.append(getattr(threads._local, "n", None))
        return real(n_states)

    monkeypatch.setattr(K, "solve_threads", spy)
    c = load_campaign(ROOT / "uavcosim" / "scenarios" / "campaigns" / "campaign_smoke.toml")
    rec = fly_encounter(c, 0)
    assert rec["status"] == "ok", rec["reason"]
    assert asked and set(asked) == {1}
    asked.clear()
    K.solve_kinematic(_random_model(np.random.default_rng(0)))   # outside a campaign: nothing requested
    assert asked == [None]


def test_a_bad_thread_count_in_the_environment_is_refused_by_the_cli_in_one_line(tmp_path):
    env = {**os.environ, threads.THREADS_ENV: "many"}
    r = subprocess.run([sys.executable, "-m", "uavcosim", "plan", "case1_static", "--out", str(tmp_path / "p"),
                        "--no-plots"], capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert r.returncode == 2, r.stderr[-2000:]
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("uavcosim: compiling")]
    assert len(lines) == 1 and threads.THREADS_ENV in lines[0] and "Traceback" not in r.stderr, r.stderr
