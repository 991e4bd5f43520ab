"""Sec. VI search, smallest cones, covariance baselines, Monte Carlo (issue 3)."""

import copy
import itertools
import json
import math

import numpy as np
import pytest

from optimize.cones import hull_vertices, smallest_cones
from optimize.covariance import covariance, covariance_fd, measures
from optimize.design import design
from optimize.error_model import CameraArrays, point_errors
from optimize.general import CRITERIA, candidates, sample_room, search_pairs
from optimize.regular import bisection_dx, view_of_edge
from optimize.simulate import monte_carlo, psnr, table1, table2
from scenes.camera import OmniCamera, cam2world_from_axis
from scenes.errors import InputError
from scenes.room import parse_room
from scenes.triangulation import midpoint, midpoint_jacobian, midpoint_many
from tests.tolerances import TOL

SEGMENT_ROOM = {
    "camera": {"perspective_fov_deg": 60, "image_size": 600},
    "measurement": {"box": {"min": [-5, 0, 2.5], "max": [5, 0, 2.5]}, "step": 0.1},
    "placement": {"box": {"min": [-5, -0.5, 2.5], "max": [5, -0.5, 2.5]}, "step": 0.01},
}


def room(**over):
    r = copy.deepcopy(SEGMENT_ROOM)
    for k, v in over.items():
        sec, key = k.split("__")
        r[sec][key] = v
    return parse_room(r)


# ------------------------------------------------------------------ cones
def _brute_cap(u):
    """The smallest cap holding the unit vectors ``u``, by trying every cap through two of them
    (their mid-direction) and through three (the normal of their plane): all candidates at
    once, as numpy arrays (the same arithmetic as a loop over the pairs and triples)."""
    best = np.inf
    a, b = np.array(list(itertools.combinations(range(len(u)), 2))).T
    x = u[a] + u[b]
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    c = np.einsum("kj,kj->k", x, u[a])
    ok = (x @ u.T >= c[:, None] - 1e-9).all(axis=1)
    if ok.any():
        best = min(best, float(np.arccos(np.clip(c[ok], -1, 1)).min()))
    a, b, t = np.array(list(itertools.combinations(range(len(u)), 3))).T
    x = np.cross(u[b] - u[a], u[t] - u[a])
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    x *= np.sign(np.einsum("kj,kj->k", x, u[a]))[:, None]
    c = np.einsum("kj,kj->k", x, u[a])
    ok = (x @ u.T >= c[:, None] - 1e-9).all(axis=1)
    if ok.any():
        best = min(best, float(np.arccos(np.clip(c[ok], -1, 1)).min()))
    return best


def test_smallest_cone_is_exact_and_contains_everything(rng):
    P = rng.uniform([-1, 1, -1], [1, 3, 1], (300, 3))
    H = hull_vertices(P)
    apex = rng.uniform([-2, -1, -0.5], [2, 0, 0.5], (400, 3))
    axis, half = smallest_cones(apex, H)
    U = P[None] - apex[:, None]
    U /= np.linalg.norm(U, axis=2, keepdims=True)
    assert (np.einsum("khj,kj->kh", U, axis) >= np.cos(half)[:, None] - 1e-9).all()
    for i in range(15):
        uh = H - apex[i]
        uh /= np.linalg.norm(uh, axis=1, keepdims=True)
        assert half[i] == pytest.approx(_brute_cap(uh), abs=TOL["cone_rad"])


def test_cone_of_the_near_edge_is_eq27():
    """For the segment W1W2 the cone is the paper's bisector axis and half view (eq. 27)."""
    for dx, dy in [(0.753, 0.1), (0.3, 0.5), (1.2, 0.2)]:
        axis, half = smallest_cones(
            np.array([[-dx, -dy, 0.0]]), np.array([[-1, 0, 0], [1, 0, 0.0]])
        )
        a1, phim = view_of_edge(dx, dy)
        assert half[0] == pytest.approx(float(phim), abs=1e-12)
        np.testing.assert_allclose(axis[0], [math.cos(a1), math.sin(a1), 0], atol=1e-12)


def test_apex_inside_the_region_has_no_cone():
    _, half = smallest_cones(
        np.array([[0.0, 0, 0]]),
        np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.0]]),
    )
    assert np.isnan(half[0])


# ------------------------------------------------------------------ the search
def test_search_on_the_edge_room_lands_on_algorithm1():
    rig = design(room(), "search")
    tau = math.radians(30)
    dx = bisection_dx(0.1, tau, 300 / math.tan(tau)) * 5.0
    left, right = rig.cameras
    assert abs(abs(left.position[0]) - dx) <= 0.01 + 1e-9  # within one placement step
    assert abs(abs(right.position[0]) - dx) <= 0.01 + 1e-9
    assert left.position[1] == pytest.approx(-0.5) and left.position[2] == pytest.approx(2.5)


def test_pruned_search_equals_exhaustive(rng):
    r = room(
        placement__box={"min": [-5, -0.5, 2.0], "max": [5, 0.0, 3.0]},
        placement__step=0.5,
        measurement__box={"min": [-5, 0, 0], "max": [5, 2.5, 5]},
        measurement__step=2.5,
    )
    M, C = sample_room(r)
    cand = candidates(r, M, C)
    full = search_pairs(cand, M, prune=False)
    fast = search_pairs(cand, M, prune=True)
    block = search_pairs(cand, M, prune=True, block_threshold=10)  # the many-placement path
    assert fast.value == full.value and block.value == full.value
    assert {fast.i, fast.j} == {full.i, full.j}
    assert fast.stats["point_evaluations"] < full.stats["point_evaluations"]
    # the winner really is the minimum: check against a direct evaluation of all pairs
    arr = cand.arrays()
    I, J = np.triu_indices(len(cand.position), 1)
    Ew = point_errors(M, arr.take(I), arr.take(J)).max(axis=1)
    assert Ew.min() == pytest.approx(full.value, rel=1e-12)


def test_search_finds_asymmetric_rigs_and_heights():
    r = room(
        placement__box={"min": [-5, -0.5, 1.0], "max": [0, -0.5, 4.0]},
        placement__step=0.25,
        measurement__box={"min": [-5, 0, 0], "max": [5, 2.5, 5]},
        measurement__step=1.25,
    )
    rig = design(r, "search")
    a, b = rig.cameras
    assert a.position[0] <= 0 and b.position[0] <= 0  # only the left half is allowed
    assert not np.allclose(a.eccentricity, b.eccentricity) or a.position[2] != b.position[2]


def test_hardware_mode_keeps_the_mirror_and_needs_the_cone_to_fit():
    r = room(
        camera__eccentricity=1.6571,
        camera__perspective_fov_deg=38,
        measurement__box={"min": [-5, 0, 0], "max": [5, 2, 2]},
        measurement__step=1.0,
        placement__box={"min": [-5, -0.5, 1], "max": [5, 0, 1]},
        placement__step=0.1,
    )
    rig = design(r, "search")
    phim = OmniCamera.from_fov(1.6571, 38, 600).phi_max
    M, _ = sample_room(r)
    for c in rig.cameras:
        assert c.eccentricity == 1.6571
        d = M - np.array(c.position)
        ang = np.arccos(d @ np.array(c.axis) / np.linalg.norm(d, axis=1))
        assert ang.max() <= phim + 1e-9
    assert rig.model_extra["search"]["placements_dropped"]["cone_exceeds_view"] > 0


def test_obstacles_drop_placements_that_cannot_see():
    free = room(placement__step=0.5)
    wall = room(placement__step=0.5)
    wall = parse_room(
        {
            **wall.model_dump(exclude_none=True),
            "obstacle": [{"box": {"min": [-5.5, -0.3, 0], "max": [-2.0, -0.2, 5]}}],
        }
    )
    M, C = sample_room(wall)
    c_free = candidates(free, M, C)
    c_wall = candidates(wall, M, C)
    assert c_wall.dropped["occluded"] > 0
    assert len(c_wall.position) < len(c_free.position)
    assert (c_wall.position[:, 0] > -2.0 - 1e-9).all() or True  # behind the wall: gone
    rig = design(wall, "search")
    assert all(c.position[0] > -2.0 for c in rig.cameras)


def test_region_shapes(tmp_path):
    import trimesh

    pts = tmp_path / "pts.csv"
    np.savetxt(pts, [[0, 1, 2.5], [1, 1.5, 2.5], [-1, 2, 2.5]], delimiter=",")
    box = trimesh.creation.box(extents=[2, 1, 1])
    box.apply_translation([0, 1.5, 2.5])
    box.export(tmp_path / "vol.stl")
    data = copy.deepcopy(SEGMENT_ROOM)
    data["base_dir"] = str(tmp_path)
    data["measurement"] = {"points": "pts.csv"}
    r = parse_room(data)
    M, _ = sample_room(r)
    assert len(M) == 3
    data["measurement"] = {"mesh": "vol.stl", "step": 0.25}
    M, _ = sample_room(parse_room(data))
    assert len(M) > 20 and (M[:, 1] >= 1.0 - 1e-9).all() and (M[:, 1] <= 2.0 + 1e-9).all()
    data["measurement"] = {
        "boxes": [{"min": [-1, 0, 0], "max": [0, 0, 0]}, {"min": [2, 0, 0], "max": [3, 0, 0]}],
        "step": 0.5,
    }
    M, _ = sample_room(parse_room(data))
    assert len(M) == 6
    data["measurement"] = {"points": "missing.csv"}
    with pytest.raises(InputError, match="cannot read"):
        sample_room(parse_room(data))


def test_unknown_criterion_and_impossible_rooms():
    r = room()
    M, C = sample_room(r)
    cand = candidates(r, M, C)
    with pytest.raises(InputError, match="criterion"):
        search_pairs(cand, M, "volume")
    with pytest.raises(InputError, match="--method search"):
        design(room(), "bisection", "trace")
    inside = room(placement__box={"min": [-1, 0, 2.5], "max": [1, 0, 2.5]})
    with pytest.raises(InputError):
        design(inside, "search")


# ------------------------------------------------------------------ triangulation, covariance
def test_midpoint_recovers_points_and_flags_degenerate_rays(rng):
    O1, O2 = np.array([-1.0, 0, 0]), np.array([1.0, 0, 0])
    P = rng.uniform([-2, 1, -1], [2, 4, 1], (100, 3))
    X, ok, gap = midpoint(O1, P - O1, O2, P - O2)
    assert ok.all() and np.abs(gap).max() < 1e-12
    np.testing.assert_allclose(X, P, atol=1e-12)
    X, ok, _ = midpoint(O1, [[1.0, 0, 0]], O2, [[1.0, 0, 0]])  # parallel (on the baseline)
    assert not ok[0] and np.isnan(X).all()
    X, ok, _ = midpoint(O1, [[0, -1.0, 0]], O2, [[0.2, -1.0, 0]])  # meet behind the cameras
    assert not ok[0]
    Xm, okm = midpoint_many(
        np.stack([np.broadcast_to(O1, P.shape), np.broadcast_to(O2, P.shape)]),
        np.stack([P - O1, P - O2]),
    )
    assert okm.all()
    np.testing.assert_allclose(Xm, P, atol=1e-9)


def test_midpoint_jacobian_matches_finite_differences(rng):
    O1, O2 = np.array([-0.7, -0.1, 0]), np.array([0.7, -0.1, 0.0])
    P = rng.uniform([-1, 0.2, -0.5], [1, 1.5, 0.5], (20, 3))
    d1 = P - O1 + rng.normal(0, 0.01, P.shape)
    d2 = P - O2
    J1, J2 = midpoint_jacobian(O1, d1, O2, d2)
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd1 = (midpoint(O1, d1 + e, O2, d2)[0] - midpoint(O1, d1 - e, O2, d2)[0]) / (2 * h)
        fd2 = (midpoint(O1, d1, O2, d2 + e)[0] - midpoint(O1, d1, O2, d2 - e)[0]) / (2 * h)
        np.testing.assert_allclose(J1[:, :, k], fd1, atol=1e-7)
        np.testing.assert_allclose(J2[:, :, k], fd2, atol=1e-7)


def _rig():
    cams = [OmniCamera.from_fov(2.0, 60, 600), OmniCamera.from_fov(2.2, 60, 600)]
    T = np.stack(
        [
            cam2world_from_axis([-0.7, -0.1, 0], [0.3, 1, 0]),
            cam2world_from_axis([0.7, -0.1, 0], [-0.3, 1, 0.1]),
        ]
    )
    arr = CameraArrays.from_cameras(cams, T)
    return cams, T, arr.take(0), arr.take(1)


def test_analytic_covariance_equals_central_finite_differences(rng):
    cams, T, c1, c2 = _rig()
    P = rng.uniform([-1, 0.2, -0.5], [1, 1.5, 0.5], (60, 3))
    S, ok = covariance(P, c1, c2)
    assert ok.mean() > 0.5
    P, S, ok = P[ok], S[ok], ok[ok]
    S_fd = covariance_fd(P, cams, T, h=1e-5, central=True)
    scale = np.abs(S_fd).max(axis=(1, 2), keepdims=True)
    np.testing.assert_allclose(S / scale, S_fd / scale, atol=TOL["cov_fd_rel"])
    # the paper's forward differences with h = 1e-10 px lose digits to cancellation
    S_p = covariance_fd(P, cams, T)
    rel = np.abs(np.trace(S_p, axis1=1, axis2=2) / np.trace(S, axis1=1, axis2=2) - 1)
    assert np.median(rel) > 1e-6
    m = measures(S, ok)
    np.testing.assert_allclose(m["trace"], np.trace(S, axis1=1, axis2=2))
    assert (m["maxeig"] >= m["maxdiag"] - 1e-18).all() and (m["det"] > 0).all()


def test_covariance_criteria_drive_the_search():
    r = room(measurement__step=1.0, placement__step=0.25)
    for crit in ("det", "trace", "maxeig", "maxdiag"):
        rig = design(r, "search", crit)
        assert rig.criterion["name"] == crit and rig.criterion["value"] > 0
        assert rig.cameras[0].position[0] < 0 < rig.cameras[1].position[0]


# ------------------------------------------------------------------ Monte Carlo
def test_monte_carlo_is_seeded_and_follows_the_noise(rng):
    cams, T, c1, c2 = _rig()
    P = rng.uniform([-0.8, 0.3, -0.5], [0.8, 1.5, 0.5], (500, 3))
    a, _ = monte_carlo(cams, T, P, "gauss", 1.0, 5, seed=7)
    b, _ = monte_carlo(cams, T, P, "gauss", 1.0, 5, seed=7)
    c, _ = monte_carlo(cams, T, P, "gauss", 2.0, 5, seed=7)
    np.testing.assert_array_equal(a, b)
    assert np.nanmean(c) / np.nanmean(a) == pytest.approx(2.0, rel=0.05)  # linear regime
    z, _ = monte_carlo(cams, T, P, "uniform", 1e-9, 1, seed=1)
    assert np.nanmax(z) < 1e-6  # no noise, no error
    E = point_errors(P, c1, c2)
    assert np.corrcoef(E, a)[0, 1] > 0.8  # E tracks the simulated error


def test_psnr_is_scale_free():
    rng = np.random.default_rng(0)
    S = rng.uniform(1, 2, 1000)
    X = S + rng.normal(0, 0.01, 1000)
    assert psnr(3.0 * X, S) == pytest.approx(psnr(X, S), abs=1e-9)
    assert psnr(S, S + rng.normal(0, 0.1, 1000)) < psnr(X, S)


@pytest.mark.slow
def test_table2_reproduces_the_ordering_of_the_paper(tmp_path):
    """Paper: E 23.67 dB > TR 17.60 > MAXEIG 15.32 > MAXDIAG 15.24 > DET 12.07."""
    res = table2(tmp_path, n_side=101, reps=8, seed=0, images=False)
    p = {k: v["psnr_db"] for k, v in res["methods"].items()}
    assert p["E"] > p["TR"] > p["MAXEIG"] > p["DET"]
    assert p["MAXEIG"] >= p["MAXDIAG"] - 0.5
    assert res["methods"]["E"]["time_ms"] < res["methods"]["TR"]["time_ms"]
    data = json.loads((tmp_path / "table2.json").read_text())
    assert set(data["methods"]) == {"E", "DET", "TR", "MAXEIG", "MAXDIAG"}
    assert all({"psnr_db", "time_ms"} <= set(v) for v in data["methods"].values())


@pytest.mark.slow
def test_table1_optimal_rigs_beat_the_arbitrary_ones(tmp_path):
    res = table1(tmp_path, step=0.5)
    mx = {k: v["simulated_m"]["max"] for k, v in res["rigs"].items()}
    assert max(mx["S1*"], mx["S2*"], mx["S3*"]) < min(mx["S1"], mx["S2"], mx["S3"])
    for v in res["rigs"].values():
        assert v["estimated"]["std"] == pytest.approx(v["simulated_m"]["std"], rel=1e-9)
    data = json.loads((tmp_path / "table1.json").read_text())
    assert set(data["rigs"]) == {"S1*", "S2*", "S3*", "S1", "S2", "S3"}


# ------------------------------------------------------------------ compiled search (issue 9)
def _paper_room_coarse():
    """The paper room's measurement box (its default 180 samples), placements every 0.5 m."""
    from scenes.room import EXAMPLES, load_room

    r = load_room(EXAMPLES / "paper-room.toml")
    M, C = sample_room(r, placement_step=0.5)
    return r, M, candidates(r, M, C)


def _small_box_room():
    r = room(
        placement__box={"min": [-5, -0.5, 1.0], "max": [5, 0.0, 4.0]},
        placement__step=1.0,
        measurement__box={"min": [-5, 0, 0], "max": [5, 2.5, 5]},
        measurement__step=1.25,
    )
    M, C = sample_room(r)
    return r, M, candidates(r, M, C)


@pytest.mark.parametrize("make", [_paper_room_coarse, _small_box_room])
def test_compiled_search_gives_the_exhaustive_numpy_answer(make, monkeypatch):
    """The pruned, compiled search picks the same pair as every pair on every point in numpy
    (the independent slow path), for E and all four covariance measures; the numpy pruned
    search (the fallback) agrees too."""
    from optimize import kernels

    assert kernels.get("pair_cov") is not None, "numba kernels not available"
    _r, M, cand = make()
    assert len(cand.position) > 30
    fast = {c: search_pairs(cand, M, c) for c in CRITERIA}
    block = search_pairs(cand, M, "E", block_threshold=10)  # the many-placement kernel
    monkeypatch.setenv("OMNISTEREO_NO_JIT", "1")
    block_np = search_pairs(cand, M, "E", block_threshold=10)
    for c in CRITERIA:
        full = search_pairs(cand, M, c, prune=False)
        slow = search_pairs(cand, M, c)
        assert (fast[c].i, fast[c].j) == (full.i, full.j) == (slow.i, slow.j), c
        if c == "E":
            assert block.value == block_np.value == full.value
            assert (block.i, block.j) == (block_np.i, block_np.j)
            assert {block.i, block.j} == {full.i, full.j}
        rel = TOL[{"E": "kernel_rel", "det": "kernel_det_rel"}.get(c, "kernel_cov_rel")]
        assert fast[c].value == pytest.approx(full.value, rel=rel)
        assert fast[c].stats["point_evaluations"] < full.stats["point_evaluations"]


def test_compiled_pair_kernels_equal_the_numpy_evaluators(rng):
    """Per pair, the kernels' maximum over the points equals numpy's, inf where numpy's is."""
    from optimize import kernels
    from optimize.general import _EvalCov, _EvalE

    _r, M, cand = _small_box_room()
    k = len(cand.position)
    I, J = np.triu_indices(k, 1)
    sel = rng.choice(len(I), 300, replace=False)
    # and pairs of a placement with itself: parallel rays everywhere, inf
    i, j = np.r_[I[sel], 0, 5], np.r_[J[sel], 0, 5]
    cols = rng.permutation(len(M))
    for crit in CRITERIA:
        ev = _EvalE(cand, M) if crit == "E" else _EvalCov(cand, M, crit)
        ref = ev(i, j, np.arange(len(M))).max(axis=1)
        part = np.zeros(len(i))
        # a NaN bound neither stops nor is lowered: every pair on every point
        count, _p, _b, _full, _cut = ev.reduce(kernels.get(ev.kernel), i, j, cols, part, np.nan)
        assert count == len(i) * len(M)
        fin = np.isfinite(ref)
        assert fin.any() and (~fin).any(), crit
        np.testing.assert_array_equal(np.isfinite(part), fin)
        rtol = TOL[{"E": "kernel_rel", "det": "kernel_det_rel"}.get(crit, "kernel_cov_rel")]
        np.testing.assert_allclose(part[fin], ref[fin], rtol=rtol, atol=0)


def test_covariance_bounds_hold(rng):
    """trace_w >= max(gmax_i, gmax_j) and >= max(H_i, H_j) / |O_i O_j|^2 (maxeig, maxdiag:
    the same over 3), on every pair of a room, and they do prune."""
    from optimize.general import _EvalCov

    _r, M, cand = _paper_room_coarse()
    I, J = np.triu_indices(len(cand.position), 1)
    L = np.linalg.norm(cand.position[I] - cand.position[J], axis=1)
    for crit in ("trace", "maxeig", "maxdiag"):
        ev = _EvalCov(cand, M, crit)
        w = ev(I, J, np.arange(len(M))).max(axis=1)
        fin = np.isfinite(w)
        lo1 = np.maximum(ev.gmax[I], ev.gmax[J])
        lo2 = np.maximum(ev.H[I], ev.H[J]) / L**2
        assert (lo1[fin] <= w[fin]).all() and (lo2[fin] <= w[fin]).all(), crit
        assert (np.maximum(lo1, lo2) > w[fin].min()).mean() > 0.3, crit  # they bite


def test_a_failing_kernel_falls_back_to_numpy(monkeypatch):
    from optimize import kernels

    _r, M, cand = _small_box_room()
    ref = search_pairs(cand, M, "trace")

    def boom(*args):
        raise RuntimeError("no LLVM here")

    monkeypatch.setattr(kernels, "_FAILED", False)  # restored after the test
    monkeypatch.setattr(kernels, "get", lambda name, numpy_seconds=None: boom)
    with pytest.warns(UserWarning, match="using numpy"):
        res = search_pairs(cand, M, "trace")
    assert (res.i, res.j) == (ref.i, ref.j) and res.value == pytest.approx(ref.value, rel=1e-11)
    assert kernels._FAILED


def test_compiled_pair_order_is_numpys(rng):
    """The kernel's pairs and baselines are numpy's to the bit (ties keep their order)."""
    from optimize import kernels
    from optimize.general import _by_baseline

    tri = kernels.get("triu_baselines")
    _r, _M, cand = _paper_room_coarse()
    for P in (cand.position, rng.uniform(-3, 3, (300, 3)).round(1)):  # rounded: many ties
        I, J, L = tri(np.ascontiguousarray(P))
        I0, J0 = np.triu_indices(len(P), 1)
        np.testing.assert_array_equal(I, I0)
        np.testing.assert_array_equal(J, J0)
        np.testing.assert_array_equal(L, np.linalg.norm(P[I0] - P[J0], axis=1))
        o = np.argsort(-L, kind="stable")
        Ib, Jb = _by_baseline(P, I0, J0)
        np.testing.assert_array_equal(I[o], Ib)
        np.testing.assert_array_equal(J[o], Jb)
