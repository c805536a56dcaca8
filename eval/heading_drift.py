"""Exploration under a heading drift: mapped as posed, registered in translation, registered with the yaw.

    python -m eval.heading_drift SWEEP_DIR [SWEEP_DIR ...] --out DIR [--roi A]

Reads eval.sweep folders made with `--pose-yaw-drift` (variants `posenoise`, `posenoise_registered`, the latter with
and without `--registration-yaw`; each also with `--heading-fix-period`, an absolute heading fix, as an arm of its
own, and the yaw fit with `--registration-gyro-bias`, the gyro bias estimated, as the arm `bias`, and with
`--registration-gyro-bias-blended` too as `bias_blend`) and ground-truth
`paper` episodes of the same seeds, sorts the episodes into arms, and writes
DIR/heading_drift.md (mean +- std per arm; paired tests, by terrain seed, of registration with the yaw against each
other arm) and DIR/heading_drift.png (each metric per arm, mean and 95 % CI).
"""
from __future__ import annotations

import argparse
import math
import textwrap

import numpy as np

from eval.cli import pose_metric, renav_goal_share, run_sweep_study, sweep_study_parser
from eval.explore import yaw_drift_deg_per_min

ARMS = {"truth": "ground-truth poses", "posed": "mapped as posed", "shift": "registered (translation)",
        "yaw": "registered (translation + yaw)", "posed_fix": "mapped as posed, heading fixes",
        "shift_fix": "registered (translation), heading fixes",
        "yaw_fix": "registered (translation + yaw), heading fixes",
        "bias": "registered (translation + yaw), gyro bias estimated",
        "bias_blend": "registered (translation + yaw), gyro bias estimated, blended map time"}
METRICS = ("coverage_pct", "time_s", "cot_explore", "cot_renav", "falls", "renav_goal_share", "pose_error_mean_m",
           "pose_yaw_error_mean_deg")
LABELS = {"coverage_pct": "coverage [%]", "time_s": "exploration time [s]", "cot_explore": "CoT exploring",
          "cot_renav": "CoT re-navigating", "falls": "falls per episode",
          "renav_goal_share": "re-navigation goals reached", "pose_error_mean_m": "mapped-pose error [m]",
          "pose_yaw_error_mean_deg": "mapped heading error [deg]"}
COMPARISONS = (("yaw", "shift"), ("yaw", "posed"), ("yaw", "truth"), ("shift", "posed"),
               ("yaw_fix", "yaw"), ("yaw_fix", "shift_fix"), ("yaw_fix", "truth"), ("shift_fix", "shift"),
               ("posed_fix", "posed"), ("bias", "yaw"), ("bias", "truth"), ("bias", "yaw_fix"),
               ("bias_blend", "bias"), ("bias_blend", "yaw"))


def arm_of(row) -> str | None:
    """Which arm an episode belongs to; None for one of no arm (another variant, or pose noise without a heading
    drift)."""
    if row["variant"] == "paper":
        return "truth"
    if float(row.get("pose_yaw_drift_rad_per_s") or 0.0) <= 0.0:
        return None
    fix = "_fix" if float(row.get("pose_heading_fix_period_s") or 0.0) > 0.0 else ""
    if row["variant"] == "posenoise":
        return "posed" + fix
    if row["variant"] == "posenoise_registered":
        if str(row.get("pose_registration_gyro_bias")) == "True":
            return "bias_blend" if str(row.get("pose_registration_gyro_bias_blended")) == "True" else "bias"
        return ("yaw" if str(row.get("pose_registration_yaw")) == "True" else "shift") + fix
    return None


def value(row, key: str) -> float:
    """A metric of one episode; ground truth maps every frame at the true pose (0 error)."""
    if key == "renav_goal_share":
        return renav_goal_share(row)
    if key == "pose_yaw_error_mean_deg":
        return math.degrees(pose_metric(row, "pose_yaw_error_mean_rad"))
    return pose_metric(row, key)


def group_rows(rows, roi: str) -> dict:
    """{arm: {seed: row}} for the RoI; ground truth only on seeds a drifting arm ran. ValueError for an episode
    found twice in one arm, or drifting arms run at different heading drifts."""
    arms: dict = {}
    for r in rows:
        arm = arm_of(r) if str(r.get("roi")) == roi else None
        if arm is None:
            continue
        seeds = arms.setdefault(arm, {})
        if r["seed"] in seeds:
            raise ValueError(f"{ARMS[arm]}: RoI-{roi} seed {r['seed']} found twice ({seeds[r['seed']]['dir']} and "
                             f"{r['dir']}): give each run once")
        seeds[r["seed"]] = r
    rates = {float(r["pose_yaw_drift_rad_per_s"]) for a, s in arms.items() if a != "truth" for r in s.values()}
    if len(rates) > 1:
        raise ValueError(f"the drifting episodes ran at several heading drifts {sorted(rates)} rad/s: one per call")
    fixes = {(float(r["pose_heading_fix_period_s"]), float(r.get("pose_heading_fix_std_rad") or 0.0))
             for a, s in arms.items() if a.endswith("_fix") for r in s.values()}
    if len(fixes) > 1:
        raise ValueError(f"the heading-fix episodes ran with several fixes {sorted(fixes)} (period s, std rad): one "
                         f"per call")
    drifting = {s for a, seeds in arms.items() if a != "truth" for s in seeds}
    if "truth" in arms:
        arms["truth"] = {s: r for s, r in arms["truth"].items() if s in drifting}
        if not arms["truth"]:
            del arms["truth"]
    return arms


def heading_md(arms, roi: str, alpha: float = 0.05) -> str:
    from eval.report import _test_table
    from eval.stats import describe, paired_test

    some = next(r for a, s in arms.items() if a != "truth" for r in s.values())
    rate = float(some["pose_yaw_drift_rad_per_s"])
    fixed = [r for a, s in arms.items() if a.endswith("_fix") for r in s.values()]
    fix = (f"; heading fixes every {float(fixed[0]['pose_heading_fix_period_s']):g} s, "
           f"{math.degrees(float(fixed[0].get('pose_heading_fix_std_rad') or 0.0)):.3g} deg std" if fixed else "")
    lines = [f"# Heading drift, RoI-{roi}: {yaw_drift_deg_per_min(rate):.3g} deg/min (a gyro bias), pose noise "
             f"{float(some.get('pose_noise_std') or 0):g} m, drift {float(some.get('pose_drift_per_m') or 0):g} m/m{fix}", "",
             "Mean +- std over seeds (n). Errors are those of the pose each depth frame was mapped at.", "",
             "| arm | n | " + " | ".join(LABELS[m] for m in METRICS) + " |", "|---|---|" + "---|" * len(METRICS)]
    for arm in ARMS:
        if arm not in arms:
            continue
        rows = list(arms[arm].values())
        cells = []
        for m in METRICS:
            d = describe([value(r, m) for r in rows])
            cells.append("n/a" if d.n == 0 else f"{d.mean:.3g} +- {d.std:.2g}" if d.n > 1 else f"{d.mean:.3g}")
        lines.append(f"| {ARMS[arm]} | {len(rows)} | " + " | ".join(cells) + " |")
    for a, b in COMPARISONS:
        if a not in arms or b not in arms:
            continue
        seeds = sorted(set(arms[a]) & set(arms[b]))
        tests = [(LABELS[m], paired_test([value(arms[a][s], m) for s in seeds], [value(arms[b][s], m) for s in seeds]), "")
                 for m in METRICS]
        lines += ["", f"## {ARMS[a]} (A) vs {ARMS[b]} (B)", "",
                  f"Paired over {len(seeds)} terrain seed(s), two-sided.", "", _test_table(tests, alpha)]
    return "\n".join(lines) + "\n"


def heading_figure(arms, roi: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from eval.stats import describe

    present = [a for a in ARMS if a in arms]
    fig, axes = plt.subplots(2, 4, figsize=(max(15, 2.2 * len(present) * 4 / 3), 6.5), constrained_layout=True)
    for ax, m in zip(axes.ravel(), METRICS):
        stats = [describe([value(r, m) for r in arms[a].values()]) for a in present]
        y = np.array([s.mean for s in stats])
        lo = np.array([s.ci_low if np.isfinite(s.ci_low) else s.mean for s in stats])
        hi = np.array([s.ci_high if np.isfinite(s.ci_high) else s.mean for s in stats])
        ax.bar(range(len(present)), y, yerr=[y - lo, hi - y], capsize=3, color=[f"C{i}" for i in range(len(present))])
        ax.set_xticks(range(len(present)), [textwrap.fill(ARMS[a], 13) for a in present], fontsize=7)
        if lo.min() > 0.8 * hi.max():  # all near one level (coverage): bars from 0 would hide the differences
            ax.set_ylim(lo.min() - 0.5 * (hi.max() - lo.min()), hi.max() + 0.2 * (hi.max() - lo.min()))
        ax.set_title(LABELS[m])
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(f"RoI-{roi} under a heading drift: mean and 95 % CI over seeds")
    return fig


def build_parser() -> argparse.ArgumentParser:
    return sweep_study_parser("python -m eval.heading_drift", __doc__.splitlines()[0], "heading_drift")


def main(argv=None) -> dict:
    return run_sweep_study(build_parser(), argv, "heading_drift", group_rows,
                           lambda arms: None if any(a != "truth" for a in arms) else
                           "no posenoise / posenoise_registered episodes with a heading drift (--pose-yaw-drift)",
                           heading_md, heading_figure)


if __name__ == "__main__":
    main()
