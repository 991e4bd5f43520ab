"""The house rules, read from the imports (ast: every import, at the top or inside a function):
the three stages (optimize, render, calibrate) never import each other; ``scenes`` imports no
stage, no command layer and no renderer (mitsuba, drjit); the command layer's modules form no
circle. See docs/architecture.md, "Layout"."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STAGES = ("optimize", "render", "calibrate")
PACKAGES = ("scenes", *STAGES, "omnistereo")
RENDERERS = ("mitsuba", "drjit")

#: (file, imported top-level name) pairs that break a rule on purpose, with the reason
ALLOWED: set[tuple[str, str]] = set()


def _modname(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _imports(path: Path, modname: str | None = None) -> set[str]:
    """Absolute module names ``path`` imports anywhere in its code (relative ones resolved;
    ``modname``: the module's name, default from its place under the repository)."""
    tree = ast.parse(path.read_text(), str(path))
    pkg = (modname or _modname(path)).split(".")
    if path.name != "__init__.py":
        pkg = pkg[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(pkg[: len(pkg) - node.level + 1] + ([base] if base else []))
            out.add(base)
            # ``from pkg import mod``: the submodule itself when it is one
            for a in node.names:
                if (ROOT / Path(*base.split("."), a.name + ".py")).is_file():
                    out.add(f"{base}.{a.name}")
    return out


def _files(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@functools.cache
def _graph() -> dict:
    """{file: the modules it imports} of every package file (parsed when a test first asks,
    not at collection: every xdist worker collects this module)."""
    return {
        str(f.relative_to(ROOT)): _imports(f)
        for pkg in PACKAGES
        for f in _files(pkg)
        if "examples" not in f.parts
    }


def _breaks(package: str, forbidden) -> list[str]:
    bad = []
    for rel, mods in _graph().items():
        if not rel.startswith(package + "/"):
            continue
        for m in sorted(mods):
            top = m.split(".")[0]
            if top in forbidden and (rel, top) not in ALLOWED:
                bad.append(f"{rel} imports {m}")
    return bad


@pytest.mark.parametrize("stage", STAGES)
def test_no_stage_imports_another(stage):
    assert _breaks(stage, set(STAGES) - {stage} | {"omnistereo"}) == []


def test_scenes_imports_no_stage_and_no_renderer():
    assert _breaks("scenes", {*STAGES, "omnistereo", *RENDERERS}) == []


def test_the_rules_can_fail(tmp_path):
    """The reader sees lazy and relative imports, and the circle finder finds a circle (a
    rule that never fires proves nothing)."""
    probe = tmp_path / "probe.py"
    probe.write_text(
        "from . import world\nimport os\n\ndef f():\n    from optimize.design import design\n"
    )
    assert {"render.world", "optimize.design", "os"} <= _imports(probe, "render.probe")
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b"}, "b": set()}) == []


def _find_cycle(edges: dict) -> list:
    state: dict = {}
    found: list = []

    def visit(m, stack):
        state[m] = 1
        for d in sorted(edges[m]):
            if state.get(d) == 1:
                found.extend([*stack[stack.index(d) :], d])
                return True
            if d not in state and visit(d, [*stack, d]):
                return True
        state[m] = 2
        return False

    for m in sorted(edges):
        if m not in state and visit(m, [m]):
            break
    return found


def test_command_layer_has_no_circle():
    """Module-level and lazy imports between omnistereo modules form a DAG."""
    mods = {_modname(ROOT / rel): deps for rel, deps in _graph().items() if rel.startswith("omni")}
    edges = {m: {d for d in deps if d in mods and d != m} for m, deps in mods.items()}
    assert len(edges) > 10 and any(edges.values())  # the graph was read
    cycle = _find_cycle(edges)
    assert cycle == [], " -> ".join(cycle)


def _top_imports(path) -> set[str]:
    top = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Import):
            top.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            top.add(node.module.split(".")[0])
    return top


def test_the_console_script_imports_only_the_standard_library_first():
    """cli.py's top imports nothing of the project or a third party but the package itself,
    whose ``__init__`` imports only the standard library: a Ctrl-C during the imports then
    lands inside main's handler (omnistereo: interrupted)."""
    top = _top_imports(ROOT / "omnistereo" / "cli.py")
    assert top <= {"__future__", "os", "signal", "sys", "omnistereo"}, top
    assert _top_imports(ROOT / "omnistereo" / "__init__.py") <= {"_signal", "sys"}


#: the camera package's floors, bottom first: a module imports only those below it
CAMERA_FLOORS = ("ops", "frames", "mei", "hyperbolic", "built")


def test_the_camera_package_is_small_files_in_one_direction():
    """scenes/camera/: no file over 700 lines; frames and ops at the bottom, then Mei's model,
    the designed camera, the built camera (the ``__init__`` gathers them)."""
    pkg = ROOT / "scenes" / "camera"
    long = {f.name: n for f in pkg.glob("*.py") if (n := len(f.read_text().splitlines())) > 700}
    assert long == {}
    for i, floor in enumerate(CAMERA_FLOORS):
        mods = _graph()[f"scenes/camera/{floor}.py"]
        deps = {m.split(".")[2] for m in mods if m.startswith("scenes.camera.")}
        assert deps <= set(CAMERA_FLOORS[:i]), (floor, deps)


#: the command layer's loose modules: the CLI, the console and the page kit; evaluate's three
#: modules stay until they move into their own package
TOP_LEVEL = {"__init__.py", "cli.py", "console.py", "html.py"}
NOT_YET_PACKAGED = {"pipeline.py", "report.py", "report_html.py"}


def test_the_command_layer_top_level_is_packages():
    loose = {f.name for f in (ROOT / "omnistereo").glob("*.py")}
    assert loose - TOP_LEVEL - NOT_YET_PACKAGED == set()
    assert {"calibration", "tolerance", "preview", "dataset", "commands"} <= {
        d.name for d in (ROOT / "omnistereo").iterdir() if (d / "__init__.py").is_file()
    }


def test_every_command_module_has_the_same_shape():
    """Each command is ``add_parser(sub)`` + ``run(args)`` (cli.py calls nothing else)."""
    from omnistereo.commands import COMMANDS

    for name, (module, _help) in COMMANDS.items():
        tree = ast.parse((ROOT / (module.replace(".", "/") + ".py")).read_text())
        defs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert {"add_parser", "run"} <= defs, (name, sorted(defs))
        assert not {d for d in defs if d.startswith("cmd_") or d == "add_parsers"}, name


#: the occluders' segment tests, written once in scenes/occlusion.py (a board's own is
#: scenes.targets.Checkerboard.segments_hit)
VISIBILITY = {
    "box_blocked",
    "mesh_blocked",
    "segments_hit_triangles",
    "segments_hit_cylinder",
    "props_blocked",
    "bodies_blocked",
    "rig_visibility",
}


def test_visibility_geometry_is_written_once():
    """No module but scenes/occlusion.py defines the visibility geometry (render labels, the
    dataset, evaluate and coverage import it from there)."""
    where: dict = {name: [] for name in VISIBILITY}
    for pkg in PACKAGES:
        for f in _files(pkg):
            for node in ast.walk(ast.parse(f.read_text())):
                if isinstance(node, ast.FunctionDef) and node.name in VISIBILITY:
                    where[node.name].append(str(f.relative_to(ROOT)))
    assert where == {name: ["scenes/occlusion.py"] for name in VISIBILITY}
