"""Tests of the SIFT stereo front end against geometry made in the test.

Synthetic rectified pairs: a seeded random texture is a fronto-parallel plane at
known depth Z, so the right image is the left one shifted left by d = f·b/Z
pixels. Landmark evidence is checked against a brute-force evaluation over the
whole grid and against the segment geometry of the free rays.
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sonarsift.fusion import (
    GridSpec,
    Landmarks,
    StereoConfig,
    StereoFrame,
    detect_landmarks,
    landmark_evidence,
    landmarks_from_frame,
)

H, W = 240, 320
FX = FY = 300.0
CX, CY = 160.0, 120.0
INTR = (FX, FY, CX, CY)
B = 0.1  # f·b = 30 px·m: Z = 2 m <-> d = 15 px
WIDE = StereoConfig(z_lo=-math.inf, z_hi=math.inf)


def texture(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Multi-scale blob noise (uint8): plenty of SIFT keypoints, none repeated."""
    img = np.zeros((h, w))
    for s in (4, 8, 16):
        small = rng.random((h // s + 2, w // s + 2))
        img += cv2.resize(small, (w + 2 * s, h + 2 * s), interpolation=cv2.INTER_CUBIC)[:h, :w]
    img -= img.min()
    return (255 * img / img.max()).astype(np.uint8)


def plane_pair(d: int, seed: int = 0, rgb: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Left/right views of a textured plane with integer disparity d (u_R = u_L - d)."""
    tex = texture(np.random.default_rng(seed), H, W + 64)
    left, right = tex[:, :W].copy(), tex[:, d : d + W].copy()
    if rgb:
        left, right = np.dstack([left] * 3), np.dstack([right] * 3)
    return left, right


def forward_pose(x: float, y: float, h: float, theta: float) -> np.ndarray:
    """World-from-camera pose of a horizontal camera at height h, heading theta."""
    c, s = math.cos(theta), math.sin(theta)
    T = np.eye(4)
    # Columns: camera x (right), y (down), z (forward) in world coordinates.
    T[:3, 0] = (s, -c, 0.0)
    T[:3, 1] = (0.0, 0.0, -1.0)
    T[:3, 2] = (c, s, 0.0)
    T[:3, 3] = (x, y, h)
    return T


def sigma_z(z: float, cfg: StereoConfig) -> float:
    return z * z * cfg.sigma_d / (FX * B)  # docs/model.md, SIFT stereo landmarks


def check_plane(lm: Landmarks, pose: np.ndarray, z: float, cfg: StereoConfig) -> None:
    assert len(lm) >= 50
    rel = lm.points - pose[:3, 3]
    depth = rel @ pose[:3, 2]  # along the optical axis
    sz = sigma_z(z, cfg)
    err = np.abs(depth - z)
    assert np.mean(err <= 3 * sz) >= 0.98
    assert np.median(err) <= sz
    # The landmark's own covariance states the same σ_Z (up to the small
    # change of σ_Z with the measured depth).
    stated = np.sqrt(np.einsum("i,nij,j->n", pose[:3, 2], lm.cov, pose[:3, 2]))
    np.testing.assert_allclose(np.median(stated), sz, rtol=0.05)
    # Lateral and vertical coordinates stay inside the field of view at depth z.
    xc, yc = rel @ pose[:3, 0], rel @ pose[:3, 1]
    assert np.all(np.abs(xc) <= (W / 2) * z / FX * 1.1)
    assert np.all(np.abs(yc) <= (H / 2) * z / FY * 1.1)
    np.testing.assert_allclose(lm.camera, pose[:3, 3])


@pytest.mark.parametrize(("d", "seed"), [(15, 0), (20, 1), (10, 2)])
def test_integer_shift_depth_matches_plane(d: int, seed: int) -> None:
    left, right = plane_pair(d, seed)
    z = FX * B / d
    lm = detect_landmarks(left, right, INTR, B, np.eye(4), WIDE, time=3.5)
    check_plane(lm, np.eye(4), z, WIDE)
    assert lm.time == 3.5


def test_two_octave_layers_still_triangulate_the_plane() -> None:
    left, right = plane_pair(15, 3)
    cfg = dataclasses.replace(WIDE, octave_layers=2)
    lm = detect_landmarks(left, right, INTR, B, np.eye(4), cfg)
    check_plane(lm, np.eye(4), FX * B / 15, cfg)


def test_subpixel_shift_by_warp_affine() -> None:
    d = 12.5
    tex = texture(np.random.default_rng(5), H, W + 64)
    left = tex[:, :W].copy()
    # right(u) = tex(u + d): translate the texture by -d with bilinear resampling.
    right = cv2.warpAffine(tex, np.float32([[1, 0, -d], [0, 1, 0]]), (W, H), flags=cv2.INTER_LINEAR)
    lm = detect_landmarks(left, right, INTR, B, np.eye(4), WIDE)
    check_plane(lm, np.eye(4), FX * B / d, WIDE)


def test_world_points_follow_pose() -> None:
    left, right = plane_pair(15, seed=3)
    pose = forward_pose(1.0, 2.0, 0.5, 0.7)
    lm_cam = detect_landmarks(left, right, INTR, B, np.eye(4), WIDE)
    lm = detect_landmarks(left, right, INTR, B, pose, WIDE)
    check_plane(lm, pose, 2.0, WIDE)
    R, t = pose[:3, :3], pose[:3, 3]
    np.testing.assert_allclose(lm.points, lm_cam.points @ R.T + t, atol=1e-12)
    np.testing.assert_allclose(lm.cov, R @ lm_cam.cov @ R.T, atol=1e-15)
    # Horizontal camera: the plane is the vertical plane at distance 2 m along
    # the heading, and world height is 0.5 m minus the camera-frame Y.
    head = np.array([math.cos(0.7), math.sin(0.7)])
    assert np.median(np.abs((lm.points[:, :2] - t[:2]) @ head - 2.0)) < sigma_z(2.0, WIDE)
    np.testing.assert_allclose(lm.points[:, 2], 0.5 - lm_cam.points[:, 1], atol=1e-12)


def test_covariance_is_the_triangulation_jacobian() -> None:
    left, right = plane_pair(15, seed=4)
    cfg = StereoConfig(z_lo=-math.inf, z_hi=math.inf, sigma_d=0.7, sigma_px=0.3)
    lm = detect_landmarks(left, right, INTR, B, np.eye(4), cfg)
    X, Y, Z = lm.points.T
    d = FX * B / Z
    # Hand-derived entries of J diag(σu², σv², σd²) Jᵀ for (u, v, d) -> (X, Y, Z).
    np.testing.assert_allclose(lm.cov[:, 2, 2], (Z * Z * 0.7 / (FX * B)) ** 2, rtol=1e-9)
    np.testing.assert_allclose(lm.cov[:, 0, 0], (Z / FX * 0.3) ** 2 + (X / d * 0.7) ** 2, rtol=1e-9)
    np.testing.assert_allclose(lm.cov[:, 1, 1], (Z / FY * 0.3) ** 2 + (Y / d * 0.7) ** 2, rtol=1e-9)
    np.testing.assert_allclose(lm.cov[:, 0, 2], (X / d) * (Z / d) * 0.7**2, rtol=1e-9)
    np.testing.assert_allclose(lm.cov, np.swapaxes(lm.cov, 1, 2))


def test_height_band_drops_features_outside() -> None:
    left, right = plane_pair(15, seed=6)
    pose = forward_pose(0.0, 0.0, 0.5, -0.3)
    all_lm = detect_landmarks(left, right, INTR, B, pose, WIDE)
    band = StereoConfig(z_lo=0.3, z_hi=0.7)
    lm = detect_landmarks(left, right, INTR, B, pose, band)
    assert 0 < len(lm) < len(all_lm)
    assert np.all((lm.points[:, 2] >= 0.3) & (lm.points[:, 2] <= 0.7))
    inside = (all_lm.points[:, 2] >= 0.3) & (all_lm.points[:, 2] <= 0.7)
    np.testing.assert_array_equal(lm.points, all_lm.points[inside])


def test_depth_and_disparity_gates() -> None:
    left, right = plane_pair(15, seed=7)  # every true match at Z = 2 m, d = 15 px
    assert len(detect_landmarks(left, right, INTR, B, np.eye(4), WIDE)) > 0
    near = StereoConfig(z_lo=-math.inf, z_hi=math.inf, z_max=1.5)
    assert len(detect_landmarks(left, right, INTR, B, np.eye(4), near)) == 0
    high_d = StereoConfig(z_lo=-math.inf, z_hi=math.inf, d_min=16.0)
    assert len(detect_landmarks(left, right, INTR, B, np.eye(4), high_d)) == 0


def test_grayscale_equals_rgb() -> None:
    gl, gr = plane_pair(15, seed=8, rgb=False)
    a = detect_landmarks(gl, gr, INTR, B, np.eye(4), WIDE)
    b = detect_landmarks(np.dstack([gl] * 3), np.dstack([gr] * 3), INTR, B, np.eye(4), WIDE)
    np.testing.assert_array_equal(a.points, b.points)


def test_deterministic_and_parallel_equals_sequential() -> None:
    left, right = plane_pair(15, seed=12)
    seq = StereoConfig(z_lo=-math.inf, z_hi=math.inf, parallel=False)
    a = detect_landmarks(left, right, INTR, B, np.eye(4), WIDE)
    b = detect_landmarks(left, right, INTR, B, np.eye(4), WIDE)
    c = detect_landmarks(left, right, INTR, B, np.eye(4), seq)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.points, c.points)
    np.testing.assert_array_equal(a.cov, c.cov)


def test_landmarks_from_frame_matches_arrays() -> None:
    left, right = plane_pair(15, seed=9)
    pose = forward_pose(1.0, -1.0, 0.4, 2.0)
    right_pose = pose.copy()
    right_pose[:3, 3] += B * pose[:3, 0]
    frame = StereoFrame(left, right, INTR, B, pose, right_pose, time=1.25)
    lm = landmarks_from_frame(frame, WIDE)
    ref = detect_landmarks(left, right, INTR, B, pose, WIDE, time=1.25)
    np.testing.assert_array_equal(lm.points, ref.points)
    assert lm.time == 1.25


def test_blank_images_give_empty_result() -> None:
    blank = np.full((H, W, 3), 128, np.uint8)
    pose = forward_pose(3.0, 4.0, 0.5, 1.0)
    lm = detect_landmarks(blank, blank, INTR, B, pose)
    assert len(lm) == 0
    assert lm.points.shape == (0, 3)
    assert lm.cov.shape == (0, 3, 3)
    np.testing.assert_allclose(lm.camera, (3.0, 4.0, 0.5))
    # Texture on one side only: keypoints, but nothing to match.
    left, _ = plane_pair(15)
    assert len(detect_landmarks(left, blank, INTR, B, pose)) == 0
    ev = landmark_evidence(lm, GridSpec((0, 0), 0.1, (10, 10)))
    assert len(ev) == 0


def test_ratio_test_rejects_repeated_texture() -> None:
    rng = np.random.default_rng(10)
    tile = texture(rng, H, 40)
    tex = np.tile(tile, (1, 10))  # period 40 px along the epipolar lines
    d = 15
    left, right = tex[:, :W].copy(), tex[:, d : d + W].copy()
    lm = detect_landmarks(left, right, INTR, B, np.eye(4), WIDE)
    unique = detect_landmarks(*plane_pair(d, seed=10), INTR, B, np.eye(4), WIDE)
    assert len(lm) <= 0.05 * len(unique)


def _bf_matches(dl: np.ndarray, dr: np.ndarray, ratio: float) -> tuple[set, set]:
    """OpenCV's brute force + Lowe's test, and the left rows too close to call.

    A row is "too close" when ``d1² ≈ ratio² d2²`` (float32 square roots in
    OpenCV against exact squares in the matcher can round either way there).
    """
    out, unsure = set(), set()
    d = ((dl[:, None, :].astype(np.int64) - dr[None, :, :]) ** 2).sum(-1)
    for pair in cv2.BFMatcher(cv2.NORM_L2).knnMatch(dl, dr, k=2):
        if len(pair) < 2:
            continue
        i = pair[0].queryIdx
        two = np.sort(d[i])[:2]
        if abs(two[0] - ratio**2 * two[1]) <= 1e-3 * max(two[1], 1):
            unsure.add(i)
        elif pair[0].distance < ratio * pair[1].distance:
            out.add((i, pair[0].trainIdx))
    return out, unsure


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 40),
    m=st.integers(0, 40),
    dim=st.sampled_from([4, 16, 128]),
    top=st.sampled_from([3, 255]),
    ratio=st.sampled_from([0.5, 0.75, 1.0]),
    seed=st.integers(0, 2**31 - 1),
)
def test_ratio_matcher_equals_cv2_bfmatcher(n, m, dim, top, ratio, seed) -> None:
    # Integer-valued float32 descriptors, as SIFT gives; small value ranges
    # (top=3) and few dimensions make ties and exact duplicates common.
    from sonarsift.fusion.stereo import ratio_matches

    rng = np.random.default_rng(seed)
    dl = rng.integers(0, top + 1, (n, dim)).astype(np.float32)
    dr = rng.integers(0, top + 1, (m, dim)).astype(np.float32)
    if n and m > 1 and rng.random() < 0.3:
        dr[rng.integers(m)] = dl[rng.integers(n)]  # an exact match
    qi, ti = ratio_matches(dl, dr, ratio)
    got = set(zip(qi.tolist(), ti.tolist(), strict=True))
    if n == 0 or m < 2:
        assert got == set()
        return
    want, unsure = _bf_matches(dl, dr, ratio)
    assert {p for p in got if p[0] not in unsure} == want
    assert len(set(qi.tolist())) == qi.size  # one match per left descriptor


def test_ratio_matcher_on_real_sift_descriptors() -> None:
    from sonarsift.fusion.stereo import ratio_matches

    rng = np.random.default_rng(5)
    left = texture(rng, H, W)
    right = np.ascontiguousarray(np.roll(left, -12, axis=1))
    sift = cv2.SIFT_create(nfeatures=400)
    _, dl = sift.detectAndCompute(left, None)
    _, dr = sift.detectAndCompute(right, None)
    assert len(dl) > 100
    assert np.array_equal(dl, np.round(dl))
    qi, ti = ratio_matches(dl, dr, 0.75)
    want, unsure = _bf_matches(dl, dr, 0.75)
    assert len(want) > 50
    assert {p for p in zip(qi.tolist(), ti.tolist(), strict=True) if p[0] not in unsure} == want


def test_bad_input_raises() -> None:
    left, right = plane_pair(15)
    with pytest.raises(ValueError, match="differ in size"):
        detect_landmarks(left, right[:, :-1], INTR, B, np.eye(4))
    with pytest.raises(ValueError, match="uint8"):
        detect_landmarks(left.astype(np.float32), right.astype(np.float32), INTR, B, np.eye(4))
    with pytest.raises(ValueError, match="baseline"):
        detect_landmarks(left, right, INTR, 0.0, np.eye(4))
    with pytest.raises(ValueError, match="intrinsics"):
        detect_landmarks(left, right, (0.0, FY, CX, CY), B, np.eye(4))
    with pytest.raises(ValueError, match="left_pose"):
        detect_landmarks(left, right, INTR, B, 2 * np.eye(4))
    with pytest.raises(ValueError, match="left_pose"):
        detect_landmarks(left, right, INTR, B, np.eye(3))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"ratio": 0.0}, "ratio"),
        ({"ratio": 1.5}, "ratio"),
        ({"max_row_diff": -1.0}, "max_row_diff"),
        ({"d_min": 0.0}, "d_min"),
        ({"d_min": 10.0, "d_max": 5.0}, "d_max"),
        ({"z_max": math.nan}, "z_max"),
        ({"z_lo": 1.0, "z_hi": 0.5}, "z_lo"),
        ({"sigma_d": 0.0}, "sigma_d"),
        ({"m_max": 1.0}, "m_max"),
        ({"w_occupied": 0.99}, "w_occupied"),
        ({"w_free": -0.1}, "w_free"),
        ({"n_features": 2.5}, "n_features"),
        ({"octave_layers": 0}, "octave_layers"),
        ({"octave_layers": 2.5}, "octave_layers"),
        ({"footprint_sigmas": 0.0}, "footprint_sigmas"),
        ({"free_stop_sigmas": -1.0}, "free_stop_sigmas"),
    ],
)
def test_config_checks(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        StereoConfig(**kwargs)


# ---------------------------------------------------------------- evidence


def brute_footprint(p, cov2, spec: GridSpec, cfg: StereoConfig) -> np.ndarray:
    """Φ_o of one landmark on every cell: Gaussian at the cell's nearest point."""
    rows, cols = np.indices(spec.shape)
    res = spec.resolution
    xl = spec.origin[0] + cols * res
    yl = spec.origin[1] + rows * res
    dx = p[0] - np.clip(p[0], xl, xl + res)
    dy = p[1] - np.clip(p[1], yl, yl + res)
    delta = np.stack([dx, dy], axis=-1)
    m2 = np.einsum("...i,ij,...j->...", delta, np.linalg.inv(cov2), delta)
    out = cfg.w_occupied * np.exp(-0.5 * m2)
    out[m2 > cfg.footprint_sigmas**2] = 0.0
    return out.reshape(-1)


def single(p, cov2, camera=(0.0, 0.0, 0.3)) -> Landmarks:
    cov = np.zeros((1, 3, 3))
    cov[0, :2, :2] = cov2
    cov[0, 2, 2] = 1e-4
    return Landmarks(np.array([[p[0], p[1], 0.5]]), cov, np.asarray(camera, float))


def free_cells_on_segment(ev, lm: Landmarks, spec: GridSpec, cfg: StereoConfig) -> None:
    """Every free cell meets the segment camera -> landmark - stop, and nothing beyond it."""
    free = ev.index[ev.phi_e > 0]
    rows, cols = np.divmod(free, spec.shape[1])
    cx, cy = spec.cell_to_world(rows, cols)
    half_diag = spec.resolution * math.sqrt(0.5) + 1e-9
    cam = lm.camera[:2]
    ok = np.zeros(free.size, bool)
    for p, cov in zip(lm.points, lm.cov, strict=True):
        v = p[:2] - cam
        length = float(np.hypot(*v))
        u = v / length
        stop = length - cfg.free_stop_sigmas * math.sqrt(u @ cov[:2, :2] @ u)
        t = (cx - cam[0]) * u[0] + (cy - cam[1]) * u[1]
        perp = np.abs(-(cx - cam[0]) * u[1] + (cy - cam[1]) * u[0])
        ok |= (perp <= half_diag) & (t >= -half_diag) & (t <= stop + half_diag)
    assert np.all(ok)


def test_footprint_peak_and_neighbour_by_hand() -> None:
    spec = GridSpec((0.0, 0.0), 0.1, (40, 40))
    cfg = StereoConfig()
    sigma = 0.08
    lm = single((2.05, 2.05), sigma**2 * np.eye(2), camera=(0.55, 2.05, 0.3))
    ev = landmark_evidence(lm, spec, cfg)
    own = 20 * 40 + 20
    phi_o = dict(zip(ev.index.tolist(), ev.phi_o.tolist(), strict=True))
    assert phi_o[own] == pytest.approx(0.7)
    # Edge neighbour: nearest point 0.05 m away.
    assert phi_o[own + 1] == pytest.approx(0.7 * math.exp(-0.5 * (0.05 / sigma) ** 2), rel=1e-6)
    # Corner neighbour: nearest point (0.05, 0.05) away.
    assert phi_o[own + 41] == pytest.approx(
        0.7 * math.exp(-0.5 * 2 * (0.05 / sigma) ** 2), rel=1e-6
    )
    # 3σ = 0.24 m: the cell whose nearest point is 0.25 m away gets nothing.
    assert (own + 2) in phi_o
    assert (own + 3) not in phi_o
    assert (own + 3 * 40) not in phi_o
    # Free evidence: the row of the landmark from the camera (x = 0.55) up to
    # 2.05 - 2·0.08 = 1.89 m, i.e. columns 5..18, less column 18 (x from 1.8 to
    # 1.9, 0.15 m from the landmark: in the footprint, and hits win).
    free = np.sort(ev.index[ev.phi_e > 0])
    np.testing.assert_array_equal(free, 20 * 40 + np.arange(5, 18))
    assert phi_o[own - 2] > 0
    np.testing.assert_allclose(ev.phi_e[ev.phi_e > 0], 0.3)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    x=st.floats(-0.5, 3.5),
    y=st.floats(-0.5, 2.5),
    s_major=st.floats(0.005, 0.4),
    s_minor=st.floats(0.001, 0.1),
    angle=st.floats(0, math.pi),
    res=st.sampled_from([0.05, 0.1, 0.13]),
)
def test_footprint_matches_brute_force(x, y, s_major, s_minor, angle, res) -> None:
    spec = GridSpec((0.0, 0.0), res, (int(2.0 / res), int(3.0 / res)))
    c, s = math.cos(angle), math.sin(angle)
    Rm = np.array([[c, -s], [s, c]])
    cov2 = Rm @ np.diag([s_major**2, s_minor**2]) @ Rm.T
    cfg = StereoConfig()
    lm = single((x, y), cov2, camera=(1.5, 1.0, 0.3))
    ev = landmark_evidence(lm, spec, cfg)
    ref = brute_footprint(lm.points[0], cov2 + 1e-12 * np.eye(2), spec, cfg)
    got = np.zeros(spec.shape[0] * spec.shape[1])
    got[ev.index] = ev.phi_o
    np.testing.assert_allclose(got, ref, atol=1e-6)
    if spec.contains(x, y):
        r, cc = spec.world_to_cell(x, y)
        assert got[r * spec.shape[1] + cc] == pytest.approx(cfg.w_occupied)
        assert got.max() == pytest.approx(cfg.w_occupied)


@settings(max_examples=60, deadline=None)
@given(
    cam_x=st.floats(-1.0, 5.0),
    cam_y=st.floats(-1.0, 4.0),
    theta=st.floats(-math.pi, math.pi),
    z=st.floats(0.5, 4.0),
    lateral=st.floats(-0.5, 0.5),
    seed=st.integers(0, 2**16),
)
def test_random_pose_evidence_properties(cam_x, cam_y, theta, z, lateral, seed) -> None:
    """Landmarks triangulated by a random pose: peak at the landmark's cell, rules hold."""
    spec = GridSpec((0.0, 0.0), 0.05, (60, 80))
    cfg = StereoConfig()
    pose = forward_pose(cam_x, cam_y, 0.4, theta)
    rng = np.random.default_rng(seed)
    n = 5
    # Camera-frame points and the covariance detect_landmarks would give them.
    Z = z * (1 + 0.2 * rng.random(n))
    X = lateral * Z + 0.1 * rng.standard_normal(n)
    Y = 0.05 * rng.standard_normal(n)
    d = FX * B / Z
    J = np.zeros((n, 3, 3))
    J[:, 0, 0], J[:, 0, 2] = Z / FX, -X / d
    J[:, 1, 1], J[:, 1, 2] = Z / FY, -Y / d
    J[:, 2, 2] = -Z / d
    cov_c = J @ np.diag([0.25, 0.25, 0.25]) @ np.swapaxes(J, 1, 2)
    R, t = pose[:3, :3], pose[:3, 3]
    lm = Landmarks(np.stack([X, Y, Z], 1) @ R.T + t, R @ cov_c @ R.T, t)
    ev = landmark_evidence(lm, spec, cfg)

    assert np.all(np.diff(ev.index) > 0)  # unique, sorted
    assert np.all((ev.index >= 0) & (ev.index < 60 * 80))  # off-grid dropped
    assert np.all((ev.phi_o >= 0) & (ev.phi_o <= cfg.m_max))
    assert np.all((ev.phi_e >= 0) & (ev.phi_e <= cfg.m_max))
    assert np.all(ev.phi_o + ev.phi_e <= 1)
    assert not np.any((ev.phi_o > 0) & (ev.phi_e > 0))  # hits win over free
    # Max over landmarks, never a sum: no cell exceeds the peak weight.
    assert ev.phi_o.max(initial=0) <= cfg.w_occupied + 1e-7
    # Each on-grid landmark's own cell carries the peak weight.
    on = spec.contains(lm.points[:, 0], lm.points[:, 1])
    rr, cc = spec.world_to_cell(lm.points[on, 0], lm.points[on, 1])
    phi_o = np.zeros(60 * 80)
    phi_o[ev.index] = ev.phi_o
    np.testing.assert_allclose(phi_o[rr * 80 + cc], cfg.w_occupied, rtol=1e-6)
    free_cells_on_segment(ev, lm, spec, cfg)


def test_hits_win_and_max_not_sum() -> None:
    spec = GridSpec((0.0, 0.0), 0.1, (20, 40))
    cfg = StereoConfig()
    cov2 = 0.05**2 * np.eye(2)
    cam = np.array([0.25, 1.05, 0.3])
    near = single((1.55, 1.05), cov2, cam)
    far = single((3.55, 1.05), cov2, cam)  # its free ray passes through `near`
    both = Landmarks(
        np.vstack([near.points, far.points, near.points]),
        np.vstack([near.cov, far.cov, near.cov]),
        cam,
    )
    ev = landmark_evidence(both, spec, cfg)
    ev_near = landmark_evidence(near, spec, cfg)
    # near's footprint appears unchanged (duplicates do not add up) and free-free.
    got = dict(
        zip(ev.index.tolist(), zip(ev.phi_o.tolist(), ev.phi_e.tolist(), strict=True), strict=True)
    )
    for i, po in zip(
        ev_near.index[ev_near.phi_o > 0], ev_near.phi_o[ev_near.phi_o > 0], strict=True
    ):
        assert got[int(i)] == (pytest.approx(po), 0.0)
    # Cells between the camera and `near` and between `near` and `far` are free.
    row = 10
    assert got[row * 40 + 5][1] == pytest.approx(0.3)
    assert got[row * 40 + 25][1] == pytest.approx(0.3)


def test_off_grid_landmark_and_camera_are_clipped_not_wrapped() -> None:
    spec = GridSpec((0.0, 0.0), 0.1, (20, 20))
    cfg = StereoConfig()
    cov2 = 0.05**2 * np.eye(2)
    # Camera inside, landmark beyond the right edge: free cells up to the edge only.
    lm = single((2.6, 1.05), cov2, camera=(0.55, 1.05, 0.3))
    ev = landmark_evidence(lm, spec, cfg)
    assert np.all(ev.phi_o == 0)
    np.testing.assert_array_equal(ev.index, 10 * 20 + np.arange(5, 20))
    # Camera outside to the left, landmark inside near the left edge.
    # σ = 0.045 m: 3σ = 0.135 m reaches rows 9..11 and columns up to 4.
    lm = single((0.35, 1.05), 0.045**2 * np.eye(2), camera=(-1.0, 1.05, 0.3))
    ev = landmark_evidence(lm, spec, cfg)
    rows, cols = np.divmod(ev.index, 20)
    assert set(rows.tolist()) == {9, 10, 11}
    assert cols.max() == 4
    # Free from the grid's left edge (column 0) up to 0.35 - 0.09 = 0.26 m.
    assert set(ev.index[ev.phi_e > 0].tolist()) == {200, 201}
    free_cells_on_segment(ev, lm, spec, cfg)
    # A landmark 10 km away: the ray is clipped to the grid first (bounded work).
    lm = single((1.0e4, 1.05), cov2, camera=(0.55, 1.05, 0.3))
    ev = landmark_evidence(lm, spec, cfg)
    np.testing.assert_array_equal(ev.index, 10 * 20 + np.arange(5, 20))
    # A ray that passes beside the grid leaves it untouched.
    lm = single((5.0, 3.0), cov2, camera=(-1.0, 3.0, 0.3))
    assert len(landmark_evidence(lm, spec, cfg)) == 0
    # A footprint straddling a corner keeps only its on-grid part.
    lm = single((0.02, 1.98), 0.1**2 * np.eye(2), camera=(1.0, 1.0, 0.3))
    ev = landmark_evidence(lm, spec, cfg)
    got = np.zeros(400)
    got[ev.index] = ev.phi_o
    ref = brute_footprint(lm.points[0], 0.1**2 * np.eye(2), spec, cfg)
    np.testing.assert_allclose(got, ref, atol=1e-6)


def test_plane_landmarks_to_evidence_end_to_end() -> None:
    """The landmarks of a wall 2 m ahead mark occupied cells 2 m ahead, free before."""
    left, right = plane_pair(15, seed=11)
    pose = forward_pose(0.5, 2.0, 0.5, 0.0)  # looking along +x
    lm = detect_landmarks(left, right, INTR, B, pose, StereoConfig(z_lo=0.0, z_hi=1.2))
    spec = GridSpec((0.0, 0.0), 0.05, (80, 80))
    ev = landmark_evidence(lm, spec)
    rows, cols = np.divmod(ev.index, 80)
    x, _ = spec.cell_to_world(rows, cols)
    occ = ev.phi_o >= 0.5
    assert occ.sum() > 10
    # A few mismatches may survive the gates (see check_plane's 98 %).
    assert np.mean(np.abs(x[occ] - 2.5) <= 3 * sigma_z(2.0, StereoConfig()) + 0.05) >= 0.9
    free = ev.phi_e > 0
    assert free.sum() > 10
    assert np.all(x[free] < 2.5)
