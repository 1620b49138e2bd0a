"""Sending frames: one UDP sender per target, rate caps, and the live output.

UDP never waits for a receiver, and puppet never waits for the network either: each
frame is encoded and handed to a non-blocking socket (python-osc's ``UDPClient``) the
moment it is evaluated, on the thread that evaluated it. If the kernel's send buffer
is full (a slow link) the frame is dropped, not queued, so the next frame is as fresh
as the pose; a missing receiver, an unreachable host or any other send error is
counted and shown in the status line, never raised. A receiver that starts late gets
the frames from then on.
"""

from __future__ import annotations

import time

import numpy as np

from ..engine.skeleton import Pose
from ..errors import PuppetError
from . import _frames
from .osc import OscEncoder
from .targets import Target
from .vmc import VmcEncoder


class _Packet:
    """What python-osc's ``UDPClient.send`` sends: an object with the datagram as ``dgram``."""

    __slots__ = ("dgram",)

    def __init__(self, dgram: bytes) -> None:
        self.dgram = dgram


def _udp_client_class():
    try:
        from pythonosc.udp_client import UDPClient
    except ImportError:
        raise PuppetError("--send needs python-osc, which is not installed: pip install 'puppet[stream]'") from None
    return UDPClient


def _udp_client(ip: str, port: int):
    return _udp_client_class()(ip, port)  # non-blocking, unconnected: a receiver may come and go


class UdpSender:
    """Datagrams to one address. ``send`` returns at once and never raises.

    Attributes
    ----------
    sent, dropped, errors : int
        Datagrams handed to the network; dropped because the send buffer was full;
        failed with an error (``last_error`` says which).
    """

    def __init__(self, ip: str, port: int) -> None:
        self._client = _udp_client(ip, port)
        self.sent = 0
        self.dropped = 0
        self.errors = 0
        self.last_error: str | None = None

    def send(self, datagram: bytes) -> bool:
        try:
            self._client.send(_Packet(datagram))
        except BlockingIOError:  # the send buffer is full: drop this frame rather than queue it
            self.dropped += 1
            return False
        except OSError as err:  # e.g. ECONNREFUSED after an ICMP "port unreachable", ENETUNREACH
            self.errors += 1
            self.last_error = err.strerror or type(err).__name__
            return False
        self.sent += 1
        return True

    def close(self) -> None:
        self._client.close()


class Stream:
    """One target: its encoder, its sender and its rate cap.

    Parameters
    ----------
    target : Target
    skeleton : puppet.engine.skeleton.Skeleton
        The character whose poses are sent (VMC needs its humanoid map).
    """

    def __init__(self, target: Target, skeleton) -> None:
        self.target = target
        self.encoder: VmcEncoder | OscEncoder
        if target.scheme == "vmc":
            self.encoder = VmcEncoder(skeleton)
        else:
            self.encoder = OscEncoder(skeleton, target.joints)
        self.sender = UdpSender(*target.address())
        self.period = 1.0 / target.rate if target.rate else 0.0
        self.frames = 0  # frames offered
        self.capped = 0  # frames left out by the rate cap
        self._due: float | None = None
        self._t0: float | None = None

    @property
    def wants_weights(self) -> bool:
        return self.target.scheme == "osc"

    def due(self, t: float) -> bool:
        """Whether a frame at time ``t`` (seconds) goes out under the rate cap.

        Frame time is cut into ticks ``1/rate`` s apart and the first frame at or
        after each tick goes out, so the average rate is the cap (a 90 Hz device
        capped at 60 sends two frames of three) and no two frames share a tick;
        after a silence longer than a tick the ticks start again at the next frame.
        """
        self.frames += 1
        if not self.period:
            return True
        due = self._due
        if due is not None and t < due - 1e-9:
            self.capped += 1
            return False
        behind = due is None or t - due >= self.period
        self._due = t + self.period if due is None or behind else due + self.period
        return True

    @property
    def wants_world(self) -> bool:
        """Whether the encoder needs the pose's world transforms (VMC; OSC with world joints)."""
        return self.target.scheme == "vmc" or self.target.joints == "world"

    def offer(self, t: float) -> bool:
        """A frame at time ``t`` s is offered: whether it is due (the first frame starts the stream clock)."""
        if self._t0 is None:
            self._t0 = t
        return self.due(t)

    def send(self, t: float, handle, pose, weights=None, layers=None, world=None) -> bool:
        """Encode and send a frame :meth:`offer` found due; True when its datagram went out.

        ``layers``: see :meth:`StreamOutput.frame`; ``world``: the pose's world transforms
        (m, 4, 4) if already computed (one FK per frame serves every target).
        """
        encoder = self.encoder
        assert self._t0 is not None, "offer() starts the stream clock"
        if isinstance(encoder, VmcEncoder):
            datagram = encoder.frame(pose, t - self._t0, world)
        else:
            datagram = encoder.frame(handle, pose, weights, layers, world)
        return self.sender.send(datagram)

    def event(self, name: str, *args) -> None:
        """An event message (puppet's namespace only; VMC has no events)."""
        if isinstance(self.encoder, OscEncoder):
            self.sender.send(self.encoder.event(name, *args))

    def status(self) -> str:
        s = self.sender
        text = f"{self.target.scheme} {s.sent} sent"
        if s.dropped:
            text += f", {s.dropped} dropped"
        if s.errors:
            text += f", {s.errors} errors ({s.last_error})"
        return text

    def close(self) -> None:
        self.sender.close()


class StreamOutput:
    """The live output: sends every evaluated frame to each target.

    Parameters
    ----------
    targets : sequence of Target or str
        Parsed targets or URLs (``vmc://…``, ``osc://…``).
    skeleton : puppet.engine.skeleton.Skeleton
    weights : callable, optional
        ``weights(handle) -> (n,)`` the keys' interpolation weights, for ``/puppet/key``
        (None: no key weights are sent).
    enabled : bool
        The Send toggle: while False nothing is sent (and nothing counted).
    keep_times : bool
        Record ``time.perf_counter()`` after each frame's datagrams went out
        (:attr:`sent_times`; ``puppet bench`` measures arrival → sent with it).

    Encoding or sending never raises into the live loop: a failure is counted in
    :attr:`failures` (with its reason in :attr:`last_failure`) and the next frame is
    tried afresh.
    """

    def __init__(self, targets, skeleton, weights=None, enabled: bool = True, keep_times: bool = False) -> None:
        from .targets import parse_target

        parsed = [t if isinstance(t, Target) else parse_target(t) for t in targets]
        if not parsed:
            raise PuppetError("no --send target given (e.g. vmc://127.0.0.1:39539)")
        self.streams: list[Stream] = []
        try:
            for target in parsed:
                self.streams.append(Stream(target, skeleton))
        except BaseException:
            self.close()
            raise
        self.weights = weights
        self.enabled = bool(enabled)
        self.failures = 0
        self.last_failure: str | None = None
        self.sent_times: list[float] | None = [] if keep_times else None
        self.skeleton = skeleton
        m = len(skeleton)
        # The frame's exact pose and its world transforms, in buffers reused frame after frame.
        self._pose = Pose(np.zeros(3), np.zeros((m, 3, 3)), copy=False)
        self._world = np.zeros((m, 4, 4))

    @staticmethod
    def check(targets, skeleton) -> None:
        """Raise :class:`PuppetError` if ``targets`` cannot be served for ``skeleton``.

        Before a device is opened: python-osc must be installed, and a VMC target needs
        the character's humanoid map (the message says how to give one).
        """
        from .targets import parse_target

        parsed = [t if isinstance(t, Target) else parse_target(t) for t in targets]
        _udp_client_class()
        if any(t.scheme == "vmc" for t in parsed):
            from ..engine.humanoid import HumanoidMap

            HumanoidMap(skeleton)

    @property
    def targets(self) -> list[Target]:
        return [s.target for s in self.streams]

    def frame(self, t: float, handle, pose, layers=None) -> None:
        """Send the pose evaluated for the sample at time ``t`` (seconds); never raises.

        ``layers``: a layered rig's ``(names, handles (L, 3))`` — every layer's handle, sent to
        puppet's OSC namespace as ``/puppet/layer/handle`` (``handle`` is then the layer's that moved).
        """
        if not self.enabled:
            return
        try:
            due = [stream for stream in self.streams if stream.offer(t)]
            if due:
                pose, world = self._exact(pose, any(s.wants_world for s in due))
                want_weights = self.weights is not None and any(s.wants_weights for s in due)
                weights = self.weights(handle) if want_weights else None
                for stream in due:
                    stream.send(t, handle, pose, weights, layers, world)
        except Exception as err:  # noqa: BLE001 - the live loop and the take must never stop for an output
            self.failures += 1
            self.last_failure = f"{type(err).__name__}: {err}"
        if self.sent_times is not None:
            self.sent_times.append(time.perf_counter())

    def _exact(self, pose, want_world: bool):
        """The pose every display and export shows (true rotations: quaternions can only hold
        those) and, if wanted, its world transforms (else None), in one compiled call. One FK
        serves every target. Both are this output's buffers, overwritten by the next frame.
        """
        exact = self._pose
        rotations = pose.rotations
        if rotations.shape != exact.rotations.shape:
            raise ValueError(f"pose: rotations of shape {rotations.shape}, the character has "
                             f"{exact.rotations.shape[0]} joints")
        exact.root[:] = pose.root
        exact.rotations[:] = rotations
        sk = self.skeleton
        _frames.exact_world_into(exact.root, exact.rotations, sk.parents, sk.offsets, self._world, want_world)
        return exact, (self._world if want_world else None)

    def event(self, name: str, *args) -> None:
        """An event for puppet's OSC namespace (``/puppet/event``); never raises."""
        if not self.enabled:
            return
        try:
            for stream in self.streams:
                stream.event(name, *args)
        except Exception as err:  # noqa: BLE001 - as in frame()
            self.failures += 1
            self.last_failure = f"{type(err).__name__}: {err}"

    @property
    def errors(self) -> int:
        """Send errors and failures so far, all targets."""
        return self.failures + sum(s.sender.errors for s in self.streams)

    def status(self) -> str:
        """For a status line: ``send vmc 1200 sent; osc 1200 sent, 3 errors (Connection refused)``.

        While switched off: ``send off (vmc 1200 sent)``.
        """
        text = "send " + "; ".join(s.status() for s in self.streams)
        if not self.enabled:
            text = f"send off ({text[5:]})"
        if self.failures:
            text += f"; {self.failures} failed ({self.last_failure})"
        return text

    def close(self) -> None:
        for stream in self.streams:
            stream.close()


def frame_weights(rig):
    """A ``weights(handle)`` for :class:`StreamOutput` from a rig (no keys: an empty array)."""

    def weights(handle):
        if len(rig) == 0:
            return np.zeros(0)
        return rig.weights_at(handle)

    return weights
