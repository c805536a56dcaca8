"""Batched Go2 velocity-tracking environment in MJX (JAX), for PPO training on the GPU.

Scene: `scout_env.scene.build_spec` (assets/go2.xml + hfield + gravity) on the tiled curriculum
terrain of `train.terrain_tiles`; for MJX speed only `EnvConfig.ground_contact_geoms` (feet and
shanks) touch the ground (falls are detected from base height / tilt instead of body contacts).
Rewards, resets, terminations and the curriculum are `train/task.py`, shared with the C-MuJoCo
backend `train/mujoco_env.py`. Observations and the
action -> joint-target map come from `scout_env.locomotion.spec`, shared with the CPU runner.

Everything per environment is written for one robot and `jax.vmap`-ed; auto-reset happens
inside `step`, so the trainer only ever calls `step`.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from scout_env.locomotion import spec
from train import task
from train.config import TrainConfig
from train.terrain_tiles import build_curriculum_terrain, height_at, tile_centres

FEET, PRIVILEGED_DIM = task.FEET, task.PRIVILEGED_DIM


class EnvState(NamedTuple):
    data: mjx.Data
    last_action: jax.Array   # (N, 12) clipped
    last_qvel: jax.Array     # (N, 12) joint rates at the previous control step
    command: jax.Array       # (N, 3)
    cmd_timer: jax.Array     # (N,) control steps until the next command draw
    push_timer: jax.Array    # (N,) control steps until the next push
    step: jax.Array          # (N,) control steps in the current episode
    air_time: jax.Array      # (N, 4) s since each foot left the ground
    last_contact: jax.Array  # (N, 4) bool
    level: jax.Array         # (N,) curriculum row
    col: jax.Array           # (N,) terrain column
    track_sum: jax.Array     # (N,) running sum of the lin-vel tracking kernel this episode
    track_n: jax.Array       # (N,) control steps summed into track_sum (episodes start mid-way at reset)
    key: jax.Array           # (N, 2) per-env PRNG keys
    # (N,) bool: first control step of an episode. A reset writes qpos without kinematics, so the feet's
    # site_xpos are stale (zeros at init, the old episode's after an auto-reset): no foot velocity then,
    # as in the C-MuJoCo backend; else feet_slip saw metres per step and zeroed that step's clipped reward
    fresh: jax.Array


class StepOut(NamedTuple):
    obs: jax.Array           # (N, spec.obs_dim(height_scan)) noisy actor observation
    privileged: jax.Array    # (N, PRIVILEGED_DIM)
    reward: jax.Array        # (N,)
    done: jax.Array          # (N,) bool
    time_out: jax.Array      # (N,) bool (episode cut, not a fall)
    log: dict                # scalar means for TensorBoard


def foot_contact_mask(mx: mjx.Model) -> np.ndarray:
    """(ncon, 4) bool: which MJX contact slots belong to which foot (slots are static per geom pair)."""
    d = jax.jit(mjx.collision)(mx, mjx.make_data(mx))  # slot -> geom pair is static; positions do not matter
    geom = np.asarray(d._impl.contact.geom)
    feet = [mjx.name2id(mx, mujoco.mjtObj.mjOBJ_GEOM, f) for f in FEET]
    mask = np.stack([(geom == f).any(axis=1) for f in feet], axis=1)
    if not mask.any(axis=0).all():
        raise RuntimeError(f"MJX contact slots miss a foot: geoms {geom.tolist()}, feet {feet}")
    return mask


class MjxLocomotionEnv:
    """N Go2 robots on the curriculum terrain; `step(state, action) -> (state, StepOut)`."""

    def __init__(self, cfg: TrainConfig, num_envs: int, seed: int = 0, terrain_seed: int = 0):
        if num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} must be >= 1")
        self.cfg = cfg
        self.num_envs = num_envs
        self.terrain = build_curriculum_terrain(cfg.terrain, seed=terrain_seed)
        self.mj_model = task.build_training_model(cfg, self.terrain)
        m = self.mj_model
        if abs(m.opt.timestep * cfg.env.n_substeps - cfg.env.ctrl_dt) > 1e-9:
            raise ValueError(f"ctrl_dt={cfg.env.ctrl_dt} != n_substeps={cfg.env.n_substeps} x physics dt {m.opt.timestep}")
        self.mx = mjx.put_model(m)
        self.foot_slots = jnp.asarray(foot_contact_mask(self.mx))
        self.episode_steps = int(round(cfg.env.episode_s / cfg.env.ctrl_dt))
        self.foot_geoms = np.array([m.geom(f).id for f in FEET])
        self.foot_sites = np.array([m.site(f).id for f in FEET])
        self.terrain_geom = m.geom("terrain").id
        self.base_body = m.body("base").id
        self.body_probes = task.BodyProbes(*(jnp.asarray(a) for a in task.body_probes(m)))
        self.home_qpos = jnp.asarray(m.key("home").qpos, dtype=jnp.float32)
        # put_model commits the model to its device; commit the terrain too, so the state from reset() is
        # committed like every later step's (else the first step compiles _step_batch a second time)
        self.device = jax.tree_util.tree_leaves(self.mx)[0].devices().pop()
        self.heights = jax.device_put(jnp.asarray(self.terrain.heights), self.device)
        self.centres = jnp.asarray(tile_centres(cfg.terrain))
        self.origin = tuple(float(o) for o in self.terrain.origin)
        self.noise_scale = jnp.asarray(task.noise_scale_vector(cfg.randomization, cfg.env.height_scan))
        self.half_extent = self.terrain.size / 2
        self.model_batch, self.model_axes, self.dr = self._randomize_models(jax.random.PRNGKey(seed + 7919))
        self._step_jit = jax.jit(self._step_batch)
        self._reset_jit = jax.jit(self._reset_batch)

    # ---------------------------------------------------------------- domain randomisation
    def _randomize_models(self, key):
        rc, mx, n = self.cfg.randomization, self.mx, self.num_envs
        nu = self.mj_model.nu
        fidx = np.concatenate([self.foot_geoms, [self.terrain_geom]])

        def one(k):
            k = jax.random.split(k, 6)
            mu = jax.random.uniform(k[0], (), minval=rc.friction[0], maxval=rc.friction[1])
            friction = mx.geom_friction.at[fidx, 0].set(mu)
            scale = jax.random.uniform(k[1], (mx.nbody,), minval=rc.mass_scale[0], maxval=rc.mass_scale[1])
            payload = jax.random.uniform(k[2], (), minval=rc.payload[0], maxval=rc.payload[1])
            mass = (mx.body_mass * scale).at[self.base_body].add(payload)
            dcom = jax.random.uniform(k[3], (3,), minval=-rc.com_offset, maxval=rc.com_offset) * jnp.array([1, 1, 0.5])
            ipos = mx.body_ipos.at[self.base_body].add(dcom)
            kp_s = jax.random.uniform(k[4], (nu,), minval=rc.kp_scale[0], maxval=rc.kp_scale[1])
            kd_s = jax.random.uniform(k[5], (nu,), minval=rc.kd_scale[0], maxval=rc.kd_scale[1])
            kp = mx.actuator_gainprm[:, 0] * kp_s
            gain = mx.actuator_gainprm.at[:, 0].set(kp)
            bias = mx.actuator_biasprm.at[:, 1].set(-kp).at[:, 2].set(mx.actuator_biasprm[:, 2] * kd_s)
            return friction, mass, ipos, gain, bias, jnp.stack([mu, kp_s.mean(), payload])

        friction, mass, ipos, gain, bias, dr = jax.vmap(one)(jax.random.split(key, n))
        fields = {"geom_friction": friction, "body_mass": mass, "body_ipos": ipos,
                  "actuator_gainprm": gain, "actuator_biasprm": bias}
        model = mx.tree_replace(fields)
        axes = jax.tree_util.tree_map(lambda x: None, mx).tree_replace({k: 0 for k in fields})
        return model, axes, dr

    # ---------------------------------------------------------------- commands and resets
    def _sample_command(self, key):
        k1, k2 = jax.random.split(key)
        return task.command_from_uniform(jax.random.uniform(k1, (3,)), jax.random.uniform(k2), self.cfg.env, jnp)

    def _push_interval(self, key):
        return task.push_interval_steps(jax.random.uniform(key), self.cfg.randomization, self.cfg.env.ctrl_dt, jnp)

    def _spawn_qpos(self, heights, key, level, col):
        k1, k2, k3 = jax.random.split(key, 3)
        return task.spawn_qpos(self.home_qpos, self.centres[level, col], jax.random.uniform(k1, (2,)),
                               jax.random.uniform(k2), jax.random.uniform(k3, (12,)), heights, self.origin,
                               self.terrain.resolution, self.cfg.env, jnp)

    def _reset_fields(self, heights, key, level, col):
        """Per-env fresh-episode values (used at init and for auto-resets)."""
        k = jax.random.split(key, 3)
        qpos = self._spawn_qpos(heights, k[0], level, col)
        return qpos, self._sample_command(k[1]), self._push_interval(k[2])

    def _reset_batch(self, heights, key, levels, steps):
        n, nt = self.num_envs, self.cfg.terrain
        keys = jax.random.split(key, 3)
        cols = jax.random.randint(keys[0], (n,), 0, nt.columns)
        env_keys = jax.random.split(keys[1], n)
        sub = jax.vmap(lambda k: jax.random.split(k))(env_keys)
        qpos, cmd, push = jax.vmap(self._reset_fields, in_axes=(None, 0, 0, 0))(heights, sub[:, 0], levels, cols)
        data0 = mjx.make_data(self.mx)
        data = jax.vmap(lambda q: data0.replace(qpos=q, ctrl=jnp.asarray(spec.DEFAULT_POSE)))(qpos)
        z = jnp.zeros
        return EnvState(data=data, last_action=z((n, 12)), last_qvel=z((n, 12)), command=cmd,
                        cmd_timer=jnp.full((n,), self._cmd_steps, jnp.int32), push_timer=push, step=steps,
                        air_time=z((n, 4)), last_contact=jnp.zeros((n, 4), bool), level=levels, col=cols,
                        track_sum=z((n,)), track_n=jnp.zeros((n,), jnp.int32), key=sub[:, 1],
                        fresh=jnp.ones((n,), bool))

    @property
    def _cmd_steps(self) -> int:
        return int(round(self.cfg.env.command_resample_s / self.cfg.env.ctrl_dt))

    def reset(self, key, levels=None, randomize_episode_step: bool = True) -> EnvState:
        """All envs on fresh episodes; `levels` restores a curriculum state (resume)."""
        k1, k2, k3 = jax.random.split(key, 3)
        n = self.num_envs
        if levels is None:
            levels = jax.random.randint(k1, (n,), 0, min(self.cfg.curriculum.max_init_level, self.cfg.terrain.levels - 1) + 1)
        levels = jnp.asarray(levels, jnp.int32)
        if levels.shape != (n,):
            raise ValueError(f"levels has shape {levels.shape}, expected ({n},)")
        # spread episode ends over time so resets (and curriculum moves) do not come in waves
        steps = (jax.random.randint(k2, (n,), 0, self.episode_steps) if randomize_episode_step
                 else jnp.zeros((n,), jnp.int32))
        return self._reset_jit(self.heights, k3, levels, steps)

    # ---------------------------------------------------------------- observation
    def _ground_at(self, heights):
        """ground_at(x, y) -> the curriculum terrain's height (train.terrain_tiles.height_at on `heights`)."""
        return lambda x, y: height_at(heights, self.origin, self.terrain.resolution, x, y, jnp)

    def _observe(self, heights, data, command, last_action, key):
        clean = task.actor_obs(data.qpos, data.qvel, command, last_action, self._ground_at(heights), self.cfg.env, jnp)
        noise = jax.random.uniform(key, clean.shape, minval=-1.0, maxval=1.0) * self.noise_scale
        return clean + noise

    # ---------------------------------------------------------------- one control step
    def _env_step(self, model, heights, st: EnvState, action, dr):
        e, r, cc = self.cfg.env, self.cfg.reward, self.cfg.curriculum
        dt = e.ctrl_dt
        key, k_obs, k_push, k_cmd, k_reset, k_lvl = jax.random.split(st.key, 6)
        act = spec.clip_action(action, jnp)
        data = st.data.replace(ctrl=spec.action_to_target(act, jnp))
        feet0 = data.site_xpos[self.foot_sites]

        def substep(d, _):
            d = mjx.step(model, d)
            return d, (jnp.sum(jnp.square(d.actuator_force)), jnp.sum(jnp.abs(d.actuator_force * d.qvel[6:])))

        data, (tau2, power) = jax.lax.scan(substep, data, None, length=e.n_substeps)
        tau2, power = jnp.mean(tau2), jnp.mean(power)
        qpos, qvel = data.qpos, data.qvel
        feet1 = data.site_xpos[self.foot_sites]
        foot_vel = jnp.where(st.fresh, 0.0, (feet1 - feet0) / dt)
        foot_h = feet1[:, 2] - self._ground_at(heights)(feet1[:, 0], feet1[:, 1])
        dist = jnp.min(jnp.where(self.foot_slots, data._impl.contact.dist[:, None], jnp.inf), axis=0)
        contact = dist < e.contact_distance

        # --- rewards (train/task.py, shared with the C-MuJoCo backend) ---------------------
        track = spec.tracking_velocity(qpos, qvel, jnp)
        lin_b, ang_b = spec.base_velocity_body(qpos, qvel, jnp)
        grav = spec.projected_gravity(qpos, jnp)
        ground = self._ground_at(heights)(qpos[0], qpos[1])
        base_h = qpos[2] - ground
        cmd = st.command
        first_contact, air_now, air_time = task.air_time_update(st.air_time, contact, st.last_contact, dt, jnp)
        terms = task.reward_terms(r, e, task.RewardInputs(
            command=cmd, track=track, lin_body=lin_b, ang_body=ang_b, gravity_body=grav, base_height=base_h,
            torque_sq=tau2, power=power, action=act, last_action=st.last_action, joint_vel=qvel[6:],
            last_joint_vel=st.last_qvel, joint_dev=qpos[7:] - jnp.asarray(spec.DEFAULT_POSE), air_time=air_now,
            first_contact=first_contact, contact=contact, foot_vel=foot_vel, foot_height=foot_h), jnp)
        k_lin, _ = task.tracking_kernels(cmd, track, r.tracking_sigma, jnp)

        # --- termination -----------------------------------------------------------------
        finite = jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(qvel))
        clearance = None if e.body_fall_clearance is None else task.body_clearance(
            qpos, self.body_probes, self._ground_at(heights), jnp)
        fell = task.has_fallen(grav, base_h, finite, e, jnp, clearance)
        reward = task.step_reward(terms, finite, fell, r, dt, jnp)
        step = st.step + 1
        timeout = step >= self.episode_steps
        out = (jnp.abs(qpos[0]) > self.half_extent - 0.5) | (jnp.abs(qpos[1]) > self.half_extent - 0.5)
        done = fell | timeout | out
        time_out = done & ~fell

        # --- curriculum (at episode end) -------------------------------------------------
        track_sum = st.track_sum + jnp.where(finite, k_lin, 0.0)
        track_n = st.track_n + 1
        level = task.next_level(st.level, timeout, fell, done, track_sum / track_n, jax.random.uniform(k_lvl),
                                cc, self.cfg.terrain.levels, jnp)

        # --- commands and pushes (running episodes) --------------------------------------
        cmd_timer = st.cmd_timer - 1
        new_cmd = self._sample_command(k_cmd)
        command = jnp.where(cmd_timer <= 0, new_cmd, cmd)
        cmd_timer = jnp.where(cmd_timer <= 0, self._cmd_steps, cmd_timer)
        push_timer = st.push_timer - 1
        kp1, kp2 = jax.random.split(k_push)
        kick = jax.random.uniform(kp1, (2,), minval=-1.0, maxval=1.0) * self.cfg.randomization.push_velocity
        qvel = jnp.where(push_timer <= 0, qvel.at[0:2].add(kick), qvel)
        push_timer = jnp.where(push_timer <= 0, self._push_interval(kp2), push_timer)

        # --- auto-reset ------------------------------------------------------------------
        kr1, kr2 = jax.random.split(k_reset)
        col = jnp.where(done, jax.random.randint(kr1, (), 0, self.cfg.terrain.columns), st.col)
        q_new, cmd_new, push_new = self._reset_fields(heights, kr2, level, col)
        qpos = jnp.where(done, q_new, qpos)
        qvel = jnp.where(done, 0.0, qvel)
        data = data.replace(qpos=qpos, qvel=qvel,
                            ctrl=jnp.where(done, jnp.asarray(spec.DEFAULT_POSE), data.ctrl),
                            qacc_warmstart=jnp.where(done, 0.0, data.qacc_warmstart))
        last_action = jnp.where(done, 0.0, act)
        command = jnp.where(done, cmd_new, command)
        new = EnvState(
            data=data, last_action=last_action, last_qvel=jnp.where(done, 0.0, qvel[6:]), command=command,
            cmd_timer=jnp.where(done, self._cmd_steps, cmd_timer), push_timer=jnp.where(done, push_new, push_timer),
            step=jnp.where(done, 0, step), air_time=jnp.where(done, 0.0, air_time),
            last_contact=jnp.where(done, False, contact), level=level, col=col,
            track_sum=jnp.where(done, 0.0, track_sum), track_n=jnp.where(done, 0, track_n), key=key, fresh=done)
        obs = self._observe(heights, data, command, last_action, k_obs)
        h_now = qpos[2] - self._ground_at(heights)(qpos[0], qpos[1])
        priv = task.privileged_obs(qpos, qvel, h_now, contact, dr, jnp)
        metrics = {f"Reward/{k}": jnp.nan_to_num(v * dt) for k, v in terms.items()}
        metrics.update({
            "Metrics/err_v": jnp.nan_to_num(jnp.linalg.norm(cmd[:2] - track[:2])),
            "Metrics/err_wz": jnp.nan_to_num(jnp.abs(cmd[2] - track[2])),
            "Metrics/power_W": jnp.nan_to_num(power), "Metrics/fell": fell.astype(jnp.float32),
            "Metrics/base_height": jnp.nan_to_num(base_h),
        })
        if clearance is not None:
            metrics["Metrics/body_clearance"] = jnp.nan_to_num(clearance)
        return new, (obs, priv, reward, done, time_out, metrics)

    def _step_batch(self, model, heights, dr, state: EnvState, actions):
        new, (obs, priv, rew, done, tout, metrics) = jax.vmap(
            self._env_step, in_axes=(self.model_axes, None, 0, 0, 0))(model, heights, state, actions, dr)
        log = {k: jnp.mean(v) for k, v in metrics.items()}
        log["Metrics/reward"] = jnp.mean(rew)
        log["Curriculum/mean_level"] = jnp.mean(new.level.astype(jnp.float32))
        log["Curriculum/max_level"] = jnp.max(new.level).astype(jnp.float32)
        return new, StepOut(obs, priv, rew, done, tout, log)

    def step(self, state: EnvState, actions) -> tuple[EnvState, StepOut]:
        # committed like the state (no copy when already there): DLPack actions from torch and plain jnp
        # arrays then share one compiled step (and one persistent-cache entry)
        actions = jax.device_put(actions, self.device)
        return self._step_jit(self.model_batch, self.heights, self.dr, state, actions)

    def observe(self, state: EnvState) -> tuple[jax.Array, jax.Array]:
        """(actor obs, privileged obs) of the current state (noise included), without stepping."""
        def one(heights, st, dr):
            obs = self._observe(heights, st.data, st.command, st.last_action, st.key)
            q = st.data.qpos
            h = q[2] - self._ground_at(heights)(q[0], q[1])
            return obs, task.privileged_obs(q, st.data.qvel, h, st.last_contact, dr, jnp)
        return jax.jit(jax.vmap(one, in_axes=(None, 0, 0)))(self.heights, state, self.dr)
