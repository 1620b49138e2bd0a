"""A long live session: 30 simulated minutes of a 240 Hz tracker, in accelerated time.

The tracker is a ``$PT`` line-protocol board (240 Hz) behind a live transport whose
clock is simulated: each read returns the next line at once, stamped 1/240 s after
the previous one. The session records all the way, through a cable pulled and
pushed back in (the lines the board sends meanwhile are lost) and a disk that fills
up for a while (``/dev/full`` under the take's file descriptor). Memory must stay
flat, the take must hold every sample that arrived (plus held samples inside the
gap), and the take must replay and export.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import gc
import math
import os
import time
from types import SimpleNamespace

import numpy as np
import pytest

from live.helpers_live import default_config
from puppet import rigs
from puppet.cli import main
from puppet.devices import registry
from puppet.devices.base import Chunk, Device, DeviceInfo, Transport
from puppet.devices.trackers import line
from puppet.session import LiveSession
from puppet.takes import Take

RATE = 240.0
MINUTES = float(os.environ.get("PUPPET_LONG_SESSION_MINUTES", 30))  # a shorter run for trying it out
SAMPLES = int(MINUTES * 60 * RATE)  # 432,000 lines sent (or lost while unplugged)
UNPLUG_AT = SAMPLES // 3
UNPLUGGED_LINES = int(2 * RATE)  # 2 simulated seconds of lines lost with the cable
DISK_FULL_AT = 2 * SAMPLES // 3
DISK_FULL_FOR = 5000  # samples recorded while every write fails with ENOSPC


try:
    _malloc_trim = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
except (OSError, AttributeError):  # not glibc: RSS then includes memory the allocator keeps
    _malloc_trim = None


def rss_mb() -> float:
    """Resident memory, MB, of what is live: freed memory the allocator kept is handed back first.

    glibc keeps freed blocks in per-thread arenas, and in a process that has run a whole
    test suite first (RSS near 1 GB) how much it keeps varies from run to run by more than
    the limit below. Objects still referenced (a growing queue, a leak) stay counted.
    """
    gc.collect()
    if _malloc_trim is not None:
        _malloc_trim(0)
    with open("/proc/self/status") as f:
        for row in f:
            if row.startswith("VmRSS:"):
                return int(row.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


class SimulatedBoard(Transport):
    """A 240 Hz ``$PT`` board on a live port, on a simulated clock (accelerated time)."""

    finite = False

    def __init__(self):
        self.header = None
        self.seq = 0  # the board's sample counter: every line it produced
        # Lines that reached the host: a count, not a list of their numbers (432,000 ints
        # in a list are ~25 MB of the very RSS this test watches).
        self.sent = 0
        self.opened = False
        self.unplugged_until = None
        self.t0 = None  # the host clock at the first line (the board starts streaming then)

    def open(self) -> None:
        if self.unplugged_until is not None and time.monotonic() < self.unplugged_until:
            raise OSError(errno.ENODEV, "No such device")
        if self.unplugged_until is not None and self.seq == UNPLUG_AT:
            self.seq += UNPLUGGED_LINES  # the board went on sampling while the cable was out
        self.opened = True

    def read(self, timeout: float):
        if not self.opened:
            raise OSError(errno.EBADF, "not open")
        if self.seq == UNPLUG_AT and self.unplugged_until is None:
            self.opened = False
            self.unplugged_until = time.monotonic() + 0.3
            raise OSError(errno.ENODEV, "No such device")
        if self.seq >= SAMPLES:
            time.sleep(min(timeout, 0.001))
            return None
        if self.t0 is None:
            self.t0 = time.monotonic()
        k = self.seq
        t = k / RATE
        pos_mm = (300 * math.sin(t * 0.7), 1000 + 200 * math.sin(t * 1.3), 350 + 150 * math.cos(t * 0.4))
        data = line.encode_line(k, int(t * 1e6), pos_mm)
        self.seq += 1
        self.sent += 1
        return Chunk(self.t0 + t, data)

    def close(self) -> None:
        self.opened = False


@pytest.fixture(scope="module")
def long_session(tmp_path_factory):
    """The 30-minute session, run once for the tests below."""
    return run_session(tmp_path_factory.mktemp("long"))


def run_session(tmp_path):
    """Run the session, recording into ``tmp_path``; what the tests check (RSS samples: (lines, MB))."""
    board = SimulatedBoard()
    parser = registry.driver("tracker").parser_for({"protocol": "line"}, {})
    info = DeviceInfo(kind="tracker", spec="tracker:/dev/ttyACM-sim?protocol=line", model="line-protocol tracker",
                      path="/dev/ttyACM-sim", protocol="line")
    device = Device(info, board, parser, retry_interval=0.05)
    device.open()
    messages = []
    session = LiveSession(device, rigs.load("wave"), config=default_config(), on_message=messages.append)
    path = session.start_recording(tmp_path / "long.take.jsonl")

    rss = []
    full = saved = None
    while board.seq < SAMPLES:
        session.step(0.0)
        n = board.sent
        if n and n % (SAMPLES // 40) == 0 and (not rss or rss[-1][0] != n):
            rss.append((n, rss_mb()))
        if full is None and n == DISK_FULL_AT - UNPLUGGED_LINES:
            writer = session.writer
            writer.flush()
            saved = os.dup(writer.fileno())
            full = os.open("/dev/full", os.O_WRONLY)
            os.dup2(full, writer.fileno())
        if full is not None and saved is not None and n == DISK_FULL_AT - UNPLUGGED_LINES + DISK_FULL_FOR:
            session.writer.flush()
            session.step(0.0)
            os.dup2(saved, session.writer.fileno())
            os.close(saved)
            os.close(full)
            saved = None
    for _ in range(50):
        session.step(0.0)
    session.close()
    return SimpleNamespace(board=board, parser=parser, messages=messages, path=path, rss=rss, tmp_path=tmp_path)


@pytest.mark.slow
def test_thirty_minute_session_memory_stays_flat(long_session):
    rss = long_session.rss
    # Memory: flat after the first few minutes (no per-sample growth). What may still
    # grow after SAMPLES // 7 is bounded: the latency log fills up to its 131,072 rows
    # (3 MB, 9 minutes at 240 Hz) and then keeps that size. Measured: +2.5 MB over the
    # 26 minutes after settling; 10 MB fails any growth of ~27 bytes per sample or more.
    # The raw device log's queue is bounded too (puppet.session.devlogs.BACKLOG_CHUNKS): its
    # writer thread gets few turns while this loop runs flat out, and an unbounded queue
    # grew by up to 24 MB here in a full test run.
    settled = [mb for n, mb in rss if n >= SAMPLES // 7]
    assert len(settled) >= 3, rss
    assert max(settled) - settled[0] < 10, f"RSS (lines sent, MB): {rss}"


@pytest.mark.slow
def test_thirty_minutes_at_240_hz_with_unplug_and_disk_full(long_session):
    board, parser, messages, path = long_session.board, long_session.parser, long_session.messages, long_session.path
    tmp_path = long_session.tmp_path
    assert any("device lost" in m for m in messages) and any("device back" in m for m in messages), messages
    assert any("No space left" in m for m in messages) and any("writing again" in m for m in messages), messages

    take = Take.load(path)
    assert not take.truncated
    (gap,) = take.gaps()
    inside = (take.times >= gap[0]) & (take.times < gap[1])  # the last sample before, and held ones
    sent = board.sent
    assert sent == SAMPLES - UNPLUGGED_LINES
    # Every line that arrived is a sample of the take; the only others are held ones inside the gap.
    held = len(take) - sent
    assert 0 <= held <= inside.sum()
    np.testing.assert_allclose(take.handles[inside], np.repeat(take.handles[inside][:1], inside.sum(), axis=0))
    assert parser.stats.dropped == UNPLUGGED_LINES  # the board's counter shows the lost lines
    assert take.duration == pytest.approx((SAMPLES - 1) / RATE, abs=0.05)
    assert np.all(np.diff(take.times) >= 0)

    # It replays and exports.
    assert main(["replay", str(path), "--headless", "--speed", "0", "--quiet"]) == 0
    out = tmp_path / "long.csv"
    assert main(["export", str(path), "--out", str(out), "--fps", "10", "--quiet"]) == 0
    rows = out.read_text().splitlines()
    assert len(rows) >= SAMPLES / RATE * 10
