"""Missions of two or more eval.sweep folders compared episode by episode: is one policy (or any setting the folders
differ in) better on missions than another?

    python -m eval.compare_sweeps BASELINE_SWEEP OTHER_SWEEP [...] [--labels L ...] --out DIR

Each folder is one arm; the first is the baseline. An arm may also be an earlier report's episodes.csv (e.g.
eval/results/table1/episodes.csv, with the fall_sites.csv beside it), whose run folders are on another machine.
Episodes pair on (variant, RoI, terrain seed), and only pairs found in both arms count. Writes DIR/compare_sweeps.md (mean +- std per arm and RoI; paired t and Wilcoxon tests
per RoI and pooled; falls also as an exact Poisson rate per simulated hour, pooled, and by stage, reason and slope
per arm) and DIR/compare_sweeps.png (each metric per arm and RoI, mean and 95 % CI). Trajectories differ between
CPU models, so every arm should come from one machine: the report names the run environments of its episodes.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from eval.cli import DefaultsFormatter, output_dir, read_sweeps, renav_goal_share, write_study

STEM = "compare_sweeps"
METRICS = ("coverage_pct", "time_s", "distance_m", "cot_explore", "cot_renav", "falls", "renav_goal_share",
           "targets")
LABELS = {"coverage_pct": "coverage [%]", "time_s": "exploration time [s]", "distance_m": "exploration distance [m]",
          "cot_explore": "CoT exploring", "cot_renav": "CoT re-navigating", "falls": "falls per episode",
          "renav_goal_share": "re-navigation goals reached", "targets": "exploration targets"}
SECONDS_PER_HOUR = 3600.0


def value(row: dict, key: str) -> float:
    """A metric of one episode (NaN where the summary lacks it); the re-navigation goal share is reached / planned."""
    from eval.report import _num

    return renav_goal_share(row) if key == "renav_goal_share" else _num(row, key)


def index_arm(rows, label: str) -> dict:
    """{(variant, roi, seed): row}; ValueError naming both folders for an episode found twice in one arm."""
    out: dict = {}
    for r in rows:
        key = (r["variant"], str(r["roi"]), int(r["seed"]))
        if key in out:
            raise ValueError(f"arm {label!r}: {key[0]} RoI-{key[1]} seed {key[2]} found twice ({out[key]['dir']} and "
                             f"{r['dir']}): give each episode once per arm")
        out[key] = r
    return out


def shared_keys(arms: dict) -> list[tuple]:
    """The (variant, roi, seed) keys every arm ran, sorted."""
    keys = set.intersection(*(set(a) for a in arms.values()))
    return sorted(keys)


def rois_of(keys) -> list[str]:
    return sorted({k[1] for k in keys})


def fall_rates(arms: dict, keys, base: str, other: str):
    """Falls over simulated hours of the shared episodes, other against base (eval.stats.compare_rates)."""
    from eval.stats import compare_rates

    def totals(label):
        rows = [arms[label][k] for k in keys]
        falls = sum(int(value(r, "falls")) for r in rows)
        hours = sum(value(r, "sim_s") for r in rows) / SECONDS_PER_HOUR
        return falls, hours

    fa, ha = totals(base)
    fb, hb = totals(other)
    return compare_rates(fa, ha, fb, hb)


def compare_md(arms: dict, alpha: float = 0.05) -> str:
    from eval.report import _test_table, environments_md, falls_md
    from eval.stats import describe, paired_test

    labels = list(arms)
    base = labels[0]
    keys = shared_keys(arms)
    rois = rois_of(keys)
    lines = ["# Missions compared episode by episode", "",
             f"{len(keys)} episode(s) every arm ran, paired on (variant, RoI, terrain seed); baseline "
             f"**{base}**.", "",
             "| arm | folder(s) | policy |", "|---|---|---|"]
    for label in labels:
        rows = [arms[label][k] for k in keys]
        folders = sorted({str(r.get("from_csv") or Path(r["dir"]).parents[2]) for r in rows})
        policies = sorted({str(r.get("policy", "unknown")) for r in rows})
        lines.append(f"| {label} | {', '.join(folders)} | {'; '.join(policies)} |")
    lines += [""] + environments_md([arms[label][k] for label in labels for k in keys])
    lines += ["", "Mean +- std over the shared episodes (n per RoI).", "",
              "| arm | RoI | n | " + " | ".join(LABELS[m] for m in METRICS) + " |",
              "|---|---|---|" + "---|" * len(METRICS)]
    for roi in rois:
        sel = [k for k in keys if k[1] == roi]
        for label in labels:
            cells = []
            for m in METRICS:
                d = describe([value(arms[label][k], m) for k in sel])
                cells.append("n/a" if d.n == 0 else f"{d.mean:.3g} +- {d.std:.2g}" if d.n > 1 else f"{d.mean:.3g}")
            lines.append(f"| {label} | {roi} | {len(sel)} | " + " | ".join(cells) + " |")
    lines += ["", "## Falls per arm (eval.report's fall sites)", ""]
    for label in labels:
        lines += [f"**{label}**", "", falls_md([arms[label][k] for k in keys]), ""]
    for other in labels[1:]:
        rate = fall_rates(arms, keys, base, other)
        lines += ["", f"## {other} (A) vs {base} (B)", "",
                  f"Falls over the shared episodes' simulated time: {rate.count_b} in {rate.exposure_b:.2f} h "
                  f"({rate.count_b / rate.exposure_b:.2f} per hour) vs {rate.count_a} in {rate.exposure_a:.2f} h "
                  f"({rate.count_a / rate.exposure_a:.2f} per hour); rate ratio {rate.ratio:.2f} "
                  f"(95 % CI {rate.ci_low:.2f}-{rate.ci_high:.2f}), exact p = {rate.p:.3g}.", "",
                  "Paired tests per RoI and over all RoIs, two-sided.", ""]
        tests = []
        for m in METRICS:
            for roi in rois + ["all"]:
                sel = keys if roi == "all" else [k for k in keys if k[1] == roi]
                t = paired_test([value(arms[other][k], m) for k in sel], [value(arms[base][k], m) for k in sel])
                tests.append((f"{LABELS[m]}, {'all RoIs' if roi == 'all' else 'RoI-' + roi}", t, ""))
        lines.append(_test_table(tests, alpha))
    return "\n".join(lines) + "\n"


def compare_figure(arms: dict):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from eval.stats import describe

    labels = list(arms)
    keys = shared_keys(arms)
    rois = rois_of(keys)
    fig, axes = plt.subplots(2, 4, figsize=(15, 6.5), constrained_layout=True)
    width = 0.8 / len(labels)
    for ax, m in zip(axes.ravel(), METRICS):
        for i, label in enumerate(labels):
            stats = [describe([value(arms[label][k], m) for k in keys if k[1] == roi]) for roi in rois]
            y = np.array([s.mean for s in stats])
            lo = np.array([s.ci_low if np.isfinite(s.ci_low) else s.mean for s in stats])
            hi = np.array([s.ci_high if np.isfinite(s.ci_high) else s.mean for s in stats])
            ax.bar(np.arange(len(rois)) + (i - (len(labels) - 1) / 2) * width, y, width, yerr=[y - lo, hi - y],
                   capsize=3, color=f"C{i}", label=label)
        ax.set_xticks(range(len(rois)), [f"RoI-{r}" for r in rois])
        if m == "coverage_pct":  # all near 98-99 %: bars from 0 would hide the differences
            ax.set_ylim(95, 100)
        ax.set_title(LABELS[m])
        ax.grid(alpha=0.3, axis="y")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Missions per arm, {len(keys)} shared episodes: mean and 95 % CI per RoI")
    return fig


def read_arm(ap: argparse.ArgumentParser, path: Path) -> list[dict]:
    """One arm's episodes: an eval.sweep folder's, or the rows of an earlier report's episodes.csv."""
    if path.is_file():
        from eval.report import load_episodes_csv

        if path.suffix != ".csv":
            ap.error(f"{path}: a file arm must be an eval.report episodes.csv (or give a sweep folder)")
        return load_episodes_csv(path)
    return read_sweeps(ap, [path])


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m eval.compare_sweeps", description=__doc__.splitlines()[0],
                                 formatter_class=DefaultsFormatter)
    ap.add_argument("sweeps", nargs="+", type=Path,
                    help="eval.sweep output folders (or a report's episodes.csv), one arm each; the first is the "
                         "baseline")
    ap.add_argument("--labels", nargs="+", help="one name per folder (default: each folder's name)")
    ap.add_argument("--alpha", type=float, default=0.05, help="significance level of the tests, in (0, 1)")
    ap.add_argument("--out", required=True, type=output_dir, help=f"where {STEM}.md / .png go")
    return ap


def main(argv=None) -> dict:
    ap = build_parser()
    args = ap.parse_args(argv)
    if len(args.sweeps) < 2:
        ap.error(f"give at least two sweep folders (got {len(args.sweeps)}): a baseline and one to compare")
    labels = args.labels or [p.name for p in args.sweeps]
    if len(labels) != len(args.sweeps):
        ap.error(f"--labels gave {len(labels)} name(s) for {len(args.sweeps)} folder(s): one per folder")
    if len(set(labels)) != len(labels):
        ap.error(f"--labels (or the folder names) {labels} repeat a name: give each arm its own")
    if not 0.0 < args.alpha < 1.0:
        ap.error(f"--alpha {args.alpha} must be in (0, 1)")
    try:
        arms = {label: index_arm(read_arm(ap, p), label) for label, p in zip(labels, args.sweeps)}
    except ValueError as e:
        ap.error(str(e))
    empty = [str(p) for label, p in zip(labels, args.sweeps) if not arms[label]]
    if empty:
        ap.error(f"no finished episode (VARIANT/ROI/seedN/summary.json) under {', '.join(empty)}")
    if not shared_keys(arms):
        ap.error(f"no episode (variant, RoI, seed) is in every folder of {', '.join(map(str, args.sweeps))}")
    write_study(args.out, STEM, compare_md(arms, args.alpha), compare_figure(arms))
    return arms


if __name__ == "__main__":
    main()
