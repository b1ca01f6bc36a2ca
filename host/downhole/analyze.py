"""``rigloop analyze``: the transmitter firmware's window indicators and the stick-slip
severity classes, offline, over a recorded time series.

Input: CSV (header row; columns by name), Parquet (columns by name) or NPY (a
structured array such as the HIL's ``downhole.npy``: columns by field name; or a 2-D
array: columns by index).  Columns are mapped to channels with ``--channel
NAME=COLUMN`` (names: bit_rpm, torque, wob, acc_x, acc_y, acc_z) and their units
with ``--unit NAME=UNIT``; time from ``--time COLUMN`` (``--time-unit``) or ``--rate``.

The channels are converted into the firmware's int16 counts (``tx_sensors`` scales of
the lab or field sub; bit_rpm -> gyro_z), resampled to its 2 kHz if needed, and run
through the firmware's own front end (``tx_pipeline.TxFrontEnd``: 5-point median,
300 Hz low-pass, decimation to 1 kHz, window features) window by window.  Per
analysis window: the stick-slip severity index SSI = (max - min) / (2 mean) of bit
rpm and its class (none / mild / moderate / severe), the stuck fraction, the
dominant oscillation frequency of bit rpm (host: zero-padded Hann FFT with parabolic
peak interpolation), whirl, lateral shock and bit-bounce indicators, and classifier
outputs with ``--model``.  Outputs that need a channel not given are null, with the
reason under ``missing``.  Definitions, thresholds and resolution: docs/analyze.md.

Exit codes: 0 ok; 1 with ``--fail-on CLASS``, a window reached that class; 2 bad
input (missing file or column, bad unit, unit mismatch, non-uniform time without
``--resample``, too short a record).
"""
from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rigloop.downhole.orient import InputError, load as read_columns

CHANNELS = ("bit_rpm", "torque", "wob", "acc_x", "acc_y", "acc_z")
# unit -> factor to the engineering unit the firmware's scales use (rpm, N*m, N, m/s2);
# "counts" = already the firmware's int16 counts of that channel.
G = 9.80665
UNITS = {
    "bit_rpm": {"rpm": 1.0, "rad/s": 60.0 / (2 * math.pi), "deg/s": 1.0 / 6.0, "rev/s": 60.0, "counts": None},
    "torque": {"N*m": 1.0, "kN*m": 1e3, "ft*lbf": 1.3558179483314004, "counts": None},
    "wob": {"N": 1.0, "kN": 1e3, "lbf": 4.4482216152605, "counts": None},
    "acc_x": {"m/s2": 1.0, "g": G, "counts": None},
}
UNITS["acc_y"] = UNITS["acc_z"] = UNITS["acc_x"]
BASE = {"bit_rpm": "rpm", "torque": "N*m", "wob": "N", "acc_x": "m/s2", "acc_y": "m/s2", "acc_z": "m/s2"}
# hints in column names (tokens split at non-alphanumerics), per channel: token -> unit
HINTS: dict[str, dict[str, str | None]] = {
    "bit_rpm": {"rpm": "rpm", "rad": "rad/s", "rads": "rad/s", "radps": "rad/s", "deg": "deg/s", "dps": "deg/s",
                "degs": "deg/s", "rps": "rev/s", "revs": "rev/s", "cps": "rev/s"},
    "torque": {"nm": "N*m", "knm": "kN*m", "kn": "kN*m", "ftlbf": "ft*lbf", "ftlb": "ft*lbf", "lbf": "ft*lbf"},
    "wob": {"n": "N", "kn": "kN", "lbf": "lbf", "lb": "lbf", "klbf": None},
    "acc_x": {"g": "g", "ms2": "m/s2", "mps2": "m/s2", "s2": "m/s2"},
}
HINTS["acc_y"] = HINTS["acc_z"] = HINTS["acc_x"]
COUNT_HINTS = {"counts", "count", "cnt", "raw", "adc"}
# what each output needs (a channel missing -> the output is null with this reason)
NEEDS = {
    "ssi": (("bit_rpm",), "needs bit_rpm (bit rotary speed)"),
    "stuck_fraction": (("bit_rpm",), "needs bit_rpm (bit rotary speed)"),
    "dominant_freq_hz": (("bit_rpm",), "needs bit_rpm (bit rotary speed)"),
    "fw_stickslip": (("bit_rpm", "wob"), "needs bit_rpm and wob (the firmware grades stick-slip on bottom only)"),
    "whirl": (("acc_x", "acc_y", "bit_rpm"), "needs acc_x, acc_y (lateral acceleration) and bit_rpm"),
    "shock": (("acc_x", "acc_y"), "needs acc_x, acc_y (lateral acceleration)"),
    "bounce": (("wob",), "needs wob (weight on bit)"),
    "ax_rms": (("acc_z",), "needs acc_z (axial acceleration)"),
    "wob": (("wob",), "needs wob (weight on bit)"),
    "torque": (("torque",), "needs torque (downhole torque)"),
}
CLASSES = ("none", "mild", "moderate", "severe")
SSI_BANDS = (0.2, 0.5, 1.0)          # SSI >= 0.2 mild, >= 0.5 moderate, >= 1.0 severe (half-amplitude SSI)
SEV3 = ("none", "mild", "severe")    # the firmware's 0/1/2
FW_FS = 2000.0
FW_WINDOWS = (256, 512, 1024, 2048)  # firmware window_n at 1 kHz
SUBS = {  # firmware config per sub: bit / hole diameter (0.1 mm), on-bottom WOB (0.1 N)
    "lab": {"bit_d_dmm": 286, "hole_d_dmm": 300, "wob_on_bottom_dn": 200},
    "field": {"bit_d_dmm": 2159, "hole_d_dmm": 2223, "wob_on_bottom_dn": 20000},
}


def _fw():
    from rigloop.firmware_tools.paths import firmware_module
    return (firmware_module("tx_pipeline", "shorthop_tx"), firmware_module("tx_features", "shorthop_tx"),
            firmware_module("tx_sensors", "shorthop_tx"))


# ------------------------------------------------------------------ input
def _hint(channel: str, column: str) -> str | None:
    toks = [t for t in re.split(r"[^a-z0-9]+", column.lower()) if t]
    if any(t in COUNT_HINTS for t in toks):
        return "counts"
    h = HINTS[channel]
    if channel == "torque" and "kn" in toks and "m" in toks:
        return "kN*m"
    for t in toks:
        if t in h and h[t] is not None:
            return h[t]
    return None


def check_time(t: np.ndarray, col: str, tol: float) -> dict:
    """Uniform-sampling check of a time column (s).  Returns the statistics;
    raises InputError on NaN or non-increasing time (never repaired)."""
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise InputError(f"time column {col!r}: not a number at data row {bad[0] + 1}; fix or drop the row")
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        i = back[0]
        raise InputError(f"time column {col!r}: not increasing at data row {i + 2} "
                         f"({t[i]:.6g} s then {t[i + 1]:.6g} s); {back.size} such steps; sort the record or "
                         "drop repeated rows")
    med = float(np.median(dt))
    irr = np.flatnonzero(np.abs(dt - med) > tol * med)
    return {"dt_median_s": med, "irregular_steps": int(irr.size), "first_irregular_row": int(irr[0] + 2) if irr.size
            else None, "max_step_s": float(dt.max()), "min_step_s": float(dt.min())}


def _convert(ch: str, x: np.ndarray, unit: str, fs_eng: float) -> np.ndarray:
    """Channel values in ``unit`` -> the engineering unit of the firmware scales."""
    f = UNITS[ch][unit]
    if f is None:                                  # counts of that channel
        return x * (fs_eng / 32768.0)
    return x * f


def _unit_checks(ch: str, col: str, unit: str, eng: np.ndarray, fs_eng: float, sub: str, warnings: list,
                 explicit: bool) -> None:
    """Detect likely unit mismatches: a column name that names another unit (error), values
    far beyond the sub's full scale (error), or far below it / acc_z off gravity (warning)."""
    h = _hint(ch, col)
    if h is not None and h != unit:
        how = "given" if explicit else "the default"
        raise InputError(f"column {col!r} looks like {h} but the unit of {ch} is {unit} ({how}); "
                         f"give --unit {ch}={h} (or --no-unit-check if the name is misleading)")
    a = np.abs(eng[np.isfinite(eng)])
    if a.size == 0:
        return
    p99 = float(np.percentile(a, 99))
    if p99 > 4 * fs_eng:
        raise InputError(f"column {col!r} ({ch}, {unit}): 99th percentile {p99:.4g} {BASE[ch]} is "
                         f"{p99 / fs_eng:.0f}x the {sub} sub's full scale {fs_eng:.4g} {BASE[ch]}: wrong unit? "
                         f"check --unit {ch}=... (and --sub); or --no-unit-check")
    if 0 < p99 < fs_eng * 1e-3 and ch in ("wob", "torque", "bit_rpm"):
        warnings.append(f"{ch} (column {col!r}, {unit}): 99th percentile {p99:.4g} {BASE[ch]} is below 1/1000 "
                        f"of the {sub} sub's full scale: wrong unit or --sub?")
    if ch == "acc_z":
        med = float(np.median(np.abs(eng)))
        if 0.05 * G < med < 0.2 * G or med > 5 * G:
            warnings.append(f"acc_z (column {col!r}, {unit}): median |acc_z| = {med:.3g} m/s2, gravity is "
                            f"{G:.2f}: wrong unit (g vs m/s2)?")


def _resample(t: np.ndarray, x: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    return np.interp(t_new, t, x)


def _to_fw_rate(x: np.ndarray, fs: float) -> np.ndarray:
    """One channel from ``fs`` to the firmware's 2 kHz: linear interpolation upwards,
    anti-aliased polyphase resampling (scipy) downwards."""
    if abs(fs - FW_FS) < 1e-9 * FW_FS:
        return x
    n_new = int(round(len(x) * FW_FS / fs))       # the record's duration (the last value held)
    if fs < FW_FS:
        return np.interp(np.arange(n_new) / FW_FS, np.arange(len(x)) / fs, x)
    from fractions import Fraction
    from scipy.signal import resample_poly
    r = Fraction(FW_FS / fs).limit_denominator(1000)
    return resample_poly(x, r.numerator, r.denominator)[:n_new]


# ------------------------------------------------------------------ frequency
def _spectrum(x: np.ndarray, nfft: int) -> np.ndarray:
    x = x - x.mean()
    return np.abs(np.fft.rfft(x * np.hanning(x.size), nfft)) ** 2


def peak_freq(p: np.ndarray, fs: float, nfft: int, fmin: float, fmax: float | None = None) -> float | None:
    """Frequency of the largest power in [fmin, fmax] of a zero-padded power spectrum,
    refined by a parabola through the log powers of the peak bin and its neighbours."""
    f = np.arange(p.size) * fs / nfft
    ok = f >= fmin
    if fmax is not None:
        ok &= f <= fmax
    ok[0] = False
    ok[-1] = False
    if not ok.any() or p[ok].max() <= 0:
        return None
    k = int(np.flatnonzero(ok)[np.argmax(p[ok])])
    a, b, c = np.log(p[k - 1:k + 2] + 1e-300)
    den = a - 2 * b + c
    d = 0.5 * (a - c) / den if den < 0 else 0.0
    return float((k + max(-0.5, min(0.5, d))) * fs / nfft)


# ------------------------------------------------------------------ classifier (rigloop.classifier.export)
_FEAT_SRC = (("wob", ("wob",)), ("torque", ("torque",)), ("rpm", ("bit_rpm",)), ("ssi", ("bit_rpm",)),
             ("gyro_z", ("bit_rpm",)), ("lat", ("acc_x", "acc_y")), ("whirl", ("acc_x", "acc_y", "bit_rpm")),
             ("sev_stickslip", ("bit_rpm", "wob")), ("sev_whirl", ("acc_x", "acc_y", "bit_rpm")),
             ("sev_bounce", ("wob",)), ("sev_shock", ("acc_x", "acc_y")), ("acc_x", ("acc_x",)),
             ("acc_y", ("acc_y",)), ("acc_z", ("acc_z",)), ("ax", ("acc_z",)), ("bit_mu", ("torque", "wob")))


def model_slots() -> tuple | None:
    """The front-end slots the classifier data set is built with (None: not in this build)."""
    try:
        from rigloop.classifier.dataset import TX_CONFIG
    except ImportError:
        return None
    return tuple(TX_CONFIG.get("slots", ())) or None


def classifier(models: list, present: set, fe, cfg: dict, k_per: int) -> tuple[list, str | None]:
    """Generated classifier modules (``rigloop model export``) checked against the
    front end's feature layout.  Returns ([(task, predict(F) -> (names, conf))], None)
    or ([], reason).  task: 'formation' / 'dysfunction' from the file name."""
    if not models:
        return [], "no --model given"
    try:
        from rigloop.classifier.dataset import schema_hash
        from rigloop.classifier.export import check_schema, load_params, predict_int
    except ImportError:
        return [], "classifier not available in this build (rigloop.classifier.export / rigloop.classifier.dataset missing)"
    out = []
    for path in models:
        try:
            mod = load_params(path)
            check_schema(mod, schema_hash(fe.names, cfg))
        except (OSError, ValueError) as e:
            raise InputError(f"--model {path}: {e} (analyze ran window_n={cfg['window_n']}, sub={cfg['sub']}: "
                             "give the model's --window and --sub)") from e
        if k_per != 1:
            return [], "the model classifies single firmware windows: give --window <= 2.048"
        need = sorted({c for i in mod.FEATURES for pre, chs in _FEAT_SRC if fe.names[i].startswith(pre)
                       for c in chs} - present)
        if need:
            return [], f"model {path.name} needs channels not given: {', '.join(need)}"
        stem = path.stem
        task = "formation" if "formation" in stem else "dysfunction" if "dysfunction" in stem else stem

        def predict(F, mod=mod):
            idx, conf = predict_int(mod, F, full=True)
            return [mod.CLASSES[int(k)] for k in idx], [int(c) / 256.0 for c in conf]
        out.append((task, predict))
    return out, None


# ------------------------------------------------------------------ analysis
def _classify_ssi(ssi: float | None, rmin: float, rmax: float, rmean: float, stop: float) -> tuple[str, bool]:
    """(class, turning).  The firmware's rule for a stopped mean: severe if the bit also
    turned in the window, else none (not turning)."""
    if rmean <= stop:
        return ("severe", True) if rmax > stop else ("none", False)
    assert ssi is not None   # _window leaves the SSI None only for a stopped mean
    if ssi >= SSI_BANDS[2] or rmin <= stop:
        return "severe", True
    if ssi >= SSI_BANDS[1]:
        return "moderate", True
    if ssi >= SSI_BANDS[0]:
        return "mild", True
    return "none", True


def _r(x, nd=4):
    if x is None:
        return None
    x = float(x)
    return round(x, nd) if math.isfinite(x) else None


@dataclass
class AnalyzeSettings:
    """What ``analyze`` reads and how (the command line's options, parsed).

    ``channels`` maps a channel of ``CHANNELS`` to its column (NPY 2-D: index as str),
    ``units`` a mapped channel to a unit of ``UNITS[channel]`` (default ``BASE``).  Time
    from column ``time`` in ``time_unit`` (s, ms, us) or ``rate`` Hz; a step off the
    median by more than the fraction ``time_tol`` is non-uniform: refused, or
    interpolated with ``resample``.  ``window_s``: analysis window, s.  ``sub``: auto,
    lab or field.  ``stuck_rpm``: |rpm| below is stuck.  ``on_bottom_wob_n``: N (None: the
    sub's).  ``fmin_hz``/``fmax_hz``: dominant-frequency search band.  ``models``:
    generated classifier modules.  ``plot``: PNG path.  ``unit_check``: the unit-mismatch
    heuristics.  ``progress``: a tqdm bar on stderr for long records.
    """
    channels: dict
    units: dict = field(default_factory=dict)
    time: str | None = None
    time_unit: str = "s"
    rate: float | None = None
    time_tol: float = 0.01
    resample: bool = False
    window_s: float = 8.0
    sub: str = "auto"
    stuck_rpm: float = 5.0
    on_bottom_wob_n: float | None = None
    fmin_hz: float = 0.0
    fmax_hz: float | None = None
    models: list = field(default_factory=list)
    plot: Path | None = None
    unit_check: bool = True
    progress: bool = True


def parse_pairs(items, what: str, allowed=CHANNELS) -> dict:
    """``["NAME=VALUE", ...]`` (``--channel``/``--unit``) as a dict; InputError on a
    malformed item, an unknown or repeated channel, an empty value."""
    out = {}
    for it in items or ():
        if "=" not in it:
            raise InputError(f"--{what} needs NAME=VALUE, got {it!r}")
        k, v = (x.strip() for x in it.split("=", 1))
        if k not in allowed:
            raise InputError(f"--{what} {it!r}: unknown channel {k!r}; channels are {', '.join(allowed)}")
        if not v:
            raise InputError(f"--{what} {it!r}: empty value")
        if k in out:
            raise InputError(f"--{what}: channel {k!r} given twice")
        out[k] = v
    return out


def _check_settings(s: AnalyzeSettings) -> None:
    if not s.channels:
        raise InputError("map at least one channel, e.g. --channel bit_rpm=COLUMN")
    for k, u in s.units.items():
        if k not in s.channels:
            raise InputError(f"--unit {k}={u}: channel {k} is not mapped (--channel {k}=COLUMN)")
        if u not in UNITS[k]:
            raise InputError(f"--unit {k}={u}: choose one of {', '.join(UNITS[k])}")
    if s.time is None and not (s.rate and s.rate > 0):
        raise InputError("give --time COLUMN or --rate HZ")
    if s.window_s <= 0:
        raise InputError("--window must be > 0 s")


def _time_base(d: dict, n: int, s: AnalyzeSettings, warnings: list) -> tuple:
    """(t s, fs Hz, the result's "time" record); resamples ``d``'s channel columns in place
    onto a uniform grid when the time is non-uniform and ``s.resample``."""
    tinfo: dict = {"source": f"column {s.time!r}" if s.time is not None else f"--rate {s.rate}"}
    if s.time is None:
        assert s.rate is not None   # _check_settings: no time column means a --rate > 0
        fs = float(s.rate)
        return np.arange(n) / fs, fs, tinfo
    t = d[s.time] * {"s": 1.0, "ms": 1e-3, "us": 1e-6}[s.time_unit]
    st = check_time(t, s.time, s.time_tol)
    fs = 1.0 / st["dt_median_s"]
    tinfo.update(unit=s.time_unit, tolerance=s.time_tol, **{k: _r(v, 9) if isinstance(v, float) else v
                                                            for k, v in st.items()})
    if st["irregular_steps"]:
        msg = (f"time column {s.time!r}: non-uniform sampling: {st['irregular_steps']} steps differ from the "
               f"median {st['dt_median_s']:.6g} s by more than {s.time_tol:.0%} (first at data row "
               f"{st['first_irregular_row']}; steps {st['min_step_s']:.6g}..{st['max_step_s']:.6g} s)")
        if not s.resample:
            raise InputError(msg + "; give --resample to interpolate onto a uniform grid")
        tu = t[0] + np.arange(int(math.floor((t[-1] - t[0]) * fs + 1e-9)) + 1) / fs
        for c in s.channels.values():
            d[c] = _resample(t, d[c], tu)
        t = tu
        warnings.append(msg + f"; resampled (linear) to {fs:.6g} Hz")
        tinfo["resampled"] = {"method": "linear", "rate_hz": _r(fs, 6)}
    return t, fs, tinfo


def _engineering(file: Path, d: dict, s: AnalyzeSettings, S, warnings: list) -> tuple:
    """The mapped columns in the firmware scales' engineering units (rpm, N*m, N, m/s2).

    Returns (unit per channel, sub, full scale per channel, eng values per channel);
    raises InputError on NaN values or a unit mismatch (unless ``s.unit_check`` is off)."""
    chmap = s.channels
    for ch, c in chmap.items():
        bad = np.flatnonzero(~np.isfinite(d[c]))
        if bad.size:
            raise InputError(f"{file}: column {c!r} ({ch}): not a number at data row {bad[0] + 1} "
                             f"({bad.size} rows); fill or drop them")
    unit_of = {ch: s.units.get(ch, BASE[ch]) for ch in chmap}
    pre = {ch: d[c] * (UNITS[ch][unit_of[ch]] or 0.0) for ch, c in chmap.items()}  # for auto-range only
    sub = s.sub
    if sub == "auto":
        big = any(ch in pre and unit_of[ch] != "counts" and np.percentile(np.abs(pre[ch]), 99) > 0.9 * fsc
                  for ch, fsc in (("wob", S.FULL_SCALE_LAB[S.WOB]), ("torque", S.FULL_SCALE_LAB[S.TORQUE])))
        sub = "field" if big else "lab"
    full = S.FULL_SCALE_LAB if sub == "lab" else S.FULL_SCALE_FIELD
    fs_eng = {ch: full[_slot(S)[ch]] / (6.0 if ch == "bit_rpm" else 1.0) for ch in CHANNELS}   # gyro_z deg/s -> rpm
    eng = {}
    for ch, c in chmap.items():
        eng[ch] = _convert(ch, d[c], unit_of[ch], fs_eng[ch])
        if s.unit_check:
            _unit_checks(ch, c, unit_of[ch], eng[ch], fs_eng[ch], sub, warnings, ch in s.units)
    if "bit_rpm" in eng and np.median(eng["bit_rpm"]) < -abs(s.stuck_rpm):
        warnings.append("bit_rpm is mostly negative: drilling rotation is positive (tx_sensors); sign flipped?")
    return unit_of, sub, fs_eng, eng


def _slot(S) -> dict:
    """Channel -> the firmware's sensor slot (``tx_sensors``)."""
    return {"bit_rpm": S.GYRO_Z, "torque": S.TORQUE, "wob": S.WOB, "acc_x": S.ACC_X, "acc_y": S.ACC_Y,
            "acc_z": S.ACC_Z}


def _window_config(s: AnalyzeSettings, sub: str) -> tuple:
    """(firmware window_n, firmware windows per analysis window, front-end config)."""
    nw_req = s.window_s * 1000.0
    if nw_req <= FW_WINDOWS[-1]:
        wn = min(FW_WINDOWS, key=lambda w: (abs(math.log(w / nw_req)), w))
        k_per = 1
    else:
        wn = FW_WINDOWS[-1]
        k_per = max(1, int(round(nw_req / wn)))
    cfg = {"window_n": wn, "sub": sub, "rpm_stop_drpm": int(round(s.stuck_rpm * 10))}
    cfg.update(SUBS[sub])
    if s.on_bottom_wob_n is not None:
        cfg["wob_on_bottom_dn"] = int(round(s.on_bottom_wob_n * 10))
    return wn, k_per, cfg


def _counts(eng: dict, fs: float, fs_eng: dict, sub: str, S, warnings: list) -> tuple:
    """Each channel at 2 kHz in int16 counts, clipped at the rails: ({ch: int64 array},
    {ch: clipped samples})."""
    clipped, x2k = {}, {}
    for ch in eng:
        y = _to_fw_rate(eng[ch], fs)
        c = np.round(y / fs_eng[ch] * 32768.0)
        clip = int(np.sum((c > 32767) | (c < -32768)))
        if clip:
            clipped[ch] = clip
            warnings.append(f"{ch}: {clip} samples beyond the {sub} sub's full scale +-{fs_eng[ch]:.6g} "
                            f"{BASE[ch]}: clipped at the rails (the firmware counts them as saturated)"
                            + ("; try --sub field" if sub == "lab" and ch in ("wob", "torque") else ""))
        x2k[ch] = np.clip(c, -32768, 32767).astype(np.int64)
    return x2k, clipped


def _front_end(TP, cfg: dict, counts: np.ndarray, wn: int, progress: bool) -> tuple:
    """Run the firmware front end over the (samples, N_CH) counts; returns (F, the
    front end): F (firmware windows, features) int64, one row per finished window."""
    fe = TP.TxFrontEnd(cfg)
    rows = []
    bar = None
    if progress and counts.shape[0] > 400_000:
        from tqdm import tqdm
        bar = tqdm(total=counts.shape[0] // 2000, unit="rec s", desc="analyze", file=sys.stderr)
    step = fe.step
    feat = fe.feat
    block = 2 * wn
    for b0 in range(0, counts.shape[0], block):
        for r in counts[b0:b0 + block].tolist():
            if step(r):
                rows.append(list(feat))
        if bar is not None:
            bar.update(block // 2000)
    if bar is not None:
        bar.close()
    return np.array(rows, dtype=np.int64), fe


def _window(i: int, W: np.ndarray, a0: float, win_s: float, present: set, eng: dict, fs_eng: dict, TF, S,
            gz: int, spec: dict) -> tuple:
    """One analysis window's record from its firmware windows ``W`` (rows of F) starting
    at ``a0`` s; returns (record, (power spectrum or None, class))."""
    stop, t0, fs, nwin_in, nfft = spec["stop"], spec["t0"], spec["fs"], spec["nwin_in"], spec["nfft"]
    w: dict = {"i": i, "t0_s": _r(a0, 4), "t1_s": _r(a0 + win_s, 4)}
    sat = int(np.bitwise_or.reduce(W[:, TF.F_SAT_MASK]))
    if "bit_rpm" in present:
        mx = int(W[:, gz + TF.ST_MAX].max())
        mn = int(W[:, gz + TF.ST_MIN].min())
        mean_c = float(W[:, gz + TF.ST_MEAN].mean()) / 16.0
        cr = fs_eng["bit_rpm"] / 32768.0
        rmean, rmin, rmax = mean_c * cr, mn * cr, mx * cr
        ssi = (mx - mn) / (2.0 * mean_c) if rmean > stop else None
        cls, turning = _classify_ssi(ssi, rmin, rmax, rmean, stop)
        # host: stuck fraction and dominant frequency on the record's own samples
        j0 = int(round((a0 - t0) * fs))
        seg = eng["bit_rpm"][j0:j0 + nwin_in]
        w.update(rpm_mean=_r(rmean, 2), rpm_min=_r(rmin, 2), rpm_max=_r(rmax, 2), ssi=_r(ssi),
                 bit_turning=turning,
                 stuck_fraction=_r(float(np.mean(np.abs(seg) < stop)) if seg.size else None),
                 fw_domf_hz=_r(float(np.median(W[:, gz + TF.ST_DOMF])) / 16.0, 3))
        if seg.size == nwin_in and np.ptp(seg) > 0:
            p = _spectrum(seg, nfft)
            w["dominant_freq_hz"] = _r(peak_freq(p, fs, nfft, spec["fmin"], spec["fmax"]), 5)
        else:
            p = None
            w["dominant_freq_hz"] = None
    else:
        cls, p = None, None
        w.update(ssi=None, stuck_fraction=None, dominant_freq_hz=None)
    if "wob" in present:
        wmean = float(W[:, TF.F_WOB_MEAN].mean()) / 10.0
        w.update(wob_mean_n=_r(wmean, 2), wob_min_n=_r(float(W[:, TF.F_WOB_MIN].min()) / 10.0, 2))
        off = wmean < spec["wobgate"]
        w["on_bottom"] = not off
        if off and cls is not None:
            cls = None              # not graded: an rpm ramp off bottom is not stick-slip (as the firmware)
        w["bounce"] = {"severity": SEV3[int(W[:, TF.F_SEV_BOUNCE].max())],
                       "wob_min_ratio": _r(float(W[:, TF.F_WOB_MIN_RATIO].min()) / 256.0, 3),
                       "wob_low_fraction": _r(float(W[:, TF.F_WOB_LOW_FRAC].max()) / 256.0, 3)}
    else:
        w["bounce"] = None
    w["class"] = cls
    if "bit_rpm" in present and "wob" in present:
        w["fw_stickslip"] = SEV3[int(W[:, TF.F_SEV_STICKSLIP].max())]
    else:
        w["fw_stickslip"] = None
    w["torque_mean_nm"] = _r(float(W[:, TF.F_TORQUE_MEAN].mean()) / 100.0, 3) if "torque" in present else None
    w["ax_rms_m_s2"] = _r(float(W[:, TF.F_AX_RMS].mean()) / 100.0, 3) if "acc_z" in present else None
    if {"acc_x", "acc_y"} <= present:
        w["shock"] = {"severity": SEV3[int(W[:, TF.F_SEV_SHOCK].max())],
                      "lat_peak_m_s2": _r(float(W[:, TF.F_LAT_PEAK].max()) / 100.0, 2)}
        if "bit_rpm" in present:
            unobs = bool(np.any(W[:, TF.F_STATUS] & TF.ST_WHIRL_UNOBS))
            w["whirl"] = {"severity": SEV3[int(W[:, TF.F_SEV_WHIRL].max())],
                          "fraction": _r(float(W[:, TF.F_WHIRL_FRAC].mean()) / 256.0, 3),
                          "lat_rms_m_s2": _r(float(W[:, TF.F_LAT_RMS].mean()) / 100.0, 3),
                          "observable": not unobs}
        else:
            w["whirl"] = None
    else:
        w["shock"] = w["whirl"] = None
    w["saturated"] = [S.CHANNELS[c][0] for c in range(S.N_CH) if sat & (1 << c)]
    return w, (p, cls)


def _summary(windows: list, spectra: list, present: set, spec: dict) -> dict:
    """The record's summary over the graded windows (see docs/analyze.md)."""
    graded = [w for w in windows if w["class"] is not None]
    frac = {c: _r(sum(w["class"] == c for w in graded) / len(graded)) if graded else None for c in CLASSES}
    ssis = [w["ssi"] for w in graded if w["ssi"] is not None]
    osc = [w["dominant_freq_hz"] for w in graded if w["class"] != "none" and w["dominant_freq_hz"] is not None]
    osc_spec = [p for p, c in spectra if c != "none"]
    rec_f = (peak_freq(np.mean(osc_spec, axis=0), spec["fs"], spec["nfft"], spec["fmin"], spec["fmax"])
             if osc_spec else None)
    summary = {
        "windows": len(windows), "graded_windows": len(graded),
        "off_bottom_windows": sum(1 for w in windows if w.get("on_bottom") is False),
        "bit_stopped_windows": sum(1 for w in windows if w.get("bit_turning") is False),
        "ssi_mean": _r(float(np.mean(ssis))) if ssis else None,
        "ssi_max": _r(float(np.max(ssis))) if ssis else None,
        "severity_fraction": frac,
        "worst_class": max((w["class"] for w in graded), key=CLASSES.index, default=None),
        "dominant_freq_hz_median": _r(float(np.median(osc)), 5) if osc else None,
        "dominant_freq_hz_record": _r(rec_f, 5),
        # over the graded windows (on bottom when wob is given), equal lengths: the mean of theirs
        "stuck_fraction": (_r(float(np.mean([w["stuck_fraction"] for w in graded])))
                           if graded and "bit_rpm" in present else None),
    }
    for k in ("whirl", "bounce", "shock"):
        v = [w[k]["severity"] for w in windows if w.get(k)]
        summary[k + "_fraction"] = {c: _r(v.count(c) / len(v)) for c in SEV3} if v else None
    if "bit_rpm" in present and not osc:
        summary["dominant_freq_reason"] = "no graded window with an oscillation (all SSI < %.1f)" % SSI_BANDS[0]
    if not graded:
        summary["severity_reason"] = ("needs bit_rpm" if "bit_rpm" not in present
                                      else "no window on bottom (WOB mean below %g N)" % spec["wobgate"])
    return summary


def analyze(file: Path, settings: AnalyzeSettings) -> dict:
    """The firmware's window indicators and the stick-slip classes over one record.

    ``file``: any ``rigloop.io.tables`` format (NPY: structured by field name, 2-D by
    index).  Returns the ``rigloop analyze --json`` document (schema: docs/analyze.md);
    writes ``settings.plot`` when set.  Raises InputError on bad settings or input
    (missing file or column, bad unit, unit mismatch, non-uniform time without
    ``resample``, a record shorter than one window).
    """
    s = settings
    _check_settings(s)
    chmap = s.channels
    cols = list(dict.fromkeys(list(chmap.values()) + ([s.time] if s.time is not None else [])))
    d = read_columns(file, cols)
    n = len(d[cols[0]])
    if n < 2:
        raise InputError(f"{file}: {n} samples; need a record")
    warnings: list[str] = []
    t, fs, tinfo = _time_base(d, n, s, warnings)
    n = len(t)
    TP, TF, S = _fw()
    unit_of, sub, fs_eng, eng = _engineering(file, d, s, S, warnings)
    present = set(chmap)
    missing = {k: why for k, (need, why) in NEEDS.items() if not set(need) <= present}
    # ---- firmware front end at 2 kHz
    wn, k_per, cfg = _window_config(s, sub)
    fw_win_s = wn / 1000.0
    win_s = k_per * fw_win_s
    x2k, clipped = _counts(eng, fs, fs_eng, sub, S, warnings)
    n2k = len(next(iter(x2k.values())))
    n_win = n2k // (2 * wn) // k_per
    if n_win < 1:
        raise InputError(f"{file}: record of {n / fs:.3f} s is shorter than one analysis window "
                         f"({win_s:.3f} s); give a shorter --window")
    counts = np.zeros((n_win * k_per * 2 * wn, S.N_CH), dtype=np.int64)
    slot = _slot(S)
    for ch, c in x2k.items():
        counts[:, slot[ch]] = c[:counts.shape[0]]
    # channels not given stay at 0 counts; the outputs that depend on them are reported absent
    if s.models and model_slots():
        cfg["slots"] = model_slots()     # the classifier's data set layout (more per-slot statistics)
    F, fe = _front_end(TP, cfg, counts, wn, s.progress)
    # ---- per analysis window
    nwin_in = int(round(win_s * fs))
    spec = {"stop": s.stuck_rpm, "wobgate": cfg["wob_on_bottom_dn"] / 10.0, "t0": float(t[0]), "fs": fs,
            "nwin_in": nwin_in, "nfft": 1 << int(math.ceil(math.log2(max(8 * nwin_in, 4096)))),
            "fmin": max(s.fmin_hz, 1.5 / win_s), "fmax": s.fmax_hz}
    gz = fe.features.index("gyro_z", TF.ST_MEAN) - TF.ST_MEAN
    windows, spectra = [], []
    for i in range(n_win):
        w, (p, cls) = _window(i, F[i * k_per:(i + 1) * k_per], spec["t0"] + i * win_s, win_s, present, eng,
                              fs_eng, TF, S, gz, spec)
        if cls is not None and p is not None:
            spectra.append((p, cls))
        windows.append(w)
    # ---- classifier
    preds, why = classifier(list(s.models), present, fe, cfg, k_per)
    if why is not None:
        missing["classifier"] = why
    for w in windows:
        w["formation"] = w["dysfunction"] = None
    for task, predict in preds:
        names, conf = predict(F)
        for w, c, q in zip(windows, names, conf):
            w[task], w[task + "_confidence"] = c, _r(q, 3)
    nfft = spec["nfft"]
    res = {
        "file": str(file), "samples": n, "rate_hz": _r(fs, 6), "duration_s": _r(n / fs, 4),
        "time": tinfo,
        "channels": {ch: {"column": chmap[ch], "unit": unit_of[ch], "clipped_samples": clipped.get(ch, 0)}
                     for ch in chmap},
        "units_out": {"rpm": "rpm", "wob": "N", "torque": "N*m", "acc": "m/s2", "frequency": "Hz"},
        "missing": missing, "warnings": warnings,
        "firmware": {"front_end": "shorthop_tx tx_pipeline.TxFrontEnd", "sub": sub, "fs_hz": FW_FS,
                     "resampled_from_hz": None if abs(fs - FW_FS) < 1e-6 else _r(fs, 6),
                     "resample_method": None if abs(fs - FW_FS) < 1e-6 else (
                         "linear interpolation" if fs < FW_FS else "polyphase (scipy.signal.resample_poly)"),
                     "window_n": wn, "window_s": fw_win_s, "windows": int(F.shape[0]),
                     "config": cfg},
        "window": {"requested_s": s.window_s, "used_s": _r(win_s, 4), "firmware_windows_per_window": k_per,
                   "count": n_win, "unanalysed_tail_s": _r(max(0.0, n / fs - n_win * win_s), 4)},
        "thresholds": {"ssi_mild": SSI_BANDS[0], "ssi_moderate": SSI_BANDS[1], "ssi_severe": SSI_BANDS[2],
                       "ssi_convention": "(max - min) / (2 mean)", "stuck_rpm": s.stuck_rpm,
                       "on_bottom_wob_n": spec["wobgate"]},
        "frequency": {"method": "Hann window, zero-padded FFT, parabolic interpolation of the log power peak",
                      "native_resolution_hz": _r(1.0 / win_s, 5), "fft_bin_hz": _r(fs / nfft, 6),
                      "fmin_hz": _r(spec["fmin"], 5), "fmax_hz": s.fmax_hz,
                      "firmware_domf_resolution_hz": _r(1000.0 / fe.features.m, 4)},
        "windows": windows, "summary": _summary(windows, spectra, present, spec),
    }
    if s.plot is not None:
        _plot(s.plot, t, eng.get("bit_rpm"), windows, win_s)
        res["plot"] = str(s.plot)
    return res


def _plot(path: Path, t, rpm, windows, win_s) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    colors = {"none": "#d8f0d8", "mild": "#fff3b0", "moderate": "#ffd08a", "severe": "#f4a0a0", None: "#eeeeee"}
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(10, 6))
    for w in windows:
        for ax in (a1, a2):
            ax.axvspan(w["t0_s"], w["t1_s"], color=colors[w["class"]], lw=0)
    if rpm is not None:
        step = max(1, len(t) // 200_000)
        a1.plot(t[::step], rpm[::step], lw=0.5, color="k")
    a1.set_ylabel("bit rpm")
    mid = [0.5 * (w["t0_s"] + w["t1_s"]) for w in windows]
    a2.step(mid, [w["ssi"] if w["ssi"] is not None else np.nan for w in windows], where="mid", color="b")
    for y in SSI_BANDS:
        a2.axhline(y, color="grey", lw=0.5, ls="--")
    a2.set_ylabel("SSI (max-min)/(2 mean)")
    a2.set_xlabel("t (s)")
    a1.set_title(f"rigloop analyze: {len(windows)} windows of {win_s:g} s (shading: none/mild/moderate/severe)")
    fig.tight_layout()
    fig.savefig(str(path), dpi=100)
    plt.close(fig)
