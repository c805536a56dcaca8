"""Stateful frontier explorer: RoI, blacklist, eq. (17) target choice, termination."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import ExplorationConfig
from .roi import RegionOfInterest
from .targets import FrontierCandidates, find_candidates

__all__ = ["ExplorationDecision", "FrontierExplorer", "coverage"]

# "unreachable": frontier cells remain in the RoI but no path leads to any of them from the robot
# (e.g. it slid into a crater whose walls are lethal); the mission may stand it up elsewhere (counted)
STOP_REASONS = ("time_budget", "coverage", "no_frontier", "unreachable")


def coverage(observed: np.ndarray, roi_mask: np.ndarray) -> float:
    """Fraction of RoI cells observed (paper III-C; the map starts all unknown)."""
    n = int(np.count_nonzero(roi_mask))
    if n == 0:
        raise ValueError("roi_mask has no cells")
    return int(np.count_nonzero(observed & roi_mask)) / n


@dataclass(frozen=True)
class ExplorationDecision:
    done: bool
    reason: str  # "" while exploring, else one of STOP_REASONS
    target_xy: np.ndarray | None  # eq. (17) argmin, None when done
    candidates: FrontierCandidates | None
    coverage: float  # 0..1
    elapsed_s: float


class FrontierExplorer:
    """Holds the RoI, the config and the blacklist of failed / reached targets."""

    def __init__(self, roi: RegionOfInterest, config: ExplorationConfig = ExplorationConfig(),
                 terrain_extent=None):
        if not isinstance(roi, RegionOfInterest):
            raise ValueError(f"roi must be a RegionOfInterest, got {type(roi).__name__}")
        if terrain_extent is not None:
            roi.check_inside(terrain_extent)
        self.roi = roi
        self.config = config
        self.blacklist: list[tuple[float, float, float]] = []  # (x, y, radius)
        self.t_start: float | None = None
        self._mask_key = None

    @property
    def approach_goal(self) -> np.ndarray:
        """Paper III-B: a scout starting outside the RoI first navigates to its centre."""
        return np.asarray(self.roi.center_xy, dtype=np.float64)

    def inside(self, xy) -> bool:
        return bool(self.roi.contains(np.asarray(xy, dtype=np.float64)[:2]))

    def start(self, t: float) -> None:
        """Start the exploration clock (after the approach phase)."""
        self.t_start = float(t)

    def roi_mask(self, shape, origin, resolution) -> np.ndarray:
        key = (tuple(shape), float(origin[0]), float(origin[1]), float(resolution))
        if key != self._mask_key:
            self._mask = self.roi.mask(shape, origin, resolution)
            self._mask_key = key
            rows, cols = np.nonzero(self._mask)
            # the mask's bounding box: coverage counts there only (a quarter of the map or less)
            self._mask_box = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1)) if rows.size else \
                (slice(0, 0), slice(0, 0))
        return self._mask

    def coverage(self, observed, origin, resolution) -> float:
        mask = self.roi_mask(observed.shape, origin, resolution)
        return coverage(observed[self._mask_box], mask[self._mask_box])

    def report_failed(self, target_xy) -> None:
        x, y = (float(v) for v in target_xy)
        self.blacklist.append((x, y, self.config.blacklist_radius_m))

    def report_reached(self, target_xy) -> None:
        x, y = (float(v) for v in target_xy)
        if self.config.reached_blacklist_radius_m > 0:
            self.blacklist.append((x, y, self.config.reached_blacklist_radius_m))

    def candidates(self, cost_nav, observed, origin, resolution, robot_xy) -> FrontierCandidates:
        return find_candidates(cost_nav, observed, origin, resolution, robot_xy, self.roi, self.config, self.blacklist)

    def trapped(self, cand: FrontierCandidates, observed, origin, resolution) -> bool:
        """Frontier cells were dropped only as unreachable, and the robot's sweep reaches less than
        `trapped_reachable_fraction` of the observed RoI cells: the robot is enclosed."""
        if cand.counts.get("candidate_cells", 0) or not cand.counts.get("dropped_unreachable", 0) or cand.sweep is None:
            return False
        mapped = self.roi_mask(observed.shape, origin, resolution) & observed
        reach = np.count_nonzero(np.isfinite(cand.sweep.J) & mapped)
        return reach < self.config.trapped_reachable_fraction * np.count_nonzero(mapped)

    def decide(self, cost_nav, observed, origin, resolution, robot_xy, t: float) -> ExplorationDecision:
        """Next target, or done with the reason: time budget, coverage goal, no frontier, unreachable."""
        if self.t_start is None:
            self.start(t)
        elapsed = float(t) - self.t_start
        cov = self.coverage(observed, origin, resolution)
        if elapsed >= self.config.time_budget_s:
            return ExplorationDecision(True, "time_budget", None, None, cov, elapsed)
        if cov >= self.config.coverage_goal:
            return ExplorationDecision(True, "coverage", None, None, cov, elapsed)
        cand = self.candidates(cost_nav, observed, origin, resolution, robot_xy)
        if cand.n_valid == 0:
            reason = "unreachable" if self.trapped(cand, observed, origin, resolution) else "no_frontier"
            return ExplorationDecision(True, reason, None, cand, cov, elapsed)
        return ExplorationDecision(False, "", cand.xy[0].copy(), cand, cov, elapsed)
