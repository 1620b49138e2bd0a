"""``puppet edit`` (the viewer window) and ``puppet render`` (off-screen stills)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import PuppetError


def register(sub) -> None:
    p = sub.add_parser(
        "edit",
        help="open the viewer: drag the handle, pose joints, set keys",
        description=(
            "Open a rig (or a scene, NAME.scene.json: every character shown, one edited at a time) in the "
            "viewer window. RIG is a built-in rig name or a rig file; a .json path "
            "that does not exist yet starts a new rig there (on --character); a character file (hero.glb, .gltf, "
            ".vrm, .bvh) starts a new rig on it, saved as hero.rig.json beside it. Press F1 in the window "
            "for the shortcuts."
        ),
    )
    p.add_argument("rig", nargs="?", metavar="RIG",
                   help="built-in rig name, rig file or character file (default: a new rig)")
    p.add_argument("--character", default="humanoid",
                   help="character of a new rig: built-in name or file (default humanoid)")
    p.add_argument("--size", type=_size, default=(1280, 720), metavar="WxH", help="window size (default 1280x720)")
    p.add_argument("--samples", type=int, default=None,
                   help="multisampling of the 3D view (default: 4 on a GPU, 0 on a software renderer)")
    p.set_defaults(func=_edit)

    r = sub.add_parser(
        "render",
        help="render a rig, a layered rig, a scene, or a moment of a layered or scene take to a PNG without a "
             "window (EGL, no display needed)",
        description="Render RIG with the handle at X,Y,Z to a PNG still, off screen (a rig with layers: every "
                    "layer's handle and keys in its colour, --handle LAYER=X,Y,Z per layer); or every character "
                    "of a scene (NAME.scene.json, --handle NAME=X,Y,Z per character); or a layered take or a "
                    "scene take at --time S.",
    )
    r.add_argument("rig", metavar="RIG|SCENE|TAKE",
                   help="built-in rig name, rig file (with or without layers), scene file, layered take or scene take")
    r.add_argument("--handle", action="append", default=None, metavar="X,Y,Z",
                   help="handle position in metres (default: the first key); a rig with layers: X,Y,Z for every "
                        "layer or LAYER=X,Y,Z, repeated; a scene: NAME=X,Y,Z, repeated, in that character's own "
                        "frame")
    r.add_argument("--layer", default=None, metavar="NAME",
                   help="a rig with layers or a layered take: the layer whose keys are drawn yellow, as the "
                        "window's selected layer (default the lowest); the others' keys are in their colours")
    r.add_argument("--time", type=float, default=None, metavar="S",
                   help="a layered take or a scene take: the moment to draw, seconds from its start (default 0)")
    r.add_argument("--out", required=True, type=Path, metavar="PNG", help="output image")
    r.add_argument("--size", type=_size, default=(1280, 720), metavar="WxH", help="image size (default 1280x720)")
    r.add_argument("--camera", default="frame", metavar="SPEC",
                   help="'frame' (fit everything, default) or e.g. 'yaw=30,pitch=10,distance=4,target=0,1,0,fov=40'; "
                        "fields left out keep their defaults (or the framed values after 'frame,')")
    r.add_argument("--samples", type=int, default=4, help="multisampling (default 4, 0 = off)")
    r.add_argument("--no-keys", action="store_true", help="hide the key balls")
    r.add_argument("--no-handle", action="store_true", help="hide the handle and its shadow")
    r.set_defaults(func=_render)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {text!r}: expected WIDTHxHEIGHT, e.g. 1280x720") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise argparse.ArgumentTypeError(f"size {text!r}: width and height must be 16..8192 pixels")
    return w, h


def parse_handle(text: str):
    """``X,Y,Z`` → three floats; a bad one is a one-line error naming ``--handle``."""
    try:
        return _vec3(text)
    except argparse.ArgumentTypeError as err:
        raise PuppetError(f"--handle: {err}") from None


def _vec3(text: str):
    import math

    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise argparse.ArgumentTypeError(f"{text!r}: expected three numbers X,Y,Z in metres, e.g. 0.3,1.4,0.4")
    return v


def open_for_edit(spec: str | None, character: str):
    """(rig, path) for ``puppet edit``: a built-in rig, an existing file, or a new rig."""
    from ..engine import characters
    from ..engine.rig import Rig
    from ..rigs import names

    if spec is None:
        return Rig(characters.load(character)), None
    if characters.is_file_reference(spec) and not spec.lower().endswith(".json"):
        # a character file (hero.glb): a new rig on it, saved beside it as hero.rig.json
        path, _ = characters.split_options(spec)
        target = path.with_name(path.name.split(".")[0] + ".rig.json")
        return Rig(characters.load(spec)), (None if target.exists() else target)
    p = Path(spec)
    if spec not in names() and p.suffix.lower() == ".json" and not p.exists():
        if not p.parent.exists():
            raise PuppetError(f"{p}: folder {p.parent} does not exist")
        return Rig(characters.load(character)), p
    from ..viewer.layer_edit import open_any

    rig = open_any(spec)  # a rig file with layers opens as a LayeredRig
    return rig, (None if spec in names() else p)


def _edit(args) -> int:
    from ..viewer.window import check_display

    check_display()  # before loading anything heavy: say "no display" in one line
    from ..scene import is_scene_file

    if args.rig is not None and is_scene_file(args.rig):
        from ..scene import Scene
        from ..viewer.scene_window import run as run_scene

        return run_scene(Scene.load(args.rig), size=args.size, samples=args.samples)
    rig, path = open_for_edit(args.rig, args.character)
    from ..viewer.window import run

    send = _send_toggle(rig)
    try:
        return run(rig, path, size=args.size, samples=args.samples, send=send)
    finally:
        if send is not None:
            send.close()


def _send_toggle(rig):
    """The panel's Send toggle, off, with the config's ``[stream] target`` (None without python-osc)."""
    from ..devices.config import load_config
    from ..stream.control import SendControl
    from ..stream.targets import default_target

    try:
        import pythonosc  # noqa: F401
    except ImportError:
        return None
    return SendControl([default_target(load_config())], rig.skeleton, per_frame=True)


def _render(args) -> int:
    from ..layers import LayeredRig
    from ..viewer.camera import Camera
    from ..viewer.renderer import OffscreenRenderer, save_png

    if not args.out.parent.exists():
        raise PuppetError(f"--out {args.out}: folder {args.out.parent} does not exist")
    from ..scene import is_scene_file
    from ..takes.layered import is_layered
    from ..takes.scene import is_scene_take

    if is_scene_file(args.rig) or is_scene_take(args.rig):
        if args.layer is not None:
            raise PuppetError("--layer is for a rig with layers or a layered take, not a scene")
        from .scene import render_scene

        return render_scene(args)
    from ..viewer import stills

    if is_layered(args.rig):
        from ..takes import Take

        if args.handle is not None:
            raise PuppetError("--handle: a take's handles are its tracks; give --time S to pick the moment")
        take = Take.load(args.rig)
        scene, editor = stills.take_scene(take, 0.0 if args.time is None else args.time, layer=args.layer)
    else:
        if args.time is not None:
            raise PuppetError("--time is for a layered take or a scene take; a rig is drawn at --handle X,Y,Z")
        from ..viewer.layer_edit import open_any

        rig = open_any(args.rig)  # a rig file with layers opens as a LayeredRig
        handle, handles = _rig_handles(args.handle, layered=isinstance(rig, LayeredRig))
        scene, editor = stills.rig_scene(rig, handle, handles, layer=args.layer)
    scene.show_keys = not args.no_keys
    if args.no_handle:
        scene.handle = None
        scene.layer_handles = None
    w, h = args.size
    spec = args.camera.strip()
    if spec == "frame" or spec.startswith("frame,"):
        camera = Camera().frame_all(scene.bounds_points(), aspect=w / h)
        spec = spec[len("frame"):].lstrip(",")
        if spec:
            camera = Camera.parse(spec, base=camera)
    else:
        camera = Camera.parse(spec)
    renderer = OffscreenRenderer((w, h), samples=args.samples)
    image = renderer.render_scene(scene, camera)
    save_png(image, args.out)
    if editor.single_layer:
        where = "handle " + ", ".join(f"{v:.3f}" for v in editor.handle)
    else:
        where = "handles " + "; ".join(f"{x.name} " + ", ".join(f"{v:.3f}" for v in editor.handle_of(x))
                                       for x in editor.layered.layers)
    print(f"wrote {args.out} ({w}x{h}, {where}, camera {camera.to_string()})")
    return 0


def _rig_handles(given, layered: bool):
    """(one handle for every layer or None, {layer: handle}) from ``--handle`` values."""
    if given is None:
        return None, {}
    named = [g for g in given if "=" in g]
    bare = [g for g in given if "=" not in g]
    if not layered:
        if named or len(bare) > 1:
            raise PuppetError("--handle: give one X,Y,Z for a rig (LAYER=X,Y,Z is for a rig with layers, "
                              "NAME=X,Y,Z per character for a scene)")
        return parse_handle(bare[0]), {}
    if len(bare) > 1:
        raise PuppetError("--handle: one X,Y,Z puts every layer's handle there; name the layers for more "
                          "(LAYER=X,Y,Z, repeated)")
    handles = {}
    for g in named:
        name, _, value = g.partition("=")
        handles[name.strip()] = parse_handle(value)
    return (parse_handle(bare[0]) if bare else None), handles
