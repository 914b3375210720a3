"""A plant and a planner model plugged in from outside the package (issue 9): registered with one line each, flown by
the unchanged loop and CLI. The toy plant is an *attitude* plant (it closes its own roll loop, as an autopilot
does), so the loop must run it without the PBC; the toy planner flies straight at the target."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import uavcosim.planner as planner_pkg
import uavcosim.plants as plants
from uavcosim.airframe import G_MPS2
from uavcosim.angles import wrap_pi
from uavcosim.errors import PlantStateError, SetupError
from uavcosim.planner.backtrack import PlanStatus
from uavcosim.planner.protocol import Plan
from uavcosim.plants.base import AttitudeCommand, CommandLevel, InitialCondition, VehicleState
from uavcosim.scenario import parse_scenario
from uavcosim.sim import simulate

OPEN_FIELD = {"duration_s": 120.0, "grid": {"size": [40, 20]}, "uav": {"position_m": [100.0, 300.0],
              "heading_deg": 0.0}, "target": {"position_m": [1000.0, 420.0]}, "noise": {"enabled": False}}


class ToyAttitudePlant:
    """A coordinated-turn point mass: roll follows its reference with a 0.5 s lag, yaw rate g tan(roll) / V."""

    name = "toy-attitude"
    aircraft = "point-mass"
    command_level = CommandLevel.ATTITUDE
    TAU_S = 0.5

    def __init__(self, sc):
        self.sc = sc
        self.steps = 0
        self._s: VehicleState | None = None
        self.closed = False

    def reset(self, ic: InitialCondition) -> VehicleState:
        self._s = VehicleState(0.0, ic.x_m, ic.y_m, ic.altitude_m, ic.speed_mps, wrap_pi(ic.heading_rad), 0.0, 0.0,
                               wrap_pi(ic.heading_rad), 0.0)
        return self._s

    def step(self, cmd: AttitudeCommand, dt_s: float) -> VehicleState:
        if self._s is None or self.closed:
            raise PlantStateError("toy plant: step() before reset() or after close()")
        assert isinstance(cmd, AttitudeCommand), type(cmd)
        s = self._s
        roll_rate_rps = (cmd.roll_rad - s.roll_rad) / self.TAU_S
        roll = s.roll_rad + roll_rate_rps * dt_s
        yaw_rate_rps = G_MPS2 * math.tan(roll) / s.speed_mps
        yaw = wrap_pi(s.yaw_rad + yaw_rate_rps * dt_s)
        x = s.x_m + s.speed_mps * math.cos(yaw) * dt_s
        y = s.y_m + s.speed_mps * math.sin(yaw) * dt_s
        self.steps += 1
        self._s = VehicleState(s.t_s + dt_s, x, y, s.altitude_m, s.speed_mps, yaw, roll, roll_rate_rps, yaw,
                               yaw_rate_rps)
        return self._s

    def close(self) -> None:
        self.closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class StraightAtTarget:
    """A planner model that ignores everything but the target: a straight line to where it is."""

    calls = 0

    def __init__(self, sc):
        self.sc = sc

    def plan(self, sensed, world) -> Plan:
        StraightAtTarget.calls += 1
        wp = np.array([sensed.xy_m, world.target_xy_m], dtype=float)
        return Plan(t_s=sensed.t_s, waypoints_m=wp, status=PlanStatus.REACHED)

    def review(self, plan, reference, start, world, build):
        return plan, reference


@pytest.fixture
def registered():
    plants.register_plant("toy-attitude", ToyAttitudePlant, description="a toy attitude plant")
    planner_pkg.register_planner("straight", StraightAtTarget, description="straight at the target")
    yield
    plants.unregister_plant("toy-attitude")
    planner_pkg.unregister_planner("straight")


def test_a_toy_attitude_plant_and_a_toy_planner_fly_a_scenario(registered):
    assert "toy-attitude" in plants.plant_kinds() and "straight" in planner_pkg.planner_models()
    sc = parse_scenario(OPEN_FIELD)
    StraightAtTarget.calls = 0
    r = simulate(sc, plant="toy-attitude", planner="straight", progress=False)
    s = r.summary
    assert s.plant == "toy-attitude" and s.outcome == "reached_target", s.reason
    assert StraightAtTarget.calls == s.replans >= 10           # the loop replanned through the toy planner
    # an attitude plant gets no PBC: no deflections are recorded, the roll follows the reference
    assert np.all(np.isnan(r["aileron_deg"])) and np.all(np.isnan(r["rudder_deg"]))
    assert s.max_abs_roll_deg <= sc.controller.reference_max_roll_deg + 1.0
    # the target is 7.6 deg to the right (+y, east, of the +x heading): the toy rolls right (positive), then levels
    assert r["roll_deg"].max() > 1.0 and abs(r["roll_deg"][-1]) < 1.0
    assert s.time_to_target_s == pytest.approx(math.hypot(900.0, 120.0) / sc.uav.speed_mps, abs=3.0)


def test_the_cli_flies_a_registered_plant(registered, tmp_path, capsys):
    from uavcosim.cli import main

    toml = tmp_path / "open.toml"
    toml.write_text(
        'duration_s = 120.0\n[grid]\nsize = [40, 20]\n[uav]\nposition_m = [100.0, 300.0]\nheading_deg = 0.0\n'
        '[target]\nposition_m = [1000.0, 420.0]\n[noise]\nenabled = false\n')
    code = main(["run", str(toml), "--plant", "toy-attitude", "--out", str(tmp_path / "run"), "--no-plots",
                 "--quiet"])
    assert code == 0, capsys.readouterr()
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["plant"] == "toy-attitude" and summary["outcome"] == "reached_target"


def test_unknown_kinds_and_duplicate_names_are_setup_errors(registered):
    sc = parse_scenario(OPEN_FIELD)
    with pytest.raises(SetupError, match="unknown plant 'nope'"):
        simulate(sc, plant="nope", progress=False)
    with pytest.raises(SetupError, match="unknown planner model 'nope'"):
        simulate(sc, plant="simplified", planner="nope", progress=False)
    with pytest.raises(SetupError, match="already registered"):
        plants.register_plant("toy-attitude", ToyAttitudePlant)
    with pytest.raises(SetupError, match="already registered"):
        planner_pkg.register_planner("straight", StraightAtTarget)
    with pytest.raises(SetupError, match="flightgear"):
        simulate(sc, plant="simplified", flightgear="127.0.0.1:5550", progress=False)


def test_a_user_terminate_condition_ends_the_run_with_complete_outputs():
    sc = parse_scenario(OPEN_FIELD)
    r = simulate(sc, plant="simplified", progress=False, terminate=lambda t, s: s.x_m > 400.0 and "x beyond 400 m")
    assert r.summary.outcome == "terminated" and r.summary.reason == "x beyond 400 m"
    assert r["x_m"][-1] > 400.0 >= r["x_m"][-2]
    assert len(r["t_s"]) == len(r["roll_ref_deg"]) == len(r["x_m"])


def test_a_reference_failure_mid_run_ends_the_run_as_failed():
    """A FlatnessError (a RunFailure) raised by the reference builder at the second replan: the run ends there,
    outcome 'failed' with the reason, outputs complete (it used to escape and lose them)."""
    from uavcosim.errors import FlatnessError
    from uavcosim.sim import ClosedLoop, default_reference_builder

    sc = parse_scenario(OPEN_FIELD)
    inner = default_reference_builder(sc)
    calls = []

    def flaky(wp, t_s, start, **kw):
        calls.append(t_s)
        if len(calls) == 2:
            raise FlatnessError("test: reference refused")
        return inner(wp, t_s, start, **kw)

    r = ClosedLoop(sc, "simplified", reference_builder=flaky, progress=False).run()
    assert r.summary.outcome == "failed" and r.summary.reason == "test: reference refused"
    assert r.summary.sim_time_s == pytest.approx(calls[1], abs=0.05)
    assert len(r["t_s"]) == len(r["aileron_deg"])
