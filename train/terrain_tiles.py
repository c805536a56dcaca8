"""Curriculum terrain for training: one heightfield made of square tiles.

Rows (y) are difficulty levels, gentle (level 0, flat) to the full lunar terrain (last level);
columns (x) are terrain types. Each environment lives on one (level, column) tile and is
promoted or demoted by how well it tracked its commands (train/mjx_env.py), as in legged_gym.
Tile relief goes to zero at tile edges, so neighbouring tiles join without cliffs.

Returned object duck-types `scout_env.terrain.Terrain` for `scout_env.scene.build_spec`
(`heights` (n_y, n_x) float32 m, row = y, col = x, centred on (0, 0); `extent`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scout_env.validation import check_numbers

TERRAIN_TYPES = ("pyramid", "pit", "rough", "rocks", "crater", "mixed")


@dataclass(frozen=True)
class CurriculumTerrainConfig:
    levels: int = 10               # difficulty rows (legged_gym uses 10)
    columns: int = 10              # tiles per level; types cycle through COLUMN_TYPES
    tile_size: float = 4.0         # m; the robot walks ~5-15 m per 20 s episode, into neighbouring tiles
    resolution: float = 0.05       # m; same grid step as scout_env.terrain's default DEM (0.1 m rocks = 2 cells)
    border: float = 2.0            # m of flat ground around the tiles
    max_slope_deg: float = 25.0    # pyramid / pit faces at the hardest level (brief: slopes to 20-25 deg)
    crater_wall_deg: float = 35.0  # steepest crater wall at the hardest level (fresh walls ~30 deg, + margin; recipe 2: 30)
    crater_radius: float = 1.6     # m; bowl fills most of a 4 m tile
    rough_amplitude: float = 0.06  # m of undulation at the hardest level
    rock_height: float = 0.18      # m tallest rock at the hardest level (target: step over 0.15 m rocks)
    rock_count: int = 14           # rocks per tile at the hardest level
    plateau: float = 0.5           # m half-width of the flat spawn area at tile centres
    edge_blend: float = 0.3        # m over which rough / rock / mixed relief fades to 0 at tile edges
    column_types: tuple[str, ...] = ("pyramid", "pit", "rough", "rocks", "crater",
                                     "mixed", "pyramid", "rocks", "crater", "mixed")

    def __post_init__(self) -> None:
        for name in ("levels", "columns"):
            if getattr(self, name) < 1:
                raise ValueError(f"CurriculumTerrainConfig.{name}={getattr(self, name)!r} must be >= 1")
        for name in ("tile_size", "resolution"):
            if not getattr(self, name) > 0:
                raise ValueError(f"CurriculumTerrainConfig.{name}={getattr(self, name)!r} must be > 0")
        cells = self.tile_size / self.resolution
        if abs(cells - round(cells)) > 1e-6:
            raise ValueError(f"tile_size / resolution = {cells:.6g} must be an integer number of cells")
        check_numbers(self, non_negative=("border", "rough_amplitude", "rock_height", "plateau", "edge_blend"),
                      positive=("crater_radius",))
        for name in ("max_slope_deg", "crater_wall_deg"):  # tan() of them: 90 deg is a wall of infinite height
            v = getattr(self, name)
            if not 0.0 <= v < 90.0:
                raise ValueError(f"CurriculumTerrainConfig.{name}={v!r}: must be in [0, 90) deg")
        bad = [t for t in self.column_types if t not in TERRAIN_TYPES]
        if bad:
            raise ValueError(f"column_types {bad} unknown; allowed {TERRAIN_TYPES}")


@dataclass(frozen=True)
class TileTerrain:
    heights: np.ndarray   # (n, n) float32 m, row = y, col = x
    resolution: float
    size: float           # m side length, (n - 1) * resolution
    config: CurriculumTerrainConfig

    @property
    def extent(self) -> tuple[float, float, float, float]:
        h = self.size / 2
        return (-h, h, -h, h)

    @property
    def origin(self) -> tuple[float, float]:
        """World (x, y) of heights[0, 0]."""
        return (-self.size / 2, -self.size / 2)


def tiles_span(cfg: CurriculumTerrainConfig) -> tuple[float, float]:
    """(x span, y span) of the tiled area in m."""
    return cfg.columns * cfg.tile_size, cfg.levels * cfg.tile_size


def tile_centres(cfg: CurriculumTerrainConfig) -> np.ndarray:
    """(levels, columns, 2) world (x, y) of each tile's centre."""
    sx, sy = tiles_span(cfg)
    xs = -sx / 2 + cfg.tile_size * (np.arange(cfg.columns) + 0.5)
    ys = -sy / 2 + cfg.tile_size * (np.arange(cfg.levels) + 0.5)
    return np.stack(np.meshgrid(xs, ys, indexing="xy"), axis=-1).astype(np.float32)


def level_difficulty(level: int, cfg: CurriculumTerrainConfig) -> float:
    """Difficulty in [0, 1] of a level: 0 (flat) ... 1 (full terrain)."""
    return 0.0 if cfg.levels == 1 else level / (cfg.levels - 1)


def _edge_window(u, v, half, blend):
    d = np.minimum(half - np.abs(u), half - np.abs(v))
    return np.clip(d / blend, 0.0, 1.0)


def pyramid(u, v, half, slope_deg, plateau):
    """Square pyramid: faces at `slope_deg`, flat top of half-width `plateau`, 0 at the tile edge."""
    run = np.clip(half - np.maximum(np.abs(u), np.abs(v)), 0.0, half - plateau)
    return np.tan(np.deg2rad(slope_deg)) * run


def crater(u, v, radius, wall_deg):
    """Parabolic bowl h = -D (1 - r^2 / R^2); its steepest wall (at the rim) is 2 D / R = tan(wall)."""
    depth = np.tan(np.deg2rad(wall_deg)) * radius / 2.0
    r2 = (u * u + v * v) / radius ** 2
    return np.where(r2 < 1.0, -depth * (1.0 - r2), 0.0)


def undulation(u, v, amplitude, rng, n_waves=8, wavelengths=(0.6, 2.5)):
    """Sum of random plane waves, RMS-normalised to `amplitude` / 2."""
    h = np.zeros_like(u)
    for _ in range(n_waves):
        lam = rng.uniform(*wavelengths)
        ang, ph = rng.uniform(0, 2 * np.pi, size=2)
        h += np.sin(2 * np.pi * (u * np.cos(ang) + v * np.sin(ang)) / lam + ph)
    return amplitude * 0.5 * h / np.sqrt(n_waves / 2)


def rocks(u, v, half, count, max_height, keep_out, rng):
    """Half-ellipsoid rocks, 0.2-0.5 m wide, heights up to `max_height`, none within `keep_out` of the centre."""
    h = np.zeros_like(u)
    placed = 0
    for _ in range(count * 10):
        if placed >= count:
            break
        cx, cy = rng.uniform(-half + 0.3, half - 0.3, size=2)
        a = rng.uniform(0.1, 0.25)  # footprint semi-axis, m
        if np.hypot(cx, cy) < keep_out + a:
            continue
        height = max_height * rng.uniform(0.5, 1.0)
        r2 = ((u - cx) ** 2 + (v - cy) ** 2) / a ** 2
        h = np.maximum(h, height * np.sqrt(np.clip(1.0 - r2, 0.0, 1.0)))
        placed += 1
    return h


def tile_relief(kind: str, u, v, difficulty: float, cfg: CurriculumTerrainConfig, rng) -> np.ndarray:
    """Heights (m) of one tile of type `kind` at local coordinates (u, v) around its centre."""
    half = cfg.tile_size / 2
    d = float(difficulty)
    win = _edge_window(u, v, half, cfg.edge_blend)
    if kind == "pyramid":
        return pyramid(u, v, half, d * cfg.max_slope_deg, cfg.plateau)
    if kind == "pit":
        return -pyramid(u, v, half, d * cfg.max_slope_deg, cfg.plateau)
    if kind == "rough":
        return win * undulation(u, v, d * cfg.rough_amplitude, rng)
    if kind == "rocks":
        n = int(round(d * cfg.rock_count))
        return win * rocks(u, v, half, n, d * cfg.rock_height, cfg.plateau, rng)
    if kind == "crater":
        return crater(u, v, min(cfg.crater_radius, half - cfg.edge_blend), d * cfg.crater_wall_deg)
    if kind == "mixed":  # lunar-like: undulation + rocks on a gentle mound
        mound = pyramid(u, v, half, 0.5 * d * cfg.max_slope_deg, cfg.plateau)
        bumps = undulation(u, v, 0.5 * d * cfg.rough_amplitude, rng)
        stones = rocks(u, v, half, int(round(0.5 * d * cfg.rock_count)), d * cfg.rock_height, cfg.plateau, rng)
        return mound + win * (bumps + stones)
    raise ValueError(f"terrain type {kind!r} unknown; allowed {TERRAIN_TYPES}")


def build_curriculum_terrain(cfg: CurriculumTerrainConfig = CurriculumTerrainConfig(), seed: int = 0) -> TileTerrain:
    """The tiled training heightfield (rows = levels, columns = terrain types)."""
    rng = np.random.default_rng(seed)
    sx, sy = tiles_span(cfg)
    size = max(sx, sy) + 2 * cfg.border
    n = int(round(size / cfg.resolution)) + 1
    size = (n - 1) * cfg.resolution
    coords = -size / 2 + cfg.resolution * np.arange(n)
    X, Y = np.meshgrid(coords, coords, indexing="xy")  # heights[row = y, col = x]
    H = np.zeros((n, n), dtype=np.float64)
    centres = tile_centres(cfg)
    half = cfg.tile_size / 2
    for lv in range(cfg.levels):
        for col in range(cfg.columns):
            cx, cy = centres[lv, col]
            inside = (np.abs(X - cx) <= half) & (np.abs(Y - cy) <= half)
            kind = cfg.column_types[col % len(cfg.column_types)]
            H[inside] = tile_relief(kind, X[inside] - cx, Y[inside] - cy, level_difficulty(lv, cfg), cfg, rng)
    return TileTerrain(heights=H.astype(np.float32), resolution=cfg.resolution, size=size, config=cfg)


def height_at(heights, origin_xy, resolution, x, y, xp=np):
    """Bilinear terrain height at world (x, y); points outside the grid take the nearest edge value.

    Works on numpy and jax arrays (`xp`); MuJoCo's hfield is piecewise linear on triangles,
    which matches this exactly on grid nodes and to within the cell's curvature between them.
    """
    n_y, n_x = heights.shape
    fx = xp.clip((x - origin_xy[0]) / resolution, 0.0, n_x - 1.000001)
    fy = xp.clip((y - origin_xy[1]) / resolution, 0.0, n_y - 1.000001)
    ix = xp.floor(fx).astype(np.int32)
    iy = xp.floor(fy).astype(np.int32)
    tx, ty = fx - ix, fy - iy
    h00 = heights[iy, ix]
    h01 = heights[iy, ix + 1]
    h10 = heights[iy + 1, ix]
    h11 = heights[iy + 1, ix + 1]
    return (h00 * (1 - tx) + h01 * tx) * (1 - ty) + (h10 * (1 - tx) + h11 * tx) * ty
