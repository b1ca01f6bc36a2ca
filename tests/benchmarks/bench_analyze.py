"""Benchmark: `rigloop analyze` (the transmitter firmware's front end offline) on a
synthetic 2 kHz record of bit rpm, WOB, torque and acceleration.  Prints samples per
second, the real-time factor and the time an hour of data would take.
Usage: python tests/benchmarks/bench_analyze.py [SECONDS]"""
from __future__ import annotations

import contextlib
import io
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rigloop.cli import main as cli


def main(seconds: float = 120.0) -> None:
    fs = 2000.0
    t = np.arange(int(seconds * fs)) / fs
    rng = np.random.default_rng(1)
    rec = np.zeros(t.size, dtype=[(n, "f8") for n in ("t", "rpm", "wob", "tq", "ax", "ay", "az")])
    rec["t"] = t
    rec["rpm"] = 120 + 80 * np.sin(2 * np.pi * 0.8 * t)           # stick-slip-like swing
    rec["wob"] = 200 + rng.normal(0, 5, t.size)
    rec["tq"] = 1.5 + rng.normal(0, 0.05, t.size)
    rec["ax"], rec["ay"] = rng.normal(0, 0.5, (2, t.size))
    rec["az"] = -9.81 + rng.normal(0, 0.5, t.size)
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "rec.npy"
        np.save(f, rec)
        args = [str(f), "--time", "t", "--channel", "bit_rpm=rpm", "--channel", "wob=wob", "--channel", "torque=tq",
                "--channel", "acc_x=ax", "--channel", "acc_y=ay", "--channel", "acc_z=az", "--json", "--no-progress"]
        w0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            rc = cli(["analyze", *args])
        wall = time.perf_counter() - w0
    print(f"analyze: {t.size} samples ({seconds:.0f} s at 2 kHz, 6 channels) in {wall:.1f} s (exit {rc}): "
          f"{t.size / wall / 1e3:.0f} k samples/s, {seconds / wall:.1f} x real time, "
          f"{wall / t.size * 1e6:.1f} us/sample; one hour would take {3600 / (seconds / wall) / 60:.1f} min")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 120.0)
