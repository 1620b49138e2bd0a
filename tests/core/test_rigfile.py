"""Rig files: round trip, atomic saves, and errors that name the file and field."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from conftest import random_rig
from puppet import FileFormatError, Pose, Rig, characters, rigs


def test_round_trip_gives_identical_poses(tmp_path, wave):
    wave.kernel = "cubic"
    wave.smoothing = 0.01
    path = tmp_path / "w.json"
    wave.save(path)
    back = Rig.load(path)
    assert back.settings == wave.settings and len(back) == len(wave) and back.character == "humanoid"
    xs = np.random.default_rng(3).uniform(-1, 1, (50, 3)) + [0, 1.3, 0.4]
    np.testing.assert_array_equal(back.worlds_at(xs), wave.worlds_at(xs))


def test_embedded_character_round_trip(tmp_path, rng):
    rig = random_rig(rng, m=7, n=5)
    path = tmp_path / "r.json"
    rig.save(path)
    data = json.loads(path.read_text())
    assert isinstance(data["character"], dict)
    back = Rig.load(path)
    assert back.character is None
    x = [0.1, 0.2, 0.3]
    np.testing.assert_array_equal(back.world_at(x), rig.world_at(x))


def test_save_is_atomic_and_keeps_the_old_file_on_failure(tmp_path, wave, monkeypatch):
    path = tmp_path / "w.json"
    wave.save(path)
    before = path.read_text()
    os.chmod(path, 0o640)
    wave.remove_key(0)

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(OSError):
        wave.save(path)
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["w.json"]  # no temporary left behind
    monkeypatch.undo()
    wave.save(path)
    assert oct(path.stat().st_mode & 0o777) == "0o640"  # the file's mode survives a save
    assert len(Rig.load(path)) == 5


def _write(tmp_path, data, name="bad.json"):
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else json.dumps(data))
    return p


def good():
    return json.loads(rigs.path("wave").read_text())


@pytest.mark.parametrize(
    "mutate,field,text",
    [
        (lambda d: d.update(format="other"), "format", "not a puppet rig"),
        (lambda d: d.update(version=7), "version", "must be the number 1, got 7"),
        (lambda d: d.update(version="1"), "version", 'must be the number 1, got "1"'),
        (lambda d: d.update(character="dragon"), "character", "unknown built-in character"),
        (lambda d: d["keys"][3].update(position=[1, 2]), "keys[3].position", "expected a list of 3 numbers"),
        (lambda d: d["keys"][1].update(root=[0, "x", 0]), "keys[1].root", "numbers"),
        (lambda d: d["keys"][2]["rotations"].update(tail=np.eye(3).tolist()), "keys[2].rotations.tail",
         "unknown joint"),
        (lambda d: d["keys"][3]["rotations"].update(r_knee=[[1, 0, 0], [0, 0.3, 0], [0, 0, 1]]),
         "keys[3].rotations.r_knee", "not a rotation"),
        (lambda d: d["keys"][4]["rotations"].update(head=[[1, 0], [0, 1]]), "keys[4].rotations.head",
         "expected a 3×3 matrix"),
        (lambda d: d["keys"][5].update(position=d["keys"][0]["position"]), "keys[5].position", "same position"),
        (lambda d: d["settings"].update(kernel="gaussian"), "settings.kernel",
         'one of "linear", "cubic", got "gaussian"'),
    ],
)
def test_bad_rig_files_name_the_field(tmp_path, mutate, field, text):
    data = good()
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(FileFormatError) as err:
        Rig.load(path)
    msg = str(err.value)
    assert str(path) in msg and field in msg and text in msg, msg
    assert "\n" not in msg


def test_not_json_names_the_line(tmp_path):
    path = _write(tmp_path, '{"format": "puppet-rig",\n "version": 1,\n oops}')
    with pytest.raises(FileFormatError, match=r"bad.json:3: not valid JSON"):
        Rig.load(path)
    with pytest.raises(FileFormatError, match="no such file"):
        Rig.load(tmp_path / "missing.json")
    binary = tmp_path / "bin.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(FileFormatError, match="not a text file"):
        Rig.load(binary)


def test_api_errors_name_the_argument(wave):
    with pytest.raises(ValueError, match="position: must be finite"):
        wave.pose_at([0, np.nan, 0])
    with pytest.raises(ValueError, match=r"position: must have shape \(3,\)"):
        wave.world_at([0, 1])
    with pytest.raises(ValueError, match="positions: row 1 is not finite"):
        wave.poses_at([[0, 0, 0], [np.inf, 0, 0]])
    with pytest.raises(ValueError, match=r"pose: rotations must have shape \(17, 3, 3\)"):
        wave.set_key([0, 0, 0], Pose([0, 0, 0], np.eye(3)[None]))
    bad = characters.load("humanoid").rest_pose()
    bad.rotations[6] *= 2
    with pytest.raises(ValueError, match=r"pose.rotations\[6\] \(l_elbow\): not a rotation"):
        wave.set_key([0, 0, 0], bad)
    with pytest.raises(ValueError, match="smoothing"):
        wave.smoothing = -1
    with pytest.raises(ValueError, match="kernel"):
        wave.kernel = "gauss"


def test_single_queries_take_any_float64_vector_and_name_every_bad_one(wave):
    """world_at / pose_at / masked_at hand float64 vectors to the kernel as they are: any strides, read-only."""
    x = np.array([0.05, 1.3, 0.42])
    want = wave.world_at(x)
    strided = np.array([0.05, 9.0, 1.3, 9.0, 0.42])[::2]
    frozen = x.copy()
    frozen.flags.writeable = False
    for same in (x.tolist(), tuple(x), strided, frozen, x.astype(">f8")):
        np.testing.assert_array_equal(wave.world_at(same), want)
        np.testing.assert_array_equal(wave.pose_at(same).rotations, wave.pose_at(x).rotations)
        np.testing.assert_array_equal(wave.masked_at(same)[1], wave.masked_at(x)[1])
    shapes = {"(2,)": [0.0, 1.0], "(4,)": np.zeros(4), "(3, 1)": np.zeros((3, 1)), "(1, 3)": np.zeros((1, 3)),
              "()": np.array(1.0), "(6,)": np.zeros(12)[::2]}
    for query in (wave.world_at, wave.pose_at, wave.masked_at):
        for shape, bad in shapes.items():
            with pytest.raises(ValueError, match=rf"^position: must have shape \(3,\), got {re.escape(shape)}$"):
                query(bad)
        for bad in (np.array([0.0, np.inf, 0.0]), np.array([9.0, np.nan, 1.0, 2.0])[1:], [0, np.nan, 0]):
            with pytest.raises(ValueError, match=r"^position: must be finite, got \["):
                query(bad)
        with pytest.raises(ValueError, match=r"^position: must be 3 numbers"):
            query("abc")
    # A bad query leaves the rig working.
    np.testing.assert_array_equal(wave.world_at(x), want)


def test_world_at_fills_a_given_out_and_names_a_bad_one(wave):
    """world_at(x, out=buf) fills and returns buf, identical to world_at(x); a wrong buffer is one line."""
    x = np.array([0.05, 1.3, 0.42])
    want = wave.world_at(x)
    buf = np.full(want.shape, np.nan)
    assert wave.world_at(x, out=buf) is buf
    np.testing.assert_array_equal(buf, want)
    frozen = np.empty(want.shape)
    frozen.flags.writeable = False
    m = len(wave.skeleton)
    bad_outs = (np.empty(want.shape, np.float32), np.empty((m - 1, 4, 4)), np.empty((m, 4, 3)),
                np.empty(want.shape, order="F"), np.empty((m, 4, 8))[:, :, :4], np.empty(want.shape)[::-1],
                np.empty(16 * m), np.empty((1, m, 4, 4)), want.tolist(), frozen)
    for bad in bad_outs:
        with pytest.raises(ValueError, match=rf"^out: must be a writeable C-contiguous float64 array of shape "
                                             rf"\({m}, 4, 4\)$"):
            wave.world_at(x, out=bad)
    # The handle's errors stay the handle's, and the rig keeps working.
    with pytest.raises(ValueError, match=r"^position: must have shape \(3,\), got \(2,\)$"):
        wave.world_at([0.0, 1.0], out=buf)
    np.testing.assert_array_equal(wave.world_at(x, out=buf), want)
    # Through the full pose (a mask) the same.
    wave.set_mask(wave.skeleton.joints[:5])
    np.testing.assert_array_equal(wave.world_at(x, out=buf), wave.world_at(x))
    with pytest.raises(ValueError, match=r"^out: must be"):
        wave.world_at(x, out=np.empty((m, 4, 4))[::-1])


def test_single_queries_agree_across_threads_and_beyond_the_stack_scratch(rng):
    """Single queries keep their scratch on the calling thread's stack (_kernels.STACK_FLOATS; larger
    rigs allocate): threads querying at once get exactly the serial results, and a rig too large
    for the stack scratch gives the batch's results."""
    import threading

    from puppet.engine import _kernels

    rig = random_rig(rng, m=24, n=12)
    xs = rng.uniform(-1, 1, size=(64, 3))
    want = rig.worlds_at(xs)
    got = np.empty((4, *want.shape))

    def worker(t):
        for _ in range(20):
            for i, x in enumerate(xs):
                got[t, i] = rig.world_at(x)

    threads = [threading.Thread(target=worker, args=(t,)) for t in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for t in range(4):
        np.testing.assert_array_equal(got[t], want)
    big = random_rig(rng, m=200, n=400)
    k, q = 3 + 9 * 200, 400 + 4
    assert _kernels.single_work_size(k, q) + k > _kernels.STACK_FLOATS  # world_one's scratch is allocated
    xs = rng.uniform(-1, 1, size=(3, 3))
    for x, w, p in zip(xs, big.worlds_at(xs), big.poses_at(xs).rotations, strict=True):
        np.testing.assert_array_equal(big.world_at(x), w)
        np.testing.assert_array_equal(big.pose_at(x).rotations, p)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "puppet", *args], capture_output=True, text=True, timeout=120)


@pytest.mark.slow
def test_cli_reports_bad_rig_in_one_line(tmp_path):
    data = good()
    data["keys"][3]["rotations"]["l_knee"] = [[2, 0, 0], [0, 1, 0], [0, 0, 1]]
    path = _write(tmp_path, data)
    for cmd in (["rig", "check", str(path)], ["rig", "info", str(path)],
                ["rig", "pose", str(path), "--handle", "0,1,0"]):
        r = run_cli(*cmd)
        assert r.returncode == 2, r
        assert "Traceback" not in r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "keys[3].rotations.l_knee" in lines[0] and str(path) in lines[0]
    r = run_cli("rig", "info", "no-such-rig")
    assert r.returncode == 2 and "built-in rigs: " in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_cli_pose_prints_the_rig_pose(tmp_path, wave):
    r = run_cli("rig", "pose", "wave", "--handle", "0.1,1.4,0.5")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    pose = wave.pose_at([0.1, 1.4, 0.5])
    np.testing.assert_allclose(out["root"], pose.root, atol=1e-8)
    np.testing.assert_allclose(out["rotations"]["r_elbow"], pose.rotations[wave.skeleton.index("r_elbow")], atol=1e-8)
