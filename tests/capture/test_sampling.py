"""The one interpolation of recorded samples (takes/sampling.py) against the numpy formula it replaced.

The reference below is the element-wise numpy code that sampled tracks before the
compiled pass (searchsorted, weights, gaps and footfalls held); the compiled pass must
give the same floats bit for bit, for times in any order and outside the track.
"""

from __future__ import annotations

import numpy as np
import pytest

from puppet.errors import PuppetError
from puppet.takes.layered import Track
from puppet.takes.sampling import held, interpolate


def _reference(t, values, times, gap_starts=(), footfalls=()):
    j = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 1)
    k = np.minimum(j + 1, len(t) - 1)
    span = t[k] - t[j]
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(span > 0, (times - t[j]) / np.where(span > 0, span, 1.0), 0.0)
    w = np.clip(w, 0.0, 1.0)
    for start in gap_starts:
        w = np.where((t[j] <= start) & (t[k] > start), 0.0, w)
    for at in footfalls:
        w = np.where((t[j] < at) & (t[k] >= at), 0.0, w)
    return values[j] + w[:, None] * (values[k] - values[j])


def _track(rng, n):
    dt = rng.choice([0.0, 0.004, 0.008, 0.02, 0.5], size=n - 1, p=[0.05, 0.4, 0.4, 0.1, 0.05])
    t = np.concatenate([[rng.uniform(-1, 1)], rng.uniform(-1, 1) + np.cumsum(dt)])  # repeated times too
    t.sort()
    return t, rng.normal(size=(n, 3))


@pytest.mark.parametrize("seed", range(12))
def test_the_compiled_pass_is_the_numpy_formula_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 400))
    t, values = _track(rng, n)
    lo, hi = t[0] - 0.3, t[-1] + 0.3
    frames = np.linspace(lo, hi, int(rng.integers(1, 2000)))
    scattered = rng.uniform(lo, hi, 500)
    exact = t[rng.integers(0, n, 50)]  # on samples, and on repeated ones
    special = np.array([np.inf, -np.inf, np.nan, t[0], t[-1], lo, hi])
    gaps = list(t[rng.integers(0, n, 3)] + rng.choice([0.0, 1e-4], 3)) if rng.random() < 0.7 else []
    falls = list(t[rng.integers(0, n, 2)] + rng.choice([0.0, 1e-4], 2)) if rng.random() < 0.5 else []
    for times in (frames, scattered, frames[::-1], exact, special, np.concatenate([frames, scattered, special])):
        got = interpolate(t, values, times, held(t, gaps, falls))
        np.testing.assert_array_equal(got, _reference(t, values, times, gaps, falls))


def test_gaps_and_footfalls_hold_the_sample_before_them():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    values = np.array([[0.0], [10.0], [20.0], [30.0]])
    hold = held(t, gap_starts=[1.0], footfalls=[2.5])
    np.testing.assert_array_equal(hold, [False, True, True, False])
    np.testing.assert_array_equal(interpolate(t, values, [0.5, 1.5, 2.25, 2.75, 9.0, -1.0], hold)[:, 0],
                                  [5.0, 10.0, 20.0, 20.0, 30.0, 0.0])
    assert held(t) is None


def test_a_track_fills_the_array_it_is_given():
    rng = np.random.default_rng(3)
    t, values = _track(rng, 50)
    tr = Track("arm", t, values, gaps=[(t[10], t[20])], stances=[(t[30] + 1e-3, True)])
    times = np.linspace(t[0], t[-1], 333)
    out = np.full((333, 3), np.nan)
    assert tr.sample_at(times, out=out) is out
    np.testing.assert_array_equal(out, _reference(t, values, times, [t[10]], [t[30] + 1e-3]))
    with pytest.raises(ValueError, match=r"out: must be a C-contiguous float64 array of shape \(333, 3\)"):
        tr.sample_at(times, out=np.empty((333, 4)))
    with pytest.raises(PuppetError, match="track 'arm' has no samples"):
        Track("arm", np.zeros(0), np.zeros((0, 3))).sample_at(times)
