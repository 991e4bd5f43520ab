"""What the dataset denoiser (``[dataset] denoise``, Intel Open Image Denoise) does to corner
accuracy against the exact labels, and what it costs.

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

    python benchmarks/bench_denoise.py [--samples 6] [--size 320] [--timing-only]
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=6)
    ap.add_argument("--size", type=int, default=320)
    ap.add_argument("--timing-only", action="store_true")
    a = ap.parse_args(argv)
    if not a.timing_only:
        summarize(*corner_errors(a.samples, a.size))
    timing()


if __name__ == "__main__":
    main()
