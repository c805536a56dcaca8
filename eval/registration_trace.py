"""Per-stage summary of mission episodes' registration traces: is the heading match following the error or not?

    python -m eval.registration_trace EP_DIR [EP_DIR ...] [--json OUT]

Each EP_DIR is one episode of `eval.explore` / `eval.sweep` run with `--pose-registration` (it holds
registration_trace.csv, one row per sensor frame, and trajectory.csv, whose `stage` column dates the approach,
exploration and re-navigation). Per episode and stage it prints the frames, how many matched and how many in yaw,
the heading error the frames were mapped at (mean, max), and the slope of the yaw match against the heading error
the frame was matched at: -1 for a match that undoes the error, ~0 where the match is scatter that does not see it
(session 30's RoI-C runaway: slope -0.01 at 0.5-2 deg of scatter per frame).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from scout_env.envs.explore import STAGES
from scout_env.mapping.wrappers import REGISTRATION_TRACE_COLUMNS

STAGE_NAMES = {v: k for k, v in STAGES.items()}
REQUIRED_COLUMNS = ("t", "yaw_err_matched_rad", "yaw_err_mapped_rad", "matched", "yaw_estimated", "yaw_match_rad",
                    "pos_err_mapped_m")
MIN_FRAMES_FOR_SLOPE = 10


def load_registration_trace(ep_dir) -> dict[str, np.ndarray]:
    """registration_trace.csv of one episode as {column: array}; a missing file, or one without the columns this
    summary reads, is an error naming the file. Columns added later (REGISTRATION_TRACE_COLUMNS) read as NaN from an
    older trace."""
    path = Path(ep_dir) / "registration_trace.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no registration trace (run the episode with --pose-registration)")
    from eval.report import load_csv_columns
    out = load_csv_columns(path)
    missing = [c for c in REQUIRED_COLUMNS if c not in out]
    if missing:
        raise ValueError(f"{path}: no column(s) {missing} (has {list(out)})")
    n = len(out["t"])
    return {**{k: np.full(n, np.nan) for k in REGISTRATION_TRACE_COLUMNS if k not in out}, **out}


def frame_stages(frame_t, traj_t, traj_stage) -> np.ndarray:
    """The stage of each frame time: that of the last trajectory row at or before it (the first row's before it)."""
    i = np.searchsorted(np.asarray(traj_t), np.asarray(frame_t), side="right") - 1
    return np.asarray(traj_stage, dtype=int)[np.clip(i, 0, len(traj_t) - 1)]


def stage_stats(trace: dict, stages: np.ndarray) -> dict[str, dict]:
    """{stage name: stats} over the frames of each stage present (see the module docstring)."""
    out = {}
    yaw_used = (trace["matched"] > 0) & (trace["yaw_estimated"] > 0) & (trace["yaw_match_rad"] != 0)
    for code in np.unique(stages):
        m = stages == code
        u = m & yaw_used
        err, match = trace["yaw_err_matched_rad"][u], trace["yaw_match_rad"][u]
        slope = resid = float("nan")
        if u.sum() >= MIN_FRAMES_FOR_SLOPE and np.ptp(err) > 0:
            slope, icpt = np.polyfit(err, match, 1)
            resid = float(np.degrees(np.std(match - (slope * err + icpt), ddof=2)))
        mapped = np.degrees(np.abs(trace["yaw_err_mapped_rad"][m]))
        out[STAGE_NAMES.get(int(code), str(code))] = {
            "frames": int(m.sum()), "matched": int((m & (trace["matched"] > 0)).sum()), "yaw_matched": int(u.sum()),
            # matches whose yaw was past the trust limit (None from a trace written before the column)
            "yaw_rejected": (None if np.isnan(trace["yaw_rejected_rad"][m]).all()
                             else int((np.abs(trace["yaw_rejected_rad"][m]) > 0).sum())),
            "yaw_err_mapped_mean_deg": float(mapped.mean()), "yaw_err_mapped_max_deg": float(mapped.max()),
            "yaw_match_slope": float(slope), "yaw_match_scatter_deg": resid,
            "pos_err_mapped_mean_m": float(trace["pos_err_mapped_m"][m].mean()),
            "t_start": float(trace["t"][m].min()), "t_end": float(trace["t"][m].max())}
    return out


def episode_stats(ep_dir) -> dict[str, dict]:
    from eval.report import load_trace
    trace = load_registration_trace(ep_dir)
    traj = load_trace(ep_dir)
    return stage_stats(trace, frame_stages(trace["t"], traj["t"], traj["stage"]))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.registration_trace", description=__doc__.split("\n")[0])
    p.add_argument("episodes", nargs="+", type=Path, help="episode folders (each with registration_trace.csv)")
    p.add_argument("--json", type=Path, default=None, help="also write {episode: {stage: stats}} here")
    a = p.parse_args(argv)
    result = {}
    for ep in a.episodes:
        try:
            result[str(ep)] = episode_stats(ep)
        except (OSError, ValueError) as e:
            p.error(str(e))
    cols = ("frames", "matched", "yaw_matched", "yaw_rejected", "yaw_err_mapped_mean_deg", "yaw_err_mapped_max_deg",
            "yaw_match_slope", "yaw_match_scatter_deg", "pos_err_mapped_mean_m")
    print("| episode | stage | " + " | ".join(cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for ep, stages in result.items():
        for name, st in stages.items():
            cells = [f"{st[c]:.3g}" if isinstance(st[c], float) else "n/a" if st[c] is None else str(st[c])
                     for c in cols]
            print(f"| {ep} | {name} | " + " | ".join(cells) + " |")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(result, indent=1, allow_nan=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
