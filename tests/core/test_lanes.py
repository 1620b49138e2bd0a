"""SIMD lanes give every matrix exactly what the one-matrix-at-a-time kernel gives it.

The orthonormalization runs LANES matrices side by side and freezes each lane when it
converges; these tests hold it to the serial kernel (``serial_paper.paper``, an
operation-for-operation transliteration of it, fused multiply-adds included) on every
kind of matrix the property tests make, in every lane position, and the whole handle →
pose pipeline to 1e-12 on random rigs. The fused multiply-adds keep results within
1e-12 of the kernel before them (``serial_paper.paper_unfused``) and every matrix's
iterations the same.
"""

import platform

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import random_rig, random_rotations
from core import reference, serial_paper
from puppet.engine import _kernels
from puppet.engine.rotation import orthonormalize

# Columns in a cone of ~1e-4 rad: the iteration is still going after its 10 steps
# (found by searching the serial kernel; it gives up and returns the 10th state).
NOT_CONVERGING = np.array([
    [-0.6086376307005504, -0.6085024788639991, -0.6085187553800836, 0.05005154778386399, 0.05003127792417417,
     0.0501370750519748, -0.7918422907203402, -0.791853885537222, -0.7918054701022016],
    [-0.07353150736673374, -0.07363358975955946, -0.07353356051280523, 0.9970630281194609, 0.9971560066699006,
     0.9970337695381496, 0.021177766291974646, 0.02112989392356167, 0.021070160153881655],
]).reshape(-1, 3, 3)


def matrices(rng) -> np.ndarray:
    """Interpolated-looking matrices of every kind the kernel meets, shuffled together."""
    rot = random_rotations(rng, (120,))
    near = rot + rng.normal(size=rot.shape) * 10.0 ** rng.uniform(-6, 0, size=(120, 1, 1))
    general = rng.normal(size=(60, 3, 3))
    scaled = general[:20] * 10.0 ** rng.uniform(-300, 300, size=(20, 1, 1))
    reflections = rot[:20] * np.array([1.0, 1.0, -1.0])
    parallel = general[20:40].copy()
    parallel[:, :, 1] = parallel[:, :, 0] * rng.uniform(0.5, 2, size=(20, 1)) \
        + rng.normal(size=(20, 3)) * 10.0 ** rng.uniform(-9, -3, size=(20, 1))
    zero_column = general[40:50].copy()
    zero_column[:, :, rng.integers(0, 3)] = 0.0
    cone = rng.normal(size=(3,))[None, :, None] + 1e-4 * rng.normal(size=(20, 3, 3))
    special = np.stack([np.zeros((3, 3)), np.eye(3), -np.eye(3), np.full((3, 3), np.nan),
                        np.diag([np.inf, 1.0, 1.0]), np.diag([1e308, 1e308, 1e308]), np.diag([1e-300, 1.0, 1.0])])
    mats = np.concatenate([near, general, scaled, reflections, parallel, zero_column, cone, special,
                           NOT_CONVERGING])
    return mats[rng.permutation(len(mats))]


def serial(m, paper=serial_paper.paper):
    """The serial kernel's (result, converged), its polar fallback included."""
    out, converged, _ = paper(m)
    if out is None:
        out = orthonormalize(m, "polar")
    return out, converged


def test_lanes_equal_the_serial_kernel_exactly(rng):
    mats = matrices(rng)
    out, ok = orthonormalize(mats, "paper", return_converged=True)
    kinds = {"converged": 0, "ran out of iterations": 0, "fell back to polar": 0}
    for i, m in enumerate(mats):
        want, converged = serial(m)
        assert ok[i] == converged, f"matrix {i}: converged {ok[i]}, serial {converged}"
        np.testing.assert_array_equal(out[i], want, err_msg=f"matrix {i}")
        if converged:
            kinds["converged"] += 1
        elif serial_paper.paper(m)[0] is not None:
            kinds["ran out of iterations"] += 1
        else:
            kinds["fell back to polar"] += 1
    # The cases are really there (else the test would prove little).
    assert kinds["ran out of iterations"] >= len(NOT_CONVERGING)
    assert kinds["fell back to polar"] >= 40 and kinds["converged"] >= 200


@pytest.mark.parametrize("count", [1, 3, 8, 9, 17, 64])
def test_a_lane_does_not_depend_on_its_neighbours(rng, count):
    mats = matrices(rng)
    alone = np.array([orthonormalize(m, "paper") for m in mats[:count]])
    for _ in range(3):
        perm = rng.permutation(len(mats))
        together = orthonormalize(mats[perm], "paper")
        where = np.argsort(perm)[:count]
        np.testing.assert_array_equal(together[where], alone)


def test_the_iteration_count_varies_within_one_batch(rng):
    """Neighbouring lanes that need different numbers of steps: the fast ones stay frozen."""
    rot = random_rotations(rng, (8,))
    noise = 10.0 ** np.array([-7, -1, -4, -0.3, -6, -2, -0.5, -5])[:, None, None]
    mats = rot + noise * rng.normal(size=(8, 3, 3))
    steps = [serial_paper.iterations(m) for m in mats]
    assert len(set(steps)) >= 3
    np.testing.assert_array_equal(orthonormalize(mats, "paper"), np.array([serial(m)[0] for m in mats]))


def expected_pipeline(rig, xs, paper=serial_paper.paper):
    """World transforms and per-joint convergence from the channels, the serial kernel and plain FK."""
    sk = rig.skeleton
    m = len(sk)
    channels = rig.channels_at(xs)
    worlds, ok = [], np.ones((len(xs), m), dtype=bool)
    for i, vals in enumerate(channels):
        rots = vals[3:].reshape(m, 3, 3).copy()
        if rig.orthonormalize == "paper":
            for j in range(m):
                rots[j], ok[i, j] = serial(rots[j], paper)
        worlds.append(reference.world(sk.parents, sk.offsets, vals[:3], rots))
    return np.array(worlds), ok, channels


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    m=st.integers(1, 20),
    n=st.integers(0, 12),
    layout=st.sampled_from(["spread", "line", "plane", "near-plane"]),
    kernel=st.sampled_from(["linear", "cubic"]),
    method=st.sampled_from(["paper", "paper", "none"]),
    count=st.integers(1, 40),
)
def test_batch_and_single_match_the_serial_pipeline(seed, m, n, layout, kernel, method, count):
    rng = np.random.default_rng(seed)
    rig = random_rig(rng, m=m, n=n, layout=layout, kernel=kernel, orthonormalize=method)
    # Far handles extrapolate into matrices that converge slowly or not at all.
    xs = rng.uniform(-1, 1, size=(count, 3)) * 10.0 ** rng.uniform(0, 1.5, size=(count, 1))
    want, ok, channels = expected_pipeline(rig, xs)
    scale = max(1.0, float(np.abs(want).max()))
    worlds = rig.worlds_at(xs)
    assert np.abs(worlds - want).max() <= 1e-12 * scale
    bad = tuple(rig.skeleton.joints[j] for j in np.flatnonzero(~ok.all(axis=0)))
    assert rig.unconverged == bad
    poses = rig.poses_at(xs)
    np.testing.assert_array_equal(poses.root, channels[:, :3])
    for i in (0, count // 2, count - 1):
        np.testing.assert_array_equal(rig.world_at(xs[i]), worlds[i])
        single = rig.pose_at(xs[i])
        np.testing.assert_array_equal(single.rotations, poses.rotations[i])
        assert rig.unconverged == tuple(rig.skeleton.joints[j] for j in np.flatnonzero(~ok[i]))


def test_the_oracles_fused_multiply_add_rounds_once():
    a = 1.0 + 2.0**-30
    # a² = 1 + 2⁻²⁹ + 2⁻⁶⁰: the last term is lost when the product is rounded first.
    assert a * a - (1.0 + 2.0**-29) == 0.0
    assert serial_paper.fma(a, a, -(1.0 + 2.0**-29)) == 2.0**-60


def conditioning(m) -> float:
    """Smallest over largest singular value of m's normalized columns (0 if degenerate)."""
    with np.errstate(all="ignore"):
        cols = m / np.linalg.norm(m, axis=0)
        if not np.isfinite(cols).all():
            return 0.0
        sv = np.linalg.svd(cols, compute_uv=False)
        ratio = float(sv[-1] / sv[0])
    return ratio if np.isfinite(ratio) else 0.0


def test_fused_multiply_adds_keep_the_unfused_kernels_iterations_and_results(rng):
    mats = np.concatenate([matrices(rng) for _ in range(3)])
    out, ok = orthonormalize(mats, "paper", return_converged=True)
    changed = 0
    for i, m in enumerate(mats):
        fused, fused_ok, fused_steps = serial_paper.paper(m)
        unfused, unfused_ok, unfused_steps = serial_paper.paper_unfused(m)
        # Same outcome after the same steps: converged, ran out of steps, or fell back to polar.
        assert (fused is None) == (unfused is None) and fused_ok == unfused_ok == ok[i], f"matrix {i}"
        assert fused_steps == unfused_steps, f"matrix {i}"
        if unfused is None:
            continue
        changed += bool((fused != unfused).any())
        # Nearly parallel columns make the iteration itself amplify a rounding of the input
        # (1e-10 apart at conditioning 2e-6); everywhere else the two agree to 1e-12.
        if conditioning(m) >= 1e-3:
            np.testing.assert_allclose(out[i], unfused, rtol=0, atol=1e-12, err_msg=f"matrix {i}")
    assert changed > 100  # the kernel really fuses (else this test would prove nothing)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    m=st.integers(1, 20),
    n=st.integers(0, 12),
    layout=st.sampled_from(["spread", "line", "plane", "near-plane"]),
    kernel=st.sampled_from(["linear", "cubic"]),
    count=st.integers(1, 40),
)
def test_the_pipeline_stays_within_1e_12_of_the_unfused_kernel(seed, m, n, layout, kernel, count):
    """The issue's bound: random rigs, degenerate key sets, far handles (joints that do not converge)."""
    rng = np.random.default_rng(seed)
    rig = random_rig(rng, m=m, n=n, layout=layout, kernel=kernel)
    xs = rng.uniform(-1, 1, size=(count, 3)) * 10.0 ** rng.uniform(0, 1.5, size=(count, 1))
    want, ok, _ = expected_pipeline(rig, xs, serial_paper.paper_unfused)
    scale = max(1.0, float(np.abs(want).max()))
    worlds = rig.worlds_at(xs)
    assert np.abs(worlds - want).max() <= 1e-12 * scale
    assert rig.unconverged == tuple(rig.skeleton.joints[j] for j in np.flatnonzero(~ok.all(axis=0)))
    for i in (0, count - 1):
        assert np.abs(rig.world_at(xs[i]) - want[i]).max() <= 1e-12 * scale


def test_the_lanes_compile_to_vector_and_fused_instructions_where_the_machine_has_them():
    """What ``puppet bench`` reports as the kernel's instruction set, read from its assembly."""
    isa = _kernels.vector_isa()
    if platform.machine().lower() in ("x86_64", "amd64"):
        assert isa["width_bits"] >= 128, isa  # SSE2 at least: the lanes are vectorized
    if "fma" in isa["features"].split(", "):
        assert isa["fma"] and "+ FMA" in isa["isa"], isa


def test_lane_width_is_what_the_scratch_layout_assumes():
    assert _kernels.CHUNK % _kernels.LANES == 0
    assert _kernels.LANES % _kernels.SUB == 0  # the iteration's groups of lanes
    assert _kernels.LANE_ROWS * _kernels.LANES == _kernels._STEPS + _kernels.LANES  # the last row


@pytest.mark.parametrize("method", [_kernels.METHOD_PAPER, _kernels.METHOD_POLAR, _kernels.METHOD_NONE])
@pytest.mark.parametrize("nl", [1, 5, _kernels.LANES])
def test_rows_read_in_place_give_what_the_lane_scratch_gives(rng, method, nl):
    """A batch hands each joint's rows to the iteration where they lie (no copy into the scratch)."""
    mats = matrices(rng)
    lanes, rows = _kernels.LANES, 9 * _kernels.LANES
    m33 = np.empty((3, 3))
    for b0 in range(0, len(mats) - lanes, lanes):
        block = mats[b0:b0 + lanes].reshape(lanes, 9).T.ravel()  # row e holds entry e of every lane
        src = rng.normal(size=3 * rows)
        at = int(rng.integers(0, 2 * rows))
        src[at:at + rows] = block
        before = src.copy()
        w = np.full(_kernels.LANE_ROWS * lanes, np.nan)
        w[:rows] = block
        steps = _kernels.orthonormalize_lanes(w, nl, method, m33)
        w2 = np.full(_kernels.LANE_ROWS * lanes, np.nan)
        assert _kernels.orthonormalize_rows(src, at, w2, nl, method, m33) == steps
        out = slice(_kernels._OUT, _kernels._STATUS + nl)
        np.testing.assert_array_equal(w2[out].reshape(-1), w[out].reshape(-1))
        np.testing.assert_array_equal(w2[_kernels._STEPS:_kernels._STEPS + nl], w[_kernels._STEPS:_kernels._STEPS + nl])
        np.testing.assert_array_equal(src, before)  # the input is only read
        if method == _kernels.METHOD_PAPER:
            for ln in range(nl):
                want, converged = serial(mats[b0 + ln])
                np.testing.assert_array_equal(w2[_kernels._OUT + ln:_kernels._STATUS:lanes], want.ravel())
                assert (w2[_kernels._STATUS + ln] > 0) == converged
