"""Dempster-Shafer occupancy grid: masses (m_o, m_e, m_oe) per cell and the conflict layer.

Sensor evidence becomes masses m_o = Φ_o, m_e = Φ_e, m_oe = 1 − Φ_o − Φ_e
(MODEL.md, "From evidence to each grid"), combined with the grid by
Dempster's rule, eqs. (11)–(12) corrected, with the m_oe update.
"""

from __future__ import annotations

import numpy as np

from .bayes import _EvidenceGrid
from .combine import belief, pignistic, plausibility
from .sonar import SonarModel, _ds_cells_kernel, apply_scan
from .types import CellEvidence, GridSpec, SonarScan

__all__ = ["DSGrid"]


class DSGrid(_EvidenceGrid):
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
    accumulate. **Total conflict rule (skip)**: where that normaliser is below
    1e-6 (K = 1 needs m_o = 1 on one side and m_e = 1 on the other) the
    reading is dropped as an outlier against the accumulated state: the cell
    keeps its masses, K is still added to the conflict layer, and nothing is
    divided by zero. With sensor masses capped at m_max < 1 it cannot happen
    for sonar evidence (only a saturated float32 cell meeting a hand-made
    Φ = 1). :func:`~fusion.ds_combine`, which combines two maps, uses Yager's
    rule instead (see there and docs/fusion.md for why the two differ).
    Vacuous sensor masses (Φ = 0) are the identity and are not applied.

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
        super().__init__(spec)
        self.masses = np.zeros((*spec.shape, 3), np.float32)
        self.masses[..., 2] = 1.0
        self.conflict = np.zeros(spec.shape, np.float32)

    def _apply_cells(self, ev: CellEvidence) -> None:
        _ds_cells_kernel(self.masses, self.conflict, self._observed, ev.index, ev.phi_o, ev.phi_e)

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
