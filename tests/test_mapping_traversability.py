"""Geometric traversability (eqs. 2-4) against analytic surfaces."""

import math

import numpy as np
import pytest

from scout_env.mapping import (TraversabilityConfig, geometric_traversability, geometric_traversability_numpy,
                               inpaint_elevation, inpaint_harmonic, inpaint_harmonic_sor, inpaint_mask, mean_filter,
                               traversability_from_slope_roughness)

RES = 0.1


def _grid(n=40):
    y, x = np.mgrid[0:n, 0:n] * RES  # [row = y, col = x]
    return x, y


@pytest.mark.parametrize("deg", [10.0, 20.0, 30.0])
@pytest.mark.parametrize("azimuth", [0.0, 0.7, 2.0])
def test_tilted_plane_slope_and_zero_roughness(deg, azimuth):
    x, y = _grid()
    h = math.tan(math.radians(deg)) * (math.cos(azimuth) * x + math.sin(azimuth) * y) + 3.0
    out = geometric_traversability(h, RES)
    inner = (slice(2, -2), slice(2, -2))
    np.testing.assert_allclose(np.degrees(out["slope"][inner]), deg, atol=0.5)
    assert np.abs(out["roughness"][inner]).max() < 1e-9
    # the border keeps the right slope too (one-sided differences are exact on a plane)
    np.testing.assert_allclose(np.degrees(out["slope"]), deg, atol=0.5)
    s = math.radians(deg)
    np.testing.assert_allclose(out["traversability_geometric"][inner], math.exp(-(s / 0.5) ** 2), rtol=1e-6)
    n = out["normal"]
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(n[..., 2], math.cos(s), atol=1e-9)
    # the plane rises along (cos az, sin az): its upward normal leans the other way
    expect = np.broadcast_to(-math.sin(s) * np.array([math.cos(azimuth), math.sin(azimuth)]), n[inner][..., :2].shape)
    np.testing.assert_allclose(n[inner][..., :2], expect, atol=1e-9)


def test_flat_ground_is_fully_traversable():
    out = geometric_traversability(np.full((10, 12), 1.5), RES)
    assert np.all(out["traversability_geometric"] == 1.0)
    assert np.all(out["slope"] == 0.0) and np.all(out["roughness"] == 0.0)


def test_step_edge_roughness_only_next_to_edge():
    x, _ = _grid(20)
    step = 0.2
    h = np.where(x >= 1.0 - 1e-9, step, 0.0)  # edge between columns 9 and 10
    out = geometric_traversability(h, RES)  # 3 x 3 mean filter
    r = out["roughness"]
    # column 9: window holds columns 8, 9 (0) and 10 (step): mean step/3 -> r = step/3
    np.testing.assert_allclose(r[1:-1, 9], step / 3, rtol=1e-12)
    np.testing.assert_allclose(r[1:-1, 10], step / 3, rtol=1e-12)
    far = np.r_[0:8, 12:20]
    assert np.all(r[:, far] < 1e-12)
    # a 5 x 5 kernel widens the band by one cell on each side
    r5 = geometric_traversability(h, RES, config=TraversabilityConfig(smoothing_kernel=5))["roughness"]
    np.testing.assert_allclose(r5[2:-2, 8], step / 5, rtol=1e-12)
    np.testing.assert_allclose(r5[2:-2, 9], 2 * step / 5, rtol=1e-12)
    assert np.all(r5[:, np.r_[0:7, 13:20]] < 1e-12)


def test_tg_formula_boundary_values():
    assert traversability_from_slope_roughness(0.0, 0.0) == 1.0
    assert traversability_from_slope_roughness(0.5, 0.0) == pytest.approx(math.exp(-1))
    assert traversability_from_slope_roughness(0.0, 0.5) == pytest.approx(math.exp(-1))
    assert traversability_from_slope_roughness(0.5, 0.5) == pytest.approx(math.exp(-2))
    assert traversability_from_slope_roughness(0.3, 0.2, s0=0.6, r0=0.4) == pytest.approx(math.exp(-0.5))
    assert traversability_from_slope_roughness(math.pi / 2, 5.0) < 1e-4


def test_inpainting_fills_a_plane_hole_in_float():
    x, y = _grid(40)
    plane = 0.123456 * x - 0.0789 * y + 10.0  # high terrain: 8-bit or float32 would show here
    h = plane.copy()
    h[12:20, 15:23] = np.nan  # 8 x 8 hole: every cell within 0.5 m of an observed one
    out = geometric_traversability(h, RES)
    np.testing.assert_allclose(out["elevation_inpainted"], plane, rtol=0, atol=1e-9)
    assert out["elevation_inpainted"].dtype == np.float64
    assert np.abs(out["roughness"][2:-2, 2:-2]).max() < 1e-9
    np.testing.assert_allclose(out["slope"], math.atan(math.hypot(0.123456, 0.0789)), atol=1e-9)


def test_sor_harmonic_equals_sparse_direct_solve():
    rng = np.random.default_rng(7)
    x, y = _grid(60)
    h = np.sin(x) * np.cos(1.3 * y) + 0.1 * x
    h[rng.random(h.shape) < 0.2] = np.nan
    h[10:25, 30:52] = np.nan  # larger hole: its middle is > 5 cells from data and stays NaN
    fill = inpaint_mask(np.isfinite(h), 5.0)
    a = inpaint_harmonic(h, fill)
    b = inpaint_harmonic_sor(h, fill)
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-8, equal_nan=True)
    assert np.isnan(a[17, 41]) and np.isfinite(a[12, 33])


def test_ns_inpainting_is_float_safe():
    x, y = _grid(40)
    plane = 0.05 * x + 0.02 * y + 100.0
    h = plane.copy()
    h[18:21, 18:21] = np.nan
    cfg = TraversabilityConfig(inpaint_method="ns")
    got = inpaint_elevation(h, RES, cfg)
    err = np.abs(got - plane)[18:21, 18:21]
    assert np.isfinite(got).all()
    # Navier-Stokes is not exact on planes, but far from 8-bit steps (100 m / 255 = 0.4 m)
    assert err.max() < 0.01


def test_nan_beyond_inpaint_radius_stays_nan():
    h = np.full((30, 30), np.nan)
    h[:, :10] = 0.5  # observed strip on the left
    out = geometric_traversability(h, RES)  # radius 0.5 m = 5 cells
    filled = np.isfinite(out["elevation_inpainted"])
    assert filled[:, :15].all()  # columns 10..14 are 1..5 cells from the strip
    assert not filled[:, 15:].any()
    np.testing.assert_allclose(out["elevation_inpainted"][:, :15], 0.5, atol=1e-12)
    for key in ("slope", "roughness", "traversability_geometric"):
        assert np.isnan(out[key][:, 15:]).all()
        assert np.isfinite(out[key][:, :15]).all()
    none = geometric_traversability(np.full((8, 8), np.nan), RES)
    for key in ("slope", "roughness", "traversability_geometric", "elevation_inpainted"):
        assert np.isnan(none[key]).all()
    big = geometric_traversability(h, RES, config=TraversabilityConfig(max_inpaint_radius_m=10.0))
    assert np.isfinite(big["traversability_geometric"]).all()


def test_unknown_cell_between_known_ones_has_no_slope_without_inpainting():
    # the interior pass differences the four neighbours only: the unknown centre must still come out NaN
    h = np.zeros((7, 7))
    h[3, 3] = np.nan
    out = geometric_traversability(h, RES, config=TraversabilityConfig(max_inpaint_radius_m=0.0))
    for key in ("slope", "traversability_geometric"):
        assert np.isnan(out[key][3, 3])
        assert np.isfinite(np.delete(out[key].ravel(), 3 * 7 + 3)).all()
    assert np.isnan(out["normal"][3, 3]).all()


@pytest.mark.parametrize("shape", [(1, 1), (2, 5), (3, 3), (7, 9), (40, 33)])
@pytest.mark.parametrize("kernel", [1, 3, 5])
def test_mean_filter_is_mean_over_cut_valid_window(shape, kernel):
    rng = np.random.default_rng(shape[0] * 100 + kernel)
    h = rng.random(shape)
    for holes in (False, True):
        if holes:
            h[rng.random(shape) < 0.3] = np.nan
        got = mean_filter(h, kernel)
        r = kernel // 2
        for i in range(shape[0]):
            for j in range(shape[1]):
                win = h[max(i - r, 0):i + r + 1, max(j - r, 0):j + r + 1]
                expect = np.nanmean(win) if np.isfinite(h[i, j]) else np.nan
                np.testing.assert_allclose(got[i, j], expect, rtol=1e-12, equal_nan=True)


def test_numba_chain_matches_numpy_reference():
    rng = np.random.default_rng(5)
    h = rng.normal(0, 0.1, (50, 60)).cumsum(0).cumsum(1) * 0.05
    h[rng.random(h.shape) < 0.1] = np.nan
    h[30:, 40:] = np.nan
    a = geometric_traversability(h, RES)
    b = geometric_traversability_numpy(h, RES)
    for key in ("slope", "roughness", "traversability_geometric", "elevation_smoothed", "normal"):
        # the fills differ by the SOR stopping tolerance only (direct solve in the reference)
        np.testing.assert_allclose(a[key], b[key], rtol=1e-7, atol=1e-8, equal_nan=True)


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="inf"):
        geometric_traversability(np.array([[0.0, np.inf]]), RES)
    with pytest.raises(ValueError, match="float"):
        geometric_traversability(np.zeros((3, 3), dtype=np.int32), RES)
    with pytest.raises(ValueError, match="2-D"):
        geometric_traversability(np.zeros(5), RES)
    with pytest.raises(ValueError, match="resolution"):
        geometric_traversability(np.zeros((3, 3)), 0.0)
    with pytest.raises(ValueError, match="s0"):
        geometric_traversability(np.zeros((3, 3)), RES, s0=0.0)
    with pytest.raises(ValueError, match="smoothing_kernel"):
        TraversabilityConfig(smoothing_kernel=4)
