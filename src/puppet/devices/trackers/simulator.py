"""Tracker simulators: the device side of each protocol, over a pty pair.

Used by the tests, the latency benchmark and the script that makes the shipped
logs; also handy for trying the tracker path without hardware::

    sim = Simulator("fastrak", "/tmp/ttyFAKE0"); sim.start()
    # then: puppet dump --device tracker:fastrak:/tmp/ttyFAKE0

A :class:`PtyPort` keeps a stable path (a symlink to the pty's slave) so that a
"pulled cable" can make the port vanish and come back under the same name, like a
USB-serial adapter. A :class:`Simulator` thread answers the protocol's commands,
streams records at the device's rate from a motion function, mixes in faults
(noise, cut records, bad checksums) and remembers, for every intact record that
reached an open port, exactly what the host should decode from it
(:attr:`Simulator.sent`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import fcntl
import os
import random
import select
import struct
import termios
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ... import rotation
from . import fastrak, flock, liberty, line


class PtyPort:
    """A pty pair whose slave is reachable at ``path`` (a symlink) while plugged in."""

    def __init__(self, path: str) -> None:
        self.path = str(path)
        self.master: int | None = None
        self.plug()

    def plug(self) -> None:
        master, slave = os.openpty()
        name = os.ttyname(slave)
        # Packet mode: the master also learns when the host flushes its input, which
        # pyserial does at the end of open(); only then is the port really listening.
        fcntl.ioctl(master, termios.TIOCPKT, struct.pack("i", 1))
        # Only the host side may hold the slave: its POLLHUP then tells "host not open".
        os.close(slave)
        tmp = self.path + ".new"
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(name, tmp)
        os.replace(tmp, self.path)
        self.master = master

    def unplug(self) -> None:
        if os.path.lexists(self.path):
            os.unlink(self.path)
        if self.master is not None:
            os.close(self.master)
            self.master = None

    def host_open(self) -> bool:
        """True while the host has the port open (no hang-up on the master)."""
        if self.master is None:
            return False
        p = select.poll()
        p.register(self.master, select.POLLHUP)
        return not any(ev & select.POLLHUP for _, ev in p.poll(0))

    def read(self) -> tuple[bytes, bool]:
        """One packet from the host: ``(data, host_flushed_its_input)``. Raises OSError."""
        packet = os.read(self.master, 4097)
        if not packet:
            return b"", False
        if packet[0] == 0:
            return packet[1:], False
        return b"", bool(packet[0] & termios.TIOCPKT_FLUSHREAD)

    def close(self) -> None:
        self.unplug()


def default_motion(t: float) -> tuple[np.ndarray, np.ndarray]:
    """A hand tracing a slow circle with a bob, turning about the vertical: metres, wxyz.

    Tracker frame: +Z down (Polhemus convention), so the circle lies in X/Y.
    """
    a = 2 * np.pi * 0.5 * t
    position = np.array([0.30 + 0.20 * np.cos(a), 0.20 * np.sin(a), -0.10 + 0.05 * np.sin(3 * a)])
    q = rotation.to_quaternion(rotation.from_euler(np.array([0.8 * np.sin(a), 0.3 * np.sin(2 * a), 0.2]), "ZYX"))
    return position, q


@dataclass
class Expected:
    """What the host must decode from one intact record (metres, wxyz, seconds)."""

    station: int
    position: np.ndarray
    orientation: np.ndarray | None
    device_t: float | None = None
    buttons: tuple = ()


# -- device models: commands in, records out ------------------------------------------
class _Model(ABC):
    rate = 100.0
    terminator: bytes | None = None  # commands end in CR (Liberty) or are single bytes
    streams_always = False
    boot_delay = 0.0  # seconds after the host's open() before streaming starts

    def __init__(self, stations=(1,)) -> None:
        self.stations = tuple(stations)
        self.reset()

    def reset(self) -> None:
        self.streaming = self.streams_always
        self.tick = 0

    def command(self, cmd: bytes) -> list[str]:
        """Apply one command; returns actions ("point")."""
        return []

    @abstractmethod
    def records(self, t: float, motion) -> list[tuple[bytes, Expected]]:
        """The bytes the device sends at ``t`` for ``motion``, with what the host must decode."""


class FastrakModel(_Model):
    rate = fastrak.RATE_HZ

    def reset(self) -> None:
        super().reset()
        self.ascii = True
        self.units = "in"
        self.lists = {s: "2,4,1" for s in self.stations}

    def split(self, buf: bytearray) -> list[bytes]:
        out = []
        while buf:
            if buf[0:1] == b"O":
                k = buf.find(b"\r")
                if k < 0:
                    break
                out.append(bytes(buf[: k + 1]))
                del buf[: k + 1]
            else:
                out.append(bytes(buf[:1]))
                del buf[:1]
        return out

    def command(self, cmd):
        c = cmd[:1]
        if c == b"C":
            self.streaming = True
        elif c == b"c":
            self.streaming = False
        elif c == b"F":
            self.ascii = True
        elif c == b"f":
            self.ascii = False
        elif c == b"U":
            self.units = "in"
        elif c == b"u":
            self.units = "cm"
        elif c == b"O":
            st, _, items = cmd[1:].strip().decode().partition(",")
            self.lists[int(st)] = items
        elif c == b"P":
            return ["point"]
        return []

    def records(self, t, motion, every=False):
        stations = self.stations if every else (self.stations[self.tick % len(self.stations)],)
        self.tick += 1
        out = []
        scale = fastrak.UNIT_SCALE[self.units]
        for k, s in enumerate(stations):
            pos, q = motion(t + 0.1 * s)
            pos = pos * (1 + 0.1 * (s - 1))
            if self.ascii:
                mat = rotation.from_quaternion(q)
                aer = np.degrees(rotation.to_euler(mat, "ZYX"))
                p_u, aer_q = fastrak.quantized_ascii(pos / scale, aer)
                qq = rotation.to_quaternion(rotation.from_euler(np.radians(aer_q), "ZYX"))
                out.append((fastrak.encode_ascii(s, pos / scale, aer), Expected(s, p_u * scale, qq)))
            else:
                p32 = np.float32(pos / scale).astype(np.float64)
                q32 = np.float32(q).astype(np.float64)
                out.append((fastrak.encode_binary(s, pos / scale, q), Expected(s, p32 * scale, q32)))
        return out


class LibertyModel(_Model):
    terminator = b"\r"

    def __init__(self, stations=(1,), model="liberty") -> None:
        self.model = model
        self.rate = liberty.MODELS[model]["rate"]
        super().__init__(stations)

    def reset(self) -> None:
        super().reset()
        self.units = "in"
        self.binary = False
        self.t0 = time.monotonic()

    def command(self, cmd):
        cmd = cmd.strip()
        if cmd == b"C":
            self.streaming = True
        elif cmd == b"c":
            self.streaming = False
        elif cmd == b"U1":
            self.units = "cm"
        elif cmd == b"U0":
            self.units = "in"
        elif cmd == b"F1":
            self.binary = True
        elif cmd == b"P":
            return ["point"]
        return []

    def records(self, t, motion, every=True):
        ms = int((time.monotonic() - self.t0) * 1000)
        scale = liberty.UNIT_SCALE[self.units]
        out = []
        for s in self.stations:
            pos, q = motion(t + 0.1 * s)
            pos = pos * (1 + 0.1 * (s - 1))
            p32 = np.float32(pos / scale).astype(np.float64)
            q32 = np.float32(q).astype(np.float64)
            data = liberty.encode_frame(self.model, s, pos / scale, q, ms)
            out.append((data, Expected(s, p32 * scale, q32, device_t=ms / 1000.0)))
        return out


class FlockModel(_Model):
    rate = flock.RATE_HZ

    def __init__(self, stations=(1,), full_range=36.0, group=False) -> None:
        self.full_range = full_range
        self.group_default = group
        super().__init__(stations)

    def reset(self) -> None:
        super().reset()
        self.group = self.group_default
        self.pq = False
        self._pending = bytearray()

    def split(self, buf: bytearray) -> list[bytes]:
        out = []
        while buf:
            n = 3 if buf[0:1] == b"P" else 1
            if len(buf) < n:
                break
            out.append(bytes(buf[:n]))
            del buf[:n]
        return out

    def command(self, cmd):
        if cmd == b"@":
            self.streaming = True
        elif cmd == b"B":
            self.streaming = False
            # Before ']' the bird answers in its power-on POSITION/ANGLES mode (12 bytes).
            return ["point"] if self.pq else ["stale"]
        elif cmd == b"]":
            self.pq = True
        elif cmd[:2] == b"P\x23":
            self.group = bool(cmd[2])
        return []

    def records(self, t, motion, every=True):
        out = []
        for s in self.stations if self.group else self.stations[:1]:
            pos, q = motion(t + 0.1 * s)
            words = flock.quantize(pos / flock.INCH, q, self.full_range)
            data = flock.encode_record(words, s if self.group else None)
            exp_pos = words[:3] * (self.full_range / 32768.0 * flock.INCH)
            out.append((data, Expected(s, exp_pos, words[3:] / 32768.0)))
        return out


class LineModel(_Model):
    rate = line.RATE_HZ
    streams_always = True
    boot_delay = 0.05  # after the host's open() completed

    def __init__(self, stations=(1,), crlf_every: int = 7) -> None:
        self.crlf_every = crlf_every
        super().__init__(stations)

    def reset(self) -> None:
        super().reset()
        self.seq = 0
        self.t0 = time.monotonic()
        self.banner_due = True

    def records(self, t, motion, every=True):
        out = []
        if self.banner_due:
            self.banner_due = False
            out.append((b"# puppet_tracker 1 (simulator)\r\n", None))
        pos, _ = motion(t)
        mm = np.round(pos * 1000.0, 2)
        t_us = int((time.monotonic() - self.t0) * 1e6)
        buttons = 1 if (self.seq // 50) % 2 else 0
        data = line.encode_line(self.seq, t_us, mm, buttons, crlf=self.seq % self.crlf_every == 0)
        out.append((data, Expected(self.stations[0], mm / 1000.0, None, t_us / 1e6, (0,) if buttons else ())))
        self.seq += 1
        return out

    def bad_checksum(self, data: bytes) -> bytes:
        star = data.rindex(b"*")
        cs = int(data[star + 1 : star + 3], 16) ^ 0x5A
        return data[: star + 1] + b"%02X" % cs + data[star + 3 :]


def make_model(protocol: str, stations=(1,), **kw) -> _Model:
    if protocol == "fastrak":
        return FastrakModel(stations)
    if protocol in ("liberty", "patriot"):
        return LibertyModel(stations, protocol)
    if protocol == "flock":
        return FlockModel(stations, **kw)
    if protocol == "line":
        return LineModel(stations)
    raise ValueError(f"no simulator for {protocol!r}")


@dataclass
class Faults:
    """Fault mix: probability per record of a fault (never two in a row).

    Kinds: ``noise`` (random bytes before the record), ``cut`` (only the start of
    the record), ``drop`` (one byte of the record lost), ``checksum`` (line protocol:
    a wrong checksum).
    """

    rate: float = 0.0
    kinds: tuple[str, ...] = ("noise", "cut")
    seed: int = 1
    split: float = 0.2  # probability that a record is written in two pieces


@dataclass
class _Pull:
    after: int
    down: float
    cut: bool
    unplug: bool = True


class Simulator(threading.Thread):
    """One simulated tracker on a :class:`PtyPort`.

    Parameters
    ----------
    protocol : str
        ``fastrak``, ``liberty``, ``patriot``, ``flock`` or ``line``.
    path : str
        Where the port appears (a symlink to the pty slave).
    stations : tuple of int
        Sensors the tracker has.
    motion : callable
        ``motion(t) -> (position metres (3,), quaternion wxyz (4,))``.
    faults : Faults
        Noise / cut records / bad checksums to mix in.
    behaviour : {"normal", "silent", "garbage"}
        ``silent`` never answers; ``garbage`` answers with a wrong-baud byte soup.
    limit : int
        Stop streaming after this many intact records (0 = no limit).
    """

    def __init__(
        self,
        protocol: str,
        path: str,
        stations=(1,),
        motion=default_motion,
        faults: Faults | None = None,
        behaviour: str = "normal",
        limit: int = 0,
        model_options: dict | None = None,
    ) -> None:
        super().__init__(daemon=True, name=f"sim-{protocol}")
        # Warm the JIT-compiled conversions the models use before the port appears,
        # so the first answer is prompt.
        _, q = motion(0.0)
        rotation.to_euler(rotation.from_quaternion(q), "ZYX")
        self.protocol = protocol
        self.model = make_model(protocol, stations, **(model_options or {}))
        self.port = PtyPort(path)
        self.path = path
        self.motion = motion
        self.faults = faults or Faults()
        self.behaviour = behaviour
        self.limit = limit
        self.rng = random.Random(self.faults.seed)
        self.sent: list[Expected] = []
        self.fault_count = 0
        #: records that were sent damaged (cut, bad checksum): lost to the host
        self.lost_records = 0
        self.commands: list[bytes] = []
        #: ``time.monotonic()`` just before the last byte of each intact record was written
        self.write_times: list[float] = []
        self.last_write_t = 0.0
        self.pulls = 0
        self._pull: _Pull | None = None
        self._halt = threading.Event()
        self._cmd_buf = bytearray()
        self._last_fault = False
        self._connected_at: float | None = None
        self._listening = False  # the host opened the port and flushed its input
        self._listening_at = 0.0
        self.t0 = time.monotonic()

    # -- control from the test -------------------------------------------------
    def pull_after(self, records: int, down: float = 0.3, cut: bool = True) -> None:
        """After ``records`` intact records, pull the cable for ``down`` seconds."""
        self._pull = _Pull(records, down, cut)

    def power_cycle_after(self, records: int, down: float = 1.5) -> None:
        """After ``records`` intact records, switch off for ``down`` seconds (the port
        stays, as with a USB adapter in front of an RS-232 tracker); the tracker comes
        back in its power-on state, not streaming."""
        self._pull = _Pull(records, down, cut=False, unplug=False)

    def done(self) -> bool:
        return self.limit > 0 and len(self.sent) >= self.limit

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=2.0)
        self.port.close()

    # -- the device loop -------------------------------------------------------
    def run(self) -> None:
        period = 1.0 / self.model.rate
        next_due = time.monotonic()
        while not self._halt.is_set():
            now = time.monotonic()
            self._read_commands(max(0.0, min(next_due - now, 0.01)))
            if self._halt.is_set():
                break
            now = time.monotonic()
            connected = self.port.host_open()
            if not connected:
                self._connected_at = None
                self._listening = False
                next_due = now + period
                continue
            if self._connected_at is None:
                self._connected_at = now
            if now < next_due:
                continue
            next_due += period
            if next_due < now - 0.1:  # fell far behind (a loaded machine): don't burst
                next_due = now + period
            if self.behaviour == "garbage" and (self.model.streaming or self.commands):
                self._write(bytes(self.rng.randrange(256) for _ in range(8)))
                continue
            if not self.model.streaming or self.behaviour != "normal":
                continue
            if not self._listening or now - self._listening_at < self.model.boot_delay or self.done():
                continue
            self._emit(now - self.t0)
            if self._pull is not None and len(self.sent) >= self._pull.after:
                self._do_pull()
                next_due = time.monotonic() + period

    def _do_pull(self) -> None:
        pull, self._pull = self._pull, None
        time.sleep(0.1)  # let the host read what is in flight: that was received
        if pull.cut:
            data, _ = self.model.records(time.monotonic() - self.t0, self.motion)[-1]
            self._write(data[: max(1, len(data) // 2)])
            time.sleep(0.1)
        if pull.unplug:
            self.port.unplug()
            self._listening = False
            time.sleep(pull.down)
        else:
            # Switched off: deaf and mute, but the port stays.
            off_until = time.monotonic() + pull.down
            while time.monotonic() < off_until and not self._halt.is_set():
                self._drain(0.02)
        self.model.reset()  # a USB tracker loses power with its cable
        self._cmd_buf.clear()
        if pull.unplug:
            self.port.plug()
        self.pulls += 1

    def _drain(self, timeout: float) -> None:
        """Read and forget what the host sends (a switched-off tracker)."""
        master = self.port.master
        if master is not None and select.select([master], [], [], timeout)[0]:
            try:
                self.port.read()
            except OSError:
                time.sleep(timeout)

    def _read_commands(self, timeout: float) -> None:
        master = self.port.master
        if master is None:
            time.sleep(timeout)
            return
        r, _, _ = select.select([master], [], [], timeout)
        if not r:
            return
        try:
            data, flushed = self.port.read()
        except OSError:  # EIO while the host has the port closed
            time.sleep(min(timeout, 0.005) or 0.001)
            return
        if flushed and not self._listening:
            self._listening = True
            self._listening_at = time.monotonic()
        self._cmd_buf += data
        for cmd in self._split(self._cmd_buf):
            self.commands.append(cmd)
            if self.behaviour != "normal":
                continue
            for action in self.model.command(cmd):
                if action == "stale":
                    self._write(bytes([0x80 | 0x11]) + bytes(11))
                if action == "point":
                    for rec, exp in self.model.records(time.monotonic() - self.t0, self.motion, True):
                        self._write_record(rec, exp)

    def _split(self, buf: bytearray) -> list[bytes]:
        if hasattr(self.model, "split"):
            return self.model.split(buf)
        if self.model.terminator:
            out = []
            while True:
                k = buf.find(self.model.terminator)
                if k < 0:
                    return out
                out.append(bytes(buf[: k + 1]))
                del buf[: k + 1]
        out = [bytes(buf)] if buf else []
        buf.clear()
        return out

    def _emit(self, t: float) -> None:
        for rec, exp in self.model.records(t, self.motion):
            if self.done():
                return
            if exp is None:
                self._write(rec)
                continue
            fault = None
            if self.faults.rate and not self._last_fault and self.rng.random() < self.faults.rate:
                fault = self.rng.choice(self.faults.kinds)
            self._last_fault = fault is not None
            if fault == "noise":
                self.fault_count += 1
                self._write(self._noise())
                self._write_record(rec, exp)
            elif fault == "cut":
                self.fault_count += 1
                self.lost_records += 1
                self._write(rec[: self.rng.randrange(1, len(rec) - 1)])
            elif fault == "drop":
                # A byte lost on the line, somewhere inside the record.
                self.fault_count += 1
                self.lost_records += 1
                k = self.rng.randrange(len(rec))
                self._write(rec[:k] + rec[k + 1 :])
            elif fault == "checksum" and isinstance(self.model, LineModel):
                self.fault_count += 1
                self.lost_records += 1
                self._write(self.model.bad_checksum(rec))
            else:
                self._write_record(rec, exp)

    def _noise(self) -> bytes:
        n = self.rng.randrange(3, 40)
        if isinstance(self.model, LineModel):
            alphabet = b"ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789,.*#!?"
            return bytes(self.rng.choice(alphabet) for _ in range(n))
        return bytes(self.rng.randrange(256) for _ in range(n))

    def _write_record(self, rec: bytes, exp: Expected) -> None:
        if self.faults.split and self.rng.random() < self.faults.split and len(rec) > 2:
            k = self.rng.randrange(1, len(rec) - 1)
            if not self._write(rec[:k]):
                return
            time.sleep(0.0005)
            if not self._write(rec[k:]):
                return
        elif not self._write(rec):
            return
        self.write_times.append(self.last_write_t)
        self.sent.append(exp)

    def _write(self, data: bytes) -> bool:
        master = self.port.master
        if master is None or not self.port.host_open():
            return False
        try:
            self.last_write_t = time.monotonic()
            os.write(master, data)
        except OSError:
            return False
        return True


def main(argv=None) -> int:
    """``python -m puppet.devices.trackers.simulator PROTOCOL PATH``: a tracker without hardware.

    Serves until interrupted (or, with ``--count``, until that many records were sent
    and the host closed the port); ``--times FILE`` then writes the monotonic write
    time of every record as JSON (used by the latency benchmark).
    """
    import argparse
    import json
    import signal

    ap = argparse.ArgumentParser(prog="python -m puppet.devices.trackers.simulator", description=main.__doc__)
    ap.add_argument("protocol", choices=("fastrak", "liberty", "patriot", "flock", "line"))
    ap.add_argument("path", help="where the port appears, e.g. /tmp/ttyFAKE0")
    ap.add_argument("--stations", default="1", help="sensors, e.g. 1,2")
    ap.add_argument("--rate", type=float, help="records per second (default: the device's)")
    ap.add_argument("--faults", type=float, default=0.0, help="fault probability per record")
    ap.add_argument("--count", type=int, default=0, help="stop after this many records")
    ap.add_argument("--times", help="write the record write times (JSON) here at the end")
    args = ap.parse_args(argv)
    sim = Simulator(args.protocol, args.path, stations=tuple(int(s) for s in args.stations.split(",")),
                    faults=Faults(rate=args.faults, split=0.0), limit=args.count)
    if args.rate:
        sim.model.rate = args.rate
    signal.signal(signal.SIGTERM, lambda *a: sim._halt.set())
    sim.start()
    print(f"simulating {args.protocol} on {args.path}", flush=True)
    try:
        while sim.is_alive():
            sim.join(0.1)
            if sim.done() and not sim.port.host_open():
                break
    except KeyboardInterrupt:
        pass
    sim.stop()
    if args.times:
        Path(args.times).write_text(json.dumps(sim.write_times))
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
