"""``rigloop sysid``: system identification from a logged input and output.

Fits a process model with dead time (FOPDT, SOPDT), an ARX model (MATLAB's
convention) or a continuous transfer function to one input and one output column
of a CSV/Parquet file, the HIL's time-series log or a python-can log decoded through
the rig DBC; validates it on a separate sample range by *simulation* fit and residual
correlation tests, and writes the model as JSON for ``rigloop tune``.

examples::

    # HIL time-series log: drawworks velocity command -> WOB
    rigloop sysid runs/ident/timeseries.csv --time t_s --input vel_cmd_m_s --output wob_n \\
        --model fopdt --detrend mean --estimate 0:6000 --validate 6000: --plot fopdt.png

    # the same run's CAN log (candump), signals named Message.Signal from the DBC
    rigloop sysid runs/ident/bus.log --input DrawworksCmd.VelocityCmd --output CtrlMeas.Wob \\
        --model sopdt --detrend mean --out wob_sopdt.json --operating-point depth=0.15 layer=sandstone

    # ARX [2 2 3] on uniformly sampled rows (9 s apart), and an order search
    rigloop sysid furnace.csv --ts 9 --input gas --output co2 --model arx:2,2,3 --detrend mean --json
    rigloop sysid furnace.csv --ts 9 --input gas --output co2 --order-search arx:1-4,1-4,1-6 \\
        --estimate 0:200 --validate 200:

Ranges (``--estimate``/``--validate``) are sample indices A:B with Python slice
semantics, counted after resampling.  Methods, conventions (fit %, initial conditions,
residual tests) and the JSON schema: docs/sysid.md.

Exit codes: 0 fitted, 1 validation fit below ``--min-fit``, 2 bad input or a fit that
cannot be trusted (the message names the file/column and says what to do).
"""
from __future__ import annotations

# The package, bottom up (each module imports only those above it; the docstring above is
# the CLI's --help):
#   errors     SysidError
#   data       reading through rigloop.io.tables, prepare (checks, uniform grid), ranges, detrend
#   models     --model specs, fractional-delay ZOH discretisation, simulation, fit %, step responses
#   fit        process-model (FOPDT/SOPDT), TF and ARX fits, the ARX order search
#   residuals  whiteness and input-independence tests
#   pipeline   identify() (read, check, fit, validate) and its Result
#   report     the validation plots and the human-readable summary
# Everything other code uses is re-exported here: `from rigloop.control import sysid`, then
# sysid.identify, sysid.SysidError, sysid.parse_model, ...
from rigloop.control.sysid.errors import (  # noqa: F401
    SysidError,
)
from rigloop.control.sysid.data import (  # noqa: F401
    UNIFORM_RTOL, GAP_FACTOR, Table, Record, zoh_resample, prepare, load, parse_range, detrend,
)
from rigloop.control.sysid.models import (  # noqa: F401
    MAX_TF_POLES, MODEL_STRUCTURE, ModelSpec, parse_model, forced_response, free_basis, init_basis, simulate,
    simulate_fit, fit_percent, c2d_delay, fopdt_ss, sopdt_ss, fopdt_zoh, sopdt_zoh, process_c2d, tf_ss,
    step_response,
)
from rigloop.control.sysid.fit import (  # noqa: F401
    TAU_LO_FRAC, TAU_HI_FRAC, MAX_DELAY_FRAC, MIN_SAMPLES, MAX_ORDER_CANDIDATES, Fit, fit_process, fit_tf,
    arx_regressors, fit_arx, arx_prediction_errors, parse_order_search, order_search,
)
from rigloop.control.sysid.residuals import (  # noqa: F401
    Z99, ALPHA, DEFAULT_LAGS, residual_tests,
)
from rigloop.control.sysid.pipeline import (  # noqa: F401
    Result, parse_operating_point, identify,
)
from rigloop.control.sysid.report import (  # noqa: F401
    plot, print_human,
)
