"""Parallel sweep of missions over RoIs x seeds x variants, then the report (results.md/csv, Figs. 4-5).

python -m eval.sweep --rois A B C --seeds 5 --out runs/sweep --workers 2 --variants paper geometric earth posenoise

Each episode goes to OUT/<variant>/<roi>/seed<k>/ via eval.outputs.write_outputs. Episodes whose
summary.json exists (with the same configuration) are skipped, so an interrupted sweep resumes. A
failing episode leaves OUT/.../error.txt with its traceback and is listed in results.md.
"""
from __future__ import annotations

# Standard library only at module level: spawned workers import this module before _init_worker
# has pinned the thread counts of numpy/torch/numba/XLA.
import argparse
import dataclasses
import json
import math
import os
import signal
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from eval.cli import DefaultsFormatter, existing_file, number, output_dir, policy_gravity_error
from eval.explore import (DEFAULT_RUNNER, GRAVITIES, ROIS, add_protocol_arguments, apply_exploration_options,
                          gait_table_error, heading_fix_error, load_runner, registration_error, yaw_drift_deg_per_min,
                          yaw_drift_rad_per_s)


@dataclass(frozen=True)
class SweepConfig:
    # Pose-noise ablation (paper section V: ground-truth poses were assumed). Values the paper leaves open:
    # m, each depth frame's registration jitter (PoseNoiseConfig); half a 0.1 m map cell, the order of legged
    # visual-inertial odometry jitter
    pose_noise_std: float = 0.05
    pose_drift_per_m: float = 0.01  # 1 % of distance travelled, a common drift figure of legged-robot odometry
    # heading drift [rad/s] (a gyro bias; session 28, beyond the paper): 0 = translation errors only, as measured
    # until then; --pose-yaw-drift sets it (in deg/min), --registration-yaw lets the registered variant fit the yaw
    pose_yaw_drift_rad_per_s: float = 0.0
    registration_yaw: bool = False
    # with it, the gyro bias estimated from the yaw matches (RegistrationConfig.estimate_gyro_bias; session 33)
    registration_gyro_bias: bool = False
    # ... dating the ground by the local map's blended frame times (gyro_bias_blended_map_time; session 34)
    registration_gyro_bias_blended: bool = False
    # an absolute heading fix every this many s (a sun sensor; PoseNoiseConfig, session 32): 0 = none
    heading_fix_period_s: float = 0.0
    heading_fix_std_rad: float | None = None  # None = PoseNoiseConfig's (not imported here: THREAD_ENV)
    # Regolith variants; None = RegolithConfig's defaults (scout_env.terrain.regolith, not imported here)
    regolith_friction: float | None = None
    regolith_area_fraction: float | None = None


VARIANTS = ("paper", "geometric", "earth", "posenoise", "posenoise_registered", "regolith", "regolith_geometric")
# MissionConfig fields whose default changed after code without them wrote summaries: an episode whose stored
# config lacks one ran as this value, not as today's default (the re-navigation rescue did not exist before
# session 22 and was off until session 23; its fallback came in session 24, off until session 26; the rescue of a
# scout stuck in place came in session 26)
ABSENT_FIELD_MEANT = {"renav_rescue": False, "renav_rescue_fallback": False, "stuck_rescue_goals": 0}
THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "NUMBA_NUM_THREADS": "1",
              "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"}


@dataclass(frozen=True)
class Episode:
    variant: str
    roi: str
    seed: int
    kwargs: dict = field(hash=False)
    out_dir: Path

    @property
    def name(self) -> str:
        return f"{self.variant}/{self.roi}/seed{self.seed}"


def variant_kwargs(variant: str, base: dict, cfg: SweepConfig = SweepConfig(),
                   earth_policy: str | None = None) -> dict:
    """MissionConfig kwargs of one variant on top of the base options."""
    kw = dict(base)
    if variant == "paper":
        pass
    elif variant == "geometric":
        kw["renav_cost"] = "geometric"
    elif variant == "earth":
        kw.update(gravity="earth", policy_path=earth_policy)
    elif variant in ("posenoise", "posenoise_registered"):  # the same pose errors; mapped as posed / registered
        kw.update(pose_noise_std=cfg.pose_noise_std, pose_drift_per_m=cfg.pose_drift_per_m,
                  pose_registration=variant == "posenoise_registered",
                  pose_yaw_drift_rad_per_s=cfg.pose_yaw_drift_rad_per_s,
                  pose_registration_yaw=cfg.registration_yaw and variant == "posenoise_registered",
                  pose_registration_gyro_bias=cfg.registration_gyro_bias and variant == "posenoise_registered",
                  pose_registration_gyro_bias_blended=(cfg.registration_gyro_bias_blended
                                                       and variant == "posenoise_registered"),
                  pose_heading_fix_period_s=cfg.heading_fix_period_s)
        if cfg.heading_fix_std_rad is not None:
            kw["pose_heading_fix_std_rad"] = cfg.heading_fix_std_rad
    elif variant in ("regolith", "regolith_geometric"):  # loose-regolith patches; renav combined / T_g only
        from scout_env.terrain.regolith import RegolithConfig  # numpy: not at module level (THREAD_ENV)

        over = {k: v for k, v in (("friction", cfg.regolith_friction), ("area_fraction", cfg.regolith_area_fraction))
                if v is not None}
        kw.update(regolith=RegolithConfig(**over), renav_cost="combined" if variant == "regolith" else "geometric")
    else:
        raise ValueError(f"variant {variant!r}; allowed: {VARIANTS}")
    return kw


def _fusion_explore_config(weights, t_p0, spread_radius_m=None, beta_minus=None):
    """ExploreConfig with eq. 8's weights, eqs. 9-10's T_p0, eq. 11's beta- and / or the proprioceptive spread
    radius replaced."""
    from scout_env.envs.explore import ExploreConfig  # simulator imports: parent process only, after parsing

    e = ExploreConfig()
    proprio = {} if weights is None else {"w_s": weights[0], "w_g": weights[1]}
    if spread_radius_m is not None:
        proprio["spread_radius_m"] = spread_radius_m
    fusion = {} if t_p0 is None else {"t_p0": t_p0}
    if beta_minus is not None:
        fusion["beta_minus"] = beta_minus
    m = dataclasses.replace(e.mapping, proprio=dataclasses.replace(e.mapping.proprio, **proprio),
                            fusion=dataclasses.replace(e.mapping.fusion, **fusion))
    return dataclasses.replace(e, mapping=m)


def plan_episodes(rois, seeds, variants, base: dict, root, cfg: SweepConfig = SweepConfig(),
                  earth_policy: str | None = None) -> list[Episode]:
    bad = [r for r in rois if r not in ROIS]
    if bad:
        raise ValueError(f"RoI(s) {bad}; allowed: {ROIS}")
    root = Path(root)
    return [Episode(v, roi, int(s), {**variant_kwargs(v, base, cfg, earth_policy), "roi": roi, "seed": int(s)},
                    root / v / roi / f"seed{int(s)}")
            for v in variants for roi in rois for s in seeds]


def _differences(stored, wanted, prefix: str = "") -> dict:
    """Leaf settings where two JSON configs differ: {'explore.mapping.fusion.t_p0': (stored, wanted)}."""
    if isinstance(stored, dict) and isinstance(wanted, dict):
        out = {}
        for k in wanted:
            if k in stored:
                out.update(_differences(stored[k], wanted[k], f"{prefix}{k}."))
        return out
    return {} if stored == wanted else {prefix.rstrip("."): (stored, wanted)}


def finished(ep: Episode, runner: str = DEFAULT_RUNNER) -> bool:
    """True if the episode's summary.json exists; raises if it was run with other settings.

    The whole mission config is compared (also the fields the episode leaves at their defaults), so a resumed
    sweep never reuses an episode that ran with, say, other fusion settings. A field the stored config lacks
    (written by older code) counts as its default, or as ABSENT_FIELD_MEANT's value where the default changed."""
    path = ep.out_dir / "summary.json"
    if not path.exists():
        return False
    from eval.outputs import json_clean

    _, mission_config = load_runner(runner)
    wanted = json_clean(mission_config(**ep.kwargs), strict=False)
    default = json_clean(mission_config(), strict=False)
    summary = json.loads(path.read_text())
    stored = summary.get("config") or {}
    if isinstance(stored, dict) and (stored.get("pose_noise_std") or 0) > 0 and "pose_noise_model" not in summary:
        raise ValueError(f"{path} was run with the pose-noise model before session 25 (white noise drawn into the "
                         f"state estimate every control step, not into each depth frame's registration); "
                         f"use another --out or delete that directory")
    legacy = {k: v for k, v in ABSENT_FIELD_MEANT.items() if k in default}  # a fake runner's config may lack them
    stored = {**default, **legacy, **stored} if isinstance(stored, dict) else stored
    diff = _differences(stored, wanted)
    if diff:
        raise ValueError(f"{path} was run with other settings {diff} (stored, requested); "
                         f"use another --out or delete that directory")
    return True


def _init_worker() -> None:
    os.environ.update(THREAD_ENV)  # before numpy/torch/numba/jax are imported in this process


def _limit_torch_threads() -> None:
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
        try:
            torch.set_num_interop_threads(1)
        except RuntimeError:  # only settable before the first parallel op; the intra-op limit is what matters
            pass


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and terminate the running workers."""
    # the executor has no public way to stop running workers (and shutdown() forgets them);
    # left alone they would run on as orphans and keep the interpreter from exiting
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    procs += [p for p in (getattr(pool, "_processes", None) or {}).values() if p not in procs]
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(timeout=10)


def run_episode(ep: Episode, runner: str = DEFAULT_RUNNER) -> dict:
    """Worker: run one mission and write its outputs; never raises (the error goes to error.txt)."""
    t0 = time.perf_counter()
    ep.out_dir.mkdir(parents=True, exist_ok=True)
    err = ep.out_dir / "error.txt"
    err.unlink(missing_ok=True)
    try:
        run_mission, MissionConfig = load_runner(runner)
        _limit_torch_threads()
        from eval.outputs import write_outputs

        result = run_mission(MissionConfig(**ep.kwargs), progress=False)
        write_outputs(result, ep.out_dir)
        return {"name": ep.name, "ok": True, "wall_s": time.perf_counter() - t0}
    except Exception as e:  # noqa: BLE001 - one bad episode must not end the sweep; it is recorded
        err.write_text(traceback.format_exc())
        return {"name": ep.name, "ok": False, "error": f"{type(e).__name__}: {e}", "wall_s": time.perf_counter() - t0}


def run_sweep(episodes, workers: int, runner: str = DEFAULT_RUNNER, progress: bool = True,
              done: dict[str, bool] | None = None) -> dict:
    """Run the unfinished episodes in `workers` spawned processes; returns counts and failures.

    `done`: episode name -> already finished, where the caller has read it (else read here with `finished`)."""
    import multiprocessing as mp

    from tqdm import tqdm

    if workers < 1:
        raise ValueError(f"workers={workers!r} must be >= 1")
    known = done or {}
    todo = [ep for ep in episodes if not (known[ep.name] if ep.name in known else finished(ep, runner))]
    out = {"planned": len(episodes), "skipped": len(episodes) - len(todo), "ran": 0, "failures": [], "wall_s": {}}
    if not todo:
        return out
    ctx = mp.get_context("spawn")
    bar = tqdm(total=len(todo), desc="episodes", unit="ep", disable=not progress)
    pool = ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx, initializer=_init_worker)
    try:
        futures = {pool.submit(run_episode, ep, runner): ep for ep in todo}
        for fut in as_completed(futures):
            ep = futures[fut]
            try:
                res = fut.result()
            except BrokenProcessPool as e:  # a worker died (segfault, OOM kill): record, do not hide
                res = {"name": ep.name, "ok": False, "error": f"worker process died: {e!r}"}
                ep.out_dir.mkdir(parents=True, exist_ok=True)  # it may have died before run_episode made it
                (ep.out_dir / "error.txt").write_text(res["error"] + "\n")
            out["ran"] += 1
            out["wall_s"][ep.name] = res.get("wall_s")
            if not res["ok"]:
                out["failures"].append({"variant": ep.variant, "roi": ep.roi, "seed": ep.seed,
                                        "error": res["error"], "dir": str(ep.out_dir)})
                bar.write(f"FAILED {ep.name}: {res['error']}")
            bar.update(1)
            bar.set_postfix(failed=len(out["failures"]))
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM via main(): keep what finished, drop the rest
        out["interrupted"] = True
        bar.write("interrupted: episodes in flight are abandoned (re-run to resume); finished ones are on disk")
        stop_pool(pool)
    else:
        pool.shutdown(wait=True)
    bar.close()
    return out


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _git_state() -> str:
    """Commit (and whether the tree had local changes) the episodes ran with, for the report."""
    import subprocess

    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True, text=True,
                             timeout=10, cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or "unknown (git gave no answer)"
    except (OSError, subprocess.SubprocessError) as e:
        return f"unknown ({e!r})"


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m eval.sweep", description=__doc__.splitlines()[0],
                                 formatter_class=DefaultsFormatter)
    ap.add_argument("--rois", nargs="+", default=list(ROIS), choices=ROIS, help="RoIs to run (A 20 m, B 30 m, C 40 m)")
    ap.add_argument("--seeds", type=number(int, 1, True, "number of terrain seeds"), default=5,
                    help="number of terrain seeds per RoI and variant (a count): --seed-start .. --seed-start + N - 1")
    ap.add_argument("--seed-start", type=number(int, 0, True, "first terrain seed"), default=0,
                    help="first terrain seed")
    ap.add_argument("--out", required=True, type=output_dir,
                    help="sweep folder: one subfolder per episode (resumed when present), the report beside them")
    ap.add_argument("--workers", type=number(int, 1, True, "worker processes"), default=os.cpu_count() or 1,
                    help="episodes run at once, one process each (default: the machine's cores)")
    ap.add_argument("--variants", nargs="+", default=["paper"], choices=VARIANTS,
                    help="paper; geometric (renav on T_g only); earth (Earth gravity + policy); posenoise; "
                         "posenoise_registered (the same pose errors, each depth frame matched to the map); "
                         "regolith / regolith_geometric (low-friction patches; renav on T_c / T_g)")
    ap.add_argument("--gravity", default="moon", choices=GRAVITIES, help="gravity of the non-earth variants")
    ap.add_argument("--policy", type=existing_file, default=None, help="policy of the non-earth variants")
    ap.add_argument("--earth-policy", type=existing_file, default=None, help="policy of the earth variant")
    add_protocol_arguments(ap)
    # default None, so main can tell a value given without the posenoise variant (then an error)
    ap.add_argument("--pose-noise", type=number(float, 0.0, True, "m"), default=None,
                    help=f"posenoise variants: pose noise std [m] (default {SweepConfig.pose_noise_std})")
    ap.add_argument("--pose-drift", type=number(float, 0.0, True, "m per m"), default=None,
                    help=f"posenoise variants: registration drift [m per m travelled] "
                         f"(default {SweepConfig.pose_drift_per_m})")
    ap.add_argument("--pose-yaw-drift", type=number(float, 0.0, True, "deg per min"), default=None,
                    help="posenoise variants: heading drift [deg per minute] (a gyro bias; default 0)")
    ap.add_argument("--registration-yaw", action="store_true", default=None,
                    help="posenoise_registered: the registration estimates each frame's yaw too")
    ap.add_argument("--registration-gyro-bias", action="store_true", default=None,
                    help="posenoise_registered, with --registration-yaw: the gyro bias estimated from the yaw matches "
                         "and taken off the gyro rate (not with --heading-fix-period)")
    ap.add_argument("--registration-gyro-bias-blended", action="store_true", default=None,
                    help="with --registration-gyro-bias: date the matched ground by the mean time of the frames "
                         "the local map blended into it, not by the latest frame's (session 34)")
    ap.add_argument("--heading-fix-period", type=number(float, 0.0, False, "s"), default=None,
                    help="posenoise variants: an absolute heading fix (a sun sensor) every this many seconds "
                         "(default none)")
    ap.add_argument("--heading-fix-std", type=number(float, 0.0, True, "deg"), default=None,
                    help="posenoise variants: the heading fix's error std [deg] (default "
                         "PoseNoiseConfig.heading_fix_std_rad, 1 deg)")
    ap.add_argument("--regolith-friction", type=number(float, 0.0, False, "Coulomb mu"), default=None,
                    help="regolith variants: patch friction, in (0, 0.8] (the feet's mu on ordinary ground; "
                         "default RegolithConfig.friction, 0.2)")
    ap.add_argument("--regolith-fraction", type=number(float, 0.0, False, "share of the area", high=1.0), default=None,
                    help="regolith variants: share of the placement square under patches (default 0.15)")
    ap.add_argument("--proprio-weights", nargs=2, metavar=("W_S", "W_G"), default=None,
                    type=number(float, 0.0, True, "eq. 8 weight", high=1.0),
                    help="eq. 8's slip and stability weights (sum 1) for every variant; default the paper's 0.5 0.5")
    ap.add_argument("--t-p0", type=number(float, 0.0, True, "eq. 9-10 threshold", high=1.0), default=None,
                    help="eqs. 9-10's neutral T_p0 for every variant; default FusionConfig.t_p0 (0.75)")
    ap.add_argument("--beta-minus", type=number(float, 0.0, True, "eq. 11 penalty gain"), default=None,
                    help="eq. 11's penalty gain beta- for every variant; default FusionConfig.beta_minus (1.0)")
    ap.add_argument("--proprio-spread", type=number(float, 0.0, True, "m"), default=None,
                    help="credit proprioceptive values to all cells within this radius of the base (beyond the paper; "
                         "default 0: the footprint cells)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar (e.g. for logs)")
    ap.add_argument("--list", action="store_true", help="print the planned episodes (done / to run) and exit")
    ap.add_argument("--runner", default=DEFAULT_RUNNER, help=argparse.SUPPRESS)  # tests inject a fake mission
    return ap


def protocol_base(args) -> dict:
    """MissionConfig kwargs every variant starts from (variant_kwargs adds its own), from parsed sweep options."""
    return dict(gravity=args.gravity, policy_path=args.policy, v_max=args.v_max, time_budget_s=args.budget,
                renav_cost="combined", pose_noise_std=0.0, pose_drift_per_m=0.0, pose_registration=False, renavigate=True,
                renav_wz_max=args.renav_wz_max, stability_reference=args.stability_ref, renav_rescue=args.renav_rescue,
                renav_rescue_fallback=args.renav_rescue_fallback, stuck_rescue_goals=args.stuck_rescue_goals)


def _only_with_variants(given: dict, wanted: str, variants, noun: str, add: str) -> None:
    """Usage error when options of `given` (flag -> value, None = not given) are set but no variant starting with
    `wanted` runs: they would be silently ignored."""
    flags = [f for f, v in given.items() if v is not None]
    if flags and not any(v.startswith(wanted) for v in variants):
        build_parser().error(f"{' and '.join(flags)} {'applies' if len(flags) == 1 else 'apply'} only to the {noun}; "
                             f"add --variants {add} (got {' '.join(variants)})")


def protocol(args) -> tuple[dict, SweepConfig]:
    """(MissionConfig kwargs every variant starts from, the variants' settings) from parsed sweep options;
    ValueError for a fusion setting that does not hold."""
    cfg = SweepConfig(pose_noise_std=SweepConfig.pose_noise_std if args.pose_noise is None else args.pose_noise,
                      pose_drift_per_m=SweepConfig.pose_drift_per_m if args.pose_drift is None else args.pose_drift,
                      pose_yaw_drift_rad_per_s=(SweepConfig.pose_yaw_drift_rad_per_s if args.pose_yaw_drift is None
                                                else yaw_drift_rad_per_s(args.pose_yaw_drift)),
                      registration_yaw=bool(args.registration_yaw),
                      registration_gyro_bias=bool(args.registration_gyro_bias),
                      registration_gyro_bias_blended=bool(args.registration_gyro_bias_blended),
                      heading_fix_period_s=args.heading_fix_period or 0.0,
                      heading_fix_std_rad=None if args.heading_fix_std is None else math.radians(args.heading_fix_std),
                      regolith_friction=args.regolith_friction, regolith_area_fraction=args.regolith_fraction)
    base = protocol_base(args)
    fusion = (args.proprio_weights, args.t_p0, args.proprio_spread, args.beta_minus)
    if any(v is not None for v in fusion):
        base["explore"] = _fusion_explore_config(*fusion)
    base = apply_exploration_options(base, args)
    if cfg.regolith_friction is not None or cfg.regolith_area_fraction is not None:
        variant_kwargs("regolith", base, cfg)  # the patches' limits (friction <= the feet's), checked before any run
    return base, cfg


def main(argv=None) -> dict:
    args = build_parser().parse_args(argv)
    try:
        base, cfg = protocol(args)
    except ValueError as e:
        build_parser().error(str(e))
    seeds = range(args.seed_start, args.seed_start + args.seeds)
    variants = list(dict.fromkeys(args.variants))
    rois = list(dict.fromkeys(args.rois))  # '--rois A A' would plan (and list) every episode twice
    _only_with_variants({"--regolith-friction": args.regolith_friction, "--regolith-fraction": args.regolith_fraction},
                        "regolith", variants, "regolith variants", "regolith regolith_geometric")
    _only_with_variants({"--pose-noise": args.pose_noise, "--pose-drift": args.pose_drift,
                         "--pose-yaw-drift": args.pose_yaw_drift, "--heading-fix-period": args.heading_fix_period,
                         "--heading-fix-std": args.heading_fix_std}, "posenoise", variants, "posenoise variants",
                        "posenoise")
    if why := heading_fix_error(args):
        build_parser().error(why)
    _only_with_variants({"--registration-yaw": args.registration_yaw,
                         "--registration-gyro-bias": args.registration_gyro_bias}, "posenoise_registered", variants,
                        "posenoise_registered variant", "posenoise_registered")
    # the variant registers (MissionConfig.pose_registration), so the chain starts at the yaw
    if why := registration_error({"enabled": True, "estimate_yaw": args.registration_yaw,
                                  "estimate_gyro_bias": args.registration_gyro_bias,
                                  "gyro_bias_blended_map_time": args.registration_gyro_bias_blended},
                                 {"estimate_yaw": "--registration-yaw", "estimate_gyro_bias": "--registration-gyro-bias",
                                  "gyro_bias_blended_map_time": "--registration-gyro-bias-blended"},
                                 args.heading_fix_period):
        build_parser().error(why)
    if args.policy is not None and all(v == "earth" for v in variants):
        build_parser().error("--policy drives the lunar variants; the earth variant takes --earth-policy")
    episodes = plan_episodes(rois, seeds, variants, base, args.out, cfg, args.earth_policy)
    _, MissionConfig = load_runner(args.runner)
    policies = {(ep.kwargs.get("policy_path"), ep.kwargs.get("gravity", "moon"), ep.variant == "earth")
                for ep in episodes if ep.kwargs.get("policy_path")}
    for path, gravity, earth in sorted(policies):  # each policy file once, before any worker starts
        if why := policy_gravity_error(path, gravity, "--earth-policy" if earth else "--policy"):
            build_parser().error(why)
    for ep in episodes:  # fail now, in the parent, rather than once per worker
        try:
            why = gait_table_error(MissionConfig(**ep.kwargs))  # the table must exist before workers start
        except ValueError as e:
            why = str(e)
        if why:
            build_parser().error(f"{ep.name}: {why}")
    try:
        done = {ep.name: finished(ep, args.runner) for ep in episodes}  # an episode run with other settings: say so now
    except ValueError as e:
        build_parser().error(str(e))
    if args.list:
        for ep in episodes:
            print(f"{'done' if done[ep.name] else 'todo'}  {ep.name}")
        return {"planned": len(episodes), "skipped": 0, "ran": 0, "failures": [], "wall_s": {}}
    t0 = time.perf_counter()
    signal.signal(signal.SIGTERM, _interrupt)  # a killed sweep still writes its partial report
    res = run_sweep(episodes, args.workers, args.runner, progress=not args.no_progress, done=done)
    wall = time.perf_counter() - t0
    from eval.report import write_report

    cmd = "python -m eval.sweep " + " ".join(sys.argv[1:] if argv is None else argv)
    code = _git_state()
    if res["planned"] and res["skipped"] == res["planned"]:  # only rewrote the report: the episodes ran earlier
        code += " (this command only rewrote the report; every episode was resumed from disk)"
    meta = {"command": f"`{cmd}`", "code": code, "finished (UTC)": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M"),
            "episodes": f"{res['planned']} planned, {res['skipped']} resumed from disk, {res['ran']} run, "
                        f"{len(res['failures'])} failed"
                        + (" - INTERRUPTED before the end (re-run the same command to resume)"
                           if res.get("interrupted") else ""),
            "sweep wall time": f"{wall:.1f} s with {args.workers} worker(s) on {os.cpu_count()} CPU core(s)",
            "pose-noise variant": f"{cfg.pose_noise_std} m std, {cfg.pose_drift_per_m} m/m drift"
                                  + (f", heading drift {yaw_drift_deg_per_min(cfg.pose_yaw_drift_rad_per_s):.3g} deg/min"
                                     if cfg.pose_yaw_drift_rad_per_s else "")
                                  + ("; registered with the yaw estimated" if cfg.registration_yaw else "")
                                  + (" and the gyro bias" if cfg.registration_gyro_bias else "")
                                  + (f"; an absolute heading fix every {cfg.heading_fix_period_s:g} s"
                                     + ("" if cfg.heading_fix_std_rad is None
                                        else f" ({math.degrees(cfg.heading_fix_std_rad):.3g} deg std)")
                                     if cfg.heading_fix_period_s else "")}
    n_folder = sum(1 for _ in Path(args.out).glob("*/*/seed*/summary.json"))
    if n_folder > len(episodes):  # earlier commands' episodes in the same folder: the report pools them all
        meta["report scope"] = (f"all {n_folder} finished episode(s) under {args.out}, of which this command planned "
                                f"{len(episodes)}; the other commands that wrote into it are not listed here")
    meta["re-navigation rescue"] = ("on (an enclosed scout is stood up at a reached waypoint; MissionConfig.renav_rescue)"
                                    if base["renav_rescue"] else "off (--no-renav-rescue)")
    if base["renav_rescue"]:
        meta["re-navigation rescue"] += (", with the fallback to the cheapest waypoint (--renav-rescue-fallback)"
                                         if base["renav_rescue_fallback"] else ", no fallback")
    meta["stuck-in-place rescue"] = ((f"after {base['stuck_rescue_goals']} drives in a row gave up at one spot "
                                      f"(--stuck-rescue-goals)"
                                      + ("" if base["renav_rescue"] else "; exploration only (--no-renav-rescue)"))
                                     if base["stuck_rescue_goals"] else "off (--stuck-rescue-goals 0)")
    if "explore" in base:
        m = base["explore"].mapping
        meta["proprioceptive fusion"] = (f"eq. 8 weights w_s {m.proprio.w_s:g}, w_g {m.proprio.w_g:g}; T_p0 {m.fusion.t_p0:g}; "
                                         f"beta+ {m.fusion.beta_plus:g}, beta- {m.fusion.beta_minus:g}; "
                                         f"spread radius {m.proprio.spread_radius_m:g} m")
    if any(v.startswith("regolith") for v in variants):
        rc = next(ep.kwargs["regolith"] for ep in episodes if "regolith" in ep.kwargs)
        meta["regolith variants"] = (f"{rc.count} patches of radius {rc.radius_range[0]:g}-{rc.radius_range[1]:g} m, "
                                     f"friction {rc.friction:g}, {rc.area_fraction:g} of the central "
                                     f"{2 * rc.half_extent:g} m square")
    paths = write_report(args.out, meta=meta)
    print(f"{res['ran']} episode(s) run, {res['skipped']} skipped, {len(res['failures'])} failed, "
          f"wall {wall:.1f} s; report: {paths['md']}")
    for f in res["failures"]:
        print(f"  FAILED {f['variant']}/{f['roi']}/seed{f['seed']}: {f['error']}")
    return res


if __name__ == "__main__":
    _res = main()
    sys.exit(130 if _res.get("interrupted") else (1 if _res["failures"] else 0))
