"""Mapper: a simulated sonar sweep along a known wall (geometry computed here, no sim import)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import (
    BayesGrid,
    DSGrid,
    FusionConfig,
    GridSpec,
    Landmarks,
    Mapper,
    SonarModel,
    SonarScan,
    ds_combine,
    threshold,
)
from sonarsift.fusion.mapper import MAP_NAMES, PLANNING_MAPS, planning_map

WALL_X = 3.0
SPEC = GridSpec(origin=(-1.0, -3.0), resolution=0.05, shape=(120, 120))  # x -1..5, y -3..3
MODEL = SonarModel()
# The sonar's geometry (the scans carry it), written out here.
APERTURE, MIN_RANGE, MAX_RANGE = math.radians(25.0), 0.1, 5.0
ANGLES = np.radians([-90, -50, -30, -10, 10, 30, 50, 90, 180])


def first_echo(x, y, th, half=APERTURE / 2, rmax=MAX_RANGE):
    """Nearest point of the wall x = WALL_X inside the cone, or None (no echo)."""
    d = WALL_X - x
    if d <= 0:
        return None
    # The closest wall point is along the normal (angle 0) if inside the cone,
    # else along the cone edge nearest to the normal.
    a = 0.0 if abs(th) <= half else th - math.copysign(half, th)
    if abs(a) >= math.pi / 2:
        return None
    r = d / math.cos(a)
    return r if r < rmax else None


def sweep():
    scans = []
    for t, y in enumerate(np.linspace(-1.5, 1.5, 16)):
        x = 0.0
        poses, ranges, no_echo = [], [], []
        for a in ANGLES:
            px, py = x + 0.2 * math.cos(a), y + 0.2 * math.sin(a)
            r = first_echo(px, py, a)
            poses.append((px, py, a))
            ranges.append(MAX_RANGE if r is None else r)
            no_echo.append(r is None)
        scans.append(SonarScan(ranges, poses, APERTURE, MIN_RANGE, MAX_RANGE, no_echo=no_echo,
                               time=0.1 * t))
    return scans


def region(grid, x0, x1, y0, y1):
    xc, yc = SPEC.cell_centres()
    return grid[(xc >= x0) & (xc < x1) & (yc >= y0) & (yc < y1)]


@pytest.fixture(scope="module")
def mapper():
    m = Mapper(SPEC, sonar_model=MODEL)
    for s in sweep():
        m.add_scan(s)
    return m


def test_wall_occupied_front_free_both_methods(mapper):
    maps = mapper.maps()
    # Without SIFT evidence the fused maps must show the same wall.
    for key in ("bayes_sonar", "ds_sonar", "bayes_fused", "ds_fused"):
        g = maps[key]
        wall = region(g, WALL_X - 0.05, WALL_X + 0.05, -1.0, 1.0)
        front = region(g, 0.6, 2.5, -1.0, 1.0)
        assert wall.mean() > 0.75, key
        assert front.max() < 0.5, key
        assert front.mean() < 0.25, key
        behind = region(g, WALL_X + 0.3, 5.0, -1.0, 1.0)  # never seen
        np.testing.assert_array_equal(behind, 0.5)
    ds = mapper.ds_sonar.masses
    assert region(ds[..., 0], WALL_X - 0.05, WALL_X + 0.05, -1.0, 1.0).mean() > 0.7
    obs = mapper.observed("sonar")
    assert region(obs, 0.6, 2.5, -1.0, 1.0).all()
    assert not region(obs, WALL_X + 0.3, 5.0, -3.0, 3.0).any()
    assert not mapper.observed("sift").any()
    np.testing.assert_array_equal(mapper.observed("fused"), obs)


def test_fused_maps_without_sift_are_the_sonar_maps(mapper):
    # SIFT grids untouched: P = 1/2 is neutral in eq. (5), vacuous masses are Dempster's identity.
    np.testing.assert_allclose(mapper.bayes_fused(),
                               threshold(mapper.bayes_sonar.prob(), mapper.t_o), atol=1e-6)
    m, k = mapper.ds_fused()
    np.testing.assert_allclose(m, mapper.ds_sonar.masses, atol=1e-6)
    np.testing.assert_array_equal(k, 0.0)
    maps = mapper.maps()
    assert set(maps) == {"bayes_sonar", "bayes_sift", "bayes_fused", "ds_sonar", "ds_sift",
                         "ds_fused", "ds_m_o", "ds_m_e", "ds_m_oe", "ds_conflict"}
    for v in maps.values():
        assert v.shape == SPEC.shape
        assert v.dtype == np.float32
        assert np.isfinite(v).all()


def test_deterministic_and_same_as_separate_grids():
    scans = sweep()
    a, b = Mapper(SPEC, sonar_model=MODEL), Mapper(SPEC, sonar_model=MODEL)
    bg, dg = BayesGrid(SPEC), DSGrid(SPEC)
    for s in scans:
        a.add_scan(s)
        b.add_scan(s)
        bg.update_scan(s, MODEL)
        dg.update_scan(s, MODEL)
    np.testing.assert_array_equal(a.bayes_sonar.log_odds, b.bayes_sonar.log_odds)
    np.testing.assert_array_equal(a.ds_sonar.masses, b.ds_sonar.masses)
    np.testing.assert_array_equal(a.bayes_sonar.log_odds, bg.log_odds)
    np.testing.assert_array_equal(a.ds_sonar.masses, dg.masses)
    np.testing.assert_array_equal(a.ds_sonar.conflict, dg.conflict)


def test_add_landmarks_feeds_both_sift_grids():
    m = Mapper(SPEC, sonar_model=MODEL)
    ys = np.linspace(-0.8, 0.8, 9)
    pts = np.column_stack([np.full(9, WALL_X), ys, np.full(9, 0.5)])
    cov = np.tile(np.diag([0.03, 0.03, 0.03]) ** 2, (9, 1, 1))
    m.add_landmarks(Landmarks(pts, cov, camera=(0.0, 0.0, 0.5)))
    assert m.bayes_sift.observed.any()
    np.testing.assert_array_equal(m.bayes_sift.observed, m.ds_sift.observed)
    # One frame: matched models, so BetP of the DS grid equals the Bayes probability.
    np.testing.assert_allclose(m.ds_sift.pignistic(), m.bayes_sift.prob(), atol=1e-5)
    p = m.bayes_sift.prob()
    assert region(p, WALL_X - 0.05, WALL_X + 0.05, -0.8, 0.8).max() > 0.75
    assert region(p, 0.5, 2.0, -0.3, 0.3).mean() < 0.5
    assert not m.bayes_sonar.observed.any()
    # Fused DS with an empty sonar grid is the SIFT grid.
    fm, _ = m.ds_fused()
    np.testing.assert_allclose(fm, ds_combine(m.ds_sift.masses, m.ds_sonar.masses)[0])


def test_fused_maps_at_total_conflict_are_finite():
    """Saturated, opposite sensor grids: rule 1 for Bayes, Yager's rule for DS, no NaN."""
    m = Mapper(SPEC, sonar_model=MODEL)
    m.bayes_sonar.log_odds[5, 5] = m.bayes_sonar.lo_max  # P = 0.97 > t_o
    m.bayes_sift.log_odds[5, 5] = m.bayes_sift.lo_min  # P = 0.12
    m.ds_sonar.masses[5, 5] = (1.0, 0.0, 0.0)
    m.ds_sift.masses[5, 5] = (0.0, 1.0, 0.0)  # K = 1 exactly
    maps = m.maps()
    for v in maps.values():
        assert np.isfinite(v).all()
    assert maps["bayes_fused"][5, 5] == 1.0  # rule 1
    assert maps["ds_conflict"][5, 5] == 1.0
    assert maps["ds_m_oe"][5, 5] == pytest.approx(1.0)  # conflict moved to ignorance
    assert maps["ds_fused"][5, 5] == pytest.approx(0.5)
    assert maps["ds_fused"][6, 6] == 0.5  # untouched cells stay vacuous


def test_mapper_bad_input():
    with pytest.raises(ValueError, match="t_o"):
        Mapper(SPEC, t_o=0.5)
    with pytest.raises(ValueError, match="GridSpec"):
        Mapper((10, 10))
    m = Mapper(SPEC)
    with pytest.raises(ValueError, match="sensors"):
        m.observed("lidar")
    bad = SonarScan([np.nan], [(0.0, 0.0, 0.0)], APERTURE, 0.1, 5.0, no_echo=[False])
    with pytest.raises(ValueError, match="sonar range 0"):
        m.add_scan(bad)
    assert not m.observed("sonar").any()


# --------------------------------------------------------------------------- planning maps

TINY = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(1, 4))
P_SONAR = [0.2, 0.5, 0.8, 0.95]
P_SIFT = [0.5, 0.3, 0.6, 0.5]
M_SONAR = [(0.6, 0.1, 0.3), (0.0, 0.0, 1.0), (0.2, 0.5, 0.3), (0.0, 0.9, 0.1)]
M_SIFT = [(0.0, 0.0, 1.0), (0.5, 0.0, 0.5), (0.1, 0.1, 0.8), (0.3, 0.0, 0.7)]


def dempster(a, b):
    """Float64 Dempster's rule on two (m_o, m_e, m_oe) triples, written out."""
    k = a[0] * b[1] + a[1] * b[0]
    o = a[0] * b[0] + a[0] * b[2] + a[2] * b[0]
    e = a[1] * b[1] + a[1] * b[2] + a[2] * b[1]
    u = a[2] * b[2]
    return o / (1 - k), e / (1 - k), u / (1 - k)


FUSED = [dempster(a, b) for a, b in zip(M_SONAR, M_SIFT, strict=True)]
# Eqs. (4)-(5) by hand at T_o = 0.9: threshold(0.8) = 0.7/0.8, threshold(0.6) = 0.5/0.8,
# threshold(0.95) = 1 (rule 1); below 1/2 a probability is kept.
_t2 = (0.7 / 0.8) * (0.5 / 0.8)
EXPECTED = {
    "bayes_sonar": P_SONAR,
    "bayes_sift": P_SIFT,
    "bayes_fused": [0.2, 0.3, _t2 / (_t2 + (0.1 / 0.8) * (0.3 / 0.8)), 1.0],
    "ds_sonar": [0.75, 0.5, 0.35, 0.05],
    "ds_sift": [0.5, 0.75, 0.5, 0.65],
    "ds_fused": [o + u / 2 for o, e, u in FUSED],
    "ds_m_o": [o for o, e, u in FUSED],
    "ds_m_e": [1 - e for o, e, u in FUSED],
    "ds_m_oe": [max(o, u) for o, e, u in FUSED],
}


def hand_made_mapper():
    m = Mapper(TINY)
    m.bayes_sonar.log_odds[0] = [math.log(p / (1 - p)) for p in P_SONAR]
    m.bayes_sift.log_odds[0] = [math.log(p / (1 - p)) for p in P_SIFT]
    m.ds_sonar.masses[0] = M_SONAR
    m.ds_sift.masses[0] = M_SIFT
    return m


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_planning_map_of_each_variant(name):
    m = hand_made_mapper()
    got = m.planning_map(name)
    assert got.dtype == np.float32
    assert got.shape == TINY.shape
    np.testing.assert_allclose(got[0], EXPECTED[name], atol=2e-6)
    # The module-level function on the saved layers gives the same bits.
    np.testing.assert_array_equal(planning_map(name, m.maps()), got)
    np.testing.assert_array_equal(m.planning_map(name, (slice(None), slice(1, 3))), got[:, 1:3])


def test_planning_map_errors():
    m = hand_made_mapper()
    with pytest.raises(ValueError, match="no planning map"):
        planning_map("ds_conflict", m.maps())
    with pytest.raises(ValueError, match="no planning map"):
        m.planning_map("ds_m_x")
    layers = {k: v for k, v in m.maps().items() if k != "ds_m_oe"}
    with pytest.raises(ValueError, match="ds_m_oe"):
        planning_map("ds_m_oe", layers)
    assert set(PLANNING_MAPS) == set(EXPECTED)


# --------------------------------------------------------------------------- windows


@pytest.fixture(scope="module")
def rich_mapper():
    """Sonar sweep, SIFT landmarks and a driven track: every layer non-trivial."""
    m = Mapper(SPEC, sonar_model=MODEL)
    for s in sweep():
        m.add_scan(s)
    ys = np.linspace(-1.5, 1.5, 13)
    pts = np.column_stack([np.full(13, WALL_X), ys, np.full(13, 0.5)])
    cov = np.tile(np.diag([0.05, 0.05, 0.05]) ** 2, (13, 1, 1))
    m.add_landmarks(Landmarks(pts, cov, camera=(0.0, 0.0, 0.5)))
    track = np.column_stack([np.zeros(16), np.linspace(-1.5, 1.5, 16), np.full(16, 1.5)])
    m.add_track(track, [(-0.2, -0.2), (0.2, -0.2), (0.2, 0.2), (-0.2, 0.2)])
    return m


def bound(n):
    return st.one_of(st.none(), st.integers(0, n))


@settings(max_examples=60, deadline=None)
@given(r0=bound(120), r1=bound(120), c0=bound(120), c1=bound(120))
def test_windows_equal_the_whole_map_sliced(rich_mapper, r0, r1, c0, c1):
    m = rich_mapper
    full = m.maps()
    w = (slice(r0, r1), slice(c0, c1))
    win = m.maps(window=w)
    assert set(win) == set(MAP_NAMES)
    for k in MAP_NAMES:
        np.testing.assert_array_equal(win[k], full[k][w], err_msg=k)
        np.testing.assert_array_equal(m.layer(k, w), full[k][w], err_msg=k)
    np.testing.assert_array_equal(m.fused_window("bayes", *w), full["bayes_fused"][w])
    np.testing.assert_array_equal(m.fused_window("ds", *w), full["ds_fused"][w])
    for name in PLANNING_MAPS:
        np.testing.assert_array_equal(m.planning_map(name, w), planning_map(name, full)[w])


def test_window_reads_only_its_cells():
    """Garbage outside the window (NaN log-odds, invalid masses) does not reach it."""
    m = Mapper(SPEC, sonar_model=MODEL)
    for s in sweep()[:4]:
        m.add_scan(s)
    w = (slice(50, 70), slice(0, 30))  # touches the left border
    want = {k: m.maps()[k][w] for k in ("bayes_fused", "ds_fused")}
    keep = np.zeros(SPEC.shape, bool)
    keep[w] = True
    for g in (m.bayes_sonar, m.bayes_sift):
        g.log_odds[~keep] = np.nan
    for g in (m.ds_sonar, m.ds_sift):
        g.masses[~keep] = (2.0, 0.0, 0.0)
    np.testing.assert_array_equal(m.fused_window("bayes", *w), want["bayes_fused"])
    np.testing.assert_array_equal(m.fused_window("ds", *w), want["ds_fused"])
    with pytest.raises(ValueError, match="probabilities"):  # the whole map does read them
        m.maps()


def test_window_and_layer_errors():
    m = Mapper(SPEC)
    with pytest.raises(ValueError, match="method"):
        m.fused_window("dempster", slice(0, 2), slice(0, 2))
    with pytest.raises(ValueError, match="window"):
        m.maps(window=(slice(0, 2), 3))
    with pytest.raises(ValueError, match="window"):
        m.layer("bayes_fused", window=slice(0, 2))
    with pytest.raises(ValueError, match="no map"):
        m.layer("bayes_lidar")


# --------------------------------------------------------------------------- fusion rules


def clamp_odds(p, q, lo=0.12, hi=0.97):
    """Bayes' rule for two independent grids, prior 1/2, clipped to the grids' clamp."""
    odds = (p / (1 - p)) * (q / (1 - q))
    f = odds / (1 + odds)
    return min(max(f, lo), hi)


def discounted(m, a):
    return (a * m[0], a * m[1], 1 - a + a * m[2])


def test_default_fusion_is_the_papers_and_t_o_is_kept():
    m = Mapper(TINY)
    assert m.fusion == FusionConfig()
    assert m.t_o == 0.9
    assert Mapper(TINY, t_o=0.7).fusion == FusionConfig(t_o=0.7)
    assert Mapper(TINY, t_o=0.8, fusion=FusionConfig(t_o=0.8)).t_o == 0.8
    with pytest.raises(ValueError, match=r"differs from fusion\.t_o"):
        Mapper(TINY, t_o=0.7, fusion=FusionConfig(t_o=0.8))
    with pytest.raises(ValueError, match="FusionConfig"):
        Mapper(TINY, fusion="logodds")
    with pytest.raises(ValueError, match="FusionConfig"):
        m.with_fusion({"bayes": "logodds"})


def test_logodds_rule_on_hand_made_grids():
    m = hand_made_mapper().with_fusion(FusionConfig(bayes="logodds"))
    want = [clamp_odds(p, q) for p, q in zip(P_SONAR, P_SIFT, strict=True)]
    np.testing.assert_allclose(m.bayes_fused()[0], want, atol=1e-6)
    # The T_o rule's cell 3 (sonar 0.95 > T_o) is 1; the sum stays within the clamp.
    assert hand_made_mapper().bayes_fused()[0, 3] == 1.0
    assert m.bayes_fused()[0, 3] == pytest.approx(0.95, abs=1e-6)
    np.testing.assert_array_equal(m.maps()["bayes_fused"], m.bayes_fused())
    np.testing.assert_array_equal(m.planning_map("bayes_fused"), m.bayes_fused())
    np.testing.assert_array_equal(m.fused_window("bayes", slice(None), slice(1, 3)),
                                  m.bayes_fused()[:, 1:3])


def test_weighted_logodds_and_discounted_rules_on_hand_made_grids():
    rel = (0.5, 0.8)
    m = hand_made_mapper().with_fusion(FusionConfig("weighted_logodds", "discounted",
                                                    reliability=rel))
    lo = [rel[0] * math.log(p / (1 - p)) + rel[1] * math.log(q / (1 - q))
          for p, q in zip(P_SONAR, P_SIFT, strict=True)]
    want = [min(max(1 / (1 + math.exp(-v)), 0.12), 0.97) for v in lo]
    np.testing.assert_allclose(m.bayes_fused()[0], want, atol=1e-6)
    fused = [dempster(discounted(a, rel[0]), discounted(b, rel[1]))
             for a, b in zip(M_SONAR, M_SIFT, strict=True)]
    masses, k = m.ds_fused()
    np.testing.assert_allclose(masses[0], fused, atol=2e-6)
    want_k = [rel[0] * rel[1] * (a[0] * b[1] + a[1] * b[0])
              for a, b in zip(M_SONAR, M_SIFT, strict=True)]
    np.testing.assert_allclose(k[0], want_k, atol=2e-6)
    maps = m.maps()
    np.testing.assert_allclose(maps["ds_fused"][0], [o + u / 2 for o, e, u in fused], atol=2e-6)
    np.testing.assert_allclose(m.planning_map("ds_m_e")[0], [1 - e for o, e, u in fused],
                               atol=2e-6)


def test_with_fusion_shares_the_grids():
    base = hand_made_mapper()
    view = base.with_fusion(FusionConfig(bayes="logodds", ds="discounted", reliability=(0.5, 0.5)))
    assert base.fusion == FusionConfig()  # unchanged
    view.ds_sonar.masses[0, 1] = (0.9, 0.0, 0.1)  # evidence through the view ...
    assert base.ds_sonar.masses[0, 1, 0] == pytest.approx(0.9)  # ... is the base's
    # Unit factors: the reliability rules are the plain ones, bit for bit.
    same = base.with_fusion(FusionConfig("weighted_logodds", "discounted"))
    plain = base.with_fusion(FusionConfig("logodds", "dempster"))
    for k in MAP_NAMES:
        np.testing.assert_array_equal(same.maps()[k], plain.maps()[k], err_msg=k)
    np.testing.assert_array_equal(plain.maps()["ds_fused"], base.maps()["ds_fused"])


def test_logodds_counts_the_footprint_once_and_keeps_the_certified_bound():
    m = Mapper(SPEC, sonar_model=MODEL, fusion=FusionConfig(bayes="logodds"))
    outline = [(-0.2, -0.2), (0.2, -0.2), (0.2, 0.2), (-0.2, 0.2)]
    m.add_footprint((0.0, 0.0, 0.0), outline)
    cert = m.certified
    eps = m.footprint_error
    fused = m.bayes_fused()
    # No sensor evidence yet: the fused map is the footprint's P_s = eps, once
    # (the T_o rule multiplies the odds of both grids: about eps squared).
    np.testing.assert_allclose(fused[cert], eps, rtol=1e-4)
    t_o = m.with_fusion(FusionConfig()).bayes_fused()
    np.testing.assert_allclose(t_o[cert], eps**2 / (eps**2 + (1 - eps) ** 2), rtol=1e-3)
    # Saturated "occupied" evidence in both grids cannot lift a certified cell.
    for g in (m.bayes_sonar, m.bayes_sift):
        g.log_odds[cert] = g.lo_max + g.lo_footprint
    assert m.bayes_fused()[cert].max() <= m.certified_max + 1e-6
    assert m.bayes_fused()[cert].max() == pytest.approx(m.certified_max, rel=1e-4)
    assert m.bayes_fused()[~cert].max() == pytest.approx(0.5)


@pytest.fixture(scope="module")
def rule_views(rich_mapper):
    return [rich_mapper.with_fusion(FusionConfig(b, d, reliability=(0.7, 0.9)))
            for b, d in (("logodds", "discounted"), ("weighted_logodds", "dempster"))]


@settings(max_examples=25, deadline=None)
@given(r0=bound(120), r1=bound(120), c0=bound(120), c1=bound(120))
def test_windows_equal_the_whole_map_sliced_under_every_rule(rule_views, r0, r1, c0, c1):
    w = (slice(r0, r1), slice(c0, c1))
    for m in rule_views:
        full = m.maps()
        for k in ("bayes_fused", "ds_fused", "ds_m_o", "ds_conflict"):
            np.testing.assert_array_equal(m.maps(window=w)[k], full[k][w], err_msg=k)
            np.testing.assert_array_equal(m.layer(k, w), full[k][w], err_msg=k)
        np.testing.assert_array_equal(m.fused_window("bayes", *w), full["bayes_fused"][w])
        np.testing.assert_array_equal(m.fused_window("ds", *w), full["ds_fused"][w])
        for name in PLANNING_MAPS:
            np.testing.assert_array_equal(m.planning_map(name, w), planning_map(name, full)[w])


def test_logodds_window_reads_only_its_cells():
    m = Mapper(SPEC, sonar_model=MODEL, fusion=FusionConfig("logodds", "discounted",
                                                            reliability=(0.6, 0.6)))
    for s in sweep()[:4]:
        m.add_scan(s)
    w = (slice(50, 70), slice(0, 30))
    want = {k: m.maps()[k][w] for k in ("bayes_fused", "ds_fused")}
    keep = np.zeros(SPEC.shape, bool)
    keep[w] = True
    for g in (m.bayes_sonar, m.bayes_sift):
        g.log_odds[~keep] = np.nan
    for g in (m.ds_sonar, m.ds_sift):
        g.masses[~keep] = (2.0, 0.0, 0.0)
    np.testing.assert_array_equal(m.fused_window("bayes", *w), want["bayes_fused"])
    np.testing.assert_array_equal(m.fused_window("ds", *w), want["ds_fused"])
    with pytest.raises(ValueError, match="finite log-odds"):
        m.bayes_fused()
    with pytest.raises(ValueError, match="not a mass"):
        m.ds_fused()
