"""The sensitivity chart: its Hermite interpolant, its task correction beyond the demos, and
the report of a goal it cannot meet (docs/DESIGN.md §13)."""

import numpy as np
import pytest

from drake_manifold.errors import InputError, UnreachableGoalError
from drake_manifold.learning.chart import SensitivityChart, _Interpolant
from drake_manifold.learning.sensitivities import demo_sensitivities


def _smooth(x):
    """A smooth map R^2 -> R^3 and its Jacobian (N, 3, 2)."""
    value = np.stack([np.sin(x[:, 0]), x[:, 0] * x[:, 1], np.cos(x[:, 1]) + 0.1 * x[:, 0]], -1)
    zero = np.zeros(len(x))
    jac = np.stack(
        [
            np.stack([np.cos(x[:, 0]), zero], -1),
            np.stack([x[:, 1], x[:, 0]], -1),
            np.stack([0.1 + zero, -np.sin(x[:, 1])], -1),
        ],
        1,
    )
    return value, jac


def test_interpolant_matches_values_gradients_and_its_own_jacobian():
    g = np.linspace(-1.0, 1.0, 5)
    X = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    Q, G = _smooth(X)
    chart = _Interpolant.fit(X, Q, G, eps2=(0.5 / 0.5) ** 2, ridge=1e-12)
    value, jac = chart(X, jacobian=True)
    assert np.abs(value - Q).max() < 1e-6  # a Hermite interpolant: values and gradients
    assert np.abs(jac - G).max() < 1e-5
    z = np.random.default_rng(0).uniform(-3.0, 3.0, (20, 2))  # inside and far outside
    value, jac = chart(z, jacobian=True)
    assert np.allclose(chart(z), value)
    h = 1e-6
    numeric = np.stack([(chart(z + h * e) - chart(z - h * e)) / (2 * h) for e in np.eye(2)], -1)
    assert np.abs(jac - numeric).max() < 1e-6


@pytest.fixture(scope="module")
def arm_chart():
    from drake_manifold.arm.experiment import ArmSettings, generate_demos

    settings = ArmSettings(grid_points=8)
    skill = settings.skill()
    demos = generate_demos(settings, show_progress=False)
    sensitivities = demo_sensitivities(skill, demos)
    chart = SensitivityChart(skill.task_map, on_failure="keep").fit(demos, sensitivities)
    return skill, chart, demos, sensitivities


def test_selection_scores_interpolation_and_extrapolation(arm_chart):
    chart = arm_chart[1]
    rows = [r for r in chart.selection_ if r["score"] is not None]
    assert all(r["held_out_extrap_rmse"] is not None for r in rows)
    best = min(rows, key=lambda r: r["score"])
    assert best["epsilon"] == chart.epsilon_
    assert np.isclose(best["score"], np.sqrt(best["held_out_rmse"] * best["held_out_extrap_rmse"]))


def test_selection_scores_the_corrected_poses_a_plan_returns(arm_chart):
    """The held-out score of a shape is the error of the fold's chart after the task
    correction (what ``plan_goals`` returns), not of its raw values: recomputed here with
    the base class's correction on one interpolation fold."""
    import copy

    from drake_manifold.learning.chart import _selection_folds, held_out_rmse

    _, chart, demos, sensitivities = arm_chart
    X = chart.chart_coordinates(demos.x)
    Gs = sensitivities * chart.x_scale_
    folds = _selection_folds(X, chart.test_fraction, chart.random_state)
    eps2 = chart.epsilon_**2
    ((train, test),) = folds["interp"]
    fold = copy.copy(chart)
    fold.chart_ = _Interpolant.fit(X[train], demos.q[train], Gs[train], eps2, chart.ridge)
    corrected = SensitivityChart.correct(fold, demos.x[test]).q
    expected = np.sqrt(np.mean(np.sum((corrected - demos.q[test]) ** 2, axis=1)))
    best = next(r for r in chart.selection_ if r["epsilon"] == chart.epsilon_)
    assert best["held_out_rmse"] == pytest.approx(expected, rel=1e-9)
    raw = held_out_rmse(X, demos.q, Gs, folds["interp"], eps2, chart.ridge)
    assert expected < raw  # the correction removes the error along the task directions


def test_sensitivities_difference_precise_solves(arm_chart):
    """Every solve of the central differences asks for the optimiser's tightest tolerance;
    a DrakeIKSkill's precise solve runs IPOPT first and repeats its pose to 1e-11 rad from
    two warm starts 1e-3 rad apart."""
    skill, _, demos, _ = arm_chart
    asked = []

    class Recording:
        name = skill.name

        def solve(self, x, q_init=None, *, precise=False):
            asked.append(precise)
            return skill.solve(x, q_init, precise=precise)

    demo_sensitivities(Recording(), demos.subset(np.arange(2)))
    assert asked and all(asked)
    x, q = demos.x[5], demos.q[5]
    ends = [skill.solve(x, q + offset, precise=True) for offset in (1e-3, -1e-3)]
    assert all(end.success and end.solver == "ipopt" for end in ends)
    assert np.abs(ends[0].q - ends[1].q).max() < 1e-11
    assert skill.solve(x, q).solver == "snopt"  # the everyday solve is unchanged


def test_correction_meets_goals_far_beyond_the_demos(arm_chart):
    # The region is [0.6, 1.8]^2 m. These goals lie up to 0.4 m beyond it, where the
    # previous chart (no affine tail, two undamped Newton steps) ended up to 0.14 m off.
    skill, chart = arm_chart[:2]
    goals = np.array(
        [[0.2697, 1.3917], [0.2486, 1.3692], [0.8016, 0.2094], [1.9775, 1.9912], [1.2, 1.2]]
    )
    poses = chart.correct(goals)
    assert poses.converged.all()
    assert poses.task_error.max() <= chart.goal_tolerance
    assert np.abs(skill.task_map(poses.q) - goals).max() < 1e-8
    optimal = np.array([skill.solve(x).raise_if_failed().q for x in goals])
    assert np.abs(poses.q - optimal).max() < 2e-2  # near the optimum, not merely on the goal
    assert np.abs(poses.q[-1] - optimal[-1]).max() < 1e-4  # inside the region: close


def test_a_goal_out_of_reach_is_reported_not_hidden(arm_chart):
    skill, chart, demos, sensitivities = arm_chart
    goals = np.array([[1.0, 1.0], [3.4, 0.5]])  # the arm reaches 3 m at full stretch
    poses = chart.correct(goals)
    assert poses.converged.tolist() == [True, False]
    assert poses.task_error[1] > 0.3
    assert np.all(np.isfinite(poses.q))
    strict = SensitivityChart(skill.task_map).fit(demos, sensitivities)  # on_failure="raise"
    with pytest.raises(UnreachableGoalError, match=r"1 of 2 goals missed.*stalled"):
        strict.plan_goals(goals)
    assert np.allclose(strict.plan_goals(goals[:1]), poses.q[:1])


class _EdgeSkill:
    """``q*(x) = _smooth(x)``, solved exactly, refused for ``x[0] > 1`` (a region edge)."""

    name = "edge"

    def solve(self, x, q_init=None, *, precise=False):
        from drake_manifold.skills.skill import OptimalPose

        x = np.asarray(x, dtype=float)
        q = _smooth(x[None])[0][0]
        ok = bool(x[0] <= 1.0)
        return OptimalPose(x, q, ok, "exact", "ok" if ok else "refused", 0.0, 0.0, 0.0)


def test_sensitivities_fall_back_to_one_side_at_an_edge_and_raise_past_it():
    from drake_manifold.errors import OptimiserFailure
    from drake_manifold.skills.demos import DemoSet

    X = np.array([[0.2, 0.3], [1.0, -0.4]])  # the second demo sits on the edge
    Q, G = _smooth(X)
    demos = DemoSet(Q, X, np.zeros(2, dtype=int))
    out = demo_sensitivities(_EdgeSkill(), demos, step=1e-3)
    assert np.abs(out[0] - G[0]).max() < 1e-6  # central: O(h^2)
    assert np.abs(out[1] - G[1]).max() < 1e-5  # one-sided, second order: O(h^2) too
    per_axis = demo_sensitivities(_EdgeSkill(), demos, step=(1e-3, 2e-3))
    assert np.abs(per_axis - G).max() < 1e-5  # one step per task axis
    with pytest.raises(InputError, match="difference step"):
        demo_sensitivities(_EdgeSkill(), demos, step=(1e-3, 0.0))
    far = np.array([[1.5, 0.0]])
    beyond = DemoSet(_smooth(far)[0], far, np.zeros(1, dtype=int))
    with pytest.raises(OptimiserFailure, match="refused"):
        demo_sensitivities(_EdgeSkill(), beyond)


def test_a_fitted_chart_gives_its_coefficients_unless_a_subclass_changes_its_poses():
    from drake_manifold.learning.chart import SensitivityChart as Chart
    from drake_manifold.skills.demos import DemoSet as Demos

    g0, g1 = np.meshgrid(np.linspace(0, 1, 4), np.linspace(0, 1, 4))
    x = np.stack([g0.ravel(), g1.ravel()], -1)
    q = np.stack([x[:, 0], x[:, 1], x[:, 0] * x[:, 1]], -1)
    tangent = np.stack(
        [
            np.stack([np.ones(16), np.zeros(16), x[:, 1]], -1),
            np.stack([np.zeros(16), np.ones(16), x[:, 0]], -1),
        ],
        -1,
    )
    chart = Chart(lambda p: np.atleast_2d(p)[:, :2], shape=0.3).fit(
        Demos(q, x, np.zeros(16, int)), tangent
    )
    (centres, a, cb, c0, C), eps2 = chart.chart_coefficients()
    assert centres.shape == (2, 16) and a.shape == (3, 16) and cb.shape == (2, 3, 16)
    assert c0.shape == (3,) and C.shape == (2, 3) and not centres.flags.writeable
    z = chart.chart_coordinates(x[:5])
    r = z[:, None, :] - centres.T[None]
    phi = np.exp(-eps2 * np.sum(r * r, -1))
    u = a.T[None] + np.einsum("mnk,knD->mnD", r, cb.transpose(0, 2, 1))
    assert np.allclose(
        np.einsum("mn,mnD->mD", phi, u) + c0 + z @ C, chart.chart_poses(z), atol=1e-10
    )

    class Moved(Chart):
        def chart_poses(self, z, jacobian=False):
            return super().chart_poses(z, jacobian)

    moved = Moved(chart.task_map)
    moved.__dict__.update(vars(chart))
    assert moved.chart_coefficients() is None
    chart.chart_hessians = lambda z: None  # an instance override counts too
    assert chart.chart_coefficients() is None
    with pytest.raises(InputError, match="not fitted"):
        Chart(chart.task_map).chart_coefficients()
