"""glTF 2.0 export (``.glb`` binary, ``.gltf`` JSON with the buffer embedded).

What is written (it passes the Khronos glTF validator with no errors or warnings):

- One node per joint, in the skeleton's hierarchy; a node's rest ``translation`` is
  the joint's rest offset (the root's: its rest world position).
- Each joint's rigid part (box, capsule, sphere) as a mesh on the joint's node, in the
  joint's frame, with a material of the part's colour (linear RGB, not metallic).
- One animation ``"take"``: the root node's ``translation`` and every joint's
  ``rotation`` sampled at the export frame rate with LINEAR interpolation; times start
  at 0 s. Rotations are unit quaternions (glTF order ``x y z w``) kept in one
  hemisphere along time, so interpolation never takes the long way round.
- Units metres, Y up, the character faces +Z: glTF's own conventions, no conversion.

An imported glTF/VRM character is exported onto its own file instead
(:mod:`puppet.export.gltf_onto`).

Every bufferView is 4-byte aligned and the GLB container is assembled here, so the
file written is exactly the file that was validated.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

from ..glb import glb_bytes
from . import atomic_output, take_name
from .frames import Frames

# glTF enums.
FLOAT = 5126
UNSIGNED_SHORT = 5123
UNSIGNED_INT = 5125
ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963


def write(take, path, fps: float = 30, rig=None, progress=None, detail: int = 16, poses=None,
          **options) -> Path:
    """Export ``take`` at ``fps`` to ``path`` (``.glb`` or ``.gltf``), atomically.

    ``detail`` is the number of segments around spheres and capsules.
    """
    if options:
        raise TypeError(f"glTF export takes no options {sorted(options)}")
    path = Path(path)
    frames = Frames(take, fps, rig, progress=progress, poses=poses)
    name = take_name(take)
    from . import gltf_onto

    if gltf_onto.can_export(frames.skeleton):
        # an imported glTF/VRM character: its own file, plus the take's animation
        data = gltf_onto.write(frames, path, name=name)
        with atomic_output(path) as tmp:
            Path(tmp).write_bytes(data)
        return path
    doc, blob = build(frames, detail=detail, name=name)
    return write_document(path, doc, blob)


def write_document(path: Path, doc: dict, blob: bytes) -> Path:
    """Write a glTF document and its binary buffer to ``path``, atomically: a ``.glb`` container, or for
    ``.gltf`` JSON with the buffer embedded as a base64 data URI."""
    if path.suffix.lower() == ".glb":
        data = glb_bytes(doc, blob)
    else:
        doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
        data = (json.dumps(doc, indent=1) + "\n").encode()
    with atomic_output(path) as tmp:
        Path(tmp).write_bytes(data)
    return path


class _Buffer:
    """Collects binary data into one buffer, one 4-byte-aligned bufferView per array."""

    def __init__(self):
        self.chunks: list[bytes] = []
        self.length = 0
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(self, array: np.ndarray, kind: str, target: int | None = None, bounds: bool = False) -> int:
        """Add ``array`` as an accessor of ``kind`` (SCALAR, VEC3, VEC4); its index."""
        array = np.ascontiguousarray(array)
        ctype = {np.dtype(np.float32): FLOAT, np.dtype(np.uint16): UNSIGNED_SHORT,
                 np.dtype(np.uint32): UNSIGNED_INT}[array.dtype]
        data = array.tobytes()
        view = {"buffer": 0, "byteOffset": self.length, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.views.append(view)
        self.chunks.append(data)
        self.length += len(data)
        pad = (-self.length) % 4
        if pad:
            self.chunks.append(b"\x00" * pad)
            self.length += pad
        count = array.shape[0]
        acc = {"bufferView": len(self.views) - 1, "componentType": ctype, "count": int(count), "type": kind}
        if bounds:
            flat = array.reshape(count, -1)
            cast = float if ctype == FLOAT else int
            acc["min"] = [cast(v) for v in flat.min(axis=0)]
            acc["max"] = [cast(v) for v in flat.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def blob(self) -> bytes:
        return b"".join(self.chunks)


def build(frames: Frames, detail: int = 16, name: str = "take") -> tuple[dict, bytes]:
    """The glTF JSON document (a dict) and its binary buffer for ``frames``."""
    from ..viewer.meshes import part_mesh

    sk = frames.skeleton
    buf = _Buffer()
    materials: list[dict] = []
    material_of: dict[tuple, int] = {}
    meshes: list[dict] = []
    nodes: list[dict] = []
    for j, joint in enumerate(sk.joints):
        node: dict = {"name": joint}
        t = sk.offsets[j]
        if np.any(t != 0):
            node["translation"] = [float(v) for v in t]
        children = sk.children(j)
        if children:
            node["children"] = children
        part = sk.parts[j]
        if part is not None:
            mesh = part_mesh(part, detail)
            positions = np.asarray(mesh.positions, dtype=np.float32)
            normals = np.asarray(mesh.normals, dtype=np.float64)
            # The validator checks unit normals to float32 precision: renormalize in float64.
            normals = (normals / np.linalg.norm(normals, axis=1, keepdims=True)).astype(np.float32)
            n_vert = len(positions)
            idx_type = np.uint16 if n_vert < 65535 else np.uint32
            color = tuple(round(float(c), 6) for c in part.color)
            if color not in material_of:
                material_of[color] = len(materials)
                materials.append({
                    "name": f"part_{len(materials)}",
                    "pbrMetallicRoughness": {
                        "baseColorFactor": [*color, 1.0],
                        "metallicFactor": 0.0,
                        "roughnessFactor": 0.7,
                    },
                })
            prim = {
                "attributes": {
                    "POSITION": buf.add(positions, "VEC3", ARRAY_BUFFER, bounds=True),
                    "NORMAL": buf.add(normals, "VEC3", ARRAY_BUFFER),
                },
                "indices": buf.add(np.asarray(mesh.indices, dtype=idx_type), "SCALAR", ELEMENT_ARRAY_BUFFER),
                "material": material_of[color],
                "mode": 4,
            }
            node["mesh"] = len(meshes)
            meshes.append({"name": f"{joint}_{part.kind}", "primitives": [prim]})
        nodes.append(node)

    # Animation: one shared time input, the root's translation, every joint's rotation.
    times = buf.add(frames.times.astype(np.float32), "SCALAR", bounds=True)
    samplers, channels = [], []
    root_t = buf.add(frames.poses.root.astype(np.float32), "VEC3")
    samplers.append({"input": times, "output": root_t, "interpolation": "LINEAR"})
    channels.append({"sampler": 0, "target": {"node": 0, "path": "translation"}})
    q = frames.quaternions  # (F, m, 4) w x y z, continuous
    xyzw = np.concatenate([q[..., 1:], q[..., :1]], axis=-1)
    xyzw /= np.linalg.norm(xyzw, axis=-1, keepdims=True)
    for j in range(len(sk)):
        out = buf.add(np.ascontiguousarray(xyzw[:, j]).astype(np.float32), "VEC4")
        samplers.append({"input": times, "output": out, "interpolation": "LINEAR"})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": j, "path": "rotation"}})

    from .. import __version__

    doc: dict = {
        "asset": {"version": "2.0", "generator": f"puppet {__version__}"},
        "scene": 0,
        "scenes": [{"name": name, "nodes": [0]}],
        "nodes": nodes,
        "animations": [{"name": name, "channels": channels, "samplers": samplers}],
        "accessors": buf.accessors,
        "bufferViews": buf.views,
        "buffers": [{"byteLength": buf.length}],
    }
    if meshes:
        doc["meshes"] = meshes
        doc["materials"] = materials
    return doc, buf.blob()


def read(path) -> tuple[dict, bytes]:
    """Read back a ``.glb`` or data-URI ``.gltf`` written here: (document, buffer bytes)."""
    raw = Path(path).read_bytes()
    if raw[:4] == b"glTF":
        _, _, _total = struct.unpack_from("<4sII", raw, 0)
        jlen, _ = struct.unpack_from("<I4s", raw, 12)
        doc = json.loads(raw[20:20 + jlen])
        blen, _ = struct.unpack_from("<I4s", raw, 20 + jlen)
        blob = raw[28 + jlen:28 + jlen + blen]
        return doc, blob
    doc = json.loads(raw)
    uri = doc["buffers"][0]["uri"]
    return doc, base64.b64decode(uri.split(",", 1)[1])


def accessor_array(doc: dict, blob: bytes, index: int) -> np.ndarray:
    """The data of accessor ``index`` as an array (count, components) or (count,)."""
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    dtype = {FLOAT: np.float32, UNSIGNED_SHORT: np.uint16, UNSIGNED_INT: np.uint32}[acc["componentType"]]
    ncomp = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc["type"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    arr = np.frombuffer(blob, dtype=dtype, count=acc["count"] * ncomp, offset=start)
    return arr.reshape(acc["count"], ncomp) if ncomp > 1 else arr
