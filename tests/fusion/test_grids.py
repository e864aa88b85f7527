"""BayesGrid and DSGrid: updates by hand, clamping, conflict rule, matched models, properties."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sonarsift.fusion import BayesGrid, CellEvidence, DSGrid, GridSpec

SPEC = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(4, 5))


def ev(idx, po, pe):
    return CellEvidence(np.asarray(idx, np.int64), np.asarray(po, np.float32),
                        np.asarray(pe, np.float32))


def logit(p):
    return math.log(p / (1 - p))


def test_bayes_update_by_hand():
    g = BayesGrid(SPEC)
    assert g.log_odds.dtype == np.float32
    assert np.all(g.prob() == 0.5)
    g.update_cells(ev([3, 7], [0.4, 0.0], [0.0, 0.6]))
    assert g.log_odds.flat[3] == pytest.approx(logit(0.7), abs=1e-6)  # P_s = 1/2 + 0.4/2
    assert g.log_odds.flat[7] == pytest.approx(logit(0.2), abs=1e-6)
    assert g.prob().flat[3] == pytest.approx(0.7, abs=1e-6)
    obs = g.observed
    assert obs.sum() == 2
    assert obs.flat[3]
    assert obs.flat[7]
    g.update_cells(ev([3], [0.4], [0.0]))
    assert g.log_odds.flat[3] == pytest.approx(2 * logit(0.7), abs=1e-6)


def test_bayes_clamping_octomap_defaults():
    g = BayesGrid(SPEC)
    for _ in range(20):
        g.update_cells(ev([0, 1], [0.9, 0.0], [0.0, 0.9]))
    assert g.log_odds.flat[0] == pytest.approx(logit(0.97), abs=1e-6)  # ~3.48
    assert g.log_odds.flat[1] == pytest.approx(logit(0.12), abs=1e-6)  # ~-1.99
    assert g.prob().flat[0] == pytest.approx(0.97, abs=1e-6)
    # Evidence of exactly 1 saturates instead of producing inf.
    g.update_cells(ev([2], [1.0], [0.0]))
    assert np.isfinite(g.log_odds).all()
    assert g.prob().flat[2] == pytest.approx(0.97, abs=1e-6)


@pytest.mark.parametrize(
    ("e", "msg"),
    [
        (ev([20], [0.1], [0.0]), "outside the grid"),
        (ev([-1], [0.1], [0.0]), "outside the grid"),
        (ev([1, 1], [0.1, 0.1], [0.0, 0.0]), "unique"),
        (ev([1], [0.6], [0.6]), "phi_o"),
        (ev([1], [np.nan], [0.0]), "phi_o"),
        (ev([1], [-0.1], [0.0]), "phi_o"),
    ],
)
def test_bad_evidence(e, msg):
    for g in (BayesGrid(SPEC), DSGrid(SPEC)):
        with pytest.raises(ValueError, match=msg):
            g.update_cells(e)
        assert not g.observed.any()


def test_bayes_bad_clamps():
    with pytest.raises(ValueError, match="p_min"):
        BayesGrid(SPEC, p_min=0.6)
    with pytest.raises(ValueError, match="GridSpec"):
        BayesGrid((4, 5))


def test_ds_murphy_sequence_and_conflict_layer():
    g = DSGrid(SPEC)
    np.testing.assert_array_equal(g.masses[..., 2], 1.0)
    g.update_cells(ev([6], [0.4], [0.0]))
    np.testing.assert_allclose(g.masses.reshape(-1, 3)[6], [0.4, 0.0, 0.6], atol=1e-7)
    g.update_cells(ev([6], [0.0], [0.6]))
    np.testing.assert_allclose(g.masses.reshape(-1, 3)[6], [0.2105, 0.4737, 0.3158], atol=1e-4)
    assert g.conflict.flat[6] == pytest.approx(0.24, abs=1e-6)
    g.update_cells(ev([6], [0.0], [0.5]))  # K = 0.2105 * 0.5, accumulated
    assert g.conflict.flat[6] == pytest.approx(0.24 + 0.2105263 * 0.5, abs=1e-5)
    assert g.conflict.sum() == pytest.approx(g.conflict.flat[6])
    assert g.belief().flat[6] <= g.pignistic().flat[6] <= g.plausibility().flat[6]


def test_ds_total_conflict_skips_and_records():
    g = DSGrid(SPEC)
    g.masses[0, 0] = (1.0, 0.0, 0.0)
    g.update_cells(ev([0], [0.0], [1.0]))  # K = 1
    np.testing.assert_array_equal(g.masses[0, 0], [1.0, 0.0, 0.0])  # update skipped
    assert g.conflict[0, 0] == 1.0
    assert np.isfinite(g.masses).all()
    assert g.observed[0, 0]
    # Near-total conflict, normaliser 1 - K ~ 1.2e-7 < K_FLOOR: skipped as well.
    g.masses[0, 1] = (1.0, 0.0, 0.0)
    g.update_cells(ev([1], [0.0], [1.0 - 1e-7]))
    np.testing.assert_array_equal(g.masses[0, 1], [1.0, 0.0, 0.0])
    assert g.conflict[0, 1] == pytest.approx(1.0, abs=1e-6)
    # Strong but not total conflict is Dempster's rule as usual (hand-computed):
    # G = (0.9, 0, 0.1), S = (0, 0.9, 0.1): K = 0.81, m = (0.09, 0.09, 0.01)/0.19.
    g.masses[0, 2] = (0.9, 0.0, 0.1)
    g.update_cells(ev([2], [0.0], [0.9]))
    np.testing.assert_allclose(g.masses[0, 2], np.array([0.09, 0.09, 0.01]) / 0.19, atol=1e-6)
    assert g.conflict[0, 2] == pytest.approx(0.81, abs=1e-6)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 19), st.floats(0, 0.98), st.floats(0, 1)),
                min_size=1, max_size=40))
def test_ds_masses_stay_valid(updates):
    g = DSGrid(SPEC)
    for idx, po, frac in updates:
        pe = (1.0 - po) * frac * 0.98
        g.update_cells(ev([idx], [po], [pe]))
        m = g.masses
        assert np.all((m >= 0) & (m <= 1))
        np.testing.assert_allclose(m.sum(-1), 1.0, atol=1e-6)
        bel, bet, pl = g.belief(), g.pignistic(), g.plausibility()
        assert np.all(bel <= bet + 1e-7)
        assert np.all(bet <= pl + 1e-7)


@settings(max_examples=100, deadline=None)
@given(po=st.floats(0, 0.98), frac=st.floats(0, 1), which=st.booleans())
def test_matched_models_one_update(po, frac, which):
    """One DS update of a vacuous grid has BetP equal to one Bayes update of a 1/2 grid."""
    pe = (1.0 - po) * frac
    if which:
        po, pe = pe, po
    po = min(po, 1.0 - pe)
    e = ev([5], [po], [pe])
    b = BayesGrid(SPEC, p_min=1e-3, p_max=1 - 1e-3)  # clamps out of the way
    d = DSGrid(SPEC)
    b.update_cells(e)
    d.update_cells(e)
    p = float(np.float32(0.5 + 0.5 * (e.phi_o[0] - e.phi_e[0])))
    if 1e-3 < p < 1 - 1e-3:
        assert d.pignistic().flat[5] == pytest.approx(b.prob().flat[5], abs=3e-6)
        assert b.prob().flat[5] == pytest.approx(p, abs=3e-6)
