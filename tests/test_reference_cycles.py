"""No reference cycles in the loop: what an encounter builds is freed by reference counting as soon as it ends.

A cycle through the planner (a solver closure over the planner that owned it) left every planner's value arrays
to the cyclic collector, which runs rarely when few Python objects hold much memory: a campaign worker grew by
about 40 MB/s, to gigabytes, and spent half its time in the kernel faulting fresh pages in.
"""

from __future__ import annotations

import gc
import weakref

import pytest

from tests.test_campaign import CAMPAIGN_DIR
from uavcosim.campaign import load_campaign
from uavcosim.campaign.fly import fly_encounter
from uavcosim.campaign.model import encounter_scenarios
from uavcosim.planner.api import Planner
from uavcosim.scenario import replace


@pytest.fixture
def no_cyclic_collector():
    gc.collect()
    was = gc.isenabled()
    gc.disable()
    yield
    gc.set_debug(0)
    gc.garbage.clear()
    if was:
        gc.enable()


def _uavcosim_garbage() -> list[str]:
    """Names of the uavcosim objects only the cyclic collector would free."""
    gc.set_debug(gc.DEBUG_SAVEALL)
    gc.collect()
    names = sorted({f"{type(o).__module__}.{type(o).__qualname__}" for o in gc.garbage
                    if type(o).__module__.startswith("uavcosim")})
    gc.set_debug(0)
    gc.garbage.clear()
    return names


@pytest.mark.parametrize("model", ["kinematic", "paper"])
def test_a_planner_is_freed_by_reference_counting(no_cyclic_collector, model):
    on, _, _ = encounter_scenarios(load_campaign(CAMPAIGN_DIR / "campaign_smoke.toml"), 0)
    on = replace(on, **{"planner.model": model})
    p = Planner(on)
    alive = weakref.ref(p)
    del p
    assert alive() is None, "the planner is part of a reference cycle"


def test_a_flown_encounter_leaves_no_cycles(no_cyclic_collector):
    """Both arms of a campaign encounter (planner, replanner, reference, controller, plant, result)."""
    fly_encounter(load_campaign(CAMPAIGN_DIR / "campaign_smoke.toml"), 0)
    assert _uavcosim_garbage() == []


def test_a_jsbsim_run_leaves_no_cycles(no_cyclic_collector):
    """The JSBSim plant (an FGFDMExec per run) is freed by reference counting too."""
    from uavcosim.sim import simulate

    on, _, _ = encounter_scenarios(load_campaign(CAMPAIGN_DIR / "campaign_smoke.toml"), 1)
    simulate(replace(on, duration_s=20.0), plant="jsbsim", progress=False)
    assert _uavcosim_garbage() == []
