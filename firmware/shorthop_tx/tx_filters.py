"""Conditioning of the near-bit sensor channels (thesis 3.2.1 steps 3-4): a 5-point
running median, a 3rd-order Butterworth low-pass at 300 Hz (first-order section then a
biquad, direct form I, coefficients from the generated ``tx_coeffs``) and decimation
by 2 (2 kHz -> 1 kHz; the low-pass is the anti-alias filter), for all 13 channels of
``tx_sensors`` per sample.

Integer formats
---------------
* input: ADC counts, ints in [-32768, 32767] (``tx_sensors``); a sample on a rail is
  counted as saturated (before the median, which removes isolated rail spikes).
* median output ``u``: counts, exact (the median of the last 5 raw samples).
* filter states: counts (Q0), ints; |v| <= 32768 and |w| <= 1.26 * 32768 by the
  l1 norms of the sections (``rigloop.firmware_tools.filter_design``), so they never need saturation.
* accumulators: coefficients Q13 times counts, worst case 5.8e8 < 2**30 (no big ints).
* rounding: each section rounds half up once: ``(acc + 2**12) >> 13``.
* window samples: the biquad output saturated explicitly to [-32767, 32767]
  (symmetric, so x*x < 2**30 downstream), stored as ``array('h')``.

Error against ``scipy.signal.sosfilt`` with the same coefficients: at most
``tx_coeffs.ERR_BOUND_MILLI`` / 1000 = 2.1 counts (rounding noise through the rest of
the cascade), about 0.44 counts rms; the tests assert it.

Allocation: ``Conditioner.step`` allocates nothing (arrays allocated in ``__init__``).

Start-up: the first sample primes every state (median ring, filter states) with its
own value, so a constant input gives a constant output from the first sample (no
start transient to discard).
"""
from array import array

import tx_coeffs as K
from tx_sensors import N_CH

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

OUT_MAX = const(32767)      # window samples saturate to [-OUT_MAX, OUT_MAX]
# module globals (const() needs a literal); the hot loop copies them into locals
_B1 = K.B1
_A11 = K.A11
_B2 = K.B2
_A21 = K.A21
_A22 = K.A22
_QC = K.QC
_RND = K.ROUND


def median5(a, b, c, d, e):
    """Exact median of five ints with 7 comparisons (Devillard's opt_med5; the
    min and max of the first four are dropped instead of swapped)."""
    if a > b:
        a, b = b, a
    if d > e:
        d, e = e, d
    if a > d:
        d = a            # d = max(a, d): min of the four is not the median
    if b > e:
        b = e            # b = min(b, e): max of the four is not the median
    if b > c:
        b, c = c, b
    if c > d:
        c = d
    if b > c:
        c = b
    return c


class Median5:
    """Running 5-point median of one channel (the Conditioner inlines the same code).
    Output at sample n: median of x[n-4..n]; primed with the first sample."""

    def __init__(self):
        self.ring = array("i", [0] * 5)
        self.p = 0
        self.primed = False

    def step(self, x):
        r = self.ring
        if not self.primed:
            for i in range(5):
                r[i] = x
            self.primed = True
        r[self.p] = x
        p = self.p + 1
        self.p = 0 if p == 5 else p
        return median5(r[0], r[1], r[2], r[3], r[4])


class Cascade:
    """The low-pass of one channel: first-order section then biquad, direct form I,
    Q13 coefficients, one round-half-up per section, states in counts.  Output is the
    unsaturated biquad output (|w| <= 1.26 * 32768 for |x| <= 32768)."""

    def __init__(self):
        # u[n-1], v[n-1], v[n-2], w[n-1], w[n-2]
        self.st = array("i", [0] * 5)
        self.primed = False

    def step(self, u):
        st = self.st
        if not self.primed:
            for i in range(5):
                st[i] = u
            self.primed = True
        u1 = st[0]
        v1 = st[1]
        v2 = st[2]
        v = (_B1 * (u + u1) - _A11 * v1 + _RND) >> _QC
        w1 = st[3]
        w = (_B2 * (v + v1 + v1 + v2) - _A21 * w1 - _A22 * st[4] + _RND) >> _QC
        st[0] = u
        st[2] = v1
        st[1] = v
        st[4] = w1
        st[3] = w
        return w


class Decimator:
    """Keep one sample in ``factor``: ``step()`` is True on samples factor-1,
    2*factor-1, ... (the last of each group), counting from 0."""

    def __init__(self, factor=K.DECIM):
        self.factor = factor
        self.ph = 0

    def step(self):
        ph = self.ph + 1
        if ph == self.factor:
            self.ph = 0
            return True
        self.ph = ph
        return False


class Conditioner:
    """Median-5 -> low-pass -> decimate-by-2 for all 13 channels, per raw sample.

    Parameters
    ----------
    window_n : int
        Decimated samples per window (power of two, 256..2048).
    channels : sequence of int
        Channels (``tx_sensors`` indices) whose conditioned samples are stored in the
        window buffer, in this order: channel ``channels[k]`` occupies
        ``win[k*window_n:(k+1)*window_n]``.

    Attributes
    ----------
    win : array('h')  conditioned decimated samples of the current window, counts.
    last : array('h') the latest decimated sample of every channel (13), counts.
    woff : array('h') per channel: offset of its window in ``win`` or -1.
    win_satmask, win_satcount : channels that hit a rail / rail samples (all 13
        channels, raw, before the median) in the window that just completed.
    windows : completed windows so far.
    """

    def __init__(self, window_n=512, channels=(0, 1, 2, 5, 9, 10)):
        if window_n < 256 or window_n > 2048 or window_n & (window_n - 1):
            raise ValueError("window_n must be a power of two in 256..2048")
        self.n = window_n
        self.channels = tuple(channels)
        self.win = array("h", [0] * (window_n * len(self.channels)))
        self.woff = array("h", [-1] * N_CH)
        for k, c in enumerate(self.channels):
            if c < 0 or c >= N_CH or self.woff[c] >= 0:
                raise ValueError("window channels must be distinct tx_sensors channel indices")
            self.woff[c] = k * window_n
        self.last = array("h", [0] * N_CH)
        self.ring = array("h", [0] * (5 * N_CH))
        self.st = array("i", [0] * (5 * N_CH))
        self.mp = 0             # median ring position (common to all channels)
        self.ph = 0             # decimation phase
        self.pos = 0            # next sample index in the window
        self.primed = False
        self.satmask = 0
        self.satcount = 0
        self.win_satmask = 0
        self.win_satcount = 0
        self.windows = 0

    def _prime(self, raw):
        ring = self.ring
        st = self.st
        for c in range(N_CH):
            x = raw[c]
            for i in range(5):
                ring[5 * c + i] = x
                st[5 * c + i] = x
        self.primed = True

    def step(self, raw):
        """Condition one raw sample of all channels (``raw[0..12]``, counts).  Returns
        True when this sample completed a window (``win`` then holds it until the
        next decimated sample).  Allocation-free."""
        if not self.primed:
            self._prime(raw)
        ring = self.ring
        st = self.st
        last = self.last
        win = self.win
        woff = self.woff
        p = self.mp
        ph = self.ph + 1
        keep = ph == K.DECIM
        self.ph = 0 if keep else ph
        pos = self.pos
        b1 = _B1
        a11 = _A11
        b2 = _B2
        a21 = _A21
        a22 = _A22
        qc = _QC
        rnd = _RND
        sm = 0
        k = 0
        for c in range(N_CH):
            x = raw[c]
            if not -32768 < x < 32767:
                sm |= 1 << c
                self.satcount += 1
            ring[k + p] = x
            # median of 5 (see median5), inlined
            a = ring[k]
            b = ring[k + 1]
            cc = ring[k + 2]
            d = ring[k + 3]
            e = ring[k + 4]
            if a > b:
                a, b = b, a
            if d > e:
                d, e = e, d
            if a > d:
                d = a
            if b > e:
                b = e
            if b > cc:
                b, cc = cc, b
            if cc > d:
                cc = d
            if b > cc:
                cc = b
            # low-pass: states u1, v1, v2, w1, w2 at st[k..k+4]
            v1 = st[k + 1]
            v = (b1 * (cc + st[k]) - a11 * v1 + rnd) >> qc
            w1 = st[k + 3]
            w = (b2 * (v + v1 + v1 + st[k + 2]) - a21 * w1 - a22 * st[k + 4] + rnd) >> qc
            st[k] = cc
            st[k + 2] = v1
            st[k + 1] = v
            st[k + 4] = w1
            st[k + 3] = w
            if keep:
                if w > OUT_MAX:
                    w = OUT_MAX
                elif w < -OUT_MAX:
                    w = -OUT_MAX
                last[c] = w
                o = woff[c]
                if o >= 0:
                    win[o + pos] = w
            k += 5
        if sm:
            self.satmask |= sm
        p += 1
        self.mp = 0 if p == 5 else p
        if keep:
            pos += 1
            if pos == self.n:
                self.pos = 0
                self.win_satmask = self.satmask
                self.win_satcount = self.satcount
                self.satmask = 0
                self.satcount = 0
                self.windows += 1
                return True
            self.pos = pos
        return False
