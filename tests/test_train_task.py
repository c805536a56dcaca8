"""Task maths shared by the MJX and C-MuJoCo training backends (train/task.py), on analytic cases."""
import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from scout_env.locomotion import spec
from train import task
from train.config import CurriculumConfig, EnvConfig, RandomizationConfig, RewardConfig

E, R, CC = EnvConfig(), RewardConfig(), CurriculumConfig()


def test_command_box_zero_share_and_small_axes():
    u = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.3, 0.4, 0.5]])
    c = task.command_from_uniform(u, np.array([0.9, 0.9, 0.9]), E)
    np.testing.assert_allclose(c[0], spec.COMMAND_LOW, atol=1e-6)
    np.testing.assert_allclose(c[1], spec.COMMAND_HIGH, atol=1e-6)
    assert c[2, 2] == 0.0  # wz = -1 + 0.5 * 2 = 0 -> below small_command
    assert np.all(task.command_from_uniform(u, np.array([0.0, 0.1, 0.14]), E) == 0.0)  # < zero_command_prob
    # planar pair under 2 * small_command snaps to zero together
    lo, hi = spec.COMMAND_LOW, spec.COMMAND_HIGH
    u_small = ((np.array([0.03, -0.03, 0.5]) - lo) / (hi - lo))[None]
    c = task.command_from_uniform(u_small, np.array([0.9]), E)
    np.testing.assert_allclose(c[0, :2], 0.0)
    assert c[0, 2] == pytest.approx(0.5, abs=1e-6)



def test_command_turn_in_place_share():
    u = np.array([[1.0, 1.0, 0.9], [1.0, 1.0, 0.5]])  # planar (0.8, 0.4); wz 0.8 and 0 (too small)
    u_zero = np.full(2, E.zero_command_prob + 0.5 * E.turn_in_place_prob)  # inside the turn-in-place slice
    c = task.command_from_uniform(u, u_zero, E)
    np.testing.assert_allclose(c[0], [0.0, 0.0, 0.8], atol=1e-6)
    np.testing.assert_allclose(c[1], 0.0, atol=1e-6)  # no turn left: stands
    # just past the slice: the box command; jax agrees
    u_past = np.full(2, E.zero_command_prob + E.turn_in_place_prob + 1e-3)
    np.testing.assert_allclose(task.command_from_uniform(u, u_past, E)[0], [0.8, 0.4, 0.8], atol=1e-6)
    np.testing.assert_allclose(np.asarray(task.command_from_uniform(jnp.asarray(u), jnp.asarray(u_zero), E, jnp)),
                               c, atol=1e-6)
    # recipe 2 (no turn-in-place share): the same draw keeps its planar part
    e2 = dataclasses.replace(E, turn_in_place_prob=0.0)
    np.testing.assert_allclose(task.command_from_uniform(u, u_zero, e2)[0], [0.8, 0.4, 0.8], atol=1e-6)
    with pytest.raises(ValueError, match="turn_in_place_prob=1.5"):
        dataclasses.replace(E, turn_in_place_prob=1.5)
    with pytest.raises(ValueError, match="= 1.05"):
        dataclasses.replace(E, zero_command_prob=0.5, turn_in_place_prob=0.55)
    # the share over many draws
    rng = np.random.default_rng(0)
    c = task.command_from_uniform(rng.random((20000, 3)), rng.random(20000), E)
    in_place = (np.abs(c[:, :2]).sum(1) == 0) & (c[:, 2] != 0)
    # the slice, plus box draws with |v_xy| < 0.1 m/s (pi 0.1^2 / (1.4 x 0.8) of the rest); |wz| >= 0.05 in 95 %
    small_xy = np.pi * 0.1 ** 2 / (1.4 * 0.8)
    expected = 0.95 * (E.turn_in_place_prob + (1 - E.zero_command_prob - E.turn_in_place_prob) * small_xy)
    assert abs(in_place.mean() - expected) < 0.006


def test_command_forward_arc_share():
    e = dataclasses.replace(E, forward_command_prob=0.5)
    u = np.array([[1.0, 0.0, 1.0], [0.5, 1.0, 0.0], [0.04, 1.0, 0.5]])
    start = E.zero_command_prob + E.turn_in_place_prob
    u_zero = np.full(3, start + 0.25)  # inside the forward slice
    c = task.command_from_uniform(u, u_zero, e)
    np.testing.assert_allclose(c[0], [0.6, 0.0, 1.0], atol=1e-6)  # vx = forward_vx_max, no sideways part
    np.testing.assert_allclose(c[1], [0.3, 0.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(c[2], [0.0, 0.0, 0.0], atol=1e-6)  # vx 0.024 and wz 0 below small_command
    np.testing.assert_allclose(np.asarray(task.command_from_uniform(jnp.asarray(u), jnp.asarray(u_zero), e, jnp)),
                               c, atol=1e-6)
    # just past the slice, and with the share 0: the box draw
    past = task.command_from_uniform(u, np.full(3, start + 0.5 + 1e-3), e)
    np.testing.assert_allclose(past[0], [0.8, -0.4, 1.0], atol=1e-6)
    np.testing.assert_array_equal(task.command_from_uniform(u, u_zero, E), past)
    # over many draws: the share of forward arcs (vy == 0 with vx >= 0) beside the box's own
    rng = np.random.default_rng(0)
    c = task.command_from_uniform(rng.random((20000, 3)), rng.random(20000), e)
    arcs = (c[:, 1] == 0) & (c[:, 0] > 0)
    # the slice less its draws with vx < 2 * small_command (the planar pair snaps to zero); a box vy is never 0
    assert abs(arcs.mean() - 0.5 * (1 - 2 * E.small_command / 0.6)) < 0.01
    assert c[arcs, 0].max() <= 0.6 + 1e-6
    with pytest.raises(ValueError, match="forward_command_prob"):
        dataclasses.replace(E, forward_command_prob=0.8)  # 0.15 + 0.15 + 0.8 > 1
    with pytest.raises(ValueError, match="forward_vx_max=0"):
        dataclasses.replace(E, forward_vx_max=0.0)
    with pytest.raises(ValueError, match="forward_vx_max=2.0: must be <= 0.8 m/s"):
        dataclasses.replace(E, forward_vx_max=2.0)  # beyond what ScoutLocomotion-v0 accepts
    assert dataclasses.replace(E, zero_command_prob=0.34, turn_in_place_prob=0.56, forward_command_prob=0.1)

def test_air_time_first_contact_after_swing():
    dt = 0.02
    air, last = np.zeros(1), np.zeros(1, bool)
    seen = []
    for contact in [True, False, False, False, True, True]:
        first, air_now, air = task.air_time_update(air, np.array([contact]), last, dt)
        seen.append((bool(first[0]), float(air_now[0])))
        last = np.array([contact])
    # the OR with the last contact keeps the first airborne step counted as contact; 2 swing steps
    # accumulate, and touch-down reports first contact with 3 steps of air time
    assert [s[0] for s in seen] == [False, False, False, False, True, False]
    assert seen[4][1] == pytest.approx(3 * dt)


def _inputs(n=1, **over):
    z3, z12, z4 = np.zeros((n, 3)), np.zeros((n, 12)), np.zeros((n, 4))
    base = dict(command=z3, track=z3, lin_body=z3, ang_body=z3, gravity_body=np.tile([0.0, 0.0, -1.0], (n, 1)),
                base_height=np.full(n, R.base_height_target), torque_sq=np.zeros(n), power=np.zeros(n),
                action=z12, last_action=z12, joint_vel=z12, last_joint_vel=z12, joint_dev=z12, air_time=z4,
                first_contact=z4.astype(bool), contact=np.ones((n, 4), bool), foot_vel=np.zeros((n, 4, 3)),
                foot_height=np.full((n, 4), 0.2))
    base.update(over)
    return task.RewardInputs(**base)


def test_reward_perfect_standing_and_known_terms():
    t = task.reward_terms(R, E, _inputs(), np)
    assert t["tracking_lin_vel"][0] == pytest.approx(R.tracking_lin_vel)
    assert t["tracking_ang_vel"][0] == pytest.approx(R.tracking_ang_vel)
    others = [k for k in t if not k.startswith("tracking")]
    assert all(abs(t[k][0]) < 1e-12 for k in others)
    # one swing foot 0.04 m high moving at 1 m/s under a walking command: clearance = w (0.10 - 0.04) sqrt(1)
    fv = np.zeros((1, 4, 3)); fv[0, 0, 0] = 1.0
    fh = np.full((1, 4), 0.2); fh[0, 0] = 0.04
    t = task.reward_terms(R, E, _inputs(command=np.array([[0.5, 0.0, 0.0]]), track=np.array([[0.5, 0.0, 0.0]]),
                                        foot_vel=fv, foot_height=fh, contact=np.zeros((1, 4), bool)), np)
    assert t["feet_clearance"][0] == pytest.approx(R.feet_clearance * (R.feet_clearance_target - 0.04), rel=1e-6)
    # the same foot with a zero command costs nothing (stand-still is judged by the pose term)
    t0 = task.reward_terms(R, E, _inputs(foot_vel=fv, foot_height=fh), np)
    assert t0["feet_clearance"][0] == 0.0
    # tracking error of 0.5 m/s: kernel exp(-0.25 / sigma)
    t = task.reward_terms(R, E, _inputs(command=np.array([[0.5, 0.0, 0.0]])), np)
    assert t["tracking_lin_vel"][0] == pytest.approx(R.tracking_lin_vel * np.exp(-0.25 / R.tracking_sigma))


def test_reward_numpy_equals_jax_on_random_inputs():
    rng = np.random.default_rng(0)
    x = _inputs(5)
    x = x._replace(**{f: rng.normal(size=np.shape(getattr(x, f))) for f in x._fields
                      if np.asarray(getattr(x, f)).dtype != bool})
    x = x._replace(contact=rng.random((5, 4)) < 0.5, first_contact=rng.random((5, 4)) < 0.5,
                   torque_sq=np.abs(x.torque_sq), power=np.abs(x.power))
    t_np = task.reward_terms(R, E, x, np)
    t_jx = task.reward_terms(R, E, task.RewardInputs(*[jnp.asarray(v) for v in x]), jnp)
    for k in t_np:
        np.testing.assert_allclose(np.asarray(t_jx[k]), t_np[k], rtol=2e-5, atol=1e-6, err_msg=k)


def test_step_reward_clips_and_penalises_falls():
    terms = {"a": np.array([-1.0, 2.0, 2.0]), "b": np.array([0.0, 0.0, np.nan])}
    finite = np.array([True, True, False])
    fell = np.array([False, True, True])
    r = task.step_reward(terms, finite, fell, R, 0.02)
    np.testing.assert_allclose(r, [0.0, 0.04 + R.termination, R.termination])


def test_fall_test_tilt_height_and_nan():
    def grav(tilt_deg):
        a = np.deg2rad(tilt_deg)
        return np.array([np.sin(a), 0.0, -np.cos(a)])
    g = np.stack([grav(50), grav(70), grav(0), grav(0)])
    h = np.array([0.25, 0.25, 0.10, 0.25])
    finite = np.array([True, True, True, False])
    np.testing.assert_array_equal(task.has_fallen(g, h, finite, E), [False, True, True, True])


def test_curriculum_promote_demote_and_wrap():
    lvl = np.array([2, 2, 2, 9, 4])
    timeout = np.array([True, True, False, True, False])
    fell = np.array([False, False, True, False, False])
    done = np.array([True, True, True, True, False])
    score = np.array([0.9, 0.5, 0.9, 0.9, 0.1])
    new = task.next_level(lvl, timeout, fell, done, score, np.array([0.0, 0.0, 0.0, 0.55, 0.0]), CC, 10)
    np.testing.assert_array_equal(new, [3, 2, 1, 5, 4])  # up, stay, down (fell), past the top -> random 5, running


def test_spawn_on_flat_and_sloped_ground():
    home = np.array([0, 0, 0.27, 1, 0, 0, 0] + spec.DEFAULT_POSE.tolist())
    flat = np.zeros((41, 41), np.float32)
    q = task.spawn_qpos(home, np.array([[0.0, 0.0]]), np.full((1, 2), 0.5), np.array([0.5]), np.full((1, 12), 0.5),
                        flat, (-2.0, -2.0), 0.1, E)
    assert q.shape == (1, 19)
    assert q[0, 2] == pytest.approx(0.27 + E.spawn_clearance)
    np.testing.assert_allclose(q[0, 3:7], [1, 0, 0, 0], atol=1e-6)  # yaw 0 at u = 0.5
    np.testing.assert_allclose(q[0, 7:], spec.DEFAULT_POSE, atol=1e-6)
    # ground rising 0.5 m per m in x: the front feet (x = +0.25) decide the height
    xs = -2.0 + 0.1 * np.arange(41)
    slope = np.tile(0.5 * xs, (41, 1)).astype(np.float32)
    q = task.spawn_qpos(home, np.array([[0.0, 0.0]]), np.full((1, 2), 0.5), np.array([0.5]), np.full((1, 12), 0.5),
                        slope, (-2.0, -2.0), 0.1, E)
    assert q[0, 2] == pytest.approx(0.27 + 0.125 + E.spawn_clearance, abs=1e-5)


def test_push_interval_and_noise_vector():
    rc = RandomizationConfig()
    steps = task.push_interval_steps(np.array([0.0, 1.0]), rc, 0.02)
    np.testing.assert_array_equal(steps, [round(rc.push_interval_s[0] / 0.02), round(rc.push_interval_s[1] / 0.02)])
    v = task.noise_scale_vector(dataclasses.replace(rc, noise_joint_pos=0.07))
    assert v.shape == (spec.OBS_DIM,)
    assert np.all(v[slice(*spec.OBS_LAYOUT["joint_pos"])] == np.float32(0.07))
    assert np.all(v[slice(*spec.OBS_LAYOUT["command"])] == 0.0)  # commands are not noised


def test_recipes_differ_only_where_documented():
    from train.locomotion import make_config, parse_args
    c3, c2, c1 = (make_config(parse_args(["--out", "unused"] + extra)) for extra in ([], ["--recipe", "2"], ["--recipe", "1"]))
    assert (c3.env.turn_in_place_prob, c3.terrain.crater_wall_deg) == (0.15, 35.0)
    for c in (c2, c1):
        assert (c.env.turn_in_place_prob, c.terrain.crater_wall_deg) == (0.0, 30.0)
    assert dataclasses.replace(c2, env=dataclasses.replace(c2.env, turn_in_place_prob=0.15),
                               terrain=c3.terrain) == c3
    assert c1.env.ground_contact_geoms == ("FL_foot", "FR_foot", "RL_foot", "RR_foot") and c1.reward.feet_clearance == 0.0


def test_reward_override_changes_only_the_named_weight():
    from train.locomotion import make_config, parse_args
    base = make_config(parse_args(["--out", "unused"]))
    c = make_config(parse_args(["--out", "unused", "--reward", "energy=-6e-3", "--reward", "feet_slip=-0.2"]))
    assert (c.reward.energy, c.reward.feet_slip) == (-6e-3, -0.2)
    assert dataclasses.replace(c, reward=base.reward) == base
    c1 = make_config(parse_args(["--out", "unused", "--recipe", "1", "--reward", "feet_clearance=-1.0"]))
    assert c1.reward.feet_clearance == -1.0  # applied after the recipe


def test_env_override_and_stored_config_defaults():
    from train.locomotion import _with_defaults, make_config, parse_args
    from train.config import TrainConfig
    c = make_config(parse_args(["--out", "unused", "--recipe", "2", "--env", "forward_command_prob=0.5"]))
    assert c.env.forward_command_prob == 0.5 and c.env.turn_in_place_prob == 0.0  # after the recipe
    # a checkpoint written before a field existed compares equal to the same recipe with that field at its default
    c2 = make_config(parse_args(["--out", "unused", "--recipe", "2"])).to_dict()
    old = {**c2, "env": {k: v for k, v in c2["env"].items() if k not in ("forward_command_prob", "forward_vx_max")}}
    assert _with_defaults(old, TrainConfig().to_dict()) == c2
    assert _with_defaults(old, TrainConfig().to_dict()) != c.to_dict()


@pytest.mark.parametrize("flag, bad, message", [("--env", "n_substeps=3", "not a float field of EnvConfig"),
                                                ("--env", "forward_command_prob=2", "forward_command_prob=2.0")])
def test_env_override_rejects_bad_input(flag, bad, message, capsys):
    from train.locomotion import parse_args
    with pytest.raises(SystemExit):  # a usage error, the config's own range check included
        parse_args(["--out", "unused", flag, bad])
    assert message in capsys.readouterr().err


def test_terrain_override_changes_only_the_named_fields():
    from train.locomotion import make_config, parse_args
    base = make_config(parse_args(["--out", "unused"]))
    c = make_config(parse_args(["--out", "unused", "--terrain", "crater_wall_deg=40", "--terrain",
                                "column_types=crater, pit,crater"]))
    assert (c.terrain.crater_wall_deg, c.terrain.column_types) == (40.0, ("crater", "pit", "crater"))
    assert dataclasses.replace(c, terrain=base.terrain) == base
    c2 = make_config(parse_args(["--out", "unused", "--recipe", "2", "--terrain", "max_slope_deg=30"]))
    assert (c2.terrain.crater_wall_deg, c2.terrain.max_slope_deg) == (30.0, 30.0)  # after the recipe


@pytest.mark.parametrize("bad, message", [("crater_wall_deg=90", "must be in [0, 90) deg"),
                                          ("max_slope_deg=-1", "must be in [0, 90) deg"),
                                          ("rock_height=-0.1", "rock_height=-0.1: must be finite and >= 0"),
                                          ("levels=3", "'levels' is not a float field of CurriculumTerrainConfig"),
                                          ("column_types=crater,moon", "unknown ['moon']"),
                                          ("column_types=", "empty"), ("crater_wall_deg", "expected NAME=VALUE")])
def test_terrain_override_rejects_bad_input(bad, message, capsys):
    from train.locomotion import parse_args
    with pytest.raises(SystemExit):
        parse_args(["--out", "unused", "--terrain", bad])
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("bad, message", [("energy", "expected NAME=VALUE"), ("energi=-1", "not a float field of RewardConfig"),
                                          ("energy=abc", "not a number"), ("energy=nan", "must be finite")])
def test_reward_override_rejects_bad_input(bad, message, capsys):
    from train.locomotion import parse_args
    with pytest.raises(SystemExit):
        parse_args(["--out", "unused", "--reward", bad])
    assert message in capsys.readouterr().err


def test_penalty_scale_scales_only_the_per_step_penalties():
    from train.config import scale_penalties
    s = scale_penalties(R, 0.25)
    for f in dataclasses.fields(R):
        before, after = getattr(R, f.name), getattr(s, f.name)
        if f.name == "termination" or before >= 0:  # rewards, targets, widths and the one-off fall penalty
            assert after == before, f.name
        else:
            assert after == pytest.approx(0.25 * before), f.name
    assert s.energy == pytest.approx(-5e-4) and s.tracking_lin_vel == R.tracking_lin_vel
    assert scale_penalties(R, 1.0) == R
    # with a quarter of the penalties a flailing step that the full weights clip to 0 keeps a positive reward
    terms = {"tracking_lin_vel": R.tracking_lin_vel * 0.5, "energy": R.energy * 600.0}  # 0.75 - 1.2 < 0
    terms_s = {"tracking_lin_vel": s.tracking_lin_vel * 0.5, "energy": s.energy * 600.0}  # 0.75 - 0.3 > 0
    ok = np.array([True])
    assert task.step_reward({k: np.array([v]) for k, v in terms.items()}, ok, ~ok, R, 0.02)[0] == 0.0
    assert task.step_reward({k: np.array([v]) for k, v in terms_s.items()}, ok, ~ok, R, 0.02)[0] == pytest.approx(0.009)


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.5, float("nan")])
def test_penalty_scale_rejects_values_outside_0_1(bad, capsys):
    from train.config import scale_penalties
    from train.locomotion import parse_args
    with pytest.raises(ValueError, match="must be in"):
        scale_penalties(R, bad)
    with pytest.raises(SystemExit):
        parse_args(["--out", "unused", "--penalty-scale", str(bad)])
    assert f"penalty scale {bad}" in capsys.readouterr().err


def test_penalty_scale_cli_applies_before_reward_overrides():
    from train.locomotion import make_config, parse_args
    c = make_config(parse_args(["--out", "unused", "--recipe", "2", "--penalty-scale", "0.25",
                                "--reward", "energy=-1e-3"]))
    assert c.reward.energy == -1e-3  # the explicit override wins
    assert c.reward.base_height == pytest.approx(-2.5) and c.reward.termination == R.termination
    from train.config import PENALTY_WARMUP_SCALE, scale_penalties
    bare = make_config(parse_args(["--out", "unused", "--recipe", "2", "--penalty-scale"]))  # the named default
    assert bare.reward == scale_penalties(R, PENALTY_WARMUP_SCALE) and PENALTY_WARMUP_SCALE == 0.25


def _quat_axis(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


def test_quat_rotate_undoes_quat_rotate_inverse():
    q = _quat_axis([1.0, 2.0, -0.5], 0.7)
    v = np.array([[0.3, -1.0, 2.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(spec.quat_rotate_inverse(q, spec.quat_rotate(q, v)), v, atol=1e-12)
    # a quarter turn about z takes x to y
    np.testing.assert_allclose(spec.quat_rotate(_quat_axis([0, 0, 1], np.pi / 2), np.array([1.0, 0, 0])), [0, 1, 0],
                               atol=1e-12)


@pytest.fixture(scope="module")
def go2_probes():
    from scout_env.scene import build_model
    return task.body_probes(build_model(None, "moon"))


def test_body_probes_grid_the_trunk_box_faces_and_ring_the_head_sphere(go2_probes):
    points, offsets, drops = go2_probes
    assert points.shape == (71, 3) and offsets.shape == (71, 2) and drops.shape == (71,)
    box = points[:54]  # 9 x 3 on the top and the bottom face
    np.testing.assert_allclose(np.abs(box[:, 2]), 0.057, atol=1e-6)
    assert np.all(np.abs(box[:, 0]) <= 0.1881 + 1e-6) and np.all(np.abs(box[:, 1]) <= 0.04675 + 1e-6)
    corners = {tuple(np.round(np.abs(q).astype(float), 5).tolist()) for q in box
               if abs(abs(q[0]) - 0.1881) < 1e-6 and abs(q[1]) > 0.04}
    assert corners == {(0.1881, 0.04675, 0.057)} and np.sum(np.all(np.abs(box[:, :2]) < 1e-6, axis=1)) == 2
    np.testing.assert_allclose(offsets[:54], 0.0) and np.testing.assert_allclose(drops[:54], 0.0)
    # the head: its centre 17 times; ground samples under it and on rings of 0.6 r and r (r = 0.05), where the
    # sphere's surface is sqrt(r^2 - rho^2) under the centre
    np.testing.assert_allclose(points[54:], np.tile([0.285, 0.0, 0.0], (17, 1)), atol=1e-6)
    rho = np.hypot(*offsets[54:].T)
    np.testing.assert_allclose(np.sort(rho), [0.0] + [0.03] * 8 + [0.05] * 8, atol=1e-6)
    np.testing.assert_allclose(drops[54:], np.sqrt(np.maximum(0.05 ** 2 - rho ** 2, 0.0)), atol=1e-6)


@pytest.mark.parametrize("xp", [np, jnp])
def test_body_clearance_on_analytic_poses(go2_probes, xp):
    probes = go2_probes
    flat = lambda x, y: 0.0 * x  # noqa: E731
    h = 0.30
    level = np.array([0.0, 0.0, h, *_quat_axis([0, 0, 1], 0.3)])
    # level: the trunk's underside (half-height 0.057) is lower than the head sphere's (radius 0.05)
    assert float(task.body_clearance(xp.asarray(level), probes, flat, xp)) == pytest.approx(h - 0.057, abs=1e-6)
    # rolled by phi: the lowest corner drops by 0.04675 sin phi + 0.057 cos phi
    phi = np.deg2rad(30.0)
    rolled = np.array([0.0, 0.0, h, *_quat_axis([1, 0, 0], phi)])
    want = h - (0.04675 * np.sin(phi) + 0.057 * np.cos(phi))
    assert float(task.body_clearance(xp.asarray(rolled), probes, flat, xp)) == pytest.approx(want, abs=1e-6)
    # pitched nose down by theta: the head (0.285 m ahead) goes lowest
    th = np.deg2rad(40.0)
    pitched = np.array([0.0, 0.0, h, *_quat_axis([0, 1, 0], th)])
    head = h - 0.285 * np.sin(th) - 0.05
    corner = h - 0.1881 * np.sin(th) - 0.057 * np.cos(th)
    got = float(task.body_clearance(xp.asarray(pitched), probes, flat, xp))
    assert got == pytest.approx(min(head, corner), abs=1e-6) and head < corner
    # a rock (a step 0.2 m high from x = 0.1 m on) under the level trunk's front: the front corners' clearance
    step = lambda x, y: xp.where(x > 0.1, 0.2, 0.0)  # noqa: E731
    assert float(task.body_clearance(xp.asarray(level), probes, step, xp)) == pytest.approx(h - 0.057 - 0.2, abs=1e-6)
    # a 0.1 m-wide rock under the middle of the level trunk, where no corner is: the face grid sees it
    bump = lambda x, y: xp.where(xp.abs(x) < 0.05, 0.2, 0.0)  # noqa: E731
    assert float(task.body_clearance(xp.asarray(level), probes, bump, xp)) == pytest.approx(h - 0.057 - 0.2, abs=1e-6)
    # a wall rising beside the head, 0.05 m (one radius) to its left, up to the head centre's height: it touches
    # the sphere's side although the ground under the sphere's lowest point is flat
    nose = np.array([0.0, 0.0, h, 1.0, 0.0, 0.0, 0.0])  # yaw 0: the head centre at (0.285, 0, h)
    wall = lambda x, y: xp.where(y > 0.05 - 1e-6, h, 0.0)  # noqa: E731
    got = float(task.body_clearance(xp.asarray(nose), probes, wall, xp))
    assert got == pytest.approx(0.0, abs=1e-6)  # the ring sample at rho = r meets the wall at the centre's height
    # batched: (n, nq) -> (n,)
    both = xp.asarray(np.stack([np.r_[level, np.zeros(12)], np.r_[rolled, np.zeros(12)]]))
    assert task.body_clearance(both, probes, flat, xp).shape == (2,)


def test_body_fall_clearance_ends_episodes_only_when_set():
    grav = np.array([[0.0, 0.0, -1.0]] * 2)
    ok = np.array([True, True])
    base_h = np.array([0.3, 0.3])
    clearance = np.array([0.2, -0.01])
    assert not task.has_fallen(grav, base_h, ok, E, np).any()  # off by default: no clearance needed
    on = dataclasses.replace(E, body_fall_clearance=0.0)
    np.testing.assert_array_equal(task.has_fallen(grav, base_h, ok, on, np, clearance), [False, True])
    with pytest.raises(ValueError, match="needs the body clearance"):
        task.has_fallen(grav, base_h, ok, on, np)


@pytest.mark.parametrize("bad", [0.5, -0.2, float("nan"), "0"])
def test_body_fall_clearance_must_be_none_or_a_small_clearance(bad):
    with pytest.raises(ValueError, match=f"body_fall_clearance={bad!r}"):
        EnvConfig(body_fall_clearance=bad)


def test_env_override_of_an_optional_field_takes_none():
    from train.locomotion import make_config, parse_args
    c = make_config(parse_args(["--out", "unused", "--env", "body_fall_clearance=0.01"]))
    assert c.env.body_fall_clearance == 0.01
    c = make_config(parse_args(["--out", "unused", "--env", "body_fall_clearance=0.01", "--env",
                                "body_fall_clearance=None"]))
    assert c.env.body_fall_clearance is None


def test_body_clearance_agrees_with_cpu_mujocos_trunk_and_head_contacts():
    """The training termination's probes against ScoutLocomotion-v0's fall test (trunk / head touching the
    hfield): the base swept level (two headings) over a 0.25 m rock with the trunk's underside 0.12 m up, and past
    it with the rock 0.12 m to the side; wherever the probes read a clear margin either way, MuJoCo agrees."""
    import mujoco
    from eval.tracking import rock_terrain
    from scout_env.envs.locomotion import fall_geom_ids, fall_reason
    from scout_env.scene import build_model
    checked = {True: 0, False: 0}
    for rock_y, yaws in ((0.0, (0.0, 0.7)), (0.12, (0.0,))):
        terrain = rock_terrain(0.25, 0.3, x=0.0, y=rock_y)
        m = build_model(terrain, "moon")
        d = mujoco.MjData(m)
        probes, geoms = task.body_probes(m), fall_geom_ids(m)
        for yaw in yaws:
            for x in np.arange(-0.6, 0.6, 0.02):
                mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
                d.qpos[:7] = [x, 0.0, 0.12 + 0.057, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
                d.qpos[7:] = [0.0, 1.4, -2.6] * 4  # legs tucked up: only the body can touch
                mujoco.mj_forward(m, d)
                c = float(task.body_clearance(d.qpos[:7].copy(), probes, terrain.height_at, np))
                if abs(c) < 0.01:  # within the probes' sampling of the surfaces: either answer is fair
                    continue
                touching = fall_reason(m, d, geoms) == "body contact"
                assert touching == (c < 0), (rock_y, yaw, round(x, 2), c)
                checked[touching] += 1
    assert checked[True] >= 20 and checked[False] >= 50, checked
