"""Scenarios, the closed-loop simulator and its metrics."""

from .library import builtin_names, builtin_scenario
from .metrics import RunMetrics
from .scenario import Scenario, load_scenario, scenario_from_dict
from .simulator import SimulationResult, simulate

__all__ = ["RunMetrics", "Scenario", "SimulationResult", "builtin_names", "builtin_scenario",
           "load_scenario", "scenario_from_dict", "simulate"]
