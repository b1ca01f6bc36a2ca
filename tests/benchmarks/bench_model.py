"""Benchmark: the exported classifiers in the firmware runtime (``tx_model``): µs per
``predict`` on CPython and on the MicroPython WebAssembly port, bytes of the model
table file and the RAM its tables take (prints figures, asserts nothing); then the
heap the shipped models (firmware/shorthop_tx/tx_model_*.bin) hold on MicroPython.

    python tests/benchmarks/bench_model.py [--rows 500] [--features 16]

Models: a RandomForestClassifier of 20 trees, max_depth 8, and an MLP (32, 16) in a
Pipeline with StandardScaler, plus a DecisionTree (depth 10) and LDA for scale, all
on seeded synthetic integer features (magnitudes up to 2**29, Q8 ratios,
severities), 4 overlapping classes.

RAM: "payload" is the tables' bytes computed from their lengths; "heap" is measured
under MicroPython (``gc.mem_alloc()`` after ``gc.collect()`` before and after
``tx_model.load`` of the .bin file; then what ``tx_model.Model`` adds: its buffers,
cached references).  The loader reads each table with ``readinto`` into an array
allocated once, so the heap is the payload plus array headers.  Read it as an upper
bound: the WebAssembly port's collector is conservative (it does not even free a
deleted 40 KB bytes object, printed as the control).  "Shipped models": the heap
after importing ``tx_model`` (as .mpy) and after loading each shipped table file.  The WebAssembly port's µs are not a board's: compare models with
each other, not with the 0.512 s window directly (an STM32F4 at 168 MHz runs
bytecode roughly 2-5x slower than this host's WebAssembly).
"""
import argparse
import array
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.ensemble import RandomForestClassifier
from sklearn.neural_network import MLPClassifier
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.tree import DecisionTreeClassifier

from rigloop.classifier import export as ME
from rigloop.firmware_tools import mp

ap = argparse.ArgumentParser()
ap.add_argument("--rows", type=int, default=500, help="vectors timed per model (default 500)")
ap.add_argument("--features", type=int, default=16, help="input features (8..64, default 16)")
a = ap.parse_args()
LIM = (1 << 30) - 1


def synth(n, seed, nfeat):
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 4, n)
    cols = [3e8 + 4e7 * y + rng.normal(0, 6e7, n), -2e8 + 3e7 * (y % 2) + rng.normal(0, 5e7, n),
            1e7 * y + rng.normal(0, 2.5e7, n), np.clip(100 + 30 * y + rng.normal(0, 40, n), 0, 255),
            rng.integers(0, 3, n) + (y == 2), 5 * y + rng.normal(0, 8, n), rng.normal(0, 2.5e8, n),
            2 ** 29 + 1e6 * y + rng.normal(0, 3e6, n)]
    for k in range(nfeat - 8):        # weaker, mixed-scale features
        s = 10.0 ** (1 + k % 7)
        cols.append(s * (0.3 * y * ((k % 3) - 1) + rng.normal(0, 1, n)))
    return np.clip(np.column_stack(cols).round(), -LIM, LIM).astype(np.int64), y


nf = max(8, min(64, a.features))
X, y = synth(8000, 1, nf)
Xt, _ = synth(max(a.rows, 100), 2, nf)
Xt = Xt[:a.rows]
names = [f"f{i}" for i in range(nf)]
fidx = list(range(0, 2 * nf, 2))
models = {
    "forest 20 x depth 8": RandomForestClassifier(n_estimators=20, max_depth=8, random_state=0),
    "mlp (32, 16)": make_pipeline(StandardScaler(), MLPClassifier((32, 16), max_iter=400, random_state=0)),
    "tree depth 10": DecisionTreeClassifier(max_depth=10, random_state=0),
    "lda": make_pipeline(StandardScaler(), LinearDiscriminantAnalysis()),
}
BODY = """
import gc, array, time, tx_model
def bench(mod, xbytes, nf):
    gc.collect(); a0 = gc.mem_alloc()
    P = tx_model.load("/lib/" + mod + ".bin")
    gc.collect(); a1 = gc.mem_alloc()
    m = tx_model.Model(P)
    gc.collect(); a2 = gc.mem_alloc()
    X = array.array('i', xbytes)
    fi = array.array('H', P.FEATURES)
    n = len(X) // nf
    feat = array.array('i', [0] * (max(P.FEATURES) + 1))
    pred = m.predict
    tot = 0
    for r in range(n):
        for j in range(nf):
            feat[fi[j]] = X[r * nf + j]
        t0 = time.ticks_us()
        pred(feat)
        tot += time.ticks_diff(time.ticks_us(), t0)
    print("MP", mod, tot / n, a1 - a0, a2 - a1)
def control():
    # how far the port's gc.collect() frees: a deleted 40 KB bytes object
    gc.collect(); a0 = gc.mem_alloc()
    x = bytes(40960)
    del x
    gc.collect(); print("CONTROL", gc.mem_alloc() - a0)
control()
"""
print(f"{nf} features, {len(X)} training rows, {len(Xt)} timed vectors per model")
with tempfile.TemporaryDirectory() as td:
    infos = {}
    mods = {}
    body = BODY
    for i, (label, est) in enumerate(models.items()):
        t0 = time.perf_counter()
        est.fit(X, y)
        fit_s = time.perf_counter() - t0
        info = ME.export(est, names, fidx, "bench", Path(td) / f"_b{i}.bin", ["a", "b", "c", "d"], git_commit="")
        infos[label] = info
        mods[f"_b{i}.bin"] = Path(info["path"])
        # CPython: the runtime in this process
        rt = ME.runtime()
        m = rt.Model(ME.load_params(info["path"]))
        feat = array.array("i", [0] * (2 * nf))
        pred = m.predict
        rows = Xt.tolist()
        t0 = time.perf_counter()
        for row in rows:
            for j, v in zip(fidx, row):
                feat[j] = v
            pred(feat)
        cp_us = (time.perf_counter() - t0) / len(rows) * 1e6
        c, _ = ME.predict_int(info["path"], Xt)
        agree = float(np.mean(c == est.predict(Xt)))
        info.update(cp_us=cp_us, agree=agree, fit_s=fit_s)
        raw = array.array("i", Xt.reshape(-1).tolist()).tobytes()
        body += f"bench('_b{i}', {raw!r}, {nf})\n"
    r = mp.run_micropython("shorthop_tx", ME.micropython_script_with({}, body, mods), heapsize=16 << 20)
    if r.returncode != 0:
        print("MicroPython run failed:", r.stderr[-2000:], file=sys.stderr)
    mpres = {}
    for ln in r.stdout.splitlines():
        p = ln.split()
        if p and p[0] == "CONTROL":
            print(f"MicroPython (wasm) gc control: a deleted bytes(40960) still counts {p[1]} B after "
                  "gc.collect(), so the measured heap is an upper bound")
        if p and p[0] == "MP":
            mpres[p[1]] = (float(p[2]), int(p[3]), int(p[4]))
    for i, (label, info) in enumerate(infos.items()):
        us, heap_mod, heap_model = mpres.get(f"_b{i}", (float("nan"), -1, -1))
        size = (f"{info['n_nodes']} internal nodes, {info['n_leaf_rows']} leaf rows" if "n_nodes" in info
                else f"{info['n_weights']} weights+biases, layers {info['layers']}")
        print(f"{label:22s} {size}")
        print(f"{'':22s} predict: CPython {info['cp_us']:.1f} us, MicroPython (wasm) {us:.1f} us; "
              f"agreement with sklearn {info['agree'] * 100:.2f} %")
        print(f"{'':22s} file {info['file_bytes']} B; RAM: payload {info['ram_bytes']} B (computed), "
              f"heap after load {heap_mod} B + Model {heap_model} B (measured, MicroPython)")

# the shipped models, as a board holds them: tx_model as .mpy (its .py removed from the VM's
# /lib so the import takes the .mpy), the table files in /lib
SHIPPED = """
import gc, os
os.remove('/lib/tx_model.py')
gc.collect(); a0 = gc.mem_alloc()
import tx_model
gc.collect(); a1 = gc.mem_alloc()
mf = tx_model.load_model('tx_model_formation.bin', tx_layout.SCHEMA_HASH, tx_layout.N_FEATURES)
gc.collect(); a2 = gc.mem_alloc()
md = tx_model.load_model('tx_model_dysfunction.bin', tx_layout.SCHEMA_HASH, tx_layout.N_FEATURES)
gc.collect(); a3 = gc.mem_alloc()
print("SHIPPED", a1 - a0, a2 - a1, a3 - a2, a3 - a0)
"""
fw = ME.paths.firmware_root() / "shorthop_tx"
r = mp.run_micropython("shorthop_tx", "import tx_layout\n" + ME.micropython_script_with(
    {"tx_model": fw / "tx_model.py"}, SHIPPED), heapsize=16 << 20)
if r.returncode != 0:
    print("MicroPython run failed:", r.stderr[-2000:], file=sys.stderr)
for ln in r.stdout.splitlines():
    p = ln.split()
    if p and p[0] == "SHIPPED":
        sizes = {t: (fw / f"tx_model_{t}.bin").stat().st_size for t in ("formation", "dysfunction")}
        print(f"shipped models (MicroPython heap held, gc.mem_alloc after gc.collect): import tx_model (.mpy) "
              f"{p[1]} B; load formation ({sizes['formation']} B file) {p[2]} B; load dysfunction "
              f"({sizes['dysfunction']} B file) {p[3]} B; total {p[4]} B")
