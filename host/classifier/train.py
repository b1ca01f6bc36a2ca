"""``rigloop train``: train and evaluate the on-bit classifiers (formation and
dysfunction, optionally severity) on a dataset of firmware feature windows from HIL
runs (``rigloop dataset``) or a labelled CSV, split by run, never by random rows.

Dataset: a directory holding ``windows.parquet`` (or ``windows.csv``) and
``meta.json``, or a ``.parquet`` / ``.csv`` file (its sibling ``meta.json`` is read when
present).  One row per 0.512 s feature window of one run; columns ``run``, ``split``
(train/test: the campaign holds out whole runs, with rock columns and seeds never used
in training), ``t_s`` (window end, s), ``formation``, ``dysfunction``, ``drilling``,
``boundary_dt_s`` (signed time from the window centre to the nearest formation change,
NaN if none; computed from the labels when the column is absent) and the firmware
features ``f_<name>`` (integers, in firmware order); optional ``seed``, ``column``,
``window``, ``depth_m``, ``severity``.

Tasks: ``formation`` on drilling windows whose formation is not ``above_rock`` (the
bit is in rock); ``dysfunction`` (none|stick_slip|whirl|bounce) and ``severity``
(none|mild|severe) on every window.

Selection and evaluation: grouped cross-validation over the training runs
(StratifiedGroupKFold, runs never split between folds) scores every model x feature-set
candidate; the best mean macro-F1 is refitted on all training runs and evaluated once on
the held-out test runs.  Exit codes: 0 trained and reported; 1 a ``--require``
threshold not met; 2 bad input.
"""
from __future__ import annotations

import json
import math
import operator
import re
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rigloop.firmware_tools import paths
from rigloop.classifier import metrics as TM
from rigloop.io import tables

WINDOW_S = 0.512
SEED = 0
N_JOBS = 2                     # the machine's cores; never more
# forest (--trees, --depth, --max-features, --min-leaf): the exported tables must fit the bit's memory
FOREST_DEFAULT: dict[str, Any] = {"n_estimators": 40, "max_depth": 12, "max_features": 0.4, "min_samples_leaf": 2}
FOREST = dict(FOREST_DEFAULT)   # in force: set from the command line by each run_train

# ---- firmware feature names, from the firmware itself (tx_features, tx_sensors)
_TF = paths.firmware_module("tx_features", "shorthop_tx")
DRILL_NAMES = tuple(_TF.DRILL_NAMES)
STAT_NAMES = tuple(_TF.STAT_NAMES)
SLOT_NAMES = tuple(c[0] for c in paths.firmware_module("tx_sensors", "shorthop_tx").CHANNELS) + ("latmag",)
# never features: counters and status words (bookkeeping, not physics)
BOOKKEEPING = ("window", "status", "sat_mask", "sat_count")
# the firmware's own rule-based severity outputs: not for the formation task; optional
# for dysfunction/severity (--no-sev-features)
SEV_FEATURES = ("sev_stickslip", "sev_whirl", "sev_bounce", "sev_shock")
# 'dynamic': cheap for the bit.  The drilling block (one or two passes per channel:
# means, min/max, std for lat_rms/ax_rms/wob_cv/torque_cv; whirl_* use the lateral
# pair's complex FFT, which the whirl indicator needs anyway) and the cheap
# per-channel statistics.  Left out: domf/peakp and ax_fmean/ax_fperrev (every other slot's FFT),
# entropy (a 32-bin histogram pass), iqr (histogram refinement: several passes), and
# the higher moments / derived ones (var = std**2, energy = rms**2, skew, kurt, mad).
DYNAMIC_DRILL = ("wob_mean", "wob_min", "wob_min_ratio", "wob_low_frac", "torque_mean", "rpm_mean",
                 "rpm_min", "rpm_max", "ssi", "lat_rms", "lat_peak", "ax_rms", "whirl_frac", "whirl_freq",
                 "wob_cv", "torque_cv", "bit_mu", "cv_ratio", "ax_per_wob")
DYNAMIC_STATS = ("mean", "rms", "std", "max", "min")

REQUIRED = ("run", "split", "t_s", "formation", "dysfunction", "drilling")
OPTIONAL_STR = ("column", "severity")
NOT_ROCK = "above_rock"
TASKS = ("formation", "dysfunction", "severity")
MODELS = ("forest", "tree", "mlp", "lda", "logreg")
IMBALANCE = {
    "forest": "class_weight='balanced' (weights inversely proportional to the class counts)",
    "tree": "class_weight='balanced'",
    "logreg": "class_weight='balanced'",
    "mlp": "balanced sample weights (sklearn compute_sample_weight('balanced')) passed to fit",
    "lda": "uniform class priors (priors = 1/n_classes: the balanced decision rule)",
}


class InputError(Exception):
    """Bad input: the CLI exits 2 with this message."""


# ------------------------------------------------------------------ dataset
@dataclass
class Dataset:
    """The windows of a dataset, row-aligned arrays.

    ``X`` (n, n_features) int64 (float64 only when a CSV has non-integer features),
    ``feature_names`` without the ``f_`` prefix, ``run`` (groups), ``split``
    ('train'/'test'), ``t_s`` window end (s), ``boundary_dt_s`` (s, NaN: no change),
    label arrays of str, ``drilling`` bool, ``meta`` the meta.json dict (or {})."""
    path: Path
    X: np.ndarray
    feature_names: list
    run: np.ndarray
    split: np.ndarray
    t_s: np.ndarray
    boundary_dt_s: np.ndarray
    formation: np.ndarray
    dysfunction: np.ndarray
    drilling: np.ndarray
    severity: np.ndarray | None = None
    seed: np.ndarray | None = None
    column: np.ndarray | None = None
    window: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    window_s: float = WINDOW_S
    boundary_from_labels: bool = False

    @property
    def schema_hash(self):
        return self.meta.get("schema_hash")

    def __len__(self):
        return len(self.run)


def _strings(tab, name, path) -> np.ndarray:
    c = tab.column(name)
    if c.null_count:
        raise InputError(f"{path}: column {name!r} has {c.null_count} empty values; label every row")
    return np.array([str(v) for v in c.to_pylist()], dtype=object).astype(str)


def _boundary_from_labels(run, t_s, formation, window_s):
    """Signed time from each window centre to the nearest formation change of its
    run, a change placed midway between the centres of the two windows around it."""
    out = np.full(len(run), np.nan)
    for idx in TM._run_orders(run, t_s):
        c = t_s[idx] - window_s / 2.0
        f = formation[idx]
        k = np.flatnonzero(f[1:] != f[:-1])
        if not len(k):
            continue
        tc = (c[k] + c[k + 1]) / 2.0
        d = tc[None, :] - c[:, None]
        out[idx] = d[np.arange(len(idx)), np.abs(d).argmin(axis=1)]
    return out


def _read_table(path: Path):
    """The whole table (pyarrow), through ``rigloop.io.tables.read_arrow``."""
    try:
        return tables.read_arrow(path)
    except tables.TableError as e:
        raise InputError(str(e)) from e


def _dataset_files(path: Path) -> tuple:
    """(windows table file, meta.json path or None) of a dataset directory or file."""
    if path.is_dir():
        for name in ("windows.parquet", "windows.csv"):
            if (path / name).is_file():
                return path / name, path / "meta.json"
        raise InputError(f"{path}: no windows.parquet or windows.csv in this directory "
                         "(make one with `rigloop dataset`)")
    if path.is_file():
        if path.suffix.lower() not in (".parquet", ".csv"):
            raise InputError(f"{path}: give a dataset directory, a .parquet or a .csv file")
        return path, path.with_name("meta.json")
    raise InputError(f"{path}: no such file or directory")


def _read_meta(meta_path: Path | None) -> dict:
    """meta.json as a dict ({} when absent)."""
    if meta_path is None or not meta_path.is_file():
        return {}
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as e:
        raise InputError(f"{meta_path}: not JSON ({e})") from e
    if not isinstance(meta, dict):
        raise InputError(f"{meta_path}: expected a JSON object")
    return meta


def _feature_columns(names: list, file: Path, meta: dict, meta_path: Path | None) -> list:
    """The ``f_`` columns in firmware order (meta.json's feature_names when given); checks
    the required columns and duplicate names."""
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"{file}: duplicate column names {', '.join(dup)}; every column needs its own name")
    fcols = [n for n in names if n.startswith("f_")]
    missing = [c for c in REQUIRED if c not in names]
    if missing or not fcols:
        what = ", ".join(missing + ([] if fcols else ["f_<feature> (none found)"]))
        raise InputError(f"{file}: missing column(s) {what}; available columns: {', '.join(names)}")
    if "feature_names" not in meta:
        return fcols
    assert meta_path is not None   # _read_meta gives {} without a meta.json
    want = ["f_" + str(n) for n in meta["feature_names"]]
    dup = sorted({n for n in want if want.count(n) > 1})
    if dup:
        raise InputError(f"{meta_path}: feature_names repeats {', '.join(d[2:] for d in dup)} (a "
                         "per-channel statistic named like a drilling-block feature?); a column cannot be "
                         "matched to its firmware index: regenerate the dataset with unique feature names")
    miss = [c for c in want if c not in names]
    extra = [c for c in fcols if c not in want]
    if miss or extra:
        raise InputError(f"{file}: the f_ columns differ from {meta_path.name}'s feature_names: "
                         f"missing {', '.join(miss) or 'none'}; not listed {', '.join(extra) or 'none'}")
    return want


def _feature_matrix(tab, fcols: list, file: Path) -> np.ndarray:
    """X (rows, features): int64, or float64 when a column has non-integer values."""
    import pyarrow as pa
    cols = []
    is_int = True
    for c in fcols:
        a = tab.column(c)
        if a.null_count:
            first = int(np.flatnonzero(np.asarray(a.is_null().to_numpy(zero_copy_only=False)))[0])
            raise InputError(f"{file}: feature column {c!r} is empty in {a.null_count} rows (first: data row "
                             f"{first + 1}); the firmware fills every feature, so regenerate the dataset")
        if pa.types.is_integer(a.type) or pa.types.is_boolean(a.type):
            cols.append(a.to_numpy(zero_copy_only=False).astype(np.int64))
        elif pa.types.is_floating(a.type):
            v = a.to_numpy(zero_copy_only=False).astype(np.float64)
            if not np.isfinite(v).all():
                raise InputError(f"{file}: feature column {c!r} has NaN or infinite values")
            if np.all(v == np.round(v)):
                v = v.astype(np.int64)
            else:
                is_int = False
            cols.append(v)
        else:
            raise InputError(f"{file}: feature column {c!r} is {a.type}, not a number")
    X = np.column_stack(cols)
    return X.astype(np.int64) if is_int else X.astype(np.float64)


def _numeric(tab, name: str, dtype, file: Path) -> np.ndarray:
    a = tab.column(name)
    if a.null_count and name != "boundary_dt_s":
        raise InputError(f"{file}: column {name!r} has {a.null_count} empty values")
    try:
        return a.to_numpy(zero_copy_only=False).astype(dtype)
    except (TypeError, ValueError) as e:
        raise InputError(f"{file}: column {name!r} is not numeric ({e})") from e


def _check_splits(run: np.ndarray, split: np.ndarray, file: Path) -> None:
    """train/test values only, every run in one split, both splits present."""
    bad = sorted(set(split.tolist()) - {"train", "test"})
    if bad:
        raise InputError(f"{file}: column 'split' has values {', '.join(map(repr, bad))}; use 'train' or 'test'")
    for r in np.unique(run):
        s = set(split[run == r].tolist())
        if len(s) > 1:
            raise InputError(f"{file}: run {r} has rows in both splits; a run is either train or test")
    if not (split == "train").any():
        raise InputError(f"{file}: no training runs (split == 'train')")
    if not (split == "test").any():
        raise InputError(f"{file}: no held-out runs (split == 'test'); the campaign must hold out runs")


def _drilling(tab, file: Path) -> np.ndarray:
    """The ``drilling`` column as bool (bool, numbers != 0, or true/false/1/0/yes/no)."""
    import pyarrow as pa
    d = tab.column("drilling")
    if d.null_count:
        raise InputError(f"{file}: column 'drilling' has {d.null_count} empty values")
    if pa.types.is_boolean(d.type):
        return d.to_numpy(zero_copy_only=False).astype(bool)
    if pa.types.is_integer(d.type) or pa.types.is_floating(d.type):
        return d.to_numpy(zero_copy_only=False) != 0
    s = np.char.lower(_strings(tab, "drilling", file))
    ok = np.isin(s, ["true", "false", "1", "0", "yes", "no"])
    if not ok.all():
        raise InputError(f"{file}: column 'drilling' has {s[~ok][0]!r}; use true/false or 1/0")
    return np.isin(s, ["true", "1", "yes"])


def load_dataset(path) -> Dataset:
    """Read and check a dataset (directory, ``.parquet`` or ``.csv``).

    Raises ``InputError`` naming the file and the column at fault (missing columns are
    listed with the available ones; empty labels, non-numeric features, a run in both
    splits, no training or no test runs, meta.json feature names that differ from the
    ``f_`` columns)."""
    path = Path(path)
    file, meta_path = _dataset_files(path)
    meta = _read_meta(meta_path)
    tab = _read_table(file)
    names = list(tab.column_names)
    fcols = _feature_columns(names, file, meta, meta_path)
    if tab.num_rows == 0:
        raise InputError(f"{file}: no rows")
    X = _feature_matrix(tab, fcols, file)
    run = _numeric(tab, "run", np.int64, file)
    t_s = _numeric(tab, "t_s", np.float64, file)
    split = _strings(tab, "split", file)
    _check_splits(run, split, file)
    drilling = _drilling(tab, file)
    formation = _strings(tab, "formation", file)
    window_s = float(meta.get("window_s", WINDOW_S))
    from_labels = "boundary_dt_s" not in names
    if from_labels:
        bdt = _boundary_from_labels(run, t_s, formation, window_s)
    else:
        bdt = _numeric(tab, "boundary_dt_s", np.float64, file)
    return Dataset(
        path=path, X=X, feature_names=[c[2:] for c in fcols], run=run, split=split, t_s=t_s,
        boundary_dt_s=bdt, formation=formation, dysfunction=_strings(tab, "dysfunction", file),
        drilling=drilling, severity=_strings(tab, "severity", file) if "severity" in names else None,
        seed=_numeric(tab, "seed", np.int64, file) if "seed" in names else None,
        column=_strings(tab, "column", file) if "column" in names else None,
        window=_numeric(tab, "window", np.int64, file) if "window" in names else None,
        meta=meta, window_s=window_s, boundary_from_labels=from_labels)


def task_rows(ds: Dataset, task: str) -> np.ndarray:
    """Boolean row mask of a task: formation on drilling windows in rock, the others on
    every window."""
    if task == "formation":
        return ds.drilling & (ds.formation != NOT_ROCK)
    return np.ones(len(ds), dtype=bool)


def task_labels(ds: Dataset, task: str) -> np.ndarray:
    if task == "severity":
        if ds.severity is None:
            raise InputError(f"{ds.path}: task 'severity' needs a 'severity' column")
        return ds.severity
    return ds.formation if task == "formation" else ds.dysfunction


# ------------------------------------------------------------------ feature sets
def base_features(names, task: str, sev_features: bool = True) -> list:
    """Features any set of a task may use: no bookkeeping; no firmware severities for
    formation (nor for the others when ``sev_features`` is false)."""
    drop = set(BOOKKEEPING)
    if task == "formation" or not sev_features:
        drop |= set(SEV_FEATURES)
    return [n for n in names if n not in drop]


def dynamic_features(names) -> list:
    """The 'dynamic' set: the drilling block without severities and bookkeeping, plus
    mean/rms/std/max/min of each channel slot."""
    out = []
    for n in names:
        if n in DYNAMIC_DRILL:
            out.append(n)
            continue
        slot, _, stat = n.rpartition("_")
        if slot in SLOT_NAMES and stat in DYNAMIC_STATS:
            out.append(n)
    return out


def parse_feature_spec(spec: str):
    """'all' | 'dynamic' | 'topk:K' | 'topk:K:gini' | 'topk:K:perm' -> (kind, k, method)."""
    s = spec.strip()
    if s in ("all", "dynamic"):
        return s, None, None
    m = re.fullmatch(r"topk:(\d+)(?::(gini|perm))?", s)
    if not m or int(m.group(1)) < 1:
        raise InputError(f"--features: {spec!r} is not all, dynamic, topk:K or topk:K:perm (K >= 1)")
    return "topk", int(m.group(1)), m.group(2) or "gini"


def _importance_forest(seed):
    from sklearn.ensemble import RandomForestClassifier
    return RandomForestClassifier(n_estimators=100, max_depth=12, min_samples_leaf=2, class_weight="balanced",
                                  n_jobs=N_JOBS, random_state=seed)


def rank_features(X, y, groups, names, method: str, seed: int = SEED, log=None) -> dict:
    """Importance ranking of ``names`` (columns of X) on training runs only.

    'gini': mean decrease in impurity of a random forest fitted on all given rows.
    'perm': permutation importance (macro-F1 drop, 3 repeats, at most 4000 rows) on a
    grouped validation fold (about a fifth of the runs, StratifiedGroupKFold) of a
    forest fitted on the other runs.  Returns ``{"method", "ranking": [(name, value)],
    "validation_runs"}``."""
    Xf = X.astype(np.float64)
    if method == "gini":
        rf = _importance_forest(seed).fit(Xf, y)
        imp = rf.feature_importances_
        val_runs = None
    else:
        from sklearn.inspection import permutation_importance
        folds = grouped_folds(groups, y, max(2, min(5, len(np.unique(groups)))), seed)
        if not folds:
            raise InputError("topk:K:perm needs at least 2 training runs for its validation fold")
        tr, va = folds[0]
        rf = _importance_forest(seed).fit(Xf[tr], y[tr])
        rng = np.random.default_rng(seed)
        if len(va) > 4000:
            va = np.sort(rng.choice(va, 4000, replace=False))
        r = permutation_importance(rf, Xf[va], y[va], scoring="f1_macro", n_repeats=3, random_state=seed, n_jobs=1)
        imp = r.importances_mean
        val_runs = sorted(int(v) for v in np.unique(groups[va]))
    order = np.argsort(-imp, kind="stable")
    return {"method": method, "ranking": [(names[i], float(imp[i])) for i in order], "validation_runs": val_runs}


def resolve_features(ds: Dataset, task: str, spec: str, train_mask, sev_features=True, seed=SEED, log=None) -> dict:
    """Names and firmware indices of a feature set for a task; top-k is ranked on
    ``train_mask`` rows (training runs) only."""
    kind, k, method = parse_feature_spec(spec)
    base = base_features(ds.feature_names, task, sev_features)
    info: dict[str, Any] = {"spec": spec}
    if kind == "all":
        names = base
    elif kind == "dynamic":
        dyn = set(dynamic_features(ds.feature_names))
        names = [n for n in base if n in dyn or (n in SEV_FEATURES)]
        if not [n for n in names if n not in SEV_FEATURES]:
            raise InputError(f"{ds.path}: no feature of the 'dynamic' set ({', '.join(DYNAMIC_DRILL)}, "
                             f"<channel>_{{{','.join(DYNAMIC_STATS)}}}) in the dataset; use --features all")
    else:
        if k > len(base):
            if log:
                log(f"warning: {task}: topk:{k} but only {len(base)} features are available; using all of them")
            k = len(base)
        idx = [ds.feature_names.index(n) for n in base]
        y = task_labels(ds, task)
        if log:
            log(f"{task}: ranking {len(base)} features by {'permutation' if method == 'perm' else 'Gini'} importance")
        r = rank_features(ds.X[train_mask][:, idx], y[train_mask], ds.run[train_mask], base, method, seed, log)
        top = set(n for n, _ in r["ranking"][:k])
        names = [n for n in base if n in top]          # firmware order
        info.update(importance_method=method, importance=[[n, round(v, 6)] for n, v in r["ranking"][:k]],
                    importance_validation_runs=r["validation_runs"])
    info["names"] = names
    info["index"] = [ds.feature_names.index(n) for n in names]
    return info


# ------------------------------------------------------------------ models
def make_model(kind: str, classes, seed: int = SEED):
    """An unfitted estimator of ``kind`` with its class-imbalance handling."""
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler
    if kind == "forest":
        from sklearn.ensemble import RandomForestClassifier
        return RandomForestClassifier(n_estimators=FOREST["n_estimators"], max_depth=FOREST["max_depth"],
                                      max_features=FOREST["max_features"],
                                      min_samples_leaf=FOREST["min_samples_leaf"], class_weight="balanced",
                                      n_jobs=N_JOBS, random_state=seed)
    if kind == "tree":
        from sklearn.tree import DecisionTreeClassifier
        return DecisionTreeClassifier(max_depth=12, min_samples_leaf=5, class_weight="balanced", random_state=seed)
    if kind == "mlp":
        from sklearn.neural_network import MLPClassifier
        return Pipeline([("scale", StandardScaler()),
                         ("mlp", MLPClassifier(hidden_layer_sizes=(32, 16), alpha=1e-3, max_iter=300,
                                               early_stopping=True, n_iter_no_change=10, random_state=seed))])
    if kind == "lda":
        from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
        k = len(classes)
        return LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto", priors=np.full(k, 1.0 / k))
    if kind == "logreg":
        from sklearn.linear_model import LogisticRegression
        return Pipeline([("scale", StandardScaler()),
                         ("logreg", LogisticRegression(C=1.0, max_iter=2000, class_weight="balanced"))])
    raise InputError(f"--model: unknown model {kind!r}; choose from {', '.join(MODELS)} or all")


def fit_model(kind: str, X, y, seed: int = SEED):
    """Fit a model of ``kind`` on float features with its imbalance handling."""
    classes = np.unique(y)
    est = make_model(kind, classes, seed)
    Xf = np.asarray(X, dtype=np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # convergence / collinearity chatter
        if kind == "mlp":
            from sklearn.utils.class_weight import compute_sample_weight
            est.fit(Xf, y, mlp__sample_weight=compute_sample_weight("balanced", y))
        else:
            est.fit(Xf, y)
    return est


def predict(est, X) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return est.predict(np.asarray(X, dtype=np.float64))


def predict_proba(est, X) -> np.ndarray:
    """Class probabilities (columns in ``est.classes_`` order)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return est.predict_proba(np.asarray(X, dtype=np.float64))


# ------------------------------------------------------------------ splitting
def grouped_folds(groups, y, k: int, seed: int = SEED) -> list:
    """StratifiedGroupKFold folds over runs: [(train_idx, val_idx)], no run in both
    sides of a fold (checked).  Empty if fewer than 2 runs or k < 2."""
    from sklearn.model_selection import StratifiedGroupKFold
    groups = np.asarray(groups)
    n_runs = len(np.unique(groups))
    k = min(int(k), n_runs)
    if k < 2:
        return []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # "least populated class" notes
        folds = list(StratifiedGroupKFold(n_splits=k, shuffle=True, random_state=seed).split(
            np.zeros(len(groups)), y, groups))
    for tr, va in folds:
        if set(groups[tr].tolist()) & set(groups[va].tolist()):
            raise AssertionError("grouped split put a run on both sides")
    return folds


# ------------------------------------------------------------------ training
def _fold_scores(task, yv, pv, bdt, boundary_s):
    m = TM.classification_metrics(yv, pv)
    out = {"accuracy": m["accuracy"], "macro_f1": m["macro_f1"]}
    if task == "formation":
        out.update(TM.boundary_accuracy(yv, pv, bdt, boundary_s))
    return out


def cross_validate(ds, task, model, feat, rows_train, k, boundary_s, seed, log=None) -> dict:
    """Grouped CV of one candidate over the training runs of a task."""
    y = task_labels(ds, task)
    idx = np.flatnonzero(rows_train)
    X = ds.X[idx][:, feat["index"]]
    yy = y[idx]
    g = ds.run[idx]
    folds = grouped_folds(g, yy, k, seed)
    res = []
    for i, (tr, va) in enumerate(folds):
        t0 = time.perf_counter()
        est = fit_model(model, X[tr], yy[tr], seed)
        pv = predict(est, X[va])
        s = _fold_scores(task, yy[va], pv, ds.boundary_dt_s[idx][va], boundary_s)
        s.update(fold=i, val_runs=sorted(int(r) for r in np.unique(g[va])), n_val=int(len(va)),
                 fit_s=round(time.perf_counter() - t0, 3))
        res.append(s)
        if log:
            log(f"{task}: cv {model}/{feat['spec']} fold {i + 1}/{len(folds)}: macro-F1 {s['macro_f1']:.4f}, "
                f"accuracy {s['accuracy']:.4f}")
    mean = {}
    for key in ("accuracy", "macro_f1", "boundary_accuracy"):
        v = [r[key] for r in res if r.get(key) is not None]
        if v:
            mean[key] = round(float(np.mean(v)), 6)
    return {"model": model, "features": feat["spec"], "n_features": len(feat["names"]), "folds": res, "mean": mean}


def _eval_formation(ds, test_idx, y_true, y_pred, labels, boundary_s, stable):
    m = TM.classification_metrics(y_true, y_pred, labels)
    m.update(TM.boundary_accuracy(y_true, y_pred, ds.boundary_dt_s[test_idx], boundary_s))
    m.update(TM.detection_latency(y_true, y_pred, ds.run[test_idx], ds.t_s[test_idx], ds.window_s, stable))
    return m


def train_task(ds, task, models, feature_specs, cv_k, boundary_s=1.0, smooth=1, stable=1, seed=SEED,
               sev_features=True, log=None) -> tuple:
    """Select (grouped CV), refit on all training runs, evaluate on the test runs.

    Returns (task report, fitted estimator, feature info {spec, names, index, ...},
    imbalance info, cv info, (test row indices, truth, raw prediction))."""
    rows = task_rows(ds, task)
    y = task_labels(ds, task)
    tr_mask = rows & (ds.split == "train")
    te_mask = rows & (ds.split == "test")
    if not tr_mask.any() or not te_mask.any():
        raise InputError(f"{ds.path}: task {task!r} has {int(tr_mask.sum())} training and {int(te_mask.sum())} "
                         "test windows; it needs both")
    if len(np.unique(y[tr_mask])) < 2:
        raise InputError(f"{ds.path}: task {task!r}: the training runs have a single class "
                         f"({y[tr_mask][0]!r}); nothing to learn")
    feats = {s: resolve_features(ds, task, s, tr_mask, sev_features, seed, log) for s in feature_specs}
    cands = [(m, s) for s in feature_specs for m in models]
    n_train_runs = len(np.unique(ds.run[tr_mask]))
    cv: dict[str, Any] = {"k": min(cv_k, n_train_runs) if cv_k >= 2 else 0, "splitter": "StratifiedGroupKFold (by run)",
          "criterion": "mean macro_f1", "candidates": []}
    if cv["k"] >= 2:
        for m, s in cands:
            cv["candidates"].append(cross_validate(ds, task, m, feats[s], tr_mask, cv_k, boundary_s, seed, log))
        best = max(range(len(cands)), key=lambda i: (cv["candidates"][i]["mean"].get("macro_f1", -1), -i))
    else:
        if len(cands) > 1:
            raise InputError(f"{task}: {len(cands)} candidates but no cross-validation "
                             f"(--cv {cv_k}, {n_train_runs} training runs); give one --model and --features")
        cv["note"] = "no cross-validation (--cv < 2 or fewer than 2 training runs)"
        best = 0
    model, spec = cands[best]
    feat = feats[spec]
    cv["selected"] = {"model": model, "features": spec}
    if feat.get("importance") is not None and cv["k"] >= 2:
        cv["note"] = ("top-k features ranked once on all training runs; the CV scores of top-k sets are "
                      "therefore slightly optimistic, the test scores are not (test runs never ranked)")
    if log:
        log(f"{task}: fitting {model}/{spec} ({len(feat['names'])} features) on {int(tr_mask.sum())} windows "
            f"of {n_train_runs} training runs")
    t0 = time.perf_counter()
    tri = np.flatnonzero(tr_mask)
    tei = np.flatnonzero(te_mask)
    est = fit_model(model, ds.X[tri][:, feat["index"]], y[tri], seed)
    fit_s = time.perf_counter() - t0
    pred = predict(est, ds.X[tei][:, feat["index"]])
    yt = y[tei]
    classes = [str(c) for c in est.classes_]
    labels = sorted(set(classes) | set(yt.tolist()))
    counts = {str(c): int(n) for c, n in zip(*np.unique(y[tri], return_counts=True))}
    rep = {"model": model, "feature_set": spec, "n_features": len(feat["names"]), "classes": classes,
           "rows": ("drilling windows with formation != 'above_rock' (off-bottom and above-rock windows "
                    "excluded)") if task == "formation" else "every window",
           "n_train": int(len(tri)), "n_test": int(len(tei)),
           "train_runs": sorted(int(r) for r in np.unique(ds.run[tri])),
           "test_runs": sorted(int(r) for r in np.unique(ds.run[tei])), "fit_s": round(fit_s, 3)}
    imb = {"method": IMBALANCE[model], "class_counts_train": counts}
    if task == "formation":
        raw = _eval_formation(ds, tei, yt, pred, labels, boundary_s, stable)
        sm_pred = TM.smooth_causal(pred, ds.run[tei], ds.t_s[tei], smooth)
        sm = _eval_formation(ds, tei, yt, sm_pred, labels, boundary_s, stable)
        chosen = sm if smooth > 1 else raw
        rep.update({k: v for k, v in chosen.items()})
        rep["decision"] = (f"smoothed: causal majority vote over the last {smooth} windows of a run"
                           if smooth > 1 else "raw: one decision per window, no smoothing")
        rep.update(boundary_s=boundary_s, smooth=smooth, raw=raw, smoothed=sm)
    else:
        rep.update(TM.classification_metrics(yt, pred, labels))
    if hasattr(est, "predict_proba") and len(tei):
        # accuracy of the raw decisions by confidence (top-class probability)
        conf = predict_proba(est, ds.X[tei][:, feat["index"]]).max(axis=1)
        rep["calibration"] = TM.confidence_calibration(yt, pred, conf)
    return rep, est, feat, imb, cv, (tei, yt, pred)


# ------------------------------------------------------------------ reporting
def _lookup(rep, key):
    cur = rep
    for part in key.split("."):
        if not isinstance(cur, dict) or part not in cur:
            raise KeyError(key)
        cur = cur[part]
    return cur


_OPS = {">=": operator.ge, "<=": operator.le, ">": operator.gt, "<": operator.lt, "==": operator.eq}


def parse_require(expr: str):
    m = re.fullmatch(r"\s*([A-Za-z_][\w.]*)\s*(>=|<=|==|>|<)\s*([-+]?[\d.]+(?:[eE][-+]?\d+)?)\s*", expr)
    if not m:
        raise InputError(f"--require: {expr!r} is not KEY OP NUMBER, e.g. formation.accuracy>=0.97")
    return m.group(1), m.group(2), float(m.group(3))


def check_requirements(rep, reqs) -> list:
    out = []
    for key, op, val in reqs:
        try:
            got = _lookup(rep, key)
        except KeyError:
            raise InputError(f"--require: no key {key!r} in the report (tasks: "
                             f"{', '.join(t for t in TASKS if t in rep)})") from None
        if isinstance(got, bool) or not isinstance(got, (int, float, type(None))):
            raise InputError(f"--require: {key!r} is not a number")
        ok = got is not None and not (isinstance(got, float) and math.isnan(got)) and _OPS[op](got, val)
        out.append({"require": f"{key}{op}{val:g}", "value": got, "ok": bool(ok)})
    return out


def plot_confusion(rep_task, task, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels = rep_task["confusion"]["labels"]
    cm = np.array(rep_task["confusion"]["matrix"], dtype=float)
    norm = cm / np.maximum(cm.sum(axis=1, keepdims=True), 1)
    n = len(labels)
    fig, ax = plt.subplots(figsize=(2.0 + 0.8 * n, 1.6 + 0.7 * n))
    ax.imshow(norm, cmap="Blues", vmin=0, vmax=1)
    for i in range(n):
        for j in range(n):
            ax.text(j, i, f"{int(cm[i, j])}", ha="center", va="center", fontsize=8,
                    color="white" if norm[i, j] > 0.5 else "black")
    ax.set_xticks(range(n), labels, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(n), labels, fontsize=8)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(f"{task}: {rep_task['model']}, accuracy {rep_task['accuracy']:.3f}, "
                 f"macro-F1 {rep_task['macro_f1']:.3f}", fontsize=9)
    fig.tight_layout()
    fig.savefig(str(path), dpi=110)
    plt.close(fig)


def plot_timeline(ds, tei, yt, pred, smooth, path, max_runs=4):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels = sorted(set(yt.tolist()) | set(pred.tolist()))
    code = {c: i for i, c in enumerate(labels)}
    sm = TM.smooth_causal(pred, ds.run[tei], ds.t_s[tei], smooth)
    runs = list(dict.fromkeys(ds.run[tei].tolist()))[:max_runs]
    fig, axs = plt.subplots(len(runs), 1, figsize=(10, 1.8 * len(runs) + 0.6), squeeze=False)
    for ax, r in zip(axs[:, 0], runs):
        s = ds.run[tei] == r
        o = np.argsort(ds.t_s[tei][s])
        t = ds.t_s[tei][s][o]
        ax.step(t, [code[v] for v in yt[s][o]], where="post", lw=2.5, color="0.7", label="truth")
        ax.plot(t, [code[v] for v in pred[s][o]], ".", ms=3, label="raw")
        if smooth > 1:
            ax.step(t, [code[v] for v in sm[s][o]], where="post", lw=1, label=f"smoothed {smooth}")
        ax.set_yticks(range(len(labels)), labels, fontsize=7)
        ax.set_title(f"test run {r}", fontsize=8)
    axs[0, 0].legend(fontsize=7, loc="upper right")
    axs[-1, 0].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(str(path), dpi=100)
    plt.close(fig)


def _default_dataset():
    """The default campaign's dataset (generated or reused by ``rigloop.classifier.dataset``)."""
    try:
        from rigloop.classifier.dataset import default_dataset
    except ImportError:
        raise InputError("no DATASET given and the default campaign generator is not available "
                         "(rigloop.classifier.dataset); give a dataset directory, .parquet or .csv") from None
    return default_dataset(progress=True)


def _split_list(s, allowed=None, what=""):
    items = [x.strip() for x in s.split(",") if x.strip()]
    if not items:
        raise InputError(f"--{what}: empty")
    if allowed is not None:
        bad = [x for x in items if x not in allowed]
        if bad:
            raise InputError(f"--{what}: unknown {', '.join(map(repr, bad))}; choose from {', '.join(allowed)}")
    return list(dict.fromkeys(items))


def _max_features(v: str):
    """--max-features: 'sqrt' or a fraction in (0, 1]."""
    if v == "sqrt":
        return v
    try:
        f = float(v)
    except ValueError:
        f = -1.0
    if not 0.0 < f <= 1.0:
        raise InputError(f"--max-features {v!r}: give 'sqrt' or a fraction in (0, 1], e.g. 0.4")
    return f


@dataclass
class TrainSettings:
    """What ``run_train`` does (the command line's options).

    ``dataset``: directory, .parquet or .csv (None: the default campaign).  ``model`` and
    ``features``: comma lists (MODELS or 'all'; all|dynamic|topk:K[:perm]).  ``task``:
    formation|dysfunction|both|severity|all.  ``cv``: grouped folds (< 2: none).
    ``boundary_s`` (s), ``smooth``, ``stable``: formation scoring.  ``trees``, ``depth``,
    ``max_features`` ('sqrt' or a fraction as text), ``min_leaf``: the forest.  ``seed``:
    random_state.  ``sev_features``: use the firmware severities for dysfunction/severity.
    ``out``: report/model directory; ``plot`` a timeline there; ``export``: firmware model
    directory; ``require``: 'KEY>=X' expressions.
    """
    dataset: Path | None = None
    model: str = "forest"
    features: str = "all"
    task: str = "both"
    cv: int = 5
    boundary_s: float = 1.0
    smooth: int = 1
    stable: int = 1
    trees: int = FOREST_DEFAULT["n_estimators"]
    depth: int = FOREST_DEFAULT["max_depth"]
    max_features: str = str(FOREST_DEFAULT["max_features"])
    min_leaf: int = FOREST_DEFAULT["min_samples_leaf"]
    seed: int = SEED
    sev_features: bool = True
    out: Path | None = None
    plot: bool = False
    export: Path | None = None
    require: list = field(default_factory=list)


def run_train(settings: "TrainSettings", log) -> tuple:
    """The whole command: load, select by grouped CV, evaluate on the held-out runs,
    write ``settings.out``/``settings.export``; ``log(str)`` gets the progress lines.

    Returns (report dict, exit code: 0 every requirement met, 1 not).  Raises InputError
    on bad settings or a bad dataset."""
    s = settings
    t_start = time.perf_counter()
    reqs = [parse_require(r) for r in (s.require or [])]
    if not 1 <= s.trees <= 500 or not 1 <= s.depth <= 30 or not 1 <= s.min_leaf <= 1000:
        raise InputError("--trees must be 1..500, --depth 1..30 and --min-leaf 1..1000")
    FOREST.update(n_estimators=s.trees, max_depth=s.depth, max_features=_max_features(s.max_features),
                  min_samples_leaf=s.min_leaf)
    models = list(MODELS) if s.model == "all" else _split_list(s.model, MODELS + ("all",), "model")
    if "all" in models:
        models = list(MODELS)
    specs = _split_list(s.features, None, "features")
    for spec in specs:
        parse_feature_spec(spec)
    tasks = {"formation": ["formation"], "dysfunction": ["dysfunction"], "both": ["formation", "dysfunction"],
             "severity": ["severity"], "all": ["formation", "dysfunction", "severity"]}[s.task]
    if s.boundary_s <= 0:
        raise InputError("--boundary-s must be > 0")
    if s.smooth < 1 or s.stable < 1:
        raise InputError("--smooth and --stable must be >= 1")
    if s.plot and s.out is None:
        raise InputError("--plot writes into --out DIR; give --out")
    path = Path(s.dataset) if s.dataset is not None else Path(_default_dataset())
    log(f"loading {path}")
    ds = load_dataset(path)
    tr_runs = np.unique(ds.run[ds.split == "train"])
    te_runs = np.unique(ds.run[ds.split == "test"])
    info = {"path": str(path), "schema_hash": ds.schema_hash, "n_windows": int(len(ds)),
            "n_windows_train": int((ds.split == "train").sum()), "n_windows_test": int((ds.split == "test").sum()),
            "n_runs": {"train": int(len(tr_runs)), "test": int(len(te_runs))},
            "n_features": len(ds.feature_names), "window_s": ds.window_s,
            "boundary_dt_s": "computed from the formation labels" if ds.boundary_from_labels else "from the dataset"}
    disjoint = {"runs": True}
    for name, arr in (("columns", ds.column), ("seeds", ds.seed)):
        if arr is not None:
            a = set(np.unique(arr[ds.split == "train"]).tolist())
            b = set(np.unique(arr[ds.split == "test"]).tolist())
            disjoint[name] = not (a & b)
            info[f"{name}_test"] = sorted(b)
            if a & b:
                log(f"warning: test runs share {name} with training runs: {sorted(a & b)}")
    info["held_out_disjoint"] = disjoint
    rep: dict[str, Any] = {"dataset": info, "model": {}, "features": {}, "imbalance": {}, "cv": {}, "seed": s.seed,
           "forest": dict(FOREST)}
    fitted = {}
    for task in tasks:
        r, est, feat, imb, cv, ev = train_task(
            ds, task, models, specs, s.cv, s.boundary_s, s.smooth, s.stable, s.seed,
            sev_features=s.sev_features, log=log)
        if task != "formation":
            imb["sev_features"] = ("firmware severities sev_* used as features" if s.sev_features
                                   else "firmware severities sev_* not used (--no-sev-features)")
        else:
            imb["sev_features"] = "firmware severities sev_* never used for formation"
        rep[task] = r
        rep["model"][task] = r["model"]
        rep["features"][task] = feat["names"]
        if feat.get("importance") is not None:
            r["importance"] = {"method": feat["importance_method"], "top": feat["importance"],
                               "validation_runs": feat["importance_validation_runs"]}
        rep["imbalance"][task] = imb
        rep["cv"][task] = cv
        fitted[task] = (est, feat, ev)
        msg = f"{task}: test accuracy {r['accuracy']:.4f}, macro-F1 {r['macro_f1']:.4f}"
        if task == "formation":
            msg += (f", boundary accuracy {r['boundary_accuracy']}, latency median {r['latency_s_median']} s "
                    f"p95 {r['latency_s_p95']} s, missed {r['n_missed']}/{r['n_changes']}")
        log(msg)
    rep["excluded_features"] = {"every set": list(BOOKKEEPING), "formation": list(SEV_FEATURES)}
    if s.out is not None:
        import joblib
        out = Path(s.out)
        out.mkdir(parents=True, exist_ok=True)
        files = []
        for task, (est, feat, ev) in fitted.items():
            f = out / f"model_{task}.joblib"
            joblib.dump({"estimator": est, "task": task, "model": rep[task]["model"], "classes":
                         rep[task]["classes"], "feature_names": feat["names"], "feature_index": feat["index"],
                         "schema_hash": ds.schema_hash, "window_s": ds.window_s,
                         "smooth": s.smooth if task == "formation" else 1}, f)
            files.append(f.name)
            plot_confusion(rep[task], task, out / f"confusion_{task}.png")
            files.append(f"confusion_{task}.png")
            if s.plot and task == "formation":
                tei, yt, pred = ev
                plot_timeline(ds, tei, yt, pred, s.smooth, out / "timeline_formation.png")
                files.append("timeline_formation.png")
        rep["out"] = {"dir": str(out), "files": files + ["report.json"]}
    if s.export is not None:
        try:
            from rigloop.classifier.export import export
        except ImportError:
            raise InputError("--export: the exporter (rigloop.classifier.export) is not available") from None
        ed = Path(s.export)
        ed.mkdir(parents=True, exist_ok=True)
        rep["export"] = {}
        for task in ("formation", "dysfunction"):
            if task not in fitted:
                continue
            est, feat, _ = fitted[task]
            kw: dict[str, Any] = {"name": f"{task} {rep[task]['model']}"}
            if rep[task]["model"] not in ("tree", "forest"):
                # dense models: training rows size the integer scales (and standardise LDA)
                tri = np.flatnonzero(task_rows(ds, task) & (ds.split == "train"))
                if len(tri) > 4096:
                    tri = np.sort(np.random.default_rng(s.seed).choice(tri, 4096, replace=False))
                kw["calib"] = ds.X[tri][:, feat["index"]]
            try:
                rep["export"][task] = export(est, feat["names"], feat["index"], ds.schema_hash,
                                             ed / f"tx_model_{task}.bin", rep[task]["classes"], **kw)
            except (ValueError, TypeError, NotImplementedError) as e:
                raise InputError(f"--export: {task} model {rep[task]['model']!r}: {e}") from e
            tei = np.flatnonzero(task_rows(ds, task) & (ds.split == "test"))
            rep["export"][task]["parity"] = export_parity(est, feat, ed / f"tx_model_{task}.bin", ds.X[tei],
                                                          rep[task]["classes"])
    rep["wall_s"] = round(time.perf_counter() - t_start, 2)
    rep["require"] = check_requirements(rep, reqs)
    for task, exp in rep.get("export", {}).items():     # an export that does not decide as its model fails
        par = exp["parity"]
        rep["require"].append({"require": f"export.{task}.parity.test_agreement>={PARITY_MIN:g}"
                                          + (" and no threshold probe failure" if "probe_failures" in par else ""),
                               "value": par["test_agreement"], "ok": par["ok"]})
    rep["ok"] = all(r["ok"] for r in rep["require"])
    if s.out is not None:
        (Path(s.out) / "report.json").write_text(json.dumps(rep, indent=1))
    return rep, (0 if rep["ok"] else 1)


PARITY_MIN = 0.995
TIE_EPS = 2.0 ** -12          # float probability ties: a few times the leaf rows' Q15 rounding (<= 2**-14 between two classes)


def export_parity(est, feat: dict, path: Path, X_test: np.ndarray, classes) -> dict:
    """The exported integer tables against the float model: agreement on the held-out
    windows (run through the firmware runtime, tx_model, under CPython) and, for trees,
    both sides of every node threshold (runtime decision at T and T + 1 against
    scikit-learn's float32(x) <= threshold)."""
    from rigloop.classifier.export import load_params, predict_int, tree_tables
    mod = load_params(path)
    Xf = np.asarray(X_test)[:, feat["index"]]
    got, _ = predict_int(mod, Xf)
    want = predict(est, Xf)
    same = np.asarray(classes)[got] == want
    out: dict[str, Any] = {"test_windows": int(len(want))}
    if mod.KIND in ("tree", "forest") and len(want):
        # a window where the float model's top classes tie (the chosen class within
        # TIE_EPS of the top probability: e.g. 1/3 each) has no preferred answer; scikit-learn takes the
        # first, the tables' Q15 sums (rounded per leaf) may not - either tied class agrees
        P = predict_proba(est, Xf)
        tied = P[np.arange(len(got)), got] >= P.max(axis=1) - TIE_EPS
        out["test_ties"] = int(np.count_nonzero(tied & ~same))
        same = same | tied
    agree = float(np.mean(same)) if len(want) else 1.0
    out["test_agreement"] = round(agree, 6)
    ok = agree >= PARITY_MIN
    if mod.KIND in ("tree", "forest"):
        tt = tree_tables(est, feat["index"])
        thr_i = np.asarray(mod.THR, dtype=np.int64)
        thr_f = np.asarray(tt["thr_float"], dtype=np.float64)
        # the runtime sends x left iff x <= T (tx_model.Model.node_left): so scikit-learn
        # must send T left and T + 1 right, at every node
        def sk_left(x):
            return x.astype(np.float32).astype(np.float64) <= thr_f
        fails = int(np.count_nonzero(~sk_left(thr_i)) + np.count_nonzero(sk_left(thr_i + 1)))
        out.update(threshold_probes=int(2 * len(thr_i)), probe_failures=fails)
        ok = ok and fails == 0 and agree == 1.0
    out["ok"] = bool(ok)
    return out
