"""Does the training's body-clearance termination see the falls CPU MuJoCo counts as trunk / head contact?

python -m eval.body_probes --seeds 1006 1037 1047 1064 1075 1084 1022 1066 --duration 60 --json out.json
    [--policy CKPT] [--commands navigation]

Replays eval.tracking's random-command runs (the same seeds give the same trajectories as eval.compare_policies) and
reads `train.task.body_clearance` (probes over the DEM, as MJX training sees the ground) after every control step:
at each fall its reason and the clearance then, and over all steps how often the clearance is below a few levels
(a termination at that level would also end those steps' episodes). Nothing here changes the runs.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from eval.cli import DefaultsFormatter, add_policy_arguments, check_policy_arguments, number, output_file
from eval.tracking import COMMAND_SETS, COMMANDS_HELP, TrackingConfig, run_tracking

LEVELS_M = (0.0, 0.01, 0.03)  # clearances whose step shares are reported


class ClearanceWatch:
    """eval.tracking.run_tracking's `watch`: the body clearance of every step, and of each fall's step."""

    def __init__(self):
        from train import task  # numpy only (no JAX)

        self._clearance = task.body_clearance
        self._probes_of = task.body_probes
        self.steps: list[float] = []
        self.falls: list[dict] = []
        self._probes = None

    def __call__(self, ro, fall_reason) -> None:
        if self._probes is None:  # the Go2 model is the same for every seed's rollout
            self._probes = self._probes_of(ro.m)
        ground = (lambda x, y: 0.0 * x) if ro.terrain is None else ro.terrain.height_at  # any array shape
        c = float(self._clearance(ro.d.qpos[:7].copy(), self._probes, ground, np))
        self.steps.append(c)
        if fall_reason is not None:
            self.falls.append({"reason": fall_reason, "clearance_m": c, "min_last_0.2s_m": min(self.steps[-10:])})


def summarise(watch: ClearanceWatch) -> dict:
    c = np.asarray(watch.steps)
    contact = [f["clearance_m"] for f in watch.falls if f["reason"] == "body contact"]
    return {"steps": int(c.size), "median_m": float(np.median(c)), "p1_m": float(np.percentile(c, 1)),
            "share_below": {f"{lv:g}": float(np.mean(c < lv)) for lv in LEVELS_M},
            "body_contact_falls": len(contact), "body_contact_max_clearance_m": max(contact, default=None),
            "falls": watch.falls}


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m eval.body_probes", description=__doc__.split("\n")[0],
                                formatter_class=DefaultsFormatter)
    p.add_argument("--seeds", nargs="+", type=number(int, 0, True, "terrain seed"), required=True,
                   help="terrain seeds of eval.tracking's random-command runs")
    p.add_argument("--duration", type=number(float, 0.02, True, "s of random commands"), default=60.0,
                   help="s of random commands per seed")
    p.add_argument("--json", type=output_file, required=True, help="output file; missing folders are created")
    add_policy_arguments(p)
    p.add_argument("--commands", choices=COMMAND_SETS, default="navigation", help=COMMANDS_HELP)
    return check_policy_arguments(p, p.parse_args(argv))


def main(argv=None) -> dict:
    from scout_env.locomotion.policy import load_policy
    from scout_env.scene import resolve_gravity

    a = parse_args(argv)
    ctrl = load_policy(a.policy, gravity=a.gravity)
    cfg = TrackingConfig(command_set=a.commands)
    watch = ClearanceWatch()
    t0 = time.time()
    for seed in a.seeds:
        run_tracking(ctrl, resolve_gravity(a.gravity), seed, a.duration, cfg, watch=watch)
    out = {**summarise(watch), "seeds": a.seeds, "duration_s": a.duration, "commands": a.commands,
           "gravity": a.gravity, "policy": str(a.policy or f"shipped ({a.gravity})"), "wall_s": time.time() - t0}
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(out, indent=1))
    print(f"{out['steps']} steps on {len(a.seeds)} seeds: clearance median {out['median_m']:.3f} m, 1st percentile "
          f"{out['p1_m']:.3f} m; share of steps below " +
          ", ".join(f"{k} m: {v:.4%}" for k, v in out["share_below"].items()))
    for f in out["falls"]:
        print(f"  fall ({f['reason']}): clearance {f['clearance_m']:+.4f} m")
    print(f"wrote {a.json} ({out['wall_s']:.0f} s)")
    return out


if __name__ == "__main__":
    main()
