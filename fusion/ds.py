"""Dempster-Shafer occupancy grid: masses (m_o, m_e, m_oe) per cell and the conflict layer.

Sensor evidence becomes masses m_o = Φ_o, m_e = Φ_e, m_oe = 1 − Φ_o − Φ_e
(MODEL.md, "From evidence to each grid"), combined with the grid by
Dempster's rule, eqs. (11)–(12) corrected, with the m_oe update.
"""

from __future__ import annotations

import numpy as np

from .bayes import check_evidence
from .combine import belief, pignistic, plausibility
from .sonar import SonarModel, _ds_cells_kernel, apply_scan
from .types import CellEvidence, GridSpec, SonarScan

__all__ = ["DSGrid"]


class DSGrid:
    """Dempster-Shafer grid over Θ = {o, e}, vacuous (0, 0, 1) at start.

    Each evidence (Φ_o, Φ_e) is a sensor mass S = (Φ_o, Φ_e, 1 − Φ_o − Φ_e)
    combined with the cell's masses G by Dempster's rule (MODEL.md eqs.
    (11)–(12), corrected):

    K = m_o^G m_e^S + m_e^G m_o^S,
    m_o' = (m_o^G m_o^S + m_o^G m_oe^S + m_oe^G m_o^S)/(1 − K),
    m_e' = (m_e^G m_e^S + m_e^G m_oe^S + m_oe^G m_e^S)/(1 − K),
    m_oe' = m_oe^G m_oe^S/(1 − K).

    Computed in float64 per cell, stored as float32. The normaliser is the sum
    of the three unnormalised masses (= 1 − K exactly for valid masses), so
    every update renormalises the cell to Σ = 1 and float32 drift cannot
    accumulate. **Total conflict rule**: where that normaliser is below 1e-6
    the update is skipped (the cell keeps its masses) and K is still added to
    the conflict layer; with sensor masses capped at m_max < 1 it cannot
    happen for sonar evidence. Vacuous sensor masses (Φ = 0) are the identity
    and are not applied.

    Parameters
    ----------
    spec : GridSpec
        Grid geometry.

    Attributes
    ----------
    masses : (H, W, 3) float32
        ``(m_o, m_e, m_oe)`` per cell; updated in place.
    conflict : (H, W) float32
        Sum of the conflict K of every update of each cell (it can exceed 1:
        it counts disagreement, e.g. moving objects or specular sonar).
    """

    def __init__(self, spec: GridSpec) -> None:
        if not isinstance(spec, GridSpec):
            raise ValueError(f"DSGrid needs a GridSpec, got {type(spec).__name__}")
        self.spec = spec
        self.masses = np.zeros((*spec.shape, 3), np.float32)
        self.masses[..., 2] = 1.0
        self.conflict = np.zeros(spec.shape, np.float32)
        self._observed = np.zeros(spec.shape, np.bool_)

    @property
    def observed(self) -> np.ndarray:
        """``(H, W)`` bool: cells that received any evidence (a copy)."""
        return self._observed.copy()

    def update_cells(self, ev: CellEvidence) -> None:
        """Apply sparse evidence (e.g. a stereo frame's); validated by ``check_evidence``."""
        check_evidence(ev, self.spec)
        if len(ev):
            _ds_cells_kernel(self.masses, self.conflict, self._observed, ev.index, ev.phi_o,
                             ev.phi_e)

    def update_scan(self, scan: SonarScan, model: SonarModel | None = None) -> int:
        """Apply a sonar scan beam by beam; ``ValueError`` (grid unchanged) on a bad range.

        ``model=None`` takes aperture and ranges from the scan. Returns the
        number of cell evidences applied.
        """
        return apply_scan(scan, model, self.spec, ds=self)

    def belief(self) -> np.ndarray:
        """``(H, W)`` float32 β(o) = m_o."""
        return belief(self.masses)

    def plausibility(self) -> np.ndarray:
        """``(H, W)`` float32 π(o) = 1 − m_e."""
        return plausibility(self.masses)

    def pignistic(self) -> np.ndarray:
        """``(H, W)`` float32 BetP(o) = m_o + m_oe/2 (½ where nothing is known)."""
        return pignistic(self.masses)
