"""eval.pose_sensitivity on hand-written episode summaries."""
import json

import pytest

from eval import pose_sensitivity


def _episode(root, variant, seed, noise=0.0, drift=0.0, **metrics):
    d = root / variant / "A" / f"seed{seed}"
    d.mkdir(parents=True)
    s = {"roi": "A", "seed": seed, "pose_noise_std": noise, "pose_drift_per_m": drift, "coverage_pct": 98.0,
         "time_s": 300.0, "distance_m": 140.0, "cot_explore": 2.5, "cot_renav": 2.4, "falls": 0, **metrics}
    (d / "summary.json").write_text(json.dumps(s))


def test_levels_tables_paired_tests_and_figure(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    for seed in (1, 2, 3):
        _episode(a, "paper", seed)  # summaries written before the pose-error key: ground truth reads as 0
        _episode(a, "posenoise", seed, 0.05, 0.01, falls=seed, pose_error_mean_m=1.0 + 0.1 * seed)
        _episode(a, "posenoise_registered", seed, 0.05, 0.01, falls=0, pose_error_mean_m=0.1)
        _episode(b, "posenoise", seed, 0.05, 0.02, pose_error_mean_m=2.0)
    _episode(a, "paper", 9)  # no noisy run on seed 9: left out of the ground-truth point
    groups = pose_sensitivity.main([str(a), str(b), "--out", str(tmp_path / "out")])
    assert set(groups[("paper", 0.0, 0.0)]) == {1, 2, 3}
    assert pose_sensitivity.levels(groups) == [(0.05, 0.01), (0.05, 0.02)]
    md = (tmp_path / "out" / "pose_sensitivity.md").read_text()
    assert "| posenoise | 0.05 | 0.01 | 3 | 98 +- 0 | 300 +- 0 | 140 +- 0 | 2.5 +- 0 | 2.4 +- 0 | 2 +- 1 | 1.2 +- 0.1 |" in md
    assert "| paper | 0 | 0 | 3 |" in md and md.count("| 0 +- 0 |") >= 2  # paper's falls and pose error
    assert "| falls | 3 | 0.000 | 2.000 | -2.000" in md  # registered minus as posed, paired over seeds 1-3
    assert "Only one of the two variants ran at this level" in md  # drift 0.02: as posed only
    assert (tmp_path / "out" / "pose_sensitivity.png").stat().st_size > 10_000
    assert "wrote" in capsys.readouterr().out


def test_bad_input_names_the_problem(tmp_path, capsys):
    with pytest.raises(SystemExit):
        pose_sensitivity.main([str(tmp_path / "nope"), "--out", str(tmp_path / "o")])
    assert "not a directory" in capsys.readouterr().err
    _episode(tmp_path / "s", "paper", 1)
    with pytest.raises(SystemExit):
        pose_sensitivity.main([str(tmp_path / "s"), "--out", str(tmp_path / "o")])
    assert "no posenoise / posenoise_registered episodes of RoI-A" in capsys.readouterr().err
    _episode(tmp_path / "s", "posenoise", 1, 0.05, 0.01)
    _episode(tmp_path / "t", "posenoise", 1, 0.05, 0.01)
    with pytest.raises(SystemExit):
        pose_sensitivity.main([str(tmp_path / "s"), str(tmp_path / "t"), "--out", str(tmp_path / "o")])
    assert "posenoise RoI-A seed 1 at pose noise 0.05 m / drift 0.01 found twice" in capsys.readouterr().err
