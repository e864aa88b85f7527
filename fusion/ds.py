"""Dempster-Shafer occupancy grid: masses (m_o, m_e, m_oe) per cell and the conflict layer.

Sensor evidence becomes masses m_o = Φ_o, m_e = Φ_e, m_oe = 1 − Φ_o − Φ_e
(docs/model.md, "From evidence to the grids"), combined with the grid by
Dempster's rule, eqs. (11)–(12) corrected, with the m_oe update.
"""

from __future__ import annotations

import numpy as np

from .bayes import (
    FOOTPRINT_ERROR,
    P_MAX,
    P_MIN,
    EvidenceGrid,
    certified_bound,
    check_cells,
    check_sequence,
    check_window,
    flat_view,
)
from .combine import K_FLOOR, belief, pignistic, plausibility
from .numba_cache import cached_njit
from .sonar import SonarModel, apply_scan
from .types import GridSpec, SonarScan

__all__ = ["DSGrid"]


@cached_njit
def _ds_sequence_kernel(m, kk, obs, cert, index, phi_o, phi_e, cap, p_min, p_max):
    """Dempster's rule, eqs. (11)–(12) corrected, grid G with each sensor mass S in turn.

    ``m`` is the flat ``(3N,)`` mass array, ``index`` flat cell indices. The
    unnormalised masses are divided by their own sum, which equals 1 − K
    when both inputs sum to 1 and also removes float32 drift. **Total conflict
    rule (skip)**: where that normaliser is below ``K_FLOOR`` the reading is
    dropped as an outlier: the cell keeps its masses, K is still added to the
    conflict layer and the cell is marked observed. On a certified cell a
    reading that would raise BetP (as :func:`~fusion.pignistic` computes it
    from the stored float32 masses) above ``cap`` is dropped the same way.
    The cell update is written out in the loop: as a separate function with
    this many array arguments numba does not inline it, and the call costs
    about three times the update. **Clamp**: outside certified cells the
    result's BetP is kept within ``[p_min, p_max]`` by moving singleton mass
    to ignorance (``DSGrid`` docstring).
    """
    for k in range(index.shape[0]):
        q = index[k]
        so = float(phi_o[k])
        se = float(phi_e[k])
        go = float(m[3 * q])
        ge = float(m[3 * q + 1])
        gu = float(m[3 * q + 2])
        # Evidence may sum to 1 + 1e-6 (float32 rounding, CellEvidence tolerance).
        su = max(1.0 - so - se, 0.0)
        kk[q] += go * se + ge * so
        obs[q] = True
        no = go * so + go * su + gu * so
        ne = ge * se + ge * su + gu * se
        nu = gu * su
        tot = no + ne + nu
        if tot < K_FLOOR:
            continue
        mo = no / tot
        mu = nu / tot
        if cert[q] and np.float32(mo) + np.float32(0.5) * np.float32(mu) > cap:
            continue
        me = ne / tot
        if not cert[q]:
            bet = mo + 0.5 * mu
            if bet > p_max:
                mo = 2.0 * p_max - 1.0 + me
                mu = 1.0 - me - mo
            elif bet < p_min:
                me = 1.0 - 2.0 * p_min + mo
                mu = 1.0 - mo - me
        m[3 * q] = mo
        m[3 * q + 1] = me
        m[3 * q + 2] = mu


@cached_njit
def _ds_certify_kernel(m, kk, obs, cert, index, fe, fu, cap):
    """Combine F = (0, fe, fu) into each not yet certified cell; return how many were new.

    Where the result would still have BetP above ``cap`` (or the combination
    is in total conflict) the cell is set to F itself.
    """
    n_new = 0
    for k in range(index.shape[0]):
        q = index[k]
        obs[q] = True
        if cert[q]:
            continue
        go = float(m[3 * q])
        ge = float(m[3 * q + 1])
        gu = float(m[3 * q + 2])
        kk[q] += go * fe
        no = go * fu
        ne = ge * fe + ge * fu + gu * fe
        nu = gu * fu
        tot = no + ne + nu
        mo = 0.0
        me = fe
        mu = fu
        if tot >= K_FLOOR:
            if np.float32(no / tot) + np.float32(0.5) * np.float32(nu / tot) <= cap:
                mo = no / tot
                me = ne / tot
                mu = nu / tot
        m[3 * q] = mo
        m[3 * q + 1] = me
        m[3 * q + 2] = mu
        cert[q] = True
        n_new += 1
    return n_new


class DSGrid(EvidenceGrid):
    """Dempster-Shafer grid over Θ = {o, e}, vacuous (0, 0, 1) at start.

    Each evidence (Φ_o, Φ_e) is a sensor mass S = (Φ_o, Φ_e, 1 − Φ_o − Φ_e)
    combined with the cell's masses G by Dempster's rule (eqs. (11)–(12),
    corrected; docs/model.md):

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
    Vacuous sensor masses (Φ = 0) are the identity.

    **Clamp**, matched to :class:`~fusion.BayesGrid`'s (OctoMap's clamping
    thresholds): after each update a cell's BetP(o) is kept within
    ``[p_min, p_max]`` (default 0.12, 0.97, the Bayes grid's) by moving the
    excess of the leading singleton to ignorance, m_oe: above ``p_max``,
    m_o ← 2 p_max − 1 + m_e; below ``p_min``, m_e ← 1 − 2 p_min + m_o; the
    other singleton is kept. Without it a cell that many readings agree on
    rounds to (1, 0, 0) in float32, and Dempster's rule can then never move
    it: a doorway that a wide cone once closed stays shut whatever the robot
    sees close up. ``p_min=0, p_max=1`` turns the clamp off. Certified cells
    are bounded by the rule below instead.

    **Certified free cells** (:meth:`certify_free`, the robot's footprint),
    matched to :class:`~fusion.BayesGrid`: the footprint, wrong with
    probability ε (``footprint_error``), enters through the same mapping as
    sensor evidence, Φ_o = 0, Φ_e = 1 − 2ε, i.e. the mass F = (0, 1 − 2ε, 2ε)
    with BetP(F) = ε = the Bayes grid's P_s, combined once per cell by
    Dempster's rule (K added to the conflict layer). The Bayes grid keeps a
    certified cell's P below ``certified_max`` by its shifted clamp; a DS
    grid's clamp leaves certified cells out, and it keeps the same bound
    with its skip rule: a
    later reading that would raise a certified cell's BetP above
    ``certified_max`` is dropped as an outlier (K still recorded). Where
    the certification itself would leave BetP above the bound (a cell the
    sensors had driven to near-certain occupancy, e.g. with the clamp off),
    the cell is set to F.

    Parameters
    ----------
    spec : GridSpec
        Grid geometry.
    footprint_error : float
        ε of the footprint (default 1e-3).
    certified_max : float, optional
        Highest BetP of a certified cell, ε ≤ bound < ½. Default:
        :func:`~fusion.bayes.certified_bound` (ε, 0.97), the bound of a
        matched ``BayesGrid`` with OctoMap's p_max.
    p_min, p_max : float
        The clamp of BetP(o), 0 ≤ p_min < ½ < p_max ≤ 1 (default 0.12, 0.97).

    Attributes
    ----------
    masses : (H, W, 3) float32
        ``(m_o, m_e, m_oe)`` per cell; updated in place.
    conflict : (H, W) float32
        Sum of the conflict K of every update of each cell (it can exceed 1:
        it counts disagreement, e.g. moving objects or specular sonar).
    """

    def __init__(self, spec: GridSpec, *, footprint_error: float = FOOTPRINT_ERROR,
                 certified_max: float | None = None, p_min: float = P_MIN,
                 p_max: float = P_MAX) -> None:
        if not isinstance(spec, GridSpec):
            raise ValueError(f"DSGrid needs a GridSpec, got {type(spec).__name__}")
        e = float(footprint_error)
        if not 0.0 < e < 0.5:
            raise ValueError(f"DSGrid needs 0 < footprint_error < 0.5, got {footprint_error!r}")
        cap = certified_bound(e, P_MAX) if certified_max is None else float(certified_max)
        if not e <= cap < 0.5:
            raise ValueError(f"DSGrid needs footprint_error <= certified_max < 0.5, got "
                             f"{footprint_error!r} and {certified_max!r}")
        if not (0.0 <= p_min < 0.5 < p_max <= 1.0):
            raise ValueError(f"DSGrid needs 0 <= p_min < 0.5 < p_max <= 1, got {p_min}, {p_max}")
        self.spec = spec
        self.footprint_error = e
        self.certified_max = cap
        self.p_min = float(p_min)
        self.p_max = float(p_max)
        self.masses = np.zeros((*spec.shape, 3), np.float32)
        self.masses[..., 2] = 1.0
        self.conflict = np.zeros(spec.shape, np.float32)
        self._observed = np.zeros(spec.shape, np.bool_)
        self._certified = np.zeros(spec.shape, np.bool_)

    def update_sequence(self, index, phi_o, phi_e) -> int:
        """Apply evidence entries one after another; a cell may appear several times.

        Same contract as :meth:`fusion.BayesGrid.update_sequence` (validated
        as a whole first; float32 Φ). Returns the number of entries applied.
        """
        idx, po, pe = check_sequence(index, phi_o, phi_e, self.spec)
        _ds_sequence_kernel(*self._state(), idx, po, pe, np.float32(self.certified_max),
                            self.p_min, self.p_max)
        return int(idx.shape[0])

    def update_scan(self, scan: SonarScan, model: SonarModel | None = None) -> int:
        """Apply a sonar scan beam by beam; ``ValueError`` (grid unchanged) on a bad range.

        Same contract as :meth:`fusion.BayesGrid.update_scan` (geometry from
        the scan, ``model=None``: ``SonarModel()``). Returns the number of
        cell evidences applied.
        """
        return apply_scan(scan, model, self.spec, ds=self)

    def certify_free(self, index) -> int:
        """Certify cells free by Dempster's rule with the mass F = (0, 1 − 2ε, 2ε).

        The contract is :meth:`fusion.bayes.EvidenceGrid.certify_free`'s. The
        bound is kept by the skip rule, and a cell the certification would
        leave above it is set to F (class docstring).
        """
        idx = check_cells(index, self.spec)
        e = self.footprint_error
        return int(_ds_certify_kernel(*self._state(), idx, 1.0 - 2.0 * e, 2.0 * e,
                                      np.float32(self.certified_max)))

    def _state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Flat views of masses, conflict, observed and certified for the kernels."""
        return (flat_view(self.masses, "masses"), flat_view(self.conflict, "conflict"),
                self._observed.reshape(-1), self._certified.reshape(-1))

    def _window(self, window) -> np.ndarray:
        return self.masses if window is None else self.masses[check_window(window)]

    def belief(self, window=None) -> np.ndarray:
        """``(H, W)`` float32 β(o) = m_o (``window=(rows, cols)``: that crop only)."""
        return belief(self._window(window))

    def plausibility(self, window=None) -> np.ndarray:
        """``(H, W)`` float32 π(o) = 1 − m_e (``window=(rows, cols)``: that crop only)."""
        return plausibility(self._window(window))

    def pignistic(self, window=None) -> np.ndarray:
        """``(H, W)`` float32 BetP(o) = m_o + m_oe/2, ½ where nothing is known.

        ``window=(rows, cols)`` (slices) computes ``pignistic()[rows, cols]``
        only, bit for bit the same values.
        """
        return pignistic(self._window(window))
