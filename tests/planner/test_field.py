import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from planner_helpers import box, brute_clearance

from sonarsift.fusion import GridSpec
from sonarsift.planner import FieldConfig, PotentialField


def test_single_obstacle_matches_closed_form():
    # One occupied cell: rho, U_rep, U_att all have closed forms at every centre.
    spec = GridSpec((0.0, 0.0), 0.1, (41, 41))
    m = np.zeros(spec.shape)
    m[20, 20] = 1.0
    cfg = FieldConfig(xi=2.0, eta=0.5, rho0=1.0, robot_radius=0.2)
    f = PotentialField(m, spec, cfg, goal=(0.5, 3.5))
    X, Y = spec.cell_centres()
    d = np.hypot(X - 2.05, Y - 2.05)
    rho = d - 0.05 - 0.2
    np.testing.assert_allclose(f.distance, rho, atol=1e-12)
    urep = np.where(rho <= 1.0, 0.5 * 0.5 * (1 / rho - 1.0) ** 2, 0.0)
    ok = rho > 0
    np.testing.assert_allclose(f.U_rep[ok], urep[ok], rtol=1e-12)
    assert np.all(np.isinf(f.U_rep[~ok]))
    np.testing.assert_allclose(f.U_att, 0.5 * 2.0 * ((X - 0.5) ** 2 + (Y - 3.5) ** 2))
    assert np.all(np.isinf(f.U[~f.free]))
    np.testing.assert_allclose(f.U[f.free], (f.U_att + f.U_rep)[f.free])


@settings(max_examples=60, deadline=None)
@given(rho0=st.floats(0.2, 3.0), eta=st.floats(0.01, 10.0), eps=st.floats(1e-9, 1e-4))
def test_urep_zero_beyond_rho0_and_continuous(rho0, eta, eps):
    spec = GridSpec((0.0, 0.0), 0.1, (3, 3))
    f = PotentialField(np.zeros(spec.shape), spec, FieldConfig(eta=eta, rho0=rho0))
    beyond = f._urep_of_rho(np.array([rho0 + eps, rho0 + 1.0, 1e6]))
    assert np.all(beyond == 0.0)
    at = f._urep_of_rho(np.array([rho0, rho0 - eps]))
    assert at[0] == 0.0
    # 0.5 η (1/ρ − 1/ρ0)² ≈ 0.5 η (ε/ρ0²)² just inside: continuous at ρ0.
    assert at[1] == pytest.approx(0.5 * eta * (1 / (rho0 - eps) - 1 / rho0) ** 2, rel=1e-6)
    assert at[1] < 0.5 * eta * (2 * eps / rho0**2) ** 2 + 1e-300


def test_gradient_matches_finite_differences():
    spec = GridSpec((0.0, 0.0), 0.05, (120, 120))
    m = box(np.zeros(spec.shape), spec, 2.5, 2.0, 3.5, 3.0)
    cfg = FieldConfig(xi=1.5, eta=2.0, rho0=1.2, robot_radius=0.25)
    f = PotentialField(m, spec, cfg, goal=(5.0, 4.5))
    gx, gy = f.gradient()
    X, Y = spec.cell_centres()
    rng = np.random.default_rng(1)
    rho = f.distance
    cand = np.argwhere((rho > 0.1) & (np.abs(rho - cfg.rho0) > 0.05))
    sel = cand[rng.choice(len(cand), 300, replace=False)]
    h = 1e-5
    for r, c in sel:
        x, y = X[r, c], Y[r, c]
        dx = (f.potential(x + h, y) - f.potential(x - h, y)) / (2 * h)
        dy = (f.potential(x, y + h) - f.potential(x, y - h)) / (2 * h)
        scale = 1.0 + abs(gx[r, c]) + abs(gy[r, c])
        assert abs(dx - gx[r, c]) < 1e-4 * scale, (r, c)
        assert abs(dy - gy[r, c]) < 1e-4 * scale, (r, c)
    # The grid U's central differences agree too, to O(res²) where U is smooth.
    with np.errstate(invalid="ignore"):  # inf − inf inside the forbidden zone
        ngy, ngx = np.gradient(f.U, spec.resolution)
    inner = (rho > 0.5) & (rho < cfg.rho0 - 0.2)
    scale = 1.0 + np.hypot(gx, gy)
    assert np.max(np.abs(ngx - gx)[inner] / scale[inner]) < 0.05
    assert np.max(np.abs(ngy - gy)[inner] / scale[inner]) < 0.05
    # Force is minus the gradient at cell centres (bilinear interpolation is exact there).
    fx, fy = f.force(X[sel[:, 0], sel[:, 1]], Y[sel[:, 0], sel[:, 1]])
    np.testing.assert_allclose(fx, -gx[sel[:, 0], sel[:, 1]], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fy, -gy[sel[:, 0], sel[:, 1]], rtol=1e-9, atol=1e-9)


def test_force_open_map_is_pure_attraction():
    spec = GridSpec((-1.0, -2.0), 0.1, (30, 40))
    f = PotentialField(np.zeros(spec.shape), spec, FieldConfig(xi=3.0), goal=(1.0, 0.5))
    x = np.array([-0.93, 0.0, 2.5, 2.97])
    y = np.array([-1.96, 0.3, 0.99, 0.9])
    fx, fy = f.force(x, y)
    np.testing.assert_allclose(fx, -3.0 * (x - 1.0))
    np.testing.assert_allclose(fy, -3.0 * (y - 0.5))
    assert np.all(np.isinf(f.distance))
    assert f.free.all()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_rho_at_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    spec = GridSpec((0.3, -0.2), 0.1, (25, 30))
    occ = rng.random(spec.shape) < 0.04
    occ[12, 15] = True
    f = PotentialField(occ, spec, FieldConfig(robot_radius=0.15))
    xmin, xmax, ymin, ymax = spec.extent
    pts = np.column_stack([rng.uniform(xmin, xmax, 200), rng.uniform(ymin, ymax, 200)])
    want = brute_clearance(pts, occ, spec) - 0.15
    r, c = spec.world_to_cell(pts[:, 0], pts[:, 1])
    got = f.rho_at(pts[:, 0], pts[:, 1])
    outside = ~occ[r, c]
    np.testing.assert_allclose(got[outside], want[outside], atol=1e-9)
    assert np.all(got[~outside] < 0)


def test_obstacles_and_unknown_modes():
    spec = GridSpec((0.0, 0.0), 0.1, (1, 5))
    m = np.array([[0.1, 0.5, 0.51, 0.65, 0.9]])
    f = PotentialField(m, spec, FieldConfig(unknown="free", unknown_band=0.02))
    np.testing.assert_array_equal(f.obstacles[0], [False, False, False, True, True])
    np.testing.assert_array_equal(f.unknown[0], [False, True, True, False, False])
    g = PotentialField(m, spec, FieldConfig(unknown="obstacle", unknown_band=0.02))
    np.testing.assert_array_equal(g.obstacles[0], [False, True, True, True, True])
    h = PotentialField(m, spec, FieldConfig(unknown="cost", unknown_cost=2.5, robot_radius=0.0))
    np.testing.assert_array_equal(h.U_cost[0], [0.0, 2.5, 2.5, 0.0, 0.0])


def test_unknown_cost_pushes_out_of_unknown():
    spec = GridSpec((0.0, 0.0), 0.1, (10, 40))
    m = np.full(spec.shape, 0.1)
    m[:, 20:] = 0.5
    f = PotentialField(m, spec, FieldConfig(unknown="cost", unknown_cost=1.0))
    fx, _ = f.force(2.0, 0.5)  # on the known/unknown edge, no goal
    assert fx < 0
    free = PotentialField(m, spec, FieldConfig(unknown="free"))
    assert free.force(2.0, 0.5)[0] == 0.0


def test_with_goal_shares_distance():
    spec = GridSpec((0.0, 0.0), 0.1, (20, 20))
    m = box(np.zeros(spec.shape), spec, 0.9, 0.9, 1.1, 1.1)
    f = PotentialField(m, spec, goal=(0.3, 0.3))
    g = f.with_goal((1.7, 1.6))
    assert g.distance is f.distance
    ref = PotentialField(m, spec, goal=(1.7, 1.6))
    np.testing.assert_array_equal(g.U, ref.U)
    np.testing.assert_array_equal(g.gradient()[0], ref.gradient()[0])
    assert not np.array_equal(f.U, g.U)


def test_surface_caps_forbidden_cells():
    spec = GridSpec((0.0, 0.0), 0.1, (20, 20))
    m = box(np.zeros(spec.shape), spec, 0.9, 0.9, 1.1, 1.1)
    s = PotentialField(m, spec, goal=(0.3, 0.3)).surface(cap=7.0)
    assert np.all(np.isfinite(s))
    assert s.max() == 7.0


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"xi": 0.0}, "xi"),
        ({"xi": -1.0}, "xi"),
        ({"eta": 0.0}, "eta"),
        ({"eta": -2.0}, "eta"),
        ({"rho0": 0.0}, "rho0"),
        ({"robot_radius": -0.1}, "robot_radius"),
        ({"unknown": "maybe"}, "unknown"),
        ({"unknown_band": 0.6}, "unknown_band"),
    ],
)
def test_bad_config(kwargs, word):
    with pytest.raises(ValueError, match=word):
        FieldConfig(**kwargs)


def test_bad_maps():
    spec = GridSpec((0.0, 0.0), 0.1, (5, 6))
    m = np.zeros((5, 6))
    with pytest.raises(ValueError, match="shape"):
        PotentialField(np.zeros((6, 5)), spec)
    m[2, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        PotentialField(m, spec)
    with pytest.raises(ValueError, match="goal"):
        PotentialField(np.zeros((5, 6)), spec, goal=(np.nan, 0.0))
    with pytest.raises(ValueError, match="GridSpec"):
        PotentialField(np.zeros((5, 6)), (5, 6))


def test_passable_cells_join_free_and_nothing_else_changes():
    spec = GridSpec((0.0, 0.0), 0.1, (20, 20))
    m = np.zeros(spec.shape)
    m[:, 10] = 1.0                                    # a wall
    cfg = FieldConfig(robot_radius=0.25)
    plain = PotentialField(m, spec, cfg)
    track = np.zeros(spec.shape, bool)
    track[5, 3:18] = True                             # a track across the wall's inflation
    fld = PotentialField(m, spec, cfg, passable=track)
    np.testing.assert_array_equal(fld.free, plain.free | track)
    assert not plain.free[5, 9]
    assert fld.free[5, 9]
    np.testing.assert_array_equal(fld.distance, plain.distance)
    # The continuous test still goes by the inflated map.
    assert not fld.segment_admissible(0.35, 0.55, 1.75, 0.55)
    with pytest.raises(ValueError, match="passable"):
        PotentialField(m, spec, cfg, passable=track[:-1])
