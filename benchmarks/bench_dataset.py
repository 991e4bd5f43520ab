"""Dataset throughput: the stereo example as a user runs it, and where its time goes.

Default (the example): ``scenes/examples/dataset-stereo.toml`` (``--spec`` another) at its
stated noise, as variants timed in one run, one after another on the same machine (a shared
machine's load changes them alike; the ratios are the figure):

* ``example``: the spec as written (rig cameras set to ``--cameras``, default 2, where the
  spec draws a random camera count);
* ``example + denoise``: the same with the denoiser on, where the spec model has a
  ``denoise`` key (a bool set true, else ``"balanced"`` or its first literal that is not
  off; ``--denoise-set SECTION.KEY=JSON`` says how instead) -- or ``example without
  denoise`` where the example turns it on itself; skipped, saying so, where the model has
  no such key or the denoiser cannot run here;
* ``self-lit``: the same scene in ``emitter`` lighting (faces emit their texture: no light
  transport, one pass; ``path_noise``, ``max_spp``, ``max_depth`` dropped);
* ``baseline REV`` (``--baseline REV``, repeatable): the example file as it was at git
  revision ``REV`` (e.g. today's, before a change), with the same camera count.

Each variant: one JIT warm-up sample (not timed; ``--no-warmup`` skips it), then
``--samples`` samples with 1 worker in this process, timed per stage by wrapping the
functions the sample is made of (exclusive times: a stage's time excludes the stages it
calls; ``render`` is Mitsuba inside ``render.engine.render_camera`` including path-noise
rounds, ``labels/render`` the instance pass's render); ``write`` is the dataset writer's time
outside the sample function (atomic directories, fsync, manifest). Then the same samples with
2 workers (``--workers-2 all|first|none``; default: the first variant only, pool start-up
included), checked byte-identical to the 1-worker ones. Rates are samples/s; "per 2 x 800 x
600" scales a rate by the sample's pixel count to two 800 x 600 cameras (linear in pixels:
an estimate, the goal of 0.25 samples/s is stated for that size).

``--machinery`` runs instead the older figure: a fixed small spec (2 cameras,
600 x 600, 16 spp, emitter, PNG + depth), the dataset's time against the bare
``render_camera`` time within the same run (goal: machinery <= 10 % over bare rendering).

    .venv/bin/python benchmarks/bench_dataset.py [--samples 3] [--cameras 2] [--baseline REV]
    .venv/bin/python benchmarks/bench_dataset.py --machinery [--samples 12] [--size 600]
"""

from __future__ import annotations

import argparse
import copy
import os
import subprocess
import sys
import tempfile
import time
import typing
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "scenes" / "examples" / "dataset-stereo.toml"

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


# --- where the time goes ---------------------------------------------------------------

#: stage -> the functions of ``omnistereo.dataset.sample`` (its module namespace) it is made
#: of; names a version of the module lacks are skipped. ``render`` is patched where the
#: sample imports it from (``render.engine``). Any other function of the sample module whose
#: name holds "denoise" is timed as ``denoise``.
STAGES = {
    "render": [("render.engine", "render_camera")],
    "sensor": [("omnistereo.dataset.sample", "apply_sensor")],
    "encode": [
        ("omnistereo.dataset.sample", n)
        for n in ("quantize", "encode_png", "jpeg_bytes", "exr_bytes", "npy_bytes", "json_bytes")
    ],
    "labels": [
        ("omnistereo.dataset.sample", n)
        for n in (
            "instance_image",
            "valid_mask",
            "visibility",
            "corner_spacing",
            "camera_model_files",
            "target_label",
            "camera_label",
        )
    ],
    "scene": [("omnistereo.dataset.sample", "scene_of_sample")],
}


class StageClock:
    """Exclusive seconds per stage while active: each wrapped call's time, less the time of
    wrapped calls made inside it (those count as ``outer/inner``), plus ``sample``: the whole
    of each ``make_sample`` call (its remainder is ``other``)."""

    def __init__(self):
        import importlib

        import omnistereo.dataset.sample as smod

        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[list] = []
        self._patched: list[tuple] = []
        todo = [(st, importlib.import_module(m), n) for st, fs in STAGES.items() for m, n in fs]
        todo += [
            ("denoise", smod, n)
            for n in dir(smod)
            if "denoise" in n.lower() and callable(getattr(smod, n))
        ]
        self.todo = [(st, mod, n) for st, mod, n in todo if hasattr(mod, n)]
        self.smod = smod

    def _wrap(self, stage, fn):
        def timed(*args, **kw):
            parent = self._stack[-1] if self._stack else None
            key = stage if parent is None or parent[0] == "sample" else f"{parent[0]}/{stage}"
            frame = [key, 0.0]  # [key, seconds of nested wrapped calls]
            self._stack.append(frame)
            t = time.perf_counter()
            try:
                return fn(*args, **kw)
            finally:
                dt = time.perf_counter() - t
                self._stack.pop()
                if parent is not None:
                    parent[1] += dt
                own = dt if stage == "sample" else dt - frame[1]
                self.seconds[key] = self.seconds.get(key, 0.0) + own
                if stage == "sample":
                    self.seconds["other"] = self.seconds.get("other", 0.0) + dt - frame[1]
                self.calls[key] = self.calls.get(key, 0) + 1

        return timed

    def __enter__(self):
        import omnistereo.dataset.runner as runner

        for st, mod, n in self.todo:
            orig = getattr(mod, n)
            self._patched.append((mod, n, orig))
            setattr(mod, n, self._wrap(st, orig))
        # the writer calls make_sample through the runner's namespace
        for mod in (runner, self.smod):
            if hasattr(mod, "make_sample"):
                orig = mod.make_sample
                self._patched.append((mod, "make_sample", orig))
                mod.make_sample = self._wrap("sample", orig)
        return self

    def __exit__(self, *exc):
        for mod, n, orig in reversed(self._patched):
            setattr(mod, n, orig)
        self._patched.clear()


# --- variants ------------------------------------------------------------------------------


def read_spec_text(path: Path) -> dict:
    import tomllib

    return tomllib.loads(path.read_text())


def baseline_dict(rev: str, path: Path) -> dict:
    """The spec file at git revision ``rev`` (``git show``), as a dict."""
    import tomllib

    if not path.resolve().is_relative_to(ROOT):
        raise SystemExit(f"--baseline: {path} is not in the checkout {ROOT}")
    rel = path.resolve().relative_to(ROOT)
    got = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:{rel.as_posix()}"],
        capture_output=True,
        text=True,
        check=False,
    )
    if got.returncode != 0:
        raise SystemExit(f"--baseline {rev}: {got.stderr.strip()}")
    return tomllib.loads(got.stdout)


def set_cameras(d: dict, n: int | None) -> dict:
    d = copy.deepcopy(d)
    if n is not None and "cameras" in d.get("rig", {}) and "file" not in d["rig"]:
        d["rig"]["cameras"] = n
    return d


def self_lit(d: dict) -> dict:
    """The spec in emitter lighting (the path-only keys dropped)."""
    d = copy.deepcopy(d)
    li = d.setdefault("lighting", {})
    li["mode"] = "emitter"
    for k in ("path_noise", "max_spp", "max_depth"):
        li.pop(k, None)
    return d


def denoise_field():
    """(section, key annotation) of the spec model's ``denoise`` key, or None."""
    from omnistereo.dataset.spec import Spec

    for sec, field in Spec.model_fields.items():
        model = field.annotation
        fields = getattr(model, "model_fields", None)
        if not fields:
            for arg in typing.get_args(model):  # Optional[Section]
                fields = getattr(arg, "model_fields", None) or fields
        if fields and "denoise" in fields:
            return sec, fields["denoise"].annotation
    return None


def denoise_variant(d: dict):
    """(name, the spec with the denoiser toggled, what was done) or (None, None, why not).

    Where the spec turns its denoiser on already: the same without it (the key removed);
    otherwise with it on: a bool set true, else ``"balanced"`` where the key's literals hold
    it, else their first value that is not off."""
    got = denoise_field()
    if got is None:
        return None, None, "the spec has no denoise key (this checkout has no denoiser)"
    sec, ann = got
    d = copy.deepcopy(d)
    cur = d.get(sec, {}).get("denoise")
    if cur not in (None, False):
        del d[sec]["denoise"]
        return "example without denoise", d, f"[{sec}] denoise = {cur!r} removed"
    if ann is bool:
        val = True
    else:
        lits = [a for a in _literals(ann) if isinstance(a, str) and a not in ("none", "off")]
        if not lits:
            return None, None, f"[{sec}] denoise is {ann}: no value known to turn it on"
        val = "balanced" if "balanced" in lits else lits[0]
    d.setdefault(sec, {})["denoise"] = val
    return "example + denoise", d, f"[{sec}] denoise = {val!r}"


def _literals(ann) -> list:
    out = []
    for a in typing.get_args(ann) or ():
        out += _literals(a) if typing.get_args(a) else [a]
    return out


def parse(d: dict, source: str):
    from omnistereo.dataset.spec import parse_spec

    return parse_spec(d, source, EXAMPLE.parent)


def pixels(spec) -> tuple[int, str]:
    """(pixels per sample, 'W x H x cameras') of sample 0."""
    from omnistereo.dataset.scene import scene_of_sample

    rig = scene_of_sample(spec, 0)["rig"]
    sizes = [tuple(int(v) for v in e.camera().size) for e in rig.cameras]
    px = sum(w * h for w, h in sizes)
    desc = ", ".join(f"{w}x{h}" for w, h in sizes)
    return px, desc


def run_variant(name, spec, n, tmp: Path, workers2: bool, warmup: bool) -> dict:
    from omnistereo.dataset import generate
    from omnistereo.dataset.sample import ensure_variant, make_sample

    ensure_variant(spec.dataset.mode)
    if warmup:  # the JIT's kernels for this scene kind (not timed; another sample index)
        t = time.perf_counter()
        make_sample(spec, min(n, spec.dataset.samples - 1))
        print(f"  {name}: warm-up sample {time.perf_counter() - t:.1f} s (not counted)")
    load0 = os.getloadavg()[0]
    out1 = tmp / f"{name}-w1".replace(" ", "_")
    with StageClock() as clock:
        s1 = generate(None, out1, workers=1, limit=n, progress=False, spec=spec)
    s2 = None
    same = None
    if workers2:
        out2 = tmp / f"{name}-w2".replace(" ", "_")
        s2 = generate(None, out2, workers=2, limit=n, progress=False, spec=spec)
        same = (out1 / "manifest.jsonl").read_bytes() == (out2 / "manifest.jsonl").read_bytes()
    px, desc = pixels(spec)
    sample_s = clock.seconds.get("sample", 0.0)
    stages = {k: v for k, v in clock.seconds.items() if k != "sample"}
    stages["write"] = max(s1["seconds"] - sample_s, 0.0)
    spp = []
    for d in sorted((out1 / "samples").glob("*"))[:n]:
        import json

        lab = json.loads((d / "labels.json").read_text())
        pn = lab["render"].get("path_noise")
        if pn:
            spp += [v["spp"] for v in pn.values()]
    return {
        "name": name,
        "s1": s1,
        "s2": s2,
        "same": same,
        "px": px,
        "desc": desc,
        "stages": stages,
        "calls": clock.calls,
        "load": (load0, os.getloadavg()[0]),
        "spp": spp,
    }


def examples(a) -> None:
    base = read_spec_text(a.spec)
    variants = [("example", set_cameras(base, a.cameras))]
    if a.denoise_set:  # SECTION.KEY=JSON, as given
        import json

        key, _, val = a.denoise_set.partition("=")
        sec, _, name = key.partition(".")
        den = copy.deepcopy(variants[0][1])
        den.setdefault(sec, {})[name] = json.loads(val)
        dname, why = "example + denoise", a.denoise_set
    else:
        dname, den, why = denoise_variant(variants[0][1])
    skipped = []
    if a.denoise and den is not None:
        print(f"  {dname}: {why}")
        variants.append((dname, den))
    elif a.denoise:
        skipped.append(f"example + denoise: skipped ({why})")
    if a.self_lit:
        variants.append(("self-lit", self_lit(variants[0][1])))
    for rev in a.baseline or ():
        variants.append((f"baseline {rev}", set_cameras(baseline_dict(rev, a.spec), a.cameras)))
    results = []
    print(
        f"dataset throughput: {a.spec.relative_to(ROOT) if a.spec.is_relative_to(ROOT) else a.spec}"
        f", {a.samples} samples per variant, {os.cpu_count()} cores"
    )
    with tempfile.TemporaryDirectory() as d:
        for k, (name, dct) in enumerate(variants):
            try:
                spec = parse(dct, name)
            except Exception as e:  # a baseline the checkout cannot read, a denoiser absent
                skipped.append(f"{name}: skipped ({str(e).splitlines()[0]})")
                continue
            w2 = a.workers_2 == "all" or (a.workers_2 == "first" and k == 0)
            try:
                results.append(run_variant(name, spec, a.samples, Path(d), w2, not a.no_warmup))
            except Exception as e:  # the denoiser's package absent here: said, not fatal
                if "denoise" not in name:
                    raise
                skipped.append(f"{name}: skipped ({type(e).__name__}: {str(e).splitlines()[0]})")
    ref = results[0] if results else None
    for r in results:
        s1, n = r["s1"], r["s1"]["made"]
        rate = s1["samples_per_s"]
        norm = rate * r["px"] / (2 * 800 * 600)
        print(
            f"\n  {r['name']}: {r['desc']} px per sample, load {r['load'][0]:.1f} -> "
            f"{r['load'][1]:.1f}"
            + (
                f"; path-noise spp per camera median {sorted(r['spp'])[len(r['spp']) // 2]}"
                f" ({min(r['spp'])}-{max(r['spp'])})"
                if r["spp"]
                else ""
            )
        )
        print(
            f"    1 worker: {s1['seconds'] / n:7.2f} s/sample  {rate:6.3f} samples/s  "
            f"(per 2 x 800 x 600: {norm:6.3f} samples/s)"
            + (
                f"  {s1['seconds'] / ref['s1']['seconds']:.2f} x {ref['name']}'s time"
                if r is not ref
                else ""
            )
        )
        if r["s2"] is not None:
            s2 = r["s2"]
            print(
                f"    2 workers: {s2['seconds'] / n:6.2f} s/sample  {s2['samples_per_s']:6.3f} "
                f"samples/s  ({s1['seconds'] / s2['seconds']:.2f} x 1 worker; samples "
                f"{'byte-identical' if r['same'] else 'DIFFER'} to 1 worker's)"
            )
        tot = sum(r["stages"].values())
        parts = sorted(r["stages"].items(), key=lambda kv: -kv[1])
        print(
            "    where the time goes (1 worker, s/sample, % of the run): "
            + ", ".join(f"{k} {v / n:.2f} ({100 * v / tot:.0f} %)" for k, v in parts if v > 0)
        )
    for s in skipped:
        print(f"\n  {s}")


def machinery(a) -> None:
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--machinery", action="store_true", help="the fixed small spec's figure")
    ap.add_argument("--samples", type=int, default=None, help="default 3 (--machinery: 12)")
    ap.add_argument("--spec", type=Path, default=EXAMPLE)
    ap.add_argument("--cameras", type=int, default=2, help="a random rig's camera count")
    ap.add_argument("--no-denoise", dest="denoise", action="store_false")
    ap.add_argument("--denoise-set", metavar="SECTION.KEY=JSON",
                    help='how the denoiser is turned on, e.g. sensor.denoise=true (default: '
                         "found from the spec's model)")  # fmt: skip
    ap.add_argument("--no-self-lit", dest="self_lit", action="store_false")
    ap.add_argument("--baseline", action="append", help="also the spec file at git rev REV")
    ap.add_argument("--workers-2", choices=("all", "first", "none"), default="first")
    ap.add_argument("--no-warmup", action="store_true")
    ap.add_argument("--size", type=int, default=600, help="--machinery: image size")
    ap.add_argument("--spp", type=int, default=16, help="--machinery: spp")
    ap.add_argument("--seed", type=int, default=1, help="--machinery: dataset seed")
    a = ap.parse_args()
    if a.machinery:
        a.samples = a.samples or 12
        machinery(a)
    else:
        a.samples = a.samples or 3
        a.spec = a.spec.resolve()
        examples(a)


if __name__ == "__main__":
    main()
