"""``tolerance``'s ``report.html`` and its figures, and the tolerance budget table the design
preview shows.

Everything here is drawn from numbers the study has already computed (``tolerance.json``) and
from the study's per-point arrays (:class:`optimize.tolerance.Study`); figures go through
:func:`scenes.outputs.write_figure` without the matplotlib version in the PNG, so the same
seed gives the same bytes.

* ``errors_plan.png`` / ``errors_elevation.png`` -- error maps over the measurement region
  seen by every camera, plan (X-Y, the worst along Z) and elevation (X-Z, the worst along Y):
  the nominal rig's E x 1 px (Theorem 2), the worst Monte Carlo rig's 3D error (forward
  model), the spec's worst-case sum and, per tolerance, the first-order worst-case added
  error at the spec's value (or, for a tolerance the spec leaves at zero, at the largest
  value within the budget);
* ``curves.png`` -- the worst and median 3D error against each tolerance alone, log-log: the
  first-order worst-case line and Monte Carlo rigs (forward model) beside the first-order
  prediction of the same draw; where the points leave the line the first order parts;
* ``budget.png`` (:func:`omnistereo.tolerance.study.budget_figure`) -- the first-order
  budget per tolerance.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from omnistereo.html import document, esc, fmt, header, img, pyplot, table

#: report sections, in order: (id, title); the browser test checks every one is there
SECTIONS = (
    ("budget", "Budget: how precisely to build"),
    ("curves", "3D error against each tolerance"),
    ("maps", "Error maps"),
    ("montecarlo", "Monte Carlo"),
    ("rendered", "Rendered check"),
    ("calibration", "Calibration from renders"),
)

#: what each spec key is, in words (the tables' first column)
KEY_WORDS = {
    "pinhole_across_mm": "pinhole (lens centre) across the axis, off the mirror's focus",
    "pinhole_along_mm": "pinhole along the axis, off the mirror's focus",
    "camera_tilt_deg": "camera tilt about the pinhole",
    "mirror_decentre_mm": "mirror decentre",
    "mirror_tilt_deg": "mirror tilt",
    "eccentricity_rel": "mirror eccentricity (relative to the ordered)",
    "mount_position_mm": "mounting position of the camera",
    "mount_tilt_deg": "mounting tilt of the camera's axis",
    "mount_roll_deg": "mounting roll about the axis",
}

#: most region samples the preview's budget uses (beyond, the region's grid step doubles
#: until they fit: a guide, not the study; ``omnistereo tolerance`` takes them all). The
#: preview's budget is ``omnistereo tolerance``'s default (``DEFAULT_BUDGET_CM``): one budget.
PREVIEW_MAX_POINTS = 1500


def _unit(u: str) -> str:
    return {"rel": "", "deg": "°"}.get(u, f" {u}")


def _value(x, unit: str) -> str:
    if x is None:
        return "-"
    if unit == "rel":
        return f"{fmt(100 * x, 3)} %"
    return f"{fmt(x, 3)}{_unit(unit)}"


# --------------------------------------------------------------------------- tables
def budget_rows(keys: dict) -> list:
    """Rows of the budget table by spec key (:func:`optimize.tolerance.per_key`): the
    tolerance, the largest +- value within the budget (the worst camera, one error at a time),
    the spec's value and the worst error it adds, and whether the spec keeps to the budget."""
    rows = []
    for key, d in keys.items():
        m, s, u = d["max_within_budget"], d["spec"], d["unit"]
        ok = None if s is None or m is None else s <= m
        verdict = "-" if ok is None else ("yes" if ok else "<b>no</b>")
        rows.append(
            [
                esc(KEY_WORDS.get(key, key)),
                "&plusmn;" + _value(m, u),
                "-" if s is None else "&plusmn;" + _value(s, u),
                fmt(d["error_at_spec_worst_mm"], 3),
                verdict,
            ]
        )
    return rows


BUDGET_HEAD = [
    "tolerance",
    "largest within the budget",
    "spec",
    "worst mm at the spec (one component)",
    "spec within",
]


def budget_sentence(keys: dict, budget_mm: float) -> str:
    """``to keep the worst added error under X mm, keep the pinhole within +-Y mm of the
    focus, ...`` (one error at a time)."""
    parts = []
    for key, d in keys.items():
        if d["max_within_budget"] is not None:
            parts.append(
                f"{esc(KEY_WORDS.get(key, key))} within &plusmn;"
                f"{_value(d['max_within_budget'], d['unit'])}"
            )
    return (
        f"To keep the worst added 3D error under {fmt(budget_mm, 3)} mm (one error at a time): "
        + "; ".join(parts)
        + "."
    )


# --------------------------------------------------------------------------- figures
def _save(fig, path: Path) -> str:
    from scenes.outputs import write_figure

    try:
        write_figure(path, fig, dpi=fig.dpi, metadata={"Software": None})
    finally:
        pyplot().close(fig)
    return Path(path).name


def project_max(P, values, step: float, axes: tuple[int, int]):
    """The largest value along the third axis on a grid of ``step`` over ``axes`` of ``P``:
    ``(image (rows = axes[1], cols = axes[0]; NaN where no point), extent)``."""
    P = np.asarray(P, dtype=float)
    v = np.asarray(values, dtype=float)
    a, b = axes
    lo = P[:, [a, b]].min(axis=0)
    idx = np.rint((P[:, [a, b]] - lo) / step).astype(np.int64)
    shape = idx.max(axis=0) + 1
    out = np.full((shape[1], shape[0]), np.nan)
    ok = np.isfinite(v)
    np.fmax.at(out, (idx[ok, 1], idx[ok, 0]), v[ok])
    hi = lo + (shape - 1) * step
    h = step / 2
    return out, (lo[0] - h, hi[0] + h, lo[1] - h, hi[1] + h)


def fig_maps(P, step: float, panels: list, axes: tuple[int, int], title: str, path) -> str:
    """One panel per ``(title, values mm)``, all on one colour scale from 0 mm to the largest
    value of any panel (a colour means the same error in every panel; square-root spaced)."""
    import textwrap

    plt = pyplot()
    from matplotlib.colors import PowerNorm

    cols = 3
    rows = math.ceil(len(panels) / cols)
    ext = np.ptp(np.asarray(P, dtype=float)[:, list(axes)], axis=0) + step
    ph = 3.3 * float(np.clip(ext[1] / ext[0], 0.2, 1.5)) + 1.3  # panel height, inches
    fig, axs = plt.subplots(rows, cols, figsize=(4.6 * cols, ph * rows), dpi=80, squeeze=False)
    names = "XYZ"
    finite = [np.nanmax(v) for _, v in panels if np.isfinite(v).any()]
    vmax = max(max(finite), 1e-9) if finite else 1.0
    for ax, (label, v) in zip(axs.ravel(), panels, strict=False):
        im, ext = project_max(P, v, step, axes)
        h = ax.imshow(im, origin="lower", extent=ext, cmap="magma", interpolation="nearest",
                      norm=PowerNorm(0.5, vmin=0.0, vmax=vmax))  # fmt: skip
        cb = fig.colorbar(h, ax=ax, fraction=0.046, pad=0.03)
        cb.set_label("mm", fontsize=8)
        cb.ax.tick_params(labelsize=7)
        worst = np.nanmax(v) if np.isfinite(v).any() else float("nan")
        ax.set_title(textwrap.fill(label, 48) + f"\n(worst {worst:.3g} mm)", fontsize=8)
        ax.set_xlabel(f"{names[axes[0]]} (m)", fontsize=8)
        ax.set_ylabel(f"{names[axes[1]]} (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_aspect("equal")
    for ax in axs.ravel()[len(panels) :]:
        ax.axis("off")
    fig.suptitle(
        f"{title}; one colour scale for every panel, from 0 mm (square root: small errors "
        "stay visible)",
        fontsize=10,
    )
    fig.subplots_adjust(
        left=0.06,
        right=0.94,
        bottom=0.5 / (ph * rows),
        top=1 - 0.75 / (ph * rows),
        wspace=0.45,
        hspace=1.5 / (ph - 1.3),
    )
    return _save(fig, path)


def fig_curves(curves: dict, budget_mm: float, path) -> str:
    """Worst (blue) and median (orange) 3D error against each tolerance, log-log."""
    plt = pyplot()
    cols = 3
    rows = math.ceil(max(len(curves), 1) / cols)
    fig, axs = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), dpi=80, squeeze=False)
    for ax, (key, c) in zip(axs.ravel(), curves.items(), strict=False):
        ts = np.array([p["t"] for p in c["trials"]])
        if len(ts):
            t = np.geomspace(ts.min() / 1.5, ts.max() * 1.5, 20)
        else:
            t = np.geomspace(c["value"] / 3, 30 * c["value"], 20)
        for stat, colour in (("worst", "tab:blue"), ("median", "tab:orange")):
            ax.plot(
                t,
                c[f"bound_{stat}_mm_per_unit"] * t,
                color=colour,
                lw=1.2,
                label=f"{stat}: first-order worst case",
            )
            if len(ts):
                ax.plot(
                    ts,
                    [p[f"{stat}_mm"] for p in c["trials"]],
                    "o",
                    color=colour,
                    ms=4,
                    label=f"{stat}: Monte Carlo (forward model)",
                )
                ax.plot(
                    ts,
                    [p[f"predicted_{stat}_mm"] for p in c["trials"]],
                    "x",
                    color="k",
                    ms=4,
                    label="first order, same draw" if stat == "worst" else None,
                )
        ax.axhline(budget_mm, color="tab:red", ls="--", lw=1, label="budget")
        ax.axvline(
            c["value"],
            color="grey",
            ls=":",
            lw=1,
            label="spec" if c["from"] == "spec" else "largest within budget",
        )
        ax.set_xscale("log")
        ax.set_yscale("log")
        unit = c["unit"]
        ax.set_xlabel("± half-width" + ("" if unit == "rel" else f", {unit}"), fontsize=8)
        ax.set_ylabel("3D error, mm", fontsize=8)
        ax.set_title(KEY_WORDS.get(key, key), fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axs.ravel()[len(curves) :]:
        ax.axis("off")
    H = 3.2 * rows + 0.7  # the legend's band under the panels
    fig.set_size_inches(4.2 * cols, H)
    if curves:  # one legend for every panel, under them (not over the first panel's data)
        handles, labels = axs.ravel()[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=7, frameon=False)
    fig.suptitle(
        "3D error against each tolerance alone (line: first order, worst case over the sign of "
        "each error; dots: drawn rigs)",
        fontsize=10,
    )
    fig.subplots_adjust(
        left=0.06,
        right=0.98,
        bottom=1.1 / H,
        top=1 - 0.6 / H,
        wspace=0.3,
        hspace=0.45,
    )
    return _save(fig, path)


def write_figures(rep: dict, st, spec, out: Path) -> dict:
    """The error maps and the curves into ``out``; ``{name: file}``."""
    from optimize import tolerance as tl

    keys = tl.per_key(rep["first_order"])
    step = rep["region"]["step_m"]
    panels = [("nominal rig: E x 1 px (Theorem 2)", 1e3 * tl.point_E(st.rig, st.P))]
    mc = rep.get("monte_carlo")
    worst_trial = None
    if mc and mc["per_trial"]:
        w = [np.nan if t["worst_mm"] is None else t["worst_mm"] for t in mc["per_trial"]]
        if np.isfinite(w).any():
            k = int(np.nanargmax(w))
            e, ok = trial_map(st, spec, mc["seed"], k)
            worst_trial = {"trial": k, "worst_mm": float(np.nanmax(e)), "points": int(ok.sum())}
            panels.append((f"worst Monte Carlo rig (trial {k}), the table's {ok.sum()} points", e))
    maps = tl.key_error_maps(st, spec, keys)
    if spec is not None:
        total = sum(v for key, (t, v) in maps.items() if getattr(spec, key) > 0)
        if not np.isscalar(total):
            panels.append(("whole spec: worst-case sum (first order)", 1e3 * total))
    for key, (t, v) in maps.items():
        unit = next(d["unit"] for k2, d in keys.items() if k2 == key)
        panels.append((f"{KEY_WORDS.get(key, key)} ±{_value(t, unit)}", 1e3 * v))
    figs = {}
    for name, axes, what in (
        ("plan", (0, 1), "plan (X-Y), the worst along Z"),
        ("elevation", (0, 2), "elevation (X-Z), the worst along Y"),
    ):
        figs[name] = fig_maps(
            st.P,
            step,
            panels,
            axes,
            f"3D error over the measurement region, {what}",
            out / f"errors_{name}.png",
        )
    figs["worst_trial"] = worst_trial
    figs["curves"] = fig_curves(
        rep["curves"], 1e3 * rep["first_order"]["budget_m"], out / "curves.png"
    )
    return figs


def trial_map(st, spec, seed: int, index: int):
    """Monte Carlo trial ``index``'s 3D error (mm) on the Monte Carlo table's point set --
    the points the built rig still sees and the first order reaches
    (:func:`optimize.tolerance.monte_carlo`'s) -- NaN elsewhere; ``(values, kept)``."""
    from optimize import tolerance as tl

    *_, (draws, built) = tl.trial_draws(st, spec, seed, index + 1)
    err = np.linalg.norm(st.triangulate(built) - st.P, axis=1)
    lin = np.linalg.norm(st.linear(st.jacobians(spec), draws), axis=1)
    ok = np.isfinite(err) & np.isfinite(lin)
    return np.where(ok, 1e3 * err, np.nan), ok


# --------------------------------------------------------------------------- the page
def _rel(p: dict) -> float:
    """|measured - first order| / measured, of a curve's drawn rig (worst errors)."""
    return abs(p["worst_mm"] - p["predicted_worst_mm"]) / p["worst_mm"]


def _pair(d: dict) -> str:
    return f"{fmt(d['mean'], 3)} / {fmt(d['max'], 3)}"


#: the Monte Carlo table's rows: tolerance.json's key and its words (every value in mm)
MC_WORDS = {
    "worst_mm": "worst 3D error, forward model (mm)",
    "predicted_worst_mm": "worst 3D error, first-order prediction of the same draw (mm)",
    "mean_mm": "mean 3D error, forward model (mm)",
    "predicted_mean_mm": "mean 3D error, first-order prediction (mm)",
    "calibrated_worst_mm": "worst 3D error after an ideal calibration (mm)",
    "calibrated_mean_mm": "mean 3D error after an ideal calibration (mm)",
}


def _mc_rows(mc: dict) -> list:
    keys = [k for k in MC_WORDS if k in mc]
    return [[MC_WORDS[k]] + [fmt(mc[k][s], 3) for s in ("mean", "p50", "p95", "max")] for k in keys]


def page_html(rep: dict, figs: dict) -> str:
    """``report.html`` from ``tolerance.json``'s numbers and the figures' file names."""
    from optimize import tolerance as tl

    fo, nom = rep["first_order"], rep["nominal"]
    budget_mm = 1e3 * fo["budget_m"]
    keys = tl.per_key(fo)
    frac = rep["budget"].get("fraction_of_E_w")
    banner = header(
        f"omnistereo tolerance report: {Path(rep['source']).name}",
        f"source <code>{esc(rep['source'])}</code>; {fo['points']} points of the "
        f"{esc(rep['region']['source'])} (every {fmt(rep['region']['step_m'])} m) seen by "
        "every camera",
        f"nominal rig: E_w = <b>{fmt(100 * nom['E_w'], 4)} cm/px</b>, mean "
        f"E = {fmt(100 * nom['E_mean'], 4)} cm/px; budget: the assembly may add "
        f"<b>{fmt(budget_mm, 3)} mm</b> to the worst 3D error"
        + (f" ({fmt(100 * frac, 3)} % of E_w x 1 px)" if frac is not None else "")
        + " (triangulated with the nominal model, no calibration)",
    )
    sec = {}
    comb = ""
    if fo["combined"]:
        crow = [
            [esc(n)]
            + [
                fmt(c[k][s], 3)
                for k in ("worst_case_sum_mm", "std_uniform_mm")
                for s in ("worst", "mean")
            ]
            for n, c in fo["combined"].items()
        ]
        verdict = "within" if fo["within_budget"] else "<b>not within</b>"
        comb = (
            "<h3>Every error of the spec at once</h3>"
            + table(
                [
                    "all errors of",
                    "worst-case sum, worst (mm)",
                    "mean (mm)",
                    "std of uniform errors, worst (mm)",
                    "mean (mm)",
                ],
                crow,
            )
            + f'<p class="note">The spec\'s worst-case sum is {verdict} the budget.</p>'
        )
    prow = [
        [
            esc(r["camera"]),
            esc(r["parameter"]),
            esc(r["unit"]),
            fmt(r["sensitivity_mm_per_unit"]["worst"], 3),
            fmt(r["sensitivity_mm_per_unit"]["mean"], 3),
            fmt(r["spec"], 3),
            fmt((r["error_at_spec_mm"] or {}).get("worst"), 3),
            fmt(r["max_within_budget"], 3),
        ]
        for r in fo["rows"]
    ]
    sec["budget"] = (
        f'<p class="note">{budget_sentence(keys, budget_mm)}</p>'
        + table(BUDGET_HEAD, budget_rows(keys))
        + comb
        + "<details><summary>per camera and component</summary>"
        + table(
            [
                "camera",
                "parameter",
                "unit",
                "worst mm/unit",
                "mean mm/unit",
                "spec ±",
                "worst mm at spec",
                "largest within budget",
            ],
            prow,
        )
        + "</details>"
        + img(
            "budget.png",
            "first-order budget",
            "Per component (one panel each, the worst camera): the worst added 3D error against "
            "the component's value. The blue line is the first-order sensitivity times the "
            "value: a straight line through the origin by construction (the forward model's "
            "departure from it is in the curves below); dashed red: the budget; dotted grey: "
            "where the line meets it (the largest value within the budget, in the panel's "
            "title); black dot: the spec's value.",
        )
    )
    crow = []
    for key, c in rep["curves"].items():
        rel = [_rel(p) for p in c["trials"] if p["worst_mm"] > 0]
        big = [p for p in c["trials"] if p["worst_mm"] > 0]
        far = max(big, key=lambda p: p["t"]) if big else None
        crow.append(
            [
                esc(KEY_WORDS.get(key, key)),
                _value(c["value"], c["unit"]) + ("" if c["from"] == "spec" else " (budget)"),
                fmt(c["bound_worst_mm_per_unit"] * c["value"], 3),
                fmt(100 * float(np.median(rel)), 2) if rel else "-",
                "-"
                if far is None
                else f"{fmt(100 * _rel(far), 2)} % at &plusmn;{_value(far['t'], c['unit'])}",
            ]
        )
    sec["curves"] = img(
        figs["curves"],
        "3D error against each tolerance",
        "Worst and median 3D error over the region with one tolerance alone, scaled "
        f"{', '.join(f'x{f:g}' for f in tl.CURVE_FACTORS)} from its value, "
        f"{tl.CURVE_TRIALS} drawn rigs each (every component uniform in &plusmn;t on every "
        "camera), measured through the forward model (dots) beside the first-order "
        "prediction of the same draw (crosses); line: the first-order worst case.",
    ) + table(
        [
            "tolerance",
            "value",
            "first-order worst case (mm)",
            "|measured - first order| / measured, median (%)",
            "at the largest value drawn",
        ],
        crow,
    )
    wt = figs.get("worst_trial")
    worst_note = (
        f" Worst Monte Carlo rig: trial {wt['trial']}, worst <b>{fmt(wt['worst_mm'], 4)} mm</b> "
        f"over {wt['points']} points: the Monte Carlo table's point set (the points that rig "
        f"still sees and the first order reaches), not all {fo['points']}."
        if wt
        else ""
    )
    sec["maps"] = (
        '<p class="note">Where the errors are: each panel over the points seen by every '
        "camera, all panels on one colour scale from 0 mm (square-root spaced; a colour is the "
        "same error everywhere). The nominal rig's error per pixel of detection error beside "
        "what each tolerance adds to it (first order, the worst sign of every error component "
        "on every "
        f"camera).{worst_note}</p>"
        + img(figs["plan"], "error maps, plan", "Plan (X-Y): the worst value along Z.")
        + img(figs["elevation"], "error maps, elevation", "Elevation (X-Z): the worst along Y.")
    )
    mc = rep.get("monte_carlo")
    if mc:
        rel = mc["worst_vs_prediction_rel"]
        sec["montecarlo"] = (
            f'<p class="note">{mc["trials"]} rigs drawn from the spec (seed {mc["seed"]}, '
            f"{esc(mc['model'])}).</p>"
            + table(
                ["over the drawn rigs", "mean", "median", "95th percentile", "max"], _mc_rows(mc)
            )
            + '<p class="note">Each rig\'s worst and mean are over the points that rig still sees '
            "and the first order reaches (those of the region's points every camera sees that "
            "stay in view when built: the error map's worst-rig panel uses the same set).</p>"
            + f'<p class="note">Measured worst error against the first-order prediction of the '
            f"same draw: {fmt(100 * rel['mean'], 3)} % mean, {fmt(100 * rel['max'], 3)} % at most; "
            f"points lost from view: {fmt(100 * mc['points_lost_frac']['mean'], 3)} %. Where the "
            "first order parts (the whole spec scaled): "
            + ", ".join(
                f"x{r['factor']:g}: {fmt(100 * r['worst_vs_prediction_rel']['mean'], 3)} %"
                for r in mc["where_first_order_parts"]
            )
            + ".</p>"
        )
    else:
        sec["montecarlo"] = '<p class="note">No Monte Carlo trials (<code>--trials 0</code>).</p>'
    rc = rep.get("rendered")
    if rc:
        rrow = []
        for t in rc["per_trial"]:
            if not t["points"]:
                rrow.append([str(t["trial"]), "0", "-", "-", "-", "-", "-"])
                continue
            r, f, o, g = (
                t[k]
                for k in (
                    "rendered_mm",
                    "forward_mm",
                    "first_order_mm",
                    "rendered_minus_forward_mm",
                )
            )
            rrow.append(
                [
                    str(t["trial"]),
                    str(t["points"]),
                    fmt(t["detection_px_mean"], 3),
                    _pair(r),
                    _pair(f),
                    _pair(o),
                    fmt(g["mean"], 3),
                ]
            )
        sec["rendered"] = (
            f'<p class="note">{rc["trials"]} drawn rigs + the ideal one (trial 0) rendered '
            f"physically ({rc['spp']} spp, boards {esc(', '.join(rc['boards']))}), corners "
            "detected and triangulated with the nominal model; beside them, at the same "
            "corners, the forward model and the first order (mm).</p>"
            + table(
                [
                    "trial",
                    "points",
                    "detection px",
                    "rendered mean / max",
                    "forward mean / max",
                    "first order mean / max",
                    "rendered - forward, mean",
                ],
                rrow,
            )
        )
    else:
        sec["rendered"] = (
            '<p class="note">No rendered trials (<code>--render-trials K</code> renders K drawn '
            "rigs).</p>"
        )
    sec["calibration"] = calibration_html(rep.get("calibrated_from_renders"))
    foot = "omnistereo tolerance; numbers in <code>tolerance.json</code>."
    title = f"omnistereo tolerance: {Path(rep['source']).name}"
    return document(title, banner, SECTIONS, sec, foot)


def calibration_rows(cr: dict) -> list:
    """Per trial: the cameras' calibration (rms px of the fit, px of the region's points
    through the calibrated model) and the 3D error (mean / max mm) through the nominal model,
    the ideal calibration and the calibration from renders (plain text cells)."""
    rows = []
    for t in cr["per_trial"]:
        cams = "; ".join(
            f"{n}: {fmt(c['rms_px'], 2)} / {fmt(c['region_px']['mean'], 2)} px"
            for n, c in t["cameras"].items()
        )
        rows.append(
            [
                "0 (ideal rig)" if t["trial"] == 0 else str(t["trial"]),
                cams,
                _pair(t["nominal_model_mm"]),
                _pair(t["ideal_calibration_mm"]),
                _pair(t["calibrated_from_renders_mm"]),
                _pair(t["intrinsics_from_renders_frame_fitted_mm"]),
            ]
        )
    return rows


CALIBRATION_HEAD = [
    "trial",
    "per camera: calibration rms / region px",
    "nominal model mean / max (mm)",
    "ideal calibration mean / max (mm)",
    "calibrated from renders mean / max (mm)",
    "its intrinsics, frame fitted over the region, mean / max (mm)",
]


def calibration_html(cr: dict | None) -> str:
    if not cr:
        return (
            '<p class="note">No calibration from renders (<code>--calibrate-renders K</code> '
            "renders each built camera's calibration views and calibrates it).</p>"
        )
    return (
        f'<p class="note">Each camera of the ideal rig (trial 0) and of {cr["trials"]} drawn '
        f"rig(s) calibrated from {cr['views_per_camera']} renders of a "
        f"{cr['board']['rows']}x{cr['board']['cols']} board ({cr['spp']} spp, the built "
        f"camera's physical image), model {esc(cr['model'])}, its frame from the same corners "
        "and the boards' known places; the region's points then triangulated through the "
        f"calibrated models ({cr['points']} points).</p>"
        + table(CALIBRATION_HEAD, calibration_rows(cr))
    )


# --------------------------------------------------------------------------- the preview
def preview_budget(rig, room) -> dict | None:
    """The first-order budget of a designed rig for the preview page: the example spec,
    ``omnistereo tolerance``'s default budget (the same definition: the 3D error the assembly
    may add), over at most :data:`PREVIEW_MAX_POINTS` of the measurement region's samples (the
    grid's step doubled until they fit, else every k-th); ``{"note": why}`` where it does not
    apply (a calibrated or misassembled rig, no point seen by every camera). With the same
    grid (``omnistereo tolerance --step`` the preview's ``sensitivity_step_m``) ``tolerance``
    gives the same numbers."""
    from optimize import tolerance as tl
    from scenes.errors import InputError

    try:
        P_all, reg = tl.region(rig, room)
        nominal = tl.nominal_errors(rig, P_all)
        if nominal["E_w"] is None:
            return {"note": "no point of the region has a finite E"}
        P, step, every = P_all, reg["step_m"], 1
        while len(P) > PREVIEW_MAX_POINTS:  # a coarser grid keeps the region's corners
            step *= 2.0
            Q, _ = tl.region(rig, room, step)
            if len(Q) >= len(P):  # a point set keeps its points: every k-th of them
                every = math.ceil(len(P) / PREVIEW_MAX_POINTS)
                P = P[::every]
                break
            P = Q
        st = tl.Study(rig, P)
        spec = tl.load_spec(tl.DEFAULT_SPEC)
        budget = tl.DEFAULT_BUDGET_CM / 100.0
        fo = tl.first_order(rig, P, spec, budget, study=st)
    except InputError as e:
        return {"note": str(e)}
    return {
        "budget_m": budget,
        "E_w": nominal["E_w"],
        "step_m": reg["step_m"],
        "points": fo["points"],
        "sensitivity_step_m": step,
        "sensitivity_every": every,
        "region_points": len(P_all),
        "subset_of_region": _subset(P, P_all),
        "spec": tl.DEFAULT_SPEC.name,
        "per_key": tl.per_key(fo),
        "spec_within_budget": fo["within_budget"],
        "spec_worst_case_sum_mm": fo["combined"]["rig"]["worst_case_sum_mm"]["worst"],
    }


def _subset(P, P_all) -> bool:
    """Whether every point of ``P`` is one of ``P_all`` (to 1 um)."""

    def key(A):
        return {tuple(r) for r in np.rint(np.asarray(A) * 1e6).astype(np.int64)}

    return key(P) <= key(P_all)


def preview_section(d: dict | None) -> str:
    """The preview page's budget section from :func:`preview_budget`'s numbers."""
    if not d:
        return '<p class="note">No tolerance budget for this rig.</p>'
    if "note" in d:
        return f'<p class="note">No tolerance budget for this rig: {esc(d["note"])}.</p>'
    mm = 1e3 * d["budget_m"]
    verdict = "within" if d["spec_within_budget"] else "<b>not within</b>"
    coarse = d["sensitivity_step_m"] != d["step_m"] or d.get("sensitivity_every", 1) > 1
    if not coarse:
        grid = (
            f"the sensitivities over the same {d['points']} points seen by every camera: "
            "<code>omnistereo tolerance</code> gives the same numbers"
        )
    else:
        which = (
            f"every {fmt(d['sensitivity_step_m'])} m"
            if d.get("sensitivity_every", 1) == 1
            else f"every {d['sensitivity_every']}-th sample"
        )
        bound = (
            "those points are among the full grid's, so over the full grid the worst point can "
            "only be worse and each tolerance the same or tighter"
            if d.get("subset_of_region")
            else "over the full grid each tolerance may come out tighter or looser"
        )
        grid = (
            f"the sensitivities, for speed, over {d['points']} points seen by every camera "
            f"{which} (<code>omnistereo tolerance --step {fmt(d['sensitivity_step_m'])}</code> "
            f"gives these numbers; by default it takes all {d.get('region_points', '-')} "
            f"samples every {fmt(d['step_m'])} m: {bound})"
        )
    return (
        f'<p class="note">How precisely to build the rig so that the assembly adds at most '
        f"{fmt(mm, 3)} mm to the worst 3D error (the budget of <code>omnistereo tolerance</code>"
        f"'s default; first order, nominal model, no calibration, no obstacles). The rig's "
        f"E_w over the region every {fmt(d['step_m'])} m is {fmt(100 * d['E_w'], 4)} cm/px; "
        f"{grid}. {budget_sentence(d['per_key'], mm)}</p>"
        + table(BUDGET_HEAD, budget_rows(d["per_key"]))
        + f'<p class="note">Spec: <code>{esc(d["spec"])}</code> (typical machining and mounting '
        f"values); every error of it at its limit adds up to {fmt(d['spec_worst_case_sum_mm'], 3)}"
        f" mm at the worst point: {verdict} the budget. <code>omnistereo tolerance</code> gives "
        "the full study (every sample, Monte Carlo, renders, calibration).</p>"
    )
