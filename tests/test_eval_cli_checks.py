"""Parse-time checks of the eval command lines (a user review): each bad input is a usage error naming the value,
before any mission, tracking run or report is started."""
import argparse
from pathlib import Path

import pytest

from eval import cli, compare_policies, explore, gia_filter, report, slope_envelope, sweep, tracking

FAKE = "test_eval_helpers:run_mission"


def _usage_error(fn, argv, capsys) -> str:
    with pytest.raises(SystemExit) as e:
        fn(argv)
    assert e.value.code == 2
    return capsys.readouterr().err


# ---------------------------------------------------------------- eval.cli.output_dir
def test_output_dir_rejects_empty_and_files(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("")
    for text, message in (("", "'' is not a folder name"), (str(afile), "is an existing file, not a folder"),
                          (str(afile / "sub"), "is an existing file, not a folder")):
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            cli.output_dir(text)
    assert cli.output_dir(str(tmp_path / "new" / "dir")) == tmp_path / "new" / "dir"
    assert cli.output_dir(str(tmp_path)) == tmp_path


# ---------------------------------------------------------------- eval.sweep
def test_sweep_repeated_rois_are_planned_once(tmp_path, capsys):
    res = sweep.main(["--rois", "A", "A", "--seeds", "2", "--out", str(tmp_path / "s"), "--list", "--runner", FAKE])
    listed = capsys.readouterr().out.splitlines()
    assert res["planned"] == 2 and listed == ["todo  paper/A/seed0", "todo  paper/A/seed1"]


@pytest.mark.parametrize("extra, message", [
    (["--pose-noise", "0.3"], "--pose-noise applies only to the posenoise variant"),
    (["--pose-noise", "0.3", "--pose-drift", "0.5"], "--pose-noise and --pose-drift apply only to the posenoise"),
    (["--pose-drift", "0", "--variants", "paper", "earth"], "add --variants posenoise (got paper earth)"),
])
def test_sweep_pose_noise_without_the_variant_is_an_error(tmp_path, capsys, extra, message):
    err = _usage_error(sweep.main, ["--out", str(tmp_path / "s"), "--list", "--runner", FAKE, *extra], capsys)
    assert message in err


def test_sweep_pose_noise_with_the_variant_is_used(tmp_path, capsys):
    argv = ["--out", str(tmp_path / "s"), "--list", "--runner", FAKE, "--rois", "A", "--seeds", "1"]
    assert sweep.main(argv + ["--variants", "posenoise", "--pose-noise", "0.3"])["planned"] == 1
    eps = sweep.plan_episodes(["A"], [0], ["posenoise"], {}, tmp_path, sweep.SweepConfig(pose_noise_std=0.3))
    assert eps[0].kwargs["pose_noise_std"] == 0.3
    assert sweep.main(argv)["planned"] == 1  # defaults (not given) never trip the check


@pytest.mark.parametrize("fn, argv", [
    (sweep.main, ["--list", "--runner", FAKE]),
    (compare_policies.main, ["--policies", "shipped", "--seeds", "1"]),
])
def test_out_that_is_a_file_or_empty_is_a_usage_error(tmp_path, capsys, fn, argv):
    afile = tmp_path / "afile"
    afile.write_text("")
    assert f"{str(afile)!r} is an existing file, not a folder" in _usage_error(fn, argv + ["--out", str(afile)], capsys)
    assert "'' is not a folder name" in _usage_error(fn, argv + ["--out", ""], capsys)


# ---------------------------------------------------------------- eval.report
def test_report_of_a_folder_without_episodes_is_an_error(tmp_path, capsys):
    err = _usage_error(report.main, [str(tmp_path)], capsys)
    assert repr(str(tmp_path)) in err and "ROOT/<variant>/<roi>/seed<k>/summary.json" in err
    (tmp_path / "summary.json").write_text("{}")  # an eval.explore output folder
    assert "one eval.explore episode, not a sweep" in _usage_error(report.main, [str(tmp_path)], capsys)


def test_report_of_included_or_failed_episodes_only_still_runs(tmp_path, capsys, monkeypatch):
    calls = []
    monkeypatch.setattr(report, "write_report", lambda root, **kw: calls.append(kw) or {"md": root / "results.md"})
    csv = tmp_path / "episodes.csv"
    csv.write_text("variant,roi,seed\n")
    empty = tmp_path / "empty"
    empty.mkdir()
    report.main([str(empty), "--include", str(csv)])  # pooling only earlier episodes is a legitimate report
    failed = tmp_path / "failed" / "paper" / "A" / "seed0"
    failed.mkdir(parents=True)
    (failed / "error.txt").write_text("RuntimeError: boom\n")
    report.main([str(tmp_path / "failed")])  # only failures: the report lists them
    assert len(calls) == 2 and calls[0]["include"] == [csv]


def test_report_replace_included_needs_include_and_alpha_has_help(tmp_path, capsys):
    ep = tmp_path / "paper" / "A" / "seed0"
    ep.mkdir(parents=True)
    (ep / "summary.json").write_text("{}")
    assert "--replace-included needs --include" in _usage_error(report.main, [str(tmp_path), "--replace-included"],
                                                                capsys)
    with pytest.raises(SystemExit):
        report.main(["--help"])
    assert "significance level of the statistics' tests" in capsys.readouterr().out


# ---------------------------------------------------------------- eval.compare_policies
def test_compare_policies_help_says_what_the_code_does():
    text = " ".join(compare_policies.build_parser().format_help().split())
    assert "the file names" not in text and "<parent folder>_<stem>" in text
    assert "a seed N or a range N-M (inclusive), e.g. 1001-1100" in text
    assert compare_policies.default_labels(["a/x.pt", "b/x.pt", "c/y.pt", None]) == ["a_x", "b_x", "y", "shipped"]


def test_compare_policies_negative_seed_says_seeds_are_non_negative():
    with pytest.raises(argparse.ArgumentTypeError, match=r"'-3' is not N or N-M: .* integers >= 0, e.g. 1001-1100"):
        compare_policies.seed_list("-3")


@pytest.mark.parametrize("seeds, warned", [("5", True), ("1-4", True), ("1-5", False)])
def test_compare_policies_warns_below_five_seeds(tmp_path, capsys, monkeypatch, seeds, warned):
    def stop(runs, workers, **kw):
        raise ValueError("stopped before running")  # main turns it into a usage error: nothing runs

    monkeypatch.setattr(compare_policies, "run_all", stop)
    err = _usage_error(compare_policies.main, ["--policies", "shipped", "--seeds", seeds, "--out",
                                               str(tmp_path / "o")], capsys)
    assert "stopped before running" in err
    assert ("statistics on n < 5 are not meaningful" in err) == warned


# ---------------------------------------------------------------- eval.slope_envelope, eval.tracking, eval.gia_filter
def test_slope_envelope_missing_policy_and_help(capsys):
    assert "'/nope.pt' does not exist" in _usage_error(slope_envelope.parse_args, ["--json", "x", "--policy", "/nope.pt"],
                                                       capsys)
    with pytest.raises(SystemExit):
        slope_envelope.parse_args(["--help"])
    text = capsys.readouterr().out
    assert "output file: falls / runs" in text and "TorchScript policy" in text


@pytest.mark.parametrize("parse_args, argv", [
    (tracking.parse_args, ["--seed", "0", "--duration", "10"]),
    (slope_envelope.parse_args, []),
    (gia_filter.parse_args, []),
])
def test_json_output_that_cannot_be_written_is_a_usage_error(tmp_path, capsys, parse_args, argv):
    afile = tmp_path / "afile"
    afile.write_text("")
    assert f"{str(tmp_path)!r} is a folder" in _usage_error(parse_args, argv + ["--json", str(tmp_path)], capsys)
    assert f"{str(afile)!r} is a file, not a folder" in _usage_error(parse_args, argv + ["--json",
                                                                                        str(afile / "x.json")], capsys)
    assert "'' is empty" in _usage_error(parse_args, argv + ["--json", ""], capsys)
    assert parse_args(argv + ["--json", str(tmp_path / "new" / "x.json")]).json == tmp_path / "new" / "x.json"


# ---------------------------------------------------------------- eval.explore
def test_explore_checks_out_and_the_gait_table_before_the_mission(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("")
    base = ["--roi", "A", "--seed", "0", "--runner", FAKE]
    assert "'' is not a folder name" in _usage_error(explore.main, base + ["--out", ""], capsys)
    assert "is an existing file, not a folder" in _usage_error(explore.main, base + ["--out", str(afile)], capsys)
    policy = tmp_path / "p.pt"  # no table beside it: refused before the (fake) mission starts
    policy.write_bytes((Path(__file__).parents[1] / "policies" / "go2_moon.pt").read_bytes())
    err = _usage_error(explore.main, base + ["--out", str(tmp_path / "o"), "--stability-ref", "gait",
                                             "--policy", str(policy)], capsys)
    assert "p_gait_margin.json not found" in err and not (tmp_path / "o").exists()
