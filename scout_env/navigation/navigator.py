"""Navigator: global planner + regulated pure pursuit + stuck detection and recovery."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .config import NavigationConfig
from .costs import cost_lut
from .grid import in_bounds, world_to_cell
from .planner import Plan, path_blocked, plan_path
from .rpp import RegulatedPurePursuit, cap_turn_rate
from .stuck import ProgressChecker, StuckDetector

__all__ = ["NavStatus", "Navigator", "arc_collides"]

GO2_HALF_LENGTH_M = 0.35  # base centre to the rear end of the body (0.7 m long)


@dataclass(frozen=True)
class NavStatus:
    state: str  # "active", "reached" or "failed"
    reason: str = ""  # why it failed (or what it is doing while active)
    replans: int = 0
    recoveries: int = 0
    path_length_m: float = 0.0  # of the current plan
    no_progress: int = 0  # of the recoveries, those started by the progress checker (the rest: stuck)
    gave_up: bool = False  # failed because max_recoveries were spent (not for want of a path or time)


def arc_collides(pose, v, wz, horizon_m, cost_nav, observed, origin, resolution, lethal_cost) -> bool:
    """True if the arc driven at (v, wz) from pose (x, y, yaw) enters a known lethal cell within
    horizon_m of path length. Sampled every half cell; where two samples are diagonal neighbours both
    cells of the corner between them count (the arc may cut it). The robot's own cell is excluded."""
    s = np.arange(0.5 * resolution, horizon_m + 1e-9, 0.5 * resolution) * np.sign(v)
    if s.size == 0:
        return False
    x, y, yaw = (float(c) for c in pose)
    k = wz / v if v != 0 else 0.0
    if abs(k) < 1e-9:
        pts = np.stack([x + s * np.cos(yaw), y + s * np.sin(yaw)], axis=1)
    else:  # circle of radius 1/k
        pts = np.stack([x + (np.sin(yaw + k * s) - np.sin(yaw)) / k,
                        y - (np.cos(yaw + k * s) - np.cos(yaw)) / k], axis=1)
    start = world_to_cell(np.array([x, y]), origin, resolution)
    ij = np.concatenate([start[None, :], world_to_cell(pts, origin, resolution)])
    step = np.diff(ij, axis=0)
    diag = np.flatnonzero((step[:, 0] != 0) & (step[:, 1] != 0))
    corners = np.concatenate([ij[diag] + step[diag] * [1, 0], ij[diag] + step[diag] * [0, 1]])
    ij = np.concatenate([ij[1:], corners])
    ij = ij[in_bounds(ij, cost_nav.shape) & np.any(ij != start, axis=1)]
    c = cost_nav[ij[:, 0], ij[:, 1]]
    hit = (c >= lethal_cost) & (c != 255)
    if observed is not None:
        hit &= observed[ij[:, 0], ij[:, 1]]
    return bool(hit.any())


class Navigator:
    """Drive to a goal on the costmap; `step` once per control tick.

    Replans every replan_period_s and whenever a cell of the current path becomes blocked.
    On stuck (no motion) or no progress along the path: back up (skipped when a lethal cell
    is behind), rotate (alternating direction), replan; after max_recoveries the goal fails.
    Also fails when no path exists or after the per-goal time limit. Fall detection is the
    environment's job.
    """

    def __init__(self, config: NavigationConfig = NavigationConfig()):
        self.config = config
        self._goal = None
        self._plan_obj = None  # the current goal's plan (None until one succeeds)
        self._status = NavStatus("failed", "no goal set")

    # ----------------------------------------------------------------- goal / planning
    def set_goal(self, goal_xy, cost_nav, observed, origin, resolution, robot_pose, t: float = 0.0,
                 goal_tolerance: float | None = None, **overrides) -> NavStatus:
        """Plan to goal_xy from robot_pose (x, y, yaw); returns the initial status.

        goal_tolerance overrides config.goal_tolerance for this goal (e.g. a larger one for
        the approach to the RoI centre); other NavigationConfig fields may be overridden for
        this goal too (e.g. approach_dist=0 for a pass-through waypoint).
        """
        if goal_tolerance is not None:
            overrides["goal_tolerance"] = goal_tolerance
        cfg = dataclasses.replace(self.config, **overrides) if overrides else self.config
        self._cfg = cfg
        self._goal = np.asarray(goal_xy, dtype=np.float64)
        if self._goal.shape != (2,) or not np.all(np.isfinite(self._goal)):
            raise ValueError(f"goal_xy must be a finite (x, y), got {goal_xy!r}")
        self._origin = np.asarray(origin, dtype=np.float64)
        self._resolution = float(resolution)
        self._rpp = RegulatedPurePursuit(cfg)
        self._stuck = StuckDetector(cfg.stuck_window_s, cfg.stuck_min_progress_m, cfg.stuck_min_yaw)
        self._progress = (ProgressChecker(cfg.progress_window_s, cfg.progress_min_m)
                          if cfg.progress_window_s > 0 else None)
        self._replans = -1
        self._recoveries = 0
        self._no_progress = 0
        self._recovery_t0 = None
        self._t_start = float(t)
        self._plan_obj = None  # not the previous goal's path (its length, its picture) if this one finds none
        plan = self._plan(cost_nav, observed, robot_pose, t)
        if not plan.ok:
            return self._finish("failed", plan.reason)
        self._deadline = self._t_start + cfg.goal_timeout_base_s + cfg.goal_timeout_factor * plan.length_m / cfg.v_max
        self._status = NavStatus("active", "tracking", self._replans, 0, plan.length_m)
        return self._status

    def _plan(self, cost_nav, observed, robot_pose, t) -> Plan:
        plan = plan_path(cost_nav, np.asarray(robot_pose, float)[:2], self._goal, self._origin,
                         self._resolution, self._cfg, observed)
        self._replans += 1
        self._t_plan = float(t)
        if plan.ok:
            self._plan_obj = plan
            self._rpp.set_path(plan.path_xy)
            if self._progress is not None:
                self._progress.rebase(t, plan.length_m)
        return plan

    def _finish(self, state, reason, gave_up: bool = False):
        self._status = NavStatus(state, reason, max(self._replans, 0), self._recoveries,
                                 self._plan_obj.length_m if self._plan_obj is not None else 0.0, self._no_progress,
                                 gave_up)
        self._goal = None
        return self._status

    def cancel(self, reason: str = "cancelled") -> NavStatus:
        """Give up the current goal (reported as failed with `reason`)."""
        if self._goal is not None:
            return self._finish("failed", reason)
        return self._status

    @property
    def status(self) -> NavStatus:
        return self._status

    @property
    def plan(self) -> Plan | None:
        return self._plan_obj

    def point_ahead(self, distance_m: float) -> np.ndarray | None:
        """World xy `distance_m` along the current path past the point the robot last tracked (the
        path's end if it is shorter); None without a path. Where the stretch the robot is on leads."""
        if not (np.isfinite(distance_m) and distance_m >= 0):
            raise ValueError(f"distance_m must be finite and >= 0, got {distance_m!r}")
        rpp = getattr(self, "_rpp", None)  # made by set_goal
        path = None if rpp is None else rpp.path
        if path is None:
            return None
        rest = path[min(rpp.progress_index, len(path) - 1):]
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(rest, axis=0).T))])
        k = int(np.searchsorted(arc, distance_m))
        if k >= len(rest):
            return rest[-1].copy()
        if k == 0:
            return rest[0].copy()
        w = (distance_m - arc[k - 1]) / (arc[k] - arc[k - 1])
        return rest[k - 1] + w * (rest[k] - rest[k - 1])

    # ------------------------------------------------------------------------ control
    def step(self, robot_pose, v_current: float, cost_nav, t: float, observed=None, slope_rad: float | None = None):
        """One control tick -> (cmd (3,) = (vx, vy, wz), NavStatus). `slope_rad`: the map's slope under
        the footprint, for the turn-rate regulation (config.steep_slope_deg; None = not known)."""
        zero = np.zeros(3)
        if self._goal is None:
            return zero, self._status
        cfg = self._cfg
        pose = np.asarray(robot_pose, dtype=np.float64)
        if t > self._deadline:
            return zero, self._finish("failed", f"timeout after {t - self._t_start:.1f} s")
        if self._recovery_t0 is not None:
            cmd = self._recovery_cmd(t)
            if cmd is not None:
                return cmd, self._active("recovering")
            self._recovery_t0 = None
            self._stuck.reset()
            if self._progress is not None:
                self._progress.reset()
            plan = self._plan(cost_nav, observed, pose, t)
            if not plan.ok:
                return zero, self._finish("failed", f"after recovery: {plan.reason}")
        idx = self._rpp.progress_index
        if (t - self._t_plan >= cfg.replan_period_s
                or path_blocked(self._plan_obj.path_ij, cost_nav, cfg.path_cost, observed, idx)):
            plan = self._plan(cost_nav, observed, pose, t)
            if not plan.ok:
                return zero, self._finish("failed", plan.reason)
        cmd, diag = self._rpp.compute(pose, v_current, self._cost_at(cost_nav, observed, pose))
        if diag.mode == "reached":
            return zero, self._finish("reached", "")
        if (cfg.steep_slope_deg is not None and slope_rad is not None
                and slope_rad > np.deg2rad(cfg.steep_slope_deg)):
            cmd = cap_turn_rate(cmd, cfg.steep_wz_max, cfg.keep_curvature_on_wz_limit)
        if cfg.collision_check_s > 0:
            cmd = self._collision_guard(cmd, diag.carrot_xy, pose, cost_nav, observed)
        stuck = self._stuck.update(t, pose, cmd)
        # both checkers see every tick (the progress window runs on while the stuck one fires)
        no_progress = self._progress is not None and self._progress.update(t, diag.remaining, cmd)
        if stuck or no_progress:
            self._recoveries += 1
            self._no_progress += int(not stuck)
            if self._recoveries > cfg.max_recoveries:
                what = "stuck: no motion" if stuck else "no progress along the path"
                return zero, self._finish("failed", f"{what} after {cfg.max_recoveries} recoveries", gave_up=True)
            self._recovery_t0 = float(t)
            self._recovery_backup = self._backup_clear(cost_nav, observed, pose)
            return self._recovery_cmd(t), self._active("recovering")
        return cmd, self._active("tracking")

    def _collision_guard(self, cmd, carrot_xy, pose, cost_nav, observed):
        """cmd, or a turn in place towards the carrot when cmd's arc (up to collision_check_s, no farther
        than the carrot) enters a lethal cell; the stuck detector and replanning take it from there."""
        cfg = self._cfg
        horizon = min(cfg.collision_check_s * abs(cmd[0]), float(np.hypot(*(carrot_xy - pose[:2]))))
        if horizon > 0 and arc_collides(pose, cmd[0], cmd[2], horizon, cost_nav, observed, self._origin,
                                        self._resolution, cfg.path_cost.lethal_cost):
            heading = np.arctan2(carrot_xy[1] - pose[1], carrot_xy[0] - pose[0]) - pose[2]
            return np.array([0.0, 0.0, np.copysign(cfg.rotate_to_heading_wz, np.sin(heading))])
        return cmd

    def _active(self, what):
        self._status = NavStatus("active", what, self._replans, self._recoveries, self._plan_obj.length_m,
                                 self._no_progress)
        return self._status

    def _recovery_cmd(self, t):
        """Back up (unless blocked behind), then rotate in place, alternating the direction
        from one recovery to the next; None once both phases are over."""
        cfg = self._cfg
        dt = t - self._recovery_t0
        t_back = cfg.recovery_backup_s if self._recovery_backup else 0.0
        if dt < t_back:
            return np.array([-cfg.recovery_backup_speed, 0.0, 0.0])
        if dt < t_back + cfg.recovery_rotate_s:
            sign = 1.0 if self._recoveries % 2 == 1 else -1.0
            return np.array([0.0, 0.0, sign * cfg.recovery_rotate_wz])
        return None

    def _backup_clear(self, cost_nav, observed, pose) -> bool:
        """No blocked cell within the backup distance plus the Go2's half-length behind."""
        cfg = self._cfg
        reach = cfg.recovery_backup_speed * cfg.recovery_backup_s + GO2_HALF_LENGTH_M
        d = np.arange(self._resolution, reach + 1e-9, self._resolution / 2)
        pts = pose[None, :2] - d[:, None] * np.array([np.cos(pose[2]), np.sin(pose[2])])[None, :]
        ij = world_to_cell(pts, self._origin, self._resolution)
        if not in_bounds(ij, cost_nav.shape).all():
            return False
        code = cost_nav[ij[:, 0], ij[:, 1]]
        if observed is not None:
            code = np.where(observed[ij[:, 0], ij[:, 1]], code, 255)
        return not bool((cost_lut(cfg.path_cost)[code] < 0).any())

    def _cost_at(self, cost_nav, observed, pose):
        ij = world_to_cell(pose[:2], self._origin, self._resolution)
        if not in_bounds(ij, cost_nav.shape):
            return 252.0
        c = int(cost_nav[ij[0], ij[1]])
        if c == 255 or (observed is not None and not observed[ij[0], ij[1]]):
            u = self._cfg.path_cost.unknown_cost
            return 252.0 if u is None else float(u)
        return float(c)
