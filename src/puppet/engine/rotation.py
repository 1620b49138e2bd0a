"""Rotation matrices: orthonormalization (the paper's appendix), and conversions.

All functions take batched arrays with the rotation in the last two axes
(``(..., 3, 3)``; column vectors, so ``R @ v`` rotates ``v``). Quaternions are
``(..., 4)`` in ``(w, x, y, z)`` order. Angles are radians unless a name says
``_deg``. Euler orders name the axes in the order the rotations are applied to a
vector *last to first* in the product, i.e. ``order="ZXY"`` means
``R = Rz @ Rx @ Ry`` (BVH's channel order convention: channels listed as
``Zrotation Xrotation Yrotation`` compose left to right).
"""

from __future__ import annotations

import math
from typing import Literal, overload

import numpy as np
from numpy.typing import ArrayLike

from . import _kernels

METHODS = ("paper", "polar", "none")

#: The paper's stopping rule: residual (x·y)² + (y·z)² + (z·x)² below this...
PAPER_TOLERANCE = 1e-6
#: ...or after this many iterations.
PAPER_MAX_ITERATIONS = 10


@overload
def orthonormalize(mats: ArrayLike, method: str = ..., return_converged: Literal[False] = ...) -> np.ndarray: ...


@overload
def orthonormalize(mats: ArrayLike, method: str, return_converged: Literal[True]) -> tuple[np.ndarray, np.ndarray]: ...


@overload
def orthonormalize(mats: ArrayLike, method: str = ..., *,
                   return_converged: Literal[True]) -> tuple[np.ndarray, np.ndarray]: ...


def orthonormalize(mats: ArrayLike, method: str = "paper",
                   return_converged: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Force interpolated 3×3 matrices back to rotations.

    Parameters
    ----------
    mats : array_like, shape (..., 3, 3)
        Matrices whose columns are the (interpolated) basis vectors x0, y0, z0.
    method : {"paper", "polar", "none"}
        ``"paper"``: the appendix's iteration exactly — normalize the columns; then
        repeat u = y×z, v = z×x, w = x×y (normalized), x = (x+u)/2, y = (y+v)/2,
        z = (z+w)/2 (normalized) until (x·y)²+(y·z)²+(z·x)² < 1e-6 or 10 iterations.
        It is empirical and not exactly orthonormal (off-diagonals of RᵀR ≤ 1e-3).
        A matrix it cannot handle (a zero column, or a reflection) falls back to
        ``"polar"`` and counts as not converged.
        ``"polar"``: the nearest rotation (SVD, with the determinant sign fixed).
        ``"none"``: return the matrices unchanged (to inspect raw interpolation).
    return_converged : bool
        Also return a boolean array (...) that is False where the paper's iteration
        did not converge (the paper: show the distorted pose, ask to fix the keys).

    Returns
    -------
    ndarray, shape (..., 3, 3) [, ndarray of bool, shape (...)]
    """
    code = _method_code(method)
    arr = np.asarray(mats, dtype=np.float64)
    if arr.shape[-2:] != (3, 3):
        raise ValueError(f"mats: expected shape (..., 3, 3), got {arr.shape}")
    flat = np.ascontiguousarray(arr.reshape(-1, 3, 3)).copy()
    ok = np.ones(flat.shape[0], dtype=np.bool_)
    _kernels.orthonormalize_many(flat, code, ok)
    out = flat.reshape(arr.shape)
    if return_converged:
        return out, ok.reshape(arr.shape[:-2])
    return out


def _method_code(method: str) -> int:
    try:
        return METHODS.index(method)
    except ValueError:
        raise ValueError(
            f"orthonormalize: unknown method {method!r}; choose one of {', '.join(METHODS)}"
        ) from None


def residual(mats: ArrayLike) -> np.ndarray:
    """The paper's residual (x·y)² + (y·z)² + (z·x)² of the columns, shape (...)."""
    m = np.asarray(mats, dtype=np.float64)
    x, y, z = m[..., :, 0], m[..., :, 1], m[..., :, 2]

    def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d: np.ndarray = np.sum(a * b, axis=-1)
        return d

    out: np.ndarray = dot(x, y) ** 2 + dot(y, z) ** 2 + dot(z, x) ** 2
    return out


def orthonormality_error(mats: ArrayLike) -> np.ndarray:
    """Largest entry of |RᵀR − I|, shape (...)."""
    m = np.asarray(mats, dtype=np.float64)
    gram = np.swapaxes(m, -1, -2) @ m
    out: np.ndarray = np.max(np.abs(gram - np.eye(3)), axis=(-2, -1))
    return out


# -- constructors and conversions ----------------------------------------------------


def from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about ``axis`` (..., 3) by ``angle`` (...) radians."""
    axis_ = np.asarray(axis, dtype=np.float64)
    angle_ = np.asarray(angle, dtype=np.float64)
    norm = np.linalg.norm(axis_, axis=-1, keepdims=True)
    if np.any(norm == 0):
        raise ValueError("from_axis_angle: axis must be non-zero")
    k = axis_ / norm
    kx, ky, kz = np.moveaxis(k, -1, 0)
    c, s = np.cos(angle_), np.sin(angle_)
    t = 1.0 - c
    kx, ky, kz, c, s, t = np.broadcast_arrays(kx, ky, kz, c, s, t)
    return np.stack(
        [
            np.stack([t * kx * kx + c, t * kx * ky - s * kz, t * kx * kz + s * ky], -1),
            np.stack([t * kx * ky + s * kz, t * ky * ky + c, t * ky * kz - s * kx], -1),
            np.stack([t * kx * kz - s * ky, t * ky * kz + s * kx, t * kz * kz + c], -1),
        ],
        -2,
    )


def _principal(axis: int, angle: ArrayLike) -> np.ndarray:
    # Built directly: a per-frame walk heading or a take's worth of them would otherwise
    # pay the ~20 array operations of from_axis_angle.
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    c: float | np.ndarray
    s: float | np.ndarray
    out: np.ndarray
    if isinstance(angle, (int, float, np.floating, np.integer)):
        c, s = math.cos(angle), math.sin(angle)
        out = np.eye(3)
    else:
        a = np.asarray(angle, dtype=np.float64)
        c, s = np.cos(a), np.sin(a)
        out = np.zeros(a.shape + (3, 3))
        out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    out[..., j, j] = c
    return out


def rot_x(angle: ArrayLike) -> np.ndarray:
    """Rotation(s) by ``angle`` radians about +X, shape (..., 3, 3)."""
    return _principal(0, angle)


def rot_y(angle: ArrayLike) -> np.ndarray:
    """Rotation(s) by ``angle`` radians about +Y, shape (..., 3, 3)."""
    return _principal(1, angle)


def rot_z(angle: ArrayLike) -> np.ndarray:
    """Rotation(s) by ``angle`` radians about +Z, shape (..., 3, 3)."""
    return _principal(2, angle)


def angle_of(mats: ArrayLike) -> np.ndarray:
    """Rotation angle in radians of (..., 3, 3) rotations, in [0, π]."""
    m = np.asarray(mats, dtype=np.float64)
    cos = (np.trace(m, axis1=-2, axis2=-1) - 1.0) / 2.0
    out: np.ndarray = np.arccos(np.clip(cos, -1.0, 1.0))
    return out


def angle_between(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Angle in radians of the relative rotation aᵀb, shape (...)."""
    a_ = np.asarray(a, dtype=np.float64)
    b_ = np.asarray(b, dtype=np.float64)
    return angle_of(np.swapaxes(a_, -1, -2) @ b_)


def to_quaternion(mats: ArrayLike) -> np.ndarray:
    """Unit quaternions (..., 4) ``w x y z`` with w ≥ 0, from rotation matrices.

    Input is projected to the nearest rotation first, so slightly non-orthonormal
    matrices (the paper's method) give unit quaternions.
    """
    m = orthonormalize(mats, "polar")
    flat = m.reshape(-1, 3, 3)
    q = np.empty((flat.shape[0], 4))
    tr = np.trace(flat, axis1=1, axis2=2)
    # Pick the numerically largest of w, x, y, z to divide by (Shepperd's method).
    diag = np.stack([tr, flat[:, 0, 0], flat[:, 1, 1], flat[:, 2, 2]], axis=1)
    which = np.argmax(diag, axis=1)
    for i in range(4):
        sel = which == i
        if not np.any(sel):
            continue
        r = flat[sel]
        if i == 0:
            s = np.sqrt(1.0 + tr[sel]) * 2
            q[sel] = np.stack(
                [0.25 * s, (r[:, 2, 1] - r[:, 1, 2]) / s,
                 (r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 1, 0] - r[:, 0, 1]) / s], 1
            )
        elif i == 1:
            s = np.sqrt(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2]) * 2
            q[sel] = np.stack(
                [(r[:, 2, 1] - r[:, 1, 2]) / s, 0.25 * s,
                 (r[:, 0, 1] + r[:, 1, 0]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s], 1
            )
        elif i == 2:
            s = np.sqrt(1.0 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2]) * 2
            q[sel] = np.stack(
                [(r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 0, 1] + r[:, 1, 0]) / s,
                 0.25 * s, (r[:, 1, 2] + r[:, 2, 1]) / s], 1
            )
        else:
            s = np.sqrt(1.0 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1]) * 2
            q[sel] = np.stack(
                [(r[:, 1, 0] - r[:, 0, 1]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s,
                 (r[:, 1, 2] + r[:, 2, 1]) / s, 0.25 * s], 1
            )
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0
    return q.reshape(m.shape[:-2] + (4,))


def from_quaternion(q: ArrayLike) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from quaternions (..., 4) ``w x y z`` (normalized here)."""
    qa = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(qa, axis=-1, keepdims=True)
    if np.any(n == 0) or not np.all(np.isfinite(qa)):
        raise ValueError("from_quaternion: quaternions must be finite and non-zero")
    w, x, y, z = np.moveaxis(qa / n, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def quaternion_continuity(q: ArrayLike) -> np.ndarray:
    """Flip signs along axis 0 of (N, ..., 4) so consecutive quaternions share a hemisphere."""
    out = np.array(q, dtype=np.float64)
    for i in range(1, out.shape[0]):
        flip = np.sum(out[i] * out[i - 1], axis=-1) < 0
        out[i][flip] *= -1.0
    return out


_AXES = {"X": 0, "Y": 1, "Z": 2}


def from_euler(angles: ArrayLike, order: str = "ZXY") -> np.ndarray:
    """Rotation matrices from Euler angles (..., 3) in radians.

    ``angles[..., i]`` is the angle about axis ``order[i]``, and
    ``R = R_order[0] @ R_order[1] @ R_order[2]``.
    """
    order = _check_order(order)
    a = np.asarray(angles, dtype=np.float64)
    basis = np.eye(3)
    out = from_axis_angle(basis[_AXES[order[0]]], a[..., 0])
    for i in (1, 2):
        out = out @ from_axis_angle(basis[_AXES[order[i]]], a[..., i])
    return out


def to_euler(mats: ArrayLike, order: str = "ZXY") -> np.ndarray:
    """Euler angles (..., 3) in radians with ``from_euler(to_euler(R, o), o) ≈ R``.

    Works for all six Tait–Bryan orders. The middle angle is in [−π/2, π/2];
    use :func:`unwrap_euler` along time to avoid ±π jumps.
    """
    order = _check_order(order)
    m = orthonormalize(mats, "polar")
    i, j, k = (_AXES[a] for a in order)
    # Sign of the permutation (i, j, k): +1 for cyclic XYZ/YZX/ZXY.
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    # R = Ri(a) Rj(b) Rk(c); then R[i, k] = sign * sin(b).
    sb = np.clip(sign * m[..., i, k], -1.0, 1.0)
    b = np.arcsin(sb)
    a = np.arctan2(-sign * m[..., j, k], m[..., k, k])
    c = np.arctan2(-sign * m[..., i, j], m[..., i, i])
    # Near gimbal lock (|cos b| ~ 0) put all of the remaining rotation into a.
    lock = np.abs(sb) > 1 - 1e-12
    if np.any(lock):
        a_lock = np.arctan2(sign * m[..., k, j], m[..., j, j])
        a = np.where(lock, a_lock, a)
        c = np.where(lock, 0.0, c)
    return np.stack([a, b, c], axis=-1)


def unwrap_euler(angles: ArrayLike) -> np.ndarray:
    """Unwrap (N, ..., 3) Euler angles along axis 0 so they never jump by ~2π."""
    return np.unwrap(np.asarray(angles, dtype=np.float64), axis=0)


def _check_order(order: str) -> str:
    order = order.upper()
    if len(order) != 3 or set(order) != {"X", "Y", "Z"}:
        raise ValueError(f"Euler order must be a permutation of XYZ, got {order!r}")
    return order
