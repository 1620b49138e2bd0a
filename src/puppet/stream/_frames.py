"""Compiled per-frame work of the senders: exact pose, bone-local transforms, quaternions, datagram words.

A frame is sent on the sample path (arrival → datagram within 1 ms at 240 Hz), where
NumPy's per-call overhead on (17, 3, 3) arrays costs more than the arithmetic, and
every call from Python into a kernel costs a few thousand instructions of argument
checks (and drops the GIL, where another thread may take it): so a frame is a few
compiled calls — the exact pose and its forward kinematics in one, each target's
values and its datagram's float words in one more. :func:`puppet.engine.rotation.to_quaternion`
is the reference the tests compare quaternions with (same Shepperd branch choice, ``w ≥ 0``).

OSC floats are big-endian float32 words (:mod:`puppet.stream.oscpack`); :func:`put_be32`
rounds float64 to float32 as NumPy's ``astype(">f4")`` does (IEEE round to nearest, the
one conversion instruction) and swaps the bytes.
"""

from __future__ import annotations

import math

import numpy as np

from ..engine import _kernels
from ..engine.jit import kernel

_jit = kernel()  # the one JIT policy (puppet.engine.jit)


@_jit
def exact_world_into(root, rotations, parents, offsets, world, want_world):
    """A pose made exact in place, and its world transforms: one compiled call per frame.

    root (3,) and rotations (m, 3, 3) the pose, C-contiguous; ``rotations`` becomes
    :meth:`puppet.Pose.exact_rotations`'s, bit for bit (its kernel, with each joint's
    matrix a lane of its own: every matrix is polished alone, so the split does not
    change a bit, and the m joints of one pose fill the lanes). With ``want_world``,
    world (m, 4, 4) gets the forward kinematics of the exact pose
    (:meth:`puppet.engine.skeleton.Skeleton.world`'s kernel); parents (m,), offsets (m, 3).
    """
    m = rotations.shape[0]
    _kernels._polish_range(rotations.reshape(m * 9), 1, 0, m, np.empty(0), True)
    if want_world:
        _kernels._fk_into(root, rotations, parents, offsets, world)


@_jit
def _quaternion_into(r, out, o):
    """Unit quaternion ``w x y z`` (w ≥ 0) of rotation matrix ``r`` (3, 3) into ``out[o:o+4]``."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr >= r[0, 0] and tr >= r[1, 1] and tr >= r[2, 2]:
        s = math.sqrt(1.0 + tr) * 2.0
        w, x, y, z = 0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] >= r[1, 1] and r[0, 0] >= r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2.0
        w, x, y, z = (r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] >= r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2.0
        w, x, y, z = (r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s
    else:
        s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2.0
        w, x, y, z = (r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    out[o] = w / n
    out[o + 1] = x / n
    out[o + 2] = y / n
    out[o + 3] = z / n


@_jit
def bones_into(world, joints, parents, rest, out):
    """VMC bone values from world transforms, Unity's frame.

    world (m, 4, 4) joint world transforms (puppet); joints (k,) the joint of each
    bone; parents (k,) bone parents (−1: none); rest (k, 3, 3) the bones' rest
    rotations. out (k, 7) gets ``p.x p.y p.z q.x q.y q.z q.w``: the local transform
    (:mod:`puppet.engine.humanoid`) mirrored by ``S = diag(−1, 1, 1)``.
    """
    k = joints.shape[0]
    rot = np.empty((k, 3, 3))
    q = np.empty(4)
    local = np.empty((3, 3))
    for b in range(k):
        j = joints[b]
        for r in range(3):
            for c in range(3):
                acc = 0.0
                for t in range(3):
                    acc += world[j, r, t] * rest[b, t, c]
                rot[b, r, c] = acc
        p = parents[b]
        if p < 0:
            for r in range(3):
                for c in range(3):
                    local[r, c] = rot[b, r, c]
            px, py, pz = world[j, 0, 3], world[j, 1, 3], world[j, 2, 3]
        else:
            jp = joints[p]
            d0 = world[j, 0, 3] - world[jp, 0, 3]
            d1 = world[j, 1, 3] - world[jp, 1, 3]
            d2 = world[j, 2, 3] - world[jp, 2, 3]
            px = rot[p, 0, 0] * d0 + rot[p, 1, 0] * d1 + rot[p, 2, 0] * d2
            py = rot[p, 0, 1] * d0 + rot[p, 1, 1] * d1 + rot[p, 2, 1] * d2
            pz = rot[p, 0, 2] * d0 + rot[p, 1, 2] * d1 + rot[p, 2, 2] * d2
            for r in range(3):
                for c in range(3):
                    acc = 0.0
                    for t in range(3):
                        acc += rot[p, t, r] * rot[b, t, c]
                    local[r, c] = acc
        _quaternion_into(local, q, 0)
        out[b, 0] = -px
        out[b, 1] = py
        out[b, 2] = pz
        out[b, 3] = q[1]
        out[b, 4] = -q[2]
        out[b, 5] = -q[3]
        out[b, 6] = q[0]


@_jit
def joint_values_into(root, rotations, offsets, world, local, out):
    """puppet's OSC joint values: out (m, 7) per joint ``px py pz qw qx qy qz``.

    ``local``: the root's world position then each joint's offset, and the local
    rotations (m, 3, 3); else each joint's world transform from world (m, 4, 4).
    """
    m = rotations.shape[0]
    for j in range(m):
        if local:
            for a in range(3):
                out[j, a] = root[a] if j == 0 else offsets[j, a]
            _quaternion_into(rotations[j], out[j], 3)
        else:
            for a in range(3):
                out[j, a] = world[j, a, 3]
            _quaternion_into(world[j, :3, :3], out[j], 3)


@_jit
def put_be32(values, slots, words):
    """``words[slots[i]]`` = ``values[i]`` as a big-endian float32 (words: the datagram as uint32)."""
    single = np.empty(1, dtype=np.float32)
    bits = single.view(np.uint32)
    for i in range(values.shape[0]):
        single[0] = values[i]
        b = bits[0]
        words[slots[i]] = ((b & 0xFF) << 24) | ((b & 0xFF00) << 8) | ((b >> 8) & 0xFF00) | (b >> 24)


@_jit
def vmc_frame_into(world, joints, parents, rest, t, values, slots, words):
    """One VMC frame's floats: values (1 + 7k,) = the stream time ``t``, then :func:`bones_into`'s
    (k, 7), written also into the datagram's words (:func:`put_be32`)."""
    k = joints.shape[0]
    values[0] = t
    bones_into(world, joints, parents, rest, values[1:].reshape((k, 7)))
    put_be32(values, slots, words)
