"""``omnistereo calibration-bench --out DIR``: known-truth calibration sets, OpenCV's omnidir
and omnistereo on them, other tools' results read back, errors against the truth."""

from __future__ import annotations

from pathlib import Path

from omnistereo.commands import add


def add_parser(sub) -> None:
    from omnistereo.calbench import SYNTH

    x = add(sub, "calibration-bench")
    x.add_argument(
        "--sets",
        default=",".join(SYNTH),
        help=f"synthetic sets, comma-separated ({', '.join(SYNTH)})",
    )
    x.add_argument(
        "--dataset",
        action="append",
        default=[],
        metavar="DIR:CAMERA",
        help="also a set from a dataset's camera (its truth the dataset's own camera)",
    )
    x.add_argument("--views", type=int, default=12, help="views per synthetic set")
    x.add_argument("--seed", type=int, default=4, help="synthetic sets' seed")
    x.add_argument("--small", action="store_true", help="640 x 480 synthetic sets (quick)")
    x.add_argument(
        "--result",
        action="append",
        default=[],
        metavar="TOOL:SET=FILE",
        help="another tool's result on a set (OpenCV omnidir YAML or Kalibr omni camchain)",
    )
    x.add_argument("--no-opencv", action="store_true", help="skip OpenCV's omnidir")
    x.add_argument("--out", type=Path, required=True, help="output folder")
    x.set_defaults(func=run)


def run(args) -> int:
    from omnistereo import calbench as cb
    from omnistereo.calbench.page import files
    from omnistereo.console import out
    from scenes.errors import InputError
    from scenes.outputs import atomic_dir, check_output, write_bytes

    if not 3 <= args.views <= 60:
        raise InputError(f"--views must be in [3, 60], got {args.views}")
    names = [n for n in args.sets.split(",") if n]
    for n in names:
        if n not in cb.SYNTH:
            raise InputError(f"unknown set {n!r} (synthetic sets: {', '.join(cb.SYNTH)})")
    extra = []
    for spec in args.result:
        tool, sep, rest = spec.partition(":")
        set_name, sep2, path = rest.partition("=")
        if not (sep and sep2 and tool and set_name and path):
            raise InputError(f"--result {spec!r}: expected TOOL:SET=FILE")
        extra.append((tool, set_name, Path(path)))
    ds = []
    for spec in args.dataset:
        d, sep, cam = spec.rpartition(":")
        if not sep or not d or not cam:
            raise InputError(f"--dataset {spec!r}: expected DIR:CAMERA")
        ds.append((Path(d), cam))
    check_output(
        args.out,
        kind=cb.KIND,
        inputs=(*[p for _, _, p in extra], *[d for d, _ in ds]),
    )
    others = {(t, s): cb.read_result(p) for t, s, p in extra}  # read before any work
    sets = [cb.make_synth(n, args.views, args.seed, args.small) for n in names]
    sets += [cb.dataset_set(d, cam) for d, cam in ds]
    known = {s.name for s in sets}
    for t, s in others:
        if s not in known:
            raise InputError(f"--result {t}:{s}: no set {s!r} ({', '.join(sorted(known))})")
    scored, cams = {}, {}
    for s in sets:
        runs = [] if args.no_opencv else [cb.run_opencv(s)]
        runs.append(cb.run_omnistereo(s))
        runs += [{"tool": t, "camera": c} for (t, sn), c in others.items() if sn == s.name]
        scored[s.name] = [cb.score(s, r) for r in runs]
        cams[s.name] = [r.get("camera") for r in runs]
        for r in scored[s.name]:
            me = r.get("model_error", {})
            out.print(
                f"{s.name}: {r['tool']}: {r.get('views_used', '-')} views, model error "
                f"mean {me.get('mean_px', float('nan')):.3f} px, max "
                f"{me.get('max_px', float('nan')):.3f} px"
            )
    content = files(sets, scored, cams)
    with atomic_dir(args.out, kind=cb.KIND) as tmp:
        for name, data in content.items():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            write_bytes(tmp / name, data)
    out.print(f"wrote {args.out / 'index.html'}")
    return 0
