"""The command line: puppet export, puppet take info/repair, puppet plot."""

from __future__ import annotations

import json

import numpy as np
import pytest

from puppet.takes import Take, TakeWriter


@pytest.fixture
def recorded(tmp_path, rig, helpers):
    """A take as a live session writes it: device, device log, a gap and a marker."""
    t, h = helpers.sweep(120)
    path = tmp_path / "perf.take.jsonl"
    (tmp_path / "perf.devlog.jsonl").write_text("{}\n")
    with TakeWriter(path, rig, {"kind": "spacemouse", "spec": "spacemouse:/dev/hidraw0", "model": "SpaceMouse"},
                    devlog=tmp_path / "perf.devlog.jsonl") as w:
        for i in range(len(t)):
            if i == 40:
                w.add_event(t[i], "gap_start")
            if i == 50:
                w.add_event(t[i], "gap_end")
            if i == 70:
                w.add_event(t[i], "marker", label="spin")
            w.add_sample(t[i], h[i])
    return path


def test_take_info(run, recorded):
    code, out, err = run("take", "info", recorded)
    assert code == 0, err
    assert "120 over 0.992 s (120.0 Hz)" in out
    assert "spacemouse:/dev/hidraw0 (SpaceMouse)" in out
    assert "perf.devlog.jsonl" in out and "(missing)" not in out
    assert "arm: character test-arm, 5 keys" in out
    assert "gap_end 1, gap_start 1, marker 1" in out
    assert "spin @ 0.583 s" in out
    code, out, _ = run("take", "info", "--json", recorded)
    info = json.loads(out)
    assert info["samples"] == 120 and info["gaps"] == [[pytest.approx(40 / 120), pytest.approx(50 / 120)]]
    assert info["rig"]["keys"] == 5 and info["devlog_exists"] is True


def test_take_repair(run, recorded):
    recorded.write_bytes(recorded.read_bytes()[:-7])
    code, out, err = run("take", "info", recorded)
    assert code == 0 and "cut off by a crash" in err and "puppet take repair" in err
    code, out, err = run("take", "repair", recorded)
    assert code == 0 and "repaired: removed a partial last line; kept 119 samples" in out
    assert recorded.with_name(recorded.name + ".orig").exists()
    code, out, err = run("take", "info", recorded)
    assert err == "" and "119 over" in out
    code, out, _ = run("take", "repair", recorded)
    assert "nothing to repair" in out


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".bvh", ".glb", ".csv"])
def test_export(run, recorded, tmp_path, suffix):
    out_path = tmp_path / f"perf{suffix}"
    code, out, err = run("export", recorded, "--out", out_path, "--fps", 24)
    assert code == 0, err
    n = len(Take.load(recorded).frame_times(24))
    assert out.strip() == f"wrote {out_path} ({n} frames at 24 fps, 0.99 s)"
    assert out_path.stat().st_size > 1000


def test_export_several_formats_at_once(run, recorded, tmp_path):
    code, out, err = run("export", recorded, "-o", tmp_path / "a.bvh", "-o", tmp_path / "a.glb", "--fps", 60)
    assert code == 0, err
    assert out.count("wrote") == 2 and (tmp_path / "a.bvh").exists() and (tmp_path / "a.glb").exists()


def test_export_with_an_edited_rig_file(run, recorded, tmp_path, helpers):
    rig = Take.load(recorded).rig
    rig.set_key(rig.keys[1].position, helpers.key_pose(rig.skeleton, -2.0, 1.4))
    rig.save(tmp_path / "edited.rig.json")
    assert run("export", recorded, "--out", tmp_path / "a.csv")[0] == 0
    code, out, err = run("export", recorded, "--out", tmp_path / "b.csv", "--rig", tmp_path / "edited.rig.json")
    assert code == 0, err
    assert "rig " in out
    a = np.genfromtxt(tmp_path / "a.csv", delimiter=",", names=True)
    b = np.genfromtxt(tmp_path / "b.csv", delimiter=",", names=True)
    assert np.abs(a["base_ry"] - b["base_ry"]).max() > 5


def test_export_errors_are_one_line(run, recorded, tmp_path, rig):
    code, out, err = run("export", recorded, "--out", tmp_path / "x.fbx")
    assert code == 2 and err.count("\n") == 1 and ".bvh" in err and ".glb" in err and ".mp4" in err
    assert err.startswith("puppet: error: ") and "Traceback" not in err
    empty = tmp_path / "empty.take.jsonl"
    TakeWriter(empty, rig).close()
    code, _, err = run("export", empty, "--out", tmp_path / "e.bvh")
    assert code == 2 and "the take has no samples" in err
    code, _, err = run("export", recorded, "--out", tmp_path / "s.bvh", "--size", "640x360")
    assert code == 2 and "--size and --poster are for .mp4/.gif" in err
    code, _, err = run("export", recorded, "--out", tmp_path / "ok.bvh", "--out", tmp_path / "x.obj")
    assert code == 2 and "x.obj" in err and not (tmp_path / "ok.bvh").exists()
    code, _, err = run("export", tmp_path / "missing.take.jsonl", "--out", tmp_path / "m.bvh")
    assert code == 2 and "no such take file" in err
    code, _, err = run("export", recorded, "--out", tmp_path / "r.bvh", "--rig", "no-such-rig")
    assert code == 2 and "no-such-rig" in err


@pytest.mark.slow
def test_plot(run, recorded, tmp_path):
    code, out, err = run("plot", recorded)
    assert code == 0, err
    assert out.strip() == f"wrote {tmp_path / 'perf.png'}"
    assert (tmp_path / "perf.png").stat().st_size > 10_000
    code, _, err = run("plot", recorded, "--out", tmp_path / "p.jpg")
    assert code == 2 and "written as .png" in err


@pytest.mark.parametrize("fps", ["0", "-5", "1001"])
def test_export_fps_out_of_range_says_the_real_range(run, recorded, tmp_path, capsys, fps):
    with pytest.raises(SystemExit) as exit_:  # a usage error: one line, no usage block
        run("export", recorded, "--out", tmp_path / "x.bvh", f"--fps={fps}")
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and f"fps must be > 0 and ≤ 1000, got {fps}" in err and "between" not in err
    assert len(err.strip().splitlines()) == 1 and "usage:" not in err, err
    assert "see 'puppet export --help'" in err
    assert not (tmp_path / "x.bvh").exists()
    # The library says the same to a script.
    from puppet.errors import PuppetError
    from puppet.export import export

    with pytest.raises(PuppetError, match="> 0 and ≤ 1000"):
        export(Take.load(recorded), tmp_path / "x.bvh", fps=float(fps))


def test_a_take_cut_inside_its_header_says_so_and_that_it_cannot_be_repaired(run, recorded):
    header = recorded.read_bytes().split(b"\n", 1)[0]
    recorded.write_bytes(header[: len(header) // 2])  # the crash hit while the header was written
    for command in ("info", "repair"):
        code, _, err = run("take", command, recorded)
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert "cut off inside its header line" in err and "cannot be repaired" in err
        assert "perf.devlog.jsonl" in err and "--record" in err  # what can still be done
    assert recorded.read_bytes() == header[: len(header) // 2]  # nothing touched
