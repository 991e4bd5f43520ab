"""The preview's figures (matplotlib, PNG): plan and elevation to scale, E maps, coverage,
methods."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from omnistereo.html import pyplot
from omnistereo.preview.analysis import (
    COVERAGE,
    WALL_MARGIN,
    Scene,
    Slice,
    near_face,
    optical_axis,
    region_bounds,
)
from scenes.outputs import write_figure


# ------------------------------------------------------------------ figures (matplotlib)
def save_figure(fig, path) -> str:
    """PNG of a matplotlib figure, written checked and fsynced; returns the file name."""
    try:
        write_figure(path, fig, dpi=fig.dpi, metadata={"Software": None}, bbox_inches="tight")
    finally:
        pyplot().close(fig)
    return Path(path).name


def nice_length(extent: float) -> float:
    """1, 2 or 5 times a power of ten, about a fifth of ``extent``."""
    raw = max(extent / 5.0, 1e-6)
    p = 10 ** math.floor(math.log10(raw))
    return min((m * p for m in (1, 2, 5, 10)), key=lambda x: abs(x - raw))


def _scale_bar(ax, extent, loc="lower left", anchor=(1.02, 0.0)):
    """A scale bar of :func:`nice_length` beside the axes (``anchor`` in axes coordinates)."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    L = nice_length(extent)
    label = f"{L:g} m" if L >= 1 else f"{100 * L:g} cm"
    return ax.add_artist(
        AnchoredSizeBar(
            ax.transData,
            L,
            label,
            loc,
            pad=0.4,
            sep=3,
            frameon=False,
            size_vertical=extent / 250,
            bbox_to_anchor=anchor,
            bbox_transform=ax.transAxes,
            borderpad=0.0,
        )
    )


def _legend_and_scale_bar(fig, ax, extent) -> None:
    """The legend right of the axes and the scale bar below it: under the legend's last row
    where a flat drawing leaves the legend taller than the axes (else at the axes' foot)."""
    bar = _scale_bar(ax, extent)
    leg = ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    ax.apply_aspect()  # where drawing puts the axes (equal aspect shrinks a flat one)
    r = fig.canvas.get_renderer()
    lb = leg.get_window_extent(r)
    if lb.overlaps(bar.get_window_extent(r)):
        bar.remove()
        y0 = ax.transAxes.inverted().transform((0.0, lb.y0))[1]
        _scale_bar(ax, extent, "upper left", (1.02, y0 - 0.02))
        fig.tight_layout()


def _hull2(pts2):
    from scipy.spatial import ConvexHull, QhullError

    pts2 = np.asarray(pts2, dtype=float)
    try:
        return pts2[ConvexHull(pts2).vertices]
    except (QhullError, ValueError):
        return pts2


def cone_points(entry, length: float, n: int = 96) -> np.ndarray:
    """(n, 3) ends of the generatrices of a camera's view cone (phi_max), world metres."""
    R = entry.cam2world()[:3, :3]
    pm = entry.camera().phi_max
    psi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    d = np.stack([np.sin(pm) * np.cos(psi), np.sin(pm) * np.sin(psi), np.full(n, np.cos(pm))], 1)
    return np.asarray(entry.position) + length * d @ R.T


CAMERA_COLOURS = ("#d62728", "#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2")


def _draw_region(ax, region, base_dir, axes, colour, label, fill_alpha):
    from matplotlib.patches import Polygon, Rectangle

    first = True
    for b in region.all_boxes():
        lo, hi = b.lo[list(axes)], b.hi[list(axes)]
        ax.add_patch(
            Rectangle(
                lo,
                *(np.maximum(hi - lo, 1e-3)),
                facecolor=colour,
                alpha=fill_alpha,
                edgecolor=colour,
                lw=1.5,
                label=label if first else None,
            )
        )
        first = False
    if region.points is not None:
        P = region._points(Path(base_dir or "."))
        ax.scatter(P[:, axes[0]], P[:, axes[1]], s=4, color=colour, label=label if first else None)
        first = False
    if region.mesh is not None:
        from scenes.room import load_mesh

        V = load_mesh(Path(base_dir or ".") / region.mesh).vertices[:, list(axes)]
        ax.add_patch(
            Polygon(
                _hull2(V),
                closed=True,
                facecolor=colour,
                alpha=fill_alpha,
                edgecolor=colour,
                lw=1.5,
                ls="--",
                label=(label + " (mesh outline)") if first else None,
            )
        )


def blind_half_angle(entry) -> float:
    """Half-angle (radians) of the cone about a camera's optical axis that its hardware hides:
    the rig's :attr:`~scenes.rig.CameraEntry.body` or a calibrated camera's dead disc (0:
    none modelled)."""
    return max(entry.blind_phi(), float(entry.camera().phi_min))


def view_wedge(entry, axes, phi: float, reach: float, n: int = 97) -> np.ndarray | None:
    """(m, 2) polygon, world metres along ``axes``: the cut of the cone of directions within
    ``phi`` of a camera's optical axis by the plane through its viewpoint spanned by the world
    axes ``axes``, out to ``reach``; None where the plane misses the cone.

    A direction ``d = cos t e_i + sin t e_j`` of the plane is in the cone when
    ``d . a >= cos phi``; with ``a_ij = r (cos t0, sin t0)`` the axis in the plane, that is
    ``|t - t0| <= arccos(cos(phi) / r)`` (every direction when ``cos(phi) <= -r``).
    """
    a = optical_axis(entry)[list(axes)]
    O = np.asarray(entry.position, dtype=float)[list(axes)]
    r = float(np.hypot(*a))
    cp = math.cos(phi)
    if cp >= r:  # the plane misses the cone (or only touches it)
        return None
    if cp <= -r:  # every direction of the plane: a disc
        t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        return O + reach * np.stack([np.cos(t), np.sin(t)], 1)
    half = math.acos(cp / r)
    t = math.atan2(a[1], a[0]) + np.linspace(-half, half, n)
    return np.vstack([O[None], O + reach * np.stack([np.cos(t), np.sin(t)], 1)])


def _camera_groups(scene: Scene, axes) -> list[tuple[np.ndarray, list[str]]]:
    """Cameras that fall on one point of the drawing share one label: (point, names)."""
    out: list[tuple[np.ndarray, list[str]]] = []
    tol = 1e-6 * float(np.linalg.norm(scene.shell_hi - scene.shell_lo))
    for e in scene.rig.cameras:
        p = np.asarray(e.position, dtype=float)[list(axes)]
        for q, names in out:
            if np.linalg.norm(q - p) <= tol:
                names.append(e.name)
                break
        else:
            out.append((p, [e.name]))
    return out


def _draw_room(ax, scene: Scene, props, axes, plane: str, worst=None) -> list[str]:
    """The room to scale along the world ``axes`` with the cameras' view cones cut by
    ``plane`` (words: the plane through each viewpoint); returns the caption's phrases, one
    per kind of thing drawn, in the legend's order."""
    from matplotlib.patches import Polygon

    lo, hi = scene.shell_lo, scene.shell_hi
    ax_ = list(axes)
    said = [f"grey outline: the room shell (the regions and cameras plus {WALL_MARGIN:g} m)"]
    ax.add_patch(
        Polygon(
            [
                [lo[ax_[0]], lo[ax_[1]]],
                [hi[ax_[0]], lo[ax_[1]]],
                [hi[ax_[0]], hi[ax_[1]]],
                [lo[ax_[0]], hi[ax_[1]]],
            ],
            closed=True,
            fill=False,
            edgecolor="0.3",
            lw=2,
            label="room shell",
        )
    )
    _draw_region(
        ax, scene.room.measurement, scene.base_dir, axes, "#2b83ba", "measurement region", 0.18
    )
    _draw_region(
        ax, scene.room.placement, scene.base_dir, axes, "#abdda4", "placement region", 0.45
    )
    said += ["blue: the measurement region", "green: the placement region"]
    for k, mesh in enumerate(props):
        ax.add_patch(
            Polygon(
                _hull2(mesh.vertices[:, ax_]),
                closed=True,
                facecolor="0.35",
                alpha=0.7,
                edgecolor="k",
                hatch="//",
                label="obstacle" if k == 0 else None,
            )
        )
    if props:
        said.append("hatched grey: obstacles")
    reach = float(np.linalg.norm(hi - lo))
    blind_any = False
    for k, e in enumerate(scene.rig.cameras):
        col = CAMERA_COLOURS[k % len(CAMERA_COLOURS)]
        pm = e.camera().phi_max
        wedge = view_wedge(e, axes, pm, reach)
        if wedge is not None:
            ax.add_patch(Polygon(wedge, closed=True, facecolor=col, alpha=0.06, edgecolor="none"))
            ax.add_patch(
                Polygon(
                    wedge,
                    closed=True,
                    fill=False,
                    edgecolor=col,
                    lw=1.6,
                    label=f"{e.name}: view cone (phi_max {math.degrees(pm):.1f} deg)",
                )
            )
        beta = blind_half_angle(e)
        blind = view_wedge(e, axes, beta, reach) if beta > 0 else None
        if blind is not None:
            blind_any = True
            ax.add_patch(
                Polygon(
                    blind,
                    closed=True,
                    fill=False,
                    edgecolor=col,
                    hatch="xx",
                    lw=0.8,
                    label=f"{e.name}: blind cone of the body ({math.degrees(beta):.1f} deg)",
                )
            )
        O = np.asarray(e.position, dtype=float)
        a = optical_axis(e)[ax_]
        ax.annotate(
            "",
            O[ax_] + 0.12 * reach * a,
            O[ax_],
            arrowprops={"arrowstyle": "->", "color": col, "lw": 2},
        )
        ax.plot(*O[ax_], "o", color=col, ms=7, mec="k")
    placed = []  # label points so far: a label near an earlier one goes a line lower
    near = 0.08 * max(hi[ax_[0]] - lo[ax_[0]], hi[ax_[1]] - lo[ax_[1]])
    for p, names in _camera_groups(scene, axes):
        label = ", ".join(names) + (f" (Z {p[1]:.2f} m)" if ax_[1] == 2 else "")
        below = sum(np.linalg.norm(p - q) < near for q in placed)
        placed.append(p)
        ax.annotate(
            label,
            p,
            textcoords="offset points",
            xytext=(6, -12 - 11 * below),
            color="k",
            fontsize=9,
            weight="bold",
        )
    said.append(
        "dot and name: each camera's effective viewpoint; arrow: its optical axis projected "
        "on the drawing"
    )
    said.append(
        "solid outline with a light fill in the camera's colour: its view cone (the "
        f"directions within phi_max of the axis) cut by {plane}"
    )
    if blind_any:
        said.append(
            "cross-hatched in the camera's colour: the cone about the axis that the camera "
            "body hides, cut by the same plane"
        )
    P = np.array([c.position for c in scene.rig.cameras])
    if len(P) == 2:
        ax.plot(
            P[:2, ax_[0]],
            P[:2, ax_[1]],
            "-",
            color="k",
            lw=1.2,
            label=f"baseline {np.linalg.norm(P[1] - P[0]):.3f} m",
        )
        said.append("black line: the baseline")
    elif len(P) > 2:
        ij = list(itertools.combinations(range(len(P)), 2))
        lengths = [float(np.linalg.norm(P[j] - P[i])) for i, j in ij]
        for k, (i, j) in enumerate(ij):
            ax.plot(
                P[[i, j], ax_[0]],
                P[[i, j], ax_[1]],
                "-",
                color="k",
                lw=1.0,
                alpha=0.7,
                label=(
                    f"baselines of the {len(ij)} pairs, {min(lengths):.3f} to {max(lengths):.3f} m"
                )
                if k == 0
                else None,
            )
        said.append("black lines: the baselines of every camera pair")
    if worst is not None:
        ax.plot(
            worst[ax_[0]],
            worst[ax_[1]],
            "*",
            color="gold",
            ms=16,
            mec="k",
            clip_on=False,
            zorder=6,
            label="worst point of E (3D)",
        )
        said.append("gold star: the worst point of E in 3D")
    ax.set_xlim(lo[ax_[0]], hi[ax_[0]])
    ax.set_ylim(lo[ax_[1]], hi[ax_[1]])
    ax.set_aspect("equal")
    ax.set_xlabel(f"{'XYZ'[ax_[0]]} (m)")
    ax.set_ylabel(f"{'XYZ'[ax_[1]]} (m)")
    return said


def _caption(head: str, said) -> str:
    return f"{head} " + "; ".join(said) + "."


def fig_plan(scene: Scene, props, worst=None, path=None) -> tuple[str, str]:
    """Plan (top view, X-Y) of the room to scale, metres: (file name, caption)."""
    plt = pyplot()
    lo, hi = scene.shell_lo, scene.shell_hi
    w, h = hi[0] - lo[0], hi[1] - lo[1]
    fig, ax = plt.subplots(figsize=(9.0, max(2.6, 9.0 * h / w * 0.9 + 1.2)), dpi=100)
    said = _draw_room(ax, scene, props, (0, 1), "the horizontal plane through the viewpoint", worst)
    ax.set_title("plan (top view)")
    _legend_and_scale_bar(fig, ax, max(w, h))
    return save_figure(fig, path), _caption("Plan (top view, X-Y), to scale:", said)


def side_axis(scene: Scene) -> int:
    """The horizontal world axis (0 = X, 1 = Y) the side elevation runs along: the one
    nearest the cameras' mean optical axis (the E maps' near face is across it)."""
    lo, hi = region_bounds(scene.room.measurement, scene.base_dir)
    return near_face(scene, lo, hi)[0]


def fig_elevation(scene: Scene, props, profile: dict, worst=None, path=None) -> tuple[str, str]:
    """Side elevation (the horizontal axis nearest the cameras' optical axes against Z) to
    scale, and beside it E and coverage along the height over the 3D samples (``profile``:
    :func:`~omnistereo.preview.analysis.height_profile`): (file name, caption)."""
    plt = pyplot()
    k = side_axis(scene)
    lo, hi = scene.shell_lo, scene.shell_hi
    w, h = hi[k] - lo[k], hi[2] - lo[2]
    hs = float(np.clip(7.0 * h / w, 2.5, 6.0))  # the side view's height on the page, inches
    fig, (ax, axe) = plt.subplots(
        1,
        2,
        figsize=(hs * w / h + 3.8, hs + 1.8),
        dpi=100,
        gridspec_kw={"width_ratios": (2.6, 1.0)},
    )
    said = _draw_room(
        ax,
        scene,
        props,
        (k, 2),
        f"the vertical plane through the viewpoint along {'XY'[k]}",
        worst,
    )
    for z in sorted({float(e.position[2]) for e in scene.rig.cameras}):
        for a_ in (ax, axe):
            a_.axhline(z, color="0.2", lw=0.8, ls="--", zorder=1)
    said.append("dashed lines (both panels): the cameras' heights, written beside their names")
    ax.set_title(f"side elevation ({'XY'[k]}-Z)")
    _scale_bar(ax, max(w, h))
    z = np.asarray(profile["z_m"], dtype=float)
    mx = np.array([np.nan if v is None else v for v in profile["max_cm_per_px"]], dtype=float)
    mean = np.array([np.nan if v is None else v for v in profile["mean_cm_per_px"]], dtype=float)
    axe.plot(mx, z, "-o", color="#b2182b", ms=3, lw=1.6, label="worst E at this height")
    axe.plot(mean, z, "--", color="#2166ac", lw=1.4, label="mean E at this height")
    if worst is not None and np.isfinite(mx).any():
        axe.plot(
            np.nanmax(mx), worst[2], "*", color="gold", ms=14, mec="k", zorder=6, clip_on=False
        )
    axe.set_xlim(0.0, 1.08 * float(np.nanmax(mx)) if np.isfinite(mx).any() else 1.0)
    axe.set_xlabel("E (cm/px)")
    axe.set_ylim(lo[2], hi[2])
    axe.set_ylabel("Z (m)")
    axc = axe.twiny()
    axc.plot(
        100.0 * np.asarray(profile["seen_fraction"], dtype=float),
        z,
        ":",
        color="#1a9850",
        lw=1.6,
        label="seen by two cameras (%)",
    )
    axc.set_xlim(0.0, 105.0)
    axc.set_xlabel("seen by two cameras (%)", color="#1a9850", fontsize=9)
    axc.tick_params(axis="x", colors="#1a9850", labelsize=8)
    he = axe.get_legend_handles_labels()
    hc = axc.get_legend_handles_labels()
    axe.legend(he[0] + hc[0], he[1] + hc[1], loc="lower right", fontsize=7, frameon=True)
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.14), fontsize=8, frameon=False, ncol=3)
    fig.tight_layout()
    ax.apply_aspect()
    p1, p2 = ax.get_position(), axe.get_position()
    axe.set_position([p2.x0, p1.y0, p2.width, p1.height])
    axc.set_position([p2.x0, p1.y0, p2.width, p1.height])
    said.append(
        "right: the worst (red) and mean (blue dashed) E over the measurement region's 3D "
        f"samples at each height (every {profile['step_m']:g} m), and the share of them two "
        "cameras see (green dotted)"
    )
    head = f"Side elevation ({'XY'[k]}-Z, looking along {'YX'[k]}), to scale:"
    return save_figure(fig, path), _caption(head, said)


def slice_grid(n):
    cols = 2 if n > 1 else 1
    return (n + cols - 1) // cols, cols


def _grid_figsize(slices, cols, panel_w=4.6, extra_h=0.0):
    """Figure size that fits slices drawn to scale (equal aspect) without empty bands."""
    h = []
    for r in range(0, len(slices), cols):
        row = slices[r : r + cols]
        h.append(max(panel_w * np.ptp(s.v) / max(np.ptp(s.u), 1e-9) for s in row) + 0.9)
    return (panel_w * cols + 1.4, float(np.clip(sum(h), 2.5, 14.0)) + 0.6 + extra_h)


def _slice_extent(s: Slice):
    du = (s.u[1] - s.u[0]) / 2 if len(s.u) > 1 else 0.05
    dv = (s.v[1] - s.v[0]) / 2 if len(s.v) > 1 else 0.05
    return (s.u[0] - du, s.u[-1] + du, s.v[0] - dv, s.v[-1] + dv)


def e_scale(slices) -> tuple[float, float]:
    """One colour scale for all slices: 0 to the largest E seen on any, cm/px."""
    mx = [s.stats["max_cm_per_px"] for s in slices if "max_cm_per_px" in s.stats]
    return 0.0, (max(mx) if mx else 1.0)


def fig_emaps(slices, path) -> str:
    plt = pyplot()
    rows, cols = slice_grid(len(slices))
    size = _grid_figsize(slices, cols)
    fig, axs = plt.subplots(rows, cols, figsize=size, dpi=100, squeeze=False)
    vmin, vmax = e_scale(slices)
    im = None
    for ax, s in zip(axs.ravel(), slices, strict=False):
        im = ax.imshow(
            s.E_cm,
            origin="lower",
            extent=_slice_extent(s),
            cmap="viridis",
            vmin=vmin,
            vmax=vmax,
            interpolation="nearest",
        )
        w = s.worst_uv()
        if w is not None:
            ax.plot(*w, "*", color="red", ms=14, mec="w", clip_on=False, zorder=5)
            ax.annotate(
                f"{s.stats['max_cm_per_px']:.2f}",
                w,
                textcoords="offset points",
                xytext=(6, 4),
                color="red",
                fontsize=8,
                weight="bold",
            )
        ax.set_title(s.title, fontsize=10)
        ax.set_xlabel(f"{'XYZ'[s.axes[0]]} (m)")
        ax.set_ylabel(f"{'XYZ'[s.axes[1]]} (m)")
        ax.set_aspect("equal")
    for ax in axs.ravel()[len(slices) :]:
        ax.axis("off")
    fig.suptitle("E(P): cm of 3D error per pixel of detection error (red star: worst point)")
    fig.tight_layout(rect=(0, 0, 0.9, 1))
    cax = fig.add_axes((0.91, 0.12, 0.015, 0.74))
    cb = fig.colorbar(im, cax=cax)
    cb.set_label("E (cm/px)")
    return save_figure(fig, path)


def _class_maps(slices, classes, colours, labels, title, path, suptitle=None) -> str:
    """Slices coloured by integer classes: ``classes(slice)`` (nv, nu) int (-1: blank),
    class ``k`` in ``colours[k]`` with legend ``labels[k]``; ``title(slice)`` per panel."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    plt = pyplot()
    rows, cols = slice_grid(len(slices))
    size = _grid_figsize(slices, cols, extra_h=0.4)
    fig, axs = plt.subplots(rows, cols, figsize=size, dpi=100, squeeze=False)
    cmap = ListedColormap(list(colours))
    for ax, s in zip(axs.ravel(), slices, strict=False):
        ax.imshow(
            np.ma.masked_less(classes(s).astype(float), 0),
            origin="lower",
            extent=_slice_extent(s),
            cmap=cmap,
            vmin=-0.5,
            vmax=len(colours) - 0.5,
            interpolation="nearest",
        )
        ax.set_title(title(s), fontsize=9)
        ax.set_xlabel(f"{'XYZ'[s.axes[0]]} (m)")
        ax.set_ylabel(f"{'XYZ'[s.axes[1]]} (m)")
        ax.set_aspect("equal")
    for ax in axs.ravel()[len(slices) :]:
        ax.axis("off")
    handles = [Patch(color=c, label=n) for c, n in zip(colours, labels, strict=True)]
    if suptitle:
        fig.suptitle(suptitle)
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 5), frameon=False)
    legend_rows = -(-len(handles) // 5)
    fig.tight_layout(rect=(0, 0.03 + 0.03 * legend_rows, 1, 1))
    return save_figure(fig, path)


def fig_coverage(slices, path) -> str:
    """Coverage of two cameras: seen by none, one, both, or hidden by obstacles."""
    return _class_maps(
        slices,
        lambda s: s.coverage,
        [COVERAGE[k][1] for k in sorted(COVERAGE)],
        [COVERAGE[k][0] for k in sorted(COVERAGE)],
        lambda s: f"{s.title}\nboth {100 * s.stats['coverage']['both']:.1f}%",
        path,
    )


#: colours of "seen by k cameras" (k = 0, 1, 2, ...) in the coverage map of more than two
#: cameras; obstacles' class (HIDDEN) keeps its colour
COUNT_COLOURS = ("#d9d9d9", "#fdae61", "#a6d96a", "#66bd63", "#1a9850", "#006837", "#00441b")


def fig_coverage_count(slices, n_cameras: int, path) -> str:
    """Coverage of more than two cameras: how many see each point (past the obstacles);
    hidden by obstacles (fewer than two see it, an obstacle hides it from one that would) in
    the obstacles' colour."""
    from optimize.coverage import HIDDEN

    colours = [COUNT_COLOURS[min(k, len(COUNT_COLOURS) - 1)] for k in range(n_cameras + 1)]
    labels = [f"seen by {k} camera{'' if k == 1 else 's'}" for k in range(n_cameras + 1)]
    return _class_maps(
        slices,
        lambda s: np.where(s.coverage == HIDDEN, n_cameras + 1, s.count),
        [*colours, COVERAGE[HIDDEN][1]],
        [*labels, COVERAGE[HIDDEN][0]],
        lambda s: f"{s.title}\ntwo or more {100 * s.stats['coverage']['both']:.1f}%",
        path,
    )


#: colours of the camera pairs in the winning-pair map
PAIR_COLOURS = (
    "#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666",
    "#a6cee3", "#fb9a99", "#b2df8a", "#cab2d6", "#fdbf6f", "#ffff99", "#1f78b4",
)  # fmt: skip


def fig_pairs(slices, names, path) -> str:
    """Best-pair fusion: which camera pair gives each point its E, per slice (blank: outside
    the region or seen by no pair)."""
    return _class_maps(
        slices,
        lambda s: s.winner,
        [PAIR_COLOURS[k % len(PAIR_COLOURS)] for k in range(len(names))],
        list(names),
        lambda s: s.title,
        path,
        suptitle="best pair: the camera pair whose E each point takes",
    )


def fig_methods(scene: Scene, rows, path) -> str:
    """Plan view with every method's cameras, to compare where they mount them."""
    plt = pyplot()
    lo, hi = scene.shell_lo, scene.shell_hi
    w, h = hi[0] - lo[0], hi[1] - lo[1]
    fig, ax = plt.subplots(figsize=(9.0, max(2.6, 9.0 * h / w * 0.9 + 1.2)), dpi=100)
    _draw_region(
        ax, scene.room.measurement, scene.base_dir, (0, 1), "#2b83ba", "measurement region", 0.15
    )
    _draw_region(
        ax, scene.room.placement, scene.base_dir, (0, 1), "#abdda4", "placement region", 0.45
    )
    markers = "os^Dvp<>"
    for k, r in enumerate(rows):
        if "positions_m" not in r:
            continue
        P = np.array(r["positions_m"])
        lab = r["method"] if r["criterion"] == "E" else f"{r['method']} ({r['criterion']})"
        ax.plot(P[:, 0], P[:, 1], markers[k % len(markers)], ms=8, mec="k", alpha=0.85, label=lab)
        for p, a in zip(P, r["axes"], strict=True):
            ax.annotate(
                "",
                p[:2] + 0.06 * w * np.asarray(a)[:2],
                p[:2],
                arrowprops={"arrowstyle": "->", "lw": 1},
            )
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_title("cameras chosen by each method (plan)")
    _legend_and_scale_bar(fig, ax, max(w, h))
    return save_figure(fig, path)
