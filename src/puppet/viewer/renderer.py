"""Drawing a :class:`~puppet.viewer.scene.Scene` with moderngl, on screen or off screen.

:class:`Renderer` draws into whatever framebuffer is current in a given context (the
window uses it on its screen). :class:`OffscreenRenderer` owns a headless EGL context
and a multisampled framebuffer and returns frames as ``(H, W, 3) uint8`` arrays —
stills, thumbnails, golden-image tests and video export all go through it.

The character is one draw call: all parts are merged into one static mesh whose
vertices carry their joint index, and the joints' world matrices are streamed in a
small float texture each frame. An imported character's mesh (``skeleton.model``) is
skinned on the GPU the same way: its bones' skinning matrices go up once per frame
and the vertex shader blends up to 8 per vertex (a shader variant per influence count,
see :func:`skin_streams`); one draw per primitive, back faces culled unless the
material is double-sided (as glTF asks). Key balls and the handle are one instanced
sphere.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PuppetError
from . import meshes, take_view
from .camera import Camera
from .scene import BACKGROUND, DROP_LINE_COLOR, GRID_LINE, GROUND, PATH_COLOR, SHADOW_HEIGHT, Scene, build_scene

REQUIRED_GL = 330
LIGHT_DIR = (0.35, 0.85, 0.45)
# The character's shadow falls from a high light slightly behind the camera's usual
# side; the handle's and keys' shadows fall straight down (they mark ground positions).
SHADOW_DIR = (0.25, 1.0, 0.35)
CHARACTER_SHADE = 0.62
HANDLE_SHADE = 0.38
# How much a layer's handle shadow takes its layer's colour (a plain rig's stays grey).
LAYER_SHADOW_TINT = 0.75
KEY_SHADE = 0.86


def shader_source(name: str) -> str:
    """The text of ``shaders/<name>`` shipped beside this module."""
    return resources.files(__package__).joinpath("shaders").joinpath(name).read_text(encoding="utf-8")


def check_version(ctx, where: str) -> None:
    """Raise a clear :class:`PuppetError` when ``ctx`` is older than OpenGL 3.3."""
    if ctx.version_code < REQUIRED_GL:
        info = ctx.info
        raise PuppetError(
            f"{where}: OpenGL 3.3 or newer is needed, found {info.get('GL_VERSION', ctx.version_code)} "
            f"({info.get('GL_RENDERER', 'unknown renderer')}); update the graphics driver or install Mesa"
        )


def _layout(prog, buffer, fmt: str, *names: str):
    """A vertex-array entry for ``prog`` that skips attributes the shader left out.

    GLSL compilers drop unused inputs (the shadow passes ignore normals and
    colours), and moderngl refuses to bind a name the program does not have.
    """
    parts = fmt.split()
    divisor = ""
    if parts[-1].endswith(("/i", "/v", "/r")):
        parts[-1], divisor = parts[-1][:-2], parts[-1][-2:]
    keep_fmt, keep_names = [], []
    for f, name in zip(parts, names):
        if name in prog:
            keep_fmt.append(f)
            keep_names.append(name)
        else:
            count, kind = int(f[:-1] or 1), f[-1]
            size = {"f": 4, "i": 4, "u": 4}[kind]
            keep_fmt.append(f"{count * size}x")
    return (buffer, " ".join(keep_fmt) + divisor, *keep_names)


def _probe_egl() -> str | None:
    """What an older EGL context offers ("OpenGL 3.0 Mesa … (llvmpipe …)"), or None."""
    import moderngl

    for version in (320, 310, 300, 210):
        try:
            ctx = moderngl.create_standalone_context(backend="egl", require=version)  # type: ignore[arg-type]  # stub: dict
        except Exception:
            continue
        try:
            return f"OpenGL {ctx.info['GL_VERSION']} ({ctx.info['GL_RENDERER']})"
        finally:
            ctx.release()
    return None


SKIN_VARIANTS = (1, 2, 4, 8)  # influence counts the skinning shader is compiled for


def skin_streams(weights: np.ndarray, bones: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """The skinning shader's per-vertex streams for one primitive.

    ``weights`` (n, K) float and ``bones`` (n, K) int are a primitive's influences.
    Each vertex's influences are sorted largest first and the 8 largest kept
    (renormalized when more were given); the variant is the smallest of
    :data:`SKIN_VARIANTS` that holds every vertex's non-zero weights. Returns
    ``(influences, bones (n, S) int32, weights (n, S) float32)`` with ``S`` = 4 for up
    to 4 influences, else 8 (zero-padded: a zero weight adds nothing).
    """
    weights = np.asarray(weights, np.float32)
    bones = np.asarray(bones, np.int32)
    n, k = weights.shape
    order = np.argsort(-weights, axis=1, kind="stable")[:, :8]
    w = np.take_along_axis(weights, order, 1)
    b = np.take_along_axis(bones, order, 1)
    if k > 8:
        w = w / np.maximum(w.sum(1, keepdims=True), 1e-12)
    used = int((w > 0).sum(1).max()) if n else 1
    influences = next(v for v in SKIN_VARIANTS if v >= used)
    slots = 4 if influences <= 4 else 8
    out_b = np.zeros((n, slots), np.int32)
    out_w = np.zeros((n, slots), np.float32)
    keep = min(slots, w.shape[1])
    out_b[:, :keep], out_w[:, :keep] = b[:, :keep], w[:, :keep]
    out_w[:, influences:] = 0.0
    out_b[out_w == 0] = 0  # padding points at bone 0 (its weight adds nothing)
    return influences, out_b, out_w


def skin_shader(influences: int, colors: bool = False) -> str:
    """skin.vert compiled for ``influences`` (one of :data:`SKIN_VARIANTS`) bones per vertex,
    with per-vertex colours when ``colors``."""
    src = shader_source("skin.vert")
    head, rest = src.split("\n", 1)
    defines = f"#define INFLUENCES {int(influences)}\n" + ("#define VERTEX_COLORS\n" if colors else "")
    return f"{head}\n{defines}{rest}"


def _mat(m: np.ndarray) -> bytes:
    """A row-major numpy matrix as the column-major float32 bytes GLSL expects."""
    return np.ascontiguousarray(np.asarray(m, dtype=np.float64).T, dtype=np.float32).tobytes()


def _front_face(model, prim) -> str | None:
    """The winding that faces the viewer for ``prim``, or None to draw both sides.

    glTF culls back faces of single-sided materials; triangles are counter-clockwise
    from the front, flipped where the mesh is mirrored (a bind matrix of negative
    determinant). A primitive whose bones disagree on that is drawn from both sides.
    """
    if prim.material.double_sided or not len(prim.bones):
        return None
    used = np.unique(prim.bones[prim.weights > 0])
    det = np.linalg.det(model.bone_binds[used, :3, :3]) if len(used) else np.ones(1)
    if (det > 0).all():
        return "ccw"
    if (det < 0).all():
        return "cw"
    return None


class Renderer:
    """The scene's GL programs and buffers in one moderngl context.

    Parameters
    ----------
    ctx : moderngl.Context
        An OpenGL ≥ 3.3 context (window or standalone).
    """

    def __init__(self, ctx):
        import moderngl

        check_version(ctx, "viewer")
        self.ctx = ctx
        self._mgl = moderngl
        src = shader_source
        self.parts_prog = ctx.program(vertex_shader=src("parts.vert"), fragment_shader=src("lit.frag"))
        self.parts_shadow_prog = ctx.program(
            vertex_shader=src("parts.vert"), fragment_shader=src("ground.frag")
        )
        self.balls_prog = ctx.program(vertex_shader=src("balls.vert"), fragment_shader=src("lit.frag"))
        self.balls_shadow_prog = ctx.program(
            vertex_shader=src("balls.vert"), fragment_shader=src("ground.frag")
        )
        self.ground_prog = ctx.program(vertex_shader=src("ground.vert"), fragment_shader=src("ground.frag"))
        self.lines_prog = ctx.program(vertex_shader=src("lines.vert"), fragment_shader=src("lines.frag"))
        # (influences, vertex colours) -> moderngl.Program, compiled when first needed
        self._skin_progs: dict[tuple[int, bool], Any] = {}

        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float32)
        self._ground_vbo = ctx.buffer(corners.tobytes())
        self._ground_ibo = ctx.buffer(np.array([0, 2, 1, 0, 3, 2], np.uint32).tobytes())
        self.ground_vao = ctx.vertex_array(
            self.ground_prog, [(self._ground_vbo, "2f", "in_corner")], self._ground_ibo
        )

        ball = meshes.sphere(1.0, segments=24, rings=12)
        self._ball_vbo = ctx.buffer(np.hstack([ball.positions, ball.normals]).astype(np.float32).tobytes())
        self._ball_ibo = ctx.buffer(ball.indices.tobytes())
        self._ball_inst = ctx.buffer(reserve=64 * 7 * 4, dynamic=True)
        self._handle_inst = ctx.buffer(reserve=7 * 4, dynamic=True)
        self.keys_vao = self._balls_vao(self.balls_prog, self._ball_inst)
        self.keys_shadow_vao = self._balls_vao(self.balls_shadow_prog, self._ball_inst)
        self.handle_vao = self._balls_vao(self.balls_prog, self._handle_inst)
        self.handle_shadow_vao = self._balls_vao(self.balls_shadow_prog, self._handle_inst)

        self._lines_vbo = ctx.buffer(reserve=4096 * 6 * 4, dynamic=True)
        self._lines_capacity = 4096
        self._lines_data = np.empty((self._lines_capacity, 6), dtype=np.float32)  # staging for the line buffer
        self.lines_vao = ctx.vertex_array(
            self.lines_prog, [(self._lines_vbo, "3f 3f", "in_position", "in_color")]
        )

        # Everything created above lives as long as the renderer; per-character
        # objects are replaced when another skeleton is drawn.
        gl_objects = (moderngl.Program, moderngl.Buffer, moderngl.VertexArray, moderngl.Texture,
                      moderngl.Framebuffer, moderngl.Renderbuffer)
        self._static = [v for v in vars(self).values() if isinstance(v, gl_objects)]
        self._skeleton = None
        self._skeleton_objs: list = []
        self._joint_tex = None
        self._bone_tex = None
        self._skins: list = []  # (program, vao, material, texture or None, front face) per imported primitive
        self.parts_vao = self.parts_shadow_vao = None
        self.show_skeleton = False  # draw the joints' bones over an imported mesh

    # -- buffers ------------------------------------------------------------------
    def _balls_vao(self, prog, instances):
        return self.ctx.vertex_array(
            prog,
            [
                _layout(prog, self._ball_vbo, "3f 3f", "in_position", "in_normal"),
                _layout(prog, instances, "3f 1f 3f/i", "in_center", "in_radius", "in_color"),
            ],
            self._ball_ibo,
        )

    def _use_skeleton(self, skeleton) -> None:
        """Upload the merged part mesh once per character."""
        if skeleton is self._skeleton:
            return
        self._release_skeleton()
        ctx = self.ctx
        model = skeleton.model
        shadow_only = model is not None and bool(model.primitives)
        if shadow_only:
            # The mesh is skinned; its ground shadow is cast by generated bone capsules
            # (one cheap pass instead of every triangle twice on a software renderer).
            from ..engine.characters.gltf_import import _capsules
            from ..engine.skeleton import Skeleton

            self._use_model(model)
            proxy = Skeleton(skeleton.joints, skeleton.parents, skeleton.offsets,
                             _capsules(skeleton.parents, skeleton.offsets))
            sm = meshes.skeleton_mesh(proxy, detail=8)
        else:
            sm = meshes.skeleton_mesh(skeleton)
        if sm.mesh.triangles:
            vbo = ctx.buffer(np.hstack([sm.mesh.positions, sm.mesh.normals, sm.colors]).astype("f4").tobytes())
            jbo = ctx.buffer(sm.joints.astype(np.int32).tobytes())
            ibo = ctx.buffer(sm.mesh.indices.tobytes())
            pairs = ((self.parts_prog, "parts_vao"), (self.parts_shadow_prog, "parts_shadow_vao"))
            for prog, attr in pairs[1:] if shadow_only else pairs:
                layout = [
                    _layout(prog, vbo, "3f 3f 3f", "in_position", "in_normal", "in_color"),
                    (jbo, "1i", "in_joint"),
                ]
                setattr(self, attr, ctx.vertex_array(prog, layout, ibo))
            self._skeleton_objs += [v for v in (self.parts_vao, self.parts_shadow_vao) if v is not None]
            self._skeleton_objs += [vbo, jbo, ibo]
        self._joint_tex = ctx.texture((5, len(skeleton)), 4, dtype="f4")
        self._joint_tex.filter = (self._mgl.NEAREST, self._mgl.NEAREST)
        self._skeleton_objs.append(self._joint_tex)
        self._skeleton = skeleton

    def _use_model(self, model) -> None:
        """Upload an imported character's primitives (8 bone slots per vertex) and textures."""
        ctx, mgl = self.ctx, self._mgl
        self._bone_tex = ctx.texture((5, max(len(model.bone_joints), 1)), 4, dtype="f4")
        self._bone_tex.filter = (mgl.NEAREST, mgl.NEAREST)
        self._skeleton_objs.append(self._bone_tex)
        for prim in model.primitives:
            n = len(prim.positions)
            influences, bones, weights = skin_streams(prim.weights, prim.bones)
            uv = prim.uv if prim.uv is not None else np.zeros((n, 2), np.float32)
            vbo = ctx.buffer(np.hstack([prim.positions, prim.normals, uv]).astype("f4").tobytes())
            bbo = ctx.buffer(bones.tobytes())
            wbo = ctx.buffer(weights.tobytes())
            ibo = ctx.buffer(prim.indices.astype(np.uint32).tobytes())
            prog = self._skin_program(influences, prim.colors is not None)
            slots = " ".join(["4i"] * (bones.shape[1] // 4)), " ".join(["4f"] * (weights.shape[1] // 4))
            layout = [_layout(prog, vbo, "3f 3f 2f", "in_position", "in_normal", "in_uv"),
                      (bbo, slots[0], *[f"in_bones{i}" for i in range(bones.shape[1] // 4)]),
                      (wbo, slots[1], *[f"in_weights{i}" for i in range(weights.shape[1] // 4)])]
            if prim.colors is not None:
                cbo = ctx.buffer(np.ascontiguousarray(prim.colors, np.float32).tobytes())
                layout.append((cbo, "4f", "in_color"))
                self._skeleton_objs.append(cbo)
            vao = ctx.vertex_array(prog, layout, ibo)
            tex = None
            mat = prim.material
            if mat.texture is not None:
                img = np.ascontiguousarray(mat.texture, dtype=np.uint8)
                tex = ctx.texture((img.shape[1], img.shape[0]), 4, img.tobytes())
                tex.build_mipmaps()
                tex.filter = (mgl.LINEAR_MIPMAP_LINEAR, mgl.LINEAR)
                self._skeleton_objs.append(tex)
            self._skeleton_objs += [vao, vbo, bbo, wbo, ibo]
            self._skins.append((prog, vao, mat, tex, _front_face(model, prim)))
        self._model = model

    def _skin_program(self, influences: int, colors: bool):
        prog = self._skin_progs.get((influences, colors))
        if prog is None:
            prog = self.ctx.program(vertex_shader=skin_shader(influences, colors),
                                    fragment_shader=shader_source("skin.frag"))
            self._skin_progs[influences, colors] = prog
        return prog

    def _write_bones(self, scene: Scene) -> None:
        model = self._model
        mats = model.bone_matrices(scene.worlds).astype(np.float32)
        tints = np.vstack([scene.joint_tints(), np.zeros((1, 4), np.float32)])[model.bone_joints]
        texels = np.empty((len(mats), 5, 4), np.float32)
        texels[:, :4, :] = np.transpose(mats, (0, 2, 1))
        texels[:, 4, :] = tints
        assert self._bone_tex is not None  # made with the model's buffers
        self._bone_tex.write(texels.tobytes())

    def _draw_skins(self, vp, eye) -> None:
        ctx, mgl = self.ctx, self._mgl
        assert self._bone_tex is not None
        self._bone_tex.use(0)
        for prog in self._skin_progs.values():
            prog["u_view_proj"].write(vp)
            prog["u_flatten"].value = 0
            prog["u_bones"].value = 0
            prog["u_eye"].value = eye
            prog["u_light_dir"].value = LIGHT_DIR
            if "u_texture" in prog:
                prog["u_texture"].value = 1
        # opaque and masked first, then blended ones without depth writes
        for blend in (False, True):
            for prog, vao, mat, tex, front in self._skins:
                if (mat.alpha_mode == "BLEND") != blend:
                    continue
                prog["u_base_color"].value = tuple(float(v) for v in mat.base_color)
                prog["u_textured"].value = 1 if tex is not None else 0
                prog["u_alpha_mode"].value = {"OPAQUE": 0, "MASK": 1, "BLEND": 2}.get(mat.alpha_mode, 0)
                prog["u_alpha_cutoff"].value = float(mat.alpha_cutoff)
                if tex is not None:
                    tex.use(1)
                if front is not None:
                    ctx.front_face = front
                    ctx.enable(mgl.CULL_FACE)
                if blend:
                    ctx.enable(mgl.BLEND)
                    ctx.blend_func = mgl.SRC_ALPHA, mgl.ONE_MINUS_SRC_ALPHA
                    ctx.depth_mask = False
                vao.render()
                if blend:
                    ctx.disable(mgl.BLEND)
                    ctx.depth_mask = True
                if front is not None:
                    ctx.disable(mgl.CULL_FACE)
                    ctx.front_face = "ccw"

    def _release_skeleton(self) -> None:
        for obj in self._skeleton_objs:
            obj.release()
        self._skeleton_objs = []
        self._skins = []
        self._model = None
        self._bone_tex = None
        self._skeleton = self._joint_tex = None
        self.parts_vao = self.parts_shadow_vao = None

    @staticmethod
    def _write_instances(buffer, centers, radii, colors) -> None:
        """Per-instance (centre, radius, colour) rows; grows the buffer when needed."""
        data = np.hstack([centers, radii[:, None], colors]).astype(np.float32).tobytes()
        if len(data) > buffer.size:
            buffer.orphan(2 * len(data))
        if data:
            buffer.write(data)

    def _write_lines(self, segments: list[tuple[np.ndarray, tuple]], pairs=None):
        """Pack polylines (points (k, 3), colour) into the line buffer; (first, count) each.

        ``pairs`` (points (2k, 3), colour), drawn as separate segments, go after them;
        returns (the polylines' ranges, the pairs' (first, count) or None).
        """
        pieces = [(np.asarray(pts).reshape(-1, 3), color) for pts, color in segments]
        if pairs is not None and len(pairs[0]) >= 2:
            pieces.append((np.asarray(pairs[0]).reshape(-1, 3), pairs[1]))
            with_pairs = True
        else:
            with_pairs = False
        total = sum(len(pts) for pts, _ in pieces if len(pts) >= 2)
        if total == 0:
            return [], None
        if total > self._lines_capacity:
            self._lines_capacity = 2 * total
            self._lines_vbo.orphan(self._lines_capacity * 6 * 4)
            self._lines_data = np.empty((self._lines_capacity, 6), dtype=np.float32)
        # Filled in place, not stacked: a 72,000-point path was ~9 ms of every frame
        # (float32 copies, a tiled colour, hstack, vstack and tobytes) on the window's thread.
        data, ranges, first = self._lines_data, [], 0
        for pts, color in pieces:
            if len(pts) < 2:
                continue
            data[first:first + len(pts), :3] = pts
            data[first:first + len(pts), 3:] = color
            ranges.append((first, len(pts)))
            first += len(pts)
        pair_range = ranges.pop() if with_pairs else None
        self._lines_vbo.write(data[:first].data)
        return ranges, pair_range

    # -- drawing ------------------------------------------------------------------
    def draw(self, scene: Scene, camera: Camera, size: tuple[int, int], offset=(0, 0), clear: bool = True,
             ground: bool = True) -> None:
        """Draw ``scene`` seen by ``camera`` into the current framebuffer.

        ``size`` (w, h) is the view's size and ``offset`` (x, y) its lower-left corner,
        framebuffer pixels. ``clear`` clears the whole framebuffer first; ``ground``
        draws the ground (off for the second and later characters of a scene, drawn
        over the first's ground so its shadows stay).
        """
        ctx, mgl = self.ctx, self._mgl
        w, h = int(size[0]), int(size[1])
        vp = _mat(camera.view_projection((w, h)))
        eye = tuple(float(v) for v in camera.eye)
        center = scene.worlds[0, :3, 3]
        ground_center = (float(center[0]), 0.0, float(center[2]))
        fade = max(6.0, 2.5 * camera.distance)

        # Everything this frame reads goes up before its first draw: a software renderer
        # (llvmpipe) queues draws, and writing a texture or buffer the queued ones hold
        # (textures stay bound from the last frame) would make it finish them first,
        # splitting the frame in two passes over the framebuffer.
        self._use_skeleton(scene.skeleton)
        self._write_joints(scene)
        if self._skins:
            self._write_bones(scene)
        centers, radii, colors = scene.balls()
        handles = scene.handle_balls()[0]
        n_handles = len(handles)
        n_keys = len(centers) - n_handles
        self._write_instances(self._ball_inst, centers[:n_keys], radii[:n_keys], colors[:n_keys])
        if n_handles:
            self._write_instances(self._handle_inst, centers[n_keys:], radii[n_keys:], colors[n_keys:])
        bones = []  # the bones overlay over an imported mesh (B)
        if self._skins and self.show_skeleton:
            bones = [(np.stack([scene.worlds[p, :3, 3], scene.worlds[j, :3, 3]]), (1.0, 0.85, 0.2))
                     for j, p in enumerate(scene.skeleton.parents) if p >= 0]
        lines = []  # the path and the handles' drop lines
        if scene.path is not None:
            lines.append((scene.path, PATH_COLOR if scene.path_color is None else scene.path_color))
        for hx, hy, hz in handles:
            if hy > SHADOW_HEIGHT:
                lines.append((np.array([[hx, SHADOW_HEIGHT * 2, hz], [hx, hy, hz]]), DROP_LINE_COLOR))
        pairs = None
        if scene.ghosts is not None:
            pairs = (take_view.bone_segments(scene.skeleton.parents, scene.ghosts), take_view.GHOST_COLOR)
        ranges, pair_range = self._write_lines(bones + lines, pairs)
        bone_ranges, ranges = ranges[:len(bones)], ranges[len(bones):]  # every bone is a 2-point line

        if clear:
            ctx.clear(*BACKGROUND, 1.0, depth=1.0)
        ctx.viewport = (int(offset[0]), int(offset[1]), w, h)
        ctx.enable(mgl.DEPTH_TEST)
        ctx.disable(mgl.CULL_FACE | mgl.BLEND)
        ctx.depth_func = "<="

        # Ground.
        if ground:
            g = self.ground_prog
            g["u_view_proj"].write(vp)
            self._ground_uniforms(g, ground_center, fade, 1.0)
            g["u_extent"].value = fade * 1.05
            self.ground_vao.render()

        # Shadows: opaque darker ground, no depth writes so they never hide each other's grid.
        ctx.depth_mask = False
        if self.parts_shadow_vao is not None:
            p = self.parts_shadow_prog
            p["u_view_proj"].write(vp)
            p["u_flatten"].value = 1
            p["u_shadow_height"].value = SHADOW_HEIGHT
            p["u_shadow_dir"].value = SHADOW_DIR
            self._ground_uniforms(p, ground_center, fade, CHARACTER_SHADE)
            assert self._joint_tex is not None  # uploaded by _use_skeleton
            self._joint_tex.use(0)
            p["u_joints"].value = 0
            self.parts_shadow_vao.render()
        b = self.balls_shadow_prog
        b["u_view_proj"].write(vp)
        b["u_flatten"].value = 1
        self._ground_uniforms(b, ground_center, fade, KEY_SHADE)
        if n_keys:
            b["u_shadow_height"].value = SHADOW_HEIGHT * 1.5
            self.keys_shadow_vao.render(instances=n_keys)
        if n_handles:
            # The handles' shadows are drawn last and darkest: they are drag targets.
            b["u_shadow_height"].value = SHADOW_HEIGHT * 2
            b["u_shade"].value = HANDLE_SHADE
            if scene.layer_handles is None:
                self.handle_shadow_vao.render(instances=n_handles)
            else:  # each layer's shadow in its layer's colour: one draw per layer (a few)
                for k in range(n_keys, len(centers)):
                    self._write_instances(self._handle_inst, centers[k:k + 1], radii[k:k + 1], colors[k:k + 1])
                    b["u_tint"].value = (*(float(v) for v in colors[k]), LAYER_SHADOW_TINT)
                    self.handle_shadow_vao.render(instances=1)
                b["u_tint"].value = (0.0, 0.0, 0.0, 0.0)
                self._write_instances(self._handle_inst, centers[n_keys:], radii[n_keys:], colors[n_keys:])
        ctx.depth_mask = True

        # Character.
        if self.parts_vao is not None:
            p = self.parts_prog
            p["u_view_proj"].write(vp)
            p["u_flatten"].value = 0
            p["u_eye"].value = eye
            p["u_light_dir"].value = LIGHT_DIR
            assert self._joint_tex is not None  # uploaded by _use_skeleton
            self._joint_tex.use(0)
            p["u_joints"].value = 0
            self.parts_vao.render()
        if self._skins:
            self._draw_skins(vp, eye)
        if bone_ranges or ranges or pair_range:
            self.lines_prog["u_view_proj"].write(vp)
        if bone_ranges:
            ctx.disable(mgl.DEPTH_TEST)
            for first, count in bone_ranges:
                self.lines_vao.render(mgl.LINE_STRIP, vertices=count, first=first)
            ctx.enable(mgl.DEPTH_TEST)

        # Keys and handle.
        b = self.balls_prog
        b["u_view_proj"].write(vp)
        b["u_flatten"].value = 0
        b["u_eye"].value = eye
        b["u_light_dir"].value = LIGHT_DIR
        if n_keys:
            self.keys_vao.render(instances=n_keys)
        if n_handles:
            self.handle_vao.render(instances=n_handles)

        # Path and the handles' drop lines.
        for first, count in ranges:
            self.lines_vao.render(mgl.LINE_STRIP, vertices=count, first=first)
        if pair_range:
            # Ghosts overlay the character (most of their bones lie inside its parts).
            ctx.disable(mgl.DEPTH_TEST)
            self.lines_vao.render(mgl.LINES, vertices=pair_range[1], first=pair_range[0])
            ctx.enable(mgl.DEPTH_TEST)

    def _ground_uniforms(self, prog, center, fade, shade) -> None:
        prog["u_center"].value = center
        prog["u_ground"].value = GROUND
        prog["u_line"].value = GRID_LINE
        prog["u_background"].value = BACKGROUND
        prog["u_fade"].value = fade
        prog["u_shade"].value = shade

    def _write_joints(self, scene: Scene) -> None:
        w = np.asarray(scene.worlds, dtype=np.float32)
        texels = np.empty((len(w), 5, 4), np.float32)
        texels[:, :4, :] = np.transpose(w, (0, 2, 1))  # the 4 columns of each matrix
        texels[:, 4, :] = scene.joint_tints()
        assert self._joint_tex is not None
        self._joint_tex.write(texels.tobytes())

    def release(self) -> None:
        """Free every GL object this renderer made (the context stays)."""
        self._release_skeleton()
        for obj in [*self._static, *self._skin_progs.values()]:
            obj.release()
        self._static = []
        self._skin_progs = {}


class OffscreenRenderer:
    """Headless rendering to numpy arrays through EGL (no window, no display).

    Parameters
    ----------
    size : (int, int)
        Default frame size (width, height), pixels.
    samples : int
        Multisampling (0 or 1: none). 4 gives smooth edges at about 3× the cost on
        a CPU renderer.

    Examples
    --------
    >>> r = OffscreenRenderer((640, 360))               # doctest: +SKIP
    >>> image = r.render(rig, handle=(0.3, 1.2, 0.4))   # (360, 640, 3) uint8
    """

    def __init__(self, size: tuple[int, int] = (1280, 720), samples: int = 4, ctx=None):
        import moderngl

        self._own_ctx = ctx is None
        if ctx is None:
            try:
                ctx = moderngl.create_standalone_context(backend="egl", require=REQUIRED_GL)  # type: ignore[arg-type]
            except ValueError as err:  # moderngl reports a too-old version this way
                raise PuppetError(f"off-screen rendering: {err}; OpenGL 3.3 or newer is needed") from None
            except Exception as err:
                found = _probe_egl()
                if found:
                    raise PuppetError(
                        f"off-screen rendering: OpenGL 3.3 or newer is needed, found {found}; "
                        "update Mesa or the graphics driver"
                    ) from None
                raise PuppetError(
                    f"off-screen rendering: cannot create an EGL OpenGL context ({err}); "
                    "install Mesa (Debian: libegl1 libegl-mesa0 libgl1-mesa-dri)"
                ) from None
        self.ctx = ctx
        self.renderer = Renderer(ctx)
        self.samples = max(int(samples), 0)
        if self.samples > 1:
            self.samples = min(self.samples, ctx.max_samples)
        self.size = (int(size[0]), int(size[1]))
        self._fbo_size = None
        self._objs: list = []  # the framebuffers and their attachments, for the current size
        self.camera = Camera()

    def _framebuffers(self, size) -> None:
        if self._fbo_size == size:
            return
        ctx = self.ctx
        for obj in self._objs:
            obj.release()
        color = ctx.texture(size, 3)
        depth = ctx.depth_renderbuffer(size)
        self._resolve = ctx.framebuffer(color_attachments=[color], depth_attachment=depth)
        self._objs = [color, depth, self._resolve]
        if self.samples > 1:
            mcolor = ctx.renderbuffer(size, 3, samples=self.samples)
            mdepth = ctx.depth_renderbuffer(size, samples=self.samples)
            self._target = ctx.framebuffer(color_attachments=[mcolor], depth_attachment=mdepth)
            self._objs += [mcolor, mdepth, self._target]
        else:
            self._target = self._resolve
        self._fbo_size = size

    def render_scene(self, scene: Scene, camera: Camera | None = None, size=None) -> np.ndarray:
        """Render a prepared scene; returns ``(H, W, 3) uint8``, top row first."""
        return self.render_scenes([scene], [self.renderer], camera, size)

    def render_scenes(self, scenes: list[Scene], renderers: list[Renderer], camera: Camera | None = None,
                      size=None) -> np.ndarray:
        """Render several characters' scenes into one image, each by its own :class:`Renderer` of this context.

        One renderer per character keeps each one's meshes uploaded once; the first
        draws the ground. Returns ``(H, W, 3) uint8``, top row first.
        """
        size = tuple(int(v) for v in (size or self.size))
        if size[0] < 1 or size[1] < 1 or size[0] > 16384 or size[1] > 16384:
            raise PuppetError(f"render: size {size[0]}x{size[1]} is out of range (1..16384 pixels)")
        with self.ctx:
            self._framebuffers(size)
            self._target.use()
            for i, (scene, renderer) in enumerate(zip(scenes, renderers)):
                renderer.draw(scene, camera or self.camera, size, clear=i == 0, ground=i == 0)
            if self._target is not self._resolve:
                self.ctx.copy_framebuffer(self._resolve, self._target)
            data = self._resolve.read(components=3, alignment=1)
        return np.frombuffer(data, np.uint8).reshape(size[1], size[0], 3)[::-1].copy()

    def render(self, rig, handle=None, pose=None, camera: Camera | None = None, size=None,
               **scene_options) -> np.ndarray:
        """Render ``rig`` with the handle at ``handle`` (3,), metres.

        ``pose`` defaults to the rig's pose at the handle; ``camera`` to
        :attr:`camera`; ``size`` (w, h) to :attr:`size`. Other keywords go to
        :func:`~puppet.viewer.scene.build_scene` (``path``, ``selected_key``, …).
        Returns ``(H, W, 3) uint8``.
        """
        scene = build_scene(rig, handle, pose, **scene_options)
        return self.render_scene(scene, camera, size)

    def frames(self, rig, handles, camera: Camera | None = None, size=None, **scene_options):
        """Render the handle path ``handles`` (N, 3) frame by frame (for video export).

        The poses of all N handle positions are evaluated in one batched call; yields
        ``(H, W, 3) uint8`` arrays, one per handle position.
        """
        handles = np.asarray(handles, dtype=np.float64).reshape(-1, 3)
        poses = rig.poses_at(handles) if len(rig) and len(handles) else None
        for i, h in enumerate(handles):
            yield self.render(rig, h, pose=None if poses is None else poses[i], camera=camera, size=size,
                              **scene_options)

    def release(self) -> None:
        self.renderer.release()
        for obj in self._objs:
            obj.release()
        self._objs = []
        self._fbo_size = None
        if self._own_ctx:
            self.ctx.release()
            self._own_ctx = False


def save_png(image: np.ndarray, path) -> Path:
    """Write an ``(H, W, 3) uint8`` image as PNG atomically (:func:`puppet.atomic.atomic_path`)."""
    from PIL import Image

    from ..atomic import atomic_path

    path = Path(path)
    if path.parent and not path.parent.exists():
        raise PuppetError(f"{path}: folder {path.parent} does not exist")
    with atomic_path(path) as tmp:
        Image.fromarray(np.ascontiguousarray(image)).save(tmp, format="PNG")
    return path
