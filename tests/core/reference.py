"""A straightforward, slow, independent evaluation of handle → pose, for checking the kernels.

Written from the paper's description with plain numpy and Python loops: the block
system solved with numpy, the appendix's orthonormalization as four explicit steps,
and forward kinematics as a loop over joints. It shares no code with puppet's kernels.
"""

from __future__ import annotations

import numpy as np


def span(centers):
    n = len(centers)
    mu = centers.mean(axis=0) if n else np.zeros(3)
    if n < 2:
        return mu, np.zeros((0, 3))
    _, s, vt = np.linalg.svd(centers - mu)
    if s[0] <= 1e-12:
        return mu, np.zeros((0, 3))
    return mu, vt[: len(s)][s > 1e-2 * s[0]]


def fit(centers, values, power=1, smoothing=0.0):
    n = len(centers)
    mu, dirs = span(centers)
    q = 1 + len(dirs)
    a = np.zeros((n + q, n + q))
    for i in range(n):
        for j in range(n):
            a[i, j] = np.linalg.norm(centers[i] - centers[j]) ** power
        a[i, i] += (-1 if power == 1 else 1) * smoothing
        a[i, n] = a[n, i] = 1.0
        for d in range(len(dirs)):
            a[i, n + 1 + d] = a[n + 1 + d, i] = (centers[i] - mu) @ dirs[d]
    rhs = np.zeros((n + q, values.shape[1]))
    rhs[:n] = values
    return mu, dirs, np.linalg.solve(a, rhs)


def interpolate(x, centers, mu, dirs, coef, power=1):
    n = len(centers)
    out = coef[n].copy()
    for j in range(n):
        out += np.linalg.norm(x - centers[j]) ** power * coef[j]
    for d in range(len(dirs)):
        out += ((x - mu) @ dirs[d]) * coef[n + 1 + d]
    return out


def paper_orthonormalize(m):
    x, y, z = (m[:, i] / np.linalg.norm(m[:, i]) for i in range(3))
    for _ in range(10):
        if (x @ y) ** 2 + (y @ z) ** 2 + (z @ x) ** 2 < 1e-6:
            break
        u, v, w = np.cross(y, z), np.cross(z, x), np.cross(x, y)
        u, v, w = u / np.linalg.norm(u), v / np.linalg.norm(v), w / np.linalg.norm(w)
        x, y, z = (x + u) / 2, (y + v) / 2, (z + w) / 2
        x, y, z = x / np.linalg.norm(x), y / np.linalg.norm(y), z / np.linalg.norm(z)
    return np.stack([x, y, z], axis=1)


def world(parents, offsets, root, rotations):
    out = []
    for j, p in enumerate(parents):
        t = np.eye(4)
        t[:3, :3] = rotations[j]
        t[:3, 3] = root if p < 0 else offsets[j]
        out.append(t if p < 0 else out[p] @ t)
    return np.array(out)


def pose_at(rig, x, method="paper", coefficients=None):
    """(root, rotations, world) at handle x for a puppet.Rig, computed independently.

    ``coefficients`` = (mu, dirs, coef) evaluates a given fit instead of solving anew:
    ill-conditioned systems (cubic kernel on collinear keys) amplify rounding in the
    matrix construction beyond 1e-9, and the evaluation is what is being checked.
    """
    sk = rig.skeleton
    m = len(sk)
    keys = rig.keys
    power = 1 if rig.kernel == "linear" else 3
    if not keys:
        vals = np.concatenate([sk.offsets[0], np.eye(3).ravel().tolist() * m])
    else:
        centers = np.array([k.position for k in keys])
        values = np.array([np.concatenate([k.pose.root, k.pose.rotations.ravel()]) for k in keys])
        mu, dirs, coef = coefficients or fit(centers, values, power, rig.smoothing)
        vals = interpolate(np.asarray(x, float), centers, mu, dirs, coef, power)
    root = vals[:3]
    rots = vals[3:].reshape(m, 3, 3)
    if method == "paper":
        rots = np.array([paper_orthonormalize(r) for r in rots])
    return root, rots, world(sk.parents, sk.offsets, root, rots)


def term_magnitude(rig, x):
    """Largest Σ|term| over the channels at x: the floating-point scale of the evaluation.

    For well-conditioned rigs this is about the values themselves; ill-conditioned ones
    (cubic kernel, collinear keys) sum huge terms that cancel, and rounding scales with them.
    """
    model = rig._fitted()
    if len(rig) == 0:
        return 1.0
    power = 1 if rig.kernel == "linear" else 3
    centers = model.centers
    n = len(centers)
    total = np.abs(model.coef[n]).copy()
    for j in range(n):
        total += np.linalg.norm(np.asarray(x) - centers[j]) ** power * np.abs(model.coef[j])
    for d in range(len(model.dirs)):
        total += abs((np.asarray(x) - model.mu) @ model.dirs[d]) * np.abs(model.coef[n + 1 + d])
    return float(total.max())
