"""``omnistereo dataset SPEC.toml --out DIR [...]``, ``omnistereo dataset verify DIR`` and
``omnistereo dataset export DIR --format webdataset --out SHARDS``."""

from __future__ import annotations

import sys
from pathlib import Path

from omnistereo.commands import add
from scenes.errors import InputError

#: the dataset engines (omnistereo.dataset.runner.ENGINES, restated here so --help needs no
#: import of the renderer; a test checks they agree)
ENGINES = ("local", "ray")


def add_parser(sub) -> None:
    d = add(
        sub,
        "dataset",
        description="omnistereo dataset SPEC.toml --out DIR  |  omnistereo dataset verify DIR  |  "
        "omnistereo dataset export DIR --format webdataset --out SHARDS",
    )
    d.add_argument("spec", help="dataset spec (TOML), or the word 'verify' or 'export'")
    d.add_argument(
        "dir", nargs="?", type=Path, help="with 'verify' or 'export': the dataset directory"
    )
    d.add_argument(
        "--format",
        choices=("webdataset",),
        help="export: the shard format, WebDataset tar shards (default: webdataset)",
    )
    d.add_argument(
        "--samples-per-shard", type=int, help="export: samples per shard (default: 1000)"
    )
    d.add_argument("--out", type=Path, help="dataset directory (run again to resume)")
    d.add_argument("--workers", type=int, help="worker processes / Ray CPUs (default: 1)")
    d.add_argument("--engine", choices=ENGINES, help="local process pool or Ray (default: local)")
    d.add_argument("--ray-address", help="an existing Ray cluster (with --engine ray)")
    d.add_argument(
        "--limit",
        type=int,
        help="make only the first K samples of the spec (a smaller K later keeps what is made)",
    )
    d.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a dataset of another spec in --out (never anything else)",
    )
    d.add_argument("--no-progress", action="store_true", help="no progress bar")
    d.set_defaults(func=run)


def run(args) -> int:
    from rich.console import Console

    from omnistereo import dataset as ds

    con = Console(width=None if sys.stdout.isatty() else 120)
    if args.spec == "export":
        return _export(args)
    export_only = _given(args, "format", "samples_per_shard")
    if export_only:
        raise InputError(f"{export_only[0]} belongs to 'dataset export'")
    if args.spec == "verify":
        if args.dir is None:
            raise InputError("dataset verify: give the dataset directory (dataset verify DIR)")
        given = _given(args, "out", *GENERATE_ONLY)
        if given:
            raise InputError(f"dataset verify takes only DIR ({given[0]} means nothing there)")
        bad = ds.verify(args.dir)
        if bad:
            for line in bad:
                print(line)
            print(f"{args.dir}: {len(bad)} problems", file=sys.stderr)
            return 1
        print(f"{args.dir}: complete, every file matches its sha256")
        return 0
    if args.dir is not None:
        raise InputError(f"dataset: unexpected argument {str(args.dir)!r} (use --out DIR)")
    if args.out is None:
        raise InputError("dataset: --out DIR is required")
    spec = Path(args.spec)
    try:
        s = ds.generate(
            spec,
            args.out,
            workers=1 if args.workers is None else args.workers,
            engine=args.engine or "local",
            ray_address=args.ray_address,
            limit=args.limit,
            overwrite=args.overwrite,
            progress=not args.no_progress and sys.stderr.isatty(),
        )
    except ds.WorkerFailed as err:  # a worker that cannot start or keeps dying: one line
        print(f"omnistereo: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 1
    rate = (
        f"{s['samples_per_s']:.2f} samples/s over {s['seconds']:.1f} s with {s['workers']} "
        f"{s['engine']} worker(s)"
        if s["made"]
        else "nothing to make"
    )
    con.print(
        f"dataset {s['out']}: {s['target']} samples ({s['made']} made, {s['skipped']} skipped "
        f"as complete, {s['redone']} redone, {s['temporaries_removed']} temporaries removed); "
        f"{rate}; manifest {s['manifest']}"
    )
    return 0


#: the options only making a dataset takes
GENERATE_ONLY = ("limit", "workers", "engine", "ray_address", "overwrite")


def _given(args, *names) -> list[str]:
    """The options among ``names`` (argparse dests) the user gave, as flags."""
    return [
        "--" + n.replace("_", "-")
        for n in names
        if getattr(args, n) is not None and getattr(args, n) is not False
    ]


def _export(args) -> int:
    from omnistereo.dataset.shards import export_webdataset

    if args.dir is None or args.out is None:
        raise InputError("dataset export: give the dataset and --out (dataset export DIR --out S)")
    given = _given(args, *GENERATE_ONLY)
    if given:
        raise InputError(f"dataset export: {given[0]} means nothing there")
    n = 1000 if args.samples_per_shard is None else args.samples_per_shard
    index = export_webdataset(args.dir, args.out, samples_per_shard=n)
    print(f"wrote {args.out}: {len(index['shards'])} shards of {index['samples']} samples")
    return 0
