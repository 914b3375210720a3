"""Losses of separation of the standard campaign that came from the planner, not from physics, stay fixed.

Each case is an encounter of ``campaign_standard`` (an intruder that changes course a few seconds before closest
approach) that lost separation before the fix (``docs/kinematic-planner.md``, "Late manoeuvres"), flown with
avoidance on as the campaign flies it. With the fix it keeps the safety distance; with that one fix switched off
it loses it again, so each test guards its own mechanism:

- ``CLEARANCE_ALLOWANCE_M``: the continuation, the connectors and the plan kept on its side are checked 10 m
  beyond the safety distance first (checked at the safety distance, the accepted paths were flown inside it);
- the replan on an intruder's newly detected turn and the tracker's 0.5 s span (``TRACKER_MIN_SPAN_S``);
- an unflyable plan from the vehicle's cell gives way to the least-risk fallback when that keeps the safety
  distance less the allowance (``CELL_PLAN_MAX_HEADING_ERROR_RAD``, ``CELL_PLAN_FALLBACK_MIN_SCORE_M``; session 13:
  1153 was an NMAC at 20.5 m).

- the flown check (``LatticeReplanner.review``, session 19): a plan whose reference, flown from the aircraft's
  state, loses separation is planned again from that state, or gives way to the least-risk manoeuvre (597, the
  campaign's NMAC before it). The tests of the rules above switch it off, so that each tests its own rule.

1153 and 1109 are flown without the roll-out fan (``ROLL_OUT_FAN_WINDOW_S`` = 0: the line and the arc alone, as
when their rules were made), where each rule is what keeps the safety distance. With the fan, 1109 no longer needs
its rule (121.8 m, no planner failure), and 1153 loses separation whatever the rule: the intruder's roll-outs cover
everything ahead of the UAV when its turn is detected, no path is free, and the least-risk fallback turns to the
side the intruder then turned to (42.2 m; ``docs/kinematic-planner.md``, "Roll-outs between the line and the arc").
"""

from __future__ import annotations

import math

import pytest

import uavcosim.planner.lattice_replanner as lattice
import uavcosim.planner.occupancy as occupancy
import uavcosim.planner.pose_search as pose_search
import uavcosim.sim as sim
from uavcosim.campaign.fly import arm_metrics
from uavcosim.campaign.model import encounter_scenarios
from uavcosim.campaign.spec import load_campaign
from uavcosim.resources import SHIPPED_SCENARIO_DIR

STANDARD = SHIPPED_SCENARIO_DIR / "campaigns" / "campaign_standard.toml"
SAFETY_M = 50.0


def min_separation_m(k: int) -> float:
    c = load_campaign(STANDARD)
    on, _, d = encounter_scenarios(c, k)
    res = sim.simulate(on, plant="simplified", progress=False)
    m = arm_metrics(res, d.document, c.campaign.nmac_m)
    assert m["reached"], m
    return m["min_sep_m"]


def _without_the_flown_check(monkeypatch) -> None:
    """The flown check (``LatticeReplanner.review``, session 19) off, so that each rule here is tested alone, as it
    was made (with the check on, 595 and 938 still lose separation without the allowance: 49.8 and 49.5 m)."""
    monkeypatch.setattr(lattice, "FLOWN_CHECK_MARGIN_M", math.inf)


def _without_the_fan(monkeypatch) -> None:
    for mod in (occupancy, pose_search):
        monkeypatch.setattr(mod, "ROLL_OUT_FAN_WINDOW_S", 0.0)


@pytest.mark.parametrize("k, switch_off", [
    (595, lambda mp: mp.setattr(lattice, "CLEARANCE_ALLOWANCE_M", 0.0)),
    (938, lambda mp: mp.setattr(lattice, "CLEARANCE_ALLOWANCE_M", 0.0)),
    (1598, lambda mp: (mp.setattr(sim, "MIN_TURN_RATE_RPS", math.inf),
                                        mp.setattr(sim, "TRACKER_MIN_SPAN_S", 1.0))),
    (1153, lambda mp: mp.setattr(lattice, "CELL_PLAN_MAX_HEADING_ERROR_RAD", math.inf)),
], ids=["allowance-595", "allowance-938", "turn-onset-1598", "cell-plan-1153"])
def test_a_planner_made_loss_stays_fixed_and_comes_back_without_its_fix(monkeypatch, k, switch_off):
    _without_the_flown_check(monkeypatch)
    if k == 1153:
        _without_the_fan(monkeypatch)
    fixed = min_separation_m(k)
    assert fixed >= SAFETY_M, fixed
    switch_off(monkeypatch)
    assert min_separation_m(k) < SAFETY_M


def test_an_unflyable_cell_plan_gives_way_only_to_a_fallback_that_keeps_clear(monkeypatch):
    """Encounter 1109: failing every unflyable plan from the cell, whatever the fallback scores, flew it to 16.4 m
    (62.4 m without the rule); with the fallback's score required to be within the allowance of the safety distance
    it keeps 55.7 m (without the roll-out fan; with it, 121.8 m with no failed replan)."""
    _without_the_flown_check(monkeypatch)
    _without_the_fan(monkeypatch)
    assert min_separation_m(1109) >= SAFETY_M
    monkeypatch.setattr(lattice, "CELL_PLAN_FALLBACK_MIN_SCORE_M", -math.inf)
    assert min_separation_m(1109) < SAFETY_M


def test_the_paper_model_does_not_replan_on_a_detected_turn(monkeypatch):
    """The paper model predicts straight lines (its grid has no arcs), so a detected turn is no news to it: its flight
    of the turning-intruder scenario is the same to the bit with the turn trigger switched off."""
    import numpy as np

    from uavcosim.scenario import load_scenario, replace

    sc = replace(load_scenario("uavcosim/scenarios/turning_intruder.toml"), **{"planner.model": "paper"})
    default = sim.simulate(sc, plant="simplified", progress=False)
    monkeypatch.setattr(sim, "MIN_TURN_RATE_RPS", math.inf)
    without = sim.simulate(sc, plant="simplified", progress=False)
    assert len(default.plans) == len(without.plans)
    for name in ("x_m", "y_m", "roll_deg"):
        np.testing.assert_array_equal(default[name], without[name])


def test_the_flown_check_keeps_the_campaigns_nmac_away_and_it_comes_back_without_it(monkeypatch):
    """Encounter 597 (the intruder's course jumps 97 deg 5.2 s before the closest approach): the new conflict's
    plan, from the vehicle's cell, started 14 m and 28 deg off the aircraft's state; on its own clock it kept 106 m
    from the new line, but its reference, flown from the aircraft's state, came within 15 m of it. The flown check
    (``LatticeReplanner.review``) flies the least-risk manoeuvre instead: 34.9 m, no NMAC (a loss of separation
    still; the best hard turn gets 62.6 m). Without the check it is the campaign's NMAC again (19.4 m)."""
    nmac_m = load_campaign(STANDARD).campaign.nmac_m
    final = []   # the plan flown at each replan: the planner's, or its review's
    plan, review = lattice.LatticeReplanner.plan, lattice.LatticeReplanner.review

    def plan_spy(self, sensed, world):
        final.append([plan(self, sensed, world), False])
        return final[-1][0]

    def review_spy(self, p, reference, start, world, build):
        p2, r2 = review(self, p, reference, start, world, build)
        final[-1] = [p2, p2 is not p]
        return p2, r2

    monkeypatch.setattr(lattice.LatticeReplanner, "plan", plan_spy)
    monkeypatch.setattr(lattice.LatticeReplanner, "review", review_spy)
    c = load_campaign(STANDARD)
    res = sim.simulate(encounter_scenarios(c, 597)[0], plant="simplified", progress=False)
    assert arm_metrics(res, encounter_scenarios(c, 597)[2].document, nmac_m)["min_sep_m"] >= nmac_m
    # the summary counts the plans failed by the check as failed replans
    assert any(p.failed and by_review for p, by_review in final)
    assert res.summary.planner_failures == sum(p.failed for p, _ in final)
    monkeypatch.setattr(lattice, "FLOWN_CHECK_MARGIN_M", math.inf)
    assert min_separation_m(597) < nmac_m

