"""BayesGrid and DSGrid: updates by hand, clamping, conflict rule, matched models, properties."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import BayesGrid, CellEvidence, DSGrid, GridSpec
from sonarsift.fusion.bayes import certified_bound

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
    d = DSGrid(SPEC, p_min=1e-3, p_max=1 - 1e-3)
    b.update_cells(e)
    d.update_cells(e)
    p = float(np.float32(0.5 + 0.5 * (e.phi_o[0] - e.phi_e[0])))
    if 1e-3 < p < 1 - 1e-3:
        assert d.pignistic().flat[5] == pytest.approx(b.prob().flat[5], abs=3e-6)
        assert b.prob().flat[5] == pytest.approx(p, abs=3e-6)


# --------------------------------------------------------------------------- sequences


def test_update_sequence_applies_repeats_in_order():
    """A repeated cell gets each entry in turn: two Bayes increments, Murphy's DS sequence."""
    b, d = BayesGrid(SPEC), DSGrid(SPEC)
    idx, po, pe = [6, 2, 6], [0.4, 0.0, 0.0], [0.0, 0.3, 0.6]
    assert b.update_sequence(idx, po, pe) == 3
    assert d.update_sequence(idx, po, pe) == 3
    assert b.log_odds.flat[6] == pytest.approx(logit(0.7) + logit(0.2), abs=1e-6)
    assert b.log_odds.flat[2] == pytest.approx(logit(0.35), abs=1e-6)
    np.testing.assert_allclose(d.masses.reshape(-1, 3)[6], [0.2105, 0.4737, 0.3158], atol=1e-4)
    assert d.conflict.flat[6] == pytest.approx(0.24, abs=1e-6)
    np.testing.assert_array_equal(b.observed, d.observed)
    assert b.observed.sum() == 2


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (([1, 20], [0.1, 0.1], [0.0, 0.0]), "entry 1: index 20 is outside"),
        (([1, 2], [0.1, np.nan], [0.0, 0.0]), "entry 1 has phi_o=nan"),
        (([1], [0.7], [0.7]), "entry 0 has"),
        (([1, 2], [0.1], [0.0, 0.0]), "one length"),
        (([1.0], [0.1], [0.0]), "integers"),
    ],
)
def test_update_sequence_rejects(args, msg):
    for g in (BayesGrid(SPEC), DSGrid(SPEC)):
        with pytest.raises(ValueError, match=msg):
            g.update_sequence(*args)
        assert not g.observed.any()


def test_state_must_stay_contiguous():
    b = BayesGrid(SPEC)
    b.log_odds = np.zeros((5, 4), np.float32).T  # a view: updates would be lost
    with pytest.raises(ValueError, match="log_odds"):
        b.update_sequence([1], [0.1], [0.0])


# --------------------------------------------------------------------------- certified cells

E = 1e-3
CAP = 0.97 * E / (0.97 * E + 0.03 * (1 - E))  # Bayes' rule: clamped sensors vs the body


def test_certified_bound_by_hand():
    assert certified_bound(E, 0.97) == pytest.approx(CAP, rel=1e-12)
    assert certified_bound(0.02, 0.9) < 0.5
    for bad in ((0.031, 0.97), (0.0, 0.97), (0.01, 0.5)):
        with pytest.raises(ValueError, match=r"footprint_error|p_max"):
            certified_bound(*bad)
    with pytest.raises(ValueError, match="footprint_error"):
        BayesGrid(SPEC, p_max=0.9, footprint_error=0.2)
    with pytest.raises(ValueError, match="certified_max"):
        DSGrid(SPEC, footprint_error=0.01, certified_max=0.6)


def test_bayes_certify_shifts_the_clamp():
    g = BayesGrid(SPEC)
    assert g.certify_free([3, 3, 4]) == 2
    assert g.certify_free([3]) == 0  # once per cell
    assert g.log_odds.flat[3] == pytest.approx(logit(E), abs=1e-5)
    assert g.prob().flat[3] == pytest.approx(E, rel=1e-4)
    assert g.observed.sum() == 2
    np.testing.assert_array_equal(np.flatnonzero(g.certified), [3, 4])
    for _ in range(100):
        g.update_cells(ev([3, 4, 5], [1.0, 0.0, 1.0], [0.0, 0.9, 0.0]))
    assert g.log_odds.flat[3] == pytest.approx(logit(0.97) + logit(E), abs=1e-5)
    assert g.prob().flat[3] == pytest.approx(CAP, rel=1e-5)
    assert g.log_odds.flat[4] == pytest.approx(logit(0.12) + logit(E), abs=1e-5)
    assert g.prob().flat[5] == pytest.approx(0.97, abs=1e-6)  # not certified: usual clamp
    # Certifying a cell the sensors hold at p_max lands on the bound.
    g.certify_free([5])
    assert g.prob().flat[5] == pytest.approx(CAP, rel=1e-5)


def test_ds_certify_is_dempster_with_the_matched_mass():
    g = DSGrid(SPEC)
    assert g.certified_max == pytest.approx(CAP, rel=1e-12)
    g.update_cells(ev([6], [0.4], [0.0]))  # G = (0.4, 0, 0.6)
    assert g.certify_free([6, 7]) == 2
    f = np.array([0.0, 1 - 2 * E, 2 * E])
    np.testing.assert_allclose(g.masses.reshape(-1, 3)[7], f, atol=1e-7)
    assert g.pignistic().flat[7] == pytest.approx(E, rel=1e-4)  # = the Bayes grid's P_s
    # By hand: K = 0.4(1 − 2ε); (m_o, m_e, m_oe) = (0.4·2ε, 0.6(1 − 2ε), 0.6·2ε)/(1 − K).
    k = 0.4 * (1 - 2 * E)
    np.testing.assert_allclose(g.masses.reshape(-1, 3)[6],
                               np.array([0.8 * E, 0.6 * (1 - 2 * E), 1.2 * E]) / (1 - k),
                               atol=1e-6)
    assert g.conflict.flat[6] == pytest.approx(k, abs=1e-6)
    assert g.certify_free([6]) == 0


def test_ds_certified_cell_skips_readings_past_the_bound():
    g = DSGrid(SPEC)
    g.certify_free([0])
    cap = np.float32(g.certified_max)
    g.update_cells(ev([0], [0.5], [0.0]))  # BetP (0.5·2ε + ε·0.5)/(1 − 0.5(1 − 2ε)) ≈ 3ε: kept
    m = g.masses[0, 0].astype(np.float64)
    assert g.pignistic()[0, 0] == pytest.approx(3 * E, rel=1e-2)
    g.update_cells(ev([0], [0.98], [0.0]))  # would give BetP ≈ 0.16 > cap: dropped
    np.testing.assert_array_equal(g.masses[0, 0], m.astype(np.float32))
    k = m[1] * 0.98  # K = m_e^G·Φ_o, still recorded
    assert g.conflict[0, 0] == pytest.approx(0.5 * (1 - 2 * E) + k, rel=1e-5)
    for _ in range(1000):
        g.update_cells(ev([0], [0.5], [0.0]))
        assert g.pignistic()[0, 0] <= cap
    before = g.pignistic()[0, 0]
    g.update_cells(ev([0], [0.0], [0.9]))  # free evidence is never dropped: m_o shrinks ~10x
    assert g.pignistic()[0, 0] < 0.2 * before


def test_ds_certify_of_a_saturated_cell_restarts_from_the_footprint():
    g = DSGrid(SPEC)
    g.masses[0, 0] = (1.0, 0.0, 0.0)  # float32-saturated occupied
    g.certify_free([0])
    np.testing.assert_allclose(g.masses[0, 0], [0.0, 1 - 2 * E, 2 * E], atol=1e-7)
    assert g.conflict[0, 0] == pytest.approx(1 - 2 * E, rel=1e-6)


def test_certify_rejects_bad_indices():
    for g in (BayesGrid(SPEC), DSGrid(SPEC)):
        for bad, msg in (([3, 20], "outside"), ([-1], "outside"), ([0.5], "integers"),
                         ([[1, 2]], "1-D")):
            with pytest.raises(ValueError, match=msg):
                g.certify_free(bad)
        assert not g.observed.any()
        assert not g.certified.any()


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 19), st.floats(0, 1), st.floats(0, 1)), max_size=60),
       st.lists(st.integers(0, 19), min_size=1, max_size=8))
def test_certified_cells_stay_free_in_both(updates, cert):
    """Any sensor evidence before and after certification: both methods keep it below ½."""
    b, d = BayesGrid(SPEC), DSGrid(SPEC)
    half = len(updates) // 2
    for step, (idx, po, frac) in enumerate(updates):
        if step == half:
            b.certify_free(cert)
            d.certify_free(cert)
        e = ev([idx], [po], [(1 - po) * frac])
        b.update_cells(e)
        d.update_cells(e)
    b.certify_free(cert)
    d.certify_free(cert)
    np.testing.assert_array_equal(b.certified, d.certified)
    on = b.certified
    assert b.prob()[on].max() <= CAP + 1e-6
    assert d.pignistic()[on].max() <= np.float32(CAP)
    np.testing.assert_allclose(d.masses.sum(-1), 1.0, atol=1e-6)


def test_windows_of_grid_maps():
    b, d = BayesGrid(SPEC), DSGrid(SPEC)
    rng = np.random.default_rng(0)
    b.log_odds[...] = rng.normal(size=SPEC.shape)
    d.masses[...] = rng.dirichlet([1, 1, 1], size=SPEC.shape)
    w = (slice(1, 4), slice(0, 2))
    np.testing.assert_array_equal(b.prob(w), b.prob()[w])
    for f in ("belief", "plausibility", "pignistic"):
        np.testing.assert_array_equal(getattr(d, f)(w), getattr(d, f)()[w])
    with pytest.raises(ValueError, match="window"):
        b.prob((1, 2))


def _hammer(grid, phi_o, phi_e, n, cell=5):
    for _ in range(n):
        grid.update_cells(ev([cell], [phi_o], [phi_e]))


def test_ds_clamp_holds_betp_where_the_bayes_clamp_holds_p():
    # Fifty strong echoes: Bayes sits at p_max, DS at BetP = p_max with the
    # excess of m_o moved to ignorance; fifty clear readings: both at p_min.
    for phi_o, phi_e, bound in ((0.9, 0.0, "p_max"), (0.0, 0.9, "p_min")):
        b, d = BayesGrid(SPEC), DSGrid(SPEC)
        _hammer(b, phi_o, phi_e, 50)
        _hammer(d, phi_o, phi_e, 50)
        want = getattr(d, bound)
        assert b.prob().flat[5] == pytest.approx(getattr(b, bound), abs=1e-6)
        assert d.pignistic().flat[5] == pytest.approx(want, abs=1e-6)
        mo, me, mu = (float(v) for v in d.masses.reshape(-1, 3)[5])
        assert mo + me + mu == pytest.approx(1.0, abs=1e-6)
        assert mu > 0  # ignorance kept, so contrary evidence can still move the cell


def test_a_clamped_ds_cell_that_many_echoes_closed_reopens_under_clear_readings():
    # A doorway that a wide cone closed with 200 echoes, then seen clear close
    # up: with the clamp BetP falls below 1/2 within a handful of readings, as
    # the Bayes grid does; without it the cell rounds to (1, 0, 0) in float32
    # and no reading ever moves it.
    def readings_to_open(grid):
        _hammer(grid, 0.6, 0.0, 200)
        for k in range(1, 201):
            _hammer(grid, 0.0, 0.3, 1)
            value = grid.pignistic() if isinstance(grid, DSGrid) else grid.prob()
            if value.flat[5] < 0.5:
                return k
        return None

    bayes, ds = readings_to_open(BayesGrid(SPEC)), readings_to_open(DSGrid(SPEC))
    assert bayes is not None
    assert ds is not None
    assert ds <= 2 * bayes
    assert readings_to_open(DSGrid(SPEC, p_min=0.0, p_max=1.0)) is None


@pytest.mark.parametrize(("p_min", "p_max"), [(0.5, 0.97), (0.12, 0.5), (-0.1, 0.9),
                                              (0.1, 1.1)])
def test_ds_clamp_is_checked(p_min, p_max):
    with pytest.raises(ValueError, match="p_min"):
        DSGrid(SPEC, p_min=p_min, p_max=p_max)
