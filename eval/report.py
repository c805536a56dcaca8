"""Sweep report: results table beside paper Table I, the issue's targets, significance tests, figures.

Reads only what `eval.outputs.write_outputs` wrote under ROOT/<variant>/<roi>/seed<k>/, so a report
can be rebuilt at any time:  `python -m eval.report ROOT`
"""
from __future__ import annotations

import argparse
import collections
import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eval.cli import number
from eval.stats import StatsConfig
from scout_env.locomotion.spec import COMMAND_AT_REST, MOTIONS


@dataclass(frozen=True)
class PaperRow:
    area_m2: float
    coverage_pct: float
    time_s: float
    distance_m: float
    targets: int


# Paper Table I (Isaac Sim, one trial per RoI).
PAPER_TABLE_I = {
    "A": PaperRow(400.0, 97.72, 430.0, 210.0, 6),
    "B": PaperRow(900.0, 95.04, 620.0, 305.0, 10),
    "C": PaperRow(1600.0, 94.68, 820.0, 410.0, 14),
}


@dataclass(frozen=True)
class IssueTargets:
    min_coverage_pct: float = 98.0      # issue 6: coverage >= 98 % on each RoI
    max_time_ratio: float = 0.8         # time <= 0.8 x paper
    max_distance_ratio: float = 0.8     # distance <= 0.8 x paper
    min_seeds: int = 5                  # "over at least 5 terrain seeds"
    max_v: float = 0.6                  # v_max <= 0.6 m/s
    min_realtime_factor: float = 30.0   # RoI-C episode in <= 1/30 of its simulated time on one core
    realtime_roi: str = "C"


ISSUE_TARGETS = IssueTargets()

METRICS = ("coverage_pct", "time_s", "distance_m", "targets", "cot_explore", "cot_renav", "falls", "rescues",
           "renav_time_s", "renav_distance_m", "renav_targets", "renav_targets_reached", "renav_rescues",
           "stuck_rescues",
           "approach_time_s", "wall_s", "sim_s", "realtime_factor",
           "renav_regolith_distance_m", "explore_regolith_distance_m", "renav_trail_share",
           "time_to_paper_coverage_s", "distance_to_paper_coverage_m", "pose_error_mean_m", "pose_yaw_error_mean_rad",
           *(f"{stage}_{motion}_s" for stage in ("explore", "renav") for motion in MOTIONS),
           "cot_explore_walking", "cot_renav_walking")
TABLE_METRICS = ("coverage_pct", "time_s", "distance_m", "targets", "cot_explore", "cot_renav", "falls",
                 "rescues", "realtime_factor")
HEADERS = {"coverage_pct": "Coverage (%)", "time_s": "Time (s)", "distance_m": "Distance (m)",
           "targets": "Targets", "cot_explore": "CoT explore", "cot_renav": "CoT renav", "falls": "Falls",
           "rescues": "Rescues", "realtime_factor": "RT factor"}
VARIANT_ORDER = ("paper", "geometric", "earth", "posenoise", "posenoise_registered", "regolith", "regolith_geometric")
FALL_SITE_FIELDS = ("t", "stage", "reason", "x", "y", "yaw", "command", "in_place_turn_share", "mean_abs_wz", "mean_vx",
                    "slope_deg", "slope_body_max_deg")


@dataclass(frozen=True)
class CheckConfig:
    speed_tolerance: float = 1.05   # mean speed may exceed v_max by 5 % (policy tracking overshoot), no more
    coverage_drop_pp: float = 1.0   # coverage only grows; a drop beyond 1 pp means the map was lost
    coverage_match_pp: float = 1.0  # summary coverage vs the trace's last exploration sample
    clock_tolerance_s: float = 2.0  # the trace is sampled at ~1 Hz
    # re-navigation goals reached / driven, below which its CoT is flagged as covering part of the route only
    # (e.g. the scout enclosed by lethal cells: every later goal fails with "no path"); a few failed or fallen
    # goals are ordinary (RoI-C: ~5 of ~190)
    renav_reached_min: float = 0.8


def episode_checks(summary: dict, trace: dict | None, cfg: CheckConfig = CheckConfig()) -> list[str]:
    """Internal-consistency warnings of one episode (empty list = nothing suspicious).

    These catch bookkeeping errors (clock or map resets, mis-counted distance) that would make
    the table's numbers meaningless, so the report can say so instead of averaging them."""
    out = []

    def num(k):
        return _num(summary, k)

    t, d, v = num("time_s"), num("distance_m"), num("v_max")
    if t > 0 and np.isfinite(d) and np.isfinite(v) and d / t > cfg.speed_tolerance * v:
        out.append(f"exploration mean speed {d / t:.2f} m/s exceeds v_max {v:g} m/s (distance or time mis-counted)")
    stages = sum(x for x in (num("approach_time_s"), t, num("renav_time_s")) if np.isfinite(x))
    if np.isfinite(num("sim_s")) and num("sim_s") + cfg.clock_tolerance_s < stages:
        out.append(f"sim_s {num('sim_s'):.1f} s is less than approach + exploration + re-navigation = {stages:.1f} s "
                   f"(simulation clock reset?)")
    sites = summary.get("fall_sites")
    if sites is not None and np.isfinite(num("falls")) and len(sites) != num("falls"):
        out.append(f"falls {num('falls'):.0f} but {len(sites)} fall site(s) recorded (a fall counted twice or not at all)")
    cfg_renav = (summary.get("config") or {}).get("renavigate", True)
    if cfg_renav and summary.get("targets") and not np.isfinite(num("cot_renav")):
        out.append("re-navigation was requested but gave no CoT (no distance walked?)")
    reached, n_goals = num("renav_targets_reached"), num("renav_targets")
    if cfg_renav and n_goals > 0 and np.isfinite(reached) and reached < cfg.renav_reached_min * n_goals:
        out.append(f"re-navigation reached {reached:.0f} of {n_goals:.0f} goals (< {cfg.renav_reached_min:.0%}; the others "
                   f"failed, timed out or ended in a fall): its CoT and time cover part of the route")
    if trace is not None and len(trace.get("t", [])):
        tt, cov, st = (np.asarray(trace[k], dtype=float) for k in ("t", "coverage_pct", "stage"))
        if np.any(np.diff(tt) < 0):
            out.append("trace time runs backwards (simulation clock reset?)")
        c = np.nan_to_num(cov, nan=0.0)
        drops = np.maximum.accumulate(c) - c
        if drops.max() > cfg.coverage_drop_pp:
            k = int(np.argmax(drops))
            out.append(f"coverage fell {drops.max():.1f} pp below its running maximum at t = {tt[k]:.0f} s "
                       f"(map reset?)")
        expl = np.flatnonzero(st <= 1)
        c_end = num("coverage_pct")
        if expl.size and np.isfinite(c_end) and abs(cov[expl[-1]] - c_end) > cfg.coverage_match_pp:
            out.append(f"summary coverage {c_end:.1f} % but the trace ends exploration at {cov[expl[-1]]:.1f} %")
        if np.isfinite(num("sim_s")) and abs(tt[-1] - num("sim_s")) > cfg.clock_tolerance_s + 1.0:
            out.append(f"trace ends at t = {tt[-1]:.0f} s but sim_s = {num('sim_s'):.0f} s")
    return out


# ---------------------------------------------------------------- loading
# "On the exploration trail": within the Go2's half-width plus a margin of where it walked while exploring
TRAIL_RADIUS_M = 0.3
TRAIL_STEP_M = 0.05  # the ~1 Hz trace is sampled at most this far apart along each segment
TRAIL_JUMP_M = 2.0  # a longer step between ~1 Hz samples (v_max 0.6 m/s) is a stand-up elsewhere, not walked


def _walked_samples(xy: np.ndarray, step: float = TRAIL_STEP_M, jump: float = TRAIL_JUMP_M):
    """Sub-segment midpoints (M, 2) along the polyline `xy` and their lengths (M,): non-finite rows dropped,
    segments longer than `jump` (a respawn) and of zero length (standing) left out."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    if len(xy) < 2:
        return np.zeros((0, 2)), np.zeros(0)
    seg = np.diff(xy, axis=0)
    length = np.linalg.norm(seg, axis=1)
    keep = (length > 0) & (length <= jump)
    start, seg, length = xy[:-1][keep], seg[keep], length[keep]
    n = np.maximum(np.ceil(length / step).astype(int), 1)
    k = np.repeat(np.arange(len(seg)), n)
    s = np.concatenate([(np.arange(m) + 0.5) / m for m in n]) if len(n) else np.zeros(0)
    return start[k] + s[:, None] * seg[k], np.repeat(length / n, n)


def renav_trail_share(trace: dict, radius: float = TRAIL_RADIUS_M) -> float:
    """Share of the re-navigation path's length (trace stage 2) lying within `radius` of the exploration path
    (stage 1): how much re-navigation reuses ground the scout has walked. Jumps (stand-ups after a fall or a
    trap) are not path. NaN without a walked stretch of either stage."""
    from scipy.spatial import cKDTree

    stage = np.asarray(trace["stage"])
    xy = np.column_stack([trace["x"], trace["y"]])
    walked, _ = _walked_samples(xy[stage == 1])
    renav, weight = _walked_samples(xy[stage == 2])
    if not len(walked) or not weight.sum() > 0:
        return math.nan
    dist, _ = cKDTree(walked).query(renav, distance_upper_bound=radius)
    return float(weight[np.isfinite(dist)].sum() / weight.sum())


def coverage_reached(trace: dict, t0: float, level_pct: float, stage_distance_m: float | None = None):
    """(time, distance) of exploration (stage 1) from `t0` until the coverage first reached `level_pct`;
    (nan, nan) if it never did. Distance = the trace's speed integrated (trapezoid) up to that sample, scaled
    by `stage_distance_m` / the whole stage's integral when given (the recorder sums every control step; the
    1 s speed samples alone are within 1.3 % of it over the 120 episodes of eval/results/table1)."""
    keep = np.asarray(trace["stage"]) == 1
    t, cov, v = (np.asarray(trace[k], dtype=float)[keep] for k in ("t", "coverage_pct", "speed"))
    hit = np.flatnonzero(cov >= level_pct)
    if not hit.size:
        return math.nan, math.nan
    i = int(hit[0])
    integral = lambda n: float(np.sum((v[1:n] + v[:n - 1]) * np.diff(t[:n])) / 2)  # trapezoid (numpy 1.26 too)
    walked = integral(i + 1)
    if stage_distance_m is not None and np.isfinite(stage_distance_m):
        whole = integral(t.size)
        walked = walked * stage_distance_m / whole if whole > 0 else math.nan
    return float(t[i] - t0), walked


def _paper_coverage_metrics(row: dict, trace: dict) -> dict:
    """time_to_paper_coverage_s / distance_to_paper_coverage_m of an episode (nan without a paper row)."""
    from eval.figures import explore_t0
    p = PAPER_TABLE_I.get(row.get("roi"))
    if p is None:
        return {"time_to_paper_coverage_s": math.nan, "distance_to_paper_coverage_m": math.nan}
    t, d = coverage_reached(trace, explore_t0(trace, row.get("approach_time_s")), p.coverage_pct,
                            _num(row, "distance_m"))
    return {"time_to_paper_coverage_s": t, "distance_to_paper_coverage_m": d}


def motion_metrics(row: dict) -> dict:
    """Flat columns of a summary's per-stage motion split (mission._Recorder.motion_summary): time walking,
    turning in place and standing per stage, and eq. 6 over the walking steps; NaN in summaries written before
    session 36, which had no split."""
    out = {}
    for stage in ("explore", "renav"):
        split = row.get(f"motion_{stage}") or {}
        for motion in MOTIONS:
            out[f"{stage}_{motion}_s"] = float(split[motion]["time_s"]) if motion in split else math.nan
        out[f"cot_{stage}_walking"] = float(split.get("cot_walking", math.nan))
    return out


def load_episodes(root) -> list[dict]:
    """One row per finished episode: its summary.json plus 'variant', 'dir' and, from its trajectory.csv,
    'renav_trail_share' and the time and distance to the paper's coverage."""
    rows = []
    for path in sorted(Path(root).glob("*/*/seed*/summary.json")):
        row = json.loads(path.read_text())
        row["variant"] = path.parents[2].name
        row["dir"] = str(path.parent)
        row.update(motion_metrics(row))
        try:
            trace = load_trace(path.parent)
            row["renav_trail_share"] = renav_trail_share(trace)
            row.update(_paper_coverage_metrics(row, trace))
        except (OSError, ValueError, KeyError):  # no or a malformed trace: the consistency checks name it
            row.update(renav_trail_share=math.nan, time_to_paper_coverage_s=math.nan,
                       distance_to_paper_coverage_m=math.nan)
        rows.append(row)
    return rows


# what the map learnt of the regolith patches (mission.regolith_summary), in episodes.csv so that a pooled report
# keeps its sensing table
REGOLITH_LAYER_KEYS = tuple(f"regolith_{n}_{w}" for n in ("slip", "t_p", "t_c") for w in ("on", "off"))
# columns of episodes.csv / fall_sites.csv (this module's own output) read back as numbers
_CSV_FLOAT_KEYS = METRICS + REGOLITH_LAYER_KEYS + ("v_max", "pose_noise_std", "pose_drift_per_m",
                                                   "pose_yaw_drift_rad_per_s", "pose_heading_fix_period_s",
                                                   "pose_heading_fix_std_rad")
_SITE_FLOAT_KEYS = ("t", "x", "y", "yaw", "in_place_turn_share", "mean_abs_wz", "mean_vx", "slope_deg",
                    "slope_body_max_deg")
_NO_TRACE = "no trace here: pooled from"  # coverage_curves' reason for a pooled row, grouped in the report


def _csv_value(text: str, numeric: bool):
    """A csv cell as the summary held it: int, float, None (written empty) or the text."""
    if not numeric:
        return text
    if text == "":
        return None
    try:
        return int(text)
    except ValueError:
        return float(text)


def load_episodes_csv(path) -> list[dict]:
    """Rows of an earlier report's episodes.csv (e.g. eval/results/episodes.csv, whose run folders are on
    another machine), so one report can pool seeds run in different sessions.

    Fall sites come from the fall_sites.csv beside it when there is one (then every row has its list, empty
    for an episode without a fall); without it the rows count as written before fall sites were recorded.
    Such rows carry no trace: the coverage figure leaves them out, and their consistency checks are the
    ones of the report that wrote the file (not stored there, so not repeated)."""
    path = Path(path)
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        missing = {"variant", "roi", "seed"} - set(reader.fieldnames or ())
        if missing:
            raise ValueError(f"{path}: not an episodes.csv of eval.report (no column {sorted(missing)})")
        rows = []
        for raw in reader:
            row = {k: _csv_value(v, k in _CSV_FLOAT_KEYS) for k, v in raw.items()}
            row["seed"] = int(raw["seed"])
            row["from_csv"] = str(path)
            rows.append(row)
    sites_path = path.with_name("fall_sites.csv")
    if sites_path.exists():
        by_key = {(r["variant"], r["roi"], r["seed"]): r for r in rows}
        for r in rows:
            r["fall_sites"] = []
        with sites_path.open(newline="") as f:
            for raw in csv.DictReader(f):
                key = (raw["variant"], raw["roi"], int(raw["seed"]))
                if key not in by_key:
                    raise ValueError(f"{sites_path}: a fall of {key} whose episode is not in {path.name}")
                # a column this file predates (e.g. "reason", added in session 21) reads as None
                site = {k: None if raw.get(k) is None else _csv_value(raw[k], k in _SITE_FLOAT_KEYS)
                        for k in FALL_SITE_FIELDS}
                site["reason"] = site["reason"] or None  # written empty for a fall without one
                site["command"] = [float(c) for c in raw["command"].split()]  # written space-separated
                by_key[key]["fall_sites"].append(site)
    return rows


def merge_episodes(rows, extra, replace: bool = False) -> tuple[list[dict], list[tuple]]:
    """rows plus extra, and the (variant, RoI, seed) keys in both. An episode in both is an error unless
    `replace` (rows re-ran it, e.g. after a fix that changes only such episodes): then rows' version is kept.
    Between two included files a duplicate is always an error."""
    key = lambda r: (r["variant"], r["roi"], int(r["seed"]))
    seen = {key(r): r for r in rows}
    both, kept = [], []
    for r in extra:
        if key(r) in seen:
            if not replace or "from_csv" in seen[key(r)]:  # two included files: never silently one of them
                raise ValueError(f"episode {key(r)} is both in {seen[key(r)].get('dir')} and in "
                                 f"{r.get('from_csv', r.get('dir'))}: remove one, or pass --replace-included")
            both.append(key(r))
            continue
        seen[key(r)] = r
        kept.append(r)
    return rows + kept, both


def load_failures(root) -> list[dict]:
    """Episode directories holding error.txt but no summary.json (failed and not yet re-run)."""
    out = []
    for err in sorted(Path(root).glob("*/*/seed*/error.txt")):
        if not (err.parent / "summary.json").exists():
            text = err.read_text().strip().splitlines()
            out.append({"variant": err.parents[2].name, "roi": err.parents[1].name, "seed": err.parent.name[4:],
                        "error": text[-1] if text else "(empty error.txt)", "dir": str(err.parent)})
    return out


def load_trace(ep_dir) -> dict[str, np.ndarray]:
    """trajectory.csv of one episode as {column: float array}."""
    return load_csv_columns(Path(ep_dir) / "trajectory.csv")


def load_csv_columns(path) -> dict[str, np.ndarray]:
    """A numeric CSV with a header line (eval.outputs' trajectory and registration traces) as {column: float
    array}; a row whose length differs from the header's is an error naming the file."""
    path = Path(path)
    with path.open() as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.shape[1] != len(header) and data.size:
        raise ValueError(f"{path}: {data.shape[1]} columns but header names {len(header)}")
    return {k: data[:, i] if data.size else np.zeros(0) for i, k in enumerate(header)}


# ---------------------------------------------------------------- aggregation
def _num(row: dict, key: str) -> float:
    v = row.get(key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def variants_in(rows) -> list[str]:
    present = {r["variant"] for r in rows}
    return [v for v in VARIANT_ORDER if v in present] + sorted(present - set(VARIANT_ORDER))


def aggregate(rows) -> list[dict]:
    """Per (variant, roi): n and a Description of every metric."""
    from eval.stats import describe

    out = []
    for variant in variants_in(rows):
        for roi in sorted({r["roi"] for r in rows if r["variant"] == variant}):
            sel = [r for r in rows if r["variant"] == variant and r["roi"] == roi]
            out.append({"variant": variant, "roi": roi, "n": len(sel), "seeds": sorted(r["seed"] for r in sel),
                        "stats": {m: describe([_num(r, m) for r in sel]) for m in METRICS}})
    return out


def pair_rows(rows_a, rows_b, metric: str, keys=("roi", "seed")) -> tuple[np.ndarray, np.ndarray, int]:
    """Values of metric in rows_a and rows_b matched on keys; also the number of unmatched rows."""
    idx_b = {tuple(r[k] for k in keys): r for r in rows_b}
    a, b = [], []
    for r in rows_a:
        other = idx_b.get(tuple(r[k] for k in keys))
        if other is not None:
            a.append(_num(r, metric))
            b.append(_num(other, metric))
    unmatched = len(rows_a) + len(rows_b) - 2 * len(a)
    return np.asarray(a, dtype=float), np.asarray(b, dtype=float), unmatched


def coverage_curves(rows, variant: str = "paper", dt: float = 1.0, skipped: list | None = None) -> dict:
    """roi -> (t_grid, mean, std, n) of coverage during exploration (stage 1), time from its start.

    An episode whose trace cannot be resampled (missing, or time running backwards) is left out of
    the curves and appended to `skipped` as (dir, reason), so the report can say so."""
    from eval.figures import explore_t0
    from eval.stats import mean_band

    curves = {}
    for roi in sorted({r["roi"] for r in rows if r["variant"] == variant}):
        series = []
        for r in rows:
            if r["variant"] != variant or r["roi"] != roi:
                continue
            if "from_csv" in r:
                if skipped is not None:
                    skipped.append((r["dir"], f"{_NO_TRACE} {r['from_csv']}"))
                continue
            try:
                tr = load_trace(r["dir"])
            except (OSError, ValueError, KeyError) as e:
                if skipped is not None:
                    skipped.append((r["dir"], f"trajectory.csv unreadable: {e}"))
                continue
            keep = tr["stage"] == 1
            t = tr["t"][keep]
            if t.size and np.any(np.diff(t) < 0):
                if skipped is not None:
                    skipped.append((r["dir"], "trace time runs backwards"))
                continue
            if t.size:
                t0 = explore_t0(tr, r.get("approach_time_s"))
                series.append((t - t0, tr["coverage_pct"][keep]))
        if series:
            t_end = max(float(t[-1]) for t, _ in series)
            grid = np.arange(0.0, t_end + dt, dt)
            curves[roi] = (grid, *mean_band(series, grid))
    return curves


# ---------------------------------------------------------------- formatting
def _fmt(x: float, digits: int = 2) -> str:
    if np.isinf(x):
        return "+inf" if x > 0 else "-inf"
    return "n/a" if not np.isfinite(x) else f"{x:.{digits}f}"


def _pm(d, digits: int = 2) -> str:
    if d.n == 0:
        return "n/a"
    return _fmt(d.mean, digits) if d.n == 1 else f"{_fmt(d.mean, digits)} ± {_fmt(d.std, digits)}"


def _p(p: float) -> str:
    return "n/a" if not np.isfinite(p) else (f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}")


def results_table_md(agg) -> str:
    head = ["Variant", "RoI", "n"] + [HEADERS[m] for m in TABLE_METRICS] + ["Paper cov / time / dist / targets"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    digits = {"cot_explore": 3, "cot_renav": 3, "time_s": 0, "distance_m": 0, "targets": 1, "falls": 1, "rescues": 1,
              "realtime_factor": 1}
    for g in agg:
        p = PAPER_TABLE_I.get(g["roi"])
        ref = f"{p.coverage_pct:.2f} / {p.time_s:.0f} / {p.distance_m:.0f} / {p.targets}" if p else "-"
        cells = [g["variant"], f"RoI-{g['roi']}", str(g["n"])]
        cells += [_pm(g["stats"][m], digits.get(m, 2)) for m in TABLE_METRICS] + [ref]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_results_csv(path, agg) -> None:
    fields = ["variant", "roi", "n", "seeds"]
    for m in METRICS:
        fields += [f"{m}_mean", f"{m}_std", f"{m}_ci_low", f"{m}_ci_high"]
    fields += ["paper_coverage_pct", "paper_time_s", "paper_distance_m", "paper_targets"]
    with Path(path).open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for g in agg:
            row = {"variant": g["variant"], "roi": g["roi"], "n": g["n"], "seeds": " ".join(map(str, g["seeds"]))}
            for m in METRICS:
                d = g["stats"][m]
                row.update({f"{m}_mean": d.mean, f"{m}_std": d.std, f"{m}_ci_low": d.ci_low,
                            f"{m}_ci_high": d.ci_high})
            p = PAPER_TABLE_I.get(g["roi"])
            if p:
                row.update(paper_coverage_pct=p.coverage_pct, paper_time_s=p.time_s,
                           paper_distance_m=p.distance_m, paper_targets=p.targets)
            w.writerow(row)


def motion_md(agg) -> str:
    """Each stage's time by commanded motion and eq. 6 over its walking steps beside the stage's, per variant and
    RoI (means over seeds): whether a stage's CoT comes from its walking or from time spent turning in place."""
    have = [g for g in agg if np.isfinite(g["stats"]["cot_explore_walking"].mean)
            or np.isfinite(g["stats"]["cot_renav_walking"].mean)]
    if not have:
        return "No episode has the split (summaries written before session 36)."
    lines = ["| variant | RoI | n | stage | walking s | turning in place s | standing s | walking speed m/s | "
             "CoT walking | CoT stage |", "|---|---|---|---|---|---|---|---|---|---|"]
    for g in have:
        st = g["stats"]
        for stage, dist, cot in (("explore", "distance_m", "cot_explore"), ("renav", "renav_distance_m", "cot_renav")):
            walk = st[f"{stage}_walking_s"].mean
            speed = st[dist].mean / walk if walk > 0 else math.nan  # all but the turns' few cm is walked
            lines.append("| " + " | ".join([g["variant"], f"RoI-{g['roi']}", str(g["n"]), stage,
                                            _fmt(walk, 0), _fmt(st[f"{stage}_turning_s"].mean, 0),
                                            _fmt(st[f"{stage}_standing_s"].mean, 0), _fmt(speed, 3),
                                            _fmt(st[f"cot_{stage}_walking"].mean, 3), _fmt(st[cot].mean, 3)]) + " |")
    return "\n".join(lines)


def targets_md(rows, variant: str = "paper", targets: IssueTargets = ISSUE_TARGETS, alpha: float = StatsConfig.alpha) -> str:
    """PASS/FAIL of issue 6's targets per RoI, on the means over seeds of `variant`."""
    from eval.stats import describe, paired_test

    lines = [f"Variant `{variant}`; rule: mean over seeds (min / max shown); CoT: one-sided paired t-test and "
             f"Wilcoxon both p < {alpha:g}.", "",
             "| RoI | n >= %d | v_max <= %g | coverage >= %g %% | time <= %g x paper | distance <= %g x paper | "
             "no falls | CoT renav < explore (p_t, p_W) | RT factor >= %g (RoI-%s) |"
             % (targets.min_seeds, targets.max_v, targets.min_coverage_pct, targets.max_time_ratio,
                targets.max_distance_ratio, targets.min_realtime_factor, targets.realtime_roi),
             "|---|---|---|---|---|---|---|---|---|"]

    def ok(flag: bool) -> str:
        return "PASS" if flag else "FAIL"

    for roi in sorted({r["roi"] for r in rows if r["variant"] == variant}):
        sel = [r for r in rows if r["variant"] == variant and r["roi"] == roi]
        p = PAPER_TABLE_I.get(roi)
        col = {m: np.array([_num(r, m) for r in sel]) for m in METRICS + ("v_max",)}
        cov, tim, dist = (describe(col[m]) for m in ("coverage_pct", "time_s", "distance_m"))
        falls = np.nansum(col["falls"])
        test = paired_test(col["cot_renav"], col["cot_explore"], alternative="less")
        cot_ok = test.n >= 2 and test.mean_diff < 0 and test.p_t < alpha and test.p_w < alpha
        vmax = np.nanmax(col["v_max"]) if np.isfinite(col["v_max"]).any() else math.nan
        cells = [f"RoI-{roi}", f"{ok(len(sel) >= targets.min_seeds)} ({len(sel)})",
                 f"{ok(vmax <= targets.max_v)} ({_fmt(vmax)})",
                 f"{ok(cov.mean >= targets.min_coverage_pct)} ({_fmt(cov.mean)}; min {_fmt(np.nanmin(col['coverage_pct']))})"]
        if p:
            cells += [f"{ok(tim.mean <= targets.max_time_ratio * p.time_s)} ({_fmt(tim.mean, 0)} vs "
                      f"{targets.max_time_ratio * p.time_s:.0f}; max {_fmt(np.nanmax(col['time_s']), 0)})",
                      f"{ok(dist.mean <= targets.max_distance_ratio * p.distance_m)} ({_fmt(dist.mean, 0)} vs "
                      f"{targets.max_distance_ratio * p.distance_m:.0f}; max {_fmt(np.nanmax(col['distance_m']), 0)})"]
        else:
            cells += ["n/a (no paper row)", "n/a (no paper row)"]
        cells += [f"{ok(falls == 0)} ({falls:.0f})", f"{ok(cot_ok)} ({_p(test.p_t)}, {_p(test.p_w)})"]
        if roi == targets.realtime_roi:
            rt = col["realtime_factor"]
            rt_min = np.nanmin(rt) if np.isfinite(rt).any() else math.nan
            cells.append(f"{ok(rt_min >= targets.min_realtime_factor)} (min {_fmt(rt_min, 1)})")
        else:
            cells.append("-")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def paper_coverage_md(rows, variant: str = "paper", targets: IssueTargets = ISSUE_TARGETS) -> str:
    """Exploration time and distance until the coverage first reached the paper's final coverage of the RoI,
    beside the paper's time and distance and the issue's 0.8 x (which the targets table applies to the end of
    exploration, at >= 98 %)."""
    lines = [f"Variant `{variant}`: exploration until the RoI's coverage first reached the paper's final coverage "
             "(trajectory.csv, 1 s samples; distance = its speed trace integrated, scaled to the stage's distance); "
             "mean ± std over the episodes that reached it (max).", "",
             "| RoI | paper coverage (%%) | reached in | time (s) | paper / %g x (s) | distance (m) | paper / %g x (m) |"
             % (targets.max_time_ratio, targets.max_distance_ratio), "|---|---|---|---|---|---|---|"]
    from eval.stats import describe
    for roi in sorted({r["roi"] for r in rows if r["variant"] == variant}):
        p = PAPER_TABLE_I.get(roi)
        if p is None:
            continue
        sel = [r for r in rows if r["variant"] == variant and r["roi"] == roi]
        t = np.array([_num(r, "time_to_paper_coverage_s") for r in sel])
        d = np.array([_num(r, "distance_to_paper_coverage_m") for r in sel])
        ok = np.isfinite(t)
        if not ok.any():
            lines.append(f"| RoI-{roi} | {p.coverage_pct:.2f} | 0 of {len(sel)} | n/a | {p.time_s:.0f} / "
                         f"{targets.max_time_ratio * p.time_s:.0f} | n/a | {p.distance_m:.0f} / "
                         f"{targets.max_distance_ratio * p.distance_m:.0f} |")
            continue
        lines.append(f"| RoI-{roi} | {p.coverage_pct:.2f} | {ok.sum()} of {len(sel)} | {_pm(describe(t[ok]), 0)} "
                     f"({np.max(t[ok]):.0f}) | {p.time_s:.0f} / {targets.max_time_ratio * p.time_s:.0f} | "
                     f"{_pm(describe(d[ok]), 0)} ({np.nanmax(d[ok]):.0f}) | {p.distance_m:.0f} / "
                     f"{targets.max_distance_ratio * p.distance_m:.0f} |")
    return "\n".join(lines)


def _test_table(tests: list[tuple[str, object, str]], alpha: float) -> str:
    from eval.stats import significance_sentence

    lines = ["| comparison | n | mean A | mean B | mean (A - B) [95 % CI] | d_z | t | p (t) | W | p (Wilcoxon) | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, t, unit in tests:
        ci = f"[{_fmt(t.ci_low, 3)}, {_fmt(t.ci_high, 3)}]" if np.isfinite(t.ci_low) else ""
        drop = f" ({t.n_dropped} NaN pairs dropped)" if t.n_dropped else ""
        note = f" Note: {t.note}." if t.note else ""
        lines.append(f"| {label} | {t.n}{drop} | {_fmt(t.mean_a, 3)} | {_fmt(t.mean_b, 3)} | "
                     f"{_fmt(t.mean_diff, 3)}{unit} {ci} | {_fmt(t.effect_dz, 2)} | {_fmt(t.t_stat, 2)} | "
                     f"{_p(t.p_t)} | {_fmt(t.w_stat, 1)} | {_p(t.p_w)} | "
                     f"{significance_sentence(t, alpha)}{note} |")
    return "\n".join(lines)


def _comparison(rows, var_a: str, var_b: str, metrics, alternative: str = "two-sided"):
    """Paired tests of var_a vs var_b per RoI and pooled over RoIs, matched on (roi, seed)."""
    from eval.stats import paired_test

    ra = [r for r in rows if r["variant"] == var_a]
    rb = [r for r in rows if r["variant"] == var_b]
    tests, unmatched = [], 0
    for m in metrics:
        for roi in sorted({r["roi"] for r in ra}) + ["all"]:
            sa = ra if roi == "all" else [r for r in ra if r["roi"] == roi]
            sb = rb if roi == "all" else [r for r in rb if r["roi"] == roi]
            a, b, un = pair_rows(sa, sb, m)
            if roi == "all":
                unmatched = un
            if a.size:
                tests.append((f"{m}, RoI-{roi}" if roi != "all" else f"{m}, all RoIs", paired_test(a, b, alternative), ""))
    return tests, unmatched


def stats_md(rows, alpha: float = StatsConfig.alpha) -> str:
    """Sections (a)-(d) of the statistics: one paired comparison each, with n, effect size and p."""
    from eval.stats import paired_test

    out = ["## Statistics (paired over terrain seeds)", ""]
    # (a) CoT exploration vs re-navigation, within each episode
    out += ["### (a) CoT: re-navigation vs exploration (paper Fig. 5)", "",
            "A = `cot_renav`, B = `cot_explore` of the same episode; one-sided H1: renav < explore "
            "(paired t-test and Wilcoxon signed-rank, scipy.stats).", ""]
    tests = []
    for variant in variants_in(rows):
        sel = [r for r in rows if r["variant"] == variant]
        for roi in sorted({r["roi"] for r in sel}) + ["all"]:
            s = sel if roi == "all" else [r for r in sel if r["roi"] == roi]
            a = np.array([_num(r, "cot_renav") for r in s])
            b = np.array([_num(r, "cot_explore") for r in s])
            tests.append((f"{variant}, {'all RoIs' if roi == 'all' else 'RoI-' + roi}",
                          paired_test(a, b, alternative="less"), ""))
    out += [_test_table(tests, alpha) if tests else "No episodes.", ""]

    sections = [
        ("(b) Re-navigation on the combined vs the geometry-only costmap", "paper", "geometric",
         ("cot_renav", "renav_time_s", "renav_distance_m", "renav_trail_share", "falls"),
         "A = `paper` (combined costmap, eq. 11), B = `geometric` (T_g only: no proprioception); same seeds, two-sided. "
         f"`renav_trail_share`: share of the re-navigation path within {TRAIL_RADIUS_M} m of the exploration path.",
         None),
        ("(c) Lunar vs Earth gravity", "paper", "earth",
         ("coverage_pct", "time_s", "distance_m", "cot_explore", "cot_renav", "falls"),
         "A = `paper` (moon, 1.62 m/s^2), B = `earth` (9.81 m/s^2, Earth policy); paired by RoI and seed, two-sided.",
         None),
        ("(d) Pose noise / drift in the map registration vs ground-truth poses", "posenoise", "paper",
         ("coverage_pct", "time_s", "distance_m", "cot_explore", "cot_renav"),
         "A = `posenoise`, B = `paper` (ground-truth poses); paired by RoI and seed, two-sided; A - B is the degradation.",
         None),
        ("(d2) Pose noise / drift with scan-to-map registration vs without", "posenoise_registered", "posenoise",
         ("coverage_pct", "time_s", "distance_m", "cot_explore", "cot_renav", "falls", "pose_error_mean_m"),
         "A = `posenoise_registered` (each depth frame matched to the global elevation before it is fused, "
         "scout_env.mapping.registration), B = `posenoise` (mapped as posed); the same pose errors, paired by RoI "
         "and seed, two-sided. `pose_error_mean_m`: mean horizontal error of the pose each frame was mapped at.",
         None),
        ("(d3) Pose noise / drift with scan-to-map registration vs ground-truth poses", "posenoise_registered", "paper",
         ("coverage_pct", "time_s", "distance_m", "cot_explore", "cot_renav", "falls"),
         "A = `posenoise_registered`, B = `paper`; paired by RoI and seed, two-sided; A - B is what registration "
         "leaves of the degradation.",
         None),
        ("(e) Loose-regolith patches: re-navigation on the combined vs the geometry-only costmap", "regolith",
         "regolith_geometric", ("cot_renav", "renav_regolith_distance_m", "renav_time_s", "renav_distance_m",
                                "renav_trail_share", "falls"),
         "Terrain with low-friction discs that depth and T_g cannot see (scout_env.terrain.regolith); A = `regolith` "
         "(combined costmap), B = `regolith_geometric` (T_g only); same seeds and exploration, two-sided.",
         _regolith_sensing_md),
    ]  # (title, variant A, variant B, metrics, blurb, extra(rows, alpha) -> more lines, or None)
    present = set(variants_in(rows))
    for title, va, vb, metrics, blurb, extra in sections:
        out += [f"### {title}", "", blurb, ""]
        if va not in present or vb not in present:
            missing = sorted({va, vb} - present)
            out += [f"Not run: no episodes of variant(s) {missing} (add them with `--variants`).", ""]
            continue
        if va == "paper" and vb == "earth":
            grav = {(r["variant"], r.get("gravity")) for r in rows if r["variant"] in (va, vb)}
            if ("paper", "earth") in grav:
                out += ["Warning: the `paper` variant ran with Earth gravity (`--gravity earth`), so this is not a "
                        "lunar-vs-Earth comparison.", ""]
        tests, unmatched = _comparison(rows, va, vb, metrics)
        out += [_test_table(tests, alpha), ""]
        if unmatched:
            out += [f"{unmatched} episode(s) had no partner with the same (RoI, seed) and were left out.", ""]
        if extra is not None:
            out += extra(rows, alpha)
    return "\n".join(out)


def _regolith_sensing_md(rows, alpha: float) -> list[str]:
    """Did proprioception see the patches? Map layers on walked cells inside vs outside them, per episode."""
    from eval.stats import paired_test

    sel = [r for r in rows if r["variant"] == "regolith"]
    tests = []
    for name, label in (("slip", "slip ratio"), ("t_p", "T_p (eq. 8)"), ("t_c", "T_c (eq. 11)")):
        a = np.array([_num(r, f"regolith_{name}_on") for r in sel])
        b = np.array([_num(r, f"regolith_{name}_off") for r in sel])
        tests.append((f"{label}: walked cells on vs off patches", paired_test(a, b), ""))
    return ["What the map learnt of the patches (`regolith` episodes; A = mean over walked cells inside the "
            "patches, B = outside; two-sided):", "", _test_table(tests, alpha), ""]


def checks_md(rows) -> str:
    """Per-episode consistency warnings (eval.report.episode_checks, stored in summary.json)."""
    flagged = [r for r in rows if r.get("eval_checks")]
    if not flagged:
        return f"All {len(rows)} episode(s) passed the consistency checks."
    lines = [f"**{len(flagged)} of {len(rows)} episode(s) failed consistency checks**; their numbers above are "
             "suspect:", ""]
    for r in flagged:
        lines.append(f"- {r['variant']}/{r['roi']}/seed{r['seed']}: " + "; ".join(r["eval_checks"]))
    return "\n".join(lines)


def fall_site_rows(rows) -> list[dict]:
    """Every recorded fall (summary["fall_sites"]) with its episode's variant, RoI and seed."""
    out = []
    for r in rows:
        for site in r.get("fall_sites") or []:
            out.append({"variant": r["variant"], "roi": r["roi"], "seed": r["seed"],
                        **{k: site.get(k) for k in FALL_SITE_FIELDS}})
    return out


def falls_md(rows) -> str:
    """Per variant and RoI: falls, by stage, by reason (info["fall_reason"]; "not recorded" for falls written
    before reasons were), how many came within a second of an in-place turn, and the steepest ground under
    the body (median over falls). Episodes written before fall sites were recorded are counted apart."""
    if not rows:
        return "No episodes."
    lines = ["| variant | RoI | falls | approach / explore / renav | reason | turning in place in the last 1 s | "
             "slope under the body, max (median deg) | episodes without fall records |",
             "|---|---|---|---|---|---|---|---|"]
    for variant in variants_in(rows):
        for roi in sorted({r["roi"] for r in rows if r["variant"] == variant}):
            sel = [r for r in rows if r["variant"] == variant and r["roi"] == roi]
            old = [r for r in sel if "fall_sites" not in r]
            sites = fall_site_rows([r for r in sel if "fall_sites" in r])
            n = sum(int(r.get("falls", 0)) for r in sel)
            by_stage = [sum(s_["stage"] == st for s_ in sites) for st in ("approach", "explore", "renav")]
            turning = sum((s_["in_place_turn_share"] or 0) > 0 for s_ in sites)
            slopes = [s_["slope_body_max_deg"] for s_ in sites if s_.get("slope_body_max_deg") is not None]
            med = f"{np.median(slopes):.0f}" if slopes else "-"
            reasons = collections.Counter(s_.get("reason") or "not recorded" for s_ in sites)
            why = ", ".join(f"{k} {v}" for k, v in sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0]))) or "-"
            lines.append(f"| {variant} | {roi} | {n} | {' / '.join(map(str, by_stage))} | {why} | "
                         f"{turning} of {len(sites)} | "
                         f"{med} | {len(old)} |")
    return "\n".join(lines)


def write_fall_sites_csv(path, rows) -> None:
    with Path(path).open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["variant", "roi", "seed", *FALL_SITE_FIELDS])
        w.writeheader()
        for site in fall_site_rows(rows):
            w.writerow({**site, "command": " ".join(f"{c:g}" for c in site["command"] or [])})


def failures_md(failures) -> str:
    if not failures:
        return "All episodes finished (no failures recorded)."
    lines = [f"**{len(failures)} episode(s) failed** and are not in the table:", "",
             "| variant | RoI | seed | error |", "|---|---|---|---|"]
    for f in failures:
        lines.append(f"| {f['variant']} | {f['roi']} | {f['seed']} | {str(f['error']).replace('|', '/')[:300]} |")
    return "\n".join(lines)


# ---------------------------------------------------------------- top level
def write_report(root, failures=None, meta: dict | None = None, alpha: float = StatsConfig.alpha,
                 include=(), replace_included: bool = False) -> dict[str, Path]:
    """results.md, results.csv, episodes.csv, fall_sites.csv, coverage_all.png, cot_bars.png (+ variants.png)
    under root; `include`: earlier episodes.csv files whose rows are pooled with root's episodes (an episode in
    both is an error, or with `replace_included` root's re-run of it)."""
    from eval import figures
    from eval.stats import paired_test

    root = Path(root)
    rows = load_episodes(root)
    replaced: dict[str, list] = {}
    for path in include:
        rows, replaced[str(path)] = merge_episodes(rows, load_episodes_csv(path), replace_included)
    if failures is None:
        failures = load_failures(root)
    agg = aggregate(rows)
    paths = {k: root / v for k, v in (("md", "results.md"), ("csv", "results.csv"), ("episodes", "episodes.csv"),
                                      ("coverage_all", "coverage_all.png"), ("cot_bars", "cot_bars.png"),
                                      ("variants", "variants.png"), ("falls", "fall_sites.csv"))}
    write_results_csv(paths["csv"], agg)
    _write_episodes_csv(paths["episodes"], rows)
    write_fall_sites_csv(paths["falls"], rows)

    main_variant = "paper" if any(r["variant"] == "paper" for r in rows) else (variants_in(rows) or ["paper"])[0]
    skipped: list = []
    curves = coverage_curves(rows, main_variant, skipped=skipped) if rows else {}
    paper_pts = {k: (v.time_s, v.coverage_pct) for k, v in PAPER_TABLE_I.items()}
    fig = figures.coverage_all_figure(curves, paper_pts,
                                      title=f"Coverage vs time, variant '{main_variant}' (mean ± std over seeds)")
    fig.savefig(paths["coverage_all"])
    per_roi = {g["roi"]: (g["stats"]["cot_explore"], g["stats"]["cot_renav"]) for g in agg
               if g["variant"] == main_variant}
    notes = {}
    for roi in per_roi:
        sel = [r for r in rows if r["variant"] == main_variant and r["roi"] == roi]
        t = paired_test([_num(r, "cot_renav") for r in sel], [_num(r, "cot_explore") for r in sel], "less")
        notes[roi] = f"renav < explore:\np_t = {_p(t.p_t)}, p_W = {_p(t.p_w)}"
    fig = figures.cot_bars_figure(per_roi, notes,
                                  title=f"CoT exploration vs re-navigation, variant '{main_variant}'")
    fig.savefig(paths["cot_bars"])

    if len(variants_in(rows)) > 1:
        figures.variants_figure(agg, labels=HEADERS).savefig(paths["variants"])
    else:
        del paths["variants"]

    md = ["# Evaluation results", ""]
    for k, v in (meta or {}).items():
        md.append(f"- {k}: {v}")
    if rows:
        md += environments_md(rows)
    for path in include:
        n = sum(r.get("from_csv") == str(Path(path)) for r in rows)
        md.append(f"- pooled: {n} episode(s) from `{path}` (run elsewhere; no trace here, checks as reported there)")
        if replaced.get(str(path)):
            names = ", ".join(f"{v}/{r}/seed{k}" for v, r, k in sorted(replaced[str(path)]))
            md.append(f"- {len(replaced[str(path)])} of that file's episode(s) replaced by this folder's re-runs: "
                      f"{names}")
    md += ["", f"{len(rows)} finished episode(s). Values are mean ± sample std over seeds (n per row); "
           "the paper's Table I is one trial per RoI.", "",
           results_table_md(agg) if agg else "No finished episodes.", "",
           "Definitions (from each episode's summary.json): coverage = % of RoI cells observed at the end of "
           "exploration; time and distance = exploration stage only (from entering the RoI, as Table I); CoT = eq. 6 "
           "over a whole stage (exploration, re-navigation of the same targets); RT factor = simulated / wall "
           "seconds of the episode on one core.", "",
           "## Issue 6 targets", "", targets_md(rows, main_variant) if rows else "No episodes.", "",
           "## At the paper's coverage", "", paper_coverage_md(rows, main_variant) if rows else "No episodes.", "",
           "## Where each stage's CoT comes from", "",
           f"Time by the navigator's command (walking: |v_xy| >= {COMMAND_AT_REST:g} m/s; turning in place: "
           f"|wz| >= {COMMAND_AT_REST:g} rad/s alone; standing: neither), eq. 6 over the walking steps and over the "
           "whole stage; walking speed = the stage's distance / its walking time.", "", motion_md(agg) if agg else "No episodes.", "",
           "## Falls", "", "Every fall is in `fall_sites.csv` (time, stage, pose, the last second's commands, "
           "ground-truth slope at and within 0.35 m of the base).", "", falls_md(rows), "",
           "## Consistency checks", "", checks_md(rows), "",
           stats_md(rows, alpha), "", "## Failures", "", failures_md(failures), ""]
    if skipped:
        md += [f"{len(skipped)} episode(s) left out of coverage_all.png:", ""]
        pooled = collections.Counter(why[len(_NO_TRACE) + 1:] for _, why in skipped if why.startswith(_NO_TRACE))
        md += [f"- {n} pooled from `{path}` (no trace here)" for path, n in pooled.items()]  # one line per file
        md += [f"- `{d}`: {why}" for d, why in skipped if not why.startswith(_NO_TRACE)] + [""]
    md += [
           "Figures: `coverage_all.png` (paper Fig. 4), `cot_bars.png` (paper Fig. 5)"
           + (", `variants.png` (ablations side by side)" if "variants" in paths else "")
           + "; per-episode figures in `<variant>/<roi>/seed<k>/`.", ""]
    paths["md"].write_text("\n".join(md))
    return paths


def environment_label(row) -> str:
    """The episode's run environment (CPU and package versions, scout_env.provenance) as one label; an
    episodes.csv row holds it already as text; 'unrecorded' for summaries written before session 28."""
    from scout_env.provenance import environment_key

    env = row.get("environment")
    return environment_key(env) if isinstance(env, dict) else (env or "unrecorded")


def environments_md(rows) -> list[str]:
    """Lines for results.md: the environment the episodes ran in, or how many were pooled (a seed follows another
    trajectory in another one, so only whole-distribution comparisons hold across them)."""
    counts = collections.Counter(environment_label(r) for r in rows)
    if len(counts) == 1:
        (label, n), = counts.items()
        return [f"- run environment (CPU; packages) of all {n} episode(s): {label}"]
    return ([f"- {len(counts)} run environments pooled: a seed's trajectory differs between them, so compare "
             f"distributions, not seeds, across them:"] + [f"  - {n} episode(s): {label}" for label, n in counts.most_common()])


def _write_episodes_csv(path, rows) -> None:
    keys = ["variant", "roi", "seed", *METRICS, *REGOLITH_LAYER_KEYS, "gravity", "v_max", "stop_reason", "renav_cost",
            "pose_noise_std", "pose_drift_per_m", "pose_yaw_drift_rad_per_s", "pose_registration_yaw",
            "pose_heading_fix_period_s", "pose_heading_fix_std_rad", "pose_registration_gyro_bias",
            "pose_registration_gyro_bias_blended", "dir",
            "environment"]
    with Path(path).open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({**{k: r.get(k) for k in keys}, "environment": environment_label(r)})


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m eval.report", description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path, help="sweep output directory (ROOT/<variant>/<roi>/seed<k>/)")
    ap.add_argument("--alpha", type=number(float, 0.0, False, "significance level", high=1.0, high_inclusive=False),
                    default=StatsConfig.alpha,
                    help="significance level of the statistics' tests, in (0, 1) (default %(default)s)")
    ap.add_argument("--include", type=Path, nargs="+", default=[], metavar="CSV",
                    help="episodes.csv of earlier reports (e.g. eval/results/episodes.csv) to pool with ROOT's "
                         "episodes; a fall_sites.csv beside each is read too")
    ap.add_argument("--replace-included", action="store_true",
                    help="an episode both in ROOT and in an --include file is ROOT's re-run (else an error)")
    args = ap.parse_args(argv)
    if not args.root.is_dir():
        ap.error(f"root {str(args.root)!r} is not a directory")
    for path in args.include:
        if not path.is_file():
            ap.error(f"--include {str(path)!r} is not a file")
    if args.replace_included and not args.include:
        ap.error("--replace-included needs --include CSV (it says which of ROOT's episodes replace an included one)")
    # a failed episode (error.txt only) still counts: the report lists it; with --include, ROOT may hold none
    layout = ("*/*/seed*/summary.json", "*/*/seed*/error.txt")
    if not args.include and not any(next(args.root.glob(g), None) for g in layout):
        hint = (" (it holds a summary.json itself: one eval.explore episode, not a sweep)"
                if (args.root / "summary.json").is_file() else "")
        ap.error(f"root {str(args.root)!r} holds no episodes{hint}: expected ROOT/<variant>/<roi>/seed<k>/summary.json "
                 f"(an eval.sweep --out folder), or pool earlier ones with --include CSV")
    try:
        paths = write_report(args.root, alpha=args.alpha, include=args.include, replace_included=args.replace_included)
    except ValueError as e:
        ap.error(str(e))
    print(f"wrote {paths['md']}")


if __name__ == "__main__":
    main()
