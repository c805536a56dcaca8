"""The project's Go2 model and scene: mass/CoM against the reference figures, standing on the Moon."""
import mujoco
import numpy as np
import pytest

from scout_env.scene import asset_path, build_model, resolve_gravity
from scout_env.terrain import TerrainConfig, generate_terrain

REF_MASS = 15.2064                          # kg, the reference Go2 (menagerie-derived figures, assets/go2.xml)
REF_COM_HOME = np.array([-0.00217, 0.0, 0.2486])


def test_mass_and_home_com_within_one_percent():
    m = mujoco.MjModel.from_xml_path(str(asset_path("go2.xml")))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    assert abs(m.body_subtreemass[1] - REF_MASS) / REF_MASS < 0.01
    assert np.linalg.norm(d.subtree_com[1] - REF_COM_HOME) < 0.01 * np.linalg.norm(REF_COM_HOME)


def test_collision_set_is_mjx_compatible():
    m = build_model(generate_terrain(1, TerrainConfig(size=8.0, resolution=0.05)))
    colliding = (m.geom_contype | m.geom_conaffinity) > 0
    allowed = {mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_BOX,
               mujoco.mjtGeom.mjGEOM_HFIELD}
    assert {int(t) for t in m.geom_type[colliding]} <= {int(t) for t in allowed}
    assert np.all(m.geom_margin[colliding] == 0)
    names = {m.geom(i).name for i in np.flatnonzero(colliding)}
    assert {"trunk", "FL_thigh", "RR_calf", "FL_foot"} <= names   # trunk and thigh contact are detected


def test_gravity_selection_and_errors():
    assert build_model(None, "moon").opt.gravity[2] == pytest.approx(-1.62)
    assert build_model(None, "earth").opt.gravity[2] == pytest.approx(-9.81)
    with pytest.raises(ValueError, match="mars"):
        resolve_gravity("mars")
    with pytest.raises(ValueError, match="-1"):
        resolve_gravity(-1.0)


def test_hfield_matches_dem():
    """Rays straight down through the MuJoCo hfield hit the DEM height."""
    t = generate_terrain(3, TerrainConfig(size=10.0, resolution=0.05))
    m = build_model(t)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(0)
    xy = rng.uniform(-4.5, 4.5, size=(200, 2))
    gid = np.zeros(1, np.int32)
    z_hit = []
    for x, y in xy:
        dist = mujoco.mj_ray(m, d, np.array([x, y, 20.0]), np.array([0, 0, -1.0]),
                             np.array([1, 0, 0, 0, 0, 0], np.uint8), 1, -1, gid)
        z_hit.append(20.0 - dist)
    err = np.abs(np.array(z_hit) - t.height_at(xy[:, 0], xy[:, 1]))
    assert np.median(err) < 2e-3 and err.max() < 0.03   # triangles vs bilinear inside a cell
