"""Performance capture commands: takes and their exports.

- ``puppet export TAKE --out FILE [--fps N] [--rig RIG]``: BVH, glTF, CSV, MP4/GIF, PNG by suffix.
- ``puppet take info TAKE`` / ``puppet take repair TAKE``.
- ``puppet plot TAKE [--out PNG]``.

Each command is one ``add_<name>(sub)`` function registering its parser and one
``cmd_<name>(args)`` handler; :func:`register` lists them. Heavy modules (numpy,
the rig, matplotlib, the renderer) are imported inside the handlers.
"""

from __future__ import annotations

import argparse
import json
import sys

from .tracks import devlog_lines, devlogs_summary, track_summary, track_text


def register(sub) -> None:
    add_export(sub)
    add_take(sub)
    add_plot(sub)


# -- shared helpers ------------------------------------------------------------------
def _load_take(path):
    from ..takes import Take

    take = Take.load(path)
    if take.truncated:
        print(f"puppet: note: {path} was cut off by a crash; the partial last line was skipped "
              f"(`puppet take repair {path}` rewrites it cleanly)", file=sys.stderr)
    return take


def _load_rig(spec):
    """A plain rig, or a layered one (a rig file with layers) as a LayeredRig."""
    if spec is None:
        return None
    from ..layers import open_layered

    rig = open_layered(spec)
    return rig.layers[0].rig if rig.plain else rig


def _progress(label: str, args):
    from ..progress import Progress

    return Progress(label, enabled=False if getattr(args, "quiet", False) else None)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
        if w < 16 or h < 16 or w > 8192 or h > 8192:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"size must be WIDTHxHEIGHT in pixels (16..8192), e.g. 1280x720, got {text!r}") from None
    return w, h


def _positive_fps(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"fps must be a number, got {text!r}") from None
    if not 0 < v <= 1000:
        raise argparse.ArgumentTypeError(f"fps must be > 0 and ≤ 1000, got {text}")
    return v


# -- puppet export ---------------------------------------------------------------------
def add_export(sub) -> None:
    from ..export import WRITERS

    kinds = ", ".join(WRITERS)
    p = sub.add_parser(
        "export",
        help="export a take to BVH, glTF, CSV, MP4/GIF or a PNG plot",
        description=(f"Export a take by the output's suffix ({kinds}). Poses are computed now from the "
                     "recorded handle trajectory, so a take exported with an edited rig (--rig) "
                     "shows the edited keys without performing again."),
    )
    p.add_argument("take", metavar="TAKE", help="a take file (.take.jsonl)")
    p.add_argument("--out", "-o", required=True, action="append", metavar="FILE",
                   help="output file; its suffix picks the format (repeat for several formats at once)")
    p.add_argument("--fps", type=_positive_fps, default=30.0, help="frames per second of the output (default 30)")
    p.add_argument("--rig", metavar="RIG",
                   help="evaluate with this rig (file or built-in name) instead of the one recorded in the take")
    p.add_argument("--size", type=_size, metavar="WxH", help="video frame size (default 1280x720 MP4, 640x360 GIF)")
    p.add_argument("--poster", metavar="PNG", help="video: also save the middle frame as a PNG")
    p.add_argument("--bvh-units", choices=("m", "cm"), default="m",
                   help="BVH lengths in metres (default; Blender) or centimetres (MotionBuilder, Maya)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    from pathlib import Path

    from ..errors import PuppetError
    from ..export import export, writer_for

    outs = [Path(o) for o in args.out]
    kinds = [writer_for(o) for o in outs]  # an unknown suffix fails before the take is read
    from ..takes.scene import is_scene_take

    if is_scene_take(args.take):
        from .scene import export_scene_take

        return export_scene_take(args, outs)
    options = {}
    if args.size is not None or args.poster is not None:
        if "video" not in kinds:
            raise PuppetError("--size and --poster are for .mp4/.gif exports")
        if args.size is not None:
            options["width"], options["height"] = args.size
        if args.poster is not None:
            options["poster"] = args.poster
    take = _load_take(args.take)
    rig = _load_rig(args.rig)
    frames = len(take.frame_times(args.fps)) if len(take) else 0
    for out, kind in zip(outs, kinds):
        with _progress(f"export {out.name}", args) as progress:
            extra = options if kind == "video" else {"units": args.bvh_units} if kind == "bvh" else {}
            export(take, out, fps=args.fps, rig=rig, progress=progress, **extra)
        print(f"wrote {out} ({frames} frames at {args.fps:g} fps, {take.duration:.2f} s"
              f"{', rig ' + args.rig if args.rig else ''})")
    if options.get("poster"):
        print(f"wrote {options['poster']} (poster frame)")
    return 0


# -- puppet take info / repair -------------------------------------------------------------
def add_take(sub) -> None:
    p = sub.add_parser("take", help="inspect or repair a recorded take",
                       description="Inspect or repair a recorded take (.take.jsonl).")
    tsub = p.add_subparsers(dest="take_command", metavar="ACTION", required=True)
    info = tsub.add_parser("info", help="what a take holds",
                           description="Samples, duration, rate, device, rig, events and gaps of a take.")
    info.add_argument("take", metavar="TAKE")
    info.add_argument("--json", action="store_true", help="print as one JSON object")
    info.set_defaults(func=cmd_take_info)
    rep = tsub.add_parser("repair", help="fix a take cut off by a crash",
                          description=("Drop a partial last line (a crash or power cut while recording) and any "
                                       "damaged lines; the original is kept beside it as TAKE.orig."))
    rep.add_argument("take", metavar="TAKE")
    rep.set_defaults(func=cmd_take_repair)


def take_summary(take) -> dict:
    """The facts ``puppet take info`` shows, as plain JSON values."""
    import numpy as np

    counts: dict[str, int] = {}
    for e in take.events:
        counts[e.kind] = counts.get(e.kind, 0) + 1
    # The embedded rig as its schema checked it (a damaged one is a one-line error naming the take).
    checked = take.rig
    rig = checked.to_dict()
    character = rig.get("character")
    if isinstance(character, dict):
        character = character.get("name") or "embedded"
    devlog = take.devlog
    logs = devlogs_summary(take)
    out = {
        "path": str(take.path) if take.path else None,
        "started": take.started,
        "samples": len(take),
        "duration_s": round(take.duration, 6),
        "rate_hz": round(take.rate, 3),
        "truncated": take.truncated,
        "device": take.device,
        "devlog": str(devlog) if devlog else None,
        "devlog_exists": bool(devlog and devlog.exists()),
        "devlogs": logs,
        "rig": {"name": rig.get("name"), "character": character, "keys": len(rig.get("keys", [])),
                "settings": rig.get("settings")},
        "root_motion": _placements(take) is not None,
        "root_path_m": _root_path(take),
        "events": counts,
        "gaps": [[round(a, 6), round(b, 6)] for a, b in take.gaps()],
        "markers": [{"t": e.t, "label": e.data.get("label")} for e in take.markers()],
    }
    if take.tracks is not None:
        out["rig"]["keys"] = sum(len(x.get("keys", [])) for x in rig.get("layers", []))
        out["rig"]["layers"] = [x.get("name") for x in rig.get("layers", [])]
        out["tracks"] = [track_summary(tr) for tr in take.tracks]
    if len(take):
        h = take.handles
        out["handle_min"] = [round(float(v), 6) for v in h.min(axis=0)]
        out["handle_max"] = [round(float(v), 6) for v in h.max(axis=0)]
        out["handle_path_m"] = round(float(np.linalg.norm(np.diff(h, axis=0), axis=1).sum()), 6) if len(h) > 1 else 0.0
    return out


def _root_path(take) -> float:
    """Metres the character's ground placement travelled (0 for a take without root motion)."""
    import numpy as np

    placements = _placements(take)
    if placements is None or len(placements) < 2:
        return 0.0
    return round(float(np.linalg.norm(np.diff(placements[:, :2], axis=0), axis=1).sum()), 6)


def _placements(take):
    """The take's ground placements: its own, or a layered take's walking track's (None without root motion)."""
    if take.tracks is not None:
        return next((tr.placements for tr in take.tracks if tr.placements is not None), None)
    return take.placements


def root_text(summary: dict) -> str:
    """Whether the root moved, said the same way by ``take info`` and ``replay TAKE``.

    The root is the character's placement on the ground (walking); a keyed pose's own
    root offset (a crouch) is part of the pose, not root motion.
    """
    if not summary["root_motion"]:
        return "fixed (no root motion)"
    return f"moved {summary['root_path_m']:.3f} m on the ground"


def cmd_take_info(args) -> int:
    from ..takes.scene import is_scene_take

    if is_scene_take(args.take):
        from .scene import scene_take_info

        return scene_take_info(args)
    take = _load_take(args.take)
    s = take_summary(take)
    if args.json:
        print(json.dumps(s, indent=1))
        return 0
    dev = s["device"] or {}
    rig = s["rig"]
    lines = [
        f"take       {s['path']}" + ("  (cut off by a crash: run `puppet take repair`)" if s["truncated"] else ""),
        f"started    {s['started'] or '?'}",
        f"samples    {s['samples']} over {s['duration_s']:.3f} s ({s['rate_hz']:.1f} Hz)",
        f"device     {dev.get('spec') or dev.get('kind') or 'none recorded'}"
        + (f" ({dev['model']})" if dev.get("model") else ""),
        *devlog_lines(s["devlogs"]),
        f"rig        {rig['name'] or 'unnamed'}: character {rig['character']}, {rig['keys']} keys"
        + (f", {', '.join(f'{k}={v}' for k, v in rig['settings'].items())}" if rig.get("settings") else ""),
        f"root       {root_text(s)}",
        "events     " + (", ".join(f"{k} {v}" for k, v in sorted(s["events"].items())) or "none"),
    ]
    for tr in s.get("tracks", []):
        lines.append(f"track      {tr['layer']}: " + track_text(tr, tr["device"] or tr["source"] or "device 1"))
    if s["gaps"]:
        lines.append("gaps       " + ", ".join(f"{a:.3f}–{b:.3f} s" for a, b in s["gaps"]))
    if s["markers"]:
        lines.append("markers    " + ", ".join(f"{m['label'] or '?'} @ {m['t']:.3f} s" for m in s["markers"]))
    if "handle_min" in s:
        lo, hi = s["handle_min"], s["handle_max"]
        lines.append("handle     " + "  ".join(f"{a} {low:+.3f}..{h:+.3f}" for a, low, h in zip("xyz", lo, hi))
                     + f" m, path {s['handle_path_m']:.3f} m")
    print("\n".join(lines))
    return 0


def cmd_take_repair(args) -> int:
    from ..takes import repair

    report = repair(args.take)
    print(report.summary())
    return 0


# -- puppet plot -------------------------------------------------------------------------------
def add_plot(sub) -> None:
    p = sub.add_parser("plot", help="plot a take's handle path, keys and joint angles to a PNG",
                       description="Draw the handle path (3D and per axis) with the keys, and the joint "
                                   "angles over time, to a PNG.")
    p.add_argument("take", metavar="TAKE")
    p.add_argument("--out", "-o", metavar="PNG", help="output PNG (default: TAKE's name with .png, beside it)")
    p.add_argument("--rig", metavar="RIG", help="evaluate the joint angles with this rig instead of the take's")
    p.add_argument("--fps", type=_positive_fps, default=60.0, help="sampling of the joint-angle curves (default 60)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_plot)


def cmd_plot(args) -> int:
    from pathlib import Path

    from ..errors import PuppetError
    from ..export import export

    take_path = Path(args.take)
    if args.out:
        out = Path(args.out)
    else:
        name = take_path.name
        for suffix in (".take.jsonl", ".jsonl"):
            if name.endswith(suffix):
                name = name[: -len(suffix)]
                break
        out = take_path.with_name(name + ".png")
    if out.suffix.lower() != ".png":
        raise PuppetError(f"{out}: plots are written as .png")
    from ..takes.scene import is_scene_take

    if is_scene_take(take_path):
        raise PuppetError(f"{take_path}: a scene take (several characters) has no plot yet; export it "
                          "(.csv, .glb, .bvh) or render it (puppet render TAKE --time S)")
    take = _load_take(take_path)
    rig = _load_rig(args.rig)
    with _progress(f"plot {out.name}", args) as progress:
        export(take, out, fps=args.fps, rig=rig, progress=progress)
    print(f"wrote {out}")
    return 0
