"""Layered rigs: composition (override, additive, overlapping and empty masks, the root) and files."""

import json

import numpy as np
import pytest

from puppet import FileFormatError, Pose, Rig
from puppet.engine.rotation import from_axis_angle
from puppet.layers import LayeredRig, LayerError

ARM = ("r_shoulder", "r_elbow", "r_wrist")


def _random_pose(rng, sk, scale=0.8):
    rot = from_axis_angle(rng.normal(size=(len(sk), 3)), rng.uniform(0, scale, size=len(sk)))
    return Pose(rng.normal(scale=0.1, size=3) + sk.offsets[0], rot)


def _fill(layer, rng, n=5):
    sk = layer.rig.skeleton
    for p in rng.uniform(-0.4, 0.4, size=(n, 3)) + (0, 1.2, 0.4):
        layer.rig.set_key(p, _random_pose(rng, sk))


def _two_layers(wave, rng, mode="override", mask=ARM):
    lr = LayeredRig(wave.skeleton)
    body = lr.add_layer("body", [j for j in wave.skeleton.joints if j not in ARM])
    arm = lr.add_layer("arm", mask, mode=mode)
    _fill(body, rng)
    _fill(arm, rng)
    return lr, body, arm


def _handles(rng):
    return rng.uniform(-0.3, 0.3, size=(2, 3)) + (0, 1.2, 0.4)


def test_a_plain_rig_is_one_layer_and_saves_byte_unchanged(tmp_path, wave):
    path = tmp_path / "wave.json"
    wave.save(path)
    lr = LayeredRig.load(path)
    assert lr.names == ["main"] and lr.layers[0].mask == tuple(wave.skeleton.joints) and lr.plain
    x = np.array([0.12, 1.31, 0.42])
    np.testing.assert_allclose(lr.pose_at(x).rotations, wave.pose_at(x).rotations, atol=1e-12)
    np.testing.assert_allclose(lr.pose_at(x).root, wave.pose_at(x).root, atol=1e-12)
    again = tmp_path / "again.json"
    lr.save(again)
    assert again.read_bytes() == path.read_bytes()


def test_override_takes_each_joint_from_its_layer(wave, rng):
    lr, body, arm = _two_layers(wave, rng)
    sk = wave.skeleton
    for hs in _handles(rng)[None].repeat(4, 0) + rng.normal(scale=0.1, size=(4, 2, 3)):
        got = lr.pose_at(hs)
        below, above = body.rig.pose_at(hs[0]), arm.rig.pose_at(hs[1])
        for j, name in enumerate(sk.joints):
            want = above if name in ARM else below
            np.testing.assert_allclose(got.rotations[j], want.rotations[j], atol=1e-12)
        np.testing.assert_allclose(got.root, below.root, atol=1e-12)  # the body masks the root
        # the arm rig alone leaves the body at rest: the masks really cut
        np.testing.assert_array_equal(above.rotations[sk.index("pelvis")], np.eye(3))


def test_overlapping_masks_the_highest_layer_wins(wave, rng):
    lr, body, arm = _two_layers(wave, rng, mask=ARM + ("chest",))
    hs = _handles(rng)
    got = lr.pose_at(hs)
    j = wave.skeleton.index("chest")
    np.testing.assert_allclose(got.rotations[j], arm.rig.pose_at(hs[1]).rotations[j], atol=1e-12)
    assert not np.allclose(got.rotations[j], body.rig.pose_at(hs[0]).rotations[j])


def test_joints_in_no_mask_and_empty_masks_are_at_rest(wave, rng):
    lr = LayeredRig(wave.skeleton)
    arm = lr.add_layer("arm", ARM)
    empty = lr.add_layer("empty", [])
    _fill(arm, rng)
    _fill(empty, rng)
    hs = rng.uniform(-0.3, 0.3, size=(2, 3)) + (0, 1.2, 0.4)
    got = lr.pose_at(hs)
    rest = wave.skeleton.rest_pose()
    for j, name in enumerate(wave.skeleton.joints):
        if name not in ARM:
            np.testing.assert_array_equal(got.rotations[j], rest.rotations[j])
    np.testing.assert_array_equal(got.root, rest.root)  # nobody masks the root


def test_additive_composes_onto_what_is_below(wave, rng):
    lr, body, arm = _two_layers(wave, rng, mode="additive", mask=ARM + ("chest", "pelvis"))
    hs = _handles(rng)
    got = lr.pose_at(hs)
    below, add = body.rig.pose_at(hs[0]), arm.rig.pose_at(hs[1])
    rest = wave.skeleton.rest_pose()
    for j, name in enumerate(wave.skeleton.joints):
        if name in ARM:  # nothing below: rest · restᵀ · L = L
            want = add.rotations[j]
        elif name in ("chest", "pelvis"):
            want = below.rotations[j] @ rest.rotations[j].T @ add.rotations[j]
        else:
            want = below.rotations[j]
        np.testing.assert_allclose(got.rotations[j], want, atol=1e-12)
    np.testing.assert_allclose(got.root, below.root + add.root - rest.root, atol=1e-12)


def test_additive_on_the_same_joint_as_a_lower_layer_in_the_same_lanes(wave, rng):
    # Two layers on one joint: the additive one must see the override's result.
    lr = LayeredRig(wave.skeleton)
    a = lr.add_layer("a", ["head"])
    b = lr.add_layer("b", ["head"], mode="additive")
    _fill(a, rng)
    _fill(b, rng)
    hs = _handles(rng)
    j = wave.skeleton.index("head")
    want = a.rig.pose_at(hs[0]).rotations[j] @ b.rig.pose_at(hs[1]).rotations[j]
    np.testing.assert_allclose(lr.pose_at(hs).rotations[j], want, atol=1e-12)


def test_one_call_kernel_equals_the_layer_by_layer_batch(wave, rng):
    lr, body, arm = _two_layers(wave, rng, mode="additive", mask=ARM + ("chest",))
    hs = rng.uniform(-0.4, 0.4, size=(2, 20, 3)) + (0, 1.2, 0.4)
    batch = lr.poses_at(hs)
    for i in range(20):
        one = lr.pose_at(hs[:, i])
        np.testing.assert_allclose(batch.rotations[i], one.rotations, atol=1e-12)
        np.testing.assert_allclose(batch.root[i], one.root, atol=1e-12)


def test_handles_by_name_mute_and_solo(wave, rng):
    lr, body, arm = _two_layers(wave, rng)
    hs = _handles(rng)
    by_name = lr.pose_at({"body": hs[0], "arm": hs[1]})
    np.testing.assert_allclose(by_name.rotations, lr.pose_at(hs).rotations, atol=1e-12)
    arm.muted = True
    j = wave.skeleton.index("r_elbow")
    np.testing.assert_array_equal(lr.pose_at(hs).rotations[j], np.eye(3))
    arm.muted = False
    lr.solo = "arm"
    np.testing.assert_array_equal(lr.pose_at(hs).rotations[wave.skeleton.index("spine")], np.eye(3))
    with pytest.raises(LayerError, match="'body'.*no handle"):
        lr.solo = None
        lr.pose_at({"arm": hs[1]})


def test_ik_layer_goes_layer_by_layer(wave, rng):
    lr, body, arm = _two_layers(wave, rng)
    arm.rig.set_ik("r_wrist", ["r_shoulder", "r_elbow"])
    hs = _handles(rng)
    got = lr.pose_at(hs)
    want = arm.rig.pose_at(hs[1])
    np.testing.assert_allclose(got.rotations[wave.skeleton.index("r_elbow")],
                               want.rotations[wave.skeleton.index("r_elbow")], atol=1e-12)


def test_layered_file_round_trip(tmp_path, wave, rng):
    lr, body, arm = _two_layers(wave, rng, mode="additive")
    arm.source = "station=2"
    arm.rig.kernel = "cubic"
    path = tmp_path / "layers.json"
    lr.save(path)
    data = json.loads(path.read_text())
    assert data["version"] == 2 and [x["name"] for x in data["layers"]] == ["body", "arm"]
    back = LayeredRig.load(path)
    assert back.layer("arm").source == "station=2" and back.layer("arm").mode == "additive"
    assert back.layer("arm").rig.kernel == "cubic" and back.layer("arm").mask == ARM
    hs = _handles(rng)
    np.testing.assert_array_equal(back.pose_at(hs).rotations, lr.pose_at(hs).rotations)
    with pytest.raises(FileFormatError, match="has layers"):
        Rig.load(path)


def _layered_file(tmp_path, wave, layers):
    data = {"format": "puppet-rig", "version": 2, "character": "humanoid", "layers": layers}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


def test_mask_naming_a_missing_joint_names_the_layer(tmp_path, wave):
    path = _layered_file(tmp_path, wave, [{"name": "arm", "mask": ["r_shoulder", "tail"]}])
    with pytest.raises(FileFormatError) as err:
        LayeredRig.load(path)
    text = str(err.value)
    assert "layers[0].mask" in text and "'arm'" in text and "'tail'" in text and "fix the mask" in text
    assert "\n" not in text


def test_two_override_layers_claiming_the_root(tmp_path, wave):
    path = _layered_file(tmp_path, wave, [{"name": "body", "mask": ["pelvis", "spine"]},
                                          {"name": "hips", "mask": ["pelvis"]}])
    with pytest.raises(FileFormatError) as err:
        LayeredRig.load(path)
    text = str(err.value)
    assert "'hips'" in text and "'body'" in text and "make one layer additive" in text


def test_additive_layer_may_share_the_root(tmp_path, wave):
    path = _layered_file(tmp_path, wave, [{"name": "body", "mask": ["pelvis"]},
                                          {"name": "sway", "mask": ["pelvis"], "mode": "additive"}])
    assert LayeredRig.load(path).names == ["body", "sway"]


def test_one_handle_for_every_layer_takes_the_shared_kernel_and_gives_the_same_pose(wave, rng):
    lr, body, arm = _two_layers(wave, rng, mode="additive", mask=ARM + ("chest",))
    for x in rng.uniform(-0.3, 0.3, size=(10, 3)) + (0, 1.2, 0.4):
        shared = lr.pose_at(x)  # (3,) float64 contiguous: one handle read by every layer in the kernel
        rows = lr.pose_at(np.stack([x, x]))
        np.testing.assert_array_equal(shared.rotations, rows.rotations)
        np.testing.assert_array_equal(shared.root, rows.root)
        strided = np.stack([x, x], axis=1)[:, 0]  # not contiguous
        np.testing.assert_array_equal(lr.pose_at(strided).rotations, shared.rotations)
        np.testing.assert_array_equal(lr.pose_at(list(x)).rotations, shared.rotations)
        # and the kernel equals the layers composed one by one through their own rigs
        r, sub = body.rig.masked_at(x)
        want = wave.skeleton.rest_pose()
        want.rotations[body.rig.mask_indices] = sub
        ra, suba = arm.rig.masked_at(x)
        idx = arm.rig.mask_indices
        rest_t = np.swapaxes(wave.skeleton.rest_pose().rotations[idx], -1, -2)
        want.rotations[idx] = want.rotations[idx] @ (rest_t @ suba)  # additive: R · restᵀ · L
        np.testing.assert_allclose(shared.rotations, want.rotations, atol=1e-12)
    with pytest.raises(ValueError, match="finite"):
        lr.pose_at(np.array([np.nan, 1.0, 0.0]))


def test_a_given_pose_stands_in_for_its_layer(wave, rng):
    lr, body, arm = _two_layers(wave, rng)
    sk = wave.skeleton
    given = _random_pose(rng, sk)
    hs = _handles(rng)
    got = lr.pose_at(hs, given={"body": given})
    body_joints = body.rig.mask_indices
    np.testing.assert_allclose(got.rotations[body_joints], given.rotations[body_joints], atol=1e-12)
    np.testing.assert_allclose(got.root, given.root, atol=1e-12)  # the body masks the root
    j = arm.rig.mask_indices
    np.testing.assert_allclose(got.rotations[j], arm.rig.pose_at(hs[1]).rotations[j], atol=1e-12)
    # the one-call kernel composing onto the given pose equals the layer-by-layer path
    arm.rig.set_ik("r_wrist")  # IK: that layer goes through its rig
    slow = lr.pose_at(hs, given={"body": given})
    np.testing.assert_allclose(slow.rotations[body_joints], got.rotations[body_joints], atol=1e-12)
    arm.rig.set_ik(None)
    # a given layer above an evaluated one: composed in order, layer by layer
    lr2 = LayeredRig(sk)
    low = lr2.add_layer("low", None)
    _fill(low, rng)
    lr2.add_layer("top", ARM)
    top_pose = _random_pose(rng, sk)
    out = lr2.pose_at(hs[0], given={"top": top_pose})
    np.testing.assert_allclose(out.rotations[sk.index("r_elbow")], top_pose.rotations[sk.index("r_elbow")],
                               atol=1e-12)
    np.testing.assert_allclose(out.rotations[sk.index("spine")], low.rig.pose_at(hs[0]).rotations[sk.index("spine")],
                               atol=1e-12)


def test_a_batch_fills_with_rest_only_what_no_override_replaces_first(wave, rng):
    """The batch starts from rest only where needed: every mix of layers still composes as pose_at does."""
    sk = wave.skeleton
    lr = LayeredRig(sk)
    body = lr.add_layer("body", [j for j in sk.joints if j not in ARM + ("head",)][::2])  # runs of one joint
    sway = lr.add_layer("sway", ["chest", "head", "r_elbow"], mode="additive")  # on body, on rest, on rest
    keyless = lr.add_layer("keyless", ["neck", "l_wrist"])  # no keys: never written, stays what is below
    wrist = lr.add_layer("wrist", ["r_elbow", "r_wrist"])  # an override above the additive one
    for layer in (body, sway, wrist):
        _fill(layer, rng)
    assert len(keyless.rig) == 0
    hs = rng.uniform(-0.4, 0.4, size=(4, 30, 3)) + (0, 1.2, 0.4)
    batch = lr.poses_at(hs)
    rest = sk.rest_pose()
    untouched = [j for j, name in enumerate(sk.joints)
                 if name not in body.rig.mask + sway.rig.mask + wrist.rig.mask]
    assert untouched
    for i in (0, 13, 29):
        one = lr.pose_at(hs[:, i])
        np.testing.assert_allclose(batch.rotations[i], one.rotations, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.root[i], one.root, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(batch.rotations[i, untouched], rest.rotations[untouched])
