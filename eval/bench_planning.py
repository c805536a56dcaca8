"""Benchmark: frontier extraction + eq. (16) sweep on 400 x 400, and one RPP step.

    python -m eval.bench_planning [--repeats N]

Baselines run in the same process on the same maps: scikit-image MCP_Geometric for the
sweep, a plain-numpy RPP for the controller. One core (OpenCV threads off).
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter
from skimage.graph import MCP_Geometric

from eval.cli import number
from eval.timing import wall_times
from scout_env.exploration import ExplorationConfig, RegionOfInterest, find_candidates
from scout_env.exploration.frontiers import cluster_frontiers, frontier_mask, subregion_mean_cost
from scout_env.navigation import NavigationConfig, RegulatedPurePursuit, cost_to_go, rpp_command, rpp_command_numpy

R = 0.1
N = 400
ORIGIN = (-20.0, -20.0)
START = (200, 200)


def make_maps(seed=0):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:N, :N]
    smooth = gaussian_filter(rng.normal(size=(N, N)), 8)
    smooth = (20 + 100 * (smooth - smooth.min()) / np.ptp(smooth)).astype(np.uint8)
    rocks = np.zeros((N, N), bool)
    for _ in range(150):
        ci, cj, rad = rng.integers(0, N), rng.integers(0, N), rng.uniform(1, 6)
        rocks |= (yy - ci) ** 2 + (xx - cj) ** 2 <= rad ** 2
    rocks[195:206, 195:206] = False
    terrain = np.where(rocks, 252, smooth).astype(np.uint8)
    half = (yy - 200) ** 2 + (xx - 200) ** 2 <= 140 ** 2  # ~38 % of the map observed
    return {
        "terrain, 38% observed": (np.where(half, terrain, 255).astype(np.uint8), half),
        "terrain, all observed": (terrain, np.ones((N, N), bool)),
        "random per-cell C_nav": (rng.integers(0, 200, (N, N)).astype(np.uint8), np.ones((N, N), bool)),
    }


def timeit(fn, repeats):
    """Median wall time (after one untimed warm-up call: numba compiles, caches)."""
    return float(np.median(wall_times(fn, repeats)))


def frontier_extraction(cost, obs, roi_mask, cfg):
    f = frontier_mask(obs, roi_mask)
    sub = subregion_mean_cost(cost, obs, 5)
    f &= ~((cost >= cfg.path_cost.lethal_cost) & (cost != 255)) & ~(sub > cfg.frontier_cost_max)
    return cluster_frontiers(f, cfg.min_cluster_cells)


def mcp_sweep(cost, obs, pc):
    c = np.where(obs & (cost != 255), cost, 255).astype(np.float64)
    w = np.where(c >= pc.lethal_cost, np.inf, R * pc.lambda_d + pc.lambda_c * c)
    w[c == 255] = R * pc.lambda_d + pc.lambda_c * pc.unknown_cost
    MCP_Geometric(w, fully_connected=True).find_costs([START])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=number(int, 1, True, "timed repeats"), default=15)
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    cfg = ExplorationConfig()
    pc = cfg.path_cost
    pc_centre = dataclasses.replace(pc, footprint_radius_m=0.0)  # what the footprint pricing costs
    roi = RegionOfInterest((0.0, 0.0), 30.0)
    roi_mask = roi.mask((N, N), ORIGIN, R)
    rows = []
    for name, (cost, obs) in make_maps().items():
        t_front = timeit(lambda: frontier_extraction(cost, obs, roi_mask, cfg), args.repeats)
        t_b = timeit(lambda: cost_to_go(cost, START, R, pc, obs, method="buckets"), args.repeats)
        t_b0 = timeit(lambda: cost_to_go(cost, START, R, pc_centre, obs, method="buckets"), args.repeats)
        t_h = timeit(lambda: cost_to_go(cost, START, R, pc, obs, method="heap"), args.repeats)
        t_all = timeit(lambda: find_candidates(cost, obs, ORIGIN, R, (0.05, 0.05), roi, cfg), args.repeats)
        t_mcp = timeit(lambda: mcp_sweep(cost, obs, pc), max(3, args.repeats // 3))
        rows.append((name, t_front, t_b, t_h, t_all, t_mcp, t_b0))
    print(f"\nFrontier extraction + eq. (16) sweep, {N} x {N} cells, one core (median, ms)")
    hdr = ("map", "frontiers", "sweep buckets", "sweep heap", "front+buckets", "front+heap",
           "find_candidates", "front+MCP_Geo", "MCP / ours(buckets)", "MCP / ours(heap)",
           f"sweep buckets, footprint {pc.footprint_radius_m:g} m -> 0")
    print(" | ".join(hdr))
    for name, tf, tb, th, ta, tm, tb0 in rows:
        vals = [tf, tb, th, tf + tb, tf + th, ta, tf + tm]
        print(" | ".join([name] + [f"{1e3 * v:.2f}" for v in vals]
                         + [f"{(tf + tm) / (tf + tb):.1f}x", f"{(tf + tm) / (tf + th):.1f}x",
                            f"{1e3 * tb:.2f} -> {1e3 * tb0:.2f}"]))
    # RPP step
    ncfg = NavigationConfig()
    s = np.linspace(0, 40, 400)
    path = np.stack([s, np.sin(s / 4)], axis=1)
    pose = np.array([5.0, 1.2, 0.2])
    reps = 20000
    rpp = RegulatedPurePursuit(ncfg)
    rpp.set_path(path)

    def per_call(fn):
        fn()
        t = time.perf_counter()
        for _ in range(reps):
            fn()
        return (time.perf_counter() - t) / reps

    t_cls = per_call(lambda: rpp.compute(pose, 0.5, 60.0))
    t_fn = per_call(lambda: rpp_command(pose, path, 0.5, 60.0, ncfg, 40))
    t_np = per_call(lambda: rpp_command_numpy(pose, path, 0.5, 60.0, ncfg, 40))
    print(f"\nRPP step, 400-point path (mean of {reps}, us)")
    print("RegulatedPurePursuit.compute | rpp_command | rpp_command_numpy | numpy / rpp_command")
    print(f"{1e6 * t_cls:.1f} | {1e6 * t_fn:.1f} | {1e6 * t_np:.1f} | {t_np / t_fn:.1f}x")


if __name__ == "__main__":
    main()
