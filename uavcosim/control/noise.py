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
            # draw every skipped interval too, so the value depends on the index only, not on the call pattern
            n = k - self._k
            while n > _CHUNK:  # skip long gaps in bounded memory
                self._rng.standard_normal((_CHUNK, 4))
                n -= _CHUNK
            z = self._rng.standard_normal((n, 4))[-1]
            self._value = tuple(float(v) for v in z * self._std)
            self._k = k
        return self._value
