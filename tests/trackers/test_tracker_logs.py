"""Shipped tracker logs replay through their own parsers; live sessions record and replay identically."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

import puppet.devices as devices
from puppet.cli import calibrate
from puppet.devices import devlog, trackers
from puppet.devices.config import load_config
from puppet.devices.mapping import mapping_for
from puppet.devices.trackers.simulator import Faults
from puppet.errors import DeviceError, FileFormatError, PuppetError

ROOT = Path(__file__).resolve().parents[2]
DEV = ROOT / "devices"

# log, protocol, samples, stations, skipped, dropped (documented in each folder's README)
SHIPPED = [
    ("fastrak/wave-binary.jsonl", "fastrak-binary", 480, {1, 2}, 0, 0),
    ("fastrak/wave-ascii.jsonl", "fastrak-ascii", 480, {1}, 0, 0),
    ("fastrak/calibration.jsonl.gz", "fastrak-binary", 1248, {1}, 0, 0),
    ("liberty/wave.jsonl", "liberty", 1920, {1, 2}, 0, 0),
    ("patriot/wave.jsonl", "patriot", 480, {1, 2}, 0, 0),
    ("flock/wave.jsonl", "flock", 400, {1}, 0, 0),
    ("line/wave.jsonl", "line", 400, {1}, 0, 0),
    ("line/glitches.jsonl", "line", 393, {1}, 6, 7),
]


@pytest.mark.parametrize("name,protocol,count,stations,skipped,dropped", SHIPPED, ids=[s[0] for s in SHIPPED])
def test_shipped_log_replays(name, protocol, count, stations, skipped, dropped):
    device = devices.open(f"replay:{DEV / name}?speed=0")
    samples = list(device)
    assert device.kind == "tracker" and device.info.protocol == protocol
    assert len(samples) == count
    assert {s.station for s in samples} == stations
    assert device.stats.skipped == skipped and device.stats.dropped == dropped
    pos = np.array([s.position for s in samples])
    assert np.all(np.isfinite(pos)) and np.abs(pos).max() < 1.5, "positions are metres"
    if protocol != "line":
        q = np.array([s.orientation for s in samples])
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-3)
    t = [s.t for s in samples]
    assert t == sorted(t)
    json.dumps([s.to_json() for s in samples[:5]])


def test_shipped_logs_agree_across_protocols():
    """The wave logs trace the same motion: every protocol decodes it to the same metres."""
    first = {}
    for name in ("fastrak/wave-binary.jsonl", "fastrak/wave-ascii.jsonl", "liberty/wave.jsonl", "flock/wave.jsonl",
                 "line/wave.jsonl"):
        s = next(iter(devices.open(f"replay:{DEV / name}?speed=0")))
        first[name] = s.position
    ref = first["fastrak/wave-binary.jsonl"]
    for name, p in first.items():
        np.testing.assert_allclose(p, ref, atol=3e-4, err_msg=name)  # ASCII 0.01 in, Flock 14-bit


def test_replay_station_option_filters():
    device = devices.open(f"replay:{DEV / 'liberty/wave.jsonl'}?speed=0&station=2")
    assert {s.station for s in device} == {2}
    assert device.parser.ignored == 960


def test_live_session_records_and_replays_identically(simulator, port_path, tmp_path, collect_samples):
    sim = simulator("liberty", stations=(1, 2), faults=Faults(rate=0.05, seed=3), limit=240)
    device = trackers.open_spec(f"liberty:{port_path}", {"station": "1,2"})
    log_path = tmp_path / "live.jsonl.gz"
    with device:
        writer = devlog.LogWriter(log_path, devlog.header_for(device))
        device.add_listener(writer)
        live, _ = collect_samples(device, sim)
        writer.close()
    header = devlog.LogReader(log_path).header
    assert header["protocol"] == "liberty" and header["units"] == "cm" and header["station"] == [1, 2]
    replay = devices.open(f"replay:{log_path}?speed=0")
    replayed = list(replay)
    assert len(replayed) == len(live) == len(sim.sent[:sim.read_until])
    for a, b in zip(live, replayed):
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.orientation, b.orientation)
        assert a.station == b.station and a.device_t == b.device_t
    assert replay.stats.skipped == device.stats.skipped == sim.fault_count


def test_parser_for_rejects_unknown_protocols():
    with pytest.raises(DeviceError, match="unknown protocol 'polaris'"):
        trackers.parser_for({"device": "tracker", "protocol": "polaris"}, {})
    with pytest.raises(DeviceError, match="option 'baud'"):
        trackers.parser_for({"device": "tracker", "protocol": "line"}, {"baud": "9600"})


# -- calibration ------------------------------------------------------------------------
def run_calibrate(*argv):
    parser = argparse.ArgumentParser()
    calibrate.register(parser.add_subparsers())
    args = parser.parse_args(["calibrate", *argv])
    return args.func(args)


# The calibration log's true transform (devices/fastrak/README.md).
TRUE_ROTATION = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
TRUE_OFFSET = np.array([0.0, 0.8, 0.9])


def test_calibrate_from_a_replay_recovers_the_transform_and_saves_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    monkeypatch.chdir(tmp_path)
    spec = f"replay:{DEV / 'fastrak/calibration.jsonl.gz'}?speed=0"
    code = run_calibrate("--device", spec, "--spots", str(DEV / "fastrak/calibration-spots.txt"), "--save", "--json")
    assert code == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    assert "spot 4/4: front" in captured.err and "saved as [tracker.calibration]" in captured.err
    np.testing.assert_allclose(result["rotation"], TRUE_ROTATION, atol=1e-3)
    np.testing.assert_allclose(result["offset"], TRUE_OFFSET, atol=2e-3)
    assert result["scale"] == pytest.approx(1.0, abs=2e-3)
    assert result["rms_error_mm"] < 1.0
    # The saved calibration is what the tracker's mapping now uses.
    config = load_config()
    mapping = mapping_for("tracker", config)
    device_point = TRUE_ROTATION.T @ (np.array([0.1, 1.2, 0.5]) - TRUE_OFFSET)
    np.testing.assert_allclose(mapping.calibration.apply(device_point), [0.1, 1.2, 0.5], atol=3e-3)


def test_calibrate_with_fewer_points_fits_offset_only(capsys):
    spec = f"replay:{DEV / 'fastrak/calibration.jsonl.gz'}?speed=0"
    assert run_calibrate("--device", spec, "--points", "1", "--json") == 0
    result = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(result["rotation"], np.eye(3))
    assert result["scale"] == 1.0
    assert len(result["device_points"]) == 1


def test_calibrate_reports_a_replay_that_ends_too_early(tmp_path):
    spots = tmp_path / "spots.txt"
    spots.write_text("a 0 0 0\nb 1 0 0\nc 0 1 0\nd 0 0 1\ne 1 1 1\n")
    spec = f"replay:{DEV / 'fastrak/calibration.jsonl.gz'}?speed=0"
    with pytest.raises(PuppetError, match="ended after 4 of 5 spots"):
        run_calibrate("--device", spec, "--spots", str(spots))


def test_calibrate_times_out_when_never_still():
    spec = f"replay:{DEV / 'liberty/wave.jsonl'}?speed=0"
    with pytest.raises(PuppetError, match=r"spot 1 \(centre\): the sensor was not held still within 2 s"):
        run_calibrate("--device", spec, "--timeout", "2")


def test_spots_file_errors(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("a 0 0 0\nb 1 x 0\n")
    with pytest.raises(FileFormatError, match=r"bad.txt:2: a spot needs three numbers"):
        calibrate.load_spots(bad)
    js = tmp_path / "spots.json"
    js.write_text(json.dumps({"spots": [{"label": "home", "position": [0, 1, 0]}, [1, 2, 3]]}))
    assert calibrate.load_spots(js) == [("home", (0.0, 1.0, 0.0)), ("spot 2", (1.0, 2.0, 3.0))]


def test_spot_capture_needs_stillness_and_moving_away():
    cap = calibrate.SpotCapture(hold=0.5, tolerance=0.002, move=0.05)
    t = np.arange(0, 3, 0.01)
    results = []
    for ti in t:
        # still at A for 1 s, moving for 1 s, still at B for 1 s
        if ti < 1:
            p = [0, 0, 0]
        elif ti < 2:
            p = [(ti - 1) * 0.3, 0, 0]
        else:
            p = [0.3, 0, 0]
        got = cap.update(ti, p)
        if got is not None:
            results.append((ti, got[0]))
    assert len(results) == 2
    np.testing.assert_allclose(results[0][1], [0, 0, 0])
    np.testing.assert_allclose(results[1][1], [0.3, 0, 0])
    assert results[1][0] >= 2.5


def test_calibrate_refuses_devices_without_positions():
    logs = sorted((DEV / "spacemouse").glob("*.jsonl*"))
    if not logs:
        pytest.skip("no SpaceMouse log shipped yet")
    with pytest.raises(PuppetError, match="calibrate needs a position device"):
        run_calibrate("--device", f"replay:{logs[0]}?speed=0")


def test_calibrate_ignores_a_sensor_lying_still_at_the_start(tmp_path, capsys):
    """Still where it lay when the command started is not spot 1: it must move there."""
    from puppet.devices.base import Chunk
    from puppet.devices.trackers import fastrak

    rest, spot = np.array([0.1, 0.2, 0.0]), np.array([0.5, 0.0, -0.3])
    path = [rest] * 180 + [rest + (spot - rest) * k / 60 for k in range(60)] + [spot] * 180
    log = tmp_path / "still-start.jsonl"
    head = devlog.header_for(trackers.open_spec("fastrak:/dev/ttyUSB0", {"station": "1"}))
    with devlog.LogWriter(log, head, t0=0.0) as writer:
        for i, p in enumerate(path):
            writer.write(Chunk(i / 120, fastrak.encode_binary(1, p / 0.01, (1, 0, 0, 0))))
    spots = tmp_path / "one.txt"
    spots.write_text("mark 0 1 0\n")
    assert run_calibrate("--device", f"replay:{log}?speed=0", "--spots", str(spots), "--json") == 0
    result = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(result["device_points"][0], spot, atol=1e-5)
