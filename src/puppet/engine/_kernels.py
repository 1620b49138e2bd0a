"""The maths of handle → pose, JIT-compiled once: the only implementation there is.

Everything here is compiled under the one JIT policy (:mod:`puppet.engine.jit`, cached:
the first run compiles, a few seconds; later processes load the cache). Single
queries, batches (a whole take, in parallel) and the public wrappers in
:mod:`puppet.engine.rbf`, :mod:`puppet.engine.rotation` and :mod:`puppet.engine.skeleton` all call the same
inner functions, so there is no fast path that can drift from a slow one.

Layout of an interpolated value vector (``k = 3 + 9m`` channels): the root
translation (3), then each joint's rotation matrix row-major (9 per joint).

The orthonormalization, the costly part, runs in SIMD lanes (see "the paper's
orthonormalization in SIMD lanes" below): a batch puts the same joint of LANES
consecutive poses side by side, a single query LANES joints of its pose. Batch and
single queries give bit-identical results (tests/core/test_lanes.py).

A batch keeps its LANES poses in lanes from end to end: the interpolation product
(:func:`_lanes_product`), the orthonormalization (:func:`_paper_lanes`) and the forward
kinematics (:func:`_fk_lanes`) are written as LLVM vector IR over the lanes, doing the
single query's multiply-adds, products and sums in its order (tests/core/test_lanes.py
and test_batch_product.py hold them to it bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, cast

import numpy as np
from llvmlite import ir as llvmir
from numba.core import cgutils, types
from numba.extending import intrinsic
from numba.np import arrayobj
from numpy.typing import NDArray

from .jit import kernel, prange

Floats = NDArray[np.float64]
Ints = NDArray[np.int64]
#: Convergence flags: bool arrays, or the int64 tail of a packed model's ``ints``.
Flags = NDArray[Any]
#: What :func:`_unpack` returns: centers, mu, dirs, coef, offsets, parents, kernel, method, k, m.
Unpacked = tuple[Floats, Floats, Floats, Floats, Floats, Ints, int, int, int, int]

PAPER_TOLERANCE = 1e-6
PAPER_MAX_ITERATIONS = 10
#: Handles farther than this from the keys' centroid (metres) are pulled back to it,
#: so absurd but finite input cannot overflow to inf/NaN.
MAX_RADIUS = 1.0e6

#: A column (relative to the matrix's largest entry) or a cross product of unit columns
#: shorter than this has collapsed: normalizing it would amplify rounding noise into an
#: arbitrary direction, so the joint counts as not converged (and falls back to polar).
DEGENERATE = 1e-6

#: Below this many poses, waking numba's thread pool costs more than it saves (under
#: load a one-pose parallel call took milliseconds instead of microseconds).
PARALLEL_FROM = 64
#: Poses per parallel work item: each item allocates its scratch once, not per pose
#: (allocating inside the parallel loop cost more than the maths).
CHUNK = 256

KERNEL_LINEAR = 1  # φ(r) = r
KERNEL_CUBIC = 3  # φ(r) = r³

METHOD_PAPER = 0
METHOD_POLAR = 1
METHOD_NONE = 2

_jit = kernel()
_pjit = kernel(parallel=True)


@_jit
def _polar_general_into(m: Floats) -> None:
    """Nearest rotation to any finite 3×3 ``m`` in place (the case Newton cannot serve).

    The rotation R maximizing trace(Rᵀm) — the SVD's U·Vᵀ with the determinant sign
    fixed — is the quaternion of the largest eigenvalue of a symmetric 4×4 matrix
    built from ``m`` (the quaternion form of the orthogonal Procrustes problem). Its
    eigenvectors come from a cyclic Jacobi iteration on a 4×4 scratch array, so no
    LAPACK is involved (numba's ``np.linalg`` needs SciPy, which the core install has not).
    """
    k = np.empty((4, 4))
    k[0, 0] = m[0, 0] + m[1, 1] + m[2, 2]
    k[1, 1] = m[0, 0] - m[1, 1] - m[2, 2]
    k[2, 2] = -m[0, 0] + m[1, 1] - m[2, 2]
    k[3, 3] = -m[0, 0] - m[1, 1] + m[2, 2]
    k[0, 1] = k[1, 0] = m[2, 1] - m[1, 2]
    k[0, 2] = k[2, 0] = m[0, 2] - m[2, 0]
    k[0, 3] = k[3, 0] = m[1, 0] - m[0, 1]
    k[1, 2] = k[2, 1] = m[0, 1] + m[1, 0]
    k[1, 3] = k[3, 1] = m[0, 2] + m[2, 0]
    k[2, 3] = k[3, 2] = m[1, 2] + m[2, 1]
    v = np.eye(4)
    for _sweep in range(50):
        off = 0.0
        diag = 0.0
        for p in range(4):
            diag += k[p, p] * k[p, p]
            for q in range(p + 1, 4):
                off += k[p, q] * k[p, q]
        if off <= 1e-32 * diag or off == 0.0:
            break
        for p in range(3):
            for q in range(p + 1, 4):
                if k[p, q] == 0.0:
                    continue
                # Rotate rows/columns p, q so that k[p, q] becomes 0 (the classical symmetric Jacobi step).
                theta = (k[q, q] - k[p, p]) / (2.0 * k[p, q])
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for r in range(4):
                    krp, krq = k[r, p], k[r, q]
                    k[r, p] = c * krp - s * krq
                    k[r, q] = s * krp + c * krq
                for r in range(4):
                    kpr, kqr = k[p, r], k[q, r]
                    k[p, r] = c * kpr - s * kqr
                    k[q, r] = s * kpr + c * kqr
                for r in range(4):
                    vrp, vrq = v[r, p], v[r, q]
                    v[r, p] = c * vrp - s * vrq
                    v[r, q] = s * vrp + c * vrq
    best = 0
    for p in range(1, 4):
        if k[p, p] > k[best, best]:
            best = p
    w, x, y, z = v[0, best], v[1, best], v[2, best], v[3, best]
    n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * n, x * n, y * n, z * n
    m[0, 0] = w * w + x * x - y * y - z * z
    m[0, 1] = 2.0 * (x * y - w * z)
    m[0, 2] = 2.0 * (x * z + w * y)
    m[1, 0] = 2.0 * (x * y + w * z)
    m[1, 1] = w * w - x * x + y * y - z * z
    m[1, 2] = 2.0 * (y * z - w * x)
    m[2, 0] = 2.0 * (x * z - w * y)
    m[2, 1] = 2.0 * (y * z + w * x)
    m[2, 2] = w * w - x * x - y * y + z * z


@_jit
def _polar_into(m: Floats) -> None:
    """Nearest rotation to the 3×3 ``m`` in place.

    Scaled Newton iteration X ← (γX + X⁻ᵀ/γ)/2 converges quadratically to the
    orthogonal polar factor, far faster than a LAPACK SVD per joint; matrices it
    cannot serve (det ≤ 0, whose nearest rotation needs the SVD's sign fix) go to
    :func:`_polar_general_into`. Non-finite input becomes the identity.
    """
    for a in range(3):
        for b in range(3):
            if not math.isfinite(m[a, b]):
                for c in range(3):
                    for d in range(3):
                        m[c, d] = 1.0 if c == d else 0.0
                return
    x00, x01, x02 = m[0, 0], m[0, 1], m[0, 2]
    x10, x11, x12 = m[1, 0], m[1, 1], m[1, 2]
    x20, x21, x22 = m[2, 0], m[2, 1], m[2, 2]
    for it in range(40):
        # cofactors: X⁻ᵀ = cof(X) / det(X)
        c00 = x11 * x22 - x12 * x21
        c01 = x12 * x20 - x10 * x22
        c02 = x10 * x21 - x11 * x20
        c10 = x02 * x21 - x01 * x22
        c11 = x00 * x22 - x02 * x20
        c12 = x01 * x20 - x00 * x21
        c20 = x01 * x12 - x02 * x11
        c21 = x02 * x10 - x00 * x12
        c22 = x00 * x11 - x01 * x10
        det = x00 * c00 + x01 * c01 + x02 * c02
        nx = x00 * x00 + x01 * x01 + x02 * x02 + x10 * x10 + x11 * x11 + x12 * x12 + x20 * x20 + x21 * x21 + x22 * x22
        # Powers as square roots: libm's pow costs several times a square root, and
        # this loop runs for every joint of every frame a display or export shows.
        if not (det > 1e-12 * nx * math.sqrt(nx)):
            _polar_general_into(m)
            return
        ni = (c00 * c00 + c01 * c01 + c02 * c02 + c10 * c10 + c11 * c11 + c12 * c12 + c20 * c20 + c21 * c21
              + c22 * c22) / (det * det)
        g = math.sqrt(math.sqrt(ni / nx)) if it < 6 else 1.0
        h = 0.5 * g
        k = 0.5 / (g * det)
        n00, n01, n02 = h * x00 + k * c00, h * x01 + k * c01, h * x02 + k * c02
        n10, n11, n12 = h * x10 + k * c10, h * x11 + k * c11, h * x12 + k * c12
        n20, n21, n22 = h * x20 + k * c20, h * x21 + k * c21, h * x22 + k * c22
        step = (abs(n00 - x00) + abs(n01 - x01) + abs(n02 - x02) + abs(n10 - x10) + abs(n11 - x11)
                + abs(n12 - x12) + abs(n20 - x20) + abs(n21 - x21) + abs(n22 - x22))
        x00, x01, x02, x10, x11, x12, x20, x21, x22 = n00, n01, n02, n10, n11, n12, n20, n21, n22
        if step < 1e-14:
            break
    m[0, 0], m[0, 1], m[0, 2] = x00, x01, x02
    m[1, 0], m[1, 1], m[1, 2] = x10, x11, x12
    m[2, 0], m[2, 1], m[2, 2] = x20, x21, x22


# -- the paper's orthonormalization in SIMD lanes ------------------------------------------
# One 3×3 matrix per lane, LANES lanes side by side (structure of arrays), the iteration
# written as explicit LLVM vector code (:func:`_paper_lanes_intrinsic`). A batch puts the
# same joint of LANES consecutive poses in the lanes, a single query LANES joints of its
# one pose. Each lane is frozen (masked update) when it converges, so every matrix gets
# exactly the iterations, and the very roundings, of the one-matrix-at-a-time iteration:
# results are identical whatever the neighbouring lanes hold.
#
# Lane scratch ``w`` is one flat float64 array of LANE_ROWS rows of LANES values:
#   rows 0..8    the input matrices, entries row-major (row 3a + b holds entry (a, b)) —
#                or the same rows anywhere in another array (:func:`orthonormalize_rows`)
#   rows 9..17   the result, same layout
#   row 18       status: 1 converged, 0 ran out of iterations, −1 fell back to polar
#   row 19       1.0 where the lane was still iterating when the steps ran out
#   row 20       steps the lane took (for puppet bench's count of wasted lane-steps)

LANES = 8
LANE_ROWS = 21
_OUT = 9 * LANES
_STATUS = 18 * LANES
_ACTIVE = 19 * LANES
_STEPS = 20 * LANES
#: What idle lanes hold (a finite matrix that converges at once).
_IDENTITY = np.eye(3).ravel()


@_jit
def _dot3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> float:
    """a·b with fused multiply-adds: a₂b₂ + (a₁b₁ + a₀b₀), two roundings fewer than plain
    (the scalar form of the lanes' dot product below)."""
    return _fma(a2, b2, _fma(a1, b1, a0 * b0))


@_jit
def _cross3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """a × b, each component one product rounded and one fused multiply-add (a₁b₂ − a₂b₁, ...)."""
    return _fma(a1, b2, -(a2 * b1)), _fma(a2, b0, -(a0 * b2)), _fma(a0, b1, -(a1 * b0))


#: Lanes per vector of the iteration: the LANES lanes are LANES // SUB groups of SUB that
#: step side by side in one loop (independent chains that overlap each other's square
#: roots and divisions), a group skipped once all its lanes are frozen. SUB doubles are
#: one ymm register of AVX2 / AVX-512VL, two xmm of SSE2; a group's state is then 9
#: registers (8 lanes in one vector would need 18 of AVX2's 16 for the state alone).
SUB = 4


def _paper_lanes_intrinsic(typingctx: Any, src: Any, at: Any, w: Any) -> Any:
    """The paper's iteration on LANES matrices, as LLVM vector IR: ``(steps, fallback)``.

    The input matrices are the 9 rows of LANES floats at ``src[at:at + 9 * LANES]`` (row
    3a + b holds entry (a, b) of every lane; ``src`` may be ``w`` itself with ``at`` 0);
    the results, statuses, still-iterating flags and steps go to ``w``'s rows 9..20 (the
    layout above). Each lane does, operation for operation, the one-matrix-at-a-time
    iteration (tests/core/serial_paper.py): scale by the largest entry, normalize the
    columns, then up to PAPER_MAX_ITERATIONS steps x ← (x + u/‖u‖)/‖x + u/‖u‖‖ with
    u = y × z (likewise y, z) while x·y, y·z, z·x are not yet small; a lane is frozen
    once it converged or a norm collapsed (its state kept by a select). Dot products,
    cross products and the updates are ``llvm.fma`` (a₂b₂ + (a₁b₁ + a₀b₀); a₁b₂ − a₂b₁
    as one product and one fused multiply-add; x + u·(1/‖u‖)), square roots
    ``llvm.sqrt``, reciprocals a division: each rounded once, on every target alike.

    The state, masks and counts stay in registers (or the stack) for the whole
    iteration and ``w`` is written once at the end. ``steps`` is the number of steps the
    loop ran (the most any lane took); ``fallback`` has bit l set where lane l's status
    is −1 (a zero or non-finite matrix, a collapsed column, a reflection: it needs the
    polar fallback). ``src`` and ``w`` must be C-contiguous float64 (``w`` LANE_ROWS ×
    LANES floats); reading the rows straight from the interpolated values spares the
    caller a copy (numba's slice copy cost about as much as the iteration's first step).
    """
    for a in (src, w):
        if not (isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C" and a.dtype == types.float64):
            return None
    sig = cast(Any, types).UniTuple(types.intp, 2)(src, types.intp, w)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        cg = cast(Any, cgutils)  # numba's code-generation helpers are untyped
        double = llvmir.DoubleType()
        vec = llvmir.VectorType(double, SUB)
        i64 = llvmir.IntType(64)
        mask = llvmir.VectorType(i64, SUB)  # all ones where true (booleans <SUB x i1> cost conversions)

        def function(name: str, n: int) -> Any:
            return cg.get_or_insert_function(builder.module, llvmir.FunctionType(vec, [vec] * n),
                                             f"llvm.{name}.v{SUB}f64")

        fma_fn, sqrt_fn, fabs_fn = function("fma", 3), function("sqrt", 1), function("fabs", 1)
        source = context.make_array(signature.args[0])(context, builder, args[0]).data
        data = context.make_array(signature.args[2])(context, builder, args[2]).data
        first = args[1]

        def splat(x: float) -> Any:
            return llvmir.Constant(vec, [double(x)] * SUB)

        def ptr(base: Any, offset: Any) -> Any:
            return builder.bitcast(builder.gep(base, [offset]), vec.as_pointer())

        def fma(a: Any, b: Any, c: Any) -> Any:
            return builder.call(fma_fn, [a, b, c])

        def sqrt(a: Any) -> Any:
            return builder.call(sqrt_fn, [a])

        def dot(a: list[Any], b: list[Any]) -> Any:
            return fma(a[2], b[2], fma(a[1], b[1], builder.fmul(a[0], b[0])))

        def cross(a: list[Any], b: list[Any]) -> list[Any]:
            def term(i: int, j: int) -> Any:  # a_i b_j − a_j b_i
                return fma(a[i], b[j], builder.fsub(splat(-0.0), builder.fmul(a[j], b[i])))
            return [term(1, 2), term(2, 0), term(0, 1)]

        def compare(op: str, a: Any, b: Any) -> Any:
            return builder.sext(builder.fcmp_ordered(op, a, b), mask)  # NaN compares false

        def all_of(*ms: Any) -> Any:
            out = ms[0]
            for m in ms[1:]:
                out = builder.and_(out, m)
            return out

        def not_(m: Any) -> Any:
            return builder.not_(m)

        def pick(m: Any, a: Any, b: Any) -> Any:
            return builder.select(builder.trunc(m, llvmir.VectorType(llvmir.IntType(1), SUB)), a, b)

        def bits(m: Any) -> Any:
            """Bit l of the result set where lane l of ``m`` is set."""
            narrow = builder.trunc(m, llvmir.VectorType(llvmir.IntType(1), SUB))
            return builder.zext(builder.bitcast(narrow, llvmir.IntType(SUB)), i64)

        def inverse_norms(vs: list[list[Any]]) -> tuple[list[Any], Any]:
            """1/‖v‖ of each vector (a square root, then a division), and 'no norm collapsed'."""
            inv, fine = [], []
            for v in vs:
                n = sqrt(dot(v, v))
                fine.append(compare(">", n, splat(DEGENERATE)))
                inv.append(builder.fdiv(splat(1.0), n))
            return inv, all_of(*fine)

        def scaled(vs: list[list[Any]], by: list[Any]) -> list[list[Any]]:
            return [[builder.fmul(e, r) for e in v] for v, r in zip(vs, by)]

        def converged(x: list[Any], y: list[Any], z: list[Any]) -> Any:
            xy, yz, zx = dot(x, y), dot(y, z), dot(z, x)
            return compare("<", fma(zx, zx, fma(yz, yz, builder.fmul(xy, xy))), splat(PAPER_TOLERANCE))

        groups = range(LANES // SUB)
        # Per group: the columns x, y, z (entries 0..2 each); lanes still iterating, that
        # fell back (a collapsed norm), that converged; steps taken.
        cols = [[[cg.alloca_once(builder, vec) for _ in range(3)] for _ in range(3)] for _ in groups]
        active, failed, done = ([cg.alloca_once(builder, mask) for _ in groups] for _ in range(3))
        steps = [cg.alloca_once(builder, vec) for _ in groups]
        for g in groups:
            # Scale first so huge (but finite) entries cannot overflow in the squares;
            # "v > big" skips NaN entries, as the serial kernel's comparison does.
            m = [builder.load(ptr(source, builder.add(first, i64(e * LANES + g * SUB))), align=8) for e in range(9)]
            big = splat(0.0)
            for e in range(9):
                v = builder.call(fabs_fn, [m[e]])
                big = builder.select(builder.fcmp_ordered(">", v, big), v, big)
            fine = all_of(compare(">", big, splat(0.0)), compare("<", big, splat(math.inf)))
            s = builder.fdiv(splat(1.0), big)
            start = [[builder.fmul(m[3 * i + c], s) for i in range(3)] for c in range(3)]
            inv, good = inverse_norms(start)
            good = all_of(fine, good)
            x, y, z = scaled(start, inv)
            conv = converged(x, y, z)
            for c, col in enumerate((x, y, z)):
                for i in range(3):
                    builder.store(col[i], cols[g][c][i])
            builder.store(all_of(good, not_(conv)), active[g])
            builder.store(not_(good), failed[g])
            builder.store(all_of(good, conv), done[g])
            builder.store(splat(0.0), steps[g])

        count = cg.alloca_once_value(builder, i64(0))
        head = builder.append_basic_block("paper.head")
        body = builder.append_basic_block("paper.body")
        end = builder.append_basic_block("paper.end")
        builder.branch(head)
        builder.position_at_end(head)
        more = builder.load(active[0])
        for g in groups[1:]:
            more = builder.or_(more, builder.load(active[g]))
        below = builder.icmp_signed("<", builder.load(count), i64(PAPER_MAX_ITERATIONS))
        builder.cbranch(builder.and_(builder.icmp_unsigned("!=", bits(more), i64(0)), below), body, end)
        builder.position_at_end(body)
        for g in groups:
            act = builder.load(active[g])
            # A group whose lanes are all frozen has nothing to do (its selects would keep it).
            with builder.if_then(builder.icmp_unsigned("!=", bits(act), i64(0))):
                x, y, z = ([builder.load(p) for p in col] for col in cols[g])
                # u = y × z, v = z × x, w = x × y; x ← (x + u/‖u‖)/‖…‖, ... (the paper's
                # x = (x + u)/2 with u of unit length: the halving cancels in the normalization).
                raw = [cross(y, z), cross(z, x), cross(x, y)]
                inv, fine = inverse_norms(raw)
                summed = [[fma(raw[k][i], inv[k], col[i]) for i in range(3)] for k, col in enumerate((x, y, z))]
                inv, fine_summed = inverse_norms(summed)
                new = scaled(summed, inv)
                fine = all_of(fine, fine_summed)
                conv = converged(*new)
                step = all_of(act, fine)
                builder.store(builder.or_(builder.load(failed[g]), all_of(act, not_(fine))), failed[g])
                builder.store(builder.or_(builder.load(done[g]), all_of(step, conv)), done[g])
                builder.store(all_of(step, not_(conv)), active[g])
                builder.store(builder.fadd(builder.load(steps[g]), pick(step, splat(1.0), splat(0.0))), steps[g])
                for c, (now, nxt) in enumerate(zip((x, y, z), new)):
                    for i in range(3):
                        builder.store(pick(step, nxt[i], now[i]), cols[g][c][i])
        builder.store(builder.add(builder.load(count), i64(1)), count)
        builder.branch(head)

        builder.position_at_end(end)
        fallback = i64(0)
        for g in groups:
            x, y, z = ([builder.load(p) for p in col] for col in cols[g])
            # A reflection "converges" to an orthonormal left-handed basis: not a rotation.
            bad = builder.or_(builder.load(failed[g]), compare("<=", dot(cross(x, y), z), splat(0.0)))
            for c, col in enumerate((x, y, z)):
                for i in range(3):
                    builder.store(col[i], ptr(data, i64(_OUT + (3 * i + c) * LANES + g * SUB)), align=8)
            status = pick(bad, splat(-1.0), pick(builder.load(done[g]), splat(1.0), splat(0.0)))
            builder.store(status, ptr(data, i64(_STATUS + g * SUB)), align=8)
            builder.store(pick(builder.load(active[g]), splat(1.0), splat(0.0)), ptr(data, i64(_ACTIVE + g * SUB)),
                          align=8)
            builder.store(builder.load(steps[g]), ptr(data, i64(_STEPS + g * SUB)), align=8)
            fallback = builder.or_(fallback, builder.shl(bits(bad), i64(g * SUB)))
        return context.make_tuple(builder, signature.return_type, [builder.load(count), fallback])

    return sig, codegen


#: :func:`_paper_lanes_intrinsic` as kernels call it: ``steps, fallback = _paper_lanes(src, at, w)``.
_paper_lanes = cast("Callable[[Floats, int, Floats], tuple[int, int]]", intrinsic(_paper_lanes_intrinsic))


@_jit
def orthonormalize_rows(src: Floats, at: int, w: Floats, nl: int, method: int, m: Floats) -> int:
    """Orthonormalize the LANES matrices whose rows are ``src[at:at + 9 * LANES]`` into ``w``.

    The input layout is that of ``w``'s rows 0..8 (row 3a + b holds entry (a, b) of every
    lane); afterwards ``w``'s result rows hold the matrices and its status row 1 where a
    matrix converged and 0 or −1 where it did not (−1: it fell back to polar). Lanes 0..nl
    are the ones asked for; lanes from nl on must hold finite values (they are computed
    and ignored). ``m`` (3, 3) is scratch for the fallback. Returns the steps the lanes
    took together (0 for "polar" and "none").
    """
    steps = 0
    fallback = (1 << nl) - 1
    if method == METHOD_PAPER:
        steps, fallback = _paper_lanes(src, at, w)
        fallback &= (1 << nl) - 1
    else:
        for ln in range(LANES):
            w[_STATUS + ln] = -1.0  # every lane takes the per-matrix path below
            w[_STEPS + ln] = 0.0
    while fallback:
        # Each lane whose status is −1 (every lane for "polar" and "none"), lowest first.
        ln = 0
        while not (fallback >> ln) & 1:
            ln += 1
        fallback &= fallback - 1
        for e in range(9):
            m[e // 3, e % 3] = src[at + e * LANES + ln]
        if method != METHOD_NONE:
            _polar_into(m)
        for e in range(9):
            w[_OUT + e * LANES + ln] = m[e // 3, e % 3]
        w[_STATUS + ln] = 1.0 if method != METHOD_PAPER else -1.0
    return steps


@_jit
def orthonormalize_lanes(w: Floats, nl: int, method: int, m: Floats) -> int:
    """:func:`orthonormalize_rows` on ``w``'s own input rows (0..8)."""
    return orthonormalize_rows(w, 0, w, nl, method, m)


# -- the polar polish in SIMD lanes --------------------------------------------------------
# Every display and export shows true rotations (Pose.exact_rotations): the polar factor of
# every joint of every frame, a million matrices for a long take. The matrices come from the
# paper's iteration, orthogonal to about 1e-3, where a Newton–Schulz step
# X ← X − X(XᵀX − I)/2 squares the distance from orthogonality (σ² − 1 = ε becomes
# −3ε²/4 + ε³/4) with multiplies and adds only: 3 steps from 1e-3. It runs LANES matrices
# side by side in the lane scratch (layout above) and freezes each lane after its own last
# step, so a matrix's result does not depend on its neighbours. Matrices it cannot serve
# (far from orthogonal, a reflection, degenerate or non-finite) take the scaled Newton
# iteration of _polar_into, as every matrix did before; both give the polar factor to
# rounding (tests/core/test_polish.py: within 1e-12 of _polar_into on every matrix).

#: The lanes serve a matrix X with ‖XᵀX − I‖²_F at most this (every σ² within 0.25 of 1:
#: at most 5 steps); the rest go to :func:`_polar_into`.
POLISH_NEAR = 0.0625
#: A lane stops after the step taken at ‖XᵀX − I‖²_F below this (ε < 1e-10, so that last
#: step leaves ε ≈ 1e-20: below rounding).
POLISH_DONE = 1e-20
#: More steps than any served matrix needs; a lane still going then takes _polar_into.
POLISH_STEPS = 8


@_jit
def _polish_lanes(w: Floats) -> None:
    """The nearest rotation of ``w``'s LANES input matrices into its result rows (layout above).

    ``w`` is exactly LANE_ROWS × LANES floats. Afterwards the status row holds 1 where a
    lane's result is done and −1 where the matrix needs :func:`_polar_into` (its result
    rows then hold nothing of use).
    """
    more = False
    for ln in range(w.shape[0] // LANE_ROWS):
        x00, x01, x02 = w[ln], w[LANES + ln], w[2 * LANES + ln]
        x10, x11, x12 = w[3 * LANES + ln], w[4 * LANES + ln], w[5 * LANES + ln]
        x20, x21, x22 = w[6 * LANES + ln], w[7 * LANES + ln], w[8 * LANES + ln]
        w[_OUT + ln], w[_OUT + LANES + ln], w[_OUT + 2 * LANES + ln] = x00, x01, x02
        w[_OUT + 3 * LANES + ln], w[_OUT + 4 * LANES + ln], w[_OUT + 5 * LANES + ln] = x10, x11, x12
        w[_OUT + 6 * LANES + ln], w[_OUT + 7 * LANES + ln], w[_OUT + 8 * LANES + ln] = x20, x21, x22
        # XᵀX − I from the columns' dot products; NaN and inf fail the test below.
        e00 = _dot3(x00, x10, x20, x00, x10, x20) - 1.0
        e11 = _dot3(x01, x11, x21, x01, x11, x21) - 1.0
        e22 = _dot3(x02, x12, x22, x02, x12, x22) - 1.0
        e01 = _dot3(x00, x10, x20, x01, x11, x21)
        e02 = _dot3(x00, x10, x20, x02, x12, x22)
        e12 = _dot3(x01, x11, x21, x02, x12, x22)
        dist = _fma(e22, e22, _fma(e11, e11, e00 * e00)) + 2.0 * _fma(e12, e12, _fma(e02, e02, e01 * e01))
        c0, c1, c2 = _cross3(x01, x11, x21, x02, x12, x22)
        det = _dot3(x00, x10, x20, c0, c1, c2)
        near = (dist <= POLISH_NEAR) & (det > 0.0)
        w[_STATUS + ln] = 1.0 if near else -1.0
        w[_ACTIVE + ln] = 1.0 if near else 0.0
        more |= near
    for _it in range(POLISH_STEPS):
        if not more:
            break
        more = False
        for ln in range(w.shape[0] // LANE_ROWS):
            x00, x01, x02 = w[_OUT + ln], w[_OUT + LANES + ln], w[_OUT + 2 * LANES + ln]
            x10, x11, x12 = w[_OUT + 3 * LANES + ln], w[_OUT + 4 * LANES + ln], w[_OUT + 5 * LANES + ln]
            x20, x21, x22 = w[_OUT + 6 * LANES + ln], w[_OUT + 7 * LANES + ln], w[_OUT + 8 * LANES + ln]
            # H = (XᵀX − I)/2 (symmetric), then X ← X − X·H.
            h00 = 0.5 * (_dot3(x00, x10, x20, x00, x10, x20) - 1.0)
            h11 = 0.5 * (_dot3(x01, x11, x21, x01, x11, x21) - 1.0)
            h22 = 0.5 * (_dot3(x02, x12, x22, x02, x12, x22) - 1.0)
            h01 = 0.5 * _dot3(x00, x10, x20, x01, x11, x21)
            h02 = 0.5 * _dot3(x00, x10, x20, x02, x12, x22)
            h12 = 0.5 * _dot3(x01, x11, x21, x02, x12, x22)
            dist = 4.0 * (_fma(h22, h22, _fma(h11, h11, h00 * h00)) + 2.0 * _fma(h12, h12, _fma(h02, h02, h01 * h01)))
            # The active flag (1 or 0) scales the step: arithmetic, not a select per store
            # (LLVM makes those masked stores, slow on some machines). Idle lanes stay as they
            # are; lanes that take _polar_into may turn to NaN here, which nothing reads.
            act = w[_ACTIVE + ln]
            going = (act > 0.0) & (dist >= POLISH_DONE)
            w[_ACTIVE + ln] = 1.0 if going else 0.0
            more |= going
            h00, h01, h02, h11, h12, h22 = act * h00, act * h01, act * h02, act * h11, act * h12, act * h22
            w[_OUT + ln] = x00 - _dot3(x00, x01, x02, h00, h01, h02)
            w[_OUT + LANES + ln] = x01 - _dot3(x00, x01, x02, h01, h11, h12)
            w[_OUT + 2 * LANES + ln] = x02 - _dot3(x00, x01, x02, h02, h12, h22)
            w[_OUT + 3 * LANES + ln] = x10 - _dot3(x10, x11, x12, h00, h01, h02)
            w[_OUT + 4 * LANES + ln] = x11 - _dot3(x10, x11, x12, h01, h11, h12)
            w[_OUT + 5 * LANES + ln] = x12 - _dot3(x10, x11, x12, h02, h12, h22)
            w[_OUT + 6 * LANES + ln] = x20 - _dot3(x20, x21, x22, h00, h01, h02)
            w[_OUT + 7 * LANES + ln] = x21 - _dot3(x20, x21, x22, h01, h11, h12)
            w[_OUT + 8 * LANES + ln] = x22 - _dot3(x20, x21, x22, h02, h12, h22)
    for ln in range(w.shape[0] // LANE_ROWS):
        # A lane still going after POLISH_STEPS (none the test above admits) takes the exact path.
        w[_STATUS + ln] = min(w[_STATUS + ln], 1.0 - 2.0 * w[_ACTIVE + ln])


@_jit
def _polish_range(flat: Floats, m: int, start: int, stop: int, cosines: Floats, keep: bool) -> None:
    """True rotations of poses start..stop of ``flat`` (N·m·9: N poses of m joints' 3×3, row-major).

    The lanes hold the same joint of LANES consecutive poses: consecutive frames of a take
    are close, so the lanes need nearly the same number of steps. ``keep``: write the
    rotations over ``flat``; and/or the cosines of their angles into ``cosines`` (N·m,)
    when it has N·m entries (else it is ignored).
    """
    w = np.empty(LANE_ROWS * LANES)
    r = np.empty((3, 3))
    want_cosines = cosines.shape[0] * 9 == flat.shape[0]
    for p0 in range(start, stop, LANES):
        nl = min(LANES, stop - p0)
        for j in range(m):
            for ln in range(LANES):
                # Idle lanes repeat the last pose (computed, never written).
                # Unsigned: numba then skips its negative-index fix-up on every access.
                base = np.uint64(((p0 + min(ln, nl - 1)) * m + j) * 9)
                for e in range(9):
                    w[e * LANES + ln] = flat[base + np.uint64(e)]
            _polish_lanes(w)
            for ln in range(nl):
                i = np.uint64((p0 + ln) * m + j)
                if w[_STATUS + ln] < 0.0:
                    for e in range(9):
                        r[e // 3, e % 3] = w[e * LANES + ln]
                    _polar_into(r)
                    for e in range(9):
                        w[_OUT + e * LANES + ln] = r[e // 3, e % 3]
                if keep:
                    for e in range(9):
                        flat[i * np.uint64(9) + np.uint64(e)] = w[_OUT + e * LANES + ln]
                if want_cosines:
                    # angle_of's steps exactly: numpy's trace (summed in this order), −1, /2, clipped.
                    c = (w[_OUT + ln] + w[_OUT + 4 * LANES + ln] + w[_OUT + 8 * LANES + ln] - 1.0) / 2.0
                    cosines[i] = min(max(c, -1.0), 1.0)


@_jit
def _polish_serial(flat: Floats, m: int, cosines: Floats, keep: bool) -> None:
    _polish_range(flat, m, 0, flat.shape[0] // (9 * m), cosines, keep)


@_pjit
def _polish_parallel(flat: Floats, m: int, cosines: Floats, keep: bool) -> None:
    # Blocks of CHUNK poses on numba's threads: each matrix is done alone, so the result
    # is the serial one whatever the split.
    n = flat.shape[0] // (9 * m)
    for c in prange((n + CHUNK - 1) // CHUNK):
        _polish_range(flat, m, c * CHUNK, min(n, (c + 1) * CHUNK), cosines, keep)


def polish_many(mats: Floats, joints: int = 1, cosines: Floats | None = None, keep: bool = True) -> None:
    """The nearest rotation of every matrix of ``mats`` (K, 3, 3), in place when ``keep``.

    ``mats`` holds K / ``joints`` poses of ``joints`` matrices each (a batch of poses
    flattened; any K matrices with ``joints=1``): the same joint of consecutive poses
    shares lanes. ``cosines`` (K,), if given, receives the cosine of each rotation's angle
    as :func:`puppet.engine.rotation.angle_of` computes it (``(trace − 1)/2`` clipped to
    [−1, 1], in its order of operations), whose arccos is that angle.
    In parallel from ``PARALLEL_FROM`` × ``CHUNK`` matrices, as :func:`orthonormalize_many`.
    """
    out = np.empty(0) if cosines is None else cosines
    flat = mats.reshape(-1)  # C-contiguous (K, 3, 3): a view
    if mats.shape[0] < PARALLEL_FROM * CHUNK:
        _polish_serial(flat, joints, out, keep)
    else:
        _polish_parallel(flat, joints, out, keep)

@_jit
def _orthonormalize_range(mats: Floats, start: int, stop: int, method: int, ok: Flags) -> None:
    """Matrices start..stop of ``mats`` in place, LANES at a time (see :func:`orthonormalize_many`)."""
    w = np.empty(LANE_ROWS * LANES)
    m = np.empty((3, 3))
    for i0 in range(start, stop, LANES):
        nl = min(LANES, stop - i0)
        for ln in range(LANES):
            for e in range(9):
                w[e * LANES + ln] = mats[i0 + ln, e // 3, e % 3] if ln < nl else _IDENTITY[e]
        orthonormalize_lanes(w, nl, method, m)
        for ln in range(nl):
            for e in range(9):
                mats[i0 + ln, e // 3, e % 3] = w[_OUT + e * LANES + ln]
            ok[i0 + ln] = w[_STATUS + ln] > 0.0


@_jit
def _orthonormalize_serial(mats: Floats, method: int, ok: Flags) -> None:
    _orthonormalize_range(mats, 0, mats.shape[0], method, ok)


@_pjit
def _orthonormalize_parallel(mats: Floats, method: int, ok: Flags) -> None:
    # Blocks of CHUNK matrices (a multiple of LANES) on numba's threads: each matrix is
    # done alone, so the result is the serial one whatever the split.
    n = mats.shape[0]
    for c in prange((n + CHUNK - 1) // CHUNK):
        _orthonormalize_range(mats, c * CHUNK, min(n, (c + 1) * CHUNK), method, ok)


def orthonormalize_many(mats: Floats, method: int, ok: Flags) -> None:
    """In place over (K, 3, 3); ``ok[i]`` False where the paper's iteration did not converge.

    In parallel from ``PARALLEL_FROM`` × ``CHUNK`` matrices (a take's worth, e.g. every
    frame of a take made exact for display or export); a single pose's joints stay on
    the calling thread. "polar" is :func:`polish_many` (``ok`` all True).
    """
    if method == METHOD_POLAR:
        polish_many(mats)
        ok[:] = True
        return
    if mats.shape[0] < PARALLEL_FROM * CHUNK:
        _orthonormalize_serial(mats, method, ok)
    else:
        _orthonormalize_parallel(mats, method, ok)


@_jit
def _fk_into(root: Floats, rot: Floats, parents: Ints, offsets: Floats, world: Floats) -> None:
    """World transforms (m, 4, 4) of one pose: W_j = W_parent · [R_j | t_j]."""
    m = rot.shape[0]
    for j in range(m):
        p = parents[j]
        if p < 0:
            for a in range(3):
                for b in range(3):
                    world[j, a, b] = rot[j, a, b]
                world[j, a, 3] = root[a]
        else:
            for a in range(3):
                for b in range(3):
                    world[j, a, b] = (
                        world[p, a, 0] * rot[j, 0, b]
                        + world[p, a, 1] * rot[j, 1, b]
                        + world[p, a, 2] * rot[j, 2, b]
                    )
                world[j, a, 3] = (
                    world[p, a, 0] * offsets[j, 0]
                    + world[p, a, 1] * offsets[j, 1]
                    + world[p, a, 2] * offsets[j, 2]
                    + world[p, a, 3]
                )
        world[j, 3, 0] = 0.0
        world[j, 3, 1] = 0.0
        world[j, 3, 2] = 0.0
        world[j, 3, 3] = 1.0


@_pjit
def _forward_kinematics_parallel(root: Floats, rot: Floats, parents: Ints, offsets: Floats) -> Floats:
    n = rot.shape[0]
    world = np.empty((n, rot.shape[1], 4, 4))
    for i in prange(n):
        _fk_into(root[i], rot[i], parents, offsets, world[i])
    return world


@_jit
def _forward_kinematics_serial(root: Floats, rot: Floats, parents: Ints, offsets: Floats) -> Floats:
    n = rot.shape[0]
    world = np.empty((n, rot.shape[1], 4, 4))
    for i in range(n):
        _fk_into(root[i], rot[i], parents, offsets, world[i])
    return world


def forward_kinematics(root: Floats, rot: Floats, parents: Ints, offsets: Floats) -> Floats:
    """World transforms (N, m, 4, 4) of N poses (root (N, 3), rot (N, m, 3, 3))."""
    if rot.shape[0] < PARALLEL_FROM:
        return _forward_kinematics_serial(root, rot, parents, offsets)
    return _forward_kinematics_parallel(root, rot, parents, offsets)


def _fma_intrinsic(typingctx: Any, a: Any, b: Any, c: Any) -> tuple[Any, Callable[..., Any]]:
    """a·b + c rounded once (LLVM's fma, a vector FMA where the loop vectorizes).

    Written out instead of letting LLVM contract a·b + c where it likes: the single
    and the batch product must round alike, and contraction choices differ between
    the two loop shapes (checked: 1e-15 apart).
    """
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        double = llvmir.DoubleType()
        fn = cgutils.get_or_insert_function(  # type: ignore[no-untyped-call]
            builder.module, llvmir.FunctionType(double, [double] * 3), "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


#: :func:`_fma_intrinsic` as kernels call it: ``_fma(a, b, c)`` = a·b + c rounded once.
_fma = cast("Callable[[float, float, float], float]", intrinsic(_fma_intrinsic))


#: Channels per register block of the lanes' product: BLOCK sums of LANES poses stay in
#: vector registers while the coefficient rows stream past (6 × 8 doubles = 12 ymm of
#: AVX2's 16, 6 zmm of AVX-512's 32; SSE2 spills some, and still gives the same results).
BLOCK = 6


def _lanes_product_intrinsic(typingctx: Any, vals: Any, basis: Any, coef: Any) -> Any:
    """vals (k, LANES) = coefᵀ · basis (q, LANES), lanes as the vector dimension.

    ``vals[c, l] = Σ_j basis[j, l] · coef[j, c]`` as one fused multiply-add per term in
    row order from 0, the very chain of roundings :func:`_add_rows` gives a single query
    (so a batch and single queries agree bit for bit). Emitted as LLVM vector IR
    (``<LANES x double>``, ``llvm.fma``), which LLVM lowers to whatever the target has
    (AVX2 ymm, AVX-512 zmm, SSE2 xmm pairs): the BLOCK running sums of a block of
    channels live in registers (allocas promoted by LLVM), which loops over arrays could
    not get (LLVM cannot prove the sums do not alias the coefficients). All three
    arrays must be C-contiguous float64.
    """
    for a in (vals, basis, coef):
        if not (isinstance(a, types.Array) and a.ndim == 2 and a.layout == "C" and a.dtype == types.float64):
            return None
    sig = types.void(vals, basis, coef)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        cg = cast(Any, cgutils)  # numba's code-generation helpers are untyped
        double = llvmir.DoubleType()
        vec = llvmir.VectorType(double, LANES)
        i64 = llvmir.IntType(64)
        fma = cg.get_or_insert_function(
            builder.module, llvmir.FunctionType(vec, [vec] * 3), f"llvm.fma.v{LANES}f64")
        out_a, basis_a, coef_a = (context.make_array(t)(context, builder, v) for t, v in zip(signature.args, args))
        q, k = cg.unpack_tuple(builder, coef_a.shape, 2)
        zero = llvmir.Constant(vec, None)
        splat_mask = llvmir.Constant(llvmir.VectorType(llvmir.IntType(32), LANES), None)
        undef = llvmir.Constant(vec, llvmir.Undefined)

        def lanes_ptr(data: Any, row: Any) -> Any:
            return builder.bitcast(builder.gep(data, [builder.mul(row, i64(LANES))]), vec.as_pointer())

        def block(c0: Any, width: int) -> None:
            accs = [cg.alloca_once(builder, vec) for _ in range(width)]
            for acc in accs:
                builder.store(zero, acc)
            with cg.for_range(builder, q) as loop:
                j = loop.index
                b = builder.load(lanes_ptr(basis_a.data, j), align=8)
                row = builder.gep(coef_a.data, [builder.add(builder.mul(j, k), c0)])
                for i, acc in enumerate(accs):
                    s = builder.load(builder.gep(row, [i64(i)]), align=8)
                    splat = builder.shuffle_vector(builder.insert_element(undef, s, i64(0)), undef, splat_mask)
                    builder.store(builder.call(fma, [b, splat, builder.load(acc)]), acc)
            for i, acc in enumerate(accs):
                builder.store(builder.load(acc), lanes_ptr(out_a.data, builder.add(c0, i64(i))), align=8)

        full = builder.udiv(k, i64(BLOCK))
        with cg.for_range(builder, full) as loop:
            block(builder.mul(loop.index, i64(BLOCK)), BLOCK)
        done = builder.mul(full, i64(BLOCK))
        rest = builder.sub(k, done)
        # The last k mod BLOCK channels as one narrower block (one pass over the rows).
        for width in range(1, BLOCK):
            with builder.if_then(builder.icmp_signed("==", rest, i64(width))):
                block(done, width)
        return context.get_dummy_value()

    return sig, codegen


#: :func:`_lanes_product_intrinsic` as kernels call it: ``_lanes_product(vals, basis, coef)``.
_lanes_product = cast("Callable[[Floats, Floats, Floats], None]", intrinsic(_lanes_product_intrinsic))


#: How many joints ahead forward kinematics prefetches the lines it will write.
AHEAD = 1
#: Bytes of a cache line.
LINE = 64


def _fk_lanes_intrinsic(typingctx: Any, chain: Any, w: Any, vals: Any, offsets: Any, j: Any, p: Any, world: Any,
                        at: Any, nl: Any) -> Any:
    """Joint j's world transform for the LANES poses of a block, across the lanes.

    W_j = W_p · [R_j | t_j] (:func:`_fk_into`'s products and sums, in its order, so the
    results are the same to the bit), with R_j the result rows of the lane scratch
    ``w``, t_j = ``offsets[j]`` and W_p (parent ``p``; the root's translation is rows
    0..2 of ``vals`` (k, LANES) when p < 0) the parent's rows in ``chain``
    (m·12·LANES,: joint i's entry (a, b) of lane l at (12i + 4a + b)·LANES + l). Writes
    joint j's rows there, and to ``world[at + l, j]`` (4×4) for lanes l < nl: each row
    of four is transposed out of the lanes by shuffles and written as one vector.
    All arrays C-contiguous float64; parents must come before their children.
    """
    arrays = ((chain, 1), (w, 1), (vals, 2), (offsets, 2), (world, 4))
    for a, ndim in arrays:
        if not (isinstance(a, types.Array) and a.ndim == ndim and a.layout == "C" and a.dtype == types.float64):
            return None
    sig = types.void(chain, w, vals, offsets, types.intp, types.intp, world, types.intp, types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        cg = cast(Any, cgutils)  # numba's code-generation helpers are untyped
        double = llvmir.DoubleType()
        vec = llvmir.VectorType(double, LANES)
        row4 = llvmir.VectorType(double, 4)
        i32 = llvmir.IntType(32)
        i64 = llvmir.IntType(64)
        chain_a, w_a, vals_a, off_a = (context.make_array(t)(context, builder, v)
                                       for t, v in zip(signature.args[:4], args[:4]))
        world_a = context.make_array(signature.args[6])(context, builder, args[6])
        j_, p_, at_, nl_ = args[4], args[5], args[7], args[8]
        m = cg.unpack_tuple(builder, world_a.shape, 4)[1]

        def vptr(data: Any, index: Any) -> Any:
            return builder.bitcast(builder.gep(data, [index]), vec.as_pointer())

        def vload(data: Any, index: Any) -> Any:
            return builder.load(vptr(data, index), align=8)

        def chain_index(joint: Any, e: int) -> Any:
            return builder.mul(builder.add(builder.mul(joint, i64(12)), i64(e)), i64(LANES))

        def splat(x: Any) -> Any:
            undef = llvmir.Constant(vec, llvmir.Undefined)
            zeros = llvmir.Constant(llvmir.VectorType(i32, LANES), None)
            return builder.shuffle_vector(builder.insert_element(undef, x, i32(0)), undef, zeros)

        rot = [vload(w_a.data, i64(_OUT + e * LANES)) for e in range(9)]
        rows = [cg.alloca_once(builder, vec) for _ in range(12)]  # W_j's entries (a, b), 4a + b
        with builder.if_else(builder.icmp_signed("<", p_, i64(0))) as (root, child):
            with root:
                for a in range(3):
                    for b in range(3):
                        builder.store(rot[3 * a + b], rows[4 * a + b])
                    builder.store(vload(vals_a.data, i64(a * LANES)), rows[4 * a + 3])
            with child:
                par = [vload(chain_a.data, chain_index(p_, e)) for e in range(12)]
                t = [splat(builder.load(builder.gep(off_a.data, [builder.add(builder.mul(j_, i64(3)), i64(c))])))
                     for c in range(3)]
                for a in range(3):
                    p0, p1, p2, p3 = par[4 * a:4 * a + 4]
                    for b in range(3):
                        v = builder.fadd(builder.fadd(builder.fmul(p0, rot[b]), builder.fmul(p1, rot[3 + b])),
                                         builder.fmul(p2, rot[6 + b]))
                        builder.store(v, rows[4 * a + b])
                    v = builder.fadd(builder.fadd(builder.fadd(builder.fmul(p0, t[0]), builder.fmul(p1, t[1])),
                                                  builder.fmul(p2, t[2])), p3)
                    builder.store(v, rows[4 * a + 3])
        entries = [builder.load(r) for r in rows]
        for e in range(12):
            builder.store(entries[e], vptr(chain_a.data, chain_index(j_, e)), align=8)
        # Lanes → poses: interleave pairs of columns, then pick each lane's 128-bit halves.
        lo = [i for pair in zip(range(0, LANES, 2), range(LANES, 2 * LANES, 2)) for i in pair]
        hi = [i + 1 for i in lo]
        picks = []
        for a in range(3):
            c0, c1, c2, c3 = entries[4 * a:4 * a + 4]
            mixed = {}
            for name, mask in (("lo", lo), ("hi", hi)):
                order = llvmir.Constant(llvmir.VectorType(i32, LANES), [i32(i) for i in mask])
                mixed[name] = (builder.shuffle_vector(c0, c1, order), builder.shuffle_vector(c2, c3, order))
            picks.append(mixed)
        last = llvmir.Constant(row4, [double(0.0), double(0.0), double(0.0), double(1.0)])
        i8 = llvmir.IntType(8)
        prefetch = cg.get_or_insert_function(
            builder.module, llvmir.FunctionType(llvmir.VoidType(), [i8.as_pointer(), i32, i32, i32]), "llvm.prefetch")
        for ln in range(LANES):
            with builder.if_then(builder.icmp_signed("<", i64(ln), nl_)):
                pose = builder.add(builder.mul(builder.add(at_, i64(ln)), m), j_)
                base = builder.gep(world_a.data, [builder.mul(pose, i64(16))])
                g = ln // 2
                half = llvmir.Constant(llvmir.VectorType(i32, 4), [i32(i) for i in (2 * g, 2 * g + 1,
                                                                                      LANES + 2 * g,
                                                                                      LANES + 2 * g + 1)])
                for a in range(4):
                    if a < 3:
                        first, second = picks[a]["lo" if ln % 2 == 0 else "hi"]
                        out = builder.shuffle_vector(first, second, half)
                    else:
                        out = last
                    builder.store(out, builder.bitcast(builder.gep(base, [i64(4 * a)]), row4.as_pointer()),
                                  align=8)
                # Ask for the lines of this pose's joint AHEAD joints on now, to be written
                # (a write prefetch): a large batch's output is not in any cache, and its
                # stores would otherwise each wait for their line to be read in, stalling the
                # orthonormalization behind them. Its 128 bytes touch at most 3 lines; past
                # the end of the output a prefetch is only a hint, never a fault.
                ahead = builder.bitcast(builder.gep(base, [i64(16 * AHEAD)]), i8.as_pointer())
                for byte in (0, LINE, 127):
                    builder.call(prefetch, [builder.gep(ahead, [i64(byte)]), i32(1), i32(3), i32(1)])
        return context.get_dummy_value()

    return sig, codegen


#: :func:`_fk_lanes_intrinsic` as kernels call it:
#: ``_fk_lanes(chain, w, vals, offsets, j, parent, world, at, nl)``.
_fk_lanes = cast("Callable[..., None]", intrinsic(_fk_lanes_intrinsic))


def _basis_lanes_intrinsic(typingctx: Any, lanes: Any, xs: Any, lo: Any, nl: Any, centers: Any, mu: Any,
                           dirs: Any, kernel: Any) -> Any:
    """The basis at the handles of a block of poses into ``lanes`` (q, LANES), lanes as the vector dimension.

    Lane l holds the basis at ``xs[lo + min(l, nl − 1)]`` (idle lanes repeat the last
    pose): φ(‖x − c_j‖) in rows 0..n, 1 in row n, (x − μ)·U in the rows after, each
    value from :func:`_basis_into`'s operations in its order (the far handle's pull-back
    a per-lane select), so every lane is bit for bit what a single query computes for
    its handle (tests/core/test_batch_product.py). Emitted as LLVM vector IR like
    :func:`_lanes_product`, whose input it is: 20 square roots of a pose become 20 lanes
    of vector square roots, and no transpose is needed. ``lanes`` must be C-contiguous;
    the others any float64 arrays (xs (N, 3), centers (n, 3), mu (3,), dirs (r, 3)).
    """
    if not (isinstance(lanes, types.Array) and lanes.ndim == 2 and lanes.layout == "C"
            and lanes.dtype == types.float64):
        return None
    for a, ndim in ((xs, 2), (centers, 2), (mu, 1), (dirs, 2)):
        if not (isinstance(a, types.Array) and a.ndim == ndim and a.dtype == types.float64):
            return None
    sig = types.void(lanes, xs, types.intp, types.intp, centers, mu, dirs, types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        cg = cast(Any, cgutils)  # numba's code-generation helpers are untyped
        double = llvmir.DoubleType()
        vec = llvmir.VectorType(double, LANES)
        i32 = llvmir.IntType(32)
        i64 = llvmir.IntType(64)
        sqrt = cg.get_or_insert_function(builder.module, llvmir.FunctionType(vec, [vec]), f"llvm.sqrt.v{LANES}f64")
        lanes_t, xs_t, _, _, centers_t, mu_t, dirs_t, _ = signature.args
        lanes_a, xs_a = context.make_array(lanes_t)(context, builder, args[0]), \
            context.make_array(xs_t)(context, builder, args[1])
        centers_a, mu_a, dirs_a = (context.make_array(t)(context, builder, v)
                                   for t, v in zip((centers_t, mu_t, dirs_t), args[4:7]))
        lo_, nl_, kernel_ = args[2], args[3], args[7]
        undef = llvmir.Constant(vec, llvmir.Undefined)
        zeros = llvmir.Constant(llvmir.VectorType(i32, LANES), None)

        def item(t: Any, a: Any, *index: Any) -> Any:
            return builder.load(cg.get_item_pointer(context, builder, t, a, list(index)))

        def splat(x: Any) -> Any:
            return builder.shuffle_vector(builder.insert_element(undef, x, i32(0)), undef, zeros)

        def row(j: Any) -> Any:
            return builder.bitcast(builder.gep(lanes_a.data, [builder.mul(j, i64(LANES))]), vec.as_pointer())

        def norm(a: list[Any]) -> Any:  # √(a₀a₀ + a₁a₁ + a₂a₂), summed left to right
            s = builder.fadd(builder.fmul(a[0], a[0]), builder.fmul(a[1], a[1]))
            return builder.call(sqrt, [builder.fadd(s, builder.fmul(a[2], a[2]))])

        last = builder.sub(nl_, i64(1))
        x = [undef, undef, undef]
        for ln in range(LANES):
            pose = builder.add(lo_, builder.select(builder.icmp_signed("<", i64(ln), last), i64(ln), last))
            for c in range(3):
                x[c] = builder.insert_element(x[c], item(xs_t, xs_a, pose, i64(c)), i32(ln))
        centre = [splat(item(mu_t, mu_a, i64(c))) for c in range(3)]
        d = [builder.fsub(x[c], centre[c]) for c in range(3)]
        # Pull absurdly far handles back (see MAX_RADIUS), lane by lane.
        far = norm(d)
        radius = splat(double(MAX_RADIUS))
        pull = builder.fcmp_ordered(">", far, radius)
        s = builder.fdiv(radius, far)
        pulled = [builder.fmul(d[c], s) for c in range(3)]
        x = [builder.select(pull, builder.fadd(centre[c], pulled[c]), x[c]) for c in range(3)]
        d = [builder.select(pull, pulled[c], d[c]) for c in range(3)]
        n = cg.unpack_tuple(builder, centers_a.shape, 2)[0]
        r = cg.unpack_tuple(builder, dirs_a.shape, 2)[0]
        linear = builder.icmp_signed("==", kernel_, i64(KERNEL_LINEAR))
        with cg.for_range(builder, n) as loop:
            j = loop.index
            dist = norm([builder.fsub(x[c], splat(item(centers_t, centers_a, j, i64(c)))) for c in range(3)])
            cube = builder.fmul(builder.fmul(dist, dist), dist)
            builder.store(builder.select(linear, dist, cube), row(j), align=8)
        builder.store(splat(double(1.0)), row(n), align=8)
        with cg.for_range(builder, r) as loop:
            i = loop.index
            u = [splat(item(dirs_t, dirs_a, i, i64(c))) for c in range(3)]
            v = builder.fadd(builder.fadd(builder.fmul(d[0], u[0]), builder.fmul(d[1], u[1])),
                             builder.fmul(d[2], u[2]))
            builder.store(v, row(builder.add(builder.add(n, i64(1)), i)), align=8)
        return context.get_dummy_value()

    return sig, codegen


#: :func:`_basis_lanes_intrinsic` as kernels call it:
#: ``_basis_lanes(lanes, xs, lo, nl, centers, mu, dirs, kernel)``.
_basis_lanes = cast("Callable[..., None]", intrinsic(_basis_lanes_intrinsic))


@_jit
def _basis_into(x: Floats, centers: Floats, mu: Floats, dirs: Floats, kernel: int, w: Floats) -> None:
    """The basis at handle ``x`` into ``w`` (n + 1 + r,): φ(‖x − c_j‖), then 1, then (x − μ)·U."""
    n = centers.shape[0]
    r = dirs.shape[0]
    # Pull absurdly far handles back (see MAX_RADIUS).
    d0 = x[0] - mu[0]
    d1 = x[1] - mu[1]
    d2 = x[2] - mu[2]
    far = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    x0 = x[0]
    x1 = x[1]
    x2 = x[2]
    if far > MAX_RADIUS:
        s = MAX_RADIUS / far
        d0 *= s
        d1 *= s
        d2 *= s
        x0 = mu[0] + d0
        x1 = mu[1] + d1
        x2 = mu[2] + d2
    for j in range(n):
        e0 = x0 - centers[j, 0]
        e1 = x1 - centers[j, 1]
        e2 = x2 - centers[j, 2]
        dist = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        w[j] = dist if kernel == KERNEL_LINEAR else dist * dist * dist
    w[n] = 1.0
    for i in range(r):
        w[n + 1 + i] = d0 * dirs[i, 0] + d1 * dirs[i, 1] + d2 * dirs[i, 2]


@_jit
def _add_rows(vals: Floats, basis: Floats, j: int, rows: int, coef: Floats, nl: int) -> None:
    """vals[l] += Σ_{i<rows} basis[l, j + i] · coef[j + i] for l < nl (rows = 8 or 1).

    One fused multiply-add per term, in row order, so each value gets the same chain
    of roundings however the rows are grouped into passes and whatever the number of
    lanes: a batch rounds exactly like a single query. Eight rows per pass: one load
    and store of each sum per eight multiply-adds.
    """
    k = coef.shape[1]
    for ln in range(nl):
        if rows == 8:
            w0, w1, w2, w3 = basis[ln, j], basis[ln, j + 1], basis[ln, j + 2], basis[ln, j + 3]
            w4, w5, w6, w7 = basis[ln, j + 4], basis[ln, j + 5], basis[ln, j + 6], basis[ln, j + 7]
            for c in range(k):
                v = _fma(w0, coef[j, c], vals[ln, c])
                v = _fma(w1, coef[j + 1, c], v)
                v = _fma(w2, coef[j + 2, c], v)
                v = _fma(w3, coef[j + 3, c], v)
                v = _fma(w4, coef[j + 4, c], v)
                v = _fma(w5, coef[j + 5, c], v)
                v = _fma(w6, coef[j + 6, c], v)
                vals[ln, c] = _fma(w7, coef[j + 7, c], v)
        else:
            wj = basis[ln, j]
            for c in range(k):
                vals[ln, c] = _fma(wj, coef[j, c], vals[ln, c])


@_jit
def _product(vals: Floats, basis: Floats, coef: Floats, nl: int) -> None:
    """vals[:nl] = basis[:nl] @ coef, eight rows per pass (see :func:`_add_rows`)."""
    q = coef.shape[0]
    vals[:nl] = 0.0
    for j in range(0, q - 7, 8):
        _add_rows(vals, basis, j, 8, coef, nl)
    for j in range(q - q % 8, q):
        _add_rows(vals, basis, j, 1, coef, nl)


@_jit
def _interpolate_into(x: Floats, centers: Floats, mu: Floats, dirs: Floats, coef: Floats, kernel: int, values: Floats,
                      w: Floats) -> None:
    """Raw channel values at handle ``x``: Σ_j d_j φ(‖x − c_j‖) + a0 + a·(x − μ)ᵀU.

    ``coef`` is (n + 1 + r, k): the n RBF weights, then the constant, then one row
    per direction of the keys' affine span (``dirs`` (r, 3)). ``w`` (n + 1 + r,) is
    scratch for the basis values, so the sum is one vector–matrix product.
    """
    _basis_into(x, centers, mu, dirs, kernel, w)
    _product(_view(values, 0, (1, values.shape[0]), False), _view(w, 0, (1, w.shape[0]), False), coef, 1)


@_jit
def _interpolate_lanes(xs: Floats, lo: int, nl: int, centers: Floats, mu: Floats, dirs: Floats, coef: Floats,
                       kernel: int, vals: Floats, lanes: Floats) -> None:
    """:func:`_interpolate_into` for the nl ≤ LANES handles xs[lo:lo + nl] at once.

    Fills ``vals`` (k, LANES) with channel c of lane l at ``vals[c, l]`` (structure of
    arrays: a joint's 9 channels are then exactly the orthonormalization's input rows).
    ``lanes`` (q, LANES) is scratch for the basis values (:func:`_basis_lanes`); idle
    lanes repeat the last pose. Basis and product (:func:`_lanes_product`) round exactly
    as a single query's.
    """
    _basis_lanes(lanes, xs, lo, nl, centers, mu, dirs, kernel)
    _lanes_product(vals, lanes, coef)


@_jit
def _pose_into(x: Floats, centers: Floats, mu: Floats, dirs: Floats, coef: Floats, kernel: int, method: int,
               root: Floats, rot: Floats, ok: Flags, work: Floats) -> int:
    """Interpolate at ``x`` and orthonormalize: fills root (3,), rot (m,3,3), ok (m,).

    The joints go through the orthonormalization LANES at a time. ``work`` is scratch
    of :func:`single_work_size` floats. Returns the number of joints that did not
    converge.
    """
    k = coef.shape[1]
    q = coef.shape[0]
    values = work[:k]
    phi = work[k:k + q]
    w = work[k + q:k + q + LANE_ROWS * LANES]
    m33 = _view(work, k + q + LANE_ROWS * LANES, (3, 3), False)
    _interpolate_into(x, centers, mu, dirs, coef, kernel, values, phi)
    root[0] = values[0]
    root[1] = values[1]
    root[2] = values[2]
    m = rot.shape[0]
    bad = 0
    for j0 in range(0, m, LANES):
        nl = min(LANES, m - j0)
        # Joint j0 + ln's 9 channels into lane ln's rows, idle lanes the identity (no test per
        # element, no index division: about 1,600 instructions fewer per query than before).
        for ln in range(nl):
            at = 3 + 9 * (j0 + ln)
            for e in range(9):
                w[e * LANES + ln] = values[at + e]
        for ln in range(nl, LANES):
            for e in range(9):
                w[e * LANES + ln] = _IDENTITY[e]
        orthonormalize_lanes(w, nl, method, m33)
        for ln in range(nl):
            j = j0 + ln
            for a in range(3):
                for b in range(3):
                    rot[j, a, b] = w[_OUT + (3 * a + b) * LANES + ln]
            good = w[_STATUS + ln] > 0.0
            ok[j] = good
            bad += 0 if good else 1
    return bad


@_jit
def single_work_size(k: int, q: int) -> int:
    """Floats of scratch :func:`_pose_into` needs for k channels and q basis rows."""
    return k + q + LANE_ROWS * LANES + 9


@_jit
def _pose_lanes(xs: Floats, lo: int, nl: int, centers: Floats, mu: Floats, dirs: Floats, coef: Floats, kernel: int,
                method: int, root: Floats, rot: Floats, at: int, ok: Flags, work: Floats, upto: int,
                counts: Floats, parents: Ints, offsets: Floats, world: Floats) -> int:
    """Poses lo..lo + nl (nl ≤ LANES) into root[at + l], rot[at + l] and ok[lo + l], or
    (when ``world`` has poses) into world[lo + l] (m, 4, 4) and ok[lo + l].

    The same joint of the nl poses shares the orthonormalization's lanes and then the
    forward kinematics' (:func:`_fk_lanes`: a joint right after its rotation, while the
    lanes are in registers and cache). ``work`` is scratch of :func:`lanes_work_size`
    floats. Returns the number of (pose, joint) pairs that did not converge. ``upto``
    0 stops after the interpolation, 1 after the orthonormalization (for timing the
    stages); ``counts`` (3,) accumulates lane-block steps, matrix steps and
    orthonormalized blocks.
    """
    k = coef.shape[1]
    q = coef.shape[0]
    m = (k - 3) // 9
    vals = work[:k * LANES].reshape((k, LANES))
    lanes = work[k * LANES:(k + q) * LANES].reshape((q, LANES))
    at_w = (k + q) * LANES
    w = work[at_w:at_w + LANE_ROWS * LANES]
    m33 = work[at_w + LANE_ROWS * LANES:at_w + LANE_ROWS * LANES + 9].reshape((3, 3))
    chain = work[at_w + LANE_ROWS * LANES + 9:at_w + LANE_ROWS * LANES + 9 + 12 * m * LANES]
    worlds = world.shape[0] > 0
    _interpolate_lanes(xs, lo, nl, centers, mu, dirs, coef, kernel, vals, lanes)
    if not worlds:
        for ln in range(nl):
            for a in range(3):
                root[at + ln, a] = vals[a, ln]
    bad = 0
    if upto == 0:
        return bad
    for j in range(m):
        # The joint's 9 channels of every lane are one contiguous run of vals: the input
        # rows, read in place (a slice copy into w cost as much as a step of the iteration).
        counts[0] += orthonormalize_rows(work, (3 + 9 * j) * LANES, w, nl, method, m33)
        counts[2] += 1
        for ln in range(nl):
            counts[1] += w[_STEPS + ln]
        for ln in range(nl):
            good = w[_STATUS + ln] > 0.0
            ok[lo + ln, j] = good
            if not good:
                bad += 1
        if not worlds:
            for ln in range(nl):
                for e in range(9):
                    rot[at + ln, j, e // 3, e % 3] = w[_OUT + e * LANES + ln]
        elif upto >= 2:
            _fk_lanes(chain, w, vals, offsets, j, parents[j], world, lo, nl)
    return bad


@_jit
def lanes_work_size(k: int, q: int) -> int:
    """Floats of scratch :func:`_pose_lanes` needs for k channels (m joints) and q basis rows."""
    return (k + q + LANE_ROWS) * LANES + 9 + 12 * ((k - 3) // 9) * LANES


# -- packed models ----------------------------------------------------------------------
# Calling a compiled function costs ~1,000 instructions per array argument (numba makes a
# memory record for each), so a fitted model travels as one float64 buffer
# (:func:`pack_model`): the number of its int64 words, those words, then its floats,
#   ints   = [n, r, k, m, kernel, method, parents[0..m), flags[0..m)]
#            (flags: scratch where single-pose calls leave each joint's convergence)
#   floats = [mu (3), centers (n·3), dirs (r·3), coef ((n+1+r)·k), offsets (m·3)]
# A single query hands over the buffer itself; the batch kernels take its two parts as
# arrays (:func:`model_parts`, views of the same memory). A layered rig's pack (below) is
# one such buffer too.

INT_HEADER = 6
#: Floats of scratch a single query keeps on its thread's stack (32 KB; larger rigs
#: allocate): no allocation per query, and every thread has its own.
STACK_FLOATS = 4096


def pack_model(ints: Ints, floats: Floats) -> Floats:
    """One float64 buffer: len(ints), ``ints``' int64 words, then ``floats`` (see above)."""
    buf = np.empty(1 + ints.size + floats.size)
    words = buf[:1 + ints.size].view(np.int64)
    words[0] = ints.size
    words[1:] = ints
    buf[1 + ints.size:] = floats
    return buf


def model_parts(buf: Floats) -> tuple[Floats, Ints]:
    """(floats, ints) of a :func:`pack_model` buffer: views, so the kernels' flags land in ``buf``."""
    ni = int(buf[:1].view(np.int64)[0])
    ints: Ints = buf[1:1 + ni].view(np.int64)
    return buf[1 + ni:], ints


#: numba's own helpers for building array structures in an intrinsic (untyped, hence Any).
_populate_array = cast(Any, arrayobj.populate_array)
_unpack_tuple = cast(Any, cgutils.unpack_tuple)


def _view_intrinsic(typingctx: Any, a: Any, start: Any, shape: Any, as_ints: Any) -> Any:
    """A C-contiguous view of the 1-D C-contiguous ``a`` from element ``start`` with ``shape``
    (an int or a tuple of ints), of a's dtype or (``as_ints`` True) its words as int64.

    What ``a[start:start + size].reshape(shape)`` gives, without numba's general reshape
    (a C helper call per reshape) and *borrowed*: the view carries no memory record, so
    passing it on costs no reference counting (atomic instructions). Valid only while
    ``a`` is alive (the caller's argument) and not checked against a's bounds: callers
    compute start and shape from the pack's own header.
    """
    if not (isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C"):
        return None
    dims: list[Any] = [*cast(Any, shape)] if isinstance(shape, types.BaseTuple) else [shape]
    if not all(isinstance(d, types.Integer) for d in dims) or not isinstance(as_ints, types.BooleanLiteral):
        return None
    dtype = types.int64 if as_ints.literal_value else a.dtype
    ret = types.Array(dtype, len(dims), "C")

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        at = context.cast(builder, args[1], sig.args[1], types.intp)
        values = _unpack_tuple(builder, args[2]) if isinstance(sig.args[2], types.BaseTuple) else [args[2]]
        sizes = [context.cast(builder, v, t, types.intp) for v, t in zip(values, dims, strict=True)]
        lltype = context.get_data_type(dtype)
        itemsize = context.get_abi_sizeof(lltype)
        strides: list[Any] = []
        step = context.get_constant(types.intp, itemsize)
        for size in reversed(sizes):
            strides.insert(0, step)
            step = builder.mul(step, size)
        data = builder.bitcast(builder.gep(ary.data, [at]), lltype.as_pointer())
        out = context.make_array(ret)(context, builder)
        _populate_array(out, data=data, shape=sizes, strides=strides, itemsize=itemsize, meminfo=None)
        return out._getvalue()

    return ret(a, start, shape, as_ints), codegen


#: :func:`_view_intrinsic` as kernels call it: ``_view(a, start, shape, as_ints)``.
_view = cast("Callable[..., Any]", intrinsic(prefer_literal=True)(_view_intrinsic))


def _stack_scratch_intrinsic(typingctx: Any) -> Any:
    """STACK_FLOATS floats of uninitialized scratch in the calling function's stack frame.

    Borrowed like :func:`_view`'s views; valid until the caller returns. Thread-safe by
    construction (each thread has its own stack) and free: no allocation, no fill.
    """
    ret = types.Array(types.float64, 1, "C")

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        double = llvmir.DoubleType()
        with builder.goto_entry_block():  # one fixed-size slot in the frame (not cgutils.alloca_once: it zero-fills)
            slot = builder.alloca(llvmir.ArrayType(double, STACK_FLOATS))
            slot.align = 64
        out = context.make_array(ret)(context, builder)
        intp = context.get_value_type(types.intp)
        _populate_array(out, data=builder.bitcast(slot, double.as_pointer()), shape=[intp(STACK_FLOATS)],
                       strides=[intp(8)], itemsize=8, meminfo=None)
        return out._getvalue()

    return ret(), codegen


_stack_scratch = cast("Callable[[], Floats]", intrinsic(_stack_scratch_intrinsic))


def _borrow_intrinsic(typingctx: Any, a: Any) -> Any:
    """``a`` itself without its memory record (see :func:`_view`): for a kernel's arguments."""
    if not isinstance(a, types.Array):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        out = context.make_array(sig.return_type)(context, builder)
        _populate_array(out, data=ary.data, shape=ary.shape, strides=ary.strides, itemsize=ary.itemsize, meminfo=None)
        return out._getvalue()

    return a(a), codegen


_borrow = cast("Callable[[Any], Any]", intrinsic(_borrow_intrinsic))


@_jit
def _unpack(floats: Floats, ints: Ints) -> Unpacked:
    """The model's arrays: borrowed views of ``floats`` and ``ints`` (see :func:`_view`)."""
    n = ints[0]
    r = ints[1]
    k = ints[2]
    m = ints[3]
    at = 3
    centers = _view(floats, at, (n, 3), False)
    at += 3 * n
    dirs = _view(floats, at, (r, 3), False)
    at += 3 * r
    coef = _view(floats, at, (n + 1 + r, k), False)
    at += (n + 1 + r) * k
    offsets = _view(floats, at, (m, 3), False)
    return (centers, _view(floats, 0, 3, False), dirs, coef, offsets, _view(ints, INT_HEADER, m, False),
            ints[4], ints[5], k, m)


@_jit
def _unpack_buffer(buf: Floats) -> tuple[Floats, Ints]:
    """(floats, ints) of a :func:`pack_model` buffer, borrowed (see :func:`_view`)."""
    ni = _view(buf, 0, 1, True)[0]
    return _view(buf, 1 + ni, buf.shape[0] - 1 - ni, False), _view(buf, 1, ni, True)


@_jit
def _finite3(x: Floats) -> bool:
    return math.isfinite(x[0]) and math.isfinite(x[1]) and math.isfinite(x[2])


@_jit
def pose_one(x: Floats, buf: Floats, out: Floats) -> int:
    """Handle ``x`` (3,) → ``out`` (3 + 9m,): the root, then the m rotations row-major.

    ``buf`` is the model (:func:`pack_model`). Returns the number of joints whose
    orthonormalization did not converge (their flags are left in the buffer's ints, see
    :func:`flags`), −1 if ``x`` is not finite, or −2 if it is not 3 long (``x`` may be
    strided: see :func:`direct`).
    """
    if x.shape[0] != 3:
        return -2
    if not _finite3(x):
        return -1
    floats, ints = _unpack_buffer(buf)
    centers, mu, dirs, coef, offsets, parents, kernel, method, k, m = _unpack(floats, ints)
    size = single_work_size(k, coef.shape[0])
    work = _stack_scratch()
    if size > STACK_FLOATS:
        work = np.empty(size)
    out = _borrow(out)
    return _pose_into(_borrow(x), centers, mu, dirs, coef, kernel, method, _view(out, 0, 3, False),
                      _view(out, 3, (m, 3, 3), False), _view(ints, INT_HEADER + m, m, False), work)


@_jit
def world_one(x: Floats, buf: Floats, world: Floats) -> int:
    """Handle ``x`` (3,) → world transforms (m, 4, 4) in place; returns as :func:`pose_one`,
    or −3 if ``world`` is not (m, 4, 4) C-contiguous (its shape and strides as handed over:
    a caller's reused array is checked here, where it costs nothing)."""
    if x.shape[0] != 3:
        return -2
    if not _finite3(x):
        return -1
    floats, ints = _unpack_buffer(buf)
    centers, mu, dirs, coef, offsets, parents, kernel, method, k, m = _unpack(floats, ints)
    if world.shape != (m, 4, 4) or world.strides != (128, 32, 8):
        return -3
    size = single_work_size(k, coef.shape[0])
    work = _stack_scratch()
    if size + 3 + 9 * m > STACK_FLOATS:
        work = np.empty(size + 3 + 9 * m)
    root = _view(work, size, 3, False)
    rot = _view(work, size + 3, (m, 3, 3), False)
    bad = _pose_into(_borrow(x), centers, mu, dirs, coef, kernel, method, root, rot,
                     _view(ints, INT_HEADER + m, m, False), work)
    _fk_into(root, rot, parents, offsets, _borrow(world))
    return bad


#: The argument types of a single query: a float64 handle of any strides (so any float64
#: vector the caller is given serves as it is), the packed model, a C-contiguous output.
_SINGLE_ARGS = (types.Array(types.float64, 1, "A"), types.Array(types.float64, 1, "C"))
_direct: dict[str, Callable[..., int]] = {}


def direct(name: str) -> Callable[..., int]:
    """:func:`pose_one`, :func:`world_one`, :func:`layered_shared` or :func:`layered_one` as its
    compiled function, called without numba's dispatch.

    A call through numba's dispatcher works out every argument's type on every call
    (about 1,000 instructions per array: a sixth of a single query); a single query's
    argument types never change, so they are resolved once here. The caller must pass
    exactly these types (the compiled function does not check them): a 1-D float64
    handle (any strides; its length is checked inside), the model's buffer
    (:func:`pack_model`), and a C-contiguous float64 output, (3 + 9m,) for ``pose_one``,
    (m, 4, 4) for ``world_one``. Compiles, or loads from the JIT cache, once.
    """
    fn = _direct.get(name)
    if fn is None:
        out = types.Array(types.float64, 1, "C")
        dispatcher, sig = cast(Any, {
            "pose_one": (pose_one, (*_SINGLE_ARGS, out)),
            "world_one": (world_one, (*_SINGLE_ARGS, types.Array(types.float64, 3, "C"))),
            # A layered rig's single query: one C-contiguous handle (3,) for every layer, or
            # rows (L, 3); its pack's buffer (LayeredRig's pack) and the output (3 + 9m,).
            "layered_shared": (layered_shared, (types.Array(types.float64, 1, "C"), *_SINGLE_ARGS[1:], out)),
            "layered_one": (layered_one, (types.Array(types.float64, 2, "C"), *_SINGLE_ARGS[1:], out)),
        }[name])
        if not hasattr(dispatcher, "get_overload"):  # NUMBA_DISABLE_JIT: plain Python functions
            return cast("Callable[..., int]", dispatcher)
        dispatcher.compile(sig)
        fn = _direct[name] = dispatcher.get_overload(sig)
    return fn


def loaded(name: str) -> Callable[..., int] | None:
    """:func:`direct` ``(name)`` if this process has loaded it already, else None."""
    return _direct.get(name)


def flags(ints: Ints) -> NDArray[np.bool_]:
    """Per-joint convergence flags (m,) left by the last single-pose call on this buffer."""
    m = int(ints[3])
    converged: NDArray[np.bool_] = ints[INT_HEADER + m:INT_HEADER + 2 * m] != 0
    return converged


@_jit
def _poses_chunk(xs: Floats, lo: int, hi: int, floats: Floats, ints: Ints, root: Floats, rot: Floats, ok: Flags) -> int:
    centers, mu, dirs, coef, offsets, parents, kernel, method, k, m = _unpack(floats, ints)
    work = np.empty(lanes_work_size(k, coef.shape[0]) + 3)
    counts = work[-3:]
    no_world = np.empty((0, m, 4, 4))
    bad = 0
    for i in range(lo, hi, LANES):
        nl = min(LANES, hi - i)
        bad += _pose_lanes(xs, i, nl, centers, mu, dirs, coef, kernel, method, root, rot, i, ok, work, 2, counts,
                           parents, offsets, no_world)
    return bad


@_jit
def _worlds_chunk(xs: Floats, lo: int, hi: int, floats: Floats, ints: Ints, world: Floats, ok: Flags, upto: int,
                  counts: Floats) -> int:
    centers, mu, dirs, coef, offsets, parents, kernel, method, k, m = _unpack(floats, ints)
    work = np.empty(lanes_work_size(k, coef.shape[0]))
    no_root = np.empty((0, 3))
    no_rot = np.empty((0, m, 3, 3))
    bad = 0
    for i in range(lo, hi, LANES):
        nl = min(LANES, hi - i)
        bad += _pose_lanes(xs, i, nl, centers, mu, dirs, coef, kernel, method, no_root, no_rot, 0, ok, work, upto,
                           counts, parents, offsets, world)
    return bad


@_jit
def run_stages(xs: Floats, floats: Floats, ints: Ints, world: Floats, ok: Flags,
               upto: int) -> tuple[float, float, float]:
    """The serial batch over xs stopped after stage ``upto`` (0 interpolation, 1 the
    orthonormalization too, 2 everything), for ``puppet bench``'s breakdown of a pose's
    time. Returns (lane-block steps, matrix steps, orthonormalized blocks).
    """
    counts = np.zeros(3)
    _worlds_chunk(xs, 0, xs.shape[0], floats, ints, world, ok, upto, counts)
    return counts[0], counts[1], counts[2]


@_pjit
def _poses_parallel(xs: Floats, floats: Floats, ints: Ints, root: Floats, rot: Floats, ok: Flags) -> int:
    n = xs.shape[0]
    bad = 0
    for c in prange((n + CHUNK - 1) // CHUNK):
        bad += _poses_chunk(xs, c * CHUNK, min(n, (c + 1) * CHUNK), floats, ints, root, rot, ok)
    return bad


@_pjit
def _worlds_parallel(xs: Floats, floats: Floats, ints: Ints, world: Floats, ok: Flags) -> int:
    n = xs.shape[0]
    bad = 0
    for c in prange((n + CHUNK - 1) // CHUNK):
        counts = np.zeros(3)
        bad += _worlds_chunk(xs, c * CHUNK, min(n, (c + 1) * CHUNK), floats, ints, world, ok, 2, counts)
    return bad


@_jit
def _poses_serial(xs: Floats, floats: Floats, ints: Ints, root: Floats, rot: Floats, ok: Flags) -> int:
    return _poses_chunk(xs, 0, xs.shape[0], floats, ints, root, rot, ok)


@_jit
def _worlds_serial(xs: Floats, floats: Floats, ints: Ints, world: Floats, ok: Flags) -> int:
    counts = np.zeros(3)
    return _worlds_chunk(xs, 0, xs.shape[0], floats, ints, world, ok, 2, counts)


def poses_many(xs: Floats, floats: Floats, ints: Ints, root: Floats, rot: Floats, ok: Flags) -> int:
    """Batched :func:`pose_one` over xs (N, 3) (in parallel from ``PARALLEL_FROM`` poses); ``ok`` is (N, m).

    Returns the number of (pose, joint) pairs that did not converge. Inputs must be
    finite (checked by the caller once for the whole batch).
    """
    if xs.shape[0] < PARALLEL_FROM:
        return _poses_serial(xs, floats, ints, root, rot, ok)
    return _poses_parallel(xs, floats, ints, root, rot, ok)


def worlds_many(xs: Floats, floats: Floats, ints: Ints, world: Floats, ok: Flags) -> int:
    """Batched :func:`world_one` over xs (N, 3) into world (N, m, 4, 4); ``ok`` is (N, m)."""
    if xs.shape[0] < PARALLEL_FROM:
        return _worlds_serial(xs, floats, ints, world, ok)
    return _worlds_parallel(xs, floats, ints, world, ok)


# -- layered models ---------------------------------------------------------------------
# A layered rig (puppet.layers) evaluates every layer's packed model above and composes
# the results in one call (one dispatch, one scratch allocation, shared lanes: per-call
# costs, not the maths, dominate small layers). Each layer's model holds only its masked
# joints, so a layer masking 6 of 17 joints interpolates and orthonormalizes 6:
#   ints   = [L, m, scratch floats, then per layer (f_off, f_len, i_off, i_len, mode, active, k, mask_off),
#             each layer's ints, each layer's mask (joint indices)]
#   floats = [rest root (3), rest rotations (9m), each layer's floats]
# mode 0 = override (the layer's joints replace what is below; the root too if masked),
# 1 = additive (R_j ← R_j · rest_jᵀ · L_j; root += L_root − rest root).

LAYER_HEADER = 3
LAYER_FIELDS = 8


def layered_scratch(ints: Ints) -> int:
    """Floats of scratch :func:`layered_one` needs for the layers in ``ints`` (stored in its header)."""
    size = 0
    for lay in range(int(ints[0])):
        h = LAYER_HEADER + LAYER_FIELDS * lay
        li = ints[ints[h + 2]:ints[h + 2] + ints[h + 3]]
        if li.size > INT_HEADER:
            size = max(size, int(li[2] + li[0] + 1 + li[1]))  # values (k) and basis (n + 1 + r)
    return size + LANE_ROWS * LANES + 9 + 3 * LANES


@_jit
def _layered_flush(w: Floats, nl: int, method: int, m33: Floats, lanes: Floats, rot: Floats, rest: Floats,
                   ints: Ints) -> int:
    """Orthonormalize the nl gathered joints and compose each into ``rot`` (in lane order).

    ``lanes`` (3·LANES,) holds each lane's joint, mode and flag position (small integers
    stored exactly as floats, so the scratch is one array).
    """
    for ln in range(nl, LANES):
        for e in range(9):
            w[e * LANES + ln] = _IDENTITY[e]
    orthonormalize_lanes(w, nl, method, m33)
    bad = 0
    for ln in range(nl):
        j = int(lanes[ln])
        good = w[_STATUS + ln] > 0.0
        ints[int(lanes[2 * LANES + ln])] = 1 if good else 0
        if not good:
            bad += 1
        if lanes[LANES + ln] == 0.0:
            for e in range(9):
                rot[j, e // 3, e % 3] = w[_OUT + e * LANES + ln]
        else:
            # m33 = rest_jᵀ · L_j, then R_j ← R_j · m33
            for a in range(3):
                for b in range(3):
                    m33[a, b] = rest[j, 0, a] * w[_OUT + b * LANES + ln] \
                        + rest[j, 1, a] * w[_OUT + (3 + b) * LANES + ln] \
                        + rest[j, 2, a] * w[_OUT + (6 + b) * LANES + ln]
            for a in range(3):
                r0 = rot[j, a, 0]
                r1 = rot[j, a, 1]
                r2 = rot[j, a, 2]
                for b in range(3):
                    rot[j, a, b] = r0 * m33[0, b] + r1 * m33[1, b] + r2 * m33[2, b]
    return bad


@_jit
def _layered_into(xs: Floats, floats: Floats, ints: Ints, out: Floats, from_rest: bool) -> int:
    """:func:`layered_one` on xs (L, 3) or (1, 3) (one handle for every layer)."""
    n_layers = ints[0]
    m = ints[1]
    out = _borrow(out)
    root = _view(out, 0, 3, False)
    rot = _view(out, 3, (m, 3, 3), False)
    if from_rest:
        for e in range(3 + 9 * m):
            out[e] = floats[e]
    rest_root = _view(floats, 0, 3, False)
    rest = _view(floats, 3, (m, 3, 3), False)
    work = _stack_scratch()  # the scratch: on the stack, or for large rigs the one allocation
    if ints[2] > STACK_FLOATS:
        work = np.empty(ints[2])
    size = ints[2] - (LANE_ROWS * LANES + 9 + 3 * LANES)
    w = work[size:size + LANE_ROWS * LANES]
    m33 = _view(work, size + LANE_ROWS * LANES, (3, 3), False)
    lanes = work[size + LANE_ROWS * LANES + 9:ints[2]]
    shared = xs.shape[0] == 1
    nl = 0
    current = -1
    bad = 0
    for lay in range(n_layers):
        h = LAYER_HEADER + LAYER_FIELDS * lay
        if ints[h + 5] == 0:
            continue
        x = xs[0] if shared else xs[lay]
        if not _finite3(x):
            return -1
        lf = _view(floats, ints[h], ints[h + 1], False)
        li = _view(ints, ints[h + 2], ints[h + 3], False)
        centers, mu, dirs, coef, offsets, parents, kernel, method, k, lm = _unpack(lf, li)
        q = coef.shape[0]
        values = work[:k]
        phi = work[k:k + q]
        _interpolate_into(x, centers, mu, dirs, coef, kernel, values, phi)
        mode = ints[h + 4]
        mask = _view(ints, ints[h + 7], ints[h + 6], False)
        if lm > 0 and mask[0] == 0:
            for a in range(3):
                root[a] = values[a] if mode == 0 else root[a] + values[a] - rest_root[a]
        flags_at = ints[h + 2] + INT_HEADER + lm
        for i in range(lm):
            pending = False
            if mode == 1:  # an additive joint composes onto the result below: that must be done
                for ln in range(nl):
                    if lanes[ln] == mask[i]:
                        pending = True
            if nl == LANES or (nl > 0 and method != current) or pending:
                bad += _layered_flush(w, nl, current, m33, lanes, rot, rest, ints)
                nl = 0
            current = method
            for e in range(9):
                w[e * LANES + nl] = values[3 + 9 * i + e]
            lanes[nl] = mask[i]
            lanes[LANES + nl] = mode
            lanes[2 * LANES + nl] = flags_at + i
            nl += 1
        # The next layer's interpolation reuses ``values``: everything it needs is in the lanes.
    if nl > 0:
        bad += _layered_flush(w, nl, current, m33, lanes, rot, rest, ints)
    return bad


@_jit
def layered_one(xs: Floats, buf: Floats, out: Floats) -> int:
    """Handles xs (L, 3), one per layer → the composed ``out`` (3 + 9m,).

    ``buf`` is the layered pack (the layout above) as one :func:`pack_model` buffer.

    Each active layer is interpolated (:func:`_interpolate_into`); the joints of
    consecutive layers with the same orthonormalization share its lanes
    (:func:`orthonormalize_lanes`), so three small layers cost about what one rig of
    all their joints does. Returns the number of (layer, joint) orthonormalizations
    that did not converge (each layer's flags are left in its ints), or −1 if an
    active layer's handle is not finite.
    """
    floats, ints = _unpack_buffer(buf)
    return _layered_into(_borrow(xs), floats, ints, out, True)


@_jit
def layered_shared(x: Floats, buf: Floats, out: Floats) -> int:
    """:func:`layered_one` with one handle ``x`` (3,) for every layer."""
    floats, ints = _unpack_buffer(buf)
    return _layered_into(_view(_borrow(x), 0, (1, 3), False), floats, ints, out, True)


@_jit
def layered_over(xs: Floats, floats: Floats, ints: Ints, out: Floats) -> int:
    """:func:`layered_one` composing onto ``out`` as given (e.g. a walking layer's pose), not onto rest."""
    return _layered_into(xs, floats, ints, out, False)


@_jit
def distance_matrix(centers: Floats, power: int) -> Floats:
    """‖c_i − c_j‖^power for key positions (n, 3), shape (n, n)."""
    n = centers.shape[0]
    out = np.empty((n, n))
    for i in range(n):
        out[i, i] = 0.0
        for j in range(i + 1, n):
            d0 = centers[i, 0] - centers[j, 0]
            d1 = centers[i, 1] - centers[j, 1]
            d2 = centers[i, 2] - centers[j, 2]
            d = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if power == 3:
                d = d * d * d
            out[i, j] = d
            out[j, i] = d
    return out


@_pjit
def _interpolate_parallel(xs: Floats, centers: Floats, mu: Floats, dirs: Floats, coef: Floats, kernel: int) -> Floats:
    n = xs.shape[0]
    out = np.empty((n, coef.shape[1]))
    for i in prange(n):
        phi = np.empty(coef.shape[0])
        _interpolate_into(xs[i], centers, mu, dirs, coef, kernel, out[i], phi)
    return out


@_jit
def _interpolate_serial(xs: Floats, centers: Floats, mu: Floats, dirs: Floats, coef: Floats, kernel: int) -> Floats:
    n = xs.shape[0]
    out = np.empty((n, coef.shape[1]))
    phi = np.empty(coef.shape[0])
    for i in range(n):
        _interpolate_into(xs[i], centers, mu, dirs, coef, kernel, out[i], phi)
    return out


def interpolate_many(xs: Floats, centers: Floats, mu: Floats, dirs: Floats, coef: Floats, kernel: int) -> Floats:
    """Raw channel values (N, k) at xs (N, 3), before orthonormalization."""
    if xs.shape[0] < PARALLEL_FROM:
        return _interpolate_serial(xs, centers, mu, dirs, coef, kernel)
    return _interpolate_parallel(xs, centers, mu, dirs, coef, kernel)


def vector_isa() -> dict[str, Any]:
    """Which vector instructions the lane iteration compiled to on this machine.

    Compiles an uncached copy of the iteration (the cached one carries no assembly;
    about a second) and reads its square roots and divisions (the vector width) and
    its fused multiply-adds: ``{"isa": "AVX2 + FMA (256-bit ymm)", "width_bits": 256,
    "fma": True, "cpu": LLVM's name for the host, "features": "avx2, fma, …"}``. Without
    an FMA unit LLVM calls the C library's ``fma`` instead (same results, slower).
    """
    import re

    import llvmlite.binding as llvm
    import numba as nb

    def lanes(w: Floats) -> int:
        return _paper_lanes(w, 0, w)[0]

    probe = nb.njit(error_model="numpy", nogil=True)(lanes)
    probe.compile((nb.float64[::1],))
    asm = "\n".join(probe.inspect_asm().values())
    ops = re.findall(r"\bv?(?:sqrt|div)(p|s)d\s+[^\n]*", asm)
    regs = " ".join(re.findall(r"\bv?(?:sqrt|div)pd\s+[^\n]*", asm))
    evex = bool(re.search(r"%[xyz]mm(1[6-9]|2\d|3[01])\b|\{%k\d\}", asm))
    if "zmm" in regs:
        isa, width = "AVX-512 (512-bit zmm)", 512
    elif "ymm" in regs:
        isa, width = ("AVX-512VL (256-bit ymm)" if evex else "AVX2 (256-bit ymm)"), 256
    elif "p" in ops:
        isa, width = "SSE2/AVX (128-bit xmm)", 128
    else:
        isa, width = "scalar (not vectorized)", 64
    fused = bool(re.search(r"\bvfn?m(?:add|sub)\d{3}[ps]d\b", asm))
    if fused:
        isa = isa.replace(" (", " + FMA (", 1)
    # What numba compiles for: the host unless NUMBA_CPU_NAME / NUMBA_CPU_FEATURES say otherwise.
    config = cast(Any, nb.config)
    cpu = config.CPU_NAME or llvm.get_host_cpu_name()
    flags = config.CPU_FEATURES or llvm.get_host_cpu_features().flatten()
    features = [f for f in ("avx2", "fma", "avx512f", "avx512vl") if f"+{f}" in flags.split(",")]
    return {"isa": isa, "width_bits": width, "fma": fused, "cpu": cpu, "features": ", ".join(features)}
