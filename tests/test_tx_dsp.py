"""Transmitter conditioning: median-5, the Q13 Butterworth cascade against SciPy within
the derived rounding bound, decimation, rails, and `rigloop gen filters --check`."""
import itertools
import subprocess
import sys

import numpy as np
import pytest
from scipy import signal

from rigloop.firmware_tools import filter_design as dsp_design
from rigloop.firmware_tools import fwcheck
from rigloop.firmware_tools import paths

TX = paths.firmware_root() / "shorthop_tx"
for d in (TX, paths.firmware_root() / "lib"):
    if str(d) not in sys.path:
        sys.path.insert(0, str(d))

import tx_coeffs as K  # noqa: E402
import tx_filters as F  # noqa: E402

DESIGN = dsp_design.design()
BOUND = K.ERR_BOUND_MILLI / 1000.0      # 0.5 * (l1(H2) + l1(1/A2)) counts, from the design


def _run_median(x):
    m = F.Median5()
    return np.array([m.step(int(v)) for v in x])


def _ref_median(x):
    xp = np.r_[[x[0]] * 4, x]                       # primed with the first sample
    return np.median(np.lib.stride_tricks.sliding_window_view(xp, 5), axis=1)


def test_median5_exact_on_every_pattern_and_random_data():
    for p in itertools.product(range(4), repeat=5):   # all orderings incl. ties
        assert F.median5(*p) == sorted(p)[2]
    rng = np.random.default_rng(3)
    x = rng.integers(-32768, 32768, 20000)
    x[::97] = 32767                                   # isolated rail spikes
    assert np.array_equal(_run_median(x), _ref_median(x))
    y = rng.integers(-3, 4, 5000)                     # many ties
    assert np.array_equal(_run_median(y), _ref_median(y))


def _cascade(u):
    c = F.Cascade()
    return np.array([c.step(int(v)) for v in u])


def _inputs():
    rng = np.random.default_rng(11)
    n = 40000
    t = np.arange(n)
    yield np.clip(np.round(rng.normal(0, 9000, n)), -32768, 32767)
    yield np.round(30000 * np.sin(2 * np.pi * 0.01 * t) + rng.normal(0, 500, n)).clip(-32768, 32767)
    yield np.where((t // 333) % 2, 32767, -32768)     # full-scale square wave
    yield np.round(rng.uniform(-32768, 32767, n))


def test_cascade_matches_sosfilt_within_the_rounding_bound():
    """Same (quantised) coefficients in float: |error| <= 0.5*(l1(H2) + l1(1/A2))."""
    assert 1.0 < BOUND < 3.0
    worst = 0.0
    for x in _inputs():
        y = _cascade(x)
        zi = signal.sosfilt_zi(DESIGN["sos_q"]) * x[0]
        yr, _ = signal.sosfilt(DESIGN["sos_q"], x.astype(float), zi=zi)
        err = y - yr
        worst = max(worst, float(np.max(np.abs(err))))
        assert np.max(np.abs(err)) <= BOUND, np.max(np.abs(err))
        assert np.sqrt(np.mean(err ** 2)) <= 1.5 * DESIGN["round_rms"]
        assert abs(np.mean(err)) < 0.1                 # round half up: no drift
    assert worst > 0.5                                 # the comparison sees the rounding


def test_cascade_matches_the_float_design_within_rounding_plus_coefficient_bound():
    for x in _inputs():
        y = _cascade(x)
        zi = signal.sosfilt_zi(DESIGN["sos"]) * x[0]
        yr, _ = signal.sosfilt(DESIGN["sos"], x.astype(float), zi=zi)
        assert np.max(np.abs(y - yr)) <= BOUND + DESIGN["coeff_bound"]


def test_headroom_worst_case_input_stays_inside_the_analysis():
    """The l1-achieving input (sign of the time-reversed impulse response) drives the
    output to ~l1*32768 and no further; every accumulator bound is < 2**30."""
    assert DESIGN["acc1"] < 2 ** 30 and DESIGN["acc2"] < 2 ** 30
    imp = np.zeros(200)
    imp[0] = 1
    h = signal.sosfilt(DESIGN["sos_q"], imp)
    x = np.r_[np.full(50, -32768), np.where(h[::-1] >= 0, 32767, -32768)]
    y = _cascade(x)
    assert np.max(np.abs(y)) <= DESIGN["wmax"] + BOUND
    assert np.max(np.abs(y)) > 1.2 * 32768              # the overshoot is real


def test_dc_gain_is_exactly_one_and_stopband_attenuates():
    assert 4 * K.B2 == (1 << K.QC) + K.A21 + K.A22
    assert 2 * K.B1 == (1 << K.QC) + K.A11
    y = _cascade(np.full(300, 12345))
    assert np.all(y == 12345)
    assert DESIGN["resp_q_db"][700] < -35 and abs(DESIGN["resp_q_db"][300] + 3.01) < 0.01


def test_conditioner_equals_median_then_cascade_decimated_for_all_channels():
    rng = np.random.default_rng(5)
    n = 2 * 256 * 3
    raw = rng.integers(-20000, 20000, (n, 13))
    raw[:, 5] = 2000 + rng.integers(-50, 50, n)
    cond = F.Conditioner(256, tuple(range(13)))
    got = {c: [] for c in range(13)}
    windows = 0
    for i in range(n):
        if cond.step([int(v) for v in raw[i]]):
            windows += 1
            for c in range(13):
                o = cond.woff[c]
                got[c].extend(cond.win[o:o + 256])
    assert windows == 3
    for c in range(13):
        ref = np.clip(_cascade(_run_median(raw[:, c])), -32767, 32767)[1::2]
        assert np.array_equal(np.array(got[c]), ref)
        assert cond.last[c] == ref[-1]


def test_rails_are_counted_clamped_and_spikes_removed():
    cond = F.Conditioner(256, (0, 1, 2))
    n = 512
    raw = np.zeros((n, 13), int)
    raw[:, 0] = np.where((np.arange(n) // 20) % 2, 32767, -32768)   # clipping square wave
    raw[100, 1] = 32767                                            # one isolated spike
    raw[:, 2] = -32768                                             # stuck on the rail
    done = [cond.step([int(v) for v in r]) for r in raw]
    assert done.count(True) == 1 and done[-1]
    w = np.array(cond.win)
    assert w.min() >= -32767 and w.max() <= 32767
    assert np.all(w[256:512] == 0)                     # spike removed by the median
    assert np.all(w[512:] == -32767)                   # symmetric saturation
    assert cond.win_satmask == 0b111
    assert cond.win_satcount == n + 1 + n


def test_decimator_and_window_validation():
    d = F.Decimator(2)
    assert [d.step() for _ in range(6)] == [False, True] * 3
    for bad in (128, 300, 4096):
        with pytest.raises(ValueError):
            F.Conditioner(bad)
    with pytest.raises(ValueError):
        F.Conditioner(256, (0, 0))


@pytest.mark.slow
def test_gen_filters_check_passes_on_the_committed_file():
    p = subprocess.run([sys.executable, "-m", "rigloop.cli", "gen", "filters", "--check"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "do not edit" in (TX / "tx_coeffs.py").read_text().splitlines()[0]


def test_gen_filters_check_fails_on_a_tampered_copy(tmp_path, monkeypatch):
    bad = tmp_path / "tx_coeffs.py"
    bad.write_text((TX / "tx_coeffs.py").read_text().replace("B2 = const(1202)", "B2 = const(1203)"))
    monkeypatch.setattr(dsp_design, "target_file", lambda: bad)
    assert dsp_design.do_gen(check=True) == 1
    monkeypatch.setattr(dsp_design, "target_file", lambda: TX / "tx_coeffs.py")
    assert dsp_design.do_gen(check=True) == 0


def test_tx_modules_compile_with_mpy_cross(tmp_path):
    for f in sorted(TX.glob("tx_*.py")):
        n, err = fwcheck.compile_module(f, tmp_path)
        assert n and not err, f"{f}: {err}"
