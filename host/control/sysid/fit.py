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

import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rigloop import __version__
from rigloop.control.sysid.data import Record, detrend, load, parse_range
from rigloop.control.sysid.errors import SysidError
from rigloop.control.sysid.models import (
    MODEL_STRUCTURE, ModelSpec, _history, c2d_delay, fit_percent, forced_response, free_basis, init_basis,
    parse_model, process_c2d, simulate, simulate_fit, step_response, tf_ss,
)
from rigloop.io import tables

Z99 = 2.5758293035489004   # two-sided 99 % normal quantile: per-lag band +-Z99/sqrt(N)
ALPHA = 0.01               # level of the portmanteau pass/fail decisions (99 % confidence)
DEFAULT_LAGS = 25          # lags of the residual tests (MATLAB's resid default)
TAU_LO_FRAC = 0.01         # time constants are bounded below by ts/100 ...
TAU_HI_FRAC = 10.0         # ... and above by 10x the estimation record's duration
MAX_DELAY_FRAC = 0.25      # default delay search bound: a quarter of the estimation record
MIN_SAMPLES = 20           # the least samples in any range, and >= 10 per parameter
MAX_ORDER_CANDIDATES = 2000


# --------------------------------------------------------------------- model fits

@dataclass
class Fit:
    """A fitted model: parameters, their standard errors and its ZOH discrete form.

    ``b``/``a`` are q^-1 polynomials at the record's ts (delay zeros included in ``b``);
    ``residual`` is ``"simulation"`` for the output-error models and ``"prediction"`` for ARX;
    ``offset`` is the output-error models' fitted output offset (ARX has none, as in MATLAB).
    """
    spec: ModelSpec
    params: dict
    stderr: dict
    b: np.ndarray
    a: np.ndarray
    est_errors: np.ndarray
    method: dict
    residual: str = "simulation"
    extra: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    offset: float = 0.0


def _stderr(jac: np.ndarray, resid: np.ndarray) -> tuple:
    """Standard errors sqrt(diag(s^2 (J^T J)^-1)), s^2 = ||r||^2/(N - p), and the condition of J."""
    n, p = jac.shape
    s2 = float(resid @ resid) / max(n - p, 1)
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    inv = np.where(sv > sv[0] * 1e-14, 1.0 / np.where(sv > 0, sv, 1.0) ** 2, 0.0)
    cov = (vt.T * inv) @ vt * s2
    return np.sqrt(np.clip(np.diag(cov), 0.0, None)), cov, cond


def _project(y: np.ndarray, q: np.ndarray | None) -> np.ndarray:
    return y if q is None else y - q @ (q.T @ y)


def _orth(f: np.ndarray) -> np.ndarray | None:
    if f.shape[1] == 0:
        return None
    uu, sv, _ = np.linalg.svd(f, full_matrices=False)
    return uu[:, sv > sv[0] * 1e-10]


def _grid_start(kind: str, cands: list, u, y, ts, est, init, dmax: int, theta_fixed: float | None) -> tuple:
    """Best (gain, lags, delay) over candidate lags x integer delays 0..dmax.

    For each candidate (unit gain) the model's output is filtered once; a delay of d
    samples is a shift of it, and the gain is linear, so every delay's least-squares
    gain and error follow from correlations (free responses projected out for
    ``init='estimate'``).  With ``theta_fixed`` only that delay is tried.
    """
    from scipy.signal import correlate, lfilter
    a0, b0 = est
    n = b0 - a0
    yv = y[a0:b0]
    best_sse = math.inf
    best: tuple[float, tuple, int] | None = None     # (gain, lags, delay in samples) of best_sse
    for cand in cands:
        b, a = process_c2d(kind, 1.0, cand, ts, theta_fixed if theta_fixed is not None else 0.0)
        d_hi = 0 if theta_fixed is not None else dmax
        p = d_hi + len(b)
        w = lfilter(b, a, np.concatenate([_history(u, a0, p, init)[0], u[a0:b0]]))
        # the offset (and, for 'estimate', the free responses) are projected out: they are linear too
        q = _orth(np.column_stack([np.ones(n)] + ([free_basis(a, n)] if init == "estimate" else [])))
        yp = _project(yv, q)
        seg = w[p - d_hi:p + n]
        c = correlate(seg, yp, mode="valid", method="fft")[::-1]
        sq = np.concatenate([[0.0], np.cumsum(seg * seg)])
        s = (sq[n:n + d_hi + 1] - sq[:d_hi + 1])[::-1]
        if q is not None:
            for j in range(q.shape[1]):
                s = s - correlate(seg, q[:, j], mode="valid", method="fft")[::-1] ** 2
        ok = s > 1e-300
        sse = np.where(ok, float(yp @ yp) - np.where(ok, c * c / np.where(ok, s, 1.0), 0.0), math.inf)
        d = int(np.argmin(sse))
        if sse[d] < best_sse:
            best_sse, best = float(sse[d]), (float(c[d] / s[d]), cand, d)
    if best is None:
        raise SysidError("no starting point for the fit: the simulated responses are all zero (no excitation "
                         "in the estimation range?)")
    theta0 = theta_fixed if theta_fixed is not None else best[2] * ts
    return best[0], best[1], theta0


def _delay_and_conditioning_warnings(free_theta: bool, theta: float, theta_max: float, ts: float,
                                     cond: float) -> list[str]:
    out = []
    if free_theta and theta >= theta_max - 0.5 * ts:
        out.append(f"theta = {theta:.4g} s is at the delay search bound {theta_max:.4g} s: the true delay may be "
                   "longer; raise --max-delay or check that the input and output are aligned")
    if cond > 1e10:
        out.append(f"the Jacobian is ill-conditioned (condition {cond:.2g}): some parameters are not determined "
                   "by these data and their standard errors are unreliable")
    return out


def _solve(resid, x0, lb, ub, max_nfev, label):
    """Bounded simulation-error least squares (trust-region reflective); raises
    SysidError when it stops on the evaluation limit or diverges."""
    from scipy.optimize import least_squares
    max_nfev = max_nfev or 100 * len(x0)
    res = least_squares(resid, np.asarray(x0, float), bounds=(lb, ub), method="trf", x_scale="jac",
                        max_nfev=max_nfev)
    if res.status == 0:
        raise _nfev_error(label, res, max_nfev)
    if not np.isfinite(res.cost) or res.cost >= 1e299:
        raise SysidError(f"{label}: the fit diverged (non-finite error); check the data and ranges")
    return res


def _nfev_error(label: str, res, max_nfev: int) -> SysidError:
    return SysidError(f"{label}: the fit did not converge in {res.nfev} evaluations (limit {max_nfev}; "
                      f"{res.message}): fix the delay with --delay, try a simpler model, or use data with more "
                      "excitation")


def fit_process(spec: ModelSpec, u, y, ts: float, est: tuple, init: str, delay: float | None,
                max_delay: float | None, max_nfev: int | None = None) -> Fit:
    """FOPDT/SOPDT by simulation-error least squares with the delay estimated.

    1. Start: grid over time constants (log-spaced ts/4 .. 2x record; SOPDT with
       tau2/tau1 in 0.03..1) and every integer sample delay 0..max_delay/ts, gain by
       linear least squares (see ``_grid_start``).
    2. Refine K, tau(s) and theta together with ``scipy.optimize.least_squares``
       (trust-region reflective, bounds tau in [ts/100, 10x record], theta in
       [0, max_delay]) on the simulation error, theta continuous through the
       fractional-delay discretisation ``c2d_delay``.  The linear terms -- the output
       offset and, for ``init='estimate'``, the initial conditions -- are eliminated by
       least squares at every step (variable projection, ``simulate_fit``).

    Standard errors: sqrt(diag(s^2 (J^T J)^-1)) with J the finite-difference Jacobian of
    the residual at the optimum and s^2 = SSE/(N - p).

    Raises
    ------
    SysidError
        The optimiser stops without converging, or the residual is not finite.
    """
    a0, b0 = est
    n = b0 - a0
    dur = n * ts
    tau_lo, tau_hi = TAU_LO_FRAC * ts, TAU_HI_FRAC * dur
    theta_max = float(max_delay) if max_delay is not None else MAX_DELAY_FRAC * dur
    dmax = int(min(math.floor(theta_max / ts + 1e-9), n // 2))
    taus = np.geomspace(max(tau_lo, ts / 4), max(2.0 * dur, ts), 40)
    cands: list[tuple[float, ...]]
    if spec.kind == "fopdt":
        cands = [(t,) for t in taus]
    else:
        cands = [(t, max(r * t, tau_lo)) for t in taus for r in (0.03, 0.1, 0.25, 0.5, 1.0)]
    k0, lags0, theta0 = _grid_start(spec.kind, cands, u, y, ts, est, init, dmax, delay)
    free_theta = delay is None
    yv = y[a0:b0]

    def unpack(x):
        return x[0], tuple(x[1:1 + len(lags0)]), (x[-1] if free_theta else delay)

    def resid(x):
        k, lags, th = unpack(x)
        b, a = process_c2d(spec.kind, k, lags, ts, th)
        r = yv - simulate_fit(b, a, u, y, a0, b0, init)[0]
        return r if np.all(np.isfinite(r)) else np.full(n, 1e150)

    x0 = [k0, *[min(max(t, tau_lo), tau_hi) for t in lags0]] + ([min(theta0, theta_max)] if free_theta else [])
    lb = [-np.inf] + [tau_lo] * len(lags0) + ([0.0] if free_theta else [])
    ub = [np.inf] + [tau_hi] * len(lags0) + ([theta_max] if free_theta else [])
    res = _solve(resid, x0, lb, ub, max_nfev, spec.label)
    se, _, cond = _stderr(res.jac, res.fun)
    k, lags, th = unpack(res.x)
    se_k, se_lags = float(se[0]), list(map(float, se[1:1 + len(lags)]))
    se_th = float(se[-1]) if free_theta else None
    if spec.kind == "sopdt" and lags[1] > lags[0]:          # report tau1 as the slower lag
        lags, se_lags = (lags[1], lags[0]), [se_lags[1], se_lags[0]]
    names = ["K"] + (["tau"] if spec.kind == "fopdt" else ["tau1", "tau2"])
    params = dict(zip(names, [float(k), *map(float, lags)]))
    params["theta"] = float(th)
    stderr: dict[str, float | None] = dict(zip(names, [se_k, *se_lags]))
    stderr["theta"] = se_th
    b, a = process_c2d(spec.kind, k, lags, ts, th)
    offset = simulate_fit(b, a, u, y, a0, b0, init)[1]
    warnings = _bound_warnings(params, names[1:], tau_lo, tau_hi, th, theta_max, free_theta, ts, cond)
    if spec.kind == "sopdt" and abs(lags[0] - lags[1]) < 0.05 * lags[0]:
        warnings.append("tau1 and tau2 are within 5 % of each other: they are poorly separated (large, correlated "
                        "standard errors); an FOPDT may describe the data as well")
    method = {"estimator": "simulation-error least squares (scipy.optimize.least_squares, trust-region "
                           "reflective, finite-difference Jacobian)",
              "start": "grid over time constants and integer sample delays, gain by linear least squares",
              "linear_terms": "output offset" + (" and initial conditions" if init == "estimate" else "")
                              + " by least squares at every step (variable projection)",
              "delay": "estimated (continuous, fractional-delay ZOH discretisation)" if free_theta else "fixed by --delay",
              "max_delay_s": theta_max if free_theta else None, "tau_bounds_s": [tau_lo, tau_hi],
              "nfev": int(res.nfev), "converged": True, "optimizer_status": int(res.status),
              "jacobian_condition": cond, "stderr": "sqrt(diag(s^2 (J^T J)^-1)), s^2 = SSE/(N - p)"}
    return Fit(spec, params, stderr, b, a, res.fun, method, "simulation", {}, warnings, offset)


def _bound_warnings(params: dict, tau_names: list, tau_lo, tau_hi, theta, theta_max, free_theta, ts, cond) -> list:
    out = []
    for nm in tau_names:
        v = params[nm]
        if tau_lo * 1.01 < v < 0.5 * ts:
            out.append(f"{nm} = {v:.3g} s is shorter than half the sampling period: these data do not resolve it "
                       "(the delay absorbs it); a model with one lag fewer describes them as well")
        if v <= tau_lo * 1.01:
            out.append(f"{nm} = {v:.3g} s is at its lower bound ts/100: the lag is faster than the sampling resolves "
                       "(the data look static or the model has too many lags); use a simpler model or sample faster")
        elif v >= tau_hi * 0.99:
            out.append(f"{nm} = {v:.3g} s is at its upper bound (10x the record): the response looks integrating "
                       "or slower than the record; record longer or use an ARX model")
    out.extend(_delay_and_conditioning_warnings(free_theta, theta, theta_max, ts, cond))
    return out


def _factor_den(fp: np.ndarray, npoles: int) -> np.ndarray:
    """Monic den(s) from factor parameters: [tau0] if NP odd, then (omega, zeta) per pole pair."""
    den = np.array([1.0])
    i = 0
    if npoles % 2:
        den = np.polymul(den, [1.0, 1.0 / fp[0]])
        i = 1
    while i < len(fp):
        w, z = fp[i], fp[i + 1]
        den = np.polymul(den, [1.0, 2.0 * z * w, w * w])
        i += 2
    return den


def _factors_from_taus(taus: list, npoles: int) -> list:
    taus = sorted(taus, reverse=True)
    out = []
    if npoles % 2:
        out.append(taus.pop(0))
    while taus:
        ta, tb = taus.pop(0), taus.pop(0)
        w = 1.0 / math.sqrt(ta * tb)
        out += [w, (ta + tb) / (2.0 * math.sqrt(ta * tb))]
    return out


def fit_tf(spec: ModelSpec, u, y, ts: float, est: tuple, init: str, delay: float | None,
           max_delay: float | None, max_nfev: int | None = None) -> Fit:
    """Continuous num(s)/den(s) e^(-theta s), NP poles and NZ < NP zeros, by simulation error.

    The denominator is parameterised by stable factors -- a real pole 1/tau0 if NP is
    odd, then (s^2 + 2 zeta omega s + omega^2) per pair with omega, zeta > 0 -- so no
    iterate is unstable.  Start: delay and lags from the FOPDT (NP = 1) or SOPDT
    (NP >= 2) grid search, further poles at tau2/3, tau2/9, ...; numerator by linear
    least squares given those poles.  Then all parameters (numerator, factors, theta)
    by ``least_squares`` as for the process models.  Standard errors of ``den`` by the
    delta method through the factor parameters (leading 1: 0).
    """
    a0, b0 = est
    n = b0 - a0
    dur = n * ts
    tau_lo, tau_hi = TAU_LO_FRAC * ts, TAU_HI_FRAC * dur
    theta_max = float(max_delay) if max_delay is not None else MAX_DELAY_FRAC * dur
    npl, nz = spec.npoles, spec.nzeros
    start = fit_process(ModelSpec("fopdt" if npl == 1 else "sopdt"), u, y, ts, est, init, delay, max_delay, max_nfev)
    lag_names = ["tau"] if npl == 1 else ["tau1", "tau2"]
    taus = [start.params[nm] for nm in lag_names]
    while len(taus) < npl:
        taus.append(max(taus[-1] / 3.0, tau_lo * 2))
    fp0 = _factors_from_taus(taus, npl)
    theta0 = start.params["theta"]
    free_theta = delay is None
    yv = y[a0:b0]
    den0 = _factor_den(np.array(fp0), npl)
    # numerator start: the response is linear in the numerator coefficients
    cols = []
    for j in range(nz + 1):
        e = np.zeros(nz + 1)
        e[j] = 1.0
        b, a = c2d_delay(*tf_ss(e, den0), ts, theta0)
        cols.append(forced_response(b, a, u, a0, b0, init)[0])
    mat = np.column_stack(cols + [np.ones(n)])
    if init == "estimate":
        mat = np.column_stack([mat, init_basis(b, a, u, a0, b0)[1]])
    num0 = np.linalg.lstsq(mat, yv, rcond=None)[0][:nz + 1]
    nn = nz + 1

    def unpack(x):
        return x[:nn], x[nn:nn + len(fp0)], (x[-1] if free_theta else delay)

    def resid(x):
        num, fp, th = unpack(x)
        b, a = c2d_delay(*tf_ss(num, _factor_den(fp, npl)), ts, th)
        r = yv - simulate_fit(b, a, u, y, a0, b0, init)[0]
        return r if np.all(np.isfinite(r)) else np.full(n, 1e150)

    fp_lb, fp_ub = [], []
    if npl % 2:
        fp_lb.append(tau_lo)
        fp_ub.append(tau_hi)
    for _ in range(npl // 2):
        fp_lb += [1.0 / tau_hi, 1e-3]
        fp_ub += [1.0 / tau_lo, 1e3]
    x0 = np.concatenate([num0, np.clip(fp0, fp_lb, fp_ub), [min(theta0, theta_max)] if free_theta else []])
    lb = [-np.inf] * nn + fp_lb + ([0.0] if free_theta else [])
    ub = [np.inf] * nn + fp_ub + ([theta_max] if free_theta else [])
    res = _solve(resid, x0, lb, ub, max_nfev, spec.label)
    se, cov, cond = _stderr(res.jac, res.fun)
    num, fp, th = unpack(res.x)
    den = _factor_den(fp, npl)
    # delta method: d den / d factor parameters, numerically
    jd = np.zeros((npl, len(fp)))
    for i in range(len(fp)):
        h = 1e-7 * max(abs(fp[i]), 1e-12)
        fq = fp.copy()
        fq[i] += h
        jd[:, i] = (_factor_den(fq, npl)[1:] - den[1:]) / h
    cfp = cov[nn:nn + len(fp), nn:nn + len(fp)]
    se_den = [0.0] + list(map(float, np.sqrt(np.clip(np.diag(jd @ cfp @ jd.T), 0.0, None))))
    b, a = c2d_delay(*tf_ss(num, den), ts, th)
    offset = simulate_fit(b, a, u, y, a0, b0, init)[1]
    params = {"num": [float(v) for v in num], "den": [float(v) for v in den], "theta": float(th)}
    stderr = {"num": [float(v) for v in se[:nn]], "den": se_den, "theta": float(se[-1]) if free_theta else None}
    poles = np.roots(den)
    warnings = []
    for p in poles:
        if abs(p) >= 0.99 / tau_lo:
            warnings.append(f"a pole at {p:.4g} rad/s is at the fast bound (100/ts): more poles than the data support")
        if abs(p) <= 1.01 / tau_hi:
            warnings.append(f"a pole at {p:.4g} rad/s is at the slow bound: the response looks integrating")
    for i in range(npl // 2):
        if fp[(npl % 2) + 2 * i + 1] <= 1.01e-3:
            warnings.append("a pole pair is at the damping bound zeta = 0.001 (nearly undamped)")
    warnings.extend(_delay_and_conditioning_warnings(free_theta, th, theta_max, ts, cond))
    extra = {"gain": float(num[-1] / den[-1]) if den[-1] != 0 else None,
             "poles": [[float(p.real), float(p.imag)] for p in poles],
             "zeros": [[float(z.real), float(z.imag)] for z in np.roots(num)] if nz else [],
             "np": npl, "nz": nz}
    method = {"estimator": "simulation-error least squares (scipy.optimize.least_squares, trust-region "
                           "reflective, finite-difference Jacobian)",
              "parameterisation": "numerator coefficients; denominator as stable factors (real pole 1/tau0, pairs "
                                  "s^2 + 2 zeta omega s + omega^2)",
              "start": f"{start.spec.kind.upper()} grid search for delay and lags; numerator by linear least squares",
              "delay": "estimated (continuous, fractional-delay ZOH discretisation)" if free_theta else "fixed by --delay",
              "max_delay_s": theta_max if free_theta else None, "nfev": int(res.nfev) + int(start.method["nfev"]),
              "converged": True, "optimizer_status": int(res.status), "jacobian_condition": cond,
              "stderr": "sqrt(diag(s^2 (J^T J)^-1)), s^2 = SSE/(N - p); den by the delta method"}
    return Fit(spec, params, stderr, b, a, res.fun, method, "simulation", extra, warnings, offset)


def arx_regressors(u: np.ndarray, y: np.ndarray, start: int, stop: int, na: int, nb: int, nk: int,
                   first: int | None = None) -> tuple:
    """ARX regression rows k = first..stop-1 (default first = start + max(na, nk+nb-1)).

    Row k is [-y(k-1) ... -y(k-na), u(k-nk) ... u(k-nk-nb+1)]; only samples inside
    [start, stop) are used (as MATLAB's arx, the first rows serve as initial conditions).

    Returns
    -------
    (phi, target): shapes (rows, na+nb) and (rows,).
    """
    lag = max(na, nk + nb - 1)
    first = start + lag if first is None else first
    k = np.arange(first, stop)
    cols = [-y[k - i] for i in range(1, na + 1)] + [u[k - nk - j] for j in range(nb)]
    phi = np.column_stack(cols) if cols else np.zeros((len(k), 0))
    return phi, y[k]


def fit_arx(spec: ModelSpec, u, y, est: tuple, first: int | None = None) -> Fit:
    """ARX [na nb nk] by ordinary least squares (numpy lstsq, SVD) on the estimation range.

    Convention (MATLAB): y(k) + a1 y(k-1) + ... + a_na y(k-na) = b1 u(k-nk) + ... +
    b_nb u(k-nk-nb+1) + e(k).  Standard errors sqrt(diag(s^2 (Phi^T Phi)^-1)),
    s^2 = ||e||^2/(rows - p).

    Raises
    ------
    SysidError
        Too few rows, or a rank-deficient regressor (input not persistently exciting).
    """
    na, nb, nk = spec.na, spec.nb, spec.nk
    phi, tgt = arx_regressors(u, y, est[0], est[1], na, nb, nk, first)
    p = na + nb
    need = max(MIN_SAMPLES, 10 * p)
    if len(tgt) < need:
        raise SysidError(f"{spec.label}: the estimation range leaves {len(tgt)} regression rows; {p} parameters need "
                         f"at least {need}: give a longer --estimate range or lower orders")
    theta, _, rank, sv = np.linalg.lstsq(phi, tgt, rcond=None)
    if rank < p:
        raise SysidError(f"{spec.label}: the regressor has rank {rank} < {p}: the input does not excite the model "
                         "(not persistently exciting); use data with richer excitation or lower orders")
    e = tgt - phi @ theta
    se, _, cond = _stderr(phi, e)
    a_poly = np.concatenate([[1.0], theta[:na]])
    b_poly = np.concatenate([np.zeros(nk), theta[na:]])
    names = [f"a{i}" for i in range(1, na + 1)] + [f"b{j}" for j in range(1, nb + 1)]
    warnings = []
    if na and np.max(np.abs(np.roots(a_poly))) >= 1.0:
        warnings.append("the ARX model is unstable (a root of A outside the unit circle): its simulation diverges "
                        "and the simulation fit is meaningless; try other orders or detrend the data")
    if cond > 1e10:
        warnings.append(f"the regressor is ill-conditioned (condition {cond:.2g}): standard errors are unreliable")
    sb, sa = float(np.sum(b_poly)), float(np.sum(a_poly))
    extra = {"A": a_poly.tolist(), "B": b_poly.tolist(), "na": na, "nb": nb, "nk": nk,
             "static_gain": sb / sa if sa != 0 else None, "n_regression_rows": int(len(tgt))}
    method = {"estimator": "ordinary least squares (numpy.linalg.lstsq, SVD) on the estimation range",
              "rows": "k = start + max(na, nk+nb-1) .. stop-1 (earlier samples are initial conditions)",
              "converged": True, "regressor_condition": cond,
              "stderr": "sqrt(diag(s^2 (Phi^T Phi)^-1)), s^2 = ||e||^2/(rows - p)"}
    return Fit(spec, dict(zip(names, map(float, theta))), dict(zip(names, map(float, se))), b_poly, a_poly, e,
               method, "prediction", extra, warnings)


def arx_prediction_errors(fit: Fit, u, y, start: int, stop: int) -> np.ndarray:
    """One-step prediction errors of an ARX fit on [start, stop) (its first max-lag samples are history)."""
    s = fit.spec
    phi, tgt = arx_regressors(u, y, start, stop, s.na, s.nb, s.nk)
    theta = np.array(list(fit.params.values()))
    return tgt - phi @ theta


def parse_order_search(text: str) -> list:
    """``arx:NA1-NA2,NB1-NB2,NK1-NK2`` (a single value for a range is allowed) -> list of ModelSpec."""
    m = re.fullmatch(r"\s*arx:(\d+)(?:-(\d+))?,(\d+)(?:-(\d+))?,(\d+)(?:-(\d+))?\s*", text.lower())
    if not m:
        raise SysidError(f"--order-search {text!r}: give arx:NA1-NA2,NB1-NB2,NK1-NK2 (e.g. arx:1-4,1-4,0-10)")
    g = m.groups()
    rng = []
    for lo, hi in ((g[0], g[1]), (g[2], g[3]), (g[4], g[5])):
        lo_i, hi_i = int(lo), int(hi) if hi else int(lo)
        if hi_i < lo_i:
            raise SysidError(f"--order-search {text!r}: range {lo}-{hi} runs backwards")
        rng.append(range(lo_i, hi_i + 1))
    if rng[1].start < 1:
        raise SysidError(f"--order-search {text!r}: nb must start at >= 1")
    specs = [ModelSpec("arx", na=a, nb=b, nk=k) for a in rng[0] for b in rng[1] for k in rng[2]]
    if len(specs) > MAX_ORDER_CANDIDATES:
        raise SysidError(f"--order-search {text!r}: {len(specs)} candidates (limit {MAX_ORDER_CANDIDATES}); "
                         "narrow the ranges")
    return specs


def order_search(specs: list, u, y, est: tuple, val: tuple, init: str) -> dict:
    """Fit every ARX candidate on the same regression rows and rank by AIC.

    Per candidate: simulation fit % on the validation range, AIC = N ln(V) + 2p and
    MDL = N ln(V) + p ln(N) with V = ||e||^2/N the mean squared one-step prediction
    error on the N common estimation rows (rows start after the largest lag of all
    candidates, so every criterion sees the same data).
    """
    first = est[0] + max(max(s.na, s.nk + s.nb - 1) for s in specs)
    n = est[1] - first
    out, failed = [], []
    for s in specs:
        try:
            f = fit_arx(s, u, y, est, first)
        except SysidError as e:            # e.g. rank-deficient for this order: report it, rank the others
            failed.append({"na": s.na, "nb": s.nb, "nk": s.nk, "error": str(e)})
            continue
        v = float(f.est_errors @ f.est_errors) / n
        p = s.na + s.nb
        yh = simulate(f.b, f.a, u, val[0], val[1], init, y)
        fp = fit_percent(y[val[0]:val[1]], yh) if np.all(np.isfinite(yh)) else None
        out.append({"na": s.na, "nb": s.nb, "nk": s.nk, "n_params": p, "fit_percent": fp,
                    "aic": n * math.log(v) + 2 * p if v > 0 else -math.inf,
                    "mdl": n * math.log(v) + p * math.log(n) if v > 0 else -math.inf,
                    "stable": not any("unstable" in w for w in f.warnings)})
    if not out:
        raise SysidError(f"--order-search: no candidate could be fitted ({failed[0]['error']})")
    out.sort(key=lambda c: c["aic"])
    best_mdl = min(out, key=lambda c: c["mdl"])
    return {"criterion": "aic", "definition": "AIC = N ln(V) + 2p, MDL = N ln(V) + p ln(N); V = mean squared one-step "
                                             "prediction error on the common estimation rows",
            "n_rows": n, "best": {k: out[0][k] for k in ("na", "nb", "nk")},
            "best_mdl": {k: best_mdl[k] for k in ("na", "nb", "nk")}, "candidates": out, "failed": failed}


# ------------------------------------------------------------------ residual tests

def _xcorr(x: np.ndarray, z: np.ndarray, lag: int) -> float:
    """sum_k x(k) z(k - lag) over the overlap."""
    n = len(x)
    return float(x[lag:] @ z[:n - lag]) if lag >= 0 else float(x[:n + lag] @ z[-lag:])


def residual_tests(e: np.ndarray, u: np.ndarray, lags: int = DEFAULT_LAGS) -> dict:
    """Whiteness and input-independence of residuals, with 99 % bands.

    ACF r_e(tau), tau = 1..M, and CCF r_eu(tau) = corr(e(k), u(k - tau)), tau = -M..M
    (biased estimates normalised by the zero-lag powers).  The band drawn per lag is
    +-2.58/sqrt(N).  Pass/fail is decided at 1 % over all lags jointly (a per-lag 99 %
    band crossed somewhere among 25-51 lags by a right model 20-40 % of the time):
    whiteness by the Ljung-Box Q = N(N+2) sum r_e^2/(N - tau) ~ chi2(M); independence
    over tau = 0..M (present and past inputs) by N r^T R_u^-1 r ~ chi2(M+1), R_u the
    input's normalised autocorrelation matrix (Ljung 1999, sec. 16.6).  Negative lags
    (input following the residual) indicate feedback and are reported, not tested.
    ``band_pass`` is the per-lag criterion (every lag inside the band), MATLAB-style.
    """
    from scipy.linalg import eigh, toeplitz
    from scipy.stats import chi2
    e = np.asarray(e, float)
    u = np.asarray(u, float)
    n = len(e)
    m = int(max(1, min(lags, n // 4)))
    band = Z99 / math.sqrt(n)
    e0, u0 = e - e.mean(), u - u.mean()
    see, suu = float(e0 @ e0), float(u0 @ u0)
    out: dict[str, Any] = {"n": n, "lags": m, "confidence": 0.99, "band": band}
    if see == 0.0:
        out["whiteness"] = out["independence"] = {"pass": True, "note": "the residual is exactly zero"}
        out["pass"] = True
        return out
    acf = np.array([_xcorr(e0, e0, k) for k in range(m + 1)]) / see
    r = acf[1:]
    q = float(n * (n + 2) * np.sum(r * r / (n - np.arange(1, m + 1))))
    p_w = float(chi2.sf(q, m))
    iw = int(np.argmax(np.abs(r)))
    out["whiteness"] = {"pass": p_w >= ALPHA, "test": "Ljung-Box Q ~ chi2(M)", "statistic": q, "dof": m,
                        "p_value": p_w, "worst_lag": iw + 1, "worst_value": float(r[iw]),
                        "n_outside_band": int(np.sum(np.abs(r) > band)), "band_pass": bool(np.all(np.abs(r) <= band)),
                        "values": [float(v) for v in r]}
    if suu == 0.0:
        out["independence"] = {"pass": None, "note": "the input is constant on the validation range: no "
                                                     "cross-correlation test"}
        out["pass"] = bool(out["whiteness"]["pass"])
        return out
    norm = math.sqrt(see * suu)
    ccf = np.array([_xcorr(e0, u0, k) for k in range(-m, m + 1)]) / norm
    pos, neg = ccf[m:], ccf[:m]
    ru = np.array([_xcorr(u0, u0, k) for k in range(m + 1)]) / suu
    w, v = eigh(toeplitz(ru))
    keep = w > w.max() * 1e-8
    z = v[:, keep].T @ pos
    stat = float(n * np.sum(z * z / w[keep]))
    dof = int(keep.sum())
    p_i = float(chi2.sf(stat, dof))
    ip, ineg = int(np.argmax(np.abs(pos))), int(np.argmax(np.abs(neg)))
    out["independence"] = {"pass": p_i >= ALPHA, "test": "N r^T R_u^-1 r ~ chi2(M+1) over lags 0..M",
                           "statistic": stat, "dof": dof, "p_value": p_i, "worst_lag": ip, "worst_value": float(pos[ip]),
                           "n_outside_band": int(np.sum(np.abs(pos) > band)),
                           "band_pass": bool(np.all(np.abs(pos) <= band)), "values": [float(x) for x in pos],
                           "negative_lags": {"worst_lag": ineg - m, "worst_value": float(neg[ineg]),
                                             "n_outside_band": int(np.sum(np.abs(neg) > band)),
                                             "values": [float(x) for x in neg],
                                             "note": "input correlated with earlier residuals = feedback in the data"}}
    out["pass"] = bool(out["whiteness"]["pass"] and out["independence"]["pass"])
    return out


# ---------------------------------------------------------------------- pipeline

@dataclass
class Result:
    """What ``identify`` found: the JSON document and the arrays for the plot."""
    doc: dict
    t_val: np.ndarray
    y_val: np.ndarray
    yhat_val: np.ndarray
    resid_val: np.ndarray
    step_t: np.ndarray
    step_y: np.ndarray


def parse_operating_point(items: list | None) -> dict:
    """``KEY=VALUE`` strings -> dict (numbers as floats, else strings)."""
    out: dict = {}
    for it in items or []:
        key, eq, val = it.partition("=")
        key = key.strip()
        if not eq or not key:
            raise SysidError(f"--operating-point {it!r}: give KEY=VALUE (e.g. depth=0.15 layer=sandstone)")
        if key in out:
            raise SysidError(f"--operating-point: {key!r} given twice")
        try:
            out[key] = float(val)
        except ValueError:
            out[key] = val
    return out


def _parse_delay(delay, kind: str):
    if delay is None or (isinstance(delay, str) and delay.strip().lower() == "auto"):
        return None
    try:
        d = float(delay)
    except (TypeError, ValueError):
        raise SysidError(f"--delay {delay!r}: give seconds (e.g. 0.12) or auto") from None
    if not (math.isfinite(d) and d >= 0):
        raise SysidError(f"--delay {delay!r}: the delay must be >= 0 s")
    if kind == "arx":
        raise SysidError("--delay does not apply to ARX: its delay is nk samples in arx:NA,NB,NK")
    return d


def _settle_samples(b, a, ts, n_max: int) -> int:
    """Samples to show of a step response: delay + 6x the slowest time constant (bounded)."""
    poles = np.roots(a) if len(a) > 1 else np.array([0.0])
    r = float(np.max(np.abs(poles))) if len(poles) else 0.0
    nz = int(np.argmax(np.abs(b) > 0)) if np.any(b) else 0
    if r >= 1.0:
        return min(n_max, 2000)
    tc = -1.0 / math.log(r) if r > 0 else 1.0
    return int(min(max(nz + 6 * tc, 20), n_max, 20000))


def identify(path, input: str, output: str, model: str | None = None, *, time: str | None = None,
             ts: float | None = None, delay="auto", max_delay: float | None = None, estimate: str | None = None,
             validate: str | None = None, detrend_method: str = "none", order: str | None = None,
             init: str = "estimate", operating_point=None, dropna: bool = False, lags: int = DEFAULT_LAGS,
             dbc=None, fmt: str | None = None, max_nfev: int | None = None) -> Result:
    """Read, check, fit and validate one model; see the module docstring and docs/sysid.md.

    Parameters
    ----------
    path : file (CSV, Parquet, or a .log/.asc/.blf CAN log)
    input, output : column names (``Message.Signal`` for CAN logs)
    model : ``fopdt``, ``sopdt``, ``arx:NA,NB,NK``, ``tf:NP,NZ``; may be None with ``order``
        (the best-AIC candidate is then fitted)
    time, ts : time column (s) and/or sampling period (s)
    delay : ``auto`` (estimated) or seconds (fixed); not for ARX
    estimate, validate : ``A:B`` sample ranges after resampling (default: whole record;
        validation defaults to the estimation range, with a warning)
    init : ``zero`` or ``estimate`` initial conditions for simulation (see ``simulate``)

    Raises
    ------
    SysidError
        Bad input or an untrustworthy fit (message names the problem).
    """
    if init not in ("zero", "estimate"):
        raise SysidError(f"--init {init!r}: choose zero or estimate")
    if ts is not None and not (math.isfinite(ts) and ts > 0):
        raise SysidError(f"--ts {ts!r}: the sampling period must be > 0 s")
    if model is None and order is None:
        raise SysidError("give --model (fopdt, sopdt, arx:NA,NB,NK, tf:NP,NZ) or --order-search arx:...")
    specs = parse_order_search(order) if order else None
    spec = parse_model(model) if model else None
    op = parse_operating_point(operating_point)
    theta_fixed = _parse_delay(delay, spec.kind if spec else "arx")
    if max_delay is not None and not (math.isfinite(max_delay) and max_delay > 0):
        raise SysidError(f"--max-delay {max_delay!r}: give a positive number of seconds")
    rec = load(path, input, output, time, ts, dropna, dbc, fmt)
    n = len(rec.u)
    warnings = list(rec.warnings)
    est = parse_range(estimate, n, "--estimate", rec.ts)
    val = parse_range(validate, n, "--validate", rec.ts) if validate is not None else est
    if validate is None:
        warnings.append("no --validate range: the fit is computed on the estimation data (not an independent check)")
    elif val[0] < est[1] and est[0] < val[1]:
        warnings.append(f"the validation range {val[0]}:{val[1]} overlaps the estimation range {est[0]}:{est[1]}: "
                        "the fit % is not an independent check")
    if spec is not None:
        p_need = spec.n_params
    else:
        assert specs is not None   # no --model: --order-search was given (checked above)
        p_need = max(s.n_params for s in specs)
    warnings += _check_record(rec, Path(path), input, output, est, val, p_need,
                              spec.label if spec else "the order search", detrend_method,
                              spec is not None and spec.kind != "arx")
    u, y, trend = detrend(rec.u, rec.y, rec.ts, detrend_method, est)
    search = None
    if specs:
        search = order_search(specs, u, y, est, val, init)
        if spec is None:
            b = search["best"]
            spec = ModelSpec("arx", na=b["na"], nb=b["nb"], nk=b["nk"])
    assert spec is not None        # --model, or the best of the order search
    if spec.kind == "arx":
        if theta_fixed is not None:
            raise SysidError("--delay does not apply to ARX: its delay is nk samples in arx:NA,NB,NK")
        fit = fit_arx(spec, u, y, est)
    elif spec.kind == "tf":
        fit = fit_tf(spec, u, y, rec.ts, est, init, theta_fixed, max_delay, max_nfev)
    else:
        fit = fit_process(spec, u, y, rec.ts, est, init, theta_fixed, max_delay, max_nfev)
    warnings += fit.warnings
    yhat, fitp, e_val, tests, more = _validate(fit, u, y, val, init, lags)
    warnings += more
    yhat_e = simulate(fit.b, fit.a, u, est[0], est[1], init, y, fit.offset)
    fit_e = fit_percent(y[est[0]:est[1]], yhat_e) if np.all(np.isfinite(yhat_e)) else None
    n_e = len(fit.est_errors)
    v_e = float(fit.est_errors @ fit.est_errors) / max(n_e, 1)
    n_par = spec.n_params - (1 if (spec.kind != "arx" and theta_fixed is not None) else 0)
    doc = {
        "model": spec.kind, "order": spec.label, "structure": MODEL_STRUCTURE[spec.kind],
        "params": fit.params, "stderr": fit.stderr, "fit_percent": fitp, "fit_percent_estimate": fit_e,
        "ts": rec.ts, "resampling": rec.resampling, "detrend": detrend_method, "trend": trend, "init": init,
        "output_offset": fit.offset,
        "n_samples": n, "estimate_range": list(est), "validate_range": list(val),
        "n_estimate": est[1] - est[0], "n_validate": val[1] - val[0], "residual_tests": tests,
        "operating_point": op, "input": input, "output": output, "units": rec.units,
        "file": str(path), "format": tables.detect_format(Path(path), fmt),
        "loss": {"mse_estimate": v_e, "aic": n_e * math.log(v_e) + 2 * n_par if v_e > 0 else None,
                 "n": n_e, "n_params": n_par, "residual": tests["residual"],
                 "definition": "AIC = N ln(V) + 2p, V = mean squared residual on the estimation range"},
        "discrete": {"b": fit.b.tolist(), "a": fit.a.tolist(),
                     "form": "B(q)/A(q) in q^-1 at ts, zero-order hold, delay zeros in b"},
        "estimation": fit.method, "warnings": warnings, "rigloop_version": __version__,
    }
    doc.update(fit.extra)
    if search is not None:
        doc["order_search"] = search
    nstep = _settle_samples(fit.b, fit.a, rec.ts, max(n, 200))
    t_val = rec.t0 + rec.ts * np.arange(val[0], val[1])
    return Result(_clean(doc), t_val, y[val[0]:val[1]], yhat, e_val, rec.ts * np.arange(nstep),
                  step_response(fit.b, fit.a, nstep))


def _check_record(rec: Record, path: Path, input: str, output: str, est: tuple, val: tuple, p_need: int,
                  label: str, detrend_method: str, process: bool) -> list:
    """Refuse data a fit cannot be trusted on; return warnings about data that merely look suspicious.

    Raises
    ------
    SysidError
        Constant input (no excitation) or output on the estimation range; too few
        samples for the model (``max(20, 10 * parameters)``) or for the validation.
    """
    ue, ye = rec.u[est[0]:est[1]], rec.y[est[0]:est[1]]
    if float(np.ptp(ue)) <= 1e-9 * max(float(np.max(np.abs(ue))), 1e-300):
        raise SysidError(f"{path}: input {input!r} is constant ({ue[0]:g}) over the estimation range "
                         f"{est[0]}:{est[1]}: no excitation; choose a range with the step/PRBS/chirp excitation")
    if float(np.ptp(ye)) <= 1e-9 * max(float(np.max(np.abs(ye))), 1e-300):
        raise SysidError(f"{path}: output {output!r} is constant ({ye[0]:g}) over the estimation range "
                         f"{est[0]}:{est[1]}: nothing to identify; check the column and range")
    need = max(MIN_SAMPLES, 10 * p_need)
    if est[1] - est[0] < need:
        raise SysidError(f"{path}: the estimation range {est[0]}:{est[1]} has {est[1] - est[0]} samples; "
                         f"{label} with {p_need} parameters needs at least {need}: give a longer --estimate range "
                         "or a lower order")
    if val[1] - val[0] < MIN_SAMPLES:
        raise SysidError(f"{path}: the validation range {val[0]}:{val[1]} has {val[1] - val[0]} samples; the fit and "
                         f"the residual tests need at least {MIN_SAMPLES}")
    warnings = []
    if detrend_method == "none" and not process and abs(float(np.mean(ye))) > 3.0 * float(np.std(ye)):
        warnings.append(f"--detrend none: the output's mean ({np.mean(ye):.4g}) is large against its variation "
                        f"(std {np.std(ye):.4g}) and ARX has no offset term; consider --detrend mean")
    return warnings


def _validate(fit: Fit, u, y, val: tuple, init: str, lags: int) -> tuple:
    """Simulate on the validation range: (yhat, fit %, residuals, residual tests, warnings).

    Residuals are the simulation errors for the output-error models and the one-step
    prediction errors for ARX (its noise model is 1/A).
    """
    warnings = []
    yv = y[val[0]:val[1]]
    yhat = simulate(fit.b, fit.a, u, val[0], val[1], init, y, fit.offset)
    kind = "one-step prediction error" if fit.residual == "prediction" else "simulation error"
    if not np.all(np.isfinite(yhat)) or float(np.max(np.abs(yhat))) > 1e100:
        warnings.append("the simulated output diverges on the validation range: no fit %")
        fitp = None
    else:
        fitp = fit_percent(yv, yhat)
        if fitp < 50.0:
            warnings.append(f"validation fit {fitp:.1f} % is poor: the model explains little of the output")
    if fit.residual == "prediction":
        e_val = arx_prediction_errors(fit, u, y, val[0], val[1])
        u_res = u[val[1] - len(e_val):val[1]]
    else:
        e_val = yv - yhat
        u_res = u[val[0]:val[1]]
    if len(e_val) < MIN_SAMPLES or not np.all(np.isfinite(e_val)):
        tests: dict[str, Any] = {"pass": None, "note": f"no residual tests: {len(e_val)} usable residuals on the validation range"}
        warnings.append(tests["note"])
    else:
        tests = residual_tests(e_val, u_res, lags)
    tests["residual"] = kind
    return yhat, fitp, e_val, tests, warnings


def _clean(x):
    """JSON-safe copy: numpy scalars to Python, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


# ------------------------------------------------------------------------ output

def plot(res: Result, out: Path) -> None:
    """PNG: measured vs simulated (validation), residuals, ACF and CCF with 99 % bands, step response."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    d = res.doc
    fig = Figure(figsize=(12, 10), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots(3, 2)
    fp = d["fit_percent"]
    ax[0, 0].plot(res.t_val, res.y_val, lw=0.8, label="measured")
    ax[0, 0].plot(res.t_val, res.yhat_val, lw=0.8, label=f"simulated (fit {fp:.1f} %)" if fp is not None else "simulated")
    ax[0, 0].set(title=f"validation {d['validate_range'][0]}:{d['validate_range'][1]}, init {d['init']}",
                 xlabel="t [s]", ylabel=d["output"])
    ax[0, 0].legend(loc="best", fontsize=8)
    ax[0, 1].plot(np.arange(len(res.resid_val)), res.resid_val, lw=0.6)
    ax[0, 1].set(title=f"residuals ({d['residual_tests']['residual']})", xlabel="validation sample")
    rt = d["residual_tests"]
    band = rt.get("band", 0.0)
    w = rt.get("whiteness", {})
    if "values" in w:
        lg = np.arange(1, len(w["values"]) + 1)
        ax[1, 0].stem(lg, w["values"], basefmt=" ")
        ax[1, 0].axhspan(-band, band, color="0.85")
        ax[1, 0].set(title=f"residual ACF ({'pass' if w['pass'] else 'FAIL'}, p = {w['p_value']:.3g})",
                     xlabel="lag [samples]")
    ind = rt.get("independence", {})
    if "values" in ind:
        vals = ind["negative_lags"]["values"] + ind["values"]
        m = len(ind["values"]) - 1
        ax[1, 1].stem(np.arange(-len(ind["negative_lags"]["values"]), m + 1), vals, basefmt=" ")
        ax[1, 1].axhspan(-band, band, color="0.85")
        ax[1, 1].set(title=f"input-residual CCF ({'pass' if ind['pass'] else 'FAIL'}, p = {ind['p_value']:.3g})",
                     xlabel="lag [samples] (> 0: past inputs)")
    ax[2, 0].plot(res.step_t, res.step_y)
    ax[2, 0].set(title="unit step response of the model", xlabel="t [s]", ylabel=f"{d['output']} per unit input")
    ax[2, 0].grid(True, alpha=0.3)
    ax[2, 1].axis("off")
    ax[2, 1].text(0.0, 1.0, "\n".join(_summary_lines(d)[:24]), va="top", family="monospace", fontsize=8)
    fig.savefig(out, dpi=90)


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return f"{v:.6g}"


def _summary_lines(d: dict) -> list:
    rs = d["resampling"]
    lines = [f"model {d['order']}: {d['structure']}",
             f"data: {d['n_samples']} samples, ts = {d['ts']:.6g} s, resampling: {rs['method']}",
             f"detrend: {d['detrend']}, init: {d['init']}"]
    for k, v in d["params"].items():
        lines.append(f"  {k:6s} = {_fmt(v)}  +- {_fmt(d['stderr'].get(k))}")
    if d["model"] == "arx":
        lines.append(f"  A = {_fmt(d['A'])}")
        lines.append(f"  B = {_fmt(d['B'])}")
    fp = d["fit_percent"]
    lines.append(f"fit (validation {d['validate_range'][0]}:{d['validate_range'][1]}): "
                 + (f"{fp:.2f} %" if fp is not None else "none (diverges)")
                 + (f"   estimation: {d['fit_percent_estimate']:.2f} %" if d["fit_percent_estimate"] is not None else ""))
    rt = d["residual_tests"]
    if "band" not in rt:
        return lines + [f"residual tests: {rt.get('note', 'none')}"]
    lines.append(f"residual tests ({rt['residual']}, N = {rt['n']}, {rt['lags']} lags, 99 %, band +-{rt['band']:.3g}):")
    for key, label in (("whiteness", "whiteness (ACF)"), ("independence", "input-residual (CCF)")):
        t = rt[key]
        if "p_value" in t:
            lines.append(f"  {label:22s} {'pass' if t['pass'] else 'FAIL'}  p = {t['p_value']:.3g}, worst lag "
                         f"{t['worst_lag']}: {t['worst_value']:+.3f}, {t['n_outside_band']} outside the band")
        else:
            lines.append(f"  {label:22s} {t.get('note', '')}")
    return lines


def print_human(d: dict, out=None) -> None:
    out = out or sys.stdout
    print(f"rigloop sysid: {d['file']}  ({d['input']} -> {d['output']})", file=out)
    for ln in _summary_lines(d):
        print("  " + ln, file=out)
    if "order_search" in d:
        s = d["order_search"]
        print(f"  order search ({len(s['candidates'])} candidates, ranked by AIC; best by MDL "
              f"[{s['best_mdl']['na']} {s['best_mdl']['nb']} {s['best_mdl']['nk']}]):", file=out)
        print("    na nb nk      fit %          AIC", file=out)
        for c in s["candidates"][:10]:
            fp = f"{c['fit_percent']:9.2f}" if c["fit_percent"] is not None else "        -"
            print(f"    {c['na']:2d} {c['nb']:2d} {c['nk']:2d}  {fp}  {c['aic']:11.2f}", file=out)
    for w in d["warnings"]:
        print(f"  warning: {w}", file=out)


# --------------------------------------------------------------------------- CLI
