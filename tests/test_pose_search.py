"""The bank-limited path search (uavcosim/planner/pose_search.py), the flyability oracle built on it
(uavcosim/flyability.py), and the kinematic planner's last resort that flies it (lattice_replanner)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from uavcosim import simulate
from uavcosim.flyability import flyable
from uavcosim.planner.occupancy import turn_radius_m
from uavcosim.planner.pose_search import search_path
from uavcosim.scenario import parse_scenario

R_30 = turn_radius_m(30.0, math.radians(30.0))   # 158.96 m
CASES = json.loads((Path(__file__).parent / "data" / "search_rescue_cases.json").read_text())


def _curvature_ok(pts: np.ndarray, radius_m: float) -> float:
    """Largest curvature (1/m) of a polyline, from the turn of consecutive chords over their mean length."""
    d = np.diff(pts, axis=0)
    ln = np.hypot(d[:, 0], d[:, 1])
    keep = ln > 1e-6
    d, ln = d[keep], ln[keep]
    th = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return float(np.max(np.abs(np.diff(th)) / (0.5 * (ln[1:] + ln[:-1]))))


def _wall_world(dist_m: float, half_width_m: float = 60.0) -> dict:
    """A wall of +-half_width_m across the track, its face dist_m ahead of the start; the target behind it."""
    y0 = 750.0
    return {"grid": {"size": [60, 50]}, "uav": {"position_m": [200.0, y0], "heading_deg": 0.0},
            "target": {"position_m": [200.0 + dist_m + 400.0, y0]},
            "forbidden": [{"min_m": [200.0 + dist_m, y0 - half_width_m], "max_m": [260.0 + dist_m, y0 + half_width_m]}]}


# At the 30 deg limit (R = 159 m) a hard turn is R - sqrt(R^2 - D^2) to the side D ahead: 60 m at D = 124 m.
@pytest.mark.parametrize("headings", [48, 72])
@pytest.mark.parametrize("dist_m, reachable", [(105.0, False), (120.0, False), (128.0, True), (150.0, True)])
def test_a_wall_ahead_is_avoidable_exactly_when_a_hard_turn_clears_it(dist_m, reachable, headings):
    sc = parse_scenario(_wall_world(dist_m), "wall")
    side = R_30 - math.sqrt(R_30 ** 2 - dist_m ** 2)
    assert (side > 60.0) == reachable             # the analytic answer the case was built on
    got = flyable(sc, headings=headings)
    assert got.reachable == reachable
    assert got.turn_radius_m == pytest.approx(R_30)
    if reachable:   # at least the straight line, at most a detour round the wall
        assert 400.0 + dist_m - 30.0 <= got.path_length_m <= 400.0 + dist_m + 400.0


def test_a_roll_in_lead_or_a_lower_roll_limit_makes_a_marginal_wall_unavoidable():
    sc = parse_scenario(_wall_world(135.0), "wall")
    assert flyable(sc).reachable
    assert not flyable(sc, lead_m=20.0).reachable      # 20 m straight first: 115 m of turning left
    assert not flyable(sc, roll_deg=25.0).reachable    # R = 197 m: 50 m to the side at 135 m
    assert not flyable(sc, margin_m=15.0).reachable    # a 75 m half-width


def _bend(branch_x: tuple[float, float]) -> dict:
    """A 40 m corridor along y = 300 from the start; a branch up at branch_x leads to the target; walls elsewhere."""
    a, b = branch_x
    return {"grid": {"size": [30, 20]}, "uav": {"position_m": [45.0, 300.0], "heading_deg": 0.0},
            "target": {"position_m": [0.5 * (a + b), 520.0], "capture_radius_m": 15.0},
            "forbidden": [{"min_m": [0.0, 0.0], "max_m": [900.0, 280.0]},
                          {"min_m": [0.0, 320.0], "max_m": [a, 600.0]},
                          {"min_m": [b, 280.0], "max_m": [900.0, 600.0]}]}


def test_a_right_angle_bend_narrower_than_the_turn_radius_cannot_be_flown():
    narrow = parse_scenario(_bend((560.0, 600.0)), "narrow bend")
    wide = parse_scenario(_bend((300.0, 700.0)), "wide bend")
    assert not flyable(narrow, outside_m=0.0).reachable
    got = flyable(wide, outside_m=0.0)
    assert got.reachable
    assert got.path_length_m < 700.0


def _straight(**kw):
    return search_path(np.array([0.0, 0.0]), 0.0, np.array([600.0, 0.0]), 20.0, 200.0, np.zeros((0, 4)),
                       (-500.0, -500.0, 1100.0, 500.0), speed_mps=30.0, **kw)


def test_in_open_space_the_path_is_the_straight_line():
    got = _straight()
    assert got.found and 580.0 <= got.length_m <= 582.0   # the disc is entered between two checked points
    assert np.max(np.abs(got.points_m[:, 1])) < 0.5   # a turning last arc can tie with the straight one
    assert np.max(np.diff(np.hypot(*np.diff(got.points_m, axis=0).T))) <= 2.0 + 1e-9


def test_an_intruder_is_avoided_where_and_when_it_is():
    t = np.arange(0.0, 60.0, 0.25)
    still = np.broadcast_to(np.array([300.0, 0.0]), (len(t), 1, 2))
    got = _straight(tracks_m=still, safety_m=50.0)
    assert got.found
    assert np.min(np.hypot(got.points_m[:, 0] - 300.0, got.points_m[:, 1])) >= 50.0
    assert got.length_m > 585.0
    assert _curvature_ok(got.points_m, 200.0) <= 1.0 / 200.0 * 1.02
    # the same intruder, but gone after 5 s: the vehicle (at 150 m then) flies straight through where it was
    early = np.where((t < 5.0)[:, None, None], still, np.array([5000.0, 5000.0]))
    assert _straight(tracks_m=early, safety_m=50.0).length_m <= 582.0
    # and one that arrives at 300 m only when the vehicle does (10 s) is avoided again
    late = np.where((t >= 8.0)[:, None, None], still, np.array([5000.0, 5000.0]))
    assert _straight(tracks_m=late, safety_m=50.0).length_m > 585.0


def test_paths_turn_no_tighter_than_the_radius_and_keep_out_of_the_rectangles():
    rng = np.random.default_rng(3)
    for _ in range(12):
        rects = []
        for _ in range(4):
            x0, y0 = rng.uniform(150.0, 700.0), rng.uniform(-300.0, 250.0)
            rects.append([x0, y0, x0 + rng.uniform(30, 120), y0 + rng.uniform(30, 200)])
        rects = np.array(rects)
        got = search_path(np.array([0.0, 0.0]), rng.uniform(-0.5, 0.5), np.array([900.0, rng.uniform(-200, 200)]),
                          20.0, 180.0, rects, (-300.0, -400.0, 1200.0, 400.0), speed_mps=30.0)
        if not got.found:
            continue
        p = got.points_m
        assert _curvature_ok(p, 180.0) <= 1.0 / 180.0 * 1.02
        for r in rects:
            inside = (p[:, 0] >= r[0]) & (p[:, 0] <= r[2]) & (p[:, 1] >= r[1]) & (p[:, 1] <= r[3])
            assert not inside.any()
        assert np.all(np.hypot(*np.diff(p, axis=0).T) <= 2.0 + 1e-9)


def test_bad_search_input_is_refused():
    with pytest.raises(ValueError, match="radius"):
        search_path(np.zeros(2), 0.0, np.ones(2) * 100, 10.0, 0.0, np.zeros((0, 4)), (0, 0, 1, 1), speed_mps=30.0)
    with pytest.raises(ValueError):
        flyable(parse_scenario(_wall_world(150.0), "wall"), roll_deg=95.0)


@pytest.mark.parametrize("name", ["edge_corridor", "pocket", "emergency_roll", "corner_after_connectors"])
def test_where_the_lattice_has_no_path_the_searched_path_is_flown(name):
    """Random scenarios the lattice alone clipped or orbited (a one-cell corridor along the grid's edge, a pocket
    the lattice cannot enter, a start that needs more than the reference roll, a corner cut after the connectors
    failed): with the last-resort search every one is reached without touching a block."""
    sc = parse_scenario(CASES[name]["document"], name)
    s = simulate(sc, plant="simplified", progress=False)
    assert s.summary.outcome == "reached_target"
    assert s.summary.collision_free and s.summary.min_forbidden_clearance_m > 0.0
    assert s.summary.search_s > 0.0
    ch = s.channels
    emergency = 25.0 + 0.5 * (30.0 - 25.0)   # the emergency path's radius; its reference may bank 1.5 deg more
    assert np.max(np.abs(ch["roll_ref_deg"])) <= emergency + 1.5 + 1e-6
    if name == "emergency_roll":
        assert np.max(np.abs(ch["roll_ref_deg"])) > 25.0 + 0.5


def test_the_memory_estimate_holds_the_search_at_its_largest():
    from uavcosim.planner import lattice_replanner as lr
    from uavcosim.scenario import KINEMATIC_SEARCH_BYTES, memory_estimate

    assert KINEMATIC_SEARCH_BYTES == 4 * lr.SEARCH_MAX_BINS + 40 * (3 * lr.SEARCH_BUDGET + 2)
    terms = {t.name: t.bytes for t in memory_estimate(parse_scenario(_wall_world(150.0), "wall"))}
    assert terms["the last-resort path search"] == KINEMATIC_SEARCH_BYTES


def test_a_reaching_plan_that_misses_the_capture_disc_is_searched_into_it(monkeypatch):
    """A target 58 m below a block, approached in a sustained turn: the lattice plan passed 24.7 m from it (inside
    the capture radius less the 5 m allowance) and JSBSim flew 35-39 m from it on every lap until the timeout. The
    plan's end is now searched into half the capture radius. (The loop check and the near-pass search, which also
    catch the laps once a plan loops back, are switched off here, so that the test is the terminal search's.)"""
    from uavcosim.planner import lattice_replanner

    monkeypatch.setattr(lattice_replanner, "LOOP_LENGTH_FACTOR", 1e9)
    monkeypatch.setattr(lattice_replanner, "NEAR_PASS_RADII", 0.0)
    sc = parse_scenario(CASES["target_below_block"]["document"], "target_below_block")
    s = simulate(sc, plant="jsbsim", progress=False).summary
    assert s.outcome == "reached_target" and s.collision_free


def test_a_target_inside_a_blocks_margin_is_still_reached():
    """A target 4.2 m from a block's corner (inside the 5 m margin, its 30 m capture disc mostly free): its cell was
    an obstacle, no plan reached, and the run wandered until the timeout. A target outside every rectangle now
    keeps its cell free."""
    sc = parse_scenario(CASES["target_at_block_corner"]["document"], "target_at_block_corner")
    s = simulate(sc, plant="simplified", progress=False).summary
    assert s.outcome == "reached_target" and s.collision_free


@pytest.mark.parametrize("loop_factor", [None, 3.0], ids=["default", "threshold-3x"])
def test_plans_that_loop_round_narrow_gaps_give_way_to_the_search(monkeypatch, loop_factor):
    """A target behind gaps of 40-50 m: with the slip risk past the blocks the MDP's every plan reached it by a
    loop of about 5 km, and the vehicle circled for 200 s. A reaching plan longer than 2x the straight distance
    (plus a turn circle) gives way to the searched path when that is under half as long, and the searched path in
    flight is kept against any plan twice its length (without that, once the step reward was discounted per layer,
    the 5 km plans fell under the loop threshold of the time, 3x, after each lap, took over again, and the vehicle
    circled: the second case flies at that threshold, where only the rule in flight brings it in)."""
    from uavcosim.planner import lattice_replanner

    if loop_factor is not None:
        monkeypatch.setattr(lattice_replanner, "LOOP_LENGTH_FACTOR", loop_factor)
    sc = parse_scenario(CASES["looping_plans"]["document"], "looping_plans")
    s = simulate(sc, plant="simplified", progress=False).summary
    assert s.outcome == "reached_target" and s.collision_free
    assert s.search_s > 0.0


@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
def test_a_start_only_an_escape_clears_is_flown_within_the_roll_limit(plant):
    """A block 140 m ahead spanning +-90 m of the track, 97 m below the grid's edge (random seed 7 #5): no path at
    27.5° with the reference's 25.7 m roll-in, inside the grid or out of it. The escape (29°, a 1 s roll shaping:
    10.3 m of roll-in, up to a turn radius outside the grid) clears it; the flown roll stays within the 30° limit."""
    sc = parse_scenario(CASES["escape"]["document"], "escape")
    lead_m = lambda settle_s: 30.0 * 2.0 * settle_s / 5.83   # noqa: E731 - the roll filter's mean delay, flown at V
    assert not flyable(sc, roll_deg=27.5, margin_m=5.0, lead_m=lead_m(2.5)).reachable
    assert flyable(sc, roll_deg=29.0, margin_m=5.0, lead_m=lead_m(1.0)).reachable
    r = simulate(sc, plant=plant, progress=False)
    s = r.summary
    assert s.outcome == "reached_target" and s.collision_free and s.min_forbidden_clearance_m > 0.0
    assert s.search_s > 0.0
    ch = r.channels
    assert 28.5 < np.max(np.abs(ch["roll_ref_deg"])) <= 29.0 + 1e-6
    assert s.max_abs_roll_deg <= sc.controller.max_roll_deg
    assert np.max(ch["y_m"]) > sc.grid.extent_m[1]      # the way out is over the grid's edge


def test_without_the_escape_that_start_clips_the_block(monkeypatch):
    """The same start with the escape switched off (its limit no higher than the emergency one): the block is hit."""
    from uavcosim.planner import lattice_replanner

    monkeypatch.setattr(lattice_replanner, "SEARCH_ESCAPE_ROLL_MARGIN_DEG", 2.5)
    s = simulate(parse_scenario(CASES["escape"]["document"], "escape"), plant="simplified", progress=False).summary
    assert not s.collision_free


def test_an_escape_brings_back_a_start_that_the_grids_edge_boxes_in(monkeypatch):
    """Random seed 16 #10 (a seed the work was not tuned on): a start heading for the grid's edge 100 m ahead; at
    the reference limits it left the grid and clipped a block by 13.3 m on the way back. Boxed in by the edge off
    the grid, the escape (up to a turn radius outside it, beyond the emergency limit) brings it back clear; without
    the escape the block is clipped again."""
    from uavcosim.planner import lattice_replanner

    sc = parse_scenario(CASES["escape_start_clip"]["document"], "escape_start_clip")
    r = simulate(sc, plant="simplified", progress=False)
    s = r.summary
    assert s.outcome == "reached_target" and s.collision_free
    assert np.max(np.abs(r.channels["roll_ref_deg"])) > 27.5 + 0.1
    assert s.max_abs_roll_deg <= sc.controller.max_roll_deg
    monkeypatch.setattr(lattice_replanner, "SEARCH_ESCAPE_ROLL_MARGIN_DEG", 2.5)
    assert not simulate(sc, plant="simplified", progress=False).summary.collision_free


EMERGENCY = Path(__file__).parent / "data" / "emergency_clearance.toml"


@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
def test_an_emergency_path_keeps_roll_to_track_it_with_and_clears_the_block(plant):
    """Boxed in by three rectangles at the start (a stress campaign's encounter), no path exists at the reference
    limits and the emergency path (on the turn radius of 27.5°) passes 5.1 m from a rectangle. Its reference may
    bank 1.5° further (29°): it tracks the path, the rectangle is cleared, and the flown roll stays within the
    aircraft's 30°."""
    from uavcosim.scenario import load_scenario

    sc = load_scenario(EMERGENCY)
    r = simulate(sc, plant=plant, progress=False)
    s = r.summary
    assert s.outcome == "reached_target" and s.collision_free and s.min_forbidden_clearance_m > 1.0, s
    assert 27.5 + 0.1 < np.max(np.abs(r.channels["roll_ref_deg"])) <= 29.0 + 1e-6
    assert s.max_abs_roll_deg <= sc.controller.max_roll_deg


def test_an_emergency_path_bounded_at_its_own_limit_is_flown_into_the_block(monkeypatch):
    """The same start with the emergency reference bounded at the path's own 27.5°: no roll is left to correct,
    the reference runs wide in the turn, and the flight enters the rectangle (1.7 m)."""
    from uavcosim.planner import lattice_replanner
    from uavcosim.scenario import load_scenario

    monkeypatch.setattr(lattice_replanner, "SEARCH_EMERGENCY_TRACKING_DEG", 0.0)
    s = simulate(load_scenario(EMERGENCY), plant="simplified", progress=False).summary
    assert s.min_forbidden_clearance_m < 0.0 and not s.collision_free, s.min_forbidden_clearance_m


def test_a_plans_roll_shaping_reaches_the_reference_builders():
    """``Plan.roll_settling_s`` goes to the reference: a 1 s shaping rolls into a turn faster than the default 2.5 s
    (flatness), and the paper's builder takes it as its settling floor (``min_settling_s``)."""
    from uavcosim.planner.flatness import ReferenceStart
    from uavcosim.planner.paper_reference import build_paper_reference
    from uavcosim.sim import default_reference_builder

    sc = parse_scenario(_wall_world(300.0), "wall")
    build = default_reference_builder(sc, replan=True)
    # a quarter circle of 200 m radius to the left, straight in from 20 m behind the start
    a = np.linspace(0.0, math.pi / 2.0, 40)
    wp = np.vstack([[[-20.0, 0.0]], np.column_stack([200.0 * np.sin(a), 200.0 * (1.0 - np.cos(a))])])
    start = ReferenceStart(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    slow = build(wp, 0.0, start, curvature_feedforward=True)
    fast = build(wp, 0.0, start, curvature_feedforward=True, roll_settling_s=1.0)
    t = np.array([0.5, 1.0])
    assert np.all(np.abs([fast.sample(x).roll_rad for x in t]) > np.abs([slow.sample(x).roll_rad for x in t]) + 0.02)
    p_default = build_paper_reference(wp, 0.0, start, 30.0, math.radians(25.0))
    p_asked = build_paper_reference(wp, 0.0, start, 30.0, math.radians(25.0), roll_settling_time_s=1.0)
    p_floor = build_paper_reference(wp, 0.0, start, 30.0, math.radians(25.0), min_settling_s=1.0)
    rolls = [[ref.sample(x).roll_rad for x in np.arange(0.0, 10.0, 0.5)] for ref in (p_default, p_asked, p_floor)]
    assert rolls[1] == rolls[2] and rolls[1] != rolls[0]


def test_a_sharp_capture_is_not_flown_at_the_escapes_limit():
    """Random seed 14 #31 (unseen): 190 m from the target the searches at 25° and 27.5° find no way into its
    capture disc, but the vehicle is not boxed in. Without that condition the escape flew the capture at 29°,
    30 m off its path, missed the target, left the grid and took 141 s; with it the plan from the cell captures the
    target at 32.7 s, and the roll reference stays within the emergency limit."""
    from uavcosim.planner import lattice_replanner

    sc = parse_scenario(CASES["sharp_capture"]["document"], "sharp_capture")
    planner_pose = (721.0, 348.0, math.radians(8.0))
    rects = lattice_replanner.inflate_rects(sc.forbidden, 5.0)
    w, h = sc.grid.extent_m
    r_em = turn_radius_m(30.0, math.radians(27.5))
    assert not lattice_replanner._boxed_in(planner_pose[:2], planner_pose[2], 25.7, r_em, rects, (0.0, 0.0, w, h))
    r = simulate(sc, plant="simplified", progress=False)
    s = r.summary
    assert s.outcome == "reached_target" and s.collision_free and s.time_to_target_s < 40.0
    assert np.max(np.abs(r.channels["roll_ref_deg"])) <= 27.5 + 1e-6


def test_boxed_in_needs_every_way_out_blocked():
    """The escape's condition on a wall 140 m ahead and +-90 m wide: boxed in at 27.5° with the 26 m roll-in; not
    with the wall 300 m ahead, nor with the wall narrow enough to turn past on one side, nor with no wall."""
    from uavcosim.planner.lattice_replanner import _boxed_in

    r_em = turn_radius_m(30.0, math.radians(27.5))
    bounds = (-1e4, -1e4, 1e4, 1e4)
    wall = lambda d, lo, hi: np.array([[d, lo, d + 60.0, hi]])   # noqa: E731
    assert _boxed_in((0.0, 0.0), 0.0, 25.7, r_em, wall(140.0, -90.0, 90.0), bounds)
    assert not _boxed_in((0.0, 0.0), 0.0, 25.7, r_em, wall(300.0, -90.0, 90.0), bounds)
    assert not _boxed_in((0.0, 0.0), 0.0, 25.7, r_em, wall(140.0, -90.0, 10.0), bounds)
    assert not _boxed_in((0.0, 0.0), 0.0, 25.7, r_em, np.zeros((0, 4)), bounds)
    # the grid's edge counts: the same narrow wall with the edge 60 m to the left
    assert _boxed_in((0.0, 0.0), 0.0, 25.7, r_em, wall(140.0, -90.0, 10.0), (-1e4, -1e4, 1e4, 60.0))


def _moving_target_search(monkeypatch, searches: int):
    """The last-resort search from (150, 450) m heading east toward a target at (1100, 450) m moving north at
    8 m/s (no intruder): (the planner, the found path's points and absolute times, the target's velocity)."""
    from uavcosim.planner import lattice_replanner as LR

    monkeypatch.setattr(LR, "MOVING_TARGET_SEARCHES", searches)
    sc = parse_scenario({"grid": {"size": [40, 30]}, "uav": {"position_m": [150.0, 450.0], "heading_deg": 0.0},
                         "target": {"position_m": [1100.0, 450.0], "velocity_mps": [0.0, 8.0]}}, "moving")
    core = LR.LatticeReplanner(sc).core
    tv = np.array([0.0, 8.0])
    got = LR._search_rescue(core, 0.0, np.array([150.0, 450.0]), 0.0, np.zeros((0, 2)), np.zeros((0, 2)), None,
                            np.array([1100.0, 450.0]), 50.0, tv)
    assert got is not None
    return core, got, tv


def test_the_last_resort_search_aims_at_where_a_moving_target_will_be(monkeypatch):
    """Aimed at the target where it is now, the path arrives (about 32 s later) some 250 m from it; aimed again at
    where it is predicted at that arrival, the path ends inside its capture radius (less the tracking allowance) at
    its own arrival. The kept searched path is dropped once its end no longer meets the target's prediction."""
    from uavcosim.planner import lattice_replanner as LR
    from uavcosim.planner.occupancy import TRACKING_ALLOWANCE_M

    core, (pts, times, *_), tv = _moving_target_search(monkeypatch, 1)
    stale = math.hypot(*(pts[-1] - (np.array([1100.0, 450.0]) + times[-1] * tv)))
    assert stale > 200.0
    stale_path = (pts, times, None, None, False)
    core, (pts, times, *_), tv = _moving_target_search(monkeypatch, 2)
    capture = core.scenario.target.capture_radius_m - TRACKING_ALLOWANCE_M
    assert math.hypot(*(pts[-1] - (np.array([1100.0, 450.0]) + times[-1] * tv))) <= capture
    args = (core, stale_path, 0.0, np.array([150.0, 450.0]), 0.0, np.zeros((0, 2)), np.zeros((0, 2)), None, 50.0,
            np.array([1100.0, 450.0]))
    assert LR._continue_search(*args, np.zeros(2)) is not None   # a still target: the path still ends in its disc
    assert LR._continue_search(*args, tv) is None
