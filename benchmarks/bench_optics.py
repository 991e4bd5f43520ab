"""What the dataset's optics keys cost per image, and what the denoiser (``[dataset]
denoise``, Intel Open Image Denoise) does to corner accuracy against the exact labels and
what it costs (docs/datasets-optics.md).

**Sensor keys**: ``apply_sensor`` on a random 800 x 600 monochrome and 512 x 512 RGB image,
each key on alone against the same model without it (the housing keys against a plain
housing), best of 3, wall and CPU (``time.process_time``) seconds.

Path-traced samples of a lit room with one board (random two-camera rigs, the board 1-1.6 m
away), each camera rendered in rounds of 4 spp (one scene load; the renderer's ``more``
rounds, captured): 4, 16 and 64 spp (the rounds' means), the 4 and 16 spp images denoised
(albedo and normal guides from the render, quality ``high``), written as the dataset writes
them (8-bit sRGB, no sensor noise: the render's own noise only). For each the board-plane
detector of ``calibrate/corners.py`` (pose prior, saddle refinement) against the labels'
exact projections: ``bias`` = |mean error| per board (median over boards), ``spread`` = RMS
of the errors about their board's mean, ``mean`` = mean |error|, all in px; ``noise`` = the
image's median relative luma error against the mean of 16 further rounds (64 spp) on
lit pixels (what "matched noise" compares; it includes the reference's own noise). Then
the denoiser's time per 800 x 600 image per quality.

    python benchmarks/bench_optics.py [--samples 8] [--size 320] [--timing-only]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np


def corner_errors(samples: int, size: int, seed: int = 11):
    import render.engine as engine
    from calibrate.corners import find_board_on_plane
    from omnistereo.dataset.denoise import denoise_radiance
    from omnistereo.dataset.sample import make_sample
    from omnistereo.dataset.scene import scene_of_sample
    from omnistereo.dataset.sensor import LUMA, quantize
    from omnistereo.dataset.spec import parse_spec

    spec = parse_spec(
        {
            "dataset": {
                "samples": samples,
                "seed": seed,
                "image_size": size,
                "spp": 4,
                "denoise": "high",
                "outputs": ["png8"],
            },
            "rig": {"cameras": 2, "baseline": [0.3, 0.5], "height": [1.2, 1.6]},
            "scene": {
                "textures": ["noise", "bricks", "grid"],
                "boards": {
                    "count": 1,
                    "rows": 6,
                    "cols": 9,
                    "square": [0.06, 0.08],
                    "distance": [1.0, 1.6],
                    "tilt_deg": [0.0, 30.0],
                },
            },
            "lighting": {"mode": "path", "lights": [2, 3], "power": [0.8, 1.5], "max_depth": 3},
        },
        "bench",
    )
    orig = engine.render_camera
    ROUNDS = 32
    errs = {k: [] for k in ("4", "4+dn", "16", "16+dn", "64")}
    noise = {k: [] for k in errs}
    for i in range(samples):
        got = {}

        def capture(*a, _got=got, **kw):
            rounds = []

            def more(image):
                rounds.append(np.array(image, dtype=np.float64))
                return len(rounds) < ROUNDS

            r = orig(*a, **{**kw, "more": more})
            _got[a[0].name] = (r, rounds)
            return r

        engine.render_camera = capture
        try:
            files = make_sample(spec, i)
        finally:
            engine.render_camera = orig
        labels = json.loads(files["labels.json"])
        sc = scene_of_sample(spec, i)
        board = sc["boards"][0]
        for e in sc["rig"].cameras:
            if e.name not in labels["targets"][0]["seen_whole_by"]:
                continue
            r, rounds = got[e.name]
            cam = e.camera()
            inside = cam.valid_mask()
            ref = np.mean(rounds[16:], axis=0)
            imgs = {
                "4": rounds[0],
                "16": np.mean(rounds[:4], axis=0),
                "64": np.mean(rounds[:16], axis=0),
            }
            imgs["4+dn"] = denoise_radiance(rounds[0].astype(np.float32), r.albedo, r.normal,
                                            inside)  # fmt: skip
            imgs["16+dn"] = denoise_radiance(imgs["16"].astype(np.float32), r.albedo, r.normal,
                                             inside)  # fmt: skip
            lit = (ref.mean(-1) > 0.02) & (ref.max(-1) < 1.0)
            uv_true = np.array(
                [p if p is not None else [np.nan, np.nan]
                 for p in labels["observations"][e.name][board.name]], dtype=float
            )  # fmt: skip
            for k, img in imgs.items():
                y, y0 = img @ LUMA, ref @ LUMA
                rel = np.median(np.abs(y - y0)[lit] / y0[lit])
                noise[k].append(float(rel))
                png = quantize(np.clip(img, 0, 1), "srgb", 8)
                if os.environ.get("BENCH_DENOISE_SAVE"):
                    import cv2

                    d = Path(os.environ["BENCH_DENOISE_SAVE"])
                    cv2.imwrite(str(d / f"{i}_{e.name}_{k}.png"), png[..., ::-1])
                uv = find_board_on_plane(png, cam, e.cam2world(), board)
                if uv is None:
                    errs[k].append(None)
                    continue
                errs[k].append(uv - uv_true)
    return errs, noise


def summarize(errs, noise):
    print("image      found  noise(rel)  bias px  spread px  mean px")
    for k, ee in errs.items():
        found = [e for e in ee if e is not None]
        if not found:
            print(f"{k:8s}  0/{len(ee)}")
            continue
        bias = np.median([np.linalg.norm(np.nanmean(e, axis=0)) for e in found])
        dev = np.concatenate([e - np.nanmean(e, axis=0) for e in found])
        spread = np.sqrt(np.nanmean(np.sum(dev**2, axis=1)))
        mean = np.nanmean(np.concatenate([np.linalg.norm(e, axis=1) for e in found]))
        print(f"{k:8s}  {len(found):2d}/{len(ee):<2d}  {np.median(noise[k]):10.3f}  "
              f"{bias:7.3f}  {spread:9.3f}  {mean:7.3f}")  # fmt: skip


def timing():
    from omnistereo.dataset.denoise import denoise_radiance

    rng = np.random.default_rng(0)
    img = (0.3 * (1 + 0.3 * rng.standard_normal((600, 800, 3)))).astype(np.float32)
    al = np.clip(rng.uniform(0.2, 0.8, (600, 800, 3)), 0, 1).astype(np.float32)
    nn = np.zeros((600, 800, 3), np.float32)
    nn[..., 2] = 1.0
    denoise_radiance(img[:64, :64], al[:64, :64], nn[:64, :64])  # load the library
    print(f"denoiser per 800 x 600 image (load average {os.getloadavg()[0]:.1f}, "
          f"{os.cpu_count()} CPUs):")  # fmt: skip
    for q in ("fast", "balanced", "high"):
        best_w, best_c = np.inf, np.inf
        for _ in range(2):
            t, c = time.perf_counter(), time.process_time()
            denoise_radiance(img, al, nn, quality=q)
            best_w = min(best_w, time.perf_counter() - t)
            best_c = min(best_c, time.process_time() - c)
        print(f"  {q:9s} wall {best_w:6.2f} s   CPU {best_c:6.2f} s")


def _best(f, *a, n=3):
    best = (np.inf, np.inf)
    for _ in range(n):
        w, c = time.perf_counter(), time.process_time()
        f(*a)
        best = (min(best[0], time.perf_counter() - w), min(best[1], time.process_time() - c))
    return best


def sensor_timing():
    from omnistereo.dataset.frame import Circle
    from omnistereo.dataset.sensor import apply_sensor

    plain_housing = {"housing_dn": 130.0, "housing_width_px": 1000.0, "rim_soft_px": 10.0}
    for W, H, R, rgb in ((800, 600, 310.0, False), (512, 512, 256.0, True)):
        c = Circle(W, H, (W - 1) / 2, (H - 1) / 2, R)
        rng = np.random.default_rng(0)
        x = rng.uniform(0, 1, (H, W, 3) if rgb else (H, W))
        base = {"noise_sigma": 0.0, "photons": None, "blur_sigma_px": 0.0, "vignetting": 0.0,
                "encoding": "srgb", "pattern_seed": 5}  # fmt: skip
        keys = {
            "mirror_blur_px": {"mirror_blur_px": [1.0, 2.0]},
            "dust + smudges": {"dust": 40, "smudges": 3},
            "cos4 + mech_vignetting": {
                "cos4_fov_deg": 60.0,
                "mech_vignetting": 0.1,
                "mech_vignetting_start": 0.7,
            },
            "bloom": {"bloom": 0.02, "bloom_radius_px": 3.0},
            "prnu + dsnu": {"prnu": 0.01, "dsnu_dn": 0.5},
            "motion_blur_deg": {"motion_blur_deg": 0.3},
            "housing graded, textured, holder, reflect": {
                **plain_housing,
                "housing_outer_dn": 170.0,
                "housing_grade_px": 200.0,
                "housing_texture": 0.1,
                "housing_reflect": 0.3,
                "holder_dn": 190.0,
                "holder_width_px": 7.0,
            },
        }
        if rgb:
            keys["chromatic_px"] = {"chromatic_px": 0.4}
        inside = c.inside()
        b0 = _best(apply_sensor, x, base, rng, inside, c)
        bh = _best(apply_sensor, x, {**base, **plain_housing}, rng, inside, c)
        print(f"{W} x {H} {'RGB' if rgb else 'mono'}: the model without the keys "
              f"{b0[0]:.3f} s wall, {b0[1]:.3f} s CPU; each key adds")  # fmt: skip
        for k, e in keys.items():
            a = _best(apply_sensor, x, {**base, **e}, rng, inside, c)
            b = bh if k.startswith("housing") else b0
            print(f"  {k:42s} {a[0] - b[0]:7.3f} s wall {a[1] - b[1]:7.3f} s CPU")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--size", type=int, default=320)
    ap.add_argument("--timing-only", action="store_true", help="skip the corner accuracy")
    a = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    sensor_timing()
    if not a.timing_only:
        summarize(*corner_errors(a.samples, a.size))
    timing()


if __name__ == "__main__":
    main()
