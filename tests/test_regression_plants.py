"""Simplified plant against JSBSim on the same references, and golden traces of both.

The users' own workflow: both plants fly one reference (the first plan, no replanning, no noise); the gap
between them is pinned per case, and each plant's trace is pinned against ``tests/data/golden_*``
(regenerate with ``tools/regen_golden.py`` after a deliberate change). A failure prints a per-channel
max-difference table.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.closed_loop import assert_closed_loop_bounds
from uavcosim import load_scenario
from uavcosim.compare import plant_gap
from uavcosim.golden import (
    CLOSED_LOOP_CASES,
    GOLDEN_CASES,
    closed_loop_golden_run,
    diff_table,
    golden_run,
    read_trace,
)

DATA = Path(__file__).parent / "data"

# Stated tolerances of the simplified-vs-JSBSim gap (docs/plant-comparison.md has the measured values).
# Measured when the golden traces were made (position m / heading deg / roll deg): heading_step 1.4 / 1.08 / 0.09,
# case1 0.8 / 0.35 / 0.03, case3 1.2 / 0.92 / 0.07. The heading gap is JSBSim's sideslip in turns (the
# controller's model terms assume beta = 0, Appendix A). The limits leave about 2x margin, far inside one cell.
GAP_LIMITS = {  # case: (max position m, max heading deg, max roll deg)
    "heading_step": (3.0, 2.0, 0.3),
    "case1": (2.0, 1.0, 0.3),
    "case3": (3.0, 2.0, 0.3),
}


@pytest.fixture(scope="module")
def traces():
    out = {}
    for case, path in GOLDEN_CASES.items():
        sc = load_scenario(path)
        out[case] = {plant: golden_run(sc, plant) for plant in ("simplified", "jsbsim")}
    return out


@pytest.mark.parametrize("case", list(GOLDEN_CASES))
@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
def test_golden_trace(traces, case, plant):
    golden = read_trace(DATA / f"golden_{case}_{plant}.csv")
    ok, table = diff_table(golden, traces[case][plant])
    assert ok, f"\n{case} on {plant} differs from tests/data/golden_{case}_{plant}.csv:\n{table}"


@pytest.mark.parametrize("case", list(GOLDEN_CASES))
def test_simplified_matches_jsbsim_within_stated_gap(traces, case):
    class _R:  # plant_gap reads channels by name
        def __init__(self, ch):
            self.ch = ch

        def __getitem__(self, k):
            return self.ch[k]

    g = plant_gap(_R(traces[case]["simplified"]), _R(traces[case]["jsbsim"]))
    pos, hdg, roll = GAP_LIMITS[case]
    assert g.common_s >= 30.0
    assert g.max_position_m <= pos, g
    assert g.max_heading_deg <= hdg, g
    assert g.max_roll_deg <= roll, g


@pytest.mark.parametrize("case", list(CLOSED_LOOP_CASES))
@pytest.mark.parametrize("plant", ["simplified", "jsbsim"])
def test_closed_loop_golden_trace(case, plant):
    """The whole loop pinned, replanning and noise on, the paper's planner model: the intruder's turn at 11.5 s
    makes a new conflict that is replanned at once (between the 5 s replan periods)."""
    sc = load_scenario(CLOSED_LOOP_CASES[case])
    new, r = closed_loop_golden_run(sc, plant)
    assert r.scenario.planner.model.value == "paper" and r.scenario.noise.enabled
    off_period = [p.t_s for p in r.plans if abs(p.t_s / 5.0 - round(p.t_s / 5.0)) > 1e-9]
    assert off_period and 11.5 <= off_period[0] <= 11.6 + 1e-9, off_period
    assert r.success, (r.summary.outcome, r.summary.reason)
    assert_closed_loop_bounds(r)   # roll and yaw within 3 deg (measured <= 1.1 deg), deflections within limits
    golden = read_trace(DATA / f"golden_{case}_{plant}.csv")
    ok, table = diff_table(golden, new)
    assert ok, f"\n{case} on {plant} differs from tests/data/golden_{case}_{plant}.csv:\n{table}"


def test_diff_table_reports_the_failing_channel():
    t = np.arange(5.0)
    golden = {k: np.zeros(5) for k in ("x_m", "y_m", "altitude_m", "speed_mps", "roll_deg", "yaw_deg",
                                       "aileron_deg", "rudder_deg")}
    golden["t_s"] = t
    new = {k: v.copy() for k, v in golden.items()}
    new["roll_deg"][3] = 1.5
    new["yaw_deg"][2] = 359.95   # wraps to -0.05: within tolerance
    ok, table = diff_table(golden, new)
    assert not ok
    row = next(line for line in table.splitlines() if line.startswith("roll_deg"))
    assert "FAIL" in row and "1.5" in row and "3.00" in row
    assert "PASS" in next(line for line in table.splitlines() if line.startswith("yaw_deg"))
