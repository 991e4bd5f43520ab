"""The preview's figures (matplotlib, PNG): plan and elevation to scale, E maps, coverage,
methods."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from omnistereo.preview.analysis import COVERAGE, Scene, Slice, optical_axis
from scenes.outputs import write_figure


# ------------------------------------------------------------------ figures (matplotlib)
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path) -> str:
    """PNG of a matplotlib figure, written checked and fsynced; returns the file name."""
    try:
        write_figure(path, fig, dpi=fig.dpi, metadata={"Software": None}, bbox_inches="tight")
    finally:
        _plt().close(fig)
    return Path(path).name


def nice_length(extent: float) -> float:
    """1, 2 or 5 times a power of ten, about a fifth of ``extent``."""
    raw = max(extent / 5.0, 1e-6)
    p = 10 ** math.floor(math.log10(raw))
    return min((m * p for m in (1, 2, 5, 10)), key=lambda x: abs(x - raw))


def _scale_bar(ax, extent):
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    L = nice_length(extent)
    label = f"{L:g} m" if L >= 1 else f"{100 * L:g} cm"
    ax.add_artist(
        AnchoredSizeBar(
            ax.transData,
            L,
            label,
            "lower left",
            pad=0.4,
            sep=3,
            frameon=False,
            size_vertical=extent / 250,
            bbox_to_anchor=(1.02, 0.0),
            bbox_transform=ax.transAxes,
            borderpad=0.0,
        )
    )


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


def fig_projection(scene: Scene, props, axes, title, worst=None, path=None) -> str:
    """Plan (axes (0, 1)) or elevation ((0, 2)) of the room to scale, metres."""
    from matplotlib.patches import Polygon

    plt = _plt()
    lo, hi = scene.shell_lo, scene.shell_hi
    w, h = hi[axes[0]] - lo[axes[0]], hi[axes[1]] - lo[axes[1]]
    fig, ax = plt.subplots(figsize=(9.0, max(2.6, 9.0 * h / w * 0.9 + 1.2)), dpi=100)
    ax.add_patch(
        Polygon(
            [
                [lo[axes[0]], lo[axes[1]]],
                [hi[axes[0]], lo[axes[1]]],
                [hi[axes[0]], hi[axes[1]]],
                [lo[axes[0]], hi[axes[1]]],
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
    for k, mesh in enumerate(props):
        ax.add_patch(
            Polygon(
                _hull2(mesh.vertices[:, list(axes)]),
                closed=True,
                facecolor="0.35",
                alpha=0.7,
                edgecolor="k",
                hatch="//",
                label="obstacle" if k == 0 else None,
            )
        )
    reach = float(np.linalg.norm(hi - lo))
    P = np.array([c.position for c in scene.rig.cameras])
    for k, e in enumerate(scene.rig.cameras):
        col = CAMERA_COLOURS[k % len(CAMERA_COLOURS)]
        O = np.asarray(e.position)
        ends = cone_points(e, reach)
        poly = _hull2(np.vstack([O[None], ends])[:, list(axes)])
        ax.add_patch(
            Polygon(
                poly,
                closed=True,
                facecolor=col,
                alpha=0.05,
                edgecolor=col,
                lw=0.8,
                ls=":",
                label=f"{e.name}: view cone, phi_max {math.degrees(e.camera().phi_max):.1f} deg",
            )
        )
        a = optical_axis(e)[list(axes)]
        ax.annotate(
            "",
            O[list(axes)] + 0.12 * reach * a,
            O[list(axes)],
            arrowprops={"arrowstyle": "->", "color": col, "lw": 2},
        )
        ax.plot(*O[list(axes)], "o", color=col, ms=7, mec="k")
        ax.annotate(
            e.name,
            O[list(axes)],
            textcoords="offset points",
            xytext=(6, -12),
            color=col,
            fontsize=9,
            weight="bold",
        )
    if len(P) >= 2:
        ax.plot(
            P[:2, axes[0]],
            P[:2, axes[1]],
            "-",
            color="k",
            lw=1.2,
            label=f"baseline {np.linalg.norm(P[1] - P[0]):.3f} m",
        )
    if worst is not None:
        ax.plot(
            worst[axes[0]],
            worst[axes[1]],
            "*",
            color="gold",
            ms=16,
            mec="k",
            clip_on=False,
            zorder=6,
            label="worst point of E (3D)",
        )
    ax.set_xlim(lo[axes[0]], hi[axes[0]])
    ax.set_ylim(lo[axes[1]], hi[axes[1]])
    ax.set_aspect("equal")
    ax.set_xlabel(f"{'XYZ'[axes[0]]} (m)")
    ax.set_ylabel(f"{'XYZ'[axes[1]]} (m)")
    ax.set_title(title)
    _scale_bar(ax, max(w, h))
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    return save_figure(fig, path)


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
    plt = _plt()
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


def fig_coverage(slices, path) -> str:
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    plt = _plt()
    rows, cols = slice_grid(len(slices))
    size = _grid_figsize(slices, cols, extra_h=0.4)
    fig, axs = plt.subplots(rows, cols, figsize=size, dpi=100, squeeze=False)
    cmap = ListedColormap([COVERAGE[k][1] for k in sorted(COVERAGE)])
    for ax, s in zip(axs.ravel(), slices, strict=False):
        c = np.ma.masked_less(s.coverage.astype(float), 0)
        ax.imshow(
            c,
            origin="lower",
            extent=_slice_extent(s),
            cmap=cmap,
            vmin=-0.5,
            vmax=3.5,
            interpolation="nearest",
        )
        f = s.stats["coverage"]
        ax.set_title(f"{s.title}\nboth {100 * f['both']:.1f}%", fontsize=9)
        ax.set_xlabel(f"{'XYZ'[s.axes[0]]} (m)")
        ax.set_ylabel(f"{'XYZ'[s.axes[1]]} (m)")
        ax.set_aspect("equal")
    for ax in axs.ravel()[len(slices) :]:
        ax.axis("off")
    handles = [Patch(color=COVERAGE[k][1], label=COVERAGE[k][0]) for k in sorted(COVERAGE)]
    fig.legend(handles=handles, loc="lower center", ncol=4, frameon=False)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return save_figure(fig, path)


def fig_methods(scene: Scene, rows, path) -> str:
    """Plan view with every method's cameras, to compare where they mount them."""
    plt = _plt()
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
    _scale_bar(ax, max(w, h))
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    return save_figure(fig, path)
