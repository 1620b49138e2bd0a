"""Handle → pose speed: puppet's kernels beside the straightforward SciPy pipeline.

Reference workload (issue targets): m = 30 joints, n = 20 keys, one handle query,
output = world transforms of every joint (interpolate → orthonormalize → FK).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numba
import numpy as np

from ..engine import _kernels
from . import median_time, median_times_in_turns


def one_thread(fn):
    """``fn()`` with numba's parallel loops on one thread (the per-core figure)."""
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        return fn()
    finally:
        numba.set_num_threads(threads)


def wall_and_cpu(fn, repeat: int = 5) -> tuple[float, float]:
    """Median (wall seconds, CPU seconds of the whole process) per call of ``fn``.

    The process's CPU time counts every thread's: for a parallel call, CPU / wall is how
    many cores it actually had, and CPU per item beside one thread's says whether the
    threads slowed each other down (shared memory bandwidth, a shared core) or only
    waited for a core.
    """
    fn()
    walls, cpus = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return float(np.median(walls)), float(np.median(cpus))


def reference_rig(m: int = 30, n: int = 20, seed: int = 0, method: str = "paper"):
    """A random rig of m joints (a tree) and n keys spread over a 1 m cube."""
    from ..engine.rig import Rig
    from ..engine.rotation import from_axis_angle
    from ..engine.skeleton import Pose, Skeleton

    rng = np.random.default_rng(seed)
    parents = [-1] + [int(rng.integers(max(0, j - 4), j)) for j in range(1, m)]
    offsets = rng.normal(scale=0.15, size=(m, 3))
    offsets[0] = (0.0, 1.0, 0.0)
    sk = Skeleton([f"j{i}" for i in range(m)], parents, offsets, name=f"bench{m}")
    rig = Rig(sk, orthonormalize=method)
    for p in rng.uniform(-0.5, 0.5, size=(n, 3)) + (0.0, 1.2, 0.4):
        rot = from_axis_angle(rng.normal(size=(m, 3)), rng.uniform(0, np.pi / 2, size=m))
        rig.set_key(p, Pose(rng.normal(scale=0.1, size=3) + (0, 1, 0), rot))
    return rig


class ScipyPipeline:
    """The straightforward way: RBFInterpolator → Rotation.from_matrix → per-joint FK loop."""

    def __init__(self, rig):
        from scipy.interpolate import RBFInterpolator
        from scipy.spatial.transform import Rotation

        self.Rotation = Rotation
        sk = rig.skeleton
        keys = rig.keys
        centers = np.array([k.position for k in keys])
        values = np.array([np.concatenate([k.pose.root, k.pose.rotations.ravel()]) for k in keys])
        self.rbf = RBFInterpolator(centers, values, kernel="linear", degree=1)
        self.parents = sk.parents.tolist()
        self.offsets = sk.offsets
        self.m = len(sk)

    def world_at(self, x) -> np.ndarray:
        vals = self.rbf(np.asarray(x, dtype=float)[None])[0]
        mats = self.Rotation.from_matrix(vals[3:].reshape(self.m, 3, 3)).as_matrix()
        world = np.empty((self.m, 4, 4))
        for j, p in enumerate(self.parents):
            local = np.eye(4)
            local[:3, :3] = mats[j]
            local[:3, 3] = vals[:3] if p < 0 else self.offsets[j]
            world[j] = local if p < 0 else world[p] @ local
        return world


#: The three layers of the layered benchmark rig: body (everything else), left arm, right arm.
ARMS = {"left arm": ("l_shoulder", "l_elbow", "l_wrist"), "right arm": ("r_shoulder", "r_elbow", "r_wrist")}


def layered_humanoid():
    """(the built-in wave rig, the same keys as a three-layer rig: body, left arm, right arm)."""
    from .. import rigs
    from ..layers import LayeredRig

    rig = rigs.load("wave")
    sk = rig.skeleton
    arms = {j for mask in ARMS.values() for j in mask}
    lr = LayeredRig(sk)
    for name, mask in {"body": tuple(j for j in sk.joints if j not in arms), **ARMS}.items():
        layer = lr.add_layer(name, mask)
        for key in rig.keys:
            layer.rig.set_key(key.position, key.pose)
    return rig, lr


def layered_ratio(budget: float = 0.3, rounds: int = 9) -> tuple[float, float]:
    """Median µs of one pose_at: (plain humanoid rig, three-layer humanoid), measured in turns.

    CPU time of this thread (:func:`time.thread_time`), as the stages section measures:
    on a shared machine wall time mostly measures the other jobs, and both sides are
    timed the same way, alternately.
    """
    rig, lr = layered_humanoid()
    x = rig.keys[0].position + (0.03, -0.02, 0.01)
    one_call, three_call = (lambda: rig.pose_at(x)), (lambda: lr.pose_at(x))
    one_call()
    three_call()
    t0 = time.perf_counter()
    three_call()
    number = max(100, int(budget / rounds / 2 / max(time.perf_counter() - t0, 1e-7)))

    def cpu(fn) -> float:
        t = time.thread_time()
        for _ in range(number):
            fn()
        return (time.thread_time() - t) / number

    one, three = [], []
    for _ in range(rounds):
        one.append(cpu(one_call))
        three.append(cpu(three_call))
    return float(np.median(one)), float(np.median(three))


def single_query(m=30, n=20, method="paper", seed=0, budget=0.4) -> float:
    rig = reference_rig(m, n, seed, method)
    x = np.array([0.1, 1.25, 0.35])
    return median_time(lambda: rig.world_at(x), budget=budget)


def fit_time(m=30, n=64, seed=1, repeat=15) -> float:
    """Seconds from a key being moved to the next pose being ready (solve + pack + evaluate)."""
    rig = reference_rig(m, n, seed)
    x = np.array([0.0, 1.2, 0.4])
    rig.world_at(x)
    base = rig.keys[0].position
    times = []
    for i in range(repeat):
        rig.move_key(0, base + (0.0, 0.0, 1e-3 * (i + 1)))
        t0 = time.perf_counter()
        rig.world_at(x)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


#: A fresh process's start: import puppet, load a built-in rig, evaluate its first pose.
_FIRST_POSE = ("import time; t=time.perf_counter(); import puppet; from puppet import rigs; "
               "r=rigs.load('wave'); r.world_at([0,1.3,0.4]); print(time.perf_counter()-t)")


def startup(runs: int = 3) -> tuple[float, float]:
    """Wall seconds (medians of ``runs``, taken in turns) for a fresh process to import
    puppet and evaluate its first pose with a warm JIT cache: (in this environment,
    with every module's bytecode cached).

    The first process gets this one's environment. Where that sets
    PYTHONDONTWRITEBYTECODE and puppet is installed editable (its source tree has no
    ``.pyc``), every puppet module is compiled from source at every start: ~5,000 lines,
    ~0.07 s on the 2-core EPYC. The second measures what an installed puppet, or any run
    after the first in a default environment, sees: every module's bytecode read from a
    cache (a temporary PYTHONPYCACHEPREFIX, filled by one run first; nothing is written
    beside the sources).
    """
    import tempfile

    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}

    def first_pose(env: dict[str, str]) -> float:
        res = subprocess.run([sys.executable, "-c", _FIRST_POSE], capture_output=True, text=True, env=env,
                             timeout=300)
        return float(res.stdout.strip().splitlines()[-1])

    with tempfile.TemporaryDirectory() as prefix:
        cached = {k: v for k, v in env.items() if k != "PYTHONDONTWRITEBYTECODE"}
        cached["PYTHONPYCACHEPREFIX"] = prefix
        first_pose(cached)  # fills the bytecode cache (and the JIT cache, if it is cold)
        times = [(first_pose(env), first_pose(cached)) for _ in range(runs)]
    return float(np.median([t[0] for t in times])), float(np.median([t[1] for t in times]))


def _has_bytecode() -> bool:
    """Whether puppet's kernel module has a bytecode cache beside it."""
    import importlib.util

    return os.path.exists(importlib.util.cache_from_source(_kernels.__file__))


def cold_compile() -> float:
    """Seconds for the first pose with an empty JIT cache (a one-time cost)."""
    import tempfile

    code = ("import time; t=time.perf_counter(); import puppet; from puppet import rigs; "
            "r=rigs.load('wave'); r.world_at([0,1.3,0.4]); r.worlds_at([[0,1.3,0.4]]); print(time.perf_counter()-t)")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    return float(res.stdout.strip().splitlines()[-1])


def run(quick: bool = False, cold: bool = False) -> dict:
    rows = []
    js: dict = {}
    rig = reference_rig()
    scipy = ScipyPipeline(rig)
    polar = reference_rig(method="polar")
    x = np.array([0.1, 1.25, 0.35])
    # Honesty check: SciPy's nearest rotations equal ours with "polar".
    xs = np.random.default_rng(5).uniform(-0.6, 0.6, (20, 3)) + (0, 1.2, 0.4)
    diff = max(np.abs(scipy.world_at(p) - polar.world_at(p)).max() for p in xs)
    # In turns: the ratio compares the pipelines, not the machine's state at two moments.
    ours, ours_polar, theirs = median_times_in_turns(
        [lambda: rig.world_at(x), lambda: polar.world_at(x), lambda: scipy.world_at(x)], rounds=25, budget=1.6)
    rows += [
        ["reference workload: m=30 joints, n=20 keys, handle → world transforms", "", ""],
        ["  puppet, paper orthonormalization", f"{ours * 1e6:.2f} µs", "Rig.world_at, median"],
        ["  puppet, polar orthonormalization", f"{ours_polar * 1e6:.2f} µs", ""],
        ["  SciPy RBFInterpolator + Rotation.from_matrix + FK loop", f"{theirs * 1e6:.1f} µs",
         f"same poses as puppet-polar to {diff:.1e}"],
        ["  ratio SciPy / puppet (paper)", f"{theirs / ours:.0f}×", "target ≥ 50×, ≤ 10 µs"],
    ]
    js.update(single_us=ours * 1e6, single_polar_us=ours_polar * 1e6, scipy_single_us=theirs * 1e6,
              ratio_vs_scipy=theirs / ours, scipy_max_abs_diff=float(diff))

    n_batch = 20_000 if quick else 100_000
    xs = np.random.default_rng(6).uniform(-0.6, 0.6, (n_batch, 3)) + (0, 1.2, 0.4)
    out = np.empty((n_batch, 30, 4, 4))
    rig.worlds_at(xs[:100])
    t_out, cpu_out = wall_and_cpu(lambda: rig.worlds_at(xs, out=out))
    t_new = median_time(lambda: rig.worlds_at(xs), repeat=3, number=1)
    t_one, cpu_one = one_thread(lambda: wall_and_cpu(lambda: rig.worlds_at(xs, out=out)))
    isa = _kernels.vector_isa()
    threads = numba.get_num_threads()
    rows += [
        [f"batch: a take of N={n_batch:,} handles → world transforms", "", f"{threads} threads"],
        ["  into a reused buffer (worlds_at(xs, out=buf))", f"{n_batch / t_out:,.0f} poses/s", "target ≥ 1,000,000"],
        ["  into a new array (allocation included)", f"{n_batch / t_new:,.0f} poses/s", ""],
        ["  per pose per core (same, 1 thread)", f"{t_one / n_batch * 1e6:.2f} µs",
         f"{threads} threads give {t_one / t_out:.2f}× this"],
        [f"  CPU time per pose, {threads} threads / 1 thread", f"{cpu_out / n_batch * 1e6:.2f} / "
         f"{cpu_one / n_batch * 1e6:.2f} µs", f"the {threads} threads had {cpu_out / t_out:.2f} cores of {threads}"],
        ["  orthonormalization lanes compiled to", isa["isa"],
         f"{_kernels.LANES} lanes; LLVM target {isa['cpu']} ({isa['features']})"],
    ]
    js.update(batch_poses_per_s=n_batch / t_out, batch_alloc_poses_per_s=n_batch / t_new,
              batch_us_per_pose_one_core=t_one / n_batch * 1e6, batch_cpu_us_per_pose=cpu_out / n_batch * 1e6,
              batch_cpu_us_per_pose_one_thread=cpu_one / n_batch * 1e6, batch_cores_used=cpu_out / t_out,
              kernel_isa=isa["isa"],
              kernel_vector_bits=isa["width_bits"], kernel_fma=isa["fma"], kernel_target_cpu=isa["cpu"])

    r64 = fit_time(n=64)
    r1024 = fit_time(n=1024, repeat=3 if quick else 7)
    rows += [
        ["refit after a key moves (solve + first pose), m=30", "", ""],
        ["  n=64 keys", f"{r64 * 1e3:.3f} ms", "target ≤ 1 ms"],
        ["  n=1024 keys", f"{r1024 * 1e3:.1f} ms", "target ≤ 100 ms"],
    ]
    js.update(refit_ms_n64=r64 * 1e3, refit_ms_n1024=r1024 * 1e3)

    ns = (2, 8, 20, 64, 256) if quick else (2, 8, 20, 64, 256, 1024)
    ms = (15, 30, 60, 120)
    rows.append(["scaling: per-query µs / refit ms", "  ".join(f"m={m:<11}" for m in ms), ""])
    for n in ns:
        cells = []
        for m in ms:
            q = single_query(m, n, budget=0.08)
            f = fit_time(m, n, repeat=3)
            cells.append(f"{q * 1e6:6.1f}/{f * 1e3:<6.2f}")
            js[f"query_us_n{n}_m{m}"] = q * 1e6
            js[f"fit_ms_n{n}_m{m}"] = f * 1e3
        rows.append([f"  n={n}", "  ".join(cells), ""])

    t1, t3 = layered_ratio()
    rows += [
        ["layers: the humanoid's wave rig, handle → pose (pose_at, CPU time, in turns)", "", ""],
        ["  one rig (every joint)", f"{t1 * 1e6:.2f} µs", ""],
        ["  three layers (body, left arm, right arm), composed", f"{t3 * 1e6:.2f} µs",
         f"{t3 / t1:.2f}× one rig; target ≤ 1.5×"],
    ]
    js.update(layered_one_rig_us=t1 * 1e6, layered_three_us=t3 * 1e6, layered_ratio=t3 / t1)

    s, sb = startup()
    compiled = "" if not os.environ.get("PYTHONDONTWRITEBYTECODE") or _has_bytecode() else \
        " (above: PYTHONDONTWRITEBYTECODE is set and puppet's sources have no .pyc, so every start compiles them)"
    rows += [
        ["start-up: import puppet + first pose, fresh process, warm JIT cache", f"{s:.2f} s", "target ≤ 1 s"],
        ["  the same, every module's bytecode cached, as an installed puppet has" + compiled, f"{sb:.2f} s", ""],
    ]
    js["startup_s"] = s
    js["startup_bytecode_s"] = sb
    if cold:
        c = cold_compile()
        rows.append(["  first ever run (empty JIT cache: compiles once, then cached)", f"{c:.1f} s", ""])
        js["cold_compile_s"] = c
    return {"title": "handle → pose (puppet.engine.rig, puppet.engine._kernels)", "rows": rows, "json": js}
