"""Benchmark: the MSE auto-driller's cost on the rig controller, and the evaluation's
HIL run times (prints figures, asserts nothing).

    python tests/benchmarks/bench_autodrill.py [--seconds N] [--no-hil]

1. ``rc_autodrill`` under MicroPython (WebAssembly, Node) and CPython: µs per
   ``sample()`` (every 10 ms control step) and per ``tick()`` (once a second), over N
   simulated seconds of a plant that walks the search through its phases; its .mpy size.
2. HIL runs of ``rigloop hil evaluate``'s strategies on the default column: simulated
   seconds, wall seconds and real-time factor of each kind of run (surface-only,
   truth sensors, the whole downhole chain).
"""
import argparse
import json
import tempfile
from pathlib import Path

from rigloop.firmware_tools import fwcheck
from rigloop.firmware_tools import fwconfig
from rigloop.firmware_tools import mp
from rigloop.firmware_tools import paths

SCRIPT = r"""
import sys
try:
    from time import ticks_us, ticks_diff
except ImportError:
    import time
    def ticks_us():
        return time.perf_counter_ns() // 1000
    def ticks_diff(a, b):
        return a - b
import rc_autodrill as A
ad = A.AutoDriller(CFG, 3430, 12000)
sample = ad.sample
tick = ad.tick
ad.begin(1500, 6000)
d = 0
us_s = 0
us_t = 0
for t in range(SECONDS):
    W = ad.rec_wob
    N = ad.rec_rpm
    we = W if W <= 2200 else 2200 + (W - 2200) // 10
    rop = (we - 200) * N // 10800
    tq = 20 + W * 8 // 100 + (t * 7) % 5
    t0 = ticks_us()
    for k in range(100):
        d += rop
        sample(W, tq, N, d // 10000)
    t1 = ticks_us()
    tick(280, W, N)
    t2 = ticks_us()
    us_s += ticks_diff(t1, t0)
    us_t += ticks_diff(t2, t1)
print("US %d %d %s" % (us_s * 10 // SECONDS, us_t * 1000 // SECONDS, sys.implementation.name))
"""


def firmware_figures(seconds: int) -> None:
    cfg = dict(fwconfig.to_firmware(fwconfig.lab_rig())["autodrill"], mode=2, use_downhole=0)
    script = "CFG = %s\nSECONDS = %d\n" % (json.dumps(cfg), seconds) + SCRIPT
    print(f"rc_autodrill: {seconds} simulated seconds (100 sample() + 1 tick() each)")
    for name, run in (("MicroPython (WebAssembly/Node)", mp.run_micropython), ("CPython", mp.run_cpython)):
        r = run("rig_controller", script)
        line = [ln for ln in r.stdout.splitlines() if ln.startswith("US ")]
        if r.returncode != 0 or not line:
            print(f"  {name}: failed: {r.stderr[-300:]}")
            continue
        _, s10, t1000, _ = line[0].split()
        print(f"  {name:31s} sample() {int(s10) / 1000:.2f} us/step, tick() {int(t1000) / 1000:.1f} us/s")
    with tempfile.TemporaryDirectory() as td:
        n, err = fwcheck.compile_module(paths.firmware_root() / "rig_controller" / "rc_autodrill.py", Path(td))
    print(f"  rc_autodrill.mpy:               {n} B" if n else f"  mpy-cross failed: {err}")


def hil_figures() -> None:
    from rigloop_hil import evaluate as E
    from rigloop_hil import runner, scenario
    sc = scenario.load("default")
    print("HIL runs on the default column (one process):")
    kinds = (("fixed (truth sensors only)", E.strategy_scenario(sc, "fixed")),
             ("optimiser (truth sensors only)", E.strategy_scenario(sc, "optimiser")),
             ("optimiser_downhole (whole chain)", E.strategy_scenario(sc, "optimiser_downhole")),
             ("grid point (surface only)", E.grid_scenario(sc, 280.0, 1200.0)))
    for name, s in kinds:
        r = runner.run(s, runner.Options(progress=False))
        print(f"  {name:34s} {r['sim_time_s']:7.1f} sim s in {r['wall_time_s']:6.1f} s: "
              f"real-time factor {r['realtime_factor']}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=int, default=300)
    ap.add_argument("--no-hil", action="store_true")
    a = ap.parse_args()
    firmware_figures(a.seconds)
    if not a.no_hil:
        hil_figures()
