"""The Terrain DEM container and the seeded generator."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .config import TerrainConfig
from .features import Crater, Rock, rock_layer, sample_craters, sample_rocks, stamp_craters
from .undulation import undulation

_EDGE_TOL = 1e-9  # m: points this close outside the extent still count as inside (float round-off)


@dataclass(frozen=True, eq=False)
class Terrain:
    """A square DEM. ``heights[i, j]`` is at x = origin[0] + j*res, y = origin[1] + i*res (MuJoCo hfield order)."""

    heights: np.ndarray
    resolution: float
    origin: tuple[float, float]
    craters: tuple[Crater, ...]
    rocks: tuple[Rock, ...]
    seed: int
    config: TerrainConfig
    dropped_craters: int = 0  # craters sampled but not placed (no room after crater_placement_tries)
    dropped_rocks: int = 0  # rocks sampled inside keep-out zones and not placed

    def __post_init__(self) -> None:
        h = self.heights
        if not isinstance(h, np.ndarray) or h.ndim != 2 or h.shape[0] != h.shape[1]:
            raise ValueError(f"Terrain.heights must be a square 2-D array, got shape {getattr(h, 'shape', None)}")
        if h.dtype != np.float32:
            raise ValueError(f"Terrain.heights must be float32, got {h.dtype}")
        if not np.all(np.isfinite(h)):
            raise ValueError(f"Terrain.heights holds {int(np.size(h) - np.isfinite(h).sum())} non-finite values")
        if not self.resolution > 0:
            raise ValueError(f"Terrain.resolution={self.resolution!r} must be > 0")
        view = h.view()
        view.setflags(write=False)  # frozen means frozen; the caller's own array stays writable
        object.__setattr__(self, "heights", view)

    # ---------------------------------------------------------------- geometry
    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape

    @property
    def size(self) -> float:
        """Side length (m) = (n - 1) * resolution."""
        return (self.heights.shape[0] - 1) * self.resolution

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the sample grid in world metres."""
        x0, y0 = self.origin
        return (x0, x0 + self.size, y0, y0 + self.size)

    def contains(self, x, y) -> np.ndarray:
        xmin, xmax, ymin, ymax = self._contains_bounds
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        return (x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax)

    def contains_point(self, x: float, y: float) -> bool:
        """contains() of one point, in Python floats (the fall test runs it every control step)."""
        xmin, xmax, ymin, ymax = self._contains_bounds
        return xmin <= x <= xmax and ymin <= y <= ymax

    @cached_property
    def _contains_bounds(self) -> tuple[float, float, float, float]:
        """The extent widened by the edge tolerance: the one definition of "on the DEM"."""
        xmin, xmax, ymin, ymax = self.extent
        return (float(xmin - _EDGE_TOL), float(xmax + _EDGE_TOL), float(ymin - _EDGE_TOL), float(ymax + _EDGE_TOL))

    def _cell_coords(self, x, y):
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        inside = self.contains(x, y)
        if not np.all(inside):
            bad = np.flatnonzero(~inside.ravel())
            k = bad[0]
            raise ValueError(
                f"point (x={x.ravel()[k]:.6g}, y={y.ravel()[k]:.6g}) is outside the terrain extent {self.extent} "
                f"({bad.size} of {inside.size} points outside)"
            )
        return self._grid_coords(x, y)

    def _grid_coords(self, x, y):
        """Bilinear cell indices and fractions of (x, y) with points beyond the grid clipped to its edge (for
        checked points that clips only the _EDGE_TOL round-off)."""
        n = self.heights.shape[0]
        u = np.clip((x - self.origin[0]) / self.resolution, 0.0, n - 1)
        v = np.clip((y - self.origin[1]) / self.resolution, 0.0, n - 1)
        j0 = np.minimum(np.floor(u).astype(np.intp), n - 2)
        i0 = np.minimum(np.floor(v).astype(np.intp), n - 2)
        return i0, j0, v - i0, u - j0

    @staticmethod
    def _bilinear(grid: np.ndarray, i0, j0, fy, fx) -> np.ndarray:
        g00 = grid[i0, j0].astype(np.float64)
        g01 = grid[i0, j0 + 1]
        g10 = grid[i0 + 1, j0]
        g11 = grid[i0 + 1, j0 + 1]
        return (g00 * (1 - fx) * (1 - fy) + g01 * fx * (1 - fy) + g10 * (1 - fx) * fy + g11 * fx * fy)

    def height_at(self, x, y) -> np.ndarray:
        """Bilinear height (m) at world (x, y); vectorised; ValueError if any point is outside the extent."""
        return self._bilinear(self.heights, *self._cell_coords(x, y))

    def height_at_clamped(self, x, y) -> np.ndarray:
        """height_at with points beyond the extent taking the nearest edge's height: for a sensor that reaches past
        the DEM (a policy's height scan around a scout at the map's edge), where height_at raises."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return self._bilinear(self.heights, *self._grid_coords(x, y))

    @cached_property
    def _gradient(self) -> tuple[np.ndarray, np.ndarray]:
        gy, gx = np.gradient(self.heights.astype(np.float64), self.resolution)
        return gx, gy

    def slope_at(self, x, y) -> np.ndarray:
        """Slope angle (rad) at world (x, y) from the bilinearly interpolated DEM gradient."""
        idx = self._cell_coords(x, y)
        gx, gy = self._gradient
        return np.arctan(np.hypot(self._bilinear(gx, *idx), self._bilinear(gy, *idx)))

    def crop(self, center_xy, size: float) -> "Terrain":
        """Sub-DEM of side ``size`` (rounded to an even number of cells) centred on the sample nearest ``center_xy``.

        Keeps the parent's seed and config; lists the craters / rocks whose footprint touches the crop.
        """
        if not size > 0:
            raise ValueError(f"crop size={size!r} must be > 0 m")
        half_cells = int(round(size / self.resolution / 2))
        if half_cells < 1:
            raise ValueError(f"crop size={size!r} m is below 2 cells of {self.resolution} m")
        cx, cy = float(center_xy[0]), float(center_xy[1])
        n = self.heights.shape[0]
        jc = int(round((cx - self.origin[0]) / self.resolution))
        ic = int(round((cy - self.origin[1]) / self.resolution))
        if ic - half_cells < 0 or jc - half_cells < 0 or ic + half_cells > n - 1 or jc + half_cells > n - 1:
            raise ValueError(
                f"crop centred at ({cx:.6g}, {cy:.6g}) with size {2 * half_cells * self.resolution:.6g} m "
                f"leaves the terrain extent {self.extent}"
            )
        sl = (slice(ic - half_cells, ic + half_cells + 1), slice(jc - half_cells, jc + half_cells + 1))
        origin = (self.origin[0] + (jc - half_cells) * self.resolution,
                  self.origin[1] + (ic - half_cells) * self.resolution)
        side = 2 * half_cells * self.resolution
        ext = (origin[0], origin[0] + side, origin[1], origin[1] + side)

        def touches(x, y, radius):
            return ext[0] - radius <= x <= ext[1] + radius and ext[2] - radius <= y <= ext[3] + radius

        reach = self.config.crater_ejecta_extent
        return dataclasses.replace(
            self,
            heights=np.array(self.heights[sl]),
            origin=origin,
            craters=tuple(c for c in self.craters if touches(c.x, c.y, 0.5 * c.diameter * reach)),
            rocks=tuple(r for r in self.rocks if touches(r.x, r.y, 0.5 * r.diameter)),
        )


def _origin(n: int, resolution: float) -> tuple[float, float]:
    o = -(n - 1) * resolution / 2.0
    return (o, o)


def generate_terrain(seed: int, config: TerrainConfig = TerrainConfig()) -> Terrain:
    """Seeded lunar DEM: undulation + craters + rocks. Same seed and config give identical arrays."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"terrain seed={seed!r} must be a non-negative int (generate_terrain's seed, the envs' "
                         f"terrain_seed)")
    cfg = config
    n = cfg.n
    res = cfg.resolution
    origin = _origin(n, res)
    half = (n - 1) * res / 2.0
    # independent streams: changing rock settings leaves the undulation and craters as they were
    rng_und, rng_crater, rng_rock = np.random.default_rng(int(seed)).spawn(3)

    if cfg.difficulty > 0:
        heights = cfg.difficulty * undulation(rng_und, n, res, cfg.undulation_hurst, cfg.undulation_min_wavelength,
                                              cfg.undulation_max_wavelength, cfg.undulation_slope_p99_deg)
    else:
        heights = np.zeros((n, n))
    craters, dropped_c = sample_craters(rng_crater, cfg, half)
    stamp_craters(heights, craters, origin, res, cfg.crater_ejecta_extent)
    rocks, dropped_r = sample_rocks(rng_rock, cfg, half)
    heights += rock_layer(heights.shape, rocks, origin, res)
    return Terrain(heights.astype(np.float32), res, origin, craters, rocks, int(seed), cfg, dropped_c, dropped_r)


def flat_terrain(size: float = 64.0, resolution: float = 0.05) -> Terrain:
    """All-zero DEM with the same grid conventions (for tests and flat-ground training)."""
    cfg = TerrainConfig(size=size, resolution=resolution, difficulty=0.0, crater_density=0.0, rock_density=0.0)
    n = cfg.n
    return Terrain(np.zeros((n, n), dtype=np.float32), resolution, _origin(n, resolution), (), (), 0, cfg)
