"""What ``puppet render`` draws off screen: a rig at its handles, or a layered take at a moment.

The scene comes from the window's own editor (:meth:`puppet.viewer.editor.Editor.scene`),
so a still looks as the window does: one handle and shadow per layer in the layer's
colour, the selected layer's keys in yellow (shaded by their weight at its handle).
A still also shows every other layer's keys, smaller, in that layer's colour
(:attr:`puppet.viewer.scene.Scene.layer_keys`; the window leaves them out, since only
the selected layer's keys can be picked there). The command line and the golden images
both build their stills here.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PuppetError
from ..layers import LayeredRig, LayerError
from .editor import Editor
from .scene import Scene

if TYPE_CHECKING:
    from ..takes import Take


def _editor(rig, layer: str | None) -> Editor:
    ed = Editor(rig)
    if layer is not None:
        if not isinstance(rig, LayeredRig):
            raise PuppetError(f"--layer {layer}: the rig has no layers (a plain rig is one key set)")
        try:
            ed.select_layer(rig.layer(layer))
        except LayerError as err:
            raise PuppetError(f"--layer: {err}") from None
    return ed


def _with_layer_keys(ed: Editor, scene: Scene) -> Scene:
    """``scene`` with the keys of every layer but the selected one, each in its layer's colour."""
    lr = ed.layered
    if ed.single_layer:
        return scene
    keys, colors = [], []
    for x in lr.layers:
        if x is ed.layer or not len(x.rig):
            continue
        keys.append(np.array([k.position for k in x.rig.keys], dtype=np.float64).reshape(-1, 3))
        colors.append(np.tile(np.asarray(lr.color_of(x), dtype=np.float64), (len(x.rig), 1)))
    if keys:
        scene.layer_keys = np.vstack(keys)
        scene.layer_key_colors = np.vstack(colors)
    return scene


def rig_scene(rig, handle=None, handles: Mapping[str, np.ndarray] | None = None,
              layer: str | None = None) -> tuple[Scene, Editor]:
    """(scene, editor) of ``rig`` (a :class:`puppet.Rig` or :class:`puppet.layers.LayeredRig`).

    ``handle`` (3,) metres puts every layer's handle there; ``handles`` (layer name →
    (3,)) puts named layers' handles (the others stay at their first key); ``layer``
    selects the layer whose keys are drawn yellow (default the lowest). An unknown
    layer name is a :class:`PuppetError` naming it and the layers there are.
    """
    ed = _editor(rig, layer)
    if handle is not None:
        for x in ed.layered.layers:
            ed.move_handle(handle, layer=x)
    for name, h in (handles or {}).items():
        if not isinstance(rig, LayeredRig) or name not in rig.names:
            have = ", ".join(rig.names) if isinstance(rig, LayeredRig) else "none, it is a plain rig"
            raise PuppetError(f"--handle {name}=…: no layer named {name!r} (layers: {have})")
        ed.move_handle(h, layer=name)
    return _with_layer_keys(ed, ed.scene()), ed


def take_scene(take: Take, seconds: float, rig: LayeredRig | None = None,
               layer: str | None = None) -> tuple[Scene, Editor]:
    """(scene, editor) of a layered take ``seconds`` after its first sample (clamped to the take).

    Every layer's handle at its track then, the pose the exporters compute for that
    moment (:meth:`puppet.takes.Take.poses`: every layer composited), and the selected
    layer's track drawn as its path in its colour. ``rig``: the layers to evaluate
    with (default the take's own).
    """
    from ..takes.layered import evaluate

    if take.tracks is None:
        raise PuppetError(f"{take.source}: --time draws a layered take (or a scene take); a plain take is drawn "
                          "frame by frame by `puppet export TAKE --out take.mp4`")
    take.require_samples(1, "render")
    lr = rig if rig is not None else take.rig
    if not isinstance(lr, LayeredRig):
        raise PuppetError(f"{take.source}: a layered take is drawn with a layered rig")
    if not np.isfinite(seconds) or seconds < 0:
        raise PuppetError(f"--time {seconds}: must be a number of seconds ≥ 0 from the take's start")
    t = float(take.times[0]) + min(float(seconds), take.duration)
    ed = _editor(lr, layer)
    tracks = {tr.layer: tr for tr in take.tracks if len(tr.times)}
    for name, tr in tracks.items():
        if name in lr.names:
            ed.move_handle(tr.sample_at([t])[0], layer=name)
    ed.pose = evaluate(lr, take.tracks, np.array([t]))[0]
    scene = ed.scene()
    track = tracks.get(ed.layer.name)
    if track is not None and len(track.times) > 1:
        scene.path = np.asarray(track.handles, dtype=np.float64)
        scene.path_color = lr.color_of(ed.layer)
    return _with_layer_keys(ed, scene), ed
