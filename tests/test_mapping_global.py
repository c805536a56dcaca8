"""Fusion and cost (eqs. 9-12) and the global multi-layer grid map (eqs. 13-15)."""

import math

import numpy as np
import pytest
from scipy.io import netcdf_file

from scout_env.mapping import (FusionConfig, GlobalGridMap, combined_traversability, cost_from_traversability,
                               grid_index, incremental_mean, local_to_global, pose_to_transform)

# --- eqs. 9-12 -------------------------------------------------------------------------------


def test_cost_boundary_values():
    c = cost_from_traversability(np.array([1.0, 0.0, np.nan, 0.5, 1 - 1 / 253 - 1e-9, 0.999]))
    assert c.dtype == np.uint8
    # T_c = 1 -> 0, T_c = 0 -> 252 (eq. 12 gives 253 there; capped to the valid 0..252), NaN -> 255
    assert c.tolist() == [0, 252, 255, 126, 1, 0]
    t = np.linspace(0, 1, 1001)[1:]
    np.testing.assert_array_equal(cost_from_traversability(t), np.floor(253 * (1 - t)).astype(np.uint8))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        cost_from_traversability(np.array([1.2]))
    with pytest.raises(ValueError, match="inf"):
        cost_from_traversability(np.array([np.inf]))


def test_fusion_formulas():
    cfg = FusionConfig(t_p0=0.6, beta_plus=0.5, beta_minus=2.0)
    t_g = np.array([0.7, 0.7, 0.7, 0.7, 0.2, 0.95, np.nan])
    t_p = np.array([0.6, np.nan, 0.8, 0.5, 0.0, 1.0, 0.9])
    t_c = combined_traversability(t_g, t_p, cfg)
    expect = [0.7,  # T_p = T_p0: T_c = T_g
              0.7,  # T_p missing: T_c = T_g
              0.7 + 0.5 * 0.2,  # reward (eq. 9)
              0.7 - 2.0 * 0.1,  # penalty (eq. 10)
              0.0,  # clipped below (0.2 - 1.2)
              1.0,  # clipped above (0.95 + 0.2)
              np.nan]  # unknown geometry stays unknown
    np.testing.assert_allclose(t_c, expect, rtol=1e-12, equal_nan=True)
    with pytest.raises(ValueError, match="same shape"):
        combined_traversability(np.zeros(3), np.zeros(2), cfg)
    with pytest.raises(ValueError, match="t_p"):
        combined_traversability(np.zeros(2), np.array([0.5, 1.5]), cfg)
    with pytest.raises(ValueError, match="t_p0"):
        FusionConfig(t_p0=1.5)


# --- eqs. 13-15 ------------------------------------------------------------------------------


def test_grid_index_eq14_and_transform_eq13():
    i, j = grid_index([0.0, 0.099, 0.1, -0.001, 2.55], [0.0, 0.0, 0.35, -0.2, -0.05], origin=(0.0, -0.1),
                      resolution=0.1)
    assert i.tolist() == [0, 0, 1, -1, 25]
    assert j.tolist() == [1, 1, 4, -1, 0]
    t = pose_to_transform(1.0, 2.0, math.pi / 2)
    np.testing.assert_allclose(local_to_global([[1.0, 0.0], [0.0, 2.0]], t), [[1.0, 3.0], [-1.0, 2.0]], atol=1e-12)
    t3 = np.eye(4)
    t3[:3, 3] = [1, 2, 3]
    np.testing.assert_allclose(local_to_global([[0.5, 0.5, 0.5]], t3), [[1.5, 2.5, 3.5]])
    with pytest.raises(ValueError, match="shape"):
        local_to_global([[1.0, 2.0, 3.0]], t)


def test_map_layout_rows_are_y():
    m = GlobalGridMap(extent=(-2.0, 3.0, 10.0, 12.0), resolution=0.1)
    assert m.shape == (20, 50) and m.origin == (-2.0, 10.0)
    m.update_layer("elevation", np.array([[-1.95, 11.55]]), [7.0])  # x -> col 0, y -> row 15
    assert m["elevation"][15, 0] == 7.0 and m.counts["elevation"][15, 0] == 1
    assert m.observed.sum() == 1 and m.observed[15, 0]
    xs, ys = m.cell_centers()
    assert xs[0] == pytest.approx(-1.95) and ys[15] == pytest.approx(11.55)
    assert all(a.dtype == np.float32 for a in m.layers.values())


def test_incremental_mean_equals_batch_mean_with_duplicates():
    rng = np.random.default_rng(0)
    m = GlobalGridMap(origin=(0.0, 0.0), shape=(6, 7), resolution=0.1)
    all_cells, all_vals = [], []
    for _ in range(5):
        cells = np.stack([rng.integers(0, 6, 200), rng.integers(0, 7, 200)], axis=1)
        vals = rng.normal(2.0, 1.0, 200)
        st = m.update_layer("slip", cells, vals)
        assert st.n_values == 200 and st.n_nonfinite == st.n_off_map == 0
        all_cells.append(cells)
        all_vals.append(vals)
    cells = np.concatenate(all_cells)
    vals = np.concatenate(all_vals)
    flat = cells[:, 0] * 7 + cells[:, 1]
    batch_mean = np.bincount(flat, vals, minlength=42) / np.bincount(flat, minlength=42)
    np.testing.assert_allclose(m["slip"].ravel(), batch_mean, rtol=1e-5)
    np.testing.assert_array_equal(m.counts["slip"].ravel(), np.bincount(flat, minlength=42))
    # eq. 15 one at a time agrees with the vectorised batch
    phi, n = np.nan, 0
    for v in vals[flat == 0]:
        phi, n = incremental_mean(phi, n, v), n + 1
    assert float(phi) == pytest.approx(batch_mean[0], rel=1e-12)


def test_update_drops_and_counts_bad_values():
    m = GlobalGridMap(origin=(0.0, 0.0), shape=(4, 4), resolution=0.5)
    xy = np.array([[0.1, 0.1], [np.nan, 0.2], [0.3, 0.3], [5.0, 0.1], [-0.01, 1.0], [1.9, 1.9]])
    st = m.update_layer("cot", xy, [1.0, 2.0, np.inf, 4.0, 5.0, 6.0])
    assert (st.n_values, st.n_nonfinite, st.n_off_map, st.n_cells) == (6, 2, 2, 2)
    assert np.isfinite(m["cot"]).sum() == 2 and m["cot"][3, 3] == 6.0
    with pytest.raises(KeyError, match="unknown layer"):
        m.update_layer("nope", xy, np.zeros(6))
    with pytest.raises(ValueError, match="values"):
        m.update_layer("cot", xy, np.zeros(5))


def test_update_distinct_cells_matches_update_layer():
    a = GlobalGridMap(origin=(0.0, 0.0), shape=(5, 5), resolution=0.1)
    b = GlobalGridMap(origin=(0.0, 0.0), shape=(5, 5), resolution=0.1)
    rows, cols = np.array([0, 1, 4, 7]), np.array([0, 3, 4, 1])  # last one off the map
    for k in range(3):
        vals = np.array([0.1, np.nan, 0.5, 0.9]) * (k + 1)
        st = a.update_distinct_cells(rows, cols, {"slip": vals, "cot": 2.0 + k})
        b.update_layer("slip", np.stack([rows, cols], 1), vals)
        b.update_layer("cot", np.stack([rows, cols], 1), np.full(4, 2.0 + k))
        assert (st["slip"].n_nonfinite, st["slip"].n_off_map, st["slip"].n_cells) == (1, 1, 2)
    for name in ("slip", "cot"):
        np.testing.assert_array_equal(a[name], b[name])
        np.testing.assert_array_equal(a.counts[name], b.counts[name])
    with pytest.raises(ValueError, match="distinct"):
        a.update_distinct_cells(np.array([1, 1]), np.array([2, 2]), {"slip": 0.0})


def test_merge_local_map():
    m = GlobalGridMap(origin=(-1.0, -1.0), shape=(20, 20), resolution=0.1)
    local = np.full((5, 5), np.nan)
    local[1:4, 1:4] = 2.0
    st = m.merge_local({"elevation": local}, local_origin=(0.5, 0.7), local_resolution=0.1)["elevation"]
    assert st.n_cells == 6 and st.n_off_map == 3 and st.n_nonfinite == 16  # rows 18-19 fit, row 20 is off
    assert m["elevation"][18, 16] == 2.0 and np.isnan(m["elevation"][17, 16])
    m.merge_local({"elevation": np.where(np.isfinite(local), 4.0, np.nan)}, (0.5, 0.7), 0.1)
    assert m["elevation"][18, 16] == 3.0 and m.counts["elevation"][18, 16] == 2
    with pytest.raises(ValueError, match="whole number"):
        m.merge_local({"elevation": local}, (0.55, 0.7), 0.1)
    with pytest.raises(ValueError, match="resolution"):
        m.merge_local({"elevation": local}, (0.5, 0.7), 0.2)


def test_refresh_derived_cost():
    m = GlobalGridMap(origin=(0.0, 0.0), shape=(1, 3), resolution=0.1)
    m.update_layer("traversability_geometric", np.array([[0, 0], [0, 1]]), [1.0, 0.5])
    m.update_layer("traversability_proprio", np.array([[0, 1]]), [0.75])
    m.refresh_derived(FusionConfig(t_p0=0.75))
    np.testing.assert_allclose(m["traversability_combined"], [[1.0, 0.5, np.nan]], equal_nan=True)
    np.testing.assert_allclose(m["cost_nav"], [[0.0, 126.0, np.nan]], equal_nan=True)
    assert m.cost_nav_uint8().tolist() == [[0, 126, 255]]


def test_fused_cost_kernel_matches_numpy():
    """The numba refresh of T_c / C_nav is eqs. 11-12's numpy arithmetic bit for bit, and leaves
    invalid inputs to the numpy path (which raises)."""
    from scout_env.mapping.fusion import fused_cost_kernel
    rng = np.random.default_rng(7)
    for cfg in (FusionConfig(), FusionConfig(t_p0=0.6, beta_plus=0.5, beta_minus=2.0), FusionConfig(t_p0=0.0)):
        t_g = rng.random((40, 30)).astype(np.float32)
        t_p = rng.random((40, 30)).astype(np.float32)
        t_g[rng.random(t_g.shape) < 0.2] = np.nan
        t_p[rng.random(t_p.shape) < 0.5] = np.nan
        t_g.flat[:6], t_p.flat[:6] = [0, 1, 0, 1, 0.5, 1e-30], [0, 1, 1, 0, cfg.t_p0, cfg.t_p0]
        t_c = combined_traversability(t_g.astype(np.float64), t_p.astype(np.float64), cfg)
        u8 = cost_from_traversability(t_c)
        out_c, out_cost, out_u8 = np.empty_like(t_g), np.empty_like(t_g), np.empty(t_g.shape, np.uint8)
        assert fused_cost_kernel(t_g, t_p, cfg.t_p0, cfg.beta_plus, cfg.beta_minus, out_c, out_cost, out_u8, True)
        assert out_c.tobytes() == t_c.astype(np.float32).tobytes()
        np.testing.assert_array_equal(out_u8, u8)
        assert out_cost.tobytes() == np.where(u8 == 255, np.float32(np.nan), u8.astype(np.float32)).tobytes()
    for bad in (1.5, -0.1, np.inf):
        t_p[3, 3] = bad
        assert not fused_cost_kernel(t_g, t_p, 0.75, 0.25, 1.0, out_c, out_cost, out_u8, False)
    m = GlobalGridMap(origin=(0.0, 0.0), shape=(1, 2), resolution=0.1)
    m.update_layer("traversability_geometric", np.array([[0, 0], [0, 1]]), [1.0, 0.5])
    m["traversability_proprio"][0, 0] = 2.0
    with pytest.raises(ValueError, match=r"t_p must lie in \[0, 1\]"):
        m.refresh_derived(FusionConfig())


def _filled_map():
    rng = np.random.default_rng(2)
    m = GlobalGridMap(origin=(-3.0, 4.0), shape=(8, 11), resolution=0.1)
    for name in m.layer_names:
        cells = np.stack([rng.integers(0, 8, 30), rng.integers(0, 11, 30)], axis=1)
        m.update_layer(name, cells, rng.random(30))
    return m


def test_save_load_roundtrip(tmp_path):
    m = _filled_map()
    path = m.save(tmp_path / "map.npz", roi_mask=np.ones(m.shape, dtype=bool))
    with np.load(path) as z:
        for name in ("elevation", "traversability_geometric", "traversability_proprio", "traversability_combined",
                     "cost_nav", "cot", "slip", "stability", "observed"):
            assert z[name].dtype == np.float32 and z[name].shape == m.shape
        assert float(z["resolution"]) == 0.1 and tuple(z["origin"]) == (-3.0, 4.0)
        assert z["roi_mask"].all()
    back = GlobalGridMap.load(path)
    assert back.origin == m.origin and back.shape == m.shape and back.resolution == m.resolution
    assert back.layer_names == m.layer_names
    for name in m.layer_names:
        np.testing.assert_array_equal(back[name], m[name])
        np.testing.assert_array_equal(back.counts[name], m.counts[name])
    np.testing.assert_array_equal(back.observed, m.observed)


def test_netcdf_readable_by_scipy(tmp_path):
    m = _filled_map()
    path = m.to_netcdf(tmp_path / "map.nc")
    with netcdf_file(path, "r", mmap=False) as f:
        assert f.Conventions == b"CF-1.8"
        x = f.variables["x"][:].copy()
        y = f.variables["y"][:].copy()
        np.testing.assert_allclose(x, -3.0 + 0.05 + 0.1 * np.arange(11))
        np.testing.assert_allclose(y, 4.0 + 0.05 + 0.1 * np.arange(8))
        assert f.variables["x"].units == b"m"
        for name in m.layer_names + ("observed",):
            v = f.variables[name]
            assert v.dimensions == ("y", "x")
            data = v[:].copy()
            fill = v._FillValue
            ref = m[name] if name != "observed" else m.observed.astype(np.float32)
            np.testing.assert_array_equal(np.isfinite(ref), data != fill)
            np.testing.assert_array_equal(data[data != fill], ref[np.isfinite(ref)])
        assert f.variables["elevation"].units == b"m"


def test_deferred_refresh_equals_refreshing_every_step():
    """refresh_derived_later (the proprioceptive path) gives the eager result at every read."""
    rng = np.random.default_rng(5)
    cfg = FusionConfig()
    eager, lazy = (GlobalGridMap(origin=(0.0, 0.0), shape=(20, 30), resolution=0.1) for _ in range(2))
    t_g = rng.random(600)
    for m in (eager, lazy):
        m.update_layer("traversability_geometric", np.argwhere(np.ones((20, 30), bool)), t_g)
        m.refresh_derived(cfg)
    for step in range(60):
        r0, c0 = rng.integers(0, 18), rng.integers(0, 28)
        rows, cols = np.array([r0, r0 + 1, r0]), np.array([c0, c0, c0 + 2])
        vals = {"traversability_proprio": rng.random(), "slip": rng.random()}
        win = (slice(r0, r0 + 2), slice(c0, c0 + 3))
        for m in (eager, lazy):
            m.update_distinct_cells(rows, cols, vals)
        eager.refresh_derived(cfg, win)
        lazy.refresh_derived_later(cfg, win)
        if step % 7 == 0:  # a costmap read in between
            np.testing.assert_array_equal(lazy.cost_nav_uint8(), eager.cost_nav_uint8())
    for name in eager.layer_names:
        np.testing.assert_array_equal(lazy[name], eager[name])
        np.testing.assert_array_equal(lazy.counts[name], eager.counts[name])


def test_uint8_costmap_follows_direct_writes():
    m = GlobalGridMap(origin=(0.0, 0.0), shape=(2, 3), resolution=0.1)
    assert (m.cost_nav_uint8() == 255).all()
    m.layers["cost_nav"][0, 0] = 17.0  # writes through the layers dict or [] must not leave a stale copy
    assert m.cost_nav_uint8()[0, 0] == 17
    m["cost_nav"][0, 1] = 3.0
    m.update_layer("cost_nav", np.array([[1, 2]]), [9.0])
    assert m.cost_nav_uint8().tolist() == [[17, 3, 255], [255, 255, 9]]
    out = m.cost_nav_uint8()
    out[:] = 0  # a copy
    assert m.cost_nav_uint8()[1, 0] == 255


def test_observed_is_a_read_only_view_kept_with_the_elevation_counts():
    m = GlobalGridMap(origin=(0.0, 0.0), shape=(4, 5), resolution=0.1)
    obs = m.observed
    assert not obs.any()
    with pytest.raises(ValueError):
        obs[0, 0] = True
    m.merge_local({"elevation": np.array([[1.0, np.nan], [2.0, 3.0]])}, (0.1, 0.1), 0.1)
    m.update_layer("elevation", np.array([[3, 4]]), [5.0])
    m.update_distinct_cells(np.array([0]), np.array([0]), {"elevation": 7.0})
    expect = m.counts["elevation"] > 0
    assert expect.sum() == 5
    np.testing.assert_array_equal(m.observed, expect)
    m.counts["elevation"][2, 0] = 1  # written through the counts dict
    assert m.observed[2, 0]


def test_update_cells_under_equals_distinct_cells_of_the_points():
    rng = np.random.default_rng(7)
    a, b = (GlobalGridMap(origin=(-1.0, 2.0), shape=(12, 15), resolution=0.1) for _ in range(2))
    for _ in range(50):
        xy = np.array([-1.0, 2.0]) + rng.uniform(-0.3, 1.7, size=(5, 2))
        xy[3] = xy[1]  # a repeated cell
        vals = {"slip": rng.random(), "cot": float("nan") if rng.random() < 0.2 else rng.random()}
        stats, win = a.update_cells_under(xy, vals)
        rows, cols = b.xy_to_cell(xy)
        cells = sorted(set(zip(rows.tolist(), cols.tolist())))
        ref = b.update_distinct_cells(np.array([c[0] for c in cells]), np.array([c[1] for c in cells]), vals)
        assert stats == ref
        r0, r1 = max(rows.min(), 0), min(rows.max() + 1, 12)
        c0, c1 = max(cols.min(), 0), min(cols.max() + 1, 15)
        assert win == ((slice(r0, r1), slice(c0, c1)) if r1 > r0 and c1 > c0 else None)
    for name in ("slip", "cot"):
        np.testing.assert_array_equal(a[name], b[name])
        np.testing.assert_array_equal(a.counts[name], b.counts[name])
    with pytest.raises(ValueError, match="non-finite"):
        a.update_cells_under(np.array([[np.nan, 0.0]]), {"slip": 1.0})
