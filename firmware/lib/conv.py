"""K = 7, rate-1/2 convolutional code (generators 171, 133 octal) with a terminated
trellis (6 zero tail bits), and a soft-decision Viterbi decoder.  Integer only;
the decoder allocates nothing per decoded block (buffers are made in ``__init__``).

Encoder convention (equivalent to libfec's V27 with polynomials 0x4F/0x6D, no output
inversion): the register is ``reg = (bit << 6) | state`` where ``state`` holds the
previous six input bits, the most recent in bit 5; the two coded bits of each input
bit are ``c0 = parity(reg & 0o171)`` then ``c1 = parity(reg & 0o133)``; next state is
``reg >> 1``.  Block bits are taken MSB first from byte 0 onwards; after the last
data bit six 0 bits return the encoder to state 0.  A block of ``nbits`` data bits
gives ``2 * (nbits + 6)`` coded bits (652 for the 40-byte short-hop block).

Soft symbols: signed ints, positive means coded bit 0 (BPSK +1), negative bit 1;
the nominal scale is +-64 and the decoder accepts -127..127 (``array('b')``).
Branch metric: correlation ``+-y0 +-y1`` (|bm| <= 254); path metrics are maximised.
Over 326 steps a metric moves by at most 82 804; the unreachable start states begin
at -2**20, so every intermediate stays far inside +-2**30 (no renormalisation).
Survivor memory: one byte per butterfly and step (bit 0: decision of new state j,
bit 1: of state j + 32), 32 * (nbits + 6) bytes (10 432 for 320 bits).
"""
from array import array

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

K = const(7)
G0 = const(0o171)
G1 = const(0o133)
TAIL = const(6)
NSTATES = const(64)
_NEG = const(-1048576)      # -2**20: metric of unreachable states

# parity of 0..127
_PAR = bytes(bin(i).count("1") & 1 for i in range(128))
# expected output pair (c0 * 2 + c1) of old state 2j, input 0; the other three
# branches of the butterfly are complements (both generators tap bits 0 and 6)
_BT = bytes(_PAR[(2 * j) & G0] * 2 + _PAR[(2 * j) & G1] for j in range(32))


def coded_len(nbits):
    """Number of coded bits for ``nbits`` data bits: 2 * (nbits + 6)."""
    return 2 * (nbits + TAIL)


def encode(block, nbits, out, off):
    """Encode the first ``nbits`` bits of ``block`` (bytes-like, MSB first) plus the
    tail into ``out[off:off + 2 * (nbits + 6)]`` as one 0/1 value per byte.
    Returns the number of coded bits written.  Allocates nothing."""
    par = _PAR
    st = 0
    o = off
    i = 0
    nt = nbits + TAIL
    while i < nt:
        if i < nbits:
            b = (block[i >> 3] >> (7 - (i & 7))) & 1
        else:
            b = 0
        reg = (b << 6) | st
        out[o] = par[reg & G0]
        out[o + 1] = par[reg & G1]
        o += 2
        st = reg >> 1
        i += 1
    return o - off


class Viterbi:
    """Soft-decision Viterbi decoder for blocks of ``nbits`` data bits (default 320).

    After :meth:`decode`: ``metric`` is the final path metric of state 0 (larger is
    better; an error-free block at the nominal scale gives 64 * 2 * (nbits + 6)),
    ``corrections`` the number of coded hard decisions (sign of the soft symbol,
    0 counts as bit 0) that disagree with the re-encoded decoded bits, i.e. the
    channel bit errors the code corrected (or, for a wrong decode, mis-corrected).
    """

    def __init__(self, nbits=320):
        self.nbits = nbits
        self.nsteps = nbits + TAIL
        self.pm0 = array("i", [0] * NSTATES)
        self.pm1 = array("i", [0] * NSTATES)
        self.surv = bytearray(32 * self.nsteps)
        self.mm = array("i", [0, 0, 0, 0])
        self.metric = 0
        self.corrections = 0

    def decode(self, soft, off, out):
        """Decode ``2 * (nbits + 6)`` soft symbols ``soft[off:]`` into ``out``
        (bytearray of at least nbits / 8 bytes; the first ceil(nbits / 8) bytes are
        overwritten, MSB first).  Returns the number of corrections (see class doc).
        Allocates nothing."""
        old = self.pm0
        new = self.pm1
        surv = self.surv
        mm = self.mm
        bt = _BT
        i = 0
        while i < NSTATES:
            old[i] = _NEG
            i += 1
        old[0] = 0
        o = off
        base = 0
        for step in range(self.nsteps):
            y0 = soft[o]
            y1 = soft[o + 1]
            o += 2
            m0 = y0 + y1
            m1 = y0 - y1
            mm[0] = m0
            mm[1] = m1
            mm[2] = -m1
            mm[3] = -m0
            for j in range(32):
                m = mm[bt[j]]
                p0 = old[j + j]
                p1 = old[j + j + 1]
                a = p0 + m
                b = p1 - m
                if a >= b:
                    new[j] = a
                    d = 0
                else:
                    new[j] = b
                    d = 1
                a = p0 - m
                b = p1 + m
                if a >= b:
                    new[j + 32] = a
                else:
                    new[j + 32] = b
                    d |= 2
                surv[base + j] = d
            base += 32
            t = old
            old = new
            new = t
        self.metric = old[0]
        # traceback from state 0
        nb = self.nbits
        nbytes = (nb + 7) >> 3
        i = 0
        while i < nbytes:
            out[i] = 0
            i += 1
        st = 0
        step = self.nsteps - 1
        while step >= 0:
            j = st & 31
            hi = st >> 5                     # the input bit of this step
            d = (surv[step * 32 + j] >> hi) & 1
            if hi and step < nb:
                out[step >> 3] |= 0x80 >> (step & 7)
            st = (j << 1) | d
            step -= 1
        # corrections: re-encode and compare with the hard decisions
        par = _PAR
        st = 0
        o = off
        n = 0
        i = 0
        nt = self.nsteps
        while i < nt:
            if i < nb:
                b = (out[i >> 3] >> (7 - (i & 7))) & 1
            else:
                b = 0
            reg = (b << 6) | st
            h0 = 1 if soft[o] < 0 else 0
            h1 = 1 if soft[o + 1] < 0 else 0
            if h0 != par[reg & G0]:
                n += 1
            if h1 != par[reg & G1]:
                n += 1
            o += 2
            st = reg >> 1
            i += 1
        self.corrections = n
        return n
