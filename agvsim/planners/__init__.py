"""Classical one-shot multi-agent path finding on warehouse layouts: prioritised A*, PBS, PIBT, LaCAM, CBS, LNS.

Every solver takes start cells and goal sequences (cells visited in order, the last held for
good) and returns a :class:`PlanResult` of paths (a cell per time step) that
:func:`moves_from_path` turns into moves and :func:`validate_plan` (:mod:`.check`) checks
independently. :data:`SOLVERS` holds them all behind one signature. Running them online, step by
step in a world, is :mod:`agvsim.execution`'s job (which imports this package, never the other way).
"""

from .cbs import cbs
from .check import Conflict, Validation, assert_valid, validate_plan
from .graph import PlanGraph, plan_graph
from .instance import check_instance, random_instance, task_instance
from .lacam import lacam
from .lns import improve, lns_plan
from .paths import PlanError, PlanResult, lower_bound, moves_from_path, path_cost, sum_of_costs, trim
from .pbs import pbs
from .pibt import PIBT, pibt_solve, pibt_step
from .prioritised import ORDERS, prioritised_plan
from .scen import ScenAgent, ScenError, ScenFile, load_scen
from .solvers import SOLVERS, Solver, fits, solver
from .spacetime import Reservations, SearchTimeout, plan_path

__all__ = [
    "ORDERS",
    "PIBT",
    "SOLVERS",
    "Conflict",
    "PlanError",
    "PlanGraph",
    "PlanResult",
    "Reservations",
    "ScenAgent",
    "ScenError",
    "ScenFile",
    "SearchTimeout",
    "Solver",
    "Validation",
    "assert_valid",
    "cbs",
    "check_instance",
    "fits",
    "improve",
    "lacam",
    "load_scen",
    "lns_plan",
    "lower_bound",
    "moves_from_path",
    "path_cost",
    "pbs",
    "pibt_solve",
    "pibt_step",
    "plan_graph",
    "plan_path",
    "prioritised_plan",
    "random_instance",
    "solver",
    "sum_of_costs",
    "task_instance",
    "trim",
    "validate_plan",
]
