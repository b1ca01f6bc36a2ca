"""Benchmark: `rigloop hil campaign` throughput.  Prints, for RUNS runs of campaign
seed 1 on one worker and on the CPU count of local workers: runs per minute per core,
simulated seconds per wall second (per core), and the projected wall time of the
2000-run campaign; then the two in-process firmware links (CPython over the
python-can bus, CPython behind the serial framing) on the same cases, the choice
the campaign makes (campaign.TRANSPORT).  Usage:
python tests/benchmarks/bench_campaign.py [RUNS]   (default 40)"""
from __future__ import annotations

import os
import sys
import time

from rigloop_hil import campaign as K
from rigloop_hil import runner as R


def links(n: int = 6) -> None:
    cases = [K.draw_case(K.run_seed(1, k)) for k in range(n)]
    for transport in ("can", "serial"):
        sim = wall = 0.0
        for c in cases:
            run = K.CampaignRun(c, R.Options(firmware="cpython", transport=transport, progress=False))
            t = time.perf_counter()
            s = run.run()
            wall += time.perf_counter() - t
            sim += s["sim_time_s"]
        print(f"link cpython/{transport:6s}: {n} cases, {sim:.0f} s simulated in {wall:.1f} s = "
              f"{sim / wall:.1f} x real time, {wall / (sim / 0.01) * 1e6:.0f} us per control step")
    print(f"the campaign uses cpython/{K.TRANSPORT}")


def main(n: int = 40) -> None:
    cores = os.cpu_count() or 1
    for workers in sorted({1, cores}):
        rep = K.campaign(n, 1, workers=workers)
        print(f"campaign, {workers} worker(s): {n} runs, {rep['sim_s']:.0f} s simulated in {rep['wall_s']:.1f} s: "
              f"{rep['runs_per_min_per_core']:.1f} runs/min/core, {rep['sim_s_per_wall_s_per_core']:.1f} sim-s per "
              f"wall-s per core; 2000 runs on {workers} core(s) ~ "
              f"{2000 / (rep['runs_per_min_per_core'] * workers):.0f} min")
    links()


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 40)
