"""Bayesian occupancy grid in log-odds with OctoMap-style clamping.

Evidence (Φ_o, Φ_e) enters through P_s(o) = ½ + ½(Φ_o − Φ_e) (MODEL.md, "From
evidence to each grid"), the same mapping the Dempster-Shafer grid uses, so
the two methods differ only in how readings are combined.
"""

from __future__ import annotations

import math

import numpy as np

from .sonar import SonarModel, _bayes_cells_kernel, apply_scan
from .types import CellEvidence, GridSpec, SonarScan

__all__ = ["BayesGrid", "check_evidence"]

#: Tolerance on Φ_o + Φ_e <= 1 and Φ in [0, 1] for CellEvidence (float32 rounding).
EVIDENCE_TOL = 1e-6


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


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


class _EvidenceGrid:
    """What :class:`BayesGrid` and :class:`DSGrid` share: geometry, observed layer, sparse updates.

    Subclasses implement ``_apply_cells(ev)`` for validated, non-empty evidence.
    """

    def __init__(self, spec: GridSpec) -> None:
        if not isinstance(spec, GridSpec):
            raise ValueError(f"{type(self).__name__} needs a GridSpec, got {type(spec).__name__}")
        self.spec = spec
        self._observed = np.zeros(spec.shape, np.bool_)

    @property
    def observed(self) -> np.ndarray:
        """``(H, W)`` bool: cells that received any evidence (a copy)."""
        return self._observed.copy()

    def update_cells(self, ev: CellEvidence) -> None:
        """Apply sparse evidence (e.g. a stereo frame's), validated first by :func:`check_evidence`.

        Raises ``ValueError`` (grid unchanged) on indices off the grid or
        repeated, or Φ outside [0, 1], NaN, or Φ_o + Φ_e > 1 + ``EVIDENCE_TOL``.
        """
        check_evidence(ev, self.spec)
        if len(ev):
            self._apply_cells(ev)

    def _apply_cells(self, ev: CellEvidence) -> None:
        raise NotImplementedError


class BayesGrid(_EvidenceGrid):
    """Occupancy grid of log-odds, float32, starting at P = ½ (l = 0).

    Each evidence updates l ← clamp(l + logit(P_s) − l0) with l0 = 0 and
    P_s = ½ + ½(Φ_o − Φ_e) (MODEL.md, eqs. (4)–(5) section: sequential update
    of one sensor's grid). P_s is kept in [1e-6, 1 − 1e-6] before the logit
    so Φ = 1 saturates rather than giving an infinite log-odds. Cells with
    Φ_o = Φ_e = 0 are untouched.

    Parameters
    ----------
    spec : GridSpec
        Grid geometry.
    p_min, p_max : float
        Clamping bounds on P(o) (OctoMap's defaults 0.12 and 0.97, i.e.
        log-odds in about [−2, 3.5]); need 0 < p_min < ½ < p_max < 1.

    Attributes
    ----------
    log_odds : (H, W) float32
        The state; updated in place.
    """

    def __init__(self, spec: GridSpec, *, p_min: float = 0.12, p_max: float = 0.97) -> None:
        super().__init__(spec)
        if not (0.0 < p_min < 0.5 < p_max < 1.0):
            raise ValueError(f"BayesGrid needs 0 < p_min < 0.5 < p_max < 1, got {p_min}, {p_max}")
        self.p_min = float(p_min)
        self.p_max = float(p_max)
        self.lo_min = _logit(self.p_min)
        self.lo_max = _logit(self.p_max)
        self.log_odds = np.zeros(spec.shape, np.float32)

    def _apply_cells(self, ev: CellEvidence) -> None:
        _bayes_cells_kernel(self.log_odds, self._observed, ev.index, ev.phi_o, ev.phi_e,
                            self.lo_min, self.lo_max)

    def update_scan(self, scan: SonarScan, model: SonarModel | None = None) -> int:
        """Apply a sonar scan beam by beam (evidence from :func:`~fusion.sonar_evidence`).

        ``model=None`` takes aperture and ranges from the scan. Raises
        ``ValueError`` (grid unchanged) on a NaN, infinite or negative echo
        range. Returns the number of cell evidences applied.
        """
        return apply_scan(scan, model, self.spec, bayes=self)

    def prob(self) -> np.ndarray:
        """``(H, W)`` float32 P(occupied) = 1 / (1 + e^(−l))."""
        return (1.0 / (1.0 + np.exp(-self.log_odds))).astype(np.float32)
