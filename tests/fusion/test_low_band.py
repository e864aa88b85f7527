"""Mapper(low_band=...): stereo landmarks under the sonar ring, which no sonar evidence clears.

A beam along +x from the origin echoes off a wall at x = 3 m, so every sweep
adds free evidence to the cells before the wall, among them the cell of a low
box's landmark at (1.5, 0). Values are checked against the "either band" rule
written out here, P = 1 - (1 - P_plane)(1 - P_low).
"""

import math

import numpy as np
import pytest

from sonarsift import fusion

FusionConfig, GridSpec, Landmarks = fusion.FusionConfig, fusion.GridSpec, fusion.Landmarks
Mapper, SonarModel, SonarScan = fusion.Mapper, fusion.SonarModel, fusion.SonarScan
check_low_band = fusion.check_low_band

SPEC = GridSpec(origin=(-1.0, -2.0), resolution=0.05, shape=(80, 100))  # x -1..4, y -2..2
BAND = (0.1, 0.2)
BOX = (1.5, 0.0)


def scans(n=20):
    return [SonarScan([3.0], [(0.0, 0.0, 0.0)], math.radians(25.0), 0.1, 5.0, time=0.1 * k)
            for k in range(n)]


def landmark(x, y, z, sd=0.01):
    return Landmarks(np.array([[x, y, z]]), np.diag([sd**2, sd**2, sd**2])[None],
                     camera=(0.0, 0.0, 0.4))


def cell(x, y):
    return SPEC.world_to_cell(x, y)


def survey(band, z=0.12, sd=0.01):
    m = Mapper(SPEC, sonar_model=SonarModel(), fusion=FusionConfig(bayes="logodds"),
               low_band=band)
    m.add_landmarks(landmark(*BOX, z, sd))
    for s in scans():
        m.add_scan(s)
    return m


def test_without_the_band_the_sonar_sweeps_a_low_box_away():
    maps = survey(None).maps()
    assert maps["bayes_fused"][cell(*BOX)] < 0.5
    assert maps["ds_fused"][cell(*BOX)] < 0.5


def test_with_the_band_the_low_box_stays_by_the_either_band_rule():
    m, plain = survey(BAND), survey(None)
    maps, base = m.maps(), plain.maps()
    rc = cell(*BOX)
    q = m.bayes_low.prob()[rc]
    assert q > 0.5
    expect = 1.0 - (1.0 - float(base["bayes_fused"][rc])) * (1.0 - float(q))
    assert maps["bayes_fused"][rc] == pytest.approx(expect, abs=1e-6)
    assert maps["bayes_fused"][rc] > 0.5
    # DS: m_o' = 1 - (1 - m_o)(1 - q), m_e' = m_e (1 - q), the rest ignorance.
    qd = float(m.ds_low.masses[rc][0])
    mo, me = (float(v) for v in plain.ds_fused()[0][rc][:2])
    got = m.ds_fused()[0][rc]
    np.testing.assert_allclose(got, [1 - (1 - mo) * (1 - qd), me * (1 - qd),
                                     1 - (1 - (1 - mo) * (1 - qd)) - me * (1 - qd)], atol=1e-6)
    assert maps["ds_fused"][rc] > 0.5
    # Every other cell is the two-sensor rule's, bit for bit.
    other = np.ones(SPEC.shape, bool)
    other[rc] = False
    for key in ("bayes_fused", "ds_fused", "bayes_sonar", "ds_sift"):
        np.testing.assert_array_equal(maps[key][other], base[key][other])


def test_only_the_landmarks_own_cell_enters_the_low_grids():
    m = survey(BAND)
    assert m.bayes_low.observed.sum() == 1
    assert m.ds_low.observed.sum() == 1
    assert m.bayes_low.observed[cell(*BOX)]
    np.testing.assert_array_equal(m.low_layer("bayes") > 0, m.bayes_low.observed)


@pytest.mark.parametrize(("z", "sd"), [(0.25, 0.01), (0.05, 0.01), (0.2, 0.01), (0.12, 0.2)])
def test_landmarks_outside_the_band_or_placed_loosely_leave_the_maps_alone(z, sd):
    # Above the ring, below the band, at the ring's own height (the sonar sees
    # it), or with a lateral spread of four cells.
    m, plain = survey(BAND, z, sd), survey(None, z, sd)
    assert not m.bayes_low.observed.any()
    for key, v in m.maps().items():
        np.testing.assert_array_equal(v, plain.maps()[key])


def test_the_body_standing_on_the_cell_removes_the_low_evidence():
    m = survey(BAND)
    square = [(-0.2, -0.2), (0.2, -0.2), (0.2, 0.2), (-0.2, 0.2)]
    m.add_footprint((*BOX, 0.0), square)
    rc = cell(*BOX)
    assert m.low_layer("bayes")[rc] == 0.0
    assert m.low_layer("ds")[rc] == 0.0
    assert m.maps()["bayes_fused"][rc] <= m.certified_max
    assert m.maps()["ds_fused"][rc] <= m.certified_max


def test_windows_and_layers_agree_with_the_whole_maps():
    m = survey(BAND)
    maps = m.maps()
    w = (slice(30, 50), slice(40, 70))
    for key in ("bayes_fused", "ds_fused", "ds_m_o", "ds_m_e"):
        np.testing.assert_array_equal(m.layer(key, w), maps[key][w])
    np.testing.assert_array_equal(m.low_layer("ds", w), m.low_layer("ds")[w])


def test_low_band_and_method_are_checked():
    for bad in [(0.2, 0.1), (math.nan, 0.2), "low", (0.1,), (0.1, math.inf)]:
        with pytest.raises(ValueError, match="low_band"):
            Mapper(SPEC, low_band=bad)
    assert check_low_band([0.1, 0.2]) == (0.1, 0.2)
    assert Mapper(SPEC).low_layer("bayes") is None
    with pytest.raises(ValueError, match="method"):
        Mapper(SPEC, low_band=BAND).low_layer("lidar")
