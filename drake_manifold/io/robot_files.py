"""A user's robot from its URDF or SDFormat file, ready for a skill: package paths, a welded
base, locked joints (URDF ``<mimic>`` followers included) and STL meshes.

Real robot descriptions need three things Drake's parser does not do by itself: STL meshes
(Drake computes convex hulls of collision meshes only for ``.obj``, ``.vtk`` and ``.gltf``
once a SceneGraph is attached), joints the skill does not move (a gripper's fingers, often
coupled by ``<mimic>``, which Drake turns into a coupler constraint that inverse kinematics
ignores), and a stream of parser warnings about tags it skips. :func:`add_robot_file` edits
the description before Drake parses it: locked joints become fixed joints at their locked
position, STL meshes are converted to OBJ files in a cache folder, and the parser's warnings
are collected and summarised in one line. Rationale: docs/DESIGN.md §9.
"""

from __future__ import annotations

import hashlib
import logging
import os
import struct
import warnings
import xml.etree.ElementTree as ET
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser

from drake_manifold.errors import DataFileError, InputError
from drake_manifold.io.files import write_atomic_bytes


class RobotFileWarning(UserWarning):
    """Drake's parser skipped parts of a robot file (the summary of its warnings)."""


@dataclass
class RobotFile:
    """What :func:`add_robot_file` added to a plant, and what it changed to get there.

    ``models``: the model instances parsed; ``locked_joints``: every joint made fixed, with
    the position (rad or m) it was locked at, mimic followers included; ``converted_meshes``:
    each STL file and the OBJ file used instead; ``notes``: one line per other change or
    caveat; ``parser_warnings``: every warning of Drake's parser, in order.
    """

    path: Path
    models: list = field(default_factory=list)
    locked_joints: dict[str, float] = field(default_factory=dict)
    converted_meshes: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    parser_warnings: list[str] = field(default_factory=list)


def default_mesh_cache() -> Path:
    """Where converted meshes go: ``$XDG_CACHE_HOME/drake-manifold/meshes`` (``~/.cache`` when
    unset). Files are named by the content of their source, so a cache is never stale."""
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "drake-manifold" / "meshes"


def add_robot_file(
    plant,
    path: str | os.PathLike,
    *,
    package_paths: Mapping[str, str | os.PathLike] | None = None,
    weld_base: str | None = None,
    locked_joints: Mapping[str, float] | Sequence[str] = (),
    mesh_cache: str | os.PathLike | None = None,
) -> RobotFile:
    """Parse the URDF or SDFormat file ``path`` into ``plant`` (not yet finalized).

    ``package_paths`` maps package names to folders, for ``package://`` URIs (a folder may
    also hold a ``package.xml``). ``weld_base`` names the body (link) welded to the world at
    the origin. ``locked_joints`` names the joints held fixed, at 0 or at the position given
    (rad for revolute joints, m for prismatic ones); a URDF ``<mimic>`` follower of a locked
    joint is locked where its multiplier and offset put it. When the plant has a SceneGraph,
    STL meshes are converted to OBJ files in ``mesh_cache`` (:func:`default_mesh_cache`).
    Drake's parser warnings are summarised in one :class:`RobotFileWarning`.

    Raises :class:`InputError` for a missing file, an unknown package, joint or base link, and
    :class:`DataFileError` for a file that does not parse.
    """
    path = Path(path)
    if path.suffix.lower() not in (".urdf", ".sdf"):
        raise InputError(f"robot file {path}: give a .urdf or .sdf file")
    if not path.is_file():
        raise InputError(f"no such robot file: {path}")
    result = RobotFile(path=path)
    parser = Parser(plant)
    _add_packages(parser, package_paths or {})
    root = _parse_xml(path)
    locks = _lock_positions(locked_joints)
    if locks and path.suffix.lower() != ".urdf":
        raise InputError(
            f"robot file {path}: locked_joints is for URDF files; in SDFormat, give the joint "
            'type="fixed"'
        )
    _lock_joints(root, locks, path, result)
    convert = plant.geometry_source_is_registered()
    cache = Path(mesh_cache) if mesh_cache is not None else default_mesh_cache()
    _rewrite_meshes(root, path, parser.package_map(), cache if convert else None, result)
    text = ET.tostring(root, encoding="unicode")
    result.models = _parse_collecting_warnings(parser, text, path, result)
    if weld_base is not None:
        _weld(plant, weld_base, result.models, path)
    _summarise_warnings(result)
    return result


def _add_packages(parser: Parser, package_paths: Mapping[str, str | os.PathLike]) -> None:
    package_map = parser.package_map()
    for name, folder in package_paths.items():
        folder = Path(folder)
        if not folder.is_dir():
            raise InputError(f"package {name!r}: no such folder {folder}")
        if package_map.Contains(name):
            package_map.Remove(name)
        package_map.Add(name, str(folder.resolve()))


def _parse_xml(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except (ET.ParseError, UnicodeDecodeError) as exc:
        raise DataFileError(f"robot file {path} is not well-formed XML: {exc}") from exc


def _lock_positions(locked_joints: Mapping[str, float] | Sequence[str]) -> dict[str, float]:
    if isinstance(locked_joints, str):
        raise InputError("locked_joints must be a list of joint names or a name → position map")
    if isinstance(locked_joints, Mapping):
        items = dict(locked_joints)
    else:
        items = {name: 0.0 for name in locked_joints}
    for name, value in items.items():
        if not np.isfinite(float(value)):
            raise InputError(f"locked joint {name!r}: position must be finite, got {value!r}")
    return {name: float(value) for name, value in items.items()}


def _lock_joints(root: ET.Element, locks: dict[str, float], path: Path, result: RobotFile) -> None:
    """Make each locked joint (and each mimic follower of one) a fixed joint at its position."""
    joints = {joint.get("name"): joint for joint in root.iter("joint")}
    unknown = sorted(set(locks) - set(joints))
    if unknown:
        raise InputError(
            f"robot file {path} has no joint {unknown[0]!r}; its joints: {sorted(joints)}"
        )
    locks = dict(locks)
    for name, joint in joints.items():
        mimic = joint.find("mimic")
        if mimic is None:
            continue
        leader = mimic.get("joint")
        if leader in locks and name not in locks:
            multiplier = float(mimic.get("multiplier", 1.0))
            locks[name] = multiplier * locks[leader] + float(mimic.get("offset", 0.0))
        elif name not in locks:
            result.notes.append(
                f"joint {name!r} mimics {leader!r}: Drake couples them in simulation, but "
                "inverse kinematics moves them independently; lock both if the skill does not "
                "use them"
            )
    for name, position in locks.items():
        _make_fixed(joints[name], position, path)
        result.locked_joints[name] = position


def _make_fixed(joint: ET.Element, position: float, path: Path) -> None:
    kind = joint.get("type")
    if kind == "fixed":
        return
    if kind not in ("revolute", "continuous", "prismatic"):
        raise InputError(
            f"robot file {path}: joint {joint.get('name')!r} is {kind}; only revolute, "
            "continuous and prismatic joints can be locked"
        )
    axis_element = joint.find("axis")
    axis = np.array([1.0, 0.0, 0.0])
    if axis_element is not None:
        axis = _floats(axis_element.get("xyz", "1 0 0"))
        axis = axis / np.linalg.norm(axis)
    if kind == "prismatic":
        motion = RigidTransform(position * axis)
    else:
        motion = RigidTransform(AngleAxis(position, axis), np.zeros(3))
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    X_PJ = RigidTransform(
        RollPitchYaw(_floats(origin.get("rpy", "0 0 0"))), _floats(origin.get("xyz", "0 0 0"))
    )
    X = X_PJ.multiply(motion)
    origin.set("xyz", " ".join(repr(float(v)) for v in X.translation()))
    origin.set("rpy", " ".join(repr(float(v)) for v in RollPitchYaw(X.rotation()).vector()))
    for tag in ("axis", "limit", "dynamics", "mimic", "safety_controller", "calibration"):
        for child in joint.findall(tag):
            joint.remove(child)
    joint.set("type", "fixed")


def _floats(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split()])


def _rewrite_meshes(
    root: ET.Element, path: Path, package_map, cache: Path | None, result: RobotFile
) -> None:
    """Point every mesh at an absolute file (the file is parsed from a string), converting
    STL to OBJ when ``cache`` is given."""
    for mesh in root.iter("mesh"):
        attribute = "filename" if mesh.get("filename") is not None else None
        holder = mesh if attribute else mesh.find("uri")
        uri = mesh.get("filename") if attribute else (holder.text if holder is not None else None)
        if not uri:
            continue
        source = _resolve_uri(uri.strip(), path.parent, package_map, path)
        target = source
        if cache is not None and source.suffix.lower() == ".stl":
            target = _stl_as_obj(source, cache)
            result.converted_meshes[str(source)] = str(target)
        if attribute:
            mesh.set("filename", target.as_uri())
        else:
            holder.text = target.as_uri()


def _resolve_uri(uri: str, folder: Path, package_map, path: Path) -> Path:
    parsed = urlparse(uri)
    if parsed.scheme in ("package", "model"):
        if not package_map.Contains(parsed.netloc):
            raise InputError(
                f"robot file {path} uses package {parsed.netloc!r}; give its folder in "
                "package_paths (the CLI: --package NAME=FOLDER)"
            )
        resolved = Path(package_map.GetPath(parsed.netloc)) / parsed.path.lstrip("/")
    elif parsed.scheme == "file":
        resolved = Path(parsed.path)
    elif parsed.scheme == "":
        resolved = (folder / uri).resolve()
    else:
        raise InputError(f"robot file {path}: mesh URI {uri!r} has an unsupported scheme")
    if not resolved.is_file():
        raise InputError(f"robot file {path}: mesh {uri!r} not found (looked at {resolved})")
    return resolved


def _stl_as_obj(source: Path, cache: Path) -> Path:
    data = source.read_bytes()
    target = cache / f"{hashlib.sha256(data).hexdigest()[:32]}.obj"
    if not target.is_file():
        vertices, faces = read_stl(data, source)
        lines = [f"# converted from {source.name} by drake-manifold"]
        lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices.tolist()]
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces.tolist()]
        write_atomic_bytes(target, ("\n".join(lines) + "\n").encode())
    return target


def read_stl(data: bytes, source: str | os.PathLike = "STL data") -> tuple[np.ndarray, np.ndarray]:
    """The vertices ``(n, 3)`` and triangles ``(m, 3)`` (vertex indices) of binary or ASCII
    STL ``data``; vertices shared by triangles are merged."""
    if len(data) >= 84:
        (count,) = struct.unpack_from("<I", data, 80)
        if len(data) == 84 + 50 * count:
            records = np.frombuffer(data, dtype=_STL_RECORD, count=count, offset=84)
            corners = records["corners"].reshape(-1, 3).astype(float)
            return _merge(corners, source)
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError as exc:
        raise DataFileError(f"{source} is neither binary nor ASCII STL") from exc
    corners = [line.split()[1:4] for line in text.splitlines() if line.strip().startswith("vertex")]
    try:
        array = np.array(corners, dtype=float).reshape(-1, 3)
    except ValueError as exc:
        raise DataFileError(f"{source}: malformed ASCII STL vertex lines") from exc
    return _merge(array, source)


_STL_RECORD = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


def _merge(corners: np.ndarray, source) -> tuple[np.ndarray, np.ndarray]:
    if len(corners) == 0 or len(corners) % 3 or not np.all(np.isfinite(corners)):
        raise DataFileError(f"{source}: no triangles, or non-finite vertices")
    vertices, index = np.unique(corners, axis=0, return_inverse=True)
    return vertices, index.reshape(-1, 3)


class _Collect(logging.Filter):
    def __init__(self):
        super().__init__()
        self.messages: list[str] = []

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno >= logging.WARNING:
            self.messages.append(record.getMessage())
            return False
        return True


def _parse_collecting_warnings(parser: Parser, text: str, path: Path, result: RobotFile) -> list:
    collect = _Collect()
    logger = logging.getLogger("drake")
    logger.addFilter(collect)
    try:
        return parser.AddModelsFromString(text, path.suffix.lower().lstrip("."))
    except RuntimeError as exc:
        raise DataFileError(f"cannot parse robot file {path}: {exc}") from exc
    finally:
        logger.removeFilter(collect)
        result.parser_warnings = collect.messages


def _weld(plant, base: str, models: list, path: Path) -> None:
    for model in models:
        if plant.HasBodyNamed(base, model):
            plant.WeldFrames(plant.world_frame(), plant.GetBodyByName(base, model).body_frame())
            return
    raise InputError(f"robot file {path} has no link {base!r} to weld to the world")


def _summarise_warnings(result: RobotFile) -> None:
    if not result.parser_warnings:
        return
    kinds = Counter(message.split("warning: ", 1)[-1] for message in result.parser_warnings)
    common, count = kinds.most_common(1)[0]
    spread = "all" if len(kinds) == 1 else f"{len(kinds)} kinds; most often, {count}×"
    warnings.warn(
        f"{result.path.name}: Drake's parser warned {len(result.parser_warnings)} times "
        f"({spread}: {common}); all of them are in RobotFile.parser_warnings",
        RobotFileWarning,
        stacklevel=3,
    )
