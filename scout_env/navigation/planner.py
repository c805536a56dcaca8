"""Global planner on the C_nav costmap: eq. (16) shortest path, smoothing, blocked check."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

from .config import NavigationConfig
from .costs import PathCost, cost_lut, cost_to_go
from .grid import cell_to_world, check_codes, check_grid, in_bounds, world_to_cell

__all__ = ["Plan", "plan_path", "path_blocked", "smooth_path", "path_length", "check_start"]


@dataclass(frozen=True)
class Plan:
    """A planned path. ok False: no path; `reason` says why, the arrays are empty."""

    ok: bool
    reason: str
    path_xy: np.ndarray  # (N, 2) world waypoints, first = start, last = goal
    path_ij: np.ndarray  # (N, 2) grid cells of the unsmoothed path (for path_blocked)
    cost: float  # J_nav of the path (eq. 16), inf when not ok
    length_m: float
    goal_xy: np.ndarray  # the goal actually planned to (moved if the asked one was blocked)
    goal_moved: bool


def path_length(path_xy: np.ndarray) -> float:
    p = np.asarray(path_xy, dtype=np.float64)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


def smooth_path(path_xy: np.ndarray, window: int) -> np.ndarray:
    """Moving average of the waypoints (edge-replicated), endpoints kept exactly."""
    p = np.asarray(path_xy, dtype=np.float64)
    if window <= 1 or len(p) < 3:
        return p.copy()
    out = uniform_filter1d(p, size=int(window), axis=0, mode="nearest")
    out[0], out[-1] = p[0], p[-1]
    return out


def _fail(reason: str, goal_xy) -> Plan:
    e = np.zeros((0, 2))
    return Plan(False, reason, e, e.astype(np.int64), float("inf"), 0.0, np.asarray(goal_xy, float), False)


def goal_window(J: np.ndarray, goal_ij, radius_m: float, resolution: float) -> tuple[np.ndarray, tuple[int, int]]:
    """plan_path's goal search: the cost-to-go `J` within `radius_m` of cell `goal_ij` (inf outside that disc,
    clipped to the map) and the window's first cell (i0, j0)."""
    rad = int(np.floor(radius_m / float(resolution) + 1e-9))
    gi, gj = int(goal_ij[0]), int(goal_ij[1])
    i0, i1 = max(gi - rad, 0), min(gi + rad + 1, J.shape[0])
    j0, j1 = max(gj - rad, 0), min(gj + rad + 1, J.shape[1])
    ii, jj = np.mgrid[i0:i1, j0:j1]
    return np.where((ii - gi) ** 2 + (jj - gj) ** 2 <= rad * rad, J[i0:i1, j0:j1], np.inf), (i0, j0)


def plan_path(cost_nav, start_xy, goal_xy, origin, resolution,
              config: NavigationConfig = NavigationConfig(), observed=None) -> Plan:
    """Cheapest eq. (16) path from start_xy to goal_xy; world-frame waypoints (N, 2).

    A start or goal outside the map raises ValueError. A goal cell that is blocked or
    unreachable is replaced by the cheapest reachable cell within goal_search_radius_m;
    if there is none the plan is returned with ok=False and a reason.
    """
    check_grid(cost_nav, observed)
    shape = cost_nav.shape
    s_ij = world_to_cell(start_xy, origin, resolution)
    g_ij = world_to_cell(goal_xy, origin, resolution)
    if not in_bounds(s_ij, shape):
        raise ValueError(f"start {tuple(np.asarray(start_xy, float))} is outside the map (cell {tuple(s_ij)}, shape {shape})")
    if not in_bounds(g_ij, shape):
        raise ValueError(f"goal {tuple(np.asarray(goal_xy, float))} is outside the map (cell {tuple(g_ij)}, shape {shape})")
    ctg = cost_to_go(cost_nav, s_ij, resolution, config.path_cost, observed, goal_ij=g_ij)
    goal_moved = False
    if not np.isfinite(ctg.J[g_ij[0], g_ij[1]]):
        # the early stop never fired, so ctg.J is the full sweep: search around the goal
        win, (i0, j0) = goal_window(ctg.J, g_ij, config.goal_search_radius_m, resolution)
        if not np.isfinite(win).any():
            code = int(cost_nav[g_ij[0], g_ij[1]])
            what = "unknown" if code == 255 or (observed is not None and not observed[tuple(g_ij)]) else f"C_nav {code}"
            return _fail(f"no path: goal cell {tuple(g_ij)} ({what}) and every cell within "
                         f"{config.goal_search_radius_m} m unreachable", goal_xy)
        k = np.unravel_index(np.argmin(win), win.shape)
        g_ij = np.array([i0 + k[0], j0 + k[1]])
        goal_moved = True
    cells = ctg.path_cells(g_ij)
    if len(cells) == 1:  # start and goal share a cell: a one-segment path
        cells = np.vstack([cells, cells])
    xy = cell_to_world(cells, origin, resolution)
    xy[0] = np.asarray(start_xy, dtype=np.float64)
    goal_used = xy[-1].copy() if goal_moved else np.asarray(goal_xy, dtype=np.float64)
    xy[-1] = goal_used
    xy = smooth_path(xy, config.path_smoothing_window)
    return Plan(True, "", xy, cells, float(ctg.J[g_ij[0], g_ij[1]]), path_length(xy), goal_used, goal_moved)


def path_blocked(path_ij, cost_nav, path_cost: PathCost = PathCost(), observed=None,
                 start_index: int = 0) -> bool:
    """True if any cell of path_ij after start_index is now blocked (lethal, outside the
    map, or unknown while unknown_cost is None). Footprint inflation never blocks, so a
    path planned next to a rock stays valid. The robot's own cell (start_index) is skipped.
    """
    check_grid(cost_nav, observed, values=False)  # a control-tick check: only the path's codes are read
    c = np.asarray(path_ij, dtype=np.int64)
    if c.ndim != 2 or c.shape[1] != 2:
        raise ValueError(f"path_ij must have shape (N, 2), got {c.shape}")
    c = c[int(start_index) + 1:]
    if len(c) == 0:
        return False
    if not in_bounds(c, cost_nav.shape).all():
        return True
    code = cost_nav[c[:, 0], c[:, 1]]
    check_codes(code)
    if observed is not None:
        code = np.where(observed[c[:, 0], c[:, 1]], code, 255)
    return bool((cost_lut(path_cost)[code] < 0).any())


def check_start(cost_nav, start_xy, origin, resolution, path_cost: PathCost = PathCost()) -> None:
    """ValueError naming the value if start_xy is outside the map or on a lethal cell."""
    check_grid(cost_nav)
    ij = world_to_cell(start_xy, origin, resolution)
    if not in_bounds(ij, cost_nav.shape):
        raise ValueError(f"start {tuple(np.asarray(start_xy, float))} is outside the map (cell {tuple(ij)}, shape {cost_nav.shape})")
    c = int(cost_nav[ij[0], ij[1]])
    if c != 255 and c >= path_cost.lethal_cost:
        raise ValueError(f"start {tuple(np.asarray(start_xy, float))} is inside an obstacle: cell {tuple(ij)} has "
                         f"C_nav {c} >= lethal_cost {path_cost.lethal_cost}")
