"""Excitation signals for system identification, integer-only and allocation-free
per sample: a step, a PRBS from a 15-bit LFSR and an exponential chirp with cosine
fades.  Outputs are in Q14 of the amplitude (-16384..16384); multiply by the
amplitude with ``fx.mulsh(a, out, 14)``.

Chirp: the frequency sweeps exponentially from f1/100 to f1 over the run, with
``f_{k+1} = f_k + f_k * c`` and ``c = ln(100) / n``, phase in Q24 and frequency in
Q28 cycles per sample (c as a 14-bit mantissa and a shift); sine from a 65-entry quarter-wave table (Q14, values generated on
the host, so both interpreters use identical integers) with linear interpolation.
Fades: the first and last 10 % of the run are tapered by a raised cosine.
"""
from fx import mulsh

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

STEP = const(0)
PRBS = const(1)
CHIRP = const(2)
LN100_Q24 = const(77261930)     # ln(100) * 2**24
ONE_Q24 = const(16777216)

# sin(pi/2 * i/64) * 16384, i = 0..64
_QSIN = (0, 402, 804, 1205, 1606, 2006, 2404, 2801, 3196, 3590, 3981, 4370, 4756, 5139, 5520, 5897, 6270,
         6639, 7005, 7366, 7723, 8076, 8423, 8765, 9102, 9434, 9760, 10080, 10394, 10702, 11003, 11297, 11585,
         11866, 12140, 12406, 12665, 12916, 13160, 13395, 13623, 13842, 14053, 14256, 14449, 14635, 14811,
         14978, 15137, 15286, 15426, 15557, 15679, 15791, 15893, 15986, 16069, 16143, 16207, 16261, 16305,
         16340, 16364, 16379, 16384)


def sin_q14(phase_q24):
    """sin(2*pi*phase) in Q14 for a phase in Q24 cycles (any value; wraps)."""
    p = phase_q24 & 0xFFFFFF
    quad = p >> 22               # quarter of the cycle
    r = p & 0x3FFFFF             # position inside the quarter, 22 bits
    if quad & 1:
        r = 0x400000 - r
    i = r >> 16                  # table index 0..64
    f = r & 0xFFFF
    if i >= 64:
        v = 16384
    else:
        a = _QSIN[i]
        v = a + (((_QSIN[i + 1] - a) * f) >> 16)
    return -v if quad >= 2 else v


class SigGen:
    """One identification signal; configure with :meth:`start`, then call
    :meth:`next` once per control step."""

    def __init__(self):
        self.kind = STEP
        self.n = 0
        self.k = 0
        self.param = 0
        self.lfsr = 0x5A5A
        self.bit = 1
        self.f_q28 = 0
        self.c_m = 0
        self.c_shift = 24
        self.phase = 0
        self.fade = 1
        self.fade_q = 0x800000

    def start(self, kind, n_steps, param, dt_us):
        """``param``: STEP - steps of zero before the step; PRBS - steps per bit;
        CHIRP - end frequency f1 in 0.1 Hz.  Raises ValueError on bad settings
        (called from a command, not from the control step)."""
        if kind != STEP and kind != PRBS and kind != CHIRP:
            raise ValueError("signal")
        if n_steps < 10:
            raise ValueError("duration")
        self.kind = kind
        self.n = n_steps
        self.k = 0
        self.param = param
        self.lfsr = 0x5A5A
        self.bit = 1
        self.phase = 0
        self.fade = n_steps // 10 if n_steps >= 20 else 1
        self.fade_q = 0x800000 // self.fade      # fade phase step: keeps k * step < 2**30
        if kind == PRBS and param < 1:
            raise ValueError("param")
        if kind == CHIRP:
            if param < 1:
                raise ValueError("param")
            # f1 [cycles/step, Q24] = param * 0.1 Hz * dt; f0 = f1 / 100
            # 0.1 Hz * µs = 1e-7 cycles; Q24: * 2**24 / 1e7 = * 1.6777216 (27488 / 2**14)
            f1 = mulsh(param * dt_us, 27488, 14)
            if f1 >= ONE_Q24 // 2:
                raise ValueError("param")                 # above Nyquist
            # frequency kept in Q28 so the per-step growth f*c (floored) stays accurate
            # at the low start frequency: f0 = f1/100; max 0.5 * 2**28 < 2**29
            self.f_q28 = (f1 << 4) // 100 if f1 >= 7 else 1
            # growth per step c = ln(100) / n as mantissa * 2**-c_shift, mantissa < 2**14
            # (fx.mulsh takes |m| < 2**15: keeps every partial product a small int)
            m = LN100_Q24 // n_steps
            sh = 24
            while m >= 16384:
                m >>= 1
                sh -= 1
            self.c_m = m
            self.c_shift = sh
            # the per-step growth f*c is floored: below ~16 units it would not sweep at
            # all (a long or slow chirp) - refuse rather than run a wrong signal
            if mulsh(self.f_q28, m, sh) < 16:
                raise ValueError("chirp too slow")

    def next(self):
        """The next sample, Q14 of the amplitude; 0 once the run is over."""
        k = self.k
        if k >= self.n:
            return 0
        self.k = k + 1
        if self.kind == STEP:
            return 16384 if k >= self.param else 0
        if self.kind == PRBS:
            if k % self.param == 0:
                b = ((self.lfsr >> 14) ^ (self.lfsr >> 13)) & 1
                self.lfsr = ((self.lfsr << 1) | b) & 0x7FFF
                self.bit = 1 if b else -1
            return 16384 if self.bit > 0 else -16384
        # chirp
        v = sin_q14(self.phase)
        self.phase = (self.phase + (self.f_q28 >> 4)) & 0xFFFFFF
        self.f_q28 += mulsh(self.f_q28, self.c_m, self.c_shift)
        fd = self.fade
        if k < fd:
            v = mulsh(v, 8192 - (sin_q14(0x400000 + k * self.fade_q) >> 1), 14)
        elif k >= self.n - fd:
            v = mulsh(v, 8192 - (sin_q14(0x400000 + (self.n - 1 - k) * self.fade_q) >> 1), 14)
        return v
