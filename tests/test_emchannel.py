"""EM short-hop channel model (hil/emchannel.py): attenuation formula, noise
calibration, rotation AM, impulses, delay, ADC, determinism."""
import math

import numpy as np
import pytest

from rigloop_hil import emchannel as em


def bpsk_dac(nsym, amp=16384, seed=0):
    b = np.random.default_rng(seed).integers(0, 2, nsym)
    return (np.repeat(1 - 2 * b, 4) * np.tile([1, -1, -1, 1], nsym) * amp).astype(np.int16)


def test_transfer_impedance_formula_and_scaling():
    z = em.transfer_impedance(10.0, 6.0, 0.5)
    assert z == pytest.approx(10.0 * 0.5 / (2 * math.pi * 36.0))
    assert z == pytest.approx(0.0221, rel=1e-2)
    assert em.transfer_impedance(10.0, 3.0, 0.5) == pytest.approx(4 * z)      # 1/L^2
    assert em.transfer_impedance(100.0, 6.0, 0.5) == pytest.approx(10 * z)    # rho
    assert em.transfer_impedance(10.0, 6.0, 1.0, geom_factor=3.0) == pytest.approx(6 * z)
    with pytest.raises(ValueError):
        em.transfer_impedance(0.0, 6.0)


def test_noiseless_gain_is_the_physical_chain():
    p = em.EmChannelParams(rho_ohm_m=20.0, spacing_m=4.0, s_rx_m=0.5, i_peak_a=1.5, adc_gain=2.0e5)
    ch = em.EmChannel(p, seed=1)
    dac = bpsk_dac(100)
    y = ch.process(dac)
    v_per_count = 1.5 / 32767 * em.transfer_impedance(20.0, 4.0, 0.5)
    assert np.array_equal(y, np.rint(dac * v_per_count * 2.0e5).astype(np.int16))
    # auto gain: the reference DAC amplitude maps to adc_target_counts
    ch = em.EmChannel(em.EmChannelParams(adc_target_counts=3000.0), seed=1)
    assert np.abs(ch.process(bpsk_dac(50))).max() == 3000
    assert ch.amplitude_counts() == pytest.approx(3000.0)


@pytest.mark.parametrize("ebn0,rate", [(0.0, 1.0), (6.0, 1.0), (4.5, 0.5), (10.0, 0.5)])
def test_noise_calibration_matches_requested_ebn0(ebn0, rate):
    ch = em.EmChannel(em.EmChannelParams(ebn0_db=ebn0, code_rate=rate), seed=3)
    dac = bpsk_dac(50000)
    y = ch.process(dac).astype(float)
    clean = ch.last_clean_counts
    meas = em.ebn0_from_samples(clean, y - clean, rate)
    assert abs(meas - ebn0) < 0.2
    assert ch.sigma_counts() == pytest.approx(em.sigma_for_ebn0(4000.0, ebn0, rate))


def test_noise_density_mode():
    e_n = 20e-6   # V/sqrt(Hz)
    ch = em.EmChannel(em.EmChannelParams(noise_v_rthz=e_n), seed=4)
    y = ch.process(np.zeros(200000, np.int16)).astype(float)
    assert np.std(y) == pytest.approx(e_n * math.sqrt(4000.0) * ch.adc_gain, rel=0.01)


def test_rotation_am_envelope_and_block_continuity():
    p = em.EmChannelParams(am_depth=0.4)
    dac = np.full(16000, 16384, np.int16)
    y1 = em.EmChannel(p, seed=0).process(dac, rpm_bit=120.0).astype(float)
    t = np.arange(16000) / 8000.0
    assert np.allclose(y1, 4000 * (1 + 0.4 * np.cos(2 * np.pi * 2.0 * t)), atol=0.51)
    ch = em.EmChannel(p, seed=0)
    y2 = np.concatenate([ch.process(dac[:5001], 120.0), ch.process(dac[5001:], 120.0)])
    assert np.array_equal(y1, y2)


def test_deterministic_per_seed_and_blocks_with_noise_and_impulses():
    p = em.EmChannelParams(ebn0_db=5.0, imp_rate_hz=50.0, delay_samples=3)
    dac = bpsk_dac(4000)
    a = em.EmChannel(p, seed=9).process(dac)
    b = em.EmChannel(p, seed=9).process(dac)
    c = em.EmChannel(p, seed=10).process(dac)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_impulse_rate_and_bursts_across_blocks():
    p = em.EmChannelParams(imp_rate_hz=40.0, imp_len=8, imp_sigma_v=1.0, adc_gain=1000.0)
    ch = em.EmChannel(p, seed=5)
    y = np.concatenate([ch.process(np.zeros(777, np.int16)) for _ in range(1030)])   # 100 s
    hit = y != 0
    frac = hit.mean()
    # expected fraction 1 - exp(-rate * len / fs) = 0.0392; +-5 sigma of ~4000 bursts
    assert frac == pytest.approx(1 - math.exp(-40 * 8 / 8000), rel=0.1)
    # bursts are runs of about 8 samples (a zero-valued sample inside a burst is rare)
    starts = np.flatnonzero(hit[1:] & ~hit[:-1])
    assert 3300 < len(starts) < 4600
    assert np.std(y[hit].astype(float)) == pytest.approx(1000.0, rel=0.05)   # 1 V * 1000 counts/V


def test_delay_and_clipping():
    dac = bpsk_dac(100)
    ch = em.EmChannel(em.EmChannelParams(delay_samples=5), seed=0)
    y = np.concatenate([ch.process(dac[:33]), ch.process(dac[33:])])
    ref = em.EmChannel(em.EmChannelParams(), seed=0).process(dac)
    assert np.array_equal(y[5:], ref[:-5]) and not y[:5].any()
    ch = em.EmChannel(em.EmChannelParams(adc_target_counts=30000.0, ebn0_db=-5.0), seed=0)
    y = ch.process(bpsk_dac(2000))
    assert y.max() == 32767 and y.min() == -32768


def test_bad_params_refused():
    with pytest.raises(ValueError):
        em.EmChannel(em.EmChannelParams(am_depth=1.2))
    with pytest.raises(ValueError):
        em.sigma_for_ebn0(1.0, 3.0, code_rate=0.0)
