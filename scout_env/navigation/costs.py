"""Traversability-aware path cost (eq. 16) on the C_nav grid: one sweep, many uses.

Per-step cost, entering cell v from an 8-neighbour with step length ds = r (straight) or
sqrt(2) r (diagonal):

    length_weighted (default):  lambda_d * ds + lambda_c * C_nav(v) * ds / r
    literal per-cell sum:       lambda_d * ds + lambda_c * C_nav(v)

Eq. (16) sums lambda_c C_nav over the cells of the path; the default weights each entered
cell by the fraction of a cell length walked through it (a Riemann sum of cost along the
path), so a diagonal crossing of a costly region is not sqrt(2) cheaper than a straight
one. Both agree on straight moves. The start cell is never charged. Lethal cells
(C_nav >= lethal_cost) are never entered; cells within inflation_radius_m of a lethal
cell are priced at least inflation_cost; each known cell takes the highest known cost within
footprint_radius_m, capped at inflation_cost (the body's footprint, `padded_codes`); unknown cells
(255, or not observed) are entered at C_nav = unknown_cost, or never when unknown_cost is None.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from . import dijkstra
from .grid import check_grid, in_bounds

__all__ = ["PathCost", "CostToGo", "cost_lut", "cost_to_go"]


@dataclass(frozen=True)
class PathCost:
    """Weights and cell handling of eq. (16). lambda_d, lambda_c are open in the paper."""

    # J in "equivalent metres": one metre of free terrain costs 1.
    lambda_d: float = 1.0
    # per cell and cost unit: C_nav = 50 (T_c ~ 0.8, flat regolith) adds 1 per metre
    # (2x a free metre), C_nav = 189 just below lethal adds ~3.8 (4.8x): detours of a few
    # times the straight length are preferred to crossing poor terrain.
    lambda_c: float = 0.002
    # C_nav >= 190 <=> T_c <= 0.25 <=> (s/s0)^2 + (r/r0)^2 >= 1.39 (eq. 4, s0 = r0 = 0.5):
    # on smooth ground that is a slope of >= 0.59 rad (34 deg), beyond what the Go2 climbs.
    lethal_cost: int = 190
    # unknown cells: allowed (approach phase, robot standing on unmapped cells) but priced
    # like poor terrain (C_nav 150 ~ T_c 0.41): known routes are preferred, and the route
    # is replanned as the camera maps it. None: unknown cells are never entered.
    unknown_cost: float | None = 150.0
    # see the module docstring: True = length-weighted C_nav term, False = literal per-cell.
    length_weighted: bool = True
    # robot footprint: cells within this radius of a lethal cell get C_nav >= inflation_cost
    # (costly, not blocked, so a robot standing there can still leave). 0.25 m ~ the Go2's
    # half-width plus a margin; its half-length 0.35 m would close 0.7 m gaps between rocks.
    inflation_radius_m: float = 0.25
    inflation_cost: int = 189  # just below lethal_cost
    # the body, not its centre point, walks the path: a known cell is priced at least the highest
    # known C_nav within this radius (capped at inflation_cost, so nothing new becomes lethal), as
    # Nav2 prices a pose by its footprint. 0.35 m: the Go2's half-length (FALL_BODY_RADIUS_M); RoI-A/B/C
    # seeds 1-10 fell 16 times instead of 31 with it, exploration time unchanged (sweep 24, eval/NOTES.md).
    # 0 = off (the paper prices the cell under the centre).
    footprint_radius_m: float = 0.35
    # a robot standing in lethal cells (mapped so after it entered them, e.g. by a proprioceptive
    # penalty on its own trail) must be able to walk out: lethal cells within this radius of the
    # start are passable at the highest non-lethal cost. 0.5 m: the Go2's half-length (0.35 m)
    # plus its foot reach, i.e. what the robot touches while standing and turning in place. The zone
    # also opens beside lethal cells: opened only under a lethal start cell, RoI-B seeds 1-5 had 2
    # falls instead of 0 (eval/NOTES.md).
    start_escape_radius_m: float = 0.5

    def __post_init__(self):
        for name in ("lambda_d", "lambda_c"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if self.lambda_d == 0 and self.lambda_c == 0:
            raise ValueError("lambda_d and lambda_c cannot both be 0 (every path would cost 0)")
        if not (1 <= int(self.lethal_cost) <= 253) or int(self.lethal_cost) != self.lethal_cost:
            raise ValueError(f"lethal_cost must be an integer in 1..253 (253: nothing lethal), got {self.lethal_cost!r}")
        if not (np.isfinite(self.inflation_radius_m) and self.inflation_radius_m >= 0):
            raise ValueError(f"inflation_radius_m must be finite and >= 0, got {self.inflation_radius_m!r}")
        if not (0 <= int(self.inflation_cost) < int(self.lethal_cost)):
            raise ValueError(f"inflation_cost must be in 0..lethal_cost-1 = {int(self.lethal_cost) - 1}, got {self.inflation_cost!r}")
        if not (np.isfinite(self.footprint_radius_m) and self.footprint_radius_m >= 0):
            raise ValueError(f"footprint_radius_m must be finite and >= 0, got {self.footprint_radius_m!r}")
        if not (np.isfinite(self.start_escape_radius_m) and self.start_escape_radius_m >= 0):
            raise ValueError(f"start_escape_radius_m must be finite and >= 0, got {self.start_escape_radius_m!r}")
        if self.unknown_cost is not None and not (0 <= self.unknown_cost <= 252):
            raise ValueError(f"unknown_cost must be None or in 0..252, got {self.unknown_cost!r}")


def cost_lut(path_cost: PathCost) -> np.ndarray:
    """256-entry table code -> lambda_c * C_nav term (-1 = blocked)."""
    lut = np.full(256, -1.0)
    valid = np.arange(int(path_cost.lethal_cost))
    lut[valid] = path_cost.lambda_c * valid
    if path_cost.unknown_cost is not None:
        lut[255] = path_cost.lambda_c * float(path_cost.unknown_cost)
    return lut  # 253 and 254 (the padding code) stay blocked


def _disc_kernel(radius_m: float, resolution: float) -> np.ndarray | None:
    """uint8 structuring element of the cells within radius_m (whole cells) of the centre; None below one cell."""
    k = int(np.floor(radius_m / float(resolution) + 1e-9))
    if k <= 0:
        return None
    d = np.arange(-k, k + 1)
    return ((d[:, None] ** 2 + d[None, :] ** 2) <= k * k).astype(np.uint8)


def padded_codes(cost_nav: np.ndarray, observed: np.ndarray | None, resolution: float,
                 path_cost: PathCost) -> np.ndarray:
    """uint8 (H+2, W+2): cost_nav with unobserved cells set to 255, known cells near a lethal one
    raised to inflation_cost, known cells priced at the dearest known cell under the footprint
    (footprint_radius_m), and a blocked border (PAD_CODE)."""
    H, W = cost_nav.shape
    code = np.full((H + 2, W + 2), dijkstra.PAD_CODE, dtype=np.uint8)
    inner = code[1:-1, 1:-1]
    inner[...] = cost_nav
    if observed is not None:
        np.maximum(inner, np.logical_not(observed).view(np.uint8) * np.uint8(255), out=inner)
    near = near_lethal(inner, resolution, path_cost)
    ic = np.uint8(path_cost.inflation_cost)
    if near is not None:
        # raise to ic within the zone; cells already at or above it (unknown 255, lethal) are kept
        np.maximum(inner, near.view(np.uint8) * ic, out=inner)  # (masked writes are 25x slower)
    disc = _disc_kernel(path_cost.footprint_radius_m, resolution)
    if disc is not None:
        src = np.minimum(inner, ic)
        np.multiply(src, inner != 255, out=src)  # unknown does not spread
        body = cv2.dilate(src, disc, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        # body <= ic, so the max leaves unknown (255) and cells at or above ic as they are
        np.maximum(inner, body, out=inner)
    return code


def near_lethal(cost_nav, resolution, path_cost: PathCost = PathCost(), observed=None) -> np.ndarray | None:
    """Bool mask of the cells within path_cost.inflation_radius_m of a known lethal cell (the lethal
    cells included): where the robot's footprint would touch one. None when there is no such cell
    (no lethal cell, or a zero radius). Unknown cells are 255 in cost_nav, or not `observed`."""
    disc = _disc_kernel(path_cost.inflation_radius_m, resolution)
    if disc is None:
        return None
    lethal = (cost_nav >= path_cost.lethal_cost) & (cost_nav != 255)
    if observed is not None:
        lethal &= observed
    lethal = lethal.view(np.uint8)
    if not lethal.any():
        return None
    return cv2.dilate(lethal, disc, borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)


@dataclass(frozen=True)
class CostToGo:
    """Result of one sweep from `start_ij`: J (H, W) float64 (inf where unreachable)."""

    J: np.ndarray
    start_ij: tuple[int, int]
    settled: int
    _parent: np.ndarray  # padded flat parents
    _Wp: int

    def path_cells(self, goal_ij) -> np.ndarray:
        """Cells (N, 2) from the start to goal_ij; ValueError if the goal was not reached."""
        gi, gj = int(goal_ij[0]), int(goal_ij[1])
        H, W = self.J.shape
        if not (0 <= gi < H and 0 <= gj < W):
            raise ValueError(f"goal cell {(gi, gj)} outside the map of shape {(H, W)}")
        if not np.isfinite(self.J[gi, gj]):
            raise ValueError(f"goal cell {(gi, gj)} is not reachable from {self.start_ij}")
        return dijkstra.trace_parents(self._parent, self._Wp, (gi + 1) * self._Wp + gj + 1)


def cost_to_go(cost_nav, start_ij, resolution, path_cost: PathCost = PathCost(), observed=None,
               goal_ij=None, method: str = "auto", settle=None) -> CostToGo:
    """Eq. (16) from start_ij to every cell (or until goal_ij is settled).

    method: "buckets" (exact bucket queue, needs lambda_d > 0), "heap" (binary-heap
    Dijkstra), "astar" (heap + octile heuristic, needs goal_ij), "auto" = buckets if
    lambda_d > 0 else heap.
    settle: cells (n, 2) that are all the caller reads (buckets only): the sweep stops once they
    are settled, J there is what a full sweep gives, and cells not settled by then are inf.
    """
    check_grid(cost_nav, observed)
    r = float(resolution)
    if not np.isfinite(r) or r <= 0:
        raise ValueError(f"resolution must be a finite positive number of metres, got {resolution!r}")
    H, W = cost_nav.shape
    si, sj = int(start_ij[0]), int(start_ij[1])
    if not in_bounds((si, sj), (H, W)):
        raise ValueError(f"start cell {(si, sj)} outside the map of shape {(H, W)}")
    Wp = W + 2
    g = -1
    if goal_ij is not None:
        gi, gj = int(goal_ij[0]), int(goal_ij[1])
        if not in_bounds((gi, gj), (H, W)):
            raise ValueError(f"goal cell {(gi, gj)} outside the map of shape {(H, W)}")
        g = (gi + 1) * Wp + gj + 1
    if method == "auto":
        method = "buckets" if path_cost.lambda_d > 0 else "heap"
    if method not in ("buckets", "heap", "astar"):
        raise ValueError(f"method must be 'auto', 'buckets', 'heap' or 'astar', got {method!r}")
    if method == "buckets" and path_cost.lambda_d <= 0:
        raise ValueError("method 'buckets' needs lambda_d > 0 (bucket width = cheapest step)")
    if method == "astar" and g < 0:
        raise ValueError("method 'astar' needs goal_ij")
    targets = np.zeros(0, dtype=np.int64)
    if settle is not None:
        if method != "buckets":
            raise ValueError(f"settle= needs method 'buckets', got {method!r}")
        t = np.asarray(settle, dtype=np.int64).reshape(-1, 2)
        if not in_bounds(t, (H, W)).all():
            raise ValueError(f"settle cells must lie inside the map of shape {(H, W)}")
        targets = (t[:, 0] + 1) * Wp + t[:, 1] + 1
        if targets.size == 0:  # nothing to read: stop once the start is settled
            targets = np.array([(si + 1) * Wp + sj + 1], dtype=np.int64)
    code2d = padded_codes(cost_nav, observed, r, path_cost)
    k = int(np.floor(path_cost.start_escape_radius_m / r + 1e-9))
    if k > 0:  # escape zone around the start: lethal -> highest passable cost
        r0, r1, c0, c1 = max(si + 1 - k, 1), min(si + 2 + k, H + 1), max(sj + 1 - k, 1), min(sj + 2 + k, W + 1)
        win = code2d[r0:r1, c0:c1]
        ii, jj = np.mgrid[r0:r1, c0:c1]
        esc = (((ii - si - 1) ** 2 + (jj - sj - 1) ** 2) <= k * k) & (win >= path_cost.lethal_cost) & (win < 253)
        win[esc] = int(path_cost.lethal_cost) - 1
    code = code2d.ravel()
    lut = cost_lut(path_cost)
    ld = path_cost.lambda_d * r
    df = np.empty(code.shape[0])
    pf = np.empty(code.shape[0], dtype=np.int32)
    s = (si + 1) * Wp + sj + 1
    lw = bool(path_cost.length_weighted)
    if method == "buckets":
        n = dijkstra.sweep_buckets(code, Wp, lut, ld, lw, s, g, df, pf, targets)
    else:
        n = dijkstra.sweep_heap(code, Wp, lut, ld, lw, s, g, method == "astar", df, pf)
    J = df.reshape(H + 2, Wp)[1:-1, 1:-1]
    return CostToGo(J=J, start_ij=(si, sj), settled=int(n), _parent=pf, _Wp=Wp)
