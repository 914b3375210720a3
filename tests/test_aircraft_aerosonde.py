"""uavcosim/aircraft/aerosonde/aerosonde.xml describes the same aircraft as uavcosim.airframe.AEROSONDE.

The XML is parsed (not loaded through the plant), its JSBSim units converted back to SI with the
catalog's factors, and compared with the book's numbers; then JSBSim's own view (inertia matrix,
thrust) is checked against the same data.
"""

from __future__ import annotations

import math
import re
import warnings
import xml.etree.ElementTree as ET
from dataclasses import fields

import numpy as np
import pytest

from uavcosim.airframe import AEROSONDE
from uavcosim.plants.base import Command, InitialCondition
from uavcosim.plants.jsbsim import PROJECT_AIRCRAFT_DIR, JSBSimPlant
from uavcosim.plants.jsbsim_props import FT_M, LBF_N, LBM_KG, SLUGFT2_KGM2, P

XML = PROJECT_AIRCRAFT_DIR / "aerosonde" / "aerosonde.xml"
ENGINE = PROJECT_AIRCRAFT_DIR / "aerosonde" / "Engines" / "aerosonde_motor.xml"


@pytest.fixture(scope="module")
def root() -> ET.Element:
    return ET.parse(XML).getroot()


def _num(el: ET.Element, path: str) -> tuple[float, str]:
    e = el.find(path)
    assert e is not None, path
    return float(e.text), e.get("unit", "")


def test_mass_inertia_geometry_match_the_book(root):
    conv = {"FT2": FT_M**2, "FT": FT_M, "SLUG*FT2": SLUGFT2_KGM2, "LBS": LBM_KG}
    checks = {
        "metrics/wingarea": AEROSONDE.wing_area_m2,
        "metrics/wingspan": AEROSONDE.span_m,
        "metrics/chord": AEROSONDE.chord_m,
        "mass_balance/ixx": AEROSONDE.jx,
        "mass_balance/iyy": AEROSONDE.jy,
        "mass_balance/izz": AEROSONDE.jz,
        "mass_balance/ixz": -AEROSONDE.jxz,   # JSBSim's (1,3) element, see the XML comment
        "mass_balance/emptywt": AEROSONDE.mass_kg,
    }
    for path, expected in checks.items():
        v, unit = _num(root, path)
        assert v * conv[unit] == pytest.approx(expected, rel=1e-6), path


def test_every_aerodynamic_derivative_matches_the_book(root):
    declared = {
        e.text.strip(): float(e.get("value"))
        for e in root.iter("property")
        if e.get("value") is not None and e.text.strip().startswith("aero/book/")
    }
    aero_fields = [f.name for f in fields(AEROSONDE) if f.name.startswith("c_")]
    assert len(aero_fields) == 22
    for name in aero_fields:
        head, _, rest = name[2:].partition("_")
        key = f"aero/book/C_{head.upper() if head in ('l', 'd', 'y') else head}_{rest}"
        assert declared[key] == getattr(AEROSONDE, name), key
    assert declared["aero/book/rho-kgpm3"] == AEROSONDE.rho_kgpm3
    # book values not in airframe.py (docs/sources/aerosonde-beard-mclain.md)
    assert declared["aero/book/e"] == 0.9
    assert declared["aero/book/M"] == 50.0 and declared["aero/book/alpha0"] == 0.4712
    for zero in ("C_L_q", "C_D_q", "C_D_delta_e", "C_Y_0", "C_Y_p", "C_Y_r", "C_Y_delta_a", "C_ell_0", "C_n_0"):
        assert declared[f"aero/book/{zero}"] == 0.0


def test_deflection_limits_are_eq6(root):
    declared = {e.text.strip(): float(e.get("value")) for e in root.iter("property") if e.get("value")}
    assert declared["fcs/aileron-max-rad"] == pytest.approx(math.radians(25.0), rel=1e-9)
    assert declared["fcs/rudder-max-rad"] == pytest.approx(math.radians(30.0), rel=1e-9)


def test_every_number_in_the_xml_has_a_source_comment():
    """Each numeric value sits on a line with a comment or in a top-level section whose comment
    (before the number) names the source; the file header is exempt."""
    lines = XML.read_text().splitlines()
    numeric = re.compile(r">\s*-?\d[\d.eE+-]*\s*<")
    section_has_comment = comment_before = False
    for i, line in enumerate(lines):
        if re.match(r"^  <!--", line):                 # a top-level comment introduces the next section
            comment_before = True
        elif re.match(r"^  <[a-z_]+[ >]", line):        # a top-level section starts
            section_has_comment, comment_before = comment_before, False
        section_has_comment = section_has_comment or "<!--" in line
        if numeric.search(line) and "<fileheader>" not in line and not re.search(r"date|version", line):
            assert section_has_comment, f"line {i + 1} has a number without a source comment: {line.strip()}"


def test_jsbsim_inertia_matrix_is_the_books():
    with JSBSimPlant("aerosonde") as plant:
        with warnings.catch_warnings():  # JSBSim returns a numpy.matrix
            warnings.simplefilter("ignore", PendingDeprecationWarning)
            j = np.asarray(plant._fdm.get_mass_balance().get_J()) * SLUGFT2_KGM2
        af = plant.airframe
    book = np.array([[AEROSONDE.jx, 0, -AEROSONDE.jxz], [0, AEROSONDE.jy, 0], [-AEROSONDE.jxz, 0, AEROSONDE.jz]])
    assert np.allclose(j, book, rtol=2e-6, atol=1e-9)
    for f in fields(AEROSONDE):   # the airframe the plant reads back from the model is the book's
        if f.name != "name":
            assert getattr(af, f.name) == pytest.approx(getattr(AEROSONDE, f.name), rel=1e-6), f.name


def mclain_full_throttle_thrust(speed_mps: float) -> float:
    """Thrust (N) of McLain's motor/propeller model at full throttle (torque balance, quadratic in Omega)."""
    rho, d = 1.2682, 0.508
    kq = (1.0 / 145.0) * 60.0 / (2.0 * math.pi)
    r_m, i0, v_in = 0.042, 1.5, 44.4
    cq = (0.005230, 0.004970, -0.01664)
    ct = (0.09357, -0.06044, -0.1079)
    a = rho * cq[0] * d**5 / (2 * math.pi) ** 2
    b = rho * cq[1] * d**4 * speed_mps / (2 * math.pi) + kq**2 / r_m
    c = rho * d**3 * cq[2] * speed_mps**2 - kq * v_in / r_m + kq * i0
    omega = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    j = 2 * math.pi * speed_mps / (omega * d)
    n = omega / (2 * math.pi)
    return rho * n**2 * d**4 * (ct[0] + ct[1] * j + ct[2] * j * j)


def test_thrust_rating_is_the_mclain_model_at_30_mps():
    t_max = mclain_full_throttle_thrust(30.0)
    assert t_max == pytest.approx(23.86, abs=0.01)
    watts = float(re.search(r'<power unit="WATTS">\s*([\d.]+)', ENGINE.read_text()).group(1))
    assert watts * 0.7375621 * LBF_N == pytest.approx(t_max, rel=1e-3)   # direct thruster: lbf = ft lbf/s
    with JSBSimPlant("aerosonde") as plant:
        plant.reset(InitialCondition(0.0, 0.0, 0.0, 30.0, 300.0))
        plant.step(Command(0.0, 0.0, plant.trim_command.elevator_rad, 1.0), 0.02)
        thrust = plant._fdm["propulsion/engine/thrust-lbs"] * LBF_N
    assert thrust == pytest.approx(t_max, rel=1e-3)


def test_trim_at_30_mps_matches_the_books_static_balance():
    """Level trim: C_L = m g/(q S) from alpha and elevator, C_m = 0, thrust = polar drag."""
    af = AEROSONDE
    with JSBSimPlant("aerosonde") as plant:
        plant.reset(InitialCondition(0.0, 0.0, 0.0, 30.0, 300.0))
        alpha, de, thr = plant.trim_alpha_rad, plant.trim_command.elevator_rad, plant.trim_command.throttle
        rho = plant.read(P.RHO)
        qbar = plant.read(P.QBAR)
    assert qbar == pytest.approx(0.5 * rho * 30.0**2, rel=1e-3)
    c_l = af.c_l_0 + af.c_l_alpha * alpha + af.c_l_delta_e * de
    c_m = af.c_m_0 + af.c_m_alpha * alpha + af.c_m_delta_e * de
    c_d = af.c_d_p + (af.c_l_0 + af.c_l_alpha * alpha) ** 2 / (math.pi * 0.9 * af.span_m**2 / af.wing_area_m2)
    assert c_m == pytest.approx(0.0, abs=1e-5)
    # lift + thrust component balance weight (thrust along body x at pitch = alpha in level flight)
    t = thr * mclain_full_throttle_thrust(30.0)
    assert qbar * af.wing_area_m2 * c_l + t * math.sin(alpha) == pytest.approx(af.mass_kg * 9.80665, rel=3e-3)
    assert t * math.cos(alpha) == pytest.approx(qbar * af.wing_area_m2 * c_d, rel=3e-3)
    assert 0.4 < thr < 0.8   # cruise with margin
