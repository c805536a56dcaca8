"""World <-> grid cell conversion shared by mapping, exploration and navigation.

Convention: arrays are indexed [row = y index i, col = x index j]; cell (i, j) covers
x in [x0 + j*r, x0 + (j+1)*r) and y in [y0 + i*r, y0 + (i+1)*r), where the map origin
(x0, y0) is the lower-left corner of cell (0, 0) and r the resolution in metres.
"""
from __future__ import annotations

import numpy as np

__all__ = ["world_to_cell", "cell_to_world", "in_bounds", "check_grid"]


def _check_resolution(resolution: float) -> float:
    r = float(resolution)
    if not np.isfinite(r) or r <= 0.0:
        raise ValueError(f"resolution must be a finite positive number of metres, got {resolution!r}")
    return r


def _check_origin(origin) -> np.ndarray:
    o = np.asarray(origin, dtype=np.float64)
    if o.shape != (2,) or not np.all(np.isfinite(o)):
        raise ValueError(f"origin must be a finite (x0, y0) pair, got {origin!r}")
    return o


def world_to_cell(xy, origin, resolution) -> np.ndarray:
    """World points (..., 2) as (x, y) -> integer cells (..., 2) as (i=row, j=col).

    No bounds check: use `in_bounds` (cells outside the map are not silently clipped).
    """
    o = _check_origin(origin)
    r = _check_resolution(resolution)
    p = np.asarray(xy, dtype=np.float64)
    if p.shape[-1:] != (2,):
        raise ValueError(f"xy must have a last axis of size 2 (x, y), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"xy must be finite, got {xy!r}")
    j = np.floor((p[..., 0] - o[0]) / r).astype(np.int64)
    i = np.floor((p[..., 1] - o[1]) / r).astype(np.int64)
    return np.stack([i, j], axis=-1)


def cell_to_world(ij, origin, resolution) -> np.ndarray:
    """Integer cells (..., 2) as (i=row, j=col) -> world cell centres (..., 2) as (x, y)."""
    o = _check_origin(origin)
    r = _check_resolution(resolution)
    c = np.asarray(ij)
    if c.shape[-1:] != (2,):
        raise ValueError(f"ij must have a last axis of size 2 (i, j), got shape {c.shape}")
    x = o[0] + (c[..., 1] + 0.5) * r
    y = o[1] + (c[..., 0] + 0.5) * r
    return np.stack([x, y], axis=-1)


def in_bounds(ij, shape) -> np.ndarray:
    """Bool (...,) mask: cell (i, j) lies inside a map of `shape` (rows, cols)."""
    c = np.asarray(ij)
    return (c[..., 0] >= 0) & (c[..., 0] < shape[0]) & (c[..., 1] >= 0) & (c[..., 1] < shape[1])


def check_codes(codes) -> None:
    """ValueError naming the values if any C_nav code is not 0..252 or 255."""
    bad = (codes > 252) & (codes != 255)
    if bad.any():
        vals = np.unique(codes[bad])
        raise ValueError(f"cost_nav values must be 0..252 or 255 (unknown), found {vals.tolist()}")


def check_grid(cost_nav, observed=None, values: bool = True) -> None:
    """Validate the shared layers: `cost_nav` 2-D uint8, `observed` same-shape bool.

    values=False skips the scan of every code (check_codes), for callers that read a few cells
    of a grid many times (path_blocked, every control tick) and check those.
    """
    if not isinstance(cost_nav, np.ndarray) or cost_nav.ndim != 2 or cost_nav.dtype != np.uint8:
        desc = f"{type(cost_nav).__name__} {getattr(cost_nav, 'dtype', '')} {getattr(cost_nav, 'shape', '')}"
        raise ValueError(f"cost_nav must be a 2-D uint8 array (0..252 valid, 255 unknown), got {desc}")
    if values:
        check_codes(cost_nav)
    if observed is not None:
        if not isinstance(observed, np.ndarray) or observed.dtype != np.bool_ or observed.shape != cost_nav.shape:
            raise ValueError(
                f"observed must be a bool array of shape {cost_nav.shape}, got "
                f"{getattr(observed, 'dtype', type(observed).__name__)} {getattr(observed, 'shape', '')}")
