"""Benchmark of the mapping chain on one core.  `python -m eval.bench_mapping`

Rows: elevation update (points/s, numba sequential eq. 1 vs a numpy information-form batch),
geometric traversability on a 400 x 400 map (numba + OpenCV vs numpy only), and ms per sensor
frame for the whole chain (transform + elevation update + traversability of the local map +
merge into the global map), and scan-to-map registration of a frame against scipy's least_squares, each with
its baseline measured in the same run.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from eval.cli import number  # noqa: E402
from eval.timing import best_of  # noqa: E402
from scout_env.mapping import (ElevationConfig, ElevationMap, GlobalGridMap, ProprioSample,  # noqa: E402
                               TerrainMapper, geometric_traversability, geometric_traversability_numpy,
                               gravito_inertial_acceleration, measurement_variance, stability_margin,
                               stability_margin_numpy)
from scout_env.mapping.elevation import fuse_batch_numpy  # noqa: E402

cv2.setNumThreads(1)


def terrain_height(x, y):
    return 0.3 * np.sin(0.8 * x) * np.cos(0.6 * y) + 0.05 * np.sin(5.0 * x + 2.0 * y)


def camera_pose(yaw=0.3):
    """Camera 0.35 m up, pitched 30 deg down; sensor frame x forward, y left, z up."""
    pitch = np.radians(30.0)
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    r_yaw = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    r_pitch = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return np.array([0.2, -0.1, 0.35 + terrain_height(0.2, -0.1)]), r_yaw @ r_pitch


def synthetic_frame(n, rng):
    """n terrain points in a D455-like wedge 0.4-4 m ahead, expressed in the sensor frame."""
    pos, rot = camera_pose()
    rng_m = rng.uniform(0.4, 4.0, n)
    bearing = rng.uniform(-np.radians(43.5), np.radians(43.5), n)
    yaw = 0.3 + bearing
    x = pos[0] + rng_m * np.cos(yaw)
    y = pos[1] + rng_m * np.sin(yaw)
    z = terrain_height(x, y)
    world = np.column_stack([x, y, z])
    d = np.linalg.norm(world - pos, axis=1)
    world[:, 2] += rng.normal(size=n) * (0.002 + 0.005 * d * d)
    sensor = (world - pos) @ rot
    return sensor, pos, rot


def numpy_elevation_update(emap: ElevationMap, pts, pos, rot):
    """Baseline: transform, index, gate and fuse with numpy (information form, one batch)."""
    world = pts @ rot.T + pos
    depth = np.linalg.norm(pts, axis=1)
    x0, y0 = emap.origin
    cols = np.floor((world[:, 0] - x0) / emap.resolution).astype(np.int64)
    rows = np.floor((world[:, 1] - y0) / emap.resolution).astype(np.int64)
    n = emap.n_cells
    ok = np.all(np.isfinite(world), axis=1) & (rows >= 0) & (rows < n) & (cols >= 0) & (cols < n)
    cfg = emap.config
    h, v, _ = fuse_batch_numpy(emap.elevation, emap.variance, rows[ok], cols[ok], world[ok, 2],
                               measurement_variance(depth[ok], cfg.depth_noise), cfg.mahalanobis_gate ** 2,
                               cfg.gate_cell_variance)
    emap.elevation, emap.variance = h, v


def bench_points(n, repeats):
    """Fuse a fresh frame into a map that has already seen 5 frames (state reset before each run)."""
    rng = np.random.default_rng(0)
    warm = ElevationMap(ElevationConfig())
    for _ in range(5):
        warm.update(*synthetic_frame(n, rng))
    pts, pos, rot = synthetic_frame(n, rng)
    m = ElevationMap(ElevationConfig())

    def reset():
        m.elevation, m.variance = warm.elevation.copy(), warm.variance.copy()

    t_ours = best_of(lambda: m.update(pts, pos, rot), repeats, reset)
    reset()
    st = m.update(pts, pos, rot)
    t_base = best_of(lambda: numpy_elevation_update(m, pts, pos, rot), repeats, reset)
    return n / t_ours, n / t_base, st


def test_map(n=400, hole_fraction=0.0, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:n, 0:n] * 0.1
    h = terrain_height(x, y)
    if hole_fraction:
        h[rng.random(h.shape) < hole_fraction] = np.nan
    return h


def bench_traversability(h, repeats, normal):
    t_ours = best_of(lambda: geometric_traversability(h, 0.1, return_normal=normal), repeats)
    t_base = best_of(lambda: geometric_traversability_numpy(h, 0.1), repeats)
    return t_ours * 1e3, t_base * 1e3


MERGED = ("elevation", "traversability_geometric", "slope", "roughness")


def chain(emap, gmap, pts, pos, rot, numpy_only):
    if numpy_only:
        numpy_elevation_update(emap, pts, pos, rot)
        tr = geometric_traversability_numpy(emap.elevation, emap.resolution)
    else:
        emap.update(pts, pos, rot)
        tr = geometric_traversability(emap.elevation, emap.resolution, return_normal=False)
    local = {"elevation": emap.elevation, "traversability_geometric": tr["traversability_geometric"],
             "slope": tr["slope"], "roughness": tr["roughness"]}
    gmap.merge_local(local, emap.origin, emap.resolution)


def bench_chain(n, repeats, size_m):
    rng = np.random.default_rng(1)
    pts, pos, rot = synthetic_frame(n, rng)
    out = []
    for numpy_only in (False, True):
        emap = ElevationMap(ElevationConfig(size_m=size_m))
        gmap = GlobalGridMap(extent=(-20.0, 20.0, -20.0, 20.0), resolution=0.1)
        out.append(best_of(lambda: chain(emap, gmap, pts, pos, rot, numpy_only), repeats) * 1e3)
    return out


def bench_margin(repeats):
    """Stability margin of one 4-foot support (numba kernel vs the numpy/SVD reference), in us."""
    feet = np.array([[0.19, 0.14, 0.0], [0.19, -0.14, 0.0], [-0.19, 0.14, 0.0], [-0.19, -0.14, 0.0]])
    com = np.array([0.01, -0.02, 0.25])
    a_gia = gravito_inertial_acceleration([0.0, 0.0, -1.62], [0.3, -0.1, 0.05])
    n = 200
    t_ours = best_of(lambda: [stability_margin(com, a_gia, feet) for _ in range(n)], repeats) / n
    t_base = best_of(lambda: [stability_margin_numpy(com, a_gia, feet) for _ in range(n)], repeats) / n
    return t_ours * 1e6, t_base * 1e6


def bench_proprio_step(repeats):
    """TerrainMapper.update_proprio (estimator + attribution + T_c/C_nav refresh), ms per control step."""
    import mujoco

    from scout_env.scene import asset_path

    m = mujoco.MjModel.from_xml_path(str(asset_path("go2.xml")))
    d = mujoco.MjData(m)
    d.qpos[:] = m.key("home").qpos if m.nkey else d.qpos
    mujoco.mj_forward(m, d)
    feet = np.array([d.site(f"{leg}_foot").xpos for leg in ("FL", "FR", "RL", "RR")])
    mapper = TerrainMapper(extent=(-20.0, 20.0, -20.0, 20.0))
    n = 200

    def run():
        for k in range(n):
            qpos = d.qpos.copy()
            qpos[0] = 0.008 * k
            contact = np.array([1, 0, 0, 1], bool) if (k // 12) % 2 else np.array([0, 1, 1, 0], bool)
            mapper.update_proprio(ProprioSample(joint_vel=np.ones(12), joint_torque=np.ones(12), foot_pos_world=feet,
                                                foot_vel_world=np.zeros((4, 3)), foot_contact=contact, qpos=qpos,
                                                qvel=np.zeros(18), qacc=np.zeros(18), dt=0.02, gravity=1.62))

    return best_of(run, max(3, repeats // 4)) / n * 1e3


def bench_registration(repeats, frames: int = 10):
    """Scan-to-map registration of a 3,072-point frame (register_to_elevation, noise-weighted) vs scipy's
    least_squares with a Huber loss on a RegularGridInterpolator of the same map: ms per frame (the first
    frame), and the RMS offset error [mm] of each over `frames` noisy frames."""
    from scipy.interpolate import RegularGridInterpolator
    from scipy.optimize import least_squares

    from scout_env.mapping import register_to_elevation

    res, n = 0.1, 120
    c = -6.0 + (np.arange(n) + 0.5) * res
    x, y = np.meshgrid(c, c)
    heights, counts = terrain_height(x, y).astype(np.float32), np.full((n, n), 5, np.int32)
    surface = RegularGridInterpolator((c, c), heights.astype(np.float64), bounds_error=False, fill_value=np.nan)
    true = np.array([0.03, -0.02, 0.01])

    def frame(k):
        pts, pos, rot = synthetic_frame(3_072, np.random.default_rng(100 + k))
        world = pts @ rot.T + pos - true
        return world, 0.002 + 0.005 * np.sum((world + true - pos) ** 2, axis=1)  # synthetic_frame's noise model

    def ours(world, sigma):
        return register_to_elevation(world, heights, counts, (-6.0, -6.0), res, sigma=sigma).offset

    def scipy_fit(world, sigma):
        def resid(t):
            return np.nan_to_num(world[:, 2] + t[2] - surface(np.c_[world[:, 1] + t[1], world[:, 0] + t[0]]))
        return least_squares(resid, np.zeros(3), loss="huber", f_scale=0.05).x

    rms = []
    for fit in (ours, scipy_fit):
        err = np.array([fit(*frame(k)) - true for k in range(frames)])
        rms.append(float(np.sqrt(np.mean(err ** 2))) * 1e3)
    world, sigma = frame(0)
    t_ours = best_of(lambda: ours(world, sigma), repeats) * 1e3
    t_base = best_of(lambda: scipy_fit(world, sigma), max(3, repeats // 4)) * 1e3
    return t_ours, t_base, rms[0], rms[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=number(int, 1, True, "timed repeats"), default=20)
    args = ap.parse_args(argv)
    r = args.repeats
    rows = []
    notes = []
    for n in (3_072, 10_000, 1_000_000):
        ours, base, st = bench_points(n, r if n < 1_000_000 else max(3, r // 5))
        rows.append((f"elevation update, {n:,} pts (M pts/s)", ours / 1e6, base / 1e6, ours / base))
        notes.append(f"  {n:,} pts: {st.n_fused} fused, {st.n_new} new cells, {st.n_outliers} outliers, "
                     f"{st.n_off_map} off the 8 m map")
    for label, h in (("400x400, dense", test_map()), ("400x400, 5% holes", test_map(hole_fraction=0.05))):
        ours, base = bench_traversability(h, r, normal=False)
        rows.append((f"traversability {label} (ms)", ours, base, base / ours))
    ours, base = bench_traversability(test_map(hole_fraction=0.05), r, normal=True)
    rows.append(("  same, with normals (ms)", ours, base, base / ours))
    for n in (3_072, 10_000):
        ours, base = bench_chain(n, r, 8.0)
        rows.append((f"chain per frame, {n:,} pts, 8 m map (ms)", ours, base, base / ours))
    ours, base = bench_chain(10_000, r, 12.0)
    rows.append(("chain per frame, 10,000 pts, 12 m map (ms)", ours, base, base / ours))
    ours, base = bench_margin(r)
    rows.append(("stability margin, 4 feet (us)", ours, base, base / ours))
    rows.append(("proprio update per control step (ms)", bench_proprio_step(r), float("nan"), float("nan")))
    ours, base, err_ours, err_base = bench_registration(r)
    rows.append(("scan-to-map registration, 3,072 pts (ms)", ours, base, base / ours))
    notes.append(f"registration: RMS offset error over 10 noisy frames, ours {err_ours:.1f} mm, scipy {err_base:.1f} mm")

    print(f"mapping benchmark, one core (best of {r}); ratio = speed-up over the numpy baseline")
    w = max(len(row[0]) for row in rows)
    print(f"{'':{w}}  {'ours':>10}  {'numpy':>10}  {'ratio':>7}")
    for name, ours, base, ratio in rows:
        if np.isnan(base):
            print(f"{name:{w}}  {ours:10.3f}  {'-':>10}  {'-':>7}")
        else:
            print(f"{name:{w}}  {ours:10.3f}  {base:10.3f}  {ratio:6.1f}x")
    print("elevation frames (6th frame into a map that saw 5):")
    print("\n".join(notes))
    print("numpy baseline: elevation in information form with numpy (one batch, gated against the pre-frame map);")
    print("traversability with numpy/scipy/OpenCV only (harmonic fill by scipy sparse direct solve);")
    print("stability margin by numpy SVD + Python hull; the proprio step has no baseline (-);")
    print("registration by scipy.optimize.least_squares (Huber loss) on a RegularGridInterpolator of the map.")


if __name__ == "__main__":
    main()
