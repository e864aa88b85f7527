"""The mapper: per-sensor Bayes and DS grids fed from one stream, fused on request.

Besides the grids it owns what is read off them: every map variant over the
whole grid or a window of it (:meth:`Mapper.layer`, :meth:`Mapper.maps`), the
occupancy-like map a planner gets of each variant (:func:`planning_map`), and
the robot's own footprint and driven track as free evidence
(:func:`footprint_cells`, :meth:`Mapper.add_footprint`, :meth:`Mapper.add_track`).
"""

from __future__ import annotations

import copy
import math
from typing import TYPE_CHECKING

import numpy as np

from .bayes import FOOTPRINT_ERROR, BayesGrid, check_window
from .combine import (
    FusionConfig,
    bayes_fuse,
    check_t_o,
    discounted_combine,
    ds_combine,
    logodds_fuse,
    pignistic,
)
from .ds import DSGrid
from .sonar import SonarModel, apply_scan
from .stereo_calibration import SiftModel
from .types import CellEvidence, GridSpec, Landmarks, SonarScan, StereoFrame

if TYPE_CHECKING:  # fusion.stereo is written separately and imported lazily
    from .stereo import StereoConfig

__all__ = ["MAP_NAMES", "PLANNING_MAPS", "Mapper", "check_low_band", "footprint_cells",
           "planning_map"]

_SENSORS = ("sonar", "sift", "fused", "footprint")

#: Keys of :meth:`Mapper.maps`, in order.
MAP_NAMES = ("bayes_sonar", "bayes_sift", "bayes_fused", "ds_sonar", "ds_sift", "ds_fused",
             "ds_m_o", "ds_m_e", "ds_m_oe", "ds_conflict")
#: Map variants a planner can plan on (:func:`planning_map`).
PLANNING_MAPS = MAP_NAMES[:-1]
#: Layers of :meth:`Mapper.maps` each planning map is made of.
_PLANNING_SOURCES = {name: (name,) for name in PLANNING_MAPS}
_PLANNING_SOURCES["ds_m_oe"] = ("ds_m_o", "ds_m_oe")
_METHODS = {"bayes": "bayes_fused", "ds": "ds_fused"}


def _planning_from(name: str, get) -> np.ndarray:
    """Build the planning map ``name`` from ``get(layer)``, the layers of :meth:`Mapper.maps`."""
    if name == "ds_m_e":
        return (np.float32(1.0) - np.asarray(get("ds_m_e"), dtype=np.float32)).astype(np.float32)
    if name == "ds_m_oe":
        return np.maximum(np.asarray(get("ds_m_o"), dtype=np.float32),
                          np.asarray(get("ds_m_oe"), dtype=np.float32)).astype(np.float32)
    return np.array(get(name), dtype=np.float32)


def planning_map(name: str, maps) -> np.ndarray:
    """Return the occupancy-like map (high = obstacle) a planner gets for variant ``name``.

    - ``bayes_sonar``, ``bayes_sift``, ``bayes_fused``: P(occupied) as it is.
    - ``ds_sonar``, ``ds_sift``, ``ds_fused``: the pignistic BetP(o) (the paper's Fig. 9).
    - ``ds_m_o``: m_o read as P(occupied); cells without evidence (m_o = 0) look
      free, as the black region the paper plans in (Fig. 6).
    - ``ds_m_e``: 1 − m_e; cells without evidence count as obstacles (the robot
      only drives where emptiness is confirmed, Fig. 7).
    - ``ds_m_oe``: max(m_o, m_oe): a cell is blocked where it is probably occupied
      or mostly unknown, so the path stays in the low-ignorance region the
      paper plans in (Fig. 8) without crossing confirmed obstacles.

    Parameters
    ----------
    name : str
        One of :data:`PLANNING_MAPS`.
    maps : mapping of str to array
        The layers of :meth:`Mapper.maps` (e.g. saved maps loaded back); only
        the ones ``name`` needs are read.

    Returns
    -------
    ndarray, float32
        A new array of the layers' shape. :meth:`Mapper.planning_map` gives
        the same values straight from a mapper.

    Raises
    ------
    ValueError
        An unknown ``name``, or ``maps`` lacking a layer it needs.
    """
    if name not in _PLANNING_SOURCES:
        raise ValueError(f"no planning map called {name!r}; choose one of {PLANNING_MAPS}")
    missing = [k for k in _PLANNING_SOURCES[name] if k not in maps]
    if missing:
        raise ValueError(f"planning map {name!r} needs the layer(s) {missing}, which maps lacks")
    return _planning_from(name, maps.__getitem__)


def check_low_band(band) -> tuple[float, float] | None:
    """Return ``band`` as finite floats ``(z_lo, z_hi)``, ``z_lo < z_hi``, or None; else raise."""
    if band is None:
        return None
    try:
        lo, hi = (float(v) for v in band)
    except (TypeError, ValueError):
        raise ValueError(f"low_band must be a pair (z_lo, z_hi) of heights, got {band!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"low_band needs finite heights z_lo < z_hi, got {band!r}")
    return lo, hi


# --------------------------------------------------------------------------- footprint


def _polygon(footprint) -> np.ndarray:
    """``footprint`` as a counter-clockwise convex ``(K, 2)`` float64 polygon, or raise."""
    p = np.asarray(footprint, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or not np.all(np.isfinite(p)):
        raise ValueError("footprint must be a (K, 2) array of finite polygon vertices (x, y) "
                         f"in the robot's frame, got shape {p.shape}")
    # Drop repeated consecutive vertices, including a closing copy of the first.
    keep = np.any(p != np.roll(p, 1, axis=0), axis=1)
    p = p[keep]
    if p.shape[0] < 3:
        raise ValueError(f"footprint needs at least 3 distinct vertices, got {p.shape[0]}")
    scale2 = float(np.ptp(p, axis=0).max()) ** 2
    nxt = np.roll(p, -1, axis=0)
    area = 0.5 * float(np.sum(p[:, 0] * nxt[:, 1] - nxt[:, 0] * p[:, 1]))
    if abs(area) <= 1e-12 * scale2:
        raise ValueError("footprint polygon has zero area")
    if area < 0:
        p = p[::-1].copy()
    e_in = p - np.roll(p, 1, axis=0)
    e_out = np.roll(p, -1, axis=0) - p
    turn = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
    total = float(np.sum(np.arctan2(turn, np.sum(e_in * e_out, axis=1))))
    if np.any(turn < -1e-12 * scale2) or abs(total - 2.0 * math.pi) > 1e-6:
        raise ValueError("footprint polygon must be convex and simple (split a non-convex "
                         "footprint into convex parts and add each)")
    return p


def _pose(pose, what: str = "pose") -> np.ndarray:
    q = np.asarray(pose, dtype=np.float64).reshape(-1)
    if q.shape != (3,) or not np.all(np.isfinite(q)):
        raise ValueError(f"{what} must be three finite numbers (x, y, theta), got {pose!r}")
    return q


def _covered(spec: GridSpec, pose: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Flat indices (ascending) of the cells whose whole square lies inside ``poly`` at ``pose``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    wx = pose[0] + c * poly[:, 0] - s * poly[:, 1]
    wy = pose[1] + s * poly[:, 0] + c * poly[:, 1]
    ox, oy = spec.origin
    res = spec.resolution
    rows, cols = spec.shape
    # Candidate cells: those inside the polygon's bounding box, clipped to the
    # grid in floating point first (a far-off pose must not overflow an int).
    j0 = int(min(max(math.floor((wx.min() - ox) / res), 0.0), cols))
    j1 = int(min(max(math.ceil((wx.max() - ox) / res), 0.0), cols))
    i0 = int(min(max(math.floor((wy.min() - oy) / res), 0.0), rows))
    i1 = int(min(max(math.ceil((wy.max() - oy) / res), 0.0), rows))
    if j1 <= j0 or i1 <= i0:
        return np.zeros(0, np.int64)
    xc = ox + res * np.arange(j0, j1 + 1, dtype=np.float64)  # cell corners
    yc = oy + res * np.arange(i0, i1 + 1, dtype=np.float64)
    inside = np.ones((yc.size, xc.size), bool)
    for k in range(wx.size):
        ax, ay = wx[k], wy[k]
        ex, ey = wx[(k + 1) % wx.size] - ax, wy[(k + 1) % wx.size] - ay
        inside &= (ex * (yc[:, None] - ay) - ey * (xc[None, :] - ax)) >= 0.0
    full = inside[:-1, :-1] & inside[1:, :-1] & inside[:-1, 1:] & inside[1:, 1:]
    rr, cc = np.nonzero(full)
    return ((rr + i0) * cols + (cc + j0)).astype(np.int64)


def footprint_cells(spec: GridSpec, pose, footprint) -> np.ndarray:
    """Cells fully covered by the robot's footprint polygon at ``pose``: flat indices, ascending.

    A cell counts only if its whole square lies inside the polygon (closed,
    evaluated in float64): for a convex polygon that is exactly "all four
    corners inside". A cell the footprint only partly covers — e.g. a wall
    cell the robot brushed — is never included. Cells off the grid are
    dropped.

    Parameters
    ----------
    spec : GridSpec
        Grid geometry.
    pose : array_like, shape (3,)
        The robot's ``(x, y, θ)`` in the world frame.
    footprint : array_like, shape (K, 2)
        Convex polygon of the robot's outline in its own frame (x forward,
        y left), vertices in either order; e.g. a box
        ``[(-back, -right), (front, -right), (front, left), (-back, left)]``.

    Raises
    ------
    ValueError
        A pose that is not three finite numbers, or a footprint that is not a
        convex, simple polygon of positive area.
    """
    if not isinstance(spec, GridSpec):
        raise ValueError(f"footprint_cells needs a GridSpec, got {type(spec).__name__}")
    return _covered(spec, _pose(pose), _polygon(footprint))


# --------------------------------------------------------------------------- Mapper


class Mapper:
    """Sonar and SIFT grids for both methods, built from the same measurements.

    Keeps four grids: ``bayes_sonar`` and ``ds_sonar`` (fed by
    :meth:`add_scan`; one evidence computation feeds both), ``bayes_sift``
    and ``ds_sift`` (fed by :meth:`add_landmarks`). Fused maps are computed on
    request by the rules of ``fusion`` (:class:`~fusion.FusionConfig`); by
    default the paper's: Bayes by eqs. (4)–(5) (:func:`~fusion.bayes_fuse`),
    DS by Dempster's rule between the two sensor mass grids
    (:func:`~fusion.ds_combine`). :meth:`add_footprint` and :meth:`add_track`
    certify the cells the robot's body covered as free in all four grids
    (docs/fusion.md, "Footprint"). Deterministic: the same inputs in the
    same order give bit-identical grids.

    Parameters
    ----------
    spec : GridSpec
        Geometry of every grid.
    sonar_model : SonarModel, optional
        Sonar inverse model; default ``SonarModel()``.
    stereo_config : StereoConfig, optional
        Passed to ``fusion.stereo`` (``None``: its defaults).
    sift_model : SiftModel, optional
        SIFT landmark inverse model (:class:`~fusion.stereo_calibration.SiftModel`:
        the paper's assumed weights or the measured table); default
        ``SiftModel()``, the paper's.
    t_o : float, optional
        Threshold of eq. (4) for the "t_o" Bayes rule, ½ < T_o ≤ 1; the same
        as ``fusion=FusionConfig(t_o=...)`` (giving both with different
        values is a ``ValueError``). The paper gives no value; the default
        0.9 means "one sensor is at least 90 % sure" before rule 1 declares
        the cell occupied. With the grids clamped to P ≤ 0.97 (float32
        0.97000003), T_o above that disables rule 1, while a low T_o such as
        0.6 turns every faint hint of either sensor into certainty (a worse
        Brier score of the fused map; docs/fusion.md shows how to measure it
        on a recorded survey).
    fusion : FusionConfig, optional
        The fusion rules of both methods and their settings; default
        ``FusionConfig()``, the paper's rules (T_o threshold rule, Dempster's
        rule), with ``t_o`` if given.
    low_band : (float, float), optional
        Heights ``(z_lo, z_hi)``, metres, of the band the robot's body sweeps
        below the sonar ring, which the ring's cones never see (an obstacle
        lower than the transducers). SIFT landmarks with ``z_lo <= z < z_hi``
        also feed a second pair of grids, ``bayes_low`` and ``ds_low``, with
        their occupied evidence only (same cells and values for both
        methods), and the fused maps add them by the "either band" rule (see
        :meth:`bayes_fused`): the sonar's free evidence is about its own plane
        and cannot clear an obstacle under it. ``None`` (default, the
        paper's mapper): no such grids, the fused maps are the two-sensor
        rules alone.
    footprint_error : float
        Probability ε that the footprint wrongly certifies a cell free (pose
        error, or an obstacle placed there later), 0 < ε < 1 − 0.97; default
        1e-3. A certified cell's P(occupied) and BetP stay at most
        :func:`~fusion.bayes.certified_bound` (ε, 0.97) (about 0.03 at the
        default) whatever later sensor evidence says.
    """

    def __init__(
        self,
        spec: GridSpec,
        *,
        sonar_model: SonarModel | None = None,
        stereo_config: StereoConfig | None = None,
        sift_model: SiftModel | None = None,
        t_o: float | None = None,
        fusion: FusionConfig | None = None,
        low_band: tuple[float, float] | None = None,
        footprint_error: float = FOOTPRINT_ERROR,
    ) -> None:
        if not isinstance(spec, GridSpec):
            raise ValueError(f"Mapper needs a GridSpec, got {type(spec).__name__}")
        if sonar_model is not None and not isinstance(sonar_model, SonarModel):
            raise ValueError(f"sonar_model must be a SonarModel, got {type(sonar_model).__name__}")
        self.spec = spec
        self.sonar_model = sonar_model if sonar_model is not None else SonarModel()
        self.stereo_config = stereo_config
        if sift_model is not None and not isinstance(sift_model, SiftModel):
            raise ValueError(f"sift_model must be a SiftModel, got {type(sift_model).__name__}")
        self.sift_model = sift_model if sift_model is not None else SiftModel()
        if fusion is None:
            fusion = FusionConfig() if t_o is None else FusionConfig(t_o=check_t_o(t_o))
        elif not isinstance(fusion, FusionConfig):
            raise ValueError(f"fusion must be a FusionConfig, got {type(fusion).__name__}")
        elif t_o is not None and check_t_o(t_o) != fusion.t_o:
            raise ValueError(f"t_o={t_o!r} differs from fusion.t_o={fusion.t_o!r}; give T_o "
                             "once, in the FusionConfig")
        self.fusion = fusion
        self.bayes_sonar = BayesGrid(spec, footprint_error=footprint_error)
        self.bayes_sift = BayesGrid(spec, footprint_error=footprint_error)
        self.footprint_error = self.bayes_sonar.footprint_error
        cap = self.bayes_sonar.certified_max
        self.ds_sonar = DSGrid(spec, footprint_error=footprint_error, certified_max=cap)
        self.ds_sift = DSGrid(spec, footprint_error=footprint_error, certified_max=cap)
        self.low_band = check_low_band(low_band)
        if self.low_band is None:
            self.bayes_low = self.ds_low = None
        else:
            self.bayes_low = BayesGrid(spec, footprint_error=footprint_error)
            self.ds_low = DSGrid(spec, footprint_error=footprint_error, certified_max=cap)

    @property
    def t_o(self) -> float:
        """T_o of the "t_o" Bayes rule (``fusion.t_o``)."""
        return self.fusion.t_o

    def with_fusion(self, fusion: FusionConfig) -> Mapper:
        """Return a mapper that shares this one's grids but fuses them by the rules ``fusion``.

        Nothing is copied: evidence added to either mapper shows in both.
        Cheap, because every fusion rule is computed on request from the
        grids, so one survey's maps can be read under every rule.

        Raises
        ------
        ValueError
            If ``fusion`` is not a :class:`~fusion.FusionConfig`.
        """
        if not isinstance(fusion, FusionConfig):
            raise ValueError(f"fusion must be a FusionConfig, got {type(fusion).__name__}")
        view = copy.copy(self)
        view.fusion = fusion
        return view

    @property
    def certified_max(self) -> float:
        """Highest P(occupied) / BetP a cell certified by the footprint can reach (< ½)."""
        return self.bayes_sonar.certified_max

    # ------------------------------------------------------------------ evidence

    def add_scan(self, scan: SonarScan) -> int:
        """Apply a sonar scan to ``bayes_sonar`` and ``ds_sonar`` (shared evidence, computed once).

        The beam geometry (aperture, blind zone, maximum range) is the scan's,
        the inverse-model settings are ``sonar_model``'s. Returns the number of
        cell evidences applied to each grid.
        """
        return apply_scan(scan, self.sonar_model, self.spec, bayes=self.bayes_sonar,
                          ds=self.ds_sonar)

    def add_landmarks(self, lm: Landmarks) -> None:
        """Apply landmarks to ``bayes_sift`` and ``ds_sift`` via ``fusion.landmark_evidence``.

        The evidence is computed once, with ``stereo_config`` and ``sift_model``.
        """
        from .stereo import landmark_evidence

        if not isinstance(lm, Landmarks):
            raise ValueError(f"expected Landmarks, got {type(lm).__name__}")
        ev = landmark_evidence(lm, self.spec, self.stereo_config, model=self.sift_model)
        self.bayes_sift.update_cells(ev)
        self.ds_sift.update_cells(ev)
        if self.low_band is not None and len(lm):
            self._add_low(lm)

    def _add_low(self, lm: Landmarks) -> None:
        # Only landmarks placed to within a cell (xy standard deviation, largest
        # axis) and only the cell each one lies in: nothing in these grids ever
        # frees a cell but the body, so a footprint's blur along a far
        # landmark's depth would stay for good.
        z = lm.points[:, 2]
        sd = np.sqrt(np.linalg.eigvalsh(lm.cov[:, :2, :2])[:, -1].clip(min=0.0))
        low = (z >= self.low_band[0]) & (z < self.low_band[1]) & (sd <= self.spec.resolution)
        if not low.any():
            return
        from .stereo import landmark_evidence

        sub = Landmarks(lm.points[low], lm.cov[low], lm.camera, lm.time)
        e = landmark_evidence(sub, self.spec, self.stereo_config, model=self.sift_model)
        r, c = self.spec.world_to_cell(sub.points[:, 0], sub.points[:, 1], check=False)
        on = self.spec.in_bounds(r, c)
        own = np.ravel_multi_index((r[on], c[on]), self.spec.shape)
        hit = np.isin(e.index, own) & (e.phi_o > e.phi_e)
        if not hit.any():
            return
        ev = CellEvidence(e.index[hit], e.phi_o[hit], np.zeros(int(hit.sum()), np.float32))
        self.bayes_low.update_cells(ev)
        self.ds_low.update_cells(ev)

    def add_stereo(self, frame: StereoFrame) -> Landmarks:
        """Detect landmarks (``fusion.landmarks_from_frame``), apply and return them."""
        from .stereo import landmarks_from_frame

        lm = landmarks_from_frame(frame, self.stereo_config)
        self.add_landmarks(lm)
        return lm

    def _grids(self) -> tuple:
        low = () if self.low_band is None else (self.bayes_low, self.ds_low)
        return (self.bayes_sonar, self.bayes_sift, self.ds_sonar, self.ds_sift, *low)

    def _certify(self, cells: np.ndarray) -> None:
        for g in self._grids():
            g.certify_free(cells)

    def _low_share(self, grid, values: np.ndarray, window) -> np.ndarray:
        """P(obstacle in the low band) per cell: ``values`` where it has a hit, else 0.

        Cells the body certified free are 0 (the chassis swept the band there).
        """
        w = (slice(None), slice(None)) if window is None else check_window(window)
        seen = grid._observed[w] & ~grid._certified[w]
        return np.where(seen, values, np.float32(0.0)).astype(np.float32)

    def low_layer(self, method: str = "bayes", window=None) -> np.ndarray | None:
        """``(H, W)`` float32 P(obstacle under the sonar ring) by ``method``; None without a band.

        ``"bayes"``: P(occupied) of ``bayes_low``; ``"ds"``: m_o of ``ds_low``;
        0 in cells no landmark of the band hit and in cells the body
        certified free. This is the share the fused maps add by the "either
        band" rule, and what a guard reads to keep the chassis off obstacles
        no echo shows (``planner.SafetyGuard.check(low_grid=...)``).
        ``window=(rows, cols)``: that crop only.
        """
        if method not in _METHODS:
            raise ValueError(f"method must be 'bayes' or 'ds', got {method!r}")
        if self.low_band is None:
            return None
        if method == "bayes":
            return self._low_share(self.bayes_low, self.bayes_low.prob(window), window)
        w = (slice(None), slice(None)) if window is None else check_window(window)
        return self._low_share(self.ds_low, self.ds_low.masses[w][..., 0], window)

    def _with_low_bayes(self, p: np.ndarray, window) -> np.ndarray:
        if self.low_band is None:
            return p
        q = self.low_layer("bayes", window)
        hit = q > 0
        if not hit.any():
            return p
        out = np.array(p, dtype=np.float32, copy=True)
        ph, qh = p[hit].astype(np.float64), q[hit].astype(np.float64)
        either = 1.0 - (1.0 - ph) * (1.0 - qh)
        # Never past the grids' clamp on account of the low band (a rule such
        # as T_o may already have put p there).
        out[hit] = np.maximum(ph, np.minimum(either, self.bayes_low.p_max))
        return out

    def _with_low_ds(self, fused: tuple[np.ndarray, np.ndarray], window):
        if self.low_band is None:
            return fused
        m, k = fused
        q = self.low_layer("ds", window)
        hit = q > 0
        if not hit.any():
            return fused
        out = np.array(m, copy=True)
        qh = q[hit].astype(np.float64)
        o, e = m[hit][:, 0].astype(np.float64), m[hit][:, 1].astype(np.float64)
        o2, e2 = 1.0 - (1.0 - o) * (1.0 - qh), e * (1.0 - qh)
        out[hit] = np.stack([o2, e2, np.maximum(0.0, 1.0 - o2 - e2)], axis=1)
        return out, k

    def add_footprint(self, pose, footprint) -> int:
        """Certify free the cells the robot's footprint fully covers at ``pose``, in all four grids.

        The cells are those of :func:`footprint_cells` (whole cell square
        inside the polygon; partly covered cells are untouched). Each grid
        applies its ``certify_free``: Bayes adds logit ε once per cell and
        shifts the cell's clamp by it, DS combines the mass (0, 1 − 2ε, 2ε)
        once, both matched as sensor evidence is (P_s = BetP = ε); afterwards
        no sensor evidence raises the cell above :attr:`certified_max`. The
        cells count as observed. Call it at every pose the robot occupies
        (e.g. once per control step, after that step's sensor updates);
        repeats change nothing.

        Parameters
        ----------
        pose : array_like, shape (3,)
            The robot's ``(x, y, θ)``, world frame.
        footprint : array_like, shape (K, 2)
            Convex outline polygon in the robot's frame (see :func:`footprint_cells`).

        Returns
        -------
        int
            The number of cells fully covered (certified before or now).

        Raises
        ------
        ValueError
            A bad pose or footprint (every grid unchanged).
        """
        cells = footprint_cells(self.spec, pose, footprint)
        self._certify(cells)
        return int(cells.shape[0])

    def add_track(self, poses, footprint) -> int:
        """:meth:`add_footprint` at every pose of a driven track, ``(T, 3)`` ``(x, y, θ)`` rows.

        Only the given poses count: the motion between two of them is not
        interpolated (its path is unknown), so pass poses as dense as the
        control steps. The result equals calling :meth:`add_footprint` pose
        after pose. Returns the number of distinct cells covered; raises
        ``ValueError`` on a bad pose or footprint before any grid changes.
        """
        q = np.asarray(poses, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 3 or not np.all(np.isfinite(q)):
            raise ValueError("poses must be a (T, 3) array of finite (x, y, theta) rows, got "
                             f"shape {q.shape}")
        poly = _polygon(footprint)
        parts = [_covered(self.spec, p, poly) for p in q]
        cells = np.unique(np.concatenate(parts)) if parts else np.zeros(0, np.int64)
        self._certify(cells)
        return int(cells.shape[0])

    # ------------------------------------------------------------------ maps

    def bayes_fused(self, window=None) -> np.ndarray:
        """``(H, W)`` float32 fused P(occupied) by the Bayes rule ``fusion.bayes``.

        - "t_o": eqs. (4)–(5) with rule 1 (:func:`~fusion.bayes_fuse`) on the
          grids' probabilities.
        - "logodds", "weighted_logodds": :func:`~fusion.logodds_fuse` on the
          grids' log-odds (exact, no round trip through float32 P), weights
          ``fusion.weights``. The common part is the footprint's logit ε in
          the cells both grids certified free (counted once, not once per
          grid), and the evidence part is clipped to the grids' clamp
          [logit p_min, logit p_max], so the fused P stays within
          [p_min, p_max], and at most :attr:`certified_max` in certified cells.

        ``window=(rows, cols)`` (slices) computes only ``bayes_fused()[rows, cols]``,
        bit for bit the same values (every rule is cell by cell).
        """
        return self._bayes_rule(window)

    def _bayes_rule(self, window, ps=None, pf=None) -> np.ndarray:
        # ``ps``, ``pf``: the grids' P over the window, when the caller has them.
        if self.fusion.bayes == "t_o":
            ps = self.bayes_sonar.prob(window) if ps is None else ps
            pf = self.bayes_sift.prob(window) if pf is None else pf
            p = bayes_fuse(ps, pf, self.fusion.t_o)
        else:
            p = self._logodds_fused(window)
        return self._with_low_bayes(p, window)

    def _logodds_fused(self, window) -> np.ndarray:
        w = (slice(None), slice(None)) if window is None else check_window(window)
        s, v = self.bayes_sonar, self.bayes_sift
        # Both grids hold the footprint's evidence where the robot stood (the
        # mapper certifies all four grids together): it is one source, so it
        # is taken out of each grid's log-odds and added back once.
        both = s._certified[w] & v._certified[w]
        common = np.where(both, s.lo_footprint, 0.0)
        lo = logodds_fuse(s.log_odds[w], v.log_odds[w], weights=self.fusion.weights,
                          common=common, bounds=(s.lo_min, s.lo_max))
        return (1.0 / (1.0 + np.exp(-lo))).astype(np.float32)

    def ds_fused(self, window=None) -> tuple[np.ndarray, np.ndarray]:
        """``ds_sonar`` and ``ds_sift`` combined by the DS rule ``fusion.ds``: ``(masses, K)``.

        Masses ``(H, W, 3)`` and the conflict K ``(H, W)`` of the combination.
        "dempster": eqs. (11)–(12) corrected (docs/model.md), via
        :func:`~fusion.ds_combine` (Yager's rule where the two grids are in
        total conflict, K = 1). "discounted": each grid's masses discounted by
        its factor of ``fusion.alphas`` first (:func:`~fusion.discounted_combine`).
        ``window=(rows, cols)`` combines that crop only (same values).
        """
        if window is None:
            a, b = self.ds_sonar.masses, self.ds_sift.masses
        else:
            w = check_window(window)
            a, b = self.ds_sonar.masses[w], self.ds_sift.masses[w]
        if self.fusion.ds == "dempster":
            return self._with_low_ds(ds_combine(a, b), window)
        return self._with_low_ds(discounted_combine(a, b, self.fusion.alphas), window)

    def layer(self, name: str, window=None) -> np.ndarray:
        """One entry of :meth:`maps`, computed alone (``window=(rows, cols)``: that crop only).

        Equal, bit for bit, to ``maps()[name][rows, cols]`` without computing
        the other maps or the rest of the grid.

        Raises
        ------
        ValueError
            An unknown ``name`` or a window that is not a pair of slices.
        """
        if name == "bayes_sonar":
            return self.bayes_sonar.prob(window)
        if name == "bayes_sift":
            return self.bayes_sift.prob(window)
        if name == "bayes_fused":
            return self.bayes_fused(window)
        if name == "ds_sonar":
            return self.ds_sonar.pignistic(window)
        if name == "ds_sift":
            return self.ds_sift.pignistic(window)
        if name in ("ds_fused", "ds_m_o", "ds_m_e", "ds_m_oe", "ds_conflict"):
            return self._ds_layers(self.ds_fused(window))[name]
        raise ValueError(f"no map called {name!r}; choose one of {MAP_NAMES}")

    @staticmethod
    def _ds_layers(fused: tuple[np.ndarray, np.ndarray]) -> dict[str, np.ndarray]:
        m, k = fused
        return {"ds_fused": pignistic(m), "ds_m_o": m[..., 0].copy(), "ds_m_e": m[..., 1].copy(),
                "ds_m_oe": m[..., 2].copy(), "ds_conflict": k}

    def maps(self, window=None) -> dict[str, np.ndarray]:
        """Every map as ``(H, W)`` float32 (``window=(rows, cols)``: that crop of each).

        The fused maps follow the rules of ``fusion``. Keys
        (:data:`MAP_NAMES`): "bayes_sonar", "bayes_sift", "bayes_fused"
        (P(occupied)); "ds_sonar", "ds_sift", "ds_fused" (BetP(o) = m_o +
        m_oe/2, the paper's Fig. 9); "ds_m_o", "ds_m_e", "ds_m_oe" (masses of
        the fused DS map) and "ds_conflict" (the K of the sonar-vs-SIFT
        combination, in [0, 1]; the per-grid accumulated conflict layers are
        ``ds_sonar.conflict`` and ``ds_sift.conflict``).
        """
        ps, pf = self.bayes_sonar.prob(window), self.bayes_sift.prob(window)
        fused = self._bayes_rule(window, ps, pf)
        return {
            "bayes_sonar": ps,
            "bayes_sift": pf,
            "bayes_fused": fused,
            "ds_sonar": self.ds_sonar.pignistic(window),
            "ds_sift": self.ds_sift.pignistic(window),
            **self._ds_layers(self.ds_fused(window)),
        }

    def fused_window(self, method: str, rows: slice, cols: slice) -> np.ndarray:
        """Return the fused map of ``method`` over ``grid[rows, cols]``, float32 in [0, 1].

        ``method="bayes"``: ``bayes_fused`` (P(occupied)); ``"ds"``:
        ``ds_fused`` (BetP(o)). Equal, bit for bit, to
        ``maps()[method + "_fused"][rows, cols]``, at the cost of the window.
        """
        if method not in _METHODS:
            raise ValueError(f"method must be 'bayes' or 'ds', got {method!r}")
        return self.layer(_METHODS[method], (rows, cols))

    def planning_map(self, name: str, window=None) -> np.ndarray:
        """Return the map a planner gets for variant ``name`` (:func:`planning_map` of this mapper).

        Equal, bit for bit, to ``planning_map(name, self.maps())``, computing
        only the layers ``name`` needs (``window=(rows, cols)``: that crop).
        """
        if name not in _PLANNING_SOURCES:
            raise ValueError(f"no planning map called {name!r}; choose one of {PLANNING_MAPS}")
        if name in ("ds_m_o", "ds_m_e", "ds_m_oe"):
            layers = self._ds_layers(self.ds_fused(window))
            return _planning_from(name, layers.__getitem__)
        return _planning_from(name, lambda k: self.layer(k, window))

    # ------------------------------------------------------------------ coverage

    @property
    def certified(self) -> np.ndarray:
        """``(H, W)`` bool: cells certified free by the footprint (a copy)."""
        return self.bayes_sonar.certified

    def observed(self, sensors: str = "fused") -> np.ndarray:
        """``(H, W)`` bool: cells with evidence from "sonar", "sift", either ("fused") or the body.

        The footprint's cells count as observed in every grid, so they are in
        all of "sonar", "sift" and "fused"; "footprint" gives them alone.
        """
        if sensors == "sonar":
            return self.bayes_sonar.observed
        if sensors == "sift":
            return self.bayes_sift.observed
        if sensors == "fused":
            return self.bayes_sonar.observed | self.bayes_sift.observed
        if sensors == "footprint":
            return self.certified
        raise ValueError(f"sensors must be one of {_SENSORS}, got {sensors!r}")
