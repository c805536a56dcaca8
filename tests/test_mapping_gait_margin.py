"""Eq. 7 normalised by the gait's flat-ground margin (scout_env.mapping.gait_margin, eval.gait_margin)."""
import dataclasses
import itertools
import json

import numpy as np
import pytest

from scout_env.mapping import GaitMarginReference, ProprioceptiveEstimator, ProprioConfig
from scout_env.mapping.gait_margin import table_path_for, trilinear
from scout_env.locomotion import spec
from test_mapping_proprio import _home_state, _sample

VX, VY, WZ = (-0.6, 0.0, 0.8), (0.0, 0.4), (0.0, 0.5, 1.0)


def _affine(vx, vy, wz):
    return 0.1 + 0.02 * vx - 0.05 * vy - 0.03 * wz + 0.01 * vx * wz


def _table(fn=_affine, **kw) -> GaitMarginReference:
    m = tuple(tuple(tuple(fn(a, b, c) for c in WZ) for b in VY) for a in VX)
    return GaitMarginReference(vx=VX, vy_abs=VY, wz_abs=WZ, margin=m, **kw)


def test_trilinear_reproduces_a_multilinear_function_and_clamps_at_the_edges():
    ref = _table()
    for vx, vy, wz in itertools.product((-0.6, -0.25, 0.0, 0.33, 0.8), (0.0, 0.1, 0.4), (0.0, 0.2, 0.7, 1.0)):
        assert ref((vx, vy, wz)) == pytest.approx(_affine(vx, vy, wz), abs=1e-12)
    # |vy| and |wz|: the sign of a lateral or turning command does not matter
    assert ref((0.3, -0.2, -0.6)) == pytest.approx(ref((0.3, 0.2, 0.6)), abs=1e-15)
    # beyond the grid the edge value holds (no extrapolation)
    assert ref((1.5, 0.0, 0.0)) == pytest.approx(_affine(0.8, 0.0, 0.0), abs=1e-12)
    grid = tuple(np.array(g) for g in (VX, VY, WZ))
    assert trilinear(np.asarray(ref.margin), grid, (-2.0, 9.0, 9.0)) == pytest.approx(_affine(-0.6, 0.4, 1.0))


def test_floor_bounds_the_reference_from_below():
    ref = _table(lambda a, b, c: 0.1 - 0.12 * c, floor_m=0.02)  # 0.1 m straight, -0.02 m at |wz| 1
    assert ref((0.0, 0.0, 0.0)) == pytest.approx(0.1)
    assert ref((0.0, 0.0, 1.0)) == 0.02
    assert ref((0.0, 0.0, 0.5)) == pytest.approx(0.04)


@pytest.mark.parametrize("kw, message", [
    (dict(vx=(0.0, 0.0, 0.8)), "vx=.*strictly increasing"),
    (dict(wz_abs=(-1.0, 0.5, 1.0)), "wz_abs=.*magnitudes must be >= 0"),
    (dict(vy_abs=(0.0, 0.2, 0.4)), r"shape \(3, 2, 3\).*needs \(3, 3, 3\)"),
    (dict(floor_m=0.0), "floor_m=0.0: must be > 0"),
])
def test_bad_tables_are_rejected_with_the_value(kw, message):
    base = dataclasses.asdict(_table())
    with pytest.raises(ValueError, match=message):
        GaitMarginReference(**(base | kw))


def test_nan_margin_and_bad_command_are_rejected():
    m = np.array(_table().margin)
    m[1, 0, 2] = np.nan
    with pytest.raises(ValueError, match="finite everywhere"):
        GaitMarginReference(vx=VX, vy_abs=VY, wz_abs=WZ, margin=tuple(map(tuple, map(lambda p: map(tuple, p), m))))
    with pytest.raises(ValueError, match="expected 3 finite values"):
        _table()((0.1, np.nan, 0.0))


def test_round_trip_and_missing_file(tmp_path):
    ref = _table(source="test")
    path = tmp_path / "go2_x_gait_margin.json"
    path.write_text(json.dumps(ref.to_dict()))
    back = GaitMarginReference.load(path)
    assert back == ref and back((0.2, 0.1, 0.3)) == ref((0.2, 0.1, 0.3))
    assert table_path_for(tmp_path / "go2_x.pt") == path
    with pytest.raises(FileNotFoundError, match="python -m eval.gait_margin"):
        GaitMarginReference.load(tmp_path / "nope.json")


def test_estimator_divides_the_margin_by_the_gait_reference():
    """Standing on the home pose (margin 0.142 m, half the 0.284 m foot width): the fixed 0.14 m reference gives
    gamma_bar 1; a gait reference of 0.284 m for this command gives 0.5, of 0.071 m clips at 1."""
    _, d, feet = _home_state()
    ref = _table(lambda a, b, c: 0.284 - 0.213 * c)  # 0.284 m at wz 0, 0.071 m at |wz| 1
    fixed = ProprioceptiveEstimator(ProprioConfig()).update(_sample(d, feet, [True] * 4))
    s = _sample(d, feet, [True] * 4)
    s.command = np.array([0.0, 0.0, 0.0])
    gait = ProprioceptiveEstimator(ProprioConfig(gait_margin=ref)).update(s)
    assert fixed.margin == pytest.approx(0.142, abs=1e-3) and fixed.gamma_bar == 1.0
    assert gait.margin == fixed.margin and gait.gamma_bar == pytest.approx(fixed.margin / 0.284, rel=1e-12)
    assert gait.t_p == pytest.approx(0.5 + 0.5 * gait.gamma_bar)
    s.command = np.array([0.0, 0.0, -1.0])
    assert ProprioceptiveEstimator(ProprioConfig(gait_margin=ref)).update(s).gamma_bar == 1.0
    with pytest.raises(ValueError, match="the sample has no command"):
        ProprioceptiveEstimator(ProprioConfig(gait_margin=ref)).update(_sample(d, feet, [True] * 4))
    with pytest.raises(ValueError, match="gait_margin must be None or a GaitMarginReference"):
        ProprioConfig(gait_margin={"vx": VX})


@pytest.mark.parametrize("gravity", ["moon", "earth"])
def test_shipped_tables_cover_the_command_ranges(gravity):
    from scout_env.locomotion.policy import POLICY_DIR, SHIPPED
    ref = GaitMarginReference.load(table_path_for(POLICY_DIR / SHIPPED[gravity]))
    lo, hi = spec.COMMAND_LOW.astype(float).round(6), spec.COMMAND_HIGH.astype(float).round(6)  # float32 limits
    assert ref.vx[0] <= lo[0] and ref.vx[-1] >= hi[0]
    assert ref.vy_abs[0] == 0.0 and ref.vy_abs[-1] >= hi[1] and ref.wz_abs[0] == 0.0 and ref.wz_abs[-1] >= hi[2]
    # standing still keeps about the home-pose half width; walking takes margin away
    assert 0.12 < ref((0.0, 0.0, 0.0)) < 0.16
    assert ref((0.6, 0.0, 0.0)) < ref((0.0, 0.0, 0.0))
    assert json.loads(ref.source)["gravity"] == gravity


def test_mission_config_loads_the_policy_table():
    from scout_env.mission import MissionConfig
    assert MissionConfig().explore_config().mapping.proprio.gait_margin is None
    e = MissionConfig(stability_reference="gait").explore_config()
    assert isinstance(e.mapping.proprio.gait_margin, GaitMarginReference)
    with pytest.raises(ValueError, match="stability_reference='legs'"):
        MissionConfig(stability_reference="legs")


def test_trilinear_matches_scipy():
    from scipy.interpolate import RegularGridInterpolator
    ref = _table(lambda a, b, c: np.sin(3 * a) + b * b - np.cos(2 * c))
    rgi = RegularGridInterpolator(ref._grid, ref._table)
    rng = np.random.default_rng(0)
    for p in rng.uniform((-0.6, 0.0, 0.0), (0.8, 0.4, 1.0), size=(50, 3)):
        assert trilinear(ref._table, ref._grid, p) == pytest.approx(float(rgi(p)[0]), abs=1e-12)
