"""``rigloop analyze``: the firmware's window indicators offline.

Acceptance: a recorded HIL run with severe stick-slip injected is flagged severe and
its oscillation frequency is found within 5 % of the simulated bit's, measured here
independently (stick-slip cycles counted in the time domain from the simulated bit
rate).  Also: a smooth run is 'none'; missing channels give absent outputs with
reasons (not zeros); non-uniform time and unit mismatches are detected; bad files and
columns exit 2 naming the column."""
from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from rigloop.cli import main as cli
from rigloop_hil import runner, scenario

SCEN = """
name = "{name}"
description = "test: lab rig drilling at 600 rpm, 150 N{extra_desc}"
seed = 5
duration_s = 26.0
stop_on_done = false

[program]
wob_n = 150.0
rpm = 600.0
rop_limit_m_s = 0.005
target_depth_m = 0.42
"""
STICK = """
[downhole]
set = "lab"

[[downhole.dysfunction]]
kind = "stick_slip"
t = 10.0
severity = "severe"
"""
ALL_COUNTS = ["--time", "t"] + sum((["--channel", f"{c}={f}", "--unit", f"{c}=counts"] for c, f in (
    ("bit_rpm", "gyro_z"), ("wob", "wob"), ("torque", "torque"), ("acc_x", "acc_x"), ("acc_y", "acc_y"),
    ("acc_z", "acc_z"))), [])
GYRO_RPM = 12000.0 / 32768 / 6.0          # rpm per gyro_z count (tx_sensors)


def _hil(tmp: Path, name: str, extra: str) -> Path:
    f = tmp / f"{name}.toml"
    f.write_text(SCEN.format(name=name, extra_desc=", severe stick-slip from 10 s" if extra else "") + extra)
    out = tmp / name
    out.mkdir()
    runner.run(scenario.load(str(f)), runner.Options(out=out, progress=False))
    return out


@pytest.fixture(scope="module")
def stick_run(tmp_path_factory):
    return _hil(tmp_path_factory.mktemp("ss"), "stick", STICK)


@pytest.fixture(scope="module")
def smooth_run(tmp_path_factory):
    return _hil(tmp_path_factory.mktemp("sm"), "smooth", "")


def run(argv, capsys) -> tuple[int, dict | None, str]:
    rc = cli(["analyze"] + [str(a) for a in argv])
    o = capsys.readouterr()
    try:
        return rc, json.loads(o.out), o.err
    except ValueError:
        return rc, None, o.err


# ------------------------------------------------------------------ acceptance
@pytest.mark.slow
def test_severe_stick_slip_is_severe_at_the_strings_frequency(stick_run, capsys):
    a = np.load(stick_run / "downhole.npy")
    rc, r, err = run([stick_run / "downhole.npy", "--window", "2", "--json"] + ALL_COUNTS, capsys)
    assert rc == 0, err
    assert r["window"]["used_s"] == 2.048 and r["firmware"]["resampled_from_hz"] is None
    t = a["t"]
    lab = a["stick_slip"]
    inside = [w for w in r["windows"] if np.all(lab[(t >= w["t0_s"]) & (t < w["t1_s"])] == 2)]
    assert len(inside) >= 4
    assert all(w["class"] == "severe" for w in inside)
    assert all(w["fw_stickslip"] == "severe" for w in inside)       # the firmware's own verdict
    assert all(w["stuck_fraction"] > 0.05 for w in inside)
    before = [w for w in r["windows"] if w["t1_s"] < t[np.argmax(lab > 0)] and w["class"] is not None]
    assert before and all(w["class"] == "none" for w in before)     # on bottom before the injection
    s = r["summary"]
    assert s["worst_class"] == "severe" and s["severity_fraction"]["severe"] >= 0.5
    # truth, independently of any FFT: stick-slip cycles counted on the simulated bit rate
    # (gyro_z is the plant's bit rate within quantisation): onsets of sticking per second
    m = (t >= inside[0]["t0_s"]) & (t < inside[-1]["t1_s"])
    rpm = a["gyro_z"][m].astype(float) * GYRO_RPM
    stuck = rpm < 5.0
    onsets = np.flatnonzero(stuck[1:] & ~stuck[:-1]) + 1
    tt = t[m]
    f_true = (len(onsets) - 1) / (tt[onsets[-1]] - tt[onsets[0]])
    assert len(onsets) > 100
    for f in (s["dominant_freq_hz_median"], s["dominant_freq_hz_record"]):
        assert abs(f - f_true) / f_true < 0.05, (f, f_true)
    print(f"\nstick-slip: truth {f_true:.3f} Hz (cycle count), analyze median {s['dominant_freq_hz_median']} Hz, "
          f"record {s['dominant_freq_hz_record']} Hz, SSI mean {s['ssi_mean']}")


@pytest.mark.slow
def test_firmware_ssi_is_the_front_ends_own(stick_run, capsys):
    """One firmware window per analysis window: the SSI is the firmware's F_SSI (Q8)."""
    from rigloop.firmware_tools.paths import firmware_module
    TP = firmware_module("tx_pipeline", "shorthop_tx")
    TF = firmware_module("tx_features", "shorthop_tx")
    a = np.load(stick_run / "downhole.npy")
    names = ("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z", "mag_x", "mag_y", "mag_z", "wob", "torque",
             "bend_x", "bend_y")
    keep = ("acc_x", "acc_y", "acc_z", "gyro_z", "wob", "torque")     # the channels analyze is given
    rows = np.column_stack([a[n].astype(int) if n in keep else np.zeros(len(a), int) for n in names])
    fe = TP.TxFrontEnd({"window_n": 1024, "wob_on_bottom_dn": 200, "bit_d_dmm": 286, "hole_d_dmm": 300})
    ssi = []
    for r in rows[:2048 * 12].tolist():
        if fe.step(r):
            ssi.append(fe.feat[TF.F_SSI])
    rc, res, err = run([stick_run / "downhole.npy", "--window", "1", "--sub", "lab", "--json"] + ALL_COUNTS, capsys)
    assert rc == 0, err
    assert res["window"]["used_s"] == 1.024
    for w, q in zip(res["windows"][:12], ssi):
        if q != TF.SSI_STOPPED:
            assert w["ssi"] == pytest.approx(q / 256.0, abs=1 / 256.0 + 1e-4)
        else:
            assert w["ssi"] is None


# ------------------------------------------------------------------ smooth run, surface channels only
@pytest.mark.slow
def test_smooth_run_is_none_and_missing_channels_are_absent(smooth_run, capsys):
    rc, r, err = run([smooth_run / "timeseries.csv", "--time", "t_s", "--channel", "bit_rpm=rpm_bit",
                      "--channel", "wob=wob_n", "--channel", "torque=tob_nm", "--window", "2", "--json"], capsys)
    assert rc == 0, err
    s = r["summary"]
    assert s["graded_windows"] >= 4 and s["off_bottom_windows"] >= 1
    assert s["severity_fraction"] == {"none": 1.0, "mild": 0.0, "moderate": 0.0, "severe": 0.0}
    assert s["ssi_mean"] < 0.1 and s["stuck_fraction"] == 0.0
    assert s["dominant_freq_hz_median"] is None and "dominant_freq_reason" in s
    assert r["firmware"]["resampled_from_hz"] == 100.0 and r["firmware"]["sub"] == "lab"
    # no lateral or axial acceleration: those outputs are null with a reason, never zeros
    assert "acc_x, acc_y" in r["missing"]["whirl"] and "acc_x, acc_y" in r["missing"]["shock"]
    assert "acc_z" in r["missing"]["ax_rms"]
    for w in r["windows"]:
        assert w["whirl"] is None and w["shock"] is None and w["ax_rms_m_s2"] is None
        assert w["wob_mean_n"] is not None and w["torque_mean_nm"] is not None
    on = [w for w in r["windows"] if w["on_bottom"]]
    assert on and all(abs(w["wob_mean_n"] - 150.0) < 15 for w in on[1:])


def _synth(path: Path, n=12000, fs=1000.0, t=None, rpm=None, names=("t", "rpm")):
    tt = np.arange(n) / fs if t is None else t
    x = 300 + 20 * np.sin(2 * np.pi * 3.0 * tt) if rpm is None else rpm
    path.write_text(",".join(names) + "\n" + "\n".join(f"{a:.6f},{b:.4f}" for a, b in zip(tt, x)) + "\n")
    return path


def test_only_bit_rpm(tmp_path, capsys):
    f = _synth(tmp_path / "r.csv")
    rc, r, err = run([f, "--time", "t", "--channel", "bit_rpm=rpm", "--window", "4", "--json"], capsys)
    assert rc == 0, err
    assert set(r["missing"]) >= {"whirl", "shock", "bounce", "ax_rms", "wob", "torque", "fw_stickslip", "classifier"}
    assert r["missing"]["bounce"].startswith("needs wob")
    assert r["missing"]["classifier"] == "no --model given"
    for w in r["windows"]:
        assert w["bounce"] is None and w["fw_stickslip"] is None and w["torque_mean_nm"] is None
        assert w["formation"] is None and w["dysfunction"] is None
        assert w["class"] == "none" and w["ssi"] == pytest.approx(40 / 600, abs=0.005)
    # 20 rpm swing about 300: SSI = 40 / 600, none; the 3 Hz oscillation is found
    assert r["summary"]["severity_fraction"]["none"] == 1.0
    assert all(abs(w["dominant_freq_hz"] - 3.0) < 0.01 for w in r["windows"])
    assert r["window"]["used_s"] == 4.096 and r["window"]["firmware_windows_per_window"] == 2


@pytest.mark.slow
def test_classes_from_ssi_bands(tmp_path, capsys):
    fs = 1000.0
    t = np.arange(int(24.576 * fs)) / fs
    amp = np.select([t < 8.192, t < 16.384], [0.3, 0.7], 0.9)        # SSI 0.3, 0.7, 0.9 (no stop)
    f = _synth(tmp_path / "c.csv", t=t, rpm=100 * (1 + amp * np.sin(2 * np.pi * 2.0 * t)))
    rc, r, err = run([f, "--time", "t", "--channel", "bit_rpm=rpm", "--window", "8", "--json"], capsys)
    assert rc == 0, err
    assert [w["class"] for w in r["windows"]] == ["mild", "moderate", "moderate"]
    assert [round(w["ssi"], 1) for w in r["windows"]] == [0.3, 0.7, 0.9]
    # a bit that stops for part of the cycle is severe whatever the swing
    f2 = _synth(tmp_path / "s.csv", t=t, rpm=np.maximum(0.0, 100 * (1 + 1.3 * np.sin(2 * np.pi * 2.0 * t))))
    rc, r, err = run([f2, "--time", "t", "--channel", "bit_rpm=rpm", "--window", "8", "--json",
                      "--fail-on", "severe"], capsys)
    assert rc == 1 and r["summary"]["severity_fraction"]["severe"] == 1.0
    assert 0.15 < r["summary"]["stuck_fraction"] < 0.35


# ------------------------------------------------------------------ bad input
def test_non_uniform_time_is_refused_or_resampled(tmp_path, capsys):
    t = np.arange(12000) / 1000.0
    t[5000:] += 0.25                                          # a 250 ms gap
    f = _synth(tmp_path / "gap.csv", t=t)
    rc, r, err = run([f, "--time", "t", "--channel", "bit_rpm=rpm", "--json"], capsys)
    assert rc == 2 and r is None
    assert "non-uniform" in err and "'t'" in err and "row 5001" in err and "--resample" in err
    rc, r, err = run([f, "--time", "t", "--channel", "bit_rpm=rpm", "--json", "--resample"], capsys)
    assert rc == 0 and r["time"]["resampled"]["rate_hz"] == 1000.0
    assert any("resampled" in w for w in r["warnings"])
    rng = np.random.default_rng(1)
    f2 = _synth(tmp_path / "jit.csv", t=np.arange(12000) / 1000.0 + rng.uniform(0, 2e-4, 12000))
    rc, _, err = run([f2, "--time", "t", "--channel", "bit_rpm=rpm"], capsys)
    assert rc == 2 and "non-uniform" in err
    t3 = np.arange(12000) / 1000.0
    t3[100] = t3[98]
    rc, _, err = run([_synth(tmp_path / "back.csv", t=t3), "--time", "t", "--channel", "bit_rpm=rpm",
                      "--resample"], capsys)
    assert rc == 2 and "not increasing at data row 101" in err
    # milliseconds read as seconds would be 1000x too slow: --time-unit ms
    _synth(tmp_path / "ms.csv", t=np.arange(12000) * 1.0)
    rc, r, err = run([tmp_path / "ms.csv", "--time", "t", "--time-unit", "ms", "--channel", "bit_rpm=rpm",
                      "--json"], capsys)
    assert rc == 0 and r["rate_hz"] == 1000.0


def test_unit_mismatch_is_detected(tmp_path, capsys):
    f = _synth(tmp_path / "u.csv", names=("t", "bit_speed_rad_s"), rpm=31.4 + np.zeros(12000))
    rc, _, err = run([f, "--time", "t", "--channel", "bit_rpm=bit_speed_rad_s"], capsys)
    assert rc == 2 and "rad/s" in err and "--unit bit_rpm=rad/s" in err and "'bit_speed_rad_s'" in err
    rc, r, err = run([f, "--time", "t", "--channel", "bit_rpm=bit_speed_rad_s", "--unit", "bit_rpm=rad/s",
                      "--json"], capsys)
    assert rc == 0 and r["channels"]["bit_rpm"]["unit"] == "rad/s"
    assert r["windows"][0]["rpm_mean"] == pytest.approx(31.4 * 60 / (2 * math.pi), abs=0.1)
    # WOB logged in mN as if N: far beyond any sub's full scale
    t = np.arange(12000) / 1000.0
    p = tmp_path / "w.csv"
    p.write_text("t,rpm,wob\n" + "\n".join(f"{a:.6f},300,{150e6:.1f}" for a in t) + "\n")
    rc, _, err = run([p, "--time", "t", "--channel", "bit_rpm=rpm", "--channel", "wob=wob"], capsys)
    assert rc == 2 and "wrong unit" in err and "full scale" in err
    # acceleration in g declared m/s2: a warning about gravity
    p2 = tmp_path / "a.csv"
    p2.write_text("t,rpm,az\n" + "\n".join(f"{a:.6f},300,-1.0" for a in t) + "\n")
    rc, r, err = run([p2, "--time", "t", "--channel", "bit_rpm=rpm", "--channel", "acc_z=az", "--json"], capsys)
    assert rc == 0 and any("gravity" in w for w in r["warnings"])
    rc, _, err = run([p2, "--time", "t", "--channel", "bit_rpm=rpm", "--unit", "bit_rpm=furlongs"], capsys)
    assert rc == 2 and "rad/s" in err


def test_bad_files_and_columns_exit_2(tmp_path, capsys):
    g = tmp_path / "g.csv"
    g.write_bytes(b"\x00\xff garbage \x01\n\x02\x03")
    rc, _, err = run([g, "--time", "t", "--channel", "bit_rpm=rpm"], capsys)
    assert rc == 2 and str(g) in err
    f = _synth(tmp_path / "r.csv")
    rc, _, err = run([f, "--time", "t", "--channel", "bit_rpm=RPM"], capsys)
    assert rc == 2 and "no column 'RPM'" in err and "columns are t, rpm" in err
    rc, _, err = run([f, "--time", "t", "--channel", "rpm=rpm"], capsys)
    assert rc == 2 and "unknown channel 'rpm'" in err and "bit_rpm" in err
    rc, _, err = run([tmp_path / "nope.csv", "--time", "t", "--channel", "bit_rpm=rpm"], capsys)
    assert rc == 2 and "no such file" in err
    rc, _, err = run([f, "--channel", "bit_rpm=rpm"], capsys)
    assert rc == 2 and "--time" in err and "--rate" in err
    p = tmp_path / "nan.csv"
    p.write_text("t,rpm\n0,1\n0.001,abc\n")
    rc, _, err = run([p, "--time", "t", "--channel", "bit_rpm=rpm"], capsys)
    assert rc == 2 and str(p) in err
    short = _synth(tmp_path / "short.csv", n=500)
    rc, _, err = run([short, "--time", "t", "--channel", "bit_rpm=rpm"], capsys)
    assert rc == 2 and "shorter than one analysis window" in err


def test_json_keys_npy_and_plot(tmp_path, capsys):
    fs = 500.0
    t = np.arange(int(10 * fs)) / fs
    a = np.column_stack([t, 200 + 50 * np.sin(2 * np.pi * 1.5 * t)])
    np.save(tmp_path / "x.npy", a)
    rc, r, err = run([tmp_path / "x.npy", "--time", "0", "--channel", "bit_rpm=1", "--window", "2", "--json",
                      "--plot", tmp_path / "p.png"], capsys)
    assert rc == 0, err
    for k in ("ssi_mean", "severity_fraction", "dominant_freq_hz_median", "stuck_fraction"):
        assert k in r["summary"]
    assert set(r["summary"]["severity_fraction"]) == {"none", "mild", "moderate", "severe"}
    for k in ("missing", "warnings", "windows", "firmware", "window", "thresholds", "frequency", "channels"):
        assert k in r
    assert r["summary"]["severity_fraction"]["mild"] == 1.0             # SSI 0.25
    assert r["summary"]["dominant_freq_hz_median"] == pytest.approx(1.5, abs=0.01)
    assert (tmp_path / "p.png").stat().st_size > 1000
    rc = cli(["analyze", str(tmp_path / "x.npy"), "--time", "0", "--channel", "bit_rpm=1", "--window", "2"])
    out = capsys.readouterr().out
    assert rc == 0 and "severe 0.0" in out and "mild 1.0" in out


def test_classifier_reasons(tmp_path, capsys):
    """--model: the schema is checked; a model whose features need channels not given
    leaves formation/dysfunction absent with the reason (no real model needed)."""
    f = _synth(tmp_path / "r.csv")
    if importlib.util.find_spec("rigloop.classifier.export") is None or importlib.util.find_spec("rigloop.classifier.dataset") is None:
        m = tmp_path / "m.py"
        m.write_text("FEATURES = (9,)\n")
        rc, r, err = run([f, "--time", "t", "--channel", "bit_rpm=rpm", "--model", m, "--json"], capsys)
        assert rc == 0 and "not available in this build" in r["missing"]["classifier"]
        return
    from rigloop.classifier.dataset import TX_CONFIG, schema_hash
    from rigloop.firmware_tools.paths import firmware_module
    TP = firmware_module("tx_pipeline", "shorthop_tx")
    cfg = {"window_n": 512, "slots": tuple(TX_CONFIG["slots"]), "sub": "lab"}
    names = TP.TxFrontEnd(cfg).names
    head = "FORMAT = 1\nKIND = 'tree'\nCLASSES = ('none', 'whirl')\nFEATURES = (%d, %d)\n" % (
        names.index("rpm_mean"), names.index("lat_rms"))
    good = tmp_path / "tx_model_dysfunction.py"
    good.write_text(head + "SCHEMA_HASH = %r\n" % schema_hash(names, cfg))
    rc, r, err = run([f, "--time", "t", "--channel", "bit_rpm=rpm", "--window", "0.5", "--sub", "lab",
                      "--model", good, "--json"], capsys)
    assert rc == 0, err
    assert r["missing"]["classifier"] == "model tx_model_dysfunction.py needs channels not given: acc_x, acc_y"
    assert all(w["dysfunction"] is None and w["formation"] is None for w in r["windows"])
    bad = tmp_path / "other.py"
    bad.write_text(head + "SCHEMA_HASH = 'f00'\n")
    rc, _, err = run([f, "--time", "t", "--channel", "bit_rpm=rpm", "--window", "0.5", "--model", bad], capsys)
    assert rc == 2 and "SCHEMA_HASH" in err and "--window" in err
