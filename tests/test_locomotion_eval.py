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
    # "navigation": no sideways walking; walking at 0.25-0.6 m/s or turning in place at 0.3-1 rad/s, or zero
    cfg = TrackingConfig(command_set="navigation")
    rng = np.random.default_rng(0)
    c = np.array([random_commands(rng, cfg) for _ in range(4000)])
    assert np.all(c[:, 1] == 0.0)
    zero = np.all(c == 0.0, axis=1)
    turn = (c[:, 0] == 0.0) & ~zero
    walk = ~zero & ~turn
    assert np.all((c[walk, 0] >= 0.25) & (c[walk, 0] <= 0.6)) and np.all(np.abs(c[walk, 2]) <= 1.0)
    assert np.all((np.abs(c[turn, 2]) >= 0.3) & (np.abs(c[turn, 2]) <= 1.0))
    assert zero.mean() == pytest.approx(0.15, abs=0.02)
    assert turn.mean() == pytest.approx(0.85 * 0.15, abs=0.02)
    assert (c[turn, 2] > 0).mean() == pytest.approx(0.5, abs=0.08)
    with pytest.raises(ValueError, match="command_set"):
        TrackingConfig(command_set="sideways")
