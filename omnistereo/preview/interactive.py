"""The preview's interactive figures (plotly): the 3D view and the E maps."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from omnistereo.preview.analysis import Scene, optical_axis
from omnistereo.preview.figures import CAMERA_COLOURS, cone_points, e_scale, slice_grid

# ------------------------------------------------------------------ interactive (plotly)
_BOX_FACES = np.array(
    [
        [0, 1, 3],
        [0, 3, 2],
        [4, 6, 7],
        [4, 7, 5],
        [0, 4, 5],
        [0, 5, 1],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 5, 7],
        [1, 7, 3],
    ]
)


def _mesh3d(V, F, colour, name, opacity, legend=True):
    import plotly.graph_objects as go

    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=int)
    return go.Mesh3d(
        x=V[:, 0],
        y=V[:, 1],
        z=V[:, 2],
        i=F[:, 0],
        j=F[:, 1],
        k=F[:, 2],
        color=colour,
        opacity=opacity,
        name=name,
        showlegend=legend,
        legendgroup=name,
        hoverinfo="name",
        flatshading=True,
    )


def _box_mesh(box, colour, name, opacity, legend=True):
    from scenes.room import Box

    b = box if hasattr(box, "corners") else Box(min=tuple(box[0]), max=tuple(box[1]))
    return _mesh3d(b.corners(), _BOX_FACES, colour, name, opacity, legend)


def _region_traces(region, base_dir, colour, name, opacity) -> list:
    import plotly.graph_objects as go

    out = []
    for k, b in enumerate(region.all_boxes()):
        out.append(_box_mesh(b, colour, name, opacity, legend=k == 0))
    if region.points is not None:
        P = region._points(Path(base_dir or "."))
        out.append(
            go.Scatter3d(
                x=P[:, 0],
                y=P[:, 1],
                z=P[:, 2],
                mode="markers",
                name=name + " (points)",
                marker={"size": 3, "color": colour},
            )
        )
    if region.mesh is not None:
        from scenes.room import load_mesh

        m = load_mesh(Path(base_dir or ".") / region.mesh)
        out.append(_mesh3d(m.vertices, m.faces, colour, name + " (mesh)", opacity))
    return out


def _cone_trace(entry, length, colour):
    ends = cone_points(entry, length, 48)
    V = np.vstack([np.asarray(entry.position)[None], ends])
    n = len(ends)
    F = np.stack([np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n], 1)
    phi = math.degrees(entry.camera().phi_max)
    return _mesh3d(V, F, colour, f"{entry.name} view cone (phi_max {phi:.1f} deg)", 0.08)


def figure_3d(scene: Scene, props, worst=None):
    """The room, regions, obstacles, cameras with axes and view cones, the baseline."""
    import plotly.graph_objects as go

    lo, hi = scene.shell_lo, scene.shell_hi
    from scenes.room import Box

    C = Box(min=tuple(lo), max=tuple(hi)).corners()  # corner i: bits (x, y, z) of i
    edges = [
        (0, 1),
        (2, 3),
        (4, 5),
        (6, 7),
        (0, 2),
        (1, 3),
        (4, 6),
        (5, 7),
        (0, 4),
        (1, 5),
        (2, 6),
        (3, 7),
    ]
    ex, ey, ez = [], [], []
    for i, j in edges:
        for arr, k in ((ex, 0), (ey, 1), (ez, 2)):
            arr += [C[i, k], C[j, k], None]
    traces = [
        go.Scatter3d(
            x=ex,
            y=ey,
            z=ez,
            mode="lines",
            name="room shell",
            line={"color": "#555", "width": 2},
            hoverinfo="skip",
        )
    ]
    traces += _region_traces(
        scene.room.measurement, scene.base_dir, "#2b83ba", "measurement region", 0.15
    )
    traces += _region_traces(
        scene.room.placement, scene.base_dir, "#66bd63", "placement region", 0.5
    )
    for k, p in enumerate(props):
        traces.append(_mesh3d(p.vertices, p.faces, "#8c6d46", "obstacle", 0.85, legend=k == 0))
    reach = 0.15 * float(np.linalg.norm(hi - lo))
    P = np.array([c.position for c in scene.rig.cameras])
    for k, e in enumerate(scene.rig.cameras):
        col = CAMERA_COLOURS[k % len(CAMERA_COLOURS)]
        O, a = np.asarray(e.position), optical_axis(e)
        traces.append(_cone_trace(e, reach, col))
        tip = O + 0.4 * reach * a
        traces.append(
            go.Scatter3d(
                x=[O[0], tip[0]],
                y=[O[1], tip[1]],
                z=[O[2], tip[2]],
                mode="lines+markers+text",
                text=[e.name, ""],
                textposition="top center",
                name=f"{e.name}: position and axis",
                line={"color": col, "width": 6},
                marker={"size": [6, 2], "color": col},
                hovertext=[f"{e.name} at ({O[0]:.3f}, {O[1]:.3f}, {O[2]:.3f}) m", "axis"],
                hoverinfo="text",
            )
        )
    if len(P) == 2:
        traces.append(
            go.Scatter3d(
                x=P[:2, 0],
                y=P[:2, 1],
                z=P[:2, 2],
                mode="lines",
                line={"color": "black", "width": 4},
                name=f"baseline {np.linalg.norm(P[1] - P[0]):.3f} m",
                hoverinfo="name",
            )
        )
    elif len(P) > 2:  # every pair's baseline, one trace (None breaks the line)
        seg = [[*P[i], *P[j]] for i in range(len(P)) for j in range(i + 1, len(P))]
        traces.append(
            go.Scatter3d(
                x=[v for q in seg for v in (q[0], q[3], None)],
                y=[v for q in seg for v in (q[1], q[4], None)],
                z=[v for q in seg for v in (q[2], q[5], None)],
                mode="lines",
                line={"color": "black", "width": 3},
                name=f"baselines of the {len(seg)} camera pairs",
                hoverinfo="name",
            )
        )
    if worst is not None:
        traces.append(
            go.Scatter3d(
                x=[worst[0]],
                y=[worst[1]],
                z=[worst[2]],
                mode="markers",
                name="worst point of E",
                marker={
                    "size": 7,
                    "color": "gold",
                    "symbol": "diamond",
                    "line": {"color": "black", "width": 1},
                },
            )
        )
    fig = go.Figure(traces)
    fig.update_layout(
        scene={
            "aspectmode": "data",
            "xaxis_title": "X (m)",
            "yaxis_title": "Y (m)",
            "zaxis_title": "Z (m)",
            "camera": {"eye": {"x": -0.6, "y": -1.9, "z": 0.9}},
        },
        margin={"l": 0, "r": 0, "t": 10, "b": 0},
        height=620,
        legend={"x": 0.0, "y": 1.0},
    )
    return fig


def figure_emaps(slices):
    """E slices as heatmaps with hover values (cm/px), one colour scale."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    rows, cols = slice_grid(len(slices))
    fig = make_subplots(
        rows=rows,
        cols=cols,
        subplot_titles=[s.title for s in slices],
        horizontal_spacing=0.07,
        vertical_spacing=0.12,
    )
    vmin, vmax = e_scale(slices)
    for k, s in enumerate(slices):
        r, c = k // cols + 1, k % cols + 1
        xu, xv = "XYZ"[s.axes[0]], "XYZ"[s.axes[1]]
        fig.add_trace(
            go.Heatmap(
                x=s.u,
                y=s.v,
                z=np.round(s.E_cm, 4),
                coloraxis="coloraxis",
                name=s.key,
                hovertemplate=f"{xu} %{{x:.2f}} m, {xv} %{{y:.2f}} m<br>E %{{z:.3f}} cm/px"
                "<extra></extra>",
            ),
            row=r,
            col=c,
        )
        w = s.worst_uv()
        if w is not None:
            fig.add_trace(
                go.Scatter(
                    x=[w[0]],
                    y=[w[1]],
                    mode="markers",
                    showlegend=False,
                    marker={
                        "symbol": "star",
                        "size": 14,
                        "color": "red",
                        "line": {"color": "white", "width": 1},
                    },
                    hovertemplate=f"worst: {s.stats['max_cm_per_px']:.3f} cm/px<extra></extra>",
                ),
                row=r,
                col=c,
            )
        fig.update_xaxes(title_text=f"{xu} (m)", row=r, col=c)
        fig.update_yaxes(title_text=f"{xv} (m)", row=r, col=c, scaleanchor=f"x{k + 1}")
    fig.update_layout(
        coloraxis={
            "colorscale": "Viridis",
            "cmin": vmin,
            "cmax": vmax,
            "colorbar": {"title": {"text": "E (cm/px)"}},
        },
        height=330 * rows + 60,
        margin={"l": 50, "r": 20, "t": 40, "b": 40},
    )
    return fig


def plotly_div(fig, div_id: str, include_js: bool) -> str:
    """The figure as an HTML fragment; a fixed div id keeps the page's bytes reproducible."""
    return fig.to_html(
        full_html=False,
        include_plotlyjs=include_js,
        div_id=div_id,
        config={"displaylogo": False, "responsive": True},
    )
