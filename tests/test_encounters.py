"""The manoeuvring-intruder encounter generator (uavcosim.encounters) and the sweep tool's core."""

from __future__ import annotations

import copy
import importlib.util
import json
import math
import time

import numpy as np
import pytest

from tests.conftest import ROOT
from uavcosim.encounters import (
    TURN_RATE_KEY,
    EncounterParams,
    flight_metrics,
    generate,
    intruder_track,
    make_encounter,
)
from uavcosim.planner.predict import predict_conflicts
from uavcosim.scenario import parse_scenario
from uavcosim.world import intruder_state

PARAMS = EncounterParams()
BATCH = 50


@pytest.fixture(scope="module")
def batch():
    return [generate(PARAMS, 3, k) for k in range(BATCH)]


def _straight(doc, t):
    u = doc["uav"]
    h = math.radians(u["heading_deg"])
    return np.asarray(u["position_m"]) + np.asarray(t)[:, None] * u["speed_mps"] * np.array([math.cos(h), math.sin(h)])


def _world_track(doc, t):
    """The intruder's true track as the simulator moves it (uavcosim.world), not the generator's own function."""
    sc = parse_scenario(doc, source="test")
    return intruder_state(sc.intruders[0], t)


def test_same_arguments_same_document_and_k_changes_it():
    hash(PARAMS)   # frozen and hashable: a key of a cache or a campaign
    a = make_encounter(PARAMS, 1, 4)
    b = make_encounter(PARAMS, 1, 4)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    # no shared state: drawing others in between changes nothing
    for k in range(5):
        make_encounter(PARAMS, 9, k)
    np.random.seed(123)  # noqa: NPY002 - global state must not matter
    assert json.dumps(make_encounter(PARAMS, 1, 4), sort_keys=True) == json.dumps(a, sort_keys=True)
    others = {json.dumps(make_encounter(PARAMS, 1, k), sort_keys=True) for k in range(6)}
    assert len(others) == 6
    assert json.dumps(make_encounter(PARAMS, 2, 4), sort_keys=True) != json.dumps(a, sort_keys=True)
    # a mutated copy does not leak into the next call
    c = make_encounter(PARAMS, 1, 4)
    c["intruders"][0]["position_m"][0] += 1.0
    assert make_encounter(PARAMS, 1, 4) == a


def test_every_encounter_validates_and_conflicts_by_construction(batch):
    r_safe = PARAMS.safety_distance_m
    for enc in batch:
        doc = enc.document
        sc = parse_scenario(copy.deepcopy(doc), source=doc["name"])
        assert len(sc.intruders) == 1
        # independent recomputation: straight UAV until it reaches the target vs the simulator's intruder track
        length = math.dist(doc["uav"]["position_m"], doc["target"]["position_m"])
        t = np.arange(0.0, (length - sc.target.capture_radius_m) / doc["uav"]["speed_mps"], 0.01)
        own = _straight(doc, t)
        ipos, _ = _world_track(doc, t)
        sep = np.hypot(*(ipos - own).T)
        assert sep.min() < r_safe, doc["name"]
        assert sep.min() == pytest.approx(enc.info.unavoided_min_sep_m, abs=0.5)
        assert sep[0] > r_safe
        # the closest approach is where it was put: the CPA time and the miss distance
        assert t[np.argmin(sep)] == pytest.approx(enc.info.t_cpa_s, abs=0.05)
        assert sep.min() == pytest.approx(enc.info.miss_distance_m, abs=0.5)
        assert sep.min() <= PARAMS.miss_distance_m[1] + 0.5
        # the UAV's line heads for the target
        d = np.asarray(doc["target"]["position_m"]) - np.asarray(doc["uav"]["position_m"])
        assert math.degrees(math.atan2(d[1], d[0])) == pytest.approx(doc["uav"]["heading_deg"], abs=1e-6)


def test_the_maneuver_is_5_to_20_s_before_the_cpa_and_changes_the_prediction(batch):
    r_safe, look = PARAMS.safety_distance_m, PARAMS.lookahead_s
    leads, changes = [], []
    for enc in batch:
        doc = enc.document
        (man,) = doc["intruders"][0]["maneuvers"]
        own = _straight(doc, np.array([0.0, enc.info.t_cpa_s]))
        ipos, _ = _world_track(doc, np.array([0.0, enc.info.t_cpa_s]))
        t_cpa = enc.info.t_cpa_s
        lead = t_cpa - man["at_s"]
        assert 5.0 <= lead <= 20.0
        leads.append(lead)
        # constant-velocity predictions just before and just after the manoeuvre, from the true states
        h = math.radians(doc["uav"]["heading_deg"])
        v_own = doc["uav"]["speed_mps"] * np.array([math.cos(h), math.sin(h)])
        tb, ta = man["at_s"] - 1e-6, man["at_s"] + 1e-6
        pb, vb = _world_track(doc, np.array([tb]))
        pa, va = _world_track(doc, np.array([ta]))
        before = predict_conflicts(_straight(doc, [tb])[0], v_own, pb, vb, r_safe, look)
        after = predict_conflicts(_straight(doc, [ta])[0], v_own, pa, va, r_safe, look)
        assert not before.conflict[0] and after.conflict[0]
        t_pre = np.linspace(0.0, man["at_s"], 200)
        assert np.hypot(*(_world_track(doc, t_pre)[0] - _straight(doc, t_pre)).T).min() > r_safe
        assert after.miss_m[0] == pytest.approx(enc.info.miss_distance_m, abs=0.01)
        assert after.t_cpa_s[0] == pytest.approx(lead, abs=0.01)
        changes.append(abs(math.degrees(math.atan2(va[0, 1], va[0, 0]) - math.atan2(vb[0, 1], vb[0, 0]))))
        assert own.shape == ipos.shape
    assert max(leads) - min(leads) > 8.0   # the lead times spread over the range
    assert all(c > 1.0 for c in changes)   # the course really changes


def test_params_round_trip_through_a_plain_dict():
    p = EncounterParams(turns=True, lead_s=(6.0, 12.0), planner=(("backtracking", False),))
    d = json.loads(json.dumps(p.to_dict()))   # as a campaign file would give it: lists, not tuples
    assert EncounterParams.from_dict(d) == p
    assert make_encounter(EncounterParams.from_dict(d), 1, 0) == make_encounter(p, 1, 0)
    assert make_encounter(p, 1, 0)["planner"]["backtracking"] is False
    with pytest.raises(ValueError, match="lead_time"):
        EncounterParams.from_dict({"lead_time": (5, 20)})


def test_geometry_is_varied(batch):
    cross = np.abs([e.info.crossing_angle_deg for e in batch])
    assert cross.min() < 45.0 and cross.max() > 135.0   # overtaking-like and head-on-like encounters
    assert len({round(e.info.miss_distance_m, 3) for e in batch}) == BATCH


def test_clutter_puts_one_block_off_the_start_the_target_and_the_cpa():
    p = EncounterParams(clutter=True)
    for k in range(20):
        enc = generate(p, 2, k)
        doc = enc.document
        (rect,) = doc["forbidden"]
        sc = parse_scenario(copy.deepcopy(doc), source="clutter")   # start and target outside: validated
        own_cpa = _straight(doc, [enc.info.t_cpa_s])[0]
        lo, hi = np.asarray(rect["min_m"]), np.asarray(rect["max_m"])
        gap = np.hypot(*np.maximum(np.maximum(lo - own_cpa, own_cpa - hi), 0.0))
        assert gap >= p.block_clearance_m - 1e-6
        assert sc.forbidden[0].min_m == tuple(rect["min_m"])


def test_turns_build_a_turn_that_starts_5_to_20_s_before_the_cpa():
    p = EncounterParams(turns=True)
    for k in range(20):
        enc = generate(p, 4, k)
        it = enc.document["intruders"][0]
        m0, m1 = it["maneuvers"]
        assert TURN_RATE_KEY in m0 and 5.0 <= enc.info.t_cpa_s - m0["at_s"] <= 20.0
        w = math.radians(m0[TURN_RATE_KEY])
        # the turn as the generator's track function sees it: speed kept, heading rate w until the second manoeuvre
        ts = np.linspace(m0["at_s"] + 0.1, m1["at_s"] - 0.1, 5)
        _, v = intruder_track(it["position_m"], it["velocity_mps"], it["maneuvers"], ts)
        hd = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
        assert np.allclose(np.diff(hd) / np.diff(ts), w, atol=1e-9)
        assert np.allclose(np.hypot(*v.T), np.hypot(*it["velocity_mps"]))
        # and the velocity set at the turn's end continues it without a jump
        _, v_end = intruder_track(it["position_m"], it["velocity_mps"], it["maneuvers"][:1], m1["at_s"])
        assert np.allclose(v_end, m1["velocity_mps"], atol=1e-9)
        # conflict by construction, recomputed by brute-force Euler integration of the turn
        dt = 0.002
        t = np.arange(0.0, enc.info.t_cpa_s + 5.0, dt)
        pos = np.empty((len(t), 2))
        pcur, vcur = np.asarray(it["position_m"], float), np.asarray(it["velocity_mps"], float)
        for n, tn in enumerate(t):
            pos[n] = pcur
            rate = w if m0["at_s"] <= tn < m1["at_s"] else 0.0
            if tn >= m1["at_s"]:
                vcur = np.asarray(m1["velocity_mps"], float)
            pcur = pcur + dt * vcur
            vcur = vcur + dt * rate * np.array([-vcur[1], vcur[0]])
        sep = np.hypot(*(pos - _straight(enc.document, t)).T)
        assert sep.min() < p.safety_distance_m
        assert sep.min() == pytest.approx(enc.info.unavoided_min_sep_m, abs=1.0)


def test_flight_metrics_count_a_known_pass():
    doc = make_encounter(PARAMS, 1, 0)
    t = np.arange(0.0, 60.0, 0.02)
    own = _straight(doc, t)
    ipos, _ = _world_track(doc, t)
    ch = {"t_s": t, "x_m": own[:, 0], "y_m": own[:, 1], "yaw_deg": np.full_like(t, doc["uav"]["heading_deg"]),
          "speed_mps": np.full_like(t, doc["uav"]["speed_mps"]), "roll_ref_deg": np.where(t % 4 < 2, 5.0, -5.0),
          "intruder0_x_m": ipos[:, 0], "intruder0_y_m": ipos[:, 1]}
    m = flight_metrics(doc, ch)
    assert m["lost_separation"] and m["min_sep_m"] < 50.0
    assert m["nmac"] == (m["min_sep_m"] < 30.0)
    assert m["intruder_track_error_m"] < 1e-6 and m["min_sep_logged_m"] == pytest.approx(m["min_sep_m"])
    assert m["conflict_s"] > 1.0 and m["roll_reversals_est"] >= 1
    assert m["min_clearance_m"] is None and not m["incursion"]
    # moved 200 m aside, the same flight keeps its distance
    ch2 = dict(ch, y_m=ch["y_m"] + 200.0)
    assert not flight_metrics(doc, ch2)["lost_separation"]


def _load_tool():
    spec = importlib.util.spec_from_file_location("encounter_sweep", ROOT / "tools" / "encounter_sweep.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sweep_core_flies_two_encounters(tmp_path):
    tool = _load_tool()
    t0 = time.perf_counter()
    rows = tool.run_sweep(PARAMS, seed=1, n=2, plant="simplified", configs=["paper"])
    elapsed = time.perf_counter() - t0
    assert len(rows) == 2 and [r["k"] for r in rows] == [0, 1]
    for r in rows:
        for key in ("config", "outcome", "reached", "min_sep_m", "summary_min_sep_m", "sep_check", "lost_separation",
                    "nmac", "incursion", "planner_failures", "replans", "roll_reversals_est", "wall_s", "lead_s",
                    "roll_reversals_in_conflict", "fallback_s"):
            assert key in r, key
        assert r["sep_check"] == "ok"
        assert r["min_sep_m"] == pytest.approx(r["summary_min_sep_m"], abs=tool.SEP_TOLERANCE_M)
        assert r["intruder_track_error_m"] < 1e-6
    agg = tool.aggregate(rows, ["paper"])
    assert agg[0]["n"] == 2 and "| paper |" in tool.markdown_table(agg, 50.0)
    assert elapsed < 30.0   # ~0.3 s a run once the planner's kernels are compiled


def test_sweep_notes_configs_without_effect():
    tool = _load_tool()
    base = {"k": 0, "outcome": "reached_target", "min_sep_m": 80.0, "replans": 50, "planner_failures": 0,
            "time_to_target_s": 60.0}
    rows = [dict(base, config="paper"), dict(base, config="kinematic"), dict(base, config="kin-hold", replans=51)]
    notes = tool.no_effect_notes(rows, ["paper", "kinematic", "kin-hold"])
    assert len(notes) == 1 and "'kinematic'" in notes[0] and "'paper'" in notes[0]


def test_sweep_flags_a_summary_that_disagrees_with_the_channels(monkeypatch):
    import dataclasses

    tool = _load_tool()
    real = tool.simulate

    def lying(sc, **kw):
        res = real(sc, **kw)
        s = dataclasses.replace(res.summary, min_intruder_separation_m=res.summary.min_intruder_separation_m + 5.0)
        return dataclasses.replace(res, summary=s)

    monkeypatch.setattr(tool, "simulate", lying)
    row = tool.fly(make_encounter(PARAMS, 1, 1), "paper", "simplified")
    assert row["sep_check"] == "mismatch"
    assert tool.aggregate([dict(row, k=1)], ["paper"])[0]["sep_mismatches"] == 1


def test_turns_are_reported_when_the_schema_lacks_them(monkeypatch):
    tool = _load_tool()
    doc = make_encounter(EncounterParams(turns=True), 1, 0)
    try:
        parse_scenario(copy.deepcopy(doc), source="turns")
    except Exception as e:   # the schema has no turns yet: the tool says so
        assert TURN_RATE_KEY in str(e)
        with pytest.raises(tool.TurnSchemaMissing):
            tool.fly(doc, "paper", "simplified")
    else:   # the schema has turns: the simulator must move the intruder as the generator means it
        row = tool.fly(doc, "paper", "simplified")
        assert row["intruder_track_error_m"] < 0.5
