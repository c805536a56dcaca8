"""Navigation: eq. (16) cost sweep, global planner, regulated pure pursuit, navigator."""
from .config import VX_LIMITS, VY_LIMITS, WZ_LIMITS, NavigationConfig
from .costs import CostToGo, PathCost, cost_to_go
from .grid import cell_to_world, check_grid, in_bounds, world_to_cell
from .navigator import NavStatus, Navigator
from .planner import Plan, check_start, path_blocked, path_length, plan_path, smooth_path
from .rpp import RegulatedPurePursuit, RppDiagnostics, cap_turn_rate, rpp_command, rpp_command_numpy
from .stuck import ProgressChecker, StuckDetector

__all__ = [
    "VX_LIMITS", "VY_LIMITS", "WZ_LIMITS", "NavigationConfig", "CostToGo", "PathCost", "cost_to_go",
    "cell_to_world", "check_grid", "in_bounds", "world_to_cell", "NavStatus", "Navigator", "Plan",
    "check_start", "path_blocked", "path_length", "plan_path", "smooth_path", "RegulatedPurePursuit",
    "RppDiagnostics", "cap_turn_rate", "rpp_command", "rpp_command_numpy", "ProgressChecker", "StuckDetector",
]
