"""``drake-manifold view``: a shipped or user model in Meshcat with joint sliders."""

from __future__ import annotations

import argparse
from pathlib import Path

from drake_manifold.cli._common import output_file
from drake_manifold.utils import check_distinct_files, check_output_file


def add_commands(commands) -> None:
    """Register ``view`` on the top-level subparsers."""
    view = commands.add_parser(
        "view", help="show a shipped or user model in Meshcat with joint sliders"
    )
    view.add_argument(
        "model", nargs="?", default="khr1hv", help="a shipped model's name or a .sdf/.urdf file"
    )
    view.add_argument("--html", type=output_file, default=None, help="write a static page instead")
    view.add_argument(
        "--package",
        type=package_path,
        action="append",
        default=[],
        metavar="NAME=FOLDER",
        help="where package://NAME/ URIs of a user's file point (repeat for more packages)",
    )
    view.add_argument("--weld", default=None, metavar="LINK", help="weld this link to the world")
    view.set_defaults(run=run)


def package_path(text: str) -> tuple[str, Path]:
    """``argparse`` type of ``NAME=FOLDER`` (a package's name and its folder)."""
    name, sep, folder = text.partition("=")
    if not sep or not name.strip() or not folder.strip():
        raise argparse.ArgumentTypeError(f"give NAME=FOLDER, got {text!r}")
    return name.strip(), Path(folder)


def register_shipped_views() -> None:
    """Register the wings' views of their shipped robots with the viewer: the humanoid's
    own page, the planar arm seen from above in its convenience pose (not a line edge-on)."""
    from drake_manifold.arm import DEFAULT_Q_C
    from drake_manifold.humanoid import view_khr1hv
    from drake_manifold.visualization import register_pose, register_view

    register_view("khr1hv", view_khr1hv)
    register_pose("three_link_arm", "top", DEFAULT_Q_C)


def run(args) -> int:
    """``view``: serve the model (live), or write a static page with ``--html``."""
    from drake_manifold.visualization import view_model

    register_shipped_views()
    if args.html is not None:
        check_output_file(args.html, "--html")
        # A model given as a file is an input the page must not overwrite.
        model = Path(args.model) if Path(args.model).suffix else None
        check_distinct_files({"--html": args.html}, {"the model file": model})
    path = view_model(
        args.model, html=args.html, package_paths=dict(args.package), weld_base=args.weld
    )
    if path is not None:
        print(f"wrote {path}")
    return 0
