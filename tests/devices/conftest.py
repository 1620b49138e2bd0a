"""Fixtures of the device-layer tests: a fake HID bus patched into the real hidraw module."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

# Appended, not inserted: tests/ comes first, so ``import conftest`` stays the top-level one.
if str(Path(__file__).parent) not in sys.path:
    sys.path.append(str(Path(__file__).parent))

from fakehid import FakeBus  # noqa: E402


@pytest.fixture
def hidbus(monkeypatch):
    """A :class:`FakeBus` behind ``hidraw.device`` / ``hidraw.enumerate`` (and ``hid``'s)."""
    bus = FakeBus([])
    for name in ("hidraw", "hid"):
        module = pytest.importorskip(name)
        monkeypatch.setattr(module, "device", bus.device)
        monkeypatch.setattr(module, "enumerate", bus.enumerate)
    return bus


@pytest.fixture
def config_home(tmp_path, monkeypatch):
    """An empty XDG config home and working folder, so user files never leak in."""
    home = tmp_path / "xdg"
    home.mkdir()
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.setenv("XDG_CONFIG_HOME", str(home))
    monkeypatch.chdir(work)
    return home / "puppet"
