"""The robot's footprint and driven track as free evidence: geometry, strength, matching."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import CellEvidence, GridSpec, Mapper, SonarModel, SonarScan
from sonarsift.fusion.bayes import certified_bound
from sonarsift.fusion.mapper import footprint_cells

# Cell size and origin are binary fractions, so cell corners and the test
# footprints' edges are exact in float64 and "on the boundary" is unambiguous.
SPEC = GridSpec(origin=(0.0, 0.0), resolution=0.25, shape=(24, 32))  # 8 m x 6 m
EPS = 1e-3  # Mapper's default footprint_error


def box(front, back, left, right):
    """Robot outline in its own frame (x forward, y left), counter-clockwise."""
    return [(-back, -right), (front, -right), (front, left), (-back, left)]


SQUARE = box(0.5, 0.5, 0.5, 0.5)


def cells(*rc):
    return sorted(r * SPEC.shape[1] + c for r, c in rc)


def block(r0, r1, c0, c1):
    return cells(*[(r, c) for r in range(r0, r1) for c in range(c0, c1)])


# --------------------------------------------------------------------------- geometry


def test_aligned_square_covers_exactly_its_cells():
    # x, y in [1.5, 2.5]: columns and rows 6..9, corners on the polygon count (closed).
    got = footprint_cells(SPEC, (2.0, 2.0, 0.0), SQUARE)
    assert got.tolist() == block(6, 10, 6, 10)
    assert got.dtype == np.int64


def test_partly_covered_cells_are_left_out():
    # Shifted by half a cell in x: x in [1.625, 2.625]; columns 6 and 10 are only half covered.
    got = footprint_cells(SPEC, (2.125, 2.0, 0.0), SQUARE)
    assert got.tolist() == block(6, 10, 7, 10)
    # A footprint smaller than a cell covers no cell fully.
    assert footprint_cells(SPEC, (2.0, 2.0, 0.3), box(0.1, 0.1, 0.1, 0.1)).size == 0


def test_rotation_by_90_degrees_swaps_the_box():
    # 1.0 forward, 0.5 back, 0.25 each side; facing +y the box spans x in [1.75, 2.25],
    # y in [1.5, 3.0].
    got = footprint_cells(SPEC, (2.0, 2.0, math.pi / 2), box(1.0, 0.5, 0.25, 0.25))
    assert got.tolist() == block(6, 12, 7, 9)


def test_vertex_order_closing_vertex_and_grid_edge():
    ccw = footprint_cells(SPEC, (2.0, 2.0, 0.4), SQUARE)
    cw = footprint_cells(SPEC, (2.0, 2.0, 0.4), SQUARE[::-1])
    closed = footprint_cells(SPEC, (2.0, 2.0, 0.4), [*SQUARE, SQUARE[0]])
    np.testing.assert_array_equal(ccw, cw)
    np.testing.assert_array_equal(ccw, closed)
    # Half off the grid (x < 0): only the on-grid cells, no wrap-around.
    assert footprint_cells(SPEC, (0.0, 2.0, 0.0), SQUARE).tolist() == block(6, 10, 0, 2)
    assert footprint_cells(SPEC, (1e12, -1e12, 0.0), SQUARE).size == 0


def inside_box(x, y, pose, front, back, left, right):
    """Independent test: rotate the point into the robot frame and compare with the box."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = x - pose[0], y - pose[1]
    u, v = c * dx + s * dy, -s * dx + c * dy
    return (-back <= u) & (u <= front) & (-right <= v) & (v <= left)


@settings(max_examples=80, deadline=None)
@given(x=st.floats(-1.0, 9.0), y=st.floats(-1.0, 7.0), th=st.floats(-4.0, 4.0),
       dims=st.tuples(*[st.floats(0.05, 1.2)] * 4))
def test_exactly_the_fully_covered_cells(x, y, th, dims):
    """Each returned cell lies wholly inside the box; each other cell pokes out of it."""
    pose = (x, y, th)
    got = np.zeros(SPEC.shape, bool)
    got.flat[footprint_cells(SPEC, pose, box(*dims))] = True
    rows, cols = SPEC.shape
    # Corners and 3 more points per cell edge, tested in the robot's frame.
    k = 4
    px, py = np.meshgrid(np.arange(cols * k + 1) * SPEC.resolution / k,
                         np.arange(rows * k + 1) * SPEC.resolution / k)
    win = np.lib.stride_tricks.sliding_window_view

    def covered(grow):
        inside = inside_box(px, py, pose, *[d + grow for d in dims])
        return win(inside, (k + 1, k + 1))[::k, ::k].all(axis=(2, 3))

    # Rounding of the rotation decides cells within 1e-9 m of the outline either way.
    assert not (got & ~covered(1e-9)).any()
    assert not (covered(-1e-9) & ~got).any()


@pytest.mark.parametrize(
    ("footprint", "msg"),
    [
        ([(0, 0), (1, 0)], "3 distinct"),
        ([(0, 0), (1, 0), (2, 0)], "zero area"),
        ([(0, 0), (2, 0), (1, 0.3), (2, 2), (0, 2)], "convex"),  # notch
        ([(np.cos(a), np.sin(a)) for a in np.arange(5) * 4 * np.pi / 5], "convex"),  # pentagram
        ([(0, 0), (1, np.nan), (0, 1)], "finite"),
        ([0.0, 1.0, 2.0], "(K, 2)"),
    ],
)
def test_bad_footprint(footprint, msg):
    with pytest.raises(ValueError, match=msg):
        footprint_cells(SPEC, (2.0, 2.0, 0.0), footprint)
    m = Mapper(SPEC)
    with pytest.raises(ValueError, match=msg):
        m.add_track([(2.0, 2.0, 0.0)], footprint)
    assert not m.observed().any()


def test_bad_pose_and_poses():
    with pytest.raises(ValueError, match="pose"):
        footprint_cells(SPEC, (2.0, np.inf, 0.0), SQUARE)
    with pytest.raises(ValueError, match="pose"):
        footprint_cells(SPEC, (2.0, 2.0), SQUARE)
    m = Mapper(SPEC)
    with pytest.raises(ValueError, match="poses"):
        m.add_track(np.zeros((3, 2)), SQUARE)
    with pytest.raises(ValueError, match="poses"):
        m.add_track([(1.0, 1.0, 0.0), (np.nan, 1.0, 0.0)], SQUARE)  # nothing applied
    assert not m.observed().any()
    with pytest.raises(ValueError, match="footprint_error"):
        Mapper(SPEC, footprint_error=0.05)  # not below 1 - p_max


# --------------------------------------------------------------------------- mapping

CORRIDOR = np.column_stack([np.arange(1.0, 6.01, 0.05), np.full(101, 3.0), np.zeros(101)])
CORRIDOR_CELLS = block(10, 14, 2, 26)  # x in [0.5, 6.5], y in [2.5, 3.5] (box 0.5 each side)


def test_strength_and_matching_of_one_footprint():
    """One certification of a fresh cell: P = BetP = ε (P_s = ε, mass (0, 1 − 2ε, 2ε))."""
    m = Mapper(SPEC)
    n = m.add_footprint((2.0, 2.0, 0.0), SQUARE)
    assert n == 16
    idx = block(6, 10, 6, 10)
    maps = m.maps()
    for key in ("bayes_sonar", "bayes_sift", "ds_sonar", "ds_sift"):
        np.testing.assert_allclose(maps[key].flat[idx], EPS, rtol=1e-4, err_msg=key)
    np.testing.assert_allclose(m.bayes_sonar.log_odds.flat[idx], math.log(EPS / (1 - EPS)),
                               rtol=1e-6)
    np.testing.assert_allclose(m.ds_sonar.masses.reshape(-1, 3)[idx],
                               np.tile([0, 1 - 2 * EPS, 2 * EPS], (16, 1)), atol=1e-7)
    # Both sensor grids carry the body's evidence, so the fusions see it twice.
    p = EPS ** 2 / (EPS ** 2 + (1 - EPS) ** 2)
    np.testing.assert_allclose(maps["bayes_fused"].flat[idx], p, rtol=1e-3)
    # F ⊕ F with F = (0, 1 − 2ε, 2ε): K = 0, m_oe = 4ε², BetP = 2ε².
    np.testing.assert_allclose(maps["ds_fused"].flat[idx], 2 * EPS ** 2, rtol=1e-3)
    cert = np.zeros(SPEC.shape, bool)
    cert.flat[idx] = True
    np.testing.assert_array_equal(m.certified, cert)
    for g in (m.bayes_sonar, m.bayes_sift, m.ds_sonar, m.ds_sift):
        np.testing.assert_array_equal(g.certified, cert)
        np.testing.assert_array_equal(g.observed, cert)
    np.testing.assert_array_equal(m.observed("footprint"), cert)
    np.testing.assert_array_equal(m.observed("fused"), cert)
    # Standing still: repeated poses add nothing.
    before = [a.copy() for a in (m.bayes_sonar.log_odds, m.ds_sonar.masses, m.ds_sonar.conflict)]
    assert m.add_track([(2.0, 2.0, 0.0)] * 5, SQUARE) == 16
    after = (m.bayes_sonar.log_odds, m.ds_sonar.masses, m.ds_sonar.conflict)
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)


def hammer(m, idx, n, phi_o):
    """``n`` occupied readings of strength ``phi_o`` on every cell ``idx``, into all four grids."""
    idx = np.asarray(idx, np.int64)
    po = np.full(idx.size, phi_o, np.float32)
    pe = np.zeros(idx.size, np.float32)
    for _ in range(n):
        m.bayes_sonar.update_sequence(idx, po, pe)
        m.ds_sonar.update_sequence(idx, po, pe)
        ev = CellEvidence(idx, po, pe)
        m.bayes_sift.update_cells(ev)
        m.ds_sift.update_cells(ev)


@pytest.mark.parametrize("phi_o", [0.98, 1.0])  # the sonar's strongest reading; hand-made 1
def test_corridor_stays_free_after_1000_contradicting_readings(phi_o):
    m = Mapper(SPEC)
    assert m.add_track(CORRIDOR, SQUARE) == len(CORRIDOR_CELLS)
    np.testing.assert_array_equal(np.flatnonzero(m.certified), CORRIDOR_CELLS)
    hammer(m, CORRIDOR_CELLS, 1000, phi_o)
    cap = certified_bound(EPS, 0.97)
    assert m.certified_max == cap
    assert cap < 0.035  # 0.97·ε / (0.97·ε + 0.03·(1 − ε)) ≈ 0.031
    maps = m.maps()
    for key in ("bayes_sonar", "bayes_sift", "bayes_fused", "ds_sonar", "ds_sift", "ds_fused"):
        v = maps[key].flat[CORRIDOR_CELLS]
        assert v.max() <= cap + 1e-6, key
    # The Bayes grids sit exactly at the bound: the sensors' clamp plus the footprint.
    np.testing.assert_allclose(maps["bayes_sonar"].flat[CORRIDOR_CELLS], cap, rtol=1e-5)
    # Every planning variant sees the corridor free (ds_m_e: 1 − m_e low).
    for name in ("bayes_fused", "ds_fused", "ds_m_o", "ds_m_e", "ds_m_oe"):
        assert m.planning_map(name).flat[CORRIDOR_CELLS].max() < 0.5, name
    # The contradiction is not hidden: DS records it as conflict.
    assert m.ds_sonar.conflict.flat[CORRIDOR_CELLS].min() > 100
    # Control: the same readings without the track make the cells occupied.
    c = Mapper(SPEC)
    hammer(c, CORRIDOR_CELLS, 3, phi_o)
    assert c.maps()["bayes_fused"].flat[CORRIDOR_CELLS].min() > 0.9
    assert c.maps()["ds_fused"].flat[CORRIDOR_CELLS].min() > 0.9


#: The sonar of the scans below: Ψ 25°, μ 0.1 m, R_max 4 m.
SONAR = dict(aperture=math.radians(25.0), min_range=0.1, max_range=4.0)


def echo_scans(n):
    """Scans whose echo band lands on the corridor: a sonar at y = 1 facing +y, echo at 2 m."""
    model = SonarModel()
    xs = np.linspace(1.5, 5.5, 9)
    poses = np.column_stack([xs, np.full(xs.size, 1.0), np.full(xs.size, math.pi / 2)])
    scan = SonarScan(np.full(xs.size, 2.0), poses, **SONAR)
    return model, [scan] * n


def test_corridor_stays_free_under_sonar_echoes_and_methods_agree():
    model, scans = echo_scans(300)
    m = Mapper(SPEC, sonar_model=model)
    m.add_track(CORRIDOR, SQUARE)
    for s in scans:
        m.add_scan(s)
    maps = m.maps()
    band = np.zeros(SPEC.shape, bool)
    band.flat[CORRIDOR_CELLS] = True
    hit = band & (maps["bayes_sonar"] > 2 * EPS)  # cells the echoes did reach
    assert hit.sum() > 20
    for key in ("bayes_sonar", "ds_sonar", "bayes_fused", "ds_fused"):
        assert maps[key][band].max() <= m.certified_max + 1e-6, key
    # Bayes and DS agree on which cells are free, here and everywhere on the grid.
    np.testing.assert_array_equal(maps["bayes_sonar"] < 0.5, maps["ds_sonar"] < 0.5)
    # Without the track the same echoes mark the reached corridor cells occupied.
    c = Mapper(SPEC, sonar_model=model)
    for s in scans:
        c.add_scan(s)
    cm = c.maps()
    assert (cm["bayes_sonar"][hit] > 0.5).mean() > 0.9
    assert (cm["ds_sonar"][hit] > 0.5).mean() > 0.9


def test_a_wall_the_robot_brushed_is_not_erased():
    """Wall cells the footprint only partly covers keep every bit of their state."""
    model = SonarModel()
    # A wall along y in [3.5, 3.75] (row 14) seen from below: echoes at 1.5 m.
    xs = np.linspace(1.5, 5.5, 9)
    poses = np.column_stack([xs, np.full(xs.size, 2.0), np.full(xs.size, math.pi / 2)])
    scan = SonarScan(np.full(xs.size, 1.5), poses, **SONAR)
    m = Mapper(SPEC, sonar_model=model)
    for _ in range(20):
        m.add_scan(scan)
    state = (m.bayes_sonar.log_odds.copy(), m.ds_sonar.masses.copy(), m.ds_sonar.conflict.copy(),
             m.observed("fused"))
    # The track's footprint reaches y = 3.625 (half into row 14).
    track = CORRIDOR + np.array([0.0, 0.125, 0.0])
    m.add_track(track, SQUARE)
    certified = m.certified
    assert certified[10:14].any()
    assert not certified[14:].any()
    touched = certified.copy()
    np.testing.assert_array_equal(m.bayes_sonar.log_odds[~touched], state[0][~touched])
    np.testing.assert_array_equal(m.ds_sonar.masses[~touched], state[1][~touched])
    np.testing.assert_array_equal(m.ds_sonar.conflict[~touched], state[2][~touched])
    np.testing.assert_array_equal(m.observed("fused"), state[3] | certified)
    assert m.maps()["bayes_sonar"][14, 10:20].min() > 0.9  # the wall is still there


def test_certification_overrides_earlier_occupied_evidence():
    """A cell the body fully covered ends free in both methods even if sensors said occupied."""
    m = Mapper(SPEC)
    idx = block(6, 10, 6, 10)
    hammer(m, idx, 50, 0.98)  # both at their clamp p_max
    m.add_footprint((2.0, 2.0, 0.0), SQUARE)
    maps = m.maps()
    np.testing.assert_allclose(maps["bayes_sonar"].flat[idx], m.certified_max, rtol=1e-5)
    assert maps["ds_sonar"].flat[idx].max() <= m.certified_max
    # A cell the body never covered keeps the sensors' verdict.
    hammer(m, [0], 50, 0.98)
    assert m.maps()["ds_sonar"].flat[0] == pytest.approx(m.ds_sonar.p_max)
    assert m.maps()["bayes_sonar"].flat[0] == pytest.approx(m.bayes_sonar.p_max)


def test_track_equals_footprints_pose_by_pose_and_is_deterministic():
    model, scans = echo_scans(3)
    runs = []
    for per_pose in (True, False, False):
        m = Mapper(SPEC, sonar_model=model)
        m.add_scan(scans[0])
        if per_pose:
            for p in CORRIDOR[::7]:
                m.add_footprint(p, box(0.4, 0.3, 0.3, 0.3))
        else:
            m.add_track(CORRIDOR[::7], box(0.4, 0.3, 0.3, 0.3))
        m.add_scan(scans[1])
        runs.append(m)
    for other in runs[1:]:
        for a, b in ((runs[0].bayes_sonar.log_odds, other.bayes_sonar.log_odds),
                     (runs[0].ds_sonar.masses, other.ds_sonar.masses),
                     (runs[0].ds_sonar.conflict, other.ds_sonar.conflict),
                     (runs[0].certified, other.certified)):
            np.testing.assert_array_equal(a, b)
    assert Mapper(SPEC).add_track(np.zeros((0, 3)), SQUARE) == 0
