"""Faces that load some of their names on first use (PEP 562), so that importing a package
for its light names does not pull in matplotlib, Meshcat or the simulation."""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_names(
    face: str, names: dict[str, str], namespace: dict
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for the face module ``face`` whose globals are
    ``namespace``: each name of ``names`` (name -> the module that defines it) is imported
    on first access and then kept in ``namespace``."""

    def face_getattr(name: str) -> object:
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {face!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def face_dir() -> list[str]:
        return sorted(set(namespace) | set(names))

    return face_getattr, face_dir
