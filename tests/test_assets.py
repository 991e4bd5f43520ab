"""Furnished rooms: the procedural asset library (same seed, same bytes; hands on the grips),
realistic textures, furniture and people placed without overlaps and without hiding the
boards, and exact labels in a furnished, lit scene (corners and depth against ray casts, the
person in the instance mask)."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from omnistereo.dataset.scene import CAMERA_CLEARANCE, scene_of_sample, visibility
from omnistereo.dataset.spec import MIXED_ID, parse_spec
from render import world
from scenes import assets
from tests.tolerances import TOL

SPEC = """
[dataset]
samples = 4
seed = 3
image_size = {size}
spp = 2
outputs = ["png8", "depth", "instance"]
[rig]
cameras = 2
height = [1.2, 1.5]
[scene]
size = [[5.0, 6.0], [5.0, 6.0], [2.8, 3.0]]
style = "indoor"
furniture = [{furniture}, {furniture}]
people = {people}
[scene.boards]
rows = 5
cols = 6
square = 0.1
distance = [1.4, 1.8]
holder = {holder}
[lighting]
mode = "{mode}"
"""


def _spec(size=64, furniture=8, people=1, holder=1.0, mode="emitter"):
    text = SPEC.format(size=size, furniture=furniture, people=people, holder=holder, mode=mode)
    return parse_spec(tomllib.loads(text), "spec")


def _mesh_bytes(a: assets.Asset) -> bytes:
    return b"".join(p.vertices.tobytes() + np.asarray(p.faces).tobytes() for p in a.parts)


def test_assets_same_seed_same_bytes_and_hands_on_the_grips():
    for kind in assets.FURNITURE_KINDS:
        a = assets.build(kind, np.random.default_rng(7))
        b = assets.build(kind, np.random.default_rng(7))
        c = assets.build(kind, np.random.default_rng(8))
        assert _mesh_bytes(a) == _mesh_bytes(b) and _mesh_bytes(a) != _mesh_bytes(c), kind
        assert [p.look for p in a.parts] == [p.look for p in b.parts]
        lo, hi = a.bounds()
        assert np.all(np.isfinite(lo)) and np.all(hi - lo > 0.01), kind
        assert all(len(p.faces) and p.faces.max() < len(p.vertices) for p in a.parts), kind
        if a.mount != "ceiling":
            assert abs(lo[2]) < 1e-9 or a.kind == "whiteboard", kind  # stands on the floor
    st = assets.board_stand(np.random.default_rng(1), 1.2)  # a tripod up to a board's edge
    lo, hi = st.bounds()
    assert 0 <= lo[2] < 0.011 and abs(hi[2] - 1.2) < 0.006 and np.all(hi[:2] - lo[:2] > 0.3)
    # a person holding a board 0.35 m in front at its side edges, 1.3 m high
    n, up = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    grips = [((-s * 0.35, 0.35, 1.3), up, (-s, 0.0, 0.0), n) for s in (1, -1)]
    grips = [(np.array(g), u, np.array(o), m) for g, u, o, m in grips]
    p = assets.person(np.random.default_rng(2), 1.75, grips)
    q = assets.person(np.random.default_rng(2), 1.75, grips)
    assert p is not None and _mesh_bytes(p) == _mesh_bytes(q)
    hands = next(x for x in p.parts if x.name == "hands").vertices
    for g, *_ in grips:  # each hand round its grip point
        assert np.linalg.norm(hands - g, axis=1).min() < 0.03
    assert abs(p.bounds()[1][2] - 1.75) < 0.06 and abs(p.bounds()[0][2]) < 1e-9
    far = [(g + np.array([0, 1.5, 0]), u, o, m) for g, u, o, m in grips]
    assert assets.person(np.random.default_rng(2), 1.75, far) is None  # out of reach


def test_realistic_textures_low_saturation_with_detail():
    for kind in world.REAL_TEXTURES:
        t = world.make_texture(kind, np.random.default_rng(1), size=128).astype(float)
        t = t ** (1 / 2.2)  # as seen (gamma-encoded)
        sat = (t.max(axis=2) - t.min(axis=2)) / np.maximum(t.max(axis=2), 1e-6)
        assert np.median(sat) < 0.5, kind
        y = t.mean(axis=2)
        fine = np.abs(np.diff(y, axis=1)).mean() / y.mean()
        assert fine > 0.002, f"{kind}: no micro-detail"
        wrap = np.abs(y[:, 0] - y[:, -1]).mean() / y.mean()  # tiles: no seam
        assert wrap < 3 * fine + 1e-6, kind


def _points(p: world.Prop) -> np.ndarray:
    V, F = p.vertices, np.asarray(p.faces)
    return np.concatenate([V, V[F].mean(axis=1)])


@pytest.fixture(scope="module")
def furnished():
    spec = _spec()
    return spec, scene_of_sample(spec, 0)


def test_furnished_scene_seeded_no_overlaps_boards_still_seen(furnished):
    from scipy.spatial import cKDTree

    spec, sc = furnished
    again, sb = scene_of_sample(spec, 0), scene_of_sample(_spec(furniture=0, people=0, holder=0), 0)
    assert [p.vertices.tobytes() for p in sc["props"]] == [
        p.vertices.tobytes() for p in again["props"]
    ]
    kinds = {p.kind for p in sc["props"]}
    assert "person" in kinds and len(kinds) >= 3, kinds
    assert any(p.name.startswith("holder_") for p in sc["props"])
    lo, hi = sc["room"]
    assert [b.center for b in sc["boards"]] == [b.center for b in sb["boards"]]
    vis = visibility(sc["rig"], sc["boards"], sc["props"], sc["hardware"])
    vis0 = visibility(sb["rig"], sb["boards"], sb["props"], sb["hardware"])
    for cam in vis:  # the same corners seen as in the empty room
        for b in vis[cam]:
            assert vis0[cam][b][1].any()
            assert np.array_equal(vis[cam][b][1], vis0[cam][b][1]), (cam, b)
    pts = [_points(p) for p in sc["props"]]
    for k, P in enumerate(pts):
        assert np.all(P[:, :2] > lo[:2]) and np.all(P <= hi), sc["props"][k].name
        for e in sc["rig"].cameras:
            assert np.linalg.norm(P - e.position, axis=1).min() >= CAMERA_CLEARANCE
        for j in range(k):  # surfaces apart: no two pieces overlap
            d, _ = cKDTree(pts[j]).query(P)
            assert d.min() > 0.01, (sc["props"][k].name, sc["props"][j].name)


@pytest.mark.slow
def test_furnished_sample_labels_exact_person_in_instance_mask(furnished):
    """Furnished, with a holder: labelled corners lie on their board in the instance image at
    the depth the AOV reports; the holder is in the instance mask and its pixels' depth is
    the ray cast to its mesh; every asset's path-traced BSDF loads."""
    import mitsuba as mi

    from omnistereo.dataset.sample import make_sample

    spec, sc = furnished
    files = make_sample(spec, 0)
    L = json.loads(files["labels.json"])
    holder = next(o for o in L["objects"] if o["name"].startswith("holder_"))
    assert holder["kind"] == "person" and {q["name"] for q in holder["parts"]} >= {"hands"}
    mesh = next(p for p in sc["props"] if p.name == holder["name"]).trimesh()
    person_px = 0
    for e in sc["rig"].cameras:
        inst = _png(files[f"{e.name}_instance.png"])
        dep = _exr(files[f"{e.name}_depth.exr"])
        O = np.asarray(e.position, dtype=float)
        for k, t in enumerate(L["targets"]):
            obs = L["observations"][e.name][t["name"]]
            ok = np.array([q is not None for q in obs])
            uv = np.array([q for q in obs if q is not None])
            px = np.rint(uv).astype(int)
            got = inst[px[:, 1], px[:, 0]]
            assert np.all(got[got != MIXED_ID] == k + 1)
            r = np.linalg.norm(np.asarray(t["corners_world"])[ok] - O, axis=1)
            rel = np.abs(dep[px[:, 1], px[:, 0]] - r) / r
            assert np.median(rel) < TOL["dataset_depth_rel"]
        v, u = np.nonzero(inst == holder["instance_id"])
        if not len(v):
            continue
        O_, d, _ = e.rays(np.stack([u, v], 1).astype(float))
        loc, idx, _ = mesh.ray.intersects_location(
            np.broadcast_to(O_, d.shape), d, multiple_hits=False
        )
        t_hit = np.full(len(d), np.nan)
        t_hit[idx] = np.einsum("ij,ij->i", loc - O_, d[idx])
        rel = np.abs(dep[v, u] - t_hit) / t_hit
        assert np.isfinite(t_hit).mean() > 0.8  # the pixel centres' rays hit the person
        assert np.nanmedian(rel) < TOL["dataset_depth_rel"]
        person_px += len(v)
    assert person_px > 0, "the holder is in no camera's instance mask"
    shapes = world.prop_shapes(sc["props"], "path")  # every look's BSDF, as path mode loads it
    assert len(shapes) > len(sc["props"]) and all(isinstance(m, mi.Mesh) for m in shapes.values())


def _png(data: bytes) -> np.ndarray:
    import cv2

    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)


def _exr(data: bytes) -> np.ndarray:
    from omnistereo.dataset.loader import read_exr

    a = np.asarray(read_exr(data), dtype=np.float64)
    return a[..., 0] if a.ndim == 3 else a


def test_asset_occlusion_agrees_with_trimesh():
    """Assets' props occlude by the vectorized segment-triangle test; it gives what
    trimesh's ray casting gives on random segments through a shelf and a chair."""
    from render.assets import asset_prop
    from scenes.occlusion import mesh_blocked

    rng = np.random.default_rng(4)
    for kind in ("shelf", "chair"):
        p = asset_prop(assets.build(kind, rng), kind, 1)
        O = np.array([0.1, 2.0, 1.0])
        P = rng.uniform([-1.5, -1.0, 0.0], [1.5, 1.5, 1.6], (300, 3))
        got = world.hidden_by_props(O, P, [p])
        assert np.array_equal(got, mesh_blocked(p.trimesh(), O, P)), kind
        assert 0 < got.sum() < len(P), kind


@pytest.mark.parametrize(
    "table, fragment",
    [
        ('[scene]\nstyle = "indoor"\ntextures = ["noise"]', "textures applies"),
        ('[scene]\nfurniture_kinds = ["desk"]', "furniture_kinds applies"),
        ('[scene]\nfurniture_kinds = ["sofa"]', "furniture_kinds"),
        ("[scene]\nfurniture = [3, 100]", "furniture must be <= 64"),
        ("[scene]\npeople = -1", "people"),
        ("[scene.boards]\nholder = 1.5", "holder"),
        ('[scene.boards]\nstand = "yes"', "stand"),
    ],
)
def test_scene_keys_refused_in_one_line(table, fragment):
    from scenes.errors import InputError

    with pytest.raises(InputError, match=fragment) as e:
        parse_spec(tomllib.loads(f"[dataset]\nsamples = 1\n{table}\n"), "spec")
    assert "\n" not in str(e.value)


def test_defaults_keep_the_spec_hash():
    """The new keys at their defaults leave a spec's hash (and so its samples) as it was."""
    from omnistereo.dataset.spec import spec_hash

    plain = parse_spec(tomllib.loads("[dataset]\nsamples = 1\n"), "spec")
    explicit = parse_spec(
        tomllib.loads(
            '[dataset]\nsamples = 1\n[scene]\nstyle = "random"\nfurniture = 0\npeople = 0\n'
            "[scene.boards]\nholder = 0.0\nstand = 0.0\n"
        ),
        "spec",
    )
    assert spec_hash(plain) == spec_hash(explicit)
    assert "furniture" not in json.dumps(_spec_dict(plain))


def _spec_dict(spec):
    from omnistereo.dataset.spec import spec_dict

    return spec_dict(spec)
