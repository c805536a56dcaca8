"""Re-run, with the current code, the episodes of a report that a fix changes: those with a stand-up.

    python -m eval.rerun --episodes eval/results/pooled40/episodes.csv --out runs/fix20 [--workers 2] [--list]
    python -m eval.rerun --episodes eval/results/regolith_mu01/episodes.csv --out runs/fix21_mu01 -- --regolith-friction 0.1

A stand-up (after a fall, or a rescue from a trap) is where the mission's state is rebuilt by hand, so fixes
there change only the episodes that had one; the others stay bit-identical and need no re-run. (A rule that adds
stand-ups where there were none, as session 26's stuck-in-place rescue, can change any episode: re-run the sweep.) Each episode
is planned as `eval.sweep` plans it (the row's variant, RoI and seed) into OUT/<variant>/<roi>/seed<k>/, with the
sweep's protocol options after `--` (those of the command that made the report: --regolith-friction,
--proprio-weights, ...; none = the sweep's defaults; a report made before session 23 also needs
--no-renav-rescue, one made before session 26 --no-renav-rescue-fallback --stuck-rescue-goals 0: without them
the re-run episodes follow another protocol than those they are laid over); then lay OUT over the sweep folders
and run `eval.report`
(README, Results).
"""
from __future__ import annotations

import argparse
import csv
import sys

from eval.cli import existing_file, number, output_dir

# eval.sweep settings that say which episodes run, where and how, not what an episode is: eval.rerun's own
_NOT_PROTOCOL = ("out", "rois", "seeds", "seed_start", "variants", "workers", "list", "no_progress", "runner")


def sweep_protocol(options=()) -> tuple:
    """(MissionConfig kwargs, SweepConfig, earth policy) of eval.sweep given `options` (its protocol flags, e.g.
    ["--regolith-friction", "0.1"]; none: eval.sweep's defaults, which since session 23 include the
    re-navigation rescue: add "--no-renav-rescue" for a report made before; since session 26 its fallback and the
    stuck-in-place rescue: "--no-renav-rescue-fallback", "--stuck-rescue-goals", "0"), read from the sweep's own parser
    (no copy to drift; an unknown flag exits with its usage message). ValueError for a setting that is not a
    protocol option (compared by value against the parser's defaults, whatever the spelling) or does not hold."""
    from eval import sweep

    parser = sweep.build_parser()
    args = parser.parse_args(["--out", ".", *options])
    defaults = parser.parse_args(["--out", "."])
    bad = [f"--{k.replace('_', '-')}" for k in _NOT_PROTOCOL if getattr(args, k) != getattr(defaults, k)]
    if bad:
        raise ValueError(f"{' '.join(bad)} after '--': give only the sweep's protocol options there (the episodes, "
                         f"their folder and the workers are eval.rerun's)")
    base, cfg = sweep.protocol(args)
    return base, cfg, args.earth_policy


def with_standups(rows) -> list[dict]:
    """The rows with at least one fall (any stage) or rescue."""
    return [r for r in rows if int(r["falls"]) > 0 or int(r["rescues"]) > 0]


def main(argv=None) -> dict:
    from eval import sweep

    ap = argparse.ArgumentParser(prog="python -m eval.rerun", description=__doc__.split("\n")[0],
                                 epilog="After '--': eval.sweep's protocol options of the command that made the "
                                        "report (e.g. -- --regolith-friction 0.1); none = the sweep's defaults.")
    ap.add_argument("--episodes", type=existing_file, required=True, help="a report's episodes.csv")
    ap.add_argument("--out", type=output_dir, required=True, help="folder of the re-runs")
    ap.add_argument("--workers", type=number(int, 1, True, "processes"), default=2, help="episodes at once")
    ap.add_argument("--list", action="store_true", help="list the episodes, run nothing")
    argv = sys.argv[1:] if argv is None else list(argv)
    own, options = (argv[:argv.index("--")], argv[argv.index("--") + 1:]) if "--" in argv else (argv, [])
    a = ap.parse_args(own)
    try:
        base, cfg, earth_policy = sweep_protocol(options)
    except ValueError as e:
        ap.error(str(e))
    with open(a.episodes, newline="") as f:
        rows = with_standups(list(csv.DictReader(f)))
    # longest first (the CSV's wall time), so the workers end together
    rows.sort(key=lambda r: -float(r.get("wall_s") or 0.0))
    eps = [ep for r in rows for ep in sweep.plan_episodes([r["roi"]], [int(r["seed"])], [r["variant"]],
                                                          base, a.out, cfg, earth_policy)]
    if a.list:
        for ep in eps:
            print(ep.name)
        return {"planned": len(eps), "ran": 0, "failures": []}
    res = sweep.run_sweep(eps, a.workers)
    for fail in res["failures"]:
        print(f"  FAILED {fail['variant']}/{fail['roi']}/seed{fail['seed']}: {fail['error']}")
    return res


if __name__ == "__main__":
    main()
