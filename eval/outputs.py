"""Write one mission's outputs (the `eval.explore` contract of the README): summary.json, map.npz, coverage/layers/cot PNGs, CSVs.

summary.json is written last (atomically), so its presence marks a complete episode directory;
the sweep relies on that to resume.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import warnings
from pathlib import Path

import numpy as np

from eval import figures
from eval.report import ISSUE_TARGETS, PAPER_TABLE_I, episode_checks

LAYER_NAMES = ("elevation", "slope", "roughness", "traversability_geometric", "traversability_proprio",
               "traversability_combined", "cost_nav", "cot", "slip", "stability", "observed")
TRACE_KEYS = ("t", "x", "y", "stage", "coverage_pct", "cot_window", "speed")
SUMMARY_KEYS = ("roi", "seed", "gravity", "area_m2", "coverage_pct", "time_s", "distance_m", "targets",
                "cot_explore", "cot_renav", "falls", "rescues", "v_max", "wall_s", "sim_s", "realtime_factor", "stop_reason",
                "renav_time_s", "renav_distance_m", "renav_targets", "renav_targets_reached", "approach_time_s",
                "approach_distance_m", "policy", "renav_cost", "pose_noise_std", "pose_drift_per_m")
OUTPUT_FILES = ("summary", "map", "coverage", "layers", "cot", "trajectory", "targets")


def json_clean(value, strict: bool = True):
    """Plain-JSON version of value: numpy scalars/arrays -> Python, NaN/inf -> None, tuples -> lists.

    strict=False writes repr() of anything else (used for the provenance copy of the config)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return json_clean({f.name: getattr(value, f.name) for f in dataclasses.fields(value)}, strict)
    if isinstance(value, dict):
        return {str(k): json_clean(v, strict) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_clean(v, strict) for v in value]
    if isinstance(value, np.ndarray):
        return json_clean(value.tolist(), strict)
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, str):
        return value
    if not strict:
        return repr(value)
    raise TypeError(f"summary value {value!r} of type {type(value).__name__} is not JSON-serialisable")


def validate_result(result) -> tuple[int, int]:
    """Check the MissionResult arrays against the contract; returns the map shape."""
    mask = np.asarray(result.roi_mask)
    if mask.ndim != 2 or mask.dtype != np.bool_:
        raise ValueError(f"roi_mask must be a 2-D bool array, got dtype {mask.dtype} shape {mask.shape}")
    missing = [k for k in LAYER_NAMES if k not in result.layers]
    if missing:
        raise ValueError(f"MissionResult.layers lacks {missing}; required: {list(LAYER_NAMES)}")
    for name, layer in result.layers.items():
        if np.asarray(layer).shape != mask.shape:
            raise ValueError(f"layer {name!r} has shape {np.shape(layer)}, roi_mask has {mask.shape}")
    if np.shape(result.hillshade) != mask.shape:
        raise ValueError(f"hillshade has shape {np.shape(result.hillshade)}, roi_mask has {mask.shape}")
    if not (np.isfinite(result.resolution) and result.resolution > 0):
        raise ValueError(f"resolution={result.resolution!r} must be a finite number > 0")
    if len(result.origin) != 2:
        raise ValueError(f"origin={result.origin!r} must be (x, y)")
    missing = [k for k in TRACE_KEYS if k not in result.trace]
    if missing:
        raise ValueError(f"MissionResult.trace lacks {missing}; required: {list(TRACE_KEYS)}")
    lengths = {k: np.asarray(result.trace[k]).shape for k in TRACE_KEYS}
    if len(set(lengths.values())) != 1 or len(next(iter(lengths.values()))) != 1:
        raise ValueError(f"trace series must be 1-D of equal length, got shapes {lengths}")
    tg = np.asarray(result.targets, dtype=float).reshape(-1, 2) if np.size(result.targets) else np.zeros((0, 2))
    if np.shape(result.target_times) != (tg.shape[0],):
        raise ValueError(f"target_times has shape {np.shape(result.target_times)}, targets has {tg.shape}")
    return mask.shape


def _summary_dict(result) -> dict:
    summary = dict(result.summary)
    missing = [k for k in SUMMARY_KEYS if k not in summary]
    if missing:  # written anyway (an expensive episode is not thrown away) but flagged, never hidden
        warnings.warn(f"MissionResult.summary lacks {missing}", stacklevel=3)
        summary["missing_summary_keys"] = missing
    out = json_clean(summary)
    out["config"] = json_clean(result.config, strict=False)
    return out


def write_map_npz(path: Path, result) -> None:
    arrays = {name: np.asarray(layer, dtype=np.float32) for name, layer in result.layers.items()}
    arrays["roi_mask"] = np.asarray(result.roi_mask, dtype=bool)
    arrays["hillshade"] = np.asarray(result.hillshade, dtype=np.float32)
    arrays["resolution"] = np.float64(result.resolution)
    arrays["origin"] = np.asarray(result.origin, dtype=np.float64)
    np.savez_compressed(path, **arrays)


def write_trajectory_csv(path: Path, trace: dict) -> None:
    """t, x, y, stage, coverage_pct, cot_window, speed (+ any extra 1-D series of the same length)."""
    n = len(trace["t"])
    extra = [k for k in trace if k not in TRACE_KEYS and np.ndim(trace[k]) == 1 and len(trace[k]) == n]
    cols = list(TRACE_KEYS) + extra
    write_columns_csv(path, {k: trace[k] for k in cols}, ["%.6g" if k != "stage" else "%d" for k in cols])


def write_registration_trace_csv(path: Path, trace: dict) -> None:
    """One row per registered sensor frame (scout_env.mapping.wrappers.REGISTRATION_TRACE_COLUMNS)."""
    write_columns_csv(path, trace, "%.7g")


def write_columns_csv(path: Path, columns: dict, fmt) -> None:
    """Equal-length 1-D series as a numeric CSV with a header line (read back by eval.report.load_csv_columns)."""
    cols = list(columns)
    n = len(columns[cols[0]]) if cols else 0
    data = (np.column_stack([np.asarray(columns[k], dtype=np.float64) for k in cols]) if n
            else np.zeros((0, len(cols))))
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt=fmt)


def write_targets_csv(path: Path, targets, target_times) -> None:
    tg = np.asarray(targets, dtype=np.float64).reshape(-1, 2)
    tt = np.asarray(target_times, dtype=np.float64).reshape(-1)
    data = np.column_stack([np.arange(1, len(tg) + 1), tg, tt]) if len(tg) else np.zeros((0, 4))
    np.savetxt(path, data, delimiter=",", header="k,x,y,t", comments="", fmt=["%d", "%.4f", "%.4f", "%.3f"])


def write_outputs(result, out_dir) -> dict[str, Path]:
    """Write every output file of one MissionResult into out_dir; returns {name: path}."""
    validate_result(result)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {name: out / f"{name}.{ext}" for name, ext in
             zip(OUTPUT_FILES, ("json", "npz", "png", "png", "png", "csv", "csv"))}
    summary = _summary_dict(result)
    summary["eval_checks"] = episode_checks(summary, result.trace)  # bookkeeping warnings, [] if none
    roi = str(summary.get("roi", getattr(result.config, "roi", "")))
    paper = PAPER_TABLE_I.get(roi)
    label = f"RoI-{roi} seed {summary.get('seed', '?')} ({summary.get('gravity', '?')})"

    write_map_npz(paths["map"], result)
    write_trajectory_csv(paths["trajectory"], result.trace)
    write_targets_csv(paths["targets"], result.targets, result.target_times)
    reg_trace = getattr(result, "registration_trace", None) or {}
    if len(reg_trace.get("t", ())):  # only with --pose-registration: every registered frame, for diagnosis
        paths["registration_trace"] = out / "registration_trace.csv"
        write_registration_trace_csv(paths["registration_trace"], reg_trace)

    fig = figures.coverage_figure(
        result.trace, roi=roi, t0=figures.explore_t0(result.trace, summary.get("approach_time_s")),
        paper_ref=(paper.time_s, paper.coverage_pct) if paper else None,
        target_ref=(ISSUE_TARGETS.max_time_ratio * paper.time_s, ISSUE_TARGETS.min_coverage_pct) if paper else None)
    fig.savefig(paths["coverage"])
    fig = figures.layers_figure(result.layers, np.asarray(result.roi_mask), result.resolution, tuple(result.origin),
                                np.asarray(result.hillshade), result.trace, np.asarray(result.targets), title=label,
                                regolith_patches=summary.get("regolith_patches") or ())
    fig.savefig(paths["layers"])
    cot_e, cot_r = (summary.get(k) for k in ("cot_explore", "cot_renav"))
    fig = figures.cot_figure(result.trace, math.nan if cot_e is None else cot_e,
                             math.nan if cot_r is None else cot_r, title=label)
    fig.savefig(paths["cot"])

    tmp = paths["summary"].with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    os.replace(tmp, paths["summary"])  # last and atomic: its presence marks a finished episode
    return paths
