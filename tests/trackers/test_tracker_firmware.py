"""The reference firmware sketch (devices/line/firmware) speaks the protocol the parser reads."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from puppet.devices.base import Chunk
from puppet.devices.trackers.line import LineParser

SOURCE = Path(__file__).resolve().parents[2] / "devices" / "line" / "firmware" / "puppet_tracker.c"


@pytest.fixture(scope="module")
def firmware(tmp_path_factory):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        if os.environ.get("CI"):
            pytest.fail("a C compiler is needed to check the reference firmware")
        pytest.skip("no C compiler")
    exe = tmp_path_factory.mktemp("fw") / "puppet_tracker"
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-DPUPPET_HOST", "-o", str(exe),
                    str(SOURCE), "-lm"], check=True, capture_output=True)
    return exe


def test_firmware_output_parses_exactly(firmware):
    start_us = 2**32 - 50_000  # the board's clock wraps during the run
    out = subprocess.run([str(firmware), "500", str(start_us)], check=True, capture_output=True).stdout
    parser = LineParser()
    samples = parser.feed(Chunk(0.0, out))
    assert parser.banner == "puppet_tracker 1"
    assert len(samples) == 500
    assert parser.stats.skipped == 0 and parser.stats.dropped == 0
    assert [s.extra["seq"] for s in samples] == list(range(500))
    dt = np.diff([s.device_t for s in samples])
    np.testing.assert_allclose(dt, 1 / 240, atol=2e-6)  # steady across the u32 wrap
    # Positions follow the sketch's simulated circle, to its 0.01 mm resolution.
    t = (start_us + 4166 * (np.arange(500) + 1)) % 2**32 / 1e6
    a = 2 * np.pi * 0.5 * t
    want = np.stack([300 + 200 * np.cos(a), 200 * np.sin(a), -100 + 50 * np.sin(3 * a)], axis=1) / 1000
    got = np.array([s.position for s in samples])
    np.testing.assert_allclose(got, want, atol=2e-5)
    assert any(s.buttons == (0,) for s in samples) and any(s.buttons == () for s in samples)
    assert out.count(b"\r\n") == 501
