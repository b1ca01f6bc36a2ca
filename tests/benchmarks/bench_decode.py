"""Benchmark: ``rigloop decode`` throughput on one-hour captures (prints figures,
asserts nothing).

    python tests/benchmarks/bench_decode.py [--minutes 60]

Builds, in memory and then on disk in a temporary directory:

- **samples**: an 8 kHz short-hop capture, one coded burst per 0.512 s. The bursts
  come from the transmitter firmware's modulator. AWGN is set for Eb/N0 = 6 dB.
- **bytes**: the same blocks as a sync-framed serial byte stream.
- **uplink**: a 10 bit/s MWD bit stream of words, back to back.

Each one is decoded through the CLI code path (``decode.decode_file``). The script
prints captured seconds per wall second, and the frames found against the frames put
in.
"""
import argparse
import array
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.io import wavfile

from rigloop.downhole import decode
from rigloop.firmware_tools import paths

ap = argparse.ArgumentParser()
ap.add_argument("--minutes", type=float, default=60.0)
a = ap.parse_args()
secs = a.minutes * 60.0

P = paths.firmware_module("sh_packet", "shorthop_rx")
M = paths.firmware_module("tx_modem", "shorthop_tx")
U = paths.firmware_module("uplink", "shorthop_rx")
from rigloop_hil.emchannel import sigma_for_ebn0  # noqa: E402

n_blocks = int(secs / 0.512)
rng = np.random.default_rng(1)
blk = bytearray(40)
pl = bytearray(32)
mod = M.Modulator(4096)
period = 4096                                  # 0.512 s at 8 kHz
x = np.zeros(n_blocks * period, dtype=np.int16)
stream = bytearray()
buf = array.array("h", [0] * (716 * 4))
t0 = time.perf_counter()
for i in range(n_blocks):
    pl[:] = rng.integers(0, 256, 32, dtype=np.uint8).tobytes()
    pl[0] = pl[0] & 0x0F
    P.build(blk, P.TYPE_INFO, i & 0xFFFF, pl)
    mod.send(blk, True)
    mod.fill(buf, len(buf))
    x[i * period:i * period + len(buf)] = np.frombuffer(buf, dtype=np.int16)
    stream += P.SYNC_BYTES + blk
sigma = sigma_for_ebn0(4096.0, 6.0, 0.5)
x = np.clip(np.round(x + rng.normal(0, sigma, len(x))), -32768, 32767).astype(np.int16)
print(f"built {secs / 60:.0f} min: {n_blocks} blocks, {len(x)} samples, {len(stream)} bytes "
      f"in {time.perf_counter() - t0:.1f} s")

words = int(secs * 10 / 28)
bits = np.zeros(words * 28, dtype=np.uint8)
for i in range(words):
    f = U.frame(i % 8, i & 0xFF)
    bits[i * 28:(i + 1) * 28] = [(f >> (27 - k)) & 1 for k in range(28)]

args = dict(rate=None, column=None, bit_rate=10.0, packed=False, rig="lab")
with tempfile.TemporaryDirectory() as td:
    td = Path(td)
    wavfile.write(str(td / "c.wav"), 8000, x)
    (td / "c.bin").write_bytes(bytes(stream))
    (td / "u.bits").write_text("".join(map(str, bits)))
    for layer, f, captured, expect in (("samples", td / "c.wav", secs, n_blocks),
                                       ("bytes", td / "c.bin", secs, n_blocks),
                                       ("uplink", td / "u.bits", words * 2.8, words)):
        n = [0]
        t0 = time.perf_counter()
        st = decode.decode_file(f, layer, lambda recs: n.__setitem__(0, n[0] + len(recs)), **args)  # noqa: B023 - called within this iteration
        wall = time.perf_counter() - t0
        print(f"{layer:8s} {captured / 60:5.0f} min captured in {wall:6.1f} s wall: "
              f"{captured / wall:8.0f} captured s per wall s; frames {st['frames_valid']} of {expect}"
              + (f", FEC corrections {st.get('fec_corrections')}" if layer == "samples" else ""))
sys.exit(0)
