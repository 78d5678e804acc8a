"""Stage 3, planning on a learnt manifold: LSML geodesics (``geodesic``), chart geodesics
(``chart_geodesic``), the user-facing :class:`SkillManifold` (``manifold``) and creased
manifolds (``creases``).
"""

from drake_manifold.planning.chart_geodesic import (
    ChartGeodesicPlanner,
    ChartGeodesicResult,
)
from drake_manifold.planning.geodesic import (
    GeodesicPlanner,
    GeodesicResult,
    TangentField,
    TaskGoalResult,
    manifold_residual,
    path_length,
)
from drake_manifold.planning.manifold import (
    MANIFOLD_KIND,
    MANIFOLD_VERSION,
    OFF_MANIFOLD_FACTOR,
    OFF_MANIFOLD_MIN_RAD,
    OutsideSupportWarning,
    SkillManifold,
)

__all__ = [
    "ChartGeodesicPlanner",
    "ChartGeodesicResult",
    "GeodesicPlanner",
    "GeodesicResult",
    "MANIFOLD_KIND",
    "MANIFOLD_VERSION",
    "OFF_MANIFOLD_FACTOR",
    "OFF_MANIFOLD_MIN_RAD",
    "OutsideSupportWarning",
    "SkillManifold",
    "TangentField",
    "TaskGoalResult",
    "manifold_residual",
    "path_length",
]
