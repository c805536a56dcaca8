"""Depth sensor (D455-like) against the DEM and against MuJoCo's own ray caster."""
import dataclasses

import mujoco
import numpy as np
import pytest

from scout_env.mapping.config import ElevationConfig
from scout_env.scene import build_model
from scout_env.sensors import DepthSensor, DepthSensorConfig, camera_ray_directions
from scout_env.terrain import TerrainConfig, flat_terrain, generate_terrain


@pytest.fixture(scope="module")
def terrain():
    return generate_terrain(5, TerrainConfig(size=16.0, resolution=0.05))


def look_down_pose(terrain, x=0.0, y=0.0, height=0.35, pitch=np.deg2rad(25)):
    z = float(terrain.height_at(np.array([x]), np.array([y]))[0]) + height
    c, s = np.cos(pitch), np.sin(pitch)
    return np.array([x, y, z]), np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # camera x pitched down


def test_ray_grid_matches_field_of_view():
    cfg = DepthSensorConfig(width=9, height=7, pattern="grid")
    d = camera_ray_directions(cfg)
    assert d.shape == (63, 3) and np.allclose(np.linalg.norm(d, axis=1), 1)
    yaw = np.rad2deg(np.arctan2(d[:, 1], d[:, 0]))
    pitch = np.rad2deg(np.arctan2(d[:, 2], d[:, 0]))
    assert yaw.max() == pytest.approx(43.5) and yaw.min() == pytest.approx(-43.5)
    assert pitch.max() == pytest.approx(29.0) and pitch.min() == pytest.approx(-29.0)


def test_points_lie_on_the_dem(terrain):
    sensor = DepthSensor(terrain, DepthSensorConfig(noise_sigma0=0.0, noise_k=0.0))
    pts, depth, n_invalid = sensor.capture(*look_down_pose(terrain))
    assert len(pts) > 1000 and n_invalid + len(pts) == sensor.config.n_rays
    assert np.abs(pts[:, 2] - terrain.height_at(pts[:, 0], pts[:, 1])).max() < 1e-3
    r = np.linalg.norm(pts - look_down_pose(terrain)[0], axis=1)
    assert r.min() >= 0.4 and r.max() <= 6.0


def test_flat_ground_range_is_analytic():
    t = flat_terrain(size=20.0, resolution=0.05)
    sensor = DepthSensor(t, DepthSensorConfig(noise_sigma0=0.0, noise_k=0.0))
    pos, rot = np.array([0.0, 0.0, 0.5]), np.eye(3)
    dirs = sensor.rays_camera @ rot.T
    r = sensor.ranges(pos, rot)
    down = dirs[:, 2] < -0.1
    np.testing.assert_allclose(r[down], 0.5 / -dirs[down, 2], rtol=1e-4)
    assert np.all(np.isinf(r[dirs[:, 2] >= 0]))   # rays at or above the horizon never hit flat ground


def test_agrees_with_mujoco_multiray_and_never_hits_the_robot(terrain):
    m = build_model(terrain)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    d.qpos[2] += float(terrain.height_at(np.zeros(1), np.zeros(1))[0]) + 0.05
    mujoco.mj_forward(m, d)
    cam = m.site("depth_camera").id
    pos, rot = d.site_xpos[cam].copy(), d.site_xmat[cam].reshape(3, 3).copy()
    sensor = DepthSensor(terrain, DepthSensorConfig(width=32, height=24))
    ours = sensor.ranges(pos, rot)
    dirs = (sensor.rays_camera @ rot.T).ravel()
    n = sensor.config.n_rays
    dist, gid = np.zeros(n), np.zeros(n, np.int32)
    terrain_id = m.geom("terrain").id
    # all geom groups: MuJoCo's ray caster hits the robot's own head from the camera site
    mujoco.mj_multiRay(m, d, pos, dirs, None, 1, -1, gid, dist, None, n, 6.0)
    assert np.any((gid >= 0) & (gid != terrain_id))
    # terrain group only: the reference for our heightfield marcher
    mujoco.mj_multiRay(m, d, pos, dirs, np.array([1, 0, 0, 0, 0, 0], np.uint8), 1, -1, gid, dist, None, n, 6.0)
    hit_terrain = (gid == terrain_id) & np.isfinite(ours)
    assert hit_terrain.sum() > 0.5 * n
    # the grid rays agree everywhere; the far band's rays graze the ground at 4-6 m, where a ray that
    # skims a crest of the bilinear surface can pass over MuJoCo's triangulated one (and vice versa)
    n_grid = dataclasses.replace(sensor.config, pattern="grid").n_rays
    g = hit_terrain[:n_grid]
    np.testing.assert_allclose(ours[:n_grid][g], dist[:n_grid][g], atol=0.02)
    assert np.mean(np.abs(ours[hit_terrain] - dist[hit_terrain]) <= 0.02) > 0.99
    pts = pos + ours[np.isfinite(ours), None] * (sensor.rays_camera[np.isfinite(ours)] @ rot.T)
    local = (pts - d.xpos[1]) @ d.xmat[1].reshape(3, 3)
    inside_body = (np.abs(local[:, 0]) < 0.35) & (np.abs(local[:, 1]) < 0.2) & (local[:, 2] > -0.05)
    assert not inside_body.any()


def test_interleaved_rays_equal_one_ray_at_a_time(terrain):
    """raycast_heightfield marches RAY_LANES rays side by side; each must come out as if cast alone."""
    from scout_env.sensors.depth import RAY_LANES, raycast_heightfield
    sensor = DepthSensor(terrain)
    pos, rot = look_down_pose(terrain, x=1.0, y=-2.0, pitch=np.deg2rad(10))  # hits, misses and max-range rays
    dirs = np.ascontiguousarray(sensor.rays_camera[::5] @ rot.T)
    args = (sensor._heights, *map(float, terrain.origin), float(terrain.resolution), pos)
    together = raycast_heightfield(*args, dirs, 6.0, sensor._step)
    alone = np.array([raycast_heightfield(*args, dirs[k:k + 1].copy(), 6.0, sensor._step)[0] for k in range(len(dirs))])
    assert len(dirs) > 10 * RAY_LANES and np.isfinite(together).any() and np.isinf(together).any()
    np.testing.assert_array_equal(together, alone)


def test_noise_grows_with_depth_squared(terrain):
    cfg = DepthSensorConfig()
    assert cfg.noise_std(np.array([4.0]))[0] == pytest.approx(cfg.noise_sigma0 + 16 * cfg.noise_k)
    sensor = DepthSensor(flat_terrain(size=20.0, resolution=0.05), cfg)
    rot = np.array([[0, 0, 1.0], [0, 1, 0], [-1.0, 0, 0]])  # looking straight down
    dir_z = (sensor.rays_camera @ rot.T)[:, 2]
    rng = np.random.default_rng(0)
    spread = {}
    for h in (1.0, 3.0):
        pos = np.array([0.0, 0.0, h])
        clean = sensor.ranges(pos, rot)
        valid = np.isfinite(clean) & (clean >= cfg.min_range)
        # the ground is z = 0: a point's z error is its range error times the ray's z component
        z = np.array([sensor.capture(pos, rot, rng, keep_invalid=True)[0][valid, 2] for _ in range(20)])
        z_clean = h + clean[valid] * dir_z[valid]
        np.testing.assert_allclose(z_clean, 0.0, atol=3e-4)  # the ray-caster's bisection: < 0.3 mm
        standardised = z / (cfg.noise_std(clean[valid]) * np.abs(dir_z[valid]))
        assert standardised.std() == pytest.approx(1.0, abs=0.03) and abs(standardised.mean()) < 0.03
        spread[h] = (z / np.abs(dir_z[valid])).std(axis=0).mean()  # range-noise std, averaged over rays
    # sigma0 + k d^2: about (0.002 + 9 * 0.005) / (0.002 + 0.005) ~ 6 times the noise 3 m down as 1 m down
    # (the rays' slant ranges are a little longer than h); a linear law would give ~2.4
    ratio_d2 = (cfg.noise_sigma0 + cfg.noise_k * 9) / (cfg.noise_sigma0 + cfg.noise_k)
    assert spread[3.0] / spread[1.0] == pytest.approx(ratio_d2, rel=0.2)


@pytest.mark.parametrize("kw,msg", [(dict(width=0), "width"), (dict(hfov_deg=190), "hfov_deg"),
                                    (dict(min_range=7.0), "min_range"), (dict(rate_hz=0), "rate_hz")])
def test_bad_config_names_the_value(kw, msg):
    with pytest.raises(ValueError, match=msg):
        DepthSensorConfig(**kw)


def _cells_hit(pts, res=0.1):
    return set(zip(np.floor(pts[:, 0] / res).astype(int), np.floor(pts[:, 1] / res).astype(int)))


def test_ground_pattern_uses_full_resolution_pixels_and_covers_the_far_field():
    flat = flat_terrain(size=24.0)
    grid_cfg = DepthSensorConfig(noise_sigma0=0.0, noise_k=0.0, pattern="grid")
    ground_cfg = DepthSensorConfig(noise_sigma0=0.0, noise_k=0.0, pattern="ground")
    d = camera_ray_directions(ground_cfg)
    assert np.allclose(np.linalg.norm(d, axis=1), 1)
    u, v = d[:, 1] / d[:, 0], d[:, 2] / d[:, 0]
    tu, tv = np.tan(np.deg2rad(43.5)), np.tan(np.deg2rad(29.0))
    assert np.abs(u).max() <= tu + 1e-9 and np.abs(v).max() <= tv + 1e-9   # inside the 87 x 58 deg field of view
    band = v < np.sort(np.unique(np.round(v, 9)))[-ground_cfg.height // 2]  # well below the grid rows
    px = (u[band] + tu) / (2 * tu / 848) - 0.5                     # ground rays sit on D455 pixel centres
    assert np.allclose(px, np.round(px), atol=1e-6)
    # nominal mount on flat ground: hits one cell apart; the 3-6 m band seen ~10x better than by the grid
    pos, rot = look_down_pose(flat, x=0.037, y=0.061, height=ground_cfg.mount_height_m)  # off the cell edges
    out = {}
    for name, cfg in (("grid", grid_cfg), ("ground", ground_cfg)):
        pts, _, _ = DepthSensor(flat, cfg).capture(pos, rot)
        r = np.hypot(pts[:, 0] - pos[0], pts[:, 1] - pos[1])
        out[name] = {"near": _cells_hit(pts[(r > 1) & (r < 3)]), "far": _cells_hit(pts[(r > 3) & (r < 5.5)])}
    ideal = lambda lo, hi: np.deg2rad(87) / 2 * (hi ** 2 - lo ** 2) / 0.01
    assert len(out["ground"]["near"]) > 0.85 * ideal(1, 3)
    assert len(out["ground"]["far"]) > 0.75 * ideal(3, 5.5)
    assert len(out["ground"]["far"]) > 5 * len(out["grid"]["far"])
    assert DepthSensor(flat, ground_cfg).config.n_rays < 1.2 * grid_cfg.n_rays   # about the same ray budget


def test_grid_far_band_ends_at_the_local_map_edge():
    flat = flat_terrain(size=24.0)
    cfg = DepthSensorConfig(noise_sigma0=0.0, noise_k=0.0, pattern="grid+far")
    grid = DepthSensorConfig(noise_sigma0=0.0, noise_k=0.0, pattern="grid")
    # hits beyond the world-aligned local map are never fused: the band stops at its corner
    assert cfg.ground_max_m == pytest.approx(ElevationConfig().size_m / 2 * np.sqrt(2), abs=0.01)
    assert np.allclose(camera_ray_directions(cfg)[:grid.n_rays], camera_ray_directions(grid))  # the grid, then the band
    pos, rot = look_down_pose(flat, x=0.037, y=0.061, height=cfg.mount_height_m)  # camera faces +x
    pts, _, _ = DepthSensor(flat, cfg).capture(pos, rot, keep_invalid=True)
    x, y = pts[grid.n_rays:, 0] - pos[0], pts[grid.n_rays:, 1] - pos[1]
    assert np.isfinite(x).all()  # every band ray returns (none beyond max_range)
    assert x.min() > cfg.ground_min_m - 0.1 and np.hypot(x, y).max() < cfg.ground_max_m + 0.1
    # one frame hits many more 0.1 m cells of the 3-4 m band than the grid alone
    grid_pts, _, _ = DepthSensor(flat, grid).capture(pos, rot)
    gx = grid_pts[:, 0] - pos[0]
    band_cells = _cells_hit(pts[grid.n_rays:][(x > 3) & (x < 4)])
    assert len(band_cells) > 5 * len(_cells_hit(grid_pts[(gx > 3) & (gx < 4)]))
    assert cfg.n_rays < 1.6 * grid.n_rays
    with pytest.raises(ValueError, match="ground_max_m"):
        DepthSensorConfig(ground_min_m=4.0, ground_max_m=3.0)


def test_ground_pattern_mount_matches_the_robot_model():
    from scout_env.scene import build_model as build
    m = build(flat_terrain(size=8.0))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    cam = m.site("depth_camera").id
    cfg = DepthSensorConfig()
    ground_below_feet = d.site_xpos[m.site("FL_foot").id][2] - 0.022
    assert d.site_xpos[cam][2] - ground_below_feet == pytest.approx(cfg.mount_height_m, abs=0.02)
    fwd = d.site_xmat[cam].reshape(3, 3)[:, 0]
    assert np.rad2deg(np.arcsin(-fwd[2])) == pytest.approx(cfg.mount_pitch_deg, abs=0.5)
