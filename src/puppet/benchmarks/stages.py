"""Where a batch pose's time goes, stage by stage, and how far each stage is from its floor.

Reference workload (as ``core``): m = 30 joints, n = 20 keys, random handles, one
thread. The stages are timed by stopping the batch after each one
(:func:`puppet.engine._kernels.run_stages`); the floors come from probes of this machine:

- interpolation: the q·k fused multiply-adds of the product, as vector instructions of
  the width the kernels compiled to, at the rate 8 independent FMA chains reach (the
  product keeps its sums in registers but also broadcasts each coefficient to the
  lanes, and the basis takes n square roots per pose, vector ones across the lanes, so
  it cannot quite get there);
- orthonormalization: its square roots and divisions (3 √ + 4 ÷ per matrix to start,
  6 + 6 per step, the lanes of a block stepping together) at the per-lane rate a probe
  of independent vector ``1/sqrt`` reaches. A lower bound, not reached: the rest of the
  arithmetic does not wholly hide behind the divider (on Zen 3 the divider issues on FP
  pipe 1, which the multiplies share; llvm-mca puts a step at 1.6–1.7× its divider work),
  and more independent chains in flight than a joint's two groups did not help (README,
  "More chains in flight");
- forward kinematics: writing the 16·m floats of each pose at the rate ``ndarray.fill``
  writes a buffer of the same size.

Each stage is also given per joint (the orthonormalization per lane-step too: a block's
lanes step together until its slowest lane has converged).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..engine import _kernels
from ..engine.jit import kernel
from .core import one_thread, reference_rig


@kernel(contract=True)  # the probe measures fused multiply-adds
def _fma_probe(reps: int) -> float:
    """8 independent chains of a·x + b in registers: the FMA units' instruction rate."""
    a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = 0.5
    for _ in range(reps):
        a0 = a0 * 0.999999 + 1e-7
        a1 = a1 * 0.999998 + 1e-7
        a2 = a2 * 0.999997 + 1e-7
        a3 = a3 * 0.999996 + 1e-7
        a4 = a4 * 0.999995 + 1e-7
        a5 = a5 * 0.999994 + 1e-7
        a6 = a6 * 0.999993 + 1e-7
        a7 = a7 * 0.999992 + 1e-7
    return a0 + a1 + a2 + a3 + a4 + a5 + a6 + a7


@kernel()
def _divider_probe(acc: np.ndarray, reps: int) -> float:
    for _ in range(reps):
        for i in range(acc.shape[0]):
            acc[i] = 1.0 / math.sqrt(acc[i] + 1.0)
    return acc[0]


def _thread_seconds(fn, repeat: int = 7) -> float:
    """Median CPU seconds of this thread per call (less hurt by a busy machine than wall time)."""
    fn()
    samples = []
    for _ in range(repeat):
        t0 = time.thread_time()
        fn()
        samples.append(time.thread_time() - t0)
    return float(np.median(samples))


def run(quick: bool = False) -> dict:
    m, n = 30, 20
    rig = reference_rig(m, n)
    floats, ints = rig._packed()
    count = 4_000 if quick else 20_000
    xs = np.random.default_rng(6).uniform(-0.6, 0.6, (count, 3)) + (0, 1.2, 0.4)
    world = np.empty((count, m, 4, 4))
    ok = np.empty((count, m), dtype=np.bool_)
    q, k = int(ints[0]) + 1 + int(ints[1]), int(ints[2])

    def stage(upto):
        return one_thread(lambda: _thread_seconds(lambda: _kernels.run_stages(xs, floats, ints, world, ok, upto)))

    t0, t1, t2 = (stage(u) / count for u in (0, 1, 2))
    block_steps, matrix_steps, blocks = _kernels.run_stages(xs, floats, ints, world, ok, 2)
    steps_per_block = block_steps / blocks
    busy = matrix_steps / (block_steps * _kernels.LANES)

    reps = 2_000
    acc = np.full(256, 0.5)
    fma = _thread_seconds(lambda: _fma_probe(reps * 256)) / (reps * 256 * 8)  # per instruction
    div = _thread_seconds(lambda: _divider_probe(acc, reps)) / (reps * len(acc))  # per lane: one √ and one ÷
    width = _kernels.vector_isa()["width_bits"] // 64
    big = np.empty((count, m, 4, 4))
    fill = _thread_seconds(lambda: big.fill(1.0)) / count

    interp_floor = q * k / width * fma
    # Per matrix: 3 square roots + 4 divisions to start; 6 + 6 per step of its block.
    ortho_floor = m * (3.5 + 6 * steps_per_block) * div
    rows = [
        [f"one thread, m={m} joints, n={n} keys, {count:,} random handles", "µs per pose", "floor on this machine"],
        ["  interpolation (basis + product, 8 poses at a time)", f"{t0 * 1e6:.2f}",
         f"{interp_floor * 1e6:.2f} ({q}×{k} FMAs, {width} per instruction at {fma * 1e9:.2f} ns)"],
        ["  orthonormalization (the paper's iteration, lanes)", f"{(t1 - t0) * 1e6:.2f}",
         f"{ortho_floor * 1e6:.2f} (√ + ÷ at {div * 1e9:.2f} ns per lane)"],
        ["    per joint / per lane-step",
         f"{(t1 - t0) / m * 1e9:.1f} / {(t1 - t0) / (m * steps_per_block) * 1e9:.1f} ns",
         f"{steps_per_block:.2f} steps per block of {_kernels.LANES}; lanes busy {busy * 100:.0f}%"],
        ["  forward kinematics + writing the world transforms", f"{(t2 - t1) * 1e6:.2f}",
         f"{fill * 1e6:.2f} (writing {m * 128:,} bytes/pose at fill speed)"],
        ["    per joint", f"{(t2 - t1) / m * 1e9:.1f} ns", f"{fill / m * 1e9:.1f} ns to write its 128 bytes"],
        ["  whole pose", f"{t2 * 1e6:.2f}", f"{(interp_floor + ortho_floor + fill) * 1e6:.2f} (sum of floors)"],
    ]
    js = {"interp_us": t0 * 1e6, "ortho_us": (t1 - t0) * 1e6, "fk_us": (t2 - t1) * 1e6, "pose_us": t2 * 1e6,
          "interp_floor_us": interp_floor * 1e6, "ortho_floor_us": ortho_floor * 1e6, "fk_floor_us": fill * 1e6,
          "steps_per_block": steps_per_block, "lanes_busy": busy, "fma_ns": fma * 1e9, "divider_ns": div * 1e9,
          "ortho_ns_per_joint": (t1 - t0) / m * 1e9, "ortho_ns_per_lane_step": (t1 - t0) / (m * steps_per_block) * 1e9,
          "fk_ns_per_joint": (t2 - t1) / m * 1e9}
    return {"title": "where a batch pose's time goes (puppet.engine._kernels stages)", "rows": rows, "json": js}
