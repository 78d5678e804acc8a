"""Stepping data from before the sole's yaw joined the task is refused with what to do, and
the demo generator's goals and footholds carry the yaw (no Drake solve in this file)."""

from types import SimpleNamespace

import numpy as np
import pytest

from drake_manifold.errors import DataFileError
from drake_manifold.humanoid.experiment.protocol import check_phase_manifold
from drake_manifold.humanoid.skills import (
    SWING_REGION_LEFT,
    check_phase,
    foothold_region,
    load_sensitivities,
    sample_footholds,
    step_goal_paths,
)
from drake_manifold.io.files import save_npz
from drake_manifold.skills.demos import DemoSet
from drake_manifold.skills.skill import TaskRegion


def _demos(task_dim: int, phase: str = "swing") -> DemoSet:
    rng = np.random.default_rng(0)
    return DemoSet(
        rng.normal(size=(6, 19)),
        rng.normal(size=(6, task_dim)),
        np.repeat([0, 1], 3),
        metadata={"phase": phase, "skill": f"{phase}_left_stance"},
    )


@pytest.mark.parametrize("phase", ["swing", "weight_shift"])
def test_demos_without_the_yaw_are_refused_with_what_to_do(phase):
    """A demo folder made before the yaw joined the task (3 task coordinates) is refused,
    naming the coordinates it lacks and the command that regenerates it."""
    with pytest.raises(DataFileError, match="before the sole's yaw joined the task") as info:
        check_phase(_demos(3, phase), phase, "old/swing.npz")
    assert "humanoid demos" in str(info.value) and "old/swing.npz" in str(info.value)
    check_phase(_demos(4, phase), phase)  # the current format passes


def test_sensitivities_of_the_old_format_are_refused(tmp_path):
    """A format-1 sensitivity file (three task axes) gets a one-line error naming the
    command, not a shape error from deep inside."""
    path = tmp_path / "old.npz"
    save_npz(
        path,
        "demo_sensitivities",
        1,
        {"G": np.zeros((6, 19, 3)), "asymmetry": np.zeros((6, 3))},
        {"phase": "swing", "metadata": {}},
    )
    with pytest.raises(DataFileError, match="humanoid sensitivities"):
        load_sensitivities(path, "swing")


def test_a_three_dimensional_phase_manifold_is_refused():
    """``load_models`` of a folder learnt before the yaw refuses each manifold by name."""
    old = SimpleNamespace(region=TaskRegion(np.zeros(3), np.ones(3)))
    with pytest.raises(DataFileError, match="relearn it with 'drake-manifold humanoid learn'"):
        check_phase_manifold(old, "swing", "models/khr1hv_swing_manifold.npz")
    new = SimpleNamespace(region=TaskRegion(np.zeros(4), np.ones(4)))
    check_phase_manifold(new, "weight_shift", "models/khr1hv_weight_shift_manifold.npz")


def test_demo_footholds_and_goal_paths_carry_the_yaw():
    """Sampled footholds fill the region's (dx, dy, yaw) box, its faces included; each
    step's swing goes from the start foothold's yaw to the goal's, and its weight shift
    keeps the start's yaw."""
    footholds = sample_footholds(50, np.random.default_rng(1))
    box = foothold_region(SWING_REGION_LEFT)
    assert footholds.shape == (50, 2, 3)
    assert box.contains(footholds.reshape(-1, 3)).all()
    assert np.ptp(footholds[..., 2]) > 0.5 * (box.upper[2] - box.lower[2])
    flat = footholds.reshape(-1, 3)
    # The box's faces are covered (about half of each coordinate's draws), and no two
    # footholds coincide (a corner is never drawn exactly).
    on_face = np.isclose(flat, box.lower) | np.isclose(flat, box.upper)
    assert 0.3 < on_face.mean() < 0.6 and not on_face.all(axis=1).any()
    assert len(np.unique(flat, axis=0)) == len(flat)
    paths = step_goal_paths(footholds, 7)
    for (start, goal), swing, shift in zip(footholds, paths["swing"], paths["weight_shift"]):
        assert swing.shape == (7, 4) and shift.shape == (7, 4)
        np.testing.assert_array_equal(swing[0], [start[0], start[1], 0.0, start[2]])
        np.testing.assert_array_equal(swing[-1], [goal[0], goal[1], 0.0, goal[2]])
        np.testing.assert_array_equal(shift[:, 2], start[2])
        assert shift[0, 3] == 0.0 and shift[-1, 3] == 1.0
