"""The loop's compiled ticks (``uavcosim.compiled_ticks``) record what the Python ticks record, to the bit.

Each run is flown twice, tick by tick in Python (``compiled_ticks=False``) and with the ticks between events compiled,
and every channel, the summary (but its wall times) and every plan are compared for equality. Each comparison also
asserts that the compiled ticks flew most of the run, so that a fast path that gave up at once could not pass.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from tests.conftest import SCENARIOS
from uavcosim import load_scenario, replace
from uavcosim.campaign.model import encounter_scenarios
from uavcosim.campaign.spec import load_campaign
from uavcosim.plants.base import PlantDiverged
from uavcosim.plants.simplified import SimplifiedPlant
from uavcosim.sim import ClosedLoop, SurfaceController

TIMING = {"wall_time_s", "wall_time_breakdown_s", "realtime_factor", "mean_replan_ms", "max_replan_ms"}


def _fly(sc, compiled: bool, **kw):
    loop = ClosedLoop(sc, kw.pop("plant", "simplified"), progress=False, compiled_ticks=compiled, **kw)
    return loop.run(), loop


def _summary(r) -> dict:
    return {k: v for k, v in dataclasses.asdict(r.summary).items() if k not in TIMING}


def assert_same_run(sc, min_share: float = 0.5, **kw) -> tuple:
    """Fly ``sc`` both ways; equal channels, summary and plans; the compiled ticks flew >= ``min_share`` of it."""
    a, _ = _fly(sc, False, **dict(kw))
    b, loop = _fly(sc, True, **dict(kw))
    assert a.channels.keys() == b.channels.keys()
    for name in a.channels:
        assert np.array_equal(a.channels[name], b.channels[name], equal_nan=True), (
            name, np.nanmax(np.abs(a.channels[name] - b.channels[name])))
    assert _summary(a) == _summary(b)
    assert json.dumps(a.plans, sort_keys=True, default=str) == json.dumps(b.plans, sort_keys=True, default=str)
    n = len(b.channels["t_s"])
    assert loop.compiled is not None and loop.compiled.ticks_flown >= min_share * n, (loop.compiled, n)
    return a, b, loop


@pytest.mark.parametrize("model", ["kinematic", "paper"])
@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_shipped_scenario_flies_the_same_with_compiled_ticks(path, model):
    assert_same_run(replace(load_scenario(path), **{"planner.model": model}))


@pytest.mark.parametrize("change", [{"noise.enabled": False}, {"noise.sample_time_s": 0.07},
                                    {"controller.rate_hz": 100.0, "plant.rate_hz": 200.0},
                                    {"planner.detection_range_m": 600.0},
                                    {"controller.reference": "paper", "planner.model": "paper"},
                                    {"noise.roll_std_deg": 3.0, "noise.yaw_std_deg": 3.0, "uav.speed_mps": 22.0}],
                         ids=["no-noise", "odd-hold", "100Hz", "detection-range", "paper-reference", "noisy-slow"])
def test_other_rates_noise_and_detection_fly_the_same(change):
    assert_same_run(replace(load_scenario("uavcosim/scenarios/case3_cluttered.toml"), **change), min_share=0.3)


def test_a_single_plan_flies_the_same():
    """replan=False: one plan at t = 0, no event but the end: the compiled ticks fly nearly all of it."""
    assert_same_run(load_scenario("uavcosim/scenarios/case1_static.toml"), min_share=0.95, replan=False)


def test_standard_campaign_encounters_fly_the_same_on_both_arms():
    c = load_campaign("uavcosim/scenarios/campaigns/campaign_standard.toml")
    for k in (3, 11, 1153):   # a turning intruder, a still target, and the JSBSim NMAC of docs/campaigns.md
        on, off, _ = encounter_scenarios(c, k)
        assert_same_run(on, min_share=0.3)
        assert_same_run(off, min_share=0.8)


def test_a_divergence_inside_the_compiled_ticks_ends_the_run_as_the_python_tick_does():
    """An undamped yaw loop of 1000 rad/s with full deflections rolls the plant past its 80 deg at t = 1.6 s, in the
    middle of a compiled stretch: that tick is left to the Python tick, which raises the plant's error and ends the
    run with the same reason and the same records."""
    sc = replace(load_scenario("uavcosim/scenarios/case1_static.toml"),
                 **{"controller.yaw_natural_freq_rps": 1000.0, "controller.damping_ratio": 0.02,
                    "controller.max_rudder_deg": 90.0, "controller.max_aileron_deg": 90.0, "duration_s": 30.0})
    a, b, _ = assert_same_run(sc, min_share=0.8)
    assert b.summary.outcome == "diverged" and "exceeds 80 deg" in b.summary.reason, b.summary.reason


def test_a_subclass_with_its_own_step_or_law_is_flown_tick_by_tick():
    """The compiled ticks stand for SimplifiedPlant.step and SurfaceController.command: a subclass overriding
    either is flown in Python, so its own behaviour is kept (here a plant that stalls after 2 s)."""
    class Stalls(SimplifiedPlant):
        def step(self, cmd, dt_s):
            state = super().step(cmd, dt_s)
            if state.t_s > 2.0:
                raise PlantDiverged(f"stall at t = {state.t_s:.2f} s")
            return state

    class Law(SurfaceController):
        def command(self, meas, state, ref, plant):
            return super().command(meas, state, ref, plant)

    sc = replace(load_scenario("uavcosim/scenarios/case1_static.toml"), duration_s=20.0)
    r, loop = _fly(sc, True, plant=lambda s: Stalls())
    assert r.summary.outcome == "diverged" and loop.compiled.ticks_flown == 0
    r, loop = _fly(sc, True, controller=Law(sc))
    assert r.summary.outcome == "timeout" and loop.compiled.ticks_flown == 0   # 20 s: not yet there


def test_jsbsim_and_attached_outputs_have_no_compiled_ticks():
    sc = replace(load_scenario("uavcosim/scenarios/case1_static.toml"), duration_s=2.0)
    _, loop = _fly(sc, True, plant="jsbsim")
    assert loop.compiled is None

    class Sink:
        def emit(self, t_s, ref, cmd):
            pass

    _, loop = _fly(sc, True, outputs=[Sink()])
    assert loop.compiled is None
