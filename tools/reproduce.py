#!/usr/bin/env python3
"""Fly every shipped scenario on both plants (default seeds, noise on) and print the tables of
docs/reproduction.md: the paper's claims beside the measured values, the Case 3 story (Fig. 12), the Fig. 11
rows, the per-run summary and the seed-robustness sweep.

    python tools/reproduce.py                      # claims, Case 3 story, Fig. 11, then the summary table
    python tools/reproduce.py --claims             # the claims tables only
    python tools/reproduce.py --model paper        # one planner model only
    python tools/reproduce.py --plant simplified   # one plant only
    python tools/reproduce.py --seeds 20           # also seeds 1..20 per scenario, plant and model
    python tools/reproduce.py --cache runs.pkl     # keep the runs in a file and reuse them (formatting work)

Every (scenario variant, plant, model) is flown once and shared by all tables. The measurements are
uavcosim.claims; this script formats them.
"""

from __future__ import annotations

import argparse
import itertools
import math
import pickle
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from uavcosim import claims, load_scenario, replace, simulate
from uavcosim.io.results import SimResult
from uavcosim.resources import scenario_path

CASES = ("case1_static", "case2_tracking", "case3_cluttered", "local_minimum", "turning_intruder")
MODELS = ("paper", "kinematic")
PLANTS = ("simplified", "jsbsim")
PLANT_NAMES = {"simplified": "simplified", "jsbsim": "JSBSim"}
LINE_TOL_M = 15.0        # "the same horizontal line": within half a cell of the target's y
SWING_M = 30.0           # a retreat of one cell counts as "back and forth"
MONOTONE_TOL_M = 1.0     # a distance curve that departs from monotonic by at most this counts as monotonic
COST_SIDES = (25, 50, 100)

# variant -> (scenario file, changes)
VARIANTS: dict[str, tuple[str, dict]] = {
    **{c: (c, {}) for c in CASES},
    "local_minimum, no backtracking": ("local_minimum", {"planner.backtracking": False}),
    "case3_cluttered, no detection range": ("case3_cluttered", {"planner.detection_range_m": None}),
    "case3_cluttered, no intruders": ("case3_cluttered", {"intruders": ()}),   # the range does not matter then
}

_RUNS: dict[tuple[str, str, str], SimResult] = {}
_COST: dict[str, float] = {}


def run(variant: str, plant: str, model: str) -> SimResult:
    """The run of a scenario variant on a plant with a planner model, flown once and cached."""
    key = (variant, plant, model)
    if key not in _RUNS:
        case, changes = VARIANTS[variant]
        sc = replace(load_scenario(scenario_path(case)), **{"planner.model": model, **changes})
        print(f"  flying {variant} on {plant} ({model}) ...", file=sys.stderr, flush=True)
        _RUNS[key] = simulate(sc, plant=plant, progress=False)
    return _RUNS[key]


def cost_slope(model: str) -> float:
    """The log-log slope of the model's solve time against cells × layers (measured once per model)."""
    if model not in _COST:
        pts = claims.solver_times_ms(model, COST_SIDES)
        _COST[model] = claims.loglog_slope([p[0] for p in pts], [p[1] for p in pts])
    return _COST[model]


def _f(v, fmt=".2f"):
    return "–" if v is None else format(v, fmt)


def _sep(r: SimResult) -> claims.Extremum | None:
    if not r.scenario.intruders:
        return None
    return min((claims.minimum_at(r["t_s"], r[f"intruder{j}_separation_m"]) for j in range(len(r.scenario.intruders))),
               key=lambda e: e.value)


def _outcome(r: SimResult) -> str:
    s = r.summary
    text = f"reached at {s.time_to_target_s:.1f} s" if s.outcome == "reached_target" else s.outcome
    return text + ("" if s.collision_free else ", **not collision-free**")


def _target_distance_m(r: SimResult) -> np.ndarray:
    return np.hypot(r["target_x_m"] - r["x_m"], r["target_y_m"] - r["y_m"])


def _all(plant: str, model: str) -> list[SimResult]:
    return [run(c, plant, model) for c in (*CASES, "local_minimum, no backtracking")]


# ------------------------------------------------------------------------------------------ the claims table
def _geometry() -> str:
    c1 = load_scenario(scenario_path("case1_static"))
    c2 = load_scenario(scenario_path("case2_tracking"))
    c3 = load_scenario(scenario_path("case3_cluttered"))
    n1 = claims.rectangles_crossed(c1.uav.position_m, c1.target.position_m, c1.forbidden)
    n3 = claims.rectangles_crossed(c3.uav.position_m, c3.target.position_m, c3.forbidden)

    def cpa(sc):
        v = sc.uav.speed_mps * np.array([math.cos(sc.uav.heading_rad), math.sin(sc.uav.heading_rad)])
        it = sc.intruders[0]
        return claims.closest_approach(sc.uav.position_m, v, it.position_m, it.velocity_mps)

    t2, d2 = cpa(c2)
    t3, d3 = cpa(c3)
    return (f"Case 1: the straight line to the destination crosses {n1} rectangles; Case 2: the start course passes "
            f"the intruder at {d2:.1f} m at t = {t2:.1f} s; Case 3: the straight line crosses {n3} rectangles and "
            f"meets the head-on intruder at {d3:.1f} m at t = {t3:.1f} s")


def _fig13_retreats(r: SimResult) -> int:
    return claims.back_and_forth(_target_distance_m(r), SWING_M)


def _ref_limits(plant: str, model: str) -> str:
    rs = _all(plant, model)
    roll = max(float(np.max(np.abs(r["roll_ref_deg"]))) for r in rs)
    yaw_rate = max(claims.max_abs_rate_per_s(r["t_s"], r["yaw_ref_deg"], window_s=1.0) for r in rs)
    sc = rs[0].scenario
    lim = claims.yaw_rate_limit_deg_s(sc.uav.speed_mps, sc.controller.max_roll_deg)
    return (f"max \\|φ_r\\| {roll:.1f}°, max \\|ψ̇_r\\| {yaw_rate:.1f}°/s over 1 s (ψ̇ at 30° of bank: {lim:.1f}°/s), "
            "all runs")


def _fig10_grid(plant: str, model: str) -> str:
    if model != "paper":
        sc = run("case1_static", plant, model).scenario
        v, lim = sc.uav.speed_mps, sc.controller.reference_max_roll_deg
        r_min = v * v / (claims.G_MPS2 * math.tan(math.radians(lim)))
        return (f"no grid path: the kinematic plan's arcs have R ≥ V²/(g tan {lim:g}°) = {r_min:.0f} m, "
                f"i.e. ≤ {lim:g}° of roll by construction")
    cells = []
    for case in ("case1_static", "case2_tracking"):
        r = run(case, plant, model)
        h = claims.fig10_histories(r.scenario, np.asarray(r.plans[0].waypoints_m, dtype=float))
        peak = {k: (math.degrees(float(np.max(np.abs(v[1])))), math.degrees(float(np.max(np.abs(v[2])))))
                for k, v in h.items()}
        (gr, gy), (pr, py), (ur, uy) = peak["raw grid path"], peak["paper reference"], peak["guidance reference"]
        cells.append(f"Case {case[4]}: raw {gr:.1f}°, {gy:.1f}°/s; paper reference {pr:.1f}°, {py:.1f}°/s; "
                     f"guidance {ur:.1f}°, {uy:.1f}°/s")
    sc = run("case1_static", plant, model).scenario
    lim = claims.yaw_rate_limit_deg_s(sc.uav.speed_mps, sc.controller.max_roll_deg)
    return "; ".join(cells) + f" (first plan; limits 30°, {lim:.1f}°/s; `tools/fig10.py`)"


def _tracking(plant: str, model: str) -> str:
    s2 = run("case2_tracking", plant, model).summary
    rs = _all(plant, model)
    return (f"Case 2: {s2.max_abs_roll_error_deg:.2f}° roll, {s2.max_abs_yaw_error_deg:.2f}° yaw; all runs ≤ "
            f"{max(r.summary.max_abs_roll_error_deg for r in rs):.2f}°, "
            f"{max(r.summary.max_abs_yaw_error_deg for r in rs):.2f}°")


def _deflections(plant: str, model: str) -> str:
    s2 = run("case2_tracking", plant, model).summary
    rs = _all(plant, model)
    return (f"Case 2: {s2.max_abs_aileron_deg:.2f}° aileron, {s2.max_abs_rudder_deg:.2f}° rudder; all runs ≤ "
            f"{max(r.summary.max_abs_aileron_deg for r in rs):.2f}°, "
            f"{max(r.summary.max_abs_rudder_deg for r in rs):.2f}°")


def _computation(plant: str, model: str) -> str:
    s1 = run("case1_static", plant, model).summary
    rs = _all(plant, model)
    return (f"Case 1: max {s1.max_replan_ms:.1f} ms (mean {s1.mean_replan_ms:.2f} ms) per replan; all runs max "
            f"{max(r.summary.max_replan_ms for r in rs):.1f} ms")


def _few_actions(plant: str, model: str) -> str:
    r = run("case2_tracking", plant, model)
    sc = r.scenario
    ti = claims.intercept_time_s(sc.uav.position_m, sc.uav.speed_mps, sc.target.position_m, sc.target.velocity_mps,
                                 sc.target.capture_radius_m)
    t = r.summary.time_to_target_s
    if t is None or ti is None:
        return "target not reached"
    return f"{t:.1f} s to the target, {t / ti:.2f}× the straight intercept ({ti:.1f} s)"


def _same_line(plant: str, model: str) -> str:
    r = run("case2_tracking", plant, model)
    m = claims.same_horizontal_line(r["t_s"], r["y_m"], r["target_y_m"], LINE_TOL_M)
    since = "never" if m.since_s is None else f"since t = {m.since_s:.1f} s"
    return (f"y {m.uav_y_end_m:.0f} m against the target's {m.target_y_end_m:.0f} m at capture (Δy "
            f"{m.offset_end_m:+.1f} m); within {LINE_TOL_M:g} m {since}")


def _fig11_sep(plant: str, model: str) -> str:
    r = run("case2_tracking", plant, model)
    p = claims.approach_profile(r["t_s"], r["intruder0_separation_m"])
    return (f"minimum at {p.minimum.t_s:.1f} s; before it the distance rises by at most {p.rise_before_m:.1f} m, "
            f"after it falls by at most {p.fall_after_m:.1f} m")


def _fig11_min(plant: str, model: str) -> str:
    e = claims.minimum_at(*(run("case2_tracking", plant, model)[k] for k in ("t_s", "intruder0_separation_m")))
    return f"{e.value:.1f} m at {e.t_s:.1f} s"


def _fig11_target(plant: str, model: str) -> str:
    r = run("case2_tracking", plant, model)
    rise, k = claims.largest_rise_m(_target_distance_m(r))
    d = _target_distance_m(r)
    verdict = "decreases monotonically" if rise <= MONOTONE_TOL_M else \
        f"rises by {rise:.1f} m at t = {r['t_s'][k]:.1f} s"
    return f"{verdict} (largest rise {rise:.2f} m), {d[0]:.0f} → {d[-1]:.0f} m"


def _story(plant: str, model: str, variant: str = "case3_cluttered") -> claims.Case3Story:
    return claims.case3_story(run(variant, plant, model), run("case3_cluttered, no intruders", plant, model))


def _case3_met(plant: str, model: str) -> str:
    s = _story(plant, model)
    if s.detection_t_s is None:
        return "never within range"
    return (f"known at t = {s.detection_t_s:.1f} s at ({s.detection_x_m:.0f}, {s.detection_y_m:.0f}) m, "
            f"{s.blocks_passed} of 9 blocks behind")


def _case3_turn(plant: str, model: str) -> str:
    s = _story(plant, model)
    t = s.turn
    turn = "no departure > 10 m" if t.t_s is None else \
        f"leaves the no-intruder path {t.side} at {t.t_s:.1f} s at ({t.x_m:.0f}, {t.y_m:.0f}) m"
    ok = "≥" if s.min_separation.value >= run("case3_cluttered", plant, model).scenario.planner.safety_distance_m \
        else "**<**"
    return f"{turn}; min separation {s.min_separation.value:.1f} m at {s.min_separation.t_s:.1f} s ({ok} 50 m)"


def _case(variant: str) -> Callable[[str, str], str]:
    def cell(plant: str, model: str) -> str:
        r = run(variant, plant, model)
        sep = _sep(r)
        parts = [_outcome(r)]
        if sep is not None:
            parts.append(f"separation {sep.value:.1f} m at {sep.t_s:.1f} s")
        parts.append(f"clearance {_f(r.summary.min_forbidden_clearance_m, '.1f')} m")
        return ", ".join(parts)
    return cell


def _fig13_without(plant: str, model: str) -> str:
    r = run("local_minimum, no backtracking", plant, model)
    return f"{_case('local_minimum, no backtracking')(plant, model)}; retreats of ≥ {SWING_M:g} m: {_fig13_retreats(r)}"


def _keeps_away(plant: str, model: str) -> str:
    out = []
    for v, name in (("case2_tracking", "Case 2"), ("case3_cluttered", "Case 3"), ("turning_intruder", "turning")):
        out.append(f"{name} {_sep(run(v, plant, model)).value:.1f} m")
    return ", ".join(out)


def _local_min(plant: str, model: str) -> str:
    w = run("local_minimum", plant, model).summary
    wo = run("local_minimum, no backtracking", plant, model).summary
    return f"with: {w.outcome}; without: {wo.outcome}"


def _planar(plant: str, model: str) -> str:
    if plant == "simplified":
        return "planar by construction (θ = 0, constant V)"
    rs = _all(plant, model)
    return (f"6-DoF, altitude within {max(r.summary.max_abs_altitude_error_m for r in rs):.2f} m, speed within "
            f"{max(r.summary.max_abs_speed_error_mps for r in rs):.2f} m/s (all runs)")


def _observed(plant: str, model: str) -> str:
    a = _sep(run("case3_cluttered", plant, model)).value
    b = _sep(run("case3_cluttered, no detection range", plant, model)).value
    return f"Case 3 separation {a:.1f} m with the 600 m range, {b:.1f} m fully observed"


def _hostile(plant: str, model: str) -> str:
    free = [run(c, plant, model).summary.collision_free for c in CASES[:3]]
    bad = [f"Case {k + 1}" for k, f in enumerate(free) if not f]
    return f"{sum(free)} of 3 collision-free" + (f" (not: {', '.join(bad)})" if bad else "")


def _roll(plant: str, model: str) -> str:
    return f"≤ {max(r.summary.max_abs_roll_deg for r in _all(plant, model)):.1f}° (all runs)"


def _fixed(text: str) -> Callable[[str, str], str]:
    return lambda plant, model: text


def _cost(plant: str, model: str) -> str:
    return f"solve time ∝ (cells × layers)^{cost_slope(model):.2f}, {COST_SIDES[0]}² to {COST_SIDES[-1]}² cells " \
        "(not exponential; plant-independent)"


class _Once:
    """A cell that does not depend on the plant or the model: its value in the first column, "same" after."""

    def __init__(self, fn: Callable[[str, str], str]):
        self.fn = fn


CLAIMS: list[tuple[str, str, Callable[[str, str], str] | _Once]] = [
    ("Abstract; Sec. 5.2.1: the UAV avoids obstacles in a hostile environment (Cases 1–3)",
     "collision-free", _hostile),
    ("Sec. 5.1: without avoidance manoeuvres a collision takes place", "a collision", _Once(lambda p, m: _geometry())),
    ("Fig. 9, Sec. 5.1 (Case 1): static obstacles avoided", "destination reached, no collision",
     _case("case1_static")),
    ("Sec. 5.2.1 (Case 1): computation time per decision step", "< 1 s (MATLAB, 2.8 GHz i7)", _computation),
    ("Sec. 5.2.1: the computation cost increases exponentially as the planning space grows", "exponential", _cost),
    ("Fig. 10, Sec. 5.2.1 (Case 2): the moving target is tracked, the intruder and the rectangles avoided",
     "tracked, no collision", _case("case2_tracking")),
    ("Sec. 5.2.1 on Fig. 10: \"the UAV attempts to fly closer to the target with fewer actions\"",
     "few actions", _few_actions),
    ("Sec. 5.2.1 on Fig. 10: \"arriving at the same horizontal line to continue tracking the moving target\"",
     "on the target's line", _same_line),
    ("Fig. 10: the grid path (black) exceeds the roll and yaw-rate limits", "exceeds them",
     _fig10_grid),
    ("Fig. 10, Sec. 3.4: the flatness reference (red) respects them", "within ±30°", _ref_limits),
    ("Fig. 11: the UAV approaches the intruder before the 13th second, then the distance increases",
     "falls until 13 s, then rises", _fig11_sep),
    ("Fig. 11: the minimum distance to the intruder", "60 m at 13 s", _fig11_min),
    ("Fig. 11: the distance to the moving target decreases continually", "decreases continually", _fig11_target),
    ("Fig. 12, Sec. 5.2.1 (Case 3): the intruder comes after the UAV has passed several blocks",
     "after several blocks", _case3_met),
    ("Fig. 12: the UAV changes direction and bypasses the intruder in due course", "turns away, ≥ 50 m",
     _case3_turn),
    ("Fig. 12 (Case 3): multiple obstacles avoided safely", "no collision", _case("case3_cluttered")),
    ("Fig. 13, Sec. 5.2.1: with backtracking the UAV arrives at the destination safely", "reaches it",
     _case("local_minimum")),
    ("Fig. 13: without backtracking it cannot avoid the obstacle and moves back and forth",
     "enters it, back and forth", _fig13_without),
    ("Fig. 14, Sec. 5.2.2: roll and yaw tracking errors (the target tracking test, Case 2)", "within ±3°",
     _tracking),
    ("Fig. 15, Sec. 5.2.2, Eq. 6: aileron and rudder within the allowable range", "±25°, ±30°", _deflections),
    ("Table 1: roll angle", "±30°", _roll),
    ("Fig. 16, Appendix C: the backtracking method integrated with the MDP", "a flow chart",
     _Once(_fixed("cannot be measured: Appendix C holds only the caption; the search is ours, from Remark 4's "
                  "two conditions (docs/design-notes.md)"))),
    ("Conclusion 1): with the time-space configuration the UAV keeps away from the moving obstacles",
     "≥ 50 m (Table 1)", _keeps_away),
    ("Conclusion 2): backtracking avoids the local minimum", "avoided", _local_min),
    ("Conclusion 3): flatness and the lateral controller make the method applicable", "(qualitative)",
     _Once(_fixed("not checkable as stated; see the Fig. 10, 14 and 15 rows"))),
    ("Conclusion: the algorithm works in a horizontal plane", "planar", _planar),
    ("Conclusion: the environment has to be fully observed", "fully observed", _observed),
]


def _columns(plants: Iterable[str], models: Iterable[str]) -> list[tuple[str, str]]:
    return [(p, m) for p in plants for m in models]


def claims_rows(plants=PLANTS, models=MODELS) -> list[str]:
    """The claims table: one row per claim, one column per (plant, planner model)."""
    cols = _columns(plants, models)
    head = "| claim (where in the paper) | paper value | " + " | ".join(
        f"{PLANT_NAMES[p]} {m}{'-model' if m == 'paper' else ''}" for p, m in cols) + " |"
    rows = [head, "|" + " --- |" * (2 + len(cols))]
    for where, paper, cell in CLAIMS:
        if isinstance(cell, _Once):
            vals = [cell.fn(*cols[0])] + ["same"] * (len(cols) - 1)
        else:
            vals = [cell(p, m) for p, m in cols]
        rows.append(f"| {where} | {paper} | " + " | ".join(vals) + " |")
    return rows


def story_rows(plants=PLANTS, models=MODELS) -> list[str]:
    """Case 3's story (Fig. 12), with the shipped 600 m detection range and fully observed."""
    rows = ["| plant | model | intruder known | known at t (s) | UAV then (m) | blocks behind | reaction t (s) "
            "| turn away t (s) | turn away at (m) | side | max departure (m) | min separation (m) at t (s) "
            "| min clearance (m) | t target (s) | planner failures |",
            "|" + "---|" * 15]
    for (p, m), (variant, label) in itertools.product(
            _columns(plants, models), (("case3_cluttered", "within 600 m"),
                                       ("case3_cluttered, no detection range", "always"))):
        s = _story(p, m, variant)
        t = s.turn
        at = "–" if t.t_s is None else f"({t.x_m:.0f}, {t.y_m:.0f})"
        rows.append(f"| {PLANT_NAMES[p]} | {m} | {label} | {_f(s.detection_t_s, '.1f')} "
                    f"| ({s.detection_x_m:.0f}, {s.detection_y_m:.0f}) | {s.blocks_passed} "
                    f"| {_f(t.reaction_t_s, '.1f')} | {_f(t.t_s, '.1f')} | {at} | {t.side or '–'} "
                    f"| {t.max_deviation_m:.0f} | {s.min_separation.value:.1f} ({s.min_separation.t_s:.1f}) "
                    f"| {_f(s.min_clearance_m, '.1f')} | {_f(s.time_to_target_s, '.1f')} | {s.planner_failures} |")
    return rows


def fig11_rows(plants=PLANTS, models=MODELS) -> list[str]:
    """Fig. 11 (Case 2): the intruder and target distance curves, and the end on the target's line."""
    rows = ["| plant | model | min separation (m) at t (s) | separation: largest rise before the minimum (m) "
            "| largest fall after it (m) | distance to target: start → end (m) | largest rise (m) "
            "| UAV y / target y at capture (m) | within 15 m of the target's y since (s) |",
            "|---|---|---|---|---|---|---|---|---|"]
    for p, m in _columns(plants, models):
        r = run("case2_tracking", p, m)
        prof = claims.approach_profile(r["t_s"], r["intruder0_separation_m"])
        d = _target_distance_m(r)
        rise, _ = claims.largest_rise_m(d)
        line = claims.same_horizontal_line(r["t_s"], r["y_m"], r["target_y_m"], LINE_TOL_M)
        rows.append(f"| {PLANT_NAMES[p]} | {m} | {prof.minimum.value:.1f} ({prof.minimum.t_s:.1f}) "
                    f"| {prof.rise_before_m:.2f} | {prof.fall_after_m:.2f} | {d[0]:.0f} → {d[-1]:.0f} | {rise:.2f} "
                    f"| {line.uav_y_end_m:.1f} / {line.target_y_end_m:.1f} | {_f(line.since_s, '.1f')} |")
    return rows


def summary_rows(models=MODELS, plants=PLANTS) -> list[str]:
    """The per-run summary table (summary.json of every run)."""
    rows = ["| run | model | outcome | collision free | min sep (m) (at t s) | min clearance (m) | t target (s) "
            "| max roll (°) | max aileron (°) | max rudder (°) | max roll err (°) | max yaw err (°) | max alt err (m) "
            "| max speed err (m/s) | replans | mean / max replan (ms) | × real time |",
            "|" + "---|" * 17]
    for plant, model, case in itertools.product(plants, models, CASES):
        labels = [case]
        if case == "local_minimum":
            labels.append("local_minimum, no backtracking")
        if case == "case3_cluttered":
            labels.append("case3_cluttered, no detection range")
        for label in labels:
            r = run(label, plant, model)
            s = r.summary
            e = _sep(r)
            sep = "–" if e is None else f"{e.value:.1f} ({e.t_s:.1f})"
            alt = _f(s.max_abs_altitude_error_m) if plant == "jsbsim" else "–"
            spd = _f(s.max_abs_speed_error_mps) if plant == "jsbsim" else "–"
            rows.append(
                f"| {plant} {label} | {model} | {s.outcome} | {'yes' if s.collision_free else 'no'} | {sep} "
                f"| {_f(s.min_forbidden_clearance_m, '.1f')} | {_f(s.time_to_target_s, '.1f')} "
                f"| {s.max_abs_roll_deg:.1f} | {s.max_abs_aileron_deg:.2f} | {s.max_abs_rudder_deg:.2f} "
                f"| {s.max_abs_roll_error_deg:.2f} | {s.max_abs_yaw_error_deg:.2f} | {alt} | {spd} | {s.replans} "
                f"| {s.mean_replan_ms:.2f} / {s.max_replan_ms:.2f} | {s.realtime_factor:.0f} |")
    return rows


def seed_rows(n: int, models=MODELS, plants=PLANTS) -> list[str]:
    """The seed-robustness sweep: seeds 1..n of every shipped scenario (not cached: each is flown once)."""
    rows = ["| plant | model | scenario | runs | reached, collision-free | min clearance (m) | min separation (m) "
            "| max roll (°) |",
            "|---|---|---|---|---|---|---|---|"]
    for plant, model, case in itertools.product(plants, models, CASES):
        sc = replace(load_scenario(scenario_path(case)), **{"planner.model": model})
        res = [simulate(replace(sc, seed=k), plant=plant, progress=False) for k in range(1, n + 1)]
        ok = sum(r.success for r in res)
        clears = [c for c in (r.summary.min_forbidden_clearance_m for r in res) if c is not None]
        clear = min(clears) if clears else None
        seps = [r.summary.min_intruder_separation_m for r in res if r.summary.min_intruder_separation_m is not None]
        roll = max(r.summary.max_abs_roll_deg for r in res)
        sep = _f(min(seps) if seps else None, ".1f")
        rows.append(f"| {plant} | {model} | {case} | {n} | {ok} | {_f(clear, '.1f')} | {sep} | {roll:.1f} |")
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--claims", action="store_true", help="print the claims tables only")
    ap.add_argument("--seeds", type=int, default=0, help="also sweep seeds 1..N")
    ap.add_argument("--model", choices=["both", *MODELS], default="both")
    ap.add_argument("--plant", choices=["both", *PLANTS], default="both")
    ap.add_argument("--cache", metavar="FILE", help="load the runs from FILE when it exists, save them there after")
    args = ap.parse_args()
    if args.cache and Path(args.cache).exists():
        with open(args.cache, "rb") as f:
            _RUNS.update(pickle.load(f))
    models = MODELS if args.model == "both" else (args.model,)
    plants = PLANTS if args.plant == "both" else (args.plant,)
    blocks = [claims_rows(plants, models), story_rows(plants, models), fig11_rows(plants, models)]
    if not args.claims:
        blocks.append(summary_rows(models, plants))
        if args.seeds:
            blocks.append(seed_rows(args.seeds, models, plants))
    print("\n\n".join("\n".join(b) for b in blocks))
    if args.cache:
        with open(args.cache, "wb") as f:
            pickle.dump(_RUNS, f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
