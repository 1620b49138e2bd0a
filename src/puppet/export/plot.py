"""A one-page PNG of a take: the handle path in 3D and per axis with the keys, and the
joint angles over time (matplotlib, Agg backend: no display needed).

- Top left: the handle path in 3D (world Y up drawn as the plot's vertical axis),
  coloured from start (light) to end (dark), with the rig's keys as yellow balls
  labelled beside the plot with leader lines (so labels never overlap), and the
  start (ring) and end (cross) drawn over the keys (a take often starts at one).
- Top right: x, y, z of the handle against time; each key's coordinates as faint
  dotted lines in its axis' colour, device gaps shaded grey, markers as vertical lines.
- Bottom: every joint's rotation angle away from rest (degrees) against time; the
  joints that move most are labelled, in a qualitative palette (no greys or
  near-duplicates), the rest thin and grey. With an edited rig (``puppet plot --rig``)
  the edited curves are drawn solid over the take's own ones dashed, so the edit's
  effect on the whole take shows.

Layers: a layered take's every track is drawn in its layer's colour (the viewer's), in
3D and per axis (one line style per layer), with every layer's keys labelled
``layer key N``; the joint angles are the composited poses the exporters write. An
edited rig must have the take's layers, one per track (a plain take's one track is the
layer ``main``): :func:`check_layers` says in one line which layer does not match and
what to do.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import PuppetError
from . import atomic_output

HANDLE_PINK = "#ff4fa3"
KEY_YELLOW = "#f5c400"
AXIS_COLORS = ("#d62728", "#2ca02c", "#1f77b4")  # x red, y green, z blue
#: The labelled joints' colours: a qualitative palette of distinct hues (matplotlib's tab10 without
#: its grey, which the unlabelled joints use).
JOINT_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#bcbd22",
                "#17becf")
OTHER_JOINTS = "0.75"
LABELLED_JOINTS = 8
#: Line styles of the layers' tracks in the per-axis plot, lowest layer first.
LAYER_STYLES = ("-", "--", ":", "-.")


def write(take, path, fps: float = 30, rig=None, progress=None, width: float = 12.0, height: float = 9.0,
          dpi: int = 100, **options) -> Path:
    """Draw ``take`` (evaluated with ``rig``, default its own) to the PNG ``path``.

    ``fps`` sets how finely the joint angles are sampled; the handle is drawn at
    every recorded sample.
    """
    if options:
        raise TypeError(f"plot takes no options {sorted(options)}")
    fig = figure(take, fps=fps, rig=rig, progress=progress, width=width, height=height, dpi=dpi)
    path = Path(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def figure(take, fps: float = 30, rig=None, progress=None, width: float = 12.0, height: float = 9.0,
           dpi: int = 100):
    """The plot of ``take`` as a matplotlib ``Figure`` (Agg canvas; :func:`write` saves it)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..engine.rig import key_label
    from ..layers import LayeredRig

    check_layers(take, rig)
    rig_used = rig if rig is not None else take.final_rig()
    t0 = take.times[0] if len(take) else 0.0
    paths = track_paths(take, rig_used)  # [(name, times from the first sample, world handles, colour)]
    handles = np.vstack([p for _, _, p, _ in paths])
    ft, angles, own = angle_curves(take, rig, fps, progress)
    if isinstance(rig_used, LayeredRig):
        key_sets = [(x.name, x.rig) for x in rig_used.layers]
        key_colors = [matplotlib.colors.to_hex(rig_used.color_of(x)) for x in rig_used.layers]
    else:
        key_sets, key_colors = [("", rig_used)], [KEY_YELLOW]
    keys = np.array([k.position for _, r in key_sets for k in r.keys]).reshape(-1, 3)
    key_names = [f"{name} {key_label(i)}".strip() for name, r in key_sets for i in range(len(r))]
    key_edge = [c for (_, r), c in zip(key_sets, key_colors) for _ in range(len(r))]
    n_keys = len(keys)

    fig = Figure(figsize=(width, height), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 2, height_ratios=(1.15, 1.0))
    title = take.path.name if take.path else "take"
    layers = f", {len(paths)} layers" if take.tracks is not None else ""
    fig.suptitle(f"{title}: {len(take)} samples, {take.duration:.2f} s, {n_keys} keys{layers}")

    # 3D path. matplotlib's vertical axis is z: plot world (x, z, y) so Y is up. Drawing order, not
    # depth, decides what is on top, so the start and end marks stay visible over a key ball.
    ax3 = fig.add_subplot(grid[0, 0], projection="3d")
    ax3.computed_zorder = False
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    for n, (name, _, pts, color) in enumerate(paths):
        if len(pts) > 1:
            if color is None:  # a plain take: light to dark along time
                colors = matplotlib.colormaps["RdPu"](np.linspace(0.35, 1.0, len(pts) - 1))
            else:  # a layer: its colour, light to full along time
                fade = np.linspace(0.35, 1.0, len(pts) - 1)[:, None]
                colors = np.hstack([1 - fade * (1 - np.asarray(matplotlib.colors.to_rgb(color))),
                                    np.ones((len(pts) - 1, 1))])
            segs = np.stack([pts[:-1], pts[1:]], axis=1)[..., [0, 2, 1]]
            ax3.add_collection3d(Line3DCollection(segs, colors=colors, linewidths=1.5, zorder=1,
                                                  label=name or None))
        mark = color or HANDLE_PINK
        ax3.scatter(*pts[:1, [0, 2, 1]].T, facecolors="none", edgecolors=mark, linewidths=2.2, s=200,
                    marker="o", label="start" if n == 0 else None, depthshade=False, zorder=4)
        ax3.scatter(*pts[-1:, [0, 2, 1]].T, color=mark, edgecolors="#5a0030", linewidths=0.8, s=110,
                    marker="X", label="end" if n == 0 else None, depthshade=False, zorder=5)
    if len(keys):
        ax3.scatter(*keys[:, [0, 2, 1]].T, color=KEY_YELLOW, edgecolors=key_edge if len(paths) > 1 else "#7a6200",
                    linewidths=1.5 if len(paths) > 1 else 1.0, s=90, label="keys", depthshade=False, zorder=2)
    allpts = np.vstack([handles, keys]) if len(keys) else handles
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 0.05) * 1.1
    ax3.set_xlim(centre[0] - half, centre[0] + half)
    ax3.set_ylim(centre[2] - half, centre[2] + half)
    ax3.set_zlim(centre[1] - half, centre[1] + half)
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("z (m)")
    ax3.set_zlabel("y (m, up)")
    ax3.set_title("handle path (world)")
    ax3.legend(loc="upper left", fontsize=8)
    if len(keys):
        _label_keys(ax3, keys, key_names)

    # Per axis (a layered take: one line style per layer).
    ax = fig.add_subplot(grid[0, 1])
    for n, (layer, t, pts, _) in enumerate(paths):
        style = LAYER_STYLES[n % len(LAYER_STYLES)]
        for a, (name, col) in enumerate(zip("xyz", AXIS_COLORS)):
            ax.plot(t, pts[:, a], color=col, lw=1.4, ls=style, label=f"{layer} {name}" if layer else f"handle {name}")
    if take.tracks is None:
        for a, col in enumerate(AXIS_COLORS):
            for k in keys:
                ax.axhline(k[a], color=col, lw=0.6, ls=":", alpha=0.6)
    gaps = take.gaps() if take.tracks is None else [g for tr in take.tracks for g in tr.gaps]
    for start, end in gaps:
        ax.axvspan(start - t0, end - t0, color="0.85", zorder=0, label="device gap")
    for e in take.markers():
        ax.axvline(e.t - t0, color="0.3", lw=0.8, ls="--")
        ax.text(e.t - t0, ax.get_ylim()[1], f" {e.data.get('label', '')}", fontsize=8, va="top")
    for e in take.events:
        if e.kind in ("key_set", "key_removed", "key_moved"):
            ax.axvline(e.t - t0, color=KEY_YELLOW, lw=1.0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("metres")
    ax.set_title("handle per axis (dotted: key coordinates; yellow: key edits)" if take.tracks is None
                 else "each layer's handle per axis (line style: the layer)")
    handles_, labels_ = ax.get_legend_handles_labels()
    seen = dict(zip(labels_, handles_))
    ax.legend(seen.values(), seen.keys(), fontsize=8, loc="best")
    ax.grid(alpha=0.3)

    # Joint angles.
    axj = fig.add_subplot(grid[1, :])
    sk = rig_used.skeleton
    spread = angles.max(axis=0) - angles.min(axis=0) if len(angles) else np.zeros(len(sk))
    labelled = [int(j) for j in np.argsort(spread)[::-1][:LABELLED_JOINTS]]
    for j in range(len(sk)):
        if j not in labelled:
            axj.plot(ft, angles[:, j], lw=0.8, color=OTHER_JOINTS, zorder=1)
            if own is not None:
                axj.plot(ft, own[:, j], lw=0.6, ls="--", color=OTHER_JOINTS, zorder=1)
    for n, j in enumerate(labelled):  # most moving first: the first colours of the palette
        color = JOINT_COLORS[n % len(JOINT_COLORS)]
        axj.plot(ft, angles[:, j], lw=1.4, color=color, label=sk.joints[j], zorder=2)
        if own is not None:
            axj.plot(ft, own[:, j], lw=1.0, ls="--", color=color, alpha=0.8, zorder=2)
    axj.set_xlabel("time (s)")
    axj.set_ylabel("rotation from rest (degrees)")
    if own is None:
        axj.set_title(f"joint angles (labelled: the {len(labelled)} that move most)")
    else:
        moved = float(np.abs(angles - own).max()) if own.size else 0.0
        axj.set_title(f"joint angles with the edited rig (solid) and as performed (dashed), largest change "
                      f"{moved:.1f}° (labelled: the {len(labelled)} that move most)")
    axj.grid(alpha=0.3)
    axj.legend(fontsize=8, ncol=4, loc="upper right")
    return fig


def track_paths(take, rig) -> list[tuple[str, np.ndarray, np.ndarray, str | None]]:
    """What the handle panels draw: ``(layer, times (n,) from the take's first sample, world handles (n, 3),
    colour)`` per track; a plain take's one path has no layer name and no colour (the pink gradient)."""
    from matplotlib.colors import to_hex

    from ..layers import LayeredRig

    t0 = take.times[0] if len(take) else 0.0
    if take.tracks is None:
        return [("", take.times - t0, take.world_handles(), None)]
    out = []
    for tr in take.tracks:
        if not len(tr.times):
            continue
        color = None
        if isinstance(rig, LayeredRig) and tr.layer in rig.names:
            color = to_hex(rig.color_of(rig.layer(tr.layer)))
        pts = tr.handles
        if tr.placements is not None:  # a walking layer's handle is in the character's frame
            from ..engine.placement import world_points

            pts = world_points(tr.placements, pts)
        out.append((tr.layer, tr.times - t0, pts, color))
    return out


def check_layers(take, rig) -> None:
    """Raise a one-line :class:`PuppetError` if ``rig`` cannot stand in for the take's rig.

    A layered take needs a layered rig with one layer per track, by name; a plain take
    (one track, the layer ``main``) a plain rig or a layered one whose only layer is
    ``main``. None (the take's own rig) always fits.
    """
    if rig is None:
        return
    from ..layers import MAIN, LayeredRig

    name = take.path.name if take.path else "the take"
    tracks = [tr.layer for tr in take.tracks] if take.tracks is not None else [MAIN]
    if not isinstance(rig, LayeredRig):
        if take.tracks is None:
            return
        raise PuppetError(f"--rig: a rig of one key set cannot stand in for the layers of {name} "
                          f"({', '.join(tracks)}); give a rig file with those layers (e.g. the take's own rig "
                          "edited and saved as a version-2 rig)")
    for layer in rig.names:
        if layer not in tracks:
            what = ("a plain take's one track is the layer 'main'" if take.tracks is None
                    else f"its tracks: {', '.join(tracks)}")
            raise PuppetError(f"--rig: layer {layer!r} has no track in {name} ({what}); rename the layer to the "
                              "track it should follow, or remove it")
    for track in tracks:
        if track not in rig.names:
            raise PuppetError(f"--rig: the track of layer {track!r} in {name} has no layer in this rig "
                              f"(its layers: {', '.join(rig.names)}); add a layer named {track!r} or rename one")


def _poses(take, rig, fps, progress=None):
    """The take's poses with ``rig`` (None: its own) at ``fps`` (None: its samples)."""
    from ..layers import LayeredRig

    if isinstance(rig, LayeredRig) and take.tracks is None:
        # A plain take is the one track of the layer 'main' (check_layers): composite it as the layered
        # exports do, through the same call a layered take takes.
        from ..layers import MAIN
        from ..takes.layered import Track
        from ..takes.layered import evaluate as evaluate_layered

        if take.placements is not None:
            raise PuppetError(f"--rig: {take.source} walks; a walking take is plotted with a plain rig")
        times = take.times if fps is None else take.frame_times(fps)
        return evaluate_layered(rig, [Track(MAIN, take.times, take.handles, gaps=take.gaps())], times)
    return take.poses(rig=rig, fps=fps, progress=progress)


def angle_curves(take, rig=None, fps: float = 30, progress=None):
    """(times (F,), angles (F, m), own (F, m) or None): joint angles from rest, degrees.

    ``angles`` are evaluated with ``rig`` (default the take's own, key edits during it
    replayed); with an edited ``rig``, ``own`` are the take's own for comparison. The
    angles are of the pose every display shows (true rotations, as in the video and the
    exports). Frames are at ``fps`` (the recorded samples for a one-sample take); times
    are seconds from the first sample.
    """
    def curves(r, prog):
        poses = _poses(take, r, fps if len(take) >= 2 else None, prog)
        angles = poses.exact_angles()
        return np.degrees(angles, out=angles)  # the take view's curves, bit for bit

    if len(take) >= 2:
        ft = take.frame_times(fps) - take.times[0]
    else:
        ft = take.times - take.times[0]
    own = curves(None, None) if rig is not None else None
    return ft, curves(rig, progress), own


def _label_keys(ax3, keys: np.ndarray, labels: list[str]) -> None:
    """Label the key balls so that no two labels overlap, with a leader line where one moved away.

    Each label goes beside its ball (to the right, else left, above, below, then ever
    farther out) at the first place where its box touches no other label and no ball
    on screen. Positions are offsets in points from the ball, worked out after the
    layout is fixed, so they hold in the saved PNG.
    """
    from mpl_toolkits.mplot3d import proj3d

    fig = ax3.figure
    fig.canvas.draw()  # fixes the constrained layout, so screen positions are final
    x2, y2, _ = proj3d.proj_transform(keys[:, 0], keys[:, 2], keys[:, 1], ax3.get_proj())
    to_points = 72.0 / fig.dpi
    screen = ax3.transData.transform(np.column_stack([x2, y2])) * to_points  # (n, 2) points
    fontsize = 8.0
    h = 1.25 * fontsize
    ball = 6.0  # a key ball's radius on screen, points (scatter s=90)
    taken: list[tuple[float, float, float, float]] = []

    def free(box) -> bool:
        x0, y0, x1, y1 = box
        if any(x0 < b[2] and b[0] < x1 and y0 < b[3] and b[1] < y1 for b in taken):
            return False
        return not any(x0 - ball < sx < x1 + ball and y0 - ball < sy < y1 + ball for sx, sy in screen)

    for i in np.argsort(-screen[:, 1], kind="stable"):  # top to bottom
        sx, sy = screen[i]
        w = 0.72 * fontsize * len(labels[i])  # DejaVu Sans averages ~0.68 em per character here
        choice = None
        for reach in (ball + 2, 2 * ball + 6, 3 * ball + 14, 5 * ball + 24, 8 * ball + 40):
            for dx, dy in ((reach, -h / 2), (-reach - w, -h / 2), (-w / 2, reach), (-w / 2, -reach - h),
                           (reach, reach), (reach, -reach - h), (-reach - w, reach), (-reach - w, -reach - h)):
                box = (sx + dx, sy + dy, sx + dx + w, sy + dy + h)
                if free(box):
                    choice = (dx, dy, reach)
                    break
            if choice is not None:
                break
        if choice is None:  # crowded beyond reason: stack it below everything placed so far
            low = min([b[1] for b in taken] + [sy]) - h - 2
            choice = (ball + 2, low - sy, 99.0)
        dx, dy, reach = choice
        taken.append((sx + dx, sy + dy, sx + dx + w, sy + dy + h))
        leader = {"arrowstyle": "-", "color": "#7a6200", "lw": 0.6, "shrinkA": 0, "shrinkB": ball}
        text = ax3.annotate(labels[i], xy=(x2[i], y2[i]), xycoords="data", xytext=(dx, dy + h / 2),
                            textcoords="offset points", ha="left", va="center", fontsize=fontsize,
                            gid="key label", arrowprops=leader if reach > ball + 2 else None)
        text.set_in_layout(False)
