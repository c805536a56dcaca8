"""Scan-to-map registration (scout_env.mapping.registration) on surfaces with a known answer."""
import numpy as np
import pytest

from scout_env.mapping.config import MappingConfig, RegistrationConfig
from scout_env.mapping.registration import bilinear_surface, huber_weights, register_to_elevation

RES, ORIGIN, N = 0.1, (-5.0, -5.0), 100


def _grid(f):
    c = ORIGIN[0] + (np.arange(N) + 0.5) * RES
    x, y = np.meshgrid(c, c)
    return f(x, y).astype(np.float32), np.full((N, N), 20, np.int32)  # settled: >= min_count frames


def _wavy(x, y):
    return 0.3 * np.sin(1.3 * x) * np.cos(0.9 * y) + 0.05 * x


def _frame(f, offset, n=3000, seed=0):
    """Points on the surface f, displaced by -offset: the offset that puts them back is `offset`."""
    xy = np.random.default_rng(seed).uniform(-3.0, 3.0, (n, 2))
    return np.c_[xy - offset[:2], f(xy[:, 0], xy[:, 1]) - offset[2]]


def test_bilinear_surface_is_exact_on_a_plane_and_knows_its_gradient():
    h, c = _grid(lambda x, y: 0.2 * x - 0.1 * y + 1.0)
    x, y = np.array([0.03, -2.46, 1.5]), np.array([0.77, 3.01, -1.5])
    s, gx, gy, valid = bilinear_surface(h, c, 3, ORIGIN, RES, x, y)
    assert valid.all()
    np.testing.assert_allclose(s, 0.2 * x - 0.1 * y + 1.0, atol=1e-6)
    np.testing.assert_allclose(gx, 0.2, atol=1e-5)
    np.testing.assert_allclose(gy, -0.1, atol=1e-5)


def test_bilinear_surface_needs_four_settled_known_corners():
    h, c = _grid(lambda x, y: 0.0 * x)
    c[50, 50] = 2  # one unsettled cell: the four points around its centre lose a corner
    h[20, 20] = np.nan
    centre = ORIGIN[0] + 50.5 * RES
    xs = np.array([centre - 0.05, centre + 0.05, ORIGIN[0] + 20.5 * RES + 0.05, 100.0, centre + 0.25])
    ys = np.array([centre - 0.05, centre + 0.05, ORIGIN[1] + 20.5 * RES + 0.05, 0.0, centre + 0.25])
    _, _, _, valid = bilinear_surface(h, c, 3, ORIGIN, RES, xs, ys)
    assert valid.tolist() == [False, False, False, False, True]


def test_huber_weights():
    np.testing.assert_allclose(huber_weights(np.array([0.0, 0.05, -0.1, 0.5]), 0.05), [1.0, 1.0, 0.5, 0.1])
    np.testing.assert_allclose(huber_weights(np.array([0.0, -0.1, 0.5]), 0.05, 0.15), [1.0, 0.5, 0.0])


def test_a_known_offset_is_recovered_on_textured_ground():
    h, c = _grid(_wavy)
    true = np.array([0.04, -0.03, 0.02])
    res = register_to_elevation(_frame(_wavy, true), h, c, ORIGIN, RES)
    assert res.ok and res.horizontal and res.n_points == 3000 and res.horizontal_std_m < 0.005
    np.testing.assert_allclose(res.offset, true, atol=1e-3)


def test_rock_outliers_do_not_drag_the_match():
    """A fifth of the points 0.3 m high (rocks the map has not seen, occlusion shadows): rejected beyond
    reject_m, they leave the match within a mm; Huber weights alone let them pull it ~5 mm, least squares ~6 cm."""
    h, c = _grid(_wavy)
    true = np.array([-0.05, 0.02, -0.03])
    p = _frame(_wavy, true, seed=1)
    p[::5, 2] += 0.3
    res = register_to_elevation(p, h, c, ORIGIN, RES)
    assert res.ok
    np.testing.assert_allclose(res.offset, true, atol=1e-3)
    huber = register_to_elevation(p, h, c, ORIGIN, RES, RegistrationConfig(reject_m=10.0))
    plain = register_to_elevation(p, h, c, ORIGIN, RES, RegistrationConfig(huber_k=1e6, reject_m=10.0))
    assert 0.003 < abs(huber.offset[2] - true[2]) < 0.01 and abs(plain.offset[2] - true[2]) > 0.04


def test_noisier_points_weigh_less():
    """Half the points with 5 cm noise and flagged so (sigma), half exact: weighted, the match follows the exact
    half; unweighted the noisy half moves it."""
    h, c = _grid(_wavy)
    true = np.array([0.02, 0.03, -0.01])
    p = _frame(_wavy, true, seed=3)
    noise = np.r_[np.zeros(1500), np.full(1500, 0.05)]
    p[:, 2] += np.random.default_rng(4).standard_normal(3000) * noise
    weighted = register_to_elevation(p, h, c, ORIGIN, RES, sigma=noise)
    equal = register_to_elevation(p, h, c, ORIGIN, RES)
    assert np.abs(weighted.offset - true).max() < 2e-4 < np.abs(equal.offset - true).max()
    with pytest.raises(ValueError, match=r"sigma must have one value per point \(3000\), got shape \(2,\)"):
        register_to_elevation(p, h, c, ORIGIN, RES, sigma=[0.1, 0.2])


@pytest.mark.parametrize("surface", [lambda x, y: 0.0 * x, lambda x, y: 0.3 * x])
def test_flat_or_one_way_sloped_ground_corrects_the_height_only(surface):
    """On a plane a sideways shift cannot be told from a height change (flat: invisible; a slope a: dx looks
    like dz = -a dx), so the horizontal offset is left at 0 and the height offset takes the whole residual."""
    h, c = _grid(surface)
    p = _frame(surface, np.array([0.0, 0.0, 0.03]))
    p[:, 0] += 0.05  # a sideways error the plane cannot show, beyond the height one
    res = register_to_elevation(p, h, c, ORIGIN, RES)
    assert res.ok and not res.horizontal and res.texture < 1e-6 and res.horizontal_std_m > 1.0
    assert res.offset[0] == res.offset[1] == 0.0
    np.testing.assert_allclose(res.offset[2], 0.03 + (0.3 * 0.05 if surface(1.0, 0.0) else 0.0), atol=1e-5)


def test_too_few_settled_points_or_a_far_match_is_not_used():
    h, c = _grid(_wavy)
    c[:] = 2  # nothing settled
    res = register_to_elevation(_frame(_wavy, np.zeros(3)), h, c, ORIGIN, RES)
    assert not res.ok and res.offset.tolist() == [0.0, 0.0, 0.0] and "points on settled cells" in res.reason
    h, c = _grid(_wavy)
    res = register_to_elevation(_frame(_wavy, np.array([0.0, 0.0, 0.4])), h, c, ORIGIN, RES)
    assert not res.ok and res.offset.tolist() == [0.0, 0.0, 0.0] and "within 0.15 m of the map" in res.reason
    res = register_to_elevation(_frame(_wavy, np.array([0.0, 0.0, 0.12])), h, c, ORIGIN, RES,
                                RegistrationConfig(max_correction_m=0.1))
    assert not res.ok and res.offset.tolist() == [0.0, 0.0, 0.0] and "beyond 0.1 m" in res.reason


def test_nan_points_are_skipped_and_a_bad_shape_is_an_error():
    h, c = _grid(_wavy)
    p = _frame(_wavy, np.array([0.02, 0.01, 0.0]))
    p[:500] = np.nan  # rays without a return keep their slot as NaN
    res = register_to_elevation(p, h, c, ORIGIN, RES)
    assert res.ok and res.n_points == 2500
    with pytest.raises(ValueError, match=r"shape \(N, 3\), got \(10, 2\)"):
        register_to_elevation(np.zeros((10, 2)), h, c, ORIGIN, RES)


@pytest.mark.parametrize("kw, message", [({"gain": 0.0}, "gain=0.0"), ({"gain": 1.5}, "gain=1.5"),
                                         ({"iterations": 0}, "iterations=0"), ({"huber_k": -1.0}, "huber_k=-1.0"),
                                         ({"enabled": "yes"}, "enabled='yes'"), ({"max_horizontal_std_m": np.nan}, "max_horizontal_std_m"),
                                         ({"map_sigma_m": 0.0}, "map_sigma_m=0.0")])
def test_bad_registration_settings_name_the_value(kw, message):
    with pytest.raises(ValueError, match=message):
        RegistrationConfig(**kw)


def test_registration_keeps_a_drifting_scouts_map_consistent():
    """Kinematic test double, 5 % drift: 5 m out, a half turn, back over the mapped ground. Registered, the
    pose each frame is mapped at stays near the truth and the map nearer the DEM; the tally counts the frames."""
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.wrappers import PoseNoiseConfig, mapping_stack
    from scout_env.terrain import TerrainConfig, generate_terrain

    terrain = generate_terrain(0, TerrainConfig(size=20.0))
    out = {}
    for on in (False, True):
        env = mapping_stack(KinematicScoutTestDouble(terrain), MappingConfig(registration=RegistrationConfig(enabled=on)),
                            PoseNoiseConfig(std_m=0.0, drift_per_m=0.05))
        env.reset(seed=0, options={"pose": (-3.0, 0.0, 0.0)})
        for k in range(600):
            _, _, _, _, info = env.step(np.array([0.0, 0.0, 1.0] if 250 <= k < 407 else [0.5, 0.0, 0.0]))
            np.testing.assert_allclose(info["pose_estimate"][0], info["base_pos"] + info["pose_error"], atol=1e-12)
        g = env.get_wrapper_attr("global_map")
        x, y = np.meshgrid(*g.cell_centers())
        seen = g.observed
        map_err = np.abs(g["elevation"][seen] - terrain.height_at(x[seen], y[seen]))
        out[on] = (env.get_wrapper_attr("registration_stats"), float(np.hypot(*info["pose_error"][:2])),
                   float(np.percentile(map_err, 90)))
    (plain, err_plain, map_plain), (reg, err_reg, map_reg) = out[False], out[True]
    assert plain["frames"] == reg["frames"] == 61 and plain["matched"] == 0
    assert reg["matched"] >= 50 and reg["matched_horizontal"] >= 30
    assert err_plain > 0.2 and err_reg < 0.25 * err_plain  # back where it started: the drift taken out
    assert reg["frame_pose_error_mean_m"] < 0.5 * plain["frame_pose_error_mean_m"]
    assert map_reg < 0.6 * map_plain


def test_frame_jitter_is_mapped_as_drawn_and_settled_cells_keep_registration_from_wandering():
    """White registration noise alone (no drift): each frame lands where its noise puts it, mean horizontal error
    sigma sqrt(pi / 2) for 2-D Gaussian noise. Registered, frames come out no worse, and the persistent correction
    stays within a few cm when matched against cells fused from >= 10 frames; from >= 3 (the default, what the
    missions measured) it wanders: the known weakness RegistrationConfig.min_count describes."""
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.wrappers import PoseNoiseConfig, mapping_stack
    from scout_env.terrain import TerrainConfig, generate_terrain

    terrain = generate_terrain(0, TerrainConfig(size=20.0))
    err, drift = {}, {}
    configs = {"posed": RegistrationConfig(), "settled10": RegistrationConfig(enabled=True, min_count=10),
               "default": RegistrationConfig(enabled=True)}
    for on, reg in configs.items():
        env = mapping_stack(KinematicScoutTestDouble(terrain), MappingConfig(registration=reg),
                            PoseNoiseConfig(std_m=0.05, drift_per_m=0.0))
        env.reset(seed=3, options={"pose": (-2.0, 0.0, 0.0)})
        drift[on] = 0.0
        for _ in range(2000):
            info = env.step(np.array([0.2, 0.0, 0.5]))[4]  # circles over ground already mapped
            drift[on] = max(drift[on], float(np.hypot(*info["pose_error"][:2])))
        err[on] = env.get_wrapper_attr("registration_stats")
    assert err["posed"]["frames"] == err["settled10"]["frames"] == 201 and drift["posed"] == 0.0
    mean_plain = err["posed"]["frame_pose_error_mean_m"]
    assert abs(mean_plain - 0.05 * np.sqrt(np.pi / 2)) < 0.01  # 4 standard errors of a 201-frame mean
    assert err["settled10"]["matched"] > 100
    assert err["settled10"]["frame_pose_error_mean_m"] < mean_plain and drift["settled10"] < 0.12
    assert drift["default"] > 0.3  # the weakness, pinned: if this starts to hold, revisit min_count's default


def _turned_frame(f, offset, yaw, center, n=3000, seed=0):
    """Points on f in a forward sector of a frame at `center` (0.5-5 m, +-45 deg), displaced so that turning them
    by `yaw` about center and then shifting by `offset` puts them back."""
    from scout_env.mapping.registration import rotate_about

    rng = np.random.default_rng(seed)
    rng_d, ang = rng.uniform(0.5, 5.0, n), rng.uniform(-np.pi / 4, np.pi / 4, n)
    xy = center[:2] + np.c_[rng_d * np.cos(ang), rng_d * np.sin(ang)]
    z = f(xy[:, 0], xy[:, 1])
    back = rotate_about(xy - offset[:2], center[:2], -yaw)  # the inverse of turn-then-shift
    return np.c_[back, z - offset[2]]


def test_a_known_yaw_and_offset_are_recovered_about_the_frame_base():
    h, c = _grid(_wavy)
    center, true, yaw = np.array([-2.0, 0.5, 0.3]), np.array([0.03, -0.02, 0.01]), 0.02
    cfg = RegistrationConfig(enabled=True, estimate_yaw=True)
    res = register_to_elevation(_turned_frame(_wavy, true, yaw, center), h, c, ORIGIN, RES, cfg, center=center)
    assert res.ok and res.yaw_estimated and res.yaw_std_rad < 0.002
    assert abs(res.yaw - yaw) < 5e-4
    np.testing.assert_allclose(res.offset, true, atol=2e-3)
    # translation alone cannot take the turn out: a shift is left that is no answer
    plain = register_to_elevation(_turned_frame(_wavy, true, yaw, center), h, c, ORIGIN, RES, center=center)
    assert np.abs(plain.offset - true)[:2].max() > 0.01


def test_a_yaw_beyond_the_trust_limit_is_reported_not_applied():
    h, c = _grid(_wavy)
    center, true, yaw = np.array([-2.0, 0.5, 0.3]), np.array([0.03, -0.02, 0.01]), 0.02
    cfg = RegistrationConfig(enabled=True, estimate_yaw=True, max_yaw_correction_rad=0.01)
    res = register_to_elevation(_turned_frame(_wavy, true, yaw, center), h, c, ORIGIN, RES, cfg, center=center)
    assert res.ok and res.yaw == 0.0 and res.reason.startswith("yaw ")
    assert 0.01 < res.yaw_rejected < 0.03  # the turn it found, past the 0.01 rad limit
    within = register_to_elevation(_turned_frame(_wavy, true, yaw, center), h, c, ORIGIN, RES,
                                   RegistrationConfig(enabled=True, estimate_yaw=True), center=center)
    assert within.yaw_rejected == 0.0


def test_yaw_is_left_alone_where_the_ground_cannot_show_it():
    h, c = _grid(lambda x, y: 0.2 * x)  # one-way slope: neither a sideways shift nor a turn is visible
    center = np.array([0.0, 0.0])
    cfg = RegistrationConfig(enabled=True, estimate_yaw=True)
    res = register_to_elevation(_turned_frame(lambda x, y: 0.2 * x, np.array([0.0, 0.0, 0.05]), 0.0, center),
                                h, c, ORIGIN, RES, cfg, center=center)
    assert res.ok and not res.horizontal and not res.yaw_estimated and res.yaw == 0.0
    assert abs(res.offset[2] - 0.05) < 1e-3
    with pytest.raises(ValueError, match="center="):
        register_to_elevation(np.zeros((10, 3)), h, c, ORIGIN, RES, cfg)
    # a turn beyond max_yaw_correction_rad is not trusted: the frame gets the translation-only fit, said so
    frame = _turned_frame(_wavy, np.zeros(3), 0.06, center)
    big = register_to_elevation(frame, *_grid(_wavy), ORIGIN, RES, cfg, center=center)
    shift = register_to_elevation(frame, *_grid(_wavy), ORIGIN, RES, RegistrationConfig(enabled=True))
    assert big.yaw == 0.0 and not big.yaw_estimated and "beyond 0.05 rad: translation only" in big.reason
    assert big.ok == shift.ok and np.all(big.offset == shift.offset)


def test_translation_only_drops_the_heading_and_everything_that_needs_it():
    import dataclasses
    full = RegistrationConfig(enabled=True, estimate_yaw=True, estimate_gyro_bias=True,
                              gyro_bias_blended_map_time=True, gain=0.5, max_yaw_std_rad=0.02)
    plain = full.translation_only()  # constructing it runs the config's own chain of checks
    assert not (plain.estimate_yaw or plain.estimate_gyro_bias or plain.gyro_bias_blended_map_time)
    flags = {"estimate_yaw", "estimate_gyro_bias", "gyro_bias_blended_map_time"}
    assert {f.name: getattr(plain, f.name) for f in dataclasses.fields(plain) if f.name not in flags} == \
        {f.name: getattr(full, f.name) for f in dataclasses.fields(full) if f.name not in flags}


def test_a_frame_that_pins_the_shift_but_not_the_turn_gets_the_translation_fit():
    """Points within 0.5 m of the frame's base: a turn moves them too little to be seen (yaw std > the gate), so
    the four-parameter fit takes the three-parameter steps and lands where translation-only registration does."""
    h, c = _grid(_wavy)
    rng = np.random.default_rng(4)
    d, ang = rng.uniform(0.1, 0.5, 3000), rng.uniform(-np.pi, np.pi, 3000)
    center, true = np.array([1.0, -1.0]), np.array([0.02, 0.03, -0.01])
    xy = center + np.c_[d * np.cos(ang), d * np.sin(ang)]
    p = np.c_[xy - true[:2], _wavy(xy[:, 0], xy[:, 1]) - true[2]]
    cfg = RegistrationConfig(enabled=True, estimate_yaw=True, max_horizontal_std_m=0.05)
    res = register_to_elevation(p, h, c, ORIGIN, RES, cfg, center=center)
    shift = register_to_elevation(p, h, c, ORIGIN, RES, RegistrationConfig(enabled=True, max_horizontal_std_m=0.05))
    assert res.ok and res.horizontal and not res.yaw_estimated and res.yaw == 0.0 and res.yaw_std_rad > cfg.max_yaw_std_rad
    np.testing.assert_allclose(res.offset, shift.offset, atol=1e-9)
    np.testing.assert_allclose(res.offset, true, atol=5e-3)


@pytest.mark.parametrize("kw, message", [({"max_yaw_std_rad": 0.0}, "max_yaw_std_rad=0.0"),
                                         ({"estimate_yaw": True}, "estimate_yaw=True needs enabled=True"),
                                         ({"yaw_gain": 0.0}, "yaw_gain=0.0"),
                                         ({"max_yaw_correction_rad": -1.0}, "max_yaw_correction_rad=-1.0"),
                                         ({"estimate_yaw": 1}, "estimate_yaw")])
def test_bad_yaw_settings_name_the_value(kw, message):
    with pytest.raises(ValueError, match=message):
        RegistrationConfig(**kw)


def test_heading_drift_walks_the_estimate_off_as_dead_reckoning_does():
    """A gyro bias k: after a straight walk at v for T the heading is off by k T, and the position by
    v (sin(kT)/k - T, (1 - cos kT)/k) in the walking frame (the integral of each step's motion turned by k t)."""
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.wrappers import PoseEstimateWrapper, PoseNoiseConfig, yaw_error_of
    from scout_env.terrain import TerrainConfig, generate_terrain

    k_abs, v, steps = 0.01, 0.5, 1000  # 20 s: 0.2 rad, 10 m
    env = PoseEstimateWrapper(KinematicScoutTestDouble(generate_terrain(0, TerrainConfig(size=30.0))),
                              PoseNoiseConfig(yaw_drift_rad_per_s=k_abs))
    info = env.reset(seed=1, options={"pose": (-5.0, 0.0, 0.0)})[1]
    assert yaw_error_of(info) == 0.0 and np.all(info["pose_error"] == 0)
    for _ in range(steps):
        info = env.step(np.array([v, 0.0, 0.0]))[4]
    t = steps * 0.02
    k = yaw_error_of(info) / t
    assert abs(abs(k) - k_abs) < 1e-9  # the sign is the episode's draw
    expected = v * np.array([np.sin(k * t) / k - t, (1 - np.cos(k * t)) / k])
    np.testing.assert_allclose(info["pose_error"][:2], expected, atol=0.01)  # the sum of steps against the integral
    np.testing.assert_allclose(info["pose_estimate"][0], info["base_pos"] + info["pose_error"], atol=1e-12)
    with pytest.raises(ValueError, match="yaw_drift_rad_per_s=-0.1"):
        PoseNoiseConfig(yaw_drift_rad_per_s=-0.1)


def test_heading_fix_bounds_a_gyro_bias_to_a_sawtooth():
    """An absolute heading fix every P s (PoseNoiseConfig.heading_fix_period_s): the heading error is the fix's own
    draw plus the bias times the time since the last fix, so with an exact fix (std 0) it is k (t mod P); with a
    noisy one, the errors just after the fixes are the draws (mean 0, std as configured)."""
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.wrappers import PoseEstimateWrapper, PoseNoiseConfig, yaw_error_of
    from scout_env.terrain import TerrainConfig, generate_terrain

    terrain = generate_terrain(0, TerrainConfig(size=20.0))
    k_abs, period = 0.01, 2.0
    env = PoseEstimateWrapper(KinematicScoutTestDouble(terrain), PoseNoiseConfig(
        yaw_drift_rad_per_s=k_abs, heading_fix_period_s=period, heading_fix_std_rad=0.0))
    info = env.reset(seed=1, options={"pose": (-3.0, 0.0, 0.0)})[1]
    assert "heading_fix" not in info  # the start heading is known: the first fix is one period later
    errs, fixes = [], []
    for _ in range(500):  # 10 s in circles: five fixes
        info = env.step(np.array([0.2, 0.0, 0.5]))[4]
        errs.append(yaw_error_of(info))
        fixes.append(bool(info.get("heading_fix")))
    t = 0.02 * np.arange(1, 501)
    assert sum(fixes) == 5 and np.allclose(t[np.array(fixes)], [2.0, 4.0, 6.0, 8.0, 10.0])
    since = t - period * np.floor(t / period + 1e-9)
    np.testing.assert_allclose(np.abs(errs), k_abs * since, atol=1e-9)
    assert max(np.abs(errs)) < k_abs * period  # unfixed, 10 s would reach 0.1 rad

    std = np.radians(1.0)
    env = PoseEstimateWrapper(KinematicScoutTestDouble(terrain), PoseNoiseConfig(
        heading_fix_period_s=0.1, heading_fix_std_rad=std))
    env.reset(seed=2, options={"pose": (-3.0, 0.0, 0.0)})
    at_fix = []
    for _ in range(10000):
        info = env.step(np.array([0.2, 0.0, 0.5]))[4]
        if info.get("heading_fix"):
            at_fix.append(yaw_error_of(info))
    n = len(at_fix)
    assert n == 2000  # every 5th step of 10,000
    np.testing.assert_allclose(np.std(at_fix), std, atol=std * 4 / np.sqrt(2 * n))
    assert abs(np.mean(at_fix)) < 4 * std / np.sqrt(n)
    with pytest.raises(ValueError, match="heading_fix_period_s=-1"):
        PoseNoiseConfig(heading_fix_period_s=-1)


def test_heading_fix_supersedes_the_registration_yaw_correction():
    """A heading fix is absolute: the yaw correction registration has accumulated on top of the drifting estimate
    is dropped at the fix (else it would turn the fixed heading off again), and the heading error stays bounded
    under a bias that registration alone cannot follow."""
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.wrappers import PoseNoiseConfig, mapping_stack, yaw_error_of
    from scout_env.terrain import TerrainConfig, generate_terrain

    terrain = generate_terrain(0, TerrainConfig(size=20.0))
    reg = MappingConfig(registration=RegistrationConfig(enabled=True, estimate_yaw=True))
    k_abs, period = np.radians(0.3), 1.0
    env = mapping_stack(KinematicScoutTestDouble(terrain), reg, PoseNoiseConfig(
        yaw_drift_rad_per_s=k_abs, heading_fix_period_s=period, heading_fix_std_rad=0.0))
    env.reset(seed=0, options={"pose": (-3.0, 0.0, 0.0)})
    seen_correction = False
    for k in range(600):
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 1.0] if 250 <= k < 407 else [0.5, 0.0, 0.0]))
        corr = env.get_wrapper_attr("yaw_correction")
        seen_correction |= corr != 0.0
        if info.get("heading_fix"):  # the fix's heading, turned only by this step's own frame match (if any)
            assert abs(yaw_error_of(info) - corr) < 1e-12 and abs(corr) < 0.01
        assert abs(yaw_error_of(info)) < k_abs * period + 0.05  # the bias since the fix, plus registration's share
    assert seen_correction  # registration did turn the heading between fixes
    stats = env.get_wrapper_attr("registration_stats")
    assert stats["frame_yaw_error_max_rad"] < k_abs * period + 0.05  # unfixed: 12 s x 0.3 deg/s = 3.6 deg = 0.063


def test_yaw_registration_keeps_a_heading_drift_out_of_the_map():
    """Kinematic test double, a gyro bias of 0.3 deg/s (18x the missions' 1 deg/min, to see it in 12 s) walking
    out, turning and back: translation-only registration cannot follow the heading; with the yaw estimated the
    frames are mapped at half its heading error when each is fused at its own match (frame_yaw_share 1), and at
    under nine tenths of it when fused at the filtered heading (the default, 0: measured 0.81), which trails so
    fast a bias (a yaw gain of 0.1 per 5 Hz frame follows with a time constant of ~2 s: 0.6 deg behind at this
    bias, 0.03 deg at 1 deg/min). The position error is the drift's."""
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.wrappers import PoseNoiseConfig, mapping_stack
    from scout_env.terrain import TerrainConfig, generate_terrain

    terrain = generate_terrain(0, TerrainConfig(size=20.0))
    out = {}
    for name, reg in {"posed": RegistrationConfig(), "shift": RegistrationConfig(enabled=True),
                      "yaw": RegistrationConfig(enabled=True, estimate_yaw=True, frame_yaw_share=1.0),
                      "yaw_filtered": RegistrationConfig(enabled=True, estimate_yaw=True)}.items():
        env = mapping_stack(KinematicScoutTestDouble(terrain), MappingConfig(registration=reg),
                            PoseNoiseConfig(yaw_drift_rad_per_s=np.radians(0.3)))
        env.reset(seed=0, options={"pose": (-3.0, 0.0, 0.0)})
        for k in range(600):
            _, _, _, _, info = env.step(np.array([0.0, 0.0, 1.0] if 250 <= k < 407 else [0.5, 0.0, 0.0]))
            np.testing.assert_allclose(info["pose_estimate"][0], info["base_pos"] + info["pose_error"], atol=1e-12)
        out[name] = env.get_wrapper_attr("registration_stats")
    posed, shift, yaw = out["posed"], out["shift"], out["yaw"]
    assert posed["frames"] == yaw["frames"] == 61 and shift["matched_yaw"] == 0 and yaw["matched_yaw"] >= 40
    assert posed["frame_yaw_error_max_rad"] > np.radians(3.5)  # 12 s x 0.3 deg/s at the end
    assert shift["frame_yaw_error_mean_rad"] == posed["frame_yaw_error_mean_rad"]  # the shift cannot turn it
    assert yaw["frame_yaw_error_mean_rad"] < 0.6 * shift["frame_yaw_error_mean_rad"]
    filtered = out["yaw_filtered"]
    assert filtered["matched_yaw"] >= 40
    assert filtered["frame_yaw_error_mean_rad"] < 0.9 * shift["frame_yaw_error_mean_rad"]


def test_a_frame_fused_at_its_own_yaw_match_turns_the_map_under_a_scout_standing_still():
    """No pose error at all, the kinematic test double standing still: every frame re-sees the same ground. Fused
    at its own yaw match (frame_yaw_share 1), each frame's match scatter turns the map under the scout and the
    next match follows it, so the heading estimate wanders; fused at the filtered heading (share 0) it stays put."""
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.wrappers import PoseNoiseConfig, mapping_stack, yaw_error_of
    from scout_env.terrain import TerrainConfig, generate_terrain

    terrain = generate_terrain(0, TerrainConfig(size=20.0))
    mean_error = {}
    for share in (1.0, 0.0):
        reg = RegistrationConfig(enabled=True, estimate_yaw=True, frame_yaw_share=share)
        env = mapping_stack(KinematicScoutTestDouble(terrain), MappingConfig(registration=reg), PoseNoiseConfig())
        env.reset(seed=0, options={"pose": (-3.0, 0.0, 0.0)})
        errors = [abs(yaw_error_of(env.step(np.zeros(3))[4])) for _ in range(750)]
        assert env.get_wrapper_attr("registration_stats")["matched_yaw"] >= 60  # of 76 frames
        mean_error[share] = np.mean(errors)
    assert mean_error[1.0] > np.radians(0.05)
    assert mean_error[0.0] < 0.5 * mean_error[1.0]
    with pytest.raises(ValueError, match="frame_yaw_share=1.5"):
        RegistrationConfig(frame_yaw_share=1.5)


def test_registration_trace_has_one_row_per_frame_and_agrees_with_the_stats():
    """The per-frame trace (for diagnosing a heading runaway): one row per sensor frame, its means equal
    registration_stats', and a frame is mapped at the heading it was matched at plus frame_yaw_share x its match."""
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.wrappers import REGISTRATION_TRACE_COLUMNS, PoseNoiseConfig, mapping_stack
    from scout_env.terrain import TerrainConfig, generate_terrain

    terrain = generate_terrain(0, TerrainConfig(size=20.0))
    for share in (0.0, 1.0):
        reg = RegistrationConfig(enabled=True, estimate_yaw=True, frame_yaw_share=share)
        env = mapping_stack(KinematicScoutTestDouble(terrain), MappingConfig(registration=reg),
                            PoseNoiseConfig(yaw_drift_rad_per_s=np.radians(0.3)))
        env.reset(seed=0, options={"pose": (-3.0, 0.0, 0.0)})
        for _ in range(200):
            env.step(np.array([0.5, 0.0, 0.2]))
        tr, st = env.get_wrapper_attr("registration_trace"), env.get_wrapper_attr("registration_stats")
        assert tuple(tr) == REGISTRATION_TRACE_COLUMNS
        assert len(tr["t"]) == st["frames"] > 15 and np.all(np.diff(tr["t"]) > 0)
        assert int(tr["matched"].sum()) == st["matched"] and int((tr["matched"] * tr["yaw_estimated"]).sum()) == st["matched_yaw"]
        assert np.mean(np.abs(tr["yaw_err_mapped_rad"])) == pytest.approx(st["frame_yaw_error_mean_rad"], rel=1e-9)
        assert np.mean(tr["pos_err_mapped_m"]) == pytest.approx(st["frame_pose_error_mean_m"], rel=1e-9)
        turned = tr["matched"] * tr["yaw_match_rad"]
        np.testing.assert_allclose(tr["yaw_err_mapped_rad"], tr["yaw_err_matched_rad"] + share * turned, atol=1e-9)
        assert (share == 0.0) or np.abs(turned).max() > 0  # share 1 did turn some frames
    env = mapping_stack(KinematicScoutTestDouble(terrain), MappingConfig(), PoseNoiseConfig())
    env.reset(seed=0, options={"pose": (-3.0, 0.0, 0.0)})
    env.step(np.zeros(3))
    assert all(len(v) == 0 for v in env.get_wrapper_attr("registration_trace").values())


def test_each_registration_option_needs_the_one_before_it_in_every_layer():
    """REGISTRATION_NEEDS is one chain (enabled -> yaw -> gyro bias -> blended): each option on with everything but
    its prerequisite is refused, by RegistrationConfig and MissionConfig in their own names; the whole chain on is
    accepted, and MissionConfig's switches set exactly their RegistrationConfig options."""
    from scout_env.mapping.config import REGISTRATION_NEEDS, REGISTRATION_OPTIONS, registration_needs_error
    from scout_env.mission import REGISTRATION_FIELDS, MissionConfig

    assert [needed for _, needed, _ in REGISTRATION_NEEDS] == list(REGISTRATION_OPTIONS[:-1])
    for option, needed, why in REGISTRATION_NEEDS:
        on = {name: name != needed for name in REGISTRATION_OPTIONS}
        with pytest.raises(ValueError, match=f"RegistrationConfig.{option}=True needs {needed}=True"):
            RegistrationConfig(**on)
        with pytest.raises(ValueError, match=f"MissionConfig.{REGISTRATION_FIELDS[option]}=True needs "
                                             f"{REGISTRATION_FIELDS[needed]}=True"):
            MissionConfig(**{REGISTRATION_FIELDS[name]: v for name, v in on.items()})
        assert registration_needs_error(on, {n: f"--{n}" for n in on}) == f"--{option} needs --{needed} ({why})"
    full = RegistrationConfig(**dict.fromkeys(REGISTRATION_OPTIONS, True))
    assert not any(getattr(full.translation_only(), n) for n in REGISTRATION_OPTIONS[1:])
    assert full.translation_only().enabled
    for k in range(1, len(REGISTRATION_OPTIONS) + 1):  # the first k switches on: those k options set, the rest off
        mission = MissionConfig(**{REGISTRATION_FIELDS[n]: True for n in REGISTRATION_OPTIONS[:k]})
        registration = mission.explore_config().mapping.registration
        assert [getattr(registration, n) for n in REGISTRATION_OPTIONS] == [i < k for i in range(len(REGISTRATION_OPTIONS))]
    assert registration_needs_error({"estimate_yaw": False}, {}) is None  # a missing option is off
