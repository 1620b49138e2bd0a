"""Exports of a scene take (:mod:`puppet.takes.scene`): every character, on one clock.

By the output's suffix:

- ``.glb`` / ``.gltf``: **one file** with every character and its animation
  (:mod:`puppet.export.gltf_merge`): each character a node named after it holding its
  joints (``NAME:joint``) and meshes (built-in parts, or an imported character's own
  file as :mod:`puppet.export.gltf_onto` writes it), and one animation moving them all.
- ``.bvh``, ``.vrma``: **one file per character** (a BVH holds one skeleton, a VRM
  Animation one humanoid): ``duet.bvh`` → ``duet.alice.bvh``, ``duet.bob.bvh``.
- ``.csv``: one row per frame and character, with a ``character`` column first; the
  joint columns are every character's joints (in the order they first appear), empty
  where a character has no such joint.

Every character is evaluated at the same frame times (the scene take's), placed by its
placement, with the same numbers the single-character exports give (each character's
part of the take is a take of its own rig, :meth:`SceneTake.actor_take`).
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import PuppetError
from . import atomic_output, check_export, take_name, writer_for
from .frames import EULER_ORDER, Frames

#: What a scene take exports to (the plot shows one character's keys: not for scenes).
SCENE_SUFFIXES = (".glb", ".gltf", ".bvh", ".vrma", ".csv")


def per_character_paths(scene_take, out_path) -> dict[str, Path]:
    """``out_path`` → one path per character: ``duet.bvh`` → ``duet.alice.bvh`` …"""
    out = Path(out_path)
    stem = out.name[: -len(out.suffix)] if out.suffix else out.name
    return {name: out.with_name(f"{stem}.{name}{out.suffix}") for name in scene_take.scene.names}


def character_frames(scene_take, name: str, fps: float, progress=None) -> Frames:
    """Character ``name``'s frames at ``fps``: its own take, its world poses."""
    take = scene_take.actor_take(name)
    return Frames(take, fps, poses=scene_take.poses(name, fps=fps), progress=progress)


def export_scene(scene_take, out_path, fps: float = 30, progress: Callable[[int, int], None] | None = None,
                 **options) -> list[Path]:
    """Write ``scene_take`` to ``out_path`` in the format its suffix names; returns the files written."""
    out_path = Path(out_path)
    kind = writer_for(out_path)
    suffix = out_path.suffix.lower()
    if suffix not in SCENE_SUFFIXES:
        raise PuppetError(f"{out_path}: a scene take exports to {', '.join(SCENE_SUFFIXES)} "
                          f"(the plot shows one character: export that character's part, or plot another take)")
    check_export(scene_take, out_path, fps)
    if kind in ("bvh", "vrma"):
        import importlib

        module = importlib.import_module(f".{kind}", __package__)
        written = []
        for name, path in per_character_paths(scene_take, out_path).items():
            take = scene_take.actor_take(name)
            module.write(take, path, fps=fps, poses=scene_take.poses(name, fps=fps), **options)
            written.append(path)
        return written
    if kind == "gltf":
        return [write_gltf(scene_take, out_path, fps, **options)]
    return [write_csv(scene_take, out_path, fps)]


def write_gltf(scene_take, path: Path, fps: float, detail: int = 16) -> Path:
    """One glTF (``.glb`` or ``.gltf``) with every character and the take's animation."""
    from .. import __version__
    from . import gltf, gltf_onto
    from .gltf_merge import merge, split_glb

    parts = []
    for name in scene_take.scene.names:
        frames = character_frames(scene_take, name, fps)
        if gltf_onto.can_export(frames.skeleton):
            data = gltf_onto.write(frames, path.with_suffix(".glb"), name=name)
            doc, blob = split_glb(data)
        else:
            doc, blob = gltf.build(frames, detail=detail, name=name)
        parts.append((name, doc, blob))
    doc, blob = merge(parts, name=take_name(scene_take), generator=f"puppet {__version__}")
    return gltf.write_document(path, doc, blob)


def csv_columns(joints: list[str]) -> list[str]:
    cols = ["character", "frame", "time", "handle_x", "handle_y", "handle_z",
            "world_handle_x", "world_handle_y", "world_handle_z", "root_x", "root_y", "root_z"]
    for j in joints:
        cols += [f"{j}_r{a.lower()}" for a in EULER_ORDER] + [f"{j}_x", f"{j}_y", f"{j}_z"]
    return cols


def write_csv(scene_take, path: Path, fps: float) -> Path:
    """The CSV of every character: rows frame by frame, each frame's characters in scene order.

    The handle columns are the character's first layer's handle (its frame, then the world).
    """
    names = scene_take.scene.names
    frames = {name: character_frames(scene_take, name, fps) for name in names}
    joints: list[str] = []
    for f in frames.values():
        joints += [j for j in f.skeleton.joints if j not in joints]
    n = len(next(iter(frames.values())))
    cells: dict[str, list[list[str]]] = {}
    for name, f in frames.items():
        angles = f.euler_degrees(EULER_ORDER)
        positions = f.worlds[..., :3, 3]
        world_h = scene_take.scene.actor(name).world_handle(f.handles)
        head = np.concatenate([f.times[:, None], f.handles, world_h, f.poses.root], axis=1)
        col = {j: k for k, j in enumerate(f.skeleton.joints)}
        rows = []
        for i in range(n):
            row = [name, str(i)] + [_num(v) for v in head[i]]
            for j in joints:
                k = col.get(j)
                if k is None:
                    row += [""] * 6
                else:
                    row += [_num(v) for v in angles[i, k]] + [_num(v) for v in positions[i, k]]
            rows.append(row)
        cells[name] = rows
    out = io.StringIO()
    out.write(",".join(csv_columns(joints)) + "\n")
    for i in range(n):
        for name in names:
            out.write(",".join(cells[name][i]) + "\n")
    with atomic_output(path) as tmp:
        Path(tmp).write_text(out.getvalue(), encoding="utf-8", newline="\n")
    return path


def _num(v: float) -> str:
    v = float(v)
    return "0.000000" if abs(v) < 5e-7 else f"{v:.6f}"
