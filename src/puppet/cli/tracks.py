"""How ``puppet take info`` describes a take's tracks and raw device logs (layered and scene takes alike)."""

from __future__ import annotations

from typing import Any


def track_summary(tr) -> dict[str, Any]:
    """One track's facts as plain JSON values: layer, source, samples, device, gaps, raw log or where it came from."""
    out: dict[str, Any] = {"layer": tr.layer, "source": tr.source, "samples": int(len(tr.times)),
                           "device": (tr.device or {}).get("spec"),
                           "gaps": [[round(a, 6), round(b, 6)] for a, b in tr.gaps],
                           "devlog": tr.devlog, "copied_from": tr.copied_from}
    if tr.walk is not None:
        out.update(walk=True, footfalls=len(tr.stances))
    return out


def track_text(tr: dict[str, Any], origin: str) -> str:
    """The rest of a track's ``take info`` line after its name: samples, from where, walking, gaps, its log."""
    gaps = ", ".join(f"{a:.3f}–{b:.3f} s" for a, b in tr["gaps"])
    copied = tr.get("copied_from")
    return (f"{tr['samples']} samples from {origin}"
            + (f", walking, {tr['footfalls']} footfalls" if tr.get("walk") else "")
            + (f", gaps {gaps}" if gaps else "")
            + (f", log {tr['devlog']}" if tr.get("devlog") else "")
            + (f", copied from {copied.get('take') or 'an earlier take'}" if copied else ""))


def devlogs_summary(take) -> list[dict[str, Any]]:
    """Every raw device log beside ``take`` (a Take or SceneTake): its path, device and whether it is there."""
    entries = take.header.get("devlogs") or [{} for _ in take.devlogs]
    return [{"path": str(p), "device": e.get("device"), "exists": p.exists()} for p, e in zip(take.devlogs, entries)]


def devlog_lines(logs: list[dict[str, Any]]) -> list[str]:
    """The ``device log`` lines of ``take info``: one per log (``none`` without)."""
    if not logs:
        return ["device log none"]
    return [f"device log {x['path']}" + (f" ({x['device']})" if x["device"] and len(logs) > 1 else "")
            + ("" if x["exists"] else " (missing)") for x in logs]
