"""eval.tracking helpers: CoT (eq. 6) analytic case, obstacle terrains, stance baseline run."""
import numpy as np
import pytest

from eval.tracking import TrackingConfig, cost_of_transport, random_commands, rock_terrain, run_stand, slope_terrain
from scout_env.locomotion import spec
from scout_env.locomotion.policy import StanceController


def test_cost_of_transport_eq6():
    # 15 kg lifted against lunar g over 10 m with 243 J spent -> CoT = 243 / (15 * 1.62 * 10) = 1.0
    assert cost_of_transport(243.0, 15.0, 1.62, 10.0) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="distance"):
        cost_of_transport(1.0, 15.0, 1.62, 0.0)


def test_slope_and_rock_terrains():
    t = slope_terrain(20.0, size=10.0, resolution=0.05, start_x=1.0)
    x = np.array([0.0, 2.0, 4.0])
    h = t.height_at(x, np.zeros(3))
    np.testing.assert_allclose(h, [0.0, np.tan(np.deg2rad(20)), 3 * np.tan(np.deg2rad(20))], atol=1e-5)
    r = rock_terrain(0.15, 0.4, x=1.2, y=0.0, size=6.0)
    assert float(r.height_at(np.array([1.2]), np.array([0.0]))[0]) == pytest.approx(0.15, abs=1e-6)
    assert float(r.height_at(np.array([1.6]), np.array([0.0]))[0]) == pytest.approx(0.0)


def test_stance_controller_stands_still():
    out = run_stand(StanceController(), 1.62, TrackingConfig(stand_duration_s=2.0))
    assert not out["fallen"] and out["drift_m"] < 0.02


def test_tracking_summary_names_both_cots_and_survives_missing_values():
    from eval.tracking import summary_lines
    out = {"sim_s": 300, "mean_abs_err_v": 0.113, "steady_err_v": 0.071, "mean_abs_err_wz": 0.1,
           "steady_err_wz": None, "falls": 2, "cot": 2.897, "wall_s": 9.8,
           "straight_walk": {"speed_cmd": 0.5, "speed_mean": 0.52, "cot": 1.68, "falls": 0}}
    text = summary_lines(out, "t.json")
    assert "CoT over the run 2.90" in text and "CoT 1.68" in text and "steady n/a" in text
    del out["straight_walk"]  # --skip-cot
    assert "straight" not in summary_lines(out, "t.json")


def test_random_command_sets():
    # "full": the training box, drawn exactly as before the navigation set existed (same RNG stream)
    rng, ref = np.random.default_rng(7), np.random.default_rng(7)
    for _ in range(50):
        want = np.zeros(3) if ref.uniform() < 0.15 else ref.uniform(spec.COMMAND_LOW, spec.COMMAND_HIGH)
        np.testing.assert_array_equal(random_commands(rng, TrackingConfig()), want)
    # ... and what that stream is: 15 % zero, the rest uniform in the box (mean at its centre, std width / sqrt 12)
    c = np.array([random_commands(rng, TrackingConfig()) for _ in range(8000)])
    moving = ~np.all(c == 0.0, axis=1)
    lo, hi = spec.COMMAND_LOW.astype(float), spec.COMMAND_HIGH.astype(float)
    assert (1 - moving.mean()) == pytest.approx(0.15, abs=0.015)
    assert np.all((c[moving] >= lo) & (c[moving] <= hi))
    np.testing.assert_allclose(c[moving].mean(axis=0), (lo + hi) / 2, atol=0.03)
    np.testing.assert_allclose(c[moving].std(axis=0), (hi - lo) / np.sqrt(12), rtol=0.05)
    # "navigation": the RPP's own commands: no sideways walking, in-place turns at rotate_to_heading_wz, walking
    # arcs within the speed law (curvature regulation below regulated_min_radius caps |wz| at v_max / R_min
    # whenever the speed is above the regulated minimum), or zero
    from scout_env.navigation import NavigationConfig
    nav = NavigationConfig()
    cfg = TrackingConfig(command_set="navigation")
    rng = np.random.default_rng(0)
    c = np.array([random_commands(rng, cfg) for _ in range(4000)])
    assert np.all(c[:, 1] == 0.0)
    zero = np.all(c == 0.0, axis=1)
    turn = (c[:, 0] == 0.0) & ~zero
    walk = ~zero & ~turn
    assert np.all(np.abs(c[turn, 2]) == nav.rotate_to_heading_wz)
    assert np.all((c[walk, 0] > 0.0) & (c[walk, 0] <= nav.v_max + 1e-12)) and np.all(np.abs(c[walk, 2]) <= nav.wz_max)
    fast = walk & (c[:, 0] > nav.regulated_min_speed + 1e-9)
    assert fast.sum() > 1000 and np.abs(c[fast, 2]).max() <= nav.v_max / nav.regulated_min_radius + 1e-9
    assert np.abs(c[walk, 2]).max() > 0.9  # slow tight arcs still reach the wz limit
    assert zero.mean() == pytest.approx(0.15, abs=0.02)
    assert turn.mean() == pytest.approx(0.85 * 0.15, abs=0.02)
    assert (c[turn, 2] > 0).mean() == pytest.approx(0.5, abs=0.08)
    for bad in ({"command_set": "sideways"}, {"turn_in_place_prob": 1.5}, {"zero_prob": -0.1}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            TrackingConfig(**bad)


def test_body_probes_replay_reads_every_step_and_names_bad_input(tmp_path, capsys):
    import json
    from eval import body_probes
    out = body_probes.main(["--seeds", "1006", "--duration", "2", "--json", str(tmp_path / "p.json")])
    assert out["steps"] == 100 and out["seeds"] == [1006]  # one reading per 50 Hz step
    assert 0.1 < out["median_m"] < 0.3 and out["share_below"]["0.01"] <= out["share_below"]["0.03"]
    assert json.loads((tmp_path / "p.json").read_text())["steps"] == 100
    with pytest.raises(SystemExit):
        body_probes.parse_args(["--seeds", "-3", "--json", str(tmp_path / "q.json")])
    assert "'-3' must be >= 0" in capsys.readouterr().err


def test_clearance_watch_records_a_falls_clearance():
    from eval.body_probes import ClearanceWatch, summarise
    from eval.tracking import Rollout
    from scout_env.scene import build_model
    m = build_model(None, "moon")
    ro = Rollout(m, StanceController())
    w = ClearanceWatch()
    w(ro, None)
    ro.d.qpos[2] = 0.05  # the trunk's underside (0.057 under the base) below the plane
    w(ro, "body contact")
    s = summarise(w)
    assert s["steps"] == 2 and s["body_contact_falls"] == 1
    assert s["falls"][0]["clearance_m"] == pytest.approx(0.05 - 0.057, abs=1e-6)
    assert s["body_contact_max_clearance_m"] == s["falls"][0]["clearance_m"] and s["share_below"]["0"] == 0.5
