"""Export scikit-learn classifiers as integer tables for the transmitter firmware, in
a model table file (``tx_model_<task>.bin``; format: ``rigloop.codecs.model_table``,
``firmware/shorthop_tx/tx_model.py`` loads and runs it), and the host-side reference
that runs the exported tables through the firmware runtime under CPython.

    from rigloop.classifier.export import export, check_schema, predict_int
    info = export(est, names, feature_index, schema_hash, Path("tx_model_formation.bin"), classes)
    cls_idx, conf_q8 = predict_int(info["path"], X_int)          # X_int: est's columns

Supported estimators: ``DecisionTreeClassifier``, ``RandomForestClassifier`` /
``ExtraTreesClassifier`` (any forest of DecisionTreeClassifier), ``MLPClassifier``
(relu hidden layers), ``LinearDiscriminantAnalysis``, ``LogisticRegression`` (and any
classifier with ``coef_`` / ``intercept_`` deciding by argmax, binary by sign).
Dense models may sit in a ``Pipeline`` whose earlier steps are ``StandardScaler``;
the standardisation is folded into an integer input stage.  Formats, Q scales and
bounds: docs/classifier.md, "Classifier export and firmware inference", and the
docstring of ``tx_model``.
"""
from __future__ import annotations

import importlib.util
import math
import subprocess
import tempfile
import textwrap
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rigloop.codecs import model_table as MT
from rigloop.firmware_tools import paths

FORMAT = MT.VERSION          # model table file format (tx_model.FORMAT)
LIM = (1 << 30) - 1          # |feature| <= LIM; MicroPython small-int limit
ACC_LIM = 1 << 29            # every dense accumulator (and partial sum) stays below this
VAL_Q = 15                   # tree leaf probabilities: Q15, 1.0 = 32768 (array 'H')
Q_IN = 10                    # standardised inputs z = (x - mean) / scale in Q10
Z_SIGMA = 32                 # inputs clamped at +-32 standard deviations
PRE_BITS = 12                # pre-shift keeps ~12 bits of x per standard deviation
H_MAX = 32767                # hidden activations saturate here (int16 range)
SCHEMA_HINT = "retrain or export for this feature layout"


# --------------------------------------------------------------------------- runtime

def runtime():
    """The firmware runtime module ``tx_model`` imported into this process."""
    return paths.firmware_module("tx_model", "shorthop_tx")


# --------------------------------------------------------------------------- trees

def tree_thresholds(thr: np.ndarray) -> np.ndarray:
    """Integer thresholds T (int64) for scikit-learn float64 node thresholds ``thr``.

    scikit-learn casts X to float32 and sends a sample left iff
    ``float32(x) <= threshold``.  T is the largest integer x in [-LIM, LIM] with
    ``float32(x) <= threshold`` (-2**30 when there is none), so that for every integer
    |x| <= LIM: ``(x <= T) == (np.float32(x) <= threshold)`` (float32(x) is monotone
    in x, so the set of x going left is an interval ending at T).
    """
    thr = np.asarray(thr, dtype=np.float64)

    def left(x):
        return x.astype(np.float32).astype(np.float64) <= thr

    lo = np.full(thr.shape, -LIM, dtype=np.int64)     # predicate may be false here
    hi = np.full(thr.shape, LIM, dtype=np.int64)
    all_left = left(hi)
    none_left = ~left(lo)
    # invariant for the rest: left(lo) true, left(hi) false
    for _ in range(32):
        mid = (lo + hi) // 2
        ok = left(mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
        if np.all(hi - lo <= 1):
            break
    t = np.where(all_left, LIM, np.where(none_left, -LIM - 1, lo))
    # verify both sides, as scikit-learn decides
    tin = np.clip(t, -LIM, LIM)
    tp1 = np.clip(t + 1, -LIM, LIM)
    ok_t = np.where(t >= -LIM, left(tin), True)
    ok_t1 = np.where(t + 1 <= LIM, ~left(tp1), True)
    if not (np.all(ok_t) and np.all(ok_t1)):
        raise AssertionError("integer threshold search failed")   # cannot happen
    return t


def _trees_of(est) -> list:
    if hasattr(est, "estimators_") and hasattr(est, "n_estimators"):
        trees = list(est.estimators_)
    else:
        trees = [est]
    for t in trees:
        if not hasattr(t, "tree_"):
            raise ValueError(f"{type(est).__name__}: only forests of decision trees are supported")
        if t.tree_.n_outputs != 1:
            raise ValueError("multi-output trees are not supported")
    return trees


def _quantize_row(p: np.ndarray) -> list[int]:
    """Q15 of one leaf's class probabilities, order-preserving: a class with a
    strictly larger float probability gets a strictly larger integer (so a single
    tree's argmax is exact), equal floats get equal integers."""
    q = np.rint(p * (1 << VAL_Q)).astype(np.int64)
    order = np.argsort(p, kind="stable")
    out = q.copy()
    for a, b in zip(order[:-1], order[1:]):
        if p[b] > p[a] and out[b] <= out[a]:
            out[b] = out[a] + 1
        elif p[b] == p[a]:
            out[b] = out[a]
    return [int(v) for v in out]


def tree_tables(est, feature_index: Sequence[int]) -> dict:
    """Integer node tables of a tree or forest (see ``tx_model``).  Besides the
    tables, ``node_code`` maps, per tree, scikit-learn node id -> code (internal
    index >= 0, or ~row for a leaf) and ``internal`` lists (tree, sklearn node) per
    internal index; both for tests."""
    trees = _trees_of(est)
    n_classes = len(est.classes_)
    nf: list[int] = []
    thr_f: list[float] = []
    left: list[int] = []
    right: list[int] = []
    internal: list[tuple[int, int]] = []
    rows: dict[tuple[int, ...], int] = {}
    val: list[int] = []
    roots: list[int] = []
    node_code: list[dict[int, int]] = []
    for ti, t in enumerate(trees):
        tr = t.tree_
        if tr.value.shape[2] != n_classes:
            raise ValueError("a tree of the ensemble has a different number of classes")
        codes: dict[int, int] = {}
        # internal nodes in preorder, then leaves (rows)
        stack = [0]
        order = []
        while stack:
            n = stack.pop()
            order.append(n)
            if tr.children_left[n] != -1:
                stack.append(int(tr.children_right[n]))
                stack.append(int(tr.children_left[n]))
        for n in order:
            if tr.children_left[n] == -1:
                v = tr.value[n, 0].astype(np.float64)
                s = v.sum()
                p = v / s if s > 0 else np.full(n_classes, 1.0 / n_classes)
                key = tuple(_quantize_row(p))
                if key not in rows:
                    rows[key] = len(rows)
                    val.extend(key)
                codes[n] = ~rows[key]
            else:
                codes[n] = len(internal)
                internal.append((ti, n))
                f = int(tr.feature[n])
                nf.append(int(feature_index[f]))
                thr_f.append(float(tr.threshold[n]))
                left.append(0)
                right.append(0)
        for n in order:
            if tr.children_left[n] != -1:
                i = codes[n]
                left[i] = codes[int(tr.children_left[n])]
                right[i] = codes[int(tr.children_right[n])]
        roots.append(codes[0])
        node_code.append(codes)
    thr = tree_thresholds(np.array(thr_f)) if thr_f else np.zeros(0, dtype=np.int64)
    return {"n_trees": len(trees), "n_classes": n_classes, "nf": nf, "thr": [int(v) for v in thr],
            "thr_float": thr_f, "left": left, "right": right, "val": val, "roots": roots,
            "n_rows": len(rows), "node_code": node_code, "internal": internal}


# --------------------------------------------------------------------------- dense

def _split_pipeline(est):
    """(mean, scale or None, final estimator) from a Pipeline of StandardScalers + model."""
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler
    steps = [s for _, s in est.steps] if isinstance(est, Pipeline) else [est]
    final = steps[-1]
    n = int(getattr(final, "n_features_in_", 0) or getattr(steps[0], "n_features_in_", 0))
    mean = np.zeros(n)
    scale = np.ones(n)
    for s in steps[:-1]:
        if s == "passthrough" or s is None:
            continue
        if not isinstance(s, StandardScaler):
            raise ValueError(f"Pipeline step {type(s).__name__} is not supported (only StandardScaler "
                             "before the classifier)")
        m = s.mean_ if s.mean_ is not None else np.zeros(n)
        sc = s.scale_ if s.scale_ is not None else np.ones(n)
        # x -> (x - m) / sc composed after the previous affine map (x - mean) / scale
        mean = mean + m * scale
        scale = scale * sc
    return mean, scale, final, len(steps) > 1


def _dense_layers(final) -> tuple[list[np.ndarray], list[np.ndarray], str]:
    """Float weights (n_in x n_out) and biases on the model's input, kind."""
    from sklearn.neural_network import MLPClassifier
    if isinstance(final, MLPClassifier):
        if final.activation != "relu":
            raise ValueError(f"MLPClassifier activation {final.activation!r}: only 'relu' is supported")
        if final.n_outputs_ != 1 and final.out_activation_ != "softmax":
            raise ValueError("multi-label MLP is not supported")
        Ws = [np.array(w, dtype=np.float64) for w in final.coefs_]
        bs = [np.array(b, dtype=np.float64) for b in final.intercepts_]
        kind = "mlp"
    elif hasattr(final, "coef_") and hasattr(final, "intercept_"):
        Ws = [np.array(final.coef_, dtype=np.float64).T]
        bs = [np.atleast_1d(np.array(final.intercept_, dtype=np.float64))]
        kind = "linear"
    else:
        raise ValueError(f"{type(final).__name__} is not supported: export trees, forests, "
                         "MLPClassifier or linear classifiers")
    if len(final.classes_) == 2 and Ws[-1].shape[1] == 1:
        # binary: class 1 iff z > 0  ==  argmax over (0, z) with ties to class 0
        Ws[-1] = np.hstack([np.zeros_like(Ws[-1]), Ws[-1]])
        bs[-1] = np.concatenate([[0.0], bs[-1]])
    return Ws, bs, kind


def _float_forward(Ws, bs, z):
    h = z
    acts = []
    for k, (W, b) in enumerate(zip(Ws, bs)):
        h = h @ W + b
        if k < len(Ws) - 1:
            h = np.maximum(h, 0.0)
            acts.append(h)
    return acts, h


def _input_stage(mean: np.ndarray, scale: np.ndarray) -> dict:
    """Per-feature integer standardisation (see tx_model): z ~ (x - mean) / scale * 2**Q_IN.

    v = x >> a (floor), clamped to [lo, hi]; z = ((v - c) * m + k) >> r.  The offset
    e = (mean - (2**a - 1) / 2) / 2**a (the floor's mean bias removed) is split into
    the integer c and the fraction e - c, which enters k with the rounding half."""
    a, lo, hi, c, m, r, kk, zmax = [], [], [], [], [], [], [], []
    for mu, sd in zip(mean, scale):
        sd = float(sd) if sd > 0 else 1.0
        aj = max(0, math.floor(math.log2(sd)) - PRE_BITS)
        step = float(1 << aj)
        e = (float(mu) - (step - 1) / 2) / step
        cj = int(round(e))
        cj = max(-(LIM >> aj), min(LIM >> aj, cj))
        frac = e - cj
        d = int(math.ceil(Z_SIGMA * sd / step))
        loj = max(-((LIM + 1) >> aj), cj - d)
        hij = min(LIM >> aj, cj + d)
        dmax = max(cj - loj, hij - cj, 1)
        gain = (1 << Q_IN) * step / sd          # z per unit of d
        rj = -1
        for rr in range(30, -1, -1):
            mj = int(round(gain * (1 << rr)))
            if mj >= 1 and (dmax + 2) * mj + (1 << rr) < ACC_LIM:
                rj = rr
                break
        if rj < 0:
            raise ValueError(f"feature scale {sd} cannot be standardised in 30 bits")
        mj = int(round(gain * (1 << rj)))
        half = (1 << (rj - 1)) if rj else 0
        kj = half - int(round(frac * mj))
        # |(v - c) * m + k| <= dmax * m + |k| < ACC_LIM (checked above: |k| <= m / 2 + half + 1)
        z = max(abs((dmax * mj + kj) >> rj), abs((-dmax * mj + kj) >> rj))
        a.append(aj)
        lo.append(loj)
        hi.append(hij)
        c.append(cj)
        m.append(mj)
        r.append(rj)
        kk.append(kj)
        zmax.append(z)
    return {"IN_A": a, "IN_LO": lo, "IN_HI": hi, "IN_C": c, "IN_M": m, "IN_R": r, "IN_K": kk,
            "zmax": zmax}


def _z_of(x: np.ndarray, st: dict) -> np.ndarray:
    """The input stage in numpy (int64), for calibration."""
    v = np.asarray(x, dtype=np.int64) >> np.array(st["IN_A"])
    v = np.clip(v, np.array(st["IN_LO"]), np.array(st["IN_HI"]))
    return ((v - np.array(st["IN_C"])) * np.array(st["IN_M"]) + np.array(st["IN_K"])) >> np.array(st["IN_R"])


def dense_tables(est, feature_index: Sequence[int], calib: np.ndarray | None = None,
                 weight_bits: int = 16) -> dict:
    """Integer tables of an MLP / linear model (see ``tx_model``).

    ``calib``: rows of the model's input (its columns, integers) used to size the
    hidden layers' power-of-two scales; None: standard-normal inputs (the model's
    standardised space), 4096 seeded rows.  ``weight_bits``: 16 (int16, default) or 8 (int8).
    """
    mean, scale, final, scaled = _split_pipeline(est)
    Ws, bs, kind = _dense_layers(final)
    n_in = Ws[0].shape[0]
    if not scaled:
        # no StandardScaler: standardise with the calibration rows' statistics and fold
        # x = z * s + mu into the first layer
        if calib is None:
            raise ValueError(f"{type(final).__name__} without a StandardScaler: pass calib= (training "
                             "rows) or train it in a Pipeline(StandardScaler(), ...)")
        cx = np.asarray(calib, dtype=np.float64)
        mean = cx.mean(axis=0)
        scale = cx.std(axis=0)
        scale[scale == 0] = 1.0
        bs = [bs[0] + mean @ Ws[0]] + bs[1:]
        Ws = [Ws[0] * scale[:, None]] + Ws[1:]
    if len(feature_index) != n_in:
        raise ValueError(f"feature_index has {len(feature_index)} entries, the model {n_in} inputs")
    if weight_bits not in (8, 16):
        raise ValueError("weight_bits must be 8 or 16")
    wmax = (1 << (weight_bits - 1)) - 1
    st = _input_stage(mean, scale)
    # the model on the standardised input z (real units): the first layer sees z * scale + mean
    # relative to the scaler's output; with a Pipeline the scaler is the standardisation itself.
    if calib is not None:
        zc = _z_of(calib, st) / float(1 << Q_IN)
    else:
        zc = np.random.default_rng(0).standard_normal((4096, n_in))
    acts, _ = _float_forward(Ws, bs, zc)
    hin = np.array(st["zmax"], dtype=np.int64)       # bound of each input of the layer
    q_in = Q_IN
    layers, wq_all, bq_all = [], [], []
    bounds = []
    for k, (W, b) in enumerate(zip(Ws, bs)):
        last = k == len(Ws) - 1
        mw = float(np.max(np.abs(W))) if W.size else 0.0
        qw = 30 if mw == 0 else int(math.floor(math.log2(wmax / mw)))
        while True:
            Wq = np.rint(W * 2.0 ** qw).astype(np.int64)
            bq = np.rint(b * 2.0 ** (q_in + qw)).astype(np.int64)
            bound = int(np.max(np.abs(bq) + np.abs(Wq).T @ hin))
            if np.max(np.abs(Wq)) <= wmax and bound < ACC_LIM:
                break
            qw -= 1
            if qw < -40:
                raise ValueError(f"layer {k}: cannot bound the accumulator below 2**29")
        if last:
            sh, q_out = 0, q_in + qw
            hout = None
        else:
            amax = float(np.max(acts[k])) if acts[k].size else 0.0
            # 1 bit of headroom over the calibration maximum; saturate above
            q_want = 14 if amax <= 0 else int(math.floor(math.log2((H_MAX + 1) / 2 / amax)))
            sh = max(0, q_in + qw - q_want)
            q_out = q_in + qw - sh
            hout = np.full(W.shape[1], H_MAX, dtype=np.int64)
        layers += [W.shape[0], W.shape[1], sh, 0 if last else 1]
        wq_all.append(Wq.T.reshape(-1))            # row-major by output neuron
        bq_all.append(bq)
        bounds.append(bound)
        if hout is not None:
            hin = hout
            q_in = q_out
    n_cls = Ws[-1].shape[1]
    return {"kind": kind, "stage": st, "layers": layers, "W": wq_all, "B": bq_all, "q_out": q_out,
            "n_classes": n_cls, "acc_bounds": bounds, "wtype": "b" if weight_bits == 8 else "h",
            "n_weights": int(sum(w.size + b.size for w, b in zip(wq_all, bq_all)))}


# --------------------------------------------------------------------------- table file writer

_RANGES = MT.RANGES


def _smallest(values, signed_order=("b", "h", "i"), unsigned_order=("B", "H", "i")) -> str:
    vals = list(values)
    lo = min(vals) if vals else 0
    hi = max(vals) if vals else 0
    order = unsigned_order if lo >= 0 else signed_order
    for tc in order:
        a, b = _RANGES[tc]
        if a <= lo and hi <= b:
            return tc
    raise ValueError("value out of 32-bit range")


def _checked(name: str, tc: str, values) -> list[int]:
    vals = [int(v) for v in values]
    a, b = _RANGES[tc]
    for v in vals:
        if not a <= v <= b:
            raise ValueError(f"{name}: {v} does not fit array typecode {tc!r}")
        if abs(v) > LIM + 1:
            raise ValueError(f"{name}: {v} is not a MicroPython small int")
    return vals


def source_commit() -> str:
    """The git commit of this checkout (40 hex digits, ``-dirty`` when host/, hil/ or
    firmware/ have uncommitted changes); "" outside a git checkout."""
    root = paths.repo_root()
    if root is None:
        return ""
    try:
        p = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                           timeout=10)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--", "host", "hil", "firmware"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return (p.stdout.strip() + ("-dirty" if dirty else "")) if p.returncode == 0 else ""


def table_file_bytes(params, dataset_hash: str = "", git_commit: str = "") -> tuple[bytes, int]:
    """The model table file (bytes) of ``params`` (an object with the attributes of
    :meth:`rigloop.codecs.model_table.ModelTables.params`: the tables as
    ``array.array`` or (typecode, values) pairs) and the tables' payload bytes (RAM on
    the board, NAMES and FEATURES excluded).  ValueError on a value that does not fit
    its type or is not a MicroPython small int."""
    p = params
    kind = str(p.KIND)
    trees = kind in ("tree", "forest")
    fi = [int(i) for i in p.FEATURES]
    fields: dict[str, Any] = {"kind": kind, "n_classes": int(p.N_CLASSES), "n_inputs": len(fi),
                              "feat_width": (max(fi) + 1) if fi else 0, "schema_hash": p.SCHEMA_HASH,
                              "dataset_hash": dataset_hash or "", "git_commit": git_commit or ""}
    def values(name):
        v = getattr(p, name)
        return (v.typecode, v) if hasattr(v, "typecode") else v

    if trees:
        fields.update(n_trees=int(p.N_TREES), n_nodes=len(values("NF")[1]),
                      n_rows=len(values("VAL")[1]) // int(p.N_CLASSES), val_q=int(p.VAL_Q))
    else:
        if not -128 <= int(p.Q_OUT) <= 127:
            raise ValueError(f"Q_OUT {p.Q_OUT} does not fit the header's int8")
        fields.update(n_layers=int(p.N_LAYERS), q_in=int(p.Q_IN), q_out=int(p.Q_OUT), h_max=int(p.H_MAX))
    tables: list[tuple[str, str, Any]] = [("NAMES", "B", MT.names_table(p.NAME, list(p.CLASSES))),
                                          ("FEATURES", "H", _checked("FEATURES", "H", fi))]
    ram = 0
    for name, _ in MT.table_layout(kind, fields.get("n_layers", 0))[2:]:
        tc, vals = values(name)
        tables.append((name, tc, _checked(name, tc, vals)))
        ram += len(tables[-1][2]) * MT.ITEM_BYTES[tc]
    try:
        return MT.build(fields, tables), ram
    except MT.ModelTableError as e:
        raise ValueError(str(e)) from None


def _write_tables(out: Path, params, dataset_hash: str, git_commit: str) -> tuple[int, int]:
    raw, ram = table_file_bytes(params, dataset_hash, git_commit)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(raw)
    return len(raw), ram


def mpy_bytes(path: Path) -> int:
    """Size of ``path`` compiled with mpy-cross (bytecode .mpy)."""
    from rigloop.firmware_tools import fwcheck
    with tempfile.TemporaryDirectory() as td:
        n, err = fwcheck.compile_module(Path(path), Path(td))
    if n is None:
        raise ValueError(f"{path}: mpy-cross failed: {err}")
    return n


def export(est, feature_names: list[str], feature_index: list[int], schema_hash: str, out: Path,
           classes: list[str] | None = None, name: str | None = None, calib: np.ndarray | None = None,
           weight_bits: int = 16, dataset_hash: str = "", git_commit: str | None = None) -> dict:
    """Write the model table file ``out`` holding ``est`` as integer tables.

    Parameters
    ----------
    est : fitted classifier (see the module docstring); its columns are the features
        ``feature_names`` (len n_features_in_), found in the firmware's ``feat`` at
        ``feature_index``.
    schema_hash : the feature layout's hash (at most 32 ASCII characters); the firmware
        refuses a model whose ``SCHEMA_HASH`` differs.
    out : path of the table file (the caller chooses it; ``.bin``, the firmware's names
        are ``tx_model_formation.bin`` and ``tx_model_dysfunction.bin``).
    classes : class names in the order of ``est.classes_`` (default: str of them).
    name : a label written into the file (``NAME``).
    calib : dense models only: integer rows of the model's input sizing the hidden
        layers' scales (default: standard-normal rows in the standardised space).
    weight_bits : dense models only: 16 (int16 storage, default) or 8 (int8).
    dataset_hash : the training data set's hash, recorded in the header ("" unknown;
        at most 32 ASCII characters).
    git_commit : the commit recorded in the header (None: this checkout's,
        :func:`source_commit`; "" none).  The same model, hashes and commit give the
        same bytes.

    Returns
    -------
    dict: path, file_bytes (the file: flash on the board), ram_bytes (payload bytes of
    the tables, computed; what the board's heap holds after loading, plus array
    headers, see :func:`measure_ram_micropython`), kind, n_nodes (trees) or n_weights
    (dense), and details.  Raises ValueError for an unsupported estimator, mismatched
    arguments, ``out`` named ``.py`` or a value that does not fit its table.
    """
    out = Path(out)
    if out.suffix == ".py":
        raise ValueError(f"{out}: the exporter writes binary model tables; name the file .bin")
    est_classes = list(getattr(est, "classes_", []))
    if classes is None:
        classes = [str(c) for c in est_classes]
    classes = [str(c) for c in classes]
    if len(classes) != len(est_classes):
        raise ValueError(f"classes has {len(classes)} names, the estimator {len(est_classes)} classes")
    if len(classes) < 2 or len(classes) > 255:
        raise ValueError("2..255 classes are supported")
    n_in = int(getattr(est, "n_features_in_", len(feature_index)))
    if len(feature_index) != n_in or len(feature_names) != n_in:
        raise ValueError(f"feature_names ({len(feature_names)}) and feature_index ({len(feature_index)}) "
                         f"must name the estimator's {n_in} input columns")
    if any(int(i) < 0 or int(i) > 65535 for i in feature_index):
        raise ValueError("feature_index entries must be 0..65535")
    if not isinstance(schema_hash, str):
        raise ValueError("schema_hash must be a string")
    fi = [int(i) for i in feature_index]
    # an attribute holder standing in for the generated module: the header values and the
    # (typecode, values) tables are set by name, as the firmware's tx_model reads them
    p: Any = MT.ModelParams()
    p.NAME, p.SCHEMA_HASH, p.CLASSES, p.N_CLASSES, p.FEATURES = (name or type(est).__name__, schema_hash,
                                                                  tuple(classes), len(classes), tuple(fi))
    info: dict[str, Any] = {"path": str(out)}
    is_tree = hasattr(est, "tree_") or (hasattr(est, "estimators_") and hasattr(est, "n_estimators")
                                        and all(hasattr(t, "tree_") for t in est.estimators_))
    if is_tree:
        tt = tree_tables(est, fi)
        kind = "tree" if not hasattr(est, "estimators_") else "forest"
        codes = tt["roots"] + tt["left"] + tt["right"]
        ctc = _smallest(codes, ("h", "i"), ("h", "i"))
        if tt["n_trees"] >= 32768:
            raise ValueError("at most 32767 trees (class sums < 2**30)")
        p.KIND, p.N_TREES, p.VAL_Q = kind, tt["n_trees"], VAL_Q
        p.ROOTS, p.NF, p.THR = (ctc, tt["roots"]), (_smallest(tt["nf"], ("h",), ("B", "H")), tt["nf"]), ("i", tt["thr"])
        p.LEFT, p.RIGHT, p.VAL = (ctc, tt["left"]), (ctc, tt["right"]), ("H", tt["val"])
        info.update(kind=kind, n_nodes=len(tt["nf"]), n_trees=tt["n_trees"], n_leaf_rows=tt["n_rows"])
    else:
        dt = dense_tables(est, fi, calib=calib, weight_bits=weight_bits)
        kind = dt["kind"]
        st = dt["stage"]
        nl = len(dt["W"])
        p.KIND, p.Q_IN, p.Q_OUT, p.H_MAX, p.N_LAYERS = kind, Q_IN, dt["q_out"], H_MAX, nl
        for k, tc in (("IN_A", "B"), ("IN_LO", "i"), ("IN_HI", "i"), ("IN_C", "i"), ("IN_M", "i"), ("IN_K", "i"),
                      ("IN_R", "B")):
            setattr(p, k, (tc, st[k]))
        p.LAYERS = ("h", dt["layers"])
        for li in range(nl):
            setattr(p, f"W{li}", (dt["wtype"], dt["W"][li]))
            setattr(p, f"B{li}", ("i", dt["B"][li]))
        info.update(kind=kind, n_weights=dt["n_weights"], layers=dt["layers"], acc_bounds=dt["acc_bounds"],
                    q_out=dt["q_out"])
    commit = source_commit() if git_commit is None else git_commit
    n, ram = _write_tables(out, p, dataset_hash, commit)
    info["file_bytes"] = n
    info["ram_bytes"] = ram
    info["ram_basis"] = "table payload bytes, computed (MicroPython array headers extra)"
    return info


def convert_module(module_path: Path | str, out: Path | str, dataset_hash: str = "",
                   git_commit: str | None = None) -> dict:
    """Write the tables of a generated model module (``.py``, as exports before the
    table files wrote them) into the model table file ``out``, the same numbers and
    typecodes.  Returns path, file_bytes, ram_bytes."""
    mod = load_params(module_path)
    commit = source_commit() if git_commit is None else git_commit
    n, ram = _write_tables(Path(out), mod, dataset_hash, commit)
    return {"path": str(out), "file_bytes": n, "ram_bytes": ram}


# --------------------------------------------------------------------------- loading, checks

def load_params(path: Path | str, expected_hash: str | None = None):
    """The model at ``path`` as an object with the attributes ``tx_model.Model`` reads:
    a model table file (``.bin``, parsed by ``rigloop.codecs.model_table``) or a
    generated module (``.py``, older exports; imported, a fresh module object each
    call).  With ``expected_hash``, refuse it (ValueError) when its SCHEMA_HASH
    differs.  FileNotFoundError when there is no file; ValueError when it is no model."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such model file")
    if path.suffix != ".py":
        mod = MT.read(path).params()
        mod.PATH = str(path)
    else:
        spec = importlib.util.spec_from_file_location(f"_rigloop_model_{abs(hash(str(path.resolve())))}", path)
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        for k in ("FORMAT", "KIND", "SCHEMA_HASH", "CLASSES", "FEATURES"):
            if not hasattr(mod, k):
                raise ValueError(f"{path}: not a generated model module ({k} missing): export it with "
                                 "rigloop.classifier.export.export")
    if expected_hash is not None:
        check_schema(mod, expected_hash)
    return mod


def check_schema(params, expected_hash: str) -> None:
    """Raise ValueError naming both hashes when ``params`` (loaded model or path) was
    exported for another feature layout."""
    mod = _module(params)
    got = getattr(mod, "SCHEMA_HASH", None)
    if got != expected_hash:
        where = getattr(mod, "PATH", None) or getattr(mod, "__file__", None) or "model"
        raise ValueError(f"{where}: model SCHEMA_HASH {got!r} does not match the expected "
                         f"{expected_hash!r}: {SCHEMA_HINT}")


def _module(params):
    return load_params(params) if isinstance(params, (str, Path)) else params


def predict_int(params, X_int: np.ndarray, full: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Run the exported model through the firmware runtime (``tx_model``) under CPython.

    ``X_int``: (n, n_features) integers, the estimator's columns (as given to
    ``est.predict``), or with ``full=True`` whole ``feat`` vectors.  Returns
    (class indices into CLASSES, confidences Q8), both int64 arrays of length n.
    """
    from array import array
    mod = _module(params)
    rt = runtime()
    m = rt.Model(mod)
    X = np.asarray(X_int)
    if X.ndim != 2:
        raise ValueError("X_int must be 2-D (rows x features)")
    if not np.issubdtype(X.dtype, np.integer):
        if not np.all(np.isfinite(X)) or not np.all(X == np.rint(X)):
            raise ValueError("X_int must hold integers (the firmware's feature values)")
    X = X.astype(np.int64)
    if X.size and np.max(np.abs(X)) > LIM:
        raise ValueError("feature values must satisfy |v| < 2**30")
    fidx = list(mod.FEATURES)
    if full:
        width = X.shape[1]
        if fidx and max(fidx) >= width:
            raise ValueError(f"full rows have {width} features, the model reads index {max(fidx)}")
    else:
        if X.shape[1] != len(fidx):
            raise ValueError(f"X_int has {X.shape[1]} columns, the model {len(fidx)} features")
        width = (max(fidx) + 1) if fidx else 1
    feat = array("i", [0] * width)
    cls = np.zeros(len(X), dtype=np.int64)
    conf = np.zeros(len(X), dtype=np.int64)
    pred = m.predict
    for r, row in enumerate(X.tolist()):
        if full:
            for j, v in enumerate(row):
                feat[j] = v
        else:
            for j, v in zip(fidx, row):
                feat[j] = v
        cls[r] = pred(feat)
        conf[r] = m.conf
    return cls, conf


# --------------------------------------------------------------------------- MicroPython

def micropython_script_with(modules: dict[str, Path], body: str, data: dict[str, Path] | None = None) -> str:
    """A MicroPython script that writes each generated module ``modules[name]``, compiled
    by mpy-cross, into the VM as ``/lib/<name>.mpy`` (as a board imports it), and each
    file ``data[name]`` as is into ``/lib/<name>`` (model table files), then runs
    ``body`` (which may import or load them)."""
    from rigloop.firmware_tools import fwcheck
    head = []
    with tempfile.TemporaryDirectory() as td:
        for mod, src in modules.items():
            out = Path(td) / f"{mod}.mpy"
            p = subprocess.run(fwcheck.mpy_cross_exe() + ["-o", str(out), str(src)],
                               capture_output=True, text=True)
            if p.returncode != 0:
                raise ValueError(f"{src}: mpy-cross failed: {p.stderr or p.stdout}")
            head.append(f"_f = open('/lib/{mod}.mpy', 'wb')\n_f.write({out.read_bytes()!r})\n_f.close()\n")
    for name, src in (data or {}).items():
        head.append(f"_f = open('/lib/{name}', 'wb')\n_f.write({Path(src).read_bytes()!r})\n_f.close()\n")
    return "".join(head) + ("del _f\n" if head else "") + textwrap.dedent(body)


def measure_ram_micropython(table_path: Path) -> dict:
    """Load the model table file under the MicroPython WebAssembly port and measure the
    heap it keeps (``gc.mem_alloc()`` after ``gc.collect()``, before and after
    ``tx_model.load``: the tables), and the heap ``tx_model.Model`` adds (its buffers).
    Returns module_heap_bytes (the tables, as the generated module's import was
    measured) and model_heap_bytes."""
    from rigloop.firmware_tools import mp
    body = """
    import gc
    import tx_model
    gc.collect(); a0 = gc.mem_alloc()
    t = tx_model.load('/lib/_rl_params.bin')
    gc.collect(); a1 = gc.mem_alloc()
    m = tx_model.Model(t)
    gc.collect(); a2 = gc.mem_alloc()
    print("RAM", a1 - a0, a2 - a1)
    """
    r = mp.run_micropython("shorthop_tx", micropython_script_with({}, body, {"_rl_params.bin": Path(table_path)}))
    if r.returncode != 0:
        raise RuntimeError(f"MicroPython run failed: {r.stderr[-2000:]}")
    for ln in r.stdout.splitlines():
        if ln.startswith("RAM "):
            _, a, b = ln.split()
            return {"module_heap_bytes": int(a), "model_heap_bytes": int(b)}
    raise RuntimeError("MicroPython run printed no RAM line: " + r.stdout[-500:])
