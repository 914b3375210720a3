"""Band-limited white noise (Sec. 5.1): seeded, zero-order held, zero when disabled, std as specified."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavcosim.control.noise import NoiseError, SensorNoise
from uavcosim.scenario import NoiseSpec

SPEC = NoiseSpec(enabled=True, roll_std_deg=0.5, yaw_std_deg=0.2, position_std_m=2.0, sample_time_s=0.1)


def series(spec, seed, ts):
    n = SensorNoise(spec, np.random.default_rng(seed))
    return np.array([n.sample(t) for t in ts])


def test_deterministic_for_a_seed():
    ts = np.arange(0, 20, 0.02)
    a, b = series(SPEC, 3, ts), series(SPEC, 3, ts)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, series(SPEC, 4, ts))


def test_held_over_sample_time():
    ts = np.arange(1000) * 0.02   # 5 control ticks per 0.1 s hold
    a = series(SPEC, 1, ts)
    blocks = a.reshape(-1, 5, 4)
    assert np.all(blocks == blocks[:, :1, :])            # constant inside each hold interval
    assert np.all(np.any(blocks[1:, 0] != blocks[:-1, 0], axis=1))   # a new sample every interval


def test_independent_of_call_pattern():
    """Sampling at 50 Hz or 10 Hz gives the same values at common times (value depends on the hold index only)."""
    fast = series(SPEC, 9, np.arange(500) * 0.02)
    slow = series(SPEC, 9, np.arange(100) * 0.1)
    np.testing.assert_array_equal(fast[::5], slow)
    sparse = series(SPEC, 9, np.arange(0, 100, 7) * 0.1)
    np.testing.assert_array_equal(sparse, slow[::7])


def test_zero_when_disabled_and_rng_untouched():
    rng = np.random.default_rng(5)
    n = SensorNoise(NoiseSpec(enabled=False), rng)
    assert all(n.sample(t) == (0.0, 0.0, 0.0, 0.0) for t in np.arange(0, 5, 0.02))
    assert rng.random() == np.random.default_rng(5).random()


def test_std_close_to_spec():
    a = series(SPEC, 11, np.arange(20000) * 0.1)
    std = a.std(axis=0)
    expect = np.array([math.radians(0.5), math.radians(0.2), 2.0, 2.0])
    np.testing.assert_allclose(std, expect, rtol=0.03)
    assert np.all(np.abs(a.mean(axis=0)) < 4 * expect / math.sqrt(20000))
    c = np.corrcoef(a.T)
    assert np.all(np.abs(c[np.triu_indices(4, 1)]) < 0.03)   # independent channels


def test_time_backwards_rejected():
    n = SensorNoise(SPEC, np.random.default_rng(0))
    n.sample(1.0)
    with pytest.raises(NoiseError):
        n.sample(0.5)


def test_bad_spec():
    with pytest.raises(NoiseError):
        SensorNoise(NoiseSpec(sample_time_s=0.0), np.random.default_rng(0))
