"""Identification mode of the rig controller: the excitation signals (siggen), the
IdentConfig / IDENT commands, the IdentLog stream, the supervisor staying in
charge, and coverage by the MicroPython parity vectors."""

import numpy as np
import pytest

import rc_codes as C
import siggen
from rigloop.firmware_tools import mp

DT = 0.01


# -------------------------------------------------------------------- siggen
def test_prbs_is_maximum_length_and_balanced():
    g = siggen.SigGen()
    n = 32767 * 2
    g.start(siggen.PRBS, n, 1, 10000)
    bits = np.array([g.next() for _ in range(n)]) > 0
    assert np.array_equal(bits[:32767], bits[32767:])              # period 2**15 - 1 ...
    assert not any(np.array_equal(bits[:200], bits[p:p + 200]) for p in (1, 7, 1000, 16383))
    assert abs(int(bits[:32767].sum()) - 16384) <= 1                # ... with 2**14 ones


def test_prbs_holds_each_bit_for_param_steps():
    g = siggen.SigGen()
    g.start(siggen.PRBS, 700, 7, 10000)
    v = [g.next() for _ in range(700)]
    assert all(len(set(v[i:i + 7])) == 1 for i in range(0, 700, 7))
    assert set(v) == {16384, -16384}


def test_step_after_delay():
    g = siggen.SigGen()
    g.start(siggen.STEP, 50, 20, 10000)
    v = [g.next() for _ in range(55)]
    assert v[:20] == [0] * 20 and v[20:50] == [16384] * 30 and v[50:] == [0] * 5


def test_chirp_sweeps_exponentially_from_f1_over_100_to_f1_with_fades():
    n, f1 = 6000, 5.0
    g = siggen.SigGen()
    g.start(siggen.CHIRP, n, int(f1 * 10), 10000)
    v = np.array([g.next() for _ in range(n)], dtype=float)
    t = np.arange(n) * DT
    # instantaneous frequency from zero crossings in the first and last quarter (fade excluded)
    def freq(a, b):
        s = np.sign(v[a:b])
        return np.sum(s[1:] != s[:-1]) / 2 / ((b - a) * DT)
    T = n * DT
    expect = lambda tt: f1 / 100 * 100 ** (tt / T)                 # noqa: E731
    assert freq(4500, 5400) == pytest.approx(np.mean(expect(t[4500:5400])), rel=0.05)
    assert freq(1200, 2400) == pytest.approx(np.mean(expect(t[1200:2400])), rel=0.15)
    assert np.max(np.abs(v[2000:4000])) > 16000                    # full amplitude in the middle
    assert np.max(np.abs(v[:60])) < 0.2 * 16384 and abs(v[-1]) < 0.05 * 16384   # faded in/out


def test_sine_table_matches_math_sin():
    ph = np.arange(0, 1 << 24, 4099)
    got = np.array([siggen.sin_q14(int(p)) for p in ph])
    assert np.max(np.abs(got - 16384 * np.sin(2 * np.pi * ph / (1 << 24)))) <= 3   # linear interpolation


@pytest.mark.parametrize("kind, n, param", [(3, 100, 1), (siggen.PRBS, 5, 1), (siggen.PRBS, 100, 0),
                                            (siggen.CHIRP, 100, 0), (siggen.CHIRP, 100, 255 * 10)])
def test_bad_settings_raise(kind, n, param):
    with pytest.raises(ValueError):
        siggen.SigGen().start(kind, n, param, 10000 if param < 300 else 100000)


# ------------------------------------------------------------- controller
def _drilling(rig):
    rig.send("DrillPlan", TargetDepth=0.2)
    assert rig.command("ARM")["AckResult"] == C.ACK_OK
    assert rig.command("START_AUTO")["AckResult"] == C.ACK_OK
    for _ in range(6000):
        rig.run(DT)
        if rig.ctrl.seq == C.SEQ_DRILL and rig.ctrl.wob_sp_r == rig.ctrl.wob_sp:
            break
    assert rig.ctrl.seq == C.SEQ_DRILL
    rig.run(2.0)


def _config(rig, **kw):
    sig = dict(IdentSignal="PRBS", IdentLoop="P_WOB", IdentAmp=0.0005, IdentDuration=3.0, IdentParam=5,
               IdentKp=1e-4)
    sig.update(kw)
    rig.send("IdentConfig", **sig)
    return rig._collect_acks()


def test_ident_refused_off_bottom_and_out_of_range(rig):
    assert _config(rig)["AckResult"] == C.ACK_OK
    assert rig.command("IDENT")["AckResult"] == C.ACK_BAD_STATE           # not drilling
    assert _config(rig, IdentAmp=0.05)["AckResult"] == C.ACK_OUT_OF_RANGE  # above vel_max
    assert _config(rig, IdentDuration=0.05)["AckResult"] == C.ACK_OUT_OF_RANGE
    assert _config(rig, IdentKp=0.0)["AckResult"] == C.ACK_OUT_OF_RANGE


def test_ident_run_logs_every_step_and_returns_to_drilling(rig):
    _drilling(rig)
    assert _config(rig)["AckResult"] == C.ACK_OK
    assert rig.command("IDENT")["AckResult"] == C.ACK_OK
    logs = []
    for _ in range(320):
        rig.step()
        rig.physics()
        if rig.ctrl.seq == C.SEQ_IDENT or rig.ctrl.id_step:
            if "IdentLog" in rig.out and rig.out["IdentLog"]["IdentStep"] not in [x["IdentStep"] for x in logs]:
                logs.append(dict(rig.out["IdentLog"]))
    assert rig.ctrl.seq == C.SEQ_DRILL and rig.ctrl.state == C.DRILLING
    steps = [x["IdentStep"] for x in logs]
    assert steps == list(range(1, 301))                                    # 3 s at 100 Hz, none lost
    u = np.array([x["IdentU"] for x in logs])
    y = np.array([x["IdentY"] for x in logs])
    assert np.std(np.diff(u)) > 1e-4                                       # the PRBS is in the command
    assert abs(np.mean(y) - 150.0) < 30.0                                  # the P loop holds the WOB


def test_ident_stop_and_supervisor_stays_in_charge(rig):
    _drilling(rig)
    _config(rig, IdentDuration=20.0)
    assert rig.command("IDENT")["AckResult"] == C.ACK_OK
    rig.run(0.5)
    assert rig.command("IDENT_STOP")["AckResult"] == C.ACK_OK
    assert rig.ctrl.seq == C.SEQ_DRILL
    assert rig.command("IDENT")["AckResult"] == C.ACK_OK
    rig.run(0.3)
    rig.torque_override = None
    # torque above the trip during the run: the supervisor holds the rig as always
    rig.step()
    rig.torque_nm = 3.5
    for _ in range(2):                 # the trip needs two samples in a row above it
        rig.sensors()
        rig.ctrl.step(rig.dt_us)
        rig.k += 1                     # the next frames' sequence counters advance (a repeat is stale)
    assert rig.ctrl.state == C.HOLD and rig.ctrl.fault_mask & (1 << (C.F_TORQUE_LIMIT - 1))


def test_parity_vectors_cover_the_ident_mode():
    r = mp.run_cpython("rig_controller", "import rc_conformance\nrc_conformance.run(900, False)\n")
    seqs = {int(line.split()[4]) for line in r.stdout.splitlines()}
    assert C.SEQ_IDENT in seqs and C.SEQ_DRILL in seqs


def test_long_chirp_allocation_free_on_micropython_and_slow_chirp_refused():
    script = r"""
import micropython, siggen
g = siggen.SigGen()
g.start(siggen.CHIRP, 6000, 50, 10000)
def run():
    micropython.heap_lock()
    try:
        for i in range(6000):
            g.next()
    finally:
        micropython.heap_unlock()
try:
    run(); print("ok", g.k)
except MemoryError:
    print("alloc", g.k)
try:
    g.start(siggen.CHIRP, 65535, 1, 10000); print("accepted")
except ValueError:
    print("refused")
"""
    r = mp.run_micropython("rig_controller", script)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["ok", "6000", "refused"]


def test_ident_settings_are_guarded(rig):
    assert _config(rig, IdentKp=0.00127)["AckResult"] == C.ACK_OK                 # the DBC's top value
    assert rig.ctrl.set_ident(1, 1, 500, 300, 5, 40000) == C.ACK_OUT_OF_RANGE      # mantissa >= 2**15
    _drilling(rig)
    assert _config(rig)["AckResult"] == C.ACK_OK
    assert rig.command("IDENT")["AckResult"] == C.ACK_OK
    amp = rig.ctrl.id_amp
    assert _config(rig, IdentAmp=0.002)["AckResult"] == C.ACK_BAD_STATE            # a run keeps its settings
    assert rig.ctrl.id_amp == amp
