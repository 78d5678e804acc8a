"""An installed (non-editable) wheel carries the models and finds them through package.xml."""

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    wheels = tmp_path_factory.mktemp("wheel")
    target = tmp_path_factory.mktemp("site")
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(
        [*pip, "wheel", str(ROOT), "--no-deps", "-w", str(wheels)],
        check=True,
        capture_output=True,
    )
    wheel = next(wheels.glob("*.whl"))
    subprocess.run(
        [*pip, "install", "--no-deps", "--target", str(target), str(wheel)],
        check=True,
        capture_output=True,
    )
    return wheel, target


def test_wheel_contains_models_and_package_xml(installed):
    wheel, _ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    for model in ("package.xml", "three_link_arm.sdf", "khr1hv.sdf", "ground.sdf"):
        assert f"drake_manifold/sdf/{model}" in names
    assert "drake_manifold/py.typed" in names  # PEP 561: the package is typed
    for model in (
        "seven_dof_arm/package.xml",
        "seven_dof_arm/urdf/seven_dof_arm.urdf",
        "seven_dof_arm/meshes/link.stl",
    ):
        assert f"drake_manifold/sdf/{model}" in names


def test_the_package_list_names_every_folder_of_the_tree():
    """pyproject.toml lists packages by hand (the models' folder is mapped from sdf/); a
    folder left off the list would be missing from the wheel, or warned about by setuptools."""
    import tomllib

    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    roots = {"drake_manifold": ROOT / "drake_manifold", "drake_manifold.sdf": ROOT / "sdf"}
    found = set()
    for name, folder in roots.items():
        found.add(name)
        for sub in folder.rglob("*"):
            if sub.is_dir() and "__pycache__" not in sub.parts and any(sub.iterdir()):
                found.add(".".join([name, *sub.relative_to(folder).parts]))
    assert listed == found


def test_license_and_citation_files_exist():
    license_text = (ROOT / "LICENSE").read_text()
    assert "BSD 3-Clause License" in license_text
    assert 'license = "BSD-3-Clause"' in (ROOT / "pyproject.toml").read_text()
    citation = (ROOT / "CITATION.cff").read_text()
    assert "cff-version: 1.2.0" in citation and "doi: 10.1007/978-3-642-36368-9_4" in citation
    assert "## [0.1.0]" in (ROOT / "CHANGELOG.md").read_text()


def test_installed_copy_loads_models(installed, tmp_path):
    _, target = installed
    script = (
        "import drake_manifold, drake_manifold.io.resources as m\n"
        f"assert drake_manifold.__file__.startswith({str(target)!r}), drake_manifold.__file__\n"
        "from drake_manifold.arm.skill import build_arm_plant\n"
        "plant, _ = build_arm_plant()\n"
        "print(m.models_dir(), plant.num_positions())\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().endswith(" 3")
    assert str(target) in done.stdout


def test_quickstart_outputs_and_venvs_are_ignored_by_git():
    """After the quickstart (install, default walk, tests) a clone shows nothing untracked:
    every file those commands write is matched by .gitignore."""
    from drake_manifold.humanoid.sim.walk import DEFAULT_HTML, DEFAULT_JSON

    if subprocess.run(["git", "-C", str(ROOT), "rev-parse"], capture_output=True).returncode:
        pytest.skip("not a git checkout")
    written = [
        DEFAULT_HTML,  # drake-manifold walk, in the current folder
        DEFAULT_JSON,
        "drake_manifold.egg-info/PKG-INFO",  # pip install -e .
        "build/lib/drake_manifold/__init__.py",
        ".venv/bin/python",  # .ci/run's two virtual environments
        ".venv-second/bin/python",
        ".pytest_cache/README.md",  # python -m pytest
        "tests/__pycache__/conftest.cpython-311.pyc",
        "drake_manifold/__pycache__/cli.cpython-312.pyc",
        ".ruff_cache/CACHEDIR.TAG",
        "notebooks/.ipynb_checkpoints/02_khr1hv_walk-checkpoint.ipynb",
    ]
    done = subprocess.run(
        ["git", "-C", str(ROOT), "check-ignore", "--no-index", "--verbose", "--non-matching"]
        + written,
        capture_output=True,
        text=True,
    )
    not_ignored = [
        line.split("\t")[-1] for line in done.stdout.splitlines() if line.startswith("::")
    ]
    assert not not_ignored, f"not ignored by .gitignore: {not_ignored}"
