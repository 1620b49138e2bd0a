"""Device → handle: rate integration per real time, position control, calibration, One Euro."""

from __future__ import annotations

import numpy as np
import pytest

from puppet.devices.base import Chunk, Sample
from puppet.devices.mapping import (
    AbsoluteMapping,
    Calibration,
    OneEuroFilter,
    PositionMapping,
    RateMapping,
    axis_matrix,
    mapping_for,
    shape,
    unshape,
)
from puppet.devices.spacemouse import SpaceMouseParser
from puppet.errors import PuppetError


def sm(t, axes, buttons=()):
    return Sample(t=t, kind="spacemouse", axes=np.asarray(axes, float), buttons=tuple(buttons))


def push_profile(t):
    """A smooth push right and back (raw counts over time): a hand on the cap."""
    tx = np.where((t > 0.2) & (t < 1.4), 300 * np.sin(np.pi * (t - 0.2) / 1.2) ** 2, 0.0)
    ty = np.where((t > 0.5) & (t < 1.1), -150 * np.sin(np.pi * (t - 0.5) / 0.6), 0.0)
    return tx, ty


def run_device(rate_hz, split):
    """Reports of the motion at ``rate_hz`` through the real parser into a RateMapping."""
    parser = SpaceMouseParser()
    m = RateMapping(gain=0.8, dead_zone=0.05, curve=2.0, frame="world", centre=(0, 1, 0))
    period = 1.0 / rate_hz
    times = np.arange(0.0, 2.0, period)
    tx, ty = push_profile(times)
    for t, x, y in zip(times, tx, ty, strict=True):
        raw = [int(round(x)), int(round(y)), 0]
        data = bytes([1]) + b"".join(v.to_bytes(2, "little", signed=True) for v in raw)
        for s in parser.feed(Chunk(float(t), data)):
            m.update(s)
        if split:
            for s in parser.feed(Chunk(float(t) + period / 2, bytes(7)[:0] + bytes([2]) + bytes(6))):
                m.update(s)
    return m.handle.copy()


def expected_end():
    """The exact integral of the shaped velocity of ``push_profile``."""
    t = np.linspace(0.0, 2.0, 200001)
    tx, ty = push_profile(t)
    v = 0.8 * shape(np.stack([tx, ty]) / 350.0, 0.05, 2.0)
    dt = t[1] - t[0]
    # view frame: x = tx, y = -tz, z = ty
    return np.array([0.0, 1.0, 0.0]) + np.array([np.trapezoid(v[0], dx=dt), 0.0, np.trapezoid(v[1], dx=dt)])


def test_rate_integration_is_per_real_time_not_per_report():
    a = run_device(62.5, split=False)
    b = run_device(125.0, split=False)
    exact = expected_end()
    assert abs(exact[0] - 1 * 0) > 0.1  # the motion moves the handle a good way
    np.testing.assert_allclose(a, b, atol=5e-4)
    np.testing.assert_allclose(a, exact, atol=1e-3)
    np.testing.assert_allclose(b, exact, atol=1e-3)


def test_split_model_integrates_like_combined():
    np.testing.assert_allclose(run_device(62.5, split=True), run_device(62.5, split=False), atol=1e-3)


def test_silence_holds_the_last_deflection_then_times_out():
    m = RateMapping(gain=1.0, dead_zone=0.0, curve=1.0, frame="world", centre=(0, 0, 0), hold_timeout=1.0)
    m.update(sm(0.0, [0.5, 0, 0, 0, 0, 0]))
    m.update(sm(0.01, [0.5, 0, 0, 0, 0, 0]))
    # a steady cap may go quiet: the handle keeps moving at 0.5 m/s when advanced
    m.advance(0.51)
    assert m.handle[0] == pytest.approx(0.255)
    m.advance(5.0)  # ...but not for ever: 1 s after the last report it stops
    assert m.handle[0] == pytest.approx(0.505)
    m.advance(6.0)
    assert m.handle[0] == pytest.approx(0.505)


def test_hold_forever_with_zero_timeout_and_release_stops():
    m = RateMapping(gain=1.0, dead_zone=0.0, curve=1.0, frame="world", centre=(0, 0, 0), hold_timeout=0)
    m.update(sm(0.0, [0, 0, -0.2, 0, 0, 0]))  # -tz = up
    for t in np.arange(0.1, 3.01, 0.1):
        m.advance(t)
    assert m.handle[1] == pytest.approx(0.6)
    m.release()
    m.advance(4.0)
    assert m.handle[1] == pytest.approx(0.6)


def test_zero_reports_on_release_stop_the_handle():
    m = RateMapping(gain=1.0, dead_zone=0.0, curve=1.0, frame="world", centre=(0, 0, 0))
    for i in range(10):
        m.update(sm(i * 0.016, [1, 0, 0, 0, 0, 0]))
    for i in range(10, 13):
        m.update(sm(i * 0.016, [0, 0, 0, 0, 0, 0]))
    x = m.handle[0]
    m.advance(10.0)
    assert m.handle[0] == x
    assert x == pytest.approx(9 * 0.016 + 0.008)


def test_dead_zone_and_curve():
    assert shape([0.04, -0.04], 0.05, 2.0).tolist() == [0.0, 0.0]
    assert shape([1.0, -1.0], 0.05, 2.0).tolist() == [1.0, -1.0]
    assert shape([0.525], 0.05, 1.0)[0] == pytest.approx(0.5)
    assert shape([0.525], 0.05, 2.0)[0] == pytest.approx(0.25)
    v = np.array([0.01, -0.3, 0.9])
    np.testing.assert_allclose(shape(unshape(v, 0.1, 2.0), 0.1, 2.0), v)
    m = RateMapping(gain=1.0, dead_zone=0.1, frame="world", centre=(0, 0, 0))
    for i in range(100):
        m.update(sm(i * 0.01, [0.08, -0.09, 0.05, 0, 0, 0]))  # a resting hand: all inside the dead zone
    assert m.handle.tolist() == [0.0, 0.0, 0.0]


def test_axis_frame_hid_to_y_up():
    m = axis_matrix()
    # HID +X right -> +x; +Y toward the user -> +z; +Z down -> -y
    np.testing.assert_array_equal(m @ [1, 0, 0, 0, 0, 0], [1, 0, 0])
    np.testing.assert_array_equal(m @ [0, 1, 0, 0, 0, 0], [0, 0, 1])
    np.testing.assert_array_equal(m @ [0, 0, 1, 0, 0, 0], [0, -1, 0])
    assert np.linalg.det(m[:, :3]) == pytest.approx(1.0)  # a rotation: handedness kept
    custom = axis_matrix({"y": "rx", "z": "none"})
    np.testing.assert_array_equal(custom @ [0, 0, 0, 0.5, 0, 0], [0, 0.5, 0])
    with pytest.raises(PuppetError, match="not an axis"):
        axis_matrix({"x": "tw"})


def test_camera_frame_rotates_push_direction():
    m = RateMapping(gain=1.0, dead_zone=0.0, curve=1.0, frame="camera", centre=(0, 0, 0))
    # camera orbited 90° about +Y: its right is world -Z
    m.camera = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    m.update(sm(0.0, [1, 0, 0, 0, 0, 0]))
    m.update(sm(0.01, [1, 0, 0, 0, 0, 0]))
    np.testing.assert_allclose(m.handle, [0, 0, -0.01], atol=1e-12)
    w = RateMapping(gain=1.0, dead_zone=0.0, curve=1.0, frame="world", centre=(0, 0, 0))
    w.camera = m.camera
    w.update(sm(0.0, [1, 0, 0, 0, 0, 0]))
    w.update(sm(0.01, [1, 0, 0, 0, 0, 0]))
    np.testing.assert_allclose(w.handle, [0.01, 0, 0], atol=1e-12)


def test_bounds_clamp_the_handle():
    m = RateMapping(gain=1.0, dead_zone=0.0, curve=1.0, frame="world", centre=(0, 0, 0),
                    bounds=[[-0.1, -1, -1], [0.1, 1, 1]])
    for i in range(100):
        m.update(sm(i * 0.016, [1, 0, 0, 0, 0, 0]))
    assert m.handle[0] == pytest.approx(0.1)


def test_position_mapping_springs_back():
    m = PositionMapping(scale=0.3, dead_zone=0.0, frame="world", centre=(0, 1, 0.5))
    np.testing.assert_allclose(m.update(sm(0.0, [0.5, 0, -1, 0, 0, 0])), [0.15, 1.3, 0.5])
    np.testing.assert_allclose(m.update(sm(0.1, [0, 0, 0, 0, 0, 0])), [0, 1, 0.5])


def test_buttons_fire_actions_on_press_and_controls():
    m = RateMapping(buttons={0: "set_key", 1: "record"}, controls={"orbit": "-rz"}, dead_zone=0.0, curve=1.0)
    m.update(sm(0.0, [0] * 6, [0]))
    assert m.actions == ("set_key",) and m.held == {"set_key"}
    m.update(sm(0.1, [0] * 6, [0]))
    assert m.actions == ()  # held, not pressed again
    m.update(sm(0.2, [0, 0, 0, 0, 0, 0.5], [0, 1]))
    assert m.actions == ("record",)
    assert m.control_values["orbit"] == pytest.approx(-0.5)
    m.update(sm(0.3, [0] * 6, []))
    assert m.held == frozenset()


def test_samples_without_axes_are_ignored():
    m = RateMapping()
    assert m.update(Sample(t=0.0, kind="spacemouse")) is None


# -- One Euro ------------------------------------------------------------------------
def test_one_euro_reduces_jitter_and_follows_fast_motion():
    rng = np.random.default_rng(1)
    t = np.arange(0, 4, 1 / 120)
    still = np.zeros((len(t), 3)) + [0.1, 1.0, 0.2]
    noisy = still + rng.normal(0, 0.002, still.shape)
    f = OneEuroFilter(min_cutoff=1.0, beta=0.007)
    out = np.array([f.filter(ti, xi) for ti, xi in zip(t, noisy, strict=True)])
    # jitter (frame-to-frame motion) is cut hard, and the filtered point stays on the truth
    assert np.diff(out[240:], axis=0).std() < 0.1 * np.diff(noisy[240:], axis=0).std()
    np.testing.assert_allclose(out[240:].mean(axis=0), still[0], atol=1e-3)
    # fast motion: a high beta keeps the lag small
    moving = np.stack([np.sin(2 * np.pi * t), np.zeros_like(t), np.zeros_like(t)], axis=1)
    lags = {}
    for beta in (0.0, 5.0):
        f = OneEuroFilter(min_cutoff=1.0, beta=beta)
        out = np.array([f.filter(ti, xi) for ti, xi in zip(t, moving, strict=True)])
        lags[beta] = np.abs(out - moving)[120:].max()
    assert lags[5.0] < 0.5 * lags[0.0]


def test_one_euro_first_sample_passes_and_reset():
    f = OneEuroFilter()
    np.testing.assert_array_equal(f.filter(0.0, [1, 2, 3]), [1, 2, 3])
    assert not np.allclose(f.filter(0.01, [2, 2, 3]), [2, 2, 3])
    np.testing.assert_array_equal(f.filter(0.01, [9, 9, 9]), f.filter(0.01, [8, 8, 8]))  # same t: no change
    f.reset()
    np.testing.assert_array_equal(f.filter(5.0, [7, 7, 7]), [7, 7, 7])
    with pytest.raises(PuppetError):
        OneEuroFilter(min_cutoff=0)


# -- calibration -----------------------------------------------------------------------
def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def test_calibration_fit_recovers_similarity():
    rng = np.random.default_rng(7)
    rot = random_rotation(rng)
    d = rng.uniform(-0.5, 0.5, (6, 3))
    s = 0.0254 * d @ rot.T + [0.1, 0.9, -0.3]  # inches-ish scale
    cal = Calibration.fit(d, s + rng.normal(0, 1e-5, s.shape))
    assert cal.scale == pytest.approx(0.0254, rel=1e-3)
    np.testing.assert_allclose(cal.rotation, rot, atol=1e-2)
    np.testing.assert_allclose(cal.apply(d), s, atol=1e-4)
    assert cal.rms_error < 1e-4
    # batched apply keeps the leading shape
    assert cal.apply(d.reshape(2, 3, 3)).shape == (2, 3, 3)


def test_calibration_axis_remap_z_up_to_y_up():
    zup_to_yup = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    d = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    cal = Calibration.fit(d, d @ zup_to_yup.T)
    np.testing.assert_allclose(cal.apply([0, 0, 1]), [0, 1, 0], atol=1e-9)


def test_calibration_one_and_two_points():
    one = Calibration.fit([[1, 2, 3]], [[0, 1, 0]])
    assert one.scale == 1.0
    np.testing.assert_allclose(one.apply([1, 2, 3]), [0, 1, 0])
    two = Calibration.fit([[0, 0, 0], [0, 0, 10]], [[1, 1, 1], [1, 1, 2]])
    assert two.scale == pytest.approx(0.1)
    np.testing.assert_allclose(two.apply([0, 0, 5]), [1, 1, 1.5])


def test_calibration_refuses_collinear_points_and_bad_rotation():
    with pytest.raises(PuppetError, match="one line"):
        Calibration.fit([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    with pytest.raises(PuppetError, match="rotation"):
        Calibration(rotation=np.diag([1.0, 1.0, -1.0]))


def test_calibration_dict_round_trip():
    rng = np.random.default_rng(3)
    cal = Calibration(0.5, random_rotation(rng), [1, 2, 3])
    back = Calibration.from_dict(cal.to_dict())
    p = rng.normal(size=(4, 3))
    np.testing.assert_allclose(back.apply(p), cal.apply(p))
    with pytest.raises(PuppetError, match="calibration.offset"):
        Calibration.from_dict({"offset": [1, 2]}, "cfg.toml")


def test_absolute_mapping_calibrates_filters_and_picks_station():
    cal = Calibration(0.01, None, [0, 1, 0])  # centimetres -> metres
    m = AbsoluteMapping(cal, OneEuroFilter(), station=2)
    s1 = Sample(t=0.0, kind="tracker", position=np.array([10.0, 0, 0]), station=1)
    s2 = Sample(t=0.0, kind="tracker", position=np.array([10.0, 0, 0]), station=2)
    assert m.update(s1) is None
    np.testing.assert_allclose(m.update(s2), [0.1, 1, 0])
    assert m.update(Sample(t=0.1, kind="tracker")) is None


def test_mapping_for_picks_by_kind_and_mode():
    cfg = {"spacemouse": {"mode": "position", "scale": 0.2}, "tracker": {"filter": {"enabled": False}}}
    assert isinstance(mapping_for("spacemouse", {}), RateMapping)
    pm = mapping_for("spacemouse", cfg)
    assert isinstance(pm, PositionMapping) and pm.scale == 0.2
    tm = mapping_for("tracker", cfg)
    assert isinstance(tm, AbsoluteMapping) and tm.filter is None
    assert isinstance(mapping_for("depthcam", {}).filter, OneEuroFilter)
    with pytest.raises(PuppetError, match="mode"):
        mapping_for("spacemouse", {"spacemouse": {"mode": "joystick"}})


def test_one_euro_matches_the_papers_algorithm():
    """Oracle: the per-axis pseudo-code of Casiez et al. 2012, with the vector speed for the cutoff."""
    import math

    def alpha(rate, cutoff):
        tau = 1.0 / (2 * math.pi * cutoff)
        return 1.0 / (1.0 + tau * rate)

    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.004, 0.012, 200))
    x = np.cumsum(rng.normal(0, 0.01, (200, 3)), axis=0)
    f = OneEuroFilter(min_cutoff=1.5, beta=0.3, d_cutoff=2.0)
    got = np.array([f.filter(ti, xi) for ti, xi in zip(t, x, strict=True)])
    x_hat, dx_hat = x[0].copy(), np.zeros(3)
    want = [x_hat.copy()]
    for i in range(1, 200):
        rate = 1.0 / (t[i] - t[i - 1])
        dx = (x[i] - x_hat) * rate
        dx_hat = dx_hat + alpha(rate, 2.0) * (dx - dx_hat)
        cutoff = 1.5 + 0.3 * np.linalg.norm(dx_hat)
        x_hat = x_hat + alpha(rate, cutoff) * (x[i] - x_hat)
        want.append(x_hat.copy())
    np.testing.assert_allclose(got, np.array(want), rtol=1e-12, atol=1e-14)
