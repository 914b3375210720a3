"""Published airframe data of the Aerosonde-class small UAV used by both plants.

Source: R. W. Beard and T. W. McLain, *Small Unmanned Aircraft: Theory and Practice*, Princeton
University Press, 2012, Appendix E (Aerosonde UAV); copied in ``docs/sources/aerosonde-beard-mclain.md``.
Axes are the book's: body x forward, y right, z down. Rate derivatives multiply the non-dimensional
rates p*b/(2V), q*c/(2V), r*b/(2V). Control derivatives are per radian.

Sign convention of this project: positive aileron ``delta_a`` rolls right wing down (the book's
``C_ell_delta_a = +0.08`` gives a positive rolling moment); positive rudder ``delta_r`` gives the book's
moments as printed (``C_n_delta_r = -0.032``: nose left, ``C_ell_delta_r = +0.105``: roll right). The
JSBSim plant maps these to JSBSim's own deflection signs in one place, and a test checks that a positive
command moves both plants the same way.

The same numbers are written, with their source, in ``uavcosim/aircraft/aerosonde/aerosonde.xml``; a test checks
that the two agree, so the simplified plant and the JSBSim model describe one aircraft.
"""

from __future__ import annotations

from dataclasses import dataclass

G_MPS2 = 9.80665
"""Standard gravity, m/s^2."""


@dataclass(frozen=True, slots=True)
class Airframe:
    """Mass, inertia (kg m^2), geometry (m, m^2) and non-dimensional aerodynamic derivatives."""

    name: str
    mass_kg: float
    jx: float
    jy: float
    jz: float
    jxz: float
    wing_area_m2: float
    span_m: float
    chord_m: float
    rho_kgpm3: float
    # lift / drag / pitch
    c_l_0: float
    c_l_alpha: float
    c_l_delta_e: float
    c_d_0: float
    c_d_alpha: float
    c_d_p: float
    c_m_0: float
    c_m_alpha: float
    c_m_q: float
    c_m_delta_e: float
    # side force
    c_y_beta: float
    c_y_delta_r: float
    # roll moment
    c_ell_beta: float
    c_ell_p: float
    c_ell_r: float
    c_ell_delta_a: float
    c_ell_delta_r: float
    # yaw moment
    c_n_beta: float
    c_n_p: float
    c_n_r: float
    c_n_delta_a: float
    c_n_delta_r: float


AEROSONDE = Airframe(
    name="aerosonde",
    mass_kg=13.5,
    jx=0.8244,
    jy=1.135,
    jz=1.759,
    jxz=0.1204,
    wing_area_m2=0.55,
    span_m=2.8956,
    chord_m=0.18994,
    rho_kgpm3=1.2682,
    c_l_0=0.28,
    c_l_alpha=3.45,
    c_l_delta_e=-0.36,
    c_d_0=0.03,
    c_d_alpha=0.30,
    c_d_p=0.0437,
    c_m_0=-0.02338,
    c_m_alpha=-0.38,
    c_m_q=-3.6,
    c_m_delta_e=-0.5,
    c_y_beta=-0.98,
    c_y_delta_r=-0.17,
    c_ell_beta=-0.12,
    c_ell_p=-0.26,
    c_ell_r=0.14,
    c_ell_delta_a=0.08,
    c_ell_delta_r=0.105,
    c_n_beta=0.25,
    c_n_p=0.022,
    c_n_r=-0.35,
    c_n_delta_a=0.06,
    c_n_delta_r=-0.032,
)
"""The Aerosonde data set of Beard & McLain (2012), Appendix E."""
