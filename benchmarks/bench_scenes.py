"""What furnished rooms cost: the scene (placement of furniture and people,
:func:`omnistereo.dataset.scene.scene_of_sample`) and the whole sample
(:func:`omnistereo.dataset.sample.make_sample`), CPU seconds per sample, a bare room against a
furnished one (``style = "indoor"``, ``furniture = [10, 14]``, ``people = [0, 1]``,
``holder = 1.0``), self-lit (``emitter``) and path traced (``path``), measured in this run
(a first sample warms the JIT; each sample is a new scene, so its kernel compiles as a
dataset's would).

    python benchmarks/bench_scenes.py [--size 256] [--samples 3]
"""

from __future__ import annotations

import argparse
import time
import tomllib

import numpy as np

BASE = """
[dataset]
samples = 100
seed = 4
image_size = {size}
spp = {spp}
outputs = ["png8"]
[rig]
cameras = 2
[scene]
size = [[5.0, 7.0], [5.0, 7.0], [2.8, 3.2]]
{scene}
[scene.boards]
count = 2
rows = 5
cols = 8
square = 0.08
distance = [1.2, 2.0]
{boards}
[lighting]
mode = "{mode}"
{light}
"""
CASES = {
    "bare": ("", ""),
    "furnished": ('style = "indoor"\nfurniture = [10, 14]\npeople = [0, 1]', "holder = 1.0"),
}


def main() -> None:
    from omnistereo.dataset.sample import make_sample
    from omnistereo.dataset.scene import scene_of_sample
    from omnistereo.dataset.spec import parse_spec

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--samples", type=int, default=3)
    a = ap.parse_args()
    rows = {}
    for mode, spp, light in (("emitter", 8, ""), ("path", 16, "lights = 2\nmax_depth = 4")):
        for name, (scene, boards) in CASES.items():
            text = BASE.format(size=a.size, spp=spp, scene=scene, boards=boards, mode=mode,
                               light=light)  # fmt: skip
            spec = parse_spec(tomllib.loads(text), "bench")
            make_sample(spec, 99)  # warm the JIT
            ts, tr, n_props = [], [], []
            for i in range(a.samples):
                t = time.process_time()
                sc = scene_of_sample(spec, i)
                ts.append(time.process_time() - t)
                n_props.append(len(sc["props"]))
                t = time.process_time()
                make_sample(spec, i)
                tr.append(time.process_time() - t)
            rows[mode, name] = float(np.mean(tr))
            print(f"{mode:8s} {name:10s} props {np.mean(n_props):5.1f}   scene {np.mean(ts):.2f} s"
                  f"   sample {np.mean(tr):.2f} s", flush=True)  # fmt: skip
        r = rows[mode, "furnished"] / rows[mode, "bare"]
        print(f"{mode:8s} furnished / bare: {r:.1f}x  ({a.size} px, {spp} spp, 2 cameras, CPU "
              f"seconds per sample, mean of {a.samples})", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
