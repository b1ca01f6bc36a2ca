"""The models ``rigloop sysid`` fits and what is done with them: the ``--model`` specs,
the exact zero-order-hold discretisation of the continuous models with a fractional
dead time, the simulation of a discrete ``B(q)/A(q)`` over a record (with the initial
conditions at rest or estimated), the fit % and step responses.

Discrete models are polynomials in q^-1 at the record's period ``ts`` (s): ``a`` monic,
``b[j]`` multiplying u(k-j), the dead time as leading zeros of ``b``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from rigloop.control.sysid.errors import SysidError

MAX_TF_POLES = 6
MODEL_STRUCTURE = {
    "fopdt": "K*exp(-theta*s)/(tau*s + 1)",
    "sopdt": "K*exp(-theta*s)/((tau1*s + 1)*(tau2*s + 1))",
    "tf": "exp(-theta*s)*num(s)/den(s), den monic, descending powers of s",
    "arx": "A(q) y(k) = B(q) u(k) + e(k), A = 1 + a1 q^-1 + ..., B = q^-nk (b1 + b2 q^-1 + ...)",
}


@dataclass
class ModelSpec:
    """Parsed ``--model``: kind in MODELS and its orders."""
    kind: str
    na: int = 0
    nb: int = 0
    nk: int = 0
    npoles: int = 0
    nzeros: int = 0

    @property
    def n_params(self) -> int:
        return {"fopdt": 3, "sopdt": 4, "arx": self.na + self.nb,
                "tf": self.npoles + self.nzeros + 2}[self.kind]

    @property
    def label(self) -> str:
        if self.kind == "arx":
            return f"arx:{self.na},{self.nb},{self.nk}"
        if self.kind == "tf":
            return f"tf:{self.npoles},{self.nzeros}"
        return self.kind


def parse_model(text: str) -> ModelSpec:
    """``fopdt``, ``sopdt``, ``arx:NA,NB,NK`` or ``tf:NP,NZ``."""
    t = text.strip().lower()
    if t in ("fopdt", "sopdt"):
        return ModelSpec(t)
    m = re.fullmatch(r"arx:(\d+),(\d+),(\d+)", t)
    if m:
        na, nb, nk = map(int, m.groups())
        if nb < 1:
            raise SysidError(f"--model {text!r}: nb must be >= 1 (nb = 0 leaves no input term)")
        return ModelSpec("arx", na=na, nb=nb, nk=nk)
    m = re.fullmatch(r"tf:(\d+),(\d+)", t)
    if m:
        npl, nz = map(int, m.groups())
        if not 1 <= npl <= MAX_TF_POLES:
            raise SysidError(f"--model {text!r}: give 1 <= NP <= {MAX_TF_POLES} poles")
        if nz >= npl:
            raise SysidError(f"--model {text!r}: give NZ < NP (strictly proper: the plant has no direct feedthrough)")
        return ModelSpec("tf", npoles=npl, nzeros=nz)
    raise SysidError(f"--model {text!r}: choose fopdt, sopdt, arx:NA,NB,NK (e.g. arx:2,2,3) or tf:NP,NZ (e.g. tf:2,0)")


# --------------------------------------------------------------------- simulation

def _history(u: np.ndarray, start: int, n_hist: int, init: str) -> tuple:
    """The ``n_hist`` inputs before ``start`` and how many of them precede the record.

    ``zero``: all zero.  ``estimate``: the recorded inputs; those before the record
    starts are returned as zeros and counted in ``missing`` (``simulate`` estimates
    their common level).
    """
    if n_hist <= 0:
        return np.zeros(0), 0
    if init == "zero":
        return np.zeros(n_hist), 0
    lo = start - n_hist
    missing = max(0, -lo)
    return np.concatenate([np.zeros(missing), u[max(lo, 0):start]]), missing


def forced_response(b: np.ndarray, a: np.ndarray, u: np.ndarray, start: int, stop: int, init: str) -> tuple:
    """Output of ``B(q)/A(q)`` over ``u[start:stop]`` with zero output memory at ``start``.

    ``b``/``a`` are polynomials in q^-1 (``a[0] = 1``, ``b[j]`` multiplies u(k-j)).
    The input memory (``len(b) - 1`` samples before ``start``) is zero for
    ``init='zero'`` and the recorded input for ``init='estimate'``.

    Returns
    -------
    (y_forced, pre): ``pre`` is the response to a unit input over the memory samples
    that precede the record (None if there are none), so a constant pre-record input
    level c adds ``c * pre``.
    """
    from scipy.signal import lfilter
    nh = len(b) - 1
    n = stop - start
    hist, missing = _history(u, start, nh, init)
    v = _fir(np.concatenate([hist, u[start:stop]]), b, nh, n)
    pre = None
    if missing:
        ind = np.zeros(nh + n)
        ind[:missing] = 1.0
        pre = lfilter([1.0], a, _fir(ind, b, nh, n))
    return lfilter([1.0], a, v), pre


def _fir(x: np.ndarray, b: np.ndarray, off: int, n: int) -> np.ndarray:
    """v[k] = sum_j b[j] x[off + k - j], k < n; the leading zeros of b (the dead time) become a shift."""
    nz = np.flatnonzero(b)
    if len(nz) == 0:
        return np.zeros(n)
    lead = int(nz[0])
    return np.convolve(x, b[lead:])[off - lead:off - lead + n]


def free_basis(a: np.ndarray, n: int) -> np.ndarray:
    """Basis (n, len(a)-1) of the free responses of ``1/A(q)``: every initial state's response lies in its span."""
    from scipy.signal import lfilter
    na = len(a) - 1
    f = np.zeros((n, na))
    for j in range(min(na, n)):
        e = np.zeros(n)
        e[j] = 1.0
        f[:, j] = lfilter([1.0], a, e)
    return f


def init_basis(b: np.ndarray, a: np.ndarray, u: np.ndarray, start: int, stop: int) -> tuple:
    """``(y_forced, F)`` for ``init='estimate'``: the output is y_forced + F c for some c.

    F's columns are the free responses of 1/A(q) (the initial state) and, when the
    model's input memory reaches before the record, the response to a constant
    pre-record input (its level is unknown, so it is estimated with the state).
    """
    yf, pre = forced_response(b, a, u, start, stop, "estimate")
    f = free_basis(a, stop - start)
    if pre is not None:
        f = np.column_stack([f, pre])
    return yf, f


def simulate(b: np.ndarray, a: np.ndarray, u: np.ndarray, start: int, stop: int, init: str,
             y: np.ndarray | None = None, offset: float = 0.0) -> np.ndarray:
    """Simulated output (shape (stop-start,)) of ``B(q)/A(q)`` over ``u[start:stop]``, plus ``offset``.

    ``init='zero'``: the model at rest (zero state, zero past inputs).
    ``init='estimate'``: past inputs from the record, and the initial state plus the
    (constant) input level before the record fitted by linear least squares to
    ``y[start:stop]`` (the output is linear in them).
    """
    if init == "zero":
        return forced_response(b, a, u, start, stop, "zero")[0] + offset
    yf, f = init_basis(b, a, u, start, stop)
    yf = yf + offset
    if f.shape[1]:
        assert y is not None, "init='estimate' fits the initial conditions to y"
        c, *_ = np.linalg.lstsq(f, y[start:stop] - yf, rcond=None)
        yf = yf + f @ c
    return yf


def simulate_fit(b: np.ndarray, a: np.ndarray, u: np.ndarray, y: np.ndarray, start: int, stop: int,
                 init: str) -> tuple:
    """``simulate`` with a constant output offset fitted too (estimation of the output-error models).

    Returns
    -------
    (yhat, offset): the offset (output units) is the least-squares constant, estimated
    jointly with the initial conditions of ``init='estimate'``.
    """
    if init == "zero":
        yf, f = forced_response(b, a, u, start, stop, "zero")[0], np.zeros((stop - start, 0))
    else:
        yf, f = init_basis(b, a, u, start, stop)
    f = np.column_stack([np.ones(stop - start), f])
    c, *_ = np.linalg.lstsq(f, y[start:stop] - yf, rcond=None)
    return yf + f @ c, float(c[0])


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """MATLAB's fit, 100*(1 - ||y - yhat|| / ||y - mean(y)||), in %; 100 is perfect, can be negative."""
    y = np.asarray(y, float)
    den = float(np.linalg.norm(y - y.mean()))
    if den == 0.0:
        raise SysidError("the output is constant on the validation range: the fit % is undefined; choose a range "
                         "where the output moves")
    return float(100.0 * (1.0 - np.linalg.norm(y - np.asarray(yhat, float)) / den))


# ------------------------------------------------- continuous models, discretised

def _split_delay(theta: float, ts: float) -> tuple:
    r = theta / ts
    m = int(math.floor(r + 1e-9))
    f = r - m
    if f < 1e-9:
        f = 0.0
    return m, f


def _zoh(a_c: np.ndarray, b_c: np.ndarray, h: float) -> tuple:
    """(exp(A h), int_0^h exp(A s) ds B) from one augmented matrix exponential."""
    from scipy.linalg import expm
    n = a_c.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = a_c * h
    m[:n, n:] = b_c * h
    e = expm(m)
    return e[:n, :n], e[:n, n:]


def c2d_delay(a_c: np.ndarray, b_c: np.ndarray, c_c: np.ndarray, ts: float, theta: float, zoh=None) -> tuple:
    """Exact zero-order-hold discretisation of ``e^(-theta s) C (sI - A)^-1 B`` with a fractional delay.

    With theta = (m + f) ts (integer m, 0 <= f < 1) the delayed ZOH input is u(k-m-1)
    for the first f*ts of each period and u(k-m) for the rest, so
    x(k+1) = Phi x(k) + G1 u(k-m-1) + G0 u(k-m), G0 = int_0^{(1-f)ts} e^{As} ds B,
    G1 = e^{A(1-f)ts} int_0^{f ts} e^{As} ds B, y(k) = C x(k) (Astrom & Wittenmark).
    Exact at the sampling instants for inputs held over each period; continuous in theta.
    ``zoh(h) -> (Phi(h), Psi(h))`` may supply a closed form (default: matrix exponential).

    Returns
    -------
    (b, a): polynomials in q^-1, ``a`` monic of degree n, ``b`` of length m + n + 2.
    """
    n = a_c.shape[0]
    zoh = zoh or (lambda h: _zoh(a_c, b_c, h))
    m, f = _split_delay(theta, ts)
    phi, g = zoh(ts)
    if f == 0.0:
        g0, g1 = g, np.zeros_like(g)
    else:
        phi_a, g0 = zoh((1.0 - f) * ts)
        _, g_b = zoh(f * ts)
        g1 = phi_a @ g_b
    a = np.real(np.poly(phi))
    b = np.zeros(m + n + 2)
    b[m:m + n + 1] += _numerator(phi, g0, c_c, a)
    b[m + 1:m + n + 2] += _numerator(phi, g1, c_c, a)
    return b, a


def _numerator(phi: np.ndarray, g: np.ndarray, c: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Numerator (q^-1, length n+1, leading 0) of C (zI - Phi)^-1 G from its Markov parameters:
    N = A(q) H(q) truncated, h_k = C Phi^(k-1) G (no cancellation of near-equal polynomials)."""
    n = phi.shape[0]
    h = np.zeros(n + 1)
    x = g[:, 0].copy()
    for k in range(1, n + 1):
        h[k] = float(c[0] @ x)
        x = phi @ x
    num = np.zeros(n + 1)
    for k in range(1, n + 1):
        num[k] = sum(a[i] * h[k - i] for i in range(k))
    return num


def fopdt_ss(k: float, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.array([[-1.0 / tau]]), np.array([[k / tau]]), np.array([[1.0]])


def sopdt_ss(k: float, tau1: float, tau2: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # two first-order lags in cascade: valid for tau1 == tau2 too (no partial fractions)
    return (np.array([[-1.0 / tau1, 0.0], [1.0 / tau2, -1.0 / tau2]]), np.array([[k / tau1], [0.0]]),
            np.array([[0.0, 1.0]]))


def fopdt_zoh(k: float, tau: float):
    """Closed-form (Phi(h), Psi(h)) of ``fopdt_ss`` (no matrix exponential in the inner loop)."""
    def zoh(h: float) -> tuple:
        e = math.exp(-h / tau)
        return np.array([[e]]), np.array([[-k * math.expm1(-h / tau)]])
    return zoh


def sopdt_zoh(k: float, tau1: float, tau2: float):
    """Closed-form (Phi(h), Psi(h)) of ``sopdt_ss``, stable for tau1 -> tau2.

    The second lag's response to the first state is
    tau1/(tau1 - tau2) (e^(-h/tau1) - e^(-h/tau2)) = (h/tau2) e^(-h/tau2) expm1(d)/d,
    d = h (tau1 - tau2)/(tau1 tau2), written so that equal lags do not divide by zero.
    """
    def zoh(h: float) -> tuple:
        e1, e2 = math.exp(-h / tau1), math.exp(-h / tau2)
        d = h * (tau1 - tau2) / (tau1 * tau2)
        g = (h / tau2) * e2 * (math.expm1(d) / d if d != 0.0 else 1.0)
        return (np.array([[e1, 0.0], [g, e2]]),
                np.array([[-k * math.expm1(-h / tau1)], [k * (-math.expm1(-h / tau2) - g)]]))
    return zoh


def process_c2d(kind: str, k: float, lags: tuple, ts: float, theta: float) -> tuple:
    """ZOH (b, a) in q^-1 of an FOPDT (lags = (tau,)) or SOPDT (lags = (tau1, tau2)), delay theta s."""
    if kind == "fopdt":
        return c2d_delay(*fopdt_ss(k, *lags), ts, theta, fopdt_zoh(k, *lags))
    return c2d_delay(*sopdt_ss(k, *lags), ts, theta, sopdt_zoh(k, *lags))


def tf_ss(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Controllable canonical form of a strictly proper num(s)/den(s) (den monic, descending powers)."""
    n = len(den) - 1
    a_c = np.zeros((n, n))
    a_c[0, :] = -np.asarray(den[1:], float)
    if n > 1:
        a_c[1:, :-1] = np.eye(n - 1)
    b_c = np.zeros((n, 1))
    b_c[0, 0] = 1.0
    c_c = np.zeros((1, n))
    c_c[0, n - len(num):] = num
    return a_c, b_c, c_c


def step_response(b: np.ndarray, a: np.ndarray, n: int) -> np.ndarray:
    """Unit-step response (n samples) of B(q)/A(q) from rest: exact at the sampling instants for a ZOH model."""
    from scipy.signal import lfilter
    return lfilter(b, a, np.ones(n))
