"""Stage 4, evaluation: the queries (``queries``: settings, goals, end poses), the optimality
protocol against the optimiser (``protocol``) and the accuracy and speed bars the benchmarks
check (``bars``).
"""

from drake_manifold.evaluation.bars import (
    ARM_BARS,
    ARM_QUICK_BARS,
    HUMANOID_BARS,
    HUMANOID_QUICK_BARS,
    PAPER_ARM,
    PAPER_HUMANOID,
    WALK_FOOTHOLD_ERROR_BAR_M,
    WALK_PLANNING_TIME_BAR_S,
)
from drake_manifold.evaluation.protocol import (
    PLANNED_PATHS_KIND,
    PLANNED_PATHS_VERSION,
    PathOptimality,
    QueryResult,
    evaluate_manifold,
    load_report,
    mean_std,
    path_optimality,
    plan_query,
    summarise_queries,
    write_report,
)
from drake_manifold.evaluation.queries import (
    QUERY_KINDS,
    EvaluationSettings,
    query_end_poses,
    query_goals,
)

__all__ = [
    "ARM_BARS",
    "ARM_QUICK_BARS",
    "EvaluationSettings",
    "HUMANOID_BARS",
    "HUMANOID_QUICK_BARS",
    "PAPER_ARM",
    "PAPER_HUMANOID",
    "PLANNED_PATHS_KIND",
    "PLANNED_PATHS_VERSION",
    "PathOptimality",
    "QUERY_KINDS",
    "QueryResult",
    "WALK_FOOTHOLD_ERROR_BAR_M",
    "WALK_PLANNING_TIME_BAR_S",
    "evaluate_manifold",
    "load_report",
    "mean_std",
    "path_optimality",
    "plan_query",
    "query_end_poses",
    "query_goals",
    "summarise_queries",
    "write_report",
]
