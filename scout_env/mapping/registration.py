"""Scan-to-map registration: a depth frame's points matched to the global elevation layer (beyond the paper).

The paper registers every frame with ground-truth poses (its section V names this as a limitation). Under pose
noise and drift, a frame lands offset from what the map already holds, and re-visited ground fills with ghost
steps that read as slope and roughness. Here each frame's translation error is estimated before it is fused:
a Gauss-Newton fit of an offset t = (dx, dy, dz) that puts the frame's points p_i on the map's bilinear surface
H, minimising sum_i w_i (p_iz + dz - H(p_ix + dx, p_iy + dy))^2 with w_i = huber(r_i / s_i) / s_i^2 (s_i: the
point's depth noise and the map's own; Huber weights on the normalised residual, zero beyond reject_m). Roll
and pitch are taken as they come (an IMU observes them from gravity); the yaw, which a gyro bias drifts, is a
fourth parameter when RegistrationConfig.estimate_yaw is on: the points turn by dpsi about the frame's base
position c before the shift, x' = c + Rz(dpsi) (x - c) + t.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .config import RegistrationConfig


@dataclass(frozen=True)
class RegistrationResult:
    """One frame's match. `offset` (3,) is what to add to the frame's points (and to the pose they were
    registered with); zero when not `ok`."""

    offset: np.ndarray
    ok: bool            # the match was used (enough points, converged inside max_correction_m)
    n_points: int       # points on settled map cells at the final offset
    texture: float      # smallest horizontal eigenvalue of J^T W J per unit weight: weighted mean slope^2
    horizontal_std_m: float  # predicted std of the horizontal offset (inf where the ground cannot show it)
    horizontal: bool    # the horizontal offset was estimated (horizontal_std_m <= max_horizontal_std_m)
    reason: str = ""    # why not ok
    yaw: float = 0.0    # rad, the turn about the frame's base position to apply before `offset` (estimate_yaw)
    yaw_std_rad: float = float("inf")  # its predicted std (inf where not computed)
    yaw_estimated: bool = False  # the yaw was fitted in some iteration (yaw_std_rad <= max_yaw_std_rad there)
    yaw_rejected: float = 0.0  # rad, a yaw match beyond max_yaw_correction_rad, not applied (translation only)


def bilinear_surface(heights, counts, min_count: int, origin, resolution: float, x, y):
    """The map's bilinear surface through cell centres at points (x, y): (H, dH/dx, dH/dy, valid).

    `heights` (rows = y, cols = x) with NaN unknown and their observation `counts`: a point is valid when the
    four cell centres around it are known with counts >= `min_count`; H and its gradient are 0 elsewhere.
    Only the cells under the points are read (a whole-map mask per frame would cost more than the match).
    """
    n_i, n_j = heights.shape
    inv = 1.0 / resolution
    u = (np.asarray(x, dtype=np.float64) - origin[0]) * inv - 0.5  # in cell-centre units
    v = (np.asarray(y, dtype=np.float64) - origin[1]) * inv - 0.5
    j = np.floor(u)
    i = np.floor(v)
    inside = (j >= 0) & (j <= n_j - 2) & (i >= 0) & (i <= n_i - 2)
    j = np.where(inside, j, 0).astype(np.int64)
    i = np.where(inside, i, 0).astype(np.int64)
    fu, fv = u - j, v - i
    corners = [(i, j), (i, j + 1), (i + 1, j), (i + 1, j + 1)]
    h00, h01, h10, h11 = (heights[a, b].astype(np.float64) for a, b in corners)
    valid = inside & np.isfinite(h00 + h01 + h10 + h11)
    for a, b in corners:
        valid &= counts[a, b] >= min_count
    h00, h01, h10, h11 = (np.where(valid, h, 0.0) for h in (h00, h01, h10, h11))
    surface = (1 - fv) * ((1 - fu) * h00 + fu * h01) + fv * ((1 - fu) * h10 + fu * h11)
    dh_dx = ((1 - fv) * (h01 - h00) + fv * (h11 - h10)) * inv
    dh_dy = ((1 - fu) * (h10 - h00) + fu * (h11 - h01)) * inv
    return surface, dh_dx, dh_dy, valid


def huber_weights(residual, scale: float, reject: float = np.inf):
    """IRLS weights of the Huber loss: 1 inside |r| <= scale, scale / |r| beyond, 0 beyond `reject`."""
    a = np.abs(residual)
    w = np.where(a <= scale, 1.0, scale / np.maximum(a, 1e-300))
    return np.where(a <= reject, w, 0.0)


def rotate_about(xy, center, yaw: float):
    """Points (N, 2) turned by `yaw` [rad] about `center` (2,)."""
    c, s = np.cos(yaw), np.sin(yaw)
    d = np.asarray(xy, dtype=np.float64) - center
    return np.c_[center[0] + c * d[:, 0] - s * d[:, 1], center[1] + s * d[:, 0] + c * d[:, 1]]


def _finite_points(p, sigma, map_sigma_m: float):
    """The points with a finite position and noise, and each one's height variance (its own plus the map's)."""
    s2 = np.zeros(len(p)) if sigma is None else np.asarray(sigma, dtype=np.float64) ** 2
    if s2.shape != (len(p),):
        raise ValueError(f"sigma must have one value per point ({len(p)}), got shape {s2.shape}")
    keep = np.isfinite(p).all(axis=1) & np.isfinite(s2)
    return p[keep], s2[keep] + map_sigma_m ** 2


def register_to_elevation(points_world, heights, counts, origin, resolution: float,
                          config: RegistrationConfig = RegistrationConfig(), sigma=None,
                          center=None) -> RegistrationResult:
    """The offset (and with config.estimate_yaw the yaw about `center`, the frame's base position (2,) or (3,))
    that best puts `points_world` (N, 3; NaN rows skipped) on the map surface.

    `heights`, `counts`: the global map's elevation layer and its per-cell observation counts; cells with
    counts >= config.min_count are matched against. `sigma` (N,): each point's height noise std [m] (e.g.
    depth_noise_std of its depth); None = equal weights (config.map_sigma_m alone).
    """
    p = np.asarray(points_world, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points_world must have shape (N, 3), got {p.shape}")
    if config.estimate_yaw:
        if center is None:
            raise ValueError("register_to_elevation with estimate_yaw needs center= (the frame's base position)")
        return _register_with_yaw(p, heights, counts, origin, resolution, config, sigma,
                                  np.asarray(center, dtype=np.float64)[:2])
    p, s2 = _finite_points(p, sigma, config.map_sigma_m)
    h, c = np.asarray(heights), np.asarray(counts)
    t = np.zeros(3)
    texture, std, horizontal, n = 0.0, np.inf, False, 0
    for _ in range(config.iterations):
        surface, gx, gy, valid = bilinear_surface(h, c, config.min_count, origin, resolution, p[:, 0] + t[0], p[:, 1] + t[1])
        n = int(valid.sum())
        if n < config.min_points:
            return RegistrationResult(np.zeros(3), False, n, texture, std, False, f"{n} points on settled cells")
        gx, gy, var = gx[valid], gy[valid], s2[valid]
        r = p[valid, 2] + t[2] - surface[valid]
        scale = np.sqrt(var)
        w = huber_weights(r / scale, config.huber_k, config.reject_m / scale) / var
        n_kept = int(np.count_nonzero(w))
        if n_kept < config.min_points:  # most points far off the map: no match to speak of
            return RegistrationResult(np.zeros(3), False, n, texture, std, False, f"{n} points, {n_kept} within "
                                      f"{config.reject_m} m of the map")
        jx, jy = -gx, -gy  # d r / d (dx, dy, dz) = (-H_x, -H_y, 1)
        wx, wy = w * jx, w * jy
        a = np.array([[wx @ jx, wx @ jy, wx.sum()], [wx @ jy, wy @ jy, wy.sum()], [wx.sum(), wy.sum(), w.sum()]])
        b = -np.array([wx @ r, wy @ r, w @ r])
        schur = a[:2, :2] - np.outer(a[:2, 2], a[2, :2]) / a[2, 2]
        lam = float(np.linalg.eigvalsh(schur)[0])
        texture, std = lam / float(w.sum()), (1.0 / np.sqrt(lam) if lam > 0 else np.inf)
        horizontal = std <= config.max_horizontal_std_m
        if horizontal:
            step = np.linalg.solve(a, b)
        else:  # a sideways shift is invisible here: the height offset alone
            step = np.array([0.0, 0.0, b[2] / a[2, 2]])
        t = t + step
        if np.abs(t).max() > config.max_correction_m:
            return RegistrationResult(np.zeros(3), False, n, texture, std, horizontal,
                                      f"offset {np.round(t, 3).tolist()} m beyond {config.max_correction_m} m")
        if np.abs(step).max() < 1e-4:
            break
    return RegistrationResult(t, True, n, texture, std, horizontal)


def _register_with_yaw(p_all, heights, counts, origin, resolution, config, sigma, center) -> RegistrationResult:
    """register_to_elevation's four-parameter fit (dx, dy, dz, dpsi): where the yaw is not pinned by the frame
    (yaw_std_rad > max_yaw_std_rad, or the shift's std with the turn fitted too > max_horizontal_std_m) a step is
    the three-parameter one, where the shift is not, the height's. A yaw beyond max_yaw_correction_rad is not
    trusted: the frame gets the translation-only fit (its reason says so)."""
    p, s2 = _finite_points(p_all, sigma, config.map_sigma_m)
    h, c = np.asarray(heights), np.asarray(counts)
    t, yaw = np.zeros(3), 0.0
    texture, std, yaw_std, horizontal, yawed_any, n = 0.0, np.inf, np.inf, False, False, 0

    def failed(reason):
        return RegistrationResult(np.zeros(3), False, n, texture, std, horizontal, reason, 0.0, yaw_std, False)

    for _ in range(config.iterations):
        xy = rotate_about(p[:, :2], center, yaw) + t[:2]
        surface, gx, gy, valid = bilinear_surface(h, c, config.min_count, origin, resolution, xy[:, 0], xy[:, 1])
        n = int(valid.sum())
        if n < config.min_points:
            return failed(f"{n} points on settled cells")
        gx, gy, var = gx[valid], gy[valid], s2[valid]
        r = p[valid, 2] + t[2] - surface[valid]
        scale = np.sqrt(var)
        w = huber_weights(r / scale, config.huber_k, config.reject_m / scale) / var
        n_kept = int(np.count_nonzero(w))
        if n_kept < config.min_points:
            return failed(f"{n} points, {n_kept} within {config.reject_m} m of the map")
        arm = xy[valid] - t[:2] - center  # d x' / d psi = (-arm_y, arm_x)
        jac = np.c_[-gx, -gy, np.ones(n), gx * arm[:, 1] - gy * arm[:, 0]]  # d r / d (dx, dy, dz, dpsi)
        a = jac.T @ (w[:, None] * jac)
        b = -jac.T @ (w * r)
        hz = [0, 1, 3]  # the Schur complement of z: what the frame says of the shift and the turn
        schur = a[np.ix_(hz, hz)] - np.outer(a[hz, 2], a[2, hz]) / a[2, 2]
        lam = float(np.linalg.eigvalsh(schur[:2, :2])[0])
        texture, std = lam / float(w.sum()), (1.0 / np.sqrt(lam) if lam > 0 else np.inf)
        horizontal = std <= config.max_horizontal_std_m
        yaw_std, joint_std = np.inf, np.inf
        if horizontal:
            try:
                cov = np.linalg.inv(schur)
                yaw_std = float(np.sqrt(cov[2, 2])) if cov[2, 2] > 0 else np.inf
                joint_std = float(np.sqrt(max(np.linalg.eigvalsh(cov[:2, :2])[-1], 0.0)))  # the shift, turn fitted too
            except np.linalg.LinAlgError:
                pass
        yawed = horizontal and yaw_std <= config.max_yaw_std_rad and joint_std <= config.max_horizontal_std_m
        yawed_any = yawed_any or yawed
        if yawed:
            step = np.linalg.solve(a, b)
        elif horizontal:
            step = np.r_[np.linalg.solve(a[:3, :3], b[:3]), 0.0]
        else:
            step = np.array([0.0, 0.0, b[2] / a[2, 2], 0.0])
        t, yaw = t + step[:3], yaw + float(step[3])
        if np.abs(t).max() > config.max_correction_m:
            return failed(f"offset {np.round(t, 3).tolist()} m beyond {config.max_correction_m} m")
        if abs(yaw) > config.max_yaw_correction_rad:  # a wrong basin, or a map built under another heading
            plain = register_to_elevation(p_all, heights, counts, origin, resolution, config.translation_only(),
                                          sigma)
            return dataclasses.replace(plain, yaw_std_rad=yaw_std, yaw_rejected=yaw, reason=(
                f"yaw {yaw:.4f} rad beyond {config.max_yaw_correction_rad} rad: translation only"
                + (f"; {plain.reason}" if plain.reason else "")))
        if np.abs(step[:3]).max() < 1e-4 and abs(step[3]) < 1e-5:
            break
    return RegistrationResult(t, True, n, texture, std, horizontal, "", yaw, yaw_std, yawed_any)
