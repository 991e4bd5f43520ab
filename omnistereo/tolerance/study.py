"""The tolerance study behind ``omnistereo tolerance``: load or design the rig, the first-order
budget, the Monte Carlo and render checks (:mod:`optimize.tolerance`), and the result
directory (``tolerance.json``, ``report.md``, ``report.html`` with its figures through
:mod:`omnistereo.tolerance.page`, ``rig.json``), written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scenes.errors import InputError


def _region(rig, room, step):
    from optimize.tolerance import region

    return region(rig, room, step)


def study(
    source,
    out,
    spec,
    budget_m,
    trials,
    seed,
    room_path=None,
    step=None,
    render_trials: int = 0,
    spp: int = 16,
    calibrated: bool = False,
    budget_ew: float | None = None,
    calibrate_renders: int = 0,
) -> dict:
    """Load, analyse, write ``out`` atomically; returns the report (what tolerance.json holds)."""
    from omnistereo.tolerance import page as tp
    from optimize import tolerance as tl
    from scenes.outputs import atomic_dir, write_json, write_text
    from scenes.rig import load_rig
    from scenes.room import load_room

    source = Path(source)
    room = None
    if source.suffix.lower() == ".toml":
        from optimize.design import design

        room = load_room(source)
        rig = design(room, "bisection")
    else:
        rig = load_rig(source)
        if room_path is not None:
            room = load_room(room_path)
    P, region = _region(rig, room, step)
    nominal = tl.nominal_errors(rig, P)
    if budget_ew is not None:
        if nominal["E_w"] is None:
            raise InputError("--budget-ew: the rig has no finite E_w over the region")
        budget_m = budget_ew * nominal["E_w"]  # E_w (m/px) times 1 px
    st = tl.Study(rig, P)  # one study: its derivatives serve the table, the trials, the maps
    fo = tl.first_order(rig, P, spec, budget_m, study=st)
    rep = {
        "source": str(source),
        "region": region,
        "budget": {"m": budget_m, "fraction_of_E_w": budget_ew},
        "nominal": nominal,
        "spec": spec.model_dump(),
        "first_order": fo,
        "monte_carlo": tl.monte_carlo(rig, P, spec, trials, seed, calibrated, study=st)
        if trials > 0
        else None,
        "curves": tl.curves(st, spec, tl.per_key(fo), seed),
    }
    with atomic_dir(out, kind="tolerance") as tmp:
        write_text(tmp / "rig.json", rig.to_json())
        if render_trials:
            rep["rendered"] = render_check(rig, room, spec, render_trials, seed, spp, tmp)
        if calibrate_renders:
            from omnistereo.tolerance.calibration import calibrate_renders as cal_renders
            from render.variants import choose_variant

            choose_variant(None, "analytic")
            rep["calibrated_from_renders"] = cal_renders(
                rig, P, spec, calibrate_renders, seed, spp, tmp
            )
        write_json(tmp / "tolerance.json", rep)
        write_text(tmp / "report.md", report_md(rep))
        budget_figure(rep, tmp / "budget.png")
        figs = tp.write_figures(rep, st, spec, tmp)
        write_text(tmp / "report.html", tp.page_html(rep, figs))
    return rep


def budget_figure(rep: dict, path: Path) -> None:
    """``budget.png``: per tolerance, the worst 3D error (over cameras) at the spec's value
    and at the largest value within the budget -- the budget line -- against the value, from
    the first-order table (the error grows linearly with each tolerance)."""
    from omnistereo.html import pyplot

    plt = pyplot()
    from optimize.tolerance import per_parameter
    from scenes.outputs import write_figure

    fo = rep["first_order"]
    budget_mm = 1e3 * fo["budget_m"]
    worst = {
        name: (d["sensitivity_worst_mm"], d["unit"], d["spec"] or 0.0)
        for name, d in per_parameter(fo).items()
        if d["sensitivity_worst_mm"]
    }
    fig, axes = plt.subplots(4, 4, figsize=(13, 10))
    fig.subplots_adjust(left=0.05, right=0.98, bottom=0.09, top=0.92, wspace=0.35, hspace=0.55)
    for ax, (name, (s, unit, spec)) in zip(axes.ravel(), worst.items(), strict=False):
        tmax = budget_mm / s
        hi = max(3 * tmax, 1.5 * spec)
        t = np.linspace(0.0, hi, 50)
        ax.plot(t, s * t, color="tab:blue", label="first order: sensitivity x value")
        ax.axhline(budget_mm, color="tab:red", lw=1, ls="--", label="budget")
        ax.axvline(tmax, color="0.4", lw=1, ls=":", label="largest value within the budget")
        if spec:
            ax.plot([spec], [s * spec], "o", color="black", label="the spec's value")
        ax.set_title(f"{name} (max +-{tmax:.3g} {unit})", fontsize=9)
        ax.set_xlabel(f"+- {unit}", fontsize=8)
        ax.set_ylabel("worst 3D error, mm", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(worst) :]:
        ax.axis("off")
    if worst:  # one legend under the panels: every line drawn, once
        seen = {}
        for ax in axes.ravel()[: len(worst)]:
            for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                seen.setdefault(lab, h)
        fig.legend(list(seen.values()), list(seen), loc="lower center", ncol=4, fontsize=9,
                   frameon=False)  # fmt: skip
    fig.suptitle(
        f"Worst added 3D error per tolerance component: first order, so each line is straight "
        f"through the origin by construction (budget {budget_mm:.3g} mm)",
        fontsize=11,
    )
    write_figure(path, fig, dpi=80)
    plt.close(fig)


def render_check(rig, room, spec, trials: int, seed: int, spp: int, work: Path) -> dict:
    """Rendered Monte Carlo: the ideal rig (trial 0: the detection's own error) and
    ``trials`` rigs drawn from ``spec`` (rng ``[seed, 1]``, a stream apart from the forward
    study's) rendered physically (non-central sensor), corners detected, triangulated with
    the nominal model; beside it, at the same corners, the forward model's error and the
    first-order prediction of the same draw. Renders stay under ``work/renders/<trial>/``."""
    from omnistereo.pipeline import evaluation_boards, measure
    from optimize import tolerance as tl
    from render.engine import render_rig

    boards = evaluation_boards(rig, room)
    if not boards:
        raise InputError("no evaluation board plane is seen well by the cameras: no render check")
    rng = np.random.default_rng([seed, 1])
    nominal = tl.Study(rig, np.vstack([b.corners_world() for b in boards]))
    out = []
    for k in range(trials + 1):
        if k == 0:
            draws, built = {}, {}
        else:
            draws, built = nominal.draw(spec, rng)
        d = work / "renders" / f"{k:04d}"
        render_rig(tl.with_errors(rig, built), boards, d, spp=spp, seed=seed, progress=False)
        m = measure(rig, boards, d)
        if not m["points"]:
            out.append({"trial": k, "points": 0})
            continue
        truth = np.array([p["truth"] for p in m["points"]])
        meas = np.array([p["measured"] for p in m["points"]])
        st = tl.Study(rig, truth)
        seen = st.seen
        fwd = st.triangulate(built)
        lin = st.linear(st.jacobians(spec), draws) if draws else 0.0
        rendered = np.linalg.norm(meas[seen] - truth[seen], axis=1)
        forward = np.linalg.norm(fwd - st.P, axis=1)
        first = np.linalg.norm(np.zeros_like(st.P) + lin, axis=1)
        gap = np.linalg.norm(meas[seen] - fwd, axis=1)
        out.append(
            {
                "trial": k,
                "assembly": dict(
                    zip(_names(rig), [e.to_dict() for e in _errs(rig, built)], strict=True)
                ),
                "points": int(seen.sum()),
                "detection_px_mean": m["detection_px"]["mean"],
                "rendered_mm": tl.mm_stats(rendered),
                "forward_mm": tl.mm_stats(forward),
                "first_order_mm": tl.mm_stats(first),
                "rendered_minus_forward_mm": tl.mm_stats(gap),
            }
        )
    floor = out[0].get("rendered_mm", {}).get("mean")
    return {
        "trials": trials,
        "seed": seed,
        "spp": spp,
        "boards": [b.name for b in boards],
        "ideal_rig_rendered_mean_mm": floor,
        "per_trial": out,
    }


def _names(rig):
    return [e.name for e in rig.cameras]


def _errs(rig, built):
    from scenes.camera import AssemblyErrors

    return [built.get(k, AssemblyErrors()) for k in range(len(rig.cameras))]


def _f(x, digits=3) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def report_md(rep: dict) -> str:
    fo = rep["first_order"]
    nom = rep["nominal"]
    budget_cm = 100 * fo["budget_m"]
    lines = [
        "# Tolerance analysis",
        "",
        f"Source `{rep['source']}`; {fo['points']} points of the {rep['region']['source']} "
        f"seen by every camera. Nominal rig: E_w = {_f(nom['E_w'])} m/px, mean E = "
        f"{_f(nom['E_mean'])} m/px.",
        "",
        f"Budget: the assembly may add {budget_cm:.3g} cm to the worst 3D error (nominal model "
        "used for triangulation, no calibration).",
        "",
        "| camera | tolerance | unit | worst mm/unit | mean mm/unit | spec +- | worst mm at "
        "spec | largest within budget |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in fo["rows"]:
        s = r["sensitivity_mm_per_unit"]
        at = r["error_at_spec_mm"] or {}
        lines.append(
            f"| {r['camera']} | {r['parameter']} | {r['unit']} | {_f(s['worst'])} | "
            f"{_f(s['mean'])} | {_f(r['spec'])} | {_f(at.get('worst'))} | "
            f"{_f(r['max_within_budget'])} |"
        )
    if fo["combined"]:
        lines += ["", "| all errors of | worst-case sum, mm (worst / mean) | "
                  "std of uniform errors, mm (worst / mean) |", "|---|---|---|"]  # fmt: skip
        for name, c in fo["combined"].items():
            w, s = c["worst_case_sum_mm"], c["std_uniform_mm"]
            lines.append(
                f"| {name} | {_f(w['worst'])} / {_f(w['mean'])} | "
                f"{_f(s['worst'])} / {_f(s['mean'])} |"
            )
        verdict = "within" if fo["within_budget"] else "NOT within"
        lines += ["", f"The spec's worst-case sum is {verdict} the budget."]
    mc = rep["monte_carlo"]
    if mc:
        lines += [
            "",
            f"## Monte Carlo ({mc['trials']} rigs, seed {mc['seed']}, {mc['model']})",
            "",
            "| | mean | p95 | max |",
            "|---|---|---|---|",
        ]
        keys = ["worst_mm", "predicted_worst_mm", "mean_mm", "predicted_mean_mm"]
        keys += [k for k in ("calibrated_worst_mm", "calibrated_mean_mm") if k in mc]
        for k in keys:
            d = mc[k]
            lines.append(f"| {k} | {_f(d['mean'])} | {_f(d['p95'])} | {_f(d['max'])} |")
        rel = mc["worst_vs_prediction_rel"]
        lines += [
            "",
            f"Measured worst error vs first-order prediction: {_f(100 * rel['mean'])} % mean, "
            f"{_f(100 * rel['max'])} % at most; points lost from view (near the rim): "
            f"{_f(100 * mc['points_lost_frac']['mean'])} % on average.",
            "",
            "Where the first order parts (the spec scaled; worst error, |measured - predicted| "
            "/ measured, mean over trials): "
            + ", ".join(
                f"x{r['factor']:g}: {_f(100 * r['worst_vs_prediction_rel']['mean'])} %"
                for r in mc["where_first_order_parts"]
            )
            + ".",
        ]
    rc = rep.get("rendered")
    if rc:
        lines += [
            "",
            f"## Rendered check ({rc['trials']} drawn rigs + the ideal one, {rc['spp']} spp, "
            f"boards {', '.join(rc['boards'])})",
            "",
            "Corners detected in physical renders, triangulated with the nominal model; beside "
            "them, at the same corners, the forward model and the first-order prediction (mm).",
            "",
            "| trial | points | detection px | rendered mean / max | forward mean / max | "
            "first order mean / max | rendered - forward mean |",
            "|---|---|---|---|---|---|---|",
        ]
        for t in rc["per_trial"]:
            if not t["points"]:
                lines.append(f"| {t['trial']} | 0 | - | - | - | - | - |")
                continue
            r, f, o, g = (t[k] for k in ("rendered_mm", "forward_mm", "first_order_mm",
                                           "rendered_minus_forward_mm"))  # fmt: skip
            lines.append(
                f"| {t['trial']} | {t['points']} | {_f(t['detection_px_mean'])} | "
                f"{_f(r['mean'])} / {_f(r['max'])} | {_f(f['mean'])} / {_f(f['max'])} | "
                f"{_f(o['mean'])} / {_f(o['max'])} | {_f(g['mean'])} |"
            )
    cr = rep.get("calibrated_from_renders")
    if cr:
        from omnistereo.tolerance.page import CALIBRATION_HEAD, calibration_rows

        lines += [
            "",
            f"## Calibration from renders ({cr['trials']} drawn rigs + the ideal one, "
            f"{cr['views_per_camera']} views per camera, {cr['spp']} spp, {cr['model']})",
            "",
            "| " + " | ".join(CALIBRATION_HEAD) + " |",
            "|" + "---|" * len(CALIBRATION_HEAD),
        ]
        lines += ["| " + " | ".join(r) + " |" for r in calibration_rows(cr)]
    return "\n".join(lines) + "\n"


def summary(rep: dict) -> str:
    from optimize.tolerance import per_parameter

    fo = rep["first_order"]
    worst = {
        name: (d["max_within_budget"], d["unit"])
        for name, d in per_parameter(fo).items()
        if d["max_within_budget"] is not None
    }
    items = ", ".join(f"{k} +-{_f(v[0], 2)} {v[1]}" for k, v in worst.items())
    head = (
        f"nominal E_w {_f(rep['nominal']['E_w'])} m/px over {fo['points']} points; to keep "
        f"the worst added error under {100 * fo['budget_m']:.3g} cm (one error at a time): "
    )
    return head + items
