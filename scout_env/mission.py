"""The paper's evaluation protocol (III-B, III-C) as one function: `run_mission(MissionConfig)`.

approach the RoI -> frontier exploration with the eq. 17 agent until no valid frontier remains
or 1200 s pass -> re-navigation of the same target sequence on the accumulated map. Everything
runs in full physics with the learned policy (ScoutLocomotion-v0 under ScoutExplore-v0).
"""
from __future__ import annotations

import collections
import dataclasses
import numbers
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scout_env.envs.explore import STAGES, ExploreConfig, ScoutExploreEnv, check_roi, stand_up_order
from scout_env.locomotion.spec import MOTIONS, motion_of_command
from scout_env.mapping.config import REGISTRATION_OPTIONS, registration_needs_error
from scout_env.mapping.wrappers import GYRO_BIAS_STATS, PoseNoiseConfig, yaw_error_of
from scout_env.provenance import runtime_environment
from scout_env.scene import GRAVITY
from scout_env.sensors.depth import DepthSensorConfig
from scout_env.terrain.regolith import RegolithConfig, on_regolith, regolith_patches
from scout_env.validation import check_bools, check_choice, check_integers, check_numbers

RENAV_COSTS = ("combined", "geometric")


def _is_number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)
POSE_NOISE_MODEL = "white noise on each depth frame's registration, drift in the state estimate"
STABILITY_REFERENCES = ("fixed", "gait")


# MissionConfig's registration switches by the RegistrationConfig option each sets (REGISTRATION_NEEDS' chain)
REGISTRATION_FIELDS = dict(zip(REGISTRATION_OPTIONS, ("pose_registration", "pose_registration_yaw",
                                                      "pose_registration_gyro_bias",
                                                      "pose_registration_gyro_bias_blended"), strict=True))


@dataclass(frozen=True)
class MissionConfig:
    roi: str | float = "A"          # "A" 20x20 m, "B" 30x30 m, "C" 40x40 m, or the side in m of a square RoI
    seed: int = 0                   # terrain seed (and episode rng)
    gravity: str = "moon"           # "moon" | "earth"
    policy_path: str | None = None  # None = shipped policy for that gravity
    v_max: float = 0.6              # m/s cap of the navigation commands (issue #5/#6 protocol)
    time_budget_s: float = 1200.0   # paper III-C
    renav_cost: str = "combined"    # re-navigation costmap: "combined" (paper) | "geometric" (no proprioception)
    pose_noise_std: float = 0.0     # m, white noise on each depth frame's registration pose (ablation)
    pose_drift_per_m: float = 0.0   # m of registration drift per m travelled (ablation)
    # scan-to-map registration of each depth frame (MappingConfig.registration, beyond the paper): the remedy for
    # pose noise and drift that the ablation measures; on here sets explore.mapping.registration.enabled
    pose_registration: bool = False
    # heading drift of the state estimate (PoseNoiseConfig.yaw_drift_rad_per_s, a gyro bias; beyond the paper,
    # session 28) and registration that estimates the yaw too (RegistrationConfig.estimate_yaw; needs
    # pose_registration)
    pose_yaw_drift_rad_per_s: float = 0.0
    pose_registration_yaw: bool = False
    # the gyro bias estimated from those yaw matches and taken off the gyro rate (RegistrationConfig.
    # estimate_gyro_bias; session 33, for a scout without a heading sensor; needs pose_registration_yaw)
    pose_registration_gyro_bias: bool = False
    # ... dating the ground by the local map's blended frame times (RegistrationConfig.gyro_bias_blended_map_time;
    # session 34; needs pose_registration_gyro_bias)
    pose_registration_gyro_bias_blended: bool = False
    # an absolute heading fix (a sun sensor; PoseNoiseConfig.heading_fix_period_s, 0 = none) every this many s,
    # of this accuracy (session 32)
    pose_heading_fix_period_s: float = 0.0
    pose_heading_fix_std_rad: float = PoseNoiseConfig.heading_fix_std_rad
    renavigate: bool = True
    # turn-rate cap (rad/s) of the navigator during re-navigation only (also its rotate-to-heading rate);
    # None = the exploration settings. Half of sweep 18's falls came re-navigating on tight pivot arcs
    # (|wz| ~ 1 rad/s); capped everywhere the scout fell less but explored 107 s slower. Capped in
    # re-navigation only at 0.6 (sweep 20, 30 episodes): falls 40 -> 32, exploration unchanged,
    # re-navigation CoT 2.33 -> 2.27 and 172 s longer (eval/NOTES.md). Kept in sync with eval.explore.
    renav_wz_max: float | None = 0.6
    # times the scout may be stood up at its last reached target when it is enclosed in exploration (decision
    # "unreachable"), and again in re-navigation with renav_rescue; each is counted in summary["rescues"]
    max_rescues: int = 3
    # Re-navigation's counterpart: when a goal fails with "no path" and neither it nor a later goal of the route
    # is reachable from where the scout stands (enclosed, e.g. by the cost its own slip wrote around it), stand it
    # up at the most recent reached waypoint (else the route's start) outside fall keep-outs from which the goal is
    # reachable and retry (at most max_rescues times in re-navigation, on top of exploration's; counted in
    # summary["rescues"] and summary["renav_rescues"]).
    # On: without it an enclosed scout fails every later goal (session 22's pooled report: RoI-C seed 15
    # re-navigated 12 of 188 goals, pose-noise RoI-A seed 15 31 of 45; with it 186 and 39). Reports made before
    # session 23 ran without it (eval.sweep --no-renav-rescue reproduces them).
    renav_rescue: bool = True
    # ... and when no standable reached waypoint will do, the cheapest footprint <= explore.safe_pose_fallback_max_cost
    # from which the goal is reachable (the trap rescue's fallback): under pose drift every waypoint of pose-noise
    # RoI-A seed 6 read C_nav 212-252, no rescue happened and 11 goals failed "no path" (session 24); the
    # registered 2 %-drift RoI-A seed 11 failed 28 goals "no path" with every waypoint at 115-252 (session 26).
    # The same rule as exploration's stand-ups (`scout_env.envs.explore.stand_up_order`). On since session 26 (off
    # before: with --no-renav-rescue-fallback --stuck-rescue-goals 0 eval.sweep runs those reports' protocol; the
    # trap rescue's order changed with stand_up_order too, but its first choice only where none of the 10 most
    # recent targets was standable: none of 161 episodes re-run in session 26 changed by it).
    renav_rescue_fallback: bool = True
    # Stuck in place (beyond the paper): when this many drives in a row end with the navigator's recoveries spent
    # (DriveResult.gave_up: "stuck: no motion" or "no progress along the path" after max_recoveries) within
    # stuck_rescue_radius_m of where the first of them ended, the scout is trapped although the map shows a way
    # out (a crater floor whose walls read passable and the policy cannot climb: the registered 2 %-drift RoI-A
    # seed 11 gave up 8 re-navigation goals in a row at one spot, then fell twice there, session 25). It is
    # stood up as after an enclosure (exploration: recover_from_trap(stuck=True); re-navigation, where
    # renav_rescue is on: renav_rescue_pose with stuck=True; both leave out places within
    # trap_rescue_min_distance_m), within max_rescues, counted in summary["rescues"] and
    # summary["stuck_rescues"]. The streak spans stages (the scout is not moved between them). 3 goals = 9
    # recoveries without leaving the spot; 1 m ~ the Go2's length plus a stride (as fall_keepout_radius_m).
    # 0 = off (reports before session 26 ran without it).
    stuck_rescue_goals: int = 3
    stuck_rescue_radius_m: float = 1.0
    # eq. 8's gamma_bar normaliser (margin of the eq. 7 GIA): "fixed" = ProprioConfig.margin_ref; "gait" = the
    # policy's flat-ground margin for the commanded motion (the table beside the policy, `python -m
    # eval.gait_margin`; scout_env.mapping.gait_margin)
    stability_reference: str = "fixed"
    # loose-regolith patches (low friction, invisible to geometry; scout_env.terrain.regolith) on the terrain,
    # seeded by `seed`; None = the paper's terrain
    regolith: RegolithConfig | None = None
    # the scout's depth sensor (ScoutLocomotion-v0's LocomotionConfig.depth: ray pattern, range, noise)
    depth: DepthSensorConfig = field(default_factory=DepthSensorConfig)
    explore: ExploreConfig = field(default_factory=ExploreConfig)  # everything else (RoI centre, mapping, ...)

    def __post_init__(self):
        check_roi("MissionConfig", self.roi)
        check_choice(self, "gravity", tuple(GRAVITY))
        check_integers(self, {"seed": 0, "max_rescues": 0, "stuck_rescue_goals": 0})
        check_numbers(self, non_negative=("pose_noise_std", "pose_drift_per_m", "pose_yaw_drift_rad_per_s",
                                          "pose_heading_fix_period_s", "pose_heading_fix_std_rad"),
                      positive=("stuck_rescue_radius_m",))
        check_bools(self, "renavigate", "renav_rescue", "renav_rescue_fallback", "pose_registration",
                    "pose_registration_yaw", "pose_registration_gyro_bias", "pose_registration_gyro_bias_blended")
        if why := registration_needs_error({option: getattr(self, name) for option, name in REGISTRATION_FIELDS.items()},
                                           REGISTRATION_FIELDS, owner="MissionConfig.", on="=True"):
            raise ValueError(why)
        if self.pose_registration_gyro_bias and self.pose_heading_fix_period_s > 0:
            raise ValueError(f"MissionConfig.pose_registration_gyro_bias=True with pose_heading_fix_period_s="
                             f"{self.pose_heading_fix_period_s!r}: the bias model assumes a heading error that grows "
                             f"from the start alone; use one or the other")
        if self.policy_path is not None and not Path(self.policy_path).is_file():
            raise ValueError(f"MissionConfig.policy_path={self.policy_path!r}: no such file")
        if self.policy_path is not None and not zipfile.is_zipfile(self.policy_path):  # both kinds of .pt are zips
            raise ValueError(f"MissionConfig.policy_path={self.policy_path!r}: neither a TorchScript actor nor a "
                             f"train.locomotion checkpoint (the .pt files)")
        if self.policy_path is not None:
            from scout_env.locomotion.policy import trained_gravity  # zip read only: no torch
            trained = trained_gravity(self.policy_path)
            if trained is not None and trained != self.gravity:
                raise ValueError(f"MissionConfig.policy_path={self.policy_path!r} was trained for gravity "
                                 f"{trained!r}, but gravity={self.gravity!r}: pass gravity={trained!r} "
                                 f"or a policy trained for {self.gravity!r}")
        if not isinstance(self.explore, ExploreConfig):
            raise ValueError(f"MissionConfig.explore={self.explore!r}: must be an ExploreConfig")
        check_numbers(self, positive=("v_max", "time_budget_s"))
        self._check_explore_overrides()
        check_choice(self, "renav_cost", RENAV_COSTS)
        if not self.v_max <= 0.8:
            raise ValueError(f"MissionConfig.v_max={self.v_max!r}: must be in (0, 0.8] m/s (the policy's vx limit)")
        w = self.renav_wz_max
        if w is not None and not (_is_number(w) and np.isfinite(w) and 0 < w <= 1.0):
            raise ValueError(f"MissionConfig.renav_wz_max={w!r}: must be None or in (0, 1.0] rad/s (the policy's "
                             f"wz limit)")
        check_choice(self, "stability_reference", STABILITY_REFERENCES)
        if self.regolith is not None and not isinstance(self.regolith, RegolithConfig):
            raise ValueError(f"MissionConfig.regolith={self.regolith!r}: must be None or a RegolithConfig")
        if not isinstance(self.depth, DepthSensorConfig):
            raise ValueError(f"MissionConfig.depth={self.depth!r}: must be a DepthSensorConfig")

    def _check_explore_overrides(self) -> None:
        """explore_config() sets these ExploreConfig fields from the mission's own; a different value set on
        `explore` would be overwritten, so it is an error rather than silently dropped."""
        e, d = self.explore, ExploreConfig()
        owned = [("explore.roi", e.roi, d.roi, self.roi, "roi"),
                 ("explore.exploration.time_budget_s", e.exploration.time_budget_s, d.exploration.time_budget_s,
                  self.time_budget_s, "time_budget_s"),
                 ("explore.navigation.v_max", e.navigation.v_max, d.navigation.v_max, self.v_max, "v_max"),
                 ("explore.pose_noise", e.pose_noise, d.pose_noise,
                  self._pose_noise(), "pose_noise_std / pose_drift_per_m / pose_yaw_drift_rad_per_s / "
                                      "pose_heading_fix_period_s / pose_heading_fix_std_rad")]
        for where, value, default, mine, field_name in owned:
            if value != default and value != mine:
                raise ValueError(f"MissionConfig.{where}={value!r} would be replaced by the mission's own "
                                 f"{field_name} ({mine!r}); set MissionConfig.{field_name} instead")

    def explore_config(self) -> ExploreConfig:
        e = self.explore
        if self.pose_registration:  # each option on sets its RegistrationConfig field; off keeps the explore's
            on = {option: True for option, name in REGISTRATION_FIELDS.items() if getattr(self, name)}
            e = dataclasses.replace(e, mapping=dataclasses.replace(e.mapping, registration=dataclasses.replace(
                e.mapping.registration, **on)))
        if self.stability_reference == "gait":
            e = dataclasses.replace(e, mapping=dataclasses.replace(e.mapping, proprio=dataclasses.replace(
                e.mapping.proprio, gait_margin=self.gait_margin_table())))
        return dataclasses.replace(
            e, roi=self.roi,
            exploration=dataclasses.replace(e.exploration, time_budget_s=self.time_budget_s),
            navigation=dataclasses.replace(e.navigation, v_max=self.v_max),
            pose_noise=self._pose_noise())

    def _pose_noise(self) -> PoseNoiseConfig:
        return PoseNoiseConfig(self.pose_noise_std, self.pose_drift_per_m, self.pose_yaw_drift_rad_per_s,
                               self.pose_heading_fix_period_s, self.pose_heading_fix_std_rad)


    def gait_margin_table(self):
        """The GaitMarginReference measured for this mission's policy (beside the policy file)."""
        from scout_env.locomotion.policy import POLICY_DIR, SHIPPED
        from scout_env.mapping import GaitMarginReference
        from scout_env.mapping.gait_margin import table_path_for
        return GaitMarginReference.load(table_path_for(self.policy_path or POLICY_DIR / SHIPPED[self.gravity]))


def renav_respawn_pose(route, reached, in_keepout, yaw: float, standable=None) -> tuple[float, float, float]:
    """Where re-navigation stands the scout up after a fall: the last waypoint of its route it reached in this
    stage, so it walks on from there, else where the route begins; waypoints inside a fall keep-out are passed
    over while another is left, then those not `standable(xy)` (if given) while another is left. (The
    exploration default, its last reached target, is the route's far end: from there the scout walked back to
    the next waypoint and re-walked the route.)"""
    xys = [route[i] for i in reversed(reached)] + [route[0]]
    xys = [p for p in xys if not in_keepout(p)] or xys
    if standable is not None:
        xys = [p for p in xys if standable(p)] or xys
    return float(xys[0][0]), float(xys[0][1]), yaw


@dataclass
class MissionResult:
    config: MissionConfig
    summary: dict
    layers: dict
    roi_mask: np.ndarray
    resolution: float
    origin: tuple
    hillshade: np.ndarray
    trace: dict
    targets: np.ndarray
    target_times: np.ndarray
    # one row per registered sensor frame ({column: array}, REGISTRATION_TRACE_COLUMNS); empty without registration
    registration_trace: dict = field(default_factory=dict)


class _Recorder:
    """Per-stage energy / distance (also split by the commanded motion) and a ~1 Hz trace, fed every control step."""

    def __init__(self, period_s: float = 1.0, regolith_patches=()):
        # per stage and motion class: [time s, energy J, distance m]; why a stage's CoT is what it is
        # (time spent turning in place or standing costs energy and covers no distance)
        self.by_motion = [{m: [0.0, 0.0, 0.0] for m in MOTIONS} for _ in range(3)]
        self._t_prev = None
        self.regolith = tuple(regolith_patches)
        self.regolith_distance = [0.0] * 3  # m of each stage's path on regolith patches
        self.period = period_s
        self.rows = []
        self.pose_rows = []  # (position error [m], heading error [deg]) of the pose estimate beside each row
        # per stage; Python numbers: the per-step += on numpy elements cost more than the sums
        self.energy = [0.0] * 3
        self.distance = [0.0] * 3
        self.v_max_seen = 0.0
        self._next = 0.0
        self._window = collections.deque()  # (t, energy, distance) over the last 10 s
        self._fed = False
        self.coverage_fn = None
        self.cot_mg = None

    def __call__(self, info, stage):
        t = info["sim_time"]
        e, d = info.get("energy_abs_J", 0.0), info.get("distance_m", 0.0)
        motion = "uncommanded"  # a step without a command (plumbing tests' fake infos): a class of its own, not a guess
        if "command" in info:  # the command this step executed
            vx, vy, wz = info["command"][:3].tolist()
            self.v_max_seen = max(self.v_max_seen, abs(vx), abs(vy))
            motion = motion_of_command(vx, vy, wz)
        if not self._fed:  # reset info carries no step (its energy and distance are not a step's)
            e = d = 0.0
        else:
            self.energy[stage] += e
            self.distance[stage] += d
            acc = self.by_motion[stage].setdefault(motion, [0.0, 0.0, 0.0])
            acc[0] += max(t - self._t_prev, 0.0)
            acc[1] += e
            acc[2] += d
            if self.regolith and d:  # on_regolith's disc test on one point, in Python floats (every control step)
                x, y = info["base_pos"][:2].tolist()
                if any((x - p.x) ** 2 + (y - p.y) ** 2 <= p.radius ** 2 for p in self.regolith):
                    self.regolith_distance[stage] += d
        self._fed = True
        self._t_prev = t
        self._window.append((t, e, d))
        while self._window and self._window[0][0] < t - 10.0:
            self._window.popleft()
        if t >= self._next:
            self._next = t + self.period
            v = float(np.hypot(*info["base_vel_yaw_frame"][:2])) if "base_vel_yaw_frame" in info else 0.0
            ew, dw = sum(w[1] for w in self._window), sum(w[2] for w in self._window)
            cot = ew / (self.cot_mg * dw) if dw > 0.5 else np.nan
            x, y = info["base_pos"][:2]
            self.rows.append((t, x, y, stage, self.coverage_fn() if self.coverage_fn else np.nan, cot, v))
            # how far off the pose estimate the map is built from (0 with ground truth; NaN where the info has none)
            self.pose_rows.append((float(np.hypot(*info["pose_error"][:2])), np.degrees(yaw_error_of(info)))
                                  if "pose_error" in info else (np.nan, np.nan))

    def trace(self) -> dict:
        a = np.array(self.rows, dtype=np.float64).reshape(-1, 7)
        keys = ("t", "x", "y", "stage", "coverage_pct", "cot_window", "speed")
        out = {k: a[:, i] for i, k in enumerate(keys)}
        pe = np.array(self.pose_rows, dtype=np.float64).reshape(-1, 2)
        if np.isfinite(pe).any():  # a real mission's infos carry the pose error; plumbing tests' fakes may not
            out["pose_error_m"], out["pose_yaw_error_deg"] = pe[:, 0], pe[:, 1]
        return out

    def _eq6(self, energy: float, distance: float) -> float:
        """Eq. 6: sum |tau qdot| dt / (m g d); NaN below 1 m walked."""
        return float(energy / (self.cot_mg * distance)) if distance > 1.0 else float("nan")

    def cot(self, stage: int) -> float:
        """Eq. 6 over a whole stage."""
        return self._eq6(self.energy[stage], self.distance[stage])

    def motion_summary(self, stage: int) -> dict:
        """A stage's time, energy and distance per commanded motion, and eq. 6 over its walking steps alone."""
        out = {m: {"time_s": t, "energy_J": e, "distance_m": d} for m, (t, e, d) in self.by_motion[stage].items()}
        _, e, d = self.by_motion[stage]["walking"]
        out["cot_walking"] = self._eq6(e, d)
        return out


def regolith_summary(patches, layers: dict, xc, yc, rec: _Recorder) -> dict:
    """What the patches did and what the map learnt of them: path on them per stage, and the proprioceptive
    layers on the cells the scout walked (T_p known) inside vs outside the patches."""
    on = on_regolith(patches, np.asarray(xc)[None, :], np.asarray(yc)[:, None])  # (rows, cols)
    walked = np.isfinite(layers["traversability_proprio"])
    out = {"regolith_patches": [[round(p.x, 3), round(p.y, 3), round(p.radius, 3), p.friction] for p in patches],
           "regolith_area_m2": float(sum(np.pi * p.radius ** 2 for p in patches)),
           "explore_regolith_distance_m": rec.regolith_distance[STAGES["explore"]],
           "renav_regolith_distance_m": rec.regolith_distance[STAGES["renav"]]}
    for name, layer in (("slip", "slip"), ("t_p", "traversability_proprio"), ("t_c", "traversability_combined")):
        for where, mask in (("on", on & walked), ("off", ~on & walked)):
            v = layers[layer][mask] if layer in layers else np.array([])
            out[f"regolith_{name}_{where}"] = float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")
    out["regolith_walked_cells_on"] = int((on & walked).sum())
    return out


def _policy_label(base, config) -> str:
    """Which controller drove the mission: model-card name and iteration (or the file) of a learned policy."""
    ctrl = getattr(base, "controller", None)
    if ctrl is None:
        return type(base).__name__
    card = getattr(ctrl, "card", None) or {}
    if card:
        return f"{card.get('name', 'policy')} (it {card.get('iteration', '?')}, {config.policy_path or 'shipped'})"
    return getattr(ctrl, "name", type(ctrl).__name__)


def run_mission(config: MissionConfig = MissionConfig(), progress: bool = True, base_env=None,
                video=None) -> MissionResult:
    """Run the protocol; `base_env` replaces ScoutLocomotion-v0 in fast plumbing tests only
    (the kinematic test double); every reported figure comes from the default full physics.
    `video`: a `scout_env.envs.render.VideoConfig` for a chase-camera time-lapse of the whole mission (needs
    OpenGL, e.g. MUJOCO_GL=egl; rendering only reads the state, so the run is the same, only slower)."""
    from scout_env.envs.locomotion import LocomotionConfig, ScoutLocomotionEnv
    from scout_env.locomotion.policy import load_policy
    from scout_env.terrain import generate_terrain

    wall0 = time.perf_counter()
    if base_env is None:
        terrain = generate_terrain(config.seed)
        controller = load_policy(config.policy_path, gravity=config.gravity) if config.policy_path else "policy"
        patches = regolith_patches(terrain, config.regolith, seed=config.seed) if config.regolith else ()
        base = ScoutLocomotionEnv(terrain=terrain, gravity=config.gravity, controller=controller,
                                  regolith_patches=patches, config=LocomotionConfig(depth=config.depth))
    else:
        if config.regolith is not None:
            raise ValueError("MissionConfig.regolith with a base_env: build the base env with its patches instead")
        if config.depth != DepthSensorConfig():
            raise ValueError("MissionConfig.depth other than the default with a base_env: build the base env with "
                             "that depth sensor instead")
        base, terrain = base_env, base_env.terrain
    patches = tuple(getattr(base, "regolith_patches", ()))
    rec = _Recorder(regolith_patches=patches)
    rec.cot_mg = base.mass * base.gravity
    timelapse = None
    if video is not None:
        if not hasattr(base, "model"):
            raise ValueError(f"video needs a MuJoCo base env; {type(base).__name__} has no model to render")
        timelapse = _mission_timelapse(base, config, video, lambda: rec.coverage_fn())
    try:
        env = ScoutExploreEnv(config.explore_config(), base_env=base,
                              recorder=rec if timelapse is None else _feed_both(rec, timelapse))
        rec.coverage_fn = env.coverage_pct
        return _run_protocol(config, progress, env, base, terrain, rec, patches, wall0, timelapse)
    finally:
        if timelapse is not None:
            timelapse.close()


def _feed_both(rec, timelapse):
    def feed(info, stage):
        rec(info, stage)
        timelapse(info, stage)
    return feed


def _mission_timelapse(base, config: MissionConfig, video, coverage):
    """A TimeLapse of `base` captioned with the RoI, stage, time, coverage and command."""
    from scout_env.envs.explore import STAGES
    from scout_env.envs.render import TimeLapse
    names = {v: k for k, v in STAGES.items()}
    title = f"RoI-{config.roi} seed {config.seed}, {config.gravity} gravity"

    def lines(info, stage):
        vx, vy, wz = info.get("command", np.zeros(3)).tolist()
        return [title, f"{names.get(stage, stage)}  t = {info['sim_time']:.0f} s  coverage {coverage():.1f} %",
                f"command vx {vx:+.2f} m/s  wz {wz:+.2f} rad/s"]
    return TimeLapse(base.model, base.data, video, caption_fn=lines)


def stuck_in_place(gave_up_ends, goals: int, radius_m: float) -> bool:
    """True when the last `goals` (>= 1; 0 = never) consecutive drives that gave up (`ScoutExploreEnv.gave_up_ends`,
    their end points) all ended within `radius_m` of where the first of them ended."""
    if goals <= 0 or len(gave_up_ends) < goals:
        return False
    ends = np.asarray(gave_up_ends[-goals:], dtype=np.float64).reshape(goals, 2)
    return bool((np.hypot(*(ends - ends[0]).T) <= radius_m).all())


@dataclass
class RescueTally:
    """Rescues of one stage: all of them, and those because the scout was stuck in place (`stuck_in_place`)."""
    rescues: int = 0
    stuck: int = 0


def _rescue_while_enclosed(env, config, info, tally: RescueTally) -> tuple[dict, bool]:
    """Enclosed (no frontier reachable), or stuck in place (`stuck_in_place`) with frontiers left: stand the scout
    up at the last safe reached target, counted in `tally`, until a frontier is reachable or max_rescues is spent.
    Returns (info, whether a rescue was tried)."""
    tried = False
    while tally.rescues < config.max_rescues:
        enclosed = env.decision.done and env.decision.reason == "unreachable"
        stuck = (not env.decision.done
                 and stuck_in_place(env.gave_up_ends, config.stuck_rescue_goals, config.stuck_rescue_radius_m))
        if not (enclosed or stuck):
            break
        info, tried = env.recover_from_trap(stuck=stuck), True
        if not info["rescued"]:
            break  # no safe pose to stand it up at: the mission ends "unreachable" (or goes on, stuck)
        tally.rescues += 1
        tally.stuck += int(stuck)
    return info, tried


def _run_protocol(config, progress, env, base, terrain, rec, patches, wall0, timelapse) -> MissionResult:
    """Approach, exploration and re-navigation (run_mission's body once the envs exist)."""
    from scout_env.terrain import hillshade
    info, tally = _explore(env, config, progress)
    explore_end_t = env.sim_time
    coverage = env.coverage_pct()
    stop_reason = info["stop_reason"] or ("fall" if env.falls else "")
    targets = np.array(env.targets, dtype=np.float64).reshape(-1, 2)

    visited = np.array([s_ == "reached" for s_ in env.target_status], bool)
    renav_ran = bool(config.renavigate and visited.any())
    # the same target sequence, from where exploration began, on the accumulated map: the
    # targets the scout actually reached (not those abandoned, or cut short once mapped en route)
    renav = (_renavigate(env, config, np.vstack([env.explore_start_xy, targets[visited]]), progress) if renav_ran
             else {"time": 0.0, "reached": 0, "falls": 0, "rescues": 0, "stuck_rescues": 0, "status": {}})
    sim_s = env.sim_time
    wall = time.perf_counter() - wall0
    gm = env.global_map
    reg = env.stack.get_wrapper_attr("registration_stats")
    e, s = STAGES["explore"], STAGES["renav"]
    summary = {
        "roi": config.roi, "seed": config.seed, "gravity": config.gravity, "area_m2": env.roi.area_m2,
        "coverage_pct": coverage, "time_s": explore_end_t - env.explore_t0, "distance_m": float(rec.distance[e]),
        "targets": int(len(targets)), "targets_reached": int(sum(s_ in ("reached", "explored") for s_ in env.target_status)),
        "cot_explore": rec.cot(e), "cot_renav": rec.cot(s),
        # each stage's time / energy / distance by commanded motion (walking, turning in place, standing)
        "motion_explore": rec.motion_summary(e), "motion_renav": rec.motion_summary(s),
        "rescues": tally.rescues + renav["rescues"],
        # of the rescues, those of a scout stuck in place (MissionConfig.stuck_rescue_goals), both stages
        "stuck_rescues": tally.stuck + renav["stuck_rescues"],
        # stand-ups (falls, rescues) whose map place lay off the DEM in truth: stood up where it was instead
        # (moved onto the DEM where it had walked to the world's edge)
        "stand_ups_in_place": int(env.stand_ups_in_place),
        # approach, exploration and re-navigation falls (sessions 1-4 left the approach's out: 1 in sweep 6)
        "falls": env.approach_falls + env.falls + renav["falls"], "approach_falls": env.approach_falls,
        "v_max": config.v_max, "v_max_commanded": rec.v_max_seen, "wall_s": wall, "sim_s": sim_s,
        "realtime_factor": sim_s / wall, "stop_reason": stop_reason,
        "renav_time_s": renav["time"], "renav_distance_m": float(rec.distance[s]),
        # goals of the re-navigation route (the exploration start + the targets reached); 0 when it was skipped
        "renav_targets": int(visited.sum()) + 1 if renav_ran else 0,
        "renav_skipped": "" if renav_ran else ("renavigate=False" if not config.renavigate
                                               else "no target was reached in exploration"),
        "renav_targets_reached": renav["reached"], "renav_status": renav["status"], "renav_rescues": renav["rescues"],
        "explore_status": {k: env.target_status.count(k) for k in sorted(set(env.target_status))},
        "approach_time_s": float(env.explore_t0),
        "approach_distance_m": float(rec.distance[STAGES["approach"]]), "approach_status": env.approach.status,
        "policy": _policy_label(base, config), "renav_cost": config.renav_cost,
        # the CPU and package versions: per-seed comparisons hold only within one (scout_env.provenance)
        "environment": runtime_environment(),
        "pose_noise_std": config.pose_noise_std, "pose_drift_per_m": config.pose_drift_per_m,
        "pose_registration": config.pose_registration,
        "pose_yaw_drift_rad_per_s": config.pose_yaw_drift_rad_per_s, "pose_registration_yaw": config.pose_registration_yaw,
        "pose_registration_gyro_bias": config.pose_registration_gyro_bias,
        "pose_registration_gyro_bias_blended": config.pose_registration_gyro_bias_blended,
        "pose_heading_fix_period_s": config.pose_heading_fix_period_s,
        "pose_heading_fix_std_rad": config.pose_heading_fix_std_rad,
        # where the white pose noise goes (eval.sweep refuses to resume pose-noise episodes written without this key:
        # before session 25 it was drawn into the state estimate every control step)
        "pose_noise_model": POSE_NOISE_MODEL,
        # horizontal error of the pose each depth frame was mapped at (0 with ground truth), and registration's tally
        "pose_error_mean_m": reg["frame_pose_error_mean_m"], "pose_error_max_m": reg["frame_pose_error_max_m"],
        "pose_yaw_error_mean_rad": reg["frame_yaw_error_mean_rad"], "pose_yaw_error_max_rad": reg["frame_yaw_error_max_rad"],
        # with pose_registration_gyro_bias also the bias estimate [rad/s] at the end, its std, the yaw matches it
        # used and gated out, and the signed bias the run simulated (PoseEstimateWrapper.gyro_bias_rad_per_s)
        "registration": {k: reg[k] for k in ("frames", "matched", "matched_horizontal", "matched_yaw",
                                             *GYRO_BIAS_STATS) if k in reg}
                        | ({"gyro_bias_true_rad_per_s": env.stack.get_wrapper_attr("gyro_bias_rad_per_s")}
                           if "gyro_bias_rad_per_s" in reg else {}),
        "clipped_commands": env.n_clipped_commands,
        "recoveries": env.n_recoveries, "recoveries_no_progress": env.n_recoveries_no_progress,
        # every fall (exploration and re-navigation): time, stage, pose, the last second of commands, slope
        "fall_sites": list(env.fall_sites),
        # where a navigator recovery started and the costmap got a hard-going floor (ExploreConfig.hard_going_*)
        "hard_going_sites": [[round(x, 3), round(y, 3)] for x, y in env.hard_going_sites],
    }
    if timelapse is not None:  # the wall time above includes rendering
        summary["video"] = {"path": str(timelapse.video.path), "frames": timelapse.video.frames,
                            "every_s": timelapse.config.every_s, "fps": timelapse.config.fps}
    layers = {k: v.copy() for k, v in gm.layers.items()}
    if patches:
        summary.update(regolith_summary(patches, layers, *gm.cell_centers(), rec))
    layers["cost_nav"] = gm.cost_nav_uint8().astype(np.float32)
    layers["observed"] = gm.observed.astype(np.float32)
    # ground-truth hillshade (Fig. 3a) sampled at the map cell centres
    xc, yc = gm.cell_centers()
    n_rows, n_cols = terrain.heights.shape
    ci = np.clip(np.round((xc - terrain.origin[0]) / terrain.resolution).astype(int), 0, n_cols - 1)
    ri = np.clip(np.round((yc - terrain.origin[1]) / terrain.resolution).astype(int), 0, n_rows - 1)
    shade = hillshade(terrain.heights, terrain.resolution, rows=ri, cols=ci)
    return MissionResult(config=config, summary=summary, layers=layers, roi_mask=env.roi_mask().copy(),
                         resolution=gm.resolution, origin=tuple(gm.origin), hillshade=shade,
                         trace=rec.trace(), targets=targets, target_times=np.array(env.target_times),
                         registration_trace=env.stack.get_wrapper_attr("registration_trace"))


def _explore(env, config, progress) -> tuple[dict, RescueTally]:
    """Reset (the approach) and the paper's frontier agent until the episode ends; falls, enclosures and a
    scout stuck in place are met with their stand-ups. Returns the last info and the rescues."""
    from scout_env.agents import FrontierAgent
    agent = FrontierAgent()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=100.0, desc=f"RoI-{config.roi} seed {config.seed} coverage %", unit="%",
                   bar_format="{desc}: {n:.1f}/{total:.0f} {bar} [{elapsed} wall{postfix}]")
    obs, info = env.reset(seed=config.seed)
    # the episode can end in reset (the approach failed and nothing is reachable, or the goal is met);
    # enclosed at once, the scout gets the same rescues as after a step
    tally = RescueTally()
    info, _ = _rescue_while_enclosed(env, config, info, tally)
    while not env.decision.done:
        obs, r, term, trunc, info = env.step(agent(obs, info))
        if bar is not None:
            bar.n = info["coverage_pct"]
            bar.set_postfix_str(f"sim {info['explore_time_s']:.0f} s, {info['targets']} targets")
        recovered = info["nav_status"] == "fallen"
        if recovered:  # counted in env.falls
            # a fall is reported and counted; the scout is stood up at its last reached target and goes on
            info = env.recover_from_fall()
        info, tried = _rescue_while_enclosed(env, config, info, tally)
        recovered = recovered or tried
        if recovered:
            term = env.decision.done and env.decision.reason != "time_budget"
            trunc = env.decision.done and env.decision.reason == "time_budget"
        if term or trunc:
            break
    if bar is not None:
        bar.close()
    return info, tally


def reachable_goals(cost_nav, observed, start_xy, goals_xy, origin, resolution, nav) -> np.ndarray:
    """Bool (K,): which of `goals_xy` ((K, 2) or one (2,) goal) the planner would reach from `start_xy` (one
    eq. 16 sweep; a goal counts when a cell within nav.goal_search_radius_m of it is reached, as in plan_path's
    goal search; a goal off the map, which plan_path refuses, does not)."""
    from scout_env.navigation.costs import cost_to_go
    from scout_env.navigation.grid import in_bounds, world_to_cell
    from scout_env.navigation.planner import goal_window

    J = cost_to_go(cost_nav, world_to_cell(start_xy, origin, resolution), resolution, nav.path_cost, observed).J
    goals = np.asarray(goals_xy, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(goals), dtype=bool)
    for n, g in enumerate(goals):
        g_ij = world_to_cell(g, origin, resolution)
        if in_bounds(g_ij, J.shape):
            out[n] = bool(np.isfinite(goal_window(J, g_ij, nav.goal_search_radius_m, resolution)[0]).any())
    return out


def renav_rescue_pose(env, route, reached, k: int, cost_source: str, skip=(), fallback_max_cost: int | None = None,
                      stuck: bool = False):
    """Where re-navigation stands the scout up when it is enclosed at goal k (or, `stuck`, has given up goal
    after goal in one place): (waypoint index, (x, y, yaw)) of the most recent reached waypoint (else the route's
    start) not in `skip` (those already tried for goal k), outside a fall keep-out, from which goal k is
    reachable, in `stand_up_order` (standable first, then with `fallback_max_cost` given the cheapest
    footprints <= it). None when the scout is not enclosed (goal k or a later one is reachable from where it
    stands; not asked when `stuck`) or no waypoint will do. When `stuck`, waypoints within
    explore.trap_rescue_min_distance_m of the scout are left out: they lie in the trap."""
    gm, nav = env.global_map, env.navigator.config
    here = np.asarray(env.pose()[:2], dtype=np.float64)
    if not stuck and reachable_goals(env.costmap(cost_source), gm.observed, here, route[k:], gm.origin,
                                     gm.resolution, nav).any():
        return None
    cost = env.costmap(cost_source, open_underfoot=False)  # the map the scout will plan on once stood up there
    away = env.config.trap_rescue_min_distance_m if stuck else gm.resolution
    order = [*reversed(reached), 0]
    candidates = [i for i in order if i not in skip and np.hypot(*(np.asarray(route[i], float) - here)) >= away
                  and not env.in_fall_keepout(route[i])]
    standable = [env.standable(route[i], cost) for i in candidates]
    fp = None if fallback_max_cost is None else [env.footprint_cost(route[i], cost) for i in candidates]
    for n in stand_up_order(standable, fp, fallback_max_cost):
        i = candidates[n]
        xy = np.asarray(route[i], dtype=np.float64)
        if reachable_goals(cost, gm.observed, xy, route[k], gm.origin, gm.resolution, nav)[0]:
            return i, (float(xy[0]), float(xy[1]), float(env.pose()[2]))
    return None


def _renavigate(env, config, route, progress) -> dict:
    """Drive `route` ((K, 2) goals) on config.renav_cost's costmap: the re-navigation stage (paper III-C).
    Returns its time, the goals reached, falls, rescues (config.renav_rescue) and a count per drive status."""
    t0, falls, rescues, stuck_rescues, status = env.sim_time, 0, 0, 0, {}
    w = config.renav_wz_max
    renav_nav = {} if w is None else {"wz_max": w, "rotate_to_heading_wz": min(w, env.navigator.config.rotate_to_heading_wz),
                                      "recovery_rotate_wz": min(w, env.navigator.config.recovery_rotate_wz)}
    behind: list[int] = []  # goals reached where a stand-up may go (not those inside an enclosure left by a rescue)
    tried: dict[int, set] = {}  # goal -> waypoints a rescue already stood the scout up at for it (not twice)
    fallback = env.config.safe_pose_fallback_max_cost if config.renav_rescue_fallback else None
    k = 0
    while k < len(route):
        goal = route[k]
        # a known route: intermediate waypoints are passed through (no stop), the last one is a goal
        res = env.drive(goal, "renav", cost_source=config.renav_cost, time_limit_s=env.config.step_time_limit_s,
                        goal_tolerance=env.config.target_tolerance_m, pass_through=k < len(route) - 1,
                        nav_overrides=renav_nav)
        enclosed = res.status == "failed" and "no path" in res.reason
        stuck = stuck_in_place(env.gave_up_ends, config.stuck_rescue_goals, config.stuck_rescue_radius_m)
        if config.renav_rescue and (enclosed or stuck) and rescues < config.max_rescues:
            found = renav_rescue_pose(env, route, behind, k, config.renav_cost, tried.get(k, set()), fallback,
                                      stuck=stuck)
            if found is not None:  # stand up where goal k is reachable and retry it
                i, pose = found
                tried.setdefault(k, set()).add(i)
                if progress:
                    why = f"stuck in place ({len(env.gave_up_ends)} drives in a row gave up here)" if stuck else "enclosed"
                    print(f"  renav goal {np.round(goal, 2).tolist()}: {why} ({res.reason}); stood up at "
                          f"waypoint {i} {np.round(pose[:2], 2).tolist()}")
                env.respawn(pose)
                # waypoints reached after i lie in the enclosure: a later fall must not stand the scout up there
                behind = [j for j in behind if j <= i]
                rescues += 1
                stuck_rescues += int(stuck)
                continue
        if res.status == "reached":
            behind.append(k)
        status[res.status] = status.get(res.status, 0) + 1
        if progress and res.status != "reached":
            print(f"  renav goal {np.round(goal, 2).tolist()}: {res.status} ({res.reason})")
        if res.status == "fallen":
            falls += 1
            cost = env.costmap(config.renav_cost, open_underfoot=False)  # the map it plans on once stood up
            env.respawn(renav_respawn_pose(route, behind, env.in_fall_keepout, float(env.pose()[2]),
                                           lambda xy: env.standable(xy, cost)))
        k += 1
    return {"time": env.sim_time - t0, "reached": status.get("reached", 0), "falls": falls, "rescues": rescues,
            "stuck_rescues": stuck_rescues,
            "status": status}
