"""The host MARG filter (rigloop.downhole.marg, its C build rigloop.downhole.marg_c) and `rigloop orient`:
the C build equals the reference; static and rotating attitudes come back; the
magnetometer only moves azimuth (decoupling); bad input gives status codes, never NaN;
the CLI reads CSV/NPY/Parquet with units and refuses bad input."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from rigloop.downhole import marg as M
from rigloop.downhole import marg_c as C

F_UT, DIP, DEC = 50.0, math.radians(70), math.radians(2)
B_NED = np.array([F_UT * math.cos(DIP) * math.cos(DEC), F_UT * math.cos(DIP) * math.sin(DEC), F_UT * math.sin(DIP)])


def q323(az, inc, tf):
    def qz(a):
        a = math.radians(a)
        return (math.cos(a / 2), 0.0, 0.0, math.sin(a / 2))

    def qy(a):
        a = math.radians(a)
        return (math.cos(a / 2), 0.0, math.sin(a / 2), 0.0)
    return M.qmul(M.qmul(qz(az), qy(inc)), qz(tf))


def conj(q):
    return (q[0], -q[1], -q[2], -q[3])


def synth(n, fs, az, inc, tf0, rpm=0.0, mag_bias=(0.0, 0.0, 0.0), noise=0.0, seed=0):
    """Sensor readings of a tool at a fixed axis direction turning at rpm about its axis."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    w = rpm / 60 * 2 * math.pi
    acc, mag, q = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 4))
    for k in range(n):
        qk = q323(az, inc, (tf0 + math.degrees(w * t[k])) % 360)
        q[k] = qk
        acc[k] = M.rotate(conj(qk), (0.0, 0.0, -M.G))
        mag[k] = np.array(M.rotate(conj(qk), tuple(B_NED))) + np.asarray(mag_bias)
    gyro = np.tile([0.0, 0.0, w], (n, 1))
    if noise:
        acc += rng.normal(0, noise, acc.shape)
        gyro += rng.normal(0, noise * 0.01, gyro.shape)
        mag += rng.normal(0, noise * 0.3, mag.shape)
    return t, gyro, acc, mag, q


def angdiff(a, b):
    return (np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0


@pytest.mark.parametrize("frame", ["ned", "enu"])
def test_c_build_equals_the_reference_with_bad_samples(frame):
    rng = np.random.default_rng(2)
    n = 3000
    t = np.arange(n) / 1000.0
    g = rng.normal(0, 0.3, (n, 3))
    a = np.column_stack([0 * t, 0 * t, -9.81 + 0 * t]) + rng.normal(0, 0.5, (n, 3))
    m = np.column_stack([17 + 0 * t, 0 * t, 47 + 0 * t]) + rng.normal(0, 0.3, (n, 3))
    t[100] = t[99]                 # repeated
    t[200] = t[199] - 0.001        # backwards
    t[2000:] += 0.05               # a gap
    a[400] = np.nan
    m[500] = [200, 0, 0]           # far from the field
    g[600] = np.nan
    s = M.MargSettings(frame=frame)
    q1, s1 = M.run_reference(t, g, a, m, s)
    q2, s2, _ = C.run(t, g, a, m, s)
    assert np.array_equal(q1, q2) and np.array_equal(s1, s2)
    assert {M.REPEATED_T, M.NEG_DT, M.BIG_DT, M.ACC_BAD, M.MAG_FAR, M.GYRO_BAD} <= set(s1.tolist())
    assert np.isfinite(q2).all()
    e1 = np.array([M.euler_323(tuple(q), frame == "ned") for q in q1[::37]])
    assert np.allclose(e1, C.euler(q2[::37], frame == "ned"), atol=1e-9)


@pytest.mark.parametrize("az,inc,tf", [(60, 30, 10), (200, 85, 300), (10, 120, 45), (0, 0.0, 0), (330, 5, 170)])
def test_static_attitudes_come_back(az, inc, tf):
    t, g, a, m, q = synth(500, 1000.0, az, inc, tf)
    qq, st, _ = C.run(t, g, a, m)
    i, A, T = C.euler(qq[-1:])[0]
    assert st[-1] == 0
    assert abs(i - inc) < 1e-6
    if inc > 0.05:
        assert abs(angdiff(A, az - math.degrees(DEC))) < 1e-6          # magnetic azimuth
        assert abs(angdiff(T, tf)) < 1e-6
    else:
        # vertical: the azimuth is 0 and the heading is in the toolface
        assert A == 0.0 and abs(angdiff(T, tf + az - math.degrees(DEC))) < 1e-6


def test_rotating_tool_tracks_toolface_and_mag_only_moves_azimuth():
    # 150 rpm at 40 deg inclination for 10 s at 1 kHz, with sensor noise
    args = (10_000, 1000.0, 120.0, 40.0, 0.0)
    t, g, a, m, q = synth(*args, rpm=150.0, noise=0.3, seed=3)
    t2, g2, a2, m2, _ = synth(*args, rpm=150.0, noise=0.3, seed=3, mag_bias=(10.0, -4.0, 3.0))
    tru = C.euler(q)
    e0 = C.euler(C.run(t, g, a, m)[0])
    e1 = C.euler(C.run(t2, g2, a2, m2)[0])
    k = slice(2000, None)
    rms = lambda d: float(np.sqrt(np.mean(d ** 2)))   # noqa: E731
    inc0, tf0 = rms(e0[k, 0] - tru[k, 0]), rms(angdiff(e0[k, 2], tru[k, 2]))
    inc1, tf1 = rms(e1[k, 0] - tru[k, 0]), rms(angdiff(e1[k, 2], tru[k, 2]))
    assert inc0 < 0.5 and tf0 < 2.0
    assert abs(inc1 - inc0) < 0.2 and abs(tf1 - tf0) < 0.2            # decoupling
    az0 = rms(angdiff(e0[k, 1], tru[k, 1] - math.degrees(DEC)))
    az1 = rms(angdiff(e1[k, 1], tru[k, 1] - math.degrees(DEC)))
    assert az0 < 1.0 and az1 > 3 * az0                                 # interference shows in azimuth only


def test_gyro_bias_is_estimated_on_a_still_tool():
    t, g, a, m, q = synth(20_000, 1000.0, 30.0, 10.0, 0.0)
    g = g + np.array([0.01, -0.02, 0.015])
    _, _, b = C.run(t, g, a, m)
    assert np.allclose(b, [0.01, -0.02, 0.015], atol=2e-3)
    s = M.MargSettings(bias_estimation=False)
    assert np.all(C.run(t, g, a, m, s)[2] == 0)


def test_bad_settings_are_refused():
    for kw in ({"frame": "xyz"}, {"acc_gain": 2.0}, {"adaptive_thresholds": (0.2, 0.1)}, {"big_dt": 0.0},
               {"lerp_threshold": 1.0}):
        with pytest.raises(ValueError):
            M.MargSettings(**kw).check()


# ---------------------------------------------------------------- CLI
def rigloop(*args):
    return subprocess.run([sys.executable, "-m", "rigloop.cli", *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("imu")
    t, g, a, m, q = synth(3000, 1000.0, 75.0, 35.0, 20.0, rpm=60.0)
    np.save(d / "imu.npy", np.column_stack([t, g, a, m]))
    hdr = "t,wx,wy,wz,fx,fy,fz,bx,by,bz"
    # CSV in deg/s, g and nT
    np.savetxt(d / "imu.csv", np.column_stack([t, np.degrees(g), a / M.G, m * 1000]), delimiter=",",
               header=hdr, comments="")
    import pyarrow as pa
    import pyarrow.parquet as pq
    cols = dict(zip(hdr.split(","), np.column_stack([t, g, a, m]).T))
    pq.write_table(pa.table(cols), d / "imu.parquet")
    return d, C.euler(q)


@pytest.mark.slow
def test_cli_npy_csv_parquet_agree_and_write_the_csv(logs):
    d, tru = logs
    p1 = rigloop("orient", d / "imu.npy", "--time", 0, "--gyro", "1,2,3", "--acc", "4,5,6", "--mag", "7,8,9",
                 "--out", d / "o.csv", "--declination", 2, "--json")
    assert p1.returncode == 0, p1.stderr
    r1 = json.loads(p1.stdout)
    p2 = rigloop("orient", d / "imu.csv", "--time", "t", "--gyro", "wx,wy,wz", "--acc", "fx,fy,fz",
                 "--mag", "bx,by,bz", "--gyro-unit", "deg/s", "--acc-unit", "g", "--mag-unit", "nT",
                 "--declination", 2, "--json")
    p3 = rigloop("orient", d / "imu.parquet", "--rate", 1000, "--gyro", "wx,wy,wz", "--acc", "fx,fy,fz",
                 "--mag", "bx,by,bz", "--declination", 2, "--json")
    r2, r3 = json.loads(p2.stdout), json.loads(p3.stdout)
    for r in (r2, r3):
        for k in ("inclination_deg", "azimuth_deg", "toolface_deg"):
            assert abs(angdiff(r["final"][k], r1["final"][k])) < 1e-3, k
    assert r1["samples"] == 3000 and r1["status"] == {"ok": 3000} and r1["azimuth_reference"] == "true north"
    out = np.genfromtxt(d / "o.csv", delimiter=",", names=True)
    assert out.dtype.names == ("t", "qw", "qx", "qy", "qz", "inclination_deg", "azimuth_deg", "toolface_deg")
    assert abs(out["inclination_deg"][-1] - tru[-1, 0]) < 0.1
    assert abs(angdiff(out["azimuth_deg"][-1], tru[-1, 1])) < 0.5
    assert abs(angdiff(out["toolface_deg"][-1], tru[-1, 2])) < 1.0


@pytest.mark.parametrize("args,msg", [
    (["--gyro", "1,2", "--acc", "4,5,6", "--rate", "1000"], "three columns"),
    (["--gyro", "1,2,3", "--acc", "4,5,60", "--rate", "1000"], "out of range"),
    (["--gyro", "1,2,3", "--acc", "4,5,6"], "--time COL or --rate"),
    (["--gyro", "a,b,c", "--acc", "4,5,6", "--rate", "1000"], "by index"),
    (["--gyro", "1,2,3", "--acc", "4,5,6", "--rate", "1000", "--acc-gain", "3"], "acc_gain"),
])
@pytest.mark.slow
def test_cli_bad_input_exits_2(logs, args, msg):
    d, _ = logs
    p = rigloop("orient", d / "imu.npy", *args)
    assert p.returncode == 2 and msg in p.stderr and "Traceback" not in p.stderr


def test_cli_missing_csv_column_names_the_columns(logs):
    d, _ = logs
    p = rigloop("orient", d / "imu.csv", "--time", "t", "--gyro", "wx,wy,nope", "--acc", "fx,fy,fz", "--rate", 1000)
    assert p.returncode == 2 and "'nope'" in p.stderr and "wx" in p.stderr


def test_cli_unsorted_and_gappy_log_reports_codes_not_nan(tmp_path):
    t, g, a, m, _ = synth(2000, 1000.0, 10.0, 20.0, 0.0)
    t = t.copy()
    t[500], t[501] = t[501], t[500]          # swapped pair
    t[1500:] += 1.0                          # a 1 s gap
    a[800:810] = 0.0                         # dead accelerometer
    np.save(tmp_path / "bad.npy", np.column_stack([t, g, a, m]))
    p = rigloop("orient", tmp_path / "bad.npy", "--time", 0, "--gyro", "1,2,3", "--acc", "4,5,6", "--mag", "7,8,9",
                "--out", tmp_path / "o.csv", "--json")
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert r["status_codes"]["-200"] >= 1 and r["status_codes"]["-201"] == 1 and r["status_codes"]["-300"] == 10
    out = np.genfromtxt(tmp_path / "o.csv", delimiter=",", skip_header=1)
    assert np.isfinite(out).all()
    assert abs(out[-1, 5] - 20.0) < 0.01                     # re-initialised after the gap


@pytest.mark.slow
def test_drill_plan_accuracy_meets_the_criteria(capsys):
    """The documented accuracy command on a short drill plan: inclination <= 0.5 deg,
    toolface <= 2 deg while rotating at 150 rpm, azimuth <= 1 deg without interference,
    and 10 uT of interference moves inclination/toolface RMSE by < 0.2 deg."""
    import importlib.util
    from pathlib import Path
    f = Path(__file__).resolve().parents[1] / "examples" / "orientation_accuracy.py"
    spec = importlib.util.spec_from_file_location("orientation_accuracy", f)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rc = mod.main(["--minutes", "4", "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert rc == 0 and rep["ok"], rep["checks"]
    assert rep["no_interference"]["samples_scored"] > 100_000
    # the interference is real: it moves the azimuth a lot
    assert rep["interference_10ut"]["azimuth_rmse_deg"] > 5 * rep["no_interference"]["azimuth_rmse_deg"]


def test_centripetal_compensation_for_an_off_axis_accelerometer():
    """A tool turning at 600 rpm with its accelerometer 5 mm off the axis reads 2 g of
    centripetal acceleration: the adaptive gain shuts the accelerometer out and the
    inclination drifts, unless sensor_radius_m adds it back (C and Python agree)."""
    t, g, a, m, q = synth(6000, 1000.0, 30.0, 25.0, 0.0, rpm=600.0)
    r = 0.005
    a = a.copy()
    a[:, 0] -= g[:, 2] ** 2 * r                        # what an off-axis sensor reads
    s = M.MargSettings(sensor_radius_m=r)
    q1, s1, _ = C.run(t, g, a, m, s)
    q2, s2 = M.run_reference(t[:500], g[:500], a[:500], m[:500], s)
    assert np.array_equal(q1[:500], q2) and np.array_equal(s1[:500], s2)
    tru = C.euler(q)
    good = C.euler(q1)
    assert np.abs(good[1000:, 0] - tru[1000:, 0]).max() < 0.2
    bad = C.euler(C.run(t, g, a, m)[0])                 # no compensation: initialised wrong, never corrected
    assert np.abs(bad[1000:, 0] - tru[1000:, 0]).max() > 1.0
