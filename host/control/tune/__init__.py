"""``rigloop tune``: PID tuning from identified process models, robustness checks on
the model, and the WOB gain-schedule file the rig controller loads at boot.

examples::

    rigloop tune runs/id/depth_0.05.json                       # SIMC PI, tau_c = theta, table
    rigloop tune m1.json m2.json m3.json --schedule-out wob_schedule.json
    rigloop tune m1.json m2.json --rule imc --controller pid --json
    rigloop tune m1.json --tau-c-factor 2 --plot tune.png
    rigloop tune a.json b.json --at wob=100 --at wob=200       # operating points given here
    rigloop tune m.json --ms-target 1.6 --step-n -10 --u0-m-s 0.003   # step through the slew limit
    rigloop tune m1.json m2.json --robust-at depth=0.33       # a breakpoint for rock with no model

Input: model files written by ``rigloop sysid --out`` with ``"model": "fopdt"``
(params K, tau, theta) or ``"sopdt"`` (K, tau1, tau2, theta), each with its
``operating_point`` ({"depth": m} or {"wob": N}); ``--at KEY=VALUE`` (once per file,
in order) overrides it.  The operating-point key is the scheduling variable.  Units:
input drawworks velocity command (m/s, positive lowers the block), output WOB (N), so
K is N/(m/s) and the gains are (m/s)/N.

Rules (see docs/tuning.md): ``simc`` (Skogestad 2003, tau_c = theta by default),
``imc`` (Rivera, Morari & Skogestad 1986) and ``lambda`` (pole cancellation, lambda =
tau by default).  Gains are reported in the rule's own form (``kc``, ``ti_s``,
``td_s``) and in the firmware's parallel form (``kp``, ``ki``, ``kd``).

Checks per point, on the model with its delay and with the controller as the firmware
runs it (parallel PID at --dt, backward-Euler integral, derivative on the measurement
filtered with --tf-s): gain and phase margin and Ms = max|S| of the discrete-time loop
(delay rounded to samples, zero-order hold) - these are the reported figures - plus
the same three on the continuous loop with a Pade delay as a cross-check, and the
overshoot and 2 % settling time of a set-point step.  A point with Ms > --ms-max
(default 1.7) or an unstable loop fails.

Exit codes: 0 every point meets the requirement; 1 a point fails it (everything is
still reported, and nothing is written to --schedule-out unless --force); 2 bad input
(the message names the file and key).
"""
from __future__ import annotations

# The package, bottom up (each module imports only those above it; the docstring above is
# the CLI's --help):
#   errors      TuneError
#   models      the sysid model files: Model, load_model(s), --at
#   rules       SIMC, IMC, lambda; tau_c defaults, half rule, series/ideal -> parallel
#   loop        the sampled loop as the firmware runs it: margins, Ms, Pade cross-check,
#               set-point steps (also through the actuator's slew and saturation), check()
#   scheduling  robust gains, the engineering schedule, firmware limits and rounding,
#               the schedule file (through rigloop.control.schedule)
#   pipeline    run(): every model tuned and checked, the --json document
#   report      the text table and the plot
# Everything other code uses is re-exported here: `from rigloop.control import tune`, then
# tune.run, tune.TuneError, tune.tune, ...
from rigloop.control.tune.errors import (  # noqa: F401
    TuneError,
)
from rigloop.control.tune.models import (  # noqa: F401
    VARIABLES, MAX_POINTS, Model, parse_at, load_model, load_models,
)
from rigloop.control.tune.rules import (  # noqa: F401
    RULES, CONTROLLERS, FORMS, Gains, series_to_parallel, ideal_to_parallel, effective_delay, half_rule,
    default_tau_c, tune,
)
from rigloop.control.tune.loop import (  # noqa: F401
    PADE_ORDER, SETTLE_BAND, MARGINS_FROM, Loop, plant_zoh, pid_z, make_loop, margins, freq_grid,
    closed_loop_poles, step_setpoint, Actuator, actuator_from_rig, step_actuated, step_metrics, step_horizon,
    pade_margins, worst_ms, check,
)
from rigloop.control.tune.scheduling import (  # noqa: F401
    robust_gains, schedule_eng, firmware_limits, quantisation, source_of, write_schedule,
)
from rigloop.control.tune.pipeline import (  # noqa: F401
    tau_c_for_ms, run,
)
from rigloop.control.tune.report import (  # noqa: F401
    plot, table,
)
