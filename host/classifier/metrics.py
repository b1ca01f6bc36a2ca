"""Metrics of ``rigloop train`` (``rigloop.classifier.train``): classification scores, accuracy
near formation boundaries, the causal majority-vote smoother the firmware will run, and
the detection latency after a formation change.

Arrays are 1-D and aligned row for row: ``y`` labels (any hashable, usually ``str``),
``groups`` the run id of each row, ``t_end`` the window's end time in seconds (the
moment the firmware has the window's decision).  Rows may come in any order; every
sequence function orders each run by ``t_end`` itself and returns results in the input
order.
"""
from __future__ import annotations

from collections import Counter, deque

import numpy as np


def _rnd(x, nd=6):
    return None if x is None else round(float(x), nd)


def classification_metrics(y_true, y_pred, labels=None) -> dict:
    """Accuracy, macro-F1, per-class recall, support and the confusion matrix.

    ``labels`` fixes the classes and their order in the confusion matrix (default: the
    sorted union of truth and prediction).  Macro-F1 averages over the classes present
    in the truth or the prediction (scikit-learn's default); a class absent from the
    truth has recall ``None``.  Matrix rows are the truth, columns the prediction."""
    from sklearn.metrics import confusion_matrix, f1_score
    y_true = np.asarray(y_true)
    y_pred = np.asarray(y_pred)
    if labels is None:
        labels = sorted(set(y_true.tolist()) | set(y_pred.tolist()))
    labels = list(labels)
    n = len(y_true)
    if n == 0:
        return {"n": 0, "accuracy": None, "macro_f1": None, "per_class_recall": {str(c): None for c in labels},
                "support": {str(c): 0 for c in labels}, "confusion": {"labels": [str(c) for c in labels],
                                                                      "matrix": [[0] * len(labels) for _ in labels]}}
    cm = confusion_matrix(y_true, y_pred, labels=labels)
    sup = cm.sum(axis=1)
    rec = {str(c): (_rnd(cm[i, i] / sup[i]) if sup[i] else None) for i, c in enumerate(labels)}
    present = sorted(set(y_true.tolist()) | set(y_pred.tolist()))
    return {
        "n": int(n),
        "accuracy": _rnd(np.mean(y_true == y_pred)),
        "macro_f1": _rnd(f1_score(y_true, y_pred, labels=present, average="macro", zero_division=0)),
        "per_class_recall": rec,
        "support": {str(c): int(s) for c, s in zip(labels, sup)},
        "confusion": {"labels": [str(c) for c in labels], "matrix": cm.astype(int).tolist()},
    }


def boundary_accuracy(y_true, y_pred, boundary_dt_s, within_s: float = 1.0) -> dict:
    """Accuracy over the windows whose centre is within ``within_s`` seconds of a
    formation change (``|boundary_dt_s| <= within_s``; NaN = no change in the run, never
    counted).  ``{"boundary_accuracy": acc or None, "boundary_n_windows": n}``."""
    y_true = np.asarray(y_true)
    y_pred = np.asarray(y_pred)
    dt = np.asarray(boundary_dt_s, dtype=np.float64)
    sel = np.isfinite(dt) & (np.abs(dt) <= within_s)
    n = int(sel.sum())
    return {"boundary_accuracy": _rnd(np.mean(y_true[sel] == y_pred[sel])) if n else None,
            "boundary_n_windows": n}


CONF_EDGES = (0.0, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)


def confidence_calibration(y_true, y_pred, conf, edges=CONF_EDGES) -> list:
    """Accuracy of the decisions by the model's confidence ``conf`` (its top-class
    probability, 0..1): one row per bin ``[lo, hi)`` (the last bin includes ``hi``):
    ``{"lo", "hi", "n", "accuracy"}``, accuracy ``None`` for an empty bin.  What a
    consumer of the decisions needs to set a confidence threshold (the auto-driller's
    ``min_conf``)."""
    y_true = np.asarray(y_true)
    y_pred = np.asarray(y_pred)
    conf = np.asarray(conf, dtype=np.float64)
    out = []
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        last = i == len(edges) - 2
        sel = (conf >= lo) & ((conf <= hi) if last else (conf < hi))
        n = int(sel.sum())
        out.append({"lo": lo, "hi": hi, "n": n,
                    "accuracy": _rnd(np.mean(y_true[sel] == y_pred[sel])) if n else None})
    return out


def _run_orders(groups, t_end):
    """Row indices of each run in time order, runs in order of first appearance."""
    groups = np.asarray(groups)
    t_end = np.asarray(t_end, dtype=np.float64)
    order = np.lexsort((t_end, groups))
    g = groups[order]
    cut = np.flatnonzero(g[1:] != g[:-1]) + 1
    return np.split(order, cut) if len(order) else []


def smooth_causal(y_pred, groups, t_end, n: int) -> np.ndarray:
    """Majority vote over the last ``n`` decisions of the same run, in time order
    (causal: the output at a window depends only on that window and earlier ones of
    its run, as the firmware will do it).  Ties go to the most recent of the tied
    labels; fewer than ``n`` decisions at a run's start vote over what there is.
    ``n <= 1`` returns a copy."""
    y_pred = np.asarray(y_pred)
    out = y_pred.copy()
    if n <= 1:
        return out
    for idx in _run_orders(groups, t_end):
        last: deque = deque()
        cnt: Counter = Counter()
        for i in idx:
            v = y_pred[i]
            last.append(v)
            cnt[v] += 1
            if len(last) > n:
                old = last.popleft()
                cnt[old] -= 1
            best = max(cnt.values())
            for w in reversed(last):          # newest first: ties -> most recent
                if cnt[w] == best:
                    out[i] = w
                    break
    return out


def detection_latency(y_true, y_pred, groups, t_end, window_s: float, stable: int = 1) -> dict:
    """Detection latency after each formation change.

    In each run (rows in time order) a change is a window ``i`` whose true label
    differs from the previous window's; the change time is that window's centre,
    ``t_end[i] - window_s / 2``.  It is detected at the first window ``j >= i`` that
    starts ``stable`` consecutive decisions equal to the new label, all before the next
    change (or the run's end); the latency is ``t_end[j]`` (the decision exists when
    its window ends) minus the change time, so a change caught by its own window
    scores ``window_s / 2``.  Otherwise the change is missed (not in the latency
    statistics).  Returns ``latency_s_median``, ``latency_s_p95`` (linear percentile),
    ``latency_s_max``, ``n_changes``, ``n_missed``, ``stable`` and ``changes`` (one
    record per change: run, t_change_s, from, to, latency_s or None)."""
    y_true = np.asarray(y_true)
    y_pred = np.asarray(y_pred)
    groups = np.asarray(groups)
    t_end = np.asarray(t_end, dtype=np.float64)
    stable = max(1, int(stable))
    lat = []
    recs = []
    missed = 0
    for idx in _run_orders(groups, t_end):
        yt = y_true[idx]
        yp = y_pred[idx]
        te = t_end[idx]
        ch = (np.flatnonzero(yt[1:] != yt[:-1]) + 1).tolist()
        bounds = ch + [len(idx)]
        for c, end in zip(ch, bounds[1:]):
            new = yt[c]
            ok = yp[c:end] == new
            found = None
            for j in range(0, end - c - stable + 1):
                if ok[j:j + stable].all():
                    found = c + j
                    break
            tc = te[c] - window_s / 2.0
            if found is None:
                missed += 1
                L = None
            else:
                L = float(te[found] - tc)
                lat.append(L)
            recs.append({"run": groups[idx[0]].item() if hasattr(groups[idx[0]], "item") else groups[idx[0]],
                         "t_change_s": _rnd(tc), "from": str(yt[c - 1]), "to": str(new), "latency_s": _rnd(L)})
    a = np.asarray(lat)
    return {"latency_s_median": _rnd(np.median(a)) if len(a) else None,
            "latency_s_p95": _rnd(np.percentile(a, 95)) if len(a) else None,
            "latency_s_max": _rnd(a.max()) if len(a) else None,
            "n_changes": len(recs), "n_missed": missed, "stable": stable, "changes": recs}
