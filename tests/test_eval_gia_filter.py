"""eval.gia_filter: the learned policy on a flat plane, raw vs low-passed CoM acceleration in eq. 7."""
import json

import pytest

from eval import gia_filter


@pytest.mark.parametrize("argv, message", [
    (["--slopes", "65"], "'65' must be < 60.0 (plane slope, deg)"),
    (["--taus", "-0.1"], "'-0.1' must be >= 0.0 (filter time constant, s)"),
    (["--taus", "nan"], "'nan' is not finite"),
    (["--headings", "up"], "'up' is not a float (heading, deg)"),
    (["--command", "2,0,0"], "outside the policy's range"),
    (["--seconds", "0.5"], "'0.5' must be > 1.0"),
])
def test_bad_arguments_name_the_value(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        gia_filter.parse_args(argv)
    assert e.value.code == 2 and message in capsys.readouterr().err


def test_low_pass_raises_the_flat_ground_margin(tmp_path, capsys):
    out = tmp_path / "g.json"
    rows = gia_filter.main(["--slopes", "0", "--headings", "0", "--taus", "0", "0.25", "--seconds", "4",
                            "--json", str(out)])
    (row,) = rows
    assert row["fell_at_s"] is None
    raw, filtered = row["gamma_bar"]["0.0"][0], row["gamma_bar"]["0.25"][0]
    # walking on flat ground the trot's sway and foot impacts tilt the raw GIA (lunar g is small); a quarter
    # second of low-pass moves the GIA point well inside the polygon (run 2: 0.63-0.66 in eval/NOTES.md; run 4,
    # whose gait sways more: 0.07 raw -> 0.32)
    assert raw < 0.45 and filtered > raw + 0.15
    assert json.loads(out.read_text())["rows"][0]["gamma_bar"]["0.25"][0] == filtered
    assert "| 0 | 0 |" in capsys.readouterr().out
