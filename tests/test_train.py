"""rigloop train: grouped splits, metric functions with known answers, causal smoothing,
input errors, every model kind, --require, the JSON report, --out/--export; on a small
synthetic dataset in the `rigloop dataset` layout (windows.parquet + meta.json)."""
from __future__ import annotations

import json
import subprocess
import sys
import types

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from rigloop import cli
from rigloop.firmware_tools import paths
from rigloop.classifier import train as T
from rigloop.classifier import metrics as TM

W = 0.512
FORMATIONS = ("soft_cement", "sandstone", "granular_cement", "limestone")
DYS = ("none", "stick_slip", "whirl", "bounce")
SLOTS = ("acc_x", "acc_y", "acc_z", "gyro_z", "bend_x")   # names unique (lat_rms, wob_mean would repeat)
NAMES = list(T.DRILL_NAMES) + [f"{s}_{k}" for s in SLOTS for k in T.STAT_NAMES]
# dysfunction signatures: feature -> shift in noise units
SIG = {"stick_slip": ("ssi", "rpm_min", "gyro_z_std", "gyro_z_min"),
       "whirl": ("whirl_frac", "lat_rms", "lat_peak", "acc_x_rms", "acc_y_rms"),
       "bounce": ("wob_low_frac", "wob_min_ratio", "ax_rms", "acc_z_std", "bend_x_std")}
SEVF = {"stick_slip": "sev_stickslip", "whirl": "sev_whirl", "bounce": "sev_bounce"}


def make_synthetic(root, n_train=8, n_test=3, seed=0, noise=0.45, sep=0.2, layer_windows=(25, 50)):
    """A dataset directory like `rigloop dataset` writes: per run an above-rock start,
    3-4 formation layers (boundaries at random times inside a window; the window
    around a change mixes both layers), an off-bottom pause, dysfunction episodes;
    integer features, formation means shared by all runs, a per-run offset."""
    rng = np.random.default_rng(seed)
    nf = len(NAMES)
    mean = {f: rng.normal(0, sep, nf) for f in FORMATIONS}
    mean["above_rock"] = rng.normal(0, 1.0, nf) * 0.3
    scale = rng.uniform(20, 500, nf)
    cols = {k: [] for k in ("run", "seed", "column", "split", "window", "t_s", "depth_m", "formation",
                            "dysfunction", "severity", "sev_stick_slip", "sev_whirl", "sev_bounce", "drilling",
                            "boundary_dt_s")}
    feats = []
    runs = []
    for r in range(n_train + n_test):
        split = "train" if r < n_train else "test"
        column = ("col_a", "col_b")[r % 2] if split == "train" else "col_test"
        rseed = 1000 + r if split == "train" else 5000 + r
        order = list(FORMATIONS) if r % 3 else [FORMATIONS[i] for i in rng.permutation(4)]
        layers = [("above_rock", 8)] + [(f, int(rng.integers(*layer_windows))) for f in order[:int(rng.integers(3, 5))]]
        lab = [f for f, n in layers for _ in range(n)]
        n = len(lab)
        t_end = (np.arange(n) + 1) * W
        centre = t_end - W / 2
        ch = [i for i in range(1, n) if lab[i] != lab[i - 1]]
        tc = np.array([centre[i] - rng.uniform(0.05, 0.95) * W for i in ch])
        d = tc[None, :] - centre[:, None]
        bdt = d[np.arange(n), np.abs(d).argmin(axis=1)]
        drilling = np.ones(n, bool)
        drilling[:3] = False
        p0 = int(rng.integers(30, n - 20))
        drilling[p0:p0 + 5] = False
        dys = []
        sev = []
        while len(dys) < n:
            k = DYS[0] if rng.random() < 0.45 else DYS[int(rng.integers(1, 4))]
            s = "none" if k == "none" else ("mild", "severe")[int(rng.integers(0, 2))]
            m = int(rng.integers(8, 25))
            dys += [k] * m
            sev += [s] * m
        dys = dys[:n]
        sev = sev[:n]
        off = rng.normal(0, 0.15, nf)
        for i in range(n):
            mu = mean[lab[i]].copy()
            if i in ch:                              # the window straddles the change
                a = float(np.clip(0.5 + (centre[i] - tc[ch.index(i)]) / W, 0, 1))
                mu = a * mu + (1 - a) * mean[lab[i - 1]]
            x = mu + off + rng.normal(0, noise, nf)
            if dys[i] != "none":
                amp = 0.6 if sev[i] == "mild" else 1.0
                for nm in SIG[dys[i]]:
                    x[NAMES.index(nm)] += amp
            v = np.round(x * scale).astype(np.int64)
            for nm in T.SEV_FEATURES:
                v[NAMES.index(nm)] = 0
            if dys[i] != "none" and rng.random() < 0.5:
                v[NAMES.index(SEVF[dys[i]])] = 1 if sev[i] == "mild" else 2
            v[NAMES.index("window")] = i
            v[NAMES.index("status")] = int(rng.integers(0, 4))
            feats.append(v)
            cols["sev_stick_slip"].append(2 if dys[i] == "stick_slip" and sev[i] == "severe" else
                                          1 if dys[i] == "stick_slip" else 0)
            cols["sev_whirl"].append((dys[i] == "whirl") * (1 + (sev[i] == "severe")))
            cols["sev_bounce"].append((dys[i] == "bounce") * (1 + (sev[i] == "severe")))
        cols["run"] += [r] * n
        cols["seed"] += [rseed] * n
        cols["column"] += [column] * n
        cols["split"] += [split] * n
        cols["window"] += list(range(n))
        cols["t_s"] += t_end.tolist()
        cols["depth_m"] += (np.arange(n) * 1e-3).tolist()
        cols["formation"] += lab
        cols["dysfunction"] += dys
        cols["severity"] += sev
        cols["drilling"] += drilling.tolist()
        cols["boundary_dt_s"] += bdt.tolist()
        runs.append({"run": r, "seed": rseed, "column": column, "split": split})
    F = np.array(feats)
    types_ = {"run": pa.int32(), "seed": pa.int64(), "window": pa.int32(), "t_s": pa.float64(),
              "depth_m": pa.float64(), "sev_stick_slip": pa.int8(), "sev_whirl": pa.int8(),
              "sev_bounce": pa.int8(), "drilling": pa.bool_(), "boundary_dt_s": pa.float64()}
    arrays = {k: pa.array(v, type=types_.get(k, pa.string())) for k, v in cols.items()}
    for j, nm in enumerate(NAMES):
        arrays["f_" + nm] = pa.array(F[:, j], type=pa.int64())
    root.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(arrays), str(root / "windows.parquet"))
    meta = {"feature_names": NAMES, "schema_hash": "deadbeef", "window_s": W, "formations": list(FORMATIONS),
            "dysfunctions": list(DYS), "runs": runs, "generator": {"synthetic": True, "seed": seed}}
    (root / "meta.json").write_text(json.dumps(meta))
    return root


@pytest.fixture(scope="module")
def ds_dir(tmp_path_factory):
    return make_synthetic(tmp_path_factory.mktemp("train") / "ds")


def train(capsys, *args):
    code = cli.main(["train", *map(str, args), "-q"])
    out = capsys.readouterr()
    return code, out


def train_json(capsys, *args):
    code, out = train(capsys, *args, "--json")
    return code, json.loads(out.out) if out.out.strip() else None, out.err


# ------------------------------------------------------------------ metrics, known answers
def test_confidence_calibration_known_answer():
    yt = np.array(list("aaaabbbb"))
    yp = np.array(list("aaabbbba"))        # wrong at 3 and 7
    conf = np.array([0.95, 1.0, 0.55, 0.45, 0.35, 0.58, 0.2, 0.41])
    rows = {(r["lo"], r["hi"]): (r["n"], r["accuracy"]) for r in TM.confidence_calibration(yt, yp, conf)}
    assert rows[(0.9, 1.0)] == (2, 1.0)                  # 1.0 falls in the last bin
    assert rows[(0.5, 0.6)] == (2, 1.0)
    assert rows[(0.4, 0.5)] == (2, 0.0)                  # 0.45 and 0.41: both wrong
    assert rows[(0.3, 0.4)] == (1, 1.0) and rows[(0.0, 0.3)] == (1, 1.0)
    assert rows[(0.6, 0.7)] == (0, None)
    assert sum(n for n, _ in rows.values()) == len(yt)


def test_boundary_accuracy_known_answer():
    yt = np.array(list("aaaabbbb"))
    yp = np.array(list("aaabbbab"))        # wrong at 3 and 6
    dt = np.array([2.0, 1.5, 0.9, 0.3, -0.3, -0.9, -1.5, np.nan])
    r = TM.boundary_accuracy(yt, yp, dt, 1.0)
    # windows 2..5 are within 1 s; 3 is wrong -> 3/4
    assert r == {"boundary_accuracy": 0.75, "boundary_n_windows": 4}
    assert TM.boundary_accuracy(yt, yp, dt, 0.5) == {"boundary_accuracy": 0.5, "boundary_n_windows": 2}
    assert TM.boundary_accuracy(yt, yp, np.full(8, np.nan), 1.0)["boundary_accuracy"] is None


def test_latency_known_answer():
    w = 0.5
    t = (np.arange(12) + 1) * w            # window ends
    yt = np.array(list("aaaabbbbbccc"))    # changes at 4 (a->b) and 9 (b->c)
    yp = np.array(list("aaaaabbbbcac"))    # b first at 5; c at 9 then a flicker at 10
    g = np.zeros(12, int)
    r = TM.detection_latency(yt, yp, g, t, w, stable=1)
    # change at centre of window 4 = t[4] - 0.25; detected at t[5] -> 0.75; c at t[9] -> 0.25
    assert [c["latency_s"] for c in r["changes"]] == [0.75, 0.25]
    assert r["n_changes"] == 2 and r["n_missed"] == 0
    assert r["latency_s_median"] == 0.5 and r["latency_s_p95"] == pytest.approx(0.725)
    # stable=2: c at 9 flickers at 10, c again at 11 only (run end) -> missed
    r2 = TM.detection_latency(yt, yp, g, t, w, stable=2)
    assert [c["latency_s"] for c in r2["changes"]] == [0.75, None] and r2["n_missed"] == 1
    # never reaching the new label before the next change is a miss, even if it does later
    yp3 = np.array(list("aaaaaaaaabbb"))
    r3 = TM.detection_latency(yt, yp3, g, t, w)
    assert r3["n_missed"] == 2 and r3["latency_s_median"] is None
    # rows out of order and two runs: ordered per run by time
    perm = np.random.default_rng(1).permutation(24)
    yt2 = np.concatenate([yt, yt])[perm]
    yp2 = np.concatenate([yp, yp])[perm]
    g2 = np.repeat([3, 7], 12)[perm]
    t2 = np.concatenate([t, t])[perm]
    r4 = TM.detection_latency(yt2, yp2, g2, t2, w)
    assert r4["n_changes"] == 4 and sorted(c["latency_s"] for c in r4["changes"]) == [0.25, 0.25, 0.75, 0.75]


def test_classification_metrics_known_answer():
    yt = np.array(["a", "a", "b", "b", "b", "c"])
    yp = np.array(["a", "b", "b", "b", "a", "c"])
    m = TM.classification_metrics(yt, yp, ["a", "b", "c", "d"])
    assert m["accuracy"] == pytest.approx(4 / 6, abs=1e-6)
    assert m["per_class_recall"] == {"a": 0.5, "b": pytest.approx(2 / 3, abs=1e-6), "c": 1.0, "d": None}
    assert m["support"] == {"a": 2, "b": 3, "c": 1, "d": 0}
    assert m["confusion"]["matrix"][1] == [1, 2, 0, 0]
    # macro-F1 over the classes present: a 0.5, b 2/3, c 1
    assert m["macro_f1"] == pytest.approx((0.5 + 2 / 3 + 1) / 3, abs=1e-6)


def test_smoothing_is_causal_and_ties_go_to_the_most_recent():
    rng = np.random.default_rng(0)
    n = 60
    y = rng.choice(list("abc"), n)
    g = np.repeat([1, 2], n // 2)
    t = np.tile((np.arange(n // 2) + 1) * W, 2)
    s = TM.smooth_causal(y, g, t, 5)
    for i in range(n):
        y2 = y.copy()
        later = (g == g[i]) & (t > t[i])
        y2[later] = rng.choice(list("abc"), int(later.sum()))
        other = g != g[i]
        y2[other] = "z"
        assert TM.smooth_causal(y2, g, t, 5)[i] == s[i]
    # known answers, n = 4: [a a b] -> a; [a a b b] tie -> b (most recent); [a b b a] tie -> a;
    # [b b a c] -> b
    seq = np.array(list("aabbac"))
    out = TM.smooth_causal(seq, np.zeros(6, int), np.arange(6.0), 4)
    assert "".join(out) == "aaabab"
    # a single flicker is voted out with n = 3, and n = 1 is the identity
    flick = np.array(list("aaaabaaaa"))
    assert "".join(TM.smooth_causal(flick, np.zeros(9, int), np.arange(9.0), 3)) == "aaaaaaaaa"
    assert "".join(TM.smooth_causal(flick, np.zeros(9, int), np.arange(9.0), 1)) == "aaaabaaaa"


# ------------------------------------------------------------------ dataset, splits, feature sets
def test_grouped_folds_never_mix_runs(ds_dir):
    ds = T.load_dataset(ds_dir)
    tr = ds.split == "train"
    for k in (2, 3, 5):
        folds = T.grouped_folds(ds.run[tr], ds.formation[tr], k, seed=0)
        assert len(folds) == k
        seen = []
        for a, b in folds:
            assert not set(ds.run[tr][a]) & set(ds.run[tr][b])
            assert len(a) + len(b) == int(tr.sum())
            seen += ds.run[tr][b].tolist()
        assert set(seen) == set(ds.run[tr])           # every run validated once
    # the held-out split: runs, columns and seeds disjoint from training
    assert not set(ds.run[tr]) & set(ds.run[~tr])
    assert not set(ds.column[tr]) & set(ds.column[~tr])


def test_firmware_feature_names_match():
    tx = paths.firmware_root() / "shorthop_tx"
    for d in (tx, paths.firmware_root() / "lib"):
        if str(d) not in sys.path:
            sys.path.insert(0, str(d))
    import tx_features as TF
    import tx_pipeline as TP
    import tx_sensors as S
    assert set(T.SLOT_NAMES) >= {c[0] for c in S.CHANNELS}
    for n in T.BOOKKEEPING + T.SEV_FEATURES + T.DYNAMIC_DRILL:
        assert n in TF.DRILL_NAMES
    # every name of the firmware's layout is a drilling-block feature or <slot>_<stat>
    names = TP.TxFrontEnd({"slots": ("acc_x", "acc_y", "acc_z", "gyro_z", "lat", "bend_x")}).names
    for n in names[len(TF.DRILL_NAMES):]:
        slot, _, stat = n.rpartition("_")
        assert slot in T.SLOT_NAMES and stat in T.STAT_NAMES, n
    dyn = T.dynamic_features(names)
    assert "latmag_std" in dyn and "latmag_domf" not in dyn and "bend_x_iqr" not in dyn


@pytest.mark.slow
def test_feature_sets(ds_dir):
    ds = T.load_dataset(ds_dir)
    tr = ds.split == "train"
    a_f = T.resolve_features(ds, "formation", "all", tr)["names"]
    a_d = T.resolve_features(ds, "dysfunction", "all", tr)["names"]
    for n in T.BOOKKEEPING:
        assert n not in a_f and n not in a_d
    assert not set(T.SEV_FEATURES) & set(a_f) and set(T.SEV_FEATURES) <= set(a_d)
    assert not set(T.SEV_FEATURES) & set(T.resolve_features(ds, "dysfunction", "all", tr, sev_features=False)["names"])
    dyn = T.resolve_features(ds, "formation", "dynamic", tr)["names"]
    assert set(T.DYNAMIC_DRILL) <= set(dyn)
    assert {"acc_x_mean", "gyro_z_std", "bend_x_max"} <= set(dyn)
    for bad in ("acc_x_domf", "acc_x_peakp", "acc_z_entropy", "gyro_z_iqr", "acc_x_kurt", "sev_whirl", "status"):
        assert bad not in dyn
    assert len(dyn) == len(T.DYNAMIC_DRILL) + len(SLOTS) * len(T.DYNAMIC_STATS)
    k = T.resolve_features(ds, "formation", "topk:7", tr)
    assert len(k["names"]) == 7 and len(k["importance"]) == 7 and k["importance_method"] == "gini"
    assert [ds.feature_names[i] for i in k["index"]] == k["names"]
    p = T.resolve_features(ds, "dysfunction", "topk:5:perm", tr)
    assert len(p["names"]) == 5 and p["importance_method"] == "perm"
    # permutation importance is computed on training runs only
    assert set(p["importance_validation_runs"]) <= set(ds.run[tr].tolist())
    # the dysfunction signature features rank high
    top = [n for n, _ in p["importance"]]
    assert set(top) & {n for v in SIG.values() for n in v}
    with pytest.raises(T.InputError, match="topk"):
        T.parse_feature_spec("topk:0")


def test_csv_input_and_boundary_from_labels(ds_dir, tmp_path):
    import pyarrow.csv as pcsv
    tab = pq.read_table(str(ds_dir / "windows.parquet"))
    csv = tmp_path / "lab.csv"
    pcsv.write_csv(tab.drop_columns(["boundary_dt_s"]), str(csv))
    a = T.load_dataset(ds_dir)
    b = T.load_dataset(csv)
    assert b.X.dtype == np.int64 and np.array_equal(a.X, b.X) and b.boundary_from_labels
    assert list(b.formation) == list(a.formation)
    # computed boundaries within half a window of the exact ones near a change (far from
    # any change, equidistant neighbours may swap)
    ok = np.abs(a.boundary_dt_s) <= 3.0
    assert ok.sum() > 50
    assert np.all(np.abs(a.boundary_dt_s[ok] - b.boundary_dt_s[ok]) <= W / 2 + 1e-9)


def test_missing_column_exits_2_naming_it(ds_dir, tmp_path, capsys):
    tab = pq.read_table(str(ds_dir / "windows.parquet")).drop_columns(["formation"])
    p = tmp_path / "bad.parquet"
    pq.write_table(tab, str(p))
    code, out = train(capsys, p)
    assert code == 2
    assert "missing column(s) formation" in out.err and "available columns: run" in out.err
    assert str(p) in out.err
    # other bad input: no such path, split values, run in both splits
    assert train(capsys, tmp_path / "nope")[0] == 2
    t2 = pq.read_table(str(ds_dir / "windows.parquet"))
    sp = t2.column("split").to_pylist()
    sp[0] = "validation"
    pq.write_table(t2.set_column(t2.column_names.index("split"), "split", pa.array(sp)), str(p))
    code, out = train(capsys, p)
    assert code == 2 and "'validation'" in out.err
    sp[0] = "test"                                   # run 0 is a training run
    pq.write_table(t2.set_column(t2.column_names.index("split"), "split", pa.array(sp)), str(p))
    code, out = train(capsys, p)
    assert code == 2 and "run 0 has rows in both splits" in out.err
    code, out = train(capsys, ds_dir, "--features", "top5")
    assert code == 2 and "--features" in out.err


def test_no_dataset_and_no_generator_exits_2(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rigloop.classifier.dataset", None)      # import fails
    code, out = train(capsys)
    assert code == 2 and "no DATASET given and the default campaign generator is not available" in out.err


# ------------------------------------------------------------------ training and the report
@pytest.mark.parametrize("model", T.MODELS)
@pytest.mark.slow
def test_each_model_trains_and_reports(ds_dir, capsys, model):
    code, r, err = train_json(capsys, ds_dir, "--model", model, "--cv", "2")
    assert code == 0, err
    assert r["model"] == {"formation": model, "dysfunction": model}
    for task in ("formation", "dysfunction"):
        assert 0.0 <= r[task]["accuracy"] <= 1.0 and 0.0 <= r[task]["macro_f1"] <= 1.0
        assert r["imbalance"][task]["method"] == T.IMBALANCE[model]
        assert len(r["cv"][task]["candidates"][0]["folds"]) == 2
    # better than chance (0.25) on the synthetic set (4 classes each); a single tree on 8
    # runs has the largest variance (0.60-0.7 as the random draw changes), so twice chance
    floor = 0.5 if model == "tree" else 0.6
    assert r["formation"]["accuracy"] > floor and r["dysfunction"]["macro_f1"] > 0.5


@pytest.mark.slow
def test_json_report_keys_and_quality(ds_dir, capsys):
    # the forest this quality bound was set with (the default is smaller, for the bit's memory)
    code, r, err = train_json(capsys, ds_dir, "--cv", "3", "--smooth", "3", "--trees", "100", "--depth", "12")
    assert code == 0, err
    f = r["formation"]
    for k in ("accuracy", "macro_f1", "per_class_recall", "support", "confusion", "boundary_accuracy",
              "boundary_n_windows", "latency_s_median", "latency_s_p95", "n_changes", "n_missed", "raw", "smoothed",
              "decision"):
        assert k in f, k
    assert "smoothed" in f["decision"] and f["accuracy"] == f["smoothed"]["accuracy"]
    assert f["raw"]["accuracy"] != f["smoothed"]["accuracy"] or f["raw"]["latency_s_median"] is not None
    for k in ("accuracy", "macro_f1", "per_class_recall", "confusion", "calibration"):
        assert k in r["dysfunction"]
    # every held-out window is in one confidence bin, and confident decisions are better
    cal = f["calibration"]
    assert sum(b["n"] for b in cal) == f["n_test"]
    hi = [b for b in cal if b["lo"] >= 0.7 and b["n"]]
    lo = [b for b in cal if b["hi"] <= 0.5 and b["n"]]

    def acc(bins):
        return sum(b["n"] * b["accuracy"] for b in bins) / sum(b["n"] for b in bins)
    assert hi and lo and acc(hi) > acc(lo)
    assert set(f["per_class_recall"]) == set(FORMATIONS) and "above_rock" not in f["confusion"]["labels"]
    assert f["confusion"]["labels"] == sorted(FORMATIONS)
    assert sum(map(sum, f["confusion"]["matrix"])) == f["n_test"]
    assert set(r["dysfunction"]["per_class_recall"]) == set(DYS)
    for k in ("model", "features", "imbalance", "cv", "dataset"):
        assert k in r
    d = r["dataset"]
    assert d["n_runs"] == {"train": 8, "test": 3} and d["held_out_disjoint"] == {"runs": True, "columns": True,
                                                                                 "seeds": True}
    assert not set(f["train_runs"]) & set(f["test_runs"])
    for fold in r["cv"]["formation"]["candidates"][0]["folds"]:
        assert not set(fold["val_runs"]) & set(f["test_runs"])
    assert "status" not in r["features"]["formation"] and "sev_whirl" in r["features"]["dysfunction"]
    # well above chance on the synthetic set; the boundary windows counted independently
    assert f["raw"]["accuracy"] > 0.85 and r["dysfunction"]["macro_f1"] > 0.75
    ds = T.load_dataset(ds_dir)
    te = (ds.split == "test") & ds.drilling & (ds.formation != "above_rock")
    assert f["boundary_n_windows"] == int((np.abs(ds.boundary_dt_s[te]) <= 1.0).sum()) > 10
    # changes between rock layers of the test runs (above-rock windows are not in the task)
    n_ch = 0
    for run in np.unique(ds.run[te]):
        lab = ds.formation[te][ds.run[te] == run]
        n_ch += int((lab[1:] != lab[:-1]).sum())
    assert f["n_changes"] == n_ch >= 6


@pytest.mark.slow
def test_require_thresholds(ds_dir, capsys):
    code, r, _ = train_json(capsys, ds_dir, "--task", "formation", "--cv", "0",
                            "--require", "formation.accuracy>=0.5", "--require", "formation.latency_s_median<=10")
    assert code == 0 and r["ok"] and all(q["ok"] for q in r["require"])
    code, r, _ = train_json(capsys, ds_dir, "--task", "formation", "--cv", "0",
                            "--require", "formation.accuracy>=1.01")
    assert code == 1 and not r["ok"] and r["require"][0]["value"] == r["formation"]["accuracy"]
    code, out = train(capsys, ds_dir, "--task", "formation", "--cv", "0", "--require", "formation.nope>=1")
    assert code == 2 and "formation.nope" in out.err
    code, out = train(capsys, ds_dir, "--require", "accuracy=1")
    assert code == 2 and "KEY OP NUMBER" in out.err


@pytest.mark.slow
def test_model_selection_by_grouped_cv(ds_dir, capsys):
    code, r, err = train_json(capsys, ds_dir, "--task", "dysfunction", "--model", "tree,lda",
                              "--features", "all,dynamic,topk:10", "--cv", "2")
    assert code == 0, err
    c = r["cv"]["dysfunction"]["candidates"]
    assert len(c) == 6
    best = max(c, key=lambda x: x["mean"]["macro_f1"])
    assert r["dysfunction"]["model"] == best["model"] and r["dysfunction"]["feature_set"] == best["features"]
    assert "importance" in r["dysfunction"] or best["features"] != "topk:10"


def test_out_writes_models_plots_report_and_export(ds_dir, tmp_path, capsys, monkeypatch):
    import joblib
    calls = []

    def export(est, feature_names, feature_index, schema_hash, out, classes, **kw):
        calls.append((feature_names, feature_index, schema_hash, out, classes, kw))
        out.write_text("# exported\n")
        return {"file": str(out), "n_features": len(feature_names)}
    monkeypatch.setitem(sys.modules, "rigloop.classifier.export", types.SimpleNamespace(export=export))
    # the stand-in writes no tables: nothing to check parity on (test_export_with_the_real_exporter does)
    monkeypatch.setattr(T, "export_parity", lambda *a: {"test_agreement": 1.0, "ok": True})
    out = tmp_path / "model"
    code, r, err = train_json(capsys, ds_dir, "--model", "tree", "--cv", "0", "--out", out, "--plot",
                              "--export", tmp_path / "fw")
    assert code == 0, err
    for f in ("model_formation.joblib", "model_dysfunction.joblib", "confusion_formation.png",
              "confusion_dysfunction.png", "timeline_formation.png", "report.json"):
        assert (out / f).is_file(), f
    assert json.loads((out / "report.json").read_text())["formation"]["accuracy"] == r["formation"]["accuracy"]
    m = joblib.load(out / "model_formation.joblib")
    ds = T.load_dataset(ds_dir)
    te = (ds.split == "test") & T.task_rows(ds, "formation")
    acc = np.mean(m["estimator"].predict(ds.X[te][:, m["feature_index"]].astype(float)) == ds.formation[te])
    assert acc == pytest.approx(r["formation"]["raw"]["accuracy"], abs=1e-6)
    assert [c[3].name for c in calls] == ["tx_model_formation.bin", "tx_model_dysfunction.bin"]
    assert calls[0][2] == "deadbeef" and calls[0][0] == r["features"]["formation"]
    assert [ds.feature_names[i] for i in calls[0][1]] == calls[0][0]
    assert calls[1][4] == sorted(DYS)
    assert r["export"]["formation"]["n_features"] == len(r["features"]["formation"])
    monkeypatch.setitem(sys.modules, "rigloop.classifier.export", None)
    code, out_ = train(capsys, ds_dir, "--model", "tree", "--cv", "0", "--export", tmp_path / "fw")
    assert code == 2 and "rigloop.classifier.export" in out_.err


def test_help_has_examples():
    p = subprocess.run([sys.executable, "-m", "rigloop.cli", "train", "--help"], capture_output=True, text=True)
    assert p.returncode == 0 and "examples:" in p.stdout and "rigloop train --json" in p.stdout


def test_export_with_the_real_exporter(ds_dir, tmp_path, capsys):
    """The firmware runtime, fed the whole feature vector, decides like the fitted tree
    (feature_index maps the model's columns into the firmware's feat)."""
    ME = pytest.importorskip("rigloop.classifier.export")
    import joblib
    code, r, err = train_json(capsys, ds_dir, "--model", "tree", "--task", "formation", "--cv", "0",
                              "--out", tmp_path / "m", "--export", tmp_path / "fw")
    assert code == 0, err
    info = r["export"]["formation"]
    m = joblib.load(tmp_path / "m" / "model_formation.joblib")
    ds = T.load_dataset(ds_dir)
    te = (ds.split == "test") & T.task_rows(ds, "formation")
    cls, _ = ME.predict_int(info["path"], ds.X[te], full=True)
    got = np.array(r["formation"]["classes"])[cls]
    assert np.mean(got == m["estimator"].predict(ds.X[te][:, m["feature_index"]].astype(float))) == 1.0
    par = info["parity"]                       # the command's own check says the same
    assert par["ok"] and par["test_agreement"] == 1.0 and par["probe_failures"] == 0
    assert par["threshold_probes"] == 2 * info["n_nodes"]


def test_smoothing_matches_the_firmware_smoother():
    """train_metrics.smooth_causal decides like tx_model.Smoother (ties included)."""
    fw = paths.firmware_module("tx_model", "shorthop_tx")
    rng = np.random.default_rng(5)
    y = rng.integers(0, 3, 400)
    for n in (1, 2, 3, 4, 5):
        sm = fw.Smoother(n, 3)
        want = [sm.push(int(c), 200) for c in y]
        got = TM.smooth_causal(y, np.zeros(len(y), int), np.arange(len(y), dtype=float), n)
        assert got.tolist() == want, n


@pytest.mark.slow
def test_forest_flags_reach_the_model_and_bad_ones_are_refused(ds_dir, capsys):
    code, r, err = train_json(capsys, ds_dir, "--model", "forest", "--cv", "2", "--trees", "5", "--depth", "4",
                              "--max-features", "0.5", "--min-leaf", "7")
    assert code == 0, err
    assert r["forest"] == {"n_estimators": 5, "max_depth": 4, "max_features": 0.5, "min_samples_leaf": 7}
    # the next run without the flags is back on the defaults (nothing carried over)
    code, r, err = train_json(capsys, ds_dir, "--model", "lda", "--cv", "2")
    assert code == 0, err
    assert r["forest"] == T.FOREST_DEFAULT
    for bad in (("--max-features", "2"), ("--max-features", "half"), ("--min-leaf", "0")):
        code, r, err = train_json(capsys, ds_dir, "--model", "forest", *bad)
        assert code != 0 and r is None and bad[0] in err, bad
