"""Design previews: one offline HTML page that shows a rig in its room before anyone drills.

``omnistereo preview ROOM.toml|RIG.json [--room ROOM.toml] --out DIR`` writes ``DIR/`` whole
(through :func:`scenes.outputs.atomic_dir`):

* ``index.html`` — self-contained (styles and plotly's script inline, figures as PNG files
  beside it), opens from ``file://``; its sections (ids in :data:`SECTIONS`):
  plan and elevation to scale, E(P) maps and the coverage map, what each camera sees (Mitsuba
  omni-image and its cylindrical panorama), the spec sheet, an interactive 3D view, and the
  design methods side by side;
* every figure as a PNG (names in ``preview.json["figures"]``);
* ``preview.json`` — the page's numbers: rig, spec sheet per camera (mm), E-map statistics,
  coverage fractions, methods, figure paths.

E is Theorem 2 (:func:`optimize.error_model.point_errors`), with ``dA = 1 px^2``: metres of 3D
error per pixel of detection error, shown in cm/px. With more than two cameras a point's E is
the best pair's (:func:`optimize.multi.best_pair_errors`); the page then also shows which pair
wins each point (``pairs.png``) and colours coverage by how many cameras see it. A camera
"sees" a point when it is inside its mirror's view (``phi <= phi_max``) and no obstacle
crosses the segment from the viewpoint to the point.
"""

from __future__ import annotations

import math
from pathlib import Path

from omnistereo.preview.analysis import (  # noqa: F401  (the package's public names)
    COVARIANCE_CRITERIA,
    COVERAGE,
    METHODS,
    SPEC_KEYS_MIRROR,
    Scene,
    Slice,
    assumed_room,
    compare_methods,
    e_slices,
    height_profile,
    n_camera_stats,
    near_face,
    obstacle_props,
    optical_axis,
    pair_names,
    region_bounds,
    spec_sheet,
    volume_stats,
)
from omnistereo.preview.figures import (  # noqa: F401
    CAMERA_COLOURS,
    blind_half_angle,
    cone_points,
    e_scale,
    fig_coverage,
    fig_coverage_count,
    fig_elevation,
    fig_emaps,
    fig_methods,
    fig_pairs,
    fig_plan,
    nice_length,
    save_figure,
    side_axis,
    view_wedge,
)
from omnistereo.preview.interactive import figure_3d, figure_emaps, plotly_div
from omnistereo.preview.page import SECTIONS, page_html
from omnistereo.preview.views import panorama, panorama_maps, render_views  # noqa: F401
from omnistereo.tolerance.page import preview_budget
from optimize.coverage import error_field  # noqa: F401
from render.settings import MAX_SEED, MAX_SPP, check_seed, check_spp  # noqa: F401
from scenes.errors import InputError
from scenes.outputs import atomic_dir, check_output, json_bytes, write_bytes


# ------------------------------------------------------------------ the whole preview
def check_request(spp: int, seed: int, sensor_mm) -> None:
    check_spp(spp)
    check_seed(seed)
    if sensor_mm is not None and not (math.isfinite(sensor_mm) and 0 < sensor_mm <= 1000):
        raise InputError(f"--sensor-mm must be a sensor width in (0, 1000] mm, got {sensor_mm!r}")


def build_into(
    out: Path,
    scene: Scene,
    *,
    sensor_mm: float | None = None,
    criteria: bool = False,
    spp: int = 16,
    seed: int = 0,
    render: bool = True,
    methods: bool = True,
    designed: dict | None = None,
    notes: dict | None = None,
) -> dict:
    """Write the preview's files into the existing directory ``out`` (not atomic: callers
    hand in a temporary directory of :func:`scenes.outputs.atomic_dir`); return its numbers.
    ``notes``: HTML that replaces a skipped section's default note (``views``, ``methods``)."""
    out = Path(out)
    props = scene.props
    slices = e_slices(scene)
    vol = volume_stats(scene)
    worst = vol.get("worst_point_m")
    figs, captions = {}, {}
    figs["plan"], captions["plan"] = fig_plan(scene, props, worst, out / "plan.png")
    figs["elevation"], captions["elevation"] = fig_elevation(
        scene, props, vol["by_height"], worst, out / "elevation.png"
    )
    n_cam = len(scene.rig.cameras)
    figs["emaps"] = fig_emaps(slices, out / "emaps.png")
    if n_cam > 2:  # the winning pair and coverage by count (two cameras: one pair, both)
        if all(s.winner is not None for s in slices):  # best-pair fusion
            figs["pairs"] = fig_pairs(slices, pair_names(scene.rig), out / "pairs.png")
        figs["coverage"] = fig_coverage_count(slices, n_cam, out / "coverage.png")
    else:
        figs["coverage"] = fig_coverage(slices, out / "coverage.png")
    rows = []
    if methods and not scene.room_assumed:
        rows = compare_methods(scene.room, criteria, designed)
        figs["methods"] = fig_methods(scene, rows, out / "methods.png")
    views = render_views(scene, props, out, spp, seed) if render else None
    if views:
        for name, v in views["cameras"].items():
            figs[f"{name}_omni"] = v["omni"]
            figs[f"{name}_panorama"] = v["panorama"]
    rig_d = _without_timings(scene.rig.model_dump(mode="json", exclude_none=True))
    data = {
        "title": Path(scene.source).name,
        "source": scene.source,
        "room_assumed": scene.room_assumed,
        "rig": rig_d,
        "spec_sheet": {e.name: spec_sheet(e, sensor_mm) for e in scene.rig.cameras},
        "e_maps": {s.key: {"title": s.title, **s.stats} for s in slices},
        "e_3d": vol,
        "coverage": {"3d": vol["coverage"], **{s.key: s.stats["coverage"] for s in slices}},
        "shell_m": [scene.shell_lo.tolist(), scene.shell_hi.tolist()],
        "methods": rows,
        "tolerance": preview_budget(scene.rig, scene.room),
        "views": views,
        "figures": figs,
        "captions": captions,
        "sections": [sid for sid, _ in SECTIONS],
        "notes": dict(notes or {}),
    }
    if views:  # timings are not part of the reproducible result
        for v in views["cameras"].values():
            v.pop("render_seconds", None)
    fragments = {
        "emaps": plotly_div(figure_emaps(slices), "emaps-plot", include_js=True),
        "view3d": plotly_div(figure_3d(scene, props, worst), "view3d-plot", include_js=False),
    }
    write_bytes(out / "index.html", page_html(data, fragments).encode())
    write_bytes(out / "preview.json", json_bytes(data))
    return data


def _without_timings(d):
    """A result without its wall-clock times (same input, same bytes)."""
    if isinstance(d, dict):
        return {k: _without_timings(v) for k, v in d.items() if "seconds" not in k}
    if isinstance(d, list):
        return [_without_timings(v) for v in d]
    return d


def load_scene(
    source, room_path=None, method: str = "bisection", criterion: str = "E", rig_path=None
):
    """(Scene, {(method, criterion): rig}) from a room TOML (designed here, or the rig JSON
    ``rig_path`` shown in it) or a rig JSON (in the room ``room_path``, or an assumed one)."""
    from optimize.design import design
    from scenes.rig import load_rig
    from scenes.room import load_room

    src = Path(source)
    suf = src.suffix.lower()
    if suf not in (".toml", ".json"):
        raise InputError(f"{src}: give a room (.toml) or a rig (.json)")
    if suf == ".toml":
        if room_path is not None:
            raise InputError("--room is for a rig source; the room is the source here")
        if rig_path is not None:  # the same as RIG.json --room ROOM.toml
            if Path(rig_path).suffix.lower() != ".json":
                raise InputError(f"--rig must be a rig file (.json), got {rig_path}")
            return load_scene(rig_path, src, method, criterion)
        room = load_room(src)
        rig = design(room, method, criterion)
        return Scene(rig, room, False, str(src)), {(method, criterion): rig}
    if rig_path is not None:
        raise InputError("--rig is for a room source; the rig is the source here")
    rig = load_rig(src)
    from optimize.multi import MAX_DESIGN_CAMERAS

    if not 2 <= len(rig.cameras) <= MAX_DESIGN_CAMERAS:
        raise InputError(
            f"{src}: a preview shows a rig of 2..{MAX_DESIGN_CAMERAS} cameras (what design "
            f"makes), this one has {len(rig.cameras)}"
        )
    if room_path is not None:
        return Scene(rig, load_room(room_path), False, str(src)), {}
    return Scene(rig, assumed_room(rig), True, str(src)), {}


def write_preview(scene: Scene, out_dir, designed=None, **kw) -> dict:
    """The whole preview directory, atomically (see :func:`build_into` for ``kw``)."""
    with atomic_dir(out_dir, kind="preview") as tmp:
        return build_into(tmp, scene, designed=designed, **kw)


def preview(
    source,
    out_dir,
    *,
    room_path=None,
    rig_path=None,
    method: str = "bisection",
    sensor_mm: float | None = None,
    criteria: bool = False,
    spp: int = 16,
    seed: int = 0,
    render: bool = True,
) -> dict:
    """``omnistereo preview``: validate, design (for a room), and write ``out_dir`` whole."""
    check_request(spp, seed, sensor_mm)
    check_output(out_dir, kind="preview")
    scene, designed = load_scene(source, room_path, method, rig_path=rig_path)
    return write_preview(
        scene,
        out_dir,
        designed,
        sensor_mm=sensor_mm,
        criteria=criteria,
        spp=spp,
        seed=seed,
        render=render,
    )
