"""Near-bit orientation: the MARG complementary filter of ``rigloop.downhole.marg`` (the
specification) in integer fixed point for the transmitter sub.

Same algorithm, same signs and frames (NED only): sensor->earth quaternion q,
gyro prediction q <- q + 1/2 dt q (x) (0, w - b), tilt correction from the
accelerometer (adaptive gain, LERP above dq.w 0.9, SLERP below), heading-only
magnetometer correction, gyro-bias estimation while still, the host's status codes
and 3-2-3 Euler angles.  Inputs are raw ``tx_sensors`` counts; nothing here uses a
float, and every intermediate stays inside +-2**30 (MicroPython small ints).

Use (the tx application)::

    o = Orient({"nsum": 8})        # one filter update per 8 samples of 2 kHz
    o.add(raw13)                   # every 2 kHz sample; True when it updated
    o.angles()                     # when needed: inc_cd, az_cd, tf_cd (0.01 deg)

or, one update with your own block and time step::

    o.v[...] = sums of the counts over nsum samples (V_* indices), o.v[V_FLAGS] = FL_*
    code = o.update(o.v, dt_us)    # status code, also in o.status

**Rate.**  ``nsum`` (1, 2, 4, 8 or 16) samples are summed per update: gyro counts
(their sum is the integral of the rate over the block, so the rotation of a block
is integrated in one step), accelerometer and magnetometer counts (the direction
of the block mean).  The per-sample gains of the host (``acc_gain`` etc., given here
in ppm per sample) become per-update gains 1 - (1 - g)**nsum, so the time
constants stay those of the host at 2 kHz.  ``rot_comp`` (default on) replaces the
half-angle h = |w| dt / 2 of a block by tan(h) (third order: h (1 + h**2/3)), so
that the normalised first-order step turns by exactly |w| dt: without it a block
of 4 ms at 150 rpm would lose 2e-5 rad per step (a toolface lag of ~0.1 deg; the
host at 2 kHz loses 64 times less).  ``lag_comp`` (default on): the block means of
acc and mag belong to the middle of the block, (nsum - 1) / 2 samples before its
end; they are turned on by the gyro's rotation over that time (conj of
(1 - |hl|**2/2, hl), Q14), without which the toolface lags by 1.6 deg at 150 rpm.
With nsum 1 and rot_comp off the update is the host's step one to one.

**Q formats** (Qn = value * 2**n):

* q (``qw qx qy qz``): Q28, unit norm.  Products with q use q14 = round(q / 2**14)
  (Q14) times a value with at most 14 significant bits (block-normalised), i.e.
  relative precision 2**-14 of the *increment*, absolute Q28 on q.
* unit vectors (acc, mag, their earth-frame images): Q14, by block normalisation
  (shift the vector until its largest component is in [2**13, 2**14), integer
  ``isqrt`` of the sum of squares (< 3 * 2**28), one rounded division per component).
* gyro rate: Q8 mean counts per axis (sum << (8 - log2 nsum)); bias ``bias``:
  Q16 mean counts, clamped to +-8191 counts.  Half-angle h: Q28 rad, from
  ``fx.mulsh`` with the count scale 2000 deg/s / 32768 (x, y) and 12000 deg/s /
  32768 (z) as 15-bit mantissas (error 2e-5 relative), clamped to 0.35 rad.
* gains: per update, Q16 (acc, mag: 0.0773 for 0.01 per sample at nsum 8), Q20
  (bias); they must stay <= 0.25 (so a correction turns by < 23 deg).
* |a|/g and the thresholds: Q14 (g = 512 counts: the acc full scale is 64 g);
  |m|: Q4 mean counts; mag tolerance Q10.
* angles: CORDIC (20 iterations, table of atan(2**-i) in 2**-14 centidegree,
  gain K compensated by a 14-bit mantissa; resolution < 0.001 deg) on the
  rotation-matrix entries from Q15 q (half entries in Q30, shifted to Q27).
  Inclination = atan2(hypot(r02, r12), r22) (not acos: precise near 0 and 180).
  Outputs ``inc_cd`` 0..18000, ``az_cd`` and ``tf_cd`` 0..35999 (0.01 deg, round
  half up).

**Rounding**: every scaled product and shift rounds half up (adds half an LSB
before ``>>``, which floors); divisions round half up; ``isqrt`` floors; ``mulsh``
floors.  Normalisation: squared norm in Q28 by 14-bit limbs (exact to 2 LSB), then
Newton's iteration for 1/sqrt, y <- y + y (1 - n2 y**2) / 2 from y0 = 1 - (n2 - 1)/2,
until the residual is below 4 LSB (2-3 iterations), then q <- q * y.

**Time steps** (``dt_us``, the time since the previous accepted update): negative
-> -200 (skipped, output held), 0 -> -202 (skipped), > ``big_dt_us`` -> -201 and the
filter re-initialises from this sample's acc/mag.  Other codes as the host: -300
acc railed (any sample of the block at -32768/32767, flag ``FL_ACC``) or zero, -301
mag railed (``FL_MAG``) or zero, -302 |m| outside ``mag_tol`` of the reference (the
first valid |m|, or ``mag_ref_q4``), -303 gyro railed (``FL_GYRO``: prediction and
bias estimation skipped).  The first code of the sample wins, as in the host.

Allocation-free per update and per ``add`` (all state preallocated; scratch values
are attributes set in ``__init__``; no tuples returned).
"""
import array

from fx import mulsh
from tx_features import isqrt, isqrt_g

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

OK = const(0)
NEG_DT = const(-200)
BIG_DT = const(-201)
REPEATED_T = const(-202)
ACC_BAD = const(-300)
MAG_BAD = const(-301)
MAG_FAR = const(-302)
GYRO_BAD = const(-303)

# the block vector ``v`` (sums over nsum samples, tx_sensors order) and its flags
V_AX = const(0)
V_GX = const(3)
V_MX = const(6)
V_FLAGS = const(9)
FL_ACC = const(1)            # an acc sample of the block was on a rail
FL_GYRO = const(2)
FL_MAG = const(4)

QONE = const(1 << 28)        # 1.0 in Q28
_H_MAX = const(93952410)     # 0.35 rad in Q28: clamp of the half-angle per update
_B_MAX = const(8191 << 16)   # bias clamp, Q16 counts
_STILL_MAX = const(1 << 29)
# half-angle per (Q8 mean count * us): h28 = c_q8 * dt_us * M >> SH
# x, y: 2000 deg/s / 32768 = 1.0652644e-3 rad/s per count; 2**28 / (2 * 256 * 1e6) * k
_GXY_M = const(18740)        # * 2**-25  (18740.33)
_GXY_SH = const(25)
_GZ_M = const(28110)         # * 2**-23  (28110.50), z: 6x the x, y scale
_GZ_SH = const(23)
_G_Q14 = const(16384)
_K_Q14 = const(26981)        # CORDIC gain K(20) = 1.6467603 in Q14
_INVK_Q28 = const(163008219)  # 1 / K in Q28
_A90 = const(147456000)      # 90 deg in 2**-14 centidegrees
_A180 = const(294912000)
_A5CD = const(81920)         # 0.05 deg (5 centidegrees) in 2**-14 centidegrees
# atan(2**-i) in 2**-14 centidegrees, i = 0..19 (computed offline: no float here)
_ATAN = (73728000, 43524180, 22996981, 11673627, 5859466, 2932590, 1466653, 733371,
         366691, 183346, 91673, 45837, 22918, 11459, 5730, 2865, 1432, 716, 358, 179)

DEFAULTS = {  # type: dict
    "nsum": 8,                  # 2 kHz samples per update (1, 2, 4, 8, 16)
    "sample_us": 500,           # time of one sample (1 / FS_HZ)
    "acc_gain_ppm": 1000,       # host acc_gain 0.001 per sample
    "acc_gain_fixed_ppm": 1000,  # host acc_gain_fixed (adaptive off)
    "mag_gain_ppm": 10000,      # host mag_gain
    "bias_gain_ppm": 1000,      # host bias_gain
    "adaptive": True,
    "adapt_t1_ppm": 100000,     # host adaptive_thresholds (0.1, 0.2)
    "adapt_t2_ppm": 200000,
    "lerp_ppm": 900000,         # host lerp_threshold
    "use_mag": True,
    "big_dt_us": 10000,         # host big_dt (at most 16000)
    "bias_estimation": True,
    "still_rate_urad": 50000,   # host still_rate 0.05 rad/s
    "still_acc_ppm": 20000,     # host still_acc
    "still_us": 500000,         # host still_s
    "mag_ref_q4": 0,            # host mag_ref_ut, here |m| in Q4 mean counts; 0: first
    "mag_tol_ppm": 250000,      # host mag_tol
    "rot_comp": True,           # tan(h) for the block's half-angle (see above)
    "lag_comp": True,           # acc/mag block means turned to the block's end (see above)
    "sensor_radius_um": 0,      # accelerometer off the tool axis along sensor x (host sensor_radius_m)
}


def _m28(a, b):
    """round-down a * b / 2**28 by 14-bit limbs; |a|, |b| < 1.8 * 2**28 (error < 2 LSB)."""
    ah = a >> 14
    al = a & 16383
    bh = b >> 14
    bl = b & 16383
    return ah * bh + ((ah * bl + al * bh + ((al * bl) >> 14)) >> 14)


def _ppm_q28(p):
    # init only (may use big ints on the way)
    return (p * QONE + 500000) // 1000000


def _block_gain(g_ppm, n):
    """1 - (1 - g)**n in Q28 (init only)."""
    r = QONE - _ppm_q28(g_ppm)
    x = QONE
    for _ in range(n):
        x = _m28(x, r)
    return QONE - x


class Orient:
    """``config``: ``DEFAULTS`` overrides.  Raises ValueError on a bad key or value."""

    def __init__(self, config=None):
        cfg = dict(DEFAULTS)
        if config:
            for k in config:
                if k not in DEFAULTS:
                    raise ValueError("unknown orientation config key: " + str(k))
                cfg[k] = config[k]
        n = cfg["nsum"]
        if n not in (1, 2, 4, 8, 16):
            raise ValueError("nsum must be 1, 2, 4, 8 or 16")
        self.cfg = cfg
        self.nsum = n
        k = 0
        while (1 << k) < n:
            k += 1
        self.k = k
        self.dt_block = n * cfg["sample_us"]
        # centripetal compensation: an accelerometer at radius r along sensor x reads
        # -w_z**2 r there.  In counts, corr = gz**2 * K with gz the block's mean gyro_z
        # counts and K = (12000/32768 * pi/180)**2 * r / (64 g / 32768), computed as
        # (((gz*gz) >> 12) * kc) >> 12 with kc = round(K * 2**24): the product stays
        # below 2**30 for kc < 2**12, i.e. r up to 0.11 m (lab sub 5 mm: kc 179).
        r_um = cfg["sensor_radius_um"]
        kc = (r_um * 1e-6 * (12000.0 / 32768 * 3.141592653589793 / 180) ** 2 / (64 * 9.80665 / 32768)) * (1 << 24)
        self.kc = int(kc + 0.5)
        if not 0 <= self.kc < 4096:
            raise ValueError("sensor_radius_um must be within 0..110000")
        if not 0 < cfg["big_dt_us"] <= 16000 or self.dt_block > cfg["big_dt_us"]:
            raise ValueError("big_dt_us must be within nsum * sample_us .. 16000")
        self.big_dt = cfg["big_dt_us"]
        self.tau = (n - 1) * cfg["sample_us"] // 2   # us from the block's mean time to its end
        for key in ("acc_gain_ppm", "acc_gain_fixed_ppm", "mag_gain_ppm", "bias_gain_ppm"):
            if not 0 <= cfg[key] <= 1000000:
                raise ValueError(key + " must be within 0..1000000")
        # per-update gains: Q16 (acc, mag), Q20 (bias)
        self.a16 = (_block_gain(cfg["acc_gain_ppm"], n) + 2048) >> 12
        self.a16_fixed = (_block_gain(cfg["acc_gain_fixed_ppm"], n) + 2048) >> 12
        self.b16 = (_block_gain(cfg["mag_gain_ppm"], n) + 2048) >> 12
        self.gb20 = (_block_gain(cfg["bias_gain_ppm"], n) + 128) >> 8
        if max(self.a16, self.a16_fixed, self.b16) > 16384 or self.gb20 > 131072:
            raise ValueError("per-update gain above 0.25 (bias: 0.125); lower the gain or nsum")
        t1 = cfg["adapt_t1_ppm"]
        t2 = cfg["adapt_t2_ppm"]
        if not 0 <= t1 < t2 <= 2000000:
            raise ValueError("need 0 <= adapt_t1_ppm < adapt_t2_ppm <= 2000000")
        self.t1 = (t1 * 16384 + 500000) // 1000000          # Q14
        self.t2 = (t2 * 16384 + 500000) // 1000000
        if self.t2 <= self.t1:
            self.t2 = self.t1 + 1
        lp = cfg["lerp_ppm"]
        if not 0 < lp < 1000000:
            raise ValueError("lerp_ppm must be within 1..999999")
        # dq.w > thr  <=>  c = 1 + cos(theta) > 2 thr**2 (Q14)
        self.cthr = (2 * lp * lp * 16384 // 1000000 + 500000) // 1000000
        # still: |w - b| < still_rate in Q8 x/y counts (rad/s per count 1.0652644e-3)
        self.still_thr = (cfg["still_rate_urad"] * 256 * 10000 + 5326322) // 10652644
        if not 0 < self.still_thr < 16384:
            raise ValueError("still_rate_urad must be within 1..60000")
        self.still_thr2 = self.still_thr * self.still_thr
        self.still_acc = (cfg["still_acc_ppm"] * 16384 + 500000) // 1000000
        self.still_lim = cfg["still_us"]
        self.mag_tol = (cfg["mag_tol_ppm"] * 1024 + 500000) // 1000000   # Q10
        self.use_mag = bool(cfg["use_mag"])
        self.adaptive = bool(cfg["adaptive"])
        self.bias_est = bool(cfg["bias_estimation"])
        self.rot_comp = bool(cfg["rot_comp"])
        if not cfg["lag_comp"]:
            self.tau = 0
        self.v = array.array("i", [0] * 10)      # block sums being accumulated (add)
        self.bias = array.array("i", [0] * 3)    # Q16 mean counts
        self.n = 0
        # state (all attributes exist before any hot-path call)
        self.qw = QONE
        self.qx = 0
        self.qy = 0
        self.qz = 0
        self.init = False
        self.started = False
        self.still = 0
        self.mag_ref = 0
        self.status = OK
        self.updates = 0
        self.inc_cd = 0
        self.az_cd = 0
        self.tf_cd = 0
        # scratch
        self.ux = 0
        self.uy = 0
        self.uz = 0
        self.ush = 0
        self.ug = 16384             # isqrt_g guess (the previous root)
        self.sg = 32768
        self.rx = 0
        self.ry = 0
        self.rz = 0
        self.cf = 0
        self.cs = 0
        self.sn = 0
        self.ax = 0
        self.ay = 0
        self.az = 0
        self.mx = 0
        self.my = 0
        self.mz = 0
        self.reset()

    def reset(self):
        """Forget the attitude, the bias, the still time, the time base and the
        magnetometer reference (the next update initialises from acc/mag)."""
        self.qw = QONE
        self.qx = 0
        self.qy = 0
        self.qz = 0
        self.init = False
        self.started = False
        b = self.bias
        b[0] = 0
        b[1] = 0
        b[2] = 0
        self.still = 0
        self.mag_ref = self.cfg["mag_ref_q4"]
        self.status = OK
        v = self.v
        for i in range(10):
            v[i] = 0
        self.n = 0

    # ---------------------------------------------------------------- 2 kHz
    def add(self, raw, rails=True):
        """One 2 kHz sample (13 channels, tx_sensors order, int16 counts): summed into
        the block; every ``nsum``-th call runs ``update``.  Returns True then.
        ``rails=False`` skips the rail test (the caller knows no channel is on a rail
        in this sample, e.g. from the conditioner's saturation count)."""
        v = self.v
        a = raw[0]
        b = raw[1]
        c = raw[2]
        v[0] += a
        v[1] += b
        v[2] += c
        if rails and not (-32768 < a < 32767 and -32768 < b < 32767 and -32768 < c < 32767):
            v[9] |= FL_ACC
        a = raw[3]
        b = raw[4]
        c = raw[5]
        v[3] += a
        v[4] += b
        v[5] += c
        if rails and not (-32768 < a < 32767 and -32768 < b < 32767 and -32768 < c < 32767):
            v[9] |= FL_GYRO
        a = raw[6]
        b = raw[7]
        c = raw[8]
        v[6] += a
        v[7] += b
        v[8] += c
        if rails and not (-32768 < a < 32767 and -32768 < b < 32767 and -32768 < c < 32767):
            v[9] |= FL_MAG
        n = self.n + 1
        if n < self.nsum:
            self.n = n
            return False
        if self.kc:
            gz = v[5] >> self.k                     # the block's mean gyro_z, counts
            v[0] += ((((gz * gz) >> 12) * self.kc) >> 12) << self.k
        self.update(v, self.dt_block)
        for i in range(10):
            v[i] = 0
        self.n = 0
        return True

    # ---------------------------------------------------------------- helpers
    def _unit(self, x, y, z):
        """(x, y, z) -> unit vector in Q14 (ux, uy, uz).  Returns nrm, the magnitude
        being nrm * 2**ush (nrm in [2**13, 2**15)); 0 for the zero vector."""
        m = x if x >= 0 else -x
        t = y if y >= 0 else -y
        if t > m:
            m = t
        t = z if z >= 0 else -z
        if t > m:
            m = t
        if m == 0:
            return 0
        sh = 0
        while m >= 16384:
            m >>= 1
            sh += 1
        while m < 8192:
            m <<= 1
            sh -= 1
        if sh > 0:
            r = 1 << (sh - 1)
            x = (x + r) >> sh
            y = (y + r) >> sh
            z = (z + r) >> sh
        elif sh < 0:
            x <<= -sh
            y <<= -sh
            z <<= -sh
        n = isqrt_g(x * x + y * y + z * z, self.ug)
        self.ug = n
        h = n >> 1
        self.ux = ((x << 14) + h) // n
        self.uy = ((y << 14) + h) // n
        self.uz = ((z << 14) + h) // n
        self.ush = sh
        return n

    def _rot(self, vx, vy, vz):
        """q (x) (0, v) (x) q*: v (Q14) to the earth frame (rx, ry, rz, Q14)."""
        self._rotq((self.qw + 8192) >> 14, (self.qx + 8192) >> 14, (self.qy + 8192) >> 14,
                   (self.qz + 8192) >> 14, vx, vy, vz)

    def _rotq(self, w, x, y, z, vx, vy, vz):
        """(w, x, y, z) (x) (0, v) (x) conj, all Q14, into rx, ry, rz (Q14)."""
        tx = (y * vz - z * vy + 4096) >> 13          # t = 2 q_vec x v, Q14
        ty = (z * vx - x * vz + 4096) >> 13
        tz = (x * vy - y * vx + 4096) >> 13
        self.rx = vx + ((w * tx + y * tz - z * ty + 8192) >> 14)
        self.ry = vy + ((w * ty + z * tx - x * tz + 8192) >> 14)
        self.rz = vz + ((w * tz + x * ty - y * tx + 8192) >> 14)

    def _atan2(self, y, x):
        """atan2(y, x) in 2**-14 centidegrees (-180..180 deg) by CORDIC vectoring;
        |x|, |y| < 2**28.  Leaves K * hypot(x, y) in ``cs``."""
        a = 0
        if x < 0:
            x = -x
            y = -y
            a = _A180 if y <= 0 else -_A180
        for i in range(20):
            if y > 0:
                x, y = x + (y >> i), y - (x >> i)
                a += _ATAN[i]
            else:
                x, y = x - (y >> i), y + (x >> i)
                a -= _ATAN[i]
        self.cs = x
        return a

    def _cossin(self, a):
        """cos, sin of a (2**-14 centidegrees, |a| <= 90 deg) in Q14 into cs, sn."""
        x = _INVK_Q28
        y = 0
        for i in range(20):
            if a >= 0:
                x, y = x - (y >> i), y + (x >> i)
                a -= _ATAN[i]
            else:
                x, y = x + (y >> i), y - (x >> i)
                a += _ATAN[i]
        self.cs = (x + 8192) >> 14
        self.sn = (y + 8192) >> 14

    def _factor(self, a16, c14, p14):
        """Scaled correction V / W of the LERP/SLERP fraction ``a16`` (Q16) of the
        rotation with 1 + cos(theta) = c14 (Q14), |perpendicular part| = p14 (Q14):
        V_i = (u_i * cf + round) >> (return value), u_i the perpendicular components
        (Q14), V in Q28."""
        if c14 > self.cthr:
            # LERP: V/W = a u / D, D = (1 - a) s + a c, s = sqrt(2c)
            s14 = isqrt_g(c14 << 15, self.sg)
            self.sg = s14
            d14 = s14 - ((a16 * (s14 - c14) + 32768) >> 16)
            t = 0
            aa = a16
            while aa < 16384:
                aa <<= 1
                t += 1
            self.cf = ((aa << 14) + (d14 >> 1)) // d14
            return 2 + t
        # SLERP: V/W = tan(a * theta / 2) * u / p
        th = self._atan2(p14, c14 - 16384)
        ph = ((th >> 14) * a16 + 4) >> 3
        self._cossin(ph)
        t15 = (self.sn << 15) // self.cs
        self.cf = ((t15 << 14) + (p14 >> 1)) // p14
        return 1

    def _lmul(self, vx, vy, vz):
        """q <- q + (0, V) (x) q, V in Q28 (|V_i| <= 2**28)."""
        self._qadd(vx, vy, vz, 1)

    def _rmul(self, hx, hy, hz):
        """q <- q + q (x) (0, H), H in Q28 (|H_i| <= 2**28)."""
        self._qadd(hx, hy, hz, -1)

    def _qadd(self, vx, vy, vz, side):
        """q <- q + (0, V) (x) q (side 1) or q + q (x) (0, V) (side -1): the two differ
        only in the sign of the cross product V x q_vec.  V is scaled to 14 bits (shift
        s, rounded half up) and q rounded to Q14, so every product is below 2**28."""
        m = vx if vx >= 0 else -vx
        t = vy if vy >= 0 else -vy
        if t > m:
            m = t
        t = vz if vz >= 0 else -vz
        if t > m:
            m = t
        s = 0
        while m >= 16384:
            m >>= 1
            s += 1
        if s:
            r = 1 << (s - 1)
            vx = (vx + r) >> s
            vy = (vy + r) >> s
            vz = (vz + r) >> s
        r = 14 - s
        hr = 1 << (r - 1)
        w = (self.qw + 8192) >> 14
        x = (self.qx + 8192) >> 14
        y = (self.qy + 8192) >> 14
        z = (self.qz + 8192) >> 14
        cx = vy * z - vz * y
        cy = vz * x - vx * z
        cz = vx * y - vy * x
        if side < 0:
            cx = -cx
            cy = -cy
            cz = -cz
        self.qw -= (vx * x + vy * y + vz * z + hr) >> r
        self.qx += (vx * w + cx + hr) >> r
        self.qy += (vy * w + cy + hr) >> r
        self.qz += (vz * w + cz + hr) >> r

    def _norm(self):
        """q <- q / |q| (Newton inverse square root in Q28).  False (q untouched) when
        |q|**2 is outside 0.5625..1.75, which only garbage could cause."""
        n2 = 0
        a = self.qw
        h = a >> 14
        lo = a & 16383
        n2 += h * h + ((2 * h * lo + ((lo * lo) >> 14)) >> 14)
        a = self.qx
        h = a >> 14
        lo = a & 16383
        n2 += h * h + ((2 * h * lo + ((lo * lo) >> 14)) >> 14)
        a = self.qy
        h = a >> 14
        lo = a & 16383
        n2 += h * h + ((2 * h * lo + ((lo * lo) >> 14)) >> 14)
        a = self.qz
        h = a >> 14
        lo = a & 16383
        n2 += h * h + ((2 * h * lo + ((lo * lo) >> 14)) >> 14)
        if n2 < 150994944 or n2 > 469762048:
            return False
        d = n2 - QONE
        if -262144 < d < 262144:
            # |d| < 2**-10: 1/sqrt(1 + d) = 1 - d/2 + 3 d**2/8 (error < 5 d**3 / 16 < 0.1 LSB)
            dd = ((d >> 4) * (d >> 4)) >> 20
            y = QONE - (d >> 1) + ((3 * dd) >> 3)
            a = y >> 14
            lo = y & 16383
            h = self.qw
            self.qw = (h >> 14) * a + (((h >> 14) * lo + (h & 16383) * a + (((h & 16383) * lo) >> 14)) >> 14)
            h = self.qx
            self.qx = (h >> 14) * a + (((h >> 14) * lo + (h & 16383) * a + (((h & 16383) * lo) >> 14)) >> 14)
            h = self.qy
            self.qy = (h >> 14) * a + (((h >> 14) * lo + (h & 16383) * a + (((h & 16383) * lo) >> 14)) >> 14)
            h = self.qz
            self.qz = (h >> 14) * a + (((h >> 14) * lo + (h & 16383) * a + (((h & 16383) * lo) >> 14)) >> 14)
            return True
        y = QONE - (d >> 1)
        for _ in range(6):
            e = QONE - _m28(n2, _m28(y, y))
            y += _m28(y, e) >> 1
            if -4 < e < 4:
                break
        self.qw = _m28(self.qw, y)
        self.qx = _m28(self.qx, y)
        self.qy = _m28(self.qy, y)
        self.qz = _m28(self.qz, y)
        return True

    def _initialise(self, heading):
        """Tilt from the acc direction (ax, ay, az), then (heading) the heading from
        the mag direction (mx, my, mz); all Q14."""
        gx = -self.ax                      # NED: rotate the measured up onto (0, 0, -1)
        gy = -self.ay
        c14 = 16384 - self.az
        if c14 > 32767:
            c14 = 32767
        if c14 < 2:                        # upside down: 180 deg about x
            w = 0
            x = 16384
            y = 0
        else:
            s14 = isqrt(c14 << 15)
            w = (s14 + 1) >> 1
            x = ((gy << 14) + (s14 >> 1)) // s14
            y = ((-gx << 14) + (s14 >> 1)) // s14
        self.qw = w << 14
        self.qx = x << 14
        self.qy = y << 14
        self.qz = 0
        if heading:
            self._rot(self.mx, self.my, self.mz)
            hx = self.rx
            hy = self.ry
            g2 = hx * hx + hy * hy
            if g2 > 0:
                hn = isqrt(g2)
                c = ((hx << 14) + (hn >> 1)) // hn
                if c > 16384:
                    c = 16384
                elif c < -16384:
                    c = -16384
                dw = isqrt((16384 + c) << 13)
                dz = isqrt((16384 - c) << 13)
                if hy >= 0:
                    dz = -dz
                # (dw, 0, 0, dz) (x) (w, x, y, 0), Q14 * Q14 = Q28
                self.qw = dw * w
                self.qx = dw * x - dz * y
                self.qy = dw * y + dz * x
                self.qz = dz * w
        if not self._norm():
            self.qw = QONE
            self.qx = 0
            self.qy = 0
            self.qz = 0
        self.init = True

    # ---------------------------------------------------------------- update
    def update(self, v, dt_us):
        """One filter update from the block sums ``v`` (array of 10: acc, gyro, mag
        counts summed over ``nsum`` samples, flags) after ``dt_us`` microseconds.
        Returns the status code (also in ``status``); q, bias updated."""
        k = self.k
        # accelerometer: direction (Q14) and |a| / g (Q14)
        na = 0
        if not v[9] & FL_ACC:
            nrm = self._unit(v[0], v[1], v[2])
            if nrm:
                self.ax = self.ux
                self.ay = self.uy
                self.az = self.uz
                e = self.ush + 5 - k         # |a|/g = nrm * 2**(ush - 9 - k)
                if e >= 2:
                    na = 65536
                elif e >= 0:
                    na = nrm << e
                else:
                    na = nrm >> -e
                if na < 1:
                    na = 1
        nm = 0
        if self.use_mag and not v[9] & FL_MAG:
            nrm = self._unit(v[6], v[7], v[8])
            if nrm:
                self.mx = self.ux
                self.my = self.uy
                self.mz = self.uz
                e = self.ush + 4 - k         # Q4 mean counts
                if e >= 0:
                    nm = nrm << e
                else:
                    nm = nrm >> -e
                if nm < 1:
                    nm = 1
        code = OK
        if self.started:
            if dt_us < 0:
                self.status = NEG_DT
                return NEG_DT
            if dt_us == 0:
                self.status = REPEATED_T
                return REPEATED_T
            if dt_us > self.big_dt:
                self.init = False
                code = BIG_DT
        self.started = True
        if nm > 0 and self.mag_ref <= 0:
            self.mag_ref = nm
        ref = self.mag_ref
        mag_in = nm > 0 and (nm - ref if nm >= ref else ref - nm) <= ((ref * self.mag_tol) >> 10)
        if not self.init:
            if na <= 0:
                if code == OK:
                    code = ACC_BAD
            else:
                self._initialise(mag_in)
            self.status = code
            self.updates += 1
            return code
        # gyro prediction
        gyro_ok = not v[9] & FL_GYRO
        b = self.bias
        cx = 0
        cy = 0
        cz = 0
        if gyro_ok:
            sh = 8 - k
            cx = (v[3] << sh) - ((b[0] + 128) >> 8)       # Q8 mean counts, w - b
            cy = (v[4] << sh) - ((b[1] + 128) >> 8)
            cz = (v[5] << sh) - ((b[2] + 128) >> 8)
            hx = self._half(cx, dt_us, _GXY_M, _GXY_SH)
            hy = self._half(cy, dt_us, _GXY_M, _GXY_SH)
            hz = self._half(cz, dt_us, _GZ_M, _GZ_SH)
            p = (hx + 8192) >> 14
            hh = p * p
            p = (hy + 8192) >> 14
            hh += p * p
            p = (hz + 8192) >> 14
            hh += p * p                       # |h|**2, Q28
            if self.rot_comp:
                f = ((hh + 1) // 3 + 8192) >> 14   # |h|**2 / 3, Q14
                # tan(h) ~ h (1 + |h|**2 / 3): (h >> 14) (Q14) * f (Q14) = Q28
                hx += (((hx + 8192) >> 14) * f)
                hy += (((hy + 8192) >> 14) * f)
                hz += (((hz + 8192) >> 14) * f)
            if self.tau:
                # the block means of acc and mag belong to the middle of the block:
                # turn them on to its end by the rotation over tau = (nsum - 1) / 2
                # samples, conj(dq) = (1 - |hl|**2 / 2, -hl), hl = w tau / 2 (Q14)
                lr = (self.tau << 14) // dt_us              # Q14 share of the block
                lx = ((hx >> 14) * lr + 8192) >> 14
                ly = ((hy >> 14) * lr + 8192) >> 14
                lz = ((hz >> 14) * lr + 8192) >> 14
                lw = 16384 - ((lx * lx + ly * ly + lz * lz + 16384) >> 15)
                if na > 0:
                    self._rotq(lw, -lx, -ly, -lz, self.ax, self.ay, self.az)
                    self.ax = self.rx
                    self.ay = self.ry
                    self.az = self.rz
                if nm > 0:
                    self._rotq(lw, -lx, -ly, -lz, self.mx, self.my, self.mz)
                    self.mx = self.rx
                    self.my = self.ry
                    self.mz = self.rz
            self._rmul(hx, hy, hz)
            # |q|**2 = 1 + |h|**2: below 2**-10 the corrections only see a gain error
            # of that size, so q is normalised once, at the end of the update
            if hh > 262144 and not self._norm():
                self._fail()
                return self.status
        else:
            code = GYRO_BAD
        if na > 0:
            e = na - 16384 if na >= 16384 else 16384 - na       # | |a| - g | / g, Q14
            if self.adaptive:
                if e <= self.t1:
                    a16 = self.a16
                elif e >= self.t2:
                    a16 = 0
                else:
                    a16 = (self.a16 * (((self.t2 - e) << 14) // (self.t2 - self.t1)) + 8192) >> 14
            else:
                a16 = self.a16_fixed
            if a16 > 0:
                self._rot(self.ax, self.ay, self.az)
                gx = -self.rx
                gy = -self.ry
                c14 = 16384 - self.rz            # 1 + g_z, g = -v (NED)
                if c14 > 32767:
                    c14 = 32767
                p14 = 16384
                if c14 <= self.cthr:
                    p14 = isqrt(gx * gx + gy * gy)
                    if p14 == 0:
                        if c14 < 16384:          # upside down: about x (host)
                            gy = 16384
                            gx = 0
                            p14 = 16384
                            c14 = 0
                        else:
                            a16 = 0
                if a16 > 0 and (gx or gy):
                    s = self._factor(a16, c14, p14)
                    cf = self.cf
                    hr = 1 << (s - 1)
                    self._lmul((gy * cf + hr) >> s, (-gx * cf + hr) >> s, 0)
            if self.bias_est and gyro_ok:
                t = self.still_thr
                ax6 = cz * 6
                if (-t < cx < t and -t < cy < t and -t < ax6 < t
                        and cx * cx + cy * cy + ax6 * ax6 < self.still_thr2 and e < self.still_acc):
                    st = self.still + dt_us
                    if st > _STILL_MAX:
                        st = _STILL_MAX
                    self.still = st
                    if st >= self.still_lim:
                        g = self.gb20
                        b[0] = self._bclamp(b[0] + ((cx * g + 2048) >> 12))
                        b[1] = self._bclamp(b[1] + ((cy * g + 2048) >> 12))
                        b[2] = self._bclamp(b[2] + ((cz * g + 2048) >> 12))
                else:
                    self.still = 0
        elif code == OK:
            code = ACC_BAD
        if self.use_mag:
            if nm <= 0:
                if code == OK:
                    code = MAG_BAD
            elif not mag_in:
                if code == OK:
                    code = MAG_FAR
            else:
                self._rot(self.mx, self.my, self.mz)
                hx = self.rx
                hy = self.ry
                g2 = hx * hx + hy * hy
                if g2 > 0:
                    hn = isqrt(g2)
                    c14 = 16384 + ((hx << 14) + (hn >> 1)) // hn     # 1 + cos(psi)
                    sy = ((hy << 14) + (hn >> 1)) // hn              # sin(psi)
                    if c14 > 32767:
                        c14 = 32767
                    elif c14 < 0:
                        c14 = 0
                    p14 = sy if sy >= 0 else -sy
                    if p14 == 0 and c14 < 16384:                     # 180 deg (host: -z)
                        sy = 16384
                        p14 = 16384
                        c14 = 0
                    if p14:
                        s = self._factor(self.b16, c14, p14)
                        hr = 1 << (s - 1)
                        self._lmul(0, 0, (-sy * self.cf + hr) >> s)
        if not self._norm():
            self._fail()
            return self.status
        self.status = code
        self.updates += 1
        return code

    def _fail(self):
        # |q| left its range (garbage only): start again from the next sample
        self.qw = QONE
        self.qx = 0
        self.qy = 0
        self.qz = 0
        self.init = False
        self.status = ACC_BAD

    def _bclamp(self, x):
        if x > _B_MAX:
            return _B_MAX
        if x < -_B_MAX:
            return -_B_MAX
        return x

    def _half(self, c, dt, m, sh):
        """h = c (Q8 mean counts) * dt (us) * m * 2**-sh, Q28 rad, clamped to _H_MAX."""
        s = 0
        a = c if c >= 0 else -c
        while a >= 32768:
            a >>= 1
            s += 1
        if dt > 16383:
            dt = 16383
        h = mulsh((c >> s) * dt, m, sh - s)
        if h > _H_MAX:
            return _H_MAX
        if h < -_H_MAX:
            return -_H_MAX
        return h

    # ---------------------------------------------------------------- angles
    def angles(self):
        """3-2-3 Euler angles of q into inc_cd, az_cd, tf_cd (0.01 deg)."""
        w = (self.qw + 4096) >> 13                  # Q15, clamped below 2**15
        x = (self.qx + 4096) >> 13
        y = (self.qy + 4096) >> 13
        z = (self.qz + 4096) >> 13
        w = 32767 if w > 32767 else (-32767 if w < -32767 else w)
        x = 32767 if x > 32767 else (-32767 if x < -32767 else x)
        y = 32767 if y > 32767 else (-32767 if y < -32767 else y)
        z = 32767 if z > 32767 else (-32767 if z < -32767 else z)
        # half rotation-matrix entries, Q30 -> Q27
        r02 = (x * z + w * y) >> 3
        r12 = (y * z - w * x) >> 3
        r22 = (536870912 - x * x - y * y) >> 3
        az = self._atan2(r12, r02)
        hyp = self.cs                                # K * hypot(r02, r12)
        inc = self._atan2(hyp, mulsh(r22, _K_Q14, 14))
        if inc < _A5CD or inc > _A180 - _A5CD:
            r00 = (536870912 - y * y - z * z) >> 3
            r10 = (x * y + w * z) >> 3
            az = 0
            tf = self._atan2(r10, r00)
        else:
            r20 = (x * z - w * y) >> 3
            r21 = (y * z + w * x) >> 3
            tf = self._atan2(r21, -r20)
        self.inc_cd = (inc + 8192) >> 14
        a = (az + 8192) >> 14
        if a < 0:
            a += 36000
        if a >= 36000:
            a -= 36000
        self.az_cd = a
        a = (tf + 8192) >> 14
        if a < 0:
            a += 36000
        if a >= 36000:
            a -= 36000
        self.tf_cd = a
