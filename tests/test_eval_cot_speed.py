"""eval.cot_speed: straight walks of the shipped policy, and the CLI's checks."""
import json

import pytest

from eval import cot_speed


def test_a_short_flat_walk_has_the_commanded_speed_and_a_finite_cot():
    from scout_env.locomotion.policy import load_policy
    from scout_env.scene import resolve_gravity

    cfg = cot_speed.CotSpeedConfig(speeds=(0.4,), slopes_deg=(0.0,), duration_s=6.0, warmup_s=2.0)
    walks = cot_speed.curve(load_policy(None, gravity="moon"), resolve_gravity("moon"), cfg, progress=False)
    assert len(walks) == 1  # flat ground is walked once, not up and down
    w = walks[0]
    assert w["fell"] is None and abs(w["speed_mean"] - 0.4) < 0.1
    assert w["distance_m"] == pytest.approx(w["speed_mean"] * 4.0, rel=0.15)
    assert 0.3 < w["cot"] < 5.0  # eq. 6 / (m g_moon); the model card's 0.5 m/s walk is 1.1


def test_slopes_are_walked_up_and_down_and_tabulated(tmp_path):
    out = tmp_path / "c.json"
    assert cot_speed.main(["--speeds", "0.3", "--slopes", "10", "--json", str(out), "--quiet"]) == 0
    walks = json.loads(out.read_text())["walks"]["shipped"]
    assert [(w["slope_deg"], w["direction"]) for w in walks] == [(10.0, "up"), (10.0, "down")]
    md = cot_speed.table({"a": walks})
    assert "| 10 deg up | 0.3 |" in md and "| 10 deg down | 0.3 |" in md


@pytest.mark.parametrize("argv, message", [
    (["--policies", "shipped", "shipped", "--labels", "x"], "--labels: 1 given for 2 --policies"),
    (["--policies", "no/such.pt"], "policy file 'no/such.pt' does not exist"),
    (["--speeds", "0"], "must be > 0.0"),
])
def test_cli_names_the_bad_value(argv, message, capsys, tmp_path):
    with pytest.raises(SystemExit):
        cot_speed.parse_args(argv + ["--json", str(tmp_path / "c.json")])
    assert message in capsys.readouterr().err


def test_cells_average_the_repeats_and_count_the_falls():
    walks = [{"slope_deg": 10.0, "direction": "up", "speed_cmd": 0.3, "repeat": r, "speed_mean": v, "cot": c,
              "fell": f} for r, (v, c, f) in enumerate([(0.3, 1.0, None), (0.4, 2.0, None), (0.1, None, "tilt"),
                                                         (0.5, 3.0, None)])]
    (c,) = cot_speed.cells(walks)
    assert (c["walks"], c["n"], c["fell"]) == (4, 3, 1)
    assert c["cot_mean"] == pytest.approx(2.0) and c["cot_std"] == pytest.approx(1.0)  # sample std of 1, 2, 3
    assert c["speed_mean"] == pytest.approx(0.4)
    assert "2.00 +- 1.00 (1 of 4 fell)" in cot_speed.table({"a": walks})


def test_repeats_start_from_other_gait_phases():
    from scout_env.locomotion.policy import load_policy
    from scout_env.scene import resolve_gravity

    cfg = cot_speed.CotSpeedConfig(speeds=(0.4,), slopes_deg=(0.0,), duration_s=4.0, warmup_s=1.0, repeats=2)
    w0, w1 = cot_speed.curve(load_policy(None, gravity="moon"), resolve_gravity("moon"), cfg, progress=False)
    assert (w0["repeat"], w1["repeat"]) == (0, 1)
    assert w0["energy_J"] != w1["energy_J"]  # deterministic physics: only the jittered start can differ
    assert abs(w0["cot"] - w1["cot"]) < 0.5 * w0["cot"]  # same command, same gait: not another regime
    with pytest.raises(ValueError, match="repeats=0"):
        cot_speed.CotSpeedConfig(repeats=0)
