"""Exploration-parameter study on the KINEMATIC TEST DOUBLE (no legs, no physics): which defaults to ship.

    python -m eval.tune_exploration --rois B C --seeds 5 --workers 2 \\
        --variant base '{}' --variant li01 '{"lambda_i": 0.1}' \\
        --variant far '{"depth": {"pattern": "grid+far"}}'

Each variant is JSON overrides of ExplorationConfig fields, plus optional "explore" (ExploreConfig
fields) and "depth" (DepthSensorConfig fields) objects. Every variant runs the same RoIs x terrain
seeds (exploration only, no re-navigation) and the table reports mean exploration time, distance,
coverage (and its minimum) and targets. The double follows the commands exactly, so times are
~5 % shorter than with the learned policy; results are for choosing parameters, never reported as
the system's performance (eval.sweep does that, in full physics).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
from concurrent.futures import ProcessPoolExecutor

from eval.cli import number
from eval.explore import ROIS

for _k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_k, "1")


def parse_overrides(text: str) -> dict:
    """JSON object of overrides; names are checked against the config classes when the episode is built."""
    try:
        v = json.loads(text)
    except json.JSONDecodeError as e:
        raise argparse.ArgumentTypeError(f"variant overrides {text!r} are not JSON: {e}") from None
    if not isinstance(v, dict):
        raise argparse.ArgumentTypeError(f"variant overrides {text!r}: expected a JSON object")
    return v


def mission_config(roi: str, seed: int, overrides: dict):
    from scout_env.envs.explore import ExploreConfig
    from scout_env.exploration.config import ExplorationConfig
    from scout_env.mission import MissionConfig
    o = dict(overrides)
    explore, depth = o.pop("explore", {}), o.pop("depth", {})
    ex = dataclasses.replace(ExplorationConfig(), **o)
    return MissionConfig(roi=roi, seed=seed, renavigate=False,
                         explore=dataclasses.replace(ExploreConfig(exploration=ex), **explore)), depth


def run_episode(job) -> dict:
    """One exploration on the kinematic double; returns the summary numbers."""
    name, roi, seed, overrides = job
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.envs.locomotion import LocomotionConfig
    from scout_env.mission import run_mission
    from scout_env.sensors.depth import DepthSensorConfig
    from scout_env.terrain import generate_terrain
    cfg, depth = mission_config(roi, seed, overrides)
    base = KinematicScoutTestDouble(generate_terrain(seed), config=LocomotionConfig(depth=DepthSensorConfig(**depth)))
    s = run_mission(cfg, progress=False, base_env=base).summary
    return {"variant": name, "roi": roi, "seed": seed, "coverage_pct": s["coverage_pct"], "time_s": s["time_s"],
            "distance_m": s["distance_m"], "targets": s["targets"], "stop_reason": s["stop_reason"]}


def table(rows: list[dict]) -> str:
    """Markdown: one line per variant and RoI, with the change in time and distance against the first variant."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["variant"], r["roi"]), []).append(r)
    ref = {roi: g for (v, roi), g in groups.items() if v == rows[0]["variant"]}
    out = ["| variant | RoI | n | coverage % (min) | time s | distance m | targets | time vs first | distance vs first |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for (v, roi), g in groups.items():
        mean = lambda k, g=g: statistics.mean(x[k] for x in g)
        rel = lambda k, roi=roi, mean=mean: f"{100 * (mean(k) / statistics.mean(x[k] for x in ref[roi]) - 1):+.1f} %"
        out.append(f"| {v} | {roi} | {len(g)} | {mean('coverage_pct'):.2f} ({min(x['coverage_pct'] for x in g):.2f}) "
                   f"| {mean('time_s'):.0f} | {mean('distance_m'):.0f} | {mean('targets'):.0f} "
                   f"| {rel('time_s')} | {rel('distance_m')} |")
    return "\n".join(out)


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(prog="python -m eval.tune_exploration", description=__doc__.split("\n\n")[0])
    ap.add_argument("--rois", nargs="+", choices=sorted(ROIS), default=["B", "C"])
    ap.add_argument("--seeds", type=number(int, 1, True, "number of terrain seeds"), default=5,
                    help="terrain seeds seed-start .. seed-start + seeds - 1")
    ap.add_argument("--seed-start", type=number(int, 0, True, "first terrain seed"), default=1)
    ap.add_argument("--workers", type=number(int, 1, True, "worker processes"), default=2)
    ap.add_argument("--variant", nargs=2, action="append", metavar=("NAME", "JSON"), required=True,
                    help="a name and its JSON overrides; the first variant is the reference")
    ap.add_argument("--jsonl", help="append every episode's numbers to this file")
    args = ap.parse_args(argv)
    variants = [(name, parse_overrides(js)) for name, js in args.variant]
    for _, o in variants:  # bad field names fail here, before any episode runs
        mission_config(args.rois[0], args.seed_start, o)
    jobs = [(n, roi, s, o) for n, o in variants for roi in args.rois
            for s in range(args.seed_start, args.seed_start + args.seeds)]
    from tqdm import tqdm
    rows = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for r in tqdm(pool.map(run_episode, jobs), total=len(jobs), desc="episodes (kinematic double)", unit="ep"):
            rows.append(r)
            if args.jsonl:
                with open(args.jsonl, "a") as f:
                    f.write(json.dumps(r) + "\n")
    print(table(rows))
    return rows


if __name__ == "__main__":
    main()
