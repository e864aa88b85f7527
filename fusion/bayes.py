"""Bayesian occupancy grid in log-odds with OctoMap-style clamping.

Evidence (Φ_o, Φ_e) enters through P_s(o) = ½ + ½(Φ_o − Φ_e) (docs/model.md, "From
evidence to the grids"), the same mapping the Dempster-Shafer grid uses, so
the two methods differ only in how readings are combined. The checks both
grids share (evidence, cell indices, windows) and the bound on cells the
robot's body certified free (:func:`certified_bound`) live here too.
"""

from __future__ import annotations

import math

import numpy as np

from .numba_cache import cached_njit
from .raycast import P_HIT, P_MISS, ray_evidence
from .sonar import SonarModel, apply_scan
from .types import CellEvidence, GridSpec, SonarScan

__all__ = [
    "EVIDENCE_TOL",
    "FOOTPRINT_ERROR",
    "P_EPS",
    "P_MAX",
    "P_MIN",
    "BayesGrid",
    "EvidenceGrid",
    "certified_bound",
    "check_cells",
    "check_evidence",
    "check_sequence",
    "check_window",
    "flat_view",
    "logit",
]

#: Tolerance on Φ_o + Φ_e <= 1 and Φ in [0, 1] for CellEvidence (float32 rounding).
EVIDENCE_TOL = 1e-6
#: P_s is kept inside [P_EPS, 1 - P_EPS] before its logit, so evidence of
#: exactly 1 (possible from hand-made CellEvidence) saturates instead of
#: producing an infinite log-odds.
P_EPS = 1e-6
#: OctoMap's clamping bounds on P(occupied), the grids' defaults.
P_MIN = 0.12
P_MAX = 0.97
#: Default probability that the robot's footprint wrongly certifies a cell free
#: (a pose error of more than the cell's margin, or an obstacle placed there
#: after the robot left); see :func:`certified_bound`.
FOOTPRINT_ERROR = 1e-3


def logit(p: float) -> float:
    """Return log(p / (1 − p)) for 0 < p < 1."""
    return math.log(p / (1.0 - p))


def certified_bound(footprint_error: float = FOOTPRINT_ERROR, p_max: float = P_MAX) -> float:
    """Highest P(occupied) a cell certified free by the robot's footprint can reach.

    The footprint is a second, independent source next to the sensors: it
    says "empty" and is wrong with probability ε (``footprint_error``). The
    sensors' accumulated belief is bounded by the grid's clamp, P ≤ p_max, so
    by Bayes' rule a certified cell has
    P ≤ p_max·ε / (p_max·ε + (1 − p_max)(1 − ε)) = σ(logit p_max + logit ε),
    which is below ½ exactly when ε < 1 − p_max: then no amount of sonar or
    stereo evidence makes it look occupied.

    Raises
    ------
    ValueError
        Unless ½ < p_max < 1 and 0 < ε < 1 − p_max.
    """
    p = float(p_max)
    e = float(footprint_error)
    if not 0.5 < p < 1.0:
        raise ValueError(f"p_max must be in (0.5, 1), got {p_max!r}")
    if not 0.0 < e < 1.0 - p:
        raise ValueError(
            f"footprint_error must be in (0, 1 - p_max) = (0, {1.0 - p:g}), got {footprint_error!r}"
            ": a larger error lets clamped sensor evidence re-block a certified cell"
        )
    return 1.0 / (1.0 + math.exp(-(logit(p) + logit(e))))


def check_evidence(ev: CellEvidence, spec: GridSpec) -> None:
    """Raise ``ValueError`` unless ``ev`` fits ``spec``: indices on the grid and unique, Φ valid.

    Φ_o, Φ_e must be finite, in [0, 1] and Φ_o + Φ_e ≤ 1 (tolerance
    ``EVIDENCE_TOL``).
    """
    if not isinstance(ev, CellEvidence):
        raise ValueError(f"expected CellEvidence, got {type(ev).__name__}")
    n = spec.shape[0] * spec.shape[1]
    if len(ev) == 0:
        return
    if ev.index.min() < 0 or ev.index.max() >= n:
        raise ValueError(f"CellEvidence index outside the grid of {n} cells")
    if np.unique(ev.index).shape[0] != ev.index.shape[0]:
        raise ValueError("CellEvidence indices must be unique (one entry per cell)")
    po, pe = ev.phi_o, ev.phi_e
    ok = (po >= 0) & (pe >= 0) & (po + pe <= 1.0 + EVIDENCE_TOL)  # NaN fails every test
    if not np.all(ok):
        i = int(np.flatnonzero(~ok)[0])
        raise ValueError(
            f"CellEvidence entry {i} has phi_o={po[i]}, phi_e={pe[i]}: need both in [0, 1] "
            "with phi_o + phi_e <= 1"
        )


def check_cells(index, spec: GridSpec, what: str = "cell index") -> np.ndarray:
    """Return ``index`` as a 1-D int64 array of flat cell indices on ``spec``, or raise.

    Raises
    ------
    ValueError
        If ``index`` is not a 1-D array of integers, or one is off the grid.
    """
    a = np.asarray(index)
    if a.size == 0:
        return np.zeros(0, np.int64)
    if a.ndim != 1 or a.dtype.kind not in "iu":
        raise ValueError(f"{what} must be a 1-D array of integers, got {a.dtype} of shape "
                         f"{a.shape}")
    n = spec.shape[0] * spec.shape[1]
    bad = (a < 0) | (a >= n)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{what} {int(a[k])} (entry {k}) is outside the grid of {n} cells")
    return np.ascontiguousarray(a, dtype=np.int64)


@cached_njit
def _first_invalid(index, phi_o, phi_e, n, tol):
    """Position of the first entry off the grid or with invalid Φ, or −1."""
    for k in range(index.shape[0]):
        q = index[k]
        if q < 0 or q >= n:
            return k
        po = phi_o[k]
        pe = phi_e[k]
        if not (po >= 0.0 and pe >= 0.0 and po + pe <= 1.0 + tol):  # NaN fails
            return k
    return -1


def check_sequence(index, phi_o, phi_e,
                   spec: GridSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate an evidence sequence for ``update_sequence``; return it as contiguous arrays.

    Unlike :class:`~fusion.CellEvidence` a cell may appear several times
    (e.g. once per beam of a scan). Returns ``(index int64, phi_o float32,
    phi_e float32)``.

    Raises
    ------
    ValueError
        Arrays not 1-D of one length, indices not integers or off the grid,
        Φ outside [0, 1], NaN, or Φ_o + Φ_e > 1 + ``EVIDENCE_TOL``; the
        message names the first bad entry.
    """
    idx = np.asarray(index)
    po = np.asarray(phi_o)
    pe = np.asarray(phi_e)
    if not (idx.ndim == po.ndim == pe.ndim == 1 and idx.shape == po.shape == pe.shape):
        raise ValueError(f"evidence sequence: index, phi_o, phi_e must be 1-D of one length, "
                         f"got shapes {idx.shape}, {po.shape}, {pe.shape}")
    if idx.size and idx.dtype.kind not in "iu":
        raise ValueError(f"evidence sequence: index must be integers, got {idx.dtype}")
    idx = np.ascontiguousarray(idx, dtype=np.int64)
    po = np.ascontiguousarray(po, dtype=np.float32)
    pe = np.ascontiguousarray(pe, dtype=np.float32)
    n = spec.shape[0] * spec.shape[1]
    k = _first_invalid(idx, po, pe, n, EVIDENCE_TOL)
    if k >= 0:
        if not 0 <= idx[k] < n:
            raise ValueError(f"evidence entry {k}: index {int(idx[k])} is outside the grid of "
                             f"{n} cells")
        raise ValueError(f"evidence entry {k} has phi_o={po[k]}, phi_e={pe[k]}: need both in "
                         "[0, 1] with phi_o + phi_e <= 1")
    return idx, po, pe


def check_window(window) -> tuple[slice, slice]:
    """Return ``window`` as ``(rows, cols)`` slices, or raise ``ValueError``.

    A window selects ``grid[rows, cols]`` with numpy's slicing rules, so a map
    computed on it equals the whole map sliced the same way.
    """
    if (not isinstance(window, (tuple, list)) or len(window) != 2
            or not all(isinstance(s, slice) for s in window)):
        raise ValueError(f"window must be a pair of slices (rows, cols), got {window!r}")
    return window[0], window[1]


def flat_view(a: np.ndarray, name: str) -> np.ndarray:
    """Return ``a`` as a 1-D view of the same memory (the kernels index cells by flat index).

    Raises ``ValueError`` if ``a`` is not C-contiguous, e.g. because a grid's
    state attribute was rebound to a view: a copy would lose the update.
    """
    if not (isinstance(a, np.ndarray) and a.flags.c_contiguous and a.flags.writeable):
        raise ValueError(f"{name} must stay a writeable C-contiguous array (assign into it "
                         "in place, e.g. grid.log_odds[...] = values)")
    return a.reshape(-1)


@cached_njit
def _bayes_sequence_kernel(lo, obs, cert, index, phi_o, phi_e, lo_min, lo_max, shift):
    """Log-odds update l += logit(P_s) − l0, l0 = 0, clamped, for each entry in turn.

    P_s = ½ + ½(Φ_o − Φ_e) (docs/model.md, "Bayes grid and fusion"), kept in
    [P_EPS, 1 − P_EPS] so that Φ = 1 saturates instead of giving ±inf. A
    certified cell's clamp interval is shifted by ``shift`` = logit(footprint
    error). ``lo``, ``obs`` and ``cert`` are flat views, ``index`` flat cell
    indices. The cell update is written out in the loop so that it is
    compiled inline whatever numba's inlining heuristics decide.
    """
    for k in range(index.shape[0]):
        q = index[k]
        # logit(½ + ½x) = log((1 + x)/(1 − x)), x = Φ_o − Φ_e; float32 log is
        # accurate enough for a float32 grid and about twice as fast as double.
        x = min(max(float(phi_o[k]) - float(phi_e[k]), 2.0 * P_EPS - 1.0), 1.0 - 2.0 * P_EPS)
        inc = math.log(np.float32((1.0 + x) / (1.0 - x)))
        s = shift if cert[q] else 0.0
        v = lo[q] + inc
        lo[q] = min(max(v, lo_min + s), lo_max + s)
        obs[q] = True


@cached_njit
def _bayes_certify_kernel(lo, obs, cert, index, lo_min, lo_max, shift):
    """Add the footprint's log-odds ``shift`` once per cell; return the cells newly certified."""
    n_new = 0
    for k in range(index.shape[0]):
        q = index[k]
        if not cert[q]:
            v = lo[q] + shift
            lo[q] = min(max(v, lo_min + shift), lo_max + shift)
            cert[q] = True
            n_new += 1
        obs[q] = True
    return n_new


class EvidenceGrid:
    """What the Bayes and Dempster-Shafer grids share: their bookkeeping and sparse updates.

    A subclass keeps ``spec``, the ``_observed`` and ``_certified`` layers and
    implements ``update_sequence(index, phi_o, phi_e)``.
    """

    spec: GridSpec
    _observed: np.ndarray
    _certified: np.ndarray

    @property
    def observed(self) -> np.ndarray:
        """``(H, W)`` bool: cells that received any evidence, footprint included (a copy)."""
        return self._observed.copy()

    @property
    def certified(self) -> np.ndarray:
        """``(H, W)`` bool: cells certified free by :meth:`certify_free` (a copy)."""
        return self._certified.copy()

    def update_cells(self, ev: CellEvidence) -> None:
        """Apply sparse evidence (e.g. a stereo frame's), validated first by :func:`check_evidence`.

        Raises ``ValueError`` (grid unchanged) on indices off the grid or
        repeated, or Φ outside [0, 1], NaN, or Φ_o + Φ_e > 1 + ``EVIDENCE_TOL``.
        """
        check_evidence(ev, self.spec)
        if len(ev):
            self.update_sequence(ev.index, ev.phi_o, ev.phi_e)

    def insert_rays(self, origins, endpoints, *, max_range=None, p_hit: float = P_HIT,
                    p_miss: float = P_MISS) -> int:
        """Insert a point cloud's rays, as OctoMap's ``insertPointCloud`` does (in 2-D).

        Each ray walks the exact traversal of :mod:`fusion.raycast` from its
        origin to its endpoint: the endpoint's cell gets occupied evidence,
        the cells before it on the walk (the origin's cell included) free
        evidence. Within one call a cell that is any ray's endpoint is not
        freed by another ray (occupied wins) and every cell is updated at most
        once, however many rays cross it. Hits enter as Φ_o = 2·p_hit − 1,
        misses as Φ_e = 1 − 2·p_miss (:func:`~fusion.raycast.ray_evidence`),
        through this grid's :meth:`update_sequence`: a Bayes cell's log-odds
        moves by logit(p_hit) or logit(p_miss), then is clamped; one update
        of a vacuous DS cell gives BetP = p_hit or p_miss. Every updated
        cell counts as observed. Rays are in the plane: z is ignored.

        Parameters
        ----------
        origins : (2,), (3,), (N, 2) or (N, 3) array_like
            The sensor origin, or one origin per ray (x, y[, z]), metres.
        endpoints : (N, 2) or (N, 3) array_like
            The measured points.
        max_range : float or (N,) array_like, optional
            A ray longer (in x, y) than this is cut at ``max_range``: it
            frees the cells before the cut point's cell and marks nothing
            occupied (OctoMap's rule). ``None``: no limit.
        p_hit, p_miss : float
            P(occupied) of a hit and of a pass, 0 < p_miss < ½ < p_hit < 1
            (OctoMap's defaults 0.7 and 0.4).

        Returns
        -------
        int
            The number of cells updated (occupied plus free).

        Raises
        ------
        ValueError
            (grid unchanged) Arrays not (N, 2)/(N, 3), coordinates not
            finite, ``max_range`` not finite and > 0, or probabilities out of
            range.
        """
        ev = ray_evidence(self.spec, origins, endpoints, max_range=max_range, p_hit=p_hit,
                          p_miss=p_miss)
        # The cells are unique by construction: update_sequence applies them
        # without update_cells' sort-based uniqueness check.
        return self.update_sequence(ev.index, ev.phi_o, ev.phi_e)

    def update_sequence(self, index, phi_o, phi_e) -> int:  # pragma: no cover - abstract
        """Apply evidence entries in order (each grid implements its rule)."""
        raise NotImplementedError

    def certify_free(self, index) -> int:  # pragma: no cover - abstract
        """Certify cells free because the robot's footprint covered them, once per cell.

        The footprint is a second source, wrong with probability ε
        (``footprint_error``), that reports "empty"; each grid applies it with
        its own rule (its class docstring), and a certified cell's P(occupied)
        (BetP for Dempster-Shafer) stays at most ``certified_max`` < ½ whatever
        later sensor evidence says. Repeated coverage adds nothing.

        Parameters
        ----------
        index : array_like of int
            Flat C-order cell indices; repeats allowed. The cells count as
            observed.

        Returns
        -------
        int
            The number of cells certified now that were not before.

        Raises
        ------
        ValueError
            If an index is not an integer or is off the grid (grid unchanged).
        """
        raise NotImplementedError


class BayesGrid(EvidenceGrid):
    """Occupancy grid of log-odds, float32, starting at P = ½ (l = 0).

    Each evidence updates l ← clamp(l + logit(P_s) − l0) with l0 = 0 and
    P_s = ½ + ½(Φ_o − Φ_e) (docs/model.md, "Bayes grid and fusion": sequential
    update of one sensor's grid), clamped to [logit p_min, logit p_max]. P_s is
    kept in [1e-6, 1 − 1e-6] before the logit so Φ = 1 saturates rather than
    giving an infinite log-odds. Cells with Φ_o = Φ_e = 0 are untouched.

    **Certified free cells** (:meth:`certify_free`, the robot's footprint):
    the footprint is a second source, wrong with probability ε
    (``footprint_error``), that reports "empty". It enters through the same
    mapping as sensor evidence, Φ_o = 0 and P_s = ε (Φ_e = 1 − 2ε), once per
    cell: l ← l + logit ε. Its log-odds stays added to the sensors' clamped
    log-odds: from then on the cell's clamp interval is
    [logit p_min + logit ε, logit p_max + logit ε], so the cell's P never
    exceeds :attr:`certified_max` = :func:`certified_bound` (ε, p_max) < ½,
    whatever the later sensor evidence. Repeated coverage adds nothing (the
    same body, the same error).

    Parameters
    ----------
    spec : GridSpec
        Grid geometry.
    p_min, p_max : float
        Clamping bounds on P(o) (OctoMap's defaults 0.12 and 0.97, i.e.
        log-odds in about [−2, 3.5]); need 0 < p_min < ½ < p_max < 1.
    footprint_error : float
        ε of the footprint, 0 < ε < 1 − p_max (default 1e-3).

    Attributes
    ----------
    log_odds : (H, W) float32
        The state; updated in place.
    lo_min, lo_max : float
        logit p_min, logit p_max.
    lo_footprint : float
        logit ε, the footprint's log-odds (negative).
    certified_max : float
        The highest P(o) of a certified cell.
    """

    def __init__(self, spec: GridSpec, *, p_min: float = P_MIN, p_max: float = P_MAX,
                 footprint_error: float = FOOTPRINT_ERROR) -> None:
        if not isinstance(spec, GridSpec):
            raise ValueError(f"BayesGrid needs a GridSpec, got {type(spec).__name__}")
        if not (0.0 < p_min < 0.5 < p_max < 1.0):
            raise ValueError(f"BayesGrid needs 0 < p_min < 0.5 < p_max < 1, got {p_min}, {p_max}")
        self.spec = spec
        self.p_min = float(p_min)
        self.p_max = float(p_max)
        self.lo_min = logit(self.p_min)
        self.lo_max = logit(self.p_max)
        self.certified_max = certified_bound(footprint_error, self.p_max)
        self.footprint_error = float(footprint_error)
        self.lo_footprint = logit(self.footprint_error)
        self.log_odds = np.zeros(spec.shape, np.float32)
        self._observed = np.zeros(spec.shape, np.bool_)
        self._certified = np.zeros(spec.shape, np.bool_)

    def update_sequence(self, index, phi_o, phi_e) -> int:
        """Apply evidence entries one after another; a cell may appear several times.

        Entry k updates cell ``index[k]`` (flat, C order) with
        ``(phi_o[k], phi_e[k])`` rounded to float32, in order, as
        :func:`~fusion.sonar.scan_evidence` produces for a scan. The whole
        sequence is validated (:func:`check_sequence`) before the grid
        changes. Returns the number of entries applied.
        """
        idx, po, pe = check_sequence(index, phi_o, phi_e, self.spec)
        _bayes_sequence_kernel(flat_view(self.log_odds, "log_odds"), self._observed.reshape(-1),
                               self._certified.reshape(-1), idx, po, pe, self.lo_min,
                               self.lo_max, self.lo_footprint)
        return int(idx.shape[0])

    def update_scan(self, scan: SonarScan, model: SonarModel | None = None) -> int:
        """Apply a sonar scan beam by beam (evidence from :func:`~fusion.sonar.scan_evidence`).

        The beam geometry comes from the scan, the inverse-model settings from
        ``model`` (``None``: ``SonarModel()``). Raises ``ValueError`` (grid
        unchanged) on a NaN, infinite or negative echo range. Returns the
        number of cell evidences applied.
        """
        return apply_scan(scan, model, self.spec, bayes=self)

    def certify_free(self, index) -> int:
        """Certify cells free by the log-odds rule l ← l + logit ε.

        The contract is :meth:`EvidenceGrid.certify_free`'s. From then on the
        cell's clamp interval is shifted by logit ε (class docstring).
        """
        idx = check_cells(index, self.spec)
        return int(_bayes_certify_kernel(flat_view(self.log_odds, "log_odds"),
                                         self._observed.reshape(-1), self._certified.reshape(-1),
                                         idx, self.lo_min, self.lo_max, self.lo_footprint))

    def prob(self, window=None) -> np.ndarray:
        """``(H, W)`` float32 P(occupied) = 1 / (1 + e^(−l)).

        ``window=(rows, cols)`` (slices) computes ``prob()[rows, cols]`` only,
        bit for bit the same values.
        """
        lo = self.log_odds if window is None else np.ascontiguousarray(
            self.log_odds[check_window(window)])
        return (1.0 / (1.0 + np.exp(-lo))).astype(np.float32)
