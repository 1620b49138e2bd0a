"""Fixtures of the device-layer tests: a fake HID bus patched into the real hidraw module."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from fakehid import FakeBus  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
LOGS = REPO / "devices" / "spacemouse"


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


def run_cli(argv, capsys):
    """Run ``puppet ARGV`` in-process through the real entry point; (exit code, stdout, stderr)."""
    from puppet import cli

    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err
