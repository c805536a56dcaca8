"""Task of the locomotion training, shared by both physics backends: its model and its maths.

`train/mjx_env.py` (MJX on the GPU, one env per `jax.vmap` lane) and `train/mujoco_env.py` (C MuJoCo on
the CPU, numpy arrays with a leading (N,) axis) call the same functions here, so rewards, resets,
terminations and the curriculum cannot drift apart between them. Every function takes the array module
`xp` (numpy or jax.numpy), indexes feature axes from the end, and draws no random numbers itself:
uniform [0, 1) samples come in as arguments. Nothing here imports JAX, so the CPU backend runs without it.
"""
from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from scout_env.locomotion import spec
from scout_env.scene import build_spec
from train.config import CurriculumConfig, EnvConfig, RandomizationConfig, RewardConfig, TrainConfig
from train.terrain_tiles import height_at

FEET = tuple(f"{leg}_foot" for leg in spec.LEGS)
PRIVILEGED_DIM = 3 + 1 + 4 + 1 + 1 + 1  # clean lin vel, base height, foot contacts, friction, kp scale, payload

# footprint (4 feet + centre, base frame) whose highest ground point decides the spawn height
_FOOTPRINT_X = np.array([0.25, 0.25, -0.25, -0.25, 0.0], dtype=np.float32)
_FOOTPRINT_Y = np.array([0.15, -0.15, 0.15, -0.15, 0.0], dtype=np.float32)


def training_spec(cfg: TrainConfig, terrain) -> mujoco.MjSpec:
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
    return s


def build_training_model(cfg: TrainConfig, terrain) -> mujoco.MjModel:
    """The compiled `training_spec` (the same model on both backends)."""
    return training_spec(cfg, terrain).compile()


def command_from_uniform(u_cmd, u_zero, e: EnvConfig, xp=np):
    """Velocity command (..., 3) from uniforms u_cmd (..., 3) and u_zero (...,).

    Uniform over the command box of `spec`; axes below `small_command` snap to 0 (the planar pair
    together), and with probability `zero_command_prob` the whole command is zero (stand still).
    With probability `turn_in_place_prob` (the next slice of u_zero) the planar pair is zero: a turn in place.
    With probability `forward_command_prob` (the slice after that) the command is a forward arc, as the
    mission's pure pursuit sends: vy = 0, vx = u_cmd[0] * forward_vx_max, wz from the box.
    """
    lo, hi = xp.asarray(spec.COMMAND_LOW), xp.asarray(spec.COMMAND_HIGH)
    c = lo + u_cmd * (hi - lo)
    if e.forward_command_prob > 0:  # a Python branch: recipes without it keep their exact arithmetic
        start = e.zero_command_prob + e.turn_in_place_prob
        forward = ((u_zero >= start) & (u_zero < start + e.forward_command_prob))[..., None]
        arc = xp.concatenate([u_cmd[..., :1] * e.forward_vx_max, xp.zeros_like(c[..., 1:2]), c[..., 2:3]], axis=-1)
        c = xp.where(forward, arc, c)
    small_xy = xp.linalg.norm(c[..., :2], axis=-1, keepdims=True) < 2 * e.small_command
    small_wz = xp.abs(c[..., 2:3]) < e.small_command
    turn = ((u_zero >= e.zero_command_prob) & (u_zero < e.zero_command_prob + e.turn_in_place_prob))[..., None]
    c = xp.concatenate([xp.where(small_xy | turn, 0.0, c[..., :2]), xp.where(small_wz, 0.0, c[..., 2:3])], axis=-1)
    return xp.where((u_zero < e.zero_command_prob)[..., None], 0.0, c)


def push_interval_steps(u, rc: RandomizationConfig, ctrl_dt: float, xp=np):
    """Control steps until the next push, from a uniform u (...,)."""
    lo, hi = rc.push_interval_s
    return xp.round((lo + u * (hi - lo)) / ctrl_dt).astype(np.int32)


def spawn_qpos(home_qpos, centre_xy, u_xy, u_yaw, u_joints, heights, origin, resolution, e: EnvConfig, xp=np):
    """Reset configuration (..., 19): jittered tile centre, random yaw, feet `spawn_clearance` above the
    highest ground under the footprint, joints within +-0.05 rad of the home pose."""
    xy = centre_xy + (2.0 * u_xy - 1.0) * e.spawn_jitter
    yaw = (2.0 * u_yaw - 1.0) * np.pi
    c, s = xp.cos(yaw)[..., None], xp.sin(yaw)[..., None]
    fx, fy = xp.asarray(_FOOTPRINT_X), xp.asarray(_FOOTPRINT_Y)
    gx, gy = xy[..., 0:1] + c * fx - s * fy, xy[..., 1:2] + s * fx + c * fy
    ground = xp.max(height_at(heights, origin, resolution, gx, gy, xp), axis=-1)
    z = home_qpos[2] + ground + e.spawn_clearance
    quat = xp.stack([xp.cos(yaw / 2), xp.zeros_like(yaw), xp.zeros_like(yaw), xp.sin(yaw / 2)], axis=-1)
    joints = home_qpos[7:] + (2.0 * u_joints - 1.0) * 0.05
    return xp.concatenate([xy, z[..., None], quat, joints], axis=-1)


def air_time_update(air_time, contact, last_contact, dt: float, xp=np):
    """Feet air-time book-keeping (legged_gym): returns (first_contact, air_time incl. this step,
    air_time carried to the next step). Contact is OR-ed with the previous step's to filter flicker."""
    contact_f = contact | last_contact
    first_contact = (air_time > 0.0) & contact_f
    air_now = air_time + dt
    return first_contact, air_now, xp.where(contact_f, 0.0, air_now)


class RewardInputs(NamedTuple):
    """Per-step quantities the reward terms read; shapes (..., k) with the batch axes leading."""
    command: object        # (..., 3) vx, vy, wz commanded
    track: object          # (..., 3) measured vx, vy (yaw frame), wz (world)
    lin_body: object       # (..., 3) base linear velocity, body frame
    ang_body: object       # (..., 3) base angular velocity, body frame
    gravity_body: object   # (..., 3) projected gravity
    base_height: object    # (...,) base height over the ground under it
    torque_sq: object      # (...,) sum tau^2, mean over physics substeps
    power: object          # (...,) sum |tau qdot| (W), mean over physics substeps
    action: object         # (..., 12) clipped action
    last_action: object    # (..., 12)
    joint_vel: object      # (..., 12)
    last_joint_vel: object  # (..., 12)
    joint_dev: object      # (..., 12) q - default pose
    air_time: object       # (..., 4) air time incl. this step
    first_contact: object  # (..., 4) bool
    contact: object        # (..., 4) bool
    foot_vel: object       # (..., 4, 3) m/s over the control step
    foot_height: object    # (..., 4) foot site over the ground under it


def is_moving(command, e: EnvConfig, xp=np):
    """(...,) bool: the command asks for motion on some axis."""
    return (xp.linalg.norm(command[..., :2], axis=-1) > e.small_command) | (xp.abs(command[..., 2]) > e.small_command)


def tracking_kernels(command, track, sigma: float, xp=np):
    """(lin-vel kernel, yaw-rate kernel), exp(-err^2 / sigma) as in legged_gym / Playground."""
    k_lin = xp.exp(-xp.sum(xp.square(command[..., :2] - track[..., :2]), axis=-1) / sigma)
    k_ang = xp.exp(-xp.square(command[..., 2] - track[..., 2]) / sigma)
    return k_lin, k_ang


def reward_terms(r: RewardConfig, e: EnvConfig, x: RewardInputs, xp=np) -> dict:
    """Weighted reward terms per unit time (multiply by ctrl_dt and sum for the step reward)."""
    dt = e.ctrl_dt
    moving = is_moving(x.command, e, xp)
    k_lin, k_ang = tracking_kernels(x.command, x.track, r.tracking_sigma, xp)
    speed_xy = xp.linalg.norm(x.foot_vel[..., :2], axis=-1)
    return {
        "tracking_lin_vel": r.tracking_lin_vel * k_lin,
        "tracking_ang_vel": r.tracking_ang_vel * k_ang,
        "lin_vel_z": r.lin_vel_z * xp.square(x.lin_body[..., 2]),
        "ang_vel_xy": r.ang_vel_xy * xp.sum(xp.square(x.ang_body[..., :2]), axis=-1),
        "orientation": r.orientation * xp.sum(xp.square(x.gravity_body[..., :2]), axis=-1),
        "base_height": r.base_height * xp.square(x.base_height - r.base_height_target),
        "torques": r.torques * x.torque_sq,
        "energy": r.energy * x.power,
        "action_rate": r.action_rate * xp.sum(xp.square(x.action - x.last_action), axis=-1),
        "joint_acc": r.joint_acc * xp.sum(xp.square((x.joint_vel - x.last_joint_vel) / dt), axis=-1),
        "feet_air_time": r.feet_air_time * moving * xp.sum((x.air_time - r.air_time_target) * x.first_contact, axis=-1),
        "feet_slip": r.feet_slip * xp.sum(x.contact * xp.square(speed_xy), axis=-1),
        "feet_clearance": r.feet_clearance * moving * xp.sum(
            xp.maximum(r.feet_clearance_target - x.foot_height, 0.0) * xp.sqrt(speed_xy + 1e-9), axis=-1),
        "stand_still": r.stand_still * (~moving) * xp.sum(xp.abs(x.joint_dev), axis=-1),
        "pose": r.pose * xp.sum(xp.square(x.joint_dev), axis=-1),
    }


def step_reward(terms: dict, finite, fell, r: RewardConfig, dt: float, xp=np):
    """legged_gym's positive-only clipped sum (x dt), 0 for a non-finite state, plus the fall penalty."""
    total = xp.maximum(sum(terms.values()) * dt, 0.0)
    return xp.where(finite, total, 0.0) + r.termination * fell


class BodyProbes(NamedTuple):
    """Points standing for the trunk and head (`body_probes`), for `body_clearance`."""
    points: object   # (P, 3) m in the base frame
    offsets: object  # (P, 2) m horizontal world offset of the ground sample from the point (a sphere's ring)
    drops: object    # (P,) m from the point down to the body's surface above that sample


def body_probes(model, geoms=("trunk", "head"), box_grid=(9, 3), sphere_rings=(0.6, 1.0),
                ring_directions: int = 8) -> BodyProbes:
    """Probes for `geoms` of a MuJoCo model: a box's top and bottom faces sampled on a `box_grid` (x, y) grid,
    corners included (a rock under the middle of the trunk touches no corner; the Go2 trunk's 9 x 3 grid is 0.047 m
    apart, the DEMs' 0.05 m, as a 5 x 3 grid missed a rock between its points); a sphere by its lowest point and, on
    rings of `sphere_rings` x its radius, the ground beside it (a rock's flank meets the head off its bottom: the
    sphere's surface over a sample at horizontal distance rho is sqrt(r^2 - rho^2) under its centre). The trunk
    does not collide in MJX; these let both backends tell when it would touch the ground."""
    import mujoco

    points, offsets, drops = [], [], []
    for name in geoms:
        g = model.geom(name)
        if int(g.bodyid[0]) != 1:
            raise ValueError(f"geom {name!r} is on body {int(g.bodyid[0])}, not the base (1): probes are base-frame")
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, g.quat)
        rot = rot.reshape(3, 3)
        if g.type[0] == mujoco.mjtGeom.mjGEOM_BOX:
            u = np.array(np.meshgrid(np.linspace(-1, 1, box_grid[0]), np.linspace(-1, 1, box_grid[1]), [-1, 1],
                                     indexing="ij")).reshape(3, -1).T
            points += list(g.pos + (u * g.size) @ rot.T)
            offsets += [(0.0, 0.0)] * len(u)
            drops += [0.0] * len(u)
        elif g.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE:
            r = float(g.size[0])
            angles = 2 * np.pi * np.arange(ring_directions) / ring_directions
            rings = [(0.0, 0.0, r)] + [(k * r * np.cos(a), k * r * np.sin(a), r * np.sqrt(max(1.0 - k * k, 0.0)))
                                       for k in sphere_rings for a in angles]
            for ox, oy, drop in rings:
                points.append(g.pos.copy())
                offsets.append((ox, oy))
                drops.append(drop)
        else:
            raise ValueError(f"geom {name!r}: body probes know boxes and spheres only")
    return BodyProbes(np.asarray(points, np.float32), np.asarray(offsets, np.float32), np.asarray(drops, np.float32))


def body_clearance(qpos, probes: BodyProbes, ground_at, xp=np):
    """(...,) m: the least height of the body's surface over the ground at the probes' samples; < 0 is the body
    inside the terrain there. `ground_at(x, y)` -> terrain height."""
    world = qpos[..., None, 0:3] + spec.quat_rotate(qpos[..., None, 3:7], xp.asarray(probes.points), xp)
    xy = world[..., 0:2] + xp.asarray(probes.offsets)
    h = world[..., 2] - xp.asarray(probes.drops) - ground_at(xy[..., 0], xy[..., 1])
    return xp.min(h, axis=-1)


def has_fallen(gravity_body, base_height, finite, e: EnvConfig, xp=np, clearance=None):
    """Training termination: tilt over `fall_tilt_deg`, base clearance under `fall_height`, non-finite, or, with
    `e.body_fall_clearance` set, the trunk or head (`clearance`, from body_clearance) closer to the ground."""
    up_z = -gravity_body[..., 2]
    fell = (up_z < np.cos(np.deg2rad(e.fall_tilt_deg))) | (base_height < e.fall_height) | ~finite
    if e.body_fall_clearance is not None:
        if clearance is None:
            raise ValueError("EnvConfig.body_fall_clearance is set: has_fallen needs the body clearance")
        fell = fell | (clearance < e.body_fall_clearance)
    return fell


def next_level(level, timeout, fell, done, score, u_level, cc: CurriculumConfig, n_levels: int, xp=np):
    """legged_gym's curriculum at episode end: up after a survived episode with mean tracking kernel
    `score` > promote, down on a fall or score < demote; past the top, a random level (from u_level)."""
    up = timeout & ~fell & (score > cc.promote_score)
    down = fell | (score < cc.demote_score)
    new = level + xp.where(up, 1, 0) - xp.where(down & ~up, 1, 0)
    rand = xp.minimum((u_level * n_levels).astype(np.int32), n_levels - 1)
    new = xp.where(new >= n_levels, rand, xp.clip(new, 0, n_levels - 1))
    return xp.where(done, new, level)


def noise_scale_vector(rc: RandomizationConfig, height_scan: bool = False) -> np.ndarray:
    """Per-entry uniform noise amplitude of the actor observation (in observation units)."""
    v = np.zeros(spec.obs_dim(height_scan), dtype=np.float32)
    L = spec.obs_layout(height_scan)
    if height_scan:
        v[slice(*L["height_scan"])] = rc.noise_height_scan * spec.SCALE_HEIGHT_SCAN
    v[slice(*L["base_lin_vel"])] = rc.noise_lin_vel * spec.SCALE_LIN_VEL
    v[slice(*L["base_ang_vel"])] = rc.noise_ang_vel * spec.SCALE_ANG_VEL
    v[slice(*L["projected_gravity"])] = rc.noise_gravity
    v[slice(*L["joint_pos"])] = rc.noise_joint_pos
    v[slice(*L["joint_vel"])] = rc.noise_joint_vel * spec.SCALE_JOINT_VEL
    return v


def actor_obs(qpos, qvel, command, last_action, ground_at, e: EnvConfig, xp=np):
    """Clean actor observation (..., spec.obs_dim(e.height_scan)): spec.observation, then the height scan when on."""
    obs = spec.observation(qpos, qvel, command, last_action, xp)
    if not e.height_scan:
        return obs
    return xp.concatenate([obs, spec.height_scan(qpos, ground_at, xp).astype(obs.dtype)], axis=-1)


def privileged_obs(qpos, qvel, base_height, contact, dr, xp=np):
    """Critic-only observation: clean body-frame linear velocity, base height, foot contacts, randomisation."""
    lin, _ = spec.base_velocity_body(qpos, qvel, xp)
    return xp.concatenate([lin * spec.SCALE_LIN_VEL, base_height[..., None], contact.astype(np.float32), dr], axis=-1)
