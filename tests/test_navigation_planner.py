"""Global planner, blocked-path check, navigator (replanning, stuck, recovery)."""
import dataclasses

import numpy as np
import pytest

from scout_env.navigation import NavigationConfig, Navigator, PathCost, path_blocked, plan_path, world_to_cell
from scout_env.navigation.planner import smooth_path

R = 0.1
ORIGIN = (0.0, 0.0)
CFG = NavigationConfig()


def free_map(h=60, w=100, c=20):
    return np.full((h, w), c, np.uint8), np.ones((h, w), bool)


def test_plan_straight_path_cost_and_endpoints():
    cost, obs = free_map()
    plan = plan_path(cost, (1.05, 3.05), (8.05, 3.05), ORIGIN, R, CFG, obs)
    assert plan.ok and not plan.goal_moved
    assert np.allclose(plan.path_xy[0], (1.05, 3.05)) and np.allclose(plan.path_xy[-1], (8.05, 3.05))
    assert plan.length_m == pytest.approx(7.0, abs=1e-9)
    assert plan.cost == pytest.approx(70 * (R + CFG.path_cost.lambda_c * 20), abs=1e-9)


def test_plan_avoids_wall_and_path_blocked():
    cost, obs = free_map()
    cost[0:45, 50] = 252  # wall with a gap at the top (rows 45..59)
    plan = plan_path(cost, (2.05, 2.05), (8.05, 2.05), ORIGIN, R, CFG, obs)
    assert plan.ok
    cells = world_to_cell(plan.path_xy, ORIGIN, R)
    assert (cells[:, 0] >= 45).any()  # went through the gap
    assert not (cost[plan.path_ij[:, 0], plan.path_ij[:, 1]] >= CFG.path_cost.lethal_cost).any()
    # inflation (0.25 m = 2 cells) keeps the grid path outside the inflated zone: it has room
    assert np.min(np.hypot(plan.path_ij[:, 0] - 44, plan.path_ij[:, 1] - 50)) > 2.0
    assert not path_blocked(plan.path_ij, cost, CFG.path_cost, obs)
    cost2 = cost.copy()
    cost2[45:, 50] = 252  # close the gap
    assert path_blocked(plan.path_ij, cost2, CFG.path_cost, obs)
    fail = plan_path(cost2, (2.05, 2.05), (8.05, 2.05), ORIGIN, R, CFG, obs)
    assert not fail.ok and "no path" in fail.reason
    # unknown on the path blocks only when unknown cells are not traversable
    obs2 = obs.copy()
    obs2[plan.path_ij[10, 0], plan.path_ij[10, 1]] = False
    assert not path_blocked(plan.path_ij, cost, CFG.path_cost, obs2)
    assert path_blocked(plan.path_ij, cost, PathCost(unknown_cost=None), obs2)


def test_goal_in_lethal_cell_moves_to_the_cheapest_reachable_cell_within_the_search_radius():
    cost, obs = free_map()
    cost[30, 70] = 252
    plan = plan_path(cost, (2.05, 3.05), (7.05, 3.05), ORIGIN, R, CFG, obs)
    # the disc's cell of least cost-to-go from a start due west: its west end, goal_search_radius_m short
    assert plan.ok and plan.goal_moved
    np.testing.assert_allclose(plan.goal_xy, (7.05 - CFG.goal_search_radius_m, 3.05), atol=1e-9)
    np.testing.assert_allclose(plan.path_xy[-1], plan.goal_xy, atol=1e-9)
    with pytest.raises(ValueError, match="outside the map"):
        plan_path(cost, (2.05, 3.05), (70.0, 3.05), ORIGIN, R, CFG, obs)


def unicycle(pose, cmd, dt):
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    return np.array([x + dt * (c * cmd[0] - s * cmd[1]), y + dt * (s * cmd[0] + c * cmd[1]), th + dt * cmd[2]])


def drive(nav, pose, cost, obs, t0=0.0, dt=0.05, steps=2000, on_step=None):
    v, t = 0.0, t0
    for k in range(steps):
        if on_step is not None:
            on_step(k, pose)
        cmd, st = nav.step(pose, v, cost, t, obs)
        if st.state != "active":
            return pose, st, t
        pose, v, t = unicycle(pose, cmd, dt), cmd[0], t + dt
    return pose, st, t


def test_navigator_reaches_goal_and_replans_when_obstacle_appears():
    cost, obs = free_map()
    nav = Navigator(dataclasses.replace(CFG, replan_period_s=1e6))  # only blocked paths replan
    pose = np.array([1.05, 3.05, 0.0])
    st = nav.set_goal((8.55, 3.05), cost, obs, ORIGIN, R, pose)
    assert st.state == "active" and st.replans == 0
    first = nav.plan

    def drop_rock(k, pose):
        if k == 20:  # a rock is mapped on the straight path ahead, leaving a way around
            cost[22:39, 50:53] = 252
        i, j = world_to_cell(pose[:2], ORIGIN, R)
        assert cost[i, j] < 252  # never drives into it

    pose, st, t = drive(nav, pose, cost, obs, on_step=drop_rock)
    assert st.state == "reached", st
    assert st.replans >= 1 and nav.plan is not first
    assert st.recoveries == 0  # the detour is not a lack of progress
    assert np.linalg.norm(pose[:2] - (8.55, 3.05)) <= CFG.goal_tolerance


@pytest.mark.parametrize("period", [2.0, 1e6])
def test_periodic_replanning_takes_a_shortcut_that_opened_without_blocking_the_path(period):
    cost, obs = free_map()
    cost[0:50, 50:53] = 252  # a wall with a gap at its south end (rows 50-59): the first path detours
    nav = Navigator(dataclasses.replace(CFG, replan_period_s=period))
    pose = np.array([1.05, 1.05, 0.0])
    nav.set_goal((8.55, 1.05), cost, obs, ORIGIN, R, pose)
    detour = nav.plan.length_m
    assert detour > 9.0  # 7.5 m straight, around the wall's end and back

    def open_wall(k, pose):
        if k == 20:  # t = 1 s: the wall turns out to be no wall (re-mapped); the old path is not blocked by it
            cost[0:50, 50:53] = 20
    drive(nav, pose, cost, obs, steps=60, on_step=open_wall)  # to t = 3 s
    if period == 2.0:  # the replan at t >= 2 s sees the shortcut
        assert nav.plan.length_m < detour - 2.0
    else:  # without the period nothing made it replan
        assert nav.plan.length_m == detour


def test_point_ahead_walks_the_path_from_the_tracked_point():
    cost, obs = free_map()
    nav = Navigator(CFG)
    assert nav.point_ahead(1.0) is None  # no path yet
    pose = np.array([1.05, 3.05, 0.0])
    nav.set_goal((8.05, 3.05), cost, obs, ORIGIN, R, pose)
    np.testing.assert_allclose(nav.point_ahead(0.0), (1.05, 3.05), atol=1e-9)
    np.testing.assert_allclose(nav.point_ahead(2.25), (3.30, 3.05), atol=1e-9)  # between waypoints
    np.testing.assert_allclose(nav.point_ahead(50.0), (8.05, 3.05), atol=1e-9)  # past the end: the goal
    pose = np.array([2.55, 3.05, 0.0])
    nav.step(pose, 0.5, cost, 1.0, obs)  # the tracked point moves on with the robot
    np.testing.assert_allclose(nav.point_ahead(1.0), (3.55, 3.05), atol=0.11)
    with pytest.raises(ValueError, match="distance_m must be finite and >= 0, got -1"):
        nav.point_ahead(-1.0)


def test_stuck_robot_recovers_then_fails():
    cost, obs = free_map()
    nav = Navigator(CFG)
    pose = np.array([1.05, 3.05, 0.0])
    nav.set_goal((8.05, 3.05), cost, obs, ORIGIN, R, pose)
    t, dt, backups, st = 0.0, 0.1, 0, None
    for _ in range(2000):  # the robot never moves, whatever it is told
        cmd, st = nav.step(pose, 0.0, cost, t, obs)
        backups += cmd[0] < 0
        if st.state != "active":
            break
        t += dt
    assert st.state == "failed" and "stuck" in st.reason and st.gave_up, st
    assert st.recoveries == CFG.max_recoveries + 1
    assert backups >= CFG.max_recoveries * int(CFG.recovery_backup_s / dt) - 1
    # first stuck detection after one window of commanded motion
    assert t >= (CFG.max_recoveries + 1) * CFG.stuck_window_s


def rocking_pose(t):
    """A base that walks nowhere: it rocks +-0.3 m along x (period 4 s) while its heading creeps
    round at 0.1 rad/s, i.e. 0.6 rad per stuck window (> stuck_min_yaw): only the progress checker
    can see it."""
    return np.array([1.05 + 0.3 * np.sin(2 * np.pi * t / 4.0), 3.05, 0.1 * t])


@pytest.mark.parametrize("progress_window_s", [10.0, 0.0])
def test_rocking_robot_fails_for_no_progress_not_by_timeout(progress_window_s):
    cost, obs = free_map()
    cfg = dataclasses.replace(CFG, progress_window_s=progress_window_s)
    nav = Navigator(cfg)
    nav.set_goal((8.05, 3.05), cost, obs, ORIGIN, R, rocking_pose(0.0))
    deadline = cfg.goal_timeout_base_s + cfg.goal_timeout_factor * 7.0 / cfg.v_max
    t, dt, st = 0.0, 0.1, None
    for _ in range(3000):
        cmd, st = nav.step(rocking_pose(t), 0.3, cost, t, obs)
        if st.state != "active":
            break
        t += dt
    assert st.state == "failed"
    assert st.gave_up == (progress_window_s > 0)  # spent recoveries give up; a timeout is not giving up
    if progress_window_s > 0:
        assert "no progress along the path" in st.reason, st
        assert st.recoveries == st.no_progress == cfg.max_recoveries + 1
        # each attempt: one window without progress, then a recovery (backup + rotate)
        attempt = cfg.progress_window_s + cfg.recovery_backup_s + cfg.recovery_rotate_s
        assert (cfg.max_recoveries + 1) * cfg.progress_window_s <= t <= (cfg.max_recoveries + 1) * attempt + 1.0
        assert t < deadline
    else:  # without the checker the stuck test never fires and only the per-goal time limit ends it
        assert "timeout" in st.reason and st.recoveries == 0
        assert t == pytest.approx(deadline, abs=0.15)


def test_progress_checker_semantics():
    from scout_env.navigation import ProgressChecker
    go = np.array([0.5, 0.0, 0.0])
    pc = ProgressChecker(window_s=10.0, min_progress_m=0.5)
    # steady approach at 0.1 m/s (0.5 m per 5 s): never fires
    assert not any(pc.update(0.1 * k, 8.0 - 0.01 * k, go) for k in range(700))
    pc.reset()
    # standing 5 m short of the goal: fires once a full window has passed, not before
    flags = [pc.update(0.1 * k, 5.0, go) for k in range(120)]
    assert not any(flags[:100]) and all(flags[100:])
    pc.reset()
    # +-0.4 m of rocking around 5 m: 0.4 m < 0.5 m is no progress
    flags = [pc.update(0.1 * k, 5.0 + 0.4 * np.sin(0.1 * k), go) for k in range(120)]
    assert not any(flags[:100]) and flags[-1]
    pc.reset()
    # a re-plan that lengthens the route restarts the window; a shorter one does not
    for k in range(90):
        pc.update(0.1 * k, 5.0, go)
    pc.rebase(9.0, 5.3)  # within min_progress of the reference: same window
    assert pc.update(10.0, 5.0, go)
    pc.reset()
    for k in range(90):
        pc.update(0.1 * k, 5.0, go)
    pc.rebase(9.0, 7.0)  # a detour of 2 m: new reference at t = 9 s
    assert not pc.update(18.9, 7.0, go) and pc.update(19.0, 7.0, go)
    # a zero command (waiting) restarts the window
    pc.reset()
    for k in range(90):
        pc.update(0.1 * k, 5.0, go)
    pc.update(9.0, 5.0, np.zeros(3))
    assert not any(pc.update(9.1 + 0.1 * k, 5.0, go) for k in range(100))
    with pytest.raises(ValueError, match="min_progress_m"):
        ProgressChecker(10.0, 0.0)
    with pytest.raises(ValueError, match="remaining_m"):
        pc.update(30.0, float("nan"), go)
    with pytest.raises(ValueError, match="time went backwards"):
        pc.update(1.0, 5.0, go)
    with pytest.raises(ValueError, match="progress_window_s"):
        NavigationConfig(progress_window_s=-1.0)


def test_navigator_no_path_and_timeout():
    cost, obs = free_map()
    cost[:, 50] = 252
    nav = Navigator(CFG)
    st = nav.set_goal((8.05, 3.05), cost, obs, ORIGIN, R, (1.05, 3.05, 0.0))
    assert st.state == "failed" and "no path" in st.reason and not st.gave_up
    cost[:, 50] = 20
    nav = Navigator(dataclasses.replace(CFG, goal_timeout_base_s=1.0, goal_timeout_factor=0.01))
    nav.set_goal((8.05, 3.05), cost, obs, ORIGIN, R, (1.05, 3.05, 0.0))
    pose, st, t = drive(nav, np.array([1.05, 3.05, 0.0]), cost, obs)
    assert st.state == "failed" and "timeout" in st.reason and t == pytest.approx(1.0 + 0.01 * 7.0 / CFG.v_max, abs=0.06)
    # a goal with no path after one with a path: no stale plan (length, picture) of the previous goal
    assert nav.plan is not None
    cost[:, 50] = 252
    st = nav.set_goal((8.05, 3.05), cost, obs, ORIGIN, R, (1.05, 3.05, 0.0))
    assert st.state == "failed" and nav.plan is None and st.path_length_m == 0.0


def test_check_start_names_the_value():
    from scout_env.navigation import check_start
    cost, _ = free_map()
    cost[30, 20] = 252
    check_start(cost, (1.05, 1.05), ORIGIN, R)
    with pytest.raises(ValueError, match=r"inside an obstacle.*C_nav 252"):
        check_start(cost, (2.05, 3.05), ORIGIN, R)
    with pytest.raises(ValueError, match=r"outside the map"):
        check_start(cost, (-1.0, 3.05), ORIGIN, R)


def test_plan_within_one_cell_keeps_start_and_goal():
    cost, obs = free_map()
    plan = plan_path(cost, (1.01, 1.01), (1.08, 1.09), ORIGIN, R, CFG, obs)
    assert plan.ok and np.allclose(plan.path_xy, [[1.01, 1.01], [1.08, 1.09]])
    nav = Navigator(CFG)
    nav.set_goal((5.0, 3.0), cost, obs, ORIGIN, R, (1.0, 1.0, 0.0))
    st = nav.cancel("agent gave up")
    assert st.state == "failed" and st.reason == "agent gave up"
    cmd, st = nav.step((1.0, 1.0, 0.0), 0.0, cost, 0.1, obs)
    assert np.all(cmd == 0) and st.state == "failed"


def test_stuck_detector_semantics():
    from scout_env.navigation import StuckDetector
    sd = StuckDetector(window_s=2.0, min_progress_m=0.2, min_yaw=0.3)
    go = np.array([0.5, 0.0, 0.0])
    flags = [sd.update(0.1 * k, (0.0, 0.0, 0.0), go) for k in range(30)]
    assert not any(flags[:20]) and all(flags[20:])  # stuck once a full 2 s window has passed
    sd.reset()
    # rotating in place is progress, not stuck
    assert not any(sd.update(0.1 * k, (0.0, 0.0, 0.05 * k), np.array([0, 0, 0.5])) for k in range(40))
    sd.reset()
    # a zero command (waiting) restarts the window
    for k in range(15):
        sd.update(0.1 * k, (0.0, 0.0, 0.0), go)
    sd.update(1.5, (0.0, 0.0, 0.0), np.zeros(3))
    assert not any(sd.update(1.6 + 0.1 * k, (0.0, 0.0, 0.0), go) for k in range(19))
    # slow but steady motion (0.15 m/s) is not stuck
    sd.reset()
    assert not any(sd.update(0.1 * k, (0.015 * k, 0.0, 0.0), go) for k in range(60))
    with pytest.raises(ValueError, match="window_s"):
        StuckDetector(0.0, 0.2, 0.3)


def test_recovery_skips_backup_into_a_rock_and_alternates_rotation():
    cost, obs = free_map()
    cost[25:36, 5:8] = 252  # a rock 0.3-0.5 m behind the robot
    nav = Navigator(CFG)
    pose = np.array([1.05, 3.05, 0.0])
    nav.set_goal((8.05, 3.05), cost, obs, ORIGIN, R, pose)
    t, dt, cmds = 0.0, 0.1, []
    for _ in range(2000):
        cmd, st = nav.step(pose, 0.0, cost, t, obs)
        cmds.append((cmd.copy(), st.reason, st.recoveries))
        if st.state != "active":
            break
        t += dt
    rec = [(c, n) for c, r, n in cmds if r == "recovering"]
    assert rec and all(c[0] >= 0 for c, _ in rec)  # never backs into the rock
    assert {np.sign(c[2]) for c, n in rec if n == 1} == {1.0} and {np.sign(c[2]) for c, n in rec if n == 2} == {-1.0}


def test_arc_collision_check():
    from scout_env.navigation.navigator import arc_collides
    r, origin = 0.1, (0.0, 0.0)
    cost = np.zeros((40, 40), np.uint8)
    cost[:, 25] = 252                     # a lethal wall at x = 2.5 m
    pose = np.array([2.0, 2.0, 0.0])      # 0.5 m west of it, facing it
    hit = lambda p, v, wz, h, c=cost, obs=None: arc_collides(p, v, wz, h, c, obs, origin, r, 190)
    assert hit(pose, 0.5, 0.0, 0.6) and not hit(pose, 0.5, 0.0, 0.4)       # within / short of the horizon
    assert not hit(pose * [1, 1, 0] + [0, 0, np.pi], 0.5, 0.0, 1.0)         # facing away
    assert hit(pose * [1, 1, 0] + [0, 0, np.pi], -0.5, 0.0, 1.0)            # backing into it
    assert not hit(pose, 0.5, 2.0, 1.0)                                    # a 0.25 m radius turn stays clear
    unknown = cost.copy()
    unknown[:, 25] = 255
    assert not hit(pose, 0.5, 0.0, 1.0, unknown)                           # unknown is not lethal
    assert not hit(pose, 0.5, 0.0, 1.0, cost, np.zeros(cost.shape, bool))  # nor unobserved
    # a diagonal move between two samples: the corner cell it cuts counts
    corner = np.zeros((40, 40), np.uint8)
    corner[19, 21] = 252
    p = np.array([2.09, 1.91, -np.pi / 4])  # cell (19, 20); the first sample is in (18, 21): cuts (19, 21)
    assert hit(p, 0.5, 0.0, 0.2, corner)
    assert not hit(p, 0.5, 0.0, 0.2, np.zeros((40, 40), np.uint8))


def test_smooth_path_is_a_moving_average_with_the_endpoints_kept():
    # an L: 5 points east along y = 0, then 5 north along x = 4
    p = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [4, 0], [4, 1], [4, 2], [4, 3], [4, 4]], float)
    s3 = smooth_path(p, 3)
    np.testing.assert_allclose(s3[4], p[3:6].mean(axis=0))  # the corner: mean of itself and its neighbours
    np.testing.assert_allclose(s3[1:3], p[1:3])  # straight runs are unchanged
    np.testing.assert_allclose(s3[[0, -1]], p[[0, -1]])
    s5 = smooth_path(p, 5)
    np.testing.assert_allclose(s5[4], p[2:7].mean(axis=0))
    np.testing.assert_allclose(s5[3], p[1:6].mean(axis=0))
    assert smooth_path(p, 1) is not p and np.array_equal(smooth_path(p, 1), p)
