"""eval.outputs.write_outputs on a synthetic MissionResult."""
import dataclasses
import json
import math

import numpy as np
import pytest

from eval.figures import map_extent, roi_rectangle, stage_boundaries
from eval.outputs import LAYER_NAMES, json_clean, write_outputs
from eval.report import load_trace
from test_eval_helpers import MissionConfig, make_result


def test_write_outputs_writes_every_file(tmp_path):
    r = make_result(MissionConfig(roi="A", seed=3))
    r.summary["cot_renav"] = float("nan")  # must become JSON null, not an invalid NaN token
    paths = write_outputs(r, tmp_path / "ep")
    for name in ("summary.json", "map.npz", "coverage.png", "layers.png", "cot.png", "trajectory.csv", "targets.csv"):
        f = tmp_path / "ep" / name
        assert f.is_file() and f.stat().st_size > 0, name
    assert set(p.name for p in paths.values()) >= {"summary.json", "map.npz", "layers.png"}
    for png in ("coverage.png", "layers.png", "cot.png"):
        assert (tmp_path / "ep" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    summary = json.loads((tmp_path / "ep" / "summary.json").read_text())  # strict JSON
    for key, value in r.summary.items():
        if key == "cot_renav":
            assert summary[key] is None
        else:
            assert summary[key] == value, key
    assert summary["config"]["seed"] == 3 and "missing_summary_keys" not in summary

    with np.load(tmp_path / "ep" / "map.npz") as z:
        for name in LAYER_NAMES:
            assert z[name].dtype == np.float32 and z[name].shape == r.roi_mask.shape, name
            np.testing.assert_array_equal(z[name], r.layers[name])
        assert z["roi_mask"].dtype == np.bool_ and z["roi_mask"].shape == r.roi_mask.shape
        np.testing.assert_array_equal(z["roi_mask"], r.roi_mask)
        assert float(z["resolution"]) == pytest.approx(0.1)
        assert z["origin"].shape == (2,) and tuple(z["origin"]) == pytest.approx(r.origin)

    tr = load_trace(tmp_path / "ep")
    for k in ("t", "x", "y", "stage", "coverage_pct", "cot_window", "speed"):
        np.testing.assert_allclose(tr[k], r.trace[k], rtol=1e-5, atol=1e-5)
    tg = np.loadtxt(tmp_path / "ep" / "targets.csv", delimiter=",", skiprows=1, ndmin=2)
    np.testing.assert_allclose(tg[:, 1:3], r.targets)
    np.testing.assert_allclose(tg[:, 3], r.target_times)


def test_registration_trace_csv_only_with_a_trace(tmp_path):
    from scout_env.mapping.wrappers import REGISTRATION_TRACE_COLUMNS
    r = make_result(MissionConfig(roi="A", seed=3))
    assert "registration_trace" not in write_outputs(r, tmp_path / "posed")
    assert not (tmp_path / "posed" / "registration_trace.csv").exists()
    rows = np.arange(3 * len(REGISTRATION_TRACE_COLUMNS), dtype=float).reshape(3, -1) * 0.1
    r = dataclasses.replace(r, registration_trace={k: rows[:, i] for i, k in enumerate(REGISTRATION_TRACE_COLUMNS)})
    path = write_outputs(r, tmp_path / "registered")["registration_trace"]
    assert path.read_text().splitlines()[0] == ",".join(REGISTRATION_TRACE_COLUMNS)
    np.testing.assert_allclose(np.loadtxt(path, delimiter=",", skiprows=1), rows, rtol=1e-6)


def test_write_outputs_rejects_bad_results(tmp_path):
    r = make_result()
    bad = dataclasses.replace(r, layers={k: v for k, v in r.layers.items() if k != "cost_nav"})
    with pytest.raises(ValueError, match="cost_nav"):
        write_outputs(bad, tmp_path / "a")
    bad = dataclasses.replace(r, layers={**r.layers, "slip": np.zeros((3, 3), np.float32)})
    with pytest.raises(ValueError, match="'slip' has shape"):
        write_outputs(bad, tmp_path / "b")
    bad = dataclasses.replace(r, trace={**r.trace, "speed": np.zeros(3)})
    with pytest.raises(ValueError, match="equal length"):
        write_outputs(bad, tmp_path / "c")
    assert not (tmp_path / "a" / "summary.json").exists()


def test_missing_summary_key_is_flagged_not_hidden(tmp_path):
    r = make_result()
    del r.summary["falls"]
    with pytest.warns(UserWarning, match="falls"):
        write_outputs(r, tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text())["missing_summary_keys"] == ["falls"]


def test_json_clean_and_geometry_helpers():
    assert json_clean({"a": np.float32(1.5), "b": np.int64(2), "c": math.inf, "d": (1, np.nan)}) == \
        {"a": 1.5, "b": 2, "c": None, "d": [1, None]}
    with pytest.raises(TypeError, match="not JSON"):
        json_clean({"x": object()})
    assert map_extent((20, 30), 0.1, (-1.0, 2.0)) == pytest.approx((-1.0, 2.0, 2.0, 4.0))  # x0, x1, y0, y1
    mask = np.zeros((20, 30), bool)
    mask[5:15, 10:20] = True
    assert roi_rectangle(mask, 0.1, (-1.0, 2.0)) == pytest.approx((0.0, 2.5, 1.0, 1.0))
    assert stage_boundaries(np.arange(6.0), np.array([0, 0, 1, 1, 2, 2])) == [(2.0, 1), (4.0, 2)]


def test_report_from_disk_flags_bad_traces(tmp_path):
    from eval.report import write_report

    for seed in (0, 1, 2):
        r = make_result(MissionConfig(roi="A", seed=seed))
        if seed == 2:  # e.g. a simulator clock reset mid-episode
            r.trace["t"] = r.trace["t"][::-1].copy()
        write_outputs(r, tmp_path / "paper" / "A" / f"seed{seed}")
    paths = write_report(tmp_path)
    md = paths["md"].read_text()
    assert "| paper | RoI-A | 3 |" in md
    assert "1 episode(s) left out of coverage_all.png" in md and "time runs backwards" in md


def test_report_tabulates_each_stage_by_commanded_motion(tmp_path):
    from eval.report import write_report

    for seed, turning in ((0, 30.0), (1, 50.0)):
        r = make_result(MissionConfig(roi="A", seed=seed))
        split = lambda walk_s, turn_s, cot: {"walking": {"time_s": walk_s, "energy_J": 1.0, "distance_m": 1.0},
                                             "turning": {"time_s": turn_s, "energy_J": 1.0, "distance_m": 0.0},
                                             "standing": {"time_s": 0.0, "energy_J": 0.0, "distance_m": 0.0},
                                             "cot_walking": cot}
        r.summary["motion_explore"] = split(r.summary["distance_m"] / 0.5, turning, 2.0)  # walked at 0.5 m/s
        r.summary["motion_renav"] = split(10.0, 2 * turning, 2.5)
        write_outputs(r, tmp_path / "paper" / "A" / f"seed{seed}")
    md = write_report(tmp_path)["md"].read_text()
    sec = md.split("## Where each stage's CoT comes from")[1].split("##")[0]
    explore = next(line for line in sec.splitlines() if "| explore |" in line).split(" | ")
    renav = next(line for line in sec.splitlines() if "| renav |" in line).split(" | ")
    assert explore[5] == "40" and explore[7] == "0.500" and explore[8] == "2.000"  # turning mean of 30 and 50 s
    assert renav[4] == "10" and renav[5] == "80" and renav[8] == "2.500"
    # summaries without the split (before session 36) say so rather than show zeros
    old = tmp_path / "old"
    write_outputs(make_result(MissionConfig(roi="A", seed=0)), old / "paper" / "A" / "seed0")
    assert "No episode has the split" in write_report(old)["md"].read_text()


def test_consistency_checks_catch_bookkeeping_errors(tmp_path):
    from eval.report import episode_checks, write_report

    good = make_result(MissionConfig(roi="A", seed=0))
    assert episode_checks(good.summary, good.trace) == []
    bad = make_result(MissionConfig(roi="A", seed=1))
    bad.summary["distance_m"] = 2.0 * bad.summary["time_s"]  # 2 m/s with a 0.6 m/s cap
    bad.summary["sim_s"] = 50.0                              # clock reset
    bad.summary["cot_renav"] = float("nan")
    cov = bad.trace["coverage_pct"]
    cov[len(cov) // 2:] = 1.0                                # map lost mid-run
    bad.summary["fall_sites"] = [{"stage": "approach"}]      # a fall not counted in summary["falls"] (0)
    bad.summary["renav_targets"], bad.summary["renav_targets_reached"] = 40, 12  # e.g. enclosed after goal 12
    msgs = " | ".join(episode_checks(bad.summary, bad.trace))
    for key in ("exceeds v_max", "clock reset", "no CoT", "coverage fell", "trace ends exploration at",
                "trace ends at t", "falls 0 but 1 fall site", "reached 12 of 40 goals"):
        assert key in msgs, key
    write_outputs(good, tmp_path / "paper" / "A" / "seed0")
    write_outputs(bad, tmp_path / "paper" / "A" / "seed1")
    assert json.loads((tmp_path / "paper" / "A" / "seed1" / "summary.json").read_text())["eval_checks"]
    md = write_report(tmp_path)["md"].read_text()
    assert "1 of 2 episode(s) failed consistency checks" in md and "paper/A/seed1: exploration mean speed" in md


def test_falls_table_and_csv_from_fall_sites(tmp_path):
    from eval.report import fall_site_rows, falls_md, write_fall_sites_csv
    site = lambda stage, turn, slope, reason="tilt": {"t": 1.0, "stage": stage, "reason": reason, "x": 0.0, "y": 0.0, "yaw": 0.0,
                                       "command": [0.0, 0.0, 1.0], "in_place_turn_share": turn, "mean_abs_wz": 1.0,
                                       "mean_vx": 0.0, "slope_deg": 20.0, "slope_body_max_deg": slope}
    rows = [{"variant": "paper", "roi": "A", "seed": 1, "falls": 2,
             "fall_sites": [site("explore", 0.8, 30.0), site("renav", 0.0, 40.0, None)]},
            {"variant": "paper", "roi": "A", "seed": 2, "falls": 0, "fall_sites": []},
            {"variant": "paper", "roi": "A", "seed": 3, "falls": 1}]  # written before fall sites existed
    assert len(fall_site_rows(rows)) == 2
    md = falls_md(rows)
    assert "| paper | A | 3 | 0 / 1 / 1 | not recorded 1, tilt 1 | 1 of 2 | 35 | 1 |" in md
    write_fall_sites_csv(tmp_path / "f.csv", rows)
    lines = (tmp_path / "f.csv").read_text().splitlines()
    assert len(lines) == 3 and lines[1].startswith("paper,A,1,1.0,explore,tilt") and "0 0 1" in lines[1]
    assert lines[2].startswith("paper,A,1,1.0,renav,,")  # no reason: written empty, read back as None


def test_variants_figure_leaves_a_gap_where_a_variant_did_not_run():
    from types import SimpleNamespace as NS

    from eval.figures import variants_figure
    stat = lambda mean, std: {m: NS(mean=mean, std=std) for m in ("coverage_pct", "cot_explore", "cot_renav")}
    agg = [{"variant": "paper", "roi": r, "n": 5, "stats": stat(98.0 + i, 0.1)} for i, r in enumerate("ABC")]
    agg.append({"variant": "earth", "roi": "A", "n": 5, "stats": stat(97.0, float("nan"))})
    fig = variants_figure(agg)
    for ax in fig.axes:
        bars = [p for p in ax.patches if p.get_height() != 0]
        assert len(ax.patches) == 4 == len(bars)  # 3 paper + 1 earth, no zero-height placeholders
        earth = [p for p in ax.patches if p.get_x() + p.get_width() / 2 < 0.5]
        assert sorted(p.get_height() for p in earth) == [97.0, 98.0]


def test_renav_trail_share_of_known_paths():
    from eval.report import _walked_samples, renav_trail_share

    pts, w = _walked_samples(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 0.3], [9.0, 9.0], [np.nan, 0.0]]))
    assert w.sum() == pytest.approx(1.3) and np.all(w <= 0.05 + 1e-12)  # standing, the 12 m jump and NaN left out
    np.testing.assert_allclose(pts[0], (0.025, 0.0))

    def line(x0, y0, x1, y1, n):  # 1 Hz-like samples along a straight walk
        return np.linspace((x0, y0), (x1, y1), n)

    def trace(explore, renav):
        xy = np.vstack([explore, renav])
        return {"x": xy[:, 0], "y": xy[:, 1], "stage": np.r_[np.ones(len(explore)), np.full(len(renav), 2.0)]}

    walked = line(0, 0, 10, 0, 21)
    assert renav_trail_share(trace(walked, line(0, 0.2, 10, 0.2, 21))) == 1.0  # 0.2 m beside it
    assert renav_trail_share(trace(walked, line(0, 0.5, 10, 0.5, 21))) == 0.0  # 0.5 m > 0.3 m
    # 5 m along the trail, then 5 m straight away from it: half by length, plus the first 0.3 m of the way out
    half = renav_trail_share(trace(walked, np.vstack([line(5, 0, 10, 0, 11), line(10, 0.5, 10, 5, 10)])))
    assert half == pytest.approx((5 + 0.3) / 10, abs=0.01)
    # standing on the trail for 40 samples adds no length; a stand-up jump back onto it is not path
    still = np.vstack([line(5, 0, 10, 0, 11), np.tile([[10.0, 0.0]], (40, 1)), line(10, 0.5, 10, 5, 10),
                       line(3, 0, 3.5, 0, 2)])
    assert renav_trail_share(trace(walked, still)) == pytest.approx((5 + 0.3 + 0.5) / 10.5, abs=0.01)
    assert math.isnan(renav_trail_share(trace(walked, np.zeros((0, 2)))))


def test_time_and_distance_to_a_coverage_level_on_a_known_trace():
    from eval.report import coverage_reached, paper_coverage_md

    # approach 0-10 s, then exploration at 0.5 m/s with coverage rising 0.6 % per s from 40 % to 94 %, then
    # re-navigation
    t = np.arange(0.0, 111.0)
    stage = np.where(t < 10, 0.0, np.where(t <= 100, 1.0, 2.0))
    cov = np.where(stage == 1, 40.0 + 0.6 * (t - 10), 0.0)
    trace = {"t": t, "stage": stage, "coverage_pct": cov, "speed": np.full(t.size, 0.5)}
    tt, d = coverage_reached(trace, 10.0, 69.9)                          # first sample >= 69.9 %: t = 60 s
    assert tt == pytest.approx(50.0) and d == pytest.approx(25.0)
    tt, d = coverage_reached(trace, 10.0, 69.9, stage_distance_m=90.0)  # the recorder's 90 m over the 45 m integral
    assert tt == pytest.approx(50.0) and d == pytest.approx(50.0)
    assert coverage_reached(trace, 10.0, 40.0) == (0.0, 0.0)            # at the stage's first sample
    assert all(math.isnan(v) for v in coverage_reached(trace, 10.0, 95.0))  # never reached
    rows = [{"variant": "paper", "roi": "B", "time_to_paper_coverage_s": 500.0 + k,
             "distance_to_paper_coverage_m": 250.0} for k in (0, 10)]
    rows.append({"variant": "paper", "roi": "B", "time_to_paper_coverage_s": math.nan,
                 "distance_to_paper_coverage_m": math.nan})
    md = paper_coverage_md(rows)
    assert "| RoI-B | 95.04 | 2 of 3 | 505 ± 7 (510) | 620 / 496 | 250 ± 0 (250) | 305 / 244 |" in md


def test_trail_figure_names_each_variants_share():
    from eval.figures import trail_figure

    x = np.r_[np.linspace(0, 10, 11), np.linspace(0, 10, 11)]
    walked = {"x": x, "y": np.r_[np.zeros(11), np.full(11, 0.1)], "stage": np.r_[np.ones(11), np.full(11, 2.0)]}
    away = {**walked, "y": np.r_[np.zeros(11), np.full(11, 2.0)]}
    fig = trail_figure({"on": walked, "off": away}, (-1.0, 11.0, -1.0, 3.0))
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any("on: 100 %" in t for t in texts) and any("off: 0 %" in t for t in texts)


def test_report_pools_an_earlier_episodes_csv(tmp_path):
    from eval.report import load_episodes, load_episodes_csv, write_report

    old, new = tmp_path / "old", tmp_path / "new"
    for seed in (1, 2):
        r = make_result(MissionConfig(roi="A", seed=seed))
        if seed == 2:
            r.summary["falls"] = 1
            r.summary.update(regolith_slip_on=0.0625, regolith_t_c_off=0.875)  # the sensing table's inputs
            r.summary["fall_sites"] = [{"t": 12.5, "stage": "explore", "reason": "off terrain", "x": 0.25, "y": -1.0, "yaw": 0.5,
                                        "command": [0.3, 0.0, -0.4], "in_place_turn_share": 0.0, "mean_abs_wz": 0.4,
                                        "mean_vx": 0.3, "slope_deg": 21.0, "slope_body_max_deg": 25.5}]
        write_outputs(r, old / "paper" / "A" / f"seed{seed}")
    write_report(old)
    earlier = load_episodes(old)
    back = load_episodes_csv(old / "episodes.csv")  # round trip: numbers and fall sites as the summaries held them
    assert len(back) == 2 and all(r["from_csv"] == str(old / "episodes.csv") for r in back)
    by_seed = {r["seed"]: r for r in back}
    for r in earlier:
        assert by_seed[r["seed"]]["cot_explore"] == r["cot_explore"] and by_seed[r["seed"]]["falls"] == r["falls"]
    assert by_seed[1]["fall_sites"] == [] and by_seed[2]["fall_sites"][0]["command"] == [0.3, 0.0, -0.4]
    assert by_seed[2]["fall_sites"][0]["slope_body_max_deg"] == 25.5
    assert by_seed[2]["fall_sites"][0]["reason"] == "off terrain"
    assert (by_seed[2]["regolith_slip_on"], by_seed[2]["regolith_t_c_off"]) == (0.0625, 0.875)
    assert by_seed[1]["regolith_slip_on"] is None  # no patches: written empty, read as missing
    sites_csv = old / "fall_sites.csv"  # a file written before fall records had a reason: None, not an error
    lines = sites_csv.read_text().splitlines()
    col = lines[0].split(",").index("reason")
    sites_csv.write_text("\n".join(",".join(c for i, c in enumerate(ln.split(",")) if i != col) for ln in lines) + "\n")
    assert load_episodes_csv(old / "episodes.csv")[1]["fall_sites"][0]["reason"] is None
    write_report(old)  # re-written with the column
    assert sites_csv.read_text().splitlines()[0].split(",")[col] == "reason"

    write_outputs(make_result(MissionConfig(roi="A", seed=3)), new / "paper" / "A" / "seed3")
    md = write_report(new, include=[old / "episodes.csv"])["md"].read_text()
    assert "| paper | RoI-A | 3 |" in md  # seeds 1, 2 from the csv + seed 3 from the folder
    assert "pooled: 2 episode(s)" in md and "2 episode(s) left out of coverage_all.png" in md
    assert "- 2 pooled from" in md and "seed1`" not in md  # one line for the file, not one per episode
    assert "| paper | A | 1 | 0 / 1 / 0 |" in md  # the csv's fall site counted by stage
    assert (new / "episodes.csv").read_text().count("\npaper,A,") == 3

    write_outputs(make_result(MissionConfig(roi="A", seed=2)), new / "paper" / "A" / "seed2")
    with pytest.raises(ValueError, match=r"\('paper', 'A', 2\) is both in"):
        write_report(new, include=[old / "episodes.csv"])
    md = write_report(new, include=[old / "episodes.csv"], replace_included=True)["md"].read_text()
    assert "| paper | RoI-A | 3 |" in md
    assert "1 of that file's episode(s) replaced by this folder's re-runs: paper/A/seed2" in md
    assert "| paper | A | 0 | 0 / 0 / 0 |" in md  # seed 2's fall came with the replaced csv row, not the re-run
    with pytest.raises(ValueError, match="is both in"):  # the same file twice: no re-run decides which
        write_report(new, include=[old / "episodes.csv", old / "episodes.csv"], replace_included=True)
    with pytest.raises(ValueError, match="not an episodes.csv"):
        (tmp_path / "x.csv").write_text("a,b\n1,2\n")
        load_episodes_csv(tmp_path / "x.csv")
