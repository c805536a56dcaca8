"""Loose-regolith patches: ground that looks like the rest but gives the feet less traction.

The paper's claim for proprioception (II-B, IV) is that the robot learns what geometry cannot see.
On the procedural DEM alone every hazard is geometric, so the combined costmap has nothing to add;
these patches are the test case it needs. A patch is a disc of the same DEM surface with a low
Coulomb friction (MuJoCo: a raised copy of the hfield crop, see `scout_env.scene`), invisible to
the depth sensor and to geometric traversability.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scout_env.validation import check_integers, check_numbers

# Coulomb mu of the Go2's foot geoms (assets/go2.xml; they outrank the ground, so it is the grip on ordinary
# ground): loose regolith is slipperier than this, and a patch at it is the control (the same grip)
FOOT_FRICTION = 0.8


@dataclass(frozen=True)
class RegolithPatch:
    x: float  # m, world centre
    y: float
    radius: float  # m
    friction: float  # Coulomb mu between a foot and the patch

    def __post_init__(self):
        check_numbers(self, positive=("radius", "friction"), finite=("x", "y"))


@dataclass(frozen=True)
class RegolithConfig:
    # Share of the placement square the discs cover (overlaps counted twice): 0.15 puts 3-8 disc centres
    # (17 % of the area) in RoI-A on seeds 1-10, so most re-navigation routes have one to go round or across.
    area_fraction: float = 0.15
    # Disc radii (m), uniform: from two Go2 body lengths (a patch the planner can route round) to the
    # 3 m sensor footprint scale.
    radius_range: tuple[float, float] = (1.5, 3.0)
    # Half the lowest friction the policy trained on (0.4): it still walks (no fall in 3 x 10 s at 0.12),
    # but 11 % of stance feet slip (eq. 5) against none at 0.8 (ScoutLocomotion-v0, terrain seed 0).
    friction: float = 0.2
    # Patch centres fall in a square of this half side around the DEM centre: RoI-C (40 x 40 m) plus margin.
    half_extent: float = 22.0
    # Random stream of its own, so that the DEM of a seed stays the paper's terrain bit for bit.
    seed_offset: int = 7919

    def __post_init__(self):
        check_numbers(self, positive=("area_fraction", "friction", "half_extent"))
        if self.friction > FOOT_FRICTION:
            raise ValueError(f"RegolithConfig.friction={self.friction!r}: must be in (0, {FOOT_FRICTION}] (loose "
                             f"regolith is no grippier than ordinary ground, where the feet's mu {FOOT_FRICTION} holds)")
        check_integers(self, {"seed_offset": 0})
        r = self.radius_range
        if not (isinstance(r, (tuple, list)) and len(r) == 2):
            raise ValueError(f"RegolithConfig.radius_range={r!r}: must be a (lo, hi) pair of radii in m")
        object.__setattr__(self, "radius_range", (float(r[0]), float(r[1])))  # frozen and hashable
        lo, hi = self.radius_range
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"RegolithConfig.radius_range={self.radius_range!r}: must satisfy 0 < lo <= hi (m)")
        if not self.area_fraction <= 1.0:
            raise ValueError(f"RegolithConfig.area_fraction={self.area_fraction!r}: must be in (0, 1]")

    @property
    def count(self) -> int:
        """Number of discs: area_fraction of the placement square over the mean disc area."""
        lo, hi = self.radius_range
        mean_r2 = (lo * lo + lo * hi + hi * hi) / 3.0  # E[r^2] of r ~ U(lo, hi)
        return max(1, int(round(self.area_fraction * (2 * self.half_extent) ** 2 / (np.pi * mean_r2))))


def regolith_patches(terrain, config: RegolithConfig = RegolithConfig(), seed: int | None = None) -> tuple[RegolithPatch, ...]:
    """Seeded discs inside the terrain (whole discs, `config.half_extent` around its centre)."""
    seed = terrain.seed if seed is None else seed
    rng = np.random.default_rng([int(seed), config.seed_offset])
    xmin, xmax, ymin, ymax = terrain.extent
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    lo, hi = config.radius_range
    n = config.count
    r = rng.uniform(lo, hi, n)
    # centres so that every disc lies on the DEM with one cell to spare
    half_x = np.minimum(config.half_extent, (xmax - xmin) / 2 - r - terrain.resolution)
    half_y = np.minimum(config.half_extent, (ymax - ymin) / 2 - r - terrain.resolution)
    if np.any(half_x < 0) or np.any(half_y < 0):
        raise ValueError(f"RegolithConfig.radius_range={config.radius_range!r}: a disc does not fit on the "
                         f"{xmax - xmin:g} m terrain")
    u = rng.uniform(-1.0, 1.0, (n, 2))
    return tuple(RegolithPatch(float(cx + ux * hx), float(cy + uy * hy), float(ri), config.friction)
                 for (ux, uy), hx, hy, ri in zip(u, half_x, half_y, r))


def on_regolith(patches, x, y) -> np.ndarray:
    """Bool array (shape of x, y): the point lies inside at least one patch."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    inside = np.zeros(np.broadcast(x, y).shape, dtype=bool)
    for p in patches:
        inside |= (x - p.x) ** 2 + (y - p.y) ** 2 <= p.radius ** 2
    return inside
