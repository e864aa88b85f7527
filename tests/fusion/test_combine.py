"""threshold, bayes_fuse, ds_combine and the DS map readers: check values and properties."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import bayes_fuse, belief, ds_combine, pignistic, plausibility, threshold
from sonarsift.fusion.combine import check_t_o

VAC = np.array([0.0, 0.0, 1.0], np.float32)


def dempster_ref(a, b):
    """Independent float64 Dempster's rule on two (m_o, m_e, m_oe) triples (eqs. (11)-(12))."""
    ao, ae, au = (float(v) for v in a)
    bo, be, bu = (float(v) for v in b)
    k = ao * be + ae * bo
    return (np.array([ao * bo + ao * bu + au * bo, ae * be + ae * bu + au * be, au * bu])
            / (1 - k), k)


@st.composite
def masses(draw, cap=0.98):
    """Valid masses away from total conflict (each focal mass <= cap)."""
    o = draw(st.floats(0.0, cap))
    e = (cap - o) * draw(st.floats(0.0, 1.0))
    m = np.array([o, e, 0.0], np.float32)
    m[2] = max(np.float32(0.0), np.float32(1.0) - m[0] - m[1])
    return m


def test_murphy_check_values():
    m, k = ds_combine([0.4, 0.0, 0.6], [0.0, 0.6, 0.4])
    assert float(k) == pytest.approx(0.24, abs=1e-6)
    np.testing.assert_allclose(m, [0.2105, 0.4737, 0.3158], atol=1e-4)
    m, k = ds_combine([0.4, 0.0, 0.6], [0.6, 0.0, 0.4])
    assert float(k) == pytest.approx(0.0, abs=1e-7)
    np.testing.assert_allclose(m, [0.76, 0.0, 0.24], atol=1e-6)


def test_total_conflict_is_yager_never_nan():
    m, k = ds_combine(np.array([[1.0, 0, 0], [0.4, 0, 0.6]]),
                      np.array([[0, 1.0, 0], [0, 0.6, 0.4]]))
    assert np.all(np.isfinite(m))
    np.testing.assert_allclose(m[0], [0, 0, 1])  # all conflict -> ignorance
    assert k[0] == pytest.approx(1.0)
    np.testing.assert_allclose(m[1], [0.2105, 0.4737, 0.3158], atol=1e-4)


def test_ds_combine_any_leading_shape_and_out():
    rng = np.random.default_rng(0)
    a = rng.dirichlet([1, 1, 1], size=(2, 3, 4)).astype(np.float32)
    b = rng.dirichlet([1, 1, 1], size=(2, 3, 4)).astype(np.float32)
    m, k = ds_combine(a, b)
    assert m.shape == (2, 3, 4, 3)
    assert k.shape == (2, 3, 4)
    assert m.dtype == np.float32
    ref, kr = dempster_ref(a[1, 2, 3], b[1, 2, 3])
    np.testing.assert_allclose(m[1, 2, 3], ref, atol=2e-6)
    assert k[1, 2, 3] == pytest.approx(kr, abs=1e-6)
    out = np.empty_like(a)
    kout = np.empty(a.shape[:-1], np.float32)
    m2, k2 = ds_combine(a, b, out=out, conflict_out=kout)
    assert m2 is out
    assert k2 is kout
    np.testing.assert_array_equal(out, m)


@pytest.mark.parametrize(
    ("m1", "m2", "msg"),
    [
        (np.zeros((4, 2)), np.zeros((4, 2)), "last axis 3"),
        (np.tile(VAC, (4, 1)), np.tile(VAC, (5, 1)), "differ in shape"),
        ([0.5, 0.6, 0.0], VAC, "sum to 1"),
        ([np.nan, 0.0, 1.0], VAC, "not a mass"),
        (VAC, [-0.1, 0.1, 1.0], "m2"),
    ],
)
def test_ds_combine_rejects(m1, m2, msg):
    with pytest.raises(ValueError, match=msg):
        ds_combine(m1, m2)


def test_mass_tolerance_is_1e4():
    ds_combine([0.3, 0.3, 0.40009], VAC)  # within 1e-4
    with pytest.raises(ValueError, match=r"1e-04|0\.0001"):
        ds_combine([0.3, 0.3, 0.4003], VAC)


@settings(max_examples=150, deadline=None)
@given(a=masses(), b=masses())
def test_commutative_and_matches_reference(a, b):
    m1, k1 = ds_combine(a, b)
    m2, k2 = ds_combine(b, a)
    np.testing.assert_allclose(m1, m2, atol=1e-6)
    assert float(k1) == pytest.approx(float(k2), abs=1e-7)
    ref, _kr = dempster_ref(a, b)
    np.testing.assert_allclose(m1, ref, atol=1e-4)  # float32 vs float64; 1 - K >= 0.04 here
    assert np.all(m1 >= 0)
    assert np.all(m1 <= 1)
    assert float(m1.sum()) == pytest.approx(1, abs=1e-6)


@settings(max_examples=150, deadline=None)
@given(a=masses(0.9), b=masses(0.9), c=masses(0.9))
def test_associative(a, b, c):
    ab, _ = ds_combine(a, b)
    left, _ = ds_combine(ab, c)
    bc, _ = ds_combine(b, c)
    right, _ = ds_combine(a, bc)
    np.testing.assert_allclose(left, right, atol=2e-5)


@settings(max_examples=100, deadline=None)
@given(a=masses(1.0))
def test_vacuous_identity(a):
    m, k = ds_combine(a, VAC)
    np.testing.assert_allclose(m, a, atol=1e-7)
    assert float(k) == 0.0


@settings(max_examples=100, deadline=None)
@given(a=masses(1.0))
def test_belief_pignistic_plausibility_order(a):
    bel, bet, pl = float(belief(a)), float(pignistic(a)), float(plausibility(a))
    assert bel <= bet + 1e-7
    assert bet <= pl + 1e-7
    assert bet == pytest.approx(a[0] + a[2] / 2, abs=1e-7)


def test_pignistic_of_vacuous_is_half():
    assert float(pignistic(VAC)) == 0.5
    with pytest.raises(ValueError, match="last axis 3"):
        pignistic(np.zeros((3, 2)))


# ----------------------------------------------------------------- Bayes fusion


def test_threshold_check_values():
    t = 0.7
    assert float(threshold(0.5, t)) == pytest.approx(0.5)
    assert float(threshold(t, t)) == pytest.approx(1.0)
    assert float(threshold(0.8, t)) == 1.0
    assert float(threshold(0.3, t)) == pytest.approx(0.3)
    # Hand-computed middle branch: (0.6 + 0.7 - 1)/(1.4 - 1) = 0.75.
    assert float(threshold(0.6, t)) == pytest.approx(0.75)


@pytest.mark.parametrize("t_o", [0.5, 0.2, 1.01, float("nan"), "high", None])
def test_threshold_bad_t_o(t_o):
    with pytest.raises(ValueError, match="t_o"):
        threshold(0.5, t_o)
    with pytest.raises(ValueError, match="t_o"):
        bayes_fuse(0.5, 0.5, t_o)
    with pytest.raises(ValueError, match="t_o"):
        check_t_o(t_o)


def test_check_t_o_accepts_the_open_closed_interval():
    assert check_t_o(1) == 1.0
    assert check_t_o(np.float32(0.75)) == 0.75
    assert isinstance(check_t_o(1), float)


def test_bad_probability():
    with pytest.raises(ValueError, match="probabilities"):
        threshold([0.5, 1.2], 0.6)
    with pytest.raises(ValueError, match="probabilities"):
        bayes_fuse(np.nan, 0.5, 0.6)


@settings(max_examples=150, deadline=None)
@given(p=st.floats(0, 1), q=st.floats(0, 1), t=st.floats(0.501, 1.0))
def test_threshold_monotone(p, q, t):
    lo, hi = min(p, q), max(p, q)
    assert float(threshold(lo, t)) <= float(threshold(hi, t)) + 1e-7


def test_bayes_fuse_check_values():
    assert float(bayes_fuse(0.5, 0.5, 0.6)) == pytest.approx(0.5)  # printed eq. (5) gave 0.25
    # Rule 1: either thresholded value 1 -> 1, including the 0/0 case (1, 0).
    assert float(bayes_fuse(0.9, 0.0, 0.6)) == 1.0
    assert float(bayes_fuse(0.0, 0.0, 0.6)) == 0.0
    # Hand-computed: 0.3*0.4 / (0.12 + 0.7*0.6) = 0.12/0.54.
    assert float(bayes_fuse(0.3, 0.4, 0.6)) == pytest.approx(0.12 / 0.54, abs=1e-6)


@settings(max_examples=150, deadline=None)
@given(p=st.floats(0, 1), q=st.floats(0, 1), t=st.floats(0.501, 1.0))
def test_bayes_fuse_symmetric_half_neutral(p, q, t):
    assert float(bayes_fuse(p, q, t)) == pytest.approx(float(bayes_fuse(q, p, t)), abs=1e-6)
    assert float(bayes_fuse(p, 0.5, t)) == pytest.approx(float(threshold(p, t)), abs=1e-6)
    f = float(bayes_fuse(p, q, t))
    assert 0.0 <= f <= 1.0
