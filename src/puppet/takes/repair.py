"""Repairing a take a crash cut: plain takes line by line, layered and scene takes track by track.

The original is kept beside the take (``NAME.take.jsonl.orig``), the repaired take is
written atomically, and an intact take is left untouched.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from . import layered, reader, scene
from .reader import write_take_bytes

if TYPE_CHECKING:
    from ..atomic import PathLike


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair` did."""

    path: Path
    changed: bool
    samples: int
    events: int
    dropped_lines: tuple[tuple[int, str], ...]  # (line number, problem) of damaged lines removed
    truncated: bool  # a partial last line was removed
    backup: Path | None  # the original, kept beside the take
    tracks: tuple[tuple[str, int], ...] = ()  # a layered take's (layer, samples kept) per track (a scene's: NAME/LAYER)

    def summary(self) -> str:
        kept = f"{self.samples} samples"
        if self.tracks:
            kept += " (" + ", ".join(f"{layer} {n}" for layer, n in self.tracks) + ")"
        if not self.changed:
            return f"{self.path}: take is intact ({kept}, {self.events} events); nothing to repair"
        what = []
        if self.truncated:
            what.append("removed a partial last line")
        if self.dropped_lines:
            lines = ", ".join(str(n) for n, _ in self.dropped_lines[:8])
            more = "…" if len(self.dropped_lines) > 8 else ""
            what.append(f"dropped {len(self.dropped_lines)} damaged line(s) ({lines}{more})")
        return (f"{self.path}: repaired: {'; '.join(what)}; kept {kept} and {self.events} events; "
                f"original saved as {self.backup}")


def repair(path: PathLike) -> RepairReport:
    """Rewrite a take cut by a crash (or with damaged lines) so it loads cleanly.

    The original file is kept beside it as ``<name>.orig`` (never lose data); the
    repaired take is written atomically. An intact take is left untouched.
    The header must be readable: without it there is no rig to interpret the
    samples, and :class:`FileFormatError` is raised.
    """
    take = Path(path)
    if layered.is_layered(take) or scene.is_scene_take(take):  # tracks: each keeps every good sample
        lp = (layered.repair_lines if layered.is_layered(take) else scene.repair_lines)(take)
        samples, events = sum(len(t.times) for t in lp.tracks), len(lp.events)
        tracks = tuple((f"{t.character}/{t.layer}" if t.character else t.layer, len(t.times)) for t in lp.tracks)
        truncated, bad_lines, good_lines = lp.truncated, lp.bad_lines, lp.good_lines
    else:
        p = reader.parse(take, lenient=True)
        samples, events, tracks = len(p.times), len(p.events), ()
        truncated, bad_lines, good_lines = p.truncated, p.bad_lines, p.good_lines
    changed = truncated or bool(bad_lines)
    backup = None
    if changed:
        backup = take.with_name(take.name + ".orig")
        n = 2
        while backup.exists():
            backup = take.with_name(f"{take.name}.orig{n}")
            n += 1
        try:
            os.link(take, backup)  # the rename below leaves this inode as the original
        except OSError:
            shutil.copy2(take, backup)
        write_take_bytes(take, b"\n".join(good_lines) + b"\n")
    return RepairReport(take, changed, samples, events, tuple(bad_lines), truncated, backup, tracks)
