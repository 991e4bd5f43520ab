"""Render performance contracts that are not timings: kernel reuse across poses, the mirror
mesh built once, trimesh kept off the import path, the sampler's determinism.

(Timings are in ``benchmarks/bench_render.py``; tests assert counts and bytes only.)
"""

import subprocess
import sys

import numpy as np
import pytest

from render.engine import render_camera
from render.variants import choose_variant
from scenes.rig import parse_rig
from scenes.targets import Checkerboard
from tests.jitcount import jit_kernels, jit_launches

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def variant():
    return choose_variant(None, "analytic")


def camera(x=0.0, yaw=0.0, eps=2.0, size=120):
    entry = {
        "name": "c",
        "position": [x, 0.0, 1.0],
        "axis": [float(np.sin(yaw)), float(np.cos(yaw)), 0.0],
        "eccentricity": eps,
        "perspective_fov_deg": 60,
        "image_size": size,
    }
    return parse_rig({"cameras": [entry]}).cameras[0]


BOARD = [Checkerboard("b", 7, 10, 0.05, (0.0, 1.0, 1.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0))]


def test_new_poses_and_mirrors_reuse_the_compiled_kernel(variant):
    """eps, f, rotation and origin are opaque: a new pose or eccentricity launches only
    kernels already compiled for the first pose (same hashes), so nothing compiles again."""
    first = jit_kernels(lambda: render_camera(camera(), BOARD, spp=4, seed=1))
    first |= jit_kernels(lambda: render_camera(camera(), BOARD, spp=4, seed=2))
    assert first
    for cam in (camera(0.3, 0.1), camera(-0.2, -0.15, eps=2.4), camera(0.1, 0.0, eps=1.6)):
        again = jit_kernels(lambda cam=cam: render_camera(cam, BOARD, spp=4, seed=2))
        assert again <= first, (again - first, [len(h) for h in (first, again)])


def test_kernel_counts_include_what_the_parallel_loader_launches(variant):
    """Plugins ``mi.load_dict`` sets up on the thread pool are counted too: 40 emitting
    rectangles loaded in parallel launch as many kernels as loaded one by one (without
    this, the history held 2 to 80 of the 80, depending on which thread ran each task)."""
    import mitsuba as mi

    d = {"type": "scene"}
    for i in range(40):
        t = mi.ScalarTransform4f().translate([float(i), 0.0, 0.0])
        d[f"r{i}"] = {"type": "rectangle", "to_world": t, "emitter": {"type": "area"}}
    serial = jit_launches(lambda: mi.load_dict(d, parallel=False))
    assert len(serial) >= 40  # each emitter computes its shape's area
    for _ in range(5):
        assert len(jit_launches(lambda: mi.load_dict(d, parallel=True))) == len(serial)


def test_kernel_reuse_leaves_images_unchanged(variant):
    """Pose A rendered after other poses (reused kernel, new parameter values) gives the same
    bytes as pose A rendered first in a fresh process."""
    code = (
        "import numpy as np, sys\n"
        "from render.variants import choose_variant\n"
        "from render.engine import render_camera\n"
        "from tests.test_render_perf import camera, BOARD\n"
        "choose_variant(None, 'analytic')\n"
        "sys.stdout.buffer.write(render_camera(camera(0.3, 0.1), BOARD, spp=4, seed=1)"
        ".image.tobytes())\n"
    )
    fresh = subprocess.run([sys.executable, "-c", code], capture_output=True, check=True).stdout
    for cam in (camera(), camera(-0.2, -0.15, eps=2.4)):
        render_camera(cam, BOARD, spp=4, seed=1)
    reused = render_camera(camera(0.3, 0.1), BOARD, spp=4, seed=1).image
    assert reused.tobytes() == fresh


def test_mirror_mesh_is_built_once_per_camera(variant):
    from render import scene as scn

    scn._cached_mirror.cache_clear()
    for x, yaw in ((0.0, 0.0), (0.4, 0.2), (-1.0, -0.1)):
        render_camera(camera(x, yaw), BOARD, mode="mesh", spp=1, seed=0)
    info = scn._cached_mirror.cache_info()
    assert (info.misses, info.hits) == (1, 2)  # the camera frame makes every pose the same
    render_camera(camera(eps=2.5), BOARD, mode="mesh", spp=1, seed=0)
    assert scn._cached_mirror.cache_info().misses == 2  # a new mirror is a new mesh


def test_mesh_buffers_match_the_mirror_surface():
    """Vertices on the hyperboloid, normals unit and facing the pinhole, faces wound so."""
    from render.scene import mirror_buffers

    cam = camera().camera()
    V, F, N = mirror_buffers(cam, ring_px=4.0)
    a, b, c = cam.a, cam.b, cam.c
    lhs = (V[:, 2] - c) ** 2 / a**2 - (V[:, 0] ** 2 + V[:, 1] ** 2) / b**2
    np.testing.assert_allclose(lhs, 1.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(N, axis=1), 1.0, atol=1e-12)
    to_pinhole = np.array([0.0, 0.0, 2 * c]) - V
    assert (np.einsum("ij,ij->i", N, to_pinhole) > 0).all()
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert (np.einsum("ij,ij->i", fn, N[F].mean(axis=1)) > 0).all()
    assert F.max() == len(V) - 1 and F.dtype == np.uint32


def test_trimesh_is_not_imported_by_the_cli_or_the_render_path():
    code = (
        "import sys\n"
        "import omnistereo.cli, render.engine, render.scene\n"
        "print('trimesh' in sys.modules)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "False"


def test_emission_chain_gives_the_path_integrators_bytes(variant):
    """The self-lit integrator is a shortcut, not an approximation: same bytes as ``path``."""
    import mitsuba as mi

    from render.engine import camera_scene_dict

    walls = ((-3.0, -2.0, 0.0), (3.0, 4.0, 3.0))
    for mode, entry in (("analytic", camera(0.2, 0.1)), ("mesh", camera(-0.3, -0.1))):
        d = camera_scene_dict(entry, BOARD, mode=mode, spp=4, seed=5, walls=walls)
        assert d["integrator"]["type"] == "emission_chain"
        p = dict(d, integrator=dict(d["integrator"], type="path"))
        a = np.array(mi.render(mi.load_dict(d), spp=4, seed=5))
        b = np.array(mi.render(mi.load_dict(p), spp=4, seed=5))
        assert a.tobytes() == b.tobytes(), mode
        assert a.max() > 0.5  # the board is in view


@pytest.mark.parametrize("integrator", ["emitter", "path"])
def test_aovs_in_one_render_are_the_aov_integrators(variant, integrator):
    """AOVs in one render, not the ``aov`` integrator's two (it renders the nested integrator
    once for the image, then again with the AOVs): ``emission_chain`` reports them itself,
    ``path`` goes inside ``aov_once``. At 1 spp every layer has the bytes Mitsuba's ``aov``
    integrator gives (shape ids through each scene's names); averaged over samples the two
    films (another channel count) may round a pixel's mean differently by an ulp."""
    import mitsuba as mi

    from render.engine import _shape_ids, _split_channels, camera_scene_dict

    walls = ((-3.0, -2.0, 0.0), (3.0, 4.0, 3.0))
    aovs = ("depth", "position", "normal", "shape_index", "albedo")
    kw = dict(seed=5, walls=walls, aovs=aovs, integrator=integrator)
    for spp in (1, 4):
        d = camera_scene_dict(camera(0.2, 0.1), BOARD, spp=spp, **kw)
        one = dict(d["integrator"])
        if integrator == "emitter":
            assert one["type"] == "emission_chain" and one["aovs"]
            spec = one.pop("aovs")
            old = dict(d, integrator={"type": "aov", "aovs": spec, "integrator": one})
        else:
            assert one["type"] == "aov_once"
            old = dict(d, integrator=dict(one, type="aov"))
        got = []
        for s in (d, old):
            scene = mi.load_dict(s)
            mi.render(scene, spp=spp, seed=5)
            layers = _split_channels(scene.sensors()[0].film().bitmap(raw=False))
            names = np.array(("", *_shape_ids(scene)))
            si = layers.pop("si")
            layers["si"] = names[np.rint(si).astype(int)] if spp == 1 else si > 0
            got.append(layers)
        new, ref = got
        assert (new["dd"] > 0).mean() > 0.5  # walls and board are hit
        assert spp > 1 or len(set(new["si"].ravel())) >= 2  # walls and board parts
        for name in ("<root>", "dd", "pp", "nn", "si", "al"):
            if spp == 1:
                assert new[name].tobytes() == ref[name].tobytes(), name
            else:
                np.testing.assert_allclose(new[name], ref[name], rtol=1e-6, atol=1e-6)


def test_textured_rooms_of_new_sizes_reuse_the_kernel(variant):
    """A wall texture's repeat count is a kernel parameter (``render.world.TILED``), not a
    literal: a room of another size launches only kernels already compiled, and its image has
    the bytes of Mitsuba's ``bitmap`` repeated through its own ``to_uv``."""
    import mitsuba as mi

    from render import world

    tex = {f: world.checker(np.random.default_rng(k)) for k, f in enumerate(world.FACES)}

    def room(hi, tile=0.7):
        return world.room_shell((-3.0, -2.0, 0.0), hi, tex, tile_m=tile, brightness=0.8)

    def draw(shapes):
        return render_camera(camera(), BOARD, spp=4, seed=3, extra_shapes=shapes).image

    first = jit_kernels(lambda: draw(room((3.0, 4.0, 3.0))))
    again = jit_kernels(lambda: draw(room((2.5, 3.2, 2.7), tile=0.45)))
    assert again <= first, (again - first, [len(h) for h in (first, again)])
    shapes = room((2.5, 3.2, 2.7), tile=0.45)
    plain = {}
    for name, d in shapes.items():
        t = d["emitter"]["radiance"]
        assert t["type"] == world.TILED
        s = mi.ScalarTransform4f().scale([t["repeat_u"], t["repeat_v"], 1.0])
        radiance = dict(t["texture"], to_uv=s)
        plain[name] = dict(d, emitter=dict(d["emitter"], radiance=radiance))
    img = draw(shapes)
    assert img.max() > 0.1
    assert img.tobytes() == draw(plain).tobytes()
