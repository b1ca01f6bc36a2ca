"""The tuning rules: SIMC (Skogestad 2003), IMC (Rivera, Morari & Skogestad 1986) and
lambda (pole cancellation), their default closed-loop time constants, the half rule
and the zero-order-hold correction of a tiny delay, and the conversion of the rule's
series or ideal form to the firmware's parallel kp + ki/s + kd*s (gains in (m/s)/N).
"""
from __future__ import annotations

from dataclasses import dataclass

from rigloop.control.tune.errors import TuneError
from rigloop.control.tune.models import Model

RULES = ("simc", "imc", "lambda")
CONTROLLERS = ("pi", "pid")
FORMS = {
    "series": "parallel (from series Kc*(1 + 1/(Ti*s))*(1 + Td*s))",
    "ideal": "parallel (from ideal Kc*(1 + 1/(Ti*s) + Td*s))",
}


@dataclass
class Gains:
    """A tuned controller.

    Attributes
    ----------
    kc, ti_s, td_s : float
        Gain ((m/s)/N), integral time (s) and derivative time (s) in ``form``.
    form : str
        ``"series"`` (Kc(1 + 1/(Ti s))(1 + Td s)) or ``"ideal"`` (Kc(1 + 1/(Ti s) + Td s)).
    tau_c : float
        Closed-loop time constant (tau_c or lambda) used, s.
    tuned_on : dict
        The model the formula was applied to: K, tau1, tau2, theta (after the
        half rule and the zero-order-hold delay correction), s.
    notes : list of str
        What was assumed or approximated.
    """
    kc: float
    ti_s: float
    td_s: float
    form: str
    tau_c: float
    tuned_on: dict
    notes: list

    def parallel(self) -> tuple[float, float, float]:
        """(kp, ki, kd) of the firmware's parallel form kp + ki/s + kd*s."""
        if self.form == "series":
            return series_to_parallel(self.kc, self.ti_s, self.td_s)
        return ideal_to_parallel(self.kc, self.ti_s, self.td_s)


def series_to_parallel(kc: float, ti: float, td: float) -> tuple[float, float, float]:
    """Series (interacting) Kc(1 + 1/(Ti s))(1 + Td s) -> parallel kp + ki/s + kd s.

    kp = Kc(1 + Td/Ti), ki = Kc/Ti, kd = Kc*Td (units of Kc, Kc/s, Kc*s)."""
    return kc * (1.0 + td / ti), kc / ti, kc * td


def ideal_to_parallel(kc: float, ti: float, td: float) -> tuple[float, float, float]:
    """Ideal (ISA) Kc(1 + 1/(Ti s) + Td s) -> parallel: kp = Kc, ki = Kc/Ti, kd = Kc*Td."""
    return kc, kc / ti, kc * td


def effective_delay(theta: float, dt: float) -> tuple[float, str | None]:
    """Dead time the formulas use: theta, or theta + dt/2 when theta is below one
    sample - the zero-order hold of a sampled controller delays by about half a
    period, and a tuning formula with theta ~ 0 would ask for an unbounded gain."""
    if theta < dt:
        return theta + dt / 2, (f"theta = {theta:g} s is below one sample: tuned with theta_eff = theta + dt/2 = "
                                f"{theta + dt / 2:g} s (zero-order hold)")
    return theta, None


def half_rule(tau1: float, tau2: float, theta: float) -> tuple[float, float]:
    """Skogestad's half rule, SOPDT -> FOPDT for PI tuning: half of the smaller lag
    goes to the dominant lag, half to the dead time.  Returns (tau, theta) in s."""
    return tau1 + tau2 / 2, theta + tau2 / 2


def default_tau_c(rule: str, controller: str, tau: float, theta: float) -> float:
    """Default closed-loop time constant (s) of each rule (docs/tuning.md).

    simc: tau_c = theta (Skogestad's 'tight but robust' choice).
    imc: lambda = max(1.7 theta, 0.1 tau) for PI, max(0.8 theta, 0.1 tau) for PID
    (Rivera, Morari & Skogestad's recommended lower bounds for robustness).
    lambda: lambda = tau (the closed loop as fast as the open loop: conservative).
    """
    if rule == "simc":
        return theta
    if rule == "imc":
        return max((1.7 if controller == "pi" else 0.8) * theta, 0.1 * tau)
    return tau


def tune(m: Model, rule: str = "simc", controller: str = "pi", tau_c: float | None = None,
         tau_c_factor: float | None = None, dt: float = 0.01) -> Gains:
    """Controller for model ``m`` by ``rule``.

    Parameters
    ----------
    m : Model
    rule : {"simc", "imc", "lambda"}
    controller : {"pi", "pid"}
    tau_c : float, optional
        Closed-loop time constant (tau_c or lambda), s.  Overrides the default.
    tau_c_factor : float, optional
        tau_c = factor * theta (theta after the half rule / zero-order-hold correction).
    dt : float
        Control period, s (for the zero-order-hold correction of a tiny delay).

    Returns
    -------
    Gains
        In the rule's form: series for simc and lambda, ideal for imc PID (PI is the
        same in both).
    """
    if rule not in RULES:
        raise TuneError(f"unknown rule {rule!r}; choose one of {', '.join(RULES)}")
    if controller not in CONTROLLERS:
        raise TuneError(f"unknown controller {controller!r}; choose pi or pid")
    notes = []
    theta, why = effective_delay(m.theta, dt)
    if why:
        notes.append(why)
    k, t1, t2 = m.K, m.tau1, m.tau2
    sopdt_pid = m.kind == "sopdt" and controller == "pid"
    if m.kind == "sopdt" and controller == "pi":
        t1, theta = half_rule(t1, t2, theta)
        t2 = 0.0
        notes.append(f"PI on a SOPDT model: half rule -> FOPDT tau = {t1:g} s, theta = {theta:g} s")
    if m.kind == "fopdt" and controller == "pid" and rule != "imc":
        notes.append(f"{rule} on a FOPDT model gives no derivative (Td = 0); fit a sopdt model for PID")
    if tau_c is not None:
        tc = tau_c
    elif tau_c_factor is not None:
        tc = tau_c_factor * theta
    else:
        tc = default_tau_c(rule, controller, t1, theta)
    if tc <= 0:
        raise TuneError(f"tau_c = {tc:g} s must be > 0 (theta is 0: give --tau-c in seconds)")
    tuned_on = {"K": k, "tau1": t1, "tau2": t2, "theta": theta}
    if rule == "simc":
        # Skogestad 2003: Kc = tau1/(k(tau_c + theta)), Ti = min(tau1, 4(tau_c + theta)), Td = tau2
        kc = t1 / (k * (tc + theta))
        ti = min(t1, 4.0 * (tc + theta))
        td = t2 if sopdt_pid else 0.0
        return Gains(kc, ti, td, "series", tc, tuned_on, notes)
    if rule == "lambda":
        # pole cancellation: Ti = tau1 (and Td = tau2), closed loop ~ e^-theta s/(lambda s + 1)
        kc = t1 / (k * (tc + theta))
        return Gains(kc, t1, t2 if sopdt_pid else 0.0, "series", tc, tuned_on, notes)
    # imc (Rivera, Morari & Skogestad 1986), ideal form
    if controller == "pi":
        return Gains(t1 / (k * (tc + theta)), t1, 0.0, "ideal", tc, tuned_on, notes)
    if m.kind == "fopdt":
        # first-order Pade of the delay: Kc = (2tau + theta)/(k(2 lambda + theta)),
        # Ti = tau + theta/2, Td = tau theta/(2 tau + theta)
        kc = (2 * t1 + theta) / (k * (2 * tc + theta))
        return Gains(kc, t1 + theta / 2, t1 * theta / (2 * t1 + theta), "ideal", tc, tuned_on, notes)
    # SOPDT: Kc = (tau1 + tau2)/(k(lambda + theta)), Ti = tau1 + tau2, Td = tau1 tau2/(tau1 + tau2)
    kc = (t1 + t2) / (k * (tc + theta))
    return Gains(kc, t1 + t2, t1 * t2 / (t1 + t2), "ideal", tc, tuned_on, notes)
