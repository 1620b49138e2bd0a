"""Fixtures for the take and export tests: small real rigs and takes made from them."""

from __future__ import annotations

import numpy as np
import pytest

import puppet.cli as cli
from puppet import Part, Pose, Skeleton
from puppet import rotation as R
from puppet.engine.rig import Rig
from puppet.takes import Take


def chain_skeleton() -> Skeleton:
    """A 5-joint arm: root box, a twisting base, two capsule links and a sphere tip."""
    return Skeleton(
        ["root", "base", "upper", "lower", "tip"],
        [-1, 0, 1, 2, 3],
        [[0.0, 0.5, 0.0], [0.0, 0.1, 0.0], [0.0, 0.1, 0.0], [0.0, 0.4, 0.0], [0.0, 0.35, 0.0]],
        [
            Part("box", (0.0, 0.05, 0.0), (0.3, 0.1, 0.3), color=(0.3, 0.3, 0.8)),
            Part("sphere", (0.0, 0.0, 0.0), (0.06, 0.0, 0.0), color=(0.8, 0.3, 0.2)),
            Part("capsule", (0.0, 0.2, 0.0), (0.04, 0.32, 0.0), color=(0.2, 0.7, 0.3)),
            Part("capsule", (0.0, 0.175, 0.0), (0.035, 0.28, 0.0), color=(0.2, 0.7, 0.3)),
            Part("sphere", (0.0, 0.05, 0.0), (0.05, 0.0, 0.0), color=(0.9, 0.8, 0.1)),
        ],
        name="test-arm",
    )


def key_pose(skeleton: Skeleton, twist: float, bend: float, roll: float = 0.0, lift: float = 0.0) -> Pose:
    """A pose: base twisted about Y, links bent about X/Z, root lifted (radians, metres)."""
    rot = np.repeat(np.eye(3)[None], len(skeleton), axis=0)
    rot[1] = R.rot_y(twist)
    rot[2] = R.rot_x(bend) @ R.rot_z(roll)
    rot[3] = R.rot_x(0.7 * bend)
    rot[4] = R.rot_z(-roll)
    root = skeleton.offsets[0] + np.array([0.0, lift, 0.0])
    return Pose(root, rot)


def arm_rig() -> Rig:
    """Four non-coplanar keys; the base twist spans more than 180° so Euler angles must unwrap."""
    sk = chain_skeleton()
    rig = Rig(sk, name="arm")
    rig.set_key([0.0, 1.0, 0.0], key_pose(sk, 0.0, 0.0))
    rig.set_key([1.0, 1.0, 0.0], key_pose(sk, 2.6, 0.6, 0.3, 0.05))
    rig.set_key([-1.0, 1.0, 0.0], key_pose(sk, -2.6, -0.5, -0.2))
    rig.set_key([0.0, 1.5, 0.8], key_pose(sk, 0.4, 1.1, 0.5, 0.1))
    rig.set_key([0.0, 0.6, -0.6], key_pose(sk, -0.3, -0.8, 0.1))
    return rig


def sweep(n: int = 200, rate: float = 120.0):
    """Times (n,) and a handle path (n, 3) sweeping right, back through centre, to the left."""
    t = np.arange(n) / rate
    s = t / t[-1]
    handles = np.stack([np.sin(2 * np.pi * s) * 0.95, 1.0 + 0.3 * np.sin(np.pi * s), 0.2 * np.cos(3 * s)], axis=1)
    return t, handles


@pytest.fixture
def rig() -> Rig:
    return arm_rig()


@pytest.fixture
def take(rig) -> Take:
    t, h = sweep()
    return Take.from_arrays(rig, t, h)


@pytest.fixture
def take_file(tmp_path, take):
    path = tmp_path / "sweep.take.jsonl"
    take.save(path)
    return path


def turntable_rig() -> Rig:
    """Paper Figure 7: keys at 0°, 90°, 180°, 270° around the character with the base
    turned to face them (plus one above): circling the handle turns the base a full turn."""
    sk = chain_skeleton()
    rig = Rig(sk, name="turntable")
    for deg in (0, 90, 180, 270):
        a = np.radians(deg)
        rig.set_key([np.sin(a), 1.0, np.cos(a)], key_pose(sk, a, 0.3))
    rig.set_key([0.0, 2.0, 0.0], key_pose(sk, 0.0, -0.4))
    return rig


def circle(n: int = 240, turns: float = 1.25, rate: float = 120.0):
    """Times (n,) and a handle path (n, 3) circling the character ``turns`` times at 1 m."""
    t = np.arange(n) / rate
    a = 2 * np.pi * turns * np.arange(n) / (n - 1)
    return t, np.stack([np.sin(a), np.full(n, 1.0), np.cos(a)], axis=1)


@pytest.fixture
def helpers():
    """This module, for the builders above (a test module cannot import a conftest by name)."""
    import sys

    return sys.modules[__name__]


@pytest.fixture
def run(monkeypatch, capsys):
    """Run ``puppet ARGS`` through the real entry point (only this command group registered)."""
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("puppet.cli.capture",))

    def go(*argv):
        code = cli.main([str(a) for a in argv])
        out, err = capsys.readouterr()
        return code, out, err

    return go
