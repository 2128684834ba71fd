"""Motion planning: the planner contract, per-vehicle tracking (`independent`) and cooperative planning (`admm`).

Importing this package is light (no numba): kernels load inside `make_planner`.
"""

from codrive_cli.planning.base import Grouping, PlanningProblem, PlanResult, Planner, make_planner
from codrive_cli.planning.options import PLANNER_OPTIONS

__all__ = ["Grouping", "PLANNER_OPTIONS", "PlanResult", "Planner", "PlanningProblem", "make_planner"]
