"""Fixed-point PID with derivative on measurement, bumpless gain changes,
conditional integration + clamp (anti-windup), output saturation and tracking.

Units are the caller's: error/measurement in "input LSB", output in "output LSB"
(for the WOB loop: 0.1 N in, µm/s out).  Gains are per control step and scaled:

* ``kp``  = (m, s): output LSB per input LSB,             P = mulsh(e, kp_m, kp_s)
* ``ki``  = (m, s): Ki*dt, output LSB per input LSB*step,  I(Q8) += mulsh(e, ki_m, ki_s - 8)
* ``kd``  = (m, s): Kd/(Tf+dt), output LSB per input LSB,  backward-Euler filtered
* ``d_alpha_q14`` = Tf/(Tf+dt) in Q14 (0..16383)           D = a*D - kd*(y - y_prev)

The integrator is held in Q8 of output LSB (``i_q8``) so slow integration is not lost
to rounding; since it accumulates ki*e (not ki times the sum of e), changing ki does
not move the output.  Changing kp moves P by (kp_new - kp_old)*e; :meth:`set_gains`
puts the opposite amount into the integrator so a gain change is bumpless too.

Ranges (checked at configuration, see ``check_gain``): |e|, |y| <= 2**28,
output limits within +-2**21 (so i_q8 < 2**29).  Every intermediate < 2**30.
"""
from fx import mulsh, sat, LIM

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

OUT_MAX = const(0x1FFFFF)  # 2**21 - 1: largest |output| so that i_q8 stays < 2**29
SIG_MAX = const(0xFFFFFFF)  # 2**28 - 1: error/measurement clamp


def check_gain(m, s, what, min_shift=0):
    """Raise ValueError unless (m, s) is a valid scaled gain (boot-time only).
    The integral gain needs ``min_shift=8`` (its increment is taken in Q8)."""
    if not (-16384 < m < 16384) or not (min_shift <= s <= 44):
        raise ValueError("%s gain (%d, %d): mantissa must be within +-16383 and shift %d..44"
                         % (what, m, s, min_shift))


class PID:
    def __init__(self, out_min, out_max):
        self.set_limits(out_min, out_max)
        self.kp_m = 0
        self.kp_s = 0
        self.ki_m = 0
        self.ki_s = 8
        self.kd_m = 0
        self.kd_s = 0
        self.d_alpha_q14 = 0
        self.i_q8 = 0
        self.d = 0          # filtered derivative term, output LSB
        self.p = 0          # last proportional term
        self.e = 0          # last error
        self.y_prev = 0
        self.primed = False  # y_prev valid
        self.u = 0          # last unsaturated-by-caller output (after own saturation)
        self.sat_hi = False
        self.sat_lo = False

    def set_limits(self, out_min, out_max):
        if out_min > out_max or out_max > OUT_MAX or out_min < -OUT_MAX:
            raise ValueError("PID output limits must satisfy -2**21 < min <= max < 2**21")
        self.out_min = out_min
        self.out_max = out_max

    def set_gains(self, kp_m, kp_s, ki_m, ki_s, kd_m, kd_s, d_alpha_q14):
        """Install new gains (allocation-free, callable every step).  Bumpless: the
        integrator absorbs the change of the P term at the current error."""
        e = self.e
        p_old = mulsh(e, self.kp_m, self.kp_s)
        p_new = mulsh(e, kp_m, kp_s)
        self.kp_m = kp_m
        self.kp_s = kp_s
        self.ki_m = ki_m
        self.ki_s = ki_s
        self.kd_m = kd_m
        self.kd_s = kd_s
        self.d_alpha_q14 = d_alpha_q14
        if p_old != p_new:
            bump = sat(p_old - p_new, -OUT_MAX, OUT_MAX)
            self.i_q8 = sat(self.i_q8 + (bump << 8), self.out_min << 8, self.out_max << 8)

    def reset(self, y, u):
        """Re-initialise so that the next output continues from ``u`` with measurement ``y``."""
        self.y_prev = sat(y, -SIG_MAX, SIG_MAX)
        self.primed = True
        self.d = 0
        self.p = 0
        self.e = 0
        self.u = sat(u, self.out_min, self.out_max)
        self.i_q8 = self.u << 8

    def step(self, sp, y, integrate):
        """One control step; returns the saturated output (output LSB).

        ``integrate`` False freezes the integrator (e.g. while another loop drives the
        actuator and :meth:`track` sets it instead).
        """
        y = sat(y, -SIG_MAX, SIG_MAX)
        e = sat(sp - y, -SIG_MAX, SIG_MAX)
        self.e = e
        if not self.primed:
            self.y_prev = y
            self.primed = True
        dy = sat(y - self.y_prev, -SIG_MAX, SIG_MAX)
        self.y_prev = y
        # derivative on measurement, first-order filtered
        d = mulsh(self.d, self.d_alpha_q14, 14) - mulsh(dy, self.kd_m, self.kd_s)
        span = self.out_max - self.out_min
        d = sat(d, -span, span)
        self.d = d
        p = mulsh(e, self.kp_m, self.kp_s)
        p = sat(p, -LIM >> 1, LIM >> 1)
        self.p = p
        # conditional integration: not further into a saturated side
        if integrate and not ((self.sat_hi and e > 0) or (self.sat_lo and e < 0)):
            inc = mulsh(e, self.ki_m, self.ki_s - 8)  # Q8 increment; ki_s >= 8 (check_gain min_shift=8)
            self.i_q8 = sat(self.i_q8 + sat(inc, -OUT_MAX << 7, OUT_MAX << 7),
                            self.out_min << 8, self.out_max << 8)
        u = p + (self.i_q8 >> 8) + d
        self.sat_hi = u >= self.out_max
        self.sat_lo = u <= self.out_min
        u = sat(u, self.out_min, self.out_max)
        self.u = u
        return u

    def track(self, u_applied):
        """External reset feedback for a loop that does not drive the actuator
        (min-select override, manual mode): the integrator follows the command
        actually applied, so this loop proposes ``applied + P + D``.  It takes over
        exactly when its own P + D turns more restrictive than the driving loop's,
        i.e. when its error crosses zero - with no jump, because P is then ~0."""
        u_applied = sat(u_applied, self.out_min, self.out_max)
        self.i_q8 = u_applied << 8
        self.sat_hi = u_applied >= self.out_max
        self.sat_lo = u_applied <= self.out_min
        self.u = u_applied

    def note_limited(self, u_applied):
        """Tell the selected loop the applied command after slew/saturation downstream,
        so conditional integration stops winding when the actuator is limited."""
        if u_applied < self.u:
            self.sat_hi = True
        elif u_applied > self.u:
            self.sat_lo = True
