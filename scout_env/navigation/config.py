"""All tunables of the navigation stack (planner, RPP, stuck detection, navigator)."""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from scout_env.locomotion.spec import COMMAND_HIGH, COMMAND_LOW, as_written
from scout_env.validation import check_integers

from .costs import PathCost

# Velocity command box accepted by the locomotion policy: the spec's float32 limits as the decimal values
# they were written as (-0.6, not -0.6000000238), so that clipping to them gives the same numbers as before
VX_LIMITS, VY_LIMITS, WZ_LIMITS = zip(as_written(COMMAND_LOW), as_written(COMMAND_HIGH))


@dataclass(frozen=True)
class NavigationConfig:
    # --- global planner -------------------------------------------------------------
    # eq. (16) cost model, shared with the exploration sweep so J_nav == plan cost
    path_cost: PathCost = field(default_factory=PathCost)
    # moving-average window (waypoints) on the grid path: removes the 45-degree staircase
    # (<= half a cell of lateral shift) that would otherwise wiggle the RPP curvature
    path_smoothing_window: int = 5
    # a goal in a lethal / unreachable cell is moved to the cheapest reachable cell within
    # this radius (Nav2 planners' `tolerance`); exploration targets sit on frontier edges
    goal_search_radius_m: float = 0.3
    # re-plan period: the map grows ~0.5 m per second of walking, so a 2 s old plan ignores
    # ~1 m of new terrain; blocked paths are re-planned immediately anyway
    replan_period_s: float = 2.0
    # --- regulated pure pursuit (Nav2 defaults unless noted) -------------------------
    v_max: float = 0.6  # evaluation protocol: v_max <= 0.6 m/s
    lookahead_time: float = 1.5  # Nav2 lookahead_time
    min_lookahead: float = 0.3  # Nav2 min_lookahead_dist
    max_lookahead: float = 0.9  # Nav2 max_lookahead_dist
    regulated_min_radius: float = 0.9  # Nav2 regulated_linear_scaling_min_radius
    regulated_min_speed: float = 0.25  # Nav2 regulated_linear_scaling_min_speed
    # cost regulation (Nav2 scales by obstacle distance; we scale by the robot cell's
    # C_nav): linear from 1 at the threshold to cost_min_scale at C_nav = 252.
    # 100 ~ T_c 0.6: normal regolith (C ~ 50) is walked at full speed.
    cost_regulation_threshold: float = 100.0
    cost_min_scale: float = 0.5
    approach_dist: float = 0.6  # Nav2 approach_velocity_scaling_dist
    min_approach_speed: float = 0.05  # Nav2 min_approach_linear_velocity
    # Nav2 rotates in place beyond 45 deg (0.785); a legged base turns well while walking, so only
    # beyond 1.2 rad (~70 deg). Measured on RoI-A seed 0 with the learned policy (full physics):
    # 0.785 -> 462 s / 160 m / 2 falls, 1.2 -> 290 s / 136 m / 1 fall to >= 98.8 % coverage.
    rotate_to_heading_min_angle: float = 1.2
    # Nav2 uses 1.8 rad/s; the policy accepts |wz| <= 1.0 and tracks it within ~0.12 rad/s
    rotate_to_heading_wz: float = 1.0
    # forward speed while rotating to heading: 0 = in place (Nav2). A tight walking arc (radius vx / wz)
    # is an option for legged bases: eval.slope_envelope (run-2 policy) has (0, 0, 1) falling in 6 of 16
    # runs on 20 deg planes and (0.3, 0, 1) in none up to 25 deg, turning at 0.92 rad/s. Off: in exploration
    # (RoI-C seeds 1-5) a 0.3 m/s arc fell 12 times against 10 in place (eval/NOTES.md, session 5).
    rotate_to_heading_vx: float = 0.0
    wz_max: float = 1.0  # policy command limit
    # when |v * kappa| exceeds wz_max, slow v so the robot stays on the arc (a tracking aid;
    # Nav2 clamps wz alone and drifts off the arc)
    keep_curvature_on_wz_limit: bool = True
    # slope regulation of the turn rate (not in Nav2): where the map's slope under the footprint exceeds
    # steep_slope_deg, |wz| is capped at steep_wz_max (v scaled down with it to keep the arc). The
    # policy's terrain curriculum ends at 20-25 deg slopes; beyond them tight turns are where it fell
    # (sweep 18: median body-max slope at a fall 35-38 deg, |wz| ~ 1). Off (None): at 25 deg on RoI-A
    # seeds 1-10 (paired with sweep 21) falls 3 -> 3, exploration +17 s, its CoT +0.19, one rescue.
    steep_slope_deg: float | None = None
    steep_wz_max: float = 0.6
    goal_tolerance: float = 0.25  # Nav2 xy_goal_tolerance
    # Nav2 use_collision_detection / max_allowed_time_to_collision_up_to_carrot (1 s in Nav2): the
    # commanded arc is projected up to this time (no farther than the carrot); if it enters a known
    # lethal cell the base stops and turns in place towards the carrot. Off (0) by default: with the
    # learned policy on RoI-A seed 0 it fired on crater walls and cost 443 vs 299 s and 4 vs 2 falls
    # (turning in place on a slope); a zero-footprint point robot needs it (pure pursuit cuts corners).
    collision_check_s: float = 0.0
    # closest-point search window ahead of the last progress index (Nav2
    # max_robot_pose_search_dist, here along the path): stops loops snapping to the far end
    closest_search_dist: float = 2.0
    # --- stuck detection and recovery -------------------------------------------------
    # stuck: commanded motion for stuck_window_s but the base moved < stuck_min_progress_m
    # and turned < stuck_min_yaw; at 0.25 m/s (regulated min speed) 6 s is 1.5 m, so
    # 0.2 m of progress is a clear failure, not slow walking
    stuck_window_s: float = 6.0
    stuck_min_progress_m: float = 0.2
    stuck_min_yaw: float = 0.35
    # no progress: the path length left must fall by progress_min_m within progress_window_s of
    # commanded motion (Nav2 SimpleProgressChecker: 0.5 m in 10 s); catches a base rocking in one spot,
    # which moves and turns enough for the stuck test. 0 s = off. At the 0.25 m/s floor of the
    # regulated speed 0.5 m takes 2 s; a rotate-to-heading of pi rad at 1 rad/s takes 3.1 s.
    progress_window_s: float = 10.0
    progress_min_m: float = 0.5
    # recovery: back up, then rotate, then re-plan (Nav2 default BT: backup 0.3 m, spin)
    recovery_backup_speed: float = 0.2
    recovery_backup_s: float = 1.5
    recovery_rotate_wz: float = 0.6
    recovery_rotate_s: float = 2.5
    max_recoveries: int = 3  # then the target is reported failed (-> blacklisted)
    # per-goal time limit: base + factor * planned length / v_max; 3x leaves room for
    # regulation, rotations and one or two recoveries
    goal_timeout_base_s: float = 20.0
    goal_timeout_factor: float = 3.0

    def __post_init__(self):
        pos = ["lookahead_time", "min_lookahead", "max_lookahead", "regulated_min_radius",
               "approach_dist", "goal_tolerance", "closest_search_dist", "replan_period_s",
               "stuck_window_s", "stuck_min_progress_m", "stuck_min_yaw", "progress_min_m", "v_max",
               "rotate_to_heading_wz", "wz_max", "goal_timeout_base_s", "goal_timeout_factor"]
        nonneg = ["regulated_min_speed", "min_approach_speed", "goal_search_radius_m", "rotate_to_heading_vx",
                  "cost_regulation_threshold", "recovery_backup_speed", "recovery_backup_s",
                  "recovery_rotate_wz", "recovery_rotate_s", "rotate_to_heading_min_angle", "collision_check_s",
                  "progress_window_s"]
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in pos and not (np.isfinite(v) and v > 0):
                raise ValueError(f"{f.name} must be finite and > 0, got {v!r}")
            if f.name in nonneg and not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{f.name} must be finite and >= 0, got {v!r}")
        check_integers(self, {"path_smoothing_window": 1, "max_recoveries": 0})
        if not self.v_max <= VX_LIMITS[1]:
            raise ValueError(f"v_max must be <= {VX_LIMITS[1]} m/s (policy limit), got {self.v_max!r}")
        if not self.wz_max <= WZ_LIMITS[1]:
            raise ValueError(f"wz_max must be <= {WZ_LIMITS[1]} rad/s (policy limit), got {self.wz_max!r}")
        if self.min_lookahead > self.max_lookahead:
            raise ValueError(f"min_lookahead {self.min_lookahead} > max_lookahead {self.max_lookahead}")
        if not 0.0 < self.cost_min_scale <= 1.0:
            raise ValueError(f"cost_min_scale must be in (0, 1], got {self.cost_min_scale!r}")
        if self.rotate_to_heading_vx > self.v_max:
            raise ValueError(f"rotate_to_heading_vx {self.rotate_to_heading_vx!r} must be <= v_max {self.v_max!r}")
        if self.steep_slope_deg is not None and not (np.isfinite(self.steep_slope_deg) and 0 <= self.steep_slope_deg < 90):
            raise ValueError(f"steep_slope_deg must be None or in [0, 90) deg, got {self.steep_slope_deg!r}")
        if not (np.isfinite(self.steep_wz_max) and 0 < self.steep_wz_max <= WZ_LIMITS[1]):
            raise ValueError(f"steep_wz_max must be in (0, {WZ_LIMITS[1]}] rad/s, got {self.steep_wz_max!r}")
        if self.rotate_to_heading_wz > self.wz_max or self.recovery_rotate_wz > self.wz_max:
            raise ValueError("rotate_to_heading_wz and recovery_rotate_wz must be <= wz_max")
        if self.recovery_backup_speed > -VX_LIMITS[0]:
            raise ValueError(f"recovery_backup_speed must be <= {-VX_LIMITS[0]}, got {self.recovery_backup_speed!r}")
        if self.path_smoothing_window < 1 or int(self.path_smoothing_window) != self.path_smoothing_window:
            raise ValueError(f"path_smoothing_window must be an integer >= 1, got {self.path_smoothing_window!r}")
        if self.max_recoveries < 0 or int(self.max_recoveries) != self.max_recoveries:
            raise ValueError(f"max_recoveries must be an integer >= 0, got {self.max_recoveries!r}")
