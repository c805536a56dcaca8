"""The optional height-scan observation: analytic ground, numpy == jax, widening a checkpoint, the CPU runner."""
import dataclasses

import numpy as np
import pytest
import torch

from scout_env.locomotion import spec
from scout_env.locomotion.policy import POLICY_DIR, PolicyController, PolicySizeError, check_sizes, load_policy
from train import task
from train.config import EnvConfig, RandomizationConfig
from train.widen import input_size, widen_checkpoint

RUN4 = POLICY_DIR / "ckpt" / "go2_moon_run4_it2357.pt"
N_SCAN = spec.HEIGHT_SCAN_DIM


def _qpos(x=0.0, y=0.0, z=0.27, yaw=0.0):
    q = np.zeros(19)
    q[:3] = x, y, z
    q[3:7] = np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)
    q[7:] = spec.DEFAULT_POSE
    return q


def test_grid_is_ten_by_seven_points_a_decimetre_apart_around_the_base():
    assert (len(spec.HEIGHT_SCAN_X), len(spec.HEIGHT_SCAN_Y), N_SCAN) == (10, 7, 70)
    assert spec.obs_dim(True) == spec.OBS_DIM + 70 and spec.obs_dim(False) == spec.OBS_DIM
    assert spec.obs_layout(True)["height_scan"] == (spec.OBS_DIM, spec.OBS_DIM + 70)
    x, y = spec.height_scan_points(_qpos(1.0, 2.0))
    assert (x.min(), x.max(), y.min(), y.max()) == pytest.approx((0.7, 1.6, 1.7, 2.3))
    assert np.diff(np.unique(x.round(6))) == pytest.approx(0.1)


def test_flat_ground_reads_the_height_above_the_home_pose_scaled():
    flat = lambda x, y: np.full(np.shape(x), 0.5)
    np.testing.assert_allclose(spec.height_scan(_qpos(z=0.5 + spec.HEIGHT_SCAN_OFFSET), flat), 0.0, atol=1e-6)
    np.testing.assert_allclose(spec.height_scan(_qpos(z=0.5 + spec.HEIGHT_SCAN_OFFSET + 0.1), flat),
                               0.1 * spec.SCALE_HEIGHT_SCAN, rtol=1e-5)
    # a 3 m drop (a crater beyond the grid's reach) is clipped at HEIGHT_SCAN_CLIP, not passed through
    np.testing.assert_allclose(spec.height_scan(_qpos(z=3.5), flat), spec.HEIGHT_SCAN_CLIP * spec.SCALE_HEIGHT_SCAN)


@pytest.mark.parametrize("yaw", [0.0, np.pi / 2, -2.0])
def test_a_plane_tilted_uphill_along_world_x_reads_its_slope_in_the_base_yaw_frame(yaw):
    slope = np.tan(np.radians(15.0))
    plane = lambda x, y: slope * x
    z = 0.27 + 0.05
    scan = spec.height_scan(_qpos(z=z, yaw=yaw), plane).reshape(len(spec.HEIGHT_SCAN_X), len(spec.HEIGHT_SCAN_Y))
    gx, gy = np.meshgrid(spec.HEIGHT_SCAN_X, spec.HEIGHT_SCAN_Y, indexing="ij")
    ground = slope * (np.cos(yaw) * gx - np.sin(yaw) * gy)  # world x of each base-frame grid point
    np.testing.assert_allclose(scan, (z - ground - spec.HEIGHT_SCAN_OFFSET) * spec.SCALE_HEIGHT_SCAN, atol=1e-5)
    if yaw == 0.0:  # heading uphill: the ground rises ahead, so the base stands lower over points further forward
        assert np.all(np.diff(scan, axis=0) < 0) and np.allclose(np.diff(scan, axis=1), 0.0, atol=1e-6)


def test_numpy_and_jax_agree_on_a_batch():
    jnp = pytest.importorskip("jax.numpy")
    rng = np.random.default_rng(3)
    q = np.stack([_qpos(*rng.uniform(-1, 1, 2), 0.3 + rng.uniform(0, 0.2), rng.uniform(-3, 3)) for _ in range(5)])
    bumps = lambda x, y, xp=np: 0.1 * xp.sin(3 * x) * xp.cos(2 * y)
    a = spec.height_scan(q.astype(np.float32), bumps)
    b = spec.height_scan(jnp.asarray(q, dtype=jnp.float32), lambda x, y: bumps(x, y, jnp), jnp)
    assert a.shape == (5, N_SCAN)
    np.testing.assert_allclose(a, np.asarray(b), atol=1e-5)


def test_actor_obs_appends_the_scan_only_when_asked_and_the_noise_vector_covers_it():
    q, qd = _qpos(z=0.4), np.zeros(18)
    ground = lambda x, y: np.zeros(np.shape(x))
    off = task.actor_obs(q, qd, np.zeros(3), np.zeros(12), ground, EnvConfig())
    on = task.actor_obs(q, qd, np.zeros(3), np.zeros(12), ground, dataclasses.replace(EnvConfig(), height_scan=True))
    assert off.shape == (spec.OBS_DIM,) and on.shape == (spec.obs_dim(True),)
    np.testing.assert_array_equal(on[:spec.OBS_DIM], off)
    np.testing.assert_allclose(on[spec.OBS_DIM:], (0.4 - spec.HEIGHT_SCAN_OFFSET) * spec.SCALE_HEIGHT_SCAN, rtol=1e-5)
    rc = dataclasses.replace(RandomizationConfig(), noise_height_scan=0.02)
    v, v0 = task.noise_scale_vector(rc, height_scan=True), task.noise_scale_vector(rc)
    assert v.shape == (spec.obs_dim(True),)
    np.testing.assert_array_equal(v[:spec.OBS_DIM], v0)
    np.testing.assert_allclose(v[spec.OBS_DIM:], 0.02 * spec.SCALE_HEIGHT_SCAN)


def test_check_sizes_accepts_either_observation_and_names_both_otherwise():
    assert check_sizes(spec.OBS_DIM, 12) is False and check_sizes(spec.obs_dim(True), 12) is True
    with pytest.raises(PolicySizeError, match=r"60 observations.*OBS_DIM=48 \(or 118 with the height scan\)"):
        check_sizes(60, 12)


def _adam_state(model, inputs):
    """An Adam state dict after one step on `model`, so its moments are non-zero."""
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    model(inputs).square().sum().backward()
    opt.step()
    return opt.state_dict()


@pytest.mark.skipif(not RUN4.is_file(), reason="no run-4 checkpoint")
def test_a_widened_checkpoint_computes_what_it_did_whatever_the_scan_reads():
    from train.export import actor_from_checkpoint, load_checkpoint
    ckpt = load_checkpoint(RUN4)
    wide = widen_checkpoint(ckpt, spec.obs_dim(True))
    assert input_size(wide["actor_state_dict"]) == spec.obs_dim(True)
    assert input_size(wide["critic_state_dict"]) == input_size(ckpt["critic_state_dict"]) + N_SCAN
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(32, spec.OBS_DIM, generator=g) * 2
    scan = torch.randn(32, N_SCAN, generator=g) * 5  # far outside anything the terrain gives
    old, new = actor_from_checkpoint(ckpt), actor_from_checkpoint(wide)
    with torch.no_grad():
        # float32 sums in another order differ by ~1e-6; a scan that leaked through would move it by order 1
        torch.testing.assert_close(new(torch.cat([obs, scan], 1)), old(obs), rtol=1e-5, atol=1e-5)

    # the critic: its input is [actor obs, privileged]; the scan goes between them, with zero weight
    def first_layer(sd, x):
        norm = (x - sd["obs_normalizer._mean"]) / (sd["obs_normalizer._std"] + 1e-2)
        return norm @ sd["mlp.0.weight"].T + sd["mlp.0.bias"]
    priv = torch.randn(32, input_size(ckpt["critic_state_dict"]) - spec.OBS_DIM, generator=g)
    torch.testing.assert_close(first_layer(wide["critic_state_dict"], torch.cat([obs, scan, priv], 1)),
                               first_layer(ckpt["critic_state_dict"], torch.cat([obs, priv], 1)), rtol=0, atol=1e-4)
    # Adam's moments of the two first-layer weights are widened with zeros; other tensors are untouched
    widened = [v for s in wide["optimizer_state_dict"]["state"].values() for v in s.values()
               if torch.is_tensor(v) and v.ndim == 2 and v.shape[1] in (spec.obs_dim(True), 59 + N_SCAN)]
    assert len(widened) == 4 and all(torch.all(v[:, spec.OBS_DIM:spec.obs_dim(True)] == 0) for v in widened)
    assert widen_checkpoint(ckpt, spec.OBS_DIM) is ckpt
    with pytest.raises(ValueError, match="takes 48 inputs, more than the 40"):
        widen_checkpoint(ckpt, 40)


def test_widening_keeps_an_adam_state_usable():
    """A toy model: the widened optimiser state loads into an optimiser over the widened parameters."""
    from train.widen import widen_model
    lin = torch.nn.Sequential(torch.nn.Linear(4, 3), torch.nn.ELU(), torch.nn.Linear(3, 2))
    state = {f"mlp.{k}": v for k, v in lin.state_dict().items()}
    ckpt = {"actor_state_dict": state, "critic_state_dict": state, "optimizer_state_dict": _adam_state(lin, torch.randn(5, 4))}
    wide = widen_checkpoint(ckpt, 6)
    big = torch.nn.Sequential(torch.nn.Linear(6, 3), torch.nn.ELU(), torch.nn.Linear(3, 2))
    big.load_state_dict({k[4:]: v for k, v in wide["actor_state_dict"].items()})
    opt = torch.optim.Adam(big.parameters(), lr=1e-3)
    opt.load_state_dict(wide["optimizer_state_dict"])
    big(torch.randn(5, 6)).sum().backward()
    opt.step()  # shapes agree, so the step runs
    assert widen_model(state, 2, 1)["mlp.0.weight"].shape == (3, 5)


class _ScanProbe:
    """A stand-in actor that records what it is given and returns zeros (the home pose)."""

    def __init__(self):
        self.seen = []

    def __call__(self, x):
        self.seen.append(x.detach().numpy().copy())
        return torch.zeros(x.shape[0], spec.NUM_ACTIONS)

    def reset(self):  # stateful, so PolicyController keeps it on the torch backend
        pass


def test_a_height_scan_controller_needs_the_ground_and_reads_it():
    import mujoco

    from scout_env.scene import build_model
    m = build_model(None, "moon")
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    probe = _ScanProbe()
    ctrl = PolicyController(probe, backend="torch", height_scan=True)
    ctrl.reset(m, d)
    with pytest.raises(RuntimeError, match="set_ground"):
        ctrl.compute(m, d, np.zeros(3))
    ctrl.set_ground(lambda x, y: np.full(np.shape(x), -0.1))
    ctrl.compute(m, d, np.zeros(3))
    obs = probe.seen[-1].reshape(-1)
    assert obs.shape == (spec.obs_dim(True),)
    np.testing.assert_allclose(obs[spec.OBS_DIM:], (d.qpos[2] + 0.1 - spec.HEIGHT_SCAN_OFFSET) * spec.SCALE_HEIGHT_SCAN,
                               rtol=1e-4)


@pytest.mark.skipif(not RUN4.is_file(), reason="no run-4 checkpoint")
def test_scout_locomotion_runs_a_widened_checkpoint_as_the_original_walks(tmp_path):
    """Zero weights on the scan: the widened policy must walk the same path in full physics, and it gets the
    terrain from the environment (set_ground at reset)."""
    import gymnasium as gym

    import scout_env  # noqa: F401  (registers the environments)
    from train.export import load_checkpoint
    path = tmp_path / "wide.pt"
    torch.save(widen_checkpoint(load_checkpoint(RUN4), spec.obs_dim(True)), path)
    tracks, starts = [], []
    for p in (RUN4, path):
        ctrl = load_policy(p)
        env = gym.make("scout_env/ScoutLocomotion-v0", controller=ctrl, terrain_seed=5)
        env.reset(seed=0)
        starts.append(env.unwrapped.data.qpos[:2].copy())
        for _ in range(40):
            obs, *_ = env.step(np.array([0.5, 0.0, 0.3]))
        tracks.append(env.unwrapped.data.qpos.copy())
        assert ctrl.height_scan == (p == path) and ctrl.ground_at is not None
        env.close()
    assert np.hypot(*(tracks[0][:2] - starts[0])) > 0.2  # it walked (0.8 s at 0.5 m/s)
    np.testing.assert_array_equal(starts[1], starts[0])
    np.testing.assert_allclose(tracks[1], tracks[0], atol=1e-4)


@pytest.mark.skipif(not RUN4.is_file(), reason="no run-4 checkpoint")
def test_export_of_a_height_scan_checkpoint_loads_as_one(tmp_path):
    """The card follows the actor's input size (a widened checkpoint's stored config still says no scan)."""
    from train.export import load_checkpoint, main as export_main, model_card
    ckpt = load_checkpoint(RUN4)
    assert model_card(ckpt)["obs_dim"] == spec.OBS_DIM and model_card(ckpt)["height_scan"] is None
    wide = tmp_path / "wide.pt"
    torch.save(widen_checkpoint(ckpt, spec.obs_dim(True)), wide)
    assert export_main([str(wide), "--out", str(tmp_path / "go2_scan")]) == 0
    ctrl = load_policy(tmp_path / "go2_scan.pt")
    card = ctrl.card
    assert ctrl.height_scan and card["obs_dim"] == spec.obs_dim(True)
    assert tuple(card["obs_layout"]["height_scan"]) == (48, 118)
    assert card["height_scan"]["x"] == list(spec.HEIGHT_SCAN_X) and card["height_scan"]["scale"] == spec.SCALE_HEIGHT_SCAN



def test_height_at_clamped_takes_the_edge_beyond_the_dem():
    from scout_env.terrain import TerrainConfig, generate_terrain
    t = generate_terrain(2, TerrainConfig(size=8.0))
    xmin, xmax, ymin, ymax = t.extent
    x, y = np.array([0.3, xmax + 0.6, xmin - 2.0]), np.array([-0.2, 0.1, ymax + 0.5])
    np.testing.assert_array_equal(t.height_at_clamped(x[:1], y[:1]), t.height_at(x[:1], y[:1]))
    np.testing.assert_array_equal(t.height_at_clamped(x[1:], y[1:]), t.height_at([xmax, xmin], [0.1, ymax]))
    with pytest.raises(ValueError, match="outside the terrain extent"):
        t.height_at(x, y)


def test_eval_tracking_hands_the_terrain_to_a_height_scan_policy():
    from eval.tracking import Rollout
    from scout_env.scene import build_model
    from scout_env.terrain import TerrainConfig, generate_terrain
    terrain = generate_terrain(4, TerrainConfig(size=8.0))
    for t in (terrain, None):  # None: the flat plane z = 0 of the stand and CoT tests
        probe = _ScanProbe()
        ro = Rollout(build_model(t, "moon"), PolicyController(probe, backend="torch", height_scan=True), terrain=t)
        ro.step(np.zeros(3))
        ground = (lambda x, y: np.zeros(np.shape(x))) if t is None else t.height_at_clamped
        qpos = ro.d.qpos.copy()
        ro.reset()
        ro.ctrl.compute(ro.m, ro.d, np.zeros(3))  # the observation at the reset pose
        np.testing.assert_allclose(probe.seen[-1].reshape(-1)[spec.OBS_DIM:],
                                   spec.height_scan(ro.d.qpos, ground).astype(np.float32), rtol=1e-6)
        assert np.isfinite(qpos).all()


def test_elevation_map_height_at_reads_the_cell_of_each_point():
    from scout_env.mapping.config import ElevationConfig
    from scout_env.mapping.elevation import ElevationMap
    em = ElevationMap(ElevationConfig(resolution=0.1, size_m=2.0), center_xy=(5.0, -3.0))
    x0, y0 = em.origin
    em.elevation[3, 7] = 0.42  # row = y, column = x
    np.testing.assert_array_equal(em.height_at([x0 + 0.75, x0 + 0.71], [y0 + 0.35, y0 + 0.39]), [0.42, 0.42])
    h = em.height_at([x0 + 0.85, x0 - 0.05, x0 + 2.05], [y0 + 0.35, y0 + 0.35, y0 + 0.35])
    assert np.isnan(h).all()  # the unknown neighbour, and points beyond either edge


class _FakeStack:
    """What MappedGround reads of a mapping stack: its mapper, the pose error, the robot's state."""

    def __init__(self, local, err, z):
        self.attrs = {"mapper": type("M", (), {"local": local})(), "pose_error": np.asarray(err, float)}
        q = np.zeros(19)
        q[2] = z
        self.unwrapped = type("U", (), {"data": type("D", (), {"qpos": q})()})()

    def get_wrapper_attr(self, name):
        return self.attrs[name]


def test_mapped_ground_reads_the_map_in_the_estimate_frame_and_unknown_as_level():
    from scout_env.mapping.config import ElevationConfig
    from scout_env.mapping.elevation import ElevationMap
    from scout_env.mapping.wrappers import MappedGround
    em = ElevationMap(ElevationConfig(resolution=0.1, size_m=4.0), center_xy=(0.0, 0.0))
    x0, y0 = em.origin
    em.elevation[:, :] = np.nan
    em.elevation[20, 25] = 0.30  # the cell at world x 0.5..0.6, y 0.0..0.1 (origin -2, -2)
    err = (0.2, -0.1, 0.05)      # the estimate sits 0.2 m east, 0.1 m south and 5 cm above the truth
    ground = MappedGround(_FakeStack(em, err, z=0.5))
    # the true point (0.35, 0.15) is (0.55, 0.05) in the map: its height 0.30 less the estimate's 5 cm
    np.testing.assert_allclose(ground(np.array([0.35]), np.array([0.15])), [0.25])
    # unknown cells read as level ground under the base: the scan's zero
    np.testing.assert_allclose(ground(np.array([1.0]), np.array([1.0])), [0.5 - spec.HEIGHT_SCAN_OFFSET])


def test_foothold_plane_recovers_a_tilted_plane_and_leaves_an_unfixed_direction_level():
    from scout_env.mapping.wrappers import foothold_plane, plane_height
    slope = np.tan(np.radians(15.0))
    feet = np.array([[0.2, 0.15, 0.0], [0.2, -0.15, 0.0], [-0.2, 0.15, 0.0], [-0.2, -0.15, 0.0]]) + (3.0, 1.0, 0.0)
    feet[:, 2] = 0.2 + slope * feet[:, 0]  # z = 0.2 + tan(15 deg) x
    plane = foothold_plane(feet)
    np.testing.assert_allclose(plane[1:3], [slope, 0.0], atol=1e-12)
    np.testing.assert_allclose(plane_height(plane, [5.0, -1.0], [7.0, 2.0]), 0.2 + slope * np.array([5.0, -1.0]))
    # two footholds fix the slope along their line only: across it the plane is level through their mean
    line = foothold_plane([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    np.testing.assert_allclose(plane_height(line, [1.0, 0.5], [-0.0, 0.5]), [0.5, 0.5], atol=1e-12)
    np.testing.assert_allclose(plane_height(line, 2.0, 2.0), 2.0, atol=1e-12)


def test_mapped_ground_reads_unknown_cells_from_the_footholds():
    import mujoco

    from scout_env.mapping.config import ElevationConfig
    from scout_env.mapping.elevation import ElevationMap
    from scout_env.mapping.wrappers import FOOTHOLD_REACH_M, MappedGround
    m, d = _home_model_data()
    em = ElevationMap(ElevationConfig(resolution=0.1, size_m=4.0), center_xy=(0.0, 0.0))
    em.elevation[:, :] = np.nan  # nothing mapped yet
    stack = _FakeStack(em, (0.0, 0.0, 0.0), z=0.0)
    stack.unwrapped = type("U", (), {"model": m, "data": d})()
    ground = MappedGround(stack)
    sites = [m.site(f"{leg}_foot").id for leg in ("FL", "FR", "RL", "RR")]
    soles = d.site_xpos[sites][:, 2] - m.geom_size[m.geom("FL_foot").id, 0]
    # the home pose stands level: every unknown point reads the soles' height
    np.testing.assert_allclose(ground(np.array([0.4, -0.3]), np.array([0.2, 0.1])), [soles.mean()] * 2, atol=1e-9)
    # lift the robot 0.1 m (this scene has no ground, so no foot touches: the first call took every foot where it
    # was, later ones keep the footholds of feet off the ground): the plane keeps what the feet last felt
    d.qpos[2] += 0.1
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(ground(np.array([0.4]), np.array([0.2])), [soles.mean()], atol=1e-9)
    # a respawn far away: footholds beyond FOOTHOLD_REACH_M of the base are replaced by where the feet are
    d.qpos[0] += 2 * FOOTHOLD_REACH_M
    mujoco.mj_forward(m, d)
    x = d.qpos[0] + 0.1
    np.testing.assert_allclose(ground(np.array([x]), np.array([0.0])), [soles.mean() + 0.1], atol=1e-9)


def test_explore_env_feeds_a_height_scan_policy_from_its_map_when_asked(tmp_path):
    from scout_env.envs.explore import ExploreConfig, ScoutExploreEnv
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mapping.wrappers import MappedGround
    from scout_env.terrain import TerrainConfig, generate_terrain
    terrain = generate_terrain(0, TerrainConfig(size=24.0))
    with pytest.raises(ValueError, match=r"height_scan_source='lidar'.*\('terrain', 'map'\)"):
        ExploreConfig(height_scan_source="lidar")
    env = ScoutExploreEnv(ExploreConfig(roi=6.0, height_scan_source="map"), base_env=KinematicScoutTestDouble(terrain))
    assert isinstance(env.base.unwrapped.scan_ground, MappedGround) and env.base.unwrapped.scan_ground.stack is env.stack
    plain = ScoutExploreEnv(ExploreConfig(roi=6.0), base_env=KinematicScoutTestDouble(terrain))
    assert getattr(plain.base.unwrapped, "scan_ground", None) is None


def test_scout_locomotion_hands_its_scan_ground_to_the_controller():
    import mujoco  # noqa: F401

    from scout_env.envs.locomotion import ScoutLocomotionEnv
    probe = _ScanProbe()
    env = ScoutLocomotionEnv(terrain_seed=1, controller=PolicyController(probe, backend="torch", height_scan=True))
    env.reset(seed=0)
    assert env.controller.ground_at == env.terrain.height_at_clamped
    mine = lambda x, y: np.full(np.shape(x), -50.0)  # a ground far below: every point reads the clip
    env.scan_ground = mine
    env.reset(seed=0)
    env.step(np.zeros(3))
    assert env.controller.ground_at is mine
    np.testing.assert_array_equal(probe.seen[-1].reshape(-1)[spec.OBS_DIM:], spec.HEIGHT_SCAN_CLIP * spec.SCALE_HEIGHT_SCAN)


def test_blind_scan_reads_level_ground_and_the_cli_refuses_a_policy_without_a_scan(tmp_path):
    import subprocess
    import sys
    probe = _ScanProbe()
    ctrl = PolicyController(probe, backend="torch", height_scan=True)
    ctrl.set_ground(lambda x, y: np.full(np.shape(x), -50.0))
    ctrl.blind_scan = True
    obs = ctrl.observation(*_home_model_data(), np.zeros(3))
    assert obs.shape == (spec.obs_dim(True),) and not obs[spec.OBS_DIM:].any()
    r = subprocess.run([sys.executable, "-m", "eval.tracking", "--seed", "1", "--duration", "1", "--blind-scan",
                        "--json", str(tmp_path / "t.json")], capture_output=True, text=True, timeout=300)
    assert r.returncode != 0 and "reads no height scan (48 inputs)" in r.stderr


def _home_model_data():
    import mujoco

    from scout_env.scene import build_model
    m = build_model(None, "moon")
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    return m, d
