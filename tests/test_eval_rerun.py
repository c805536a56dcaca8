"""eval.rerun: which episodes of a report a stand-up fix re-runs, planned as eval.sweep plans them."""
from eval import rerun, sweep

HEADER = "variant,roi,seed,falls,rescues,wall_s\n"


def test_only_episodes_with_a_fall_or_a_rescue_are_listed_longest_first(tmp_path, capsys):
    csv_path = tmp_path / "episodes.csv"
    csv_path.write_text(HEADER + "paper,A,1,0,0,40\npaper,C,2,3,0,120\nearth,A,3,0,1,45\nposenoise,A,4,1,0,50\n")
    res = rerun.main(["--episodes", str(csv_path), "--out", str(tmp_path / "fix"), "--list"])
    assert res["planned"] == 3
    assert capsys.readouterr().out.split() == ["paper/C/seed2", "posenoise/A/seed4", "earth/A/seed3"]


def test_the_re_runs_are_planned_with_the_sweeps_default_protocol(tmp_path, monkeypatch):
    import pytest
    ours = sweep.plan_episodes(["B"], [7], ["posenoise"], rerun.sweep_protocol()[0], tmp_path)[0]
    planned = {}
    real_plan = sweep.plan_episodes

    def capture(*args, **kwargs):  # eval.sweep.main's own plan for a command line without options
        planned["eps"] = real_plan(*args, **kwargs)
        raise SystemExit(0)

    monkeypatch.setattr(sweep, "plan_episodes", capture)
    with pytest.raises(SystemExit):
        sweep.main(["--rois", "B", "--seeds", "1", "--seed-start", "7", "--variants", "posenoise", "--out",
                    str(tmp_path), "--list"])
    assert planned["eps"][0].kwargs == ours.kwargs


def test_protocol_options_after_the_separator_plan_as_the_sweep_does(tmp_path, monkeypatch, capsys):
    import pytest
    csv_path = tmp_path / "episodes.csv"
    csv_path.write_text(HEADER + "regolith,A,5,1,0,40\n")
    options = ["--regolith-friction", "0.1", "--proprio-weights", "1", "0", "--t-p0", "0.95", "--beta-minus", "5"]
    planned = {}
    real_plan = sweep.plan_episodes

    def capture(*args, **kwargs):
        planned.setdefault("eps", []).extend(real_plan(*args, **kwargs))
        return planned["eps"][-1:]

    monkeypatch.setattr(sweep, "plan_episodes", capture)
    rerun.main(["--episodes", str(csv_path), "--out", str(tmp_path / "fix"), "--list", "--", *options])
    sweep.main(["--rois", "A", "--seeds", "1", "--seed-start", "5", "--variants", "regolith", "--out",
                str(tmp_path / "fix"), "--list", *options])
    ours, theirs = planned["eps"]
    assert ours.kwargs == theirs.kwargs and ours.kwargs["regolith"].friction == 0.1
    assert ours.kwargs["explore"].mapping.fusion.t_p0 == 0.95 and ours.kwargs["explore"].mapping.fusion.beta_minus == 5
    capsys.readouterr()
    for bad in (["--out", "elsewhere"], ["--work", "3"], ["--seeds=4"]):  # any spelling of a non-protocol setting
        with pytest.raises(SystemExit):
            rerun.main(["--episodes", str(csv_path), "--out", str(tmp_path / "fix"), "--", *bad])
        assert "only the sweep's protocol options" in capsys.readouterr().err, bad
    with pytest.raises(SystemExit):  # a limit of the patches: a usage error, no traceback
        rerun.main(["--episodes", str(csv_path), "--out", str(tmp_path / "fix"), "--", "--regolith-friction", "0.9"])
    assert "RegolithConfig.friction=0.9" in capsys.readouterr().err


def test_the_earth_policy_option_reaches_the_earth_re_runs(tmp_path, monkeypatch):
    csv_path = tmp_path / "episodes.csv"
    csv_path.write_text(HEADER + "earth,A,3,1,0,45\n")
    planned = []
    real_plan = sweep.plan_episodes
    monkeypatch.setattr(sweep, "plan_episodes", lambda *a, **k: planned.extend(real_plan(*a, **k)) or planned[-1:])
    rerun.main(["--episodes", str(csv_path), "--out", str(tmp_path / "fix"), "--list", "--",
                "--earth-policy", "policies/go2_earth.pt"])
    assert planned[0].kwargs["policy_path"] == "policies/go2_earth.pt" and planned[0].kwargs["gravity"] == "earth"
