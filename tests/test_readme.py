"""Every Python block of the README runs as written.

The default run executes each block's text unchanged in a fresh namespace, in a temporary
folder, with the two expensive knobs turned down the way the notebooks do it under
``DRAKE_MANIFOLD_FAST=1`` (the arm's demo grid and model-selection grid; a walk of at most
2 steps). The slow test runs each block verbatim in its own interpreter with nothing
changed (``pytest -m slow tests/test_readme.py``, a few minutes).
"""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import drake_manifold.humanoid

README = Path(__file__).resolve().parent.parent / "README.md"
_FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", flags=re.S | re.M)


def python_blocks(text: str) -> list[str]:
    """The bodies of the ```` ```python ```` fences of a Markdown text, in order."""
    return _FENCE.findall(text)


BLOCKS = python_blocks(README.read_text(encoding="utf-8"))
IDS = [f"block{k}" for k in range(len(BLOCKS))]


def test_python_blocks_are_found():
    assert python_blocks("a\n```python\nx = 1\n```\n```bash\nls\n```\n") == ["x = 1\n"]
    assert len(BLOCKS) >= 3  # the README's API examples


#: The README is a guide; the measurements live in docs/results.md.
MAX_README_LINES = 300


def test_the_readme_stays_a_guide():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= MAX_README_LINES
    for section in ("## Quickstart", "## Bring your own skill", "## Troubleshooting"):
        assert f"\n{section}\n" in text, section
    assert "docs/results.md" in text


@pytest.mark.parametrize("block", BLOCKS, ids=IDS)
def test_block_compiles(block):
    compile(block, "README.md", "exec")


@pytest.fixture
def fast_library(monkeypatch, tmp_path):
    """The notebooks' fast settings, applied to the library the blocks import."""
    from drake_manifold.arm import experiment as arm_experiment
    from drake_manifold.humanoid.sim import walk

    @dataclasses.dataclass
    class FastArmSettings(arm_experiment.ArmSettings):
        grid_points: int = 15
        n_rbf_grid: tuple[int, ...] = (20,)
        rbf_scale_grid: tuple[float, ...] = (8.0,)

    full_run_walk = walk.run_walk

    def short_run_walk(scenario=None, **kwargs):
        scenario = scenario or walk.WalkScenario()
        kwargs.setdefault("progress", False)
        return full_run_walk(dataclasses.replace(scenario, steps=min(scenario.steps, 2)), **kwargs)

    monkeypatch.setattr(arm_experiment, "ArmSettings", FastArmSettings)
    # The README imports run_walk from the humanoid face, which loads it on first use and
    # keeps it: the face is patched first, so that what it loads, and the undo puts back,
    # is the real one (patched after walk, it kept the stand-in for every later test).
    monkeypatch.setattr(drake_manifold.humanoid, "run_walk", short_run_walk)
    monkeypatch.setattr(walk, "run_walk", short_run_walk)
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("block", BLOCKS, ids=IDS)
def test_block_runs_fast(block, fast_library):
    # As a script: a block's ``if __name__ == "__main__":`` part runs too.
    exec(compile(block, "README.md", "exec"), {"__name__": "__main__"})


@pytest.mark.slow
@pytest.mark.parametrize("block", BLOCKS, ids=IDS)
def test_block_runs_verbatim(block, tmp_path):
    script = tmp_path / "block.py"
    script.write_text(block, encoding="utf-8")
    env = dict(os.environ, MPLBACKEND="Agg", DRAKE_MANIFOLD_NO_PROGRESS="1")
    result = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr[-3000:]
