"""Candidate exploration targets: eq. (16) J_nav from one sweep and eq. (17) selection."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from scout_env.navigation.costs import CostToGo, cost_to_go, near_lethal
from scout_env.navigation.grid import cell_to_world, check_grid, in_bounds, world_to_cell

from .config import ExplorationConfig
from .frontiers import cluster_frontiers, frontier_mask, info_gain, subregion_mean_cost
from .roi import RegionOfInterest

__all__ = ["FrontierCandidates", "target_score", "find_candidates"]


def target_score(j_nav, info, lambda_p: float, lambda_i: float) -> np.ndarray:
    """Eq. (17) objective lambda_p J_nav - lambda_i I (the target is its argmin)."""
    return lambda_p * np.asarray(j_nav, dtype=np.float64) - lambda_i * np.asarray(info, dtype=np.float64)


@dataclass(frozen=True)
class FrontierCandidates:
    """Up to K candidates, best (lowest eq. 17 score) first, padded to K.

    One candidate per frontier cluster piece (clusters cut by a cluster_split_m grid): the
    piece's cell with the lowest score, so the first candidate is the eq. (17) argmin over
    all valid frontier cells. Padding rows have
    mask False, NaN floats and -1 cells.
    """

    xy: np.ndarray  # (K, 2) world
    ij: np.ndarray  # (K, 2) cells
    j_nav: np.ndarray  # (K,) eq. 16
    info_gain: np.ndarray  # (K,) m^2
    score: np.ndarray  # (K,) eq. 17 objective
    cluster_size: np.ndarray  # (K,) cells of the candidate's cluster piece (after filtering)
    mask: np.ndarray  # (K,) bool: valid rows
    counts: dict = field(default_factory=dict)  # cells dropped at each stage, clusters
    frontier: np.ndarray | None = None  # (H, W) bool: frontier cells that survived the filters
    sweep: CostToGo | None = None  # the sweep from the robot (reusable for planning)

    @property
    def n_valid(self) -> int:
        return int(self.mask.sum())


def split_labels(labels: np.ndarray, cells: np.ndarray, tile_cells: int, shape) -> np.ndarray:
    """Cut cluster labels (n,) of cells (n, 2) by a grid of tile_cells: dense new labels >= 1."""
    nt_j = -(-shape[1] // tile_cells)
    tile = (cells[:, 0] // tile_cells) * nt_j + cells[:, 1] // tile_cells
    _, piece = np.unique(labels * (nt_j * (-(-shape[0] // tile_cells))) + tile, return_inverse=True)
    return piece.reshape(-1) + 1


@numba.njit(cache=True)
def _in_any_disc(xy, discs):
    """(n,) bool: point within (distance <= radius) of any (x, y, radius) row of `discs`.

    The distance is computed as np.linalg.norm does for 2 components, one pair at a time: the
    blacklist grows with every target, and n x m x 2 temporaries dominated late in a mission.
    """
    out = np.zeros(xy.shape[0], dtype=np.bool_)
    for i in range(xy.shape[0]):
        for k in range(discs.shape[0]):
            dx = xy[i, 0] - discs[k, 0]
            dy = xy[i, 1] - discs[k, 1]
            if math.sqrt(dx * dx + dy * dy) <= discs[k, 2]:
                out[i] = True
                break
    return out


def _empty(K, counts, frontier, sweep):
    return FrontierCandidates(np.full((K, 2), np.nan), np.full((K, 2), -1, np.int64), np.full(K, np.nan),
                              np.full(K, np.nan), np.full(K, np.nan), np.zeros(K, np.int64), np.zeros(K, bool),
                              counts, frontier, sweep)


def find_candidates(cost_nav, observed, origin, resolution, robot_xy, roi: RegionOfInterest,
                    config: ExplorationConfig = ExplorationConfig(), blacklist=()) -> FrontierCandidates:
    """Frontiers in the RoI -> filtered, clustered, scored candidates (paper II-E).

    blacklist: iterable of (x, y, radius_m); frontier cells within radius are excluded.
    """
    check_grid(cost_nav, observed)
    r = float(resolution)
    shape = cost_nav.shape
    K = int(config.max_candidates)
    rc = world_to_cell(robot_xy, origin, r)
    if not in_bounds(rc, shape):
        raise ValueError(f"robot_xy {tuple(np.asarray(robot_xy, float))} is outside the map (cell {tuple(rc)}, shape {shape})")
    roi_mask = roi.mask(shape, origin, r)
    fm = frontier_mask(observed, roi_mask, config.frontier_unknown_roi_only)
    counts = {"frontier_cells": int(fm.sum())}
    # cost discarding: lethal cells, and cells of relatively high-cost sub-regions
    pc = config.path_cost
    lethal = (cost_nav >= pc.lethal_cost) & (cost_nav != 255)
    thr = float(config.frontier_cost_max)
    if config.frontier_cost_percentile is not None:
        known_roi = roi_mask & observed & (cost_nav != 255)
        if known_roi.any():
            thr = min(thr, float(np.percentile(cost_nav[known_roi], config.frontier_cost_percentile)))
    counts["cost_threshold"] = thr
    sub = subregion_mean_cost(cost_nav, observed, int(round(config.frontier_cost_window_m / r)))
    costly = lethal | (sub > thr)  # NaN (no known cost around) compares False: kept
    # a target is a place to stand: none inside the footprint of a lethal cell (the planner's inflation)
    near = near_lethal(cost_nav, r, pc, observed)
    if near is not None:
        costly |= near
    counts["dropped_cost"] = int((fm & costly).sum())
    fm &= ~costly
    labels, sizes, dropped_small = cluster_frontiers(fm, config.min_cluster_cells)
    counts["dropped_small_cluster"] = dropped_small
    counts["clusters"] = int((sizes > 0).sum())
    fm = labels > 0
    ii, jj = np.nonzero(fm)
    cells = np.stack([ii, jj], axis=1)
    # J is read at the frontier cells only: the sweep may stop once they are settled
    sweep = cost_to_go(cost_nav, rc, r, pc, observed, settle=cells) if pc.lambda_d > 0 else \
        cost_to_go(cost_nav, rc, r, pc, observed)
    xy = cell_to_world(cells, origin, r)
    keep = np.ones(len(cells), bool)
    # blacklisted targets
    bl = np.asarray(list(blacklist), dtype=np.float64).reshape(-1, 3)
    if len(bl) and len(cells):
        hit = _in_any_disc(np.ascontiguousarray(xy), bl)
        counts["dropped_blacklist"] = int((hit & keep).sum())
        keep &= ~hit
    else:
        counts["dropped_blacklist"] = 0
    near = np.linalg.norm(xy - np.asarray(robot_xy, float)[None, :], axis=1) < config.min_target_distance_m
    counts["dropped_too_close"] = int((near & keep).sum())
    keep &= ~near
    J = sweep.J[ii, jj]
    unreach = ~np.isfinite(J)
    counts["dropped_unreachable"] = int((unreach & keep).sum())
    keep &= ~unreach
    counts["candidate_cells"] = int(keep.sum())
    frontier = np.zeros(shape, bool)
    frontier[ii[keep], jj[keep]] = True
    if not keep.any():
        return _empty(K, counts, frontier, sweep)
    cells, xy, J = cells[keep], xy[keep], J[keep]
    lab = labels[cells[:, 0], cells[:, 1]].astype(np.int64)
    if config.cluster_split_m is not None:
        lab = split_labels(lab, cells, int(np.ceil(config.cluster_split_m / r)), shape)
        sizes = np.bincount(lab)
    unknown = ~observed
    if config.info_gain_roi_only:
        unknown &= roi_mask
    I = info_gain(unknown, cells, config.sensor_range_m, r)
    poor = I < config.min_info_gain_m2
    counts["dropped_low_info"] = int(poor.sum())
    if poor.all():
        return _empty(K, counts, frontier, sweep)
    cells, xy, J, lab, I = cells[~poor], xy[~poor], J[~poor], lab[~poor], I[~poor]
    S = target_score(J, I, config.lambda_p, config.lambda_i)
    order = np.lexsort((S, lab))  # by cluster, then score
    _, first = np.unique(lab[order], return_index=True)
    best = order[first]  # the best cell of each cluster
    best = best[np.argsort(S[best], kind="stable")][:K]
    n = len(best)
    out = _empty(K, counts, frontier, sweep)
    out.xy[:n], out.ij[:n], out.j_nav[:n] = xy[best], cells[best], J[best]
    out.info_gain[:n], out.score[:n] = I[best], S[best]
    out.cluster_size[:n] = sizes[lab[best]]
    out.mask[:n] = True
    return out
