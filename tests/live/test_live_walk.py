"""Walking in a live session (paper §3.2): the device steers the body, the handle stays planted."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from live.helpers_live import PositionParser
from puppet import rigs, walk
from puppet.devices.base import Chunk, Device, DeviceInfo, Transport
from puppet.devices.mapping import AbsoluteMapping
from puppet.engine.placement import local_points, world_points
from puppet.errors import PuppetError
from puppet.session import LiveSession
from puppet.session.viewer import SessionSource
from puppet.takes import Take

REPO = Path(__file__).resolve().parents[2]
WAVE_LOG = REPO / "devices" / "spacemouse" / "spacenavigator-wave.jsonl"


class PathTransport(Transport):
    """A finite source of tracker positions along a path (like a replayed log at speed 0)."""

    finite = True

    def __init__(self, path, seconds=6.0, rate=120.0):
        self.points = [(i / rate, path(i / rate)) for i in range(int(seconds * rate))]
        self.i = 0

    def open(self):
        pass

    def read(self, timeout):
        if self.i >= len(self.points):
            raise EOFError
        t, p = self.points[self.i]
        self.i += 1
        return Chunk(t, np.asarray(p, dtype=np.float64).tobytes())

    def close(self):
        pass


def steering_device(path, **kw) -> Device:
    info = DeviceInfo(kind="tracker", spec="test:path", model="steering path")
    return Device(info, PathTransport(path, **kw), PositionParser()).open()


def forward_then_curve(t):
    # 1 m/s straight ahead (+Z), then a left-hand arc of radius 2 m.
    if t < 3.0:
        return (0.0, 1.0, t)
    a = (t - 3.0) / 2.0
    return (2.0 - 2.0 * math.cos(a), 1.0, 3.0 + 2.0 * math.sin(a))


def stance_slide(take) -> float:
    """Largest distance a stance foot moves while it is planted (metres)."""
    sk = take.rig.skeleton
    pos = sk.positions(take.poses())
    side = np.zeros(len(take.times), dtype=int)
    for e in take.events:
        if e.kind == "stance":
            side[e.sample_index:] = 1 if e.data.get("mirror") else 0
    feet = [sk.index("l_ankle"), sk.index("r_ankle")]
    worst, start = 0.0, 0
    for i in range(1, len(side) + 1):
        if i == len(side) or side[i] != side[start]:
            seg = pos[start:i, feet[side[start]]]
            worst = max(worst, float(np.abs(seg - seg[0]).max()))
            start = i
    return worst


def test_device_steers_the_body_and_the_stance_foot_stays_planted(tmp_path):
    rig = rigs.load("walk")
    walker = walk.Walker(rig)
    device = steering_device(forward_then_curve)
    with LiveSession(device, rig, mapping=AbsoluteMapping(), walker=walker,
                     take_path=tmp_path / "w.take.jsonl") as s:
        path = s.start_recording()
        s.run()
        assert s.ended
        with pytest.raises(PuppetError, match="not set while walking"):
            s.set_key()
    take = Take.load(path)
    assert take.header["meta"]["walk"]["feet"] == ["l_ankle", "r_ankle"]
    assert take.placements is not None
    # The body went where it was steered: about 3 m ahead, then round to the left (+X).
    end = take.placements[-1]
    assert end[1] > 3.0 and end[0] > 0.5 and end[2] > 0.5
    stances = [e for e in take.events if e.kind == "stance"]
    assert len(stances) >= 6 and any(e.data["mirror"] for e in stances)
    assert stance_slide(take) <= 1e-3  # ≤ 1 mm per stance (the target)
    # The pose depends only on the handle relative to the root: the take's local handles give it.
    world = take.poses()
    local = local_points(take.placements, world_handles := take.world_handles())
    np.testing.assert_allclose(local, take.handles, atol=1e-6)
    assert np.isfinite(world.rotations).all() and len(world_handles) == len(take)


def test_window_source_offers_the_walking_body_and_the_scene_places_the_keys(tmp_path):
    from puppet.viewer.editor import Editor

    rig = rigs.load("walk")
    walker = walk.Walker(rig, placement=(1.0, 2.0, math.pi / 2))
    device = steering_device(lambda t: (1.0 + 0.8 * t, 1.0, 2.0), seconds=2.0)
    session = LiveSession(device, rig, mapping=AbsoluteMapping(), walker=walker)
    source = SessionSource(session)
    editor = Editor(rig, handle=session.handle)
    editor.handle_source = source
    for _ in range(40):
        editor.update(1 / 60)
    assert editor.walking is not None
    pose, placement, key_rig = editor.walking
    assert np.array_equal(editor.pose.root, session.pose.root)
    scene = editor.scene()
    # Keys are drawn in the character's frame: placed by the body's ground placement.
    expected = world_points(placement, np.array([k.position for k in key_rig.keys]))
    np.testing.assert_allclose(scene.keys, expected, atol=1e-12)
    np.testing.assert_allclose(scene.worlds, rig.skeleton.world(pose), atol=1e-12)
    session.close()


@pytest.mark.slow
def test_cli_replay_walk_records_root_motion(tmp_path):
    out = tmp_path / "walk.take.jsonl"
    res = subprocess.run([sys.executable, "-m", "puppet", "replay", str(WAVE_LOG), "--walk", "--headless",
                          "--speed", "0", "--record", str(out), "--quiet"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    take = Take.load(out)
    assert take.placements is not None and take.header["rig"]["name"] == "walk"
    assert np.ptp(take.placements[:, :2], axis=0).max() > 0.2  # the body moved over the ground
    assert stance_slide(take) <= 1e-3
    res = subprocess.run([sys.executable, "-m", "puppet", "live", "--device", f"replay:{WAVE_LOG}?speed=0",
                          "--walk", "--rig", "wave", "--headless"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "walking rig" in res.stderr and "Traceback" not in res.stderr


def test_window_playback_of_a_walk_take_shows_it_as_walked(tmp_path):
    from puppet.session.viewer import SessionPlayback
    from puppet.viewer.editor import Editor

    take = walk.walk_take(walk.demo_walk(3.0, 60.0))
    path = tmp_path / "dw.take.jsonl"
    take.save(path)
    take = Take.load(path)
    editor = Editor(take.rig)
    playback = SessionPlayback(take=take)
    editor.playback = playback
    playback.play()
    playback.loop = False
    poses = take.poses()
    for _ in range(90):
        editor.update(1 / 60)  # 1.5 s into the take
    i = int(np.argmin(np.abs(take.times - take.times[0] - playback.time)))
    np.testing.assert_allclose(editor.pose.root, poses[i].root, atol=1e-12)
    assert editor.walking is not None
    np.testing.assert_allclose(editor.walking[1], take.placements[i], atol=1e-12)
    # the handle shown is the planted one, in the world
    np.testing.assert_allclose(editor.handle, take.world_handles()[i], atol=0.05)
    assert np.linalg.norm(editor.pose.root[[0, 2]]) > 0.5  # the body has walked away from the origin
