"""Tolerance analysis (issue 19): assembly errors, the non-central camera, the budget."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scenes.camera import AssemblyErrors, BuiltCamera, OmniCamera, built_camera
from scenes.errors import InputError
from scenes.rig import parse_rig
from tests.tolerances import TOL

ROOT = Path(__file__).resolve().parents[1]

#: the issue's test camera: pinhole 2 mm off the focus across the axis, 1 deg tilt
MISASSEMBLED = AssemblyErrors(pinhole_offset_mm=(2.0, 0.0, 0.0), camera_tilt_deg=(1.0, 0.0))
#: every kind of error at once
EVERYTHING = AssemblyErrors(
    pinhole_offset_mm=(1.5, -0.7, 0.8),
    camera_tilt_deg=(0.6, -0.4),
    mirror_decentre_mm=(0.3, -0.2),
    mirror_tilt_deg=(0.4, 0.25),
    eccentricity=2.03,
    rim_radius=0.0305,
    mount_offset_mm=(3.0, -2.0, 1.0),
    mount_rotation_deg=(0.5, -0.3, 0.7),
)


def _camera():
    return OmniCamera.from_fov(2.0065, 60.0, 600)


def _points(rng, n):
    """Scene points around the camera (metres), in front of and beside the mirror."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * rng.uniform(0.3, 10.0, (n, 1))


def _pixels(rng, n, size=600):
    return rng.uniform(-0.5, size - 0.5, (n, 2))


def test_zero_errors_equal_ideal_camera():
    cam = _camera()
    rng = np.random.default_rng(1)
    b = BuiltCamera(cam, AssemblyErrors())
    P = _points(rng, 4000)
    uv0, ok0 = cam.project(P)
    uv1, ok1 = b.project(P)
    assert ok0.sum() > 1000
    assert np.array_equal(ok0, ok1)
    assert np.abs(uv0[ok0] - uv1[ok1]).max() <= TOL["built_ideal_px"]
    uv = _pixels(rng, 4000)
    r0, k0 = cam.unproject(uv)
    o1, r1, k1 = b.unproject(uv)
    assert np.array_equal(k0, k1)
    assert np.abs(r0[k0] - r1[k1]).max() <= TOL["built_ray"]
    # the origins lie on the mirror along the ray from the single viewpoint O
    assert np.abs(np.cross(o1[k1], r1[k1])).max() <= TOL["built_ray"]
    assert built_camera(cam, AssemblyErrors()) is cam
    assert built_camera(cam, AssemblyErrors(eccentricity=cam.eccentricity)) is cam


@pytest.mark.parametrize("errors", [MISASSEMBLED, EVERYTHING], ids=["issue", "all"])
def test_roundtrip_same_world_ray(errors):
    b = BuiltCamera(_camera(), errors)
    assert not b.is_central
    rng = np.random.default_rng(2)
    uv = _pixels(rng, 3000)
    o, r, ok = b.unproject(uv)
    assert ok.sum() > 1500
    t = rng.uniform(0.2, 20.0, ok.sum())
    P = o[ok] + t[:, None] * r[ok]
    uv2, ok2 = b.project(P)
    assert ok2.all()
    assert np.abs(uv2 - uv[ok]).max() <= TOL["built_roundtrip_px"]
    # project -> unproject: the ray through the reflection point reaches the point again
    o3, r3, ok3 = b.unproject(uv2)
    assert ok3.all()
    v = P - o3
    assert np.linalg.norm(np.cross(v, r3), axis=1).max() <= TOL["built_ray"] * 10.0
    assert (np.einsum("ij,ij->i", v, r3) > 0).all()


def test_noncentral_viewpoints_spread():
    """A displaced pinhole breaks the single viewpoint: the rays miss O by ~ the offset."""
    b = BuiltCamera(_camera(), MISASSEMBLED)
    o, r, ok = b.unproject(_pixels(np.random.default_rng(3), 2000))
    miss = np.linalg.norm(np.cross(o[ok], r[ok]), axis=1)  # distance of each ray from O
    assert 1e-5 < np.median(miss) < 5e-3


@settings(max_examples=40, deadline=None)
@given(
    eps=st.floats(1.3, 4.0),
    fov=st.floats(30.0, 90.0),
    px=st.floats(-3.0, 3.0),
    pz=st.floats(-3.0, 3.0),
    tilt=st.floats(-2.0, 2.0),
    mtilt=st.floats(-1.0, 1.0),
    seed=st.integers(0, 2**31),
)
def test_roundtrip_hypothesis(eps, fov, px, pz, tilt, mtilt, seed):
    cam = OmniCamera.from_fov(max(eps, 1.0 / np.cos(np.radians(fov / 2)) + 0.05), fov, 200)
    e = AssemblyErrors(
        pinhole_offset_mm=(px, -0.5 * px, pz),
        camera_tilt_deg=(tilt, 0.3 * tilt),
        mirror_tilt_deg=(mtilt, -mtilt),
        mount_rotation_deg=(0.2, 0.1, tilt),
    )
    b = BuiltCamera(cam, e)
    rng = np.random.default_rng(seed)
    uv = _pixels(rng, 200, 200)
    o, r, ok = b.unproject(uv)
    if not ok.any():
        return
    P = o[ok] + rng.uniform(0.5, 10.0, ok.sum())[:, None] * r[ok]
    uv2, ok2 = b.project(P)
    assert ok2.all()
    assert np.abs(uv2 - uv[ok]).max() <= TOL["built_roundtrip_px"]


def test_jacobian_consistent():
    b = BuiltCamera(_camera(), EVERYTHING)
    rng = np.random.default_rng(4)
    o, r, ok = b.unproject(_pixels(rng, 400))
    P = o[ok] + rng.uniform(1.0, 5.0, ok.sum())[:, None] * r[ok]
    J1 = b.project_jacobian(P)
    J2 = b.project_jacobian(P, step=1e-5)
    assert np.all(np.isfinite(J1))
    scale = np.abs(J1).max(axis=(1, 2), keepdims=True)
    assert (np.abs(J1 - J2) / scale).max() <= TOL["built_jacobian_rel"]
    # along its own ray the image does not move: J r = 0 near the far end (P - o ~ r t)
    along = np.einsum("nij,nj->ni", J1, r[ok])
    assert np.abs(along).max() / scale.max() < 1e-3


# --------------------------------------------------------------------------- rig JSON
def _rig(assembly=None):
    cams = [
        {"name": "left", "position": [0.0, 0.0, 2.5], "axis": [0.0, 1.0, 0.0],
         "eccentricity": 2.0065, "perspective_fov_deg": 60.0, "image_size": 600},
        {"name": "right", "position": [1.0, 0.0, 2.5], "axis": [0.0, 1.0, 0.0],
         "eccentricity": 2.0065, "perspective_fov_deg": 60.0, "image_size": 600},
    ]  # fmt: skip
    if assembly is not None:
        cams[1]["assembly"] = assembly
    return {"method": "given", "cameras": cams}


def test_rig_assembly_roundtrip_and_zero_writes_nothing():
    plain = parse_rig(_rig()).to_json()
    assert parse_rig(_rig({"pinhole_offset_mm": [0.0, 0.0, 0.0]})).to_json() == plain
    assert parse_rig(_rig({"eccentricity": 2.0065})).to_json() == plain
    rig = parse_rig(_rig({"pinhole_offset_mm": [2.0, 0.0, 0.0], "camera_tilt_deg": [1.0, 0.0]}))
    data = json.loads(rig.to_json())
    assert data["cameras"][1]["assembly"] == {
        "pinhole_offset_mm": [2.0, 0.0, 0.0],
        "camera_tilt_deg": [1.0, 0.0],
    }
    assert "assembly" not in data["cameras"][0]
    assert "assembly" not in rig.cameras[0].model_dump()  # labels.json embeds this dump
    assert parse_rig(data).to_json() == rig.to_json()
    assert isinstance(rig.cameras[1].built_camera(), BuiltCamera)
    assert isinstance(rig.cameras[0].built_camera(), OmniCamera)


@pytest.mark.parametrize(
    "bad",
    [
        {"pinhole_offset_mm": [50.0, 0.0, 0.0]},
        {"pinhole_offset_mm": [1.0, 0.0]},
        {"camera_tilt_deg": [20.0, 0.0]},
        {"mirror_tilt": [1.0, 0.0]},
        {"eccentricity": 0.9},
        {"eccentricity": 9.0},
        {"rim_radius": -0.01},
        {"rim_radius": 0.3},
        {"mount_offset_mm": [0.0, 0.0, 5000.0]},
        {"mount_rotation_deg": ["1", 0.0, 0.0]},
    ],
)
def test_rig_assembly_rejects(bad):
    with pytest.raises(InputError) as e:
        parse_rig(_rig(bad))
    assert "\n" not in str(e.value) and "assembly" in str(e.value)


def test_assembly_on_calibrated_camera_refused():
    d = _rig()
    d["cameras"][1] = {
        "name": "right", "position": [1.0, 0.0, 2.5], "axis": [0.0, 1.0, 0.0], "model": "mei",
        "xi": 0.8, "fx": 300.0, "fy": 300.0, "cx": 299.5, "cy": 299.5, "width": 600,
        "height": 600, "assembly": {"pinhole_offset_mm": [1.0, 0.0, 0.0]},
    }  # fmt: skip
    with pytest.raises(InputError, match="hyperbolic"):
        parse_rig(d)


# --------------------------------------------------------------------------- rendering
def _render_rig(assembly=None, size=400):
    """Two cameras 20 m out (as tests/test_render.py's mode comparison: Mitsuba's spawn
    offset is then the same for both modes)."""
    c = {"eccentricity": 2.0, "perspective_fov_deg": 60.0, "image_size": size}
    cams = [
        dict(c, name="left", position=[20.0, 0.0, 1.0], axis=[0.0, 1.0, 0.0]),
        dict(c, name="right", position=[21.0, 0.0, 1.0], axis=[0.0, 1.0, 0.0]),
    ]
    if assembly is not None:
        cams[0]["assembly"] = assembly
    return parse_rig({"cameras": cams})


@pytest.fixture(scope="module")
def variant():
    import mitsuba as mi

    from render.variants import choose_variant

    v = choose_variant(None, "analytic")
    mi.set_variant(v)
    return v


@pytest.mark.slow
def test_noncentral_sensor_without_errors_is_the_analytic_sensor(variant):
    import mitsuba as mi

    from render import noncentral_sensor as ncs
    from render.engine import camera_scene_dict, render_camera
    from tests.test_render import board_at

    e = _render_rig(size=200).cameras[0]
    b = board_at(30, origin=(20, 0, 1), square=0.1)
    a = render_camera(e, [b], mode="analytic", spp=8, seed=1).image[..., 0]
    d = camera_scene_dict(e, [b], mode="analytic", spp=8, seed=1)
    ncs.register()
    ideal = BuiltCamera(e.camera(), AssemblyErrors())
    d["sensor"] = ncs.noncentral_sensor_dict(ideal, e.cam2world(), 8, 1)
    scene = mi.load_dict(d)
    mi.render(scene, spp=8, seed=1)
    n = np.array(scene.sensors()[0].film().bitmap(raw=False))[..., 0]
    assert a.max() > 0.5
    assert (np.abs(n - a) > 1e-3).mean() <= TOL["sensor_same_frac"]


@pytest.mark.slow
def test_noncentral_sensor_mesh_and_forward_model_agree_on_corners(variant):
    """The issue's camera (pinhole 2 mm off the focus across the axis, 1 deg tilt), 400 px,
    32 spp: cornerSubPix in both renders against the forward model's labels. Measured
    (2026-12-16): mean offset 0.005 / 0.0005 px (phi 0 / 35 deg), non-central vs mesh mean
    distance 0.015 / 0.020 px; the labels move 12 px from the ideal camera's."""
    from render.engine import render_camera
    from render.labels import corner_visibility
    from tests.test_render import board_at, subpix

    rig = _render_rig({"pinhole_offset_mm": [2.0, 0.0, 0.0], "camera_tilt_deg": [1.0, 0.0]})
    ideal = _render_rig().cameras[0]
    e = rig.cameras[0]
    for phi in (0, 35):
        b = board_at(phi, origin=(20, 0, 1), square=0.1)
        uv, vis = corner_visibility(e, [b])["b"]
        uv0, _ = corner_visibility(ideal, [b])["b"]
        assert vis.sum() == 70
        assert np.linalg.norm(uv - uv0, axis=1).mean() > 5.0  # the errors matter here
        nc = render_camera(e, [b], mode="analytic", spp=32, seed=1).image[..., 0]
        mesh = render_camera(e, [b], mode="mesh", spp=32, seed=1).image[..., 0]
        dn = subpix(nc, uv[vis]) - uv[vis]
        dm = subpix(mesh, uv[vis]) - uv[vis]
        for d in (dn, dm):
            assert np.abs(d.mean(axis=0)).max() <= TOL["built_corner_px"], phi
            assert np.sqrt((d**2).sum(axis=1).mean()) < TOL["corner_rms_px"]
        assert np.linalg.norm(dn - dm, axis=1).mean() <= TOL["built_corner_px"], phi


# --------------------------------------------------------------------------- the budget
def _study_rig():
    return parse_rig(_rig())


def _region(step=0.25):
    from optimize.tolerance import region

    return region(_study_rig(), None, step)[0]


def test_zero_errors_triangulate_exactly_and_nominal_E():
    from optimize.error_model import CameraArrays, point_errors
    from optimize.tolerance import Study, nominal_errors

    rig, P = _study_rig(), _region()
    st = Study(rig, P)
    assert len(st.P) > 100
    assert np.abs(st.triangulate({}) - st.P).max() < 1e-9
    # the built camera with zero errors is the same camera: still exact
    assert np.abs(st.triangulate({0: AssemblyErrors()}) - st.P).max() < 1e-9
    cams = CameraArrays.from_cameras(rig.omni_cameras(), rig.cam2worlds())
    E = point_errors(P, cams.take(0), cams.take(1))
    assert nominal_errors(rig, P)["E_w"] == float(E[np.isfinite(E)].max())


def test_first_order_is_linear_and_predicts_the_error():
    from optimize.tolerance import PARAMETERS, Study, _errors

    st = Study(_study_rig(), _region())
    for p in PARAMETERS:
        J = st.derivative(0, p)
        J4 = st.derivative(0, p, scale=0.25)
        s = np.linalg.norm(J, axis=1)
        assert np.nanmax(s) > 0, p.name
        assert np.nanmax(np.abs(J - J4)) <= TOL["tolerance_linear_rel"] * np.nanmax(s), p.name
        # a value twice the step: the triangulated point moves by J t (the second-order term
        # is largest near the axis: 6 % of the worst J t at a 0.1 mm pinhole offset there)
        t = 2 * p.step
        err = st.triangulate({0: _errors(p, t, st.cams[0])}) - st.P
        ok = np.isfinite(err).all(axis=1)
        pred = J[ok] * t
        rel = np.linalg.norm(err[ok] - pred, axis=1).max() / np.linalg.norm(pred, axis=1).max()
        assert rel <= TOL["tolerance_linear_rel"], p.name


def test_budget_value_reaches_the_budget():
    from optimize.tolerance import PARAMETERS, Study, ToleranceSpec, _errors, first_order

    rig, P = _study_rig(), _region()
    budget = 0.005
    fo = first_order(rig, P, ToleranceSpec(), budget)
    assert fo["combined"] is not None and fo["within_budget"]  # an all-zero spec
    st = Study(rig, P)
    rows = {(r["camera"], r["parameter"]): r for r in fo["rows"]}
    assert len(rows) == 2 * len(PARAMETERS)
    for name in ("pinhole_x", "camera_tilt_y", "mount_z", "eccentricity"):
        p = next(q for q in PARAMETERS if q.name == name)
        t = rows[("right", name)]["max_within_budget"]
        err = np.linalg.norm(st.triangulate({1: _errors(p, t, st.cams[1])}) - st.P, axis=1)
        assert abs(np.nanmax(err) / budget - 1) <= 5 * TOL["tolerance_linear_rel"], name


def test_monte_carlo_agrees_with_first_order_for_small_tolerances():
    from omnistereo.commands.tolerance import DEFAULT_SPEC
    from optimize.tolerance import load_spec, monte_carlo

    spec = load_spec(DEFAULT_SPEC)
    a = monte_carlo(_study_rig(), _region(0.5), spec, 8, 3)
    b = monte_carlo(_study_rig(), _region(0.5), spec, 8, 3)
    assert a == b
    assert a["worst_mm"]["mean"] > 0.1
    assert a["worst_vs_prediction_rel"]["max"] <= 5 * TOL["tolerance_linear_rel"]


# --------------------------------------------------------------------------- the command
def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def study_a(tmp_path_factory):
    """One small study (``--step 0.5 --trials 3 --seed 7``), shared by the determinism and
    the browser tests: (rig path, output directory)."""
    from omnistereo.cli import main

    d = tmp_path_factory.mktemp("study")
    rig = d / "rig.json"
    rig.write_text(parse_rig(_rig()).to_json())
    assert main(["tolerance", str(rig), *STUDY_ARGS, "--out", str(d / "a")]) == 0
    return rig, d / "a"


STUDY_ARGS = ("--step", "0.5", "--trials", "3", "--seed", "7")


def test_tolerance_command_outputs_and_determinism(study_a, tmp_path, capsys):
    from omnistereo.cli import main

    rig, a = study_a
    argv = ["tolerance", str(rig), *STUDY_ARGS]
    assert main([*argv, "--out", str(tmp_path / "b")]) == 0, capsys.readouterr().err
    b = tmp_path / "b"
    assert (a / "budget.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    names = sorted(p.name for p in a.iterdir())
    assert {"report.html", "curves.png", "errors_plan.png", "errors_elevation.png"} <= set(names)
    for n in names:  # same seed, same bytes: the json, the reports, every figure
        assert (a / n).read_bytes() == (b / n).read_bytes(), n
    rep = json.loads((a / "tolerance.json").read_text())
    _check_report_html(a, rep)
    assert rep["monte_carlo"]["trials"] == 3 and rep["nominal"]["E_w"] > 0
    assert "pinhole_x" in (a / "report.md").read_text()
    cap = capsys.readouterr()  # the summary and the page's path on stdout; stderr is for errors
    assert "pinhole_x +-" in cap.out and str(b / "report.html") in cap.out and cap.err == ""
    # the budget as a fraction of E_w: the same sensitivities, every bound scaled (and another
    # seed: other draws, other curves)
    assert main([*argv, "--out", str(tmp_path / "c"), "--budget-ew", "0.1", "--seed", "8"]) == 0
    assert (tmp_path / "c" / "curves.png").read_bytes() != (a / "curves.png").read_bytes()
    rep_c = json.loads((tmp_path / "c" / "tolerance.json").read_text())
    E_w = rep["nominal"]["E_w"]
    assert rep_c["budget"] == {"m": 0.1 * E_w, "fraction_of_E_w": 0.1}
    r0, r1 = rep["first_order"]["rows"][0], rep_c["first_order"]["rows"][0]
    ratio = r1["max_within_budget"] / r0["max_within_budget"]
    assert abs(ratio - 0.1 * E_w / 0.01) < 1e-12 * ratio


def _check_report_html(out, rep):
    """report.html has every section and shows tolerance.json's budget numbers."""
    from omnistereo.html import fmt
    from omnistereo.tolerance.page import SECTIONS, _value
    from optimize.tolerance import per_key

    html = (out / "report.html").read_text()
    for sid, title in SECTIONS:
        assert f'<section id="{sid}"><h2>{title}' in html.replace("&#x27;", "'"), sid
    for key, d in per_key(rep["first_order"]).items():
        assert f"&plusmn;{_value(d['max_within_budget'], d['unit'])}" in html, key
    assert set(rep["curves"]) == set(per_key(rep["first_order"]))
    # the error map's worst Monte Carlo rig and the Monte Carlo table: one point set, the
    # numbers of tolerance.json (the map's worst is computed from the map's own values)
    mc = rep["monte_carlo"]
    w = [t["worst_mm"] for t in mc["per_trial"]]
    k = int(np.nanargmax(w))
    maps = html.split('<section id="maps">')[1].split("</section>")[0]
    assert f"trial {k}, worst <b>{fmt(w[k], 4)} mm</b>" in maps, maps
    table = html.split('<section id="montecarlo">')[1].split("</section>")[0]
    for key in ("worst_mm", "mean_mm", "predicted_worst_mm", "predicted_mean_mm"):
        assert f"<td>{fmt(mc[key]['max'], 3)}</td>" in table, key
        assert key not in table  # a column or row is words and a unit, not a raw key


def test_failed_study_leaves_the_earlier_result_whole(study_a, tmp_path, monkeypatch):
    """The earlier result: the shared study's output (a whole tolerance result, copied)."""
    import shutil

    from omnistereo.cli import main
    from omnistereo.tolerance import study as cmd

    rig = _write(tmp_path, "rig.json", parse_rig(_rig()).to_json())
    out = tmp_path / "out"
    argv = ["tolerance", str(rig), "--step", "0.5", "--trials", "0", "--out", str(out)]
    shutil.copytree(study_a[1], out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert "tolerance.json" in before and "report.html" in before

    def boom(rep):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(cmd, "report_md", boom)
    assert main([*argv[:-1], str(out), "--budget-cm", "2"]) == 1
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "rig.json"]


@pytest.mark.parametrize(
    "spec, words",
    [
        ("[tolerances]\npinhole_across_mm = -0.1\n", "greater than or equal"),
        ("[tolerances]\npinhole_across_mm = nan\n", "finite"),
        ("[tolerances]\npinhole_acros_mm = 0.1\n", "unknown key"),
        ("[tolerances]\nmount_position_mm = 1e6\n", "less than or equal"),
        ("[tolerances]\ncamera_tilt_deg = '0.1'\n", "number"),
        ("pinhole_across_mm = 0.1\n", "unknown key"),
        ("", "tolerances] missing"),
        ("[tolerances\n", "TOML"),
    ],
)
def test_bad_specs_exit_2_with_one_line(tmp_path, capsys, spec, words):
    from omnistereo.cli import main

    rig = _write(tmp_path, "rig.json", parse_rig(_rig()).to_json())
    s = _write(tmp_path, "tol.toml", spec)
    out = tmp_path / "out"
    assert main(["tolerance", str(rig), "--spec", str(s), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and words.lower() in err.lower(), err
    assert not out.exists()


@pytest.mark.parametrize(
    "extra",
    [
        ["--budget-cm", "-1"],
        ["--budget-cm", "nan"],
        ["--budget-cm", "1e9"],
        ["--trials", "-1"],
        ["--trials", "1000000000"],
        ["--seed", "-3"],
        ["--step", "0"],
        ["--budget-ew", "-0.1"],
        ["--budget-ew", "nan"],
        ["--budget-ew", "0.1", "--budget-cm", "1"],
        ["--render-trials", "-1"],
        ["--calibrate-renders", "-1"],
        ["--calibrate-renders", "1000000"],
        ["--spp", "0"],
    ],
)
def test_bad_arguments_exit_2(tmp_path, capsys, extra):
    from omnistereo.cli import main

    rig = _write(tmp_path, "rig.json", parse_rig(_rig()).to_json())
    out = tmp_path / "out"
    assert main(["tolerance", str(rig), "--out", str(out), *extra]) == 2
    assert "\n" not in capsys.readouterr().err.strip()
    assert not out.exists()


def test_misassembled_or_calibrated_rig_refused(tmp_path, capsys):
    from omnistereo.cli import main

    rig = _write(
        tmp_path,
        "rig.json",
        parse_rig(_rig({"pinhole_offset_mm": [1.0, 0.0, 0.0]})).to_json(),
    )
    assert main(["tolerance", str(rig), "--out", str(tmp_path / "o")]) == 2
    assert "assembly" in capsys.readouterr().err


@pytest.mark.slow
def test_new_assembly_errors_reuse_the_compiled_kernel(variant):
    """Every number of the non-central sensor is opaque: new errors and poses launch only the
    kernels the first built camera compiled. Run in a fresh process: in a shared one, Dr.Jit
    state left by earlier tests added launches to a later render (seen once in a fresh-clone
    CI run; the calibrated-sensor check in test_calibrated_rig runs apart for the same reason)."""
    import subprocess
    import sys

    code = "from tests.test_tolerance import _check_assembly_kernel_reuse as f; f()"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]


def _check_assembly_kernel_reuse():
    from render.engine import render_camera
    from render.variants import choose_variant
    from scenes.targets import Checkerboard
    from tests.jitcount import jit_kernels

    choose_variant(None, "analytic")
    board = [Checkerboard("b", 7, 10, 0.05, (0.0, 1.0, 1.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0))]

    def cam(asm, x=0.0):
        c = {"eccentricity": 2.0, "perspective_fov_deg": 60.0, "image_size": 120}
        e = dict(c, name="c", position=[x, 0.0, 1.0], axis=[0.0, 1.0, 0.0], assembly=asm)
        return parse_rig({"cameras": [e]}).cameras[0]

    a = cam({"pinhole_offset_mm": [1.0, 0.0, 0.0]})
    first = jit_kernels(lambda: render_camera(a, board, spp=4, seed=1))
    first |= jit_kernels(lambda: render_camera(a, board, spp=4, seed=2))
    assert first
    others = (
        cam({"pinhole_offset_mm": [0.0, -0.7, 0.4], "camera_tilt_deg": [0.5, 0.2]}, 0.2),
        cam({"mirror_tilt_deg": [0.3, 0.0], "eccentricity": 2.05, "rim_radius": 0.031}),
        cam({"mount_rotation_deg": [0.0, 0.0, 2.0], "mount_offset_mm": [5.0, 0.0, 0.0]}, -0.1),
    )
    for e in others:
        again = jit_kernels(lambda e=e: render_camera(e, board, spp=4, seed=2))
        assert again <= first, (again - first, [len(h) for h in (first, again)])


@pytest.mark.slow
def test_rendered_check_agrees_with_the_forward_model(tmp_path, capsys, variant):
    """Rendered Monte Carlo (1 drawn rig + the ideal one, 8 spp): corners detected in the
    physical renders and triangulated with the nominal model land where the forward model
    puts them, to within a few times the ideal rig's own detection error."""
    from omnistereo.cli import main

    rig = _write(tmp_path, "rig.json", parse_rig(_rig()).to_json())
    spec = _write(
        tmp_path,
        "tol.toml",
        "[tolerances]\npinhole_across_mm = 0.2\ncamera_tilt_deg = 0.2\nmount_position_mm = 2.0\n",
    )
    out = tmp_path / "out"
    argv = ["tolerance", str(rig), "--spec", str(spec), "--out", str(out), "--trials", "0"]
    assert main([*argv, "--render-trials", "1", "--spp", "8", "--step", "0.5"]) == 0, (
        capsys.readouterr().err
    )
    rc = json.loads((out / "tolerance.json").read_text())["rendered"]
    ideal, drawn = rc["per_trial"]
    assert ideal["points"] > 50 and drawn["points"] > 50
    floor = rc["ideal_rig_rendered_mean_mm"]
    assert drawn["forward_mm"]["mean"] > 5 * floor  # the errors matter here
    assert drawn["rendered_minus_forward_mm"]["mean"] <= 3 * floor + 0.5
    f, o = drawn["forward_mm"]["mean"], drawn["first_order_mm"]["mean"]
    assert abs(f - o) <= 5 * TOL["tolerance_linear_rel"] * f
    assert (out / "renders" / "0001" / "labels.json").exists()


def test_ideal_calibration_absorbs_central_errors_only():
    """Mounting and eccentricity errors keep the camera central: the fitted Mei model + pose
    removes them; a pinhole off the focus leaves the non-central residual (measured 0.037 mm
    worst of 64 mm for 0.2 mm)."""
    from optimize.tolerance import Study, monte_carlo, parse_spec

    st = Study(_study_rig(), _region(0.5))
    central = AssemblyErrors(
        mount_offset_mm=(3.0, 2.0, 1.0), mount_rotation_deg=(0.2, 0.1, 0.3), eccentricity=2.02
    )
    raw = np.linalg.norm(st.triangulate({0: central}) - st.P, axis=1)
    cal = np.linalg.norm(st.calibrated({0: central}) - st.P, axis=1)
    assert np.nanmax(raw) > 0.01
    assert np.nanmax(cal) <= TOL["calibrated_absorbed_m"]
    off = AssemblyErrors(pinhole_offset_mm=(0.2, 0.0, 0.0))
    raw = np.linalg.norm(st.triangulate({1: off}) - st.P, axis=1)
    cal = np.linalg.norm(st.calibrated({1: off}) - st.P, axis=1)
    assert 10 * TOL["calibrated_absorbed_m"] < np.nanmax(cal) < 0.01 * np.nanmax(raw)
    spec = parse_spec({"tolerances": {"pinhole_across_mm": 0.1, "mount_position_mm": 1.0}})
    mc = monte_carlo(_study_rig(), _region(0.5), spec, 2, 0, calibrated=True)
    assert mc["calibrated_worst_mm"]["max"] < 0.05 * mc["worst_mm"]["mean"]


def test_mesh_stand_ins_are_the_built_mirror_and_pinhole():
    """Mesh mode's stand-in camera has the built mirror's a, b, c and rim; the pinhole pose
    carries the nominal pinhole onto the built one (and is the identity without errors)."""
    cam = _camera()
    ideal = BuiltCamera(cam, AssemblyErrors())
    assert np.abs(ideal.pinhole_pose() - np.eye(4)).max() < 1e-15
    assert np.abs(ideal.mirror_pose() - np.eye(4)).max() < 1e-15
    m0 = ideal.mirror_camera()
    assert abs(m0.a - cam.a) < 1e-15 and abs(m0.tau_max - cam.tau_max) < 1e-12
    b = BuiltCamera(cam, EVERYTHING)
    m = b.mirror_camera()
    g = b.mirror
    for k in ("a", "b", "c"):
        assert abs(getattr(m, k) - g[k]) <= 1e-12 * g["c"], k
    assert m.rim_radius == g["rim"] and m.eccentricity == g["eps"]
    F, R = b.pinhole
    T = b.pinhole_pose()
    assert np.abs(T[:3, :3] @ cam.pinhole + T[:3, 3] - F).max() < 1e-15
    assert np.abs(T[:3, :3] - R).max() == 0.0


# --------------------------------------------------------------------------- report.html
def test_curves_worst_case_bounds_every_draw_and_small_draws_are_linear():
    """The first-order worst case (sum of |dP/d delta| t) bounds the first-order prediction
    of every drawn rig (triangle inequality); at the spec's value and below, the forward
    model's worst error is that prediction to first order."""
    from optimize import tolerance as tl

    rig, P = _study_rig(), _region(0.5)
    st = tl.Study(rig, P)
    spec = tl.load_spec(tl.DEFAULT_SPEC)
    fo = tl.first_order(rig, P, spec, 0.01, study=st)
    keys = tl.per_key(fo)
    c = tl.curves(st, spec, keys, 5)
    assert set(c) == set(tl.SPEC_KEYS) and c == tl.curves(st, spec, keys, 5)
    for key, d in c.items():
        assert d["value"] == getattr(spec, key) and d["from"] == "spec"
        assert len(d["trials"]) == len(tl.CURVE_FACTORS) * tl.CURVE_TRIALS
        for p in d["trials"]:
            bound = d["bound_worst_mm_per_unit"] * p["t"]
            assert p["predicted_worst_mm"] <= bound * (1 + 1e-9), key
            assert p["predicted_median_mm"] <= p["predicted_worst_mm"] * (1 + 1e-12)
            if p["t"] <= d["value"]:
                rel = abs(p["worst_mm"] - p["predicted_worst_mm"]) / p["worst_mm"]
                assert rel <= 5 * TOL["tolerance_linear_rel"], (key, p)
    # a key the spec leaves at zero is shown at its largest value within the budget
    only = tl.parse_spec({"tolerances": {"mount_position_mm": 1.0}})
    fo1 = tl.first_order(rig, P, only, 0.01, study=st)
    k1 = tl.per_key(fo1)
    assert (
        tl.key_value("pinhole_across_mm", only, k1) == k1["pinhole_across_mm"]["max_within_budget"]
    )
    _t, v = tl.key_error_maps(st, only, k1)["pinhole_across_mm"]
    # the worst component alone reaches the budget; each of the 2 x 2 (cameras, components)
    # adds at most the budget
    assert 0.01 * (1 - 1e-9) <= v.max() <= 4 * 0.01 * (1 + 1e-9)


def test_per_key_is_the_table_over_cameras():
    from optimize import tolerance as tl

    rig, P = _study_rig(), _region(0.5)
    spec = tl.load_spec(tl.DEFAULT_SPEC)
    fo = tl.first_order(rig, P, spec, 0.01)
    keys = tl.per_key(fo)
    assert list(keys) == list(tl.SPEC_KEYS)
    for key, d in keys.items():
        rows = [r for r in fo["rows"] if r["parameter"] in d["parameters"]]
        assert len(rows) == 2 * len(d["parameters"])
        assert d["max_within_budget"] == min(r["max_within_budget"] for r in rows)
        assert d["error_at_spec_worst_mm"] == max(r["error_at_spec_mm"]["worst"] for r in rows)
        assert d["spec"] == getattr(spec, key)


def test_error_map_projection_is_the_largest_along_the_axis(rng):
    from omnistereo.tolerance.page import project_max

    g = np.stack(np.meshgrid(np.arange(4), np.arange(3), np.arange(5), indexing="ij"), -1)
    P = 0.25 * g.reshape(-1, 3) + np.array([1.0, -2.0, 0.5])
    v = rng.uniform(0, 10, len(P))
    v[rng.uniform(size=len(P)) < 0.2] = np.nan
    img, ext = project_max(P, v, 0.25, (0, 2))
    assert img.shape == (5, 4)  # rows: z, columns: x
    for i in range(4):
        for k in range(5):
            sel = (g.reshape(-1, 3)[:, 0] == i) & (g.reshape(-1, 3)[:, 2] == k)
            want = np.nanmax(v[sel]) if np.isfinite(v[sel]).any() else np.nan
            assert img[k, i] == want or (np.isnan(want) and np.isnan(img[k, i]))
    assert ext == pytest.approx((0.875, 1.875, 0.375, 1.625))


@pytest.mark.slow
def test_report_html_in_chromium(study_a, tmp_path):
    """report.html in a real browser (Debian's Chromium, headless, offline): every section
    there and not empty, every figure loaded, no console error, no network request."""
    from omnistereo.tolerance.page import SECTIONS
    from tests.browser import broken_images, chromium_or_skip, offline_tab

    chromium_or_skip()
    out = study_a[1]
    with offline_tab(1300, 900) as (tab, problems):
        tab.goto((out / "report.html").as_uri(), wait_until="load", timeout=60_000)
        n_images, bad = broken_images(tab)
        assert n_images == 4 and not bad, bad
        for sid, title in SECTIONS:
            text = tab.inner_text(f"section#{sid}")
            assert title in text and len(text) > len(title) + 20, sid
        assert "pinhole" in tab.inner_text("section#budget")
        shot = tmp_path / "tolerance-shot.png"
        tab.screenshot(path=str(shot), full_page=True)
    assert not problems, problems
    import cv2

    assert cv2.imread(str(shot)) is not None


def test_preview_budget_is_the_first_order_table():
    """The preview's budget table: the example spec, ``omnistereo tolerance``'s default budget
    (one definition), the study's first order on the region's grid coarsened to fit, and the
    page says so where the numbers stand; a calibrated rig gets a note instead."""
    from omnistereo.html import fmt
    from omnistereo.preview.page import SECTIONS
    from omnistereo.tolerance.page import preview_budget, preview_section
    from optimize import tolerance as tl
    from optimize.tolerance import DEFAULT_BUDGET_CM
    from scenes.room import EXAMPLES, load_room

    assert "tolerance" in dict(SECTIONS)
    room = load_room(EXAMPLES / "paper-room.toml")
    from optimize.design import design

    rig = design(room, "bisection")
    d = preview_budget(rig, room)
    P_all, _ = tl.region(rig, room)
    assert d["E_w"] == tl.nominal_errors(rig, P_all)["E_w"]
    assert d["budget_m"] == DEFAULT_BUDGET_CM / 100  # tolerance's default budget
    P, _ = tl.region(rig, room, d["sensitivity_step_m"])
    fo = tl.first_order(rig, P, tl.load_spec(tl.DEFAULT_SPEC), d["budget_m"])
    assert d["per_key"] == tl.per_key(fo) and d["points"] == fo["points"]
    assert d["sensitivity_step_m"] == 2 * d["step_m"] and d["region_points"] == len(P_all)
    assert d["subset_of_region"]  # the coarse grid's points are the full grid's
    html = preview_section(d)
    assert "pinhole" in html and "&plusmn;" in html
    for said in (  # where the numbers stand: the grid they come from, and the full study's
        f"--step {fmt(d['sensitivity_step_m'])}</code> gives these numbers",
        f"all {len(P_all)} samples every {fmt(d['step_m'])} m",
        "the same or tighter",
        f"adds at most {fmt(1e3 * d['budget_m'], 3)} mm",
    ):
        assert said in html, said
    built = parse_rig(_rig({"pinhole_offset_mm": [1.0, 0.0, 0.0]}))
    note = preview_budget(built, None)
    assert set(note) == {"note"} and "assembly" in note["note"]
    assert "No tolerance budget" in preview_section(note)


@pytest.mark.slow
def test_calibration_from_renders_recovers_the_accuracy(tmp_path, capsys, variant):
    """Each built camera calibrated from 12 renders of its calibration views (4 spp): the
    calibrated model (its frame from the same corners) removes most of the nominal model's
    3D error; what is left is of the order of the ideal rig's own calibration error."""
    from omnistereo.cli import main

    rig = _write(tmp_path, "rig.json", parse_rig(_rig()).to_json())
    spec = _write(
        tmp_path,
        "tol.toml",
        "[tolerances]\npinhole_across_mm = 0.2\ncamera_tilt_deg = 0.2\nmount_position_mm = 2.0\n",
    )
    out = tmp_path / "out"
    argv = ["tolerance", str(rig), "--spec", str(spec), "--out", str(out), "--trials", "0"]
    argv += ["--calibrate-renders", "1", "--spp", "4", "--step", "0.5"]
    assert main(argv) == 0, capsys.readouterr().err
    cr = json.loads((out / "tolerance.json").read_text())["calibrated_from_renders"]
    ideal, drawn = cr["per_trial"]
    assert ideal["nominal_model_mm"]["max"] < 1e-6  # the ideal rig, exact pixels
    assert drawn["nominal_model_mm"]["mean"] > 5.0  # the errors matter here
    nominal = drawn["nominal_model_mm"]["mean"]
    left = drawn["calibrated_from_renders_mm"]["mean"]
    assert left <= TOL["calib_renders_left_frac"] * nominal, (left, nominal)
    # the ideal calibration (perfect pixels everywhere) bounds what renders can reach
    assert drawn["ideal_calibration_mm"]["mean"] <= left
    assert left <= TOL["calib_renders_floor_x"] * cr["ideal_rig_calibrated_mm"]["mean"]
    for t in (ideal, drawn):
        for name, c in t["cameras"].items():
            assert c["views_used"] >= 8, name  # the rim ring is partly cut by the rim
            assert c["region_px"]["mean"] <= TOL["calib_renders_px"], (name, c)
    assert len(list((out / "calibration" / "0001" / "right").glob("*.png"))) == 12
    html = (out / "report.html").read_text()
    assert "calibrated from renders" in html and "0 (ideal rig)" in html


def test_preview_budget_of_a_point_set_region(tmp_path):
    """A measurement region given as points keeps its points at any step: the preview's
    budget takes every k-th of them (at most PREVIEW_MAX_POINTS), not a coarser grid."""
    from omnistereo.tolerance.page import PREVIEW_MAX_POINTS, preview_budget
    from scenes.room import load_room

    rng = np.random.default_rng(4)
    n = 3 * PREVIEW_MAX_POINTS + 7
    pts = np.column_stack([rng.uniform(0, 1, n), rng.uniform(1, 2.5, n), rng.uniform(2, 3, n)])
    (tmp_path / "pts.csv").write_text("\n".join(",".join(f"{x:.4f}" for x in p) for p in pts))
    room = tmp_path / "r.toml"
    room.write_text(
        "[camera]\nperspective_fov_deg = 60\nimage_size = 600\n"
        '[measurement]\npoints = "pts.csv"\n'
        "[placement]\nbox = { min = [-1.0, -0.5, 2.5], max = [2.0, 0.0, 2.5] }\n"
    )
    d = preview_budget(parse_rig(_rig()), load_room(room))
    assert "note" not in d, d
    assert 0 < d["points"] <= PREVIEW_MAX_POINTS
