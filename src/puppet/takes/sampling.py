"""A track's values at any times: linear between its samples, held across gaps and footfalls and at its ends.

The one interpolation of recorded samples: a plain take's handles and placements
(:meth:`puppet.takes.Take.sample_at`) and a layered take's tracks
(:meth:`puppet.takes.layered.Track.sample_at`, ``placements_at``). A take's frames are
evaluated at its fastest track's rate, so sampling three tracks of a 10-minute take is
216,000 interpolations at every redraw of the viewer's take view: one compiled pass
(:func:`_interpolate`) instead of a dozen take-sized numpy temporaries per track.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from ..engine.jit import kernel


def held(t: np.ndarray, gap_starts: Iterable[float] = (), footfalls: Iterable[float] = ()) -> np.ndarray | None:
    """Which intervals hold their first sample, (n,) bool, or None for none; ``t`` (n,) sample times.

    Interval ``j`` runs from sample ``j`` to ``min(j + 1, n − 1)``. It holds sample ``j``'s
    value (no sliding towards the next) when a device gap starts in it — ``t[j] <= start <
    t[j + 1]``: the device was gone, and the handle stayed where it was live — or when a
    footfall falls in it — ``t[j] < at <= t[j + 1]``: the planted handle jumped to the other
    foot there.
    """
    starts = np.asarray(list(gap_starts), dtype=np.float64)
    falls = np.asarray(list(footfalls), dtype=np.float64)
    if not starts.size and not falls.size:
        return None
    n = len(t)
    out = np.zeros(n, dtype=np.bool_)
    # The one interval of each: the last sample at or before a gap's start (before a footfall).
    for j in (np.searchsorted(t, starts, side="right") - 1, np.searchsorted(t, falls, side="left") - 1):
        out[j[(j >= 0) & (j < n - 1)]] = True
    return out


def interpolate(t: np.ndarray, values: np.ndarray, times: ArrayLike, hold: np.ndarray | None = None,
                out: np.ndarray | None = None) -> np.ndarray:
    """``values`` (n, c) sampled at ``t`` (n,) seconds, at ``times`` (N,) seconds → (N, c).

    With j the last sample at or before a time (the first before the first sample) and
    k = min(j + 1, n − 1): ``values[j] + w (values[k] − values[j])``, w = (time − t[j]) /
    (t[k] − t[j]) clipped to [0, 1] (0 where t[k] = t[j], and where ``hold[j]``,
    :func:`held`). So a time before the first sample gets the first, after the last the
    last. Times in any order (ascending ones, a take's frames, are found in one walk).
    ``out`` (N, c) C-contiguous float64, if given, is filled and returned.
    """
    at = np.ascontiguousarray(times, dtype=np.float64).reshape(-1)
    v = np.ascontiguousarray(values, dtype=np.float64)
    ts = np.ascontiguousarray(t, dtype=np.float64)
    if ts.size == 0:
        raise ValueError("interpolate: no samples")
    if out is None:
        out = np.empty((at.size, v.shape[1]))
    elif out.shape != (at.size, v.shape[1]) or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f"out: must be a C-contiguous float64 array of shape {(at.size, v.shape[1])}")
    _interpolate(ts, v, at, np.zeros(0, dtype=np.bool_) if hold is None else hold, out)
    return out


@kernel()
def _bisect(t: np.ndarray, x: float, lo: int, hi: int) -> int:  # pragma: no cover - compiled
    """The last ``i`` in [lo, hi) with ``t[i] <= x``, given t[lo] <= x < t[hi] (lo −1 / hi n: past the ends)."""
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if t[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@kernel()
def _interpolate(t: np.ndarray, values: np.ndarray, times: np.ndarray, hold: np.ndarray,
                 out: np.ndarray) -> None:  # pragma: no cover - compiled
    n = t.shape[0]
    holds = hold.shape[0] > 0
    j = 0
    for i in range(times.shape[0]):
        x = times[i]
        if x != x:
            j = n - 1  # NaN: numpy's searchsorted puts it after every sample
        elif x >= t[j]:
            # Forward from the last time's sample: gallop, then bisect (t[lo] <= x < t[hi]).
            lo, step = j, 1
            while lo + step < n and t[lo + step] <= x:
                lo += step
                step *= 2
            j = _bisect(t, x, lo, min(lo + step, n))
        else:
            # Before the last time's sample: bisect below it (lo = -1: before the first).
            j = max(_bisect(t, x, -1, j), 0)
        k = min(j + 1, n - 1)
        span = t[k] - t[j]
        w = (x - t[j]) / span if span > 0 else 0.0
        if w < 0.0:
            w = 0.0
        elif w > 1.0:
            w = 1.0
        if holds and hold[j]:
            w = 0.0
        for c in range(values.shape[1]):
            out[i, c] = values[j, c] + w * (values[k, c] - values[j, c])
