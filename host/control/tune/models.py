"""The process models ``rigloop tune`` reads: FOPDT/SOPDT files written by ``rigloop
sysid --out``, checked (gain sign, lags, dead time, operating point) and gathered into
one schedule's points (one scheduling variable, distinct operating points, at most the
firmware's table size).  Units: K in N/(m/s), time constants and dead time in s,
operating points in m (depth) or N (WOB).
"""
from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

from rigloop.control.tune.errors import TuneError

VARIABLES = {"depth": "m", "wob": "N"}       # scheduling variable -> unit of its breakpoints
MAX_POINTS = 16                             # firmware/lib/gainsched.py MAX_POINTS


@dataclass
class Model:
    """A process model read from a ``rigloop sysid`` file.

    Attributes
    ----------
    file : str
        Where it came from (for messages).
    kind : str
        ``"fopdt"`` or ``"sopdt"``.
    K : float
        Static gain, output unit per input unit (N per m/s).
    tau1, tau2 : float
        Time constants in s (``tau2`` is 0 for FOPDT; ``tau1 >= tau2``).
    theta : float
        Dead time in s.
    ts : float or None
        Sample period of the identification data, s.
    variable : str
        Scheduling variable, ``"depth"`` or ``"wob"``.
    at : float
        Operating point in m (depth) or N (WOB set point).
    raw : dict
        The file's contents (kept in the schedule's ``source``).
    """
    file: str
    kind: str
    K: float
    tau1: float
    tau2: float
    theta: float
    ts: float | None
    variable: str
    at: float
    raw: dict = field(default_factory=dict, repr=False)

    def params(self) -> dict:
        if self.kind == "fopdt":
            return {"K": self.K, "tau": self.tau1, "theta": self.theta}
        return {"K": self.K, "tau1": self.tau1, "tau2": self.tau2, "theta": self.theta}


_PARAMS = {"fopdt": ("K", "tau", "theta"), "sopdt": ("K", "tau1", "tau2", "theta")}


def _number(v, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TuneError(f"{where} must be a finite number, got {v!r}")
    return float(v)


def parse_at(text: str, flag: str = "--at") -> tuple[str, float]:
    """``"depth=0.05"`` -> ``("depth", 0.05)``; raises TuneError (naming ``flag``)
    for anything else."""
    key, sep, val = text.partition("=")
    key = key.strip()
    if not sep or key not in VARIABLES:
        raise TuneError(f"{flag} {text!r}: expected depth=METRES or wob=NEWTONS")
    try:
        x = float(val)
    except ValueError:
        raise TuneError(f"{flag} {text!r}: {val!r} is not a number") from None
    if not math.isfinite(x):
        raise TuneError(f"{flag} {text!r}: not a finite number")
    return key, x


def load_model(path: Path, at: tuple[str, float] | None = None) -> Model:
    """Read and check one model file.

    Parameters
    ----------
    path : Path
        JSON written by ``rigloop sysid --out``.
    at : (str, float), optional
        Operating point overriding the file's ``operating_point``.

    Raises
    ------
    TuneError
        Naming the file and the key at fault: unreadable or non-JSON file, missing
        keys, a model type tune cannot use, K <= 0 (K < 0: wrong loop sign),
        tau <= 0, theta < 0, no or an ambiguous operating point.
    """
    name = str(path)
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as e:
        raise TuneError(f"{name}: cannot read the model file: {e.strerror or e}") from e
    except (ValueError, UnicodeDecodeError) as e:
        raise TuneError(f"{name}: not a JSON model file ({e}); write one with rigloop sysid --out") from e
    if not isinstance(doc, dict):
        raise TuneError(f"{name}: a model file holds a JSON object, got {type(doc).__name__}")
    kind = doc.get("model")
    if kind is None:
        raise TuneError(f"{name}: key 'model' missing (expected \"fopdt\" or \"sopdt\" from rigloop sysid)")
    if not isinstance(kind, str):
        raise TuneError(f"{name}: 'model' must be a string, got {kind!r}")
    kind = kind.lower()
    if kind.startswith(("arx", "tf")):
        raise TuneError(f"{name}: model {doc['model']!r}: rigloop tune needs a process model with dead "
                        "time; fit one with rigloop sysid --model fopdt (or sopdt)")
    if kind not in _PARAMS:
        raise TuneError(f"{name}: unknown model type {doc['model']!r} in key 'model'; expected fopdt or sopdt")
    par = doc.get("params")
    if not isinstance(par, dict):
        raise TuneError(f"{name}: key 'params' missing or not an object ({', '.join(_PARAMS[kind])})")
    vals = {}
    for k in _PARAMS[kind]:
        if k not in par:
            raise TuneError(f"{name}: key 'params.{k}' missing for a {kind} model")
        vals[k] = _number(par[k], f"{name}: params.{k}")
    K = vals["K"]
    if K < 0:
        raise TuneError(f"{name}: params.K = {K:g} < 0: the loop sign is wrong. A positive velocity command "
                        "lowers the block and must raise WOB; check the sign of the input/output columns "
                        "given to rigloop sysid (or the drawworks direction)")
    if K == 0:
        raise TuneError(f"{name}: params.K = 0: the input does not move the output; re-identify with excitation")
    taus = [k for k in _PARAMS[kind] if k.startswith("tau")]
    for k in taus:
        if vals[k] <= 0:
            raise TuneError(f"{name}: params.{k} = {vals[k]:g} must be > 0 s")
    if vals["theta"] < 0:
        raise TuneError(f"{name}: params.theta = {vals['theta']:g} must be >= 0 s (a dead time cannot be negative)")
    if kind == "fopdt":
        t1, t2 = vals["tau"], 0.0
    else:
        t1, t2 = vals["tau1"], vals["tau2"]
        if t2 > t1:
            # the labels only: (tau1 s + 1)(tau2 s + 1) is symmetric
            print(f"rigloop tune: warning: {name}: tau2 > tau1; swapped so tau1 is the dominant lag", file=sys.stderr)
            t1, t2 = t2, t1
    ts = doc.get("ts")
    if ts is not None:
        ts = _number(ts, f"{name}: ts")
        if ts <= 0:
            raise TuneError(f"{name}: ts = {ts:g} must be > 0 s")
    if at is None:
        op = doc.get("operating_point")
        if not isinstance(op, dict):
            raise TuneError(f"{name}: key 'operating_point' missing; give it with --at depth=M or --at wob=N "
                            "(once per model file, in order)")
        keys = [k for k in VARIABLES if k in op]
        if not keys:
            raise TuneError(f"{name}: operating_point has neither 'depth' nor 'wob' (keys: {', '.join(op) or 'none'}); "
                            "give it with --at")
        if len(keys) > 1:
            raise TuneError(f"{name}: operating_point has both 'depth' and 'wob': pick the scheduling "
                            "variable with --at")
        at = (keys[0], _number(op[keys[0]], f"{name}: operating_point.{keys[0]}"))
    var, x = at
    if x < 0:
        raise TuneError(f"{name}: operating point {var} = {x:g} must be >= 0 ({VARIABLES[var]}; the firmware's "
                        "breakpoints are unsigned)")
    return Model(name, kind, K, t1, t2, vals["theta"], ts, var, x, doc)


def load_models(paths: list[Path], ats: list[str] | None = None, dt: float = 0.01) -> list[Model]:
    """Load all model files, check they form one schedule, sort by operating point.

    Raises
    ------
    TuneError
        On any bad file, a count of ``--at`` that does not match the files, mixed
        scheduling variables, duplicate operating points or more than 16 points.
    """
    if not paths:
        raise TuneError("no model files given")
    if ats and len(ats) != len(paths):
        raise TuneError(f"--at given {len(ats)} times for {len(paths)} model files: give it once per file, in order")
    over = [parse_at(a) for a in ats] if ats else [None] * len(paths)
    models = [load_model(p, a) for p, a in zip(paths, over)]
    var = {m.variable for m in models}
    if len(var) > 1:
        desc = ", ".join(f"{m.file}: {m.variable}" for m in models)
        raise TuneError(f"mixed operating-point keys ({desc}): a schedule has one variable, depth or wob")
    models.sort(key=lambda m: m.at)
    for a, b in zip(models, models[1:]):
        if a.at == b.at:
            raise TuneError(f"{a.file} and {b.file}: duplicate operating point {a.variable} = {a.at:g}; "
                            "one model per point (or fix operating_point / --at)")
    if len(models) > MAX_POINTS:
        raise TuneError(f"{len(models)} operating points: the firmware schedule holds at most {MAX_POINTS}")
    for m in models:
        if m.ts is not None and abs(m.ts - dt) > 1e-9 * max(dt, m.ts):
            print(f"rigloop tune: warning: {m.file}: ts = {m.ts:g} s differs from --dt {dt:g} s; the continuous "
                  "model is used, checked at --dt (the firmware's control period)", file=sys.stderr)
    return models
