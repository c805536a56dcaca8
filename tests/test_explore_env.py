"""ScoutExplore-v0 plumbing on the kinematic TEST DOUBLE (fast); full physics runs in test_explore_physics."""
import dataclasses

from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from scout_env.agents import FrontierAgent
from scout_env.envs.explore import ExploreConfig, ScoutExploreEnv
from scout_env.envs.kinematic import KinematicScoutTestDouble
from scout_env.mission import MissionConfig, run_mission
from scout_env.navigation.grid import world_to_cell
from scout_env.terrain import TerrainConfig, generate_terrain

SMALL = TerrainConfig(size=20.0)


@pytest.fixture(scope="module")
def terrain():
    return generate_terrain(2, SMALL)


def make(terrain, side=6.0, **kw):
    return ScoutExploreEnv(ExploreConfig(roi=side, **kw), base_env=KinematicScoutTestDouble(terrain))


def test_env_checker(terrain):
    check_env(make(terrain), skip_render_check=True, skip_close_check=True)


def test_approach_starts_outside_and_ends_inside_the_roi(terrain):
    env = make(terrain)
    assert not env.roi.contains(np.array(env.start_pose[:2]))
    obs, info = env.reset(seed=0)
    assert env.roi.contains(env.pose()[:2])
    assert info["approach_status"] in ("explored", "reached")
    assert obs["map"].shape == (3, 64, 64) and obs["candidates"].shape == (8, 4)
    assert info["action_mask"].any()


def test_frontier_agent_explores_until_done_with_growing_coverage(terrain):
    env = make(terrain)
    obs, info = env.reset(seed=1)
    agent = FrontierAgent()
    coverage = [info["coverage_pct"]]
    for _ in range(40):
        action, before = agent(obs, info), info
        obs, r, term, trunc, info = env.step(action)
        coverage.append(info["coverage_pct"])
        # the reward: coverage gained (% points) minus the time cost, and the target is the candidate chosen
        assert r == pytest.approx(coverage[-1] - coverage[-2] - env.config.reward_cost_per_s
                                  * (info["sim_time"] - before["sim_time"]), abs=1e-9)
        np.testing.assert_array_equal(env.targets[-1], before["candidate_xy"][action])
        if term or trunc:
            break
    assert term and info["stop_reason"] in ("coverage", "no_frontier")
    assert coverage[-1] > 90.0 and coverage[-1] >= coverage[0]
    assert np.all(np.diff(coverage) >= -1e-9)        # observed cells are never forgotten


def test_agent_picks_eq17_argmin():
    info = {"action_mask": np.array([True, False, True]), "candidate_score": np.array([3.0, -9.0, 1.0])}
    assert FrontierAgent()(None, info) == 2
    with pytest.raises(ValueError, match="no valid candidate"):
        FrontierAgent()(None, {"action_mask": np.zeros(3, bool), "candidate_score": np.zeros(3)})


def test_invalid_action_is_reported_not_hidden(terrain):
    env = make(terrain)
    obs, info = env.reset(seed=0)
    masked = np.flatnonzero(~info["action_mask"])
    assert masked.size  # this terrain and RoI leave some of the K slots empty
    _, r, _, _, info2 = env.step(int(masked[0]))
    assert info2["nav_status"] == "failed" and "invalid action" in info2["nav_reason"] and r == 0.0
    with pytest.raises(ValueError, match="out of range"):
        env.step(99)


@pytest.mark.parametrize("kw,msg", [(dict(roi="D"), "roi='D'"), (dict(roi=-4.0), "side"),
                                    (dict(roi=30.0), "inside|outside|extent"),
                                    (dict(roi=2.0), r"side of 2 m has no point approach_margin_m=1 m deep inside"),
                                    (dict(roi=3.0, approach_margin_m=1.5), r"use a side > 3 m")])
def test_bad_roi_names_the_value(terrain, kw, msg):
    with pytest.raises(ValueError, match=msg):
        ScoutExploreEnv(ExploreConfig(**kw), base_env=KinematicScoutTestDouble(terrain))


def test_roi_keyword_through_gym_make(terrain):
    import gymnasium as gym

    import scout_env  # noqa: F401
    env = gym.make("scout_env/ScoutExplore-v0", roi=6.0, base_env=KinematicScoutTestDouble(terrain))
    assert env.unwrapped.config.roi == 6.0 and env.unwrapped.roi.side == 6.0
    with pytest.raises(ValueError, match=r"roi='D'.*square"):
        ScoutExploreEnv(roi="D", base_env=KinematicScoutTestDouble(terrain))


def test_mission_plumbing_writes_all_stages(terrain):
    res = run_mission(MissionConfig(roi="A", seed=2, explore=ExploreConfig(roi_center=(0.0, 0.0))),
                      progress=False, base_env=KinematicScoutTestDouble(generate_terrain(2, TerrainConfig(size=30.0))))
    s = res.summary
    assert s["coverage_pct"] > 90 and s["targets"] >= 1 and s["falls"] == 0
    assert set(np.unique(res.trace["stage"]).astype(int)) == {0, 1, 2}
    cov = res.trace["coverage_pct"]
    assert 0.0 < cov[0] < 50.0  # the reset's depth frame already sees into the RoI (0 before session 21)
    explore = cov[res.trace["stage"] == 1]  # a ~1 Hz trace: its last exploration row is at most the final coverage
    assert np.all(np.diff(cov) >= 0.0) and s["coverage_pct"] - 2.0 < explore[-1] <= s["coverage_pct"]
    assert res.layers["elevation"].shape == res.roi_mask.shape
    assert res.roi_mask.sum() * res.resolution ** 2 == pytest.approx(400.0)
    assert s["environment"]["packages"]["numpy"] == np.__version__  # where it ran (scout_env.provenance)
    assert s["pose_yaw_error_mean_rad"] < 1e-12 and s["registration"]["matched_yaw"] == 0  # ground-truth poses


def test_mission_ends_cleanly_when_the_episode_ends_in_reset():
    """Exploration can be over before the first high-level step (here: the coverage goal is met on
    arrival; in sweep 8 a failed approach left nothing reachable): no agent call, a summary all the same."""
    from scout_env.exploration import ExplorationConfig
    ex = ExploreConfig(roi_center=(0.0, 0.0), exploration=ExplorationConfig(coverage_goal=1e-4))
    res = run_mission(MissionConfig(roi="A", seed=2, explore=ex, renavigate=False), progress=False,
                      base_env=KinematicScoutTestDouble(generate_terrain(2, TerrainConfig(size=30.0))))
    assert res.summary["stop_reason"] == "coverage" and res.summary["targets"] == 0
    assert 0 < res.summary["coverage_pct"] < 100


def explored(terrain, steps: int):
    """An env after `steps` FrontierAgent steps from reset(seed=1), and the last step info."""
    env = make(terrain)
    obs, info = env.reset(seed=1)
    agent = FrontierAgent()
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(agent(obs, info))
    return env, info


def test_recovery_after_a_fall_keeps_map_and_clock_and_moves_to_a_reached_target(terrain):
    env, info = explored(terrain, 3)
    t, cov, n_black = info["sim_time"], info["coverage_pct"], len(env.explorer.blacklist)
    assert env.gave_up_ends == []  # the kinematic double never gets stuck: no drive gave up
    env.gave_up_ends = [np.zeros(2)] * 2
    info = env.recover_from_fall()
    assert env.gave_up_ends == []  # a stand-up ends a streak of drives that gave up in one place
    assert info["sim_time"] == pytest.approx(t) and info["coverage_pct"] == pytest.approx(cov)
    assert len(env.explorer.blacklist) == n_black + 1                     # the failed target
    reached = [tg for tg, st in zip(env.targets, env.target_status) if st == "reached"]
    expected = reached[-1] if reached else env.explore_start_xy
    np.testing.assert_allclose(env.pose()[:2], expected, atol=1e-9)


def test_rescue_from_a_trap_tries_safe_poses_until_a_frontier_is_reachable(terrain):
    env, _ = explored(terrain, 4)
    env.config = dataclasses.replace(env.config, trap_rescue_min_distance_m=0.0)  # recency order only
    poses = env.safe_poses()
    assert len(poses) >= 2 and np.allclose(poses[-1][:2], env.explore_start_xy)
    real_decide, calls = env._decide, []

    def decide_trapped_at_first_pose():  # the most recent safe pose is enclosed too
        real_decide()
        calls.append(env.pose()[:2].copy())
        if len(calls) == 1:
            env.decision = dataclasses.replace(env.decision, done=True, reason="unreachable")

    env._decide = decide_trapped_at_first_pose
    info = env.recover_from_trap()
    assert info["rescued"] and len(calls) == 2 and env.decision.reason != "unreachable"
    np.testing.assert_allclose(calls[0], poses[0][:2], atol=1e-9)
    np.testing.assert_allclose(env.pose()[:2], poses[1][:2], atol=1e-9)


def test_rescue_stands_the_scout_up_away_from_the_trap_first(terrain):
    env, _ = explored(terrain, 4)
    poses = env.safe_poses()
    trap = np.array(poses[0][:2]) + 0.3  # enclosed right beside the most recent reached target
    env.respawn((trap[0], trap[1], 0.0))
    far = [p for p in env.safe_poses() if np.hypot(*(np.array(p[:2]) - trap)) > 1.5]
    assert env.standable(far[0][:2]) and not env.standable((1e3, 0.0))  # ordinary ground; off the map: no
    assert far and np.hypot(*(np.array(poses[0][:2]) - trap)) < 1.5
    info = env.recover_from_trap()
    assert info["rescued"]
    np.testing.assert_allclose(env.pose()[:2], far[0][:2], atol=1e-9)  # the most recent pose off the rim
    # with every known pose near the trap the nearest ones are still tried (last resort)
    env2, _ = explored(terrain, 4)
    env2.config = dataclasses.replace(env2.config, trap_rescue_min_distance_m=1e6)
    p0 = env2.safe_poses()[0]
    env2.respawn((p0[0] + 0.3, p0[1] + 0.3, 0.0))
    assert env2.recover_from_trap()["rescued"]
    np.testing.assert_allclose(env2.pose()[:2], p0[:2], atol=1e-9)
    with pytest.raises(ValueError, match="trap_rescue_min_distance_m=-1"):
        ExploreConfig(trap_rescue_min_distance_m=-1.0)


def test_standable_judges_the_whole_footprint_and_stand_ups_prefer_it(terrain):
    env, _ = explored(terrain, 4)
    cost = env.costmap().copy()
    poses = env.safe_poses()
    assert len(poses) >= 2 and all(env.standable(p[:2], cost) for p in poses[:2])
    gm = env.global_map
    # a wall 0.25 m east of the most recent pose (inside the 0.35 m footprint, not under its centre)
    x, y = poses[0][:2]
    i, j = world_to_cell(np.array([x + 0.25, y]), gm.origin, gm.resolution)
    cost[i, j] = 230
    assert not env.standable((x, y), cost) and env.footprint_cost((x, y), cost) == 230
    shipped = env.config
    env.config = dataclasses.replace(shipped, safe_pose_footprint_m=0.0)  # the centre cell alone: fine
    assert env.standable((x, y), cost)
    env.config = shipped
    # the same wall on the env's own map: that pose goes behind every standable one after a fall
    env._raise_cost_floor((x + 0.25, y), 0.05, 230)
    after = env.safe_poses()
    assert not env.standable(poses[0][:2]) and np.allclose(after[-1][:2], poses[0][:2])
    np.testing.assert_allclose(env.safe_pose()[:2], poses[1][:2])
    assert env.footprint_cost((1e3, 0.0)) == 256 and not env.standable((1e3, 0.0))  # off the map
    with pytest.raises(ValueError, match="safe_pose_footprint_m"):
        ExploreConfig(safe_pose_footprint_m=-0.1)


def test_rescue_without_a_safe_pose_moves_nothing_and_says_so(terrain):
    env, _ = explored(terrain, 4)
    cfg = dataclasses.replace(env.config)
    for name in ("safe_pose_max_cost", "safe_pose_fallback_max_cost"):  # below every C_nav (the check forbids it)
        object.__setattr__(cfg, name, -1)
    env.config = cfg
    before = env.pose()[:2].copy()
    n_black = len(env.explorer.blacklist)
    info = env.recover_from_trap()
    assert info["rescued"] is False
    np.testing.assert_allclose(env.pose()[:2], before)
    assert len(env.explorer.blacklist) == n_black + 1  # the trap disc is still blacklisted


def test_rescue_falls_back_to_the_cheapest_known_pose_when_none_is_ordinary_ground(terrain):
    env, _ = explored(terrain, 4)
    cfg = dataclasses.replace(env.config, trap_rescue_min_distance_m=0.0)
    object.__setattr__(cfg, "safe_pose_max_cost", -1)  # the map's cost level has risen above every threshold
    env.config = cfg
    cost = env.costmap()
    poses = env.safe_poses()
    c_nav = [env.footprint_cost(p[:2], cost) for p in poses]
    assert len(poses) >= 2 and all(not env.standable(p[:2], cost) for p in poses)
    tried = []
    real_decide = env._decide

    def decide_and_record():
        real_decide()
        tried.append(env.pose()[:2].copy())

    env._decide = decide_and_record
    info = env.recover_from_trap()
    assert info["rescued"]
    # first try = the cheapest of the known poses (ties: most recent), not the most recent one
    assert int(np.argmin(c_nav)) != 0  # the case tells the two orders apart
    cheapest = poses[int(np.argmin(c_nav))]
    np.testing.assert_allclose(tried[0], cheapest[:2], atol=1e-9)
    with pytest.raises(ValueError, match="safe_pose_fallback_max_cost=50 is below safe_pose_max_cost=100"):
        ExploreConfig(safe_pose_fallback_max_cost=50)
    with pytest.raises(ValueError, match="safe_pose_fallback_max_cost"):
        ExploreConfig(safe_pose_fallback_max_cost=300)


def test_fall_record_on_an_inclined_plane():
    from eval.slope_envelope import inclined_plane
    from scout_env.envs.explore import fall_record
    plane = inclined_plane(25.0, size=8.0)
    commands = [[0.0, 0.0, 1.0]] * 30 + [[0.4, 0.0, 0.2]] * 20  # 1 s: 0.6 s turning in place, then walking
    r = fall_record(12.345, "explore", (0.5, -1.0, 0.3), commands, plane, reason="tilt")
    assert (r["t"], r["stage"], r["reason"], r["x"], r["y"], r["yaw"]) == (12.35, "explore", "tilt", 0.5, -1.0, 0.3)
    assert r["command"] == [0.4, 0.0, 0.2]
    assert r["in_place_turn_share"] == pytest.approx(0.6)
    assert r["mean_abs_wz"] == pytest.approx(0.68) and r["mean_vx"] == pytest.approx(0.16)
    assert r["slope_deg"] == pytest.approx(25.0, abs=0.1) and r["slope_body_max_deg"] == pytest.approx(25.0, abs=0.1)
    off = fall_record(1.0, "renav", (40.0, 0.0, 0.0), [], plane)  # off the DEM, no commands yet
    assert "slope_deg" not in off and off["in_place_turn_share"] == 0.0 and off["command"] == [0.0, 0.0, 0.0]


class _FallsAfter(KinematicScoutTestDouble):
    """TEST DOUBLE that reports one fall once `fall_at_s` of simulated time has passed."""

    def __init__(self, terrain, fall_at_s):
        super().__init__(terrain)
        self.fall_at_s, self.fell = fall_at_s, False

    def step(self, action):
        obs, r, term, trunc, info = super().step(action)
        if not self.fell and info["sim_time"] >= self.fall_at_s:
            self.fell = term = True
            info = {**info, "fallen": True, "fall_reason": "trunk contact (test double)"}
        return obs, r, term, trunc, info


def test_mission_reports_every_fall_with_its_context():
    base = _FallsAfter(generate_terrain(2, TerrainConfig(size=30.0)), fall_at_s=40.0)
    res = run_mission(MissionConfig(roi="A", seed=2, explore=ExploreConfig(roi_center=(0.0, 0.0)), renavigate=False),
                      progress=False, base_env=base)
    s = res.summary
    assert s["falls"] == 1 and len(s["fall_sites"]) == 1
    site = s["fall_sites"][0]
    assert site["stage"] == "explore" and 40.0 <= site["t"] < 40.1
    assert site["reason"] == "trunk contact (test double)"  # why it ended, e.g. "off terrain" apart from a fall
    assert set(site) >= {"x", "y", "yaw", "command", "in_place_turn_share", "mean_abs_wz", "slope_deg"}
    assert s["coverage_pct"] > 90  # stood up at its last reached target and went on


def test_a_fall_site_is_remembered_as_untraversable(terrain):
    env, _ = explored(terrain, 3)
    gm = env.global_map
    np.testing.assert_array_equal(env.costmap(), gm.cost_nav_uint8())  # no fall yet: the plain C_nav
    xy = env.pose()[:2].copy()
    env._remember_fall(xy)
    env.respawn()  # stood up elsewhere (a safe pose outside the keep-out), as after a real fall
    assert np.hypot(*(env.pose()[:2] - xy)) > 1.0
    cost, plain = env.costmap(), gm.cost_nav_uint8()
    cx, cy = np.meshgrid(*gm.cell_centers())
    d = np.hypot(cx - xy[0], cy - xy[1])
    assert (cost[d < 0.9] >= 252).all() and (d < 0.9).sum() > 200      # T_c = 0 (or still unknown)
    np.testing.assert_array_equal(cost[d > 1.2], plain[d > 1.2])        # nothing else changes
    np.testing.assert_array_equal(env.costmap("geometric")[d < 0.9] >= 252, True)
    assert all(np.hypot(*(np.array(p[:2]) - xy)) > 1.0 for p in env.safe_poses())  # not stood up there
    env._decide()
    cand = env.decision.candidates
    assert all(np.hypot(*(c - xy)) > 1.0 for c in cand.xy[cand.mask])   # no target inside
    # standing inside it (backed in by a recovery), the scout is not walled in: dear but passable
    outside = env.pose().copy()
    env.respawn((xy[0], xy[1], outside[2]))
    cost = env.costmap()
    inside = d < 0.9
    assert (cost[inside & (plain < 189)] == 189).all() and (cost[inside & (plain < 189)]).size > 200
    np.testing.assert_array_equal(cost[inside & (plain >= 189)], plain[inside & (plain >= 189)])  # terrain stays
    np.testing.assert_array_equal(cost[d > 1.2], plain[d > 1.2])
    res = env.drive(outside[:2], "explore", time_limit_s=60.0)
    assert res.status == "reached", res.reason
    env.respawn(tuple(outside))
    assert (env.costmap()[d < 0.9] >= 252).all()  # out again: the keep-out is back
    off = make(terrain, fall_keepout_radius_m=0.0)
    off.reset(seed=0)
    off._remember_fall(off.pose()[:2])
    np.testing.assert_array_equal(off.costmap(), off.global_map.cost_nav_uint8())
    with pytest.raises(ValueError, match="fall_keepout_radius_m=-1"):
        ExploreConfig(fall_keepout_radius_m=-1.0)


class _Mud(KinematicScoutTestDouble):
    """Test double that cannot walk forwards faster than 0.03 m/s inside a disc (backing up and turning work)."""

    def __init__(self, terrain, radius=0.6):
        super().__init__(terrain)
        self.centre, self.radius = None, radius

    def step(self, action):
        a = np.array(action, np.float32)
        if self.centre is not None and np.hypot(*(self.pose[:2] - self.centre)) < self.radius:
            a[0] = min(a[0], 0.03)
        return super().step(a)


@pytest.mark.parametrize("radius", [1.0, 0.0])
def test_a_recovery_marks_the_impasse_ahead_and_the_replan_goes_around(terrain, radius):
    base = _Mud(terrain)
    env = ScoutExploreEnv(ExploreConfig(roi=6.0, hard_going_radius_m=radius), base_env=base)
    env.reset(seed=1)
    p = env.pose()
    heading = np.array([np.cos(p[2]), np.sin(p[2])])
    base.centre, goal = p[:2] + 1.2 * heading, p[:2] + 3.0 * heading  # mud across the straight route
    plain = env.global_map.cost_nav_uint8()
    r = env.drive(goal, "explore")
    if radius == 0:  # no memory: the re-plans take the straight route into the mud again, until the timeout
        assert r.status == "failed" and "timeout" in r.reason and env.hard_going_sites == []
        np.testing.assert_array_equal(env.costmap(), env.global_map.cost_nav_uint8())
        return
    assert r.status == "reached", r
    first = np.array(env.hard_going_sites[0])
    assert np.hypot(*(first - base.centre)) < base.radius  # marked ahead of the robot, in the mud
    gm = env.global_map
    cx, cy = np.meshgrid(*gm.cell_centers())
    d = np.hypot(cx - first[0], cy - first[1])
    cost = env.costmap()
    assert (cost[d < 0.9] >= 189).all()
    near = np.zeros_like(d, bool)
    for x, y in env.hard_going_sites:
        near |= np.hypot(cx - x, cy - y) < 1.2
    np.testing.assert_array_equal(cost[~near], gm.cost_nav_uint8()[~near])  # nothing else changes
    assert plain.shape == cost.shape
    with pytest.raises(ValueError, match="hard_going_radius_m=-1"):
        ExploreConfig(hard_going_radius_m=-1.0)
    with pytest.raises(ValueError, match="hard_going_cost=300"):
        ExploreConfig(hard_going_cost=300)


def test_after_a_fall_the_scout_keeps_away_from_where_it_fell():
    base = _FallsAfter(generate_terrain(2, TerrainConfig(size=30.0)), fall_at_s=40.0)
    res = run_mission(MissionConfig(roi="A", seed=2, explore=ExploreConfig(roi_center=(0.0, 0.0)), renavigate=False),
                      progress=False, base_env=base)
    site = res.summary["fall_sites"][0]
    tr = res.trace
    after = tr["t"] > site["t"] + 0.5
    assert after.sum() > 30 and res.summary["coverage_pct"] > 90
    d = np.hypot(tr["x"][after] - site["x"], tr["y"][after] - site["y"])
    assert d.min() > 0.9, d.min()  # keep-out 1 m; the planner's inflation keeps the path off its edge


def test_fall_keepout_query_and_sim_time_are_public(terrain):
    env = make(terrain)
    _, info = env.reset(seed=0)
    assert env.sim_time == info["sim_time"] and not env.in_fall_keepout((0.0, 0.0))
    env.fall_keepouts.append((1.0, -2.0))
    rad = env.config.fall_keepout_radius_m
    assert env.in_fall_keepout((1.0 + 0.99 * rad, -2.0)) and not env.in_fall_keepout((1.0, -2.0 - 1.01 * rad))


def test_an_approach_fall_is_counted_and_the_approach_retried():
    base = _FallsAfter(generate_terrain(2, TerrainConfig(size=30.0)), fall_at_s=2.0)
    res = run_mission(MissionConfig(roi="A", seed=2, explore=ExploreConfig(roi_center=(0.0, 0.0)), renavigate=False),
                      progress=False, base_env=base)
    s = res.summary
    assert s["falls"] == 1 and s["approach_falls"] == 1
    assert [f["stage"] for f in s["fall_sites"]] == ["approach"]
    assert s["approach_status"] != "fallen" and s["coverage_pct"] > 90  # stood up at the start, went in again
    with pytest.raises(ValueError, match="approach_retries=-1"):
        ExploreConfig(approach_retries=-1)


class _CommandLog(KinematicScoutTestDouble):
    """Test double that logs (sim time, commanded wz) of every control step."""

    def __init__(self, terrain):
        super().__init__(terrain)
        self.log = []

    def step(self, action):
        out = super().step(action)
        self.log.append((self.time, float(action[2])))
        return out


def test_renav_turn_rate_cap_applies_to_re_navigation_only():
    base = _CommandLog(generate_terrain(2, TerrainConfig(size=30.0)))
    res = run_mission(MissionConfig(roi="A", seed=2, explore=ExploreConfig(roi_center=(0.0, 0.0)), renav_wz_max=0.3),
                      progress=False, base_env=base)
    s = res.summary
    t_renav = s["approach_time_s"] + s["time_s"]
    t, wz = np.array(base.log).T
    assert s["renav_time_s"] > 20 and (t > t_renav + 0.1).sum() > 100
    assert np.abs(wz[t > t_renav + 0.1]).max() <= 0.3 + 1e-6    # capped while re-navigating
    assert np.abs(wz[t <= t_renav]).max() > 0.5                  # exploration keeps the full rate
    with pytest.raises(ValueError, match="renav_wz_max=0.0"):
        MissionConfig(renav_wz_max=0.0)


def test_turn_rate_is_capped_where_the_map_is_steep():
    from eval.slope_envelope import inclined_plane
    from scout_env.navigation import NavigationConfig

    def turn_back(steep, slope_deg):
        base = _CommandLog(inclined_plane(slope_deg, size=24.0))
        nav = NavigationConfig(steep_slope_deg=steep)
        env = ScoutExploreEnv(ExploreConfig(roi=6.0, roi_center=(4.0, 0.0), navigation=nav), base_env=base)
        env.reset(seed=0)
        n0 = len(base.log)
        x, y, _ = env.pose()
        res = env.drive((x - 2.0, y), "explore", time_limit_s=30.0)  # behind it: a turn to heading first
        return env, res, np.abs(np.array(base.log)[n0:, 1])

    # (the footprint's cells, mapped from afar on the approach, read ~22 deg at first, 29.5 deg later)
    env, res, wz = turn_back(20.0, 30.0)
    assert np.rad2deg(env._slope_under(env.pose()[:2])) == pytest.approx(30.0, abs=3.0)  # the mapped slope
    assert res.status == "reached" and wz.max() == pytest.approx(0.6, abs=1e-6)          # steep: capped
    _, res, wz = turn_back(None, 30.0)
    assert res.status == "reached" and wz.max() == pytest.approx(1.0, abs=1e-6)          # off: full rate
    _, res, wz = turn_back(20.0, 10.0)
    assert res.status == "reached" and wz.max() == pytest.approx(1.0, abs=1e-6)          # gentle: full rate


@pytest.mark.parametrize("action", [-0.5, 7.9, np.array([0]), True])
def test_action_must_be_one_integer(terrain, action):
    env = make(terrain)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="expected one integer"):
        env.step(action)


@pytest.mark.parametrize("kw, msg", [(dict(step_time_limit_s=-1.0), "step_time_limit_s=-1.0"),
                                     (dict(step_time_limit_s=float("nan")), "step_time_limit_s=nan"),
                                     (dict(controller_rate_hz=0.0), "controller_rate_hz=0.0"),
                                     (dict(crop_stride=0), "crop_stride=0"),
                                     (dict(target_tolerance_m=-1.0), "target_tolerance_m"),
                                     (dict(safe_pose_max_cost=999), "safe_pose_max_cost=999"),
                                     (dict(start_offset_m=-50.0), "start_offset_m"),
                                     (dict(roi_center=(float("nan"), 0.0)), "roi_center"),
                                     (dict(roi=True), "roi=True"),
                                     (dict(slope_lethal_deg=95.0), "slope_lethal_deg=95.0")])
def test_explore_config_rejects_bad_values(kw, msg):
    with pytest.raises(ValueError, match=msg):
        ExploreConfig(**kw)


def test_registered_explore_env_is_not_cut_short_of_the_budget():
    import gymnasium as gym

    import scout_env  # noqa: F401
    assert gym.spec("scout_env/ScoutExplore-v0").max_episode_steps >= 1000  # RoI-C takes ~270 targets


@pytest.mark.parametrize("kw, msg", [(dict(roi="D"), "MissionConfig.roi='D'"), (dict(gravity="mars"), "gravity='mars'"),
                                     (dict(pose_noise_std=float("nan")), "pose_noise_std=nan"),
                                     (dict(policy_path="nope.pt"), "no such file"),
                                     (dict(policy_path=str(Path(__file__).parents[1] / "README.md")), "README.md'.*neither a TorchScript"),
                                     (dict(v_max="0.5"), "MissionConfig.v_max='0.5'"),
                                     (dict(v_max=2.0), r"MissionConfig.v_max=2.0: must be in \(0, 0.8\]"),
                                     (dict(time_budget_s=float("inf")), "MissionConfig.time_budget_s=inf"),
                                     (dict(renav_wz_max="0.6"), "MissionConfig.renav_wz_max='0.6'"),
                                     (dict(explore=None), "MissionConfig.explore=None: must be an ExploreConfig"),
                                     (dict(gravity="earth", policy_path=str(__import__(
                                         "scout_env.locomotion.policy", fromlist=["POLICY_DIR"]).POLICY_DIR / "go2_moon.pt")),
                                      "trained for gravity .moon."),
                                     (dict(renavigate="no"), "renavigate='no'"),
                                     (dict(max_rescues=True), "max_rescues=True"),
                                     (dict(explore=ExploreConfig(roi="C")), "set MissionConfig.roi instead"),
                                     (dict(explore=ExploreConfig(pose_noise=__import__(
                                         "scout_env.mapping.wrappers", fromlist=["PoseNoiseConfig"]).PoseNoiseConfig(0.05, 0.0))),
                                      "set MissionConfig.pose_noise_std")])
def test_mission_config_rejects_bad_or_overwritten_values(kw, msg):
    with pytest.raises(ValueError, match=msg):
        MissionConfig(**kw)
    assert MissionConfig(roi="C", explore=ExploreConfig(roi="C")).explore_config().roi == "C"  # same value: fine


def test_a_skipped_re_navigation_says_so():
    res = run_mission(MissionConfig(roi="A", seed=2, time_budget_s=0.01, explore=ExploreConfig(roi_center=(0.0, 0.0))),
                      progress=False, base_env=KinematicScoutTestDouble(generate_terrain(2, TerrainConfig(size=30.0))))
    s = res.summary
    if s["explore_status"].get("reached", 0) == 0:
        assert (s["renav_targets"], s["renav_skipped"]) == (0, "no target was reached in exploration")
    else:
        assert s["renav_targets"] == s["explore_status"]["reached"] + 1 and s["renav_skipped"] == ""


def test_explore_reset_rejects_unknown_options(terrain):
    env = make(terrain)
    with pytest.raises(ValueError, match="not understood"):
        env.reset(seed=0, options={"poze": (0.0, 0.0, 0.0)})


def test_exploration_stops_at_its_time_budget_not_a_step_later():
    budget = 30.0
    res = run_mission(MissionConfig(roi="A", seed=2, time_budget_s=budget, renavigate=False,
                                    explore=ExploreConfig(roi_center=(0.0, 0.0))),
                      progress=False, base_env=KinematicScoutTestDouble(generate_terrain(2, TerrainConfig(size=30.0))))
    s = res.summary
    assert s["stop_reason"] == "time_budget"
    assert budget - 1.0 <= s["time_s"] <= budget + 0.2  # the last step is cut at the budget (one control period)


def test_renav_respawn_pose_is_the_last_route_waypoint_reached_outside_keepouts():
    from scout_env.mission import renav_respawn_pose

    route = [np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([2.0, 0.0]), np.array([3.0, 0.0])]
    never = lambda xy: False
    assert renav_respawn_pose(route, [0, 1, 2], never, 0.5) == (2.0, 0.0, 0.5)
    assert renav_respawn_pose(route, [], never, 0.5) == (0.0, 0.0, 0.5)  # none reached: where the route began
    near_two = lambda xy: abs(xy[0] - 2.0) < 0.5
    assert renav_respawn_pose(route, [0, 1, 2], near_two, 0.0)[:2] == (1.0, 0.0)  # not where it fell
    everywhere = lambda xy: True
    assert renav_respawn_pose(route, [1, 2], everywhere, 0.0)[:2] == (2.0, 0.0)  # none left: the last one
    # ordinary ground under the body next: waypoint 1 is on a crater wall, so the one before it
    wall = lambda xy: abs(xy[0] - 1.0) > 0.5
    assert renav_respawn_pose(route, [0, 1, 2], near_two, 0.0, standable=wall)[:2] == (0.0, 0.0)
    assert renav_respawn_pose(route, [1], near_two, 0.0, standable=lambda xy: False)[:2] == (1.0, 0.0)  # none: as before


def test_a_renav_fall_stands_the_scout_up_on_its_route_not_at_the_route_end():
    cfg = MissionConfig(roi="A", seed=2, explore=ExploreConfig(roi_center=(0.0, 0.0)))
    terrain = generate_terrain(2, TerrainConfig(size=30.0))
    plain = run_mission(cfg, progress=False, base_env=KinematicScoutTestDouble(terrain)).summary
    t_fall = plain["approach_time_s"] + plain["time_s"] + 25.0
    res = run_mission(cfg, progress=False, base_env=_FallsAfter(terrain, fall_at_s=t_fall))
    s, tr = res.summary, res.trace
    assert s["falls"] == 1 and s["fall_sites"][0]["stage"] == "renav"
    site = s["fall_sites"][0]
    after = np.flatnonzero(tr["t"] > site["t"])[0]
    respawn = np.array([tr["x"][after], tr["y"][after]])
    route_end = res.targets[-1]
    # exploration's last target (the old stand-up place) is the route's far end; the scout now stands up
    # at the last waypoint it reached on the way (1 Hz trace: up to 0.6 m walked since)
    d_fall = np.hypot(*(respawn - (site["x"], site["y"])))
    assert d_fall < np.hypot(*(route_end - (site["x"], site["y"]))) and d_fall < 7.0, d_fall
    assert s["renav_targets_reached"] > 0.8 * plain["renav_targets_reached"]


def test_the_trace_records_the_pose_error_the_map_is_built_from():
    """trajectory.csv's pose_error_m / pose_yaw_error_deg: 0 with ground-truth poses, the estimate's error under
    drift (growing with the distance walked, as the summary's per-frame figures say)."""
    terrain = generate_terrain(2, TerrainConfig(size=30.0))
    cfg = MissionConfig(roi="A", seed=2, explore=ExploreConfig(roi_center=(0.0, 0.0)), renavigate=False)
    truth = run_mission(cfg, progress=False, base_env=KinematicScoutTestDouble(terrain))
    assert truth.trace["pose_error_m"].shape == truth.trace["t"].shape
    assert not truth.trace["pose_error_m"].any() and np.abs(truth.trace["pose_yaw_error_deg"]).max() < 1e-9  # round-off
    drift = dataclasses.replace(cfg, pose_drift_per_m=0.01, pose_yaw_drift_rad_per_s=np.radians(3.0) / 60.0)  # 3 deg/min
    res = run_mission(drift, progress=False, base_env=KinematicScoutTestDouble(terrain))
    e, yaw, s = res.trace["pose_error_m"], res.trace["pose_yaw_error_deg"], res.summary
    assert e[-1] > 0.05 and e[-1] > e[len(e) // 4] and abs(yaw[-1]) > 0.5 * np.degrees(s["pose_yaw_error_max_rad"])
    assert e.max() <= s["pose_error_max_m"] + 0.05 and np.abs(yaw).max() <= np.degrees(s["pose_yaw_error_max_rad"]) + 0.05


def test_arguments_a_given_base_env_or_config_would_override_raise(terrain):
    base = KinematicScoutTestDouble(terrain)
    with pytest.raises(ValueError, match=r"\['gravity', 'terrain_seed'\] would be ignored"):
        ScoutExploreEnv(ExploreConfig(roi=6.0), base_env=base, terrain_seed=3, gravity="earth")
    with pytest.raises(ValueError, match="roi='A' and config.roi=6.0 disagree"):
        ScoutExploreEnv(ExploreConfig(roi=6.0), base_env=base, roi="A")
    assert ScoutExploreEnv(ExploreConfig(roi=6.0), base_env=base, roi=6.0).config.roi == 6.0
    with pytest.raises(ValueError, match="roi='C' and config.roi='A' disagree"):  # an explicit config, default or not
        ScoutExploreEnv(ExploreConfig(roi="A"), base_env=base, roi="C")
    with pytest.raises(ValueError, match="config=.*must be an ExploreConfig"):
        ScoutExploreEnv({"roi": "A"}, base_env=base)
    # too large for the terrain: the message gives the largest RoI that fits with the start west of it
    extent = terrain.extent
    side = float(extent[1] - extent[0])
    with pytest.raises(ValueError, match=rf"largest roi that fits .* is {side - 2 * 3.0:g} m"):
        ScoutExploreEnv(ExploreConfig(roi=side, roi_center=(0.5 * (extent[0] + extent[1]), 0.5 * (extent[2] + extent[3]))),
                        base_env=base)


def test_slope_lethal_marks_steep_mapped_cells_lethal_and_leaves_unknown_alone(terrain):
    env = make(terrain, slope_lethal_deg=20.0)
    env.reset(seed=0)
    gm = env.global_map
    steep = gm.observed & (gm["slope"] > np.radians(20.0))
    assert steep.any()
    cost = env.costmap()
    assert (cost[steep] == 252).all() and (cost[~gm.observed] == 255).all()
    plain = make(terrain)
    plain.reset(seed=0)
    assert (plain.costmap()[steep] < 252).any()  # the same map without the rule


def test_a_pose_estimate_drifted_off_the_map_stops_with_a_clear_error(terrain):
    from scout_env.mapping.wrappers import PoseNoiseConfig
    env = make(terrain, pose_noise=PoseNoiseConfig(drift_per_m=20.0))
    with pytest.raises(RuntimeError, match=r"pose estimate \(.*\) m left the global map .*drift 20 m per m"):
        env.reset(seed=0)


class _RespawnLog(_FallsAfter):
    """_FallsAfter that logs every stand-up pose."""

    def __init__(self, terrain, fall_at_s):
        super().__init__(terrain, fall_at_s)
        self.respawns = []

    def respawn(self, pose):
        self.respawns.append(tuple(float(v) for v in pose))
        return super().respawn(pose)


def test_an_approach_retry_starts_from_the_reset_pose_given():
    terrain = generate_terrain(2, TerrainConfig(size=30.0))
    base = _RespawnLog(terrain, fall_at_s=2.0)
    env = ScoutExploreEnv(ExploreConfig(roi="A"), base_env=base)
    start = (-12.0, 1.5, 0.3)
    env.reset(seed=2, options={"pose": start})
    assert env.approach_falls == 1 and base.respawns == [start]  # not the default start, 3 m west of the RoI


def test_a_fall_keepout_at_the_map_edge_stays_inside_the_map(terrain):
    env = make(terrain)
    env.reset(seed=0)
    x0, x1, y0, y1 = env.global_map.extent
    for xy in ((x1 - 0.05, y1 - 0.05), (x0 + 0.05, y1 - 0.05), (x1 - 0.05, y0 + 0.05)):
        env._remember_fall(xy)  # the disc's window used to run past the high edges: IndexError
        assert env.in_fall_keepout(xy)
    assert (env._cost_floor[-3:, -3:] == 252).all() and (env._cost_floor[:3, -3:] == 252).all()


def test_mission_recorder_cot_per_stage_and_over_its_10_s_window():
    from scout_env.mission import STAGES, _Recorder
    dt, mg = 0.02, 15.2 * 1.62
    rec = _Recorder()
    rec.cot_mg = mg

    def info(t, e, d):
        return {"sim_time": t, "energy_abs_J": e, "distance_m": d, "base_pos": np.zeros(3)}

    rec(info(0.0, 99.0, 9.0), STAGES["approach"])  # the reset info: no step, not counted
    t = 0.0
    for _ in range(1000):  # 20 s exploring: 2 J and 1 cm per step
        t += dt
        rec(info(t, 2.0, 0.01), STAGES["explore"])
    for _ in range(1000):  # 20 s re-navigating at half the energy
        t += dt
        rec(info(t, 1.0, 0.01), STAGES["renav"])
    assert rec.energy[STAGES["approach"]] == 0.0 and rec.distance[STAGES["approach"]] == 0.0
    assert rec.cot(STAGES["explore"]) == pytest.approx(2000.0 / (mg * 10.0))
    assert rec.cot(STAGES["renav"]) == pytest.approx(1000.0 / (mg * 10.0))
    assert np.isnan(rec.cot(STAGES["approach"]))  # no distance: NaN, not 0 or inf
    tr = rec.trace()
    cw = tr["cot_window"]
    # the 1 Hz trace: 10 s windows of one stage only, NaN while a window holds <= 0.5 m
    assert np.isnan(cw[tr["t"] < 0.5]).all()
    assert cw[(tr["t"] > 10.5) & (tr["t"] < 20.0)] == pytest.approx(2.0 / (mg * 0.01))
    assert cw[tr["t"] > 30.5] == pytest.approx(1.0 / (mg * 0.01))


def test_mission_recorder_splits_each_stage_by_the_commanded_motion():
    from scout_env.mission import STAGES, _Recorder, motion_of_command
    assert motion_of_command(0.3, 0.0, 0.5) == "walking" and motion_of_command(0.0, 0.04, 0.0) == "standing"
    assert motion_of_command(0.0, 0.0, -0.3) == "turning" and motion_of_command(0.04, 0.04, 0.0) == "walking"
    dt, mg = 0.02, 15.2 * 1.62
    rec = _Recorder()
    rec.cot_mg = mg
    t = 0.0
    rec({"sim_time": t, "energy_abs_J": 5.0, "distance_m": 1.0, "base_pos": np.zeros(3),
         "command": np.zeros(3)}, STAGES["explore"])  # reset info: not a step
    # 10 s walking (3 J, 1 cm per step), 4 s turning in place (2 J, 1 mm), 2 s standing (0.5 J)
    for n, cmd, e, d in ((500, (0.5, 0.0, 0.2), 3.0, 0.01), (200, (0.0, 0.0, 0.6), 2.0, 0.001),
                         (100, (0.0, 0.0, 0.0), 0.5, 0.0)):
        for _ in range(n):
            t += dt
            rec({"sim_time": t, "energy_abs_J": e, "distance_m": d, "base_pos": np.zeros(3),
                 "command": np.array(cmd)}, STAGES["explore"])
    split = rec.motion_summary(STAGES["explore"])
    assert [split[m]["time_s"] for m in ("walking", "turning", "standing")] == pytest.approx([10.0, 4.0, 2.0])
    assert [split[m]["energy_J"] for m in ("walking", "turning", "standing")] == pytest.approx([1500.0, 400.0, 50.0])
    assert split["turning"]["distance_m"] == pytest.approx(0.2) and split["standing"]["distance_m"] == 0.0
    # the parts add up to the stage; eq. 6 over the walking steps alone is below the stage's
    assert sum(split[m]["energy_J"] for m in ("walking", "turning", "standing")) == pytest.approx(
        rec.energy[STAGES["explore"]])
    assert split["cot_walking"] == pytest.approx(1500.0 / (mg * 5.0))
    assert rec.cot(STAGES["explore"]) == pytest.approx(1950.0 / (mg * 5.2))
    assert np.isnan(rec.motion_summary(STAGES["renav"])["cot_walking"])


def test_re_navigation_plans_on_the_costmap_the_mission_names(monkeypatch):
    seen = []
    drive = ScoutExploreEnv.drive

    def logged(self, goal_xy, stage, cost_source="combined", **kw):
        seen.append((stage, cost_source))
        return drive(self, goal_xy, stage, cost_source=cost_source, **kw)

    monkeypatch.setattr(ScoutExploreEnv, "drive", logged)
    terrain = generate_terrain(2, TerrainConfig(size=30.0))
    cfg = MissionConfig(roi=6.0, seed=2, renav_cost="geometric", explore=ExploreConfig(roi_center=(0.0, 0.0)))
    s = run_mission(cfg, progress=False, base_env=KinematicScoutTestDouble(terrain)).summary
    renav = [c for st, c in seen if st == "renav"]
    assert s["renav_cost"] == "geometric" and len(renav) == s["renav_targets"] > 0
    assert set(renav) == {"geometric"} and {c for st, c in seen if st != "renav"} == {"combined"}


def test_a_fall_ends_the_gym_episode_until_the_mission_stands_the_scout_up():
    base = _FallsAfter(generate_terrain(2, TerrainConfig(size=30.0)), fall_at_s=20.0)
    env = ScoutExploreEnv(ExploreConfig(roi="A"), base_env=base)
    obs, info = env.reset(seed=2)
    agent = FrontierAgent()
    term = False
    while not term:
        obs, r, term, trunc, info = env.step(agent(obs, info))
    assert info["nav_status"] == "fallen" and info["stop_reason"] == "fall" and env.falls == 1
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step(0)
    info = env.recover_from_fall()  # the mission's protocol: stood up, decided anew
    assert info["stop_reason"] == "" and info["action_mask"].any()


def _ring_costmap(gap: bool):
    """60 x 60 cells of 0.1 m, free (C_nav 0) but for a lethal ring of radius 1.5 m around the centre (3, 3)."""
    ii, jj = np.mgrid[0:60, 0:60]
    r = np.hypot(ii - 30, jj - 30)
    cost = np.where(np.abs(r - 15) < 1.5, 252, 0).astype(np.uint8)
    if gap:
        cost[(np.abs(r - 15) < 1.5) & (np.abs(ii - 30) < 8) & (jj > 30)] = 0  # a 1.5 m door to the east
    return cost, np.ones_like(cost, dtype=bool)


def test_reachable_goals_sees_a_lethal_ring_and_its_door():
    from scout_env.mission import reachable_goals
    from scout_env.navigation import NavigationConfig

    inside, outside = np.array([3.05, 3.05]), np.array([0.55, 0.55])
    for gap in (False, True):
        cost, observed = _ring_costmap(gap)
        got = reachable_goals(cost, observed, inside, [inside + 0.3, outside], (0.0, 0.0), 0.1, NavigationConfig())
        assert got.tolist() == [True, gap]


def test_renav_rescue_pose_only_when_enclosed_and_where_the_goal_is_reachable():
    from types import SimpleNamespace as NS

    from scout_env.mission import renav_rescue_pose
    from scout_env.navigation import NavigationConfig

    route = [np.array([0.55, 0.55]), np.array([3.35, 3.05]), np.array([5.45, 5.45])]  # start, inside, far goal
    for gap, expect in ((False, (0.55, 0.55)), (True, None)):
        cost, observed = _ring_costmap(gap)
        env = NS(global_map=NS(observed=observed, origin=(0.0, 0.0), resolution=0.1),
                 navigator=NS(config=NavigationConfig()), costmap=lambda src, open_underfoot=True, c=cost: c,
                 pose=lambda: np.array([3.05, 3.05, 0.7]), in_fall_keepout=lambda xy: False,
                 standable=lambda xy, c=None: True)
        found = renav_rescue_pose(env, route, [0, 1], 2, "combined")
        # enclosed: waypoint 1 lies inside the ring too, so the scout stands up at the route's start (0);
        # with the door it is not enclosed and stays where it is
        assert found == (None if expect is None else (0, (*expect, 0.7)))
        if expect is not None:  # the only waypoint outside the ring in a fall keep-out, or not standable: none
            assert renav_rescue_pose(NS(**{**vars(env), "in_fall_keepout": lambda xy: xy[0] < 1.0}),
                                     route, [0, 1], 2, "combined") is None
            rough = NS(**{**vars(env), "standable": lambda xy, c=None: xy[0] > 1.0,
                          "footprint_cost": lambda xy, c=None: 230 if xy[0] < 1.0 else 120})
            assert renav_rescue_pose(rough, route, [0, 1], 2, "combined") is None
            # with the fallback, the cheapest footprint <= 251 from which the goal is reachable: the start again
            assert renav_rescue_pose(rough, route, [0, 1], 2, "combined", fallback_max_cost=251) == (0, (*expect, 0.7))
            assert renav_rescue_pose(rough, route, [0, 1], 2, "combined", fallback_max_cost=200) is None  # 230 > 200
    with pytest.raises(ValueError, match="renav_rescue"):
        MissionConfig(renav_rescue="yes")
    with pytest.raises(ValueError, match="renav_rescue_fallback"):
        MissionConfig(renav_rescue_fallback=1)
    with pytest.raises(ValueError, match="pose_registration=1"):
        MissionConfig(pose_registration=1)


def test_renavigate_retries_an_enclosed_goal_after_a_rescue_within_max_rescues():
    from types import SimpleNamespace as NS

    from scout_env.mission import _renavigate
    from scout_env.navigation import NavigationConfig

    cost, observed = _ring_costmap(gap=False)
    inside = lambda xy: np.hypot(xy[0] - 3.0, xy[1] - 3.0) < 1.5
    # start outside the ring, a waypoint inside it, then two goals outside: from inside they fail with "no path"
    route = np.array([[0.55, 0.55], [3.35, 3.05], [5.45, 5.45], [5.45, 0.55]])

    def make_env():
        state = {"xy": np.array([0.55, 0.55]), "respawns": []}

        def drive(goal, stage, **kw):
            if inside(state["xy"]) and not inside(goal):  # the ring closed behind the scout
                return NS(status="failed", reason="no path: goal cell (1, 2) (C_nav 0) and every cell within 0.3 m "
                                                  "unreachable")
            state["xy"] = np.asarray(goal, dtype=float)
            return NS(status="reached", reason="")

        def respawn(pose):
            state["respawns"].append(pose)
            state["xy"] = np.asarray(pose[:2], dtype=float)

        env = NS(sim_time=0.0, drive=drive, respawn=respawn, in_fall_keepout=lambda xy: False,
                 pose=lambda: np.array([*state["xy"], 0.0]), standable=lambda xy, c=None: True,
                 footprint_cost=lambda xy, c=None: 0, gave_up_ends=[],
                 costmap=lambda src, open_underfoot=True: cost,
                 global_map=NS(observed=observed, origin=(0.0, 0.0), resolution=0.1),
                 navigator=NS(config=NavigationConfig()),
                 config=NS(step_time_limit_s=60.0, target_tolerance_m=0.3, safe_pose_fallback_max_cost=251))
        return env, state

    for rescue, max_rescues, want in ((False, 3, ({"reached": 2, "failed": 2}, 0)),
                                      (True, 3, ({"reached": 4}, 1)),
                                      (True, 0, ({"reached": 2, "failed": 2}, 0))):
        env, state = make_env()
        out = _renavigate(env, MissionConfig(renav_rescue=rescue, max_rescues=max_rescues), route, progress=False)
        assert (out["status"], out["rescues"]) == want, (rescue, max_rescues)
        assert out["reached"] == sum(v for k, v in out["status"].items() if k == "reached")
        if out["rescues"]:  # stood up at the route's start (the only reached waypoint outside the ring)
            assert state["respawns"] == [(0.55, 0.55, 0.0)]
    # a stand-up that does not free the scout (it comes up inside the ring again, as a drifted pose estimate
    # did): each goal gets one rescue at that waypoint, not max_rescues at the same one
    env, state = make_env()
    env.respawn = lambda pose: (state["respawns"].append(pose), state.update(xy=np.array([3.05, 3.05])))
    out = _renavigate(env, MissionConfig(max_rescues=3), route, progress=False)
    assert out["status"] == {"reached": 2, "failed": 2} and out["rescues"] == 2
    assert state["respawns"] == [(0.55, 0.55, 0.0)] * 2


def test_a_stand_up_under_pose_drift_lands_the_estimate_on_the_map_pose(terrain):
    """Stand-up places are map poses: with a registration error the base goes to pose - error, so the pose
    estimate (and the planner's start) is where the place was chosen, not that error away from it."""
    from scout_env.mapping.wrappers import PoseNoiseConfig
    env = make(terrain, pose_noise=PoseNoiseConfig(drift_per_m=0.05))
    env.reset(seed=0)  # the approach walks, so the drift is no longer zero
    err = np.asarray(env._info["pose_error"])
    assert np.hypot(*err[:2]) > 0.05
    target = env.safe_pose()
    env.respawn(target)
    np.testing.assert_allclose(env.pose()[:2], target[:2], atol=1e-9)
    np.testing.assert_allclose(env._info["base_pos"][:2], np.asarray(target[:2]) - err[:2], atol=1e-9)
    plain = make(terrain)
    plain.reset(seed=0)
    p = plain.safe_pose()
    plain.respawn(p)  # ground-truth poses: the base itself goes there
    np.testing.assert_allclose(plain._info["base_pos"][:2], p[:2], atol=1e-9)


def test_a_map_place_whose_true_position_is_off_the_dem_is_not_standable(terrain):
    """Stand-ups go to the map place minus the pose error, so under drift a place mapped just inside the DEM's
    edge can lie beyond it in truth (RoI-C under heading drift, session 29: respawn raised and ended the
    episode): the footprint must fit on the DEM there."""
    from scout_env.mapping.wrappers import PoseNoiseConfig
    env = make(terrain, pose_noise=PoseNoiseConfig(drift_per_m=0.05))
    env.reset(seed=0)
    err = np.asarray(env._info["pose_error"])
    assert abs(err[0]) > 0.02
    r, (xmin, xmax, ymin, ymax) = env.config.safe_pose_footprint_m, terrain.extent
    y = 0.5 * (ymin + ymax) + err[1]
    inside, beyond = (xmax - r + err[0] - 0.01, y), (xmax - r + err[0] + 0.01, y)
    assert env.footprint_on_terrain(inside) and not env.footprint_on_terrain(beyond)
    assert env.footprint_cost(beyond) == 256 and not env.standable(beyond)
    # asked to stand up there all the same (no candidate was on the DEM): it stands up where it is, counted
    here, true_here = env.pose()[:2].copy(), np.asarray(env._info["base_pos"][:2]).copy()
    assert env.stand_ups_in_place == 0
    env.respawn((*beyond, 0.3))
    assert env.stand_ups_in_place == 1 and abs(env.pose()[2] - 0.3) < 1e-9
    np.testing.assert_allclose(env.pose()[:2], here, atol=1e-9)
    np.testing.assert_allclose(env._info["base_pos"][:2], true_here, atol=1e-9)
    env.respawn((*inside, 0.0))  # on the DEM: as asked
    assert env.stand_ups_in_place == 1 and np.allclose(env.pose()[:2], inside, atol=1e-9)
    # where the scout itself stands at the world's edge (walked there on a wrong estimate): moved onto the DEM
    env.base.pose[:2] = (xmax + 0.001, y - err[1])  # the kinematic double's true pose
    env._info = {**env._info, "base_pos": np.array([xmax + 0.001, y - err[1], 0.3])}
    env.respawn((*beyond, 0.0))
    assert env.stand_ups_in_place == 2
    np.testing.assert_allclose(env._info["base_pos"][:2], (xmax - r, y - err[1]), atol=1e-9)
    np.testing.assert_allclose(env.pose()[:2], (xmax - r + err[0], y), atol=1e-9)
    plain = make(terrain)
    plain.reset(seed=0)
    assert plain.footprint_on_terrain((xmax - r, ymin + r)) and not plain.footprint_on_terrain((xmax - r + 0.01, 0.0))


def test_a_stand_up_under_heading_drift_faces_the_map_yaw(terrain):
    """With a heading error the base turns by minus that error, so the estimate faces the chosen yaw; the
    estimate keeps its position error too. Registered with the yaw, a stand-up keeps the correction. A heading
    fix's own error (no drift) counts as a heading error too."""
    from scout_env.mapping import MappingConfig, RegistrationConfig
    from scout_env.mapping.wrappers import PoseNoiseConfig, yaw_error_of
    drift, fixed = PoseNoiseConfig(yaw_drift_rad_per_s=0.01), PoseNoiseConfig(heading_fix_period_s=0.5)
    for noise, mapping in ((drift, MappingConfig()),
                           (drift, MappingConfig(registration=RegistrationConfig(enabled=True, estimate_yaw=True))),
                           (fixed, MappingConfig())):
        env = make(terrain, pose_noise=noise, mapping=mapping)
        env.reset(seed=0)
        yaw_err, err = yaw_error_of(env._info), np.asarray(env._info["pose_error"])
        if mapping.registration.enabled:  # the registration has turned the estimate already
            assert env.stack.get_wrapper_attr("yaw_correction") != 0.0 and abs(yaw_err) > 1e-4
        elif noise is fixed:  # the last fix's draw of 1 deg std
            assert 1e-4 < abs(yaw_err) < np.radians(5.0)
        else:
            assert abs(yaw_err) > 0.01  # the approach took seconds
        target = env.safe_pose()
        env.respawn((target[0], target[1], 0.7))
        np.testing.assert_allclose(env.pose(), (target[0], target[1], 0.7), atol=1e-9)
        assert abs(env._info["base_yaw"] - (0.7 - yaw_err)) < 1e-9
        np.testing.assert_allclose(env._info["base_pos"][:2], np.asarray(target[:2]) - err[:2], atol=1e-9)
        env.step(0)  # on from there, navigating: the error goes on from where it was
        assert abs(yaw_error_of(env._info) - yaw_err) < 0.05


def test_stand_up_order_standable_first_then_the_cheapest_fallback():
    from scout_env.envs.explore import stand_up_order
    ok, fp = [False, True, False, True, False], [200, 50, 120, 90, 252]
    assert stand_up_order(ok, fp) == [1, 3]                  # no fallback: the standable ones, as given
    assert stand_up_order(ok, fp, 251) == [1, 3, 2, 0]       # then cheapest first; 252 > 251 is left out
    assert stand_up_order(ok, fp, 150) == [1, 3, 2]
    assert stand_up_order(ok, fp, 251, group=lambda i: i == 2) == [1, 3, 0, 2]  # its group first, then cost
    assert stand_up_order([False] * 3, [100] * 3, 251) == [0, 1, 2]  # ties keep the given (recency) order
    assert stand_up_order([], [], 251) == []
    with pytest.raises(ValueError, match="footprint_cost"):
        stand_up_order(ok, None, 251)


class _ScriptedNavigator:
    """A test double of the Navigator whose goals end at once with the given statuses (the drive loop is skipped)."""

    def __init__(self, config, outcomes):
        self.config, self._outcomes, self.status = config, iter(outcomes), None

    def set_goal(self, *args, **kwargs):
        self.status = next(self._outcomes)
        return self.status


def test_drive_records_where_consecutive_drives_gave_up_and_any_other_end_breaks_the_streak(terrain):
    from scout_env.navigation.navigator import NavStatus
    env, _ = explored(terrain, 1)
    here = env.pose()[:2].copy()
    gave_up = NavStatus("failed", "stuck: no motion after 3 recoveries", recoveries=3, gave_up=True)
    no_path = NavStatus("failed", "no path to goal")
    env.navigator = _ScriptedNavigator(env.navigator.config, [gave_up, gave_up, no_path, gave_up])
    goal = here + 2.0
    results = [env.drive(goal, "explore") for _ in range(2)]
    assert [r.gave_up for r in results] == [True, True]
    np.testing.assert_allclose(env.gave_up_ends, [here, here])
    assert not env.drive(goal, "explore").gave_up and env.gave_up_ends == []  # failing for want of a path is not it
    assert env.drive(goal, "explore").gave_up and len(env.gave_up_ends) == 1


def test_stuck_trap_rescue_leaves_out_places_near_where_the_scout_was_stuck(terrain):
    env, _ = explored(terrain, 3)
    place = env.safe_pose()
    near = (place[0] + 0.5, place[1], place[2])  # stuck 0.5 m from the only place to stand up (< 1.5 m)
    env.safe_poses = lambda cost=None: [place]
    env.respawn(near)
    env._decide()
    r = env.config.trap_blacklist_radius_m
    inside = lambda cand: sum(np.hypot(*(cand.xy[k] - near[:2])) < r for k in np.flatnonzero(cand.mask))
    assert inside(env.decision.candidates) > 0  # this terrain has candidates within the blacklist radius
    info = env.recover_from_trap(stuck=True)
    assert not info["rescued"]
    np.testing.assert_allclose(env.pose()[:2], near[:2], atol=1e-9)  # left where it was
    assert inside(env.decision.candidates) == 0  # decided again without the trap's blacklisted frontiers
    env.respawn(near)
    assert env.recover_from_trap()["rescued"]  # enclosed, not stuck: the near place is the last resort, still tried
    np.testing.assert_allclose(env.pose()[:2], place[:2], atol=1e-9)


def test_stuck_in_place_counts_the_latest_drives_that_gave_up_at_one_spot():
    from scout_env.mission import stuck_in_place
    spot = [np.array([1.0, 2.0]), np.array([1.4, 2.3]), np.array([0.5, 2.0])]
    assert stuck_in_place(spot, 3, 1.0)
    assert not stuck_in_place(spot[:2], 3, 1.0)                          # only two so far
    assert not stuck_in_place(spot, 0, 1.0)                              # 0 = off
    assert not stuck_in_place(spot + [np.array([3.0, 2.0])], 3, 1.0)     # the last one ended elsewhere
    assert stuck_in_place([np.array([9.0, 9.0]), *spot], 3, 1.0)         # only the latest 3 count
    assert not stuck_in_place(spot, 3, 0.45)                             # (0.5, 2) is 0.5 m from the first
    with pytest.raises(ValueError, match="stuck_rescue_goals=-1"):
        MissionConfig(stuck_rescue_goals=-1)
    with pytest.raises(ValueError, match="stuck_rescue_radius_m=0"):
        MissionConfig(stuck_rescue_radius_m=0.0)


def _pit_env(route_pit_xy, radius=1.5):
    """A fake env for _renavigate on a free map: a drive from inside the pit around `route_pit_xy` gives up where
    it stands (the navigator spent its recoveries: DriveResult.gave_up), any other drive reaches its goal."""
    from types import SimpleNamespace as NS

    from scout_env.navigation import NavigationConfig
    cost, observed = np.zeros((60, 60), np.uint8), np.ones((60, 60), bool)
    in_pit = lambda xy: np.hypot(*(np.asarray(xy, float) - route_pit_xy)) < radius
    state = {"xy": np.array([0.55, 0.55]), "respawns": []}

    def drive(goal, stage, **kw):
        if in_pit(state["xy"]) and not in_pit(goal):
            env.gave_up_ends = [*env.gave_up_ends, state["xy"].copy()]
            return NS(status="failed", reason="stuck: no motion after 3 recoveries", gave_up=True)
        env.gave_up_ends = []
        state["xy"] = np.asarray(goal, dtype=float)
        return NS(status="reached", reason="", gave_up=False)

    def respawn(pose):
        state["respawns"].append(pose)
        state["xy"] = np.asarray(pose[:2], dtype=float)
        env.gave_up_ends = []

    env = NS(sim_time=0.0, drive=drive, respawn=respawn, in_fall_keepout=lambda xy: False,
             pose=lambda: np.array([*state["xy"], 0.0]), standable=lambda xy, c=None: True,
             footprint_cost=lambda xy, c=None: 0, gave_up_ends=[], costmap=lambda src, open_underfoot=True: cost,
             global_map=NS(observed=observed, origin=(0.0, 0.0), resolution=0.1),
             navigator=NS(config=NavigationConfig()),
             config=NS(step_time_limit_s=60.0, target_tolerance_m=0.3, safe_pose_fallback_max_cost=251,
                       trap_rescue_min_distance_m=1.5))
    return env, state


def test_renavigate_stands_up_a_scout_stuck_in_place_goal_after_goal():
    from scout_env.mission import _renavigate
    pit = np.array([3.35, 3.05])
    # start, a waypoint in the pit (reached: the way in is downhill), then four goals out of it
    route = np.array([[0.55, 0.55], pit, [5.45, 5.45], [5.45, 0.55], [0.55, 5.45], [2.0, 5.45]])
    for goals, rescue, want in ((3, True, ({"reached": 4, "failed": 2}, 1)),
                                (0, True, ({"reached": 2, "failed": 4}, 0)),
                                (3, False, ({"reached": 2, "failed": 4}, 0)),   # renav_rescue off: none either
                                (5, True, ({"reached": 2, "failed": 4}, 0))):   # only 4 goals give up
        env, state = _pit_env(pit)
        cfg = MissionConfig(stuck_rescue_goals=goals, renav_rescue=rescue)
        out = _renavigate(env, cfg, route, progress=False)
        assert (out["status"], out["stuck_rescues"]) == want, (goals, rescue)
        assert out["rescues"] == out["stuck_rescues"]
        if out["stuck_rescues"]:  # the pit's own waypoint is within trap_rescue_min_distance_m: the start it is
            assert state["respawns"] == [(0.55, 0.55, 0.0)]


def test_rescue_while_enclosed_also_rescues_a_scout_stuck_in_place():
    from types import SimpleNamespace as NS

    from scout_env.mission import RescueTally, _rescue_while_enclosed
    spot = [np.array([1.0, 1.0])] * 3
    for done, reason, ends, max_rescues, want in ((False, "", spot, 3, (1, 1)),
                                                  (False, "", spot[:2], 3, (0, 0)),
                                                  (True, "no_frontier", spot, 3, (0, 0)),  # over: nothing to rescue
                                                  (True, "unreachable", [], 3, (1, 0)),   # enclosed, not stuck
                                                  (False, "", spot, 0, (0, 0))):
        calls = []
        env = NS(decision=NS(done=done, reason=reason), gave_up_ends=list(ends))

        def recover(env=env, stuck=False):
            calls.append(stuck)
            env.gave_up_ends, env.decision = [], NS(done=False, reason="")  # stood up where a frontier is reachable
            return {"rescued": True}

        env.recover_from_trap = recover
        tally = RescueTally()
        _, tried = _rescue_while_enclosed(env, MissionConfig(max_rescues=max_rescues), {}, tally)
        assert (tally.rescues, tally.stuck) == want and tried == bool(calls) == (want[0] > 0), (done, reason, ends)
        assert calls == [bool(want[1])] * len(calls)  # a stuck scout's stand-up leaves out places near the spot


def test_a_mission_with_the_gyro_bias_estimated_reports_it_beside_the_simulated_one():
    """The summary's registration tally carries the bias estimate, its std and the signed bias the run drew; on the
    kinematic test double exploring RoI-A at 3 deg/min for 150 s the estimate has the bias's sign, and its std
    describes its error (measured: 64 % of the bias at a std of 18 %)."""
    terrain = generate_terrain(2, TerrainConfig(size=30.0))
    cfg = MissionConfig(roi="A", seed=2, explore=ExploreConfig(roi_center=(0.0, 0.0)), renavigate=False,
                        time_budget_s=150.0, pose_registration=True, pose_registration_yaw=True,
                        pose_registration_gyro_bias=True, pose_yaw_drift_rad_per_s=np.radians(3.0) / 60.0)
    reg = run_mission(cfg, progress=False, base_env=KinematicScoutTestDouble(terrain)).summary["registration"]
    true, est = reg["gyro_bias_true_rad_per_s"], reg["gyro_bias_rad_per_s"]
    assert abs(true) == pytest.approx(np.radians(3.0) / 60.0)
    std = reg["gyro_bias_std_rad_per_s"]
    assert est * true > 0 and abs(est - true) < 0.5 * abs(true) and abs(est - true) < 3.0 * std < abs(true)
    assert reg["gyro_bias_matches_used"] > 100
    plain = dataclasses.replace(cfg, pose_registration_gyro_bias=False, time_budget_s=5.0)
    assert "gyro_bias_rad_per_s" not in run_mission(plain, progress=False,
                                                    base_env=KinematicScoutTestDouble(terrain)).summary["registration"]
