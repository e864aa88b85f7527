"""The fusion rules (T_o, log-odds, Dempster, discounted), their config, the DS map readers."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import (
    BAYES_RULES,
    DS_RULES,
    FusionConfig,
    bayes_fuse,
    belief,
    discount,
    discounted_combine,
    ds_combine,
    logodds_fuse,
    pignistic,
    plausibility,
    threshold,
)
from sonarsift.fusion.combine import check_reliability, check_t_o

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


# ----------------------------------------------------------------- log-odds sum


def logit(p):
    return math.log(p / (1.0 - p))


def sigmoid(x):
    return 1.0 / (1.0 + math.exp(-x))


def test_logodds_check_values():
    # Odds multiply: 4 x 1/2 = 2.
    assert float(np.exp(logodds_fuse([math.log(4.0)], [math.log(0.5)])[0])) == pytest.approx(2.0)
    # Bayes' rule for two independent sources with a prior 1/2, written in probabilities.
    p, q = 0.8, 0.3
    want = p * q / (p * q + (1 - p) * (1 - q))
    assert sigmoid(float(logodds_fuse(logit(p), logit(q)))) == pytest.approx(want, abs=1e-12)
    # Weights scale each source's evidence: 0.5 log 4 + log 1/2 = 0, i.e. P = 1/2.
    assert float(logodds_fuse(math.log(4.0), math.log(0.5), weights=(0.5, 1.0))) == \
        pytest.approx(0.0, abs=1e-12)
    # The common part (prior, shared evidence) counts once: O = O1 O2 / O0.
    p0 = 0.2
    got = float(logodds_fuse(logit(0.6), logit(0.7), common=logit(p0)))
    odds = (0.6 / 0.4) * (0.7 / 0.3) / (p0 / (1 - p0))
    assert math.exp(got) == pytest.approx(odds, rel=1e-12)
    # Bounds clip the evidence part, then the common part is added back.
    got = logodds_fuse([3.0, -3.0, 0.5], [3.0, -3.0, 0.25], common=-1.0, bounds=(-2.0, 3.5))
    np.testing.assert_allclose(got, [3.5 - 1.0, -2.0 - 1.0, 2.75 - 1.0])


def test_t_o_rule_lets_one_sensor_overrule_the_other():
    """One sonar sure of a wall (0.95 > T_o), SIFT as sure of free space (0.05)."""
    assert float(bayes_fuse(0.95, 0.05, 0.9)) == 1.0  # rule 1: the confident "occupied" wins
    # The log-odds sum weighs both: odds 19 and 1/19 cancel.
    assert sigmoid(float(logodds_fuse(logit(0.95), logit(0.05)))) == pytest.approx(0.5)


lo_floats = st.floats(-20.0, 20.0)


@settings(max_examples=150, deadline=None)
@given(a=lo_floats, b=lo_floats, c=lo_floats)
def test_logodds_commutative_associative_half_identity(a, b, c):
    assert logodds_fuse(a, b) == logodds_fuse(b, a)
    left = logodds_fuse(logodds_fuse(a, b), c)
    right = logodds_fuse(a, logodds_fuse(b, c))
    assert float(left) == pytest.approx(float(right), abs=1e-12)
    assert logodds_fuse(a, 0.0) == a  # P = 1/2 (log-odds 0) is the identity
    # A zero weight drops that source; unit weights are the plain sum.
    assert logodds_fuse(a, b, weights=(0.0, 1.0)) == b
    assert logodds_fuse(a, b, weights=(1.0, 1.0)) == logodds_fuse(a, b)


@settings(max_examples=100, deadline=None)
@given(a=lo_floats, b=lo_floats, c=lo_floats, w1=st.floats(0, 1), w2=st.floats(0, 1))
def test_logodds_common_part_counts_once_and_bounds_hold(a, b, c, w1, w2):
    # Both sources hold the common part c: fusing (a + c, b + c) gives a-and-b plus c once.
    got = float(logodds_fuse(a + c, b + c, weights=(w1, w2), common=c))
    assert got == pytest.approx(w1 * a + w2 * b + c, abs=1e-9)
    clipped = float(logodds_fuse(a + c, b + c, weights=(w1, w2), common=c, bounds=(-2.0, 3.5)))
    assert -2.0 + c - 1e-9 <= clipped <= 3.5 + c + 1e-9


@pytest.mark.parametrize(
    ("kwargs", "msg"),
    [
        ({"l1": [np.nan], "l2": [0.0]}, "l1 must be finite"),
        ({"l1": [0.0], "l2": [np.inf]}, "l2 must be finite"),
        ({"l1": [0.0, 1.0], "l2": [0.0, 1.0, 2.0]}, "do not broadcast"),
        ({"l1": 0.0, "l2": 0.0, "weights": (1.5, 1.0)}, "weights of sonar must be in"),
        ({"l1": 0.0, "l2": 0.0, "weights": (1.0,)}, "two factors"),
        ({"l1": 0.0, "l2": 0.0, "bounds": (1.0, -1.0)}, "lo < hi"),
        ({"l1": 0.0, "l2": 0.0, "bounds": "wide"}, "bounds"),
        ({"l1": 0.0, "l2": 0.0, "common": np.nan}, "common must be finite"),
    ],
)
def test_logodds_fuse_rejects(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        logodds_fuse(kwargs.pop("l1"), kwargs.pop("l2"), **kwargs)


# ----------------------------------------------------------------- discounting


def matched(p):
    """The mass of one reading whose Bayes probability is p: BetP = p, one focal element."""
    return np.array([max(0.0, 2 * p - 1), max(0.0, 1 - 2 * p), 1 - abs(2 * p - 1)], np.float32)


def test_discount_check_values():
    np.testing.assert_allclose(discount([0.6, 0.1, 0.3], 0.5), [0.3, 0.05, 0.65], atol=1e-7)
    np.testing.assert_allclose(discount([0.6, 0.1, 0.3], 0.0), [0.0, 0.0, 1.0])
    m = np.array([[0.6, 0.1, 0.3], [0.0, 0.9, 0.1]], np.float32)
    np.testing.assert_array_equal(discount(m, 1.0), m)
    # Murphy's pair, each source trusted 0.5: (0.2, 0, 0.8) with (0, 0.3, 0.7).
    got, k = discounted_combine([0.4, 0.0, 0.6], [0.0, 0.6, 0.4], (0.5, 0.5))
    ref, kr = dempster_ref([0.2, 0.0, 0.8], [0.0, 0.3, 0.7])
    assert float(k) == pytest.approx(0.06, abs=1e-7) == pytest.approx(kr)
    np.testing.assert_allclose(got, ref, atol=1e-6)


@settings(max_examples=150, deadline=None)
@given(m=masses(1.0), alpha=st.floats(0.0, 1.0))
def test_discount_stays_on_the_simplex(m, alpha):
    d = discount(m, alpha)
    assert d.dtype == np.float32
    assert np.all(d >= 0)
    assert np.all(d <= 1)
    assert float(d.sum(dtype=np.float64)) == pytest.approx(1.0, abs=1e-6)
    # Belief and plausibility of "occupied" both move towards 1/2's interval [0, 1].
    assert float(belief(d)) <= float(belief(m)) + 1e-7
    assert float(plausibility(d)) >= float(plausibility(m)) - 1e-7


@settings(max_examples=150, deadline=None)
@given(p=st.floats(0.0, 1.0), alpha=st.floats(0.0, 1.0))
def test_betp_of_a_discounted_source(p, alpha):
    m = matched(p)
    assert float(pignistic(m)) == pytest.approx(p, abs=1e-6)
    assert float(pignistic(discount(m, alpha))) == pytest.approx(alpha * (p - 0.5) + 0.5, abs=1e-6)
    # Combined with a vacuous second source, the same.
    got, k = discounted_combine(m, VAC, (alpha, 1.0))
    assert float(pignistic(got)) == pytest.approx(alpha * (p - 0.5) + 0.5, abs=1e-6)
    assert float(k) == 0.0


@settings(max_examples=150, deadline=None)
@given(a=masses(), b=masses(), alpha=st.floats(0.0, 1.0), beta=st.floats(0.0, 1.0))
def test_discounted_combine_limits(a, b, alpha, beta):
    # alpha = 1 for both: Dempster's rule, bit for bit.
    m1, k1 = ds_combine(a, b)
    m2, k2 = discounted_combine(a, b, (1.0, 1.0))
    np.testing.assert_array_equal(m1, m2)
    np.testing.assert_array_equal(k1, k2)
    # A source trusted 0 is ignored: the other comes out (discounted by its own factor).
    m3, k3 = discounted_combine(a, b, (alpha, 0.0))
    np.testing.assert_allclose(m3, discount(a, alpha), atol=1e-6)
    assert float(k3) == 0.0
    m4, _ = discounted_combine(a, b, (0.0, beta))
    np.testing.assert_allclose(m4, discount(b, beta), atol=1e-6)
    # The conflict scales with both factors: K' = alpha beta K.
    _, k5 = discounted_combine(a, b, (alpha, beta))
    assert float(k5) == pytest.approx(alpha * beta * float(k1), abs=1e-6)
    # Commutative with the factors swapped along.
    m6, _ = discounted_combine(b, a, (beta, alpha))
    m7, _ = discounted_combine(a, b, (alpha, beta))
    np.testing.assert_allclose(m6, m7, atol=1e-6)


@settings(max_examples=150, deadline=None)
@given(p=st.floats(0.001, 0.999), alpha=st.floats(0.0, 1.0))
def test_weighted_logodds_against_discounting_one_source(p, alpha):
    """The documented correspondence: equal at alpha in {0, 1}, else Bayes is the surer one.

    One source of probability p and matched masses, the other neutral. Shafer's
    discounting gives BetP = alpha (p - 1/2) + 1/2; the weighted log-odds sum gives
    sigmoid(alpha logit p). Both keep the side of 1/2, and since sigmoid - 1/2 is
    concave for positive log-odds the weighted sum lies between the discounted BetP
    and p.
    """
    ds = float(pignistic(discounted_combine(matched(p), VAC, (alpha, 1.0))[0]))
    bayes = sigmoid(float(logodds_fuse(logit(p), 0.0, weights=(alpha, 1.0))))
    for a_exact in (0.0, 1.0):
        d0 = float(pignistic(discounted_combine(matched(p), VAC, (a_exact, 1.0))[0]))
        b0 = sigmoid(float(logodds_fuse(logit(p), 0.0, weights=(a_exact, 1.0))))
        assert d0 == pytest.approx(b0, abs=1e-6)
    lo, hi = sorted((0.5, p))
    assert lo - 1e-6 <= ds <= hi + 1e-6
    assert lo - 1e-9 <= bayes <= hi + 1e-9
    assert abs(bayes - 0.5) >= abs(ds - 0.5) - 1e-6


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan"), "high", None, True])
def test_reliability_must_be_in_unit_interval(bad):
    with pytest.raises(ValueError, match="alpha"):
        discount(VAC, bad)
    with pytest.raises(ValueError, match="reliability"):
        check_reliability(bad)
    with pytest.raises(ValueError, match="reliability of sift"):
        discounted_combine(VAC, VAC, (1.0, bad))


def test_discount_rejects_bad_masses():
    with pytest.raises(ValueError, match="discount: m"):
        discount([0.5, 0.6, 0.0], 0.5)
    with pytest.raises(ValueError, match="m2"):
        discounted_combine(VAC, [0.5, 0.6, 0.0], (0.5, 0.5))
    with pytest.raises(ValueError, match="differ in shape"):
        discounted_combine(np.tile(VAC, (2, 1)), VAC, (0.5, 0.5))


# ----------------------------------------------------------------- FusionConfig


def test_fusion_config_defaults_are_the_papers_rules():
    cfg = FusionConfig()
    assert (cfg.bayes, cfg.ds, cfg.t_o, cfg.reliability) == ("t_o", "dempster", 0.9, (1.0, 1.0))
    assert BAYES_RULES == ("t_o", "logodds", "weighted_logodds")
    assert DS_RULES == ("dempster", "discounted")
    with pytest.raises(AttributeError):
        cfg.bayes = "logodds"  # frozen


def test_fusion_config_factors_reach_only_the_rules_that_use_them():
    rel = (0.8, 0.6)
    assert FusionConfig("weighted_logodds", "dempster", reliability=rel).weights == rel
    assert FusionConfig("weighted_logodds", "dempster", reliability=rel).alphas == (1.0, 1.0)
    assert FusionConfig("logodds", "discounted", reliability=rel).weights == (1.0, 1.0)
    assert FusionConfig("logodds", "discounted", reliability=rel).alphas == rel
    assert FusionConfig("t_o", "discounted", reliability=[1, 0]).reliability == (1.0, 0.0)


def test_fusion_config_round_trips_through_a_dict():
    cfg = FusionConfig("weighted_logodds", "discounted", t_o=0.8, reliability=(0.7, 0.9))
    d = cfg.to_dict()
    assert d == {"bayes": "weighted_logodds", "ds": "discounted", "t_o": 0.8,
                 "reliability": [0.7, 0.9]}
    assert FusionConfig.from_dict(d) == cfg
    assert FusionConfig.from_dict({}) == FusionConfig()
    assert "weighted_logodds" in cfg.describe()
    assert "sift 0.9" in cfg.describe()


@pytest.mark.parametrize(
    ("kwargs", "msg"),
    [
        ({"bayes": "mean"}, "t_o, logodds, weighted_logodds"),
        ({"ds": "yager"}, "dempster, discounted"),
        ({"bayes": 3}, "Bayes fusion rule"),
        ({"t_o": 0.4}, "t_o"),
        ({"reliability": (0.5, 1.2)}, "reliability of sift"),
        ({"reliability": 0.5}, "two factors"),
        ({"reliability": "0.5,0.5"}, "two factors"),
    ],
)
def test_fusion_config_rejects(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        FusionConfig(**kwargs)


def test_fusion_config_from_dict_rejects():
    with pytest.raises(ValueError, match=r"unknown fusion setting.*alpha.*known: bayes"):
        FusionConfig.from_dict({"alpha": 0.5})
    with pytest.raises(ValueError, match="object"):
        FusionConfig.from_dict(["t_o"])
    with pytest.raises(ValueError, match="dempster, discounted"):
        FusionConfig.from_dict({"ds": "average"})
