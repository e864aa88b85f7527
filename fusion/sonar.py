"""Sonar inverse sensor model: occupied and empty evidence over one beam's footprint.

Implements eqs. (1)–(3), corrected as in docs/model.md (Elfes free-space fall-off, κ(r) =
min(1, r_ref/r) instead of 1/r, angular weight A_n), and the scan update
that feeds a Bayes and a Dempster-Shafer grid from the same evidence, computed
once (:func:`scan_evidence`, :func:`apply_scan`); each grid applies it with its
own update. Work per beam is over the beam's bounding box clipped to the grid
(never wrapped), so its cost grows with the beam's area, not with the grid.

The beam geometry (aperture Ψ, blind zone μ, R_max) is the sonar's and comes
with its readings (:class:`~fusion.SonarScan`, or keyword arguments for one
reading); :class:`SonarModel` holds only how a reading becomes evidence.

The hot loops are numba kernels compiled with ``cache=True``; see
:func:`fusion.numba_cache.cached_njit` for what happens on a read-only install
(``fusion.sonar.cached_njit`` is the same function).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from .numba_cache import cached_njit
from .types import CellEvidence, GridSpec, SonarScan, check_sonar_geometry

__all__ = [
    "BeamEvidence",
    "SonarModel",
    "apply_scan",
    "beam_bbox",
    "bin_scan",
    "cached_njit",
    "scan_evidence",
    "sonar_evidence",
    "sonar_evidence_dense",
]

#: The inverse models a :class:`SonarModel` can use.
INVERSE_MODELS = ("paper", "calibrated")

#: Cells closer than this to the transducer (metres) are untouched: the bearing
#: of a cell centre on top of the sensor is undefined (the δ = 0 case).
DELTA_MIN = 1e-9


class _BeamParams(NamedTuple):
    """Scalars the kernels take, in the order of their arguments.

    Built by :meth:`SonarModel._params`: the beam geometry (``half``, ``mu``,
    ``rmax``) from the reading's sonar, the rest from the model. Every entry
    kernel takes all of them, so a Python caller passes ``*params`` and a new
    model setting is one more field here and one more kernel argument.
    """

    half: float  # Ψ/2, radians
    eps: float  # effective ε on the grid (SonarModel.epsilon_for)
    mu: float  # blind zone μ
    rmax: float  # R_max
    m_max: float
    r_ref: float
    free_mode: int  # 1: a no-echo reading clears to R_max ("free"); 0: skipped
    w_ne: float  # no_echo_weight


@dataclass(frozen=True)
class SonarModel:
    """Settings of the sonar inverse model (eqs. (1)–(3), corrected; docs/model.md).

    Only how readings become evidence: the sonar's own geometry (aperture
    Ψ, blind zone μ, maximum range R_max) is the hardware's, carried by each
    :class:`~fusion.SonarScan` (and passed to :func:`sonar_evidence` for a
    single reading), so one model maps any sonar.

    Parameters
    ----------
    epsilon : float
        Range tolerance ε, metres (> 0): the occupied band is [r − ε, r + ε].
        On a grid coarser than ε the band is widened to one cell
        (ε_eff = max(ε, resolution)), else it could fall between cell centres.
    m_max : float
        Cap on evidence, in (0, 1): Φ_o, Φ_e are clipped to [0, m_max], which
        keeps Dempster's rule away from total conflict.
    r_ref : float
        Reference range of κ(r) = min(1, r_ref / r), metres (> 0).
    no_echo : {"skip", "free"}, default "skip"
        What a no-echo reading does: "skip" ignores it, as nav2's range layer
        does by default (``clear_on_max_reading: false``): a lost echo (a
        specular wall, a surface beyond range) says nothing reliable, and
        clearing its whole cone erases the walls it missed. "free" is a
        free-space-only update out to R_max scaled by ``no_echo_weight``.
    no_echo_weight : float
        Scale of the free evidence of a no-echo reading, in (0, 1].
    inverse : {"paper", "calibrated"}, default "paper"
        Which inverse model turns a reading into evidence: the paper's
        eqs. (1)–(3) (corrected) with ``epsilon``, ``r_ref`` and
        ``no_echo_weight``; or a measured table of P(occupied | range,
        bearing, offset) (:mod:`fusion.calibration`), which ignores those
        three (``m_max`` caps both; ``no_echo`` still decides whether no-echo
        readings are used, through the table's own no-echo bin).
    calibration : SonarCalibration or dict, optional
        The table of ``inverse="calibrated"``; default the one shipped with
        the package (:func:`fusion.calibration.default_sonar_calibration`).
    """

    epsilon: float = 0.1
    m_max: float = 0.98
    r_ref: float = 1.0
    no_echo: str = "skip"
    no_echo_weight: float = 0.5
    inverse: str = "paper"
    calibration: Any = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.inverse not in INVERSE_MODELS:
            raise ValueError(f"SonarModel.inverse must be one of {', '.join(INVERSE_MODELS)}, "
                             f"got {self.inverse!r}")
        if self.calibration is not None:
            from .calibration import SonarCalibration, model_table

            object.__setattr__(self, "calibration", model_table(
                self.calibration, SonarCalibration, "SonarModel", self.inverse))
        for name in ("epsilon", "m_max", "r_ref", "no_echo_weight"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(
                value
            ):
                raise ValueError(f"SonarModel.{name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not self.epsilon > 0.0:
            raise ValueError(f"SonarModel.epsilon must be > 0, got {self.epsilon}")
        if not 0.0 < self.m_max < 1.0:
            raise ValueError(f"SonarModel.m_max must be in (0, 1), got {self.m_max}")
        if not self.r_ref > 0.0:
            raise ValueError(f"SonarModel.r_ref must be > 0, got {self.r_ref}")
        if self.no_echo not in ("free", "skip"):
            raise ValueError(f"SonarModel.no_echo must be 'free' or 'skip', got {self.no_echo!r}")
        if not 0.0 < self.no_echo_weight <= 1.0:
            raise ValueError(
                f"SonarModel.no_echo_weight must be in (0, 1], got {self.no_echo_weight}"
            )

    def epsilon_for(self, spec: GridSpec) -> float:
        """Return the effective ε on ``spec``: at least one cell (docs/model.md)."""
        return max(self.epsilon, spec.resolution)

    def table(self):
        """Return the :class:`~fusion.calibration.SonarCalibration` in use (None for "paper")."""
        if self.inverse != "calibrated":
            return None
        if self.calibration is not None:
            return self.calibration
        from .calibration import default_sonar_calibration

        return default_sonar_calibration()

    def to_dict(self) -> dict:
        """JSON-able settings; a custom table is included whole, the shipped one by name."""
        out = {k: getattr(self, k) for k in ("epsilon", "m_max", "r_ref", "no_echo",
                                              "no_echo_weight", "inverse")}
        if self.calibration is not None:
            out["calibration"] = self.calibration.to_dict()
        return out

    def _table_arrays(self, aperture: float, min_range: float, max_range: float):
        """``(bins, Φ_o, Φ_e)`` of the table, checked against the sonar's geometry."""
        cal = self.table()
        for name, have, want in (("aperture", aperture, cal.aperture),
                                 ("min_range", min_range, cal.min_range),
                                 ("max_range", max_range, cal.max_range)):
            if not math.isclose(have, want, rel_tol=1e-6, abs_tol=1e-9):
                raise ValueError(
                    f"the sonar's {name} is {have:g} but the calibration table was measured "
                    f"with {want:g}: measure one for this sonar (sonarsift calibrate) or use "
                    "SonarModel(inverse='paper')")
        cached = getattr(self, "_tables", None)
        if cached is None or cached[0] is not cal:
            phi_o, phi_e = cal.evidence(self.m_max)
            cached = (cal, cal.bins, np.ascontiguousarray(phi_o, np.float32),
                      np.ascontiguousarray(phi_e, np.float32))
            object.__setattr__(self, "_tables", cached)
        return cached[1:]

    def _params(self, spec: GridSpec, aperture: float, min_range: float,
                max_range: float) -> _BeamParams:
        """Kernel parameters of this model on ``spec`` for a sonar of the given geometry.

        The geometry is taken as checked (a ``SonarScan``'s, or
        :func:`~fusion.types.check_sonar_geometry`'s output).
        """
        return _BeamParams(
            half=0.5 * aperture,
            eps=self.epsilon_for(spec),
            mu=min_range,
            rmax=max_range,
            m_max=self.m_max,
            r_ref=self.r_ref,
            free_mode=1 if self.no_echo == "free" else 0,
            w_ne=self.no_echo_weight,
        )


@dataclass(frozen=True, eq=False)
class BeamEvidence:
    """Evidence of one beam over a window of the grid.

    Parameters
    ----------
    row0, col0 : int
        Grid cell of the window's ``[0, 0]`` element.
    phi_o, phi_e : (h, w) float32
        Occupied and empty evidence Φ_o, Φ_e; 0 where the cell is untouched.
        An empty window (``h == 0`` or ``w == 0``) means the reading was
        skipped or the beam misses the grid.
    """

    row0: int
    col0: int
    phi_o: np.ndarray
    phi_e: np.ndarray

    @property
    def window(self) -> tuple[slice, slice]:
        """Slices selecting the window in a full ``(H, W)`` grid."""
        h, w = self.phi_o.shape
        return slice(self.row0, self.row0 + h), slice(self.col0, self.col0 + w)

    @property
    def touched(self) -> np.ndarray:
        """``(h, w)`` bool: cells that get any evidence."""
        return (self.phi_o > 0) | (self.phi_e > 0)

    def to_cells(self, spec: GridSpec) -> CellEvidence:
        """Return the touched cells as :class:`CellEvidence` (flat C-order indices)."""
        rr, cc = np.nonzero(self.touched)
        idx = np.ravel_multi_index((rr + self.row0, cc + self.col0), spec.shape).astype(np.int64)
        return CellEvidence(idx, self.phi_o[rr, cc], self.phi_e[rr, cc])

    def dense(self, spec: GridSpec) -> tuple[np.ndarray, np.ndarray]:
        """Full-grid ``(phi_o, phi_e)`` float32 arrays, zero outside the window."""
        po = np.zeros(spec.shape, np.float32)
        pe = np.zeros(spec.shape, np.float32)
        po[self.window] = self.phi_o
        pe[self.window] = self.phi_e
        return po, pe


# --------------------------------------------------------------------------- kernels


@cached_njit
def beam_bbox(xs, ys, th, r_far, half, ox, oy, res, rows, cols):
    """Cell window ``(r0, r1, c0, c1)`` (inclusive) covering the sector, clipped to the grid.

    The sector's bounding box is spanned by the apex, the two edge end points
    and the arc's extreme points at the axis directions inside the aperture.
    One cell of margin on each side guards against rounding; the kernels test
    every cell exactly, so the margin only costs a few cells. Returns
    ``r0 > r1`` when the beam misses the grid.
    """
    xmin = xs
    xmax = xs
    ymin = ys
    ymax = ys
    # Candidates: the two edge end points (k = 0, 1), then the arc's points at
    # the axis directions 0, 90, 180, 270 degrees if inside the aperture.
    for k in range(6):
        if k < 2:
            a = th - half if k == 0 else th + half
        else:
            a = 0.5 * math.pi * (k - 2)
            if abs((a - th + math.pi) % (2.0 * math.pi) - math.pi) > half:
                continue
        px = xs + r_far * math.cos(a)
        py = ys + r_far * math.sin(a)
        xmin = min(xmin, px)
        xmax = max(xmax, px)
        ymin = min(ymin, py)
        ymax = max(ymax, py)
    # Clip in floating point first: a pose far off the grid must not overflow int.
    c0 = max(math.floor((xmin - ox) / res - 0.5), 0.0)
    c1 = min(math.ceil((xmax - ox) / res - 0.5), cols - 1.0)
    r0 = max(math.floor((ymin - oy) / res - 0.5), 0.0)
    r1 = min(math.ceil((ymax - oy) / res - 0.5), rows - 1.0)
    if c0 > c1 or r0 > r1:
        return 0, -1, 0, -1
    return int(r0), int(r1), int(c0), int(c1)


@cached_njit
def _beam_setup(r, echo, eps, mu, rmax, r_ref, free_mode, w_ne):
    """Per-beam constants: ``(use, has_band, r_far, free_end, kappa, w_free)``.

    Edge cases (docs/model.md): r < μ → invalid, skipped; no echo or r ≥ R_max → no
    occupied band, free-only update to R_max with weight ``w_ne`` (or skip);
    r − ε ≤ μ → no free region (free_end ≤ μ disables it, no division).
    """
    if echo and r < rmax:
        if r < mu:
            return False, False, 0.0, 0.0, 0.0, 0.0
        # r >= mu >= 0 here; r == 0 only when mu == 0, where kappa is capped at 1.
        kappa = 1.0 if r <= r_ref else r_ref / r
        return True, True, r + eps, r - eps, kappa, 1.0
    if free_mode == 0:
        return False, False, 0.0, 0.0, 0.0, 0.0
    return True, False, rmax, rmax, 0.0, w_ne


#: Up to this tan(Ψ/2) the bearing uses an odd Taylor series of atan (13th
#: order, error < 2e-9 rad at the bound) instead of libm's atan2, which is
#: the costliest call per cell; wider beams fall back to atan2.
ATAN_SERIES_MAX = 0.25


@cached_njit
def _atan_ratio(y, x, tan_half):
    """atan2(y, x) for x > 0 and |y/x| <= tan_half."""
    if tan_half > ATAN_SERIES_MAX:
        return math.atan2(y, x)
    t = y / x
    t2 = t * t
    return t * (1.0 + t2 * (-1.0 / 3.0 + t2 * (1.0 / 5.0 + t2 * (-1.0 / 7.0 + t2 * (
        1.0 / 9.0 + t2 * (-1.0 / 11.0 + t2 * (1.0 / 13.0)))))))


@cached_njit
def _row_span(dy, c, s, tan_half, r_far):
    """Interval ``(lo, hi)`` of dx where a row at offset dy meets the sector (lo > hi: none).

    The sector (half-angle < 90°) is convex: the disk of radius r_far and the
    two half-planes through the apex bounding the cone, each linear in dx.
    """
    w2 = r_far * r_far - dy * dy
    if w2 < 0.0:
        return 1.0, -1.0
    w = math.sqrt(w2)
    lo = -w
    hi = w
    a1 = s + tan_half * c  # cross <= t * along  <=>  a1 * dx >= b1
    b1 = dy * (c - tan_half * s)
    a2 = s - tan_half * c  # -cross <= t * along  <=>  a2 * dx <= b2
    b2 = dy * (c + tan_half * s)
    if a1 > 0.0:
        lo = max(lo, b1 / a1)
    elif a1 < 0.0:
        hi = min(hi, b1 / a1)
    elif b1 > 0.0:
        return 1.0, -1.0
    if a2 > 0.0:
        hi = min(hi, b2 / a2)
    elif a2 < 0.0:
        lo = max(lo, b2 / a2)
    elif b2 < 0.0:
        return 1.0, -1.0
    return lo, hi


@cached_njit
def _cell_phi(dx, dy, c, s, r, has_band, r_far, free_end, kappa, w_free, half, tan_half,
              eps, mu, m_max):
    """Φ_o, Φ_e of one cell centre at offset (dx, dy) from the transducer (eqs. (1)–(3))."""
    d2 = dx * dx + dy * dy
    if d2 > r_far * r_far or d2 < mu * mu or d2 < DELTA_MIN * DELTA_MIN:
        return 0.0, 0.0
    along = dx * c + dy * s
    if along <= 0.0:
        return 0.0, 0.0
    cross = dy * c - dx * s
    # Cheap pre-test with a margin, the exact test is on φ below.
    if abs(cross) > along * tan_half * 1.000001 + 1e-12:
        return 0.0, 0.0
    phi = _atan_ratio(cross, along, tan_half)
    if abs(phi) > half:
        return 0.0, 0.0
    q = phi / half
    an = 1.0 - q * q  # eq. (3): A_n = 1 - (2φ/Ψ)^2
    delta = math.sqrt(d2)
    if has_band and abs(delta - r) <= eps:
        u = (delta - r) / eps
        po = kappa * (1.0 - u * u) * an  # eq. (2) corrected: κ(r)(1 - ((δ-r)/ε)^2)
        return min(max(po, 0.0), m_max), 0.0
    if delta <= free_end and free_end > mu:
        v = (delta - mu) / (free_end - mu)
        pe = w_free * (1.0 - v * v) * an  # eq. (1) corrected: 1 - ((δ-μ)/(r-ε-μ))^2
        return 0.0, min(max(pe, 0.0), m_max)
    return 0.0, 0.0


@cached_njit
def _beam_kernel(xs, ys, th, r, echo, half, eps, mu, rmax, m_max, r_ref, free_mode, w_ne,
                 ox, oy, res, r0, c0, out_o, out_e):
    """Fill one beam's window with Φ_o, Φ_e (used by :func:`sonar_evidence`)."""
    use, has_band, r_far, free_end, kappa, w_free = _beam_setup(
        r, echo, eps, mu, rmax, r_ref, free_mode, w_ne
    )
    if not use:
        return
    c = math.cos(th)
    s = math.sin(th)
    tan_half = math.tan(half)
    h, w = out_o.shape
    for a in range(h):
        dy = oy + (r0 + a + 0.5) * res - ys
        for b in range(w):
            dx = ox + (c0 + b + 0.5) * res - xs
            po, pe = _cell_phi(dx, dy, c, s, r, has_band, r_far, free_end, kappa, w_free,
                               half, tan_half, eps, mu, m_max)
            out_o[a, b] = po
            out_e[a, b] = pe


@cached_njit
def _row_cols(i, xs, ys, c, s, tan_half, r_far, ox, oy, res, bc0, bc1):
    """Candidate columns ``(j0, j1)`` (inclusive; j0 > j1: none) where row i meets a sector.

    One cell of margin each side of the analytic span: the exact per-cell
    test in :func:`_cell_phi` decides.
    """
    dy = oy + (i + 0.5) * res - ys
    lo_dx, hi_dx = _row_span(dy, c, s, tan_half, r_far)
    if lo_dx > hi_dx:
        return 1, 0
    j0 = max(math.floor((xs + lo_dx - ox) / res - 0.5) - 1.0, float(bc0))
    j1 = min(math.ceil((xs + hi_dx - ox) / res - 0.5) + 1.0, float(bc1))
    return int(j0), int(j1)


@cached_njit
def _scan_capacity(poses, ranges, echo, half, eps, mu, rmax, m_max, r_ref, free_mode, w_ne,
                   ox, oy, res, rows, cols):
    """Count the candidate cells of a scan: an upper bound on its evidence entries."""
    total = 0
    tan_half = math.tan(half)
    for n in range(ranges.shape[0]):
        xs = poses[n, 0]
        ys = poses[n, 1]
        th = poses[n, 2]
        use, _, r_far, _, _, _ = _beam_setup(ranges[n], echo[n], eps, mu, rmax, r_ref,
                                             free_mode, w_ne)
        if not use:
            continue
        br0, br1, bc0, bc1 = beam_bbox(xs, ys, th, r_far, half, ox, oy, res, rows, cols)
        c = math.cos(th)
        s = math.sin(th)
        for i in range(br0, br1 + 1):
            j0, j1 = _row_cols(i, xs, ys, c, s, tan_half, r_far, ox, oy, res, bc0, bc1)
            if j1 >= j0:
                total += j1 - j0 + 1
    return total


@cached_njit
def _scan_kernel(poses, ranges, echo, half, eps, mu, rmax, m_max, r_ref, free_mode, w_ne,
                 ox, oy, res, rows, cols, out_idx, out_o, out_e):
    """Write a whole scan's evidence, beam after beam, into ``out_*``; return the count.

    The outputs need room for :func:`_scan_capacity` entries. Entries are flat
    C-order cell indices with float32 Φ_o, Φ_e, in the order the grids must
    apply them; a cell appears once per beam that touches it.
    """
    n_out = 0
    tan_half = math.tan(half)
    for n in range(ranges.shape[0]):
        xs = poses[n, 0]
        ys = poses[n, 1]
        th = poses[n, 2]
        r = ranges[n]
        use, has_band, r_far, free_end, kappa, w_free = _beam_setup(
            r, echo[n], eps, mu, rmax, r_ref, free_mode, w_ne
        )
        if not use:
            continue
        br0, br1, bc0, bc1 = beam_bbox(xs, ys, th, r_far, half, ox, oy, res, rows, cols)
        c = math.cos(th)
        s = math.sin(th)
        for i in range(br0, br1 + 1):
            dy = oy + (i + 0.5) * res - ys
            j0, j1 = _row_cols(i, xs, ys, c, s, tan_half, r_far, ox, oy, res, bc0, bc1)
            for j in range(j0, j1 + 1):
                dx = ox + (j + 0.5) * res - xs
                po, pe = _cell_phi(dx, dy, c, s, r, has_band, r_far, free_end, kappa, w_free,
                                   half, tan_half, eps, mu, m_max)
                if po == 0.0 and pe == 0.0:
                    continue
                out_idx[n_out] = i * cols + j
                out_o[n_out] = po
                out_e[n_out] = pe
                n_out += 1
    return n_out


# ---------------------------------------------------- measured (table) inverse model
#
# A calibrated model (fusion.calibration) bins each (reading, cell) pair by the
# echo range r, the bearing q = |φ|/(Ψ/2) and the offset u = δ − r, and looks
# its evidence up per bin. The same kernels count the bins when fitting, so the
# binning that was measured is exactly the binning that is applied.


@cached_njit
def _bin_of(edges, x):
    """Index ``i`` with ``edges[i] <= x < edges[i+1]``; -1 below, ``len-1`` at or above the top."""
    n = edges.shape[0]
    if x < edges[0]:
        return -1
    if x >= edges[n - 1]:
        return n - 1
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if edges[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@cached_njit
def _table_setup(r, echo, mu, rmax, use_no_echo, r_edges, u_top):
    """Per-beam ``(use, range bin, r used for offsets, r_far)`` of the table model.

    An echo outside the range edges or below μ is not used; a no-echo reading
    (or r ≥ R_max) is binned as r = R_max in the extra last range bin, when
    ``use_no_echo``.
    """
    n_r = r_edges.shape[0] - 1
    if echo and r < rmax:
        if r < mu:
            return False, 0, 0.0, 0.0
        rb = _bin_of(r_edges, r)
        if rb < 0 or rb >= n_r:
            return False, 0, 0.0, 0.0
        return True, rb, r, min(r + u_top, rmax)
    if not use_no_echo:
        return False, 0, 0.0, 0.0
    return True, n_r, rmax, rmax


@cached_njit
def _table_bins(dx, dy, c, s, r, r_far, half, tan_half, mu, q_edges, u_edges):
    """Bearing and offset bins ``(qb, ub)`` of a cell centre at (dx, dy); ``(-1, -1)`` outside."""
    d2 = dx * dx + dy * dy
    if d2 > r_far * r_far or d2 < mu * mu or d2 < DELTA_MIN * DELTA_MIN:
        return -1, -1
    along = dx * c + dy * s
    if along <= 0.0:
        return -1, -1
    cross = dy * c - dx * s
    if abs(cross) > along * tan_half * 1.000001 + 1e-12:
        return -1, -1
    phi = math.atan2(cross, along)
    if abs(phi) > half:
        return -1, -1
    n_q = q_edges.shape[0] - 1
    qb = _bin_of(q_edges, abs(phi) / half)
    if qb >= n_q:
        qb = n_q - 1
    n_u = u_edges.shape[0] - 1
    ub = _bin_of(u_edges, math.sqrt(d2) - r)
    if ub >= n_u:
        return -1, -1
    if ub < 0:
        ub = 0
    return qb, ub


@cached_njit
def _table_pass(poses, ranges, echo, half, mu, rmax, use_no_echo, r_edges, q_edges, u_edges,
                tab_o, tab_e, truth, ox, oy, res, rows, cols, mode, out_idx, out_o, out_e,
                counts, occupied):
    """One pass over a scan's cones with the table model; return the number of entries.

    ``mode`` 0 counts candidate cells (an upper bound for the outputs); 1 writes
    the evidence entries (flat index, Φ_o, Φ_e, beam after beam); 2 adds each
    (bin, ``truth`` occupied) sample to ``counts`` and ``occupied``.
    """
    n_out = 0
    tan_half = math.tan(half)
    u_top = u_edges[u_edges.shape[0] - 1]
    for n in range(ranges.shape[0]):
        use, rb, r, r_far = _table_setup(ranges[n], echo[n], mu, rmax, use_no_echo, r_edges,
                                         u_top)
        if not use:
            continue
        xs = poses[n, 0]
        ys = poses[n, 1]
        th = poses[n, 2]
        br0, br1, bc0, bc1 = beam_bbox(xs, ys, th, r_far, half, ox, oy, res, rows, cols)
        c = math.cos(th)
        s = math.sin(th)
        for i in range(br0, br1 + 1):
            dy = oy + (i + 0.5) * res - ys
            j0, j1 = _row_cols(i, xs, ys, c, s, tan_half, r_far, ox, oy, res, bc0, bc1)
            if mode == 0:
                if j1 >= j0:
                    n_out += j1 - j0 + 1
                continue
            for j in range(j0, j1 + 1):
                dx = ox + (j + 0.5) * res - xs
                qb, ub = _table_bins(dx, dy, c, s, r, r_far, half, tan_half, mu, q_edges,
                                     u_edges)
                if qb < 0:
                    continue
                if mode == 2:
                    counts[rb, qb, ub] += 1.0
                    if truth[i, j]:
                        occupied[rb, qb, ub] += 1.0
                    n_out += 1
                    continue
                po = tab_o[rb, qb, ub]
                pe = tab_e[rb, qb, ub]
                if po == 0.0 and pe == 0.0:
                    continue
                out_idx[n_out] = i * cols + j
                out_o[n_out] = po
                out_e[n_out] = pe
                n_out += 1
    return n_out


# --------------------------------------------------------------------------- Python API


def _check_reading(r: float, name: str = "range") -> float:
    r = float(r)
    if not math.isfinite(r) or r < 0.0:
        raise ValueError(f"sonar {name} must be finite and >= 0, got {r!r}")
    return r


def _check_pose(pose) -> np.ndarray:
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"sonar pose must be three finite numbers (x, y, theta), got {pose!r}")
    return p


def _check_model(model) -> SonarModel:
    if not isinstance(model, SonarModel):
        raise ValueError(f"expected a SonarModel, got {type(model).__name__}")
    return model


def _table_beam(model: SonarModel, p: np.ndarray, r: float, no_echo: bool, geometry,
                spec: GridSpec) -> BeamEvidence:
    """:func:`sonar_evidence` of the table model: the one-reading scan, in its window."""
    index, phi_o, phi_e = _table_scan(model, p[None, :].copy(), np.array([r]),
                                      np.array([not no_echo]), *geometry, spec)
    empty = np.zeros((0, 0), np.float32)
    if index.size == 0:
        return BeamEvidence(0, 0, empty, empty.copy())
    rows_i, cols_i = np.divmod(index, spec.shape[1])
    r0, c0 = int(rows_i.min()), int(cols_i.min())
    out_o = np.zeros((int(rows_i.max()) - r0 + 1, int(cols_i.max()) - c0 + 1), np.float32)
    out_e = np.zeros_like(out_o)
    out_o[rows_i - r0, cols_i - c0] = phi_o
    out_e[rows_i - r0, cols_i - c0] = phi_e
    return BeamEvidence(r0, c0, out_o, out_e)


def sonar_evidence(
    model: SonarModel, pose, r: float, no_echo: bool, spec: GridSpec, *,
    aperture: float, min_range: float, max_range: float,
) -> BeamEvidence:
    """Evidence of one sonar reading over its footprint (eqs. (1)–(3), corrected).

    Φ_e = F_s·A_n and Φ_o = O_s·A_n, each clipped to [0, m_max], with
    F_s = 1 − ((δ − μ)/(r − ε − μ))² on [μ, r − ε] (eq. (1) corrected),
    O_s = κ(r)(1 − ((δ − r)/ε)²) on [r − ε, r + ε] with κ = min(1, r_ref/r)
    (eq. (2) corrected) and A_n = 1 − (2φ/Ψ)² for |φ| ≤ Ψ/2 (eq. (3)).
    Evidence is evaluated at cell centres.

    Edge cases (docs/model.md):

    - r < μ (echo reading): invalid, skipped (empty window).
    - r − ε ≤ μ: no free region, only the occupied band.
    - ``no_echo`` or r ≥ R_max: no occupied band; with ``model.no_echo ==
      "free"`` a free-only update out to R_max (F_s with r − ε replaced by
      R_max) scaled by ``no_echo_weight``, with "skip" an empty window. The
      value of ``r`` is not used then (it may be anything, even NaN).
    - δ < μ, and the transducer's own cell centre (δ = 0): untouched.
    - ε below the grid resolution is widened to one cell (rather than
      refusing the model), so the band cannot fall between cell centres.

    Parameters
    ----------
    model : SonarModel
        Inverse-model settings.
    pose : array_like, shape (3,)
        Transducer ``(x, y, θ)``, world frame. May lie off the grid: the beam
        is clipped to the grid, never wrapped.
    r : float
        Range reading, metres.
    no_echo : bool
        The reading got no echo.
    spec : GridSpec
        Grid geometry.
    aperture, min_range, max_range : float
        The sonar's geometry, keyword-only and named as in
        :class:`~fusion.SonarScan` (whose fields they are for a reading of a
        scan): full aperture Ψ in (0, π) radians, blind zone μ ≥ 0 and
        R_max > μ, metres.

    Returns
    -------
    BeamEvidence
        Window of the grid covering the beam's bounding box.

    Raises
    ------
    ValueError
        If ``model`` is not a SonarModel, ``pose`` is not three finite
        numbers, the geometry is out of range
        (:func:`~fusion.types.check_sonar_geometry`), or an echo reading's
        ``r`` is NaN, infinite or negative.
    """
    model = _check_model(model)
    p = _check_pose(pose)
    geometry = check_sonar_geometry(aperture, min_range, max_range, owner="sonar_evidence")
    no_echo = bool(no_echo)
    r = 0.0 if no_echo else _check_reading(r)
    if model.inverse == "calibrated":
        return _table_beam(model, p, r, no_echo, geometry, spec)
    prm = model._params(spec, *geometry)
    echo = not no_echo
    use, _, r_far, *_ = _beam_setup(r, echo, prm.eps, prm.mu, prm.rmax, prm.r_ref,
                                    prm.free_mode, prm.w_ne)
    empty = np.zeros((0, 0), np.float32)
    if not use:
        return BeamEvidence(0, 0, empty, empty.copy())
    ox, oy = spec.origin
    rows, cols = spec.shape
    r0, r1, c0, c1 = beam_bbox(p[0], p[1], p[2], r_far, prm.half, ox, oy, spec.resolution,
                                rows, cols)
    if r0 > r1:
        return BeamEvidence(0, 0, empty, empty.copy())
    out_o = np.zeros((r1 - r0 + 1, c1 - c0 + 1), np.float32)
    out_e = np.zeros_like(out_o)
    _beam_kernel(p[0], p[1], p[2], r, echo, *prm, ox, oy, spec.resolution, r0, c0, out_o, out_e)
    return BeamEvidence(int(r0), int(c0), out_o, out_e)


def sonar_evidence_dense(
    model: SonarModel, pose, r: float, no_echo: bool, spec: GridSpec, *,
    aperture: float, min_range: float, max_range: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate the same model with numpy over the whole grid (the reference).

    A straightforward vectorized transcription of eqs. (1)–(3) (docs/model.md),
    independent of the numba kernels; used by the tests as a second
    computation and by ``benchmarks/bench_fusion.py`` as the speed reference.
    Same arguments and edge-case rules as :func:`sonar_evidence`.

    Returns
    -------
    phi_o, phi_e : (H, W) float32
    """
    model = _check_model(model)
    p = _check_pose(pose)
    aperture, mu, rmax = check_sonar_geometry(aperture, min_range, max_range,
                                              owner="sonar_evidence_dense")
    no_echo = bool(no_echo)
    r = 0.0 if no_echo else _check_reading(r)
    half = 0.5 * aperture
    eps = model.epsilon_for(spec)
    zero = np.zeros(spec.shape, np.float32)
    echo = (not no_echo) and r < rmax
    if echo and r < mu:
        return zero, zero.copy()
    if not echo and model.no_echo == "skip":
        return zero, zero.copy()
    xc, yc = spec.cell_centres()
    dx = xc - p[0]
    dy = yc - p[1]
    delta = np.hypot(dx, dy)
    phi = np.arctan2(dy, dx) - p[2]
    phi = (phi + np.pi) % (2 * np.pi) - np.pi
    an = np.where(np.abs(phi) <= half, 1.0 - (phi / half) ** 2, 0.0)
    valid = (delta >= mu) & (delta >= DELTA_MIN) & (an > 0)
    if echo:
        kappa = 1.0 if r <= model.r_ref else model.r_ref / r
        band = valid & (np.abs(delta - r) <= eps)
        o = kappa * (1.0 - ((delta - r) / eps) ** 2) * an
        phi_o = np.where(band, np.clip(o, 0.0, model.m_max), 0.0)
        free_end, w = r - eps, 1.0
    else:
        band = np.zeros(spec.shape, bool)
        phi_o = np.zeros(spec.shape)
        free_end, w = rmax, model.no_echo_weight
    if free_end > mu:
        free = valid & ~band & (delta <= free_end)
        f = w * (1.0 - ((delta - mu) / (free_end - mu)) ** 2) * an
        phi_e = np.where(free, np.clip(f, 0.0, model.m_max), 0.0)
    else:
        phi_e = np.zeros(spec.shape)
    return phi_o.astype(np.float32), phi_e.astype(np.float32)


def _scan_arrays(scan: SonarScan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return validated ``(poses, ranges, echo)``; no-echo readings' ranges are ignored."""
    if not isinstance(scan, SonarScan):
        raise ValueError(f"expected a SonarScan, got {type(scan).__name__}")
    echo = ~np.asarray(scan.no_echo, dtype=bool)
    ranges = np.where(echo, scan.ranges, 0.0).astype(np.float64)
    bad = echo & ~(np.isfinite(ranges) & (ranges >= 0.0))
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"sonar range {i} is {scan.ranges[i]!r}: ranges must be finite and >= 0 "
            "(flag a missing echo with no_echo instead)"
        )
    return np.ascontiguousarray(scan.poses, dtype=np.float64), ranges, echo


_NO_TRUTH = np.zeros((1, 1), np.bool_)
_NO_COUNTS = np.zeros((1, 1, 1))


def _table_scan(model: SonarModel, poses, ranges, echo, aperture, min_range, max_range,
                spec: GridSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`scan_evidence` of the table model."""
    bins, tab_o, tab_e = model._table_arrays(aperture, min_range, max_range)
    ox, oy = spec.origin
    rows, cols = spec.shape
    args = (poses, ranges, echo, 0.5 * aperture, min_range, max_range,
            model.no_echo == "free", bins.range_edges, bins.bearing_edges, bins.offset_edges,
            tab_o, tab_e, _NO_TRUTH, float(ox), float(oy), float(spec.resolution), rows, cols)
    none_i = np.zeros(0, np.int64)
    none_f = np.zeros(0, np.float32)
    cap = _table_pass(*args, 0, none_i, none_f, none_f, _NO_COUNTS, _NO_COUNTS)
    index = np.empty(cap, np.int64)
    phi_o = np.empty(cap, np.float32)
    phi_e = np.empty(cap, np.float32)
    n = _table_pass(*args, 1, index, phi_o, phi_e, _NO_COUNTS, _NO_COUNTS)
    return index[:n], phi_o[:n], phi_e[:n]


def bin_scan(scan: SonarScan, truth, spec: GridSpec, bins, counts: np.ndarray,
             occupied: np.ndarray) -> int:
    """Add a scan's (bin, occupied) samples to ``counts`` and ``occupied``; return how many.

    The binning of the table inverse model (``SonarModel(inverse="calibrated")``):
    for every reading (no-echo ones in the extra range bin) and every cell
    centre of its cone with a binned offset, one sample in its
    ``(range, bearing, offset)`` bin, occupied when ``truth`` is. Used by
    :func:`fusion.calibration.accumulate_sonar` to fit a table.
    """
    poses, ranges, echo = _scan_arrays(scan)
    ox, oy = spec.origin
    rows, cols = spec.shape
    none_i = np.zeros(0, np.int64)
    none_f = np.zeros(0, np.float32)
    tab = np.zeros((1, 1, 1), np.float32)
    return int(_table_pass(poses, ranges, echo, 0.5 * scan.aperture, scan.min_range,
                           scan.max_range, True, bins.range_edges, bins.bearing_edges,
                           bins.offset_edges, tab, tab, truth, float(ox), float(oy),
                           float(spec.resolution), rows, cols, 2, none_i, none_f, none_f,
                           counts, occupied))


def scan_evidence(
    scan: SonarScan, model: SonarModel | None, spec: GridSpec
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evidence of a whole scan in the order the grids apply it, beam after beam.

    The same model, edge cases and float32 rounding as :func:`sonar_evidence`
    (eqs. (1)–(3), corrected), computed in one pass over each beam's
    footprint. A cell appears once per beam that touches it, so feed the
    result to ``update_sequence`` (which applies entries in order), not to
    ``update_cells`` (one entry per cell).

    Parameters
    ----------
    scan : SonarScan
        The readings and the sonar's geometry (``aperture``, ``min_range``,
        ``max_range``); validated as a whole first.
    model : SonarModel or None
        Inverse-model settings; ``None`` uses ``SonarModel()``.
    spec : GridSpec
        Grid geometry.

    Returns
    -------
    index : (n,) int64
        Flat C-order cell indices.
    phi_o, phi_e : (n,) float32
        Occupied and empty evidence of each entry.

    Raises
    ------
    ValueError
        If ``scan`` is not a SonarScan, ``model`` not a SonarModel, or an
        echo reading's range is NaN, infinite or negative.
    """
    model = SonarModel() if model is None else _check_model(model)
    if not isinstance(spec, GridSpec):
        raise ValueError(f"scan_evidence needs a GridSpec, got {type(spec).__name__}")
    poses, ranges, echo = _scan_arrays(scan)
    if model.inverse == "calibrated":
        return _table_scan(model, poses, ranges, echo, scan.aperture, scan.min_range,
                           scan.max_range, spec)
    prm = model._params(spec, scan.aperture, scan.min_range, scan.max_range)
    ox, oy = spec.origin
    rows, cols = spec.shape
    grid = (ox, oy, spec.resolution, rows, cols)
    cap = _scan_capacity(poses, ranges, echo, *prm, *grid)
    index = np.empty(cap, np.int64)
    phi_o = np.empty(cap, np.float32)
    phi_e = np.empty(cap, np.float32)
    n = _scan_kernel(poses, ranges, echo, *prm, *grid, index, phi_o, phi_e)
    return index[:n], phi_o[:n], phi_e[:n]


def apply_scan(
    scan: SonarScan,
    model: SonarModel | None,
    spec: GridSpec,
    *,
    bayes=None,
    ds=None,
) -> int:
    """Apply one scan to a :class:`~fusion.BayesGrid` and/or a :class:`~fusion.DSGrid`.

    The evidence is computed once (:func:`scan_evidence`: the beam geometry
    from the scan, the rest from ``model``, ``None`` for ``SonarModel()``)
    and each grid applies it with its own ``update_sequence``: the Bayes
    log-odds update with P_s = ½ + ½(Φ_o − Φ_e), and Dempster's rule, eqs.
    (11)–(12) corrected, with the skip rule at total conflict. The whole
    scan is validated before any grid changes.

    Returns
    -------
    int
        Number of (cell, beam) evidences applied to each grid.

    Raises
    ------
    ValueError
        A bad scan or model (see :func:`scan_evidence`) or a grid on another
        ``spec``.
    """
    for g in (bayes, ds):
        if g is not None and g.spec != spec:
            raise ValueError(f"grid spec {g.spec} differs from {spec}")
    index, phi_o, phi_e = scan_evidence(scan, model, spec)
    for g in (bayes, ds):
        if g is not None:
            g.update_sequence(index, phi_o, phi_e)
    return int(index.shape[0])
