"""C-MuJoCo training backend (train/mujoco_env.py) and its CLI path, on the tiny curriculum terrain."""
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from scout_env.locomotion import spec
from train.config import TINY_TERRAIN, TrainConfig
from train.mujoco_env import PRIVILEGED_DIM, MujocoLocomotionEnv

REPO = Path(__file__).resolve().parent.parent


def _flat_cfg(**env_over):
    flat = dataclasses.replace(TINY_TERRAIN, rock_height=0.0, max_slope_deg=0.0, crater_wall_deg=0.0,
                               rough_amplitude=0.0)
    cfg = TrainConfig(terrain=flat)
    rnd = dataclasses.replace(cfg.randomization, push_velocity=0.0)
    env = dataclasses.replace(cfg.env, zero_command_prob=1.0, turn_in_place_prob=0.0, **env_over)  # stand only
    return dataclasses.replace(cfg, randomization=rnd, env=env)


def test_home_pose_stands_with_four_contacts_on_flat_ground():
    env = MujocoLocomotionEnv(_flat_cfg(), 4, seed=0, threads=1, variants=2)
    env.reset(randomize_episode_step=False)
    obs, priv = env.observe()
    assert obs.shape == (4, spec.OBS_DIM) and priv.shape == (4, PRIVILEGED_DIM)
    for _ in range(50):  # 1 s of zero actions = hold the home pose
        out = env.step(np.zeros((4, 12), np.float32))
        assert not out.done.any()
    assert np.isfinite(out.obs).all() and np.isfinite(out.reward).all()
    assert (out.privileged[:, 4:8] == 1.0).all()  # four feet in contact
    h = out.privileged[:, 3]
    assert np.all((h > 0.2) & (h < 0.35)), h
    assert out.log["Metrics/err_v"] < 0.05  # zero command, standing still
    assert env.env_steps == 200 and env.physics_steps == 200 * env.cfg.env.n_substeps


def test_foot_contact_follows_mjx_distance_rule():
    from train.mujoco_env import foot_contact
    r = np.array([0.022] * 4)
    # sole heights 0, 3 mm, 6 mm, 10 mm above the ground, no penetration reported: MJX's 5 mm rule
    h = r + np.array([0.0, 0.003, 0.006, 0.010])
    assert foot_contact(np.zeros(4), h, r, 0.005).tolist() == [True, True, False, False]
    # a penetrating contact counts whatever the height estimate says
    assert foot_contact(np.ones(4), h, r, 0.005).all()
    env = MujocoLocomotionEnv(_flat_cfg(), 2, seed=0, threads=1, variants=1)
    assert env.foot_radius == pytest.approx([env.mj_model.geom_size[env.mj_model.geom(f).id, 0]
                                             for f in ("FL_foot", "FR_foot", "RL_foot", "RR_foot")])


def test_randomized_variants_and_bad_inputs():
    env = MujocoLocomotionEnv(TrainConfig(terrain=TINY_TERRAIN), 6, seed=1, threads=1, variants=3)
    rc = env.cfg.randomization
    mus = env.dr[:, 0]
    assert np.all((mus >= rc.friction[0]) & (mus <= rc.friction[1]))
    np.testing.assert_array_equal(env.dr[:3], env.dr[3:])  # env i uses variant i mod 3
    assert env.env_models[0] is env.env_models[3] and env.env_models[0] is not env.env_models[1]
    foot = env.mj_model.geom("FL_foot").id
    assert env.env_models[1].geom_friction[foot, 0] == pytest.approx(mus[1])
    with pytest.raises(ValueError, match=r"actions has shape \(6, 3\)"):
        env.step(np.zeros((6, 3)))
    with pytest.raises(ValueError, match="levels has shape"):
        env.reset(levels=[0, 1])
    with pytest.raises(ValueError, match="num_envs=0"):
        MujocoLocomotionEnv(TrainConfig(terrain=TINY_TERRAIN), 0)


def test_fall_resets_the_env_and_penalises():
    env = MujocoLocomotionEnv(_flat_cfg(fall_height=0.5), 2, seed=0, threads=1, variants=1)  # any height is a "fall"
    env.reset(randomize_episode_step=False)
    out = env.step(np.zeros((2, 12), np.float32))
    assert out.done.all() and not out.time_out.any()
    r = env.cfg.reward
    best_step = (r.tracking_lin_vel + r.tracking_ang_vel) * env.cfg.env.ctrl_dt  # clipped sum is at most this
    assert np.all(out.reward <= r.termination + best_step + 1e-6) and np.all(out.reward < 0)
    assert np.all(env.step_count == 0) and np.all(env.last_action == 0)


def _cli(out, *extra):
    cmd = [sys.executable, "-m", "train.locomotion", "--backend", "mujoco", "--threads", "1", "--num-envs", "8",
           "--steps-per-env", "4", "--tiny-terrain", "--quiet", "--out", str(out), *extra]
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("[train] {")][-1]
    return json.loads(line[len("[train] "):])


def test_cli_trains_on_cpu_then_resumes_with_segments(tmp_path):
    s = _cli(tmp_path, "--iterations", "2")
    assert s["iteration"] == 1 and s["env_steps_total"] == 2 * 4 * 8 and "C MuJoCo" in s["gpu"]
    s2 = _cli(tmp_path, "--iterations", "3", "--resume", str(tmp_path / "model.pt"))
    assert s2["iteration"] == 2 and s2["env_steps_total"] == 3 * 4 * 8
    infos = torch.load(tmp_path / "model.pt", weights_only=False, map_location="cpu")["infos"]
    assert infos["backend"] == "mujoco"
    assert [(g["from_iteration"], g["to_iteration"]) for g in infos["segments"]] == [(0, 1), (2, 2)]


def test_cli_fine_tuning_overrides_reach_the_optimizer(tmp_path):
    _cli(tmp_path, "--iterations", "1")
    _cli(tmp_path, "--iterations", "2", "--resume", str(tmp_path / "model.pt"),
         "--learning-rate", "2e-4", "--fixed-lr", "--entropy-coef", "0")
    ck = torch.load(tmp_path / "model.pt", weights_only=False, map_location="cpu")
    ppo = ck["infos"]["config"]["ppo"]
    assert ppo["entropy_coef"] == 0.0 and ppo["schedule"] == "fixed" and ppo["learning_rate"] == 2e-4
    # the resumed optimizer runs at the asked rate, not the checkpoint's adaptive one
    assert [g["lr"] for g in ck["optimizer_state_dict"]["param_groups"]] == [2e-4]
    for bad, msg in ((("--entropy-coef", "-1"), "--entropy-coef -1.0: must be finite and >= 0"),
                     (("--learning-rate", "0"), "--learning-rate 0.0: must be finite and > 0")):
        r = subprocess.run([sys.executable, "-m", "train.locomotion", "--backend", "mujoco", *bad,
                            "--out", str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and msg in r.stderr, r.stderr


def test_cli_critic_warmup_freezes_the_actor_only(tmp_path):
    _cli(tmp_path, "--iterations", "1")
    before = torch.load(tmp_path / "model.pt", weights_only=False, map_location="cpu")
    _cli(tmp_path / "w", "--iterations", "3", "--resume", str(tmp_path / "model.pt"), "--critic-warmup", "2")
    after = torch.load(tmp_path / "w" / "model.pt", weights_only=False, map_location="cpu")
    for key in ("actor_state_dict", "critic_state_dict"):  # weights, std and normaliser statistics
        same = {k: torch.equal(v, after[key][k]) for k, v in before[key].items()}
        assert (all(same.values()) if key == "actor_state_dict" else not all(same.values())), (key, same)
    # after the warm-up the actor learns again
    _cli(tmp_path / "w", "--iterations", "5", "--resume", str(tmp_path / "w" / "model.pt"), "--critic-warmup", "1")
    last = torch.load(tmp_path / "w" / "model.pt", weights_only=False, map_location="cpu")
    assert not all(torch.equal(v, last["actor_state_dict"][k]) for k, v in before["actor_state_dict"].items())
    r = subprocess.run([sys.executable, "-m", "train.locomotion", "--backend", "mujoco", "--critic-warmup", "-3",
                        "--out", str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--critic-warmup -3: must be >= 0" in r.stderr, r.stderr


def test_cli_rejects_mujoco_on_cuda(tmp_path):
    r = subprocess.run([sys.executable, "-m", "train.locomotion", "--backend", "mujoco", "--device", "cuda",
                        "--out", str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--backend mujoco runs on the CPU" in r.stderr


def test_solver_warm_start_matches_mj_step():
    """Each control step starts the solver from the previous step's qacc, as sequential mj_step does
    (ScoutLocomotion-v0 and MJX); the rollout's states and its rebuilt warm start match mj_step's."""
    import mujoco
    from train.mujoco_env import warmstart_from_states

    env = MujocoLocomotionEnv(_flat_cfg(), 2, seed=3, threads=1, variants=1)
    env.reset(randomize_episode_step=False)
    rng = np.random.default_rng(0)
    for _ in range(5):  # walk the joints around so that contacts and qacc are non-trivial
        env.step(rng.uniform(-0.5, 0.5, (2, 12)).astype(np.float32))
    assert np.abs(env._warm).max() > 1.0  # warm (a cold start would leave zeros)
    phys0, warm0 = env.phys.copy(), env._warm.copy()
    act = rng.uniform(-0.5, 0.5, (2, 12)).astype(np.float32)
    out = env.step(act)
    assert not out.done.any()
    m = env.env_models[0]
    nq = m.nq
    for i in range(2):
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = phys0[i, 1:1 + nq], phys0[i, 1 + nq:]
        d.qacc_warmstart[:] = warm0[i]
        d.ctrl[:] = spec.action_to_target(spec.clip_action(act[i:i + 1], np), np)[0]
        for _ in range(env.cfg.env.n_substeps):
            mujoco.mj_step(m, d)
        np.testing.assert_allclose(env._traj[i, -1, 1:1 + nq], d.qpos, atol=1e-9)
        np.testing.assert_allclose(env._warm[i], d.qacc_warmstart, rtol=1e-6, atol=1e-6 * np.abs(d.qacc_warmstart).max())
    # one physics step per control step: the state before the rollout is the previous one
    traj = np.zeros((1, 1, 1 + nq + m.nv))
    traj[0, 0, 1 + nq:] = 1.0
    np.testing.assert_allclose(warmstart_from_states(traj, np.zeros((1, m.nv)), nq, 0.5), 2.0)


def test_body_clearance_fall_resets_the_env():
    # the standing trunk's underside is ~0.2 m over the ground: a 0.3 m clearance is a fall at once, -0.1 never
    env = MujocoLocomotionEnv(_flat_cfg(body_fall_clearance=0.3), 2, seed=0, threads=1, variants=1)
    env.reset(randomize_episode_step=False)
    out = env.step(np.zeros((2, 12), np.float32))
    assert out.done.all() and not out.time_out.any()
    assert 0.1 < out.log["Metrics/body_clearance"] < 0.3
    env = MujocoLocomotionEnv(_flat_cfg(body_fall_clearance=-0.1), 2, seed=0, threads=1, variants=1)
    env.reset(randomize_episode_step=False)
    out = env.step(np.zeros((2, 12), np.float32))
    assert not out.done.any() and 0.1 < out.log["Metrics/body_clearance"] < 0.3


def test_cli_resumes_a_plain_checkpoint_with_the_height_scan_and_refuses_the_reverse(tmp_path):
    from scout_env.locomotion import spec
    from train.widen import input_size
    _cli(tmp_path, "--iterations", "1")
    plain = torch.load(tmp_path / "model.pt", weights_only=False, map_location="cpu")
    _cli(tmp_path, "--iterations", "2", "--resume", str(tmp_path / "model.pt"), "--height-scan")
    ck = torch.load(tmp_path / "model.pt", weights_only=False, map_location="cpu")
    assert input_size(ck["actor_state_dict"]) == spec.obs_dim(True) and ck["infos"]["config"]["env"]["height_scan"]
    # the old inputs' first-layer weights moved on from the plain checkpoint's (PPO trained the widened net)
    assert not torch.equal(ck["actor_state_dict"]["mlp.0.weight"][:, :spec.OBS_DIM], plain["actor_state_dict"]["mlp.0.weight"])
    r = subprocess.run([sys.executable, "-m", "train.locomotion", "--backend", "mujoco", "--threads", "1", "--num-envs",
                        "8", "--steps-per-env", "4", "--tiny-terrain", "--quiet", "--out", str(tmp_path / "b"),
                        "--iterations", "3", "--resume", str(tmp_path / "model.pt")],
                       cwd=REPO, capture_output=True, text=True, timeout=600)
    assert r.returncode != 0 and "takes 118 observations, this recipe's 48" in r.stderr and "--height-scan" in r.stderr


def test_cli_collide_adds_robot_geoms_to_the_ground_contacts_and_names_the_choices(tmp_path):
    from train.config import TINY_TERRAIN, EnvConfig, TrainConfig
    from train.task import build_training_model
    from train.terrain_tiles import build_curriculum_terrain
    _cli(tmp_path, "--iterations", "1", "--collide", "trunk", "head", "FL_foot")
    ck = torch.load(tmp_path / "model.pt", weights_only=False, map_location="cpu")
    geoms = tuple(ck["infos"]["config"]["env"]["ground_contact_geoms"])
    assert geoms == EnvConfig().ground_contact_geoms + ("trunk", "head")  # appended once each, defaults kept
    cfg = TrainConfig(env=EnvConfig(ground_contact_geoms=geoms), terrain=TINY_TERRAIN)
    m = build_training_model(cfg, build_curriculum_terrain(cfg.terrain, seed=0))
    collides = lambda name: bool(m.geom_contype[m.geom(name).id] or m.geom_conaffinity[m.geom(name).id])
    assert collides("trunk") and collides("head") and not collides("FL_thigh")
    r = subprocess.run([sys.executable, "-m", "train.locomotion", "--backend", "mujoco", "--collide", "hed",
                        "--out", str(tmp_path / "b")], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--collide hed: not a colliding geom" in r.stderr and "trunk, head" in r.stderr

