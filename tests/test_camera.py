import math

import cv2
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from scenes.camera import (
    MeiCamera,
    OmniCamera,
    ValidMask,
    axis_rotation,
    cam2world_from_axis,
    camera_from_dict,
    eccentricity_for_view,
    eccentricity_from_xi,
    phi_from_tau,
    resolution,
    tau_from_phi,
    xi_from_eccentricity,
)
from scenes.errors import InputError
from tests.tolerances import TOL

eps_st = st.floats(1.05, 8.0)
fov_st = st.floats(10.0, 150.0)


def random_pixels(cam, rng, n):
    """Uniform pixels inside the rim circle (the image's inscribed circle)."""
    r = cam.image_size / 2 * np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(0, 2 * np.pi, n)
    cx, cy = cam.principal_point
    return np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], -1)


def random_directions(rng, n):
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


# ---------------------------------------------------------------- Theorem 1, eq. 2
@settings(max_examples=200, deadline=None)
@given(tau_deg=st.floats(5, 85), frac=st.floats(0.01, 0.99))
def test_theorem1_mirror_views_exactly_phi_max(tau_deg, frac):
    tau = math.radians(tau_deg)
    phi_max = tau + frac * (math.pi - 2 * tau)
    eps = eccentricity_for_view(phi_max, tau)
    assert eps > 1
    # the rim (tau_max) must be imaged from phi_max: eq. 2 inverts Theorem 1
    assert phi_from_tau(eps, tau) == pytest.approx(phi_max, abs=TOL["angle_rad"] * 100)


@settings(max_examples=200, deadline=None)
@given(eps=eps_st, phi=st.floats(0.0, 2.0))
def test_eq2_and_its_inverse(eps, phi):
    # rays meeting the mirror: 1 + eps cos(phi) > 0
    if 1 + eps * math.cos(phi) <= 1e-3:
        return
    assert phi_from_tau(eps, tau_from_phi(eps, phi)) == pytest.approx(phi, abs=1e-10)


@pytest.mark.parametrize(
    ("phi_max", "tau"),
    [
        (0.5, 0.5),
        (0.4, 0.5),
        (math.pi - 0.5, 0.5),
        (4.0, 0.5),
        (1.0, 0.0),
        (1.0, math.pi / 2),
        (float("nan"), 0.5),
    ],
)
def test_theorem1_rejects_impossible_views(phi_max, tau):
    with pytest.raises(InputError):
        eccentricity_for_view(phi_max, tau)


@pytest.mark.parametrize("eps", [1.0, 0.5, -2.0, float("nan"), float("inf")])
def test_camera_rejects_eccentricity_not_above_one(eps):
    with pytest.raises(InputError, match="eccentricity"):
        OmniCamera.from_fov(eps, 60, 600)


@pytest.mark.parametrize("fov", [0.0, -10.0, 180.0, 200.0, float("nan")])
def test_camera_rejects_fov_outside_0_180(fov):
    with pytest.raises(InputError, match="perspective_fov_deg"):
        OmniCamera.from_fov(2.0, fov, 600)
    with pytest.raises(InputError):
        OmniCamera.designed(math.radians(80), fov, 600)


def test_mirror_too_flat_for_the_pinhole_is_rejected():
    # eps <= 1/cos(tau_max): the pinhole's edge ray passes outside the mirror's asymptote
    with pytest.raises(InputError, match="misses the mirror"):
        OmniCamera.from_fov(1.15, 60, 600)
    OmniCamera.from_fov(1.16, 60, 600)


def test_designed_camera_matches_theorem1():
    cam = OmniCamera.designed(math.radians(77.5), 60.0, 600)
    assert math.degrees(cam.phi_max) == pytest.approx(77.5, abs=1e-9)
    with pytest.raises(InputError):
        OmniCamera.designed(math.radians(25.0), 60.0, 600)  # phi_max <= tau_max


# ---------------------------------------------------------------- mirror geometry
@settings(max_examples=50, deadline=None)
@given(eps=eps_st, fov=fov_st, rim=st.floats(0.005, 0.5))
def test_mirror_geometry_is_the_hyperboloid_seen_by_the_pinhole(eps, fov, rim):
    assume(eps > 1.001 / math.cos(math.radians(fov / 2)))
    cam = OmniCamera.from_fov(eps, fov, 600, rim)
    a, b, c = cam.a, cam.b, cam.c
    assert c == pytest.approx(math.hypot(a, b), rel=1e-12)
    assert c / a == pytest.approx(eps, rel=1e-12)
    # the pinhole at 2c sees the rim exactly at tau_max
    tau_rim = math.atan2(rim, 2 * c - cam.rim_z)
    assert tau_rim == pytest.approx(cam.tau_max, abs=1e-12)


def test_mirror_points_reflect_toward_the_pinhole(rng):
    cam = OmniCamera.from_fov(1.9, 60, 600)
    rays, _ok = cam.unproject(random_pixels(cam, rng, 500))
    M = cam.mirror_point(rays)
    # on the sheet z < c of eq. 1
    lhs = (M[:, 2] - cam.c) ** 2 / cam.a**2 - (M[:, 0] ** 2 + M[:, 1] ** 2) / cam.b**2
    assert np.all(M[:, 2] < cam.c)
    np.testing.assert_allclose(lhs, 1.0, atol=1e-9)
    # a ray travelling toward O (direction -d) reflects off the mirror toward the pinhole
    n = cam.mirror_normals(M)
    assert np.all(n[:, 2] > 0)  # normals face the pinhole
    incoming = -rays
    reflected = incoming - 2 * np.sum(incoming * n, axis=1, keepdims=True) * n
    to_pinhole = cam.pinhole - M
    to_pinhole /= np.linalg.norm(to_pinhole, axis=1, keepdims=True)
    np.testing.assert_allclose(reflected, to_pinhole, atol=1e-9)
    # and the pinhole images that mirror point where the model projects the scene ray
    uv, _ = cam.project(rays * 7.0)
    cx, cy = cam.principal_point
    depth = 2 * cam.c - M[:, 2]
    np.testing.assert_allclose(uv[:, 0], cx + cam.f * M[:, 0] / depth, atol=1e-9)
    np.testing.assert_allclose(uv[:, 1], cy + cam.f * M[:, 1] / depth, atol=1e-9)


# ---------------------------------------------------------------- project / unproject
@settings(max_examples=30, deadline=None)
@given(eps=eps_st, fov=fov_st, size=st.integers(16, 2000), seed=st.integers(0, 2**31))
def test_project_unproject_round_trip(eps, fov, size, seed):
    assume(eps > 1.001 / math.cos(math.radians(fov / 2)))
    rng = np.random.default_rng(seed)
    cam = OmniCamera.from_fov(eps, fov, size)
    uv = random_pixels(cam, rng, 400)
    rays, ok = cam.unproject(uv)
    assert ok.all()
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=TOL["ray"])
    depth = rng.uniform(0.1, 50.0, (len(uv), 1))
    uv2, ok2 = cam.project(rays * depth)
    assert ok2.all()
    np.testing.assert_allclose(uv2, uv, atol=TOL["roundtrip_px"], rtol=0)


def test_unproject_project_round_trip_of_rays(rng):
    cam = OmniCamera.from_fov(1.6571, 38, 600)
    d = random_directions(rng, 5000)
    d = d[cam.in_view(d)]
    uv, ok = cam.project(d * 3.0)
    rays, ok2 = cam.unproject(uv)
    assert ok.all() and ok2.all()
    np.testing.assert_allclose(rays, d, atol=1e-10)


def test_points_outside_the_view_are_flagged_not_projected():
    cam = OmniCamera.from_fov(2.0, 60, 600)
    phi = cam.phi_max
    P = np.array(
        [
            [math.sin(phi + 1e-6), 0, math.cos(phi + 1e-6)],  # just beyond the rim
            [math.sin(phi - 1e-6), 0, math.cos(phi - 1e-6)],  # just inside
            [0, 0, -1.0],  # behind the mirror
            [0, 0, 0],  # the viewpoint itself
            [np.nan, 0, 1],
        ]
    )
    uv, ok = cam.project(P)
    assert ok.tolist() == [False, True, False, False, False]
    assert np.isnan(uv[~ok]).all() and np.isfinite(uv[ok]).all()
    # beyond the rim circle in the image
    rays, ok = cam.unproject(np.array([[299.5 + 300.001, 299.5], [299.5 + 299.999, 299.5]]))
    assert ok.tolist() == [False, True]
    assert np.isnan(rays[0]).all()


def test_rim_and_centre_pixels():
    cam = OmniCamera.from_fov(2.0, 60, 600)
    uv, _ok = cam.project(
        np.array([[0, 0, 1.0], [math.sin(cam.phi_max), 0, math.cos(cam.phi_max)]])
    )
    # centre on the principal point, rim on the inscribed circle: u = W - 0.5
    np.testing.assert_allclose(uv, [[299.5, 299.5], [599.5, 299.5]], atol=1e-9)


def test_project_jacobian_matches_finite_differences(rng):
    cam = OmniCamera.from_fov(2.2, 50, 800)
    d = random_directions(rng, 300)
    P = d[cam.in_view(d)] * rng.uniform(0.5, 5.0, (1, 1))
    J = cam.project_jacobian(P)
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd = (cam.project(P + e)[0] - cam.project(P - e)[0]) / (2 * h)
        np.testing.assert_allclose(J[:, :, k], fd, rtol=TOL["jacobian_rel"], atol=1e-4)


def test_ray_jacobian_matches_finite_differences_of_unproject(rng):
    cam = OmniCamera.from_fov(2.0, 60, 600)
    uv = random_pixels(cam, rng, 200) * 0.98 + 0.01 * 299.5
    rays, _ = cam.unproject(uv)
    A = cam.ray_jacobian(rays)
    h = 1e-5
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        fd = (cam.unproject(uv + e)[0] - cam.unproject(uv - e)[0]) / (2 * h)
        np.testing.assert_allclose(A[:, :, k], fd, rtol=TOL["jacobian_rel"], atol=1e-9)


# ---------------------------------------------------------------- eq. 10 checked, not trusted
@pytest.mark.parametrize(("eps", "fov"), [(1.3, 40), (2.0065, 60), (1.6571, 38), (4.0, 90)])
def test_resolution_eq10_equals_area_ratio_of_project(eps, fov, rng):
    cam = OmniCamera.from_fov(eps, fov, 600)
    d = random_directions(rng, 2000)
    d = d[cam.in_view(d) & (d[:, 2] < 0.999)][:300]
    # orthonormal tangent basis at each direction
    t1 = np.cross(d, [0.0, 0.0, 1.0])
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(d, t1)
    h = 1e-6

    def uv_of(dirs):
        return cam.project(dirs / np.linalg.norm(dirs, axis=1, keepdims=True))[0]

    du1 = (uv_of(d + h * t1) - uv_of(d - h * t1)) / (2 * h)
    du2 = (uv_of(d + h * t2) - uv_of(d - h * t2)) / (2 * h)
    area_ratio = np.abs(du1[:, 0] * du2[:, 1] - du1[:, 1] * du2[:, 0])  # px^2 per sr
    phi = np.arccos(d[:, 2])
    np.testing.assert_allclose(resolution(eps, cam.f, phi), area_ratio, rtol=TOL["resolution_rel"])
    np.testing.assert_allclose(cam.resolution(phi), area_ratio, rtol=TOL["resolution_rel"])


# ---------------------------------------------------------------- frames and OpenCV
@settings(max_examples=100, deadline=None)
@given(ax=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)))
def test_axis_rotation_frame_rule(ax):
    a = np.array(ax)
    if np.linalg.norm(a) < 1e-3:
        return
    R = axis_rotation(a)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(R[:, 2], a / np.linalg.norm(a), atol=1e-12)
    if abs(R[2, 2]) < 1 - 1e-9:
        assert abs(R[2, 0]) < 1e-12  # x_c horizontal
        assert R[2, 1] < 0 or abs(R[2, 2]) > 1 - 1e-6  # y_c points down the world


def test_axis_rotation_horizontal_axis_is_opencv_like():
    R = axis_rotation([0.0, 1.0, 0.0])
    np.testing.assert_allclose(R, [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-15)
    R = axis_rotation([0.0, 0.0, 5.0])  # parallel to up: U = (0, 1, 0)
    np.testing.assert_allclose(R[:, 0], [-1, 0, 0], atol=1e-15)
    with pytest.raises(InputError):
        axis_rotation([0.0, 0.0, 0.0])


def test_mei_parameters_and_inverse():
    eps = np.linspace(1.01, 10, 50)
    xi = xi_from_eccentricity(eps)
    assert np.all((xi > 0) & (xi < 1))
    np.testing.assert_allclose(eccentricity_from_xi(xi), eps, rtol=1e-12)


@pytest.mark.parametrize(("eps", "fov"), [(2.0065, 60), (1.6571, 38), (3.0, 100)])
def test_opencv_omnidir_reproduces_project(eps, fov, rng):
    cam = OmniCamera.from_fov(eps, fov, 600)
    T = cam2world_from_axis([-3.765, -0.5, 2.5], [0.163, 0.987, 0.1])
    d = random_directions(rng, 3000)
    P_cam = d[cam.in_view(d)] * rng.uniform(0.3, 20.0, (1, 1))
    P_world = P_cam @ T[:3, :3].T + T[:3, 3]
    uv, _ok = cam.project(P_cam)
    ex = cam.opencv_omnidir(T)
    img, _ = cv2.omnidir.projectPoints(
        np.ascontiguousarray(P_world.reshape(-1, 1, 3)),
        np.array(ex["rvec"]),
        np.array(ex["tvec"]),
        np.array(ex["K"]),
        ex["xi"],
        np.array(ex["D"]),
    )
    np.testing.assert_allclose(img.reshape(-1, 2), uv, atol=TOL["opencv_px"])


# ---------------------------------------------------------------- the general (Mei) camera
def mei_st():
    """Calibrated-style cameras: rectangular, off-centre, skewed, distorted, xi on both sides
    of 1 (para ~ 1, hyperbolic < 1, > 1 when fitted with distortion)."""
    return st.builds(
        lambda xi, f, aspect, skew, dc, k1, k2, p1, p2, wh: MeiCamera(
            xi=xi,
            fx=f,
            fy=f * aspect,
            skew=skew,
            cx=(wh[0] - 1) / 2 + dc[0],
            cy=(wh[1] - 1) / 2 + dc[1],
            k1=k1,
            k2=k2,
            p1=p1,
            p2=p2,
            width=wh[0],
            height=wh[1],
        ),
        st.floats(0.3, 1.6),
        st.floats(150.0, 600.0),
        st.floats(0.95, 1.05),
        st.floats(-1.0, 1.0),
        st.tuples(st.floats(-20, 20), st.floats(-20, 20)),
        st.floats(-0.3, 0.3),
        st.floats(-0.08, 0.08),
        st.floats(-2e-3, 2e-3),
        st.floats(-2e-3, 2e-3),
        st.sampled_from([(1024, 768), (1280, 1024), (640, 480)]),
    )


def calibrated(**kw):
    args = dict(
        xi=0.95, fx=300.0, fy=303.0, skew=0.4, cx=515.2, cy=380.7, k1=-0.18, k2=0.03,
        p1=6e-4, p2=-4e-4, width=1024, height=768, mask=ValidMask((512.5, 383.0), 360.0, 55.0),
    )  # fmt: skip
    args.update(kw)
    return MeiCamera(**args)


@pytest.mark.parametrize(
    ("eps", "fov", "size"), [(2.0065, 60, 600), (1.3, 40, 451), (4.0, 100, 64)]
)
def test_designed_camera_is_the_special_case_of_mei(eps, fov, size, rng):
    cam = OmniCamera.from_fov(eps, fov, size)
    mei = cam.as_mei()
    d = random_directions(rng, 20000)
    P = d * rng.uniform(0.1, 30.0, (len(d), 1))
    uv1, ok1 = cam.project(P)
    uv2, ok2 = mei.project(P)
    # flags agree except within rounding of the rim (angle test vs pixel-circle test)
    phi = np.arccos(d[:, 2])
    away = np.abs(phi - cam.phi_max) > 1e-9
    assert (ok1 == ok2)[away].all()
    both = ok1 & ok2
    assert np.abs(uv1[both] - uv2[both]).max() < TOL["roundtrip_px"]
    px = random_pixels(cam, rng, 3000) * 0.999 + 0.0005 * (size - 1)
    r1, k1 = cam.unproject(px)
    r2, k2 = mei.unproject(px)
    assert k1.all() and k2.all()
    assert np.abs(r1 - r2).max() < TOL["ray"] * 100
    Pin = P[both]
    assert np.abs(cam.project_jacobian(Pin) - mei.project_jacobian(Pin)).max() < 1e-9
    assert np.abs(cam.ray_jacobian(d[both]) - mei.ray_jacobian(d[both])).max() < 1e-12
    assert (cam.valid_mask() == mei.valid_mask()).mean() > 0.999
    assert mei.phi_max == pytest.approx(cam.phi_max, abs=1e-9)
    ex1, ex2 = cam.opencv_omnidir(np.eye(4)), mei.opencv_omnidir(np.eye(4))
    assert ex1 == ex2


@settings(max_examples=40, deadline=None)
@given(cam=mei_st(), seed=st.integers(0, 2**31))
def test_mei_pixels_round_trip_through_rays(cam, seed):
    rng = np.random.default_rng(seed)
    uv = np.stack(
        [rng.uniform(-0.5, cam.width - 0.5, 500), rng.uniform(-0.5, cam.height - 0.5, 500)], -1
    )
    rays, ok = cam.unproject(uv)
    assume(ok.sum() > 50)
    np.testing.assert_allclose(np.linalg.norm(rays[ok], axis=1), 1.0, atol=TOL["ray"] * 10)
    uv2, ok2 = cam.project(rays[ok] * rng.uniform(0.2, 40.0, (ok.sum(), 1)))
    assert ok2.all()
    np.testing.assert_allclose(uv2, uv[ok], atol=TOL["roundtrip_px"], rtol=0)


@settings(max_examples=40, deadline=None)
@given(cam=mei_st(), seed=st.integers(0, 2**31))
def test_mei_rays_round_trip_through_pixels(cam, seed):
    rng = np.random.default_rng(seed)
    d = random_directions(rng, 2000)
    uv, ok = cam.project(d * 5.0)
    assume(ok.sum() > 50)
    rays, ok2 = cam.unproject(uv[ok])
    assert ok2.all()
    np.testing.assert_allclose(rays, d[ok], atol=1e-9)


def test_mei_matches_opencv_omnidir_with_skew_and_distortion(rng):
    cam = calibrated(xi=1.2)
    T = cam2world_from_axis([0.5, -1.0, 2.0], [0.2, 1.0, -0.1])
    d = random_directions(rng, 5000)
    P_cam = d[cam.in_view(d)] * rng.uniform(0.3, 20.0, (1, 1))
    P_world = P_cam @ T[:3, :3].T + T[:3, 3]
    ex = cam.opencv_omnidir(T)
    img, _ = cv2.omnidir.projectPoints(
        np.ascontiguousarray(P_world.reshape(-1, 1, 3)),
        np.array(ex["rvec"]),
        np.array(ex["tvec"]),
        np.array(ex["K"]),
        ex["xi"],
        np.array(ex["D"]),
    )
    np.testing.assert_allclose(img.reshape(-1, 2), cam.project(P_cam)[0], atol=TOL["opencv_px"])
    assert ex["image_size"] == [1024, 768]


def test_mei_jacobians_match_central_differences(rng):
    cam = calibrated()
    d = random_directions(rng, 3000)
    P = d[cam.in_view(d)][:300] * rng.uniform(0.5, 5.0)
    J = cam.project_jacobian(P)
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd = (cam.project(P + e)[0] - cam.project(P - e)[0]) / (2 * h)
        np.testing.assert_allclose(J[:, :, k], fd, rtol=TOL["jacobian_rel"], atol=1e-4)
    uv = cam.project(P)[0]
    rays, _ = cam.unproject(uv)
    A = cam.ray_jacobian(rays)
    h = 1e-4
    inner = np.ones(len(uv), bool)
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        rp, okp = cam.unproject(uv + e)
        rm, okm = cam.unproject(uv - e)
        inner &= okp & okm
        fd = (rp - rm) / (2 * h)
        np.testing.assert_allclose(A[inner, :, k], fd[inner], rtol=TOL["jacobian_rel"], atol=1e-9)
    assert inner.mean() > 0.9


@pytest.mark.parametrize(("eps", "fov"), [(1.3, 40), (2.0065, 60), (4.0, 90)])
def test_resolution_dir_is_eq10_for_the_designed_camera(eps, fov, rng):
    cam = OmniCamera.from_fov(eps, fov, 600)
    d = random_directions(rng, 3000)
    d = d[cam.in_view(d)]
    phi = np.arccos(np.clip(d[:, 2], -1, 1))
    np.testing.assert_allclose(
        cam.resolution_dir(d), resolution(eps, cam.f, phi), rtol=TOL["resolution_rel"]
    )
    np.testing.assert_allclose(
        cam.as_mei().resolution_dir(d), resolution(eps, cam.f, phi), rtol=TOL["resolution_rel"]
    )
    # the calibrated camera's resolution(phi) (an azimuthal mean) is eq. 10 when symmetric
    phis = np.linspace(0.05, cam.phi_max, 7)
    np.testing.assert_allclose(
        cam.as_mei().resolution(phis), cam.resolution(phis), rtol=TOL["resolution_rel"]
    )


def test_resolution_dir_of_a_calibrated_camera_is_its_area_ratio(rng):
    cam = calibrated()
    d = random_directions(rng, 4000)
    d = d[cam.in_view(d) & (np.abs(d[:, 2]) < 0.999)][:300]
    t1 = np.cross(d, [0.0, 0.0, 1.0])
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(d, t1)
    h = 1e-6

    def uv_of(dirs):
        return cam.project(dirs / np.linalg.norm(dirs, axis=1, keepdims=True))[0]

    du1 = (uv_of(d + h * t1) - uv_of(d - h * t1)) / (2 * h)
    du2 = (uv_of(d + h * t2) - uv_of(d - h * t2)) / (2 * h)
    area = np.abs(du1[:, 0] * du2[:, 1] - du1[:, 1] * du2[:, 0])
    np.testing.assert_allclose(cam.resolution_dir(d), area, rtol=TOL["resolution_rel"])


def test_mei_valid_region_mask_image_and_far_side():
    cam = calibrated(xi=1.1)
    cx, cy = cam.mask.center
    r0, R = cam.mask.dead_radius, cam.mask.radius
    uv = np.array(
        [
            [cx + r0 - 1e-3, cy],  # in the camera body's dead disc
            [cx + r0 + 1e-3, cy],  # just outside it
            [cx, cy - R + 1e-3],  # just inside the rim
            [cx, cy - R - 1e-3],  # just beyond
            [np.nan, cy],
        ]
    )
    _, ok = cam.unproject(uv)
    assert ok.tolist() == [False, True, True, False, False]
    m = cam.valid_mask()
    assert m.shape == (768, 1024)
    v, u = np.mgrid[0:768, 0:1024]
    d2 = (u - cx) ** 2 + (v - cy) ** 2
    np.testing.assert_array_equal(m, (d2 <= R**2) & (d2 >= r0**2))
    # a mirror circle cut by the frame: the image edge bounds the region
    cut = calibrated(mask=ValidMask((900.0, 383.0), 300.0))
    _, ok = cut.unproject(np.array([[1023.4, 383.0], [1023.6, 383.0]]))
    assert ok.tolist() == [True, False]
    # xi > 1: the sphere's far side (z/|P| < -1/xi) images onto the same pixels: not seen
    z = -1.0 / cam.xi
    P = np.array(
        [
            [math.sqrt(1 - (z - 1e-3) ** 2), 0, z - 1e-3],
            [math.sqrt(1 - (z + 0.05) ** 2), 0, z + 0.05],
        ]
    )
    assert cam._normalized(P)[2].tolist() == [False, True]
    assert cam.phi_min > 0 and cam.phi_max > math.pi / 2


def test_mei_radial_fold_is_outside_the_domain():
    # slope of r g(r): 1 + 3 k1 r^2; the domain ends where it falls to _FOLD_SLOPE, before the
    # fold at r^2 = 1/(3*0.5) beyond which points would image twice
    from scenes.camera.mei import _FOLD_SLOPE

    cam = MeiCamera(xi=0.0, fx=100.0, fy=100.0, cx=50.0, cy=50.0, k1=-0.5, width=101, height=101)
    r_end = math.sqrt((1 - _FOLD_SLOPE) / 1.5)
    assert r_end < math.sqrt(1 / 1.5)
    P = np.array([[r_end * 0.999, 0, 1.0], [r_end * 1.001, 0, 1.0]])
    assert cam._normalized(P)[2].tolist() == [True, False]


@pytest.mark.parametrize(
    "bad",
    [
        {"fx": -1.0},
        {"xi": -0.1},
        {"width": 1},
        {"k1": float("nan")},
        {"mask": {"center": [1, 2], "radius": 10.0, "dead_radius": 10.0}},
        {"mask": {"center": [1, 2], "radius": 0.0}},
    ],
)
def test_mei_rejects_bad_parameters(bad):
    with pytest.raises(InputError):
        calibrated(**bad)


def test_mei_dict_round_trip():
    cam = calibrated()
    d = cam.to_dict()
    assert d["model"] == "mei"
    assert MeiCamera.from_dict(d) == cam
    assert camera_from_dict(d) == cam
    assert camera_from_dict(
        {"eccentricity": 2.0, "perspective_fov_deg": 60.0, "image_size": 600}
    ) == OmniCamera.from_fov(2.0, 60.0, 600)
