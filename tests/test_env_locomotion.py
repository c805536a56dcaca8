"""ScoutLocomotion-v0: Gymnasium API, command validation, standing under the stance controller."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import scout_env  # noqa: F401  (registers the envs)
from scout_env.envs.locomotion import COMMAND_HIGH, COMMAND_LOW, OBS_LAYOUT, ScoutLocomotionEnv, check_command
from scout_env.terrain import TerrainConfig, generate_terrain

SMALL = TerrainConfig(size=16.0)


@pytest.fixture(scope="module")
def terrain():
    return generate_terrain(11, SMALL)


def test_env_checker(terrain):
    env = ScoutLocomotionEnv(terrain=terrain, controller="stance")
    check_env(env, skip_render_check=True)


def test_make_vec_two_envs():
    envs = gym.make_vec("scout_env/ScoutLocomotion-v0", num_envs=2, vectorization_mode="sync",
                        controller="stance", terrain_config=SMALL)
    obs, info = envs.reset(seed=[0, 1])
    assert obs.shape == (2, 52)
    for _ in range(3):
        obs, r, term, trunc, info = envs.step(np.zeros((2, 3), np.float32))
    assert obs.shape == (2, 52) and r.shape == (2,) and not term.any()
    envs.close()


@pytest.mark.parametrize("bad,msg", [([np.nan, 0, 0], "NaN"), ([1.5, 0, 0], "vx"), ([0, 0, -2.0], "wz"),
                                     ([0, 0], "expected shape")])
def test_bad_command_names_value_and_limits(terrain, bad, msg):
    with pytest.raises(ValueError, match=msg):
        check_command(bad)
    env = ScoutLocomotionEnv(terrain=terrain, controller="stance")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=msg):
        env.step(np.array(bad, dtype=np.float64))


def test_limits_are_the_policy_limits():
    import json
    from scout_env.locomotion.policy import POLICY_DIR
    np.testing.assert_allclose(COMMAND_LOW, [-0.6, -0.4, -1.0])  # issue #3's command box
    np.testing.assert_allclose(COMMAND_HIGH, [0.8, 0.4, 1.0])
    for card in ("go2_moon.json", "go2_earth.json"):  # what the shipped policies were trained on
        c = json.loads((POLICY_DIR / card).read_text())
        np.testing.assert_array_equal(np.float32(c["command_low"]), COMMAND_LOW)
        np.testing.assert_array_equal(np.float32(c["command_high"]), COMMAND_HIGH)


def test_stance_controller_stands_five_seconds_on_the_moon(terrain):
    env = ScoutLocomotionEnv(terrain=terrain, controller="stance")
    obs, info = env.reset(seed=3)
    assert info["controller"] == "stance"
    for k in range(250):   # 5 s at 50 Hz
        obs, r, term, trunc, info = env.step(np.zeros(3, np.float32))
        assert not term
        if k == 49:
            x1 = info["base_pos"].copy()   # after 1 s of settling from the spawn drop
    assert np.linalg.norm(info["base_pos"][:2] - x1[:2]) < 0.02          # the stance hold does not walk
    clearance = info["base_pos"][2] - terrain.height_at(info["base_pos"][:1], info["base_pos"][1:2])[0]
    assert 0.18 < clearance < 0.35
    assert info["foot_contact"].sum() >= 3   # uneven ground may leave one foot unloaded
    # the feet carry the robot: total vertical ground reaction = m g_moon
    assert info["foot_force"][:, 2].sum() == pytest.approx(info["mass"] * 1.62, rel=0.05)
    lo, hi = OBS_LAYOUT["projected_gravity"]
    assert obs[lo + 2] < -0.9


def test_reset_places_robot_at_given_pose_and_rejects_off_terrain(terrain):
    env = ScoutLocomotionEnv(terrain=terrain, controller="stance")
    _, info = env.reset(seed=0, options={"pose": (1.0, -2.0, 0.5)})
    np.testing.assert_allclose(info["base_pos"][:2], [1.0, -2.0])
    assert info["base_yaw"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="outside the terrain"):
        env.reset(options={"pose": (100.0, 0.0, 0.0)})


def test_depth_points_on_sensor_frames_lie_on_the_terrain(terrain):
    env = ScoutLocomotionEnv(terrain=terrain, controller="stance", sensor_noise=False)
    _, info = env.reset(seed=1)
    pts_b = info["points_body"].astype(np.float64)
    assert pts_b.shape == (env.depth.config.n_rays, 3)        # fixed shape: rays without a return are NaN
    pts_b = pts_b[np.isfinite(pts_b).all(axis=1)]
    R = env.data.xmat[1].reshape(3, 3)
    pts_w = pts_b @ R.T + env.data.xpos[1]
    assert len(pts_w) > 500
    assert np.abs(pts_w[:, 2] - terrain.height_at(pts_w[:, 0], pts_w[:, 1])).max() < 2e-3


def test_fall_is_trunk_on_the_ground_or_tilt_not_low_clearance_and_info_says_which():
    from scout_env.terrain import flat_terrain
    env = ScoutLocomotionEnv(terrain=flat_terrain(size=8.0), controller="stance")
    env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0)})
    # crouched: base 0.10 m over the ground (below session 1's 0.12 m clearance test), trunk still free
    env.data.qpos[2] = 0.057 + 0.045
    env.data.qpos[7:] = np.tile([0.0, 1.4, -2.7], 4)
    env.data.qvel[:] = 0.0
    _, _, term, _, _ = env.step(np.zeros(3, np.float32))
    assert not term
    # belly on the ground: the trunk box (half height 0.057 m) touches the terrain
    env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0)})
    env.data.qpos[2] = 0.05
    _, _, term, _, info = env.step(np.zeros(3, np.float32))
    assert term and info["fallen"] and info["fall_reason"] == "body contact"
    # tipped over by 70 deg about x, high above the ground: the tilt test fires
    env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0)})
    a = np.deg2rad(70.0)
    env.data.qpos[2] = 1.0
    env.data.qpos[3:7] = [np.cos(a / 2), np.sin(a / 2), 0.0, 0.0]
    _, _, term, _, info = env.step(np.zeros(3, np.float32))
    assert term and info["fall_reason"] == "tilt"
    # beyond the DEM's edge (8 m square centred on 0): terminated, said why
    env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0)})
    env.data.qpos[0] = 4.5
    _, _, term, _, info = env.step(np.zeros(3, np.float32))
    assert term and info["fall_reason"] == "off terrain"
    _, info = env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0)})
    assert not info["fallen"] and info["fall_reason"] is None


@pytest.mark.parametrize("options, msg", [({"pose": np.array([1.0, 2.0])}, "three finite numbers"),
                                          ({"pose": (0.0, 0.0, float("nan"))}, "three finite numbers"),
                                          ({"pose": "abc"}, "three finite numbers"),
                                          ({"poze": (0.0, 0.0, 0.0)}, "not understood")])
def test_reset_rejects_bad_options(terrain, options, msg):
    env = ScoutLocomotionEnv(terrain=terrain, controller="stance")
    with pytest.raises(ValueError, match=msg):
        env.reset(options=options)
    _, info = env.reset(options={"pose": np.array([1.0, -2.0, 0.5])})  # an array pose is fine
    np.testing.assert_allclose(info["base_pos"][:2], [1.0, -2.0])


@pytest.mark.parametrize("kw, msg", [(dict(fall_tilt_deg=float("nan")), "fall_tilt_deg=nan"),
                                     (dict(fall_tilt_deg=-5.0), "fall_tilt_deg=-5.0"),
                                     (dict(control_dt=0.0), "control_dt=0.0"),
                                     (dict(spawn_clearance=-0.1), "spawn_clearance")])
def test_locomotion_config_rejects_bad_values(kw, msg):
    from scout_env.envs.locomotion import LocomotionConfig
    with pytest.raises(ValueError, match=msg):
        LocomotionConfig(**kw)


def test_depth_rate_must_divide_the_control_rate_and_policy_rate_must_match():
    from scout_env.envs.locomotion import LocomotionConfig
    from scout_env.sensors import DepthSensorConfig
    with pytest.raises(ValueError, match="rate_hz=1000"):
        LocomotionConfig(depth=DepthSensorConfig(rate_hz=1000.0))
    with pytest.raises(ValueError, match="rate_hz=7.0"):
        LocomotionConfig(depth=DepthSensorConfig(rate_hz=7.0))
    assert LocomotionConfig(depth=DepthSensorConfig(rate_hz=10.0)).depth.rate_hz == 10.0
    with pytest.raises(ValueError, match="noise_sigma0=nan"):
        DepthSensorConfig(noise_sigma0=float("nan"))
    with pytest.raises(ValueError, match="trained at control_dt=0.02"):
        ScoutLocomotionEnv(terrain=generate_terrain(11, SMALL), config=LocomotionConfig(control_dt=0.04))


def test_command_must_have_shape_three():
    for bad in ([[0.1, 0.0, 0.0]], np.zeros((3, 1))):
        with pytest.raises(ValueError, match="expected shape \\(3,\\)"):
            check_command(bad)
    with pytest.raises(ValueError, match=r"vx in \[-0.6, 0.8\]"):  # limits printed without float32 digits
        check_command([2.0, 0.0, 0.0])
    for bad in ("abc", {"vx": 0.5}, ["0.5", "0", "0"], [0.5, None, 0.0]):  # not silently converted either
        with pytest.raises(ValueError, match=r"expected three numbers \(vx, vy, wz\)"):
            check_command(bad)


def test_env_reward_yaw_rate_is_the_world_frame_one_as_in_training(terrain):
    import mujoco

    from scout_env.locomotion import spec
    env = ScoutLocomotionEnv(terrain=terrain, controller="stance")
    env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0)})
    m, d = env.model, env.data
    pitch = np.deg2rad(25.0)
    d.qpos[3:7] = [np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0]
    d.qvel[:] = 0.0
    d.qvel[3:6] = [0.0, 0.0, 1.0]  # free-joint angular velocity: body frame
    mujoco.mj_kinematics(m, d)
    wz_world = float(spec.tracking_velocity(d.qpos[None, :19].astype(np.float64), d.qvel[None, :18])[0, 2])
    assert wz_world == pytest.approx(np.cos(pitch))
    env.unwrapped._command = np.array([0.0, 0.0, wz_world])
    assert env._reward() == pytest.approx(1.5)  # both kernels at their maximum: 1 + 0.5


def test_locomotion_config_names_the_field_for_non_numbers():
    from scout_env.envs.locomotion import LocomotionConfig
    with pytest.raises(ValueError, match="fall_tilt_deg='60'"):
        LocomotionConfig(fall_tilt_deg="60")
    with pytest.raises(ValueError, match="control_dt=0.03"):
        LocomotionConfig(control_dt=0.03)  # 5 Hz depth is not every k-th step of 0.03 s


def test_env_arguments_of_the_wrong_type_name_the_argument(terrain):
    from scout_env.envs.locomotion import LocomotionConfig
    for kw, msg in ((dict(sensor_noise="no"), "sensor_noise='no': must be True or False"),
                    (dict(gravity=None), "gravity=None: expected one of"),
                    (dict(terrain="flat"), "terrain='flat': must be a scout_env.terrain.Terrain"),
                    (dict(terrain_config={"size": 30}), "terrain_config=.*TerrainConfig"),
                    (dict(config={"control_dt": 0.02}), "config=.*must be a LocomotionConfig")):
        kw = {"terrain": terrain, **kw} if "terrain" not in kw and "terrain_config" not in kw else kw
        with pytest.raises(ValueError, match=msg):
            ScoutLocomotionEnv(controller="stance", **kw)
    with pytest.raises(ValueError, match=r"fall_contact_geoms='trunk': must be a tuple of geom names"):
        LocomotionConfig(fall_contact_geoms="trunk")


def test_a_policy_of_the_other_gravity_warns_and_ignored_terrain_arguments_raise(terrain):
    from scout_env.locomotion.policy import load_policy
    with pytest.warns(UserWarning, match="trained for gravity='moon'.*9.81"):
        ScoutLocomotionEnv(terrain=terrain, gravity="earth", controller=load_policy(gravity="moon"))
    with pytest.raises(ValueError, match="terrain_seed=5"):
        ScoutLocomotionEnv(terrain=terrain, terrain_seed=5, controller="stance")


def test_energy_read_out_is_eq6_integrand_replayed_from_joint_space_forces(terrain):
    """info["energy_abs_J"] (what the mission's CoT sums) = sum_k sum_j |tau_j qdot_j| dt over the physics
    steps of one control step, replayed here from a copy of the state with MuJoCo's joint-space actuator
    forces (qfrc_actuator), not the env's actuator_force read-out: an actuator-joint mix-up fails it."""
    import mujoco
    env = ScoutLocomotionEnv(terrain=terrain)  # the shipped policy, full physics
    env.reset(seed=4)
    m, d = env.model, env.data
    replay = mujoco.MjData(m)
    total_env = 0.0
    for k in range(60):
        cmd = np.array([0.5, 0.0, 0.3 if k > 30 else 0.0], np.float32)
        mujoco.mj_copyData(replay, m, d)
        _, _, term, _, info = env.step(cmd)
        assert not term
        replay.ctrl[:] = d.ctrl  # the policy's targets of this step, held over its physics steps
        e = 0.0
        for _ in range(env.n_substeps):
            mujoco.mj_step(m, replay)
            e += float(np.abs(replay.qfrc_actuator[6:] * replay.qvel[6:]).sum()) * m.opt.timestep
        np.testing.assert_allclose(replay.qpos, d.qpos, atol=1e-12)  # the same trajectory, replayed
        assert info["energy_abs_J"] == pytest.approx(e, rel=1e-9, abs=1e-12)
        total_env += info["energy_abs_J"]
    assert total_env > 1.0  # 1.2 s of walking costs energy (both zero would pass the per-step check)
