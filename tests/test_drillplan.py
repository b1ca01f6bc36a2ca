"""Drill-plan kinematic simulator (``rigloop_hil.drillplan``):

- segments end at the planned measured depths, connections every stand, stationary;
- sliding builds at the dogleg rate towards the toolface (build, turn right/left, drop),
  the trajectory is the exact arc; rotary walk turns the right way;
- a still tool reads gravity and the earth field (vertical and horizontal);
- integrating the gyro from q_true[0] reproduces q_true;
- the 3-2-3 Euler helpers round-trip (random, near vertical, near 180, wrap);
- interference shifts the magnetometer by exactly the set vector;
- NPY / CSV column orders; seeded reproducibility; bad plans raise naming the segment.

Seeded; nothing reads a clock.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rigloop_hil import drillplan as D
from rigloop_hil.drillplan import NO_VIBRATION, DrillPlan

STAND = 90 * D.FT
DLS = 5.0                       # deg / 30 m (DrillParams default)
KAPPA = math.radians(DLS) / 30.0


def axis(az, inc):
    a, i = np.radians(az), np.radians(inc)
    return np.stack((np.sin(i) * np.cos(a), np.sin(i) * np.sin(a), np.cos(i)), axis=-1)


def angle_between_q(q1, q2):
    """Rotation angle (deg) between attitudes, sign-blind, accurate near 0."""
    d = D.quat_mul(D.quat_conj(q1), q2)
    return np.degrees(2 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0])))


@pytest.fixture(scope="module")
def thesis_run():
    """The thesis plan (rotate 90 ft, slide 15 deg at toolface 45, rotate 90 ft, hold), ideal
    sensors, 10 Hz (the plan takes about 10 h)."""
    plan = DrillPlan().rotate(90).slide(15, 45).rotate(90).hold()
    return plan.simulate(40000.0, fs_hz=10.0, sensors="ideal", vibration=NO_VIBRATION)


# ============================================================================ plan execution
def test_segments_end_at_planned_depths(thesis_run):
    r = thesis_run
    segs = r.segments()
    assert [s["kind"] for s in segs] == ["rotate", "slide", "rotate", "hold"]
    slide_len = 15.0 / DLS * 30.0
    expect = [STAND, STAND + slide_len, 2 * STAND + slide_len, 2 * STAND + slide_len]
    for s, e in zip(segs, expect):
        assert s["md_end"] == pytest.approx(e, abs=1e-6)
    # per sample: mode changes where the plan says (within one sample of travel)
    mode = r.mode
    step = 30.0 / 3600 / r.fs_hz + 1e-9          # < 30 m/h: one sample's travel
    first_slide = np.argmax(mode == "slide")
    assert r.md_m[first_slide] == pytest.approx(STAND, abs=step)
    last_slide = len(mode) - 1 - np.argmax(mode[::-1] == "slide")
    assert r.md_m[last_slide] == pytest.approx(STAND + slide_len, abs=step)
    assert set(mode[r.md_m < STAND - 1e-6]) <= {"rotate"}
    assert mode[-1] == "hold" and r.md_m[-1] == pytest.approx(expect[-1])
    # the slide is preceded by the string turning to the toolface, off bottom
    i_or = np.flatnonzero(mode == "orient")
    assert i_or.size and np.ptp(r.md_m[i_or]) == 0.0
    assert r.t[-1] == pytest.approx(40000.0 - 0.1)


def test_duration_cuts_the_plan():
    r = DrillPlan().rotate(90).slide(15, 45).simulate(1800.0, fs_hz=5.0, sensors="ideal", vibration=NO_VIBRATION)
    assert len(r) == 9000 and r.t[-1] < 1800.0
    segs = r.segments()
    assert [s["kind"] for s in segs] == ["rotate"]
    assert segs[0]["md_end"] == pytest.approx(r.md_m[-1], abs=0.01) and segs[0]["md_end"] < STAND


def test_connections_every_stand_and_stationary(thesis_run):
    r = thesis_run
    p = r.plan.params
    conns = r.connections()
    total = r.md_m[-1]
    expect = STAND * np.arange(1, int(total / STAND + 1e-9) + 1)
    assert np.allclose([c["md"] for c in conns], expect, atol=1e-6)
    for c in conns:
        assert c["t_end"] - c["t_start"] == pytest.approx(p.connection_s)
        sel = (r.t > c["t_start"] + 1e-6) & (r.t < c["t_end"] - 1e-6)
        assert sel.sum() >= int(p.connection_s * r.fs_hz) - 2
        assert np.all(r.mode[sel] == "connection")
        assert np.ptp(r.md_m[sel]) == 0.0
        assert np.abs(r.gyro_true[sel]).max() == 0.0          # rotation stopped
        assert np.all(r.strain[sel, 0] == 0.0)                  # off bottom


def test_rop_law_and_rotation_rate(thesis_run):
    r = thesis_run
    p = r.plan.params
    rot = [ph for ph in r.phases if ph.mode == "rotate" and ph.v > 0]
    v = p.rop_k * p.wob_n * (p.rpm + p.motor_rpm) / 60 / (p.ccs_pa * p.bit_diameter_m)
    assert all(ph.v == pytest.approx(v) for ph in rot)
    assert 20 < v * 3600 < 30
    ph = rot[0]
    sel = (r.t > ph.t0 + 1) & (r.t < ph.t1 - 1)
    assert np.allclose(r.gyro[sel, 2], p.rpm * 2 * math.pi / 60)
    assert np.allclose(np.diff(r.md_m[sel]), v / r.fs_hz)
    assert np.allclose(r.strain[sel, 0], p.wob_n)
    assert np.allclose(r.strain[sel, 1], p.bit_mu * p.wob_n * p.bit_diameter_m / 3)
    sl = [ph for ph in r.phases if ph.mode == "slide"]
    assert all(ph.v == pytest.approx(p.rop_k * p.wob_n * p.motor_rpm / 60 / (p.ccs_pa * p.bit_diameter_m))
               for ph in sl)


def test_slide_from_vertical_builds_towards_toolface(thesis_run):
    r = thesis_run
    sl = r.mode == "slide"
    md0 = STAND
    inc = r.inclination_deg
    # inclination follows the dogleg rate (from vertical, a plane arc: inc = built angle)
    assert np.allclose(inc[sl], (r.md_m[sl] - md0) * DLS / 30.0, atol=1e-6)
    assert np.allclose(r.azimuth_deg[sl & (inc > 0.1)], 45.0, atol=1e-6)
    end = r.md_m >= 2 * STAND + 90.0 - 1e-9
    assert np.allclose(inc[end], 15.0, atol=1e-9)
    assert np.allclose(r.azimuth_deg[end], 45.0, atol=1e-9)
    # the string stands still while sliding; the bend (sensor x) was aimed at heading 45
    # (vertical: toolface from north); once inclined towards 45 it is the high side, so
    # the gravity toolface reads 0
    assert np.abs(r.gyro_true[sl, 2]).max() == 0.0
    assert np.allclose(r.toolface_deg[sl & (inc > 0.1)], 0.0, atol=1e-6)
    # exact arc geometry: horizontal departure (1 - cos 15)/kappa, TVD sin 15/kappa + first stand
    i_end = np.flatnonzero(r.md_m <= STAND + 90.0 + 1e-9)[-1]
    pos = r.pos_ned_m[i_end]
    th = r.md_m[i_end] - md0
    h = (1 - math.cos(KAPPA * th)) / KAPPA
    assert pos[0] == pytest.approx(h * math.cos(math.radians(45)), abs=1e-6)
    assert pos[1] == pytest.approx(h * math.sin(math.radians(45)), abs=1e-6)
    assert pos[2] == pytest.approx(STAND + math.sin(KAPPA * th) / KAPPA, abs=1e-6)
    # the last rotate holds the direction: straight line along the 15 deg / 45 deg axis
    last = r.mode == "hold"
    assert np.allclose(r.pos_ned_m[last][-1] - pos, (r.md_m[-1] - r.md_m[i_end]) * axis(45, 15), atol=1e-6)


def test_slide_toolface_first_sample_is_requested(thesis_run):
    """At the slide start the gyro-free string points the sensor x (the bend) at the
    requested toolface: near vertical that is the heading from north."""
    r = thesis_run
    i = np.argmax(r.mode == "slide")
    assert r.toolface_deg[i] == pytest.approx(45.0, abs=1e-6)
    assert r.inclination_deg[i] < D.VERTICAL_DEG and r.azimuth_deg[i] == 0.0


@pytest.mark.parametrize("tf, d_inc_sign, d_az_sign", [(0, 1, 0), (90, 0, 1), (180, -1, 0), (270, 0, -1)])
def test_slide_inclined_toolface_direction(tf, d_inc_sign, d_az_sign):
    az0, inc0, built = 100.0, 30.0, 10.0
    plan = DrillPlan(azimuth_deg=az0, inclination_deg=inc0, toolface_deg=200.0).slide(built, tf).hold(10)
    r = plan.simulate(fs_hz=2.0, sensors="ideal", vibration=NO_VIBRATION)
    i = np.argmax(r.mode == "slide")
    assert r.toolface_deg[i] == pytest.approx(tf % 360, abs=1e-6)
    a, n = axis(r.azimuth_deg, r.inclination_deg), -1
    dog = math.degrees(math.acos(np.clip(a[0] @ a[n], -1, 1)))
    assert dog == pytest.approx(built, abs=1e-6)
    assert r.md_m[n] == pytest.approx(built / DLS * 30.0)
    d_inc = r.inclination_deg[n] - inc0
    d_az = (r.azimuth_deg[n] - az0 + 180) % 360 - 180
    if d_inc_sign:
        assert d_inc == pytest.approx(d_inc_sign * built, abs=1e-6)
        assert d_az == pytest.approx(0.0, abs=1e-6)
    else:
        assert np.sign(d_az) == d_az_sign and abs(d_az) > built    # turning at inc 30: d_az ~ built / sin(inc)
        # a plane arc towards the horizontal: cos(inc_end) = cos(built) cos(inc0)
        inc_end = math.degrees(math.acos(math.cos(math.radians(built)) * math.cos(math.radians(inc0))))
        assert r.inclination_deg[n] == pytest.approx(inc_end, abs=1e-6)


def test_rotary_walk_turns_right():
    plan = DrillPlan(azimuth_deg=10.0, inclination_deg=60.0).rotate(length_m=30.0, walk_deg_30m=2.0).hold(5)
    r = plan.simulate(fs_hz=5.0, sensors="ideal", vibration=NO_VIBRATION)
    a = axis(r.azimuth_deg, r.inclination_deg)
    dog = math.degrees(math.acos(np.clip(a[0] @ a[-1], -1, 1)))
    assert dog == pytest.approx(2.0, abs=1e-3)      # two arcs: the walk is re-aimed after the connection
    assert r.azimuth_deg[-1] - 10.0 == pytest.approx(2.0 / math.sin(math.radians(60)), rel=0.02)
    assert abs(r.inclination_deg[-1] - 60.0) < 0.05


# ============================================================================ sensors
def test_still_vertical_tool_reads_gravity_and_earth_field():
    r = DrillPlan().hold(20).simulate(fs_hz=100.0, sensors="ideal", vibration=NO_VIBRATION)
    assert np.allclose(r.acc, [0.0, 0.0, -D.G], atol=1e-12)
    assert np.allclose(r.gyro, 0.0)
    sp = r.sensors
    m = r.mag
    assert np.allclose(np.linalg.norm(m, axis=1), sp.mag_total_ut)
    assert np.allclose(np.degrees(np.arcsin(m[:, 2] / np.linalg.norm(m, axis=1))), sp.mag_dip_deg)
    assert np.allclose(np.degrees(np.arctan2(m[:, 1], m[:, 0])), sp.mag_declination_deg)
    # with the default (noisy, biased) instruments the averages still show it
    r = DrillPlan().hold(20).simulate(fs_hz=100.0, sensors="default", seed=3)
    mean = r.acc.mean(axis=0)
    assert np.allclose(mean, np.asarray([0, 0, -D.G]) + r.sensors.acc_bias, atol=5e-3)
    assert r.acc.std(axis=0) == pytest.approx([r.sensors.acc_noise] * 3, rel=0.1)
    mm = r.mag.mean(axis=0)
    assert np.linalg.norm(mm) == pytest.approx(50.0, abs=0.05)
    assert math.degrees(math.asin(mm[2] / np.linalg.norm(mm))) == pytest.approx(70.0, abs=0.1)
    assert np.allclose(r.gyro.mean(axis=0), r.sensors.gyro_bias, atol=3e-4)
    assert np.abs(r.vib_acc).max() == 0.0        # off bottom, not turning: no vibration


def test_still_horizontal_tool_high_side_is_x():
    """Horizontal, toolface 0: sensor x is the high side (up), so f = +g along x; the
    tool axis points north, so mag_z is the horizontal field's north component."""
    r = DrillPlan(inclination_deg=90.0, azimuth_deg=0.0, toolface_deg=0.0).hold(1).simulate(
        fs_hz=10.0, sensors="ideal", vibration=NO_VIBRATION)
    assert np.allclose(r.acc, [D.G, 0.0, 0.0], atol=1e-12)
    b = r.sensors.b_ned
    assert np.allclose(r.mag, [-b[2], b[1], b[0]], atol=1e-12)
    assert r.inclination_deg[0] == pytest.approx(90.0) and r.toolface_deg[0] == pytest.approx(0.0)


def test_gyro_integration_reproduces_q_true():
    """Rotation, ramps, orientation, a fast slide (30 deg/30 m), connections: the gyro's
    attitude increments are the truth's."""
    plan = (DrillPlan(azimuth_deg=30.0, inclination_deg=20.0, toolface_deg=10.0, stand_m=10.0, connection_s=5.0)
            .rotate(length_m=4.0, rop_m_h=200.0).slide(12.0, 250.0, dls_deg_30m=30.0, rop_m_h=150.0)
            .rotate(length_m=8.0, rop_m_h=200.0, walk_deg_30m=3.0).hold(5.0, rpm=60.0))
    r = plan.simulate(fs_hz=200.0, sensors="ideal", vibration=NO_VIBRATION)
    assert set(np.unique(r.mode)) == set(D.MODES)
    assert np.array_equal(r.gyro, r.gyro_true)
    q = D.integrate_gyro(r.q_true[0], r.gyro, r.fs_hz)
    err = angle_between_q(q, r.q_true)
    assert err.max() < 1e-3                                   # deg, after ~1000 turns of the string
    a = axis(r.azimuth_deg[[0, -1]], r.inclination_deg[[0, -1]])
    assert math.degrees(math.acos(a[0] @ a[1])) > 10.0         # the hole did turn
    # a wrong gyro (sign of z) does not reproduce it: the check can fail
    bad = r.gyro * np.array([1.0, 1.0, -1.0])
    assert angle_between_q(D.integrate_gyro(r.q_true[0], bad, r.fs_hz), r.q_true).max() > 10.0


def test_integrate_gyro_matches_loop():
    rng = np.random.default_rng(5)
    g = rng.normal(0, 2.0, (257, 3))
    q0 = D.euler_323_to_quat(12.0, 40.0, 99.0)
    q = D.integrate_gyro(q0, g, 100.0, method="euler")
    ref = [q0]
    for k in range(256):
        ref.append(D.quat_mul(ref[-1], D._rotvec_quat(g[k] / 100.0)))
    assert np.allclose(q, np.array(ref), atol=1e-12)


def test_interference_preset_shifts_mag_by_the_vector():
    plan = DrillPlan(inclination_deg=35.0, azimuth_deg=120.0).rotate(length_m=0.5).hold(5)
    a = plan.simulate(fs_hz=100.0, sensors="default", seed=7)
    b = plan.simulate(fs_hz=100.0, sensors="interference_10ut", seed=7)
    vec = np.asarray(b.sensors.interference_ut)
    assert np.linalg.norm(vec) == pytest.approx(10.0)
    assert vec[2] != 0.0                                    # includes the axial string pole
    assert np.allclose(b.mag - a.mag, vec, atol=1e-9)
    assert np.array_equal(a.acc, b.acc) and np.array_equal(a.gyro, b.gyro)
    # any settable vector
    c = plan.simulate(fs_hz=100.0, sensors=D.sensors_default(mag_string_ut=(0, 0, 3.0), mag_bha_ut=(1.0, -2.0, 0)),
                      seed=7)
    assert np.allclose(c.mag - a.mag, [1.0, -2.0, 3.0], atol=1e-9)


def test_slide_bending_and_vibration():
    plan = DrillPlan(inclination_deg=10.0).rotate(length_m=1.0, rop_m_h=60).slide(2.0, 0.0, rop_m_h=60).hold(5)
    r = plan.simulate(fs_hz=200.0, sensors="ideal", seed=2)
    sl = r.mode == "slide"
    # the BHA bent towards the sensor x axis: moment EI kappa about sensor y
    assert np.allclose(r.strain[sl, 3], r.plan.params.collar_ei_n_m2 * KAPPA)
    assert np.allclose(r.strain[sl, 2], 0.0, atol=1e-6)
    rot = (r.mode == "rotate") & (r.gyro_true[:, 2] > 15.0)
    assert np.allclose(r.strain[rot, 2:], 0.0)
    # vibration: there while rotating, none while holding still
    assert r.vib_acc[rot].std(axis=0)[0] > 0.3
    assert np.abs(r.vib_acc[r.mode == "hold"]).max() == 0.0
    assert np.allclose(r.acc - r.vib_acc, r.acc_true)


def test_off_axis_accelerometer_centripetal():
    plan = DrillPlan(sensor_radius_m=0.05).rotate(length_m=0.2, rop_m_h=20).hold(1)
    r = plan.simulate(fs_hz=500.0, sensors="ideal", vibration=NO_VIBRATION)
    sel = np.abs(r.gyro[:, 2] - 150 * 2 * math.pi / 60) < 1e-9
    assert sel.sum() > 100
    assert np.allclose(r.acc[sel, 0], -(150 * 2 * math.pi / 60) ** 2 * 0.05, atol=1e-9)


def test_seeded_reproducible():
    plan = DrillPlan().rotate(length_m=0.3).hold(2)
    a = plan.simulate(fs_hz=200.0, seed=11)
    b = plan.simulate(fs_hz=200.0, seed=11)
    c = plan.simulate(fs_hz=200.0, seed=12)
    for k in ("acc", "gyro", "mag", "strain", "q_true"):
        assert np.array_equal(getattr(a, k), getattr(b, k))
    assert not np.array_equal(a.acc, c.acc)
    assert np.array_equal(a.q_true, c.q_true)


# ============================================================================ Euler 3-2-3
def test_euler_323_round_trip_random():
    rng = np.random.default_rng(0)
    n = 2000
    az = rng.uniform(0, 360, n)
    inc = rng.uniform(0.1, 179.9, n)
    tf = rng.uniform(0, 360, n)
    q = D.euler_323_to_quat(az, inc, tf)
    a2, i2, t2 = D.quat_to_euler_323(q)
    assert np.allclose(i2, inc, atol=1e-9)
    assert np.allclose((a2 - az + 180) % 360 - 180, 0, atol=1e-8)
    assert np.allclose((t2 - tf + 180) % 360 - 180, 0, atol=1e-8)
    # the convention: R = Rz(az) Ry(inc) Rz(tf), tool axis (sin I cos A, sin I sin A, cos I)
    r = D.quat_to_matrix(q)
    assert np.allclose(r[:, :, 2], axis(az, inc), atol=1e-12)
    # random quaternions (any sign) -> angles -> the same rotation
    qr = rng.normal(size=(n, 4))
    qr /= np.linalg.norm(qr, axis=1, keepdims=True)
    back = D.euler_323_to_quat(*D.quat_to_euler_323(qr))
    assert angle_between_q(back, qr).max() < 1e-6
    assert np.all(back[:, 0] >= 0)


@pytest.mark.parametrize("az, inc, tf", [(0, 0, 0), (37, 0, 20), (200, 0.01, 300), (359.999, 0.049, 5),
                                         (10, 180, 30), (250, 179.99, 100), (359.9999, 45, -10.0),
                                         (-30, 90, 720.5), (0, 0.06, 359.9999)])
def test_euler_323_edge_cases(az, inc, tf):
    q = D.euler_323_to_quat(az, inc, tf)
    a2, i2, t2 = D.quat_to_euler_323(q)
    assert 0 <= a2 < 360 and 0 <= t2 < 360 and 0 <= i2 <= 180
    assert i2 == pytest.approx(inc, abs=1e-6)
    err = angle_between_q(D.euler_323_to_quat(a2, i2, t2), q)
    if min(inc, 180 - inc) < D.VERTICAL_DEG:
        assert err <= 2 * min(inc, 180 - inc) + 1e-6   # the azimuth dropped near vertical costs <= 2 inc
    else:
        assert err < 1e-6
    if inc < D.VERTICAL_DEG:
        assert a2 == 0.0
        assert (t2 - (az + tf) + 180) % 360 - 180 == pytest.approx(0, abs=1e-3)   # the whole heading
    elif inc > 180 - D.VERTICAL_DEG:
        assert a2 == 0.0
    else:
        assert (a2 - az + 180) % 360 - 180 == pytest.approx(0, abs=1e-6)
        assert (t2 - tf + 180) % 360 - 180 == pytest.approx(0, abs=1e-6)


def test_euler_scalar_and_vector_forms():
    az, inc, tf = D.quat_to_euler_323(D.euler_323_to_quat(10.0, 20.0, 30.0))
    assert isinstance(az, float)
    assert (az, inc, tf) == pytest.approx((10.0, 20.0, 30.0))
    v = D.quat_rotate(D.euler_323_to_quat(0.0, 90.0, 0.0), [0, 0, 1])
    assert np.allclose(v, [1, 0, 0])         # horizontal north tool: axis to north


# ============================================================================ writers, plot
def test_npy_and_csv_column_order(tmp_path):
    plan = DrillPlan(inclination_deg=20.0).rotate(length_m=0.05, rop_m_h=20).hold(1)
    r = plan.simulate(fs_hz=50.0, seed=4)
    a = np.load(r.to_npy(tmp_path / "x.npy"))
    assert a.shape == (len(r), 10)
    assert D.NPY_COLUMNS == ("t", "gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z", "mag_x", "mag_y", "mag_z")
    assert np.array_equal(a[:, 0], r.t)
    assert np.array_equal(a[:, 1:4], r.gyro)
    assert np.array_equal(a[:, 4:7], r.acc)
    assert np.array_equal(a[:, 7:10], r.mag)
    p = r.to_csv(tmp_path / "x.csv")
    lines = p.read_text().splitlines()
    assert lines[0] == ("t,gyro_x,gyro_y,gyro_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,qw,qx,qy,qz,"
                        "azimuth_deg,inclination_deg,toolface_deg,md_m")
    assert len(lines) == len(r) + 1
    c = np.loadtxt(p, delimiter=",", skiprows=1)
    assert np.allclose(c[:, :10], a, rtol=1e-8, atol=1e-6)
    assert np.allclose(c[:, 10:14], r.q_true, atol=1e-11)
    assert np.allclose(c[:, 14], r.azimuth_deg, atol=1e-6)
    assert np.allclose(c[:, 15], r.inclination_deg, atol=1e-6)
    assert np.allclose(c[:, 16], r.toolface_deg, atol=1e-6)
    assert np.allclose(c[:, 17], r.md_m, atol=1e-6)
    ch = r.channels13()
    assert ch.shape == (len(r), 13) and np.allclose(ch[:, 3:6], np.degrees(r.gyro))


def test_plot_writes_png(tmp_path):
    r = DrillPlan().rotate(length_m=0.5, rop_m_h=60).slide(1.0, 90, rop_m_h=60).hold(5).simulate(fs_hz=50.0)
    p = r.plot(tmp_path / "plan.png")
    assert p.stat().st_size > 20000
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ============================================================================ bad input
@pytest.mark.parametrize("build, match", [
    (lambda: DrillPlan().rotate(-5), r"segment #1 rotate\(length_ft=-5\).*> 0"),
    (lambda: DrillPlan().rotate(length_m=0.0), r"segment #1 rotate.*length_m"),
    (lambda: DrillPlan().rotate(10, length_m=3), r"segment #1 rotate.*exactly one"),
    (lambda: DrillPlan().rotate(), r"segment #1 rotate.*exactly one"),
    (lambda: DrillPlan().rotate(90, rpm=-1), r"segment #1 rotate.*rpm"),
    (lambda: DrillPlan().rotate(90).slide(15, 400),
     r"segment #2 slide\(build_deg=15, toolface_deg=400\).*toolface_deg = 400 must be <= 360"),
    (lambda: DrillPlan().rotate(90).slide(15, -1), r"segment #2 slide.*toolface_deg = -1 must be >= 0"),
    (lambda: DrillPlan().slide(0, 45), r"segment #1 slide.*build_deg"),
    (lambda: DrillPlan().slide(200, 45), r"segment #1 slide.*build_deg = 200 must be <= 180"),
    (lambda: DrillPlan().slide(10, 45, dls_deg_30m=0), r"segment #1 slide.*dls_deg_30m"),
    (lambda: DrillPlan().slide(float("nan"), 45), r"segment #1 slide.*finite"),
    (lambda: DrillPlan().hold(5).rotate(90), r"segment #2 rotate.*hold\(\) must be the last.*#1 is a hold"),
    (lambda: DrillPlan().rotate(9).hold().hold(), r"segment #3 hold.*must be the last"),
    (lambda: DrillPlan().hold(-1), r"segment #1 hold.*duration_s"),
    (lambda: DrillPlan(inclination_deg=190), r"inclination_deg"),
    (lambda: DrillPlan(stand_m=-3), r"DrillParams.stand_m"),
])
def test_bad_plan_raises_naming_the_segment(build, match):
    with pytest.raises(ValueError, match=match):
        build()


def test_bad_simulation_input():
    with pytest.raises(ValueError, match=r"segment #2 hold.*needs simulate\(duration_s"):
        DrillPlan().rotate(length_m=0.1).hold().simulate(fs_hz=10)
    with pytest.raises(ValueError, match="no segments"):
        DrillPlan().simulate(10.0)
    with pytest.raises(ValueError, match="segment #1 rotate.*no progress"):
        DrillPlan().rotate(10, wob_n=0).simulate(10.0)
    with pytest.raises(ValueError, match="sensors"):
        DrillPlan().hold(1).simulate(sensors="nope")
    with pytest.raises(ValueError, match="fs_hz"):
        DrillPlan().hold(1).simulate(fs_hz=0)
    with pytest.raises(ValueError, match="SensorParams.acc_bias"):
        D.sensors_default(acc_bias=(1.0, 2.0))
