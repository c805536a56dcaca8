"""Train the Go2 velocity-tracking policy: MJX physics (JAX) + rsl-rl-lib PPO (torch), joined by DLPack.

    python -m train.locomotion --gravity moon --num-envs 4096 --iterations 1500 --out runs/moon \
        [--resume runs/moon/model.pt] [--device cuda] [--seed 0] [--max-minutes 8]

Without a GPU, `--backend mujoco` runs the same task on C MuJoCo (`train/mujoco_env.py`, physics in
`mujoco.rollout` threads, PPO on CPU torch); checkpoints are interchangeable between the backends:
    python -m train.locomotion --backend mujoco --num-envs 512 --out runs/moon_cpu --resume ...

`--iterations` is the *total* iteration target: a resumed run continues from the checkpoint's
iteration (and curriculum levels) up to it, so a long run splits into several shorter commands
(`--max-minutes` stops cleanly, saves, and exits 0). Writes DIR/model.pt (rsl-rl checkpoint plus
`infos`: curriculum levels, env steps, wall time, recipe) and TensorBoard events in DIR.

Several processes (one MJX batch of --num-envs each, gradients averaged; see train/distributed.py):
    torchrun --nproc_per_node 4 -m train.locomotion --distributed --device cuda --num-envs 4096 ...
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import math
import os
import sys
import time
from pathlib import Path


class _BudgetReached(Exception):
    """Raised from the iteration callback when --max-minutes is used up."""


def _float_field_override(config_name: str, refused: dict[str, str] | None = None, also: tuple[str, ...] = ()):
    """argparse type for 'name=value' -> (name, value), for a float field of train.config's `config_name` class.

    `refused`: field -> why it may not be overridden here (e.g. another option sets it); `also`: other names the
    caller parses itself, listed among the allowed ones in the error."""
    refused = refused or {}

    def parse(text: str) -> tuple[str, float | None]:
        import train.config
        cls = getattr(train.config, config_name)
        fields = [f.name for f in dataclasses.fields(cls) if f.type in (float, "float", "float | None")]
        optional = {f.name for f in dataclasses.fields(cls) if f.type == "float | None"}
        name, sep, value = text.partition("=")
        name = name.strip()
        if not sep:
            raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=VALUE")
        if name in refused:
            raise argparse.ArgumentTypeError(f"{name}={value}: {refused[name]}")
        if name not in fields:
            allowed = [f for f in fields if f not in refused] + list(also)
            raise argparse.ArgumentTypeError(f"{name!r} is not a float field of {config_name}; one of {', '.join(allowed)}")
        if name in optional and value.strip().lower() == "none":  # an optional setting switched off
            return name, None
        try:
            v = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}={value!r}: not a number") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name}={value!r}: must be finite")
        return name, v
    parse.__name__ = f"{config_name} field"  # argparse names the type in its error messages
    return parse


def _terrain_field_override(text: str) -> tuple[str, object]:
    """argparse type for 'name=value' -> (name, value), for a float field of CurriculumTerrainConfig or its
    `column_types` (comma-separated terrain types, e.g. column_types=crater,pyramid,pit)."""
    from train.terrain_tiles import TERRAIN_TYPES
    name, sep, value = (part.strip() for part in text.partition("="))
    if name == "column_types" and sep:
        kinds = tuple(k.strip() for k in value.split(",") if k.strip())
        bad = [k for k in kinds if k not in TERRAIN_TYPES]
        if not kinds or bad:
            raise argparse.ArgumentTypeError(f"column_types={value!r}: {'unknown ' + str(bad) if bad else 'empty'}; "
                                             f"a comma-separated list of {', '.join(TERRAIN_TYPES)}")
        return name, kinds
    return _float_field_override("CurriculumTerrainConfig", also=("column_types",))(text)


_terrain_field_override.__name__ = "CurriculumTerrainConfig field"


def robot_collision_geoms() -> tuple[str, ...]:
    """Names of the Go2's geoms that can collide (the choices of --collide), in the MJCF's order."""
    from scout_env.scene import build_model
    m = build_model(None, "moon")
    names = (m.geom(i).name for i in range(m.ngeom) if m.geom_contype[i] or m.geom_conaffinity[i])
    return tuple(n for n in names if n and n != "terrain")  # the scene's ground, not the robot


def _with_defaults(stored: dict, defaults: dict) -> dict:
    """A checkpoint's stored config with fields added since it was written filled in from `defaults`."""
    out = dict(defaults)
    for k, v in stored.items():
        out[k] = _with_defaults(v, defaults[k]) if isinstance(v, dict) and isinstance(defaults.get(k), dict) else v
    return out


def parse_args(argv=None) -> argparse.Namespace:
    from eval.cli import DefaultsFormatter  # argparse only
    p = argparse.ArgumentParser(prog="python -m train.locomotion", description=__doc__.split("\n")[0],
                                formatter_class=DefaultsFormatter)
    p.add_argument("--gravity", choices=("moon", "earth"), default="moon", help="gravity of the training scene")
    p.add_argument("--num-envs", type=int, default=4096, help="parallel robots (per rank with --distributed)")
    p.add_argument("--iterations", type=int, default=1500,
                   help="total PPO iterations; a --resume continues up to this total")
    p.add_argument("--out", type=Path, required=True,
                   help="run folder: checkpoints model_<it>.pt, TensorBoard events, the log")
    p.add_argument("--resume", type=Path, default=None, help="checkpoint to continue from (its iteration, "
                   "curriculum levels, env steps and wall time carry on)")
    p.add_argument("--backend", choices=("mjx", "mujoco"), default="mjx",
                   help="physics: mjx (JAX, GPU) or mujoco (C MuJoCo threads on the CPU; implies --device cpu)")
    p.add_argument("--threads", type=int, default=None, help="--backend mujoco: physics threads (default: all cores)")
    p.add_argument("--device", choices=("cuda", "cpu"), default=None, help="default: cuda for mjx, cpu for mujoco")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial weights, commands and terrain levels")
    p.add_argument("--max-minutes", type=float, default=None, help="wall budget of this command, then save and exit")
    p.add_argument("--save-every", type=int, default=50, help="iterations between checkpoints")
    p.add_argument("--steps-per-env", type=int, default=None, help="override PPO rollout length")
    p.add_argument("--entropy-coef", type=float, default=None, help="override PPO's entropy bonus (train/config.py: 0.01)")
    p.add_argument("--learning-rate", type=float, default=None,
                   help="override PPO's learning rate (also after --resume, which otherwise keeps the checkpoint's)")
    p.add_argument("--fixed-lr", action="store_true",
                   help="fixed learning rate instead of the adaptive-KL schedule (with --resume and no "
                        "--learning-rate: the checkpoint's last rate)")
    p.add_argument("--critic-warmup", type=int, default=0, metavar="N",
                   help="first N iterations of this run: only the critic learns (actor, its std and its "
                        "observation normaliser frozen), e.g. to refit a critic to another backend's physics")
    p.add_argument("--tiny-terrain", action="store_true", help="2 x 2 tiles at 0.1 m (CPU smoke tests)")
    p.add_argument("--recipe", type=int, choices=(1, 2, 3), default=3,
                   help="3 (default): train/config.py as is; 2: the shipped run-2 policy's recipe (no turn-in-place "
                        "commands, 30 deg crater walls); 1: run 1's (as 2, and only the feet touch the ground, "
                        "no swing-foot clearance reward)")
    from train.config import PENALTY_WARMUP_ITERATIONS, PENALTY_WARMUP_SCALE
    p.add_argument("--penalty-scale", type=float, nargs="?", const=PENALTY_WARMUP_SCALE, default=None, metavar="S",
                   help="multiply every negative reward weight (not the fall penalty) by S in (0, 1] (S omitted: "
                        f"{PENALTY_WARMUP_SCALE}), applied after --recipe and before --reward: the first stage of a "
                        f"run from scratch, --penalty-scale --iterations {PENALTY_WARMUP_ITERATIONS}, then --resume "
                        "without it (train/config.py)")
    p.add_argument("--reward", action="append", default=[], metavar="NAME=VALUE", type=_float_field_override("RewardConfig"),
                   help="override one RewardConfig weight or target (repeatable), e.g. --reward energy=-6e-3; "
                        "applied after --recipe and stored in the checkpoint's config")
    # the checkpoint and the model card name the gravity by --gravity's value: an --env gravity would make them lie
    env_field = _float_field_override("EnvConfig", refused={"gravity": "use --gravity {moon,earth} (the checkpoint "
                                                            "and the model card record --gravity's name)"})
    p.add_argument("--env", action="append", default=[], metavar="NAME=VALUE", type=env_field,
                   help="override one float field of EnvConfig (repeatable), e.g. --env forward_command_prob=0.5 "
                        "(not gravity: --gravity sets it); "
                        "applied after --recipe and stored in the checkpoint's config")
    p.add_argument("--height-scan", action="store_true",
                   help="append the ground's height under a 10 x 7 grid around the base to the actor observation "
                        "(EnvConfig.height_scan; a --resume checkpoint without it is widened with zero weights on "
                        "the new inputs); stored in the checkpoint's config, so a resumed slice must repeat it")
    p.add_argument("--terrain", action="append", default=[], metavar="NAME=VALUE", type=_terrain_field_override,
                   help="override one float field of the curriculum terrain (repeatable), e.g. --terrain "
                        "crater_wall_deg=40, or its column types, --terrain column_types=crater,pyramid,pit; applied "
                        "after --recipe and --tiny-terrain and stored in the checkpoint's config (a resumed slice "
                        "must repeat it to train on the same ground)")
    p.add_argument("--collide", nargs="+", default=[], metavar="GEOM",
                   help="let these robot geoms touch the ground in training as well (EnvConfig.ground_contact_geoms; "
                        "by default only the feet and calves do, for MJX speed), e.g. --collide trunk head; stored "
                        "in the checkpoint's config, so a resumed slice must repeat it")
    p.add_argument("--quiet", action="store_true", help="no per-iteration progress bar")
    p.add_argument("--distributed", action="store_true",
                   help="one rank of a torchrun job (NCCL on cuda, gloo on cpu); --num-envs is per rank")
    args = p.parse_args(argv)
    if args.device is None:
        args.device = "cpu" if args.backend == "mujoco" else "cuda"
    if args.backend == "mujoco" and args.device != "cpu":
        p.error(f"--backend mujoco runs on the CPU; got --device {args.device}")
    if args.backend == "mujoco" and args.distributed:
        p.error("--distributed is for the mjx backend (one MJX batch per GPU)")
    if args.threads is not None and args.threads < 1:
        p.error(f"--threads {args.threads}: must be >= 1")
    if args.num_envs < 1:
        p.error(f"--num-envs {args.num_envs}: must be >= 1")
    if args.collide and (bad := [g for g in args.collide if g not in (known := robot_collision_geoms())]):
        p.error(f"--collide {' '.join(bad)}: not a colliding geom of the Go2; choose from {', '.join(known)}")
    if args.iterations < 1:
        p.error(f"--iterations {args.iterations}: must be >= 1")
    if args.entropy_coef is not None and not (math.isfinite(args.entropy_coef) and args.entropy_coef >= 0):
        p.error(f"--entropy-coef {args.entropy_coef}: must be finite and >= 0")
    if args.learning_rate is not None and not (math.isfinite(args.learning_rate) and args.learning_rate > 0):
        p.error(f"--learning-rate {args.learning_rate}: must be finite and > 0")
    if args.critic_warmup < 0:
        p.error(f"--critic-warmup {args.critic_warmup}: must be >= 0")
    if args.max_minutes is not None and not (math.isfinite(args.max_minutes) and args.max_minutes > 0):
        p.error(f"--max-minutes {args.max_minutes}: must be finite and > 0")
    if args.save_every < 1:
        p.error(f"--save-every {args.save_every}: must be >= 1 (iterations between checkpoints)")
    if args.steps_per_env is not None and args.steps_per_env < 1:
        p.error(f"--steps-per-env {args.steps_per_env}: must be >= 1")
    if args.seed < 0:
        p.error(f"--seed {args.seed}: must be >= 0")
    if args.resume is not None and not args.resume.is_file():
        p.error(f"--resume {args.resume}: no such checkpoint")
    if args.threads is not None and args.backend != "mujoco":
        p.error(f"--threads {args.threads}: only the mujoco backend has physics threads (got --backend {args.backend})")
    try:
        args.config = make_config(args)  # the configs' own checks, e.g. --reward tracking_sigma=0; main uses it
    except ValueError as e:
        p.error(str(e))
    args.resume_infos = _resume_infos(p, args.resume)  # read once, before main creates --out; main uses it
    return args


def _load_resume(runner, path: Path, actor_inputs: int, device) -> None:
    """runner.load of the --resume checkpoint; one with a narrower actor observation (run 4 resumed with
    --height-scan) is widened first (train.widen: the new inputs start with zero weight)."""
    import tempfile

    import torch

    from train.export import load_checkpoint
    from train.widen import input_size, widen_checkpoint

    ckpt = load_checkpoint(path)
    old = input_size(ckpt["actor_state_dict"])
    if old == actor_inputs:
        runner.load(str(path), map_location=device)
        return
    if old > actor_inputs:
        raise SystemExit(f"--resume {path}: its actor takes {old} observations, this recipe's {actor_inputs} "
                         f"(a height-scan checkpoint needs --height-scan)")
    with tempfile.TemporaryDirectory() as tmp:
        widened = Path(tmp) / "widened.pt"
        torch.save(widen_checkpoint(ckpt, actor_inputs), widened)
        runner.load(str(widened), map_location=device)
    print(f"[train] widened {path}'s observation {old} -> {actor_inputs} (new inputs start at zero weight)",
          flush=True)


def _resume_infos(p: argparse.ArgumentParser, resume: Path | None) -> dict:
    """The `infos` of the --resume checkpoint ({} without one); a usage error for a file that is not one."""
    if resume is None:
        return {}
    from train.export import load_checkpoint  # imports torch: only when resuming
    try:
        return load_checkpoint(resume).get("infos") or {}
    except ValueError as e:
        p.error(f"--resume {e}")


def default_jax_cache_dir() -> Path | None:
    """The checkout's .ckpt/jax_cache (git-ignored; kept between training slices on one machine), whatever the
    working directory; None for an installed package (no cache written into site-packages)."""
    repo = Path(__file__).resolve().parent.parent
    return repo / ".ckpt" / "jax_cache" if (repo / "pyproject.toml").is_file() else None


def _setup_jax_env(device: str) -> None:
    """Must run before jax is imported: platform, no GPU pre-allocation (torch shares the card), compile cache
    (a JAX_COMPILATION_CACHE_DIR set by the user wins)."""
    if device == "cpu":
        os.environ["JAX_PLATFORMS"] = "cpu"
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    cache = default_jax_cache_dir()
    if cache is not None:
        os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(cache))


def freeze_actor(actor, frozen: bool) -> None:
    """Freeze (or release) the actor's weights, its action std and its observation normaliser.

    Parameters without gradients are skipped by Adam and give PPO's KL estimate 0, so the adaptive learning
    rate holds still while only the critic is fitted."""
    for prm in actor.parameters():
        prm.requires_grad_(not frozen)
    if frozen:
        actor.update_normalization = lambda obs: None  # instance attribute shadows the method
    else:
        actor.__dict__.pop("update_normalization", None)


def make_config(args):
    from train.config import (FEET_CONTACT, GRAVITY, RECIPE2_CRATER_WALL_DEG, TINY_TERRAIN, EnvConfig, TrainConfig,
                              scale_penalties)
    env = EnvConfig(gravity=GRAVITY[args.gravity])
    cfg = TrainConfig(env=env)
    if args.recipe <= 2:
        env = dataclasses.replace(env, turn_in_place_prob=0.0)
        cfg = dataclasses.replace(cfg, env=env, terrain=dataclasses.replace(cfg.terrain, crater_wall_deg=RECIPE2_CRATER_WALL_DEG))
    if args.recipe == 1:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(env, ground_contact_geoms=FEET_CONTACT),
                                  reward=dataclasses.replace(cfg.reward, feet_clearance=0.0))
    if args.tiny_terrain:
        cfg = dataclasses.replace(cfg, terrain=TINY_TERRAIN)
    if args.penalty_scale is not None:
        cfg = dataclasses.replace(cfg, reward=scale_penalties(cfg.reward, args.penalty_scale))
    if args.reward:
        cfg = dataclasses.replace(cfg, reward=dataclasses.replace(cfg.reward, **dict(args.reward)))
    if args.env:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, **dict(args.env)))
    if args.height_scan:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, height_scan=True))
    if args.collide:
        geoms = tuple(dict.fromkeys(cfg.env.ground_contact_geoms + tuple(args.collide)))  # in order, once each
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, ground_contact_geoms=geoms))
    if args.terrain:
        cfg = dataclasses.replace(cfg, terrain=dataclasses.replace(cfg.terrain, **dict(args.terrain)))
    ppo = {"num_steps_per_env": args.steps_per_env, "entropy_coef": args.entropy_coef,
           "learning_rate": args.learning_rate, "schedule": "fixed" if args.fixed_lr else None}
    ppo = {k: v for k, v in ppo.items() if v is not None}
    if ppo:
        cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **ppo))
    return cfg


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.backend == "mjx":
        _setup_jax_env(args.device)
    t_start = time.time()

    import numpy as np
    import torch
    from rsl_rl.runners import OnPolicyRunner
    from tqdm import tqdm

    from train.config import rsl_rl_train_cfg

    if args.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda but torch sees no CUDA device: on a CPU-only machine train with "
                         "--backend mujoco (C MuJoCo threads, the CPU trainer); --backend mjx --device cpu runs "
                         "MJX on the CPU (~10x slower, for tests)")
    args.out.mkdir(parents=True, exist_ok=True)  # every check passed
    torch_device = "cuda:0" if args.device == "cuda" else "cpu"
    ctx = None  # distributed context; rank 0 alone writes checkpoints, events and progress
    if args.distributed:
        from train import distributed as tdist
        ctx = tdist.init_distributed(args.device)
        torch_device = ctx.torch_device
    rank, world = (ctx.rank, ctx.world_size) if ctx else (0, 1)
    is_main = rank == 0
    rank_offset = tdist.rank_seed(0, rank) if ctx else 0  # own env and sampling noise per rank
    torch.manual_seed(args.seed + rank_offset)  # initial weights: rank 0's, broadcast by rsl-rl's learn()

    cfg = args.config
    prev = args.resume_infos
    if prev:
        # fields added since the checkpoint was written count at their defaults (each new field's default
        # leaves the earlier recipes unchanged)
        from train.config import TrainConfig
        if prev.get("config") and _with_defaults(prev["config"], TrainConfig().to_dict()) != cfg.to_dict():
            print("warning: checkpoint recipe differs from this command's; continuing with this command's",
                  file=sys.stderr)
    levels = prev.get("levels")
    if levels is not None and len(levels) != args.num_envs:
        # keep the curriculum's state: draw this run's levels from the checkpoint's level distribution
        print(f"note: checkpoint has {len(levels)} envs' levels, this run {args.num_envs}; drawn from them",
              file=sys.stderr)
        levels = np.random.default_rng(args.seed).choice(np.asarray(levels), args.num_envs).tolist()
    start_iter = int(prev.get("iteration", -1)) + 1
    seed = args.seed + 1000 * start_iter + rank_offset  # fresh randomness per resumed segment

    t0 = time.time()
    if args.backend == "mjx":
        import jax

        from train.mjx_env import MjxLocomotionEnv
        from train.vecenv import MjxVecEnv
        env = MjxLocomotionEnv(cfg, args.num_envs, seed=seed)
        venv = MjxVecEnv(env, torch_device, seed=seed, levels=levels)
        where = jax.devices()[0].device_kind
    else:
        from train.mujoco_env import MujocoLocomotionEnv
        from train.vecenv import MujocoVecEnv
        env = MujocoLocomotionEnv(cfg, args.num_envs, seed=seed, threads=args.threads)
        venv = MujocoVecEnv(env, levels=levels)
        where = f"C MuJoCo, {env.threads} threads"
    print(f"[train] {args.backend} ({where}) | envs {args.num_envs} | hfield {env.terrain.heights.shape} "
          f"| gravity {cfg.env.gravity} | reset+obs {time.time() - t0:.1f}s", flush=True)

    train_cfg = rsl_rl_train_cfg(cfg.ppo, run_name=f"go2_{args.gravity}")
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the full network twice
        runner = (tdist.DistributedOnPolicyRunner(venv, train_cfg, ctx, log_dir=str(args.out)) if ctx else
                  OnPolicyRunner(venv, train_cfg, log_dir=str(args.out), device=torch_device))
    runner.logger.git_status_repos = []  # the model card records the commit; keep DIR small
    if args.resume is not None:
        from scout_env.locomotion import spec
        _load_resume(runner, args.resume, spec.obs_dim(cfg.env.height_scan), torch_device)
        if args.learning_rate is not None:  # the loaded optimizer state carries the checkpoint's rate
            runner.alg.learning_rate = args.learning_rate
            for group in runner.alg.optimizer.param_groups:
                group["lr"] = args.learning_rate
        print(f"[train] resumed {args.resume} at iteration {start_iter}", flush=True)
    remaining = args.iterations - start_iter
    if remaining <= 0:
        print(f"[train] checkpoint already at iteration {start_iter} >= --iterations {args.iterations}")
        return 0

    gpu = torch.cuda.get_device_name(torch_device) if args.device == "cuda" else "cpu"
    if args.backend == "mujoco":
        import platform
        gpu = f"cpu ({platform.processor() or platform.machine()}, {os.cpu_count()} cores; C MuJoCo, {env.threads} threads)"
    totals = {"env_steps": int(prev.get("env_steps", 0)), "wall_s": float(prev.get("wall_s", 0.0))}
    t_loop = time.time()
    history = list(prev.get("history", []))
    # which backend / device trained which iterations (model card); run-1 checkpoints predate the list
    segments = list(prev.get("segments", []))
    if prev and not segments:
        segments = [{"backend": "mjx", "device": prev.get("gpu"), "from_iteration": 0,
                     "to_iteration": prev.get("iteration"), "env_steps": prev.get("env_steps"),
                     "wall_s": prev.get("wall_s")}]

    def save(it: int) -> None:
        if not is_main:
            return
        elapsed = time.time() - t_loop
        infos = {
            "iteration": it, "levels": venv.levels().tolist(), "config": cfg.to_dict(), "gravity": args.gravity,
            "backend": args.backend, "segments": segments + [{
                "backend": args.backend, "device": gpu, "from_iteration": start_iter, "to_iteration": it,
                "env_steps": venv.env_steps * world, "wall_s": round(elapsed, 1)}],
            "num_envs": args.num_envs, "seed": args.seed, "gpu": gpu, "world_size": world,
            "env_steps": totals["env_steps"] + venv.env_steps * world, "wall_s": totals["wall_s"] + elapsed,
            "physics_steps_per_s": venv.physics_steps / max(elapsed, 1e-9), "history": history,
        }
        path = args.out / "model.pt"
        runner.save(str(path.with_suffix(".tmp")), infos=infos)
        os.replace(path.with_suffix(".tmp"), path)

    bar = tqdm(total=remaining, desc=f"go2 {args.gravity}", mininterval=5.0, disable=args.quiet or not is_main,
               file=sys.stdout)

    def on_iteration(r, it, loss_dict, stats_dict) -> None:
        ex = r.logger.ep_extras
        mean = lambda k: float(np.mean([float(e[k]) for e in ex if k in e])) if ex else float("nan")
        rew = r.logger.step_buffers.get("Training/mean_reward")
        row = {"it": it, "reward": mean("Metrics/reward"), "ep_reward": float(np.mean(rew)) if rew else float("nan"),
               "err_v": mean("Metrics/err_v"), "err_wz": mean("Metrics/err_wz"), "fell": mean("Metrics/fell"),
               "level": mean("Curriculum/mean_level"), "std": stats_dict.get("Model/mean_policy_std"),
               "env_steps": totals["env_steps"] + venv.env_steps * world, "t": round(time.time() - t_loop, 1)}
        history.append(row)
        bar.update(1)
        bar.set_postfix(rew=f"{row['reward']:.3f}", ev=f"{row['err_v']:.3f}", ew=f"{row['err_wz']:.3f}",
                        lvl=f"{row['level']:.2f}")
        if is_main and (it % 25 == 0 or it == args.iterations - 1):
            sps = venv.physics_steps / max(time.time() - t_loop, 1e-9)
            print(f"[it {it}] " + " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                          for k, v in row.items()) + f" phys_steps/s={sps:.3g}", flush=True)
        if (it + 1) % args.save_every == 0:
            save(it)
        if args.max_minutes is not None:
            per_it = (time.time() - t_loop) / len(history[-(it - start_iter + 1):] or [1])
            over = time.time() - t_start + 1.5 * per_it > args.max_minutes * 60
            if tdist.any_rank(over, ctx) if ctx else over:  # all ranks stop together (collectives)
                raise _BudgetReached

    runner.iteration_callbacks.append(on_iteration)
    if args.critic_warmup > 0:
        freeze_actor(runner.alg.actor, True)

        def end_warmup(r, it, loss_dict, stats_dict) -> None:
            if it - start_iter + 1 == args.critic_warmup:
                freeze_actor(r.alg.actor, False)
                if is_main:
                    print(f"[train] critic warm-up done after iteration {it}; the actor learns from now on", flush=True)

        runner.iteration_callbacks.insert(0, end_warmup)
    quiet_log = runner.logger.log

    def _log(*a, **k):
        with contextlib.redirect_stdout(io.StringIO()):
            quiet_log(*a, **k)

    runner.logger.log = _log
    stopped = "done"
    try:
        runner.learn(remaining)
    except _BudgetReached:
        stopped = "time budget"
    bar.close()
    last = runner.current_learning_iteration
    save(last)
    if runner.logger.writer is not None:
        runner.logger.writer.flush()
        runner.logger.writer.close()
    for stale in args.out.glob("model_*.pt") if is_main else ():  # rsl-rl's own first-iteration save
        stale.unlink()
    elapsed = time.time() - t_loop
    summary = {"stopped": stopped, "iteration": last, "iterations_this_run": last - start_iter + 1,
               "loop_s": round(elapsed, 1), "physics_steps_per_s": venv.physics_steps / max(elapsed, 1e-9),
               "env_steps_total": totals["env_steps"] + venv.env_steps * world, "gpu": gpu,
               "last": history[-1] if history else None}
    if ctx:  # equal actor digests on all ranks = one policy; different obs digests = each rank its own envs
        summary.update(rank=rank, world_size=world, pid=os.getpid(),
                       actor_sha256=tdist.state_digest(runner.alg.get_policy()),
                       obs_sha256=tdist.state_digest({"policy": venv.get_observations()["policy"]}))
    print("[train] " + json.dumps(summary), flush=True)
    if ctx:
        tdist.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
