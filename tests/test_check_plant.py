"""check_plant: every registered plant kind and every aircraft keep the Plant contract, and the checker catches
the contract's breaches (toy plants broken one rule at a time)."""

from __future__ import annotations

import math
import random
import re

import numpy as np
import pytest

from uavcosim import load_scenario
from uavcosim.angles import wrap_pi
from uavcosim.errors import PlantStateError
from uavcosim.plants import make_plant, plant_kinds
from uavcosim.plants.base import (
    AttitudeCommand,
    Command,
    CommandLevel,
    InitialCondition,
    Limits,
    ModelTerms,
    VehicleState,
)
from uavcosim.plants.check import CHECK_RULES, check_plant
from uavcosim.plants.jsbsim import PROJECT_AIRCRAFT_DIR, JSBSimPlant

SCENARIO = "uavcosim/scenarios/case1_static.toml"
MODELS = sorted(d.name for d in PROJECT_AIRCRAFT_DIR.iterdir() if (d / f"{d.name}.xml").is_file())
SPEED = {"c172x": 50.0}   # JSBSim's shipped c172x at its own cruise speed (as tests/test_aircraft_models.py)


@pytest.fixture(scope="module")
def sc():
    return load_scenario(SCENARIO)


def _ic_of(sc) -> InitialCondition:
    return InitialCondition.of_scenario(sc)


@pytest.mark.parametrize("kind", plant_kinds(standalone=True))
def test_every_registered_plant_kind_keeps_the_contract(sc, kind):
    """Every kind that builds from the scenario alone (the MAVLink plant needs an autopilot: tests/test_mavlink_plant.py
    flies it against the test peer)."""
    check_plant(lambda: make_plant(kind, sc), _ic_of(sc), dt_s=1.0 / sc.controller.rate_hz)


@pytest.mark.parametrize("name", [*MODELS, "c172x"])
def test_every_aircraft_on_jsbsim_keeps_the_contract(name):
    check_plant(lambda: JSBSimPlant(name), InitialCondition(0.0, 0.0, 0.5, SPEED.get(name, 30.0), 300.0))


def test_a_plant_instance_is_accepted_and_closed(sc):
    p = make_plant("simplified", sc)
    check_plant(p, _ic_of(sc))
    with pytest.raises(PlantStateError):
        p.reset(_ic_of(sc))


# --------------------------------------------------------------------------- toy plants, broken one rule at a time

G = 9.80665


class ToyPlant:
    """A kinematic surface plant that keeps every rule: aileron drives the roll rate, a coordinated turn plus the
    rudder (positive nose left) drive the heading. The hooks below are what the broken variants override."""

    name = "toy"
    aircraft = "toy-wing"
    command_level = CommandLevel.SURFACE
    airframe = None

    def __init__(self) -> None:
        self.limits = Limits(math.radians(25.0), math.radians(30.0))
        self.trim_command = Command(0.0, 0.0, 0.0, 0.0)
        self._x = None
        self._closed = False

    # hooks
    def _sat(self, u: float, lim: float) -> float:
        return min(max(u, -lim), lim)

    def _wrap_out(self, a: float) -> float:
        return wrap_pi(a)

    def _check_use(self, what: str) -> None:
        if self._closed:
            raise PlantStateError(f"toy: {what} after close()")
        if self._x is None:
            raise PlantStateError(f"toy: {what} before reset()")

    def _inertia(self):
        return np.eye(2)

    def _dt_out(self, dt_s: float) -> float:
        return dt_s

    def _start(self, ic: InitialCondition) -> list[float]:
        return [ic.x_m, ic.y_m, wrap_pi(ic.heading_rad), 0.0, 0.0, ic.speed_mps]

    def _aileron_gain(self) -> float:
        return 8.0

    # protocol
    def reset(self, ic: InitialCondition) -> VehicleState:
        if self._closed:
            raise PlantStateError("toy: reset() after close()")
        self._x = self._start(ic)
        self._t = 0.0
        self._alt = ic.altitude_m
        return self._state(0.0)

    def step(self, cmd: Command, dt_s: float) -> VehicleState:
        self._check_use("step()")
        da, dr = self._sat(cmd.aileron_rad, self.limits.max_aileron_rad), self._sat(cmd.rudder_rad,
                                                                                     self.limits.max_rudder_rad)
        x, y, psi, phi, p, v = self._x
        h = dt_s / 10
        for _ in range(10):
            p += h * (self._aileron_gain() * da - 3.0 * p)
            phi += h * p
            r = G * math.tan(phi) / v - 2.0 * dr
            psi += h * r
            x += h * v * math.cos(psi)
            y += h * v * math.sin(psi)
        self._x = [x, y, psi, phi, p, v]   # psi integrated as is; _wrap_out reports it
        self._t += self._dt_out(dt_s)
        return self._state(r)

    def _state(self, r: float) -> VehicleState:
        x, y, psi, phi, p, v = self._x
        return VehicleState(self._t, x, y, self._alt, v, self._wrap_out(psi), phi, p, self._wrap_out(psi), r)

    def model_terms(self, state: VehicleState) -> ModelTerms:
        self._check_use("model_terms()")
        return ModelTerms(self._inertia(), np.array([3.0 * state.roll_rate_rps, 0.0]), np.array([[8.0, 0.0],
                                                                                                [0.0, -2.0]]))

    def close(self) -> None:
        self._x = None
        self._closed = True

    def __enter__(self) -> ToyPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ToyAutopilot:
    """A kinematic attitude plant (first-order roll and heading tracking) that keeps every rule."""

    name = "toy-autopilot"
    aircraft = "toy-wing"
    command_level = CommandLevel.ATTITUDE

    def __init__(self) -> None:
        self._x = None
        self._closed = False

    def reset(self, ic: InitialCondition) -> VehicleState:
        if self._closed:
            raise PlantStateError("toy autopilot: reset() after close()")
        self._x, self._t, self._alt = [ic.x_m, ic.y_m, wrap_pi(ic.heading_rad), 0.0, ic.speed_mps], 0.0, ic.altitude_m
        return VehicleState(0.0, ic.x_m, ic.y_m, ic.altitude_m, ic.speed_mps, self._x[2], 0.0, 0.0, self._x[2], 0.0)

    def step(self, cmd: AttitudeCommand, dt_s: float) -> VehicleState:
        if self._x is None:
            raise PlantStateError("toy autopilot: step() before reset() or after close()")
        x, y, psi, phi, v = self._x
        p = 2.0 * (cmd.roll_rad - phi)
        r = 0.5 * wrap_pi(cmd.yaw_rad - psi)
        phi, psi = phi + dt_s * p, wrap_pi(psi + dt_s * r)
        x, y = x + dt_s * v * math.cos(psi), y + dt_s * v * math.sin(psi)
        self._x, self._t = [x, y, psi, phi, v], self._t + dt_s
        return VehicleState(self._t, x, y, self._alt, v, psi, phi, p, psi, r)

    def close(self) -> None:
        self._x, self._closed = None, True

    def __enter__(self) -> ToyAutopilot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class NoStateErrorBeforeReset(ToyPlant):
    def __init__(self):
        super().__init__()
        self._x = [0.0, 0.0, 0.0, 0.0, 0.0, 30.0]   # a default state: step before reset "works"
        self._t, self._alt = 0.0, 0.0


class UnwrappedYawInFlight(ToyPlant):
    """Wraps the heading at reset, then reports it as integrated (what JSBSim's plant used to do)."""

    def _wrap_out(self, a):
        return a


class NoSaturation(ToyPlant):
    def _sat(self, u, lim):
        return u


class WrongStepTime(ToyPlant):
    def _dt_out(self, dt_s):
        return 0.01


class Nondeterministic(ToyPlant):
    def _start(self, ic):
        x = super()._start(ic)
        x[4] = random.uniform(-1e-3, 1e-3)   # noqa: S311 (the point is a non-reproducible start)
        return x


class UsableAfterClose(ToyPlant):
    def close(self):
        self._x = self._x   # nothing is released, nothing refuses

    def _check_use(self, what):
        if self._x is None:
            raise PlantStateError(f"toy: {what} before reset()")


class SwallowingExit(ToyPlant):
    def __exit__(self, *exc):
        self.close()
        return True


class IndefiniteInertia(ToyPlant):
    def _inertia(self):
        return np.array([[1.0, 0.0], [0.0, -0.5]])


class StartsElsewhere(ToyPlant):
    def _start(self, ic):
        x = super()._start(ic)
        x[0] += 5.0
        return x


class AileronReversed(ToyPlant):
    def _aileron_gain(self):
        return -8.0


class RuntimeErrorBeforeReset(ToyPlant):
    def _check_use(self, what):
        if self._x is None:
            raise RuntimeError(f"toy: {what} before reset()")


def test_the_toy_plants_keep_the_contract():
    check_plant(ToyPlant)
    check_plant(ToyAutopilot)


@pytest.mark.parametrize(("broken", "rule"), [
    (NoStateErrorBeforeReset, "step-before-reset"),
    (RuntimeErrorBeforeReset, "step-before-reset"),
    (UnwrappedYawInFlight, "yaw-wrapped"),
    (NoSaturation, "saturation"),
    (WrongStepTime, "step-time"),
    (Nondeterministic, "determinism"),
    (UsableAfterClose, "after-close"),
    (SwallowingExit, "context-manager"),
    (IndefiniteInertia, "model-terms"),
    (StartsElsewhere, "reset-state"),
    (AileronReversed, "aileron-sign"),
])
def test_check_plant_names_the_broken_rule(broken, rule):
    with pytest.raises(AssertionError) as info:
        check_plant(broken)
    msg = str(info.value)
    assert "plant 'toy' (aircraft 'toy-wing')" in msg
    assert f"[{rule}]" in msg, msg
    assert set(re.findall(r"\[([a-z-]+)\]", msg)) <= set(CHECK_RULES)


def test_every_broken_rule_is_listed_in_one_error():
    class TwoFaults(NoSaturation, UnwrappedYawInFlight):
        pass

    with pytest.raises(AssertionError, match=r"(?s)2 rule\(s\).*\[yaw-wrapped\].*\[saturation\]"):
        check_plant(TwoFaults)


def test_plant_kinds_filters_the_plants_that_need_a_link():
    """``plant_kinds(standalone=True)`` is what campaigns, the sweeps and this file fly: every kind but those that
    need a link (``mavlink``); ``standalone=False`` is the rest; together all of them."""
    every = plant_kinds()
    alone, linked = plant_kinds(standalone=True), plant_kinds(standalone=False)
    assert "mavlink" in linked and "mavlink" not in alone and {"jsbsim", "simplified"} <= set(alone)
    assert sorted(alone + linked) == sorted(every)
