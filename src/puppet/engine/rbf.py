"""Variational (RBF) interpolation of key values over handle space (paper §4).

Each channel is interpolated by

    f(x) = Σ_j d_j φ(‖x − c_j‖) + a_0 + a·(x − μ)ᵀU,    φ(r) = r  ("linear")  or r³ ("cubic")

with the coefficients from the paper's block system

    [ Φ + sλI   P ] [d]   [h]
    [ Pᵀ        0 ] [a] = [0],    Φ_ij = φ(‖c_i − c_j‖),  P_i = (1, (c_i − μ)ᵀU).

The polynomial lives on the keys' affine span: μ is their centroid and the columns
of U are the directions whose singular value exceeds ``SPAN_TOLERANCE`` of the
largest. Two keys give a line, three (or coplanar) keys a plane, four spread keys all
of space. This is what keeps the system solvable for the paper's Figure 1 (two keys)
and keeps nearly coplanar keys from exploding off their plane; the polynomial is
simply constant in directions the keys do not span. ``s`` is −1 for the linear kernel
and +1 for the cubic, so ``smoothing`` λ ≥ 0 relaxes exact interpolation the way
SciPy's ``RBFInterpolator(smoothing=λ)`` does.

Fitting is numpy (once per key-set change); evaluation is in :mod:`puppet.engine._kernels`.
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import _kernels

KERNELS = {"linear": _kernels.KERNEL_LINEAR, "cubic": _kernels.KERNEL_CUBIC}
SPAN_TOLERANCE = 1e-2


@dataclass(frozen=True)
class RBFModel:
    """A fitted interpolant over ``n`` keys and ``k`` channels.

    Attributes
    ----------
    centers : ndarray (n, 3)
        Key positions, metres.
    mu : ndarray (3,)
        Centroid of the keys.
    dirs : ndarray (r, 3)
        Orthonormal directions of the keys' affine span, r ≤ 3.
    coef : ndarray (n + 1 + r, k)
        RBF weights, then the constant, then the linear terms.
    kernel : int
        ``_kernels.KERNEL_LINEAR`` or ``KERNEL_CUBIC``.
    """

    centers: np.ndarray
    mu: np.ndarray
    dirs: np.ndarray
    coef: np.ndarray
    kernel: int

    def __call__(self, x: ArrayLike) -> np.ndarray:
        """Raw channel values (N, k) at handle positions x (N, 3) (or (k,) for (3,))."""
        if type(x) is np.ndarray and x.shape == (3,) and x.dtype == np.float64 and x.flags.c_contiguous:
            # One handle (a live loop's key weights): no conversions, straight to the kernel.
            one: np.ndarray = _kernels.interpolate_many(x.reshape(1, 3), self.centers, self.mu, self.dirs,
                                                        self.coef, self.kernel)[0]
            return one
        xs = np.asarray(x, dtype=np.float64)
        single = xs.ndim == 1
        xs = np.ascontiguousarray(xs.reshape(-1, 3))
        out = _kernels.interpolate_many(xs, self.centers, self.mu, self.dirs, self.coef, self.kernel)
        return out[0] if single else out


def kernel_code(kernel: str) -> int:
    try:
        return KERNELS[kernel]
    except KeyError:
        raise ValueError(f"kernel: unknown {kernel!r}; choose one of {', '.join(KERNELS)}") from None


def affine_span(centers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid (3,) and orthonormal span directions (r, 3) of key positions (n, 3)."""
    n = centers.shape[0]
    if n == 0:
        return np.zeros(3), np.zeros((0, 3))
    mu = centers.mean(axis=0)
    if n == 1:
        return mu, np.zeros((0, 3))
    _, s, vt = np.linalg.svd(centers - mu, full_matrices=False)
    if s[0] <= 1e-12:
        return mu, np.zeros((0, 3))
    keep = s > SPAN_TOLERANCE * s[0]
    return mu, np.ascontiguousarray(vt[keep])


def system_matrix(centers: np.ndarray, mu: np.ndarray, dirs: np.ndarray, kernel: int, smoothing: float) -> np.ndarray:
    """The block matrix [[Φ + sλI, P], [Pᵀ, 0]] of size (n + 1 + r)²."""
    n = centers.shape[0]
    q = 1 + dirs.shape[0]
    phi = _kernels.distance_matrix(np.ascontiguousarray(centers), kernel)
    if smoothing:
        sign = -1.0 if kernel == _kernels.KERNEL_LINEAR else 1.0
        phi = phi + sign * smoothing * np.eye(n)
    p = np.empty((n, q))
    p[:, 0] = 1.0
    p[:, 1:] = (centers - mu) @ dirs.T
    a = np.zeros((n + q, n + q))
    a[:n, :n] = phi
    a[:n, n:] = p
    a[n:, :n] = p.T
    return a


def _blas_one_thread() -> AbstractContextManager[Any]:
    """Run the solve on one BLAS thread.

    On the 2-core machines this runs on, multi-threaded OpenBLAS fighting the device
    loop, the renderer and numba's workers was 3-30x slower (n=256: 317 ms vs 10 ms).
    """
    global _CONTROLLER
    if _CONTROLLER is None:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    limit: AbstractContextManager[Any] = _CONTROLLER.limit(limits=1, user_api="blas")
    return limit


_CONTROLLER: Any = None  # threadpoolctl.ThreadpoolController, made on first use
#: Below this many keys the solve is too small for BLAS threads to matter.
_THREAD_LIMIT_FROM = 96


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if a.shape[0] >= _THREAD_LIMIT_FROM:
        with _blas_one_thread():
            return _solve_any(a, b)
    return _solve_any(a, b)


def _solve_any(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # The system is nonsingular for distinct keys with the span-restricted polynomial;
    # near-duplicates can still make it ill-conditioned, so fall back to least squares
    # rather than ever raising LinAlgError or returning inf/NaN.
    try:
        x = np.linalg.solve(a, b)
        if np.all(np.isfinite(x)):
            return x
    except np.linalg.LinAlgError:
        pass
    fitted: np.ndarray = np.linalg.lstsq(a, b, rcond=None)[0]
    return fitted


def fit(centers: ArrayLike, values: ArrayLike, kernel: str = "linear", smoothing: float = 0.0,
        constant: ArrayLike | None = None) -> RBFModel:
    """Fit the interpolant of ``values`` (n, k) at key positions ``centers`` (n, 3).

    With no keys (n = 0), the model is the constant ``constant`` (k,).
    """
    code = kernel_code(kernel)
    if not (np.isfinite(smoothing) and smoothing >= 0):
        raise ValueError(f"smoothing: must be a finite number ≥ 0, got {smoothing!r}")
    centers = np.ascontiguousarray(centers, dtype=np.float64).reshape(-1, 3)
    values = np.asarray(values, dtype=np.float64)
    n = int(centers.shape[0])
    if n == 0:
        if constant is None:
            raise ValueError("fit: no keys and no constant value")
        coef = np.ascontiguousarray(np.asarray(constant, dtype=np.float64).reshape(1, -1))
        return RBFModel(centers, np.zeros(3), np.zeros((0, 3)), coef, code)
    values = values.reshape(n, -1)
    mu, dirs = affine_span(centers)
    a = system_matrix(centers, mu, dirs, code, smoothing)
    rhs = np.zeros((a.shape[0], values.shape[1]))
    rhs[:n] = values
    coef = np.ascontiguousarray(_solve(a, rhs))
    return RBFModel(centers, mu, dirs, coef, code)


def cardinal_weights(model: RBFModel, x: ArrayLike, smoothing: float = 0.0) -> np.ndarray:
    """Each key's influence at x (3,): the interpolant of the unit vectors, shape (n,).

    The weights sum to 1 (constants are reproduced) and are 1 at their own key for
    exact interpolation; they can be negative between and beyond keys.
    """
    n = model.centers.shape[0]
    if n == 0:
        return np.zeros(0)
    a = system_matrix(model.centers, model.mu, model.dirs, model.kernel, smoothing)
    rhs = np.zeros((a.shape[0], n))
    rhs[:n] = np.eye(n)
    unit = RBFModel(model.centers, model.mu, model.dirs, np.ascontiguousarray(_solve(a, rhs)), model.kernel)
    return unit(np.asarray(x, dtype=np.float64))
