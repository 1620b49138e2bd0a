"""OSC 1.0 packets as bytes: messages, bundles, and per-frame message templates.

puppet encodes what it sends itself and leaves receiving, parsing and the UDP client
to python-osc: python-osc's builders parse every message back after building it
(``OscMessageBuilder.build`` returns a parsed ``OscMessage``, and the bundle builder
parses its contents again), which costs 0.8 ms for one VMC frame of 19 messages on
the development machine — most of the 1 ms budget from sample arrival to datagram.
A :class:`Template` lays out a message's address, type tags and fixed leading
arguments once, and a :class:`Layout` a whole bundle of them: the datagram is built
once with its float arguments zeroed, and a frame writes its floats into their
places in one NumPy assignment (float64 → big-endian float32) and copies the bytes
out — a handful of Python objects per frame instead of two per message (3 µs per
VMC frame of 19 messages, against 30–50 µs joining per-message ``bytes``).
python-osc's parser reads every packet puppet sends, and the datagrams are byte for
byte those python-osc's own builders make of the same values (the tests check both).

Encoding (OSC 1.0): strings are ASCII with a NUL, padded with NULs to a multiple of
4 bytes; ``i`` is a big-endian int32, ``f`` a big-endian IEEE float32; a message is
address, type-tag string (``,`` then one letter per argument) and the arguments; a
bundle is ``#bundle``, an 8-byte NTP time tag (1 = immediately) and its elements,
each preceded by its size as an int32.
"""

from __future__ import annotations

import struct

import numpy as np

from . import _frames

#: OSC time tag meaning "immediately".
IMMEDIATELY = 1
_BUNDLE = b"#bundle\x00"
_INT = struct.Struct(">i")
_FLOAT = struct.Struct(">f")
_INT32 = (-(2**31), 2**31 - 1)


def pad_string(text: str) -> bytes:
    """An OSC string: ASCII, NUL-terminated, padded to a multiple of 4 bytes."""
    raw = text.encode("ascii")
    return raw + b"\x00" * (4 - len(raw) % 4)


def _arg(value) -> tuple[str, bytes]:
    if isinstance(value, bool):
        return ("T" if value else "F"), b""
    if isinstance(value, (int, np.integer)):
        if not _INT32[0] <= int(value) <= _INT32[1]:
            raise ValueError(f"OSC int32 argument out of range: {value}")
        return "i", _INT.pack(int(value))
    if isinstance(value, (float, np.floating)):
        return "f", _FLOAT.pack(float(value))
    if isinstance(value, str):
        return "s", pad_string(value)
    raise TypeError(f"OSC argument of type {type(value).__name__} is not sent (int, float, str, bool)")


def message(address: str, *args) -> bytes:
    """One OSC message; ints go as ``i``, floats as ``f``, strings as ``s``, bools as ``T``/``F``."""
    if not address.startswith("/"):
        raise ValueError(f"OSC address must start with '/': {address!r}")
    tags, body = ",", []
    for value in args:
        tag, raw = _arg(value)
        tags += tag
        body.append(raw)
    return pad_string(address) + pad_string(tags) + b"".join(body)


def sized(packet: bytes) -> bytes:
    """A bundle element: ``packet`` (a message or bundle) preceded by its size."""
    return _INT.pack(len(packet)) + packet


def bundle(packets, timetag: int = IMMEDIATELY) -> bytes:
    """An OSC bundle of encoded messages (or bundles)."""
    return bundle_sized([sized(p) for p in packets], timetag)


def bundle_sized(elements, timetag: int = IMMEDIATELY) -> bytes:
    """An OSC bundle of elements already preceded by their sizes (:func:`sized`, :meth:`Template.element`)."""
    return _BUNDLE + struct.pack(">Q", timetag) + b"".join(elements)


class Template:
    """A message whose address and leading arguments are fixed, followed by ``n`` floats.

    Parameters
    ----------
    address : str
    head : tuple
        The fixed leading arguments (e.g. a bone name), encoded once.
    n : int
        How many float32 arguments follow.

    ``element(floats)`` returns the message prefixed by its size (a bundle element),
    from ``floats`` already as ``n`` big-endian float32s (``bytes``, 4·n long).
    """

    __slots__ = ("prefix", "size", "n")

    def __init__(self, address: str, head: tuple = (), n: int = 0) -> None:
        if not address.startswith("/"):
            raise ValueError(f"OSC address must start with '/': {address!r}")
        tags = "," + "".join(_arg(v)[0] for v in head) + "f" * n
        head_bytes = b"".join(_arg(v)[1] for v in head)
        self.prefix = pad_string(address) + pad_string(tags) + head_bytes
        self.n = n
        self.size = _INT.pack(len(self.prefix) + 4 * n)

    def element(self, floats: bytes) -> bytes:
        return self.size + self.prefix + floats

    def message(self, floats: bytes) -> bytes:
        return self.prefix + floats


class Layout:
    """An OSC bundle whose messages are fixed but for their float arguments, laid out once.

    Parameters
    ----------
    parts : sequence of Template or bytes
        The bundle's elements in order: a :class:`Template` takes its ``n`` floats
        from :attr:`values`; ``bytes`` are a finished element (:func:`sized`,
        :meth:`Template.element`) sent as it is.
    timetag : int
        The bundle's NTP time tag (default :data:`IMMEDIATELY`).

    Attributes
    ----------
    values : ndarray, shape (n,), float64
        Every float argument of the bundle, in message order (each template's ``n``
        in turn). Write a frame's values here (views of it are fine), then call
        :meth:`datagram`.
    words, slots : ndarray
        The datagram as uint32 words, and the word of each value (n,): a kernel that
        writes the words itself (:func:`puppet.stream._frames.put_be32`) then calls
        :meth:`written`.
    size : int
        The datagram's length in bytes.

    Every OSC element is a multiple of 4 bytes long, so each float argument is one
    aligned big-endian float32 word of the datagram; :meth:`datagram` writes them all
    in one compiled loop (float64 → float32 rounded as ``np.asarray(v, ">f4")``).
    """

    __slots__ = ("values", "size", "words", "slots", "_buf")

    def __init__(self, parts, timetag: int = IMMEDIATELY) -> None:
        chunks = [_BUNDLE, struct.pack(">Q", timetag)]
        offset = len(_BUNDLE) + 8
        slots: list[int] = []
        for part in parts:
            if isinstance(part, Template):
                raw = part.element(bytes(4 * part.n))
                first = (offset + len(raw)) // 4 - part.n
                slots.extend(range(first, first + part.n))
            else:
                raw = bytes(part)
            chunks.append(raw)
            offset += len(raw)
        self._buf = np.frombuffer(b"".join(chunks), dtype=np.uint8).copy()  # NumPy's own memory: aligned, writable
        self.words = self._buf.view(np.uint32)
        self.slots = np.array(slots, dtype=np.intp)
        self.values = np.zeros(len(slots))
        self.size = int(self._buf.size)

    def datagram(self) -> bytes:
        """The bundle with :attr:`values` in place, as ``bytes`` (a copy: the layout is reused)."""
        _frames.put_be32(self.values, self.slots, self.words)
        return self._buf.tobytes()

    def written(self) -> bytes:
        """The bundle as it is, its words already written by a kernel (:func:`puppet.stream._frames.put_be32`)."""
        return self._buf.tobytes()
