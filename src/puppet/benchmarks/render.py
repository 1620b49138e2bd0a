"""Benchmark section: viewer frame time off screen (EGL) at 1280×720, humanoid with 20 keys.

Also: the same rig on a 20,000-triangle skinned humanoid (GPU skinning) against the box
humanoid, how long importing a 5 MB ``.glb`` takes, and what one redraw of the whole-take
view costs while a key is dragged (:func:`take_view_cost`: a 10-minute take at 120 Hz,
plain against three layers).

Measures what one displayed frame costs on this machine: evaluating the pose at the
handle and building the scene, drawing it (with and without 4× multisampling), and
reading the pixels back (what video export pays on top).
"""

from __future__ import annotations

import time

import numpy as np

SIZE = (1280, 720)
KEYS = 20


def _rig():
    from ..engine import characters
    from ..engine.rig import Rig
    from ..engine.rotation import from_axis_angle
    from ..engine.skeleton import Pose

    sk = characters.load("humanoid")
    rng = np.random.default_rng(7)
    rig = Rig(sk)
    rest = sk.rest_pose()
    for _ in range(KEYS):
        axes = rng.normal(size=(len(sk), 3))
        rots = from_axis_angle(axes, rng.uniform(-0.6, 0.6, len(sk)))
        rig.set_key(rng.uniform([-0.6, 0.4, -0.2], [0.6, 1.9, 0.8]), Pose(rest.root, rots))
    return rig


def _median_ms(fn, frames: int) -> float:
    fn()  # warm (shader compile, buffer growth, JIT)
    times = []
    for i in range(frames):
        t = time.perf_counter()
        fn(i)
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1000)


def run(quick: bool = False) -> dict:
    from ..viewer.camera import Camera
    from ..viewer.renderer import OffscreenRenderer
    from ..viewer.scene import build_scene

    frames = 4 if quick else 10
    rig = _rig()
    t = np.linspace(0, 2 * np.pi, frames + 1)
    handles = np.stack([0.5 * np.cos(t), 1.2 + 0.4 * np.sin(2 * t), 0.3 + 0.2 * np.sin(t)], 1)
    cam = Camera().frame_all(build_scene(rig, handles[0]).bounds_points(), aspect=SIZE[0] / SIZE[1])

    scene_ms = _median_ms(lambda i=0: build_scene(rig, handles[i % len(handles)]), frames * 10)
    scene = build_scene(rig, handles[0])

    rows, out = [], {}
    for samples in (0, 4):
        r = OffscreenRenderer(SIZE, samples=samples)
        r._framebuffers(SIZE)

        def draw(i=0, r=r):
            r._target.use()
            r.renderer.draw(scene, cam, SIZE)
            r.ctx.finish()

        def draw_read(i=0, r=r):
            r.render_scene(build_scene(rig, handles[i % len(handles)]), cam, SIZE)

        with r.ctx:
            renderer_name = str(r.ctx.info.get("GL_RENDERER", "?")).split(" (")[0]
            d = _median_ms(draw, frames)
        f = _median_ms(draw_read, frames)
        r.release()
        tag = f"msaa{samples}" if samples else "nomsaa"
        msaa = f"{samples}x MSAA" if samples else "no MSAA"
        rows.append([f"draw 1280x720, {msaa}", f"{d:.1f} ms", f"{1000 / d:.0f} fps on {renderer_name}"])
        rows.append([f"pose + draw + readback, {msaa}", f"{f:.1f} ms", "one exported video frame"])
        out[f"draw_{tag}_ms"] = round(d, 3)
        out[f"frame_readback_{tag}_ms"] = round(f, 3)
    rows.insert(0, ["pose at handle + scene (20 keys, 17 joints)", f"{scene_ms * 1000:.0f} µs", "CPU, per frame"])
    rows += _skinned(rig, handles, cam, frames, out)
    rows += _take_view(out, quick)
    out["scene_us"] = round(scene_ms * 1000, 1)
    return {"title": "Viewer frame time (off-screen EGL, humanoid, 20 keys)", "rows": rows, "json": out}


def _skinned(box_rig, handles, cam, frames: int, out: dict) -> list:
    """A 20,000-triangle skinned humanoid drawn beside the box humanoid; a 5 MB .glb's import."""
    import tempfile
    from pathlib import Path

    from ..engine import characters
    from ..engine.characters import gltf_import
    from ..engine.characters.skinned_tubes import write_glb
    from ..engine.rig import Rig
    from ..viewer.renderer import OffscreenRenderer
    from ..viewer.scene import build_scene

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        small = write_glb(Path(tmp) / "skinned20k.glb", 20000)
        both = write_glb(Path(tmp) / "skinned20k2.glb", 20000, double_sided=True)
        big = write_glb(Path(tmp) / "skinned5mb.glb", 135000)
        size_mb = big.stat().st_size / 1e6
        rigs = {"box": box_rig}
        triangles = 0
        for label, path in (("skinned", small), ("double", both)):
            sk = characters.load(path)
            if sk.model is None:
                raise RuntimeError(f"{path}: the synthetic skinned character came back without its mesh")
            triangles = sk.model.triangles
            rigs[label] = Rig(sk)
            for key in box_rig.keys:  # the same 20 keys (identity rests: same skeleton as the box humanoid)
                rigs[label].set_key(key.position, key.pose)
        times = []
        for _ in range(3 if frames < 10 else 5):
            t = time.perf_counter()
            gltf_import.load(big)  # the importer itself (characters.load would return its cached import)
            times.append(time.perf_counter() - t)
        import_s = float(np.median(times))
    r = OffscreenRenderer(SIZE, samples=0)
    r._framebuffers(SIZE)
    scenes = {label: build_scene(which, handles[0]) for label, which in rigs.items()}
    wall: dict[str, list[float]] = {label: [] for label in scenes}
    cpu: dict[str, list[float]] = {label: [] for label in scenes}
    with r.ctx:
        r._target.use()
        # Interleaved (box, skinned, double, box, …) so a change of machine load hits all
        # alike; process CPU time (every llvmpipe thread) is the cost, wall time what one waits.
        for i in range(-1, 2 * frames):
            for label, scene in scenes.items():
                r.ctx.finish()
                t, c = time.perf_counter(), time.process_time()
                r.renderer.draw(scene, cam, SIZE)
                r.ctx.finish()
                if i >= 0:  # the first round warms up (shader compile, uploads)
                    wall[label].append(time.perf_counter() - t)
                    cpu[label].append(time.process_time() - c)
    r.release()
    ms = {k: float(np.median(v) * 1000) for k, v in wall.items()}
    cpu_ms = {k: float(np.median(v) * 1000) for k, v in cpu.items()}
    ratio = ms["skinned"] / ms["box"]
    cpu_ratio = cpu_ms["skinned"] / cpu_ms["box"]
    rows.append([f"draw skinned {triangles} triangles, no MSAA", f"{ms['skinned']:.1f} ms",
                 f"{ratio:.2f}x the box humanoid's {ms['box']:.1f} ms (target <= 1.5x; back faces culled)"])
    rows.append(["  the same mesh, double-sided material", f"{ms['double']:.1f} ms",
                 f"{ms['double'] / ms['box']:.2f}x the box humanoid's (both sides drawn)"])
    rows.append(["  CPU time of the draws: skinned, double-sided", f"{cpu_ms['skinned']:.1f} ms",
                 f"{cpu_ratio:.2f}x, {cpu_ms['double'] / cpu_ms['box']:.2f}x the box humanoid's "
                 f"{cpu_ms['box']:.1f} ms (all llvmpipe threads)"])
    rows.append([f"import a {size_mb:.1f} MB .glb", f"{import_s * 1000:.0f} ms",
                 "parse, decode, build the skeleton and mesh (target < 1 s)"])
    out["skinned_draw_ms"] = round(ms["skinned"], 3)
    out["skinned_vs_box"] = round(ratio, 3)
    out["skinned_double_sided_vs_box"] = round(ms["double"] / ms["box"], 3)
    out["skinned_cpu_ms"] = round(cpu_ms["skinned"], 3)
    out["skinned_vs_box_cpu"] = round(cpu_ratio, 3)
    out["skinned_double_sided_vs_box_cpu"] = round(cpu_ms["double"] / cpu_ms["box"], 3)
    out["import_5mb_glb_ms"] = round(import_s * 1000, 1)
    return rows


def take_view_cost(samples: int = 72_000, rounds: int = 5) -> dict:
    """CPU seconds (every thread) of one whole-take view redraw after a key moved, medians of ``rounds`` in turns.

    ``plain_wall`` / ``layered_wall``: the same redraws' wall-clock seconds (both cores
    work on the batch and the true rotations; on a loaded machine wall time is mostly waiting).

    ``plain``: the wave rig along a take of ``samples`` handle samples at 120 Hz
    (:meth:`puppet.viewer.take_view.TakeView.update`); ``layered``: the same keys as three
    layers (body, left arm, right arm) along a layered take of three tracks of that
    length, each device a third of a sample after the last
    (:meth:`~puppet.viewer.take_view.TakeView.update_take`, the exporters' evaluation).
    Each redraw is the batch, the true rotations, the angles and the ghosts.
    ``layered_parts``: that redraw's parts measured apart (:func:`_layered_parts`).
    """
    from ..takes import Take
    from ..takes.layered import Track
    from ..viewer.take_view import TakeView
    from .core import layered_humanoid

    rig, lr = layered_humanoid()
    t = np.arange(samples) / 120.0

    def path(a: float, b: float) -> np.ndarray:
        return np.stack([0.35 * np.sin(a * t + b), 1.3 + 0.15 * np.cos(0.7 * a * t), 0.4 + 0.05 * np.sin(0.3 * t)], 1)

    body = path(0.5, 0.0)
    take = Take.from_tracks(lr, [Track("body", t, body), Track("left arm", t + 1 / 360, path(0.8, 1.0)),
                                 Track("right arm", t + 2 / 360, path(0.6, 2.0))])
    plain, layered = TakeView(), TakeView()
    plain.update(rig, body)
    layered.update_take(lr, take)  # warm: JIT, first allocation
    arm = lr.layer("left arm").rig
    key, arm_key = rig.keys[1].position.copy(), arm.keys[1].position.copy()
    cpu: dict[str, list[float]] = {"plain": [], "layered": []}
    wall: dict[str, list[float]] = {"plain": [], "layered": []}
    for i in range(rounds):
        rig.move_key(1, key + [0.0, 0.0, 0.001 * (i + 1)])
        plain.update(rig, body)
        cpu["plain"].append(plain.cpu_seconds)
        wall["plain"].append(plain.seconds)
        arm.move_key(1, arm_key + [0.0, 0.0, 0.001 * (i + 1)])
        layered.update_take(lr, take)
        cpu["layered"].append(layered.cpu_seconds)
        wall["layered"].append(layered.seconds)
    return {"samples": samples, "plain": float(np.median(cpu["plain"])),
            "layered": float(np.median(cpu["layered"])), "layered_samples": layered.samples,
            "plain_wall": float(np.median(wall["plain"])), "layered_wall": float(np.median(wall["layered"])),
            "layered_parts": _layered_parts(lr, take, layered.rate, rounds)}


def _layered_parts(lr, take, rate: float, rounds: int) -> dict[str, float]:
    """Where a three-layer redraw's CPU time goes (seconds, every thread, medians of ``rounds``), each part apart.

    ``sampling``: the tracks at the frames; ``kernels``: every layer's batch (its masked
    joints); ``composing``: laying the layers' rows into the take's poses (the
    exporters' composition, :meth:`puppet.layers.LayeredRig.poses_at`); ``angles``: the
    true rotations' angles of every frame (what the curves show). Into arrays made once,
    as a redraw's are.
    """
    from ..engine.skeleton import Pose

    times = take.frame_times(rate)
    n, m = len(times), len(lr.skeleton)
    by_name = {tr.layer: tr for tr in take.tracks}
    hs = np.empty((len(lr.names), n, 3))
    layers = [x for x in lr.active() if len(x.rig)]
    mine = [(np.empty((n, 3)), np.empty((n, len(x.rig.mask_indices), 3, 3))) for x in layers]
    root, rot = np.empty((n, 3)), np.empty((n, m, 3, 3))
    results = [(x, *o) for x, o in zip(layers, mine)]
    parts: dict[str, list[float]] = {"sampling": [], "kernels": [], "composing": [], "angles": []}

    def sample() -> None:
        for i, name in enumerate(lr.names):
            by_name[name].sample_at(times, out=hs[i])

    def kernels() -> None:
        for x, o in zip(layers, mine):
            x.rig.masked_poses_at(hs[lr.names.index(x.name)], out=o)

    steps = {"sampling": sample, "kernels": kernels, "composing": lambda: lr._compose_batch(results, root, rot),
             "angles": lambda: Pose(root, rot, copy=False).exact_angles()}
    for i in range(-1, rounds):  # the first round warms up (page faults of the arrays, the kernels)
        for name, fn in steps.items():
            c = time.process_time()
            fn()
            if i >= 0:
                parts[name].append(time.process_time() - c)
    return {k: float(np.median(v)) for k, v in parts.items()}


def _take_view(out: dict, quick: bool) -> list:
    cost = take_view_cost(7_200 if quick else 72_000, 3 if quick else 5)
    n = cost["samples"]
    out["take_view_samples"] = n
    out["take_view_plain_cpu_ms"] = round(cost["plain"] * 1000, 1)
    out["take_view_layered_cpu_ms"] = round(cost["layered"] * 1000, 1)
    out["take_view_layered_vs_plain"] = round(cost["layered"] / cost["plain"], 3)
    out["take_view_plain_wall_ms"] = round(cost["plain_wall"] * 1000, 1)
    out["take_view_layered_wall_ms"] = round(cost["layered_wall"] * 1000, 1)
    parts = cost["layered_parts"]
    for k, v in parts.items():
        out[f"take_view_layered_{k}_cpu_ms"] = round(v * 1000, 1)
    return [[f"whole-take view redraw, {n:,} samples, plain rig", f"{cost['plain'] * 1000:.0f} ms",
             f"CPU time, every thread, after a key moved (wall {cost['plain_wall'] * 1000:.0f} ms; target < 100 ms)"],
            [f"  the same length, three layers ({cost['layered_samples']:,} frames)",
             f"{cost['layered'] * 1000:.0f} ms", f"{cost['layered'] / cost['plain']:.2f}× the plain take "
             f"(wall {cost['layered_wall'] * 1000:.0f} ms; measured apart, sampling / layers' kernels / composing / "
             "angles " + " / ".join(f"{v * 1000:.0f}" for v in parts.values()) + " ms)"]]


if __name__ == "__main__":  # pragma: no cover
    res = run()
    print(res["title"])
    for label, value, note in res["rows"]:
        print(f"  {label:45s} {value:>10s}  {note}")
