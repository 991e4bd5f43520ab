"""Design previews (issue 11): the page's numbers against the model, its files, bad input, and
the page itself in a real browser (Debian's Chromium driven headless by Playwright)."""

from __future__ import annotations

import json
import math
import re
import shutil

import cv2
import numpy as np
import pytest

from omnistereo import preview as pv
from omnistereo.cli import main
from optimize.design import design, rig_arrays
from optimize.error_model import point_errors
from render.world import hidden_by_props
from scenes.errors import InputError
from scenes.occlusion import Occluders
from scenes.rig import save_rig
from scenes.room import EXAMPLES, Region, inside_section, parse_room
from tests.browser import broken_images, offline_tab
from tests.tolerances import TOL

PAPER = EXAMPLES / "paper-room.toml"
SPEC_KEYS = (
    "a_mm",
    "b_mm",
    "c_mm",
    "rim_radius_mm",
    "mirror_depth_mm",
    "pinhole_to_vertex_mm",
    "eccentricity",
    "phi_max_deg",
)


@pytest.fixture(scope="module")
def paper_rig():
    from scenes.room import load_room

    room = load_room(PAPER)
    return room, design(room, "bisection")


def _scene(room, rig):
    return pv.Scene(rig, room, False, "test")


# ------------------------------------------------------------------ numbers against the model
def test_spec_sheet_is_the_mirror(paper_rig):
    _, rig = paper_rig
    for e in rig.cameras:
        s = pv.spec_sheet(e, sensor_mm=6.4)
        cam = e.camera()
        a, b, c = s["a_mm"], s["b_mm"], s["c_mm"]
        tol = TOL["preview_mm_rel"] * c * 10
        assert abs(c * c - (a * a + b * b)) < tol * c
        assert s["eccentricity"] == pytest.approx(c / a, rel=TOL["preview_mm_rel"] * 10)
        # the rim (r = rim radius) lies on the hyperboloid, depth below the vertex
        r = s["rim_radius_mm"]
        z_rim = (cam.c - cam.a) * 1e3 - s["mirror_depth_mm"]
        assert ((z_rim - c) ** 2 / a**2 - r**2 / b**2) == pytest.approx(1.0, abs=1e-9)
        assert s["mirror_depth_mm"] > 0
        assert s["pinhole_to_vertex_mm"] == pytest.approx(a + c, rel=1e-12)
        # lens focal length (mm) over pixel pitch (mm/px) is the model's focal length in px
        pitch = 6.4 / cam.image_size
        assert s["lens_focal_mm"] / pitch == pytest.approx(cam.f, rel=1e-12)
        # the pinhole is at the outer focus, 2c along the axis from the viewpoint
        O, ax = np.asarray(e.position), np.asarray(e.axis)
        np.testing.assert_allclose(s["pinhole_m"], O + 2 * cam.c * ax, atol=TOL["mirror_m"])
        assert s["phi_max_deg"] == pytest.approx(e.phi_max_deg, abs=1e-9)


def test_error_field_is_theorem2_without_obstacles(paper_rig, rng):
    _, rig = paper_rig
    P = rng.uniform([-5, 0, 0], [5, 2.5, 5], (2000, 3))
    fld = pv.error_field(rig, P, [])
    cams = rig_arrays(rig)
    E = point_errors(P, cams.take(0), cams.take(1))
    fin = np.isfinite(E)
    assert fin.mean() > 0.9
    np.testing.assert_array_equal(np.isfinite(fld.E), fin)
    np.testing.assert_allclose(fld.E[fin], E[fin], rtol=TOL["preview_E_rel"])
    assert np.all(fld.coverage[fin] == 2) and np.all(fld.coverage[~fin] != 2)


def test_obstacle_hides_points_behind_it(paper_rig):
    _, rig = paper_rig
    room = parse_room(
        {
            "camera": {"perspective_fov_deg": 60, "image_size": 600},
            "measurement": {"box": {"min": [-5, 0, 0], "max": [5, 2.5, 5]}},
            "placement": {"box": {"min": [-5, -0.5, 2.5], "max": [5, 0, 2.5]}},
            "obstacle": [{"box": {"min": [-3.9, 0.3, 2.3], "max": [-3.5, 0.5, 2.7]}}],
        }
    )
    occ = Occluders.of_room(room)
    left = np.asarray(rig.cameras[0].position)
    behind = left + np.array([[0.05, 2.0, 0.0], [-0.05, 2.2, 0.1]])  # straight ahead of left
    free = np.array([[3.0, 1.5, 2.5], [0.0, 2.0, 1.0]])
    P = np.vstack([behind, free])
    fld = pv.error_field(rig, P, occ)
    assert np.all(fld.coverage[:2] == 3) and np.all(np.isinf(fld.E[:2]))
    ref = pv.error_field(rig, P, [])
    np.testing.assert_array_equal(fld.E[2:], ref.E[2:])
    assert np.all(np.isfinite(ref.E[:2]))  # in view of both: only the obstacle hides them
    # the obstacle is a box: the renderer's triangle-mesh test (render.world) agrees
    props = pv.obstacle_props(room)
    for e, hidden in zip(
        rig.cameras, occ.blocked([c.position for c in rig.cameras], P), strict=True
    ):
        np.testing.assert_array_equal(hidden, hidden_by_props(e.position, P, props, 1e-9))


def test_design_and_preview_report_one_coverage(paper_rig):
    """The rig's coverage_3d (design) and the preview's 3D numbers come from one function:
    with an obstacle in the room both count it, and they agree exactly."""
    from optimize.coverage import coverage_3d
    from optimize.design import design

    room = parse_room(
        {
            "camera": {"perspective_fov_deg": 60, "image_size": 600},
            "measurement": {"box": {"min": [-5, 0, 0], "max": [5, 2.5, 5]}, "step": 0.5},
            "placement": {"box": {"min": [-5, -0.5, 2.5], "max": [5, 0, 2.5]}},
            "obstacle": [{"box": {"min": [-1.0, 0.5, 0.0], "max": [1.0, 1.0, 3.0]}}],
        }
    )
    rig = design(room, "bisection")
    vol = pv.volume_stats(pv.Scene(rig, room, False, "test"))
    cov = rig.coverage_3d
    assert cov == coverage_3d(rig, room)
    assert cov["samples"] == vol["points"]
    assert cov["in_both_views"] == pytest.approx(vol["coverage"]["both"], abs=0)
    assert vol["coverage"]["hidden_by_obstacles"] > 0.01  # the obstacle does hide points
    assert 100 * cov["E_w_seen"] == pytest.approx(vol["max_cm_per_px"], rel=1e-12)


def test_region_mask_of_a_union_leaves_the_gap_out():
    reg = Region(boxes=[{"min": [0, 0, 0], "max": [1, 1, 1]}, {"min": [2, 0, 0], "max": [3, 1, 1]}])
    P = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [2.5, 0.5, 0.5]])
    np.testing.assert_array_equal(reg.contains(P), [True, False, True])


def test_mesh_cross_section_agrees_with_contains(rng):
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    box = trimesh.creation.box(extents=[2.0, 1.0, 1.0])
    for mesh, axis, value in ((sphere, 2, 0.3), (sphere, 1, -0.55), (box, 0, 0.2)):
        P = rng.uniform(-1.2, 1.2, (3000, 3))
        P[:, axis] = value
        np.testing.assert_array_equal(inside_section(mesh, axis, value, P), mesh.contains(P))
    # a plane on the box's floor face counts the face's inside as inside
    P = rng.uniform(-0.9, 0.9, (500, 3)) * [1, 0.5, 0]
    P[:, 2] = -0.5
    assert inside_section(box, 2, -0.5, P).all()


def test_slices_share_one_scale_and_find_the_designed_worst(paper_rig):
    room, rig = paper_rig
    scene = _scene(room, rig)
    slices = pv.e_slices(scene, [])
    assert [s.key for s in slices] == ["floor", "camera_height", "top", "near_face"]
    _, vmax = pv.e_scale(slices)
    assert vmax == max(np.nanmax(s.E_cm) for s in slices)
    # bisection minimizes the worst E over the near edge at the cameras' height; that edge
    # lies on the camera-height slice, and its worst point (Claim 1: an end of the edge) too
    ch = next(s for s in slices if s.key == "camera_height")
    assert ch.stats["max_cm_per_px"] == pytest.approx(100 * rig.criterion["value"], rel=1e-9), (
        "the slice's worst E is the bisection's E_w"
    )
    w = ch.stats["worst_point_m"]
    assert abs(abs(w[0]) - 5.0) < 1e-9 and abs(w[1]) < 1e-9
    near = next(s for s in slices if s.key == "near_face")
    assert near.fixed == (1, 0.0)


def test_panorama_maps_follow_the_model(paper_rig, rng):
    _, rig = paper_rig
    e = rig.cameras[0]
    cam, T = e.camera(), e.cam2world()
    mu, mv, th, el = pv.panorama_maps(e, width=720)
    assert mu.shape == (len(el), len(th))
    j = rng.integers(0, len(el), 400)
    i = rng.integers(0, len(th), 400)
    t, h = np.radians(th[i]), np.radians(el[j])
    d = np.stack([np.cos(h) * np.sin(t), np.cos(h) * np.cos(t), np.sin(h)], 1)  # unit, world
    uv, ok = cam.project(d @ T[:3, :3])
    assert ok.mean() > 0.3
    got = np.stack([mu[j, i], mv[j, i]], 1)
    np.testing.assert_allclose(got[ok], uv[ok], atol=TOL["panorama_px"])
    assert np.all(got[~ok] == -1)
    # conventions: azimuth grows toward +X, the top row is the highest elevation
    assert np.all(np.diff(el) < 0) and np.all(np.diff(th) > 0)


# ------------------------------------------------------------------ what the drawings show
def _tilted_entry(rng, body=None):
    from scenes.rig import Body, CameraEntry

    axis = rng.normal(size=3)
    axis[2] = 0.6 * axis[2]
    kw = {"body": Body(diameter=body)} if body else {}
    return CameraEntry(
        name="t",
        position=rng.uniform(-1, 1, 3).tolist(),
        axis=(axis / np.linalg.norm(axis)).tolist(),
        eccentricity=1.58,
        perspective_fov_deg=60.0,
        image_size=200,
        **kw,
    )


def _in_polygon(poly, pts):
    from matplotlib.path import Path as MplPath

    return MplPath(poly).contains_points(pts)


def _plane_points(entry, axes, rng, n=4000):
    """(points (n, 3) on the plane through the viewpoint along ``axes``, their (n, 2) drawing
    coordinates, angle to the optical axis (n,) rad)."""
    t = rng.uniform(0, 2 * np.pi, n)
    r = rng.uniform(0.2, 2.0, n)
    O = np.asarray(entry.position)
    P = np.repeat(O[None], n, axis=0)
    P[:, axes[0]] += r * np.cos(t)
    P[:, axes[1]] += r * np.sin(t)
    d = (P - O) / np.linalg.norm(P - O, axis=1, keepdims=True)
    ang = np.arccos(np.clip(d @ pv.optical_axis(entry), -1, 1))
    return P, P[:, list(axes)], ang


def test_view_wedge_is_the_cone_cut_by_the_plane(rng):
    """The drawn view cone is exactly where the camera sees in the drawing's plane through its
    viewpoint (the model's in_view), minus the body's blind cone where one is modelled; for
    any half-angle (beyond 90 deg too) the wedge holds the directions within it."""
    for k in range(6):
        e = _tilted_entry(rng, body=0.05 if k % 2 else None)
        for axes in ((0, 1), (1, 2), (0, 2)):
            P, uv, ang = _plane_points(e, axes, rng)
            pm, beta = e.camera().phi_max, pv.blind_half_angle(e)
            assert (beta > 0) == bool(k % 2)
            clear = (np.abs(ang - pm) > 1e-3) & (np.abs(ang - beta) > 1e-3)
            wedge = pv.view_wedge(e, axes, pm, 50.0)
            drawn = np.zeros(len(P), bool) if wedge is None else _in_polygon(wedge, uv)
            blind = pv.view_wedge(e, axes, beta, 50.0) if beta > 0 else None
            if blind is not None:
                drawn &= ~_in_polygon(blind, uv)
            np.testing.assert_array_equal(drawn[clear], e.in_view(P)[clear])
            for phi in np.radians([20.0, 100.0, 170.0]):
                w = pv.view_wedge(e, axes, phi, 50.0)
                ok = np.abs(ang - phi) > 1e-3
                got = np.zeros(len(P), bool) if w is None else _in_polygon(w, uv)
                np.testing.assert_array_equal(got[ok], (ang <= phi)[ok])


def test_height_profile_is_per_level_worst_and_mean(rng):
    for nz in (7, 300):  # the samples' own levels, and binned
        z = rng.choice(np.linspace(0.0, 3.0, nz), 5000)
        P = np.column_stack([rng.uniform(size=(5000, 2)), z])
        E = rng.uniform(0.01, 0.1, 5000)
        E[rng.uniform(size=5000) < 0.3] = np.inf
        E[z >= 2.92] = np.inf  # a top level (and bin) nobody sees
        prof = pv.height_profile(P, E, levels=40)
        zc = np.asarray(prof["z_m"])
        assert len(zc) == min(nz, 40) and np.all(np.diff(zc) > 0)
        assert sum(prof["points"]) == len(P)
        if nz <= 40:
            idx = np.searchsorted(zc, z)
            np.testing.assert_array_equal(zc[idx], z)
        else:
            half = (zc[1] - zc[0]) / 2
            idx = np.argmin(np.abs(z[:, None] - zc[None]), axis=1)
            assert np.all(np.abs(z - zc[idx]) <= half + 1e-12)
        for j in range(len(zc)):
            e = E[idx == j]
            fin = e[np.isfinite(e)]
            assert prof["points"][j] == len(e)
            assert prof["seen_fraction"][j] == pytest.approx(len(fin) / len(e), abs=1e-15)
            if len(fin) == 0:
                assert prof["max_cm_per_px"][j] is None and prof["mean_cm_per_px"][j] is None
            else:
                assert prof["max_cm_per_px"][j] == pytest.approx(100 * fin.max(), rel=1e-15)
                assert prof["mean_cm_per_px"][j] == pytest.approx(100 * fin.mean(), rel=1e-12)
        assert prof["max_cm_per_px"][-1] is None


def test_figure_captions_say_what_is_drawn(paper_rig, tmp_path):
    """The plan's and elevation's captions list what the figure draws: obstacles and the
    body's blind cone only when there are some; the elevation runs along the cameras' axes
    and shows E along the height of the 3D samples."""
    from scenes.rig import parse_rig

    room, rig = paper_rig
    scene = _scene(room, rig)
    vol = pv.volume_stats(scene)
    _, plan = pv.fig_plan(scene, scene.props, vol["worst_point_m"], tmp_path / "p.png")
    _, elev = pv.fig_elevation(scene, scene.props, vol["by_height"], None, tmp_path / "e.png")
    for cap in (plan, elev):
        assert "view cone" in cap and "solid outline" in cap and "dotted" not in cap.split(";")[0]
        assert "obstacle" not in cap and "body" not in cap
    assert "gold star" in plan and "gold star: the worst point of E" not in elev
    assert pv.side_axis(scene) == 1 and elev.startswith("Side elevation (Y-Z")
    assert "heights" in elev and "E over the measurement region" in elev
    d = json.loads(rig.to_json())
    for c in d["cameras"]:
        c["body"] = {"diameter": 0.05}
    room2 = parse_room(
        {
            "camera": {"perspective_fov_deg": 60, "image_size": 600},
            "measurement": {"box": {"min": [-5, 0, 0], "max": [5, 2.5, 5]}, "step": 0.5},
            "placement": {"box": {"min": [-5, -0.5, 2.5], "max": [5, 0, 2.5]}},
            "obstacle": [{"box": {"min": [-1.0, 0.5, 0.0], "max": [1.0, 1.0, 3.0]}}],
        }
    )
    s2 = _scene(room2, parse_rig(d))
    _, plan2 = pv.fig_plan(s2, s2.props, None, tmp_path / "p2.png")
    assert "hatched grey: obstacles" in plan2 and "camera body hides" in plan2
    assert "gold star" not in plan2


# ------------------------------------------------------------------ more than two cameras
def _with_camera(rig, name, position, axis):
    """The rig with one more camera (a copy of its first one) at ``position`` along ``axis``."""
    from scenes.rig import parse_rig

    d = json.loads(rig.to_json())
    d["cameras"].append({**d["cameras"][0], "name": name, "position": position, "axis": axis})
    return parse_rig(d)


def test_three_cameras_winner_and_count_follow_the_model(paper_rig):
    """Each point's winning pair is the seen pair with the smallest E of Theorem 2 (its E is
    the map's), and the count is how many cameras' views hold the point."""
    room, rig = paper_rig
    rig3 = _with_camera(rig, "middle", [0.0, -0.5, 2.5], [0.0, 1.0, 0.0])
    slices = pv.e_slices(_scene(room, rig3), [])
    cams = rig_arrays(rig3)
    pairs = [(0, 1), (0, 2), (1, 2)]
    assert pv.pair_names(rig3) == ["left-right", "left-middle", "right-middle"]
    wins = set()
    for s in slices:
        U, V = np.meshgrid(s.u, s.v)
        P = np.empty((U.size, 3))
        P[:, s.axes[0]], P[:, s.axes[1]], P[:, s.fixed[0]] = U.ravel(), V.ravel(), s.fixed[1]
        inside = s.coverage.ravel() >= 0
        seen = np.array([e.in_view(P) for e in rig3.cameras])
        np.testing.assert_array_equal(s.count.ravel()[inside], seen.sum(axis=0)[inside])
        E = np.array(
            [
                np.where(seen[i] & seen[j], point_errors(P, cams.take(i), cams.take(j)), np.inf)
                for i, j in pairs
            ]
        )
        w = s.winner.ravel()
        ok = w >= 0
        np.testing.assert_array_equal(ok, inside & np.isfinite(E).any(axis=0))
        k = np.flatnonzero(ok)
        np.testing.assert_array_equal(E[w[k], k], E[:, k].min(axis=0))
        np.testing.assert_allclose(
            100 * E[w[k], k], s.E_cm.ravel()[k], rtol=TOL["preview_E_rel"], atol=0
        )
        assert sum(s.stats["winning_pair"].values()) == pytest.approx(1.0)
        assert sum(s.stats["seen_by"].values()) == pytest.approx(1.0)
        wins |= set(np.unique(w[k]).tolist())
    assert wins == {0, 1, 2}  # every pair wins somewhere in this rig
    # all-views fusion (the rig's criterion says so): counts, but no pair wins anything
    from scenes.rig import parse_rig

    d = json.loads(rig3.to_json())
    d["criterion"] = {**(d.get("criterion") or {}), "fusion": "all-views"}
    av = pv.e_slices(_scene(room, parse_rig(d)), [])
    for a, b in zip(slices, av, strict=True):
        np.testing.assert_array_equal(a.count, b.count)
        assert b.winner is None and "winning_pair" not in b.stats and "seen_by" in b.stats


def test_a_camera_that_sees_nothing_changes_no_e(paper_rig):
    """Best-pair fusion with a third camera that sees none of the region: the same E maps as
    the pair's, every point won by the pair, the count never above two."""
    room, rig = paper_rig
    blind = _with_camera(rig, "back", [0.0, -0.5, 2.5], [0.0, -1.0, 0.0])
    two, three = pv.e_slices(_scene(room, rig), []), pv.e_slices(_scene(room, blind), [])
    for a, b in zip(two, three, strict=True):
        np.testing.assert_array_equal(a.E_cm, b.E_cm)
        np.testing.assert_array_equal(a.coverage, b.coverage)
        assert a.winner is None and a.count is None
        assert set(np.unique(b.winner).tolist()) <= {-1, 0} and b.count.max() <= 2
        assert b.stats["winning_pair"]["left-right"] == 1.0
        assert "winning_pair" not in a.stats and "seen_by" not in a.stats


def test_three_camera_rig_preview(tmp_path, paper_rig, capsys):
    _, rig = paper_rig
    save_rig(_with_camera(rig, "middle", [0.0, -0.5, 2.5], [0.0, 1.0, 0.0]), tmp_path / "r.json")
    out = tmp_path / "P"
    argv = ["preview", str(PAPER), "--rig", str(tmp_path / "r.json"), "--out", str(out)]
    assert main([*argv, "--no-render"]) == 0
    assert "two or more of the 3 cameras" in capsys.readouterr().out
    data = json.loads((out / "preview.json").read_text())
    assert len(data["rig"]["cameras"]) == 3 and len(data["spec_sheet"]) == 3
    assert not data["room_assumed"] and len(data["methods"]) == 3  # the room's own page
    assert {"pairs", "coverage", "plan", "elevation", "emaps"} <= set(data["figures"])
    v3 = data["e_3d"]
    assert list(v3["seen_by"]) == ["0", "1", "2", "3"]
    assert sum(v3["seen_by"].values()) == pytest.approx(1.0)
    assert sum(v3["winning_pair"].values()) == pytest.approx(1.0)
    # "two or more" is the coverage's "both" class
    assert v3["seen_by"]["2"] + v3["seen_by"]["3"] == pytest.approx(v3["coverage"]["both"])
    assert "baselines of every camera pair" in data["captions"]["plan"]
    html = (out / "index.html").read_text()
    assert "two or more of the 3 cameras" in html and "left-middle" in html
    for fn in data["figures"].values():
        img = cv2.imread(str(out / fn))
        assert img is not None and img.std() > 5, fn


def test_scale_bar_clears_a_tall_legend():
    """A flat drawing (a 20 m x 2 m corridor) leaves the legend taller than the axes: the scale
    bar goes below it, not across it; a tall drawing keeps it at the axes' foot."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    from omnistereo.preview import figures as F

    plt = F.pyplot()
    for (w, h), moved in (((20.0, 2.0), True), ((10.0, 8.0), False)):
        fig, ax = plt.subplots(figsize=(9.0, max(2.6, 9.0 * h / w * 0.9 + 1.2)), dpi=100)
        for k in range(10):
            ax.plot([0, w], [0, h * k / 10], label=f"line {k}")
        ax.set_xlim(0, w)
        ax.set_ylim(0, h)
        ax.set_aspect("equal")
        F._legend_and_scale_bar(fig, ax, max(w, h))
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        (bar,) = [a for a in ax.artists if isinstance(a, AnchoredSizeBar)]
        leg = ax.get_legend().get_window_extent(r)
        assert not leg.overlaps(bar.get_window_extent(r))
        assert (bar.loc == 2) == moved  # "upper left": anchored under the legend
        plt.close(fig)


def test_nice_scale_bar_lengths():
    for ext, want in ((10.0, 2.0), (3.0, 0.5), (26.0, 5.0), (0.8, 0.2)):
        assert pv.nice_length(ext) == pytest.approx(want)


def test_bounds_refused_before_work():
    for kw in ({"spp": 0}, {"spp": pv.MAX_SPP + 1}, {"seed": -1}, {"seed": 2**32}):
        with pytest.raises(InputError):
            pv.check_request(kw.get("spp", 4), kw.get("seed", 0), None)
    for s in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(InputError):
            pv.check_request(4, 0, s)


# ------------------------------------------------------------------ the command and its files
PAGE_ARGS = ("--sensor-mm", "6.4", "--spp", "4")


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    out = tmp_path_factory.mktemp("preview") / "P"
    rc = main(["preview", str(PAPER), "--out", str(out), *PAGE_ARGS])
    assert rc == 0
    return out


def test_preview_writes_page_json_and_figures(page):
    assert (page / "index.html").stat().st_size > 1_000_000  # plotly inline
    data = json.loads((page / "preview.json").read_text())
    assert set(data["sections"]) == {sid for sid, _ in pv.SECTIONS}
    for name, sheet in data["spec_sheet"].items():
        assert all(isinstance(sheet[k], float) and math.isfinite(sheet[k]) for k in SPEC_KEYS)
        assert sheet["lens_focal_mm"] > 0, name
    for fn in data["figures"].values():
        img = cv2.imread(str(page / fn))
        assert img is not None and img.std() > 5, fn  # a real picture, not a blank one
    assert {"floor", "camera_height", "top", "near_face"} <= set(data["e_maps"])
    cov = data["coverage"]["3d"]
    assert sum(cov.values()) == pytest.approx(1.0)
    assert [r["method"] for r in data["methods"]] == ["bisection", "analytic", "search"]
    # two cameras: one pair, no winning-pair map or count classes (the page as before)
    assert "pairs" not in data["figures"] and "seen_by" not in data["e_3d"]
    html = (page / "index.html").read_text()
    # self-contained: no script, style or image fetched from elsewhere
    assert not re.findall(
        r"<(?:script|img|link|iframe)[^>]+(?:src|href)=[\"']?(?:https?:)?//", html
    )
    assert not list(page.parent.glob(".P.*")), "no temporaries or locks left"


def test_same_seed_same_bytes(page, tmp_path):
    """The shared page made again with its arguments (the rendered views included): every
    file the same bytes."""
    a, b = page, tmp_path / "b"
    assert main(["preview", str(PAPER), "--out", str(b), *PAGE_ARGS]) == 0
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    for n in names:
        assert (a / n).read_bytes() == (b / n).read_bytes(), n


def test_design_preview_shortcut(tmp_path, capsys):
    out = tmp_path / "P"
    argv = ["design", str(PAPER), "--method", "analytic", "--preview", str(out)]
    assert main([*argv, "--sensor-mm", "-1"]) == 2
    assert "--sensor-mm" in capsys.readouterr().err and not out.exists()
    assert main(argv) == 0
    data = json.loads((out / "preview.json").read_text())
    assert data["rig"]["method"] == "analytic" and data["views"]["cameras"]
    rig_positions = [c["position"] for c in data["rig"]["cameras"]]
    assert data["methods"][1]["positions_m"] == rig_positions  # the analytic row is this rig


def test_rig_source_with_and_without_room(tmp_path, paper_rig):
    _, rig = paper_rig
    save_rig(rig, tmp_path / "rig.json")
    out = tmp_path / "alone"
    assert main(["preview", str(tmp_path / "rig.json"), "--out", str(out), "--no-render"]) == 0
    data = json.loads((out / "preview.json").read_text())
    assert data["room_assumed"] and data["methods"] == []
    out2 = tmp_path / "with-room"
    argv = ["preview", str(tmp_path / "rig.json"), "--room", str(PAPER), "--out", str(out2)]
    assert main([*argv, "--no-render"]) == 0
    d2 = json.loads((out2 / "preview.json").read_text())
    assert not d2["room_assumed"] and len(d2["methods"]) == 3
    # --rig belongs to a room source
    argv = ["preview", str(tmp_path / "rig.json"), "--rig", str(tmp_path / "rig.json")]
    assert main([*argv, "--out", str(tmp_path / "no")]) == 2 and not (tmp_path / "no").exists()


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--spp", "0"], "--spp"),
        (["--seed", "-1"], "--seed"),
        (["--sensor-mm", "0"], "--sensor-mm"),
        (["--room", str(PAPER)], "--room"),
        (["--rig", str(PAPER)], "--rig"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, argv, fragment):
    out = tmp_path / "P"
    assert main(["preview", str(PAPER), "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and "\n" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_bad_sources_and_outputs(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    cases = [
        [str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o1")],
        [str(tmp_path / "file"), "--out", str(tmp_path / "o2")],
        [str(PAPER), "--out", str(tmp_path / "file")],
    ]
    for argv in cases:
        assert main(["preview", *argv]) == 2
        assert "\n" not in capsys.readouterr().err.strip()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_evaluate_report_html_links_the_preview(tmp_path, paper_rig):
    from omnistereo.html import esc
    from omnistereo.report_html import LINKED, write_report_html

    _, rig = paper_rig
    stats = {"n": 5, "min": 0.00012345678, "mean": 0.0041234567, "max": 0.0161234, "std": 0.01}
    rep = {
        "source": str(PAPER),
        "rig": {"method": "bisection", "criterion": rig.criterion, "positions": [[0, 0, 0]]},
        "noise_px": 0.0,
        "seed": 0,
        "detection_px": {"n": 10, "mean": 0.0421234567, "max": 0.18},
        "error_3d_m": stats,
        "predicted_E_m_per_px": stats,
        "correlation_predicted_measured": 0.164964279634122,
        "boards": {"Y0": {"detected": {"left": True}, "detection_px": {"n": 0}}},
    }
    write_report_html(rep, [], tmp_path, rig)
    html = (tmp_path / "report.html").read_text()
    assert "0.165" in html and "0.16496" not in html  # meaningful digits (issue 11.2)
    assert "0.412" in html and "0.0421" in html  # 0.41234567 cm, 0.0421234567 px
    page = (tmp_path / "preview" / "index.html").read_text()
    for sid, _ in LINKED:
        assert f'href="preview/index.html#{sid}"' in html and f'<section id="{sid}">' in page
    assert 'href="../report.html#renders"' in page and '<section id="renders">' in html
    # two E_w on one page: each says which points it is over, where it stands
    head, phead = html.split("</header>")[0], page.split("</header>")[0]
    assert f"over {esc(rig.criterion['over'])}" in head and "over every sample of the" in head
    assert "criterion above is over its own samples" in phead
    for src in re.findall(r'<img src="([^"]+)"', html):
        assert (tmp_path / src).is_file(), src


# ------------------------------------------------------------------ the page in a browser
def _nonblank(png_bytes) -> tuple[float, int]:
    img = cv2.imdecode(np.frombuffer(png_bytes, np.uint8), cv2.IMREAD_COLOR)
    bg = np.median(img.reshape(-1, 3), axis=0)
    diff = np.abs(img.astype(int) - bg).sum(axis=2) > 30
    return float(diff.mean()), len(np.unique(img.reshape(-1, 3), axis=0))


@pytest.mark.slow
def test_page_in_chromium(page, tmp_path):
    with offline_tab(1300, 900) as (tab, problems):
        tab.goto((page / "index.html").as_uri(), wait_until="load", timeout=120_000)
        tab.wait_for_function(
            "() => document.querySelector('#view3d-plot .gl-container canvas') !== null",
            timeout=60_000,
        )
        tab.wait_for_timeout(1000)
        n_images, bad = broken_images(tab)
        assert n_images >= 9
        assert not bad, f"images that did not load: {bad}"
        for sid, title in pv.SECTIONS:
            text = tab.inner_text(f"section#{sid}")
            assert title in text and len(text) > len(title) + 20, f"section {sid} is empty"
        # the E maps give their values on hover (the camera-height slice's middle)
        drag = tab.locator("#emaps-plot .nsewdrag").nth(1)
        drag.scroll_into_view_if_needed()
        b = drag.bounding_box()
        tab.mouse.move(b["x"] + b["width"] / 2, b["y"] + b["height"] * 0.6)
        tab.wait_for_selector("#emaps-plot .hovertext", timeout=10_000)
        hover = tab.locator("#emaps-plot .hoverlayer").text_content()
        assert "cm/px" in hover and re.search(r"E \d+\.\d{3} cm/px", hover), hover
        tab.evaluate("() => Plotly.relayout('view3d-plot', {showlegend: false})")
        tab.wait_for_timeout(500)
        box = tab.locator("#view3d-plot .gl-container canvas").first.bounding_box()
        assert box and box["width"] > 200 and box["height"] > 200
        shot = tab.locator("#view3d-plot").screenshot()
        frac, colours = _nonblank(shot)
        assert frac > TOL["nonblank_frac"] and colours > 50, (
            f"3D view looks blank: {100 * frac:.2f}% drawn, {colours} colours"
        )
        tab.evaluate("() => Plotly.relayout('view3d-plot', {showlegend: true})")
        tab.wait_for_timeout(300)
        full = tmp_path / "preview-shot.png"
        tab.screenshot(path=str(full), full_page=True)
    assert not problems, problems
    shutil.copyfile(full, "/tmp/preview-shot.png")
    assert cv2.imread(str(full)) is not None


def test_calibrated_camera_preview_numbers(paper_rig, rng):
    """A rig camera given as Mei's model (the designed camera's own export) has no mirror to
    order, and gives the same E where both cameras see a point."""
    from scenes.rig import parse_rig

    _, rig = paper_rig
    d = json.loads(rig.to_json())
    e = rig.cameras[1]
    m = e.camera().as_mei().to_dict()
    keep = ("xi", "fx", "fy", "skew", "cx", "cy", "k1", "k2", "p1", "p2", "width", "height")
    d["cameras"][1] = {
        "name": e.name,
        "position": list(e.position),
        "axis": list(e.axis),
        "model": "mei",
        **{k: m[k] for k in keep},
    }
    mei = parse_rig(d)
    sheet = pv.spec_sheet(mei.cameras[1])
    assert sheet["model"] == "mei" and all(sheet[k] is None for k in pv.SPEC_KEYS_MIRROR)
    assert sheet["phi_max_deg"] == pytest.approx(e.phi_max_deg, abs=1e-6)
    P = rng.uniform([-5, 0, 0], [5, 2.5, 5], (500, 3))
    a, b = pv.error_field(rig, P, []), pv.error_field(mei, P, [])
    both = np.isfinite(a.E) & np.isfinite(b.E)
    assert both.mean() > 0.9
    np.testing.assert_allclose(b.E[both], a.E[both], rtol=TOL["preview_mei_rel"])
