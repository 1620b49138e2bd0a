"""The take recorder: the live session's listener that writes takes and their raw device logs.

While recording, every frame goes into a take (:class:`puppet.takes.TakeWriter`)
and every raw chunk into the device log beside it (``NAME.devlog.jsonl``,
:class:`puppet.devices.devlog.LogWriter`), so the take can always be re-derived from
what the wire carried. Rig changes (:class:`puppet.engine.rig.RigChange`) become the take's
``key_set`` / ``key_removed`` / ``key_moved`` / ``settings`` events where they
happened; a lost device becomes ``gap_start`` / ``gap_end`` with held samples in
between (every :data:`HOLD_INTERVAL` s for live devices, so the take keeps its length).

Clocks: take time is device time, ``Frame.t`` minus its value when recording started.
For live devices that is the host's monotonic clock at arrival; for replays it is the
log's own time, so a log replayed at any speed gives the same take.

Faults: an unwritable folder or an almost full disk raise
:class:`~puppet.errors.PuppetError` from :meth:`TakeRecorder.start` before anything
is recorded; disk errors while recording are kept in memory and retried by the take
writer, and reported once through the session's notices.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..engine.rig import KeyMoved, KeyRemoved, KeySet, SettingsChanged
from ..errors import PuppetError
from ..takes import TakeWriter, devlog_path_for, free_take_path
from .devlogs import BackgroundLog, reason
from .listener import Frame, Listener

if TYPE_CHECKING:
    from ..engine.rig import RigChange
    from .loop import LiveSession

#: Seconds between held samples written while a live device is lost.
HOLD_INTERVAL = 0.1
#: Recording refuses to start with less free space than this, bytes (a take at
#: 240 Hz with its raw log needs about 40 kB/s; 64 MB is ~25 minutes).
MIN_FREE_BYTES = 64 * 1024 * 1024


def check_writable(path, min_free: int = MIN_FREE_BYTES) -> None:
    """Raise :class:`PuppetError` if a take cannot be recorded at ``path`` (before recording starts).

    Checks that the folder exists, is writable, and has at least ``min_free`` bytes free.
    """
    folder = Path(path).absolute().parent
    if not folder.is_dir():
        raise PuppetError(f"{path}: cannot record a take here: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise PuppetError(f"{path}: cannot record a take here: folder {folder} is not writable")
    free = shutil.disk_usage(folder).free
    if free < min_free:
        raise PuppetError(
            f"{path}: the disk is almost full ({free / 1e6:.1f} MB free, need {min_free / 1e6:.0f} MB); "
            f"free some space or record elsewhere"
        )


class _Recording:
    """One take being recorded: the take writer, the raw log writer and the clock origin."""

    def __init__(self, path: Path, writer: TakeWriter, devlog, devlog_path: Path, t0: float | None):
        self.path = path
        self.writer = writer
        self.devlog = devlog
        self.devlog_path = devlog_path
        self.devlog_error: str | None = None
        self.t0 = t0  # device time of take t = 0 (None until the first sample)
        self.last_t = 0.0
        self.reported_error: str | None = None
        self.foot: str | None = None  # walking: the stance foot last written (None: none yet)
        self.last_hold = 0.0  # host time of the last held sample
        self.raw: list = []  # this step's raw chunks, for the device log once the frame has been handed on


class TakeRecorder(Listener):
    """Records the session's frames into takes, one at a time (start / stop).

    Parameters
    ----------
    session : LiveSession
        The session it listens to: its device, rig, mapping and driver describe the
        take (header and ``meta``), and its notices report what happens.

    Attributes
    ----------
    takes : list of Path
        Takes recorded (and closed) so far.
    """

    def __init__(self, session: LiveSession):
        self.session = session
        self.takes: list[Path] = []
        self._recording: _Recording | None = None
        self._lost = False

    # -- state ----------------------------------------------------------------------------
    @property
    def recording(self) -> bool:
        return self._recording is not None

    @property
    def writer(self) -> TakeWriter | None:
        """The take writer of the take being recorded, or None."""
        return self._recording.writer if self._recording is not None else None

    @property
    def path(self) -> Path | None:
        """The take being recorded, or None."""
        return self._recording.path if self._recording is not None else None

    @property
    def error(self) -> str | None:
        """The current disk problem of the take or its raw log, if any."""
        rec = self._recording
        return None if rec is None else (rec.writer.error or rec.devlog_error)

    def take_time(self) -> float:
        """Seconds recorded so far in the current take (0 when not recording)."""
        rec = self._recording
        if rec is None or rec.t0 is None:
            return 0.0
        if self.session.host_clock:
            return max(time.monotonic() - rec.t0, rec.last_t)
        return rec.last_t

    # -- start / stop -----------------------------------------------------------------------
    def start_recording(self, path: Path, meta: dict | None = None, overwrite: bool = False) -> Path:
        """Start a take at ``path`` (never reusing a name unless ``overwrite``); see
        :meth:`puppet.session.LiveSession.start_recording`."""
        from ..devices import devlog as _devlog

        s = self.session
        if self._recording is not None:
            raise PuppetError(f"already recording {self._recording.path}; stop first")
        if not overwrite:
            path = free_take_path(path)
        check_writable(path, s.min_free)
        log_path = devlog_path_for(path)
        device = s.device
        info = device.info
        session_meta = {"session": "live", "spec": info.spec, "mapping": type(s.mapping).__name__}
        if s.mapping_config is not None:
            session_meta["mapping_config"] = s.mapping_config
        session_meta.update(s.driver.take_meta())
        session_meta.update(meta or {})
        writer = TakeWriter(path, s.rig, info, devlog=log_path, meta=session_meta, overwrite=overwrite)
        t0 = time.monotonic() if s.host_clock else s.last_device_t
        try:
            header = _devlog.header_for(device)
            devlog = BackgroundLog(_devlog.LogWriter(log_path, header, sidecar=info.kind == "depthcam", t0=t0))
        except OSError as err:
            devlog = None
            s.notify(f"{log_path}: cannot record the device log ({reason(err)}); recording the take without it")
        self._recording = _Recording(path, writer, devlog, log_path, t0)
        if self._lost:
            writer.add_event(0.0, "gap_start", device=info.spec, error=device.last_error or "no data")
        s.notify(f"recording {path}")
        return path

    def stop_recording(self) -> Path | None:
        """Finish the take: everything written and synced. Returns its path (None if not recording).

        A disk error that lost data is reported through the session's notices (what was
        written stays on disk, and ``puppet take repair`` can clean it up).
        """
        rec = self._recording
        if rec is None:
            return None
        self._recording = None
        notify = self.session.notify
        if self._lost:
            rec.writer.add_event(rec.last_t, "gap_end")
        samples = rec.writer.samples
        try:
            rec.writer.close()
        except PuppetError as err:
            notify(f"{err}; what was written is kept (try `puppet take repair {rec.path}`)")
        else:
            if rec.reported_error:  # the last word the performer saw was the error: say it recovered
                notify(f"{rec.path}: writing again, nothing lost")
        self._close_devlog(rec)
        self.takes.append(rec.path)
        notify(f"saved {rec.path} ({samples} samples, {rec.last_t:.2f} s)"
               + (f", raw device log {rec.devlog_path}" if rec.devlog_error is None else ""))
        return rec.path

    def marker(self, label: str = "") -> float | None:
        """Drop a marker in the take (a moment to find again); its take time, or None when not recording."""
        rec = self._recording
        if rec is None:
            return None
        rec.writer.add_event(rec.last_t, "marker", label=label)
        self.session.notify(f"marker at {rec.last_t:.2f} s")
        return rec.last_t

    # -- listening ----------------------------------------------------------------------------
    def stop(self) -> None:
        """The session is closing: a take still being recorded is finished (:meth:`stop_recording`)."""
        self.stop_recording()

    def on_raw(self, chunk) -> None:
        # Kept until the step's frame has been handed on (on_step): queueing a chunk wakes the
        # log's thread, which then competes for the interpreter with the sample it came with
        # (parse, pose, the live output's datagrams). The log gets it well under a millisecond later.
        rec = self._recording
        if rec is not None and rec.devlog is not None:
            rec.raw.append(chunk)

    @staticmethod
    def _log_raw(rec: _Recording) -> None:
        """Hand the chunks of the step to the device log, in the order they came."""
        if rec.raw and rec.devlog is not None:
            chunks, rec.raw = rec.raw, []
            for chunk in chunks:
                rec.devlog.write(chunk)

    def on_frame(self, frame: Frame) -> None:
        rec = self._recording
        if rec is None:
            return
        if rec.t0 is None:
            if frame.source != "device":
                return  # the take starts with the first device sample
            rec.t0 = frame.t
        if frame.source == "hold":
            if frame.t - rec.last_hold < HOLD_INTERVAL:
                return
            rec.last_hold = frame.t
        t = max(frame.t - rec.t0, rec.last_t)
        rec.last_t = t
        sample = frame.sample
        if sample.foot is not None and sample.foot != rec.foot:
            rec.writer.add_event(t, "stance", foot=sample.foot, mirror=sample.mirror)
            rec.foot = sample.foot
        rec.writer.add_sample(t, sample.handle, sample.placement)

    def on_device_lost(self, error: str) -> None:
        self._lost = True
        rec = self._recording
        if rec is not None:
            rec.last_hold = time.monotonic()
            rec.writer.add_event(rec.last_t, "gap_start", device=self.session.device.info.spec, error=error)

    def on_device_back(self, t: float | None) -> None:
        self._lost = False
        rec = self._recording
        if rec is not None:
            at = max(t - rec.t0, rec.last_t) if t is not None and rec.t0 is not None else rec.last_t
            rec.writer.add_event(at, "gap_end")

    def on_rig_change(self, change: RigChange) -> None:
        rec = self._recording
        if rec is None:
            return
        w, t = rec.writer, rec.last_t
        if isinstance(change, KeySet):
            w.key_set(t, change.index, change.position, change.pose)
        elif isinstance(change, KeyRemoved):
            w.add_event(t, "key_removed", index=int(change.index))
        elif isinstance(change, KeyMoved):
            w.add_event(t, "key_moved", index=int(change.index), position=np.asarray(change.position, float).tolist())
        elif isinstance(change, SettingsChanged):
            w.add_event(t, "settings", **change.settings)

    def on_step(self) -> None:
        """Report disk problems of the take and its raw log once, and their recovery."""
        rec = self._recording
        if rec is None:
            return
        self._log_raw(rec)
        notify = self.session.notify
        if rec.devlog is not None and rec.devlog.error is not None and rec.devlog_error is None:
            # The take matters more than its raw log: the log stops, the take goes on.
            rec.devlog_error = (f"{rec.devlog_path}: cannot write the device log ({reason(rec.devlog.error)}); "
                                f"the take goes on without it")
            notify(rec.devlog_error)
        err = rec.writer.error
        if err != rec.reported_error:
            rec.reported_error = err
            notify(err if err else f"{rec.path}: writing again, nothing lost")

    def _close_devlog(self, rec: _Recording) -> None:
        if rec.devlog is None:
            return
        self._log_raw(rec)
        log, rec.devlog = rec.devlog, None
        try:
            log.close()
        except (OSError, ValueError) as err:
            if rec.devlog_error is None:
                rec.devlog_error = f"{rec.devlog_path}: cannot finish the device log ({reason(err)})"
                self.session.notify(rec.devlog_error)

