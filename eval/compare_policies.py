"""Is one locomotion policy better than another? Random-command tracking over many terrain seeds, with statistics.

    python -m eval.compare_policies --policies BASE.pt NEW.pt [...] --seeds 1001-1100 --out DIR [--workers 2]

Every policy walks `eval.tracking`'s random-command run on every seed: the same DEM and, with `--commands
navigation`, the same command sequence (its own random stream; a steer back from the DEM edge is inserted where a
policy's walk needs it); the `full` set shares its stream with the respawn yaws, so after a first fall or steer
the commands differ between policies. The first policy is the baseline: each other one is compared with it
over the same seeds, falls as Poisson rates (exact conditional binomial test, rate ratio with an exact CI) and
per-seed fall counts (Wilcoxon), tracking errors and CoT by paired tests (`eval.stats.paired_test`). A 300 s run
takes ~4 s of one core, so 100 seeds x 2 policies is ~7 min on 2 cores; 12 seeds (eval.tracking's reported set)
cannot tell 4 falls from 8 (rate ratio CI 0.5-9).

Writes DIR/<label>/s<seed>.json (one per run; an interrupted comparison resumes), DIR/per_seed.csv,
DIR/compare.md (table, tests, the command) and DIR/compare.png.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
import shlex
import signal
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from eval.cli import DefaultsFormatter, existing_dir, existing_file, number, output_dir, policy_gravity_error
from eval.tracking import COMMAND_SETS, COMMANDS_HELP, TrackingConfig

METRICS = ("mean_abs_err_v", "mean_abs_err_wz", "cot")  # per-seed values compared by paired tests
METRIC_LABELS = {"mean_abs_err_v": "err_v [m/s]", "mean_abs_err_wz": "err_wz [rad/s]", "cot": "CoT"}
MIN_SEEDS = 5  # fewer paired seeds: the tests' p-values and CIs say next to nothing (warned, not refused)


@dataclass(frozen=True)
class Run:
    """One tracking run: which policy (its label), which seed, and where its result goes."""
    label: str
    policy: str | None  # None: the shipped policy for `gravity`
    gravity: str
    seed: int
    duration_s: float
    hold_s: float
    commands: str  # eval.tracking.COMMAND_SETS
    out_json: str


def seed_list(text: str) -> list[int]:
    """'1001-1100' or '5' or '3,7,9-12' -> seeds (each >= 0, no repeats)."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            lo, _, hi = part.partition("-")
            a, b = int(lo), int(hi) if hi else int(lo)
        except ValueError:
            raise argparse.ArgumentTypeError(f"seeds {text!r}: {part!r} is not N or N-M: a seed N or a range N-M "
                                             f"(inclusive) of integers >= 0, e.g. 1001-1100") from None
        if a < 0 or b < a:
            raise argparse.ArgumentTypeError(f"seeds {text!r}: {part!r} needs 0 <= N <= M")
        seeds.extend(range(a, b + 1))
    if len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"seeds {text!r}: a seed is listed twice")
    return seeds


def default_labels(policies) -> list[str]:
    """File stems ('shipped' for None), made unique with their parent folder where two stems agree."""
    stems = ["shipped" if p is None else Path(p).stem for p in policies]
    return [f"{Path(p).parent.name}_{s}" if p is not None and stems.count(s) > 1 else s
            for p, s in zip(policies, stems)]


def plan_runs(policies, labels, seeds, gravity: str, duration_s: float, hold_s: float, commands: str,
              out: Path) -> list[Run]:
    return [Run(label, policy, gravity, seed, duration_s, hold_s, commands, str(out / label / f"s{seed}.json"))
            for policy, label in zip(policies, labels) for seed in seeds]


def policy_file(policy: str | None, gravity: str) -> Path:
    """The file a run loads: the given path, or the shipped policy for `gravity`."""
    if policy is not None:
        return Path(policy)
    from scout_env.locomotion.policy import POLICY_DIR, SHIPPED
    return POLICY_DIR / SHIPPED[gravity]


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _settings(run: Run, policy_sha256: str) -> dict:
    """What a stored run must match to be reused: the policy's bytes (not its path: a checkpoint rewritten in
    place is another policy), the seed and every tracking parameter."""
    return {"policy_sha256": policy_sha256, "gravity": run.gravity, "seed": run.seed, "duration_s": run.duration_s,
            "tracking": asdict(TrackingConfig(hold_s=run.hold_s, command_set=run.commands))}


def load_finished(run: Run, policy_sha256: str) -> dict | None:
    """The stored result of `run`, None if it has not run; ValueError naming the file and the differing settings
    if it ran with others (or is unreadable)."""
    path = Path(run.out_json)
    if not path.is_file():
        return None
    try:
        stored = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not a readable result ({e}): delete it to run it again") from None
    want, have = _settings(run, policy_sha256), stored.get("settings") or {}
    if have != want:
        differ = sorted(k for k in set(want) | set(have) if want.get(k) != have.get(k))
        raise ValueError(f"{path} was run with other settings ({', '.join(differ)} differ"
                         f"{': another policy file' if 'policy_sha256' in differ else ''}): use another --out "
                         f"or delete it")
    return stored


def reuse_index(folders) -> dict[str, Path]:
    """Stored runs of earlier comparisons (`--reuse`): settings (as canonical JSON) -> file, from FOLDER/*/s*.json.
    Matched by settings alone (policy bytes, seed, tracking parameters), so a run is found under any label."""
    index = {}
    for folder in folders:
        for path in sorted(Path(folder).glob("*/s*.json")):
            try:
                settings = json.loads(path.read_text()).get("settings")
            except (json.JSONDecodeError, OSError):
                continue  # not a result: nothing to reuse from it
            if settings:
                index.setdefault(json.dumps(settings, sort_keys=True), path)
    return index


def track_one(run: Run) -> dict:
    """Worker: one random-command run, written to run.out_json; returns the stored dict. An error names the run."""
    try:
        return _track_one(run)
    except Exception as e:
        raise RuntimeError(f"{run.label} (policy {run.policy or 'shipped'}), seed {run.seed}: "
                           f"{type(e).__name__}: {e}") from e


def _track_one(run: Run) -> dict:
    from eval.sweep import _limit_torch_threads
    from eval.tracking import run_tracking
    from scout_env.locomotion.policy import load_policy
    from scout_env.scene import resolve_gravity

    _limit_torch_threads()
    t0 = time.perf_counter()
    path = policy_file(run.policy, run.gravity)
    sha = file_sha256(path)
    controller = load_policy(path, gravity=run.gravity)  # ~0.1 s against ~4 s of walking: no cache
    cfg = TrackingConfig(hold_s=run.hold_s, command_set=run.commands)
    out = run_tracking(controller, resolve_gravity(run.gravity), run.seed, run.duration_s, cfg)
    out.update({"settings": _settings(run, sha), "label": run.label, "policy": str(path),
                "wall_s": time.perf_counter() - t0})
    from eval.outputs import json_clean
    out_path = Path(run.out_json)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_suffix(".tmp")
    tmp.write_text(json.dumps(json_clean(out), indent=1, allow_nan=False))
    tmp.replace(out_path)  # a run killed mid-write leaves no half file that would count as finished
    return out


def _init_track_worker() -> None:
    from eval.sweep import _init_worker
    _init_worker()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it stops the workers


def run_all(runs, workers: int, progress: bool = True, reuse=()) -> tuple[dict[tuple[str, int], dict], int]:
    """Results of every run by (label, seed), and how many ran: stored ones are read (from the run's own file, or
    copied to it from a `reuse` folder's run of the same settings), the others run in `workers` processes. A
    failed run or a dead worker stops the rest (RuntimeError); finished runs stay on disk."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    from tqdm import tqdm

    from eval.sweep import stop_pool

    if workers < 1:
        raise ValueError(f"workers={workers!r} must be >= 1")
    shas = {(p, g): file_sha256(policy_file(p, g)) for p, g in {(r.policy, r.gravity) for r in runs}}
    results, todo = {}, []
    index = reuse_index(reuse) if reuse else {}
    for run in runs:
        sha = shas[(run.policy, run.gravity)]
        stored = load_finished(run, sha)
        if stored is None and (found := index.get(json.dumps(_settings(run, sha), sort_keys=True))) is not None:
            stored = {**json.loads(found.read_text()), "label": run.label}
            Path(run.out_json).parent.mkdir(parents=True, exist_ok=True)
            Path(run.out_json).write_text(json.dumps(stored))
        if stored is None:
            todo.append(run)
        else:
            results[(run.label, run.seed)] = stored
    if not todo:
        return results, 0
    bar = tqdm(total=len(todo), desc="tracking runs", unit="run", disable=not progress)
    pool = ProcessPoolExecutor(min(workers, len(todo)), mp_context=mp.get_context("spawn"),
                               initializer=_init_track_worker)
    try:
        futures = {pool.submit(track_one, run): run for run in todo}
        for fut in as_completed(futures):
            try:
                out = fut.result()
            except BrokenProcessPool as e:  # a worker was killed (OOM, segfault): say which run, do not hang
                run = futures[fut]
                raise RuntimeError(f"a worker process died with runs in flight (first reported: {run.label}, seed "
                                   f"{run.seed}; {e})") from None
            results[(out["label"], out["settings"]["seed"])] = out
            bar.update(1)
    except BaseException:
        stop_pool(pool)
        raise
    else:
        pool.shutdown(wait=True)
    finally:
        bar.close()
    return results, len(todo)


@dataclass(frozen=True)
class PolicySummary:
    label: str
    n: int
    hours: float
    falls: int
    falls_per_h: float
    falls_per_h_low: float
    falls_per_h_high: float
    seeds_with_fall: int
    means: dict      # metric -> eval.stats.Description


def _hours(rows: list[dict]) -> float:
    """Walking time of stored runs, the exposure of the fall rates."""
    return sum(r["settings"]["duration_s"] for r in rows) / 3600.0


def summarize(label: str, rows: list[dict]) -> PolicySummary:
    from eval.stats import describe, poisson_rate_interval

    hours = _hours(rows)
    falls = sum(int(r["falls"]) for r in rows)
    lo, hi = poisson_rate_interval(falls, hours)
    means = {m: describe([math.nan if r[m] is None else r[m] for r in rows]) for m in METRICS}
    return PolicySummary(label, len(rows), hours, falls, falls / hours, lo, hi, sum(r["falls"] > 0 for r in rows),
                         means)


def compare(base_rows: list[dict], rows: list[dict]) -> dict:
    """Paired tests of one policy against the baseline over the seeds both ran (same order)."""
    from eval.stats import compare_rates, paired_test

    def col(rs, m):
        return [math.nan if r[m] is None else r[m] for r in rs]

    return {"falls": compare_rates(sum(r["falls"] for r in base_rows), _hours(base_rows), sum(r["falls"] for r in rows),
                                   _hours(rows)),
            "falls_per_seed": paired_test([float(r["falls"]) for r in rows], [float(r["falls"]) for r in base_rows]),
            **{m: paired_test(col(rows, m), col(base_rows, m)) for m in METRICS}}


def _fmt(x: float, spec: str = ".3f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def summary_table(summaries: list[PolicySummary]) -> str:
    head = ("| policy | seeds | hours | falls (seeds with one) | falls per hour (95 % CI) | err_v m/s | err_wz rad/s "
            "| CoT |\n| --- | --- | --- | --- | --- | --- | --- | --- |")
    lines = [head]
    for s in summaries:
        def mean_ci(m):
            d = s.means[m]
            return f"{_fmt(d.mean)} ({_fmt(d.ci_low)}-{_fmt(d.ci_high)})"
        lines.append(f"| {s.label} | {s.n} | {s.hours:.2f} | {s.falls} ({s.seeds_with_fall}) | {s.falls_per_h:.2f} "
                     f"({s.falls_per_h_low:.2f}-{s.falls_per_h_high:.2f}) | {mean_ci('mean_abs_err_v')} | "
                     f"{mean_ci('mean_abs_err_wz')} | {mean_ci('cot')} |")
    return "\n".join(lines)


def comparison_lines(base: str, label: str, c: dict) -> list[str]:
    f = c["falls"]
    lines = [f"- **{label} vs {base}** ({c['mean_abs_err_v'].n} seeds): falls {f.count_b} vs {f.count_a}, rate ratio "
             f"{_fmt(f.ratio, '.2f')} (95 % CI {_fmt(f.ci_low, '.2f')}-{_fmt(f.ci_high, '.2f')}), exact p = "
             f"{f.p:.3g}; per-seed fall counts Wilcoxon p = {_fmt(c['falls_per_seed'].p_w, '.3g')}"]
    for m in METRICS:
        t = c[m]
        lines.append(f"  - {METRIC_LABELS[m]}: {_fmt(t.mean_a)} vs {_fmt(t.mean_b)}, difference {_fmt(t.mean_diff)} "
                     f"(95 % CI {_fmt(t.ci_low)} to {_fmt(t.ci_high)}), paired t p = {_fmt(t.p_t, '.3g')}, "
                     f"Wilcoxon p = {_fmt(t.p_w, '.3g')}" + (f" [{t.n_dropped} seeds without a value]"
                                                             if t.n_dropped else ""))
    return lines


def comparison_figure(summaries: list[PolicySummary], path: Path, what: str = "") -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(13, 3.4))
    x = range(len(summaries))
    labels = [s.label for s in summaries]
    rate = [s.falls_per_h for s in summaries]
    axes[0].bar(x, rate, color="tab:red", yerr=[[r - s.falls_per_h_low for r, s in zip(rate, summaries)],
                                                [s.falls_per_h_high - r for r, s in zip(rate, summaries)]], capsize=4)
    axes[0].set_title("falls per hour (exact 95 % CI)")
    for ax, m in zip(axes[1:], METRICS):
        d = [s.means[m] for s in summaries]
        ax.bar(x, [v.mean for v in d], color="tab:blue",
               yerr=[[v.mean - v.ci_low for v in d], [v.ci_high - v.mean for v in d]], capsize=4)
        ax.set_title(f"{METRIC_LABELS[m]} (mean, 95 % CI)")
    for ax in axes:
        ax.set_xticks(list(x), labels, rotation=20, ha="right", fontsize=8)
    n = summaries[0].n
    fig.suptitle(f"random-command tracking{what}, {n} terrain seeds x {summaries[0].hours * 3600 / max(n, 1):g} s "
                 f"each (bars: unpaired CIs; the tests in compare.md are paired)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_per_seed_csv(path: Path, labels, seeds, results) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", "seed", "falls", *METRICS, "steady_err_v", "steady_err_wz", "distance_m"])
        for label in labels:
            for seed in seeds:
                r = results[(label, seed)]
                w.writerow([label, seed, r["falls"], *[r[m] for m in METRICS], r["steady_err_v"], r["steady_err_wz"],
                            r["distance_m"]])


FALL_SITE_FIELDS = ("t", "reason", "x", "y", "command", "slope_deg", "relief_0.5m", "nearest_rock")


def write_fall_sites_csv(path: Path, labels, seeds, results) -> None:
    """Every fall: the policy, seed and eval.tracking's fall site (time, cause, place, command, ground, rock)."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", "seed", *FALL_SITE_FIELDS])
        for label in labels:
            for seed in seeds:
                for site in results[(label, seed)].get("fall_sites") or []:
                    w.writerow([label, seed, *[json.dumps(site.get(k)) if isinstance(site.get(k), (list, dict))
                                               else site.get(k) for k in FALL_SITE_FIELDS]])


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m eval.compare_policies", description=__doc__.split("\n")[0],
                                formatter_class=DefaultsFormatter)
    p.add_argument("--policies", nargs="+", required=True, metavar="POLICY",
                   help="TorchScript policies or train.locomotion checkpoints; the first is the baseline; "
                        "'shipped' = the shipped policy for --gravity")
    p.add_argument("--labels", nargs="+", default=None,
                   help="one name per policy (default: each file's stem, 'shipped' for the shipped policy; "
                        "where two stems agree, <parent folder>_<stem>)")
    p.add_argument("--seeds", type=seed_list, default="1001-1100",
                   help="terrain seeds: a seed N or a range N-M (inclusive), e.g. 1001-1100, or a comma list such "
                        "as 3,7,9-12; seeds are >= 0 (every seed is unseen in training). Unlike eval.sweep's "
                        "--seeds this is not a count: '--seeds 5' is the single seed 5 (default 1001-1100)")
    p.add_argument("--duration", type=number(float, 0.02, True, "s of random commands per seed"), default=300.0,
                   help="s of random commands per seed")
    p.add_argument("--hold", type=number(float, 0.02, True, "s each random command is held"),
                   default=TrackingConfig.hold_s,
                   help="s each random command is held")
    p.add_argument("--commands", choices=COMMAND_SETS, default=TrackingConfig.command_set, help=COMMANDS_HELP)
    p.add_argument("--gravity", choices=("moon", "earth"), default="moon", help="scene gravity")
    p.add_argument("--workers", type=number(int, 1, True, "worker processes"), default=os.cpu_count() or 1,
                   help="worker processes (one core each)")
    p.add_argument("--out", type=output_dir, required=True, help="output folder (new, or one to resume)")
    p.add_argument("--reuse", nargs="+", default=[], type=existing_dir, metavar="FOLDER",
                   help="earlier --out folders: a run of the same policy file (by its bytes), seed and settings "
                        "found there is copied in instead of walked again, under this command's label")
    return p


def main(argv=None) -> dict:
    ap = build_parser()
    a = ap.parse_args(argv)
    policies = [None if p == "shipped" else p for p in a.policies]
    for p in policies:
        if p is not None:
            try:
                existing_file(p)
            except argparse.ArgumentTypeError as e:
                ap.error(f"--policies: {e}")
            if why := policy_gravity_error(p, a.gravity, "--policies"):
                ap.error(why)
    labels = a.labels or default_labels(policies)
    flag = "--labels" if a.labels else "the default labels (file names)"
    if len(labels) != len(policies):
        ap.error(f"--labels: {len(labels)} names for {len(policies)} policies")
    if len(set(labels)) != len(labels):
        ap.error(f"{flag} {labels}: names must be unique (they are folder names under --out)"
                 + ("" if a.labels else "; pass --labels"))
    if bad := [lb for lb in labels if not lb or "/" in lb or "|" in lb or lb.startswith(".")]:
        ap.error(f"{flag} {bad}: a label is a folder name and a table cell (no '/' or '|', not empty, "
                 f"no leading '.')")
    if len(a.seeds) < MIN_SEEDS:
        print(f"warning: --seeds {','.join(map(str, a.seeds))} is {len(a.seeds)} seed(s); the statistics on "
              f"n < {MIN_SEEDS} are not meaningful (--seeds is a seed N or a range N-M, e.g. 1001-1100, not a count)",
              file=sys.stderr)
    runs = plan_runs(policies, labels, a.seeds, a.gravity, a.duration, a.hold, a.commands, a.out)
    from eval.sweep import _interrupt
    t0 = time.perf_counter()
    signal.signal(signal.SIGTERM, _interrupt)  # a kill ends like Ctrl-C: workers stopped, finished runs kept
    try:
        results, n_ran = run_all(runs, a.workers, reuse=a.reuse)
    except ValueError as e:  # a stored run of other settings: nothing has run yet
        ap.error(str(e))
    except (KeyboardInterrupt, RuntimeError) as e:
        why = "interrupted" if isinstance(e, KeyboardInterrupt) else f"failed: {e}"
        print(f"compare_policies {why}; finished runs are in {a.out}, and the same command resumes", file=sys.stderr)
        raise SystemExit(130 if isinstance(e, KeyboardInterrupt) else 1) from None
    wall = time.perf_counter() - t0
    rows = {lb: [results[(lb, s)] for s in a.seeds] for lb in labels}
    summaries = [summarize(lb, rows[lb]) for lb in labels]
    comparisons = {lb: compare(rows[labels[0]], rows[lb]) for lb in labels[1:]}
    a.out.mkdir(parents=True, exist_ok=True)
    write_per_seed_csv(a.out / "per_seed.csv", labels, a.seeds, results)
    write_fall_sites_csv(a.out / "fall_sites.csv", labels, a.seeds, results)
    what = f" ('{a.commands}' commands, {a.gravity})"
    comparison_figure(summaries, a.out / "compare.png", what)
    ran = (f"{n_ran} ran in {wall:.0f} s wall on {min(a.workers, n_ran)} worker process(es)" if n_ran
           else "none ran")
    text = ["# Policy comparison: random-command tracking", "",
            f"`python -m eval.compare_policies {shlex.join(sys.argv[1:] if argv is None else argv)}`", "",
            f"{len(a.seeds)} terrain seeds x {a.duration:g} s, gravity {a.gravity}, '{a.commands}' commands held "
            f"{a.hold:g} s; {len(runs)} runs: {ran}, {len(runs) - n_ran} read from earlier runs (this folder's"
            f"{', or --reuse folders' if a.reuse else ''}). "
            f"Baseline: {labels[0]}.", "", summary_table(summaries), ""]
    for lb, c in comparisons.items():
        text += comparison_lines(labels[0], lb, c)
    text += ["", "Falls: events over hours walked, exact Poisson CIs; the rate test conditions on the total count. "
                 "After a fall the robot is respawned and the run goes on, so a seed can fall more than once; every "
                 "fall is in fall_sites.csv.",
             "![comparison](compare.png)", ""]
    (a.out / "compare.md").write_text("\n".join(text))
    print(summary_table(summaries))
    for lb, c in comparisons.items():
        print("\n".join(comparison_lines(labels[0], lb, c)))
    print(f"-> {a.out / 'compare.md'}, per_seed.csv, fall_sites.csv, compare.png ({wall:.0f} s wall)")
    return {"summaries": [asdict(s) for s in summaries], "comparisons": comparisons, "wall_s": wall}


if __name__ == "__main__":
    main()
