"""The whole mapping chain on a synthetic slope with a rock, seen by a moving camera."""

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from scout_env.mapping import FusionConfig, MappingConfig, ProprioSample, TerrainMapper

SLOPE = math.radians(15.0)
GO2 = Path(__file__).resolve().parents[1] / "assets" / "go2.xml"


def terrain(x, y):
    rock = (x >= 3.0) & (x < 3.4) & (np.abs(y) < 0.2)
    return math.tan(SLOPE) * x + np.where(rock, 0.3, 0.0)


def frame(rng, robot_x, n=4000):
    """Terrain points in a wedge 0.5-4.5 m ahead of a camera 0.4 m above the robot."""
    cam = np.array([robot_x, 0.0, terrain(np.array(robot_x), np.array(0.0)) + 0.4])
    r = rng.uniform(0.5, 4.5, n)
    b = rng.uniform(-0.7, 0.7, n)
    x, y = robot_x + r * np.cos(b), r * np.sin(b)
    pts = np.column_stack([x, y, terrain(x, y)])
    depth = np.linalg.norm(pts - cam, axis=1)
    pts[:, 2] += rng.normal(size=n) * (0.002 + 0.005 * depth ** 2)
    return pts, depth


def test_chain_on_slope_with_rock():
    rng = np.random.default_rng(0)
    mapper = TerrainMapper(extent=(-2.0, 8.0, -4.0, 4.0))
    g = mapper.global_map
    observed, n_points, n_outliers = [], 0, 0
    for k in range(12):
        rx = 0.15 * k
        pts, depth = frame(rng, rx)
        upd = mapper.update_depth_world(pts, depth, robot_xy=(rx, 0.0), time=0.2 * k)
        assert upd.elevation.n_nonfinite == 0 and upd.elevation.n_off_map > 0  # 8 m map: some points fall off
        observed.append(int(g.observed.sum()))
        n_points += upd.elevation.n_points
        n_outliers += upd.elevation.n_outliers
    # consistent points pass the gate: ~0.1 % rejected here; without the sub-cell spread
    # (ElevationConfig.gate_cell_variance) a 15 deg slope's well-observed cells reject ~1.6 %
    assert n_outliers / n_points < 0.005
    assert all(b >= a for a, b in zip(observed, observed[1:])) and observed[-1] > observed[0]
    xs, ys = g.cell_centers()
    X, Y = np.meshgrid(xs, ys)
    truth = terrain(X, Y)
    obs = g.observed
    plane = obs & ((X < 2.6) | (X > 3.8) | (np.abs(Y) > 0.6)) & (X > 1.0) & (X < 4.0) & (np.abs(Y) < 1.5)
    # a cell's mean over a plane is its centre value; far cells (sigma ~0.1 m at 4.5 m) are noisy
    err = np.abs(g["elevation"] - truth)[plane]
    assert np.median(err) < 0.01 and np.percentile(err, 95) < 0.05
    slope = np.degrees(g["slope"][plane])
    # height noise adds to the gradient in quadrature, biasing slope up by ~0.5 deg here
    assert np.median(slope) == pytest.approx(15.0, abs=1.0)
    rock_edge = obs & (X > 2.9) & (X < 3.5) & (np.abs(Y) < 0.2)
    assert np.nanmax(g["roughness"][rock_edge]) > 0.05
    assert np.nanmin(g["traversability_geometric"][rock_edge]) < 0.8 * np.nanmedian(
        g["traversability_geometric"][plane])
    # derived layers exist exactly where T_g does
    tg_known = np.isfinite(g["traversability_geometric"])
    np.testing.assert_array_equal(np.isfinite(g["cost_nav"]), tg_known)
    np.testing.assert_array_equal(np.isfinite(g["traversability_combined"]), tg_known)
    assert not np.isfinite(g["elevation"][~obs]).any()


def test_proprio_updates_reach_the_global_map():
    m = mujoco.MjModel.from_xml_path(str(GO2))
    d = mujoco.MjData(m)
    d.qpos[:] = 0.0
    d.qpos[2], d.qpos[3] = 0.27, 1.0
    d.qpos[7:] = [0.0, 0.9, -1.8] * 4
    mujoco.mj_forward(m, d)
    feet = np.array([d.site(f"{leg}_foot").xpos for leg in ("FL", "FR", "RL", "RR")])
    cfg = MappingConfig(fusion=FusionConfig(t_p0=0.75, beta_plus=0.4, beta_minus=1.0))
    mapper = TerrainMapper(extent=(-1.0, 1.0, -1.0, 1.0), config=cfg)
    g = mapper.global_map
    g.update_layer("traversability_geometric", np.array([[10, 10]]), [0.5])
    info = {"joint_vel": np.zeros(12), "joint_torque": np.zeros(12), "foot_pos": feet, "foot_vel": np.zeros((4, 3)),
            "foot_contact": np.ones(4, bool), "qpos": d.qpos.copy(), "qvel": np.zeros(18), "qacc": np.zeros(18),
            "gravity": 1.62, "mass": 15.2064, "sensor_frame": False}
    step, upd = mapper.update_from_info(info, dt=0.02)
    assert upd is None and step.t_p == pytest.approx(1.0)
    assert g["traversability_proprio"][10, 10] == pytest.approx(1.0)
    # eq. 11 on the global map: 0.5 + 0.4 * (1 - 0.75)
    assert g["traversability_combined"][10, 10] == pytest.approx(0.6)
    assert g["cost_nav"][10, 10] == math.floor(253 * 0.4)
    assert ProprioSample.from_info(info, 0.02).gravity.tolist() == [0.0, 0.0, -1.62]


def test_chain_on_lunar_dem_with_depth_sensor():
    """D455-like sensor over a seeded lunar DEM: mapped layers against the DEM's own."""
    from scout_env.mapping import geometric_traversability
    from scout_env.sensors import DepthSensor
    from scout_env.terrain import TerrainConfig, generate_terrain

    terr = generate_terrain(3, TerrainConfig(size=30.0))
    sensor = DepthSensor(terr)
    mapper = TerrainMapper(extent=(-15.0, 15.0, -15.0, 15.0))
    rng = np.random.default_rng(0)
    pitch = np.radians(25.0)
    r_pitch = np.array([[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0], [-np.sin(pitch), 0, np.cos(pitch)]])
    for k in range(60):
        x, y, yaw = -8.0 + 0.2 * k, 0.5 * np.sin(0.4 * k), 0.1 * np.cos(0.2 * k)
        z = float(terr.height_at(np.array([x]), np.array([y]))[0]) + 0.35
        r_yaw = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        pts, depth, _ = sensor.capture(np.array([x, y, z]), r_yaw @ r_pitch, rng)
        mapper.update_depth_world(pts, depth, (x, y), time=0.2 * k)
    g = mapper.global_map
    xs, ys = g.cell_centers()
    X, Y = np.meshgrid(xs, ys)
    obs = g.observed
    assert obs.sum() > 3000
    err = g["elevation"][obs] - terr.height_at(X[obs], Y[obs])
    assert np.median(np.abs(err)) < 0.01 and abs(np.median(err)) < 0.003
    # the same filters on the DEM sampled at cell centres are the reference
    ref = geometric_traversability(terr.height_at(X.ravel(), Y.ravel()).reshape(X.shape), 0.1)
    ds = np.degrees(np.abs(g["slope"][obs] - ref["slope"][obs]))
    assert np.median(ds) < 2.0
    tg, tg_ref = g["traversability_geometric"][obs], ref["traversability_geometric"][obs]
    assert abs(tg.mean() - tg_ref.mean()) < 0.02 and np.median(np.abs(tg - tg_ref)) < 0.03
