"""Hillshade (standard GIS formula) and a matplotlib top view like paper Fig. 3a."""
from __future__ import annotations

import numpy as np


def hillshade(heights: np.ndarray, resolution: float, azimuth_deg: float = 315.0,
              altitude_deg: float = 45.0, rows=None, cols=None) -> np.ndarray:
    """Illumination in [0, 1] of a DEM with rows along +y and columns along +x.

    Standard formula (Burrough & McDonnell; ESRI): cos(Z) cos(S) + sin(Z) sin(S) cos(A - P), with zenith
    Z = 90 - altitude, slope S, sun azimuth A (clockwise from north = +y) and aspect P (downslope
    direction, clockwise from north). Self-shadowed cells (negative values) are 0 by definition.
    rows, cols: index arrays; then only hillshade(...)[np.ix_(rows, cols)] is computed.
    """
    h = np.asarray(heights, dtype=np.float64)
    if h.ndim != 2:
        raise ValueError(f"heights must be 2-D, got shape {h.shape}")
    if not resolution > 0:
        raise ValueError(f"resolution={resolution!r} must be > 0")
    if not 0.0 <= altitude_deg <= 90.0:
        raise ValueError(f"altitude_deg={altitude_deg!r} must be in [0, 90]")
    dzdy, dzdx = np.gradient(h, resolution)
    if rows is not None or cols is not None:  # the gradient needs the whole DEM, the rest only the samples
        ix = np.ix_(np.arange(h.shape[0]) if rows is None else rows, np.arange(h.shape[1]) if cols is None else cols)
        dzdy, dzdx = dzdy[ix], dzdx[ix]
    slope = np.arctan(np.hypot(dzdx, dzdy))
    aspect = np.arctan2(-dzdx, -dzdy)  # downslope direction, clockwise from +y
    zenith = np.radians(90.0 - altitude_deg)
    azimuth = np.radians(azimuth_deg)
    shade = np.cos(zenith) * np.cos(slope) + np.sin(zenith) * np.sin(slope) * np.cos(azimuth - aspect)
    return np.maximum(shade, 0.0)


def plot_hillshade(terrain, ax=None, azimuth_deg: float = 315.0, altitude_deg: float = 45.0,
                   elevation_tint: bool = True, **imshow_kw):
    """Top view with metric axes: grey hillshade, optionally tinted by elevation. Returns the Axes."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 6))
    xmin, xmax, ymin, ymax = terrain.extent
    extent = (xmin - terrain.resolution / 2, xmax + terrain.resolution / 2,
              ymin - terrain.resolution / 2, ymax + terrain.resolution / 2)  # pixel edges, not centres
    shade = hillshade(terrain.heights, terrain.resolution, azimuth_deg, altitude_deg)
    kw = dict(origin="lower", extent=extent, interpolation="nearest")
    kw.update(imshow_kw)
    ax.imshow(shade, cmap="gray", vmin=0.0, vmax=1.0, **kw)
    if elevation_tint:
        im = ax.imshow(terrain.heights, cmap="terrain", alpha=0.35, **kw)
        ax.figure.colorbar(im, ax=ax, label="elevation [m]", shrink=0.8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.set_title(f"seed {terrain.seed}: {len(terrain.craters)} craters, {len(terrain.rocks)} rocks")
    return ax
