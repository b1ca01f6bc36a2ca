"""EM short-hop channel across the mud motor: TX gap current -> formation ->
RX gap voltage -> gap amplifier and ADC.  Vectorised numpy, deterministic for a
given seed (one ``numpy.random.Generator``); state (AM phase, delay line, impulse
bursts in flight) carries over between :meth:`EmChannel.process` calls, so a stream
may be cut into blocks anywhere.

Transfer impedance (the documented approximation)
-------------------------------------------------
The TX drives a current ``I`` across its insulating gap; the DAC's full scale
(+-32767) is the peak gap current ``i_peak_a``.  The current leaves the string
below the gap into the formation (resistivity ``rho``, ohm*m).  Treat the injection
as a point electrode on a half space of resistivity rho (the highly conductive
string and borehole above it carry the return far away): the potential at distance
r is ``phi = rho I / (2 pi r)`` and its gradient ``E = rho I / (2 pi r^2)``.  The RX
gap senses the potential difference over its electrode span ``s_rx`` at distance
``L`` (TX-RX spacing, 3-9 m, s_rx << L)::

    dV = k * rho * I * s_rx / (2 pi L^2)        Z_t = dV / I  [ohm]

``k`` (``geom_factor``, default 1) absorbs what the point-source picture leaves out
(leakage along the string, mud, borehole, gap impedances): a real sub differs by a
factor of order 1-10, so calibrate ``k`` against a measurement.  The model keeps the
scaling: proportional to rho, to s_rx and to 1/L^2.  Example: rho = 10 ohm*m,
I = 1 A, s_rx = 0.5 m, L = 6 m: Z_t = 22 mohm, dV = 22 mV.  The path is flat over
the signal band (quasi-static at 2 kHz: the skin depth sqrt(2 rho / (omega mu0)) is
36 m at 10 ohm*m, far beyond L).

Rotation: the gap voltage is modulated by ``1 + m cos(2 pi f_rot t + phi0)`` with
``f_rot = rpm_bit / 60`` (the bit's rotation, passed per block), e.g. the bend of
the motor's housing and the eccentric contact with the borehole wall.

Noise at the RX gap input (volts), then the amplifier and ADC:
- AWGN: physical (``noise_v_rthz``, V/sqrt(Hz), white over 0..fs/2, so
  sigma = e_n sqrt(fs/2)) or by Eb/N0 (``ebn0_db``, per information bit, with the
  code rate): for +-A samples, 4 per symbol, Es = 4 A^2 and N0 = 2 sigma^2 (real
  noise, per sample), so ``sigma = A sqrt(2 / (R 10^(EbN0/10)))``
  (:func:`sigma_for_ebn0`); A is the nominal (un-modulated) signal peak at the RX
  for a DAC amplitude ``ref_dac_amp``.  Preamble, sync and tail are overhead and
  not counted in Eb.
- Impulsive motor noise (Bernoulli-Gaussian): a burst starts at each sample with
  probability ``imp_rate_hz / fs``; it lasts ``imp_len`` samples of Gaussian noise
  with sigma ``imp_sigma_v`` (or ``imp_rel`` times A when that is None).
- Optional integer delay ``delay_samples`` (a multiple of 90 degrees of carrier phase
  plus a timing offset: the RX references are fs/4 sign patterns).
- ADC: ``adc_gain`` counts per volt (or, when None, chosen so that A maps to
  ``adc_target_counts``), rounded to the nearest integer and clipped to int16.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

FS_HZ = 8000.0
DAC_FULL_SCALE = 32767.0


def transfer_impedance(rho_ohm_m: float, spacing_m: float, s_rx_m: float = 0.5,
                       geom_factor: float = 1.0) -> float:
    """Z_t = k rho s_rx / (2 pi L^2) in ohm (gap voltage at the RX per ampere of TX
    gap current).  Raises ValueError for non-positive inputs."""
    if rho_ohm_m <= 0 or spacing_m <= 0 or s_rx_m <= 0 or geom_factor <= 0:
        raise ValueError("rho, spacing, s_rx and geom_factor must be > 0")
    return geom_factor * rho_ohm_m * s_rx_m / (2.0 * math.pi * spacing_m ** 2)


def sigma_for_ebn0(amplitude: float, ebn0_db: float, code_rate: float = 1.0) -> float:
    """Per-sample AWGN sigma (same unit as ``amplitude``, the +-A peak of the BPSK
    samples) that gives ``ebn0_db`` per information bit at ``code_rate``
    (4 samples per symbol): A * sqrt(2 / (R * 10^(EbN0/10)))."""
    if not 0 < code_rate <= 1:
        raise ValueError("code_rate must be in (0, 1]")
    return amplitude * math.sqrt(2.0 / (code_rate * 10.0 ** (ebn0_db / 10.0)))


def ebn0_from_samples(signal: np.ndarray, noise: np.ndarray, code_rate: float = 1.0) -> float:
    """Eb/N0 (dB) measured from a clean signal and the noise that was added:
    Es = 4 mean(s^2), N0 = 2 var(n), Eb = Es / R."""
    es = 4.0 * float(np.mean(np.asarray(signal, float) ** 2))
    n0 = 2.0 * float(np.var(np.asarray(noise, float)))
    return 10.0 * math.log10(es / (code_rate * n0))


@dataclass
class EmChannelParams:
    fs_hz: float = FS_HZ
    rho_ohm_m: float = 10.0          # formation resistivity
    spacing_m: float = 6.0           # TX-RX spacing (3-9 m across the motor)
    s_rx_m: float = 0.5              # RX electrode span
    geom_factor: float = 1.0         # k of the transfer impedance
    i_peak_a: float = 2.0            # TX gap current at DAC full scale
    ref_dac_amp: float = 16384.0     # DAC peak used to define A (Eb/N0 and ADC auto gain)
    am_depth: float = 0.0            # rotation gain modulation depth m (0..1)
    am_phase_rad: float = 0.0
    ebn0_db: Optional[float] = None  # if set: AWGN from Eb/N0 (overrides noise_v_rthz)
    code_rate: float = 1.0           # for ebn0_db: 0.5 for the coded link
    noise_v_rthz: float = 0.0        # physical white noise density at the RX input
    imp_rate_hz: float = 0.0         # motor impulse bursts per second
    imp_len: int = 8                 # samples per burst
    imp_sigma_v: Optional[float] = None
    imp_rel: float = 10.0            # burst sigma relative to A when imp_sigma_v is None
    delay_samples: int = 0
    adc_gain: Optional[float] = None  # counts per volt; None: A -> adc_target_counts
    adc_target_counts: float = 4000.0

    def check(self) -> None:
        if not 0 <= self.am_depth < 1:
            raise ValueError("am_depth must be in [0, 1)")
        if self.delay_samples < 0 or self.imp_len < 1:
            raise ValueError("delay_samples must be >= 0 and imp_len >= 1")
        if self.imp_rate_hz < 0 or self.noise_v_rthz < 0:
            raise ValueError("imp_rate_hz and noise_v_rthz must be >= 0")


class EmChannel:
    """``process(dac, rpm_bit)``: int16 DAC samples in, int16 ADC samples out."""

    def __init__(self, params: EmChannelParams | None = None, seed: int = 0):
        self.p = params or EmChannelParams()
        self.p.check()
        self.rng = np.random.default_rng(seed)
        p = self.p
        self.z_t = transfer_impedance(p.rho_ohm_m, p.spacing_m, p.s_rx_m, p.geom_factor)
        self.volts_per_count = p.i_peak_a / DAC_FULL_SCALE * self.z_t
        self.amp_v = p.ref_dac_amp * self.volts_per_count      # A at the RX gap, volts
        if p.ebn0_db is not None:
            self.sigma_v = sigma_for_ebn0(self.amp_v, p.ebn0_db, p.code_rate)
        else:
            self.sigma_v = p.noise_v_rthz * math.sqrt(p.fs_hz / 2.0)
        self.imp_sigma_v = p.imp_sigma_v if p.imp_sigma_v is not None else p.imp_rel * self.amp_v
        self.adc_gain = p.adc_gain if p.adc_gain is not None else p.adc_target_counts / self.amp_v
        self.t_samples = 0
        self.rot_phase = p.am_phase_rad
        self.delay_buf = np.zeros(p.delay_samples)
        self.imp_left = 0
        self.last_clean_counts: np.ndarray | None = None   # for calibration tests

    def sigma_counts(self) -> float:
        """AWGN sigma at the ADC in counts."""
        return self.sigma_v * self.adc_gain

    def amplitude_counts(self) -> float:
        """Nominal signal peak A at the ADC in counts."""
        return self.amp_v * self.adc_gain

    def process(self, dac: np.ndarray, rpm_bit: float = 0.0) -> np.ndarray:
        p = self.p
        x = np.asarray(dac, dtype=float)
        n = len(x)
        if p.delay_samples:
            xx = np.concatenate([self.delay_buf, x])
            self.delay_buf = xx[n:]
            x = xx[:n]
        v = x * self.volts_per_count
        if p.am_depth:
            w = 2.0 * math.pi * (rpm_bit / 60.0) / p.fs_hz
            ph = self.rot_phase + w * np.arange(n)
            v = v * (1.0 + p.am_depth * np.cos(ph))
            self.rot_phase = float((self.rot_phase + w * n) % (2.0 * math.pi))
        self.last_clean_counts = v * self.adc_gain
        if self.sigma_v > 0:
            v = v + self.rng.normal(0.0, self.sigma_v, n)
        if p.imp_rate_hz > 0:
            v = v + self._impulses(n)
        self.t_samples += n
        c = np.rint(v * self.adc_gain)
        return np.clip(c, -32768, 32767).astype(np.int16)

    def _impulses(self, n: int) -> np.ndarray:
        p = self.p
        L = p.imp_len
        starts = self.rng.random(n) < p.imp_rate_hz / p.fs_hz
        idx = np.flatnonzero(starts)
        cover = np.zeros(n + L + 1, dtype=np.int32)
        np.add.at(cover, idx, 1)
        np.add.at(cover, idx + L, -1)
        mask = np.cumsum(cover)[:n] > 0
        if self.imp_left:
            mask[:min(self.imp_left, n)] = True
        # burst still running past the end of this block
        last = idx[-1] + L - n if len(idx) else 0
        self.imp_left = max(self.imp_left - n, last, 0)
        out = np.zeros(n)
        k = int(mask.sum())
        if k:
            out[mask] = self.rng.normal(0.0, self.imp_sigma_v, k)
        return out
