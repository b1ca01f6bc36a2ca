"""Loop analysis of a tuned point, on the model with its delay and the controller as the
firmware runs it: the sampled loop (ZOH plant, delay in whole samples, the parallel PID
of firmware/lib/pid.py at the control period), gain and phase margins and Ms = max|S|,
the continuous loop with a Pade delay as a cross-check, the set-point step simulated
per sample (also through the firmware's actuator limits: slew and saturation), and
:func:`check`, the JSON ``points[]`` record of one operating point.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rigloop.control.tune.errors import TuneError
from rigloop.control.tune.models import Model
from rigloop.control.tune.rules import Gains

NEGLIGIBLE_DELAY = 1e-9                     # a delay below this fraction of the fastest lag is left out
PADE_ORDER = 6                              # accurate in phase to omega*theta ~ 6 rad, past the crossovers
SETTLE_BAND = 0.02                          # 2 % settling band
MARGINS_FROM = ("discrete-time loop at dt: zero-order-hold plant, delay rounded to whole samples, "
                "firmware PID (backward-Euler integral, filtered derivative on the measurement); "
                "points[].pade holds the continuous-time loop with a Pade(%d) delay as a cross-check"
                % PADE_ORDER)


@dataclass
class Loop:
    """The sampled loop as the firmware runs it, for one operating point.

    Transfer functions in z (coefficient arrays, highest power first):

    * plant ``P(z) = z**-d * Pn(z)/Pd(z)``: zero-order-hold discretisation of the
      delay-free model, times the delay rounded to ``d`` samples;
    * feedback controller ``C(z) = kp + ki*dt*z/(z - 1) + kd/(tf + dt)*(z - 1)/(z - a)``,
      a = tf/(tf + dt): exactly firmware/lib/pid.py (the integrator adds ki*dt*e
      before the output is formed; the derivative is the backward-Euler filter
      D = a*D - kd/(tf + dt)*(y - y_prev), acting on the measurement);
    * set-point path ``Cr(z) = kp + ki*dt*z/(z - 1)``: the derivative does not see
      the set point, so Y/R = Cr P/(1 + C P) while S = 1/(1 + C P).
    """
    dt: float
    d: int
    pn: np.ndarray
    pd: np.ndarray
    cn: np.ndarray
    cd: np.ndarray
    crn: np.ndarray
    crd: np.ndarray
    ss: tuple          # (A, B, C) of the delay-free ZOH plant, for the step simulation
    pid: tuple         # (kp, ki*dt, kd/(tf+dt), a)

    def L(self, w: np.ndarray) -> np.ndarray:
        """Loop transfer C(z)P(z) at z = exp(j w dt), w in rad/s."""
        z = np.exp(1j * np.asarray(w, dtype=float) * self.dt)
        return (np.polyval(self.cn, z) / np.polyval(self.cd, z) * np.polyval(self.pn, z)
                / np.polyval(self.pd, z) * z ** (-self.d))

    def char_poly(self) -> np.ndarray:
        """Closed-loop characteristic polynomial Cd*Pd*z**d + Cn*Pn."""
        z_d: np.ndarray = np.r_[1.0, np.zeros(self.d)]   # z**d (np.r_ is untyped)
        den = np.polymul(np.polymul(self.cd, self.pd), z_d)
        return np.polyadd(den, np.polymul(self.cn, self.pn))


def plant_zoh(m: Model, dt: float):
    """Zero-order-hold discretisation of the delay-free model and the delay in
    samples.  Returns (num, den, (A, B, C), d) with d = round(theta/dt)."""
    import control
    if m.kind == "fopdt":
        g = control.tf([m.K], [m.tau1, 1.0])
    else:
        g = control.tf([m.K], np.polymul([m.tau1, 1.0], [m.tau2, 1.0]))
    gz = control.c2d(g, dt, method="zoh")
    sz = control.c2d(control.ss(g), dt, method="zoh")
    num = np.atleast_1d(np.squeeze(gz.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(gz.den[0][0])).astype(float)
    d = int(round(m.theta / dt))
    return num, den, (np.asarray(sz.A), np.asarray(sz.B), np.asarray(sz.C)), d


def pid_z(kp: float, ki: float, kd: float, tf_s: float, dt: float):
    """Firmware PID in z: (num, den) of the feedback path C(z) and of the set-point
    path Cr(z), and the per-step constants (kp, ki*dt, kd/(tf+dt), a)."""
    kip = ki * dt
    if kd == 0.0:
        cn, cd = np.array([kp + kip, -kp]), np.array([1.0, -1.0])
        kdd, a = 0.0, 0.0
    else:
        kdd = kd / (tf_s + dt)
        a = tf_s / (tf_s + dt)
        # common denominator (z - 1)(z - a)
        cn = (kp * np.polymul([1.0, -1.0], [1.0, -a]) + kip * np.polymul([1.0, 0.0], [1.0, -a])
              + kdd * np.polymul([1.0, -1.0], [1.0, -1.0]))
        cd = np.polymul([1.0, -1.0], [1.0, -a])
    crn, crd = np.array([kp + kip, -kp]), np.array([1.0, -1.0])
    return cn, cd, crn, crd, (kp, kip, kdd, a)


def make_loop(m: Model, kp: float, ki: float, kd: float, tf_s: float, dt: float) -> Loop:
    """The sampled loop of model ``m`` with firmware gains (SI, parallel form)."""
    pn, pd, ss, d = plant_zoh(m, dt)
    cn, cd, crn, crd, pid = pid_z(kp, ki, kd, tf_s, dt)
    return Loop(dt, d, pn, pd, cn, cd, crn, crd, ss, pid)


def _crossings(f, w: np.ndarray) -> list[float]:
    """Roots of the real function f between grid points where it changes sign."""
    from scipy.optimize import brentq
    v = f(w)
    out = []
    for i in np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]:
        out.append(brentq(f, w[i], w[i + 1], xtol=1e-12 * w[i + 1]))
    return out


def margins(Lf, w: np.ndarray, nyquist: float | None = None) -> dict:
    """Gain margin, phase margin and Ms of a loop given by its frequency response.

    Parameters
    ----------
    Lf : callable
        w (rad/s, array) -> L(jw) (complex array).
    w : ndarray
        Increasing frequency grid (rad/s) covering the crossovers; crossings are
        bracketed on it and refined with Brent's method, the peak of |S| with a
        bounded scalar search.
    nyquist : float, optional
        For a sampled loop, pi/dt: L is real there, so a negative L(-1) is a phase
        crossing at the grid's end.

    Returns
    -------
    dict
        ``gm`` (ratio; inf if the phase never crosses -180 deg), ``pm_deg`` (inf if
        |L| never crosses 1), ``ms`` (max |1/(1 + L)|), and their frequencies
        ``w180``, ``wc``, ``wms`` in rad/s.  Like ``control.stability_margins``: of
        several crossings, the gain margin closest to 1 (in log) and the phase
        margin smallest in magnitude are reported.
    """
    from scipy.optimize import minimize_scalar
    w180 = [x for x in _crossings(lambda v: np.imag(Lf(v)), w) if np.real(Lf(np.array([x])))[0] < 0]
    if nyquist is not None and np.real(Lf(np.array([nyquist])))[0] < 0:
        w180.append(nyquist)
    wc = _crossings(lambda v: np.abs(Lf(v)) - 1.0, w)
    gm, w_gm = math.inf, math.nan
    if w180:
        g = 1.0 / np.abs(Lf(np.array(w180)))
        i = int(np.argmin(np.abs(np.log(g))))
        gm, w_gm = float(g[i]), float(w180[i])
    pm, w_pm = math.inf, math.nan
    if wc:
        p = np.remainder(np.angle(Lf(np.array(wc)), deg=True), 360.0) - 180.0
        i = int(np.argmin(np.abs(p)))
        pm, w_pm = float(p[i]), float(wc[i])
    s = np.abs(1.0 / (1.0 + Lf(w)))
    i = int(np.argmax(s))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, len(w) - 1)]
    ms, wms = float(s[i]), float(w[i])
    if hi > lo:
        r = minimize_scalar(lambda v: -abs(1.0 / (1.0 + Lf(np.array([v]))[0])), bounds=(lo, hi),
                            method="bounded", options={"xatol": 1e-10 * hi})
        if -r.fun > ms:
            ms, wms = float(-r.fun), float(r.x)
    return {"gm": gm, "pm_deg": pm, "ms": ms, "w180": w_gm, "wc": w_pm, "wms": wms}


def freq_grid(m: Model, dt: float | None, n: int = 6000, lo_factor: float = 1e-4) -> np.ndarray:
    """Log grid from ``lo_factor`` over the slowest model dynamics (far below any
    crossover) to pi/dt (sampled) or to far above the fastest (continuous), rad/s."""
    slow = m.tau1 + m.tau2 + m.theta + (dt or 0.0)
    lo = lo_factor / slow
    if dt:
        hi = math.pi / dt * (1 - 1e-9)
    else:
        fast = min(x for x in (m.tau1, m.tau2 or math.inf, m.theta or math.inf))
        hi = 1e3 / fast
    return np.logspace(math.log10(lo), math.log10(hi), n)


def closed_loop_poles(loop: Loop) -> np.ndarray:
    return np.roots(loop.char_poly())


def _plant_lists(loop: Loop):
    """The ZOH plant's (A, b, c, order) as Python lists: the step simulations run
    the firmware's per-sample recursion in plain floats."""
    A, B, C = (np.asarray(v, dtype=float).tolist() for v in loop.ss)
    return A, [row[0] for row in B], C[0], len(A)


def step_setpoint(loop: Loop, n: int) -> np.ndarray:
    """Measured output for a unit set-point step at k = 0, ``n`` samples, simulated
    the way the firmware computes (float arithmetic, no saturation or set-point
    ramp): y_k read, u_k = P + I + D formed, u_k reaches the plant d samples later
    and is held for one period."""
    A, b, c, nx = _plant_lists(loop)
    kp, kip, kdd, a = loop.pid
    x = [0.0] * nx
    buf = [0.0] * loop.d           # commands in flight (the dead time)
    y = np.empty(n)
    i_term = dterm = 0.0
    y_prev = 0.0
    for k in range(n):
        yk = sum(c[i] * x[i] for i in range(nx))
        y[k] = yk
        e = 1.0 - yk
        dterm = a * dterm - kdd * (yk - y_prev)      # derivative on the measurement
        y_prev = yk
        i_term += kip * e
        buf.append(kp * e + i_term + dterm)
        u = buf.pop(0)
        x = [sum(A[i][j] * x[j] for j in range(nx)) + b[i] * u for i in range(nx)]
    return y


@dataclass(frozen=True)
class Actuator:
    """What the firmware does to the WOB loop's command before the drawworks sees it
    (rc_app._apply_vel): saturation to +-``u_max`` (m/s) and a slew limit of
    ``slew_step`` (m/s per control period), around the operating point's steady
    command ``u0`` (m/s; in steady drilling it equals the ROP).  ``step`` is the
    set-point step (N) the prediction is for: with a slew limit the response is no
    longer proportional to it.  Raises TuneError (naming the CLI option) for a step
    that is 0 or not finite, a slew or saturation that is not > 0, or a u0 outside
    +-u_max."""
    step: float
    slew_step: float
    u_max: float
    u0: float = 0.0

    def __post_init__(self) -> None:
        for name, v in (("--step-n", self.step), ("--slew-m-s2", self.slew_step), ("--u-max-m-s", self.u_max)):
            if not (math.isfinite(v) and v != 0 and (v > 0 or name == "--step-n")):
                raise TuneError(f"{name} {v:g} must be {'finite and non-zero' if name == '--step-n' else '> 0'}")
        if not (math.isfinite(self.u0) and abs(self.u0) < self.u_max):
            raise TuneError(f"--u0-m-s {self.u0:g} must be inside +-u_max ({self.u_max:g} m/s)")

    def record(self) -> dict:
        """The JSON form (``actuator``, and the head of ``points[].step_actuated``)."""
        return {"step_n": self.step, "slew_m_s_per_step": self.slew_step, "u_max_m_s": self.u_max,
                "u0_m_s": self.u0}


def actuator_from_rig(step_n: float, dt: float, u0: float = 0.0, rig: str = "lab",
                      accel_m_s2: float | None = None, u_max_m_s: float | None = None) -> Actuator:
    """The firmware's own limits for ``rig`` (rigloop.firmware_tools.fwconfig ``limits``), or the
    ``accel_m_s2`` / ``u_max_m_s`` given instead; the slew rounded as the firmware
    config holds it (fwconfig.to_firmware: whole um/s per period, at least 1).
    Raises TuneError for an override that is not > 0."""
    from rigloop.firmware_tools import fwconfig
    for name, v in (("--slew-m-s2", accel_m_s2), ("--u-max-m-s", u_max_m_s)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise TuneError(f"{name} {v:g} must be > 0")
    lim = fwconfig.RIGS[rig]()["limits"]
    accel = lim["accel_max_m_s2"] if accel_m_s2 is None else accel_m_s2
    slew_umps = max(1, int(round(accel * 1e6 * dt)))
    return Actuator(step_n, slew_umps * 1e-6, lim["vel_max_m_s"] if u_max_m_s is None else u_max_m_s, u0)


def step_actuated(loop: Loop, n: int, act: Actuator) -> tuple[np.ndarray, int]:
    """Set-point step of ``act.step`` (N) on the model with the firmware's actuator
    limits; returns (y / step, the number of periods in which the command was
    limited).  Same update order as :func:`step_setpoint`, plus what the firmware's
    PID does about a limited command (firmware/lib/pid.py): its output saturates
    at +-u_max, ``note_limited`` marks the side the slew or saturation cut, and
    the integrator then does not integrate further into that side (conditional
    integration).  The plant runs in deviations from the operating point; the
    limits act on the absolute command u0 + u.  Not modelled: the min-select with
    the ROP and torque loops (they only ever lower the command, so a set-point
    *decrease* is not cut on its way down; on the way back up to the ROP it can be),
    the derivative clamp, the set-point ramp, fixed point."""
    A, b, c, nx = _plant_lists(loop)
    kp, kip, kdd, a = loop.pid
    x = [0.0] * nx
    buf = [0.0] * loop.d
    y = np.empty(n)
    i_abs = act.u0                    # the integrator holds the absolute command (tracking)
    dterm = y_prev = 0.0
    prev = act.u0                     # last applied command
    sat_hi = sat_lo = False
    limited = 0
    for k in range(n):
        yk = sum(c[i] * x[i] for i in range(nx))
        y[k] = yk / act.step
        e = act.step - yk
        dterm = a * dterm - kdd * (yk - y_prev)
        y_prev = yk
        if not ((sat_hi and e > 0) or (sat_lo and e < 0)):
            i_abs = min(max(i_abs + kip * e, -act.u_max), act.u_max)
        u_want = kp * e + i_abs + dterm
        sat_hi, sat_lo = u_want >= act.u_max, u_want <= -act.u_max
        u = min(max(u_want, -act.u_max), act.u_max)
        applied = min(max(u, prev - act.slew_step), prev + act.slew_step)
        if applied < u:
            sat_hi = True
        elif applied > u:
            sat_lo = True
        limited += applied != u_want          # slew-limited or saturated
        prev = applied
        buf.append(applied - act.u0)
        u_dev = buf.pop(0)
        x = [sum(A[i][j] * x[j] for j in range(nx)) + b[i] * u_dev for i in range(nx)]
    return y, limited


def step_metrics(y: np.ndarray, dt: float) -> tuple[float, float | None]:
    """Overshoot (%) over the final value 1 and the 2 % settling time (s: the time
    after which |y - 1| stays within 0.02), None if not settled in the record."""
    over = max(0.0, (float(np.max(y)) - 1.0) * 100.0)
    out = np.nonzero(np.abs(y - 1.0) > SETTLE_BAND)[0]
    if len(out) == 0:
        return over, 0.0
    if out[-1] >= len(y) - 1:
        return over, None
    return over, round((int(out[-1]) + 1) * dt, 9)


def step_horizon(poles: np.ndarray, dt: float, m: Model) -> int:
    """Samples to simulate: 12 time constants of the slowest closed-loop pole (the
    2 % band needs about 4), at least 40 dead times + lags, capped at 200 000."""
    r = float(np.max(np.abs(poles))) if len(poles) else 0.0
    tc = -dt / math.log(r) if 0 < r < 1 else 0.0
    t = max(12 * tc, 4 * (m.tau1 + m.tau2 + m.theta), 200 * dt)
    return int(min(200000, math.ceil(t / dt)))


def pade_margins(m: Model, kp: float, ki: float, kd: float, tf_s: float) -> dict:
    """Margins of the continuous loop (kp + ki/s + kd s/(tf s + 1)) * G(s) with a
    Pade approximation of the delay, by ``control.stability_margins``, and whether
    its closed loop is stable."""
    import control
    s = control.tf("s")
    c = kp + ki / s + (kd * s / (tf_s * s + 1) if kd else 0)
    g = control.tf([m.K], np.polymul([m.tau1, 1.0], [m.tau2, 1.0]) if m.tau2 else [m.tau1, 1.0])
    order = 0
    # a delay many orders below the fastest lag (sysid can fit 1e-16 s) makes the Pade
    # coefficients overflow the margin computation; it moves no margin, so the loop is
    # taken without it
    lags = [x for x in (m.tau1, m.tau2, m.ts) if x is not None and x > 0]
    if m.theta > NEGLIGIBLE_DELAY * (min(lags) if lags else 1.0):
        num, den = control.pade(m.theta, PADE_ORDER)
        g = g * control.tf(num, den)
        order = PADE_ORDER
    L = c * g
    gm, pm, sm, *_ = control.stability_margins(L)
    poles = np.roots(np.polyadd(L.den[0][0], L.num[0][0]))
    return {"gm": _finite(gm), "pm_deg": _finite(pm), "ms": _finite(1.0 / sm if sm > 0 else math.inf),
            "stable": bool(np.all(poles.real < 0)), "pade_order": order}


def _finite(x) -> float | None:
    """JSON has no infinity: None stands for an infinite margin."""
    x = float(x)
    return x if math.isfinite(x) else None


def _sampled(m: Model, kp: float, ki: float, kd: float, tf_s: float, dt: float):
    """The sampled loop of ``m`` with these gains, its margins (:func:`margins`), its
    closed-loop poles, the largest pole radius and whether it is stable."""
    loop = make_loop(m, kp, ki, kd, tf_s, dt)
    mg = margins(loop.L, freq_grid(m, dt), nyquist=math.pi / dt)
    poles = closed_loop_poles(loop)
    rmax = float(np.max(np.abs(poles)))
    return loop, mg, poles, rmax, rmax < 1.0 - 1e-9


def worst_ms(kp: float, ki: float, kd: float, models: list[Model], dt: float, tf_s: float) -> float:
    """The largest Ms of these parallel gains over ``models`` (inf where the closed
    loop is unstable): what :func:`check` reports as ``ms``, without its step
    simulations and Pade cross-check."""
    worst = 0.0
    for m in models:
        _, mg, _, _, stable = _sampled(m, kp, ki, kd, tf_s, dt)
        worst = max(worst, mg["ms"] if stable and mg["ms"] is not None else math.inf)
    return worst


def check(m: Model, g: Gains, dt: float, tf_s: float, ms_max: float, act: Actuator | None = None) -> dict:
    """Tune-and-check record of one operating point (the JSON ``points[]`` entry).
    With ``act``, also the set-point step through the firmware's actuator limits
    (``step_actuated``)."""
    kp, ki, kd = g.parallel()
    loop, mg, poles, rmax, stable = _sampled(m, kp, ki, kd, tf_s, dt)
    over, settle = (None, None)
    stepped = None
    if stable:
        n = step_horizon(poles, dt, m)
        y = step_setpoint(loop, n)
        over, settle = step_metrics(y, dt)
        if act is not None:
            ya, limited = step_actuated(loop, n, act)
            o_a, s_a = step_metrics(ya, dt)
            stepped = {**act.record(), "overshoot_pct": o_a, "settling_s": s_a, "limited_periods": limited}
    if not stable:
        why = f"closed loop unstable on the model (largest pole |z| = {rmax:.4f})"
    elif mg["ms"] > ms_max:
        why = (f"Ms = {mg['ms']:.3f} > {ms_max:g}: too aggressive for the requirement; "
               "raise --tau-c / --tau-c-factor")
    else:
        why = f"Ms = {mg['ms']:.3f} <= {ms_max:g}"
    ok = stable and mg["ms"] <= ms_max
    notes = list(g.notes)
    if kd > 0 and tf_s > g.td_s / 5:
        # the parallel form's filtered derivative kd*s/(tf*s + 1) only gives the rule's
        # phase lead well below 1/tf; a slow filter costs margin (compare points[].pade)
        notes.append(f"derivative filter tf = {tf_s:g} s is more than Td/5 = {g.td_s / 5:.3g} s: it erodes the "
                     "margins the rule expects; a smaller --tf-s brings them back (at more noise gain)")
    return {
        "at": m.at,
        "model": {"file": m.file, "type": m.kind, "params": m.params(), "ts": m.ts,
                  "delay_samples": loop.d, "tuned_on": g.tuned_on},
        "kc": g.kc, "ti_s": g.ti_s, "td_s": g.td_s, "form": g.form,
        "kp": kp, "ki": ki, "kd": kd, "tf_s": tf_s, "tau_c": g.tau_c,
        "gm": _finite(mg["gm"]), "pm_deg": _finite(mg["pm_deg"]), "ms": mg["ms"],
        "w180_rad_s": _finite(mg["w180"]), "wc_rad_s": _finite(mg["wc"]),
        "stable": stable, "overshoot_pct": over, "settling_s": settle, "step_actuated": stepped,
        "pade": pade_margins(m, kp, ki, kd, tf_s),
        "ok": ok, "why": why, "notes": notes,
    }
