"""eval.gait_margin: the calibration run of a policy's flat-ground margin per command."""
import json

import pytest

from eval import gait_margin
from scout_env.mapping import GaitMarginReference


def test_signed_variants_pool_both_signs():
    assert gait_margin.signed_variants(0.3, 0.0, 0.0) == [(0.3, 0.0, 0.0)]
    assert sorted(gait_margin.signed_variants(0.0, 0.2, 0.5)) == sorted(
        [(0.0, 0.2, 0.5), (0.0, 0.2, -0.5), (0.0, -0.2, 0.5), (0.0, -0.2, -0.5)])


@pytest.mark.parametrize("argv, message", [
    (["--vx", "0.3", "0.0"], "--vx 0.3 0.0: must be strictly increasing"),
    (["--vx", "1.0"], "'1.0' must be <= 0.8"),
    (["--wz", "-0.5"], "'-0.5' must be >= 0.0 (|wz| rad/s)"),
    (["--seconds", "1"], "'1' must be > 1.0"),
    ([], "go2_moon_gait_margin.json exists (the table --stability-ref gait reads for this policy); pass --force"),
])
def test_bad_arguments_name_the_value(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        gait_margin.parse_args(argv)
    assert e.value.code == 2 and message in capsys.readouterr().err


def test_standing_policy_keeps_the_home_pose_margin(tmp_path, capsys):
    out = tmp_path / "t.json"
    doc = gait_margin.main(["--vx", "0", "--vy", "0", "--wz", "0", "--seconds", "3", "--out", str(out), "--quiet"])
    ref = GaitMarginReference.load(out)
    # the shipped policy standing on flat ground: the GIA points straight down through the CoM, which sits
    # near the middle of the feet (0.284 m apart sideways), so the margin is about half of that
    assert 0.12 < ref((0.0, 0.0, 0.0)) < 0.16
    assert doc["points"][0]["samples"] == 100 and doc["points"][0]["falls"] == []
    assert json.loads(json.loads(out.read_text())["source"])["gravity"] == "moon"
    assert "written:" in capsys.readouterr().out
