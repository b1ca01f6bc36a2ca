"""Short-hop modem: sh_phy layout, tx_modem Modulator, rx_demod Demodulator
(phase, timing, mid-frame start, back to back, truncation, silence, noise, impulses,
rotation AM), BER against theory, and the MicroPython parity / heap runs."""
import math
from array import array

import numpy as np
import pytest

from rigloop.downhole import link_ber as link_cmd
from rigloop.firmware_tools import mp
from rigloop.firmware_tools import paths
from rigloop_hil import emchannel as em

phy = paths.firmware_module("sh_phy", "shorthop_rx")
txm = paths.firmware_module("tx_modem", "shorthop_tx")
rxd = paths.firmware_module("rx_demod", "shorthop_rx")
conv = paths.firmware_module("conv", "shorthop_rx")


def rblock(rng):
    return rng.integers(0, 256, 40, dtype=np.uint8).tobytes()


def burst_bits(blk, coded=True):
    s = bytearray(phy.MAX_BURST_SYMS)
    n = phy.build_burst(blk, coded, s)
    return np.frombuffer(bytes(s[:n]), np.uint8).astype(int)


def synth(blk, coded=True, amp=4000.0, phase_deg=0.0):
    """Burst with a true carrier phase offset (no ISI): A*d*sqrt(2)*cos(pi n/2 + pi/4 + phi)."""
    d = 1 - 2 * burst_bits(blk, coded)
    n = np.arange(4 * len(d))
    return amp * np.repeat(d, 4) * math.sqrt(2) * np.cos(np.pi * n / 2 + np.pi / 4 + math.radians(phase_deg))


def to_adc(x):
    return np.clip(np.rint(x), -32768, 32767).astype(int).tolist()


def demod_all(samples, coded=True, dem=None):
    dem = dem or rxd.Demodulator(coded)
    out = []
    i = 0
    while i < len(samples):
        i += dem.push_block(samples, i, len(samples) - i)
        if dem.ready:
            out.append((i - 1, bytes(dem.block), dem.corrections))
            dem.ack()
    return out, dem


# ---------------- sh_phy and the modulator ----------------

def test_header_layout_and_constants():
    h = phy.HEADER
    assert list(h[:32]) == [i & 1 for i in range(32)]
    assert int("".join(map(str, h[32:])), 2) == 0x1ACFFC1D
    assert phy.CODED_SYMS == (320 + 6) * 2 == 652 and phy.UNCODED_SYMS == 320
    assert phy.FS_MODEM_HZ // phy.SPS == phy.BAUD == 2000 and phy.CARRIER_HZ * 4 == phy.FS_MODEM_HZ
    assert phy.IREF == (1, -1, -1, 1) and phy.QREF == (1, 1, -1, -1)


def test_modulator_waveform_idle_and_busy():
    rng = np.random.default_rng(1)
    blk = rblock(rng)
    m = txm.Modulator(12000)
    assert m.idle() and not m.busy()
    buf = array("h", [7] * 1000)
    assert m.fill(buf, 1000) == 0 and not any(buf)
    assert m.send(blk, True)
    assert not m.send(blk, True)          # one burst at a time
    out = []
    while True:
        k = m.fill(buf, 1000)
        out.extend(buf[:k])
        if k < 1000:
            assert not any(buf[k:1000])
            break
    assert m.idle() and len(out) == 4 * 716
    d = 1 - 2 * burst_bits(blk, True)
    ref = (np.repeat(d, 4) * np.tile(phy.IREF, 716) * 12000)
    assert np.array_equal(np.array(out), ref)
    assert np.allclose(synth(blk, True, 12000.0), ref)   # the phase-0 synthesis is the modulator
    m.set_amplitude(99999)
    assert m.amp == 32767
    assert m.send(blk, False)
    assert m.fill(array("h", [0] * 2000), 2000) == 4 * 384


# ---------------- the demodulator ----------------

@pytest.mark.parametrize("coded", [True, False])
def test_any_carrier_phase_and_timing(coded):
    rng = np.random.default_rng(2)
    for phase in (0, 37, 90, 135, 200, 301):
        for lead in (100, 101, 102, 103):
            blk = rblock(rng)
            x = np.concatenate([np.zeros(lead), synth(blk, coded, 3000.0, phase), np.zeros(50)])
            x += rng.normal(0, 300, len(x))
            frames, dem = demod_all(to_adc(x), coded)
            assert [f[1] for f in frames] == [blk], (phase, lead)
            assert dem.syncs == 1 and dem.sync_rho_q8 > 200


def test_start_mid_frame_back_to_back_and_truncated():
    rng = np.random.default_rng(3)
    b = [rblock(rng) for _ in range(5)]
    parts = [synth(b[0])[1500:],                # receiver started mid-frame
             synth(b[1]), synth(b[2]),           # back to back, no gap
             synth(b[3])[:1800],                 # truncated (TX reset), then the next at once
             np.zeros(300), synth(b[4]), np.zeros(40)]
    x = np.concatenate(parts)
    x += rng.normal(0, 800, len(x))
    frames, dem = demod_all(to_adc(x))
    got = [f[1] for f in frames]
    assert b[1] in got and b[2] in got and b[4] in got
    assert b[0] not in got
    assert got.index(b[1]) < got.index(b[2]) < got.index(b[4])
    # the truncated one is either abandoned (lost lock) or delivered as garbage for the CRC
    assert len(frames) <= 4 and dem.frames == len(frames)


def test_silence_and_noise_give_no_frames():
    dem = rxd.Demodulator(True)
    z = [0] * 8000
    for _ in range(10):                        # 10 s of silence
        assert demod_all(z, dem=dem)[0] == []
    rng = np.random.default_rng(4)
    for _ in range(10):                        # 10 s of Gaussian noise, sigma 3000 counts
        assert demod_all(to_adc(rng.normal(0, 3000, 8000)), dem=dem)[0] == []
    assert dem.syncs == 0 and dem.frames == 0
    dem = rxd.Demodulator(True)                # 10 s of impulsive noise alone
    ch = em.EmChannel(em.EmChannelParams(imp_rate_hz=50.0, imp_sigma_v=0.05, adc_gain=2e5,
                                         noise_v_rthz=2e-6), seed=5)
    for _ in range(10):
        assert demod_all(ch.process(np.zeros(8000, np.int16)).tolist(), dem=dem)[0] == []
    assert dem.syncs == 0


def _link(ebn0, coded, frames, seed, **kw):
    return link_cmd.run_ber(ebn0, coded, 320 * frames, seed, progress=False, **kw)


@pytest.mark.slow
def test_uncoded_ber_matches_bpsk_theory():
    r = _link(4.0, False, 250, 11)            # 80 000 bits, theory 1.25e-2: ~1000 errors
    assert r["frames_lost"] == 0 and r["false_frames"] == 0
    th = r["theory_ber"]
    assert th == pytest.approx(0.5 * math.erfc(math.sqrt(10 ** 0.4)))
    # binomial sigma of the count is sqrt(1000) ~ 3.2 %: 4.5 sigma = 14 %, plus 6 % for
    # the receiver's estimation loss (decision-directed phase/amplitude, ~0.1 dB)
    assert 0.9 < r["ber"] / th < 1.2, r


@pytest.mark.slow
def test_coded_link_with_impulses_and_rotation_am():
    # 20 bursts/s of 8 samples at 10x the signal: a frame (0.36 s) meets ~7 of them,
    # a header (32 ms) one in two; without the blanker 26 of these 120 were lost
    r = _link(6.0, True, 120, 12, imp_rate_hz=20.0, imp_rel=10.0)
    assert r["frames_lost"] == 0 and r["frame_errors"] <= 3, r
    r = _link(6.0, True, 120, 13, imp_rate_hz=20.0, imp_rel=10.0, am_depth=0.3, rpm=240.0)
    # measured 14/120: impulse residue under the blanking threshold (4x mean |sample|)
    # meets the faded symbols; a bound, not a target
    assert r["frames_lost"] <= 1 and r["frame_errors"] <= 24, r
    r = _link(6.0, True, 60, 13, am_depth=0.3, rpm=240.0)
    assert r["frame_errors"] <= 1, r
    # depth 0.5: the troughs (Eb/N0 - 6 dB) limit the link, not the tracking
    r = _link(10.0, True, 60, 15, am_depth=0.5, rpm=240.0)
    assert r["frame_errors"] == 0 and r["lost_lock"] == 0, r
    r = _link(8.0, True, 60, 14, delay=3)
    assert r["frame_errors"] == 0 and r["coding_gain_is_lower_bound"], r


# ---------------- MicroPython: parity and heap ----------------

RX_SCRIPT = r"""
import gc
try:
    import micropython
    MP = True
except ImportError:
    MP = False
from array import array
import rx_demod, sh_phy, conv
seed = 12345
def rnd():
    global seed
    seed = (seed * 1103515245 + 12345) & 0x3FFFFFFF
    return seed >> 14
def noise():   # sum of 4 uniforms: roughly Gaussian, sigma ~2365 counts
    return ((rnd() & 4095) + (rnd() & 4095) + (rnd() & 4095) + (rnd() & 4095)) - 8190
heap = 0
locked_ok = True
for coded in (True, False):
    blk = bytearray(40)
    for i in range(40):
        blk[i] = rnd() & 255
    syms = bytearray(sh_phy.MAX_BURST_SYMS)
    ns = sh_phy.build_burst(blk, coded, syms)
    n = 4 * ns
    total = n + 700
    adc = array('h', [0] * total)
    amp = 3000 if coded else 5000
    for i in range(total):
        j = i - 300
        x = 0
        if 0 <= j < n:
            x = (-amp if syms[j >> 2] else amp) * sh_phy.IREF[j & 3]
        adc[i] = x + noise()
    dem = rx_demod.Demodulator(coded)
    if MP:
        gc.collect(); gc.disable(); a0 = gc.mem_alloc(); micropython.heap_lock()
    try:
        i = 0
        while i < total:
            i += dem.push_block(adc, i, total - i)
    except MemoryError:
        locked_ok = False
    if MP:
        micropython.heap_unlock(); heap += gc.mem_alloc() - a0; gc.enable()
    print(coded, dem.ready, dem.syncs, dem.frames, dem.lost_lock, dem.corrections, dem.metric,
          dem.sync_rho_q8, dem.timing_phase, dem.sabs, dem.ssq, bytes(dem.block) == bytes(blk))
    print(" ".join(str(v) for v in dem.soft[:dem.nsym]))
    print(bytes(dem.block).hex())
# the Viterbi decoder alone, on the last coded soft symbols, perturbed
vit = conv.Viterbi(320)
soft = array('b', [0] * 652)
for i in range(652):
    soft[i] = ((rnd() & 255) - 128) // 2 + (40 if i % 3 else -40)
out = bytearray(40)
if MP:
    gc.collect(); gc.disable(); a0 = gc.mem_alloc(); micropython.heap_lock()
try:
    c = vit.decode(soft, 0, out)
except MemoryError:
    locked_ok = False
if MP:
    micropython.heap_unlock(); heap += gc.mem_alloc() - a0; gc.enable()
print(c, vit.metric, bytes(out).hex())
print("HEAP", heap, locked_ok)
"""

TX_SCRIPT = r"""
import gc
try:
    import micropython
    MP = True
except ImportError:
    MP = False
from array import array
import tx_modem
blk = bytearray(40)
for i in range(40):
    blk[i] = (i * 37 + 11) & 255
m = tx_modem.Modulator(20000)
buf = array('h', [0] * 256)
st = array('i', [0, 0])      # results: samples with signal, digest (locals only under the lock)
def run(coded):
    m.send(blk, coded)
    acc = 0
    k = 0
    while True:
        u = m.fill(buf, 256)
        for i in range(256):
            acc = (acc * 31 + buf[i] + k) & 0xFFFFFF
        k += u
        if u < 256:
            break
    st[0] = k
    st[1] = acc
heap = 0
ok = True
for coded in (True, False):
    if MP:
        gc.collect(); gc.disable(); a0 = gc.mem_alloc(); micropython.heap_lock()
    try:
        run(coded)
    except MemoryError:
        ok = False
    if MP:
        micropython.heap_unlock(); heap += gc.mem_alloc() - a0; gc.enable()
    print(coded, st[0], st[1])
print("HEAP", heap, ok)
"""


@pytest.mark.micropython
def test_rx_bit_identical_on_micropython_and_allocation_free():
    a = mp.run_micropython("shorthop_rx", RX_SCRIPT)
    b = mp.run_cpython("shorthop_rx", RX_SCRIPT)
    assert a.returncode == 0, a.stderr
    assert b.returncode == 0, b.stderr
    assert a.stdout == b.stdout
    lines = a.stdout.splitlines()
    assert lines[-1] == "HEAP 0 True"
    coded = lines[0].split()
    # the coded frame was found, decoded right, and the decoder had work to do
    assert coded[0] == "True" and coded[1] == "True" and coded[-1] == "True"
    assert int(coded[5]) > 2
    assert lines[3].split()[-1] == "True"          # the uncoded frame too


@pytest.mark.micropython
def test_tx_bit_identical_on_micropython_and_allocation_free():
    a = mp.run_micropython("shorthop_tx", TX_SCRIPT)
    b = mp.run_cpython("shorthop_tx", TX_SCRIPT)
    assert a.returncode == 0, a.stderr
    assert a.stdout == b.stdout
    lines = a.stdout.splitlines()
    assert lines[0].split()[1] == str(4 * 716) and lines[1].split()[1] == str(4 * 384)
    assert lines[-1] == "HEAP 0 True"


def test_heap_check_would_see_an_allocation():
    """Control: the same harness reports a non-zero count when the code allocates."""
    s = RX_SCRIPT.replace("i += dem.push_block(adc, i, total - i)",
                          "i += dem.push_block(adc, i, total - i); dem.tmp = [i]")
    a = mp.run_micropython("shorthop_rx", s)
    assert "HEAP 0 True" not in a.stdout
