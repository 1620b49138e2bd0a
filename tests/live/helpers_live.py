"""Shared helpers for the live-session tests: the shipped logs, a transport that gets unplugged, the two-layer
wave rig with the loop that steps a layered session, and a walking body with the device that steers it (the
fixtures are in ``conftest.py``)."""

from __future__ import annotations

import copy
import errno
import math
import time
from pathlib import Path

import numpy as np

from puppet.devices import registry
from puppet.devices.base import Chunk, Device, DeviceInfo, Parser, Sample, Transport
from puppet.devices.config import DEFAULTS
from puppet.devices.devlog import LogReader
from puppet.layers import LayeredRig
from puppet.rigs import load as load_rig

REPO = Path(__file__).resolve().parents[2]
#: The joints of the arm layer of :func:`layered_wave` (the body layer holds every other joint).
ARM = ("r_shoulder", "r_elbow", "r_wrist")
#: Raw tracker positions in, handles out: no filter, identity calibration (the defaults otherwise).
TRACKER_CONFIG = {"tracker": {"filter": {"enabled": False}}}
WAVE_LOG = REPO / "devices" / "spacemouse" / "spacenavigator-wave.jsonl"
REACH_LOG = REPO / "devices" / "spacemouse" / "wireless-reach.jsonl.gz"


def default_config() -> dict:
    """The built-in mapping settings (independent of the user's config files)."""
    return copy.deepcopy(DEFAULTS)


def expected_handles(log) -> tuple[np.ndarray, np.ndarray]:
    """Times (log seconds) and handles of every sample of ``log`` through the default mapping."""
    from puppet.devices import open as open_device
    from puppet.devices.mapping import mapping_for

    device = open_device(f"replay:{log}?speed=0")
    mapping = mapping_for(device, default_config())
    times, handles = [], []
    for sample in device:
        h = mapping.update(sample)
        if h is not None:
            times.append(sample.t)
            handles.append(np.array(h, dtype=float))
    device.close()
    return np.array(times), np.array(handles)


class UnpluggedTransport(Transport):
    """A live transport (host-clock stamps, not finite) fed from a log, unplugged once for a while.

    Chunks come every ``interval`` seconds; after ``lose_after`` chunks reading raises
    ``OSError(ENODEV)`` and reopening fails for ``lost_for`` seconds, as when a USB
    cable is pulled and pushed back in.
    """

    finite = False

    def __init__(self, log, lose_after: int, lost_for: float, interval: float = 0.002, limit: int | None = None,
                 chunks: list[bytes] | None = None):
        self.reader = LogReader(log)
        self.header = None  # a live device describes itself (no log header to inherit)
        self.chunks = list(chunks) if chunks is not None else [c.data for c in self.reader][:limit]
        self.lose_after = lose_after
        self.lost_for = lost_for
        self.interval = interval
        self.i = 0
        self.opened = False
        self.unplugged_until = None
        self.lost_once = False
        self._next = 0.0

    def open(self) -> None:
        if self.unplugged_until is not None and time.monotonic() < self.unplugged_until:
            raise OSError(errno.ENODEV, "No such device")
        self.opened = True

    def read(self, timeout: float):
        if not self.opened:
            raise OSError(errno.EBADF, "not open")
        if self.i == self.lose_after and not self.lost_once:
            self.lost_once = True
            self.opened = False
            self.unplugged_until = time.monotonic() + self.lost_for
            raise OSError(errno.ENODEV, "No such device")
        if self.i >= len(self.chunks):
            time.sleep(timeout)
            return None
        now = time.monotonic()
        wait = self._next - now
        if wait > timeout:
            time.sleep(max(timeout, 0.0))
            return None
        if wait > 0:
            time.sleep(wait)
        self._next = time.monotonic() + self.interval
        data = self.chunks[self.i]
        self.i += 1
        return Chunk(time.monotonic(), data)

    def close(self) -> None:
        self.opened = False


def unpluggable_spacemouse(log, lose_after: int, lost_for: float, **kw) -> tuple[Device, UnpluggedTransport]:
    """A real :class:`Device` with the real SpaceMouse parser over an :class:`UnpluggedTransport`."""
    transport = UnpluggedTransport(log, lose_after, lost_for, **kw)
    header = transport.reader.header
    parser = registry.driver("spacemouse").parser_for(header, {})
    info = DeviceInfo(kind="spacemouse", spec="spacemouse:/dev/hidraw-test", model="SpaceNavigator",
                      path="/dev/hidraw-test", vendor_id=0x046D, product_id=0xC626,
                      protocol=header.get("protocol", ""))
    device = Device(info, transport, parser, retry_interval=0.05)
    device.open()
    return device, transport


def layered_wave(sources=("station=1", "station=2")):
    """The wave rig as two layers, ``body`` (every joint but :data:`ARM`) and ``arm``, bound to ``sources``.

    Both hold the wave rig's keys with their handle positions halved (so a FASTRAK's positions reach them).
    """
    wave = load_rig("wave")
    lr = LayeredRig(wave.skeleton)
    body = lr.add_layer("body", [j for j in wave.skeleton.joints if j not in ARM], source=sources[0])
    arm = lr.add_layer("arm", ARM, source=sources[1])
    for layer in (body, arm):
        for key in wave.keys:
            layer.rig.set_key(key.position * 0.5, key.pose)
    return lr


def run_until(session, until, max_time=60.0) -> None:
    """Step a layered ``session`` until ``until()`` is true or ``max_time`` seconds have passed."""
    deadline = time.monotonic() + max_time
    while not until() and time.monotonic() < deadline:
        session.step(0.01)


class RealTimePath(Transport):
    """Steering positions along a path at ``rate`` Hz in real time (host-clock stamps), then the end."""

    finite = True

    def __init__(self, path, seconds=3.5, rate=120.0):
        self.path, self.seconds, self.rate = path, seconds, rate
        self.i = 0
        self.start = None

    def open(self):
        pass

    def read(self, timeout):
        now = time.monotonic()
        if self.start is None:
            self.start = now
        t = self.i / self.rate
        if t > self.seconds:
            raise EOFError
        due = self.start + t
        if due > now + timeout:
            time.sleep(max(timeout, 0.0))
            return None
        time.sleep(max(due - now, 0.0))
        self.i += 1
        return Chunk(due, np.asarray(self.path(t), dtype=np.float64).tobytes())

    def close(self):
        pass


class PositionParser(Parser):
    """The positions :class:`RealTimePath` sends, as tracker samples."""

    protocol = "test-positions"

    def feed(self, chunk):
        return [Sample(t=chunk.t, kind="tracker", position=np.frombuffer(chunk.data, dtype=np.float64).copy())]


def steering(path, **kw) -> Device:
    """An opened device steering along ``path(t) -> (x, y, z)`` metres in real time (see :class:`RealTimePath`)."""
    info = DeviceInfo(kind="tracker", spec="test:steer", model="steering path")
    return Device(info, RealTimePath(path, **kw), PositionParser()).open()


def ahead_then_left(t):
    # 1 m/s straight ahead (+Z), then a left-hand arc of radius 2 m.
    if t < 2.0:
        return (0.0, 1.0, t)
    a = (t - 2.0) / 2.0
    return (2.0 - 2.0 * math.cos(a), 1.0, 2.0 + 2.0 * math.sin(a))


def walk_and_wave() -> LayeredRig:
    """The built-in walk rig as the walking body (device 1), the wave rig's right arm on top (device 2)."""
    walk, wave = load_rig("walk"), load_rig("wave")
    lr = LayeredRig(walk.skeleton)
    body = lr.add_layer("body", None, source="device=1")
    body.rig = walk.copy()
    body.walk = True
    arm = lr.add_layer("arm", ARM, source="device=2")
    for key in wave.keys:
        arm.rig.set_key(key.position * 0.5, key.pose)
    lr.check()
    return lr
