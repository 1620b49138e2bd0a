"""The batch's interpolation product rounds exactly as a single query's.

The batch computes LANES poses' basis values side by side (``_kernels._basis_lanes``)
and multiplies them by the coefficient matrix with the lanes as the vector dimension and
the running sums in vector registers (``_kernels._lanes_product``), both explicit LLVM
vector IR; a single query computes its one pose's basis (``_kernels._basis_into``) and runs
the same fused multiply-adds in the same row order (``_kernels._product``). These tests
hold the two to bit-for-bit equality for every shape the blocking has edges at, and the
product to a plain numpy product to 1e-12.
"""

import numba
import numpy as np
import pytest

from conftest import random_rotations
from puppet.engine import _kernels

LANES = _kernels.LANES
BLOCK = _kernels.BLOCK


@numba.njit
def lanes_product(basis_lanes, coef):
    vals = np.empty((coef.shape[1], LANES))
    _kernels._lanes_product(vals, basis_lanes, coef)
    return vals


@numba.njit
def lanes_basis(xs, lo, nl, centers, mu, dirs, kernel):
    basis = np.full((centers.shape[0] + 1 + dirs.shape[0], LANES), np.nan)
    _kernels._basis_lanes(basis, xs, lo, nl, centers, mu, dirs, kernel)
    return basis


@numba.njit
def single_basis(x, centers, mu, dirs, kernel):
    basis = np.full(centers.shape[0] + 1 + dirs.shape[0], np.nan)
    _kernels._basis_into(x, centers, mu, dirs, kernel, basis)
    return basis


@pytest.mark.parametrize("kernel", [_kernels.KERNEL_LINEAR, _kernels.KERNEL_CUBIC])
@pytest.mark.parametrize("n, r", [(0, 0), (1, 0), (5, 2), (20, 3)])
@pytest.mark.parametrize("lo, nl", [(0, LANES), (3, 5), (12, 1)])
def test_lanes_basis_equals_the_single_basis_exactly(rng, kernel, n, r, lo, nl):
    """Every lane, idle ones (repeating the last pose) included; handles from near to far
    beyond MAX_RADIUS (pulled back lane by lane), so each branch of the single basis is met."""
    centers = rng.normal(size=(n, 3))
    mu = rng.normal(size=3)
    dirs = np.linalg.qr(rng.normal(size=(3, 3)))[0][:r]
    xs = rng.normal(size=(13, 3)) * 10.0 ** rng.uniform(-3, 8, size=(13, 1))
    far = np.linalg.norm(xs - mu, axis=1) > _kernels.MAX_RADIUS
    assert far.any() and not far.all()
    basis = lanes_basis(xs, lo, nl, centers, mu, dirs, kernel)
    for ln in range(LANES):
        np.testing.assert_array_equal(basis[:, ln], single_basis(xs[lo + min(ln, nl - 1)], centers, mu, dirs, kernel))


def test_lanes_basis_reads_strided_handles(rng):
    centers, mu, dirs = rng.normal(size=(7, 3)), rng.normal(size=3), np.eye(3)[:2]
    xs = rng.normal(size=(LANES, 6))[:, ::2]  # a view with a column stride of two floats
    basis = lanes_basis(xs, 0, LANES, centers, mu, dirs, _kernels.KERNEL_CUBIC)
    for ln in range(LANES):
        np.testing.assert_array_equal(basis[:, ln], single_basis(np.ascontiguousarray(xs[ln]), centers, mu, dirs,
                                                                 _kernels.KERNEL_CUBIC))


@numba.njit
def single_products(basis, coef):
    out = np.empty((basis.shape[0], coef.shape[1]))
    for ln in range(basis.shape[0]):
        _kernels._product(out[ln:ln + 1], basis[ln:ln + 1], coef, 1)
    return out


@pytest.mark.parametrize("q", [1, 2, 7, 8, 9, 24, 33])
@pytest.mark.parametrize("k", [1, BLOCK - 1, BLOCK, BLOCK + 1, 2 * BLOCK + 3, 273])
def test_lanes_product_equals_the_single_product_exactly(rng, q, k):
    # Magnitudes over many orders and both signs, so differently ordered or differently
    # fused sums would round differently (and the test would see it).
    basis = rng.normal(size=(LANES, q)) * 10.0 ** rng.uniform(-3, 3, size=(LANES, q))
    coef = rng.normal(size=(q, k)) * 10.0 ** rng.uniform(-3, 3, size=(q, k))
    basis[0, 0] = 0.0  # a zero term and an exact cancellation: signed zeros must agree too
    coef[0, 0] = -1.0
    vals = lanes_product(np.ascontiguousarray(basis.T), coef)
    single = single_products(basis, coef)
    np.testing.assert_array_equal(vals.T, single)
    scale = np.abs(basis) @ np.abs(coef)
    assert np.all(np.abs(vals.T - basis @ coef) <= 1e-12 * scale)


def test_each_term_is_a_fused_multiply_add():
    """a·b + sum rounded once per term: a product that a separate multiply would round shows it."""
    a = 1.0 + 2.0 ** -30
    basis = np.array([[1.0, a]] * LANES)
    coef = np.array([[-(1.0 + 2.0 ** -29)], [a]])
    # −(1 + 2⁻²⁹) + a·a is exactly 2⁻⁶⁰; with a·a rounded on its own first it would be 0.
    vals = lanes_product(np.ascontiguousarray(basis.T), coef)
    np.testing.assert_array_equal(vals, np.full((1, LANES), 2.0 ** -60))
    np.testing.assert_array_equal(single_products(basis, coef), np.full((LANES, 1), 2.0 ** -60))


@numba.njit
def fk_lanes(roots, rots, parents, offsets, nl, at, world):
    m = rots.shape[1]
    chain = np.empty(12 * m * LANES)
    w = np.empty(_kernels.LANE_ROWS * LANES)
    vals = np.empty((3, LANES))
    for ln in range(LANES):
        for a in range(3):
            vals[a, ln] = roots[ln, a]
    for j in range(m):
        for ln in range(LANES):
            for e in range(9):
                w[_kernels._OUT + e * LANES + ln] = rots[ln, j, e // 3, e % 3]
        _kernels._fk_lanes(chain, w, vals, offsets, j, parents[j], world, at, nl)


@numba.njit
def fk_single(roots, rots, parents, offsets):
    world = np.empty((rots.shape[0], rots.shape[1], 4, 4))
    for ln in range(rots.shape[0]):
        _kernels._fk_into(roots[ln], rots[ln], parents, offsets, world[ln])
    return world


@pytest.mark.parametrize("nl", [1, 3, LANES])
def test_forward_kinematics_across_lanes_equals_the_single_pose_one_exactly(rng, nl):
    """Joint by joint across the lanes, then transposed into each pose's rows: the same
    products and sums as one pose at a time, and only the nl poses asked for are written."""
    m = 23
    parents = np.array([-1] + [int(rng.integers(0, j)) for j in range(1, m)])
    offsets = rng.normal(size=(m, 3))
    rots = random_rotations(rng, (LANES, m)) * rng.uniform(0.5, 2.0, size=(LANES, m, 1, 1))  # not only rotations
    roots = rng.normal(size=(LANES, 3)) * 100.0
    world = np.full((LANES + 2, m, 4, 4), np.nan)
    fk_lanes(roots, rots, parents, offsets, nl, 1, world)
    want = fk_single(roots, rots, parents, offsets)
    np.testing.assert_array_equal(world[1:1 + nl], want[:nl])
    assert np.isnan(world[0]).all() and np.isnan(world[1 + nl:]).all()
