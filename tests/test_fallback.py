"""The least-risk fallback (uavcosim.planner.fallback): candidates flown from the measured roll, and the path in
flight kept unless a new one is clearly better (uavcosim.planner.lattice_replanner)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from uavcosim.airframe import G_MPS2
from uavcosim.planner.fallback import fly_roll_programs, least_risk_path, risk_score, roll_programs
from uavcosim.planner.flatness import DEFAULT_ROLL_SETTLING_S, omega_from_settling_time
from uavcosim.planner.primitives import build_primitives, min_turn_radius_m

V = 30.0
W = omega_from_settling_time(DEFAULT_ROLL_SETTLING_S)
PHI_REF = math.radians(25.0)


def _prims():
    return build_primitives(30.0, V, 1.0, min_turn_radius_m(V, PHI_REF))


def test_a_held_bank_settles_onto_the_coordinated_turn_radius():
    """Analytic: after the roll has settled, the path is a circle of radius V^2 / (g tan phi) (Eq. 4)."""
    prog = np.array([[PHI_REF, 60.0, 0.0, 0.0]])
    pts, t = fly_roll_programs(np.zeros(2), 0.0, 0.0, 0.0, V, prog, 60.0, W, 0.05)
    late = t > 20.0
    x, y = pts[0, late, 0], pts[0, late, 1]
    # the circle's centre from three well-spaced points; then every late point's distance to it
    a, b, c = (np.array([x[k], y[k]]) for k in (0, len(x) // 3, 2 * len(x) // 3))
    m = np.array([[b[0] - a[0], b[1] - a[1]], [c[0] - a[0], c[1] - a[1]]])
    rhs = 0.5 * np.array([b @ b - a @ a, c @ c - a @ a])
    centre = np.linalg.solve(m, rhs)
    r = np.hypot(x - centre[0], y - centre[1])
    assert r == pytest.approx(V**2 / (G_MPS2 * math.tan(PHI_REF)), rel=2e-3)
    assert centre[1] > 0.0   # a positive roll turns the yaw positive: the circle lies to the +y side


def test_the_roll_follows_the_critically_damped_shaping_exactly():
    """Equivalence: the exact step of the roll shaping against an independent fine integration of
    phi'' = w^2 (phi_c - phi) - 2 w phi', from a bank the other way with a roll rate."""
    prog = np.array([[-PHI_REF, 4.0, 0.5 * PHI_REF, 3.0]])
    phi0, p0 = math.radians(18.0), math.radians(-6.0)
    pts, t = fly_roll_programs(np.zeros(2), 0.3, phi0, p0, V, prog, 10.0, W, 0.1)

    def cmd(s):
        return -PHI_REF if s < 4.0 else 0.5 * PHI_REF if s < 7.0 else 0.0

    def rhs(s, x):
        return [x[1], W * W * (cmd(s) - x[0]) - 2.0 * W * x[1], V * 0.0 + G_MPS2 * math.tan(x[0]) / V]

    ref = solve_ivp(rhs, (0.0, 10.0), [phi0, p0, 0.3], t_eval=t, rtol=1e-10, atol=1e-12, max_step=0.01)
    yaw_ref = ref.y[2]
    # the positions follow the heading: compare the heading implied by the path's chords
    d = np.diff(pts[0], axis=0)
    yaw = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    mid_ref = 0.5 * (yaw_ref[1:] + yaw_ref[:-1])
    assert np.max(np.abs(yaw - mid_ref)) < 2e-3   # rad: the trapezoid rule at 0.1 s
    steps = np.hypot(d[:, 0], d[:, 1])
    assert np.allclose(steps, V * 0.1)


def test_a_reversal_takes_the_time_the_shaping_needs():
    """Analytic: from +25 deg commanded to -25 deg, phi(t) = -25 + 50 (1 + w t) e^(-w t) deg crosses zero where
    (1 + w t) e^(-w t) = 1/2, w t = 1.678 (0.72 s at the default 2.5 s settling); until then the yaw still grows."""
    prog = np.array([[-PHI_REF, 30.0, 0.0, 0.0]])
    pts, t = fly_roll_programs(np.zeros(2), 0.0, PHI_REF, 0.0, V, prog, 3.0, W, 0.01)
    d = np.diff(pts[0], axis=0)
    yaw = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    k = int(np.argmax(yaw))   # the yaw peaks when the roll crosses zero
    assert 0.5 * (t[k] + t[k + 1]) == pytest.approx(1.678 / W, abs=0.02)


def test_the_candidates_start_with_straight_flight():
    progs = roll_programs(PHI_REF)
    assert np.all(progs[0] == [0.0, progs[0, 1], 0.0, progs[0, 3]])
    assert np.max(np.abs(progs[:, [0, 2]])) == pytest.approx(PHI_REF)


@pytest.mark.parametrize("roll_deg", [20.0, -20.0])
def test_a_bank_in_progress_is_continued_when_both_ways_are_alike(roll_deg):
    """A head-on intruder exactly on the line: turning either way is the same from wings level, but from a bank
    one way, turning the other way first costs the reversal. The fallback turns the way it is banked. (Ignoring
    the measured roll, both starts choose the same direction.)"""
    ip, iv = np.array([[450.0, 0.0]]), np.array([[-30.0, 0.0]])
    pts, tms, score = least_risk_path(_prims(), np.zeros(2), 0.0, ip, iv, None, (), 50.0, 5.0,
                                      roll_rad=math.radians(roll_deg))
    side = np.sign(pts[int(6.0 / tms[1]), 1])
    assert side == np.sign(roll_deg), pts[:10]
    assert score == pytest.approx(risk_score(pts, tms, ip, iv, None, (), 50.0, 5.0))
    assert tms[0] == 0.0 and np.allclose(np.diff(tms), tms[1])


def test_without_intruders_or_rectangles_the_fallback_flies_straight():
    pts, tms, score = least_risk_path(_prims(), np.array([10.0, 20.0]), 0.5, np.zeros((0, 2)), np.zeros((0, 2)),
                                      None, (), 50.0, 5.0)
    assert math.isinf(score)
    heading = np.arctan2(*np.diff(pts, axis=0).T[::-1])
    assert np.allclose(heading, 0.5)


def test_the_path_in_flight_is_kept_unless_a_new_one_is_clearly_better():
    """The rest of the fallback path being flown is re-based to now, run on straight to the window and scored
    like a new candidate; a vehicle more than the commit tolerance off it has none."""
    from uavcosim import load_scenario
    from uavcosim.planner.lattice_replanner import COMMIT_TOLERANCE_M, FALLBACK_WINDOW_S, _fallback_rest
    from uavcosim.planner.protocol import WorldView

    sc = load_scenario("uavcosim/scenarios/case1_static.toml")
    ip, iv = np.array([[450.0, 0.0]]), np.array([[-30.0, 0.0]])
    pts, tms, _ = least_risk_path(_prims(), np.zeros(2), 0.0, ip, iv, None, (), 50.0, 5.0,
                                  roll_rad=math.radians(10.0))
    kept = (pts, 100.0 + tms)
    world = WorldView(101.0, ip + iv, iv, None, np.zeros(2), np.zeros(2))
    now = np.array([np.interp(1.0, tms, pts[:, 0]), np.interp(1.0, tms, pts[:, 1])])
    rest, rest_t, score = _fallback_rest(kept, 101.0, now + 3.0, world, None, sc, 5.0)
    assert np.allclose(rest[0], now) and rest_t[0] == 0.0
    assert rest_t[-1] == pytest.approx(FALLBACK_WINDOW_S, abs=tms[1])
    assert score == pytest.approx(risk_score(rest, rest_t, ip + iv, iv, None, sc.forbidden,
                                             sc.planner.safety_distance_m, 5.0))
    off = now + np.array([0.0, COMMIT_TOLERANCE_M + 1.0])
    assert _fallback_rest(kept, 101.0, off, world, None, sc, 5.0) is None
    assert _fallback_rest(None, 101.0, now, world, None, sc, 5.0) is None


def test_the_replanner_keeps_its_fallback_path_within_the_switch_margin(monkeypatch):
    """The commitment rule itself, with the MDP failing every replan: a new candidate better by less than
    FALLBACK_SWITCH_MARGIN_M leaves the path in flight flown (its rest from now); one better by more replaces it.
    Without the rule a path that starts with straight flight and turns later was put off at every replan."""
    import dataclasses

    from test_sim_kinematic import FALLBACK

    import uavcosim.planner.lattice_replanner as LR
    from uavcosim.planner.api import PlanStatus
    from uavcosim.planner.protocol import Sensed, WorldView
    from uavcosim.scenario import parse_scenario

    sc = parse_scenario(FALLBACK, "fallback")
    lr = LR.LatticeReplanner(sc)
    real = LR._plan_kinematic

    fail = [True]

    def failing(*a, **kw):
        got = real(*a, **kw)
        if not fail[0]:
            return got
        return dataclasses.replace(got[0], status=PlanStatus.NO_ADMISSIBLE_PATH, reached_target=False), None, None

    tms = np.arange(0.0, 30.0 + 1e-9, 5.0 / V)
    along = np.column_stack([V * tms, np.zeros_like(tms)])
    path_a = along + np.array([150.0, 450.0])                       # straight on, from the start
    path_b = _rot_about(along, math.radians(20.0)) + np.array([180.0, 450.0])   # another candidate each time
    offers = iter([(path_a, -30.0), (path_b, -27.0), (path_b + [30.0, 0.0], -20.0), (path_a + [120.0, 0.0], -29.0)])

    def offer(*a, **kw):
        pts, score = next(offers)
        return pts, tms, score

    monkeypatch.setattr(LR, "_plan_kinematic", failing)
    monkeypatch.setattr(LR, "least_risk_path", offer)
    monkeypatch.setattr(LR, "CELL_PLAN_MAX_HEADING_ERROR_RAD", math.inf)   # the offers are the fallback's alone
    monkeypatch.setattr(LR, "risk_score", lambda *a, **kw: -30.0)   # the path in flight scores as before
    world = WorldView(0.0, np.array([[400.0, 455.0]]), np.array([[-30.0, 0.0]]), None, np.array([1100.0, 450.0]),
                      np.zeros(2))

    def sensed(t):
        return Sensed(t, np.array([150.0 + V * t, 450.0]), 0.0, 0.0, 0.0, 0.0, np.array([V, 0.0]))

    p0 = lr.plan(sensed(0.0), dataclasses.replace(world, t_s=0.0))
    assert p0.fallback and np.allclose(p0.waypoints_m[:3], path_a[:3])
    p1 = lr.plan(sensed(1.0), dataclasses.replace(world, t_s=1.0))   # 3 m better: kept, from where it is now
    assert np.allclose(p1.waypoints_m[0], [150.0 + V, 450.0]) and np.allclose(p1.waypoints_m[:, 1], 450.0)
    p2 = lr.plan(sensed(2.0), dataclasses.replace(world, t_s=2.0))   # 10 m better: switched
    assert np.allclose(p2.waypoints_m[:3], path_b[:3] + [30.0, 0.0])
    fail[0] = False
    far = dataclasses.replace(world, t_s=3.0, intruder_pos_m=np.array([[3000.0, 3000.0]]))
    assert not lr.plan(sensed(3.0), far).fallback   # a free path: the fallback ends
    fail[0] = True
    p4 = lr.plan(sensed(4.0), dataclasses.replace(world, t_s=4.0))   # a new fallback, not the one flown before
    assert np.allclose(p4.waypoints_m[:3], path_a[:3] + [120.0, 0.0])


def _rot_about(xy: np.ndarray, ang: float) -> np.ndarray:
    c, s = math.cos(ang), math.sin(ang)
    return np.column_stack([c * xy[:, 0] - s * xy[:, 1], s * xy[:, 0] + c * xy[:, 1]])


def test_off_the_grid_the_way_back_gives_way_to_the_fallback_only_when_it_would_lose_separation():
    """Off the grid the replanner has no plan: it flies back to the nearest free cell centre (two waypoints), unless
    that way back, scored as flown, would lose separation and the least-risk manoeuvre scores better. The vehicle
    is 100 m outside the grid's -x edge heading away from it; an intruder comes down the edge toward it, across the
    turn the way back would fly. (The closed-loop case that found this, turning encounter k = 22, no longer leaves
    the grid since the fallback flies from the measured roll.)"""
    import dataclasses

    from test_sim_kinematic import FALLBACK

    import uavcosim.planner.lattice_replanner as LR
    from uavcosim.planner.protocol import Sensed, WorldView
    from uavcosim.scenario import parse_scenario

    sc = parse_scenario(FALLBACK, "fallback")
    sensed = Sensed(10.0, np.array([-100.0, 450.0]), math.pi, 0.0, 0.0, 0.0, np.array([-V, 0.0]))
    world = WorldView(10.0, np.array([[-100.0, 600.0]]), np.array([[0.0, -30.0]]), None, np.array([1100.0, 450.0]),
                      np.zeros(2))
    p = LR.LatticeReplanner(sc).plan(sensed, world)
    assert p.failed and len(p.waypoints_m) > 2                   # the least-risk manoeuvre, not the way back
    far = dataclasses.replace(world, intruder_pos_m=np.array([[1000.0, 50.0]]),
                              intruder_vel_mps=np.array([[0.0, -30.0]]))
    q = LR.LatticeReplanner(sc).plan(sensed, far)
    assert q.failed and len(q.waypoints_m) == 2 and q.waypoints_m[1, 0] > 0.0   # no conflict: straight back


def test_with_the_hold_fallback_no_plan_is_failed_for_a_least_risk_manoeuvre_that_will_not_fly(monkeypatch):
    """The cell-plan rule hands an unflyable plan to the least-risk fallback; with ``planner.fallback = "hold"``
    there is none to hand it to, so the least-risk manoeuvre is never even computed."""
    from test_sim_kinematic import FALLBACK

    import uavcosim.planner.lattice_replanner as LR
    from uavcosim.planner.protocol import Sensed, WorldView
    from uavcosim.scenario import parse_scenario

    def forbidden(*a, **kw):
        raise AssertionError("least_risk_path called with the hold fallback")

    monkeypatch.setattr(LR, "least_risk_path", forbidden)
    sc = parse_scenario({**FALLBACK, "planner": {"fallback": "hold"}}, "fallback-hold")
    lr = LR.LatticeReplanner(sc)
    for t in (0.0, 1.0, 2.0, 3.0):   # the head-on intruder: failed replans and plans from the cell among them
        lr.plan(Sensed(t, np.array([150.0 + V * t, 450.0]), 0.2, 0.0, 0.0, 0.0, np.array([V, 0.0])),
                WorldView(t, np.array([[400.0 - V * t, 455.0]]), np.array([[-30.0, 0.0]]), None,
                          np.array([1100.0, 450.0]), np.zeros(2)))


def _review_setup(intruder_xy, intruder_vel, fallback="least-risk"):
    """A replanner on the head-on scenario, a straight plan east from (150, 450) m at heading 0, its reference as
    the loop builds it from that state, and the world with one intruder."""
    from test_sim_kinematic import FALLBACK

    import uavcosim.planner.lattice_replanner as LR
    from uavcosim.planner.api import PlanStatus
    from uavcosim.planner.flatness import ReferenceStart
    from uavcosim.planner.protocol import Plan, WorldView
    from uavcosim.scenario import parse_scenario
    from uavcosim.sim import default_reference_builder

    sc = parse_scenario({**FALLBACK, "planner": {"fallback": fallback}}, "flown-check")
    lr = LR.LatticeReplanner(sc)
    build = default_reference_builder(sc)
    start = ReferenceStart(150.0, 450.0, 0.0, 0.0, 0.0, 0.0)
    wp = np.column_stack([np.linspace(150.0, 1100.0, 96), np.full(96, 450.0)])
    plan = Plan(t_s=5.0, waypoints_m=wp, status=PlanStatus.REACHED, curvature_feedforward=True)
    ref = build(wp, 5.0, start, curvature_feedforward=True)
    world = WorldView(5.0, np.array([intruder_xy], dtype=float), np.array([intruder_vel], dtype=float), None,
                      np.array([1100.0, 450.0]), np.zeros(2))
    return lr, plan, ref, start, world, build


def _least_separation_m(ref, world, t_s, span_s=10.0):
    ts = np.arange(0.0, span_s + 1e-9, 0.25)
    xy = ref.flown_xy_many(t_s + ts)
    ip = world.intruder_pos_m[0] + ts[:, None] * world.intruder_vel_mps[0]
    return float(np.min(np.hypot(*(xy - ip).T)))


def test_the_flown_check_replaces_a_plan_whose_reference_would_lose_separation():
    """A plan is checked as the aircraft will fly it, from its own state: a reference straight at a head-on
    intruder (8 s to the encounter, 5 m off the line) loses separation, the least-risk manoeuvre from the same
    state does better, and it is flown instead, as a failed replan's fallback is."""
    lr, plan, ref, start, world, build = _review_setup((870.0, 455.0), (-60.0, 0.0))
    assert _least_separation_m(ref, world, plan.t_s) < 10.0
    p2, ref2 = lr.review(plan, ref, start, world, build)
    assert p2.failed and p2.fallback and p2.curvature_feedforward and p2.timed_points_m is None
    assert ref2 is not ref and p2.waypoints_m is not plan.waypoints_m
    assert _least_separation_m(ref2, world, plan.t_s) > _least_separation_m(ref, world, plan.t_s) + 20.0
    assert lr._flown is None and lr._fallback is not None   # the next replan keeps the manoeuvre (or plans anew)
    # the reference of the manoeuvre starts from the aircraft's state
    s0 = ref2.sample(plan.t_s)
    assert (s0.x_m, s0.y_m, s0.yaw_rad) == pytest.approx((150.0, 450.0, 0.0), abs=1e-9)


def test_the_flown_check_keeps_a_plan_whose_reference_keeps_separation():
    """An intruder that passes 300 m to the side: the reference keeps the safety distance, the plan and its
    reference are returned as they are (the least-risk manoeuvre is not even asked for)."""
    lr, plan, ref, start, world, build = _review_setup((870.0, 750.0), (-60.0, 0.0))
    p2, ref2 = lr.review(plan, ref, start, world, build)
    assert p2 is plan and ref2 is ref


def test_the_flown_check_needs_the_least_risk_fallback_and_a_clearly_better_manoeuvre(monkeypatch):
    """With ``planner.fallback = "hold"`` there is nothing to fly instead; and a manoeuvre less than
    FLOWN_CHECK_MARGIN_M better than the reference is not flown."""
    import uavcosim.planner.lattice_replanner as LR

    lr, plan, ref, start, world, build = _review_setup((870.0, 455.0), (-60.0, 0.0), fallback="hold")
    p2, ref2 = lr.review(plan, ref, start, world, build)
    assert p2 is plan and ref2 is ref
    lr, plan, ref, start, world, build = _review_setup((870.0, 455.0), (-60.0, 0.0))
    monkeypatch.setattr(LR, "FLOWN_CHECK_MARGIN_M", 1e6)
    p2, ref2 = lr.review(plan, ref, start, world, build)
    assert p2 is plan and ref2 is ref


def test_the_flown_check_leaves_a_plan_that_is_as_close_on_its_own_clock():
    """The same head-on plan, timed as the MDP timed it (straight on at V from the aircraft): it comes as close on
    its own clock as its reference does, so the loss is the MDP's choice among the hypotheses, not the flight from
    the aircraft's state, and the plan is flown as it is. When the plan's own curve lies 80 m to the side (a plan
    that starts where the aircraft is not, as one from the vehicle's cell or a continuation can), it is clear on its
    own clock and the check acts."""
    import dataclasses

    lr, plan, ref, start, world, build = _review_setup((870.0, 455.0), (-60.0, 0.0))
    tms = plan.t_s + (plan.waypoints_m[:, 0] - 150.0) / V
    timed = dataclasses.replace(plan, timed_points_m=plan.waypoints_m, timed_times_s=tms)
    p2, ref2 = lr.review(timed, ref, start, world, build)
    assert p2 is timed and ref2 is ref
    late = dataclasses.replace(plan, timed_points_m=plan.waypoints_m + [0.0, 80.0], timed_times_s=tms)
    p3, _ = lr.review(late, ref, start, world, build)
    assert p3.failed and p3.fallback


def test_a_manoeuvre_dominates_a_reference_only_if_no_hypothesis_comes_nearer():
    """Two intruders, two hypotheses: A head-on on the reference's line, B 150 m to its south, still. A candidate
    straight along y = 450 m dominates the reference (itself); one that dodges A to the north (y = 520 m) comes
    no nearer to B and dominates; one that dodges south to y = 330 m is farther from A but 30 m from B, where
    the reference kept 150 m: it does not."""
    import dataclasses

    lr, plan, ref, start, world, build = _review_setup((870.0, 455.0), (-60.0, 0.0))
    world = dataclasses.replace(world, intruder_pos_m=np.array([[870.0, 455.0], [400.0, 300.0]]),
                                intruder_vel_mps=np.array([[-60.0, 0.0], [0.0, 0.0]]))
    tms = np.arange(0.0, 30.0 + 1e-9, 5.0 / V)
    x = 150.0 + V * tms

    def cand(y_end):
        y = 450.0 + (y_end - 450.0) * np.clip(tms / 3.0, 0.0, 1.0)
        return np.column_stack([x, y]), tms, 0.0

    assert lr._dominates(cand(450.0), ref, plan.t_s, world)
    assert lr._dominates(cand(520.0), ref, plan.t_s, world)
    assert not lr._dominates(cand(330.0), ref, plan.t_s, world)
