"""puppet.engine.rotation: the paper's orthonormalization, polar, and conversions."""

import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import random_rotations
from core.reference import paper_orthonormalize
from puppet.engine.rotation import (
    from_euler,
    from_quaternion,
    orthonormality_error,
    orthonormalize,
    quaternion_continuity,
    residual,
    to_euler,
    to_quaternion,
    unwrap_euler,
)


def blended(rng, n):
    """Matrices like the RBF produces: weighted blends (and extrapolations) of rotations."""
    a, b = random_rotations(rng, (n,), 1.5), random_rotations(rng, (n,), 1.5)
    t = rng.uniform(-0.5, 1.5, size=(n, 1, 1))
    return (1 - t) * a + t * b + rng.normal(scale=0.02, size=(n, 3, 3))


def test_paper_method_is_the_appendix_iteration(rng):
    mats = blended(rng, 500)
    got, ok = orthonormalize(mats, "paper", return_converged=True)
    ref = np.array([paper_orthonormalize(m) for m in mats])
    good = ok
    assert good.mean() > 0.95
    np.testing.assert_allclose(got[good], ref[good], atol=1e-12)


def test_paper_output_is_nearly_orthonormal(rng):
    got, ok = orthonormalize(blended(rng, 2000), "paper", return_converged=True)
    assert orthonormality_error(got[ok]).max() <= 1e-3
    assert residual(got[ok]).max() < 1e-6
    assert np.linalg.det(got).min() > 0


def test_polar_is_the_nearest_rotation(rng):
    mats = rng.normal(size=(1000, 3, 3))
    got = orthonormalize(mats, "polar")
    assert orthonormality_error(got).max() <= 1e-9
    assert np.linalg.det(got).min() > 0
    u, _, vt = np.linalg.svd(mats)
    d = np.ones((1000, 3))
    d[:, 2] = np.sign(np.linalg.det(u @ vt))
    np.testing.assert_allclose(got, u @ (d[:, :, None] * vt), atol=1e-9)


@pytest.mark.parametrize("method", ["paper", "polar"])
def test_a_take_sized_batch_in_parallel_equals_the_serial_one_exactly(rng, method):
    # Past PARALLEL_FROM × CHUNK matrices the work is split over threads; every matrix is
    # done alone, so the split must not change a single bit (degenerate ones included).
    from puppet.engine import _kernels

    n = _kernels.PARALLEL_FROM * _kernels.CHUNK + 37  # a ragged last block
    mats = blended(rng, n)
    mats[::997] = rng.normal(size=mats[::997].shape)  # far from any rotation
    mats[5] = 0.0
    mats[6] = -np.eye(3)  # a reflection
    code = {"paper": _kernels.METHOD_PAPER, "polar": _kernels.METHOD_POLAR}[method]
    serial, parallel = mats.copy(), mats.copy()
    ok_s, ok_p = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)
    if method == "polar":  # the polar polish in lanes (tests/core/test_polish.py)
        _kernels._polish_serial(serial.reshape(-1), 1, np.empty(0), True)
        ok_s[:] = True
    else:
        _kernels._orthonormalize_serial(serial, code, ok_s)
    _kernels.orthonormalize_many(parallel, code, ok_p)
    assert np.array_equal(serial, parallel)
    assert np.array_equal(ok_s, ok_p)
    assert not np.array_equal(serial, mats)  # something was done


@pytest.mark.slow
def test_reflections_get_the_nearest_rotation_without_lapack(tmp_path):
    """det ≤ 0 matrices (the SVD-with-sign-fix case) are served without SciPy/LAPACK.

    numba's ``np.linalg`` needs SciPy, which the core install has not: the kernels are
    compiled here into an empty cache with SciPy made unimportable.
    """
    code = (
        "import sys; sys.modules['scipy'] = None\n"
        "import numpy as np\n"
        "from puppet.engine.rotation import orthonormalize\n"
        "m = np.random.default_rng(1).normal(size=(200, 3, 3))\n"
        "m[:, :, 2] *= np.sign(np.linalg.det(m))[:, None]\n"
        "m[:, :, 2] *= -1\n"  # every matrix a reflection
        "np.save(sys.argv[1], np.stack([m, orthonormalize(m, 'polar')]))\n"
    )
    out = tmp_path / "r.npy"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    subprocess.run([sys.executable, "-c", code, str(out)], check=True, env=env, timeout=300)
    mats, got = np.load(out)
    assert (np.linalg.det(mats) < 0).all()
    u, _, vt = np.linalg.svd(mats)
    d = np.ones((200, 3))
    d[:, 2] = np.sign(np.linalg.det(u @ vt))
    np.testing.assert_allclose(got, u @ (d[:, :, None] * vt), atol=1e-12)


def test_degenerate_input_never_gives_nan():
    mats = np.array([np.zeros((3, 3)), np.diag([1.0, 0, 0]), -np.eye(3), np.full((3, 3), 1e300),
                     np.diag([1.0, 1.0, -1.0]), np.full((3, 3), np.nan)])
    for method in ("paper", "polar"):
        got, ok = orthonormalize(mats, method, return_converged=True)
        assert np.all(np.isfinite(got)), method
        assert np.linalg.det(got).min() > 0.99
    assert not orthonormalize(mats, "paper", return_converged=True)[1][:3].any()


def test_unknown_method_is_named():
    with pytest.raises(ValueError, match="unknown method 'svd'"):
        orthonormalize(np.eye(3), "svd")


def test_quaternion_round_trip(rng):
    r = random_rotations(rng, (500,))
    q = to_quaternion(r)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1, atol=1e-12)
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(from_quaternion(q), r, atol=1e-10)
    flips = quaternion_continuity(np.array([q[0], -q[0], q[0]]))
    assert np.all(np.sum(flips[1:] * flips[:-1], axis=-1) > 0)


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_round_trip(rng, order):
    r = random_rotations(rng, (300,))
    np.testing.assert_allclose(from_euler(to_euler(r, order), order), r, atol=1e-9)
    # gimbal lock: middle angle ±90°
    lock = from_euler(np.array([[0.3, np.pi / 2, 0.2], [0.1, -np.pi / 2, -0.4]]), order)
    np.testing.assert_allclose(from_euler(to_euler(lock, order), order), lock, atol=1e-6)


def test_unwrap_euler_removes_jumps():
    a = np.radians(np.array([[170.0, 0, 0], [179.0, 0, 0], [-179.0, 0, 0], [-170.0, 0, 0]]))
    u = np.degrees(unwrap_euler(a))
    assert np.abs(np.diff(u[:, 0])).max() < 10
