"""The polar polish in lanes gives the true rotations the one-matrix-at-a-time kernel gives.

``Pose.exact_rotations`` (every display and export) polishes every joint of every frame
with Newton–Schulz steps in SIMD lanes and sends the matrices those cannot serve (far
from orthogonal, reflections, degenerate, non-finite) to the scaled Newton iteration
``_polar_into``, which polished every matrix before. These tests hold the result to that
kernel within 1e-12 on the property tests' mix of matrices and on random rigs' takes, check
that a matrix's result does not depend on its neighbours, and that the angles the take view
and ``puppet plot`` draw are those of the exact rotations bit for bit.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import random_rig, random_rotations
from core.test_lanes import matrices
from puppet import Pose
from puppet.engine import _kernels
from puppet.engine.rotation import angle_of, orthonormalize


def polar_one_by_one(mats: np.ndarray) -> np.ndarray:
    """Every matrix through _polar_into alone (what exact_rotations did for each before the lanes)."""
    out = np.array(mats, dtype=np.float64).reshape(-1, 3, 3).copy()
    for m in out:
        _kernels._polar_into(m)
    return out.reshape(np.shape(mats))


def lanes_served(mats: np.ndarray) -> np.ndarray:
    """Which matrices the lanes serve (the rest take _polar_into), by the kernel's own test."""
    flat = np.asarray(mats, dtype=np.float64).reshape(-1, 3, 3)
    served = np.zeros(len(flat), dtype=bool)
    for i, m in enumerate(flat):
        w = np.empty(_kernels.LANE_ROWS * _kernels.LANES)
        for e in range(9):
            w[e * _kernels.LANES:(e + 1) * _kernels.LANES] = m.ravel()[e]
        _kernels._polish_lanes(w)
        served[i] = w[_kernels._STATUS] > 0
    return served


def test_the_lanes_give_the_polar_kernels_rotations_on_every_kind_of_matrix(rng):
    mats = matrices(rng)
    want = polar_one_by_one(mats)
    got = orthonormalize(mats, "polar")
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    served = lanes_served(mats)
    # Both paths are really taken (else the test would prove little).
    assert served.sum() >= 60 and (~served).sum() >= 100
    # Every result is a rotation.
    eye = np.broadcast_to(np.eye(3), got.shape)
    np.testing.assert_allclose(np.swapaxes(got, 1, 2) @ got, eye, rtol=0, atol=1e-14)
    assert (np.linalg.det(got) > 0).all()


def test_nearly_orthogonal_matrices_take_the_lanes_and_match_the_svd(rng):
    """The paper's output (columns orthogonal to ~1e-3) and worse, up to the lanes' limit."""
    rot = random_rotations(rng, (400,))
    scale = 10.0 ** rng.uniform(-17, -1.7, size=(400, 1, 1))
    mats = rot + rng.normal(size=rot.shape) * scale
    assert lanes_served(mats).all()
    got = orthonormalize(mats, "polar")
    np.testing.assert_allclose(got, polar_one_by_one(mats), rtol=0, atol=1e-12)
    u, _, vt = np.linalg.svd(mats)
    np.testing.assert_allclose(got, u @ vt, rtol=0, atol=1e-12)


@pytest.mark.parametrize("count", [1, 3, 8, 9, 17, 64])
def test_a_matrix_does_not_depend_on_its_neighbours(rng, count):
    mats = matrices(rng)
    alone = np.array([orthonormalize(m, "polar") for m in mats[:count]])
    for _ in range(3):
        perm = rng.permutation(len(mats))
        together = orthonormalize(mats[perm], "polar")
        np.testing.assert_array_equal(together[np.argsort(perm)[:count]], alone)


def test_poses_share_lanes_joint_by_joint_with_the_same_results(rng):
    """A batch of poses polishes the same joint of consecutive poses together: same as alone."""
    mats = matrices(rng)[:7 * 39].reshape(39, 7, 3, 3)
    pose = Pose(np.zeros((39, 3)), mats)
    exact = pose.exact_rotations().rotations
    np.testing.assert_allclose(exact, polar_one_by_one(mats), rtol=0, atol=1e-12)
    for i in (0, 7, 8, 38):
        np.testing.assert_array_equal(pose[i].exact_rotations().rotations, exact[i])
    np.testing.assert_array_equal(pose[[3, 30, 38]].exact_rotations().rotations, exact[[3, 30, 38]])


def test_exact_angles_are_the_angles_of_the_exact_rotations(rng):
    mats = matrices(rng)[:9 * 31].reshape(31, 9, 3, 3)
    pose = Pose(np.zeros((31, 3)), mats)
    np.testing.assert_array_equal(pose.exact_angles(), angle_of(pose.exact_rotations().rotations))
    np.testing.assert_array_equal(pose[5].exact_angles(), angle_of(pose[5].exact_rotations().rotations))
    assert pose.exact_angles().shape == (31, 9) and pose[0].exact_angles().shape == (9,)
    frozen = mats.copy()
    frozen.flags.writeable = False  # a read-only input is read, not refused
    np.testing.assert_array_equal(Pose(np.zeros((31, 3)), frozen, copy=False).exact_angles(), pose.exact_angles())


def test_a_take_sized_batch_in_parallel_equals_the_serial_one(rng):
    """From PARALLEL_FROM × CHUNK matrices the polish runs on numba's threads: same results."""
    n = _kernels.PARALLEL_FROM * _kernels.CHUNK // 4 + 5
    base = random_rotations(rng, (n, 4))
    mats = base + rng.normal(size=base.shape) * 10.0 ** rng.uniform(-9, -2, size=(n, 4, 1, 1))
    mats[::997] = rng.normal(size=(len(mats[::997]), 4, 3, 3))  # some far from orthogonal
    pose = Pose(np.zeros((n, 3)), mats)
    exact = pose.exact_rotations().rotations
    serial = mats.copy()
    cosines = np.empty(serial.size // 9)
    _kernels._polish_serial(serial.reshape(-1), 4, cosines, True)
    np.testing.assert_array_equal(exact, serial)
    np.testing.assert_array_equal(pose.exact_angles(), angle_of(serial))
    np.testing.assert_array_equal(np.arccos(cosines).reshape(n, 4), angle_of(serial))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    m=st.integers(1, 20),
    n=st.integers(0, 12),
    layout=st.sampled_from(["spread", "line", "plane", "near-plane"]),
    kernel=st.sampled_from(["linear", "cubic"]),
    count=st.integers(1, 40),
)
def test_exact_rotations_of_random_rigs_stay_within_1e_12_of_the_polar_kernel(seed, m, n, layout, kernel, count):
    rng = np.random.default_rng(seed)
    rig = random_rig(rng, m=m, n=n, layout=layout, kernel=kernel)
    # Far handles extrapolate into matrices the paper's iteration leaves far from orthogonal.
    xs = rng.uniform(-1, 1, size=(count, 3)) * 10.0 ** rng.uniform(0, 1.5, size=(count, 1))
    poses = rig.poses_at(xs)
    exact = poses.exact_rotations()
    np.testing.assert_allclose(exact.rotations, polar_one_by_one(poses.rotations), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(exact.root, poses.root)
    np.testing.assert_array_equal(poses.exact_angles(), angle_of(exact.rotations))
    np.testing.assert_array_equal(rig.pose_at(xs[0]).exact_rotations().rotations, exact.rotations[0])


def test_the_polish_compiles_to_vector_instructions():
    """The lanes' steps are packed double-precision arithmetic (xmm at least), not scalar code."""
    import re

    import numba as nb

    probe = nb.njit(error_model="numpy", nogil=True)(_kernels._polish_lanes.py_func)
    probe.compile((nb.float64[::1],))
    asm = "\n".join(probe.inspect_asm().values())
    packed = re.findall(r"\bv?(?:fn?m(?:add|sub)\d{3}|mul|add|sub)pd\b", asm)
    assert len(packed) >= 60, f"{len(packed)} packed double operations"
