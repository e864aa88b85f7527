"""Map metrics against hand-computed answers and brute-force definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import map_metrics

TRUTH = np.array([[True, False, False],
                  [False, True, False]])


def test_perfect_map():
    m = map_metrics(TRUTH.astype(float), TRUTH)
    assert m["brier"] == 0.0
    assert m["auc"] == 1.0
    assert m["balanced_accuracy"] == 1.0
    assert m["iou_occupied"] == 1.0
    assert m["coverage"] == 1.0
    assert m["n_observed"] == 6
    # p clipped to 1e-6: each cell costs -ln(1 - 1e-6)
    assert m["cross_entropy"] == pytest.approx(-math.log1p(-1e-6), rel=1e-9)


def test_all_half_map():
    m = map_metrics(np.full(TRUTH.shape, 0.5), TRUTH)
    assert m["brier"] == 0.25
    assert m["cross_entropy"] == pytest.approx(math.log(2.0))
    assert m["auc"] == 0.5  # every pair tied
    # p > 0.5 never holds: everything predicted free -> TPR 0, TNR 1
    assert m["balanced_accuracy"] == 0.5
    assert m["iou_occupied"] == 0.0


def test_inverted_map():
    m = map_metrics((~TRUTH).astype(float), TRUTH)
    assert m["brier"] == 1.0
    assert m["auc"] == 0.0
    assert m["balanced_accuracy"] == 0.0
    assert m["iou_occupied"] == 0.0
    assert m["cross_entropy"] == pytest.approx(-math.log(1e-6), rel=1e-9)


def test_hand_computed_case():
    truth = np.array([True, True, False, False, False])
    prob = np.array([0.9, 0.4, 0.4, 0.2, 0.6])
    m = map_metrics(prob, truth)
    assert m["brier"] == pytest.approx((0.01 + 0.36 + 0.16 + 0.04 + 0.36) / 5)
    ce = -(math.log(0.9) + math.log(0.4) + math.log(0.6) + math.log(0.8) + math.log(0.4)) / 5
    assert m["cross_entropy"] == pytest.approx(ce)
    # pairs (occupied, free): 0.9 beats all 3; 0.4 ties 0.4, beats 0.2, loses to 0.6
    assert m["auc"] == pytest.approx((3 + 0.5 + 1) / 6)
    # predicted occupied: 0.9 and 0.6 -> TP 1 of 2, TN 2 of 3
    assert m["balanced_accuracy"] == pytest.approx(0.5 * (1 / 2 + 2 / 3))
    # intersection {0}, union {0, 1, 4}
    assert m["iou_occupied"] == pytest.approx(1 / 3)


def test_observed_mask_and_coverage():
    truth = np.array([[True, False, False, False]])
    prob = np.array([[1.0, 0.0, np.nan, 0.9]])  # NaN only where unobserved
    observed = np.array([[True, True, False, True]])
    m = map_metrics(prob, truth, observed)
    assert m["n_observed"] == 3
    assert m["brier"] == pytest.approx(0.81 / 3)
    assert m["coverage"] == pytest.approx(2 / 3)  # free cells 1, 2, 3; 1 and 3 observed
    free = np.array([[False, True, True, False]])
    assert map_metrics(prob, truth, observed, free_space=free)["coverage"] == 0.5


def test_single_class_and_empty():
    truth = np.zeros((2, 2), bool)
    m = map_metrics(np.full((2, 2), 0.2), truth)
    assert math.isnan(m["auc"])
    assert math.isnan(m["balanced_accuracy"])
    assert math.isnan(m["iou_occupied"])  # nothing predicted, nothing true
    assert m["brier"] == pytest.approx(0.04)
    m = map_metrics(np.full((2, 2), 0.2), truth, np.zeros((2, 2), bool))
    assert m["n_observed"] == 0
    assert m["coverage"] == 0.0
    assert all(math.isnan(m[k]) for k in ("brier", "cross_entropy", "auc"))
    m = map_metrics(np.full((2, 2), 0.2), np.ones((2, 2), bool))
    assert math.isnan(m["coverage"])  # no free space to cover


@pytest.mark.parametrize(
    ("prob", "truth", "kwargs", "message"),
    [
        (np.zeros((2, 3)), np.zeros((3, 2), bool), {}, "shape"),
        (np.full((2, 2), np.nan), np.zeros((2, 2), bool), {}, "NaN"),
        (np.full((2, 2), 1.5), np.zeros((2, 2), bool), {}, r"\[0, 1\]"),
        (np.zeros((2, 2)), np.full((2, 2), 0.5), {}, "truth must be bool"),
        (np.zeros((2, 2)), np.zeros((2, 2), bool), {"observed": np.zeros(4, bool)}, "observed"),
        (np.zeros((2, 2)), np.zeros((2, 2), bool), {"free_space": np.ones((2, 2)) * 2},
         "free_space"),
        (np.array([["a", "b"]]), np.zeros((1, 2), bool), {}, "numeric"),
    ],
)
def test_bad_input(prob, truth, kwargs, message):
    with pytest.raises(ValueError, match=message):
        map_metrics(prob, truth, **kwargs)


def _auc_pairs(p: np.ndarray, y: np.ndarray) -> float:
    pos, neg = p[y], p[~y]
    wins = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return wins / (pos.size * neg.size)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 60), levels=st.integers(2, 12))
def test_auc_matches_pair_counting(seed, n, levels):
    rng = np.random.default_rng(seed)
    y = rng.random(n) < 0.4
    y[0], y[1] = True, False  # both classes present
    p = rng.integers(0, levels, n) / (levels - 1)  # few levels: many ties
    m = map_metrics(p, y)
    assert m["auc"] == pytest.approx(_auc_pairs(p, y), abs=1e-12)
    # Brier and balanced accuracy by their definitions, too.
    assert m["brier"] == pytest.approx(np.mean((p - y) ** 2), abs=1e-12)
    pred = p > 0.5
    bal = 0.5 * ((pred & y).sum() / y.sum() + (~pred & ~y).sum() / (~y).sum())
    assert m["balanced_accuracy"] == pytest.approx(bal, abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_auc_invariant_to_monotone_transform(seed):
    rng = np.random.default_rng(seed)
    y = rng.random(50) < 0.5
    y[:2] = (True, False)
    p = rng.random(50)
    assert map_metrics(p, y)["auc"] == pytest.approx(map_metrics(p**3, y)["auc"], abs=1e-12)
