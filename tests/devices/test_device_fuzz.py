"""Property tests: the parser never raises on any bytes, and logs round-trip any chunks."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.devices.base import Chunk
from puppet.devices.devlog import LogReader, LogWriter
from puppet.devices.spacemouse import SpaceMouseParser


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=20), max_size=30))
def test_parser_never_raises_and_accounts_for_every_report(reports):
    p = SpaceMouseParser()
    produced = 0
    for i, data in enumerate(reports):
        samples = p.feed(Chunk(i * 0.008, data))
        produced += len(samples)
        for s in samples:
            assert s.axes.shape == (6,) and np.all(np.abs(s.axes) <= 1.0)
            assert all(isinstance(b, int) and b >= 0 for b in s.buttons)
    battery = sum(1 for d in reports if len(d) >= 2 and d[0] == 0x17)
    assert produced + p.stats.skipped + battery == len(reports)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0, 10, allow_nan=False), st.binary(max_size=64)), max_size=40),
    st.sampled_from([".jsonl", ".jsonl.gz"]),
)
def test_logs_round_trip_any_chunks(tmp_path_factory, items, suffix):
    path = tmp_path_factory.mktemp("log") / f"x{suffix}"
    times = np.cumsum([t for t, _ in items]) if items else []
    with LogWriter(path, {"device": "spacemouse"}, t0=0.0) as log:
        for t, (_, data) in zip(times, items, strict=True):
            log.write(Chunk(float(t), data))
    got = list(LogReader(path))
    assert [c.data for c in got] == [d for _, d in items]
    np.testing.assert_allclose([c.t for c in got], times, atol=1e-6)
