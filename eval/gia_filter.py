"""Does the stability layer see the ground? gamma_bar on inclined planes against the CoM-acceleration filter.

    python -m eval.gia_filter [--slopes 0 10 20 30] [--headings 0 90 180] [--taus 0 0.1 0.25 0.5]
                              [--command 0.5,0,0] [--seconds 10] [--gravity moon] [--json FILE]

The learned policy walks `--command` for `--seconds` on inclined planes (CPU MuJoCo, ScoutLocomotion-v0,
no sensor noise) at each start heading relative to the fall line (0 = facing uphill, 180 = downhill). One
rollout per plane and heading feeds the same samples to one ProprioceptiveEstimator per time constant of
`ProprioConfig.com_acc_filter_s`, and the table gives the median [p10, p90] of gamma_bar and T_p (eq. 8) over
the steps after the first second. A useful T_p is high on flat ground and falls with slope; the raw (tau 0)
acceleration's foot-impact spikes and trot sway drive gamma_bar towards 0 everywhere.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from eval.cli import command, number, output_file

SETTLE_S = 1.0  # s left out at the start (the robot settles from its spawn pose)


def parse_args(argv=None):
    ap = argparse.ArgumentParser(prog="python -m eval.gia_filter", description=__doc__.split("\n")[0])
    ap.add_argument("--slopes", type=number(float, 0.0, True, "plane slope, deg", high=60.0, high_inclusive=False),
                    nargs="+", default=[0.0, 10.0, 20.0, 30.0], help="plane slopes, deg")
    ap.add_argument("--headings", type=number(float, what="heading, deg"), nargs="+", default=[0.0, 90.0, 180.0],
                    help="start yaw relative to the fall line, deg (0 = uphill)")
    ap.add_argument("--taus", type=number(float, 0.0, True, "filter time constant, s"), nargs="+",
                    default=[0.0, 0.1, 0.25, 0.5], help="com_acc_filter_s values to compare, s (0 = raw)")
    ap.add_argument("--command", type=command, default=(0.5, 0.0, 0.0), help="held command 'vx,vy,wz'")
    ap.add_argument("--seconds", type=number(float, SETTLE_S, False, "s; the first second is left out"), default=10.0,
                    help="walk per plane and heading, s")
    ap.add_argument("--gravity", default="moon", choices=("moon", "earth"))
    ap.add_argument("--json", type=output_file, default=None,
                    help="write the table as JSON here (checked now: the write comes after the runs)")
    args = ap.parse_args(argv)
    return args


def _stats(x) -> list[float]:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if not len(x):
        return [float("nan")] * 3
    return [round(float(v), 3) for v in (np.median(x), np.percentile(x, 10), np.percentile(x, 90))]


def plane_env(slope_deg: float, gravity: str, controller="policy"):
    """ScoutLocomotion-v0 (no sensor noise; default: the shipped policy) on an inclined plane; reset per run."""
    from eval.slope_envelope import inclined_plane
    from scout_env.envs.locomotion import ScoutLocomotionEnv

    return ScoutLocomotionEnv(terrain=inclined_plane(slope_deg), gravity=gravity, sensor_noise=False,
                              controller=controller)


def hold_command(env, command, seconds: float, on_sample, heading_deg: float = 0.0) -> float | None:
    """Reset the env at `heading_deg` (0 = facing uphill), hold `command` for `seconds` and call
    `on_sample(k, ProprioSample)` after every control step k until the robot falls; the fall time or None."""
    from scout_env.mapping import ProprioSample

    dt = env.config.control_dt
    env.reset(seed=0, options={"pose": (0.0, 0.0, float(np.deg2rad(heading_deg)))})
    cmd = np.asarray(command, dtype=np.float64)
    for k in range(int(round(seconds / dt))):
        _, _, terminated, _, info = env.step(cmd)
        if terminated:
            return round((k + 1) * dt, 2)
        on_sample(k, ProprioSample.from_info(info, dt))
    return None


def run_plane(env, slope_deg: float, heading_deg: float, taus, command, seconds: float) -> dict:
    from scout_env.mapping import ProprioceptiveEstimator, ProprioConfig

    estimators = [ProprioceptiveEstimator(ProprioConfig(com_acc_filter_s=t)) for t in taus]
    gamma = [[] for _ in taus]
    t_p = [[] for _ in taus]
    settle = int(round(SETTLE_S / env.config.control_dt))

    def record(k, sample):
        for i, est in enumerate(estimators):
            step = est.update(sample)
            if k >= settle:
                gamma[i].append(step.gamma_bar)
                t_p[i].append(step.t_p)

    fell_at = hold_command(env, command, seconds, record, heading_deg)
    return {"slope_deg": slope_deg, "heading_deg": heading_deg, "fell_at_s": fell_at,
            "gamma_bar": {str(t): _stats(g) for t, g in zip(taus, gamma)},
            "t_p": {str(t): _stats(v) for t, v in zip(taus, t_p)}}


def table_lines(rows, taus) -> list[str]:
    head = "| slope | heading | " + " | ".join(f"gamma_bar, tau {t} s" for t in taus) + " | T_p, tau " + \
        " | T_p, tau ".join(f"{t} s" for t in taus) + " |"
    lines = [head, "|" + " --- |" * (2 + 2 * len(taus))]
    for r in rows:
        cells = [f"{r['slope_deg']:g}", f"{r['heading_deg']:g}" + (f" (fell {r['fell_at_s']} s)" if r["fell_at_s"] else "")]
        for key in ("gamma_bar", "t_p"):
            for t in taus:
                m, lo, hi = r[key][str(t)]
                cells.append(f"{m:.2f} [{lo:.2f}, {hi:.2f}]")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def main(argv=None) -> list:
    args = parse_args(argv)
    from tqdm import tqdm
    t0 = time.time()
    rows = []
    with tqdm(total=len(args.slopes) * len(args.headings), desc="planes", unit="run") as bar:
        for s in args.slopes:
            env = plane_env(s, args.gravity)
            for h in args.headings:
                rows.append(run_plane(env, s, h, args.taus, args.command, args.seconds))
                bar.update()
    print(f"command {args.command}, {args.seconds:g} s per run, gravity {args.gravity}; median [p10, p90] "
          f"after the first {SETTLE_S:g} s; wall {time.time() - t0:.0f} s")
    print("\n".join(table_lines(rows, args.taus)))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        with open(args.json, "w") as f:
            json.dump({"command": list(args.command), "seconds": args.seconds, "gravity": args.gravity,
                       "rows": rows}, f, indent=1)
    return rows


if __name__ == "__main__":
    main()
