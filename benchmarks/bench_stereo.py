"""Speed of the SIFT stereo front end (target: detect, match, triangulate <= 25 ms at 320x240).

The test pair is synthetic but office-like: a far wall (mildly textured, with
flat painted panels that give SIFT nothing), a textured floor band and three
nearer boxes with their own textures, each layer shifted by its own disparity
(painter's order, far to near), plus independent sensor noise in each image.

The second workload is the one the project feeds SIFT: pairs rendered by
MuJoCo in the built-in office along its survey route (skipped where no GL
context can be made). Views differ in texture and so in keypoints; the row
gives the median view and names the slowest.

Reference, measured in the same run: ``cv2.SIFT.detectAndCompute`` alone on
the left image, with the same detector settings. ``detect_landmarks`` runs it
twice (left and right), so a ratio near 2 means matching, gating and
triangulation cost little next to SIFT itself. The matcher row compares
``fusion.stereo``'s BLAS ratio-test matcher with the ``cv2.BFMatcher``
``knnMatch(k=2)`` loop it replaced, and checks that the matches are the same.

Run ``python -m sonarsift.benchmarks.bench_stereo`` (``--quick`` for fewer repeats).
OpenCV's thread count is left at its default and printed.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from ..fusion import GridSpec, StereoConfig, detect_landmarks, landmark_evidence
from ..fusion.stereo import ratio_matches, sift_detector
from ._timing import main

H, W = 240, 320
FX = FY = 277.0  # 320x240 with a 47° vertical field of view
INTRINSICS = (FX, FY, W / 2, H / 2)
BASELINE = 0.12


def _blobs(rng: np.random.Generator, h: int, w: int, scales=(3, 6, 12), contrast=1.0) -> np.ndarray:
    img = np.zeros((h, w))
    for s in scales:
        small = rng.random((h // s + 2, w // s + 2))
        img += cv2.resize(small, (w + 2 * s, h + 2 * s), interpolation=cv2.INTER_CUBIC)[:h, :w]
    img = (img - img.min()) / (img.max() - img.min())
    return 128 + contrast * 110 * (img - 0.5)


def office_pair(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Make a rectified RGB pair of a layered office-like scene."""
    rng = np.random.default_rng(seed)
    pad = 64
    left = np.zeros((H, W))
    right = np.zeros((H, W))

    def paint(tex: np.ndarray, mask: np.ndarray, d: int) -> None:
        # tex, mask: (H, W + pad) in left-image coordinates; u_R = u_L - d.
        left[mask[:, :W]] = tex[:, :W][mask[:, :W]]
        m = mask[:, d : d + W]
        right[m] = tex[:, d : d + W][m]

    full = np.ones((H, W + pad), bool)
    wall = _blobs(rng, H, W + pad, contrast=0.5)
    yy, xx = np.indices((H, W + pad))
    for x0, w0 in ((30, 60), (200, 80)):  # flat panels: no keypoints there
        wall[(xx >= x0) & (xx < x0 + w0) & (yy >= 30) & (yy < 110)] = 90.0
    paint(wall, full, 8)  # wall at f·b/8 ≈ 4.2 m
    floor = _blobs(rng, H, W + pad, scales=(2, 4), contrast=0.8)
    paint(floor, yy >= 170, 14)
    for x0, y0, w0, h0, d in (
        (40, 90, 70, 100, 22),
        (150, 110, 60, 70, 30),
        (240, 70, 60, 120, 18),
    ):
        box = _blobs(rng, H, W + pad, contrast=1.0)
        paint(box, (xx >= x0) & (xx < x0 + w0) & (yy >= y0) & (yy < y0 + h0), d)
    noise = np.random.default_rng(seed + 1)
    out = []
    for img in (left, right):
        img = np.clip(img + noise.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8)
        out.append(np.dstack([img] * 3))
    return out[0], out[1]


def _pose() -> np.ndarray:
    # Horizontal camera 0.3 m up looking along +x; world z up.
    T = np.eye(4)
    T[:3, 0] = (0.0, -1.0, 0.0)
    T[:3, 1] = (0.0, 0.0, -1.0)
    T[:3, 2] = (1.0, 0.0, 0.0)
    T[:3, 3] = (0.5, 10.0, 0.3)
    return T


def _medians_ms(fns: list, repeats: int) -> list[float]:
    """Median wall time of each function, ms, interleaved so load drift hits all alike."""
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            times[i].append(time.perf_counter() - t0)
    return [1e3 * float(np.median(t)) for t in times]


def office_frames(n: int = 12) -> list:
    """Render 320×240 stereo frames of the built-in office along its survey route.

    The robot stands at ``n`` evenly spaced points of the route, facing the
    next waypoint: the views the survey and the env actually feed SIFT.
    Returns an empty list if no GL context can be made (the row is skipped).
    """
    from .. import sim

    try:
        world = sim.make_world("office", config=sim.WorldConfig(camera_width=W, camera_height=H))
    except sim.GLUnavailableError:  # pragma: no cover - only where GL is missing
        return []
    frames = []
    with world:
        route = world.survey_route()
        for k in np.linspace(0, len(route) - 2, n).round().astype(int):
            (x0, y0), (x1, y1) = route[k], route[k + 1]
            world.reset((x0, y0, float(np.arctan2(y1 - y0, x1 - x0))))
            try:
                frames.append(world.stereo())
            except sim.GLUnavailableError:  # pragma: no cover
                return []
    return frames


def _bf_ratio(dl: np.ndarray, dr: np.ndarray, ratio: float) -> list[tuple[int, int]]:
    # The matcher this module replaced: OpenCV's brute force, k = 2, Lowe's test.
    out = []
    for pair in cv2.BFMatcher(cv2.NORM_L2).knnMatch(dl, dr, k=2):
        if len(pair) == 2 and pair[0].distance < ratio * pair[1].distance:
            out.append((pair[0].queryIdx, pair[0].trainIdx))
    return out


def run(quick: bool = False) -> list[dict]:
    """Time the front end and its grid evidence; see the module docstring."""
    repeats = 5 if quick else 30
    cfg = StereoConfig()
    left, right = office_pair()
    pose = _pose()
    gray = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY)
    sift = sift_detector(cfg.n_features, float(cfg.contrast_threshold))
    # Warm-up (detector creation, first-call allocations) outside the timing.
    lm = detect_landmarks(left, right, INTRINSICS, BASELINE, pose, cfg)
    n_kp = len(sift.detect(gray, None))
    _, dl = sift.detectAndCompute(gray, None)
    _, dr = sift.detectAndCompute(cv2.cvtColor(right, cv2.COLOR_RGB2GRAY), None)
    qi, ti = ratio_matches(dl, dr, cfg.ratio)
    same = set(zip(qi.tolist(), ti.tolist(), strict=True)) == set(_bf_ratio(dl, dr, cfg.ratio))

    seq = StereoConfig(parallel=False)
    two = StereoConfig(octave_layers=2)
    lm2 = detect_landmarks(left, right, INTRINSICS, BASELINE, pose, two)
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.05, shape=(400, 400))
    t_ref, t_tot, t_seq, t_two, t_ev, t_m, t_bf = _medians_ms(
        [
            lambda: sift.detectAndCompute(gray, None),
            lambda: detect_landmarks(left, right, INTRINSICS, BASELINE, pose, cfg),
            lambda: detect_landmarks(left, right, INTRINSICS, BASELINE, pose, seq),
            lambda: detect_landmarks(left, right, INTRINSICS, BASELINE, pose, two),
            lambda: landmark_evidence(lm, spec, cfg),
            lambda: ratio_matches(dl, dr, cfg.ratio),
            lambda: _bf_ratio(dl, dr, cfg.ratio),
        ],
        repeats,
    )
    ev = landmark_evidence(lm, spec, cfg)
    rows = []
    frames = office_frames(4 if quick else 12)
    if frames:
        # Per frame: the median over repeats; the row gives the median frame
        # and names the slowest (views differ in texture, so in keypoints).
        per_frame, n_lms = [], []
        for f in frames:
            args = (f.left, f.right, f.intrinsics, f.baseline, f.left_pose, cfg)
            n_lms.append(len(detect_landmarks(*args)))
            (t_f,) = _medians_ms([lambda a=args: detect_landmarks(*a)], max(repeats // 3, 3))
            per_frame.append(t_f)
        rows.append({
            "what": f"detect_landmarks, rendered office 320x240 pairs ({len(frames)} views of "
                    f"the survey route, {np.median(n_lms):.0f} landmarks median; slowest "
                    f"view {max(per_frame):.1f} ms)",
            "value": float(np.median(per_frame)),
            "unit": "ms",
            "reference": t_ref,
            "ratio": float(np.median(per_frame)) / t_ref,
            "target": "<= 25 ms (median view)",
        })
    return [
        *rows,
        {
            "what": f"detect_landmarks, synthetic textured pair ({n_kp} keypoints/left image, "
            f"{len(lm)} landmarks, cv2 threads {cv2.getNumThreads()})",
            "value": t_tot,
            "unit": "ms",
            "reference": t_ref,
            "ratio": t_tot / t_ref,
            "target": "<= 25 ms (reference: SIFT detectAndCompute on one image)",
        },
        {
            "what": "detect_landmarks, same pair, parallel=False (sequential)",
            "value": t_seq,
            "unit": "ms",
            "reference": t_ref,
            "ratio": t_seq / t_ref,
            "target": "<= 25 ms",
        },
        {
            "what": f"detect_landmarks, same pair, StereoConfig(octave_layers=2) ({len(lm2)} "
            "landmarks)",
            "value": t_two,
            "unit": "ms",
            "reference": t_ref,
            "ratio": t_two / t_ref,
            "target": "<= 25 ms",
        },
        {
            "what": f"ratio-test matcher, {len(dl)}x{len(dr)} descriptors ({len(qi)} matches, "
            f"{'identical to' if same else 'DIFFERENT from'} cv2.BFMatcher knnMatch k=2)",
            "value": t_m,
            "unit": "ms",
            "reference": t_bf,
            "ratio": t_m / t_bf,
            "target": "none (reference: cv2.BFMatcher + ratio loop)",
        },
        {
            "what": f"landmark_evidence, {len(lm)} landmarks -> {len(ev)} cells, 400x400 @ 5 cm",
            "value": t_ev,
            "unit": "ms",
            "reference": None,
            "ratio": None,
            "target": "none (informational)",
        },
    ]


if __name__ == "__main__":
    main(run)
