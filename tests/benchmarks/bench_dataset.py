"""Benchmark: `rigloop dataset` throughput (HIL runs with the transmitter front end),
one process vs local workers.  Prints simulated seconds per wall second and windows
per second.  Usage: python tests/benchmarks/bench_dataset.py [RUNS]"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from rigloop.classifier import dataset as D


def main(n: int = 4) -> None:
    specs = D.default_campaign(n - 1, 1, seed=99, max_run_s=40.0)
    sim = sum(s.duration_s for s in specs)
    with tempfile.TemporaryDirectory() as d:
        for workers in (1, 2):
            t = time.perf_counter()
            meta = D.generate(specs, Path(d) / f"w{workers}", workers=workers, progress=False)
            wall = time.perf_counter() - t
            sim_done = sum(r["sim_time_s"] or 0 for r in meta["runs"])
            print(f"dataset, {workers} worker(s): {len(specs)} runs, {sim_done:.0f} s simulated (planned {sim:.0f}) "
                  f"in {wall:.1f} s = {sim_done / wall:.1f} x real time, "
                  f"{meta['generator']['windows'] / wall:.1f} windows/s")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 4)
