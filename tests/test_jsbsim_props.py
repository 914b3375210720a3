"""The JSBSim property catalog: unit conversions and that every path exists in JSBSim."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from uavcosim.plants.jsbsim import JSBSimPlant
from uavcosim.plants.jsbsim_props import FT_M, P, Prop, Unit

CATALOG = [v for v in vars(P).values() if isinstance(v, Prop)]


def test_known_conversions():
    assert Unit.FT.to_si(1.0) == 0.3048
    assert Unit.FT.to_si(1000.0) == pytest.approx(304.8, abs=1e-12)
    assert Unit.DEG.to_si(180.0) == pytest.approx(math.pi, rel=1e-15)
    assert Unit.KT.to_si(1.0) == pytest.approx(1852.0 / 3600.0, rel=1e-15)
    assert Unit.PSF.to_si(1.0) == pytest.approx(47.880259, rel=1e-7)          # 1 lbf/ft^2 in Pa
    assert Unit.LBFFT.to_si(1.0) == pytest.approx(1.3558179, rel=1e-7)        # 1 lbf ft in N m
    assert Unit.SLUGFT3.to_si(0.0023769) == pytest.approx(1.2250, rel=1e-4)   # sea-level ISA density
    assert P.H_SL.name == "position/h-sl-ft" and P.H_SL.unit is Unit.FT
    assert P.VT.to_si(1.0 / FT_M) == pytest.approx(1.0)


@given(st.floats(-1e6, 1e6), st.sampled_from(list(Unit)))
def test_round_trip(x, unit):
    assert unit.from_si(unit.to_si(x)) == pytest.approx(x, rel=1e-12, abs=1e-9)


def test_catalog_names_are_unique():
    names = [p.name for p in CATALOG]
    assert len(names) == len(set(names))


def test_every_catalog_property_exists_in_jsbsim():
    """A misspelt path would silently create a new property in JSBSim; check each against the model."""
    with JSBSimPlant("aerosonde") as plant:
        pm = plant._pm
        missing = [p.name for p in CATALOG if not pm.hasNode(p.name)]
    assert missing == []
