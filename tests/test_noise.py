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


def _one_interval_at_a_time(spec, seed, ts):
    """The noise as first written: each new hold interval draws the skipped intervals and its own, (n, 4) rows at
    once, its value the last row (the reference the drawn-ahead buffer must reproduce to the bit)."""
    rng, std = np.random.default_rng(seed), np.array([math.radians(spec.roll_std_deg), math.radians(spec.yaw_std_deg),
                                                      spec.position_std_m, spec.position_std_m])
    k, value, out = -1, (0.0, 0.0, 0.0, 0.0), []
    for t in ts:
        i = int(math.floor(t / spec.sample_time_s + 1e-9))
        if i > k:
            value = tuple(float(v) for v in rng.standard_normal((i - k, 4))[-1] * std)
            k = i
        out.append(value)
    return np.array(out)


@pytest.mark.parametrize("ts", [np.arange(3000) * 0.02, np.arange(0, 300, 0.7), np.array([0.0, 0.05, 7.3, 7.31, 9e3]),
                                np.array([1.0, 6600.0, 6600.05, 6607.0])],
                         ids=["50Hz", "sparse", "gaps", "past-the-chunk"])
def test_the_drawn_ahead_values_are_the_one_interval_at_a_time_values(ts):
    np.testing.assert_array_equal(series(SPEC, 21, ts), _one_interval_at_a_time(SPEC, 21, ts))


def _read(table, t):
    """A time's value read from :meth:`SensorNoise.table` as the compiled ticks read it."""
    enabled, T, k, value, buf, b0 = table
    i = int(math.floor(t / T + 1e-9))
    return tuple(buf[i - b0]) if enabled and i > k else value


def test_the_table_gives_what_sample_will_and_takes_nothing():
    ts = np.arange(2000) * 0.02
    want = _one_interval_at_a_time(SPEC, 8, ts)
    n = SensorNoise(SPEC, np.random.default_rng(8))
    k = 0
    for seg in [1, 4, 49, 4, 1, 300, 49, 4, 90, 7, 1491]:   # segments of the loop's compiled ticks, and a long one
        a, b = k, min(k + seg, len(ts))
        for _ in range(2):   # twice: nothing was taken
            table = n.table(ts[b - 1])
            np.testing.assert_array_equal([_read(table, t) for t in ts[a:b]], want[a:b])
        n.sample(ts[b - 1])                                          # what the loop samples after the segment
        k = b
    assert k == len(ts)
    disabled = SensorNoise(NoiseSpec(enabled=False), np.random.default_rng(8))
    assert all(_read(disabled.table(t), t) == (0.0, 0.0, 0.0, 0.0) for t in ts[:10])
