"""Planner benchmark: the fast solver against policy iteration and pymdptoolbox on the same MDPs.

``uavcosim bench planner --out FILE.json`` calls :func:`run_planner_bench`. Grids of 25^2, 50^2, 100^2 and
200^2 cells with horizons growing with the side (layers = min(300, max(60, round(2.4 side))): 60, 120, 240,
300), one world per size (forbidden rectangles, two intruders, a moving target, cost-to-go terminal value).
Every solver gets the identical :class:`~uavcosim.planner.mdp.Model` (the pymdptoolbox ones its flattened
form, :func:`~uavcosim.planner.mdp.flatten`). Slow solvers are skipped beyond a size; their rows say so.

pymdptoolbox 4.0b3 is used through two thin subclasses that only change its set-up, not its iterations:

* its constructor's validity check (``mdptoolbox.util.check``, which densifies sparse matrices) is not
  run; instead the flattened matrices are checked row-stochastic here once;
* ValueIteration's iteration bound (``_boundIter``, O(S^2 A), minutes at 10^5 states) is not computed;
  ``max_iter`` is set explicitly (10 (layers + 2); the time-expanded DAG converges exactly after layers + 1
  sweeps) and ``epsilon`` = 1e-300, so both stop only when the values no longer change (its span criterion
  with a practical epsilon stops early and leaves the tiny far-from-target values unconverged);
* PolicyIteration runs with iterative evaluation (its matrix evaluation solves a dense S x S system) and its
  policy matrix is assembled sparse (the library builds it dense, S^2 floats).
"""

from __future__ import annotations

import dataclasses
import json
import statistics
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from uavcosim.planner.mdp import (
    N_ACTIONS,
    FlatMDP,
    Model,
    flatten,
    solve_fast,
    solve_fast_heading,
    solve_fast_numpy,
    solve_policy_iteration,
    terminal_values,
)
from uavcosim.planner.occupancy import build_occupancy, static_blocked
from uavcosim.scenario import Rect, TerminalValue

__all__ = ["run_planner_bench", "bench_model", "layers_for"]

CELL_M = 30.0
SIDES = (25, 50, 100, 200)
QUICK_SIDES = (8, 12)
SLOW_MAX_SIDE = 50          # policy iteration and pymdptoolbox: minutes beyond this
HEADING_MAX_SIDE = 100      # heading-in-state tables: 8x the memory (about 0.9 GB at 200^2 x 300)


def layers_for(side: int) -> int:
    """Horizon layers (decision layers T) for a grid side."""
    return min(300, max(60, round(2.4 * side)))


def bench_model(side: int, layers: int) -> Model:
    """A deterministic world scaled to the grid: five rectangles, two intruders, a moving target."""
    ext = side * CELL_M
    rects = tuple(Rect((fx * ext, fy * ext), ((fx + w) * ext, (fy + h) * ext)) for fx, fy, w, h in
                  ((0.30, 0.10, 0.08, 0.35), (0.30, 0.55, 0.08, 0.30), (0.55, 0.30, 0.10, 0.40),
                   (0.75, 0.05, 0.05, 0.25), (0.75, 0.70, 0.05, 0.25)))
    static = static_blocked(rects, side, side, CELL_M, 21.2)
    intr_pos = np.array([[0.9 * ext, 0.5 * ext], [0.5 * ext, 0.95 * ext]])
    intr_vel = np.array([[-30.0, 0.0], [0.0, -30.0]])
    occ = build_occupancy(static, layers + 1, 1.0, CELL_M, intr_pos, intr_vel, 50.0,
                          np.array([0.92 * ext, 0.45 * ext]), np.array([0.0, 6.0]))
    last = occ.target_ij[-1] if occ.target_ij[-1, 0] >= 0 else occ.target_ij[0]
    term = terminal_values(TerminalValue.COST_TO_GO, static, (int(last[0]), int(last[1])), 20.0, 0.6)
    return Model(occ.blocked, occ.target_ij, term)


# --------------------------------------------------------------------------- pymdptoolbox adapters


def _toolbox_classes() -> tuple[type, type]:
    import mdptoolbox.mdp as tb

    def setup(obj: Any, P: list, R: np.ndarray, discount: float, epsilon: float, max_iter: int) -> None:
        # what mdptoolbox.mdp.MDP.__init__ sets, without util.check (densifies) and with R as (S, A)
        obj.discount = float(discount)
        obj.epsilon = float(epsilon)
        obj.max_iter = int(max_iter)
        obj.S, obj.A = R.shape[0], len(P)
        obj.P = tuple(P)
        obj.R = tuple(np.ascontiguousarray(R[:, a]) for a in range(obj.A))
        obj.verbose = False
        obj.time = None
        obj.iter = 0
        obj.V = None
        obj.policy = None

    class ToolboxVI(tb.ValueIteration):
        def __init__(self, P: list, R: np.ndarray, discount: float, epsilon: float, max_iter: int):
            setup(self, P, R, discount, epsilon, max_iter)
            self.V = np.zeros(self.S)
            self.thresh = epsilon * (1 - self.discount) / self.discount   # as the library, no _boundIter

    class ToolboxPI(tb.PolicyIteration):
        def __init__(self, P: list, R: np.ndarray, discount: float, epsilon: float, max_iter: int,
                     eval_max_iter: int):
            setup(self, P, R, discount, epsilon, max_iter)
            self.policy, _ = self._bellmanOperator(np.zeros(self.S))     # the library's default policy0
            self.eval_type = "iterative"
            self._eval_max_iter = int(eval_max_iter)

        def _computePpolicyPRpolicy(self):  # noqa: N802 - the library's name
            rows = []
            Rpolicy = np.zeros(self.S)
            for a in range(self.A):
                mask = (self.policy == a).astype(float)
                rows.append(sp.diags(mask) @ self.P[a])
                ind = mask > 0
                Rpolicy[ind] = self.R[a][ind]
            return sp.csr_matrix(sum(rows[1:], rows[0])), Rpolicy

        def _evalPolicyIterative(self, V0=0, epsilon=0.0001, max_iter=10000):  # noqa: N802
            return super()._evalPolicyIterative(V0, self.epsilon, self._eval_max_iter)

    return ToolboxVI, ToolboxPI


# --------------------------------------------------------------------------- timing helpers


def _time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    ts = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts) * 1e3, out


def _peak_mb(fn: Callable[[], Any]) -> tuple[float, float, Any]:
    """(elapsed ms, peak traced MB, result) of one call under tracemalloc (numpy/scipy buffers)."""
    tracemalloc.start()
    tracemalloc.reset_peak()
    t0 = time.perf_counter()
    out = fn()
    ms = (time.perf_counter() - t0) * 1e3
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return ms, peak / 1e6, out


def _row(solver: str, side: int, layers: int, ms: float | None, sa: int, peak: float | None,
         **extra: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"solver": solver, "nx": side, "ny": side, "layers": layers,
                           "median_ms": None if ms is None else round(ms, 4),
                           "ns_per_state_action": None if ms is None else round(ms * 1e6 / sa, 4),
                           "peak_mb": None if peak is None else round(peak, 2)}
    row.update(extra)
    return row


def _rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.maximum(np.maximum(np.abs(a), np.abs(b)), 1e-300)))


def _check_stochastic(mats: list[sp.csr_matrix]) -> None:
    for m in mats:
        s = np.asarray(m.sum(axis=1)).ravel()
        if not np.allclose(s, 1.0):
            raise RuntimeError("flattened MDP is not row-stochastic")


# --------------------------------------------------------------------------- the benchmark


def _bench_size(side: int, layers: int, quick: bool) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    model = bench_model(side, layers)
    sa = model.n_state_actions
    slow_ok = side <= SLOW_MAX_SIDE or quick
    reps = 3 if quick else (20 if side <= 100 else 7)

    # fast (numba), buffers reused as the planner does
    buffers = (np.empty((layers + 1, side, side)), np.empty((layers, side, side), dtype=np.int8))
    solve_fast(model, out=buffers)
    ms, fast = _time(lambda: solve_fast(model, out=buffers), reps)
    _, peak, _ = _peak_mb(lambda: solve_fast(model))
    rows.append(_row("fast", side, layers, ms, sa, peak, policy_table_mb=round(fast.policy.nbytes / 1e6, 2)))
    v_fast = fast.value.copy()

    ms, _ = _time(lambda: solve_fast_numpy(model), max(1, reps // 4))
    _, peak, res = _peak_mb(lambda: solve_fast_numpy(model))
    rows.append(_row("fast-numpy", side, layers, ms, sa, peak, max_rel_diff_vs_fast=_rel_diff(res.value, v_fast)))

    if side <= HEADING_MAX_SIDE or quick:
        solve_fast_heading(model)
        ms, _ = _time(lambda: solve_fast_heading(model), max(1, reps // 4))
        _, peak, _ = _peak_mb(lambda: solve_fast_heading(model))
        rows.append(_row("fast-heading", side, layers, ms, sa, peak,
                         note="state (cell, heading, t), 3 actions: 24 state-actions per cell-layer; "
                              "ns_per_state_action is per the plain MDP's 8"))
    else:
        rows.append(_row("fast-heading", side, layers, None, sa, None,
                         skipped=f"value table 8x larger (~{8 * 9 * (layers + 1) * side * side / 1e9:.1f} GB)"))

    reason = f"takes minutes beyond {SLOW_MAX_SIDE}x{SLOW_MAX_SIDE} cells"
    flat: FlatMDP | None = flatten(model) if slow_ok else None
    if flat is not None:
        ms, peak, pi = _peak_mb(lambda: solve_policy_iteration(model, flat=flat))
        rows.append(_row("policy-iteration", side, layers, ms, sa, peak, iterations=pi.iterations,
                         max_rel_diff_vs_fast=_rel_diff(pi.value, v_fast)))
    else:
        rows.append(_row("policy-iteration", side, layers, None, sa, None, skipped=reason))

    try:
        ToolboxVI, ToolboxPI = _toolbox_classes()
    except ImportError:
        ToolboxVI = ToolboxPI = None
    for name in ("pymdptoolbox-vi", "pymdptoolbox-pi"):
        if ToolboxVI is None:
            rows.append(_row(name, side, layers, None, sa, None, skipped="pymdptoolbox is not installed"))
            continue
        if flat is None:
            rows.append(_row(name, side, layers, None, sa, None, skipped=reason))
            continue
        mats = flat.transition_matrices()
        _check_stochastic(mats)
        max_iter = 10 * (layers + 2)
        if name == "pymdptoolbox-vi":
            solver = ToolboxVI(mats, flat.reward, model.discount, epsilon=1e-300, max_iter=max_iter)
        else:
            solver = ToolboxPI(mats, flat.reward, model.discount, epsilon=1e-300, max_iter=max_iter,
                               eval_max_iter=max_iter)
        ms, peak, _ = _peak_mb(solver.run)
        v = flat.unflatten(np.array(solver.V))
        rows.append(_row(name, side, layers, ms, sa, peak, iterations=int(solver.iter),
                         max_rel_diff_vs_fast=_rel_diff(v, v_fast)))
    return rows


def _replan_scenario(side: int, layers: int, model: str, target_vel: tuple[float, float] = (0.0, 6.0),
                     value_dtype: str = "float64"):
    from uavcosim.scenario import (
        GridSpec,
        IntruderSpec,
        PlannerModel,
        PlannerSpec,
        Scenario,
        TargetSpec,
        UavSpec,
        ValueDtype,
        validate,
    )

    ext = side * CELL_M
    return validate(Scenario(
        uav=UavSpec(position_m=(0.05 * ext, 0.5 * ext)), target=TargetSpec(position_m=(0.92 * ext, 0.45 * ext),
                                                                          velocity_mps=target_vel),
        grid=GridSpec(cell_m=CELL_M, size=(side, side)),
        forbidden=tuple(Rect((fx * ext, fy * ext), ((fx + w) * ext, (fy + h) * ext)) for fx, fy, w, h in
                        ((0.30, 0.10, 0.08, 0.35), (0.30, 0.55, 0.08, 0.30), (0.55, 0.30, 0.10, 0.40))),
        intruders=(IntruderSpec((0.9 * ext, 0.5 * ext), (-30.0, 0.0)),),
        planner=PlannerSpec(horizon_steps=layers, model=PlannerModel(model), value_dtype=ValueDtype(value_dtype))))


def _bench_replan(side: int, layers: int, reps: int, model: str = "paper", reuse: bool = False,
                  static_target: bool = False, tail: bool = True, threads: int | None = None,
                  value_dtype: str = "float64") -> dict[str, Any]:
    """A whole replan (occupancy, solve, path extraction) through :class:`Planner` on a scenario.

    ``reuse`` False: the intruder's velocity changes a little at every replan (more than the kinematic model's
    reuse tolerance), so every plan re-solves; True (kinematic): the world moves as predicted, so the solution
    is reused and a replan is occupancy-free path extraction. ``static_target``: the target holds still (the
    kinematic solver then reuses the layers above the intruder's, :class:`~uavcosim.planner.kinematic.TailSolver`;
    ``tail`` False turns that off). ``threads``: the solver's threads (:func:`~uavcosim.planner.threads.solver_threads`,
    the kernel chosen by its measured pace; None: as a run solves unless asked, 1; 1: as a campaign's encounters
    do). ``value_dtype``: ``planner.value_dtype`` (kinematic)."""
    from uavcosim.planner.api import Planner
    from uavcosim.planner.threads import solve_threads, solver_threads

    ext = side * CELL_M
    tv = np.zeros(2) if static_target else np.array([0.0, 6.0])
    sc = _replan_scenario(side, layers, model, (float(tv[0]), float(tv[1])), value_dtype)
    planner = Planner(sc, tail_solve=tail)
    ip = np.array([[0.9 * ext, 0.5 * ext]])
    iv = np.array([[-30.0, 0.0]])
    uav, tgt = np.array(sc.uav.position_m), np.array(sc.target.position_m)
    n_thr = threads if threads is not None else solve_threads(8 * side * side)
    totals, solves, reused, tails = [], [], 0, []
    with solver_threads(n_thr):
        res = planner.plan(0.0, uav, 0.0, ip, iv, tgt, tv)   # warm-up
        for k in range(reps):  # a replan sequence: the intruder and target move on
            t = float(k + 1)
            v = iv if reuse else iv + np.array([[0.0, 0.5 * (-1) ** k]])
            res = planner.plan(t, uav, 0.0, ip + t * iv, v, tgt + t * tv, tv)
            if res.reused_solution and not reuse:
                raise RuntimeError("replan benchmark: the planner reused a solution; the inputs must change")
            reused += bool(res.reused_solution)
            totals.append(res.total_ms)
            solves.append(res.solve_ms)
            if planner._tail is not None:
                tails.append(planner._tail.last_tail_layer)
    ms = statistics.median(totals)
    name = "replan" if model == "paper" else ("replan-kinematic-reuse" if reuse else "replan-kinematic")
    if static_target:
        name += "-static-target" + ("" if tail else "-full")
    if value_dtype != "float64":
        name += "-" + value_dtype
    if threads == 1 and model != "paper":
        name += "-1-thread"
    extra = {"tail_layer_median": statistics.median(tails)} if tails else {}
    if model != "paper":
        extra["threads"] = n_thr
        extra["value_dtype"] = value_dtype   # the unsuffixed kinematic rows are float64, as before session 21
    h = 1 if model == "paper" else 8
    b = N_ACTIONS if model == "paper" else 5
    return _row(name, side, layers, ms, layers * side * side * h * b, None,
                note="Planner.plan: occupancy + solve + path extraction", solve_median_ms=statistics.median(solves),
                status=str(res.status), path_steps=len(res.grid_path) - 1, reused=reused, headings=h, **extra)


def _all_threads() -> int:
    """The threads the bench's threaded rows ask for: all of numba's (a run uses 1 unless asked,
    :mod:`uavcosim.planner.threads`)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def _bench_kinematic(side: int, layers: int, reps: int, with_pi: bool) -> list[dict[str, Any]]:
    """The kinematic solver on the replan scenario's MDP (8 headings, 5 primitives); policy iteration beside it
    on small instances (agreement reported)."""
    from uavcosim.bench.kernel_floor import floor_solve, kernel_solve, solver_arrays
    from uavcosim.planner.api import Planner
    from uavcosim.planner.kinematic import _interior, _padded_shape, solve_kinematic, solve_kinematic_pi
    from uavcosim.planner.mdp import Solution
    from uavcosim.planner.threads import solver_threads

    sc = _replan_scenario(side, layers, "kinematic")
    planner = Planner(sc)
    ext = side * CELL_M
    _, model = planner._kinematic_world(0.0, planner.static, np.array([[0.9 * ext, 0.5 * ext]]),
                                        np.array([[-30.0, 0.0]]), np.array(sc.target.position_m),
                                        np.array([0.0, 6.0]), np.zeros(1))
    model.masks()
    n_thr = _all_threads()
    with solver_threads(1, adaptive=False):
        sol = solve_kinematic(model)   # compile / load, and the 1-thread result the others are checked against
        sol = Solution(sol.value.copy(), sol.policy.copy(), sol.solver)
    solve_kinematic(model)
    arrays = solver_arrays(model)
    m32 = dataclasses.replace(model, value_dtype=np.float32, _masks=[])
    m32.masks()
    with solver_threads(1, adaptive=False):
        sol32 = solve_kinematic(m32)
    v32_err = float(np.max(np.abs(sol32.value - sol.value)))
    pol32_differ = float(np.mean(sol32.policy != sol.policy))

    def on(n: int, f: Callable[[], Any]) -> Callable[[], Any]:
        def run() -> Any:
            with solver_threads(n, adaptive=False):   # this kernel, whatever the measured pace
                return f()
        return run

    runs = {"solve": on(n_thr, lambda: solve_kinematic(model)), "solve-1": on(1, lambda: solve_kinematic(model)),
            "kernel": on(n_thr, lambda: kernel_solve(model, arrays)),
            "kernel-1": on(1, lambda: kernel_solve(model, arrays)),
            "solve32": on(n_thr, lambda: solve_kinematic(m32)), "solve32-1": on(1, lambda: solve_kinematic(m32)),
            "floor": lambda: floor_solve(model, arrays, False), "resident": lambda: floor_solve(model, arrays, True)}
    warm: dict[str, list[float]] = {k: [] for k in runs}
    for f in runs.values():
        f()   # compile / load
    for _ in range(reps):   # interleaved: the machine's load moves them all alike
        for k, f in runs.items():
            t0 = time.perf_counter()
            out = f()
            warm[k].append((time.perf_counter() - t0) * 1e3)
            if k == "solve":
                same_solve = bool(np.array_equal(out.value, sol.value) and np.array_equal(out.policy, sol.policy))
    sa = model.n_state_actions
    policy_mb = sol.policy.nbytes / 1e6
    value_mb = float(np.prod(_padded_shape(model.horizon, model.prims.max_layers, 8, side, side))) * 8 / 1e6
    thr = {"threads": n_thr}
    rows = [_row("kinematic", side, layers + 1, statistics.median(warm["solve"]), sa, None, headings=8, primitives=5,
                 policy_table_mb=round(policy_mb, 1), value_table_mb=round(value_mb, 1), bit_identical=same_solve,
                 **thr, note="solve_kinematic on numba's threads (a fresh value table)"),
            _row("kinematic-1-thread", side, layers + 1, statistics.median(warm["solve-1"]), sa, None, headings=8,
                 primitives=5, threads=1, note="solve_kinematic on one thread, as in a campaign's encounters")]
    for k, name, n in (("solve32", "kinematic-float32", n_thr), ("solve32-1", "kinematic-float32-1-thread", 1)):
        f64 = statistics.median(warm[k.replace("32", "")])
        ms32 = statistics.median(warm[k])
        rows.append(_row(name, side, layers + 1, ms32, sa, None, headings=8, primitives=5, threads=n,
                         speedup_vs_float64=round(f64 / ms32, 2), value_table_mb=round(value_mb / 2, 1),
                         max_abs_value_diff_vs_float64=v32_err, policy_differs_fraction=round(pol32_differ, 5),
                         note="solve_kinematic with planner.value_dtype = float32 (a fresh value table)"))
    k_ms = statistics.median(warm["kernel-1"])
    kernel_solve(model, arrays)   # the floor overwrote the arrays: the kernel's own result, against the solver's
    same = bool(np.array_equal(_interior(arrays[4], side, side), sol.value) and np.array_equal(arrays[5], sol.policy))
    rows.append(_row("kinematic-kernel-warm", side, layers + 1, statistics.median(warm["kernel"]), sa, None,
                     headings=8, primitives=5, bit_identical=same, **thr,
                     note="the same kernel on kept arrays (no allocation), as the planner's TailSolver runs it"))
    rows.append(_row("kinematic-kernel-warm-1-thread", side, layers + 1, k_ms, sa, None, headings=8, primitives=5,
                     threads=1, note="the kernel on kept arrays, on one thread"))
    for k, name, what in (("floor", "kinematic-load-floor", "its loads and stores, one add per load"),
                          ("resident", "kinematic-load-floor-resident", "its loads at one offset, cache-resident")):
        f_ms = statistics.median(warm[k])
        rows.append(_row(name, side, layers + 1, f_ms, sa, None, headings=8, primitives=5,
                         kernel_over_floor=round(k_ms / f_ms, 2),
                         note=f"{what}, one thread (uavcosim.bench.kernel_floor)"))
    rows.append(_bench_tail(planner, sc, side, layers, max(reps, 10), sol))
    if with_pi:
        ms, peak, pi_sol = _peak_mb(lambda: solve_kinematic_pi(model))
        rows.append(_row("kinematic-policy-iteration", side, layers + 1, ms, sa, peak, headings=8, primitives=5,
                         iterations=int(pi_sol.iterations),
                         max_rel_diff_vs_fast=_rel_diff(np.asarray(pi_sol.value), np.asarray(sol.value))))
    return rows


def _bench_tail(planner: Any, sc: Any, side: int, layers: int, reps: int, sol: Any) -> dict[str, Any]:
    """:class:`~uavcosim.planner.kinematic.TailSolver` on the replan scenario with the target still: one model per
    replan (t = 1, 2, ... s: the crossing intruder moves on, so its last layer L falls), each solved by the tail
    solver and checked bit for bit against :func:`~uavcosim.planner.kinematic.solve_kinematic` (not timed)."""
    from uavcosim.planner.kinematic import TailSolver, solve_kinematic

    ext = side * CELL_M
    ts = TailSolver()
    models = []
    for k in range(reps + 1):
        _, m = planner._kinematic_world(float(k), planner.static, np.array([[0.9 * ext - 30.0 * k, 0.5 * ext]]),
                                        np.array([[-30.0, 0.0]]), np.array(sc.target.position_m), np.zeros(2),
                                        np.zeros(1))
        m.masks()
        models.append(m)
    ts.solve(models[0])   # the first solve of the static world: every layer (W above L)
    times, tails, exact = [], [], True
    for m in models[1:]:
        t0 = time.perf_counter()
        s = ts.solve(m)
        times.append((time.perf_counter() - t0) * 1e3)
        tails.append(ts.last_tail_layer)
        full = solve_kinematic(m)
        exact &= bool(np.array_equal(full.value, s.value) and np.array_equal(full.policy, s.policy))
    return _row("kinematic-tail", side, layers + 1, statistics.median(times), models[0].n_state_actions, None,
                headings=8, primitives=5, tail_layer_median=statistics.median(tails), bit_identical=exact,
                note="TailSolver re-solves, static target, an intruder crossing")


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def ms(solver: str, side: int) -> float | None:
        for r in rows:
            if r["solver"] == solver and r["nx"] == side and r["median_ms"] is not None:
                return r["median_ms"]
        return None

    out: dict[str, Any] = {}
    fast = [(r["nx"] * r["ny"] * r["layers"], r["median_ms"]) for r in rows if r["solver"] == "fast"]
    if len(fast) >= 2:
        x = np.log([f[0] for f in fast])
        y = np.log([f[1] for f in fast])
        out["fast_loglog_slope"] = round(float(np.polyfit(x, y, 1)[0]), 3)
    for side in sorted({r["nx"] for r in rows}):
        f = ms("fast", side)
        for other in ("policy-iteration", "pymdptoolbox-vi", "pymdptoolbox-pi", "fast-numpy"):
            o = ms(other, side)
            if f and o:
                out[f"speedup_vs_{other}_{side}"] = round(o / f, 1)
    return out


def _print_table(rows: list[dict[str, Any]], summary: dict[str, Any]) -> None:
    hdr = f"{'solver':<40}{'grid':>9}{'layers':>7}{'median ms':>12}{'ns/(s,a)':>10}{'peak MB':>9}  note"
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        grid = f"{r['nx']}x{r['ny']}"
        if r["median_ms"] is None:
            print(f"{r['solver']:<40}{grid:>9}{r['layers']:>7}{'-':>12}{'-':>10}{'-':>9}  skipped: {r['skipped']}")
            continue
        peak = "-" if r["peak_mb"] is None else f"{r['peak_mb']:.1f}"
        note = []
        if "iterations" in r:
            note.append(f"{r['iterations']} iterations")
        if "max_rel_diff_vs_fast" in r:
            note.append(f"max rel diff vs fast {r['max_rel_diff_vs_fast']:.1e}")
        if "policy_table_mb" in r:
            note.append(f"policy table {r['policy_table_mb']:.1f} MB")
        if r["solver"].startswith("replan"):
            note.append(f"solve {r['solve_median_ms']:.3f} ms, {r['status']}")
        if "tail_layer_median" in r:
            note.append(f"tail from layer {r['tail_layer_median']:g}")
        if "bit_identical" in r:
            note.append("bit-identical to the full solve" if r["bit_identical"] else "DIFFERS from the full solve")
        if "headings" in r and r["solver"].startswith("kinematic"):
            note.append(f"{r['headings']} headings x {r['primitives']} primitives")
        if "value_table_mb" in r:
            note.append(f"value table {r['value_table_mb']:.1f} MB")
        if "kernel_over_floor" in r:
            note.append(f"{r['note']}: the warm kernel on one thread takes {r['kernel_over_floor']:.2f} x this")
        elif r["solver"].startswith(("kinematic-kernel-warm", "kinematic-1-thread")) or r["solver"] == "kinematic":
            note.append(r["note"])
        if "speedup_vs_float64" in r:
            note.append(f"{r['speedup_vs_float64']:.2f}x float64's speed, value table {r['value_table_mb']:.1f} MB, "
                        f"values within {r['max_abs_value_diff_vs_float64']:.1e}, policy differs at "
                        f"{100 * r['policy_differs_fraction']:.2f} % of the states")
        if "threads" in r and r["threads"] > 1:
            note.append(f"{r['threads']} threads")
        print(f"{r['solver']:<40}{grid:>9}{r['layers']:>7}{r['median_ms']:>12.3f}{r['ns_per_state_action']:>10.3f}"
              f"{peak:>9}  {', '.join(note)}")
    for k, v in summary.items():
        print(f"{k}: {v}")


def run_planner_bench(out_json: Path, quick: bool = False) -> list[dict[str, Any]]:
    """Run the benchmark, write the rows to ``out_json`` (a JSON list), print a table; returns the rows.

    ``quick``: tiny grids only (a smoke test of every solver, seconds).
    """
    sides = QUICK_SIDES if quick else SIDES
    rows: list[dict[str, Any]] = []
    for side in sides:
        layers = 12 if quick else layers_for(side)
        rows += _bench_size(side, layers, quick)
    rep_side = sides[-1] if quick else 50
    rows.append(_bench_replan(rep_side, 12 if quick else layers_for(rep_side), 5 if quick else 50))
    for side in ((12,) if quick else (50, 100)):
        layers = 12 if quick else layers_for(side)
        rows += _bench_kinematic(side, layers, 3 if quick else 5, with_pi=quick)
    k_side = 12 if quick else 50
    k_layers = 12 if quick else layers_for(50)
    n_all = _all_threads()
    for n in (n_all, 1):
        for dt in ("float64", "float32"):
            rows.append(_bench_replan(k_side, k_layers, 5 if quick else 20, model="kinematic", threads=n,
                                      value_dtype=dt))
    rows.append(_bench_replan(k_side, k_layers, 5 if quick else 20, model="kinematic", reuse=True))
    for tail, n in ((False, n_all), (True, n_all), (True, 1)):
        rows.append(_bench_replan(k_side, k_layers, 5 if quick else 20, model="kinematic", static_target=True,
                                  tail=tail, threads=n))
    summary = _summary(rows)
    _print_table(rows, summary)
    out = Path(out_json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1) + "\n")
    return rows
