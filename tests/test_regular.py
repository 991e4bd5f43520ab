"""Sec. V: the regular case, Algorithms 1 and 2, and what the formulas say of the paper."""

import math

import numpy as np
import pytest

from optimize.design import design
from optimize.error_model import point_errors
from optimize.regular import (
    analytic_dx,
    analytic_dx_unclipped,
    bisection_dx,
    e_mid_bound,
    edge_points,
    edge_worst_error,
    normalized_cameras,
    upper_bound,
    view_of_edge,
)
from scenes.errors import InputError
from scenes.room import parse_room
from tests.tolerances import TOL

TAU = math.radians(30.0)
F = 300.0 / math.tan(TAU)


def test_sec7a_bisection_reproduces_the_paper(paper_room):
    rig = design(paper_room, "bisection")
    left, right = rig.cameras
    tol = TOL["paper_position_m"]
    assert left.position == pytest.approx((-3.765, -0.5, 2.5), abs=tol)
    assert right.position == pytest.approx((3.765, -0.5, 2.5), abs=tol)
    assert left.axis == pytest.approx((0.163, 0.987, 0.0), abs=TOL["paper_axis"])
    assert right.axis == pytest.approx((-0.163, 0.987, 0.0), abs=TOL["paper_axis"])
    assert left.eccentricity == pytest.approx(2.0065, abs=TOL["paper_eps"])
    assert right.eccentricity == left.eccentricity
    assert rig.model_extra["regular"]["D_x"] == pytest.approx(0.7530, abs=1e-4)


def test_sec7a_analytic_reproduces_the_paper(paper_room):
    rig = design(paper_room, "analytic")
    left, right = rig.cameras
    tol = TOL["paper_position_m"]
    assert left.position == pytest.approx((-3.822, -0.5, 2.5), abs=tol)
    assert right.position == pytest.approx((3.822, -0.5, 2.5), abs=tol)
    assert left.axis == pytest.approx((0.172, 0.985, 0.0), abs=TOL["paper_axis"])
    assert left.eccentricity == pytest.approx(2.0194, abs=TOL["paper_eps"])
    assert rig.model_extra["regular"]["D_x"] == pytest.approx(0.7645, abs=1e-4)


def test_eq27_axis_bisects_the_view_of_the_edge():
    for dx, dy in [(0.3, 0.1), (0.75, 0.1), (1.2, 0.5), (0.01, 0.6)]:
        a1, phim = view_of_edge(dx, dy)
        o1 = np.array([-dx, -dy])
        to_w1 = np.array([-1.0, 0.0]) - o1
        to_w2 = np.array([1.0, 0.0]) - o1
        axis = np.array([math.cos(a1), math.sin(a1)])
        ang = [math.acos(np.dot(axis, v) / np.linalg.norm(v)) for v in (to_w1, to_w2)]
        assert ang[0] == pytest.approx(phim, abs=1e-12)
        assert ang[1] == pytest.approx(phim, abs=1e-12)


@pytest.mark.parametrize("dy", [0.01, 0.1, 0.3, 0.6])
def test_eq50_upper_bound_is_where_phi_max_reaches_tau_max(dy):
    up = float(upper_bound(dy, TAU))
    _, phim = view_of_edge(up, dy)
    assert float(phim) == pytest.approx(TAU, abs=1e-12)
    # beyond it no mirror can do: every error is inf
    left, right = normalized_cameras(up * 1.01, dy, TAU, F)
    assert np.isinf(point_errors(edge_points(11), left, right)).all()


@pytest.mark.parametrize("dy", [0.001, 0.05, 0.1, 0.25, 0.45, 0.6, 1.5])
def test_theorem3_root_solves_the_cubic_and_eq61(dy):
    B = dy * dy
    roots = np.roots([1.0, B - 1.0, 2.0 - B * B, -((B + 1.0) ** 3)])  # eq. (69)
    real = roots[np.abs(roots.imag) < 1e-9].real
    assert len(real) == 1  # eq. (70): negative discriminant
    dx = float(analytic_dx_unclipped(dy))
    assert dx * dx == pytest.approx(real[0], rel=1e-9)
    # eq. (61) with case (3): dy <= dx <= sqrt(1 + dy^2)
    lhs = (dx * dx + B) / min(dy, dx)
    rhs = max(math.sqrt(1 + B), dx) * math.sqrt((dx * dx + B + 1) ** 2 - 4 * dx * dx) / (dx * dy)
    assert lhs == pytest.approx(rhs, rel=1e-9)
    assert dy <= dx <= math.sqrt(1 + B)


@pytest.mark.parametrize("dy", [0.02, 0.1, 0.3, 0.6])
def test_bisection_root_is_the_crossing_of_e_mid_and_e_bound(dy):
    dx = bisection_dx(dy, TAU, F)
    m, b = e_mid_bound(dx, dy, TAU, F)
    assert m[0] == pytest.approx(b[0], rel=1e-9)
    m, b = e_mid_bound(np.array([dx * 0.99, dx * 1.01]), dy, TAU, F)
    assert m[0] < b[0] and m[1] > b[1]


@pytest.mark.parametrize("dy", [0.02, 0.1, 0.3, 0.6])
def test_claim1_max_over_the_edge_is_at_O_or_W2(dy):
    """Claim 1 checked with the real R(phi_1) != R(phi_2), over the whole admissible D_x range."""
    dxs = np.linspace(0.02, float(upper_bound(dy, TAU)) * 0.999, 120)
    m, b = e_mid_bound(dxs, dy, TAU, F)
    dense = edge_worst_error(dxs, dy, TAU, F, n=4001)  # includes O and W2
    np.testing.assert_allclose(dense, np.maximum(m, b), rtol=TOL["claim1_rel"])


@pytest.mark.parametrize("dy", [0.1, 0.3, 0.6])
def test_bisection_equals_brute_force_minimum_for_cameras_on_the_edge(dy):
    """Claim 1 not assumed: brute-force E_w (dense edge) over a dense D_x grid on W1W2."""
    dxs = np.linspace(1e-3, 1.0, 10_000)
    Ew = edge_worst_error(dxs, dy, TAU, F, n=801)
    best = dxs[np.argmin(Ew)]
    step = dxs[1] - dxs[0]
    assert abs(best - bisection_dx(dy, TAU, F)) <= step


def test_beyond_the_edge_E_w_falls_again_toward_the_degenerate_mirror():
    """What the formulas give and the paper does not say: for D_x > 1 (cameras beyond the
    measurement width) E_mid first rises, then falls as eps diverges at eq. (50)'s bound; near
    that bound E_w dips below the bisection optimum, with eps in the hundreds (a nearly flat
    mirror, i.e. a plain perspective camera). The bisection keeps to the interior crossing."""
    dy = 0.1
    dx_star = bisection_dx(dy, TAU, F)
    up = float(upper_bound(dy, TAU))
    Ew_star = edge_worst_error(dx_star, dy, TAU, F)[0]
    near_up = np.array([up * (1 - 1e-6)])
    left, _ = normalized_cameras(near_up, dy, TAU, F)
    assert edge_worst_error(near_up, dy, TAU, F)[0] < Ew_star
    assert left.eps[0] > 100
    # but for every D_x in (0, 1] the bisection root is the best (tested above) and E_w at
    # D_x = 1 is worse than at the root
    assert edge_worst_error(1.0, dy, TAU, F)[0] > Ew_star


def test_fig12_difference_ratio_is_a_few_percent_not_under_0_4():
    """The paper's Fig. 12 claims (E_w' - E_w*) / E_w* < 0.4 %; the formulas give more."""
    dys = np.linspace(0.01, 0.6, 60)
    ratios = []
    for dy in dys:
        e_star = edge_worst_error(bisection_dx(dy, TAU, F), dy, TAU, F)[0]
        e_prime = edge_worst_error(analytic_dx(dy, TAU), dy, TAU, F)[0]
        ratios.append((e_prime - e_star) / e_star)
    ratios = np.array(ratios)
    assert np.all(ratios >= -1e-12)  # Algorithm 1 is optimal on its own criterion
    assert 0.03 < ratios.max() < 0.05  # measured: 3.81 % near D_y = 0.25
    assert ratios[0] < 0.004  # only for tiny D_y is it below 0.4 %


ROOM = {
    "camera": {"perspective_fov_deg": 60, "image_size": 600},
    "measurement": {"box": {"min": [-5, 0, 0], "max": [5, 2.5, 5]}},
    "placement": {"box": {"min": [-5, -0.5, 2.5], "max": [5, 0, 2.5]}},
}


def room_with(**changes):
    import copy

    r = copy.deepcopy(ROOM)
    for path, value in changes.items():
        sec, key = path.split("__")
        r[sec][key] = value
    return parse_room(r)


def test_placement_not_in_front_of_the_near_face_is_rejected():
    with pytest.raises(InputError, match="not in front"):
        design(room_with(placement__box={"min": [-5, -0.5, 2.5], "max": [5, 0.3, 2.5]}))
    with pytest.raises(InputError, match="not in front"):
        design(room_with(placement__box={"min": [-5, 3, 2.5], "max": [5, 4, 2.5]}))


def test_fixed_eccentricity_is_refused_by_the_regular_methods():
    with pytest.raises(InputError, match="eccentricity"):
        design(room_with(camera__eccentricity=1.6571))


def test_far_placement_uses_its_near_side_and_narrow_placement_clips_dx():
    from optimize.mirrors import MirrorLimits, MirrorSpec

    far = room_with(placement__box={"min": [-5, -10, 2.5], "max": [5, -8, 2.5]})
    with pytest.raises(InputError, match="eccentricity"):  # a nearly flat mirror (1.5e10)
        design(far)
    rig = design(far, mirrors=MirrorSpec(MirrorLimits(eps_max=1e12)))
    assert rig.cameras[0].position[1] == pytest.approx(-8.0)  # D_y = 1.6 > 0.6: nearest allowed
    rig = design(room_with(placement__box={"min": [-2, -0.5, 2.5], "max": [2, 0, 2.5]}))
    assert rig.cameras[0].position[0] == pytest.approx(-2.0)
    assert rig.model_extra["regular"]["notes"]
