"""The paper's orthonormalization one matrix at a time, in plain Python floats: the oracles.

:func:`paper` is the one-matrix-at-a-time iteration the SIMD lanes run, transliterated
operation for operation (Python floats are IEEE doubles, ``math.sqrt`` rounds correctly
and :func:`fma` is the C library's fused multiply-add, rounded once), so it rounds exactly
as the kernel does: the lanes must give every matrix the same iterations and the same
result. :func:`paper_unfused` is the kernel as it was before it used fused multiply-adds
(every product and sum rounded on its own), kept to show the two stay within 1e-12.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math

import numpy as np

TOLERANCE = 1e-6
MAX_ITERATIONS = 10
DEGENERATE = 1e-6

_libm = ctypes.CDLL(ctypes.util.find_library("m"))
_libm.fma.argtypes = (ctypes.c_double, ctypes.c_double, ctypes.c_double)
_libm.fma.restype = ctypes.c_double


def fma(a: float, b: float, c: float) -> float:
    """a·b + c rounded once (C99 ``fma``: exact even where the machine has no FMA unit)."""
    return float(_libm.fma(a, b, c))


def _dot(a0, a1, a2, b0, b1, b2):
    return fma(a2, b2, fma(a1, b1, a0 * b0))


def _cross(a0, a1, a2, b0, b1, b2):
    return fma(a1, b2, -(a2 * b1)), fma(a2, b0, -(a0 * b2)), fma(a0, b1, -(a1 * b0))


def paper(m) -> tuple[np.ndarray | None, bool, int]:
    """(result (3, 3), converged, steps taken) — result None where the kernel falls back to polar."""
    m = [[float(v) for v in row] for row in np.asarray(m, dtype=float)]
    big = 0.0
    for a in range(3):
        for b in range(3):
            v = abs(m[a][b])
            if v > big:
                big = v
    if not (big > 0.0) or not math.isfinite(big):
        return None, False, 0
    s = 1.0 / big
    x0, x1, x2 = m[0][0] * s, m[1][0] * s, m[2][0] * s
    y0, y1, y2 = m[0][1] * s, m[1][1] * s, m[2][1] * s
    z0, z1, z2 = m[0][2] * s, m[1][2] * s, m[2][2] * s
    nx = math.sqrt(_dot(x0, x1, x2, x0, x1, x2))
    ny = math.sqrt(_dot(y0, y1, y2, y0, y1, y2))
    nz = math.sqrt(_dot(z0, z1, z2, z0, z1, z2))
    if not (nx > DEGENERATE and ny > DEGENERATE and nz > DEGENERATE):
        return None, False, 0
    ix, iy, iz = 1.0 / nx, 1.0 / ny, 1.0 / nz
    x0, x1, x2 = x0 * ix, x1 * ix, x2 * ix
    y0, y1, y2 = y0 * iy, y1 * iy, y2 * iy
    z0, z1, z2 = z0 * iz, z1 * iz, z2 * iz
    converged = False
    for it in range(MAX_ITERATIONS + 1):
        xy = _dot(x0, x1, x2, y0, y1, y2)
        yz = _dot(y0, y1, y2, z0, z1, z2)
        zx = _dot(z0, z1, z2, x0, x1, x2)
        if fma(zx, zx, fma(yz, yz, xy * xy)) < TOLERANCE:
            converged = True
            break
        if it == MAX_ITERATIONS:
            break
        u0, u1, u2 = _cross(y0, y1, y2, z0, z1, z2)
        v0, v1, v2 = _cross(z0, z1, z2, x0, x1, x2)
        w0, w1, w2 = _cross(x0, x1, x2, y0, y1, y2)
        nu = math.sqrt(_dot(u0, u1, u2, u0, u1, u2))
        nv = math.sqrt(_dot(v0, v1, v2, v0, v1, v2))
        nw = math.sqrt(_dot(w0, w1, w2, w0, w1, w2))
        if not (nu > DEGENERATE and nv > DEGENERATE and nw > DEGENERATE):
            return None, False, it
        iu, iv, iw = 1.0 / nu, 1.0 / nv, 1.0 / nw
        x0, x1, x2 = fma(u0, iu, x0), fma(u1, iu, x1), fma(u2, iu, x2)
        y0, y1, y2 = fma(v0, iv, y0), fma(v1, iv, y1), fma(v2, iv, y2)
        z0, z1, z2 = fma(w0, iw, z0), fma(w1, iw, z1), fma(w2, iw, z2)
        nx = math.sqrt(_dot(x0, x1, x2, x0, x1, x2))
        ny = math.sqrt(_dot(y0, y1, y2, y0, y1, y2))
        nz = math.sqrt(_dot(z0, z1, z2, z0, z1, z2))
        if not (nx > DEGENERATE and ny > DEGENERATE and nz > DEGENERATE):
            return None, False, it
        ix, iy, iz = 1.0 / nx, 1.0 / ny, 1.0 / nz
        x0, x1, x2 = x0 * ix, x1 * ix, x2 * ix
        y0, y1, y2 = y0 * iy, y1 * iy, y2 * iy
        z0, z1, z2 = z0 * iz, z1 * iz, z2 * iz
    w0, w1, w2 = _cross(x0, x1, x2, y0, y1, y2)
    if _dot(w0, w1, w2, z0, z1, z2) <= 0.0:
        return None, False, it
    return np.array([[x0, y0, z0], [x1, y1, z1], [x2, y2, z2]]), converged, it


def paper_unfused(m) -> tuple[np.ndarray | None, bool, int]:
    """The kernel before fused multiply-adds (separate products and sums), as :func:`paper` returns."""
    m = [[float(v) for v in row] for row in np.asarray(m, dtype=float)]
    big = 0.0
    for a in range(3):
        for b in range(3):
            v = abs(m[a][b])
            if v > big:
                big = v
    if not (big > 0.0) or not math.isfinite(big):
        return None, False, 0
    s = 1.0 / big
    x0, x1, x2 = m[0][0] * s, m[1][0] * s, m[2][0] * s
    y0, y1, y2 = m[0][1] * s, m[1][1] * s, m[2][1] * s
    z0, z1, z2 = m[0][2] * s, m[1][2] * s, m[2][2] * s
    nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    nz = math.sqrt(z0 * z0 + z1 * z1 + z2 * z2)
    if not (nx > DEGENERATE and ny > DEGENERATE and nz > DEGENERATE):
        return None, False, 0
    ix, iy, iz = 1.0 / nx, 1.0 / ny, 1.0 / nz
    x0, x1, x2 = x0 * ix, x1 * ix, x2 * ix
    y0, y1, y2 = y0 * iy, y1 * iy, y2 * iy
    z0, z1, z2 = z0 * iz, z1 * iz, z2 * iz
    converged = False
    for it in range(MAX_ITERATIONS + 1):
        xy = x0 * y0 + x1 * y1 + x2 * y2
        yz = y0 * z0 + y1 * z1 + y2 * z2
        zx = z0 * x0 + z1 * x1 + z2 * x2
        if xy * xy + yz * yz + zx * zx < TOLERANCE:
            converged = True
            break
        if it == MAX_ITERATIONS:
            break
        u0, u1, u2 = y1 * z2 - y2 * z1, y2 * z0 - y0 * z2, y0 * z1 - y1 * z0
        v0, v1, v2 = z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0
        w0, w1, w2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
        nu = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        nv = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        nw = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        if not (nu > DEGENERATE and nv > DEGENERATE and nw > DEGENERATE):
            return None, False, it
        iu, iv, iw = 1.0 / nu, 1.0 / nv, 1.0 / nw
        x0, x1, x2 = x0 + u0 * iu, x1 + u1 * iu, x2 + u2 * iu
        y0, y1, y2 = y0 + v0 * iv, y1 + v1 * iv, y2 + v2 * iv
        z0, z1, z2 = z0 + w0 * iw, z1 + w1 * iw, z2 + w2 * iw
        nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
        nz = math.sqrt(z0 * z0 + z1 * z1 + z2 * z2)
        if not (nx > DEGENERATE and ny > DEGENERATE and nz > DEGENERATE):
            return None, False, it
        ix, iy, iz = 1.0 / nx, 1.0 / ny, 1.0 / nz
        x0, x1, x2 = x0 * ix, x1 * ix, x2 * ix
        y0, y1, y2 = y0 * iy, y1 * iy, y2 * iy
        z0, z1, z2 = z0 * iz, z1 * iz, z2 * iz
    w0, w1, w2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    if w0 * z0 + w1 * z1 + w2 * z2 <= 0.0:
        return None, False, it
    return np.array([[x0, y0, z0], [x1, y1, z1], [x2, y2, z2]]), converged, it


def iterations(m) -> int:
    """How many steps the iteration takes on ``m`` (for finding slow cases in tests)."""
    m = np.asarray(m, dtype=float)
    cols = [m[:, i] / np.linalg.norm(m[:, i]) for i in range(3)]
    for it in range(MAX_ITERATIONS + 1):
        x, y, z = cols
        if (x @ y) ** 2 + (y @ z) ** 2 + (z @ x) ** 2 < TOLERANCE:
            return it
        u, v, w = np.cross(y, z), np.cross(z, x), np.cross(x, y)
        cols = [c / np.linalg.norm(c) for c in (x + u / np.linalg.norm(u), y + v / np.linalg.norm(v),
                                                 z + w / np.linalg.norm(w))]
    return MAX_ITERATIONS + 1
