"""Benchmark: the authenticated rig bus (prints figures, asserts nothing).

    python tests/benchmarks/bench_secoc.py

- µs per HMAC-SHA-256 of a 14-byte MAC input (one secured RigIO frame): the
  firmware's pure small-int version under MicroPython (WebAssembly, Node) and under
  CPython, and the C ``hmac`` the firmware uses under CPython;
- the rig bus load of the HIL's default run (2 s, from its bus.log: every frame's
  bits with worst-case stuffing), with and without the auth frames.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import can

from rigloop.codecs import secoc as S
from rigloop.firmware_tools import mp
from rigloop.firmware_tools.paths import firmware_module
from rigloop_hil import runner, scenario

H = firmware_module("hmac_sha256")
N = 300


def cpython_us(pure: bool) -> float:
    h = H.HmacSha256(S.TEST_KEY, pure=pure)
    m, out = bytearray(14), bytearray(8)
    t = time.perf_counter()
    for _ in range(N):
        h.mac_into(m, 14, out, 3, 5)
    return (time.perf_counter() - t) / N * 1e6


MP_SCRIPT = """
import time, hmac_sha256 as H
h = H.HmacSha256(b"k" * 32)
m = bytearray(14)
o = bytearray(8)
f = h.mac_into
t = time.ticks_us()
i = 0
while i < 50:
    f(m, 14, o, 3, 5)
    i += 1
print(time.ticks_diff(time.ticks_us(), t) / 50)
"""


def frame_bits(dlc: int) -> int:
    """Classic CAN, 11-bit id: 47 + 8 dlc bits, worst-case stuffing on the 34 + 8 dlc
    stuffable bits, plus 3 bits of interframe space."""
    return 47 + 8 * dlc + (34 + 8 * dlc - 1) // 4 + 3


def bus_load() -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as d:
        sc = scenario.load("default")
        sc.duration_s = 2.0
        runner.Run(sc, runner.Options(out=Path(d), progress=False)).run()
        bits = auth = 0
        with can.LogReader(str(Path(d) / "bus.log")) as r:
            for m in r:
                b = frame_bits(len(m.data))
                bits += b
                if m.arbitration_id in (S.RIG_IO_AUTH, S.CTRL_AUTH, S.HMI_AUTH, S.SURFACE_AUTH):
                    auth += b
    return bits / 2.0, auth / 2.0


r = mp.run_micropython("rig_controller", MP_SCRIPT)
print("HMAC-SHA-256 of one secured frame (14-byte input, 2 compressions):")
print(f"  MicroPython (WebAssembly/Node), pure small-int: {float(r.stdout.strip()):.0f} us"
      if r.returncode == 0 else f"  MicroPython failed: {r.stderr[-300:]}")
print(f"  CPython, the same pure code:                    {cpython_us(True):.0f} us")
print(f"  CPython, C hmac (the firmware's CPython path):  {cpython_us(False):.1f} us")
total, auth = bus_load()
print("rig bus load, HIL default run (2 s, bus.log, worst-case stuffing):")
print(f"  with auth frames:    {total / 1e3:.1f} kbit/s = {total / 5e3:.1f} % of 500 kbit/s")
print(f"  without them:        {(total - auth) / 1e3:.1f} kbit/s = {(total - auth) / 5e3:.1f} %")
