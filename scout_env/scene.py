"""MuJoCo scene assembly: the project's Go2 (assets/go2.xml) on a lunar heightfield.

One job: turn a `Terrain` (procedural DEM) and a gravity into an `mujoco.MjModel`. The DEM is
mapped sample-for-sample onto a MuJoCo hfield, so `terrain.height_at(x, y)` and the physics
surface agree (up to MuJoCo's triangle vs our bilinear interpolation inside a cell).
"""
from __future__ import annotations

import numbers
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

if TYPE_CHECKING:  # terrain imports numpy only; keep scene import light
    from scout_env.terrain import Terrain

GRAVITY = {"moon": 1.62, "earth": 9.81}  # m/s^2; the paper's g_moon ~ 1.62 (III-A)
HFIELD_BASE_THICKNESS = 0.5  # m of solid below the lowest sample; keeps deep contacts inside the box
# A regolith patch is a copy of the DEM crop this much above it: the feet touch the patch, not the
# terrain under it (a foot's lunar stance penetration is < 1 mm); 5 mm is far below the depth noise.
PATCH_LIFT = 0.005
PATCH_SINK = 0.05  # m: crop samples outside the disc go this far below the terrain, out of reach
# Patch geoms outrank the feet (priority 1 in assets/go2.xml), so a foot-patch contact takes the patch's
# friction; MuJoCo's default (the larger of the two) would keep the foot's 0.8.
PATCH_PRIORITY = 2


def data_dir(folder: str, probe: str) -> Path:
    """The repository's top-level `folder` (a checkout or an editable install) if it holds `probe`, else the
    wheel's copy of it inside the package (pyproject.toml maps assets/ and policies/ to scout_env/<folder>)."""
    package = Path(__file__).resolve().parent
    repo = package.parent / folder
    return repo if (repo / probe).is_file() else package / folder


def asset_path(name: str = "go2.xml") -> Path:
    """Path of a file in the repository's `assets/` folder, else in the wheel's scout_env/assets."""
    path = data_dir("assets", name) / name
    if not path.is_file():
        package = Path(__file__).resolve().parent
        raise FileNotFoundError(f"asset {name!r} not found in {package.parent / 'assets'} or {package / 'assets'}")
    return path


def resolve_gravity(gravity: str | float) -> float:
    """'moon' | 'earth' | a positive number in m/s^2 -> magnitude in m/s^2."""
    if isinstance(gravity, str):
        if gravity not in GRAVITY:
            raise ValueError(f"gravity={gravity!r}: expected one of {sorted(GRAVITY)} or a positive number")
        return GRAVITY[gravity]
    if not isinstance(gravity, numbers.Real) or isinstance(gravity, bool):
        raise ValueError(f"gravity={gravity!r}: expected one of {sorted(GRAVITY)} or a positive number in m/s^2")
    g = float(gravity)
    if not np.isfinite(g) or g <= 0:
        raise ValueError(f"gravity={gravity!r}: must be a finite positive magnitude in m/s^2")
    return g


def build_spec(terrain: "Terrain | None" = None, gravity: str | float = "moon",
               friction: float = 0.8, robot_xml: Path | None = None, regolith_patches=()) -> mujoco.MjSpec:
    """Go2 + terrain hfield (or a flat plane if `terrain` is None) + gravity, as an editable MjSpec.

    `regolith_patches`: `scout_env.terrain.RegolithPatch` discs of low friction on the hfield (one geom each),
    e.g. `scout_env.terrain.regolith_patches(terrain, RegolithConfig())`.
    """
    from scout_env.terrain.regolith import RegolithPatch

    regolith_patches = tuple(regolith_patches) if isinstance(regolith_patches, (tuple, list)) else (regolith_patches,)
    for patch in regolith_patches:
        if not isinstance(patch, RegolithPatch):
            raise TypeError(f"regolith_patches holds {patch!r}: expected RegolithPatch discs, e.g. from "
                            "scout_env.terrain.regolith_patches(terrain, RegolithConfig())")
    if terrain is None and regolith_patches:
        raise ValueError(f"{len(regolith_patches)} regolith patches need a terrain hfield (terrain=None is the flat plane)")
    spec = mujoco.MjSpec.from_file(str(robot_xml or asset_path("go2.xml")))
    # the grip on ordinary ground: the feet outrank the ground geom, so their mu holds there
    feet_mu = max((float(g.friction[0]) for g in spec.geoms if g.priority > 0), default=float(friction))
    for patch in regolith_patches:
        if patch.friction > feet_mu:
            raise ValueError(f"regolith patch {patch}: friction {patch.friction} above the feet's {feet_mu:g} on "
                             f"ordinary ground (patches model loose regolith, no grippier than that)")
    spec.option.gravity = [0.0, 0.0, -resolve_gravity(gravity)]
    world = spec.worldbody
    ground = dict(contype=1, conaffinity=0, condim=3, friction=[friction, 0.02, 0.01],
                  rgba=[0.55, 0.54, 0.52, 1.0])
    if terrain is None:
        world.add_geom(name="terrain", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[50, 50, 0.1], **ground)
    else:
        h = np.asarray(terrain.heights, dtype=np.float64)
        nrow, ncol = h.shape
        hmin, hmax = float(h.min()), float(h.max())
        span = max(hmax - hmin, 1e-6)
        xmin, xmax, ymin, ymax = terrain.extent
        spec.add_hfield(name="terrain", nrow=nrow, ncol=ncol,
                        size=[(xmax - xmin) / 2, (ymax - ymin) / 2, span, HFIELD_BASE_THICKNESS],
                        userdata=((h - hmin) / span).ravel().tolist())
        world.add_geom(name="terrain", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain",
                       pos=[(xmin + xmax) / 2, (ymin + ymax) / 2, hmin], **ground)
        for k, patch in enumerate(regolith_patches):
            _add_patch(spec, terrain, patch, f"regolith_{k}", ground)
    world.add_light(name="sun", pos=[0, 0, 30], dir=[0.3, 0.2, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    return spec


def _add_patch(spec, terrain, patch, name: str, ground: dict) -> None:
    """One disc as an hfield geom over the DEM crop that holds it (samples outside the disc sunk)."""
    res, (x0, y0) = terrain.resolution, terrain.origin
    n_rows, n_cols = terrain.heights.shape
    c0, c1 = int(np.floor((patch.x - patch.radius - x0) / res)), int(np.ceil((patch.x + patch.radius - x0) / res))
    r0, r1 = int(np.floor((patch.y - patch.radius - y0) / res)), int(np.ceil((patch.y + patch.radius - y0) / res))
    if c0 < 0 or r0 < 0 or c1 >= n_cols or r1 >= n_rows:
        raise ValueError(f"regolith patch {patch} reaches outside the terrain extent {terrain.extent}")
    h = np.asarray(terrain.heights[r0:r1 + 1, c0:c1 + 1], dtype=np.float64)
    xs, ys = x0 + res * np.arange(c0, c1 + 1), y0 + res * np.arange(r0, r1 + 1)
    inside = (xs[None, :] - patch.x) ** 2 + (ys[:, None] - patch.y) ** 2 <= patch.radius ** 2
    if not inside.any():
        raise ValueError(f"regolith patch {patch}: no DEM sample inside it (radius below the {res:g} m grid)")
    h = np.where(inside, h + PATCH_LIFT, h - PATCH_SINK)
    lo, span = float(h.min()), max(float(h.max() - h.min()), 1e-6)
    spec.add_hfield(name=name, nrow=h.shape[0], ncol=h.shape[1],
                    size=[(c1 - c0) * res / 2, (r1 - r0) * res / 2, span, HFIELD_BASE_THICKNESS],
                    userdata=((h - lo) / span).ravel().tolist())
    spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=name,
                            pos=[(xs[0] + xs[-1]) / 2, (ys[0] + ys[-1]) / 2, lo],
                            **{**ground, "friction": [patch.friction, 0.02, 0.01], "rgba": [0.62, 0.58, 0.50, 1.0]},
                            priority=PATCH_PRIORITY)


def build_model(terrain: "Terrain | None" = None, gravity: str | float = "moon", **kw) -> mujoco.MjModel:
    """Compiled MjModel of the scene; see `build_spec`."""
    return build_spec(terrain, gravity, **kw).compile()
