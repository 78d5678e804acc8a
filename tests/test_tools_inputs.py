"""The scripts of ``tools/`` refuse what would lose a user's file or measure nothing, with
one line naming the script and no traceback."""

import subprocess
import sys
from pathlib import Path

import pytest

TOOLS = Path(__file__).resolve().parents[1] / "tools"


def _tool(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(TOOLS / argv[0]), *argv[1:]],
        capture_output=True, text=True, cwd=cwd, timeout=300,
    )  # fmt: skip


def test_a_tool_json_over_its_own_skill_file_is_refused_and_the_file_kept(tmp_path):
    skill = tmp_path / "myskill.py"
    skill.write_text("# the user's skill\n")
    done = _tool("sensitivity_check.py", "--skill", f"{skill}:Arm", "--json", str(skill),
                 cwd=tmp_path)  # fmt: skip
    assert done.returncode == 1
    assert done.stderr.strip().startswith("sensitivity_check.py: error: --json")
    assert "would overwrite --skill" in done.stderr and "Traceback" not in done.stderr
    assert skill.read_text() == "# the user's skill\n"


def test_a_tool_json_over_its_manifold_is_refused_and_the_file_kept(tmp_path):
    manifold = tmp_path / "m.npz"
    manifold.write_bytes(b"not read")
    done = _tool("user_plan_speed.py", "--skill", "nosuch:Skill", "--manifold", str(manifold),
                 "--json", str(manifold), cwd=tmp_path)  # fmt: skip
    assert done.returncode == 1 and "would overwrite --manifold" in done.stderr
    assert manifold.read_bytes() == b"not read"


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["reach_bars.py", "--seeds", "5-2"], "0 <= FIRST <= LAST"),
        (["step_timing.py", "--rounds", "0"], "must be an integer >= 1"),
        (["arm_speed.py", "--queries", "0"], "--queries must be at least 1"),
    ],
)
def test_a_tool_that_would_measure_nothing_is_refused(tmp_path, argv, needle):
    done = _tool(*argv, cwd=tmp_path)
    assert done.returncode == 2 and needle in done.stderr and "Traceback" not in done.stderr
