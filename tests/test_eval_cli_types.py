"""eval.cli: the argparse types every eval command line uses, and their messages on bad input."""
import argparse

import pytest

from eval import bench_mission, cli, report, slope_envelope, tracking


@pytest.mark.parametrize("parse, text, value", [
    (cli.number(int, 0, True, "seed"), "0", 0),
    (cli.number(float, 0.0, False, "s", high=1.0), "1", 1.0),
    (cli.number(float, what="deg"), "-720", -720.0),
    (cli.turn_rate_cap, "OFF", None),
    (cli.turn_rate_cap, "1.0", 1.0),
])
def test_accepts_values_on_the_allowed_side_of_each_bound(parse, text, value):
    assert parse(text) == value


@pytest.mark.parametrize("parse, text, message", [
    (cli.number(int, 0, True, "seed"), "-1", "'-1' must be >= 0 (seed)"),
    (cli.number(int, 0, True, "seed"), "1.5", "'1.5' is not an int (seed)"),
    (cli.number(float, 0.0, False, "s"), "0", "'0' must be > 0.0 (s)"),
    (cli.number(float, 0.0, True, "s", high=1.0, high_inclusive=False), "1", "'1' must be < 1.0 (s)"),
    (cli.number(float, 0.0, True, "s", high=1.0), "1.01", "'1.01' must be <= 1.0 (s)"),
    (cli.number(float), "inf", "'inf' is not finite"),
    (cli.number(float), "nan", "'nan' is not finite"),
    (cli.turn_rate_cap, "0", "'0' must be 'off' or in (0, 1.0]"),
    (cli.command, "0.3,0", "expected three numbers"),
])
def test_rejects_and_names_the_value(parse, text, message):
    with pytest.raises(argparse.ArgumentTypeError) as e:
        parse(text)
    assert message in str(e.value)


@pytest.mark.parametrize("parse_args, argv, message", [
    (tracking.parse_args, ["--seed", "0", "--duration", "nan", "--json", "x"], "'nan' is not finite"),
    (tracking.parse_args, ["--seed", "0", "--duration", "10", "--json", "x", "--hold", "0"], "'0' must be >= 0.02"),
    (tracking.parse_args, ["--seed", "0", "--duration", "0.01", "--json", "x"], "'0.01' must be >= 0.02"),
    (tracking.parse_args, ["--seed", "-3", "--duration", "10", "--json", "x"], "'-3' must be >= 0 (terrain seed)"),
    (slope_envelope.parse_args, ["--json", "x", "--slopes", "60"], "'60' must be < 60.0 (plane slope, deg)"),
    (slope_envelope.parse_args, ["--json", "x", "--commands", "0,0,2"], "outside the policy's range"),
    (slope_envelope.parse_args, ["--json", "x", "--seconds", "-1"], "'-1' must be > 0.0"),
    (bench_mission.main, ["--repeats", "0"], "'0' must be >= 1 (runs per backend)"),
    (report.main, [".", "--alpha", "0"], "'0' must be > 0.0 (significance level)"),
])
def test_eval_command_lines_name_the_bad_value(parse_args, argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        parse_args(argv)
    assert e.value.code == 2 and message in capsys.readouterr().err


def test_slope_envelope_commands_parse_to_tuples():
    a = slope_envelope.parse_args(["--json", "x", "--commands", "0,0,0.5", "0.3,0,1"])
    assert a.commands == [(0.0, 0.0, 0.5), (0.3, 0.0, 1.0)]
    assert slope_envelope.parse_args(["--json", "x"]).commands == list(slope_envelope.DEFAULT_COMMANDS)
