"""One exploration mission (paper III-B/C): approach the RoI, explore, re-navigate; write the outputs.

python -m eval.explore --roi A --seed 0 --out runs/roi_A_seed0 [--video]

--video adds OUT/video.mp4, a chase-camera time-lapse (one frame per --video-every s simulated, 20 fps; Mesa's
EGL renders it on the CPU, ~0.3 s a frame here, so a RoI-A mission takes a few minutes longer).
"""
from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import time

from eval.cli import DefaultsFormatter, existing_file, number, output_dir, policy_gravity_error, turn_rate_cap

DEFAULT_RUNNER = "scout_env.mission:run_mission"
ROIS = ("A", "B", "C")
GRAVITIES = ("moon", "earth")
RENAV_COSTS = ("combined", "geometric")
STABILITY_REFERENCES = ("fixed", "gait")  # = scout_env.mission.STABILITY_REFERENCES
RENAV_WZ_MAX = 0.6  # = MissionConfig.renav_wz_max (not imported here: this module loads no simulator)
DEPTH_PATTERNS = ("grid", "ground", "grid+far")  # = scout_env.sensors.depth.DEPTH_PATTERNS (likewise)
HEIGHT_SCAN_SOURCES = ("terrain", "map")  # scout_env.envs.explore.HEIGHT_SCAN_SOURCES (a test keeps them equal)


def add_protocol_arguments(ap: argparse.ArgumentParser) -> None:
    """The mission-protocol options that eval.explore and eval.sweep share word for word."""
    ap.add_argument("--v-max", type=number(float, 0.0, False, "m/s"), default=0.6,
                    help="cap of the navigation commands [m/s]")
    ap.add_argument("--budget", type=number(float, 0.0, False, "s"), default=1200.0,
                    help="exploration time budget [s] (paper III-C: 1200)")
    ap.add_argument("--renav-wz-max", type=turn_rate_cap, default=RENAV_WZ_MAX,
                    help=f"turn-rate cap of re-navigation [rad/s] or 'off' (default {RENAV_WZ_MAX})")
    ap.add_argument("--stability-ref", choices=STABILITY_REFERENCES, default="fixed",
                    help="eq. 8 gamma_bar normaliser: fixed margin_ref, or the policy's flat-ground margin per "
                         "command (gait)")
    ap.add_argument("--renav-rescue", action=argparse.BooleanOptionalAction, default=True,
                    help="stand the scout up at a reached waypoint when re-navigation finds it enclosed (no later "
                         "goal reachable); on by default (MissionConfig.renav_rescue); --no-renav-rescue "
                         "reproduces reports made before session 23")
    ap.add_argument("--renav-rescue-fallback", action=argparse.BooleanOptionalAction, default=True,
                    help="when no reached waypoint is standable, let that rescue take the cheapest one below "
                         "C_nav 252 (MissionConfig.renav_rescue_fallback); on by default since session 26: "
                         "earlier reports' protocol is --no-renav-rescue-fallback --stuck-rescue-goals 0")
    ap.add_argument("--stuck-rescue-goals", type=number(int, 0, what="drives given up in a row"), default=3, metavar="N",
                    help="stand the scout up (a counted rescue) when N drives in a row gave up after their "
                         "recoveries within 1 m of one spot (MissionConfig.stuck_rescue_goals; in re-navigation "
                         "only with --renav-rescue); 0 = off, as in reports made before session 26")
    ap.add_argument("--lambda-i", type=number(float, 0.0, True, "eq. 17 information-gain weight"), default=None,
                    help="eq. 17's information-gain weight lambda_i [m per m^2] (default ExplorationConfig."
                         "lambda_i, 0.25)")
    ap.add_argument("--depth-pattern", choices=DEPTH_PATTERNS, default=None,
                    help="the depth sensor's rays (DepthSensorConfig.pattern; default 'grid', the 64 x 48 grid; "
                         "'grid+far' adds rays for the 3-5.7 m ground band)")
    ap.add_argument("--height-scan-source", choices=HEIGHT_SCAN_SOURCES, default=None,
                    help="where a height-scan policy (--policy trained with --height-scan) reads the ground: the "
                         "true terrain (default) or the scout's own elevation map (ExploreConfig."
                         "height_scan_source); policies without the scan ignore it")


def apply_exploration_options(kw: dict, args: argparse.Namespace) -> dict:
    """`kw` (MissionConfig kwargs) with --lambda-i and --height-scan-source (into kw['explore'], kept otherwise) and
    --depth-pattern applied; unchanged when none is given."""
    import dataclasses

    scan_source = args.height_scan_source
    if args.lambda_i is not None or scan_source is not None:
        from scout_env.envs.explore import ExploreConfig  # simulator imports: only when an option is used

        e = kw.get("explore") or ExploreConfig()
        if args.lambda_i is not None:
            e = dataclasses.replace(e, exploration=dataclasses.replace(e.exploration, lambda_i=args.lambda_i))
        if scan_source is not None:
            e = dataclasses.replace(e, height_scan_source=scan_source)
        kw = {**kw, "explore": e}
    if args.depth_pattern is not None:
        from scout_env.sensors.depth import DepthSensorConfig

        kw = {**kw, "depth": DepthSensorConfig(pattern=args.depth_pattern)}
    return kw


def add_mission_arguments(ap: argparse.ArgumentParser) -> None:
    """The MissionConfig options of one episode (eval.sweep takes its own RoIs, seeds and variants)."""
    ap.add_argument("--roi", required=True, choices=ROIS, help="A 20x20 m, B 30x30 m, C 40x40 m")
    ap.add_argument("--seed", required=True, type=number(int, 0, True, "terrain seed"),
                    help="terrain seed (the DEM, its craters and rocks; 0 was used to tune the defaults)")
    ap.add_argument("--renav-cost", default="combined", choices=RENAV_COSTS,
                    help="costmap for re-navigation: combined (paper) or geometric (ablation)")
    ap.add_argument("--pose-noise", type=number(float, 0.0, True, "m, pose noise std"), default=0.0,
                    help="white noise std [m] on each depth frame's registration pose")
    ap.add_argument("--pose-drift", type=number(float, 0.0, True, "m per m travelled"), default=0.0,
                    help="registration drift [m per m travelled]")
    ap.add_argument("--pose-registration", action=argparse.BooleanOptionalAction, default=False,
                    help="match each depth frame to the global map before fusing it (scan-to-map registration, "
                         "MissionConfig.pose_registration; beyond the paper, the remedy for --pose-noise/--pose-drift)")
    ap.add_argument("--pose-yaw-drift", type=number(float, 0.0, True, "deg per min"), default=0.0,
                    help="heading drift of the state estimate [deg per minute] (a gyro bias, random sign; "
                         "MissionConfig.pose_yaw_drift_rad_per_s)")
    ap.add_argument("--pose-registration-yaw", action=argparse.BooleanOptionalAction, default=False,
                    help="with --pose-registration: estimate each frame's yaw too (RegistrationConfig.estimate_yaw)")
    ap.add_argument("--pose-gyro-bias", action=argparse.BooleanOptionalAction, default=False,
                    help="with --pose-registration-yaw: estimate the gyro bias from the yaw matches and take it off "
                         "the gyro rate (RegistrationConfig.estimate_gyro_bias; not with --heading-fix-period)")
    ap.add_argument("--heading-fix-period", type=number(float, 0.0, False, "s"), default=0.0,
                    help="an absolute heading fix (a sun sensor) every this many seconds; 0 = none "
                         "(MissionConfig.pose_heading_fix_period_s)")
    ap.add_argument("--heading-fix-std", type=number(float, 0.0, True, "deg"), default=None,
                    help="the heading fix's error std [deg] (default PoseNoiseConfig.heading_fix_std_rad, 1 deg)")
    ap.add_argument("--no-renav", action="store_true", help="skip the re-navigation stage")
    ap.add_argument("--regolith", action="store_true",
                    help="add loose-regolith patches (low friction, invisible to geometry) to the terrain")
    ap.add_argument("--regolith-friction", type=number(float, 0.0, False, "Coulomb mu"), default=None,
                    help="with --regolith: patch friction (default RegolithConfig.friction, 0.2)")
    ap.add_argument("--gravity", default="moon", choices=GRAVITIES,
                    help="scene gravity; the shipped policy of that gravity drives unless --policy")
    ap.add_argument("--policy", type=existing_file, default=None, help="policy file (default: shipped one)")
    add_protocol_arguments(ap)


def heading_fix_error(args: argparse.Namespace) -> str | None:
    """Why the heading-fix options cannot run (a std without a period), else None."""
    if args.heading_fix_std is not None and not args.heading_fix_period:
        return f"--heading-fix-std {args.heading_fix_std:g} needs --heading-fix-period (no fix is taken without one)"
    return None


def registration_error(flags: dict[str, bool], names: dict[str, str], heading_fix_period: float) -> str | None:
    """Why a command's registration flags cannot run (one on without the one it needs, REGISTRATION_NEEDS; the
    gyro bias with heading fixes), else None. `flags` and `names` map RegistrationConfig options to the flags' values
    and the command's names for them."""
    from scout_env.mapping.config import registration_needs_error  # here: the parser itself loads no scout_env

    if why := registration_needs_error(flags, names):
        return why
    if flags.get("estimate_gyro_bias") and heading_fix_period:
        return (f"{names['estimate_gyro_bias']} with --heading-fix-period {heading_fix_period:g}: use one or the "
                f"other (the bias model assumes a heading error that grows from the start alone)")
    return None


def gait_table_error(config) -> str | None:
    """Why a MissionConfig with --stability-ref gait cannot run (its policy's gait table is missing or bad), else
    None: checked before any mission starts, not when the first one reads the table."""
    if getattr(config, "stability_reference", "fixed") != "gait":
        return None
    try:
        config.gait_margin_table()
    except (ValueError, FileNotFoundError) as e:
        return str(e)
    return None


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m eval.explore", description=__doc__.splitlines()[0],
                                 formatter_class=DefaultsFormatter)
    add_mission_arguments(ap)
    ap.add_argument("--out", required=True, type=output_dir, help="output directory (checked before the mission runs)")
    ap.add_argument("--runner", default=DEFAULT_RUNNER, help=argparse.SUPPRESS)  # tests inject a fake mission
    ap.add_argument("--video", action="store_true", help="also write OUT/video.mp4, a chase-camera time-lapse")
    ap.add_argument("--video-every", type=number(float, 0.0, False, "s simulated"), default=None,
                    help="simulated seconds between video frames, played at 20 fps (default with --video: 0.5)")
    return ap


def yaw_drift_rad_per_s(deg_per_min: float) -> float:
    """The CLI's heading drift [deg/min] in MissionConfig's unit [rad/s]."""
    return math.radians(deg_per_min) / 60.0


def yaw_drift_deg_per_min(rad_per_s: float) -> float:
    """MissionConfig's heading drift [rad/s] in the CLI's unit [deg/min] (yaw_drift_rad_per_s's inverse)."""
    return math.degrees(rad_per_s) * 60.0


def mission_kwargs(args: argparse.Namespace) -> dict:
    """MissionConfig keyword arguments from parsed options."""
    kw = dict(roi=args.roi, seed=args.seed, gravity=args.gravity, policy_path=args.policy, v_max=args.v_max,
              time_budget_s=args.budget, renav_cost=args.renav_cost, pose_noise_std=args.pose_noise,
              pose_drift_per_m=args.pose_drift, renavigate=not args.no_renav, renav_wz_max=args.renav_wz_max,
              stability_reference=args.stability_ref, renav_rescue=args.renav_rescue,
              renav_rescue_fallback=args.renav_rescue_fallback, pose_registration=args.pose_registration,
              stuck_rescue_goals=args.stuck_rescue_goals,
              pose_yaw_drift_rad_per_s=yaw_drift_rad_per_s(args.pose_yaw_drift),
              pose_registration_yaw=args.pose_registration_yaw, pose_heading_fix_period_s=args.heading_fix_period,
              pose_registration_gyro_bias=args.pose_gyro_bias)
    if args.heading_fix_std is not None:
        kw["pose_heading_fix_std_rad"] = math.radians(args.heading_fix_std)
    if args.regolith:  # only when asked: the paper protocol has no regolith
        from scout_env.terrain.regolith import RegolithConfig  # numpy: this module loads no simulator at import

        kw["regolith"] = RegolithConfig(**({} if args.regolith_friction is None else {"friction": args.regolith_friction}))
    elif args.regolith_friction is not None:
        raise ValueError(f"--regolith-friction {args.regolith_friction} needs --regolith")
    return apply_exploration_options(kw, args)


def load_runner(spec: str):
    """(run_mission, MissionConfig) from 'module:function'; MissionConfig is taken from the same module."""
    module_name, sep, func = spec.partition(":")
    if not sep or not module_name or not func:
        raise ValueError(f"runner {spec!r} must look like 'package.module:function'")
    module = importlib.import_module(module_name)
    try:
        return getattr(module, func), getattr(module, "MissionConfig")
    except AttributeError as e:
        raise ValueError(f"runner module {module_name!r} lacks {e.name!r}") from None


def summary_lines(summary: dict, wall_s: float) -> list[str]:
    """Short table of one episode beside the paper's Table I row."""
    from eval.report import PAPER_TABLE_I

    p = PAPER_TABLE_I.get(str(summary.get("roi")))
    ref = {"coverage_pct": p.coverage_pct, "time_s": p.time_s, "distance_m": p.distance_m,
           "targets": p.targets} if p else {}
    rows = [("coverage_pct", "coverage [%]"), ("time_s", "time [s]"), ("distance_m", "distance [m]"),
            ("targets", "targets"), ("cot_explore", "CoT explore"), ("cot_renav", "CoT re-navigation"),
            ("falls", "falls"), ("rescues", "rescues"), ("stuck_rescues", "  stuck in place"),
            ("stop_reason", "stop reason"), ("approach_time_s", "approach [s]"),
            ("renav_time_s", "re-navigation [s]"), ("renav_distance_m", "re-navigation [m]"),
            ("renav_targets_reached", "re-nav targets reached"), ("sim_s", "simulated [s]"),
            ("wall_s", "wall (mission) [s]"), ("realtime_factor", "real-time factor")]
    if summary.get("pose_noise_std") or summary.get("pose_drift_per_m") or summary.get("pose_yaw_drift_rad_per_s"):
        at = [k for k, _ in rows].index("stop_reason")
        rows[at:at] = [("pose_error_mean_m", "pose error mean [m]"), ("pose_error_max_m", "pose error max [m]")]
    if summary.get("pose_yaw_drift_rad_per_s") or summary.get("pose_heading_fix_period_s"):
        at = [k for k, _ in rows].index("stop_reason")
        rows[at:at] = [("pose_yaw_error_mean_rad", "yaw error mean [rad]"), ("pose_yaw_error_max_rad", "yaw error max [rad]")]
    out = [f"RoI-{summary.get('roi')} seed {summary.get('seed')} ({summary.get('gravity')})",
           f"{'metric':<22}{'this run':>14}{'paper':>10}"]
    for key, name in rows:
        v = summary.get(key)
        vs = "n/a" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))
        r = ref.get(key)
        out.append(f"{name:<22}{vs:>14}{'' if r is None else r:>10}")
    out.append(f"{'wall (total, CLI) [s]':<22}{wall_s:>14.1f}")
    return out


def main(argv=None) -> dict:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.video:  # before anything imports mujoco, which picks its GL backend at import: headless by default
        os.environ.setdefault("MUJOCO_GL", "egl")
    from eval.outputs import write_outputs

    run_mission, MissionConfig = load_runner(args.runner)
    if args.policy is not None and (why := policy_gravity_error(args.policy, args.gravity)):
        ap.error(why)
    if why := registration_error({"enabled": args.pose_registration, "estimate_yaw": args.pose_registration_yaw,
                                  "estimate_gyro_bias": args.pose_gyro_bias},
                                 {"enabled": "--pose-registration", "estimate_yaw": "--pose-registration-yaw",
                                  "estimate_gyro_bias": "--pose-gyro-bias"}, args.heading_fix_period):
        ap.error(why)
    if why := heading_fix_error(args):
        ap.error(why)
    try:
        config = MissionConfig(**mission_kwargs(args))
    except ValueError as e:  # the mission's own limits (e.g. v_max within the policy's range)
        ap.error(str(e))
    if why := gait_table_error(config):
        ap.error(why)
    video = {}
    if args.video:
        from scout_env.envs.render import VideoConfig
        video = {"video": VideoConfig(path=str(args.out / "video.mp4"),
                                      **({} if args.video_every is None else {"every_s": args.video_every}))}
    elif args.video_every is not None:
        ap.error(f"--video-every {args.video_every} needs --video")
    t0 = time.perf_counter()
    result = run_mission(config, progress=True, **video)
    paths = write_outputs(result, args.out)
    if args.video:
        from scout_env.envs.render import contact_sheet
        paths["video"] = args.out / "video.mp4"
        paths["video_frames"] = contact_sheet(paths["video"], args.out / "video_frames.png")
    wall = time.perf_counter() - t0
    print("\n".join(summary_lines(result.summary, wall)))
    checks = json.loads((args.out / "summary.json").read_text()).get("eval_checks", [])
    for c in checks:
        print(f"CHECK FAILED: {c}")
    if not checks:
        print("consistency checks: all passed")
    print(f"outputs in {args.out}: {', '.join(sorted(p.name for p in paths.values()))}")
    return result.summary


if __name__ == "__main__":
    main()
