"""Loose-regolith patches: placement, the scene geoms, and Coulomb sliding against the analytic case."""
import mujoco
import numpy as np
import pytest

from scout_env.scene import PATCH_LIFT, build_spec
from scout_env.terrain import (RegolithConfig, RegolithPatch, flat_terrain, generate_terrain, on_regolith,
                               regolith_patches)
from scout_env.terrain.regolith import FOOT_FRICTION

G_MOON = 1.62


def _slide_distance(patches, v0=1.0, xy=(5.0, 5.0), seconds=6.0) -> float:
    """A foot-like sphere (friction 0.8, priority 1 like the Go2's feet) on x/y/z slide joints, so that it
    slides instead of rolling, pushed at v0 over a flat DEM: horizontal distance to rest."""
    r = 0.03
    spec = build_spec(flat_terrain(size=16.0, resolution=0.05), gravity=G_MOON, regolith_patches=patches)
    body = spec.worldbody.add_body(name="puck", pos=[xy[0], xy[1], r + PATCH_LIFT + 0.001])
    for axis in ([1, 0, 0], [0, 1, 0], [0, 0, 1]):
        body.add_joint(type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis)
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0], mass=1.0, friction=[0.8, 0.02, 0.01],
                  priority=1)
    m = spec.compile()
    d = mujoco.MjData(m)
    jnt = m.body("puck").jntadr[0]
    qadr, vadr = m.jnt_qposadr[jnt], m.jnt_dofadr[jnt]
    for _ in range(100):  # settle on the ground first
        mujoco.mj_step(m, d)
    d.qvel[vadr] = v0
    x0 = d.qpos[qadr]
    for _ in range(int(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
    assert abs(d.qvel[vadr]) < 1e-3, "the puck is still sliding"
    return float(d.qpos[qadr] - x0)


def test_a_foot_slides_the_coulomb_distance_on_and_off_a_patch():
    # v0^2 / (2 mu g): the patch's mu inside it (it outranks the foot), the larger of foot and ground outside
    patch = RegolithPatch(x=5.5, y=5.0, radius=2.5, friction=0.2)
    on = _slide_distance([patch])
    off = _slide_distance([])
    assert on == pytest.approx(1.0 / (2 * 0.2 * G_MOON), rel=0.05)
    assert off == pytest.approx(1.0 / (2 * 0.8 * G_MOON), rel=0.05)


def test_patches_are_seeded_inside_the_terrain_and_leave_the_dem_alone():
    t = generate_terrain(3)
    cfg = RegolithConfig()
    a, b = regolith_patches(t, cfg), regolith_patches(t, cfg)
    assert a == b and len(a) == cfg.count
    assert regolith_patches(t, cfg, seed=4) != a
    xmin, xmax, ymin, ymax = t.extent
    for p in a:
        assert xmin < p.x - p.radius and p.x + p.radius < xmax and ymin < p.y - p.radius and p.y + p.radius < ymax
        assert abs(p.x) <= cfg.half_extent and abs(p.y) <= cfg.half_extent
        assert cfg.radius_range[0] <= p.radius <= cfg.radius_range[1] and p.friction == cfg.friction
    assert np.array_equal(generate_terrain(3).heights, t.heights)
    # covered share of the placement square ~ area_fraction (overlaps make it a little less)
    g = np.linspace(-cfg.half_extent, cfg.half_extent, 400)
    share = on_regolith(a, *np.meshgrid(g, g)).mean()
    assert 0.5 * cfg.area_fraction < share <= 1.05 * cfg.area_fraction


def test_patch_geoms_lie_on_the_dem_and_outrank_the_feet():
    t = generate_terrain(0)
    patches = regolith_patches(t, RegolithConfig(area_fraction=0.02))
    m = build_spec(t, regolith_patches=patches).compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)  # geom poses for mj_ray
    foot_priority = max(m.geom_priority[m.geom(f"{leg}_foot").id] for leg in ("FL", "FR", "RL", "RR"))
    for k, p in enumerate(patches):
        g = m.geom(f"regolith_{k}")
        assert m.geom_priority[g.id] > foot_priority and m.geom_friction[g.id, 0] == p.friction
        # rays straight down: inside the disc (centre and 0.7 r in 8 directions) they hit the patch PATCH_LIFT
        # above the DEM; just outside it they hit the terrain itself
        for rr, expect in ((0.0, g.id), (0.7, g.id), (1.05, m.geom("terrain").id)):
            for a in np.linspace(0, 2 * np.pi, 8, endpoint=False) if rr else [0.0]:
                x, y = p.x + rr * p.radius * np.cos(a), p.y + rr * p.radius * np.sin(a)
                geomid = np.zeros(1, np.int32)
                top = 50.0
                dist = mujoco.mj_ray(m, d, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid)
                assert geomid[0] == expect, (k, rr, a)
                ground = float(t.height_at(np.array([x]), np.array([y]))[0])
                assert top - dist == pytest.approx(ground + (PATCH_LIFT if expect == g.id else 0.0), abs=0.003)


def test_on_regolith_is_the_union_of_discs():
    p = (RegolithPatch(0.0, 0.0, 1.0, 0.2), RegolithPatch(3.0, 0.0, 0.5, 0.2))
    got = on_regolith(p, np.array([0.0, 0.99, 1.01, 2.6, 3.4, 3.6]), np.zeros(6))
    assert got.tolist() == [True, True, False, True, True, False]
    assert on_regolith((), np.zeros(3), np.zeros(3)).tolist() == [False] * 3


@pytest.mark.parametrize("kw, match", [
    ({"area_fraction": 0.0}, "area_fraction"), ({"area_fraction": 1.5}, "area_fraction"),
    ({"friction": float("nan")}, "friction"), ({"friction": 0.81}, r"friction=0.81: must be in \(0, 0.8\]"),
    ({"radius_range": (2.0, 1.0)}, "radius_range"),
    ({"half_extent": -1.0}, "half_extent"), ({"seed_offset": 1.5}, "seed_offset"),
])
def test_regolith_config_names_the_bad_field(kw, match):
    with pytest.raises(ValueError, match=match):
        RegolithConfig(**kw)


@pytest.mark.parametrize("kw, match", [({"radius": -1.0}, "radius"), ({"friction": 0.0}, "friction"),
                                       ({"friction": float("nan")}, "friction"), ({"x": float("inf")}, "x")])
def test_regolith_patch_names_the_bad_field(kw, match):
    with pytest.raises(ValueError, match=match):
        RegolithPatch(**{"x": 0.0, "y": 0.0, "radius": 1.0, "friction": 0.2, **kw})


def test_radius_range_is_a_pair_kept_as_a_tuple():
    assert RegolithConfig(radius_range=[1.0, 2.0]).radius_range == (1.0, 2.0)
    hash(RegolithConfig(radius_range=[1.0, 2.0]))
    with pytest.raises(ValueError, match="radius_range"):
        RegolithConfig(radius_range=(1.0, 2.0, 3.0))


def test_scene_rejects_patches_it_cannot_hold():
    with pytest.raises(TypeError, match="regolith_patches\\(terrain, RegolithConfig"):
        build_spec(flat_terrain(size=8.0), regolith_patches=RegolithConfig())
    with pytest.raises(ValueError, match="no DEM sample inside"):
        build_spec(flat_terrain(size=8.0, resolution=0.1), regolith_patches=[RegolithPatch(0.05, 0.05, 0.03, 0.2)])
    with pytest.raises(ValueError, match="terrain hfield"):
        build_spec(None, regolith_patches=[RegolithPatch(0.0, 0.0, 1.0, 0.2)])
    t = flat_terrain(size=8.0, resolution=0.05)
    with pytest.raises(ValueError, match="outside the terrain extent"):
        build_spec(t, regolith_patches=[RegolithPatch(3.5, 0.0, 1.0, 0.2)])
    with pytest.raises(ValueError, match="does not fit"):
        regolith_patches(t, RegolithConfig(radius_range=(5.0, 6.0)))
    with pytest.raises(ValueError, match="friction 0.9 above the feet's 0.8 on ordinary ground"):
        build_spec(t, regolith_patches=[RegolithPatch(0.0, 0.0, 1.0, 0.9)])
    build_spec(t, regolith_patches=[RegolithPatch(0.0, 0.0, 1.0, 0.8)])  # the feet's own mu: the control
    # RegolithConfig's bound is the asset's foot friction, written as a constant: the two must agree
    feet = {float(g.friction[0]) for g in build_spec(t).geoms if g.priority > 0}
    assert feet == {FOOT_FRICTION}


def test_mission_reports_the_path_on_patches_and_the_layers_inside_them():
    from scout_env.envs.explore import ExploreConfig
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mission import MissionConfig, run_mission
    from scout_env.terrain import TerrainConfig

    base = KinematicScoutTestDouble(generate_terrain(2, TerrainConfig(size=30.0)))
    base.regolith_patches = (RegolithPatch(2.0, -1.5, 4.0, 0.2),)  # off-centre: an x/y swap would show  # the double ignores friction; the bookkeeping is tested
    res = run_mission(MissionConfig(roi="A", seed=2, explore=ExploreConfig(roi_center=(0.0, 0.0))),
                      progress=False, base_env=base)
    s = res.summary
    assert s["regolith_patches"] == [[2.0, -1.5, 4.0, 0.2]]
    assert s["regolith_area_m2"] == pytest.approx(np.pi * 16.0)
    assert 0 < s["explore_regolith_distance_m"] < s["distance_m"]
    assert 0 <= s["renav_regolith_distance_m"] <= s["renav_distance_m"]
    # the double has no legs: no proprioceptive cell, so the layer means are NaN rather than made up
    assert s["regolith_walked_cells_on"] == 0 and np.isnan(s["regolith_t_p_on"]) and np.isnan(s["regolith_slip_off"])
    # without patches none of these keys appear
    plain = run_mission(MissionConfig(roi="A", seed=2, explore=ExploreConfig(roi_center=(0.0, 0.0)), renavigate=False),
                        progress=False, base_env=KinematicScoutTestDouble(generate_terrain(2, TerrainConfig(size=30.0))))
    assert not any(k.startswith("regolith") for k in plain.summary)


def test_mission_config_regolith_must_be_a_config():
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mission import MissionConfig, run_mission
    from scout_env.terrain import TerrainConfig

    with pytest.raises(ValueError, match="RegolithConfig"):
        MissionConfig(regolith=True)
    with pytest.raises(ValueError, match="base env with its patches"):
        run_mission(MissionConfig(regolith=RegolithConfig()), progress=False,
                    base_env=KinematicScoutTestDouble(generate_terrain(2, TerrainConfig(size=30.0))))


def test_locomotion_env_builds_its_patches():
    from scout_env.envs.locomotion import ScoutLocomotionEnv

    t = generate_terrain(0)
    patches = regolith_patches(t, RegolithConfig(area_fraction=0.01))
    env = ScoutLocomotionEnv(terrain=t, regolith_patches=patches, controller="stance")
    assert env.regolith_patches == patches
    assert [env.model.geom(f"regolith_{k}").friction[0] for k in range(len(patches))] == [p.friction for p in patches]


def test_regolith_summary_means_the_layers_over_walked_cells_inside_and_outside():
    from scout_env.mission import _Recorder, regolith_summary

    xc = yc = np.arange(10) + 0.5  # 10 x 10 cells of 1 m from the origin
    patch = RegolithPatch(2.5, 5.5, 1.2, 0.2)  # covers cells (5, 1..3) of row 5 and (4, 2), (6, 2)
    t_p = np.full((10, 10), np.nan)
    t_p[5, :] = 0.8  # the scout walked along row 5
    t_p[5, 1:4] = 0.5  # slower and slipping on the patch
    slip = np.where(np.isfinite(t_p), 0.0, np.nan)
    slip[5, 1:4] = 0.3
    layers = {"traversability_proprio": t_p, "slip": slip, "traversability_combined": np.where(np.isfinite(t_p), 0.9, 0.95)}
    rec = _Recorder(regolith_patches=(patch,))
    out = regolith_summary((patch,), layers, xc, yc, rec)
    assert out["regolith_walked_cells_on"] == 3
    assert out["regolith_t_p_on"] == pytest.approx(0.5) and out["regolith_t_p_off"] == pytest.approx(0.8)
    assert out["regolith_slip_on"] == pytest.approx(0.3) and out["regolith_slip_off"] == 0.0
    assert out["regolith_t_c_on"] == pytest.approx(0.9)


def test_explore_cli_and_sweep_variants_ask_for_patches(tmp_path):
    from eval import explore, sweep
    from scout_env.mission import MissionConfig

    args = explore.build_parser().parse_args(["--roi", "A", "--seed", "1", "--out", str(tmp_path), "--regolith"])
    kw = explore.mission_kwargs(args)
    assert kw["regolith"] == RegolithConfig() and MissionConfig(**kw).regolith == RegolithConfig()
    plain = explore.mission_kwargs(explore.build_parser().parse_args(["--roi", "A", "--seed", "1", "--out", "x"]))
    assert "regolith" not in plain
    low = explore.mission_kwargs(explore.build_parser().parse_args(
        ["--roi", "A", "--seed", "1", "--out", "x", "--regolith", "--regolith-friction", "0.1"]))
    assert low["regolith"].friction == 0.1
    with pytest.raises(ValueError, match="needs --regolith"):
        explore.mission_kwargs(explore.build_parser().parse_args(
            ["--roi", "A", "--seed", "1", "--out", "x", "--regolith-friction", "0.1"]))
    a = sweep.variant_kwargs("regolith", {"renav_cost": "combined"})
    b = sweep.variant_kwargs("regolith_geometric", {"renav_cost": "combined"})
    assert a["regolith"] == b["regolith"] == RegolithConfig()
    assert (a["renav_cost"], b["renav_cost"]) == ("combined", "geometric")


def test_report_section_e_pairs_the_regolith_variants_and_a_resumed_sweep_matches(tmp_path):
    from eval.outputs import write_outputs
    from eval.report import write_report
    from eval.sweep import Episode, finished, variant_kwargs
    from test_eval_helpers import make_result
    from scout_env.mission import MissionConfig

    for variant, renav_cost in (("regolith", "combined"), ("regolith_geometric", "geometric")):
        for seed in (0, 1, 2):
            r = make_result(MissionConfig(roi="A", seed=seed, renav_cost=renav_cost))
            r.summary.update(renav_regolith_distance_m=3.0 + seed + (variant == "regolith"), regolith_walked_cells_on=50,
                             **{f"regolith_{k}_{w}": v for k, on, off in (("slip", 0.05, 0.0), ("t_p", 0.7, 0.72),
                                                                          ("t_c", 0.9, 0.88))
                                for w, v in (("on", on + 0.01 * seed), ("off", off))})
            write_outputs(r, tmp_path / variant / "A" / f"seed{seed}")
    md = write_report(tmp_path)["md"].read_text()
    section = md[md.index("### (e) Loose-regolith"):]
    assert "| renav_regolith_distance_m, RoI-A | 3 |" in section
    assert "What the map learnt of the patches" in section and "| slip ratio: walked cells on vs off patches | 3 |" in section
    # a resumed sweep recognises an episode stored with a RegolithConfig in its JSON config
    kw = {**variant_kwargs("regolith", {}), "roi": "A", "seed": 0}
    ep = Episode("regolith", "A", 0, kw, tmp_path / "resumed")
    write_outputs(make_result(MissionConfig(**kw)), ep.out_dir)
    assert finished(ep)
    # ... and refuses one that ran with other fusion settings, though the request leaves them at their defaults
    from eval.sweep import _fusion_explore_config
    other = Episode("regolith", "A", 0, {**kw, "explore": _fusion_explore_config((1.0, 0.0), 0.95)}, tmp_path / "other")
    write_outputs(make_result(MissionConfig(**other.kwargs)), other.out_dir)
    with pytest.raises(ValueError, match="explore.mapping.proprio.w_s"):
        finished(Episode("regolith", "A", 0, kw, other.out_dir))


def test_sweep_regolith_options_reach_the_config_and_bad_ones_are_named(capsys):
    from eval import sweep

    cfg = sweep.SweepConfig(regolith_friction=0.1, regolith_area_fraction=0.3)
    rc = sweep.variant_kwargs("regolith", {}, cfg)["regolith"]
    assert (rc.friction, rc.area_fraction) == (0.1, 0.3)
    for argv, msg in ((["--regolith-friction", "0"], "'0' must be > 0.0"), (["--regolith-fraction", "2"], "'2' must be <= 1.0")):
        with pytest.raises(SystemExit):
            sweep.build_parser().parse_args(["--out", "x", *argv])
        assert msg in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sweep.main(["--out", "x", "--rois", "A", "--seeds", "1", "--regolith-friction", "0.1", "--list"])
    assert "--regolith-friction applies only to the regolith variants" in capsys.readouterr().err


def test_sweep_fusion_options_set_eq8_weights_and_t_p0():
    from eval import sweep

    e = sweep._fusion_explore_config((1.0, 0.0), 0.95)
    assert (e.mapping.proprio.w_s, e.mapping.proprio.w_g, e.mapping.fusion.t_p0) == (1.0, 0.0, 0.95)
    d = sweep._fusion_explore_config(None, None)
    from scout_env.envs.explore import ExploreConfig
    assert d == ExploreConfig()
    with pytest.raises(ValueError, match="w_s \\+ w_g = 1"):
        sweep._fusion_explore_config((0.7, 0.7), None)


def test_explore_env_builds_its_base_with_patches():
    import gymnasium as gym
    import scout_env  # noqa: F401  (registers the envs)
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.envs.explore import ScoutExploreEnv

    t = generate_terrain(0)
    patches = regolith_patches(t, RegolithConfig(area_fraction=0.01))
    env = gym.make("scout_env/ScoutExplore-v0", terrain=t, regolith_patches=patches, controller="stance")
    assert env.unwrapped.base.regolith_patches == patches
    with pytest.raises(ValueError, match="base env with its patches"):
        ScoutExploreEnv(base_env=KinematicScoutTestDouble(t), regolith_patches=patches)
