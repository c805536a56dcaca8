"""Measure a policy's flat-ground stability margin per commanded motion (a gait reference for eq. 8's gamma_bar).

    python -m eval.gait_margin [--policy FILE] [--gravity moon] [--out FILE] [--seconds 8]
                               [--vx ...] [--vy ...] [--wz ...] [--quiet]

The policy holds each command of a (vx, |vy|, |wz|) grid for `--seconds` on a flat plane (CPU MuJoCo,
ScoutLocomotion-v0, no sensor noise); both signs of a non-zero vy or wz are run and pooled. The stability
margin of eq. 7 (the default ProprioConfig's GIA filter and support window) is recorded after the first
second, and its median per grid point is the table (`scout_env.mapping.GaitMarginReference`), written
beside the policy as '<stem>_gait_margin.json' unless `--out` says otherwise.
"""
from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import time
from pathlib import Path

import numpy as np

from eval.cli import existing_file, number
from eval.gia_filter import hold_command, plane_env
from scout_env.locomotion import spec

SETTLE_S = 1.0  # s left out at the start of each command (the robot settles from its spawn pose)
DEFAULT_VX = (-0.6, -0.3, 0.0, 0.3, 0.6, 0.8)  # the policy's vx range [-0.6, 0.8] m/s
DEFAULT_VY = (0.0, 0.2, 0.4)  # |vy| up to 0.4 m/s
DEFAULT_WZ = (0.0, 0.5, 1.0)  # |wz| up to 1.0 rad/s


def parse_args(argv=None):
    ap = argparse.ArgumentParser(prog="python -m eval.gait_margin", description=__doc__.split("\n")[0])
    ap.add_argument("--policy", type=existing_file, default=None, help="policy file (default: the shipped one)")
    ap.add_argument("--gravity", choices=("moon", "earth"), default="moon",
                    help="gravity of the flat-ground runs (and of the shipped policy when --policy is not given)")
    ap.add_argument("--out", type=Path, default=None,
                    help="table JSON (default: beside the policy, where --stability-ref gait reads it)")
    ap.add_argument("--force", action="store_true",
                    help="replace an existing table at the default --out (refused otherwise: it may be a shipped one)")
    ap.add_argument("--seconds", type=number(float, SETTLE_S, False, "s per command; the first second is left out"),
                    default=8.0, help="simulated seconds per command (default: %(default)s)")
    # float32 limits printed as the policy's box says them (0.8, not 0.800000011920929)
    lo, hi = ([float(f"{x:.6g}") for x in b] for b in (spec.COMMAND_LOW, spec.COMMAND_HIGH))
    ap.add_argument("--vx", type=number(float, lo[0], True, "m/s", high=hi[0]), nargs="+", default=list(DEFAULT_VX),
                    help="forward speeds of the grid, strictly increasing (default: %(default)s)")
    ap.add_argument("--vy", type=number(float, 0.0, True, "|vy| m/s", high=hi[1]), nargs="+", default=list(DEFAULT_VY),
                    help="|lateral speeds| of the grid, both signs pooled (default: %(default)s)")
    ap.add_argument("--wz", type=number(float, 0.0, True, "|wz| rad/s", high=hi[2]), nargs="+",
                    default=list(DEFAULT_WZ), help="|yaw rates| of the grid, both signs pooled (default: %(default)s)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    a = ap.parse_args(argv)
    for name in ("vx", "vy", "wz"):
        g = getattr(a, name)
        if any(b <= x for x, b in zip(g, g[1:])):
            ap.error(f"--{name} {' '.join(map(str, g))}: must be strictly increasing")
    if a.out is None and not a.force:
        from scout_env.locomotion.policy import POLICY_DIR, SHIPPED
        from scout_env.mapping.gait_margin import table_path_for

        default = table_path_for(Path(a.policy) if a.policy else POLICY_DIR / SHIPPED[a.gravity])
        if default.exists():
            ap.error(f"{default} exists (the table --stability-ref gait reads for this policy); pass --force to "
                     f"replace it, or --out to write elsewhere")
    return a


def signed_variants(vx: float, vy_abs: float, wz_abs: float) -> list[tuple[float, float, float]]:
    """The commands pooled for one grid point: both signs of each non-zero |vy| and |wz|."""
    vys = (vy_abs, -vy_abs) if vy_abs else (0.0,)
    wzs = (wz_abs, -wz_abs) if wz_abs else (0.0,)
    return [(vx, vy, wz) for vy in vys for wz in wzs]


def held_margins(env, command, seconds: float) -> tuple[list[float], float | None]:
    """Margins (m) of eq. 7 after SETTLE_S while `command` is held from a fresh reset; the fall time or None."""
    from scout_env.mapping import ProprioceptiveEstimator, ProprioConfig

    est = ProprioceptiveEstimator(ProprioConfig())
    settle = int(round(SETTLE_S / env.config.control_dt))
    margins = []

    def record(k, sample):
        step = est.update(sample)
        if k >= settle and np.isfinite(step.margin):
            margins.append(step.margin)

    return margins, hold_command(env, command, seconds, record)


def measure(env, vx, vy_abs, wz_abs, seconds: float, progress: bool = True) -> tuple[np.ndarray, list[dict]]:
    """(median margin per grid point, one record per grid point) on the env's flat plane."""
    from tqdm import tqdm

    table = np.full((len(vx), len(vy_abs), len(wz_abs)), np.nan)
    records = []
    points = list(itertools.product(range(len(vx)), range(len(vy_abs)), range(len(wz_abs))))
    with tqdm(total=len(points), desc="commands", unit="pt", disable=not progress) as bar:
        for i, j, k in points:
            pooled, falls = [], []
            for cmd in signed_variants(vx[i], vy_abs[j], wz_abs[k]):
                m, fell = held_margins(env, cmd, seconds)
                pooled += m
                if fell is not None:
                    falls.append({"command": list(cmd), "fell_at_s": fell})
            if pooled:
                table[i, j, k] = float(np.median(pooled))
            records.append({"vx": vx[i], "vy_abs": vy_abs[j], "wz_abs": wz_abs[k], "samples": len(pooled),
                            "median_m": table[i, j, k] if pooled else None,
                            "p10_m": float(np.percentile(pooled, 10)) if pooled else None,
                            "p90_m": float(np.percentile(pooled, 90)) if pooled else None, "falls": falls})
            bar.update()
    return table, records


def main(argv=None) -> dict:
    from eval.sweep import _git_state
    from scout_env.locomotion.policy import POLICY_DIR, SHIPPED, load_policy
    from scout_env.mapping import GaitMarginReference, ProprioConfig
    from scout_env.mapping.gait_margin import table_path_for

    a = parse_args(argv)
    policy_path = Path(a.policy) if a.policy else POLICY_DIR / SHIPPED[a.gravity]
    out = a.out or table_path_for(policy_path)
    env = plane_env(0.0, a.gravity, controller=load_policy(policy_path, gravity=a.gravity))
    t0 = time.time()
    table, records = measure(env, a.vx, a.vy, a.wz, a.seconds, progress=not a.quiet)
    if not np.isfinite(table).all():
        bad = [(r["vx"], r["vy_abs"], r["wz_abs"]) for r in records if r["median_m"] is None]
        raise SystemExit(f"no margin measured at grid points {bad} (the policy fell at once?); "
                         f"leave them off the grid (--vx/--vy/--wz)")
    cfg = ProprioConfig()
    source = {"policy": str(policy_path), "policy_sha256": hashlib.sha256(policy_path.read_bytes()).hexdigest()[:16],
              "gravity": a.gravity, "seconds_per_command": a.seconds, "settle_s": SETTLE_S,
              "com_acc_filter_s": cfg.com_acc_filter_s, "support_window_s": cfg.support_window_s,
              "code": _git_state(), "command": "python -m eval.gait_margin --gravity " + a.gravity +
              (f" --policy {a.policy}" if a.policy else "") + (" --force" if a.force else "")}
    ref = GaitMarginReference(vx=tuple(a.vx), vy_abs=tuple(a.vy), wz_abs=tuple(a.wz),
                              margin=tuple(tuple(tuple(float(v) for v in r) for r in p) for p in table),
                              source=json.dumps(source, sort_keys=True))
    doc = ref.to_dict() | {"points": records, "wall_s": round(time.time() - t0, 1)}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"{policy_path.name} ({a.gravity}), flat ground, median margin of eq. 7 [m] per command; "
          f"{a.seconds:g} s each, first {SETTLE_S:g} s left out; wall {doc['wall_s']:.0f} s")
    print("| vx | |vy| | " + " | ".join(f"|wz| {w:g}" for w in a.wz) + " |")
    print("|" + " --- |" * (2 + len(a.wz)))
    for i, j in itertools.product(range(len(a.vx)), range(len(a.vy))):
        print(f"| {a.vx[i]:g} | {a.vy[j]:g} | " + " | ".join(f"{table[i, j, k]:.3f}" for k in range(len(a.wz))) + " |")
    falls = [f for r in records for f in r["falls"]]
    if falls:
        print(f"falls on flat ground: {falls}")
    print(f"written: {out}")
    return doc


if __name__ == "__main__":
    main()
