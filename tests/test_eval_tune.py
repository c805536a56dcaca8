"""eval.tune_exploration: override parsing, the comparison table (pure), bad names fail before running."""
import argparse

import pytest

from eval.tune_exploration import main, mission_config, parse_overrides, table


def test_overrides_reach_the_configs():
    cfg, depth = mission_config("B", 3, {"lambda_i": 0.05, "explore": {"target_tolerance_m": 0.7},
                                         "depth": {"pattern": "grid"}})
    assert cfg.roi == "B" and cfg.seed == 3 and not cfg.renavigate
    assert cfg.explore.exploration.lambda_i == 0.05 and cfg.explore.target_tolerance_m == 0.7
    assert depth == {"pattern": "grid"}


def test_bad_overrides_name_the_value():
    with pytest.raises(argparse.ArgumentTypeError, match="not JSON"):
        parse_overrides("{lambda_i: 1}")
    with pytest.raises(argparse.ArgumentTypeError, match="JSON object"):
        parse_overrides("[1, 2]")
    with pytest.raises(TypeError, match="lambda_q"):
        main(["--rois", "A", "--variant", "x", '{"lambda_q": 1}'])
    with pytest.raises(ValueError, match="lambda_i"):
        mission_config("A", 1, {"lambda_i": -1.0})


def test_table_is_relative_to_the_first_variant():
    rows = [dict(variant=v, roi="B", seed=s, coverage_pct=c, time_s=t, distance_m=d, targets=10, stop_reason="")
            for v, s, c, t, d in (("base", 1, 98.0, 100.0, 50.0), ("base", 2, 99.0, 300.0, 150.0),
                                  ("new", 1, 98.5, 150.0, 100.0), ("new", 2, 97.5, 150.0, 100.0))]
    lines = table(rows).splitlines()
    assert lines[2] == "| base | B | 2 | 98.50 (98.00) | 200 | 100 | 10 | +0.0 % | +0.0 % |"
    assert lines[3] == "| new | B | 2 | 98.00 (97.50) | 150 | 100 | 10 | -25.0 % | +0.0 % |"
