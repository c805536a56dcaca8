"""Gymnasium wrappers that add the paper's map layers to `ScoutLocomotion-v0`.

Stack: ScoutLocomotion-v0 -> PoseEstimateWrapper -> ElevationMappingWrapper ->
ProprioceptiveMappingWrapper. Each adds its layers to the shared global map (through the
`TerrainMapper` of the ElevationMappingWrapper, which also refreshes T_c and C_nav, eqs. 9-12,
where cells changed) and its per-step values to `info`, and changes nothing else: actions,
observations and rewards pass through. With scan-to-map registration on (MappingConfig.registration),
the ElevationMappingWrapper also corrects `info["pose_estimate"]` and `info["pose_error"]`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from scout_env.locomotion.spec import HEIGHT_SCAN_OFFSET
from scout_env.sensors.proprio import LEGS
from scout_env.validation import check_numbers

from .config import MappingConfig
from .elevation import depth_noise_std, quat_wxyz_to_matrix, transform_points
from .global_map import GlobalGridMap
from .heading_bias import GyroBiasEstimator, bias_observation, lever_weighted_mean
from .pipeline import TerrainMapper
from .proprio import ProprioSample
from .registration import register_to_elevation


@dataclass(frozen=True)
class PoseNoiseConfig:
    """Registration error of the pose used for mapping (the paper uses ground truth; ablation 3c).

    Drift is the state estimate's own error (navigation, proprioception and mapping all see it); the white
    noise is each depth frame's registration jitter alone. (Until session 25 the noise was drawn every control
    step into the state estimate: stance feet then appeared to jump ~7 cm a step, which the slip detector of
    eqs. 5-6 read as slip on every trail.)"""
    std_m: float = 0.0          # white noise on x, y, z of each depth frame's registration (m)
    drift_per_m: float = 0.0    # odometry-like drift: m of error per m travelled, in a random fixed direction
    # heading drift (session 28): a gyro bias of this many rad/s with a random sign; the estimate's yaw is off by
    # it times the time since reset, and dead reckoning walks each step's motion in that wrong heading
    yaw_drift_rad_per_s: float = 0.0
    # an absolute heading measurement every this many seconds (0 = none; session 32, beyond the paper): a sun sensor
    # or star tracker, as lunar rovers carry (scan-to-map matching sees only the heading relative to a map built
    # under the drift). Each fix sets the estimate's heading error to a draw of heading_fix_std_rad; between fixes
    # the gyro bias turns it again. No bias estimation: the error between fixes is the plain bias x time.
    heading_fix_period_s: float = 0.0
    # 1 deg: a coarse sun sensor's accuracy (fine sun sensors and star trackers do 0.1 deg down to arcseconds)
    heading_fix_std_rad: float = math.radians(1.0)

    def __post_init__(self):
        check_numbers(self, non_negative=("std_m", "drift_per_m", "yaw_drift_rad_per_s", "heading_fix_period_s",
                                          "heading_fix_std_rad"))

    @property
    def turns_heading(self) -> bool:
        """Whether the estimate's heading can be off: a gyro bias, or the fixes' own error."""
        return self.yaw_drift_rad_per_s > 0 or self.heading_fix_period_s > 0


def rot_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation about the world z axis."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def heading_error(rot, true_yaw: float) -> float:
    """The heading error [rad] of rotation `rot` (3, 3): its yaw minus `true_yaw`, wrapped to (-pi, pi]."""
    d = np.arctan2(rot[1, 0], rot[0, 0]) - float(true_yaw)
    return float(np.arctan2(np.sin(d), np.cos(d)))


def yaw_error_of(info) -> float:
    """The pose estimate's heading error [rad]: its yaw minus the true base yaw, wrapped to (-pi, pi]."""
    return heading_error(info["pose_estimate"][1], info["base_yaw"])


def _world_velocity_xy(v_yaw_frame, yaw: float) -> np.ndarray:
    """A horizontal velocity given in the frame turned by `yaw` (the yaw-frame velocity both base envs report),
    in the world frame."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([c * v_yaw_frame[0] - s * v_yaw_frame[1], s * v_yaw_frame[0] + c * v_yaw_frame[1]])


def _turn_error(step_xy, angle: float) -> tuple[float, float]:
    """(Rz(angle) - I) step_xy: how far a displacement walked in a heading off by `angle` lands from the true one."""
    c, s = np.cos(angle) - 1.0, np.sin(angle)
    vx, vy = step_xy
    return c * vx - s * vy, s * vx + c * vy


class PoseEstimateWrapper(gym.Wrapper):
    """Adds `info["pose_estimate"]` = (position (3,), rotation (3, 3)) = ground truth plus drift, `info["pose_error"]`
    (the drift), and on sensor frames `info["frame_pose_noise"]` (3,): the white registration noise of that frame.
    With a heading drift the rotation is the true one turned by the yaw error (`yaw_error_of(info)`). With heading
    fixes (PoseNoiseConfig.heading_fix_period_s) `info["heading_fix"]` is True on the steps that took one."""

    def __init__(self, env, config: PoseNoiseConfig = PoseNoiseConfig()):
        super().__init__(env)
        self.noise = config
        self._drift = np.zeros(3)
        self._drift_dir = np.zeros(3)
        self._yaw_rate = 0.0  # signed gyro bias [rad/s]
        self._t0 = 0.0        # time of the last heading reference: the reset, then each fix
        self._yaw_err0 = 0.0  # the heading error [rad] then: 0 at the reset, the fix's own error after one

    @property
    def pose_error(self) -> np.ndarray:
        """The estimate's position error (3,) m now (info["pose_error"] of the latest step)."""
        return self._drift.copy()

    @property
    def gyro_bias_rad_per_s(self) -> float:
        """The signed gyro bias this episode simulates (its sign is drawn at reset; 0 without a heading drift)."""
        return self._yaw_rate

    def _estimate(self, info):
        if self.noise.drift_per_m > 0:
            self._drift += self._drift_dir * self.noise.drift_per_m * float(info.get("distance_m", 0.0))
        t = float(info["sim_time"])
        period = self.noise.heading_fix_period_s
        if period > 0 and t - self._t0 >= period - 1e-9:
            self._t0 = t
            self._yaw_err0 = float(self.env.unwrapped.np_random.standard_normal()) * self.noise.heading_fix_std_rad
            info["heading_fix"] = True
        yaw_err = self._yaw_rate * (t - self._t0) + self._yaw_err0
        if yaw_err:  # this step's motion dead-reckoned in the wrong heading (a stand-up's jump is no motion)
            step = _world_velocity_xy(info["base_vel_yaw_frame"], info["base_yaw"]) * self.env.unwrapped.config.control_dt
            self._drift[:2] += _turn_error(step, yaw_err)
        if self.noise.std_m > 0 and info.get("sensor_frame"):
            info["frame_pose_noise"] = self.env.unwrapped.np_random.standard_normal(3) * self.noise.std_m
        err = self._drift.copy()
        rot = quat_wxyz_to_matrix(info["base_quat"])
        info["pose_estimate"] = (info["base_pos"] + err, rot_z(yaw_err) @ rot if yaw_err else rot)
        info["pose_error"] = err
        return info

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        a = self.env.unwrapped.np_random.uniform(-np.pi, np.pi)
        self._drift, self._drift_dir = np.zeros(3), np.array([np.cos(a), np.sin(a), 0.0])
        if self.noise.yaw_drift_rad_per_s > 0:  # drawn after the drift direction: without it the draws are as before
            self._yaw_rate = self.noise.yaw_drift_rad_per_s * (1.0 if self.env.unwrapped.np_random.random() < 0.5 else -1.0)
        self._t0, self._yaw_err0 = float(info["sim_time"]), 0.0
        return obs, self._estimate(info)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        return obs, r, term, trunc, self._estimate(info)


# one row per sensor frame that registration matched or tried (`ElevationMappingWrapper.registration_trace`):
# the true base position, the heading error the frame was matched at and mapped at, the match itself and the
# persistent corrections after it
REGISTRATION_TRACE_COLUMNS = (
    "t", "x", "y", "yaw_err_matched_rad", "yaw_err_mapped_rad", "matched", "yaw_estimated", "yaw_match_rad",
    "yaw_std_rad", "n_points", "offset_x", "offset_y", "pos_err_mapped_m", "correction_x", "correction_y",
    "yaw_correction_rad", "yaw_rejected_rad", "gyro_bias_rad_per_s", "map_age_s")
# what RegistrationConfig.estimate_gyro_bias keeps of the mapped ground: the mean time and heading correction of
# each cell's observations (heading_bias.py)
MAPPED_AT_LAYERS = ("map_time", "map_heading_correction")
# registration_stats' keys of the bias estimate (RegistrationConfig.estimate_gyro_bias)
GYRO_BIAS_STATS = ("gyro_bias_rad_per_s", "gyro_bias_std_rad_per_s", "gyro_bias_matches_used",
                   "gyro_bias_matches_rejected")


class ElevationMappingWrapper(gym.Wrapper):
    """Eqs. 1-4, 13-15 and the fused cost (9-12) on sensor frames, through one `TerrainMapper`.

    Owns the mapping chain: `mapper` (its `global_map` is the shared global map). Points are
    registered with `info["pose_estimate"]` (eq. 13).
    """

    def __init__(self, env, config: MappingConfig = MappingConfig()):
        super().__init__(env)
        self.mapping_config = config
        self.mapper: TerrainMapper | None = None
        self.correction = np.zeros(3)  # registration's persistent correction of the pose estimate [m]
        self.yaw_correction = 0.0      # and of its heading [rad] (RegistrationConfig.estimate_yaw)
        # sensor frames, matched, matched horizontally, sum and max |pose error xy|, matched in yaw, sum and max
        # |yaw error| of the frames
        self._frame_stats = np.zeros(8)
        self._trace: list[tuple] = []  # REGISTRATION_TRACE_COLUMNS per registered frame since reset
        self.gyro_bias: GyroBiasEstimator | None = None  # RegistrationConfig.estimate_gyro_bias
        self._mapped_at: GlobalGridMap | None = None      # MAPPED_AT_LAYERS on the global map's grid
        self._frame_heading_correction = 0.0              # the heading correction the last frame was fused at

    @property
    def global_map(self) -> GlobalGridMap | None:
        return None if self.mapper is None else self.mapper.global_map

    def _update(self, info):
        frame = info.get("sensor_frame") and "points_body" in info
        points = np.asarray(info["points_body"], dtype=np.float64) if frame else None
        frame_pose = self._register(info, points) if self.mapping_config.registration.enabled else None
        if frame:
            pos, rot = info["pose_estimate"]
            if frame_pose is None:
                pos = pos + info.get("frame_pose_noise", 0.0)
            else:
                pos, rot = frame_pose
            self._count_frame(info, pos, rot)
            blend = self._frame_mapped_at(float(info["sim_time"])) if self.mapper.local.blended else None
            info["elevation_update"] = self.mapper.update_depth(points, pos, rot, pos[:2], time=info["sim_time"],
                                                                depth=info["depth"], blend=blend).elevation
            if self._mapped_at is not None:
                self._note_mapped_at(float(info["sim_time"]))
        if self.gyro_bias is not None:
            info["gyro_bias"] = (self.gyro_bias.mean, self.gyro_bias.std)
        return info

    def _frame_mapped_at(self, t: float) -> dict[str, float]:
        """MAPPED_AT_LAYERS' values of the frame fused at time t: its time and heading correction."""
        return dict(zip(MAPPED_AT_LAYERS, (t, self._frame_heading_correction)))

    def _note_mapped_at(self, t: float) -> None:
        """The time and heading correction of the frame just fused, on the cells it touched (MAPPED_AT_LAYERS);
        with RegistrationConfig.gyro_bias_blended_map_time, the local map's blend of them over its frames."""
        local = self.mapper.local
        fused = local.touched & np.isfinite(local.elevation)
        values = local.blended or self._frame_mapped_at(t)
        layers = {name: np.where(fused, values[name], np.nan) for name in MAPPED_AT_LAYERS}
        self._mapped_at.merge_local(layers, local.origin, local.resolution, mask=fused)

    def _observe_gyro_bias(self, res, points_world, center, t: float, correction: float) -> float:
        """Feed one yaw match to the bias estimate (heading_bias.py): the lever-weighted mean time and heading
        correction of the ground it was matched on. Returns the ground's age [s] (NaN when none is known).
        (Weighting the points by their depth noise too, as the fit does, put near ground first: on the kinematic
        test double's 150 s mission of tests/test_explore_env.py the estimate then reached 52 % of the bias, 94 %
        with the lever arm alone.)"""
        cfg = self.mapping_config.registration
        ma = self._mapped_at
        points_world = points_world[np.isfinite(points_world).all(axis=1)]
        rows, cols = ma.xy_to_cell(points_world[:, :2])
        inside = (rows >= 0) & (rows < ma.shape[0]) & (cols >= 0) & (cols < ma.shape[1])
        rows, cols, xy = rows[inside], cols[inside], points_world[inside, :2]
        settled = self.mapper.global_map.counts_view("elevation")[rows, cols] >= cfg.min_count
        known = settled & (ma.counts_view("map_time")[rows, cols] > 0)
        t_mapped = lever_weighted_mean(ma["map_time"][rows[known], cols[known]], xy[known], center)
        a_mapped = lever_weighted_mean(ma["map_heading_correction"][rows[known], cols[known]], xy[known], center)
        if not np.isfinite(t_mapped + a_mapped):
            return math.nan
        y, dt = bias_observation(res.yaw, correction, a_mapped, t, t_mapped)
        if dt >= cfg.gyro_bias_min_age_s:
            self.gyro_bias.update(y, dt, max(res.yaw_std_rad, cfg.gyro_bias_match_std_rad))
        return dt

    def _count_frame(self, info, frame_pos, frame_rot) -> None:
        st = self._frame_stats
        err = float(np.hypot(*(frame_pos[:2] - info["base_pos"][:2])))  # the frame's registration error
        yaw_err = abs(heading_error(frame_rot, info["base_yaw"]))
        res = info.get("registration")
        st[0] += 1
        st[1] += res is not None and res.ok
        st[2] += res is not None and res.ok and res.horizontal
        st[3] += err
        st[4] = max(st[4], err)
        st[5] += res is not None and res.ok and res.yaw_estimated
        st[6] += yaw_err
        st[7] = max(st[7], yaw_err)

    @property
    def registration_stats(self) -> dict:
        """Sensor frames since reset, how many registration matched (in x, y, in yaw too), and the horizontal
        and heading errors of the pose each frame was mapped at (with or without registration; 0 with
        ground-truth poses). With RegistrationConfig.estimate_gyro_bias also the bias estimate [rad/s], its std and
        how many yaw matches it used and its gate rejected."""
        n, matched, horizontal, err_sum, err_max, yawed, yaw_sum, yaw_max = self._frame_stats.tolist()
        stats = {"frames": int(n), "matched": int(matched), "matched_horizontal": int(horizontal),
                 "frame_pose_error_mean_m": err_sum / n if n else 0.0, "frame_pose_error_max_m": err_max,
                 "matched_yaw": int(yawed), "frame_yaw_error_mean_rad": yaw_sum / n if n else 0.0,
                 "frame_yaw_error_max_rad": yaw_max}
        if self.gyro_bias is not None:
            b = self.gyro_bias
            stats.update(zip(GYRO_BIAS_STATS, (b.mean, b.std, b.used, b.rejected)))
        return stats

    @property
    def registration_trace(self) -> dict[str, np.ndarray]:
        """Every sensor frame registration saw since reset, {column: (n,) array} (REGISTRATION_TRACE_COLUMNS);
        empty arrays without registration. Yaw errors are estimate minus truth, wrapped to (-pi, pi]."""
        rows = np.array(self._trace, dtype=np.float64).reshape(-1, len(REGISTRATION_TRACE_COLUMNS))
        return {k: rows[:, i] for i, k in enumerate(REGISTRATION_TRACE_COLUMNS)}

    def _register(self, info, points) -> tuple[np.ndarray, np.ndarray]:
        """Scan-to-map registration (MappingConfig.registration): the pose estimate (and pose_error) of every step
        gets the persistent correction; a sensor frame (at its noisy registration pose) is first matched to the map
        and mapped at the matched position (and at frame_yaw_share of its matched turn: by default at the heading
        estimate it was matched from), and a share (gain, yaw_gain) of its match joins the correction. With the yaw
        estimated, the heading correction turns the estimate's rotation and each step's dead-reckoned motion.
        Returns the (position, rotation) to map the frame at."""
        cfg = self.mapping_config.registration
        pos, rot = info["pose_estimate"]
        if info.get("heading_fix"):  # an absolute heading: the estimate's, with no correction on top
            if self.gyro_bias is not None:
                raise ValueError("a heading fix (PoseNoiseConfig.heading_fix_period_s) with "
                                 "RegistrationConfig.estimate_gyro_bias: the bias model assumes a heading error that "
                                 "grows from the reset alone; use one or the other")
            self.yaw_correction = 0.0
        if self.gyro_bias is not None:  # the estimated bias taken off this step's gyro rate
            self.yaw_correction -= self.gyro_bias.mean * self.env.unwrapped.config.control_dt
        if self.yaw_correction:  # this step's dead-reckoned motion, turned by the heading correction
            yaw_est = float(info["base_yaw"]) + yaw_error_of(info)
            step = _world_velocity_xy(info["base_vel_yaw_frame"], yaw_est) * self.env.unwrapped.config.control_dt
            self.correction[:2] += _turn_error(step, self.yaw_correction)
            rot = rot_z(self.yaw_correction) @ rot
        frame_pos, frame_rot = pos + self.correction, rot
        if points is not None:
            frame_pos = frame_pos + info.get("frame_pose_noise", 0.0)
            gm = self.mapper.global_map
            sigma = depth_noise_std(info["depth"], self.mapping_config.elevation.depth_noise)
            points_world = transform_points(points, frame_pos, rot)
            res = register_to_elevation(points_world, gm["elevation"],
                                        gm.counts_view("elevation"), gm.origin, gm.resolution, cfg, sigma=sigma,
                                        center=frame_pos)
            info["registration"] = res
            rot_matched = rot
            matched_correction = self.yaw_correction
            age = math.nan
            if self.gyro_bias is not None and res.ok and res.yaw_estimated and np.isfinite(res.yaw_std_rad):
                age = self._observe_gyro_bias(res, points_world, frame_pos[:2], float(info["sim_time"]),
                                              matched_correction)
            self._frame_heading_correction = matched_correction
            if res.ok:
                frame_pos = frame_pos + res.offset
                self.correction = self.correction + cfg.gain * res.offset
                if res.yaw:
                    frame_rot = rot_z(cfg.frame_yaw_share * res.yaw) @ rot
                    self._frame_heading_correction += cfg.frame_yaw_share * res.yaw
                    self.yaw_correction += cfg.yaw_gain * res.yaw
                    rot = rot_z(cfg.yaw_gain * res.yaw) @ rot
            yaw_true = float(info["base_yaw"])
            self._trace.append((
                float(info["sim_time"]), float(info["base_pos"][0]), float(info["base_pos"][1]),
                heading_error(rot_matched, yaw_true), heading_error(frame_rot, yaw_true), float(res.ok),
                float(res.yaw_estimated), float(res.yaw), float(res.yaw_std_rad), float(res.n_points),
                float(res.offset[0]), float(res.offset[1]), float(np.hypot(*(frame_pos[:2] - info["base_pos"][:2]))),
                float(self.correction[0]), float(self.correction[1]), float(self.yaw_correction),
                float(res.yaw_rejected), self.gyro_bias.mean if self.gyro_bias is not None else 0.0, age))
        info["pose_estimate"] = (pos + self.correction, rot)
        info["pose_error"] = info["pose_error"] + self.correction
        return frame_pos, frame_rot

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        xmin, xmax, ymin, ymax = self.env.unwrapped.terrain.extent
        r = self.mapping_config.global_resolution
        # whole cells, aligned with the local map's world-aligned cells
        extent = (np.floor(xmin / r) * r, np.ceil(xmax / r) * r, np.floor(ymin / r) * r, np.ceil(ymax / r) * r)
        self.mapper = TerrainMapper(extent, config=self.mapping_config, center_xy=info["pose_estimate"][0][:2])
        self.correction = np.zeros(3)
        self.yaw_correction = 0.0
        self._frame_stats = np.zeros(8)
        self._trace = []
        reg = self.mapping_config.registration
        bias = reg.enabled and reg.estimate_gyro_bias
        self.gyro_bias = GyroBiasEstimator(reg.gyro_bias_prior_std_rad_per_s) if bias else None
        self._mapped_at = GlobalGridMap(extent, resolution=r, layers=MAPPED_AT_LAYERS) if bias else None
        if bias and reg.gyro_bias_blended_map_time:
            self.mapper.local.track_blended(*MAPPED_AT_LAYERS)
        self._frame_heading_correction = 0.0
        return obs, self._update(info)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        return obs, r, term, trunc, self._update(info)


class ProprioceptiveMappingWrapper(gym.Wrapper):
    """Eqs. 5-8 every control step, attributed to the traversed cells (CoT, slip, stability, T_p)."""

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        if info.get("proprio_valid", True):
            mapper = self.env.get_wrapper_attr("mapper")
            sample = ProprioSample.from_info(info, self.env.unwrapped.config.control_dt)
            # register with the estimated pose: shift the stance feet by the registration error. A heading error
            # would also turn them about the base, by ~0.3 m x the error: 5 cm at the 0.17 rad that 1 deg/min
            # reaches in a 10-minute RoI-A mission unregistered, half a cell; left out (slip and the GIA margin
            # do not depend on the heading)
            sample.foot_pos_world = sample.foot_pos_world + info["pose_error"]
            sample.qpos = sample.qpos.copy()
            sample.qpos[:3] += info["pose_error"]
            info["proprio"] = mapper.update_proprio(sample)
        return obs, r, term, trunc, info


def foothold_plane(footholds: np.ndarray) -> tuple[float, float, float, float, float]:
    """Least-squares plane z = z0 + gx (x - cx) + gy (y - cy) through footholds (n, 3), as (z0, gx, gy, cx, cy).

    Centred on the footholds' mean, so where they do not fix a slope (fewer than three, or all in a line) the
    minimum-norm solution leaves that direction level through their mean height."""
    p = np.asarray(footholds, dtype=np.float64).reshape(-1, 3)
    c = p.mean(axis=0)
    a = np.column_stack([np.ones(len(p)), p[:, 0] - c[0], p[:, 1] - c[1]])
    (z0, gx, gy), *_ = np.linalg.lstsq(a, p[:, 2], rcond=None)
    return float(z0), float(gx), float(gy), float(c[0]), float(c[1])


def plane_height(plane, x, y) -> np.ndarray:
    """Height of a `foothold_plane` at (x, y)."""
    z0, gx, gy, cx, cy = plane
    return z0 + gx * (np.asarray(x, dtype=np.float64) - cx) + gy * (np.asarray(y, dtype=np.float64) - cy)


FOOTHOLD_REACH_M = 0.6  # a foothold farther than this from the base (a respawn) is replaced by the foot's position


class MappedGround:
    """`ground_at(x, y)` for a height-scan policy (`PolicyController.set_ground`) read from the scout's own local
    elevation map, i.e. what it perceives, instead of the terrain. The true points move into the map's frame by the
    pose estimate's position error and the heights come back out of it (a heading error is left out, as in
    ProprioceptiveMappingWrapper). Cells not mapped yet (under and behind the body at the start, after a respawn)
    read the plane through the feet's last footholds (`foothold_plane`; what the legs felt), or level ground under
    the base (the scan's zero) on an env without feet (the kinematic test double)."""

    def __init__(self, stack):
        self.stack = stack  # mapping_stack(...): reads its mapper and pose error at each call (both change at reset)
        self._feet = None   # (model, foot site ids, foot geom ids, foot radius) of the model last seen
        self.footholds = None  # (4, 3) last ground point under each foot
        self._time = math.inf

    def _foot_plane(self):
        env = self.stack.unwrapped
        model, data = getattr(env, "model", None), env.data
        if model is None:
            return None
        if self._feet is None or self._feet[0] is not model:
            geoms = np.array([model.geom(f"{leg}_foot").id for leg in LEGS])
            self._feet = (model, np.array([model.site(f"{leg}_foot").id for leg in LEGS]), geoms,
                          float(model.geom_size[geoms[0], 0]))
            self.footholds = None
        _, sites, geoms, radius = self._feet
        under = data.site_xpos[sites] - (0.0, 0.0, radius)
        pairs = data.contact.geom[:data.ncon]
        touching = np.isin(geoms, pairs) if data.ncon else np.zeros(len(geoms), bool)
        if self.footholds is None or data.time < self._time:  # first call, or a reset
            self.footholds = under.copy()
        far = np.hypot(*(self.footholds[:, :2] - data.qpos[:2]).T) > FOOTHOLD_REACH_M
        update = touching | far
        self.footholds[update] = under[update]
        self._time = data.time
        return foothold_plane(self.footholds)

    def __call__(self, x, y) -> np.ndarray:
        mapper = self.stack.get_wrapper_attr("mapper")
        plane = self._foot_plane()
        if plane is None:
            level = np.full(np.broadcast(x, y).shape, float(self.stack.unwrapped.data.qpos[2]) - HEIGHT_SCAN_OFFSET)
        else:
            level = plane_height(plane, x, y)
        if mapper is None:  # before the first reset
            return level
        err = self.stack.get_wrapper_attr("pose_error")
        h = mapper.local.height_at(np.asarray(x) + err[0], np.asarray(y) + err[1]) - err[2]
        return np.where(np.isfinite(h), h, level)


def mapping_stack(env, config: MappingConfig = MappingConfig(), pose_noise: PoseNoiseConfig = PoseNoiseConfig()):
    """ScoutLocomotion-v0 (or its kinematic test double) wrapped with every mapping layer."""
    env = PoseEstimateWrapper(env, pose_noise)
    env = ElevationMappingWrapper(env, config)
    return ProprioceptiveMappingWrapper(env)
