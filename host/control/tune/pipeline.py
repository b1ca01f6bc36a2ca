"""The ``rigloop tune`` pipeline: :func:`run` loads the models, tunes every point (with
tau_c chosen for an Ms target if asked, :func:`tau_c_for_ms`), checks it on the sampled
loop and builds the schedule; the result is the ``--json`` document (docs/tuning.md).
"""
from __future__ import annotations

import math
from pathlib import Path

from rigloop.control.tune.errors import TuneError
from rigloop.control.tune.loop import MARGINS_FROM, Actuator, check, worst_ms
from rigloop.control.tune.models import MAX_POINTS, VARIABLES, Model, load_models, parse_at
from rigloop.control.tune.rules import FORMS, tune
from rigloop.control.tune.scheduling import _limit_error, quantisation, robust_gains, schedule_eng


def tau_c_for_ms(m: Model, ms_target: float, rule: str, controller: str, dt: float, tf_s: float) -> float:
    """The tightest tau_c (s) whose loop, checked as :func:`check` does, has
    Ms <= ``ms_target``: bisection on log(tau_c) between dt/2 and 50*(tau + theta).
    Equal robustness at every operating point is what makes a schedule worth having:
    each point gets the fastest loop the requirement allows.  Raises TuneError when
    even the slowest candidate misses the target."""
    def ms_of(tc: float) -> float:
        return worst_ms(*tune(m, rule, controller, tc, None, dt).parallel(), [m], dt, tf_s)
    lo, hi = 0.5 * dt, 50.0 * (m.tau1 + m.tau2 + m.theta)
    if ms_of(hi) > ms_target:
        raise TuneError(f"{m.file}: no tau_c up to {hi:.3g} s reaches Ms <= {ms_target:g}")
    if ms_of(lo) <= ms_target:
        return lo
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        if ms_of(mid) <= ms_target:
            hi = mid
        else:
            lo = mid
        if hi / lo < 1.002:
            break
    return hi


def _robust_points(texts: list[str], variable: str, ats: list[float]) -> list[float]:
    """The ``--robust-at`` breakpoints, checked against the models' operating points
    ``ats``: on the schedule's variable, >= 0, at least two firmware LSBs (0.1 mm or
    0.1 N) from every other breakpoint, and within the table's size."""
    if len(ats) + len(texts) > MAX_POINTS:
        raise TuneError(f"{len(ats)} operating points and {len(texts)} --robust-at: the firmware "
                        f"schedule holds at most {MAX_POINTS} breakpoints")
    unit = 1e-4 if variable == "depth" else 0.1          # the firmware's breakpoint LSB
    out: list[float] = []
    for text in texts:
        key, val = parse_at(text, "--robust-at")
        if val < 0:
            raise TuneError(f"--robust-at {text}: the operating point must be >= 0")
        if key != variable:
            raise TuneError(f"--robust-at {text}: the schedule is on {variable}, not {key}")
        near = [q for q in ats + out if abs(round(val / unit) - round(q / unit)) < 2]
        if near:
            raise TuneError(f"--robust-at {text}: there is already a breakpoint at {variable} = {near[0]:g}; "
                            f"the firmware needs breakpoints at least {2 * unit:g} {VARIABLES[variable]} apart")
        out.append(val)
    return out


def run(paths: list[Path], rule: str = "simc", controller: str = "pi", tau_c: float | None = None,
        tau_c_factor: float | None = None, ms_max: float = 1.7, tf_s: float = 0.05, dt: float = 0.01,
        ats: list[str] | None = None, ms_target: float | None = None, act: Actuator | None = None,
        robust_at: list[str] | None = None) -> dict:
    """Tune and check every model; the ``--json`` document (without ``schedule_file``).

    Raises
    ------
    TuneError
        On bad input (files, options, unrepresentable gains).
    """
    if not (0.0005 <= dt <= 0.1):
        raise TuneError(f"--dt {dt:g} s: the firmware's control period must be within 0.0005..0.1 s")
    if tf_s < 0 or not math.isfinite(tf_s):
        raise TuneError(f"--tf-s {tf_s:g} must be >= 0 s")
    if not ms_max > 1.0:
        raise TuneError(f"--ms-max {ms_max:g} must be > 1 (Ms = max|S| >= 1 for any loop with integral action)")
    for name, v in (("--tau-c", tau_c), ("--tau-c-factor", tau_c_factor)):
        if v is not None and not (v > 0 and math.isfinite(v)):
            raise TuneError(f"{name} {v:g} must be > 0")
    models = load_models(paths, ats, dt)
    variable = models[0].variable
    r_at = _robust_points(robust_at or [], variable, [m.at for m in models])
    if ms_target is not None:
        if not 1.0 < ms_target <= ms_max:
            raise TuneError(f"--ms-target {ms_target:g} must be within 1..--ms-max ({ms_max:g})")
        if tau_c is not None or tau_c_factor is not None:
            raise TuneError("--ms-target chooses tau_c itself: give it without --tau-c/--tau-c-factor")
        points = []
        for m in models:
            tc = tau_c_for_ms(m, ms_target, rule, controller, dt, tf_s)
            pt = check(m, tune(m, rule, controller, tc, None, dt), dt, tf_s, ms_max, act)
            pt["tau_c_chosen_s"] = tc
            points.append(pt)
    else:
        points = [check(m, tune(m, rule, controller, tau_c, tau_c_factor, dt), dt, tf_s, ms_max, act)
                  for m in models]
    robust = None
    if r_at:
        robust = robust_gains(points, models, dt, tf_s, ms_max)
        robust["at"] = sorted(r_at)
    sched, note = schedule_eng(points, variable, robust, r_at)
    notes = [note] if note else []
    fw_error = _limit_error(points, variable, dt, tf_s)
    qerr = None
    if fw_error is None:
        try:
            fw, qerr = quantisation(sched, dt)
        except TuneError as e:
            fw_error = str(e)
    if qerr is not None and qerr > 0.5:
        notes.append(f"fixed-point rounding changes a gain by up to {qerr:.2f} % (one shift per column: "
                     "gains spread over a wide range lose resolution at the small end)")
    form = FORMS["ideal" if rule == "imc" and controller == "pid" else "series"]
    return {"rule": rule, "controller": controller, "form": form, "variable": variable,
            "unit": VARIABLES[variable], "dt_s": dt, "tf_s": tf_s, "ms_max": ms_max,
            "tau_c_s": tau_c, "tau_c_factor": tau_c_factor, "ms_target": ms_target, "margins_from": MARGINS_FROM,
            "actuator": None if act is None else act.record(),
            "ok": all(p["ok"] for p in points), "points": points, "robust": robust, "schedule": sched,
            "quantisation_pct": qerr, "firmware_error": fw_error, "notes": notes}
