"""Exteroceptive-proprioceptive combination and navigation cost (paper II-C, eqs. 9-12)."""

from __future__ import annotations

import numba
import numpy as np

from .config import FusionConfig

# Eq. 12 scale 2^8 - 3; 253/254/255 are the costmap's inscribed/lethal/unknown codes.
COST_SCALE = 253
COST_MAX_VALID = 252
COST_UNKNOWN = 255


def _check_unit_interval(name: str, a: np.ndarray) -> None:
    finite = np.isfinite(a)
    bad = finite & ((a < 0.0) | (a > 1.0))
    if bad.any():
        raise ValueError(f"{name} must lie in [0, 1] (NaN = unknown); got {int(bad.sum())} cells outside, "
                         f"e.g. {a[bad].ravel()[:3]}")
    if np.isinf(a).any():
        raise ValueError(f"{name} contains inf; use NaN for unknown")


def proprio_reward(t_p, t_p0: float):
    """Eq. 9: r_p = max(T_p - T_p0, 0)."""
    return np.maximum(np.asarray(t_p, dtype=np.float64) - t_p0, 0.0)


def proprio_penalty(t_p, t_p0: float):
    """Eq. 10: q_p = max(T_p0 - T_p, 0)."""
    return np.maximum(t_p0 - np.asarray(t_p, dtype=np.float64), 0.0)


def combined_traversability(t_g, t_p, config: FusionConfig = FusionConfig()) -> np.ndarray:
    """Eq. 11: T_c = clip(T_g + beta+ r_p - beta- q_p, 0, 1) where T_p is valid, else T_g.

    NaN T_g stays NaN (unknown geometry is not made known by experience alone).
    """
    t_g = np.asarray(t_g, dtype=np.float64)
    t_p = np.asarray(t_p, dtype=np.float64)
    if t_g.shape != t_p.shape:
        raise ValueError(f"t_g and t_p must have the same shape, got {t_g.shape} and {t_p.shape}")
    _check_unit_interval("t_g", t_g)
    _check_unit_interval("t_p", t_p)
    valid_p = np.isfinite(t_p)
    tp = np.where(valid_p, t_p, config.t_p0)  # neutral where missing: no effect, replaced below anyway
    t_c = np.clip(t_g + config.beta_plus * proprio_reward(tp, config.t_p0)
                  - config.beta_minus * proprio_penalty(tp, config.t_p0), 0.0, 1.0)
    return np.where(valid_p, t_c, t_g)


def cost_from_traversability(t_c) -> np.ndarray:
    """Eq. 12: C_nav = floor(253 (1 - T_c)) as uint8; 255 where T_c is NaN (unknown).

    Eq. 12 as written gives 253 at exactly T_c = 0, outside the paper's stated valid range
    0..252 (253 is the costmap's "inscribed" code), so that single value is capped at 252.
    """
    t = np.asarray(t_c, dtype=np.float64)
    _check_unit_interval("t_c", t)
    valid = np.isfinite(t)
    c = np.floor(COST_SCALE * (1.0 - np.where(valid, t, 1.0)))
    c = np.minimum(c, COST_MAX_VALID)
    return np.where(valid, c, COST_UNKNOWN).astype(np.uint8)


@numba.njit(cache=True, nogil=True)
def fused_cost_kernel(t_g, t_p, t_p0, beta_plus, beta_minus, t_c_out, cost_out, cost_u8_out, write_u8):
    """Eqs. 11 and 12 cell by cell on float32 grids, in place: T_c into `t_c_out` (float32), C_nav
    into `cost_out` (float32, NaN = unknown) and, with `write_u8`, into `cost_u8_out` (uint8).

    combined_traversability and cost_from_traversability's float64 arithmetic, in the same order,
    without their ~10 window-sized temporaries (tests check it against them bit for bit).
    Returns False, writing nothing, when an input lies outside [0, 1] or is inf: the numpy
    functions then raise the error.
    """
    n_r, n_c = t_g.shape
    for i in range(n_r):
        for j in range(n_c):
            g, p = np.float64(t_g[i, j]), np.float64(t_p[i, j])
            if np.isinf(g) or np.isinf(p) or g < 0.0 or g > 1.0 or p < 0.0 or p > 1.0:
                return False
    for i in range(n_r):
        for j in range(n_c):
            g, p = np.float64(t_g[i, j]), np.float64(t_p[i, j])
            t_c = g
            if np.isfinite(p):
                v = g + beta_plus * max(p - t_p0, 0.0) - beta_minus * max(t_p0 - p, 0.0)
                if not np.isnan(v):  # np.clip(v, 0, 1)
                    v = v if v > 0.0 else 0.0
                    v = v if v < 1.0 else 1.0
                t_c = v
            t_c_out[i, j] = np.float32(t_c)
            if np.isfinite(t_c):
                code = np.uint8(min(np.floor(COST_SCALE * (1.0 - t_c)), np.float64(COST_MAX_VALID)))
                cost_out[i, j] = np.float32(code)
            else:
                code = np.uint8(COST_UNKNOWN)
                cost_out[i, j] = np.nan
            if write_u8:
                cost_u8_out[i, j] = code
    return True
