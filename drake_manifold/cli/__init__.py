"""The ``drake-manifold`` command line: a thin layer over the library's faces."""

from drake_manifold.cli.main import build_parser, main, version_text

__all__ = ["build_parser", "main", "version_text"]
