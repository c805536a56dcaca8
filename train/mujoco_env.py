"""Batched Go2 velocity-tracking environment in C MuJoCo, for PPO training on the CPU.

The CPU twin of `train/mjx_env.py`, for when no GPU is available: the same compiled model
(`training_spec`: Go2 + curriculum hfield + gravity, only `ground_contact_geoms` touching the
ground), the same task maths (`train/task.py`), observation and action conventions
(`scout_env.locomotion.spec`) and checkpoint format, so either backend can resume the other's run.
Physics runs in `mujoco.rollout`'s thread pool (one control step = `n_substeps` physics steps per
env, constant joint targets); everything else is numpy over a leading (N,) axis.

Differences from the MJX backend, all small and deliberate:
- domain randomisation draws `variants` models (default 64) and assigns env i to variant i mod K,
  instead of one model per env (each copy holds the 881 x 881 hfield);
- foot contact is C MuJoCo's contact sensor (a penetrating contact exists) or the foot sphere's height over
  the bilinear ground within `EnvConfig.contact_distance`, which stands in for MJX's `dist < contact_distance`
  on its fixed contact slots (C MuJoCo makes no contact for a sphere hovering above the ground at margin 0:
  penetration alone flags fewer frames and changes the air-time, slip and stand-still rewards);
- the first step after a reset has zero foot velocity instead of a stale one.

The solver is warm-started at every control step as `mj_step` would (MJX and ScoutLocomotion-v0 carry
`qacc_warmstart` from step to step): `mujoco.rollout` takes an initial warm start but returns none, so
it is rebuilt from the last two physics states, qacc = (qvel_k - qvel_{k-1}) / h, which is exact for
the model's explicit Euler integrator (`eulerdamp` disabled). A cold start at every control step (sessions
3-5) is measurably different physics for the same policy: in ScoutLocomotion-v0 on terrain seeds 101-112,
err_v 0.117 vs 0.112 m/s, 9 vs 4 falls, CoT 2.95 vs 2.76 (train/NOTES.md, session 6).
"""
from __future__ import annotations

import copy
import os
from typing import NamedTuple

import mujoco
import numpy as np
from mujoco import rollout

from scout_env.locomotion import spec
from train import task
from train.task import FEET, PRIVILEGED_DIM, training_spec
from train.config import TrainConfig
from train.terrain_tiles import build_curriculum_terrain, height_at, tile_centres

__all__ = ["MujocoLocomotionEnv", "StepOut", "PRIVILEGED_DIM"]


class StepOut(NamedTuple):
    obs: np.ndarray          # (N, spec.obs_dim(height_scan)) float32 noisy actor observation
    privileged: np.ndarray   # (N, PRIVILEGED_DIM) float32
    reward: np.ndarray       # (N,) float32
    done: np.ndarray         # (N,) bool
    time_out: np.ndarray     # (N,) bool (episode cut, not a fall)
    log: dict                # scalar means for TensorBoard


def _add_step_sensors(s: mujoco.MjSpec, terrain_geom: str = "terrain") -> None:
    """Sensors the rollout returns per physics step: actuator forces, foot positions, foot contacts."""
    for a in s.actuators:
        s.add_sensor(name=f"train_tau_{a.name}", type=mujoco.mjtSensor.mjSENS_ACTUATORFRC,
                     objtype=mujoco.mjtObj.mjOBJ_ACTUATOR, objname=a.name)
    for f in FEET:
        s.add_sensor(name=f"train_pos_{f}", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                     objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f)
    for f in FEET:  # intprm: data = found (bit 0), reduce = mindist (1), num = 1
        s.add_sensor(name=f"train_contact_{f}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                     objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=f, reftype=mujoco.mjtObj.mjOBJ_GEOM,
                     refname=terrain_geom, intprm=[1, 1, 1])


def _sensor_columns(m: mujoco.MjModel, names) -> np.ndarray:
    cols = []
    for n in names:
        sid = m.sensor(n).id
        cols.extend(range(m.sensor_adr[sid], m.sensor_adr[sid] + m.sensor_dim[sid]))
    return np.asarray(cols)


def foot_contact(sensor_found, foot_height, foot_radius, contact_distance: float):
    """(..., 4) bool: a penetrating contact, or the sole (sphere centre height over the ground minus the
    radius) within contact_distance of the ground, as MJX's distance rule."""
    return (np.asarray(sensor_found) > 0.5) | (np.asarray(foot_height) - foot_radius < contact_distance)


def warmstart_from_states(traj: np.ndarray, qvel_in: np.ndarray, nq: int, h: float) -> np.ndarray:
    """(N, nv) qacc of each env's last physics step from a rollout's (N, nstep, 1 + nq + nv) states:
    (qvel_k - qvel_{k-1}) / h, with `qvel_in` (N, nv) as the state before the first step. This is what
    `mj_step` leaves in `qacc_warmstart` for explicit Euler; non-finite entries become 0 (cold)."""
    v_last = traj[:, -1, 1 + nq:]
    v_prev = traj[:, -2, 1 + nq:] if traj.shape[1] > 1 else qvel_in
    with np.errstate(invalid="ignore", over="ignore"):
        qacc = (v_last - v_prev) / h
    qacc[~np.isfinite(qacc)] = 0.0
    return qacc


def randomized_models(base: mujoco.MjModel, count: int, cfg: TrainConfig, rng: np.random.Generator,
                      foot_geoms, terrain_geom: int, base_body: int):
    """`count` copies of `base` with friction, masses, payload, CoM and servo gains drawn as in the
    MJX backend; returns (models, dr (count, 3) = [mu, mean kp scale, payload])."""
    rc = cfg.randomization
    fidx = np.concatenate([foot_geoms, [terrain_geom]])
    models, dr = [], []
    for _ in range(count):
        m = copy.deepcopy(base)
        mu = rng.uniform(*rc.friction)
        m.geom_friction[fidx, 0] = mu
        payload = rng.uniform(*rc.payload)
        m.body_mass[:] = base.body_mass * rng.uniform(*rc.mass_scale, size=base.nbody)
        m.body_mass[base_body] += payload
        m.body_ipos[base_body] = base.body_ipos[base_body] + rng.uniform(-rc.com_offset, rc.com_offset, 3) * [1, 1, 0.5]
        kp_s = rng.uniform(*rc.kp_scale, size=base.nu)
        kd_s = rng.uniform(*rc.kd_scale, size=base.nu)
        kp = base.actuator_gainprm[:, 0] * kp_s
        m.actuator_gainprm[:, 0] = kp
        m.actuator_biasprm[:, 1] = -kp
        m.actuator_biasprm[:, 2] = base.actuator_biasprm[:, 2] * kd_s
        models.append(m)
        dr.append([mu, kp_s.mean(), payload])
    return models, np.asarray(dr, dtype=np.float32)


class MujocoLocomotionEnv:
    """N Go2 robots on the curriculum terrain in C MuJoCo; `step(actions) -> StepOut` with auto-reset."""

    def __init__(self, cfg: TrainConfig, num_envs: int, seed: int = 0, terrain_seed: int = 0,
                 threads: int | None = None, variants: int = 64):
        if num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} must be >= 1")
        if variants < 1:
            raise ValueError(f"variants={variants!r} must be >= 1")
        threads = threads or os.cpu_count() or 1
        if threads < 1:
            raise ValueError(f"threads={threads!r} must be >= 1")
        self.cfg, self.num_envs, self.threads = cfg, num_envs, threads
        self.rng = np.random.default_rng(seed)
        self.terrain = build_curriculum_terrain(cfg.terrain, seed=terrain_seed)
        s = training_spec(cfg, self.terrain)
        _add_step_sensors(s)
        base = s.compile()
        self.mj_model = base
        if abs(base.opt.timestep * cfg.env.n_substeps - cfg.env.ctrl_dt) > 1e-9:
            raise ValueError(f"ctrl_dt={cfg.env.ctrl_dt} != n_substeps={cfg.env.n_substeps} x physics dt {base.opt.timestep}")
        self.nstate = mujoco.mj_stateSize(base, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        if self.nstate != 1 + base.nq + base.nv:  # layout [time, qpos, qvel] is assumed below
            raise RuntimeError(f"full-physics state has {self.nstate} entries, expected 1 + nq + nv = {1 + base.nq + base.nv}")
        self.episode_steps = int(round(cfg.env.episode_s / cfg.env.ctrl_dt))
        self.home_qpos = base.key("home").qpos.astype(np.float32)
        self.body_probes = task.body_probes(base)
        self.heights = self.terrain.heights
        self.centres = tile_centres(cfg.terrain)
        self.origin = tuple(float(o) for o in self.terrain.origin)
        self.half_extent = self.terrain.size / 2
        self.noise_scale = task.noise_scale_vector(cfg.randomization, cfg.env.height_scan)
        self.col_tau = _sensor_columns(base, [f"train_tau_{a}" for a in (base.actuator(i).name for i in range(base.nu))])
        self.col_feet = _sensor_columns(base, [f"train_pos_{f}" for f in FEET])
        self.col_contact = _sensor_columns(base, [f"train_contact_{f}" for f in FEET])
        foot_geoms = np.array([base.geom(f).id for f in FEET])
        self.foot_radius = base.geom_size[foot_geoms, 0].copy()  # sphere radius per foot
        variants = min(variants, num_envs)
        self._variants, dr = randomized_models(base, variants, cfg, np.random.default_rng(seed + 7919),
                                               foot_geoms, base.geom("terrain").id, base.body("base").id)
        assign = np.arange(num_envs) % variants
        self.env_models = [self._variants[i] for i in assign]
        self.dr = dr[assign]
        self._datas = [mujoco.MjData(base) for _ in range(threads)]
        n, ns = num_envs, cfg.env.n_substeps
        self._traj = np.zeros((n, ns, self.nstate))
        self._sens = np.zeros((n, ns, base.nsensordata))
        self.env_steps = 0
        self.reset()

    # ---------------------------------------------------------------- state views
    @property
    def qpos(self) -> np.ndarray:
        return self.phys[:, 1:1 + self.mj_model.nq]

    @property
    def qvel(self) -> np.ndarray:
        return self.phys[:, 1 + self.mj_model.nq:]

    @property
    def _cmd_steps(self) -> int:
        return int(round(self.cfg.env.command_resample_s / self.cfg.env.ctrl_dt))

    @property
    def physics_steps(self) -> int:
        return self.env_steps * self.cfg.env.n_substeps

    def _draw_commands(self, k: int) -> np.ndarray:
        return task.command_from_uniform(self.rng.random((k, 3)), self.rng.random(k), self.cfg.env).astype(np.float32)

    def _draw_push(self, k: int) -> np.ndarray:
        return task.push_interval_steps(self.rng.random(k), self.cfg.randomization, self.cfg.env.ctrl_dt)

    def _spawn(self, level, col) -> np.ndarray:
        k = len(level)
        return task.spawn_qpos(self.home_qpos, self.centres[level, col], self.rng.random((k, 2)), self.rng.random(k),
                               self.rng.random((k, 12)), self.heights, self.origin, self.terrain.resolution, self.cfg.env)

    # ---------------------------------------------------------------- reset / observe
    def reset(self, levels=None, randomize_episode_step: bool = True) -> None:
        """All envs on fresh episodes; `levels` restores a curriculum state (resume)."""
        n, nt = self.num_envs, self.cfg.terrain
        if levels is None:
            levels = self.rng.integers(0, min(self.cfg.curriculum.max_init_level, nt.levels - 1) + 1, n)
        levels = np.asarray(levels, dtype=np.int32)
        if levels.shape != (n,):
            raise ValueError(f"levels has shape {levels.shape}, expected ({n},)")
        self.level = levels.copy()
        self.col = self.rng.integers(0, nt.columns, n).astype(np.int32)
        self.phys = np.zeros((n, self.nstate))
        self.qpos[:] = self._spawn(self.level, self.col)
        self.command = self._draw_commands(n)
        self.cmd_timer = np.full(n, self._cmd_steps, np.int32)
        self.push_timer = self._draw_push(n)
        # spread episode ends over time so resets (and curriculum moves) do not come in waves
        self.step_count = (self.rng.integers(0, self.episode_steps, n) if randomize_episode_step
                           else np.zeros(n)).astype(np.int32)
        self.last_action = np.zeros((n, 12), np.float32)
        self.last_qvel = np.zeros((n, 12))
        self.air_time = np.zeros((n, 4))
        self.last_contact = np.zeros((n, 4), bool)
        self.track_sum = np.zeros(n)
        self.track_n = np.zeros(n, np.int32)  # steps summed into track_sum (episodes start mid-way)
        self.feet_prev = np.zeros((n, 4, 3))
        self.fresh = np.ones(n, bool)  # no previous foot positions yet
        self.last_contact_now = np.zeros((n, 4), bool)
        self._warm = np.zeros((n, self.mj_model.nv))  # solver warm start (qacc), cold on fresh episodes

    def _ground(self, x, y):
        return height_at(self.heights, self.origin, self.terrain.resolution, x, y, np)

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """(actor obs, privileged obs) of the current state (fresh noise), without stepping."""
        qpos, qvel = self.qpos, self.qvel
        clean = task.actor_obs(qpos, qvel, self.command, self.last_action, self._ground, self.cfg.env, np)
        noise = self.rng.uniform(-1.0, 1.0, clean.shape) * self.noise_scale
        h = qpos[:, 2] - self._ground(qpos[:, 0], qpos[:, 1])
        priv = task.privileged_obs(qpos, qvel, h, self.last_contact_now, self.dr, np)
        return (clean + noise).astype(np.float32), priv.astype(np.float32)

    # ---------------------------------------------------------------- one control step
    def step(self, actions) -> StepOut:
        cfg = self.cfg
        e, r, n = cfg.env, cfg.reward, self.num_envs
        dt = e.ctrl_dt
        actions = np.asarray(actions, dtype=np.float32)
        if actions.shape != (n, spec.NUM_ACTIONS):
            raise ValueError(f"actions has shape {actions.shape}, expected ({n}, {spec.NUM_ACTIONS})")
        act = spec.clip_action(actions, np)
        ctrl = spec.action_to_target(act, np).astype(np.float64)[:, None, :]
        nq = self.mj_model.nq
        qvel_in = self.phys[:, 1 + nq:]  # the rollout only reads phys; self.phys is replaced below, not written
        rollout.rollout(self.env_models, self._datas, self.phys, ctrl, nstep=e.n_substeps,
                        initial_warmstart=self._warm, state=self._traj, sensordata=self._sens, persistent_pool=True)
        self.phys = self._traj[:, -1].copy()
        self._warm = warmstart_from_states(self._traj, qvel_in, nq, self.mj_model.opt.timestep)
        qpos, qvel = self.qpos, self.qvel
        tau = self._sens[:, :, self.col_tau]
        tau2 = np.mean(np.sum(np.square(tau), axis=-1), axis=1)
        power = np.mean(np.sum(np.abs(tau * self._traj[:, :, 1 + nq + 6:]), axis=-1), axis=1)
        feet1 = self._sens[:, -1, self.col_feet].reshape(n, 4, 3)
        foot_vel = np.where(self.fresh[:, None, None], 0.0, (feet1 - self.feet_prev) / dt)
        self.feet_prev = feet1
        foot_h = feet1[..., 2] - self._ground(feet1[..., 0], feet1[..., 1])
        contact = foot_contact(self._sens[:, -1, self.col_contact], foot_h, self.foot_radius, e.contact_distance)

        # --- rewards (train/task.py, shared with the MJX backend) --------------------------
        track = spec.tracking_velocity(qpos, qvel, np)
        lin_b, ang_b = spec.base_velocity_body(qpos, qvel, np)
        grav = spec.projected_gravity(qpos, np)
        base_h = qpos[:, 2] - self._ground(qpos[:, 0], qpos[:, 1])
        cmd = self.command
        first_contact, air_now, air_time = task.air_time_update(self.air_time, contact, self.last_contact, dt, np)
        with np.errstate(invalid="ignore", over="ignore"):
            terms = task.reward_terms(r, e, task.RewardInputs(
                command=cmd, track=track, lin_body=lin_b, ang_body=ang_b, gravity_body=grav, base_height=base_h,
                torque_sq=tau2, power=power, action=act, last_action=self.last_action, joint_vel=qvel[:, 6:],
                last_joint_vel=self.last_qvel, joint_dev=qpos[:, 7:] - spec.DEFAULT_POSE, air_time=air_now,
                first_contact=first_contact, contact=contact, foot_vel=foot_vel, foot_height=foot_h), np)
            k_lin, _ = task.tracking_kernels(cmd, track, r.tracking_sigma, np)

        # --- termination -----------------------------------------------------------------
        finite = np.isfinite(qpos).all(axis=-1) & np.isfinite(qvel).all(axis=-1)
        clearance = None if e.body_fall_clearance is None else task.body_clearance(
            qpos, self.body_probes, self._ground, np)
        fell = task.has_fallen(grav, base_h, finite, e, np, clearance)
        reward = task.step_reward(terms, finite, fell, r, dt, np)
        step = self.step_count + 1
        timeout = step >= self.episode_steps
        out = (np.abs(qpos[:, 0]) > self.half_extent - 0.5) | (np.abs(qpos[:, 1]) > self.half_extent - 0.5)
        done = fell | timeout | out
        time_out = done & ~fell

        # --- curriculum (at episode end) -------------------------------------------------
        track_sum = self.track_sum + np.where(finite, k_lin, 0.0)
        track_n = self.track_n + 1
        self.level = task.next_level(self.level, timeout, fell, done, track_sum / track_n, self.rng.random(n),
                                     cfg.curriculum, cfg.terrain.levels, np).astype(np.int32)

        # --- commands and pushes (running episodes) --------------------------------------
        cmd_timer = self.cmd_timer - 1
        redraw = cmd_timer <= 0
        command = cmd.copy()
        command[redraw] = self._draw_commands(int(redraw.sum()))
        cmd_timer[redraw] = self._cmd_steps
        push_timer = self.push_timer - 1
        push = push_timer <= 0
        qvel[push, 0:2] += self.rng.uniform(-1.0, 1.0, (int(push.sum()), 2)) * cfg.randomization.push_velocity
        push_timer[push] = self._draw_push(int(push.sum()))

        # --- auto-reset ------------------------------------------------------------------
        idx = np.flatnonzero(done)
        k = len(idx)
        self.col[idx] = self.rng.integers(0, cfg.terrain.columns, k)
        if k:
            qpos[idx] = self._spawn(self.level[idx], self.col[idx])
            qvel[idx] = 0.0
            self.phys[idx, 0] = 0.0
        command[idx] = self._draw_commands(k)
        cmd_timer[idx] = self._cmd_steps
        push_timer[idx] = self._draw_push(k)
        last_action = act.copy()
        last_action[idx] = 0.0
        self.last_action, self.command, self.cmd_timer, self.push_timer = last_action, command, cmd_timer, push_timer
        self.last_qvel = np.where(done[:, None], 0.0, qvel[:, 6:])
        self.step_count = np.where(done, 0, step).astype(np.int32)
        self.air_time = np.where(done[:, None], 0.0, air_time)
        self.last_contact = np.where(done[:, None], False, contact)
        self.last_contact_now = contact
        self.track_sum = np.where(done, 0.0, track_sum)
        self.track_n = np.where(done, 0, track_n).astype(np.int32)
        self.fresh = done.copy()
        self.phys[~np.isfinite(self.phys)] = 0.0  # a blown-up env was reset above; keep NaNs out of rollout
        self._warm[done] = 0.0  # a fresh episode starts cold, like a fresh MjData
        self.env_steps += n

        obs, priv = self.observe()
        log = {f"Reward/{k_}": float(np.mean(np.nan_to_num(v * dt))) for k_, v in terms.items()}
        log.update({
            "Metrics/err_v": float(np.mean(np.nan_to_num(np.linalg.norm(cmd[:, :2] - track[:, :2], axis=-1)))),
            "Metrics/err_wz": float(np.mean(np.nan_to_num(np.abs(cmd[:, 2] - track[:, 2])))),
            "Metrics/power_W": float(np.mean(np.nan_to_num(power))), "Metrics/fell": float(np.mean(fell)),
            "Metrics/base_height": float(np.mean(np.nan_to_num(base_h))),
            "Metrics/reward": float(np.mean(reward)),
            "Curriculum/mean_level": float(np.mean(self.level)), "Curriculum/max_level": float(np.max(self.level)),
        })
        if clearance is not None:
            log["Metrics/body_clearance"] = float(np.mean(np.nan_to_num(clearance)))
        return StepOut(obs, priv, reward.astype(np.float32), done, time_out, log)
