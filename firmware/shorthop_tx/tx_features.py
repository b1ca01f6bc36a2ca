"""Window features and dysfunction indicators of the transmitter sub (thesis table 3.2,
domain notes "Dysfunctions"), integer only, allocation-free per window.

Input: the window buffers of ``tx_filters.Conditioner`` (N conditioned samples at 1 kHz
per channel, counts, saturated to +-32767), N a power of two in 256..2048.

Feature vector ``feat`` (``array('i')``, every value |v| < 2**30)
-------------------------------------------------------------------
Drilling block (fixed indices, units as in shorthop.dbc ShInfo):

==  ===================  ===========  ==============================================
 i  name                 unit / Q     definition
==  ===================  ===========  ==============================================
 0  F_WOB_MEAN           0.1 N        window mean of downhole WOB
 1  F_WOB_MIN            0.1 N        window minimum of WOB
 2  F_WOB_MIN_RATIO      Q8           min / mean of WOB, clamped 0..255 (0 if mean <= 0)
 3  F_WOB_LOW_FRAC       Q8           share of samples with WOB < 10 % of the mean
 4  F_TORQUE_MEAN        0.01 N*m     window mean of downhole torque
 5  F_RPM_MEAN           0.1 rpm      bit rpm from gyro_z (tx_sensors GYROZ_DRPM_*)
 6  F_RPM_MIN            0.1 rpm
 7  F_RPM_MAX            0.1 rpm
 8  F_SSI                Q8           (max - min) / (2 mean) of bit rpm; SSI_STOPPED
                                      (65535) when mean <= rpm_stop_drpm
 9  F_LAT_RMS            0.01 m/s2    lateral AC rms: sqrt(var(acc_x) + var(acc_y))
10  F_LAT_PEAK           0.01 m/s2    max of sqrt(acc_x**2 + acc_y**2)
11  F_AX_RMS             0.01 m/s2    axial AC rms: std(acc_z)
12  F_WHIRL_FRAC         Q8           backward-whirl energy share (below), 0..255
13  F_WHIRL_FREQ         Q4 Hz        the backward-whirl line looked at (sensor
                                      frame, negative = backward), 0 if not observable
14  F_SEV_STICKSLIP      0/1/2        none / mild / severe
15  F_SEV_WHIRL          0/1/2
16  F_SEV_BOUNCE         0/1/2
17  F_SEV_SHOCK          0/1/2        lateral shock
18  F_STATUS             bits         ST_* below (bits 0 and 3 as ShInfo InfoStatus)
19  F_SAT_MASK           bits         channels (1 << tx_sensors index) on a rail
20  F_SAT_COUNT          samples      raw rail samples, all channels, in the window
21  F_WINDOW             count        windows completed since start
22  F_WOB_CV             Q12          std / mean of WOB (0 if mean <= 0), <= 65535
23  F_TORQUE_CV          Q12          std / mean of torque (0 if mean <= 0), <= 65535
24  F_BIT_MU             Q12          bit friction 3 T / (W D) (Pessier-Fear), T torque
                                      mean, W WOB mean, D bit_d_dmm; 0 if T or W <= 0
25  F_AX_FMEAN           Q4 Hz        spectral centroid of acc_z (Welch, DC excluded);
                                      0 when acc_z is not a slot or has no AC power
26  F_AX_FPERREV         Q4           F_AX_FMEAN / bit rotation frequency; 0 when the
                                      bit is stopped
27  F_CV_RATIO           Q12          F_TORQUE_CV / F_WOB_CV, <= 65535 (0 if either
                                      is 0)
28  F_AX_PER_WOB         Q12          F_AX_RMS / F_WOB_MEAN (0.01 m/s2 per 0.1 N),
                                      <= 65535 (0 if either is <= 0); sized for the
                                      lab sub: at field WOBs (1e5-1e6) it is 0..10
==  ===================  ===========  ==============================================

The last seven are the rock's texture and friction, largely independent of the set
points (the axial rms per unit WOB still rises with RPM):
the cutting-force fluctuation scales with the force (so its CV does not), the torque
per unit WOB is the bit's friction on the rock, and the axial spectrum's centroid per
revolution is set by the chip length (chips come at a rate proportional to the
cutting speed).  The CV ratio is the torque's fluctuation over the WOB's: about 1
where both follow the chips, above 1 for a balling material whose cuttings stick to
the bit face and tear off (asphalt); a forest splits on one feature at a time, so it
needs the ratio as a feature to use it.  The axial vibration per unit WOB is how
hard the chips hit for the load on the bit.  They feed the classifier.

Ratios are ``_ratio_q12``: floor(a * 4096 / b), a and b halved together first while
a >= 2**17 (so a << 12 stays below 2**29).

Per-channel statistics, for each configured slot s (default acc_x, acc_y, acc_z,
gyro_z, lat) at ``F_STATS0 + s * N_ST + ST_*``, in the channel's counts (see
``tx_sensors``; 'lat' = sqrt(acc_x**2 + acc_y**2) in acc counts).  In ``names`` a
slot's statistic is ``<channel>_<stat>``, the 'lat' slot's ``latmag_<stat>`` (unique
beside the drilling block's ``lat_rms``); a 'wob' or 'torque' slot would repeat the
drilling block's ``wob_mean`` / ``torque_mean``, so the classifier's layout does not
use them:

==  ========  ============  ================================================
 k  ST_*      unit / Q      definition (population / biased estimators)
==  ========  ============  ================================================
 0  MEAN      Q4 counts     sum / N, round half up
 1  RMS       Q4 counts     sqrt(mean(x**2))
 2  MAX       counts
 3  MIN       counts
 4  STD       Q4 counts     sqrt(mean((x - mean)**2))  (numpy std, ddof=0)
 5  VAR       counts**2     mean((x - mean)**2), saturated at 2**30 - 1
 6  SKEW      Q12           m3 / m2**1.5 (scipy.stats.skew, bias=True); 0 if constant
 7  KURT      Q12           m4 / m2**2, Pearson (normal = 3), scipy.stats.kurtosis(
                            fisher=False, bias=True); 0 if constant
 8  MAD       Q4 counts     MEAN absolute deviation about the mean (not the median)
 9  IQR       Q4 counts     q75 - q25, numpy.percentile's default (linear), EXACT:
                            order statistics by histogram refinement
10  ENERGY    counts**2     mean(x**2) (energy / N), saturated at 2**30 - 1
11  ENTROPY   Q8 bits       Shannon entropy of a 32-bin histogram over [min, max]:
                            bin = ((x - min) * (2**29 // (max - min + 1))) >> 24
12  DOMF      Q4 Hz         dominant frequency (below)
13  PEAKP     Q0            power at DOMF (FFT units, for relative comparisons)
==  ========  ============  ================================================

Numerics: deviations N*x - sum are exact integers; they are normalised by a power of
two to |d| < 2**14 for the moments; d*d (exact), u*d and u*u with u = round(d*d /
2**13) are summed exactly in two words and divided by N once.  Skewness and kurtosis are formed from 15-bit
mantissas with explicit exponents; their relative error is about 2**-12.  sqrt is
``isqrt`` (bit by bit, exact floor); log2 in the entropy is the generated
``tx_coeffs.LOG2_Q12`` table with linear interpolation (error < 2 Q12 units per
bin, < 1 Q8 LSB of entropy).

Spectra: Welch average of rectangular, mean-removed segments of ``fft_n`` samples
(default 256: resolution 1000/256 = 3.9 Hz, window 512: 2 segments).  One fixed-point
radix-2 complex FFT (Q14 twiddles, block-scaled input |x| < 2**13, each stage halves
with floor, so no overflow) per pair of real channels: z = a + j*b, spectra of a and
b from the conjugate symmetry.  The dominant frequency is the bin centre of the
largest power in 1..fft_n/2 (DC excluded); resolution 1000/fft_n Hz.

Whirl (domain notes): a backward-whirling bit's centre precesses against the rotation
at f_w = f_rot * D_bit / (D_hole - D_bit).  The sensor rotates with the bit
(tx_sensors), so there the lateral acceleration phasor acc_x + j*acc_y turns at
-(f_w + f_rot) = -f_rot * D_hole / (D_hole - D_bit) (config ``whirl_frame`` 'bit';
'fixed' looks at -f_w for a non-rotating sensor).  The lateral pair (acc_x, acc_y) is
transformed as one complex signal with a common scale, so positive and negative
frequencies are distinct; F_WHIRL_FRAC = energy within +-whirl_band_hz of the
negative line / total lateral AC energy.  The line must lie below ``whirl_fmax_hz``
(the 300 Hz low-pass) and the bit must turn, else ST_WHIRL_UNOBS is set and the
share is 0.

Severity (0 none, 1 mild, 2 severe), thresholds in ``DEFAULTS`` (config keys):

* stick-slip (on bottom only, like bounce: off bottom an rpm ramp at spin-up or
  pull-off is not stick-slip): SSI >= ssi_severe_q8 (1.0: the rpm swing reaches zero) or the rpm
  dips below rpm_stop_drpm while the mean is above it -> 2; SSI >= ssi_mild_q8 (0.2)
  -> 1.  Domain bands < 0.5 mild, 0.5-1 moderate are both "mild" here.  A bit that
  does not turn at all (max <= stop) is 0 with ST_BIT_STOPPED.
* whirl: F_WHIRL_FRAC >= whirl_frac_q8 (0.25) and F_LAT_RMS >= whirl_severe (5 g) ->
  2, >= whirl_mild (2 g) -> 1.
* bit bounce (on bottom only, WOB mean >= wob_on_bottom_dn): F_WOB_LOW_FRAC >=
  bounce_lowfrac_severe_q8 (5 %) or F_AX_RMS >= bounce_ax_severe (3 g) -> 2;
  F_WOB_MIN_RATIO <= bounce_minratio_mild_q8 (0.25) or F_AX_RMS >= bounce_ax_mild
  (1 g) -> 1.
* lateral shock: F_LAT_PEAK >= shock_severe (40 g) or acc_x/acc_y on a rail -> 2,
  >= shock_mild (15 g) -> 1.
"""
from array import array

import tx_coeffs as K
import tx_sensors as S
from fx import mulsh

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

# ---- drilling block ----
F_WOB_MEAN = const(0)
F_WOB_MIN = const(1)
F_WOB_MIN_RATIO = const(2)
F_WOB_LOW_FRAC = const(3)
F_TORQUE_MEAN = const(4)
F_RPM_MEAN = const(5)
F_RPM_MIN = const(6)
F_RPM_MAX = const(7)
F_SSI = const(8)
F_LAT_RMS = const(9)
F_LAT_PEAK = const(10)
F_AX_RMS = const(11)
F_WHIRL_FRAC = const(12)
F_WHIRL_FREQ = const(13)
F_SEV_STICKSLIP = const(14)
F_SEV_WHIRL = const(15)
F_SEV_BOUNCE = const(16)
F_SEV_SHOCK = const(17)
F_STATUS = const(18)
F_SAT_MASK = const(19)
F_SAT_COUNT = const(20)
F_WINDOW = const(21)
F_WOB_CV = const(22)
F_TORQUE_CV = const(23)
F_BIT_MU = const(24)
F_AX_FMEAN = const(25)
F_AX_FPERREV = const(26)
F_CV_RATIO = const(27)
F_AX_PER_WOB = const(28)
F_STATS0 = const(29)

DRILL_NAMES = ("wob_mean", "wob_min", "wob_min_ratio", "wob_low_frac", "torque_mean", "rpm_mean",
               "rpm_min", "rpm_max", "ssi", "lat_rms", "lat_peak", "ax_rms", "whirl_frac",
               "whirl_freq", "sev_stickslip", "sev_whirl", "sev_bounce", "sev_shock", "status",
               "sat_mask", "sat_count", "window", "wob_cv", "torque_cv", "bit_mu", "ax_fmean",
               "ax_fperrev", "cv_ratio", "ax_per_wob")

# ---- per-slot statistics ----
ST_MEAN = const(0)
ST_RMS = const(1)
ST_MAX = const(2)
ST_MIN = const(3)
ST_STD = const(4)
ST_VAR = const(5)
ST_SKEW = const(6)
ST_KURT = const(7)
ST_MAD = const(8)
ST_IQR = const(9)
ST_ENERGY = const(10)
ST_ENTROPY = const(11)
ST_DOMF = const(12)
ST_PEAKP = const(13)
N_ST = const(14)
STAT_NAMES = ("mean", "rms", "max", "min", "std", "var", "skew", "kurt", "mad", "iqr", "energy",
              "entropy", "domf", "peakp")

# severities, indices into TxFrontEnd.sev / Features.sev
SEV_STICKSLIP = const(0)
SEV_WHIRL = const(1)
SEV_BOUNCE = const(2)
SEV_SHOCK = const(3)
NONE = const(0)
MILD = const(1)
SEVERE = const(2)

# F_STATUS bits
ST_SATURATED = const(0x01)      # a channel hit a rail in the window (= InfoStatus bit 0)
ST_BIT_STOPPED = const(0x08)    # mean rpm <= rpm_stop: SSI undefined (= InfoStatus bit 3)
ST_OFF_BOTTOM = const(0x100)    # WOB mean below wob_on_bottom: no bounce verdict
ST_WHIRL_UNOBS = const(0x200)   # backward-whirl line not observable (bit stopped or > fmax)

SSI_STOPPED = const(65535)
LAT = const(-1)                 # slot name 'lat': lateral magnitude
_LIM = const(0x3FFFFFFF)        # 2**30 - 1: saturation of outputs
_M14 = const(16384)
_M13 = const(8192)

DEFAULTS = {  # type: dict
    "window_n": 512,            # decimated samples per window (1 kHz): 0.512 s
    "fft_n": 256,               # FFT segment: 3.9 Hz resolution
    "slots": ("acc_x", "acc_y", "acc_z", "gyro_z", "lat"),
    "sub": "lab",               # tx_coeffs.SCALES key: lab or field strain full scales
    "bit_d_dmm": 286,           # bit diameter, 0.1 mm (lab: 1.125 in)
    "hole_d_dmm": 300,          # hole diameter, 0.1 mm
    "whirl_frame": "bit",       # 'bit': sensor turns with the bit; 'fixed'
    "whirl_band_hz": 8,         # +- around the backward-whirl line
    "whirl_fmax_hz": 300,       # line must be inside the low-pass band
    "rpm_stop_drpm": 50,        # 5 rpm: below = bit stopped
    "ssi_mild_q8": 51,          # 0.2
    "ssi_severe_q8": 256,       # 1.0
    "whirl_frac_q8": 64,        # 0.25 of the lateral AC energy
    "whirl_mild_cms2": 1961,    # 2 g lateral AC rms
    "whirl_severe_cms2": 4903,  # 5 g
    "wob_on_bottom_dn": 200,    # 20 N (lab); field sub: e.g. 20000 (2 kN)
    "bounce_minratio_mild_q8": 64,    # WOB min/mean <= 0.25
    "bounce_lowfrac_severe_q8": 13,   # >= 5 % of samples below 10 % of the mean WOB
    "bounce_ax_mild_cms2": 981,       # 1 g axial AC rms
    "bounce_ax_severe_cms2": 2942,    # 3 g
    "shock_mild_cms2": 14710,         # 15 g lateral peak
    "shock_severe_cms2": 39227,       # 40 g
}


def isqrt(n):
    """floor(sqrt(n)) for 0 <= n < 2**30, bit by bit (15 iterations, no division)."""
    r = 0
    b = 1 << 28
    while b > n:
        b >>= 2
    while b:
        t = r + b
        if n >= t:
            n -= t
            r = (r >> 1) + b
        else:
            r >>= 1
        b >>= 2
    return r


def isqrt_g(n, g):
    """floor(sqrt(n)), 0 <= n < 2**30, Newton from the guess ``g`` (e.g. the previous
    sample's result; any g works, a close one takes 1-2 iterations).  The first step
    lands at or above the root, then the iteration descends monotonically."""
    if n < 2:
        return n
    lo = (n >> 15) + 1          # keeps n // g < 2**15 so g + n // g stays small
    if g < lo:
        g = lo
    y = (g + n // g) >> 1
    while True:
        z = (y + n // y) >> 1
        if z >= y:
            return y
        y = z


def _shift(x, t):
    """x * 2**t: round half up for t < 0, saturating to +-(2**30 - 1) for t > 0."""
    if t < 0:
        # round half up without forming x + 2**(-t-1) (could pass 2**30) or a big 2**k
        return ((x >> (-t - 1)) + 1) >> 1
    if t == 0:
        return x
    if x > (_LIM >> t):
        return _LIM
    if x < -(_LIM >> t):
        return -_LIM
    return x << t


def _sqrt_sh(x, t):
    """sqrt(x) * 2**t for 0 <= x < 2**30, rounded: x is first scaled by 4**j as far as it
    stays below 2**30 so that the root keeps 15 significant bits."""
    if x <= 0:
        return 0
    j = 0
    while x <= (_LIM >> (2 * j + 2)):     # x * 4**(j+1) < 2**30 (2**30 itself is a big int)
        j += 1
    return _shift(isqrt(x << (2 * j)), t - j)


def _ratio_q12(a, b):
    """a / b in Q12 for a >= 0, b > 0 (floor), saturated at 65535; both are scaled
    down together first so that a << 12 stays below 2**29."""
    if b <= 0 or a <= 0:
        return 0
    while a >= 131072:
        a >>= 1
        b >>= 1
    if b <= 0:
        return 65535
    r = (a << 12) // b
    return r if r < 65535 else 65535


def _clamp(x, lo, hi):
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


class Features:
    """Window features over a ``tx_filters.Conditioner``'s buffers.

    ``compute()`` fills ``feat`` (and ``sev``) from the window that just completed;
    it allocates nothing.  Configuration: ``DEFAULTS`` keys (a dict of overrides)."""

    def __init__(self, cond, config=None):
        cfg = dict(DEFAULTS)
        if config:
            for k in config:
                if k not in DEFAULTS:
                    raise ValueError("unknown feature config key: " + str(k))
                cfg[k] = config[k]
        self.cfg = cfg
        self.cond = cond
        n = cond.n
        if cfg["window_n"] != n:
            raise ValueError("window_n differs from the conditioner's")
        self.n = n
        L = 0
        while (1 << L) < n:
            L += 1
        self.L = L
        names = [c[0] for c in S.CHANNELS]
        slots = []
        for nm in cfg["slots"]:
            if nm == "lat":
                slots.append(LAT)
            elif nm in names:
                slots.append(names.index(nm))
            else:
                raise ValueError("unknown feature slot channel: " + str(nm))
        need = (S.ACC_X, S.ACC_Y, S.ACC_Z, S.GYRO_Z, S.WOB, S.TORQUE)
        for c in tuple(need) + tuple(c for c in slots if c != LAT):
            if cond.woff[c] < 0:
                raise ValueError("channel %d is not buffered by the conditioner" % c)
        self.slots = tuple(slots)
        ns = len(slots)
        self.ns = ns
        self.feat = array("i", [0] * (F_STATS0 + ns * N_ST))
        self.sev = bytearray(4)
        self.names = tuple(DRILL_NAMES) + tuple(
            ("latmag" if c == LAT else names[c]) + "_" + st for c in slots for st in STAT_NAMES)
        self.lat = array("i", [0] * n)
        self.hist = array("i", [0] * 64)
        self.lg = array("H", K.LOG2_Q12)
        self.slot_of = array("b", [-1] * S.N_CH)
        for i, c in enumerate(slots):
            if c != LAT:
                self.slot_of[c] = i
        # unit conversions
        sc = K.SCALES[cfg["sub"]]
        self.wob_m, self.wob_s, self.tq_m, self.tq_s, self.acc_m, self.acc_s = sc
        num = S.GYROZ_DRPM_NUM
        sh = S.GYROZ_DRPM_SHIFT
        while num % 2 == 0 and sh > 0:
            num //= 2
            sh -= 1
        if num * (1 << 19) >= (1 << 30):
            raise ValueError("gyro_z scale too large for the integer rpm conversion")
        self.rpm_num = num
        self.rpm_sh = sh
        # spectra
        m = cfg["fft_n"]
        if m < 64 or m > K.FFT_MAX or m & (m - 1) or m > n:
            raise ValueError("fft_n must be a power of two in 64..min(window_n, %d)" % K.FFT_MAX)
        self.m = m
        lm = 0
        while (1 << lm) < m:
            lm += 1
        self.nseg = n // m
        lns = 0
        while (1 << lns) < self.nseg:
            lns += 1
        self.lns = lns
        self.fsd = K.FS_HZ // K.DECIM
        self.xr = array("i", [0] * m)
        self.xi = array("i", [0] * m)
        self.wr = array("h", [0] * (m // 2))
        self.wi = array("h", [0] * (m // 2))
        q4 = K.FFT_MAX // 4
        stride = K.FFT_MAX // m
        for k in range(m // 2):
            j = k * stride
            c = K.COS_Q14[j] if j <= q4 else -K.COS_Q14[2 * q4 - j]
            s = K.COS_Q14[q4 - j] if j <= q4 else K.COS_Q14[j - q4]
            self.wr[k] = c
            self.wi[k] = -s
        self.rev = array("H", [0] * m)
        for i in range(m):
            r = 0
            for b in range(lm):
                if i & (1 << b):
                    r |= 1 << (lm - 1 - b)
            self.rev[i] = r
        h = m // 2 + 1
        self.h = h
        self.psd = array("i", [0] * ((ns + 2) * h))    # + 2 scratch rows
        self.pz = array("i", [0] * m)
        # FFT jobs: (bufsel_a, off_a, bufsel_b, off_b, row_a, row_b, lateral); bufsel 0
        # = conditioner window, 1 = lat buffer, -1 = none
        jobs = []
        ra = self.slot_of[S.ACC_X]
        rb = self.slot_of[S.ACC_Y]
        jobs.append((0, cond.woff[S.ACC_X], 0, cond.woff[S.ACC_Y], ra if ra >= 0 else ns,
                     rb if rb >= 0 else ns + 1, 1))
        rest = [i for i, c in enumerate(slots) if c not in (S.ACC_X, S.ACC_Y)]
        while rest:
            a = rest.pop(0)
            b = rest.pop(0) if rest else -1
            ca = slots[a]
            cb = slots[b] if b >= 0 else 0
            jobs.append((1 if ca == LAT else 0, 0 if ca == LAT else cond.woff[ca],
                         -1 if b < 0 else (1 if cb == LAT else 0),
                         0 if (b < 0 or cb == LAT) else cond.woff[cb], a, b if b >= 0 else ns + 1, 0))
        self.jobs = array("i", [v for j in jobs for v in j])
        self.njobs = len(jobs)
        # whirl line ratio, Q4
        bd = cfg["bit_d_dmm"]
        hd = cfg["hole_d_dmm"]
        if not 0 < bd < hd:
            raise ValueError("need 0 < bit_d_dmm < hole_d_dmm")
        top = hd if cfg["whirl_frame"] == "bit" else bd
        if cfg["whirl_frame"] not in ("bit", "fixed"):
            raise ValueError("whirl_frame must be 'bit' or 'fixed'")
        self.wr_q4 = _clamp((top * 16 + (hd - bd) // 2) // (hd - bd), 0, 16000)
        self.wb = (cfg["whirl_band_hz"] * m + self.fsd // 2) // self.fsd
        if self.wb < 1:
            self.wb = 1
        # scratch results of the helpers (attributes: no tuples on the hot path)
        self._s = 0
        self._mn = 0
        self._mx = 0
        self._m2 = 0
        self._m3 = 0
        self._m4 = 0
        self._sad = 0
        self._sh = 0
        self._e = 0
        self._mul = 1
        self._next = 0
        self._ma = 0
        self._mb = 0
        self._mula = 1
        self._ea = 0
        self._mulb = 1
        self._eb = 0
        self.windows = 0

    # ------------------------------------------------------------------ helpers
    def _pass1(self, buf, off):
        """sum, min, max of the window at buf[off:off+n]."""
        mn = buf[off]
        mx = mn
        s = 0
        for i in range(off, off + self.n):
            x = buf[i]
            s += x
            if x < mn:
                mn = x
            elif x > mx:
                mx = x
        self._s = s
        self._mn = mn
        self._mx = mx

    def _norm(self, maxdev, lim):
        """Power-of-two normalisation of values up to ``maxdev`` to |v| < ``lim``:
        v = (d * self._mul + h) >> self._e with h = 2**(e-1) (round half up)."""
        if maxdev >= lim:
            e = 1
            while (maxdev + (1 << (e - 1))) >> e >= lim:
                e += 1
            self._e = e
            self._mul = 1
        else:
            ls = 0
            if maxdev > 0:
                while (maxdev << (ls + 1)) < lim:
                    ls += 1
            self._e = 0
            self._mul = 1 << ls

    def _moments(self, buf, off, full):
        """Central moments from exact deviations d = N*x - sum, normalised to |dn| <
        2**14: m2 = mean(dn**2); if full also m3 ~ mean(dn**3) / 2**13, m4 ~
        mean(dn**4) / 2**26 (u = round(dn**2 / 2**13), then u*dn, u*u), sad = sum |dn|.  dn = d * 2**_sh.  Needs _pass1."""
        L = self.L
        n = self.n
        s = self._s
        dmax = (self._mx << L) - s
        t = s - (self._mn << L)
        if t > dmax:
            dmax = t
        self._norm(dmax, _M14)
        e = self._e
        mul = self._mul
        hr = (1 << (e - 1)) if e > 0 else 0
        self._sh = -e if e > 0 else 0
        if mul > 1:
            ls = 0
            while (1 << ls) < mul:
                ls += 1
            self._sh = ls
        hn = n >> 1
        sad = 0
        if full:
            # exact sums in two words (t = hi * 2**16 + lo, lo >= 0), divided by N once
            h2 = l2 = h3 = l3 = h4 = l4 = 0
            for i in range(off, off + n):
                dn = (((buf[i] << L) - s) * mul + hr) >> e
                q = dn * dn                     # < 2**28
                h2 += q >> 16
                l2 += q & 0xFFFF
                u = (q + 4096) >> 13            # dn**2 / 2**13, < 2**15
                t = u * dn                      # |t| < 2**29
                h3 += t >> 16
                l3 += t & 0xFFFF
                t = u * u                       # < 2**30
                h4 += t >> 16
                l4 += t & 0xFFFF
                if dn < 0:
                    sad -= dn
                else:
                    sad += dn
            g = 16 - L
            m2 = (h2 << g) + ((l2 + hn) >> L)
            m3 = (h3 << g) + ((l3 + hn) >> L)
            m4 = (h4 << g) + ((l4 + hn) >> L)
        else:
            m3 = 0
            m4 = 0
            h2 = l2 = 0
            for i in range(off, off + n):
                dn = (((buf[i] << L) - s) * mul + hr) >> e
                q = dn * dn
                h2 += q >> 16
                l2 += q & 0xFFFF
            m2 = (h2 << (16 - L)) + ((l2 + hn) >> L)
        self._m2 = m2
        self._m3 = m3
        self._m4 = m4
        self._sad = sad

    def _std_q4(self):
        """std in Q4 counts from _m2 / _sh."""
        m2 = self._m2
        if m2 <= 0:
            return 0
        return _sqrt_sh(m2, 4 - self.L - self._sh)

    def _mant(self, x):
        """x > 0 -> m in [2**14, 2**15) with x ~ m * 2**self._e (floor)."""
        e = 0
        while x >= 32768:
            x >>= 1
            e += 1
        while x < 16384:
            x <<= 1
            e -= 1
        self._e = e
        return x

    def _kth(self, buf, off, k, lo, hi):
        """Exact k-th smallest (0-based) of the window, lo/hi its min/max: histogram
        refinement, 64 bins a pass (at most 3 passes for 16-bit ranges).  Sets
        self._next to the (k+1)-th smallest."""
        n = self.n
        h = self.hist
        kk = k
        cnt = n
        gmax = hi
        while lo < hi:
            span = hi - lo
            sh = 0
            while (span >> sh) >= 64:
                sh += 1
            nb = (span >> sh) + 1
            for i in range(nb):
                h[i] = 0
            for i in range(off, off + n):
                x = buf[i]
                if lo <= x <= hi:
                    h[(x - lo) >> sh] += 1
            b = 0
            while kk >= h[b]:
                kk -= h[b]
                b += 1
            cnt = h[b]
            lo += b << sh
            top = lo + (1 << sh) - 1
            if top < hi:
                hi = top
        if kk + 1 < cnt:
            self._next = lo
        else:
            m = gmax
            for i in range(off, off + n):
                x = buf[i]
                if lo < x < m:
                    m = x
            self._next = m
        return lo

    def _lg_q12(self, c):
        """log2(c) in Q12 for 1 <= c < 2**16 (table + linear interpolation)."""
        e = 0
        t = c
        while t >= 2:
            t >>= 1
            e += 1
        lg = self.lg
        if e <= 8:
            return (e << 12) + lg[(c << (8 - e)) - 256]
        sh = e - 8
        mm = c >> sh
        f = c - (mm << sh)
        i = mm - 256
        return (e << 12) + lg[i] + (((lg[i + 1] - lg[i]) * f) >> sh)

    # ------------------------------------------------------------------ statistics
    def _stats(self, buf, off, o):
        feat = self.feat
        n = self.n
        L = self.L
        self._pass1(buf, off)
        s = self._s
        mn = self._mn
        mx = self._mx
        feat[o + ST_MEAN] = (s + (1 << (L - 5))) >> (L - 4)
        feat[o + ST_MAX] = mx
        feat[o + ST_MIN] = mn
        # moments
        self._moments(buf, off, True)
        m2 = self._m2
        sh = self._sh
        feat[o + ST_STD] = self._std_q4()
        feat[o + ST_VAR] = _shift(m2, -2 * (L + sh))
        feat[o + ST_MAD] = _shift(self._sad, 4 - 2 * L - sh)
        skew = 0
        kurt = 0
        if m2 > 0:
            M2 = self._mant(m2)
            e2 = self._e
            if e2 & 1:
                sq = isqrt(M2 << 15)
                er = (e2 - 15) >> 1
            else:
                sq = isqrt(M2 << 14)
                er = (e2 - 14) >> 1
            P = (M2 * sq) >> 15
            ep = e2 + er + 15
            m3 = self._m3
            if m3 != 0:
                a = m3 if m3 > 0 else -m3
                M3 = self._mant(a)
                skew = _shift((M3 << 15) // P, self._e - ep + 10)
                if m3 < 0:
                    skew = -skew
            m4 = self._m4
            if m4 > 0:
                Q = (M2 * M2) >> 15
                eq = 2 * e2 + 15
                M4 = self._mant(m4)
                kurt = _shift((M4 << 15) // Q, self._e - eq + 23)
        feat[o + ST_SKEW] = skew
        feat[o + ST_KURT] = kurt
        # rms, energy and the entropy histogram in one pass
        amax = mx if mx > -mn else -mn
        self._norm(amax, _M14)
        e = self._e
        mul = self._mul
        hr = (1 << (e - 1)) if e > 0 else 0
        a = -e
        if mul > 1:
            a = 0
            while (1 << a) < mul:
                a += 1
        R = mx - mn + 1
        kb = (1 << 29) // R
        h = self.hist
        for i in range(32):
            h[i] = 0
        hms = 0
        lms = 0
        for i in range(off, off + n):
            x = buf[i]
            xn = (x * mul + hr) >> e
            q = xn * xn                 # < 2**28, summed exactly in two words
            hms += q >> 16
            lms += q & 0xFFFF
            h[((x - mn) * kb) >> 24] += 1
        ms = (hms << (16 - L)) + ((lms + (n >> 1)) >> L)
        feat[o + ST_RMS] = _sqrt_sh(ms, 4 - a)
        feat[o + ST_ENERGY] = _shift(ms, -2 * a)
        acc = 0
        for i in range(32):
            c = h[i]
            if c > 1:
                acc += c * self._lg_q12(c)
        hq12 = (L << 12) - ((acc + (n >> 1)) >> L)
        feat[o + ST_ENTROPY] = (hq12 + 8) >> 4
        # exact quartiles, numpy linear interpolation: (N-1)/4 = N/4 - 1 + 3/4
        k1 = (n >> 2) - 1
        k3 = 3 * (n >> 2) - 1
        x1 = self._kth(buf, off, k1, mn, mx)
        q25 = (x1 << 4) + 12 * (self._next - x1)
        x3 = self._kth(buf, off, k3, mn, mx)
        q75 = (x3 << 4) + 4 * (self._next - x3)
        feat[o + ST_IQR] = q75 - q25

    # ------------------------------------------------------------------ spectra
    def _fft(self):
        """In-place radix-2 DIT FFT of (xr, xi), input in bit-reversed order, output
        X[k] / m in natural order.  |input| < 2**13 per component keeps every product
        below 2**28; each stage halves (floor); twiddle products round half up."""
        xr = self.xr
        xi = self.xi
        wr = self.wr
        wi = self.wi
        m = self.m
        size = 2
        tstep = m >> 1
        while size <= m:
            half = size >> 1
            k = 0
            t = 0
            while k < half:
                c = wr[t]
                s = wi[t]
                j = k
                while j < m:
                    a = j + half
                    ar = xr[a]
                    ai = xi[a]
                    tr = (ar * c - ai * s + 8192) >> 14
                    ti = (ar * s + ai * c + 8192) >> 14
                    ur = xr[j]
                    ui = xi[j]
                    xr[j] = (ur + tr) >> 1
                    xi[j] = (ui + ti) >> 1
                    xr[a] = (ur - tr) >> 1
                    xi[a] = (ui - ti) >> 1
                    j += size
                k += 1
                t += tstep
            size <<= 1
            tstep >>= 1

    def _prep(self, buf, off):
        """mean (rounded, counts) and max |x - mean| of a window -> self._ma, return."""
        self._pass1(buf, off)
        mi = (self._s + (self.n >> 1)) >> self.L
        d = self._mx - mi
        t = mi - self._mn
        if t > d:
            d = t
        self._ma = mi
        return d

    def _spectra(self):
        psd = self.psd
        pz = self.pz
        for i in range(len(psd)):
            psd[i] = 0
        for i in range(self.m):
            pz[i] = 0
        jobs = self.jobs
        win = self.cond.win
        lat = self.lat
        xr = self.xr
        xi = self.xi
        rev = self.rev
        m = self.m
        hh = self.h
        lns = self.lns
        for jb in range(self.njobs):
            q = 7 * jb
            bufa = lat if jobs[q] == 1 else win
            offa = jobs[q + 1]
            selb = jobs[q + 2]
            bufb = lat if selb == 1 else win
            offb = jobs[q + 3]
            rowa = jobs[q + 4] * hh
            rowb = jobs[q + 5] * hh
            lateral = jobs[q + 6]
            da = self._prep(bufa, offa)
            ma = self._ma
            db = 0
            mb = 0
            if selb >= 0:
                db = self._prep(bufb, offb)
                mb = self._ma
            if lateral and db > da:
                da = db
            self._norm(da, _M13)
            mula = self._mul
            ea = self._e
            if lateral:
                mulb = mula
                eb = ea
            else:
                self._norm(db, _M13)
                mulb = self._mul
                eb = self._e
            hra = (1 << (ea - 1)) if ea > 0 else 0
            hrb = (1 << (eb - 1)) if eb > 0 else 0
            for sg in range(self.nseg):
                base_a = offa + sg * m
                base_b = offb + sg * m
                if selb >= 0:
                    for i in range(m):
                        r = rev[i]
                        xr[r] = ((bufa[base_a + i] - ma) * mula + hra) >> ea
                        xi[r] = ((bufb[base_b + i] - mb) * mulb + hrb) >> eb
                else:
                    for i in range(m):
                        r = rev[i]
                        xr[r] = ((bufa[base_a + i] - ma) * mula + hra) >> ea
                        xi[r] = 0
                self._fft()
                for k in range(1, hh):
                    j = m - k if k < m - k else k
                    zr = xr[k]
                    zi = xi[k]
                    zr2 = xr[j]
                    zi2 = xi[j]
                    a = (zr + zr2) >> 1
                    b = (zi - zi2) >> 1
                    psd[rowa + k] += (a * a + b * b) >> lns
                    if selb >= 0:
                        a = (zi + zi2) >> 1
                        b = (zr2 - zr) >> 1
                        psd[rowb + k] += (a * a + b * b) >> lns
                if lateral:
                    for k in range(m):
                        zr = xr[k]
                        zi = xi[k]
                        pz[k] += (zr * zr + zi * zi) >> lns
        # dominant frequency of each slot
        feat = self.feat
        for sl in range(self.ns):
            row = sl * hh
            best = 0
            kb = 0
            for k in range(1, hh):
                p = psd[row + k]
                if p > best:
                    best = p
                    kb = k
            o = F_STATS0 + sl * N_ST
            feat[o + ST_DOMF] = (kb * self.fsd * 16) // m
            feat[o + ST_PEAKP] = best
        # spectral centroid of acc_z: bins scaled so each power < 2**16, the sums < 2**30
        feat[F_AX_FMEAN] = 0
        sl = self.slot_of[S.ACC_Z]
        if sl >= 0:
            row = sl * hh
            best = feat[F_STATS0 + sl * N_ST + ST_PEAKP]
            t = 0
            while (best >> t) >= 65536:
                t += 1
            num = 0
            den = 0
            for k in range(1, hh):
                p = psd[row + k] >> t
                den += p
                num += p * k
            if den > 0:
                while num >= 4194304:
                    num >>= 1
                    den >>= 1
                if den > 0:
                    feat[F_AX_FMEAN] = (((num << 8) // den) * self.fsd) // (m * 16)

    # ------------------------------------------------------------------ drilling block
    def _lat_fill(self):
        """lat[i] = sqrt(acc_x**2 + acc_y**2), acc counts (exact floor when both
        |components| <= 23170, else from the halved components, error <= 3 counts)."""
        win = self.cond.win
        ox = self.cond.woff[S.ACC_X]
        oy = self.cond.woff[S.ACC_Y]
        lat = self.lat
        g = 1
        for i in range(self.n):
            ax = win[ox + i]
            ay = win[oy + i]
            if -23170 <= ax <= 23170 and -23170 <= ay <= 23170:
                g = isqrt_g(ax * ax + ay * ay, g)
                lat[i] = g
            else:
                ax >>= 1
                ay >>= 1
                g = isqrt_g(ax * ax + ay * ay, g >> 1) << 1
                lat[i] = g

    def _ch_std_q4(self, c):
        sl = self.slot_of[c]
        if sl >= 0:
            return self.feat[F_STATS0 + sl * N_ST + ST_STD]
        off = self.cond.woff[c]
        self._pass1(self.cond.win, off)
        self._moments(self.cond.win, off, False)
        return self._std_q4()

    def _drilling(self):
        """The drilling features and the four dysfunction severities of the window.
        Each part writes its features into ``feat`` (and its severity into ``sev``) and
        returns its status bits; later parts read what earlier ones wrote (the bit rpm
        from ``F_RPM_MEAN``, the loads from ``F_WOB_MEAN``/``F_TORQUE_MEAN``)."""
        status = self._rpm_and_ssi()
        self._loads_and_texture()
        self._accelerations()
        status |= self._whirl()
        status |= self._bounce()
        status |= self._shock()
        feat = self.feat
        sev = self.sev
        if status & ST_OFF_BOTTOM:
            sev[SEV_STICKSLIP] = NONE   # off bottom an rpm ramp (spin-up, pull-off) is not stick-slip
        feat[F_SEV_STICKSLIP] = sev[SEV_STICKSLIP]
        feat[F_SEV_WHIRL] = sev[SEV_WHIRL]
        feat[F_SEV_BOUNCE] = sev[SEV_BOUNCE]
        feat[F_SEV_SHOCK] = sev[SEV_SHOCK]
        feat[F_STATUS] = status
        feat[F_SAT_MASK] = self.cond.win_satmask
        feat[F_SAT_COUNT] = self.cond.win_satcount
        feat[F_WINDOW] = self.windows

    def _rpm_and_ssi(self):
        """Bit rpm (mean, min, max in 0.1 rpm) and the stick-slip index; the stick-slip
        severity into ``sev``.  Returns ST_BIT_STOPPED or 0."""
        cfg = self.cfg
        feat = self.feat
        L = self.L
        status = 0
        self._pass1(self.cond.win, self.cond.woff[S.GYRO_Z])
        mq4 = (self._s + (1 << (L - 5))) >> (L - 4)
        num = self.rpm_num
        sh = self.rpm_sh
        rpm = (mq4 * num + (1 << (sh + 3))) >> (sh + 4)
        rmin = (self._mn * num + (1 << (sh - 1))) >> sh
        rmax = (self._mx * num + (1 << (sh - 1))) >> sh
        feat[F_RPM_MEAN] = rpm
        feat[F_RPM_MIN] = rmin
        feat[F_RPM_MAX] = rmax
        stop = cfg["rpm_stop_drpm"]
        if rpm <= stop:
            ssi = SSI_STOPPED
            status |= ST_BIT_STOPPED
            sev_ss = SEVERE if rmax > stop else NONE
        else:
            ssi = ((self._mx - self._mn) << 11) // mq4
            if ssi > 65534:
                ssi = 65534
            if ssi >= cfg["ssi_severe_q8"] or rmin <= stop:
                sev_ss = SEVERE
            elif ssi >= cfg["ssi_mild_q8"]:
                sev_ss = MILD
            else:
                sev_ss = NONE
        feat[F_SSI] = ssi
        self.sev[SEV_STICKSLIP] = sev_ss
        return status

    def _loads_and_texture(self):
        """WOB and torque (mean, minimum, low-load fraction), their coefficients of
        variation, the bit friction coefficient and the axial centroid per revolution."""
        cfg = self.cfg
        feat = self.feat
        cond = self.cond
        win = cond.win
        n = self.n
        L = self.L
        # ---- WOB
        off = cond.woff[S.WOB]
        self._pass1(win, off)
        wq4 = (self._s + (1 << (L - 5))) >> (L - 4)
        wmn = self._mn
        feat[F_WOB_MEAN] = mulsh(wq4, self.wob_m, self.wob_s + 4)
        feat[F_WOB_MIN] = mulsh(wmn, self.wob_m, self.wob_s)
        if wq4 > 0:
            feat[F_WOB_MIN_RATIO] = _clamp((wmn << 12) // wq4, 0, 255)
            thr = (wq4 - 1) // 160          # x < mean / 10  <=>  x <= thr
            cnt = 0
            for i in range(off, off + n):
                if win[i] <= thr:
                    cnt += 1
            feat[F_WOB_LOW_FRAC] = _clamp(((cnt << 8) + (n >> 1)) >> L, 0, 255)
        else:
            feat[F_WOB_MIN_RATIO] = 0
            feat[F_WOB_LOW_FRAC] = 255
        # ---- torque
        self._pass1(win, cond.woff[S.TORQUE])
        tq4 = (self._s + (1 << (L - 5))) >> (L - 4)
        feat[F_TORQUE_MEAN] = mulsh(tq4, self.tq_m, self.tq_s + 4)
        # ---- texture and friction (counts Q4 over counts Q4: the scales cancel)
        feat[F_WOB_CV] = _ratio_q12(self._ch_std_q4(S.WOB), wq4)
        feat[F_TORQUE_CV] = _ratio_q12(self._ch_std_q4(S.TORQUE), tq4)
        # mu = 3 T / (W D) with T in 0.01 N*m, W in 0.1 N, D in 0.1 mm: 3000 t / (w d)
        r = _ratio_q12(feat[F_TORQUE_MEAN], feat[F_WOB_MEAN])     # Q12, t / w, <= 65535
        feat[F_BIT_MU] = _clamp(r * 3000 // cfg["bit_d_dmm"], 0, 65535)
        # centroid per revolution: f_rot = rpm / 60, rpm in 0.1 rpm, both Q4 (spectra ran first)
        fm = feat[F_AX_FMEAN]
        rpm = feat[F_RPM_MEAN]
        feat[F_AX_FPERREV] = _clamp((fm * 600) // rpm, 0, 65535) if rpm > cfg["rpm_stop_drpm"] else 0

    def _accelerations(self):
        """Lateral RMS and peak, axial RMS, and the texture ratios (balling, chip impact
        per unit load)."""
        feat = self.feat
        n = self.n
        sx = self._ch_std_q4(S.ACC_X)
        sy = self._ch_std_q4(S.ACC_Y)
        t = 0
        while (sx >> t) > 23170 or (sy >> t) > 23170:
            t += 1
        a = sx >> t
        b = sy >> t
        lat_q4 = isqrt(a * a + b * b) << t
        feat[F_LAT_RMS] = mulsh(lat_q4, self.acc_m, self.acc_s + 4)
        lat = self.lat
        pk = 0
        for i in range(n):
            if lat[i] > pk:
                pk = lat[i]
        feat[F_LAT_PEAK] = mulsh(pk, self.acc_m, self.acc_s)
        feat[F_AX_RMS] = mulsh(self._ch_std_q4(S.ACC_Z), self.acc_m, self.acc_s + 4)
        # ---- texture ratios (see the table): balling, and chip impact per unit load
        feat[F_CV_RATIO] = _ratio_q12(feat[F_TORQUE_CV], feat[F_WOB_CV])
        feat[F_AX_PER_WOB] = _ratio_q12(feat[F_AX_RMS], feat[F_WOB_MEAN])

    def _whirl(self):
        """Backward-whirl frequency and its share of the lateral spectrum; the whirl
        severity into ``sev``.  Returns ST_WHIRL_UNOBS or 0."""
        cfg = self.cfg
        feat = self.feat
        status = 0
        m = self.m
        pz = self.pz
        rpm = feat[F_RPM_MEAN]
        stop = cfg["rpm_stop_drpm"]
        fb_q4 = (rpm * self.wr_q4) // 600 if rpm > stop else 0
        frac = 0
        if rpm <= stop or fb_q4 > cfg["whirl_fmax_hz"] * 16 or fb_q4 <= 0:
            status |= ST_WHIRL_UNOBS
            feat[F_WHIRL_FREQ] = 0
        else:
            feat[F_WHIRL_FREQ] = -fb_q4
            fsd = self.fsd
            kb = (fb_q4 * m + 8 * fsd) // (16 * fsd)
            k0 = kb - self.wb
            k1 = kb + self.wb
            if k0 < 1:
                k0 = 1
            if k1 > m // 2:
                k1 = m // 2
            tot = 0
            for k in range(1, m):
                tot += pz[k]
            band = 0
            for k in range(k0, k1 + 1):
                band += pz[m - k]
            if tot > 0:
                t = 0
                while (tot >> t) >= (1 << 21):
                    t += 1
                d = tot >> t
                frac = _clamp(((band >> t) << 8) // (d if d > 0 else 1), 0, 255)
        feat[F_WHIRL_FRAC] = frac
        lr = feat[F_LAT_RMS]
        if frac >= cfg["whirl_frac_q8"] and lr >= cfg["whirl_severe_cms2"]:
            sev_w = SEVERE
        elif frac >= cfg["whirl_frac_q8"] and lr >= cfg["whirl_mild_cms2"]:
            sev_w = MILD
        else:
            sev_w = NONE
        self.sev[SEV_WHIRL] = sev_w
        return status

    def _bounce(self):
        """Bit-bounce severity into ``sev``.  Returns ST_OFF_BOTTOM or 0."""
        cfg = self.cfg
        feat = self.feat
        status = 0
        if feat[F_WOB_MEAN] < cfg["wob_on_bottom_dn"]:
            status |= ST_OFF_BOTTOM
            sev_b = NONE
        else:
            ax = feat[F_AX_RMS]
            if feat[F_WOB_LOW_FRAC] >= cfg["bounce_lowfrac_severe_q8"] or ax >= cfg["bounce_ax_severe_cms2"]:
                sev_b = SEVERE
            elif feat[F_WOB_MIN_RATIO] <= cfg["bounce_minratio_mild_q8"] or ax >= cfg["bounce_ax_mild_cms2"]:
                sev_b = MILD
            else:
                sev_b = NONE
        self.sev[SEV_BOUNCE] = sev_b
        return status

    def _shock(self):
        """Lateral-shock severity into ``sev``.  Returns ST_SATURATED or 0."""
        cfg = self.cfg
        sat = self.cond.win_satmask
        lp = self.feat[F_LAT_PEAK]
        if lp >= cfg["shock_severe_cms2"] or sat & ((1 << S.ACC_X) | (1 << S.ACC_Y)):
            sev_s = SEVERE
        elif lp >= cfg["shock_mild_cms2"]:
            sev_s = MILD
        else:
            sev_s = NONE
        self.sev[SEV_SHOCK] = sev_s
        return ST_SATURATED if sat else 0

    def compute(self):
        """All features of the window that just completed (allocation-free)."""
        self.windows += 1
        self._lat_fill()
        win = self.cond.win
        for sl in range(self.ns):
            c = self.slots[sl]
            if c == LAT:
                self._stats(self.lat, 0, F_STATS0 + sl * N_ST)
            else:
                self._stats(win, self.cond.woff[c], F_STATS0 + sl * N_ST)
        self._spectra()
        self._drilling()

    def index(self, slot_name, stat):
        """Index in ``feat`` of statistic ``stat`` (ST_*) of slot ``slot_name``."""
        c = LAT if slot_name == "lat" else [ch[0] for ch in S.CHANNELS].index(slot_name)
        return F_STATS0 + self.slots.index(c) * N_ST + stat
