"""Fusion of per-sensor grids: the named Bayes and Dempster-Shafer rules, and their config.

Bayes rules (:data:`BAYES_RULES`): the paper's threshold rule (:func:`threshold`,
:func:`bayes_fuse`, named ``"t_o"``) and the log-odds sum of independent
sources (:func:`logodds_fuse`, ``"logodds"``, and its reliability-weighted
form ``"weighted_logodds"``). Dempster-Shafer rules (:data:`DS_RULES`):
Dempster's rule (:func:`ds_combine`, ``"dempster"``) and Dempster's rule after
Shafer's discounting of each source (:func:`discount`,
:func:`discounted_combine`, ``"discounted"``). :class:`FusionConfig` names
the pair a :class:`~fusion.Mapper` applies; docs/model.md gives each rule's
equation and what it assumes.

Masses are arrays whose last axis is ``(m_o, m_e, m_oe)`` (any leading
shape), float32. A mass array is valid when every entry is in [0, 1] and each
triple sums to 1 within ``MASS_TOL`` = 1e-4 (float32 grids after many updates
drift by ~1e-7; user input rounded to 4 decimals still passes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .numba_cache import cached_njit

__all__ = ["BAYES_RULES", "DS_RULES", "K_FLOOR", "MASS_TOL", "SOURCES", "FusionConfig",
           "bayes_fuse", "belief", "check_masses", "check_reliability", "check_t_o", "discount",
           "discounted_combine", "ds_combine", "logodds_fuse", "pignistic", "plausibility",
           "threshold"]

#: Names of the Bayes fusion rules, :attr:`FusionConfig.bayes`.
BAYES_RULES = ("t_o", "logodds", "weighted_logodds")
#: Names of the Dempster-Shafer fusion rules, :attr:`FusionConfig.ds`.
DS_RULES = ("dempster", "discounted")
#: The sources a reliability factor is given for, in this order.
SOURCES = ("sonar", "sift")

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
    """Bayes fusion by the paper's rule "t_o" (eqs. (4)–(5), corrected in docs/model.md; rule 1).

    P_f = P̃1·P̃2 / (P̃1·P̃2 + (1 − P̃1)(1 − P̃2)) with P̃ = :func:`threshold`
    (P, T_o); where either P̃ is 1 the result is 1 (the paper's rule 1, which
    also settles the 0/0 case P̃ = (1, 0)). Symmetric, and ½ is neutral:
    ``bayes_fuse(p, 0.5, t) == threshold(p, t)``. Rule 1 lets one sensor
    above T_o overrule the other, however sure that one is of "empty";
    :func:`logodds_fuse` weighs both.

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
    """Dempster's rule between two mass arrays, rule "dempster" (eqs. (10)–(12), corrected).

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


# --------------------------------------------------------------------------- named rules


def check_reliability(alpha, name: str = "reliability") -> float:
    """Return ``alpha`` as a float, or raise ``ValueError`` unless it is a number in [0, 1].

    A reliability factor α says how far a source is trusted: 1 fully (the
    source as it is), 0 not at all (the source is ignored).
    """
    if isinstance(alpha, bool | np.bool_):
        raise ValueError(f"{name} must be a number in [0, 1], got {alpha!r}")
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in [0, 1], got {alpha!r}") from None
    if not 0.0 <= a <= 1.0:  # NaN fails too
        raise ValueError(f"{name} must be in [0, 1], got {alpha!r}")
    return a


def _check_pair(pair, name: str) -> tuple[float, float]:
    """``pair`` as two factors in [0, 1], one per source of :data:`SOURCES`, or raise."""
    if isinstance(pair, str | bytes | dict):
        vals: tuple = ()
    else:
        try:
            vals = tuple(pair)
        except TypeError:
            vals = ()
    if len(vals) != len(SOURCES):
        raise ValueError(f"{name} must be two factors ({', '.join(SOURCES)}) in [0, 1], "
                         f"got {pair!r}")
    a, b = (check_reliability(v, f"{name} of {src}") for v, src in zip(vals, SOURCES, strict=True))
    return a, b


def _check_logodds(lo, name: str) -> np.ndarray:
    a = np.asarray(lo, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite log-odds (no NaN or inf)")
    return a


def logodds_fuse(l1, l2, *, weights=(1.0, 1.0), common=0.0, bounds=None) -> np.ndarray:
    """Bayes fusion of independent sources, the log-odds sum: "logodds", "weighted_logodds".

    l = clip(w₁(l₁ − c) + w₂(l₂ − c), lo, hi) + c

    With w₁ = w₂ = 1 this is Bayes' rule for two sources that are
    independent given the cell's state: each source's evidence (its log-odds
    above what both hold in common) counted once, and the common part c once.
    c is the log-odds of the prior, logit P₀ (0 for the grids' prior ½), plus
    any evidence both inputs already contain (the robot's footprint, which a
    :class:`~fusion.Mapper` applies to every grid); without it a shared piece
    of evidence would be counted twice. Weights w in [0, 1] scale each
    source's evidence (a source trusted less moves the map less); they are
    the Bayes counterpart of Shafer's discounting, :func:`discount` (see
    docs/model.md for how far the two match).

    ``bounds`` clips the evidence part as a :class:`~fusion.BayesGrid`
    clamps its own (the grids keep l − c in [logit p_min, logit p_max]), so
    the fused map is no more confident than a grid may be and a cell
    certified free by the footprint stays at most its certified bound.

    Parameters
    ----------
    l1, l2 : array_like
        Log-odds of the two sources (e.g. ``BayesGrid.log_odds``), broadcast
        together; finite.
    weights : (float, float)
        w₁, w₂ in [0, 1]; (1, 1) is plain Bayes.
    common : float or array_like
        c, broadcast with ``l1`` and ``l2``; finite.
    bounds : (float, float), optional
        ``(lo, hi)``, lo < hi: clip the evidence part to [lo, hi]; None: no clip.

    Returns
    -------
    ndarray, float64
        The fused log-odds; P = 1/(1 + e^(−l)).

    Raises
    ------
    ValueError
        Non-finite log-odds, weights outside [0, 1], shapes that do not
        broadcast, or bad ``bounds``.

    Examples
    --------
    >>> l = logodds_fuse([math.log(4.0)], [math.log(1 / 2)])   # odds 4 and 1/2
    >>> float(np.exp(l[0]))                                    # odds multiply
    2.0
    """
    w1, w2 = _check_pair(weights, "logodds_fuse: weights")
    a = _check_logodds(l1, "logodds_fuse: l1")
    b = _check_logodds(l2, "logodds_fuse: l2")
    c = _check_logodds(common, "logodds_fuse: common")
    try:
        np.broadcast_shapes(a.shape, b.shape, c.shape)
    except ValueError:
        raise ValueError(f"logodds_fuse: shapes {a.shape}, {b.shape} and {c.shape} (common) "
                         "do not broadcast together") from None
    part = w1 * (a - c) + w2 * (b - c)
    if bounds is not None:
        try:
            lo, hi = (float(v) for v in bounds)
        except (TypeError, ValueError):
            raise ValueError(f"logodds_fuse: bounds must be two numbers (lo, hi), got "
                             f"{bounds!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"logodds_fuse: bounds must be finite with lo < hi, got {bounds!r}")
        part = np.clip(part, lo, hi)
    return part + c


def _discount(a: np.ndarray, alpha: float) -> np.ndarray:
    x = a.astype(np.float64)
    out = np.empty_like(x)
    out[..., 0] = alpha * x[..., 0]
    out[..., 1] = alpha * x[..., 1]
    # Written as in Shafer's rule, not as 1 − m_o' − m_e': α = 1 then gives
    # back m_oe bit for bit, so "discounted" at (1, 1) is "dempster" exactly.
    out[..., 2] = (1.0 - alpha) + alpha * x[..., 2]
    return out.astype(np.float32)


def discount(m, alpha: float) -> np.ndarray:
    """Shafer's discounting of a source of reliability α: m'(A) = α m(A) for A ≠ Θ.

    m'_o = α m_o, m'_e = α m_e, m'_oe = 1 − α + α m_oe: the share 1 − α of
    the belief that the source is wrong goes to ignorance. α = 1 leaves the
    masses as they are (bit for bit), α = 0 makes them vacuous (0, 0, 1),
    Dempster's identity. The result stays on the simplex, and
    BetP' = α(BetP − ½) + ½.

    Parameters
    ----------
    m : array_like, shape (..., 3)
        Masses ``(m_o, m_e, m_oe)`` (validated as :func:`check_masses` does).
    alpha : float
        Reliability in [0, 1].

    Returns
    -------
    ndarray, float32, shape (..., 3)

    Raises
    ------
    ValueError
        Invalid masses or α outside [0, 1].

    Examples
    --------
    >>> [round(float(v), 4) for v in discount([0.6, 0.1, 0.3], 0.5)]
    [0.3, 0.05, 0.65]
    """
    a = check_reliability(alpha, "discount: alpha")
    return _discount(check_masses(m, "discount: m"), a)


def discounted_combine(m1, m2, reliability=(1.0, 1.0), *, out=None,
                       conflict_out=None) -> tuple[np.ndarray, np.ndarray]:
    """Dempster's rule after Shafer's discounting of each source: the rule "discounted".

    ``ds_combine(discount(m1, α₁), discount(m2, α₂))``. With (1, 1) it is
    :func:`ds_combine` bit for bit ("dempster"); with α₂ = 0 the result is
    ``m1`` discounted by α₁ (up to float32 rounding): the second source is
    ignored. Discounting lowers the conflict K (it is α₁α₂ times the
    undiscounted K), so Yager's total-conflict rule (see :func:`ds_combine`)
    is needed only where both factors are 1.

    Parameters
    ----------
    m1, m2 : array_like, shape (..., 3)
        Masses of the two sources (sonar, SIFT), the same shape.
    reliability : (float, float)
        α₁, α₂ in [0, 1].
    out, conflict_out : ndarray, optional
        As for :func:`ds_combine`.

    Returns
    -------
    m : ndarray, float32, shape (..., 3)
    K : ndarray, float32, shape (...)
        Conflict of the discounted sources.

    Raises
    ------
    ValueError
        As :func:`ds_combine`, or a factor outside [0, 1].
    """
    a1, a2 = _check_pair(reliability, "reliability")
    x = _as_masses(m1, "m1")
    y = _as_masses(m2, "m2")
    if x.shape != y.shape:
        raise ValueError(f"discounted_combine: mass arrays differ in shape, {x.shape} vs "
                         f"{y.shape}")
    x = _discount(check_masses(x, "m1"), a1)
    y = _discount(check_masses(y, "m2"), a2)
    return ds_combine(x, y, out=out, conflict_out=conflict_out)


@dataclass(frozen=True)
class FusionConfig:
    """The rules that fuse the sonar and SIFT grids of each method, and their settings.

    Frozen and validated. The default is the paper's pair: the T_o threshold
    rule for Bayes and Dempster's rule for DS. docs/model.md states each
    rule's equation and what it assumes.

    Parameters
    ----------
    bayes : {"t_o", "logodds", "weighted_logodds"}
        ``"t_o"``: the threshold rule, eqs. (4)–(5) with rule 1
        (:func:`bayes_fuse`); one sensor above T_o makes the cell occupied
        whatever the other says. ``"logodds"``: Bayes' rule for independent
        sources, the log-odds sum (:func:`logodds_fuse`). ``"weighted_logodds"``:
        the log-odds sum with each source's evidence weighted by its
        ``reliability``.
    ds : {"dempster", "discounted"}
        ``"dempster"``: Dempster's rule (:func:`ds_combine`).
        ``"discounted"``: Dempster's rule after Shafer's discounting of each
        source by its ``reliability`` (:func:`discounted_combine`).
    t_o : float
        T_o of the ``"t_o"`` rule, ½ < T_o ≤ 1 (ignored by the others).
    reliability : (float, float)
        Reliability factors (sonar, SIFT) in [0, 1], used by
        ``"weighted_logodds"`` (as weights) and ``"discounted"`` (as α), so a
        matched pair of rules trusts the sources alike; ignored by the other
        rules. With (1, 1) "weighted_logodds" is "logodds" and "discounted"
        is "dempster".

    Raises
    ------
    ValueError
        An unknown rule name (the message lists the valid ones), a T_o
        outside (½, 1] or a factor outside [0, 1].
    """

    bayes: str = "t_o"
    ds: str = "dempster"
    t_o: float = 0.9
    reliability: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        if not isinstance(self.bayes, str) or self.bayes not in BAYES_RULES:
            raise ValueError(f"unknown Bayes fusion rule {self.bayes!r}; choose one of "
                             f"{', '.join(BAYES_RULES)}")
        if not isinstance(self.ds, str) or self.ds not in DS_RULES:
            raise ValueError(f"unknown Dempster-Shafer fusion rule {self.ds!r}; choose one of "
                             f"{', '.join(DS_RULES)}")
        object.__setattr__(self, "t_o", check_t_o(self.t_o))
        object.__setattr__(self, "reliability", _check_pair(self.reliability, "reliability"))

    @property
    def weights(self) -> tuple[float, float]:
        """Log-odds weights of the Bayes rule: ``reliability`` for weighted_logodds, else (1, 1)."""
        return self.reliability if self.bayes == "weighted_logodds" else (1.0, 1.0)

    @property
    def alphas(self) -> tuple[float, float]:
        """Discounting factors of the DS rule: ``reliability`` for "discounted", else (1, 1)."""
        return self.reliability if self.ds == "discounted" else (1.0, 1.0)

    def to_dict(self) -> dict:
        """JSON-able ``{"bayes", "ds", "t_o", "reliability"}`` (:meth:`from_dict` reads it back)."""
        return {"bayes": self.bayes, "ds": self.ds, "t_o": self.t_o,
                "reliability": list(self.reliability)}

    @classmethod
    def from_dict(cls, data) -> FusionConfig:
        """Build a config from :meth:`to_dict`'s form; missing keys take the defaults.

        Raises
        ------
        ValueError
            Not a mapping, an unknown key (the message lists the known ones)
            or a value the config refuses.
        """
        if not isinstance(data, dict):
            raise ValueError(f"fusion settings must be an object, got {type(data).__name__}")
        known = ("bayes", "ds", "t_o", "reliability")
        unknown = sorted(str(k) for k in data if k not in known)
        if unknown:
            raise ValueError(f"unknown fusion setting(s) {', '.join(unknown)}; known: "
                             f"{', '.join(known)}")
        return cls(**data)

    def describe(self) -> str:
        """One line naming both rules and the settings they use."""
        rel = ", ".join(f"{s} {a:g}" for s, a in zip(SOURCES, self.reliability, strict=True))
        bayes = {"t_o": f"t_o (T_o = {self.t_o:g})", "logodds": "logodds",
                 "weighted_logodds": f"weighted_logodds (weights {rel})"}[self.bayes]
        ds = {"dempster": "dempster", "discounted": f"discounted (reliability {rel})"}[self.ds]
        return f"Bayes {bayes}; DS {ds}"
