"""eval.registration_trace on synthetic traces with known slopes."""
import json

import numpy as np
import pytest

from eval.outputs import write_registration_trace_csv, write_trajectory_csv
from eval.registration_trace import frame_stages, main, stage_stats
from scout_env.mapping.wrappers import REGISTRATION_TRACE_COLUMNS


def _trace(n=60, seed=0):
    rng = np.random.default_rng(seed)
    t = 0.2 * np.arange(1, n + 1)
    err = np.radians(rng.uniform(-3, 3, n))
    match = np.where(t < 6.0, -0.5 * err, np.radians(rng.normal(0.0, 1.0, n)))  # explore follows, renav scatters
    tr = {k: np.zeros(n) for k in REGISTRATION_TRACE_COLUMNS}
    tr.update(t=t, yaw_err_matched_rad=err, yaw_err_mapped_rad=err, yaw_match_rad=match, matched=np.ones(n),
              yaw_estimated=np.ones(n), pos_err_mapped_m=np.full(n, 0.1))
    tr["matched"][0] = 0  # one unmatched frame
    return tr


def test_frame_stages_take_the_last_row_at_or_before():
    np.testing.assert_array_equal(frame_stages([0.0, 0.5, 1.0, 2.5, 9.0], [0.0, 1.0, 2.0], [0, 1, 2]), [0, 0, 1, 2, 2])


def test_stage_stats_recover_a_known_slope_and_see_scatter():
    tr = _trace()
    st = stage_stats(tr, np.where(tr["t"] < 6.0, 1, 2))
    assert set(st) == {"explore", "renav"}
    ex, rn = st["explore"], st["renav"]
    assert ex["frames"] == 29 and ex["matched"] == 28 and ex["yaw_matched"] == 28
    assert ex["yaw_match_slope"] == pytest.approx(-0.5, abs=1e-9) and ex["yaw_match_scatter_deg"] < 1e-6
    assert abs(rn["yaw_match_slope"]) < 0.4 and rn["yaw_match_scatter_deg"] == pytest.approx(1.0, rel=0.35)
    assert ex["yaw_err_mapped_max_deg"] <= 3.0 and ex["pos_err_mapped_mean_m"] == pytest.approx(0.1)


def test_cli_reads_an_episode_folder_and_names_a_missing_trace(tmp_path, capsys):
    tr = _trace()
    ep = tmp_path / "seed1"
    ep.mkdir()
    write_registration_trace_csv(ep / "registration_trace.csv", tr)
    t = np.arange(0.0, 13.0, 1.0)
    write_trajectory_csv(ep / "trajectory.csv", dict(t=t, x=t * 0, y=t * 0, stage=np.where(t < 6, 1, 2),
                                                     coverage_pct=t, cot_window=t, speed=t))
    assert main([str(ep), "--json", str(tmp_path / "s.json")]) == 0
    out = json.loads((tmp_path / "s.json").read_text())[str(ep)]
    assert out["explore"]["yaw_match_slope"] == pytest.approx(-0.5, abs=1e-5)
    assert "| explore |" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main([str(tmp_path / "nothing")])
    assert "no registration trace" in capsys.readouterr().err


def test_rejected_yaw_matches_are_counted_and_an_older_trace_still_reads(tmp_path):
    from eval.registration_trace import load_registration_trace
    tr = _trace()
    tr["yaw_rejected_rad"][[3, 4, 40]] = [0.06, -0.07, 0.08]
    st = stage_stats(tr, np.where(tr["t"] < 6.0, 1, 2))
    assert (st["explore"]["yaw_rejected"], st["renav"]["yaw_rejected"]) == (2, 1)
    old = {k: v for k, v in tr.items() if k != "yaw_rejected_rad"}  # written before the column existed
    write_registration_trace_csv(tmp_path / "registration_trace.csv", old)
    back = load_registration_trace(tmp_path)
    assert np.isnan(back["yaw_rejected_rad"]).all() and len(back["t"]) == len(tr["t"])
    assert stage_stats(back, np.ones(len(tr["t"]), int))["explore"]["yaw_rejected"] is None
    write_registration_trace_csv(tmp_path / "registration_trace.csv", {k: old[k] for k in ("t", "matched")})
    with pytest.raises(ValueError, match="no column"):
        load_registration_trace(tmp_path)
