"""The terminal: one rich console for results (stdout), progress logs on stdout, warnings as
one line on stderr. stderr is kept for the one-line error of :mod:`omnistereo.cli`."""

from __future__ import annotations

import logging
import sys

from rich.console import Console

# wide enough for the rig table when piped (rich falls back to 80 columns); a long line of
# text is never broken mid-sentence (soft_wrap: the terminal wraps it, a pipe keeps it whole)
out = Console(width=None if sys.stdout.isatty() else 120, soft_wrap=True)


def one_line(err: BaseException | str) -> str:
    return " ".join(str(err).split())


class _StdoutLog(logging.Handler):
    """Progress logs go to stdout (looked up at each record, so capture works)."""

    def emit(self, record):
        print(self.format(record), file=sys.stdout)


def log_to_stdout(level=logging.INFO) -> None:
    root = logging.getLogger("omnistereo")
    if not any(isinstance(h, _StdoutLog) for h in root.handlers):
        h = _StdoutLog()
        h.setFormatter(logging.Formatter("%(name)s: %(message)s"))
        root.addHandler(h)
        root.propagate = False
    root.setLevel(level)


def one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Python warnings as one line each on stderr (no source line, no file name)."""
    print(f"omnistereo: warning: {one_line(message)}", file=sys.stderr)


def print_rig(rig, title: str = "") -> None:
    """The rig table and its design statistics (design, evaluate)."""
    import math

    from rich.table import Table

    t = Table(title=title)
    for col in ("camera", "position (m)", "axis", "eps", "phi_max (deg)", "2tau (deg)", "px"):
        t.add_column(col, justify="right")
    for c in rig.cameras:
        t.add_row(
            c.name,
            "(" + ", ".join(f"{x:+.3f}" for x in c.position) + ")",
            "(" + ", ".join(f"{x:+.3f}" for x in c.axis) + ")",
            f"{c.eccentricity:.4f}",
            f"{c.phi_max_deg:.2f}",
            f"{c.perspective_fov_deg:.1f}",
            str(c.image_size),
        )
    out.print(t)
    crit = rig.criterion or {}
    extra = rig.model_extra or {}
    if crit:
        out.print(
            f"{crit['name']} = {crit['value']:.5f} {crit.get('unit', '')}"
            f" over {crit.get('over', 'the measurement points')}"
            + (
                f" (normalized {crit['normalized_value']:.5f})"
                if "normalized_value" in crit
                else ""
            )
        )
    if "regular" in extra:
        r = extra["regular"]
        out.print(
            f"normalized: D_x = {r['D_x']:.4f}, D_y = {r['D_y']:.4f} (xi_y = {r['xi_y']:.4f}),"
            f" unit = {r['unit_m']:.3f} m"
        )
        for note in r.get("notes", []):
            out.print(f"note: {note}")
    if "coverage_3d" in extra:
        cv = extra["coverage_3d"]
        ew = cv["E_w_seen"]
        out.print(
            f"whole measurement box ({cv['samples']} samples every {cv['step_m']} m): "
            f"{100 * cv['in_both_views']:.1f}% in "
            + ("both views" if len(rig.cameras) == 2 else "two or more views")
            + (f", E_w there = {ew:.5f} m/px" if ew is not None and math.isfinite(ew) else "")
        )
    if "search" in extra and "fusion" in extra["search"]:
        st = extra["search"]
        line = (
            f"search ({st['cameras']} cameras, {st['fusion']} fusion, {st['method']}): "
            f"{st['measurement_samples']} measurement x {st['placement_samples']} placement "
            f"samples ({st['placements_feasible']} feasible)"
        )
        if "triples" in st:
            line += (
                f"; {st['triples']} triples, {st['triples_evaluated']} evaluated "
                f"(pruning ratio {st['pruning_ratio']:.6f})"
            )
        out.print(line)
        for t in st.get("tried", []):
            gain = ""
            if "gain_m" in t:  # what the N-th camera gained over N - 1
                gain = f", gain {100 * t['gain_m']:.3f} cm/px ({100 * t['gain_rel']:.1f}%)"
                gain += "" if t["pays"] else ": does not pay"
            out.print(f"  {t['cameras']} cameras: E_w = {100 * t['E_w']:.3f} cm/px{gain}")
    elif "search" in extra:
        st = extra["search"]
        out.print(
            f"search: {st['measurement_samples']} measurement x {st['placement_samples']} "
            f"placement samples ({st['placements_feasible']} feasible), {st['pairs']} pairs: "
            f"{st['pruned_by_bound']} cut by the G bound, {st['pruned_early']} stopped early, "
            f"{st['point_evaluations']} point evaluations"
        )
    if "seconds" in extra:
        out.print(f"time: {1e3 * extra['seconds']:.2f} ms")
