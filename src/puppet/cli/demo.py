"""``puppet demo``: the product's main job on built-in defaults.

The built-in humanoid with the ``wave`` demo rig, driven by a shipped SpaceMouse
log (a SpaceNavigator raising the right arm, waving, crossing over and waving left;
``puppet/data/demo-spacenavigator-wave.jsonl``) through the default rate mapping:

- with a display, in the viewer window, looping (R records a take, Space plays it);
- with no display, or ``--headless``: the performance is recorded as a take
  (``demo.take.jsonl`` with its raw device log ``demo.devlog.jsonl``), rendered to
  ``demo.mp4`` with a poster ``demo.png``, and exported to ``demo.bvh`` and
  ``demo.glb``, all in ``--out DIR`` (default: the current folder).

``--character FILE`` plays the same performance on the user's own humanoid: the
``wave`` rig retarget onto it on the fly (:mod:`puppet.retarget`) with the handle
positions kept, so the recorded device drives the same keys.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..extras import MissingExtra, missing_extra

DEMO_RIG = "wave"
OUTPUTS = ("demo.take.jsonl", "demo.devlog.jsonl", "demo.mp4", "demo.png", "demo.bvh", "demo.glb")


def register(sub) -> None:
    p = sub.add_parser(
        "demo", help="start here: the humanoid waving, driven by a recorded SpaceMouse",
        description="The built-in humanoid and demo rig driven by a shipped SpaceMouse log: in the viewer when "
                    "a display is available, otherwise (or with --headless) recorded as a take and rendered to "
                    "demo.mp4 + demo.png, and exported to demo.bvh and demo.glb.",
    )
    p.add_argument("--headless", action="store_true", help="no window: write the demo files instead")
    p.add_argument("--out", default=".", metavar="DIR", help="folder for the demo files (default: here)")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second of the video and exports (default 25)")
    p.add_argument("--size", default="960x540", metavar="WxH", help="video size in pixels (default 960x540)")
    p.add_argument("--samples", type=int, default=0, metavar="N",
                   help="multisampling of the video (smoother edges, slower; default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--character", metavar="FILE", help="your own humanoid (.vrm .glb .gltf .bvh .json): the demo's "
                   "rig is retargeted onto it (its humanoid map found as for 'puppet rig retarget')")
    p.set_defaults(func=cmd_demo)


def demo_rig(character=None):
    """The demo's rig: the built-in ``wave``, or retargeted onto ``character`` (handles kept)."""
    from .. import rigs

    rig = rigs.load(DEMO_RIG)
    if character is None:
        return rig
    from ..retarget import Retarget, summary

    rt = Retarget.between(rig.skeleton, character)
    new, angles = rt.rig(rig, scale_handles=False)
    print(f"puppet: the demo's rig retargeted onto {character} by {rt.by}: {summary(angles)}", file=sys.stderr)
    if rt.note():
        print(f"puppet: {rt.note()}", file=sys.stderr)
    return new


def _size(text: str) -> tuple[int, int]:
    from ..errors import PuppetError

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise PuppetError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 960x540") from None
    if not (16 <= w <= 7680 and 16 <= h <= 4320):
        raise PuppetError(f"--size {text!r}: width and height must be 16..7680 × 16..4320 pixels")
    return w, h


def cmd_demo(args) -> int:
    from ..devices.demo import demo_log
    from ..errors import PuppetError

    if not (args.fps > 0 and args.fps <= 240):
        raise PuppetError(f"--fps must be > 0 and ≤ 240, got {args.fps}")
    size = _size(args.size)
    log = demo_log()
    if not log.is_file():
        raise PuppetError(f"{log}: the demo's SpaceMouse log is missing from the installation; reinstall puppet")
    from .live import _has_display

    rig = demo_rig(args.character)
    if not args.headless and _has_display():
        try:
            return _window(log, rig)
        except PuppetError as err:
            print(f"puppet: {err}; writing the demo files instead", file=sys.stderr)
    elif not args.headless:
        print("puppet: no display (DISPLAY is not set): writing the demo files instead of opening the viewer",
              file=sys.stderr)
    return _headless(log, Path(args.out), args.fps, size, samples=max(args.samples, 0), quiet=args.quiet, rig=rig)


def _window(log: Path, rig) -> int:
    from .. import devices
    from ..devices.demo import demo_config
    from ..session import LiveSession
    from .live import run_window

    device = devices.open(f"replay:{log}?speed=1&loop=1")
    session = LiveSession(device, rig, config=demo_config(), take_path="demo.take.jsonl",
                          on_message=lambda text: print(f"puppet: {text}", file=sys.stderr))
    try:
        return run_window(rig, session=session, title="puppet demo — wave (replayed SpaceNavigator)")
    finally:
        session.close()


def record_demo_take(out_dir: Path, progress=None, rig=None) -> Path:
    """Replay the demo log through the live loop as fast as possible, recording ``demo.take.jsonl``
    (with ``rig``, default the built-in ``wave``)."""
    from .. import devices
    from ..devices.demo import demo_config, demo_log
    from ..session import LiveSession, check_writable

    path = out_dir / "demo.take.jsonl"
    check_writable(path)
    rig = rig if rig is not None else demo_rig()
    device = devices.open(f"replay:{demo_log()}?speed=0")
    session = LiveSession(device, rig, config=demo_config())
    try:
        session.start_recording(path, meta={"demo": True}, overwrite=True)
        while session.step(0.0):
            if progress is not None:
                progress(session.samples)
    finally:
        session.close()
    return path


def _headless(log: Path, out: Path, fps: float, size: tuple[int, int], samples: int = 0, quiet: bool = False,
              rig=None) -> int:
    from ..errors import PuppetError
    from ..export import export
    from ..progress import Progress
    from ..takes import Take

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise PuppetError(f"{out}: cannot create the output folder: {err.strerror}") from None
    enabled = False if quiet else None
    from ..devices.devlog import LogReader

    total = sum(1 for _ in LogReader(log))
    with Progress("record demo.take.jsonl", total=total, enabled=enabled) as bar:
        take_path = record_demo_take(out, progress=bar, rig=rig)
    take = Take.load(take_path)
    w, h = size
    # BVH needs nothing optional and glTF no GL: they are written even where the video cannot be
    # (no EGL, or a core install), and each missing piece is one line saying what it needs.
    skipped = []
    for name, what, options in (
        ("demo.bvh", "demo.bvh", {}),
        ("demo.glb", "demo.glb", {}),
        ("demo.mp4", "the video demo.mp4 and its poster demo.png",
         {"width": w, "height": h, "samples": samples, "poster": out / "demo.png"}),
    ):
        try:
            with Progress(f"{'render' if name.endswith('.mp4') else 'export'} {name}", enabled=enabled) as bar:
                export(take, out / name, fps=fps, progress=bar, **options)
        except (PuppetError, ModuleNotFoundError) as err:
            reason = err if isinstance(err, PuppetError) else missing_extra(err, what)
            if reason is None:
                raise
            skipped.append(f"puppet: {what} not written: {_needs(reason)}")
    where = out.absolute()
    print(f"puppet: the demo performance ({take.duration:.1f} s, {len(take)} samples from a replayed "
          f"SpaceNavigator) is in {where}:")
    notes = {
        "demo.mp4": "video", "demo.png": "poster frame", "demo.bvh": "BVH motion (Blender, Maya, MotionBuilder)",
        "demo.glb": "glTF 2.0 with meshes and animation", "demo.take.jsonl": "the take (re-export it any time)",
        "demo.devlog.jsonl": "the raw device log (puppet replay it)",
    }
    for name in OUTPUTS:
        p = where / name
        if p.exists():
            print(f"  {p}  ({_human(p.stat().st_size)}, {notes[name]})")
    sys.stdout.flush()
    for line in skipped:
        print(line, file=sys.stderr)
    sys.stderr.flush()
    print(f"next: puppet replay {where / 'demo.take.jsonl'}   ·   edit the keys (puppet edit {DEMO_RIG}) and "
          f"re-export the same take: puppet export {where / 'demo.take.jsonl'} --rig RIG --out new.glb")
    return 0


def _needs(reason) -> str:
    """The part of an export error that says what is missing ("needs X: pip install …", "… install Mesa …")."""
    if isinstance(reason, MissingExtra):
        return f"needs {', '.join(reason.modules)}: {reason.install}"
    return str(reason)


def _human(n: int) -> str:
    size = float(n)
    for unit in ("B", "kB", "MB", "GB"):
        if size < 1000 or unit == "GB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1000.0
    return f"{size} B"
