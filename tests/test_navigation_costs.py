"""Eq. (16) sweep: analytic cases, heap == buckets == A*, and independent references."""
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra as csgraph_dijkstra
from skimage.graph import MCP, MCP_Geometric

from scout_env.navigation import PathCost, cost_to_go, world_to_cell, cell_to_world, in_bounds

R = 0.1
NO_INFL = dict(inflation_radius_m=0.0, start_escape_radius_m=0.0, footprint_radius_m=0.0)  # the pure eq. 16 model


def octile(di, dj):
    a, b = np.abs(di), np.abs(dj)
    return (np.maximum(a, b) - np.minimum(a, b)) + np.sqrt(2) * np.minimum(a, b)


def test_grid_roundtrip_and_convention():
    origin = (-2.0, 3.0)
    ij = world_to_cell([[-2.0, 3.0], [-1.95, 3.25], [-2.0 + 0.1 * 7 + 0.01, 3.0 + 0.1 * 4 + 0.099]], origin, R)
    assert ij.tolist() == [[0, 0], [2, 0], [4, 7]]  # row = y index, col = x index
    xy = cell_to_world(np.array([[4, 7]]), origin, R)
    assert np.allclose(xy, [[-2.0 + 0.75, 3.45]])
    assert np.array_equal(world_to_cell(xy, origin, R), [[4, 7]])
    assert in_bounds(world_to_cell([-2.01, 3.0], origin, R), (10, 10)) == False  # noqa: E712
    with pytest.raises(ValueError, match="resolution"):
        world_to_cell([0, 0], origin, 0.0)


@pytest.mark.parametrize("method", ["buckets", "heap"])
@pytest.mark.parametrize("c0", [0, 40])
def test_uniform_grid_is_octile_distance(method, c0):
    pc = PathCost(lambda_d=1.0, lambda_c=0.002, **NO_INFL)
    cost = np.full((31, 41), c0, np.uint8)
    res = cost_to_go(cost, (12, 7), R, pc, method=method)
    ii, jj = np.mgrid[:31, :41]
    # straight steps cost r (lambda_d + lambda_c C / r), diagonals sqrt(2) times that
    expect = octile(ii - 12, jj - 7) * (R * 1.0 + 0.002 * c0)
    assert np.allclose(res.J, expect, rtol=0, atol=1e-12)
    assert res.J[12, 7] == 0.0


def test_literal_per_cell_mode_charges_cells_not_length():
    pc = PathCost(lambda_d=1.0, lambda_c=0.002, length_weighted=False, **NO_INFL)
    cost = np.full((21, 21), 100, np.uint8)
    J = cost_to_go(cost, (10, 10), R, pc).J
    ii, jj = np.mgrid[:21, :21]
    steps = np.maximum(np.abs(ii - 10), np.abs(jj - 10))  # fewest cells entered = Chebyshev
    assert np.allclose(J, octile(ii - 10, jj - 10) * R + steps * 0.002 * 100, atol=1e-12)


def test_wall_forces_detour_of_known_length():
    cost = np.zeros((21, 21), np.uint8)
    cost[0:18, 10] = 252  # lethal wall, gap in rows 18..20
    pc = PathCost(**NO_INFL)
    res = cost_to_go(cost, (10, 2), R, pc, goal_ij=(10, 18))
    assert res.J[10, 18] == pytest.approx(16 * np.sqrt(2) * R, abs=1e-12)  # via the gap cell (18, 10)
    path = res.path_cells((10, 18))
    assert path[0].tolist() == [10, 2] and path[-1].tolist() == [10, 18]
    assert not np.any(cost[path[:, 0], path[:, 1]] >= pc.lethal_cost)
    assert np.all(np.abs(np.diff(path, axis=0)).max(axis=1) == 1)  # 8-connected steps
    # without the gap the goal is unreachable
    cost[:, 10] = 252
    J = cost_to_go(cost, (10, 2), R, pc).J
    assert np.isinf(J[:, 11:]).all() and np.isfinite(J[:, :10]).all()
    with pytest.raises(ValueError, match="not reachable"):
        cost_to_go(cost, (10, 2), R, pc).path_cells((10, 18))


def test_unknown_handling_and_lethal_start():
    cost = np.zeros((5, 9), np.uint8)
    cost[:, 4] = 255  # a column of unknown
    cost[2, 0] = 252  # the robot stands on a lethal cell: it may still leave it
    blocked = cost_to_go(cost, (2, 0), R, PathCost(unknown_cost=None, **NO_INFL)).J
    assert blocked[2, 0] == 0.0 and np.isinf(blocked[:, 4:]).all() and np.isfinite(blocked[:, 1:4]).all()
    pc = PathCost(unknown_cost=150.0, **NO_INFL)
    J = cost_to_go(cost, (2, 0), R, pc).J
    assert J[2, 8] == pytest.approx(8 * R + 0.002 * 150.0, abs=1e-12)  # one unknown cell on the way
    # the observed mask marks unknown too, whatever the cost layer says
    obs = np.ones((5, 9), bool)
    obs[:, 6] = False
    J2 = cost_to_go(cost, (2, 0), R, PathCost(unknown_cost=None, **NO_INFL), observed=obs).J
    assert np.isinf(J2[:, 4:]).all()


def test_inflation_prices_cells_near_lethal():
    cost = np.zeros((21, 21), np.uint8)
    cost[10, 10] = 252
    pc = PathCost(inflation_radius_m=0.2, inflation_cost=189)
    J = cost_to_go(cost, (0, 10), R, pc).J
    # (8, 10) is 2 cells from the rock: inflated, entered straight from (7, 10)
    assert J[8, 10] - J[7, 10] == pytest.approx(R + 0.002 * 189, abs=1e-12)
    assert np.isinf(J[10, 10])


def _reference_graph(code_a, ld, length_weighted):
    """Explicit 8-connected graph with the documented step cost, for scipy's Dijkstra."""
    H, W = code_a.shape
    rows, cols, w = [], [], []
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di == 0 and dj == 0:
                continue
            L = np.sqrt(2) if di and dj else 1.0
            ii, jj = np.mgrid[max(0, -di):H - max(0, di), max(0, -dj):W - max(0, dj)]
            a = code_a[ii + di, jj + dj]
            ok = a >= 0
            rows.append((ii * W + jj)[ok])
            cols.append(((ii + di) * W + jj + dj)[ok])
            w.append((L * ld + (L if length_weighted else 1.0) * a)[ok])
    g = sp.csr_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(H * W, H * W))
    return g


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("length_weighted", [True, False])
def test_random_grids_match_scipy_dijkstra(seed, length_weighted):
    rng = np.random.default_rng(seed)
    cost = rng.integers(0, 253, (37, 29)).astype(np.uint8)
    cost[rng.random(cost.shape) < 0.1] = 255
    pc = PathCost(lambda_d=1.0, lambda_c=0.003, unknown_cost=120.0, length_weighted=length_weighted, **NO_INFL)
    start = (18, 3)
    a = np.where(cost == 255, 0.003 * 120.0, np.where(cost >= pc.lethal_cost, -1.0, 0.003 * cost.astype(float)))
    ref = csgraph_dijkstra(_reference_graph(a, R, length_weighted), indices=start[0] * 29 + start[1]).reshape(cost.shape)
    for method in ("buckets", "heap"):
        J = cost_to_go(cost, start, R, pc, method=method).J
        assert np.array_equal(np.isinf(J), np.isinf(ref))
        fin = np.isfinite(ref)
        assert np.allclose(J[fin], ref[fin], rtol=1e-12, atol=1e-12)
    # A* to one goal gives the same cost as the full sweep
    goal = tuple(np.argwhere(np.isfinite(ref))[-1])
    Ja = cost_to_go(cost, start, R, pc, goal_ij=goal, method="astar").J
    assert Ja[goal] == pytest.approx(ref[goal], rel=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_random_obstacles_match_mcp_geometric(seed):
    # MCP_Geometric prices a step len * (c_u + c_v) / 2: equivalent to ours on uniform
    # C_nav with lethal obstacles (c = lambda_d r + lambda_c C0 everywhere)
    rng = np.random.default_rng(seed)
    cost = np.full((60, 70), 30, np.uint8)
    cost[rng.random(cost.shape) < 0.25] = 252
    cost[5, 5] = 30
    pc = PathCost(**NO_INFL)
    J = cost_to_go(cost, (5, 5), R, pc).J
    c = np.where(cost >= pc.lethal_cost, np.inf, R * pc.lambda_d + pc.lambda_c * 30.0)
    ref, _ = MCP_Geometric(c, fully_connected=True).find_costs([(5, 5)])
    assert np.array_equal(np.isinf(J), np.isinf(ref))
    fin = np.isfinite(ref)
    assert np.allclose(J[fin], ref[fin], rtol=1e-9)


def test_random_costs_match_mcp_literal_mode():
    # skimage MCP sums the cost of every cell on the path (start included): our literal
    # per-cell mode with lambda_d = 0, plus the start cell's cost
    rng = np.random.default_rng(3)
    cost = rng.integers(0, 190, (50, 40)).astype(np.uint8)
    pc = PathCost(lambda_d=0.0, lambda_c=0.01, length_weighted=False, **NO_INFL)
    J = cost_to_go(cost, (20, 20), R, pc).J
    c = 0.01 * cost.astype(float)
    ref, _ = MCP(c, fully_connected=True).find_costs([(20, 20)])
    assert np.allclose(J, ref - c[20, 20], rtol=1e-9, atol=1e-12)


def test_bad_inputs_raise():
    cost = np.zeros((5, 5), np.uint8)
    with pytest.raises(ValueError, match="uint8"):
        cost_to_go(cost.astype(float), (0, 0), R)
    bad = cost.copy()
    bad[1, 1] = 253
    with pytest.raises(ValueError, match="253"):
        cost_to_go(bad, (0, 0), R)
    with pytest.raises(ValueError, match="outside"):
        cost_to_go(cost, (5, 0), R)
    with pytest.raises(ValueError, match="lambda_d"):
        PathCost(lambda_d=-1.0)
    with pytest.raises(ValueError, match="buckets"):
        cost_to_go(cost, (0, 0), R, PathCost(lambda_d=0.0), method="buckets")


def test_robot_standing_in_lethal_cells_can_walk_out():
    """A lethal trail mapped under the robot (e.g. a proprioceptive penalty) must not trap it."""
    from scout_env.navigation import PathCost, cost_to_go
    c = np.zeros((40, 40), np.uint8)
    c[18:23, :] = 252                       # a 0.5 m wide lethal band, robot in its middle
    J = cost_to_go(c, (20, 20), 0.1).J
    assert np.isfinite(J[5, 20]) and np.isfinite(J[35, 20])   # both sides reachable
    trapped = cost_to_go(c, (20, 20), 0.1, PathCost(start_escape_radius_m=0.0)).J
    assert not np.isfinite(trapped[5, 20])
    c[:, :] = 252                            # far lethal cells stay blocked
    assert not np.isfinite(cost_to_go(c, (20, 20), 0.1).J[20, 30])
    with pytest.raises(ValueError, match="start_escape_radius_m"):
        PathCost(start_escape_radius_m=-1.0)


def test_settle_stops_early_with_the_full_sweeps_costs_there():
    rng = np.random.default_rng(4)
    cost = rng.integers(0, 200, (40, 50)).astype(np.uint8)
    cost[rng.random((40, 50)) < 0.1] = 255
    pc = PathCost()
    full = cost_to_go(cost, (20, 25), R, pc)
    cells = np.array([[20, 28], [15, 22], [23, 30]])
    part = cost_to_go(cost, (20, 25), R, pc, settle=cells)
    np.testing.assert_array_equal(part.J[cells[:, 0], cells[:, 1]], full.J[cells[:, 0], cells[:, 1]])
    assert part.settled < full.settled
    reached = np.isfinite(part.J)
    np.testing.assert_array_equal(part.J[reached], full.J[reached])  # whatever was settled is final
    for c in cells:
        np.testing.assert_array_equal(part.path_cells(c), full.path_cells(c))
    with pytest.raises(ValueError, match="buckets"):
        cost_to_go(cost, (20, 25), R, pc, settle=cells, method="heap")


def test_footprint_prices_a_cell_at_the_dearest_known_cell_under_the_body():
    from scout_env.navigation.costs import padded_codes
    cost = np.full((21, 21), 20, np.uint8)
    cost[10, 10] = 120          # a poor cell
    cost[0, 0] = 255            # unknown stays unknown, and does not spread
    cost[20, 20] = 200          # lethal stays lethal, its surroundings are not raised above inflation_cost
    pc = PathCost(footprint_radius_m=0.3, inflation_radius_m=0.0)
    inner = padded_codes(cost, None, 0.1, pc)[1:-1, 1:-1]
    ii, jj = np.mgrid[:21, :21]
    d = np.hypot(ii - 10, jj - 10)
    assert (inner[d <= 3] == 120).all() and (inner[(d > 3.5) & (d < 8)] == 20).all()
    assert inner[0, 0] == 255 and inner[0, 1] == 20 and inner[20, 20] == 200
    assert inner[20, 18] == pc.inflation_cost  # within 0.3 m of the lethal cell: dearest passable
    np.testing.assert_array_equal(padded_codes(cost, None, 0.1, PathCost(inflation_radius_m=0.0, footprint_radius_m=0.0))[1:-1, 1:-1], cost)
    with pytest.raises(ValueError, match="footprint_radius_m must be finite and >= 0, got -1"):
        PathCost(footprint_radius_m=-1.0)


def test_padded_codes_match_a_plain_masked_reference_on_random_grids():
    """The array-maxima implementation against the plain rule, cell by cell: unobserved -> 255; known cells within
    the inflation radius of a known lethal cell raised to inflation_cost; known cells raised to the dearest known
    C_nav (capped at inflation_cost) within the footprint radius (no OpenCV, no helper of the module)."""
    import math
    from scout_env.navigation.costs import padded_codes

    def within(i, j, radius_m, shape):
        k = math.floor(radius_m / 0.1 + 1e-9)  # whole cells, as the module's disc
        return [(a, b) for a in range(i - k, i + k + 1) for b in range(j - k, j + k + 1)
                if 0 <= a < shape[0] and 0 <= b < shape[1] and (a - i) ** 2 + (b - j) ** 2 <= k * k]

    def reference(cost, observed, pc):
        known = np.ones(cost.shape, bool) if observed is None else observed.copy()
        known &= cost != 255
        ic, H, W = pc.inflation_cost, *cost.shape
        inflated = np.where(known, cost, 255).astype(np.uint8)
        for i in range(H):
            for j in range(W):
                if known[i, j] and cost[i, j] < ic and pc.inflation_radius_m >= 0.1 and any(
                        known[a, b] and cost[a, b] >= pc.lethal_cost for a, b in within(i, j, pc.inflation_radius_m, (H, W))):
                    inflated[i, j] = ic
        out = inflated.copy()
        for i in range(H):
            for j in range(W):
                if known[i, j] and inflated[i, j] < ic and pc.footprint_radius_m >= 0.1:
                    out[i, j] = max([inflated[i, j]] + [min(inflated[a, b], ic) for a, b in
                                                        within(i, j, pc.footprint_radius_m, (H, W)) if known[a, b]])
        return out

    rng = np.random.default_rng(0)
    for t in range(40):
        H, W = rng.integers(5, 30, 2)
        cost = rng.choice([0, 20, 120, 188, 189, 190, 252, 255], size=(H, W)).astype(np.uint8)
        observed = rng.random((H, W)) > 0.2 if t % 2 else None
        pc = PathCost(footprint_radius_m=float(rng.choice([0.0, 0.1, 0.35])),
                      inflation_radius_m=float(rng.choice([0.0, 0.25])))
        np.testing.assert_array_equal(padded_codes(cost, observed, 0.1, pc)[1:-1, 1:-1], reference(cost, observed, pc))
