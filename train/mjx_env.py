"""Batched Go2 velocity-tracking environment in MJX (JAX), for PPO training on the GPU.

Scene: `scout_env.scene.build_spec` (assets/go2.xml + hfield + gravity) on the tiled curriculum
terrain of `train.terrain_tiles`; for MJX speed only the four foot spheres touch the ground
(falls are detected from base height / tilt instead of body contacts). Observations and the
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
from scout_env.scene import build_spec
from train.config import TrainConfig
from train.terrain_tiles import build_curriculum_terrain, height_at, tile_centres

FEET = tuple(f"{leg}_foot" for leg in spec.LEGS)
PRIVILEGED_DIM = 3 + 1 + 4 + 1 + 1 + 1  # clean lin vel, base height, foot contacts, friction, kp scale, payload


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
    key: jax.Array           # (N, 2) per-env PRNG keys


class StepOut(NamedTuple):
    obs: jax.Array           # (N, OBS_DIM) noisy actor observation
    privileged: jax.Array    # (N, PRIVILEGED_DIM)
    reward: jax.Array        # (N,)
    done: jax.Array          # (N,) bool
    time_out: jax.Array      # (N,) bool (episode cut, not a fall)
    log: dict                # scalar means for TensorBoard


def build_training_model(cfg: TrainConfig, terrain) -> mujoco.MjModel:
    """Go2 + curriculum hfield + gravity; only `cfg.env.ground_contact_geoms` touch the ground."""
    s = build_spec(terrain, gravity=cfg.env.gravity)
    names = {g.name for g in s.geoms}
    missing = [n for n in cfg.env.ground_contact_geoms if n not in names]
    if missing or not set(FEET) <= set(cfg.env.ground_contact_geoms):
        raise ValueError(f"ground_contact_geoms {cfg.env.ground_contact_geoms}: must include {FEET}; unknown {missing}")
    for g in s.geoms:
        if g.name in cfg.env.ground_contact_geoms or g.name == "terrain":
            continue
        g.contype, g.conaffinity = 0, 0
    return s.compile()


def foot_contact_mask(mx: mjx.Model) -> np.ndarray:
    """(ncon, 4) bool: which MJX contact slots belong to which foot (slots are static per geom pair)."""
    d = jax.jit(mjx.collision)(mx, mjx.make_data(mx))  # slot -> geom pair is static; positions do not matter
    geom = np.asarray(d._impl.contact.geom)
    feet = [mjx.name2id(mx, mujoco.mjtObj.mjOBJ_GEOM, f) for f in FEET]
    mask = np.stack([(geom == f).any(axis=1) for f in feet], axis=1)
    if not mask.any(axis=0).all():
        raise RuntimeError(f"MJX contact slots miss a foot: geoms {geom.tolist()}, feet {feet}")
    return mask


def _noise_scale_vector(rc) -> np.ndarray:
    """Per-entry uniform noise amplitude of the actor observation (in observation units)."""
    v = np.zeros(spec.OBS_DIM, dtype=np.float32)
    L = spec.OBS_LAYOUT
    v[slice(*L["base_lin_vel"])] = rc.noise_lin_vel * spec.SCALE_LIN_VEL
    v[slice(*L["base_ang_vel"])] = rc.noise_ang_vel * spec.SCALE_ANG_VEL
    v[slice(*L["projected_gravity"])] = rc.noise_gravity
    v[slice(*L["joint_pos"])] = rc.noise_joint_pos
    v[slice(*L["joint_vel"])] = rc.noise_joint_vel * spec.SCALE_JOINT_VEL
    return v


class MjxLocomotionEnv:
    """N Go2 robots on the curriculum terrain; `step(state, action) -> (state, StepOut)`."""

    def __init__(self, cfg: TrainConfig, num_envs: int, seed: int = 0, terrain_seed: int = 0):
        if num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} must be >= 1")
        self.cfg = cfg
        self.num_envs = num_envs
        self.terrain = build_curriculum_terrain(cfg.terrain, seed=terrain_seed)
        self.mj_model = build_training_model(cfg, self.terrain)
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
        self.home_qpos = jnp.asarray(m.key("home").qpos, dtype=jnp.float32)
        self.heights = jnp.asarray(self.terrain.heights)
        self.centres = jnp.asarray(tile_centres(cfg.terrain))
        self.origin = tuple(float(o) for o in self.terrain.origin)
        self.noise_scale = jnp.asarray(_noise_scale_vector(cfg.randomization))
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
        e = self.cfg.env
        k1, k2 = jax.random.split(key)
        c = jax.random.uniform(k1, (3,), minval=jnp.asarray(spec.COMMAND_LOW), maxval=jnp.asarray(spec.COMMAND_HIGH))
        small_xy = jnp.linalg.norm(c[:2]) < 2 * e.small_command
        c = c.at[:2].set(jnp.where(small_xy, 0.0, c[:2]))
        c = c.at[2].set(jnp.where(jnp.abs(c[2]) < e.small_command, 0.0, c[2]))
        return jnp.where(jax.random.uniform(k2) < e.zero_command_prob, jnp.zeros(3), c)

    def _push_interval(self, key):
        lo, hi = self.cfg.randomization.push_interval_s
        return jnp.round(jax.random.uniform(key, (), minval=lo, maxval=hi) / self.cfg.env.ctrl_dt).astype(jnp.int32)

    def _spawn_qpos(self, heights, key, level, col):
        e = self.cfg.env
        k1, k2, k3 = jax.random.split(key, 3)
        xy = self.centres[level, col] + jax.random.uniform(k1, (2,), minval=-e.spawn_jitter, maxval=e.spawn_jitter)
        yaw = jax.random.uniform(k2, (), minval=-jnp.pi, maxval=jnp.pi)
        # highest ground under the footprint (4 feet + centre) decides the spawn height
        fx = jnp.array([0.25, 0.25, -0.25, -0.25, 0.0])
        fy = jnp.array([0.15, -0.15, 0.15, -0.15, 0.0])
        c, s = jnp.cos(yaw), jnp.sin(yaw)
        gx, gy = xy[0] + c * fx - s * fy, xy[1] + s * fx + c * fy
        ground = jnp.max(height_at(heights, self.origin, self.terrain.resolution, gx, gy, jnp))
        q = self.home_qpos
        q = q.at[0:2].set(xy).at[2].add(ground + e.spawn_clearance)
        q = q.at[3:7].set(jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)]))
        q = q.at[7:].add(jax.random.uniform(k3, (12,), minval=-0.05, maxval=0.05))
        return q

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
                        track_sum=z((n,)), key=sub[:, 1])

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
    def _observe(self, data, command, last_action, key):
        clean = spec.observation(data.qpos, data.qvel, command, last_action, jnp)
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
        foot_vel = (feet1 - feet0) / dt
        foot_h = feet1[:, 2] - height_at(heights, self.origin, self.terrain.resolution, feet1[:, 0], feet1[:, 1], jnp)
        dist = jnp.min(jnp.where(self.foot_slots, data._impl.contact.dist[:, None], jnp.inf), axis=0)
        contact = dist < e.contact_distance

        # --- rewards ---------------------------------------------------------------------
        track = spec.tracking_velocity(qpos, qvel, jnp)
        lin_b, ang_b = spec.base_velocity_body(qpos, qvel, jnp)
        grav = spec.projected_gravity(qpos, jnp)
        ground = height_at(heights, self.origin, self.terrain.resolution, qpos[0], qpos[1], jnp)
        base_h = qpos[2] - ground
        cmd = st.command
        moving = (jnp.linalg.norm(cmd[:2]) > e.small_command) | (jnp.abs(cmd[2]) > e.small_command)
        k_lin = jnp.exp(-jnp.sum(jnp.square(cmd[:2] - track[:2])) / r.tracking_sigma)
        k_ang = jnp.exp(-jnp.square(cmd[2] - track[2]) / r.tracking_sigma)
        contact_f = contact | st.last_contact
        first_contact = (st.air_time > 0.0) & contact_f
        air_time = st.air_time + dt
        dq = qpos[7:] - jnp.asarray(spec.DEFAULT_POSE)
        terms = {
            "tracking_lin_vel": r.tracking_lin_vel * k_lin,
            "tracking_ang_vel": r.tracking_ang_vel * k_ang,
            "lin_vel_z": r.lin_vel_z * jnp.square(lin_b[2]),
            "ang_vel_xy": r.ang_vel_xy * jnp.sum(jnp.square(ang_b[:2])),
            "orientation": r.orientation * jnp.sum(jnp.square(grav[:2])),
            "base_height": r.base_height * jnp.square(base_h - r.base_height_target),
            "torques": r.torques * tau2,
            "energy": r.energy * power,
            "action_rate": r.action_rate * jnp.sum(jnp.square(act - st.last_action)),
            "joint_acc": r.joint_acc * jnp.sum(jnp.square((qvel[6:] - st.last_qvel) / dt)),
            "feet_air_time": r.feet_air_time * moving * jnp.sum((air_time - r.air_time_target) * first_contact),
            "feet_slip": r.feet_slip * jnp.sum(contact * jnp.sum(jnp.square(foot_vel[:, :2]), axis=-1)),
            "feet_clearance": r.feet_clearance * moving * jnp.sum(
                jnp.maximum(r.feet_clearance_target - foot_h, 0.0)
                * jnp.sqrt(jnp.linalg.norm(foot_vel[:, :2], axis=-1) + 1e-9)),
            "stand_still": r.stand_still * (~moving) * jnp.sum(jnp.abs(dq)),
            "pose": r.pose * jnp.sum(jnp.square(dq)),
        }
        total = sum(terms.values()) * dt
        reward = jnp.maximum(total, 0.0)
        air_time = jnp.where(contact_f, 0.0, air_time)

        # --- termination -----------------------------------------------------------------
        finite = jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(qvel))
        up_z = -grav[2]
        fell = (up_z < np.cos(np.deg2rad(e.fall_tilt_deg))) | (base_h < e.fall_height) | ~finite
        step = st.step + 1
        timeout = step >= self.episode_steps
        out = (jnp.abs(qpos[0]) > self.half_extent - 0.5) | (jnp.abs(qpos[1]) > self.half_extent - 0.5)
        done = fell | timeout | out
        time_out = done & ~fell
        reward = jnp.where(finite, reward, 0.0) + r.termination * fell

        # --- curriculum (at episode end) -------------------------------------------------
        track_sum = st.track_sum + jnp.where(finite, k_lin, 0.0)
        score = track_sum / step
        up = timeout & ~fell & (score > cc.promote_score)
        down = fell | (score < cc.demote_score)
        level = st.level + jnp.where(up, 1, 0) - jnp.where(down & ~up, 1, 0)
        nl = self.cfg.terrain.levels
        level = jnp.where(level >= nl, jax.random.randint(k_lvl, (), 0, nl), jnp.clip(level, 0, nl - 1))
        level = jnp.where(done, level, st.level)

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
            track_sum=jnp.where(done, 0.0, track_sum), key=key)
        obs = self._observe(data, command, last_action, k_obs)
        lin_clean, _ = spec.base_velocity_body(qpos, qvel, jnp)
        h_now = qpos[2] - height_at(heights, self.origin, self.terrain.resolution, qpos[0], qpos[1], jnp)
        priv = jnp.concatenate([lin_clean * spec.SCALE_LIN_VEL, h_now[None], contact.astype(jnp.float32), dr])
        metrics = {f"Reward/{k}": jnp.nan_to_num(v * dt) for k, v in terms.items()}
        metrics.update({
            "Metrics/err_v": jnp.nan_to_num(jnp.linalg.norm(cmd[:2] - track[:2])),
            "Metrics/err_wz": jnp.nan_to_num(jnp.abs(cmd[2] - track[2])),
            "Metrics/power_W": jnp.nan_to_num(power), "Metrics/fell": fell.astype(jnp.float32),
            "Metrics/base_height": jnp.nan_to_num(base_h),
        })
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
        return self._step_jit(self.model_batch, self.heights, self.dr, state, actions)

    def observe(self, state: EnvState) -> tuple[jax.Array, jax.Array]:
        """(actor obs, privileged obs) of the current state (noise included), without stepping."""
        def one(heights, st, dr):
            obs = self._observe(st.data, st.command, st.last_action, st.key)
            lin, _ = spec.base_velocity_body(st.data.qpos, st.data.qvel, jnp)
            q = st.data.qpos
            h = q[2] - height_at(heights, self.origin, self.terrain.resolution, q[0], q[1], jnp)
            priv = jnp.concatenate([lin * spec.SCALE_LIN_VEL, h[None], st.last_contact.astype(jnp.float32), dr])
            return obs, priv
        return jax.jit(jax.vmap(one, in_axes=(None, 0, 0)))(self.heights, state, self.dr)
