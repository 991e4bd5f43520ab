"""Weighted all-views fusion, mirror limits and catalogues, the spread tie-break, the
marginal gain of ``--cameras auto`` and evaluate's agreement numbers."""

import itertools
import math

import numpy as np
import pytest

from omnistereo.pipeline import agreement
from optimize.design import _marginal, design
from optimize.error_model import CameraArrays, point_errors, ray_terms
from optimize.general import candidates, sample_room
from optimize.mirrors import (
    MirrorLimits,
    MirrorSpec,
    c_per_rim,
    limit_eps,
    load_catalogue,
)
from optimize.multi import (
    SetObjective,
    all_view_errors,
    all_views_from_rays_numpy,
    best_pair_errors,
    fuse_rays,
    search_cameras,
    view_rays,
)
from scenes.camera import OmniCamera
from scenes.errors import InputError
from scenes.room import EXAMPLES, load_room, parse_room
from tests.tolerances import TOL

CATALOGUE = EXAMPLES / "mirrors.toml"
#: every shipped room, with a placement step that leaves a few dozen feasible placements
ROOMS = [("paper-room.toml", 0.5), ("paper-lab.toml", None), ("pillared-corridor.toml", 0.5)]


def _cams(rng, n):
    pos = rng.uniform([-5, -1, 1], [5, 0, 3], (n, 3))
    ax = np.tile([0, 1.0, 0], (n, 1)) + rng.normal(0, 0.3, (n, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    eps = rng.uniform(1.4, 2.5, n)
    return CameraArrays(pos, ax, eps, np.full(n, 500.0), np.full(n, np.radians(80)))


def _points(rng, n=300):
    return rng.uniform([-5, 0.5, 0], [5, 3, 4], (n, 3))


def _mc_worst(cams, P, rng, trials=300, s=1e-6):
    """Largest error of :func:`fuse_rays` over random one-pixel ray turns (scaled by ``s``
    into the linear regime), per point, in units of E (one batch of points x trials)."""
    (dx, dy, dz), G, ok = ray_terms(P[:, 0], P[:, 1], P[:, 2], cams)
    keep = np.nonzero(ok.all(axis=0))[0]
    D = np.stack([dx, dy, dz], axis=-1)[:, keep]  # (N, p, 3)
    r = np.linalg.norm(P[None, keep] - cams.position[:, None], axis=-1)
    N, n = D.shape[:2]
    e1 = np.cross(D, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(D, e1)
    t = rng.uniform(0, 2 * math.pi, (N, n, trials))
    rho = (s * G[:, keep] / r)[..., None, None]
    dirs = D[:, :, None] + rho * (
        np.cos(t)[..., None] * e1[:, :, None] + np.sin(t)[..., None] * e2[:, :, None]
    )
    O = np.broadcast_to(cams.position[:, None, None], dirs.shape)
    X, good, _ = fuse_rays(
        cams, O.reshape(N, -1, 3), dirs.reshape(N, -1, 3), np.ones((N, n * trials), bool)
    )
    err = np.linalg.norm(X - np.repeat(P[keep], trials, axis=0), axis=1) / s
    err = np.where(good, err, 0.0).reshape(n, trials).max(axis=1)
    worst = np.full(len(P), np.nan)
    worst[keep] = err
    return worst


# ------------------------------------------------------------------ weighted fusion
def test_two_camera_fusion_is_the_papers_e(rng):
    """Two rays: the weighted least-squares point is the mid-point and its E Theorem 2's."""
    for _ in range(2):
        cams = _cams(rng, 2)
        P = _points(rng)
        E2 = point_errors(P, cams.take(0), cams.take(1))
        E, _, parts = all_view_errors(P, cams, parts=True)
        f = np.isfinite(E2)
        assert np.array_equal(f, np.isfinite(E))
        np.testing.assert_allclose(E[f], E2[f], rtol=TOL["all_views_pair_rel"])
        np.testing.assert_allclose(parts["weighted"][f], E2[f], rtol=TOL["all_views_pair_rel"])


@pytest.mark.slow
@pytest.mark.parametrize("n", [3, 5])
def test_fused_e_is_at_most_the_best_pair_and_bounds_monte_carlo(rng, n, monkeypatch):
    """Random rigs: the fused E never exceeds the best pair's, and the estimator evaluate
    runs never errs beyond it (first order), reaching close to it."""
    monkeypatch.setenv("OMNISTEREO_JIT", "1")
    cams = _cams(rng, n)
    P = _points(rng, 20)
    E, _ = all_view_errors(P, cams)
    bp = best_pair_errors(P, cams)[0]
    f = np.isfinite(bp)
    assert np.all(E[f] <= bp[f])
    worst = _mc_worst(cams, P, rng)
    g = np.isfinite(worst)
    assert g.sum() >= 10
    assert np.all(worst[g] <= E[g] * (1 + TOL["linearization_rel"]))
    assert np.median(worst[g] / E[g]) > 0.85


def test_weighting_stops_a_far_ray_pulling_the_point(rng):
    """Two near cameras and one far one (its G many times theirs): the unweighted
    least-squares point lets the far ray pull it, the inverse-variance weighted one does
    not (measured here: lower E at every point)."""
    pos = np.array([[-1.0, 0.0, 1.5], [1.0, 0.0, 1.5], [0.0, -25.0, 1.5]])
    ax = np.array([[0, 1.0, 0]] * 3)
    cams = CameraArrays(pos, ax, np.full(3, 2.0), np.full(3, 500.0), np.full(3, np.radians(80)))
    P = rng.uniform([-1, 1, 1], [1, 2, 2], (200, 3))
    D, G, seen = view_rays(P, cams)
    assert seen.all()
    w = all_views_from_rays_numpy(D, G, seen, weighted=True)
    u = all_views_from_rays_numpy(D, G, seen, weighted=False)
    assert np.all(w < u)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "step"), ROOMS)
def test_fused_rig_is_no_worse_than_its_best_pair_on_shipped_rooms(name, step, rng, monkeypatch):
    """Each shipped room, three spread feasible placements: the fused E_w is at most the
    best pair's, and the estimator's Monte Carlo error stays under the fused E."""
    monkeypatch.setenv("OMNISTEREO_JIT", "1")
    room = load_room(EXAMPLES / name)
    M, C = sample_room(room, measurement_step=1.0, placement_step=step)
    cand = candidates(room, M, C)
    from optimize.multi import spread

    sel = spread(cand.position, 3)
    cams = cand.arrays(sel)
    E, _ = all_view_errors(M, cams)
    bp = best_pair_errors(M, cams)[0]
    assert np.isfinite(bp).all()
    assert E.max() <= bp.max()
    P = M[rng.choice(len(M), size=min(8, len(M)), replace=False)]
    worst = _mc_worst(cams, P, rng, trials=200)
    Ep = all_view_errors(P, cams)[0]
    g = np.isfinite(worst)
    assert np.all(worst[g] <= Ep[g] * (1 + TOL["linearization_rel"]))


# ------------------------------------------------------------------ mirrors
def test_catalogue_mirrors_are_consistent_with_the_camera_model():
    cat = load_catalogue(CATALOGUE)
    assert len(cat) >= 4
    for m in cat:
        cam = OmniCamera(m.eccentricity, m.tau_max, 600, m.rim_radius)
        np.testing.assert_allclose(cam.c, m.c, rtol=1e-9)
        np.testing.assert_allclose(cam.phi_max, m.phi_max, rtol=1e-12)


def test_catalogue_errors_are_one_line(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text('[[mirror]]\nname = "x"\neccentricity = 0.5\nrim_radius = 0.03\nc = 0.03\n')
    with pytest.raises(InputError, match="eccentricity"):
        load_catalogue(p)
    p.write_text('[[mirror]]\nname = "x"\neccentricity = 2.0\nrim_radius = 0.03\nc = 0.03\nz = 1\n')
    with pytest.raises(InputError, match="z"):
        load_catalogue(p)


def test_limits_lower_eps_and_drop_what_cannot_be_made():
    tau = math.radians(30)
    lim = MirrorLimits(eps_max=3.0, rim_min=0.01, rim_max=0.05, two_c_min=0.02, two_c_max=0.08)
    eps_view = np.array([2.0, 5.0, 330.0, 1.1])
    eps, rim, reason = limit_eps(eps_view, tau, 0.03, lim)
    assert eps[0] == 2.0 and rim[0] == 0.03
    assert eps[1] <= 3.0 and eps[2] <= 3.0  # lowered (a wider view holds the cone too)
    assert reason[3] != ""  # below what a 60 deg pinhole can use
    ok = reason == ""
    two_c = 2 * c_per_rim(eps[ok], tau) * rim[ok]
    assert np.all((two_c >= lim.two_c_min * (1 - 1e-9)) & (two_c <= lim.two_c_max * (1 + 1e-9)))
    assert np.all((rim[ok] >= lim.rim_min) & (rim[ok] <= lim.rim_max))


def _small_room(tmp_path, rng):
    pts = rng.uniform([-2, 1, 0.5], [2, 3, 2.0], (8, 3))
    (tmp_path / "m.xyz").write_text("\n".join(" ".join(f"{x:.4f}" for x in p) for p in pts))
    return parse_room(
        {
            "camera": {"perspective_fov_deg": 60, "image_size": 600},
            "measurement": {"points": "m.xyz"},
            "placement": {"box": {"min": [-3, -0.5, 1.5], "max": [3, 0.0, 1.5]}, "step": 1.0},
            "base_dir": str(tmp_path),
        }
    )


def _brute(room, M, C, cat, n):
    """min over every n placements and every mirror of each (straight from Theorem 2)."""
    from optimize.cones import hull_vertices, smallest_cones

    axis, half = smallest_cones(C, hull_vertices(M))
    best = np.inf
    opts = [
        [(p, m) for m in cat if np.isfinite(half[p]) and half[p] <= m.phi_max]
        for p in range(len(C))
    ]
    flat = [o for ops in opts for o in ops]
    for combo in itertools.combinations(flat, n):
        if len({p for p, _ in combo}) < n:
            continue
        arrs = [
            CameraArrays(
                C[p],
                axis[p],
                np.float64(m.eccentricity),
                np.float64(300 / math.tan(m.tau_max)),
                np.float64(m.phi_max),
            )
            for p, m in combo
        ]
        E = np.full(len(M), np.inf)
        for a, b in itertools.combinations(range(n), 2):
            E = np.minimum(E, point_errors(M, arrs[a], arrs[b]))
        best = min(best, float(E.max()))
    return best


def test_catalogue_search_equals_brute_force_on_a_small_room(tmp_path, rng):
    room = _small_room(tmp_path, rng)
    M, C = sample_room(room)
    cat = load_catalogue(CATALOGUE)[1:4]
    spec = MirrorSpec(catalogue=tuple(cat))
    cand = candidates(room, M, C, spec)
    assert cand.mirror is not None and len(cand.position) > len(C)
    ref2 = _brute(room, M, C, cat, 2)
    rig = design(room, "search", mirrors=spec)
    np.testing.assert_allclose(rig.criterion["value"], ref2, rtol=1e-12)
    assert rig.criterion["free_value"] <= rig.criterion["value"]
    assert {c.eccentricity for c in rig.cameras} <= {m.eccentricity for m in cat}
    ref3 = _brute(room, M, C, cat, 3)
    _, v3, st = search_cameras(cand, M, 3, "best-pair", exact=True)
    assert st["method"] == "exact (pruned triples)"
    np.testing.assert_allclose(v3, ref3, rtol=1e-12)


def test_regular_methods_refuse_designs_outside_the_limits_and_take_catalogues():
    room = load_room(EXAMPLES / "paper-room.toml")
    with pytest.raises(InputError, match="eccentricity"):
        design(room, "bisection", mirrors=MirrorSpec(MirrorLimits(eps_max=1.5)))
    cat = load_catalogue(CATALOGUE)
    rig = design(room, "analytic", mirrors=MirrorSpec(catalogue=tuple(cat)))
    names = rig.criterion["mirrors"]
    assert len(names) == 2 and set(names) <= {m.name for m in cat}
    assert rig.criterion["value"] >= rig.criterion["free_value"]


# ------------------------------------------------------------------ spread, marginal gain
def test_three_cameras_are_spread_among_sets_of_equal_value():
    """The worst point is fixed by one pair, so many third cameras tie: the search returns
    a set no single tying swap spreads further (its closest two cameras farthest apart),
    at the same value."""
    from optimize.general import _EvalE
    from optimize.multi import _min_gap

    room = _small_room_like()
    M, C = sample_room(room)
    cand = candidates(room, M, C)
    S, v, _ = search_cameras(cand, M, 3, "best-pair", exact=False)
    obj = SetObjective(_EvalE(cand, M), "best-pair")
    assert obj(S[None])[0] == v
    ties, gap = 0, _min_gap(cand.position, S[None])[0]
    for p in range(3):
        trial = np.repeat(S[None], len(cand.position), axis=0)
        trial[:, p] = np.arange(len(cand.position))
        eq = obj(trial) == v
        ties += int(eq.sum()) - 1
        assert _min_gap(cand.position, trial[eq]).max() <= gap
    assert ties > 0  # the case this is about


def _small_room_like():
    return parse_room(
        {
            "camera": {"perspective_fov_deg": 60, "image_size": 600},
            "measurement": {"box": {"min": [-3, 1, 0], "max": [3, 3, 2]}, "step": 1.0},
            "placement": {"box": {"min": [-4, -0.5, 2.0], "max": [4, 0.0, 2.0]}, "step": 0.5},
        }
    )


def test_marginal_gain_rows():
    rows = []
    for n, v in ((2, 0.10), (3, 0.08), (4, 0.0799)):
        rows.append(_marginal(rows, n, v))
    assert "gain_m" not in rows[0]
    assert rows[1]["gain_m"] == pytest.approx(0.02) and rows[1]["pays"]
    assert rows[2]["gain_rel"] == pytest.approx(0.0001 / 0.08) and not rows[2]["pays"]


# ------------------------------------------------------------------ agreement
def test_agreement_interval_and_reasons(rng):
    E = rng.uniform(0.01, 0.05, 200)
    err = E * rng.uniform(0.2, 0.4, 200)
    a = agreement(E, err, seed=1)
    assert not a["weak"] and a["interval"][0] <= a["r"] <= a["interval"][1]
    assert a["interval"][0] > 0.5
    flat = np.full(50, 0.02) * (1 + rng.uniform(-0.01, 0.01, 50))
    w = agreement(flat, rng.uniform(0.001, 0.005, 50), seed=1)
    assert w["weak"] and any("varies less" in r for r in w["reasons"])
    assert agreement(E[:2], err[:2])["weak"]


def test_design_cli_takes_a_catalogue_and_limits(tmp_path, capsys):
    from omnistereo.cli import main

    room = str(EXAMPLES / "paper-room.toml")
    out = tmp_path / "rig.json"
    argv = ["design", room, "--method", "bisection", "--mirrors", str(CATALOGUE)]
    assert main([*argv, "--out", str(out)]) == 0
    assert "catalogue mirrors (" in capsys.readouterr().out
    import json

    crit = json.loads(out.read_text())["criterion"]
    assert crit["value"] >= crit["free_value"] and len(crit["mirrors"]) == 2
    bad = tmp_path / "bad.toml"
    bad.write_text("[[mirror]]\nname = 'x'\n")
    for extra in (["--mirrors", str(bad)], ["--eps-range", "3", "2"], ["--eps-range", "1", "1.5"]):
        assert main(["design", room, "--method", "bisection", *extra]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error" in err
