"""The warnings a manifold gives for a query beyond what it was learnt from, shared by the
smooth manifold (:mod:`drake_manifold.planning.manifold`) and the creased one
(:mod:`drake_manifold.planning.creases.ends`), so that both say the same."""

from __future__ import annotations

import warnings

import numpy as np

from drake_manifold.errors import OutsideSupportWarning

__all__ = ["FAR_FROM_DEMOS", "warn_beyond_region", "warn_far_from_demos"]

#: A pose farther than this many demo spacings (joint space) from every demo warns.
FAR_FROM_DEMOS = 10.0


def warn_beyond_region(skill_name: str, x, distance: float, region, stacklevel: int = 4) -> None:
    """Warn that task goal ``x`` lies ``distance`` (task units) outside ``region``: the plan
    extrapolates (``stacklevel`` counted from the caller of this function's caller)."""
    warnings.warn(
        OutsideSupportWarning(
            f"{skill_name}: goal {np.array2string(np.asarray(x), precision=4)} lies "
            f"{distance:.4g} outside the learnt region of support "
            f"[{region.lower} .. {region.upper}]; the plan extrapolates",
            distance,
        ),
        stacklevel=stacklevel,
    )


def warn_far_from_demos(
    skill_name: str, label: str, distance: float, spacing: float, stacklevel: int = 4
) -> None:
    """Warn that the pose ``label`` is ``distance`` (rad) from the nearest demo pose, more
    than :data:`FAR_FROM_DEMOS` times the data's ``spacing``."""
    warnings.warn(
        OutsideSupportWarning(
            f"{skill_name}: {label} is {distance:.3g} rad from the nearest demo pose (data "
            f"spacing {spacing:.3g} rad): far outside the learnt manifold",
            float(distance),
        ),
        stacklevel=stacklevel,
    )
