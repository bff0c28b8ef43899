"""Classical multi-agent path finding on warehouse layouts: prioritised A*, PBS, PIBT, LaCAM, CBS, LNS.

Every planner takes start cells and goal sequences (cells visited in order, the last held for
good) and returns a :class:`PlanResult` of paths (a cell per time step) that
:func:`moves_from_path` turns into moves and :func:`validate_plan` checks independently.
"""

from .actors import PLANNER_ACTORS, CBSActor, PIBTActor, PlanStats, PrioritisedActor, register_planners
from .adg import ADG, ADG_ACTORS, ADGActor, Makespan, MakespanHook, build_adg, is_acyclic
from .cbs import cbs
from .graph import PlanGraph, plan_graph
from .instance import check_instance, random_instance, task_instance
from .lacam import lacam
from .lns import improve, lns_plan
from .paths import PlanError, PlanResult, lower_bound, moves_from_path, path_cost, sum_of_costs, trim
from .pbs import pbs
from .pibt import PIBT, pibt_solve, pibt_step
from .prioritised import ORDERS, WindowedPlanner, plan_window, prioritised_plan
from .scen import Scenario, ScenarioAgent, ScenarioError, load_scen
from .spacetime import Reservations, SearchTimeout, plan_path
from .validate import Conflict, Validation, assert_valid, validate_plan

__all__ = [
    "ADG",
    "ADG_ACTORS",
    "ADGActor",
    "Makespan",
    "MakespanHook",
    "build_adg",
    "is_acyclic",
    "ORDERS",
    "PIBT",
    "PLANNER_ACTORS",
    "CBSActor",
    "PIBTActor",
    "PlanStats",
    "PrioritisedActor",
    "Conflict",
    "PlanError",
    "PlanGraph",
    "PlanResult",
    "Reservations",
    "Scenario",
    "ScenarioAgent",
    "ScenarioError",
    "SearchTimeout",
    "Validation",
    "WindowedPlanner",
    "assert_valid",
    "cbs",
    "check_instance",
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
    "plan_window",
    "prioritised_plan",
    "random_instance",
    "register_planners",
    "sum_of_costs",
    "task_instance",
    "trim",
    "validate_plan",
]
