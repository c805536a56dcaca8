"""Robot-centred 2.5D elevation map fused point by point with eq. 1 (paper II-A).

Arrays are stored [row = y index, col = x index]: cell (i, j) covers
x in [x0 + j r, x0 + (j+1) r), y in [y0 + i r, y0 + (i+1) r), like the terrain DEM and the
global map. The map origin is kept as whole cells so local and global cells coincide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .config import DepthNoiseConfig, ElevationConfig
from .global_map import grid_index


def depth_noise_std(depth, noise: DepthNoiseConfig = DepthNoiseConfig()) -> np.ndarray:
    """Depth-sensor noise std sigma(d) = sigma0 + k d^2 (m); NaN depth gives NaN."""
    d = np.asarray(depth, dtype=np.float64)
    bad = np.isfinite(d) & (d < 0)
    if bad.any():
        raise ValueError(f"depth must be >= 0 m, got {d[bad].ravel()[:5]} ({int(bad.sum())} negative)")
    return noise.sigma0 + noise.k * d * d


def measurement_variance(depth, noise: DepthNoiseConfig = DepthNoiseConfig()) -> np.ndarray:
    """Measurement variance sigma_p^2 = (sigma0 + k d^2)^2 of a point at depth d (m^2)."""
    s = depth_noise_std(depth, noise)
    return s * s


def fuse_height(h_prev, var_prev, z_p, var_p):
    """Eq. 1: h_t = (sigma_p^2 h_{t-1} + sigma_m^2 z_p) / (sigma_m^2 + sigma_p^2).

    Returns (h_t, var_t) with the Kalman variance var_t = sigma_m^2 sigma_p^2 / (sigma_m^2 + sigma_p^2).
    """
    h_prev, var_prev, z_p, var_p = (np.asarray(a, dtype=np.float64) for a in (h_prev, var_prev, z_p, var_p))
    s = var_prev + var_p
    return (var_p * h_prev + var_prev * z_p) / s, var_prev * var_p / s


def vector_norm(v: np.ndarray) -> float:
    """np.linalg.norm of a float vector (the same dot product), without its ~1 us of dispatch."""
    v = v.ravel(order="K")
    return math.sqrt(v.dot(v))


def quat_wxyz_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z) (MuJoCo order)."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (4,):
        raise ValueError(f"quaternion must be 4 finite numbers (w, x, y, z), got {q!r}")
    # twice per control step: Python floats and math, the same IEEE arithmetic as numpy's, less overhead
    w, x, y, z = q.tolist()
    if not (math.isfinite(w) and math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"quaternion must be 4 finite numbers (w, x, y, z), got {q!r}")
    n = vector_norm(q)
    if abs(n - 1.0) > 1e-3:
        raise ValueError(f"quaternion must be unit length, got norm {n}")
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def as_rotation(rotation) -> np.ndarray:
    """Accept a (3, 3) rotation matrix or a (4,) wxyz quaternion; return the matrix."""
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape == (4,):
        return quat_wxyz_to_matrix(r)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise ValueError(f"rotation must be a finite (3, 3) matrix or a (4,) wxyz quaternion, got shape {r.shape}")
    if np.abs(r @ r.T - np.eye(3)).max() > 1e-3:
        raise ValueError("rotation matrix is not orthonormal")
    return r


def transform_points(points, position, rotation) -> np.ndarray:
    """Sensor-frame points (N, 3) -> world frame: p_W = R p_S + t (also eq. 13 in 3-D)."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    t = np.asarray(position, dtype=np.float64)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise ValueError(f"position must be 3 finite numbers, got {t!r}")
    return p @ as_rotation(rotation).T + t


@dataclass
class ElevationUpdateStats:
    """What happened to the points of one update; every point lands in exactly one bin."""

    n_points: int = 0
    n_nonfinite: int = 0  # NaN/inf coordinates: dropped
    n_off_map: int = 0  # outside the local map: dropped
    n_outliers: int = 0  # failed the Mahalanobis gate: dropped
    n_new: int = 0  # first height of a previously unknown cell
    n_fused: int = 0  # fused into a known cell with eq. 1

    def __add__(self, other: "ElevationUpdateStats") -> "ElevationUpdateStats":
        return ElevationUpdateStats(*(getattr(self, f) + getattr(other, f) for f in self.__dataclass_fields__))


@numba.njit(cache=True, nogil=True)
def _fuse_points_kernel(pts, depth, rot, trans, x0, y0, res, h, var, touched, sigma0, k, gate2, cell_var, out):
    """Transform each point, gate it and fuse it (eq. 1) in arrival order.

    depth: per-point depth for the noise model, or empty to use the point's distance |p|.
    """
    n_rows, n_cols = h.shape
    nonfinite = 0
    off_map = 0
    outliers = 0
    new = 0
    fused = 0
    own_depth = depth.shape[0] == 0
    for n in range(pts.shape[0]):
        px = pts[n, 0]
        py = pts[n, 1]
        pz = pts[n, 2]
        d = math.sqrt(px * px + py * py + pz * pz) if own_depth else depth[n]
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz) and math.isfinite(d) and d >= 0.0):
            nonfinite += 1
            continue
        wx = rot[0, 0] * px + rot[0, 1] * py + rot[0, 2] * pz + trans[0]
        wy = rot[1, 0] * px + rot[1, 1] * py + rot[1, 2] * pz + trans[1]
        wz = rot[2, 0] * px + rot[2, 1] * py + rot[2, 2] * pz + trans[2]
        fj = (wx - x0) / res
        fi = (wy - y0) / res
        if not (fj >= 0.0 and fj < n_cols and fi >= 0.0 and fi < n_rows):
            off_map += 1
            continue
        i = int(fi)
        j = int(fj)
        s = sigma0 + k * d * d
        vp = s * s
        hm = h[i, j]
        if math.isnan(hm):
            h[i, j] = wz
            var[i, j] = vp
            touched[i, j] = True
            new += 1
            continue
        vm = var[i, j]
        diff = wz - hm
        if diff * diff > gate2 * (vm + vp + cell_var):  # Mahalanobis gate
            outliers += 1
            continue
        tot = vm + vp
        h[i, j] = (vp * hm + vm * wz) / tot  # eq. 1
        var[i, j] = vm * vp / tot
        touched[i, j] = True
        fused += 1
    out[0] = nonfinite
    out[1] = off_map
    out[2] = outliers
    out[3] = new
    out[4] = fused


def fuse_batch_numpy(h, var, rows, cols, z, var_p, gate2: float, cell_var: float):
    """Numpy reference of one frame's fusion in information form (order-free).

    Sequential eq. 1 updates of one cell are equivalent to 1/v = 1/v_m + sum 1/v_p and
    h = v (h_m / v_m + sum z / v_p). Here every point is gated against the pre-frame cell state
    (the sequential kernel gates against the running state), and an unknown cell starts from
    its first point in the batch. Returns (h, var, n_outliers).
    """
    h = h.copy()
    var = var.copy()
    n_cols = h.shape[1]
    flat = rows * n_cols + cols
    hf, vf = h.reshape(-1), var.reshape(-1)
    hm, vm = hf[flat], vf[flat]
    known = np.isfinite(hm)
    out = known & ((z - hm) ** 2 > gate2 * (vm + var_p + cell_var))
    keep = ~out
    flat, z, var_p, known = flat[keep], z[keep], var_p[keep], known[keep]
    # unknown cells: the first point of the batch seeds the prior
    first = ~known
    uf, first_idx = np.unique(flat[first], return_index=True)
    seed = np.nonzero(first)[0][first_idx]
    hf[uf], vf[uf] = z[seed], var_p[seed]
    rest = np.ones(flat.size, dtype=bool)
    rest[seed] = False
    cells = np.unique(flat)
    info = np.bincount(flat[rest], weights=1.0 / var_p[rest], minlength=hf.size)
    wsum = np.bincount(flat[rest], weights=z[rest] / var_p[rest], minlength=hf.size)
    v_new = 1.0 / (1.0 / vf[cells] + info[cells])
    hf[cells] = v_new * (hf[cells] / vf[cells] + wsum[cells])
    vf[cells] = v_new
    return h, var, int(out.sum())


def _shift(a: np.ndarray, di: int, dj: int, fill) -> np.ndarray:
    """new[i, j] = a[i + di, j + dj]; cells with no source get `fill`."""
    out = np.full_like(a, fill)
    n_r, n_c = a.shape
    if abs(di) >= n_r or abs(dj) >= n_c:
        return out
    src_r = slice(max(di, 0), n_r + min(di, 0))
    dst_r = slice(max(-di, 0), n_r + min(-di, 0))
    src_c = slice(max(dj, 0), n_c + min(dj, 0))
    dst_c = slice(max(-dj, 0), n_c + min(-dj, 0))
    out[dst_r, dst_c] = a[src_r, src_c]
    return out


class ElevationMap:
    """Robot-centred square elevation map with per-cell height and variance (NaN = unknown)."""

    def __init__(self, config: ElevationConfig = ElevationConfig(), center_xy=(0.0, 0.0)):
        self.config = config
        self.resolution = float(config.resolution)
        self.n_cells = int(round(config.size_m / config.resolution))
        self.elevation = np.full((self.n_cells, self.n_cells), np.nan)
        self.variance = np.full((self.n_cells, self.n_cells), np.nan)
        self.origin_cell = self._origin_cell_for(center_xy)
        # cells that received a point (new or fused) in the latest update
        self.touched = np.zeros((self.n_cells, self.n_cells), dtype=bool)
        self.time: float | None = None
        self.total = ElevationUpdateStats()
        # per-cell means of per-frame values, weighted as eq. 1 weighs the frames' heights (track_blended)
        self.blended: dict[str, np.ndarray] = {}

    def track_blended(self, *names: str) -> None:
        """Keep, per cell, the mean of a per-frame value (`update(..., blend={name: value})`, e.g. when the frame
        was taken) weighted as eq. 1 weighs that frame's heights, so that it describes the height the cell holds
        (a blend of every frame that saw the cell while it stayed in the map), not the latest frame alone."""
        for name in names:
            self.blended.setdefault(name, np.full(self.elevation.shape, np.nan))

    # --- geometry -------------------------------------------------------------------------
    def _origin_cell_for(self, center_xy) -> tuple[int, int]:
        c = np.asarray(center_xy, dtype=np.float64)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f"center_xy must be 2 finite numbers, got {center_xy!r}")
        half = self.n_cells // 2
        return (int(math.floor(c[0] / self.resolution)) - half, int(math.floor(c[1] / self.resolution)) - half)

    @property
    def origin(self) -> tuple[float, float]:
        """World (x0, y0) of the map's lower-left corner (cell (0, 0) starts there)."""
        return (self.origin_cell[0] * self.resolution, self.origin_cell[1] * self.resolution)

    @property
    def shape(self) -> tuple[int, int]:
        return self.elevation.shape

    def move_to(self, center_xy) -> tuple[int, int]:
        """Re-centre on the robot; contents shift by whole cells, uncovered cells become unknown.

        Returns the shift (d_cols, d_rows) in cells.
        """
        new = self._origin_cell_for(center_xy)
        dj, di = new[0] - self.origin_cell[0], new[1] - self.origin_cell[1]
        if di or dj:
            self.elevation = _shift(self.elevation, di, dj, np.nan)
            self.variance = _shift(self.variance, di, dj, np.nan)
            self.touched = _shift(self.touched, di, dj, False)
            self.blended = {k: _shift(v, di, dj, np.nan) for k, v in self.blended.items()}
            self.origin_cell = new
        return dj, di

    # --- time -----------------------------------------------------------------------------
    def predict(self, dt: float) -> None:
        """Grow every known cell's variance by the process noise over dt seconds."""
        if not (np.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt must be finite and >= 0 s, got {dt}")
        self.variance += self.config.variance_growth_per_s * dt  # NaN stays NaN

    # --- measurement ----------------------------------------------------------------------
    def update(self, points_sensor, sensor_position, sensor_rotation, time: float | None = None,
               depth=None, blend: dict | None = None) -> ElevationUpdateStats:
        """Fuse one frame of points given in a sensor (or body) frame.

        points_sensor (N, 3); sensor_position (3,), sensor_rotation (3, 3) or wxyz quaternion:
        that frame -> world. `depth` (N,) feeds the noise model; without it a point's depth is
        its distance from the frame origin (right for a camera frame, not for a body frame).
        If `time` (s) is given, variances first grow by the process noise since the previous
        timed update. `blend`: this frame's value of every track_blended layer.
        """
        pts = np.ascontiguousarray(points_sensor, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points_sensor must have shape (N, 3), got {pts.shape}")
        trans = np.asarray(sensor_position, dtype=np.float64)
        if trans.shape != (3,) or not np.all(np.isfinite(trans)):
            raise ValueError(f"sensor_position must be 3 finite numbers, got {sensor_position!r}")
        rot = np.ascontiguousarray(as_rotation(sensor_rotation))
        if depth is None:
            d = np.zeros(0)
        else:
            d = np.ascontiguousarray(depth, dtype=np.float64).ravel()
            if d.shape[0] != pts.shape[0]:
                raise ValueError(f"got {pts.shape[0]} points but {d.shape[0]} depths")
            if d.shape[0] == 0:  # an empty depth array means "compute it" to the kernel
                return self._fuse(np.zeros((0, 3)), d, rot, trans, time, blend)
        return self._fuse(pts, d, rot, trans, time, blend)

    def update_world(self, points_world, depth, time: float | None = None,
                     blend: dict | None = None) -> ElevationUpdateStats:
        """Fuse world-frame points (N, 3) with their sensor depths (N,) (m), e.g. DepthSensor.capture.

        Points with a NaN/inf coordinate or depth, or a negative depth, count as non-finite.
        """
        pts = np.ascontiguousarray(points_world, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points_world must have shape (N, 3), got {pts.shape}")
        d = np.ascontiguousarray(depth, dtype=np.float64).ravel()
        if d.shape[0] != pts.shape[0]:
            raise ValueError(f"got {pts.shape[0]} points but {d.shape[0]} depths")
        if d.shape[0] == 0:
            d = np.zeros(0)
            pts = np.zeros((0, 3))
        return self._fuse(pts, d, np.eye(3), np.zeros(3), time, blend)

    def _fuse(self, pts, depth, rot, trans, time, blend=None) -> ElevationUpdateStats:
        if set(blend or ()) != set(self.blended):
            raise ValueError(f"blend gives {sorted(blend or ())}, but the map tracks {sorted(self.blended)}: give "
                             f"one value per track_blended layer")
        if time is not None:
            if not np.isfinite(time):
                raise ValueError(f"time must be finite, got {time}")
            if self.time is not None:
                if time < self.time:
                    raise ValueError(f"time went backwards: {time} < previous {self.time}")
                self.predict(time - self.time)
            self.time = float(time)
        out = np.zeros(5, dtype=np.int64)
        x0, y0 = self.origin
        noise = self.config.depth_noise
        self.touched = np.zeros(self.elevation.shape, dtype=bool)
        var_before = self.variance.copy() if self.blended else None
        _fuse_points_kernel(pts, depth, rot, trans, x0, y0, self.resolution, self.elevation, self.variance,
                            self.touched, noise.sigma0, noise.k, self.config.mahalanobis_gate ** 2, self.config.gate_cell_variance, out)
        stats = ElevationUpdateStats(len(pts), *(int(v) for v in out))
        self.total = self.total + stats
        if self.blended:
            self._blend(var_before, blend)
        return stats

    def _blend(self, var_before: np.ndarray, values: dict) -> None:
        """Eq. 1 in information form gives the prior height the weight v_new / v_before and the frame's points the
        rest (a new cell: all of it); the tracked layers take the same weights."""
        t = self.touched
        w_old = np.zeros(self.elevation.shape)
        prior = t & np.isfinite(var_before)
        w_old[prior] = self.variance[prior] / var_before[prior]
        for name, layer in self.blended.items():
            v = float(values[name])
            old = layer[t]
            w = w_old[t]
            layer[t] = np.where(np.isfinite(old), w * old + (1.0 - w) * v, v)

    @property
    def observed(self) -> np.ndarray:
        return np.isfinite(self.elevation)

    def height_at(self, x, y) -> np.ndarray:
        """Elevation (m) of the cell holding each world point (x, y); NaN where unknown or outside the map."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        col, row = grid_index(x, y, self.origin, self.resolution)
        n = self.n_cells
        inside = (col >= 0) & (col < n) & (row >= 0) & (row < n)
        out = np.full(x.shape, np.nan)
        out[inside] = self.elevation[row[inside], col[inside]]
        return out

    def layers(self) -> dict[str, np.ndarray]:
        """float32 copies of the map layers (NaN = unknown)."""
        return {"elevation": self.elevation.astype(np.float32), "variance": self.variance.astype(np.float32)}
