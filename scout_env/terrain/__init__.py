"""Procedural lunar terrain: seeded DEMs with undulation, bowl craters and rocks (paper III-A)."""
from .config import TerrainConfig
from .dem import Terrain, flat_terrain, generate_terrain
from .features import Crater, Rock, crater_profile, fit_power_law_exponent, rock_profile, sample_power_law
from .regolith import RegolithConfig, RegolithPatch, on_regolith, regolith_patches
from .shading import hillshade, plot_hillshade
from .undulation import slope_magnitude

__all__ = [
    "TerrainConfig", "Terrain", "Crater", "Rock", "generate_terrain", "flat_terrain", "hillshade",
    "plot_hillshade", "crater_profile", "rock_profile", "sample_power_law", "fit_power_law_exponent",
    "slope_magnitude", "RegolithConfig", "RegolithPatch", "regolith_patches", "on_regolith",
]
