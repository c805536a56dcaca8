"""`scout_env/ScoutLocomotion-v0`: the Go2 scout on lunar terrain, driven by base velocity commands.

Action: a command (vx, vy, wz) in the base yaw frame, within `COMMAND_LOW`/`COMMAND_HIGH`.
One step = one 50 Hz control period of the low-level controller (the learned policy by default;
a PD stance hold that does not walk when `controller="stance"`), i.e. 5 physics steps of 4 ms.
Observation: proprioception only (layout in `OBS_LAYOUT`). Ground truth and the depth sensor's
point cloud (on sensor frames) travel in `info`.
"""
from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass, field

import gymnasium as gym
import mujoco
import numpy as np

# Command limits of the learned policy (issue #3): one source of truth with the trainer.
from scout_env.locomotion.spec import COMMAND_HIGH, COMMAND_LOW, as_written
from scout_env.scene import GRAVITY, build_model, resolve_gravity
from scout_env.sensors import DepthSensor, DepthSensorConfig, ProprioSensors
from scout_env.sensors.proprio import LEGS
from scout_env.validation import check_numbers

# The env's own observation: raw sensor read-outs (52). The policy's observation is another vector (48:
# scaled, joint positions relative to the home pose, last action; scout_env.locomotion.spec.OBS_LAYOUT),
# which the controller builds from the MuJoCo state itself.
OBS_LAYOUT = {  # name -> (start, stop) in the flat observation vector
    "gyro": (0, 3), "accelerometer": (3, 6), "projected_gravity": (6, 9), "joint_pos": (9, 21),
    "joint_vel": (21, 33), "joint_torque": (33, 45), "foot_contact": (45, 49), "command": (49, 52),
}
OBS_DIM = 52
_DOWN = np.array([0.0, 0.0, -1.0])  # gravity direction in the world
_DOWN.flags.writeable = False
_SITE = mujoco.mjtObj.mjOBJ_SITE


@dataclass(frozen=True)
class LocomotionConfig:
    control_dt: float = 0.02          # 50 Hz, the policy's control rate (issue #3)
    fall_tilt_deg: float = 60.0       # base tilt beyond which the robot cannot recover
    # a fall is also the trunk or head touching the ground (terrain or a rock). Base clearance over the ground
    # (session 1's test, < 0.12 m) also fired when the legs straddled a rock and the trunk was still free.
    fall_contact_geoms: tuple[str, ...] = ("trunk", "head")
    spawn_clearance: float = 0.02     # m between feet and ground at reset (home pose feet at z_base - 0.27)
    spawn_radius: float = 8.0         # m around the DEM centre for random resets
    spawn_max_slope_deg: float = 12.0  # random resets avoid steep ground and rocks
    depth: DepthSensorConfig = field(default_factory=DepthSensorConfig)

    def __post_init__(self):
        check_numbers(self, positive=("control_dt", "spawn_radius", "fall_tilt_deg", "spawn_max_slope_deg"),
                      non_negative=("spawn_clearance",))
        g = self.fall_contact_geoms
        if isinstance(g, str) or not all(isinstance(n, str) for n in g):  # "trunk" would be read letter by letter
            raise ValueError(f"LocomotionConfig.fall_contact_geoms={g!r}: must be a tuple of geom names, "
                             f"e.g. ('trunk', 'head')")
        for name, hi in (("fall_tilt_deg", 180.0), ("spawn_max_slope_deg", 90.0)):
            v = getattr(self, name)
            if not v <= hi:
                raise ValueError(f"LocomotionConfig.{name}={v!r}: must be in (0, {hi}] deg")
        ratio = 1.0 / (self.depth.rate_hz * self.control_dt)  # control steps per depth frame
        if ratio < 1 - 1e-6 or abs(ratio - round(ratio)) > 1e-6:
            rates = ", ".join(f"{1.0 / (k * self.control_dt):g}" for k in (1, 2, 4, 5, 10))
            raise ValueError(f"LocomotionConfig.depth.rate_hz={self.depth.rate_hz!r} with control_dt={self.control_dt!r}: "
                             f"a depth frame comes every k-th control step, so the rate must be "
                             f"{1 / self.control_dt:g} Hz / k (e.g. {rates} Hz)")


# check_command's tolerant default limits, as Python floats of numpy's arithmetic on the limit arrays
_DEFAULT_BOUNDS = ((COMMAND_LOW - 1e-6).tolist(), (COMMAND_HIGH + 1e-6).tolist())


def check_command(command, low=COMMAND_LOW, high=COMMAND_HIGH) -> np.ndarray:
    """Validate a (vx, vy, wz) command; raise ValueError naming the bad value and the limits."""
    if isinstance(command, (str, bytes, dict)) or (isinstance(command, (list, tuple))
                                                    and any(v is None or isinstance(v, (str, bytes)) for v in command)):
        raise ValueError(f"command {command!r}: expected three numbers (vx, vy, wz) in m/s, m/s, rad/s")
    try:
        c = np.asarray(command, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"command {command!r}: expected three numbers (vx, vy, wz) in m/s, m/s, rad/s") from e
    if c.shape != (3,):
        raise ValueError(f"command {command!r}: expected shape (3,) = (vx, vy, wz), got shape {c.shape}")
    if low is COMMAND_LOW and high is COMMAND_HIGH:  # every control step: one test in Python floats
        (vx, vy, wz), (lx, ly, lw), (hx, hy, hw) = c.tolist(), *_DEFAULT_BOUNDS
        if lx <= vx <= hx and ly <= vy <= hy and lw <= wz <= hw:  # False for NaN and inf as well
            return c
    lo, hi = as_written(low), as_written(high)  # no float32 digits in the message
    if not np.all(np.isfinite(c)):
        raise ValueError(f"command {c.tolist()} contains NaN/inf; limits are low={lo} high={hi}")
    bad = (c < low - 1e-6) | (c > high + 1e-6)
    if bad.any():
        names = np.array(["vx", "vy", "wz"])[bad]
        raise ValueError(f"command {c.tolist()} out of range for {names.tolist()}: "
                         f"allowed vx in [{lo[0]}, {hi[0]}] m/s, vy in [{lo[1]}, {hi[1]}] m/s, "
                         f"wz in [{lo[2]}, {hi[2]}] rad/s")
    return c


def make_controller(controller, gravity: float):
    """'policy' | 'stance' | an object with reset(model, data) and compute(model, data, command)."""
    if not isinstance(controller, str):
        return controller
    from scout_env.locomotion import policy as pol  # torch import only when a controller is built
    if controller == "stance":
        return pol.StanceController()
    if controller == "policy":
        return pol.load_policy(gravity=pol.shipped_policy_for(gravity))
    raise ValueError(f"controller={controller!r}: expected 'policy', 'stance' or a controller object")


def fall_geom_ids(model, names=LocomotionConfig.fall_contact_geoms) -> np.ndarray:
    return np.array([model.geom(g).id for g in names], dtype=np.int64)


@functools.lru_cache(maxsize=8)
def _cos_deg(deg: float) -> float:
    return float(np.cos(np.deg2rad(deg)))


def fall_reason(model, data, body_geoms: np.ndarray,
                max_tilt_deg: float = LocomotionConfig.fall_tilt_deg) -> str | None:
    """Why the robot counts as fallen: 'non-finite', 'tilt' (base z axis beyond `max_tilt_deg` from vertical),
    'body contact' (a `body_geoms` geom touching a world geom: terrain or rock), or None."""
    if not np.isfinite(data.qpos).all():
        return "non-finite"
    if data.xmat[1, 8] < _cos_deg(max_tilt_deg):  # R[2, 2]: z of the base z axis
        return "tilt"
    if data.ncon:
        # a handful of contacts every control step: Python ints beat numpy's per-call overhead
        mine, body = set(body_geoms.tolist()), model.geom_bodyid
        for g1, g2 in data.contact.geom[: data.ncon].tolist():
            if (g1 in mine and body[g2] == 0) or (g2 in mine and body[g1] == 0):
                return "body contact"
    return None


def reset_pose_option(options) -> tuple[float, float, float] | None:
    """The (x, y, yaw) of reset's `options["pose"]`, or None without one; ValueError names a bad entry."""
    options = {} if options is None else options
    unknown = sorted(set(options) - {"pose"})
    if unknown:
        raise ValueError(f"reset options {unknown} not understood: the only option is 'pose' = (x, y, yaw)")
    if options.get("pose") is None:
        return None
    try:
        pose = np.asarray(options["pose"], dtype=np.float64)
    except (TypeError, ValueError):
        pose = None
    if pose is None or pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"reset options['pose']={options['pose']!r}: expected three finite numbers (x [m], y [m], yaw [rad])")
    return tuple(pose.tolist())


def yaw_of(quat_wxyz: np.ndarray) -> float:
    w, x, y, z = np.asarray(quat_wxyz, dtype=np.float64).tolist()  # Python floats: same arithmetic, less overhead
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


class ScoutLocomotionEnv(gym.Env):
    """Go2 + lunar DEM + sensors; the action is a base velocity command."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, terrain=None, terrain_seed: int = 0, terrain_config=None, gravity="moon",
                 controller="policy", config: LocomotionConfig = LocomotionConfig(), sensor_noise: bool = True,
                 regolith_patches=(), render_mode: str | None = None, render_config=None):
        """`regolith_patches`: low-friction `scout_env.terrain.RegolithPatch` discs on the terrain (none by default).
        `render_mode="rgb_array"`: `render()` returns a chase-camera frame (`scout_env.envs.render`; needs OpenGL,
        e.g. MUJOCO_GL=egl without a display) drawn as `render_config` (a RenderConfig) says."""
        from scout_env.terrain import TerrainConfig, generate_terrain
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode={render_mode!r}: expected None or one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self._render_config = render_config
        self._chase_camera = None  # made at the first render(): the GL context costs seconds
        if not isinstance(config, LocomotionConfig):
            raise ValueError(f"config={config!r}: must be a LocomotionConfig")
        if not isinstance(sensor_noise, (bool, np.bool_)):  # a string "no" would read as True
            raise ValueError(f"sensor_noise={sensor_noise!r}: must be True or False")
        self.config = config
        self.gravity = resolve_gravity(gravity)
        from scout_env.terrain import Terrain
        if terrain is not None and not isinstance(terrain, Terrain):
            raise ValueError(f"terrain={terrain!r}: must be a scout_env.terrain.Terrain (generate_terrain(seed)) "
                             f"or None (then terrain_seed and terrain_config make one)")
        if terrain_config is not None and not isinstance(terrain_config, TerrainConfig):
            raise ValueError(f"terrain_config={terrain_config!r}: must be a scout_env.terrain.TerrainConfig or None")
        if terrain is not None and (terrain_seed != 0 or terrain_config is not None):
            raise ValueError(f"terrain= was given, so terrain_seed={terrain_seed!r} / terrain_config would be ignored; "
                             f"pass either a Terrain or the seed and config to generate one")
        self.terrain = terrain if terrain is not None else generate_terrain(terrain_seed, terrain_config or TerrainConfig())
        self.model = build_model(self.terrain, self.gravity, regolith_patches=regolith_patches)  # checks them
        self.regolith_patches = tuple(regolith_patches)
        self.data = mujoco.MjData(self.model)
        n_sub = config.control_dt / self.model.opt.timestep
        if abs(n_sub - round(n_sub)) > 1e-6:
            raise ValueError(f"control_dt={config.control_dt} is not a multiple of the physics dt {self.model.opt.timestep}")
        self.n_substeps = int(round(n_sub))
        self.controller = make_controller(controller, self.gravity)
        card = getattr(self.controller, "card", None) or {}
        trained_g = card.get("gravity")
        if trained_g in GRAVITY and abs(GRAVITY[trained_g] - self.gravity) > 1e-9:
            # a warning, not an error: load_policy(gravity=None) runs a policy under the other gravity on purpose
            warnings.warn(f"the controller's policy was trained for gravity={trained_g!r} ({GRAVITY[trained_g]} m/s^2) "
                          f"but this env simulates {self.gravity} m/s^2", stacklevel=2)
        trained_dt = card.get("control_dt")
        if trained_dt is not None and abs(float(trained_dt) - config.control_dt) > 1e-9:
            raise ValueError(f"LocomotionConfig.control_dt={config.control_dt} but the policy was trained at "
                             f"control_dt={trained_dt} s; a policy runs at the rate it was trained for")
        self.proprio = ProprioSensors(self.model)
        self.depth = DepthSensor(self.terrain, config.depth)
        self.sensor_noise = sensor_noise
        self._cam = self.model.site("depth_camera").id
        self._feet = np.array([self.model.site(f"{leg}_foot").id for leg in LEGS])
        self._fall_geoms = fall_geom_ids(self.model, config.fall_contact_geoms)
        self._depth_every = int(round(1.0 / (config.depth.rate_hz * config.control_dt)))  # checked by the config
        self.mass = float(self.model.body_subtreemass[1])
        self.home_qpos = self.model.key("home").qpos.copy()
        self.action_space = gym.spaces.Box(COMMAND_LOW, COMMAND_HIGH, dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
        self._command = np.zeros(3)
        # where a height-scan policy reads the ground: ground_at(x, y) -> m, None = the terrain itself (perfect
        # perception); ScoutExplore-v0 sets its mapped ground here (ExploreConfig.height_scan_source="map")
        self.scan_ground = None
        self._step_count = 0
        self._feet_ids = self._feet.tolist()
        self._foot_vel6 = np.zeros((len(self._feet_ids), 6))
        self._power = np.zeros((self.n_substeps, self.model.nu))

    # --- reset -----------------------------------------------------------------------------
    def _random_pose(self) -> tuple[float, float, float]:
        cfg, t = self.config, self.terrain
        xmin, xmax, ymin, ymax = t.extent
        radius = min(cfg.spawn_radius, (min(xmax - xmin, ymax - ymin) / 2 - 1.0) / np.sqrt(2))  # stay 1 m inside
        for _ in range(200):
            r = radius * np.sqrt(self.np_random.uniform())
            a = self.np_random.uniform(-np.pi, np.pi)
            x, y = r * np.cos(a), r * np.sin(a)
            ok_slope = t.slope_at(np.array([x]), np.array([y]))[0] < np.deg2rad(cfg.spawn_max_slope_deg)
            near_rock = any(np.hypot(rk.x - x, rk.y - y) < 0.6 + rk.diameter / 2 for rk in t.rocks)
            if ok_slope and not near_rock:
                return float(x), float(y), float(self.np_random.uniform(-np.pi, np.pi))
        raise RuntimeError("no flat, rock-free spawn pose found near the DEM centre")

    def reset(self, *, seed=None, options=None):
        """options: {"pose": (x, y, yaw)} to start there; without it a random flat, rock-free pose."""
        super().reset(seed=seed)
        pose = reset_pose_option(options)
        mujoco.mj_resetData(self.model, self.data)
        self._place(*(pose if pose is not None else self._random_pose()))
        self._command = np.zeros(3)
        self._step_count = 0
        r = self.proprio.read(self.data)
        return self._obs(r), self._info(r, energy=0.0, distance=0.0, sensor_frame=True, fall=self._fall_reason())

    def respawn(self, pose) -> dict:
        """Stand the robot up at `pose` (x, y, yaw) after a fall, keeping the sim clock running.

        Not a reset: the episode (and anything mapped on top of it) goes on; the caller counts the fall.
        """
        pose = reset_pose_option({"pose": pose})
        t = self.data.time
        mujoco.mj_resetData(self.model, self.data)
        self.data.time = t
        self._place(*pose)
        return self._info(self.proprio.read(self.data), energy=0.0, distance=0.0, sensor_frame=False,
                          fall=self._fall_reason())

    def _place(self, x, y, yaw):
        if not bool(self.terrain.contains(np.array([x]), np.array([y]))[0]):
            raise ValueError(f"pose {(x, y, yaw)} is outside the terrain extent {self.terrain.extent}")
        d = self.data
        d.qpos[:] = self.home_qpos
        # the highest ground under the footprint decides the spawn height
        fx = x + np.array([-0.25, -0.25, 0.25, 0.25, 0.0]) * np.cos(yaw) - np.array([-0.15, 0.15, -0.15, 0.15, 0.0]) * np.sin(yaw)
        fy = y + np.array([-0.25, -0.25, 0.25, 0.25, 0.0]) * np.sin(yaw) + np.array([-0.15, 0.15, -0.15, 0.15, 0.0]) * np.cos(yaw)
        ground = float(np.max(self.terrain.height_at(fx, fy)))
        d.qpos[:3] = [x, y, ground + self.home_qpos[2] + self.config.spawn_clearance]
        d.qpos[3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        d.ctrl[:] = self.model.key("home").ctrl
        mujoco.mj_forward(self.model, d)
        if hasattr(self.controller, "set_ground"):  # a height-scan policy reads the ground around the base
            self.controller.set_ground(self.scan_ground or self.terrain.height_at_clamped)
        self.controller.reset(self.model, d)

    # --- pictures --------------------------------------------------------------------------
    def render(self):
        """(height, width, 3) uint8 chase-camera frame of the current state (render_mode "rgb_array"), else None."""
        if self.render_mode is None:
            return None
        if self._chase_camera is None:
            from scout_env.envs.render import ChaseCamera, RenderConfig
            self._chase_camera = ChaseCamera(self.model, self._render_config or RenderConfig())
        return self._chase_camera.render(self.data)

    def close(self):
        if self._chase_camera is not None:
            self._chase_camera.close()
            self._chase_camera = None
        super().close()

    # --- step ------------------------------------------------------------------------------
    def step(self, action):
        self._command = check_command(action)
        m, d = self.model, self.data
        d.ctrl[:] = self.controller.compute(m, d, self._command)
        x0, y0 = d.qpos[:2].tolist()
        tau, qvel = d.actuator_force, d.qvel[6:]  # views: updated in place by mj_step
        power = self._power  # (n_substeps, nu) scratch: tau_k qdot_k after each physics step
        for row in power:
            mujoco.mj_step(m, d)
            np.multiply(tau, qvel, out=row)
        # eq. 6 integrand, sum_k |tau_k qdot_k|, integrated at the physics rate (row sums: the
        # same pairwise sums as one reduction per physics step)
        energy, dt = 0.0, m.opt.timestep
        for p in np.add.reduce(np.abs(power, out=power), axis=1).tolist():
            energy += p * dt
        self._step_count += 1
        x1, y1 = d.qpos[:2].tolist()
        distance = float(np.hypot(x1 - x0, y1 - y0))
        fall = self._fall_reason()
        r = self.proprio.read(d)  # once per step: the contact-force loop is on the hot path
        yaw = yaw_of(d.qpos[3:7])
        v_yaw = self._base_velocity_yaw_frame(yaw)  # shared by the reward and the info
        info = self._info(r, energy, distance, sensor_frame=self._step_count % self._depth_every == 0, fall=fall,
                          v_yaw=v_yaw, yaw=yaw)
        return self._obs(r), self._reward(v_yaw), fall is not None, False, info

    def _fall_reason(self) -> str | None:
        """Why the episode terminates: 'off terrain' (walked off the DEM) or `fall_reason`'s; None if it goes on."""
        reason = fall_reason(self.model, self.data, self._fall_geoms, self.config.fall_tilt_deg)
        if reason == "non-finite":  # before the DEM test: a NaN position is on no terrain either
            return reason
        x, y = self.data.qpos[:2].tolist()
        if not self.terrain.contains_point(x, y):
            return "off terrain"
        return reason

    def _reward(self, v_body=None) -> float:
        """Velocity-tracking reward (the env is mostly a sensor/physics platform; PPO trains in MJX)."""
        v_body = self._base_velocity_yaw_frame() if v_body is None else v_body
        (vx, vy), (cx, cy, cw) = v_body[:2].tolist(), self._command.tolist()
        err_v = (vx - cx) * (vx - cx) + (vy - cy) * (vy - cy)
        # yaw rate = world z of the angular velocity (free-joint qvel[3:6] is in the body frame), as in
        # spec.tracking_velocity, which the trainer and eval.tracking use
        r2 = self.data.xmat[1, 6:9].tolist()
        wx, wy, wz = self.data.qvel[3:6].tolist()
        ew = r2[0] * wx + r2[1] * wy + r2[2] * wz - cw
        return float(np.exp(-err_v / 0.25) + 0.5 * np.exp(-ew ** 2 / 0.25))  # ** as before: C pow, not x * x

    def _base_velocity_yaw_frame(self, yaw: float | None = None) -> np.ndarray:
        yaw = yaw_of(self.data.qpos[3:7]) if yaw is None else yaw
        c, s = float(np.cos(yaw)), float(np.sin(yaw))
        vx, vy, vz = self.data.qvel[0:3].tolist()
        return np.array([c * vx + s * vy, -s * vx + c * vy, vz])

    def _obs(self, r) -> np.ndarray:
        R = self.data.xmat[1].reshape(3, 3)
        obs = np.concatenate([r.gyro, r.accelerometer, R.T @ _DOWN, r.joint_pos, r.joint_vel,
                              r.joint_torque, r.foot_contact.astype(np.float64), self._command])
        return obs.astype(np.float32)

    def _info(self, r, energy: float, distance: float, sensor_frame: bool, fall: str | None, v_yaw=None,
              yaw: float | None = None) -> dict:
        m, d = self.model, self.data
        vel = self._foot_vel6  # (4, 6) rows (angular, linear), written in place by MuJoCo
        for k, sid in enumerate(self._feet_ids):
            mujoco.mj_objectVelocity(m, d, _SITE, sid, vel[k], 0)
        foot_vel = vel[:, 3:].copy()
        qpos, qvel = d.qpos, d.qvel  # each attribute read builds a new view
        info = {
            "sim_time": float(d.time),
            "base_pos": qpos[:3].copy(), "base_quat": qpos[3:7].copy(),
            "base_yaw": yaw_of(qpos[3:7]) if yaw is None else yaw,
            "base_lin_vel": qvel[:3].copy(), "base_ang_vel": qvel[3:6].copy(),
            "base_vel_yaw_frame": self._base_velocity_yaw_frame() if v_yaw is None else v_yaw.copy(),
            "com_pos": d.subtree_com[1].copy(),
            "qpos": qpos.copy(), "qvel": qvel.copy(), "qacc": d.qacc.copy(),
            "joint_pos": r.joint_pos, "joint_vel": r.joint_vel, "joint_torque": r.joint_torque,
            "foot_pos": d.site_xpos[self._feet], "foot_vel": foot_vel,  # fancy indexing copies
            "foot_force": r.foot_force, "foot_contact": r.foot_contact,
            "command": self._command.copy(), "energy_abs_J": energy, "distance_m": distance,
            "mass": self.mass, "gravity": self.gravity,
            "fallen": fall is not None, "fall_reason": fall,
            "controller": getattr(self.controller, "name", type(self.controller).__name__),
            "sensor_frame": bool(sensor_frame),
        }
        if sensor_frame:
            info.update(self._depth_frame())
        return info

    def _depth_frame(self) -> dict:
        d = self.data
        cam_pos, cam_rot = d.site_xpos[self._cam].copy(), d.site_xmat[self._cam].reshape(3, 3).copy()
        pts_w, depth, n_invalid = self.depth.capture(cam_pos, cam_rot, self.np_random if self.sensor_noise else None,
                                                   keep_invalid=True)
        R, p = d.xmat[1].reshape(3, 3), d.xpos[1]
        return {"points_body": ((pts_w - p) @ R).astype(np.float32), "depth": depth.astype(np.float32),
                "camera_pos": cam_pos, "depth_invalid": n_invalid}
