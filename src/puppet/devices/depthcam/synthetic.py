"""Synthetic stereo depth frames of a performer, with known ground truth.

Renders what an OAK's stereo depth of a person holding a hand towards the camera
looks like: a palm (an elliptical disk, slightly tilted) with its forearm, a torso and
head, a wall behind, then the stereo artefacts — disparity noise quantized to 1/8
pixel, occlusion shadows left of every foreground edge, no depth at the left image
border, textureless patches and speckle holes, flying pixels at depth edges, and
garbage closer than the stereo minimum depth. Used by the tests and by
``devices/depthcam/make_recording.py``.

Camera frame as depthai's: +X right, +Y down, +Z forward, metres; frames are uint16
millimetres, 0 = no depth. The ground truth of a hand is the centre of its palm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WIDTH, HEIGHT = 640, 400
#: intrinsics of an OAK-D's rectified left mono camera at 640 × 400 (about 72° HFOV)
K_OAK = np.array([[441.2, 0.0, 318.6], [0.0, 441.2, 201.4], [0.0, 0.0, 1.0]])
BASELINE = 0.075  # m
SUBPIXEL = 8  # disparity steps per pixel (3 fractional bits)
MAX_DISPARITY = 95.0  # px; closer than fx·B/95 ≈ 0.35 m stereo fails


@dataclass
class Palm:
    """A hand: palm centre (m, camera frame), half sizes (m), tilt about X and Y (rad)."""

    center: np.ndarray
    half: tuple[float, float] = (0.045, 0.055)
    tilt: tuple[float, float] = (0.0, 0.0)
    forearm: bool = True


def _rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    return np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)


def _sphere(rays: np.ndarray, c: np.ndarray, r: float, scale=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Depth Z where rays (t·ray, t = Z) hit an axis-aligned ellipsoid; inf on miss."""
    s = np.asarray(scale, dtype=np.float64) * r
    d = rays / s
    o = -c / s  # ray origin (0) minus centre, scaled
    a = np.einsum("...i,...i", d, d)
    b = 2 * np.einsum("...i,i", d, o)
    cc = o @ o - 1.0
    disc = b * b - 4 * a * cc
    z = np.full(rays.shape[:-1], np.inf)
    hit = disc >= 0
    t = (-b[hit] - np.sqrt(disc[hit])) / (2 * a[hit])
    z[hit] = np.where(t > 0, t, np.inf)
    return z


def _palm(rays: np.ndarray, palm: Palm) -> np.ndarray:
    ax, ay = palm.tilt
    rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
    ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
    R = ry @ rx  # columns: palm's in-plane axes and normal
    n = R[:, 2]
    c = np.asarray(palm.center, dtype=np.float64)
    t = (n @ c) / (rays @ n)
    p = rays * t[..., None] - c
    a = p @ R[:, 0] / palm.half[0]
    b = p @ R[:, 1] / palm.half[1]
    return np.where((a * a + b * b <= 1.0) & (t > 0), t, np.inf)


def _capsule(rays: np.ndarray, p0: np.ndarray, p1: np.ndarray, r: float, n: int = 10) -> np.ndarray:
    z = np.full(rays.shape[:-1], np.inf)
    for f in np.linspace(0.0, 1.0, n):
        z = np.minimum(z, _sphere(rays, p0 + f * (p1 - p0), r))
    return z


def render_truth(palms: list[Palm], body: bool = True, wall: float = 2.6, body_z: float = 1.35,
                 K: np.ndarray = K_OAK, width: int = WIDTH, height: int = HEIGHT) -> np.ndarray:
    """Noise-free depth (metres, float, inf = nothing) of the scene."""
    rays = _rays(K, width, height)
    # a wall, slightly turned, and a floor-ish falloff at the bottom is left out on purpose
    z = wall / (1.0 + 0.08 * rays[..., 0])
    if body:
        torso = np.array([0.02, 0.18, body_z])
        z = np.minimum(z, _sphere(rays, torso, 1.0, (0.19, 0.33, 0.12)))
        z = np.minimum(z, _sphere(rays, torso + [0.0, -0.45, 0.0], 0.1, (1.0, 1.2, 1.0)))
    for palm in palms:
        z = np.minimum(z, _palm(rays, palm))
        if palm.forearm:
            c = np.asarray(palm.center, dtype=np.float64)
            # the arm reaches towards the camera: the forearm runs back along the
            # line of sight and a little down, mostly hidden behind the palm
            wrist = c + [0.0, 0.02, 0.045]
            elbow = wrist + 0.27 * c / np.linalg.norm(c) + [0.0, 0.09, 0.0]
            z = np.minimum(z, _capsule(rays, wrist, elbow, 0.032))
            if body:
                shoulder = np.array([0.2 if c[0] > 0.02 else -0.16, -0.05, body_z])
                z = np.minimum(z, _capsule(rays, elbow, shoulder, 0.045))
    return z


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], scale: int) -> np.ndarray:
    """Unit-variance noise correlated over about ``scale`` pixels (block-matching windows)."""
    h, w = shape
    coarse = rng.standard_normal((h // scale + 2, w // scale + 2))
    yi = np.arange(h) / scale
    xi = np.arange(w) / scale
    y0, x0 = yi.astype(int), xi.astype(int)
    fy, fx = (yi - y0)[:, None], (xi - x0)[None, :]
    c = coarse
    out = (c[y0][:, x0] * (1 - fy) * (1 - fx) + c[y0 + 1][:, x0] * fy * (1 - fx)
           + c[y0][:, x0 + 1] * (1 - fy) * fx + c[y0 + 1][:, x0 + 1] * fy * fx)
    return out / out.std()


def stereo_depth(z: np.ndarray, rng: np.random.Generator, K: np.ndarray = K_OAK, noise: float = 0.05,
                 holes: float = 0.008, texture_holes: float = 0.06) -> np.ndarray:
    """What a stereo camera makes of true depth ``z`` (metres): uint16 mm with artefacts.

    Parameters
    ----------
    z : ndarray, shape (H, W)
        True depth, metres (inf = nothing, which gives no depth).
    noise : float
        Disparity noise, pixels (mostly correlated over about 6 px, as block matching
        and the median filter leave it).
    holes : float
        Share of isolated speckle holes.
    texture_holes : float
        Share of the image in blotchy textureless holes.
    """
    fx = K[0, 0]
    h, w = z.shape
    disp = np.where(np.isfinite(z), fx * BASELINE / np.where(np.isfinite(z), z, 1.0), 0.0)
    # occlusion: a left-image pixel whose match in the right image is hidden by something nearer
    cols = np.arange(w, dtype=np.float64)[None, :]
    m = cols - disp
    rmin = np.minimum.accumulate(m[:, ::-1], axis=1)[:, ::-1]
    rmin = np.concatenate([rmin[:, 1:], np.full((h, 1), np.inf)], axis=1)
    occluded = rmin < m - 0.5
    noisy = disp + noise * (0.15 * rng.standard_normal(z.shape) + _smooth_noise(rng, z.shape, 6))
    noisy = np.round(noisy * SUBPIXEL) / SUBPIXEL
    # flying pixels: stereo windows straddling a depth edge take in-between disparities
    edge = np.zeros(z.shape, bool)
    jump = np.abs(np.diff(disp, axis=1)) > 2.0
    edge[:, 1:] |= jump
    edge[:, :-1] |= jump
    fly = edge & (rng.random(z.shape) < 0.35)
    noisy[fly] = disp[fly] * rng.uniform(0.6, 1.0, fly.sum())
    too_near = disp > MAX_DISPARITY
    with np.errstate(divide="ignore"):
        depth_mm = np.where(noisy > 0.5, fx * BASELINE * 1000.0 / np.maximum(noisy, 0.5), 0.0)
    # closer than the minimum depth: mostly no depth, some garbage matches
    garbage = too_near & (rng.random(z.shape) < 0.15)
    depth_mm[too_near] = 0.0
    depth_mm[garbage] = rng.uniform(400.0, 3000.0, garbage.sum())
    bad = occluded | (m < 0) | (rng.random(z.shape) < holes) | ~np.isfinite(z)
    bad |= edge & (rng.random(z.shape) < 0.3)  # left-right check failures at edges
    blot = _smooth_noise(rng, z.shape, 14)
    if texture_holes > 0:
        bad |= blot > np.quantile(blot, 1.0 - texture_holes)
    depth_mm[bad] = 0.0
    return np.clip(np.round(depth_mm), 0, 65535).astype(np.uint16)


def frame(palms: list[Palm], rng: np.random.Generator, **kwargs) -> np.ndarray:
    """One synthetic stereo depth frame (uint16 mm, 400 × 640) of the scene with these hands."""
    scene = {k: kwargs.pop(k) for k in ("body", "wall", "body_z") if k in kwargs}
    return stereo_depth(render_truth(palms, **scene), rng, **kwargs)


def wave_path(t: np.ndarray) -> np.ndarray:
    """The recording's hand path, metres (N, 3): a figure of eight in front of the torso."""
    t = np.asarray(t, dtype=np.float64)
    x = 0.18 * np.sin(2 * np.pi * 0.35 * t) + 0.05
    y = -0.02 + 0.10 * np.sin(2 * np.pi * 0.7 * t)
    z = 0.78 + 0.15 * np.sin(2 * np.pi * 0.25 * t + 1.0)
    return np.stack([x, y, z], axis=-1)
