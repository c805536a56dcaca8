"""Frontiers, information gain, eq. (17) target selection, blacklist, termination, RoI."""
import dataclasses

import numpy as np
import pytest
from scipy.ndimage import convolve

from scout_env.exploration import (ROIS, ExplorationConfig, FrontierExplorer, RegionOfInterest, cluster_frontiers,
                                   disc_cell_count, find_candidates, frontier_mask, info_gain)
from scout_env.exploration.frontiers import subregion_mean_cost
from scout_env.navigation import PathCost

R = 0.1


def square_known(h, w, i0, i1, j0, j1):
    obs = np.zeros((h, w), bool)
    obs[i0:i1, j0:j1] = True
    return obs


def ring(i0, i1, j0, j1, shape):
    m = np.zeros(shape, bool)
    m[i0:i1, j0:j1] = True
    m[i0 + 1:i1 - 1, j0 + 1:j1 - 1] = False
    return m


def test_known_square_frontier_is_its_border():
    obs = square_known(40, 50, 10, 25, 12, 30)
    f = frontier_mask(obs)
    assert np.array_equal(f, ring(10, 25, 12, 30, obs.shape))


def test_frontier_respects_roi_and_map_edge():
    obs = square_known(40, 40, 0, 20, 0, 40)  # touches the map edge on three sides
    f = frontier_mask(obs)
    expect = np.zeros_like(obs)
    expect[19, :] = True  # beyond the map edge is not unknown
    assert np.array_equal(f, expect)
    roi = np.zeros_like(obs)
    roi[5:35, 10:30] = True
    fr = frontier_mask(obs, roi)
    assert np.array_equal(fr, expect & roi)
    assert not (fr & ~roi).any()
    # unknown only outside the RoI: no frontier (the RoI is fully observed)
    obs2 = obs | roi
    assert not frontier_mask(obs2, roi).any()
    assert frontier_mask(obs2, roi, unknown_roi_only=False).any()


def test_frontier_ignores_cost_values():
    obs = square_known(20, 20, 5, 15, 5, 15)
    assert np.array_equal(frontier_mask(obs), ring(5, 15, 5, 15, obs.shape))  # no cost input at all


def test_small_clusters_dropped_and_counted():
    m = np.zeros((30, 30), bool)
    m[2, 2:12] = True  # 10 cells
    m[20, 20:23] = True  # 3 cells
    labels, sizes, dropped = cluster_frontiers(m, 5)
    assert dropped == 3 and sorted(sizes[sizes > 0].tolist()) == [10]
    assert (labels[20, 20:23] == 0).all() and (labels[2, 2:12] > 0).all()


def test_cluster_sizes_match_scipy_label_on_random_mask():
    from scipy import ndimage
    m = np.random.default_rng(3).random((80, 90)) < 0.3
    labels, sizes, dropped = cluster_frontiers(m, 4)
    ref, n = ndimage.label(m, structure=np.ones((3, 3)))
    ref_sizes = np.bincount(ref.ravel())[1:]
    assert sorted(sizes[sizes > 0].tolist()) == sorted(ref_sizes[ref_sizes >= 4].tolist())
    assert dropped == int(ref_sizes[ref_sizes < 4].sum())
    assert np.array_equal(labels > 0, np.isin(ref, 1 + np.flatnonzero(ref_sizes >= 4)))
    assert np.array_equal(np.bincount(labels[labels > 0], minlength=len(sizes))[1:], sizes[1:])


def test_info_gain_fully_unknown_disc_is_disc_area():
    unknown = np.ones((101, 101), bool)
    I = info_gain(unknown, np.array([[50, 50]]), 3.0, R)
    assert I[0] == pytest.approx(disc_cell_count(3.0, R) * R ** 2)
    assert I[0] == pytest.approx(np.pi * 3.0 ** 2, rel=0.01)


def test_info_gain_matches_convolution_on_random_mask():
    rng = np.random.default_rng(0)
    unknown = rng.random((60, 70)) < 0.4
    rad = 1.2
    d = np.arange(-12, 13)
    disc = ((d[:, None] ** 2 + d[None, :] ** 2) * R * R <= rad * rad + 1e-12).astype(int)
    ref = convolve(unknown.astype(int), disc, mode="constant", cval=0) * R * R
    cells = np.argwhere(np.ones_like(unknown))
    I = info_gain(unknown, cells, rad, R)
    assert np.allclose(I, ref[cells[:, 0], cells[:, 1]])


def designed_map():
    """40 x 40 m map, all observed at C_nav 0 except two unknown pockets in the 20 m RoI:
    W = 1 x 1 m, 3 m west of the robot (near, little to see); E = 6 x 6 m whose west
    edge is 5 m east of the robot (farther, a lot to see). Robot at (0.05, 0.05)."""
    H = W = 400
    origin = (-20.0, -20.0)
    obs = np.ones((H, W), bool)
    obs[195:205, 160:170] = False  # W: x in [-4, -3), y in [-0.5, 0.5)
    obs[170:230, 250:310] = False  # E: x in [5, 11), y in [-3, 3)
    cost = np.where(obs, 0, 255).astype(np.uint8)
    return cost, obs, origin


ROBOT = (0.05, 0.05)


def brute_force_scores(cost, obs, origin, roi, cfg):
    """Eq. (17) for every frontier cell from independent computations: octile distance
    (uniform C_nav 0, no obstacles) and a convolution for I."""
    f = frontier_mask(obs, roi.mask(obs.shape, origin, R))
    cells = np.argwhere(f)
    rc = np.array([200, 200])
    di, dj = np.abs(cells - rc).T
    J = ((np.maximum(di, dj) - np.minimum(di, dj)) + np.sqrt(2) * np.minimum(di, dj)) * R * cfg.path_cost.lambda_d
    n = int(cfg.sensor_range_m / R)
    d = np.arange(-n, n + 1)
    disc = ((d[:, None] ** 2 + d[None, :] ** 2) <= n * n).astype(int)
    unk = (~obs & roi.mask(obs.shape, origin, R)).astype(int)
    I = convolve(unk, disc, mode="constant")[cells[:, 0], cells[:, 1]] * R * R
    return cells, cfg.lambda_p * J - cfg.lambda_i * I


def test_target_selection_picks_the_expected_candidate():
    cost, obs, origin = designed_map()
    roi = RegionOfInterest((0.0, 0.0), 20.0)
    cfg = ExplorationConfig(cluster_split_m=None, lambda_i=0.25)
    c = find_candidates(cost, obs, origin, R, ROBOT, roi, cfg)
    assert c.n_valid == 2 and c.score[0] <= c.score[1]
    # the eq. (17) argmin over all frontier cells, from independent computations
    cells, S = brute_force_scores(cost, obs, origin, roi, cfg)
    assert c.score[0] == pytest.approx(S.min(), abs=1e-9)
    assert S[np.all(cells == c.ij[0], axis=1)][0] == pytest.approx(S.min(), abs=1e-9)
    assert np.allclose(c.score[c.mask], cfg.lambda_p * c.j_nav[c.mask] - cfg.lambda_i * c.info_gain[c.mask])
    # E has far more unknown around it: with lambda_i = 0.25 it wins over the nearer W
    assert c.xy[0, 0] > 4.0 and c.xy[1, 0] < -2.0
    # pure path cost (lambda_i = 0): the nearest frontier (W) wins
    c0 = find_candidates(cost, obs, origin, R, ROBOT, roi, dataclasses.replace(cfg, lambda_i=0.0))
    assert c0.xy[0, 0] < -2.0
    assert c0.j_nav[0] == pytest.approx(c0.sweep.J[tuple(c0.ij[0])])


def test_path_cost_not_straight_line_distance():
    cost, obs, origin = designed_map()
    roi = RegionOfInterest((0.0, 0.0), 20.0)
    cfg = ExplorationConfig(lambda_i=0.0, cluster_split_m=None)
    cost[150:250, 185] = 252  # a lethal wall between the robot and W, 10 m long
    c = find_candidates(cost, obs, origin, R, ROBOT, roi, cfg)
    assert c.xy[0, 0] > 4.0  # E wins: W is nearer in a straight line but not by path


def test_cost_based_discarding():
    cost, obs, origin = designed_map()
    roi = RegionOfInterest((0.0, 0.0), 20.0)
    cfg = ExplorationConfig(cluster_split_m=None)
    ring_e = np.zeros_like(obs)
    ring_e[165:235, 245:315] = True
    ring_e &= obs
    cost[ring_e] = 200  # E's surroundings lethal
    c = find_candidates(cost, obs, origin, R, ROBOT, roi, cfg)
    assert c.counts["dropped_cost"] > 0 and c.n_valid == 1 and c.xy[0, 0] < -2.0
    cost[ring_e] = 160  # above frontier_cost_max 150, not lethal
    c = find_candidates(cost, obs, origin, R, ROBOT, roi, cfg)
    assert c.n_valid == 1 and c.xy[0, 0] < -2.0
    c = find_candidates(cost, obs, origin, R, ROBOT, roi, dataclasses.replace(cfg, frontier_cost_max=170))
    assert c.n_valid == 2


def test_no_target_inside_a_lethal_cells_footprint():
    cost, obs, origin = designed_map()
    roi = RegionOfInterest((0.0, 0.0), 20.0)
    cfg = ExplorationConfig(cluster_split_m=None, lambda_i=0.0)
    base = find_candidates(cost, obs, origin, R, ROBOT, roi, cfg)
    w = base.frontier & (np.arange(obs.shape[1])[None, :] < 200)  # W's frontier cells
    cost[194:206, 171] = 252  # a 0.1 m lethal strip 0.1 m east of W's east edge (column 170)
    c = find_candidates(cost, obs, origin, R, ROBOT, roi, cfg)
    dropped = w & ~c.frontier
    cols = np.nonzero(dropped)[1]
    # the cells within the 0.25 m inflation radius of the strip go (columns 169-170), the rest of W stays
    assert dropped.any() and cols.min() >= 171 - 2 and (c.frontier & w).any()
    assert c.counts["dropped_cost"] >= dropped.sum()


def test_blacklist_radius():
    cost, obs, origin = designed_map()
    roi = RegionOfInterest((0.0, 0.0), 20.0)
    cfg = ExplorationConfig(cluster_split_m=None, blacklist_radius_m=1.0)
    ex = FrontierExplorer(roi, cfg)
    d = ex.decide(cost, obs, origin, R, ROBOT, 0.0)
    first = d.target_xy
    ex.report_failed(first)
    d2 = ex.decide(cost, obs, origin, R, ROBOT, 1.0)
    c = d2.candidates
    assert c.counts["dropped_blacklist"] > 0
    assert np.all(np.linalg.norm(c.xy[c.mask] - first, axis=1) > 1.0)
    ff = np.argwhere(c.frontier)
    fxy = np.stack([origin[0] + (ff[:, 1] + 0.5) * R, origin[1] + (ff[:, 0] + 0.5) * R], axis=1)
    dist = np.linalg.norm(fxy - first, axis=1)
    assert 1.0 < dist.min() <= 1.1 + 1e-9  # the next cell along the frontier, 0.1 m beyond the radius, survives


def test_candidates_padded_to_k_with_mask():
    cost, obs, origin = designed_map()
    c = find_candidates(cost, obs, origin, R, ROBOT, RegionOfInterest((0, 0), 20.0), ExplorationConfig())
    K = ExplorationConfig().max_candidates
    assert c.xy.shape == (K, 2) and c.mask.shape == (K,) and c.ij.shape == (K, 2)
    # W is one cluster; E's frontier is cut where the RoI's east edge (x = 10 m) crosses the pocket, and the
    # default 6 m cluster split cuts what is left into two
    assert c.n_valid == 3 and sorted(c.cluster_size[c.mask].tolist()) == [44, 61, 101]
    assert np.isnan(c.score[~c.mask]).all() and (c.ij[~c.mask] == -1).all()
    assert np.isfinite(c.j_nav[c.mask]).all() and (c.cluster_size[c.mask] > 0).all()


def test_termination_reasons():
    H = W = 200
    origin = (-10.0, -10.0)
    roi = RegionOfInterest((0.0, 0.0), 10.0)
    obs = np.ones((H, W), bool)
    cost = np.full((H, W), 20, np.uint8)
    ex = FrontierExplorer(roi, ExplorationConfig(coverage_goal=1.0))
    d = ex.decide(cost, obs, origin, R, (0.0, 0.0), 5.0)
    assert d.done and d.reason == "coverage" and d.coverage == 1.0
    obs[80:120, 80:120] = False  # unknown hole in the RoI
    cost[~obs] = 255
    d = ex.decide(cost, obs, origin, R, (0.0, 6.0), 10.0)
    assert not d.done and d.target_xy is not None and d.coverage < 1.0
    d = ex.decide(cost, obs, origin, R, (0.0, 6.0), 5.0 + 1200.0)
    assert d.done and d.reason == "time_budget"
    # the hole is surrounded by lethal terrain: no valid frontier
    ex2 = FrontierExplorer(roi, ExplorationConfig())
    cost[75:125, 75:125] = 252
    cost[~obs] = 255
    d = ex2.decide(cost, obs, origin, R, (0.0, 6.0), 0.0)
    assert d.done and d.reason == "no_frontier" and d.candidates.counts["dropped_cost"] > 0


def test_enclosed_robot_is_unreachable_not_the_end_of_exploration():
    H = W = 200
    origin = (-10.0, -10.0)
    roi = RegionOfInterest((0.0, 0.0), 10.0)
    obs = np.ones((H, W), bool)
    obs[60:75, 60:75] = False  # unknown pocket in the RoI (x, y in [-4, -2.5] m), open ground around it
    cost = np.full((H, W), 20, np.uint8)
    cost[~obs] = 255
    # the robot (0, 0) stands in a 2 m pit whose rim (0.5 m wide, beyond the 0.5 m escape zone) is lethal
    cost[ring(85, 115, 85, 115, (H, W)) | ring(86, 114, 86, 114, (H, W)) | ring(87, 113, 87, 113, (H, W))] = 252
    cost[ring(88, 112, 88, 112, (H, W)) | ring(89, 111, 89, 111, (H, W))] = 252
    d = FrontierExplorer(roi, ExplorationConfig()).decide(cost, obs, origin, R, (0.0, 0.0), 0.0)
    assert d.done and d.reason == "unreachable" and d.candidates.counts["dropped_unreachable"] > 0
    # outside the pit the same frontier is a target
    d = FrontierExplorer(roi, ExplorationConfig()).decide(cost, obs, origin, R, (3.0, 3.0), 0.0)
    assert not d.done
    # a frontier walled in where the robot reaches most of the mapped RoI: the end of exploration
    cost[56:79, 56:79] = 252
    cost[60:75, 60:75] = 255
    d = FrontierExplorer(roi, ExplorationConfig(frontier_cost_max=252)).decide(cost, obs, origin, R, (3.0, 3.0), 0.0)
    assert d.done and d.reason == "no_frontier"


def test_roi_validation_names_the_value():
    assert ROIS == {"A": 20.0, "B": 30.0, "C": 40.0}
    assert RegionOfInterest.paper("B", (1.0, 2.0)).area_m2 == 900.0
    with pytest.raises(ValueError, match=r"not square.*10\.0 m.*12\.0 m"):
        RegionOfInterest.from_bounds(0.0, 10.0, 0.0, 12.0)
    with pytest.raises(ValueError, match="no area"):
        RegionOfInterest.from_bounds(0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match=r"-3\.0"):
        RegionOfInterest((0.0, 0.0), -3.0)
    with pytest.raises(ValueError, match=r"terrain extent \(-20\.0, 20\.0.*largest side that fits around this "
                                         r"centre is 10 m"):
        RegionOfInterest((15.0, 0.0), 20.0).check_inside((-20.0, 20.0, -20.0, 20.0))
    with pytest.raises(ValueError, match="not inside"):
        FrontierExplorer(RegionOfInterest((15.0, 0.0), 20.0), terrain_extent=(-20, 20, -20, 20))
    with pytest.raises(ValueError, match="RoI name"):
        RegionOfInterest.paper("D", (0, 0))
    m = RegionOfInterest((0.0, 0.0), 20.0).mask((400, 400), (-20.0, -20.0), R)
    assert m.sum() == 200 * 200


@pytest.mark.parametrize("kw, allowed", [(dict(time_budget_s=-1.0), "time_budget_s = -1.0 is out of range: must be "
                                                                    "finite and > 0"),
                                         (dict(coverage_goal=1.5), "coverage_goal = 1.5 .* in \\(0, 1\\]"),
                                         (dict(frontier_cost_max=300), "in \\[0, 252\\] \\(C_nav\\)")])
def test_exploration_config_errors_state_the_allowed_range(kw, allowed):
    with pytest.raises(ValueError, match=allowed):
        ExplorationConfig(**kw)


def test_subregion_mean_cost_analytic_window():
    cost = np.zeros((11, 11), np.uint8)
    obs = np.ones((11, 11), bool)
    cost[5, 5] = 200
    m = subregion_mean_cost(cost, obs, 5)
    cheb = np.maximum(*np.abs(np.mgrid[0:11, 0:11] - 5))
    np.testing.assert_allclose(m[cheb <= 2], 200 / 25)  # one 200 among 25 known cells
    np.testing.assert_allclose(m[cheb > 2], 0.0)
    # a window cut by the map border averages only the cells inside it: 90 over the corner's 3 x 3
    cost[5, 5], cost[10, 10] = 0, 90
    assert subregion_mean_cost(cost, obs, 5)[10, 10] == pytest.approx(90 / 9)
    # unknown cells (unobserved, or C_nav 255) are left out, not counted as 0 or 255
    cost[10, 10], cost[4, 4] = 0, 255
    obs2 = obs.copy()
    obs2[6, 6] = False
    cost[5, 5] = 46
    assert subregion_mean_cost(cost, obs2, 5)[5, 5] == pytest.approx(46 / 23)
    # no known cell in the window: NaN; an even window is widened to the next odd size
    obs3 = np.zeros((11, 11), bool)
    obs3[0, 0] = True
    m3 = subregion_mean_cost(cost, obs3, 4)
    assert np.isnan(m3[5, 5]) and m3[2, 2] == 0.0 and np.isnan(m3[3, 3])


def test_frontier_cells_nearer_than_min_target_distance_are_dropped_and_counted():
    cost, obs, origin = designed_map()
    roi = RegionOfInterest((0.0, 0.0), 20.0)
    cfg = ExplorationConfig(cluster_split_m=None)
    robot = (-2.6, 0.05)  # 0.35 m east of W's east frontier column (x = -2.95)
    f = np.argwhere(frontier_mask(obs, roi.mask(obs.shape, origin, R)))
    fxy = np.stack([origin[0] + (f[:, 1] + 0.5) * R, origin[1] + (f[:, 0] + 0.5) * R], axis=1)
    near = np.linalg.norm(fxy - robot, axis=1) < cfg.min_target_distance_m
    c = find_candidates(cost, obs, origin, R, robot, roi, cfg)
    assert near.sum() > 0 and c.counts["dropped_too_close"] == near.sum()
    assert np.all(np.linalg.norm(c.xy[c.mask] - robot, axis=1) >= cfg.min_target_distance_m)
    assert not c.frontier[tuple(f[near].T)].any() and c.frontier[tuple(f[~near].T)].all()
    c0 = find_candidates(cost, obs, origin, R, robot, roi, dataclasses.replace(cfg, min_target_distance_m=0.0))
    assert c0.counts["dropped_too_close"] == 0


def test_a_frontier_with_too_little_unknown_around_it_is_no_candidate():
    cost, obs, origin = designed_map()
    roi = RegionOfInterest((0.0, 0.0), 20.0)
    cfg = ExplorationConfig(cluster_split_m=None)
    base = find_candidates(cost, obs, origin, R, ROBOT, roi, cfg)
    obs[100, 100:130] = False  # a 1-cell wide, 3 m long unknown strip at y = -9.95 m: 0.3 m2 < min_info_gain_m2
    cost[100, 100:130] = 255
    strip = np.zeros_like(obs)
    strip[99:102, 99:131] = True
    strip &= frontier_mask(obs, roi.mask(obs.shape, origin, R))  # its RoI part (y = -10 m is the RoI's edge)
    assert info_gain(~obs, np.argwhere(strip), cfg.sensor_range_m, R).max() <= 0.3 + 1e-9 < cfg.min_info_gain_m2
    c = find_candidates(cost, obs, origin, R, ROBOT, roi, cfg)
    assert base.counts["dropped_low_info"] == 0 and c.counts["dropped_low_info"] == strip.sum() > 0
    assert c.counts["frontier_cells"] == base.counts["frontier_cells"] + strip.sum()
    assert c.n_valid == base.n_valid and np.allclose(c.xy[c.mask], base.xy[base.mask])
    assert not np.any(np.abs(c.xy[c.mask, 1] + 9.95) < 0.2)


def test_a_reached_target_blacklists_its_surroundings():
    cost, obs, origin = designed_map()
    roi = RegionOfInterest((0.0, 0.0), 20.0)
    cfg = ExplorationConfig(cluster_split_m=None)
    ex = FrontierExplorer(roi, cfg)
    first = ex.decide(cost, obs, origin, R, ROBOT, 0.0).target_xy
    ex.report_reached(first)
    assert ex.blacklist[-1] == (float(first[0]), float(first[1]), cfg.reached_blacklist_radius_m)
    c = ex.decide(cost, obs, origin, R, ROBOT, 1.0).candidates
    assert c.counts["dropped_blacklist"] > 0
    assert np.all(np.linalg.norm(c.xy[c.mask] - first, axis=1) > cfg.reached_blacklist_radius_m)
    off = FrontierExplorer(roi, dataclasses.replace(cfg, reached_blacklist_radius_m=0.0))
    off.report_reached(first)
    assert off.blacklist == []


def test_explorer_coverage_is_the_observed_share_of_the_roi_and_follows_the_grid():
    ex = FrontierExplorer(RegionOfInterest((2.0, 2.0), 20.0))  # x, y in [-8, 12)
    obs = np.zeros((400, 400), bool)  # origin (-20, -20), 0.1 m: column j is x = -20 + 0.1 (j + 0.5)
    obs[:, :220] = True  # x < 2: the RoI's west half
    assert ex.coverage(obs, (-20.0, -20.0), R) == pytest.approx(0.5)
    outside = np.zeros_like(obs)
    outside[:, :110] = True  # x < -9: nothing of the RoI
    assert ex.coverage(outside, (-20.0, -20.0), R) == 0.0
    # another grid (shape and origin): the cached mask and its box are rebuilt, not reused
    small = np.zeros((300, 300), bool)  # origin (-15, -15): x < 2 is columns < 170
    small[:, :170] = True
    assert ex.coverage(small, (-15.0, -15.0), R) == pytest.approx(0.5)
    assert ex.coverage(np.ones((300, 300), bool), (-15.0, -15.0), R) == 1.0
