"""Side-by-side rollout of one policy in both training backends (MJX and C MuJoCo), on the CPU.

    python -m train.compare_backends --policy policies/ckpt/go2_moon_run2_it697.pt [--policy OTHER.pt ...]
        [--num-envs 64] [--steps 750] [--level 4] [--seed 0]

Same recipe (train/config.py defaults), same curriculum level for every env, the actor's mean action
(no sampling), each backend's own domain randomisation, noise and pushes. Prints, per policy and
backend, the mean of every logged term over the rollout (reward terms per second, tracking errors,
mechanical power, falls): a gap between the backends is a difference in what PPO optimises on each.
MJX runs on the CPU here (slow, ~1 min to compile); keep the batch small.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m train.compare_backends", description=__doc__.split("\n")[0])
    p.add_argument("--policy", type=Path, action="append", required=True, help="train.locomotion checkpoint (repeatable)")
    p.add_argument("--num-envs", type=int, default=64,
                   help="robots per backend and policy (MJX compiles and runs on the CPU here: keep it small)")
    p.add_argument("--steps", type=int, default=750, help="control steps (50 Hz)")
    p.add_argument("--level", type=int, default=4, help="curriculum level of every env")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of both backends' domain randomisation, commands, noise and pushes (the terrain is fixed)")
    p.add_argument("--backends", nargs="+", choices=("mjx", "mujoco"), default=["mjx", "mujoco"])
    a = p.parse_args(argv)
    for name in ("num_envs", "steps"):
        if getattr(a, name) < 1:
            p.error(f"--{name.replace('_', '-')} {getattr(a, name)}: must be >= 1")
    for path in a.policy:
        if not path.is_file():
            p.error(f"--policy {path}: no such checkpoint")
    a.checkpoints = _load_checkpoints(p, a.policy)  # main uses them
    return a


def _load_checkpoints(p: argparse.ArgumentParser, paths: list[Path]) -> dict[str, dict]:
    """path -> train.locomotion checkpoint; a usage error naming a file that is not one (e.g. an exported policy)."""
    from train.export import load_checkpoint  # imports torch
    try:
        return {str(path): load_checkpoint(path) for path in paths}
    except ValueError as e:
        p.error(f"--policy {e}")


def rollout(venv, actor, steps: int) -> dict:
    """Means over `steps` control steps of every log term, with the actor's mean action."""
    import numpy as np
    import torch
    sums: dict[str, float] = {}
    obs = venv.get_observations()
    with torch.no_grad():
        for _ in range(steps):
            act = actor(obs["policy"].to("cpu").float())
            obs, _, _, extras = venv.step(act.to(venv.device))
            for k, v in extras["log"].items():
                sums[k] = sums.get(k, 0.0) + float(np.asarray(v.cpu()))
    return {k: v / steps for k, v in sums.items()}


def main(argv=None) -> int:
    a = parse_args(argv)
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    from train.config import GRAVITY, EnvConfig, TrainConfig
    from train.export import actor_from_checkpoint
    cfg = TrainConfig(env=EnvConfig(gravity=GRAVITY["moon"]))
    levels = [a.level] * a.num_envs
    if not 0 <= a.level < cfg.terrain.levels:
        raise SystemExit(f"--level {a.level}: must be in [0, {cfg.terrain.levels - 1}]")
    actors = {name: actor_from_checkpoint(ckpt) for name, ckpt in a.checkpoints.items()}
    results: dict[tuple[str, str], dict] = {}
    for backend in a.backends:
        for name, actor in actors.items():
            t0 = time.time()
            if backend == "mjx":
                from train.mjx_env import MjxLocomotionEnv
                from train.vecenv import MjxVecEnv
                venv = MjxVecEnv(MjxLocomotionEnv(cfg, a.num_envs, seed=a.seed), "cpu", seed=a.seed, levels=levels)
            else:
                from train.mujoco_env import MujocoLocomotionEnv
                from train.vecenv import MujocoVecEnv
                venv = MujocoVecEnv(MujocoLocomotionEnv(cfg, a.num_envs, seed=a.seed), levels=levels)
            results[(backend, name)] = rollout(venv, actor, a.steps)
            print(f"[compare] {backend} {name}: {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    keys = sorted({k for r in results.values() for k in r})
    cols = list(results)
    print("| term | " + " | ".join(f"{b} {Path(n).stem}" for b, n in cols) + " |")
    print("| --- |" + " --- |" * len(cols))
    for k in keys:
        print(f"| {k} | " + " | ".join(f"{results[c].get(k, float('nan')):.5g}" for c in cols) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
