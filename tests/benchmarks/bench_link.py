"""Benchmark: cost of the short-hop modem firmware (prints figures, asserts nothing).

    python tests/benchmarks/bench_link.py [--skip-micropython]

CPython: demodulator us per ADC sample (searching in noise, and receiving a coded
frame), Viterbi ms per 40-byte block, modulator us per DAC sample.  MicroPython
(WebAssembly port under Node, via rigloop.firmware_tools.mp.run_micropython): demodulator us per
sample and Viterbi ms per block, timed with time.ticks_us inside the VM.  And the
.mpy size of each module (mpy-cross bytecode).  Real time needs < 125 us per sample
(8 kHz) on the board, Viterbi included (one block per 358 ms).
"""
import argparse
import tempfile
import time
from array import array
from pathlib import Path

import numpy as np

from rigloop.firmware_tools import fwcheck
from rigloop.firmware_tools import mp
from rigloop.firmware_tools import paths

ap = argparse.ArgumentParser()
ap.add_argument("--skip-micropython", action="store_true")
a = ap.parse_args()

phy = paths.firmware_module("sh_phy", "shorthop_rx")
conv = paths.firmware_module("conv", "shorthop_rx")
rxd = paths.firmware_module("rx_demod", "shorthop_rx")
txm = paths.firmware_module("tx_modem", "shorthop_tx")

rng = np.random.default_rng(1)
blk = rng.integers(0, 256, 40, dtype=np.uint8).tobytes()
m = txm.Modulator(16384)
dac = array("h", [0] * 4 * 716)
m.send(blk, True)
t = time.perf_counter()
reps = 20
for _ in range(reps):
    m.pos = 0
    m.fill(dac, len(dac))
us_mod = (time.perf_counter() - t) / (reps * len(dac)) * 1e6

x = np.frombuffer(dac, np.int16).astype(float) / 4
noise = rng.normal(0, 1500, 40000)
frame = np.clip(np.rint(np.concatenate([noise[:500], x + rng.normal(0, 1500, len(x)), noise[:500]])),
                -32768, 32767).astype(int).tolist()
search = np.clip(np.rint(noise), -32768, 32767).astype(int).tolist()


def run(samples, reps):
    t = time.perf_counter()
    for _ in range(reps):
        d = rxd.Demodulator(True)
        i = 0
        while i < len(samples):
            i += d.push_block(samples, i, len(samples) - i)
            if d.ready:
                assert bytes(d.block) == blk
                d.ack()
    return (time.perf_counter() - t) / (reps * len(samples)) * 1e6


us_search = run(search, 3)
us_frame = run(frame, 5)
v = conv.Viterbi(320)
coded = bytearray(652)
conv.encode(blk, 320, coded, 0)
soft = array("b", [(64 if c == 0 else -64) + int(rng.integers(-60, 61)) for c in coded])
t = time.perf_counter()
for _ in range(20):
    v.decode(soft, 0, bytearray(40))
ms_vit = (time.perf_counter() - t) / 20 * 1e3
print("short-hop modem benchmark")
print(f"  CPython  modulator          {us_mod:7.2f} us/sample")
print(f"  CPython  demod (searching)  {us_search:7.2f} us/sample")
print(f"  CPython  demod (coded frame, Viterbi included) {us_frame:7.2f} us/sample")
print(f"  CPython  Viterbi            {ms_vit:7.2f} ms/block (320 bits, 64 states)")

MP_SCRIPT = r"""
import time
from array import array
import rx_demod, conv, sh_phy
seed = 99
def rnd():
    global seed
    seed = (seed * 1103515245 + 12345) & 0x3FFFFFFF
    return seed >> 14
blk = bytearray(40)
for i in range(40):
    blk[i] = rnd() & 255
syms = bytearray(sh_phy.MAX_BURST_SYMS)
ns = sh_phy.build_burst(blk, True, syms)
n = 4 * ns
tot = n + 1000
adc = array('h', [0] * tot)
for i in range(tot):
    j = i - 500
    x = ((-4000 if syms[j >> 2] else 4000) * sh_phy.IREF[j & 3]) if 0 <= j < n else 0
    adc[i] = x + ((rnd() & 4095) + (rnd() & 4095) - 4095)
def run(buf, k, m):
    d = rx_demod.Demodulator(True)
    t0 = time.ticks_us()
    i = 0
    while i < m:
        i += d.push_block(buf, i, m - i)
    return time.ticks_diff(time.ticks_us(), t0), d
noise = array('h', [0] * 8000)
for i in range(8000):
    noise[i] = (rnd() & 4095) + (rnd() & 4095) - 4095
ts, d = run(noise, 0, 8000)
tf, d = run(adc, 0, tot)
ok = bytes(d.block) == bytes(blk)
v = conv.Viterbi(320)
out = bytearray(40)
t0 = time.ticks_us()
for r in range(3):
    v.decode(d.soft, 0, out)
tv = time.ticks_diff(time.ticks_us(), t0) // 3
print(ts, 8000, tf, tot, tv, ok)
"""
if not a.skip_micropython:
    r = mp.run_micropython("shorthop_rx", MP_SCRIPT)
    if r.returncode != 0:
        print("  MicroPython run failed:", r.stderr.strip()[-500:])
    else:
        ts, ns_, tf, nf, tv, ok = r.stdout.split()
        print(f"  MicroPython (wasm) demod (searching)  {int(ts) / int(ns_):7.2f} us/sample")
        print(f"  MicroPython (wasm) demod (coded frame, Viterbi included) {int(tf) / int(nf):7.2f} us/sample"
              f"  (frame decoded: {ok})")
        print(f"  MicroPython (wasm) Viterbi            {int(tv) / 1000:7.2f} ms/block")

with tempfile.TemporaryDirectory() as td:
    root = paths.firmware_root()
    tot = 0
    for rel in ("lib/sh_phy.py", "lib/conv.py", "shorthop_tx/tx_modem.py", "shorthop_rx/rx_demod.py"):
        nbytes, err = fwcheck.compile_module(root / rel, Path(td))
        tot += nbytes or 0
        print(f"  .mpy {rel:28s} {nbytes if nbytes else 'ERROR ' + err} bytes")
    print(f"  .mpy total {tot} bytes")
