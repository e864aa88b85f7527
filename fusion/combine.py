"""Fusion of per-sensor grids: Bayes thresholding and fusion, Dempster's rule on mass arrays.

Masses are arrays whose last axis is ``(m_o, m_e, m_oe)`` (any leading
shape), float32. A mass array is valid when every entry is in [0, 1] and each
triple sums to 1 within ``MASS_TOL`` = 1e-4 (float32 grids after many updates
drift by ~1e-7; user input rounded to 4 decimals still passes).
"""

from __future__ import annotations

import numpy as np

from .numba_cache import cached_njit

__all__ = ["K_FLOOR", "MASS_TOL", "bayes_fuse", "belief", "check_masses", "check_t_o",
           "ds_combine", "pignistic", "plausibility", "threshold"]

#: Tolerance on Σm = 1 for mass arrays given to this module.
MASS_TOL = 1e-4
#: Total-conflict threshold: where the normaliser 1 − K of Dempster's rule is
#: below this, dividing by it would blow up. A grid update (one reading into
#: the accumulated state, :class:`~fusion.DSGrid`) is then skipped, and the
#: combination of two maps (:func:`ds_combine`) uses Yager's rule;
#: docs/fusion.md gives the reasons.
K_FLOOR = 1e-6


def check_t_o(t_o: float) -> float:
    """Return ``t_o`` as a float, or raise ``ValueError`` unless ½ < T_o ≤ 1 (eq. (4))."""
    try:
        t = float(t_o)
    except (TypeError, ValueError):
        raise ValueError(f"t_o must be a number with 1/2 < t_o <= 1 (eq. (4)), got {t_o!r}") \
            from None
    if not 0.5 < t <= 1.0:
        raise ValueError(f"t_o must satisfy 1/2 < t_o <= 1 (eq. (4)), got {t_o!r}")
    return t


def _check_prob(p, name: str) -> np.ndarray:
    a = np.asarray(p, dtype=np.float64)
    if not np.all((a >= 0.0) & (a <= 1.0)):  # NaN fails too
        raise ValueError(f"{name} must be probabilities in [0, 1] (no NaN)")
    return a


def threshold(p, t_o: float) -> np.ndarray:
    """Threshold rule applied to a source grid before fusing (eq. (4); docs/model.md).

    P̃ = 1 if P > T_o; (P + T_o − 1)/(2T_o − 1) if ½ ≤ P ≤ T_o; P otherwise.
    It maps ½ to ½ and T_o to 1 and is monotone.

    Parameters
    ----------
    p : array_like
        Probabilities in [0, 1].
    t_o : float
        Occupancy threshold, ½ < T_o ≤ 1 (T_o = ½ divides by zero).

    Returns
    -------
    ndarray, float32
        P̃, same shape as ``p``.

    Raises
    ------
    ValueError
        If ``t_o`` is outside (½, 1] or ``p`` outside [0, 1] or NaN.
    """
    t = check_t_o(t_o)
    a = _check_prob(p, "threshold: p")
    mid = (a + t - 1.0) / (2.0 * t - 1.0)
    out = np.where(a > t, 1.0, np.where(a >= 0.5, mid, a))
    return out.astype(np.float32)


def bayes_fuse(p1, p2, t_o: float) -> np.ndarray:
    """Bayes fusion of two sensor grids (eqs. (4)–(5), corrected in docs/model.md, with rule 1).

    P_f = P̃1·P̃2 / (P̃1·P̃2 + (1 − P̃1)(1 − P̃2)) with P̃ = :func:`threshold`
    (P, T_o); where either P̃ is 1 the result is 1 (the paper's rule 1, which
    also settles the 0/0 case P̃ = (1, 0)). Symmetric, and ½ is neutral:
    ``bayes_fuse(p, 0.5, t) == threshold(p, t)``.

    Parameters
    ----------
    p1, p2 : array_like
        P(occupied) of each sensor's grid, broadcast together.
    t_o : float
        Threshold of eq. (4), ½ < T_o ≤ 1.

    Returns
    -------
    ndarray, float32
    """
    t1 = threshold(p1, t_o).astype(np.float64)
    t2 = threshold(p2, t_o).astype(np.float64)
    num = t1 * t2
    den = num + (1.0 - t1) * (1.0 - t2)
    certain = (t1 >= 1.0) | (t2 >= 1.0)
    # den == 0 only when one factor is 1 and the other 0: covered by rule 1.
    safe = np.where(certain | (den <= 0.0), 1.0, den)
    out = np.where(certain, 1.0, num / safe)
    return np.asarray(out, dtype=np.float32)


@cached_njit
def _combine_kernel(a, b, out, kk, tol):
    """Dempster's rule on flat ``(3N,)`` float32 arrays, with validation.

    Returns the number of invalid input triples. Branch-free (selects by
    multiplying with 0/1) and on flat arrays so LLVM vectorizes the loop:
    this is what keeps it near the memory-bandwidth bound.
    """
    one = np.float32(1.0)
    zero = np.float32(0.0)
    floor = np.float32(K_FLOOR)
    bad = 0
    for n in range(kk.shape[0]):
        ao = a[3 * n]
        ae = a[3 * n + 1]
        au = a[3 * n + 2]
        bo = b[3 * n]
        be = b[3 * n + 1]
        bu = b[3 * n + 2]
        ok = (
            (ao >= zero) & (ae >= zero) & (au >= zero) & (bo >= zero) & (be >= zero)
            & (bu >= zero) & (abs(ao + ae + au - one) <= tol) & (abs(bo + be + bu - one) <= tol)
        )  # NaN fails every comparison
        bad += np.int32(1) - np.int32(ok)
        k = ao * be + ae * bo
        no = ao * bo + ao * bu + au * bo
        ne = ae * be + ae * bu + au * be
        nu = au * bu
        tot = no + ne + nu
        # Total conflict (tot < 1e-6): Yager's rule, K goes to ignorance m_oe.
        total = np.float32(tot < floor)
        nu = nu + k * total
        tot = tot + k * total
        inv = one / tot
        out[3 * n] = no * inv
        out[3 * n + 1] = ne * inv
        out[3 * n + 2] = nu * inv
        kk[n] = k
    return bad


def _as_masses(m, name: str) -> np.ndarray:
    a = np.asarray(m)
    if a.ndim < 1 or a.shape[-1] != 3:
        raise ValueError(f"{name} must have last axis 3 (m_o, m_e, m_oe), got shape {a.shape}")
    return np.ascontiguousarray(a, dtype=np.float32)


def _first_bad(a: np.ndarray, name: str) -> str:
    s = a.sum(-1)
    bad = ~(np.all(a >= 0, axis=-1) & (np.abs(s - 1) <= MASS_TOL))
    if not np.any(bad):
        return ""
    idx = np.unravel_index(int(np.flatnonzero(bad)[0]), bad.shape)
    return (
        f"{name}{list(idx)} = {a[idx].tolist()} is not a mass: entries must be in [0, 1] and "
        f"sum to 1 within {MASS_TOL}"
    )


def check_masses(m, name: str = "masses") -> np.ndarray:
    """Validate masses (last axis 3, in [0, 1], Σ = 1 within ``MASS_TOL``); return float32."""
    a = _as_masses(m, name)
    msg = _first_bad(a, name)
    if msg:
        raise ValueError(msg)
    return a


def ds_combine(m1, m2, *, out=None, conflict_out=None) -> tuple[np.ndarray, np.ndarray]:
    """Dempster's rule between two mass arrays (eqs. (10)–(12), corrected; docs/model.md).

    K = m_o¹m_e² + m_e¹m_o²; m_o = (m_o¹m_o² + m_o¹m_oe² + m_oe¹m_o²)/(1 − K),
    m_e likewise, m_oe = m_oe¹m_oe²/(1 − K). The normaliser is computed as the
    sum of the unnormalised masses (equal to 1 − K for valid inputs) so every
    output sums to 1 up to float32 rounding.

    **Total conflict** (named rule): where that normaliser is below 1e-6
    (``K_FLOOR``; K = 1 needs m_o = 1 on one side and m_e = 1 on the other),
    Yager's rule is applied instead: the conflict K is assigned to m_oe
    (ignorance), so the result is valid, (nearly) vacuous and never NaN.
    Departure from the grids' rule: a grid update (:class:`~fusion.DSGrid`)
    *skips* a totally conflicting reading and keeps its state, because one
    reading against accumulated certainty is an outlier; here neither map is
    privileged, and skipping would have to pick a winner and break
    commutativity, so the symmetric rule "we do not know" is used.
    Commutative everywhere; associative and with the vacuous mass (0, 0, 1)
    as identity away from total conflict.

    Parameters
    ----------
    m1, m2 : array_like, shape (..., 3)
        Masses ``(m_o, m_e, m_oe)`` of the same shape; computed in float32.
    out, conflict_out : ndarray, optional
        Preallocated float32 C-contiguous outputs of shape ``(..., 3)`` and ``(...)``.

    Returns
    -------
    m : ndarray, float32, shape (..., 3)
        Combined masses.
    K : ndarray, float32, shape (...)
        Conflict of the combination.

    Raises
    ------
    ValueError
        If shapes differ, the last axis is not 3, or a triple is not a mass
        (entry outside [0, 1], NaN, or |Σ − 1| > ``MASS_TOL`` = 1e-4).

    Examples
    --------
    >>> m, k = ds_combine([0.4, 0.0, 0.6], [0.0, 0.6, 0.4])   # Murphy §11.4
    >>> round(float(k), 4), [round(float(v), 4) for v in m]
    (0.24, [0.2105, 0.4737, 0.3158])
    """
    a = _as_masses(m1, "m1")
    b = _as_masses(m2, "m2")
    if a.shape != b.shape:
        raise ValueError(f"ds_combine: mass arrays differ in shape, {a.shape} vs {b.shape}")
    lead = a.shape[:-1]
    if out is None:
        out = np.empty(a.shape, np.float32)
    elif out.shape != a.shape or out.dtype != np.float32 or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous float32 array of shape {a.shape}")
    if conflict_out is None:
        conflict_out = np.empty(lead, np.float32)
    elif (conflict_out.shape != lead or conflict_out.dtype != np.float32
          or not conflict_out.flags.c_contiguous):
        raise ValueError(f"conflict_out must be a C-contiguous float32 array of shape {lead}")
    bad = _combine_kernel(a.reshape(-1), b.reshape(-1), out.reshape(-1),
                          conflict_out.reshape(-1), np.float32(MASS_TOL))
    if bad:
        raise ValueError("ds_combine: " + (_first_bad(a, "m1") or _first_bad(b, "m2")))
    return out, conflict_out


def pignistic(m) -> np.ndarray:
    """Pignistic probability BetP(o) = m_o + m_oe/2 (Fig. 9); ½ where nothing is known."""
    a = check_masses(m, "pignistic: m")
    return (a[..., 0] + np.float32(0.5) * a[..., 2]).astype(np.float32)


def belief(m) -> np.ndarray:
    """Belief β(o) = m_o (eq. (8) corrected: sum over subsets B ⊆ {o})."""
    a = check_masses(m, "belief: m")
    return a[..., 0].copy()


def plausibility(m) -> np.ndarray:
    """Plausibility π(o) = 1 − β(e) = 1 − m_e (eq. (9) corrected)."""
    a = check_masses(m, "plausibility: m")
    return (np.float32(1.0) - a[..., 1]).astype(np.float32)
