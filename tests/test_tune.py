"""rigloop tune: tuning formulas by hand, margins against python-control computed
independently here, Skogestad's SIMC robustness figures, the Ms requirement and exit
codes, the schedule file through the firmware's own validator, the firmware PID
against the predicted step, and bad input.

Tolerances are stated where they are used.  No wall-clock timing.
"""
from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest

from rigloop import cli
from rigloop.firmware_tools import fwconfig
from rigloop.control import schedule
from rigloop.control import tune as T

DT = 0.01
TF = 0.05


def model(kind="fopdt", K=2.0e4, tau=0.5, tau2=0.1, theta=0.03, at=0.05, var="depth"):
    t2 = tau2 if kind == "sopdt" else 0.0
    return T.Model("m.json", kind, K, tau, t2, theta, DT, var, at)


def write_model(path, kind="fopdt", at=None, **params):
    p = {"fopdt": {"K": 2.0e4, "tau": 0.5, "theta": 0.03},
         "sopdt": {"K": 2.0e4, "tau1": 0.5, "tau2": 0.1, "theta": 0.03}}.get(kind, {"K": 1.0})
    p.update(params)
    doc = {"model": kind, "params": p, "stderr": {}, "ts": DT, "input": "vel_cmd_m_s", "output": "wob_n",
           "fit_percent": 97.0, "operating_point": at if at is not None else {"depth": 0.05}}
    path.write_text(json.dumps(doc))
    return path


def tune_cli(capsys, *args):
    rc = cli.main(["tune", *map(str, args)])
    out = capsys.readouterr()
    return rc, out.out, out.err


# ---------------------------------------------------------------- formulas by hand

def test_simc_fopdt_gains_match_the_formulas():
    # K = 2, tau = 10, theta = 0.5, tau_c = theta: Kc = 10/(2*(0.5+0.5)) = 5,
    # Ti = min(10, 4*(1.0)) = 4, parallel kp = 5, ki = 5/4, kd = 0
    m = model(K=2.0, tau=10.0, theta=0.5)
    g = T.tune(m, "simc", "pi", dt=DT)
    assert (g.kc, g.ti_s, g.td_s, g.tau_c) == pytest.approx((5.0, 4.0, 0.0, 0.5), rel=1e-12)
    assert g.parallel() == pytest.approx((5.0, 1.25, 0.0), rel=1e-12)
    # tau <= 8 theta: Ti = tau.  tau = 2: Kc = 2/(2*1) = 1, Ti = min(2, 4) = 2
    g = T.tune(model(K=2.0, tau=2.0, theta=0.5), "simc", "pi", dt=DT)
    assert (g.kc, g.ti_s) == pytest.approx((1.0, 2.0), rel=1e-12)
    # --tau-c 1.5: Kc = 10/(2*2) = 2.5, Ti = min(10, 8) = 8;  --tau-c-factor 3 -> the same
    for kw in ({"tau_c": 1.5}, {"tau_c_factor": 3.0}):
        g = T.tune(m, "simc", "pi", dt=DT, **kw)
        assert (g.kc, g.ti_s, g.tau_c) == pytest.approx((2.5, 8.0, 1.5), rel=1e-12)


def test_simc_sopdt_pid_series_to_parallel():
    # K = 2, tau1 = 4, tau2 = 1, theta = 0.25, tau_c = theta: Kc = 4/(2*0.5) = 4,
    # Ti = min(4, 4*0.5) = 2, Td = tau2 = 1 (series);
    # parallel: kp = Kc(1 + Td/Ti) = 6, ki = Kc/Ti = 2, kd = Kc*Td = 4
    m = T.Model("m", "sopdt", 2.0, 4.0, 1.0, 0.25, DT, "depth", 0.0)
    g = T.tune(m, "simc", "pid", dt=DT)
    assert g.form == "series"
    assert (g.kc, g.ti_s, g.td_s) == pytest.approx((4.0, 2.0, 1.0), rel=1e-12)
    assert g.parallel() == pytest.approx((6.0, 2.0, 4.0), rel=1e-12)
    # PI on the SOPDT: half rule tau = 4.5, theta = 0.75; Kc = 4.5/(2*1.5) = 1.5, Ti = min(4.5, 6)
    g = T.tune(m, "simc", "pi", dt=DT)
    assert (g.kc, g.ti_s, g.td_s) == pytest.approx((1.5, 4.5, 0.0), rel=1e-12)
    assert any("half rule" in n for n in g.notes)


def test_imc_and_lambda_formulas_and_defaults():
    m = model(K=2.0, tau=10.0, theta=0.5)
    # IMC PI, default lambda = max(1.7*0.5, 0.1*10) = 1.0: Kc = 10/(2*1.5), Ti = 10
    g = T.tune(m, "imc", "pi", dt=DT)
    assert (g.tau_c, g.kc, g.ti_s, g.td_s) == pytest.approx((1.0, 10 / 3, 10.0, 0.0), rel=1e-12)
    # IMC PID (ideal), default lambda = max(0.8*0.5, 1.0) = 1.0:
    # Kc = (20 + 0.5)/(2*(2 + 0.5)) = 4.1, Ti = 10.25, Td = 5/20.5; parallel kp = Kc
    g = T.tune(m, "imc", "pid", dt=DT)
    assert g.form == "ideal"
    assert (g.kc, g.ti_s, g.td_s) == pytest.approx((4.1, 10.25, 5 / 20.5), rel=1e-12)
    assert g.parallel() == pytest.approx((4.1, 4.1 / 10.25, 4.1 * 5 / 20.5), rel=1e-12)
    # lambda PI, default lambda = tau = 10: Kc = 10/(2*10.5), Ti = 10
    g = T.tune(m, "lambda", "pi", dt=DT)
    assert (g.tau_c, g.kc, g.ti_s) == pytest.approx((10.0, 10 / 21, 10.0), rel=1e-12)
    # SOPDT PID: IMC (ideal) and lambda (series, Ti = tau1, Td = tau2) are the same controller
    s = T.Model("m", "sopdt", 2.0, 4.0, 1.0, 0.25, DT, "depth", 0.0)
    a = T.tune(s, "imc", "pid", tau_c=1.0, dt=DT).parallel()
    b = T.tune(s, "lambda", "pid", tau_c=1.0, dt=DT).parallel()
    assert a == pytest.approx(b, rel=1e-12)
    assert b == pytest.approx((5 / 2.5, 1 / 2.5, 4 / 2.5), rel=1e-12)   # kp=(t1+t2)/(k(l+th)), ki=1/(k(l+th))


def test_delay_below_one_sample_uses_the_zero_order_hold():
    g = T.tune(model(K=2.0, tau=1.0, theta=0.0), "simc", "pi", dt=DT)
    # theta_eff = dt/2 = 0.005, tau_c = theta_eff: Kc = 1/(2*0.01)
    assert g.tuned_on["theta"] == pytest.approx(0.005)
    assert g.kc == pytest.approx(50.0)
    assert any("zero-order hold" in n for n in g.notes)
    # one sample or more: theta as given
    assert T.tune(model(K=2.0, tau=1.0, theta=0.02), "simc", "pi", dt=DT).tuned_on["theta"] == 0.02


# ---------------------------------------------------------------- margins vs python-control

def _loop_by_hand(K, tau, theta, kp, ki, kd, dt=DT, tf=TF, tau2=None):
    """The firmware loop built here from its equations, not from rigloop.control.tune:
    ZOH plant K(1-a)/(z-a) (or control.c2d of the SOPDT) times z**-d, and
    C(z) = kp + ki*dt*z/(z-1) + kd/(tf+dt)*(z-1)/(z - tf/(tf+dt))."""
    z = control.tf([1, 0], [1], dt)
    d = int(round(theta / dt))
    if tau2 is None:
        a = math.exp(-dt / tau)
        P = K * (1 - a) / (z - a)
    else:
        P = control.c2d(control.tf([K], np.polymul([tau, 1], [tau2, 1])), dt, "zoh")
    P = P * control.tf([1], [1] + [0] * d, dt)
    Cr = kp + ki * dt * z / (z - 1)
    C = Cr + (kd / (tf + dt) * (z - 1) / (z - tf / (tf + dt)) if kd else 0)
    return P, C, Cr


CASES = [  # (kind, rule, controller, tau_c)
    ("fopdt", "simc", "pi", None),
    ("fopdt", "imc", "pid", None),
    ("sopdt", "simc", "pid", 0.06),
    ("fopdt", "simc", "pi", 0.005),   # aggressive
]


@pytest.mark.parametrize("kind, rule, ctrl, tau_c", CASES)
def test_margins_and_ms_equal_python_control(kind, rule, ctrl, tau_c):
    m = model(kind)
    p = T.check(m, T.tune(m, rule, ctrl, tau_c=tau_c, dt=DT), DT, TF, 1.7)
    P, C, _ = _loop_by_hand(m.K, m.tau1, m.theta, p["kp"], p["ki"], p["kd"],
                            tau2=m.tau2 if kind == "sopdt" else None)
    L = C * P
    gm, pm, sm, *_ = control.stability_margins(L, method="poly")
    # tolerance: 1e-6 relative on GM and Ms, 1e-4 deg on PM (both refine crossings to ~1e-12)
    assert p["gm"] == pytest.approx(gm, rel=1e-6)
    assert p["pm_deg"] == pytest.approx(pm, abs=1e-4)
    assert p["ms"] == pytest.approx(1 / sm, rel=1e-6)
    # and Ms by direct evaluation of |S| = |1/(1 + L)| on a dense linear grid up to pi/dt
    w = np.linspace(1e-3, math.pi / DT, 400001)
    s = np.abs(1 / (1 + L(np.exp(1j * w * DT))))
    assert p["ms"] >= s.max() * (1 - 1e-9)
    assert p["ms"] == pytest.approx(s.max(), rel=1e-4)      # grid spacing 8e-4 rad/s


@pytest.mark.parametrize("kind, rule, ctrl, tau_c", CASES[:3])
def test_predicted_step_equals_python_control_step_info(kind, rule, ctrl, tau_c):
    m = model(kind)
    p = T.check(m, T.tune(m, rule, ctrl, tau_c=tau_c, dt=DT), DT, TF, 1.7)
    P, C, Cr = _loop_by_hand(m.K, m.tau1, m.theta, p["kp"], p["ki"], p["kd"],
                             tau2=m.tau2 if kind == "sopdt" else None)
    Tr = control.minreal(Cr * P / (1 + C * P), verbose=False)   # derivative on y: not in the set-point path
    info = control.step_info(Tr, T=np.arange(0, 8, DT), SettlingTimeThreshold=0.02)
    assert p["overshoot_pct"] == pytest.approx(info["Overshoot"], abs=0.01)
    assert p["settling_s"] == pytest.approx(info["SettlingTime"], abs=DT + 1e-9)


def test_derivative_on_measurement_gives_less_overshoot_than_on_error():
    # the set-point path lacks the D term: with it on the error the step would kick harder
    m = model("sopdt")
    p = T.check(m, T.tune(m, "simc", "pid", tau_c=0.06, dt=DT), DT, TF, 1.7)
    P, C, _ = _loop_by_hand(m.K, m.tau1, m.theta, p["kp"], p["ki"], p["kd"], tau2=m.tau2)
    on_error = control.step_info(control.minreal(C * P / (1 + C * P), verbose=False), T=np.arange(0, 8, DT))
    assert p["overshoot_pct"] < on_error["Overshoot"] - 1.0


# ---------------------------------------------------------------- SIMC's known robustness

def test_simc_tau_c_equal_theta_has_skogestads_margins():
    """Skogestad (2003), table for tau_c = theta, continuous loop (points[].pade):
    tau <= 8 theta (Ti = tau): GM 3.14, PM 61.4 deg, Ms 1.59 (the loop is exactly
    e^(-theta s)/(2 theta s), so GM = pi and PM = 90 - 90/pi deg);
    lag-dominant tau >> 8 theta (Ti = 8 theta): GM 2.96, PM 46.9 deg, Ms 1.70.
    Tolerance: 1 % on GM and Ms, 0.5 deg on PM (Pade(6) delay)."""
    dt = 0.0005
    m = T.Model("m", "fopdt", 2.0, 0.4, 0.0, 0.1, dt, "depth", 0.0)
    p = T.check(m, T.tune(m, "simc", "pi", dt=dt), dt, TF, 1.7)["pade"]
    assert p["gm"] == pytest.approx(math.pi, rel=0.01)
    assert p["pm_deg"] == pytest.approx(90 - 90 / math.pi, abs=0.5)
    assert p["ms"] == pytest.approx(1.59, rel=0.01)
    m = T.Model("m", "fopdt", 2.0, 100.0, 0.0, 0.1, dt, "depth", 0.0)
    r = T.check(m, T.tune(m, "simc", "pi", dt=dt), dt, TF, 1.7)
    assert r["pade"]["gm"] == pytest.approx(2.96, rel=0.01)
    assert r["pade"]["pm_deg"] == pytest.approx(46.9, abs=0.5)
    assert r["pade"]["ms"] == pytest.approx(1.70, rel=0.01)
    # the sampled loop at dt = theta/200 is close to the continuous one (ZOH adds dt/2 of delay)
    assert r["ms"] == pytest.approx(r["pade"]["ms"], rel=0.01)
    # Ms bounds the margins: GM >= Ms/(Ms - 1), PM >= 2 asin(1/(2 Ms))
    assert r["gm"] >= r["ms"] / (r["ms"] - 1)
    assert r["pm_deg"] >= math.degrees(2 * math.asin(1 / (2 * r["ms"])))


# ---------------------------------------------------------------- the firmware's own PID

def test_firmware_pid_with_the_schedule_integers_follows_the_prediction(tmp_path):
    """The firmware PID (firmware/lib/pid.py, fixed point, gains from the written
    schedule) on the same sampled FOPDT follows tune's predicted set-point step:
    |y_fw - y_pred| < 0.5 % of the step for a 100 N step."""
    from gainsched import GainSchedule
    from pid import PID
    m = model("sopdt")
    res = T.run([write_model(tmp_path / "m.json", "sopdt")], controller="pid", tau_c=0.06, tf_s=TF, dt=DT)
    T.write_schedule(tmp_path / "s.json", res)
    sched = GainSchedule(schedule.read(tmp_path / "s.json"))
    pid = PID(-(1 << 21) + 1, (1 << 21) - 1)
    sched.apply(500, pid)
    loop = T.make_loop(m, res["points"][0]["kp"], res["points"][0]["ki"], res["points"][0]["kd"], TF, DT)
    n = 300
    pred = T.step_setpoint(loop, n)
    A, B, C = loop.ss
    x = np.zeros(A.shape[0])
    buf = [0.0] * loop.d
    got = []
    for _ in range(n):
        y_n = float((C @ x)[0])                               # WOB, N (the model maps m/s to N)
        got.append(y_n / 100.0)
        u_umps = pid.step(1000, int(round(y_n * 10)), True)   # set point 100 N = 1000 x 0.1 N
        buf.append(u_umps * 1e-6)
        x = A @ x + B[:, 0] * buf.pop(0)
    assert np.max(np.abs(np.array(got) - pred)) < 0.005
    assert max(got) > 1.0   # it does overshoot, like the prediction says
    assert (max(got) - 1) * 100 == pytest.approx(res["points"][0]["overshoot_pct"], abs=0.5)


# ---------------------------------------------------------------- the step through the actuator limits

def soft_cement_like():
    """A soft-cement FOPDT from the HIL (the free-delay fit): lag-dominant, K/tau = 18 kN/m."""
    return T.Model("m.json", "fopdt", 4.745e4, 2.641, 0.0, 0.021, DT, "depth", 0.043)


def test_actuated_step_without_limits_is_the_linear_step():
    m = soft_cement_like()
    g = T.tune(m, "simc", "pi", 0.08, None, DT)
    loop = T.make_loop(m, *g.parallel(), TF, DT)
    lin = T.step_setpoint(loop, 400)
    for step in (10.0, -10.0):
        y, limited = T.step_actuated(loop, 400, T.Actuator(step, 1.0, 1.0))
        assert limited == 0
        assert np.max(np.abs(y - lin)) < 1e-12


def test_firmware_pid_and_slew_follow_the_actuated_prediction(tmp_path):
    """The firmware's fixed-point PID (gains from the written schedule) behind the
    firmware's slew limit (fx.slew, note_limited as rc_app does it) on the sampled
    model follows step_actuated within 0.5 % of the step (50 N: the measurement's
    0.1 N LSB is 0.2 % of it), for both signs and around a non-zero operating
    command; and the slew really cuts in (the linear step is off by more than 5 %)."""
    from fx import slew
    from gainsched import GainSchedule
    from pid import PID
    m = soft_cement_like()
    f = write_model(tmp_path / "m.json", K=m.K, tau=m.tau1, theta=m.theta)
    res = T.run([f], tau_c=0.08, tf_s=TF, dt=DT)
    T.write_schedule(tmp_path / "s.json", res)
    pt = res["points"][0]
    loop = T.make_loop(m, pt["kp"], pt["ki"], pt["kd"], TF, DT)
    act0 = T.actuator_from_rig(10.0, DT)
    assert act0.slew_step == pytest.approx(0.0005) and act0.u_max == pytest.approx(0.02)
    n = 300
    for step, u0 in ((50.0, 0.0), (-50.0, 0.003)):
        act = T.Actuator(step, act0.slew_step, act0.u_max, u0)
        pred, limited = T.step_actuated(loop, n, act)
        assert limited >= 5
        vmax, slew_umps = int(round(act.u_max * 1e6)), int(round(act.slew_step * 1e6))
        pid = PID(-vmax, vmax)
        GainSchedule(schedule.read(tmp_path / "s.json")).apply(430, pid)
        y0 = 150.0                                   # operating point: WOB 150 N, command u0
        pid.track(int(round(u0 * 1e6)))
        prev = int(round(u0 * 1e6))
        A, B, C = loop.ss
        x = np.zeros(A.shape[0])
        buf = [0] * loop.d
        got = []
        for _ in range(n):
            y = float((C @ x)[0])
            got.append(y / step)
            u = pid.step(int(round((y0 + step) * 10)), int(round((y0 + y) * 10)), True)
            applied = slew(u, prev, slew_umps)
            pid.note_limited(applied)
            prev = applied
            buf.append(applied - int(round(u0 * 1e6)))
            x = A @ x + B[:, 0] * (buf.pop(0) * 1e-6)
        got = np.array(got)
        assert np.max(np.abs(got - pred)) < 0.005, (step, np.max(np.abs(got - pred)))
        assert np.max(np.abs(T.step_setpoint(loop, n) - pred)) > 0.05


def test_slew_limit_lowers_the_overshoot_and_is_reported(tmp_path, capsys):
    f = write_model(tmp_path / "m.json", K=4.745e4, tau=2.641, theta=0.021)
    rc, so, se = tune_cli(capsys, f, "--tau-c", "0.08", "--step-n", "-10", "--u0-m-s", "0.003", "--json")
    assert rc == 0, se
    doc = json.loads(so)
    p = doc["points"][0]
    sa = p["step_actuated"]
    assert doc["actuator"] == {"step_n": -10.0, "slew_m_s_per_step": pytest.approx(0.0005),
                               "u_max_m_s": pytest.approx(0.02), "u0_m_s": 0.003}
    assert sa["limited_periods"] > 0
    assert 0 < sa["overshoot_pct"] < p["overshoot_pct"] - 2.0
    rc, so, se = tune_cli(capsys, f, "--tau-c", "0.08", "--step-n", "-10", "--slew-m-s2", "1000")
    assert rc == 0 and "limited 0 periods" in so
    assert f"overshoot {p['overshoot_pct']:.1f} %" in so          # unlimited slew: the linear figure
    rc, so, se = tune_cli(capsys, f, "--tau-c", "0.08", "--json")
    assert rc == 0 and json.loads(so)["points"][0]["step_actuated"] is None
    # saturation counts as limited too: a 200 N step's P kick is 0.11 m/s, past the 0.02 m/s
    rc, so, se = tune_cli(capsys, f, "--tau-c", "0.08", "--step-n", "200", "--slew-m-s2", "1000", "--json")
    assert rc == 0 and json.loads(so)["points"][0]["step_actuated"]["limited_periods"] > 0


@pytest.mark.parametrize("args, what", [
    (["--slew-m-s2", "0.05"], "give --step-n"),
    (["--u0-m-s", "0.003"], "give --step-n"),
    (["--step-n", "0"], "--step-n 0 must be finite and non-zero"),
    (["--step-n", "10", "--slew-m-s2", "-1"], "--slew-m-s2 -1 must be > 0"),
    (["--step-n", "nan"], "must be finite and non-zero"),
    (["--step-n", "10", "--u0-m-s", "0.5"], "--u0-m-s 0.5 must be inside"),
])
def test_bad_actuator_options_are_exit_2(tmp_path, capsys, args, what):
    rc, so, se = tune_cli(capsys, write_model(tmp_path / "m.json"), *args)
    assert rc == 2 and what in se, se


# ---------------------------------------------------------------- robust breakpoints

def three_depths(tmp_path):
    """Line stiffness K/tau falling with depth (as on the lab rig): 20, 14, 10 kN/m."""
    return [write_model(tmp_path / f"m{i}.json", K=k * tau, tau=tau, theta=0.06, at={"depth": d})
            for i, (d, k, tau) in enumerate(((0.05, 2.0e4, 1.0), (0.15, 1.4e4, 1.4), (0.30, 1.0e4, 2.0)))]


@pytest.mark.slow
def test_robust_breakpoint_holds_the_gains_robust_on_every_model(tmp_path):
    files = three_depths(tmp_path)
    res = T.run(files, ms_target=1.6, robust_at=["depth=0.40"])
    models = T.load_models(files)
    worst = []
    for p in res["points"]:
        g = T.Gains(p["kc"], p["ti_s"], p["td_s"], p["form"], p["tau_c"], {}, [])
        worst.append(max(T.check(m, g, DT, TF, 1.7)["ms"] for m in models))
    i = int(np.argmin(worst))
    rb = res["robust"]
    assert rb["from"] == res["points"][i]["at"] and rb["worst_ms"] == pytest.approx(worst[i], rel=1e-9)
    assert rb["worst_ms"] <= 1.7 and max(worst) > 1.7          # the choice matters: not every set is robust
    sch = res["schedule"]
    assert sch["x"] == [0.05, 0.15, 0.30, 0.40]
    assert (sch["kp"][3], sch["ki"][3]) == (res["points"][i]["kp"], res["points"][i]["ki"])
    assert sch["kp"][:3] == [p["kp"] for p in res["points"]]
    out = T.write_schedule(tmp_path / "s.json", res)
    assert schedule.read(tmp_path / "s.json")["x"] == out["x"] and len(out["x"]) == 4
    assert json.loads((tmp_path / "s.json").read_text())["source"]["robust"]["from"] == rb["from"]


@pytest.mark.slow
def test_robust_breakpoint_between_points_is_sorted_in(tmp_path, capsys):
    files = three_depths(tmp_path)
    rc, so, se = tune_cli(capsys, *files, "--ms-target", "1.6", "--robust-at", "depth=0.2", "--json")
    assert rc == 0, se
    doc = json.loads(so)
    assert doc["schedule"]["x"] == [0.05, 0.15, 0.2, 0.30]
    rc, so, se = tune_cli(capsys, *files, "--ms-target", "1.6", "--robust-at", "depth=0.2")
    assert "robust breakpoints at depth = 0.2 m" in so


@pytest.mark.parametrize("args, what", [
    (["--ms-target", "1.6", "--robust-at", "wob=100"], "the schedule is on depth, not wob"),
    (["--ms-target", "1.6", "--robust-at", "depth=0.15"], "already a breakpoint at depth = 0.15"),
    (["--ms-target", "1.6", "--robust-at", "depth=0.15008"], "at least 0.0002 m apart"),
    (["--ms-target", "1.6", "--robust-at", "depth=-1"], "must be >= 0"),
    (["--ms-target", "1.6", "--robust-at", "depth"], "--robust-at 'depth': expected depth=METRES"),
    (["--tau-c", "0.003", "--robust-at", "depth=0.4", "--force"], "no tuned gain set meets Ms <= 1.7 on every model"),
])
def test_bad_robust_breakpoints_are_exit_2(tmp_path, capsys, args, what):
    rc, so, se = tune_cli(capsys, *three_depths(tmp_path), *args)
    assert rc == 2 and what in se, se


# ---------------------------------------------------------------- CLI, requirement and schedule

def test_aggressive_tau_c_fails_ms_and_writes_nothing_unless_forced(tmp_path, capsys):
    f = write_model(tmp_path / "m.json")
    out = tmp_path / "wob_schedule.json"
    rc, so, se = tune_cli(capsys, f, "--tau-c", "0.003", "--schedule-out", out, "--json")
    r = json.loads(so)
    assert rc == 1 and not out.exists() and r["schedule_file"] is None
    assert r["points"][0]["ms"] > 1.7 and not r["points"][0]["ok"] and "Ms" in r["points"][0]["why"]
    assert "--force" in se
    rc, so, se = tune_cli(capsys, f, "--tau-c", "0.003", "--schedule-out", out, "--force", "--json")
    assert rc == 1 and out.exists() and json.loads(so)["schedule_file"] == str(out)
    assert schedule.read(out)["variable"] == "depth"
    assert json.loads(out.read_text())["source"]["forced"] is True
    # a relaxed tau_c passes the same requirement
    rc, so, _ = tune_cli(capsys, f, "--tau-c-factor", "2", "--json")
    assert rc == 0 and json.loads(so)["points"][0]["ms"] <= 1.7


def test_ms_max_is_the_requirement(tmp_path, capsys):
    f = write_model(tmp_path / "m.json")
    rc, so, _ = tune_cli(capsys, f, "--tau-c-factor", "2", "--json")
    ms = json.loads(so)["points"][0]["ms"]
    assert tune_cli(capsys, f, "--tau-c-factor", "2", "--ms-max", f"{ms * 0.99:.6f}")[0] == 1
    assert tune_cli(capsys, f, "--tau-c-factor", "2", "--ms-max", f"{ms * 1.01:.6f}")[0] == 0


def test_schedule_round_trips_and_equals_schedule_to_firmware(tmp_path, capsys):
    files = [write_model(tmp_path / f"m{i}.json", at={"depth": d}, K=k, tau=tau)
             for i, (d, k, tau) in enumerate([(0.30, 1.2e4, 0.8), (0.05, 2.0e4, 0.5), (0.15, 1.6e4, 0.6)])]
    out = tmp_path / "wob_schedule.json"
    rc, so, se = tune_cli(capsys, *files, "--tau-c-factor", "2", "--schedule-out", out, "--json")
    assert rc == 0, se
    r = json.loads(so)
    assert [p["at"] for p in r["points"]] == [0.05, 0.15, 0.30]          # sorted by the variable
    assert r["variable"] == "depth" and r["schedule_file"] == str(out)
    assert r["form"].startswith("parallel (from series")
    for p in r["points"]:
        for k in ("kp", "ti_s", "td_s", "ki", "kd", "gm", "pm_deg", "ms", "overshoot_pct", "settling_s", "ok", "why"):
            assert k in p
    eng = {"variable": "depth", "x": [p["at"] for p in r["points"]], "kp": [p["kp"] for p in r["points"]],
           "ki": [p["ki"] for p in r["points"]], "kd": [p["kd"] for p in r["points"]], "tf_s": [TF] * 3}
    back = schedule.read(out)                       # the firmware's validator, CRC included
    assert back == fwconfig.schedule_to_firmware(eng, DT)
    assert back["x"] == [500, 1500, 3000]           # 0.1 mm
    doc = json.loads(out.read_text())
    assert doc["dt_us"] == 10000 and doc["source"]["rule"] == "simc"
    assert [q["file"] for q in doc["source"]["points"]] == [str(files[1]), str(files[2]), str(files[0])]
    from gainsched import GainSchedule
    GainSchedule(back)                              # and the controller accepts it


def test_single_point_is_duplicated(tmp_path, capsys):
    f = write_model(tmp_path / "m.json", at={"depth": 0.1})
    out = tmp_path / "s.json"
    rc, so, _ = tune_cli(capsys, f, "--tau-c-factor", "2", "--schedule-out", out, "--json")
    assert rc == 0
    back = schedule.read(out)
    assert back["x"] == [1000, 11000]               # 0.1 m and 1.1 m in 0.1 mm
    assert back["kp"][0] == back["kp"][1] and back["ki"][0] == back["ki"][1]
    assert any("duplicated" in n for n in json.loads(so)["notes"])


def test_at_overrides_the_files_and_dt_mismatch_warns(tmp_path, capsys):
    a = write_model(tmp_path / "a.json")
    b = write_model(tmp_path / "b.json", K=1.5e4)
    rc, so, se = tune_cli(capsys, a, b, "--at", "wob=200", "--at", "wob=100", "--tau-c-factor", "2",
                          "--dt", "0.005", "--json")
    r = json.loads(so)
    assert rc == 0 and r["variable"] == "wob"
    assert [(p["at"], p["model"]["file"]) for p in r["points"]] == [(100.0, str(b)), (200.0, str(a))]
    assert "ts = 0.01 s differs from --dt 0.005" in se


def test_wob_scheduled_file_is_accepted_by_the_controller(tmp_path, capsys):
    from gainsched import GainSchedule
    f = write_model(tmp_path / "m.json", at={"wob": 150.0})
    out = tmp_path / "s.json"
    assert tune_cli(capsys, f, "--tau-c-factor", "2", "--schedule-out", out)[0] == 0
    GainSchedule(schedule.read(out))


@pytest.mark.slow
def test_plot_and_human_table(tmp_path, capsys):
    f = write_model(tmp_path / "m.json")
    g = write_model(tmp_path / "g.json", "sopdt", at={"depth": 0.2})
    png = tmp_path / "t.png"
    rc, so, _ = tune_cli(capsys, f, g, "--controller", "pid", "--tau-c-factor", "2", "--tf-s", "0.005",
                         "--plot", png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10000
    assert "depth [m]" in so and "Ms" in so and "series" in so
    assert "gives no derivative" in so                 # SIMC on the FOPDT point: PI
    assert rc in (0, 1)


def test_firmware_limits_match_schedule_to_firmware():
    lim = T.firmware_limits(DT, TF)
    base = {"variable": "depth", "x": [0.0, 1.0], "kp": [1e-4] * 2, "ki": [1e-4] * 2, "kd": [0.0] * 2,
            "tf_s": [TF] * 2}
    for k in ("kp", "ki", "kd"):
        ok, bad = dict(base), dict(base)
        ok[k] = [lim[k] * 0.999] * 2
        bad[k] = [lim[k] * 1.001] * 2
        fwconfig.schedule_to_firmware(ok, DT)
        with pytest.raises(ValueError):
            fwconfig.schedule_to_firmware(bad, DT)


# ---------------------------------------------------------------- bad input

def _bad(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text if isinstance(text, str) else json.dumps(text))
    return p


@pytest.mark.parametrize("doc, why", [
    ("{ not json", "not a JSON model file"),
    ([1, 2], "JSON object"),
    ({"params": {"K": 1}}, "'model' missing"),
    ({"model": "arx:2,2,3", "params": {}}, "fopdt"),
    ({"model": "tf:2,1", "params": {}}, "sysid --model fopdt"),
    ({"model": "foo", "params": {}}, "unknown model type 'foo'"),
    ({"model": "fopdt"}, "'params' missing"),
    ({"model": "fopdt", "params": {"K": 1.0, "tau": 1.0}}, "params.theta' missing"),
    ({"model": "fopdt", "params": {"K": "big", "tau": 1.0, "theta": 0.1}}, "params.K must be a finite number"),
    ({"model": "fopdt", "params": {"K": -2e4, "tau": 1.0, "theta": 0.1}, "operating_point": {"depth": 0}},
     "loop sign is wrong"),
    ({"model": "fopdt", "params": {"K": 0.0, "tau": 1.0, "theta": 0.1}}, "params.K = 0"),
    ({"model": "fopdt", "params": {"K": 2e4, "tau": 0.0, "theta": 0.1}}, "params.tau = 0 must be > 0"),
    ({"model": "sopdt", "params": {"K": 2e4, "tau1": 1.0, "tau2": -1.0, "theta": 0.1}}, "params.tau2"),
    ({"model": "fopdt", "params": {"K": 2e4, "tau": 1.0, "theta": -0.1}}, "params.theta = -0.1 must be >= 0"),
    ({"model": "fopdt", "params": {"K": 2e4, "tau": 1.0, "theta": 0.1}}, "'operating_point' missing"),
    ({"model": "fopdt", "params": {"K": 2e4, "tau": 1.0, "theta": 0.1}, "operating_point": {"layer": "sand"}},
     "neither 'depth' nor 'wob'"),
    ({"model": "fopdt", "params": {"K": 2e4, "tau": 1.0, "theta": 0.1}, "operating_point": {"depth": -1}},
     "must be >= 0"),
    ({"model": "fopdt", "params": {"K": 1e-3, "tau": 0.5, "theta": 0.03}, "operating_point": {"depth": 0}},
     "more than the firmware format holds"),
])
def test_bad_model_files_exit_2_naming_file_and_key(tmp_path, capsys, doc, why):
    f = _bad(tmp_path, "bad.json", doc)
    rc, _, se = tune_cli(capsys, f)
    assert rc == 2 and why in se and "bad.json" in se, se


def test_bad_sets_of_files_and_options(tmp_path, capsys):
    a = write_model(tmp_path / "a.json", at={"depth": 0.1})
    b = write_model(tmp_path / "b.json", at={"wob": 100})
    c = write_model(tmp_path / "c.json", at={"depth": 0.1})
    cases = [
        ((tmp_path / "missing.json",), "missing.json: cannot read"),
        ((a, b), "mixed operating-point keys"),
        ((a, c), "duplicate operating point depth = 0.1"),
        ((a, c, "--at", "depth=0.1"), "--at given 1 times for 2 model files"),
        ((a, "--at", "speed=3"), "expected depth=METRES or wob=NEWTONS"),
        ((a, "--at", "depth=x"), "is not a number"),
        ((a, "--dt", "0.5"), "--dt 0.5"),
        ((a, "--ms-max", "0.9"), "--ms-max 0.9"),
        ((a, "--tau-c", "-1"), "--tau-c -1"),
        ((a, "--tf-s", "-0.1"), "--tf-s"),
    ]
    for args, why in cases:
        rc, _, se = tune_cli(capsys, *args)
        assert rc == 2 and why in se, (args, se)
    with pytest.raises(SystemExit) as e:   # argparse: tau_c and its factor exclude each other
        cli.main(["tune", str(a), "--tau-c", "1", "--tau-c-factor", "2"])
    assert e.value.code == 2


# ---------------------------------------------------------------- --ms-target

def test_ms_target_gives_each_point_the_requested_robustness(tmp_path, capsys):
    a = write_model(tmp_path / "a.json", at={"depth": 0.05}, K=2.0e4, tau=0.5, theta=0.03)
    b = write_model(tmp_path / "b.json", at={"depth": 0.30}, K=8.0e4, tau=4.0, theta=0.03)
    rc, out, err = tune_cli(capsys, a, b, "--ms-target", "1.5", "--json")
    assert rc == 0, err
    res = json.loads(out)
    for p in res["points"]:
        assert p["ms"] == pytest.approx(1.5, abs=0.01)              # bisection lands on the target
        assert p["ok"] and p["tau_c_chosen_s"] > 0
    # a stiffer loop (K/tau larger) gets the smaller gain, as a schedule should
    kp = {p["at"]: p["kp"] for p in res["points"]}
    assert kp[0.05] < kp[0.30]


def test_ms_target_conflicts_and_range(tmp_path, capsys):
    a = write_model(tmp_path / "a.json")
    with pytest.raises(SystemExit) as e:                                             # argparse: exclusive
        tune_cli(capsys, a, "--ms-target", "1.5", "--tau-c", "0.1")
    assert e.value.code == 2
    rc, _, err = tune_cli(capsys, a, "--ms-target", "1.9")
    assert rc == 2 and "--ms-target" in err


def test_a_negligible_fitted_delay_tunes_instead_of_crashing(tmp_path, capsys):
    # sysid can fit theta ~ 1e-16 s; its Pade approximation overflows: the margins are
    # taken without the delay (it moves nothing) instead of a LinAlgError traceback
    path = write_model(tmp_path / "m.json", "sopdt", theta=1.3e-16)
    rc, out, err = tune_cli(capsys, path, "--tau-c", "0.1", "--json")
    assert rc in (0, 1), err
    rep = json.loads(out)
    pt = rep["points"][0]
    assert pt["pade"]["pade_order"] == 0 and pt["pade"]["stable"] is True and pt["stable"] is True
