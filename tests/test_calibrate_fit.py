"""calibrate.fit: the analytic block Jacobian against finite differences, the block LM against
MINPACK's (scipy) on the same problem, the pose-only fit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from calibrate import fit as F
from tests.tolerances import TOL

INTR = dict(xi=1.3, fx=316.0, fy=317.5, cx=363.0, cy=223.0, k1=-0.1, k2=0.01, p1=1e-3, p2=2e-3)


def _problem(model, n_v=8, seed=0, noise=0.3):
    rng = np.random.default_rng(seed)
    obj = F.board_points(7, 11, 0.03)
    rv = rng.normal(0.0, 0.8, (n_v, 3))
    rv[0] = 0.0  # the small-angle branch of the left Jacobian
    rv[1] = [0.0, 0.0, 1e-10]
    t = rng.normal(0.0, 0.1, (n_v, 3)) + np.array([0.0, 0.0, 0.35])
    poses = np.concatenate([rv, t], 1)
    p = np.concatenate([F.params_of(INTR, model), poses.ravel()])
    intr = F.intrinsics_of(p, model)
    P = F.board_points_in_cameras(poses, obj)
    obs = F.project_points(P, intr) + rng.normal(0.0, noise, (len(P), 2))
    obs[[5, 100]] = np.nan  # corners left out
    return obj, obs, p


@pytest.mark.parametrize("model", F.MODELS)
def test_analytic_jacobian_matches_finite_differences(model):
    obj, obs, p = _problem(model)
    f0 = F._residuals(p, obj, obs, model)
    n_i = len(F.PARAMS[model])
    n_v = (len(p) - n_i) // 6
    rows = np.repeat(np.arange(n_v), len(f0) // n_v)
    Ji, D = F._jacobian_blocks(p, obj, obs, model, f0)
    Ja = F._dense(Ji, D, rows, len(p))

    def central(c):
        h = 1e-6 * max(1.0, abs(p[c]))
        q1, q2 = p.copy(), p.copy()
        q1[c] += h
        q2[c] -= h
        return (F._residuals(q1, obj, obs, model) - F._residuals(q2, obj, obs, model)) / (2 * h)

    Jc = np.stack([central(c) for c in range(len(p))], 1)
    scale = np.abs(Jc).max(axis=0) + 1.0
    assert np.max(np.abs(Ja - Jc) / scale) < TOL["jacobian_rel"]
    assert not Ja[np.isnan(obs).ravel()].any()  # rows left out have no slope


@pytest.mark.parametrize("model", ["ideal", "mei-radtan"])
def test_block_lm_reaches_minpacks_optimum(model):
    """The block LM (:func:`calibrate.fit._adjust`) from a perturbed start lands where scipy's
    MINPACK LM does on the same residuals (same cost, same parameters within noise)."""
    obj, obs, p_true = _problem(model, n_v=5, seed=3)
    rng = np.random.default_rng(4)
    p0 = p_true.copy()
    n_i = len(F.PARAMS[model])
    p0[:n_i] *= 1.0 + rng.normal(0.0, 0.01, n_i)
    p0[n_i:] += rng.normal(0.0, 0.01, len(p0) - n_i)
    n_v = (len(p0) - n_i) // 6
    ours = F._adjust(obj, np.split(obs, n_v), p0, model)
    rows = np.repeat(np.arange(n_v), 2 * len(obj))

    def jac(q, *args):
        return F._dense(*F._jacobian_blocks(q, *args), rows, len(q))

    ref = least_squares(
        F._residuals, p0, jac=jac, args=(obj, obs, model), method="lm", x_scale="jac",
        xtol=1e-12, ftol=1e-12,
    )  # fmt: skip
    assert ours.cost <= ref.cost * (1 + 1e-9)
    # the parameters agree far inside their noise (sigma from the covariance)
    std, _, _ = F._uncertainty(ours, model, 2 * int(np.isfinite(obs[:, 0]).sum()))
    for k, name in enumerate(F.PARAMS[model]):
        assert abs(ours.x[k] - ref.x[k]) < 1e-3 * std[name]


def test_pose_only_fit():
    """:func:`calibrate.fit._pose_rms`: from a rough pose, the rms of the noise-free corners
    is ~0, of noisy ones about the noise."""
    obj, _obs, p = _problem("mei-radtan", n_v=2, noise=0.0)
    intr = F.intrinsics_of(p, "mei-radtan")
    q = p[9:15]
    uv = F.project_points(F.board_points_in_cameras(q, obj), intr)
    rough = q + np.array([0.02, -0.02, 0.01, 0.005, -0.005, 0.01])
    assert F._pose_rms(intr, uv, obj, rough) < 1e-3
    noisy = uv + np.random.default_rng(5).normal(0.0, 0.3, uv.shape)
    assert 0.2 < F._pose_rms(intr, noisy, obj, rough) < 0.4


def test_covariance_from_blocks_equals_the_dense_pseudo_inverse():
    """:func:`calibrate.fit._uncertainty` from the block LM's normal equations (Schur
    complement) gives the intrinsics' sigma of ``sigma^2 (J^T J)^+`` from the dense J."""
    from types import SimpleNamespace

    model = "mei-radtan"
    obj, obs, p = _problem(model, n_v=6, seed=7)
    n_v = 6
    sol = F._adjust(obj, np.split(obs, n_v), p, model)
    m = 2 * int(np.isfinite(obs[:, 0]).sum())
    a, _, _ = F._uncertainty(sol, model, m)
    b, _, _ = F._uncertainty(SimpleNamespace(jac=sol.jac, fun=sol.fun, x=sol.x), model, m)
    for k in F.PARAMS[model]:
        # equal to rounding: J^T J of mei-radtan is ill-conditioned (xi - k1), 1e-5 relative
        assert abs(a[k] - b[k]) <= 2e-5 * b[k]


def test_board_polarity_measured_on_the_boards():
    """:func:`calibrate.corners.board_polarity`: +1 on boards drawn in the convention, -1 on
    the same images with the squares' colours swapped (what MiniOmni's board is to ours);
    placing a part goes by it (:func:`calibrate.intrinsics.place_grid`)."""
    import math

    from calibrate.corners import board_polarity
    from calibrate.synth import corners_truth, render_views, ring_poses
    from scenes.camera import MeiCamera, ValidMask

    cam = MeiCamera(
        xi=1.0, fx=100.0, fy=100.0, cx=159.5, cy=119.5, k1=0.0, k2=0.0, p1=0.0, p2=0.0,
        width=320, height=240, mask=ValidMask((159.5, 119.5), 118.0, 15.0),
    )  # fmt: skip
    rows, cols, sq = 5, 7, 0.06  # rows + cols even: the grid cannot tell the colours
    poses = ring_poses(3, math.radians(50), math.radians(60), 0.6, seed=2)
    imgs = render_views(cam, poses, rows, cols, sq, ss=1, seed=2)
    uv = corners_truth(cam, poses, rows, cols, sq)
    ok = [k for k in range(3) if np.isfinite(uv[k]).all()]
    assert ok
    grays = [imgs[k] if imgs[k].ndim == 2 else imgs[k][..., 0] for k in ok]
    assert board_polarity(grays, [uv[k] for k in ok], rows, cols) == 1.0
    assert board_polarity([255 - g for g in grays], [uv[k] for k in ok], rows, cols) == -1.0


def _ideal_problem(noise, k1=0.0, seed=3, n_v=8):
    """Corners of a camera without distortion (or with ``k1``), noisy: (obj, obs list, p of
    the ideal model at the truth)."""
    intr = dict(INTR, xi=0.84, fx=352.0, fy=352.0, k1=k1, k2=0.0, p1=0.0, p2=0.0)
    rng = np.random.default_rng(seed)
    obj = F.board_points(7, 10, 0.08)
    rv = rng.normal(0.0, 0.5, (n_v, 3))
    t = rng.normal(0.0, 0.25, (n_v, 3)) + np.array([0.0, 0.0, 0.9])
    poses = np.concatenate([rv, t], 1)
    obs = F.project_points(F.board_points_in_cameras(poses, obj), intr)
    obs = obs + rng.normal(0.0, noise, obs.shape)
    return obj, np.split(obs, n_v), np.concatenate([F.params_of(intr, "ideal"), poses.ravel()])


def test_nested_fit_never_ends_above_its_submodel():
    """A mei-radtan fit stopped along the xi - k1 valley (as a pipeline's fit can stall
    there) ends above the ideal model it contains; the nested fits start each model from its
    submodel's optimum, so mei <= ideal and mei-radtan <= mei in cost, and the stalled fit is
    replaced."""
    obj, obs, p = _ideal_problem(0.01)
    start = np.concatenate([F.params_of(dict(INTR, xi=0.95, fx=330.0, fy=331.0, cx=300.0,
                                             cy=301.0, k1=0.05, k2=0.0, p1=0.0, p2=0.0),
                                        "mei-radtan"), p[4:]])  # fmt: skip
    stalled = F._adjust(obj, obs, start, "mei-radtan", max_iter=3)
    fits = F.nested_fits(stalled, obj, obs, "mei-radtan")
    assert list(fits) == ["ideal", "mei", "mei-radtan"]
    assert stalled.cost > fits["ideal"].cost  # the case to be fixed
    assert fits["mei"].cost <= fits["ideal"].cost
    assert fits["mei-radtan"].cost <= fits["mei"].cost


@pytest.mark.parametrize(("k1", "want"), [(0.0, "ideal"), (-0.2, "mei")])
def test_auto_keeps_the_simplest_model_that_predicts_held_out_views(k1, want):
    """No distortion: ideal (the distortion terms do not predict held-out views better);
    k1 = -0.2: mei, its held-out gain far above the practical floor. The held-out error
    (linearized leave-one-view-out) is at least the fit's own."""
    obj, obs, p = _ideal_problem(0.02, k1=k1)
    x0 = np.concatenate([F.params_of(F.intrinsics_of(p, "ideal"), "mei-radtan"), p[4:]])
    sol = F._adjust(obj, obs, x0, "mei-radtan")
    fits = F.nested_fits(sol, obj, obs, "mei-radtan")
    model, info = F.select_model(fits, obj, obs)
    assert model == want and info["chosen"] == want
    for v in info["models"].values():
        assert v["held_out_rms_px"] >= v["rms_px"]


def test_xi_traded_with_k1_is_reported_not_determined():
    """mei on boards that let xi and k1 trade (correlation > 0.99): xi, eps, f and k1 have
    no value and no sigma in CALIB.json, the console says NOT DETERMINED; the camera keeps
    its xi (the projection is determined). The ideal model (no k1) determines xi."""
    from calibrate.result import _result
    from omnistereo.commands.calibrate import summary

    obj, obs, p = _problem("mei")
    obs = np.split(obs, 8)
    dets = dict(enumerate(obs))
    names = [f"v{k}" for k in range(8)]
    for model, nd in (("mei", True), ("ideal", False)):
        x = p if model == "mei" else np.concatenate([F.params_of(INTR, "ideal"), p[7:]])
        sol = F._adjust(obj, obs, x, model)
        cal = _result(sol, list(range(8)), dets, obj, model, (720, 480), None, [], names)
        d = cal.to_dict()
        text = "\n".join(summary(cal))
        if nd:
            assert set(d["not_determined"]["params"]) == {"xi", "eccentricity", "f", "k1"}
            assert d["xi"] is None and d["std"]["xi"] is None and d["std"]["k1"] is None
            assert d["camera"]["xi"] == pytest.approx(sol.x[0])
            assert "xi = NOT DETERMINED" in text and "+- " + f"{0:.5f}" not in text
        else:
            assert d["not_determined"] is None and d["xi"] == pytest.approx(sol.x[0])
            assert "NOT DETERMINED" not in text and d["std"]["xi"] > 0
