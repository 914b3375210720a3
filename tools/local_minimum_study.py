#!/usr/bin/env python3
"""The local minimum of Fig. 13, honestly (issue 14, item 5): when does the plain rollout of the paper's MDP fail?

    python tools/local_minimum_study.py            # every table (markdown), about 7 s
    python tools/local_minimum_study.py --no-loop  # without the closed-loop table

"Plain rollout" = ``extract_path(..., backtracking=False)``: follow pi(cell, n) from the policy table for n < T
(argmax ties go to the lowest action index, 0 = +x), then, beyond the horizon, the argmax of Q computed from the
terminal value V_T with exact ties broken by the Euclidean distance to the target; it stops at the target, in a
blocked cell, or at the first revisit beyond T ("oscillation"). Everything is the paper's formulation
(``planner.model = "paper"``, the PlannerSpec defaults: Table 1 rewards +20 / -20 / -1e-10, discount 0.6,
p_forward 0.9) with the three terminal values and a range of horizons.

Tables:

1. ``local_minimum.toml`` planned once from the start, plain rollout and backtracking, horizons x terminal values.
2. The values along the plain rollout (zero terminal value): blind (equal, bit for bit, to the values of the same
   MDP without a target) and tied where it fails; strictly increasing where it reaches.
3. ``local_minimum.toml`` rotated: which way the argmax ties go decides the zero-terminal failure.
4. A sweep of U-shaped pockets (depth, opening, start inside / at the mouth / in front, target behind, four
   rotations): plain-rollout failures by the horizon's margin over the shortest detour, T - d*.
5. ``tests/data/local_minimum_trap.toml``: a deep pocket that fails over a range of horizons and two terminal
   values.
6. float64: in an empty world a target more than ~122 moves away is invisible at any horizon and any terminal value.
7. Closed loop on the simplified plant for a few cells of tables 1 and 5.
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from collections import Counter
from pathlib import Path

import numpy as np

from uavcosim.planner.api import Planner, plan_scenario
from uavcosim.planner.backtrack import extract_path
from uavcosim.planner.mdp import Model, bfs_steps, heading_to_action, q_values, solve_fast, terminal_values
from uavcosim.scenario import PlannerSpec, TerminalValue, load_scenario, replace

ROOT = Path(__file__).resolve().parents[1]
LOCAL_MINIMUM = ROOT / "uavcosim" / "scenarios" / "local_minimum.toml"
TRAP = ROOT / "tests" / "data" / "local_minimum_trap.toml"
HORIZONS = (10, 20, 28, 29, 30, 40, 60, 80, 120)
TRAP_HORIZONS = (20, 30, 40, 60, 80, 85, 86, 89, 100, 120)
TVS = (TerminalValue.ZERO, TerminalValue.EUCLIDEAN, TerminalValue.COST_TO_GO)
SPEC = PlannerSpec()          # the paper's rewards, discount and p_forward (Table 1, Sec. 3.2)
ROTATIONS = ("+x", "-x", "+y", "-y")
MARGINS = (-5, -3, -1, 0, 1, 2, 3, 4, 5, 8, 12, 20)


# --------------------------------------------------------------------------- planner alone


def scenario(path: Path, T: int, tv: TerminalValue, backtracking: bool):
    """The scenario at ``path`` planned by the paper's grid MDP with horizon T, terminal value tv."""
    return replace(load_scenario(path), **{"planner.model": "paper", "planner.horizon_steps": T,
                                           "planner.terminal_value": tv, "planner.backtracking": backtracking})


def cell_text(res) -> str:
    """'reached 29' / 'oscillation 21': the status and the path's length in steps."""
    return f"{res.status.value} {len(res.grid_path) - 1}"


def static_world(path: Path) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """(inflated static grid, start cell, target cell) of a scenario file, as the paper-model planner sees them."""
    sc = replace(load_scenario(path), **{"planner.model": "paper"})
    p = Planner(sc)
    cell = sc.grid.cell_m
    s = tuple(int(v // cell) for v in sc.uav.position_m)
    t = tuple(int(v // cell) for v in sc.target.position_m)
    return p.static.copy(), s, t


def mdp_run(static: np.ndarray, s: tuple[int, int], t: tuple[int, int], T: int, tv: TerminalValue,
            backtracking: bool, a0: int | None = None):
    """Solve the static-world MDP (paper's rewards) with horizon T and extract the path from ``s``.

    Returns (model, solution, extraction). ``a0``: start heading as an action (default: toward the target).
    """
    nx, ny = static.shape
    blocked = np.broadcast_to(static, (T + 1, nx, ny)).copy()
    tij = np.tile(np.asarray(t, dtype=np.int64), (T + 1, 1))
    model = Model.from_spec(blocked, tij, terminal_values(tv, static, t, SPEC.reward_target, SPEC.discount), SPEC)
    sol = solve_fast(model)
    if a0 is None:
        a0 = heading_to_action(math.atan2(t[1] - s[1], t[0] - s[0]))
    return model, sol, extract_path(model, sol.value, sol.policy, s, a0, backtracking)


def blind_values(model: Model) -> np.ndarray:
    """V of the same MDP without a target (every layer's target cell off the grid): the flat surface."""
    m0 = Model(model.blocked, np.full_like(model.target_ij, -1), model.terminal, model.p_forward, model.discount,
               model.reward_target, model.reward_obstacle, model.reward_step)
    return solve_fast(m0).value


def rollout_trace(model: Model, sol, ext) -> dict:
    """Along the plain rollout's steps inside the horizon (n < T): V_n(c_n), whether it equals the blind value bit for
    bit, whether all 8 Q tie exactly, and the action taken."""
    T = model.horizon
    blind = blind_values(model)
    n = min(len(ext.cells) - 1, T)
    cells = [tuple(int(v) for v in ext.cells[k]) for k in range(n)]
    v = np.array([sol.value[k][c] for k, c in enumerate(cells)])
    vb = np.array([blind[k][c] for k, c in enumerate(cells)])
    tied = np.array([np.all(q_values(model, sol.value, k, *c) == q_values(model, sol.value, k, *c)[0])
                     for k, c in enumerate(cells)])
    gain = v - vb    # the target's share of the value: 0 on a blind cell
    return {"steps": n, "value": v, "blind": v == vb, "tied": tied, "actions": np.asarray(ext.actions[:n]),
            "increasing": bool(np.all(np.diff(v) > 0)),
            "gain_increasing": bool(gain[0] > 0 and np.all(np.diff(gain) > 0))}


def rotate(static: np.ndarray, s: tuple[int, int], t: tuple[int, int], to: str):
    """The world turned so that the start-to-target direction (+x in the canonical world) points ``to``."""
    nx, _ = static.shape
    if to == "+x":
        return static.copy(), s, t
    if to == "-x":
        return static[::-1].copy(), (nx - 1 - s[0], s[1]), (nx - 1 - t[0], t[1])
    if to == "+y":
        return static.T.copy(), (s[1], s[0]), (t[1], t[0])
    if to == "-y":
        return static.T[:, ::-1].copy(), (s[1], nx - 1 - s[0]), (t[1], nx - 1 - t[0])
    raise ValueError(to)


def u_pocket(depth: int, opening: int, start: str, behind: int):
    """A U of blocked cells (walls 2 cells thick) opening toward -x, the target ``behind`` cells beyond its back wall
    (+x). ``start``: "deep" (3 cells in front of the back wall), "mouth" (in the mouth), "front" (5 cells before
    it). ``opening``: free rows between the arms. Returns (static, start, target)."""
    wall, front, side = 2, 8, 8
    x_mouth = front
    x_back = x_mouth + depth
    nx, ny = x_back + wall + behind + 6, 2 * side + 2 * wall + opening
    b = np.zeros((nx, ny), dtype=bool)
    jl, jh = side, side + wall + opening
    b[x_mouth:x_back + wall, jl:jl + wall] = True
    b[x_mouth:x_back + wall, jh:jh + wall] = True
    b[x_back:x_back + wall, jl:jh + wall] = True
    jm = side + wall + opening // 2
    s = {"deep": (max(x_back - 3, x_mouth), jm), "mouth": (x_mouth, jm), "front": (x_mouth - 5, jm)}[start]
    return b, s, (x_back + wall + behind - 1, jm)


POCKETS = tuple(itertools.product((4, 8, 16, 24), (1, 3, 5, 9), ("deep", "mouth", "front"), (3, 10), ROTATIONS))


def pocket_sweep() -> tuple[Counter, Counter, int, Counter]:
    """Plain rollout over every pocket x margin (T = d* + margin) x terminal value. Returns (failures by
    (terminal value, margin), runs by (terminal value, margin), number of pockets, and for the reached runs with
    margin >= 3 how many have V_n(c_n) strictly increasing inside the horizon: keys "increasing", "reached")."""
    fails, runs, inc = Counter(), Counter(), Counter()
    for depth, opening, start, behind, to in POCKETS:
        b, s, t = rotate(*u_pocket(depth, opening, start, behind), to)
        d = int(bfs_steps(b, t)[s])
        for margin, tv in itertools.product(MARGINS, TVS):
            model, sol, ext = mdp_run(b, s, t, d + margin, tv, False)
            runs[(tv, margin)] += 1
            fails[(tv, margin)] += not ext.reached
            if margin >= 3 and ext.reached:
                v = np.array([sol.value[k][tuple(ext.cells[k])] for k in range(min(len(ext.cells) - 1, d + margin))])
                inc["reached"] += 1
                inc["increasing"] += bool(np.all(np.diff(v) > 0))
    return fails, runs, len(POCKETS), inc


def float64_row(dist: int, to: str, T: int, tv: TerminalValue) -> tuple[bool, bool]:
    """Empty 30-row world, target ``dist`` cells from the start toward ``to``: (plain rollout reached, V_0(start)
    equals the no-target value bit for bit)."""
    b = np.zeros((dist + 20, 30), dtype=bool)
    b, s, t = rotate(b, (10, 15), (10 + dist, 15), to)
    model, sol, ext = mdp_run(b, s, t, T, tv, False)
    return ext.reached, bool(sol.value[0][s] == blind_values(model)[0][s])


# --------------------------------------------------------------------------- tables


def md(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def table_scenario(path: Path, horizons: tuple[int, ...]) -> list[str]:
    rows = []
    for tv, bt in itertools.product(TVS, (False, True)):
        rows.append([tv.value, "backtracking" if bt else "plain"]
                    + [cell_text(plan_scenario(scenario(path, T, tv, bt))) for T in horizons])
    return md(["terminal value", "extraction"] + [f"T = {T}" for T in horizons], rows)


def table_trace(path: Path, horizons: tuple[int, ...]) -> list[str]:
    static, s, t = static_world(path)
    rows = []
    for T in horizons:
        model, sol, ext = mdp_run(static, s, t, T, TerminalValue.ZERO, False)
        tr = rollout_trace(model, sol, ext)
        n = tr["steps"]
        tied = tr["tied"]
        rows.append([str(T), ext.status.value, str(n), f"{int(tr['blind'].sum())}/{n}", f"{int(tied.sum())}/{n}",
                     f"{int((tr['actions'][tied] == 0).sum())}/{int(tied.sum())}",
                     "yes" if tr["gain_increasing"] else "no", f"{tr['value'][0]:.3e}"])
    return md(["T", "plain rollout", "steps n < T", "V_n(c_n) = no-target V (bit for bit)", "all 8 Q tied",
               "tied steps taking action 0", "V - V_no-target > 0, strictly increasing", "V_0(start)"], rows)


def table_rotations(path: Path) -> list[str]:
    static, s, t = static_world(path)
    rows = []
    for to in ROTATIONS:
        b, s2, t2 = rotate(static, s, t, to)
        cells = []
        for T in (10, 20, 28):
            cells.append(mdp_run(b, s2, t2, T, TerminalValue.ZERO, False)[2].status.value)
        cells.append(mdp_run(b, s2, t2, 20, TerminalValue.EUCLIDEAN, False)[2].status.value)
        rows.append([to, str(int(bfs_steps(b, t2)[s2]))] + cells)
    return md(["start -> target toward", "d*", "zero, T = 10", "zero, T = 20", "zero, T = 28", "euclidean, T = 20"],
              rows)


def table_sweep() -> list[str]:
    fails, runs, n, inc = pocket_sweep()
    rows = [[tv.value] + [f"{fails[(tv, m)]}/{runs[(tv, m)]}" for m in MARGINS] for tv in TVS]
    return [f"{n} pockets (depth 4/8/16/24, opening 1/3/5/9 rows, start deep/mouth/front, target 3/10 cells behind, "
            "4 rotations); plain-rollout failures at T = d* + margin:", ""] + md(
        ["terminal value"] + [f"{m:+d}" for m in MARGINS], rows) + [
        "", f"Reached runs with margin >= +3 whose V_n(c_n) strictly increases along the rollout inside the horizon: "
            f"{inc['increasing']}/{inc['reached']}."]


def table_float64() -> list[str]:
    rows = []
    for dist, to in itertools.product((120, 125, 150), ("+x", "-x")):
        row = [str(dist), to]
        for tv, T in itertools.product(TVS, (120, 200)):
            reached, blind = float64_row(dist, to, T, tv)
            row.append(("reached" if reached else "fails") + (" (blind)" if blind else ""))
        rows.append(row)
    return md(["target distance (moves)", "start -> target toward"]
              + [f"{tv.value}, T = {T}" for tv, T in itertools.product(TVS, (120, 200))], rows)


def table_loop() -> list[str]:
    from uavcosim import simulate

    cells = [(LOCAL_MINIMUM, T, tv, bt) for T, tv, bt in
             ((20, TerminalValue.ZERO, False), (20, TerminalValue.ZERO, True), (28, TerminalValue.ZERO, False),
              (40, TerminalValue.ZERO, False), (120, TerminalValue.ZERO, False), (20, TerminalValue.EUCLIDEAN, False),
              (20, TerminalValue.COST_TO_GO, False))]
    cells += [(TRAP, T, tv, bt) for T, tv, bt in
              ((20, TerminalValue.ZERO, False), (60, TerminalValue.ZERO, False), (60, TerminalValue.ZERO, True),
               (60, TerminalValue.COST_TO_GO, False))]
    rows = []
    for path, T, tv, bt in cells:
        sc = scenario(path, T, tv, bt)
        plan = plan_scenario(sc)
        r = simulate(sc, plant="simplified", progress=False)
        s = r.summary
        t_tgt = "–" if s.time_to_target_s is None else f"{s.time_to_target_s:.1f}"
        rows.append([path.stem, str(T), tv.value, "backtracking" if bt else "plain", plan.status.value, s.outcome,
                     t_tgt, f"{s.min_forbidden_clearance_m:.1f}"])
    return md(["scenario", "T", "terminal value", "extraction", "planner alone (t = 0)", "closed loop",
               "t target (s)", "min clearance (m)"], rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-loop", action="store_true", help="skip the closed-loop table")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    static, s, t = static_world(LOCAL_MINIMUM)
    out = [f"### 1. local_minimum.toml, planned once from the start (d* = {int(bfs_steps(static, t)[s])} moves)", ""]
    out += table_scenario(LOCAL_MINIMUM, HORIZONS)
    out += ["", "### 2. Values along the plain rollout (local_minimum.toml, zero terminal value)", ""]
    out += table_trace(LOCAL_MINIMUM, (20, 28, 29, 40, 120))
    out += ["", "### 3. local_minimum.toml rotated (plain rollout)", ""]
    out += table_rotations(LOCAL_MINIMUM)
    out += ["", "### 4. U-shaped pockets", ""]
    out += table_sweep()
    ts, ss, tt = static_world(TRAP)
    out += ["", f"### 5. tests/data/local_minimum_trap.toml (d* = {int(bfs_steps(ts, tt)[ss])} moves)", ""]
    out += table_scenario(TRAP, TRAP_HORIZONS)
    out += ["", "### 6. float64: an empty world, plain rollout (blind: V_0(start) = no-target value bit for bit)", ""]
    out += table_float64()
    if not args.no_loop:
        out += ["", "### 7. Closed loop, simplified plant (default seed, noise on)", ""]
        out += table_loop()
    out += ["", f"({time.perf_counter() - t0:.0f} s)"]
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
