"""Device logs: what came over a transport, chunk by chunk, with its timing.

A device log records raw chunks (every HID input report, every serial read, every
depth frame), not parsed samples, so a replay runs the very same parser as live
input. The format is JSON Lines, plain (``.jsonl``) or gzip-compressed
(``.jsonl.gz``), chosen by the file suffix.

Format
------
Line 1 is a header object::

    {"format": "puppet-devlog", "version": 1, "device": "spacemouse",
     "protocol": "spacemouse-split", "model": "SpaceNavigator",
     "vendor_id": 1133, "product_id": 50726, "started": "2026-01-01T12:00:00+00:00", ...}

``device`` is the kind (it picks the driver whose ``parser_for(header, options)``
parses the replay); further fields are driver-specific (``units``, ``station``,
``baud``, ``intrinsics`` ...). Every further line is one arrival::

    {"t": 0.016021, "data": "0176000000faff"}
    {"t": 0.033300, "data": "...", "meta": {...}}
    {"t": 0.050000, "file": "take1.d/000003.bin", "meta": {"width": 640}}

``t`` is seconds since the first chunk (non-decreasing), ``data`` lowercase hex,
``meta`` the chunk's JSON metadata. Big payloads (depth frames) live in a sibling
folder ``<log name without .jsonl/.jsonl.gz>.d/``; ``file`` is the payload's path
relative to the log's own folder.

A log cut mid-line (a crash while recording) reads up to its last whole record and
sets :attr:`LogReader.truncated`; any other defect is a
:class:`~puppet.errors.FileFormatError` naming the file and line.
"""

from __future__ import annotations

import errno
import gzip
import json
import math
import os
import threading
import zlib
from collections.abc import Generator, Iterator, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import BinaryIO

from ..errors import FileFormatError
from ..schema import Const, Field, Free, Integer, Nullable, Number, Object, String, check, parse_json, show
from .base import Chunk

FORMAT = "puppet-devlog"
VERSION = 1
#: a writer flushes buffered records at least this often, seconds
FLUSH_INTERVAL = 0.1
_GZIP_MAGIC = b"\x1f\x8b"


def is_gzip_name(path: str | os.PathLike) -> bool:
    """True when ``path`` names a compressed log (``.gz`` suffix)."""
    return str(path).lower().endswith(".gz")


def sidecar_dir(path: str | os.PathLike) -> Path:
    """The folder holding a log's big payloads: ``take.jsonl.gz`` → ``take.d``."""
    path = Path(path)
    name = path.name
    for suffix in (".jsonl.gz", ".jsonl", ".gz"):
        if name.lower().endswith(suffix):
            name = name[: -len(suffix)]
            break
    return path.with_name(name + ".d")


def now_iso() -> str:
    """The current wall-clock time as ISO-8601 with a UTC offset (header ``started``)."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def header_for(device, **extra) -> dict:
    """A log header describing ``device`` (a :class:`~puppet.devices.base.Device`).

    Replays keep the header of the log they replay (so a re-recorded replay is still
    a log of the original device); live devices describe themselves through their
    :class:`~puppet.devices.base.DeviceInfo` and ``Device.header_extra``.
    """
    source = device.transport.header
    if source is not None:
        header = dict(source)
    else:
        info = device.info
        header = {
            "format": FORMAT,
            "version": VERSION,
            "device": info.kind,
            "protocol": info.protocol or device.parser.protocol,
            "model": info.model,
            "vendor_id": info.vendor_id,
            "product_id": info.product_id,
            "path": info.path,
        }
        header.update(device.header_extra)
    header["format"] = FORMAT
    header["version"] = VERSION
    header["started"] = now_iso()
    header.update(extra)
    return header


#: The header fields every log has; drivers add their own (checked by their
#: ``parser_for``), kept here as free-form data of bounded depth.
HEADER_SCHEMA = Object({
    "format": Field(Const(FORMAT), required=True),
    "version": Field(Const(VERSION), required=True),
    "device": Field(String(nonempty=True, max_len=100), required=True),
    "protocol": Nullable(String(max_len=100)),
    "model": Nullable(String(max_len=1000)),
    "vendor_id": Nullable(Integer(ge=0, le=0xFFFF)),
    "product_id": Nullable(Integer(ge=0, le=0xFFFF)),
    "path": Nullable(String()),
    "started": Nullable(String(max_len=100)),
    "units": Nullable(String(max_len=100)),
    "baud": Nullable(Integer(ge=1, le=10_000_000)),
    "fps": Nullable(Number(gt=0, le=10_000)),
    "hand": Nullable(Free(kind=dict)),
}, extra="keep", expected="a device-log header object")


def validate_header(header, path, line: int = 1) -> dict:
    """Check a header object; return it or raise :class:`FileFormatError`."""
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise FileFormatError(
            path,
            f'not a puppet device log (line 1 must be a JSON object with "format": "{FORMAT}")',
            line=line,
        )
    if header.get("version") != VERSION:
        raise FileFormatError(path, f"must be the number {VERSION} (this puppet reads device-log version "
                              f"{VERSION}), got {show(header.get('version'))}", field="version", line=line)
    check(HEADER_SCHEMA, header, path, line=line)
    return header


class LogWriter:
    """Write a device log, streaming, crash-safe.

    Parameters
    ----------
    path : path-like
        ``.jsonl`` or ``.jsonl.gz``. An existing file is replaced.
    header : dict
        The header fields; ``format``, ``version`` and ``started`` are filled in
        when missing. ``device`` is required.
    sidecar : bool
        Store payloads in ``<stem>.d/NNNNNN.bin`` instead of inline hex (depth frames).
    t0 : float, optional
        The monotonic time that is ``t = 0``; by default the first chunk's time.

    Records are flushed to the OS at least every :data:`FLUSH_INTERVAL` seconds (a
    background timer covers the silence after the last chunk), so a crash loses at
    most that much; a cut last line is recovered by :class:`LogReader`.
    """

    def __init__(self, path, header: dict, sidecar: bool = False, t0: float | None = None) -> None:
        self.path = Path(path)
        header = dict(header)
        header.setdefault("format", FORMAT)
        header.setdefault("version", VERSION)
        header.setdefault("started", now_iso())
        validate_header(header, self.path)
        self.header = header
        self.sidecar = sidecar
        self.count = 0
        self._sidecar_count = 0  # payload files named so far (count: records written)
        self._t0 = t0
        self._last_t = -math.inf
        self._lock = threading.Lock()
        self._dirty = False
        self._closed = False
        self._error: OSError | None = None
        self._gzip = is_gzip_name(self.path)
        self._raw = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._stream: gzip.GzipFile | BinaryIO
        if self._gzip:
            # mtime=0 keeps the output reproducible; the header has the real start time.
            self._stream = gzip.GzipFile(fileobj=self._raw, mode="wb", compresslevel=6, mtime=0)
        else:
            self._stream = self._raw
        if sidecar:
            sidecar_dir(self.path).mkdir(parents=True, exist_ok=True)
        try:
            self._put(json.dumps(header, separators=(", ", ": ")))
            self._flush_now()
        except (OSError, TypeError, ValueError):
            self._raw.close()
            raise
        self._stop = threading.Event()
        self._timer = threading.Thread(target=self._flush_loop, name="devlog-flush", daemon=True)
        self._timer.start()

    # -- writing -------------------------------------------------------------------
    def write(self, chunk: Chunk) -> None:
        """Append one chunk (its ``t`` becomes seconds since the first chunk / ``t0``)."""
        self.write_many((chunk,))

    def write_many(self, chunks: Sequence[Chunk]) -> None:
        """Append chunks in order: as :meth:`write` of each, in one write (and one flush) to the file.

        A writer thread that has fallen behind catches up with one system call, not one
        per chunk: each of those would give the interpreter's lock away and wait for it.
        """
        if not chunks:
            return
        data = b"".join([self._record(chunk) for chunk in chunks])
        with self._lock:
            if self._closed:
                raise ValueError(f"{self.path}: log is closed")
            if self._error is not None:
                raise OSError(self._error.errno, f"{self.path}: cannot write the device log: "
                              f"{self._error.strerror or self._error}")
            self._stream.write(data)
            self._dirty = True
            self.count += len(chunks)
            if not self._gzip:
                # A plain file flushes every write: a line is tiny and a crash must lose nothing.
                self._flush_locked()

    def _record(self, chunk: Chunk) -> bytes:
        # One record line, its payload inline or (sidecar) in a file of its own.
        if self._t0 is None:
            self._t0 = chunk.t
        t = max(chunk.t - self._t0, 0.0)
        # Clocks never run backwards in a log; a replayed log looping round would.
        t = max(t, self._last_t) if self._last_t > -math.inf else t
        self._last_t = t
        record: dict = {"t": round(t, 6)}
        if self.sidecar:
            name = f"{self._sidecar_count:06d}.bin"
            self._sidecar_count += 1
            folder = sidecar_dir(self.path)
            tmp = folder / (name + ".tmp")
            tmp.write_bytes(chunk.data)
            os.replace(tmp, folder / name)
            record["file"] = f"{folder.name}/{name}"
        else:
            record["data"] = chunk.data.hex()
        if chunk.meta:
            record["meta"] = chunk.meta
        return json.dumps(record, separators=(", ", ": ")).encode() + b"\n"

    def __call__(self, chunk: Chunk) -> None:
        """So a writer can be passed straight to ``Device.add_listener``."""
        self.write(chunk)

    def _put(self, line: str) -> None:
        self._stream.write(line.encode() + b"\n")
        self._dirty = True

    def _flush_locked(self) -> None:
        if self._dirty:
            if self._gzip:
                self._stream.flush()  # Z_SYNC_FLUSH: everything so far is decodable
            self._raw.flush()
            self._dirty = False

    def _flush_now(self) -> None:
        with self._lock:
            self._flush_locked()

    def _flush_loop(self) -> None:
        while not self._stop.wait(FLUSH_INTERVAL):
            with self._lock:
                if self._closed:
                    return
                try:
                    self._flush_locked()
                except OSError as err:  # e.g. disk full: reported by the next write
                    self._error = err
                    return

    def close(self) -> None:
        """Flush and close (the gzip trailer is written here)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                if self._gzip:
                    self._stream.close()
                self._raw.flush()
                try:
                    os.fsync(self._raw.fileno())
                except OSError as err:
                    # A pipe or a character device (a log read live by another program) has
                    # nothing to sync: EINVAL. Everything was written; any other error counts.
                    if err.errno != errno.EINVAL:
                        raise
            finally:
                self._raw.close()
        self._stop.set()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LogReader:
    """Read a device log: ``header`` at once, then iterate :class:`Chunk` records.

    Parameters
    ----------
    path : path-like
        A ``.jsonl`` or ``.jsonl.gz`` log (compression is also recognized by content).

    Attributes
    ----------
    header : dict
        The validated header.
    truncated : bool
        After iteration: True if the log ended in a cut record (that record is
        dropped; everything before it was yielded).
    count : int
        Records yielded so far.
    """

    def __init__(self, path) -> None:
        self.path = Path(path)
        self.truncated = False
        self.truncated_line: int | None = None
        self.count = 0
        if not self.path.is_file():
            raise FileFormatError(self.path, "no such device log (check the path; logs end in .jsonl or .jsonl.gz)")
        lines = self._lines()
        try:
            first = next(lines)
        except StopIteration:
            raise FileFormatError(self.path, "empty file, not a puppet device log", line=1) from None
        text, _complete = first
        try:
            header = parse_json(text)
        except (ValueError, UnicodeDecodeError):
            raise FileFormatError(
                self.path, f'not a puppet device log (line 1 is not a JSON header with "format": "{FORMAT}")', line=1
            ) from None
        self.header = validate_header(header, self.path)
        lines.close()

    def _open_binary(self):
        raw = open(self.path, "rb")  # noqa: SIM115 - closed by the caller
        magic = raw.read(2)
        raw.seek(0)
        if magic == _GZIP_MAGIC:
            return gzip.GzipFile(fileobj=raw, mode="rb"), raw
        return raw, raw

    def _lines(self) -> Generator[tuple[bytes, bool], None, None]:
        """Yield ``(line, complete)``; a cut gzip stream ends like a cut line."""
        stream, raw = self._open_binary()
        try:
            while True:
                try:
                    line = stream.readline()
                except EOFError:
                    # gzip stream without its end marker: the recorder died; what was
                    # flushed has been read, and a partial line (if any) was returned before.
                    self.truncated = True
                    return
                except (OSError, zlib.error) as err:  # gzip.BadGzipFile is an OSError
                    raise FileFormatError(self.path, f"corrupt compressed data after line {self.count + 1}, "
                                          f"cannot decompress ({err})") from None
                if not line:
                    return
                complete = line.endswith(b"\n")
                yield line, complete
        finally:
            raw.close()

    def __iter__(self) -> Iterator[Chunk]:
        self.truncated = False
        self.count = 0
        last_t = -math.inf
        base = self.path.parent
        lines = self._lines()
        next(lines, None)  # header, validated in __init__
        pending: tuple[int, bytes, bool] | None = None
        number = 1
        for text, complete in lines:
            number += 1
            pending = (number, text, complete)
            if not complete:
                break  # only the very last line can lack its newline
            chunk = self._record(number, text, complete, base, last_t)
            pending = None
            if chunk is None:
                continue
            last_t = chunk.t
            self.count += 1
            yield chunk
        if pending is not None:
            number, text, complete = pending
            chunk = self._record(number, text, complete, base, last_t)
            if chunk is not None:
                self.count += 1
                yield chunk

    def _record(self, number: int, text: bytes, complete: bool, base: Path, last_t: float) -> Chunk | None:
        stripped = text.strip()
        if not stripped:
            return None
        try:
            record = parse_json(stripped)
        except (ValueError, UnicodeDecodeError):
            if not complete:
                self.truncated = True
                self.truncated_line = number
                return None
            raise FileFormatError(self.path, "not a JSON record", line=number) from None
        if not isinstance(record, dict):
            raise FileFormatError(self.path, 'a record must be a JSON object {"t": ..., "data": ...}', line=number)
        t = record.get("t")
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise FileFormatError(self.path, '"t" must be a number of seconds', field="t", line=number)
        if t < last_t:
            raise FileFormatError(
                self.path, f"time runs backwards ({t} s after {last_t} s); records must be in time order",
                field="t", line=number,
            )
        meta = record.get("meta")
        if meta is not None and not isinstance(meta, dict):
            raise FileFormatError(self.path, '"meta" must be an object', field="meta", line=number)
        if "data" in record:
            hexdata = record["data"]
            if not isinstance(hexdata, str):
                raise FileFormatError(self.path, '"data" must be a hex string', field="data", line=number)
            try:
                data = bytes.fromhex(hexdata)
            except ValueError:
                raise FileFormatError(self.path, f"bad hex bytes {hexdata[:40]!r}", field="data", line=number) from None
        elif "file" in record:
            data = self._payload(record["file"], base, number)
        else:
            raise FileFormatError(self.path, 'a record needs "data" (hex) or "file"', line=number)
        return Chunk(float(t), data, meta)

    def _payload(self, name, base: Path, number: int) -> bytes:
        if not isinstance(name, str) or not name or os.path.isabs(name) or ".." in Path(name).parts:
            raise FileFormatError(self.path, f"bad payload name {name!r} (must be relative, inside the log's folder)",
                                  field="file", line=number)
        target = base / name
        try:
            return target.read_bytes()
        except OSError as err:
            raise FileFormatError(self.path, f"payload {name} is missing ({err.strerror})", field="file",
                                  line=number) from None

    def chunks(self) -> list[Chunk]:
        """All records at once."""
        return list(self)

    def duration(self) -> float:
        """Time of the last record, seconds (reads the whole log)."""
        t = 0.0
        for chunk in self:
            t = chunk.t
        return t


def read_log(path) -> tuple[dict, list[Chunk], bool]:
    """``(header, chunks, truncated)`` of a whole log."""
    reader = LogReader(path)
    chunks = reader.chunks()
    return reader.header, chunks, reader.truncated
