"""How exploration degrades with registration drift, mapped as posed vs with scan-to-map registration.

    python -m eval.pose_sensitivity SWEEP_DIR [SWEEP_DIR ...] --out DIR [--roi A]

Reads the finished episodes of eval.sweep folders (variants `paper`, `posenoise`, `posenoise_registered`; a
folder may hold several drift levels, e.g. runs made with different `--pose-drift`), groups them by variant and
(pose noise, drift), and writes DIR/pose_sensitivity.md (mean +- std per group, and at each drift level the paired
test registered vs as posed over the seeds both ran) and DIR/pose_sensitivity.png (each metric against the drift,
with the ground-truth `paper` episodes as the zero-drift point of both lines).
"""
from __future__ import annotations

import argparse

import numpy as np

from eval.cli import pose_metric, run_sweep_study, sweep_study_parser

METRICS = ("coverage_pct", "time_s", "distance_m", "cot_explore", "cot_renav", "falls", "pose_error_mean_m")
LABELS = {"coverage_pct": "coverage [%]", "time_s": "exploration time [s]", "distance_m": "exploration distance [m]",
          "cot_explore": "CoT exploring", "cot_renav": "CoT re-navigating", "falls": "falls per episode",
          "pose_error_mean_m": "mapped-pose error [m]"}
VARIANTS = {"posenoise": "mapped as posed", "posenoise_registered": "scan-to-map registration"}


def group_rows(rows, roi: str) -> dict:
    """{(variant, noise_std, drift_per_m): {seed: row}} for the RoI's paper / posenoise* episodes; `paper` (ground
    truth) only on seeds some pose-noise run used, so that every level is compared on the same terrains."""
    groups: dict = {}
    for r in rows:
        if str(r.get("roi")) != roi or r["variant"] not in ("paper", *VARIANTS):
            continue
        if float(r.get("pose_yaw_drift_rad_per_s") or 0.0) > 0 or str(r.get("pose_registration_yaw")) == "True":
            continue  # the heading-drift study's episodes: not a drift level of this one
        key = (r["variant"], float(r.get("pose_noise_std") or 0.0), float(r.get("pose_drift_per_m") or 0.0))
        seeds = groups.setdefault(key, {})
        if r["seed"] in seeds:
            raise ValueError(f"{r['variant']} RoI-{roi} seed {r['seed']} at pose noise {key[1]} m / drift {key[2]} "
                             f"found twice ({seeds[r['seed']]['dir']} and {r['dir']}): give each run once")
        seeds[r["seed"]] = r
    noisy = {s for (v, _, _), seeds in groups.items() if v != "paper" for s in seeds}
    for key in [k for k in groups if k[0] == "paper"]:  # ground truth on the seeds the noisy runs used
        groups[key] = {s: r for s, r in groups[key].items() if s in noisy}
        if not groups[key]:
            del groups[key]
    return groups


def levels(groups) -> list[tuple[float, float]]:
    """(noise, drift) levels of the pose-noise variants, by drift."""
    return sorted({(n, d) for v, n, d in groups if v != "paper"}, key=lambda nd: (nd[1], nd[0]))


def sensitivity_md(groups, roi: str, alpha: float = 0.05) -> str:
    from eval.report import _test_table
    from eval.stats import describe, paired_test

    lines = [f"# Pose noise and drift, RoI-{roi}: mapped as posed vs scan-to-map registration", "",
             "Mean +- std over seeds (n). `pose_error_mean_m`: mean horizontal error of the pose each depth frame "
             "was mapped at. `paper` = ground-truth poses.", "",
             "| variant | noise [m] | drift [m/m] | n | " + " | ".join(METRICS) + " |",
             "|---|---|---|---|" + "---|" * len(METRICS)]
    for key in sorted(groups, key=lambda k: (k[2], k[1], k[0] != "paper", k[0])):
        rows = list(groups[key].values())
        cells = []
        for m in METRICS:
            d = describe([pose_metric(r, m) for r in rows])
            cells.append("n/a" if d.n == 0 else f"{d.mean:.3g} +- {d.std:.2g}" if d.n > 1 else f"{d.mean:.3g}")
        lines.append(f"| {key[0]} | {key[1]:g} | {key[2]:g} | {len(rows)} | " + " | ".join(cells) + " |")
    for noise, drift in levels(groups):
        plain, reg = groups.get(("posenoise", noise, drift)), groups.get(("posenoise_registered", noise, drift))
        lines += ["", f"## Registered vs as posed at noise {noise:g} m, drift {drift:g} m/m", ""]
        if not plain or not reg:
            lines.append("Only one of the two variants ran at this level: no paired test.")
            continue
        seeds = sorted(set(plain) & set(reg))
        tests = [(m, paired_test([pose_metric(reg[s], m) for s in seeds], [pose_metric(plain[s], m) for s in seeds]), "")
                 for m in METRICS]
        lines += [f"A = `posenoise_registered`, B = `posenoise`, paired over {len(seeds)} seed(s), two-sided.", "",
                  _test_table(tests, alpha)]
    return "\n".join(lines) + "\n"


def sensitivity_figure(groups, roi: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from eval.stats import describe

    fig, axes = plt.subplots(2, 4, figsize=(15, 6.5), constrained_layout=True)
    axes = axes.ravel()
    truth = [r for (v, _, _), seeds in groups.items() if v == "paper" for r in seeds.values()]
    for ax, m in zip(axes, METRICS):
        for variant, label in VARIANTS.items():
            pts = [(0.0, describe([pose_metric(r, m) for r in truth]))] if truth else []
            pts += [(d, describe([pose_metric(r, m) for r in groups[(variant, n, d)].values()]))
                    for n, d in levels(groups) if (variant, n, d) in groups]
            pts = [(x, s) for x, s in pts if s.n]
            if not pts:
                continue
            x = 100.0 * np.array([p[0] for p in pts])
            y = np.array([p[1].mean for p in pts])
            lo = np.array([p[1].ci_low if np.isfinite(p[1].ci_low) else p[1].mean for p in pts])
            hi = np.array([p[1].ci_high if np.isfinite(p[1].ci_high) else p[1].mean for p in pts])
            ax.errorbar(x, y, yerr=[y - lo, hi - y], marker="o", capsize=3, label=label)
        ax.set_title(LABELS[m])
        ax.set_xlabel("drift [% of distance walked]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].axis("off")
    noise = sorted({n for n, _ in levels(groups)})
    axes[-1].text(0.0, 0.5, f"RoI-{roi}; mean and 95 % CI over seeds.\nWhite registration noise "
                  f"{', '.join(f'{n:g}' for n in noise)} m on each\ndepth frame at drift > 0; drift 0 = ground "
                  "truth (`paper`).", fontsize=9, va="center")
    fig.suptitle("Exploration under registration drift: mapped as posed vs scan-to-map registration")
    return fig


def build_parser() -> argparse.ArgumentParser:
    return sweep_study_parser("python -m eval.pose_sensitivity", __doc__.splitlines()[0], "pose_sensitivity")


def main(argv=None) -> dict:
    return run_sweep_study(build_parser(), argv, "pose_sensitivity", group_rows,
                           lambda g: None if levels(g) else "no posenoise / posenoise_registered episodes",
                           sensitivity_md, sensitivity_figure)


if __name__ == "__main__":
    main()
