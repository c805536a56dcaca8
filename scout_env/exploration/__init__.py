"""Frontier exploration in a square RoI (paper II-E, III-B): frontiers, eq. (16)-(17).

Mission loop (cost_nav uint8 0..252 / 255 unknown, observed bool, both [row = y, col = x]):

    explorer = FrontierExplorer(RegionOfInterest.paper("A", center), terrain_extent=terrain.extent)
    nav = Navigator(NavigationConfig())
    nav.set_goal(explorer.approach_goal, cost, observed, origin, r, pose, t)   # approach (III-B)
    ... nav.step(pose, v, cost, t, observed) until explorer.inside(pose) ...
    explorer.start(t)
    while not (d := explorer.decide(cost, observed, origin, r, pose[:2], t)).done:
        nav.set_goal(d.target_xy, cost, observed, origin, r, pose, t)
        ... cmd, st = nav.step(pose, v, cost, t, observed) while st.state == "active" ...
        explorer.report_reached(d.target_xy) if st.state == "reached" else explorer.report_failed(d.target_xy)
    d.reason in ("time_budget", "coverage", "no_frontier", "unreachable")

`d.candidates` (FrontierCandidates, K rows + mask) is the discrete action set of ScoutExplore-v0.
"""
from .config import ROIS, ExplorationConfig
from .explorer import ExplorationDecision, FrontierExplorer, coverage
from .frontiers import cluster_frontiers, disc_cell_count, frontier_mask, info_gain, subregion_mean_cost
from .roi import RegionOfInterest
from .targets import FrontierCandidates, find_candidates, target_score

__all__ = [
    "ROIS", "ExplorationConfig", "ExplorationDecision", "FrontierExplorer", "coverage",
    "cluster_frontiers", "disc_cell_count", "frontier_mask", "info_gain", "subregion_mean_cost",
    "RegionOfInterest", "FrontierCandidates", "find_candidates", "target_score",
]
