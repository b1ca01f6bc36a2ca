"""rigloop sysid: parameter recovery on known plants, ARX against an independent
least-squares solution on the Box-Jenkins gas furnace data, the fit and residual-test
definitions, the readers (CSV, Parquet, HIL log, candump via the DBC, non-uniform
time) and every bad-input path through the CLI.

Known plants are simulated here independently of ``rigloop.control.sysid``: scipy's
``cont2discrete`` on a grid 20x finer than the sampling, with the input held over each
sampling period and the dead time an integer number of fine steps, so fractional
sample delays are exact.  All noise is seeded.

tests/data/gas_furnace.csv: Box & Jenkins, *Time Series Analysis: Forecasting and
Control*, Series J (gas furnace; 296 pairs sampled every 9 s; input coded methane feed
rate 0.60 - 0.04 x, output CO2 % in the outlet gas), public domain, widely reproduced
(e.g. the SAS/ETS sample library); mean/std of the columns agree with the published
summary (-0.0568/1.0728 and 53.509/3.2021).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sig

from rigloop.control import sysid
from rigloop.cli import main as cli

DATA = Path(__file__).resolve().parent / "data"
TS = 0.01


# ------------------------------------------------------------------ test helpers

def prbs(n: int, hold: int, seed: int, amp: float = 1.0) -> np.ndarray:
    """Random binary sequence +-amp held for ``hold`` samples (seeded)."""
    rng = np.random.default_rng(seed)
    return amp * np.repeat(rng.choice([-1.0, 1.0], size=n // hold + 1), hold)[:n]


def truth(num, den, theta: float, u: np.ndarray, ts: float = TS, over: int = 20) -> np.ndarray:
    """Continuous plant e^(-theta s) num/den driven by u held over each ts, sampled at k*ts."""
    dt = ts / over
    bd, ad, _ = sig.cont2discrete((num, den), dt, "zoh")
    d = int(round(theta / dt))
    assert abs(d * dt - theta) < 1e-12, "theta must be a whole number of fine steps"
    uf = np.concatenate([np.zeros(d), np.repeat(u, over)])[:len(u) * over]
    return sig.lfilter(np.ravel(bd), ad, uf)[::over]


def write_csv(path: Path, cols: dict) -> Path:
    names = list(cols)
    with open(path, "w") as fh:
        fh.write(",".join(names) + "\n")
        for row in zip(*cols.values()):
            fh.write(",".join(repr(float(v)) for v in row) + "\n")
    return path


def run(capsys, *args):
    """The CLI in-process: (exit code, stdout, stderr); argparse errors exit 2 too."""
    try:
        code = cli(["sysid", *map(str, args)])
    except SystemExit as e:
        code = e.code
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def run_json(capsys, *args) -> dict:
    code, out, err = run(capsys, *args, "--json")
    assert code == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def fopdt_data(tmp_path_factory):
    """FOPDT K=5, tau=0.8 s, theta=0.125 s (12.5 samples) under PRBS, 1 % noise."""
    n = 6000
    u = prbs(n, 25, seed=1)
    y0 = truth([5.0], [0.8, 1.0], 0.125, u)
    y = y0 + np.random.default_rng(2).normal(0.0, 0.01 * np.std(y0), n)
    path = write_csv(tmp_path_factory.mktemp("fopdt") / "fopdt.csv", {"t": np.arange(n) * TS, "u": u, "y": y})
    return path, u, y


@pytest.fixture(scope="module")
def sopdt_data(tmp_path_factory):
    """SOPDT K=2, tau1=1.0 s, tau2=0.5 s (a large second lag), theta=0.12 s, 1 % noise."""
    n = 8000
    u = prbs(n, 40, seed=3)
    y0 = truth([2.0], np.polymul([1.0, 1.0], [0.5, 1.0]), 0.12, u)
    y = y0 + np.random.default_rng(4).normal(0.0, 0.01 * np.std(y0), n)
    path = write_csv(tmp_path_factory.mktemp("sopdt") / "sopdt.csv", {"t": np.arange(n) * TS, "u": u, "y": y})
    return path, u, y


# ------------------------------------------------------------- discretisation

@pytest.mark.parametrize("theta", [0.0, 0.03, 0.123, 0.5])
def test_fractional_delay_discretisation_is_exact_at_the_samples(theta):
    """Step responses of the ZOH models equal the analytic continuous ones at k*ts."""
    n = 400
    t = np.arange(n) * TS
    s = np.clip(t - theta, 0.0, None)
    k, tau, t1, t2 = 2.5, 0.8, 1.0, 0.3
    ref1 = np.where(t > theta, k * (1 - np.exp(-s / tau)), 0.0)
    ref2 = np.where(t > theta, k * (1 - (t1 * np.exp(-s / t1) - t2 * np.exp(-s / t2)) / (t1 - t2)), 0.0)
    b, a = sysid.process_c2d("fopdt", k, (tau,), TS, theta)
    assert np.allclose(sysid.step_response(b, a, n), ref1, rtol=0, atol=1e-12)
    assert math.isclose(np.sum(b) / np.sum(a), k, rel_tol=1e-12)      # static gain
    b, a = sysid.process_c2d("sopdt", k, (t1, t2), TS, theta)
    assert np.allclose(sysid.step_response(b, a, n), ref2, rtol=0, atol=1e-12)
    # the generic path (matrix exponential, companion form) agrees with the closed forms
    b, a = sysid.c2d_delay(*sysid.tf_ss([k / (t1 * t2)], np.polymul([1, 1 / t1], [1, 1 / t2])), TS, theta)
    assert np.allclose(sysid.step_response(b, a, n), ref2, rtol=0, atol=1e-10)


def test_discretisation_matches_python_control():
    import control
    b, a = sysid.process_c2d("sopdt", 2.0, (1.0, 0.5), TS, 0.0)
    d = control.sample_system(control.tf([2.0], np.polymul([1.0, 1.0], [0.5, 1.0])), TS, method="zoh")
    num, den = np.ravel(d.num[0][0]), np.ravel(d.den[0][0])
    assert np.allclose(a, den / den[0], atol=1e-12)
    assert np.allclose(np.trim_zeros(b), np.trim_zeros(num / den[0]), atol=1e-12)


# --------------------------------------------------------------- model recovery

def test_fopdt_recovery(capsys, fopdt_data):
    path, _, _ = fopdt_data
    d = run_json(capsys, path, "--time", "t", "--input", "u", "--output", "y", "--model", "fopdt",
                 "--estimate", "0:3000", "--validate", "3000:")
    p, se = d["params"], d["stderr"]
    assert abs(p["K"] - 5.0) / 5.0 < 0.05
    assert abs(p["tau"] - 0.8) / 0.8 < 0.05
    assert abs(p["theta"] - 0.125) < TS                      # within one sample
    assert d["fit_percent"] >= 95.0
    # standard errors are honest: the true values lie within 5 of them
    for name, true in (("K", 5.0), ("tau", 0.8), ("theta", 0.125)):
        assert 0 < se[name] and abs(p[name] - true) < 5 * se[name], (name, p[name], se[name])
    assert d["residual_tests"]["whiteness"]["pass"] and d["residual_tests"]["independence"]["pass"]
    assert d["warnings"] == []


def test_sopdt_recovery(capsys, sopdt_data):
    path, _, _ = sopdt_data
    d = run_json(capsys, path, "--time", "t", "--input", "u", "--output", "y", "--model", "sopdt",
                 "--estimate", "0:4000", "--validate", "4000:")
    p = d["params"]
    for name, true in (("K", 2.0), ("tau1", 1.0), ("tau2", 0.5)):
        assert abs(p[name] - true) / true < 0.05, (name, p[name])
    assert abs(p["theta"] - 0.12) < TS
    assert d["fit_percent"] >= 95.0


def test_tf_recovers_the_poles_and_gain(capsys, sopdt_data):
    path, _, _ = sopdt_data
    d = run_json(capsys, path, "--time", "t", "--input", "u", "--output", "y", "--model", "tf:2,0",
                 "--estimate", "0:4000", "--validate", "4000:")
    den, num = d["params"]["den"], d["params"]["num"]
    assert len(den) == 3 and den[0] == 1.0 and len(num) == 1
    poles = np.sort(np.roots(den).real)
    assert np.allclose(poles, [-2.0, -1.0], rtol=0.05)
    assert abs(num[-1] / den[-1] - 2.0) < 0.1
    assert abs(d["params"]["theta"] - 0.12) < TS and d["fit_percent"] >= 95.0


def test_residual_tests_flag_a_wrong_model_and_pass_the_right_one(capsys, sopdt_data):
    path, _, _ = sopdt_data
    common = (path, "--time", "t", "--input", "u", "--output", "y", "--estimate", "0:4000", "--validate", "4000:")
    wrong = run_json(capsys, *common, "--model", "fopdt")["residual_tests"]
    right = run_json(capsys, *common, "--model", "sopdt")["residual_tests"]
    assert not wrong["whiteness"]["pass"] and not wrong["independence"]["pass"] and not wrong["pass"]
    assert wrong["whiteness"]["worst_value"] > 0.5           # strongly coloured residual
    assert right["whiteness"]["pass"] and right["independence"]["pass"] and right["pass"]
    assert right["band"] == pytest.approx(2.5758 / math.sqrt(4000), rel=1e-4)


def test_residual_test_statistics():
    rng = np.random.default_rng(7)
    n = 3000
    u = rng.normal(size=n)
    white = rng.normal(size=n)
    r = sysid.residual_tests(white, u)
    assert r["pass"] and r["lags"] == 25
    coloured = sig.lfilter([1.0], [1.0, -0.6], white)
    r = sysid.residual_tests(coloured, u)
    assert not r["whiteness"]["pass"] and r["whiteness"]["worst_lag"] == 1
    assert r["whiteness"]["worst_value"] == pytest.approx(0.6, abs=0.05)
    leaky = white + 0.3 * np.concatenate([np.zeros(4), u[:-4]])      # residual still contains u(k-4)
    r = sysid.residual_tests(leaky, u)
    assert not r["independence"]["pass"] and r["independence"]["worst_lag"] == 4


# ------------------------------------------------------- ARX on a textbook data set

def _ols_arx(u, y, na, nb, nk, a0, b0):
    """The test's own ARX least squares: rows k with all regressors inside [a0, b0)."""
    rows, tgt = [], []
    for k in range(a0 + max(na, nk + nb - 1), b0):
        rows.append([-y[k - i] for i in range(1, na + 1)] + [u[k - nk - j] for j in range(nb)])
        tgt.append(y[k])
    phi, tgt = np.array(rows), np.array(tgt)
    theta = np.linalg.lstsq(phi, tgt, rcond=None)[0]
    e = tgt - phi @ theta
    cov = (e @ e) / (len(tgt) - na - nb) * np.linalg.inv(phi.T @ phi)
    return theta, np.sqrt(np.diag(cov))


@pytest.mark.parametrize("na,nb,nk,rng", [(2, 2, 3, None), (3, 2, 0, "0:200"), (1, 3, 5, "40:250")])
def test_arx_equals_ordinary_least_squares_on_gas_furnace(capsys, na, nb, nk, rng):
    raw = np.genfromtxt(DATA / "gas_furnace.csv", delimiter=",", names=True)
    assert len(raw) == 296
    args = [DATA / "gas_furnace.csv", "--ts", 9, "--input", "gas_rate_cfm", "--output", "co2_pct",
            "--model", f"arx:{na},{nb},{nk}", "--detrend", "mean"]
    a0, b0 = (0, 296) if rng is None else map(int, rng.split(":"))
    if rng:
        args += ["--estimate", rng]
    d = run_json(capsys, *args)
    u = raw["gas_rate_cfm"] - raw["gas_rate_cfm"][a0:b0].mean()     # --detrend mean: estimation-range means
    y = raw["co2_pct"] - raw["co2_pct"][a0:b0].mean()
    theta, se = _ols_arx(u, y, na, nb, nk, a0, b0)
    assert d["model"] == "arx" and (d["na"], d["nb"], d["nk"]) == (na, nb, nk)
    assert d["A"][0] == 1.0 and len(d["A"]) == na + 1
    assert np.allclose(d["A"][1:], theta[:na], rtol=0, atol=1e-10)
    assert len(d["B"]) == nk + nb and d["B"][:nk] == [0.0] * nk          # MATLAB order: nk leading zeros
    assert np.allclose(d["B"][nk:], theta[na:], rtol=0, atol=1e-10)
    assert np.allclose([d["stderr"][f"a{i + 1}"] for i in range(na)] + [d["stderr"][f"b{j + 1}"] for j in range(nb)],
                       se, rtol=1e-8)
    assert d["ts"] == 9.0 and d["n_estimate"] == b0 - a0


def test_gas_furnace_arx_gain_agrees_with_box_jenkins(capsys):
    """Box & Jenkins' transfer function for Series J, -(0.53 + 0.37B + 0.51B^2)/(1 - 0.57B) x(t-3),
    has the steady-state gain -1.41/0.43 = -3.28 % CO2 per unit of coded gas rate."""
    d = run_json(capsys, DATA / "gas_furnace.csv", "--ts", 9, "--input", "gas_rate_cfm", "--output", "co2_pct",
                 "--model", "arx:2,2,3", "--detrend", "mean")
    assert d["static_gain"] == pytest.approx(-1.41 / 0.43, rel=0.15)
    assert d["static_gain"] == pytest.approx(sum(d["B"]) / sum(d["A"]), rel=1e-12)


# ---------------------------------------------------------------- fit definition

def test_fit_percent_hand_computation():
    assert sysid.fit_percent([1, 2, 3, 4], [1, 2, 3, 3]) == pytest.approx(100 * (1 - 1 / math.sqrt(5)), abs=1e-12)
    assert sysid.fit_percent([1, 2, 3, 4], [1, 2, 3, 4]) == 100.0
    assert sysid.fit_percent([1, 2, 3, 4], [2.5] * 4) == pytest.approx(0.0, abs=1e-12)


def test_fit_percent_is_simulation_with_the_stated_initial_conditions(capsys):
    args = (DATA / "gas_furnace.csv", "--ts", 9, "--input", "gas_rate_cfm", "--output", "co2_pct",
            "--model", "arx:2,2,3", "--detrend", "mean", "--validate", "0:296")
    zero = run_json(capsys, *args, "--init", "zero")
    est = run_json(capsys, *args, "--init", "estimate")
    raw = np.genfromtxt(DATA / "gas_furnace.csv", delimiter=",", names=True)
    u = raw["gas_rate_cfm"] - raw["gas_rate_cfm"].mean()
    y = raw["co2_pct"] - raw["co2_pct"].mean()
    yhat = sig.lfilter(zero["B"], zero["A"], u)            # simulation from rest, not one-step prediction
    hand = 100 * (1 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean()))
    assert zero["fit_percent"] == pytest.approx(hand, abs=1e-9)
    assert est["fit_percent"] >= zero["fit_percent"]       # estimating the initial state can only help
    assert zero["init"] == "zero" and est["init"] == "estimate"


# ------------------------------------------------------------------------ readers

def test_csv_and_parquet_give_the_same_model(capsys, fopdt_data, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq
    path, u, y = fopdt_data
    pq.write_table(pa.table({"time_s": np.arange(len(u)) * TS, "u": u, "y": y}), tmp_path / "d.parquet")
    common = ("--input", "u", "--output", "y", "--model", "fopdt", "--estimate", "0:3000", "--validate", "3000:")
    a = run_json(capsys, path, "--time", "t", *common)
    b = run_json(capsys, tmp_path / "d.parquet", "--time", "time_s", *common)
    assert b["format"] == "parquet" and a["format"] == "csv"
    for k in ("K", "tau", "theta"):
        assert a["params"][k] == pytest.approx(b["params"][k], rel=1e-9)


def test_hil_timeseries_log(capsys, tmp_path):
    """The HIL's own CSV writer and columns; --time t_s, vel_cmd_m_s -> wob_n."""
    from rigloop_hil.report import COLUMNS, Log
    n = 5000
    u = 2e-3 + prbs(n, 30, seed=11, amp=5e-4)                  # m/s around an operating point
    k_true, tau, theta = 4.0e4, 0.5, 0.06                       # N/(m/s), s, s
    w = 150.0 + truth([k_true], [tau, 1.0], theta, u - 2e-3)
    w = w + np.random.default_rng(12).normal(0.0, 0.2, n)
    log = Log()
    for i in range(n):
        row = {c: 0.0 for c in COLUMNS}
        row.update(t_s=round((i + 1) * TS, 3), vel_cmd_m_s=u[i], wob_n=w[i], mse_pa=math.nan)
        log.append(tuple(row[c] for c in COLUMNS))
    log.write_csv(tmp_path / "timeseries.csv")
    d = run_json(capsys, tmp_path / "timeseries.csv", "--time", "t_s", "--input", "vel_cmd_m_s", "--output", "wob_n",
                 "--model", "fopdt", "--detrend", "mean", "--estimate", "0:2500", "--validate", "2500:",
                 "--operating-point", "wob=150")
    assert abs(d["params"]["K"] - k_true) / k_true < 0.05 and abs(d["params"]["tau"] - tau) / tau < 0.05
    assert abs(d["params"]["theta"] - theta) < TS and d["fit_percent"] > 95
    assert d["resampling"]["method"] == "none" and d["ts"] == pytest.approx(TS, rel=1e-9)
    assert d["trend"]["output_offset"] == pytest.approx(np.mean(w[:2500]))
    assert d["operating_point"] == {"wob": 150.0}
    # the means over a finite record miss the operating point by a little; the fitted
    # output offset absorbs it, so the right model's residuals stay white on validation
    assert abs(d["output_offset"]) < 2.0 and d["residual_tests"]["pass"]


def test_output_offset_is_fitted_without_detrend(capsys, fopdt_data, tmp_path):
    _, u, y = fopdt_data
    path = write_csv(tmp_path / "abs.csv", {"t": np.arange(len(u)) * TS, "u": u + 3.0, "y": y + 1000.0})
    d = run_json(capsys, path, "--time", "t", "--input", "u", "--output", "y", "--model", "fopdt",
                 "--estimate", "0:3000", "--validate", "3000:")
    assert d["detrend"] == "none" and d["output_offset"] == pytest.approx(1000.0 - 5.0 * 3.0, abs=0.5)
    assert abs(d["params"]["K"] - 5.0) / 5.0 < 0.05 and d["fit_percent"] >= 95.0


def _write_candump(path: Path, u: np.ndarray, w: np.ndarray, meas_offset: float = 0.005) -> None:
    """DrawworksCmd every 10 ms, CtrlMeas 5 ms later, plus unrelated traffic, encoded from the DBC."""
    import can
    import cantools
    from rigloop.firmware_tools import paths
    db = cantools.database.load_file(str(paths.dbc_path()))
    cmd, meas, hb = (db.get_message_by_name(m) for m in ("DrawworksCmd", "CtrlMeas", "Heartbeat"))
    with can.io.CanutilsLogWriter(str(path), channel="rig") as wr:
        for i in range(len(u)):
            t = 100.0 + i * TS
            wr.on_message_received(can.Message(timestamp=t, arbitration_id=cmd.frame_id, is_extended_id=False,
                                               data=cmd.encode({"VelocityCmd": u[i], "DrawworksEnable": 1, "Brake": 0})))
            wr.on_message_received(can.Message(timestamp=t + 0.002, arbitration_id=hb.frame_id, is_extended_id=False,
                                               data=hb.encode({"HeartbeatCounter": i % 256})))
            wr.on_message_received(can.Message(timestamp=t + meas_offset, arbitration_id=meas.frame_id,
                                               is_extended_id=False,
                                               data=meas.encode({"Wob": w[i], "BitRpm": 0.0, "BitDepth": 0.0})))


def test_candump_log_decoded_through_the_dbc(capsys, tmp_path):
    n = 4000
    u = prbs(n, 30, seed=21, amp=1e-3)
    k_true, tau, theta = 3.0e4, 0.4, 0.05
    w = truth([k_true], [tau, 1.0], theta, u) + np.random.default_rng(22).normal(0.0, 0.3, n)
    _write_candump(tmp_path / "bus.log", u, w)
    d = run_json(capsys, tmp_path / "bus.log", "--input", "DrawworksCmd.VelocityCmd", "--output", "CtrlMeas.Wob",
                 "--model", "fopdt", "--estimate", "0:2000", "--validate", "2000:")
    assert d["format"] == "can" and "zero-order hold" in d["resampling"]["method"]
    assert d["ts"] == pytest.approx(TS, abs=1e-9) and d["units"] == {"input": "m/s", "output": "N"}
    assert abs(d["params"]["K"] - k_true) / k_true < 0.05 and abs(d["params"]["tau"] - tau) / tau < 0.05
    assert abs(d["params"]["theta"] - theta) < TS and d["fit_percent"] > 95
    # the held samples are the encoded values (DBC scaling 1e-6 m/s, 0.1 N)
    rec = sysid.load(tmp_path / "bus.log", "DrawworksCmd.VelocityCmd", "CtrlMeas.Wob")
    # grid from the later first frame (CtrlMeas, 100.005 s) to the earlier last one (DrawworksCmd, 139.99 s)
    assert len(rec.u) == n - 1 and rec.resampling["t0_s"] == pytest.approx(100.005)
    assert np.allclose(rec.u, np.round(u[:-1] / 1e-6) * 1e-6, atol=1e-12)
    assert np.allclose(rec.y, np.round(w[:-1] / 0.1) * 0.1, atol=1e-6)


def test_nonuniform_time_is_resampled_and_stated(capsys, tmp_path):
    rng = np.random.default_rng(31)
    n = 6000
    t = np.arange(n) * TS + rng.uniform(-0.002, 0.002, n)      # jittered sample instants
    t[0] = 0.0
    over = 100                                                 # the plant on a 0.1 ms grid
    u_fine = np.repeat(prbs(n // 25 + 1, 1, seed=32), 25 * over)[:n * over]
    bd, ad, _ = sig.cont2discrete(([5.0], [0.8, 1.0]), TS / over, "zoh")
    d_fine = int(round(0.12 / (TS / over)))
    y_fine = sig.lfilter(np.ravel(bd), ad, np.concatenate([np.zeros(d_fine), u_fine])[:n * over])
    idx = np.clip(np.round(t / (TS / over)).astype(int), 0, n * over - 1)
    path = write_csv(tmp_path / "jitter.csv", {"t": t, "u": u_fine[idx], "y": y_fine[idx]})
    d = run_json(capsys, path, "--time", "t", "--input", "u", "--output", "y", "--model", "fopdt",
                 "--estimate", "0:3000", "--validate", "3000:")
    r = d["resampling"]
    assert r["method"] == "input zero-order hold, output linear interpolation" and r["uniform"] is False
    assert r["ts"] == pytest.approx(TS, rel=0.01) and r["n_in"] == n
    assert abs(d["params"]["K"] - 5.0) / 5.0 < 0.05 and abs(d["params"]["tau"] - 0.8) / 0.8 < 0.05
    assert abs(d["params"]["theta"] - 0.12) < 2 * TS and d["fit_percent"] > 90


def test_resampling_by_hand():
    table = sysid.Table(Path("x.csv"), "csv", ["t", "u", "y"],
                        {"t": np.array([0.0, 0.1, 0.25, 0.3, 0.4]), "u": np.array([1.0, 2.0, 3.0, 4.0, 5.0]),
                         "y": np.array([0.0, 1.0, 2.5, 3.0, 8.0])}, np.arange(2, 7), "line")
    rec = sysid.prepare(table, "u", "y", "t", 0.1)
    assert rec.ts == 0.1 and rec.resampling["method"].startswith("input zero-order hold")
    assert np.allclose(rec.u, [1.0, 2.0, 2.0, 4.0, 5.0])      # held: t=0.2 still has the 0.1 s sample
    assert np.allclose(rec.y, [0.0, 1.0, 2.0, 3.0, 8.0])      # interpolated between 0.1 s and 0.25 s


# --------------------------------------------------------------- order search

def test_order_search_finds_the_arx_structure(capsys, tmp_path):
    rng = np.random.default_rng(41)
    n = 2000
    u = prbs(n, 4, seed=42)
    a_true = [1.0, -1.5, 0.7]                           # ARX data: the noise enters through 1/A(q)
    y = sig.lfilter([0, 0, 0, 1.0, 0.5], a_true, u) + sig.lfilter([1.0], a_true, rng.normal(0, 0.05, n))
    path = write_csv(tmp_path / "arx.csv", {"u": u, "y": y})
    d = run_json(capsys, path, "--ts", 1, "--input", "u", "--output", "y", "--order-search", "arx:1-3,1-3,1-5",
                 "--estimate", "0:1000", "--validate", "1000:")
    s = d["order_search"]
    assert len(s["candidates"]) == 45 and s["criterion"] == "aic"
    assert all({"na", "nb", "nk", "fit_percent", "aic", "mdl"} <= set(c) for c in s["candidates"])
    assert [c["aic"] for c in s["candidates"]] == sorted(c["aic"] for c in s["candidates"])
    assert s["best"]["nk"] == 3 and s["best"]["na"] >= 2 and s["best_mdl"] == {"na": 2, "nb": 2, "nk": 3}
    assert d["model"] == "arx" and (d["na"], d["nb"], d["nk"]) == tuple(s["best"].values())
    assert d["fit_percent"] > 95


# -------------------------------------------------------------------- the CLI

@pytest.mark.slow
def test_cli_json_out_and_plot(capsys, fopdt_data, tmp_path):
    path, _, _ = fopdt_data
    out, png = tmp_path / "model.json", tmp_path / "fit.png"
    code, stdout, err = run(capsys, path, "--time", "t", "--input", "u", "--output", "y", "--model", "fopdt",
                            "--estimate", "0:3000", "--validate", "3000:", "--json", "--out", out, "--plot", png,
                            "--operating-point", "wob=150", "layer=sandstone")
    assert code == 0, err
    d = json.loads(stdout)
    for key in ("model", "params", "stderr", "fit_percent", "ts", "resampling", "detrend", "n_estimate", "n_validate",
                "residual_tests", "operating_point", "input", "output", "init", "warnings"):
        assert key in d, key
    assert d["model"] == "fopdt" and set(d["params"]) == {"K", "tau", "theta"} == set(d["stderr"])
    assert d["operating_point"] == {"wob": 150.0, "layer": "sandstone"}
    assert (d["n_estimate"], d["n_validate"], d["detrend"], d["input"], d["output"]) == (3000, 3000, "none", "u", "y")
    assert json.loads(out.read_text()) == d
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000
    code, stdout, _ = run(capsys, path, "--time", "t", "--input", "u", "--output", "y", "--model", "fopdt",
                          "--estimate", "0:3000", "--validate", "3000:")
    assert code == 0 and "K" in stdout and "fit (validation 3000:6000)" in stdout and "whiteness" in stdout


def test_min_fit_fails_with_exit_1(capsys, fopdt_data):
    path, _, _ = fopdt_data
    code, _, err = run(capsys, path, "--time", "t", "--input", "u", "--output", "y", "--model", "fopdt",
                       "--estimate", "0:3000", "--validate", "3000:", "--min-fit", 99.9)
    assert code == 1 and "below --min-fit" in err


def test_help_has_examples(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "examples" in out and "--order-search" in out


# --------------------------------------------------------------------- bad input

@pytest.fixture
def good(tmp_path):
    n = 400
    u = prbs(n, 10, seed=51)
    return tmp_path, u, truth([1.0], [0.1, 1.0], 0.02, u)


def expect_error(capsys, *args, words=()):
    code, _, err = run(capsys, *args)
    assert code == 2, err
    for w in words:
        assert w in err, (w, err)
    return err


def test_constant_input_is_refused(capsys, good):
    tmp, _, y = good
    p = write_csv(tmp / "c.csv", {"u": np.full(len(y), 0.3), "y": y})
    expect_error(capsys, p, "--ts", 0.01, "--input", "u", "--output", "y", "--model", "fopdt",
                 words=("'u'", "constant", "no excitation"))


def test_too_few_samples_are_refused(capsys, good):
    tmp, u, y = good
    p = write_csv(tmp / "s.csv", {"u": u, "y": y})
    expect_error(capsys, p, "--ts", 0.01, "--input", "u", "--output", "y", "--model", "sopdt", "--estimate", "0:30",
                 words=("30 samples", "needs at least 40"))
    expect_error(capsys, p, "--ts", 0.01, "--input", "u", "--output", "y", "--model", "arx:4,4,1",
                 "--estimate", "0:60", words=("60 samples", "8 parameters needs at least 80"))
    expect_error(capsys, p, "--ts", 0.01, "--input", "u", "--output", "y", "--model", "arx:1,1,90",
                 "--estimate", "0:100", words=("leaves 10 regression rows", "at least 20"))


def test_nans_are_reported_and_dropped_only_on_request(capsys, good):
    tmp, u, y = good
    y = y.copy()
    y[[10, 11, 200]] = np.nan
    p = write_csv(tmp / "n.csv", {"t": np.arange(len(u)) * 0.01, "u": u, "y": y})
    args = (p, "--time", "t", "--input", "u", "--output", "y", "--model", "fopdt")
    expect_error(capsys, *args, words=("3 samples with NaN", "lines 12, 13, 202", "--dropna"))
    code, out, err = run(capsys, *args, "--dropna", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert any("dropped 3 samples" in w for w in d["warnings"])
    assert d["resampling"]["method"] != "none" and d["n_samples"] == len(u)     # the gaps were resampled


def test_non_monotonic_time_is_refused(capsys, good):
    tmp, u, y = good
    t = np.arange(len(u)) * 0.01
    t[100], t[101] = t[101], t[100]
    p = write_csv(tmp / "m.csv", {"t": t, "u": u, "y": y})
    expect_error(capsys, p, "--time", "t", "--input", "u", "--output", "y", "--model", "fopdt",
                 words=("'t'", "does not increase at line 103 (t = 1.01 then 1)", "sort"))


def test_missing_columns_list_the_available_ones(capsys, good):
    tmp, u, y = good
    p = write_csv(tmp / "x.csv", {"time": np.arange(len(u)) * 0.01, "u": u, "y": y})
    expect_error(capsys, p, "--time", "time", "--input", "vel", "--output", "y", "--model", "fopdt",
                 words=("no column 'vel'", "line 1", "columns are time, u, y"))
    expect_error(capsys, p, "--input", "u", "--output", "y", "--model", "fopdt", words=("--time", "--ts"))


def test_garbage_files_are_refused(capsys, tmp_path):
    (tmp_path / "bin.csv").write_bytes(bytes(range(256)) * 8)
    (tmp_path / "bad.parquet").write_bytes(b"PAR1 not really")
    (tmp_path / "bad.log").write_text("hello world\nthis is not a candump\n")
    (tmp_path / "bad.blf").write_bytes(bytes(range(256)) * 8)
    common = ("--input", "a", "--output", "b", "--ts", 0.01, "--model", "fopdt")
    expect_error(capsys, tmp_path / "bin.csv", *common, words=("bin.csv", "not a text CSV"))
    expect_error(capsys, tmp_path / "bad.parquet", *common, words=("bad.parquet", "not a readable Parquet"))
    expect_error(capsys, tmp_path / "bad.log", *common, words=("bad.log", "not a readable CAN log"))
    expect_error(capsys, tmp_path / "bad.blf", *common, words=("bad.blf", "not a readable CAN log"))
    expect_error(capsys, tmp_path / "none.csv", *common, words=("none.csv", "no such file"))


def test_can_log_unknown_signal_lists_the_logs_signals(capsys, tmp_path):
    u = prbs(300, 10, seed=61, amp=1e-3)
    _write_candump(tmp_path / "bus.log", u, 1e4 * u)
    expect_error(capsys, tmp_path / "bus.log", "--input", "DrawworksCmd.Velocity", "--output", "CtrlMeas.Wob",
                 "--model", "fopdt", words=("'DrawworksCmd.Velocity'", "DrawworksCmd.VelocityCmd", "CtrlMeas.Wob",
                                            "Heartbeat.HeartbeatCounter"))
    expect_error(capsys, tmp_path / "bus.log", "--input", "TopDriveCmd.DutyCmd", "--output", "CtrlMeas.Wob",
                 "--model", "fopdt", words=("no TopDriveCmd frames",))


def test_usage_errors(capsys, good):
    tmp, u, y = good
    p = write_csv(tmp / "g.csv", {"u": u, "y": y})
    common = (p, "--ts", 0.01, "--input", "u", "--output", "y")
    expect_error(capsys, *common, "--model", "arx:2,2", words=("arx:NA,NB,NK",))
    expect_error(capsys, *common, "--model", "tf:2,2", words=("NZ < NP",))
    expect_error(capsys, *common, "--model", "arx:2,2,1", "--delay", "0.1", words=("nk",))
    expect_error(capsys, *common, "--model", "fopdt", "--estimate", "300:100", words=("--estimate", "no samples"))
    expect_error(capsys, *common, "--model", "fopdt", "--validate", "a:b", words=("A:B",))
    expect_error(capsys, *common, "--model", "fopdt", "--operating-point", "wob", words=("KEY=VALUE",))
    expect_error(capsys, *common, words=("--model", "--order-search"))
    expect_error(capsys, *common, "--model", "fopdt", "--ts", "-1")


def test_a_fit_that_does_not_converge_is_an_error(capsys, fopdt_data):
    path, _, _ = fopdt_data
    expect_error(capsys, path, "--time", "t", "--input", "u", "--output", "y", "--model", "sopdt", "--max-nfev", 2,
                 words=("did not converge", "--delay"))


def test_nonsense_fits_are_flagged(capsys, good, fopdt_data):
    tmp, u, _ = good
    static = 3.0 * np.concatenate([np.zeros(2), u[:-2]]) + np.random.default_rng(71).normal(0, 0.01, len(u))
    p = write_csv(tmp / "static.csv", {"u": u, "y": static})
    d = run_json(capsys, p, "--ts", 0.01, "--input", "u", "--output", "y", "--model", "fopdt")
    assert any(w.startswith("tau = ") and ("lower bound" in w or "do not resolve" in w) for w in d["warnings"]), \
        d["warnings"]
    path, _, _ = fopdt_data                               # true delay 0.125 s, search bound 0.05 s
    d = run_json(capsys, path, "--time", "t", "--input", "u", "--output", "y", "--model", "fopdt",
                 "--max-delay", 0.05, "--estimate", "0:3000", "--validate", "3000:")
    assert any("search bound" in w for w in d["warnings"]), d["warnings"]
    assert d["params"]["theta"] == pytest.approx(0.05, abs=1e-6) and d["params"]["tau"] > 0
