"""BPSK demodulator of the short-hop receiver: int16 ADC samples at 8 kHz in, the
40-byte block out (the CRC and the block's meaning are sh_packet's business).

Signal path (all integer, allocation-free per sample; ``>>`` floors):

0. Impulse blanker: a sample whose magnitude exceeds 4x the running mean |sample|
   (time constant 64 samples, ``lvl`` in Q6 counts, <= 2**21) is replaced by 0,
   unless the run score (+2 per sample over, -1 per sample under, capped at 40)
   exceeds 12: then it is a real level change, e.g. a burst starting after silence,
   and the samples are kept so the level catches up within about 100 samples.  On Gaussian
   noise that blanks 0.14 % of samples (a 0.006 dB loss); motor impulses of 10x the
   signal are mostly removed before they can spoil a header or a soft symbol.

1. Mixing with the fs/4 references is a sign flip: ``IREF = (+1, -1, -1, +1)``,
   ``QREF = (+1, +1, -1, -1)`` indexed by the sample counter mod 4.  The sliding
   4-sample sums ``si``, ``sq`` of the mixed samples are updated exactly
   (add the new sample, remove the one 4 samples back), so at every sample they are
   the complex symbol z of the timing phase ``a = n mod 4`` that ends there
   (|si|, |sq| <= 131 072).
2. Acquisition (non-coherent, per timing phase).  Search scale ``z = s >> 7``
   (|z| <= 1024, |z|^2 <= 2**21) goes into a 64-symbol ring per phase.  A known
   header (32 alternating preamble symbols, then the 32-bit sync) is looked for with
   the envelope of the matched correlation, which needs no carrier phase:
   - gate: ``Sp`` = sliding coherent sum of the alternating preamble over the 32
     symbols before the last 32 (two adds per sample); pass when
     ``|Sp|^2 / (32 E32) >= 0.15`` (E32 = energy of those symbols; and E32 > 128).
     Noise passes 0.65 % of the tests (exp(-4.8)); the true header never failed in
     400 000 simulated trials at Es/N0 = 1 dB.
   - confirm: ``S = sum a_j z_j`` over all 64 header symbols (preamble part from
     ``Sp``, 32 multiply-free terms for the sync), pass when
     ``rho = |S|^2 / (64 E64) >= 0.25`` (0.45 while a frame is being received, so
     data never restarts a frame).  In noise or random data rho ~ Exp(1)/64, so a
     test passes with probability exp(-16) = 1.1e-7, and only 0.65 % of tests
     reach it: about 6e-6 false syncs per second at 8000 tests/s.  The true header
     at Es/N0 = 1 dB: rho's 1e-4 quantile is 0.37 (simulated).
   - timing: the alignments n-1 .. n+2 around the first pass are compared by |S|^2
     and the largest is taken; its phase is the symbol timing of the frame.
   (A hard-decision differential-product detector was tried first; at Es/N0 = 2 dB,
   the coded operating point, it missed 4e-4 of headers, see docs/shorthop.md.)
3. Coherent detection.  Receive scale ``z = s >> 3`` (|z| <= 16 384).  The channel
   estimate C (complex, Q4 of the receive scale) starts at the header correlation
   ``S`` (phase and amplitude, so no 180 degree ambiguity) and is tracked decision
   directed: ``C += d z - C / 16`` (d = sign of Re(z C*), 16-symbol time constant)
   which follows carrier phase drift and slow amplitude modulation (rotation AM).
   Soft symbol ``y = Re(z C*) // (|C0|^2 >> 6)`` with C0 the estimate at the sync:
   nominal +-64, clipped to +-127.  Scaling by the fixed C0 rather than the current
   |C| keeps the amplitude in the soft value (maximal-ratio weighting: with rotation
   AM the faded symbols count less in the Viterbi metric, the noise being constant).
   Symbols with |y| > 127 (impulses) do not update C.  |z| |C| <= 2**28.
   Lost lock: |C|^2 falling below 1/64 of its value at the sync (signal gone)
   aborts the frame (``lost_lock``); so does a new header found mid-frame.
4. Coded: the 652 soft symbols go to conv.Viterbi; uncoded: sign decisions.

Per frame (valid while ``ready``): ``block`` (40 bytes), ``sync_rho_q8`` (rho * 256
of the header), ``timing_phase``, ``corrections`` (coded hard decisions the Viterbi
decoder corrected), ``metric``; :meth:`esn0_db` estimates Es/N0 from the soft
symbols.  Counters: ``syncs``, ``frames``, ``lost_lock``.  A frame completed while
the previous one is still ``ready`` overwrites it (``overruns`` counts that).
"""
from array import array

import conv
import sh_phy

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

SEARCH = const(0)
RX = const(1)
E32_MIN = const(128)       # gate floor: mean |z|^2 >= 4 (search scale), ~64 counts peak
HOLDOFF_SYMS = const(16)   # no header search in the first symbols of a frame
CAND_SAMPLES = const(28)   # peak search: alignments up to 7 symbols after the first pass
SOFT_MAX = const(127)
BLANK_RUN = const(12)      # run score above which samples over the threshold are kept
BLANK_CAP = const(40)


# 10**(d/20) * 256 for d = -20..80: Es/N0 thresholds of the 0.5 dB steps -10..+40 dB, Q8
ESN0_Q8 = (26, 29, 32, 36, 41, 46, 51, 57, 64, 72, 81, 91, 102, 114, 128, 144, 162, 181, 203, 228, 256, 287,
           322, 362, 406, 455, 511, 573, 643, 722, 810, 908, 1019, 1144, 1283, 1440, 1615, 1812, 2033, 2282,
           2560, 2872, 3223, 3616, 4057, 4552, 5108, 5731, 6430, 7215, 8095, 9083, 10192, 11435, 12830, 14396,
           16153, 18123, 20335, 22816, 25600, 28724, 32228, 36161, 40573, 45524, 51079, 57311, 64304, 72151,
           80954, 90832, 101915, 114351, 128304, 143959, 161525, 181234, 203348, 228160, 256000, 287237,
           322285, 361610, 405733, 455240, 510787, 573113, 643043, 721506, 809543, 908322, 1019154, 1143510,
           1283039, 1439594, 1615251, 1812341, 2033480, 2281602, 2560000)


class Demodulator:
    """Feed every ADC sample with :meth:`push` or :meth:`push_block`; when ``ready``
    read ``block`` and the stats, then call :meth:`ack`."""

    def __init__(self, coded=True):
        self.coded = coded
        self.nsym = sh_phy.payload_syms(coded)
        self.hist = array("i", [0, 0, 0, 0])
        self.si = 0
        self.sq = 0
        self.n = 0                                  # sample counter mod 256
        self.ri = array("i", [0] * 256)             # ring: index 4k + phase
        self.rq = array("i", [0] * 256)
        self.re = array("i", [0] * 256)
        self.spi = array("i", [0, 0, 0, 0])         # preamble sums per phase
        self.spq = array("i", [0, 0, 0, 0])
        self.e32 = array("i", [0, 0, 0, 0])
        self.e64 = array("i", [0, 0, 0, 0])
        # sync symbols, newest first: +1 for bit 0, -1 for bit 1
        self.sync_a = array("b", [1 - 2 * sh_phy.header_bit(63 - i) for i in range(32)])
        self.state = SEARCH
        self.cand = 0
        self.best = -1
        self.best_n = 0
        self.best_si = 0
        self.best_sq = 0
        self.best_e = 0
        self.c_si = 0           # last correlation (set by _corr)
        self.c_sq = 0
        self.la = 0             # locked timing phase
        self.ci = 0             # channel estimate, Q4 of the receive scale
        self.cq = 0
        self.p0 = 0
        self.den = 1
        self.cnt = 0
        self.soft = array("b", [0] * sh_phy.CODED_SYMS)
        self.block = bytearray(sh_phy.BLOCK_BYTES)
        self.vit = conv.Viterbi(sh_phy.BLOCK_BITS)
        self.one = array("h", [0])
        self.ready = False
        self.sync_rho_q8 = 0
        self.timing_phase = 0
        self.corrections = 0
        self.metric = 0
        self.sabs = 0
        self.ssq = 0
        self.syncs = 0
        self.frames = 0
        self.lost_lock = 0
        self.overruns = 0
        self.lvl = 0            # 64 * mean |sample| (blanker level, Q6 counts)
        self.nblank = 0         # consecutive samples above the blanking threshold
        self.blanked = 0        # samples blanked so far

    def ack(self):
        """Release the delivered block (clears ``ready``)."""
        self.ready = False

    def push(self, sample):
        """One ADC sample (int16 counts).  Returns True when a frame completed."""
        self.one[0] = sample
        self.push_block(self.one, 0, 1)
        return self.ready

    def _corr(self, a, nn):
        """|S >> 2|^2 of the 64-symbol header correlation for the phase ``a`` whose
        newest symbol is at ring index ``nn``; S in ``c_si``, ``c_sq``."""
        ri = self.ri
        rq = self.rq
        sa = self.sync_a
        if nn & 4:                      # -(-1)^k with k = nn >> 2
            si = self.spi[a]
            sq = self.spq[a]
        else:
            si = -self.spi[a]
            sq = -self.spq[a]
        j = nn
        i = 0
        while i < 32:
            if sa[i] > 0:
                si += ri[j]
                sq += rq[j]
            else:
                si -= ri[j]
                sq -= rq[j]
            j = (j - 4) & 255
            i += 1
        self.c_si = si
        self.c_sq = sq
        si >>= 9
        sq >>= 9
        return si * si + sq * sq

    def _lock(self, nn):
        """Start a frame at the best alignment; the symbols received since it (at
        most 8, still in the ring) are detected at once."""
        self.state = RX
        bn = self.best_n
        self.la = bn & 3
        self.timing_phase = self.la
        self.cnt = 0
        ci = self.best_si >> 5
        cq = self.best_sq >> 5
        self.ci = ci
        self.cq = cq
        ci >>= 4
        cq >>= 4
        self.p0 = ci * ci + cq * cq
        d = self.p0 >> 6
        self.den = d if d > 0 else 1
        d = self.best_e >> 6
        self.sync_rho_q8 = self.best // (d if d > 0 else 1)
        self.sabs = 0
        self.ssq = 0
        self.syncs += 1
        k = ((nn - bn) & 255) >> 2
        j = bn
        while k > 0:
            j = (j + 4) & 255
            self._sym(self.ri[j], self.rq[j])
            k -= 1

    def _sym(self, si, sq):
        """One coherent soft symbol from the symbol sums (si, sq) of the locked
        phase.  Returns True when it completed the frame."""
        xi = si >> 3
        xq = sq >> 3
        ci = self.ci
        cq = self.cq
        c4i = ci >> 4
        c4q = cq >> 4
        u = xi * c4i + xq * c4q
        p = c4i * c4i + c4q * c4q
        y = u // self.den
        if -SOFT_MAX <= y <= SOFT_MAX:
            if u >= 0:
                self.ci = ci + xi - (ci >> 4)
                self.cq = cq + xq - (cq >> 4)
            else:
                self.ci = ci - xi - (ci >> 4)
                self.cq = cq - xq - (cq >> 4)
        elif y > 0:
            y = SOFT_MAX
        else:
            y = -SOFT_MAX
        c = self.cnt
        self.soft[c] = y
        c += 1
        self.cnt = c
        if y < 0:
            self.sabs -= y
        else:
            self.sabs += y
        self.ssq += y * y
        if p < (self.p0 >> 6):
            self.lost_lock += 1
            self.state = SEARCH
        elif c >= self.nsym:
            self._finish()
            return True
        return False

    def _finish(self):
        soft = self.soft
        blk = self.block
        if self.coded:
            self.vit.decode(soft, 0, blk)
            self.corrections = self.vit.corrections
            self.metric = self.vit.metric
        else:
            i = 0
            while i < sh_phy.BLOCK_BYTES:
                blk[i] = 0
                i += 1
            m = 0
            i = 0
            while i < sh_phy.UNCODED_SYMS:
                y = soft[i]
                if y < 0:
                    blk[i >> 3] |= 0x80 >> (i & 7)
                    m -= y
                else:
                    m += y
                i += 1
            self.corrections = 0
            self.metric = m
        if self.ready:
            self.overruns += 1
        self.ready = True
        self.frames += 1
        self.state = SEARCH

    def push_block(self, buf, off, n):
        """Process ``buf[off:off + n]`` (int16 ADC counts, any indexable of ints).
        Stops right after a sample that completes a frame, so that frame can be read
        before the next one; returns the number of samples consumed."""
        hist = self.hist
        ri = self.ri
        rq = self.rq
        re = self.re
        spi = self.spi
        spq = self.spq
        e32 = self.e32
        e64 = self.e64
        si = self.si
        sq = self.sq
        nn = self.n
        lvl = self.lvl
        nb = self.nblank
        i = off
        end = off + n
        while i < end:
            r = buf[i]
            i += 1
            # ---- impulse blanker ----
            ar = r if r >= 0 else -r
            t = lvl >> 4
            if ar > t:
                nb += 2
                if nb <= BLANK_RUN:
                    r = 0
                    ar = t
                    self.blanked += 1
                elif nb > BLANK_CAP:
                    nb = BLANK_CAP
            elif nb:
                nb -= 1
            lvl += ar - (lvl >> 6)
            a = nn & 3
            d = r - hist[a]
            hist[a] = r
            if a == 0:
                si += d
                sq += d
            elif a == 1:
                si -= d
                sq += d
            elif a == 2:
                si -= d
                sq -= d
            else:
                si += d
                sq -= d
            zi = si >> 7
            zq = sq >> 7
            e = zi * zi + zq * zq
            oi = ri[nn]
            oq = rq[nn]
            oe = re[nn]
            ri[nn] = si
            rq[nn] = sq
            re[nn] = e
            m = nn ^ 128
            if nn & 4:
                spi[a] -= ri[m] - oi
                spq[a] -= rq[m] - oq
            else:
                spi[a] += ri[m] - oi
                spq[a] += rq[m] - oq
            e64[a] += e - oe
            ev = e32[a] + re[m] - oe
            e32[a] = ev
            srch = True
            if self.state == RX:
                if a == self.la and self._sym(si, sq):
                    nn = (nn + 1) & 255
                    break
                srch = self.cnt >= HOLDOFF_SYMS
            # ---- header search ----
            if self.cand:
                v = self._corr(a, nn)
                if v > self.best:
                    self.best = v
                    self.best_n = nn
                    self.best_si = self.c_si
                    self.best_sq = self.c_sq
                    self.best_e = e64[a]
                self.cand -= 1
                if self.cand == 0:
                    if self.state == RX:
                        self.lost_lock += 1
                    self._lock(nn)
            elif srch and ev > E32_MIN:
                x = spi[a] >> 8
                z = spq[a] >> 8
                if x * x + z * z >= ev + ev // 5:
                    v = self._corr(a, nn)
                    t = e64[a]
                    if self.state == RX:
                        t += (t * 4) // 5
                    if v >= t:
                        self.best = v
                        self.best_n = nn
                        self.best_si = self.c_si
                        self.best_sq = self.c_sq
                        self.best_e = e64[a]
                        b = (a - 1) & 3
                        m = (nn - 1) & 255
                        v = self._corr(b, m)
                        if v > self.best:
                            self.best = v
                            self.best_n = m
                            self.best_si = self.c_si
                            self.best_sq = self.c_sq
                            self.best_e = e64[b]
                        self.cand = CAND_SAMPLES
            nn = (nn + 1) & 255
        self.si = si
        self.sq = sq
        self.n = nn
        self.lvl = lvl
        self.nblank = nb
        return i - off

    def _es_q8(self):
        """Es/N0 of the last frame as a Q8 linear ratio, small ints only: mean |y| in
        Q4 and mean y^2 in Q8 (exact division in two parts), var = E[y^2] - E|y|^2.
        Capped at 2**22 (66 dB)."""
        n = self.nsym
        m_q4 = (self.sabs << 4) // n                           # <= 127 * 16
        q, r = self.ssq // n, self.ssq % n
        p_q8 = (q << 8) + ((r << 8) // n)                      # <= 16129 * 256
        var_q8 = p_q8 - m_q4 * m_q4
        if var_q8 <= 0:
            return 1 << 22
        es = ((m_q4 * m_q4) << 7) // var_q8                    # m^2 / (2 var) in Q8
        return es if es < (1 << 22) else (1 << 22)

    def esn0_x100(self):
        """Es/N0 estimate of the last frame, linear ratio x 100 (int), from its soft
        symbols: mean |y| squared over twice the variance (biased high at low SNR,
        where decisions err; clipping at +-127 biases it low above ~15 dB).
        Allocation-free: every intermediate is a small int."""
        return (self._es_q8() * 100) >> 8

    def esn0_half_db(self):
        """The same estimate in 0.5 dB steps (int, -20..80 = -10..+40 dB), by search in
        ``ESN0_Q8``; allocation-free."""
        x = self._es_q8()
        lo, hi = 0, len(ESN0_Q8) - 1
        if x <= ESN0_Q8[0]:
            return -20
        while lo < hi:                   # largest i with ESN0_Q8[i] <= x
            mid = (lo + hi + 1) >> 1
            if ESN0_Q8[mid] <= x:
                lo = mid
            else:
                hi = mid - 1
        return lo - 20

    def esn0_db(self):
        """:meth:`esn0_x100` in dB (float; host side or diagnostics)."""
        v = self.esn0_x100()
        if v <= 0:
            return -99.0
        # 10 log10(v / 100) without the math module (not in every port's stubs):
        # log10 from the float exponent is not available either, so iterate
        d = 0.0
        x = v / 100.0
        while x >= 10.0:
            x /= 10.0
            d += 10.0
        while x < 1.0:
            x *= 10.0
            d -= 10.0
        # 1 <= x < 10: log10 by 12 square-and-compare steps (0.003 dB resolution)
        f = 0.5
        while f > 0.0002:
            x = x * x
            if x >= 10.0:
                x /= 10.0
                d += 10.0 * f
            f *= 0.5
        return d
