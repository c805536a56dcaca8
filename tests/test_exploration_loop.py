"""Closed loop on a synthetic world: approach, explore RoI-A-sized region, terminate.

A point robot (unicycle) with an ideal wedge sensor (87 deg, 3.5 m, no occlusion) drives
the explorer + navigator. This checks the pieces work together (no livelock, coverage,
termination), not the paper's numbers (those need the learned policy in full physics).
"""
import numpy as np

from scout_env.exploration import ExplorationConfig, FrontierExplorer, RegionOfInterest
from scout_env.navigation import NavigationConfig, Navigator, world_to_cell

R = 0.1


def make_world(seed):
    H = W = 300  # 30 x 30 m
    origin = (-15.0, -15.0)
    rng = np.random.default_rng(seed)
    true_cost = np.full((H, W), 40, np.uint8)
    yy, xx = np.mgrid[:H, :W]
    for _ in range(25):  # rocks 0.2-0.6 m radius
        ci, cj, rad = rng.integers(40, 260), rng.integers(40, 260), rng.uniform(2, 6)
        true_cost[(yy - ci) ** 2 + (xx - cj) ** 2 <= rad ** 2] = 252
    true_cost[(yy - 60) ** 2 + (xx - 30) ** 2 < 15 ** 2] = 40  # clear start area
    return true_cost, origin


def sense(pose, observed, cost, true_cost, origin, rng_m=3.5, fov=np.deg2rad(87)):
    H, W = observed.shape
    ij = world_to_cell(pose[:2], origin, R)
    n = int(rng_m / R) + 1
    i0, i1, j0, j1 = max(ij[0] - n, 0), min(ij[0] + n + 1, H), max(ij[1] - n, 0), min(ij[1] + n + 1, W)
    ii, jj = np.mgrid[i0:i1, j0:j1]
    dx = origin[0] + (jj + 0.5) * R - pose[0]
    dy = origin[1] + (ii + 0.5) * R - pose[1]
    ang = np.abs((np.arctan2(dy, dx) - pose[2] + np.pi) % (2 * np.pi) - np.pi)
    seen = (np.hypot(dx, dy) <= rng_m) & ((ang <= fov / 2) | (np.hypot(dx, dy) < 0.5))
    observed[i0:i1, j0:j1] |= seen
    cost[i0:i1, j0:j1] = np.where(observed[i0:i1, j0:j1], true_cost[i0:i1, j0:j1], 255)


def test_explore_roi_closed_loop():
    true_cost, origin = make_world(0)
    observed = np.zeros(true_cost.shape, bool)
    cost = np.full(true_cost.shape, 255, np.uint8)
    roi = RegionOfInterest((2.0, 2.0), 20.0)  # RoI-A size; the robot starts outside it
    explorer = FrontierExplorer(roi, ExplorationConfig(), terrain_extent=(-15, 15, -15, 15))
    # a zero-footprint point robot: pure pursuit would cut the corners of rocks without the arc check
    nav = Navigator(NavigationConfig(collision_check_s=1.0))
    pose = np.array([-12.0, -9.0, 0.0])
    assert not roi.contains(pose[:2])
    dt, t, v = 0.1, 0.0, 0.0
    sense(pose, observed, cost, true_cost, origin)
    # approach phase: to the RoI centre through unknown terrain, until inside the RoI
    st = nav.set_goal(explorer.approach_goal, cost, observed, origin, R, pose, t)
    while st.state == "active" and not explorer.inside(pose) and t < 200:
        cmd, st = nav.step(pose, v, cost, t, observed)
        pose = pose + dt * np.array([cmd[0] * np.cos(pose[2]), cmd[0] * np.sin(pose[2]), cmd[2]])
        v, t = cmd[0], t + dt
        sense(pose, observed, cost, true_cost, origin)
    assert roi.contains(pose[:2]), (pose, st)
    explorer.start(t)
    targets, failed, dist = 0, 0, 0.0
    while True:
        d = explorer.decide(cost, observed, origin, R, pose[:2], t)
        if d.done:
            break
        targets += 1
        st = nav.set_goal(d.target_xy, cost, observed, origin, R, pose, t)
        while st.state == "active":
            cmd, st = nav.step(pose, v, cost, t, observed)
            new = pose + dt * np.array([cmd[0] * np.cos(pose[2]), cmd[0] * np.sin(pose[2]), cmd[2]])
            i, j = world_to_cell(new[:2], origin, R)
            assert true_cost[i, j] < 252, "drove into a rock"
            dist += np.hypot(*(new[:2] - pose[:2]))
            pose, v, t = new, cmd[0], t + dt
            sense(pose, observed, cost, true_cost, origin)
        if st.state == "reached":
            explorer.report_reached(d.target_xy)
        else:
            failed += 1
            explorer.report_failed(d.target_xy)
        assert targets < 200
    cov = explorer.coverage(observed, origin, R)
    print(f"reason={d.reason} coverage={cov:.4f} t={t - explorer.t_start:.0f}s dist={dist:.0f}m targets={targets} failed={failed}")
    assert d.reason in ("coverage", "no_frontier")
    assert cov >= 0.98
    assert t - explorer.t_start < ExplorationConfig().time_budget_s
