"""Elevation map (eq. 1): noise model, fusion, gating, dropping, time growth, moving map."""

import math

import numpy as np
import pytest

from scout_env.mapping import (DepthNoiseConfig, ElevationConfig, ElevationMap, fuse_height,
                               measurement_variance, quat_wxyz_to_matrix, transform_points)
from scout_env.mapping.elevation import fuse_batch_numpy

DOWN = np.diag([1.0, -1.0, -1.0])  # sensor looking straight down (its z axis = world -z)


def test_measurement_variance_model():
    cfg = DepthNoiseConfig()
    np.testing.assert_allclose(measurement_variance(0.0, cfg), cfg.sigma0 ** 2)
    # D455 datasheet bound: <= 2 % at 4 m (0.08 m); the model sits at that bound
    assert math.sqrt(measurement_variance(4.0, cfg)) == pytest.approx(0.08, abs=0.003)
    d = np.array([0.5, 1.0, 2.0, 6.0])
    np.testing.assert_allclose(measurement_variance(d, cfg), (cfg.sigma0 + cfg.k * d ** 2) ** 2)
    assert np.isnan(measurement_variance(np.nan))
    with pytest.raises(ValueError, match="depth"):
        measurement_variance(-1.0)


def test_fuse_height_is_eq1():
    h, v = fuse_height(1.0, 0.04, 2.0, 0.01)
    assert h == pytest.approx((0.01 * 1.0 + 0.04 * 2.0) / 0.05)
    assert v == pytest.approx(0.04 * 0.01 / 0.05)


def test_transform_quaternion_matches_matrix():
    rng = np.random.default_rng(1)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    r = quat_wxyz_to_matrix(q)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    p = rng.normal(size=(5, 3))
    np.testing.assert_allclose(transform_points(p, [1, 2, 3], q), transform_points(p, [1, 2, 3], r))
    np.testing.assert_allclose(transform_points(p, [1, 2, 3], r), p @ r.T + [1, 2, 3])


def _flat_patch_frame(rng, n, height, cam_z, cfg):
    """Points of the flat ground z = height seen from a downward camera at (0, 0, cam_z)."""
    xy = rng.uniform(-0.2, 0.2, size=(n, 2))  # 4 x 4 cells around the origin
    depth = cam_z - height
    sigma = math.sqrt(measurement_variance(depth, cfg.depth_noise))
    z_world = height + rng.normal(0.0, sigma, size=n)
    world = np.column_stack([xy, z_world])
    sensor = (world - [0.0, 0.0, cam_z]) @ DOWN  # DOWN is its own inverse
    return sensor, sigma


def test_flat_patch_converges_with_shrinking_variance():
    cfg = ElevationConfig(size_m=2.0, variance_growth_per_s=0.0)
    m = ElevationMap(cfg)
    rng = np.random.default_rng(0)
    true_h = 0.3
    cells = (slice(8, 12), slice(8, 12))
    errs, vars_ = [], []
    # camera 0.7 m above the ground: with the variance taken from the measured depth, closer
    # (higher) points weigh more, a bias of ~2 sigma sigma'(d) = 6e-5 m here (grows with depth)
    for _ in range(60):
        pts, sigma = _flat_patch_frame(rng, 400, true_h, 1.0, cfg)
        st = m.update(pts, [0.0, 0.0, 1.0], DOWN)
        assert st.n_nonfinite == st.n_off_map == 0
        errs.append(np.sqrt(np.mean((m.elevation[cells] - true_h) ** 2)))  # RMS over 16 cells
        vars_.append(m.variance[cells].max())
    assert np.all(np.diff(vars_) < 0)  # variance shrinks with every frame
    # 60 frames x ~25 points per cell: std of the mean ~ sigma / sqrt(1500)
    assert errs[-1] < 3 * sigma / math.sqrt(1500)
    assert errs[-1] < errs[0] / 4
    assert np.sqrt(vars_[-1]) == pytest.approx(sigma / math.sqrt(1500), rel=0.2)
    assert np.isnan(m.elevation[0, 0])  # never observed


def test_outliers_rejected_and_counted():
    cfg = ElevationConfig(size_m=2.0, variance_growth_per_s=0.0)
    m = ElevationMap(cfg)
    rng = np.random.default_rng(1)
    for _ in range(10):
        pts, _ = _flat_patch_frame(rng, 400, 0.0, 2.0, cfg)
        m.update(pts, [0.0, 0.0, 2.0], DOWN)
    before = m.elevation.copy()
    spikes = np.array([[0.05, 0.05, 1.5], [-0.15, 0.1, 1.2], [0.1, -0.1, 1.9]])  # 0.5-0.8 m too short
    st = m.update(spikes, [0.0, 0.0, 2.0], DOWN)
    assert st.n_outliers == 3 and st.n_fused == 0
    np.testing.assert_array_equal(m.elevation, before)


def test_nonfinite_and_off_map_dropped_and_counted():
    m = ElevationMap(ElevationConfig(size_m=2.0))
    pts = np.array([
        [0.0, 0.0, 1.0],
        [np.nan, 0.0, 1.0],
        [0.0, np.inf, 1.0],
        [0.0, 0.0, -np.inf],
        [5.0, 0.0, 1.0],  # 5 m off to the side: off the 2 m map
        [0.0, -1.0001, 1.0],  # just past the lower y edge (map spans [-1, 1))
        [0.0, 0.999, 1.0],
    ])
    st = m.update(pts, [0.0, 0.0, 1.0], DOWN)
    assert (st.n_points, st.n_nonfinite, st.n_off_map, st.n_new) == (7, 3, 2, 2)
    assert st.n_nonfinite + st.n_off_map + st.n_outliers + st.n_new + st.n_fused == st.n_points
    assert np.isfinite(m.elevation).sum() == 2
    assert np.all(np.isfinite(m.elevation[np.isfinite(m.elevation)]))
    assert m.total.n_nonfinite == 3


def test_variance_grows_over_time():
    cfg = ElevationConfig(size_m=2.0, variance_growth_per_s=1e-3)
    m = ElevationMap(cfg)
    m.update(np.array([[0.0, 0.0, 1.0]]), [0.0, 0.0, 1.0], DOWN, time=0.0)
    v0 = m.variance[10, 10]
    m.update(np.zeros((0, 3)), [0.0, 0.0, 1.0], DOWN, time=2.5)
    assert m.variance[10, 10] == pytest.approx(v0 + 2.5e-3)
    assert np.isnan(m.variance[0, 0])  # unknown stays unknown
    with pytest.raises(ValueError, match="backwards"):
        m.update(np.zeros((0, 3)), [0.0, 0.0, 1.0], DOWN, time=1.0)


def test_sequential_kernel_equals_information_form():
    cfg = ElevationConfig(size_m=1.0, mahalanobis_gate=1e6, variance_growth_per_s=0.0)
    m = ElevationMap(cfg, center_xy=(0.05, 0.05))
    rng = np.random.default_rng(3)
    world = np.column_stack([rng.uniform(-0.5, 0.55, 3000), rng.uniform(-0.45, 0.6, 3000), rng.normal(0.1, 0.05, 3000)])
    cam = np.array([0.2, -0.1, 1.5])
    sensor = (world - cam) @ DOWN
    h0, v0 = m.elevation.copy(), m.variance.copy()
    st = m.update(sensor, cam, DOWN)
    depth = np.linalg.norm(sensor, axis=1)
    x0, y0 = m.origin
    cols = np.floor((world[:, 0] - x0) / 0.1).astype(int)
    rows = np.floor((world[:, 1] - y0) / 0.1).astype(int)
    inside = (rows >= 0) & (rows < 10) & (cols >= 0) & (cols < 10)
    assert st.n_off_map == int((~inside).sum()) > 0
    h, v, n_out = fuse_batch_numpy(h0, v0, rows[inside], cols[inside], world[inside, 2],
                                   measurement_variance(depth[inside], cfg.depth_noise), 1e12, 0.0)
    assert n_out == 0
    np.testing.assert_allclose(m.elevation, h, rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.variance, v, rtol=1e-9)


def test_update_world_matches_sensor_frame_update():
    rng = np.random.default_rng(4)
    cam = np.array([0.3, 0.2, 1.2])
    world = np.column_stack([rng.uniform(-1, 1, 500), rng.uniform(-1, 1, 500), rng.normal(0, 0.02, 500)])
    world[::50] = np.nan
    sensor = (world - cam) @ DOWN
    a, b = ElevationMap(ElevationConfig(size_m=2.0)), ElevationMap(ElevationConfig(size_m=2.0))
    sa = a.update(sensor, cam, DOWN)
    sb = b.update_world(world, np.linalg.norm(sensor, axis=1))
    assert sa == sb and sa.n_nonfinite == 10
    np.testing.assert_allclose(a.elevation, b.elevation, atol=1e-12)  # transform round-off only
    np.testing.assert_allclose(a.variance, b.variance, rtol=1e-9)
    st = b.update_world(world[1:4], [1.0, -1.0, np.nan])  # negative / NaN depth: dropped as non-finite
    assert st.n_nonfinite == 2
    with pytest.raises(ValueError, match="depths"):
        b.update_world(world[:3], [1.0])


def test_moving_map_shifts_by_whole_cells():
    m = ElevationMap(ElevationConfig(size_m=2.0), center_xy=(0.0, 0.0))
    assert m.origin == pytest.approx((-1.0, -1.0))
    m.update(np.array([[0.55, 0.25, 1.0]]), [0.0, 0.0, 2.0], DOWN)  # world (0.55, -0.25, 1.0)
    i, j = np.argwhere(np.isfinite(m.elevation))[0]
    assert (i, j) == (7, 15)
    assert m.move_to((0.04, 0.09)) == (0, 0)  # same cell: no shift
    assert m.move_to((0.31, -0.12)) == (3, -2)
    assert m.origin == pytest.approx((-0.7, -1.2))
    assert np.argwhere(np.isfinite(m.elevation)).tolist() == [[9, 12]]
    assert m.elevation[9, 12] == pytest.approx(1.0)
    m.move_to((50.0, 0.0))  # far jump: everything forgotten
    assert not np.isfinite(m.elevation).any()


def test_bad_inputs_raise():
    m = ElevationMap(ElevationConfig(size_m=2.0))
    with pytest.raises(ValueError, match="shape"):
        m.update(np.zeros((4, 2)), [0, 0, 0], np.eye(3))
    with pytest.raises(ValueError, match="position"):
        m.update(np.zeros((4, 3)), [0, 0, np.nan], np.eye(3))
    with pytest.raises(ValueError, match="orthonormal"):
        m.update(np.zeros((4, 3)), [0, 0, 0], 2 * np.eye(3))
    with pytest.raises(ValueError, match="size_m"):
        ElevationConfig(size_m=1.05)


def test_depth_argument_not_the_point_distance_drives_the_noise_model():
    cfg = ElevationConfig(size_m=2.0, variance_growth_per_s=0.0)
    pt = np.array([[0.0, 0.0, -1.0]])  # a body-frame point 1 m below the frame origin
    with_depth, own = ElevationMap(cfg), ElevationMap(cfg)
    with_depth.update(pt, [0.0, 0.0, 1.0], np.eye(3), depth=[3.0])  # ... seen 3 m from the camera
    own.update(pt, [0.0, 0.0, 1.0], np.eye(3))
    (i,), (j,) = np.nonzero(with_depth.observed)
    assert with_depth.variance[i, j] == pytest.approx(measurement_variance(3.0, cfg.depth_noise))
    assert own.variance[i, j] == pytest.approx(measurement_variance(1.0, cfg.depth_noise))
    assert with_depth.variance[i, j] > 20 * own.variance[i, j]  # (0.047 / 0.007)^2 ~ 45


def test_blended_layers_take_eq1s_own_weights():
    """A tracked per-frame value is blended as the heights are: feed points whose height is the frame's time (no
    gate), and the fused height of every cell equals its blended time, through moves of the map and growing
    variances."""
    import numpy as np

    from scout_env.mapping.config import ElevationConfig
    from scout_env.mapping.elevation import ElevationMap

    rng = np.random.default_rng(3)
    em = ElevationMap(ElevationConfig(size_m=2.0, mahalanobis_gate=1e9, variance_growth_per_s=1e-2))
    em.track_blended("map_time")
    for k in range(12):
        t = 0.5 * k
        em.move_to((0.1 * k, 0.0))
        x0, y0 = em.origin
        xy = np.column_stack([rng.uniform(x0, x0 + 2.0, 400), rng.uniform(y0, y0 + 2.0, 400)])
        pts = np.column_stack([xy, np.full(len(xy), t)])
        em.update_world(pts, rng.uniform(0.5, 3.0, len(xy)), time=t, blend={"map_time": t})
    known = np.isfinite(em.elevation)
    assert known.sum() > 100
    np.testing.assert_allclose(em.blended["map_time"][known], em.elevation[known], rtol=0, atol=1e-9)
    assert np.isnan(em.blended["map_time"][~known]).all()
    # the latest frames weigh most, but the earlier ones keep a share: blended times lie inside the frames' span
    assert 0.0 <= em.blended["map_time"][known].min() and em.blended["map_time"][known].max() <= 5.5


def test_blended_layers_need_a_value_each():
    import numpy as np
    import pytest

    from scout_env.mapping.elevation import ElevationMap

    em = ElevationMap()
    pts, depth = np.zeros((1, 3)), np.ones(1)
    em.update_world(pts, depth)  # nothing tracked, nothing to give
    em.track_blended("map_time", "map_heading_correction")
    with pytest.raises(ValueError, match=r"blend gives \['map_time'\], but the map tracks \['map_heading_correction', "
                                         r"'map_time'\]"):
        em.update_world(pts, depth, blend={"map_time": 1.0})
