"""Fixed-point export of scikit-learn classifiers (rigloop.classifier.export) into model
table files (rigloop.codecs.model_table) and their in-firmware loading and inference
(firmware/shorthop_tx/tx_model.py): parity with scikit-learn, scikit-learn's float32
threshold rule at every node on both sides, CPython vs MicroPython bit-identity,
allocation-free predict under ``micropython.heap_lock()``, the schema-hash refusal,
golden file bytes on both sides, deterministic files, and the loader's refusal of
missing, truncated and corrupt files."""
from __future__ import annotations

import array
from pathlib import Path

import numpy as np
import pytest
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.ensemble import RandomForestClassifier
from sklearn.linear_model import LogisticRegression
from sklearn.neural_network import MLPClassifier
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.tree import DecisionTreeClassifier

from rigloop.firmware_tools import fwcheck
from rigloop.firmware_tools import mp
from rigloop.firmware_tools import paths
from rigloop.classifier import export as ME
from rigloop.classifier.export import check_schema, export, predict_int

LIM = (1 << 30) - 1
HASH = "feat-v3-0123abcd"
NAMES = ["big_a", "big_b", "mid", "q8", "sev", "small", "fullrange", "offset"]
FIDX = [0, 5, 9, 12, 14, 20, 30, 40]       # where the columns sit in the firmware's feat
CLASSES = ["normal", "stickslip", "whirl", "bounce"]
TX = paths.firmware_root() / "shorthop_tx"


def synth(n: int, seed: int, k: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Integer features like the firmware's: magnitudes up to 2**30 (float32 rounds
    above 2**24), Q8 ratios, 0/1/2 severities, small values; overlapping classes."""
    rng = np.random.default_rng(seed)
    y = rng.integers(0, k, n)
    cols = [3e8 + 4e7 * y + rng.normal(0, 6e7, n),
            -2e8 + 3e7 * (y % 2) + rng.normal(0, 5e7, n),
            1e7 * y + rng.normal(0, 2.5e7, n),
            np.clip(100 + 30 * y + rng.normal(0, 40, n), 0, 255),
            rng.integers(0, 3, n) + (y == 2),
            5 * y + rng.normal(0, 8, n),
            rng.normal(0, 2.5e8, n),
            2 ** 29 + 1e6 * y + rng.normal(0, 3e6, n)]
    X = np.clip(np.column_stack(cols).round(), -LIM, LIM).astype(np.int64)
    return X, y


@pytest.fixture(scope="module")
def data():
    X, y = synth(6000, 7)
    Xt, yt = synth(3000, 8)
    assert np.max(np.abs(X)) > 2 ** 28 and np.min(np.abs(X[:, 4])) == 0
    return X, y, Xt, yt


@pytest.fixture(scope="module")
def models(data, tmp_path_factory):
    X, y, _, _ = data
    out = tmp_path_factory.mktemp("models")
    ests = {"dt": DecisionTreeClassifier(max_depth=10, random_state=0),
            "rf": RandomForestClassifier(n_estimators=20, max_depth=8, random_state=0),
            "mlp": make_pipeline(StandardScaler(), MLPClassifier((32, 16), max_iter=500, random_state=0)),
            "mlp1": make_pipeline(StandardScaler(), MLPClassifier((24,), max_iter=500, random_state=0)),
            "lda": LinearDiscriminantAnalysis(),
            "lr": make_pipeline(StandardScaler(), LogisticRegression(max_iter=1000))}
    res = {}
    for k, est in ests.items():
        est.fit(X, y)
        kw = {"calib": X} if k == "lda" else {}
        info = export(est, NAMES, FIDX, HASH, out / f"m_{k}.bin", CLASSES, name=k, git_commit="", **kw)
        res[k] = (est, info)
    return res


# ---------------------------------------------------------------- parity with scikit-learn

@pytest.mark.parametrize("k", ["dt", "rf"])
@pytest.mark.slow
def test_trees_agree_exactly_with_sklearn(models, data, k):
    est, info = models[k]
    _, _, Xt, _ = data
    c, conf = predict_int(info["path"], Xt)
    assert np.array_equal(c, est.predict(Xt))          # classes_ are 0..3: index == label
    p = est.predict_proba(Xt)
    want = np.minimum(255, np.floor(p[np.arange(len(Xt)), c] * 256 + 0.5))
    assert np.max(np.abs(conf - want)) <= 1            # Q15 leaves: at most one Q8 LSB off
    assert info["kind"] == ("tree" if k == "dt" else "forest") and info["n_nodes"] > 100


@pytest.mark.parametrize("k", ["mlp", "mlp1", "lda", "lr"])
@pytest.mark.slow
def test_dense_models_agree_with_sklearn(models, data, k):
    est, info = models[k]
    _, _, Xt, _ = data
    c, conf = predict_int(info["path"], Xt)
    ref = est.predict(Xt)
    assert np.mean(c == ref) >= 0.995, (k, np.mean(c == ref))
    pw = est.predict_proba(Xt).max(axis=1)
    same = c == ref
    err = np.abs(conf[same] - np.minimum(255, np.floor(pw[same] * 256 + 0.5)))
    assert np.max(err) <= 3, np.max(err)               # fixed-point softmax of the winner, Q8
    for b in info["acc_bounds"]:
        assert 0 < b < 2 ** 29


@pytest.mark.slow
def test_binary_models_decide_by_sign(tmp_path):
    X, y = synth(3000, 3, k=2)
    Xt, _ = synth(1500, 4, k=2)
    for est in (make_pipeline(StandardScaler(), LogisticRegression()),
                make_pipeline(StandardScaler(), MLPClassifier((16,), max_iter=500, random_state=1))):
        est.fit(X, y)
        info = export(est, NAMES, FIDX, HASH, tmp_path / "b.bin", ["a", "b"])
        c, _ = predict_int(info["path"], Xt)
        assert np.mean(c == est.predict(Xt)) >= 0.995


@pytest.mark.slow
def test_int8_weights_also_export(models, data, tmp_path):
    est, _ = models["mlp1"]
    _, _, Xt, _ = data
    info = export(est, NAMES, FIDX, HASH, tmp_path / "m8.bin", CLASSES, weight_bits=8)
    P = ME.load_params(info["path"])
    assert P.W0.typecode == "b" and P.W1.typecode == "b" and P.B0.typecode == "i"
    assert info["file_bytes"] < models["mlp1"][1]["file_bytes"]     # int8 weights: a smaller file
    c, _ = predict_int(info["path"], Xt)
    assert np.mean(c == est.predict(Xt)) >= 0.95       # coarser: int8 is the small option


@pytest.mark.slow
def test_predict_int_full_rows_match_column_rows(models, data):
    _, info = models["rf"]
    _, _, Xt, _ = data
    full = np.zeros((200, 45), dtype=np.int64)
    full[:, FIDX] = Xt[:200]
    full[:, 1] = 12345                                   # unused features do not matter
    a = predict_int(info["path"], Xt[:200])
    b = predict_int(info["path"], full, full=True)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    with pytest.raises(ValueError, match="2\\*\\*30"):
        predict_int(info["path"], np.full((1, 8), 1 << 30))


# ---------------------------------------------------------------- thresholds

def test_integer_threshold_rule_on_float32_edges():
    # around 2**28 float32 steps by 32: thresholds between representable values and on them
    base = np.float32(2 ** 28 + 96)
    thr = np.array([float(base), float(base) + 16.0, float(base) - 16.0, float(base) + 0.5,
                    -float(base) - 16.0, 3.5, -0.5, 1e12, -1e12, 16777216.5, 16777217.0])
    T = ME.tree_thresholds(thr)
    for t, th in zip(T, thr):
        xs = np.arange(int(t) - 80, int(t) + 81, dtype=np.int64)
        xs = xs[np.abs(xs) <= LIM]
        assert np.array_equal(xs <= t, xs.astype(np.float32).astype(np.float64) <= th), th
    assert T[7] == LIM and T[8] == -LIM - 1
    # float32 rounding matters: naive floor(threshold) would be wrong for some
    assert any(int(t) != int(np.floor(th)) for t, th in zip(T[:5], thr[:5]))


def _probe_rows(tree, tables, tree_index, base):
    """For every internal node: rows that reach it with its feature at T and at T+1
    (interval constraints of the ancestors, others from ``base``)."""
    tr = tree.tree_
    codes = tables["node_code"][tree_index]
    rows, meta = [], []
    stack = [(0, np.full(base.shape, -LIM, dtype=np.int64), np.full(base.shape, LIM, dtype=np.int64))]
    while stack:
        n, lo, hi = stack.pop()
        if tr.children_left[n] == -1:
            continue
        f = int(tr.feature[n])
        T = tables["thr"][codes[n]]
        for x, side in ((T, "L"), (T + 1, "R")):
            assert lo[f] <= x <= hi[f], "a node must be reachable on both sides by integers"
            r = np.clip(base, lo, hi)
            r[f] = x
            rows.append(r)
            meta.append((n, side))
        hl = hi.copy()
        hl[f] = min(hl[f], T)
        lr = lo.copy()
        lr[f] = max(lr[f], T + 1)
        stack.append((int(tr.children_left[n]), lo, hl))
        stack.append((int(tr.children_right[n]), lr, hi))
    return np.array(rows), meta


@pytest.mark.parametrize("k", ["dt", "rf"])
@pytest.mark.slow
def test_every_threshold_both_sides_like_sklearn(models, data, k):
    est, info = models[k]
    _, _, Xt, _ = data
    rt = ME.runtime()
    P = ME.load_params(info["path"], HASH)
    m = rt.Model(P, HASH)
    tt = ME.tree_tables(est, FIDX)
    assert list(P.THR) == tt["thr"]
    # node level: every internal node, x = T and T + 1 against float32(x) <= threshold
    n_checked = 0
    differs_from_floor = 0
    for i, (t_i, thr_f) in enumerate(zip(tt["thr"], tt["thr_float"])):
        for x in (t_i, t_i + 1):
            if abs(x) <= LIM:
                # float64(float32(x)) <= threshold, as sklearn's C code compares; NumPy 2 would compare
                # np.float32(x) <= python_float in float32 (NEP 50), which is not the rule
                assert m.node_left(i, x) == (float(np.float32(x)) <= thr_f), (i, x, thr_f)
                n_checked += 1
        differs_from_floor += int(t_i != int(np.floor(thr_f)))
    assert n_checked >= 2 * len(tt["thr"]) - 2
    assert differs_from_floor > 0            # the data puts thresholds where float32 rounds
    # reached nodes: whole vectors through each tree, sklearn's own decision path
    trees = est.estimators_ if k == "rf" else [est]
    feat = array.array("i", [0] * (max(FIDX) + 1))
    total = 0
    for ti, tree in enumerate(trees):
        rows, meta = _probe_rows(tree, tt, ti, Xt[ti].copy())
        path = tree.decision_path(rows.astype(np.float64))
        leaves = tree.apply(rows.astype(np.float64))
        for r, (n, side) in enumerate(meta):
            child = tree.tree_.children_left[n] if side == "L" else tree.tree_.children_right[n]
            assert path[r, n] and path[r, child], "probe must reach the node and take that side"
            for j, v in zip(FIDX, rows[r]):
                feat[j] = int(v)
            assert m.leaf_row(ti, feat) == ~tt["node_code"][ti][int(leaves[r])]
        total += len(meta)
        if k == "dt":
            c, _ = predict_int(P, rows)
            assert np.array_equal(c, est.predict(rows.astype(np.float64)))
    assert total == 2 * info["n_nodes"]


# ---------------------------------------------------------------- smoothing

def test_smoother_majority_ties_to_most_recent_and_mean_conf():
    rt = ME.runtime()
    s = rt.Smoother(4, 3)
    # windows: [1] [1,2] [1,2,1] [1,2,1,2] [2,1,2,0] [1,2,0,0]
    out, confs = [], []
    for c, q in ((1, 100), (2, 50), (1, 0), (2, 10), (0, 255), (0, 1)):
        out.append(s.push(c, q))
        confs.append(s.conf)
    assert out == [1, 2, 1, 2, 2, 0]
    assert confs == [100, 75, 50, 40, 78, 66] and s.count == 4
    # brute-force reference over a random stream
    rng = np.random.default_rng(5)
    s3 = rt.Smoother(5, 4)
    hist: list[tuple[int, int]] = []
    for _ in range(400):
        c, q = int(rng.integers(0, 4)), int(rng.integers(0, 256))
        got = s3.push(c, q)
        hist = (hist + [(c, q)])[-5:]
        cnt = {k: sum(1 for h in hist if h[0] == k) for k in range(4)}
        best = max(cnt.values())
        want = next(h[0] for h in reversed(hist) if cnt[h[0]] == best)
        assert got == want and s3.conf == sum(h[1] for h in hist) // len(hist)
    with pytest.raises(ValueError):
        s3.push(4, 0)


# ---------------------------------------------------------------- schema hash

@pytest.mark.slow
def test_schema_hash_mismatch_is_refused(models):
    _, info = models["dt"]
    with pytest.raises(ValueError) as e:
        check_schema(info["path"], "feat-v4-ffff")
    msg = str(e.value)
    assert HASH in msg and "feat-v4-ffff" in msg and "retrain or export for this feature layout" in msg
    with pytest.raises(ValueError, match="retrain or export for this feature layout"):
        ME.load_params(info["path"], "other")
    check_schema(info["path"], HASH)           # the right hash passes
    P = ME.load_params(info["path"])
    with pytest.raises(ValueError) as e2:
        ME.runtime().Model(P, "feat-v4-ffff")    # the firmware refuses it too
    assert HASH in str(e2.value) and "feat-v4-ffff" in str(e2.value)


@pytest.mark.slow
def test_generated_module_contents(models):
    _, info = models["rf"]
    P = ME.load_params(info["path"])
    assert P.SCHEMA_HASH == HASH and P.CLASSES == tuple(CLASSES) and P.FEATURES == tuple(FIDX)
    assert P.KIND == "forest" and P.N_TREES == 20
    assert max(P.VAL) <= 32768 and all(abs(v) <= LIM + 1 for v in P.THR)
    ram = sum(len(getattr(P, a)) * getattr(P, a).itemsize for a in ("ROOTS", "NF", "THR", "LEFT", "RIGHT", "VAL"))
    assert info["ram_bytes"] == ram


@pytest.mark.slow
def test_export_input_errors(models, tmp_path):
    est, _ = models["dt"]
    with pytest.raises(ValueError, match="feature_index"):
        export(est, NAMES, FIDX[:-1], HASH, tmp_path / "x.bin", CLASSES)
    with pytest.raises(ValueError, match="classes"):
        export(est, NAMES, FIDX, HASH, tmp_path / "x.bin", CLASSES[:3])
    with pytest.raises(ValueError, match="StandardScaler"):
        export(LinearDiscriminantAnalysis().fit(*synth(300, 1)), NAMES, FIDX, HASH, tmp_path / "x.bin", CLASSES)


# ---------------------------------------------------------------- mpy-cross

@pytest.mark.slow
def test_mpy_cross_compiles_the_runtime(models, tmp_path):
    n, err = fwcheck.compile_module(TX / "tx_model.py", tmp_path)
    assert n and not err, err
    for k, (_, info) in models.items():
        assert info["file_bytes"] == Path(info["path"]).stat().st_size, k
        # the file is the tables' payload plus the 160-byte header, descriptors and NAMES
        assert 0 < info["file_bytes"] - info["ram_bytes"] < 160 + 8 * 20 + 64, k


# ---------------------------------------------------------------- MicroPython

MP_BODY = """
import gc
import array
import tx_model
try:
    import micropython
    MP = True
except ImportError:
    MP = False

# not a closure: calling a closure over more than 5 cells allocates its argument array
# bound methods are taken before the lock (creating one allocates)
def run(n, nf, X, feat, fi, res, m, sm, pred, push):
    for r in range(n):
        o = r * nf
        for j in range(nf):
            feat[fi[j]] = X[o + j]
        c = pred(feat)
        res[4 * r] = c
        res[4 * r + 1] = m.conf
        res[4 * r + 2] = push(c, m.conf)
        res[4 * r + 3] = sm.conf

def vectors(mod, xbytes):
    P = tx_model.load("/lib/" + mod + ".bin", %(hash)r)
    m = tx_model.Model(P, %(hash)r)
    fi = array.array("H", P.FEATURES)
    nf = len(fi)
    X = array.array("i", xbytes)
    n = len(X) // nf
    feat = array.array("i", [0] * (max(P.FEATURES) + 1))
    res = array.array("i", [0] * (4 * n))
    sm = tx_model.Smoother(5, P.N_CLASSES)
    pred = m.predict
    push = sm.push
    heap = 0
    ok = True
    if MP:
        gc.collect(); gc.disable(); a0 = gc.mem_alloc(); micropython.heap_lock()
    try:
        run(n, nf, X, feat, fi, res, m, sm, pred, push)
    except MemoryError:
        ok = False
    finally:
        if MP:
            micropython.heap_unlock(); heap = gc.mem_alloc() - a0; gc.enable()
    print("MODEL", mod, n, heap, ok)
    for r in range(n):
        print("%%d %%d %%d %%d" %% (res[4 * r], res[4 * r + 1], res[4 * r + 2], res[4 * r + 3]))
    # control: the same harness sees an allocation
    if MP:
        gc.collect(); gc.disable(); a0 = gc.mem_alloc(); micropython.heap_lock()
    try:
        bad = [pred(feat)]
    except MemoryError:
        ok = False
    finally:
        if MP:
            micropython.heap_unlock(); heap = gc.mem_alloc() - a0; gc.enable()
    print("CONTROL", heap, ok)
"""


def _cpython_lines(info, X):
    """What the MicroPython run prints, computed by the runtime in this process."""
    rt = ME.runtime()
    P = ME.load_params(info["path"])
    c, conf = predict_int(P, X)
    sm = rt.Smoother(5, P.N_CLASSES)
    out = []
    for a, b in zip(c.tolist(), conf.tolist()):
        s = sm.push(a, b)
        out.append(f"{a} {b} {s} {sm.conf}")
    return out


def _vectors(models, data, k):
    est, info = models[k]
    _, _, Xt, _ = data
    rng = np.random.default_rng(11)
    ext = [np.full(8, LIM), np.full(8, -LIM), np.zeros(8, dtype=np.int64),
           rng.integers(-LIM, LIM + 1, (20, 8))]
    X = [Xt[:300]] + [np.atleast_2d(e) for e in ext]
    if k in ("dt", "rf"):
        tt = ME.tree_tables(est, FIDX)
        trees = est.estimators_ if k == "rf" else [est]
        step = 1 if k == "dt" else 4                          # every 4th tree of the forest
        for ti in range(0, len(trees), step):
            rows, _ = _probe_rows(trees[ti], tt, ti, Xt[ti].copy())
            X.append(rows)
    return np.vstack(X).astype(np.int64)


@pytest.mark.micropython
@pytest.mark.slow
def test_micropython_bit_identical_and_allocation_free(models, data):
    ks = ["dt", "rf", "mlp", "lda"]
    files = {f"_m_{k}.bin": Path(models[k][1]["path"]) for k in ks}
    body = MP_BODY % {"hash": HASH}
    vecs = {k: _vectors(models, data, k) for k in ks}
    for k in ks:
        raw = array.array("i", vecs[k].reshape(-1).tolist()).tobytes()
        body += f"vectors('_m_{k}', {raw!r})\n"
    script = ME.micropython_script_with({}, body, files)
    r = mp.run_micropython("shorthop_tx", script, heapsize=16 * 1024 * 1024)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stdout.splitlines()
    pos = 0
    for k in ks:
        head = lines[pos].split()
        n = len(vecs[k])
        assert head == ["MODEL", f"_m_{k}", str(n), "0", "True"], (k, head)
        got = lines[pos + 1:pos + 1 + n]
        want = _cpython_lines(models[k][1], vecs[k])
        assert got == want, (k, next(i for i, (a, b) in enumerate(zip(got, want)) if a != b))
        ctl = lines[pos + 1 + n].split()
        assert ctl[0] == "CONTROL" and (ctl[1] != "0" or ctl[2] == "False"), ctl   # creating a list allocates
        pos += n + 2
    assert pos == len(lines)


# ---------------------------------------------------------------- the model table file

from rigloop.codecs import model_table as MT  # noqa: E402

# A two-tree forest over feat[2] and feat[5], three classes, by hand:
#   tree 0: node 0 feat[2] <= 10 ? row 0 : node 1;  node 1 feat[5] <= -3 ? row 1 : row 2
#   tree 1: node 2 feat[5] <= 100 ? row 2 : row 0
# rows (Q15): 0 = (1, 0, 0), 1 = (0, 1, 0), 2 = (0.25, 0.25, 0.5)
GOLDEN_FIELDS = {"kind": "forest", "n_classes": 3, "n_inputs": 2, "feat_width": 6, "n_trees": 2,
                 "n_nodes": 3, "n_rows": 3, "val_q": 15, "schema_hash": "golden-0001",
                 "dataset_hash": "ds-0123", "git_commit": "0123456789abcdef0123456789abcdef01234567"}
GOLDEN_TABLES = [("NAMES", "B", MT.names_table("golden", ["a", "b", "c"])), ("FEATURES", "H", [2, 5]),
                 ("ROOTS", "h", [0, 2]), ("NF", "B", [2, 5, 5]), ("THR", "i", [10, -3, 100]),
                 ("LEFT", "h", [~0, ~1, ~2]), ("RIGHT", "h", [1, ~2, ~0]),
                 ("VAL", "H", [32768, 0, 0, 0, 32768, 0, 8192, 8192, 16384])]
# the file, byte for byte (offsets: tx_model's docstring, docs/classifier.md)
GOLDEN_HEX = (
    "524c544d0100a000"  # 0 magic RLTM, version 1, header 160 B
    "22010000"          # 8 file bytes 290
    "6994a76f"          # 12 body CRC-32 of bytes 160..289
    "0203020006000800"  # 16 kind 2 forest, 3 classes, 2 inputs, width 6, 8 tables
    "02000000"          # 24 2 trees, 0 layers
    "0300000003000000"  # 28 3 nodes, 3 rows
    "0f00000000000000"  # 36 Q15, q_in 0, q_out 0, pad, h_max 0
    + "676f6c64656e2d30303031".ljust(64, "0")      # 44 schema hash
    + "64732d30313233".ljust(64, "0")              # 76 dataset hash
    + "30313233343536373839616263646566303132333435363738396162636465663031323334353637".ljust(96, "0")
    + "77e53013"        # 156 header CRC-32 of bytes 0..155
    # descriptors: typecode, 3 zero bytes, u32 count
    "420000000d000000" "4800000002000000" "6800000002000000" "4200000003000000"
    "6900000003000000" "6800000003000000" "6800000003000000" "4800000009000000"
    "676f6c64656e00610062006300"                   # NAMES "golden\0a\0b\0c\0"
    "02000500"                                     # FEATURES
    "00000200"                                     # ROOTS
    "020505"                                       # NF
    "0a000000fdffffff64000000"                     # THR
    "fffffefffdff" "0100fdffffff"                  # LEFT, RIGHT
    "008000000000" "000000800000" "002000200040"   # VAL
)
# (feat[2], feat[5]) -> (class, conf Q8)
GOLDEN_DECISIONS = {(0, 0): (0, 160), (11, -3): (1, 160), (11, 50): (2, 128), (11, 101): (0, 160)}


def _golden() -> bytes:
    return bytes.fromhex(GOLDEN_HEX)


def test_the_writer_gives_the_golden_bytes():
    raw = MT.build(GOLDEN_FIELDS, GOLDEN_TABLES)
    assert raw == _golden() and len(raw) == 290
    # the CRCs are the standard CRC-32 (check value of "123456789": 0xCBF43926)
    import binascii
    assert binascii.crc32(b"123456789") == 0xCBF43926
    assert raw[12:16] == binascii.crc32(raw[160:]).to_bytes(4, "little")
    assert raw[156:160] == binascii.crc32(raw[:156]).to_bytes(4, "little")


def test_the_host_reader_parses_the_golden_bytes():
    t = MT.parse(_golden())
    h = t.header
    assert (h["kind"], h["n_classes"], h["n_inputs"], h["feat_width"], h["n_trees"], h["n_nodes"],
            h["n_rows"]) == ("forest", 3, 2, 6, 2, 3, 3)
    assert (h["schema_hash"], h["dataset_hash"], h["git_commit"]) == (
        "golden-0001", "ds-0123", GOLDEN_FIELDS["git_commit"])
    assert t.name == "golden" and t.classes == ("a", "b", "c")
    for name, tc, vals in GOLDEN_TABLES[1:]:
        assert t.tables[name].typecode == tc and list(t.tables[name]) == vals, name


def _fw_load_golden(rt, path, feat_rows):
    """What the firmware makes of the file: fields and decisions (one line each)."""
    t = rt.load(str(path), "golden-0001", 6)
    m = rt.Model(t, "golden-0001")
    out = [f"{t.KIND} {t.N_CLASSES} {t.N_TREES} {t.NAME} {','.join(t.CLASSES)} {t.DATASET_HASH} {t.GIT_COMMIT}"]
    feat = array.array("i", [0] * 6)
    for a, b in feat_rows:
        feat[2], feat[5] = a, b
        out.append(f"{m.predict(feat)} {m.conf}")
    return out


def test_the_firmware_loader_reads_the_golden_bytes(tmp_path):
    f = tmp_path / "g.bin"
    f.write_bytes(_golden())
    got = _fw_load_golden(ME.runtime(), f, list(GOLDEN_DECISIONS))
    assert got[0] == f"forest 3 2 golden a,b,c ds-0123 {GOLDEN_FIELDS['git_commit']}"
    assert got[1:] == [f"{c} {q}" for c, q in GOLDEN_DECISIONS.values()]


@pytest.mark.slow
def test_export_is_deterministic_and_records_hashes_and_commit(models, data, tmp_path):
    est, info = models["rf"]
    a = export(est, NAMES, FIDX, HASH, tmp_path / "a.bin", CLASSES, name="rf", git_commit="")
    b = export(est, NAMES, FIDX, HASH, tmp_path / "b.bin", CLASSES, name="rf", git_commit="")
    assert (tmp_path / "a.bin").read_bytes() == (tmp_path / "b.bin").read_bytes() == Path(info["path"]).read_bytes()
    assert a["file_bytes"] == b["file_bytes"]
    export(est, NAMES, FIDX, HASH, tmp_path / "c.bin", CLASSES, name="rf", dataset_hash="d" * 32,
           git_commit="f" * 40 + "-dirty")
    h = MT.read(tmp_path / "c.bin").header
    assert h["dataset_hash"] == "d" * 32 and h["git_commit"] == "f" * 40 + "-dirty"
    assert (tmp_path / "c.bin").read_bytes()[160:] == (tmp_path / "a.bin").read_bytes()[160:]   # same tables
    with pytest.raises(ValueError, match="32"):
        export(est, NAMES, FIDX, HASH, tmp_path / "d.bin", CLASSES, dataset_hash="x" * 33)
    with pytest.raises(ValueError, match=r"\.bin"):
        export(est, NAMES, FIDX, HASH, tmp_path / "m.py", CLASSES)


def _damaged(raw: bytes) -> dict[str, bytes]:
    """Ways a file on a board goes wrong, and a phrase the loader's message holds."""
    flip = bytearray(raw)
    flip[len(raw) - 3] ^= 0x10                # a leaf value
    head = bytearray(raw)
    head[17] ^= 1                             # n_classes
    magic = b"XLTM" + raw[4:]
    return {"truncated": raw[:-1], "trailing bytes": raw + b"\0", "table CRC": bytes(flip),
            "header CRC": bytes(head), "not a model table": magic, "header (truncated)": raw[:100],
            "does not match": MT.build(dict(GOLDEN_FIELDS, schema_hash="other"), GOLDEN_TABLES)}


def test_the_firmware_loader_refuses_damaged_files(tmp_path):
    rt = ME.runtime()
    for why, raw in _damaged(_golden()).items():
        f = tmp_path / "d.bin"
        f.write_bytes(raw)
        with pytest.raises(ValueError) as e:
            rt.load(str(f), "golden-0001", 6)
        assert why.split(" (")[0] in str(e.value) and str(f) in str(e.value), (why, str(e.value))
    with pytest.raises(ValueError, match="no such model table file"):
        rt.load_model(str(tmp_path / "missing.bin"), "golden-0001")
    with pytest.raises(ValueError, match="no such model table file"):
        rt.load_model("tx_model_nonexistent.bin", "golden-0001")
    f.write_bytes(_golden())
    with pytest.raises(ValueError, match="feature 5, the feature vector has 4"):
        rt.load(str(f), "golden-0001", 4)


def test_the_firmware_loader_refuses_tables_out_of_range(tmp_path):
    """Tables that pass the CRCs but would index out of range or loop are refused."""
    rt = ME.runtime()
    bad = {"child code": ("LEFT", "h", [~0, 0, ~2]),           # node 1 -> node 0: a loop
           "beyond the width": ("NF", "B", [2, 9, 5]),
           "above 1.0": ("VAL", "H", [32769, 0, 0, 0, 32768, 0, 8192, 8192, 16384])}
    for why, table in bad.items():
        tables = [table if t[0] == table[0] else t for t in GOLDEN_TABLES]
        f = tmp_path / "b.bin"
        f.write_bytes(MT.build(GOLDEN_FIELDS, tables))
        with pytest.raises(ValueError, match=why):
            rt.load(str(f))


def test_the_host_reader_refuses_damaged_files(tmp_path):
    for why, raw in _damaged(_golden()).items():
        if why == "does not match":
            continue
        with pytest.raises(MT.ModelTableError) as e:
            MT.parse(raw, "x.bin")
        assert why.split(" (")[0].split()[-1] in str(e.value) and "x.bin" in str(e.value), (why, str(e.value))


def test_legacy_module_tables_convert_to_the_same_numbers(tmp_path):
    """convert_module writes the tables of a generated .py module (older exports) as they are."""
    src = tmp_path / "old.py"
    src.write_text("from array import array\nFORMAT = 1\nNAME = 'golden'\nSCHEMA_HASH = 'golden-0001'\n"
                   "CLASSES = ('a', 'b', 'c')\nN_CLASSES = 3\nFEATURES = (2, 5)\nKIND = 'forest'\n"
                   "N_TREES = 2\nVAL_Q = 15\n"
                   + "".join(f"{n} = array({tc!r}, {v!r})\n" for n, tc, v in GOLDEN_TABLES[2:]))
    ME.convert_module(src, tmp_path / "new.bin", "ds-0123", GOLDEN_FIELDS["git_commit"])
    assert (tmp_path / "new.bin").read_bytes() == _golden()


MP_TABLE_BODY = """
import gc, array, tx_model
def golden(path, rows):
    t = tx_model.load(path, "golden-0001", 6)
    m = tx_model.Model(t, "golden-0001")
    print("%s %d %d %s %s %s %s" % (t.KIND, t.N_CLASSES, t.N_TREES, t.NAME, ",".join(t.CLASSES),
                                    t.DATASET_HASH, t.GIT_COMMIT))
    feat = array.array("i", [0] * 6)
    for a, b in rows:
        feat[2] = a; feat[5] = b
        print("%d %d" % (m.predict(feat), m.conf))
def damaged(path):
    try:
        tx_model.load(path, "golden-0001", 6)
        print("LOADED")
    except ValueError as e:
        print("REFUSED", e)
def held(path):
    gc.collect(); a0 = gc.mem_alloc()
    t = tx_model.load(path)
    gc.collect(); a1 = gc.mem_alloc()
    print("HELD", a1 - a0)
"""


@pytest.mark.micropython
@pytest.mark.slow
def test_micropython_loads_the_golden_bytes_and_refuses_damaged_files(models, tmp_path):
    files = {"g.bin": tmp_path / "g.bin", "rf.bin": Path(models["rf"][1]["path"])}
    files["g.bin"].write_bytes(_golden())
    body = MP_TABLE_BODY + f"golden('/lib/g.bin', {list(GOLDEN_DECISIONS)!r})\n"
    damaged = _damaged(_golden())
    for i, raw in enumerate(damaged.values()):
        files[f"d{i}.bin"] = tmp_path / f"d{i}.bin"
        files[f"d{i}.bin"].write_bytes(raw)
        body += f"damaged('/lib/d{i}.bin')\n"
    body += "damaged('/lib/missing.bin')\nheld('/lib/rf.bin')\n"
    r = mp.run_micropython("shorthop_tx", ME.micropython_script_with({}, body, files), heapsize=8 << 20)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stdout.splitlines()
    n = len(GOLDEN_DECISIONS)
    assert lines[:1 + n] == _fw_load_golden(ME.runtime(), files["g.bin"], list(GOLDEN_DECISIONS))
    for i, why in enumerate(damaged):
        assert lines[1 + n + i].startswith("REFUSED /lib/d%d.bin" % i) and why.split(" (")[0] in lines[1 + n + i], \
            (why, lines[1 + n + i])
    assert lines[1 + n + len(damaged)].startswith("REFUSED /lib/missing.bin: no such model table file")
    # loading holds the tables and little else: array headers, the Tables object, the
    # names, the loader's small garbage (the port's gc.collect frees little); importing the
    # generated module of the same forest held about twice the payload
    held = int(lines[-1].split()[1])
    payload = models["rf"][1]["ram_bytes"]
    assert payload <= held < 1.05 * payload + 4096, (held, payload)
