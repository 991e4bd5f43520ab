"""Dataset throughput against bare rendering, measured in one run (issue 10, item 8).

Spec: 2 cameras, 600 x 600, 16 spp, analytic mode, emitter lighting, PNG + depth AOV, one
board, no clutter. "Bare" is the time spent inside ``render.engine.render_camera`` during
the one-worker ``omnistereo.dataset.generate`` run itself (the same images, the same moment:
a shared machine's load changes both alike); everything else in that run -- sampling the
scene, textures, board placement, labels, the sensor model, PNG / EXR encoding, hashes,
atomic directories, fsync, the manifest -- is the machinery. A second run uses 2 local
workers (pool start-up included).

Goal: machinery <= 10 % over bare rendering, >= 5 samples/s on 2 cores. Prints ratios and
rates, the load average around the run (the machine may be shared) and how many distinct
image-sized kernels the one-worker run launched (1 when every sample reuses the compiled
render kernel: a literal that changes per sample would give one per sample and a compile
each); the README quotes what was measured.

    .venv/bin/python benchmarks/bench_dataset.py [--samples 12] [--size 600] [--spp 16] [--seed 1]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SPEC = """
[dataset]
samples = {samples}
seed = {seed}
image_size = {size}
spp = {spp}
mode = "analytic"
outputs = ["png8", "depth"]
[rig]
cameras = 2
[scene]
clutter = 0
textures = ["checker", "noise"]
[scene.boards]
count = 1
[lighting]
mode = "emitter"
"""


class _Clock:
    """Wraps ``render.engine.render_camera`` to add up the seconds spent inside it."""

    def __init__(self):
        import render.engine as engine

        self.engine, self.orig, self.seconds = engine, engine.render_camera, 0.0

    def __enter__(self):
        def timed(*args, **kw):
            t = time.perf_counter()
            try:
                return self.orig(*args, **kw)
            finally:
                self.seconds += time.perf_counter() - t

        self.engine.render_camera = timed
        return self

    def __exit__(self, *exc):
        self.engine.render_camera = self.orig


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=12)
    ap.add_argument("--size", type=int, default=600)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--seed", type=int, default=1, help="dataset seed (another: new rooms)")
    a = ap.parse_args()
    from omnistereo.dataset import generate
    from omnistereo.dataset.sample import ensure_variant, make_sample
    from omnistereo.dataset.spec import load_spec

    with tempfile.TemporaryDirectory() as tmp:
        spec_path = Path(tmp) / "bench.toml"
        spec_path.write_text(SPEC.format(samples=a.samples, size=a.size, spp=a.spp, seed=a.seed))
        spec = load_spec(spec_path)
        variant = ensure_variant("analytic")
        import drjit as dr

        make_sample(spec, 0)  # JIT warm-up (kernels are cached on disk for the workers too)
        load0 = os.getloadavg()[0]
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        dr.kernel_history_clear()
        with _Clock() as clock:  # bare = the render_camera calls inside this very run
            s1 = generate(spec_path, Path(tmp) / "w1", workers=1, progress=False)
        hist = dr.kernel_history()
        dr.set_flag(dr.JitFlag.KernelHistory, False)
        s2 = generate(spec_path, Path(tmp) / "w2", workers=2, progress=False)
        load1 = os.getloadavg()[0]
    px = a.size * a.size * a.spp
    big = {h["hash"] for h in hist if h["type"] == dr.KernelType.JIT and h["size"] >= px}
    t_bare = clock.seconds
    n = a.samples
    print(
        f"dataset benchmark: {n} samples x 2 cameras, {a.size} px, {a.spp} spp, analytic + "
        f"depth, {variant}, {os.cpu_count()} cores, load average {load0:.1f} -> {load1:.1f}"
    )
    print(f"  distinct render kernels over {n} samples (1 worker): {len(big)}")
    print(f"  bare render_camera      {t_bare / n:7.3f} s/sample  {n / t_bare:6.2f} samples/s")
    for s in (s1, s2):
        print(
            f"  dataset, {s['workers']} worker(s)     {s['seconds'] / n:7.3f} s/sample  "
            f"{s['samples_per_s']:6.2f} samples/s  ({s['seconds'] / t_bare:.3f} x bare)"
        )
    print(f"  machinery overhead (1 worker vs bare): {100 * (s1['seconds'] / t_bare - 1):+.1f} %")
    print(f"  2 workers vs 1: {s1['seconds'] / s2['seconds']:.2f} x")


if __name__ == "__main__":
    main()
