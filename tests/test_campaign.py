"""Encounter campaigns (``uavcosim.campaign``): the file's validation, the encounter model's guarantees, the metrics
on encounters with known answers, identical results on every executor, resume after a kill, failures recorded,
export. The statistics have their own tests (``test_campaign_stats.py``)."""

from __future__ import annotations

import copy
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.conftest import ROOT
from uavcosim.campaign import (
    TIMING_KEYS,
    Campaign,
    aggregate,
    draw_encounter,
    encounter_scenarios,
    load_campaign,
    parse_campaign,
    read_records,
    run,
)
from uavcosim.campaign.fly import arm_metrics, fly_encounter
from uavcosim.campaign.model import straight_reference
from uavcosim.encounters import cv_prediction, intruder_track
from uavcosim.errors import CampaignError, InputError
from uavcosim.scenario import load_scenario, parse_scenario

CAMPAIGN_DIR = ROOT / "uavcosim" / "scenarios" / "campaigns"

# short encounters (CPA at 12-16 s, 20-30 s flights) on a small grid: a few seconds each, both arms
TINY = {"campaign": {"name": "tiny", "n": 3, "seed": 11, "plant": "simplified"},
        "encounter": {"grid_size": [50, 34], "intruders": [1, 2], "t_cpa_s": [12.0, 16.0], "after_cpa_s": [4.0, 8.0],
                      "maneuver_probability": 0.5, "maneuver_lead_s": [4.0, 8.0], "blocks_per_km": 0.5,
                      "target_moving_probability": 0.3, "duration_factor": 1.2, "duration_extra_s": 15.0,
                      "min_start_separation_m": 150.0},
        "scenario": {"planner": {"model": "kinematic"}}}


def _tiny(**encounter) -> Campaign:
    doc = copy.deepcopy(TINY)
    doc["encounter"].update(encounter)
    return parse_campaign(doc, source="<tiny>")


def _cli(*args: str, **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "uavcosim", *args], capture_output=True, text=True, env=env,
                          timeout=600, **kw)


def _deterministic(rec: dict) -> dict:
    return {k: v for k, v in rec.items() if k != "timing"}


def _result(doc: dict) -> dict:
    return {k: v for k, v in doc.items() if k not in TIMING_KEYS and k != "figures"}


# --------------------------------------------------------------------------- the campaign file


@pytest.mark.parametrize(("change", "key", "words"), [
    ({"encounter": {"intruders": [2, 1]}}, "encounter.intruders", "lo <= hi"),
    ({"encounter": {"miss_distance_m": [0.0, 60.0]}}, "encounter.miss_distance_m", "below"),
    ({"encounter": {"maneuver_probability": 1.5}}, "encounter.maneuver_probability", "in [0, 1]"),
    ({"encounter": {"intruders": [1, 99]}}, "encounter.intruders", "in [1, 8]"),
    ({"encounter": {"crossing_angel_deg": [0, 90]}}, "encounter.crossing_angel_deg", "crossing_angle_deg"),
    ({"campaign": {"plant": "xplane"}}, "campaign.plant", "'simplified'"),
    ({"campaign": {"n": 0}}, "campaign.n", "in [1, 1,000,000]"),
    ({"campaign": {"nmac_m": "30"}}, "campaign.nmac_m", "expected a number"),
    ({"scenario": {"grid": {"cell_m": 10}}}, "scenario.grid", "not a section a campaign sets"),
    ({"scenario": {"planner": {"safety_distance_m": -1.0}}}, "scenario.planner.safety_distance_m", ">"),
    ({"scenario": {"planner": {"modle": "paper"}}}, "scenario.planner.modle", "model"),
    ({"encounter": {"target_speed_mps": [5.0, 40.0], "target_moving_probability": 0.5}},
     "encounter.target_speed_mps", "slower than the UAV"),
    # a drawn encounter that the scenario schema refuses: named by the campaign's keys, not the scenario's
    ({"encounter": {"uav_speed_mps": 60.0, "grid_size": [200, 150]}}, "encounter.uav_speed_mps",
     "raise scenario.controller.reference_max_roll_deg or encounter.cell_m"),
])
def test_a_bad_campaign_file_is_refused_naming_its_key(change, key, words):
    doc = copy.deepcopy(TINY)
    for section, values in change.items():
        doc.setdefault(section, {}).update(values)
    with pytest.raises(CampaignError) as e:
        parse_campaign(doc, source="bad.toml")
    assert isinstance(e.value, InputError)
    assert f"{key}:" in str(e.value) and words in str(e.value), str(e.value)


def test_a_campaign_with_no_admissible_draw_names_the_check_and_its_keys():
    with pytest.raises(CampaignError) as e:
        _tiny(edge_margin_m=350.0, t_cpa_s=[30.0, 36.0])   # the tracks no longer fit in the 50 x 34 grid
    msg = str(e.value)
    assert "no admissible draw" in msg and "most often limits: the tracks do not fit in the grid" in msg, msg
    assert "encounter.grid_size" in msg and "encounter.edge_margin_m" in msg, msg


def test_every_check_of_the_draw_is_explained():
    import inspect
    import re

    from uavcosim.campaign import model

    reasons = set(re.findall(r'return "([a-z-]+)", None', inspect.getsource(model._draw_once)))
    assert len(reasons) >= 8 and reasons == set(model.REFUSALS), reasons ^ set(model.REFUSALS)


def test_the_cli_refuses_a_bad_campaign_with_exit_2_and_one_line(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[campaign]\nn = 5\nplant = "xplane"\n[encounter]\nintruders = [3, 1]\nspeed = 3\n')
    r = _cli("campaign", str(f), "--out", str(tmp_path / "out"))
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "campaign.plant" in r.stderr and "encounter.speed" in \
        r.stderr, r.stderr
    assert not (tmp_path / "out").exists()
    r = _cli("campaign", "no_such_campaign", "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and "campaign_smoke" in r.stderr, r.stderr


@pytest.mark.parametrize("path", sorted(CAMPAIGN_DIR.glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_campaign_loads_and_draws_valid_encounters(path):
    c = load_campaign(path)
    assert c.campaign.name == path.stem
    for k in range(12):
        on, off, d = encounter_scenarios(c, k)
        assert on.planner.avoid_intruders and (off is None or not off.planner.avoid_intruders)
        assert c.encounter.intruders[0] <= len(on.intruders) <= c.encounter.intruders[1]
    text = __import__("uavcosim.campaign", fromlist=["dump_campaign"]).dump_campaign(c)
    again = parse_campaign(__import__("tomllib").loads(text), source=str(path))
    assert again.digest() == c.digest() and again.campaign == c.campaign


# --------------------------------------------------------------------------- the encounter model


def test_encounter_k_is_a_pure_function_of_the_campaign_and_k():
    c = _tiny()
    alone = draw_encounter(c, 3)
    for k in range(6):
        draw_encounter(c, k)
    assert json.dumps(draw_encounter(c, 3).document) == json.dumps(alone.document)
    assert draw_encounter(c, 3).geometry == alone.geometry
    other = parse_campaign({**copy.deepcopy(TINY), "campaign": {**TINY["campaign"], "seed": 12}})
    assert json.dumps(draw_encounter(other, 3).document) != json.dumps(alone.document)


def test_every_encounter_keeps_the_model_guarantees():
    """Checked on the documents with the independent track code of ``uavcosim.encounters``: the straight-flying
    UAV loses separation with every intruder; each starts far enough away, at a bearing in range; a manoeuvring
    intruder shows no conflict before its manoeuvre; a moving target is on the UAV's collision course and stays in
    the grid until the time limit; no block covers the start or the target."""
    c = _tiny(intruders=[1, 3], bearing_deg=[-120.0, 120.0], maneuver_probability=0.6, blocks_per_km=1.0,
              target_moving_probability=0.5, grid_size=[80, 60])
    r_safe = c.planner().safety_distance_m
    seen_moving = seen_maneuver = seen_straight = seen_blocks = 0
    for k in range(25):
        d = draw_encounter(c, k)
        doc = d.document
        sc = parse_scenario(doc)
        start = np.array(doc["uav"]["position_m"])
        psi = math.radians(doc["uav"]["heading_deg"])
        own_v = doc["uav"]["speed_mps"] * np.array([math.cos(psi), math.sin(psi)])
        t_int = d.geometry["straight_time_s"]
        t = np.arange(0.0, t_int, 0.05)
        own = start + t[:, None] * own_v
        assert 1 <= len(doc["intruders"]) <= 3
        for it, g in zip(doc["intruders"], d.geometry["intruders"], strict=True):
            ip, iv = intruder_track(it["position_m"], it["velocity_mps"], it.get("maneuvers", []), t)
            sep = np.hypot(*(ip - own).T)
            assert sep.min() < r_safe
            assert sep.min() == pytest.approx(g["miss_distance_m"], abs=0.6)
            assert sep[0] >= max(c.encounter.min_start_separation_m, r_safe)
            bearing = math.degrees(math.atan2(*(np.array(it["position_m"]) - start)[::-1]) - psi)
            assert -120.0 <= (bearing + 180.0) % 360.0 - 180.0 <= 120.0
            if g["maneuver"]:
                seen_maneuver += 1
                i = int(np.searchsorted(t, g["t_maneuver_s"]))
                assert sep[:i].min() > r_safe
                miss, tc = cv_prediction(own[i - 1], own_v, ip[i - 1], iv[i - 1])
                assert not (miss <= r_safe and 0.0 <= tc <= c.planner().lookahead_s)
            else:
                seen_straight += 1
                assert "maneuvers" not in it
        if sc.target.moving:
            seen_moving += 1
            meet = start + t_int * own_v
            assert np.allclose(np.array(doc["target"]["position_m"]) + t_int * np.array(doc["target"]["velocity_mps"]),
                               meet, atol=1e-6)
            # it stays in the planner's grid until the run's time limit (a target that left it timed out)
            w, h = sc.grid.extent_m
            for when in (0.0, sc.duration_s):
                x, y = np.array(doc["target"]["position_m"]) + when * np.array(doc["target"]["velocity_mps"])
                assert 0.0 <= x <= w and 0.0 <= y <= h, (k, when, x, y)
        for r in sc.forbidden:
            seen_blocks += 1
            assert not r.contains(*sc.uav.position_m) and not r.contains(*sc.target.position_m)
            assert _turns_away_from(r, start, psi, doc["uav"]["speed_mps"], sc.controller.reference_max_roll_deg,
                                    c.encounter.reaction_s), (k, r)
    assert seen_moving and seen_maneuver and seen_straight and seen_blocks


def test_a_moving_target_stays_in_the_grid_until_the_time_limit():
    """Its track from t = 0 to ``duration_s`` (a segment: both ends in the grid suffice). Nine of the standard
    campaign's thirteen timeouts were targets that had left the grid, which the planner cannot plan to."""
    c = _tiny(target_moving_probability=1.0, target_speed_mps=[12.0, 15.0], grid_size=[70, 60])
    for k in range(30):
        doc = draw_encounter(c, k).document
        w, h = parse_scenario(doc).grid.extent_m
        p0, v = np.array(doc["target"]["position_m"]), np.array(doc["target"]["velocity_mps"])
        for x, y in (p0, p0 + doc["duration_s"] * v):
            assert 0.0 <= x <= w and 0.0 <= y <= h, (k, x, y)


def test_no_block_is_unavoidable_from_the_start():
    """Dense clutter on the line near the start: every rectangle admitted leaves the UAV a hard turn away from it
    (two standard encounters had a block 140 m ahead of the start that both arms flew into whichever way they
    turned)."""
    c = _tiny(blocks_per_km=6.0, block_offset_m=[-40.0, 40.0], block_clearance_m=40.0, grid_size=[80, 60])
    seen = 0
    for k in range(30):
        doc = draw_encounter(c, k).document
        sc = parse_scenario(doc)
        psi = math.radians(doc["uav"]["heading_deg"])
        for r in sc.forbidden:
            seen += 1
            assert _turns_away_from(r, np.array(doc["uav"]["position_m"]), psi, doc["uav"]["speed_mps"],
                                    sc.controller.reference_max_roll_deg, c.encounter.reaction_s), (k, r)
    assert seen >= 30


def _turns_away_from(r, start, psi, v, roll_deg, reaction_s, clearance_m=5.0, dt=0.01) -> bool:
    """Euler-integrated: straight for ``reaction_s``, a 90 degree turn at ``roll_deg`` to one side, straight for a
    turn radius; True when one side keeps ``clearance_m`` from the rectangle (the generator's own check is analytic)."""
    w = 9.80665 * math.tan(math.radians(roll_deg)) / v
    t_turn_end = reaction_s + 0.5 * math.pi / w
    for sign in (1.0, -1.0):
        x, y, yaw, t, d_min = start[0], start[1], psi, 0.0, math.inf
        while t < t_turn_end + 1.0 / w:   # then straight for a turn radius
            dx = max(r.min_m[0] - x, x - r.max_m[0], 0.0)
            dy = max(r.min_m[1] - y, y - r.max_m[1], 0.0)
            d_min = min(d_min, math.hypot(dx, dy))
            if reaction_s <= t < t_turn_end:
                yaw += sign * w * dt
            x, y, t = x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt, t + dt
        if d_min >= clearance_m:
            return True
    return False


def test_straight_reference_is_the_collision_course_time_to_capture():
    doc = {"uav": {"position_m": [0.0, 0.0], "heading_deg": 0.0}, "target": {"position_m": [930.0, 0.0]}}
    assert straight_reference(parse_scenario(doc)) == pytest.approx((30.0, 900.0))
    # a target moving away at 10 m/s from 930 m: 30 t = 930 + 10 t - 30  ->  t = 45 s
    doc["target"]["velocity_mps"] = [10.0, 0.0]
    assert straight_reference(parse_scenario(doc)) == pytest.approx((45.0, 1350.0))
    # a target crossing at 10 m/s from (930, -300): |(930, -300 + 10 t)| = 30 t + 30, solved independently
    doc["target"] = {"position_m": [930.0, 300.0], "velocity_mps": [0.0, -10.0]}
    t, _ = straight_reference(parse_scenario(doc))
    assert math.hypot(930.0, 300.0 - 10.0 * t) == pytest.approx(30.0 * t + 30.0)


# --------------------------------------------------------------------------- metrics with known answers


def _head_on(offset_m: float) -> dict:
    """The UAV flies +x at 30 m/s toward a target 1500 m away; an intruder comes the other way at 30 m/s on a
    line ``offset_m`` to the side, so that the straight-flying UAV passes it at ``offset_m``."""
    return {"name": "head_on", "duration_s": 70.0, "seed": 1, "grid": {"size": [60, 40]},
            "uav": {"position_m": [105.0, 615.0], "heading_deg": 0.0},   # on a cell centre: the lattice flies it
            "target": {"position_m": [1605.0, 615.0]},
            "intruders": [{"position_m": [1605.0, 615.0 + offset_m], "velocity_mps": [-30.0, 0.0]}],
            "noise": {"enabled": False}}


@pytest.mark.parametrize(("offset_m", "avoid", "nmac", "lost"), [(0.0, False, True, True), (40.0, False, False, True),
                                                                 (400.0, False, False, False),
                                                                 (0.0, True, False, False)])
def test_metrics_of_encounters_with_known_answers(offset_m, avoid, nmac, lost):
    """An unavoided head-on is an NMAC and a loss of separation; a pass 40 m to the side loses separation (50 m)
    without an NMAC (30 m); 400 m to the side is neither; the same head-on with avoidance on keeps the safety
    distance."""
    from uavcosim import simulate

    doc = _head_on(offset_m)
    doc["planner"] = {"avoid_intruders": avoid}
    res = simulate(parse_scenario(doc), plant="simplified", progress=False)
    m = arm_metrics(res, doc, nmac_m=30.0)
    assert (m["nmac"], m["lost_separation"]) == (nmac, lost), m
    assert m["reached"] and not m["incursion"]
    if not avoid:
        # flown (nearly) straight: the time overhead over the straight flight is small
        assert m["min_sep_m"] == pytest.approx(offset_m, abs=8.0)
        assert abs(m["time_overhead_s"]) < 3.0 and abs(m["path_overhead_m"]) < 90.0
    else:
        assert m["min_sep_m"] >= 50.0 and m["time_overhead_s"] > 0.0


def _record(k: int, on: tuple[bool, bool], off: tuple[bool, bool], status: str = "ok") -> dict:
    """A synthetic record: (lost_separation, nmac) of each arm."""
    def arm(flags):
        return {"lost_separation": flags[0], "nmac": flags[1], "incursion": False, "reached": True,
                "min_sep_m": 20.0 if flags[1] else 40.0 if flags[0] else 80.0, "time_overhead_s": 1.0 * k,
                "path_overhead_m": 30.0 * k, "max_roll_deg": 20.0, "max_aileron_deg": 2.0, "max_rudder_deg": 5.0,
                "roll_reversals": 0, "planner_failures": 0, "fallback_s": 0.0}
    return {"k": k, "status": status, "reason": "" if status == "ok" else "boom", "geometry": {},
            "on": arm(on) if status == "ok" else None, "off": arm(off) if status == "ok" else None,
            "timing": {"on": {"mean_replan_ms": 2.0, "max_replan_ms": 9.0}, "total_s": 1.0}}


def test_the_aggregate_counts_rates_and_pairs_from_the_records():
    """Known counts: 10 encounters, 1 failed; with avoidance 1 NMAC and 2 losses of separation, without 6 and 8.
    The risk ratio is (on events) / (off events) over the pairs, with on and off in that order."""
    from uavcosim.campaign.stats import risk_ratio_paired

    c = parse_campaign({**copy.deepcopy(TINY), "campaign": {**TINY["campaign"], "n": 10}})
    on = [(True, True), (True, False)] + [(False, False)] * 7
    off = [(True, True)] * 6 + [(True, False)] * 2 + [(False, False)]
    recs = [_record(k, a, b) for k, (a, b) in enumerate(zip(on, off, strict=True))] + [_record(9, (0, 0), (0, 0),
                                                                                               "error")]
    doc = aggregate(c, list(reversed(recs)))
    assert (doc["n"], doc["ok"], doc["n_failed"], doc["complete"]) == (10, 9, 1, True)
    assert (doc["nmac_rate"]["k"], doc["nmac_rate"]["n"]) == (1, 9)
    assert (doc["loss_of_separation_rate"]["k"], doc["avoidance_off"]["loss_of_separation_rate"]["k"]) == (2, 8)
    assert doc["risk_ratio"]["estimate"] == pytest.approx(1 / 6)
    assert doc["risk_ratio_loss_of_separation"]["estimate"] == pytest.approx(2 / 8)
    expect = risk_ratio_paired([a[1] for a in on], [b[1] for b in off])
    assert (doc["risk_ratio"]["low"], doc["risk_ratio"]["high"]) == (expect.low, expect.high)
    assert doc["overhead"]["time_s"]["max"] == 8.0 and doc["failed"] == [{"k": 9, "reason": "boom"}]


def test_a_torn_last_line_is_repaired_and_another_campaign_refused(tmp_path):
    from uavcosim.campaign.execute import _Appender, _header

    c = _tiny()
    f = tmp_path / "encounters.jsonl"
    f.write_text(json.dumps(_header(c)) + "\n" + json.dumps(_record(0, (0, 0), (1, 1))) + "\n")
    with f.open("ab") as fh:
        fh.write(b'{"k": 1, "status": "o')
    assert [r["k"] for r in read_records(f, c)] == [0]
    assert f.read_bytes().endswith(b'"o')              # read-only: left as it was
    assert [r["k"] for r in read_records(f, c, repair=True)] == [0]
    assert f.read_bytes().endswith(b"}\n")
    app = _Appender(f)
    app.append(_record(1, (0, 0), (0, 0)))
    app.close()
    assert [r["k"] for r in read_records(f, c)] == [0, 1]
    other = parse_campaign({**copy.deepcopy(TINY), "campaign": {**TINY["campaign"], "seed": 5}})
    with pytest.raises(CampaignError, match="another campaign"):
        read_records(f, other)
    lines = f.read_text().splitlines()
    f.write_text("\n".join([lines[0], "{not json", lines[1]]) + "\n")
    with pytest.raises(CampaignError, match="line 2 is not JSON"):
        read_records(f, c)


# --------------------------------------------------------------------------- execution


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The tiny campaign flown in this process (workers = 1): the reference every executor must reproduce."""
    out = tmp_path_factory.mktemp("serial")
    doc = run(_tiny(), out, workers=1, plots=False)
    return out, doc


def test_a_campaign_records_every_encounter_and_aggregates_them(serial):
    out, doc = serial
    recs = read_records(out / "encounters.jsonl")
    assert sorted(r["k"] for r in recs) == [0, 1, 2] and all(r["status"] == "ok" for r in recs)
    assert doc["n"] == 3 and doc["complete"] and doc["ok"] == 3
    on = [r["on"] for r in recs]
    assert doc["nmac_rate"]["k"] == sum(m["nmac"] for m in on)
    assert doc["loss_of_separation_rate"]["estimate"] == pytest.approx(sum(m["lost_separation"] for m in on) / 3)
    assert doc["avoidance_off"]["nmac_rate"]["k"] == sum(r["off"]["nmac"] for r in recs)
    assert all(r["off"]["min_sep_m"] is not None for r in recs)
    assert doc["risk_ratio"]["pairs"] == 3
    assert doc["encounters_per_min"] > 0 and doc["timing"]["executor"] == "in-process"
    c = load_campaign(out / "campaign.toml")
    assert c.digest() == _tiny().digest()


def test_results_are_identical_on_two_processes(serial, tmp_path):
    out, doc = serial
    doc2 = run(_tiny(), tmp_path, workers=2, plots=False)
    assert doc2["timing"]["executor"] == "process-pool" and doc2["timing"]["workers"] == 2
    assert _result(doc2) == _result(doc)
    a = {r["k"]: _deterministic(r) for r in read_records(out / "encounters.jsonl")}
    b = {r["k"]: _deterministic(r) for r in read_records(tmp_path / "encounters.jsonl")}
    assert a == b


def test_results_are_identical_on_a_dask_local_cluster(serial, tmp_path):
    distributed = pytest.importorskip("distributed")
    out, doc = serial
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=40) as cluster:
        doc2 = run(_tiny(), tmp_path, dask=cluster.scheduler_address, plots=False)
    assert doc2["timing"]["executor"] == "dask" and doc2["timing"]["workers"] == 2
    assert _result(doc2) == _result(doc)
    a = {r["k"]: _deterministic(r) for r in read_records(out / "encounters.jsonl")}
    b = {r["k"]: _deterministic(r) for r in read_records(tmp_path / "encounters.jsonl")}
    assert a == b


@pytest.mark.parametrize("workers", ["0", "-3", "100000"])
def test_a_bad_worker_count_is_a_usage_error(tmp_path, workers):
    r = _cli("campaign", "campaign_smoke", "--out", str(tmp_path / "o"), "--workers", workers, "-n", "1")
    assert r.returncode == 2 and "--workers must be in 1.." in r.stderr and len(r.stderr.strip().splitlines()) == 1, \
        r.stderr
    assert not (tmp_path / "o").exists()


def test_an_unreachable_dask_scheduler_is_a_usage_error(tmp_path):
    pytest.importorskip("distributed")
    r = _cli("campaign", str(CAMPAIGN_DIR / "campaign_smoke.toml"), "--out", str(tmp_path / "o"), "--dask",
             "tcp://127.0.0.1:9", "-n", "1")
    assert r.returncode == 2 and "cannot connect" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "o").exists()


def test_an_interrupt_inside_compiled_code_stops_the_campaign_and_is_not_an_encounter_failure(monkeypatch):
    """SIGINT landing in a numba call surfaces as a SystemError whose cause is the KeyboardInterrupt: fly_encounter
    must stop (the encounter is flown again on resume), not record the encounter as failed."""
    import uavcosim.campaign.fly as fly
    from tests.test_outputs import _interrupt_in_compiled_code

    c = _tiny()
    monkeypatch.setattr(fly, "_fly", lambda *a, **k: _interrupt_in_compiled_code())
    with pytest.raises(KeyboardInterrupt):
        fly.fly_encounter(c, 0)
    monkeypatch.setattr(fly, "_fly", lambda *a, **k: (_ for _ in ()).throw(SystemError("a real failure")))
    rec = fly.fly_encounter(c, 0)
    assert rec["status"] == "error" and "a real failure" in rec["reason"]


def test_a_killed_campaign_resumes_to_the_same_result(serial, tmp_path):
    """A real ``uavcosim campaign`` interrupted by SIGINT once its first encounter is recorded, a torn line appended
    as a crash mid-write would leave, then rerun: the same records and the same campaign.json as the uninterrupted
    run, and the encounters recorded before the kill are not flown again."""
    out, doc = serial
    f = tmp_path / "tiny.toml"
    from uavcosim.campaign import dump_campaign

    f.write_text(dump_campaign(_tiny()))
    d = tmp_path / "run"
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.Popen([sys.executable, "-m", "uavcosim", "campaign", str(f), "--out", str(d), "--workers", "1",
                             "--no-plots"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    jsonl = d / "encounters.jsonl"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if jsonl.exists() and len(jsonl.read_text().splitlines()) >= 2:
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    before = read_records(jsonl)
    assert 1 <= len(before) < 3
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert f"{len(before)} of 3 encounters are recorded" in err and "run the same command again to resume" in err, err
    with jsonl.open("ab") as fh:
        fh.write(b'{"k": 2, "status": "ok", "on": {"nmac"')   # torn by a crash
    r = _cli("campaign", str(f), "--out", str(d), "--workers", "1", "--no-plots")
    assert r.returncode == 0, r.stderr
    after = read_records(jsonl)
    assert [x["k"] for x in after[:len(before)]] == [x["k"] for x in before]
    assert sorted(x["k"] for x in after) == [0, 1, 2]
    resumed = json.loads((d / "campaign.json").read_text())
    assert resumed["timing"]["resumed_with"] == len(before)
    assert _result(resumed) == {**_result(doc), "campaign": {**_result(doc)["campaign"], "source": str(f)}}
    a = {r["k"]: _deterministic(r) for r in read_records(out / "encounters.jsonl")}
    assert {r["k"]: _deterministic(r) for r in after} == a


def test_an_interrupted_campaign_says_what_a_rerun_will_do(serial, tmp_path):
    """The interrupt line counts the encounters recorded: none (nothing to resume), some (the rest is flown), or
    all of them (only the outputs are written)."""
    import shutil

    from uavcosim.cli import _campaign_interrupted

    out, _ = serial
    c = _tiny()
    assert "nothing to resume" in _campaign_interrupted(c, tmp_path / "never", None)
    d = tmp_path / "part"
    d.mkdir()
    lines = (out / "encounters.jsonl").read_text().splitlines()
    (d / "encounters.jsonl").write_text("\n".join(lines[:2]) + "\n")   # the header and one record
    msg = _campaign_interrupted(c, d, None)
    assert "1 of 3 encounters are recorded" in msg and "resume" in msg, msg
    assert "every encounter asked for (1) is recorded" in _campaign_interrupted(
        c, d, [read_records(d / "encounters.jsonl")[0]["k"]])
    full = tmp_path / "full"
    shutil.copytree(out, full)
    assert "every encounter asked for (3) is recorded" in _campaign_interrupted(c, full, None)


def test_another_campaigns_directory_is_refused(serial, tmp_path):
    out, _ = serial
    other = parse_campaign({**copy.deepcopy(TINY), "campaign": {**TINY["campaign"], "seed": 99}})
    with pytest.raises(CampaignError, match="another campaign"):
        run(other, out, workers=1, plots=False)


def test_the_plant_option_flies_another_campaign_and_is_refused_in_the_first_ones_directory(serial, tmp_path):
    """``uavcosim campaign FILE --plant jsbsim`` flies every encounter on JSBSim (campaign.json says so, and the
    records differ from the simplified plant's), and is another campaign: its directory refuses the simplified one."""
    from uavcosim.campaign import dump_campaign
    from uavcosim.cli import main

    out, _ = serial
    f = tmp_path / "tiny.toml"
    f.write_text(dump_campaign(_tiny()))
    d = tmp_path / "jsb"
    assert main(["campaign", str(f), "--plant", "jsbsim", "-n", "1", "--out", str(d), "--no-plots",
                 "--no-progress"]) == 0
    doc = json.loads((d / "campaign.json").read_text())
    assert doc["campaign"]["plant"] == "jsbsim"
    jsb = read_records(d / "encounters.jsonl")[0]
    simp = next(r for r in read_records(out / "encounters.jsonl") if r["k"] == 0)
    assert jsb["on"]["min_sep_m"] != simp["on"]["min_sep_m"]
    assert main(["campaign", str(f), "-n", "1", "--out", str(d), "--no-plots", "--no-progress"]) == 2


def test_a_failing_encounter_is_recorded_and_the_campaign_goes_on(tmp_path, monkeypatch):
    import uavcosim.campaign.fly as fly

    real = fly._fly

    def flaky(sc, doc, plant, nmac_m):
        if sc.name.endswith("_k1"):
            raise RuntimeError("JSBSim exploded")
        return real(sc, doc, plant, nmac_m)

    monkeypatch.setattr(fly, "_fly", flaky)
    c = parse_campaign({**copy.deepcopy(TINY), "campaign": {**TINY["campaign"], "n": 3}})
    doc = run(c, tmp_path, workers=1, plots=True)
    recs = {r["k"]: r for r in read_records(tmp_path / "encounters.jsonl")}
    assert recs[1]["status"] == "error" and "JSBSim exploded" in recs[1]["reason"]
    assert "flying with avoidance on" in recs[1]["reason"]
    assert recs[0]["status"] == recs[2]["status"] == "ok"
    assert doc["n_failed"] == 1 and doc["failed"][0]["k"] == 1 and doc["ok"] == 2
    assert doc["nmac_rate"]["n"] == 2
    assert {"separation_cdf.png", "outcome_geometry.png", "risk_ratio.png"} <= {p.name for p in tmp_path.iterdir()}


def test_an_exported_encounter_flies_as_a_scenario_with_the_same_result(serial, tmp_path):
    out, _ = serial
    r = _cli("campaign", str(out / "campaign.toml"), "--export", "2", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    files = sorted(tmp_path.glob("*.toml"))
    assert [p.name for p in files] == ["tiny_k2.toml", "tiny_k2_off.toml"]
    from uavcosim import simulate

    rec = {x["k"]: x for x in read_records(out / "encounters.jsonl")}[2]
    d = draw_encounter(_tiny(), 2)
    for path, arm, doc in ((files[0], "on", d.document), (files[1], "off", d.avoidance_off())):
        sc = load_scenario(path)
        assert arm_metrics(simulate(sc, plant="simplified", progress=False), doc, 30.0) == rec[arm]


def test_fly_encounter_reports_a_draw_that_cannot_be_made():
    import dataclasses

    c = _tiny()
    c = dataclasses.replace(c, encounter=dataclasses.replace(c.encounter, max_draws=1, bearing_deg=(10.0, 10.0001)))
    rec = fly_encounter(c, 0)
    assert rec["status"] == "error" and "no admissible draw" in rec["reason"] and rec["on"] is None


def test_docs_campaigns_lists_every_campaign_key():
    import dataclasses

    from uavcosim.campaign.spec import CampaignSection, EncounterModel

    text = (ROOT / "docs" / "campaigns.md").read_text()
    missing = [f"{s}.{f.name}" for s, cls in (("campaign", CampaignSection), ("encounter", EncounterModel))
               for f in dataclasses.fields(cls) if f"`{s}.{f.name}`" not in text]
    assert not missing, missing
