"""Tests of the stereo match gates: epipolar-band search, cross-check, uniqueness, patch check.

Descriptors and keypoints are made in the test where the right answer is known by
construction (a look-alike on another row, a right keypoint claimed twice, a texture that
repeats along the epipolar line); the settings' effect on real SIFT pairs is checked against
OpenCV's brute-force matcher and a naive mutual-nearest-neighbour loop.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import StereoConfig, detect_landmarks
from sonarsift.fusion.stereo import patch_consistency, ratio_matches

H, W = 240, 320
FX = FY = 300.0
INTR = (FX, FY, 160.0, 120.0)
B = 0.1
WIDE = dict(z_lo=-math.inf, z_hi=math.inf)
#: The matcher before 0.2.0: nearest neighbour over the whole right image, gates after.
LEGACY = StereoConfig(epipolar_search=False, cross_check=False, uniqueness="off",
                      patch_check=0, **WIDE)


def texture(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Multi-scale blob noise (uint8): plenty of SIFT keypoints, none repeated."""
    img = np.zeros((h, w))
    for s in (4, 8, 16):
        small = rng.random((h // s + 2, w // s + 2))
        img += cv2.resize(small, (w + 2 * s, h + 2 * s), interpolation=cv2.INTER_CUBIC)[:h, :w]
    img -= img.min()
    return (255 * img / img.max()).astype(np.uint8)


def band_mask(pl: np.ndarray, pr: np.ndarray, max_row: float, d_min: float, d_max: float):
    """The candidate mask written out pair by pair (independent of the vectorised one)."""
    out = np.zeros((len(pl), len(pr)), bool)
    for i, (ul, vl) in enumerate(pl):
        for j, (ur, vr) in enumerate(pr):
            out[i, j] = abs(vl - vr) <= max_row and d_min <= ul - ur <= d_max
    return out


def unit(rng: np.random.Generator, n: int, dim: int = 32) -> np.ndarray:
    """Random integer descriptors (as SIFT's), far apart from each other."""
    return rng.integers(0, 256, (n, dim)).astype(np.float32)


# ------------------------------------------------------------------ ratio test in the band


def test_look_alike_off_the_epipolar_line_kills_the_global_ratio_test_only() -> None:
    # One left feature A at (100, 50). The right image holds its true partner (A, slightly
    # perturbed) at d = 15 on the same row, and a look-alike of A as close to it 70 rows
    # down (another panel of the same repeated texture), plus unrelated clutter. Over the
    # whole image the ratio test sees two equally good candidates and rejects; among the
    # candidates the rectified geometry allows, the partner is the only one and is kept.
    rng = np.random.default_rng(0)
    a = unit(rng, 1)
    clutter = unit(rng, 6)
    partner, copy = a.copy(), a.copy()
    partner[0, :4] += 3.0
    copy[0, 4:8] += 3.0
    dl = a
    dr = np.vstack([partner, copy, clutter])
    pl = np.array([[100.0, 50.0]])
    pr = np.vstack([[85.0, 50.2], [85.0, 120.0], rng.uniform(0, 300, (6, 2))])
    qi, _ = ratio_matches(dl, dr, 0.75)
    assert qi.size == 0
    allowed = band_mask(pl, pr, 1.0, 1.0, 200.0)
    qi, ti = ratio_matches(dl, dr, 0.75, allowed=allowed)
    assert qi.tolist() == [0]
    assert ti.tolist() == [0]


def test_band_ratio_test_rejects_repeats_along_the_epipolar_line() -> None:
    # The same feature twice on its own row at two allowed disparities: ambiguous.
    rng = np.random.default_rng(1)
    a = unit(rng, 1)
    twins = np.vstack([a, a])
    twins[0, 0] += 2.0
    twins[1, 1] += 2.0  # equally far from A
    dr = np.vstack([twins, unit(rng, 3)])
    pr = np.array([[85.0, 50.0], [60.0, 50.0], [10.0, 10.0], [20.0, 200.0], [250.0, 50.0]])
    allowed = band_mask(np.array([[100.0, 50.0]]), pr, 1.0, 1.0, 200.0)
    assert allowed[0].tolist() == [True, True, False, False, False]
    qi, _ = ratio_matches(a, dr, 0.75, allowed=allowed)
    assert qi.size == 0


def test_no_candidate_in_the_band_means_no_match() -> None:
    rng = np.random.default_rng(2)
    dl, dr = unit(rng, 3), unit(rng, 4)
    allowed = np.zeros((3, 4), bool)
    qi, ti = ratio_matches(dl, dr, 0.75, allowed=allowed)
    assert qi.size == ti.size == 0
    # A single right keypoint is enough when the band leaves one candidate.
    qi, ti = ratio_matches(dl[:1], dl[:1] + 2.0, 0.75, allowed=np.ones((1, 1), bool))
    assert qi.tolist() == [0]
    assert ti.tolist() == [0]


def test_all_true_mask_equals_no_mask() -> None:
    rng = np.random.default_rng(3)
    dl, dr = unit(rng, 40, 128), unit(rng, 50, 128)
    dr[:20] = dl[:20] + rng.integers(-3, 4, (20, 128))
    a = ratio_matches(dl, dr, 0.75)
    b = ratio_matches(dl, dr, 0.75, allowed=np.ones((40, 50), bool))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


# ------------------------------------------------------------------ cross-check, uniqueness


def claimed_twice():
    """Left 0 and left 1 both pick right 0; left 1 is the closer (distance 5 against 10)."""
    dl = np.zeros((2, 16), np.float32)
    dl[:, 0] = (10.0, 5.0)
    dr = np.vstack([np.zeros((1, 16), np.float32), np.full((1, 16), 200.0, np.float32)])
    return dl, dr


def test_cross_check_keeps_only_the_mutual_best_match() -> None:
    dl, dr = claimed_twice()
    qi, ti = ratio_matches(dl, dr, 0.75)
    assert qi.tolist() == [0, 1]  # both pass the ratio test
    assert ti.tolist() == [0, 0]
    qi, ti = ratio_matches(dl, dr, 0.75, cross_check=True)
    assert qi.tolist() == [1]
    assert ti.tolist() == [0]


@pytest.mark.parametrize(("rule", "want"), [("off", [0, 1]), ("best", [1]), ("drop", [])])
def test_uniqueness_rules(rule: str, want: list[int]) -> None:
    dl, dr = claimed_twice()
    qi, ti = ratio_matches(dl, dr, 0.75, uniqueness=rule)
    assert qi.tolist() == want
    assert np.all(ti == 0)


def test_uniqueness_ties_go_to_the_lower_left_index() -> None:
    dr = np.vstack([np.zeros((1, 8), np.float32), np.full((1, 8), 100.0, np.float32)])
    dl = np.vstack([np.full((1, 8), 1.0, np.float32)] * 3)  # three equal claims on right 0
    qi, _ = ratio_matches(dl, dr, 0.75, uniqueness="best")
    assert qi.tolist() == [0]
    qi, _ = ratio_matches(dl, dr, 0.75, cross_check=True)
    assert qi.tolist() == [0]


def naive_mutual(dl: np.ndarray, dr: np.ndarray, ratio: float, allowed=None):
    """Pairs that pass Lowe's test and are mutual nearest neighbours, by plain loops.

    Also returns the left rows whose outcome is too close to call (a distance tie or
    ``d1² ≈ ratio² d2²``), which a correct implementation may decide either way.
    """
    d = ((dl[:, None, :].astype(np.int64) - dr[None, :, :]) ** 2).sum(-1).astype(float)
    if allowed is not None:
        d[~allowed] = np.inf
    out, unsure = set(), set()
    for i in range(len(dl)):
        order = np.argsort(d[i], kind="stable")
        j = int(order[0])
        if not np.isfinite(d[i, j]):
            continue
        second = d[i, order[1]] if len(order) > 1 else np.inf
        col = d[:, j]
        if (second == d[i, j] or np.sum(col == col.min()) > 1
                or abs(d[i, j] - ratio**2 * second) <= 1e-3 * max(second, 1)):
            unsure.add(i)
            continue
        if d[i, j] < ratio**2 * second and int(np.argmin(col)) == i:
            out.add((i, j))
    return out, unsure


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 30), m=st.integers(1, 30), dim=st.sampled_from([8, 32]),
       band=st.booleans(), seed=st.integers(0, 2**31 - 1))
def test_cross_check_equals_naive_mutual_nearest_neighbours(n, m, dim, band, seed) -> None:
    rng = np.random.default_rng(seed)
    dl = rng.integers(0, 16, (n, dim)).astype(np.float32)
    dr = rng.integers(0, 16, (m, dim)).astype(np.float32)
    k = min(n, m) // 2
    dr[:k] = dl[:k] + rng.integers(-1, 2, (k, dim))  # some near-copies
    allowed = rng.random((n, m)) < 0.5 if band else None
    if allowed is None and m < 2:
        return  # the unmasked matcher needs a second best (tested elsewhere)
    qi, ti = ratio_matches(dl, dr, 0.8, allowed=allowed, cross_check=True)
    got = set(zip(qi.tolist(), ti.tolist(), strict=True))
    want, unsure = naive_mutual(dl, dr, 0.8, allowed)
    assert {p for p in got if p[0] not in unsure} == want
    assert len(set(ti.tolist())) == ti.size  # mutual matches are unique on the right


def test_bad_matcher_arguments_raise() -> None:
    dl, dr = claimed_twice()
    with pytest.raises(ValueError, match="allowed"):
        ratio_matches(dl, dr, 0.75, allowed=np.ones((3, 2), bool))
    with pytest.raises(ValueError, match="uniqueness"):
        ratio_matches(dl, dr, 0.75, uniqueness="first")


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"epipolar_search": "yes"}, "epipolar_search"),
        ({"cross_check": 1}, "cross_check"),
        ({"uniqueness": "first"}, "uniqueness"),
        ({"patch_check": -1}, "patch_check"),
        ({"patch_check": 2.5}, "patch_check"),
        ({"patch_check": True}, "patch_check"),
        ({"patch_check": 17}, "patch_check"),
        ({"patch_margin": math.nan}, "patch_margin"),
        ({"patch_margin": -0.1}, "patch_margin"),
    ],
)
def test_gate_settings_are_checked(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        StereoConfig(**kwargs)


# ------------------------------------------------------------------ the patch check


def plane(d: int, tex: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left/right views of a fronto-parallel textured plane at integer disparity d."""
    return tex[:, :W].copy(), tex[:, d:d + W].copy()


def grid_points(margin: int = 40) -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.arange(60.0, W - margin, 17.0), np.arange(margin, H - margin, 23.0))
    return u.ravel(), v.ravel()


def test_patch_check_confirms_true_disparities_and_rejects_wrong_ones() -> None:
    left, right = plane(15, texture(np.random.default_rng(4), H, W + 64))
    u, v = grid_points()
    cfg = StereoConfig()
    # A random texture has no twin along the row, but an 11x11 patch now and then has a
    # second peak within the margin somewhere in the 200 px range: most pass, not all.
    assert np.mean(patch_consistency(left, right, u, v, np.full(u.size, 15.0), cfg)) >= 0.9
    # Off by 4 px: the correlation peaks elsewhere (at the true 15 px).
    assert not np.any(patch_consistency(left, right, u, v, np.full(u.size, 19.0), cfg))
    # Without a margin only the peak's position is tested: every true disparity passes.
    loose = StereoConfig(patch_margin=0.0)
    assert np.all(patch_consistency(left, right, u, v, np.full(u.size, 15.0), loose))


def test_patch_check_rejects_a_texture_that_repeats_along_the_epipolar_line() -> None:
    # Period 24 px along the rows: at the true disparity the curve has twins 24 px away
    # (inside [d_min, d_max]), so no disparity is unique, the true one included.
    tile = texture(np.random.default_rng(5), H, 24)
    left, right = plane(15, np.tile(tile, (1, (W + 64) // 24 + 1)))
    u, v = grid_points()
    cfg = StereoConfig()
    assert not np.any(patch_consistency(left, right, u, v, np.full(u.size, 15.0), cfg))
    # With the disparity range cut to one period, the true match is unique again.
    narrow = StereoConfig(d_min=5.0, d_max=25.0)
    assert np.all(patch_consistency(left, right, u, v, np.full(u.size, 15.0), narrow))


def test_patch_check_grows_flat_patches_and_fails_flat_regions() -> None:
    # Uniform squares 20 px wide with 1-px dark borders: a 11x11 patch inside a square is
    # flat, the grown 23x23 one sees the borders. A uniform image is flat at every size.
    img = np.full((H, W + 64), 200, np.uint8)
    rng = np.random.default_rng(6)
    for x in range(0, W + 64, 21):
        img[:, x] = rng.integers(0, 120)
    for y in range(0, H, 21):
        img[y, :] = rng.integers(0, 120)
    img = cv2.GaussianBlur(img, (3, 3), 0)
    left, right = plane(15, img)
    u = np.array([21 * 5 + 10.0, 21 * 9 + 10.0])
    v = np.array([21 * 3 + 10.0, 21 * 5 + 10.0])
    cfg = StereoConfig(d_max=19.0)  # one grid period: the true disparity is unique
    assert np.all(patch_consistency(left, right, u, v, np.full(2, 15.0), cfg))
    flat = np.full((H, W), 128, np.uint8)
    assert not np.any(patch_consistency(flat, flat, u, v, np.full(2, 15.0), cfg))


def test_patch_check_passes_what_it_cannot_judge() -> None:
    # A patch that leaves the image cannot be tested, whatever the disparity.
    left, right = plane(15, texture(np.random.default_rng(7), H, W + 64))
    u = np.array([2.0, 300.0, 160.0])
    v = np.array([120.0, 1.0, 238.5])
    assert np.all(patch_consistency(left, right, u, v, np.full(3, 40.0), StereoConfig()))


# ------------------------------------------------------------------ end to end


def legacy_reference(left, right, cfg: StereoConfig) -> np.ndarray:
    """Camera-frame points of OpenCV's brute force + Lowe's test + the same gates."""
    sift = cv2.SIFT_create(nfeatures=cfg.n_features, nOctaveLayers=cfg.octave_layers,
                           contrastThreshold=cfg.contrast_threshold)
    kl, dl = sift.detectAndCompute(left, None)
    kr, dr = sift.detectAndCompute(right, None)
    pts = []
    for pair in cv2.BFMatcher(cv2.NORM_L2).knnMatch(dl, dr, k=2):
        if len(pair) < 2 or not pair[0].distance < cfg.ratio * pair[1].distance:
            continue
        (ul, vl), (ur, vr) = kl[pair[0].queryIdx].pt, kr[pair[0].trainIdx].pt
        d = ul - ur
        if abs(vl - vr) > cfg.max_row_diff or not cfg.d_min <= d <= cfg.d_max:
            continue
        z = FX * B / d
        if z <= cfg.z_max:
            pts.append(((ul - INTR[2]) * z / FX, (vl - INTR[3]) * z / FY, z))
    return np.array(sorted(pts))


def test_legacy_settings_equal_brute_force_ratio_test_and_gates() -> None:
    left, right = plane(15, texture(np.random.default_rng(8), H, W + 64))
    lm = detect_landmarks(left, right, INTR, B, np.eye(4), LEGACY)
    want = legacy_reference(left, right, LEGACY)
    got = np.array(sorted(map(tuple, lm.points)))
    assert len(got) > 50
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-9)


def test_default_gates_keep_a_unique_texture_and_only_true_matches() -> None:
    left, right = plane(15, texture(np.random.default_rng(9), H, W + 64))
    new = detect_landmarks(left, right, INTR, B, np.eye(4), StereoConfig(**WIDE))
    old = detect_landmarks(left, right, INTR, B, np.eye(4), LEGACY)
    assert len(new) >= 0.9 * len(old)
    depth_err = np.abs(new.points[:, 2] - FX * B / 15)
    assert np.all(depth_err <= 3 * (FX * B / 15) ** 2 * 0.5 / (FX * B))


def test_band_search_end_to_end_triangulates_the_plane() -> None:
    # The band search with either uniqueness rule (cross-check off) still gives a unique
    # texture's plane: as many landmarks as the legacy matcher, each at the true depth
    # within 3 sigma_Z. Keeping every claimant ("off") keeps the most; dropping all of
    # them the fewest.
    left, right = plane(20, texture(np.random.default_rng(11), H, W + 64))
    z = FX * B / 20
    old = detect_landmarks(left, right, INTR, B, np.eye(4), LEGACY)
    counts = {}
    for rule in ("best", "drop", "off"):
        cfg = StereoConfig(epipolar_search=True, cross_check=False, uniqueness=rule, **WIDE)
        lm = detect_landmarks(left, right, INTR, B, np.eye(4), cfg)
        counts[rule] = len(lm)
        if rule != "off":
            assert len(lm) >= 0.9 * len(old) > 50
            assert np.all(np.abs(lm.points[:, 2] - z) <= 3 * z * z * cfg.sigma_d / (FX * B))
    assert counts["off"] >= counts["best"] >= counts["drop"]
