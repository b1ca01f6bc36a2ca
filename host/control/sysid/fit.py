"""The fits of ``rigloop sysid``: the process models (FOPDT, SOPDT) and continuous
transfer functions by simulation-error least squares with the delay estimated, ARX by
ordinary least squares (MATLAB's convention), and the ARX order search ranked by AIC.

Each fit returns a :class:`Fit` (parameters, standard errors, the ZOH discrete form at
the record's ``ts``); a fit that cannot be trusted raises :class:`SysidError`.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from rigloop.control.sysid.errors import SysidError
from rigloop.control.sysid.models import (
    ModelSpec, _history, c2d_delay, fit_percent, forced_response, free_basis, init_basis, process_c2d, simulate,
    simulate_fit, tf_ss,
)

TAU_LO_FRAC = 0.01         # time constants are bounded below by ts/100 ...
TAU_HI_FRAC = 10.0         # ... and above by 10x the estimation record's duration
MAX_DELAY_FRAC = 0.25      # default delay search bound: a quarter of the estimation record
MIN_SAMPLES = 20           # the least samples in any range, and >= 10 per parameter
MAX_ORDER_CANDIDATES = 2000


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
