"""The MARG complementary orientation filter in floating point: the host reference that
``rigloop orient`` runs, that the firmware's fixed-point filter is tested against, and
the specification of both (thesis 4.2; after Valenti, Dryanovski & Xiao, "Keeping a
good attitude", Sensors 2015).

Quaternion ``q = (w, x, y, z)`` maps sensor-frame vectors to the earth frame:
v_earth = q ⊗ v_sensor ⊗ q*.  Earth frame NED (x north, y east, z down) or ENU.

Per sample, with dt = t[k] - t[k-1]:

1. **Gyro prediction**: q ← normalise(q + ½·dt·q ⊗ (0, ω − b)), b the gyro bias.
2. **Accelerometer correction (tilt)**: v = q ⊗ â ⊗ q*, the measured "up" in the
   earth frame (â = a/|a|; the accelerometer reads specific force, which points up).
   Δq_a rotates v onto the reference up (0, 0, −1) NED / (0, 0, 1) ENU; its vertical
   component is zero, so it never touches the heading.  It is scaled by the gain α
   (LERP from the identity when Δq_a.w > ``lerp_threshold`` = 0.9, SLERP otherwise)
   and applied from the left: q ← Δq_a(α) ⊗ q.
   Adaptive gain: α = ``acc_gain`` · f(e), e = | |a| − g | / g, f = 1 for e ≤ 0.1,
   falling linearly to 0 at e = 0.2 (``adaptive_thresholds``), ``acc_gain`` = 0.001 at
   1 kHz (time constant about 1 s: vibration averages out); without adaptation
   α = ``acc_gain_fixed`` (0.001).
3. **Magnetometer correction (heading only)**: l = q ⊗ m̂ ⊗ q*; Δq_m is the rotation
   *about the vertical* that turns l's horizontal part to magnetic north, scaled by
   ``mag_gain`` (0.01) the same way, q ← Δq_m(β) ⊗ q.  Because it only rotates about
   the vertical, magnetic interference changes azimuth but not inclination or toolface.
0. **Centripetal** (``sensor_radius_m`` r > 0): an accelerometer off the tool axis along
   sensor x reads −ω_z²·r there; it is added back before the tilt step.
4. **Gyro bias** (``bias_estimation``): while |ω − b| < ``still_rate`` and
   e < ``still_acc`` for ``still_s`` seconds, b ← b + ``bias_gain``·(ω − b).

Initialisation (first sample, after a reset, and after a gap): the tilt from the
accelerometer and the heading from the magnetometer, with full gain.

Angles: 3-2-3 Euler of the sensor→NED rotation, R = Rz(azimuth)·Ry(inclination)·Rz(toolface):
the tool axis (sensor +z) is (sin i cos A, sin i sin A, cos i) in NED, so inclination 0
is vertical down and azimuth runs from north towards east.  Within 0.05° of vertical
the azimuth is 0 and the whole rotation is in the toolface.  ENU results are converted
to NED for the angles.

Status codes per sample (0 ok; the thesis's codes where they exist):
-200 negative time step (sample skipped, output held), -201 time step above
``big_dt`` (filter re-initialised at this sample), -202 repeated timestamp (skipped),
-300 accelerometer missing/saturated/zero (tilt correction skipped), -301 magnetometer
missing/zero, -302 magnetometer magnitude far from the reference field (heading
correction skipped), -303 gyro missing (prediction skipped).  The output is never NaN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

G = 9.80665

OK = 0
NEG_DT = -200
BIG_DT = -201
REPEATED_T = -202
ACC_BAD = -300
MAG_BAD = -301
MAG_FAR = -302
GYRO_BAD = -303
CODES = {OK: "ok", NEG_DT: "negative time step", BIG_DT: "time step above big_dt (re-initialised)",
         REPEATED_T: "repeated timestamp", ACC_BAD: "accelerometer missing, saturated or zero",
         MAG_BAD: "magnetometer missing or zero", MAG_FAR: "magnetometer far from the reference field",
         GYRO_BAD: "gyro missing"}


@dataclass
class MargSettings:
    frame: str = "ned"                  # ned | enu
    acc_gain: float = 0.001             # alpha when adaptive (scaled by f(e)); the thesis gain
    acc_gain_fixed: float = 0.001       # alpha when not adaptive
    mag_gain: float = 0.01              # beta
    adaptive: bool = True
    adaptive_thresholds: tuple = (0.1, 0.2)
    lerp_threshold: float = 0.9
    use_mag: bool = True
    big_dt: float = 0.01                # s
    bias_estimation: bool = True
    still_rate: float = 0.05            # rad/s (above typical MEMS biases, < 1 deg/s)
    still_acc: float = 0.02             # relative |a| error
    still_s: float = 0.5
    bias_gain: float = 0.001
    mag_ref_ut: float = 0.0             # reference |B|; 0: taken from the first valid sample
    mag_tol: float = 0.25               # relative tolerance on |B| before -302
    acc_range: float = math.inf         # |component| at or above this counts as saturated (m/s2)
    sensor_radius_m: float = 0.0        # accelerometer off the tool axis along sensor x: the
                                        # centripetal -w_z**2 r it reads there is added back

    def check(self) -> None:
        if self.frame not in ("ned", "enu"):
            raise ValueError(f"frame {self.frame!r}: choose ned or enu")
        for k in ("acc_gain", "acc_gain_fixed", "mag_gain", "bias_gain"):
            v = getattr(self, k)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{k} = {v}: must be within 0..1")
        t1, t2 = self.adaptive_thresholds
        if not 0 <= t1 < t2:
            raise ValueError(f"adaptive_thresholds {self.adaptive_thresholds}: need 0 <= t1 < t2")
        if not 0 < self.lerp_threshold < 1:
            raise ValueError("lerp_threshold must be within (0, 1)")
        if not self.big_dt > 0:
            raise ValueError("big_dt must be > 0")
        if not 0 <= self.sensor_radius_m < 1:
            raise ValueError("sensor_radius_m must be within 0..1 m")


# ------------------------------------------------------------------ quaternions
def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def qnorm(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if n <= 0.0 or not math.isfinite(n):
        return (1.0, 0.0, 0.0, 0.0)
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def rotate(q, v):
    """q ⊗ (0, v) ⊗ q*: a sensor-frame vector in the earth frame."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 q_vec × v; v' = v + w t + q_vec × t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def scale(dq, gain, thr):
    """The fraction ``gain`` of the rotation dq: LERP from the identity when dq.w > thr,
    SLERP otherwise (dq.w >= 0 by construction)."""
    if dq[0] > thr:
        q = (1.0 - gain + gain * dq[0], gain * dq[1], gain * dq[2], gain * dq[3])
        return qnorm(q)
    om = math.acos(max(-1.0, min(1.0, dq[0])))
    so = math.sin(om)
    if so < 1e-12:
        return (1.0, 0.0, 0.0, 0.0)
    a = math.sin((1.0 - gain) * om) / so
    b = math.sin(gain * om) / so
    return qnorm((a + b * dq[0], b * dq[1], b * dq[2], b * dq[3]))


def tilt_delta(v, ned):
    """Rotation (quaternion, w >= 0, no vertical part) taking the unit vector v onto the
    reference up: (0, 0, -1) in NED, (0, 0, 1) in ENU."""
    gx, gy, gz = (-v[0], -v[1], -v[2]) if ned else v
    # rotation taking g onto (0, 0, 1): axis g x z = (gy, -gx, 0)
    c = 1.0 + gz
    if c < 1e-9:                          # upside down: any horizontal axis
        return (0.0, 1.0, 0.0, 0.0)
    s = math.sqrt(2.0 * c)
    # (-v -> -z is the same rotation as v -> z' with g = -v: the formula holds for both frames)
    return (0.5 * s, gy / s, -gx / s, 0.0)


def heading_delta(mag_earth, ned):
    """Rotation about the vertical turning the horizontal part of mag_earth (the
    magnetometer vector rotated into the earth frame) to magnetic north
    (NED: +x; ENU: +y).  Identity when it is vertical."""
    if ned:
        hx, hy = mag_earth[0], mag_earth[1]                 # north, east
    else:
        hx, hy = mag_earth[1], mag_earth[0]                 # north, east from ENU (x east, y north)
    g = hx * hx + hy * hy
    if g < 1e-18:
        return (1.0, 0.0, 0.0, 0.0)
    c = hx / math.sqrt(g)                   # cos of the heading error psi (east of north)
    w = math.sqrt(max(0.0, (1.0 + c) / 2.0))
    s = math.sqrt(max(0.0, (1.0 - c) / 2.0))
    s = s if hy >= 0 else -s
    # NED: rotate by -psi about +z (down). ENU: z is up, the same turn is +psi about +z
    return (w, 0.0, 0.0, -s) if ned else (w, 0.0, 0.0, s)


ENU_TO_NED = (0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0)   # v_ned = q ⊗ v_enu ⊗ q*


def euler_323(q, ned: bool = True) -> tuple[float, float, float]:
    """(inclination, azimuth, toolface) in degrees of a sensor->earth quaternion."""
    if not ned:
        q = qmul(ENU_TO_NED, q)
    w, x, y, z = q
    r02 = 2.0 * (x * z + w * y)
    r12 = 2.0 * (y * z - w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    inc = math.degrees(math.acos(max(-1.0, min(1.0, r22))))
    if inc < 0.05 or inc > 179.95:
        r00 = 1.0 - 2.0 * (y * y + z * z)
        r10 = 2.0 * (x * y + w * z)
        az = 0.0
        tf = math.degrees(math.atan2(r10, r00))
    else:
        az = math.degrees(math.atan2(r12, r02))
        tf = math.degrees(math.atan2(r21, -r20))
    return inc, az % 360.0, tf % 360.0


# ------------------------------------------------------------------ the filter
class MargFilter:
    """The reference filter, one sample at a time (slow; ``run`` uses the C kernel)."""

    def __init__(self, s: MargSettings | None = None):
        self.s = s or MargSettings()
        self.s.check()
        self.ned = self.s.frame == "ned"
        self.reset()

    def reset(self) -> None:
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.init = False
        self.bias = [0.0, 0.0, 0.0]
        self.still = 0.0
        self.t_last: float | None = None  # s, time of the last sample taken
        self.mag_ref = self.s.mag_ref_ut

    def _acc_ok(self, a) -> float:
        if not all(math.isfinite(x) for x in a) or any(abs(x) >= self.s.acc_range for x in a):
            return 0.0
        return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])

    def _mag_ok(self, m) -> float:
        if not all(math.isfinite(x) for x in m):
            return 0.0
        return math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2])

    def _initialise(self, a, na, m, nm) -> None:
        v = (a[0] / na, a[1] / na, a[2] / na)
        q = tilt_delta(v, self.ned)           # rotation from the sensor's up to the reference up
        if nm > 0 and self.s.use_mag:
            q = qmul(heading_delta(rotate(q, (m[0] / nm, m[1] / nm, m[2] / nm)), self.ned), q)
        self.q = qnorm(q)
        self.init = True

    def step(self, t: float, w, a, m) -> int:
        """One sample: time (s), gyro (rad/s), acc (m/s2), mag (any unit).  Returns the
        status code; the attitude is in ``q``.

        Order (the C kernel, marg_kernel.c, follows it): centripetal compensation, the
        time step (``_time_step``), (re-)initialisation from gravity and the field, the
        gyro prediction (``_predict``), the accelerometer tilt correction with the
        still-time bias estimate (``_correct_tilt``), the magnetometer heading correction
        (``_correct_heading``)."""
        s = self.s
        if s.sensor_radius_m and all(math.isfinite(x) for x in w):
            a = (a[0] + w[2] * w[2] * s.sensor_radius_m, a[1], a[2])
        na = self._acc_ok(a)
        nm = self._mag_ok(m) if s.use_mag else 0.0
        code, dt = self._time_step(t)
        if code in (NEG_DT, REPEATED_T):
            return code
        if nm > 0 and self.mag_ref <= 0:
            self.mag_ref = nm
        if not self.init:
            if na <= 0:
                return ACC_BAD if code == OK else code
            self._initialise(a, na, m, nm if (nm > 0 and abs(nm - self.mag_ref) <= s.mag_tol * self.mag_ref) else 0.0)
            return code
        q, wb = self._predict(self.q, w, dt)
        if wb is None:
            code = GYRO_BAD
        if na > 0:
            q = self._correct_tilt(q, a, na, w, wb, dt)
        elif code == OK:
            code = ACC_BAD
        if s.use_mag:
            if nm <= 0:
                code = MAG_BAD if code == OK else code
            elif abs(nm - self.mag_ref) > s.mag_tol * self.mag_ref:
                code = MAG_FAR if code == OK else code
            else:
                q = self._correct_heading(q, m, nm)
        self.q = q
        return code

    def _time_step(self, t: float) -> tuple:
        """(code, dt s): NEG_DT / REPEATED_T (the sample is skipped, time not taken),
        BIG_DT (re-initialise), else OK; dt is None for the first sample."""
        dt: float | None = None
        code = OK
        if self.t_last is not None:
            dt = t - self.t_last
            if not math.isfinite(dt) or dt < 0:
                return NEG_DT, dt
            if dt == 0:
                return REPEATED_T, dt
            if dt > self.s.big_dt:
                self.init = False
                code = BIG_DT
        self.t_last = t
        return code, dt

    def _predict(self, q, w, dt: float) -> tuple:
        """Integrate the bias-corrected gyro over dt: (q, (wx, wy, wz) rad/s); q unchanged
        and None when a gyro channel is not finite."""
        if not all(math.isfinite(x) for x in w):
            return q, None
        wx, wy, wz = w[0] - self.bias[0], w[1] - self.bias[1], w[2] - self.bias[2]
        dq = qmul(q, (0.0, wx, wy, wz))
        q = qnorm((q[0] + 0.5 * dt * dq[0], q[1] + 0.5 * dt * dq[1], q[2] + 0.5 * dt * dq[2],
                   q[3] + 0.5 * dt * dq[3]))
        return q, (wx, wy, wz)

    def _correct_tilt(self, q, a, na: float, w, wb, dt: float):
        """Pull q's up towards the measured gravity (adaptive gain from |a| vs G) and, with
        a valid gyro ``wb``, estimate the gyro bias while the tool is still."""
        s = self.s
        e = abs(na - G) / G
        if s.adaptive:
            t1, t2 = s.adaptive_thresholds
            f = 1.0 if e <= t1 else (0.0 if e >= t2 else (t2 - e) / (t2 - t1))
            alpha = s.acc_gain * f
        else:
            alpha = s.acc_gain_fixed
        if alpha > 0:
            v = rotate(q, (a[0] / na, a[1] / na, a[2] / na))
            q = qnorm(qmul(scale(tilt_delta(v, self.ned), alpha, s.lerp_threshold), q))
        if s.bias_estimation and wb is not None:
            wx, wy, wz = wb
            rate = math.sqrt(wx * wx + wy * wy + wz * wz)
            if rate < s.still_rate and e < s.still_acc:
                self.still += dt
                if self.still >= s.still_s:
                    for i in range(3):
                        self.bias[i] += s.bias_gain * (w[i] - self.bias[i])
            else:
                self.still = 0.0
        return q

    def _correct_heading(self, q, m, nm: float):
        """Turn q about the vertical towards the measured field's heading (gain mag_gain)."""
        field = rotate(q, (m[0] / nm, m[1] / nm, m[2] / nm))
        return qnorm(qmul(scale(heading_delta(field, self.ned), self.s.mag_gain, self.s.lerp_threshold), q))


def run_reference(t, gyro, acc, mag, s: MargSettings | None = None):
    """The per-sample reference over whole arrays: (q (n, 4), status (n,))."""
    return run_filter(MargFilter(s), t, gyro, acc, mag)


def run_filter(f: MargFilter, t, gyro, acc, mag):
    """``f`` over whole arrays (mag may be None): (q (n, 4), status (n,)); the gyro
    bias estimate is left in ``f.bias``."""
    n = len(t)
    q = np.empty((n, 4))
    st = np.zeros(n, dtype=np.int32)
    for k in range(n):
        st[k] = f.step(float(t[k]), gyro[k], acc[k], mag[k] if mag is not None else (math.nan,) * 3)
        q[k] = f.q
    return q, st
