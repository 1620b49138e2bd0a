"""VRM Animation 1.0 (``.vrma``): a take as humanoid bone motion any VRM avatar can play.

A ``.vrma`` is a glTF binary whose nodes are humanoid bones, standing in the **T-pose**
at rest (every node rotation the identity; translations the bone offsets of the
character's T-pose), named by the ``VRMC_vrm_animation`` extension's
``humanoid.humanBones`` (VRM 1.0 bone names). Its one animation rotates every bone and
moves ``hips``. VRM 1.0's frame is puppet's (Y up, the avatar facing +Z, its left +X),
so values pass as they are.

Each frame's bone rotations are the character's bone-local rotations relative to the
T-pose (:meth:`puppet.engine.humanoid.HumanoidMap.local`), found with the character's
humanoid map (:func:`puppet.humanoid_names.find`), so a player that applies them to
its own avatar's T-pose reproduces the bones' world rotations exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..glb import glb_bytes
from . import atomic_output, take_name
from .frames import Frames
from .gltf import _Buffer

EXTENSION = "VRMC_vrm_animation"

# Unity thumb names → VRM 1.0's (one step nearer the wrist).
_THUMBS = {"ThumbProximal": "ThumbMetacarpal", "ThumbIntermediate": "ThumbProximal"}


def vrm1_name(unity: str) -> str:
    """``LeftThumbProximal`` → ``leftThumbMetacarpal``; ``UpperChest`` → ``upperChest``."""
    for side in ("Left", "Right"):
        for u, v in _THUMBS.items():
            if unity == side + u:
                unity = side + v
    return unity[:1].lower() + unity[1:]


def humanoid_map(skeleton):
    """The skeleton's :class:`HumanoidMap` (its own, beside its file, or guessed); refuses one without."""
    from .. import humanoid_names as hn
    from ..engine.humanoid import HumanoidMap

    spec = skeleton.source.path if skeleton.source is not None else skeleton.name
    found = hn.find(skeleton, hn.beside(spec))
    hn.require(found, skeleton, spec)
    return HumanoidMap(skeleton, found.bones)


def build(frames: Frames, name: str = "take") -> tuple[dict, bytes]:
    """The ``.vrma`` glTF document and buffer for ``frames``."""
    from .. import __version__
    from ..engine.rotation import quaternion_continuity, to_quaternion

    sk = frames.skeleton
    hm = humanoid_map(sk)
    rest_pos, _ = hm.local(sk.world(sk.rest_pose()))
    worlds = frames.worlds
    pos = np.empty((len(frames), len(hm), 3))
    rot = np.empty((len(frames), len(hm), 3, 3))
    for f in range(len(frames)):
        pos[f], rot[f] = hm.local(worlds[f])
    buf = _Buffer()
    nodes = []
    for k, bone in enumerate(hm.bones):
        node: dict = {"name": bone}
        t = rest_pos[k]
        if np.any(t != 0):
            node["translation"] = [float(v) for v in t]
        kids = [int(c) for c in np.nonzero(hm.parents == k)[0]]
        if kids:
            node["children"] = kids
        nodes.append(node)
    times = buf.add(frames.times.astype(np.float32), "SCALAR", bounds=True)
    samplers = [{"input": times, "output": buf.add(pos[:, 0].astype(np.float32), "VEC3"), "interpolation": "LINEAR"}]
    channels = [{"sampler": 0, "target": {"node": 0, "path": "translation"}}]
    q = quaternion_continuity(to_quaternion(rot))  # (F, k, 4) w x y z
    xyzw = np.concatenate([q[..., 1:], q[..., :1]], axis=-1)
    xyzw /= np.linalg.norm(xyzw, axis=-1, keepdims=True)
    for k in range(len(hm)):
        samplers.append({"input": times, "output": buf.add(np.ascontiguousarray(xyzw[:, k]).astype(np.float32),
                                                            "VEC4"), "interpolation": "LINEAR"})
        channels.append({"sampler": k + 1, "target": {"node": k, "path": "rotation"}})
    doc = {
        "asset": {"version": "2.0", "generator": f"puppet {__version__}"},
        "extensionsUsed": [EXTENSION],
        "extensions": {EXTENSION: {"specVersion": "1.0", "humanoid": {
            "humanBones": {vrm1_name(b): {"node": k} for k, b in enumerate(hm.bones)}}}},
        "scene": 0,
        "scenes": [{"name": name, "nodes": [0]}],
        "nodes": nodes,
        "animations": [{"name": name, "channels": channels, "samplers": samplers}],
        "accessors": buf.accessors,
        "bufferViews": buf.views,
        "buffers": [{"byteLength": buf.length}],
    }
    return doc, buf.blob()


def write(take, path, fps: float = 30, rig=None, progress=None, poses=None, **options) -> Path:
    """Export ``take`` at ``fps`` to a ``.vrma`` file, atomically."""
    if options:
        raise TypeError(f"VRMA export takes no options {sorted(options)}")
    path = Path(path)
    frames = Frames(take, fps, rig, progress=progress, poses=poses)
    doc, blob = build(frames, name=take_name(take))
    with atomic_output(path) as tmp:
        Path(tmp).write_bytes(glb_bytes(doc, blob))
    return path


def read(path) -> dict:
    """Read a ``.vrma`` back: ``{"times": (F,), "bones": {VRM name: (F, 3, 3) world rotation
    relative to the T-pose}, "hips": (F, 3) metres}`` (forward kinematics over its nodes)."""
    from ..engine.rotation import from_quaternion
    from .gltf import accessor_array
    from .gltf import read as read_glb

    doc, blob = read_glb(path)
    human = doc["extensions"][EXTENSION]["humanoid"]["humanBones"]
    anim = doc["animations"][0]
    nodes = doc["nodes"]
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    times = None
    local = {}
    trans = {}
    for ch in anim["channels"]:
        s = anim["samplers"][ch["sampler"]]
        times = accessor_array(doc, blob, s["input"]).astype(np.float64)
        out = accessor_array(doc, blob, s["output"]).astype(np.float64)
        node = ch["target"]["node"]
        if ch["target"]["path"] == "rotation":
            local[node] = from_quaternion(np.concatenate([out[:, 3:], out[:, :3]], axis=1))
        else:
            trans[node] = out
    if times is None:
        raise ValueError(f"{path}: the animation has no channels")
    n = len(times)
    world: dict[int, np.ndarray] = {}

    def w(i):
        if i not in world:
            r = local.get(i, np.repeat(np.eye(3)[None], n, axis=0))
            world[i] = (w(parent[i]) @ r) if i in parent else r
        return world[i]

    hips = human["hips"]["node"]
    return {"times": times, "bones": {b: w(v["node"]) for b, v in human.items()}, "hips": trans.get(hips)}
