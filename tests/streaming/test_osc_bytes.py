"""What puppet puts on the wire is byte for byte what python-osc's own builders make of the same values.

puppet lays each frame's bundle out once and writes only its float words per frame
(:class:`puppet.stream.oscpack.Layout`); python-osc's ``OscMessageBuilder`` /
``OscBundleBuilder`` build the same bundle message by message. Frames go over real UDP
to a python-osc server; the values given to the builders are computed apart from the
sending path (``Pose.exact_rotations``, ``Skeleton.world``, a fresh encoder's values).
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from conftest import random_rotations
from puppet import Pose, characters, rigs
from puppet.stream import StreamOutput
from puppet.stream._frames import put_be32
from puppet.stream.osc import OscEncoder
from puppet.stream.vmc import VmcEncoder
from streaming.receiver import Receiver


def osc_message(address, *args):
    builder = OscMessageBuilder(address=address)
    for value in args:
        builder.add_arg(value, OscMessageBuilder.ARG_TYPE_FLOAT if isinstance(value, float) else None)
    return builder.build()


def osc_bundle(messages) -> bytes:
    builder = OscBundleBuilder(IMMEDIATELY)
    for m in messages:
        builder.add_content(m)
    return builder.build().dgram


def vmc_reference(skeleton, pose, t) -> bytes:
    """python-osc's bundle of a VMC frame, from values a fresh encoder computes of the exact pose."""
    enc = VmcEncoder(skeleton)
    values = enc.bone_values(pose.exact_rotations()).tolist()
    messages = [osc_message("/VMC/Ext/OK", 1), osc_message("/VMC/Ext/T", float(t)),
                osc_message("/VMC/Ext/Root/Pos", "root", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)]
    messages += [osc_message("/VMC/Ext/Bone/Pos", name, *row) for name, row in zip(enc.bones, values)]
    return osc_bundle(messages)


def osc_reference(skeleton, joints, handle, pose, weights=None, layers=None) -> bytes:
    """python-osc's bundle of a frame in puppet's namespace, values computed apart."""
    exact = pose.exact_rotations()
    values = OscEncoder(skeleton, joints).joint_values(exact, skeleton.world(exact)).tolist()
    messages = [osc_message("/puppet/handle", *map(float, handle))]
    if layers is not None:
        messages += [osc_message("/puppet/layer/handle", name, *map(float, h)) for name, h in zip(*layers)]
    messages += [osc_message(f"/puppet/joint/{name}", *row) for name, row in zip(skeleton.joints, values)]
    if weights is not None:
        messages += [osc_message("/puppet/key", i, float(w)) for i, w in enumerate(weights)]
    return osc_bundle(messages)


def random_pose(rng, skeleton, noise=0.0):
    """A random pose; ``noise`` makes the matrices not quite rotations (as the paper's are)."""
    rot = random_rotations(rng, (len(skeleton),)) + rng.normal(scale=noise, size=(len(skeleton), 3, 3))
    return Pose(rng.normal(scale=0.3, size=3) + [0, 0.95, 0], rot)


def test_vmc_frames_over_udp_are_python_oscs_bundles():
    sk = characters.load("humanoid")
    rng = np.random.default_rng(11)
    poses = [random_pose(rng, sk, noise) for noise in (0.0, 1e-3, 0.05, 0.3)]
    times = [0.0, 1 / 3, 2.5e-7, 1234.56789]
    with Receiver() as rx:
        out = StreamOutput([f"vmc://127.0.0.1:{rx.port}"], sk)
        for t, pose in zip(times, poses):
            out.frame(t, np.zeros(3), pose)
        out.close()
        assert rx.wait(len(poses)) == len(poses)
        got = list(rx.datagrams)
    assert got == [vmc_reference(sk, pose, t) for t, pose in zip(times, poses)]


@pytest.mark.parametrize("joints", ["local", "world"])
def test_osc_frames_over_udp_are_python_oscs_bundles(joints):
    rig = rigs.load("wave")
    sk = rig.skeleton
    rng = np.random.default_rng(12)
    handles = [np.array([0.1, 1.4, 0.4]) + rng.normal(scale=0.1, size=3) for _ in range(3)]
    poses = [rig.pose_at(h) for h in handles] + [random_pose(rng, sk, 0.05)]
    handles.append(np.array([-0.2, 0.9, 0.1]))
    with Receiver() as rx:
        out = StreamOutput([f"osc://127.0.0.1:{rx.port}?joints={joints}"], sk, weights=rig.weights_at)
        for i, (h, pose) in enumerate(zip(handles, poses)):
            out.frame(i / 120, h, pose)
        out.close()
        assert rx.wait(len(poses)) == len(poses)
        got = list(rx.datagrams)
    assert got == [osc_reference(sk, joints, h, pose, rig.weights_at(h)) for h, pose in zip(handles, poses)]


def test_layers_and_a_changing_key_count_are_laid_out_again():
    sk = characters.load("lamp")
    rng = np.random.default_rng(13)
    enc = OscEncoder(sk)
    frames = [  # (weights, layers): the bundle's shape changes from frame to frame
        (None, None),
        (np.array([0.25, 0.75]), None),
        (np.array([0.2, 0.3, 0.5]), (["body", "arm"], rng.normal(size=(2, 3)))),
        (np.array([0.2, 0.3, 0.5]), (["body", "left hand"], rng.normal(size=(2, 3)))),
        (None, (["body"], rng.normal(size=(1, 3)))),
        (np.array([1.0]), None),
    ]
    for weights, layers in frames:
        handle = rng.normal(size=3)
        pose = random_pose(rng, sk, 0.01).exact_rotations()
        got = enc.frame(handle, pose, weights, layers)
        assert got == osc_reference(sk, "local", handle, pose, weights, layers)


def test_float_words_round_as_numpy_and_python_osc_do():
    rng = np.random.default_rng(14)
    f32 = np.finfo(np.float32)
    values = np.concatenate([
        rng.normal(size=200), rng.normal(scale=1e30, size=50), rng.normal(scale=1e-40, size=50),
        [0.0, -0.0, 1.0 + 2.0**-24, 1.0 + 3 * 2.0**-24, float(f32.max), 2.0 * float(f32.max), -1e300,
         float(f32.tiny) / 3, 5e-46, np.inf, -np.inf],
    ])
    words = np.zeros(len(values) + 3, dtype=np.uint32)
    slots = np.arange(len(values)) + 2  # any words, in any place
    put_be32(values, slots, words)
    got = words[2:-1].tobytes()
    with np.errstate(over="ignore"):  # 2·max and −1e300 overflow to ±inf, as they should
        assert got == values.astype(">f4").tobytes()
    finite = np.abs(values) <= float(f32.max)  # struct (python-osc) refuses what overflows float32
    assert [got[4 * i:4 * i + 4] for i in np.flatnonzero(finite)] == [struct.pack(">f", v) for v in values[finite]]
    assert words[:2].tolist() == [0, 0] and words[-1] == 0
    nan = np.zeros(1, dtype=np.uint32)
    put_be32(np.array([np.nan]), np.array([0]), nan)
    assert np.isnan(np.frombuffer(nan.tobytes(), ">f4")[0])
