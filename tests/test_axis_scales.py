"""A length scale per task axis for the sensitivity charts: the factors' checks, the
coordinate search, and a chart that the factors make more accurate (docs/DESIGN.md §13.3)."""

import numpy as np
import pytest

from drake_manifold.errors import InputError
from drake_manifold.learning.axis_scales import (
    axis_factors,
    check_axis_scales,
    search_axis_scales,
    standard_scales,
)
from drake_manifold.learning.chart import SensitivityChart
from drake_manifold.skills.demos import DemoSet


@pytest.mark.parametrize("bad", [[1.0, 0.0], [1.0, -2.0], [np.nan, 1.0], [[1.0]], "ab", 3.0])
def test_axis_scales_that_are_not_positive_numbers_are_refused(bad):
    with pytest.raises(InputError, match="axis_scales must be positive numbers"):
        check_axis_scales(bad)
    with pytest.raises(InputError, match="axis_scales must be positive numbers"):
        SensitivityChart(lambda q: q, axis_scales=bad)


def test_axis_factors_take_one_factor_per_task_axis():
    assert np.array_equal(axis_factors(None, 3), np.ones(3))
    assert np.array_equal(axis_factors((2.0, 0.5), 2), [2.0, 0.5])
    with pytest.raises(InputError, match="2 factors for a 3-D task"):
        axis_factors((2.0, 0.5), 3)


def test_standard_scales_are_one_along_an_axis_the_demos_do_not_vary():
    x = np.array([[0.0, 1.0], [2.0, 1.0]])
    assert np.array_equal(standard_scales(x), [1.0, 1.0])
    assert np.array_equal(standard_scales(x * [3.0, 1.0]), [3.0, 1.0])


def test_the_search_finds_the_minimum_of_a_separable_bowl():
    """A score with its minimum at c = 0.2 and factors (4, 1, 0.5): the search gets there
    from c = 0.1 and factors of 1 within its last step, and records every evaluation."""
    target = np.log([4.0, 1.0, 0.5])

    def score(c, factors):
        return float(np.sum((np.log(factors) - target) ** 2) + np.log(c / 0.2) ** 2 + 1.0)

    found = search_axis_scales(score, 0.1, 3)
    assert np.allclose(np.log(found.axis_scales), target, atol=np.log(1.1))
    assert abs(np.log(found.shape / 0.2)) < np.log(1.1)
    assert found.score == min(row["score"] for row in found.table)
    assert found.table[0] == {
        "c": 0.1,
        "axis_scales": [1.0, 1.0, 1.0],
        "score": score(0.1, np.ones(3)),
    }
    again = search_axis_scales(score, 0.1, 3)
    assert again == found  # deterministic


def test_the_search_skips_singular_systems_and_records_them_as_none():
    def score(c, factors):
        return np.inf if factors[0] < 1.0 else float((np.log(factors[0]) - 1.0) ** 2)

    found = search_axis_scales(score, 0.1, 1)
    assert abs(np.log(found.axis_scales[0]) - 1.0) < np.log(1.1)
    assert any(row["score"] is None for row in found.table)


def test_the_search_refuses_a_step_it_cannot_shrink():
    with pytest.raises(InputError, match="step > min_step > 1"):
        search_axis_scales(lambda c, f: 0.0, 0.1, 2, step=1.05)


def _slow_along_y(x):
    """A map R^2 -> R^2 that bends along both axes, per unit of the demos' spread ten times
    less along y (the demos span 0.2 in y, 2 in x), with its Jacobian ``(N, 2, 2)``."""
    a, b = 3.0 * x[:, 0], 4.0 * x[:, 1]
    value = np.stack([np.sin(a) * np.cos(b), np.cos(a) + np.sin(b)], -1)
    jac = np.zeros((len(x), 2, 2))
    jac[:, 0, 0], jac[:, 0, 1] = 3.0 * np.cos(a) * np.cos(b), -4.0 * np.sin(a) * np.sin(b)
    jac[:, 1, 0], jac[:, 1, 1] = -3.0 * np.sin(a), 4.0 * np.cos(b)
    return value, jac


def test_a_longer_length_scale_along_the_slow_axis_makes_the_chart_more_accurate():
    """Standardising both axes makes the kernel as narrow, per unit of spread, along y as
    along x; a factor of 2 on y's length scale is 4x more accurate between the demos
    (measured: 2.0e-6 against 4.8e-7), and the chart's coordinates carry it."""
    rng = np.random.default_rng(0)
    x = rng.uniform([-1.0, -0.1], [1.0, 0.1], (60, 2))
    q, G = _slow_along_y(x)
    demos = DemoSet(x=x, q=q, trajectory=np.arange(60))
    test = rng.uniform([-0.9, -0.09], [0.9, 0.09], (200, 2))
    truth = _slow_along_y(test)[0]
    errors = {}
    for factors in (None, (1.0, 2.0)):
        chart = SensitivityChart(None, shape=0.1, axis_scales=factors).fit(demos, G)
        z = chart.chart_coordinates(test)
        errors[factors] = np.sqrt(np.mean((chart.chart_(z) - truth) ** 2))
    assert errors[(1.0, 2.0)] < 0.5 * errors[None]
    assert np.array_equal(chart.axis_scales_, [1.0, 2.0])
    assert np.allclose(chart.x_scale_, standard_scales(x) * [1.0, 2.0])


def test_a_stored_chart_keeps_its_axis_scales():
    from drake_manifold.learning.chart import chart_from_arrays, chart_to_arrays

    rng = np.random.default_rng(1)
    x = rng.uniform(-1.0, 1.0, (30, 2))
    q, G = _slow_along_y(x)
    chart = SensitivityChart(None, shape=0.3, axis_scales=(1.0, 2.0)).fit(
        DemoSet(x=x, q=q, trajectory=np.arange(30)), G
    )
    back = chart_from_arrays(*chart_to_arrays(chart), None)
    assert back.axis_scales == (1.0, 2.0)
    assert np.array_equal(back.axis_scales_, chart.axis_scales_)
    z = rng.uniform(-1.0, 1.0, (5, 2))
    assert np.array_equal(
        back.chart_(back.chart_coordinates(z)), chart.chart_(chart.chart_coordinates(z))
    )
