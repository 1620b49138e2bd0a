"""The take file format, in one place: header, sample line, event kinds, names.

File format (JSON Lines, UTF-8, one JSON object per line)
---------------------------------------------------------
Line 1 is the header::

    {"format": "puppet-take", "version": 1, "rig": {<Rig.to_dict()>},
     "device": {<DeviceInfo fields>} | null, "started": "2026-12-13T02:40:00.123+00:00",
     "devlog": "take1.devlog.jsonl" | null, "puppet": "0.1.0", "meta": {...}}

``devlog`` is the raw device log recorded beside the take, relative to the take's
folder. Then, in the order they happened, samples and events::

    {"t": 0.016, "handle": [0.1, 1.2, 0.3]}
    {"t": 0.032, "handle": [0.1, 1.2, 0.3], "root": [0.5, -1.0, 0.25]}
    {"t": 1.500, "event": "key_set", "index": 6, "position": [...], "pose": {...}}

- ``t`` is seconds since the take started, non-decreasing.
- ``handle`` is the rig's input in metres, in the *character's* frame (what
  :meth:`puppet.Rig.pose_at` is given).
- ``root`` (optional) is the sample's ground **placement** ``[x, z, heading]``,
  metres and radians about +Y (:mod:`puppet.engine.placement`): the character's world
  transform is ``T(x, 0, z) · R_y(heading)`` applied to the rig's pose (paper §3.2:
  when the character walks, what drives the pose is the handle relative to the
  body). The field keeps its first name so every take ever written still reads.
- Events (``"event"``): ``key_set`` (``index``, ``position``, ``pose``),
  ``key_removed`` (``index``), ``key_moved`` (``index``, ``position``),
  ``settings`` (any of ``kernel``, ``orthonormalize``, ``smoothing``),
  ``gap_start`` / ``gap_end`` (the device vanished / came back; the handle holds
  meanwhile), ``marker`` (``label``), ``stance`` (walking). Unknown events are kept
  and ignored.

Names: a take is ``NAME.take.jsonl`` and its raw device log ``NAME.devlog.jsonl``
beside it (a layered or scene take recorded from several devices: one log per device,
``NAME.dev1.devlog.jsonl``, ``NAME.dev2.devlog.jsonl``…, :func:`devlog_paths_for`); names
are never reused (:func:`next_free_path`, :func:`free_take_path`).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import glob
import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..engine.skeleton import Pose
from ..errors import FileFormatError

if TYPE_CHECKING:
    from ..atomic import PathLike
    from ..engine.rig import Rig

FORMAT = "puppet-take"
VERSION = 1
#: The version of a layered rig's take (:mod:`puppet.takes.layered`); a plain rig's stays 1.
LAYERED_VERSION = 2
#: The version of a scene's take (:mod:`puppet.takes.scene`): several characters' tracks.
SCENE_VERSION = 3
#: Every event kind a take may contain (the writer refuses others, to catch typos).
EVENT_KINDS = (
    "key_set",
    "key_removed",
    "key_moved",
    "settings",
    "gap_start",
    "gap_end",
    "marker",
    "stance",  # walking: the planted handle passed to foot ``foot``; ``mirror`` = its key set is mirrored
)
#: Events that change the rig, replayed by :meth:`puppet.takes.Take.poses` when no rig is given.
RIG_EVENTS = ("key_set", "key_removed", "key_moved", "settings")
RIG_SETTINGS = ("kernel", "orthonormalize", "smoothing")
#: The file suffix takes are given by convention.
SUFFIX = ".take.jsonl"
#: The raw device log's suffix, beside its take.
DEVLOG_SUFFIX = ".devlog.jsonl"
#: A sample's placement field on disk (named before "placement" was; kept so old takes read).
PLACEMENT_FIELD = "root"


# ---------------------------------------------------------------------------------
# JSON
# ---------------------------------------------------------------------------------
def pose_to_json(pose: Pose) -> dict[str, Any]:
    """A single pose as plain JSON: ``{"root": [3], "rotations": [m × [[3], [3], [3]]]}``."""
    return {
        "root": [float(v) for v in np.asarray(pose.root).reshape(3)],
        "rotations": np.asarray(pose.rotations, dtype=np.float64).tolist(),
    }


def pose_from_json(data: Any, m: int, source: object, field: str) -> Pose:
    """Inverse of :func:`pose_to_json` for a skeleton of ``m`` joints."""
    if not isinstance(data, dict):
        raise FileFormatError(source, "pose must be an object with root and rotations", field)
    try:
        root = np.asarray(data["root"], dtype=np.float64)
        rot = np.asarray(data["rotations"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise FileFormatError(source, "pose needs numeric 'root' and 'rotations'", field) from None
    if root.shape != (3,) or rot.shape != (m, 3, 3):
        raise FileFormatError(
            source, f"pose must have root (3,) and rotations ({m}, 3, 3), got {root.shape} and {rot.shape}", field
        )
    if not (np.all(np.isfinite(root)) and np.all(np.isfinite(rot))):
        raise FileFormatError(source, "pose values must be finite", field)
    return Pose(root, rot)


def _json_default(obj: object) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Pose):
        return pose_to_json(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serializable")


def dumps(obj: object) -> str:
    """One compact JSON line (no newline); NaN is refused (it is not JSON)."""
    return json.dumps(obj, separators=(",", ":"), default=_json_default, allow_nan=False)


# ---------------------------------------------------------------------------------
# Lines
# ---------------------------------------------------------------------------------
def _rig_dict(rig: Rig | dict[str, Any]) -> dict[str, Any]:
    if isinstance(rig, dict):
        return rig
    from ..engine.rig import Rig

    if not isinstance(rig, Rig):
        raise TypeError("rig must be a puppet.Rig or a rig dict (Rig.to_dict())")
    return rig.to_dict()


def _device_dict(device_info: object) -> dict[str, Any] | None:
    if device_info is None:
        return None
    if dataclasses.is_dataclass(device_info) and not isinstance(device_info, type):
        return dataclasses.asdict(device_info)
    if isinstance(device_info, dict):
        return dict(device_info)
    raise TypeError("device_info must be a DeviceInfo, a dict or None")


def header(rig: Rig | dict[str, Any], device_info: object = None, *, started: _dt.datetime | None = None,
           devlog: str | None = None, meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """The header (line 1) of a take recorded against ``rig`` (a :class:`puppet.Rig` or its dict)."""
    from .. import __version__

    out: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "rig": _rig_dict(rig),
        "device": _device_dict(device_info),
        "started": started_now(started),
        "devlog": devlog,
        "puppet": __version__,
    }
    if meta:
        out["meta"] = meta
    return out


def started_now(started: _dt.datetime | None = None) -> str:
    """A header's ``started``: ``started`` (default now, UTC) in ISO 8601 to the millisecond."""
    return (started or _dt.datetime.now(_dt.UTC)).isoformat(timespec="milliseconds")


def sample_line(t: float, handle: Iterable[float], placement: Iterable[float] | None = None) -> str:
    """One sample as its line (no newline): 1 µs and 1 µm resolution.

    Hand-formatted (a few µs even at 1 kHz). Raises ValueError for values that are
    not finite (they are not JSON and would make the take unreadable).
    """
    x, y, z = (float(v) for v in handle)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"take sample at t={t}: handle {handle!r} is not finite")
    line = f'{{"t":{t:.6f},"handle":[{x:.6f},{y:.6f},{z:.6f}]'
    if placement is not None:
        px, pz, h = (float(v) for v in placement)
        if not (math.isfinite(px) and math.isfinite(pz) and math.isfinite(h)):
            raise ValueError(f"take sample at t={t}: placement {placement!r} is not finite")
        line += f',"{PLACEMENT_FIELD}":[{px:.6f},{pz:.6f},{h:.6f}]'
    return line + "}"


@dataclass(frozen=True)
class Event:
    """An event in a take: ``t`` seconds, ``kind``, its fields, and ``sample_index``
    (how many samples came before it in the file, so rig changes apply exactly
    where they happened)."""

    t: float
    kind: str
    data: dict[str, Any] = field(default_factory=dict)
    sample_index: int = 0

    def to_json(self) -> dict[str, Any]:
        return event_record(self.t, self.kind, self.data)


def event_record(t: float, kind: str, data: dict[str, Any]) -> dict[str, Any]:
    """An event as its JSON object: ``{"t", "event", **data}``."""
    return {"t": round(float(t), 6), "event": kind, **data}


def check_event(kind: str, data: dict[str, Any]) -> None:
    """Raise ValueError for an event kind not in :data:`EVENT_KINDS` or a reserved field."""
    if kind not in EVENT_KINDS:
        raise ValueError(f"unknown take event {kind!r} (known: {', '.join(EVENT_KINDS)})")
    for reserved in ("t", "event"):
        if reserved in data:
            raise ValueError(f"take event field {reserved!r} is reserved")


# ---------------------------------------------------------------------------------
# Names
# ---------------------------------------------------------------------------------
def _split_name(name: str) -> tuple[str, str]:
    suffix = SUFFIX if name.endswith(SUFFIX) else Path(name).suffix
    return (name[: len(name) - len(suffix)] if suffix else name), suffix


def next_free_path(path: PathLike, taken: Callable[[Path], bool] | None = None) -> Path:
    """``path`` if it is free, else ``name-2.take.jsonl``, ``name-3…`` (never overwrite).

    ``taken(candidate)`` says whether a name is in use (default: the file exists).
    """
    first = Path(path)
    used = taken or Path.exists
    if not used(first):
        return first
    stem, suffix = _split_name(first.name)
    n = 2
    while True:
        cand = first.with_name(f"{stem}-{n}{suffix}")
        if not used(cand):
            return cand
        n += 1


def devlog_path_for(take_path: PathLike) -> Path:
    """Where the raw device log of a take goes: ``NAME.take.jsonl`` → ``NAME.devlog.jsonl``."""
    take = Path(take_path)
    name = take.name
    for suffix in (SUFFIX, ".jsonl"):
        if name.endswith(suffix):
            return take.with_name(name[: -len(suffix)] + DEVLOG_SUFFIX)
    return take.with_name(name + DEVLOG_SUFFIX)


def devlog_paths_for(take_path: PathLike, devices: int) -> list[Path]:
    """Where the raw device logs of a take recorded from ``devices`` devices go, one per device.

    One device: ``NAME.devlog.jsonl``, as a plain take's (:func:`devlog_path_for`); several:
    ``NAME.dev1.devlog.jsonl``, ``NAME.dev2.devlog.jsonl``… in the order the devices were given.
    """
    one = devlog_path_for(take_path)
    if devices == 1:
        return [one]
    stem = one.name[: -len(DEVLOG_SUFFIX)]
    return [one.with_name(f"{stem}.dev{n}{DEVLOG_SUFFIX}") for n in range(1, devices + 1)]


def devlogs_beside(take_path: PathLike) -> list[Path]:
    """The raw device logs that exist beside a take (:func:`devlog_paths_for`'s names), in device order."""
    one = devlog_path_for(take_path)
    stem = one.name[: -len(DEVLOG_SUFFIX)]
    found = []
    for p in one.parent.glob(f"{glob.escape(stem)}.dev*{DEVLOG_SUFFIX}"):
        n = p.name[len(stem) + 4: -len(DEVLOG_SUFFIX)]
        if n.isdigit():
            found.append((int(n), p))
    return ([one] if one.exists() else []) + [p for _, p in sorted(found)]


def free_take_path(path: PathLike) -> Path:
    """``path``, or the next ``-2``, ``-3``… name for which neither the take nor any device log of it exists."""
    return next_free_path(path, lambda p: p.exists() or bool(devlogs_beside(p)))


def devlog_files(header: dict[str, Any], path: Path | None) -> list[Path]:
    """The raw device logs a take's header names (``devlog``, or a layered / scene take's ``devlogs``), each
    absolute when the take has a ``path`` (they are stored relative to its folder)."""
    names = [str(x.get("file")) for x in header.get("devlogs") or [] if isinstance(x, dict) and x.get("file")]
    if not names and header.get("devlog"):
        names = [str(header["devlog"])]
    return [(path.parent / n) if path else Path(n) for n in names]
