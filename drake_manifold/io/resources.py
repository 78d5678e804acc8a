"""Where the shipped robot and world models live, and how parsers find them.

The models sit in the ``sdf/`` folder of the source tree, installed as the package
``drake_manifold.sdf`` with a ``package.xml``, so ``package://drake_manifold/...`` URLs
resolve from a checkout and from an installed (non-editable) wheel alike.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from pydrake.multibody.parsing import Parser

from drake_manifold.errors import DataFileError

PACKAGE_NAME = "drake_manifold"


def models_dir() -> Path:
    """The folder holding ``package.xml`` and the shipped ``.sdf`` models."""
    try:
        return Path(str(files("drake_manifold.sdf")))
    except ModuleNotFoundError:
        # Imported straight from a source checkout that is not installed: sdf/ sits beside
        # the package folder.
        return Path(__file__).resolve().parent.parent / "sdf"


def model_url(file_name: str) -> str:
    """``package://`` URL of a shipped model, e.g. ``model_url("khr1hv.sdf")``."""
    if not (models_dir() / file_name).is_file():
        raise DataFileError(f"no shipped model {file_name!r} in {models_dir()}")
    return f"package://{PACKAGE_NAME}/{file_name}"


def ConfigureParser(parser: Parser) -> Parser:  # the name manipulation uses
    """Register the ``drake_manifold`` package with ``parser`` (strict parsing on)."""
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(models_dir() / "package.xml"))
    parser.SetStrictParsing()
    return parser
