"""The planner's belief about intruders: a turn-rate estimate from the observed track, and arc prediction.

The paper's conflict test (Sec. 3.1, Eq. 7-10; ``predict.py``) assumes constant velocity, and the planner puts
every known intruder in the grid along that line; Eq. 7-10 stay the conflict test. An intruder that is turning
leaves that line within seconds, so the planner also keeps clear of the arc it would fly if it kept its current
turn rate:

- :class:`IntruderTracker` is fed the loop's measured intruder states (10 Hz) and estimates each intruder's
  turn rate ω as the least-squares slope of its unwrapped course ψ = atan2(v_y, v_x) against time over the last
  ``window_s`` seconds. A course jump (an instantaneous velocity change) restarts that intruder's window, so a
  jump is never read as a turn.
- :func:`predict_tracks` propagates positions along arcs of constant speed and turn rate (straight where ω = 0).
- :func:`hypotheses` gives the tracks the planner must keep clear of: every intruder's line, and the arc of each
  intruder whose |ω| is above a threshold, each tagged with its intruder.

Conventions: x north, y east (m); ψ from +x toward +y, so ω > 0 turns from +x toward +y. Pure numpy; the model
and its limits are in ``docs/intruder-prediction.md``.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np

__all__ = [
    "IntruderTracker",
    "Hypotheses",
    "predict_tracks",
    "hypotheses",
    "MAX_TURN_RATE_RPS",
    "MIN_SPEED_MPS",
    "MIN_TURN_RATE_RPS",
]

MAX_TURN_RATE_RPS = math.radians(30.0)
"""Physical bound on an intruder's turn rate (rad/s): estimates are clipped to it (the scenario bound)."""

MIN_SPEED_MPS = 1.0
"""Below this speed (m/s) the course is not defined well enough to estimate a turn: the estimate is 0."""

MIN_TURN_RATE_RPS = math.radians(0.25)
"""Default |ω| (rad/s) above which :func:`hypotheses` adds an intruder's arc to its line: with 0.1° of course
noise, 19 standard deviations of the estimate over a full 4 s window, 2.6 over the 1 s just after a window
restart. Over 20 s an arc at this rate leaves the line by about 0.5 ω V t² = 26 m at 30 m/s."""


class IntruderTracker:
    """Turn-rate estimates of K intruders from their recent measured tracks.

    Each :meth:`observe` appends one sample per intruder: time, and the unwrapped course ψ of the measured
    velocity. :meth:`turn_rates_rps` is the least-squares slope dψ/dt over the samples of the last ``window_s``
    seconds (the samples since the intruder's last course jump, if later). A sample is a course jump when its
    course step differs from the step the current fit predicts (ω̂ Δt) by more than ``jump_rad``: the window
    then restarts at that sample. A turn that starts while the window holds straight flight bends the course
    away from the straight fit; once it is ``jump_rad`` off (0.4 s after the start of a 5°/s turn, one sample at
    20°/s or more) it is also taken for a jump, which only restarts the window at samples that are all in the
    turn. Slower onsets are caught by a second fit over the recent half of the window: where it differs from
    the whole window's fit by more than ``switch_sigmas`` of its own standard deviation, the turn rate changed
    inside the window and the half, less lagging, is the estimate.

    Args:
        n_intruders: K, the number of intruders (fixed; the loop passes all of them at each call).
        window_s: length of the fit window (s), > 0.
        min_speed_mps: intruders slower than this (m/s) have no course: estimate 0, window restarted.
        max_turn_rate_rps: estimates are clipped to ± this (rad/s).
        jump_rad: a course step this far (rad) from the fit's prediction is a jump and restarts the window.
        min_samples: fewer samples than this in the window: estimate 0.
        min_span_s: samples spanning less time than this (s): estimate 0 (the slope's noise grows as
            span^-1.5; see ``docs/intruder-prediction.md``).
        jump_sigmas: with a full window the jump threshold is at least this many residual standard
            deviations of the fit (noisy measurements raise it above ``jump_rad``).
        switch_sigmas: the recent half replaces the whole window when they differ by more than this many of
            the half's slope standard deviations.

    Raises:
        ValueError: for a negative intruder count or non-positive window or thresholds.
    """

    def __init__(self, n_intruders: int, window_s: float = 4.0, *, min_speed_mps: float = MIN_SPEED_MPS,
                 max_turn_rate_rps: float = MAX_TURN_RATE_RPS, jump_rad: float = math.radians(2.0),
                 min_samples: int = 5, min_span_s: float = 1.0, jump_sigmas: float = 6.0,
                 switch_sigmas: float = 5.0):
        if n_intruders < 0:
            raise ValueError(f"n_intruders must be >= 0, got {n_intruders}")
        for name, v in (("window_s", window_s), ("max_turn_rate_rps", max_turn_rate_rps), ("jump_rad", jump_rad)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if min_samples < 2:
            raise ValueError(f"min_samples must be >= 2 (a slope needs two points), got {min_samples}")
        if not 0 <= min_span_s <= window_s:
            raise ValueError(f"min_span_s must be in [0, window_s], got {min_span_s!r}")
        self.n_intruders = int(n_intruders)
        self.window_s = float(window_s)
        self.min_speed_mps = float(min_speed_mps)
        self.max_turn_rate_rps = float(max_turn_rate_rps)
        self.jump_rad = float(jump_rad)
        self.min_samples = int(min_samples)
        self.min_span_s = float(min_span_s)
        self.jump_sigmas = float(jump_sigmas)
        self.switch_sigmas = float(switch_sigmas)
        self.reset()

    def reset(self) -> None:
        """Forget every sample: all estimates 0 until the windows fill again."""
        self._tracks = [_Track() for _ in range(self.n_intruders)]
        self._t_last = -math.inf

    @property
    def jumps(self) -> np.ndarray:
        """(K,) number of course jumps detected per intruder since the last :meth:`reset` (including the
        onsets of turns sharp enough to be taken for one, see the class notes)."""
        return np.array([tr.jumps for tr in self._tracks], dtype=int)

    @property
    def window_start_s(self) -> np.ndarray:
        """(K,) time (s) of the first sample each intruder's fit may use (inf: no valid sample yet)."""
        return np.array([tr.start_s for tr in self._tracks], dtype=float)

    def observe(self, t_s: float, pos_m: np.ndarray, vel_mps: np.ndarray, seen: np.ndarray | None = None) -> None:
        """Add the measured states of all K intruders at time ``t_s``.

        Args:
            t_s: time of the measurement (s), later than the previous call's.
            pos_m: (K, 2) measured positions (m). Not used by the course fit; checked for shape so that a
                caller mixing up intruders fails here.
            vel_mps: (K, 2) measured velocities (m/s).
            seen: (K,) bool, the intruders measured at this time (None: all). An intruder not seen has no track:
                its window restarts at the next sample that sees it (``planner.detection_range_m``).

        Raises:
            ValueError: for arrays that are not (K, 2), or a time not after the previous one.
        """
        k = self.n_intruders
        pos = np.asarray(pos_m, dtype=float)
        vel = np.asarray(vel_mps, dtype=float)
        if pos.shape != (k, 2) or vel.shape != (k, 2):
            raise ValueError(f"pos_m {pos.shape} and vel_mps {vel.shape} must both be ({k}, 2)")
        t = float(t_s)
        if not t > self._t_last:
            raise ValueError(f"t_s must increase: got {t!r} after {self._t_last!r}")
        self._t_last = t
        min_v2 = self.min_speed_mps**2
        seen_l = [True] * k if seen is None else np.asarray(seen, dtype=bool).reshape(k).tolist()
        for tr, (vx, vy), s in zip(self._tracks, vel.tolist(), seen_l, strict=True):
            if not s or vx * vx + vy * vy < min_v2:
                tr.clear()   # no course: the window restarts at the next sample that has one
            else:
                tr.add(t, math.atan2(vy, vx), self)

    def turn_rates_rps(self) -> np.ndarray:
        """Estimated turn rate of each intruder (rad/s), positive from +x toward +y.

        Returns:
            (K,) the fitted slope dψ/dt clipped to ± ``max_turn_rate_rps``; 0 for an intruder slower than
            ``min_speed_mps`` at the last sample, or whose window holds fewer than ``min_samples`` samples or
            spans less than ``min_span_s`` (just after a course jump, or at the start).
        """
        lim = self.max_turn_rate_rps
        return np.array([min(lim, max(-lim, tr.slope)) if tr.usable else 0.0 for tr in self._tracks],
                        dtype=float)


class _Window:
    """Running least-squares sums of (t, ψ) relative to a reference (t_ref, ψ_ref) over a sliding window."""

    __slots__ = ("samples", "n", "st", "sp", "stt", "stp", "spp")

    def __init__(self) -> None:
        self.samples: deque[tuple[float, float]] = deque()
        self._zero()

    def _zero(self) -> None:
        self.n = 0
        self.st = self.sp = self.stt = self.stp = self.spp = 0.0

    def _acc(self, t: float, p: float, sign: float) -> None:
        self.n += int(sign)
        self.st += sign * t
        self.sp += sign * p
        self.stt += sign * t * t
        self.stp += sign * t * p
        self.spp += sign * p * p

    def push(self, t: float, p: float) -> None:
        self.samples.append((t, p))
        self._acc(t, p, 1.0)

    def drop_before(self, t_min: float) -> None:
        s = self.samples
        while s and s[0][0] < t_min:
            t, p = s.popleft()
            self._acc(t, p, -1.0)

    def rebuild(self, dt: float, dp: float) -> None:
        """Shift the stored samples by (-dt, -dp) (a new reference) and recompute the sums exactly."""
        old = list(self.samples)
        self.samples.clear()
        self._zero()
        for t, p in old:
            self.push(t - dt, p - dp)

    def fit(self) -> tuple[float, float, float, float, float]:
        """``(slope, intercept at t = 0, slope std, residual std, span_s)`` of the least-squares line."""
        n = self.n
        if n < 2:
            p0 = self.samples[-1][1] if n else 0.0
            return 0.0, p0, math.inf, 0.0, 0.0
        tm, pm = self.st / n, self.sp / n
        stt = self.stt - n * tm * tm
        stp = self.stp - n * tm * pm
        spp = self.spp - n * pm * pm
        if stt <= 1e-12:
            return 0.0, pm, math.inf, 0.0, 0.0
        slope = stp / stt
        resid = math.sqrt(max(spp - slope * stp, 0.0) / max(n - 2, 1))
        span = self.samples[-1][0] - self.samples[0][0]
        return slope, pm - slope * tm, resid / math.sqrt(stt), resid, span


class _Track:
    """One intruder's window (since its last course jump): the whole window and its recent half."""

    REBASE_S = 30.0       # move the reference when the times or courses drift this far from it, so the
    REBASE_RAD = 8.0      # running sums never lose precision to large offsets

    __slots__ = ("long", "short", "t_ref", "psi_ref", "psi_last", "start_s", "jumps", "slope",
                 "psi0", "sigma", "usable", "n")

    def __init__(self) -> None:
        self.psi_last = 0.0      # unwrapped course of the last sample (rad)
        self.jumps = 0
        self.clear()

    def clear(self) -> None:
        self.long, self.short = _Window(), _Window()
        self.t_ref = self.psi_ref = 0.0
        self.start_s = math.inf
        self.slope = self.psi0 = self.sigma = 0.0
        self.usable = False
        self.n = 0

    def add(self, t: float, course: float, cfg: IntruderTracker) -> None:
        psi = self.psi_last + (course - self.psi_last + math.pi) % (2.0 * math.pi) - math.pi   # unwrapped
        self.psi_last = psi
        if self.n >= 2:   # jump test against the current fit's prediction
            predicted = self.psi_ref + self.psi0 + self.slope * (t - self.t_ref)
            tol = max(cfg.jump_rad, cfg.jump_sigmas * self.sigma) if self.n >= cfg.min_samples else cfg.jump_rad
            if abs(psi - predicted) > tol:
                self.jumps += 1
                jumps = self.jumps
                self.clear()
                self.jumps = jumps
        if self.n == 0:
            self.start_s = t
            self.t_ref, self.psi_ref = t, psi
        elif abs(t - self.t_ref) > self.REBASE_S or abs(psi - self.psi_ref) > self.REBASE_RAD:
            dt, dp = t - self.t_ref, psi - self.psi_ref
            self.long.rebuild(dt, dp)
            self.short.rebuild(dt, dp)
            self.t_ref, self.psi_ref = t, psi
        tr, pr = t - self.t_ref, psi - self.psi_ref
        for win, length in ((self.long, cfg.window_s), (self.short, 0.5 * cfg.window_s)):
            win.push(tr, pr)
            win.drop_before(tr - length - 1e-9)
        # the whole window, unless the recent half disagrees with it beyond its own noise (the turn rate
        # changed inside the window: the half is the less lagging estimate)
        fl, fs = self.long.fit(), self.short.fit()
        ok_l = self.long.n >= cfg.min_samples and fl[4] >= cfg.min_span_s - 1e-9
        ok_s = self.short.n >= cfg.min_samples and fs[4] >= cfg.min_span_s - 1e-9
        use_short = ok_l and ok_s and abs(fs[0] - fl[0]) > cfg.switch_sigmas * fs[2]
        f, self.n, self.usable = (fs, self.short.n, True) if use_short else (fl, self.long.n, ok_l)
        self.slope, self.psi0, self.sigma = f[0], f[1], f[3]



def predict_tracks(pos_m: np.ndarray, vel_mps: np.ndarray, turn_rate_rps: np.ndarray,
                   times_s: np.ndarray, max_turn_rad: float | None = None) -> np.ndarray:
    """Positions along arcs of constant speed and turn rate.

    For intruder k at p, v with turn rate ω, after τ seconds (J rotates by +90°: J (vx, vy) = (-vy, vx)):

        p(τ) = p + sin(ωτ)/ω · v + (1 - cos ωτ)/ω · J v,

    evaluated as τ sinc(ωτ) v + τ (ωτ/2) sinc²(ωτ/2) J v, which is exact and smooth through ω = 0 (the
    constant-velocity line p + τ v of Eq. 7-10).

    Args:
        pos_m: (K, 2) current positions (m).
        vel_mps: (K, 2) current velocities (m/s).
        turn_rate_rps: (K,) turn rates (rad/s); 0 for a straight line.
        times_s: (L,) times from now (s).
        max_turn_rad: None: the turn goes on for ever (circles). Else the intruder rolls out once it has
            turned this far (rad) and flies on along the tangent: one turn for every intruder, or (K,) one each.

    Returns:
        (L, K, 2) positions (m).

    Raises:
        ValueError: for inconsistent shapes or a negative ``max_turn_rad``.
    """
    p = np.asarray(pos_m, dtype=float).reshape(-1, 2)
    v = np.asarray(vel_mps, dtype=float).reshape(-1, 2)
    w = np.asarray(turn_rate_rps, dtype=float).reshape(-1)
    tau = np.asarray(times_s, dtype=float).reshape(-1, 1)            # (L, 1)
    if not (p.shape == v.shape and w.shape == (len(p),)):
        raise ValueError(f"pos_m {p.shape}, vel_mps {v.shape} must be (K, 2) and turn_rate_rps {w.shape} (K,)")
    if max_turn_rad is None:
        t_arc = tau
    else:
        if np.shape(max_turn_rad) not in ((), (len(p),)) or not np.all(np.asarray(max_turn_rad) >= 0):
            raise ValueError(f"max_turn_rad must be >= 0, one value or one per intruder, got {max_turn_rad!r}")
        aw = np.abs(w)
        t_roll = np.divide(max_turn_rad, aw, out=np.full_like(aw, np.inf), where=aw > 0)   # (K,)
        t_arc = np.minimum(tau, t_roll[None, :])                     # (L, K) time spent turning
    th = t_arc * w[None, :]                                          # (L, K) heading change
    a = t_arc * np.sinc(th / np.pi)                                  # sin(ωτ)/ω
    b = t_arc * 0.5 * th * np.sinc(th / (2.0 * np.pi)) ** 2          # (1 - cos ωτ)/ω
    vx, vy = v[None, :, 0], v[None, :, 1]
    x = p[None, :, 0] + a * vx - b * vy
    y = p[None, :, 1] + a * vy + b * vx
    if max_turn_rad is not None:                                     # then straight along the tangent
        rest = tau - t_arc
        c, s = np.cos(th), np.sin(th)
        x = x + rest * (c * vx - s * vy)
        y = y + rest * (s * vx + c * vy)
    return np.stack([x, y], axis=-1)


class Hypotheses(NamedTuple):
    """Predicted tracks the planner keeps clear of, and whose they are."""

    tracks_m: np.ndarray   # (L, M, 2) positions (m) at the requested times
    intruder: np.ndarray   # (M,) index of the intruder each hypothesis belongs to
    turning: np.ndarray    # (M,) bool: an arc or a roll-out of the fan (True), or the constant-velocity line


def hypotheses(pos_m: np.ndarray, vel_mps: np.ndarray, turn_rate_rps: np.ndarray, times_s: np.ndarray,
               min_turn_rps: float = MIN_TURN_RATE_RPS, max_turn_rad: float | None = math.pi,
               fan_step_rad: float | None = None, fan_window_s: float | None = None) -> Hypotheses:
    """Every intruder's constant-velocity line (Eq. 7-10's assumption), and the arc of each turning intruder, with
    its roll-outs in between when ``fan_step_rad`` is given.

    The line is a roll-out now and the arc one after ``max_turn_rad``; an intruder that rolls out anywhere in
    between flies between the two, and within a few seconds can be farther from both than the safety distance (a
    head-on intruder that rolled out 8 degrees after the line's heading passed 46 m from a plan that kept clear of
    both). The fan adds the roll-outs after every ``fan_step_rad`` of turn, up to ``max_turn_rad``, for the times
    up to ``fan_window_s``; beyond the window each of them is the arc itself (the replans that come before then see
    which way the intruder went, and a fan over the whole horizon would be a wall the width of the intruder's turn).

    Args:
        pos_m: (K, 2) current positions (m).
        vel_mps: (K, 2) current velocities (m/s).
        turn_rate_rps: (K,) estimated turn rates (rad/s), e.g. :meth:`IntruderTracker.turn_rates_rps`.
        times_s: (L,) times from now (s), e.g. the planner's layer times.
        min_turn_rps: an intruder gets an arc hypothesis when |ω| > this (rad/s); below it the arc is
            within the line's occupancy over the horizon and within the estimate's noise.
        max_turn_rad: the arc rolls out after this much turn (rad) and continues straight (default π: a
            reversal at most, not circles over a long horizon); None: constant turn rate over the whole horizon.
        fan_step_rad: None: no fan. Else the turn (rad) between two roll-outs of the fan (needs ``max_turn_rad``),
            for each turning intruder whose |ω| also exceeds :data:`MIN_TURN_RATE_RPS` (below it the roll-outs lie
            within the line's and the arc's discs: the arc departs from the line by about 0.5 ω V t²).
        fan_window_s: the fan's roll-outs are their own tracks up to this time from now (s), the arc after it
            (required with a fan).

    Returns:
        :class:`Hypotheses` (unpacks as ``tracks_m, intruder, turning``): M = K lines (hypothesis k is intruder
        k's line) followed by the arcs of the turning intruders in intruder order, then (with a fan) each turning
        intruder's roll-outs in intruder order; ``tracks_m`` is (L, M, 2).

    Raises:
        ValueError: for inconsistent shapes, a negative ``min_turn_rps``, or a fan step that is not positive, has
            no ``max_turn_rad`` or no finite ``fan_window_s`` >= 0.
    """
    if not min_turn_rps >= 0:
        raise ValueError(f"min_turn_rps must be >= 0, got {min_turn_rps!r}")
    if fan_step_rad is not None and not (fan_step_rad > 0 and max_turn_rad is not None):
        raise ValueError(f"fan_step_rad must be > 0 with a max_turn_rad, got {fan_step_rad!r}, {max_turn_rad!r}")
    if fan_step_rad is not None and not (fan_window_s is not None and math.isfinite(fan_window_s)
                                         and fan_window_s >= 0):
        raise ValueError(f"fan_window_s must be a finite number >= 0, got {fan_window_s!r}")
    p = np.asarray(pos_m, dtype=float).reshape(-1, 2)
    v = np.asarray(vel_mps, dtype=float).reshape(-1, 2)
    w = np.asarray(turn_rate_rps, dtype=float).reshape(-1)
    k = len(p)
    if not (v.shape == p.shape and w.shape == (k,)):
        raise ValueError(f"pos_m {p.shape}, vel_mps {v.shape} must be (K, 2) and turn_rate_rps {w.shape} (K,)")
    turning = np.flatnonzero(np.abs(w) > min_turn_rps)
    owner = np.concatenate([np.arange(k), turning]).astype(int)
    rates = np.concatenate([np.zeros(k), w[turning]])
    tracks = predict_tracks(p[owner], v[owner], rates, times_s, max_turn_rad)
    n_fan = 0 if fan_step_rad is None or max_turn_rad is None else max(
        0, math.ceil(max_turn_rad / fan_step_rad - 1e-9) - 1)   # the last roll-out short of the arc's own
    fanned = turning[np.abs(w[turning]) > MIN_TURN_RATE_RPS]      # below it the roll-outs are the line's and arc's
    if n_fan and fanned.size:
        late = np.asarray(times_s, dtype=float).reshape(-1) > fan_window_s
        fan_of = np.repeat(fanned, n_fan)                                # each turning intruder's n_fan roll-outs
        turns = np.tile(np.arange(1, n_fan + 1) * fan_step_rad, len(fanned))
        fan = predict_tracks(p[fan_of], v[fan_of], w[fan_of], times_s, turns)
        arcs = k + np.searchsorted(turning, fanned)                       # the arcs' columns
        fan[late] = np.repeat(tracks[late][:, arcs], n_fan, axis=1)       # beyond the window: the arc itself
        tracks = np.concatenate([tracks, fan], axis=1)
        owner = np.concatenate([owner, fan_of]).astype(int)
    return Hypotheses(tracks_m=tracks, intruder=owner, turning=np.arange(len(owner)) >= k)
