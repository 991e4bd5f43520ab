"""index.html of the preview from preview.json's numbers and the plotly fragments."""

from __future__ import annotations

from omnistereo.html import document, esc, fmt, fmt_vec, header, img, pct, table
from omnistereo.tolerance.page import preview_section

#: page sections, in order: (id, title); the browser test checks every one is there
SECTIONS = (
    ("plan", "Plan and elevation"),
    ("emaps", "E(P) maps"),
    ("coverage", "Coverage"),
    ("views", "What each camera sees"),
    ("spec", "Spec sheet: what to order"),
    ("tolerance", "Tolerance budget: how precisely to build"),
    ("view3d", "Interactive 3D view"),
    ("methods", "Methods side by side"),
)


SPEC_ROWS = (
    ("mirror a (mm)", "a_mm", 5),
    ("mirror b (mm)", "b_mm", 5),
    ("mirror c (mm)", "c_mm", 5),
    ("rim radius (mm)", "rim_radius_mm", 4),
    ("mirror depth, vertex to rim plane (mm)", "mirror_depth_mm", 4),
    ("pinhole (lens centre) to mirror vertex (mm)", "pinhole_to_vertex_mm", 5),
    ("eccentricity eps", "eccentricity", 5),
    ("phi_max (deg)", "phi_max_deg", 4),
    ("omni viewing angle 2 phi_max (deg)", "omni_view_deg", 4),
    ("pinhole FOV 2 tau_max (deg)", "pinhole_fov_deg", 4),
    ("image size (px)", "image_size_px", 4),
    ("focal length (px)", "focal_px", 5),
)


def _criterion(row: dict) -> str:
    """A design's criterion, E in the page's unit (cm/px; the rig file keeps m/px)."""
    value, unit = row["criterion_value"], row["criterion_unit"] or ""
    if unit == "m/px" and value is not None:
        value, unit = 100.0 * value, "cm/px"
    return f"{esc(row['criterion_name'])} = {fmt(value)} {esc(unit)}"


def stereo_words(n: int) -> str:
    """What "seen in stereo" means for a rig of ``n`` cameras (page and terminal)."""
    return "both cameras" if n == 2 else f"two or more of the {n} cameras"


def _n_camera_tables(data: dict) -> tuple[str, str]:
    """More than two cameras: (the winning pairs' shares per slice, the shares seen by
    0..N cameras per slice), as HTML tables."""
    v3 = data["e_3d"]
    parts = [*data["e_maps"].values(), {"title": "whole region (3D samples)", **v3}]
    counts = list(v3["seen_by"])
    names = list(v3.get("winning_pair", ()))  # best-pair fusion only
    wins = table(
        ["slice", *names],
        [[esc(s["title"])] + [pct(s["winning_pair"][n]) for n in names] for s in parts],
    )
    seen = table(
        ["slice", *(f"seen by {k}" for k in counts), "hidden by obstacles"],
        [
            [esc(s["title"])]
            + [pct(s["seen_by"][k]) for k in counts]
            + [pct(s["coverage"]["hidden_by_obstacles"])]
            for s in parts
        ],
    )
    return wins, seen


def page_html(data: dict, fragments: dict) -> str:
    """index.html from preview.json's numbers and the plotly fragments."""
    rig, sheets = data["rig"], data["spec_sheet"]
    v3 = data["e_3d"]
    crit = rig.get("criterion") or {}
    stereo = stereo_words(len(rig["cameras"]))
    assumed = (
        "<b>No room given:</b> the measurement region is assumed (a box ahead of the rig); "
        "pass <code>--room ROOM.toml</code> for the real one."
    )
    banner = header(
        f"omnistereo design preview: {data['title']}",
        f"source <code>{esc(data['source'])}</code>; rig from "
        f"<b>{esc(rig.get('method') or 'a rig file')}</b>"
        + (
            f", {esc(crit.get('name'))} = {fmt(crit.get('value'))} {esc(crit.get('unit', ''))}"
            f" ({esc(crit.get('over', ''))})"
            if crit
            else ""
        ),
        f"over the measurement region ({v3.get('points', 0)} samples every "
        f"{fmt(v3.get('step_m'))} m): worst E {fmt(v3.get('max_cm_per_px'))} cm/px, "
        f"mean {fmt(v3.get('mean_cm_per_px'))} cm/px; seen by {stereo} "
        f"{pct(v3['coverage']['both'])}"
        + (
            " (every sample of the region: the design's criterion above is over its own "
            "samples, so the two worst values differ)"
            if crit
            else ""
        ),
        *([assumed] if data["room_assumed"] else []),
    )
    figs = data["figures"]
    sec = {}
    sec["plan"] = img(
        figs["plan"],
        "plan view of the room",
        esc(data["captions"]["plan"]),
    ) + img(figs["elevation"], "side elevation of the room", esc(data["captions"]["elevation"]))
    srows = [
        [
            esc(s["title"]),
            fmt(s.get("min_cm_per_px")),
            fmt(s.get("mean_cm_per_px")),
            fmt(s.get("max_cm_per_px")),
            fmt_vec(s["worst_point_m"], 2) if "worst_point_m" in s else "-",
            pct(s["coverage"]["both"]),
        ]
        for s in data["e_maps"].values()
    ]
    srows.append(
        [
            "whole region (3D samples)",
            fmt(v3.get("min_cm_per_px")),
            fmt(v3.get("mean_cm_per_px")),
            fmt(v3.get("max_cm_per_px")),
            fmt_vec(v3["worst_point_m"], 2) if "worst_point_m" in v3 else "-",
            pct(v3["coverage"]["both"]),
        ]
    )
    which = (
        "for the best camera pair that sees the point past the obstacles"
        if crit.get("fusion", "best-pair") == "best-pair"
        else "all-views fusion (the rig's): the linearized error of the inverse-variance "
        "weighted least-squares point of every camera that sees the point past the obstacles, "
        "or the best pair's E where that is lower"
    )
    sec["emaps"] = (
        '<p class="note">E(P) of Theorem 2: centimetres of 3D error per pixel of corner-'
        f"detection error, {which}. "
        "One colour scale for all slices; blank: outside the region or not seen by two "
        "cameras.</p>"
        + img(
            figs["emaps"],
            "E maps",
            "Slices at the floor, the cameras' height and the top "
            "of the measurement region, and its face nearest the cameras; red star: each "
            "slice's worst point.",
        )
        + table(
            [
                "slice",
                "min (cm/px)",
                "mean (cm/px)",
                "max (cm/px)",
                "worst point (m)",
                "seen by both",
            ],
            srows,
        )
        + '<p class="note">Hover for values:</p>'
        + fragments["emaps"]
    )
    n_tables = _n_camera_tables(data) if "seen_by" in v3 else None  # more than two cameras
    if "pairs" in figs:
        wins, _ = n_tables
        sec["emaps"] += (
            img(
                figs["pairs"],
                "winning camera pairs",
                "Best-pair fusion: each point takes the E of the camera pair that sees it with "
                "the smallest E; the colour says which pair that is (blank: outside the region "
                "or seen by no pair).",
            )
            + '<p class="note">Share of the points some pair sees that each pair wins:</p>'
            + wins
        )
    crow = [
        [esc(s["title"])]
        + [pct(s["coverage"][k]) for k in ("both", "one", "none", "hidden_by_obstacles")]
        for s in data["e_maps"].values()
    ]
    crow.append(
        ["whole region (3D samples)"]
        + [pct(v3["coverage"][k]) for k in ("both", "one", "none", "hidden_by_obstacles")]
    )
    if n_tables is not None:
        sec["coverage"] = (
            img(
                figs["coverage"],
                "coverage map",
                "How many cameras see each point past the obstacles; purple: fewer than two "
                "see it and an obstacle hides it from one that would.",
            )
            + n_tables[1]
        )
    else:
        sec["coverage"] = img(
            figs["coverage"],
            "coverage map",
            "Which cameras see each point: both (stereo), one, none, or hidden by obstacles.",
        ) + table(["slice", "both", "one", "none", "hidden by obstacles"], crow)
    if data.get("views"):
        vw = data["views"]
        cams = []
        for name, v in vw["cameras"].items():
            az, el = v["panorama_azimuth_deg"], v["panorama_elevation_deg"]
            cams.append(
                f'<div class="cam"><h3>{esc(name)}</h3>'
                + img(
                    v["omni"],
                    f"{name} omni-image",
                    f"{esc(name)}: the omni-image "
                    f"(Mitsuba, {vw['spp']} spp, seed {vw['seed']}): walls and floor with a "
                    "1 m grid, obstacles, boards at the measurement region's corners.",
                    "omni",
                )
                + img(
                    v["panorama"],
                    f"{name} panorama",
                    f"Cylindrical panorama unwrapped "
                    f"through the camera model: azimuth {az[0]:.0f} to {az[1]:.0f} deg "
                    f"(0 = +Y, toward +X), elevation {el[0]:.0f} to {el[1]:.0f} deg.",
                    "pano",
                )
                + "</div>"
            )
        sec["views"] = "".join(cams)
    else:
        sec["views"] = data.get("notes", {}).get(
            "views", '<p class="note">Renders were skipped (<code>--no-render</code>).</p>'
        )
    names = list(sheets)
    rows = [["camera model"] + [esc(sheets[n]["model"]) for n in names]]
    rows += [[esc(lab)] + [fmt(sheets[n][k], d) for n in names] for lab, k, d in SPEC_ROWS]
    sensor = next(iter(sheets.values()))["sensor_mm"] if sheets else None
    rows.append(
        [
            f"lens focal length (mm) for a sensor whose short side is {fmt(sensor)} mm"
            if sensor
            else "lens focal length (mm): give <code>--sensor-mm</code>"
        ]
        + [fmt(sheets[n]["lens_focal_mm"], 4) for n in names]
    )
    rows += [
        ["mount: effective viewpoint (inner focus) (m)"]
        + [fmt_vec(sheets[n]["viewpoint_m"], 4) for n in names],
        ["mirror vertex (m)"] + [fmt_vec(sheets[n]["mirror_vertex_m"], 4) for n in names],
        ["pinhole / lens centre (m)"] + [fmt_vec(sheets[n]["pinhole_m"], 4) for n in names],
        ["optical axis (unit, world)"] + [fmt_vec(sheets[n]["axis"], 4) for n in names],
        ["axis azimuth from +Y toward +X / elevation (deg)"]
        + [
            f"{sheets[n]['axis_azimuth_deg']:.2f} / {sheets[n]['axis_elevation_deg']:.2f}"
            for n in names
        ],
    ]
    sec["spec"] = (
        '<p class="note">Per camera: the hyperboloidal mirror (z-c)^2/a^2 - r^2/b^2 = 1, '
        "c = sqrt(a^2+b^2), eps = c/a, and the pinhole at its outer focus; world metres, Z up. "
        "The mirror's rim is seen at the pinhole's half-angle tau_max and fills the image's "
        "inscribed circle.</p>" + table(["quantity", *names], rows)
    )
    sec["tolerance"] = preview_section(data.get("tolerance"))
    sec["view3d"] = (
        '<p class="note">Drag to turn, scroll to zoom; click legend entries to hide them.</p>'
        + fragments["view3d"]
    )
    if data.get("methods"):
        mrows = []
        for r in data["methods"]:
            label = r["method"] + ("" if r["criterion"] == "E" else f" ({r['criterion']})")
            if "error" in r:
                mrows.append(
                    [
                        esc(label),
                        f'<span title="{esc(r["error"])}">not possible</span>',
                        "-",
                        "-",
                        "-",
                        "-",
                    ]
                )
                continue
            mrows.append(
                [
                    esc(label),
                    "<br>".join(fmt_vec(p, 3) for p in r["positions_m"]),
                    ", ".join(fmt(e, 5) for e in r["eccentricity"]),
                    _criterion(r),
                    fmt(None if r["E_w_3d_m_per_px"] is None else 100 * r["E_w_3d_m_per_px"]),
                    pct(r["coverage_3d"]),
                ]
            )
        step = next((r["coverage_step_m"] for r in data["methods"] if "coverage_step_m" in r), None)
        sec["methods"] = (
            table(
                [
                    "method",
                    "camera positions (m)",
                    "eps",
                    "design criterion",
                    "E_w over the 3D region (cm/px)",
                    f"3D coverage (both views, every {fmt(step)} m)",
                ],
                mrows,
            )
            + '<p class="note">The regular methods (bisection = Alg. 1, analytic = Alg. 2) '
            "optimize E on the region's near edge at the cameras' height; search (Sec. VI) "
            "samples the whole region. E_w and coverage here are over the 3D region, without "
            "obstacles (the design's own numbers).</p>"
            + img(figs["methods"], "methods compared", "Where each method mounts the cameras.")
        )
    else:
        sec["methods"] = data.get("notes", {}).get(
            "methods",
            '<p class="note">Methods are compared when the preview is given a room '
            "(<code>omnistereo preview ROOM.toml</code> or <code>--room</code>).</p>",
        )
    foot = "omnistereo preview; numbers in <code>preview.json</code>."
    return document(f"omnistereo preview: {data['title']}", banner, SECTIONS, sec, foot)
