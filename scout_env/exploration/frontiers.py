"""Frontier cells, clusters, sub-region cost and information gain: pure array functions."""
from __future__ import annotations

import cv2
import numba
import numpy as np

__all__ = ["frontier_mask", "cluster_frontiers", "subregion_mean_cost", "info_gain", "disc_cell_count"]

_K3 = np.ones((3, 3), np.uint8)


def frontier_mask(observed: np.ndarray, roi_mask: np.ndarray | None = None, unknown_roi_only: bool = True) -> np.ndarray:
    """Observed cells 8-adjacent to an unknown cell (paper II-E), inside roi_mask if given.

    Cells beyond the map edge are not unknown. With unknown_roi_only the unknown neighbour
    must itself lie in the RoI. Works on the known/unknown mask, never on cost values.
    """
    if observed.dtype != np.bool_ or observed.ndim != 2:
        raise ValueError(f"observed must be a 2-D bool array, got {observed.dtype} {observed.shape}")
    unknown = ~observed
    if roi_mask is not None:
        if roi_mask.shape != observed.shape or roi_mask.dtype != np.bool_:
            raise ValueError(f"roi_mask must be bool of shape {observed.shape}, got {roi_mask.dtype} {roi_mask.shape}")
        if unknown_roi_only:
            unknown &= roi_mask
    near = cv2.dilate(unknown.view(np.uint8), _K3, borderType=cv2.BORDER_CONSTANT, borderValue=0).view(np.bool_)
    f = observed & near
    if roi_mask is not None:
        f &= roi_mask
    return f


def cluster_frontiers(mask: np.ndarray, min_cells: int):
    """8-connected clusters of a frontier mask.

    Returns (labels int32 (H, W) with 0 = no cluster, sizes int64 (n_labels,) indexed by
    label, n_dropped_cells): clusters smaller than min_cells are removed and counted.
    """
    # labels only, sizes by counting (the stats variant also computes bounding boxes: 6x slower)
    n, labels = cv2.connectedComponents(mask.view(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    sizes = np.bincount(labels[mask], minlength=n).astype(np.int64)
    sizes[0] = 0
    small = sizes < int(min_cells)
    small[0] = False
    dropped = int(sizes[small].sum())
    if small.any():
        labels[small[labels]] = 0
        sizes[small] = 0
    return labels, sizes, dropped


def subregion_mean_cost(cost_nav: np.ndarray, observed: np.ndarray, window_cells: int) -> np.ndarray:
    """Mean C_nav of the known cells (observed, cost != 255) in a window x window square
    around each cell; NaN where the window holds no known cost."""
    w = max(int(window_cells), 1) | 1  # odd, centred
    known = observed & (cost_nav != 255)
    # uint8 in, float32 sums out (the same exact integers as before while 255 w^2 < 2^24)
    c = np.multiply(cost_nav, known, dtype=np.uint8)
    s = cv2.boxFilter(c, cv2.CV_32F, (w, w), normalize=False, borderType=cv2.BORDER_CONSTANT)
    n = cv2.boxFilter(known.view(np.uint8), cv2.CV_32F, (w, w), normalize=False, borderType=cv2.BORDER_CONSTANT)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0.5, s / np.maximum(n, 1.0), np.nan)


def _half_widths(radius_cells: float) -> np.ndarray:
    R = int(np.floor(radius_cells + 1e-9))
    d = np.arange(-R, R + 1)
    return np.floor(np.sqrt(np.maximum(radius_cells ** 2 - d ** 2, 0.0)) + 1e-9).astype(np.int64)


def disc_cell_count(radius_m: float, resolution: float) -> int:
    """Number of cells whose centre is within radius_m of a cell centre."""
    return int(np.sum(2 * _half_widths(radius_m / resolution) + 1))


@numba.njit(cache=True)
def _disc_sums(prefix, ci, cj, hw):
    # prefix: (H, W + 1) row prefix sums; hw[k]: half width of disc row k - R
    H = prefix.shape[0]
    W = prefix.shape[1] - 1
    R = (hw.shape[0] - 1) // 2
    out = np.zeros(ci.shape[0], dtype=np.int64)
    for n in range(ci.shape[0]):
        s = 0
        for k in range(hw.shape[0]):
            i = ci[n] + k - R
            if i < 0 or i >= H:
                continue
            j0 = max(cj[n] - hw[k], 0)
            j1 = min(cj[n] + hw[k] + 1, W)
            if j1 > j0:
                s += prefix[i, j1] - prefix[i, j0]
        out[n] = s
    return out


def info_gain(unknown: np.ndarray, cells_ij: np.ndarray, radius_m: float, resolution: float) -> np.ndarray:
    """I(tau): unknown area (m^2) within radius_m of each candidate cell (disc of cell
    centres, no occlusion), for all candidates at once via row prefix sums."""
    if unknown.dtype != np.bool_ or unknown.ndim != 2:
        raise ValueError(f"unknown must be a 2-D bool array, got {unknown.dtype} {unknown.shape}")
    if not (np.isfinite(radius_m) and radius_m > 0):
        raise ValueError(f"radius_m must be finite and > 0, got {radius_m!r}")
    c = np.asarray(cells_ij, dtype=np.int64).reshape(-1, 2)
    hw = _half_widths(radius_m / float(resolution))
    R = (hw.shape[0] - 1) // 2
    # prefix sums of the rows the discs reach only (the candidates' band, not the whole map)
    r0 = min(max(int(c[:, 0].min()) - R, 0), unknown.shape[0]) if len(c) else 0
    r1 = max(min(int(c[:, 0].max()) + R + 1, unknown.shape[0]), r0) if len(c) else 0
    prefix = np.zeros((r1 - r0, unknown.shape[1] + 1), dtype=np.int64)
    np.cumsum(unknown[r0:r1], axis=1, out=prefix[:, 1:])
    ci = np.ascontiguousarray(c[:, 0]) - r0
    return _disc_sums(prefix, ci, np.ascontiguousarray(c[:, 1]), hw) * float(resolution) ** 2
