"""Benchmark: ``rigloop orient`` speed on one hour of 1 kHz IMU data (prints figures,
asserts nothing).

    python tests/benchmarks/bench_orient.py [--minutes 60]

Writes an NPY log: a tool at 30 deg inclination turning at 150 rpm with noise, in a
50 uT field. It then times:

- the C kernel alone, the filter plus the angles;
- the whole command, ``rigloop orient FILE ... --json`` in a fresh process: start-up,
  loading, filtering, summary;
- the same with ``--out`` (the per-sample CSV);
- the Python reference, on a 20 s excerpt, for the ratio.
"""
import argparse
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rigloop.downhole import marg as M
from rigloop.downhole import marg_c as C

ap = argparse.ArgumentParser()
ap.add_argument("--minutes", type=float, default=60.0)
a = ap.parse_args()
n = int(a.minutes * 60 * 1000)
rng = np.random.default_rng(1)
t = np.arange(n) / 1000.0
w = 150 / 60 * 2 * math.pi
inc = math.radians(30)
tf = w * t
# specific force of a tool at inclination inc, toolface tf (sensor frame), plus noise
acc = np.column_stack([M.G * math.sin(inc) * np.cos(tf), -M.G * math.sin(inc) * np.sin(tf),
                       -M.G * math.cos(inc) + 0 * t]) + rng.normal(0, 0.5, (n, 3))
gyro = np.column_stack([0 * t, 0 * t, w + 0 * t]) + rng.normal(0, 0.01, (n, 3))
mag = np.column_stack([20 * np.cos(tf), -20 * np.sin(tf), 45 + 0 * t]) + rng.normal(0, 0.3, (n, 3))
C.lib()
t0 = time.perf_counter()
q, st, _ = C.run(t, gyro, acc, mag)
t1 = time.perf_counter()
C.euler(q)
t2 = time.perf_counter()
c_s = t1 - t0
secs = n / 1000.0
print(f"{secs / 60:.0f} min at 1 kHz ({n} samples): C filter {t1 - t0:.2f} s ({secs / (t1 - t0):.0f}x real time, "
      f"{(t1 - t0) / n * 1e9:.0f} ns/sample), angles {t2 - t1:.2f} s")
k = 20_000
t0 = time.perf_counter()
M.run_reference(t[:k], gyro[:k], acc[:k], mag[:k])
pr = time.perf_counter() - t0
print(f"Python reference: {pr / k * 1e6:.1f} us/sample ({k / 1000 / pr:.1f}x real time) - "
      f"the C build is {pr / k / (c_s / n):.0f}x faster")
with tempfile.TemporaryDirectory() as td:
    f = Path(td) / "imu.npy"
    np.save(f, np.column_stack([t, gyro, acc, mag]))
    base = [sys.executable, "-m", "rigloop.cli", "orient", str(f), "--time", "0", "--gyro", "1,2,3", "--acc", "4,5,6",
            "--mag", "7,8,9", "--json"]
    for label, extra in (("summary only", []), ("with --out CSV", ["--out", str(Path(td) / "o.csv")])):
        t0 = time.perf_counter()
        subprocess.run(base + extra, check=True, capture_output=True)
        wall = time.perf_counter() - t0
        print(f"rigloop orient ({label}): {wall:.2f} s wall for {secs / 60:.0f} min: {secs / wall:.0f}x real time")
