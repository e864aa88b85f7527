"""SIFT stereo front end: landmarks from a rectified pair, and their grid evidence.

The paper gives no maths for this part; ``docs/model.md`` (section "SIFT
stereo landmarks") states the model followed here:

1. Detect and describe with ``cv2.SIFT_create`` on both images (grayscale).
2. Match left to right by brute-force L2 nearest neighbours (the two nearest
   of every left descriptor, as ``cv2.BFMatcher.knnMatch(k=2)`` gives them,
   from one BLAS product) and Lowe's ratio test, optionally among the right
   keypoints the rectified geometry allows only (``epipolar_search``); keep
   mutual best matches (``cross_check``) and one left keypoint per right one
   (``uniqueness``).
3. Gate each match by the epipolar row difference ``|v_L - v_R|``, the
   disparity bounds ``d_min <= d <= d_max`` (``d = u_L - u_R``), the depth
   ``Z <= z_max`` and the world height band ``z_lo <= z_w <= z_hi`` (features a
   ground robot can hit), then by the dense epipolar patch check
   (``patch_check``): the match must be the unique peak of the normalised
   cross-correlation of its left patch along the right image's rows over the
   disparity range, which rejects matches on textures repeating along the
   epipolar line.
4. Triangulate with the rectified pinhole model, ``Z = f_x b / d``,
   ``X = (u_L - c_x) Z / f_x``, ``Y = (v - c_y) Z / f_y`` (the disparity is
   measured along x, so depth uses ``f_x``), and propagate pixel noise through
   the triangulation Jacobian, which gives ``σ_Z = Z² σ_d / (f_x b)`` along
   the optical axis.
5. Rotate points and covariances into the world with the left camera's
   world-from-camera pose (OpenCV optical frame: x right, y down, z forward).

:func:`landmark_evidence` then turns a frame's landmarks into
:class:`~fusion.types.CellEvidence`: occupied evidence over each landmark's
2-D Gaussian footprint (truncated at ``footprint_sigmas``), weaker free
evidence along the 2-D ray from the camera to the landmark minus
``free_stop_sigmas`` along-ray standard deviations; at most one hit per cell
per frame and hits win over free (OctoMap's rule), because the features of one
surface are not independent measurements.

Only OpenCV and numpy are used; nothing here imports ``mujoco`` or ``sim``.
``cv2.setNumThreads`` is left to the caller.
"""

from __future__ import annotations

import functools
import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from .raycast import ray_cells
from .types import CellEvidence, GridSpec, Landmarks, StereoFrame

__all__ = [
    "StereoConfig",
    "detect_landmarks",
    "landmark_evidence",
    "landmarks_from_frame",
    "ratio_matches",
    "sift_detector",
]

# Tolerance on the orthonormality of a pose's rotation block. Poses built from
# float64 trigonometry are orthonormal to ~1e-15; anything worse than this is
# a wrong input (e.g. a scaled or transposed matrix), not round-off.
_ROTATION_TOL = 1e-6
# Regulariser added to the diagonal of each 2-D covariance (m²) before
# inversion, so that a user-supplied degenerate (zero or rank-1) covariance
# still gives a finite Mahalanobis distance; 1e-12 m² is (1 µm)², far below
# any grid resolution.
_COV_JITTER = 1e-12

#: What :func:`ratio_matches` does with a right keypoint kept by several left
#: ones (``StereoConfig.uniqueness``): keep the closest, drop all, keep all.
UNIQUENESS_RULES = ("best", "drop", "off")


@dataclass(frozen=True)
class StereoConfig:
    """Settings of the SIFT stereo front end and of its grid evidence.

    Parameters
    ----------
    ratio : float, default 0.75
        Lowe's ratio test: keep a match if its distance is below ``ratio``
        times the second-best distance. In (0, 1].
    max_row_diff : float, default 1.0
        Largest epipolar row difference ``|v_L - v_R|`` of a match, pixels
        (the pair is rectified, so true matches lie on the same row).
    d_min, d_max : float, default 1.0, 200.0
        Disparity bounds, pixels, ``0 < d_min < d_max``. ``d_min`` also bounds
        the depth from above (``Z <= f b / d_min``) and keeps ``Z`` finite.
    z_max : float, default 5.0
        Largest depth along the optical axis kept, metres (the sonar's range
        by default: beyond it the depth error ``σ_Z`` grows as ``Z²``).
    z_lo, z_hi : float, default 0.05, 1.0
        World height band, metres: only features with ``z_lo <= z <= z_hi``
        are obstacles for a ground robot (the floor and the ceiling are not).
        Infinite bounds are allowed.
    sigma_d : float, default 0.5
        Disparity noise σ_d, pixels (giving ``σ_Z = Z² σ_d / (f_x b)``).
    sigma_px : float, default 0.5
        Keypoint position noise σ_u = σ_v of the left image, pixels (the
        lateral and vertical uncertainty of a landmark).
    w_occupied : float, default 0.7
        Peak occupied evidence Φ_o of a landmark's footprint.
    w_free : float, default 0.3
        Free evidence Φ_e along a landmark's ray (weaker than a hit: one
        missed feature in front of a surface is weak evidence of free space).
    m_max : float, default 0.98
        Cap on any evidence value, in (0, 1).
    n_features : int, default 400
        Cap on SIFT keypoints per image (``cv2.SIFT_create(nfeatures=...)``:
        the strongest by DoG response are kept, the rest never described);
        0 means no cap. Describing the kept keypoints is about half of SIFT's
        cost, so the cap is the frame-time knob. The default is sized to the
        25 ms budget for a 320×240 pair on 2 cores; more keypoints cost time
        and buy a little fused-map quality, while the SIFT-only map's Brier
        score gets slightly worse (the weaker keypoints mismatch more);
        ``python -m sonarsift.benchmarks.study_sift_features`` measures both
        per cap. Raise it for larger images or a looser budget.
    contrast_threshold : float, default 0.04
        SIFT's ``contrastThreshold`` (OpenCV's default).
    octave_layers : int, default 3
        SIFT's ``nOctaveLayers``: scales sampled per octave (Lowe's 3, which
        his repeatability study found best). With the keypoint cap, 2 is not
        measurably faster at 320×240 (the capped descriptors dominate; see
        ``benchmarks/bench_stereo.py``); it is an option for uncapped use.
    footprint_sigmas : float, default 3.0
        The Gaussian footprint is truncated at this Mahalanobis distance.
    free_stop_sigmas : float, default 2.0
        The free ray stops this many along-ray standard deviations before
        the landmark.
    parallel : bool, default True
        Run SIFT on the left image in a worker thread while the calling
        thread does the right one (same result, less wall time).
    epipolar_search : bool, default False
        Run the ratio test only among the right keypoints the rectified
        geometry allows each left one (``|v_L - v_R| <= max_row_diff`` and
        ``d_min <= u_L - u_R <= d_max``), a lone candidate being kept: the
        ratio test then asks whether the match is unique along its epipolar
        line. Off by default because it was worse in every scene family
        (``python -m sonarsift.benchmarks.study_stereo_phantoms --part
        gates``): with the keypoint cap the true partner is often not among
        the right keypoints, and among the two or three the band leaves, a
        wrong one passes the ratio test far more often than among all of
        them. The ratio test over the whole image also rejects a descriptor
        that looks like something elsewhere, which is what generic features
        (and periodic ones) do.
    cross_check : bool, default True
        Left-right consistency: keep a match only if the left keypoint is
        also the right keypoint's nearest left descriptor (among the left
        keypoints its geometry allows, with ``epipolar_search``): mutual
        best matches only. It removes a look-alike claimed by a left
        keypoint whose own partner was not detected.
    uniqueness : {"best", "drop", "off"}, default "best"
        What to do when several left keypoints keep the same right one:
        keep the closest (``"best"``), drop them all (``"drop"``) or keep
        them all (``"off"``). ``"best"`` because a right keypoint claimed
        twice is mostly a true match plus a left keypoint whose partner the
        right image's keypoint cap did not keep, or one location described
        at two orientations; the closest claimant is the true one in both
        cases, and the ambiguity of periodic textures is the patch check's
        job. Implied by ``cross_check`` (a right keypoint has one nearest
        left keypoint).
    patch_check : int, default 5
        Half-size, pixels, of the patch of the dense epipolar check; 0 turns
        it off. The ``(2h+1)²`` left patch around each match is correlated
        (zero-mean normalised cross-correlation) with the right image at
        every integer disparity in ``[d_min, d_max]``; the match is kept if
        the correlation peaks at its disparity (within 1.5 px) and no other
        peak comes within ``patch_margin``. On a texture that repeats along
        the epipolar line (checker, stripes) a copy a period away in the
        right image can match the descriptor better than the true partner,
        or the true partner may not be a keypoint at all; the dense search
        sees both peaks and drops the ambiguous match. A flat patch grows
        (``2h+1``, ``4h+3``, ... up to 15) and fails if flat at every size;
        a patch that leaves the image passes unjudged. Chosen with the
        study's ``--part patch`` over the office and seeds 0, 3, 4, 5 of
        every family: 5 px with a margin of 0.1 removes most wrong matches on
        periodic panels and keeps most landmarks elsewhere; the cost is one
        ``cv2.matchTemplate`` per surviving match.
    patch_margin : float, default 0.1
        How far every other correlation peak must stay below the match's,
        in ``[0, 2)``. 0 tests the peak's position only; larger values drop
        more ambiguous matches on periodic panels and more good ones
        elsewhere (the study's ``--part patch`` prints both).

    Raises
    ------
    ValueError
        If a setting is out of range; the message names it.
    """

    ratio: float = 0.75
    max_row_diff: float = 1.0
    d_min: float = 1.0
    d_max: float = 200.0
    z_max: float = 5.0
    z_lo: float = 0.05
    z_hi: float = 1.0
    sigma_d: float = 0.5
    sigma_px: float = 0.5
    w_occupied: float = 0.7
    w_free: float = 0.3
    m_max: float = 0.98
    n_features: int = 400
    contrast_threshold: float = 0.04
    octave_layers: int = 3
    footprint_sigmas: float = 3.0
    free_stop_sigmas: float = 2.0
    parallel: bool = True
    epipolar_search: bool = False
    cross_check: bool = True
    uniqueness: str = "best"
    patch_check: int = 5
    patch_margin: float = 0.1

    def __post_init__(self) -> None:
        def positive(name: str) -> float:
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"StereoConfig.{name} must be finite and > 0, got {value!r}")
            return value

        if not 0 < self.ratio <= 1:
            raise ValueError(f"StereoConfig.ratio must be in (0, 1], got {self.ratio!r}")
        for name in (
            "max_row_diff",
            "d_min",
            "d_max",
            "z_max",
            "sigma_d",
            "sigma_px",
            "contrast_threshold",
            "footprint_sigmas",
        ):
            positive(name)
        if not self.d_max > self.d_min:
            raise ValueError(
                f"StereoConfig needs d_min < d_max, got d_min={self.d_min}, d_max={self.d_max}"
            )
        if math.isnan(self.z_lo) or math.isnan(self.z_hi) or not self.z_lo < self.z_hi:
            raise ValueError(
                f"StereoConfig needs z_lo < z_hi (height band), got {self.z_lo}, {self.z_hi}"
            )
        if not 0 < self.m_max < 1:
            raise ValueError(f"StereoConfig.m_max must be in (0, 1), got {self.m_max!r}")
        if not 0 < self.w_occupied <= self.m_max:
            raise ValueError(
                f"StereoConfig.w_occupied must be in (0, m_max={self.m_max}], "
                f"got {self.w_occupied!r}"
            )
        if not 0 <= self.w_free <= self.m_max:
            raise ValueError(
                f"StereoConfig.w_free must be in [0, m_max={self.m_max}], got {self.w_free!r}"
            )
        if not (math.isfinite(self.free_stop_sigmas) and self.free_stop_sigmas >= 0):
            raise ValueError(
                f"StereoConfig.free_stop_sigmas must be finite and >= 0, "
                f"got {self.free_stop_sigmas!r}"
            )
        if int(self.n_features) != self.n_features or self.n_features < 0:
            raise ValueError(
                f"StereoConfig.n_features must be a non-negative integer, got {self.n_features!r}"
            )
        object.__setattr__(self, "n_features", int(self.n_features))
        if int(self.octave_layers) != self.octave_layers or not 1 <= self.octave_layers <= 8:
            raise ValueError(
                f"StereoConfig.octave_layers must be an integer in [1, 8], "
                f"got {self.octave_layers!r}"
            )
        object.__setattr__(self, "octave_layers", int(self.octave_layers))
        for name in ("epipolar_search", "cross_check"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(
                    f"StereoConfig.{name} must be a bool, got {getattr(self, name)!r}"
                )
            object.__setattr__(self, name, bool(getattr(self, name)))
        if self.uniqueness not in UNIQUENESS_RULES:
            raise ValueError(
                f"StereoConfig.uniqueness must be one of {', '.join(UNIQUENESS_RULES)}, "
                f"got {self.uniqueness!r}"
            )
        if (isinstance(self.patch_check, bool) or int(self.patch_check) != self.patch_check
                or not 0 <= self.patch_check <= 16):
            raise ValueError(
                f"StereoConfig.patch_check must be an integer in [0, 16] (0: off), "
                f"got {self.patch_check!r}"
            )
        object.__setattr__(self, "patch_check", int(self.patch_check))
        if not (math.isfinite(self.patch_margin) and 0 <= self.patch_margin < 2):
            raise ValueError(
                f"StereoConfig.patch_margin must be in [0, 2), got {self.patch_margin!r}"
            )


_DEFAULT = StereoConfig()


@functools.lru_cache(maxsize=8)
def sift_detector(n_features: int, contrast_threshold: float, side: int = 0,
                  octave_layers: int = 3) -> cv2.SIFT:
    """Return the SIFT detector for these settings and image ``side`` (0 left, 1 right).

    Creating a SIFT object allocates its tables; do it once per setting per
    process. One object per image side, so the two concurrent
    ``detectAndCompute`` calls never share an object.
    """
    return cv2.SIFT_create(nfeatures=n_features, nOctaveLayers=octave_layers,
                           contrastThreshold=contrast_threshold)


_POOL: tuple[int, ThreadPoolExecutor] | None = None


def _pool() -> ThreadPoolExecutor:
    # One worker thread, created lazily and again after a fork (a forked child
    # inherits the executor object but not its thread).
    global _POOL
    if _POOL is None or _POOL[0] != os.getpid():
        _POOL = (os.getpid(), ThreadPoolExecutor(max_workers=1, thread_name_prefix="sift"))
    return _POOL[1]


def _detect_pair(gl: np.ndarray, gr: np.ndarray, cfg: StereoConfig):
    """SIFT keypoints and descriptors of both images, concurrently if configured."""
    sift_l = sift_detector(cfg.n_features, float(cfg.contrast_threshold), 0, cfg.octave_layers)
    sift_r = sift_detector(cfg.n_features, float(cfg.contrast_threshold), 1, cfg.octave_layers)
    if not cfg.parallel:
        return sift_l.detectAndCompute(gl, None), sift_r.detectAndCompute(gr, None)
    # OpenCV releases the GIL, and SIFT's own parallel loops leave cores idle
    # (octave set-up, keypoint filtering), so the two images overlap well
    # (benchmarks/bench_stereo.py times the pair both ways).
    # SIFT is deterministic, so the result does not depend on this.
    future = _pool().submit(sift_l.detectAndCompute, gl, None)
    right = sift_r.detectAndCompute(gr, None)
    return future.result(), right


@functools.lru_cache(maxsize=1)
def _blas():
    # threadpoolctl's view of the loaded BLAS libraries, found once per process.
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController().select(user_api="blas")


def ratio_matches(
    dl: np.ndarray,
    dr: np.ndarray,
    ratio: float,
    *,
    allowed: np.ndarray | None = None,
    cross_check: bool = False,
    uniqueness: str = "off",
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest right descriptor of each left one, kept if it passes Lowe's ratio test.

    With the keyword defaults, the same matches as
    ``cv2.BFMatcher(NORM_L2).knnMatch(dl, dr, k=2)`` followed by
    ``best < ratio * second``, in about a third of the time: the squared
    distances come from one single-threaded BLAS product,
    ``|a - b|² = |a|² - 2 a·b + |b|²``. OpenCV's SIFT descriptors are integers
    in [0, 255] with ``|a|² ≈ 512²``, so every partial sum is an integer below
    2²⁴ and float32 holds it exactly: there is no cancellation error, and the
    test ``d₁² < ratio² d₂²`` is the distance test squared. Ties go to the
    lower right index, as in the brute-force matcher. Without ``allowed`` it
    needs two right descriptors (the test needs a second best).

    Parameters
    ----------
    dl, dr : (n, D), (m, D) array_like
        Left and right descriptors.
    ratio : float
        Lowe's ratio, in (0, 1].
    allowed : (n, m) bool array_like, optional
        Candidate mask: a left descriptor is matched only among the right
        ones its row allows, and the ratio test compares the best and the
        second best of those (``StereoConfig.epipolar_search``). A left
        descriptor with a single candidate has no second best and keeps it:
        it is the only match the geometry permits, and ``cross_check``
        guards it against a look-alike whose own partner is elsewhere.
    cross_check : bool, default False
        Keep a match ``(i, j)`` only if ``i`` is also the nearest left
        descriptor of ``j`` among the left descriptors ``allowed[:, j]``
        permits (all of them without a mask); ties to the lower left index.
    uniqueness : {"best", "drop", "off"}, default "off"
        A right descriptor kept by several left ones: keep the nearest (ties
        to the lower left index), drop them all, or keep them all.

    Returns
    -------
    qi, ti : (k,) int64
        Indices into ``dl`` and ``dr`` of the accepted matches, ``qi``
        increasing (one match per left descriptor at most).

    Raises
    ------
    ValueError
        If ``allowed`` is not ``(n, m)`` or ``uniqueness`` is unknown.
    """
    if uniqueness not in UNIQUENESS_RULES:
        raise ValueError(
            f"uniqueness must be one of {', '.join(UNIQUENESS_RULES)}, got {uniqueness!r}"
        )
    n, m = dl.shape[0], dr.shape[0]
    if allowed is not None:
        allowed = np.asarray(allowed, dtype=bool)
        if allowed.shape != (n, m):
            raise ValueError(f"allowed must have shape {(n, m)} (left x right), "
                             f"got {allowed.shape}")
    if n == 0 or m == 0 or (allowed is None and m < 2):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    dl = np.ascontiguousarray(dl, dtype=np.float32)
    dr = np.ascontiguousarray(dr, dtype=np.float32)
    # One BLAS thread: a multi-threaded product leaves OpenBLAS's workers
    # spinning for a while after it returns, and on 2 cores that spinning
    # slows the *next* frame's SIFT pair (numpy's and cv2.gemm's OpenBLAS
    # alike). The
    # row-constant |a|² does not change the ranking; it is added back below.
    with _blas().limit(limits=1):
        score = dl @ dr.T
    score *= -2.0
    score += np.einsum("ij,ij->i", dr, dr)[None, :]
    if allowed is not None:
        score[~allowed] = np.inf
    rows = np.arange(n)
    best = np.argmin(score, axis=1)
    s1 = score[rows, best].copy()
    if m >= 2:
        score[rows, best] = np.inf
        s2 = score.min(axis=1)
        score[rows, best] = s1
    else:
        s2 = np.full(n, np.inf, np.float32)
    nl = np.einsum("ij,ij->i", dl, dl)
    d1 = np.maximum(s1 + nl, 0.0)
    d2 = np.maximum(s2 + nl, 0.0)
    # No candidate at all: s1 = inf. A single one: d2 = inf, and the test passes.
    keep = np.isfinite(s1) & (d1 < (ratio * ratio) * d2)
    if cross_check:
        # Column-wise the row constant |a|² does matter, so rank the full
        # squared distances (exact in float32, as above; masked cells stay inf).
        score += nl[:, None]
        back = np.argmin(score, axis=0)
        keep &= back[best] == rows
    qi, ti, dd = rows[keep], best[keep], d1[keep]
    if uniqueness != "off" and ti.size > 1:
        # Group by right index, nearest first, ties to the lower left index.
        order = np.lexsort((qi, dd, ti))
        ts = ti[order]
        first = np.concatenate(([True], ts[1:] != ts[:-1]))
        if uniqueness == "drop":
            last = np.concatenate((ts[1:] != ts[:-1], [True]))
            first &= last  # the group has one member
        sel = np.sort(order[first])
        qi, ti = qi[sel], ti[sel]
    return qi.astype(np.int64), ti.astype(np.int64)


#: A template whose grey levels vary less than this (standard deviation, grey
#: levels) is flat: normalised correlation is undefined on it.
_FLAT_PATCH = 1.0
#: Largest half-size the patch check grows a flat patch to, pixels.
_PATCH_MAX_HALF = 15


def patch_consistency(gl: np.ndarray, gr: np.ndarray, ul: np.ndarray, vl: np.ndarray,
                      d: np.ndarray, cfg: StereoConfig) -> np.ndarray:
    """Which matches the dense epipolar correlation confirms (``StereoConfig.patch_check``).

    For each match, the ``(2h+1)²`` left patch around the keypoint (``h =
    patch_check``) is correlated (zero-mean normalised cross-correlation,
    ``cv2.TM_CCOEFF_NORMED``) with the right image at every integer disparity
    in ``[d_min, d_max]`` and every row within ``max_row_diff``, keeping the
    best row per disparity. The match passes if the correlation peaks within
    1.5 px of its disparity (1 px, plus the rounding of the patch centre to a
    pixel) and every other local maximum of the curve is at least
    ``patch_margin`` below that peak. Unlike the descriptors, the dense search
    does not depend on the right keypoint having been detected, so it sees a
    repeat of the texture along the epipolar line as a second peak.

    A flat patch (a large-scale keypoint inside a uniform region, such as one
    square of a checker) grows to ``2h+1``, ``4h+3``, ... up to
    ``_PATCH_MAX_HALF``; still flat, the match fails (nothing confirms it). A
    patch that leaves the image cannot be judged and passes.

    Returns
    -------
    (k,) bool
    """
    rows_tol = math.floor(cfg.max_row_diff)
    d_lo, d_hi = math.ceil(cfg.d_min), math.floor(cfg.d_max)
    H, W = gl.shape
    ui = np.rint(ul).astype(np.int64)
    vi = np.rint(vl).astype(np.int64)
    keep = np.ones(ul.shape[0], bool)
    if d_hi < d_lo:
        return keep
    n = ul.shape[0]
    curves = np.full((n, d_hi - d_lo + 1), -np.inf, np.float32)
    judged = np.zeros(n, bool)
    fl, fr = gl.astype(np.float32), gr.astype(np.float32)
    # Patch size per match: the first of h, 2h+1, 4h+3, ... whose patch is not
    # flat (standard deviations from box filters, one pass per size tried).
    half = np.full(n, -1, np.int64)
    todo = np.ones(n, bool)
    h = cfg.patch_check
    while todo.any():
        fits = (vi - h - rows_tol >= 0) & (vi + h + rows_tol < H) & (ui - h >= 0) & (ui + h < W)
        todo &= fits  # off the image: cannot be judged (keep stays True)
        if not todo.any():
            break
        size = (2 * h + 1, 2 * h + 1)
        mean = cv2.boxFilter(fl, -1, size, normalize=True, borderType=cv2.BORDER_REPLICATE)
        sq = cv2.boxFilter(fl * fl, -1, size, normalize=True, borderType=cv2.BORDER_REPLICATE)
        idx = np.flatnonzero(todo)
        var = sq[vi[idx], ui[idx]] - mean[vi[idx], ui[idx]] ** 2
        textured = var >= _FLAT_PATCH**2
        half[idx[textured]] = h
        todo[idx[textured]] = False
        if 2 * h + 1 > max(cfg.patch_check, _PATCH_MAX_HALF):
            keep[todo] = False  # flat at every size: nothing confirms the match
            break
        h = 2 * h + 1
    done: dict[tuple[int, int], int] = {}
    for k in np.flatnonzero(half >= 0):
        u, v, h = int(ui[k]), int(vi[k]), int(half[k])
        c_lo, c_hi = max(u - d_hi, h), min(u - d_lo, W - 1 - h)  # right patch centres
        if c_hi < c_lo:
            continue
        judged[k] = True
        # SIFT often describes one location at two orientations: one curve serves both.
        if (u, v) in done:
            curves[k] = curves[done[(u, v)]]
            continue
        done[(u, v)] = k
        tpl = fl[v - h:v + h + 1, u - h:u + h + 1]
        strip = fr[v - h - rows_tol:v + h + rows_tol + 1, c_lo - h:c_hi + h + 1]
        ncc = cv2.matchTemplate(strip, tpl, cv2.TM_CCOEFF_NORMED).max(axis=0)
        # Column c holds disparity u - c: reversed, the curve runs in increasing d.
        curves[k, u - c_hi - d_lo:u - c_lo - d_lo + 1] = ncc[::-1]
    if not judged.any():
        return keep
    c = curves[judged]
    best = np.argmax(c, axis=1)
    rows = np.arange(c.shape[0])
    peak = c[rows, best]
    near = np.abs(best + d_lo - d[judged]) <= 1.5
    # Local maxima (plateaus count once, at their first sample); the global
    # peak's own lobe holds no other maximum, so the best of the rest is the
    # second peak.
    pad = np.pad(c, ((0, 0), (1, 1)), constant_values=-np.inf)
    is_max = (c > pad[:, :-2]) & (c >= pad[:, 2:]) & np.isfinite(c)
    is_max[rows, best] = False
    second = np.where(is_max, c, -np.inf).max(axis=1)
    keep[judged] = near & (second < peak - cfg.patch_margin)
    return keep


def _candidates(pl: np.ndarray, pr: np.ndarray, cfg: StereoConfig) -> np.ndarray:
    """(n, m) mask of the left/right keypoint pairs the rectified geometry allows.

    Same epipolar row within ``max_row_diff`` and disparity ``u_L - u_R`` in
    ``[d_min, d_max]``: exactly the gates :func:`detect_landmarks` applies to
    a match afterwards, so searching inside the mask never admits a match the
    gates would drop.
    """
    dv = np.abs(pl[:, None, 1] - pr[None, :, 1])
    du = pl[:, None, 0] - pr[None, :, 0]
    return (dv <= cfg.max_row_diff) & (du >= cfg.d_min) & (du <= cfg.d_max)


def _gray(img, name: str) -> np.ndarray:
    arr = np.asarray(img)
    if arr.dtype != np.uint8:
        raise ValueError(f"{name} image must be uint8, got dtype {arr.dtype}")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim == 3 and arr.shape[2] == 3:
        return cv2.cvtColor(np.ascontiguousarray(arr), cv2.COLOR_RGB2GRAY)
    if arr.ndim == 2:
        return np.ascontiguousarray(arr)
    raise ValueError(f"{name} image must be (H, W) grayscale or (H, W, 3) RGB, got {arr.shape}")


def _check_pose(pose, name: str = "left_pose") -> np.ndarray:
    T = np.asarray(pose, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"{name} must be a finite 4x4 transform, got shape {T.shape}")
    R = T[:3, :3]
    if (
        not np.allclose(R.T @ R, np.eye(3), atol=_ROTATION_TOL)
        or np.linalg.det(R) <= 0
        or not np.allclose(T[3], (0.0, 0.0, 0.0, 1.0))
    ):
        raise ValueError(
            f"{name} must be a rigid transform (orthonormal rotation, last row 0 0 0 1)"
        )
    return T


def detect_landmarks(
    left,
    right,
    intrinsics,
    baseline: float,
    left_pose,
    config: StereoConfig | None = None,
    *,
    time: float = 0.0,
) -> Landmarks:
    """Triangulate SIFT matches of a rectified stereo pair into world landmarks.

    Implements the SIFT model of docs/model.md: Lowe's ratio test (among the
    epipolar band's candidates with ``epipolar_search``), the cross-check and
    uniqueness rules, gates on the epipolar row difference, the disparity
    bounds, ``Z <= z_max`` and the world height band, the patch check, then
    ``Z = f_x b / d``, ``X = (u_L - c_x) Z / f_x``,
    ``Y = (v_L - c_y) Z / f_y``: with ``f_x != f_y`` depth uses ``f_x``
    (disparity is horizontal) and ``Y`` uses ``f_y``.

    Parameters
    ----------
    left, right : (H, W, 3) or (H, W) uint8
        Rectified RGB or grayscale images of the left and right cameras;
        the right camera sits at ``+baseline`` along the left camera's x axis.
    intrinsics : sequence of 4 float
        ``(fx, fy, cx, cy)`` in pixels, shared by both cameras.
    baseline : float
        Distance between the optical centres, metres (> 0).
    left_pose : (4, 4) array_like
        World-from-camera transform of the left camera, OpenCV optical frame
        (x right, y down, z forward).
    config : StereoConfig, optional
        Settings; defaults to ``StereoConfig()``.
    time : float, keyword-only
        Timestamp copied to the result.

    Returns
    -------
    Landmarks
        World points, world covariances and the left camera centre. The
        covariance propagates ``diag(σ_px², σ_px², σ_d²)`` on ``(u_L, v_L, d)``
        through the triangulation Jacobian, so the optical-axis standard
        deviation is ``σ_Z = Z² σ_d / (f_x b)``, then is rotated
        into the world (``R Σ Rᵀ``). ``Landmarks.empty(camera=...)`` if no
        keypoint or no match survives: that is not an error.

    Raises
    ------
    ValueError
        If the images differ in size or are not uint8 grayscale/RGB, if the
        intrinsics or baseline are not positive and finite, or if
        ``left_pose`` is not a rigid 4×4 transform.

    Notes
    -----
    The SIFT detectors (one per image side) are created once per
    ``(n_features, contrast_threshold, octave_layers)`` per process and cached; with
    ``config.parallel`` the left image is processed in one module-level
    worker thread. ``cv2.setNumThreads`` is the caller's business.
    """
    cfg = _DEFAULT if config is None else config
    left_a = np.asarray(left)
    right_a = np.asarray(right)
    if left_a.shape[:2] != right_a.shape[:2]:
        raise ValueError(
            f"stereo images differ in size: left {left_a.shape}, right {right_a.shape}"
        )
    gl = _gray(left_a, "left")
    gr = _gray(right_a, "right")
    try:
        fx, fy, cx, cy = (float(v) for v in intrinsics)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"intrinsics must be four numbers (fx, fy, cx, cy), got {intrinsics!r}"
        ) from exc
    if not all(math.isfinite(v) for v in (fx, fy, cx, cy)) or fx <= 0 or fy <= 0:
        raise ValueError(f"intrinsics need finite fx, fy > 0 and finite cx, cy, got {intrinsics!r}")
    b = float(baseline)
    if not (math.isfinite(b) and b > 0):
        raise ValueError(f"baseline must be finite and > 0, got {baseline!r}")
    T = _check_pose(left_pose)
    R, t = T[:3, :3], T[:3, 3]
    empty = Landmarks.empty(camera=t.copy(), time=time)

    (kl, dl), (kr, dr) = _detect_pair(gl, gr, cfg)
    if dl is None or len(kl) == 0 or dr is None or len(kr) == 0:
        return empty
    pl = cv2.KeyPoint_convert(kl).astype(np.float64)
    pr = cv2.KeyPoint_convert(kr).astype(np.float64)
    allowed = _candidates(pl, pr, cfg) if cfg.epipolar_search else None
    qi, ti = ratio_matches(dl, dr, cfg.ratio, allowed=allowed, cross_check=cfg.cross_check,
                           uniqueness=cfg.uniqueness)
    if qi.size == 0:
        return empty
    pl, pr = pl[qi], pr[ti]
    ul, vl = pl[:, 0], pl[:, 1]
    d = ul - pr[:, 0]
    keep = (np.abs(vl - pr[:, 1]) <= cfg.max_row_diff) & (d >= cfg.d_min) & (d <= cfg.d_max)
    ul, vl, d = ul[keep], vl[keep], d[keep]
    # d >= d_min > 0 here, so the division is safe.
    fb = fx * b
    Z = fb / d
    X = (ul - cx) * Z / fx
    Y = (vl - cy) * Z / fy
    pc = np.stack([X, Y, Z], axis=1)
    pw = pc @ R.T + t
    keep = (Z <= cfg.z_max) & (pw[:, 2] >= cfg.z_lo) & (pw[:, 2] <= cfg.z_hi)
    if cfg.patch_check and np.any(keep):
        # Last, on the fewest matches: each test is per match, so the order
        # does not change the result.
        keep[keep] = patch_consistency(gl, gr, ul[keep], vl[keep], d[keep], cfg)
    if not np.any(keep):
        return empty
    pc, pw, d = pc[keep], pw[keep], d[keep]
    X, Y, Z = pc.T

    # Jacobian of (X, Y, Z) with respect to (u_L, v_L, d).
    n = Z.shape[0]
    J = np.zeros((n, 3, 3))
    J[:, 0, 0] = Z / fx
    J[:, 0, 2] = -X / d
    J[:, 1, 1] = Z / fy
    J[:, 1, 2] = -Y / d
    J[:, 2, 2] = -Z / d  # = -Z²/(f_x b): σ_Z = Z² σ_d / (f_x b)
    s_in = np.array([cfg.sigma_px**2, cfg.sigma_px**2, cfg.sigma_d**2])
    cov_c = np.einsum("nij,j,nkj->nik", J, s_in, J)
    cov_w = np.einsum("ij,njk,lk->nil", R, cov_c, R)
    # Symmetrise away round-off so downstream Cholesky/inverse see exact symmetry.
    cov_w = 0.5 * (cov_w + np.swapaxes(cov_w, 1, 2))
    return Landmarks(pw, cov_w, t.copy(), time)


def landmarks_from_frame(frame: StereoFrame, config: StereoConfig | None = None) -> Landmarks:
    """:func:`detect_landmarks` on a :class:`~fusion.types.StereoFrame`.

    Parameters
    ----------
    frame : StereoFrame
        The rectified pair, its intrinsics, baseline, left pose and time
        (``right_pose`` is implied by the baseline and not used).
    config : StereoConfig, optional
        Settings; defaults to ``StereoConfig()``.

    Returns
    -------
    Landmarks
        As :func:`detect_landmarks`, stamped with ``frame.time``.
    """
    return detect_landmarks(
        frame.left,
        frame.right,
        frame.intrinsics,
        frame.baseline,
        frame.left_pose,
        config,
        time=frame.time,
    )


def _expand(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For variable-length runs: owner of each element and its position in its run."""
    counts = np.maximum(counts, 0).astype(np.int64)
    owner = np.repeat(np.arange(counts.shape[0]), counts)
    starts = np.cumsum(counts) - counts
    pos = np.arange(owner.shape[0], dtype=np.int64) - starts[owner]
    return owner, pos


def _max_per_cell(idx: np.ndarray, val: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reduce to unique sorted cell indices, keeping the largest value of each (max, not sum)."""
    if idx.size == 0:
        return idx, val
    order = np.argsort(idx, kind="stable")
    idx_s = idx[order]
    val_s = val[order]
    first = np.flatnonzero(np.concatenate(([True], idx_s[1:] != idx_s[:-1])))
    return idx_s[first], np.maximum.reduceat(val_s, first)


def _footprints(
    p: np.ndarray, cov: np.ndarray, spec: GridSpec, cfg: StereoConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Occupied evidence of every landmark's truncated 2-D Gaussian footprint.

    Returns flat cell indices (may repeat across landmarks) and values.
    """
    index, _, m2 = footprint_pairs(p, cov, spec, cfg.footprint_sigmas)
    return index, cfg.w_occupied * np.exp(-0.5 * m2)


def footprint_pairs(
    p: np.ndarray, cov: np.ndarray, spec: GridSpec, k: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (cell, landmark) pair of the footprints truncated at Mahalanobis distance ``k``.

    Returns flat cell indices, the landmark of each pair (each landmark's
    cells once) and the squared Mahalanobis distance ``m²`` of the cell's
    point nearest to the landmark, ``m² <= k²``. Shared by the paper's
    footprint (:func:`_footprints`) and the measured model's binning
    (:func:`fusion.stereo_calibration.landmark_bins`), so both see the same
    cells and distances.
    """
    res = spec.resolution
    ox, oy = spec.origin
    rows, cols = spec.shape
    sxx = cov[:, 0, 0] + _COV_JITTER
    syy = cov[:, 1, 1] + _COV_JITTER
    sxy = cov[:, 0, 1]
    # Clamped so that a non-positive-definite input cannot divide by zero.
    det = np.maximum(sxx * syy - sxy * sxy, _COV_JITTER**2)
    # Precision matrix [[a, b], [b, c]].
    a, bb, c = syy / det, -sxy / det, sxx / det
    px, py = p[:, 0], p[:, 1]

    # Rows whose y-range meets the ellipse's y-extent ±k·σ_y, clipped to the grid.
    hy = k * np.sqrt(syy)
    r0 = np.maximum(np.floor((py - hy - oy) / res), 0).astype(np.int64)
    r1 = np.minimum(np.floor((py + hy - oy) / res), rows - 1).astype(np.int64)
    lm, rpos = _expand(r1 - r0 + 1)
    if lm.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float64)
    r = r0[lm] + rpos
    # Within the row's y-interval [ylo, yhi], the ellipse's x-range is inside
    # [min x_c - max hw, max x_c + max hw]: x_c(y) (the centre line) is linear
    # in y and the half-width hw(y) peaks at the y nearest to the landmark.
    ylo = oy + r * res
    yhi = ylo + res
    slope = sxy[lm] / syy[lm]
    xc_lo = px[lm] + slope * (ylo - py[lm])
    xc_hi = px[lm] + slope * (yhi - py[lm])
    ystar = np.clip(py[lm], ylo, yhi)
    cond_x = np.maximum(sxx[lm] - sxy[lm] * slope, 0.0)  # conditional variance of x given y
    frac = np.maximum(k * k - (ystar - py[lm]) ** 2 / syy[lm], 0.0)
    hw = np.sqrt(cond_x * frac)
    xmin = np.minimum(xc_lo, xc_hi) - hw
    xmax = np.maximum(xc_lo, xc_hi) + hw
    c0 = np.maximum(np.floor((xmin - ox) / res), 0).astype(np.int64)
    c1 = np.minimum(np.floor((xmax - ox) / res), cols - 1).astype(np.int64)
    seg, cpos = _expand(c1 - c0 + 1)
    if seg.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float64)
    cc = c0[seg] + cpos
    rr = r[seg]
    li = lm[seg]
    # The Gaussian is evaluated at the cell's point nearest (Euclidean) to the
    # landmark, so the landmark's own cell always gets the peak weight even
    # when the footprint is narrower than a cell (lateral σ is millimetres).
    xl = ox + cc * res
    yl = oy + rr * res
    dx = px[li] - np.clip(px[li], xl, xl + res)
    dy = py[li] - np.clip(py[li], yl, yl + res)
    m2 = a[li] * dx * dx + 2.0 * bb[li] * dx * dy + c[li] * dy * dy
    inside = m2 <= k * k
    return rr[inside] * cols + cc[inside], li[inside], m2[inside]


def _free_rays(
    cam: np.ndarray, p: np.ndarray, cov: np.ndarray, spec: GridSpec, cfg: StereoConfig
) -> np.ndarray:
    """Flat indices of the cells the 2-D rays camera → (landmark − stop) pass through.

    The exact grid walk of :func:`~fusion.raycast.ray_cells` (every cell the
    segment enters, its corner-clipped cells included, the stop point's cell
    last), clipped to the grid; unique and sorted.
    """
    v = p[:, :2] - cam[None, :2]
    length = np.hypot(v[:, 0], v[:, 1])
    ok = length > 0
    u = np.zeros_like(v)
    u[ok] = v[ok] / length[ok, None]
    # Along-ray standard deviation of the landmark's 2-D position: sqrt(uᵀ Σ u).
    var_along = (
        u[:, 0] ** 2 * cov[:, 0, 0]
        + 2 * u[:, 0] * u[:, 1] * cov[:, 0, 1]
        + u[:, 1] ** 2 * cov[:, 1, 1]
    )
    stop = length - cfg.free_stop_sigmas * np.sqrt(np.maximum(var_along, 0.0))
    # A landmark at the camera or within its stop distance frees nothing.
    keep = ok & (stop > 0)
    if not np.any(keep):
        return np.zeros(0, np.int64)
    ends = cam[None, :2] + u[keep] * stop[keep, None]
    # ray_cells clips each walk to the grid, so the work is bounded by the
    # grid even for a camera or landmark far off it.
    index, _ = ray_cells(spec, cam[:2], ends)
    return np.unique(index)


def landmark_evidence(
    lm: Landmarks, spec: GridSpec, config: StereoConfig | None = None, *, model=None
) -> CellEvidence:
    """Occupied and free grid evidence of one frame's landmarks (docs/model.md, SIFT section).

    With ``model=SiftModel(inverse="calibrated")`` the evidence is the
    measured table's instead
    (:func:`fusion.stereo_calibration.calibrated_landmark_evidence`: the
    same cells, each with its bin's matched pair). Otherwise (``model`` None
    or ``inverse="paper"``) it is the paper model below.

    Each landmark gives occupied evidence ``Φ_o = w_occupied · exp(-½ m²)``
    over its 2-D footprint, ``m`` the Mahalanobis distance under the (x, y)
    block of its world covariance, truncated at ``m <= footprint_sigmas``;
    and free evidence ``Φ_e = w_free`` on the cells of the 2-D ray from the
    camera centre to the landmark, stopped ``free_stop_sigmas`` along-ray
    standard deviations short of it. The landmarks' heights are not used
    here: :func:`detect_landmarks` already applied the height band.

    Parameters
    ----------
    lm : Landmarks
        One frame's landmarks (world frame) and camera centre.
    spec : GridSpec
        The grid the evidence is for.
    config : StereoConfig, optional
        Weights, cap and truncation; defaults to ``StereoConfig()``. The
        measured model takes only the cap ``m_max`` from it.
    model : SiftModel, optional
        The inverse model (:class:`fusion.stereo_calibration.SiftModel`);
        None is the paper model, bit for bit the same as
        ``SiftModel(inverse="paper")``.

    Returns
    -------
    CellEvidence
        Unique flat indices in increasing order. Rules: at most one hit per
        cell per frame (the largest footprint value over the landmarks, not
        a sum, since the features of one surface are not independent); a
        cell with occupied evidence gets no free evidence from the same
        frame (hits win, as in OctoMap); values clipped to ``[0, m_max]``
        and ``Φ_o + Φ_e <= 1`` (each cell carries one of the two); cells off
        the grid are dropped, never wrapped.

    Notes
    -----
    Discretisation: the Gaussian is
    evaluated at the point of each cell nearest to the landmark, not at the
    cell centre, so a footprint narrower than a cell (lateral σ is a few
    millimetres at 1 m) still marks the landmark's own cell at the peak
    weight. Work is proportional to the footprints' areas and the rays'
    lengths, not to the grid.
    """
    cfg = _DEFAULT if config is None else config
    if model is not None:
        # Imported here: the measured model's module imports this one.
        from .stereo_calibration import SiftModel, calibrated_landmark_evidence

        if not isinstance(model, SiftModel):
            raise ValueError(f"model must be a SiftModel, got {type(model).__name__}")
        if model.inverse == "calibrated":
            return calibrated_landmark_evidence(lm, spec, model, cfg.m_max)
    if len(lm) == 0:
        return CellEvidence.empty()
    p = lm.points
    cov = lm.cov[:, :2, :2]
    if np.any(cov[:, 0, 0] < 0) or np.any(cov[:, 1, 1] < 0):
        raise ValueError("Landmarks.cov has negative variances (not a covariance)")
    occ_idx, occ_val = _max_per_cell(*_footprints(p, cov, spec, cfg))
    free_idx = _free_rays(lm.camera, p, cov, spec, cfg) if cfg.w_free > 0 else np.zeros(0, np.int64)
    # Hits win over free within one frame.
    free_idx = free_idx[~np.isin(free_idx, occ_idx, assume_unique=True)]
    index = np.concatenate([occ_idx, free_idx])
    phi_o = np.concatenate([np.clip(occ_val, 0.0, cfg.m_max), np.zeros(free_idx.size)])
    phi_e = np.concatenate(
        [np.zeros(occ_idx.size), np.full(free_idx.size, min(cfg.w_free, cfg.m_max))]
    )
    order = np.argsort(index, kind="stable")
    return CellEvidence(
        index[order], phi_o[order].astype(np.float32), phi_e[order].astype(np.float32)
    )
