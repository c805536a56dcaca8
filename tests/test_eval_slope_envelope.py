"""eval.slope_envelope: the inclined plane (analytic slope), command parsing, fall counting, CLI."""
import json

import numpy as np
import pytest

from eval import slope_envelope as se
from scout_env.locomotion.policy import StanceController


def test_inclined_plane_has_the_requested_slope():
    t = se.inclined_plane(25.0, size=6.0)
    x = np.array([-2.0, 0.0, 1.5])
    y = np.array([1.0, 0.0, -2.0])
    np.testing.assert_allclose(np.rad2deg(t.slope_at(x, y)), 25.0, atol=1e-3)
    np.testing.assert_allclose(t.height_at(x, y), se.PLANE_OFFSET_M + np.tan(np.deg2rad(25.0)) * x, atol=1e-5)
    assert float(t.heights.min()) > 0.0  # MuJoCo hfields start at 0
    with pytest.raises(ValueError, match="slope_deg=60"):
        se.inclined_plane(60.0)


def test_parse_command_names_the_bad_value():
    assert se.parse_command("0.3,0,-1") == (0.3, 0.0, -1.0)
    with pytest.raises(ValueError, match="'0.3,0'.*three numbers"):
        se.parse_command("0.3,0")
    with pytest.raises(ValueError, match="'a,b,c'"):
        se.parse_command("a,b,c")
    with pytest.raises(ValueError, match="'0,0,1.5'.*range"):
        se.parse_command("0,0,1.5")


class _Topple(StanceController):
    """Thighs at 2.5 rad, calves nearly straight (-0.8 rad): the trunk pitches over."""
    name = "topple"

    def compute(self, model, data, command):
        return np.array([0.0, 2.5, -0.8] * 4)


def test_run_cell_counts_falls_per_heading():
    stand = se.run_cell(StanceController(), 1.62, 10.0, (0.0, 0.0, 0.0), headings=2, seconds=1.5)
    assert stand["runs"] == 2 and stand["falls"] == 0 and stand["fall_times_s"] == []
    down = se.run_cell(_Topple(), 1.62, 10.0, (0.0, 0.0, 0.0), headings=2, seconds=2.0)
    assert down["falls"] == 2 and all(0 < t <= 2.0 for t in down["fall_times_s"])
    assert len(down["fall_reasons"]) == 2
    md = se.table([stand, dict(down, slope_deg=20.0)], [10.0, 20.0], [(0.0, 0.0, 0.0)])
    assert "| (0, 0, 0) | 0/2 (wz " in md and "| 2/2 (wz nan) |" in md  # fell before SETTLE_S
    assert abs(stand["achieved_mean"][0]) < 0.05  # the stance controller does not walk


def test_cli_writes_json_and_figure(tmp_path, capsys):
    out, fig = tmp_path / "env.json", tmp_path / "env.png"
    assert se.main(["--json", str(out), "--figure", str(fig), "--slopes", "10", "--commands", "0.3,0,0",
                    "--headings", "1", "--seconds", "0.5", "--quiet"]) == 0
    data = json.loads(out.read_text())
    assert data["cells"][0]["runs"] == 1 and data["cells"][0]["command"] == [0.3, 0.0, 0.0]
    assert fig.stat().st_size > 0
    assert "falls in 1 runs" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        se.main(["--json", str(out), "--headings", "0"])
