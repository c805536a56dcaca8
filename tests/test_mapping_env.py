"""TerrainMapper fed by the real ScoutLocomotion-v0 info stream (standing robot, lunar DEM)."""

import numpy as np

from scout_env.envs.locomotion import ScoutLocomotionEnv
from scout_env.mapping import TerrainMapper
from scout_env.terrain import TerrainConfig, generate_terrain


def test_mapper_on_env_info_stream():
    terrain = generate_terrain(0, TerrainConfig(size=20.0))
    env = ScoutLocomotionEnv(terrain=terrain, controller="stance")
    env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0)})
    mapper = TerrainMapper(extent=(-10.0, 10.0, -10.0, 10.0))
    frames, steps = [], []
    for k in range(1, 51):
        _, _, term, trunc, info = env.step(np.zeros(3, np.float32))
        assert not (term or trunc)
        step, upd = mapper.update_from_info(info, env.config.control_dt)
        steps.append(step)
        if upd is not None:
            frames.append(k)
            st = upd.elevation
            assert st.n_nonfinite + st.n_off_map + st.n_outliers + st.n_new + st.n_fused == st.n_points
    every = round(1.0 / (env.config.depth.rate_hz * env.config.control_dt))  # depth frames at rate_hz, not 50 Hz
    assert every > 1 and frames == list(range(every, 51, every))
    g = mapper.global_map
    xs, ys = g.cell_centers()
    X, Y = np.meshgrid(xs, ys)
    obs = g.observed
    assert obs.sum() > 500
    err = g["elevation"][obs] - terrain.height_at(X[obs], Y[obs])
    assert np.median(np.abs(err)) < 0.01 and np.percentile(np.abs(err), 95) < 0.05
    # standing still on four feet: no slip, GIA through the polygon well inside
    last = steps[-1]
    assert last.n_support == 4 and last.slip_ratio == 0.0 and last.margin > 0.1 and last.t_p > 0.9
    assert np.isfinite(g["traversability_proprio"]).sum() >= 5  # base cell + four foot cells
    known = np.isfinite(g["traversability_geometric"])
    np.testing.assert_array_equal(np.isfinite(g["cost_nav"]), known)


def test_pose_drift_and_noise_of_the_registration_pose():
    """Ablation 3c's pose error: drift = drift_per_m x distance walked, in one horizontal direction, in the pose
    estimate (the true pose plus the drift); white noise of std_m on every depth frame's registration."""
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.wrappers import PoseEstimateWrapper, PoseNoiseConfig

    terrain = generate_terrain(0, TerrainConfig(size=20.0))
    env = PoseEstimateWrapper(KinematicScoutTestDouble(terrain), PoseNoiseConfig(std_m=0.0, drift_per_m=0.1))
    _, info = env.reset(seed=0, options={"pose": (-3.0, 0.0, 0.0)})
    np.testing.assert_array_equal(info["pose_error"], 0.0)
    walked, errors = 0.0, []
    for _ in range(100):
        _, _, _, _, info = env.step(np.array([0.5, 0.0, 0.2]))
        walked += info["distance_m"]
        err = info["pose_error"]
        assert abs(np.linalg.norm(err) - 0.1 * walked) < 1e-12
        assert err[2] == 0.0
        np.testing.assert_allclose(info["pose_estimate"][0], info["base_pos"] + err, atol=1e-15)
        errors.append(err / np.linalg.norm(err))
    assert walked > 0.8  # 100 steps at 0.5 m/s
    np.testing.assert_allclose(np.array(errors) - errors[0], 0.0, atol=1e-12)  # one fixed direction
    env = PoseEstimateWrapper(KinematicScoutTestDouble(terrain), PoseNoiseConfig(std_m=0.02, drift_per_m=0.0))
    env.reset(seed=1, options={"pose": (-3.0, 0.0, 0.0)})
    infos = [env.step(np.array([0.2, 0.0, 0.5]))[4] for _ in range(20000)]  # circles: stays on the terrain
    # the white noise is each depth frame's registration jitter: drawn on sensor frames only, never in the
    # state estimate (navigation and the stance feet of eqs. 5-6 see the drift alone)
    assert all(not i["pose_error"].any() for i in infos)
    assert all(("frame_pose_noise" in i) == i["sensor_frame"] for i in infos)
    e = np.array([i["frame_pose_noise"] for i in infos if i["sensor_frame"]])
    n = len(e)
    assert n == 2000  # 5 Hz frames of 50 Hz steps
    bound = 0.02 * 4 / np.sqrt(2 * n)  # 4 sigma of a sample std
    np.testing.assert_allclose(e.std(axis=0), 0.02, atol=bound)
    np.testing.assert_allclose(e.mean(axis=0), 0.0, atol=4 * 0.02 / np.sqrt(n))


def test_depth_points_are_registered_with_the_pose_estimate_not_the_true_pose(monkeypatch):
    """Ablation 3c's mechanism: with a constant registration error e, the map holds the terrain shifted by e
    (elevation at p + e_xy = DEM(p) + e_z)."""
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.wrappers import PoseEstimateWrapper, mapping_stack

    err = np.array([0.3, -0.2, 0.05])
    real = PoseEstimateWrapper._estimate

    def wrapped(self, info):
        info = real(self, info)  # no noise configured: the true pose and its rotation
        info["pose_estimate"] = (info["base_pos"] + err, info["pose_estimate"][1])
        info["pose_error"] = err.copy()
        return info

    monkeypatch.setattr(PoseEstimateWrapper, "_estimate", wrapped)
    terrain = generate_terrain(0, TerrainConfig(size=20.0))
    env = mapping_stack(KinematicScoutTestDouble(terrain))
    env.reset(seed=0, options={"pose": (-3.0, 0.0, 0.0)})
    for _ in range(50):
        env.step(np.array([0.3, 0.0, 0.0]))
    g = env.get_wrapper_attr("global_map")
    xs, ys = g.cell_centers()
    X, Y = np.meshgrid(xs, ys)
    obs = g.observed
    assert obs.sum() > 500
    shifted = g["elevation"][obs] - (terrain.height_at(X[obs] - err[0], Y[obs] - err[1]) + err[2])
    unshifted = g["elevation"][obs] - terrain.height_at(X[obs], Y[obs])
    assert np.median(np.abs(shifted)) < 0.01 < np.median(np.abs(unshifted))
