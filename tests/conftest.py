"""Shared test set-up: software GL everywhere, and small builders of rigs."""

from __future__ import annotations

import os

# A GPU workstation must render the same pixels as CI's llvmpipe for golden images.
os.environ.setdefault("LIBGL_ALWAYS_SOFTWARE", "1")

import sys
from pathlib import Path

import numpy as np
import pytest

# Test helper modules (tests/core/reference.py, ...) import as `core.reference`.
sys.path.insert(0, str(Path(__file__).resolve().parent))


def random_rotations(rng, shape=(), max_angle=np.pi):
    """Random rotation matrices (*shape, 3, 3) with angles up to ``max_angle``."""
    from puppet.rotation import from_axis_angle

    axis = rng.normal(size=shape + (3,))
    angle = rng.uniform(0, max_angle, size=shape)
    return from_axis_angle(axis, angle)


def random_skeleton(rng, m: int):
    """A random tree of m joints (each joint's parent is an earlier joint)."""
    from puppet.skeleton import Skeleton

    parents = [-1] + [int(rng.integers(0, j)) for j in range(1, m)]
    offsets = rng.normal(scale=0.2, size=(m, 3))
    offsets[0] = (0, 1, 0)
    return Skeleton([f"j{i}" for i in range(m)], parents, offsets, name=f"random{m}")


def random_rig(rng, m: int = 8, n: int = 6, layout: str = "spread", max_angle=np.pi / 2, kernel="linear",
               orthonormalize="paper"):
    """A random rig; ``layout`` is spread, line, plane or near-plane (for degenerate key sets)."""
    from puppet import Pose, Rig

    sk = random_skeleton(rng, m)
    rig = Rig(sk, kernel=kernel, orthonormalize=orthonormalize)
    pts = rng.uniform(-1, 1, size=(n, 3))
    if layout == "line":
        pts = np.outer(rng.uniform(-1, 1, n), rng.normal(size=3)) + rng.normal(size=3)
    elif layout == "plane":
        pts[:, 2] = 0.3
    elif layout == "near-plane":
        pts[:, 2] = 0.3 + rng.normal(scale=1e-5, size=n)
    for p in pts:
        rig.set_key(p, Pose(rng.normal(scale=0.2, size=3), random_rotations(rng, (m,), max_angle)))
    return rig


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


@pytest.fixture
def wave():
    from puppet import rigs

    return rigs.load("wave")
