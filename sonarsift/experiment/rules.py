"""One survey's fused maps under every fusion rule, scored, and their summary over a bench.

Every fusion rule is computed cell by cell from the per-sensor grids
(:meth:`fusion.Mapper.with_fusion`), so the fused map of each rule costs one
pass over the grid and the rules are compared on the very same measurements:
no second survey, no noise between them. ``reproduce`` writes these scores to
``metrics.json["fusion_rules"]``; ``bench`` writes them to each task's
``info.fusion_rules`` and summarises them in ``summary.json["fusion_rules"]``
(docs/benchmarks.md). The rows of ``bench`` (and everything planned or
driven) keep the run's own rules.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["REFERENCE_RULES", "RULE_METRICS", "check_rule_scores", "rule_names",
           "score_fusion_rules", "summarize_rules"]

#: Map metrics summarised per rule (all of ``fusion.map_metrics`` is recorded).
RULE_METRICS = ("brier", "cross_entropy", "auc", "balanced_accuracy", "iou_occupied")
#: The paper's rule of each method: the other rules are paired against it.
REFERENCE_RULES = {"bayes": "t_o", "ds": "dempster"}


def rule_names() -> dict[str, tuple[str, ...]]:
    """Return the rule names of each method: ``{"bayes": BAYES_RULES, "ds": DS_RULES}``."""
    from ..fusion.combine import BAYES_RULES, DS_RULES

    return {"bayes": BAYES_RULES, "ds": DS_RULES}


def score_fusion_rules(mapper, truth: np.ndarray) -> dict[str, dict[str, dict[str, float]]]:
    """Score the fused map of each method under every rule, on the same survey.

    Each rule takes the mapper's other settings (T_o, the reliability
    factors), so ``weighted_logodds`` and ``discounted`` use the run's
    factors and equal ``logodds`` and ``dempster`` at (1, 1).

    Parameters
    ----------
    mapper : fusion.Mapper
        The survey's mapper (its grids are read, never changed).
    truth : (H, W) bool
        Ground-truth occupancy on the mapper's grid.

    Returns
    -------
    dict
        ``{"bayes": {rule: metrics}, "ds": {rule: metrics}}``, metrics as
        ``fusion.score_mapper`` gives them for ``bayes_fused`` / ``ds_fused``
        (scored over the cells either sensor observed).
    """
    import dataclasses

    from .. import fusion

    out: dict[str, dict[str, dict[str, float]]] = {}
    for method, names in rule_names().items():
        out[method] = {}
        for rule in names:
            cfg = dataclasses.replace(mapper.fusion, **{method: rule})
            scores = fusion.score_mapper(mapper.with_fusion(cfg), truth, sensors=("fused",))
            out[method][rule] = scores[f"{method}_fused"]
    return out


def check_rule_scores(value) -> str:
    """Say what is wrong with a recorded ``fusion_rules`` object; "" when it is well formed.

    Well formed: an object whose keys are among "bayes" and "ds", each an
    object keyed by that method's rule names, each an object of metric
    names to numbers or null.
    """
    if not isinstance(value, Mapping):
        return f"'fusion_rules' is {type(value).__name__}, not an object"
    names = rule_names()
    for method, rules in value.items():
        if method not in names:
            return f"'fusion_rules' has unknown method {method!r}"
        if not isinstance(rules, Mapping):
            return f"'fusion_rules.{method}' is not an object"
        for rule, metrics in rules.items():
            if rule not in names[method]:
                return f"'fusion_rules.{method}' has unknown rule {rule!r}"
            if not isinstance(metrics, Mapping):
                return f"'fusion_rules.{method}.{rule}' is not an object"
            for k, v in metrics.items():
                if not (v is None or (isinstance(v, int | float) and not isinstance(v, bool))):
                    return f"'fusion_rules.{method}.{rule}.{k}' is {v!r}, not a number or null"
    return ""


def _num(v) -> float:
    if v is None or isinstance(v, bool):
        return float("nan")
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def summarize_rules(infos: Sequence[Mapping]) -> list[dict]:
    """Per method, rule and metric: mean over tasks and paired difference to the paper's rule.

    Parameters
    ----------
    infos : sequence of mapping
        Each task's ``info``; tasks without ``fusion_rules`` (results of an
        older sonarsift) are left out, and ``n`` says how many counted.

    Returns
    -------
    list of dict
        ``method``, ``rule``, ``metric``, ``n``, ``mean``, ``ci_low``,
        ``ci_high`` (95 % t interval over tasks), and ``diff``,
        ``diff_ci_low``, ``diff_ci_high``, ``p_value``: the paired
        difference rule − reference rule (:data:`REFERENCE_RULES`, same task)
        with its interval and a Wilcoxon signed-rank p-value (1 where every
        difference is 0, NaN below 2 pairs).
    """
    from .compare import mean_ci, wilcoxon_test

    scored = [i["fusion_rules"] for i in infos
              if isinstance(i, Mapping) and isinstance(i.get("fusion_rules"), Mapping)]
    out = []
    for method, names in rule_names().items():
        ref = REFERENCE_RULES[method]
        for rule in names:
            for metric in RULE_METRICS:
                vals, diffs = [], []
                for fr in scored:
                    per = fr.get(method, {})
                    v = _num(per.get(rule, {}).get(metric))
                    r = _num(per.get(ref, {}).get(metric))
                    if math.isfinite(v):
                        vals.append(v)
                        if math.isfinite(r):
                            diffs.append(v - r)
                mean, lo, hi = mean_ci(vals)
                dmean, dlo, dhi = mean_ci(diffs)
                p = wilcoxon_test(diffs) if len(diffs) >= 2 else float("nan")
                out.append({"method": method, "rule": rule, "metric": metric, "n": len(vals),
                            "mean": mean, "ci_low": lo, "ci_high": hi, "diff": dmean,
                            "diff_ci_low": dlo, "diff_ci_high": dhi, "p_value": p})
    return out
