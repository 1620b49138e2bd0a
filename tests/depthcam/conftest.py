"""Shared fixtures of the depth-camera tests: the shipped recording, its truth, its frames."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from puppet.devices.depthcam.codec import decode_png16
from puppet.devices.devlog import LogReader

RECORDING = Path(__file__).resolve().parents[2] / "devices" / "depthcam" / "wave.jsonl"


@pytest.fixture(scope="session")
def recording() -> Path:
    assert RECORDING.exists(), "run devices/depthcam/make_recording.py"
    return RECORDING


@pytest.fixture(scope="session")
def truth(recording) -> dict:
    doc = json.loads(recording.with_name("wave-truth.json").read_text())
    doc["position"] = np.asarray(doc["position"])
    doc["device_t"] = np.asarray(doc["device_t"])
    return doc


@pytest.fixture(scope="session")
def frames(recording) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Decoded frames of the recording: (depth uint16 mm, K, device_t)."""
    out = []
    for chunk in LogReader(recording):
        out.append((decode_png16(chunk.data), np.asarray(chunk.meta["K"]), chunk.meta["device_t"]))
    return out
