"""Map metrics and Mapper scores against hand-computed answers and brute-force definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import (
    GridSpec,
    Landmarks,
    Mapper,
    SonarModel,
    SonarScan,
    ds_combine,
    map_metrics,
    score_mapper,
)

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


# ----------------------------------------------------------------- score_mapper

WALL_SPEC = GridSpec(origin=(-1.0, -1.5), resolution=0.1, shape=(30, 45))  # x −1..3.5
WALL_X = 2.5


def _wall_mapper() -> tuple[Mapper, np.ndarray]:
    """A Mapper fed sonar scans and one landmark frame of the wall x = WALL_X."""
    truth = np.zeros(WALL_SPEC.shape, bool)
    truth[:, 35:] = True  # cells with centres x ≥ 2.55; the wall face lies at x = 2.5
    mapper = Mapper(WALL_SPEC, sonar_model=SonarModel())
    aperture = math.radians(25.0)
    for t, y in enumerate(np.linspace(-0.8, 0.8, 5)):
        angles = np.radians([-20.0, 0.0, 20.0, 180.0])
        poses = [(0.0, y, a) for a in angles]
        # Straight ahead the echo comes from the wall's nearest point; the
        # backward beam sees nothing within range.
        ranges = [WALL_X / math.cos(max(abs(a) - aperture / 2, 0.0)) if abs(a) < 1 else 3.0
                  for a in angles]
        mapper.add_scan(SonarScan(ranges, poses, aperture, 0.1, 3.0,
                                  no_echo=[abs(a) > 1 for a in angles], time=0.1 * t))
    pts = np.column_stack([np.full(7, WALL_X + 0.02), np.linspace(-0.6, 0.6, 7), np.full(7, 0.4)])
    cov = np.tile(np.eye(3) * 0.03**2, (7, 1, 1))
    mapper.add_landmarks(Landmarks(pts, cov, camera=(0.0, 0.0, 0.4)))
    return mapper, truth


def test_score_mapper_scores_every_variant_over_its_sensors_cells():
    mapper, truth = _wall_mapper()
    got = score_mapper(mapper, truth)
    names = [f"{m}_{s}" for m in ("bayes", "ds") for s in ("sonar", "sift", "fused")]
    assert list(got) == names
    masses = {"sonar": mapper.ds_sonar.masses, "sift": mapper.ds_sift.masses,
              "fused": ds_combine(mapper.ds_sonar.masses, mapper.ds_sift.masses)[0]}
    conflict = {"sonar": mapper.ds_sonar.conflict, "sift": mapper.ds_sift.conflict,
                "fused": ds_combine(mapper.ds_sonar.masses, mapper.ds_sift.masses)[1]}
    seen = {"sonar": mapper.bayes_sonar.observed, "sift": mapper.bayes_sift.observed}
    seen["fused"] = seen["sonar"] | seen["sift"]
    maps = mapper.maps()
    for name in names:
        method, sensors = name.split("_")
        mask = seen[sensors]
        assert mask.any()
        p, y = maps[name][mask].astype(np.float64), truth[mask]
        entry = got[name]
        assert entry["n_observed"] == mask.sum()
        assert entry["brier"] == pytest.approx(np.mean((p - y) ** 2), abs=1e-12)
        assert entry["coverage"] == pytest.approx((mask & ~truth).sum() / (~truth).sum())
        if method == "ds":
            assert entry["mean_ignorance"] == pytest.approx(masses[sensors][..., 2][mask].mean())
            assert entry["mean_conflict"] == pytest.approx(conflict[sensors][mask].mean())
        else:
            assert "mean_ignorance" not in entry
            assert "mean_conflict" not in entry


def test_score_mapper_takes_the_maps_sensor_sets_and_cells_it_is_given():
    mapper, truth = _wall_mapper()
    maps = dict(mapper.maps())
    maps["bayes_sonar"] = np.full(WALL_SPEC.shape, 0.5, np.float32)
    got = score_mapper(mapper, truth, maps=maps, sensors=("sonar",))
    assert list(got) == ["bayes_sonar", "ds_sonar"]
    assert got["bayes_sonar"]["brier"] == 0.25  # the all-½ map, whatever the cells
    # Another scoring protocol: its own cells per sensor set.
    column = np.zeros(WALL_SPEC.shape, bool)
    column[:, 20] = True  # x = 1.05: free, and seen by the sonar
    none = np.zeros(WALL_SPEC.shape, bool)
    got = score_mapper(mapper, truth, sensors=("sonar", "fused"),
                       cells={"sonar": column, "fused": none})
    assert got["ds_sonar"]["n_observed"] == WALL_SPEC.shape[0]
    p = mapper.ds_sonar.pignistic()[column].astype(np.float64)
    assert got["ds_sonar"]["brier"] == pytest.approx(np.mean(p**2), abs=1e-12)
    assert got["ds_sonar"]["mean_ignorance"] == pytest.approx(
        mapper.ds_sonar.masses[..., 2][column].mean())
    assert got["ds_fused"]["n_observed"] == 0
    assert got["ds_fused"]["coverage"] == 0.0
    assert math.isnan(got["ds_fused"]["mean_ignorance"])
    assert math.isnan(got["ds_fused"]["mean_conflict"])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sensors": ("lidar",)}, "sensors"),
        ({"sensors": ()}, "sensors"),
        ({"sensors": ("sonar", "sift"), "cells": {"sonar": np.ones((30, 45), bool)}},
         "no mask for"),
        ({"sensors": ("sonar",), "cells": {"sonar": np.ones((3, 3), bool)}}, "shape"),
        ({"sensors": ("sonar",), "cells": {"sonar": np.full((30, 45), 0.5)}}, "bool"),
    ],
)
def test_score_mapper_bad_input(kwargs, message):
    mapper, truth = _wall_mapper()
    with pytest.raises(ValueError, match=message):
        score_mapper(mapper, truth, **kwargs)
