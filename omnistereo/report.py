"""The evaluate report's tables, defined once: the terminal (rich), ``report.md`` and
``report.html`` print the same rows."""

from __future__ import annotations

import numpy as np

#: the evaluate table per board (terminal, report.md, report.html: one definition)
BOARD_COLUMNS = ("board", "detected", "detection mean / max (px)", "3D error mean / max (cm)")


def board_rows(rep: dict, px=lambda x: f"{x:.4f}", cm=lambda x: f"{100 * x:.3f}") -> list:
    """One row of :data:`BOARD_COLUMNS` per board of an evaluate report; ``px`` and ``cm``
    format a pixel and a metre value (a page may round differently), "-" where none."""
    rows = []
    for name, b in rep["boards"].items():
        dd, ee = b["detection_px"], b.get("error_3d_m", {})
        rows.append(
            [
                name,
                ", ".join(k for k, v in b["detected"].items() if v) or "none",
                f"{px(dd['mean'])} / {px(dd['max'])}" if dd.get("n") else "-",
                f"{cm(ee['mean'])} / {cm(ee['max'])}" if ee.get("n") else "-",
            ]
        )
    return rows


def boards_table(rep: dict, title: str):
    """:func:`board_rows` as a rich table (the terminal)."""
    from rich.table import Table

    t = Table(title=title)
    for col in BOARD_COLUMNS:
        t.add_column(col, justify="right")
    for row in board_rows(rep):
        t.add_row(*row)
    return t


def criteria_table(rows: dict):
    """``--compare-criteria``'s rows (Table III analogue) as a rich table."""
    from rich.table import Table

    t = Table(title="Table III analogue (symmetric pairs)")
    for col in ("criterion", "cameras (m)", "max 3D error (cm)", "design (s)"):
        t.add_column(col, justify="right")
    for crit, r in rows.items():
        mx = r["max_3d_error_m"]
        t.add_row(
            crit,
            "(" + ", ".join(f"{x:+.2f}" for x in r["positions"][1]) + ")",
            "-" if mx is None else f"{100 * mx:.3f}",
            f"{r['design_seconds']:.2f}",
        )
    return t


def fmt(x, digits: int = 3) -> str:
    """A report number to meaningful digits (``-`` for None/NaN)."""
    if x is None or not np.isfinite(x):
        return "-"
    return f"{x:.{digits}f}"


def agreement_line(rep) -> str:
    """One line: the overall agreement, its interval and the reasons when weak."""
    a = rep["agreement"]["overall"]
    if "r" not in a:
        return "; ".join(a.get("reasons", ["none"]))
    lo, hi = a["interval"]
    s = (
        f"r = {fmt(a['r'])} [{fmt(lo)}, {fmt(hi)}] ({100 * a['confidence']:.0f}% bootstrap, "
        f"{a['n']} corners), error / E median {a['error_per_E_px']['median']:.3f} px"
    )
    if a.get("weak"):
        s += "; weak: " + "; ".join(a["reasons"])
    return s
