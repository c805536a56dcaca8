"""eval.explore and eval.sweep command lines, with the fake mission of test_eval_helpers injected."""
import csv
import json
import time

import numpy as np
import pytest

from eval import explore, report, slope_envelope, sweep
from test_eval_helpers import FAIL_SEED, fake_metrics, MissionConfig

FAKE = "test_eval_helpers:run_mission"


@pytest.mark.parametrize("argv, message", [
    (["--roi", "D", "--seed", "0", "--out", "x"], "'D'"),
    (["--roi", "A", "--seed", "-1", "--out", "x"], "'-1' must be >= 0"),
    (["--roi", "A", "--seed", "0", "--out", "x", "--v-max", "0"], "'0' must be > 0"),
    (["--roi", "A", "--seed", "0", "--out", "x", "--gravity", "mars"], "'mars'"),
    (["--roi", "A", "--seed", "0", "--out", "x", "--policy", "/no/such.pt"], "'/no/such.pt' does not exist"),
    (["--roi", "A", "--seed", "0", "--out", "x", "--pose-noise", "nan"], "'nan' is not finite"),
    (["--roi", "A", "--seed", "0", "--out", "x", "--renav-wz-max", "1.5"], "'1.5' must be 'off' or in (0, 1.0]"),
    (["--roi", "A", "--seed", "0", "--out", "x", "--renav-wz-max", "fast"], "'fast' is neither 'off' nor a number"),
])
def test_explore_bad_arguments_name_the_value(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        explore.build_parser().parse_args(argv)
    assert e.value.code == 2 and message in capsys.readouterr().err


def test_explore_kwargs_and_run(tmp_path, capsys):
    args = explore.build_parser().parse_args(
        ["--roi", "B", "--seed", "4", "--out", str(tmp_path), "--gravity", "earth", "--v-max", "0.5",
         "--renav-cost", "geometric", "--pose-noise", "0.02", "--pose-drift", "0.01", "--no-renav", "--budget", "600",
         "--stability-ref", "gait", "--no-renav-rescue", "--no-renav-rescue-fallback", "--pose-registration",
         "--stuck-rescue-goals", "5", "--pose-yaw-drift", "3"])
    kw = explore.mission_kwargs(args)
    assert kw == dict(roi="B", seed=4, gravity="earth", policy_path=None, v_max=0.5, time_budget_s=600.0,
                      renav_cost="geometric", pose_noise_std=0.02, pose_drift_per_m=0.01, renavigate=False,
                      renav_wz_max=0.6, stability_reference="gait", renav_rescue=False, renav_rescue_fallback=False,
                      pose_registration=True, stuck_rescue_goals=5,
                      pose_yaw_drift_rad_per_s=pytest.approx(np.radians(3) / 60), pose_registration_yaw=False,
                      pose_heading_fix_period_s=0.0, pose_registration_gyro_bias=False)
    MissionConfig(**kw)  # the kwargs fit the contract's MissionConfig
    from scout_env.mission import MissionConfig as RealMissionConfig
    assert explore.RENAV_WZ_MAX == RealMissionConfig().renav_wz_max  # the CLI default is the library's
    default = explore.build_parser().parse_args(["--roi", "A", "--seed", "0", "--out", "x"])
    assert explore.mission_kwargs(default)["renav_rescue"] is RealMissionConfig().renav_rescue is True
    assert explore.mission_kwargs(default)["renav_rescue_fallback"] is RealMissionConfig().renav_rescue_fallback is True
    assert explore.mission_kwargs(default)["stuck_rescue_goals"] == RealMissionConfig().stuck_rescue_goals == 3
    assert explore.mission_kwargs(default)["pose_registration"] is RealMissionConfig().pose_registration is False
    registered = RealMissionConfig(pose_registration=True).explore_config().mapping.registration
    assert registered.enabled and RealMissionConfig().explore_config().mapping.registration.enabled is False
    from scout_env.mission import STABILITY_REFERENCES
    assert explore.STABILITY_REFERENCES == STABILITY_REFERENCES
    for text, want in (("off", None), ("0.3", 0.3)):
        a = explore.build_parser().parse_args(["--roi", "A", "--seed", "0", "--out", "x", "--renav-wz-max", text])
        assert explore.mission_kwargs(a)["renav_wz_max"] == want
    summary = explore.main(["--roi", "A", "--seed", "2", "--out", str(tmp_path / "ep"), "--runner", FAKE])
    out = capsys.readouterr().out
    assert "real-time factor" in out and "97.72" in out and "wall (total, CLI)" in out
    assert "consistency checks: all passed" in out
    assert json.loads((tmp_path / "ep" / "summary.json").read_text())["coverage_pct"] == summary["coverage_pct"]
    with pytest.raises(ValueError, match="package.module:function"):
        explore.load_runner("no_colon")


def _csv_rows(path):
    with open(path) as f:
        return {(r["variant"], r["roi"]): r for r in csv.DictReader(f)}


def test_sweep_parallel_failures_and_resume(tmp_path, capsys):
    root = tmp_path / "sweep"
    argv = ["--rois", "A", "--seeds", "6", "--out", str(root), "--workers", "2", "--variants", "paper", "geometric",
            "--runner", FAKE, "--no-progress"]
    res = sweep.main(argv)
    assert res["planned"] == 12 and res["ran"] == 12 and res["failures"] == []
    s = json.loads((root / "paper" / "A" / "seed5" / "summary.json").read_text())
    assert s["worker_omp_threads"] == "1" and s["config"]["renav_cost"] == "combined"
    assert json.loads((root / "geometric" / "A" / "seed5" / "summary.json").read_text())["renav_cost"] == "geometric"

    rows = _csv_rows(root / "results.csv")
    paper = rows[("paper", "A")]
    assert int(paper["n"]) == 6
    expect = [fake_metrics(MissionConfig(seed=k))["coverage_pct"] for k in range(6)]
    assert float(paper["coverage_pct_mean"]) == pytest.approx(sum(expect) / 6)
    assert float(paper["paper_coverage_pct"]) == 97.72
    md = (root / "results.md").read_text()
    assert "| paper | RoI-A | 6 |" in md and "RoI-A | PASS (6)" in md
    assert "(c) Lunar vs Earth gravity" in md and "Not run" in md
    assert "Significant (alpha = 0.05) by both tests" in md
    for png in ("coverage_all.png", "cot_bars.png", "variants.png"):
        assert (root / png).stat().st_size > 0

    # a failing episode is recorded, reported and retried on resume; finished ones are skipped
    eps = sweep.plan_episodes(["A"], [4, FAIL_SEED], ["paper"], {}, root)
    res2 = sweep.run_sweep(eps, workers=2, runner=FAKE, progress=False)
    assert res2["skipped"] == 1 and res2["ran"] == 1 and len(res2["failures"]) == 1
    assert "synthetic failure" in res2["failures"][0]["error"]
    assert "RuntimeError" in (root / "paper" / "A" / f"seed{FAIL_SEED}" / "error.txt").read_text()
    report.main([str(root)])  # the report can be rebuilt from disk alone
    md = (root / "results.md").read_text()
    assert "1 episode(s) failed" in md and f"| paper | A | {FAIL_SEED} |" in md

    # resuming with other settings is refused instead of mixing configurations
    capsys.readouterr()
    with pytest.raises(SystemExit):  # a usage error naming the setting, before any episode runs
        sweep.main(argv + ["--v-max", "0.4"])
    assert "was run with other settings {'v_max': (0.6, 0.4)}" in capsys.readouterr().err
    res3 = sweep.main(argv)
    assert res3["skipped"] == 12 and res3["ran"] == 0
    assert "this command only rewrote the report" in (root / "results.md").read_text()
    assert "report scope" not in (root / "results.md").read_text()
    sweep.main(argv[:argv.index("--variants")] + ["--variants", "paper", "--runner", FAKE, "--no-progress"])
    md = (root / "results.md").read_text()  # the report pools the folder's geometric episodes too: said so
    assert "- report scope: all 12 finished episode(s) under" in md and "this command planned 6" in md
    assert "| geometric | RoI-A | 6 |" in md
    capsys.readouterr()
    sweep.main(argv + ["--list", "--seeds", "7"])
    listed = capsys.readouterr().out.splitlines()
    assert len(listed) == 14 and "todo  paper/A/seed6" in listed and "done  paper/A/seed0" in listed


def test_report_cli_rejects_missing_dir(tmp_path, capsys):
    with pytest.raises(SystemExit):
        report.main([str(tmp_path / "nope")])
    assert "is not a directory" in capsys.readouterr().err


def test_sweep_variants_and_bad_input(capsys):
    base = dict(gravity="moon", policy_path=None, renav_cost="combined", pose_noise_std=0.0, pose_drift_per_m=0.0)
    cfg = sweep.SweepConfig(pose_noise_std=0.1, pose_drift_per_m=0.02)
    assert sweep.variant_kwargs("earth", base, cfg, "e.pt")["gravity"] == "earth"
    assert sweep.variant_kwargs("earth", base, cfg, "e.pt")["policy_path"] == "e.pt"
    assert sweep.variant_kwargs("geometric", base, cfg)["renav_cost"] == "geometric"
    assert sweep.variant_kwargs("posenoise", base, cfg)["pose_noise_std"] == 0.1
    assert sweep.variant_kwargs("posenoise", base, cfg)["pose_registration"] is False
    registered = sweep.variant_kwargs("posenoise_registered", base, cfg)
    assert (registered["pose_noise_std"], registered["pose_drift_per_m"], registered["pose_registration"]) == (0.1, 0.02, True)
    assert registered["pose_yaw_drift_rad_per_s"] == 0.0 and registered["pose_registration_yaw"] is False
    yaw_cfg = sweep.SweepConfig(pose_yaw_drift_rad_per_s=1e-3, registration_yaw=True)
    assert sweep.variant_kwargs("posenoise", base, yaw_cfg)["pose_yaw_drift_rad_per_s"] == 1e-3
    assert sweep.variant_kwargs("posenoise", base, yaw_cfg)["pose_registration_yaw"] is False
    assert sweep.variant_kwargs("posenoise_registered", base, yaw_cfg)["pose_registration_yaw"] is True
    args = sweep.build_parser().parse_args(["--out", "x", "--variants", "posenoise", "posenoise_registered",
                                            "--pose-yaw-drift", "2", "--registration-yaw"])
    _, parsed = sweep.protocol(args)
    assert parsed.pose_yaw_drift_rad_per_s == pytest.approx(np.radians(2) / 60) and parsed.registration_yaw
    for argv, flag in ((["--variants", "posenoise", "--registration-yaw"], "--registration-yaw"),
                       (["--variants", "paper", "--pose-yaw-drift", "1"], "--pose-yaw-drift")):
        with pytest.raises(SystemExit):
            sweep.main(["--out", "x", *argv, "--runner", FAKE])
        assert f"{flag} applies only to the posenoise" in capsys.readouterr().err
    with pytest.raises(ValueError, match="variant 'lidar'"):
        sweep.variant_kwargs("lidar", base, cfg)
    # the heading fix (a sun sensor): seconds and degrees on the command line, s and rad in the configs
    args = sweep.build_parser().parse_args(["--out", "x", "--variants", "posenoise_registered", "--pose-yaw-drift", "3",
                                            "--heading-fix-period", "10", "--heading-fix-std", "2"])
    _, parsed = sweep.protocol(args)
    fixed = sweep.variant_kwargs("posenoise_registered", base, parsed)
    assert fixed["pose_heading_fix_period_s"] == 10.0 and fixed["pose_heading_fix_std_rad"] == pytest.approx(np.radians(2))
    assert "pose_heading_fix_std_rad" not in sweep.variant_kwargs("posenoise", base, yaw_cfg)  # the library's default
    assert sweep.variant_kwargs("posenoise", base, yaw_cfg)["pose_heading_fix_period_s"] == 0.0
    for argv, msg in ((["--variants", "paper", "--heading-fix-period", "10"], "--heading-fix-period applies only to the posenoise"),
                      (["--variants", "posenoise", "--heading-fix-std", "1"], "--heading-fix-std 1 needs --heading-fix-period")):
        with pytest.raises(SystemExit):
            sweep.main(["--out", "x", *argv, "--runner", FAKE])
        assert msg in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sweep.build_parser().parse_args(["--out", "x", "--heading-fix-period", "0"])
    assert "'0' must be > 0.0 (s)" in capsys.readouterr().err
    kw = explore.mission_kwargs(explore.build_parser().parse_args(
        ["--roi", "A", "--seed", "0", "--out", "x", "--heading-fix-period", "5", "--heading-fix-std", "0.5"]))
    assert kw["pose_heading_fix_period_s"] == 5.0 and kw["pose_heading_fix_std_rad"] == pytest.approx(np.radians(0.5))
    with pytest.raises(SystemExit):
        explore.main(["--roi", "A", "--seed", "0", "--out", "x", "--heading-fix-std", "1", "--runner", FAKE])
    assert "--heading-fix-std 1 needs --heading-fix-period" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        explore.main(["--roi", "A", "--seed", "0", "--out", "x", "--pose-registration-yaw", "--runner", FAKE])
    assert "--pose-registration-yaw needs --pose-registration" in capsys.readouterr().err
    # gyro-bias estimation (session 33): on the registered variant only, needs the yaw fit, not with heading fixes
    args = sweep.build_parser().parse_args(["--out", "x", "--variants", "posenoise", "posenoise_registered",
                                            "--pose-yaw-drift", "3", "--registration-yaw", "--registration-gyro-bias"])
    _, parsed = sweep.protocol(args)
    assert sweep.variant_kwargs("posenoise_registered", base, parsed)["pose_registration_gyro_bias"] is True
    assert sweep.variant_kwargs("posenoise", base, parsed)["pose_registration_gyro_bias"] is False
    for argv, msg in ((["--variants", "paper", "--registration-gyro-bias"], "--registration-gyro-bias applies only"),
                      (["--variants", "posenoise_registered", "--registration-gyro-bias"],
                       "--registration-gyro-bias needs --registration-yaw"),
                      (["--variants", "posenoise_registered", "--registration-yaw", "--registration-gyro-bias",
                        "--heading-fix-period", "10"], "--registration-gyro-bias with --heading-fix-period 10"),
                      (["--variants", "posenoise_registered", "--registration-yaw", "--registration-gyro-bias-blended"],
                       "--registration-gyro-bias-blended needs --registration-gyro-bias")):
        with pytest.raises(SystemExit):
            sweep.main(["--out", "x", *argv, "--runner", FAKE])
        assert msg in capsys.readouterr().err
    # session 34: the ground dated by the local map's blended frame times
    args = sweep.build_parser().parse_args(["--out", "x", "--variants", "posenoise_registered", "--pose-yaw-drift",
                                            "3", "--registration-yaw", "--registration-gyro-bias",
                                            "--registration-gyro-bias-blended"])
    kw = sweep.variant_kwargs("posenoise_registered", base, sweep.protocol(args)[1])
    assert kw["pose_registration_gyro_bias_blended"] is True
    assert MissionConfig(**kw).explore_config().mapping.registration.gyro_bias_blended_map_time is True
    kw = explore.mission_kwargs(explore.build_parser().parse_args(
        ["--roi", "A", "--seed", "0", "--out", "x", "--pose-registration", "--pose-registration-yaw",
         "--pose-gyro-bias"]))
    assert kw["pose_registration_gyro_bias"] is True
    assert MissionConfig(**kw).explore_config().mapping.registration.estimate_gyro_bias is True
    for argv, msg in ((["--pose-registration", "--pose-gyro-bias"], "--pose-gyro-bias needs --pose-registration-yaw"),
                      (["--pose-registration", "--pose-registration-yaw", "--pose-gyro-bias", "--heading-fix-period",
                        "10"], "--pose-gyro-bias with --heading-fix-period 10:")):
        with pytest.raises(SystemExit):
            explore.main(["--roi", "A", "--seed", "0", "--out", "x", *argv, "--runner", FAKE])
        assert msg in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sweep.build_parser().parse_args(["--out", "x", "--variants", "lidar"])
    assert "'lidar'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="workers=0"):
        sweep.run_sweep([], workers=0)


def test_sweep_records_a_worker_that_died_before_its_episode_began(tmp_path, monkeypatch):
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    class DeadPool:  # every worker dies at start-up, before run_episode makes the episode's folder
        def __init__(self, *a, **k):
            pass

        def submit(self, fn, *a):
            fut = Future()
            fut.set_exception(BrokenProcessPool("spawn failed"))
            return fut

        def shutdown(self, wait=True):
            pass

    monkeypatch.setattr(sweep, "ProcessPoolExecutor", DeadPool)
    eps = sweep.plan_episodes(["A"], [0, 1], ["paper"], {}, tmp_path)
    res = sweep.run_sweep(eps, workers=2, runner=FAKE, progress=False)
    assert res["ran"] == 2 and len(res["failures"]) == 2
    for seed in (0, 1):
        assert "worker process died" in (tmp_path / "paper" / "A" / f"seed{seed}" / "error.txt").read_text()


def test_sweep_interrupt_keeps_finished_and_stops_workers(tmp_path, monkeypatch):
    import multiprocessing as mp

    real = sweep.as_completed

    def first_then_interrupt(futures):
        it = real(futures)
        yield next(it)
        raise KeyboardInterrupt  # what main()'s SIGTERM handler raises too

    monkeypatch.setattr(sweep, "as_completed", first_then_interrupt)
    before = set(mp.active_children())  # other tests' pools may still be winding down
    eps = sweep.plan_episodes(["A"], [0, 1, 2], ["paper"], {}, tmp_path)
    res = sweep.run_sweep(eps, workers=1, runner=FAKE, progress=False)
    assert res["interrupted"] and res["ran"] == 1 and res["failures"] == []
    assert (tmp_path / "paper" / "A" / "seed0" / "summary.json").exists()
    assert not (tmp_path / "paper" / "A" / "seed2" / "summary.json").exists()
    mine = [p for p in mp.active_children() if p not in before]
    deadline = time.monotonic() + 30  # a spawned worker can take >10 s to exit on a loaded 2-core machine
    for p in mine:
        p.join(timeout=max(0.0, deadline - time.monotonic()))
    # join returns once the worker's sentinel pipe closes, which can be a moment before the OS reaps it
    while any(p.is_alive() for p in mine) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [p for p in mine if p.is_alive()]
    time.sleep(2.0)  # seed1 was in flight: a worker left running would have written it by now
    assert not (tmp_path / "paper" / "A" / "seed1" / "summary.json").exists()


def test_sweep_gait_reference_needs_the_policy_table(tmp_path, capsys):
    from scout_env.locomotion.policy import POLICY_DIR
    policy = tmp_path / "mine.pt"  # a real policy without its gait-margin table beside it
    policy.write_bytes((POLICY_DIR / "go2_moon.pt").read_bytes())
    with pytest.raises(SystemExit):
        sweep.main(["--out", str(tmp_path / "s"), "--rois", "A", "--seeds", "1", "--policy", str(policy),
                    "--stability-ref", "gait", "--runner", FAKE])
    err = capsys.readouterr().err
    assert "mine_gait_margin.json not found" in err and "python -m eval.gait_margin" in err


def test_a_policy_of_the_other_gravity_is_a_usage_error_naming_the_fix(tmp_path, capsys):
    from eval import tracking
    from scout_env.locomotion.policy import POLICY_DIR, trained_gravity
    moon, earth = str(POLICY_DIR / "go2_moon.pt"), str(POLICY_DIR / "go2_earth.pt")
    ckpt = str(POLICY_DIR / "ckpt" / "go2_moon_run2_it697.pt")  # a training checkpoint: gravity in its infos
    assert (trained_gravity(moon), trained_gravity(earth)) == ("moon", "earth")
    assert trained_gravity(POLICY_DIR / "go2_moon.json") is None and trained_gravity(ckpt) is None
    cases = [(explore.main, ["--roi", "A", "--seed", "0", "--out", str(tmp_path / "e"), "--gravity", "earth",
                             "--policy", moon], "--gravity moon"),
             (explore.main, ["--roi", "A", "--seed", "0", "--out", str(tmp_path / "e"), "--gravity", "earth",
                             "--policy", ckpt], "trained for gravity='moon'"),
             (tracking.main, ["--seed", "1", "--duration", "1", "--json", str(tmp_path / "t.json"), "--policy", earth],
              "--gravity earth"),
             (sweep.main, ["--out", str(tmp_path / "s"), "--gravity", "earth", "--policy", moon, "--list"],
              "--gravity moon"),
             (sweep.main, ["--out", str(tmp_path / "s"), "--variants", "paper", "earth", "--earth-policy", moon,
                           "--list"], "--earth-policy"),
             (sweep.main, ["--out", str(tmp_path / "s"), "--variants", "earth", "--policy", moon, "--list"],
              "--earth-policy"),
             (slope_envelope.main, ["--json", str(tmp_path / "t.json"), "--policy", earth], "--gravity earth")]
    for main, argv, hint in cases:
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2 and hint in capsys.readouterr().err, argv
    assert not (tmp_path / "e").exists() and not (tmp_path / "t.json").exists()


def test_resume_reads_a_summary_without_renav_rescue_as_rescue_off(tmp_path):
    """Summaries written before the field existed ran without the rescue: a resumed sweep with today's default
    (rescue on) must not reuse them, one asking for it off must."""
    from eval.outputs import write_outputs
    from test_eval_helpers import make_result

    old = tmp_path / "paper" / "A" / "seed0"
    write_outputs(make_result(MissionConfig(roi="A", seed=0, renav_rescue=False)), old)
    s = json.loads((old / "summary.json").read_text())
    del s["config"]["renav_rescue"]  # as code before session 22 wrote it
    (old / "summary.json").write_text(json.dumps(s))
    with pytest.raises(ValueError, match=r"'renav_rescue': \(False, True\)"):
        sweep.finished(sweep.Episode("paper", "A", 0, {"roi": "A", "seed": 0}, old))
    assert sweep.finished(sweep.Episode("paper", "A", 0, {"roi": "A", "seed": 0, "renav_rescue": False}, old))
    # the fallback (session 24) is off where the stored config lacks it, and a sweep asking for it (today's
    # default) re-runs
    del s["config"]["renav_rescue_fallback"]
    (old / "summary.json").write_text(json.dumps(s))
    off = {"roi": "A", "seed": 0, "renav_rescue": False, "renav_rescue_fallback": False}
    assert sweep.finished(sweep.Episode("paper", "A", 0, off, old))
    with pytest.raises(ValueError, match=r"'renav_rescue_fallback': \(False, True\)"):
        sweep.finished(sweep.Episode("paper", "A", 0, {"roi": "A", "seed": 0, "renav_rescue": False}, old))
    # so is the stuck-in-place rescue (session 26)
    del s["config"]["stuck_rescue_goals"]
    (old / "summary.json").write_text(json.dumps(s))
    assert sweep.finished(sweep.Episode("paper", "A", 0, {**off, "stuck_rescue_goals": 0}, old))
    with pytest.raises(ValueError, match=r"'stuck_rescue_goals': \(0, 3\)"):
        sweep.finished(sweep.Episode("paper", "A", 0, off, old))
    parsed = sweep.build_parser().parse_args(["--out", str(tmp_path), "--no-renav-rescue-fallback",
                                              "--stuck-rescue-goals", "0"])
    base = sweep.protocol_base(parsed)
    assert base["renav_rescue_fallback"] is False and base["stuck_rescue_goals"] == 0
    assert sweep.protocol_base(sweep.build_parser().parse_args(["--out", str(tmp_path)]))["stuck_rescue_goals"] == 3


def test_resume_refuses_pose_noise_episodes_of_the_old_noise_model(tmp_path):
    """Before session 25 the white pose noise went into the state estimate every step; such an episode (no
    pose_noise_model in its summary) is not today's posenoise run, whatever its config says."""
    from eval.outputs import write_outputs
    from test_eval_helpers import make_result

    kw = {"roi": "A", "seed": 0, "pose_noise_std": 0.05, "pose_drift_per_m": 0.01}
    old = tmp_path / "posenoise" / "A" / "seed0"
    write_outputs(make_result(MissionConfig(**kw)), old)
    assert sweep.finished(sweep.Episode("posenoise", "A", 0, kw, old))
    s = json.loads((old / "summary.json").read_text())
    del s["pose_noise_model"]
    (old / "summary.json").write_text(json.dumps(s))
    with pytest.raises(ValueError, match="pose-noise model before session 25"):
        sweep.finished(sweep.Episode("posenoise", "A", 0, kw, old))
    gt = tmp_path / "paper" / "A" / "seed0"  # without pose noise the model does not matter
    write_outputs(make_result(MissionConfig(roi="A", seed=0)), gt)
    s = json.loads((gt / "summary.json").read_text())
    del s["pose_noise_model"]
    (gt / "summary.json").write_text(json.dumps(s))
    assert sweep.finished(sweep.Episode("paper", "A", 0, {"roi": "A", "seed": 0}, gt))


def test_explore_summary_lines_show_the_pose_error_only_under_pose_noise():
    s = {"roi": "A", "seed": 1, "gravity": "moon", "coverage_pct": 98.5, "falls": 0, "pose_noise_std": 0.0,
         "pose_drift_per_m": 0.0, "pose_error_mean_m": 0.0, "pose_error_max_m": 0.0}
    assert not any("pose error" in line for line in explore.summary_lines(s, 1.0))
    lines = explore.summary_lines({**s, "pose_drift_per_m": 0.01, "pose_error_mean_m": 0.126}, 1.0)
    i = next(k for k, line in enumerate(lines) if line.startswith("pose error mean [m]"))
    assert lines[i].split()[-1] == "0.126" and lines[i + 1].startswith("pose error max")
    # after the falls: the rescues, and how many of them were of a scout stuck in place
    assert lines[i - 3].startswith("falls") and lines[i - 2].split()[-1] == "n/a"  # an old summary: no rescues key
    lines = explore.summary_lines({**s, "rescues": 2, "stuck_rescues": 1}, 1.0)
    k = next(k for k, line in enumerate(lines) if line.startswith("rescues"))
    assert lines[k].split()[-1] == "2" and "stuck in place" in lines[k + 1] and lines[k + 1].split()[-1] == "1"


def test_lambda_i_and_depth_pattern_reach_the_mission_config(tmp_path, monkeypatch):
    from scout_env.mission import MissionConfig as RealMissionConfig
    from scout_env.sensors.depth import DEPTH_PATTERNS, DepthSensorConfig
    from scout_env.envs.explore import HEIGHT_SCAN_SOURCES
    assert explore.DEPTH_PATTERNS == DEPTH_PATTERNS  # the CLI's copy (it imports no simulator) is the library's
    assert explore.HEIGHT_SCAN_SOURCES == HEIGHT_SCAN_SOURCES
    args = explore.build_parser().parse_args(["--roi", "A", "--seed", "0", "--out", "x", "--lambda-i", "0.1",
                                              "--depth-pattern", "grid+far", "--height-scan-source", "map"])
    cfg = RealMissionConfig(**explore.mission_kwargs(args))
    assert cfg.explore.exploration.lambda_i == 0.1 and cfg.depth == DepthSensorConfig(pattern="grid+far")
    assert cfg.explore_config().exploration.lambda_i == 0.1  # survives the mission's own settings
    assert cfg.explore_config().height_scan_source == "map"
    # eval.sweep: the same options on top of the fusion ones, which stay
    planned = {}
    real_plan = sweep.plan_episodes

    def capture(*args, **kwargs):  # eval.sweep.main's own plan, then stop
        planned["eps"] = real_plan(*args, **kwargs)
        raise SystemExit(0)

    monkeypatch.setattr(sweep, "plan_episodes", capture)
    with pytest.raises(SystemExit):
        sweep.main(["--rois", "A", "--seeds", "1", "--out", str(tmp_path), "--list", "--t-p0", "0.6",
                    "--lambda-i", "0", "--depth-pattern", "ground", "--height-scan-source", "map"])
    kw = planned["eps"][0].kwargs
    assert kw["explore"].mapping.fusion.t_p0 == 0.6 and kw["explore"].exploration.lambda_i == 0.0
    assert kw["explore"].height_scan_source == "map"
    assert kw["depth"].pattern == "ground"


@pytest.mark.parametrize("argv, message", [
    (["--lambda-i", "-0.1"], "'-0.1' must be >= 0"),
    (["--depth-pattern", "lidar"], "'lidar'"),
    (["--height-scan-source", "lidar"], "'lidar'"),
])
def test_sensing_options_name_a_bad_value(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        explore.build_parser().parse_args(["--roi", "A", "--seed", "0", "--out", "x", *argv])
    assert e.value.code == 2 and message in capsys.readouterr().err


def test_mission_config_depth_must_be_a_depth_sensor_config():
    from scout_env.mission import MissionConfig as RealMissionConfig, run_mission
    from scout_env.sensors.depth import DepthSensorConfig
    with pytest.raises(ValueError, match="MissionConfig.depth='grid'"):
        RealMissionConfig(depth="grid")
    with pytest.raises(ValueError, match="DepthSensorConfig.pattern='lidar'"):
        DepthSensorConfig(pattern="lidar")

    class Double:  # never stepped: the check comes first
        terrain = None
    with pytest.raises(ValueError, match="depth other than the default with a base_env"):
        run_mission(RealMissionConfig(depth=DepthSensorConfig(pattern="grid+far")), progress=False, base_env=Double())
