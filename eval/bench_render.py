"""Benchmark of the pictures: a chase-camera frame of ScoutLocomotion-v0 and ScoutExplore-v0's map picture.

    python -m eval.bench_render [--repeats 5]

Mesa's EGL renders on the CPU here (MUJOCO_GL=egl, set by this script unless already set). The frame is
timed at two sizes, with and without shadows (the RenderConfig default is off); the baseline of each row is
the default 640 x 480 frame without shadows, measured in the same run. Best of --repeats after one warm-up.
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported

import numpy as np  # noqa: E402

from eval.cli import number  # noqa: E402
from eval.timing import best_of  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m eval.bench_render", description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=number(int, 1, True, "repeats"), default=5)
    args = ap.parse_args(argv)

    from scout_env.envs.locomotion import ScoutLocomotionEnv
    from scout_env.envs.render import ChaseCamera, RenderConfig, map_picture
    from scout_env.terrain import generate_terrain

    env = ScoutLocomotionEnv(terrain=generate_terrain(0))
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.array([0.5, 0.0, 0.0]))
    h = env.model.hfield_nrow[0]
    rows = []
    for label, cfg in (("640 x 480, no shadows (default)", RenderConfig()),
                       ("640 x 480, shadows", RenderConfig(shadows=True)),
                       ("320 x 240, no shadows", RenderConfig(width=320, height=240))):
        cam = ChaseCamera(env.model, cfg)
        rows.append((label, best_of(lambda: cam.render(env.data), args.repeats)))
        cam.close()
    base = rows[0][1]
    rng = np.random.default_rng(0)
    cost = rng.integers(0, 253, size=(640, 640)).astype(np.uint8)
    cost[:, :200] = 255
    t_map = best_of(lambda: map_picture(cost, (-32.0, -32.0), 0.1, (-13.0, 13.0, -13.0, 13.0),
                                        pose=(0.0, 0.0, 0.3), targets=rng.uniform(-10, 10, (60, 2)),
                                        roi_bounds=(-10, 10, -10, 10), px_per_cell=3), args.repeats)
    print(f"chase-camera frame of the Go2 on the {h} x {h} lunar hfield (MUJOCO_GL={os.environ['MUJOCO_GL']}), "
          f"best of {args.repeats}")
    print(f"{'what':<34}{'s per frame':>12}{'vs default':>12}")
    for label, t in rows:
        print(f"{label:<34}{t:>12.3f}{t / base:>11.2f}x")
    print(f"{'map picture, RoI-A (780 x 780)':<34}{t_map:>12.4f}{t_map / base:>11.3f}x")


if __name__ == "__main__":
    main()
