"""The one check of a take file's header and events (combinators: :mod:`puppet.schema`).

The header (line 1) embeds the rig, checked by the rig's own schema on use; events are
checked by kind, so an ``index`` of ``1e400`` or a ``position`` of the wrong shape
is named on its line instead of failing when the event is applied. Samples are
checked in bulk by the take loader itself (whole-array finiteness and bounds).
"""

from __future__ import annotations

from typing import Any

from ..engine.rbf import KERNELS
from ..engine.rig import MAX_POSITION, MAX_SMOOTHING
from ..engine.rotation import METHODS
from ..schema import Const, Field, Free, Integer, List, Nullable, Number, Object, String, Vector, check
from .format import FORMAT, VERSION

#: Longest take, seconds (a week): sample times beyond it are not a recording, and
#: resampling such a take would allocate without bound.
MAX_SECONDS = 7 * 24 * 3600.0
#: Handles and ground placements are within ±this many metres (as rig keys).
MAX_HANDLE = MAX_POSITION

_DEVICE = Object({
    "kind": String(max_len=200), "spec": String(), "model": String(), "path": String(),
    "vendor_id": Nullable(Integer(ge=0, le=0xFFFF)), "product_id": Nullable(Integer(ge=0, le=0xFFFF)),
    "protocol": String(max_len=200), "note": String(),
}, extra="keep", expected="an object describing the device")

#: ``meta``: free-form, but the fields puppet itself reads are checked.
_META = Object({
    "walk": Nullable(Object({"feet": List(String(nonempty=True, max_len=200), 2, 2)}, extra="keep")),
}, extra="keep", expected="an object")

HEADER_SCHEMA = Object({
    "format": Field(Const(FORMAT), required=True),
    "version": Field(Const(VERSION), required=True),
    # The embedded rig is checked by the rig's own schema when it is first used
    # (Take.rig), so a take with a damaged rig still loads its samples.
    "rig": Field(Free(depth=12, kind=dict), required=True),
    "device": Nullable(_DEVICE),
    "started": Nullable(String(max_len=100)),
    "devlog": Nullable(String(nonempty=True, max_len=4096)),
    "puppet": Nullable(String(max_len=100)),
    "meta": Nullable(_META),
}, extra="keep", expected="a take header object")

#: A layered or scene take's raw device logs (``devlogs``) and each track's provenance.
_FILE = String(nonempty=True, max_len=4096)
_DEVLOGS = Object({
    "devlogs": Nullable(List(Object({"file": Field(_FILE, required=True), "device": String(),
                                     "take_start": Number(ge=-MAX_SECONDS, le=MAX_SECONDS)}, extra="keep",
                                    expected="a device log object with its file"), 0, 10_000)),
}, expected="a take header object")
_TRACK = Object({
    "devlog": Nullable(_FILE),
    "copied_from": Nullable(Object({"take": Nullable(_FILE), "devlog": Nullable(_FILE)}, extra="keep")),
}, expected="a track object")

_INDEX = Field(Integer(ge=0, le=10_000_000), required=True)
_POSITION = Field(Vector(3, MAX_POSITION), required=True)
_POSE = Object({
    "root": Field(Vector(3, MAX_POSITION), required=True),
    "rotations": Field(List(List(Vector(3, 2.0), 3, 3), 1, 10_000, expected="a list of 3×3 matrices"),
                       required=True),
}, expected="a pose object with root and rotations")

#: Events puppet reads, by kind; other kinds are kept as free-form data.
EVENT_SCHEMAS = {
    "key_set": Object({"index": _INDEX, "position": _POSITION, "pose": Field(_POSE, required=True)},
                      extra="keep"),
    "key_removed": Object({"index": _INDEX}, extra="keep"),
    "key_moved": Object({"index": _INDEX, "position": _POSITION}, extra="keep"),
    "settings": Object({"kernel": String(choices=tuple(KERNELS)), "orthonormalize": String(choices=METHODS),
                        "smoothing": Number(ge=0, le=MAX_SMOOTHING)}, extra="keep"),
    "marker": Object({"label": String(max_len=1000)}, extra="keep"),
}
_FREE_EVENT = Free(depth=8, kind=dict)


def check_header(header: Any, source: Any) -> dict[str, Any]:
    """The header, checked; a bad field is a FileFormatError naming ``source``, line 1 and the field."""
    checked: dict[str, Any] = check(HEADER_SCHEMA, header, source, line=1)
    return checked


def check_track_header(header: dict[str, Any], source: Any) -> None:
    """A layered or scene take's header: its ``devlogs`` and each track's raw log and provenance (the tracks'
    other fields are checked by the take's reader, which knows the rig's layers)."""
    check(_DEVLOGS, {"devlogs": header.get("devlogs")}, source, line=1)  # (the rest is checked by its reader)
    tracks = header.get("tracks")
    for i, spec in enumerate(tracks if isinstance(tracks, list) else []):
        if isinstance(spec, dict):
            mine = {k: spec[k] for k in ("devlog", "copied_from") if k in spec}
            check(_TRACK, mine, source, f"tracks[{i}]", line=1)


def check_event(kind: str, data: dict[str, Any], source: Any, line: int | None) -> dict[str, Any]:
    """An event's fields (without ``t`` and ``event``), checked for its kind."""
    checked: dict[str, Any] = check(EVENT_SCHEMAS.get(kind, _FREE_EVENT), data, source, line=line)
    return checked
