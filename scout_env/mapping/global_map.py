"""Persistent global multi-layer grid map (paper II-D, eqs. 13-15).

Layers are float32 [row = y index, col = x index] with NaN = unknown: cell (row, col) covers
x in [x0 + col r, x0 + (col+1) r), y in [y0 + row r, y0 + (row+1) r), like the terrain DEM.
Each layer keeps its own observation counts n_k and is updated with the incremental mean of
eq. 15.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

from .config import FusionConfig
from .fusion import COST_UNKNOWN, combined_traversability, cost_from_traversability, fused_cost_kernel

LAYERS = (
    "elevation",
    "traversability_geometric",
    "traversability_proprio",
    "traversability_combined",
    "cost_nav",
    "cot",
    "slip",
    "stability",
    "slope",
    "roughness",
)
# recomputed from other layers by refresh_derived(), never averaged
DERIVED_LAYERS = ("traversability_combined", "cost_nav")
_NO_U8 = np.zeros((0, 0), np.uint8)  # fused_cost_kernel's uint8 output when no costmap is kept


def local_to_global(points_local, transform) -> np.ndarray:
    """Eq. 13: p^G = T^G_R [p^R; 1] for (N, 2) points with a (3, 3) or (N, 3) with a (4, 4) transform."""
    p = np.asarray(points_local, dtype=np.float64)
    t = np.asarray(transform, dtype=np.float64)
    if t.ndim != 2 or t.shape[0] != t.shape[1] or t.shape[0] not in (3, 4):
        raise ValueError(f"transform must be a (3, 3) or (4, 4) homogeneous matrix, got shape {t.shape}")
    dim = t.shape[0] - 1
    if p.ndim != 2 or p.shape[1] != dim:
        raise ValueError(f"points must have shape (N, {dim}) for a {t.shape} transform, got {p.shape}")
    if not np.allclose(t[dim], np.eye(dim + 1)[dim]):
        raise ValueError(f"last row of the transform must be {np.eye(dim + 1)[dim]}, got {t[dim]}")
    return p @ t[:dim, :dim].T + t[:dim, dim]


def pose_to_transform(x: float, y: float, yaw: float) -> np.ndarray:
    """Planar robot pose -> (3, 3) homogeneous T^G_R."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def grid_index(x, y, origin, resolution: float):
    """Eq. 14: i = floor((x - x0) / r), j = floor((y - y0) / r) (i along x, j along y).

    Arrays here are stored [row, col] = [j, i]. Returns int64 arrays (i, j).
    """
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be > 0, got {resolution}")
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    i = np.floor((x - origin[0]) / resolution)
    j = np.floor((y - origin[1]) / resolution)
    if not (np.all(np.isfinite(i)) and np.all(np.isfinite(j))):
        raise ValueError("grid_index got non-finite coordinates")
    return i.astype(np.int64), j.astype(np.int64)


def incremental_mean(mean_prev, n_prev, value):
    """Eq. 15: phi_t = (n phi_{t-1} + phi_hat) / (n + 1); with n = 0 the result is phi_hat."""
    n = np.asarray(n_prev, dtype=np.float64)
    m = np.where(n > 0, np.asarray(mean_prev, dtype=np.float64), 0.0)
    return (n * m + np.asarray(value, dtype=np.float64)) / (n + 1.0)


@numba.njit(cache=True, nogil=True, inline="always")
def _mean_update_one(layer, count, r, c, v) -> int:
    """Eq. 15 for one value at (r, c), in place, with update_layer's arithmetic (float64
    (n phi + v) / (n + 1), stored as float32). Returns 0 done, 1 non-finite value, 2 off the map."""
    if not np.isfinite(v):
        return 1
    if not (0 <= r < layer.shape[0] and 0 <= c < layer.shape[1]):
        return 2
    n = np.float64(count[r, c])
    prev = np.float64(layer[r, c]) if n > 0 else 0.0
    layer[r, c] = np.float32((n * prev + v) / (n + 1.0))
    count[r, c] += 1
    return 0


@numba.njit(cache=True, nogil=True)
def _mean_update_cells(layer, count, rows, cols, values):
    """Eq. 15 in place, one observation per (row, col), as update_distinct_cells describes: a
    control step touches a handful of cells, where numpy's per-call overhead is most of the
    cost. Returns (n_nonfinite, n_off_map, n_cells)."""
    tally = np.zeros(3, np.int64)
    for k in range(rows.shape[0]):
        tally[_mean_update_one(layer, count, rows[k], cols[k], values[k])] += 1
    return tally[1], tally[2], tally[0]


@numba.njit(cache=True, nogil=True)
def _distinct_cells_under(xy, x0, y0, res):
    """Distinct (row, col) of eq. 14 for (K, 2) points, in first-seen order, and whether all were
    finite. K is a handful (base and stance feet): a linear duplicate scan is the cheapest."""
    k = xy.shape[0]
    rows = np.empty(k, np.int64)
    cols = np.empty(k, np.int64)
    n = 0
    for p in range(k):
        x, y = xy[p, 0], xy[p, 1]
        if not (np.isfinite(x) and np.isfinite(y)):
            return rows[:0], cols[:0], False
        c = np.int64(np.floor((x - x0) / res))
        r = np.int64(np.floor((y - y0) / res))
        seen = False
        for q in range(n):
            if rows[q] == r and cols[q] == c:
                seen = True
                break
        if not seen:
            rows[n], cols[n] = r, c
            n += 1
    return rows[:n], cols[:n], True


@numba.njit(cache=True, nogil=True)
def _update_cells_under_kernel(xy, x0, y0, res, layers, counts, values, tally):
    """update_cells_under in one call: the distinct cells of the points, then eq. 15 of
    values[m] (one scalar per layer) at each of them in layers[m]. tally[m] = (done,
    non-finite, off-map) counts. Returns (number of distinct cells, their row min, row max,
    col min, col max, all points finite); the bounds are 0 without cells."""
    rows, cols, finite = _distinct_cells_under(xy, x0, y0, res)
    if finite:
        for m in range(len(layers)):
            for k in range(rows.shape[0]):
                tally[m, _mean_update_one(layers[m], counts[m], rows[k], cols[k], values[m])] += 1
    n = rows.shape[0]
    if n == 0:
        return 0, 0, 0, 0, 0, finite
    return n, rows.min(), rows.max(), cols.min(), cols.max(), finite


@numba.njit(cache=True, nogil=True)
def _merge_local_kernel(layer, count, local, mask, dr, dc):
    """Eq. 15 for each finite local cell where `mask` is set, onto the global cell (row + dr, col + dc).

    merge_local's arithmetic (incremental_mean, float64, stored as float32) in one pass instead of
    ~10 whole-window numpy temporaries per layer. Returns (n_nonfinite, n_finite, n_cells).
    """
    n_rows, n_cols = layer.shape
    n_nonfinite = n_finite = n_cells = 0
    for i in range(local.shape[0]):
        for j in range(local.shape[1]):
            v = local[i, j]
            if not (mask[i, j] and np.isfinite(v)):
                n_nonfinite += 1
                continue
            n_finite += 1
            r, c = i + dr, j + dc
            if 0 <= r < n_rows and 0 <= c < n_cols:
                n = np.float64(count[r, c])
                prev = np.float64(layer[r, c]) if n > 0 else 0.0
                layer[r, c] = np.float32((n * prev + v) / (n + 1.0))
                count[r, c] += 1
                n_cells += 1
    return n_nonfinite, n_finite, n_cells


@dataclass
class LayerUpdateStats:
    n_values: int = 0
    n_nonfinite: int = 0  # NaN/inf values or coordinates: dropped
    n_off_map: int = 0  # outside the map: dropped
    n_cells: int = 0  # distinct cells updated


class GlobalGridMap:
    """Named float32 layers on one global grid, with per-layer counts (eq. 15)."""

    def __init__(self, extent=None, *, origin=None, shape=None, resolution: float = 0.1, layers=LAYERS):
        if not (np.isfinite(resolution) and resolution > 0):
            raise ValueError(f"resolution must be > 0 m, got {resolution}")
        self.resolution = float(resolution)
        if extent is not None:
            if origin is not None or shape is not None:
                raise ValueError("give either extent or (origin, shape), not both")
            xmin, xmax, ymin, ymax = (float(v) for v in extent)
            if not (xmax > xmin and ymax > ymin):
                raise ValueError(f"extent must be (xmin, xmax, ymin, ymax) with max > min, got {extent}")
            origin = (xmin, ymin)
            # cells needed to cover the extent (tolerate float round-off of whole-cell extents)
            shape = (int(math.ceil((ymax - ymin) / resolution - 1e-9)), int(math.ceil((xmax - xmin) / resolution - 1e-9)))
        if origin is None or shape is None:
            raise ValueError("need extent=(xmin, xmax, ymin, ymax) or origin=(x0, y0) and shape=(rows, cols)")
        shape = tuple(int(s) for s in shape)
        if len(shape) != 2 or min(shape) < 1:
            raise ValueError(f"shape must be (rows, cols) >= 1, got {shape}")
        o = tuple(float(v) for v in origin)
        if len(o) != 2 or not all(np.isfinite(o)):
            raise ValueError(f"origin must be 2 finite numbers, got {origin}")
        self.origin = o
        self.shape = shape
        names = tuple(layers)
        if len(set(names)) != len(names) or "observed" in names:
            raise ValueError(f"layer names must be unique and not 'observed', got {names}")
        self._layers = {name: np.full(shape, np.nan, dtype=np.float32) for name in names}
        self._counts = {name: np.zeros(shape, dtype=np.int32) for name in names}
        # derived cells awaiting refresh_derived: (config, [r0, r1, c0, c1]) or None (see refresh_derived_later)
        self._stale = None
        # cost_nav as the uint8 costmap, kept by refresh_derived; None = rebuild from the float layer
        self._cost_u8 = None
        # `observed` (elevation count > 0), kept where elevation counts grow; None = rebuild from the counts
        self._observed = None
        self._kernel_args = {}  # layer names -> their arrays for the kernels (see _kernel_layers)

    # --- storage --------------------------------------------------------------------------
    @property
    def layers(self) -> dict[str, np.ndarray]:
        """name -> float32 layer. Derived layers are brought up to date first; a caller may write
        into the arrays, so the uint8 costmap is rebuilt from cost_nav at its next use."""
        self._refresh_stale()
        self._cost_u8 = None
        return self._layers

    @property
    def counts(self) -> dict[str, np.ndarray]:
        """name -> int32 observation counts (derived layers brought up to date first). A caller may
        write into them, so `observed` is rebuilt from the counts at its next use."""
        self._refresh_stale()
        self._observed = None
        return self._counts

    def counts_view(self, name: str) -> np.ndarray:
        """Read-only view of one layer's observation counts (no refresh, nothing rebuilt; for readers on
        the hot path, e.g. scan-to-map registration every frame)."""
        if name not in self._counts:
            raise KeyError(f"unknown layer {name!r}; layers are {self.layer_names}")
        view = self._counts[name].view()
        view.flags.writeable = False
        return view

    # --- geometry -------------------------------------------------------------------------
    @property
    def layer_names(self) -> tuple[str, ...]:
        return tuple(self._layers)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        r = self.resolution
        return (self.origin[0], self.origin[0] + self.shape[1] * r, self.origin[1], self.origin[1] + self.shape[0] * r)

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """x of each column and y of each row (cell centres)."""
        r = self.resolution
        return (self.origin[0] + (np.arange(self.shape[1]) + 0.5) * r, self.origin[1] + (np.arange(self.shape[0]) + 0.5) * r)

    def xy_to_cell(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) world (x, y) -> (row, col) int64 via eq. 14 (row = j, col = i); no bounds check."""
        xy = np.asarray(xy, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"xy must have shape (N, 2), got {xy.shape}")
        i, j = grid_index(xy[:, 0], xy[:, 1], self.origin, self.resolution)
        return j, i

    def __getitem__(self, name: str) -> np.ndarray:
        layer = self._layer(name)
        if name == "cost_nav":  # the caller may write into it
            self._cost_u8 = None
        return layer

    def _layer(self, name: str) -> np.ndarray:
        if name not in self._layers:
            raise KeyError(f"unknown layer {name!r}; layers are {self.layer_names}")
        if name in DERIVED_LAYERS:
            self._refresh_stale()
        return self._layers[name]

    @property
    def observed(self) -> np.ndarray:
        """Cells with at least one exteroceptive (elevation) observation: a read-only view that
        follows later updates (the drive loop reads it every sensor frame; a copy of 400k cells
        per read was most of its cost). Copy it to keep a snapshot."""
        if "elevation" not in self._counts:
            return np.logical_or.reduce([c > 0 for c in self.counts.values()])
        if self._observed is None:
            self._observed = self._counts["elevation"] > 0
        view = self._observed.view()
        view.flags.writeable = False
        return view

    # --- updates --------------------------------------------------------------------------
    def update_layer(self, name: str, cells_or_xy, values) -> LayerUpdateStats:
        """Eq. 15 for a batch: integer (N, 2) = (row, col) cells, float (N, 2) = world (x, y).

        Several values for one cell in the same batch count as that many observations, exactly
        as if eq. 15 had been applied to them one after the other. Non-finite values and cells
        off the map are dropped and counted.
        """
        layer = self._layer(name)
        a = np.asarray(cells_or_xy)
        v = np.asarray(values, dtype=np.float64).ravel()
        if a.ndim != 2 or a.shape[1] != 2:
            raise ValueError(f"cells_or_xy must have shape (N, 2), got {a.shape}")
        if v.size == 1 and a.shape[0] != 1:
            v = np.full(a.shape[0], v[0])
        if v.size != a.shape[0]:
            raise ValueError(f"got {a.shape[0]} cells but {v.size} values")
        stats = LayerUpdateStats(n_values=int(v.size))
        if np.issubdtype(a.dtype, np.integer):
            ok = np.isfinite(v)
            rows, cols = a[:, 0].astype(np.int64), a[:, 1].astype(np.int64)
        elif np.issubdtype(a.dtype, np.floating):
            ok = np.isfinite(v) & np.all(np.isfinite(a), axis=1)
            rows = np.zeros(a.shape[0], np.int64)
            cols = np.zeros(a.shape[0], np.int64)
            rows[ok], cols[ok] = self.xy_to_cell(a[ok])
        else:
            raise ValueError(f"cells_or_xy must be integer cells or float positions, got dtype {a.dtype}")
        stats.n_nonfinite = int((~ok).sum())
        inside = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
        stats.n_off_map = int((ok & ~inside).sum())
        keep = ok & inside
        flat = rows[keep] * self.shape[1] + cols[keep]
        vals = v[keep]
        if flat.size == 0:
            return stats
        uniq, inv = np.unique(flat, return_inverse=True)
        s = np.bincount(inv, weights=vals)
        m = np.bincount(inv).astype(np.float64)
        count = self._counts[name].reshape(-1)
        data = layer.reshape(-1)
        n = count[uniq].astype(np.float64)
        prev = np.where(n > 0, data[uniq].astype(np.float64), 0.0)
        # eq. 15 applied m times: (n phi + sum of the m values) / (n + m)
        data[uniq] = ((n * prev + s) / (n + m)).astype(np.float32)
        count[uniq] += m.astype(np.int32)
        stats.n_cells = int(uniq.size)
        if name == "elevation" and self._observed is not None:
            self._observed.reshape(-1)[uniq] = True
        if name == "cost_nav":
            self._cost_u8 = None
        return stats

    def update_distinct_cells(self, rows, cols, values: dict) -> dict[str, LayerUpdateStats]:
        """Eq. 15, one observation per given cell, for several layers at once.

        rows, cols: int arrays of DISTINCT cells (checked); values: {layer: scalar or per-cell
        array}. A cheaper path than update_layer for a handful of cells per control step.
        NaN values and cells off the map are dropped and counted.
        """
        r = np.asarray(rows, dtype=np.int64).ravel()
        c = np.asarray(cols, dtype=np.int64).ravel()
        if r.shape != c.shape:
            raise ValueError(f"rows and cols differ in length: {r.size} vs {c.size}")
        pairs = list(zip(r.tolist(), c.tolist()))  # (row, col), not flat indices: off-map cells would alias
        if len(set(pairs)) != len(pairs):
            raise ValueError("update_distinct_cells needs distinct cells; use update_layer for repeats")
        out = {}
        for name, val in values.items():
            layer = self._layer(name)
            v = np.asarray(val, dtype=np.float64)
            v = np.full(r.size, float(v)) if v.ndim == 0 else np.ascontiguousarray(np.broadcast_to(v.ravel(), r.shape))
            n_nonfinite, n_off, n_cells = _mean_update_cells(layer, self._counts[name], r, c, v)
            if name == "elevation":
                self._observed = None
            out[name] = LayerUpdateStats(n_values=int(r.size), n_nonfinite=n_nonfinite, n_off_map=n_off, n_cells=n_cells)
            if name == "cost_nav":
                self._cost_u8 = None
        return out

    def update_cells_under(self, xy, values: dict) -> tuple[dict[str, LayerUpdateStats], tuple[slice, slice] | None]:
        """Eq. 15, one observation per distinct cell under the (K, 2) world points, for each layer
        in `values` (one scalar per layer): as xy_to_cell, dropping repeated cells and
        update_distinct_cells would, in one numba call.

        Returns ({layer: LayerUpdateStats}, the window (row slice, col slice) of the cells' bounding
        box clipped to the map, or None when it lies off the map).
        """
        xy = np.ascontiguousarray(xy, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"xy must have shape (N, 2), got {xy.shape}")
        names = tuple(values)
        layers, counts = self._kernel_layers(names)
        tally = np.zeros((len(names), 3), np.int64)
        n, r_lo, r_hi, c_lo, c_hi, finite = _update_cells_under_kernel(
            xy, self.origin[0], self.origin[1], self.resolution, layers, counts,
            np.array(list(values.values()), dtype=np.float64), tally)
        if not finite:
            raise ValueError("grid_index got non-finite coordinates")
        if "elevation" in values:
            self._observed = None
        if "cost_nav" in values:
            self._cost_u8 = None
        stats = {name: LayerUpdateStats(n, nonfinite, off_map, done)
                 for name, (done, nonfinite, off_map) in zip(names, tally.tolist())}
        if n == 0:
            return stats, None
        r0, r1 = max(r_lo, 0), min(r_hi + 1, self.shape[0])
        c0, c1 = max(c_lo, 0), min(c_hi + 1, self.shape[1])
        return stats, ((slice(r0, r1), slice(c0, c1)) if r1 > r0 and c1 > c0 else None)

    def _kernel_layers(self, names: tuple) -> tuple[tuple, tuple]:
        """(layer arrays, count arrays) of `names` for the numba kernels, derived layers refreshed.

        Cached per names: the arrays are made once in __init__ and only written into since
        (building the tuples was a fifth of update_cells_under's per-step cost)."""
        hit = self._kernel_args.get(names)
        if hit is None:
            hit = self._kernel_args[names] = (tuple(self._layer(n) for n in names),
                                              tuple(self._counts[n] for n in names),
                                              any(n in DERIVED_LAYERS for n in names))
        elif hit[2]:
            self._refresh_stale()  # what _layer does for a derived layer
        return hit[0], hit[1]

    def merge_local(self, local_layers: dict, local_origin, local_resolution: float,
                    mask=None) -> dict[str, LayerUpdateStats]:
        """Fuse robot-centred local grids (same [row, col] convention) into the global layers.

        Each finite local cell (where `mask` is True, if given) is one observation of the
        global cell it coincides with (eq. 15). The local grid must have the global resolution
        and be offset by whole cells. Cells off the global map are dropped and counted.
        """
        if abs(local_resolution - self.resolution) > 1e-9:
            raise ValueError(f"local resolution {local_resolution} != global resolution {self.resolution}")
        off = [(float(local_origin[k]) - self.origin[k]) / self.resolution for k in (0, 1)]
        dc, dr = (int(round(o)) for o in off)
        if max(abs(off[0] - dc), abs(off[1] - dr)) > 1e-6:
            raise ValueError(f"local origin {tuple(local_origin)} is not a whole number of cells from the global "
                             f"origin {self.origin} (offset {off} cells)")
        out = {}
        for name, arr in local_layers.items():
            layer = self._layer(name)
            if name in DERIVED_LAYERS:
                raise ValueError(f"{name!r} is derived; call refresh_derived() instead of merging it")
            a = np.ascontiguousarray(arr, dtype=np.float64)
            if a.ndim != 2:
                raise ValueError(f"local layer {name!r} must be 2-D, got shape {a.shape}")
            mk = np.ones(a.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
            if mk.shape != a.shape:
                raise ValueError(f"mask shape {mk.shape} != local layer {name!r} shape {a.shape}")
            n_nonfinite, n_finite, n_cells = _merge_local_kernel(layer, self._counts[name], a, mk, dr, dc)
            st = LayerUpdateStats(n_values=int(a.size), n_nonfinite=n_nonfinite, n_off_map=n_finite - n_cells,
                                  n_cells=n_cells)
            if name == "elevation" and self._observed is not None:
                win = self.window_of_local(local_origin, a.shape)
                self._observed[win] = self._counts[name][win] > 0
            out[name] = st
        return out

    def refresh_derived(self, config: FusionConfig = FusionConfig(), window=None) -> None:
        """Recompute traversability_combined (eq. 11) and cost_nav (eq. 12, NaN = unknown).

        window: optional (row slice, col slice) to refresh only part of the map.
        """
        self._refresh_stale()
        self._refresh_now(config, window)

    def refresh_derived_later(self, config: FusionConfig, window: tuple[slice, slice]) -> None:
        """refresh_derived(config, window), run when a derived layer is next read.

        Derived cells are a per-cell function of T_g and T_p, so refreshing the bounding box of
        several such windows at once gives what refreshing each in turn gives. A control step
        changes a few cells under the feet; the costmap is read a few times per second.
        """
        r, c = window
        box = [r.start, r.stop, c.start, c.stop]
        if self._stale is not None and self._stale[0] is not config and self._stale[0] != config:
            self._refresh_stale()
        if self._stale is None:
            self._stale = (config, box)
        else:
            b = self._stale[1]
            b[:] = [min(b[0], box[0]), max(b[1], box[1]), min(b[2], box[2]), max(b[3], box[3])]

    def _refresh_stale(self) -> None:
        if self._stale is not None:
            config, (r0, r1, c0, c1) = self._stale
            self._stale = None
            self._refresh_now(config, (slice(r0, r1), slice(c0, c1)))

    def _refresh_now(self, config: FusionConfig, window) -> None:
        win = (slice(None), slice(None)) if window is None else tuple(window)
        if self._refresh_fused(config, win):
            return
        t_g = self._layers["traversability_geometric"][win].astype(np.float64)
        t_p = self._layers["traversability_proprio"][win].astype(np.float64)
        t_c = combined_traversability(t_g, t_p, config)
        cost_u8 = cost_from_traversability(t_c)
        cost = cost_u8.astype(np.float32)
        cost[cost_u8 == COST_UNKNOWN] = np.nan
        for name, arr in (("traversability_combined", t_c), ("cost_nav", cost)):
            if name in self._layers:
                self._layers[name][win] = arr
                self._counts[name][win] = self._counts["traversability_geometric"][win]
        if self._cost_u8 is not None:
            self._cost_u8[win] = cost_u8

    def _refresh_fused(self, config: FusionConfig, win) -> bool:
        """_refresh_now in one numba pass (several per sensor frame and costmap read); False when
        a layer it writes is missing or an input is invalid, for the numpy path to handle."""
        layers = self._layers
        if not all(n in layers for n in ("traversability_geometric", "traversability_proprio", *DERIVED_LAYERS)):
            return False
        u8 = self._cost_u8
        if not fused_cost_kernel(layers["traversability_geometric"][win], layers["traversability_proprio"][win],
                                 config.t_p0, config.beta_plus, config.beta_minus,
                                 layers["traversability_combined"][win], layers["cost_nav"][win],
                                 _NO_U8 if u8 is None else u8[win], u8 is not None):
            return False
        counts = self._counts["traversability_geometric"][win]
        for name in DERIVED_LAYERS:
            self._counts[name][win] = counts
        return True

    def window_of_local(self, local_origin, local_shape) -> tuple[slice, slice]:
        """(row slice, col slice) of the global cells a local grid covers (clipped to the map)."""
        dc = int(round((float(local_origin[0]) - self.origin[0]) / self.resolution))
        dr = int(round((float(local_origin[1]) - self.origin[1]) / self.resolution))
        r0, c0 = min(max(dr, 0), self.shape[0]), min(max(dc, 0), self.shape[1])
        r1 = min(max(dr + local_shape[0], 0), self.shape[0])
        c1 = min(max(dc + local_shape[1], 0), self.shape[1])
        return slice(r0, r1), slice(c0, c1)

    def cost_nav_uint8(self) -> np.ndarray:
        """C_nav as the 8-bit costmap: 0..252 valid, 255 unknown (a copy)."""
        c = self._layer("cost_nav")
        if self._cost_u8 is None:  # kept up to date by refresh_derived from here on
            self._cost_u8 = np.where(np.isfinite(c), c, COST_UNKNOWN).astype(np.uint8)
        return self._cost_u8.copy()

    # --- I/O ------------------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Every layer as 2-D float32, plus `observed` (float32 0/1), counts, resolution, origin."""
        out = {name: a.copy() for name, a in self.layers.items()}
        out["observed"] = self.observed.astype(np.float32)
        for name, c in self.counts.items():
            out[f"count_{name}"] = c.copy()
        out["resolution"] = np.float64(self.resolution)
        out["origin"] = np.array(self.origin, dtype=np.float64)
        return out

    def save(self, path, **extra) -> Path:
        """Write a .npz (see to_arrays); `extra` arrays (e.g. roi_mask) are stored alongside."""
        path = Path(path)
        arrays = self.to_arrays()
        clash = set(extra) & set(arrays)
        if clash:
            raise ValueError(f"extra arrays clash with map arrays: {sorted(clash)}")
        np.savez_compressed(path, **arrays, **extra)
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path) -> "GlobalGridMap":
        with np.load(path) as z:
            names = [k for k in z.files if f"count_{k}" in z.files]
            m = cls(origin=tuple(z["origin"]), shape=z[names[0]].shape, resolution=float(z["resolution"]), layers=names)
            for k in names:
                m.layers[k][...] = z[k]
                m.counts[k][...] = z[f"count_{k}"]
        return m

    def to_netcdf(self, path, fill_value: float = -9999.0, title: str = "scout-env global terrain map") -> Path:
        """netCDF-3 (CF-1.8) raster: x/y cell-centre coordinates (m) and one float32 variable per layer.

        Unknown cells are written as `fill_value` (declared as _FillValue and missing_value) so
        QGIS/GDAL and xarray mask them. The frame is the simulation's local Cartesian frame.
        """
        from scipy.io import netcdf_file

        path = Path(path)
        xs, ys = self.cell_centers()
        with netcdf_file(path, "w", version=2) as f:
            f.Conventions = "CF-1.8"
            f.title = title
            f.source = "scout_env.mapping.GlobalGridMap"
            f.comment = f"resolution {self.resolution} m; local Cartesian frame of the simulation, metres"
            f.createDimension("y", self.shape[0])
            f.createDimension("x", self.shape[1])
            for nm, vals, axis in (("x", xs, "X"), ("y", ys, "Y")):
                v = f.createVariable(nm, "d", (nm,))
                v[:] = vals
                v.units = "m"
                v.axis = axis
                v.standard_name = f"projection_{nm}_coordinate"
                v.long_name = f"{nm} of cell centre"
            data = dict(self.layers)
            data["observed"] = self.observed.astype(np.float32)
            for name, arr in data.items():
                v = f.createVariable(name, "f", ("y", "x"))
                v._FillValue = np.float32(fill_value)
                v.missing_value = np.float32(fill_value)
                v.long_name = name.replace("_", " ")
                v.units = _UNITS.get(name, "1")
                v[:] = np.where(np.isfinite(arr), arr, fill_value).astype(np.float32)
        return path


_UNITS = {"elevation": "m", "roughness": "m", "slope": "rad"}
