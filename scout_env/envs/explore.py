"""`scout_env/ScoutExplore-v0`: frontier exploration of a square RoI as a high-level decision process.

The wrapper stack: ScoutLocomotion-v0 (learned policy, full physics) -> mapping wrappers
(elevation, proprioception, costmap) -> this env. `reset` places the scout outside the RoI and
runs the approach phase (paper III-B). One `step(k)` sends candidate target k (of the current
frontier candidates, `info["action_mask"]` marks valid ones) to the navigator, which drives
the robot there (global planner + regulated pure pursuit -> velocity commands -> policy) while
every layer keeps updating, and ends when the target is reached, found already explored, failed,
or the per-step time limit passes. Reward = new RoI coverage (percentage points) minus a cost
per simulated second. The episode terminates when no valid frontier remains or the coverage goal
is reached (and on a fall), and is truncated at the exploration time budget (1200 s).
"""
from __future__ import annotations

import collections
import dataclasses
import numbers
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from scout_env.exploration import ROIS, ExplorationConfig, FrontierExplorer, RegionOfInterest
from scout_env.mapping import MappingConfig, cost_from_traversability, quat_wxyz_to_matrix
from scout_env.mapping.wrappers import MappedGround, PoseNoiseConfig, mapping_stack, rot_z, yaw_error_of
from scout_env.envs.locomotion import reset_pose_option
from scout_env.navigation import Navigator, NavigationConfig, world_to_cell
from scout_env.validation import check_integers, check_numbers

STAGES = {"approach": 0, "explore": 1, "renav": 2}
HEIGHT_SCAN_SOURCES = ("terrain", "map")  # ExploreConfig.height_scan_source
FALL_KEEPOUT_COST = 252  # C_nav of T_c = 0 (eq. 12): where the scout fell

# fall records: the commands of the last FALL_CONTEXT_S before a fall, and the ground-truth relief within the
# body's radius (eval/NOTES.md located falls from 1 Hz trajectories before these existed)
FALL_CONTEXT_S = 1.0
FALL_BODY_RADIUS_M = 0.35
IN_PLACE_VX, IN_PLACE_WZ = 0.05, 0.3  # |vx| below, |wz| above: a command that turns in place


def fall_record(t: float, stage: str, pose, commands, terrain=None, reason: str | None = None) -> dict:
    """One fall, for summary["fall_sites"]: time, stage, why (`info["fall_reason"]`: a body contact, the tilt,
    "off terrain", ...), base pose, the commands of the context window (`commands` (K, 3) vx, vy, wz, oldest
    first) and, given the terrain, its slope at and around the base."""
    c = np.asarray(commands, dtype=np.float64).reshape(-1, 3)
    if not len(c):
        c = np.zeros((1, 3))  # no command yet: the robot stood still
    x, y, yaw = (float(v) for v in pose)
    rec = {"t": round(float(t), 2), "stage": stage, "reason": reason,
           "x": round(x, 3), "y": round(y, 3), "yaw": round(yaw, 3),
           "command": np.round(c[-1], 3).tolist(),
           "in_place_turn_share": float(np.mean((np.abs(c[:, 0]) < IN_PLACE_VX) & (np.abs(c[:, 2]) > IN_PLACE_WZ))),
           "mean_abs_wz": float(np.mean(np.abs(c[:, 2]))), "mean_vx": float(np.mean(c[:, 0]))}
    if terrain is not None:
        ang = np.linspace(0.0, 2 * np.pi, 12, endpoint=False)
        xs = np.r_[x, x + FALL_BODY_RADIUS_M * np.cos(ang)]
        ys = np.r_[y, y + FALL_BODY_RADIUS_M * np.sin(ang)]
        inside = terrain.contains(xs, ys)
        if inside[0]:
            slope = np.rad2deg(terrain.slope_at(xs[inside], ys[inside]))
            rec["slope_deg"] = round(float(slope[0]), 1)
            rec["slope_body_max_deg"] = round(float(slope.max()), 1)
    return rec


def stand_up_order(standable, footprint_cost=None, fallback_max_cost: int | None = None, group=None) -> list[int]:
    """The one rule of every stand-up after a trap: indices of candidate places, best first. The `standable`
    ones (bools) in the given order, then, with `fallback_max_cost`, the others whose `footprint_cost` is <= it,
    sorted by (`group(i)`, footprint cost), stable (the map's cost level may have risen, e.g. under pose drift)."""
    first = [i for i, ok in enumerate(standable) if ok]
    if fallback_max_cost is None:
        return first
    if footprint_cost is None or len(footprint_cost) != len(standable):
        raise ValueError(f"stand_up_order: fallback_max_cost={fallback_max_cost} needs one footprint_cost per "
                         f"place ({len(standable)}), got {None if footprint_cost is None else len(footprint_cost)}")
    key = (lambda i: (group(i), footprint_cost[i])) if group is not None else (lambda i: footprint_cost[i])
    return first + sorted((i for i, ok in enumerate(standable) if not ok and footprint_cost[i] <= fallback_max_cost),
                          key=key)


def check_roi(owner: str, roi) -> None:
    """A paper RoI name (A, B, C) or a positive side length in m; ValueError naming `owner`.roi otherwise."""
    if isinstance(roi, str):
        if roi not in ROIS:
            raise ValueError(f"{owner}.roi={roi!r}: expected one of {sorted(ROIS)} or the side length in m of a "
                             f"square RoI")
    elif not (isinstance(roi, numbers.Real) and not isinstance(roi, bool) and np.isfinite(roi) and roi > 0):
        raise ValueError(f"{owner}.roi={roi!r}: expected one of {sorted(ROIS)} or a positive side length in m "
                         f"(RoIs are square, paper III-C)")


@dataclass(frozen=True)
class ExploreConfig:
    roi: str | float = "A"            # paper RoI name (A 20 m, B 30 m, C 40 m) or a side length in m
    roi_center: tuple[float, float] = (0.0, 0.0)  # the DEM is centred on (0, 0)
    start_offset_m: float = 3.0       # the scout starts this far west of the RoI edge (paper III-B: outside it)
    approach_margin_m: float = 1.0    # exploration starts once the scout is this deep inside the RoI
    # a fall on the way in is counted like any other; the scout is stood up at the start and sent again,
    # up to this many times (the map is kept), so that a stumble outside the RoI does not start the
    # exploration from a robot lying on the ground
    approach_retries: int = 2
    step_time_limit_s: float = 120.0  # sim time one high-level step may take (the navigator also times out)
    # a frontier target is a viewpoint, not a foothold: within 0.5 m the D455 (4 m of useful range
    # in the 8 m local map) sees what the target would show; a legged base tracks to ~0.1 m/s
    target_tolerance_m: float = 0.5
    # after a rescue from a trap no frontier within this radius of it is a target: the trap is
    # usually a crater (<= 9 m across, paper III-A), whose floor the scout would walk into again
    trap_blacklist_radius_m: float = 3.0
    # ... and it is stood up farther than this from where it was enclosed when any such pose is known
    # (nearer ones only as a last resort): RoI-C seed 6 (sweeps 15-16) was stood up 0.7 m from the pit,
    # on its rim, and walked back in within 3 s, three times. 1.5 m ~ two body lengths: off the rim slope.
    trap_rescue_min_distance_m: float = 1.5
    # ... and it is stood up only where C_nav <= this (100 ~ T_c 0.6, ordinary regolith) ...
    safe_pose_max_cost: int = 100
    # ... in every cell within this radius (the body, not its centre, stands there; 0.35 m = the Go2's
    # half-length, as PathCost.footprint_radius_m). After a fall, too, such places come first. RoI-C seed 11
    # (eval/results/table1): the target it was stood up at after each of 10 falls read C_nav 4 under its
    # centre and 218-252 within 0.25 m, a 40 deg crater wall it slid down into the pit each time. 0 = the
    # centre cell alone (sessions 12-23).
    safe_pose_footprint_m: float = 0.35
    # ... unless no known pose is that cheap: then those below this, cheapest first (they were stood on
    # before). Under pose drift the map overlays offset elevation on the scout's own track: pose-noise
    # RoI-A seed 19 (session 23) read C_nav 103-252 at every reached target after 87 m of 1 % drift and
    # ended exploration "unreachable" at 68 % with no stand-up place. 251 = the dearest non-lethal C_nav
    # (fall keep-outs are 252); = safe_pose_max_cost turns the fallback off.
    safe_pose_fallback_max_cost: int = 251
    # a fall is the worst proprioceptive experience there is: cells within this radius of where the
    # scout fell (its pose estimate) get C_nav 252 (T_c = 0) for the rest of the episode, so neither the
    # planner nor the frontier choice sends it back, and it is not stood up inside. Sweep 11 (sessions
    # 1-5 had no such memory): 12 of 58 falls came within 2 m of an earlier fall of the same episode,
    # 7 of RoI-C seed 9's 13 in one 3 m patch. 1 m ~ the Go2's length plus a stride. 0 = off.
    fall_keepout_radius_m: float = 1.0
    # where the navigator started a recovery (stuck, or 10 s of walking without closing 0.5 m of the
    # route: a slope or rock the scout labours on), cells within this radius of the path point that far
    # ahead get at least hard_going_cost, so the re-plan after the recovery prefers another way to the
    # same impasse. 189 = the planner's inflation cost: the dearest passable C_nav, a penalty, never a
    # wall (the goal may lie inside). 0.6 m ~ the Go2's length: paired over 30 episodes (sweeps 16-17,
    # eval/NOTES.md) it saved 16 s per mission (p 0.008) and 30 s on RoI-C; 1 m (sweep 15) re-routed one
    # RoI-C run along a crater rim into a pit. 0 = off.
    hard_going_radius_m: float = 0.6
    hard_going_cost: int = 189
    # mapped cells steeper than this are lethal (C_nav 252) for planning and frontier choice. 59 % of
    # falls come where the map's steepest slope under the body exceeds 30 deg, against 5.8 % of walking
    # (sweep 40), but 30 on RoI-A seeds 1-40 fell 10 times against 12 (p 0.62) with 4 rescues against 0
    # and 0.1 points less coverage (session 20, eval/NOTES.md): off (None) by default.
    slope_lethal_deg: float | None = None
    # a target whose surroundings got mapped on the way is not worth finishing the walk to: the
    # step ends once less than exploration.min_info_gain_m2 of RoI unknown remains in its sensor disc
    en_route_check_s: float = 1.0     # how often that is checked
    # the navigator (planner checks + RPP) runs at 10 Hz and its command is held in between:
    # Nav2's default controller_frequency is 20 Hz for wheeled bases; the policy filters commands anyway
    controller_rate_hz: float = 10.0
    reward_cost_per_s: float = 0.05   # reward = coverage gain (% points) - this * sim seconds
    crop_cells: int = 64              # observation crop: 64 x 64 cells ...
    crop_stride: int = 2              # ... of 0.2 m = 12.8 m around the robot
    # where a height-scan policy (EnvConfig.height_scan) reads the ground: "terrain" = the true DEM (perfect
    # perception, as in training), "map" = the scout's own local elevation map (MappedGround); policies without
    # the scan ignore it
    height_scan_source: str = "terrain"
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    pose_noise: PoseNoiseConfig = field(default_factory=PoseNoiseConfig)

    def __post_init__(self):
        if self.height_scan_source not in HEIGHT_SCAN_SOURCES:
            raise ValueError(f"ExploreConfig.height_scan_source={self.height_scan_source!r}: expected one of "
                             f"{HEIGHT_SCAN_SOURCES}")
        check_integers(self, {"approach_retries": 0, "crop_cells": 1, "crop_stride": 1, "hard_going_cost": 0,
                              "safe_pose_max_cost": 0, "safe_pose_fallback_max_cost": 0},
                       {"hard_going_cost": 254, "safe_pose_max_cost": 252, "safe_pose_fallback_max_cost": 252})
        if self.safe_pose_fallback_max_cost < self.safe_pose_max_cost:
            raise ValueError(f"ExploreConfig.safe_pose_fallback_max_cost={self.safe_pose_fallback_max_cost} is below "
                             f"safe_pose_max_cost={self.safe_pose_max_cost}; allowed: >= it (equal = no fallback)")
        # 0 = off for the keep-out and the hard-going memory
        check_numbers(self, positive=("start_offset_m", "step_time_limit_s", "target_tolerance_m", "en_route_check_s",
                                      "controller_rate_hz"),
                      non_negative=("approach_margin_m", "trap_blacklist_radius_m", "trap_rescue_min_distance_m",
                                    "fall_keepout_radius_m", "hard_going_radius_m", "reward_cost_per_s",
                                    "safe_pose_footprint_m"))
        check_roi("ExploreConfig", self.roi)
        if self.roi_side <= 2 * self.approach_margin_m:  # else no pose is that deep inside: the approach never ends so
            raise ValueError(f"ExploreConfig.roi={self.roi!r}: a side of {self.roi_side:g} m has no point "
                             f"approach_margin_m={self.approach_margin_m:g} m deep inside; use a side "
                             f"> {2 * self.approach_margin_m:g} m or a smaller margin")
        if self.slope_lethal_deg is not None and not (isinstance(self.slope_lethal_deg, numbers.Real)
                                                      and 0 < self.slope_lethal_deg < 90):
            raise ValueError(f"ExploreConfig.slope_lethal_deg={self.slope_lethal_deg!r}: expected None (off) or an "
                             f"angle in (0, 90) deg")
        c = np.asarray(self.roi_center, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f"ExploreConfig.roi_center={self.roi_center!r}: expected two finite numbers (x, y) in m")

    @property
    def roi_side(self) -> float:
        return ROIS[self.roi] if isinstance(self.roi, str) else float(self.roi)  # checked in __post_init__


@dataclass
class DriveResult:
    """What one navigation goal cost: the stage bookkeeping of the mission."""
    status: str                # "reached" | "explored" | "failed" | "timeout" | "fallen"
    reason: str
    sim_s: float
    distance_m: float
    energy_J: float
    coverage_gain: float       # percentage points
    gave_up: bool = False      # "failed" because the navigator spent its recoveries (stuck, or no progress)


class ScoutExploreEnv(gym.Env):
    """Frontier exploration of a square RoI as a high-level Gymnasium env (paper II-E, III-B).

    reset() places the scout `start_offset_m` west of the RoI and runs the approach to its centre.
    action: index of one of the current frontier candidates (`info["action_mask"]` marks the valid
    ones; the paper's choice, eq. 17, is `scout_env.agents.FrontierAgent`); one step navigates there
    in full physics (planner + regulated pure pursuit + the locomotion policy) while every map layer
    keeps updating. observation: "map" (3, n, n) crop around the robot (observed, C_nav / 252,
    relative elevation), "robot" (6,), "candidates" (K, 4). reward: new RoI coverage (percentage
    points) minus `reward_cost_per_s` per simulated second; a masked action drives nothing, earns 0 and
    its info names the valid candidates.
    Terminates when no valid frontier is left, the coverage goal is met or a fall ends the episode;
    truncates at the exploration time budget.
    """
    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}

    def __init__(self, config: ExploreConfig | None = None, terrain_seed: int = 0, terrain=None,
                 terrain_config=None, gravity="moon", controller="policy", base_env=None, recorder=None,
                 regolith_patches=(), roi: str | float | None = None, render_mode: str | None = None):
        """`base_env`: a ScoutLocomotion-v0 instance (default: built here) or, in fast tests only,
        the kinematic test double. `recorder(info, stage)` is called every control step.
        `regolith_patches`: low-friction discs for the built base env (`scout_env.terrain.regolith_patches`).
        `roi`: shorthand for `config.roi` ("A" | "B" | "C" or a side length in m), e.g. gym.make(..., roi="B").
        `render_mode="rgb_array"`: `render()` returns a top-down picture of the costmap C_nav (unknown dark),
        the RoI, the robot, its targets and its current path (`scout_env.envs.render.map_picture`)."""
        from scout_env.envs.locomotion import ScoutLocomotionEnv
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode={render_mode!r}: expected None or one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        if config is not None and not isinstance(config, ExploreConfig):
            raise ValueError(f"config={config!r}: must be an ExploreConfig (or None for the defaults)")
        if roi is not None:
            if config is not None and config.roi != roi:
                raise ValueError(f"roi={roi!r} and config.roi={config.roi!r} disagree; give the RoI once")
            config = dataclasses.replace(config or ExploreConfig(), roi=roi)
        config = config or ExploreConfig()
        self.config = config
        if base_env is not None:
            given = {k: v for k, v, default in (("terrain_seed", terrain_seed, 0), ("terrain", terrain, None),
                                                ("terrain_config", terrain_config, None), ("gravity", gravity, "moon"),
                                                ("controller", controller, "policy")) if v is not default and v != default}
            if given:
                raise ValueError(f"base_env= was given, so {sorted(given)} would be ignored; build the base env "
                                 f"with them instead")
        if base_env is None:
            base_env = ScoutLocomotionEnv(terrain=terrain, terrain_seed=terrain_seed, terrain_config=terrain_config,
                                          gravity=gravity, controller=controller, regolith_patches=regolith_patches)
        elif len(regolith_patches):
            raise ValueError("regolith_patches with a base_env: build the base env with its patches instead")
        self.base = base_env
        self.stack = mapping_stack(base_env, config.mapping, config.pose_noise)
        if config.height_scan_source == "map":
            base_env.unwrapped.scan_ground = MappedGround(self.stack)
        terrain = base_env.terrain
        self.roi = RegionOfInterest(tuple(config.roi_center), config.roi_side)
        x0, _, y0, _ = self.roi.bounds
        self.start_pose = (x0 - config.start_offset_m, self.roi.center_xy[1], 0.0)
        try:
            self.roi.check_inside(terrain.extent)
            if not bool(terrain.contains(np.array([self.start_pose[0]]), np.array([self.start_pose[1]]))[0]):
                raise ValueError(f"start {self.start_pose[:2]} ({config.start_offset_m} m west of RoI "
                                 f"{self.roi.bounds}) is outside the terrain {terrain.extent}")
        except ValueError as e:  # say what would fit: the RoI and the start west of it
            (ex0, ex1, ey0, ey1), (cx, cy) = terrain.extent, self.roi.center_xy
            largest = 2 * min(cx - ex0 - config.start_offset_m, ex1 - cx, cy - ey0, ey1 - cy)
            fits = (f"the largest roi that fits around centre {(cx, cy)} with the start {config.start_offset_m} m "
                    f"west of it (ExploreConfig.start_offset_m) is {largest:g} m" if largest > 0
                    else f"centre {(cx, cy)} leaves no room for a RoI and the start west of it")
            raise ValueError(f"roi={config.roi!r} (side {self.roi.side:g} m): {str(e).split('; ')[0]}; {fits}") from None
        self.navigator = Navigator(config.navigation)
        self.recorder = recorder
        self.fall_keepouts, self.hard_going_sites, self._cost_floor = [], [], None  # set per episode by reset()
        self.gave_up_ends = []
        K = config.exploration.max_candidates
        n = config.crop_cells
        self.action_space = gym.spaces.Discrete(K)
        self.observation_space = gym.spaces.Dict({
            # observed (0/1), C_nav / 252 (1 where unknown), elevation relative to the base (m, clipped to +-2)
            "map": gym.spaces.Box(-2.0, 2.0, shape=(3, n, n), dtype=np.float32),
            # x, y relative to the RoI centre / side, cos yaw, sin yaw, coverage (0..1), budget used (0..1)
            "robot": gym.spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float32),
            # per candidate: dx, dy (m, robot-relative world axes), J_nav, info gain (m^2); zeros when masked
            "candidates": gym.spaces.Box(-np.inf, np.inf, shape=(K, 4), dtype=np.float32),
        })

    # --- pictures --------------------------------------------------------------------------
    RENDER_MARGIN_M = 3.0  # drawn around the RoI: the approach and frontier targets just outside it
    RENDER_SIDE_PX = 780   # at most this many pixels across (whole pixels per map cell: RoI-A 780, B 720, C 460)

    def render(self):
        """(H, W, 3) uint8 top-down map of the RoI (render_mode "rgb_array"), else None. The robot is drawn at
        the pose the map is registered with (`info["pose_estimate"]`: ground truth unless pose noise is on)."""
        if self.render_mode is None:
            return None
        gm = self.global_map
        if gm is None:
            raise RuntimeError("ScoutExploreEnv.render() before reset(): there is no map yet")
        from scout_env.envs.render import map_picture
        xmin, xmax, ymin, ymax = self.roi.bounds
        m = self.RENDER_MARGIN_M
        cells = (xmax - xmin + 2 * m) / gm.resolution
        plan = self.navigator.plan
        path = plan.path_xy if plan is not None and plan.ok else None
        return map_picture(self.costmap(), gm.origin, gm.resolution, (xmin - m, xmax + m, ymin - m, ymax + m),
                           pose=self.pose(), targets=self.targets, roi_bounds=self.roi.bounds, path=path,
                           px_per_cell=max(1, int(self.RENDER_SIDE_PX // cells)))

    def close(self):
        self.base.close()  # the chase camera of a base env made with render_mode="rgb_array"
        super().close()

    # --- shared state ----------------------------------------------------------------------
    @property
    def global_map(self):
        return self.stack.get_wrapper_attr("global_map")

    def roi_mask(self):
        gm = self.global_map
        return self.explorer.roi_mask(gm.shape, gm.origin, gm.resolution)

    def coverage_pct(self) -> float:
        gm = self.global_map
        return 100.0 * self.explorer.coverage(gm.observed, gm.origin, gm.resolution)

    @property
    def sim_time(self) -> float:
        """Simulated time [s] since reset (the locomotion env's clock)."""
        return float(self._info["sim_time"])

    def pose(self):
        pos, rot = self._info["pose_estimate"]
        return np.array([pos[0], pos[1], np.arctan2(rot[1, 0], rot[0, 0])])

    def _check_pose_on_map(self) -> np.ndarray:
        """The pose estimate, or RuntimeError once it has left the global map (nothing can be planned from
        there: a registration drift, --pose-drift, large enough for the distance walked)."""
        pose = self.pose()
        x0, x1, y0, y1 = self.global_map.extent
        if not (x0 <= pose[0] < x1 and y0 <= pose[1] < y1):
            err = self._info.get("pose_error", np.zeros(3))
            raise RuntimeError(
                f"the pose estimate ({pose[0]:.2f}, {pose[1]:.2f}) m left the global map "
                f"(x {x0:g}..{x1:g}, y {y0:g}..{y1:g} m) at t = {self.sim_time:.1f} s, registration error "
                f"{float(np.hypot(err[0], err[1])):.2f} m (pose_noise: std {self.config.pose_noise.std_m:g} m, "
                f"drift {self.config.pose_noise.drift_per_m:g} m per m travelled, heading drift "
                f"{self.config.pose_noise.yaw_drift_rad_per_s:g} rad/s); use less drift or a smaller RoI")
        return pose

    def costmap(self, source: str = "combined", open_underfoot: bool = True) -> np.ndarray:
        """8-bit C_nav for planning: 'combined' (eq. 12 of T_c) or 'geometric' (T_g only, ablation).
        `open_underfoot=False`: the map as it is for a scout outside every fall keep-out (the keep-out the scout
        stands in is otherwise opened, `_open_keepout_underfoot`)."""
        gm = self.global_map
        if source == "combined":
            plain = gm.cost_nav_uint8()
        elif source == "geometric":
            plain = cost_from_traversability(gm["traversability_geometric"])
        else:
            raise ValueError(f"cost source {source!r}: expected 'combined' or 'geometric'")
        if self.config.slope_lethal_deg is not None:
            steep = gm.observed & (gm["slope"] > np.radians(self.config.slope_lethal_deg))  # NaN: not steep
            plain = np.where(steep, np.uint8(252), plain)
        cost = plain
        if self._cost_floor is not None:  # falls, hard going (unknown cells stay 255)
            cost = np.maximum(cost, self._cost_floor)
            if open_underfoot:
                self._open_keepout_underfoot(cost, plain)
        return cost

    def _open_keepout_underfoot(self, cost: np.ndarray, plain: np.ndarray) -> None:
        """A fall keep-out the scout stands in (a recovery backed it in, or it slid) is a memory, not
        a wall: its cells get at most `hard_going_cost` (dear but passable) while the scout is inside,
        so the planner leads it out by the shortest way instead of finding no path at all (RoI-B
        seed 2, sweep 20: 92 re-navigation goals failed in a row, the start cell walled in by 252s)."""
        rad = self.config.fall_keepout_radius_m
        x, y = self.pose()[:2]
        cap = np.uint8(self.config.hard_going_cost)
        for fx, fy in self.fall_keepouts:
            if np.hypot(x - fx, y - fy) <= rad:
                sl, disc = self._disc((fx, fy), rad)
                window, base = cost[sl], plain[sl]
                window[disc] = np.maximum(base[disc], np.minimum(window[disc], cap))

    def _raise_cost_floor(self, xy, radius: float, cost: int) -> None:
        """Cells within `radius` of `xy` get C_nav >= `cost` for the rest of the episode."""
        if self._cost_floor is None:
            self._cost_floor = np.zeros(self.global_map.observed.shape, np.uint8)
        sl, disc = self._disc(xy, radius)
        window = self._cost_floor[sl]
        window[disc] = np.maximum(window[disc], np.uint8(cost))

    def _remember_fall(self, xy) -> None:
        """Cells within `fall_keepout_radius_m` of `xy` (the pose estimate at a fall) become C_nav 252."""
        rad = self.config.fall_keepout_radius_m
        if rad <= 0:
            return
        self.fall_keepouts.append((float(xy[0]), float(xy[1])))
        self._raise_cost_floor(xy, rad, FALL_KEEPOUT_COST)

    def _remember_hard_going(self) -> bool:
        """A recovery started: cells within `hard_going_radius_m` of the path point that far ahead of
        the robot (the impasse lies ahead, and the robot, after backing up, stands at the disc's edge
        rather than inside it) get C_nav >= `hard_going_cost`; False when that memory is off."""
        rad = self.config.hard_going_radius_m
        if rad <= 0:
            return False
        xy = self.navigator.point_ahead(rad)
        if xy is None:
            xy = self.pose()[:2]
        self.hard_going_sites.append((float(xy[0]), float(xy[1])))
        self._raise_cost_floor(xy, rad, self.config.hard_going_cost)
        return True

    def _disc(self, xy, radius: float):
        """(window slices, bool disc mask in that window) of the global-map cells within `radius` of `xy`."""
        gm = self.global_map
        r = gm.resolution
        i, j = world_to_cell(np.asarray(xy, float), gm.origin, r)
        k = int(np.ceil(radius / r))
        H, W = gm.shape
        sl = (slice(max(i - k, 0), min(i + k + 1, H)), slice(max(j - k, 0), min(j + k + 1, W)))
        rows, cols = np.mgrid[sl]
        return sl, (rows - i) ** 2 + (cols - j) ** 2 <= (radius / r) ** 2

    def _slope_under(self, xy) -> float | None:
        """The map's steepest slope [rad] within the footprint (FALL_BODY_RADIUS_M) of `xy`; None if unmapped."""
        gm = self.global_map
        sl, disc = self._disc(xy, FALL_BODY_RADIUS_M)
        seen = disc & gm.observed[sl]
        if not seen.any():
            return None
        slope = gm["slope"][sl][seen]
        return float(np.nanmax(slope)) if np.isfinite(slope).any() else None

    def in_fall_keepout(self, xy) -> bool:
        """True if `xy` lies within fall_keepout_radius_m of a place where the scout fell."""
        rad = self.config.fall_keepout_radius_m
        return any(np.hypot(xy[0] - x, xy[1] - y) <= rad for x, y in self.fall_keepouts)

    # --- low-level driving -------------------------------------------------------------------
    def drive(self, goal_xy, stage: str, cost_source: str = "combined", time_limit_s: float | None = None,
              goal_tolerance: float | None = None, until=None, pass_through: bool = False,
              nav_overrides: dict | None = None) -> DriveResult:
        """Navigate to `goal_xy` on the live map: planner + RPP -> velocity commands -> policy.

        `until(info)` may end the drive early (returns True): then status is "explored".
        `pass_through`: an intermediate waypoint of a known route (Nav2's NavigateThroughPoses):
        no approach slow-down, the next leg starts while the robot is still walking.
        `nav_overrides`: NavigationConfig fields for this goal only (e.g. a lower wz_max).
        """
        gm = self.global_map
        t0 = self.sim_time
        cov0 = self.coverage_pct()
        cost = self.costmap(cost_source)
        observed = gm.observed
        st = self.navigator.set_goal(goal_xy, cost, observed, gm.origin, gm.resolution, self._check_pose_on_map(),
                                     t=t0, goal_tolerance=goal_tolerance, **(nav_overrides or {}),
                                     **({"approach_dist": 1e-3} if pass_through else {}))
        dist = energy = 0.0
        status, reason = st.state, st.reason
        last_check = t0
        hold = max(1, int(round(1.0 / (self.config.controller_rate_hz * self.base.config.control_dt))))
        k = 0
        action, clipped = self._clip_command(np.zeros(3))
        recent = self._recent_commands
        recoveries = st.recoveries
        while status == "active":
            info = self._info
            t = info["sim_time"]
            if time_limit_s is not None and t - t0 >= time_limit_s:
                status, reason = "timeout", f"step time limit {time_limit_s} s"
                break
            if until is not None and t - last_check >= self.config.en_route_check_s:
                last_check = t
                if until(info):
                    status, reason = "explored", "target surroundings mapped en route"
                    break
            if k % hold == 0:
                v = float(np.hypot(*info["base_vel_yaw_frame"][:2])) if "base_vel_yaw_frame" in info else 0.0
                pose = self._check_pose_on_map()
                slope = self._slope_under(pose[:2]) if self.navigator.config.steep_slope_deg is not None else None
                cmd, st = self.navigator.step(pose, v, cost, t, observed, slope_rad=slope)
                if st.state != "active":
                    status, reason = st.state, st.reason
                    break
                if st.recoveries > recoveries and self._remember_hard_going():
                    cost = self.costmap(cost_source)  # the re-plan after this recovery sees it
                recoveries = st.recoveries
                action, clipped = self._clip_command(cmd)  # held until the next navigator tick
            k += 1
            if clipped:  # counted per control step (a held navigator command counts once a step); never hidden
                self.n_clipped_commands += 1
            recent.append(action)
            self._obs_low, _, fallen, _, info = self.stack.step(action)
            self._info = info
            dist += info["distance_m"]
            energy += info.get("energy_abs_J", 0.0)
            if self.recorder is not None:
                self.recorder(info, STAGES[stage])
            if fallen:
                status, reason = "fallen", f"fall at t={info['sim_time']:.1f} s, base {np.round(info['base_pos'], 2).tolist()}"
                pos = info["base_pos"]
                self.fall_sites.append(fall_record(info["sim_time"], stage, (pos[0], pos[1], info.get("base_yaw", 0.0)),
                                                   list(recent), getattr(self.base, "terrain", None),
                                                   reason=info.get("fall_reason")))
                self._remember_fall(self.pose()[:2])
                break
            if info.get("sensor_frame"):
                cost = self.costmap(cost_source)
                observed = gm.observed
        nav = self.navigator.status  # this goal's recoveries (also after a fall, when the goal stays open)
        self.n_recoveries += nav.recoveries
        self.n_recoveries_no_progress += nav.no_progress
        gave_up = status == "failed" and nav.gave_up
        # where consecutive drives gave up (the mission's stuck-in-place rescue reads them); any other end breaks it
        self.gave_up_ends = [*self.gave_up_ends, self.pose()[:2].copy()] if gave_up else []
        return DriveResult(status, reason, self.sim_time - t0, dist, energy, self.coverage_pct() - cov0, gave_up)

    def _clip_command(self, cmd) -> tuple[np.ndarray, bool]:
        """(cmd clipped to the action space as float32, whether clipping changed it by > 1e-6)."""
        lo, hi = self.base.action_space.low, self.base.action_space.high
        out = np.clip(cmd, lo, hi)
        return out.astype(np.float32), bool(np.any(np.abs(out - cmd) > 1e-6))

    def _unknown_near(self, xy) -> float:
        """m^2 of RoI cells still unknown within the sensor disc around xy."""
        gm = self.global_map
        sl, disc = self._disc(xy, self.config.exploration.sensor_range_m)
        unknown = ~gm.observed[sl] & self.roi_mask()[sl]
        return float((unknown & disc).sum()) * gm.resolution * gm.resolution

    # --- gym API -----------------------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        pose = reset_pose_option(options)  # ValueError for anything but {"pose": (x, y, yaw)}
        self._episode_start = tuple(pose) if pose is not None else self.start_pose  # approach retries start here
        # the explorer first: the recorder's first row (the reset's depth frame) reads its coverage
        self.explorer = FrontierExplorer(self.roi, self.config.exploration, self.base.terrain.extent)
        self._obs_low, self._info = self.stack.reset(seed=seed, options={"pose": self._episode_start})
        if self.recorder is not None:
            self.recorder(self._info, STAGES["approach"])
        self.n_clipped_commands = 0
        self.n_recoveries = self.n_recoveries_no_progress = 0
        self.fall_sites = []  # fall_record() of every fall, in order (reported by the mission, never hidden)
        self.fall_keepouts = []  # (x, y) pose estimates of the falls the map remembers (fall_keepout_radius_m)
        self.hard_going_sites = []  # (x, y) path points just ahead of where a recovery started (hard_going_radius_m)
        self.stand_ups_in_place = 0  # stand-ups whose map place lay off the DEM in truth (`respawn`)
        self._cost_floor = None  # uint8 floor of costmap(): 252 near falls, hard_going_cost where it laboured
        self._recent_commands = collections.deque(maxlen=max(1, int(round(FALL_CONTEXT_S / self.base.config.control_dt))))
        self.targets, self.target_times, self.target_status = [], [], []
        # (x, y) where each of the latest consecutive drives gave up (DriveResult.gave_up); the streak runs on from
        # the approach into exploration and from exploration into re-navigation (the scout is not moved between
        # stages: three give-ups at one spot are stuck in place whichever stage they fall in)
        self.gave_up_ends = []
        self.falls = 0  # exploration steps that ended in a fall (approach falls: approach_falls)
        for _ in range(1 + self.config.approach_retries):
            self.approach = self._approach()
            if self.approach.status != "fallen":
                break
            self.respawn(self._episode_start)
        self.explorer.start(self.sim_time)
        self.explore_start_xy = self.pose()[:2].copy()
        self.explore_t0 = self.sim_time
        self._decide()
        return self._observation(), self._step_info(None)

    def _approach(self) -> DriveResult:
        """Paper III-B: head for the RoI centre; exploration starts once inside the RoI by the margin."""
        x0, x1, y0, y1 = self.roi.bounds
        m = self.config.approach_margin_m

        def inside(info):
            x, y = info["base_pos"][:2]
            return x0 + m <= x <= x1 - m and y0 + m <= y <= y1 - m

        res = self.drive(self.roi.center_xy, "approach", time_limit_s=self.config.step_time_limit_s,
                         goal_tolerance=max(self.config.roi_side / 2 - m, 0.25), until=inside)
        return res

    def _decide(self):
        gm = self.global_map
        self.decision = self.explorer.decide(self.costmap(), gm.observed, gm.origin, gm.resolution, self.pose()[:2],
                                             self.sim_time)

    def step(self, action):
        if self.decision.done:
            raise RuntimeError(f"episode is over ({self.decision.reason}); call reset()")
        a = np.asarray(action)
        if a.shape != () or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"action {action!r}: expected one integer in 0..{self.action_space.n - 1} "
                             f"(the index of a candidate target)")
        k = int(a)
        if not 0 <= k < self.action_space.n:
            raise ValueError(f"action {action!r} out of range: expected 0..{self.action_space.n - 1}")
        cand = self.decision.candidates
        cov0 = self.coverage_pct()
        if not cand.mask[k]:
            valid = np.flatnonzero(cand.mask).tolist()
            result = DriveResult("failed", f"invalid action {k}: valid candidates are {valid}", 0.0, 0.0, 0.0, 0.0)
        else:
            target = cand.xy[k].copy()
            # a step never runs past the exploration budget (paper III-C: 1200 s); before session 13 the last
            # step could overrun it by up to step_time_limit_s
            left = self.config.exploration.time_budget_s - (self.sim_time - self.explorer.t_start)
            result = self.drive(target, "explore", time_limit_s=min(self.config.step_time_limit_s, max(left, 0.0)),
                                goal_tolerance=self.config.target_tolerance_m, until=lambda info: self._unknown_near(target) < self.config.exploration.min_info_gain_m2)
            self.targets.append(target)
            self.target_times.append(self.sim_time)
            self.target_status.append(result.status)
            if result.status in ("reached", "explored"):
                self.explorer.report_reached(target)
            else:
                self.explorer.report_failed(target)
        fallen = result.status == "fallen"
        self.falls += int(fallen)
        if fallen:  # the episode ends here (info and step() say so) unless recover_from_fall() decides anew
            self.decision = dataclasses.replace(self.decision, done=True, reason="fall")
        else:
            self._decide()
        reward = (self.coverage_pct() - cov0) - self.config.reward_cost_per_s * result.sim_s
        terminated = fallen or (self.decision.done and self.decision.reason != "time_budget")
        truncated = (not fallen) and self.decision.done and self.decision.reason == "time_budget"
        return self._observation(), float(reward), bool(terminated), bool(truncated), self._step_info(result)

    def standable(self, xy, cost: np.ndarray | None = None) -> bool:
        """True if `xy` is ordinary ground to stand the scout up on: C_nav <= `safe_pose_max_cost` in every cell
        within `safe_pose_footprint_m` on `cost` (default: the combined costmap; fall keep-outs are 252 there),
        with its centre on the map."""
        return self.footprint_cost(xy, cost) <= self.config.safe_pose_max_cost

    def footprint_cost(self, xy, cost: np.ndarray | None = None) -> int:
        """The dearest C_nav within `safe_pose_footprint_m` of `xy` on `cost` (default: the combined costmap);
        256 when `xy` is off the map or its footprint off the DEM (`footprint_on_terrain`)."""
        cost = self.costmap() if cost is None else cost
        gm = self.global_map
        i, j = world_to_cell(np.asarray(xy, dtype=np.float64), gm.origin, gm.resolution)
        if not (0 <= i < cost.shape[0] and 0 <= j < cost.shape[1]) or not self.footprint_on_terrain(xy):
            return 256
        sl, disc = self._disc(xy, self.config.safe_pose_footprint_m)
        return int(cost[sl][disc].max())

    def footprint_on_terrain(self, xy) -> bool:
        """True if the body's footprint (`safe_pose_footprint_m`) at map place `xy` lies on the simulated DEM
        where `respawn` would stand the base, at `xy` minus the pose error: under a large registration error a
        place mapped inside can lie beyond the world's edge (RoI-C, 1 deg/min heading drift, session 29)."""
        err = self._info.get("pose_error", np.zeros(3))
        xlo, xhi, ylo, yhi = self._standing_bounds()
        x, y = float(xy[0]) - float(err[0]), float(xy[1]) - float(err[1])
        return xlo <= x <= xhi and ylo <= y <= yhi

    def _standing_bounds(self) -> tuple[float, float, float, float]:
        """Where the base can stand with its footprint on the DEM, in truth: the extent less the footprint."""
        r, (xmin, xmax, ymin, ymax) = self.config.safe_pose_footprint_m, self.base.terrain.extent
        return xmin + r, xmax - r, ymin + r, ymax - r

    def safe_poses(self, cost: np.ndarray | None = None) -> list[tuple[float, float, float]]:
        """Known walkable places to stand the scout up: the targets it reached, then where exploration began,
        then the start; `standable` ones first, most recent first in each group. (Standable by the centre cell
        alone made no difference over the 84 pooled episodes with a stand-up, session 21; session 24 judges
        the footprint, `safe_pose_footprint_m`, on `cost`, by default the combined costmap.)"""
        reached = [t for t, st in zip(self.targets, self.target_status) if st == "reached"]
        xys = reached[::-1] + ([self.explore_start_xy] if hasattr(self, "explore_start_xy") else [])
        xys = [xy for xy in xys if not self.in_fall_keepout(xy)] or xys  # not where it fell (if any is left)
        xys = xys or [np.array(self._episode_start[:2])]
        cost = self.costmap() if cost is None else cost
        xys = sorted(xys, key=lambda xy: not self.standable(xy, cost))  # stable: most recent first in each
        yaw = float(self.pose()[2])
        return [(float(xy[0]), float(xy[1]), yaw) for xy in xys]

    def safe_pose(self) -> tuple[float, float, float]:
        """Where to stand the scout up after a fall: the first of `safe_poses()`, i.e. the last target it
        reached (known walkable ground) that is `standable`, else where exploration began, else the start. The
        fall point itself is often in a crater or on a rock, from which no path may lead out."""
        return self.safe_poses()[0]

    def recover_from_fall(self) -> dict:
        """Stand the scout up at `safe_pose()` and go on with the same map and clock (mission protocol).

        A fall terminates the Gymnasium episode; `scout_env.mission` counts it and continues the
        paper's protocol from here instead. The failed target is blacklisted. Returns the step info.
        """
        self.respawn()
        if self.targets:
            self.explorer.report_failed(self.targets[-1])
        self._decide()
        return self._step_info(None)

    def recover_from_trap(self, max_tries: int = 10, stuck: bool = False) -> dict:
        """The robot is trapped (decision "unreachable", e.g. in a crater whose walls are lethal, or stuck in
        one place goal after goal, `scout_env.mission`): stand it up at the most recent of `safe_poses()` from
        which a frontier is reachable again, those farther than `trap_rescue_min_distance_m` from the trap
        first, in `stand_up_order` (standable ones, then the cheapest footprints <=
        `safe_pose_fallback_max_cost`), at most `max_tries` of them,
        and decide from there (the mission counts it as one rescue). `stuck`: the scout is stuck in place, not
        enclosed, so places within `trap_rescue_min_distance_m` are left out (they lie in the trap it could
        not walk out of; as the re-navigation rescue, `scout_env.mission.renav_rescue_pose`).
        Frontier cells within `trap_blacklist_radius_m` of the trap are no targets any more.
        The step info's "rescued" says whether the scout was stood up anywhere: False when no safe
        pose is cheap enough (the scout stays where it is, still trapped; its candidates are decided again
        without the blacklisted frontiers)."""
        x, y = (float(v) for v in self.pose()[:2])
        self.explorer.blacklist.append((x, y, self.config.trap_blacklist_radius_m))
        cost = self.costmap()
        near = lambda p: bool(np.hypot(p[0] - x, p[1] - y) <= self.config.trap_rescue_min_distance_m)
        poses = sorted(self.safe_poses(cost), key=near)  # far ones first; stable: most recent first in each
        if stuck:
            poses = [p for p in poses if not near(p)]
        # e.g. a target reached on a crater rim is not standable: the scout would slide back in
        fp = [self.footprint_cost(p[:2], cost) for p in poses]
        order = stand_up_order([c <= self.config.safe_pose_max_cost for c in fp], fp,
                               self.config.safe_pose_fallback_max_cost, group=lambda i: near(poses[i]))
        tries = [poses[i] for i in order]
        for pose in tries[:max_tries]:
            self.respawn(pose)
            self._decide()
            if self.decision.reason != "unreachable":
                break
        if not tries:
            self._decide()  # where it stands, without the frontiers just blacklisted around the trap
        return {**self._step_info(None), "rescued": bool(tries)}

    def respawn(self, pose=None) -> None:
        """Stand the scout up where the map has `pose` (x, y, yaw), by default `safe_pose()`. Stand-up places
        are chosen on the map, in the pose estimate's frame, and the estimate keeps its registration error
        through a stand-up: the base goes to pose minus that error, so the estimate lands on `pose` (with
        ground-truth poses the two are the same). Where that puts the body off the DEM (`footprint_on_terrain`:
        an estimate many metres off), the scout is stood up where it is instead, moved onto the DEM if it walked
        to the world's edge (`stand_ups_in_place` counts these)."""
        x, y, yaw = self.safe_pose() if pose is None else pose
        err = self._info.get("pose_error", np.zeros(3))
        if not self.footprint_on_terrain((x, y)):
            # the estimate is so far off that the map place lies beyond the simulated world (every candidate did,
            # or the caller's fallback took one): stand the scout up where it is, its body moved onto the DEM if it
            # walked to the edge (the estimate keeps its error), and count it
            xlo, xhi, ylo, yhi = self._standing_bounds()
            bx, by = (float(v) for v in self._info["base_pos"][:2])
            x = min(max(bx, xlo), xhi) + float(err[0])
            y = min(max(by, ylo), yhi) + float(err[1])
            self.stand_ups_in_place += 1
        # a heading drift: the base turns so that the estimate faces `yaw` (without one, exactly 0: no round-off)
        reg = self.config.mapping.registration
        heading = self.config.pose_noise.turns_heading or (reg.enabled and reg.estimate_yaw)
        yaw_err = yaw_error_of(self._info) if heading else 0.0
        info = self.base.respawn((float(x - err[0]), float(y - err[1]), float(yaw - yaw_err)))
        self.stack.get_wrapper_attr("mapper").proprio.break_continuity()  # not the fall site's contacts and path
        self.gave_up_ends = []  # a new place: the streak of drives that gave up where it stood is over
        self._recent_commands.clear()  # a later fall's context starts at the respawn
        rot = quat_wxyz_to_matrix(info["base_quat"])
        info["pose_estimate"] = (info["base_pos"] + err, rot_z(yaw_err) @ rot if yaw_err else rot)
        self._info = {**self._info, **info}

    @property
    def approach_falls(self) -> int:
        """Falls on the way into the RoI (each stood up at the start and retried; the mission counts them)."""
        return sum(f["stage"] == "approach" for f in self.fall_sites)

    # --- observation / info ----------------------------------------------------------------
    def _observation(self):
        gm = self.global_map
        cfg = self.config
        n, s = cfg.crop_cells, cfg.crop_stride
        pose = self.pose()
        i, j = world_to_cell(pose[:2], gm.origin, gm.resolution)
        half = n * s // 2
        rows = np.clip(np.arange(i - half, i + half, s), 0, gm.shape[0] - 1)
        cols = np.clip(np.arange(j - half, j + half, s), 0, gm.shape[1] - 1)
        obs_mask = gm.observed[np.ix_(rows, cols)]
        cost = self.costmap()[np.ix_(rows, cols)].astype(np.float32)
        elev = gm["elevation"][np.ix_(rows, cols)] - float(self._info["base_pos"][2])
        crop = np.stack([obs_mask.astype(np.float32), np.where(cost == 255, 1.0, cost / 252.0),
                         np.clip(np.nan_to_num(elev, nan=0.0), -2.0, 2.0)]).astype(np.float32)
        side = self.roi.side
        used = (self.sim_time - self.explore_t0) / cfg.exploration.time_budget_s
        robot = np.array([(pose[0] - self.roi.center_xy[0]) / side, (pose[1] - self.roi.center_xy[1]) / side,
                          np.cos(pose[2]), np.sin(pose[2]), self.coverage_pct() / 100.0, used], dtype=np.float32)
        K = self.action_space.n
        cands = np.zeros((K, 4), np.float32)
        c = self.decision.candidates
        if c is not None:
            m = c.mask
            cands[m, 0:2] = c.xy[m] - pose[:2]
            cands[m, 2] = c.j_nav[m]
            cands[m, 3] = c.info_gain[m]
        return {"map": crop, "robot": robot, "candidates": cands}

    def _step_info(self, result: DriveResult | None) -> dict:
        c = self.decision.candidates
        K = self.action_space.n
        return {
            "action_mask": c.mask.copy() if c is not None else np.zeros(K, bool),
            # padded (invalid) rows: score +inf, xy 0; the mask says which rows are real
            "candidate_score": np.where(c.mask, c.score, np.inf) if c is not None else np.full(K, np.inf),
            "candidate_xy": np.where(c.mask[:, None], c.xy, 0.0) if c is not None else np.zeros((K, 2)),
            "coverage_pct": self.coverage_pct(), "sim_time": self.sim_time,
            "explore_time_s": self.sim_time - self.explore_t0,
            "stop_reason": self.decision.reason, "falls": self.falls, "targets": len(self.targets),
            "nav_status": None if result is None else result.status,
            "nav_reason": None if result is None else result.reason,
            "step_distance_m": 0.0 if result is None else result.distance_m,
            "step_energy_J": 0.0 if result is None else result.energy_J,
            "approach_status": self.approach.status, "approach_falls": self.approach_falls,
            "clipped_commands": self.n_clipped_commands,
            "recoveries": self.n_recoveries, "recoveries_no_progress": self.n_recoveries_no_progress,
        }
