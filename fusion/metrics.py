"""How good is a map: scores of a probability grid against a ground-truth occupancy grid.

The metrics are those ``sonarsift reproduce``, ``sonarsift bench`` and the
env report, computed over the *observed* cells only, so a map is judged on
what its sensors saw, and ``coverage`` says how much that was. They are not
paper equations (the paper compares maps by eye); see ``docs/benchmarks.md``
for how to read them. :func:`map_metrics` scores one map; :func:`score_mapper`
scores every map variant of a :class:`~fusion.Mapper` the same way.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["map_metrics", "score_mapper"]

# The map variants of a Mapper are named {method}_{sensors}.
_METHODS = ("bayes", "ds")
_SENSORS = ("sonar", "sift", "fused")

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


def _ds_layers(mapper, sensors: str) -> tuple[np.ndarray, np.ndarray]:
    """DS masses (H, W, 3) and accumulated conflict (H, W) of one DS grid of ``mapper``."""
    if sensors == "fused":
        masses, k = mapper.ds_fused()
        return np.asarray(masses), np.asarray(k)
    grid = mapper.ds_sonar if sensors == "sonar" else mapper.ds_sift
    return np.asarray(grid.masses), np.asarray(grid.conflict)


def score_mapper(
    mapper,
    truth: np.ndarray,
    *,
    maps: Mapping[str, np.ndarray] | None = None,
    sensors: Sequence[str] = _SENSORS,
    cells: Mapping[str, np.ndarray] | None = None,
) -> dict[str, dict[str, float]]:
    """Score every map variant ``{method}_{sensors}`` of a Mapper against the ground truth.

    Each variant gets :func:`map_metrics` over its sensor set's cells, with
    ``free_space = ~truth``; DS variants add ``mean_ignorance`` (mean m(o,e))
    and ``mean_conflict`` (mean accumulated conflict K) over the same cells,
    NaN where there is none.

    Parameters
    ----------
    mapper : fusion.Mapper
    truth : (H, W) bool
        Ground-truth occupancy on the mapper's grid.
    maps : mapping, optional
        ``mapper.maps()`` when the caller has it already (it is computed
        otherwise); only the variants scored are read.
    sensors : sequence of str, default ("sonar", "sift", "fused")
        The sensor sets to score.
    cells : mapping, optional
        ``{sensor set: (H, W) bool}``, the cells each sensor set is scored
        over; it must name every set in ``sensors``. Default
        ``mapper.observed(sensors)``: a map is judged on what its sensors saw.

    Returns
    -------
    dict
        ``{name: metrics}``, names in the order bayes then ds, each over
        ``sensors`` in the order given; metrics as :func:`map_metrics`
        returns them (floats), plus the DS extras.

    Raises
    ------
    ValueError
        An unknown sensor set, ``cells`` missing one, or (from
        :func:`map_metrics`) masks that do not fit the maps.
    """
    sensors = tuple(sensors)
    if not sensors or any(s not in _SENSORS for s in sensors):
        raise ValueError(f"score_mapper: sensors must be some of {_SENSORS}, got {sensors!r}")
    if cells is not None:
        missing = [s for s in sensors if s not in cells]
        if missing:
            raise ValueError(f"score_mapper: cells has no mask for {missing}")
    truth = np.asarray(truth, dtype=bool)
    maps = mapper.maps() if maps is None else maps
    if cells is None:
        masks = {s: np.asarray(mapper.observed(s), dtype=bool) for s in sensors}
    else:
        masks = {s: _bool_grid(cells[s], f"cells[{s!r}]", truth.shape) for s in sensors}
    out: dict[str, dict[str, float]] = {}
    for method in _METHODS:
        for s in sensors:
            key = f"{method}_{s}"
            mask = masks[s]
            m = map_metrics(maps[key], truth, mask, free_space=~truth)
            entry = {k: float(v) for k, v in m.items()}
            if method == "ds":
                masses, k = _ds_layers(mapper, s)
                if mask.any():
                    entry["mean_ignorance"] = float(masses[..., 2][mask].mean())
                    entry["mean_conflict"] = float(k[mask].mean())
                else:
                    entry["mean_ignorance"] = float("nan")
                    entry["mean_conflict"] = float("nan")
            out[key] = entry
    return out
