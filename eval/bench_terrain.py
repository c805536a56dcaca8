"""Benchmark: python -m eval.bench_terrain [--size 64 --resolution 0.05 --repeats 3]

Times generate_terrain and its stages on one core, and compares windowed crater / rock stamping with a
full-grid baseline (every object evaluated on the whole DEM) on the same objects, in the same run.
"""
from __future__ import annotations

import argparse

import numpy as np

from eval.cli import number
from eval.timing import best_of
from scout_env.terrain.config import TerrainConfig
from scout_env.terrain.dem import _origin, generate_terrain
from scout_env.terrain.features import (crater_profile, rock_layer, rock_profile, sample_craters, sample_rocks,
                                       stamp_craters)
from scout_env.terrain.undulation import undulation


def _full_grid_craters(heights, craters, origin, res, extent):
    n = heights.shape[0]
    xs = origin[0] + res * np.arange(n)
    ys = origin[1] + res * np.arange(n)
    for c in craters:
        r = np.hypot(xs[None, :] - c.x, ys[:, None] - c.y) / (0.5 * c.diameter)
        heights += crater_profile(r, c.depth, c.rim_height, extent)


def _full_grid_rocks(shape, rocks, origin, res):
    n = shape[0]
    xs = origin[0] + res * np.arange(n)
    ys = origin[1] + res * np.arange(n)
    layer = np.zeros(shape)
    for rk in rocks:
        np.maximum(layer, rock_profile(xs[None, :] - rk.x, ys[:, None] - rk.y, rk), out=layer)
    return layer


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m eval.bench_terrain", description=__doc__.splitlines()[0])
    p.add_argument("--size", type=number(float, 0.0, False, "m"), default=TerrainConfig.size)
    p.add_argument("--resolution", type=number(float, 0.0, False, "m"), default=TerrainConfig.resolution)
    p.add_argument("--repeats", type=number(int, 1, True, "repeats"), default=3)
    p.add_argument("--baseline-objects", type=number(int, 1, True, "objects"), default=20,
                   help="objects of each kind stamped by the full-grid baseline (its time is per object)")
    a = p.parse_args(argv)
    # no warm-up call: numpy only (nothing compiles), and the full-grid baseline is slow
    cfg = TerrainConfig(size=a.size, resolution=a.resolution)
    n, res = cfg.n, cfg.resolution
    origin = _origin(n, res)
    half = (n - 1) * res / 2

    t_total = best_of(lambda: generate_terrain(0, cfg), a.repeats, warmup=False)
    rng = np.random.default_rng(0)
    t_und = best_of(lambda: undulation(rng, n, res, cfg.undulation_hurst, cfg.undulation_min_wavelength,
                                       cfg.undulation_max_wavelength, cfg.undulation_slope_p99_deg),
                    a.repeats, warmup=False)
    craters, _ = sample_craters(np.random.default_rng(1), cfg, half)
    rocks, _ = sample_rocks(np.random.default_rng(2), cfg, half)
    h = np.zeros((n, n))
    t_cw = best_of(lambda: stamp_craters(h, craters, origin, res, cfg.crater_ejecta_extent), a.repeats, warmup=False)
    t_rw = best_of(lambda: rock_layer((n, n), rocks, origin, res), a.repeats, warmup=False)
    k = a.baseline_objects
    t_cf = best_of(lambda: _full_grid_craters(h, craters[:k], origin, res, cfg.crater_ejecta_extent), 1, warmup=False)
    t_rf = best_of(lambda: _full_grid_rocks((n, n), rocks[:k], origin, res), 1, warmup=False)
    # scale the baseline to all objects (its cost is the same for every object: the whole grid)
    t_cf_all = t_cf / min(k, len(craters)) * len(craters)
    t_rf_all = t_rf / min(k, len(rocks)) * len(rocks)

    print(f"DEM {n} x {n} ({cfg.size} m at {res} m), {len(craters)} craters, {len(rocks)} rocks, "
          f"best of {a.repeats}, one process")
    print(f"{'stage':<34}{'time [s]':>10}{'full-grid baseline [s]':>25}{'speed-up':>10}")
    print(f"{'generate_terrain (total)':<34}{t_total:>10.3f}{'':>25}{'':>10}")
    print(f"{'  undulation (FFT noise)':<34}{t_und:>10.3f}{'':>25}{'':>10}")
    print(f"{'  crater stamping (windowed)':<34}{t_cw:>10.3f}{t_cf_all:>25.3f}{t_cf_all / t_cw:>9.0f}x")
    print(f"{'  rock layer (windowed)':<34}{t_rw:>10.3f}{t_rf_all:>25.3f}{t_rf_all / t_rw:>9.0f}x")
    print(f"(baseline timed on {min(k, len(craters))} craters / {min(k, len(rocks))} rocks and scaled linearly)")


if __name__ == "__main__":
    main()
