"""Fixtures for the tracker tests: simulators on pty pairs and a reading loop."""

from __future__ import annotations

import time

import numpy as np
import pytest

from puppet.devices.trackers.simulator import Simulator


@pytest.fixture
def port_path(tmp_path):
    return str(tmp_path / "ttyTRK0")


@pytest.fixture
def simulator(port_path):
    """Factory: ``simulator(protocol, **kw)`` starts a simulator; stopped at teardown."""
    sims = []

    def make(protocol, **kw):
        sim = Simulator(protocol, port_path, **kw)
        sim.start()
        sims.append(sim)
        return sim

    yield make
    for sim in sims:
        sim.stop()


def collect(device, sim, max_time=15.0, on_sample=None):
    """Read samples until the simulator has sent its limit and the line is quiet."""
    got = []
    states = []
    deadline = time.monotonic() + max_time
    quiet_since = None
    while time.monotonic() < deadline:
        sample = device.read(0.05)
        if not states or states[-1] != device.state:
            states.append(device.state)
        if sample is not None:
            got.append(sample)
            if on_sample:
                on_sample(sample)
            quiet_since = None
            continue
        if sim.done() and device.state == "ok":
            quiet_since = quiet_since or time.monotonic()
            if time.monotonic() - quiet_since > 0.3:
                break
    # What the tracker had sent while the host was still reading: closing the port
    # sends a stop command that some trackers (Flock's POINT) answer with one more
    # record, which the host never reads.
    sim.read_until = len(sim.sent)
    return got, states


def assert_exact(got, sent, orientation=True, atol=1e-9):
    """Every intact record decoded exactly, in order, and nothing else."""
    assert len(got) == len(sent), f"decoded {len(got)} samples, the simulator sent {len(sent)} intact records"
    for i, (g, e) in enumerate(zip(got, sent)):
        assert g.kind == "tracker"
        assert g.station == e.station, f"record {i}: station {g.station} != {e.station}"
        np.testing.assert_allclose(g.position, e.position, atol=atol, rtol=0, err_msg=f"record {i} position")
        if orientation and e.orientation is not None:
            np.testing.assert_allclose(g.orientation, e.orientation, atol=atol, rtol=0, err_msg=f"record {i} quat")
        if e.device_t is not None:
            assert g.device_t == pytest.approx(e.device_t, abs=1e-9)
        if e.buttons:
            assert g.buttons == e.buttons


@pytest.fixture
def collect_samples():
    """The :func:`collect` helper, as a fixture (test modules are not importable)."""
    return collect


@pytest.fixture
def exact():
    """The :func:`assert_exact` helper, as a fixture."""
    return assert_exact
