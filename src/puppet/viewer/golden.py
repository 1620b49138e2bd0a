"""The viewer's reference images: what they show, and how to regenerate them.

``python -m puppet.viewer.golden`` rewrites the golden renders in the top-level
``viewer/`` folder (off screen, EGL, no display needed);
``xvfb-run -a python -m puppet.viewer.golden --screenshot`` also rewrites the README
screenshot of the window (it needs an X display). The golden-image tests render the
same :func:`cases` and compare with a small tolerance.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

GOLDEN_SIZE = (480, 270)
GOLDEN_SAMPLES = 4
# Mean absolute difference (0–255) and share of clearly different pixels allowed.
MEAN_TOLERANCE = 1.5
PIXEL_TOLERANCE = 40
OUTLIER_FRACTION = 0.001


def reference_dir() -> Path:
    """The repository's top-level ``viewer/`` folder."""
    return Path(__file__).resolve().parents[3] / "viewer"


def camera():
    from .camera import Camera

    return Camera(target=np.array([0.05, 0.95, 0.1]), distance=3.3, yaw=28.0, pitch=14.0)


def keyed_rig():
    """The humanoid with four hand-made keys (no dependency on the built-in demo rigs)."""
    from ..engine import characters
    from ..engine.rig import Rig
    from ..engine.rotation import from_axis_angle

    sk = characters.load("humanoid")
    rig = Rig(sk)
    rest = sk.rest_pose()

    def posed(**angles):
        rots = rest.rotations.copy()
        for joint, (axis, deg) in angles.items():
            rots[sk.index(joint)] = from_axis_angle(axis, np.radians(deg))
        return type(rest)(rest.root, rots)

    rig.set_key([0.0, 1.0, 0.45], rest)
    rig.set_key([0.5, 1.6, 0.35], posed(l_shoulder=((0, 0, 1), 150), l_elbow=((1, 0, 0), -30)))
    rig.set_key([-0.5, 1.6, 0.35], posed(r_shoulder=((0, 0, 1), -150), r_elbow=((1, 0, 0), -30)))
    rig.set_key([0.0, 0.55, 0.5], posed(l_hip=((1, 0, 0), -70), l_knee=((1, 0, 0), 80),
                                        r_hip=((1, 0, 0), -70), r_knee=((1, 0, 0), 80),
                                        spine=((1, 0, 0), 20)))
    return rig


def cases() -> dict:
    """name → (rig, handle, scene options) of each golden image."""
    from ..engine import characters
    from ..engine.rig import Rig

    plain = Rig(characters.load("humanoid"))
    keyed = keyed_rig()
    t = np.linspace(0, 2 * np.pi, 60)
    path = np.stack([0.45 + 0.15 * np.cos(t), 1.35 + 0.1 * np.sin(2 * t), 0.4 + 0.15 * np.sin(t)], 1)
    return {
        "rest": (plain, None, {}),
        "keys": (keyed, keyed.keys[1].position, {"selected_key": 1}),
        "handle": (plain, np.array([0.45, 1.35, 0.4]), {"path": path, "selected_joint": 4}),
    }


#: The arm layer of :func:`layered_rig` (its other layer, "body", masks every other joint).
ARM = ("l_shoulder", "l_elbow", "l_wrist")


def layered_rig():
    """:func:`keyed_rig`'s keys as a "body" layer and a "left arm" layer of its own keys, and an
    additive "breath" layer bending the spine (three colours: pink, blue, green)."""
    from ..engine.rotation import from_axis_angle
    from ..layers import LayeredRig

    keyed = keyed_rig()
    sk = keyed.skeleton
    lr = LayeredRig(sk, name="golden layers")
    body = lr.add_layer("body", [j for j in sk.joints if j not in ARM])
    for key in keyed.keys:
        body.rig.set_key(key.position, key.pose)
    arm = lr.add_layer("left arm", ARM)
    rest = sk.rest_pose()
    for position, (shoulder, elbow) in {(0.75, 1.05, 0.3): (20, 0), (0.8, 1.75, 0.3): (170, -20),
                                        (0.45, 1.45, 0.75): (95, -90)}.items():
        rots = rest.rotations.copy()
        rots[sk.index("l_shoulder")] = from_axis_angle((0, 0, 1), np.radians(shoulder))
        rots[sk.index("l_elbow")] = from_axis_angle((1, 0, 0), np.radians(elbow))
        arm.rig.set_key(position, type(rest)(rest.root, rots))
    breath = lr.add_layer("breath", ["spine"], mode="additive")
    bent = rest.rotations.copy()
    bent[sk.index("spine")] = rest.rotations[sk.index("spine")] @ from_axis_angle((1, 0, 0), np.radians(15))
    breath.rig.set_key([-0.55, 0.35, 0.2], rest)
    breath.rig.set_key([-0.55, 0.75, 0.2], type(rest)(rest.root, bent))
    return lr


def layered_take():
    """A 3-second take of :func:`layered_rig`, one track per layer (different rates, a gap in the arm's)."""
    from ..takes import Take
    from ..takes.layered import Track

    t1 = np.linspace(0.0, 3.0, 181)
    t2 = np.linspace(0.0, 3.0, 121)
    t2 = t2[(t2 <= 1.0) | (t2 >= 1.4)]
    t3 = np.linspace(0.0, 3.0, 61)
    a1, a2, a3 = (2 * np.pi * t / 3.0 for t in (t1, t2, t3))
    body = np.stack([0.3 * np.sin(a1), 1.25 + 0.2 * np.cos(a1), 0.45 + 0 * a1], 1)
    arm = np.stack([0.65 + 0.1 * np.cos(a2), 1.4 + 0.3 * np.sin(a2), 0.35 + 0.2 * np.sin(a2) ** 2], 1)
    breath = np.stack([-0.55 + 0 * a3, 0.55 + 0.2 * np.sin(2 * a3), 0.2 + 0 * a3], 1)
    return Take.from_tracks(layered_rig(), [Track("body", t1, body), Track("left arm", t2, arm, gaps=[(1.0, 1.4)]),
                                            Track("breath", t3, breath)])


def still_cases() -> dict:
    """name → a function giving the :class:`~puppet.viewer.scene.Scene` of each golden still that
    ``puppet render`` draws (:mod:`puppet.viewer.stills`): a layered rig, a moment of a layered take."""
    from . import stills

    def layers():
        lr = layered_rig()
        return stills.rig_scene(lr, handles={"body": lr.layer("body").rig.keys[1].position * (0.7, 1, 1),
                                             "left arm": np.array([0.7, 1.6, 0.45]),
                                             "breath": np.array([-0.55, 0.7, 0.2])})[0]

    def layered_take_at():
        return stills.take_scene(layered_take(), 0.6, layer="left arm")[0]

    return {"layers": layers, "layered_take": layered_take_at}


def names() -> list[str]:
    """Every golden image's name (``viewer/golden_NAME.png``)."""
    return sorted([*cases(), *still_cases()])


def render_case(renderer, name: str) -> np.ndarray:
    stills = still_cases()
    if name in stills:
        return renderer.render_scene(stills[name](), camera(), GOLDEN_SIZE)
    rig, handle, options = cases()[name]
    return renderer.render(rig, handle, camera=camera(), size=GOLDEN_SIZE, **options)


def compare(image: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """(mean absolute difference, fraction of pixels off by more than PIXEL_TOLERANCE)."""
    if image.shape != reference.shape:
        return float("inf"), 1.0
    diff = np.abs(image.astype(np.int16) - reference.astype(np.int16))
    return float(diff.mean()), float((diff.max(axis=-1) > PIXEL_TOLERANCE).mean())


def load_png(path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def write_goldens(folder: Path | None = None) -> list[Path]:
    from .renderer import OffscreenRenderer, save_png

    folder = folder or reference_dir()
    renderer = OffscreenRenderer(GOLDEN_SIZE, samples=GOLDEN_SAMPLES)
    out = []
    for name in names():
        out.append(save_png(render_case(renderer, name), folder / f"golden_{name}.png"))
    return out


def write_screenshot(path: Path | None = None) -> Path:
    """The README screenshot: the window with its panel on the wave demo rig."""
    from .. import rigs
    from .editor import Editor
    from .renderer import save_png
    from .window import ViewerWindow

    path = path or reference_dir() / "screenshot.png"
    ed = Editor(rigs.load("wave"))
    ed.move_handle(ed.rig.keys[0].position * 0.6 + ed.rig.keys[4].position * 0.4)
    ed.playback.record()
    start = ed.handle.copy()
    for k in range(40):
        a = 2 * np.pi * k / 39
        ed.move_handle(start + [0.25 * np.sin(a), 0.12 * np.sin(2 * a), 0.0])
        ed.update(1 / 30)
    ed.playback.stop()
    ed.selected_key = 0
    win = ViewerWindow(ed, size=(1280, 720), samples=4, visible=False)
    try:
        for _ in range(12):  # steady state: shaders compiled, panel laid out, frame time settled
            win.frame(1 / 60)
        ed.take_view.settle()  # the whole take's ghosts and curve, from the view's own thread
        return save_png(win.capture(), path)
    finally:
        win.close()


def write_character_screenshot(path: Path | None = None) -> Path:
    """The README screenshot of an imported character: a skinned .glb humanoid with the
    wave rig's keys, its left forearm selected (picked on the mesh), bones overlay on."""
    import tempfile

    from .. import rigs
    from ..engine import characters
    from ..engine.characters.skinned_tubes import write_glb
    from ..engine.rig import Rig
    from .editor import Editor
    from .renderer import save_png
    from .window import ViewerWindow

    path = path or reference_dir() / "screenshot_imported.png"
    with tempfile.TemporaryDirectory() as tmp:
        sk = characters.load(write_glb(Path(tmp) / "skinned.glb", 20000))
    rig = Rig(sk, name="wave on an imported mesh")
    for key in rigs.load("wave").keys:
        rig.set_key(key.position, key.pose)
    ed = Editor(rig)
    ed.move_handle(rig.keys[0].position * 0.6 + rig.keys[4].position * 0.4)
    ed.selected_joint = sk.index("l_elbow") if "l_elbow" in sk.joints else len(sk) - 1
    win = ViewerWindow(ed, size=(1280, 720), samples=4, visible=False)
    try:
        win.renderer.show_skeleton = True
        for _ in range(12):
            win.frame(1 / 60)
        return save_png(win.capture(), path)
    finally:
        win.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m puppet.viewer.golden", description=__doc__.split("\n")[0])
    parser.add_argument("--screenshot", action="store_true",
                        help="also write viewer/screenshot.png and screenshot_imported.png (needs X)")
    args = parser.parse_args(argv)
    for p in write_goldens():
        print(f"wrote {p}")
    if args.screenshot:
        print(f"wrote {write_screenshot()}")
        print(f"wrote {write_character_screenshot()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
