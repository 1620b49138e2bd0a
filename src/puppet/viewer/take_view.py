"""The whole take under the rig as it is now: ghosts along the path and joint-angle curves.

Editing keys after a performance is what takes are for. While a key is dragged the
rig changes every frame; :class:`TakeView` then re-evaluates every sample of the
take's handle path with the changed rig (one batched :meth:`puppet.Rig.poses_at`: a
10-minute take at 120 Hz is 72,000 poses) and keeps what the viewer shows of it.

A layered rig is evaluated as the exporters evaluate it, by the one batched composition
(:meth:`puppet.layers.LayeredRig.poses_at`): a layered take's every layer along its own
track, through the very call the exporters make (:meth:`puppet.takes.Take.poses` at the
fastest track's rate, :meth:`TakeView.update_take`); a handle path alone (the viewer's
own recording) drives the layer it was recorded for while the others hold. What is kept:

- ghosts: the character's bones at a few frames spread along the take, drawn as lines
  by the renderer (:attr:`puppet.viewer.scene.Scene.ghosts`);
- curves: every joint's rotation away from rest (degrees, as ``puppet plot`` draws
  them) at every sample, and the same from before the drag began, so the edit's effect
  on the whole take shows against what it was (:func:`draw_panel`).

The view has no GL and no imgui of its own state: the editor updates it once per frame
(:meth:`puppet.viewer.editor.Editor.update`), the scene carries the ghosts, and the
panel draws the curves.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ..engine import rotation
from ..errors import PuppetError
from .background import Job, LatestWins, run_here

if TYPE_CHECKING:
    from ..engine.skeleton import Pose
    from ..layers import LayeredRig
    from ..takes import Take

#: Ghost frames spread along the take (first and last included).
GHOST_COUNT = 5
GHOST_COLOR = (0.22, 0.42, 0.95)    # blue: unlike the pink handle/path and the yellow keys
CURVE_COLOR = (0.22, 0.42, 0.95, 1.0)
BEFORE_COLOR = (0.55, 0.55, 0.6, 1.0)
NOW_MARK_COLOR = (1.0, 0.36, 0.68, 1.0)
UPDATING_COLOR = (0.95, 0.75, 0.3, 1.0)  # amber: what is shown is being brought up to date
#: Points a curve is drawn with (the take is resampled to this many columns).
CURVE_POINTS = 400
#: The fastest frame rate a layered take is evaluated at (the exporters' own limit).
MAX_RATE = 1000.0


def take_rate(take: Take) -> float:
    """The rate (Hz) a layered take is evaluated at: its fastest track's median sample rate.

    Tracks of different devices are sampled at different moments; evaluating at every
    track's samples merged would multiply the work by the number of tracks for no
    more detail than the fastest device recorded. At most :data:`MAX_RATE`.
    """
    rates = []
    for tr in take.tracks or ():
        dt = np.diff(tr.times)
        dt = dt[dt > 0]
        if dt.size:
            rates.append(1.0 / float(np.median(dt)))
    return min(max(rates), MAX_RATE) if rates else 0.0


def ghost_frames(n: int, count: int = GHOST_COUNT) -> np.ndarray:
    """Indices of ``count`` samples spread evenly over n (first and last included)."""
    if n <= 0 or count <= 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.round(np.linspace(0, n - 1, min(count, n))).astype(np.int64))


def bone_segments(parents, worlds: np.ndarray) -> np.ndarray:
    """Line segments (2k, 3) from every joint to its parent, for worlds (g, m, 4, 4)."""
    parents = np.asarray(parents)
    child = np.flatnonzero(parents >= 0)
    if len(child) == 0 or len(worlds) == 0:
        return np.zeros((0, 3))
    heads = worlds[:, child][..., :3, 3]
    tails = worlds[:, parents[child]][..., :3, 3]
    return np.stack([tails, heads], axis=2).reshape(-1, 3)


class TakeView:
    """The take evaluated with the current rig, redone whenever the rig or the take changes.

    Parameters
    ----------
    ghosts : int
        How many ghost frames to keep (:data:`GHOST_COUNT`).

    Attributes
    ----------
    angles : ndarray (N, m) or None
        Every joint's rotation from rest (degrees) at every sample (a layered take: every
        frame at :func:`take_rate`), with the rig now.
    before : ndarray (N, m) or None
        The same when the current drag began (None when no key is being dragged).
    ghosts : ndarray (g, m, 4, 4) or None
        World transforms at :attr:`frames`.
    frames : ndarray (g,) of int
        The samples the ghosts show.
    distorted : tuple of str
        Joints whose orthonormalization did not converge somewhere in the take.
    problem : str
        Why a layered take cannot be shown with the rig now (a layer without a track), else "".
    layers : tuple of str
        A layered take's layers heard (composited), else ().
    rate : float
        The rate (Hz) a layered take was evaluated at (:func:`take_rate`), else 0.
    seconds : float
        Wall time of the last re-evaluation (the batch, the angles and the ghosts).
    cpu_seconds : float
        CPU time of the same, every thread (what it costs the machine).
    """

    def __init__(self, ghosts: int = GHOST_COUNT):
        self.count = int(ghosts)
        self.angles: np.ndarray | None = None
        self.before: np.ndarray | None = None
        self.ghosts: np.ndarray | None = None
        self.frames = np.zeros(0, dtype=np.int64)
        self.distorted: tuple = ()
        self.problem = ""
        self.layers: tuple[str, ...] = ()
        self.rate = 0.0
        self.seconds = 0.0
        self.cpu_seconds = 0.0
        self.evaluations = 0
        self._rate: tuple | None = None  # (take, its length, take_rate(take))
        # Scheduling: every state asked for (rig revision, path or take) gets a number; the
        # view shows the newest result, never an older one after a newer one.
        self._wanted: tuple | None = None  # the newest state asked for (None: nothing to show)
        self._wanted_seq = 0
        self._shown_seq = 0
        self._worker: LatestWins | None = None
        self._holding = False

    # -- scheduling -----------------------------------------------------------------------
    def start(self, on_result: Callable[[], object] | None = None) -> None:
        """Evaluate on a background thread from now on (the window does; see :attr:`updating`).

        :meth:`update` and :meth:`update_take` then only snapshot the rig (a copy, µs) and
        hand the evaluation to the thread; the newest state wins over one still waiting, and
        each call shows the newest finished result. ``on_result`` is called on that thread
        whenever a result is ready (e.g. to wake a window that sleeps until an event).
        """
        if self._worker is None:
            self._worker = LatestWins("puppet-take-view", on_result)

    def close(self) -> None:
        """Stop the background thread (the evaluation running ends at its next stage) and join it."""
        worker, self._worker = self._worker, None
        if worker is not None:
            worker.close()

    @property
    def background(self) -> bool:
        """Evaluations run on the background thread (:meth:`start`)."""
        return self._worker is not None

    @property
    def thread_alive(self) -> bool:
        return self._worker is not None and self._worker.alive

    @property
    def updating(self) -> bool:
        """The rig or the take changed and its evaluation has not finished: what is shown is older."""
        return self._shown_seq < self._wanted_seq

    @property
    def ready(self) -> bool:
        """A finished evaluation waits to be shown (by the next :meth:`update` / :meth:`update_take`)."""
        return self._worker is not None and self._worker.ready

    def settle(self, timeout: float | None = None) -> bool:
        """Wait for the background evaluation of the newest state and show it; True when up to date."""
        if self._worker is not None:
            self._worker.wait(timeout)
            self._collect()
        return not self.updating

    def _request(self, seen: tuple, job: Callable[[Job], object]) -> bool:
        """Ask for state ``seen`` to be evaluated by ``job``; True if a newer evaluation is shown now."""
        self._wanted = seen
        self._wanted_seq += 1
        if self._worker is None:
            return self._adopt_all(run_here(self._wanted_seq, job))
        self._worker.submit(self._wanted_seq, job)
        return self._collect()

    def _collect(self) -> bool:
        """Show the newest result the background thread finished, if any; True if it was an evaluation."""
        return self._worker is not None and self._adopt_all(self._worker.results())

    def _adopt_all(self, results: list[tuple[int, Any]]) -> bool:
        changed = False
        for seq, shown in results:
            if isinstance(shown, BaseException):
                raise shown  # a failure on the background thread is this thread's
            if seq > self._shown_seq:  # an older state's result never replaces a newer one's
                self._adopt(shown)
                self._shown_seq = seq
                changed = shown.angles is not None
        return changed

    def _adopt(self, shown: TakeView) -> None:
        """Show what ``shown`` (a view filled by a job, :meth:`_show`) holds."""
        self.angles, self.ghosts, self.frames = shown.angles, shown.ghosts, shown.frames
        self.distorted, self.problem = shown.distorted, shown.problem
        self.layers, self.rate = shown.layers, shown.rate
        self.seconds, self.cpu_seconds = shown.seconds, shown.cpu_seconds
        if shown.angles is not None:
            self.evaluations += 1
        if self.before is None and self._holding and self.angles is not None:
            self.before = self.angles  # the drag began before anything was shown

    # -- what is shown --------------------------------------------------------------------
    @property
    def samples(self) -> int:
        return 0 if self.angles is None else len(self.angles)

    def clear(self) -> None:
        self.angles = self.before = self.ghosts = None
        self.frames = np.zeros(0, dtype=np.int64)
        self.distorted = ()
        self.problem = ""
        self.layers = ()
        self.rate = 0.0
        if self._wanted is not None:
            # Nothing to show from now: a result still being evaluated must not appear.
            self._wanted = None
            self._wanted_seq += 1
            self._shown_seq = self._wanted_seq
            if self._worker is not None:
                self._worker.supersede(self._wanted_seq)

    def _hold(self, holding: bool) -> None:
        self._holding = holding
        if holding and self.before is None and self.angles is not None:
            self.before = self.angles
        elif not holding:
            self.before = None

    def _nothing(self) -> bool:
        before = self.before
        self.clear()
        self.before = before
        return False

    def update(self, rig, path, holding: bool = False, *, layer: str | None = None,
               held: Mapping[str, np.ndarray] | None = None) -> bool:
        """Re-evaluate if the rig or the path changed since last time; True if what is shown changed.

        ``path`` (N, 3) is the take's handle path (metres, the rig's frame). While
        ``holding`` (a key is being dragged), :attr:`before` keeps the curves from when
        it began. ``rig`` is a :class:`puppet.Rig`, or a :class:`puppet.layers.LayeredRig`
        whose layer ``layer`` (name) follows ``path`` while every other layer holds its
        handle in ``held`` (name → (3,) metres). On the background thread (:meth:`start`)
        the evaluation of a change is handed on and an earlier finished one may be shown.
        """
        from ..layers import LayeredRig

        self._hold(holding)
        path = np.asarray(path, dtype=np.float64).reshape(-1, 3)
        layered = isinstance(rig, LayeredRig)
        keys = sum(len(x.rig) for x in rig.active()) if layered else len(rig)
        if len(path) < 2 or keys == 0:
            return self._nothing()
        others = dict(held or {})
        if layered:
            state = (rig.revision, layer, tuple((k, np.asarray(v).tobytes()) for k, v in sorted(others.items())))
        else:
            state = rig.revision
        seen = (id(rig), state, len(path), path[0].tobytes(), path[-1].tobytes())
        if seen == self._wanted:
            return self._collect()
        # The job's own copies: the GUI thread goes on editing the rig (and a recorder the path).
        return self._request(seen, _path_job(rig.copy(), path.copy(), layer, others, self.count))

    def update_take(self, rig: LayeredRig, take: Take, holding: bool = False) -> bool:
        """A layered take: every layer of ``rig`` along its own track of ``take``; True if what is shown changed.

        The poses are :meth:`puppet.takes.Take.poses` with ``rig`` at :func:`take_rate`,
        the call the exporters make (so the view is what BVH, glTF and CSV would hold).
        A layer without a track in the take shows nothing and sets :attr:`problem`.
        """
        self._hold(holding)
        if self._rate is None or self._rate[0] is not take or self._rate[1] != len(take):
            self._rate = (take, len(take), take_rate(take))  # once per take, not once per frame
        rate = self._rate[2]
        if take.tracks is None or len(take) < 2 or rate <= 0 or not any(len(x.rig) for x in rig.active()):
            return self._nothing()
        seen = (id(rig), rig.revision, id(take), len(take), rate)
        if seen == self._wanted:
            return self._collect()
        return self._request(seen, _take_job(rig.copy(), take, rate, self.count))

    def _show(self, raw: Pose, rig, t0: float, c0: float) -> None:
        """Keep the angles and ghosts of ``raw`` (the batch just evaluated)."""
        from ..layers import LayeredRig

        if isinstance(rig, LayeredRig):
            names = {j for x in rig.active() for j in x.rig.unconverged}
            self.distorted = tuple(j for j in rig.skeleton.joints if j in names)
        else:
            self.distorted = rig.unconverged
        # The pose every display and export shows (true rotations; see Pose.exact_rotations).
        poses = raw.exact_rotations()
        self.angles = np.degrees(rotation.angle_of(poses.rotations))
        self.frames = ghost_frames(len(self.angles), self.count)
        self.ghosts = rig.skeleton.world(poses[self.frames])
        self.problem = ""
        self.layers, self.rate = (), 0.0  # a layered take's, set by update_take
        self.seconds = time.perf_counter() - t0
        self.cpu_seconds = time.process_time() - c0
        self.evaluations += 1

    def busiest_joint(self) -> int:
        """The joint whose angle varies most over the take (what to plot when none is selected)."""
        if self.angles is None or not self.angles.size:
            return 0
        return int(np.argmax(self.angles.max(axis=0) - self.angles.min(axis=0)))


def _path_job(rig, path: np.ndarray, layer: str | None, held: dict, count: int) -> Callable[[Job], None]:
    """The evaluation of :meth:`TakeView.update` on its own copies (any thread)."""
    from ..layers import LayeredRig

    def run(job: Job) -> None:
        t0, c0 = time.perf_counter(), time.process_time()
        if isinstance(rig, LayeredRig):
            n = len(path)
            handles = {x.name: (path if x.name == layer else np.tile(
                np.asarray(held.get(x.name, path[0]), dtype=np.float64).reshape(1, 3), (n, 1)))
                for x in rig.layers}
            raw = rig.poses_at(handles)
        else:
            raw = rig.poses_at(path)
        if job.superseded():
            return  # a newer state came while the batch ran: its job is next
        shown = TakeView(count)
        shown._show(raw, rig, t0, c0)
        job.publish(shown)

    return run


def _take_job(rig: LayeredRig, take: Take, rate: float, count: int) -> Callable[[Job], None]:
    """The evaluation of :meth:`TakeView.update_take` on its own copy of the rig (any thread)."""

    def run(job: Job) -> None:
        t0, c0 = time.perf_counter(), time.process_time()
        shown = TakeView(count)
        try:
            raw = take.poses(rig=rig, fps=rate)
        except PuppetError as err:
            shown.problem = str(err)
            job.publish(shown)
            return
        if job.superseded():
            return
        shown._show(raw, rig, t0, c0)
        shown.layers = tuple(x.name for x in rig.active())
        shown.rate = rate
        job.publish(shown)

    return run


def curve_points(values: np.ndarray, lo: float, hi: float, x0: float, y0: float, width: float,
                 height: float, points: int = CURVE_POINTS) -> list[tuple[float, float]]:
    """Screen points of a curve: ``values`` resampled to ``points`` columns over the box.

    The box's top-left is (x0, y0) (screen y grows downwards); ``lo``..``hi`` maps to
    the bottom..top edge.
    """
    values = np.asarray(values, dtype=np.float64)
    if len(values) == 0:
        return []
    cols = min(points, len(values))
    at = np.linspace(0, len(values) - 1, cols)
    v = np.interp(at, np.arange(len(values)), values)
    span = hi - lo if hi > lo else 1.0
    xs = x0 + np.linspace(0.0, width, cols)
    ys = y0 + height * (1.0 - (v - lo) / span)
    return list(zip(xs.tolist(), ys.tolist()))


def draw_panel(imgui, editor, width: float, rects: dict | None = None) -> None:
    """The panel's "Whole take" section: the evaluation time and one joint's curve.

    Draws the selected joint's (else the busiest joint's) rotation from rest over the
    whole take with the rig now, the curve from before the drag in grey, and the
    playback time as a pink line. ``rects`` receives the plot's screen rectangle
    (``"take curve"``) for tests, or ``"take problem"`` when a layered take cannot be shown
    (:attr:`TakeView.problem`, drawn in red instead), and ``"take updating"`` while the
    view is being brought up to date (:attr:`TakeView.updating`).
    """
    view = editor.take_view
    dim = (0.55, 0.55, 0.6, 1.0)
    if view.angles is None:
        if view.updating:
            imgui.separator_text("Whole take")
            imgui.text_colored(UPDATING_COLOR, "evaluating the whole take...")
            if rects is not None:
                mn, mx = imgui.get_item_rect_min(), imgui.get_item_rect_max()
                rects["take updating"] = (mn.x, mn.y, mx.x, mx.y)
        elif view.problem:
            imgui.separator_text("Whole take")
            imgui.push_text_wrap_pos(imgui.get_cursor_pos_x() + width)
            imgui.text_colored((0.95, 0.3, 0.25, 1.0), view.problem)
            imgui.pop_text_wrap_pos()
            if rects is not None:
                mn, mx = imgui.get_item_rect_min(), imgui.get_item_rect_max()
                rects["take problem"] = (mn.x, mn.y, mx.x, mx.y)
        return
    sk = editor.skeleton
    imgui.separator_text("Whole take")
    imgui.text_colored(dim, f"{view.samples:,} poses re-evaluated in {view.seconds * 1e3:.1f} ms")
    if view.updating:
        # The evaluation runs beside the window (TakeView.start): say that what is shown is older.
        imgui.text_colored(UPDATING_COLOR, "updating to the rig now... (shown: the last finished)")
        if rects is not None:
            mn, mx = imgui.get_item_rect_min(), imgui.get_item_rect_max()
            rects["take updating"] = (mn.x, mn.y, mx.x, mx.y)
    if view.layers:
        imgui.text_colored(dim, f"{len(view.layers)} layers composited at {view.rate:.0f} Hz, "
                                "as the exports are")
    if view.distorted:
        imgui.text_colored((0.95, 0.3, 0.25, 1.0), "distorted somewhere: " + ", ".join(view.distorted))
    j = editor.selected_joint if editor.selected_joint is not None else view.busiest_joint()
    curves = [view.angles[:, j]] + ([view.before[:, j]] if view.before is not None else [])
    lo = min(float(c.min()) for c in curves)
    hi = max(float(c.max()) for c in curves)
    pad = max(0.05 * (hi - lo), 0.5)
    lo, hi = lo - pad, hi + pad
    imgui.text(f"{sk.joints[j]}: rotation from rest, {lo:.0f}..{hi:.0f}°"
               + ("   (grey: before the drag)" if view.before is not None else ""))
    height = 70.0
    pos = imgui.get_cursor_screen_pos()
    x0, y0 = float(pos.x), float(pos.y)
    draw = imgui.get_window_draw_list()
    color = imgui.get_color_u32
    draw.add_rect((x0, y0), (x0 + width, y0 + height), color(dim))

    def polyline(values, rgba, thickness):
        pts = [imgui.ImVec2(x, y) for x, y in curve_points(values, lo, hi, x0, y0, width, height)]
        draw.add_polyline(pts, color(rgba), thickness, 0)

    if view.before is not None:
        polyline(view.before[:, j], BEFORE_COLOR, 1.5)
    polyline(view.angles[:, j], CURVE_COLOR, 2.0)
    pb = editor.playback
    if pb.duration > 0:
        x = x0 + width * min(max(pb.time / pb.duration, 0.0), 1.0)
        draw.add_line((x, y0), (x, y0 + height), color(NOW_MARK_COLOR), 1.5)
    imgui.dummy((width, height))
    if rects is not None:
        rects["take curve"] = (x0, y0, x0 + width, y0 + height)
