"""The closed loop: sense, replan when due, build the reference, control, advance, record (Sec. 5 of the paper).

Only this module wires planner, reference, controller and plant together (``docs/architecture.md``), and it does
so through their contracts: a plant from :mod:`uavcosim.plants` (its registry, or any object meeting
:class:`~uavcosim.plants.base.Plant`), a planner model from :mod:`uavcosim.planner.protocol` (its registry, or any
:class:`~uavcosim.planner.protocol.ReplanningPlanner`), a reference builder, a controller, the sensor noise,
outputs and end conditions. Nothing here branches on which plant or planner model it flies. Each control tick
(``controller.rate_hz``), :meth:`ClosedLoop.run` does:

1. record the true state; end on capture (``target.capture_radius_m``) or a user ``terminate`` condition;
2. sense: the plant's true state plus band-limited noise on roll, yaw and position (Sec. 5.1);
3. predict conflicts with every intruder from its current state (Eq. 7-10, checked at 10 Hz) and observe the
   intruders' turn rates; replan every ``planner.replan_period_s`` and at once when a new conflict appears (a
   conflict only triggers the replan: every known intruder is planned around);
4. build the reference of a new plan (Sec. 3.4), starting from the vehicle's current state, and let the planner
   review it (the paper model's plan-check-repair);
5. control: for a surface plant the PBC (Eq. 42) turns the reference into aileron and rudder, saturated to
   Eq. 6, and the longitudinal holds give elevator and throttle; an attitude plant takes the roll and yaw
   references and closes its own loop;
6. send the commands to the outputs (the MAVLink stream) and advance the plant one control period.

The run ends on capture, on ``terminate``, at ``duration_s`` (timeout), or on a run failure
(:class:`~uavcosim.errors.RunFailure`: the plant diverged, or the controller or the reference failed); the
outputs are complete in every case.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from uavcosim import stop
from uavcosim.angles import wrap_pi
from uavcosim.compiled_ticks import CompiledTicks
from uavcosim.control.holds import HoldGains, LongitudinalHolds
from uavcosim.control.laws import surface_chain
from uavcosim.control.noise import SensorNoise
from uavcosim.control.pbc import Measurement, PBCController
from uavcosim.errors import PlantDiverged, RunFailure, SetupError
from uavcosim.io.results import Outcome, SimResult
from uavcosim.mavlink.shim import MAX_ELEVATOR_RAD, Setpoint
from uavcosim.metrics import ROLL_REVERSAL_DEADBAND_DEG, roll_reversals, summarise
from uavcosim.planner.flatness import ReferenceStart, RefSample, build_reference
from uavcosim.planner.grid_replanner import plan_origin
from uavcosim.planner.intruders import MIN_TURN_RATE_RPS, IntruderTracker
from uavcosim.planner.predict import predict_conflicts
from uavcosim.planner.protocol import Plan, ReplanningPlanner, Sensed, WorldView, make_planner
from uavcosim.planner.references import reference_builder
from uavcosim.plants.base import AttitudeCommand, Command, CommandLevel, InitialCondition, Limits, Plant, VehicleState
from uavcosim.plants.geo import LocalTangentPlane
from uavcosim.plants.registry import limits_of
from uavcosim.plants.registry import make_plant as _make_registered_plant
from uavcosim.scenario import Scenario
from uavcosim.world import World, intruder_state, rect_clearance

__all__ = ["ClosedLoop", "simulate", "make_plant", "limits_of", "plan_origin", "roll_reversals",
           "default_reference_builder", "SurfaceController", "AttitudeController", "MavlinkOutput", "Terminate",
           "ROLL_REVERSAL_DEADBAND_DEG", "REFERENCE_HORIZON_S", "CONFLICT_CHECK_HZ", "TRACKER_MIN_SPAN_S"]

REFERENCE_HORIZON_S = 10.0
"""Length (s) of each reference built while replanning."""
CONFLICT_CHECK_HZ = 10.0
"""Rate (Hz) of the closest-approach check that triggers an immediate replan on a new conflict (and of the
intruder tracker's samples, whose newly detected turn also triggers one)."""
TRACKER_MIN_SPAN_S = 0.5
"""The loop's intruder tracker (:class:`~uavcosim.planner.intruders.IntruderTracker`) estimates a turn rate from
samples spanning at least this long (s) after a window restart: the loop's intruder tracks are exact (no sensor
noise), so the tracker's default of 1 s, sized for 0.1 deg of course noise, only delays the estimate (by 1.4-2.2 s
in the standard campaign's turning encounters, past the last moment a turn could keep the safety distance in
five of them). ``docs/intruder-prediction.md``."""


def make_plant(kind: str, sc: Scenario, flightgear: str | None = None) -> Plant:
    """Build (not yet reset) the registered plant ``kind`` for ``sc`` (:func:`uavcosim.plants.make_plant`).

    Args:
        kind: a registered plant kind (``uavcosim.plants.plant_kinds()``).
        sc: the scenario.
        flightgear: ``HOST:PORT`` of a FlightGear view, for a plant that offers one.

    Returns:
        The plant, not yet reset; use it as a context manager.

    Raises:
        SetupError: an unknown kind, or an option the kind does not take.
    """
    return _make_registered_plant(kind, sc, flightgear=flightgear)


def default_reference_builder(sc: Scenario, replan: bool = True) -> Callable[..., Any]:
    """The reference builder of :class:`ClosedLoop` for ``sc``: the builder registered as ``controller.reference``
    (:mod:`uavcosim.planner.references`) at the scenario's speed and reference roll limit.

    Args:
        sc: the scenario.
        replan: a replanning loop uses each reference for one replan period, so it is built long enough to outlast
            a few failed replans (``max(10 s, 10 replan periods)``), not the whole path; a single plan
            (``replan=False``) is built along the whole path.

    Returns:
        ``build(waypoints_m, t_s, start, *, curvature_feedforward=False, max_roll_rad=None, roll_settling_s=None)
        -> Reference`` (``max_roll_rad``: the reference's roll bound for this path, None: the scenario's reference
        limit; ``roll_settling_s``: its roll shaping's settling time, None: the builder's default).
    """
    speed, roll_max = sc.uav.speed_mps, math.radians(sc.controller.reference_max_roll_deg)
    horizon_s = max(REFERENCE_HORIZON_S, 10.0 * sc.planner.replan_period_s) if replan else None
    builder = reference_builder(sc.controller.reference.value)

    def build(waypoints_m: np.ndarray, t_s: float, start: ReferenceStart, *, curvature_feedforward: bool = False,
              max_roll_rad: float | None = None, roll_settling_s: float | None = None):
        extra = {} if roll_settling_s is None else {"roll_settling_time_s": roll_settling_s}
        return builder(waypoints_m, t_s, start, speed, roll_max if max_roll_rad is None else max_roll_rad,
                       horizon_s=horizon_s, curvature_feedforward=curvature_feedforward, **extra)

    return build


class Measured(NamedTuple):
    """One tick's measurement: true state plus sensor noise (m, rad)."""

    x_m: float
    y_m: float
    yaw_rad: float
    roll_rad: float


class Controller(Protocol):
    """Turns the reference into the plant's command each tick (a surface or an attitude controller)."""

    def start(self, plant: Plant, state: VehicleState) -> None:
        """Prepare for ``plant`` after its reset to ``state``."""
        ...

    def command(self, meas: Measured, state: VehicleState, ref: RefSample, plant: Plant
                ) -> tuple[Command | AttitudeCommand, tuple[float, float, float, float]]:
        """(the command, (aileron_rad, rudder_rad, elevator_rad, throttle) to record; NaN where unknown)."""
        ...


class SurfaceController:
    """The PBC of Eq. 42 (aileron, rudder) with the longitudinal holds (elevator, throttle), for surface plants.

    Args:
        sc: the scenario (``controller`` gains and limits, the hold speed and altitude).
    """

    def __init__(self, sc: Scenario):
        self.scenario = sc
        self.pbc = PBCController(sc.controller, limits_of(sc))
        self.holds: LongitudinalHolds | None = None

    def start(self, plant: Plant, state: VehicleState) -> None:
        """Build the holds around the plant's trim (and its airframe's gains when known)."""
        sc = self.scenario
        gains = HoldGains.for_airframe(plant.airframe, sc.uav.speed_mps) if plant.airframe is not None else None
        self.holds = LongitudinalHolds(sc.uav.altitude_m, sc.uav.speed_mps, plant.trim_command,
                                       1.0 / sc.controller.rate_hz, gains=gains)

    def command(self, meas: Measured, state: VehicleState, ref: RefSample, plant: Plant):
        """The PBC's deflections for the measured attitude and the plant's model terms (Eq. 5), and the holds', in
        one compiled call (:func:`~uavcosim.control.laws.surface_chain`: the same arithmetic as
        :meth:`PBCController.command` and :meth:`LongitudinalHolds.command`).

        Raises:
            ControllerError: as :meth:`PBCController.command`.
        """
        terms = plant.model_terms(state)
        i00, i01, i10, i11, d0, d1, m00, m01, m10, m11 = terms.scalars
        holds = self.holds
        if holds.theta_trim_rad is None:
            holds.theta_trim_rad = state.pitch_rad
        status, da, dr, de, th = surface_chain(
            meas.roll_rad, state.roll_rate_rps, meas.yaw_rad, state.yaw_rate_rps, ref.roll_rad, ref.roll_rate_rps,
            ref.roll_acc_rps2, ref.yaw_rad, ref.yaw_rate_rps, ref.yaw_acc_rps2, i00, i01, i10, i11, d0, d1, m00, m01,
            m10, m11, self.pbc.gain_array(terms), state.altitude_m, state.roll_rad, state.climb_rate_mps,
            state.pitch_rad, state.pitch_rate_rps, state.speed_mps, holds.theta_trim_rad, holds.constants(),
            holds.integrators)
        if status:
            raise PBCController.failure(status, Measurement(meas.roll_rad, state.roll_rate_rps, meas.yaw_rad,
                                                            state.yaw_rate_rps), ref, terms)
        return Command(da, dr, de, th), (da, dr, de, th)


    def compiled_law(self) -> tuple[np.ndarray, float, float, np.ndarray, np.ndarray, float] | None:
        """What the loop's compiled ticks (:mod:`uavcosim.compiled_ticks`) run :func:`surface_chain` with.

        Returns:
            (the PBC gains, the I_x and I_z they were computed for, the holds' constants, their integrators (updated
            in place), the trimmed pitch); None before the first :meth:`command`, for an inertia with cross terms,
            or for a subclass that overrides :meth:`command`.
        """
        if type(self).command is not SurfaceController.command:
            return None   # a subclass's own law
        g = self.pbc.cached_gains()
        holds = self.holds
        if g is None or holds is None or holds.theta_trim_rad is None:
            return None
        key, gains = g
        if key[1] != 0.0 or key[2] != 0.0:
            return None
        return gains, key[0], key[3], holds.constants(), holds.integrators, holds.theta_trim_rad


class AttitudeController:
    """For attitude plants (an autopilot closes its own loop): the reference's roll and yaw, passed on.

    Args:
        sc: the scenario (the hold altitude and speed).
    """

    _NAN4 = (math.nan, math.nan, math.nan, math.nan)

    def __init__(self, sc: Scenario):
        self.scenario = sc

    def start(self, plant: Plant, state: VehicleState) -> None:
        """Nothing to prepare."""

    def command(self, meas: Measured, state: VehicleState, ref: RefSample, plant: Plant):
        """The :class:`~uavcosim.plants.base.AttitudeCommand` of ``ref``; no deflections to record."""
        sc = self.scenario
        return (AttitudeCommand(ref.roll_rad, wrap_pi(ref.yaw_rad), ref.roll_rate_rps, ref.yaw_rate_rps,
                                sc.uav.altitude_m, sc.uav.speed_mps), self._NAN4)


_CONTROLLERS: dict[CommandLevel, type] = {CommandLevel.SURFACE: SurfaceController,
                                          CommandLevel.ATTITUDE: AttitudeController}


class Output(Protocol):
    """Receives every tick's reference and command (the MAVLink stream to SITL or hardware)."""

    def emit(self, t_s: float, ref: RefSample, cmd: Command | AttitudeCommand) -> None: ...


class MavlinkOutput:
    """Streams each tick's commands through a :class:`~uavcosim.mavlink.MavlinkShim` (``send(Setpoint)``).

    Args:
        shim: the link.
        limits: the deflection limits the commands are normalised by (rad).
    """

    def __init__(self, shim: Any, limits: Limits):
        self.shim, self.limits = shim, limits

    def emit(self, t_s: float, ref: RefSample, cmd: Command | AttitudeCommand) -> None:
        """Send one :class:`~uavcosim.mavlink.shim.Setpoint`."""
        lim = self.limits
        da, dr, de, th = ((cmd.aileron_rad, cmd.rudder_rad, cmd.elevator_rad, cmd.throttle)
                          if isinstance(cmd, Command) else (0.0, 0.0, 0.0, 0.0))
        self.shim.send(Setpoint(t_s, da, dr, de, th, lim.max_aileron_rad, lim.max_rudder_rad, MAX_ELEVATOR_RAD,
                                ref.roll_rad, ref.yaw_rad))

    def summary_fields(self) -> dict[str, int]:
        """The summary's MAVLink counters: frames sent, dropped (could not go out), received, rejected (unsigned,
        wrongly signed, corrupt), and the seconds the autopilot's heartbeat was lost.

        Returns:
            ``mavlink_sent``, ``mavlink_dropped``, ``mavlink_received``, ``mavlink_rejected``, ``mavlink_link_lost_s``.
        """
        return self.counters(self.shim)

    @staticmethod
    def counters(sh: Any) -> dict[str, Any]:
        """The MAVLink counters of a link (:meth:`summary_fields`; the MAVLink plant reports the same).

        Args:
            sh: a :class:`~uavcosim.mavlink.MavlinkShim`.

        Returns:
            ``mavlink_sent``, ``mavlink_dropped``, ``mavlink_received``, ``mavlink_rejected``, ``mavlink_link_lost_s``.
        """
        return {"mavlink_sent": int(getattr(sh, "sent", 0)), "mavlink_dropped": int(getattr(sh, "dropped", 0)),
                "mavlink_received": int(getattr(sh, "received", 0)),
                "mavlink_rejected": int(getattr(sh, "rejected", 0)),
                "mavlink_link_lost_s": float(getattr(sh, "link_lost_s", 0.0))}


Terminate = Callable[[float, VehicleState], "bool | str"]
"""A user end condition: ``terminate(t_s, state)`` returns False to go on, or True (or a reason) to end the run
(outcome ``terminated``)."""


class _Progress:
    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled, self.last = total, enabled, -1

    def update(self, k: int) -> None:
        if not self.enabled:
            return
        pct = int(100 * k / max(1, self.total))
        if pct != self.last:
            self.last = pct
            bar = "#" * (pct // 4)
            print(f"\r[{bar:<25}] {pct:3d}%", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled:
            print(file=sys.stderr)


@dataclass
class _Log:
    """What the loop records: per tick the true state, per commanded tick the reference, the commands and the
    flags (an intruder in conflict, on a fallback); the plans flown; replan and wall times."""

    state_rows: list
    cmd_rows: list
    flag_rows: list
    plans: list
    replan_ms: list
    wall: dict


class GroundTruth:
    """The moving parts' true states (intruders, target), computed in chunks of :data:`CHUNK_TICKS` ticks as the
    flight reaches them: memory follows the flight, not ``duration_s`` (a 1e6 s duration for an 18 s flight
    allocates one chunk). Each chunk is vectorised (:func:`~uavcosim.world.intruder_state`), elementwise identical to
    computing every tick at once.

    Args:
        sc: the scenario.
        dt_s: the control period (s).
        n_ticks: the last tick index (``duration_s`` / ``dt_s``).
    """

    CHUNK_TICKS = 3000

    def __init__(self, sc: Scenario, dt_s: float, n_ticks: int):
        self.sc, self.dt, self.n_ticks = sc, dt_s, n_ticks
        self.world = World(sc)
        self.n_intr = len(sc.intruders)
        self.target_vel = self.world.target_velocity()
        self.first_bad_tick, self.bad_reason = sys.maxsize, ""
        self._done: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self._k0 = self._k1 = 0
        self._next()

    def _next(self) -> None:
        k0 = self._k1
        k1 = min(k0 + self.CHUNK_TICKS, self.n_ticks + 1)
        t = np.arange(k0, k1) * self.dt
        if self.n_intr:
            tracks = [intruder_state(it, t) for it in self.sc.intruders]
            pos = np.stack([tr[0] for tr in tracks], axis=1)   # (ticks, K, 2)
            vel = np.stack([tr[1] for tr in tracks], axis=1)
        else:
            pos = vel = np.zeros((len(t), 0, 2))
        target = self.world.target_at(t)
        bad = ~(np.isfinite(pos).all(axis=(1, 2)) & np.isfinite(vel).all(axis=(1, 2)) & np.isfinite(target).all(1))
        if bad.any() and self.first_bad_tick == sys.maxsize:
            i = int(np.argmax(bad))
            self.first_bad_tick = k0 + i
            self.bad_reason = f"an intruder's or the target's state is not finite at t = {t[i]:g} s"
        self._done.append((t, pos, vel, target))
        self._k0, self._k1 = k0, k1
        self._pos, self._vel = pos, vel
        self._tx, self._ty = target[:, 0].tolist(), target[:, 1].tolist()
        self._target = target

    def reach(self, k: int) -> None:
        """Make tick ``k`` available (ticks are reached in order).

        Args:
            k: the tick index.
        """
        if k >= self._k1:
            self._next()

    @property
    def chunk_start(self) -> int:
        """The first tick of the current chunk."""
        return self._k0

    @property
    def chunk_end(self) -> int:
        """One past the last tick of the current chunk (:meth:`reach` moves on there)."""
        return self._k1

    @property
    def chunk_target(self) -> np.ndarray:
        """(ticks, 2) the target's positions (m) over the current chunk, from :attr:`chunk_start`."""
        return self._target

    def intruders(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(positions (K, 2) m, velocities (K, 2) m/s) of the intruders at tick ``k``.

        Args:
            k: a tick of the current chunk.

        Returns:
            The positions and velocities.
        """
        return self._pos[k - self._k0], self._vel[k - self._k0]

    def target(self, k: int) -> np.ndarray:
        """(2,) the target's position (m) at tick ``k``.

        Args:
            k: a tick of the current chunk.

        Returns:
            The position.
        """
        return self._target[k - self._k0]

    def target_xy(self, k: int) -> tuple[float, float]:
        """The target's position (m) at tick ``k`` as two floats (the per-tick capture test).

        Args:
            k: a tick of the current chunk.

        Returns:
            (x_m, y_m).
        """
        i = k - self._k0
        return self._tx[i], self._ty[i]

    def first(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The times (s), intruder positions (n, K, 2) m and target positions (n, 2) m of the first ``n`` ticks.

        Args:
            n: how many ticks.

        Returns:
            (t_s, intruder positions, target positions).
        """
        t = np.concatenate([c[0] for c in self._done])[:n]
        pos = np.concatenate([c[1] for c in self._done])[:n]
        target = np.concatenate([c[3] for c in self._done])[:n]
        return t, pos, target


def derived_channels(sc: Scenario, ch: dict[str, np.ndarray], pitch_rad: np.ndarray) -> dict[str, np.ndarray]:
    """The channels computed from the logged ones: geodetic position, pitch, the separation to each intruder and the
    clearance to the forbidden regions (``timeseries.csv``; the summary reads them).

    Args:
        sc: the scenario (its geodetic origin, forbidden regions).
        ch: the run's channels so far (``x_m``, ``y_m``, ``intruder{j}_x_m`` ...).
        pitch_rad: (n,) pitch (rad).

    Returns:
        ``lat_deg``, ``lon_deg`` (on the scenario's local tangent plane), ``pitch_deg``,
        ``intruder{j}_separation_m`` per intruder, and ``forbidden_clearance_m`` (signed, negative inside) when there
        are forbidden regions.
    """
    ltp = LocalTangentPlane(sc.plant.origin_lat_deg, sc.plant.origin_lon_deg)
    lat_rad, lon_rad = ltp.to_geodetic(ch["x_m"], ch["y_m"])
    lon_deg = (np.degrees(lon_rad) + 180.0) % 360.0 - 180.0
    out = {"lat_deg": np.degrees(lat_rad), "lon_deg": lon_deg,
           "pitch_deg": np.degrees(pitch_rad)}
    for j in range(len(sc.intruders)):
        out[f"intruder{j}_separation_m"] = np.hypot(ch[f"intruder{j}_x_m"] - ch["x_m"],
                                                    ch[f"intruder{j}_y_m"] - ch["y_m"])
    if sc.forbidden:
        out["forbidden_clearance_m"] = rect_clearance(sc.forbidden, np.column_stack([ch["x_m"], ch["y_m"]]))
    return out


class ClosedLoop:
    """One closed-loop run of a scenario, as parts (after BlueSky's ``Traffic.update`` and rotorpy's
    ``Environment``): every part comes in as an argument, with the scenario's defaults.

    Args:
        sc: the scenario.
        plant: a registered plant kind (``uavcosim.plants.plant_kinds()``), a plant, or a factory
            ``f(scenario) -> Plant``. The loop resets it, flies it, and closes it if it built it.
        planner: a registered planner model name, a :class:`~uavcosim.planner.protocol.ReplanningPlanner`, or None
            for ``sc.planner.model``.
        reference_builder: ``build(waypoints_m, t_s, start, *, curvature_feedforward)``; None for
            :func:`default_reference_builder`.
        controller: a :class:`Controller`; None for the one the plant's ``command_level`` needs
            (:class:`SurfaceController` or :class:`AttitudeController`).
        noise: the :class:`~uavcosim.control.noise.SensorNoise`; None for the scenario's, seeded by ``sc.seed``.
        outputs: objects with ``emit(t_s, ref, cmd)``, called every tick (a :class:`MavlinkOutput`).
        terminate: a :data:`Terminate` end condition, checked every tick after capture.
        plant_options: options for the registered plant's factory (``{"flightgear": "HOST:PORT"}``).
        replan: False plans once at t = 0 from the scenario's nominal start (not the plant's reported state) and
            tracks that one reference to the end (the plant comparison: both plants fly the same reference).
        realtime: pace the loop to the wall clock (a live FlightGear view, SITL): simulated time never runs ahead.
        speed: with ``realtime``, simulated seconds per wall-clock second (``--speed``; 1: real time).
        progress: show a progress bar on stderr (None: when stderr is a terminal).
        compiled_ticks: fly the ticks between events in one compiled call where every part has a compiled form
            (:mod:`uavcosim.compiled_ticks`; the records are identical to the bit); False: every tick in Python.

    Raises:
        SetupError: an unknown plant kind or planner model, or a plant option the kind does not take.
    """

    def __init__(self, sc: Scenario, plant: str | Plant | Callable[[Scenario], Plant] = "jsbsim", *,
                 planner: str | ReplanningPlanner | None = None, reference_builder: Callable[..., Any] | None = None,
                 controller: Controller | None = None, noise: SensorNoise | None = None,
                 outputs: Sequence[Output] = (), terminate: Terminate | None = None,
                 plant_options: dict[str, Any] | None = None, replan: bool = True, realtime: bool = False,
                 progress: bool | None = None, speed: float = 1.0, compiled_ticks: bool = True):
        self.sc = sc
        self._compiled_ticks = bool(compiled_ticks)
        self.dt = 1.0 / sc.controller.rate_hz
        self.n_ticks = int(round(sc.duration_s * sc.controller.rate_hz))
        if not (math.isfinite(speed) and speed > 0.0):
            raise SetupError(f"speed must be a positive number (simulated seconds per wall-clock second), got {speed}")
        self.replan, self.realtime, self.speed = replan, realtime, float(speed)
        self._pace0: float | None = None   # the wall clock's origin of the pacing schedule
        self._plant_arg, self._plant_options = plant, dict(plant_options or {})
        if isinstance(plant, str):
            from uavcosim.plants.registry import plant_spec

            plant_spec(plant)   # an unknown kind fails here, before anything is built
        self.planner = make_planner(sc.planner.model.value, sc) if planner is None else (
            make_planner(planner, sc) if isinstance(planner, str) else planner)
        self.build = reference_builder or default_reference_builder(sc, replan)
        # load (or compile) the reference's kernels outside the timing
        build_reference(np.array([[0.0, 0.0], [100.0, 0.0]]), 0.0, ReferenceStart(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                        sc.uav.speed_mps, math.radians(sc.controller.reference_max_roll_deg), horizon_s=1.0)
        self._controller_arg = controller
        self.noise = noise if noise is not None else SensorNoise(sc.noise, np.random.default_rng(sc.seed))
        self.outputs = tuple(outputs)
        self.terminate = terminate
        self._progress = progress
        self._ran = False
        self._world_truth()

    # -- set-up --------------------------------------------------------------------------------------------
    def _world_truth(self) -> None:
        self.truth = GroundTruth(self.sc, self.dt, self.n_ticks)
        self.n_intr = self.truth.n_intr
        self.target_vel = self.truth.target_vel

    def _open_plant(self) -> Plant:
        p = self._plant_arg
        if isinstance(p, str):
            return _make_registered_plant(p, self.sc, **self._plant_options)
        if isinstance(p, Plant):
            return p
        return p(self.sc)

    def _start(self, plant: Plant) -> VehicleState:
        sc = self.sc
        self.plant = plant
        state = plant.reset(InitialCondition.of_scenario(sc))
        self.controller = (self._controller_arg if self._controller_arg is not None
                           else _CONTROLLERS[CommandLevel(plant.command_level)](sc))
        self.controller.start(plant, state)
        self.reference = None
        self.on_fallback = False   # the reference flown is a fallback (no free path was found)
        self.on_search = False     # the reference flown is the kinematic model's last-resort path search
        self.failures = 0
        self.tracker = (IntruderTracker(self.n_intr, min_span_s=TRACKER_MIN_SPAN_S)
                        if sc.planner.turning_intruders and self.n_intr else None)
        self.in_conflict = np.zeros(self.n_intr, dtype=bool)
        self.any_conflict = False   # in_conflict.any(), kept with it (the controller logs it every tick)
        self.turning = np.zeros(self.n_intr, dtype=bool)   # the intruders whose turn the tracker has detected
        # a planner that predicts turning intruders (``predicts_turns``) replans when a turn is first detected
        self.replan_on_turn = bool(getattr(self.planner, "predicts_turns", False))
        self.check_every = max(1, int(round(sc.controller.rate_hz / CONFLICT_CHECK_HZ)))
        # with avoid_intruders = false no intruder is ever known (known_intruders): nothing to observe or check
        self.checks_conflicts = bool(self.n_intr and sc.planner.avoid_intruders)
        self.replan_every = int(round(sc.planner.replan_period_s * sc.controller.rate_hz))
        self.outcome, self.t_reached = Outcome.TIMEOUT, None
        self.reason = f"target not reached within {sc.duration_s:g} s"
        self.log = _Log([], [], [], [], [], {"setup": 0.0, "planner": 0.0, "reference": 0.0, "controller": 0.0,
                                             "plant": 0.0, "compiled_ticks": 0.0})
        self.compiled = CompiledTicks.of(self) if self._compiled_ticks else None
        return state

    # -- the loop ------------------------------------------------------------------------------------------
    def run(self) -> SimResult:
        """Fly the scenario to its end.

        Returns:
            The :class:`~uavcosim.io.results.SimResult`, complete on every path: capture, timeout, termination,
            divergence or failure.

        Raises:
            SetupError: the plant cannot be built (an option it does not take); PlantSetupError: it cannot be
                trimmed for the scenario. (Failures while flying end the run instead.)
        """
        if self._ran:
            raise SetupError("a ClosedLoop flies once (its planner, noise and ground truth have moved on): build a new "
                             "one to fly again")
        self._ran = True
        bar = _Progress(self.n_ticks, sys.stderr.isatty() if self._progress is None else self._progress)
        t_wall0 = time.perf_counter()
        plant = self._open_plant()
        owned = plant is not self._plant_arg   # a plant passed in is the caller's to close
        with plant if owned else contextlib.nullcontext(plant):
            state = self._start(plant)
            self.t_loop0 = time.perf_counter()
            self.log.wall["setup"] = self.t_loop0 - t_wall0  # building the plant, initial conditions, trim
            k = 0
            while True:   # ticks 0 .. n_ticks: ended() is true at the last
                t = k * self.dt
                self.truth.reach(k)
                self.record_state(state)
                if self.ended(k, t, state):
                    break
                try:
                    meas = self.sense(t, state)
                    meas = self.replan_if_due(k, t, meas, state)
                    cmd = self.control(t, meas, state)
                    state = self.advance(cmd)
                except RunFailure as e:
                    self.outcome = Outcome.DIVERGED if e.outcome == Outcome.DIVERGED.value else Outcome.FAILED
                    self.reason = e.reason
                    break
                bar.update(k)
                self.pace(t)
                stop.check()   # a signal whose KeyboardInterrupt was swallowed (uavcosim.stop) ends the run here
                k += 1
                if self.compiled is not None:   # the ticks up to the next event, in one compiled call
                    k, state = self.compiled.fly(self, k, state)
                    bar.update(k - 1)
            self.k_last = k
            self.aircraft, self.plant_name = plant.aircraft, plant.name
            self.run_info = {"plant": plant.name, "aircraft": plant.aircraft,
                             "command_level": str(CommandLevel(plant.command_level)),
                             "aircraft_file": getattr(plant, "aircraft_file", None)}
        bar.close()
        return self.result(time.perf_counter() - t_wall0)

    def record_state(self, state: VehicleState) -> None:
        """Log the true state of this tick.

        Args:
            state: the plant's state.
        """
        self.log.state_rows.append((state.x_m, state.y_m, state.altitude_m, state.speed_mps, state.roll_rad,
                                    state.yaw_rad, state.pitch_rad))

    def ended(self, k: int, t: float, state: VehicleState) -> bool:
        """The end conditions: capture, the user's ``terminate``, the last tick (timeout).

        Args:
            k: the tick index; ``t`` its time (s).
            t: time (s).
            state: the plant's state.

        Returns:
            True when the run ends at this tick (``outcome`` and ``reason`` are set).
        """
        truth = self.truth
        if k >= truth.first_bad_tick:   # a state that is not finite never counts as a capture
            self.outcome, self.reason = Outcome.DIVERGED, truth.bad_reason
            return True
        tx, ty = truth.target_xy(k)
        if math.hypot(state.x_m - tx, state.y_m - ty) <= self.sc.target.capture_radius_m:
            self.outcome, self.reason, self.t_reached = Outcome.REACHED, "", t
            return True
        if self.terminate is not None:
            why = self.terminate(t, state)
            if why:
                self.outcome = Outcome.TERMINATED
                self.reason = why if isinstance(why, str) else f"terminated by the caller at t = {t:g} s"
                return True
        return k == self.n_ticks

    def sense(self, t: float, state: VehicleState) -> Measured:
        """The measurement: the true state plus band-limited noise on roll, yaw and position (Sec. 5.1).

        Args:
            t: time (s).
            state: the plant's state.

        Returns:
            The :class:`Measured` position (m), yaw and roll (rad).
        """
        d_roll, d_yaw, d_x, d_y = self.noise.sample(t)
        return Measured(state.x_m + d_x, state.y_m + d_y, wrap_pi(state.yaw_rad + d_yaw), state.roll_rad + d_roll)

    def replan_if_due(self, k: int, t: float, meas: Measured, state: VehicleState) -> Measured:
        """Check conflicts (Eq. 7-10) at 10 Hz; replan when due, on a new conflict or (for a planner that
        ``predicts_turns``) on an intruder's newly detected turn, and build the reference.

        Args:
            k: the tick index.
            t: time (s).
            meas: this tick's measurement.
            state: the plant's state (its rates and velocity).

        Returns:
            The measurement the controller uses this tick (the scenario's nominal start when a single plan is made
            at t = 0: the same for every plant).
        """
        sc = self.sc
        t0 = time.perf_counter()
        news = False   # a new conflict, or a turn newly detected
        if self.checks_conflicts and k % self.check_every == 0:
            intr_pos, intr_vel = self.truth.intruders(k)
            known = self.known_intruders(meas, intr_pos)
            if self.tracker is not None:
                self.tracker.observe(t, intr_pos, intr_vel, seen=known)
                if self.replan_on_turn:
                    # an intruder seen to start turning is new information for a planner that predicts turns, as a
                    # new conflict is: replan at once
                    turning = (np.abs(self.tracker.turn_rates_rps()) > MIN_TURN_RATE_RPS) & known
                    news = bool((turning & ~self.turning).any())
                    self.turning = turning
            pred = predict_conflicts(np.array([meas.x_m, meas.y_m]), state.velocity_mps, intr_pos[known],
                                     intr_vel[known], sc.planner.safety_distance_m, sc.planner.lookahead_s)
            conflict = np.zeros(self.n_intr, dtype=bool)
            conflict[known] = pred.conflict
            news = news or bool((conflict & ~self.in_conflict).any())
            self.in_conflict = conflict
            self.any_conflict = bool(conflict.any())
        if not (self.reference is None or (self.replan and (k % self.replan_every == 0 or news))):
            return meas
        if not self.replan:
            (x, y), yaw = sc.uav.position_m, sc.uav.heading_rad
            meas = Measured(x, y, yaw, 0.0)
        sensed = Sensed(t, np.array([meas.x_m, meas.y_m]), meas.yaw_rad, meas.roll_rad, state.yaw_rate_rps,
                        state.roll_rate_rps, state.velocity_mps)
        intr_pos, intr_vel = self.truth.intruders(k)
        known = self.known_intruders(meas, intr_pos)
        world = WorldView(t, intr_pos[known], intr_vel[known],
                          self.tracker.turn_rates_rps()[known] if self.tracker is not None else None,
                          self.truth.target(k), self.target_vel)
        plan = self.planner.plan(sensed, world)
        t1 = time.perf_counter()
        self.log.replan_ms.append((t1 - t0) * 1e3)
        self.log.wall["planner"] += t1 - t0
        if not (plan.hold and self.reference is not None):   # no new path: keep the reference being flown
            plan, self.reference = self.make_reference(plan, sensed, world)
        self.failures += bool(plan.failed)
        self.on_fallback = plan.fallback
        self.on_search = plan.searched
        self.log.wall["reference"] += time.perf_counter() - t1
        return meas

    def known_intruders(self, meas: Measured, intr_pos: np.ndarray) -> np.ndarray:
        """The intruders the planner knows of: those within ``planner.detection_range_m`` of the measured position
        (all of them when the range is unlimited; none with ``planner.avoid_intruders = false``). The true tracks
        are logged whatever the range.

        Args:
            meas: this tick's measurement.
            intr_pos: (K, 2) the intruders' positions (m).

        Returns:
            (K,) bool.
        """
        if not self.sc.planner.avoid_intruders:
            return np.zeros(len(intr_pos), dtype=bool)
        rng = self.sc.planner.detection_range_m
        if rng is None:
            return np.ones(len(intr_pos), dtype=bool)
        return np.hypot(intr_pos[:, 0] - meas.x_m, intr_pos[:, 1] - meas.y_m) <= rng

    def make_reference(self, plan: Plan, sensed: Sensed, world: WorldView):
        """The reference of ``plan`` from the vehicle's current state (Sec. 3.4), as the planner reviews it; the
        plan flown is recorded.

        Args:
            plan: the new plan.
            sensed: the measured state it starts from.
            world: the world it was planned in.

        Returns:
            (plan, reference) to fly: the plan as the planner's review left it.
        """
        xy = sensed.xy_m
        start = ReferenceStart(float(xy[0]), float(xy[1]), sensed.yaw_rad, sensed.yaw_rate_rps, sensed.roll_rad,
                               sensed.roll_rate_rps)
        bounds = {k: v for k, v in (("max_roll_rad", plan.max_roll_rad), ("roll_settling_s", plan.roll_settling_s))
                  if v is not None}   # a builder of the plain protocol needs neither
        reference = self.build(plan.waypoints_m, sensed.t_s, start, curvature_feedforward=plan.curvature_feedforward,
                               **bounds)
        if self.replan:
            plan, reference = self.planner.review(plan, reference, start, world, self.build)
        self.log.plans.append(plan.record())
        return plan, reference

    def control(self, t: float, meas: Measured, state: VehicleState) -> Command | AttitudeCommand:
        """The command of this tick (and its record), sent to the outputs.

        Args:
            t: time (s).
            meas: this tick's measurement.
            state: the plant's state.

        Returns:
            The plant's command.
        """
        t2 = time.perf_counter()
        ref = self.reference.sample(t)
        cmd, (da, dr, de, th) = self.controller.command(meas, state, ref, self.plant)
        self.log.cmd_rows.append((ref.roll_rad, ref.yaw_rad, ref.x_m, ref.y_m, da, dr, de, th))
        self.log.flag_rows.append((self.any_conflict, self.on_fallback, self.on_search))
        for out in self.outputs:
            out.emit(t, ref, cmd)
        self._t_commanded = time.perf_counter()   # the plant's wall time runs from here (advance)
        self.log.wall["controller"] += self._t_commanded - t2
        return cmd

    def advance(self, cmd: Command | AttitudeCommand) -> VehicleState:
        """Step the plant one control period.

        Args:
            cmd: the command to hold.

        Returns:
            The plant's new state.

        Raises:
            PlantDiverged: the plant left its envelope.
        """
        try:
            s = self.plant.step(cmd, self.dt)
            if not math.isfinite(s.x_m + s.y_m + s.altitude_m + s.speed_mps + s.roll_rad + s.yaw_rad):
                raise PlantDiverged(f"the vehicle's state is not finite at t = {s.t_s:g} s")
            return s
        finally:
            self.log.wall["plant"] += time.perf_counter() - self._t_commanded

    def pace(self, t: float) -> None:
        """With ``realtime``, sleep until the wall clock catches up with simulated time / ``speed``. A tick that
        comes late (a slow plan, a loaded machine) moves the schedule on rather than being made up by a burst: an
        autopilot receives commands at the paced rate, never faster.

        Args:
            t: the time (s) of the tick just flown.
        """
        if self.realtime:
            if self._pace0 is None:
                self._pace0 = self.t_loop0
            ahead = (t + self.dt) / self.speed - (time.perf_counter() - self._pace0)
            if ahead > 0.0:
                time.sleep(ahead)
            elif ahead < -self.dt:   # behind (a slow tick): go on from now rather than burst to catch up
                self._pace0 -= ahead

    # -- the result ----------------------------------------------------------------------------------------
    def result(self, wall_s: float) -> SimResult:
        """The run's result.

        Args:
            wall_s: the run's wall time (s).

        Returns:
            The :class:`~uavcosim.io.results.SimResult`: channels, summary, plans.
        """
        sc, log = self.sc, self.log
        n = self.k_last + 1
        st = np.array(log.state_rows, dtype=float).reshape(n, 7)
        t_s, intr_pos, target = self.truth.first(n)
        cm = np.array(log.cmd_rows, dtype=float).reshape(-1, 8)
        if len(cm) < n:  # the last row has no command when the run ended on it: the previous one is held
            cm = np.vstack([cm, cm[-1:] if len(cm) else np.full((1, 8), np.nan)])
        deg = np.degrees
        ch = {"t_s": t_s, "x_m": st[:, 0], "y_m": st[:, 1], "altitude_m": st[:, 2],
              "speed_mps": st[:, 3], "roll_deg": deg(st[:, 4]), "roll_ref_deg": deg(cm[:, 0]),
              "yaw_deg": deg(st[:, 5]), "yaw_ref_deg": deg(cm[:, 1]), "aileron_deg": deg(cm[:, 4]),
              "rudder_deg": deg(cm[:, 5]), "elevator_deg": deg(cm[:, 6]), "throttle": cm[:, 7], "x_ref_m": cm[:, 2],
              "y_ref_m": cm[:, 3], "target_x_m": target[:, 0], "target_y_m": target[:, 1]}
        for j in range(self.n_intr):
            ch[f"intruder{j}_x_m"] = intr_pos[:, j, 0]
            ch[f"intruder{j}_y_m"] = intr_pos[:, j, 1]
        ch.update(derived_channels(sc, ch, st[:, 6]))
        flags = np.array(log.flag_rows, dtype=bool).reshape(-1, 3)
        summary = summarise(sc, ch, self.outcome, self.reason, self.t_reached, self.plant_name, self.aircraft,
                            log.replan_ms, log.wall, wall_s, self.failures, self.n_intr, flags)
        extra: dict[str, Any] = {}
        for part in (*self.outputs, getattr(self, "plant", None)):   # a part's own counters (a MAVLink link's)
            extra.update(getattr(part, "summary_fields", dict)())
        if extra:
            summary = dataclasses.replace(summary, **extra)
        return SimResult(summary=summary, channels=ch, scenario=sc, plans=tuple(log.plans), run_info=self.run_info)


def simulate(sc: Scenario, plant: str = "jsbsim", *, flightgear: str | None = None, progress: bool | None = None,
             plant_factory: Callable[[Scenario], Plant] | None = None, replan: bool = True, mavlink: Any | None = None,
             realtime: bool = False, speed: float = 1.0, planner: str | ReplanningPlanner | None = None,
             terminate: Terminate | None = None, plant_options: dict[str, Any] | None = None,
             compiled_ticks: bool = True) -> SimResult:
    """Fly ``sc`` in closed loop on ``plant``: the one-call API over :class:`ClosedLoop`.

    Args:
        sc: the scenario.
        plant: a registered plant kind (``uavcosim.plants.plant_kinds()``).
        flightgear: ``HOST:PORT`` of a FlightGear view (a plant option; JSBSim only).
        progress: show a progress bar on stderr (None: when stderr is a terminal).
        plant_factory: ``f(scenario) -> Plant`` to fly instead of the registered kind.
        replan: False plans once at t = 0 from the scenario's nominal start and tracks that reference to the end.
        mavlink: a :class:`~uavcosim.mavlink.MavlinkShim` that receives every tick's commands.
        realtime: pace the loop to the wall clock.
        speed: with ``realtime``, simulated seconds per wall-clock second.
        planner: a registered planner model name or a planner (None: ``sc.planner.model``).
        terminate: a user end condition ``terminate(t_s, state) -> bool | str``.
        plant_options: options for the registered plant's factory (``{"aircraft_dirs": [...]}``; ``flightgear``
            is one too).
        compiled_ticks: as :class:`ClosedLoop`'s (False: every tick in Python; the records are the same).

    Returns:
        The :class:`~uavcosim.io.results.SimResult` (outputs complete on every path).

    Raises:
        SetupError: an unknown plant kind or planner model, or an option the plant does not take (before flying).
        PlantSetupError: the plant cannot be built or trimmed for the scenario.
    """
    outputs = (MavlinkOutput(mavlink, limits_of(sc)),) if mavlink is not None else ()
    loop = ClosedLoop(sc, plant_factory if plant_factory is not None else str(getattr(plant, "value", plant)),
                      planner=planner, outputs=outputs, terminate=terminate,
                      plant_options={**(plant_options or {}), **({"flightgear": flightgear} if flightgear else {})},
                      replan=replan,
                      realtime=realtime, progress=progress, speed=speed, compiled_ticks=compiled_ticks)
    return loop.run()

