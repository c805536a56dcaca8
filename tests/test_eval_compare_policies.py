"""eval.compare_policies: seed parsing, labels, and an end-to-end comparison of a policy with itself."""
import argparse
import csv
import hashlib
import json
import shutil
from pathlib import Path

import pytest

from eval.compare_policies import default_labels, main, seed_list


def test_seed_list():
    assert seed_list("1001-1003,7") == [1001, 1002, 1003, 7]
    assert seed_list("5") == [5]
    for bad, why in (("5-3", "0 <= N <= M"), ("a", "not N or N-M"), ("1-3,2", "twice"), ("-2", "not N or N-M")):
        with pytest.raises(argparse.ArgumentTypeError, match=why):
            seed_list(bad)


def test_default_labels_unique_by_folder():
    assert default_labels([None, "runs/x/model.pt", "runs/y/model.pt", "p/go2.pt"]) == \
        ["shipped", "x_model", "y_model", "go2"]


@pytest.mark.slow
def test_policy_against_itself(tmp_path, capsys):
    out = tmp_path / "cmp"
    args = ["--policies", "shipped", "shipped", "--labels", "a", "b", "--seeds", "3-4", "--duration", "2",
            "--workers", "1", "--out", str(out)]
    res = main(args)
    # the same policy on the same seeds is deterministic: identical rows, no difference, nothing significant
    a, b = res["summaries"]
    assert a["n"] == b["n"] == 2 and a["falls"] == b["falls"]
    c = res["comparisons"]["b"]
    for m in ("mean_abs_err_v", "mean_abs_err_wz", "cot"):
        assert c[m].mean_diff == 0.0 and c[m].p_t == 1.0
    assert c["falls"].p == 1.0
    rows = list(csv.DictReader(open(out / "per_seed.csv")))
    assert [(r["policy"], r["seed"]) for r in rows] == [("a", "3"), ("a", "4"), ("b", "3"), ("b", "4")]
    assert rows[0]["mean_abs_err_v"] == rows[2]["mean_abs_err_v"]
    assert (out / "compare.png").stat().st_size > 0
    md = (out / "compare.md").read_text()
    assert "4 runs: 4 ran" in md and "b vs a" in md and "'full' commands" in md
    stored = json.loads((out / "a" / "s3.json").read_text())
    from scout_env.locomotion.policy import POLICY_DIR
    assert stored["settings"]["policy_sha256"] == hashlib.sha256((POLICY_DIR / "go2_moon.pt").read_bytes()).hexdigest()
    assert stored["settings"]["tracking"]["command_set"] == "full" and stored["settings"]["duration_s"] == 2.0
    assert (out / "fall_sites.csv").read_text().startswith("policy,seed,t,reason")
    # a second call reads the stored runs instead of walking again
    main(args)
    assert "4 runs: none ran, 4 read" in (out / "compare.md").read_text()
    # the same folder with other settings is refused before anything runs, naming what differs
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main([*args[:-6], "--duration", "3", "--workers", "1", "--out", str(out)])
    assert "other settings (duration_s differ)" in capsys.readouterr().err


@pytest.mark.slow
def test_rewritten_policy_file_is_not_reused(tmp_path, capsys):
    from scout_env.locomotion.policy import POLICY_DIR
    pol = tmp_path / "p.pt"
    shutil.copy(POLICY_DIR / "go2_moon.pt", pol)
    args = ["--policies", str(pol), "--seeds", "1", "--duration", "1", "--workers", "1", "--out", str(tmp_path / "c")]
    main(args)
    shutil.copy(POLICY_DIR / "ckpt" / "go2_moon_run3_it826.pt", pol)  # another policy under the same name
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(args)
    assert "policy_sha256 differ: another policy file" in capsys.readouterr().err


def test_bad_labels(tmp_path, capsys):
    for labels, why in ((["a"], "1 names for 2 policies"), (["a", "a"], "unique"), (["a", "x/y"], "folder name"),
                        (["a", "x|y"], "table cell")):
        with pytest.raises(SystemExit):
            main(["--policies", "shipped", "shipped", "--labels", *labels, "--seeds", "1", "--out", str(tmp_path)])
        assert why in capsys.readouterr().err


def test_failed_run_names_itself(tmp_path):
    from eval.compare_policies import Run, run_all
    pol = tmp_path / "broken.pt"
    pol.write_bytes(b"not a policy")
    bad = Run("broken", str(pol), "moon", 1, 1.0, 4.0, "full", str(tmp_path / "broken" / "s1.json"))
    with pytest.raises(RuntimeError, match=r"broken \(policy .*broken.pt\), seed 1: ValueError"):
        run_all([bad], workers=1, progress=False)
    assert not (tmp_path / "broken" / "s1.json").exists()


def test_default_label_clash_says_pass_labels(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["--policies", "shipped", "shipped", "--seeds", "1", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert "default labels" in err and "pass --labels" in err


def test_reuse_copies_a_stored_run_of_the_same_settings_under_the_new_label(tmp_path):
    from eval.compare_policies import Run, _settings, file_sha256, run_all
    pol = tmp_path / "p.pt"
    pol.write_bytes(b"policy bytes")  # never loaded: every run here is found stored
    old = Run("first", str(pol), "moon", 7, 300.0, 4.0, "navigation", str(tmp_path / "old" / "first" / "s7.json"))
    Path(old.out_json).parent.mkdir(parents=True)
    stored = {"label": "first", "settings": _settings(old, file_sha256(pol)), "falls": 2}
    Path(old.out_json).write_text(json.dumps(stored))
    (tmp_path / "old" / "first" / "s8.json").write_text("not json")  # unreadable files are skipped
    new = Run("again", str(pol), "moon", 7, 300.0, 4.0, "navigation", str(tmp_path / "new" / "again" / "s7.json"))
    results, ran = run_all([new], workers=1, progress=False, reuse=[tmp_path / "old"])
    assert ran == 0 and results[("again", 7)]["falls"] == 2 and results[("again", 7)]["label"] == "again"
    assert json.loads(Path(new.out_json).read_text())["settings"] == stored["settings"]  # copied in: resumable
    # other settings (here the command set) are not a match: that run would have to walk
    other = Run("full", str(pol), "moon", 7, 300.0, 4.0, "full", str(tmp_path / "new" / "full" / "s7.json"))
    with pytest.raises(RuntimeError, match=r"full \(policy .*p.pt\), seed 7"):
        run_all([other], workers=1, progress=False, reuse=[tmp_path / "old"])

