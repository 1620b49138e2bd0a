"""Raw device logs beside layered and scene takes: one per device, named in the header, and replayed they make
the take again (FASTRAK simulators on ptys, the real command line, real files)."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from live.helpers_live import TRACKER_CONFIG, layered_wave
from puppet import devices
from puppet.cli import main
from puppet.devices.devlog import LogReader
from puppet.errors import FileFormatError
from puppet.session.layered import LayeredSession
from puppet.takes import Take
from puppet.takes.format import devlog_paths_for, free_take_path
from puppet.takes.layered import evaluate


def _same_tracks(a, b, prefix=False):
    """Every track of take ``b`` holds ``a``'s samples: the same handles at the same times (1 µs rounding).

    ``prefix``: ``b`` may go on past ``a`` (the raw log can hold a chunk read after the last sample taken).
    """
    assert [t.layer for t in a.tracks] == [t.layer for t in b.tracks]
    for ta, tb in zip(a.tracks, b.tracks):
        n = len(ta.times)
        assert n > 10 and (len(tb.times) >= n if prefix else len(tb.times) == n), (ta.layer, n, len(tb.times))
        np.testing.assert_allclose(tb.times[:n], ta.times, atol=2.5e-6)
        np.testing.assert_allclose(tb.handles[:n], ta.handles, atol=1e-9)


def _same_poses(a, b):
    """``b``'s tracks give ``a``'s composited poses at ``a``'s sample times.

    (Equal to 1e-5: the tracks' times agree to the microsecond the files keep, so a layer's handle interpolated
    between its samples at another layer's sample time can differ by a microsecond's motion.)
    """
    want = a.poses().rotations
    got = evaluate(a.rig, b.tracks, a.times).rotations
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_a_two_station_first_pass_keeps_its_device_log_and_replays_to_the_same_poses(sims, tmp_path,
                                                                                     no_user_config, capsys):
    sim = sims(stations=(1, 2))
    lr = layered_wave()
    path = tmp_path / "duo.take.jsonl"
    session = LayeredSession([devices.open(f"tracker:fastrak:{sim.path}")], lr, TRACKER_CONFIG)
    try:
        session.start_pass(path=path, preroll=0.3)
        deadline = time.monotonic() + 20
        while session.samples < 160 and time.monotonic() < deadline:
            session.step(0.01)
        first = session.finish_pass()
    finally:
        session.close()
    log = tmp_path / "duo.devlog.jsonl"
    assert devlog_paths_for(path, 1) == [log] and log.exists()
    head = json.loads(path.read_text().splitlines()[0])
    assert head["devlogs"] == [{"file": "duo.devlog.jsonl", "device": f"tracker:fastrak:{sim.path}",
                                "take_start": 0.3}]
    assert [t["devlog"] for t in head["tracks"]] == ["duo.devlog.jsonl"] * 2
    assert Take.load(path).devlogs == [log]
    reader = LogReader(log)
    assert reader.header["device"] == "tracker" and reader.header["take_start"] == 0.3
    assert len(reader.chunks()) >= sum(len(t.times) for t in first.tracks) // 2  # the pre-roll's too
    # The log replayed into the rig, as fast as possible, makes the take again.
    rig = tmp_path / "duo.json"
    lr.save(rig)
    again = tmp_path / "again.take.jsonl"
    rc = main(["replay", str(log), "--rig", str(rig), "--headless", "--speed", "0", "--record", str(again)])
    assert rc == 0, capsys.readouterr().err
    a, b = Take.load(path), Take.load(again)
    _same_tracks(a, b, prefix=True)
    _same_poses(a, b)
    # The re-made take has its own log: a copy of what it replayed, the same take start.
    assert b.devlogs == [tmp_path / "again.devlog.jsonl"] and LogReader(b.devlogs[0]).header["take_start"] == 0.3
    # take info lists the log, and which track came from it.
    capsys.readouterr()
    assert main(["take", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"device log {log}" in out and "body: " in out and "log duo.devlog.jsonl" in out
    # A take's name is taken while any log of it is there.
    path.unlink()
    assert free_take_path(path) == tmp_path / "duo-2.take.jsonl"


@pytest.mark.slow
def test_cli_two_devices_keep_one_log_each(sims, tmp_path, no_user_config, capsys):
    a, b = sims("ttyA", stations=(1,)), sims("ttyB", stations=(1,))
    lr = layered_wave(("device=1", "device=2"))
    rig = tmp_path / "two.json"
    lr.save(rig)
    take = tmp_path / "two.take.jsonl"
    rc = main(["live", "--rig", str(rig), "--device", f"tracker:fastrak:{a.path}", "--device",
               f"tracker:fastrak:{b.path}", "--headless", "--duration", "1.5", "--record", str(take)])
    assert rc == 0, capsys.readouterr().err
    logs = [tmp_path / "two.dev1.devlog.jsonl", tmp_path / "two.dev2.devlog.jsonl"]
    first = Take.load(take)
    assert first.devlogs == logs and all(p.exists() for p in logs)
    assert [t.devlog for t in first.tracks] == ["two.dev1.devlog.jsonl", "two.dev2.devlog.jsonl"]
    assert [x["device"] for x in first.header["devlogs"]] == [f"tracker:fastrak:{a.path}",
                                                               f"tracker:fastrak:{b.path}"]
    again = tmp_path / "again.take.jsonl"
    rc = main(["replay", *map(str, logs), "--rig", str(rig), "--headless", "--speed", "0", "--record", str(again)])
    assert rc == 0, capsys.readouterr().err
    second = Take.load(again)
    _same_tracks(first, second, prefix=True)
    _same_poses(first, second)
    assert second.devlogs == [tmp_path / "again.dev1.devlog.jsonl", tmp_path / "again.dev2.devlog.jsonl"]
    # A log that is there already is never overwritten: the take is refused before anything is written.
    taken = tmp_path / "taken.take.jsonl"
    (tmp_path / "taken.dev2.devlog.jsonl").write_text("mine\n")
    rc = main(["replay", *map(str, logs), "--rig", str(rig), "--headless", "--speed", "0", "--record", str(taken)])
    err = capsys.readouterr().err
    assert rc == 2 and "taken.dev2.devlog.jsonl: a device log already exists there" in err, err
    assert not taken.exists() and (tmp_path / "taken.dev2.devlog.jsonl").read_text() == "mine\n"
    assert not (tmp_path / "taken.dev1.devlog.jsonl").exists()


def _body_take(tmp_path, lr):
    from puppet.takes.layered import Track

    t = np.linspace(0.0, 1.5, 91)
    body = Track("body", t, np.stack([0.1 * np.sin(3 * t), 0.6 + 0.05 * t, 0.2 + 0 * t], axis=1), "station=1",
                 devlog="body.devlog.jsonl")
    arm = Track("arm", np.array([0.0]), np.array([[0.0, 0.6, 0.2]]), "station=2")
    return Take.from_tracks(lr, [body, arm]).save(tmp_path / "body.take.jsonl")


@pytest.mark.slow
def test_a_pass_over_a_take_keeps_the_log_of_the_new_pass(sims, tmp_path, no_user_config, capsys):
    sim = sims(stations=(1, 2))
    lr = layered_wave()
    first = _body_take(tmp_path, lr)
    (tmp_path / "passes").mkdir()
    out = tmp_path / "passes" / "arm.take.jsonl"
    rc = main(["live", "--over", str(first), "--layer", "arm", "--preroll", "0.5", "--record", str(out),
               "--device", f"tracker:fastrak:{sim.path}", "--headless"])
    assert rc == 0, capsys.readouterr().err
    take = Take.load(out)
    log = tmp_path / "passes" / "arm.devlog.jsonl"
    assert take.devlogs == [log] and LogReader(log).header["take_start"] == 0.5
    body, arm = take.tracks
    # the new pass's track came from the device's log; the copied one says where it came from
    assert arm.devlog == "arm.devlog.jsonl" and arm.copied_from is None
    assert body.devlog is None and body.copied_from == {"take": "../body.take.jsonl", "devlog": "../body.devlog.jsonl"}
    capsys.readouterr()
    assert main(["take", "info", str(out)]) == 0
    info = capsys.readouterr().out
    assert "copied from ../body.take.jsonl" in info and "log arm.devlog.jsonl" in info
    # The pass made again from its log, over the same take: the same tracks.
    again = tmp_path / "passes" / "again.take.jsonl"
    rc = main(["live", "--over", str(first), "--layer", "arm", "--record", str(again), "--device",
               f"replay:{log}?speed=0", "--headless"])
    assert rc == 0, capsys.readouterr().err
    second = Take.load(again)
    _same_tracks(take, second, prefix=True)
    _same_poses(take, second)


@pytest.mark.slow
def test_a_scene_take_keeps_a_log_per_device_and_replays_to_the_same_take(sims, tmp_path, no_user_config,
                                                                          capsys):
    from puppet.takes.scene import SceneTake
    from scene.scenehelp import make_duet

    duet = make_duet(tmp_path)
    a, b = sims("ttyA", stations=(1,)), sims("ttyB", stations=(1,))
    take = tmp_path / "duet.take.jsonl"
    rc = main(["live", "--scene", str(duet), "--device", f"alice=tracker:fastrak:{a.path}", "--device",
               f"bob=tracker:fastrak:{b.path}", "--headless", "--duration", "1.5", "--record", str(take)])
    assert rc == 0, capsys.readouterr().err
    first = SceneTake.load(take)
    logs = [tmp_path / "duet.dev1.devlog.jsonl", tmp_path / "duet.dev2.devlog.jsonl"]
    assert first.devlogs == logs
    assert [LogReader(p).header["character"] for p in logs] == ["alice", "bob"]
    assert {t.character: t.devlog for t in first.tracks} == {"alice": "duet.dev1.devlog.jsonl",
                                                             "bob": "duet.dev2.devlog.jsonl"}
    capsys.readouterr()
    assert main(["take", "info", str(take)]) == 0
    assert "duet.dev1.devlog.jsonl" in capsys.readouterr().out
    again = tmp_path / "again.take.jsonl"
    rc = main(["replay", *map(str, logs), "--scene", str(duet), "--headless", "--speed", "0", "--record",
               str(again)])
    assert rc == 0, capsys.readouterr().err
    second = SceneTake.load(again)
    for name in ("alice", "bob"):
        (ta,), (tb,) = first.tracks_of(name), second.tracks_of(name)
        n = len(ta.times)
        assert n > 10 and len(tb.times) >= n
        np.testing.assert_allclose(tb.times[:n], ta.times, atol=2.5e-6)
        np.testing.assert_allclose(tb.handles[:n], ta.handles, atol=1e-9)
        np.testing.assert_allclose(second.poses(name).rotations[:len(first)],
                                   first.poses(name).rotations, atol=1e-12)


def test_a_layered_take_whose_header_was_cut_names_its_logs(tmp_path):
    path = tmp_path / "cut.take.jsonl"
    path.write_text('{"format": "puppet-take", "version": 2, "rig": {"layers": [')
    for name in ("cut.dev1.devlog.jsonl", "cut.dev2.devlog.jsonl"):
        (tmp_path / name).write_text(json.dumps({"format": "puppet-devlog", "version": 1, "device": "tracker",
                                                 "take_start": 0.0}) + "\n")
    with pytest.raises(FileFormatError) as err:
        Take.load(path)
    text = str(err.value)
    assert (f"puppet replay {tmp_path / 'cut.dev1.devlog.jsonl'} {tmp_path / 'cut.dev2.devlog.jsonl'} "
            "--rig RIG --speed 0 --headless --record NEW") in text
    assert "RIG: the layered rig" in text and "--scene SCENE" in text


def test_bad_devlogs_in_a_layered_header_are_named(tmp_path):
    lr = layered_wave()
    path = _body_take(tmp_path, lr)
    lines = path.read_text().splitlines()
    head = json.loads(lines[0])
    head["devlogs"] = [{"device": "x"}]
    path.write_text("\n".join([json.dumps(head)] + lines[1:]) + "\n")
    with pytest.raises(FileFormatError, match=r"body\.take\.jsonl:1: devlogs\[0\]\.file"):
        Take.load(path)
    head["devlogs"] = []
    head["tracks"][0]["copied_from"] = "somewhere"
    path.write_text("\n".join([json.dumps(head)] + lines[1:]) + "\n")
    with pytest.raises(FileFormatError, match=r"tracks\[0\]\.copied_from"):
        Take.load(path)


def test_several_files_to_replay_are_device_logs(tmp_path):
    take = _body_take(tmp_path, layered_wave())
    res = subprocess.run([sys.executable, "-m", "puppet", "replay", str(take), str(take), "--headless"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "plays back alone" in res.stderr


def test_a_scene_take_cut_and_damaged_is_repaired_track_by_track(tmp_path):
    from puppet.scene import Scene
    from puppet.takes import repair
    from puppet.takes.scene import SceneTake
    from scene.scenehelp import make_duet, scene_take

    take = scene_take(Scene.load(make_duet(tmp_path)))
    path = take.save(tmp_path / "duet.take.jsonl")
    lines = path.read_bytes().split(b"\n")
    damaged = b"\n".join(lines[:20] + [b'{"t": 0.1, "track": 1, "hand'] + lines[20:])
    path.write_bytes(damaged[:-30])  # a damaged line in the middle, the last line cut
    with pytest.raises(FileFormatError, match=r"duet\.take\.jsonl:21: .*take repair"):
        SceneTake.load(path)
    report = repair(path)
    assert report.changed and report.truncated and [n for n, _ in report.dropped_lines] == [21]
    assert [name for name, _ in report.tracks] == ["alice/main", "bob/main"]
    back = SceneTake.load(path)
    assert not back.truncated and back.driven() == ["alice", "bob"]
    n = sum(len(t.times) for t in take.tracks)
    assert sum(len(t.times) for t in back.tracks) == n - 1  # only the cut sample is gone
