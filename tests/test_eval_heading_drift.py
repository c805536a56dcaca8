"""eval.heading_drift on hand-written episode summaries."""
import json
import math

import pytest

from eval import heading_drift

RATE = math.radians(1.0) / 60  # 1 deg/min


def _episode(root, variant, seed, rate=RATE, yaw_reg=False, **metrics):
    d = root / variant / "A" / f"seed{seed}"
    d.mkdir(parents=True)
    s = {"roi": "A", "seed": seed, "pose_noise_std": 0.05, "pose_drift_per_m": 0.01, "coverage_pct": 98.0,
         "time_s": 300.0, "distance_m": 140.0, "cot_explore": 2.5, "cot_renav": 2.4, "falls": 0,
         "renav_targets": 50, "renav_targets_reached": 50, "pose_error_mean_m": 0.5, "pose_yaw_error_mean_rad": 0.05,
         "pose_yaw_drift_rad_per_s": 0.0 if variant == "paper" else rate,
         "pose_registration_yaw": yaw_reg, **metrics}
    (d / "summary.json").write_text(json.dumps(s))


def test_arms_tables_paired_tests_and_figure(tmp_path, capsys):
    a, b, t = tmp_path / "a", tmp_path / "b", tmp_path / "t"
    for seed in (1, 2, 3):
        _episode(a, "posenoise", seed, falls=seed)
        _episode(a, "posenoise_registered", seed, pose_yaw_error_mean_rad=0.04)
        _episode(b, "posenoise_registered", seed, yaw_reg=True, pose_yaw_error_mean_rad=0.01 * seed,
                 renav_targets_reached=25)
        _episode(t, "paper", seed, pose_error_mean_m=None, pose_yaw_error_mean_rad=None)
    _episode(t, "paper", 9)  # no drifting run on seed 9: left out
    arms = heading_drift.main([str(a), str(b), str(t), "--out", str(tmp_path / "out")])
    assert {k: sorted(v) for k, v in arms.items()} == {"posed": [1, 2, 3], "shift": [1, 2, 3], "yaw": [1, 2, 3],
                                                        "truth": [1, 2, 3]}
    md = (tmp_path / "out" / "heading_drift.md").read_text()
    assert md.startswith("# Heading drift, RoI-A: 1 deg/min")
    assert "| registered (translation + yaw) | 3 | 98 +- 0 | 300 +- 0 | 2.5 +- 0 | 2.4 +- 0 | 0 +- 0 | 0.5 +- 0 |" in md
    assert "| ground-truth poses | 3 |" in md and "| 0 +- 0 | 0 +- 0 |" in md  # truth's errors read as 0
    assert "## registered (translation + yaw) (A) vs registered (translation) (B)" in md
    assert "| mapped heading error [deg] | 3 | 1.146 | 2.292 | -1.146" in md
    assert "| falls per episode | 3 | 0.000 | 2.000 | -2.000" in md  # yaw vs as posed
    assert (tmp_path / "out" / "heading_drift.png").stat().st_size > 10_000
    assert "wrote" in capsys.readouterr().out


def test_bad_input_names_the_problem(tmp_path, capsys):
    with pytest.raises(SystemExit):
        heading_drift.main([str(tmp_path / "nope"), "--out", str(tmp_path / "o")])
    assert "not a directory" in capsys.readouterr().err
    _episode(tmp_path / "x", "posenoise", 1)
    _episode(tmp_path / "y", "posenoise", 2, rate=2 * RATE)
    with pytest.raises(SystemExit):
        heading_drift.main([str(tmp_path / "x"), str(tmp_path / "y"), "--out", str(tmp_path / "o")])
    assert "several heading drifts" in capsys.readouterr().err
    _episode(tmp_path / "z", "posenoise", 1, rate=0.0)  # pose noise without a heading drift: no arm
    with pytest.raises(SystemExit):
        heading_drift.main([str(tmp_path / "z"), "--out", str(tmp_path / "o")])
    assert "no posenoise / posenoise_registered episodes with a heading drift" in capsys.readouterr().err
    _episode(tmp_path / "w", "posenoise", 1)
    with pytest.raises(SystemExit):
        heading_drift.main([str(tmp_path / "x"), str(tmp_path / "w"), "--out", str(tmp_path / "o")])
    assert "found twice" in capsys.readouterr().err


def test_heading_fix_episodes_are_arms_of_their_own(tmp_path, capsys):
    """Episodes run with an absolute heading fix (--heading-fix-period) form their own arm beside the same
    registration without it, paired by seed; two different fixes in one call are refused."""
    y, f = tmp_path / "y", tmp_path / "f"
    for seed in (1, 2, 3):
        _episode(y, "posenoise_registered", seed, yaw_reg=True, pose_yaw_error_mean_rad=0.5, falls=10 + seed)
        _episode(f, "posenoise_registered", seed, yaw_reg=True, pose_yaw_error_mean_rad=0.02, falls=seed % 2,
                 pose_heading_fix_period_s=10.0, pose_heading_fix_std_rad=math.radians(1.0))
    arms = heading_drift.main([str(y), str(f), "--out", str(tmp_path / "out")])
    assert {k: sorted(v) for k, v in arms.items()} == {"yaw": [1, 2, 3], "yaw_fix": [1, 2, 3]}
    md = (tmp_path / "out" / "heading_drift.md").read_text()
    assert md.startswith("# Heading drift, RoI-A: 1 deg/min") and "heading fixes every 10 s, 1 deg std" in md.splitlines()[0]
    assert "## registered (translation + yaw), heading fixes (A) vs registered (translation + yaw) (B)" in md
    assert "| falls per episode | 3 | 0.667 | 12.000 | -11.333" in md
    capsys.readouterr()
    g = tmp_path / "g"
    _episode(g, "posenoise_registered", 4, yaw_reg=True, pose_heading_fix_period_s=5.0,
             pose_heading_fix_std_rad=math.radians(1.0))
    with pytest.raises(SystemExit):
        heading_drift.main([str(f), str(g), "--out", str(tmp_path / "o")])
    assert "several fixes" in capsys.readouterr().err


def test_gyro_bias_episodes_are_an_arm_paired_with_the_yaw_fit_and_the_heading_fix(tmp_path):
    """Episodes run with --registration-gyro-bias form the arm `bias`, compared by seed with the yaw fit alone and
    with the yaw fit under heading fixes."""
    y, b, f = tmp_path / "y", tmp_path / "b", tmp_path / "f"
    for seed in (1, 2, 3):
        _episode(y, "posenoise_registered", seed, yaw_reg=True, pose_yaw_error_mean_rad=0.5, falls=10 + seed)
        _episode(b, "posenoise_registered", seed, yaw_reg=True, pose_registration_gyro_bias=True,
                 pose_yaw_error_mean_rad=0.03, falls=seed)
        _episode(f, "posenoise_registered", seed, yaw_reg=True, pose_yaw_error_mean_rad=0.02,
                 pose_heading_fix_period_s=10.0, pose_heading_fix_std_rad=math.radians(1.0))
    arms = heading_drift.main([str(y), str(b), str(f), "--out", str(tmp_path / "out")])
    assert {k: sorted(v) for k, v in arms.items()} == {"yaw": [1, 2, 3], "bias": [1, 2, 3], "yaw_fix": [1, 2, 3]}
    md = (tmp_path / "out" / "heading_drift.md").read_text()
    assert "## registered (translation + yaw), gyro bias estimated (A) vs registered (translation + yaw) (B)" in md
    assert "| falls per episode | 3 | 2.000 | 12.000 | -10.000" in md
    assert "## registered (translation + yaw), gyro bias estimated (A) vs registered (translation + yaw), heading " \
           "fixes (B)" in md
