"""Where the locomotion policy falls: slope x command envelope on inclined planes, CPU MuJoCo.

    python -m eval.slope_envelope --json FILE [--slopes 10 20 25 30 35] [--headings 16] [--seconds 15]
                                  [--commands "0,0,1.0" "0.3,0,1.0" ...] [--gravity moon] [--policy PATH]
                                  [--figure FILE.png]

The exploration falls sit on crater walls, mostly while the navigator turns the scout in place
(eval/NOTES.md). This measures the policy alone: for each slope and command, the robot starts
on an infinite-looking inclined plane at `--headings` yaw angles evenly spread relative to the
fall line (0 = facing uphill) and holds the command for `--seconds`; a run fails at the first
fall (ScoutLocomotion-v0's test). Prints falls / runs per cell, with the achieved mean yaw rate
(in-place turns) or forward speed, and writes them to JSON.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from eval.cli import add_policy_arguments, check_policy_arguments, command, number, output_file
from scout_env.locomotion import spec

DEFAULT_SLOPES = (10.0, 20.0, 25.0, 30.0, 35.0)
# in place at the navigator's rotate-to-heading and recovery rates, arcs, straight walking, standing
DEFAULT_COMMANDS = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.5), (0.0, 0.0, 0.7), (0.0, 0.0, 1.0), (0.3, 0.0, 1.0),
                    (0.25, 0.0, 0.6), (0.5, 0.0, 0.0))
PLANE_SIZE_M = 30.0  # m; 15 s at 0.6 m/s from the centre stays 6 m inside the edge (a 16 m plane let runs walk off)
PLANE_OFFSET_M = 5.0  # keeps the whole plane above z = 0 (MuJoCo hfields start at 0)
SETTLE_S = 1.0  # s after the start left out of the achieved velocities (as eval.tracking's settle_s)
CONTROL_DT = 0.02  # s; eval.tracking.Rollout steps the policy at 50 Hz


def inclined_plane(slope_deg: float, size: float = PLANE_SIZE_M, resolution: float = 0.05):
    """Terrain DEM of a plane rising along +x at `slope_deg` (centre at height PLANE_OFFSET_M)."""
    from eval.tracking import _terrain_from_heights

    if not 0.0 <= slope_deg < 60.0:
        raise ValueError(f"slope_deg={slope_deg!r}: must be in [0, 60) degrees")
    n = int(round(size / resolution)) + 1
    x = -size / 2 + resolution * np.arange(n)  # the grid of eval.tracking's slope / rock terrains
    return _terrain_from_heights(np.tile(np.tan(np.deg2rad(slope_deg)) * x + PLANE_OFFSET_M, (n, 1)), resolution)


def parse_command(text: str) -> tuple[float, float, float]:
    """'vx,vy,wz' -> a command inside the policy's ranges (ValueError naming the value otherwise)."""
    try:
        cmd = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"command {text!r}: expected three numbers 'vx,vy,wz'") from None
    if len(cmd) != 3:
        raise ValueError(f"command {text!r}: expected three numbers 'vx,vy,wz', got {len(cmd)}")
    lo, hi = spec.COMMAND_LOW, spec.COMMAND_HIGH
    if np.any(np.array(cmd) < lo) or np.any(np.array(cmd) > hi):
        raise ValueError(f"command {text!r}: outside the policy's range low {np.round(lo.astype(float), 3).tolist()} "
                         f"high {np.round(hi.astype(float), 3).tolist()}")
    return cmd


def run_cell(controller, gravity: float, slope_deg: float, command, headings: int, seconds: float,
             terrain=None, model=None) -> dict:
    """Falls of `command` held for `seconds` on a `slope_deg` plane from `headings` start yaws."""
    from eval.tracking import Rollout
    from scout_env.scene import build_model

    terrain = inclined_plane(slope_deg) if terrain is None else terrain
    model = build_model(terrain, gravity) if model is None else model
    steps = int(round(seconds / CONTROL_DT))
    cmd = np.asarray(command, dtype=np.float64)
    settle = int(round(SETTLE_S / CONTROL_DT))
    fall_times, reasons, tracked = [], [], []
    for yaw in np.deg2rad(np.arange(headings) * 360.0 / headings):
        ro = Rollout(model, controller, terrain=terrain)
        ro.reset(yaw=float(yaw))
        for k in range(steps):
            v, _ = ro.step(cmd)
            if k >= settle:
                tracked.append(v)
            why = ro.fall_reason()
            if why is not None:
                fall_times.append(round((k + 1) * CONTROL_DT, 2))
                reasons.append(why)
                break
    # what the robot did, over every run's steps after SETTLE_S (up to its fall): yaw-frame (vx, vy, wz)
    achieved = np.mean(tracked, axis=0).tolist() if tracked else [float("nan")] * 3
    return {"slope_deg": slope_deg, "command": list(map(float, command)), "runs": headings,
            "falls": len(fall_times), "fall_times_s": fall_times, "fall_reasons": reasons,
            "achieved_mean": [round(float(a), 3) for a in achieved]}


def run_envelope(controller, gravity: float, slopes, commands, headings: int, seconds: float, progress=True) -> list:
    from scout_env.scene import build_model

    cells = []
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(slopes) * len(commands), desc="slope x command", unit="cell")
    for deg in slopes:
        terrain = inclined_plane(deg)
        model = build_model(terrain, gravity)
        for cmd in commands:
            cells.append(run_cell(controller, gravity, deg, cmd, headings, seconds, terrain, model))
            if bar is not None:
                bar.update()
    if bar is not None:
        bar.close()
    return cells


def _grid(cells, slopes, commands):
    """[command][slope] -> (cell, label of the achieved axis, its achieved mean): wz for a turn in place
    (what such a command asks for), vx otherwise."""
    key = {(c["slope_deg"], tuple(c["command"])): c for c in cells}
    out = []
    for cmd in commands:
        cmd = tuple(map(float, cmd))
        axis = 2 if cmd[0] == cmd[1] == 0.0 else 0
        row = []
        for s in slopes:
            cell = key[(s, cmd)]
            row.append((cell, "wz" if axis == 2 else "vx", cell.get("achieved_mean", [np.nan] * 3)[axis]))
        out.append(row)
    return out


def table(cells, slopes, commands) -> str:
    """Markdown table: rows = commands, columns = slopes, entries falls / runs and the achieved mean wz
    (in-place turns) or vx (otherwise)."""
    head = "| command (vx, vy, wz) | " + " | ".join(f"{s:g} deg" for s in slopes) + " |"
    rows = [head, "|" + " --- |" * (len(slopes) + 1)]
    for cmd, row in zip(commands, _grid(cells, slopes, commands)):
        entries = [f"{c['falls']}/{c['runs']} ({name} {got:.2f})" for c, name, got in row]
        rows.append(f"| ({cmd[0]:g}, {cmd[1]:g}, {cmd[2]:g}) | " + " | ".join(entries) + " |")
    return "\n".join(rows)


def figure(cells, slopes, commands, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = _grid(cells, slopes, commands)
    rate = np.array([[c["falls"] / c["runs"] for c, _, _ in row] for row in grid])
    fig, ax = plt.subplots(figsize=(1.3 * len(slopes) + 3.0, 0.6 * len(commands) + 1.5))
    im = ax.imshow(rate, vmin=0, vmax=1, cmap="Reds", aspect="auto")
    ax.set_xticks(range(len(slopes)), [f"{s:g}" for s in slopes])
    ax.set_yticks(range(len(commands)), [f"({c[0]:g}, {c[1]:g}, {c[2]:g})" for c in commands])
    ax.set_xlabel("plane slope [deg]")
    ax.set_ylabel("command (vx, vy, wz)")
    for i, row in enumerate(grid):
        for j, (_, name, got) in enumerate(row):
            ax.text(j, i, f"{rate[i, j]:.2f}\n{name} {got:.2f}", ha="center", va="center", fontsize=7)
    fig.colorbar(im, ax=ax, label="fall rate")
    ax.set_title("fall rate on inclined planes over start headings; achieved mean wz (turns in place) or vx")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m eval.slope_envelope", description=__doc__.split("\n")[0])
    p.add_argument("--json", type=output_file, required=True,
                   help="output file: falls / runs and achieved velocity per slope and command, the settings")
    p.add_argument("--figure", type=Path, default=None, help="fall-rate heat map (PNG)")
    p.add_argument("--slopes", type=number(float, 0.0, True, "plane slope, deg", high=60.0, high_inclusive=False),
                   nargs="+", default=list(DEFAULT_SLOPES), help="plane slopes [deg]")
    p.add_argument("--commands", type=command, nargs="+", default=list(DEFAULT_COMMANDS),
                   help="'vx,vy,wz' each (default: in-place turns, arcs, walking)")
    p.add_argument("--headings", type=number(int, 1, True, "start yaws per cell"), default=16,
                   help="start yaws per cell, evenly spread")
    p.add_argument("--seconds", type=number(float, 0.0, False, "s"), default=15.0, help="s each command is held")
    add_policy_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return check_policy_arguments(p, p.parse_args(argv))


def main(argv=None) -> int:
    from scout_env.locomotion.policy import load_policy
    from scout_env.scene import resolve_gravity

    a = parse_args(argv)
    ctrl = load_policy(a.policy, gravity=a.gravity)
    t0 = time.time()
    cells = run_envelope(ctrl, resolve_gravity(a.gravity), a.slopes, a.commands, a.headings, a.seconds,
                         progress=not a.quiet)
    out = {"cells": cells, "slopes_deg": a.slopes, "commands": [list(c) for c in a.commands], "headings": a.headings,
           "seconds": a.seconds, "gravity": a.gravity, "policy": str(a.policy or f"shipped ({a.gravity})"),
           "wall_s": time.time() - t0}
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(out, indent=1))
    if a.figure is not None:
        figure(cells, a.slopes, a.commands, a.figure)
    print(table(cells, a.slopes, a.commands))
    print(f"{sum(c['falls'] for c in cells)} falls in {sum(c['runs'] for c in cells)} runs, {out['wall_s']:.0f} s wall")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
