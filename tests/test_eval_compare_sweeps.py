"""eval.compare_sweeps on hand-written episode summaries."""
import json

import pytest

from eval import compare_sweeps


def _episode(root, roi, seed, variant="paper", policy="go2_moon (it 697)", **metrics):
    d = root / variant / roi / f"seed{seed}"
    d.mkdir(parents=True)
    s = {"roi": roi, "seed": seed, "policy": policy, "coverage_pct": 98.5, "time_s": 300.0, "distance_m": 140.0,
         "targets": 60, "cot_explore": 2.5, "cot_renav": 2.3, "falls": 0, "renav_targets": 40,
         "renav_targets_reached": 40, "sim_s": 720.0, **metrics}
    (d / "summary.json").write_text(json.dumps(s))


def test_pairs_by_variant_roi_seed_with_paired_tests_and_fall_rates(tmp_path, capsys):
    base, cand = tmp_path / "run2", tmp_path / "cand"
    for seed in (1, 2, 3, 4):
        _episode(base, "A", seed, falls=2, cot_renav=2.3 + 0.01 * seed)
        _episode(cand, "A", seed, policy="go2_moon (it 1321)", falls=0, cot_renav=2.1 + 0.01 * seed,
                 renav_targets_reached=30)
    _episode(base, "C", 1, falls=1)
    _episode(cand, "C", 1, policy="go2_moon (it 1321)", falls=1)
    _episode(cand, "A", 9)  # the baseline never ran seed 9: left out
    arms = compare_sweeps.main([str(base), str(cand), "--labels", "run2", "r3", "--out", str(tmp_path / "out")])
    assert list(arms) == ["run2", "r3"] and len(arms["r3"]) == 6
    md = (tmp_path / "out" / "compare_sweeps.md").read_text()
    assert "5 episode(s) every arm ran" in md and "baseline **run2**" in md
    assert "| r3 |" in md and "go2_moon (it 1321)" in md
    assert "| r3 | A | 4 | 98.5 +- 0 |" in md and "| run2 | C | 1 |" in md
    # falls: 1 in 1 h (5 x 720 s) vs 9 in 1 h
    assert "Falls over the shared episodes' simulated time: 1 in 1.00 h (1.00 per hour) vs 9 in 1.00 h" in md
    assert "rate ratio 0.11" in md
    assert "| CoT re-navigating, RoI-A | 4 | 2.125 | 2.325 | -0.200" in md
    assert "| re-navigation goals reached, RoI-A | 4 | 0.750 | 1.000 | -0.250" in md
    assert "| falls per episode, all RoIs | 5 | 0.200 | 1.800 | -1.600" in md
    assert "## Falls per arm" in md and "| paper | A | 8 |" in md  # run2's falls on RoI-A, by eval.report
    assert (tmp_path / "out" / "compare_sweeps.png").stat().st_size > 10_000
    assert "wrote" in capsys.readouterr().out


def test_bad_input_names_the_problem(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    _episode(a, "A", 1)
    _episode(b, "B", 1)
    out = ["--out", str(tmp_path / "o")]
    for argv, words in (([str(a)], "at least two sweep folders (got 1)"),
                        ([str(a), str(tmp_path / "nope")], "not a directory"),
                        ([str(a), str(b), "--labels", "x"], "--labels gave 1 name(s) for 2 folder(s)"),
                        ([str(a), str(b), "--labels", "x", "x"], "repeat a name"),
                        ([str(a), str(b), "--alpha", "1.5"], "--alpha 1.5 must be in (0, 1)"),
                        ([str(a), str(b)], "no episode (variant, RoI, seed) is in every folder")):
        with pytest.raises(SystemExit):
            compare_sweeps.main(argv + out)
        assert words in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit):
        compare_sweeps.main([str(a), str(tmp_path / "empty")] + out)
    assert "no finished episode" in capsys.readouterr().err


def test_an_episode_twice_in_one_arm_is_an_error_naming_both():
    rows = [{"variant": "paper", "roi": "A", "seed": 1, "dir": "x/paper/A/seed1"},
            {"variant": "paper", "roi": "A", "seed": 1, "dir": "y/paper/A/seed1"}]
    with pytest.raises(ValueError, match="seed 1 found twice .*x/paper/A/seed1.*y/paper/A/seed1"):
        compare_sweeps.index_arm(rows, "run2")


def test_an_arm_can_be_an_earlier_reports_episodes_csv(tmp_path, capsys):
    from eval import report
    old, new = tmp_path / "old_sweep", tmp_path / "new"
    for seed in (1, 2, 3):
        _episode(old, "A", seed, falls=1, cot_explore=2.4)
        _episode(new, "A", seed, policy="go2_moon (it 2357)", cot_explore=2.1)
    rows = report.load_episodes(old)
    csv_path = tmp_path / "results" / "episodes.csv"
    csv_path.parent.mkdir()
    report._write_episodes_csv(csv_path, rows)
    report.write_fall_sites_csv(csv_path.parent / "fall_sites.csv", rows)
    arms = compare_sweeps.main([str(csv_path), str(new), "--labels", "report", "run4", "--out", str(tmp_path / "o")])
    assert len(arms["report"]) == 3
    md = (tmp_path / "o" / "compare_sweeps.md").read_text()
    assert f"| report | {csv_path} |" in md  # the file is named as the arm's source, not its old run folders
    assert "| CoT exploring, RoI-A | 3 | 2.100 | 2.400 | -0.300" in md
    assert "0 in 0.60 h (0.00 per hour) vs 3 in 0.60 h" in md
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(SystemExit):
        compare_sweeps.main([str(tmp_path / "notes.txt"), str(new), "--out", str(tmp_path / "o2")])
    assert "notes.txt: a file arm must be an eval.report episodes.csv" in capsys.readouterr().err
