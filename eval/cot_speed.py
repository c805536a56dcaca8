"""Cost of Transport against walking speed, per policy, on flat ground and up and down inclined planes.

Straight walking at each commanded speed (C MuJoCo, 50 Hz policy), eq. 6 over the steps after a warm-up,
normalised by m * g. Why a stage of a mission costs what it does: a mission's re-navigation walks the same route
as exploration but slower (the re-navigation turn cap and the curvature regulation), so its CoT follows the slope
of this curve at 0.5-0.6 m/s as much as the ground the combined costmap steers it over (eval/NOTES.md, session 36).

    python -m eval.cot_speed --policies shipped policies/ckpt/go2_moon_run2_it697.pt --labels run4 run2 \\
        --json runs/cot_speed.json --figure runs/cot_speed.png
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eval.cli import number, output_file, policy_gravity_error


@dataclass(frozen=True)
class CotSpeedConfig:
    # the navigator's speeds: the regulated minimum (0.25 m/s) up to the protocol's v_max (0.6 m/s)
    speeds: tuple[float, ...] = (0.2, 0.3, 0.4, 0.5, 0.6)
    # flat, and the slopes of the mission's RoIs where most of the walking is (most cells under 20 deg)
    slopes_deg: tuple[float, ...] = (0.0, 10.0, 20.0)
    duration_s: float = 16.0  # 0.6 m/s x 16 s = 9.6 m from the plane's centre: 5 m inside its 30 m edge
    warmup_s: float = 3.0     # s left out at the start (eval.tracking's straight-walk test)
    # walks per cell. The simulation is deterministic, so repeat 0 starts from the home pose and repeat r >= 1
    # from the home pose with its joints moved by N(0, joint_jitter_rad): another gait phase at the same command,
    # which is what varies between two walks of a mission. 0.05 rad is ~3 deg, well inside the stance's range.
    repeats: int = 1
    joint_jitter_rad: float = 0.05

    def __post_init__(self):
        if not (isinstance(self.repeats, int) and self.repeats >= 1):
            raise ValueError(f"CotSpeedConfig.repeats={self.repeats!r}: must be an integer >= 1")
        if not self.joint_jitter_rad >= 0:
            raise ValueError(f"CotSpeedConfig.joint_jitter_rad={self.joint_jitter_rad!r}: must be >= 0")


def walk(controller, gravity: float, slope_deg: float, speed: float, uphill: bool, cfg: CotSpeedConfig,
         repeat: int = 0) -> dict:
    """One straight walk at `speed` up (+x) or down a `slope_deg` plane: CoT (eq. 6 / (m g)), speed, falls.
    `repeat` >= 1 starts from joints jittered by a generator seeded with it (CotSpeedConfig.repeats)."""
    import mujoco

    from eval.slope_envelope import inclined_plane
    from eval.tracking import Rollout, cost_of_transport, walk_straight
    from scout_env.scene import build_model

    terrain = inclined_plane(slope_deg)
    ro = Rollout(build_model(terrain, gravity), controller, terrain=terrain)
    ro.reset(yaw=0.0 if uphill else np.pi)
    if repeat > 0:
        ro.d.qpos[7:] += np.random.default_rng(repeat).normal(0.0, cfg.joint_jitter_rad, ro.d.qpos.size - 7)
        mujoco.mj_forward(ro.m, ro.d)
    # distance along the ground's plan view, as the mission's
    energy, dist, speeds, _, fell = walk_straight(ro, speed, cfg.duration_s, cfg.warmup_s, stop_on_fall=True)
    return {"slope_deg": slope_deg, "direction": "up" if uphill else "down", "speed_cmd": speed, "repeat": repeat,
            "speed_mean": float(np.mean(speeds)) if speeds else float("nan"), "distance_m": dist,
            "energy_J": energy, "cot": cost_of_transport(energy, ro.mass, gravity, dist) if dist > 1.0 else None,
            "fell": fell}


def curve(controller, gravity: float, cfg: CotSpeedConfig, progress: bool = True) -> list[dict]:
    """Every (slope, direction, speed, repeat) walk of one policy; flat ground walked once per repeat (no up or down)."""
    cases = [(s, up, v, r) for s in cfg.slopes_deg for up in ((True,) if s == 0 else (True, False))
             for v in cfg.speeds for r in range(cfg.repeats)]
    from tqdm import tqdm
    return [walk(controller, gravity, s, v, up, cfg, r) for s, up, v, r in tqdm(cases, disable=not progress,
                                                                                   desc="walks")]


def cells(walks: list[dict]) -> list[dict]:
    """The walks grouped by (slope, direction, speed), in walking order: the achieved speed over the repeats that did
    not fall, mean and sample std of CoT over those with one (std NaN from fewer than two; no CoT under 1 m walked),
    and how many fell."""
    groups: dict[tuple, list[dict]] = {}
    for w in walks:
        groups.setdefault((w["slope_deg"], w["direction"], w["speed_cmd"]), []).append(w)
    out = []
    for (slope, direction, speed), ws in groups.items():
        stood = [w for w in ws if not w["fell"]]
        ok = [w for w in stood if w["cot"] is not None]
        cot = np.array([w["cot"] for w in ok], float)
        v = np.array([w["speed_mean"] for w in stood], float)
        out.append({"slope_deg": slope, "direction": direction, "speed_cmd": speed, "walks": len(ws),
                    "fell": sum(bool(w["fell"]) for w in ws), "n": len(ok),
                    "speed_mean": float(v.mean()) if stood else float("nan"),
                    "cot_mean": float(cot.mean()) if ok else float("nan"),
                    "cot_std": float(cot.std(ddof=1)) if len(ok) > 1 else float("nan")})
    return out


def table(results: dict[str, list[dict]]) -> str:
    """Markdown: one row per (ground, speed); per policy the achieved speed and CoT, as mean +- std over the
    repeats when there are several, with the repeats that fell counted."""
    labels = list(results)
    per = {lab: cells(results[lab]) for lab in labels}
    lines = ["| ground | speed cmd m/s | " + " | ".join(f"{lab}: speed, CoT" for lab in labels) + " |",
             "|---|---|" + "---|" * len(labels)]
    for i, c0 in enumerate(per[labels[0]]):
        ground = "flat" if c0["slope_deg"] == 0 else f"{c0['slope_deg']:g} deg {c0['direction']}"
        row = []
        for lab in labels:
            c = per[lab][i]
            if c["n"] == 0:
                cot = "fell" if c["fell"] else "n/a"
            else:
                cot = f"{c['cot_mean']:.2f}" + (f" +- {c['cot_std']:.2f}" if c["n"] > 1 else "")
                if c["fell"]:
                    cot += f" ({c['fell']} of {c['walks']} fell)"
            row.append(f"{c['speed_mean']:.2f}, {cot}")
        lines.append(f"| {ground} | {c0['speed_cmd']:g} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def figure(results: dict[str, list[dict]], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grounds = sorted({(w["slope_deg"], w["direction"]) for w in next(iter(results.values()))},
                     key=lambda g: (g[0], g[1] != "up"))
    fig, axes = plt.subplots(1, len(grounds), figsize=(3.2 * len(grounds), 3.2), sharey=True, squeeze=False)
    for ax, (slope, direction) in zip(axes[0], grounds):
        for lab, walks in results.items():
            sel = [c for c in cells(walks) if c["slope_deg"] == slope and c["direction"] == direction and c["n"] > 0]
            # error bars: the std over repeats (none with one walk per cell)
            ax.errorbar([c["speed_mean"] for c in sel], [c["cot_mean"] for c in sel],
                        yerr=[0.0 if np.isnan(c["cot_std"]) else c["cot_std"] for c in sel], fmt="o-", capsize=3,
                        label=lab)
        ax.set_title("flat" if slope == 0 else f"{slope:g} deg {direction}")
        ax.set_xlabel("achieved speed [m/s]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("CoT (eq. 6) / (m g)")
    axes[0][0].legend(fontsize=8)
    fig.suptitle("Cost of Transport vs speed, straight walking")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m eval.cot_speed", description=__doc__.split("\n")[0])
    p.add_argument("--policies", nargs="+", default=["shipped"],
                   help="'shipped' or TorchScript policies / train.locomotion checkpoints")
    p.add_argument("--labels", nargs="+", default=None, help="one per policy (default: the file names)")
    p.add_argument("--speeds", type=number(float, 0.0, False, "speed, m/s", high=0.8), nargs="+",
                   default=list(CotSpeedConfig.speeds), help="commanded forward speeds [m/s]")
    p.add_argument("--slopes", type=number(float, 0.0, True, "plane slope, deg", high=60.0, high_inclusive=False),
                   nargs="+", default=list(CotSpeedConfig.slopes_deg), help="plane slopes [deg]; 0 = flat")
    p.add_argument("--repeats", type=number(int, 1, True, "walks per cell"), default=CotSpeedConfig.repeats,
                   help="walks per (ground, speed) cell, each from another jittered start (mean +- std reported)")
    p.add_argument("--gravity", choices=("moon", "earth"), default="moon")
    p.add_argument("--json", type=output_file, required=True, help="output file: every walk, the settings")
    p.add_argument("--figure", type=Path, default=None, help="CoT-speed curves (PNG)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    if a.labels is None:
        a.labels = [x if x == "shipped" else Path(x).stem for x in a.policies]
    if len(a.labels) != len(a.policies):
        p.error(f"--labels: {len(a.labels)} given for {len(a.policies)} --policies")
    for x in a.policies:
        if x != "shipped":
            if not Path(x).is_file():
                p.error(f"--policies: policy file {x!r} does not exist")
            if why := policy_gravity_error(x, a.gravity, flag="--policies"):
                p.error(why)
    return a


def main(argv=None) -> int:
    from scout_env.locomotion.policy import load_policy
    from scout_env.scene import resolve_gravity

    a = parse_args(argv)
    cfg = CotSpeedConfig(speeds=tuple(a.speeds), slopes_deg=tuple(a.slopes), repeats=a.repeats)
    t0 = time.time()
    results = {lab: curve(load_policy(None if x == "shipped" else x, gravity=a.gravity), resolve_gravity(a.gravity),
                          cfg, progress=not a.quiet) for lab, x in zip(a.labels, a.policies)}
    out = {"walks": results, "policies": dict(zip(a.labels, a.policies)), "gravity": a.gravity,
           "duration_s": cfg.duration_s, "warmup_s": cfg.warmup_s, "repeats": cfg.repeats,
           "joint_jitter_rad": cfg.joint_jitter_rad, "cells": {lab: cells(w) for lab, w in results.items()},
           "wall_s": time.time() - t0}
    a.json.parent.mkdir(parents=True, exist_ok=True)
    from eval.outputs import json_clean
    a.json.write_text(json.dumps(json_clean(out), indent=1, allow_nan=False))
    if a.figure is not None:
        figure(results, a.figure)
    print(table(results))
    print(f"{out['wall_s']:.0f} s wall -> {a.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
