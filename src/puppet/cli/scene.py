"""``puppet scene``: make, check and inspect scene files (several characters in one space).

Also the scene side of ``puppet render`` (a still of every character, or a frame of a
scene take), called from :mod:`puppet.cli.viewer`.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..errors import PuppetError
from .actions import action, group
from .tracks import devlog_lines, devlogs_summary, track_summary, track_text


def register(sub) -> None:
    ss = group(sub, "scene", "make, check and inspect scenes (several characters in one space)",
               "A scene (NAME.scene.json) places several rigs in one space, each under a name with its own ground "
               "placement; puppet edit, live --scene, render and export take it.")
    q = action(ss, "new", cmd_new, "write a scene file from characters given on the command line")
    q.add_argument("out", metavar="SCENE", help="the scene file to write (NAME.scene.json)")
    q.add_argument("--character", action="append", required=True, metavar="NAME=RIG[@X,Z[,HEADING]]",
                   help="a character: its name, its rig (built-in name or rig file) and where it stands "
                        "(metres on the ground; heading in degrees about +Y, 0 = facing +Z); repeat it")
    q.add_argument("--name", default="", help="the scene's name")
    q.add_argument("--force", action="store_true", help="replace SCENE if it exists")
    action(ss, "check", cmd_check, "validate a scene file and every rig it names (exit 0 if good, 2 if not)", "SCENE")
    action(ss, "info", cmd_info, "the characters of a scene: rig, placement, keys", "SCENE")


def parse_character(text: str) -> tuple[str, str, tuple[float, float, float]]:
    """``NAME=RIG[@X,Z[,HEADING_DEG]]`` → (name, rig spec, placement [x, z, heading rad])."""
    name, eq, rest = text.partition("=")
    if not eq or not name or not rest:
        raise PuppetError(f"--character {text!r}: expected NAME=RIG[@X,Z[,HEADING]], e.g. alice=wave@-0.6,0,20")
    spec, at, where = rest.rpartition("@") if "@" in rest else (rest, "", "")
    placement = (0.0, 0.0, 0.0)
    if at:
        try:
            values = [float(v) for v in where.split(",")]
        except ValueError:
            values = []
        if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
            raise PuppetError(f"--character {text!r}: the placement after '@' must be X,Z or X,Z,HEADING "
                              "(metres, degrees)")
        placement = (values[0], values[1], math.radians(values[2]) if len(values) == 3 else 0.0)
    return name, spec, placement


def cmd_new(args) -> int:
    from ..scene import is_scene_file, new_scene

    out = Path(args.out)
    if not is_scene_file(out):
        raise PuppetError(f"{out}: a scene file's name ends in .scene.json (e.g. duet.scene.json)")
    if out.exists() and not args.force:
        raise PuppetError(f"{out} exists; give --force to replace it")
    if not out.absolute().parent.is_dir():
        raise PuppetError(f"{out}: folder {out.absolute().parent} does not exist")
    scene = new_scene([parse_character(text) for text in args.character], name=args.name)
    scene.save(out)
    print(f"wrote {out} ({len(scene)} characters: {', '.join(scene.names)})")
    return 0


def cmd_check(args) -> int:
    from ..scene import Scene

    scene = Scene.load(args.scene)
    for actor in scene.actors:
        for layer in actor.rig.layers:
            layer.rig.refit()
    parts = [f"{a.name} ({sum(len(x.rig) for x in a.rig.layers)} keys)" for a in scene.actors]
    print(f"{args.scene}: ok ({len(scene)} characters: {', '.join(parts)})")
    return 0


def cmd_info(args) -> int:
    from ..scene import Scene

    scene = Scene.load(args.scene)
    print(f"scene {scene.name or args.scene}: {len(scene)} characters")
    for a in scene.actors:
        x, z, heading = a.placement
        sk = a.rig.skeleton
        what = a.ref if a.ref is not None else "(embedded)"
        layers = "" if a.rig.plain else f", layers {', '.join(a.rig.names)}"
        keys = sum(len(x.rig) for x in a.rig.layers)
        print(f"  {a.name}: rig {what}, {sk.name or 'character'} ({len(sk)} joints), {keys} keys{layers}; "
              f"at x {x:+.3f} m, z {z:+.3f} m, heading {math.degrees(heading):+.1f}°")
    return 0


def parse_handles(texts, scene) -> dict:
    """``--handle NAME=X,Y,Z`` (repeated) → {name: (3,)}; names checked against the scene."""
    from .rig import parse_xyz

    out = {}
    for text in texts or []:
        name, eq, xyz = text.partition("=")
        if not eq:
            raise PuppetError(f"--handle {text!r}: for a scene give NAME=X,Y,Z (characters: {', '.join(scene.names)})")
        scene.actor(name)  # names the characters when it is not one
        try:
            out[name] = parse_xyz(xyz)
        except argparse.ArgumentTypeError as err:
            raise PuppetError(f"--handle {text!r}: {err}") from None
    return out


def render_scene(args) -> int:
    """``puppet render SCENE|SCENE_TAKE``: every character in one still."""
    import numpy as np

    from ..takes.scene import SceneTake, is_scene_take
    from ..viewer.renderer import save_png
    from ..viewer.scene_view import render_scene_still

    w, h = args.size
    layer_handles: dict | None = None
    if is_scene_take(args.rig):
        take = SceneTake.load(args.rig)
        if args.handle:
            raise PuppetError("--handle: a scene take's handles are the recorded ones (pick a moment with --time)")
        t = 0.0 if args.time is None else float(args.time)
        if not (math.isfinite(t) and 0 <= t <= take.duration):
            raise PuppetError(f"--time {t:g}: must be within the take, 0..{take.duration:.3f} s")
        scene = take.scene
        at = float(take.times[0]) + t
        layer_handles = {name: np.stack([tr.sample_at([at])[0] for tr in take.tracks_of(name)])
                         for name in scene.names}
        handles = {name: hs[0] for name, hs in layer_handles.items()}
        what = f"at {t:.3f} s"
    else:
        from ..scene import Scene

        if args.time is not None:
            raise PuppetError("--time is for a scene take; a scene file is drawn at its characters' handles")
        scene = Scene.load(args.rig)
        handles = parse_handles(args.handle, scene)
        what = ""
    image, camera, used = render_scene_still(scene, handles, size=(w, h), samples=args.samples,
                                             camera=args.camera, show_keys=not args.no_keys,
                                             show_handle=not args.no_handle, layer_handles=layer_handles)
    if not what:
        what = "handles " + "; ".join(f"{n} {','.join(f'{v:.3f}' for v in hv)}" for n, hv in used.items())
    save_png(image, args.out)
    print(f"wrote {args.out} ({w}x{h}, {len(scene)} characters, {what}, camera {camera.to_string()})")
    return 0


def load_scene_take(path):
    import sys

    from ..takes.scene import SceneTake

    take = SceneTake.load(path)
    if take.truncated:
        print(f"puppet: note: {path} was cut off by a crash; the partial last line was skipped", file=sys.stderr)
    return take


def export_scene_take(args, outs) -> int:
    """``puppet export SCENE_TAKE --out …``: every character (:mod:`puppet.export.scene`)."""
    from ..export.scene import export_scene

    if args.rig:
        raise PuppetError("--rig: a scene take's characters each have their own rig (embedded in the take); "
                          "export without --rig")
    if args.size is not None or args.poster is not None:
        raise PuppetError("--size and --poster are for videos, which a scene take cannot export yet")
    take = load_scene_take(args.take)
    frames = len(take.frame_times(args.fps)) if len(take) else 0
    for out in outs:
        options = {"units": args.bvh_units} if out.suffix.lower() == ".bvh" else {}
        written = export_scene(take, out, fps=args.fps, **options)
        for path in written:
            print(f"wrote {path} ({frames} frames at {args.fps:g} fps, {take.duration:.2f} s, "
                  f"{len(take.scene)} characters)" if len(written) == 1 else
                  f"wrote {path} ({frames} frames at {args.fps:g} fps, {take.duration:.2f} s)")
    return 0


def scene_take_info(args) -> int:
    """``puppet take info SCENE_TAKE``: the characters, and which handle drove each."""
    import json

    import numpy as np

    take = load_scene_take(args.take)
    chars = []
    for a in take.scene.actors:
        tracks = []
        for tr in take.tracks_of(a.name):
            tracks.append(track_summary(tr))
        chars.append({"name": a.name, "placement": [round(float(v), 6) for v in a.placement],
                      "rig": a.rig.name or None, "character": a.rig.skeleton.name,
                      "keys": sum(len(x.rig) for x in a.rig.layers), "tracks": tracks})
    s = {"path": str(take.path), "started": take.started, "samples": len(take),
         "duration_s": round(take.duration, 6), "truncated": take.truncated,
         "characters": chars, "driven": take.driven(), "devlogs": devlogs_summary(take),
         "markers": [{"t": e.t, "label": e.data.get("label")} for e in take.markers()]}
    if args.json:
        print(json.dumps(s, indent=1))
        return 0
    lines = [f"take       {s['path']} (scene: {len(chars)} characters)",
             f"started    {s['started'] or '?'}",
             f"samples    {s['samples']} sample times over {s['duration_s']:.3f} s", *devlog_lines(s["devlogs"])]
    for c in chars:
        x, z, heading = c["placement"]
        lines.append(f"character  {c['name']}: {c['character']}, {c['keys']} keys, at x {x:+.3f} z {z:+.3f} "
                     f"heading {np.degrees(heading):+.1f}°")
        for tr in c["tracks"]:
            origin = tr["device"] or ("held (not driven)" if tr["samples"] <= 1 else tr["source"] or "device")
            lines.append(f"  track    {c['name']}/{tr['layer']}: " + track_text(tr, origin))
    if s["markers"]:
        lines.append("markers    " + ", ".join(f"{m['label'] or '?'} @ {m['t']:.3f} s" for m in s["markers"]))
    print("\n".join(lines))
    return 0
