"""The loop's ticks between events, compiled: the fast path of :meth:`uavcosim.sim.ClosedLoop.run`.

Most ticks of a run do the same few things: record the state, test the capture, add the sensor noise, sample the
reference, evaluate the plant's Eq. 5 terms, run the PBC of Eq. 42 and the holds (:func:`surface_chain`), and step
the plant. In Python that is about 30 µs a tick. Between two
events (a 10 Hz conflict check, a replan, a new chunk of ground truth, the last tick) nothing else happens, so
:func:`fly_ticks` runs those ticks in one compiled call, with the same arithmetic in the same order: the records
are identical to the bit (``tests/test_compiled_ticks.py``).

It takes over only where its arithmetic is the parts' own:

* the plant offers ``simplified_ticks(dt_s)`` (:class:`~uavcosim.plants.lateral.SimplifiedTicks`: the simplified
  model of :mod:`uavcosim.plants.lateral`, integrated by :func:`simplified_rk4_run`, its terms :func:`terms_core` at
  zero sideslip) and ``commit_raw(x, t_s)``;
* the controller offers ``compiled_law()`` (the surface controller's gains, hold constants and integrators);
* the reference offers ``table()`` (the flatness reference's grid, sampled by linear interpolation);
* the noise offers ``table(t_s)`` (the values :meth:`sample` will give up to ``t_s``, drawn ahead);
* each returns None where a subclass has its own arithmetic (an overridden ``step``, ``command`` or ``sample``);
* nothing else is attached: no outputs (MAVLink), no ``terminate``, no real-time pacing.

Otherwise (the JSBSim or MAVLink plant, an attitude controller, a custom part) the loop runs tick by tick, as it
always does. A tick the compiled code cannot finish as the Python one would (a capture within 1e-9 m of the radius,
a controller failure, a plant divergence, non-finite terms) is left to the Python tick, which then does what it
always does: raise the same error, end the run with the same reason.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numba import njit

from uavcosim.control import laws
from uavcosim.control.laws import surface_chain
from uavcosim.jitcache import cache_with
from uavcosim.plants import lateral
from uavcosim.plants.base import VehicleState
from uavcosim.plants.lateral import (
    MAX_ROLL_FOR_TERMS_RAD,
    MIN_SPEED_MPS,
    simplified_rk4_run,
    terms_core,
)

__all__ = ["CompiledTicks", "fly_ticks"]


@njit(cache=True)
def fly_ticks(ip, fp, x, c, gains, hold_c, integ, grid, noise_now, noise_ahead, target, out_state, out_cmd):
    """Fly ticks ``ip[0]`` .. ``ip[1] - 1`` (or up to the first that needs Python) of the simplified plant under the
    surface controller. Returns ``(k, t_s)``: the first tick not flown and the plant's clock after the last.

    Each tick, as the Python loop does it (:meth:`~uavcosim.sim.ClosedLoop.run`): the state row is recorded, the
    measurement is the state plus ``noise[k - k0]`` (yaw wrapped), the reference is sampled from ``grid``
    (:meth:`~uavcosim.planner.flatness.Reference.sample`), the terms are :func:`terms_core` at zero sideslip, the
    command is :func:`surface_chain` (its integrators ``integ`` updated in place), and the plant takes ``substeps``
    RK4 steps holding the saturated command. ``x`` (7,) is advanced in place.

    Args:
        ip: int64 (k0, k_end, n_ticks, first_bad_tick, check_every or 0, replan_every or 0, substeps, the truth
            chunk's first tick, noise enabled, its current hold interval, the first interval of ``noise_ahead``).
        fp: float64 (dt_s, t_s, capture_radius_m, altitude_m, speed_mps, rho, substep_s, max_roll_rad,
            theta_trim_rad, reference t0_s, dt_s, speed_mps, t_end_s, max_aileron_rad, max_rudder_rad, I_x, I_z of
            ``gains``, the noise's sample time).
        x, c, gains, hold_c, integ: the plant's state and constants, the PBC gains, the holds' constants and
            integrators.
        grid: the reference table (:meth:`~uavcosim.planner.flatness.Reference.table`).
        noise_now, noise_ahead: the noise's current value (4,) and the values of the next hold intervals (n, 4)
            (:meth:`~uavcosim.control.noise.SensorNoise.table`).
        target: the truth chunk's target positions (n, 2).
        out_state, out_cmd: (n, 7) and (n, 8) rows written from tick k0 (the loop's state and command records).
    """
    k0, k_end, n_ticks, first_bad = ip[0], ip[1], ip[2], ip[3]
    check_every, replan_every, n_sub, tk0 = ip[4], ip[5], ip[6], ip[7]
    noise_on, hold_now, hold_b0 = ip[8], ip[9], ip[10]
    dt, t_plant, r_cap, alt, v, rho, h, max_roll = fp[0], fp[1], fp[2], fp[3], fp[4], fp[5], fp[6], fp[7]
    theta_trim, t0, rdt, rspeed, t_end, la, lr, g_ix, g_iz = (fp[8], fp[9], fp[10], fp[11], fp[12], fp[13], fp[14],
                                                             fp[15], fp[16])
    hold_s = fp[17]
    n = grid.shape[0]
    k = k0
    while k < k_end:
        if k == n_ticks or k >= first_bad:
            break
        if (check_every > 0 and k % check_every == 0) or (replan_every > 0 and k % replan_every == 0):
            break
        t = k * dt
        sx = x[0]
        sy = x[1]
        roll = x[3]
        roll_rate = x[4]
        yaw_rate = x[6]
        yaw = math.pi - (math.pi - x[5]) % (2.0 * math.pi)
        ti = k - tk0
        if math.hypot(sx - target[ti, 0], sy - target[ti, 1]) <= r_cap * (1.0 + 1e-9) + 1e-9:
            break   # a capture, or too near the radius to tell from the Python test: the Python tick decides
        j = k - k0
        d_roll = noise_now[0]
        d_yaw = noise_now[1]
        if noise_on:   # SensorNoise.sample: the value of the hold interval of t
            r = int(math.floor(t / hold_s + 1e-9))
            if r > hold_now:
                r -= hold_b0
                if r >= noise_ahead.shape[0]:
                    break
                d_roll = noise_ahead[r, 0]
                d_yaw = noise_ahead[r, 1]
        m_yaw = math.pi - (math.pi - (yaw + d_yaw)) % (2.0 * math.pi)
        m_roll = roll + d_roll
        u = (t - t0) / rdt
        if u <= 0.0:
            rx, ry, ryaw, ryr = grid[0, 0], grid[0, 1], grid[0, 2], grid[0, 3]
            rya, rr, rrr, rra = grid[0, 4], grid[0, 5], grid[0, 6], grid[0, 7]
        else:
            i = int(u)
            if i >= n - 1:
                d = (t - t_end) * rspeed
                ryaw = grid[n - 1, 2]
                rx = grid[n - 1, 0] + d * math.cos(ryaw)
                ry = grid[n - 1, 1] + d * math.sin(ryaw)
                ryr = rya = rr = rrr = rra = 0.0
            else:
                f = u - i
                rx = grid[i, 0] + f * (grid[i + 1, 0] - grid[i, 0])
                ry = grid[i, 1] + f * (grid[i + 1, 1] - grid[i, 1])
                ryaw = grid[i, 2] + f * (grid[i + 1, 2] - grid[i, 2])
                ryr = grid[i, 3] + f * (grid[i + 1, 3] - grid[i, 3])
                rya = grid[i, 4] + f * (grid[i + 1, 4] - grid[i, 4])
                rr = grid[i, 5] + f * (grid[i + 1, 5] - grid[i, 5])
                rrr = grid[i, 6] + f * (grid[i + 1, 6] - grid[i, 6])
                rra = grid[i, 7] + f * (grid[i + 1, 7] - grid[i, 7])
        # the terms, where lateral_model_terms accepts them
        if not math.isfinite(roll + roll_rate + yaw_rate + 0.0 + v + rho):
            break
        if v < MIN_SPEED_MPS or rho <= 0.0 or abs(roll) > MAX_ROLL_FOR_TERMS_RAD:
            break
        ix, iz, df0, df1, m00, m01, m10, m11 = terms_core(c, roll, roll_rate, yaw_rate, 0.0, v, rho)
        if ix != g_ix or iz != g_iz:
            break   # the gains were computed for another inertia: the Python tick computes them anew
        i0 = integ[0]
        i1 = integ[1]
        status, da, dr, de, th = surface_chain(m_roll, roll_rate, m_yaw, yaw_rate, rr, rrr, rra, ryaw, ryr, rya,
                                               ix, 0.0, 0.0, iz, df0, df1, m00, m01, m10, m11, gains, alt, roll,
                                               0.0, 0.0, 0.0, v, theta_trim, hold_c, integ)
        if status != 0:
            break   # integrators untouched (surface_chain)
        if not (math.isfinite(da) and math.isfinite(dr)):
            integ[0] = i0
            integ[1] = i1
            break
        xn, code, _ = simplified_rk4_run(c, x, min(max(da, -la), la), min(max(dr, -lr), lr), v, rho, h, n_sub,
                                         max_roll)
        if code != 0:
            integ[0] = i0
            integ[1] = i1
            break
        out_state[j, 0] = sx
        out_state[j, 1] = sy
        out_state[j, 2] = alt
        out_state[j, 3] = v
        out_state[j, 4] = roll
        out_state[j, 5] = yaw
        out_state[j, 6] = 0.0
        out_cmd[j, 0] = rr
        out_cmd[j, 1] = ryaw
        out_cmd[j, 2] = rx
        out_cmd[j, 3] = ry
        out_cmd[j, 4] = da
        out_cmd[j, 5] = dr
        out_cmd[j, 6] = de
        out_cmd[j, 7] = th
        for m in range(7):
            x[m] = xn[m]
        t_plant = t_plant + dt
        k += 1
    return k, t_plant


cache_with(fly_ticks, laws, lateral)


class CompiledTicks:
    """The compiled ticks of one :class:`~uavcosim.sim.ClosedLoop` run (see the module): their work arrays and how
    many ticks they flew. The loop is passed to :meth:`fly`, not kept (no reference cycle with the loop)."""

    def __init__(self) -> None:
        self._ip = np.zeros(11, dtype=np.int64)
        self._fp = np.zeros(18)
        self._out_state = np.empty((0, 7))
        self._out_cmd = np.empty((0, 8))
        self.ticks_flown = 0

    @classmethod
    def of(cls, loop: Any) -> CompiledTicks | None:
        """The compiled ticks for ``loop``, or None when one of its parts has no compiled form (see the module).

        Args:
            loop: the :class:`~uavcosim.sim.ClosedLoop`, started (its plant reset, its controller started).

        Returns:
            A :class:`CompiledTicks`, or None.
        """
        ok = (not loop.outputs and loop.terminate is None and not loop.realtime
              and callable(getattr(loop.plant, "simplified_ticks", None))
              and callable(getattr(loop.plant, "commit_raw", None))
              and callable(getattr(loop.controller, "compiled_law", None))
              and callable(getattr(loop.noise, "table", None)))
        return cls() if ok else None

    def fly(self, lp: Any, k: int, state: VehicleState) -> tuple[int, VehicleState]:
        """Fly from tick ``k`` up to the next event, recording as the Python ticks do.

        Args:
            lp: the :class:`~uavcosim.sim.ClosedLoop` (started).
            k: the next tick.
            state: the plant's state at tick ``k``.

        Returns:
            ``(k, state)``: the first tick not flown (the loop runs it in Python) and the plant's state there.
        """
        truth = lp.truth
        k_end = min(truth.chunk_end, lp.n_ticks)
        if k_end - k < 2:
            return k, state
        t_start = time.perf_counter()
        table = getattr(lp.reference, "table", None)
        table = table() if callable(table) else None
        law = lp.controller.compiled_law()
        pm = lp.plant.simplified_ticks(lp.dt)
        if table is None or law is None or pm is None:
            return k, state
        t0, rdt, grid, rspeed, t_end = table
        gains, g_ix, g_iz, hold_c, integ, theta_trim = law
        if lp.checks_conflicts:
            k_end = min(k_end, (k // lp.check_every + 1) * lp.check_every)
        if lp.replan:
            k_end = min(k_end, (k // lp.replan_every + 1) * lp.replan_every)
        n = k_end - k
        if n < 2:
            return k, state
        dt = lp.dt
        noise = lp.noise.table((k_end - 1) * dt)
        if noise is None:
            return k, state
        noise_on, hold_s, hold_now, value, ahead, b0 = noise
        ip, fp = self._ip, self._fp
        ip[:] = (k, k_end, lp.n_ticks, min(truth.first_bad_tick, 2**62), lp.check_every if lp.checks_conflicts else 0,
                 lp.replan_every if lp.replan else 0, pm.substeps, truth.chunk_start, noise_on, hold_now, b0)
        fp[:] = (dt, pm.t_s, lp.sc.target.capture_radius_m, pm.altitude_m, pm.speed_mps, pm.rho_kgpm3, pm.substep_s,
                 pm.max_roll_rad, theta_trim, t0, rdt, rspeed, t_end, pm.max_aileron_rad, pm.max_rudder_rad, g_ix, g_iz,
                 hold_s)
        if self._out_state.shape[0] < n:
            self._out_state = np.empty((n, 7))
            self._out_cmd = np.empty((n, 8))
        out_state, out_cmd = self._out_state, self._out_cmd
        x = pm.x.copy()
        k1, t1 = fly_ticks(ip, fp, x, pm.constants, gains, hold_c, integ, grid, np.asarray(value, dtype=float), ahead,
                           truth.chunk_target, out_state, out_cmd)
        m = int(k1) - k
        if m == 0:
            return k, state
        lp.noise.sample((k1 - 1) * dt)   # where the tick-by-tick loop leaves the noise
        log = lp.log
        log.state_rows.extend(map(tuple, out_state[:m].tolist()))
        log.cmd_rows.extend(map(tuple, out_cmd[:m].tolist()))
        log.flag_rows.extend([(lp.any_conflict, lp.on_fallback, lp.on_search)] * m)
        state = lp.plant.commit_raw(x, float(t1))
        self.ticks_flown += m
        log.wall["compiled_ticks"] += time.perf_counter() - t_start
        return k + m, state
