"""Depth sensor modelled on the Intel RealSense D455 (the paper's camera, III-A).

Rays are cast against the terrain DEM itself, not through MuJoCo: a heightfield ray-marcher
(numba) is ~10x faster than `mujoco.mj_multiRay` on a large hfield (eval/bench_sensors.py) and,
since only the terrain is intersected, the point cloud never contains hits on the robot.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from scout_env.validation import check_numbers


DEPTH_PATTERNS = ("grid", "ground", "grid+far")  # DepthSensorConfig.pattern's choices (explained there)


@dataclass(frozen=True)
class DepthSensorConfig:
    width: int = 64              # rays per row; 64 x 48 = 3,072 points per frame
    height: int = 48
    hfov_deg: float = 87.0       # D455 depth field of view, 87 x 58 deg (datasheet)
    vfov_deg: float = 58.0
    min_range: float = 0.4       # D455 minimum depth ~0.4 m; closer hits are invalid, not "seen through"
    max_range: float = 6.0       # D455 ideal range 0.6-6 m
    rate_hz: float = 5.0         # mapping update rate; the D455 streams at up to 90 Hz
    noise_sigma0: float = 0.002  # m, range noise at zero depth
    noise_k: float = 0.005       # 1/m; sigma = sigma0 + k d^2 gives ~2 % at 4 m (D455: < 2 % at 4 m)
    # Which pixels become rays. "grid": a uniform width x height pinhole grid. "ground": pixels of the
    # full-resolution D455 depth image (full_width x full_height) picked so that on flat ground they land
    # ground_spacing_m apart, i.e. the full frame after a voxel-grid downsample at the map cell size
    # (elevation mappers filter clouds that way): a uniform grid spends most rays on the first metre and
    # leaves the 3-6 m band ~90 % unseen at 0.1 m cells. Above the ground band (rocks, crater walls rising
    # over the horizon) the "grid" rows are kept. "grid+far": the whole grid plus the "ground" rays beyond
    # ground_min_m (the near field keeps the grid's dense sampling of rocks in front of the feet).
    # Default "grid": "grid+far" (4,394 rays, +43 %) with eq. 17's lambda_i = 0.1 walks 11-16 % less but fell
    # more often with the learned policy (44 vs 28 falls over 30 paired episodes; eval/NOTES.md).
    pattern: str = "grid"
    ground_min_m: float = 3.0
    # the band's outer radius (horizontal distance of flat-ground hits from the camera): the corner of the
    # world-aligned 8 m local elevation map (4 sqrt(2) m); farther hits are never fused (the mapper drops them)
    ground_max_m: float = 5.66
    full_width: int = 848        # D455 depth resolution
    full_height: int = 480
    ground_spacing_m: float = 0.1  # = the global map resolution (MappingConfig.global_resolution)
    # nominal mount for the "ground" pattern: assets/go2.xml's depth_camera site at the home pose
    mount_height_m: float = 0.32
    mount_pitch_deg: float = 25.0

    def __post_init__(self):
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                raise ValueError(f"DepthSensorConfig.{name}={v!r}: must be an integer >= 1")
        for name, lo, hi in (("hfov_deg", 0.0, 179.0), ("vfov_deg", 0.0, 179.0)):
            v = getattr(self, name)
            if not lo < v <= hi:
                raise ValueError(f"DepthSensorConfig.{name}={v!r}: must be in ({lo}, {hi}]")
        check_numbers(self, positive=("rate_hz", "max_range"), non_negative=("min_range", "noise_sigma0", "noise_k"))
        if not 0.0 <= self.min_range < self.max_range:
            raise ValueError(f"DepthSensorConfig range [{self.min_range}, {self.max_range}]: need 0 <= min_range < max_range")
        if self.pattern not in DEPTH_PATTERNS:
            raise ValueError(f"DepthSensorConfig.pattern={self.pattern!r}: expected one of {DEPTH_PATTERNS}")
        if not (self.ground_spacing_m > 0 and self.mount_height_m > 0 and 0 < self.mount_pitch_deg < 90):
            raise ValueError(f"DepthSensorConfig ground pattern: ground_spacing_m={self.ground_spacing_m}, "
                             f"mount_height_m={self.mount_height_m} must be > 0 and mount_pitch_deg="
                             f"{self.mount_pitch_deg} in (0, 90)")
        if not 0 <= self.ground_min_m < self.ground_max_m:
            raise ValueError(f"DepthSensorConfig far band [{self.ground_min_m}, {self.ground_max_m}] m: "
                             f"need 0 <= ground_min_m < ground_max_m")

    @property
    def n_rays(self) -> int:
        return len(camera_ray_directions(self))

    def noise_std(self, depth: np.ndarray) -> np.ndarray:
        """Range noise standard deviation (m) at `depth` (m): sigma0 + k d^2."""
        return self.noise_sigma0 + self.noise_k * np.square(depth)


def camera_ray_directions(config: DepthSensorConfig) -> np.ndarray:
    """(N, 3) unit ray directions in the camera frame (x forward, y left, z up), per `config.pattern`."""
    tu, tv = np.tan(np.deg2rad(config.hfov_deg) / 2), np.tan(np.deg2rad(config.vfov_deg) / 2)
    v = tv * np.linspace(1.0, -1.0, config.height)  # top -> bottom
    if config.pattern == "ground":
        v_ground, rows = ground_pattern_pixels(config)
        v = v[v > v_ground]  # grid rows above the ground band only
    u = tu * np.linspace(1.0, -1.0, config.width)   # left -> right
    vv, uu = np.meshgrid(v, u, indexing="ij")
    d = np.stack([np.ones_like(uu), uu, vv], axis=-1).reshape(-1, 3)
    if config.pattern == "ground":
        d = np.concatenate([rows, d])
    if config.pattern == "grid+far":
        _, rows = ground_pattern_pixels(config, min_forward_m=config.ground_min_m,
                                        max_radius_m=config.ground_max_m)
        d = np.concatenate([d, rows])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def ground_pattern_pixels(config: DepthSensorConfig, min_forward_m: float = 0.0,
                          max_radius_m: float = np.inf) -> tuple[float, np.ndarray]:
    """Pixels of the full-resolution image spaced `ground_spacing_m` apart on flat ground.

    Pinhole with normalised image coordinates (u left, v up); camera pitched down by p at height h:
    pixel row v meets flat ground at range t = h / (sin p - v cos p) and forward distance
    X = t (cos p + v sin p); pixel column u lies t u to the side. Rows are stepped so that X grows
    by one spacing (from `min_forward_m` on), columns so that t u does, both snapped to pixel centres;
    pixels whose hit lies farther than `max_radius_m` from the camera (horizontally) are left out.
    Returns the top row's v
    (the ground band's upper edge) and the (M, 3) unnormalised directions (1, u, v).
    """
    h, p, dx = config.mount_height_m, np.deg2rad(config.mount_pitch_deg), config.ground_spacing_m
    tu, tv = np.tan(np.deg2rad(config.hfov_deg) / 2), np.tan(np.deg2rad(config.vfov_deg) / 2)
    pu, pv = 2 * tu / config.full_width, 2 * tv / config.full_height  # one pixel in u, v

    def snap(x, pitch, lim):  # nearest pixel centre inside the image
        return np.clip((np.floor(x / pitch) + 0.5) * pitch, -lim + pitch / 2, lim - pitch / 2)

    def range_of(v):
        return h / (np.sin(p) - v * np.cos(p))

    def forward_of(v):
        return range_of(v) * (np.cos(p) + v * np.sin(p))

    # flat-ground hits beyond max_range are invalid: the band ends where the slant range reaches it
    v_far = (np.sin(p) - h / config.max_range) / np.cos(p)
    v_top = min(v_far, tv)
    x = max(forward_of(-tv), min_forward_m)
    rows, v_used = [], []
    while True:
        # solve forward_of(v) = x for v (monotone in v below the horizon)
        v = (x * np.sin(p) - h * np.cos(p)) / (x * np.cos(p) + h * np.sin(p))
        if v > v_top or x > max_radius_m:
            break
        v = float(snap(v, pv, tv))
        if not v_used or v > v_used[-1]:
            v_used.append(v)
            t = range_of(v)
            n_half = int(np.floor(min(tu * t, np.sqrt(max(max_radius_m ** 2 - x ** 2, 0.0))) / dx))
            u = snap(np.arange(-n_half, n_half + 1) * dx / t, pu, tu)
            u = np.unique(u)
            rows.append(np.stack([np.ones_like(u), u, np.full_like(u, v)], axis=1))
        x += dx
    top = v_used[-1] if v_used else -tv
    return top, (np.concatenate(rows) if rows else np.zeros((0, 3)))


@numba.njit(cache=True, inline="always")
def _height(h, x0, y0, inv_res, x, y):
    n_i, n_j = h.shape
    u = (x - x0) * inv_res
    v = (y - y0) * inv_res
    j = min(max(int(np.floor(u)), 0), n_j - 2)
    i = min(max(int(np.floor(v)), 0), n_i - 2)
    fu = u - j
    fv = v - i
    return ((1 - fv) * ((1 - fu) * h[i, j] + fu * h[i, j + 1])
            + fv * ((1 - fu) * h[i + 1, j] + fu * h[i + 1, j + 1]))


# Rays marched side by side. One ray's march is a chain of dependent height look-ups (each step's
# length needs the previous clearance), so a single ray leaves the core idle; a few independent
# rays in flight fill that latency. 4 measured best (2.6 -> 1.35 ms per 64 x 48 frame, one core).
RAY_LANES = 4
_BISECTIONS = 10  # halvings of the last march step (<= 0.3 m): < 0.3 mm


@numba.njit(cache=True)
def raycast_heightfield(heights, x0, y0, resolution, origin, dirs, max_range, step):
    """Distance along each unit ray in `dirs` (N, 3) from `origin` (3,) to the bilinear DEM surface.

    Marches with step max(`step`, 0.3 * clearance) (safe for walls up to ~73 deg) and refines the
    first crossing by bisection. Returns inf for rays that leave the DEM or exceed `max_range`,
    and NaN when the origin is below the surface. RAY_LANES rays advance in turn, one sample each;
    every ray's own arithmetic is unchanged, so results do not depend on the interleaving.
    """
    n = dirs.shape[0]
    out = np.full(n, np.inf)
    n_i, n_j = heights.shape
    inv_res = 1.0 / resolution
    xmax = x0 + (n_j - 1) * resolution
    ymax = y0 + (n_i - 1) * resolution
    ox, oy, oz = origin[0], origin[1], origin[2]
    if not (x0 <= ox <= xmax and y0 <= oy <= ymax):
        return out
    clear0 = oz - _height(heights, x0, y0, inv_res, ox, oy)
    if clear0 <= 0:
        out[:] = np.nan
        return out
    # per lane: its ray (-1 idle); marching: lo = t of the last sample, hi = its clearance,
    # halvings = -1; bisecting: the bracket [lo, hi] and the halvings done
    ray = np.full(RAY_LANES, -1, np.int64)
    lo = np.zeros(RAY_LANES)
    hi = np.zeros(RAY_LANES)
    halvings = np.zeros(RAY_LANES, np.int64)
    next_ray = 0
    busy = 0
    for lane in range(min(RAY_LANES, n)):
        ray[lane], lo[lane], hi[lane], halvings[lane] = next_ray, 0.0, clear0, -1
        next_ray += 1
        busy += 1
    while busy > 0:
        for lane in range(RAY_LANES):
            k = ray[lane]
            if k < 0:
                continue
            dx, dy, dz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
            done = False
            if halvings[lane] < 0:
                t = lo[lane] + max(step, 0.3 * hi[lane])
                px = ox + t * dx
                py = oy + t * dy
                if t > max_range or px < x0 or px > xmax or py < y0 or py > ymax:
                    done = True
                else:
                    clear = oz + t * dz - _height(heights, x0, y0, inv_res, px, py)
                    if clear <= 0.0:  # crossed: bisect [last sample, t]
                        hi[lane], halvings[lane] = t, 0
                    else:
                        lo[lane], hi[lane] = t, clear
            else:
                mid = 0.5 * (lo[lane] + hi[lane])
                c = oz + mid * dz - _height(heights, x0, y0, inv_res, ox + mid * dx, oy + mid * dy)
                if c > 0.0:
                    lo[lane] = mid
                else:
                    hi[lane] = mid
                halvings[lane] += 1
                if halvings[lane] == _BISECTIONS:
                    out[k] = hi[lane]
                    done = True
            if done:
                if next_ray < n:
                    ray[lane], lo[lane], hi[lane], halvings[lane] = next_ray, 0.0, clear0, -1
                    next_ray += 1
                else:
                    ray[lane] = -1
                    busy -= 1
    return out


class DepthSensor:
    """D455-like depth sensor on a terrain DEM: pose in, noisy point cloud out."""

    def __init__(self, terrain, config: DepthSensorConfig = DepthSensorConfig()):
        self.terrain = terrain
        self.config = config
        self.rays_camera = camera_ray_directions(config)
        self._heights = np.ascontiguousarray(terrain.heights, dtype=np.float64)
        self._step = 0.5 * terrain.resolution

    def ranges(self, cam_pos: np.ndarray, cam_rot: np.ndarray) -> np.ndarray:
        """Noise-free hit distances (N,) for a camera at `cam_pos` with rotation `cam_rot` (3x3, camera->world)."""
        return self._ranges(cam_pos, self._world_rays(cam_rot))

    def _world_rays(self, cam_rot) -> np.ndarray:
        """(N, 3) ray directions in the world frame."""
        return np.ascontiguousarray(self.rays_camera @ np.asarray(cam_rot, dtype=np.float64).T)

    def _ranges(self, cam_pos, dirs) -> np.ndarray:
        x0, y0 = self.terrain.origin
        return raycast_heightfield(self._heights, float(x0), float(y0), float(self.terrain.resolution),
                                   np.asarray(cam_pos, dtype=np.float64), dirs, self.config.max_range, self._step)

    def capture(self, cam_pos: np.ndarray, cam_rot: np.ndarray, rng: np.random.Generator | None = None,
                keep_invalid: bool = False):
        """One frame. Returns (points_world, depth, n_invalid) with range noise on valid hits.

        By default only valid hits are returned (M, 3); with `keep_invalid` every ray keeps its
        slot (N, 3) and rays without a valid return are NaN, so frames stack into fixed shapes.
        """
        cam_pos = np.asarray(cam_pos, dtype=np.float64)
        cam_rot = np.asarray(cam_rot, dtype=np.float64)
        dirs = self._world_rays(cam_rot)
        r = self._ranges(cam_pos, dirs)
        valid = np.isfinite(r) & (r >= self.config.min_range) & (r <= self.config.max_range)
        r = np.where(valid, r, np.nan)
        if rng is not None:
            r = r + rng.standard_normal(r.shape) * self.config.noise_std(np.nan_to_num(r))
        rays = self.rays_camera if keep_invalid else self.rays_camera[valid]
        r = r if keep_invalid else r[valid]
        # every ray kept: its world direction is the one just cast (the same product, computed once)
        world = dirs if keep_invalid else rays @ cam_rot.T
        # depth = range projected on the optical axis (camera x), as a depth image reports it
        return cam_pos + r[:, None] * world, r * rays[:, 0], int((~valid).sum())
