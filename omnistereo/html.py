"""The one page kit every page uses (calibrate's and calibrate-rig's reports, the tolerance
page, the preview, evaluate's report.html): numbers to meaningful digits, escaping, the
document shell (doctype, head, header, nav, sections, footer), notes, figures, tables, the one
stylesheet, and :func:`pyplot` (matplotlib on its file backend, chosen once)."""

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
    """A figure: the image ``src`` with its (HTML) caption; ``cls`` e.g. ``omni``, ``pano``."""
    c = f' class="{cls}"' if cls else ""
    return (
        f'<figure{c}><img src="{esc(src)}" alt="{esc(alt)}" loading="eager">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


def table(head, rows) -> str:
    h = "".join(f"<th>{esc(x)}</th>" for x in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def note(text: str, tag: str = "p") -> str:
    """A note paragraph (``text`` is HTML)."""
    return f'<{tag} class="note">{text}</{tag}>'


def section(sid: str, title: str, content: str) -> str:
    """One section of a page: its anchor ``sid``, its heading and its HTML."""
    return f'<section id="{esc(sid)}"><h2>{esc(title)}</h2>{content}</section>'


def header(title: str, *lines: str) -> str:
    """The page's banner: the (plain-text) title and lines of HTML under it."""
    return f"<header><h1>{esc(title)}</h1>" + "".join(f"<p>{p}</p>" for p in lines) + "</header>"


def document(title: str, banner: str, order, sections: dict, foot: str = "", css: str = CSS) -> str:
    """A whole offline page: ``banner`` (:func:`header`), a nav of ``order`` ((id, title)
    pairs), the sections in that order (``sections[id]``: HTML) and an optional footer note."""
    nav = "".join(f'<a href="#{esc(sid)}">{esc(t)}</a>' for sid, t in order)
    body = "".join(section(sid, t, sections[sid]) for sid, t in order)
    footer = f'<footer class="note" style="padding:10px 24px">{foot}</footer>' if foot else ""
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{esc(title)}</title>"
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<style>{css}</style></head><body>{banner}<nav>{nav}</nav>{body}{footer}</body></html>\n"
    )


def pyplot():
    """``matplotlib.pyplot`` on the Agg (file) backend: every page's figures draw through this,
    so no figure needs a display and the backend is chosen in one place."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
