"""Export a take to the formats animators use, chosen by the output file's suffix.

>>> from puppet.takes import Take
>>> from puppet.export import export
>>> export(Take.load("jump.take.jsonl"), "jump.glb", fps=60)   # doctest: +SKIP

Every writer computes the poses *now*, from the take's handle trajectory and the
rig given (default: the rig the take was recorded with, with its key changes
replayed), so editing keys and exporting again changes the animation without
performing again. Outputs are written atomically: a failed export never leaves a
half-written file in place of a good one.
"""

from __future__ import annotations

import contextlib
import numbers
from collections.abc import Callable
from pathlib import Path

from ..errors import PuppetError

#: suffix → (module, description). The module has ``write(frames, path, progress=None)``.
WRITERS: dict[str, tuple[str, str]] = {
    ".bvh": ("bvh", "BVH motion capture (Blender, Maya, MotionBuilder)"),
    ".glb": ("gltf", "glTF 2.0 binary, meshes + animation"),
    ".gltf": ("gltf", "glTF 2.0 JSON with the data embedded"),
    ".vrma": ("vrma", "VRM Animation 1.0: humanoid bone motion for any VRM avatar"),
    ".csv": ("csv", "handle trajectory and per-joint values, one row per frame"),
    ".mp4": ("video", "H.264 video rendered off-screen"),
    ".gif": ("video", "animated GIF rendered off-screen"),
    ".png": ("plot", "plot of the handle path, keys and joint angles"),
}


def known_suffixes() -> list[str]:
    return list(WRITERS)


def writer_for(out_path) -> str:
    """The writer module name for ``out_path``; a clear error listing the known suffixes."""
    suffix = Path(out_path).suffix.lower()
    if suffix not in WRITERS:
        known = ", ".join(f"{s} ({d})" for s, (_, d) in WRITERS.items())
        what = f"suffix {suffix!r}" if suffix else "no suffix"
        raise PuppetError(f"{out_path}: cannot export to {what}; known: {known}")
    return WRITERS[suffix][0]


def export(take, out_path, fps: float = 30, rig=None, progress: Callable[[int, int], None] | None = None,
           **options) -> Path:
    """Write ``take`` to ``out_path`` in the format its suffix names.

    Parameters
    ----------
    take : puppet.takes.Take
    out_path : str or Path
        ``.bvh``, ``.glb``, ``.gltf``, ``.vrma``, ``.csv``, ``.mp4``, ``.gif`` or ``.png``.
    fps : float
        Frames per second of the output (the trajectory is resampled; device gaps hold).
    rig : puppet.Rig, optional
        Evaluate the poses with this rig instead of the take's own.
    progress : callable, optional
        ``progress(done, total)`` while working (a :class:`puppet.progress.Progress`).
    **options
        Passed to the writer: ``poses`` (a batch Pose, one per frame of
        ``take.frame_times(fps)``, to export poses computed elsewhere instead of
        evaluating the rig; every format but ``.png``), ``width``/``height``/
        ``samples``/``camera``/``poster`` (video), ``detail`` (glTF mesh segments).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    PuppetError
        Unknown suffix (the message lists the known ones), a take with fewer than two
        samples, an unwritable output.
    """
    import importlib

    out_path = Path(out_path)
    name = writer_for(out_path)
    module = importlib.import_module(f".{name}", __name__)
    check_export(take, out_path, fps, samples=1 if name == "plot" else 2)
    module.write(take, out_path, fps=fps, rig=rig, progress=progress, **options)
    return out_path


def check_export(take, out_path: Path, fps: float, samples: int = 2) -> None:
    """Raise :class:`PuppetError` before writing: ``take`` (a Take or SceneTake) has fewer than ``samples``
    samples, ``fps`` is not a number > 0 and ≤ 1000, or ``out_path``'s folder does not exist."""
    take.require_samples(samples, "plot" if samples == 1 else f"export {out_path.name}")
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not 0 < fps <= 1000:
        raise PuppetError(f"--fps must be > 0 and ≤ 1000 frames per second, got {fps}")
    parent = out_path.absolute().parent
    if not parent.is_dir():
        raise PuppetError(f"{out_path}: folder {parent} does not exist")


def take_name(take) -> str:
    """The name an export gives a take's animation: its file's name up to the first dot (``take`` in memory)."""
    return take.path.name.split(".")[0] if take.path else "take"


@contextlib.contextmanager
def atomic_output(path):
    """Yield a temporary path beside ``path`` (same suffix); on success it replaces ``path``.

    :func:`puppet.atomic.atomic_path` with disk errors as one-line :class:`PuppetError`:
    on any error the temporary file is removed and ``path`` is left as it was.
    """
    from ..atomic import atomic_path

    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            yield tmp
    except OSError as err:
        raise PuppetError(f"{path}: cannot write: {err.strerror or err}") from None
