"""One background thread that runs the newest job it is given: the newest wins.

The viewer must keep drawing while something slow is computed for what it shows (the
whole take under a rig that changes every frame while a key is dragged,
:mod:`puppet.viewer.take_view`). :class:`LatestWins` runs such jobs on a thread of its
own, one at a time: a job submitted while another waits replaces it (only the newest
state is worth computing), and a running job can ask whether a newer one has come
(:meth:`Job.superseded`) to stop early. Each job is numbered by the caller; results
are handed back in the order they were made, and the caller keeps the newest.

Jobs hold their own copies of what they read (the caller snapshots before it submits),
so nothing here is shared with the GUI thread but the job and result slots, which are
guarded by one condition variable.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any


class Job:
    """What a running job sees of its worker: whether it is superseded, and a way to hand on results.

    Parameters
    ----------
    seq : int
        The job's number (the caller's; larger is newer).
    superseded : callable
        ``superseded(seq) -> bool``, the worker's.
    publish : callable
        ``publish(seq, result)``, the worker's.
    newer : callable, optional
        ``newer(seq, timeout) -> bool``: waits for a newer job (the worker's; default none comes).
    """

    def __init__(self, seq: int, superseded: Callable[[int], bool], publish: Callable[[int, Any], None],
                 newer: Callable[[int, float], bool] = lambda seq, timeout: False):
        self.seq = seq
        self._superseded = superseded
        self._publish = publish
        self._newer = newer

    def superseded(self) -> bool:
        """A newer job is waiting, or the worker is closing: stop at the next chance."""
        return self._superseded(self.seq)

    def publish(self, result: Any) -> None:
        """Hand ``result`` to the caller now (a job may publish several, e.g. a preview first)."""
        self._publish(self.seq, result)

    def rests(self, seconds: float) -> bool:
        """Wait up to ``seconds`` for a newer job; True if none came (what the job is for has rested)."""
        return seconds <= 0 or not self._newer(self.seq, seconds)


def run_here(seq: int, fn: Callable[[Job], object]) -> list[tuple[int, Any]]:
    """Run job ``fn`` on this thread, never superseded; returns what it published, as :meth:`LatestWins.results`."""
    out: list[tuple[int, Any]] = []
    fn(Job(seq, lambda _: False, lambda s, r: out.append((s, r))))
    return out


class LatestWins:
    """A worker thread running the newest submitted job (see the module docstring).

    Parameters
    ----------
    name : str
        The thread's name.
    on_result : callable, optional
        Called (on the worker thread, without arguments) after every result is
        published, e.g. to wake a GUI loop that sleeps until an event comes.

    Examples
    --------
    >>> w = LatestWins("example")
    >>> w.submit(1, lambda job: job.publish("one"))
    >>> w.wait(5.0)
    True
    >>> w.results()
    [(1, 'one')]
    >>> w.close()
    """

    def __init__(self, name: str, on_result: Callable[[], object] | None = None):
        self.on_result = on_result
        self._cond = threading.Condition()
        self._pending: tuple[int, Callable[[Job], object]] | None = None
        self._running: int | None = None  # the seq of the job running now
        self._results: list[tuple[int, Any]] = []
        self._newest = 0  # the newest seq submitted
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    # -- the caller's side (the GUI thread) ---------------------------------------------
    def submit(self, seq: int, fn: Callable[[Job], object]) -> None:
        """Run ``fn(job)`` next, in place of any job still waiting; ``seq`` must grow with each call."""
        with self._cond:
            if self._stop:
                raise RuntimeError("LatestWins: submit after close")
            self._pending = (seq, fn)
            self._newest = max(self._newest, seq)
            self._cond.notify_all()

    def supersede(self, seq: int) -> None:
        """Tell the running job that state ``seq`` is newer (no job for it yet, or none will come)."""
        with self._cond:
            self._newest = max(self._newest, seq)
            if self._pending is not None and self._pending[0] < seq:
                self._pending = None
            self._cond.notify_all()

    def results(self) -> list[tuple[int, Any]]:
        """The (seq, result) published since the last call, oldest first (an exception is a result too)."""
        with self._cond:
            out, self._results = self._results, []
        return out

    @property
    def ready(self) -> bool:
        """Results are waiting to be taken."""
        with self._cond:
            return bool(self._results)

    @property
    def busy(self) -> bool:
        """A job is running or waiting."""
        with self._cond:
            return self._running is not None or self._pending is not None

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until no job runs or waits (True), or ``timeout`` seconds pass (False)."""
        with self._cond:
            return self._cond.wait_for(lambda: self._running is None and self._pending is None, timeout)

    def close(self, timeout: float | None = None) -> bool:
        """Drop the waiting job, let the running one stop at its next check, and join the thread.

        Returns whether the thread ended within ``timeout`` (None: wait for it; a job's
        compiled kernels cannot be interrupted, so this is at most one stage of a job).
        """
        with self._cond:
            self._stop = True
            self._pending = None
            self._cond.notify_all()
        self._thread.join(timeout)
        return not self._thread.is_alive()

    # -- the worker's side ------------------------------------------------------------------
    def _superseded(self, seq: int) -> bool:
        with self._cond:
            return self._stop or self._newest > seq

    def _newer(self, seq: int, timeout: float) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: self._stop or self._newest > seq, timeout)

    def _publish(self, seq: int, result: Any) -> None:
        with self._cond:
            if self._stop:
                return
            self._results.append((seq, result))
        if self.on_result is not None:
            self.on_result()

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._stop or self._pending is not None)
                if self._stop:
                    return
                assert self._pending is not None
                seq, fn = self._pending
                self._pending, self._running = None, seq
            try:
                fn(Job(seq, self._superseded, self._publish, self._newer))
            except BaseException as err:  # handed to the caller, who raises it on its own thread
                self._publish(seq, err)
            finally:
                with self._cond:
                    self._running = None
                    self._cond.notify_all()
