"""Design of the transmitter sub's conditioning filters and integer tables, exported to
the generated firmware module ``firmware/shorthop_tx/tx_coeffs.py``.

``rigloop gen filters`` writes it; ``rigloop gen filters --check`` exits 1 if the
checked-in file differs from what this design gives.

Filter (thesis 3.2.1 step 4): 3rd-order Butterworth low-pass, 300 Hz at 2 kHz, as
SciPy's second-order sections: a first-order section (real pole) followed by a biquad
(complex pole pair).  It is the anti-alias filter of the decimation by 2 (2 kHz ->
1 kHz; 300 Hz < 500 Hz, and at 700 Hz, the first frequency folding onto 300 Hz, the
attenuation is reported below).

Fixed point (firmware ``tx_filters.Conditioner``), direct form I, one accumulator per
section, one rounding per section:

    v[n] = (B1*(u[n] + u[n-1]) - A11*v[n-1] + R) >> QC                 first order
    w[n] = (B2*(v[n] + 2 v[n-1] + v[n-2]) - A21*w[n-1] - A22*w[n-2] + R) >> QC

with u the median-filtered counts (|u| <= 32768), integer states in counts, R =
2**(QC-1) (round half up).  The gain of SciPy's first section is redistributed so
that each section has unity DC gain (B = (1 + a1 + a2)/4, resp. (1 + a1)/2), which
keeps both section outputs inside about 1.1 * 32768.

Why DF-I: its states are the section's own input and output samples, bounded by the
signal range (proved by the l1 norms below), and there is exactly one rounding per
section, at the output, so the noise analysis is the classic one (error e ~ U(-1/2,
1/2] counts injected at each section output).  DF-II transposed needs two rounded
internal states per section with larger dynamic range.

Headroom: the largest accumulator is |B|*sum|taps|*Xmax + sum|a|*Ymax (times 2**QC),
with Ymax = l1(h) * Xmax, l1 the l1 norm of the impulse response from the input to the
section output.  QC is the largest coefficient scale that keeps this worst case below
MicroPython's small-int limit 2**30 (QC = 13: about 5.8e8, 0.54 of the limit; QC = 14
would need 1.17e9).  At QC = 13 both sections' DC gains are exactly 1 as integers.

Error bound against a float filter with the same (quantised) coefficients: the
rounding error of section 1 reaches the output through the whole biquad H2(z), that
of section 2 through 1/A2(z), so |error| <= 1/2 * (l1(H2) + l1(1/A2)) counts.  The
quantisation of the coefficients themselves changes the output by at most
l1(h_quantised - h_float) * Xmax against SciPy's float design.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from scipy import signal

from rigloop.firmware_tools import paths

FS_HZ = 2000.0
FC_HZ = 300.0
ORDER = 3
DECIM = 2
XMAX = 32768.0
ACC_LIMIT = 2 ** 30         # accumulator bound: MicroPython small-int limit (worst case by l1 norms)
LOG2_BITS = 8               # log2 table: 2**8 + 1 entries of log2(1 + i/256), Q12
FFT_MAX = 512               # largest FFT length the cosine table supports
G0 = 9.80665


def _l1(b, a, n=4000) -> float:
    x = np.zeros(n)
    x[0] = 1.0
    return float(np.sum(np.abs(signal.lfilter(b, a, x))))


def float_sos() -> np.ndarray:
    return signal.butter(ORDER, FC_HZ, fs=FS_HZ, output="sos")


def design() -> dict:
    """The float design, its integer export and the headroom / error analysis."""
    sos = float_sos()
    # first-order section: the one with a2 == 0 (SciPy: the first row)
    rows = sorted(sos, key=lambda r: abs(r[5]))
    s1, s2 = rows[0], rows[1]
    p = -s1[4]                           # real pole
    a21, a22 = s2[4], s2[5]
    b1 = (1.0 - p) / 2.0                 # unity DC gain: b1 (1 + z^-1) / (1 - p z^-1)
    b2 = (1.0 + a21 + a22) / 4.0         # b2 (1 + 2 z^-1 + z^-2) / A2(z)
    best = None
    for qc in range(15, 8, -1):
        sc = 1 << qc
        B1, A11 = round(b1 * sc), round(-p * sc)
        B2, A21, A22 = round(b2 * sc), round(a21 * sc), round(a22 * sc)
        fb1 = ([B1 / sc, B1 / sc], [1.0, A11 / sc])
        fb2 = ([B2 / sc, 2 * B2 / sc, B2 / sc], [1.0, A21 / sc, A22 / sc])
        l1_v = _l1(*fb1)
        bc = np.convolve(fb1[0], fb2[0])
        ac = np.convolve(fb1[1], fb2[1])
        l1_w = _l1(bc, ac)
        vmax, wmax = l1_v * XMAX, l1_w * XMAX
        acc1 = (abs(B1) * 2 * XMAX + abs(A11) * vmax) + sc / 2
        acc2 = (abs(B2) * 4 * vmax + (abs(A21) + abs(A22)) * wmax) + sc / 2
        if max(acc1, acc2) < ACC_LIMIT:
            best = dict(qc=qc, B1=B1, A11=A11, B2=B2, A21=A21, A22=A22, l1_v=l1_v, l1_w=l1_w,
                        acc1=acc1, acc2=acc2, vmax=vmax, wmax=wmax, fb1=fb1, fb2=fb2)
            break
    if best is None:
        raise RuntimeError("no coefficient scale keeps the accumulators below 2**30")
    fb1, fb2 = best["fb1"], best["fb2"]
    l1_h2 = _l1(*fb2)
    l1_ia2 = _l1([1.0], fb2[1])
    round_bound = 0.5 * (l1_h2 + l1_ia2)
    # rms of the rounding noise (uniform, variance 1/12 each) at the output
    n = 4000
    imp = np.zeros(n)
    imp[0] = 1.0
    g1 = signal.lfilter(*fb2, imp)
    g2 = signal.lfilter([1.0], fb2[1], imp)
    round_rms = math.sqrt((np.sum(g1 ** 2) + np.sum(g2 ** 2)) / 12.0)
    bq = np.convolve(fb1[0], fb2[0])
    aq = np.convolve(fb1[1], fb2[1])
    hq = signal.lfilter(bq, aq, imp)
    hf = signal.sosfilt(sos, imp)
    coeff_bound = float(np.sum(np.abs(hq - hf))) * XMAX
    w, hfz = signal.sosfreqz(sos, worN=[100.0, 300.0, 500.0, 700.0], fs=FS_HZ)
    _, hqz = signal.freqz(bq, aq, worN=[100.0, 300.0, 500.0, 700.0], fs=FS_HZ)
    best.update(sos=sos, p=p, a21=a21, a22=a22, b1=b1, b2=b2, round_bound=round_bound,
                round_rms=round_rms, coeff_bound=coeff_bound,
                resp_db={int(f): float(20 * np.log10(abs(v))) for f, v in zip(w, hfz)},
                resp_q_db={int(f): float(20 * np.log10(abs(v))) for f, v in zip(w, hqz)},
                sos_q=np.array([[fb1[0][0], fb1[0][1], 0.0, 1.0, fb1[1][1], 0.0],
                                [fb2[0][0], fb2[0][1], fb2[0][2], 1.0, fb2[1][1], fb2[1][2]]]))
    return best


def _mant(scale: float) -> tuple[int, int]:
    """(m, s) with m * 2**-s ~= scale, m < 2**15 (fx.mulsh's limits)."""
    s = 0
    while s < 44 and round(scale * 2 ** (s + 1)) < 2 ** 15:
        s += 1
    return int(round(scale * 2 ** s)), s


def sub_scales() -> dict:
    """Per sub (lab / field): counts -> 0.1 N (WOB), 0.01 N*m (torque), 0.01 m/s2 (acc)."""
    fw = paths.firmware_root() / "shorthop_tx"
    ns: dict = {}
    exec(compile((fw / "tx_sensors.py").read_text(), "tx_sensors.py", "exec"), ns)
    out = {}
    for name, fs in (("lab", ns["FULL_SCALE_LAB"]), ("field", ns["FULL_SCALE_FIELD"])):
        out[name] = (_mant(fs[9] * 10 / 32768), _mant(fs[10] * 100 / 32768), _mant(fs[0] * 100 / 32768),
                     fs[9], fs[10], fs[0])
    acc_fs_g = ns["FULL_SCALE_LAB"][0] / G0
    return {"subs": out, "acc_counts_per_g": int(round(32768 / acc_fs_g))}


def render() -> str:
    d = design()
    sc = sub_scales()
    qc = d["qc"]
    L = []
    L.append('"""generated by rigloop gen filters — do not edit.')
    L.append("")
    L.append("Source: rigloop.firmware_tools.filter_design (SciPy).  Conditioning filter of the transmitter sub:")
    L.append("order-%d Butterworth low-pass, %g Hz at %g Hz, as a first-order section then a"
             % (ORDER, FC_HZ, FS_HZ))
    L.append("biquad, direct form I, coefficients Q%d, unity DC gain per section, states in" % qc)
    L.append("counts, each section rounds half up once (+2**(QC-1), >> QC).  See the module")
    L.append("docstring of rigloop.firmware_tools.filter_design for the headroom and error analysis.")
    L.append('"""')
    L.append("try:")
    L.append("    from micropython import const")
    L.append("except ImportError:")
    L.append("    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const")
    L.append("        return x")
    L.append("")
    L.append("# float design: scipy.signal.butter(%d, %g, fs=%g, output='sos')" % (ORDER, FC_HZ, FS_HZ))
    for r in d["sos"]:
        L.append("#   sos row: " + " ".join("%.12g" % v for v in r))
    L.append("# first-order section: pole p = %.12g, b1 = (1 - p)/2 = %.12g" % (d["p"], d["b1"]))
    L.append("# biquad: a1 = %.12g, a2 = %.12g, b2 = (1 + a1 + a2)/4 = %.12g" % (d["a21"], d["a22"], d["b2"]))
    L.append("# response (float design): " + ", ".join("%d Hz %.3f dB" % kv for kv in d["resp_db"].items()))
    L.append("# response (quantised):    " + ", ".join("%d Hz %.3f dB" % kv for kv in d["resp_q_db"].items()))
    L.append("# headroom: l1(input->v) = %.6f, l1(input->w) = %.6f; largest accumulators"
             % (d["l1_v"], d["l1_w"]))
    L.append("#   %.0f (section 1), %.0f (section 2) < 2**30 = %d" % (d["acc1"], d["acc2"], ACC_LIMIT))
    L.append("# rounding error at the output vs the same coefficients in float:")
    L.append("#   |e| <= 0.5 * (l1(H2) + l1(1/A2)) = %.6f counts, rms %.6f counts" % (d["round_bound"], d["round_rms"]))
    L.append("# coefficient quantisation vs the float design: <= %.6f counts at full scale" % d["coeff_bound"])
    L.append("FS_HZ = const(%d)" % int(FS_HZ))
    L.append("DECIM = const(%d)            # 2 kHz -> 1 kHz after the low-pass" % DECIM)
    L.append("QC = const(%d)               # coefficient scale 2**QC" % qc)
    L.append("ROUND = const(%d)          # 2**(QC-1)" % (1 << (qc - 1)))
    L.append("B1 = const(%d)             # first-order numerator (both taps)" % d["B1"])
    L.append("A11 = const(%d)            # first-order feedback a1 (= -p)" % d["A11"])
    L.append("B2 = const(%d)             # biquad numerator b0 = b2, b1 = 2*B2" % d["B2"])
    L.append("A21 = const(%d)            # biquad a1" % d["A21"])
    L.append("A22 = const(%d)             # biquad a2" % d["A22"])
    L.append("ERR_BOUND_MILLI = const(%d)  # rounding error bound vs float, 0.001 counts (ceil)"
             % math.ceil(d["round_bound"] * 1000))
    L.append("")
    L.append("# log2(1 + i/256), i = 0..256, Q12 (round to nearest): entropy in tx_features")
    tab = [int(round(4096 * math.log2(1 + i / 256))) for i in range(257)]
    L.append("LOG2_Q12 = (")
    for i in range(0, 257, 16):
        L.append("    " + ", ".join(str(v) for v in tab[i:i + 16]) + ",")
    L.append(")")
    L.append("")
    L.append("# cos(2 pi k / %d), k = 0..%d, Q14 (round to nearest): FFT twiddles in tx_features"
             % (FFT_MAX, FFT_MAX // 4))
    ct = [int(round(16384 * math.cos(2 * math.pi * k / FFT_MAX))) for k in range(FFT_MAX // 4 + 1)]
    L.append("FFT_MAX = const(%d)" % FFT_MAX)
    L.append("COS_Q14 = (")
    for i in range(0, len(ct), 16):
        L.append("    " + ", ".join(str(v) for v in ct[i:i + 16]) + ",")
    L.append(")")
    L.append("")
    L.append("# accelerometer counts per g (full scale %g g)" % (32768 / sc["acc_counts_per_g"]))
    L.append("ACC_COUNTS_PER_G = const(%d)" % sc["acc_counts_per_g"])
    L.append("# counts -> engineering units for fx.mulsh(counts, m, s): per sub,")
    L.append("# (wob m, s -> 0.1 N, torque m, s -> 0.01 N*m, acc m, s -> 0.01 m/s2)")
    L.append("SCALES = {")
    for name, v in sc["subs"].items():
        (wm, ws), (tm, ts), (am, as_), fw_, ft, fa = v
        L.append("    # %s: WOB full scale %g N, torque %g N*m, acc %g m/s2" % (name, fw_, ft, fa))
        L.append("    %r: (%d, %d, %d, %d, %d, %d)," % (name, wm, ws, tm, ts, am, as_))
    L.append("}")
    L.append("")
    return "\n".join(L)


def target_file() -> Path:
    return paths.firmware_root() / "shorthop_tx" / "tx_coeffs.py"


def do_gen(check: bool = False) -> int:
    """Write ``target_file()`` (firmware/shorthop_tx/tx_coeffs.py) from ``render()``, or with
    ``check`` only compare it.  Prints what it did (stdout; a stale file on stderr).

    Returns 0 written or up to date, 1 out of date (``check``).  Called by ``rigloop gen
    filters [--check]`` (rigloop.commands.gen)."""
    text = render()
    tgt = target_file()
    if check:
        cur = tgt.read_text() if tgt.exists() else ""
        if cur != text:
            print(f"{tgt} is out of date with rigloop.firmware_tools.filter_design: run `rigloop gen filters`", file=sys.stderr)
            return 1
        print(f"{tgt} matches rigloop.firmware_tools.filter_design")
        return 0
    tgt.write_text(text)
    print(f"wrote {tgt}")
    return 0


def main(argv=None) -> int:
    """``python -m rigloop.firmware_tools.filter_design``: print the design report."""
    import argparse
    ap = argparse.ArgumentParser(description="design report of the tx conditioning filter")
    ap.parse_args(argv)
    d = design()
    for k in ("qc", "B1", "A11", "B2", "A21", "A22", "l1_v", "l1_w", "acc1", "acc2", "round_bound",
              "round_rms", "coeff_bound", "resp_db", "resp_q_db"):
        print(k, d[k])
    return 0


if __name__ == "__main__":
    sys.exit(main())
