"""The transmitter's fixed-point orientation filter (firmware/shorthop_tx/tx_orient.py)
against its specification, the float MARG filter of rigloop.downhole.marg, on the same
quantised inputs; time-step codes, reset, bias estimation, garbage input, the
information package, and CPython/MicroPython parity with a heap check.

Inputs: attitudes simulated in SI (R = Rz(azimuth) Ry(inclination) Rz(toolface),
sensor z down the tool axis), gyro = the mean body rate over each sample interval,
specific force and field in the sensor frame, seeded noise, then the tx_sensors
counts (acc 64 g, gyro 2000 / 2000 / 12000 deg/s, mag 100 uT full scale, int16).
The host filter gets exactly these counts times the same scales.

Tolerances (degrees; az is undefined at the vertical, so the scenarios are tilted):

* per-sample firmware (nsum 1, the host's algorithm step for step, the host given
  the firmware's quantised gains): inc, tf 0.05, az 0.1 over the whole run.  The
  difference is the Q14 resolution of the correction vectors (6e-5 rad) and the
  Q14 initial attitude; measured 0.01-0.02.
* the firmware as the tx runs it (nsum 8: 250 Hz on the block sums, per-update gains
  1 - (1 - g)**8) against the host at 2 kHz (after 1.5 s: the host's own start
  transient) and against the true attitude (after 0.5 s): inc, tf 0.2, az 0.5 (the
  issue's numbers).  The block adds the mean-to-end lag compensation's
  first-order error and the different noise averaging; measured below 0.07 at
  150 rpm.
"""
import binascii
import math

import numpy as np
import pytest

from rigloop.downhole import marg as M
from rigloop.downhole import marg_c
from rigloop.firmware_tools import mp
from rigloop.firmware_tools import paths

import sys

for _d in paths.target_dirs("shorthop_tx"):
    if str(_d) not in sys.path:
        sys.path.insert(0, str(_d))

import tx_orient as O  # noqa: E402

G = 9.80665
FS = 2000
KA = 64 * G / 32768
KGXY = math.radians(2000) / 32768
KGZ = math.radians(12000) / 32768
KM = 100.0 / 32768
B_EARTH = (22.0, 0.0, 42.0)          # uT, NED, no declination: azimuth is true north


def _qmul(a, b):
    return np.array(M.qmul(a, b))


def _qax(axis, ang):
    q = np.zeros(4)
    q[0] = math.cos(ang / 2)
    q[1:] = np.array(axis) * math.sin(ang / 2)
    return q


def attitude(inc, az, tf):
    return _qmul(_qmul(_qax((0, 0, 1), az), _qax((0, 1, 0), inc)), _qax((0, 0, 1), tf))


def simulate(n, inc_f, az_f, tf_f, seed, bias=(0, 0, 0), noise=(1.5, 0.7, 4.0)):
    """Counts (n, 9) int and the true attitudes (n, 4) at the sample times."""
    rng = np.random.default_rng(seed)
    t = np.arange(n + 1) / FS
    qs = np.array([attitude(inc_f(x), az_f(x), tf_f(x)) for x in t])
    raw = np.zeros((n, 9))
    for k in range(n):
        d = _qmul(qs[k] * (1, -1, -1, -1), qs[k + 1])
        if d[0] < 0:
            d = -d
        sn = np.linalg.norm(d[1:])
        w = (d[1:] / sn if sn else d[1:]) * 2 * math.atan2(sn, d[0]) * FS
        qc = qs[k + 1] * (1, -1, -1, -1)
        raw[k, 0:3] = np.array(M.rotate(qc, (0, 0, -G))) / KA
        raw[k, 3:6] = np.array([w[0] / KGXY, w[1] / KGXY, w[2] / KGZ]) + np.array(bias)
        raw[k, 6:9] = np.array(M.rotate(qc, B_EARTH)) / KM
    raw += np.repeat(noise, 3) * rng.standard_normal((n, 9))
    return np.clip(np.round(raw), -32768, 32767).astype(np.int64), qs[1:]


def host_run(raw, s):
    gyro = np.column_stack([raw[:, 3] * KGXY, raw[:, 4] * KGXY, raw[:, 5] * KGZ])
    q, st, bias = marg_c.run(np.arange(len(raw)) / FS, gyro, raw[:, 0:3] * KA, raw[:, 6:9] * KM, s)
    return q, st, bias


def host_settings(o=None):
    """The host's defaults; with ``o`` (a per-sample firmware filter) its quantised gains."""
    s = M.MargSettings(acc_range=32767 * KA)
    if o is not None:
        s.acc_gain = o.a16 / 65536
        s.mag_gain = o.b16 / 65536
        s.bias_gain = o.gb20 / 2 ** 20
    return s


def angdiff(a, b):
    return (np.asarray(a, dtype=float) - np.asarray(b, dtype=float) + 180.0) % 360.0 - 180.0


SCENARIOS = {
    # static tilted tool
    "static": (12000, lambda t: math.radians(30), lambda t: math.radians(120), lambda t: math.radians(45)),
    # rotating at 150 rpm about its axis at 30 deg inclination
    "rotating": (12000, lambda t: math.radians(30), lambda t: math.radians(200), lambda t: 2 * math.pi * 2.5 * t),
    # a slow build: 20 -> 28 deg at 2 deg/s, turning at 60 rpm, azimuth 75 deg
    "build": (12000, lambda t: math.radians(20 + 2 * t), lambda t: math.radians(75), lambda t: 2 * math.pi * t),
}


def run_fw(o, raw, nsum):
    """Feed the firmware; (indices of the updates, angles (m, 3) in deg, codes)."""
    idx, ang, codes = [], [], []
    if nsum == 1:
        v = o.v
        for k in range(len(raw)):
            for i in range(9):
                v[i] = int(raw[k, i])
            v[9] = 0
            codes.append(o.update(v, 500))
            o.angles()
            idx.append(k)
            ang.append((o.inc_cd / 100, o.az_cd / 100, o.tf_cd / 100))
    else:
        row = [0] * 13
        for k in range(len(raw)):
            row[0:9] = [int(x) for x in raw[k]]
            if o.add(row):
                o.angles()
                idx.append(k)
                codes.append(o.status)
                ang.append((o.inc_cd / 100, o.az_cd / 100, o.tf_cd / 100))
    return np.array(idx), np.array(ang), np.array(codes)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
@pytest.mark.slow
def test_per_sample_filter_is_the_host_algorithm(name):
    n, fi, fa, ft = SCENARIOS[name]
    raw, _ = simulate(n, fi, fa, ft, seed=11)
    o = O.Orient({"nsum": 1, "rot_comp": False, "lag_comp": False})
    qh, sth, _ = host_run(raw, host_settings(o))
    eh = marg_c.euler(qh)
    idx, ang, codes = run_fw(o, raw, 1)
    assert (codes == sth).all()
    d = np.abs(np.column_stack([angdiff(ang[:, i], eh[idx, i]) for i in range(3)]))
    assert d[:, 0].max() < 0.05, d[:, 0].max()
    assert d[:, 2].max() < 0.05, d[:, 2].max()
    assert d[:, 1].max() < 0.1, d[:, 1].max()


@pytest.mark.parametrize("name", sorted(SCENARIOS))
@pytest.mark.slow
def test_block_filter_agrees_with_host_at_2khz_and_truth(name):
    n, fi, fa, ft = SCENARIOS[name]
    raw, qt = simulate(n, fi, fa, ft, seed=5)
    qh, _, _ = host_run(raw, host_settings())
    eh = marg_c.euler(qh)
    et = marg_c.euler(qt)
    o = O.Orient()                        # the tx configuration: nsum 8
    idx, ang, codes = run_fw(o, raw, 8)
    assert (codes == 0).all()
    # against the truth after 2.5 s and the host after 3 s: both start from noisy
    # samples and settle with the accelerometer gain's time constant (0.001 per sample
    # at 2 kHz: 0.5 s), so about five of them pass first
    for ref, t0 in ((et, 5 * FS // 2), (eh, 3 * FS)):
        m = idx >= t0
        d = np.abs(np.column_stack([angdiff(ang[m, i], ref[idx[m], i]) for i in range(3)]))
        assert d[:, 0].max() < 0.2, d[:, 0].max()
        assert d[:, 2].max() < 0.2, d[:, 2].max()
        assert d[:, 1].max() < 0.5, d[:, 1].max()


@pytest.mark.slow
def test_block_compensations_matter_at_speed():
    """Control: without the lag and tan(h) compensations the block filter's toolface
    lags the host's by degrees at 150 rpm, so the agreement above is their doing."""
    n, fi, fa, ft = SCENARIOS["rotating"]
    raw, _ = simulate(n, fi, fa, ft, seed=5)
    eh = marg_c.euler(host_run(raw, host_settings())[0])
    o = O.Orient({"lag_comp": False, "rot_comp": False})
    idx, ang, _ = run_fw(o, raw, 8)
    m = idx >= FS // 2
    assert np.abs(angdiff(ang[m, 2], eh[idx[m], 2])).max() > 1.0


def _block(ax=0, ay=0, az=-512, gx=0, gy=0, gz=0, mx=7000, my=0, mz=13000, fl=0, n=8):
    v = O.Orient().v
    for i, x in enumerate((ax, ay, az, gx, gy, gz, mx, my, mz)):
        v[i] = x * n
    v[9] = fl
    return v


def test_time_step_codes():
    o = O.Orient()
    v = _block(ax=100)
    assert o.update(v, 4000) == O.OK and o.init
    q0 = (o.qw, o.qx, o.qy, o.qz)
    v2 = _block(ax=-150, gz=300)
    assert o.update(v2, -1) == O.NEG_DT and o.status == O.NEG_DT
    assert (o.qw, o.qx, o.qy, o.qz) == q0           # skipped, output held
    assert o.update(v2, 0) == O.REPEATED_T
    assert (o.qw, o.qx, o.qy, o.qz) == q0
    assert o.update(v2, 4000) == O.OK
    assert (o.qw, o.qx, o.qy, o.qz) != q0
    # a gap: re-initialised from this sample's acc/mag, as a fresh filter would be
    v3 = _block(ax=200, ay=-90, mx=5000, my=3000)
    assert o.update(v3, 10001) == O.BIG_DT
    f = O.Orient()
    f.update(_block(ax=200, ay=-90, mx=5000, my=3000), 4000)
    assert (o.qw, o.qx, o.qy, o.qz) == (f.qw, f.qx, f.qy, f.qz)
    assert o.update(v3, 10000) == O.OK               # big_dt itself is fine


def test_reset_starts_over():
    o = O.Orient()
    for _ in range(300):
        o.update(_block(ax=100, gx=3, gz=2000), 4000)
    assert o.init
    o.reset()
    assert not o.init and list(o.bias) == [0, 0, 0] and o.still == 0 and o.mag_ref == 0
    # a repeated or negative step right after a reset is no error: there is no time base
    assert o.update(_block(ax=-80, my=2000), 0) == O.OK
    f = O.Orient()
    f.update(_block(ax=-80, my=2000), 4000)
    assert (o.qw, o.qx, o.qy, o.qz) == (f.qw, f.qx, f.qy, f.qz)


def test_sensor_status_codes():
    o = O.Orient()
    assert o.update(_block(ax=0, ay=0, az=0), 4000) == O.ACC_BAD and not o.init
    assert o.update(_block(fl=O.FL_ACC), 4000) == O.ACC_BAD and not o.init
    assert o.update(_block(), 4000) == O.OK and o.init
    assert o.update(_block(fl=O.FL_ACC), 4000) == O.ACC_BAD
    assert o.update(_block(fl=O.FL_GYRO), 4000) == O.GYRO_BAD
    assert o.update(_block(mx=0, my=0, mz=0), 4000) == O.MAG_BAD
    assert o.update(_block(fl=O.FL_MAG), 4000) == O.MAG_BAD
    assert o.update(_block(mx=14000, mz=26000), 4000) == O.MAG_FAR       # |m| x 2
    assert o.update(_block(fl=O.FL_GYRO | O.FL_ACC), 4000) == O.GYRO_BAD  # first code wins


def test_rails_in_add_set_the_flags():
    o = O.Orient({"nsum": 2})
    row = [0, 0, -512, 0, 0, 0, 7000, 0, 13000] + [0] * 4
    assert not o.add(row)
    assert o.add(row) and o.status == O.OK
    row[4] = 32767
    o.add(row)
    row[4] = 0
    assert o.add(row) and o.status == O.GYRO_BAD
    row[2] = -32768
    o.add(row)
    o.add(row)
    assert o.status == O.ACC_BAD


@pytest.mark.slow
def test_bias_estimation_converges_while_still():
    bias = (8.0, -6.0, 1.0)     # counts: |b| = 0.0125 rad/s, below still_rate (0.02) as it must be
    raw, _ = simulate(40000, lambda t: math.radians(25), lambda t: math.radians(60),
                      lambda t: math.radians(10), seed=3, bias=bias, noise=(1.0, 0.5, 3.0))
    o = O.Orient()
    run_fw(o, raw, 8)
    b = np.array(list(o.bias)) / 65536
    assert np.abs(b - bias).max() < 0.5, b
    _, _, bh = host_run(raw, host_settings())
    bh_counts = bh / np.array([KGXY, KGXY, KGZ])
    assert np.abs(b - bh_counts).max() < 0.3, (b, bh_counts)
    # a turning tool is not still: no bias learnt
    raw2, _ = simulate(8000, lambda t: math.radians(25), lambda t: math.radians(60),
                       lambda t: 2 * math.pi * t, seed=4, bias=bias)
    o2 = O.Orient()
    run_fw(o2, raw2, 8)
    assert list(o2.bias) == [0, 0, 0]


@pytest.mark.slow
def test_garbage_never_raises_and_stays_in_range():
    rng = np.random.default_rng(2024)
    o = O.Orient()
    row = [0] * 13
    special = (-32768, 32767, 0, 1, -1)
    for k in range(20000):
        mode = (k // 400) % 4
        if mode == 0:
            vals = rng.integers(-32768, 32768, 9)
        elif mode == 1:
            vals = rng.choice(special, 9)
        elif mode == 2:
            vals = np.zeros(9, dtype=int)
        else:
            vals = rng.integers(-40, 40, 9) * rng.choice((1, 800), 9)
        row[0:9] = [int(x) for x in np.clip(vals, -32768, 32767)]
        if o.add(row):
            o.angles()
            assert o.status in O_CODES
            assert 0 <= o.inc_cd <= 18000 and 0 <= o.az_cd < 36000 and 0 <= o.tf_cd < 36000
            n2 = (o.qw ** 2 + o.qx ** 2 + o.qy ** 2 + o.qz ** 2) / 2.0 ** 56
            assert abs(n2 - 1) < 1e-3
            for x in (o.qw, o.qx, o.qy, o.qz):
                assert abs(x) < 2 ** 29
    # with dt garbage too
    for dt in (-5, 0, 1, 7, 16000, 16001, 2 ** 29):
        o.update(_block(ax=int(rng.integers(-300, 300))), dt)
        assert o.status in O_CODES


O_CODES = (O.OK, O.NEG_DT, O.BIG_DT, O.REPEATED_T, O.ACC_BAD, O.MAG_BAD, O.MAG_FAR, O.GYRO_BAD)


def test_config_is_checked():
    for bad in ({"nsum": 3}, {"nsum": 32}, {"acc_gain_ppm": 200000}, {"big_dt_us": 20000},
                {"lerp_ppm": 0}, {"what": 1}):
        with pytest.raises(ValueError):
            O.Orient(bad)


def test_information_package_carries_inclination_and_toolface():
    import canpack
    import sh_msgs as S
    from tx_app import ST_NO_ORIENTATION, TxSub

    raw, qt = simulate(1100, lambda t: math.radians(40), lambda t: math.radians(100),
                       lambda t: math.radians(250), seed=8)
    tx = TxSub()
    row = [0] * 13
    got = False
    for k in range(len(raw)):
        row[0:9] = [int(x) for x in raw[k]]
        row[9] = 5900
        row[10] = 4000
        if tx.step(row):
            got = True
            break
    assert got
    b = tx.pl_info
    assert not canpack.getsig(b, S.INFO_STATUS) & ST_NO_ORIENTATION
    assert abs(canpack.getsig(b, S.INCLINATION) / 100 - 40) < 0.3
    assert abs(angdiff(canpack.getsig(b, S.TOOLFACE) / 100, 250)) < 0.3
    assert canpack.getsig(b, S.ORIENT_STATUS) == 0


def test_package_says_no_orientation_without_acc():
    import canpack
    import sh_msgs as S
    from tx_app import ST_NO_ORIENTATION, TxSub

    tx = TxSub()
    row = [0] * 13
    row[6] = 7000
    while not tx.step(row):
        pass
    b = tx.pl_info
    assert canpack.getsig(b, S.INFO_STATUS) & ST_NO_ORIENTATION
    assert canpack.getsig(b, S.INCLINATION) == 65535 and canpack.getsig(b, S.TOOLFACE) == 65535
    assert canpack.getsig(b, S.ORIENT_STATUS) == O.ACC_BAD


# ---------------------------------------------------------------- MicroPython
MP_SCRIPT = r"""
import gc, array, binascii
import tx_orient as O
try:
    import micropython
    MP = True
except ImportError:
    MP = False
RAW = array.array("h", binascii.a2b_base64(B64))
N = len(RAW) // 9
o = O.Orient()
row = array.array("h", [0] * 13)
out = []
for k in range(N):
    for i in range(9):
        row[i] = RAW[k * 9 + i]
    if o.add(row):
        o.angles()
        print(k, o.qw, o.qx, o.qy, o.qz, o.inc_cd, o.az_cd, o.tf_cd, o.status,
              o.bias[0], o.bias[1], o.bias[2], o.still)
p = O.Orient({"nsum": 1, "rot_comp": False, "lag_comp": False})
v = p.v
for k in range(0, N, 3):
    for i in range(9):
        v[i] = RAW[k * 9 + i]
    v[9] = 0
    c = p.update(v, 500 if k % 701 else (k % 5) * 6000 - 6000)
    if k % 30 == 0:
        p.angles()
        print("p", k, p.qw, p.qx, p.qy, p.qz, p.inc_cd, p.az_cd, p.tf_cd, c)

def locked(n, add, ang, row, res):
    for k in range(n):
        b = (k % N) * 9
        for i in range(9):
            row[i] = RAW[b + i]
        if add(row):
            ang()
            res[0] ^= o.qw ^ o.qx ^ o.qy ^ o.qz ^ o.inc_cd ^ o.tf_cd ^ o.status

def measure():
    # inside a function: no global name is created (a dict growing) while measuring
    res = array.array("i", [0])
    add = o.add                      # bound methods before the lock
    ang = o.angles
    r = "ok"
    gc.collect()
    gc.disable()
    a0 = gc.mem_alloc()
    micropython.heap_lock()
    try:
        locked(2000, add, ang, row, res)
    except MemoryError:
        r = "alloc"
    finally:
        micropython.heap_unlock()
    d = gc.mem_alloc() - a0
    gc.enable()
    print("HEAP", d, r)

if MP:
    measure()
"""


@pytest.mark.micropython
@pytest.mark.slow
def test_micropython_bit_identical_and_allocation_free():
    # a rotating tilted tool with rails, zeros and a gap sprinkled in
    raw, _ = simulate(3000, lambda t: math.radians(35 + 3 * t), lambda t: math.radians(290),
                      lambda t: 2 * math.pi * 2.5 * t, seed=21, bias=(4, -3, 2))
    raw[1000:1020, 0:3] = 0
    raw[1500, 2] = -32768
    raw[1904:1920, 6:9] = 0                      # two whole blocks: -301 (part of a block: -302)
    raw[2300, 4] = 32767
    raw[2500:2540] = 0
    b64 = binascii.b2a_base64(raw.astype("<i2").tobytes()).strip()
    script = "B64 = %r\n" % b64 + MP_SCRIPT       # (a command-line argument: < 128 KB)
    a = mp.run_micropython("shorthop_tx", script)
    b = mp.run_cpython("shorthop_tx", script)
    assert a.returncode == 0, a.stderr
    assert b.returncode == 0, b.stderr
    la = a.stdout.splitlines()
    heap = [x for x in la if x.startswith("HEAP")]
    la = [x for x in la if not x.startswith("HEAP")]
    assert la == b.stdout.splitlines()
    assert len(la) > 400
    codes = {int(x.split()[8]) for x in la if not x.startswith("p")}
    assert {0, O.ACC_BAD, O.MAG_BAD, O.GYRO_BAD} <= codes
    assert heap == ["HEAP 0 ok"], heap


@pytest.mark.slow
def test_off_axis_accelerometer_is_compensated_like_the_host():
    """An accelerometer 5 mm off the axis on a bit at 600 rpm reads 2 g of centripetal
    acceleration along x: with sensor_radius_um the firmware adds it back (as the host
    does with sensor_radius_m) and keeps the inclination; without, it loses it."""
    r = 0.005
    raw, qt = simulate(12000, lambda t: math.radians(25), lambda t: math.radians(60),
                       lambda t: 2 * math.pi * 10 * t, seed=9)
    raw = raw.copy()
    raw[:, 0] -= np.round((raw[:, 5] * KGZ) ** 2 * r / KA).astype(raw.dtype)   # what the off-axis sensor reads
    et = marg_c.euler(qt)
    s = host_settings()
    s.sensor_radius_m = r
    eh = marg_c.euler(host_run(raw, s)[0])
    idx, ang, codes = run_fw(O.Orient({"sensor_radius_um": 5000}), raw, 8)
    m = idx >= 3 * FS
    assert np.abs(ang[m, 0] - et[idx[m], 0]).max() < 0.3
    assert np.abs(ang[m, 0] - eh[idx[m], 0]).max() < 0.3
    idx0, ang0, _ = run_fw(O.Orient(), raw, 8)
    assert np.abs(ang0[idx0 >= 3 * FS, 0] - et[idx0[idx0 >= 3 * FS], 0]).max() > 1.0


def test_sensor_radius_out_of_range_is_refused():
    with pytest.raises(ValueError, match="sensor_radius_um"):
        O.Orient({"sensor_radius_um": 200000})
