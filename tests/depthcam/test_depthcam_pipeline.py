"""The depthai side: the device pipeline as far as depthai builds it without a camera,
the stereo configuration, and hand extraction inside a real host-only depthai pipeline."""

from __future__ import annotations

import numpy as np
import pytest

import puppet.devices as devices
from puppet.devices import registry
from puppet.devices.depthcam import synthetic as S
from puppet.devices.depthcam.hand import HandSettings, extract_hands
from puppet.errors import DeviceError

dai = pytest.importorskip("depthai")
from puppet.devices.depthcam import pipeline as P  # noqa: E402
from puppet.devices.depthcam.tracking import HandParser  # noqa: E402
from puppet.devices.depthcam.transport import imgframe_chunk  # noqa: E402


def test_device_pipeline_is_refused_on_a_host_only_pipeline_with_a_clear_error():
    pipeline = dai.Pipeline(False)  # no device: depthai refuses camera nodes here
    with pytest.raises(DeviceError, match="refused the camera nodes"):
        P.build_device_pipeline(pipeline, HandSettings())
    assert len(pipeline.getAllNodes()) == 0  # nothing half-built is left behind


def test_stereo_configuration_is_what_hand_tracking_needs():
    settings = HandSettings(near=0.4, far=1.5)
    config = P.configure_stereo(dai.StereoDepthConfig(), settings)
    assert config.getDepthUnit() == dai.StereoDepthConfig.AlgorithmControl.DepthUnit.MILLIMETER
    assert config.getLeftRightCheck() and config.getSubpixel() and config.getSubpixelFractionalBits() == 3
    assert not config.getExtendedDisparity()
    assert config.getMedianFilter() == dai.StereoDepthConfig.MedianFilter.KERNEL_7x7
    post = config.postProcessing
    assert post.thresholdFilter.minRange == 360 and post.thresholdFilter.maxRange == 1800
    assert post.speckleFilter.enable
    assert P.configure_stereo(dai.StereoDepthConfig(), settings, extended=True).getExtendedDisparity()


def test_imgframes_carry_depth_intrinsics_and_timestamps_into_chunks(frames):
    depth, K, t = frames[5]
    frame = P.make_imgframe(depth, K, seq=5, device_t=t)
    assert frame.getType() == dai.ImgFrame.Type.RAW16
    chunk = imgframe_chunk(frame, t=1.0)
    assert chunk.meta["width"] == 640 and chunk.meta["height"] == 400 and chunk.meta["seq"] == 5
    assert np.allclose(chunk.meta["K"], K, atol=1e-4) and abs(chunk.meta["device_t"] - t) < 1e-6
    samples = HandParser().feed(chunk)
    assert len(samples) == 1
    assert np.allclose(samples[0].position, extract_hands(depth, K)[0].position, atol=1e-4)


def test_host_pipeline_hand_matches_depthais_own_spatial_calculator(frames, truth):
    with P.HostHandPipeline(HandSettings()) as host:
        for i in (0, 10, 20, 40, 55):
            depth, K, t = frames[i]
            hands, spatial, frame = host.process(depth, K, t)
            assert hands and spatial is not None
            ours = hands[0].position
            assert np.linalg.norm(ours - truth["position"][i]) < 0.01
            # depthai's MEDIAN over the hand's box and depth band agrees on the depth ...
            assert abs(spatial[2] - ours[2]) < 0.006, (spatial, ours)
            # ... and its X/Y (at the box centre) on the place
            assert np.linalg.norm(spatial[:2] - ours[:2]) < 0.015
            # the frame came through depthai unchanged, with its intrinsics
            assert np.array_equal(frame.getFrame(), depth) and frame.getSequenceNum() >= 0
        # a frame without a hand goes through too
        hands, spatial, _ = host.process(np.zeros((400, 640), np.uint16), S.K_OAK)
        assert hands == [] and spatial is None


def test_discover_and_status_without_hardware():
    drv = registry.driver("depthcam")
    assert drv.discover() == []  # probed, nothing plugged in, and quickly
    assert drv.status().startswith("depthai 3.")


def test_opening_without_a_camera_fails_with_advice_and_never_blocks():
    device = registry.driver("depthcam").open_spec("", {"near": "0.4"})
    assert device.state == "closed" and device.kind == "depthcam"
    assert device.header_extra["hand"]["near"] == 0.4 and device.header_extra["encoding"] == "png16"
    with pytest.raises(DeviceError, match="no OAK camera found; plug it in"):
        device.open()
    with pytest.raises(DeviceError, match="14442C10D13EABCE00 not found"):
        devices.open("depthcam:14442C10D13EABCE00")


def test_bad_spec_options_are_one_line_errors():
    from puppet.errors import PuppetError

    with pytest.raises(PuppetError, match="fps"):
        registry.driver("depthcam").open_spec("", {"fps": "500"})
    with pytest.raises(PuppetError, match="near"):
        registry.driver("depthcam").open_spec("", {"near": "far"})
    with pytest.raises(PuppetError, match="unknown depthcam option 'nera'"):
        registry.driver("depthcam").open_spec("", {"nera": "0.4"})


def test_a_closed_depthai_queue_reads_as_a_lost_camera(frames):
    """OakSource.get on real depthai objects (a host pipeline stands in for the camera's)."""

    class Frames(dai.node.ThreadedHostNode):
        def __init__(self) -> None:
            super().__init__()
            self.out = self.createOutput()

        def run(self) -> None:
            depth, K, t = frames[0]
            self.out.send(P.make_imgframe(depth, K, 0, t))
            while self.isRunning():
                import time

                time.sleep(0.01)

    pipeline = dai.Pipeline(False)
    node = pipeline.create(Frames)
    q = node.out.createOutputQueue(maxSize=4, blocking=False)
    source = P.OakSource()
    source._pipeline, source._queue = pipeline, q  # what open() sets up on a camera
    pipeline.start()
    try:
        frame = source.get(5.0)
        assert frame is not None and frame.getSequenceNum() == 0
        assert source.get(0.05) is None  # nothing more yet: a timeout, not an error
        q.close()  # the link went away
        with pytest.raises(OSError, match="closed"):
            source.get(0.05)
    finally:
        pipeline.stop()
        pipeline.wait()
    with pytest.raises(OSError, match="stopped"):
        source.get(0.05)
    source.close()
    with pytest.raises(OSError, match="not open"):
        source.get(0.05)


def test_frames_without_intrinsics_use_the_cameras_calibration(frames):
    depth, K, t = frames[3]
    frame = dai.ImgFrame()
    frame.setType(dai.ImgFrame.Type.RAW16)
    frame.setWidth(640)
    frame.setHeight(400)
    frame.setFrame(depth)  # and no transformation: depthai reports an identity K
    chunk = imgframe_chunk(frame, t=0.0, fallback_K=K)
    assert np.allclose(chunk.meta["K"], K)
    assert len(HandParser().feed(chunk)) == 1
    # without a fallback the chunk keeps the invalid K and the parser skips it, counted
    parser = HandParser()
    assert parser.feed(imgframe_chunk(frame, t=0.0)) == [] and parser.stats.skipped == 1
