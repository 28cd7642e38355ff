"""Scores of every method's rankings: DBA per scenario and pooled, L1 top-1/2, L2 top-k and the
L2 power-loss percentiles (the paper's Tables I-III), mean and standard deviation over runs."""

from __future__ import annotations

import numpy as np

from meshtwin.benchmark.methods import MethodRankings
from meshtwin.benchmark.protocol import BenchmarkData

__all__ = ["dba_by_condition", "score_method", "score_methods"]


def _stats(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    return float(a.mean()), float(a.std())


def score_method(data: BenchmarkData, rankings: MethodRankings) -> dict:
    """The table cells of one method.

    Returns
    -------
    dict
        ``dba``, ``dba_std`` ({scenario name or "overall": x}), ``l1_accuracy``,
        ``l1_accuracy_std`` ({"top1", "top2"}), ``l2_topk_accuracy`` ({"top1".."top3"}) and
        ``l2_power_loss_db`` ({scenario: {"p50": [t1, t2, t3], "p95": [...]}}), means over the
        runs.
    """
    from meshtwin.tasks import evaluate_rankings

    l1p, l2p = data.l1.patterns, data.l2.patterns
    powers, groups = data.powers_test, data.groups
    names = {s.short: s.name for s in data.scenarios}
    scores = [evaluate_rankings(r.l2, r.l1, powers, l1p, l2p, groups) for r in rankings.runs]
    cell: dict = {"dba": {}, "dba_std": {}}
    for g in [*names, "overall"]:
        key = names.get(g, g)
        cell["dba"][key], cell["dba_std"][key] = _stats([sc["dba"][g] for sc in scores])
    t1 = _stats([sc["l1_top1"] for sc in scores])
    t2 = _stats([sc["l1_top2"] for sc in scores])
    cell["l1_accuracy"] = {"top1": t1[0], "top2": t2[0]}
    cell["l1_accuracy_std"] = {"top1": t1[1], "top2": t2[1]}
    cell["l2_topk_accuracy"] = {
        f"top{k}": _stats([sc[f"l2_top{k}"] for sc in scores])[0] for k in (1, 2, 3)
    }
    per = {}
    for short, name in names.items():
        sel = groups == short
        cells = [
            evaluate_rankings(r.l2[sel], r.l1[sel], powers[sel], l1p, l2p)["l2_power_loss_db"]
            for r in rankings.runs
        ]
        per[name] = {
            q: [float(np.mean([c[q][k] for c in cells])) for k in range(3)] for q in ("p50", "p95")
        }
    cell["l2_power_loss_db"] = per
    return cell


def score_methods(data: BenchmarkData, rankings: list[MethodRankings]) -> dict:
    """Every method's cells, gathered per table: ``{table: {method: cell}}`` (tables as in
    :func:`score_method`)."""
    tables = (
        "dba",
        "dba_std",
        "l1_accuracy",
        "l1_accuracy_std",
        "l2_power_loss_db",
        "l2_topk_accuracy",
    )
    out: dict = {t: {} for t in tables}
    for r in rankings:
        cell = score_method(data, r)
        for t in tables:
            out[t][r.name] = cell[t]
    return out


def dba_by_condition(
    data: BenchmarkData, rankings: list[MethodRankings], conditions: dict | None
) -> dict:
    """DBA of each method on the test samples of each condition (mean over runs).

    Parameters
    ----------
    data : BenchmarkData
    rankings : list of MethodRankings
    conditions : dict of str -> ndarray of bool, shape (num_test,), or None
        :func:`meshtwin.benchmark.conditions.sample_conditions`; None (real data) gives {}.

    Returns
    -------
    dict
        ``{method: {condition: DBA or None}}`` (None where no test sample has the condition).
    """
    from meshtwin.metrics import best_beam, dba_score

    if conditions is None:
        return {}
    truth = best_beam(data.powers_test)
    out = {}
    for r in rankings:
        cell = {}
        for name, mask in conditions.items():
            sel = mask & (truth >= 0)
            cell[name] = (
                None
                if not sel.any()
                else float(np.mean([dba_score(run.l2[sel, :3], truth[sel]) for run in r.runs]))
            )
        out[r.name] = cell
    return out
