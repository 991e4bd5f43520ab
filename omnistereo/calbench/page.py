"""The calibration benchmark's folder: ``calibration_bench.json``, error maps, the sets'
images (so another tool can be run on exactly them) and an offline ``index.html``."""

from __future__ import annotations

import json

import numpy as np

from omnistereo.calbench import KIND, BenchSet, error_map
from omnistereo.html import document, esc, fmt, header, img, note, pyplot, table


def _map_png(s: BenchSet, results: list[dict], cams: list) -> bytes:
    import io

    from matplotlib.colors import LogNorm

    plt = pyplot()

    have = [(r, c) for r, c in zip(results, cams, strict=True) if c is not None]
    n = max(1, len(have))
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.6), squeeze=False)
    maps = [error_map(s.truth, c, s.distance) for _, c in have]
    finite = np.concatenate([m[np.isfinite(m)].ravel() for m in maps]) if maps else np.ones(1)
    hi = max(float(np.percentile(finite, 99.5)) if finite.size else 1.0, 1e-3)
    lo = max(hi * 1e-3, 1e-4)
    for ax, (r, _), m in zip(axes[0], have, maps, strict=False):
        im = ax.imshow(np.clip(m, lo, hi), norm=LogNorm(lo, hi), cmap="magma")
        ax.set_title(r["tool"], fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
    if have:
        fig.colorbar(im, ax=axes[0].tolist(), shrink=0.85, label="model error vs truth (px)")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def _row(r: dict) -> list:
    me, be, pe = r.get("model_error", {}), r.get("band_error", {}), r.get("pose_error", {})
    err = r.get("errors", {})
    return [
        esc(r["tool"]),
        fmt(r.get("views_used")),
        fmt(r.get("rms_px")),
        fmt(be.get("mean_px")),
        fmt(be.get("max_px")),
        fmt(me.get("mean_px")),
        fmt(me.get("p95_px")),
        fmt(me.get("max_px")),
        "-" if "unseen" not in me else f"{100 * me['unseen']:.1f}%",
        fmt(err.get("xi")),
        fmt(err.get("fx")),
        fmt(pe.get("rotation_deg")),
        fmt(pe.get("translation_mm")),
    ]


HEAD = [
    "tool", "views used", "rms (px)", "band mean (px)", "band max (px)", "mirror mean (px)",
    "mirror p95 (px)", "mirror max (px)", "not seen by fit", "Δξ", "Δfx (px)", "pose rot (°)",
    "pose trans (mm)",
]  # fmt: skip


def files(sets: list[BenchSet], scored: dict, cams: dict) -> dict[str, bytes]:
    """Every file of the folder (name -> bytes)."""
    from scenes.outputs import encode_png, json_bytes

    out: dict[str, bytes] = {}
    order, sections = [], {}
    record = {"kind": KIND, "sets": {}}
    for s in sets:
        res = scored[s.name]
        key = s.name.replace(":", "_").replace("/", "_")
        out[f"{key}_error.png"] = _map_png(s, res, cams[s.name])
        for n, im in zip(s.names or [], s.images, strict=False):
            out[f"sets/{key}/{n.replace('/', '_')}"] = encode_png(im, rgb=False)
        truth = {"class": type(s.truth).__name__}
        if hasattr(s.truth, "to_dict"):
            truth.update(s.truth.to_dict())
        record["sets"][s.name] = {
            "views": len(s.images),
            "board": {"rows": s.rows, "cols": s.cols, "square": s.square},
            "distance_m": s.distance,
            "truth": truth,
            "results": res,
        }
        order.append((key, s.name))
        sections[key] = (
            note(
                f"{len(s.images)} views of a {s.rows}×{s.cols} board ({s.square * 1e3:g} mm "
                f"squares), truth {esc(truth['class'])}; boards at a median {s.distance:.2f} m. "
                f"Images in <code>sets/{esc(key)}/</code>."
            )
            + table(HEAD, [_row(r) for r in res])
            + img(
                f"{key}_error.png",
                f"model error maps of {s.name}",
                "Each tool's model error against the truth at each valid pixel (log scale): "
                "the truth pixel's ray at the boards' distance, projected by the fitted model.",
            )
        )
    foot = (
        "'band': pixels whose viewing angle the boards covered (outside it a fit "
        "extrapolates); 'mirror': every valid pixel. Δ: fitted − truth. Pose errors are the "
        "median over the views a tool used (synthetic sets only)."
    )
    banner = header("Calibration benchmark", "every calibrator against the truth")
    page = document("Calibration benchmark", banner, order, sections, foot)
    out["index.html"] = page.encode()
    out["calibration_bench.json"] = json_bytes(record)
    json.loads(out["calibration_bench.json"])  # a record that does not parse never lands
    return out
