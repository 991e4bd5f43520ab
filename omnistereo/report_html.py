"""``evaluate``'s ``report.html``: the closed loop's numbers as a page beside ``report.md``.

Written inside evaluate's atomic output directory, like everything else there:

* ``report.html`` — the loop's summary (detection error against the exact labels, 3D error of
  the triangulated corners, the error model's prediction E at the same corners and its
  correlation with the measured error), a table per board, the plots and the renders, all
  numbers to meaningful digits; the same look as the preview page;
* ``preview/`` — the design preview of the evaluated rig (:mod:`omnistereo.preview`, without
  renders or the methods comparison: the renders are evaluate's own) whose sections
  ``report.html`` links: plan and elevation, E maps, coverage, spec sheet, 3D view.
"""

from __future__ import annotations

import json
from pathlib import Path

from omnistereo.html import CSS, esc, fmt, img, table
from omnistereo.preview import Scene, assumed_room, build_into
from omnistereo.report import BOARD_COLUMNS, agreement_line, board_rows
from scenes.outputs import write_bytes

#: preview sections a report links (id, what the link says)
LINKED = (
    ("plan", "plan and elevation of the rig in its room"),
    ("emaps", "E(P) maps"),
    ("coverage", "coverage map"),
    ("spec", "spec sheet (what to order)"),
    ("view3d", "interactive 3D view"),
)


def _cm(x, digits: int = 3) -> str:
    return "-" if x is None else fmt(100.0 * x, digits)


def _stats_row(label, s: dict, scale: float = 1.0, digits: int = 3) -> list:
    if not s.get("n"):
        return [esc(label), "0", "-", "-", "-", "-"]
    return [esc(label), str(s["n"])] + [
        fmt(scale * s[k], digits) if k in s else "-" for k in ("min", "mean", "max", "std")
    ]


def _room_of(rep: dict):
    src = Path(str(rep.get("source", "")))
    if src.suffix.lower() == ".toml" and src.is_file():
        from scenes.room import load_room

        return load_room(src)
    return None


def write_report_html(rep: dict, boards, out: Path, rig) -> None:
    """Write ``out/report.html`` and ``out/preview/`` (``out`` is evaluate's temporary
    output directory, renamed into place with the rest)."""
    out = Path(out)
    room = _room_of(rep)
    scene = Scene(rig, room if room is not None else assumed_room(rig), room is None, rep["source"])
    (out / "preview").mkdir()
    notes = {
        "views": '<p class="note">The renders measured are in the <a href="../report.html#renders">'
        "evaluate report</a>.</p>",
        "methods": '<p class="note">evaluate designs with one method; '
        "<code>omnistereo preview ROOM.toml</code> compares them.</p>",
    }
    build_into(out / "preview", scene, render=False, methods=False, notes=notes)
    write_bytes(out / "report.html", page(rep, boards, out).encode())


def page(rep: dict, boards, out: Path) -> str:
    d, e3, pe = rep["detection_px"], rep["error_3d_m"], rep.get("predicted_E_m_per_px", {})
    crit = rep["rig"].get("criterion") or {}
    pos = ", ".join("(" + ", ".join(f"{x:.3f}" for x in p) + ")" for p in rep["rig"]["positions"])
    head = (
        f"<header><h1>omnistereo evaluate report: {esc(Path(rep['source']).name)}</h1>"
        f"<p>source <code>{esc(rep['source'])}</code>; rig: <b>{esc(rep['rig']['method'])}</b>"
        + (
            f", {esc(crit.get('name'))} = {fmt(crit.get('value'))} {esc(crit.get('unit', ''))}"
            + (
                f" over {esc(crit['over'])} (the preview's worst E is over every sample of the "
                "region: other points)"
                if crit.get("over")
                else ""
            )
            if crit
            else ""
        )
        + f"; cameras at {esc(pos)} m</p>"
        f"<p>noise added to detected corners: uniform &plusmn;{fmt(rep['noise_px'])} px (seed "
        f"{rep['seed']}); triangulation: {esc(rep.get('triangulation', 'midpoint'))}</p></header>"
    )
    links = "".join(
        f'<li><a href="preview/index.html#{sid}">{esc(text)}</a></li>' for sid, text in LINKED
    )
    summary = table(
        ["quantity", "n", "min", "mean", "max", "std"],
        [
            _stats_row("detection error against the exact labels (px)", d, 1.0, 3),
            _stats_row(
                "3D error of triangulated corners (cm)"
                + (" — each by its best pair" if len(rep.get("cameras", [])) > 2 else ""),
                e3,
                100.0,
                3,
            ),
            _stats_row("predicted E at those corners (cm/px)", pe, 100.0, 3),
        ]
        + (
            [
                _stats_row(
                    "3D error, all views: weighted least squares of every camera, or the best "
                    "pair where its E is lower (cm)",
                    rep["error_3d_all_views_m"],
                    100.0,
                    3,
                )
            ]
            if rep.get("error_3d_all_views_m", {}).get("n")
            else []
        ),
    )
    corr = rep.get("correlation_predicted_measured")
    hidden = set(rep.get("occluded_boards", []))
    brows = [
        [esc(c) for c in row] + ["yes" if name in hidden else "no"]
        for name, row in zip(rep["boards"], board_rows(rep, lambda x: fmt(x, 3), _cm), strict=True)
    ]
    figs = ""
    for fn, cap in (
        ("error_per_corner.png", "3D error per corner, per board (cm; one scale for all)."),
        (
            "predicted_vs_measured.png",
            "Predicted E against the measured 3D error per corner, coloured by board.",
        ),
    ):
        if (out / fn).is_file():
            figs += img(fn, fn, esc(cap))
    renders = ""
    labels_path = out / rep.get("render", "render") / "labels.json"
    if labels_path.is_file():
        labels = json.loads(labels_path.read_text())
        for cam, c in labels.get("cameras", {}).items():
            src = f"{rep.get('render', 'render')}/{c['image']}"
            renders += img(
                src, f"{cam} render", f"{esc(cam)}: the rendered omni-image measured.", "omni"
            )
    body = (
        '<section id="summary"><h2>Summary</h2>'
        + summary
        + f'<p class="note">Correlation of predicted E with the measured 3D error: '
        f"<b>{fmt(corr, 3)}</b> over {e3.get('n', 0)} corners.</p>"
        + _agreement_html(rep)
        + "</section>"
        '<section id="boards"><h2>Boards</h2>'
        + table(
            [*BOARD_COLUMNS, "hidden by another board"],
            brows,
        )
        + figs
        + "</section>"
        + f'<section id="renders"><h2>Renders</h2><div class="cam">{renders}</div></section>'
        + f'<section id="design"><h2>The design (preview)</h2><ul>{links}</ul>'
        + "".join(
            f'<a href="preview/index.html#{sid}">'
            f'<img src="preview/{fn}" alt="{sid}" style="max-width:560px;margin:4px"></a>'
            for sid, fn in (("plan", "plan.png"), ("emaps", "emaps.png"))
        )
        + '<p class="note">The preview of this rig (no renders there: these are above). Numbers '
        "in <code>report.json</code>.</p></section>"
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>omnistereo evaluate: {esc(Path(rep['source']).name)}</title>"
        f"<style>{CSS}</style></head><body>{head}{body}</body></html>\n"
    )


def _agreement_html(rep) -> str:
    """The agreement of predicted and measured, overall and per board (interval, reasons)."""

    ag = rep.get("agreement")
    if not ag:
        return ""
    rows = []
    for name, a in ag["boards"].items():
        iv = a.get("interval", [float("nan")] * 2)
        rows.append(
            [
                esc(name),
                str(a["n"]),
                fmt(a.get("r"), 3),
                f"[{fmt(iv[0], 3)}, {fmt(iv[1], 3)}]",
                esc("; ".join(a.get("reasons", [])) or "-"),
            ]
        )
    return f'<p class="note">Agreement: {esc(agreement_line(rep))}</p>' + table(
        ["board", "corners", "r", "95% interval", "weak because"], rows
    )
