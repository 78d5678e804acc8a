"""The steps of a turning walk meet: in double support, the pose that ends one step's swing
(the weight on one sole) is the optimum the next step's weight shift starts from (the
other sole as the stance one), whichever way the soles are turned."""

import numpy as np
import pytest

from drake_manifold.humanoid.skills import SwingSkill, WeightShiftSkill


def _seen_from_the_other_sole(foothold: np.ndarray) -> np.ndarray:
    """The stance sole's foothold ``(dx, dy, yaw)`` in the frame of the sole at ``foothold``."""
    c, s = np.cos(foothold[2]), np.sin(foothold[2])
    xy = -np.array([[c, s], [-s, c]]) @ foothold[:2]
    return np.array([xy[0], xy[1], -foothold[2]])


@pytest.mark.parametrize("foothold", [[0.04, -0.085, 0.2], [-0.03, -0.088, -0.15]])
def test_a_touch_down_is_the_next_weight_shifts_start(foothold):
    """Touch-down of a turned right sole (left stance) == weight shift of the right stance
    at s = 0 with the left sole where it stands: one optimum, so a walk's commanded pose
    stays on the manifold from step to step (the torso's yaw is costed against the soles'
    mean heading, not the stance sole's)."""
    foothold = np.array(foothold)
    touch_down = SwingSkill("left").solve(np.array([*foothold[:2], 0.0, foothold[2]]))
    start = _seen_from_the_other_sole(foothold)
    # Cold, from the nominal crouch: the same pose must come out without the hint.
    next_start = WeightShiftSkill("right").solve(np.array([*start, 0.0]))
    assert touch_down.success and next_start.success
    np.testing.assert_allclose(next_start.q, touch_down.q, atol=1e-6)
