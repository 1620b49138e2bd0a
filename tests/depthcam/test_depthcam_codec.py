"""16-bit PNG payloads of depth frames: exact round trips, readable by other tools."""

from __future__ import annotations

import io

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from puppet.devices.depthcam.codec import decode_png16, encode_png16
from puppet.errors import PuppetError


@settings(max_examples=40, deadline=None)
@given(arrays(np.uint16, st.tuples(st.integers(1, 40), st.integers(1, 40))), st.integers(0, 9))
def test_round_trip_is_exact(depth, level):
    data = encode_png16(depth, level)
    # a copy of the bytes really is decoded (the just-encoded object is memoized)
    assert np.array_equal(decode_png16(bytes(bytearray(data))), depth)
    again = decode_png16(data)
    assert np.array_equal(again, depth) and not again.flags.writeable


def test_frames_are_standard_pngs(frames):
    from PIL import Image

    depth = frames[0][0]
    image = Image.open(io.BytesIO(encode_png16(depth)))
    assert image.size == (640, 400) and image.mode.startswith("I;16")
    assert np.array_equal(np.asarray(image).astype(np.uint16), depth)


@pytest.mark.parametrize("optimize", [False, True])
def test_reads_pngs_written_by_pillow(optimize):
    from PIL import Image

    rng = np.random.default_rng(0)
    depth = (rng.integers(0, 3000, (37, 53)) + np.arange(53) * 20).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(depth).save(buf, format="PNG", optimize=optimize)
    assert np.array_equal(decode_png16(buf.getvalue()), depth)


def test_damaged_payloads_raise_one_line_errors(frames):
    data = encode_png16(frames[0][0])
    with pytest.raises(PuppetError, match="not a PNG"):
        decode_png16(b"hello")
    with pytest.raises(PuppetError, match="frame 7"):
        decode_png16(data[: len(data) // 2], "frame 7")
    with pytest.raises(PuppetError):
        decode_png16(data[:40] + bytes(200) + data[240:])
    with pytest.raises(PuppetError, match="uint16"):
        encode_png16(np.zeros((4, 4), np.float32))


def test_recorded_frames_are_small(recording):
    folder = recording.with_name("wave.d")
    sizes = [p.stat().st_size for p in folder.iterdir()]
    assert len(sizes) >= 40
    assert sum(sizes) < 5_000_000  # the shipped recording stays a few MB
