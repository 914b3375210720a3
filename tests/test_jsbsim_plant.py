"""JSBSimPlant behaviour: protocol, aircraft resolution, step rules, divergence, model terms, output."""

from __future__ import annotations

import math
import shutil
import socket

import numpy as np
import pytest

from uavcosim.airframe import AEROSONDE, G_MPS2
from uavcosim.control.holds import LongitudinalHolds
from uavcosim.plants.base import Command, InitialCondition, Limits, PlantDiverged, PlantSetupError, PlantStateError
from uavcosim.plants.jsbsim import PROJECT_AIRCRAFT_DIR, JSBSimPlant, parse_flightgear
from uavcosim.plants.jsbsim_props import P

IC = InitialCondition(60.0, 300.0, 0.0, 30.0, 300.0)


@pytest.fixture
def plant():
    with JSBSimPlant() as p:
        yield p


def test_is_a_plant_and_defaults(plant):
    assert plant.name == "jsbsim" and plant.aircraft == "aerosonde"
    assert plant.limits.max_aileron_rad == pytest.approx(math.radians(25.0))
    assert plant.limits.max_rudder_rad == pytest.approx(math.radians(30.0))


def test_reset_places_and_trims(plant):
    s = plant.reset(InitialCondition(60.0, 300.0, math.radians(45.0), 30.0, 300.0))
    assert (s.t_s, s.x_m, s.y_m) == pytest.approx((0.0, 60.0, 300.0), abs=1e-6)
    assert s.altitude_m == pytest.approx(300.0, abs=1e-6) and s.speed_mps == pytest.approx(30.0, abs=1e-9)
    assert s.yaw_rad == pytest.approx(math.radians(45.0), abs=1e-9)
    assert plant.trim_command.elevator_rad < 0.0 < plant.trim_command.throttle < 1.0
    # hands off at the trim: 10 s later it is still level at the same speed, on course
    s = plant.step(plant.trim_command, 10.0)
    assert s.altitude_m == pytest.approx(300.0, abs=0.5) and s.speed_mps == pytest.approx(30.0, abs=0.1)
    assert math.hypot(s.x_m - 60.0, s.y_m - 300.0) == pytest.approx(300.0, rel=2e-3)
    assert math.atan2(s.y_m - 300.0, s.x_m - 60.0) == pytest.approx(math.radians(45.0), abs=2e-3)


def test_yaw_and_course_are_wrapped(plant):
    """The VehicleState convention on JSBSim too: a right turn through south keeps yaw and course in (-pi, pi]
    (they jump from +pi to -pi); an IC heading given outside that range is reported wrapped."""
    s = plant.reset(InitialCondition(0.0, 0.0, 3 * math.pi - 0.02, 30.0, 300.0))
    assert s.yaw_rad == pytest.approx(math.pi - 0.02, abs=1e-9)
    yaws, courses = [], []
    for _ in range(100):
        da = 0.6 * (math.radians(30.0) - s.roll_rad) - 0.08 * s.roll_rate_rps
        s = plant.step(Command(da, 0.0, plant.trim_command.elevator_rad, plant.trim_command.throttle), 0.02)
        yaws.append(s.yaw_rad)
        courses.append(s.course_rad)
    assert min(yaws) < -3.0 and max(yaws) > 3.0      # it did turn through south
    assert all(-math.pi < a <= math.pi for a in yaws + courses)


def test_a_second_reset_flies_exactly_as_a_fresh_plant(plant):
    """JSBSim's initial-condition object keeps the last run's velocities; the plant rebuilds the FGFDMExec at every
    reset after the first, so the same ic and commands give bit-identical states."""
    def fly(p):
        states = [p.reset(IC)]
        for k in range(10):
            cmd = Command(0.1 if k < 3 else 0.0, 0.0, p.trim_command.elevator_rad, p.trim_command.throttle)
            states.append(p.step(cmd, 0.02))
        return states

    first = fly(plant)
    plant.reset(InitialCondition(0.0, 0.0, 2.0, 25.0, 500.0))   # somewhere else in between
    assert fly(plant) == first
    with JSBSimPlant() as fresh:
        assert fly(fresh) == first


def test_initial_position_is_exact(plant):
    """No float64 latitude round-off at t = 0: a start on a grid-cell boundary stays on it (case 3)."""
    s = plant.reset(InitialCondition(30.0, 750.0, 0.0, 30.0, 300.0))
    assert (s.x_m, s.y_m) == (30.0, 750.0)
    s = plant.step(plant.trim_command, 1.0)
    assert s.x_m == pytest.approx(60.0, abs=0.05) and s.y_m == pytest.approx(750.0, abs=0.01)


def test_engine_wall_time_counts_jsbsims_steps_since_the_reset(plant):
    """``engine_wall_s`` (what ``bench loop`` sets beside bare stepping) is the wall time inside JSBSim's steps:
    zero after a reset, growing with each step, never more than the steps' own wall time, and zero again at the
    next reset."""
    import time

    plant.reset(IC)
    assert plant.engine_wall_s == 0.0
    t0 = time.perf_counter()
    plant.step(plant.trim_command, 1.0)          # 200 JSBSim steps
    wall = time.perf_counter() - t0
    first = plant.engine_wall_s
    assert 0.0 < first <= wall
    plant.step(plant.trim_command, 0.02)
    assert plant.engine_wall_s > first
    plant.reset(IC)
    assert plant.engine_wall_s == 0.0


def test_step_must_be_whole_jsbsim_steps(plant):
    plant.reset(IC)
    plant.step(plant.trim_command, 0.02)       # 4 steps at 200 Hz
    for bad in (0.0, 0.001, 0.0125, -0.02):
        with pytest.raises(PlantSetupError, match="whole number"):
            plant.step(plant.trim_command, bad)


def test_bad_constructor_input_is_a_setup_error():
    with pytest.raises(PlantSetupError, match="rate_hz"):
        JSBSimPlant(rate_hz=0.0)
    with pytest.raises(PlantSetupError, match="limits"):
        JSBSimPlant(limits=Limits(0.0, 0.1))
    with pytest.raises(PlantSetupError, match="latitude"):
        JSBSimPlant(origin_lat_deg=95.0)
    with pytest.raises(PlantSetupError, match="port"):
        JSBSimPlant(flightgear="127.0.0.1:99999")


def test_misuse_is_a_plant_state_error(plant):
    s = InitialCondition(0.0, 0.0, 0.0, 30.0, 300.0)
    with pytest.raises(PlantStateError, match="before reset"):
        plant.step(plant.trim_command, 0.02)
    st = plant.reset(s)
    plant.close()
    for call in (lambda: plant.step(plant.trim_command, 0.02), lambda: plant.model_terms(st),
                 lambda: plant.reset(s), lambda: plant.read(P.QBAR)):
        with pytest.raises(PlantStateError, match="after close"):
            call()


def test_bad_aircraft_names_it():
    with pytest.raises(PlantSetupError, match="no_such_plane"):
        JSBSimPlant("no_such_plane")
    with pytest.raises(PlantSetupError, match="not a model name"):
        JSBSimPlant("../c172x")


def test_aircraft_dir_override_and_shipped_aircraft(tmp_path):
    shutil.copytree(PROJECT_AIRCRAFT_DIR / "aerosonde", tmp_path / "myuav")
    (tmp_path / "myuav" / "aerosonde.xml").rename(tmp_path / "myuav" / "myuav.xml")
    with JSBSimPlant("myuav", aircraft_dir=tmp_path) as p:
        assert p.reset(IC).speed_mps == pytest.approx(30.0)
    with JSBSimPlant("c172x", aircraft_dir=tmp_path) as p:   # falls through to JSBSim's own data
        assert p.airframe is None


def test_close_twice_is_safe_and_closed_plant_refuses():
    p = JSBSimPlant()
    p.close()
    p.close()
    with pytest.raises(PlantStateError, match="closed"):
        p.reset(IC)


def test_untrimmable_condition_names_aircraft_and_condition():
    with JSBSimPlant() as p, pytest.raises(PlantSetupError, match=r"aerosonde.*8\.0 m/s"):
        p.reset(InitialCondition(0.0, 0.0, 0.0, 8.0, 300.0))    # far below the stall speed (~17 m/s)


def test_full_down_elevator_diverges_with_a_reason(plant):
    plant.reset(IC)
    with pytest.raises(PlantDiverged) as info:
        for _ in range(3000):
            plant.step(Command(0.0, 0.0, math.radians(25.0), 1.0), 0.02)
    assert any(w in info.value.reason for w in ("ground", "overspeed", "attitude"))


def test_full_up_elevator_idle_stalls(plant):
    plant.reset(IC)
    with pytest.raises(PlantDiverged) as info:
        for _ in range(3000):
            plant.step(Command(0.0, 0.0, -math.radians(25.0), 0.0), 0.02)
    assert "stall" in info.value.reason or "attitude" in info.value.reason


def test_model_terms_are_the_books_at_the_current_qbar(plant):
    s = plant.reset(IC)
    s = plant.step(Command(math.radians(3.0), 0.0, plant.trim_command.elevator_rad, plant.trim_command.throttle), 0.5)
    terms = plant.exact_model_terms(s)
    # written out from the airframe book and JSBSim's own dynamic pressure (not the plant's rho V^2 / 2):
    # I = diag(Jx, Jz), M = qbar S b T D B with D = diag(Jx, Jz) J2^-1, T = diag(1, 1/cos phi)
    af = AEROSONDE
    j2 = np.array([[af.jx, -af.jxz], [-af.jxz, af.jz]])
    d = np.diag([af.jx, af.jz]) @ np.linalg.inv(j2)
    t = np.diag([1.0, 1.0 / math.cos(s.roll_rad)])
    b = np.array([[af.c_ell_delta_a, af.c_ell_delta_r], [af.c_n_delta_a, af.c_n_delta_r]])
    m = plant.read(P.QBAR) * af.wing_area_m2 * af.span_m * t @ d @ b
    np.testing.assert_allclose(terms.input_matrix, m, rtol=2e-3)   # JSBSim's qbar uses its own airspeed
    np.testing.assert_allclose(terms.inertia, np.diag([af.jx, af.jz]), rtol=1e-6)   # slug ft^2 to kg m^2
    assert terms.input_matrix[0, 0] > 0 and abs(s.roll_rad) > math.radians(0.5)   # it rolled right: T matters
    # JSBSim's air at 300 m is thinner than the book's 1.2682: M scales with the actual q-bar
    assert plant.read(P.RHO) < AEROSONDE.rho_kgpm3


def test_model_terms_predict_jsbsims_roll_and_yaw_acceleration(plant):
    """Eq. 5 at trim (no rates, no sideslip): I Upsilon_ddot = M u; JSBSim's p_dot, r_dot agree."""
    s = plant.reset(IC)
    m = plant.exact_model_terms(s)
    u = np.array([math.radians(4.0), math.radians(-3.0)])
    plant.step(Command(u[0], u[1], plant.trim_command.elevator_rad, plant.trim_command.throttle), 1 / plant.rate_hz)
    pdot = plant._fdm["accelerations/pdot-rad_sec2"]
    rdot = plant._fdm["accelerations/rdot-rad_sec2"]
    pred = np.linalg.solve(m.inertia, m.input_matrix @ u - m.dissipation)
    assert pdot == pytest.approx(pred[0], rel=5e-3) and rdot == pytest.approx(pred[1], rel=5e-3)


def test_identification_recovers_the_books_derivatives(plant):
    """The identification used for shipped aircraft, run on the aerosonde, gives back the book's numbers.

    Exception by physics, not error: JSBSim's identified C_Y_beta is the body-axis derivative, the book's
    wind-axis C_Y_beta minus the drag coefficient (the drag vector turns with beta)."""
    plant.reset(IC)
    idf = plant.identify_airframe(IC)
    for name in ("c_ell_beta", "c_ell_p", "c_ell_r", "c_ell_delta_a", "c_ell_delta_r", "c_n_beta", "c_n_p",
                 "c_n_r", "c_n_delta_a", "c_n_delta_r", "c_y_delta_r", "c_m_alpha", "c_m_q", "c_m_delta_e",
                 "c_l_alpha", "c_l_delta_e", "c_l_0", "c_m_0"):
        assert getattr(idf, name) == pytest.approx(getattr(AEROSONDE, name), rel=1e-3, abs=1e-6), name
    c_d_trim = idf.c_d_p
    assert idf.c_y_beta == pytest.approx(AEROSONDE.c_y_beta - c_d_trim, rel=2e-3)
    assert idf.jx == pytest.approx(AEROSONDE.jx, rel=1e-6) and idf.jxz == pytest.approx(AEROSONDE.jxz, rel=1e-5)


def test_shipped_aircraft_get_identified_model_terms_that_predict_jsbsim():
    """c172x has no book data: its derivatives are identified at the trim point, and Eq. 5 with them
    predicts JSBSim's roll and yaw accelerations 0.3 s into an aileron/rudder step (surfaces settled,
    rates and sideslip building up) within 5 % of the step's acceleration."""
    with JSBSimPlant("c172x") as p:
        s = p.reset(InitialCondition(0.0, 0.0, 0.0, 50.0, 300.0))
        assert p.airframe_source == "identified" and p.airframe.c_ell_delta_a > 0 and p.airframe.c_n_r < 0
        u = np.array([math.radians(4.0), math.radians(-3.0)])
        s = p.step(Command(u[0], u[1], p.trim_command.elevator_rad, p.trim_command.throttle), 0.3)
        m = p.exact_model_terms(s)
        pred = np.linalg.solve(m.inertia, m.input_matrix @ u - m.dissipation)
        pdot, rdot = p._fdm["accelerations/pdot-rad_sec2"], p._fdm["accelerations/rdot-rad_sec2"]
        scale = np.abs(np.linalg.solve(m.inertia, m.input_matrix @ u))
    assert abs(pdot - pred[0]) < 0.05 * scale[0]
    assert abs(rdot / math.cos(s.roll_rad) - pred[1]) < 0.05 * scale[1]   # psi_ddot ~ r_dot / cos(phi)


def test_thirty_degree_turn_with_roll_pd_and_holds(plant):
    """20 s at 30 deg bank (aileron roll PD, rudder 0): holds within +-10 m / +-2 m/s, and the turn rate
    is g tan(phi)/V (Eq. 4) within 8 % (the uncoordinated turn slips a little: the book's C_Y_beta
    side force then carries part of the turn)."""
    s = plant.reset(IC)
    holds = LongitudinalHolds(300.0, 30.0, plant.trim_command, 0.02)
    err_h = err_v = 0.0
    ratios = []
    for _ in range(1000):
        e, t = holds.command(s)
        da = 0.6 * (math.radians(30.0) - s.roll_rad) - 0.08 * s.roll_rate_rps
        s = plant.step(Command(da, 0.0, e, t), 0.02)
        err_h, err_v = max(err_h, abs(s.altitude_m - 300.0)), max(err_v, abs(s.speed_mps - 30.0))
        if s.t_s > 5.0:
            ratios.append(s.yaw_rate_rps / (G_MPS2 * math.tan(s.roll_rad) / s.speed_mps))
    assert err_h < 10.0 and err_v < 2.0
    assert s.roll_rad == pytest.approx(math.radians(30.0), abs=math.radians(1.0))
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.08)
    assert err_h < 1.0 and err_v < 0.5   # what the holds actually achieve (docs/jsbsim-plant.md)


def test_flightgear_native_fdm_over_udp():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5.0)
    port = sock.getsockname()[1]
    try:
        with JSBSimPlant(flightgear=f"127.0.0.1:{port}") as p:
            p.reset(IC)
            p.step(p.trim_command, 0.2)
            data, _ = sock.recvfrom(4096)
    finally:
        sock.close()
    assert len(data) == 408 and int.from_bytes(data[:4], "big") == 24    # FGNetFDM version 24


def test_parse_flightgear():
    assert parse_flightgear("") == ("127.0.0.1", 5550)
    assert parse_flightgear(":5600") == ("127.0.0.1", 5600)
    assert parse_flightgear("10.0.0.2:5501") == ("10.0.0.2", 5501)
    with pytest.raises(PlantSetupError, match="port"):
        parse_flightgear("host:99999")
