"""The package's house rules, checked on the source with ``ast`` (no import of the package):
no import cycles, no module reaching into another's private names, short modules and
functions, documents and tools importing only from the package faces, a light humanoid face,
and a README architecture section that matches the tree."""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "drake_manifold"
#: Longest module and function outside the tests (lines).
MAX_MODULE_LINES = 800
MAX_FUNCTION_LINES = 120


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
PACKAGES = {name for name, path in MODULES.items() if path.name == "__init__.py"}


def _imports(tree: ast.AST, module: str) -> Iterator[tuple[str, list[str], int]]:
    """``(imported module, names, line)`` of every import in ``tree``, function-local ones
    included; relative imports resolved against ``module``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, [], node.lineno
        elif isinstance(node, ast.ImportFrom):
            target = node.module or ""
            if node.level:
                base = module.split(".")
                if module not in PACKAGES:
                    base = base[:-1]
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([target] if target else []))
            yield target, [a.name for a in node.names], node.lineno


def _edges(module: str, path: Path) -> set[str]:
    """The package's modules that ``module`` imports (``from pkg import sub`` counts as an
    import of ``pkg.sub`` when ``sub`` is a module, else of the face ``pkg``)."""
    out = set()
    for target, names, _ in _imports(ast.parse(path.read_text()), module):
        if not target.startswith("drake_manifold"):
            continue
        subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in MODULES]
        out.update(subs)
        if target in MODULES and len(subs) < max(len(names), 1):
            out.add(target)
    out.discard(module)
    return out


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_the_package_has_no_import_cycle():
    graph = {name: _edges(name, path) for name, path in MODULES.items()}
    assert _cycles(graph) == []


def test_cycle_detection_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_reaches(source: str, module: str, where: str) -> list[str]:
    """Imports in ``source`` (module ``module``, shown as ``where``) of another module's
    private name, or of a private module from outside the package that holds it."""
    bad = []
    for target, names, line in _imports(ast.parse(source), module):
        if not target.startswith("drake_manifold"):
            continue
        for name in names:
            full = f"{target}.{name}"
            if _is_private(name) and full not in MODULES:
                bad.append(f"{where}:{line} imports {full}")
        for dotted in [target] + [f"{target}.{n}" for n in names if f"{target}.{n}" in MODULES]:
            parts = dotted.split(".")
            for i, part in enumerate(parts):
                owner = ".".join(parts[:i])
                if _is_private(part) and not (module == owner or module.startswith(owner + ".")):
                    bad.append(f"{where}:{line} reaches into {dotted}")
                    break
    return bad


def test_no_module_imports_another_modules_private_names():
    files = list(MODULES.items()) + [
        (f"tools.{p.stem}", p) for p in sorted((ROOT / "tools").glob("*.py"))
    ]
    bad = [
        b
        for module, path in files
        for b in _private_reaches(path.read_text(), module, str(path.relative_to(ROOT)))
    ]
    assert bad == []


def test_private_reach_is_detected():
    assert _private_reaches("from drake_manifold.x import _name", "tests.probe", "probe")
    assert _private_reaches("from drake_manifold.a._shared import f", "drake_manifold.b.m", "m")
    assert not _private_reaches("from drake_manifold.a._shared import f", "drake_manifold.a.m", "m")


def _python_files_outside_tests() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py")) + sorted((ROOT / "tools").glob("*.py"))


def test_modules_and_functions_are_short():
    long_modules = [
        f"{p.relative_to(ROOT)}: {n} lines"
        for p in _python_files_outside_tests()
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES
    ]
    long_functions = []
    for path in _python_files_outside_tests():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    long_functions.append(f"{path.relative_to(ROOT)}:{node.name}: {length} lines")
    assert long_modules == [] and long_functions == []


# --- documents, notebooks and tools import from the faces -----------------------------------
def _face_names(package: str) -> set[str]:
    """The names a face lists in its ``__all__`` (read from the source)."""
    tree = ast.parse(MODULES[package].read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets
        ):
            return {ast.literal_eval(e) for e in node.value.elts}
    return set()


def _face_violations(source: str, where: str) -> list[str]:
    bad = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("drake_manifold") and alias.name not in PACKAGES:
                    bad.append(f"{where}: import {alias.name} (not a face)")
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("drake_manifold"):
            if node.module not in PACKAGES:
                bad.append(f"{where}: from {node.module} (not a face)")
                continue
            exported = _face_names(node.module)
            for alias in node.names:
                if alias.name not in exported:
                    bad.append(f"{where}: {alias.name} is not in {node.module}.__all__")
    return bad


def _document_sources() -> Iterator[tuple[str, str]]:
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    for doc in docs:
        for i, block in enumerate(re.findall(r"```python\n(.*?)```", doc.read_text(), re.S)):
            yield f"{doc.relative_to(ROOT)} block {i + 1}", block
    for notebook in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(notebook.read_text())["cells"]
        code = [c for c in cells if c["cell_type"] == "code"]
        for i, cell in enumerate(code):
            source = "".join(cell["source"])
            source = "\n".join(
                line for line in source.splitlines() if not line.startswith(("%", "!"))
            )
            yield f"{notebook.relative_to(ROOT)} cell {i + 1}", source
    for folder in ("tools", "examples"):
        for script in sorted((ROOT / folder).glob("*.py")):
            yield str(script.relative_to(ROOT)), script.read_text()


def test_documents_notebooks_and_tools_import_only_from_the_faces():
    bad = [b for where, source in _document_sources() for b in _face_violations(source, where)]
    assert bad == []


def test_a_deep_import_is_refused():
    assert _face_violations("from drake_manifold.planning.geodesic import GeodesicPlanner", "x")
    assert _face_violations("from drake_manifold.visualization import figures", "x")
    assert not _face_violations("from drake_manifold import GeodesicPlanner", "x")


def test_importing_the_humanoid_face_stays_light():
    code = (
        "import sys, drake_manifold.humanoid as h; h.JOINT_NAMES; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in "
        "('dask', 'distributed', 'joblib', 'matplotlib') or 'meshcat' in m))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert out.stdout.strip() == "[]"


# --- the README's architecture section ------------------------------------------------------
def _architecture_tree() -> str:
    readme = (ROOT / "README.md").read_text()
    section = re.search(r"^## Architecture\n(.*?)(?=^## |\Z)", readme, re.S | re.M)
    assert section, "README.md has no '## Architecture' section"
    block = re.search(r"```text\n(.*?)```", section.group(1), re.S)
    assert block, "the architecture section has no ```text tree"
    return block.group(1)


def _tree_folders(tree: str) -> set[str]:
    """Folder paths named in an indented tree: ``name/`` entries, nested by indentation."""
    folders, stack = set(), []
    for line in tree.splitlines():
        match = re.match(r"^(\s*)([\w.-]+(?:/[\w.-]+)*)/(?:\s|$)", line)
        if not match:
            continue
        depth = len(match.group(1))
        while stack and stack[-1][0] >= depth:
            stack.pop()
        path = f"{stack[-1][1]}/{match.group(2)}" if stack else match.group(2)
        folders.add(path)
        stack.append((depth, path))
    return folders


def test_the_readme_architecture_matches_the_tree():
    folders = _tree_folders(_architecture_tree())
    missing = sorted(f for f in folders if not (ROOT / f).is_dir())
    subpackages = {
        str(p.parent.relative_to(ROOT)) for p in PACKAGE.rglob("__init__.py") if p.parent != PACKAGE
    }
    unnamed = sorted(subpackages - folders)
    assert missing == [] and unnamed == []
    assert len(_architecture_tree().splitlines()) <= 40


def test_tree_folders_nest_by_indentation():
    tree = "drake_manifold/\n  planning/\n    creases/\n  io/\nsdf/\n"
    assert _tree_folders(tree) == {
        "drake_manifold",
        "drake_manifold/planning",
        "drake_manifold/planning/creases",
        "drake_manifold/io",
        "sdf",
    }


# --- layers ---------------------------------------------------------------------------------
#: The generic stages, in the order data flows through them; each imports only earlier ones.
STAGES = (
    "utils",
    "io",
    "skills",
    "learning",
    "planning",
    "evaluation",
    "baselines",
    "visualization",
)
#: The layers above the stages: the wings, then the benchmarks and the command line.
UPPER = ("pipeline", "arm", "humanoid", "bench", "cli")


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_the_stages_import_only_earlier_stages():
    bad = []
    for module, path in MODULES.items():
        layer = _layer(module)
        if layer not in STAGES:
            continue
        allowed = set(STAGES[: STAGES.index(layer) + 1])
        for target in _edges(module, path):
            if _layer(target) in UPPER or (
                _layer(target) in STAGES and _layer(target) not in allowed
            ):
                bad.append(f"{module} imports {target}")
    assert bad == []
