"""Two Sphinx directives for the API reference.

``.. face:: drake_manifold.humanoid`` documents a package face: its docstring, then every
name in its ``__all__`` (classes with their members, functions, exceptions and constants),
each under the face's own name (``drake_manifold.humanoid.run_walk``), whichever module
defines it. A name that several faces export is documented on the first page of
:data:`FACES` that exports it; the later pages list it with its summary and a link, so that
every object is described once and every cross-reference has one target.
``automodule`` with ``:members:`` and ``:imported-members:`` would document the faces too,
but it describes a re-exported object once per face (duplicate descriptions, an error
under ``-W``) and skips the constants, whose ``#:`` comments live in the defining module.

``.. pydrake_system::`` is the directive with which Drake's own documentation draws a
``LeafSystem``'s ports (the systems' docstrings carry it); here it is a list of the ports.
"""

from __future__ import annotations

import ast
import importlib
import inspect
from pathlib import Path

import yaml
from docutils import nodes
from docutils.statemachine import StringList
from sphinx.pycode import ModuleAnalyzer
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

#: Every face, in the order of the pages: a name is documented on the first face that
#: exports it (the wide faces users import from first, then the stages).
FACES = (
    "drake_manifold",
    "drake_manifold.arm",
    "drake_manifold.humanoid",
    "drake_manifold.skills",
    "drake_manifold.learning",
    "drake_manifold.planning",
    "drake_manifold.planning.creases",
    "drake_manifold.evaluation",
    "drake_manifold.baselines",
    "drake_manifold.visualization",
    "drake_manifold.io",
    "drake_manifold.utils",
    "drake_manifold.bench",
    "drake_manifold.cli",
    "drake_manifold.humanoid.robot",
    "drake_manifold.humanoid.skills",
    "drake_manifold.humanoid.planning",
    "drake_manifold.humanoid.systems",
    "drake_manifold.humanoid.sim",
    "drake_manifold.humanoid.experiment",
)
#: Longest ``repr`` of a constant shown as its value (longer ones are left out).
MAX_VALUE_CHARS = 120


def exported(face: str) -> list[str]:
    """The names in ``face.__all__``, sorted."""
    return sorted(importlib.import_module(face).__all__)


def _key(face: str, name: str) -> tuple[str, int]:
    return name, id(getattr(importlib.import_module(face), name))


def owners() -> dict[tuple[str, int], str]:
    """``(name, id(object)) -> the face whose page indexes it`` (the first that exports it)."""
    out: dict[tuple[str, int], str] = {}
    for face in FACES:
        for name in exported(face):
            out.setdefault(_key(face, name), face)
    return out


def _imported_from(module: str) -> dict[str, str]:
    """``name -> module`` of every absolute ``from module import name`` in ``module``'s
    source, ``TYPE_CHECKING`` blocks included (where a face imports its lazy names)."""
    path = Path(inspect.getfile(importlib.import_module(module)))
    found = {}
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for alias in node.names:
                found[alias.asname or alias.name] = node.module
    return found


def constant_doc(face: str, name: str) -> list[str]:
    """The ``#:`` comment (or the docstring after it) of constant ``name`` where it is
    defined, following the imports from the face, as reST lines; empty when it has none."""
    module, seen = face, set()
    while module not in seen:
        seen.add(module)
        docs = ModuleAnalyzer.for_module(module).find_attr_docs()
        if ("", name) in docs:
            return list(docs["", name])
        module = _imported_from(module).get(name, module)
    return []


def _private_class(cls: type) -> bool:
    """Whether ``cls`` is defined in a private module of the package
    (``drake_manifold.skills._kkt_sensitivity``)."""
    module = getattr(cls, "__module__", "") or ""
    return module.startswith("drake_manifold.") and any(
        part.startswith("_") for part in module.split(".")
    )


def _public_bases(app, name, obj, options, bases) -> None:
    """``autodoc-process-bases``: a class's "Bases" line names its public bases only."""
    bases[:] = [base for base in bases if not _private_class(base)]


def describe(face: str, name: str) -> list[str]:
    """The reST that documents ``face.name``."""
    obj = getattr(importlib.import_module(face), name)
    full = f"{face}.{name}"
    if inspect.isclass(obj):
        kind = "autoexception" if issubclass(obj, BaseException) else "autoclass"
        lines = [f".. {kind}:: {full}", "   :members:", "   :show-inheritance:"]
        if any(_private_class(base) for base in obj.__bases__):
            # The public members of a private mixin (a class's methods kept in a module of
            # their own) are the class's: documented with it, the public bases' left out.
            public = {base.__name__ for base in obj.__mro__[1:] if not _private_class(base)}
            lines.append(f"   :inherited-members: {', '.join(sorted(public))}")
        return [*lines, ""]
    if inspect.isroutine(inspect.unwrap(obj)):  # functions, lru_cache-wrapped ones too
        return [f".. autofunction:: {full}", ""]
    value = repr(obj)
    lines = [f".. py:data:: {name}"]
    if len(value) <= MAX_VALUE_CHARS and "\n" not in value:
        lines.append(f"   :value: {value}")
    doc = constant_doc(face, name)
    return [*lines, "", *(f"   {line}" for line in doc), ""]


def summary(face: str, name: str) -> str:
    """The first paragraph of ``face.name``'s documentation, on one line."""
    obj = getattr(importlib.import_module(face), name)
    documented = inspect.isclass(obj) or inspect.isroutine(inspect.unwrap(obj))
    text = (inspect.getdoc(obj) or "") if documented else "\n".join(constant_doc(face, name))
    return " ".join(text.strip().split("\n\n")[0].split())


class FaceDirective(SphinxDirective):
    """``.. face:: MODULE``: the face's docstring, every name of its ``__all__`` that no
    earlier face exports, and a linked list of the others."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        face = self.arguments[0]
        if face not in FACES:
            raise self.error(f"{face} is not in FACES (docs/api/_ext/faces.py)")
        index = owners()
        lines = [f".. automodule:: {face}", "", f".. py:currentmodule:: {face}", ""]
        elsewhere = []
        for name in exported(face):
            owner = index[_key(face, name)]
            if owner == face:
                lines += describe(face, name)
            else:
                elsewhere.append(f"* :py:obj:`{owner}.{name}`: {summary(face, name)}")
        if elsewhere:
            lines += [".. rubric:: Also exported here, documented on an earlier page", ""]
            lines += [*elsewhere, ""]
        # Rebuild the page when the face's source changes.
        self.env.note_dependency(inspect.getfile(importlib.import_module(face)))
        node = nodes.section()
        node.document = self.state.document
        nested_parse_with_titles(self.state, StringList(lines, source=face), node)
        return node.children


class PydrakeSystemDirective(SphinxDirective):
    """Drake's ``.. pydrake_system::`` block (YAML: ``name``, ``input_ports``,
    ``output_ports``) as a list of the system's ports."""

    has_content = True

    def run(self) -> list[nodes.Node]:
        spec = yaml.safe_load("\n".join(self.content)) or {}
        if not isinstance(spec, dict) or "name" not in spec:
            raise self.error("pydrake_system needs a YAML mapping with a 'name'")
        items = nodes.bullet_list()
        for key, label in (("input_ports", "input ports"), ("output_ports", "output ports")):
            ports = spec.get(key) or []
            if ports:
                text = f"{spec['name']} {label}: " + ", ".join(str(p) for p in ports)
                items += nodes.list_item("", nodes.paragraph(text=text))
        return [items]


def setup(app):
    app.add_directive("face", FaceDirective)
    app.add_directive("pydrake_system", PydrakeSystemDirective)
    app.connect("autodoc-process-bases", _public_bases)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
