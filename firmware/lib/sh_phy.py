"""Physical layer of the short-hop EM link (docs/shorthop.md, "Physical layer"):
the one definition of the sample rate, carrier, symbol timing, burst layout,
preamble and sync word, used by the transmitter's modulator (tx_modem), the
receiver's demodulator (rx_demod), the channel model and ``rigloop link``.

- ``FS_MODEM_HZ`` = 8000 samples/s at the DAC and the ADC; carrier fs/4 = 2 kHz;
  2000 baud, so ``SPS`` = 4 samples per symbol, one carrier cycle per symbol.
- BPSK, rectangular pulses, carrier phase pi/4: sample ``i`` (0..3) of a symbol is
  ``d * amp * IREF[i]`` with ``d`` = +1 for bit 0 and -1 for bit 1.  The quadrature
  reference ``QREF`` is what a 90 degree carrier shift (one sample of delay) gives.
- Burst: ``PREAMBLE_SYMS`` (32) alternating bits 0, 1, 0, 1, ... then the 32-bit
  ``SYNC_WORD`` (CCSDS 0x1ACFFC1D, MSB first), then the block: 40 bytes, coded
  (K = 7, r = 1/2, conv.py: 652 symbols) or uncoded (320 symbols, MSB first).
  The 64 known symbols are the "header".
"""
try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

import conv

FS_MODEM_HZ = const(8000)
CARRIER_HZ = const(2000)         # fs / 4
BAUD = const(2000)
SPS = const(4)                   # samples per symbol
PREAMBLE_SYMS = const(32)
SYNC_WORD = const(0x1ACFFC1D)    # < 2**30: a small int on every port
SYNC_BITS = const(32)
HEADER_SYMS = const(64)          # preamble + sync
BLOCK_BYTES = const(40)
BLOCK_BITS = const(320)
CODED_SYMS = const(652)          # (320 + 6) * 2
UNCODED_SYMS = const(320)
BURST_SYMS_CODED = const(716)    # 64 + 652
BURST_SYMS_UNCODED = const(384)  # 64 + 320
MAX_BURST_SYMS = const(716)

IREF = (1, -1, -1, 1)            # in-phase reference per sample of a symbol
QREF = (1, 1, -1, -1)            # quadrature reference


def header_bit(i):
    """Bit ``i`` (0..63) of the header: preamble 0,1,0,1,... then the sync word."""
    if i < PREAMBLE_SYMS:
        return i & 1
    return (SYNC_WORD >> (HEADER_SYMS - 1 - i)) & 1


HEADER = bytes(header_bit(i) for i in range(HEADER_SYMS))   # 0/1 per symbol


def payload_syms(coded):
    """Symbols of the block: 652 coded, 320 uncoded."""
    return CODED_SYMS if coded else UNCODED_SYMS


def build_burst(block, coded, out):
    """Write the symbol bits (one 0/1 per byte) of a whole burst for ``block``
    (40 bytes) into ``out`` (bytearray of at least ``MAX_BURST_SYMS``).  Returns the
    number of symbols (716 coded, 384 uncoded).  Allocates nothing."""
    h = HEADER
    i = 0
    while i < HEADER_SYMS:
        out[i] = h[i]
        i += 1
    if coded:
        return HEADER_SYMS + conv.encode(block, BLOCK_BITS, out, HEADER_SYMS)
    i = 0
    while i < BLOCK_BITS:
        out[HEADER_SYMS + i] = (block[i >> 3] >> (7 - (i & 7))) & 1
        i += 1
    return HEADER_SYMS + BLOCK_BITS
