"""The layering of docs/adr/0009, enforced: every import of the core and the app, inside functions too, runs down
the layers, and no two modules import each other, directly or round a circle.

The layers, bottom first (a package may import its own modules and any package on a lower floor; two packages
on one floor do not import each other):
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Floor of each top-level part of the code, bottom first (docs/adr/0009). A module not named here is refused.
LAYERS: dict[str, int] = {
    "hierface_core": 0, "hierface_core.errors": 0,
    "hierface_core.checks": 1, "hierface_core.progress": 1,
    "hierface_core.settings": 2,
    "hierface_core.files": 3,
    "hierface_core.appearance": 4,
    "hierface_core.speech": 5,
    "hierface_core.speech_appearance": 6,
    "hierface_core.synthesis": 7,
    "hierface_core.workflows": 8,
    "hierface_core.annotation": 9, "hierface_core.evaluation": 9,
    "hierface_core.sample": 10,
    "hierface_core.cli": 11,
    "app": 12,
}
#: What the core never imports: the GUI's toolkits.
GUI_MODULES = ("PySide6", "pyqtgraph", "app")


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, root: Path) -> list[tuple[int, str]]:
    """Every import in ``path`` (module level, inside functions, under TYPE_CHECKING): (line, absolute module).

    ``from P import n`` counts as an import of ``P.n`` when ``P/n.py`` or ``P/n/`` exists (a submodule), else of
    ``P``; relative imports are made absolute.
    """
    me = module_name(path, root)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for a in node.names:
                sub = root.joinpath(*f"{target}.{a.name}".split("."))
                is_module = sub.with_suffix(".py").is_file() or sub.is_dir()
                out.append((node.lineno, f"{target}.{a.name}" if is_module else target))
    return out


def floor_of(module: str) -> tuple[str, int] | None:
    """The part of the code ``module`` belongs to and its floor; None for a module outside the project."""
    if module.split(".")[0] not in ("hierface_core", "app"):
        return None
    parts = module.split(".")
    key = parts[0] if parts[0] == "app" or len(parts) == 1 else ".".join(parts[:2])
    if key not in LAYERS:
        raise KeyError(module)
    return key, LAYERS[key]


def project_modules(root: Path) -> dict[str, Path]:
    return {module_name(p, root): p for top in ("hierface_core", "app") for p in sorted((root / top).rglob("*.py"))}


def layering_faults(root: Path) -> list[str]:
    """Every import of ``root``'s core and app that breaks the layers, as ``file:line: what``."""
    faults = []
    for me, path in project_modules(root).items():
        where = path.relative_to(root)
        try:
            part, floor = floor_of(me)
        except KeyError:
            faults.append(f"{where}: {me} is on no floor of the layering (tests/test_layering.py LAYERS)")
            continue
        for line, target in sorted(set(imports_of(path, root))):
            if part != "app" and target.split(".")[0] in GUI_MODULES:
                faults.append(f"{where}:{line}: the core imports {target}")
                continue
            try:
                theirs = floor_of(target)
            except KeyError:
                faults.append(f"{where}:{line}: {target} is on no floor of the layering")
                continue
            if theirs is None or theirs[0] == part or theirs[0] == "hierface_core":
                continue
            if theirs[1] >= floor:
                faults.append(f"{where}:{line}: {part} (floor {floor}) imports {target} (floor {theirs[1]}): "
                              f"{'upward' if theirs[1] > floor else 'across one floor'}")
    return faults


def import_circles(root: Path) -> list[list[str]]:
    """The circles of imports between the project's modules (strongly connected parts of two or more)."""
    modules = project_modules(root)
    graph = {m: set() for m in modules}
    for me, path in modules.items():
        for _, target in imports_of(path, root):
            while target and target not in modules:
                target = target.rpartition(".")[0]
            # a package's __init__ is a docstring (docs/adr/0009): importing a submodule is not importing it
            if target and target != me and not modules[target].name == "__init__.py":
                graph[me].add(target)
    index, low, stack, on_stack, circles, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                part.append(w)
                if w == v:
                    break
            if len(part) > 1:
                circles.append(sorted(part))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return circles


def test_every_import_runs_down_the_layers():
    faults = layering_faults(ROOT)
    assert not faults, "imports that break docs/adr/0009's layering:\n" + "\n".join(faults)


def test_no_two_modules_import_each_other_round_a_circle():
    circles = import_circles(ROOT)
    assert not circles, "import circles:\n" + "\n".join(" <-> ".join(c) for c in circles)


def test_every_package_init_is_a_docstring_alone():
    """No re-exports (docs/adr/0009): each name has one import path, and importing a package does no work."""
    busy = []
    for path in [*ROOT.joinpath("hierface_core").rglob("__init__.py"), *ROOT.joinpath("app").rglob("__init__.py")]:
        body = ast.parse(path.read_text(encoding="utf-8")).body
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
            body = body[1:]
        if path.parent == ROOT / "hierface_core":     # the package's face: its version
            body = [n for n in body if not (isinstance(n, ast.Assign) and n.targets[0].id == "__version__")]
        if body:
            busy.append(str(path.relative_to(ROOT)))
    assert not busy, f"package __init__ files that do more than hold a docstring: {busy}"


def _plant(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    for top in ("hierface_core", "app"):
        (tmp_path / top).mkdir(exist_ok=True)
        for folder in [tmp_path / top, *(p for p in (tmp_path / top).rglob("*") if p.is_dir())]:
            (folder / "__init__.py").touch()
    return tmp_path


@pytest.mark.parametrize("text, needle", [
    ("from hierface_core.synthesis.render import FrameRenderer\n", "upward"),
    ("def f():\n    from hierface_core.synthesis import render\n", "upward"),       # inside a function
    ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import hierface_core.synthesis.render\n", "upward"),
    ("from hierface_core.annotation import asm\n", "upward"),
    ("import PySide6.QtCore\n", "the core imports PySide6.QtCore"),
    ("from app import session\n", "the core imports app.session"),
])
def test_a_planted_upward_import_is_found(tmp_path, text, needle):
    root = _plant(tmp_path, {"hierface_core/files/planted.py": text,
                             "hierface_core/synthesis/render.py": "", "hierface_core/annotation/asm.py": "",
                             "app/session.py": ""})
    faults = layering_faults(root)
    assert len(faults) == 1 and "hierface_core/files/planted.py" in faults[0] and needle in faults[0], faults


def test_an_import_across_one_floor_and_an_unplaced_module_are_found(tmp_path):
    root = _plant(tmp_path, {"hierface_core/annotation/a.py": "from hierface_core.evaluation import e\n",
                             "hierface_core/evaluation/e.py": "", "hierface_core/newstage/x.py": ""})
    faults = layering_faults(root)
    assert any("across one floor" in f for f in faults) and any("on no floor" in f for f in faults), faults


def test_a_planted_circle_is_found(tmp_path):
    root = _plant(tmp_path, {"hierface_core/files/a.py": "def f():\n    from hierface_core.files import b\n",
                             "hierface_core/files/b.py": "from hierface_core.files.c import x\n",
                             "hierface_core/files/c.py": "from . import a\nx = 1\n"})
    assert import_circles(root) == [["hierface_core.files.a", "hierface_core.files.b", "hierface_core.files.c"]]
