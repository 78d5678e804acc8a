"""The API reference (docs/api) builds from the docstrings with warnings as errors, has one
page per package face, and documents every name of every face's ``__all__`` exactly once
(each later face that exports it links there)."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import re
import subprocess
import sys
import zlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "api"


def _faces() -> set[str]:
    """Every package of drake_manifold whose ``__init__.py`` has an ``__all__``."""
    faces = set()
    for init in (ROOT / "drake_manifold").rglob("__init__.py"):
        tree = ast.parse(init.read_text())
        if any(
            isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "__all__" for t in n.targets)
            for n in tree.body
        ):
            faces.add(".".join(init.parent.relative_to(ROOT).parts))
    return faces


def _inventory(path: Path) -> dict[str, str]:
    """``name -> uri`` of the Python objects in a Sphinx ``objects.inv`` (version 2)."""
    raw = path.read_bytes()
    header_end = 0
    for _ in range(4):
        header_end = raw.index(b"\n", header_end) + 1
    out = {}
    for line in zlib.decompress(raw[header_end:]).decode().splitlines():
        match = re.match(r"(\S+)\s+py:\w+\s+-?\d+\s+(\S+)", line)
        if match:
            name, uri = match.groups()
            out[name] = uri.replace("$", name)
    return out


def test_every_face_has_a_page_in_the_index():
    faces = _faces()
    pages = {p.stem: p.read_text() for p in DOCS.glob("drake_manifold*.rst")}
    assert set(pages) == faces
    for face, text in pages.items():
        assert f".. face:: {face}\n" in text
    toctree = set(
        re.findall(r"^   (drake_manifold[\w.]*)$", (DOCS / "index.rst").read_text(), re.M)
    )
    assert toctree == faces
    spec = importlib.util.spec_from_file_location("faces_ext", DOCS / "_ext" / "faces.py")
    ext = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ext)
    assert set(ext.FACES) == faces and len(ext.FACES) == len(faces)


@pytest.fixture(scope="module")
def build(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """The reference built once into a temporary folder, as the README says to build it."""
    assert importlib.util.find_spec("sphinx"), "the API reference needs: pip install -e '.[docs]'"
    out = tmp_path_factory.mktemp("api_html")
    done = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-E", "-q", "-b", "html",
         str(DOCS), str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    return out, done


@pytest.fixture(scope="module")
def built(build) -> Path:
    out, done = build
    if done.returncode != 0:
        pytest.fail("the API reference does not build (see its own test)")
    return out


def test_the_api_reference_builds_without_a_warning(build):
    built, done = build
    assert done.returncode == 0, done.stderr[-5000:]
    assert "WARNING" not in done.stderr and "ERROR" not in done.stderr, done.stderr[-5000:]
    assert {p.stem for p in built.glob("drake_manifold*.html")} == _faces()
    planner_page = (built / "drake_manifold.humanoid.html").read_text()
    # Drake's `pydrake_system` blocks in the systems' docstrings become port lists.
    assert "ManifoldStepPlanner input ports: plant_state, footsteps" in planner_page


def test_every_exported_name_is_documented_once(built):
    inventory = _inventory(built / "objects.inv")
    faces = sorted(_faces())
    # One object under one name (an alias such as ``Baseline = PoseModel`` is another name).
    exporters: dict[tuple[str, int], list[tuple[str, str]]] = {}
    for face in faces:
        module = importlib.import_module(face)
        for name in module.__all__:
            exporters.setdefault((name, id(getattr(module, name))), []).append((face, name))
    missing, twice, unlinked = [], [], []
    for names in exporters.values():
        documented = [f"{f}.{n}" for f, n in names if f"{f}.{n}" in inventory]
        if not documented:
            missing.append(names[0])
        elif len(documented) > 1:
            twice.append(documented)
        else:
            target = inventory[documented[0]]
            for face, _ in names:
                page = (built / f"{face}.html").read_text()
                here = target.startswith(f"{face}.html#")
                if not here and f'href="{target}"' not in page:
                    unlinked.append((face, documented[0]))
    assert missing == [] and twice == [] and unlinked == []
