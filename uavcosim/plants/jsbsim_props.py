"""One typed catalog of every JSBSim property :mod:`uavcosim.plants.jsbsim` reads or writes.

JSBSim works in feet, pounds, slugs and degrees; this project in SI and radians (``docs/architecture.md``).
Each property is declared once here with its JSBSim unit, and the conversion to and from SI lives
in :class:`Unit`, so a misspelt name is an ``AttributeError`` at import time of the plant and a unit
is converted in exactly one place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

FT_M = 0.3048
"""Metres per international foot (exact)."""
KT_MPS = 1852.0 / 3600.0
"""Metres per second per knot (exact)."""
PSF_PA = 4.4482216152605 / FT_M**2
"""Pascal per pound-force per square foot."""
LBF_N = 4.4482216152605
"""Newton per pound-force (exact)."""
SLUGFT2_KGM2 = 14.593902937206364 * FT_M**2
"""kg m^2 per slug ft^2."""
SLUG_KG = 14.593902937206364
"""kg per slug."""
LBM_KG = 0.45359237
"""kg per pound-mass (exact)."""


class Unit(Enum):
    """A JSBSim unit and its factor to SI (value_SI = value_JSBSim * factor)."""

    NONE = 1.0          # dimensionless / normalised (-1..1, 0..1)
    FT = FT_M           # ft -> m
    FT2 = FT_M**2       # ft^2 -> m^2
    FPS = FT_M          # ft/s -> m/s
    FPS2 = FT_M         # ft/s^2 -> m/s^2
    KT = KT_MPS         # kt -> m/s
    DEG = math.pi / 180.0   # deg -> rad
    RAD = 1.0           # rad
    RPS = 1.0           # rad/s
    RPS2 = 1.0          # rad/s^2
    PSF = PSF_PA        # lbf/ft^2 -> Pa
    LBF = LBF_N         # lbf -> N
    LBFFT = LBF_N * FT_M    # lbf ft -> N m
    SLUG = SLUG_KG      # slug -> kg
    SLUGFT3 = SLUG_KG / FT_M**3  # slug/ft^3 -> kg/m^3
    SEC = 1.0           # s

    def to_si(self, value: float) -> float:
        """JSBSim value -> SI value."""
        return value * self.value

    def from_si(self, value: float) -> float:
        """SI value -> JSBSim value."""
        return value / self.value


@dataclass(frozen=True, slots=True)
class Prop:
    """A JSBSim property path and the unit JSBSim reports it in."""

    name: str
    unit: Unit

    def to_si(self, value: float) -> float:
        return self.unit.to_si(value)

    def from_si(self, value: float) -> float:
        return self.unit.from_si(value)


class P:
    """The catalog (namespace of :class:`Prop`); ``P.H_SL.name == "position/h-sl-ft"``."""

    # initial conditions
    IC_LAT = Prop("ic/lat-geod-rad", Unit.RAD)
    IC_LON = Prop("ic/long-gc-rad", Unit.RAD)
    IC_H_SL = Prop("ic/h-sl-ft", Unit.FT)
    IC_VT = Prop("ic/vt-fps", Unit.FPS)
    IC_PSI = Prop("ic/psi-true-rad", Unit.RAD)
    IC_PHI = Prop("ic/phi-rad", Unit.RAD)
    IC_GAMMA = Prop("ic/gamma-rad", Unit.RAD)
    IC_ALPHA = Prop("ic/alpha-rad", Unit.RAD)
    IC_BETA = Prop("ic/beta-rad", Unit.RAD)
    IC_P = Prop("ic/p-rad_sec", Unit.RPS)
    IC_Q = Prop("ic/q-rad_sec", Unit.RPS)
    IC_R = Prop("ic/r-rad_sec", Unit.RPS)
    IC_TERRAIN = Prop("ic/terrain-elevation-ft", Unit.FT)
    # position / attitude
    LAT = Prop("position/lat-geod-rad", Unit.RAD)
    LON = Prop("position/long-gc-rad", Unit.RAD)
    H_SL = Prop("position/h-sl-ft", Unit.FT)
    H_AGL = Prop("position/h-agl-ft", Unit.FT)
    PHI = Prop("attitude/phi-rad", Unit.RAD)
    THETA = Prop("attitude/theta-rad", Unit.RAD)
    PSI = Prop("attitude/psi-rad", Unit.RAD)
    # velocities
    VT = Prop("velocities/vt-fps", Unit.FPS)
    V_NORTH = Prop("velocities/v-north-fps", Unit.FPS)
    V_EAST = Prop("velocities/v-east-fps", Unit.FPS)
    H_DOT = Prop("velocities/h-dot-fps", Unit.FPS)
    P_BODY = Prop("velocities/p-rad_sec", Unit.RPS)
    Q_BODY = Prop("velocities/q-rad_sec", Unit.RPS)
    R_BODY = Prop("velocities/r-rad_sec", Unit.RPS)
    PHIDOT = Prop("velocities/phidot-rad_sec", Unit.RPS)
    THETADOT = Prop("velocities/thetadot-rad_sec", Unit.RPS)
    PSIDOT = Prop("velocities/psidot-rad_sec", Unit.RPS)
    # accelerations (trim residuals)
    UDOT = Prop("accelerations/udot-ft_sec2", Unit.FPS2)
    WDOT = Prop("accelerations/wdot-ft_sec2", Unit.FPS2)
    QDOT = Prop("accelerations/qdot-rad_sec2", Unit.RPS2)
    # aerodynamics / atmosphere
    ALPHA = Prop("aero/alpha-rad", Unit.RAD)
    BETA = Prop("aero/beta-rad", Unit.RAD)
    QBAR = Prop("aero/qbar-psf", Unit.PSF)
    RHO = Prop("atmosphere/rho-slugs_ft3", Unit.SLUGFT3)
    ROLL_MOMENT_AERO = Prop("moments/l-aero-lbsft", Unit.LBFFT)
    PITCH_MOMENT_AERO = Prop("moments/m-aero-lbsft", Unit.LBFFT)
    YAW_MOMENT_AERO = Prop("moments/n-aero-lbsft", Unit.LBFFT)
    FX_AERO = Prop("forces/fbx-aero-lbs", Unit.LBF)
    FY_AERO = Prop("forces/fby-aero-lbs", Unit.LBF)
    FZ_AERO = Prop("forces/fbz-aero-lbs", Unit.LBF)
    # mass and geometry
    MASS = Prop("inertia/mass-slugs", Unit.SLUG)
    WING_AREA = Prop("metrics/Sw-sqft", Unit.FT2)
    SPAN = Prop("metrics/bw-ft", Unit.FT)
    CHORD = Prop("metrics/cbarw-ft", Unit.FT)
    # flight controls (normalised) and surfaces
    AILERON_CMD = Prop("fcs/aileron-cmd-norm", Unit.NONE)
    ELEVATOR_CMD = Prop("fcs/elevator-cmd-norm", Unit.NONE)
    RUDDER_CMD = Prop("fcs/rudder-cmd-norm", Unit.NONE)
    THROTTLE_CMD = Prop("fcs/throttle-cmd-norm", Unit.NONE)
    PITCH_TRIM = Prop("fcs/pitch-trim-cmd-norm", Unit.NONE)
    ROLL_TRIM = Prop("fcs/roll-trim-cmd-norm", Unit.NONE)
    YAW_TRIM = Prop("fcs/yaw-trim-cmd-norm", Unit.NONE)
    AILERON_POS = Prop("fcs/aileron-pos-rad", Unit.RAD)
    ELEVATOR_POS = Prop("fcs/elevator-pos-rad", Unit.RAD)
    RUDDER_POS = Prop("fcs/rudder-pos-rad", Unit.RAD)
    AILERON_MAX = Prop("fcs/aileron-max-rad", Unit.RAD)     # declared by models in uavcosim/aircraft/
    ELEVATOR_MAX = Prop("fcs/elevator-max-rad", Unit.RAD)
    RUDDER_MAX = Prop("fcs/rudder-max-rad", Unit.RAD)
    SET_RUNNING = Prop("propulsion/set-running", Unit.NONE)
    SIM_TIME = Prop("simulation/sim-time-sec", Unit.SEC)
    DT = Prop("simulation/dt", Unit.SEC)


BOOK_PREFIX = "aero/book/"
"""Models in ``uavcosim/aircraft/`` declare their book constants as ``aero/book/<Airframe field>`` properties."""
