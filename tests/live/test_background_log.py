"""The device log's writer thread: batched writes, a bounded backlog, and nothing lost.

The stalled disk is a real one as far as the writer can tell: the log is a FIFO whose
reader stops reading, so the writer's ``write`` blocks in the kernel once the pipe's
buffer is full, exactly as it would on a disk that stops taking data.
"""

from __future__ import annotations

import os
import threading
import time

import pytest

from puppet.devices.base import Chunk
from puppet.devices.devlog import LogReader, LogWriter
from puppet.session.devlogs import BackgroundLog

HEADER = {"device": "tracker", "protocol": "line", "model": "line-protocol tracker"}


def chunks(n, size=16):
    return [Chunk(10.0 + i / 240, bytes([i % 251]) * size, {"i": i} if i % 97 == 0 else None) for i in range(n)]


def wait_until(predicate, what, limit=30.0):
    """Poll ``predicate`` (a guard against hanging, not a timing assertion)."""
    deadline = time.monotonic() + limit
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"never happened: {what}")
        time.sleep(0.005)


@pytest.mark.parametrize("name", ["a.jsonl", "a.jsonl.gz"])
def test_write_many_writes_the_same_log_as_one_write_per_chunk(tmp_path, name):
    one, many = tmp_path / "one", tmp_path / "many"
    one.mkdir(), many.mkdir()
    header = dict(HEADER, started="2026-12-21T00:00:00+00:00")
    with LogWriter(one / name, header) as log:
        for chunk in chunks(300):
            log.write(chunk)
    with LogWriter(many / name, header) as log:
        cs = chunks(300)
        log.write_many(cs[:1])
        log.write_many(cs[1:200])
        log.write_many([])
        log.write_many(cs[200:])
        assert log.count == 300
    assert (one / name).read_bytes() == (many / name).read_bytes()


def test_write_many_names_sidecar_payloads_in_order(tmp_path):
    path = tmp_path / "cam.jsonl"
    with LogWriter(path, dict(HEADER, device="depthcam"), sidecar=True) as log:
        log.write_many(chunks(3, size=1000))
        log.write(chunks(4, size=1000)[3])
    got = LogReader(path).chunks()
    assert [c.data for c in got] == [c.data for c in chunks(4, size=1000)]


def test_a_stalled_disk_bounds_the_backlog_and_loses_nothing(tmp_path):
    fifo = tmp_path / "stalled.jsonl"
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # so the writer's open does not wait
    background = BackgroundLog(LogWriter(fifo, HEADER, t0=10.0), max_chunks=8)
    sent = chunks(2000, size=512)  # ~2 MB of hex: far more than a pipe's buffer
    produced = []

    def device():
        for chunk in sent:
            background.write(chunk)
            produced.append(chunk)

    producer = threading.Thread(target=device, daemon=True)
    producer.start()
    # Nothing reads the pipe: the writer thread blocks in write(), and the device then
    # waits on the full backlog instead of queueing without end.
    wait_until(lambda: background.backlog == 8, "the backlog filled up")
    assert producer.is_alive()
    assert len(produced) < len(sent)
    assert background.backlog <= 8

    data = bytearray()

    def drain():
        while True:
            try:
                part = os.read(reader, 1 << 16)
            except BlockingIOError:
                if not producer.is_alive() and closed.is_set():
                    return
                time.sleep(0.001)
                continue
            if not part and closed.is_set():
                return
            data.extend(part)

    closed = threading.Event()
    draining = threading.Thread(target=drain, daemon=True)
    draining.start()
    producer.join(30)
    assert not producer.is_alive() and len(produced) == len(sent)
    background.close()
    closed.set()
    draining.join(30)
    os.close(reader)

    copy = tmp_path / "copy.jsonl"
    copy.write_bytes(bytes(data))
    got = LogReader(copy).chunks()
    assert [c.data for c in got] == [c.data for c in sent]
    assert [c.meta for c in got] == [c.meta for c in sent]


def test_a_failed_writer_never_leaves_the_device_waiting(tmp_path):
    path = tmp_path / "a.jsonl"
    writer = LogWriter(path, HEADER)
    writer.close()  # every write now fails (ValueError: closed)
    background = BackgroundLog(writer, max_chunks=4)
    for chunk in chunks(100):  # more than the backlog: the thread still takes them all
        background.write(chunk)
    with pytest.raises(ValueError, match="closed"):
        background.close()
    assert isinstance(background.error, ValueError)
