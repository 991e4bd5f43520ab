import math

import cv2
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from scenes.camera import (
    OmniCamera,
    axis_rotation,
    cam2world_from_axis,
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
