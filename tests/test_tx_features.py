"""Transmitter window features and dysfunction indicators: integer features against
numpy / scipy.stats float references within stated tolerances, SSI by formula,
whirl / bounce / shock signatures through the whole 2 kHz chain, rails, and
MicroPython parity + zero heap per sample (window end included)."""
import math
import sys

import numpy as np
import pytest
from scipy import stats

from rigloop.firmware_tools import mp
from rigloop.firmware_tools import paths

TX = paths.firmware_root() / "shorthop_tx"
for d in (TX, paths.firmware_root() / "lib"):
    if str(d) not in sys.path:
        sys.path.insert(0, str(d))

import tx_features as TF  # noqa: E402
import tx_pipeline as TP  # noqa: E402
import tx_sensors as S  # noqa: E402

G_COUNTS = 512                      # acc counts per g (64 g full scale)
DRPM_PER_COUNT = 20000 / 32768      # gyro_z, 0.1 rpm per count


def _load(fe, ch, w):
    o = fe.cond.woff[ch]
    for i, v in enumerate(w):
        fe.cond.win[o + i] = int(v)


def _window(fe, chans):
    """Put windows straight into the conditioner's buffers and compute the features."""
    n = fe.cond.n
    for c in (S.ACC_X, S.ACC_Y, S.ACC_Z, S.GYRO_Z, S.WOB, S.TORQUE):
        _load(fe, c, chans.get(c, np.zeros(n)))
    fe.cond.win_satmask = chans.get("satmask", 0)
    fe.features.compute()
    return fe.feat


def _samples(rng, kind, n):
    if kind == 0:
        w = rng.normal(0, rng.uniform(20, 8000), n)
    elif kind == 1:
        w = rng.uniform(-32767, 32767, n)
    elif kind == 2:
        w = rng.exponential(rng.uniform(10, 3000), n) - rng.uniform(0, 20000)
    elif kind == 3:
        w = rng.normal(rng.uniform(-30000, 30000), rng.uniform(0.5, 3), n)
    elif kind == 4:
        w = np.where(rng.random(n) < 0.02, rng.normal(0, 20000, n), rng.normal(0, 50, n))
    else:
        w = rng.standard_t(3, n) * rng.uniform(10, 3000)
    return np.clip(np.round(w), -32767, 32767).astype(int)


# Tolerances (Q formats of the table in tx_features), measured worst cases in brackets:
#   mean: exact rounding, |d| <= 0.5 Q4 LSB; max, min, IQR: exact
#   std, rms: 1 LSB + 2e-4 relative [5e-5, 7e-5]; var, energy: 1 + 3e-4 relative [1.3e-4]
#   skew: 0.005 absolute (20 Q12) [0.0023]; kurt: 2 LSB + 1e-3 relative [3.8e-4]
#   mad: 1 LSB + 5e-3 relative [1.9e-3] (normalisation rounding of small deviations)
@pytest.mark.parametrize("n", [256, 512, 2048])
@pytest.mark.slow
def test_window_statistics_against_numpy_and_scipy(n):
    rng = np.random.default_rng(n)
    fe = TP.TxFrontEnd({"window_n": n, "fft_n": 256 if n >= 256 else n})
    o = fe.features.index("acc_z", 0)
    for trial in range(24):
        w = _samples(rng, trial % 6, n)
        f = _window(fe, {S.ACC_Z: w})
        wf = w.astype(float)
        assert abs(f[o + TF.ST_MEAN] - wf.mean() * 16) <= 0.5
        assert f[o + TF.ST_MAX] == w.max() and f[o + TF.ST_MIN] == w.min()
        assert f[o + TF.ST_IQR] == round((np.percentile(wf, 75) - np.percentile(wf, 25)) * 16)

        def close(k, ref, lsb, rel):
            assert abs(f[o + k] - ref) <= lsb + rel * abs(ref), (TF.STAT_NAMES[k], f[o + k], ref)  # noqa: B023 - called within this iteration
        close(TF.ST_STD, wf.std() * 16, 1, 2e-4)
        close(TF.ST_RMS, np.sqrt(np.mean(wf ** 2)) * 16, 1, 2e-4)
        close(TF.ST_VAR, wf.var(), 1, 3e-4)
        close(TF.ST_ENERGY, np.mean(wf ** 2), 1, 3e-4)
        close(TF.ST_SKEW, stats.skew(wf) * 4096, 20, 0)
        close(TF.ST_KURT, stats.kurtosis(wf, fisher=False) * 4096, 2, 1e-3)
        close(TF.ST_MAD, np.mean(np.abs(wf - wf.mean())) * 16, 1, 5e-3)
        # entropy: the documented integer binning, float log2: within 1 Q8 LSB
        R = int(w.max() - w.min() + 1)
        b = ((w - w.min()) * ((1 << 29) // R)) >> 24
        p = np.bincount(b, minlength=32) / n
        p = p[p > 0]
        assert abs(f[o + TF.ST_ENTROPY] - (-np.sum(p * np.log2(p))) * 256) <= 1
        # ... and close to numpy's 32 equal bins
        ph = np.histogram(wf, bins=32, range=(w.min(), w.max() + 1))[0] / n
        ph = ph[ph > 0]
        assert abs(f[o + TF.ST_ENTROPY] / 256 - (-np.sum(ph * np.log2(ph)))) < 0.05


def test_constant_window_gives_zero_spread():
    fe = TP.TxFrontEnd()
    o = fe.features.index("acc_z", 0)
    f = _window(fe, {S.ACC_Z: np.full(512, -512)})
    assert f[o + TF.ST_MEAN] == -512 * 16 and f[o + TF.ST_RMS] == 512 * 16
    for k in (TF.ST_STD, TF.ST_VAR, TF.ST_SKEW, TF.ST_KURT, TF.ST_MAD, TF.ST_IQR, TF.ST_ENTROPY):
        assert f[o + k] == 0


def test_isqrt_exact():
    rng = np.random.default_rng(1)
    vals = list(rng.integers(0, 2 ** 30, 3000)) + [0, 1, 2, 3, 4, 2 ** 30 - 1, 2 ** 28, 65535 ** 2 // 4]
    for v in vals:
        v = int(v)
        assert TF.isqrt(v) == math.isqrt(v)
        assert TF.isqrt_g(v, int(rng.integers(0, 50000))) == math.isqrt(v)


def test_lateral_magnitude_channel():
    rng = np.random.default_rng(2)
    fe = TP.TxFrontEnd()
    ax = rng.integers(-32767, 32768, 512)
    ay = rng.integers(-32767, 32768, 512)
    ax[:100] //= 3
    ay[:100] //= 3
    _window(fe, {S.ACC_X: ax, S.ACC_Y: ay})
    ref = np.floor(np.hypot(ax, ay))
    lat = np.array(fe.features.lat)
    small = (np.abs(ax) <= 23170) & (np.abs(ay) <= 23170)
    assert np.array_equal(lat[small], ref[small])
    assert np.max(np.abs(lat - ref)) <= 3            # halved components: floor twice


@pytest.mark.parametrize("fhz", [12.0, 61.0, 180.0, 290.0])
def test_dominant_frequency_of_a_sine(fhz):
    fe = TP.TxFrontEnd()
    t = np.arange(512) / 1000.0
    rng = np.random.default_rng(int(fhz))
    w = np.round(5000 * np.sin(2 * np.pi * fhz * t + 0.3) + rng.normal(0, 300, 512))
    f = _window(fe, {S.ACC_Z: w, S.GYRO_Z: w, S.ACC_X: w, S.ACC_Y: -w})
    res = 1000 / 256                                    # Hz per bin
    for slot in ("acc_x", "acc_y", "acc_z", "gyro_z"):
        got = f[fe.features.index(slot, TF.ST_DOMF)] / 16
        assert abs(got - fhz) <= res / 2 + 0.1, (slot, got)


def test_ssi_of_a_synthetic_stick_slip_oscillation():
    """rpm = mean + a*sin: SSI = (max - min) / (2*mean) = a / mean, Q8."""
    fe = TP.TxFrontEnd()
    t = np.arange(512) / 1000.0
    mean_c = round(600 / DRPM_PER_COUNT)                 # 60 rpm
    for a_frac, sev in ((0.1, TF.NONE), (0.5, TF.MILD), (0.9, TF.MILD), (1.4, TF.SEVERE)):
        w = np.round(mean_c + a_frac * mean_c * np.sin(2 * np.pi * 4 * t))
        f = _window(fe, {S.GYRO_Z: w, S.WOB: np.full(512, 8000)})
        mq4 = (int(w.sum()) + 16) >> 5
        assert f[TF.F_SSI] == ((int(w.max()) - int(w.min())) << 11) // mq4
        ssi = (w.max() - w.min()) / (2 * w.mean())
        assert abs(f[TF.F_SSI] / 256 - ssi) < 2 / 256 and abs(ssi - a_frac) < 0.01
        assert f[TF.F_SEV_STICKSLIP] == sev and fe.sev[TF.SEV_STICKSLIP] == sev
        assert abs(f[TF.F_RPM_MEAN] - w.mean() * DRPM_PER_COUNT) <= 1
    # bit stopped on average (mean ~ 0): guarded, reported
    f = _window(fe, {S.GYRO_Z: np.round(300 * np.sin(2 * np.pi * 4 * t)), S.WOB: np.full(512, 8000)})
    assert f[TF.F_SSI] == TF.SSI_STOPPED and f[TF.F_STATUS] & TF.ST_BIT_STOPPED
    assert f[TF.F_SEV_STICKSLIP] == TF.SEVERE          # it turns at times: stick-slip
    f = _window(fe, {S.GYRO_Z: np.zeros(512), S.WOB: np.full(512, 8000)})
    assert f[TF.F_SSI] == TF.SSI_STOPPED and f[TF.F_SEV_STICKSLIP] == TF.NONE  # not rotating


# ---------------------------------------------------------------- whole chain at 2 kHz
FS = 2000
RPM = 600.0                      # lab bit, 10 Hz
BIT, HOLE = 28.6, 30.0           # mm, the DEFAULTS


def _run(raw, config=None):
    fe = TP.TxFrontEnd(config)
    feats = []
    for r in raw:
        if fe.step([int(v) for v in r]):
            feats.append(np.array(fe.feat))
    return fe, feats


def _drilling(n, rng, wob=8000, whirl=None, bounce=False):
    t = np.arange(n) / FS
    raw = np.zeros((n, 13))
    raw[:, S.ACC_Z] = -G_COUNTS + rng.normal(0, 30, n)           # vertical, 1 g
    raw[:, S.ACC_X] = rng.normal(0, 60, n)
    raw[:, S.ACC_Y] = rng.normal(0, 60, n)
    raw[:, S.GYRO_Z] = RPM * 10 / DRPM_PER_COUNT + rng.normal(0, 20, n)
    raw[:, S.WOB] = wob + rng.normal(0, 150, n)
    raw[:, S.TORQUE] = 6000 + rng.normal(0, 100, n)
    raw[:, S.MAG_X] = 20000 * np.cos(2 * np.pi * RPM / 60 * t)
    if whirl is not None:
        # backward whirl: the centre precesses at -f_w in the fixed frame; the sensor
        # turns at +f_rot, so there the phasor turns at -(f_w + f_rot)
        f_rot = RPM / 60
        f_w = f_rot * BIT / (HOLE - BIT)
        fs = -(f_w + f_rot) if whirl == "backward" else (f_w - f_rot)
        amp = 8 * G_COUNTS       # median-5 + low-pass pass ~0.76 of it at 214 Hz
        raw[:, S.ACC_X] += amp * np.cos(2 * np.pi * fs * t)
        raw[:, S.ACC_Y] += amp * np.sin(2 * np.pi * fs * t)
    if bounce:
        fb = 3 * RPM / 60                                          # 3 lobes per turn
        raw[:, S.WOB] = np.maximum(wob * (1 + 1.2 * np.sin(2 * np.pi * fb * t)), 0) + rng.normal(0, 100, n)
        raw[:, S.ACC_Z] += 4 * G_COUNTS * np.sin(2 * np.pi * fb * t)
    return np.clip(np.round(raw), -32768, 32767).astype(int)


def test_clean_drilling_is_none_everywhere():
    rng = np.random.default_rng(10)
    fe, feats = _run(_drilling(4 * 1024, rng))
    assert len(feats) == 4
    for f in feats[1:]:
        assert list(f[TF.F_SEV_STICKSLIP:TF.F_SEV_SHOCK + 1]) == [0, 0, 0, 0]
        assert f[TF.F_STATUS] == 0 and f[TF.F_SAT_MASK] == 0
        assert abs(f[TF.F_RPM_MEAN] - 6000) <= 3
        assert abs(f[TF.F_WOB_MEAN] - 8000 * 1000 * 10 / 32768) < 8      # 0.1 N, lab sub (noise 2/LSB rms)
        assert abs(f[TF.F_TORQUE_MEAN] - 6000 * 10 * 100 / 32768) < 3   # 0.01 N*m
        assert f[TF.F_WHIRL_FRAC] < 40 and f[TF.F_WOB_MIN_RATIO] > 200


def test_backward_whirl_rises_forward_whirl_does_not():
    rng = np.random.default_rng(11)
    _, fb = _run(_drilling(3 * 1024, rng, whirl="backward"))
    _, ff = _run(_drilling(3 * 1024, rng, whirl="forward"))
    f_line = RPM / 60 * HOLE / (HOLE - BIT)
    for f in fb[1:]:
        assert abs(-f[TF.F_WHIRL_FREQ] / 16 - f_line) < 0.5
        assert f[TF.F_WHIRL_FRAC] > 200                  # most lateral energy at the line
        assert f[TF.F_LAT_RMS] > 5 * 981 and f[TF.F_SEV_WHIRL] == TF.SEVERE
    for f in ff[1:]:
        assert f[TF.F_WHIRL_FRAC] < 20 and f[TF.F_SEV_WHIRL] == TF.NONE
        assert f[TF.F_LAT_RMS] > 5 * 981                 # same vibration level, other direction


def test_bit_bounce_rises_with_wob_reaching_zero():
    rng = np.random.default_rng(12)
    _, feats = _run(_drilling(3 * 1024, rng, bounce=True))
    for f in feats[1:]:
        assert f[TF.F_WOB_MIN_RATIO] < 20 and f[TF.F_WOB_LOW_FRAC] >= 13
        assert f[TF.F_AX_RMS] > 2 * 981
        assert f[TF.F_SEV_BOUNCE] == TF.SEVERE
    _, off = _run(_drilling(2 * 1024, rng, wob=0, bounce=True))
    assert off[-1][TF.F_STATUS] & TF.ST_OFF_BOTTOM and off[-1][TF.F_SEV_BOUNCE] == TF.NONE


def test_rails_and_lateral_shock():
    rng = np.random.default_rng(13)
    raw = _drilling(2 * 1024, rng)
    raw[1500:1510, S.ACC_X] = 32767                      # clipped lateral shock
    raw[1600, S.WOB] = -32768                            # one rail spike, removed by the median
    fe, feats = _run(raw)
    f = feats[1]
    assert f[TF.F_SAT_MASK] == (1 << S.ACC_X) | (1 << S.WOB) and f[TF.F_SAT_COUNT] == 11
    assert f[TF.F_STATUS] & TF.ST_SATURATED and f[TF.F_SEV_SHOCK] == TF.SEVERE
    assert f[TF.F_LAT_PEAK] > 60 * 981 and f[TF.F_WOB_MIN] > 0
    assert feats[0][TF.F_SAT_MASK] == 0 and feats[0][TF.F_SEV_SHOCK] == TF.NONE
    # every channel at the rails: no exception, outputs inside the small-int range
    raw = np.where((np.arange(2048)[:, None] // 7) % 2, 32767, -32768) * np.ones((1, 13), int)
    fe, feats = _run(raw)
    assert len(feats) == 2 and all(abs(int(v)) < 2 ** 30 for v in feats[-1])
    assert feats[-1][TF.F_SAT_MASK] == (1 << 13) - 1


def test_config_is_checked():
    with pytest.raises(ValueError):
        TP.TxFrontEnd({"window_n": 1000})
    with pytest.raises(ValueError):
        TP.TxFrontEnd({"nonsense": 1})
    with pytest.raises(ValueError):
        TP.TxFrontEnd({"slots": ("acc_q",)})
    fe = TP.TxFrontEnd({"window_n": 2048, "fft_n": 512, "slots": ("wob", "lat", "bend_x")})
    assert len(fe.feat) == TF.F_STATS0 + 3 * TF.N_ST
    assert fe.names[fe.features.index("bend_x", TF.ST_KURT)] == "bend_x_kurt"


# ---------------------------------------------------------------- MicroPython
PARITY = r"""
import gc, sys
from array import array
import tx_pipeline as P
MP = sys.implementation.name == "micropython"
if MP:
    import micropython
fe = P.TxFrontEnd(CONFIG)
raw = array('h', [0] * 13)
seed = 12345
def rnd(n):
    global seed
    seed = (seed * 1103515245 + 12345) & 0x3FFFFFFF
    return (seed >> 7) % n
def fill(k):
    for c in range(13):
        raw[c] = rnd(4001) - 2000 + c * 1500
    ph = k % 40
    raw[0] += 8 * (ph if ph < 20 else 40 - ph) * 40
    raw[5] = 1000 + rnd(200) + (k % 400)
    raw[9] = 8000 + rnd(500) - (6000 if k % 300 < 30 else 0)
    if k % 997 == 0:
        raw[1] = 32767
alloc = 0
locked = True
out = []
W = 2 * CONFIG["window_n"]
for k in range(4 * W):
    fill(k)
    if MP and W <= k < 2 * W:
        gc.collect(); gc.disable(); a0 = gc.mem_alloc()
        micropython.heap_lock()
        try:
            done = fe.step(raw)
        except MemoryError:
            locked = False
            done = False
        micropython.heap_unlock()
        alloc += gc.mem_alloc() - a0
        gc.enable()
    else:
        done = fe.step(raw)
    if done:
        out.append(" ".join(str(v) for v in fe.feat) + " | " + " ".join(str(v) for v in fe.sev))
print("\n".join(out))
print("ALLOC", alloc if MP else 0, locked)
"""


@pytest.mark.micropython
@pytest.mark.parametrize("config", [{"window_n": 512},
                                    {"window_n": 256, "fft_n": 64, "slots": ("lat", "wob", "torque")}])
@pytest.mark.slow
def test_micropython_parity_and_zero_heap_per_sample(config):
    script = "CONFIG = %r\n" % (config,) + PARITY
    a = mp.run_micropython("shorthop_tx", script)
    b = mp.run_cpython("shorthop_tx", script)
    assert a.returncode == 0, a.stderr
    assert b.returncode == 0, b.stderr
    la, lb = a.stdout.splitlines(), b.stdout.splitlines()
    assert len(la) == 5 and la[:-1] == lb[:-1]           # 4 windows, bit-identical
    assert la[-1] == "ALLOC 0 True"                       # window end inside the locked range
    assert len(set(la[:-1])) == 4                         # the windows differ
