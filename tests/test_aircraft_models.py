"""Smoke over every model in uavcosim/aircraft/ plus JSBSim's c172x: trims level and flies 60 s straight and
level with the longitudinal holds within +-10 m and +-2 m/s (issue acceptance)."""

from __future__ import annotations

import pytest

from uavcosim.control.holds import LongitudinalHolds
from uavcosim.plants.base import Command, InitialCondition
from uavcosim.plants.jsbsim import PROJECT_AIRCRAFT_DIR, JSBSimPlant

MODELS = sorted(d.name for d in PROJECT_AIRCRAFT_DIR.iterdir() if (d / f"{d.name}.xml").is_file())
SPEED = {"c172x": 50.0}          # each at its own sensible cruise speed; the UAVs at the paper's 30 m/s


@pytest.mark.parametrize("name", [*MODELS, "c172x"])
def test_trims_and_flies_60_s_straight_and_level(name):
    v = SPEED.get(name, 30.0)
    with JSBSimPlant(name) as p:
        s = p.reset(InitialCondition(0.0, 0.0, 0.0, v, 300.0))
        assert 0.0 < p.trim_command.throttle < 0.95       # trimmed with throttle margin
        holds = LongitudinalHolds(300.0, v, p.trim_command, 0.02)
        worst_h = worst_v = worst_y = 0.0
        for _ in range(3000):
            e, t = holds.command(s)
            roll_hold = -0.5 * s.roll_rad - 0.05 * s.roll_rate_rps   # wings level (aileron)
            s = p.step(Command(roll_hold, 0.0, e, t), 0.02)
            worst_h = max(worst_h, abs(s.altitude_m - 300.0))
            worst_v = max(worst_v, abs(s.speed_mps - v))
            worst_y = max(worst_y, abs(s.y_m))
    assert s.t_s == pytest.approx(60.0)
    assert worst_h < 10.0 and worst_v < 2.0
    assert s.x_m == pytest.approx(60.0 * v, rel=0.02)     # straight ahead at the held speed
    assert worst_y < 30.0
