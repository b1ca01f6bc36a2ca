"""The C build of the MARG filter (``marg_kernel.c``, the same algorithm as
``rigloop.downhole.marg.MargFilter``), compiled once with the system C compiler and called
through ctypes.  About 1000 times faster than the Python reference; ``rigloop orient``
uses it, and falls back to the reference (with a warning) when no compiler exists.

``python -m rigloop.downhole.marg_c`` builds it (``make`` does this during setup), so the first
``rigloop orient`` does not pay for the compile.  The shared object lives beside the
source when that directory is writable (editable install), else in
``~/.cache/rigloop``; its name carries a hash of the source, so an edit rebuilds it.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from rigloop.downhole.marg import MargSettings

SRC = Path(__file__).with_name("marg_kernel.c")


class Settings(ctypes.Structure):
    _fields_ = [(n, ctypes.c_int) for n in ("ned", "adaptive", "use_mag", "bias_estimation")] + \
               [(n, ctypes.c_double) for n in ("acc_gain", "acc_gain_fixed", "mag_gain", "t1", "t2", "lerp",
                                              "big_dt", "still_rate", "still_acc", "still_s", "bias_gain",
                                              "mag_ref", "mag_tol", "acc_range", "sensor_radius")]


def _lib_path() -> Path:
    h = hashlib.sha256(SRC.read_bytes()).hexdigest()[:12]
    name = f"_marg_kernel_{h}.so"
    here = SRC.parent / "_build"
    try:
        here.mkdir(exist_ok=True)
        if os.access(here, os.W_OK):
            return here / name
    except OSError:
        pass
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "rigloop"
    cache.mkdir(parents=True, exist_ok=True)
    return cache / name


def build(verbose: bool = False) -> Path:
    """Compile the kernel if needed; returns the shared object's path.  Raises
    RuntimeError when there is no C compiler or the compile fails."""
    out = _lib_path()
    if out.exists():
        return out
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        raise RuntimeError("no C compiler (cc, gcc or clang) to build the MARG kernel")
    tmp = out.with_suffix(f".{os.getpid()}.tmp")
    cmd = [cc, "-O2", "-shared", "-fPIC", "-o", str(tmp), str(SRC), "-lm"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"building the MARG kernel failed: {' '.join(cmd)}\n{p.stderr.strip()}")
    os.replace(tmp, out)
    if verbose:
        print(f"built {out}")
    return out


_LIB = None


def lib():
    global _LIB
    if _LIB is None:
        lb = ctypes.CDLL(str(build()))
        d = ctypes.POINTER(ctypes.c_double)
        lb.marg_run.argtypes = [ctypes.c_int64, d, d, d, d, ctypes.POINTER(Settings), d,
                                ctypes.POINTER(ctypes.c_int32), d]
        lb.marg_run.restype = ctypes.c_int
        lb.marg_euler.argtypes = [ctypes.c_int64, d, ctypes.c_int, d]
        lb.marg_euler.restype = ctypes.c_int
        _LIB = lb
    return _LIB


def _settings(s: MargSettings) -> Settings:
    t1, t2 = s.adaptive_thresholds
    return Settings(ned=int(s.frame == "ned"), adaptive=int(s.adaptive), use_mag=int(s.use_mag),
                    bias_estimation=int(s.bias_estimation), acc_gain=s.acc_gain, acc_gain_fixed=s.acc_gain_fixed,
                    mag_gain=s.mag_gain, t1=t1, t2=t2, lerp=s.lerp_threshold, big_dt=s.big_dt,
                    still_rate=s.still_rate, still_acc=s.still_acc, still_s=s.still_s, bias_gain=s.bias_gain,
                    mag_ref=s.mag_ref_ut, mag_tol=s.mag_tol,
                    acc_range=s.acc_range if np.isfinite(s.acc_range) else 1e300,
                    sensor_radius=s.sensor_radius_m)


def run(t, gyro, acc, mag, s: MargSettings | None = None):
    """The filter over whole arrays (t (n,), gyro/acc/mag (n, 3) in rad/s, m/s2, any
    field unit; mag may be None): (q (n, 4), status (n,) int32, final gyro bias (3,))."""
    s = s or MargSettings()
    s.check()
    t = np.ascontiguousarray(t, dtype=np.float64)
    g = np.ascontiguousarray(gyro, dtype=np.float64)
    a = np.ascontiguousarray(acc, dtype=np.float64)
    m = None if mag is None else np.ascontiguousarray(mag, dtype=np.float64)
    n = len(t)
    if g.shape != (n, 3) or a.shape != (n, 3) or (m is not None and m.shape != (n, 3)):
        raise ValueError("t must be (n,) and gyro/acc/mag (n, 3)")
    q = np.empty((n, 4))
    st = np.empty(n, dtype=np.int32)
    bias = np.zeros(3)
    d = ctypes.POINTER(ctypes.c_double)
    ss = _settings(s)
    lib().marg_run(n, t.ctypes.data_as(d), g.ctypes.data_as(d), a.ctypes.data_as(d),
                   m.ctypes.data_as(d) if m is not None else None, ctypes.byref(ss), q.ctypes.data_as(d),
                   st.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)), bias.ctypes.data_as(d))
    return q, st, bias


def euler(q: np.ndarray, ned: bool = True) -> np.ndarray:
    """``marg.euler_323`` of every row of q (n, 4), in C: (n, 3) inclination, azimuth,
    toolface in degrees."""
    q = np.ascontiguousarray(q, dtype=np.float64)
    out = np.empty((len(q), 3))
    d = ctypes.POINTER(ctypes.c_double)
    lib().marg_euler(len(q), q.ctypes.data_as(d), int(ned), out.ctypes.data_as(d))
    return out


if __name__ == "__main__":
    try:
        build(verbose=True)
    except RuntimeError as e:
        print(f"rigloop.downhole.marg_c: {e} (rigloop orient will use the slow Python reference)", file=sys.stderr)
        sys.exit(0)
