"""How good is a map: scores of a probability grid against a ground-truth occupancy grid.

The metrics are those ``sonarsift reproduce`` and ``sonarsift bench``
report, computed over the *observed* cells only, so a map is judged on
what its sensors saw, and ``coverage`` says how much that was. They are not
paper equations (the paper compares maps by eye); see ``docs/benchmarks.md``
for how to read them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["map_metrics"]

# Probabilities are clipped into [P_CLIP, 1 - P_CLIP] for the cross-entropy,
# so a confident wrong cell costs -log(1e-6) ≈ 13.8 nats, not infinity.
P_CLIP = 1e-6


def _bool_grid(arr, name: str, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(arr)
    if arr.shape != shape:
        raise ValueError(f"map_metrics: {name} has shape {arr.shape}, prob has {shape}")
    if arr.dtype == bool:
        return arr
    if arr.dtype.kind not in "iuf" or not np.all(np.isin(arr, (0, 1))):
        raise ValueError(f"map_metrics: {name} must be bool (or only 0/1), got dtype {arr.dtype}")
    return arr.astype(bool)


def map_metrics(
    prob: np.ndarray,
    truth: np.ndarray,
    observed: np.ndarray | None = None,
    *,
    free_space: np.ndarray | None = None,
) -> dict[str, float]:
    """Score a map ``prob`` = P(occupied) against the ground truth, over the observed cells.

    Parameters
    ----------
    prob : (H, W) array_like of float
        P(occupied) per cell, in [0, 1]. NaN (or anything) is allowed in
        cells outside ``observed``; NaN in an observed cell is an error.
    truth : (H, W) bool
        Ground truth: True where occupied.
    observed : (H, W) bool, optional
        Cells to score (e.g. ``Mapper.observed("fused")``); default every cell.
    free_space : (H, W) bool, optional
        The free space ``coverage`` is a share of; default ``~truth``. Pass
        the reachable free space to leave out sealed voids.

    Returns
    -------
    dict
        Over the n observed cells with truth y ∈ {0, 1}:

        ``"brier"``
            mean (p − y)²; 0 for a perfect map, 0.25 for an all-½ map.
        ``"cross_entropy"``
            mean −[y ln p + (1 − y) ln(1 − p)] in nats, p clipped to
            [1e-6, 1 − 1e-6].
        ``"auc"``
            ROC AUC: the probability that a random occupied cell scores
            above a random free one, ties counting ½ (Mann–Whitney U from
            average ranks). NaN when the observed cells hold only one class.
        ``"balanced_accuracy"``
            ½(TPR + TNR) with "occupied" predicted where p > 0.5. NaN when
            only one class is observed.
        ``"iou_occupied"``
            |{p > 0.5} ∩ {y}| / |{p > 0.5} ∪ {y}|; NaN when both are empty.
        ``"coverage"``
            |observed ∩ free_space| / |free_space| (over the whole grid);
            NaN when ``free_space`` is empty.
        ``"n_observed"``
            n, as a float like the others (JSON-friendly).

        With no observed cell, every score is NaN and coverage is 0.

    Raises
    ------
    ValueError
        Shapes differ, masks are not bool, or observed cells have NaN or
        values outside [0, 1].

    Examples
    --------
    >>> truth = np.array([[True, False], [False, False]])
    >>> m = map_metrics(np.full((2, 2), 0.5), truth)
    >>> m["brier"], m["auc"], m["coverage"]
    (0.25, 0.5, 1.0)
    """
    p_all = np.asarray(prob)
    if p_all.dtype.kind not in "biuf":
        raise ValueError(f"map_metrics: prob must be numeric, got dtype {p_all.dtype}")
    p_all = p_all.astype(np.float64)
    shape = p_all.shape
    y_all = _bool_grid(truth, "truth", shape)
    obs = np.ones(shape, bool) if observed is None else _bool_grid(observed, "observed", shape)
    free = ~y_all if free_space is None else _bool_grid(free_space, "free_space", shape)

    p = p_all[obs]
    y = y_all[obs]
    if np.isnan(p).any():
        raise ValueError("map_metrics: prob has NaN in observed cells")
    if p.size and (p.min() < 0.0 or p.max() > 1.0):
        raise ValueError("map_metrics: prob must lie in [0, 1] in observed cells")

    n = int(p.size)
    n_free = int(free.sum())
    coverage = float((obs & free).sum() / n_free) if n_free else float("nan")
    nan = float("nan")
    out = {
        "brier": nan,
        "cross_entropy": nan,
        "auc": nan,
        "balanced_accuracy": nan,
        "iou_occupied": nan,
        "coverage": coverage,
        "n_observed": float(n),
    }
    if n == 0:
        return out

    yf = y.astype(np.float64)
    out["brier"] = float(np.mean((p - yf) ** 2))
    pc = np.clip(p, P_CLIP, 1.0 - P_CLIP)
    out["cross_entropy"] = float(-np.mean(yf * np.log(pc) + (1.0 - yf) * np.log1p(-pc)))

    n_pos = int(y.sum())
    n_neg = n - n_pos
    pred = p > 0.5
    if n_pos and n_neg:
        # Mann–Whitney: AUC = (R₊ − n₊(n₊+1)/2) / (n₊ n₋), R₊ the rank sum of
        # occupied cells with tied scores given their average rank.
        # Imported here: scipy.stats is slow to import, and most users of
        # fusion never score a map.
        from scipy.stats import rankdata

        ranks = rankdata(p, method="average")
        u = ranks[y].sum() - n_pos * (n_pos + 1) / 2.0
        out["auc"] = float(u / (n_pos * n_neg))
        tpr = (pred & y).sum() / n_pos
        tnr = (~pred & ~y).sum() / n_neg
        out["balanced_accuracy"] = float(0.5 * (tpr + tnr))
    union = int((pred | y).sum())
    if union:
        out["iou_occupied"] = float((pred & y).sum() / union)
    return out
