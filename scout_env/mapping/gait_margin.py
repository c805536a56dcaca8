"""The stability margin a policy keeps on flat ground, per commanded motion: a gait reference for eq. 8's gamma_bar.

Eq. 8 leaves the normalisation of gamma_bar (the stability margin of the eq. 7 GIA) open. With one fixed
`margin_ref`, the learned trot's own motion sets gamma_bar: on flat lunar ground the shipped policy
keeps a median margin of 0.142 m standing, 0.124 m walking 0.3 m/s, 0.045 m at 0.6 m/s and 0.031 m
turning in place at 1 rad/s (policies/go2_moon_gait_margin.json), so the map marks where the scout
turned, not what it walked on.
`GaitMarginReference` holds that flat-ground margin on a grid of commands (vx, |vy|, |wz|), measured
by `python -m eval.gait_margin`, so gamma_bar = clip(margin / margin_ref(command), 0, 1) is 1 for
the gait's nominal margin and falls where the terrain takes margin away.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

AXES = ("vx", "vy_abs", "wz_abs")


@dataclass(frozen=True)
class GaitMarginReference:
    """Median flat-ground stability margin (m) of one policy on a (vx, |vy|, |wz|) grid of commands.

    `margin[i][j][k]` belongs to (vx[i], vy_abs[j], wz_abs[k]); between grid points it is
    interpolated trilinearly, beyond the grid the nearest edge holds. `floor_m` bounds the reference
    from below so a gait with almost no margin (a fast pivot) does not turn noise into gamma_bar 1.
    """

    vx: tuple[float, ...]
    vy_abs: tuple[float, ...]
    wz_abs: tuple[float, ...]
    margin: tuple[tuple[tuple[float, ...], ...], ...]
    # 0.02 m ~ the foot radius (0.022 m): below it the GIA point's place inside the polygon is
    # within the contact-point uncertainty
    floor_m: float = 0.02
    source: str = ""  # what measured it (policy, command, code), for the record

    def __post_init__(self):
        for name in AXES:
            g = np.asarray(getattr(self, name), dtype=np.float64)
            if g.ndim != 1 or len(g) < 1 or not np.isfinite(g).all() or np.any(np.diff(g) <= 0):
                raise ValueError(f"GaitMarginReference.{name}={getattr(self, name)!r}: must be a non-empty, finite, "
                                 f"strictly increasing sequence")
        for name in ("vy_abs", "wz_abs"):
            if getattr(self, name)[0] < 0:
                raise ValueError(f"GaitMarginReference.{name}={getattr(self, name)!r}: magnitudes must be >= 0")
        shape = (len(self.vx), len(self.vy_abs), len(self.wz_abs))
        m = np.asarray(self.margin, dtype=np.float64)
        if m.shape != shape:
            raise ValueError(f"GaitMarginReference.margin has shape {m.shape}; the grid (vx, vy_abs, wz_abs) "
                             f"needs {shape}")
        if not np.isfinite(m).all():
            raise ValueError("GaitMarginReference.margin must be finite everywhere (a command whose flat-ground "
                             "margin could not be measured must be left off the grid)")
        if not (math.isfinite(self.floor_m) and self.floor_m > 0):
            raise ValueError(f"GaitMarginReference.floor_m={self.floor_m!r}: must be > 0 m")
        object.__setattr__(self, "_grid", tuple(np.asarray(getattr(self, n), dtype=np.float64) for n in AXES))
        object.__setattr__(self, "_table", m)

    def __call__(self, command) -> float:
        """margin_ref (m) for a command (vx, vy, wz): trilinear in (vx, |vy|, |wz|), at least floor_m."""
        c = np.asarray(command, dtype=np.float64).reshape(-1)
        if c.shape != (3,) or not np.isfinite(c).all():
            raise ValueError(f"command {command!r}: expected 3 finite values (vx, vy, wz)")
        return max(self.floor_m, float(trilinear(self._table, self._grid, (c[0], abs(c[1]), abs(c[2])))))

    def to_dict(self) -> dict:
        return {"vx": list(self.vx), "vy_abs": list(self.vy_abs), "wz_abs": list(self.wz_abs),
                "margin_m": [[list(r) for r in p] for p in self.margin], "floor_m": self.floor_m, "source": self.source}

    @classmethod
    def from_dict(cls, d: dict) -> "GaitMarginReference":
        missing = [k for k in ("vx", "vy_abs", "wz_abs", "margin_m") if k not in d]
        if missing:
            raise ValueError(f"gait margin table lacks {missing}")
        return cls(vx=tuple(d["vx"]), vy_abs=tuple(d["vy_abs"]), wz_abs=tuple(d["wz_abs"]),
                   margin=tuple(tuple(tuple(float(v) for v in r) for r in p) for p in d["margin_m"]),
                   floor_m=float(d.get("floor_m", cls.floor_m)), source=str(d.get("source", "")))

    @classmethod
    def load(cls, path) -> "GaitMarginReference":
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"gait margin table {path} not found; `python -m eval.gait_margin --policy "
                                    f"<policy> --out {path}` measures it")
        return cls.from_dict(json.loads(path.read_text()))


def trilinear(table: np.ndarray, grid: tuple, point) -> float:
    """Trilinear interpolation of a (n0, n1, n2) table on three increasing axes; clamped at the edges.

    Hand-written because it runs once per 50 Hz control step: 18 us per call here against 142 us for
    scipy's RegularGridInterpolator, which gives the same value (the 6 x 3 x 3 moon table, one core)."""
    idx, frac = [], []
    for g, x in zip(grid, point):
        if len(g) == 1:
            idx.append(0)
            frac.append(0.0)
            continue
        x = min(max(float(x), g[0]), g[-1])
        i = min(int(np.searchsorted(g, x, side="right")) - 1, len(g) - 2)
        idx.append(i)
        frac.append((x - g[i]) / (g[i + 1] - g[i]))
    out = 0.0
    for corner in range(8):
        w, ix = 1.0, []
        for axis in range(3):
            hi = (corner >> axis) & 1
            if len(grid[axis]) == 1:
                if hi:
                    w = 0.0
                ix.append(0)
                continue
            w *= frac[axis] if hi else 1.0 - frac[axis]
            ix.append(idx[axis] + hi)
        if w:
            out += w * table[ix[0], ix[1], ix[2]]
    return out


def table_path_for(policy_path) -> Path:
    """Where a policy's gait margin table lives: beside it, '<stem>_gait_margin.json'."""
    p = Path(policy_path)
    return p.with_name(p.stem + "_gait_margin.json")
