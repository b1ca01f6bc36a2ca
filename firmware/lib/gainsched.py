"""Gain schedule: PID gains linearly interpolated over breakpoints of a scheduling
variable (bit depth or WOB set point; the table names which).

Table (config ``schedule`` object, all integers, written by the host - see
``rigloop.firmware_tools.fwconfig``)::

    variable      "depth" (bit depth below tag, 0.1 mm) or "wob_sp" (0.1 N)
    x             breakpoints, strictly increasing, 1..16 of them
    kp, ki, kd    mantissas (|m| < 2**14), one per breakpoint
    kp_shift, ki_shift, kd_shift   one shift per column (K = m * 2**-shift)
    d_alpha_q14   derivative filter pole per breakpoint, Q14 in 0..16383

Gains are per control step (ki = Ki*dt, kd = Kd/(Tf+dt), d_alpha = Tf/(Tf+dt)).
Outside the table the end values hold.  Interpolation: frac in Q14 from the
segment's precomputed 2**14/span, then m = m0 + ((m1 - m0) * frac) >> 14 (floors).
"""
import array

from fx import interp_frac_q14, seg_inverse
from pid import check_gain

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

MAX_POINTS = const(16)
VAR_DEPTH = const(0)
VAR_WOB_SP = const(1)


class GainSchedule:
    def __init__(self, table):
        """Validate and load ``table`` (dict as above).  Raises ValueError naming
        the key at fault; nothing is half-loaded."""
        var = table.get("variable")
        if var == "depth":
            self.variable = VAR_DEPTH
        elif var == "wob_sp":
            self.variable = VAR_WOB_SP
        else:
            raise ValueError("schedule.variable must be 'depth' or 'wob_sp', got %r" % (var,))
        x = table.get("x")
        if not isinstance(x, list) or not (1 <= len(x) <= MAX_POINTS):
            raise ValueError("schedule.x must be a list of 1..%d breakpoints" % MAX_POINTS)
        n = len(x)
        for k in ("kp", "ki", "kd", "d_alpha_q14"):
            col = table.get(k)
            if not isinstance(col, list) or len(col) != n:
                raise ValueError("schedule.%s must be a list of %d integers (one per breakpoint)" % (k, n))
        shifts = []
        for k in ("kp_shift", "ki_shift", "kd_shift"):
            v = table.get(k)
            if not isinstance(v, int):
                raise ValueError("schedule.%s must be an integer" % k)
            shifts.append(v)
        for i in range(n):
            if not isinstance(x[i], int) or not (0 <= x[i] < (1 << 28)):
                raise ValueError("schedule.x[%d] must be an integer in 0..2**28" % i)
            if i and x[i] <= x[i - 1]:
                raise ValueError("schedule.x must increase strictly (x[%d] <= x[%d])" % (i, i - 1))
            check_gain(table["kp"][i], shifts[0], "schedule.kp[%d]" % i)
            check_gain(table["ki"][i], shifts[1], "schedule.ki[%d]" % i, 8)
            check_gain(table["kd"][i], shifts[2], "schedule.kd[%d]" % i)
            a = table["d_alpha_q14"][i]
            if not isinstance(a, int) or not (0 <= a < 16384):
                raise ValueError("schedule.d_alpha_q14[%d] must be in 0..16383" % i)
        self.n = n
        self.x = array.array("i", x)
        self.kp = array.array("i", table["kp"])
        self.ki = array.array("i", table["ki"])
        self.kd = array.array("i", table["kd"])
        self.da = array.array("i", table["d_alpha_q14"])
        self.kp_s = shifts[0]
        self.ki_s = shifts[1]
        self.kd_s = shifts[2]
        inv_m = array.array("i", [0] * n)
        inv_s = array.array("i", [0] * n)
        for i in range(n - 1):
            m, s = seg_inverse(x[i + 1] - x[i])
            inv_m[i] = m
            inv_s[i] = s
        self.inv_m = inv_m
        self.inv_s = inv_s
        self.seg = 0     # segment of the last lookup (i: between x[i] and x[i+1])
        self.frac = 0    # Q14 position in that segment

    def locate(self, xv):
        """Find the segment and Q14 fraction for scheduling value ``xv``."""
        x = self.x
        n = self.n
        if n == 1 or xv <= x[0]:
            self.seg = 0
            self.frac = 0
            return
        if xv >= x[n - 1]:
            self.seg = n - 2
            self.frac = 16384
            return
        i = self.seg
        if i > n - 2:
            i = 0
        while i > 0 and xv < x[i]:
            i -= 1
        while i < n - 2 and xv >= x[i + 1]:
            i += 1
        self.seg = i
        self.frac = interp_frac_q14(xv, x[i], self.inv_m[i], self.inv_s[i])

    def _col(self, col):
        i = self.seg
        if self.n == 1:
            return col[0]
        a = col[i]
        return a + (((col[i + 1] - a) * self.frac) >> 14)

    def apply(self, xv, pid):
        """Interpolate at ``xv`` and install the gains into ``pid`` (bumpless)."""
        self.locate(xv)
        pid.set_gains(self._col(self.kp), self.kp_s, self._col(self.ki), self.ki_s,
                      self._col(self.kd), self.kd_s, self._col(self.da))
