"""TEST DOUBLE — a kinematic scout: the base follows the commanded velocity exactly, no legs, no physics.

For fast tests of mapping, exploration and planning only. Nothing in `eval/` or the README
uses it: every reported figure comes from the learned policy in full physics
(`ScoutLocomotion-v0`). Its `info` carries the same pose / sensor keys as the real env, and
zeros (with `proprio_valid=False`) where only legs could produce a value.
"""
from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np

from scout_env.envs.locomotion import (COMMAND_HIGH, COMMAND_LOW, OBS_DIM, LocomotionConfig, check_command,
                                      reset_pose_option)
from scout_env.scene import asset_path, resolve_gravity
from scout_env.sensors import DepthSensor

BASE_HEIGHT = 0.30  # m above the terrain, about the Go2's walking height


class KinematicScoutTestDouble(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, terrain, gravity="moon", config: LocomotionConfig = LocomotionConfig(), sensor_noise=True):
        self.terrain = terrain
        self.config = config
        self.gravity = resolve_gravity(gravity)
        robot = mujoco.MjModel.from_xml_path(str(asset_path("go2.xml")))
        self.mass = float(robot.body_subtreemass[1])
        site = robot.site("depth_camera")
        self._cam_pos_body = site.pos.copy()
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, site.quat)
        self._cam_rot_body = rot.reshape(3, 3)
        self.depth = DepthSensor(terrain, config.depth)
        self.sensor_noise = sensor_noise
        self._depth_every = max(1, int(round(1.0 / (config.depth.rate_hz * config.control_dt))))
        self.action_space = gym.spaces.Box(COMMAND_LOW, COMMAND_HIGH, dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
        self.pose = np.zeros(3)
        self.time = 0.0
        self._k = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        pose = reset_pose_option(options)
        self.pose = np.array(pose if pose is not None else (0.0, 0.0, 0.0), dtype=np.float64)
        self.time, self._k = 0.0, 0
        return np.zeros(OBS_DIM, np.float32), self._info(np.zeros(3), 0.0, True)

    def respawn(self, pose) -> dict:
        """Place the base at pose (x, y, yaw), keeping the clock (mirrors ScoutLocomotionEnv.respawn)."""
        self.pose = np.array(pose, dtype=np.float64)
        return self._info(np.zeros(3), 0.0, False)

    def step(self, action):
        cmd = check_command(action)
        x, y, yaw = self.pose
        dt = self.config.control_dt
        c, s = np.cos(yaw), np.sin(yaw)
        self.pose = np.array([x + dt * (c * cmd[0] - s * cmd[1]), y + dt * (s * cmd[0] + c * cmd[1]),
                              np.arctan2(np.sin(yaw + dt * cmd[2]), np.cos(yaw + dt * cmd[2]))])
        self.time += dt
        self._k += 1
        inside = bool(self.terrain.contains(self.pose[:1], self.pose[1:2])[0])
        info = self._info(cmd, float(np.hypot(*(self.pose[:2] - (x, y)))), self._k % self._depth_every == 0)
        return np.zeros(OBS_DIM, np.float32), 0.0, not inside, False, info

    def base_frame(self):
        x, y, yaw = self.pose
        z = float(self.terrain.height_at(np.array([x]), np.array([y]))[0]) + BASE_HEIGHT
        c, s = np.cos(yaw), np.sin(yaw)
        return np.array([x, y, z]), np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def _info(self, cmd, distance, sensor_frame):
        p, R = self.base_frame()
        yaw = self.pose[2]
        info = {"sim_time": self.time, "base_pos": p, "base_quat": np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]),
                "base_yaw": float(yaw), "command": cmd, "base_vel_yaw_frame": np.array([cmd[0], cmd[1], 0.0]), "distance_m": distance, "fallen": False, "fall_reason": None,
                "controller": "kinematic-test-double", "proprio_valid": False, "sensor_frame": sensor_frame,
                "mass": self.mass, "gravity": self.gravity, "energy_abs_J": 0.0}
        if sensor_frame:
            cam_pos, cam_rot = p + R @ self._cam_pos_body, R @ self._cam_rot_body
            pts, depth, n_invalid = self.depth.capture(cam_pos, cam_rot, self.np_random if self.sensor_noise else None,
                                                   keep_invalid=True)
            info.update(points_body=((pts - p) @ R).astype(np.float32), depth=depth.astype(np.float32),
                        camera_pos=cam_pos, depth_invalid=n_invalid)
        return info
