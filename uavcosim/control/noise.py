"""Band-limited white noise on the measured roll, yaw and position channels (paper Sec. 5.1).

As Simulink's *Band-Limited White Noise* block: independent Gaussian samples drawn every
``spec.sample_time_s`` and held constant in between (zero-order hold), so the noise is white up to about
1 / (2 sample_time_s) Hz and each channel has the standard deviation given in :class:`NoiseSpec`
(``roll_std_deg``, ``yaw_std_deg``, ``position_std_m`` for each of x and y).

The generator is passed in (one ``numpy.random.Generator`` per run, built from the scenario's seed), never
global; the samples depend only on the seed and on the hold index floor(t / sample_time_s), not on how
often :meth:`SensorNoise.sample` is called, so changing the control rate does not change the noise.
"""

from __future__ import annotations

import math

import numpy as np

from uavcosim.errors import NoiseError
from uavcosim.scenario import NoiseSpec

__all__ = ["SensorNoise", "NoiseError"]

_CHUNK = 65536
_AHEAD = 64
"""Hold intervals drawn ahead of need at a time (:meth:`SensorNoise._cover`)."""


class SensorNoise:
    """Zero-order-held Gaussian noise ``(d_roll_rad, d_yaw_rad, d_x_m, d_y_m)``; zeros when disabled.

    Args:
        spec: the scenario's noise settings (standard deviations, sample time, enabled).
        rng: the run's generator (never a global one).

    Raises:
        NoiseError: a non-positive sample time or a negative / non-finite standard deviation.
    """

    def __init__(self, spec: NoiseSpec, rng: np.random.Generator):
        if not (math.isfinite(spec.sample_time_s) and spec.sample_time_s > 0):
            raise NoiseError(f"noise.sample_time_s must be > 0, got {spec.sample_time_s!r}")
        for name in ("roll_std_deg", "yaw_std_deg", "position_std_m"):
            v = getattr(spec, name)
            if not (math.isfinite(v) and v >= 0):
                raise NoiseError(f"noise.{name} must be >= 0, got {v!r}")
        self.spec = spec
        self._rng = rng
        self._std = np.array([math.radians(spec.roll_std_deg), math.radians(spec.yaw_std_deg),
                              spec.position_std_m, spec.position_std_m])
        self._k = -1
        self._value = (0.0, 0.0, 0.0, 0.0)
        self._buf = np.zeros((0, 4))   # values of the hold intervals [_b0, _b1), drawn ahead of need
        self._rows: list[list[float]] = []
        self._b0 = self._b1 = 0

    def hold_index(self, t_s: float) -> int:
        """Index of the hold interval containing ``t_s`` (robust to t = k * dt rounding just below k * T)."""
        return int(math.floor(t_s / self.spec.sample_time_s + 1e-9))

    def sample(self, t_s: float) -> tuple[float, float, float, float]:
        """Noise at time ``t_s``.

        Args:
            t_s: time (s), finite, >= 0 and non-decreasing across calls.

        Returns:
            (roll rad, yaw rad, x m, y m), held over each ``spec.sample_time_s``; zeros when disabled.

        Raises:
            NoiseError: a non-finite or negative time, or a time before the last sample's hold interval.
        """
        if not self.spec.enabled:
            return (0.0, 0.0, 0.0, 0.0)
        if not math.isfinite(t_s) or t_s < 0:
            raise NoiseError(f"noise: time must be finite and >= 0, got {t_s!r}")
        k = self.hold_index(t_s)
        if k < self._k:
            raise NoiseError(f"noise: time went backwards (t={t_s!r} s is before hold interval {self._k})")
        if k > self._k:
            self._cover(k)
            self._value = tuple(self._rows[k - self._b0])
            self._k = k
        return self._value

    def _cover(self, hi: int) -> None:
        """Draw ahead so that the buffer holds the values of every hold interval from the next one to ``hi``.

        Interval m's value is row m of the generator's stream of (4,) standard normal rows, times the standard
        deviations, however the rows are drawn: every skipped interval is drawn too (in bounded chunks), so that
        the value depends on the index only, not on the call pattern. Drawing :data:`_AHEAD` intervals at a time
        only moves the generator sooner (it is this object's alone)."""
        if hi < self._b1:
            return
        lo = self._k + 1
        rng = self._rng
        if lo >= self._b1:   # none of the buffered values is needed any more
            skip = lo - self._b1
            while skip > _CHUNK:   # skip long gaps in bounded memory
                rng.standard_normal((_CHUNK, 4))
                skip -= _CHUNK
            self._buf = rng.standard_normal((skip + hi - lo + 1 + _AHEAD, 4))[skip:] * self._std
        else:                 # keep the values from lo on, draw the rest
            more = rng.standard_normal((hi - self._b1 + 1 + _AHEAD, 4)) * self._std
            self._buf = np.concatenate([self._buf[lo - self._b0:], more])
        self._b0 = lo
        self._b1 = lo + len(self._buf)
        self._rows = self._buf.tolist()

    def table(self, t_last_s: float) -> tuple[bool, float, int, tuple[float, ...], np.ndarray, int] | None:
        """What :meth:`sample` reads up to ``t_last_s``, for the loop's compiled ticks, which sample with the same
        arithmetic: ``(enabled, sample_time_s, current interval, its value, values of the intervals from the next
        one through that of t_last_s and on, their first interval)``. What later calls of :meth:`sample` return is
        unchanged (the compiled ticks then :meth:`sample` the last tick they flew, as the tick-by-tick loop does).

        Args:
            t_last_s: the last time (s) the caller will read, finite and >= 0.

        Returns:
            The tuple above (a disabled noise has an empty table: its value is zeros), or None for a subclass with
            its own :meth:`sample`.
        """
        if type(self).sample is not SensorNoise.sample:
            return None
        if not self.spec.enabled:
            return False, self.spec.sample_time_s, self._k, self._value, self._buf, self._b0
        hi = self.hold_index(t_last_s)
        if hi > self._k:
            self._cover(hi)
        return True, self.spec.sample_time_s, self._k, self._value, self._buf, self._b0
