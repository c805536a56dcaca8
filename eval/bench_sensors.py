"""Benchmark: depth-sensor rays/s (ours vs mujoco.mj_multiRay, same scene, same rays) and the
real-time factor of ScoutLocomotion-v0, on one core.  `python -m eval.bench_sensors`"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import mujoco
import numpy as np

from eval.cli import number
from eval.timing import best_of
from scout_env.scene import build_model
from scout_env.sensors import DepthSensor, DepthSensorConfig
from scout_env.terrain import TerrainConfig, generate_terrain


def bench_rays(terrain, width, height):
    m = build_model(terrain)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    d.qpos[2] += float(terrain.height_at(np.zeros(1), np.zeros(1))[0]) + 0.05
    mujoco.mj_forward(m, d)
    cam = m.site("depth_camera").id
    pos, rot = d.site_xpos[cam].copy(), d.site_xmat[cam].reshape(3, 3).copy()
    sensor = DepthSensor(terrain, DepthSensorConfig(width=width, height=height))
    n = len(sensor.rays_camera)
    dirs = (sensor.rays_camera @ rot.T).ravel()
    dist, gid = np.zeros(n), np.zeros(n, np.int32)
    group = np.array([1, 0, 0, 0, 0, 0], np.uint8)
    t_ours = best_of(lambda: sensor.ranges(pos, rot))
    t_mj = best_of(lambda: mujoco.mj_multiRay(m, d, pos, dirs, group, 1, -1, gid, dist, None, n, 6.0))
    return n / t_ours, n / t_mj


def bench_env(controller, seconds):
    import gymnasium as gym
    import scout_env  # noqa: F401
    env = gym.make("scout_env/ScoutLocomotion-v0", controller=controller, terrain_seed=0)
    env.reset(seed=0)
    steps = int(seconds / 0.02)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(np.array([0.4, 0.0, 0.0], np.float32))
        if term or trunc:
            env.reset()
    return seconds / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=number(float, 0.0, False, "s simulated"), default=10.0,
                    help="simulated seconds per real-time-factor run")
    ap.add_argument("--controllers", nargs="*", default=["stance", "policy"])
    args = ap.parse_args()
    terrain = generate_terrain(0, TerrainConfig())
    print(f"terrain {terrain.heights.shape[0]}x{terrain.heights.shape[1]} samples at {terrain.resolution} m, one core\n")
    print(f"| rays/frame | ours (rays/s) | mj_multiRay (rays/s) | ratio |")
    print(f"|---|---|---|---|")
    for w, h in ((64, 48), (128, 96)):
        ours, mj = bench_rays(terrain, w, h)
        print(f"| {w * h} | {ours / 1e6:.2f} M | {mj / 1e6:.3f} M | {ours / mj:.1f}x |")
    print(f"\n| ScoutLocomotion-v0 controller | real-time factor (sim s / wall s) |")
    print(f"|---|---|")
    for c in args.controllers:
        try:
            print(f"| {c} | {bench_env(c, args.seconds):.1f}x |")
        except (FileNotFoundError, ImportError) as e:
            print(f"| {c} | not available: {e} |")


if __name__ == "__main__":
    main()
