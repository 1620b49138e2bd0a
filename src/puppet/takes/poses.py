"""A take's poses, computed now from its handle trajectory (nothing posed is stored).

By default the take's embedded rig is used with every key and setting change made
during the take replayed where it happened; a walking take (``meta.walk``) is
evaluated with the key set of the foot then in stance (its ``stance`` events) and
placed on the ground by its placements. Given a rig, every sample is evaluated with
that rig instead (keys edited after recording: export again, no new performance).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike

from ..engine.mirror import walking_rigs
from ..engine.placement import place_root
from ..engine.skeleton import Pose
from ..errors import FileFormatError, PuppetError
from .format import RIG_EVENTS, RIG_SETTINGS, Event, pose_from_json

if TYPE_CHECKING:
    from ..engine.rig import Rig
    from .take import Take

#: Poses evaluated per batch (bounds the memory of the kernel's scratch arrays).
CHUNK = 4096


def embedded_rig(take: Take) -> Rig:
    """A new copy of the rig the take was recorded against (its header's)."""
    from ..engine.rig import Rig

    return Rig.from_dict(take.header["rig"], f"{take.source}:1: rig")


def final_rig(take: Take) -> Rig:
    """The embedded rig with every key/setting change made during the take applied."""
    rig = embedded_rig(take)
    for i, e in enumerate(take.events):
        if e.kind in RIG_EVENTS:
            apply_event(rig, e, i, take.source)
    return rig


def apply_event(rig: Rig, e: Event, i: int, source: object) -> None:
    """Apply one rig-changing event to ``rig``; errors name the event's position in the take."""
    where = f"events[{i}] ({e.kind} at t={e.t:g})"
    d = e.data
    try:
        if e.kind == "key_set":
            pose = pose_from_json(d.get("pose"), len(rig.skeleton), source, f"{where}.pose")
            want = d.get("index")
            # A new key goes where it was in the performer's key list (a key replaced in
            # the middle of the list is recorded as removed + set at its index), so later
            # events' indices name the same keys.
            at = want if isinstance(want, int) and not isinstance(want, bool) and 0 <= want <= len(rig) else None
            rig.set_key(np.asarray(d["position"], dtype=np.float64), pose, index=at)
        elif e.kind == "key_removed":
            rig.remove_key(int(d["index"]))
        elif e.kind == "key_moved":
            rig.move_key(int(d["index"]), np.asarray(d["position"], dtype=np.float64))
        elif e.kind == "settings":
            for name in RIG_SETTINGS:
                if name in d:
                    setattr(rig, name, d[name])
    except FileFormatError:
        raise
    except PuppetError as err:
        raise FileFormatError(source, str(err), where) from None
    except (KeyError, IndexError, TypeError, ValueError) as err:
        raise FileFormatError(source, f"cannot apply this event: {err}", where) from None


def stance_sides(take: Take, times: ArrayLike | None = None) -> np.ndarray:
    """Walking: which foot's key set drives each sample (or each of ``times``), shape (n,).

    0 = the rig's own (first) foot, 1 = the mirrored set, from the ``stance`` events
    (:func:`puppet.walk.walk_take`); all 0 for a take without them.
    """
    bounds_of: Callable[[Event], int]
    if times is None:
        n, bounds_of = len(take), _sample_index
    else:
        at = np.asarray(times, dtype=np.float64)
        n, bounds_of = len(at), _searcher(at)
    side = np.zeros(n, dtype=np.int64)
    for e in take.events:
        if e.kind == "stance":
            side[min(max(bounds_of(e), 0), n):] = 1 if e.data.get("mirror") else 0
    return side


def walk_feet(take: Take) -> tuple[str, str] | None:
    """The two feet of a walking take (``meta.walk.feet``), or None for a take that does not walk."""
    walk_meta = (take.header.get("meta") or {}).get("walk")
    if walk_meta is None:
        return None
    return cast("tuple[str, str]", tuple(walk_meta.get("feet", ("l_ankle", "r_ankle"))))


def evaluate(take: Take, rig: Rig | None = None, fps: float | None = None,
             progress: Callable[[int, int], object] | None = None, out: Pose | None = None) -> Pose:
    """The performed animation: :meth:`puppet.takes.Take.poses` (see there; ``out`` is filled and returned)."""
    if len(take) == 0:
        raise PuppetError(f"{take.source}: the take has no samples")
    bounds_of: Callable[[Event], int]
    if fps is None:
        times, handles, placements = take.times, take.handles, take.placements
        bounds_of = _sample_index
    else:
        times = take.frame_times(fps)
        handles, placements = take.sample_at(times)
        bounds_of = _searcher(times)

    n = len(times)
    feet = walk_feet(take)
    if feet is not None:
        walk_root, walk_rotations = _walk_poses(take, rig, feet, handles, None if fps is None else times, n)
        if progress is not None:
            progress(n, n)
        return _into(_placed(walk_root, walk_rotations, placements), out)
    segments: list[tuple[Rig, int, int]]
    if rig is not None:
        segments = [(rig, 0, n)]
    else:
        # Split at each rig change; each stretch is evaluated with the rig as it was then.
        segments, cur, start = [], embedded_rig(take), 0
        for i, e in enumerate(take.events):
            if e.kind not in RIG_EVENTS:
                continue
            b = min(max(bounds_of(e), start), n)
            if b > start:
                segments.append((cur, start, b))
                cur = cur.copy()
                start = b
            apply_event(cur, e, i, take.source)
        segments.append((cur, start, n))

    m = len(segments[0][0].skeleton)
    if out is None:
        root, rotations = np.empty((n, 3)), np.empty((n, m, 3, 3))
    else:
        root, rotations = out.root, out.rotations
        if root.shape != (n, 3) or rotations.shape != (n, m, 3, 3):
            raise ValueError(f"out: must be a Pose of {n} poses of {m} joints")
    done = 0
    for seg_rig, a, b in segments:
        for c in range(a, b, CHUNK):
            d = min(c + CHUNK, b)
            # Written in place: rows c..d of C-contiguous arrays are C-contiguous themselves.
            seg_rig.poses_at(handles[c:d], out=Pose(root[c:d], rotations[c:d], copy=False))
            done += d - c
            if progress is not None:
                progress(done, n)
    if placements is None:
        return Pose(root, rotations, copy=False) if out is None else out
    return _into(_placed(root, rotations, placements), out)


def _into(pose: Pose, out: Pose | None) -> Pose:
    """``pose``, or ``out`` filled with it."""
    if out is None:
        return pose
    if out.root.shape != pose.root.shape or out.rotations.shape != pose.rotations.shape:
        raise ValueError(f"out: must be a Pose of {len(pose)} poses of {pose.rotations.shape[1]} joints")
    if out.root is not pose.root:
        out.root[...] = pose.root
    if out.rotations is not pose.rotations:
        out.rotations[...] = pose.rotations
    return out


def _walk_poses(take: Take, rig: Rig | None, feet: tuple[str, str], handles: np.ndarray, times: np.ndarray | None,
                n: int) -> tuple[np.ndarray, np.ndarray]:
    """Local poses of a walk take: each frame uses the key set of the foot then in stance.

    A ``stance`` event (written by :func:`puppet.walk.walk_take` and live walking)
    hands the planted handle to the other foot; ``mirror`` says the mirrored key set
    drives what follows.
    """
    base = rig if rig is not None else embedded_rig(take)
    return stance_poses(walking_rigs(base, feet), handles, stance_sides(take, times))


def stance_poses(rigs: tuple[Rig, Rig], handles: np.ndarray, side: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(root (N, 3), rotations (N, m, 3, 3)) of handles (N, 3), each by the key set ``rigs[side[i]]``.

    One batch per key set: the rig's own (0) and the mirrored one (1).
    """
    n, m = len(handles), len(rigs[0].skeleton)
    root = np.empty((n, 3))
    rotations = np.empty((n, m, 3, 3))
    for s in (0, 1):
        idx = np.flatnonzero(side == s)
        if len(idx):
            pose = rigs[s].poses_at(handles[idx])
            root[idx] = pose.root
            rotations[idx] = pose.rotations
    return root, rotations


def _sample_index(e: Event) -> int:
    """Where event ``e`` falls among the take's own samples."""
    return e.sample_index


def _searcher(times: np.ndarray) -> Callable[[Event], int]:
    """Where an event falls among ``times`` (frame times, seconds)."""
    def bound(e: Event) -> int:
        return int(np.searchsorted(times, e.t, side="left"))
    return bound


def _placed(root: np.ndarray, rotations: np.ndarray, placements: np.ndarray | None) -> Pose:
    """Character-frame poses placed on the ground by the take's placements (if any)."""
    if placements is not None:
        root, rotations = place_root(placements, root, rotations)
    return Pose(root, rotations, copy=False)  # made here, tens of megabytes for a take
