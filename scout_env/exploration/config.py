"""All tunables of frontier exploration (paper II-E, III-B)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scout_env.navigation.costs import PathCost

# Paper RoIs (III-C): side length in metres.
ROIS = {"A": 20.0, "B": 30.0, "C": 40.0}


@dataclass(frozen=True)
class ExplorationConfig:
    # eq. (16) cost model: the same defaults as NavigationConfig.path_cost, so J_nav of a
    # target equals the cost of the path the planner then follows.
    path_cost: PathCost = field(default_factory=PathCost)
    # eq. (17) weights (open in the paper). J is in equivalent metres (lambda_d = 1), I in
    # m^2: lambda_i / lambda_p = 0.25 m/m^2 values a full sensor disc (28 m^2) like ~7 m of
    # free walking, ~14 s at 0.5 m/s, about the time the robot needs to map that area itself.
    # 0.1 (with the grid+far depth pattern) walks 11-16 % less with the learned policy, but its
    # routes fell more often: 44 vs 28 falls over 30 paired episodes (eval/NOTES.md).
    lambda_p: float = 1.0
    lambda_i: float = 0.25
    # info gain disc radius: 3.0 m gives the area of the D455 view wedge (87 deg x 6 m =
    # 27 m^2), the area one look from the candidate can reveal.
    sensor_range_m: float = 3.0
    # a frontier cell that can reveal less than this (m^2 of RoI unknown in its sensor disc) is no
    # target: occlusion shadows behind rocks keep such slivers alive and each would cost a stop;
    # 1 m^2 = 0.25 % of RoI-A, well inside the 2 % the coverage goal of 98 % leaves
    min_info_gain_m2: float = 1.0
    # count only unknown cells inside the RoI (coverage is measured there)
    info_gain_roi_only: bool = True
    # frontiers border unknown cells *inside* the RoI only: otherwise the unexplored world
    # outside keeps a frontier alive on the RoI border and exploration never ends
    frontier_unknown_roi_only: bool = True
    # "cells in relatively higher-cost sub-regions are discarded using C_nav": a frontier cell
    # is dropped when the mean C_nav of the known cells in its sub-region (a square window,
    # 0.5 m ~ one Go2 footprint) exceeds the threshold = min(frontier_cost_max, the given
    # percentile of the known C_nav in the RoI; None = absolute level only).
    # 150 ~ T_c 0.41 ~ a 0.47 rad slope (27 deg): the Go2 can walk it but it is poor ground to stand on
    # (the exploration falls were on 26-32 deg crater walls, eval/NOTES.md).
    frontier_cost_max: float = 150.0
    frontier_cost_window_m: float = 0.5
    frontier_cost_percentile: float | None = None
    # clusters smaller than this are noise (one or two unlucky depth pixels): 5 cells = 0.5 m
    min_cluster_cells: int = 5
    # a long frontier (a whole ring around the robot is one cluster) is cut into pieces by
    # a grid of this size, one candidate per piece: distinct viewpoints ~ one sensor
    # footprint apart (2 x 3 m). None: one candidate per cluster.
    cluster_split_m: float | None = 6.0
    # discrete action set of ScoutExplore-v0: the K best pieces, one cell each
    max_candidates: int = 8
    # frontier cells closer than this to the robot are not targets: within 2x the goal
    # tolerance (0.25 m) a target would be "reached" without moving
    min_target_distance_m: float = 0.5
    # failed / unreachable targets: frontier cells within this radius are excluded
    # (a failure is usually an obstacle of ~1 m, the largest rocks 0.6 m plus footprint)
    blacklist_radius_m: float = 1.0
    # reached targets whose frontier survived (occluded cells) would be picked again forever;
    # 1.5 m = half the info-gain disc: what is still unknown that close is an occlusion shadow
    # (crater floors, the lee of rocks) that another step next to it will not reveal either
    reached_blacklist_radius_m: float = 1.5
    # termination (paper III-C): no valid frontier, coverage goal, or the 1200 s budget
    coverage_goal: float = 0.99
    time_budget_s: float = 1200.0
    # no frontier reachable and the robot reaches less than this share of the mapped RoI: it is
    # enclosed (slid into a crater with lethal walls), not at the end of exploration -> "unreachable"
    trapped_reachable_fraction: float = 0.5

    def __post_init__(self):
        # field -> (holds, the allowed range as the error states it)
        checks = {
            "lambda_p": (self.lambda_p >= 0, ">= 0"), "lambda_i": (self.lambda_i >= 0, ">= 0"),
            "sensor_range_m": (self.sensor_range_m > 0, "> 0"),
            "min_info_gain_m2": (self.min_info_gain_m2 >= 0, ">= 0"),
            "frontier_cost_max": (0 <= self.frontier_cost_max <= 252, "in [0, 252] (C_nav)"),
            "frontier_cost_window_m": (self.frontier_cost_window_m >= 0, ">= 0"),
            "min_target_distance_m": (self.min_target_distance_m >= 0, ">= 0"),
            "blacklist_radius_m": (self.blacklist_radius_m >= 0, ">= 0"),
            "reached_blacklist_radius_m": (self.reached_blacklist_radius_m >= 0, ">= 0"),
            "coverage_goal": (0 < self.coverage_goal <= 1, "in (0, 1]"),
            "time_budget_s": (self.time_budget_s > 0, "> 0"),
            "trapped_reachable_fraction": (0 <= self.trapped_reachable_fraction <= 1, "in [0, 1]"),
        }
        for name, (ok, allowed) in checks.items():
            v = getattr(self, name)
            if not (np.isfinite(v) and ok):
                raise ValueError(f"ExplorationConfig.{name} = {v!r} is out of range: must be finite and {allowed}")
        if self.lambda_p == 0 and self.lambda_i == 0:
            raise ValueError("lambda_p and lambda_i cannot both be 0")
        if self.cluster_split_m is not None and not (np.isfinite(self.cluster_split_m) and self.cluster_split_m > 0):
            raise ValueError(f"cluster_split_m must be None or > 0, got {self.cluster_split_m!r}")
        if self.frontier_cost_percentile is not None and not 0 <= self.frontier_cost_percentile <= 100:
            raise ValueError(f"frontier_cost_percentile must be None or in [0, 100], got {self.frontier_cost_percentile!r}")
        for name in ("min_cluster_cells", "max_candidates"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ValueError(f"ExplorationConfig.{name} must be an integer >= 1, got {v!r}")
