"""Gyro-bias estimation from yaw matches against ground of known age (scout_env.mapping.heading_bias)."""
import dataclasses
import math

import numpy as np
import pytest

from scout_env.mapping.heading_bias import GyroBiasEstimator, bias_observation, bias_posterior, lever_weighted_mean


def test_a_match_against_aged_ground_measures_the_bias_whatever_the_corrections_were():
    """e(t) = e0 + b t + A(t) with arbitrary corrections A; ground mapped at times t_i under corrections A_i holds
    their mean error; the match r = map error - e(t) then gives y / dt = b exactly."""
    rng = np.random.default_rng(1)
    b, e0 = 8.7e-4, 0.02
    t_i = np.sort(rng.uniform(0.0, 300.0, 40))
    a_i = rng.normal(0.0, 0.05, 40)  # registration's matches and the bias compensation, as they happened
    t, a_now = 420.0, -0.13
    map_error = np.mean(e0 + b * t_i + a_i)
    r = map_error - (e0 + b * t + a_now)
    y, dt = bias_observation(r, a_now, float(np.mean(a_i)), t, float(np.mean(t_i)))
    assert dt == pytest.approx(t - np.mean(t_i)) and y / dt == pytest.approx(b, rel=1e-12)


def test_the_posterior_is_the_prior_alone_without_data_and_least_squares_with_much():
    assert bias_posterior([], [], [], prior_std=1e-3) == pytest.approx((0.0, 1e-3))
    rng = np.random.default_rng(2)
    dt = rng.uniform(5.0, 200.0, 200)
    b, sigma = -5e-4, np.full(200, 0.01)
    y = b * dt + rng.normal(0.0, 0.01, 200)
    mean, std = bias_posterior(dt, y, sigma, prior_std=1.0)  # a flat prior: weighted least squares
    assert mean == pytest.approx(np.sum(dt * y) / np.sum(dt * dt), rel=1e-9)
    assert std == pytest.approx(0.01 / math.sqrt(np.sum(dt * dt)), rel=1e-6)
    assert abs(mean - b) < 4 * std
    # a tight prior pulls toward 0 by the ratio of the prior's information to the total
    mean_tight, _ = bias_posterior(dt, y, sigma, prior_std=1e-5)
    info_data = np.sum(dt * dt) / 0.01 ** 2
    assert mean_tight == pytest.approx(mean * info_data / (info_data + 1e10), rel=1e-9)


def test_the_running_estimate_equals_the_batch_posterior_and_its_gate_drops_an_outlier():
    rng = np.random.default_rng(3)
    dt = rng.uniform(5.0, 100.0, 50)
    y = 3e-4 * dt + rng.normal(0.0, 0.005, 50)
    est = GyroBiasEstimator(prior_std=1e-3, gate=1e9)  # no gate
    for yi, di in zip(y, dt):
        assert est.update(float(yi), float(di), 0.005)
    mean, std = bias_posterior(dt, y, np.full(50, 0.005), prior_std=1e-3)
    assert (est.mean, est.std, est.used, est.rejected) == (pytest.approx(mean, rel=1e-12), pytest.approx(std), 50, 0)
    gated = dataclasses.replace(est, gate=3.0)
    before = (gated.mean, gated.info)
    assert not gated.update(0.5, 50.0, 0.005)  # a wrong-basin match: 0.5 rad where ~0.015 is predicted
    assert (gated.mean, gated.info, gated.rejected) == (*before, 1)
    assert gated.update(3e-4 * 50.0, 50.0, 0.005)


@pytest.mark.parametrize("kw, message", [({"prior_std": 0.0}, "prior_std=0.0"),
                                         ({"prior_std": 1e-3, "gate": 0.0}, "gate=0.0")])
def test_bad_estimator_settings_name_the_value(kw, message):
    with pytest.raises(ValueError, match=message):
        GyroBiasEstimator(**kw)
    with pytest.raises(ValueError, match="sigma=0.0"):
        GyroBiasEstimator(prior_std=1e-3).update(0.1, 10.0, 0.0)


def test_lever_weighted_mean():
    xy = np.array([[1.0, 0.0], [0.0, 2.0], [0.0, 0.0], [3.0, 0.0]])
    v = np.array([10.0, 20.0, 99.0, np.nan])  # the point at the centre has no lever, the NaN no value
    assert lever_weighted_mean(v, xy, (0.0, 0.0)) == pytest.approx((1 * 10 + 4 * 20) / 5)
    assert math.isnan(lever_weighted_mean(v[2:], xy[2:], (0.0, 0.0)))


def _kinematic_heading(reg, bias_rad_per_s, steps, blind_from=None):
    """The kinematic test double circling (r = 3 m, 0.5 m/s) under a gyro bias; from step `blind_from` on no frame
    is matched (a min_points no frame reaches), so the heading runs on the gyro alone. Heading errors per step."""
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.config import MappingConfig
    from scout_env.mapping.wrappers import ElevationMappingWrapper, PoseNoiseConfig, mapping_stack, yaw_error_of
    from scout_env.terrain import TerrainConfig, generate_terrain

    env = mapping_stack(KinematicScoutTestDouble(generate_terrain(0, TerrainConfig(size=20.0))),
                        MappingConfig(registration=reg), PoseNoiseConfig(yaw_drift_rad_per_s=bias_rad_per_s))
    env.reset(seed=0, options={"pose": (-3.0, 0.0, 0.0)})
    mapping = env
    while not isinstance(mapping, ElevationMappingWrapper):
        mapping = mapping.env
    errors, infos = [], []
    for k in range(steps):
        if k == blind_from:
            mapping.mapping_config = dataclasses.replace(mapping.mapping_config, registration=dataclasses.replace(
                reg, min_points=10 ** 9))
        info = env.step(np.array([0.5, 0.0, 0.5 / 3.0]))[4]
        errors.append(yaw_error_of(info))
        infos.append(info)
    return np.array(errors), infos, env


def test_a_learnt_gyro_bias_holds_the_heading_where_the_matches_stop():
    """6 deg/min, circling over the same ground for 60 s: the estimate learns the simulated bias (its random sign
    too) once the circle comes round to ground mapped ~40 s before; then, with no frame matched for 20 s, the yaw
    fit alone lets the heading run at the bias while the learnt bias holds it."""
    from scout_env.mapping.config import RegistrationConfig

    bias, steps, blind = math.radians(6.0) / 60.0, 4000, 3000
    yaw_only = RegistrationConfig(enabled=True, estimate_yaw=True)
    with_bias = dataclasses.replace(yaw_only, estimate_gyro_bias=True)
    err_yaw, _, _ = _kinematic_heading(yaw_only, bias, steps, blind)
    err_bias, infos, env = _kinematic_heading(with_bias, bias, steps, blind)
    signed = math.copysign(1.0, err_yaw[-1] - err_yaw[blind])  # the drawn sign: blind, the yaw fit runs at the bias
    est, std = infos[blind - 1]["gyro_bias"]
    assert abs(est - signed * bias) < 0.2 * bias and std < 0.25 * bias  # measured: 13 % off at a std of 16 %
    assert abs(est - signed * bias) < 3.0 * std  # the std describes the error
    run_yaw = abs(err_yaw[-1] - err_yaw[blind])    # 20 s x 0.1 deg/s = 2 deg
    run_bias = abs(err_bias[-1] - err_bias[blind])
    assert run_yaw == pytest.approx(bias * 20.0, rel=0.05) and run_bias < 0.25 * run_yaw
    stats, trace = env.get_wrapper_attr("registration_stats"), env.get_wrapper_attr("registration_trace")
    assert stats["gyro_bias_rad_per_s"] == trace["gyro_bias_rad_per_s"][-1] == infos[-1]["gyro_bias"][0]
    assert stats["gyro_bias_matches_used"] > 50
    assert np.nanmax(trace["map_age_s"]) > 20.0  # the circle's second lap sees ground mapped a lap before
    assert infos[0]["gyro_bias"] == (0.0, with_bias.gyro_bias_prior_std_rad_per_s)  # the prior before any match


def test_gyro_bias_settings_are_checked():
    from scout_env.mapping.config import RegistrationConfig
    from scout_env.mission import MissionConfig

    with pytest.raises(ValueError, match="estimate_gyro_bias=True needs estimate_yaw=True"):
        RegistrationConfig(enabled=True, estimate_gyro_bias=True)
    with pytest.raises(ValueError, match="gyro_bias_prior_std_rad_per_s=0.0"):
        RegistrationConfig(gyro_bias_prior_std_rad_per_s=0.0)
    with pytest.raises(ValueError, match="pose_registration_gyro_bias=True needs pose_registration_yaw=True"):
        MissionConfig(pose_registration=True, pose_registration_gyro_bias=True)
    with pytest.raises(ValueError, match="pose_registration_gyro_bias_blended=True needs pose_registration_gyro_bias"):
        MissionConfig(pose_registration=True, pose_registration_yaw=True, pose_registration_gyro_bias_blended=True)
    with pytest.raises(ValueError, match="pose_heading_fix_period_s=10.0"):
        MissionConfig(pose_registration=True, pose_registration_yaw=True, pose_registration_gyro_bias=True,
                      pose_heading_fix_period_s=10.0)


def test_a_heading_fix_under_gyro_bias_estimation_is_an_error_naming_both():
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.config import MappingConfig, RegistrationConfig
    from scout_env.mapping.wrappers import PoseNoiseConfig, mapping_stack
    from scout_env.terrain import TerrainConfig, generate_terrain

    reg = RegistrationConfig(enabled=True, estimate_yaw=True, estimate_gyro_bias=True)
    env = mapping_stack(KinematicScoutTestDouble(generate_terrain(0, TerrainConfig(size=20.0))),
                        MappingConfig(registration=reg), PoseNoiseConfig(heading_fix_period_s=0.1))
    env.reset(seed=0, options={"pose": (-3.0, 0.0, 0.0)})
    with pytest.raises(ValueError, match="heading_fix_period_s.*estimate_gyro_bias"):
        for _ in range(10):
            env.step(np.zeros(3))


def test_the_blended_map_time_learns_the_bias_too():
    """RegistrationConfig.gyro_bias_blended_map_time: the ground dated by the local map's blended frame times; on
    the circling double it learns the bias as the frame-time version does, and its map times are older (a blend
    of earlier frames) than the frame-time version's."""
    from scout_env.mapping.config import RegistrationConfig

    bias, steps = math.radians(6.0) / 60.0, 3000
    frame = RegistrationConfig(enabled=True, estimate_yaw=True, estimate_gyro_bias=True)
    blended = dataclasses.replace(frame, gyro_bias_blended_map_time=True)
    err_frame, infos_frame, env_frame = _kinematic_heading(frame, bias, steps)
    err, infos, env = _kinematic_heading(blended, bias, steps)
    signed = math.copysign(1.0, infos_frame[-1]["gyro_bias"][0])
    est, std = infos[-1]["gyro_bias"]
    assert abs(est - signed * bias) < 0.2 * bias and abs(est - signed * bias) < 3.0 * std
    age = env.get_wrapper_attr("registration_trace")["map_age_s"]
    age_frame = env_frame.get_wrapper_attr("registration_trace")["map_age_s"]
    assert np.nanmedian(age) > np.nanmedian(age_frame)
    with pytest.raises(ValueError, match="gyro_bias_blended_map_time=True needs estimate_gyro_bias=True"):
        RegistrationConfig(enabled=True, estimate_yaw=True, gyro_bias_blended_map_time=True)
