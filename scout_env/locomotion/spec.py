"""Observation / action conventions of the learned locomotion policy: one source of truth.

Used by the MJX trainer (jax arrays, vmapped over environments) and by the CPU runner
(numpy arrays, one robot). Every function takes the array module `xp` (numpy or jax.numpy)
and only uses operations both share, so the two sides cannot drift apart.

State comes from MuJoCo's generalised coordinates of the Go2 free joint:
  qpos = [x, y, z, qw, qx, qy, qz, 12 joint angles], qvel = [v_world(3), w_body(3), 12 joint rates]
(MuJoCo's free joint has its linear velocity in the world frame, its angular velocity in the body frame.)
The base frame equals the `imu` site frame up to a translation, so these are the IMU's gyro,
orientation and (base-origin) velocity.
"""
from __future__ import annotations

import numpy as np

LEGS = ("FL", "FR", "RL", "RR")
JOINT_NAMES = tuple(f"{leg}_{j}_joint" for leg in LEGS for j in ("hip", "thigh", "calf"))
NUM_ACTIONS = 12
# Home pose of assets/go2.xml (keyframe `home`), leg order FL, FR, RL, RR, joints hip, thigh, calf.
DEFAULT_POSE = np.array([0.0, 0.9, -1.8] * 4, dtype=np.float32)
ACTION_SCALE = 0.25  # rad per unit action; legged_gym's value for position-controlled quadrupeds
ACTION_CLIP = 10.0   # |action| bound before scaling (2.5 rad): only guards against runaway outputs

# Velocity commands (issue #3): vx, vy in m/s, wz in rad/s, in the base yaw frame.
COMMAND_LOW = np.array([-0.6, -0.4, -1.0], dtype=np.float32)
COMMAND_HIGH = np.array([0.8, 0.4, 1.0], dtype=np.float32)
# |v_xy| (m/s) and |wz| (rad/s) below which a command axis counts as zero: the trainer's EnvConfig.small_command
# default, so a command the policy was taught to stand (or turn in place) on is classed that way
COMMAND_AT_REST = 0.05
MOTIONS = ("walking", "turning", "standing")  # the classes of motion_of_command


def motion_of_command(vx: float, vy: float, wz: float, at_rest: float = COMMAND_AT_REST) -> str:
    """'walking' (a planar velocity), 'turning' (in place: yaw rate alone) or 'standing' (all zero)."""
    if vx * vx + vy * vy >= at_rest * at_rest:
        return "walking"
    return "turning" if abs(wz) >= at_rest else "standing"


def as_written(values) -> list[float]:
    """float32 values as the decimals they were written as (-0.6, not -0.6000000238): for messages and for
    float64 limits that must clip to the same numbers as the literals did."""
    return [float(f"{v:.6g}") for v in np.asarray(values)]

# Observation scales: bring each term to O(1) before the learned normaliser (legged_gym scales).
SCALE_LIN_VEL = 2.0
SCALE_ANG_VEL = 0.25
SCALE_JOINT_VEL = 0.05
SCALE_COMMAND = np.array([2.0, 2.0, 0.25], dtype=np.float32)

# name -> (start, stop) in the flat actor observation
OBS_LAYOUT = {
    "base_lin_vel": (0, 3),       # body frame, m/s * SCALE_LIN_VEL
    "base_ang_vel": (3, 6),       # body frame, rad/s * SCALE_ANG_VEL
    "projected_gravity": (6, 9),  # unit gravity direction in the body frame
    "command": (9, 12),           # (vx, vy, wz) * SCALE_COMMAND
    "joint_pos": (12, 24),        # q - DEFAULT_POSE, rad
    "joint_vel": (24, 36),        # qdot * SCALE_JOINT_VEL
    "last_action": (36, 48),      # previous (clipped) policy output
}
OBS_DIM = 48

# Optional terrain input (beyond the paper; legged_gym's "measured heights" on rough terrain; off in runs 1-4): the
# ground's height under a grid around the base, in its yaw frame, appended to the observation as "height_scan".
# The Go2's feet stand at x +-0.19, y +-0.14 m; the grid reaches 0.6 m ahead (a stride and a half at the mission's
# 0.6 m/s), 0.3 m behind and to each side (turns near rocks), 0.1 m apart: a 0.15 m rock covers 2-3 points.
HEIGHT_SCAN_X = tuple(round(-0.3 + 0.1 * i, 1) for i in range(10))  # m, forward in the base yaw frame
HEIGHT_SCAN_Y = tuple(round(-0.3 + 0.1 * i, 1) for i in range(7))   # m, left
HEIGHT_SCAN_DIM = len(HEIGHT_SCAN_X) * len(HEIGHT_SCAN_Y)
# value = clip(base z - ground - HEIGHT_SCAN_OFFSET, +-HEIGHT_SCAN_CLIP) * SCALE_HEIGHT_SCAN: 0 on flat ground at
# the home pose's 0.27 m base height (RewardConfig.base_height_target), +-1 m covers the curriculum's steps and
# crater walls within the grid, and legged_gym's scale 5 brings a 0.15 m rock to 0.75
HEIGHT_SCAN_OFFSET = 0.27
HEIGHT_SCAN_CLIP = 1.0
SCALE_HEIGHT_SCAN = 5.0
OBS_LAYOUT_HEIGHT_SCAN = {**OBS_LAYOUT, "height_scan": (OBS_DIM, OBS_DIM + HEIGHT_SCAN_DIM)}
_SCAN_X, _SCAN_Y = (a.ravel().astype(np.float32) for a in np.meshgrid(HEIGHT_SCAN_X, HEIGHT_SCAN_Y, indexing="ij"))


def obs_dim(height_scan: bool = False) -> int:
    """Size of the actor observation, with or without the height scan."""
    return OBS_DIM + (HEIGHT_SCAN_DIM if height_scan else 0)


def obs_layout(height_scan: bool = False) -> dict:
    """name -> (start, stop) of the actor observation, with or without the height scan."""
    return OBS_LAYOUT_HEIGHT_SCAN if height_scan else OBS_LAYOUT


def height_scan_points(qpos, xp=np):
    """World (x, y) of the scan grid, each (..., HEIGHT_SCAN_DIM), from the base position and heading in qpos."""
    yaw = base_yaw(qpos[..., 3:7], xp)[..., None]
    c, s = xp.cos(yaw), xp.sin(yaw)
    px, py = xp.asarray(_SCAN_X), xp.asarray(_SCAN_Y)
    return qpos[..., 0:1] + c * px - s * py, qpos[..., 1:2] + s * px + c * py


def height_scan(qpos, ground_at, xp=np):
    """The "height_scan" observation (..., HEIGHT_SCAN_DIM): base height over the ground at each grid point, less
    HEIGHT_SCAN_OFFSET, clipped and scaled. `ground_at(x, y)` -> terrain height (arrays of any shape)."""
    x, y = height_scan_points(qpos, xp)
    rel = qpos[..., 2:3] - ground_at(x, y) - HEIGHT_SCAN_OFFSET
    return xp.clip(rel, -HEIGHT_SCAN_CLIP, HEIGHT_SCAN_CLIP) * SCALE_HEIGHT_SCAN


def quat_rotate_inverse(quat_wxyz, v, xp=np):
    """Rotate world vector(s) `v` into the frame of unit quaternion `quat_wxyz` (R^T v)."""
    w = quat_wxyz[..., 0:1]
    u = quat_wxyz[..., 1:4]
    # R^T v = v (2w^2 - 1) - 2w (u x v) + 2u (u . v)
    uv = xp.sum(u * v, axis=-1, keepdims=True)
    return v * (2.0 * w * w - 1.0) - 2.0 * w * xp.cross(u, v) + 2.0 * u * uv


def quat_rotate(quat_wxyz, v, xp=np):
    """Rotate body-frame vector(s) `v` into the world by unit quaternion `quat_wxyz` (R v)."""
    w = quat_wxyz[..., 0:1]
    u = quat_wxyz[..., 1:4]
    # R v = v (2w^2 - 1) + 2w (u x v) + 2u (u . v)
    uv = xp.sum(u * v, axis=-1, keepdims=True)
    return v * (2.0 * w * w - 1.0) + 2.0 * w * xp.cross(u, v) + 2.0 * u * uv


def base_yaw(quat_wxyz, xp=np):
    """Heading (...,) rad of unit quaternion(s): the yaw of its z-y-x Euler angles."""
    w, x, y, z = (quat_wxyz[..., i] for i in range(4))
    return xp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_rotate_inverse(quat_wxyz, v, xp=np):
    """World vector(s) `v` (..., 3) expressed in the base *yaw* frame (heading only, no tilt)."""
    yaw = base_yaw(quat_wxyz, xp)
    c, s = xp.cos(yaw), xp.sin(yaw)
    return xp.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1], v[..., 2]], axis=-1)


def base_velocity_body(qpos, qvel, xp=np):
    """(linear velocity in the body frame, angular velocity in the body frame)."""
    return quat_rotate_inverse(qpos[..., 3:7], qvel[..., 0:3], xp), qvel[..., 3:6]


def projected_gravity(qpos, xp=np):
    """Unit gravity direction (0, 0, -1) seen in the body frame."""
    g = xp.zeros_like(qpos[..., 0:3]) + xp.asarray(np.array([0.0, 0.0, -1.0], dtype=np.float32))
    return quat_rotate_inverse(qpos[..., 3:7], g, xp)


def tracking_velocity(qpos, qvel, xp=np):
    """(vx, vy, wz) the command is compared with: planar base velocity in the yaw frame, world yaw rate."""
    v_yaw = yaw_rotate_inverse(qpos[..., 3:7], qvel[..., 0:3], xp)
    # world-frame angular velocity = R w_body; its z component is the yaw rate
    w_world_z = _rotate_z_component(qpos[..., 3:7], qvel[..., 3:6], xp)
    return xp.stack([v_yaw[..., 0], v_yaw[..., 1], w_world_z], axis=-1)


def _rotate_z_component(q, v, xp=np):
    """z component of R(q) v for unit quaternion q = (w, x, y, z)."""
    w, x, y, z = (q[..., i] for i in range(4))
    return (2.0 * (x * z - w * y)) * v[..., 0] + (2.0 * (y * z + w * x)) * v[..., 1] + \
        (1.0 - 2.0 * (x * x + y * y)) * v[..., 2]


def observation(qpos, qvel, command, last_action, xp=np):
    """Actor observation (OBS_DIM,) from MuJoCo state; layout in OBS_LAYOUT.

    qpos (..., 19), qvel (..., 18), command (..., 3), last_action (..., 12).
    """
    lin, ang = base_velocity_body(qpos, qvel, xp)
    parts = [
        lin * SCALE_LIN_VEL,
        ang * SCALE_ANG_VEL,
        projected_gravity(qpos, xp),
        command * xp.asarray(SCALE_COMMAND),
        qpos[..., 7:19] - xp.asarray(DEFAULT_POSE),
        qvel[..., 6:18] * SCALE_JOINT_VEL,
        last_action,
    ]
    return xp.concatenate(parts, axis=-1)


def clip_action(action, xp=np):
    """Bound raw policy outputs; the clipped action is what enters the next observation."""
    return xp.clip(action, -ACTION_CLIP, ACTION_CLIP)


def action_to_target(action, xp=np):
    """Joint position targets (12,) for the position servos: default pose + scale * clipped action."""
    return xp.asarray(DEFAULT_POSE) + ACTION_SCALE * clip_action(action, xp)
