"""Regulated pure pursuit (Macenski et al. 2023, Nav2 RPP semantics) -> (vx, vy, wz).

Per step: closest path point (searched in a window ahead of the last progress index);
lookahead L = clamp(|v| * lookahead_time, min, max); carrot = the path point at distance
L from the robot (segment-circle interpolation; the goal if the path ends first);
curvature kappa = 2 y_c / (x_c^2 + y_c^2) in the robot frame; if |heading to carrot| >
rotate_to_heading_min_angle: rotate (in place, or on a tight arc at rotate_to_heading_vx).
Otherwise v = v_max regulated by curvature (v * R / R_min below R_min) and by C_nav at the
robot, floored at regulated_min_speed, then by the approach (v * remaining / approach_dist,
floored at min_approach_speed);
wz = v * kappa within +-wz_max.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numba
import numpy as np

from .config import VX_LIMITS, VY_LIMITS, WZ_LIMITS, NavigationConfig

__all__ = ["RppDiagnostics", "cap_turn_rate", "rpp_command", "rpp_command_numpy", "RegulatedPurePursuit"]

MODES = ("track", "rotate", "reached")
# output slots of the kernels
_VX, _WZ, _CI, _LA, _CX, _CY, _KAP, _REM, _MODE, _SCURV, _SCOST, _SAPP = range(12)


@dataclass(frozen=True)
class RppDiagnostics:
    mode: str  # "track", "rotate" (in place, to the path heading) or "reached"
    closest_index: int  # progress index on the path (pass back as start_index)
    lookahead: float  # m
    carrot_xy: np.ndarray  # world frame
    curvature: float  # 1/m
    remaining: float  # path length left, m
    curvature_scale: float  # v regulation factors (1 = none)
    cost_scale: float
    approach_scale: float


@functools.lru_cache(maxsize=32)
def _params(cfg: NavigationConfig) -> tuple:
    return (cfg.v_max, cfg.lookahead_time, cfg.min_lookahead, cfg.max_lookahead,
            cfg.regulated_min_radius, cfg.regulated_min_speed, cfg.cost_regulation_threshold,
            cfg.cost_min_scale, cfg.approach_dist, cfg.min_approach_speed,
            cfg.rotate_to_heading_min_angle, cfg.rotate_to_heading_wz, cfg.rotate_to_heading_vx, cfg.wz_max,
            cfg.keep_curvature_on_wz_limit, cfg.goal_tolerance, cfg.closest_search_dist)


@numba.njit(cache=True)
def _rpp_kernel(px, py, yaw, path, start, v_cur, cost, v_max, la_time, la_min, la_max,
                r_min, v_reg_min, c_thr, c_min_scale, d_app, v_app_min, rot_angle, rot_wz,
                rot_vx, wz_max, keep_curv, goal_tol, search_dist, out):
    n = path.shape[0]
    out[:] = 0.0
    out[_SCURV] = 1.0
    out[_SCOST] = 1.0
    out[_SAPP] = 1.0
    # closest point in a window ahead of `start` (by arc length)
    best = start
    bd = (path[start, 0] - px) ** 2 + (path[start, 1] - py) ** 2
    s = 0.0
    for k in range(start + 1, n):
        s += math.sqrt((path[k, 0] - path[k - 1, 0]) ** 2 + (path[k, 1] - path[k - 1, 1]) ** 2)
        if s > search_dist:
            break
        d = (path[k, 0] - px) ** 2 + (path[k, 1] - py) ** 2
        if d < bd:
            bd = d
            best = k
    out[_CI] = best
    rem = math.sqrt(bd)
    for k in range(best + 1, n):
        rem += math.sqrt((path[k, 0] - path[k - 1, 0]) ** 2 + (path[k, 1] - path[k - 1, 1]) ** 2)
    out[_REM] = rem
    gx = path[n - 1, 0] - px
    gy = path[n - 1, 1] - py
    if gx * gx + gy * gy <= goal_tol * goal_tol:
        out[_MODE] = 2
        out[_CX] = path[n - 1, 0]
        out[_CY] = path[n - 1, 1]
        return
    la = min(max(abs(v_cur) * la_time, la_min), la_max)
    out[_LA] = la
    cx = path[n - 1, 0]
    cy = path[n - 1, 1]
    for k in range(best, n):
        dx = path[k, 0] - px
        dy = path[k, 1] - py
        if dx * dx + dy * dy >= la * la:
            cx = path[k, 0]
            cy = path[k, 1]
            if k > best:  # circle / segment intersection on (k-1, k), the far root
                ax = path[k - 1, 0] - px
                ay = path[k - 1, 1] - py
                ex = dx - ax
                ey = dy - ay
                a = ex * ex + ey * ey
                if a > 0.0:
                    b = 2.0 * (ax * ex + ay * ey)
                    c = ax * ax + ay * ay - la * la
                    t = (-b + math.sqrt(max(b * b - 4.0 * a * c, 0.0))) / (2.0 * a)
                    t = min(max(t, 0.0), 1.0)
                    cx = px + ax + t * ex
                    cy = py + ay + t * ey
            break
    out[_CX] = cx
    out[_CY] = cy
    c = math.cos(yaw)
    sn = math.sin(yaw)
    dx = cx - px
    dy = cy - py
    xr = c * dx + sn * dy
    yr = -sn * dx + c * dy
    d2 = xr * xr + yr * yr
    kap = 2.0 * yr / d2 if d2 > 0.0 else 0.0
    out[_KAP] = kap
    ang = math.atan2(yr, xr)
    if abs(ang) > rot_angle:
        out[_MODE] = 1
        out[_VX] = rot_vx
        out[_WZ] = rot_wz if ang > 0.0 else -rot_wz
        return
    v = v_max
    v_curv = v
    if abs(kap) > 1e-9 and 1.0 / abs(kap) < r_min:
        v_curv = v * (1.0 / abs(kap)) / r_min
    v_cost = v
    if cost > c_thr:
        frac = min((cost - c_thr) / max(252.0 - c_thr, 1e-9), 1.0)
        v_cost = v * (1.0 - (1.0 - c_min_scale) * frac)
    out[_SCURV] = v_curv / v
    out[_SCOST] = v_cost / v
    v = max(min(v_curv, v_cost), min(v_reg_min, v_max))
    if rem < d_app:
        v_a = max(v_max * rem / d_app, v_app_min)
        out[_SAPP] = v_a / v_max
        v = min(v, v_a)
    wz = v * kap
    if abs(wz) > wz_max:
        if keep_curv:
            v = wz_max / abs(kap)
        wz = wz_max if wz > 0.0 else -wz_max
    out[_VX] = v
    out[_WZ] = wz


def _check_inputs(pose_xy_yaw, path, start_index):
    pose = np.asarray(pose_xy_yaw, dtype=np.float64)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"pose_xy_yaw must be a finite (x, y, yaw), got {pose_xy_yaw!r}")
    p = np.ascontiguousarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 1:
        raise ValueError(f"path must have shape (N >= 1, 2), got {p.shape}")
    if not 0 <= int(start_index) < len(p):
        raise ValueError(f"start_index must be in 0..{len(p) - 1}, got {start_index!r}")
    return pose, p


def _check_scalars(v_current, cost_at_robot):
    v, c = float(v_current), float(cost_at_robot)
    if not np.isfinite(v):
        raise ValueError(f"v_current must be a finite speed in m/s, got {v_current!r}")
    if not 0.0 <= c <= 255.0:
        raise ValueError(f"cost_at_robot must be a C_nav value in 0..252 (255 unknown), got {cost_at_robot!r}")
    return v, c


def _to_result(out):
    cmd = np.array([out[_VX], 0.0, out[_WZ]])
    # the construction keeps the command inside the policy box; a violation is a bug
    assert VX_LIMITS[0] <= cmd[0] <= VX_LIMITS[1] and VY_LIMITS[0] <= cmd[1] <= VY_LIMITS[1] \
        and WZ_LIMITS[0] <= cmd[2] <= WZ_LIMITS[1], cmd
    diag = RppDiagnostics(MODES[int(out[_MODE])], int(out[_CI]), float(out[_LA]),
                          np.array([out[_CX], out[_CY]]), float(out[_KAP]), float(out[_REM]),
                          float(out[_SCURV]), float(out[_SCOST]), float(out[_SAPP]))
    return cmd, diag


def rpp_command(pose_xy_yaw, path, v_current, cost_at_robot, config: NavigationConfig = NavigationConfig(),
                start_index: int = 0):
    """One RPP step. Returns (cmd (3,) = (vx, vy=0, wz), RppDiagnostics)."""
    pose, p = _check_inputs(pose_xy_yaw, path, start_index)
    v, c = _check_scalars(v_current, cost_at_robot)
    out = np.empty(12)
    _rpp_kernel(pose[0], pose[1], pose[2], p, int(start_index), v, c, *_params(config), out)
    return _to_result(out)


def rpp_command_numpy(pose_xy_yaw, path, v_current, cost_at_robot, config: NavigationConfig = NavigationConfig(),
                      start_index: int = 0):
    """The same step in plain vectorised numpy (reference for tests and the benchmark)."""
    pose, p = _check_inputs(pose_xy_yaw, path, start_index)
    v_current, cost_at_robot = _check_scalars(v_current, cost_at_robot)
    (v_max, la_time, la_min, la_max, r_min, v_reg_min, c_thr, c_min_scale, d_app, v_app_min,
     rot_angle, rot_wz, rot_vx, wz_max, keep_curv, goal_tol, search_dist) = _params(config)
    out = np.zeros(12)
    out[[_SCURV, _SCOST, _SAPP]] = 1.0
    xy = pose[:2]
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    st = int(start_index)
    win = np.arange(st, len(p))
    win = win[(arc[win] - arc[st]) <= search_dist]
    d = np.linalg.norm(p[win] - xy, axis=1)
    ci = int(win[np.argmin(d)])
    out[_CI] = ci
    rem = float(np.linalg.norm(p[ci] - xy) + arc[-1] - arc[ci])
    out[_REM] = rem
    if np.linalg.norm(p[-1] - xy) <= goal_tol:
        out[_MODE] = 2
        out[[_CX, _CY]] = p[-1]
        return _to_result(out)
    la = float(np.clip(abs(v_current) * la_time, la_min, la_max))
    out[_LA] = la
    dist = np.linalg.norm(p[ci:] - xy, axis=1)
    far = np.nonzero(dist >= la)[0]
    carrot = p[-1].copy()
    if len(far):
        k = ci + int(far[0])
        carrot = p[k].copy()
        if k > ci:
            a0 = p[k - 1] - xy
            e = p[k] - p[k - 1]
            a = e @ e
            if a > 0:
                b = 2.0 * (a0 @ e)
                c = a0 @ a0 - la * la
                t = np.clip((-b + np.sqrt(max(b * b - 4 * a * c, 0.0))) / (2 * a), 0.0, 1.0)
                carrot = xy + a0 + t * e
    out[[_CX, _CY]] = carrot
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rel = np.array([[c, s], [-s, c]]) @ (carrot - xy)
    d2 = rel @ rel
    kap = 2.0 * rel[1] / d2 if d2 > 0 else 0.0
    out[_KAP] = kap
    ang = np.arctan2(rel[1], rel[0])
    if abs(ang) > rot_angle:
        out[_MODE] = 1
        out[_VX] = rot_vx
        out[_WZ] = np.copysign(rot_wz, ang)
        return _to_result(out)
    v_curv = v_max * min(1.0, (1.0 / abs(kap)) / r_min) if abs(kap) > 1e-9 else v_max
    frac = np.clip((cost_at_robot - c_thr) / max(252.0 - c_thr, 1e-9), 0.0, 1.0)
    v_cost = v_max * (1.0 - (1.0 - c_min_scale) * frac) if cost_at_robot > c_thr else v_max
    out[_SCURV], out[_SCOST] = v_curv / v_max, v_cost / v_max
    v = max(min(v_curv, v_cost), min(v_reg_min, v_max))
    if rem < d_app:
        v_a = max(v_max * rem / d_app, v_app_min)
        out[_SAPP] = v_a / v_max
        v = min(v, v_a)
    wz = v * kap
    if abs(wz) > wz_max:
        if keep_curv:
            v = wz_max / abs(kap)
        wz = np.copysign(wz_max, wz)
    out[_VX], out[_WZ] = v, wz
    return _to_result(out)


def cap_turn_rate(cmd, wz_cap: float, keep_curvature: bool = True) -> np.ndarray:
    """(vx, vy, wz) with |wz| <= wz_cap; keep_curvature scales vx, vy by the same factor (same arc,
    slower), as RPP's own wz limit does. A turn in place (vx = vy = 0) only turns slower."""
    out = np.array(cmd, dtype=np.float64)
    wz = abs(out[2])
    if wz > wz_cap:
        if keep_curvature:
            out[:2] *= wz_cap / wz
        out[2] = np.copysign(wz_cap, out[2])
    return out


class RegulatedPurePursuit:
    """Stateful RPP: holds the path and the progress index between steps."""

    def __init__(self, config: NavigationConfig = NavigationConfig()):
        self.config = config
        self._params = _params(config)
        self._path: np.ndarray | None = None
        self._index = 0
        self._out = np.empty(12)

    def set_path(self, path_xy) -> None:
        p = np.ascontiguousarray(path_xy, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 1 or not np.all(np.isfinite(p)):
            raise ValueError(f"path must be a finite (N >= 1, 2) array, got shape {p.shape}")
        self._path = p
        self._index = 0

    @property
    def path(self):
        return self._path

    @property
    def progress_index(self) -> int:
        return self._index

    def compute(self, pose_xy_yaw, v_current: float, cost_at_robot: float):
        if self._path is None:
            raise RuntimeError("RegulatedPurePursuit.compute called before set_path")
        pose = np.asarray(pose_xy_yaw, dtype=np.float64)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"pose_xy_yaw must be a finite (x, y, yaw), got {pose_xy_yaw!r}")
        v, c = _check_scalars(v_current, cost_at_robot)
        _rpp_kernel(pose[0], pose[1], pose[2], self._path, self._index, v, c, *self._params, self._out)
        cmd, diag = _to_result(self._out)
        self._index = diag.closest_index
        return cmd, diag
