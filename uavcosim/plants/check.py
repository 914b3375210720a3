"""Check a plant against the :class:`~uavcosim.plants.base.Plant` contract (after Gymnasium's ``check_env``).

:func:`check_plant` flies a short, fixed command sequence on the plant and checks every rule the closed loop
relies on. It collects every broken rule and raises **one** :class:`AssertionError` listing them, each as
``[rule-id] what was seen``, headed by the plant's name and aircraft, so that one run shows everything to fix.
The rules (ids in brackets):

- ``[attributes]``: ``name`` and ``aircraft`` are non-empty strings, ``command_level`` is a
  :class:`~uavcosim.plants.base.CommandLevel`, ``reset``/``step``/``close``/``__enter__``/``__exit__`` are
  callable; for a surface plant also ``limits`` (positive, finite :class:`~uavcosim.plants.base.Limits`),
  ``trim_command`` (a :class:`~uavcosim.plants.base.Command`, checked again after reset), ``airframe`` (an
  :class:`~uavcosim.airframe.Airframe` or None) and a callable ``model_terms``.
- ``[step-before-reset]``: ``step`` on a fresh plant raises :class:`~uavcosim.errors.PlantStateError`
  (surface plants: ``model_terms`` too).
- ``[reset-state]``: ``reset(ic)`` returns a :class:`~uavcosim.plants.base.VehicleState` with ``t_s == 0`` at
  ``ic``'s position (``position_tol_m``), heading (``heading_tol_rad``, compared modulo 2 pi), speed
  (``speed_tol_mps``) and altitude (``altitude_tol_m``); also for a heading given 2 pi too large.
- ``[state-values]``: every state is a ``VehicleState`` of finite floats, roll in [-pi, pi], pitch in
  [-pi/2, pi/2].
- ``[yaw-wrapped]``: yaw and course in (-pi, pi] (:attr:`VehicleState.yaw_rad`), also across south: one run
  starts 0.002 rad left of south and yaws right through it.
- ``[speed-plausible]``: 0.5 to 2 times ``ic.speed_mps`` over the (half-second) sequence.
- ``[step-time]``: each ``step(cmd, dt_s)`` advances ``t_s`` by ``dt_s`` (1e-9 s).
- ``[aileron-sign]`` (surface): a positive aileron pulse rolls right (the :class:`Command` sign).
- ``[saturation]`` (surface): the sequence commands aileron and rudder at the limits; the same sequence at 10x
  the limits must give identical states (the plants do not expose the deflection they apply, so saturation is
  checked by what it means: nothing beyond the limit changes the motion).
- ``[model-terms]`` (surface): ``model_terms(state)`` gives a :class:`~uavcosim.plants.base.ModelTerms` of
  shapes (2, 2), (2,), (2, 2), finite, a symmetric positive definite inertia and a non-singular input matrix,
  at every state of the sequence.
- ``[determinism]``: a second reset of the same plant at the same ``ic`` with the same commands gives
  identical states; with a factory, a fresh plant gives identical states too.
- ``[context-manager]``: ``__enter__`` returns the plant, leaving the ``with`` block closes it, and an
  exception raised inside the block propagates.
- ``[after-close]``: ``step``, ``reset`` (and ``model_terms``) after ``close`` raise ``PlantStateError``.
- ``[close-idempotent]``: ``close`` again raises nothing.

Exported from :mod:`uavcosim.plants` as ``check_plant``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from uavcosim.airframe import Airframe
from uavcosim.angles import wrap_pi
from uavcosim.errors import InputError, PlantStateError
from uavcosim.plants.base import (
    AttitudeCommand,
    Command,
    CommandLevel,
    InitialCondition,
    Limits,
    ModelTerms,
    Plant,
    VehicleState,
)

__all__ = ["check_plant", "DEFAULT_IC", "CHECK_RULES"]

DEFAULT_IC = InitialCondition(x_m=60.0, y_m=300.0, heading_rad=0.5, speed_mps=30.0, altitude_m=300.0)
"""The initial condition :func:`check_plant` flies from by default (the project's UAVs at 30 m/s)."""

CHECK_RULES = ("attributes", "step-before-reset", "reset-state", "state-values", "yaw-wrapped", "speed-plausible",
               "step-time", "aileron-sign", "saturation", "model-terms", "determinism", "context-manager",
               "after-close", "close-idempotent")
"""The rule ids :func:`check_plant` reports, in the order they are checked."""

_MIN_STEPS = 10        # the pulses of the surface sequence take 9 ticks
_SOUTH_OFFSET_RAD = 0.002
_STEP_TIME_TOL_S = 1e-9


class _Stop(Exception):
    """Raised inside the ``with`` block to see that the plant's ``__exit__`` lets it through."""


class _Report:
    def __init__(self) -> None:
        self.failures: list[tuple[str, str]] = []

    def fail(self, rule: str, msg: str) -> None:
        if (rule, msg) not in self.failures:
            self.failures.append((rule, msg))

    def has(self, rule: str) -> bool:
        return any(r == rule for r, _ in self.failures)


def _exc(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"


def _label(plant: object) -> str:
    name = getattr(plant, "name", None)
    aircraft = getattr(plant, "aircraft", None)
    return f"{name if isinstance(name, str) and name else type(plant).__name__!r} (aircraft {aircraft!r})"


def _expect_state_error(rep: _Report, rule: str, what: str, call: Callable[[], object]) -> None:
    try:
        call()
    except PlantStateError:
        return
    except Exception as e:  # noqa: BLE001 (any other type is the finding)
        rep.fail(rule, f"{what} raised {_exc(e)}, not PlantStateError")
        return
    rep.fail(rule, f"{what} did not raise PlantStateError")


def _surface_sequence(limits: Limits, trim: Command, n: int, factor: float = 1.0) -> list[Command]:
    """Aileron alone at +limit (3 ticks), rudder alone at -limit (nose right, 3 ticks), both back (3 ticks), then
    hands off; elevator and throttle at trim. ``factor`` scales aileron and rudder (10: beyond the limits)."""
    la, lr = factor * limits.max_aileron_rad, factor * limits.max_rudder_rad
    pulses = [(la, 0.0)] * 3 + [(0.0, -lr)] * 3 + [(-la, lr)] * 3
    pulses += [(0.0, 0.0)] * (n - len(pulses))
    return [Command(a, r, trim.elevator_rad, trim.throttle) for a, r in pulses[:n]]


def _attitude_sequence(ic: InitialCondition, n: int) -> list[AttitudeCommand]:
    """Hold a 0.3 rad right bank and a heading 0.2 rad right of ``ic``'s, at ``ic``'s altitude and speed."""
    return [AttitudeCommand(0.3, wrap_pi(ic.heading_rad + 0.2), 0.0, 0.0, ic.altitude_m, ic.speed_mps)] * n


def _check_attributes(plant: object, rep: _Report) -> CommandLevel | None:
    for attr in ("name", "aircraft"):
        v = getattr(plant, attr, None)
        if not (isinstance(v, str) and v):
            rep.fail("attributes", f"{attr} must be a non-empty str, got {v!r}")
    for meth in ("reset", "step", "close", "__enter__", "__exit__"):
        if not callable(getattr(plant, meth, None)):
            rep.fail("attributes", f"{meth} is missing or not callable")
    level = getattr(plant, "command_level", None)
    if not isinstance(level, CommandLevel):
        rep.fail("attributes", f"command_level must be a CommandLevel, got {level!r}")
        return None
    if level is CommandLevel.SURFACE:
        lim = getattr(plant, "limits", None)
        if not (isinstance(lim, Limits) and all(math.isfinite(v) and v > 0 for v in
                                                (lim.max_aileron_rad, lim.max_rudder_rad))):
            rep.fail("attributes", f"limits must be Limits of positive finite deflections, got {lim!r}")
        if not hasattr(plant, "airframe"):
            rep.fail("attributes", "airframe is missing (None when unknown)")
        elif not (plant.airframe is None or isinstance(plant.airframe, Airframe)):
            rep.fail("attributes", f"airframe must be an Airframe or None, got {type(plant.airframe).__name__}")
        if not hasattr(plant, "trim_command"):
            rep.fail("attributes", "trim_command is missing")
        if not callable(getattr(plant, "model_terms", None)):
            rep.fail("attributes", "model_terms is missing or not callable")
    return level


def _check_terms(terms: object, k: int, rep: _Report) -> None:
    where = f"model_terms(state {k})"
    if not isinstance(terms, ModelTerms):
        rep.fail("model-terms", f"{where} returned {type(terms).__name__}, not ModelTerms")
        return
    i, d, m = (np.asarray(a) for a in (terms.inertia, terms.dissipation, terms.input_matrix))
    if i.shape != (2, 2) or d.shape != (2,) or m.shape != (2, 2):
        rep.fail("model-terms", f"{where}: shapes {i.shape}, {d.shape}, {m.shape}, not (2, 2), (2,), (2, 2)")
        return
    if not (np.all(np.isfinite(i)) and np.all(np.isfinite(d)) and np.all(np.isfinite(m))):
        rep.fail("model-terms", f"{where}: non-finite terms {terms!r}")
        return
    scale = float(np.max(np.abs(i))) or 1.0
    if float(np.max(np.abs(i - i.T))) > 1e-9 * scale:
        rep.fail("model-terms", f"{where}: inertia {i.tolist()} is not symmetric")
    elif not float(np.min(np.linalg.eigvalsh(i))) > 0.0:
        rep.fail("model-terms", f"{where}: inertia {i.tolist()} is not positive definite")
    m_scale = float(np.max(np.abs(m)))
    if not abs(float(np.linalg.det(m))) > 1e-12 * m_scale * m_scale:
        rep.fail("model-terms", f"{where}: input matrix {m.tolist()} is singular (the PBC needs M^-1)")


def _check_states(states: Sequence[object], ic: InitialCondition, dt_s: float, rep: _Report) -> None:
    """The value rules on one run's states; the first offence of each rule (and field) in the run is reported,
    with the number of states that break it."""
    seen: dict[str, list] = {}   # key -> [rule, first message, count]

    def fail(key: str, rule: str, msg: str) -> None:
        if key in seen:
            seen[key][2] += 1
        else:
            seen[key] = [rule, msg, 1]

    _check_state_values(states, ic, dt_s, fail)
    for rule, msg, count in seen.values():
        rep.fail(rule, msg if count == 1 else f"{msg} (and {count - 1} later state(s))")


def _check_state_values(states: Sequence[object], ic: InitialCondition, dt_s: float,
                        fail: Callable[[str, str, str], None]) -> None:
    prev_t = None
    for k, s in enumerate(states):
        if not isinstance(s, VehicleState):
            fail("type", "state-values", f"state {k} is a {type(s).__name__}, not a VehicleState")
            return
        try:
            vals = [float(v) for v in s]
        except (TypeError, ValueError) as e:
            fail("float", "state-values", f"state {k} has a non-float field: {_exc(e)}")
            return
        if not all(math.isfinite(v) for v in vals):
            bad = [f for f, v in zip(VehicleState._fields, vals, strict=True) if not math.isfinite(v)]
            fail("finite", "state-values", f"state {k} has non-finite {', '.join(bad)}: {s!r}")
            return
        if not abs(s.roll_rad) <= math.pi:
            fail("roll", "state-values", f"state {k}: roll {s.roll_rad!r} rad outside [-pi, pi]")
        if not abs(s.pitch_rad) <= 0.5 * math.pi:
            fail("pitch", "state-values", f"state {k}: pitch {s.pitch_rad!r} rad outside [-pi/2, pi/2]")
        for f in ("yaw_rad", "course_rad"):
            v = getattr(s, f)
            if not -math.pi < v <= math.pi:
                fail(f, "yaw-wrapped", f"state {k}: {f} {v!r} outside (-pi, pi] (VehicleState.yaw_rad)")
        if not 0.5 * ic.speed_mps <= s.speed_mps <= 2.0 * ic.speed_mps:
            fail("speed", "speed-plausible",
                 f"state {k}: speed {s.speed_mps!r} m/s is not within 0.5..2 x {ic.speed_mps:g} m/s")
        if prev_t is not None and not abs(s.t_s - prev_t - dt_s) <= _STEP_TIME_TOL_S * max(1.0, abs(s.t_s)):
            fail("time", "step-time", f"step {k}: t_s went from {prev_t!r} to {s.t_s!r} s, not by dt_s = {dt_s!r} s")
        prev_t = s.t_s


def _check_reset(s: object, ic: InitialCondition, tol: dict[str, float], rep: _Report) -> None:
    if not isinstance(s, VehicleState):
        rep.fail("reset-state", f"reset({ic}) returned {type(s).__name__}, not a VehicleState")
        return
    try:
        checks = (
            ("t_s", s.t_s, 0.0, 1e-9, "s"),
            ("x_m", s.x_m, ic.x_m, tol["position"], "m"),
            ("y_m", s.y_m, ic.y_m, tol["position"], "m"),
            ("altitude_m", s.altitude_m, ic.altitude_m, tol["altitude"], "m"),
            ("speed_mps", s.speed_mps, ic.speed_mps, tol["speed"], "m/s"),
        )
        for f, got, want, t, unit in checks:
            if not abs(float(got) - want) <= t:
                rep.fail("reset-state", f"reset({ic}): {f} = {got!r}, expected {want!r} within {t:g} {unit}")
        if not abs(wrap_pi(float(s.yaw_rad) - ic.heading_rad)) <= tol["heading"]:
            rep.fail("reset-state", f"reset({ic}): yaw_rad = {s.yaw_rad!r}, expected the heading "
                                    f"{ic.heading_rad!r} (modulo 2 pi) within {tol['heading']:g} rad")
    except (TypeError, ValueError) as e:
        rep.fail("reset-state", f"reset({ic}) returned unreadable values: {_exc(e)}")


def _fly(plant, ic: InitialCondition, sequence: Callable[[object], list], dt_s: float, rep: _Report,
         tol: dict[str, float], *, terms: bool = False, what: str = "") -> list[VehicleState] | None:
    """Reset at ``ic`` and step through ``sequence(plant)``; the states, or None (recorded) if a call raised."""
    try:
        s0 = plant.reset(ic)
    except Exception as e:  # noqa: BLE001
        rep.fail("reset-state", f"reset({ic}){what} raised {_exc(e)}")
        return None
    _check_reset(s0, ic, tol, rep)
    states = [s0]
    if terms:
        trim = getattr(plant, "trim_command", None)
        if not isinstance(trim, Command):
            rep.fail("attributes", f"trim_command after reset must be a Command, got {trim!r}")
            return None
    cmds = sequence(plant)
    for k, cmd in enumerate(cmds):
        if terms and not rep.has("model-terms"):   # the first bad state is enough
            try:
                _check_terms(plant.model_terms(states[-1]), k, rep)
            except Exception as e:  # noqa: BLE001
                rep.fail("model-terms", f"model_terms(state {k}) raised {_exc(e)}")
        try:
            states.append(plant.step(cmd, dt_s))
        except Exception as e:  # noqa: BLE001
            rep.fail("state-values", f"step {k + 1} of the check's sequence{what} raised {_exc(e)} (cmd {cmd})")
            return None
    return states


def check_plant(plant_or_factory: Plant | Callable[[], Plant], ic: InitialCondition | None = None, *,
                dt_s: float = 0.02, n_steps: int = 25, position_tol_m: float = 0.01, altitude_tol_m: float = 0.5,
                speed_tol_mps: float = 0.05, heading_tol_rad: float = 1e-3) -> None:
    """Check a plant against the :class:`~uavcosim.plants.base.Plant` contract (the rules of this module's
    docstring, :data:`CHECK_RULES`): what the closed loop of :mod:`uavcosim.sim` relies on.

    Args:
        plant_or_factory: a callable returning a fresh plant (not yet reset), e.g.
            ``lambda: make_plant("jsbsim", sc)``; or a fresh plant itself, when the rules that need a second
            instance (determinism across instances) are skipped. The plants are closed on return.
        ic: the initial condition to fly from (:data:`DEFAULT_IC` if None); the aircraft must be trimmable there.
        dt_s: the control period (s); must be a whole number of the plant's integration steps.
        n_steps: the number of control periods of each run (at least 10).
        position_tol_m, altitude_tol_m, speed_tol_mps, heading_tol_rad: how close the state returned by
            ``reset`` must be to ``ic``.

    Returns:
        None: the plant keeps every rule.

    Raises:
        AssertionError: one or more rules are broken; the message names the plant and lists every broken rule
            as ``[rule-id] detail``.
        InputError: ``n_steps`` below 10 or a non-positive ``dt_s``.
        Exception: whatever the factory raises when it cannot build the plant.
    """
    if n_steps < _MIN_STEPS or not (math.isfinite(dt_s) and dt_s > 0):
        raise InputError(f"check_plant: need n_steps >= {_MIN_STEPS} and dt_s > 0, got {n_steps!r}, {dt_s!r}")
    ic = DEFAULT_IC if ic is None else ic
    tol = {"position": position_tol_m, "altitude": altitude_tol_m, "speed": speed_tol_mps,
           "heading": heading_tol_rad}
    is_plant = not isinstance(plant_or_factory, type) and hasattr(plant_or_factory, "step")
    factory = None if is_plant else plant_or_factory
    plant = factory() if factory is not None else plant_or_factory
    rep = _Report()
    label = _label(plant)

    level = _check_attributes(plant, rep)
    surface = level is CommandLevel.SURFACE
    if level is None:
        # without a command level there is no command to send; close and report
        try:
            plant.close()
        except Exception as e:  # noqa: BLE001
            rep.fail("close-idempotent", f"close() raised {_exc(e)}")
        _raise(label, rep)
        return

    def sequence(factor: float = 1.0, start: InitialCondition = ic) -> Callable[[object], list]:
        if surface:
            return lambda p: _surface_sequence(p.limits, p.trim_command, n_steps, factor)
        return lambda p: _attitude_sequence(start, n_steps)

    first_cmd = Command(0.0, 0.0, 0.0, 0.0) if surface else _attitude_sequence(ic, 1)[0]
    _expect_state_error(rep, "step-before-reset", "step() before reset()", lambda: plant.step(first_cmd, dt_s))
    if surface:
        _expect_state_error(rep, "step-before-reset", "model_terms() before reset()",
                            lambda: plant.model_terms(VehicleState(0.0, ic.x_m, ic.y_m, ic.altitude_m,
                                                                   ic.speed_mps, ic.heading_rad, 0.0, 0.0,
                                                                   ic.heading_rad, 0.0)))
    a = None
    try:
        with plant as entered:
            if entered is not plant:
                rep.fail("context-manager", f"__enter__ returned {entered!r}, not the plant")
            a = _fly(plant, ic, sequence(), dt_s, rep, tol, terms=surface)
            if a is not None:
                _check_states(a, ic, dt_s, rep)
                if surface and not a[3].roll_rad > a[0].roll_rad:
                    rep.fail("aileron-sign", f"3 ticks of +{plant.limits.max_aileron_rad:.3f} rad aileron took the "
                                             f"roll from {a[0].roll_rad!r} to {a[3].roll_rad!r} rad: a positive "
                                             "aileron must roll right")
                b = _fly(plant, ic, sequence(), dt_s, rep, tol, what=" (second reset)")
                deterministic = b is not None and b == a
                if b is not None and not deterministic:
                    k = next((i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), len(a))
                    rep.fail("determinism", f"a second reset at the same ic with the same commands differs at "
                                            f"state {k}: {a[k] if k < len(a) else None!r} vs "
                                            f"{b[k] if k < len(b) else None!r}")
                if surface:
                    c = _fly(plant, ic, sequence(10.0), dt_s, rep, tol, what=" (commands at 10x the limits)")
                    if c is not None and deterministic and c != a:
                        k = next(i for i, (x, y) in enumerate(zip(a, c, strict=False)) if x != y)
                        rep.fail("saturation", f"aileron/rudder at 10x the limits give another state than at the "
                                               f"limits (first at state {k}): {c[k]!r} vs {a[k]!r}")
            south = replace(ic, heading_rad=math.pi - _SOUTH_OFFSET_RAD + 2.0 * math.pi)
            w = _fly(plant, south, sequence(start=south), dt_s, rep, tol, what=" (heading through south)")
            if w is not None:
                _check_states(w, south, dt_s, rep)
            raise _Stop
    except _Stop:
        pass
    except Exception as e:  # noqa: BLE001
        rep.fail("context-manager", f"leaving the with block raised {_exc(e)}")
    else:
        rep.fail("context-manager", "an exception raised inside the with block did not propagate (__exit__ "
                                    "swallowed it)")
    _expect_state_error(rep, "after-close", "step() after the with block", lambda: plant.step(first_cmd, dt_s))
    _expect_state_error(rep, "after-close", "reset() after the with block", lambda: plant.reset(ic))
    if surface and a is not None:
        _expect_state_error(rep, "after-close", "model_terms() after the with block",
                            lambda: plant.model_terms(a[-1]))
    try:
        plant.close()
        plant.close()
    except Exception as e:  # noqa: BLE001
        rep.fail("close-idempotent", f"close() after the with block raised {_exc(e)}")

    if factory is not None:
        fresh = factory()
        try:
            _expect_state_error(rep, "step-before-reset", "step() before reset() (fresh plant)",
                                lambda: fresh.step(first_cmd, dt_s))
            d = _fly(fresh, ic, sequence(), dt_s, rep, tol, what=" (fresh plant)")
            if a is not None and d is not None and d != a:
                k = next((i for i, (x, y) in enumerate(zip(a, d, strict=False)) if x != y), len(a))
                rep.fail("determinism", f"a fresh plant from the factory flies another trajectory (first at state "
                                        f"{k}): {d[k] if k < len(d) else None!r} vs {a[k] if k < len(a) else None!r}")
        finally:
            try:
                fresh.close()
                fresh.close()
            except Exception as e:  # noqa: BLE001
                rep.fail("close-idempotent", f"close() twice raised {_exc(e)}")
        _expect_state_error(rep, "after-close", "step() after close()", lambda: fresh.step(first_cmd, dt_s))
    _raise(label, rep)


def _raise(label: str, rep: _Report) -> None:
    if not rep.failures:
        return
    order = {r: i for i, r in enumerate(CHECK_RULES)}
    lines = [f"  [{r}] {m}" for r, m in sorted(rep.failures, key=lambda f: order.get(f[0], len(order)))]
    n_rules = len({r for r, _ in rep.failures})
    raise AssertionError(f"check_plant: plant {label} breaks {n_rules} rule(s) of the Plant contract:\n"
                         + "\n".join(lines))
