"""Square Region of Interest (paper II-E: 'a previously unknown square terrain area')."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import ROIS

__all__ = ["RegionOfInterest"]


@dataclass(frozen=True)
class RegionOfInterest:
    center_xy: tuple[float, float]
    side: float  # m

    def __post_init__(self):
        c = np.asarray(self.center_xy, dtype=np.float64)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f"RoI center_xy must be a finite (x, y), got {self.center_xy!r}")
        if not np.isfinite(self.side) or self.side <= 0:
            raise ValueError(f"RoI side must be a finite positive length in metres, got {self.side!r} (no area)")
        object.__setattr__(self, "center_xy", (float(c[0]), float(c[1])))
        object.__setattr__(self, "side", float(self.side))

    @classmethod
    def from_bounds(cls, xmin: float, xmax: float, ymin: float, ymax: float, rtol: float = 1e-9) -> "RegionOfInterest":
        """From (xmin, xmax, ymin, ymax); ValueError unless it is a square with area."""
        w, h = xmax - xmin, ymax - ymin
        if not (np.isfinite(w) and np.isfinite(h)) or w <= 0 or h <= 0:
            raise ValueError(f"RoI bounds {(xmin, xmax, ymin, ymax)} have no area (width {w}, height {h})")
        if abs(w - h) > rtol * max(w, h):
            raise ValueError(f"RoI bounds {(xmin, xmax, ymin, ymax)} are not square (width {w} m, height {h} m)")
        return cls(((xmin + xmax) / 2, (ymin + ymax) / 2), w)

    @classmethod
    def paper(cls, name: str, center_xy) -> "RegionOfInterest":
        """The paper's RoI-A/B/C (20, 30, 40 m sides) around center_xy."""
        if name not in ROIS:
            raise ValueError(f"RoI name must be one of {sorted(ROIS)}, got {name!r}")
        return cls(tuple(center_xy), ROIS[name])

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        h = self.side / 2
        return (self.center_xy[0] - h, self.center_xy[0] + h, self.center_xy[1] - h, self.center_xy[1] + h)

    @property
    def area_m2(self) -> float:
        return self.side ** 2

    def contains(self, xy) -> np.ndarray:
        p = np.asarray(xy, dtype=np.float64)
        x0, x1, y0, y1 = self.bounds
        return (p[..., 0] >= x0) & (p[..., 0] < x1) & (p[..., 1] >= y0) & (p[..., 1] < y1)

    def check_inside(self, extent) -> None:
        """ValueError unless the RoI lies inside extent = (xmin, xmax, ymin, ymax)."""
        ex0, ex1, ey0, ey1 = (float(v) for v in extent)
        x0, x1, y0, y1 = self.bounds
        if x0 < ex0 or x1 > ex1 or y0 < ey0 or y1 > ey1:
            cx, cy = self.center_xy
            largest = 2 * min(cx - ex0, ex1 - cx, cy - ey0, ey1 - cy)
            fits = f"the largest side that fits around this centre is {largest:g} m" if largest > 0 else \
                "the centre itself is outside it"
            raise ValueError(f"RoI bounds {tuple(round(v, 6) for v in self.bounds)} (center {self.center_xy}, side "
                             f"{self.side}) are not inside the terrain extent {(ex0, ex1, ey0, ey1)}; {fits}")

    def mask(self, shape, origin, resolution) -> np.ndarray:
        """Bool (H, W): cells whose centre lies in the RoI. The RoI must lie inside the map."""
        H, W = shape
        r = float(resolution)
        ox, oy = float(origin[0]), float(origin[1])
        self.check_inside((ox, ox + W * r, oy, oy + H * r))
        xs = ox + (np.arange(W) + 0.5) * r
        ys = oy + (np.arange(H) + 0.5) * r
        x0, x1, y0, y1 = self.bounds
        return ((ys >= y0) & (ys < y1))[:, None] & ((xs >= x0) & (xs < x1))[None, :]
