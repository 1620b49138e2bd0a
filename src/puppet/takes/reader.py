"""Reading takes (repairing the ones a crash cut is :mod:`puppet.takes.repair`).

:func:`parse` reads a take file in one pass (one ``json.loads`` over all lines, then
whole-array checks), falling back to checking record by record only to name the
damaged line and field. A last line cut by a crash is dropped; anything else is a
:class:`~puppet.errors.FileFormatError` naming the file and line — or, for
:func:`puppet.takes.repair.repair`, a line to drop.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import atomic
from ..errors import FileFormatError, PuppetError
from ..schema import parse_json
from .format import FORMAT, LAYERED_VERSION, PLACEMENT_FIELD, SCENE_VERSION, VERSION, Event
from .schema import MAX_HANDLE, MAX_SECONDS, check_event, check_header

#: (times (N,), handles (N, 3), placements (N, 3) or None, events) of well-formed records.
_Records = tuple[np.ndarray, np.ndarray, "np.ndarray | None", list[Event]]


@dataclass
class _Parsed:
    header: dict[str, Any]
    times: np.ndarray
    handles: np.ndarray
    placements: np.ndarray | None
    events: list[Event]
    truncated: bool
    bad_lines: list[tuple[int, str]]  # (line number, problem) of damaged lines (only when lenient)
    good_lines: list[bytes]  # the raw bytes of every good line (for repair)


def parse(path: Path, lenient: bool) -> _Parsed:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise PuppetError(f"{path}: no such take file") from None
    except IsADirectoryError:
        raise PuppetError(f"{path}: is a folder, not a take file") from None
    except OSError as err:
        raise PuppetError(f"{path}: cannot read the take: {err.strerror}") from None

    # A power cut can leave the file's tail as zero bytes (the size was updated, the data not).
    stripped = raw.rstrip(b"\x00")
    truncated = len(stripped) != len(raw)
    lines = stripped.split(b"\n")
    if lines and lines[-1] == b"":
        lines.pop()
    if not lines:
        raise FileFormatError(path, "empty file, not a puppet take", line=1)

    header = parse_header(path, lines[0])

    # Parse all lines at once (one json.loads of a JSON array is ~5× faster than one per
    # line); only when that fails, find the damaged lines one by one.
    body = lines[1:]
    objs = None
    objs = _loads_all(body)
    if objs is None and body and not stripped.endswith(b"\n"):
        # The usual crash: only the last line is cut. Drop it and parse the rest at once.
        objs = _loads_all(body[:-1])
        if objs is not None:
            body = body[:-1]
            truncated = True

    bad: list[tuple[int, str]] = []
    good_idx: list[int] = []
    if objs is None:
        objs = []
        for i, line in enumerate(body):
            lineno = i + 2
            try:
                obj = parse_json(line)
                if not isinstance(obj, dict):
                    raise ValueError("not an object")
            except (ValueError, UnicodeDecodeError):
                if i == len(body) - 1 and not stripped.endswith(b"\n"):
                    truncated = True  # the crash cut the last line: drop it
                    continue
                if not lenient:
                    raise FileFormatError(
                        path, "damaged line, not a JSON object (run `puppet take repair` to drop it)", line=lineno
                    ) from None
                bad.append((lineno, "not a JSON object"))
                continue
            objs.append(obj)
            good_idx.append(i)
    else:
        good_idx = list(range(len(body)))

    fast = _records_fast(objs)
    if fast is not None:
        times_a, handles_a, placements_a, events = fast
        return _Parsed(header, times_a, handles_a, placements_a, events, truncated, bad,
                       [lines[0]] + [body[i] for i in good_idx])

    # Something is wrong somewhere: check record by record to name the line and field.
    times: list[float] = []
    handles: list[Any] = []
    placements: list[Any] = []
    events = []
    have_placement = False
    last_t = -math.inf
    keep: list[int] = []
    for obj, i in zip(objs, good_idx):
        lineno = i + 2
        try:
            t = obj.get("t")
            if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
                raise _Bad("t", "must be a finite number of seconds")
            if not 0 <= t <= MAX_SECONDS:
                raise _Bad("t", f"must be between 0 and {MAX_SECONDS:g} seconds, got {t:g}")
            if t < last_t:
                raise _Bad("t", f"goes back in time ({t} after {last_t})")
            if "event" in obj:
                kind = obj["event"]
                if not isinstance(kind, str):
                    raise _Bad("event", "must be a string")
                data = {k: v for k, v in obj.items() if k not in ("t", "event")}
                try:
                    check_event(kind, data, path, lineno)
                except FileFormatError as err:
                    raise _Bad(err.field, err.problem) from None
                events.append(Event(float(t), kind, data, len(times)))
            elif "handle" in obj:
                h = obj["handle"]
                if not (isinstance(h, list) and len(h) == 3 and all(_is_num(v) for v in h)):
                    raise _Bad("handle", "must be a list of 3 finite numbers (metres)")
                if max(abs(v) for v in h) > MAX_HANDLE:
                    raise _Bad("handle", f"must be within ±{MAX_HANDLE:g} m, got {h}")
                r = obj.get(PLACEMENT_FIELD)
                if r is not None:
                    if not (isinstance(r, list) and len(r) == 3 and all(_is_num(v) for v in r)
                            and max(abs(v) for v in r) <= MAX_HANDLE):
                        raise _Bad(PLACEMENT_FIELD, f"must be [x, z, heading] (metres, radians) within ±{MAX_HANDLE:g}")
                    have_placement = True
                times.append(float(t))
                handles.append(h)
                placements.append(r)
            else:
                raise _Bad(None, "neither a sample (handle) nor an event")
            last_t = float(t)
        except _Bad as err:
            if not lenient:
                raise FileFormatError(path, err.problem, err.field, line=lineno) from None
            bad.append((lineno, err.problem))
            continue
        keep.append(i)

    times_a = np.asarray(times, dtype=np.float64)
    handles_a = np.asarray(handles, dtype=np.float64).reshape(-1, 3)
    placements_a = None
    if have_placement:
        # Samples without a placement keep the previous one (the character stood still).
        placements_a = np.zeros((len(placements), 3))
        last = np.zeros(3)
        for i, r in enumerate(placements):
            if r is not None:
                last = np.asarray(r, dtype=np.float64)
            placements_a[i] = last
    return _Parsed(header, times_a, handles_a, placements_a, events, truncated, bad,
                   [lines[0]] + [body[i] for i in keep])


def _loads_all(body: list[bytes]) -> list[dict[str, Any]] | None:
    """All lines as JSON objects in one parse, or None if any line is not one."""
    if not body:
        return []
    try:
        objs: list[Any] = parse_json(b"[" + b",".join(body) + b"]")
    except (ValueError, UnicodeDecodeError):
        return None
    if len(objs) != len(body) or not all(isinstance(o, dict) for o in objs):
        return None
    return objs


def _numeric(values: list[Any], shape_tail: tuple[int, ...]) -> np.ndarray | None:
    """``values`` as a finite float array of shape (N, *shape_tail), or None if they are not."""
    try:
        arr = np.array(values)
    except (ValueError, TypeError):
        return None
    if arr.dtype.kind not in "fiu" or arr.shape[1:] != shape_tail:
        return None
    arr = arr.astype(np.float64, copy=False)
    return arr if np.all(np.isfinite(arr)) else None


def _records_fast(objs: list[dict[str, Any]]) -> _Records | None:
    """Samples and events of well-formed records, checked with whole-array operations.

    About 5× faster than checking each record in Python; returns None at the first
    doubt so the record-by-record path can name the bad line.
    """
    n = len(objs)
    if n == 0:
        return np.empty(0), np.empty((0, 3)), None, []
    is_event = ["event" in o for o in objs]
    t_all = _numeric([o.get("t") for o in objs], ())
    if t_all is None or np.any(np.diff(t_all) < 0) or not (0 <= t_all.min() and t_all.max() <= MAX_SECONDS):
        return None
    samples = [o for o, e in zip(objs, is_event) if not e]
    if any("handle" not in o for o in samples):
        return None
    handles = _numeric([o["handle"] for o in samples], (3,)) if samples else np.empty((0, 3))
    if handles is None or (handles.size and np.abs(handles).max() > MAX_HANDLE):
        return None
    placements = None
    raw_placements = [o.get(PLACEMENT_FIELD) for o in samples]
    have = np.array([r is not None for r in raw_placements], dtype=bool)
    if have.any():
        given = _numeric([r for r in raw_placements if r is not None], (3,))
        if given is None or np.abs(given).max() > MAX_HANDLE:
            return None
        # Samples without a placement keep the previous one (zeros before the first).
        placements = np.zeros((len(samples) + 1, 3))
        placements[1:][have] = given
        last = np.maximum.accumulate(np.where(have, np.arange(1, len(samples) + 1), 0))
        placements = placements[last]
    events: list[Event] = []
    count = 0
    for o, e, t in zip(objs, is_event, t_all):
        if e:
            if not isinstance(o["event"], str):
                return None
            try:
                check_event(o["event"], {k: v for k, v in o.items() if k not in ("t", "event")}, "", None)
            except FileFormatError:
                return None  # the record-by-record pass names the line and field
            events.append(Event(float(t), o["event"], {k: v for k, v in o.items() if k not in ("t", "event")},
                                count))
        else:
            count += 1
    times = t_all[~np.array(is_event, dtype=bool)]
    return times, handles, placements, events


class _Bad(Exception):
    def __init__(self, field: str | None, problem: str):
        self.field = field
        self.problem = problem


def _is_num(v: object) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _cut_header(path: Path) -> str:
    """What to say about a take whose header line (it holds the rig) ends mid-way.

    With the raw device log(s) beside it, how to make the take again from them: a plain
    take's log with the rig; the logs of a layered or scene take (their headers say
    where the take started, ``take_start``) into the layered rig or the scene.
    """
    from .format import devlogs_beside

    text = "the take looks cut off inside its header line, which holds the rig: it cannot be repaired"
    logs = devlogs_beside(path)
    if not logs:
        return text
    tracks = len(logs) > 1 or "take_start" in _first_line(logs[0])
    names = " ".join(str(p) for p in logs)
    if not tracks:
        return text + f"; make it again from its device log: puppet replay {names} --speed 0 --headless --record NEW"
    return (text + f"; make it again from its device log{'s' if len(logs) > 1 else ''}: puppet replay {names} "
            "--rig RIG --speed 0 --headless --record NEW (RIG: the layered rig it was recorded with; a scene "
            "take: --scene SCENE instead of --rig)")


def _first_line(path: Path) -> dict[str, Any]:
    """The JSON object on a file's first line ({} when there is none): a device log's header, for its fields."""
    try:
        with open(path, "rb") as f:
            head = parse_json(f.readline(1 << 20))
    except (OSError, ValueError, UnicodeDecodeError):
        return {}
    return head if isinstance(head, dict) else {}


def parse_header(path: Path, line: bytes) -> dict[str, Any]:
    try:
        header = parse_json(line)
    except json.JSONDecodeError as err:
        if err.pos >= len(line.rstrip()) and FORMAT.encode() in line[:200]:
            raise FileFormatError(path, _cut_header(path), line=1) from None
        raise FileFormatError(path, "not a puppet take (the first line is not a JSON header)", line=1) from None
    except (ValueError, UnicodeDecodeError):
        raise FileFormatError(path, "not a puppet take (the first line is not a JSON header)", line=1) from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        fmt = header.get("format") if isinstance(header, dict) else None
        raise FileFormatError(
            path, f"not a puppet take (format {fmt!r}, expected {FORMAT!r})", "format", line=1
        )
    version = header.get("version")
    if version == SCENE_VERSION and isinstance(header.get("scene"), dict):
        raise FileFormatError(path, "this is a scene take (several characters): open it with "
                              "puppet.takes.scene.SceneTake.load (or a command that takes TAKE)", "version", line=1)
    if version != VERSION:
        raise FileFormatError(
            path, f"take version {version!r} is not supported (this puppet reads {VERSION}, {LAYERED_VERSION} "
            f"for layered rigs and {SCENE_VERSION} for scenes); update puppet",
            "version", line=1,
        )
    if not isinstance(header.get("rig"), dict):
        raise FileFormatError(path, "the header has no embedded rig object", "rig", line=1)
    check_header(header, path)
    return header


def write_take_bytes(path: Path, data: bytes) -> None:
    """Write a whole take file atomically (:mod:`puppet.atomic`); disk errors as :class:`PuppetError`."""
    try:
        atomic.write_bytes(path, data)
    except OSError as err:
        raise PuppetError(f"{path}: cannot write: {err.strerror}") from None
