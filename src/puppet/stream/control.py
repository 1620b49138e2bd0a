"""The viewer's Send toggle: a live output that is switched on and off from the panel.

A :class:`SendControl` stands where a :class:`~puppet.stream.StreamOutput` would (a
session's ``add_output``, or the editor once per drawn frame) and passes frames on
only while it is on. Its senders are opened the first time it is switched on, so a
window with a default target but no receiver, or a character that cannot be sent as
VMC, costs nothing until asked; what goes wrong then is kept in :attr:`error` for
the panel, never raised.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..errors import PuppetError
from .targets import Target, parse_target

if TYPE_CHECKING:
    from .sender import StreamOutput


class SendControl:
    """Targets to send to, a toggle, and the output behind them.

    Parameters
    ----------
    targets : sequence of Target or str
    skeleton : puppet.engine.skeleton.Skeleton
    weights : callable, optional
        ``weights(handle)`` for ``/puppet/key`` (see :class:`~puppet.stream.StreamOutput`).
    enabled : bool
        On at the start (``--send`` given) or off (the config's default target).
    per_frame : bool
        Whether the window sends once per drawn frame (no live session sends for it).
    """

    def __init__(self, targets, skeleton, weights=None, enabled: bool = False, per_frame: bool = False) -> None:
        self.targets: list[Target] = [t if isinstance(t, Target) else parse_target(t) for t in targets]
        self.skeleton = skeleton
        self.weights = weights
        self.per_frame = bool(per_frame)
        self.error: str | None = None
        self._output: StreamOutput | None = None  # opened the first time it is switched on
        self._enabled = False
        if enabled:
            self.set_enabled(True)

    @property
    def label(self) -> str:
        """The targets, as the panel shows them."""
        return ", ".join(t.url for t in self.targets)

    @property
    def enabled(self) -> bool:
        return self._enabled

    def set_enabled(self, on: bool) -> bool:
        """Switch sending on or off; returns whether it is on (an error keeps it off, in :attr:`error`)."""
        if on and self._output is None:
            try:
                from .sender import StreamOutput

                self._output = StreamOutput(self.targets, self.skeleton, weights=self.weights)
            except PuppetError as err:
                self.error = str(err)
                self._enabled = False
                return False
        self.error = None
        self._enabled = bool(on)
        if self._output is not None:
            self._output.enabled = self._enabled
        return self._enabled

    def toggle(self) -> bool:
        return self.set_enabled(not self._enabled)

    # -- the output interface ---------------------------------------------------------
    def frame(self, t: float, handle, pose, layers=None) -> None:
        if self._enabled and self._output is not None:  # (enabled: opened)
            self._output.frame(t, handle, pose, layers)

    def event(self, name: str, *args) -> None:
        if self._enabled and self._output is not None:
            self._output.event(name, *args)

    def status(self) -> str:
        if self.error:
            return f"send: {self.error}"
        if self._output is None:
            return "send off"
        return self._output.status()

    def close(self) -> None:
        if self._output is not None:
            self._output.close()
