"""Loading a real robot's URDF: STL meshes with a SceneGraph attached, a mimic gripper,
package paths, a welded base, and Drake's parser warnings summarised once."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from drake_manifold.errors import DataFileError, InputError
from drake_manifold.io import RobotFileWarning, add_robot_file, models_dir, read_stl

PACKAGE = models_dir() / "seven_dof_arm"
URDF = PACKAGE / "urdf" / "seven_dof_arm.urdf"
PACKAGES = {"seven_dof_arm": PACKAGE}


def scene_plant():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    return plant


def test_plain_parser_refuses_the_stl_collision_meshes():
    """What a user meets without the loader: Drake refuses STL collision meshes once a
    SceneGraph is attached (the reason the loader converts them)."""
    plant = scene_plant()
    parser = Parser(plant)
    parser.package_map().Add("seven_dof_arm", str(PACKAGE))
    with pytest.raises(RuntimeError, match="stl"):
        parser.AddModels(str(URDF))


def test_urdf_with_stl_meshes_and_mimic_gripper_loads_for_a_skill(tmp_path):
    plant = scene_plant()
    with pytest.warns(RobotFileWarning, match="warned") as caught:
        robot = add_robot_file(
            plant,
            URDF,
            package_paths=PACKAGES,
            weld_base="base_link",
            locked_joints={"finger_left_joint": 0.015},
            mesh_cache=tmp_path,
        )
    plant.Finalize()
    assert len([w for w in caught if issubclass(w.category, RobotFileWarning)]) == 1
    assert plant.num_positions() == 7 and plant.num_constraints() == 0
    # The mimic follower is locked where its multiplier and offset put it.
    assert robot.locked_joints == {"finger_left_joint": 0.015, "finger_right_joint": 0.015}
    assert len(robot.converted_meshes) == 2
    assert all(
        Path(obj).suffix == ".obj" and Path(obj).is_file()
        for obj in robot.converted_meshes.values()
    )
    assert any("safety_controller" in message for message in robot.parser_warnings)
    context = plant.CreateDefaultContext()
    left = plant.GetFrameByName("finger_left").CalcPoseInWorld(context).translation()
    right = plant.GetFrameByName("finger_right").CalcPoseInWorld(context).translation()
    np.testing.assert_allclose(left - right, [0.0, 0.07, 0.0], atol=1e-12)
    hand = plant.GetFrameByName("hand").CalcPoseInWorld(context).translation()
    np.testing.assert_allclose(hand, [0.0, 0.0, 0.1 + 6 * 0.3 + 0.35], atol=1e-12)


def test_kept_mimic_joint_is_noted_and_no_scene_graph_needs_no_conversion(tmp_path):
    plant = MultibodyPlant(0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)
        robot = add_robot_file(plant, URDF, package_paths=PACKAGES, mesh_cache=tmp_path)
    assert robot.converted_meshes == {} and not any(tmp_path.iterdir())
    assert any("finger_right_joint" in note and "mimics" in note for note in robot.notes)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({}, InputError, "package 'seven_dof_arm'.*package_paths"),
        ({"package_paths": PACKAGES, "locked_joints": ["elbow"]}, InputError, "no joint 'elbow'"),
        ({"package_paths": PACKAGES, "weld_base": "pedestal"}, InputError, "no link 'pedestal'"),
        ({"package_paths": {"seven_dof_arm": "/nonexistent"}}, InputError, "no such folder"),
        (
            {"package_paths": PACKAGES, "locked_joints": {"joint1": float("nan")}},
            InputError,
            "finite",
        ),
    ],
)
def test_bad_robot_inputs_are_refused_clearly(kwargs, error, match):
    with pytest.raises(error, match=match):
        add_robot_file(scene_plant(), URDF, **kwargs)


def test_broken_files_are_refused_clearly(tmp_path):
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link name=")
    with pytest.raises(DataFileError, match="not well-formed XML"):
        add_robot_file(MultibodyPlant(0.0), tmp_path / "broken.urdf")
    with pytest.raises(InputError, match="no such robot file"):
        add_robot_file(MultibodyPlant(0.0), tmp_path / "missing.urdf")
    with pytest.raises(DataFileError, match="neither binary nor ASCII STL"):
        read_stl(bytes(range(256)) * 2)


def test_ascii_and_binary_stl_read_the_same_triangles():
    vertices, faces = read_stl((PACKAGE / "meshes" / "finger.stl").read_bytes())
    assert vertices.shape == (8, 3) and faces.shape == (12, 3)
    lines = ["solid box"]
    for tri in faces:
        lines += ["facet normal 0 0 0", "outer loop"]
        lines += [f"vertex {x} {y} {z}" for x, y, z in vertices[tri]]
        lines += ["endloop", "endfacet"]
    ascii_vertices, ascii_faces = read_stl(("\n".join(lines) + "\nendsolid box\n").encode())
    np.testing.assert_array_equal(ascii_vertices, vertices)
    np.testing.assert_array_equal(ascii_faces, faces)


def test_view_takes_package_paths_and_a_weld(tmp_path, capsys, monkeypatch):
    """``drake-manifold view FILE --package NAME=FOLDER --weld LINK`` writes the page of a user's
    URDF whose meshes are STL files behind package:// URIs."""
    from drake_manifold.cli.main import main

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    html = tmp_path / "arm7.html"
    argv = ["view", str(URDF), "--html", str(html), "--weld", "base_link"]
    assert main(argv) == 1
    assert "--package NAME=FOLDER" in capsys.readouterr().err
    assert main([*argv, "--package", f"seven_dof_arm={PACKAGE}"]) == 0
    warning_lines = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warning_lines) == 1 and warning_lines[0].startswith("drake-manifold: warning: ")
    assert "RobotFileWarning" in warning_lines[0]
    assert html.stat().st_size > 10_000
    assert len(list((tmp_path / "cache" / "drake-manifold" / "meshes").glob("*.obj"))) == 2
    assert main(["view", "three_link_arm", "--html", str(html), "--weld", "base"]) == 1
    assert "shipped model" in capsys.readouterr().err


def test_parallel_demos_summarise_the_parser_warnings_once(tmp_path):
    """`demos --workers 2` on the 7-DoF arm's skill: the command's one-line summary of the
    parser's warnings, and none again from the workers that build the same skill."""
    import subprocess
    import sys

    skill = Path(__file__).parent / "arm7_skill.py"
    command = [sys.executable, "-m", "drake_manifold.cli", "demos", "--skill"]
    command += [f"{skill}:SevenDofReach", "--grid", "3", "--workers", "2", "--no-progress"]
    done = subprocess.run(
        [*command, "--out", str(tmp_path)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stderr.splitlines() if "parser warned" in line]
    assert len(lines) == 1 and lines[0].startswith("drake-manifold: warning:"), done.stderr
