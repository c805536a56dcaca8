"""Geometric traversability from an elevation grid (paper II-A, eqs. 2-4).

Chain: inpaint (float, never quantised) -> mean filter -> normals -> slope (eq. 2),
roughness (eq. 3) -> T_g (eq. 4). NaN marks unknown cells throughout; cells farther than the
inpainting radius from any observed cell stay NaN.
"""

from __future__ import annotations

import math

import cv2
import numba
import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
import scipy.sparse.linalg

from .config import TraversabilityConfig


def _check_grid(elevation, resolution) -> np.ndarray:
    h = np.asarray(elevation)
    if h.ndim != 2 or h.shape[0] < 1 or h.shape[1] < 1:
        raise ValueError(f"elevation must be a non-empty 2-D array, got shape {h.shape}")
    if not np.issubdtype(h.dtype, np.floating):
        raise ValueError(f"elevation must be a float array (NaN = unknown), got dtype {h.dtype}")
    if np.isinf(h).any():
        raise ValueError(f"elevation contains {int(np.isinf(h).sum())} inf cells; use NaN for unknown")
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be > 0 m, got {resolution}")
    return h


def disk_kernel(radius_cells: float) -> np.ndarray:
    """uint8 structuring element of the cells whose centres lie within radius_cells of the centre."""
    r = int(math.floor(radius_cells + 1e-9))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    return ((xx * xx + yy * yy) <= radius_cells * radius_cells + 1e-9).astype(np.uint8)


def inpaint_mask(known: np.ndarray, max_radius_cells: float) -> np.ndarray:
    """Unknown cells within max_radius_cells (centre-to-centre, Euclidean) of a known cell."""
    unknown = ~known
    if not known.any() or not unknown.any() or max_radius_cells < 1.0:
        return np.zeros_like(known)
    near = cv2.dilate(known.astype(np.uint8), disk_kernel(max_radius_cells), borderType=cv2.BORDER_CONSTANT,
                      borderValue=0)
    return unknown & (near > 0)


def inpaint_harmonic(elevation: np.ndarray, fill: np.ndarray) -> np.ndarray:
    """Fill the `fill` cells by solving Laplace's equation (float64 sparse solve).

    Known cells are Dirichlet values; neighbours that are neither known nor filled are left out
    (zero-flux). A plane is discrete-harmonic, so a hole enclosed by a plane is refilled exactly.
    Filled components that touch no known cell cannot be determined and stay NaN.
    """
    h = np.asarray(elevation, dtype=np.float64)
    out = h.copy()
    if not fill.any():
        return out
    known = np.isfinite(h)
    rows, cols = h.shape
    idx = np.full(h.shape, -1, dtype=np.int64)
    fr, fc = np.nonzero(fill)
    n = fr.size
    idx[fr, fc] = np.arange(n)
    diag = np.zeros(n)
    rhs = np.zeros(n)
    has_known = np.zeros(n, dtype=bool)
    a_rows, a_cols = [], []
    for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        nr, nc = fr + dr, fc + dc
        inside = (nr >= 0) & (nr < rows) & (nc >= 0) & (nc < cols)
        nr_c, nc_c = np.where(inside, nr, 0), np.where(inside, nc, 0)
        nb_known = inside & known[nr_c, nc_c]
        nb_fill = inside & fill[nr_c, nc_c]
        diag += nb_known | nb_fill
        rhs += np.where(nb_known, h[nr_c, nc_c], 0.0)
        has_known |= nb_known
        sel = np.nonzero(nb_fill)[0]
        a_rows.append(sel)
        a_cols.append(idx[nr_c[sel], nc_c[sel]])
    a_rows = np.concatenate(a_rows)
    a_cols = np.concatenate(a_cols)
    # components of fill cells with no known neighbour anywhere have no Dirichlet value
    adj = scipy.sparse.csr_matrix((np.ones(a_rows.size), (a_rows, a_cols)), shape=(n, n))
    n_comp, labels = scipy.sparse.csgraph.connected_components(adj, directed=False)
    ok_comp = np.zeros(n_comp, dtype=bool)
    ok_comp[labels[has_known]] = True
    ok = ok_comp[labels]
    if not ok.all():
        keep = np.nonzero(ok)[0]
        remap = np.full(n, -1, dtype=np.int64)
        remap[keep] = np.arange(keep.size)
        m = ok[a_rows] & ok[a_cols]
        a_rows, a_cols = remap[a_rows[m]], remap[a_cols[m]]
        diag, rhs, fr, fc, n = diag[keep], rhs[keep], fr[keep], fc[keep], keep.size
        if n == 0:
            return out
    a = scipy.sparse.csr_matrix(
        (np.concatenate([diag, -np.ones(a_rows.size)]), (np.concatenate([np.arange(n), a_rows]),
                                                          np.concatenate([np.arange(n), a_cols]))),
        shape=(n, n))
    out[fr, fc] = scipy.sparse.linalg.spsolve(a.tocsc(), rhs)
    return out


@numba.njit(cache=True, nogil=True)
def _onion_peel(h, fr, fc):
    """In place: each pass gives the still-NaN fill cells the mean of their set 4-neighbours,
    until no cell changes (components that never touch a known cell stay NaN)."""
    # the 4-neighbour mean is written out on purpose: a shared numba helper measured 2.5x slower
    # (4.7 vs 1.9 ms, 400 x 400 map, 5 % holes)
    rows, cols = h.shape
    n = fr.shape[0]
    changed = True
    while changed:
        changed = False
        new_vals = np.full(n, np.nan)
        for k in range(n):
            i = fr[k]
            j = fc[k]
            if not math.isnan(h[i, j]):
                continue
            acc = 0.0
            cnt = 0
            if i > 0 and not math.isnan(h[i - 1, j]):
                acc += h[i - 1, j]
                cnt += 1
            if i < rows - 1 and not math.isnan(h[i + 1, j]):
                acc += h[i + 1, j]
                cnt += 1
            if j > 0 and not math.isnan(h[i, j - 1]):
                acc += h[i, j - 1]
                cnt += 1
            if j < cols - 1 and not math.isnan(h[i, j + 1]):
                acc += h[i, j + 1]
                cnt += 1
            if cnt:
                new_vals[k] = acc / cnt
        for k in range(n):
            if not math.isnan(new_vals[k]):
                h[fr[k], fc[k]] = new_vals[k]
                changed = True


@numba.njit(cache=True, nogil=True)
def _neighbour_table(h, fr, fc):
    """The set fill cells, red ((i + j) even) first, with their set 4-neighbours.

    Returns (cell (m,), neighbours (m, 4), count (m,)) as flat indices into h.ravel() extended
    by one slot: missing neighbours point at that slot, which holds 0.0. After the onion peel
    the set cells no longer change, so the table holds for every sweep.
    """
    rows, cols = h.shape
    n = fr.shape[0]
    pad = rows * cols
    cell = np.empty(n, np.int64)
    nb = np.empty((n, 4), np.int64)
    count = np.empty(n)
    m = 0
    for color in range(2):
        for k in range(n):
            i = fr[k]
            j = fc[k]
            if (i + j) % 2 != color or math.isnan(h[i, j]):
                continue
            c = 0
            nb[m, 0] = (i - 1) * cols + j if i > 0 and not math.isnan(h[i - 1, j]) else pad
            nb[m, 1] = (i + 1) * cols + j if i < rows - 1 and not math.isnan(h[i + 1, j]) else pad
            nb[m, 2] = i * cols + j - 1 if j > 0 and not math.isnan(h[i, j - 1]) else pad
            nb[m, 3] = i * cols + j + 1 if j < cols - 1 and not math.isnan(h[i, j + 1]) else pad
            for q in range(4):
                c += nb[m, q] != pad
            cell[m] = i * cols + j
            count[m] = c
            m += 1
    return cell[:m], nb[:m], count[:m]


@numba.njit(cache=True, nogil=True)
def _sor_sweeps(hf, cell, nb, count, omega, tol, max_iter):
    """Red-black SOR of h = mean of the set 4-neighbours on the table of _neighbour_table, until
    the largest change is below tol; returns the number of sweeps. Cells of one colour do not
    neighbour each other, so their updates are independent and overlap in the CPU (a
    lexicographic sweep is one dependent chain: 3.4x slower on recorded RoI-A frames)."""
    sweeps = 0
    for it in range(max_iter):
        sweeps = it + 1
        worst = 0.0
        for k in range(cell.shape[0]):
            c = hf[cell[k]]
            d = omega * ((hf[nb[k, 0]] + hf[nb[k, 1]] + hf[nb[k, 2]] + hf[nb[k, 3]]) / count[k] - c)
            hf[cell[k]] = c + d
            worst = max(worst, abs(d))
        if worst < tol:
            break
    return sweeps


# SOR relaxation: 1.7 took the fewest sweeps on recorded local maps (66 vs 128 at 1.5, 105 at 1.8)
SOR_OMEGA = 1.7


def inpaint_harmonic_sor(elevation: np.ndarray, fill: np.ndarray, omega: float = SOR_OMEGA, tol: float = 1e-11,
                         max_iter: int = 20000) -> np.ndarray:
    """Same interpolant as inpaint_harmonic, by SOR in numba (fast on many small holes).

    Start: onion peeling; then red-black SOR until no cell changes by more than tol (m) in a
    sweep; raises if max_iter sweeps do not get there.
    """
    if not 0.0 < omega < 2.0:
        raise ValueError(f"omega must be in (0, 2), got {omega}")
    out = np.array(elevation, dtype=np.float64)
    if not fill.any():
        return out
    out[fill] = np.nan
    fr, fc = np.nonzero(fill)
    fr, fc = fr.astype(np.int64), fc.astype(np.int64)
    _onion_peel(out, fr, fc)
    cell, nb, count = _neighbour_table(out, fr, fc)
    hf = np.append(out.ravel(), 0.0)  # the extra slot: the value of missing neighbours
    sweeps = _sor_sweeps(hf, cell, nb, count, omega, tol, max_iter)
    if sweeps >= max_iter:
        raise RuntimeError(f"harmonic inpainting did not converge to {tol} m in {max_iter} sweeps")
    out.ravel()[cell] = hf[cell]
    return out


def inpaint_ns(elevation: np.ndarray, fill: np.ndarray, radius_px: int = 3) -> np.ndarray:
    """Fill the `fill` cells with OpenCV Navier-Stokes inpainting on float32 metres.

    (OpenCV's Telea variant is broken on float32; NS is float-safe.) Heights are offset to
    their mean first so float32 keeps sub-mm precision on high terrain.
    """
    h = np.asarray(elevation, dtype=np.float64)
    out = h.copy()
    if not fill.any():
        return out
    known = np.isfinite(h)
    ref = float(h[known].mean())
    src = np.where(known, h - ref, 0.0).astype(np.float32)
    filled = cv2.inpaint(src, (~known).astype(np.uint8), radius_px, cv2.INPAINT_NS)
    out[fill] = filled[fill].astype(np.float64) + ref
    return out


def inpaint_elevation(elevation, resolution: float, config: TraversabilityConfig = TraversabilityConfig()) -> np.ndarray:
    """h_inp: unknown cells within config.max_inpaint_radius_m of an observed cell, filled (float64)."""
    h = _check_grid(elevation, resolution).astype(np.float64)
    known = np.isfinite(h)
    fill = inpaint_mask(known, config.max_inpaint_radius_m / resolution)
    if not fill.any():
        return h
    if config.inpaint_method == "harmonic":
        return inpaint_harmonic_sor(h, fill)
    return inpaint_ns(h, fill)


def mean_filter(h: np.ndarray, kernel: int) -> np.ndarray:
    """h_sm: k x k mean over the valid (non-NaN) cells of the window; NaN where h is NaN.

    Windows are cut at the map border and at unknown cells (normalised box filter), so a plane
    is reproduced exactly wherever the whole window is valid.
    """
    h = np.asarray(h, dtype=np.float64)
    valid = np.isfinite(h)
    dense = bool(valid.all())
    k = (int(kernel), int(kernel))
    num = cv2.boxFilter(h if dense else np.where(valid, h, 0.0), -1, k, normalize=False,
                        borderType=cv2.BORDER_CONSTANT)
    if dense:  # window sizes: product of the row and column extents cut at the border
        r = int(kernel) // 2
        n_r = np.minimum(np.arange(h.shape[0]) + r, h.shape[0] - 1) - np.maximum(np.arange(h.shape[0]) - r, 0) + 1
        n_c = np.minimum(np.arange(h.shape[1]) + r, h.shape[1] - 1) - np.maximum(np.arange(h.shape[1]) - r, 0) + 1
        if min(h.shape) <= 2 * r:  # map smaller than the window: no interior
            num /= np.outer(n_r, n_c)
            return num
        num *= 1.0 / (int(kernel) ** 2)  # interior: full windows
        if r:  # border bands: rescale to the true (cut) window size
            for sl in (np.s_[:r, :], np.s_[-r:, :], np.s_[:, :r], np.s_[:, -r:]):
                rows_idx = np.arange(h.shape[0])[sl[0]]
                cols_idx = np.arange(h.shape[1])[sl[1]]
                num[sl] *= (int(kernel) ** 2) / np.outer(n_r[rows_idx], n_c[cols_idx])
            # corners sit in two bands and were rescaled twice: undo one
            for sl in (np.s_[:r, :r], np.s_[:r, -r:], np.s_[-r:, :r], np.s_[-r:, -r:]):
                rows_idx = np.arange(h.shape[0])[sl[0]]
                cols_idx = np.arange(h.shape[1])[sl[1]]
                num[sl] *= np.outer(n_r[rows_idx], n_c[cols_idx]) / (int(kernel) ** 2)
        return num
    den = cv2.boxFilter(valid.astype(np.float32), cv2.CV_64F, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    with np.errstate(invalid="ignore", divide="ignore"):
        num /= den
    num[~valid] = np.nan
    return num


@numba.njit(cache=True, nogil=True, inline="always")
def _one_cell_gradient(h, i, j, res):
    """NaN-aware derivative at one cell: central if both neighbours exist, else one-sided."""
    rows, cols = h.shape
    nan = np.nan
    c = h[i, j]
    left = h[i, j - 1] if j > 0 else nan
    right = h[i, j + 1] if j < cols - 1 else nan
    down = h[i - 1, j] if i > 0 else nan
    up = h[i + 1, j] if i < rows - 1 else nan
    if not math.isnan(left) and not math.isnan(right):
        dx = (right - left) / (2.0 * res)
    elif not math.isnan(right):
        dx = (right - c) / res
    elif not math.isnan(left):
        dx = (c - left) / res
    else:
        dx = nan
    if not math.isnan(down) and not math.isnan(up):
        dy = (up - down) / (2.0 * res)
    elif not math.isnan(up):
        dy = (up - c) / res
    elif not math.isnan(down):
        dy = (c - down) / res
    else:
        dy = nan
    return dx, dy


@numba.njit(cache=True, nogil=True)
def _gradient_nz(h, res, gx, gy, nz, store_gradient):
    """n_z = 1 / sqrt(1 + |grad h|^2) of the normal, and dh/dx, dh/dy if store_gradient.

    A branch-free central-difference pass over the interior (NaN spreads to the cells next to
    unknown ones), then a fix-up pass with one-sided differences for those and the border.
    NaN where h is NaN.
    """
    rows, cols = h.shape
    inv = 1.0 / (2.0 * res)
    for i in range(1, rows - 1):
        for j in range(1, cols - 1):
            dx = (h[i, j + 1] - h[i, j - 1]) * inv
            dy = (h[i + 1, j] - h[i - 1, j]) * inv
            nz[i, j] = 1.0 / math.sqrt(1.0 + dx * dx + dy * dy)
    if store_gradient:
        for i in range(1, rows - 1):
            for j in range(1, cols - 1):
                gx[i, j] = (h[i, j + 1] - h[i, j - 1]) * inv
                gy[i, j] = (h[i + 1, j] - h[i - 1, j]) * inv
    for i in range(rows):
        border_row = i == 0 or i == rows - 1
        for j in range(cols):
            # an unknown cell with four known neighbours has a finite interior n_z: visit it too
            if not (border_row or j == 0 or j == cols - 1 or math.isnan(nz[i, j]) or math.isnan(h[i, j])):
                continue
            if math.isnan(h[i, j]):
                nz[i, j] = np.nan
                if store_gradient:
                    gx[i, j] = np.nan
                    gy[i, j] = np.nan
                continue
            dx, dy = _one_cell_gradient(h, i, j, res)
            if store_gradient:
                gx[i, j] = dx
                gy[i, j] = dy
            # n = (-dx, -dy, 1) / |.|, so n_z <= 1 by construction
            nz[i, j] = 1.0 / math.sqrt(1.0 + dx * dx + dy * dy)


@numba.njit(cache=True, nogil=True)
def _roughness_exponent(h_inp, h_sm, slope, inv_s0, inv_r0, rough, expo):
    """rough = |h_inp - h_sm| (eq. 3) and expo = -((s/s0)^2 + (r/r0)^2), the exponent of eq. 4."""
    a = h_inp.ravel()
    b = h_sm.ravel()
    s = slope.ravel()
    r_out = rough.ravel()
    e_out = expo.ravel()
    for k in range(a.size):
        r = abs(a[k] - b[k])
        r_out[k] = r
        x = s[k] * inv_s0
        y = r * inv_r0
        e_out[k] = -(x * x + y * y)


def slope_from_normal(n_z):
    """Eq. 2: s = arccos(n_z) (rad)."""
    return np.arccos(np.clip(np.asarray(n_z, dtype=np.float64), -1.0, 1.0))


def roughness(h_inp, h_sm):
    """Eq. 3: r = |h_inp - h_sm| (m)."""
    return np.abs(np.asarray(h_inp, dtype=np.float64) - np.asarray(h_sm, dtype=np.float64))


def traversability_from_slope_roughness(slope, rough, s0: float = 0.5, r0: float = 0.5):
    """Eq. 4: T_g = exp(-((s/s0)^2 + (r/r0)^2)), in [0, 1]."""
    if not (s0 > 0 and r0 > 0):
        raise ValueError(f"s0 and r0 must be > 0, got s0={s0}, r0={r0}")
    s = np.asarray(slope, dtype=np.float64)
    r = np.asarray(rough, dtype=np.float64)
    return np.exp(-((s / s0) ** 2 + (r / r0) ** 2))


def normals_from_gradient(gx: np.ndarray, gy: np.ndarray, nz: np.ndarray | None = None) -> np.ndarray:
    """Unit surface normals (-dh/dx, -dh/dy, 1)/norm, shape (..., 3) as (x, y, z)."""
    if nz is None:
        nz = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
    return np.stack([-gx * nz, -gy * nz, nz], axis=-1)


def geometric_traversability(elevation, resolution, s0=0.5, r0=0.5, *, config: TraversabilityConfig | None = None,
                             return_normal: bool = True) -> dict[str, np.ndarray]:
    """Eqs. 2-4 on an elevation grid ([row = y, col = x], metres, NaN = unknown).

    Returns same-shape float arrays: `slope` (rad), `roughness` (m), `traversability_geometric`
    (0..1), `elevation_inpainted`, `elevation_smoothed` (m), and `normal` (rows, cols, 3).
    `config` sets the kernel size and inpainting; its s0/r0 are overridden by the arguments.
    """
    cfg = config if config is not None else TraversabilityConfig()
    h = _check_grid(elevation, resolution)
    if not (s0 > 0 and r0 > 0):
        raise ValueError(f"s0 and r0 must be > 0, got s0={s0}, r0={r0}")
    h_inp = np.ascontiguousarray(inpaint_elevation(h, resolution, cfg))
    h_sm = mean_filter(h_inp, cfg.smoothing_kernel)
    nz = np.empty(h_inp.shape)
    gx, gy = (np.empty(h_inp.shape), np.empty(h_inp.shape)) if return_normal else (nz[:1, :1], nz[:1, :1])
    _gradient_nz(h_inp, float(resolution), gx, gy, nz, return_normal)
    normal = normals_from_gradient(gx, gy, nz) if return_normal else None
    slope = np.arccos(nz, out=nz)  # eq. 2 (numpy's vectorised arccos; n_z in (0, 1] here)
    rough = np.empty(h_inp.shape)
    tg = np.empty(h_inp.shape)
    _roughness_exponent(h_inp, h_sm, slope, 1.0 / s0, 1.0 / r0, rough, tg)  # eq. 3, exponent of eq. 4
    np.exp(tg, out=tg)  # eq. 4
    out = {
        "slope": slope,
        "roughness": rough,
        "traversability_geometric": tg,
        "elevation_inpainted": h_inp,
        "elevation_smoothed": h_sm,
    }
    if return_normal:
        out["normal"] = normal
    return out


def geometric_traversability_numpy(elevation, resolution, s0=0.5, r0=0.5, *, config: TraversabilityConfig | None = None):
    """Reference/baseline: the same chain with numpy/scipy/OpenCV only (no numba)."""
    cfg = config if config is not None else TraversabilityConfig()
    h = _check_grid(elevation, resolution).astype(np.float64)
    fill = inpaint_mask(np.isfinite(h), cfg.max_inpaint_radius_m / resolution)
    # no numba here: the harmonic fill by scipy's sparse direct solve (same interpolant)
    h_inp = inpaint_harmonic(h, fill) if cfg.inpaint_method == "harmonic" else inpaint_ns(h, fill)
    valid = np.isfinite(h_inp)
    # box sums via 2-D cumulative sums, window cut at borders / unknown cells
    k = cfg.smoothing_kernel // 2

    def box(a):
        p = np.pad(a, ((k + 1, k), (k + 1, k)))
        c = p.cumsum(0).cumsum(1)
        return c[2 * k + 1:, 2 * k + 1:] - c[:-2 * k - 1, 2 * k + 1:] - c[2 * k + 1:, :-2 * k - 1] + c[:-2 * k - 1, :-2 * k - 1]

    with np.errstate(invalid="ignore", divide="ignore"):
        h_sm = box(np.where(valid, h_inp, 0.0)) / box(valid.astype(np.float64))
    h_sm[~valid] = np.nan

    def grad(a, axis):
        p = np.pad(a, [(1, 1) if ax == axis else (0, 0) for ax in range(2)], constant_values=np.nan)
        lo = np.take(p, range(0, a.shape[axis]), axis=axis)
        hi = np.take(p, range(2, a.shape[axis] + 2), axis=axis)
        central = (hi - lo) / (2 * resolution)
        fwd = (hi - a) / resolution
        bwd = (a - lo) / resolution
        return np.where(np.isfinite(central), central, np.where(np.isfinite(fwd), fwd, bwd))

    gx, gy = grad(h_inp, 1), grad(h_inp, 0)
    n = normals_from_gradient(gx, gy)
    slope = slope_from_normal(n[..., 2])
    rough = roughness(h_inp, h_sm)
    tg = traversability_from_slope_roughness(slope, rough, s0, r0)
    return {"slope": slope, "roughness": rough, "traversability_geometric": tg,
            "elevation_inpainted": h_inp, "elevation_smoothed": h_sm, "normal": n}
