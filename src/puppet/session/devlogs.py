"""Raw device logs beside a take: every raw chunk of a device, written on its own thread.

A plain take has one device and one log (:class:`puppet.session.recorder.TakeRecorder`);
a layered or scene take (:class:`puppet.session.layered.LayeredSession`,
:class:`puppet.session.scene.SceneSession`) has one log per device the session opened
(:class:`DeviceLogs`, named by :func:`puppet.takes.format.devlog_paths_for`). Each is a
plain device log (:mod:`puppet.devices.devlog`), so ``replay:LOG`` replays it through the
same parser, and ``puppet replay LOG… --rig RIG --record NEW`` makes the take again.

Clocks. A take's clock starts at 0 when recording starts. For a live device that is
the host's monotonic clock, and its log's clock starts when the log does (with a
pre-roll, that many seconds before the take); a replayed device keeps its log's own
clock in the new log. The log's header says where the take starts on the log's clock
(``take_start``, seconds), so a replay of it puts every sample where it was:
:func:`take_origin` is the device time of take time 0.
"""

from __future__ import annotations

import errno
import os
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: The device-log header field saying where take time 0 is on the log's clock (seconds).
TAKE_START = "take_start"


#: Chunks a device log's thread may have queued before a new one waits for it: 17 s of a
#: 240 Hz tracker, a few hundred kilobytes. Only a stalled disk or a device faster than
#: the disk (a replay at ``--speed 0``) ever fills it.
BACKLOG_CHUNKS = 4096
#: Bytes of payload queued before a new chunk waits (a depth camera's frames are large).
BACKLOG_BYTES = 64 * 1024 * 1024


class BackgroundLog:
    """Hands raw chunks to a :class:`~puppet.devices.devlog.LogWriter` on its own thread.

    Writing a record is a system call per chunk, and on a journalling file system a
    ``write`` can stall for milliseconds while another file is ``fsync``-ed (the
    take's flush). Queueing costs about a microsecond, so the sample path never
    waits for the disk; the thread writes what is queued as soon as it is queued (a
    plain log hands every write to the operating system at once), so a crash or
    ``kill -9`` loses at most the chunks of the last moment.

    The thread writes everything queued in one call
    (:meth:`~puppet.devices.devlog.LogWriter.write_many`): when other threads keep the
    interpreter busy, it gets its turns seldom, and a chunk per turn would fall behind
    for good. The queue is bounded (:data:`BACKLOG_CHUNKS`, :data:`BACKLOG_BYTES`):
    a chunk that would go past it waits until the thread has written the backlog, so
    memory stays flat and nothing is dropped, whatever the scheduling. At a device's
    own rate that never happens unless the disk stalls for seconds.
    """

    def __init__(self, writer, max_chunks: int = BACKLOG_CHUNKS, max_bytes: int = BACKLOG_BYTES):
        self.writer = writer
        self.error: Exception | None = None
        self.max_chunks = max_chunks
        self.max_bytes = max_bytes
        self._queued: list = []
        self._bytes = 0
        self._closing = False
        self._done = False  # the thread has ended (closed, or failed beyond an OS error)
        self._ready = threading.Condition(threading.Lock())
        self._thread = threading.Thread(target=self._run, name=f"devlog {writer.path.name}", daemon=True)
        self._thread.start()

    def write(self, chunk) -> None:
        """Queue ``chunk`` for the log (waits only while the backlog is full)."""
        with self._ready:
            while ((len(self._queued) >= self.max_chunks or self._bytes >= self.max_bytes)
                   and not self._done):
                self._ready.wait()
            if self._done:
                return
            self._queued.append(chunk)
            self._bytes += len(chunk.data)
            if len(self._queued) == 1:
                self._ready.notify_all()  # the thread waits for a first chunk

    @property
    def backlog(self) -> int:
        """Chunks queued and not yet handed to the writer."""
        return len(self._queued)

    def _run(self) -> None:
        try:
            while True:
                with self._ready:
                    while not self._queued and not self._closing:
                        self._ready.wait()
                    batch, self._queued, self._bytes = self._queued, [], 0
                    closing = self._closing
                    self._ready.notify_all()  # a writer waiting on a full backlog
                if batch and self.error is None:
                    try:
                        self.writer.write_many(batch)
                    except (OSError, ValueError) as err:
                        self.error = err
                if closing:
                    return
        finally:  # never leave a chunk waiting on a thread that is gone
            with self._ready:
                self._done = True
                self._queued, self._bytes = [], 0
                self._ready.notify_all()

    def close(self) -> None:
        """Write what is queued, then close the log (raises the first write error, if any)."""
        with self._ready:
            self._closing = True
            self._ready.notify_all()
        self._thread.join()
        self.writer.close()
        if self.error is not None:
            raise self.error


def take_origin(device, preroll: float, host_start: float, last_t: float | None) -> float | None:
    """The device time of take time 0 for ``device``, a recording starting ``preroll`` s after ``host_start``.

    A live device's samples are stamped on the host's monotonic clock: ``host_start +
    preroll``. A replayed log keeps its own clock: where its header says the take it was
    recorded beside started (``take_start``), when nothing of it has been read yet (a
    replay re-making that take); otherwise ``preroll`` s after its last sample read
    (``last_t``). None: ``preroll`` s after its first chunk, not yet come (a device
    with a clock of its own, nothing read yet), as a plain take starts at its first sample.
    """
    if not device.transport.finite:
        return host_start + preroll
    header = device.transport.header or {}
    start = header.get(TAKE_START)
    if last_t is None and isinstance(start, (int, float)) and not isinstance(start, bool):
        return float(start)
    return None if last_t is None else last_t + preroll


@dataclass
class _Log:
    path: Path
    spec: str
    take_start: float
    background: BackgroundLog | None
    error: str | None = None
    reported: bool = False


class DeviceLogs:
    """One raw device log per device of a layered or scene session, beside its take.

    Parameters
    ----------
    take_path : Path
        The take; the logs are :func:`~puppet.takes.format.devlog_paths_for` it.
    devices : sequence of Device
        The session's devices, in ``--device`` order.
    origins : sequence of float or None
        Each device's time of take time 0 (:func:`take_origin`; None: ``preroll`` s after its
        first chunk, which is then its log's t = 0).
    preroll : float
        Seconds the logs of live devices start before the take.
    notify : callable
        ``notify(text)`` for a log that cannot be opened or written (the take goes on
        without it: the take matters more than its raw log).
    extra : sequence of dict, optional
        Per device, more header fields for its log (a scene's: the ``character`` it drives).

    Made, it names the logs (:meth:`header`) and refuses, with a
    :class:`~puppet.errors.PuppetError`, a log that exists already (device logs are
    never overwritten); :meth:`open` starts writing them.
    """

    def __init__(self, take_path: Path, devices: Sequence, origins: Sequence[float | None], preroll: float,
                 notify: Callable[[str], None], extra: Sequence[dict[str, Any]] | None = None):
        from ..errors import PuppetError
        from ..takes.format import devlog_paths_for

        self.take_path = Path(take_path)
        self.notify = notify
        self.devices = list(devices)
        self.logs: list[_Log] = []
        self._t0: list[float | None] = []
        self._extra = list(extra) if extra is not None else [{} for _ in self.devices]
        paths = devlog_paths_for(take_path, len(self.devices)) if self.devices else []
        for device, path, origin in zip(self.devices, paths, origins):
            if path.exists():
                raise PuppetError(f"{path}: a device log already exists there; choose another take name "
                                  "(device logs are never overwritten)")
            if origin is None:  # the first chunk is t = 0 of the log, the take starts preroll s later
                t0, take_start = None, preroll
            else:  # a live device's log starts with the pre-roll; a replay keeps its log's own clock
                t0 = origin - preroll if not device.transport.finite else 0.0
                take_start = origin - t0
            self._t0.append(t0)
            self.logs.append(_Log(path, device.info.spec, round(take_start, 6), None))

    def open(self) -> DeviceLogs:
        """Start every log (its header now; its chunks as they come). One that cannot be made is a notice."""
        from ..devices import devlog

        for device, log, t0, extra in zip(self.devices, self.logs, self._t0, self._extra):
            try:
                header = devlog.header_for(device, **extra, **{TAKE_START: log.take_start})
                writer = devlog.LogWriter(log.path, header, sidecar=device.info.kind == "depthcam", t0=t0)
                log.background = BackgroundLog(writer)
            except (OSError, ValueError) as err:
                log.error = f"{log.path}: cannot record the device log ({reason(err)}); recording the take without it"
                log.reported = True
                self.notify(log.error)
        return self

    def write(self, d: int, chunk) -> None:
        """Device ``d``'s raw chunk (from its raw listener): queued for its log's thread."""
        background = self.logs[d].background
        if background is not None:
            background.write(chunk)

    def check(self) -> None:
        """Report a log that stopped writing (a full disk), once."""
        for log in self.logs:
            if log.background is not None and log.background.error is not None and not log.reported:
                log.reported = True
                log.error = (f"{log.path}: cannot write the device log ({reason(log.background.error)}); "
                             "the take goes on without it")
                self.notify(log.error)

    def header(self) -> list[dict[str, Any]]:
        """The take header's ``devlogs``: each log's file (relative to the take), device and ``take_start``."""
        return [{"file": self.file_of(d), "device": log.spec, TAKE_START: log.take_start}
                for d, log in enumerate(self.logs)]

    def file_of(self, d: int) -> str:
        """Device ``d``'s log file, relative to the take's folder (as the take's header names it)."""
        return Path(os.path.relpath(self.logs[d].path.absolute(), self.take_path.absolute().parent)).as_posix()

    def close(self) -> None:
        """Write what is queued and close every log (a failure is a notice, never raised)."""
        self.check()
        for log in self.logs:
            background, log.background = log.background, None
            if background is None:
                continue
            try:
                background.close()
            except (OSError, ValueError) as err:
                if not log.reported:
                    log.reported = True
                    self.notify(f"{log.path}: cannot finish the device log ({reason(err)})")


def reason(err: Exception) -> str:
    """What went wrong, in a few words (``disk full`` for ENOSPC)."""
    if isinstance(err, OSError):
        if err.errno == errno.ENOSPC:
            return "disk full"
        return err.strerror or str(err)
    return str(err)
