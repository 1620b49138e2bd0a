#!/usr/bin/env python3
"""Make the shipped synthetic depth-camera recording ``wave.jsonl`` (+ ``wave.d/``).

A performer stands 1.35 m from an OAK (a wall 2.3 m away) and moves one hand along a
figure of eight 0.6–0.95 m from the camera for 3 s at 20 fps, rendered as stereo depth
(640 × 400, disparity noise, occlusion shadows, holes, flying pixels; see
``puppet.devices.depthcam.synthetic``). Frames 30 and 31 are a glitch: nearly all
holes (as when sunlight floods the projector), so replays show the handle holding.
Also writes ``wave-truth.json``: the true palm centre of every frame (camera frame,
metres) for the tests.

Run from the repository root:  python devices/depthcam/make_recording.py
Deterministic (fixed seed); a re-run reproduces the same frames.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np

from puppet.devices.depthcam import synthetic
from puppet.devices.depthcam.hand import HandSettings
from puppet.devices.depthcam.tracking import PROTOCOL
from puppet.devices.depthcam.transport import frame_chunk
from puppet.devices.devlog import LogWriter, sidecar_dir

HERE = Path(__file__).resolve().parent
FPS = 20.0
FRAMES = 60
GLITCH = (30, 31)


def main(out: Path = HERE / "wave.jsonl") -> int:
    rng = np.random.default_rng(20261213)
    settings = HandSettings()
    header = {
        "device": "depthcam",
        "protocol": PROTOCOL,
        "model": "OAK-D (synthetic: devices/depthcam/make_recording.py)",
        "vendor_id": 0x03E7,
        "product_id": None,
        "hand": settings.to_dict(),
        "fps": FPS,
        "encoding": "png16",
        "units": "mm",
        "frame": "camera: +X right, +Y down, +Z forward",
        "synthetic": True,
    }
    folder = sidecar_dir(out)
    if folder.exists():
        shutil.rmtree(folder)
    times, truth = [], []
    with LogWriter(out, header, sidecar=True) as writer:
        for i in range(FRAMES):
            device_t = i / FPS
            centre = synthetic.wave_path(device_t)
            tilt = (0.15 * np.sin(1.3 * device_t), 0.2 * np.sin(0.9 * device_t + 0.5))
            z = synthetic.render_truth([synthetic.Palm(centre, tilt=tilt)], wall=2.3)
            if i in GLITCH:
                depth = synthetic.stereo_depth(z, rng, holes=0.97, texture_holes=0.0)
            else:
                depth = synthetic.stereo_depth(z, rng)
            # host arrival: USB transfer latency with a little jitter
            t = device_t + 0.012 + abs(rng.normal(0.0, 0.002))
            writer.write(frame_chunk(depth, synthetic.K_OAK, t, device_t, seq=i, level=9))
            times.append(round(device_t, 6))
            truth.append([round(float(v), 6) for v in centre])
            print(f"\rframe {i + 1}/{FRAMES}", end="", file=sys.stderr)
    print(file=sys.stderr)
    truth_doc = {"about": "true palm centre per frame, metres, camera frame (+X right, +Y down, +Z forward)",
                 "device_t": times, "position": truth, "glitch_frames": list(GLITCH)}
    (HERE / "wave-truth.json").write_text(json.dumps(truth_doc) + "\n")
    size = sum(p.stat().st_size for p in folder.iterdir()) + out.stat().st_size
    print(f"wrote {out} and {folder.name}/ ({FRAMES} frames, {size / 1e6:.1f} MB)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
