"""Regulated pure pursuit: Nav2 semantics on analytic paths, and a closed loop."""
import dataclasses

import numpy as np
import pytest

from scout_env.navigation import NavigationConfig, RegulatedPurePursuit, cap_turn_rate, rpp_command, rpp_command_numpy

CFG = NavigationConfig()


def line(x0, x1, y=0.0, n=101):
    return np.stack([np.linspace(x0, x1, n), np.full(n, y)], axis=1)


def arc(radius, angle, n=200, left=True):
    t = np.linspace(0, angle, n)
    s = 1.0 if left else -1.0
    return np.stack([radius * np.sin(t), s * radius * (1 - np.cos(t))], axis=1)


def test_straight_path_full_speed_no_turn():
    cmd, d = rpp_command((0.0, 0.0, 0.0), line(0, 10), 0.5, 0.0, CFG)
    assert d.mode == "track"
    assert cmd[0] == pytest.approx(CFG.v_max) and cmd[1] == 0.0 and abs(cmd[2]) < 1e-12


def test_lookahead_scales_with_speed_and_clamps():
    p = line(0, 10)
    for v, la in ((0.0, CFG.min_lookahead), (0.4, 0.4 * CFG.lookahead_time), (2.0, CFG.max_lookahead)):
        _, d = rpp_command((0.0, 0.0, 0.0), p, v, 0.0, CFG)
        assert d.lookahead == pytest.approx(la)
        assert np.allclose(d.carrot_xy, [la, 0.0])  # interpolated between waypoints


def test_left_path_turns_left_with_exact_curvature():
    R = 2.0  # > regulated_min_radius: no curvature regulation
    cmd, d = rpp_command((0.0, 0.0, 0.0), arc(R, 1.5), 0.4, 0.0, CFG)
    # carrot on the circle through the robot tangent to its heading: 2 y / L^2 = 1 / R
    assert d.curvature == pytest.approx(1.0 / R, rel=1e-3)
    assert cmd[2] > 0 and cmd[2] == pytest.approx(cmd[0] / R, rel=1e-3)
    cmd_r, _ = rpp_command((0.0, 0.0, 0.0), arc(R, 1.5, left=False), 0.4, 0.0, CFG)
    assert cmd_r[2] == pytest.approx(-cmd[2])


def test_curvature_regulation_below_min_radius():
    R = 0.6  # < regulated_min_radius 0.9: v = v_max * R / R_min = 0.4
    cmd, d = rpp_command((0.0, 0.0, 0.0), arc(R, 1.2, n=400), 0.0, 0.0, CFG)
    assert d.curvature_scale == pytest.approx(R / CFG.regulated_min_radius, rel=1e-3)
    assert cmd[0] == pytest.approx(CFG.v_max * R / CFG.regulated_min_radius, rel=1e-3)


def test_rotate_to_heading_when_path_behind():
    cmd, d = rpp_command((0.0, 0.0, 0.0), line(0, -5), 0.0, 0.0, CFG)
    assert d.mode == "rotate" and cmd[0] == 0.0 and abs(cmd[2]) == CFG.rotate_to_heading_wz
    cmd, d = rpp_command((0.0, 0.0, 0.0), np.array([[0.0, 0.0], [0.0, 3.0]]), 0.0, 0.0, CFG)
    assert d.mode == "rotate" and cmd[2] == CFG.rotate_to_heading_wz  # path to the left: turn left
    # on a tight walking arc instead of in place: the same turn, at rotate_to_heading_vx (both kernels)
    arc_cfg = dataclasses.replace(CFG, rotate_to_heading_vx=0.3)
    for fn in (rpp_command, rpp_command_numpy):
        cmd, d = fn((0.0, 0.0, 0.0), line(0, -5), 0.0, 0.0, arc_cfg)
        assert d.mode == "rotate" and cmd[0] == 0.3 and abs(cmd[2]) == CFG.rotate_to_heading_wz
    with pytest.raises(ValueError, match="rotate_to_heading_vx 0.7 must be <= v_max 0.6"):
        dataclasses.replace(CFG, rotate_to_heading_vx=0.7)
    with pytest.raises(ValueError, match="rotate_to_heading_vx must be finite and >= 0"):
        dataclasses.replace(CFG, rotate_to_heading_vx=-0.1)


def test_approach_slowdown_and_goal_reached():
    p = line(0, 1.0)
    cmd, d = rpp_command((0.7, 0.0, 0.0), p, 0.3, 0.0, CFG)
    assert d.remaining == pytest.approx(0.3, abs=1e-9)
    assert cmd[0] == pytest.approx(CFG.v_max * 0.3 / CFG.approach_dist)
    cmd, d = rpp_command((0.74, 0.0, 0.0), p, 0.3, 0.0, dataclasses.replace(CFG, goal_tolerance=0.1))
    assert cmd[0] == pytest.approx(max(CFG.v_max * 0.26 / CFG.approach_dist, CFG.min_approach_speed))
    cmd, d = rpp_command((0.9, 0.05, 0.0), p, 0.3, 0.0, CFG)
    assert d.mode == "reached" and np.all(cmd == 0)


def test_cost_regulation():
    p = line(0, 10)
    thr = CFG.cost_regulation_threshold
    assert rpp_command((0, 0, 0), p, 0.5, thr, CFG)[0][0] == pytest.approx(CFG.v_max)
    mid = (thr + 252) / 2
    assert rpp_command((0, 0, 0), p, 0.5, mid, CFG)[0][0] == pytest.approx(CFG.v_max * (1 + CFG.cost_min_scale) / 2)
    assert rpp_command((0, 0, 0), p, 0.5, 252, CFG)[0][0] == pytest.approx(CFG.v_max * CFG.cost_min_scale)
    slow = dataclasses.replace(CFG, cost_min_scale=0.1)  # floored at regulated_min_speed
    assert rpp_command((0, 0, 0), p, 0.5, 252, slow)[0][0] == pytest.approx(CFG.regulated_min_speed)


def test_command_within_limits_and_wz_clamp_keeps_curvature():
    cfg = dataclasses.replace(CFG, wz_max=0.3, rotate_to_heading_wz=0.3, recovery_rotate_wz=0.3)
    cmd, d = rpp_command((0.0, 0.0, 0.0), arc(0.5, 1.0, n=300), 0.0, 0.0, cfg)
    assert cmd[2] == pytest.approx(0.3) and cmd[0] == pytest.approx(0.3 / d.curvature)
    with pytest.raises(ValueError, match="v_max"):
        NavigationConfig(v_max=1.0)


def test_numba_matches_numpy_reference():
    rng = np.random.default_rng(0)
    for _ in range(500):
        n = int(rng.integers(1, 50))
        p = np.cumsum(rng.normal(0, 0.2, (n, 2)), axis=0)
        pose = np.r_[rng.normal(0, 0.5, 2), rng.uniform(-np.pi, np.pi)]
        v, c, st = rng.uniform(0, 0.8), rng.uniform(0, 252), int(rng.integers(0, n))
        a, da = rpp_command(pose, p, v, c, CFG, st)
        b, db = rpp_command_numpy(pose, p, v, c, CFG, st)
        assert np.allclose(a, b, atol=1e-12) and da.mode == db.mode and da.closest_index == db.closest_index
        assert np.allclose(da.carrot_xy, db.carrot_xy, atol=1e-12)


def unicycle(pose, cmd, dt):
    x, y, th = pose
    return np.array([x + dt * cmd[0] * np.cos(th), y + dt * cmd[0] * np.sin(th), th + dt * cmd[2]])


def test_closed_loop_point_robot_follows_l_path():
    p = np.vstack([line(0, 5, n=51), np.stack([np.full(50, 5.0), np.linspace(0.1, 5, 50)], axis=1)])
    rpp = RegulatedPurePursuit(CFG)
    rpp.set_path(p)
    pose, v, dt = np.array([0.0, 0.0, 0.0]), 0.0, 0.02
    dev = []
    for k in range(3000):
        cmd, d = rpp.compute(pose, v, 0.0)
        if d.mode == "reached":
            break
        assert CFG.v_max + 1e-12 >= cmd[0] >= 0 and abs(cmd[2]) <= CFG.wz_max
        pose, v = unicycle(pose, cmd, dt), cmd[0]
        dev.append(np.min(np.linalg.norm(p - pose[:2], axis=1)))
    assert d.mode == "reached", pose
    assert np.linalg.norm(pose[:2] - p[-1]) <= CFG.goal_tolerance
    assert max(dev) < 0.3  # corner cut bounded by the lookahead (measured 0.24 m)
    t = k * dt
    assert t < 1.1 * 10.0 / CFG.v_max  # near full speed on the straight parts (measured 16.0 s)


def test_bad_inputs_raise_naming_the_value():
    p = line(0, 5)
    with pytest.raises(ValueError, match="nan"):
        rpp_command((0.0, np.nan, 0.0), p, 0.0, 0.0, CFG)
    with pytest.raises(ValueError, match="300"):
        rpp_command((0.0, 0.0, 0.0), p, 0.0, 300.0, CFG)
    with pytest.raises(ValueError, match="v_current"):
        rpp_command((0.0, 0.0, 0.0), p, np.inf, 0.0, CFG)
    with pytest.raises(ValueError, match="shape"):
        rpp_command((0.0, 0.0, 0.0), np.zeros((3, 3)), 0.0, 0.0, CFG)
    with pytest.raises(RuntimeError, match="set_path"):
        RegulatedPurePursuit(CFG).compute((0, 0, 0), 0.0, 0.0)


def test_cap_turn_rate_keeps_the_arc_or_only_clamps():
    np.testing.assert_allclose(cap_turn_rate((0.4, 0.1, 1.0), 0.6), (0.24, 0.06, 0.6))  # same radius vx/wz
    np.testing.assert_allclose(cap_turn_rate((0.4, 0.0, -1.0), 0.6, keep_curvature=False), (0.4, 0.0, -0.6))
    np.testing.assert_allclose(cap_turn_rate((0.0, 0.0, -1.0), 0.6), (0.0, 0.0, -0.6))  # in place: slower
    np.testing.assert_array_equal(cap_turn_rate((0.5, 0.0, 0.3), 0.6), (0.5, 0.0, 0.3))  # under the cap


def test_steep_slope_caps_the_navigators_turn_rate():
    from scout_env.navigation import Navigator
    cost, obs = np.full((60, 100), 20, np.uint8), np.ones((60, 100), bool)
    cfg = NavigationConfig(steep_slope_deg=25.0, steep_wz_max=0.5)
    pose = np.array([1.05, 3.05, np.pi / 2])  # the goal lies to the right: a turn to heading at 1 rad/s
    cmds = {}
    for slope in (None, np.deg2rad(20.0), np.deg2rad(30.0)):
        nav = Navigator(cfg)
        nav.set_goal((6.05, 3.05), cost, obs, (0.0, 0.0), 0.1, pose)
        cmds[slope] = nav.step(pose, 0.0, cost, 0.0, obs, slope_rad=slope)[0]
    assert cmds[None][2] == pytest.approx(-cfg.rotate_to_heading_wz)
    np.testing.assert_array_equal(cmds[np.deg2rad(20.0)], cmds[None])  # gentle: unregulated
    assert cmds[np.deg2rad(30.0)][2] == pytest.approx(-0.5)           # steep: capped
    with pytest.raises(ValueError, match="steep_slope_deg must be None or in"):
        NavigationConfig(steep_slope_deg=95.0)
    with pytest.raises(ValueError, match="steep_wz_max must be in"):
        NavigationConfig(steep_wz_max=0.0)
