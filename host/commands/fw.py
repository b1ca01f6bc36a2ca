"""``rigloop fw check``: mpy-cross sizes, MicroPython/CPython parity, heap and speed of the firmware."""
from __future__ import annotations

import argparse
import json
import sys

from rigloop.firmware_tools import paths
from rigloop.firmware_tools.fwcheck import DEFAULT_STEPS, check


def add_subparser(sub):
    p = sub.add_parser("fw", help="firmware checks (mpy-cross, MicroPython/CPython parity, heap, speed)",
                       description="Firmware checks.\n\nexamples:\n  rigloop fw check\n"
                                   "  rigloop fw check --json --target rig_controller --steps 1000",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", choices=["check"])
    p.add_argument("--json", action="store_true", help="machine-readable report on stdout")
    p.add_argument("--target", action="append", choices=list(paths.TARGETS),
                   help="only this target (repeatable; default all)")
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS, help="control steps of the vectors (default 3000)")
    p.set_defaults(func=_do_fw)


def _do_fw(args) -> int:
    if args.steps < 100:
        print("--steps must be at least 100", file=sys.stderr)
        return 2
    try:
        rep = check(args.target or list(paths.TARGETS), args.steps)
    except FileNotFoundError as e:
        print(f"rigloop fw check: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        for t, v in rep["targets"].items():
            print(f"{t}:")
            for m, n in v["modules"].items():
                print(f"  {m:34s} {n if n is not None else 'FAILED':>7} B")
            print(f"  {'total .mpy':34s} {v['mpy_bytes']:>7} B")
            for name, n in v.get("data_files", {}).items():
                print(f"  {name:34s} {n:>7} B (data)")
            for m, err in v["compile_errors"].items():
                print(f"  mpy-cross error in {m}: {err}")
            print(f"  parity MicroPython/CPython over {v['vectors_steps']} steps: "
                  f"{'identical' if v['parity_ok'] else 'MISMATCH'}")
            if "first_mismatch" in v:
                print(f"    first mismatch: {v['first_mismatch']}")
            print(f"  heap per control step (MicroPython, heap_lock): {v['heap_bytes_per_step']} B "
                  f"({'locked run ok' if v['heap_locked_ok'] else 'ALLOCATED under heap_lock'})")
            if v.get("app_heap_bytes") is not None:
                print(f"  heap held by the built application (MicroPython): {v['app_heap_bytes']} B")
            print(f"  step time: {v['step_us']} us MicroPython (WebAssembly), {v['cpython_step_us']} us CPython"
                  f" per {v['step_unit']}"
                  + (f" ({v['us_per_sample']} us per sample)" if "us_per_sample" in v else ""))
            for k in ("micropython_error", "cpython_error"):
                if k in v:
                    print(f"  {k}: {v[k]}")
        for t, why in rep["skipped"].items():
            print(f"{t}: skipped - {why}")
        print("OK" if rep["ok"] else "FAILED")
    return 0 if rep["ok"] else 1
