"""BVH (Biovision hierarchy) export: the skeleton's hierarchy and one motion row per frame.

Layout, as Blender, Maya and MotionBuilder read it:

- ``ROOT`` is the skeleton's root joint with ``OFFSET 0 0 0`` and six channels
  ``Xposition Yposition Zposition Zrotation Xrotation Yrotation``; the position
  channels are the root's world position.
- Every other joint is a ``JOINT`` with ``OFFSET`` = its rest offset from the parent
  and three channels ``Zrotation Xrotation Yrotation``: its local rotation is
  ``R = Rz(z) · Rx(x) · Ry(y)`` (column vectors), angles in degrees.
- A joint without children ends in an ``End Site`` reaching to the far end of its
  part (or 5 cm up), so importers draw a bone of sensible length.
- Units are metres (``units="cm"`` writes centimetres, what MotionBuilder and Maya
  assume), Y up, the character faces +Z (Blender's importer: keep scale 1, forward
  -Z / up Y defaults map it correctly).
- Angles are continuous over time (no jumps at ±180°, no flips through ±90°).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from . import atomic_output
from .frames import EULER_ORDER, Frames

CHANNEL_NAMES = {"X": "Xrotation", "Y": "Yrotation", "Z": "Zrotation"}
#: Length units a BVH file can be written in, as metres per unit.
UNITS = {"m": 1.0, "cm": 0.01}


def write(take, path, fps: float = 30, rig=None, progress=None, poses=None, units: str = "m", **options) -> Path:
    """Export ``take`` at ``fps`` as BVH to ``path`` (atomically), lengths in ``units`` (m or cm)."""
    if options:
        raise TypeError(f"BVH export takes no options {sorted(options)}")
    if units not in UNITS:
        from ..errors import PuppetError

        raise PuppetError(f"BVH units must be one of {', '.join(UNITS)}, got {units!r}")
    frames = Frames(take, fps, rig, progress=progress, poses=poses)
    text = to_text(frames, scale=1.0 / UNITS[units])
    with atomic_output(path) as tmp:
        Path(tmp).write_text(text, encoding="ascii", newline="\n")
    return Path(path)


def end_site(part) -> np.ndarray:
    """The End Site offset (3,) of a leaf joint: the far end of its part, or 5 cm up."""
    if part is None:
        return np.array([0.0, 0.05, 0.0])
    center = np.asarray(part.center, dtype=np.float64)
    if np.linalg.norm(center) > 1e-6:
        return 2.0 * center
    axis = np.asarray(part.axis, dtype=np.float64)
    axis = axis / (np.linalg.norm(axis) or 1.0)
    reach = part.size[0] + (part.size[1] / 2 if part.kind == "capsule" else 0.0)
    if part.kind == "box":
        reach = part.size[1] / 2
    return axis * max(reach, 0.01)


def hierarchy(skeleton, order: str = EULER_ORDER, scale: float = 1.0) -> str:
    """The HIERARCHY section for ``skeleton`` (lengths in metres times ``scale``)."""
    rot_channels = " ".join(CHANNEL_NAMES[a] for a in order)
    out = io.StringIO()
    out.write("HIERARCHY\n")

    def fmt(v) -> str:
        return " ".join(f"{float(x) * scale:.6f}" for x in v)

    def joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        name = _bvh_name(skeleton.joints[j])
        if j == 0:
            out.write(f"ROOT {name}\n{{\n")
            out.write(f"\tOFFSET {fmt((0, 0, 0))}\n")
            out.write(f"\tCHANNELS 6 Xposition Yposition Zposition {rot_channels}\n")
        else:
            out.write(f"{pad}JOINT {name}\n{pad}{{\n")
            out.write(f"{pad}\tOFFSET {fmt(skeleton.offsets[j])}\n")
            out.write(f"{pad}\tCHANNELS 3 {rot_channels}\n")
        children = skeleton.children(j)
        for c in children:
            joint(c, depth + 1)
        if not children:
            out.write(f"{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET {fmt(end_site(skeleton.parts[j]))}\n{pad}\t}}\n")
        out.write(f"{pad}}}\n")

    joint(0, 0)
    return out.getvalue()


def joint_order(skeleton) -> list[int]:
    """Joints in the depth-first order the HIERARCHY lists them (the motion columns' order)."""
    order: list[int] = []

    def visit(j: int) -> None:
        order.append(j)
        for c in skeleton.children(j):
            visit(c)

    visit(0)
    return order


def motion_matrix(frames: Frames, order: str = EULER_ORDER, scale: float = 1.0) -> np.ndarray:
    """The MOTION values (F, 3 + 3m): root position (metres times ``scale``), then each
    joint's angles (degrees) in :func:`joint_order`."""
    angles = frames.euler_degrees(order)[:, joint_order(frames.skeleton)]  # (F, m, 3)
    return np.concatenate([frames.poses.root * scale, angles.reshape(len(frames), -1)], axis=1)


def to_text(frames: Frames, order: str = EULER_ORDER, scale: float = 1.0) -> str:
    """The whole BVH file as text (lengths in metres times ``scale``)."""
    values = motion_matrix(frames, order, scale)
    body = io.StringIO()
    body.write(hierarchy(frames.skeleton, order, scale))
    body.write("MOTION\n")
    body.write(f"Frames: {len(frames)}\n")
    body.write(f"Frame Time: {frames.frame_time:.7f}\n")
    # -0.000000 reads fine everywhere but looks like noise to people diffing files.
    values = np.where(np.abs(values) < 5e-7, 0.0, values)
    np.savetxt(body, values, fmt="%.6f", delimiter=" ")
    return body.getvalue()


def _bvh_name(name: str) -> str:
    # BVH names are whitespace-delimited tokens.
    return "_".join(name.split()) or "joint"
