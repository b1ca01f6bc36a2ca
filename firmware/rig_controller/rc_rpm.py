"""Rotary speed from a once-per-revolution tachometer.

The rig I/O node sends a free-running 16-bit pulse count and the period between the
last two pulses (µs).  Per control step:

* new pulses (count advanced by 1..MAX_PULSES_PER_STEP): the period goes into a
  3-sample median, rpm = 60e6 / median (0.1 rpm: 600000000 // period_us).  The median
  rejects a single doubled period from one missed pulse (robust to missing pulses).
* no new pulse: the time since the last pulse (``age_us``) grows; once it exceeds the
  median period the speed can be at most 60e6/age, so the estimate decays towards 0
  as the string slows or stops; after ``stop_us`` it is 0.
* a count jump > MAX_PULSES_PER_STEP (counter reset, garbage) is ignored and counted.
* a period of PERIOD_INVALID (the sensor's "no valid period" code) is no pulse either:
  the estimate decays and the controller's missing-pulse check (F_TACH_MISSING) runs.
"""
import array

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

MAX_PULSES_PER_STEP = const(50)
PERIOD_INVALID = const(0xFFFFFF)   # the PulsePeriod field's top code: "no valid period" - not a pulse
_AGE_MAX = const(0x1FFFFFFF)


def _med3(a, b, c):
    if a > b:
        a, b = b, a
    if b > c:
        b = c
    return a if a > b else b


class Tacho:
    def __init__(self, stop_us):
        self.stop_us = stop_us
        self.per = array.array("i", [0, 0, 0])
        self.n_per = 0
        self.last_count = 0
        self.primed = False
        self.age_us = _AGE_MAX
        self.drpm = 0        # 0.1 rpm
        self.bad_jumps = 0
        self.pulses = 0      # pulses seen since start (saturating)

    def update(self, count, period_us, dt_us):
        if not self.primed:
            self.last_count = count
            self.primed = True
            return 0
        n = (count - self.last_count) & 0xFFFF
        self.last_count = count
        if n > MAX_PULSES_PER_STEP:
            self.bad_jumps += 1
            n = 0
        if n and 0 < period_us < PERIOD_INVALID:
            p = self.per
            p[2] = p[1]
            p[1] = p[0]
            p[0] = period_us if period_us < _AGE_MAX else _AGE_MAX
            if self.n_per < 3:
                self.n_per += 1
            if self.n_per < 3:
                m = p[0]
            else:
                m = _med3(p[0], p[1], p[2])
            self.drpm = 600000000 // m
            self.age_us = 0
            if self.pulses < _AGE_MAX:
                self.pulses += n
            return self.drpm
        if self.age_us < _AGE_MAX - dt_us:
            self.age_us += dt_us
        if self.age_us >= self.stop_us:
            self.drpm = 0
        elif self.n_per and self.age_us > self.per[0]:
            bound = 600000000 // self.age_us
            if bound < self.drpm:
                self.drpm = bound
        return self.drpm
