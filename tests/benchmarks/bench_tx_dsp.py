"""Benchmark: transmitter sub conditioning and window features (prints figures,
asserts nothing).

    python tests/benchmarks/bench_tx_dsp.py [--windows N] [--window-n 512]

Runs TxFrontEnd on LCG-generated raw samples under MicroPython (WebAssembly, Node)
and CPython and prints µs per raw sample (13 channels: median-5, low-pass,
decimation), ms per window of features, and the .mpy sizes of the tx modules.
"""
import argparse
import re
import tempfile
from pathlib import Path

from rigloop.firmware_tools import fwcheck
from rigloop.firmware_tools import mp
from rigloop.firmware_tools import paths

SCRIPT = r"""
import sys, time
from array import array
import tx_pipeline as P
try:
    from time import ticks_us, ticks_diff
except ImportError:
    def ticks_us():
        return int(time.perf_counter() * 1e6)
    def ticks_diff(a, b):
        return a - b
fe = P.TxFrontEnd({"window_n": WN})
raw = array('h', [0] * 13)
seed = 1
def rnd(n):
    global seed
    seed = (seed * 1103515245 + 12345) & 0x3FFFFFFF
    return (seed >> 7) % n
t_cond = 0
t_feat = 0
n_samp = 0
for w in range(NW):
    for k in range(2 * WN):
        for c in range(13):
            raw[c] = rnd(8001) - 4000 + c * 1000
        t0 = ticks_us()
        done = fe.cond.step(raw)
        t1 = ticks_us()
        t_cond += ticks_diff(t1, t0)
        n_samp += 1
        if done:
            t0 = ticks_us()
            fe.features.compute()
            t_feat += ticks_diff(ticks_us(), t0)
print("US_PER_SAMPLE", t_cond / n_samp)
print("MS_PER_WINDOW", t_feat / NW / 1000)
"""

ap = argparse.ArgumentParser()
ap.add_argument("--windows", type=int, default=4)
ap.add_argument("--window-n", type=int, default=512)
a = ap.parse_args()
script = SCRIPT.replace("WN", str(a.window_n)).replace("NW", str(a.windows))
res = {}
for name, run in (("MicroPython (WebAssembly/Node)", mp.run_micropython), ("CPython", mp.run_cpython)):
    r = run("shorthop_tx", script)
    if r.returncode != 0:
        print(name, "failed:", r.stderr[-800:])
        continue
    us = float(re.search(r"US_PER_SAMPLE (\S+)", r.stdout).group(1))
    ms = float(re.search(r"MS_PER_WINDOW (\S+)", r.stdout).group(1))
    res[name] = (us, ms)
wn = a.window_n
print(f"tx front end: window {wn} (1 kHz), {a.windows} windows, 13 channels at 2 kHz")
for name, (us, ms) in res.items():
    load = (us * 2000 + ms * 1000 / (wn / 1000)) / 1e6 * 100
    print(f"  {name:32s} {us:8.1f} us/sample  {ms:8.2f} ms/window  (CPU load at 2 kHz: {load:.0f} %)")
tx = paths.firmware_root() / "shorthop_tx"
with tempfile.TemporaryDirectory() as td:
    tot = 0
    for f in [tx / m for m in ("tx_coeffs.py", "tx_filters.py", "tx_features.py", "tx_pipeline.py")]:
        n, err = fwcheck.compile_module(f, Path(td))
        tot += n or 0
        print(f"  {f.name:18s} {n if n else 'ERROR ' + err} B .mpy")
    print(f"  {'total':18s} {tot} B .mpy")
