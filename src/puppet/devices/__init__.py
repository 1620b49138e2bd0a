"""Hardware input: device → samples → mapping → handle.

``puppet.devices.open(spec)`` opens any device (a SpaceMouse, a serial tracker, a
depth camera, or a replayed device log) and returns a :class:`Device` whose
``read()`` yields :class:`Sample` objects. See :mod:`puppet.devices.registry` for
the spec strings and :mod:`puppet.devices.base` for the conventions.
"""

from .base import Chunk, Device, DeviceInfo, Parser, Sample, Stats, Transport
from .registry import open, parse_spec

__all__ = [
    "Chunk",
    "Device",
    "DeviceInfo",
    "Parser",
    "Sample",
    "Stats",
    "Transport",
    "open",
    "parse_spec",
]
