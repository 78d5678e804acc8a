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
        "import drake_manifold, drake_manifold.models as m\n"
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
