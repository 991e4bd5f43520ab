"""The small HTML kit every page uses (the preview page, evaluate's report.html): numbers to
meaningful digits, escaping, figures, tables and the one stylesheet."""

from __future__ import annotations

import html
import math

import numpy as np


def fmt(x, digits: int = 4) -> str:
    """A number to ``digits`` significant digits (no float noise on the page)."""
    if x is None:
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    if not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    return f"{x:.{digits}g}"


def fmt_vec(v, decimals: int = 3) -> str:
    if v is None:
        return "-"
    return "(" + ", ".join(f"{float(x):.{decimals}f}" for x in v) + ")"


def pct(x) -> str:
    return "-" if x is None else f"{100 * float(x):.1f}%"


CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#222;
background:#fafafa}
header{background:#1f3b57;color:#fff;padding:14px 24px}
header h1{margin:0 0 4px;font-size:22px} header p{margin:2px 0;font-size:14px}
nav{background:#fff;border-bottom:1px solid #ddd;padding:6px 24px;z-index:9}
nav a{margin-right:16px;color:#1f3b57;text-decoration:none;font-size:14px}
section{padding:8px 24px 18px;border-bottom:1px solid #e4e4e4}
h2{font-size:19px;margin:14px 0 8px}
figure{display:inline-block;margin:6px 12px 6px 0;vertical-align:top}
figure img{max-width:100%;border:1px solid #ccc;background:#fff}
figcaption{font-size:12px;color:#555;max-width:900px}
table{border-collapse:collapse;font-size:13px;margin:6px 0;background:#fff}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}
th:first-child,td:first-child{text-align:left}
thead th{background:#eef2f6}
.note{font-size:13px;color:#444;max-width:1000px}
.cam{display:flex;flex-wrap:wrap;gap:12px;align-items:flex-start}
.cam h3{width:100%;margin:8px 0 0}
figure.omni{max-width:360px}.omni img{width:360px}
figure.pano{max-width:760px}.pano img{max-width:760px}
"""


def esc(s) -> str:
    return html.escape(str(s), quote=True)


def img(src, alt, caption, cls="") -> str:
    c = f' class="{cls}"' if cls else ""
    return (
        f'<figure{c}><img src="{esc(src)}" alt="{esc(alt)}" loading="eager">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


def table(head, rows) -> str:
    h = "".join(f"<th>{esc(x)}</th>" for x in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"
