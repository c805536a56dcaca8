"""Re-run, with the current code, the episodes of a report that a fix changes: those with a stand-up.

    python -m eval.rerun --episodes eval/results/pooled40/episodes.csv --out runs/fix20 [--workers 2] [--list]

A stand-up (after a fall, or a rescue from a trap) is where the mission's state is rebuilt by hand, so fixes
there change only the episodes that had one; the others stay bit-identical and need no re-run. Each episode
is planned as `eval.sweep` plans it (the sweep's default protocol, the row's variant, RoI and seed) into
OUT/<variant>/<roi>/seed<k>/; then lay OUT over the sweep folders and run `eval.report` (README, Results).
"""
from __future__ import annotations

import argparse
import csv

from eval.cli import existing_file, number, output_dir

def sweep_defaults() -> dict:
    """The protocol of eval.sweep's defaults (sweeps 27 and 40): what eval.sweep.main starts every variant from
    when no option is given, read from the sweep's own parser (no copy to drift)."""
    from eval import sweep

    return sweep.protocol_base(sweep.build_parser().parse_args(["--out", "."]))


def with_standups(rows) -> list[dict]:
    """The rows with at least one fall (any stage) or rescue."""
    return [r for r in rows if int(r["falls"]) > 0 or int(r["rescues"]) > 0]


def main(argv=None) -> dict:
    from eval import sweep

    ap = argparse.ArgumentParser(prog="python -m eval.rerun", description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=existing_file, required=True, help="a report's episodes.csv")
    ap.add_argument("--out", type=output_dir, required=True, help="folder of the re-runs")
    ap.add_argument("--workers", type=number(int, 1, True, "processes"), default=2, help="episodes at once")
    ap.add_argument("--list", action="store_true", help="list the episodes, run nothing")
    a = ap.parse_args(argv)
    with open(a.episodes, newline="") as f:
        rows = with_standups(list(csv.DictReader(f)))
    # longest first (the CSV's wall time), so the workers end together
    rows.sort(key=lambda r: -float(r.get("wall_s") or 0.0))
    base = sweep_defaults()
    eps = [ep for r in rows for ep in sweep.plan_episodes([r["roi"]], [int(r["seed"])], [r["variant"]],
                                                          base, a.out)]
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
