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

A whole take takes longer than a frame (72,000 samples: about 0.4 s of CPU), so the
window evaluates it on a thread of its own (:meth:`TakeView.start`,
:class:`puppet.viewer.background.LatestWins`): each change of the rig hands that thread
a copy of the rig; a state still waiting is replaced by a newer one, and what is shown is
the newest finished result, never an older one after a newer. For a long take the
thread first evaluates a **preview** — only the samples the panel's curve is drawn
through and the ghosts' frames (:func:`preview_samples`, about 800 poses), which draws
the very curve and ghosts of the whole take — so the view follows a dragged key every
frame; the whole take (its range, the joints distorted anywhere) follows once the rig
has rested for :data:`REST` seconds. Without :meth:`TakeView.start` (tests, scripts,
``puppet bench``) every update evaluates the whole take at once.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ..engine.scratch import Scratch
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
#: Takes longer than this (samples) get a preview first on the background thread: the
#: samples the curve is drawn through and the ghosts' frames (:func:`preview_samples`).
PREVIEW_MIN = 4 * 2 * CURVE_POINTS
#: After a preview, the whole take is evaluated once the rig has not changed for this
#: long (seconds): while a key is dragged the rig changes every frame, and a whole take
#: begun then would take the window's CPU for nothing (the next frame supersedes it).
REST = 0.25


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


def preview_samples(n: int, points: int = CURVE_POINTS) -> np.ndarray:
    """The samples (sorted indices) a curve of a take of n samples is drawn through: a preview's.

    :func:`curve_points` draws ``points`` columns, each interpolated between the two
    samples either side of it; evaluating just those gives the very curve the whole
    take draws (its range and the joints "distorted somewhere" can differ: they are
    the whole take's).
    """
    cols = np.linspace(0, n - 1, min(points, n))
    return np.unique(np.concatenate([np.floor(cols), np.ceil(cols)]).astype(np.int64))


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
    at : ndarray (k,) of int or None
        A preview's samples: row i of :attr:`angles` is sample ``at[i]`` of the take's
        :attr:`total` (None: every sample, the whole take evaluated).
    total : int
        The take's samples (a layered take: frames at :attr:`rate`).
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
        self.at: np.ndarray | None = None
        self.before_at: np.ndarray | None = None  # :attr:`at` of :attr:`before`
        self.total = 0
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
        self._shown = (0, FULL)  # (seq, PREVIEW or FULL) of what is shown
        self._worker: LatestWins | None = None
        self._holding = False
        # The whole take's poses are evaluated into the same arrays at every redraw (a take's
        # are tens of megabytes: fresh ones cost as much again in page faults); one job at a time.
        self._scratch = Scratch()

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
        self._scratch = Scratch()  # the take's arrays go; the next evaluations get their own
        if worker is not None:
            worker.close()
            if self.updating:
                self._wanted = None  # its result will not come: the next update evaluates it again, at once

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
        return self._shown < (self._wanted_seq, FULL)

    @property
    def preview(self) -> bool:
        """What is shown is a preview (:attr:`at`): the whole take follows when the rig rests."""
        return self.at is not None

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
            return self._adopt_all(run_here(self._wanted_seq, job))  # no preview: the whole take now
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
            key = (seq, PREVIEW if shown.preview else FULL)
            if key > self._shown:  # an older state's result never replaces a newer one's
                self._adopt(shown)
                self._shown = key
                changed = shown.angles is not None
        return changed

    def _adopt(self, shown: TakeView) -> None:
        """Show what ``shown`` (a view filled by a job, :meth:`_show`) holds."""
        self.angles, self.ghosts, self.frames = shown.angles, shown.ghosts, shown.frames
        self.at, self.total = shown.at, shown.total
        self.distorted, self.problem = shown.distorted, shown.problem
        self.layers, self.rate = shown.layers, shown.rate
        self.seconds, self.cpu_seconds = shown.seconds, shown.cpu_seconds
        if shown.angles is not None:
            self.evaluations += 1
        if self.before is None and self._holding and self.angles is not None:
            self.before, self.before_at = self.angles, self.at  # the drag began before anything was shown

    # -- what is shown --------------------------------------------------------------------
    @property
    def samples(self) -> int:
        return 0 if self.angles is None else len(self.angles)

    def clear(self) -> None:
        self.angles = self.before = self.ghosts = self.at = self.before_at = None
        self._scratch = Scratch()  # nothing to evaluate: its arrays go (an evaluation still running keeps its own)
        self.total = 0
        self.frames = np.zeros(0, dtype=np.int64)
        self.distorted = ()
        self.problem = ""
        self.layers = ()
        self.rate = 0.0
        if self._wanted is not None:
            # Nothing to show from now: a result still being evaluated must not appear.
            self._wanted = None
            self._wanted_seq += 1
            self._shown = (self._wanted_seq, FULL)
            if self._worker is not None:
                self._worker.supersede(self._wanted_seq)

    def _hold(self, holding: bool) -> None:
        self._holding = holding
        if holding and self.before is None and self.angles is not None:
            self.before, self.before_at = self.angles, self.at
        elif not holding:
            self.before = self.before_at = None

    def _nothing(self) -> bool:
        before, before_at = self.before, self.before_at
        self.clear()
        self.before, self.before_at = before, before_at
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
        job = _path_job(rig.copy(), path.copy(), layer, others, self.count, self.background, self._scratch)
        return self._request(seen, job)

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
        return self._request(seen, _take_job(rig.copy(), take, rate, self.count, self.background, self._scratch))

    def _show(self, raw: Pose, rig, t0: float, c0: float) -> None:
        """Keep the angles and ghosts of ``raw`` (the batch just evaluated)."""
        from ..layers import LayeredRig

        if isinstance(rig, LayeredRig):
            names = {j for x in rig.active() for j in x.rig.unconverged}
            self.distorted = tuple(j for j in rig.skeleton.joints if j in names)
        else:
            self.distorted = rig.unconverged
        # The pose every display and export shows (true rotations; see Pose.exact_rotations):
        # its angles in one pass that keeps no matrices (as puppet plot draws them), and the
        # true rotations themselves only at the ghost frames (each matrix is polished alone,
        # so they are those of the whole take's exact_rotations bit for bit).
        angles = raw.exact_angles()  # a new array: what is shown outlives the evaluation's scratch
        self.angles = np.degrees(angles, out=angles)
        self.frames = ghost_frames(len(self.angles), self.count)
        self.ghosts = rig.skeleton.world(raw[self.frames].exact_rotations())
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


PREVIEW, FULL = 0, 1  # the two results of one state, in the order they are shown


def _evaluate(evaluate: Callable[[np.ndarray | None], Pose], rig, n: int, count: int, job: Job,
              preview: bool, layers: tuple[str, ...] = (), rate: float = 0.0) -> None:
    """Evaluate a take of n samples for a view and publish it; ``evaluate(at)``: the raw poses at samples ``at``.

    ``at`` None is every sample. With ``preview`` and a long take, the preview's samples (:func:`preview_samples`)
    and the ghosts' frames are published first; then, once no newer state has come for
    :data:`REST` seconds, the whole take. ``layers`` and ``rate``: a
    layered take's (:attr:`TakeView.layers`, :attr:`TakeView.rate`).
    """
    if preview and n > PREVIEW_MIN:
        t0, c0 = time.perf_counter(), time.process_time()
        at, frames = preview_samples(n), ghost_frames(n, count)
        curve, ghosts = TakeView(count), TakeView(len(frames))
        curve._show(evaluate(at), rig, t0, c0)
        ghosts._show(evaluate(frames), rig, t0, c0)  # every one of its rows is a ghost
        curve.ghosts, curve.frames, curve.at, curve.total = ghosts.ghosts, frames, at, n
        curve.distorted = tuple(dict.fromkeys(curve.distorted + ghosts.distorted))
        curve.layers, curve.rate = layers, rate
        curve.seconds, curve.cpu_seconds = time.perf_counter() - t0, time.process_time() - c0
        job.publish(curve)
        if not job.rests(REST):
            return  # a newer state came: its preview is next
    t0, c0 = time.perf_counter(), time.process_time()
    raw = evaluate(None)
    if job.superseded():
        return  # a newer state came while the batch ran: its job is next
    shown = TakeView(count)
    shown._show(raw, rig, t0, c0)
    shown.total, shown.layers, shown.rate = n, layers, rate
    job.publish(shown)


def _path_job(rig, path: np.ndarray, layer: str | None, held: dict, count: int,
              preview: bool, scratch: Scratch | None = None) -> Callable[[Job], None]:
    """The evaluation of :meth:`TakeView.update` on its own copies (any thread); the whole take into ``scratch``
    (None: new arrays)."""
    from ..layers import LayeredRig

    def evaluate(at: np.ndarray | None) -> Pose:
        xs = path if at is None else path[at]
        n = len(xs)
        out, work = (None, None) if at is not None or scratch is None else \
            (scratch.pose("poses", n, len(rig.skeleton)), scratch)
        if isinstance(rig, LayeredRig):
            handles = {x.name: (xs if x.name == layer else np.tile(
                np.asarray(held.get(x.name, path[0]), dtype=np.float64).reshape(1, 3), (n, 1)))
                for x in rig.layers}
            return rig.poses_at(handles, out=out, work=work)
        return rig.poses_at(xs, out=out)

    return lambda job: _evaluate(evaluate, rig, len(path), count, job, preview)


def _take_job(rig: LayeredRig, take: Take, rate: float, count: int, preview: bool,
              scratch: Scratch | None = None) -> Callable[[Job], None]:
    """The evaluation of :meth:`TakeView.update_take` on its own copy of the rig (any thread); the whole take
    into ``scratch`` (None: new arrays)."""
    from ..takes import layered

    def run(job: Job) -> None:
        try:
            times = take.frame_times(rate)  # what take.poses(rig=rig, fps=rate) evaluates at

            def evaluate(at: np.ndarray | None) -> Pose:
                if at is None:  # the exporters' own call
                    out = None if scratch is None else scratch.pose("poses", len(times), len(rig.skeleton))
                    return take.poses(rig=rig, fps=rate, out=out, work=scratch)
                assert take.tracks is not None
                return layered.evaluate(rig, take.tracks, times[at])  # the same, at some of its frames

            _evaluate(evaluate, rig, len(times), count, job, preview, tuple(x.name for x in rig.active()), rate)
        except PuppetError as err:
            failed = TakeView(count)
            failed.problem = str(err)
            job.publish(failed)

    return run


def curve_points(values: np.ndarray, lo: float, hi: float, x0: float, y0: float, width: float,
                 height: float, points: int = CURVE_POINTS, at: np.ndarray | None = None,
                 total: int = 0) -> list[tuple[float, float]]:
    """Screen points of a curve: ``values`` resampled to ``points`` columns over the box.

    The box's top-left is (x0, y0) (screen y grows downwards); ``lo``..``hi`` maps to
    the bottom..top edge. ``at``: the samples (sorted) of a take of ``total`` the values
    are at (a preview's, :func:`preview_samples`); default every sample.
    """
    values = np.asarray(values, dtype=np.float64)
    if len(values) == 0:
        return []
    n = len(values) if at is None else int(total)
    cols = min(points, n)
    v = np.interp(np.linspace(0, n - 1, cols), np.arange(n) if at is None else at, values)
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
    if view.preview:
        imgui.text_colored(dim, f"preview: {view.samples:,} of {view.total:,} poses in {view.seconds * 1e3:.1f} ms")
    else:
        imgui.text_colored(dim, f"{view.samples:,} poses re-evaluated in {view.seconds * 1e3:.1f} ms")
    if view.updating:
        # The evaluation runs beside the window (TakeView.start): say that what is shown is not the whole take now.
        imgui.text_colored(UPDATING_COLOR, "the whole take follows when the rig rests..." if view.preview
                           else "updating to the rig now... (shown: the last finished)")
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

    def polyline(values, at, rgba, thickness):
        pts = [imgui.ImVec2(x, y) for x, y in curve_points(values, lo, hi, x0, y0, width, height, at=at,
                                                          total=view.total)]
        draw.add_polyline(pts, color(rgba), thickness, 0)

    if view.before is not None:
        polyline(view.before[:, j], view.before_at, BEFORE_COLOR, 1.5)
    polyline(view.angles[:, j], view.at, CURVE_COLOR, 2.0)
    pb = editor.playback
    if pb.duration > 0:
        x = x0 + width * min(max(pb.time / pb.duration, 0.0), 1.0)
        draw.add_line((x, y0), (x, y0 + height), color(NOW_MARK_COLOR), 1.5)
    imgui.dummy((width, height))
    if rects is not None:
        rects["take curve"] = (x0, y0, x0 + width, y0 + height)
