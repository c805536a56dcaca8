"""A synthetic run_mission returning real scout_env.mission.MissionResult objects, used by the eval
tests (also as the fake `--runner test_eval_helpers:run_mission`): only the physics is faked."""
from __future__ import annotations

import os

import numpy as np

from eval.outputs import LAYER_NAMES, SUMMARY_KEYS, TRACE_KEYS
from scout_env.mission import POSE_NOISE_MODEL, MissionConfig, MissionResult

AREA = {"A": 400.0, "B": 900.0, "C": 1600.0}
FAIL_SEED = 13  # the fake mission raises for this seed (sweep failure handling)


def fake_metrics(config: MissionConfig) -> dict:
    """Deterministic per-seed numbers: renav CoT always below explore CoT by 0.05 + 0.01 seed."""
    s = config.seed
    g = 1.0 if config.gravity == "moon" else 1.3
    cot_explore = (0.50 + 0.01 * s) * g
    cot_renav = cot_explore - 0.05 - 0.01 * s + (0.02 if config.renav_cost == "geometric" else 0.0)
    return dict(coverage_pct=99.0 - 0.2 * s - 10 * config.pose_noise_std, time_s=300.0 + 5 * s,
                distance_m=150.0 + 2 * s, cot_explore=cot_explore, cot_renav=cot_renav)


def make_result(config: MissionConfig = MissionConfig(), rows: int = 40, cols: int = 50, n_trace: int = 60) -> MissionResult:
    rng = np.random.default_rng(config.seed)
    res, origin = 0.1, (-2.5, -2.0)
    yy, xx = np.mgrid[0:rows, 0:cols]
    roi_mask = (yy >= 5) & (yy < 35) & (xx >= 10) & (xx < 40)
    observed = ((xx - 25) ** 2 + (yy - 20) ** 2 < 18 ** 2).astype(np.float32)
    elevation = np.where(observed > 0, 0.05 * np.sin(xx / 5.0) + 0.01 * rng.standard_normal((rows, cols)), np.nan)
    t_g = np.clip(1.0 - np.abs(np.gradient(np.nan_to_num(elevation), axis=1)) * 10, 0, 1)
    t_g = np.where(observed > 0, t_g, np.nan)
    t_p = np.full((rows, cols), np.nan)
    t_p[20, 10:40] = 0.8  # proprio layers only along the path
    t_c = np.where(np.isfinite(t_p), 0.5 * (t_g + t_p), t_g)
    cost = np.where(observed > 0, np.floor(253 * (1 - np.nan_to_num(t_c))).clip(0, 252), 255)
    layers = dict(elevation=elevation, slope=np.nan_to_num(elevation) * 0 + 0.1, roughness=np.zeros((rows, cols)),
                  traversability_geometric=t_g, traversability_proprio=t_p, traversability_combined=t_c,
                  cost_nav=cost, cot=t_p * 0.5, slip=t_p * 0.1, stability=t_p, observed=observed)
    layers = {k: np.asarray(v, dtype=np.float32) for k, v in layers.items()}
    assert set(layers) == set(LAYER_NAMES)
    m = fake_metrics(config)
    approach_s, renav_s = 10.0, 20.0
    sim_s = approach_s + m["time_s"] + renav_s  # consistent bookkeeping (eval.report.episode_checks)
    t = np.linspace(0.0, sim_s, n_trace)
    stage = np.where(t < approach_s, 0, np.where(t < approach_s + m["time_s"], 1, 2))
    coverage = np.minimum(m["coverage_pct"], 100.0 * (1 - np.exp(-t / 60.0)) + 20.0)
    coverage[stage == 0] = t[stage == 0]
    coverage[stage >= 1] = np.maximum(coverage[stage >= 1], coverage[stage == 0].max())
    coverage[np.flatnonzero(stage == 1)[-1]:] = m["coverage_pct"]
    trace = dict(t=t, x=np.linspace(-1.5, 1.5, n_trace), y=np.zeros(n_trace), stage=stage,
                 coverage_pct=coverage, cot_window=np.where(stage == 2, m["cot_renav"], m["cot_explore"]),
                 speed=np.full(n_trace, 0.5))
    assert set(trace) == set(TRACE_KEYS)
    targets = np.array([[-1.0, 0.0], [0.0, 0.5], [1.0, -0.5]])
    summary = dict(roi=config.roi, seed=config.seed, gravity=config.gravity, area_m2=AREA[config.roi],
                   targets=len(targets), falls=0, rescues=0, v_max=config.v_max, wall_s=sim_s / 40.0, sim_s=sim_s,
                   realtime_factor=40.0, stop_reason="no_frontier", renav_time_s=renav_s, renav_distance_m=9.5,
                   renav_targets=3, renav_targets_reached=3, approach_time_s=approach_s, approach_distance_m=4.0,
                   policy=config.policy_path or "shipped", renav_cost=config.renav_cost,
                   pose_noise_std=config.pose_noise_std, pose_drift_per_m=config.pose_drift_per_m, **m)
    if not config.renavigate:
        summary["cot_renav"] = float("nan")
    assert set(summary) == set(SUMMARY_KEYS)
    summary["pose_noise_model"] = POSE_NOISE_MODEL  # beyond the contract, as the real mission writes it
    hill = np.clip(0.5 + 0.5 * np.sin(xx / 3.0) * np.cos(yy / 4.0), 0, 1)
    return MissionResult(config, summary, layers, roi_mask, res, origin, hill, trace, targets,
                         approach_s + m["time_s"] * np.array([0.3, 0.6, 0.95]))


def run_mission(config: MissionConfig, progress: bool = True) -> MissionResult:
    if config.seed == FAIL_SEED:
        raise RuntimeError(f"synthetic failure for seed {config.seed}")
    result = make_result(config)
    result.summary["worker_omp_threads"] = os.environ.get("OMP_NUM_THREADS")  # checks the sweep's worker setup
    return result


def test_fake_result_matches_contract():
    r = make_result(MissionConfig(roi="B", seed=2))
    assert r.summary["area_m2"] == 900.0 and r.summary["cot_renav"] < r.summary["cot_explore"]
    assert all(v.shape == r.roi_mask.shape for v in r.layers.values())
    from eval.report import episode_checks

    assert episode_checks(r.summary, r.trace) == []
