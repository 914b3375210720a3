"""The planner as the closed loop and the CLI use it: occupancy -> MDP solve -> path extraction.

:class:`Planner` is built once per scenario (static occupancy, cost-to-go cache, solver buffers) and
:meth:`Planner.plan` replans from the current measured state. All settings come from ``scenario.planner`` and
``scenario.grid`` (the CLI overrides them with :func:`uavcosim.scenario.replace` before building).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uavcosim.errors import PlannerInputError
from uavcosim.planner.backtrack import PlanStatus, extract_path
from uavcosim.planner.intruders import MIN_TURN_RATE_RPS
from uavcosim.planner.kinematic import (
    FLOAT32_REACH_FRACTION,
    KinematicModel,
    TailSolver,
    _shortest_times,
    extract_kinematic,
    float32_reach_layers,
    kinematic_terminal_values,
    solve_kinematic,
    static_masks,
    warm_threaded_kernel,
)
from uavcosim.planner.mdp import (
    Model,
    heading_to_action,
    solve_fast,
    terminal_values,
)
from uavcosim.planner.occupancy import (
    TRACKING_ALLOWANCE_M,
    build_occupancy,
    cell_centre,
    cell_of,
    forbidden_margin_m,
    intruder_disc_radius_m,
    static_blocked,
)
from uavcosim.planner.pose_search import inflate_rects, intruder_tracks, search_path
from uavcosim.planner.primitives import build_primitives, min_turn_radius_m
from uavcosim.planner.solvers import solver_for
from uavcosim.scenario import PlannerModel, Scenario, TerminalValue, ValueDtype
from uavcosim.world import rect_clearance

__all__ = ["Planner", "PlanResult", "PlanStatus", "plan_scenario", "PlannerInputError"]


REUSE_MAX_S = 60.0
"""Kinematic model: the longest (s) a solution serves later plans before it is solved again (its horizon shrinks
by the offset: 120 s becomes 60 s at worst; a reused solution whose path runs out of layers before the target is
solved afresh at once)."""
REUSE_POSITION_TOL_M = 1.0
"""Kinematic model: how far (m) an intruder or the target may be from where the solved MDP predicted it."""
REUSE_VELOCITY_TOL_MPS = 0.1
"""Kinematic model: how far (m/s) an intruder's or the target's velocity may differ from the solved MDP's."""
TERMINAL_CAPTURE_FRACTION = 0.5
"""Kinematic model: a reaching plan's curve is kept as it is when it passes within this fraction of the capture
radius of the target; otherwise its end is searched again into that disc (:meth:`Planner._terminal_search`). The
other half is the room for the reference's and the vehicle's deviation near the end, where consecutive replans'
approaches differ (a curve 24.7 m from the target was flown 35 m from it on JSBSim, in a sustained turn)."""
CHORD_RUN_PER_OFFSET = 2.0
"""Kinematic model: a reaching plan that ends with a chord to the target leaves its curve this many metres back per
metre by which the curve misses the target (27° off the curve), and runs on straight through the target. From the
curve's closest point the chord was a sideways step (the curve's closest point lies square to the target), which
the paper's reference (Sec. 3.4, a heading transition at each waypoint) could not fly: with the chord's point kept
(session 20), Case 1 on that reference timed out. At 5 (11°) the standard campaign's encounter 1899 chose another
connector's plan on the changed arrival times and came within 23.8 m of its intruder (74.3 m at 0, 1 and 2)."""
TERMINAL_SEARCH_LEAD_RADII = 1.5
"""Kinematic model: a reaching plan that misses the capture disc is searched again from this many minimum turn
radii of path before its closest approach to the target (room for a turn of about 90 degrees)."""
TERMINAL_SEARCH_WITHIN_S = 12.0
"""Only a plan whose closest approach to the target is at most this far ahead (s) is searched again there: a
replan's reference (10 s long) never reaches a later end, and later replans search it once it is near (Case 3 spent
107 ms in searches of ends 40-67 s ahead; at 25 s the local minimum made 24 searches, at 12 s six)."""
TERMINAL_SEARCH_FROM_S = 1.0
"""...and at least this far (s): a closest approach nearer than that is being flown (Case 3 spent 100 ms in searches
from closest approaches 0 s ahead, every one in vain)."""
TERMINAL_SEARCH_RADIUS_FACTOR = 1.05
"""The turn radius (in minimum turn radii) of that search: the connectors' tighter one."""
TERMINAL_SEARCH_HORIZON_S = 40.0
"""How far ahead (s) that search checks the predicted intruders; ``TERMINAL_SEARCH_DT_S`` their spacing (s)."""
TERMINAL_SEARCH_DT_S = 0.25
TERMINAL_SEARCH_HEADINGS = (72, 48)
"""Heading bins of that search, and of a coarser one tried when the first runs out of budget."""
TERMINAL_SEARCH_BUDGET = 20_000
"""Most poses that search expands (a few milliseconds; its nodes take at most 2.4 MB); beyond, the plan ends with a
chord to the target."""
TERMINAL_SEARCH_MAX_BINS = 1_000_000
"""Most bins of that search's table (4 MB; a box of 2 R round its start and the target, binned more coarsely when
it does not fit)."""


@dataclass(frozen=True, eq=False)
class PlanResult:
    """One plan.

    ``grid_path``: [(i, j, t)] from the start cell at layer 0 (t = step index; t > horizon means the path was
    continued beyond the last layer with the terminal value as heuristic). ``waypoints_m`` (N, 2): the cell
    centres of the path, the start cell's centre first. ``times_s`` (N,): absolute times of the waypoints.
    """

    grid_path: list[tuple[int, int, int]]
    waypoints_m: np.ndarray
    times_s: np.ndarray
    reached_target: bool
    status: PlanStatus
    solve_ms: float
    total_ms: float
    occupancy_ms: float
    extract_ms: float
    t_s: float
    start_action: int
    policy0: np.ndarray            # (nx, ny) int8: optimal action at layer 0 (Fig. 7b)
    value0: np.ndarray             # (nx, ny): V at layer 0 (float64; the kinematic model's precision, float32 or 64)
    static_blocked: np.ndarray     # (nx, ny) bool: inflated forbidden rectangles
    blocked: np.ndarray            # (T+1, nx, ny) bool
    intruder_tracks_m: np.ndarray  # (T+1, M, 2) predicted intruder positions per layer: lines, then arcs
    target_track_m: np.ndarray     # (T+1, 2) predicted target position per layer
    target_cells: np.ndarray       # (T+1, 2) target cell per layer (-1 off the grid)
    expansions: int
    revisited: bool
    settings: dict[str, Any] = field(default_factory=dict)
    reused_solution: bool = False  # the MDP was the previous plan's (same blocked layers and target): not re-solved
    headings: np.ndarray | None = None   # kinematic model: heading index (k * 45 deg) at each grid_path landing
    primitives: np.ndarray | None = None  # kinematic model: primitive index (primitives.PRIM_NAMES) of each step
    landing_times_s: np.ndarray | None = None  # kinematic model: true absolute time (s) of each grid_path landing

    @property
    def message(self) -> str:
        """One line for people: what happened."""
        return {
            PlanStatus.REACHED: f"reached the target in {len(self.grid_path) - 1} steps",
            PlanStatus.OSCILLATION: "greedy rollout oscillates (revisits cells) without reaching the target",
            PlanStatus.STALL: "greedy rollout stalls: the policy drives into a blocked cell",
            PlanStatus.NO_ADMISSIBLE_PATH: "no admissible path (heading continuity, free cells, no revisits)",
            PlanStatus.HORIZON: "admissible path ends at the step limit short of the target",
            PlanStatus.OFF_GRID: "the vehicle is outside the planner grid: no plan",
        }[self.status]


class Planner:
    """Replanning MDP planner for one scenario (paper Sec. 3). Static parts are computed here once."""

    def __init__(self, scenario: Scenario, tail_solve: bool = True):
        """``tail_solve`` False: the kinematic model solves every layer afresh (:func:`solve_kinematic`) instead of
        reusing the intruder-free layers (:class:`~uavcosim.planner.kinematic.TailSolver`); the same values bit for
        bit, slower (for the tests and the benchmark)."""
        self.scenario = scenario
        sp = scenario.planner
        self.spec = sp
        self.nx, self.ny = scenario.grid.size
        self.cell_m = scenario.grid.cell_m
        self.n_layers = sp.horizon_steps + 1
        self.kinematic = sp.model is PlannerModel.KINEMATIC
        if self.kinematic:
            # primitives turn on radii >= R_min and the reference follows them: no corner to inflate for
            self.margin_m = TRACKING_ALLOWANCE_M
            self.r_min_m = min_turn_radius_m(scenario.uav.speed_mps,
                                             math.radians(scenario.controller.reference_max_roll_deg))
            self.prims = build_primitives(self.cell_m, scenario.uav.speed_mps, sp.step_s, self.r_min_m)
        else:
            self.margin_m = forbidden_margin_m(scenario)
        self.static = static_blocked(scenario.forbidden, self.nx, self.ny, self.cell_m, self.margin_m)
        if self.kinematic:
            self._free_target_cell(scenario)
        self._static_mask = static_masks(self.static, self.prims) if self.kinematic else None
        self._kin_last: dict[str, Any] | None = None   # the last kinematic solve and the world it predicted
        self._terminal_cache: dict[tuple[int, int], np.ndarray] = {}
        self._buffers = None if self.kinematic else (np.empty((self.n_layers, self.nx, self.ny)),
                                                     np.empty((sp.horizon_steps, self.nx, self.ny), dtype=np.int8))
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray, Any] | None = None  # (blocked, target_ij, terminal, sol)
        self.layout = "lattice" if self.kinematic else "grid-heading" if sp.heading_in_state else "grid"
        self.solver_used, self._solver = solver_for(self.layout, sp.solver.value)
        self._tail: TailSolver | None = None
        if self.kinematic and self.solver_used == "fast" and tail_solve:
            # one kept value array; its layers above the intruders are the static world's (exact, see TailSolver)
            tail = self._tail = TailSolver()
            # bound to the solver, not to self: a closure over self made every planner a reference cycle, whose
            # value arrays only the cyclic collector freed (a campaign worker grew by 40 MB/s, to gigabytes)
            self._solver = lambda model, buffers: tail.solve(model)
        _warm_up()
        if self.kinematic:
            for dt in (("float32", "float64") if sp.value_dtype is ValueDtype.AUTO else (sp.value_dtype.value,)):
                _warm_up_kinematic(self.prims, dt)

    def _free_target_cell(self, scenario: Scenario) -> None:
        """A static target outside every forbidden rectangle keeps its cell free, though the cell overlaps a
        rectangle's margin: otherwise the MDP's target cell is an obstacle, the target can never be reached and
        the run orbits until it times out (found by the random sweep: a target 14 m below a block; and one 4.2 m
        from a block's corner, inside the margin, whose capture disc of 30 m is mostly free). Every sweep that
        enters the cell ends there (the target's reward), from a free neighbour; the end of a reaching plan is
        searched clear of the margin (:meth:`_terminal_search`)."""
        tx, ty = scenario.target.position_m
        if scenario.target.velocity_mps != (0.0, 0.0) or not scenario.forbidden:
            return
        if float(np.min(rect_clearance(scenario.forbidden, np.array([[tx, ty]])))) <= 0.0:
            return
        i, j = cell_of(np.array([tx, ty]), self.cell_m)
        if 0 <= i < self.nx and 0 <= j < self.ny:
            self.static[i, j] = False

    def _solve(self, model: Model) -> tuple[Any, bool]:
        """The model's solution, reusing the previous one when the model is the same.

        The time-expanded MDP depends only on the blocked layers, the target's cell per layer and the terminal
        value, not on where the vehicle is: in a static world (no intruders, a still target) every replan poses
        the same MDP, so it is solved once and only the path is extracted again. Exact, not an approximation.
        """
        last = self._last
        if (last is not None and last[2] is model.terminal and np.array_equal(last[1], model.target_ij)
                and np.array_equal(last[0], model.blocked)):
            return last[3], True
        sol = self._solver(model, self._buffers)
        self._last = (model.blocked, model.target_ij, model.terminal, sol)
        return sol, False

    def settings(self) -> dict[str, Any]:
        sp = self.spec
        return {
            "solver": sp.solver.value, "terminal_value": sp.terminal_value.value,
            "backtracking": sp.backtracking, "heading_in_state": sp.heading_in_state,
            "discount": sp.discount, "p_forward": sp.p_forward, "reward_target": sp.reward_target,
            "reward_obstacle": sp.reward_obstacle, "reward_step": sp.reward_step,
            "safety_distance_m": sp.safety_distance_m, "horizon_steps": sp.horizon_steps, "step_s": sp.step_s,
            "cell_m": self.cell_m, "grid_size": [self.nx, self.ny], "forbidden_margin_m": self.margin_m,
            "intruder_radius_m": intruder_disc_radius_m(sp.safety_distance_m, self.cell_m),
            # heading_in_state has only the fast variant (policy iteration is not offered for it)
            "solver_used": ("kinematic-" + self.solver_used if self.kinematic else
                            "fast-heading" if sp.heading_in_state else self.solver_used),
            "model": sp.model.value,
            **({"r_min_m": self.r_min_m, "headings": self.prims.n_headings, "value_dtype": sp.value_dtype.value}
               if self.kinematic else {}),
        }

    def _terminal(self, target_ij: tuple[int, int]) -> np.ndarray:
        sp = self.spec
        if sp.terminal_value is TerminalValue.ZERO:
            key = (-2, -2)
        else:
            key = (int(target_ij[0]), int(target_ij[1]))
        tv = self._terminal_cache.get(key)
        if tv is None and self.kinematic:
            axis_layers = self.cell_m / (self.scenario.uav.speed_mps * sp.step_s)
            tv = kinematic_terminal_values(sp.terminal_value, self.static, target_ij, sp.reward_target,
                                           sp.discount, axis_layers)
        if tv is None:
            tv = terminal_values(sp.terminal_value, self.static, target_ij, sp.reward_target, sp.discount)
            if len(self._terminal_cache) > 256:
                self._terminal_cache.clear()
            self._terminal_cache[key] = tv
        return tv

    def plan(self, t_s: float, uav_xy: np.ndarray, uav_heading_rad: float, intr_pos: np.ndarray,
             intr_vel: np.ndarray, target_xy: np.ndarray, target_vel: np.ndarray,
             avoid: np.ndarray | None = None, intr_turn_rps: np.ndarray | None = None) -> PlanResult:
        """Plan from the current measured state at time ``t_s`` (s); positions m, velocities m/s, heading rad.

        Args:
            avoid: optional (nx, ny) bool, cells to treat as blocked in this plan only (the caller's repair of a
                plan its vehicle could not fly); the start cell is never blocked by it.
            intr_turn_rps: optional (K,) estimated intruder turn rates (rad/s); the kinematic model then also
                keeps clear of each turning intruder's arc (the paper model predicts straight lines only).

        Returns:
            The :class:`PlanResult`.

        Raises:
            PlannerInputError: a non-finite UAV position.
        """
        t0 = time.perf_counter()
        sp = self.spec
        xy = np.asarray(uav_xy, dtype=float).reshape(2)
        if not np.all(np.isfinite(xy)):
            raise PlannerInputError(f"UAV position {list(xy)} m is not finite")
        start = cell_of(xy, self.cell_m)
        if not (0 <= start[0] < self.nx and 0 <= start[1] < self.ny):
            return self._off_grid(t_s, xy, uav_heading_rad, t0)
        static = self.static
        if avoid is not None:
            static = self.static | np.asarray(avoid, dtype=bool).reshape(self.nx, self.ny)
            static[start[0], start[1]] = self.static[start[0], start[1]]
        if self.kinematic:
            omega = (np.zeros(len(np.asarray(intr_pos).reshape(-1, 2))) if intr_turn_rps is None
                     else np.asarray(intr_turn_rps, dtype=float).reshape(-1))
            return self._plan_kinematic(t_s, start, uav_heading_rad, static, np.asarray(intr_pos, dtype=float),
                                        np.asarray(intr_vel, dtype=float), np.asarray(target_xy, dtype=float),
                                        np.asarray(target_vel, dtype=float), t0, omega)
        occ = build_occupancy(static, self.n_layers, sp.step_s, self.cell_m,
                              np.asarray(intr_pos, dtype=float).reshape(-1, 2),
                              np.asarray(intr_vel, dtype=float).reshape(-1, 2), sp.safety_distance_m,
                              target_xy, target_vel)
        t_last = occ.target_ij[-1]
        if t_last[0] < 0:   # the target leaves the grid within the horizon: aim the terminal value at its last cell
            on = np.flatnonzero(occ.target_ij[:, 0] >= 0)
            t_last = occ.target_ij[on[-1]] if on.size else t_last
        terminal = self._terminal((int(t_last[0]), int(t_last[1])))
        model = Model.from_spec(occ.blocked, occ.target_ij, terminal, sp)
        t1 = time.perf_counter()
        a0 = heading_to_action(uav_heading_rad)
        sol, reused = self._solve(model)
        t2 = time.perf_counter()
        ext = extract_path(model, sol.value, sol.policy, (int(start[0]), int(start[1])), a0, sp.backtracking,
                           heading_in_state=sp.heading_in_state)
        if sp.heading_in_state:
            value0, policy0 = sol.value[0, a0].copy(), sol.policy[0, a0].copy()
        else:
            value0, policy0 = sol.value[0].copy(), sol.policy[0].copy()
        t3 = time.perf_counter()
        n = len(ext.cells)
        grid_path = [(int(ext.cells[k, 0]), int(ext.cells[k, 1]), k) for k in range(n)]
        waypoints = cell_centre(ext.cells, self.cell_m)
        return PlanResult(
            grid_path=grid_path, waypoints_m=waypoints, times_s=t_s + np.arange(n) * sp.step_s,
            reached_target=ext.reached, status=ext.status, solve_ms=(t2 - t1) * 1e3,
            total_ms=(time.perf_counter() - t0) * 1e3, occupancy_ms=(t1 - t0) * 1e3, extract_ms=(t3 - t2) * 1e3,
            t_s=float(t_s), start_action=a0, policy0=policy0, value0=value0, static_blocked=self.static,
            blocked=occ.blocked, intruder_tracks_m=occ.intruder_xy, target_track_m=occ.target_xy,
            target_cells=occ.target_ij, expansions=ext.expansions, revisited=ext.revisited,
            settings=self.settings(), reused_solution=reused)


    def value_dtype(self, static: np.ndarray, start_ij: tuple[int, int] | None, target_ij: tuple[int, int]) -> str:
        """The precision of a kinematic solve (``planner.value_dtype``): as set; for ``"auto"``, float32 when the
        shortest flight time from ``start_ij`` to the target's cell ``target_ij`` over the free cells of ``static``
        is at most :data:`~uavcosim.planner.kinematic.FLOAT32_REACH_FRACTION` of float32's reach
        (:func:`~uavcosim.planner.kinematic.float32_reach_layers`), float64 otherwise (no start, a start off the
        grid or cut off from the target, a target off the grid)."""
        sp = self.spec
        if sp.value_dtype is not ValueDtype.AUTO:
            return sp.value_dtype.value
        if start_ij is None or target_ij[0] < 0:
            return "float64"
        i, j = int(start_ij[0]), int(start_ij[1])
        if not (0 <= i < self.nx and 0 <= j < self.ny):
            return "float64"
        axis_layers = self.cell_m / (self.scenario.uav.speed_mps * sp.step_s)
        d = _shortest_times(np.ascontiguousarray(~np.asarray(static, dtype=bool)), int(target_ij[0]),
                            int(target_ij[1]), float(axis_layers))[i, j]
        reach = float32_reach_layers(sp.reward_target, sp.reward_step, sp.discount)
        return "float32" if d <= FLOAT32_REACH_FRACTION * reach else "float64"

    def _kinematic_world(self, t_s: float, static: np.ndarray, intr_pos: np.ndarray, intr_vel: np.ndarray,
                         target_xy: np.ndarray, target_vel: np.ndarray, omega: np.ndarray,
                         start_ij: tuple[int, int] | None = None) -> tuple:
        """(occupancy, model) of the kinematic MDP for a plan starting at ``t_s`` from the cell ``start_ij`` (which
        decides the precision when ``planner.value_dtype = "auto"``: :meth:`value_dtype`)."""
        sp = self.spec
        occ = build_occupancy(static, self.n_layers, sp.step_s, self.cell_m, intr_pos.reshape(-1, 2),
                              intr_vel.reshape(-1, 2), sp.safety_distance_m, target_xy, target_vel,
                              intr_turn_rps=omega)
        t_last = occ.target_ij[-1]
        if t_last[0] < 0:
            on = np.flatnonzero(occ.target_ij[:, 0] >= 0)
            t_last = occ.target_ij[on[-1]] if on.size else t_last
        terminal = self._terminal((int(t_last[0]), int(t_last[1])))
        smask = self._static_mask if static is self.static else static_masks(static, self.prims)
        dtype = self.value_dtype(static, start_ij, (int(t_last[0]), int(t_last[1])))
        return occ, KinematicModel.from_spec(occ.blocked, static, occ.target_ij, terminal, self.prims, sp,
                                             static_mask=smask, value_dtype=dtype)

    def _still_valid(self, t_s: float, static: np.ndarray, intr_pos: np.ndarray, intr_vel: np.ndarray,
                     target_xy: np.ndarray, target_vel: np.ndarray, omega: np.ndarray) -> float | None:
        """The layer offset at which the last kinematic solution can serve a plan starting at ``t_s``, or None.

        A solution is the value of the time-expanded MDP from its solve time on; a plan that starts later is a
        sub-problem of the same DAG as long as the world evolves as that MDP predicted: the same static cells,
        every intruder and the target where their constant-velocity prediction put them (within
        :data:`REUSE_POSITION_TOL_M` and :data:`REUSE_VELOCITY_TOL_MPS`), and no more than
        :data:`REUSE_MAX_S` later (the horizon shrinks by the offset); never while an intruder turns (its arc moves
        with every new estimate). Then only the path is extracted again."""
        k = self._kin_last
        if k is None or k["static"] is not static or np.any(np.abs(omega) > MIN_TURN_RATE_RPS):
            return None
        dt = t_s - k["t_s"]
        if not (0.0 <= dt <= REUSE_MAX_S) or intr_pos.shape != k["intr_pos"].shape:
            return None
        pred = k["intr_pos"] + dt * k["intr_vel"]
        tpred = k["target_xy"] + dt * k["target_vel"]
        if (np.any(np.abs(pred - intr_pos) > REUSE_POSITION_TOL_M)
                or np.any(np.abs(k["intr_vel"] - intr_vel) > REUSE_VELOCITY_TOL_MPS)
                or np.any(np.abs(tpred - target_xy) > REUSE_POSITION_TOL_M)
                or np.any(np.abs(k["target_vel"] - target_vel) > REUSE_VELOCITY_TOL_MPS)):
            return None
        return dt / self.spec.step_s

    def _solve_afresh(self, t_s: float, static: np.ndarray, intr_pos: np.ndarray, intr_vel: np.ndarray,
                      target_xy: np.ndarray, target_vel: np.ndarray, omega: np.ndarray,
                      start_ij: tuple[int, int] | None = None) -> tuple:
        """Solve the kinematic MDP of the world at ``t_s`` for a plan from ``start_ij`` and keep it for reuse:
        (occ, model, sol, reused, the time the solve started)."""
        occ, model = self._kinematic_world(t_s, static, intr_pos, intr_vel, target_xy, target_vel, omega,
                                           start_ij)
        t1 = time.perf_counter()
        sol, reused = self._solve(model)
        self._kin_last = {"t_s": float(t_s), "static": static, "intr_pos": intr_pos.copy(),
                          "intr_vel": intr_vel.copy(), "target_xy": target_xy.copy(),
                          "target_vel": target_vel.copy(), "occ": occ, "model": model, "sol": sol}
        return occ, model, sol, reused, t1

    def _terminal_search(self, pts: np.ndarray, tms: np.ndarray, m: int, target_xy: np.ndarray,
                         intr_pos: np.ndarray, intr_vel: np.ndarray, omega: np.ndarray):
        """A reaching plan whose curve misses the capture disc (the MDP captures the target's cell, whose corner
        can be 21 m from the target): the plan's last :data:`TERMINAL_SEARCH_LEAD_RADII` minimum turn radii before
        its closest approach (index ``m``) replaced by the shortest bank-limited path into the disc, less the
        tracking allowance (:func:`~uavcosim.planner.pose_search.search_path`, clear of the inflated rectangles and
        of the predicted intruders at the times it passes), and on straight. Returns (points, times from the plan's
        start) or None when no such path is found (the caller then ends the plan with a chord to the target)."""
        sc = self.scenario
        v = sc.uav.speed_mps
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        j = int(np.searchsorted(s, s[m] - TERMINAL_SEARCH_LEAD_RADII * self.r_min_m, side="right")) - 1
        j = min(max(j, 0), max(m - 1, 0))
        if j + 1 >= len(pts):
            return None
        d = pts[j + 1] - pts[j]
        rects = inflate_rects(sc.forbidden, self.margin_m)
        tracks = intruder_tracks(intr_pos, intr_vel, omega,
                                 tms[j] + np.arange(0.0, TERMINAL_SEARCH_HORIZON_S + 1e-9, TERMINAL_SEARCH_DT_S))
        cap = TERMINAL_CAPTURE_FRACTION * sc.target.capture_radius_m
        radius = TERMINAL_SEARCH_RADIUS_FACTOR * self.r_min_m
        box = 2.0 * radius   # room round the start and the target for a full turn either way
        bounds = (max(0.0, min(pts[j][0], target_xy[0]) - box), max(0.0, min(pts[j][1], target_xy[1]) - box),
                  min(self.nx * self.cell_m, max(pts[j][0], target_xy[0]) + box),
                  min(self.ny * self.cell_m, max(pts[j][1], target_xy[1]) + box))
        for headings in TERMINAL_SEARCH_HEADINGS:   # the coarser only where the finer ran out of budget
            got = search_path(pts[j], math.atan2(d[1], d[0]), target_xy, cap, radius, rects, bounds, speed_mps=v,
                              tracks_m=tracks, track_dt_s=TERMINAL_SEARCH_DT_S,
                              safety_m=intruder_disc_radius_m(sc.planner.safety_distance_m, self.cell_m),
                              headings=headings, bins_per_step=3.0,
                              max_bins=TERMINAL_SEARCH_MAX_BINS, budget=TERMINAL_SEARCH_BUDGET)
            if got.found or not got.exhausted:
                break
        if not got.found or len(got.points_m) < 2:
            return None
        tail = got.points_m
        u = tail[-1] - tail[-2]
        u = u / max(float(np.hypot(*u)), 1e-9)
        tail = np.vstack([tail, tail[-1] + 60.0 * u])
        st = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(tail, axis=0).T))])
        return np.vstack([pts[:j], tail]), np.concatenate([tms[:j], tms[j] + st / v])

    def _plan_kinematic(self, t_s: float, start: np.ndarray, heading_rad: float, static: np.ndarray,
                        intr_pos: np.ndarray, intr_vel: np.ndarray, target_xy: np.ndarray, target_vel: np.ndarray,
                        t0: float, omega: np.ndarray) -> PlanResult:
        """Solve the kinematic MDP (or reuse the last solution, :meth:`_still_valid`) and roll it out on the true
        clock (:mod:`uavcosim.planner.kinematic`)."""
        sp = self.spec
        intr_pos, intr_vel = intr_pos.reshape(-1, 2), intr_vel.reshape(-1, 2)
        tau0 = self._still_valid(t_s, static, intr_pos, intr_vel, target_xy, target_vel, omega)
        world = (t_s, static, intr_pos, intr_vel, target_xy, target_vel, omega)
        start_ij = (int(start[0]), int(start[1]))
        if tau0 is None:
            occ, model, sol, reused, t1 = self._solve_afresh(*world, start_ij)
            tau0 = 0.0
        else:
            k = self._kin_last
            occ, model, sol, reused = k["occ"], k["model"], k["sol"], True
            t1 = time.perf_counter()
        t2 = time.perf_counter()
        h0 = heading_to_action(heading_rad)
        path = extract_kinematic(model, sol.value, (int(start[0]), int(start[1])), h0, sp.backtracking, tau0=tau0)
        if reused and tau0 > 0.0 and path.status is PlanStatus.HORIZON:
            # the shortened horizon of a reused solution is what stopped the path: solve afresh
            occ, model, sol, reused, t1 = self._solve_afresh(*world, start_ij)
            tau0 = 0.0
            t2 = time.perf_counter()
            path = extract_kinematic(model, sol.value, (int(start[0]), int(start[1])), h0, sp.backtracking)
        t3 = time.perf_counter()
        layers = np.rint(path.tau_layers).astype(int)
        grid_path = [(int(c[0]), int(c[1]), int(k)) for c, k in zip(path.cells, layers, strict=True)]
        pts, tms = path.points_m, path.times_s
        chord_at = None   # index of the target point a chord ends the plan at (kept by the thinning below)
        if path.reached:
            # the MDP captures the target's cell; the run captures within capture_radius_m of the target itself,
            # which may sit on a cell corner: end the plan with a chord through the target, leaving the curve
            # before its closest approach (CHORD_RUN_PER_OFFSET) and running on straight past the target, where the
            # reference's straight extension goes -- unless the curve itself passes within half the capture radius
            # (then the curve is kept and runs on straight along its last tangent) or the terminal search finds a
            # path into that half
            txy = target_xy[None, :] + tms[:, None] * target_vel[None, :]
            dist = np.hypot(*(pts - txy).T)
            m = int(np.argmin(dist))
            v = self.scenario.uav.speed_mps
            if dist[m] <= TERMINAL_CAPTURE_FRACTION * self.scenario.target.capture_radius_m:
                u = pts[-1] - pts[-2]
                u = u / max(float(np.hypot(*u)), 1e-9)
                pts = np.vstack([pts, pts[-1] + 60.0 * u])
                tms = np.concatenate([tms, [tms[-1] + 60.0 / v]])
            elif (TERMINAL_SEARCH_FROM_S <= tms[m] <= TERMINAL_SEARCH_WITHIN_S
                  and (tail := self._terminal_search(pts, tms, m, txy[m], intr_pos, intr_vel, omega)) is not None):
                pts, tms = tail
            else:   # a chord to the target from CHORD_RUN_PER_OFFSET times its offset back along the curve
                off = float(dist[m])
                s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts[:m + 1], axis=0).T))])
                j = min(max(int(np.searchsorted(s, s[m] - CHORD_RUN_PER_OFFSET * off, side="right")) - 1, 0), m)
                tgt = txy[m] + target_vel * (off / v)
                u = tgt - pts[j]
                u = u / max(float(np.hypot(*u)), 1e-9)
                t_tgt = tms[j] + math.hypot(*(tgt - pts[j])) / v
                pts = np.vstack([pts[:j + 1], tgt, tgt + 60.0 * u])
                tms = np.concatenate([tms[:j + 1], [t_tgt, t_tgt + 60.0 / v]])
                chord_at = j + 1
        # the dense curve, thinned to ~5 m: the reference follows it, the figures draw it; a chord's target point
        # is kept, or the polyline could miss the target (with the sideways chord of before, as far off as the
        # curve did)
        keep = np.zeros(len(tms), dtype=bool)
        keep[::5] = True
        keep[-1] = True
        if chord_at is not None:
            keep[chord_at] = True
        l0 = min(int(round(tau0)), sol.policy.shape[0] - 1)
        return PlanResult(
            grid_path=grid_path, waypoints_m=pts[keep], times_s=t_s + tms[keep],
            reached_target=path.reached, status=path.status, solve_ms=(t2 - t1) * 1e3,
            total_ms=(time.perf_counter() - t0) * 1e3, occupancy_ms=(t1 - t0) * 1e3, extract_ms=(t3 - t2) * 1e3,
            t_s=float(t_s), start_action=h0, policy0=sol.policy[l0, h0].copy(), value0=sol.value[l0, h0].copy(),
            static_blocked=self.static, blocked=occ.blocked, intruder_tracks_m=occ.intruder_xy,
            target_track_m=occ.target_xy, target_cells=occ.target_ij, expansions=path.expansions, revisited=False,
            settings=self.settings(), reused_solution=reused, headings=path.headings, primitives=path.prims,
            landing_times_s=t_s + path.tau_layers * sp.step_s)

    def _off_grid(self, t_s: float, xy: np.ndarray, heading_rad: float, t0: float) -> PlanResult:
        """The vehicle left the grid (it may, in closed loop): no plan; the caller holds its heading."""
        T = self.spec.horizon_steps
        empty = np.zeros((self.nx, self.ny))
        return PlanResult(
            grid_path=[], waypoints_m=xy.reshape(1, 2).copy(), times_s=np.array([float(t_s)]), reached_target=False,
            status=PlanStatus.OFF_GRID, solve_ms=0.0, total_ms=(time.perf_counter() - t0) * 1e3, occupancy_ms=0.0,
            extract_ms=0.0, t_s=float(t_s), start_action=heading_to_action(heading_rad),
            policy0=empty.astype(np.int8), value0=empty, static_blocked=self.static,
            blocked=np.broadcast_to(self.static, (T + 1, self.nx, self.ny)), intruder_tracks_m=np.zeros((T + 1, 0, 2)),
            target_track_m=np.zeros((T + 1, 2)), target_cells=np.full((T + 1, 2), -1), expansions=0, revisited=False,
            settings=self.settings())


def _warm_up() -> None:
    """Load (or compile) the numba kernels on a tiny problem so that plan timings measure the work only."""
    blocked = np.zeros((3, 3, 3), dtype=bool)
    tij = np.full((3, 2), 2, dtype=np.int64)
    model = Model(blocked, tij, np.zeros((3, 3)))
    sol = solve_fast(model)
    for bt in (True, False):
        extract_path(model, sol.value, sol.policy, (0, 0), 0, bt)
    build_occupancy(blocked[0], 3, 1.0, 1.0, np.zeros((1, 2)), np.zeros((1, 2)), 1.0, np.zeros(2), np.zeros(2))
    terminal_values(TerminalValue.COST_TO_GO, blocked[0], (1, 1), 1.0, 0.5)


def _warm_up_kinematic(prims, value_dtype: str = "float64") -> None:
    """Load (or compile) the kinematic model's numba kernels, for values in ``value_dtype``, on a tiny problem,
    outside the plan timings."""
    n, T = 16, 4
    blocked = np.zeros((T + 1, n, n), dtype=bool)
    blocked[2, 8, 8] = True
    static = np.zeros((n, n), dtype=bool)
    model = KinematicModel(blocked, static, np.full((T + 1, 2), 12, dtype=np.int64), np.zeros((n, n)), prims,
                           value_dtype=value_dtype)
    warm_threaded_kernel(model)
    sol = solve_kinematic(model)
    extract_kinematic(model, sol.value, (2, 8), 0, True)


def plan_scenario(scenario: Scenario) -> PlanResult:
    """Plan once from the scenario's start at t = 0 with the intruders' and the target's initial states."""
    intr_pos = np.array([it.position_m for it in scenario.intruders], dtype=float).reshape(-1, 2)
    intr_vel = np.array([it.velocity_mps for it in scenario.intruders], dtype=float).reshape(-1, 2)
    return Planner(scenario).plan(0.0, np.asarray(scenario.uav.position_m), math.radians(scenario.uav.heading_deg),
                                  intr_pos, intr_vel, np.asarray(scenario.target.position_m),
                                  np.asarray(scenario.target.velocity_mps))
