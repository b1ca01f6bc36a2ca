"""Residual tests of a fitted model (MATLAB's ``resid``): whiteness of the residuals
(autocorrelation, Ljung-Box) and their independence of the input (cross-correlation,
Ljung 1999 sec. 16.6), each with the per-lag 99 % band and a portmanteau decision at 1 %.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

Z99 = 2.5758293035489004   # two-sided 99 % normal quantile: per-lag band +-Z99/sqrt(N)
ALPHA = 0.01               # level of the portmanteau pass/fail decisions (99 % confidence)
DEFAULT_LAGS = 25          # lags of the residual tests (MATLAB's resid default)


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
