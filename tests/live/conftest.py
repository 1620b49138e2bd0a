"""Fixtures of the live-session tests: the X display, FASTRAK simulators on ptys, no user config.

Plain helpers the tests import (the two-layer wave rig, the session loop) are in ``helpers_live.py``: a conftest
holds fixtures only, since pytest loads it by itself and a test importing it would load a second copy.
"""

from __future__ import annotations

import pytest

from puppet.devices.trackers.simulator import Simulator


@pytest.fixture
def live_display(xdisplay):
    """The X display of ``tests/conftest.py`` (existing DISPLAY or Xvfb on demand)."""
    return xdisplay


@pytest.fixture
def sims(tmp_path):
    """Make FASTRAK simulators on ptys in ``tmp_path``: ``sims(name="ttyTRK0", stations=(1, 2), limit=…)``.

    Each is started when made and stopped at the end of the test.
    """
    made = []

    def make(name="ttyTRK0", **kw):
        sim = Simulator("fastrak", str(tmp_path / name), **kw)
        sim.start()
        made.append(sim)
        return sim

    yield make
    for sim in made:
        sim.stop()


@pytest.fixture
def no_user_config(tmp_path, monkeypatch):
    """A config home of the test's own (``tmp_path/config``) whose only setting turns the tracker filter off.

    Subprocesses get it through ``XDG_CONFIG_HOME=tmp_path/config`` in their environment.
    """
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    cfg = tmp_path / "config" / "puppet"
    cfg.mkdir(parents=True)
    (cfg / "config.toml").write_text("[tracker.filter]\nenabled = false\n")
