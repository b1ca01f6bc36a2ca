"""Benchmark: rig controller step time and code size (prints figures, asserts nothing).

    python tests/benchmarks/bench_rig_controller.py [--steps N]

Runs the conformance vectors (receive 6 serial frames, one control step, pack and
encode the outputs) under MicroPython (WebAssembly, Node) and CPython and prints
µs per step, heap bytes per step and .mpy bytes, and the cost of receiving one
authenticated frame (frame + auth frame, HMAC-SHA-256; tests/benchmarks/bench_secoc.py
has the MAC alone and the bus load).
"""
import argparse

from rigloop.firmware_tools import fwcheck

ap = argparse.ArgumentParser()
ap.add_argument("--steps", type=int, default=3000)
a = ap.parse_args()
rep = fwcheck.check(["rig_controller"], a.steps)
v = rep["targets"]["rig_controller"]
print(f"rig_controller: {a.steps} steps")
print(f"  MicroPython (WebAssembly/Node): {v['step_us']} us/step "
      f"({1e6 / max(v['step_us'], 1) / 100:.1f}x headroom at 100 Hz)")
print(f"  CPython:                        {v['cpython_step_us']} us/step")
print(f"  heap per step (MicroPython):    {v['heap_bytes_per_step']} B")
print(f"  .mpy total:                     {v['mpy_bytes']} B over {len(v['modules'])} modules")
print(f"  parity:                         {'identical' if v['parity_ok'] else 'MISMATCH'}")
print(f"  authenticated frame received:   {v.get('mac_us_per_frame')} us MicroPython (pure small-int "
      f"HMAC-SHA-256), {v.get('cpython_mac_us_per_frame')} us CPython (C hmac)")
