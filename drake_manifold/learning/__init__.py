"""Stage 2, learning the manifold: the task-space neighbourhood graph (``graph``), the LSML
tangent model (``lsml``), the optimiser's sensitivities at the demos (``sensitivities``),
the sensitivity chart (``chart``) with its length scale per task axis (``axis_scales``) and
the pose-model base they share with the baselines (``base``).
"""

from drake_manifold.learning.axis_scales import AxisScaleSearch, search_axis_scales
from drake_manifold.learning.base import (
    PoseModel,
    check_fitted,
    fade_endpoints,
    learnt_tangent_map,
)
from drake_manifold.learning.chart import ChartPoses, SensitivityChart, held_out_rmse
from drake_manifold.learning.graph import (
    DisconnectedDataWarning,
    NeighbourhoodGraph,
    build_neighbourhood_graph,
)
from drake_manifold.learning.lsml import NotFittedError, TangentSpaceModel
from drake_manifold.learning.selection import GridEdgeWarning, grid_edges, select_model
from drake_manifold.learning.sensitivities import demo_sensitivities, sensitivity_method

__all__ = [
    "AxisScaleSearch",
    "ChartPoses",
    "DisconnectedDataWarning",
    "GridEdgeWarning",
    "NeighbourhoodGraph",
    "NotFittedError",
    "PoseModel",
    "SensitivityChart",
    "TangentSpaceModel",
    "build_neighbourhood_graph",
    "check_fitted",
    "demo_sensitivities",
    "sensitivity_method",
    "fade_endpoints",
    "held_out_rmse",
    "learnt_tangent_map",
    "search_axis_scales",
    "grid_edges",
    "select_model",
]
