"""More than two cameras (issue 20): E for N cameras, the N-camera search, design and
evaluate with N cameras."""

import itertools
import json
import math

import numpy as np
import pytest

from optimize import kernels
from optimize.coverage import error_field, rig_arrays
from optimize.design import design
from optimize.error_model import CameraArrays, point_errors, ray_terms
from optimize.general import _EvalE, candidates, sample_room, search_pairs
from optimize.multi import (
    SetObjective,
    _covering_triples,
    _pair_bits,
    all_view_errors,
    all_views_from_rays,
    all_views_from_rays_numpy,
    best_pair_errors,
    best_pair_from_rays,
    fuse_rays,
    search_cameras,
)
from scenes.room import EXAMPLES, load_room, parse_room
from tests.tolerances import TOL


def _cams(rng, n):
    pos = rng.uniform([-5, -1, 1], [5, 0, 3], (n, 3))
    ax = np.tile([0, 1.0, 0], (n, 1)) + rng.normal(0, 0.3, (n, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    eps = rng.uniform(1.4, 2.5, n)
    return CameraArrays(pos, ax, eps, np.full(n, 500.0), np.full(n, np.radians(80)))


def _points(rng, n=400):
    return rng.uniform([-5, 0.5, 0], [5, 3, 4], (n, 3))


def _worst_by_sampling(P, cams, rng, directions=40000):
    """max over sampled unit u of sum_i G_i |w_i Q_i A^-1 u|, A = sum_i w_i Q_i, with the
    inverse-variance weights w_i = 1 / G_i^2 (the definition, brute force)."""
    (dx, dy, dz), G, ok = ray_terms(P[:, 0], P[:, 1], P[:, 2], cams)
    D = np.stack([dx, dy, dz], axis=-1)
    u = rng.normal(size=(directions, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    out = np.full(len(P), np.nan)
    for p in range(len(P)):
        s = ok[:, p]
        if s.sum() < 2:
            continue
        Q = np.eye(3) - D[s, p, :, None] * D[s, p, None, :]
        Q = Q / G[s, p, None, None] ** 2
        Ai = np.linalg.inv(Q.sum(axis=0))
        out[p] = sum(
            g * np.linalg.norm(u @ (q @ Ai).T, axis=1) for g, q in zip(G[s, p], Q, strict=True)
        ).max()
    return out


# ------------------------------------------------------------------ E for N cameras
def test_best_pair_with_two_cameras_is_theorem2_bit_for_bit(rng):
    cams = _cams(rng, 2)
    P = _points(rng)
    E, win, pairs = best_pair_errors(P, cams)
    assert np.array_equal(E, point_errors(P, cams.take(0), cams.take(1)))
    assert pairs.tolist() == [[0, 1]] and set(np.unique(win)) <= {-1, 0}


def test_best_pair_takes_the_smallest_pair_and_names_it(rng):
    cams = _cams(rng, 4)
    P = _points(rng)
    E, win, pairs = best_pair_errors(P, cams)
    ref = np.array([point_errors(P, cams.take(i), cams.take(j)) for i, j in pairs])
    assert np.array_equal(E, ref.min(axis=0))
    fin = np.isfinite(E)
    assert np.array_equal(ref[win[fin], np.nonzero(fin)[0]], E[fin])


def test_all_views_with_two_cameras_equals_theorem2(rng):
    """Measured, not assumed: for two rays the worst least-squares error under any ray turn
    (out of the epipolar plane too) is the paper's planar E."""
    for _ in range(4):
        cams = _cams(rng, 2)
        P = _points(rng)
        E2 = point_errors(P, cams.take(0), cams.take(1))
        Eav, _ = all_view_errors(P, cams)
        assert np.array_equal(np.isfinite(E2), np.isfinite(Eav))
        f = np.isfinite(E2)
        np.testing.assert_allclose(Eav[f], E2[f], rtol=TOL["all_views_pair_rel"])


@pytest.mark.parametrize("n", [3, 4, 6])
def test_all_views_is_the_maximum_over_every_direction(rng, n):
    cams = _cams(rng, n)
    P = _points(rng, 150)
    Eav, _, parts = all_view_errors(P, cams, parts=True)
    Eav = parts["weighted"]
    brute = _worst_by_sampling(P, cams, rng)
    f = np.isfinite(Eav)
    assert f.sum() > 100
    # no sampled direction beats the ascent; the samples reach it to their resolution
    assert np.all(brute[f] <= Eav[f] * (1 + TOL["all_views_sphere_rel"]))
    assert np.all(brute[f] >= Eav[f] * (1 - TOL["all_views_sampling_rel"]))


def test_all_views_bounds_monte_carlo_triangulation(rng):
    """Turn every ray by its one-pixel angle (scaled down to the linear regime) in random
    directions and fuse them as evaluate does (:func:`fuse_rays`: weighted least squares,
    or the best pair where its E is lower): the error never exceeds the fused E, and the
    worst of the samples comes close to it (600 trials a point: median worst / E 0.99 on
    three seeds, the bound reached to 1e-4; 4000 gave no more)."""
    cams = _cams(rng, 3)
    P = _points(rng, 30)
    Eav, seen = all_view_errors(P, cams)
    (dx, dy, dz), G, _ = ray_terms(P[:, 0], P[:, 1], P[:, 2], cams)
    D = np.stack([dx, dy, dz], axis=-1)
    r = np.linalg.norm(P[None] - cams.position[:, None], axis=-1)
    s, trials = 1e-6, 600
    worst = np.zeros(len(P))
    for p in np.nonzero(np.isfinite(Eav) & seen.all(axis=0))[0]:
        d = D[:, p]
        e1 = np.cross(d, [0.0, 0.0, 1.0])
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(d, e1)
        t = rng.uniform(0, 2 * math.pi, (trials, 3))
        rho = s * G[:, p] / r[:, p]  # the one-pixel angle of each ray, scaled
        turn = rho[None, :, None] * (np.cos(t)[..., None] * e1 + np.sin(t)[..., None] * e2)
        dirs = d[None] + turn
        O = np.broadcast_to(cams.position[None], dirs.shape)
        X, good, _ = fuse_rays(
            cams, np.moveaxis(O, 1, 0), np.moveaxis(dirs, 1, 0), np.ones((3, trials), bool)
        )
        assert good.all()
        worst[p] = np.linalg.norm(X - P[p], axis=1).max() / s
    f = worst > 0
    assert f.sum() >= 20
    assert np.all(worst[f] <= Eav[f] * (1 + TOL["linearization_rel"]))
    assert np.median(worst[f] / Eav[f]) > 0.9


def test_all_views_kernel_matches_numpy(rng, monkeypatch):
    monkeypatch.setenv("OMNISTEREO_JIT", "1")
    if kernels.get("all_views") is None:
        pytest.skip("no compiled kernels here")
    cams = _cams(rng, 5)
    P = _points(rng, 500)
    (dx, dy, dz), G, ok = ray_terms(P[:, 0], P[:, 1], P[:, 2], cams)
    D = np.nan_to_num(np.stack([dx, dy, dz], axis=-1))
    ok[1, ::3] = False  # some cameras do not see some points
    a, b = all_views_from_rays(D, G, ok), all_views_from_rays_numpy(D, G, ok)
    assert np.array_equal(np.isfinite(a), np.isfinite(b))
    f = np.isfinite(a)
    np.testing.assert_allclose(a[f], b[f], rtol=TOL["kernel_rel"])


# ------------------------------------------------------------------ the search
def _point_room(tmp_path, rng, n_points=10):
    pts = rng.uniform([-3, 1, 0.5], [3, 3, 2.5], (n_points, 3))
    (tmp_path / "m.xyz").write_text("\n".join(" ".join(f"{x:.4f}" for x in p) for p in pts))
    return parse_room(
        {
            "camera": {"perspective_fov_deg": 60, "image_size": 600},
            "measurement": {"points": "m.xyz"},
            "placement": {"box": {"min": [-4, -0.5, 1.5], "max": [4, 0.0, 1.5]}, "step": 0.5},
            "base_dir": str(tmp_path),
        }
    )


def _exhaustive(cand, M, n, fusion):
    """min over all n-subsets of the worst fused E, straight from the error model's
    definitions (not the search's machinery)."""
    T = np.array(list(itertools.combinations(range(len(cand.position)), n)))
    arr = cand.arrays()
    if fusion == "best-pair":
        E = np.full((len(T), len(M)), np.inf)
        for a, b in itertools.combinations(range(n), 2):
            E = np.minimum(E, point_errors(M, arr.take(T[:, a]), arr.take(T[:, b])))
    else:
        (dx, dy, dz), G, ok = ray_terms(M[:, 0], M[:, 1], M[:, 2], arr)
        D = np.stack([dx, dy, dz], axis=-1)[T]  # (t, n, m, 3)
        args = (np.moveaxis(D, 1, 0), G[T].swapaxes(0, 1), ok[T].swapaxes(0, 1))
        E = np.minimum(all_views_from_rays_numpy(*args), best_pair_from_rays(*args))
    v = E.max(axis=1)
    return float(v.min()), T[int(np.argmin(v))]


def test_three_camera_search_equals_exhaustive_on_a_point_file_room(tmp_path, rng):
    room = _point_room(tmp_path, rng)
    M, C = sample_room(room)
    cand = candidates(room, M, C)
    assert 25 <= len(cand.position) <= 40
    ref, _ = _exhaustive(cand, M, 3, "best-pair")
    _, value, st = search_cameras(cand, M, 3, "best-pair", exact=True)
    assert st["method"] == "exact (pruned triples)"
    np.testing.assert_allclose(value, ref, rtol=1e-12)
    assert st["pruning_ratio"] > 0.9
    # the heuristic alone: its gap to the exact answer, measured (0 on this room)
    _, h, _ = search_cameras(cand, M, 3, "best-pair", exact=False)
    assert h / ref - 1 <= TOL["multi_heuristic_gap"]
    ref_av, _ = _exhaustive(cand, M, 3, "all-views")
    _, av, st = search_cameras(cand, M, 3, "all-views")
    assert st["method"] == "greedy + local refinement"
    # (kernel vs numpy rounding: the heuristic may sit an ulp below the exhaustive numpy value)
    assert av >= ref_av * (1 - TOL["kernel_rel"]) and av / ref_av - 1 <= TOL["multi_heuristic_gap"]


def test_exact_triple_kernels_match_numpy(tmp_path, rng, monkeypatch):
    monkeypatch.setenv("OMNISTEREO_JIT", "1")
    if kernels.get("cover_bits") is None:
        pytest.skip("no compiled kernels here")
    room = _point_room(tmp_path, rng, 70)  # two words of bits
    M, C = sample_room(room)
    cand = candidates(room, M, C)
    ev = _EvalE(cand, M)
    k = len(cand.position)
    U = 1.3 * search_cameras(cand, M, 3, exact=False)[1]
    a, fa = _pair_bits(ev, U, k, compiled=True)
    b, fb = _pair_bits(ev, U, k, compiled=False)
    assert np.array_equal(a, b) and np.array_equal(fa, fb) and a.shape[2] == 2
    ta, oa = _covering_triples(a, fa, 10_000, compiled=True)
    tb, ob = _covering_triples(b, fb, 10_000, compiled=False)
    assert len(ta) > 0 and np.array_equal(ta, tb) and oa == ob
    # every triple below U passes, every one that passes is below U
    obj = SetObjective(ev, "best-pair")
    T = np.array(list(itertools.combinations(range(k), 3)))
    assert np.array_equal(ta, T[obj(T) < U])


def test_two_cameras_are_todays_search(paper_room):
    kw = {"measurement_step": 1.5, "placement_step": 0.25}
    M, C = sample_room(paper_room, 1.5, 0.25)
    cand = candidates(paper_room, M, C)
    pair = search_pairs(cand, M)
    S, value, _ = search_cameras(cand, M, 2)
    assert sorted(S.tolist()) == sorted([pair.i, pair.j]) and value == pair.value
    a = design(paper_room, "search", **kw)
    b = design(paper_room, "search", cameras=2, fusion="best-pair", **kw)
    assert a.model_dump(exclude={"seconds", "search"}) == b.model_dump(
        exclude={"seconds", "search"}
    )
    fld = error_field(a, M)
    cams = rig_arrays(a)
    assert np.array_equal(fld.E, point_errors(M, cams.take(0), cams.take(1)))


@pytest.mark.parametrize(
    ("name", "steps"),
    [
        ("paper-room.toml", (1.0, 0.25)),
        # the fixed mirror fits only near the strip's ends: a finer strip keeps 42 placements
        ("paper-lab.toml", (0.5, 0.02)),
        ("pillared-corridor.toml", (1.0, 0.25)),
    ],
)
def test_three_cameras_never_worse_than_two_on_the_shipped_rooms(name, steps):
    """Coarser samples than shipped, for time. Measured: the paper room and the corridor
    gain (7.2 -> 5.3 and 12.4 -> 4.7 cm/px at their own sampling), the paper lab does not
    (its few feasible placements are bunched: 14.86 cm/px either way)."""
    room = load_room(EXAMPLES / name)
    M, C = sample_room(room, *steps)
    cand = candidates(room, M, C)
    two = search_pairs(cand, M).value
    S, three, st = search_cameras(cand, M, 3)
    assert len(set(S.tolist())) == 3 and three <= two
    assert st["method"] == "exact (pruned triples)"


# ------------------------------------------------------------------ the commands
def test_design_cameras_n_writes_an_n_camera_rig(tmp_path):
    from omnistereo.cli import main

    out = tmp_path / "rig.json"
    # the shipped corridor at coarser samples (for time)
    text = (EXAMPLES / "pillared-corridor.toml").read_text()
    text = text.replace("[measurement]\n", "[measurement]\nstep = 1.0\n")
    text = text.replace("[placement]\n", "[placement]\nstep = 0.25\n")
    room = tmp_path / "corridor.toml"
    room.write_text(text)
    assert (
        main(["design", str(room), "--method", "search", "--cameras", "3", "--out", str(out)]) == 0
    )
    rig = json.loads(out.read_text())
    assert [c["name"] for c in rig["cameras"]] == ["cam1", "cam2", "cam3"]
    assert rig["criterion"]["fusion"] == "best-pair"
    assert rig["search"]["method"] == "exact (pruned triples)"
    assert rig["coverage_3d"]["in_both_views"] == 1.0


def test_design_cameras_auto_picks_the_fewest_that_meet_the_budget(paper_room):
    """Every N refined on the 3D grid: the budget is held against the whole region's E_w."""
    from optimize.design import design_auto

    kw = {"measurement_step": 1.5, "placement_step": 0.25}
    e2 = design(paper_room, "search", refine=True, **kw).criterion["value"]
    e3 = design(paper_room, "search", cameras=3, **kw).criterion["value"]  # refined too
    assert e3 < e2
    rig = design_auto(paper_room, 0.5 * (e2 + e3), **kw)
    assert len(rig.cameras) == 3 and [t["cameras"] for t in rig.search["tried"]] == [2, 3]
    assert len(design_auto(paper_room, e2, **kw).cameras) == 2


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["--cameras", "1"], "--cameras must be 2..6"),
        (["--cameras", "7"], "--cameras must be 2..6"),
        (["--cameras", "three"], "--cameras must be 2..6"),
        (["--cameras", "auto"], "needs --budget-cm"),
        (["--cameras", "auto", "--budget-cm", "-1"], "needs --budget-cm > 0"),
        (["--cameras", "auto", "--budget-cm", "nan"], "needs --budget-cm > 0"),
        (["--budget-cm", "3"], "applies to --cameras auto"),
        (["--cameras", "3", "--criterion", "trace"], "--criterion applies to 2 cameras"),
        (["--cameras", "3", "--no-prune"], "applies to 2 cameras"),
        (["--cameras", "3", "--method", "bisection"], "need --method search"),
        (["--fusion", "all-views", "--method", "analytic"], "need --method search"),
    ],
)
def test_design_cameras_bad_requests_exit_2_and_write_nothing(tmp_path, capsys, args, msg):
    from omnistereo.cli import main

    out = tmp_path / "rig.json"
    argv = ["design", str(EXAMPLES / "paper-room.toml"), "--out", str(out)]
    if "--method" not in args:
        argv += ["--method", "search"]
    assert main([*argv, *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0]
    assert not out.exists()


def test_budget_no_rig_meets_is_one_line(tmp_path, capsys):
    from omnistereo.cli import main

    room = _point_room(tmp_path, np.random.default_rng(3))
    (tmp_path / "r.toml").write_text(
        '[camera]\nperspective_fov_deg = 60\nimage_size = 600\n[measurement]\npoints = "m.xyz"\n'
        "[placement]\nbox = { min = [-4, -0.6, 1.0], max = [4, 0.0, 2.0] }\nstep = 0.6\n"
    )
    del room
    argv = ["design", str(tmp_path / "r.toml"), "--method", "search", "--cameras", "auto"]
    assert main([*argv, "--budget-cm", "1e-6"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no rig of 2..6 cameras meets" in err[0]


@pytest.mark.slow
def test_evaluate_with_three_cameras_measures_the_corridor_ends(tmp_path):
    """The pillared corridor: the designed 3-camera rig measures all five boards along it,
    the 2-camera rig only the middle three (the end boards are too grazing for the far
    camera), and its worst error is larger (measured at spp 4: 0.85 cm for two, 0.39 cm for
    three; +-2 px noise: 7.9 cm and 4.7 cm; the test runs at spp 2)."""
    from omnistereo.cli import main

    room = EXAMPLES / "pillared-corridor.toml"
    boards = EXAMPLES / "pillared-corridor-boards.toml"
    reps = {}
    for n in (2, 3):
        rig = tmp_path / f"rig{n}.json"
        assert (
            main(
                ["design", str(room), "--method", "search", "--cameras", str(n), "--out", str(rig)]
            )
            == 0
        )
        out = tmp_path / f"e{n}"
        argv = ["evaluate", str(rig), "--boards", str(boards), "--out", str(out), "--spp", "2"]
        assert main([*argv, "--noise-px", "2"]) == 0
        reps[n] = json.loads((out / "report.json").read_text())
    two, three = reps[2], reps[3]
    assert len(three["cameras"]) == 3
    measured = {n: {p["board"] for p in reps[n]["points"]} for n in (2, 3)}
    assert measured[2] < measured[3] and len(measured[3]) == 5
    assert three["error_3d_m"]["max"] < two["error_3d_m"]["max"]
    p = three["points"][0]
    assert {"cameras", "pair", "measured_all_views", "error_all_views_m"} <= set(p)
    assert set(p["pair"]) <= set(p["cameras"]) and len(p["pair"]) == 2
    assert three["error_3d_all_views_m"]["n"] > 0
    assert sum(three["best_pair_counts"].values()) == len(three["points"])
    # predicted against measured: an interval around r, overall and per measured board
    ag = three["agreement"]
    assert ag["overall"]["n"] == len(three["points"])
    lo, hi = ag["overall"]["interval"]
    assert lo <= ag["overall"]["r"] <= hi
    assert set(ag["boards"]) == {p["board"] for p in three["points"]}
    assert "agreement" in (tmp_path / "e3" / "report.md").read_text()
    for page in ("report.md", "report.html"):  # both pages say it; the 2-camera ones do not
        assert "all views" in (tmp_path / "e3" / page).read_text()
        assert "all views" not in (tmp_path / "e2" / page).read_text()


def test_dataset_designs_n_cameras_from_a_room(tmp_path, capsys):
    """``rig.room`` with ``design_cameras = 3``: every sample renders the designed 3-camera
    rig; ``design_cameras`` without a room is refused (exit 2)."""
    from omnistereo.cli import main

    spec = tmp_path / "spec.toml"
    head = '[dataset]\nsamples = 1\nimage_size = 48\nspp = 2\noutputs = ["png8"]\n'
    room = EXAMPLES / "pillared-corridor.toml"
    spec.write_text(head + f'[rig]\nroom = "{room}"\ndesign_cameras = 3\n')
    out = tmp_path / "ds"
    assert main(["dataset", str(spec), "--out", str(out), "--no-progress"]) == 0
    rigs = list(out.rglob("rig.json"))
    assert len(rigs) == 1
    rig = json.loads(rigs[0].read_text())
    assert [c["name"] for c in rig["cameras"]] == ["cam1", "cam2", "cam3"]
    assert len(list(rigs[0].parent.glob("cam*.png"))) == 3
    bad = tmp_path / "bad.toml"
    bad.write_text(head + "[rig]\ndesign_cameras = 3\n")
    assert main(["dataset", str(bad), "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert "design_cameras applies to rig.room" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_refined_design_holds_its_e_w_on_the_whole_grid(paper_room):
    """The sparse design samples miss the worst points near the cameras' face (measured on
    the paper room at its own sampling: the 3-camera rig's E_w 5.33 cm/px over 180 samples
    but 16.3 over the 0.25 m grid); refined, the rig's E_w is its E_w over the grid."""
    kw = {"measurement_step": 1.5, "placement_step": 0.25}
    raw = design(paper_room, "search", cameras=3, refine=False, **kw)
    rig = design(paper_room, "search", cameras=3, **kw)
    ref = rig.search["sample_refinement"]
    assert ref["converged"] and ref["points_added"] > 0
    assert rig.coverage_3d["E_w_seen"] <= rig.criterion["value"] * (1 + 1e-9)
    assert raw.coverage_3d["E_w_seen"] > raw.criterion["value"]
    assert rig.coverage_3d["E_w_seen"] <= raw.coverage_3d["E_w_seen"]


def _sym_room():
    return parse_room(
        {
            "camera": {"perspective_fov_deg": 60, "image_size": 600},
            "measurement": {"box": {"min": [-3, 1, 0.5], "max": [3, 3, 2.5]}, "step": 1.0},
            "placement": {"box": {"min": [-4, -0.5, 1.5], "max": [4, 0.0, 1.5]}, "step": 0.5},
        }
    )


@pytest.mark.parametrize("n", [3, 4])
def test_symmetric_search_is_the_best_mirrored_set(n):
    """``--symmetric`` with N cameras: n // 2 mirror-image pairs (and a camera on the plane
    for odd n); the answer equals brute force over every such set."""
    room = _sym_room()
    M, C = sample_room(room)
    cand = candidates(room, M, C)
    from optimize.multi import search_symmetric

    S, value, st = search_symmetric(cand, M, n, "best-pair", 0.0)
    P = cand.position[S]
    mirrored = np.array([[-p[0], p[1], p[2]] for p in P])
    assert all(np.min(np.linalg.norm(P - q, axis=1)) < 1e-9 for q in mirrored)
    assert st["method"] == "exact (every symmetric set)"
    # brute force: every symmetric set, straight from the error model
    X = cand.position
    mates = [
        (i, j)
        for i in range(len(X))
        for j in range(len(X))
        if X[i][0] < 0 and np.allclose(X[j], [-X[i][0], X[i][1], X[i][2]])
    ]
    centre = [i for i in range(len(X)) if abs(X[i][0]) < 1e-9]
    arr = cand.arrays()
    best = math.inf
    for pp in itertools.combinations(mates, n // 2):
        for c in centre if n % 2 else [None]:
            T = [i for m in pp for i in m] + ([c] if c is not None else [])
            sub = arr.take(np.array(T))
            E = np.min(
                [
                    point_errors(M, sub.take(a), sub.take(b))
                    for a, b in itertools.combinations(range(n), 2)
                ],
                axis=0,
            )
            best = min(best, float(E.max()))
    np.testing.assert_allclose(value, best, rtol=1e-12)


def test_symmetric_without_a_centre_placement_is_one_line(capsys):
    from omnistereo.cli import main

    argv = ["design", str(EXAMPLES / "paper-room.toml"), "--method", "search", "--cameras", "3"]
    assert main([*argv, "--symmetric"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no symmetric set of 3 cameras" in err[0]


def test_four_cameras_greedy_with_the_coarse_start_reaches_the_optimum():
    """N = 4 on the corridor at coarse samples (more placements than the coarse start's
    subset): the heuristic's answer equals the minimum over every 4-set (enumerated with
    the incumbent as bound, which never drops the winner). Without the coarse start the
    greedy sets stayed 50 % above it (measured, 41 placements)."""
    room = load_room(EXAMPLES / "pillared-corridor.toml")
    M, C = sample_room(room, 2.0, 0.4)
    cand = candidates(room, M, C)
    k = len(cand.position)
    assert k > 45  # beyond the coarse subset (45 placements for N = 4)
    _, h, _ = search_cameras(cand, M, 4)
    obj = SetObjective(_EvalE(cand, M), "best-pair")
    best = h * (1 + 1e-12)
    for a in range(k - 3):
        rest = np.array(list(itertools.combinations(range(a + 1, k), 3)))
        i, v = obj.best(np.concatenate([np.full((len(rest), 1), a), rest], axis=1), best)
        if i >= 0:
            best = v
    assert h <= best * (1 + TOL["kernel_rel"])


def test_budget_with_fewer_placements_than_six_says_how_far_it_got(tmp_path, capsys):
    """Three feasible placements: auto tries 2 and 3 cameras, then says the budget is not met
    by 2..3 (not that 4 cameras need 4 placements)."""
    from omnistereo.cli import main

    room = tmp_path / "tiny.toml"
    room.write_text(
        "[camera]\nperspective_fov_deg = 60\nimage_size = 600\n[measurement]\n"
        "box = { min = [-1.0, 1.0, 0.0], max = [1.0, 2.0, 1.0] }\nstep = 0.5\n[placement]\n"
        "box = { min = [-1.0, -0.5, 0.5], max = [1.0, -0.5, 0.5] }\nstep = 1.0\n"
    )
    argv = ["design", str(room), "--method", "search", "--cameras", "auto", "--budget-cm"]
    assert main([*argv, "1e-6", "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no rig of 2..3 cameras meets" in err[0], err
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize("fusion", ["best-pair", "all-views"])
def test_simulate_with_three_cameras_stays_under_its_e(fusion, tmp_path):
    """``simulate`` of a 3-camera rig triangulates as the fusion says (best pair: the pair of
    smallest E, mid-point; all views: least squares) and compares with that fusion's E:
    with pixels moved by at most 0.5 sqrt(2) px (uniform +-0.5 px) every point's mean error
    stays under 0.71 E (first order), and the two rise together (correlation measured: 0.89
    best pair, 0.75 all views, 20 repetitions)."""
    from optimize.simulate import simulate_rig

    room = _sym_room()
    M, _ = sample_room(room)
    rig = design(room, "search", cameras=3, fusion=fusion)
    rep = simulate_rig(rig, M, tmp_path / "s", noise="uniform", level=0.5, reps=20, seed=3)
    assert rep["cameras"] == ["cam1", "cam2", "cam3"] and rep["fusion"] == fusion
    rows = np.loadtxt(tmp_path / "s" / "points.csv", delimiter=",", skiprows=1)
    sim, E = rows[:, 3], rows[:, 4]
    assert len(rows) == len(M)
    assert np.all(sim <= 0.5 * math.sqrt(2) * E * (1 + 1e-2))
    assert rep["correlation_E_vs_simulated"] > 0.6
