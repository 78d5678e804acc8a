"""The optimum's sensitivity from a Drake program's KKT conditions (``optimum_sensitivity``)
against central differences of precise solves, on free and binding faces, with a goal that
moves a cost too, and the cases it leaves to the differences."""

from types import SimpleNamespace

import numpy as np
import pytest
from user_skill import PartFoldedFourLink, PlanarFourLink

from drake_manifold.arm.constrained import ArmKeepOutSkill
from drake_manifold.errors import InputError
from drake_manifold.learning import demo_sensitivities, sensitivity_method
from drake_manifold.skills._kkt_sensitivity import OptimumSensitivity
from drake_manifold.skills.constraints import pose_active_sets
from drake_manifold.skills.demos import DemoSet


class MovingRestFourLink(PlanarFourLink):
    """The 4-link arm whose posture cost's rest pose follows the goal (``set_goal`` moves a
    cost as well as the goal's bounds)."""

    name = "moving_rest_four_link"
    weights = np.diag([1.0, 1.0, 2.0, 4.0])

    def build(self, ik, q):
        super().build(ik, q)
        self.posture = ik.get_mutable_prog().GetAllCosts()[-1]

    def set_goal(self, x):
        super().set_goal(x)
        rest = self.q_rest + np.array([0.5 * x[0], 0.0, 0.0, -0.3 * x[1]])
        W = self.weights
        self.posture.evaluator().UpdateCoefficients(2 * W, -2 * W @ rest, rest @ W @ rest)


def _demos(skill, goals) -> DemoSet:
    poses = [skill.solve(np.asarray(x, float)).raise_if_failed() for x in goals]
    return DemoSet(
        np.array([p.q for p in poses]), np.array(goals, float), np.zeros(len(goals), int)
    )


def _relative(a, b) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


def test_on_the_free_and_the_folded_face_it_is_the_differences_slope():
    skill = PartFoldedFourLink()
    demos = _demos(skill, [[0.62, 0.32], [0.7, 0.4], [0.95, 0.65], [0.85, 0.6]])
    assert set(pose_active_sets(skill, demos.q)) == {(), ("fold",)}
    differences = demo_sensitivities(skill, demos, method="differences")
    for x, q, reference in zip(demos.x, demos.q, differences):
        derivative = skill.optimum_sensitivity(x, q)
        assert derivative.shape == (4, 2)
        assert _relative(derivative, reference) < 1e-6
    assert _relative(demo_sensitivities(skill, demos), differences) < 1e-6  # the default
    assert sensitivity_method(skill) == "kkt"


def test_on_a_curved_binding_constraint_it_is_the_differences_slope():
    skill = ArmKeepOutSkill()
    lower, upper = skill.region.lower, skill.region.upper
    goals = lower + (upper - lower) * np.random.default_rng(0).random((12, 2))
    demos = _demos(skill, goals)
    faces = pose_active_sets(skill, demos.q)
    on_wall = [i for i, face in enumerate(faces) if face]
    assert on_wall and len(on_wall) < len(faces)  # both faces among the demos
    differences = demo_sensitivities(skill, demos, method="differences")
    for i in range(len(demos)):
        assert _relative(skill.optimum_sensitivity(demos.x[i], demos.q[i]), differences[i]) < 1e-6


def test_a_goal_that_moves_a_cost_is_followed():
    skill = MovingRestFourLink()
    demos = _demos(skill, [[0.8, 0.5], [0.7, 0.6]])
    differences = demo_sensitivities(skill, demos, method="differences")
    kkt = demo_sensitivities(skill, demos, method="kkt")
    assert _relative(kkt, differences) < 1e-6
    # The cost's own dependence on the goal is most of this slope: without it, far off.
    plain = demo_sensitivities(PartFoldedFourLink(), demos, method="differences")
    assert _relative(plain, differences) > 1e-2


def test_a_pose_that_is_not_optimal_is_left_to_the_differences():
    skill = PartFoldedFourLink()
    demos = _demos(skill, [[0.8, 0.5]])
    off = DemoSet(demos.q + 1e-3, demos.x, demos.trajectory)
    assert skill.optimum_sensitivity(off.x[0], off.q[0]) is None
    with pytest.raises(InputError, match="demo 0 .* do not determine"):
        demo_sensitivities(skill, off, method="kkt")
    np.testing.assert_array_equal(
        demo_sensitivities(skill, off), demo_sensitivities(skill, off, method="differences")
    )
    with pytest.raises(InputError, match="method must be one of"):
        demo_sensitivities(skill, demos, method="adjoint")


def test_kkt_needs_a_skill_that_has_it():
    plain = SimpleNamespace(name="plain", solve=None)
    demos = DemoSet(np.zeros((1, 2)), np.zeros((1, 1)), np.zeros(1, int))
    assert sensitivity_method(plain) == "differences"
    with pytest.raises(InputError, match="needs a skill with optimum_sensitivity"):
        demo_sensitivities(plain, demos, method="kkt")


def test_free_directions_leave_the_pose_alone_or_refuse():
    """The KKT solve in the decision vector ``(q0, q1, extra)``: a variable that nothing
    reaches (``extra``) is a free direction that does not move the pose; a free direction
    in the pose leaves the derivative undetermined."""
    host = SimpleNamespace(pose_from=lambda z: np.asarray(z)[:2])
    kkt = np.diag([2.0, 4.0, 0.0])
    rhs = np.array([[2.0], [4.0], [0.0]])
    derivative = OptimumSensitivity._program_pose_derivative(host, kkt, rhs, 3)
    np.testing.assert_allclose(derivative, [[1.0], [1.0]])
    flat_pose = np.diag([2.0, 0.0, 1.0])
    assert (
        OptimumSensitivity._program_pose_derivative(host, flat_pose, rhs * [[1], [0], [1]], 3)
        is None
    )
    # A right-hand side outside the matrix's range: no derivative either.
    assert OptimumSensitivity._program_pose_derivative(host, kkt, rhs + [[0], [0], [1]], 3) is None


def test_the_check_tool_prints_both_methods_side_by_side(tmp_path, capsys):
    import importlib.util
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("check", root / "tools" / "sensitivity_check.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    out = tmp_path / "check.json"
    skill = f"{Path(__file__).with_name('test_kkt_sensitivity.py')}:PartFoldedFourLink"
    assert tool.main(["--skill", skill, "--goals", "4", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "KKT against differences: relative difference max" in printed
    assert "time per demo: KKT" in printed and "load average" in printed
    stored = json.loads(out.read_text())
    assert stored["demos"] + stored["refused_goals"] + stored["undetermined_demos"] == 4
    assert stored["relative_difference_max"] < 1e-6 and stored["differences_over_kkt"] > 0
    assert len(stored["per_demo"]) == stored["demos"] and "drake" in stored["versions"]
    assert tool.main(["--skill", "no_such_module:Skill"]) == 2  # one line, no traceback
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and error[0].startswith("sensitivity_check: ")
