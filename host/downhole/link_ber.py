"""rigloop link: the short-hop physical layer end to end on the host.

``rigloop link ber`` sends random 40-byte blocks through the firmware's BPSK
modulator (firmware/shorthop_tx/tx_modem.py), the EM channel model
(hil/emchannel.py: pure AWGN at the requested Eb/N0 unless impulses / rotation AM /
delay are asked for) and the firmware's demodulator and Viterbi decoder
(firmware/shorthop_rx/rx_demod.py, firmware/lib/conv.py), and counts errors.

Eb/N0 is per information bit (320 per block): coded Es/N0 = Eb/N0 - 3.01 dB; the
64 header symbols and the 6 tail bits are overhead, not counted.
theory_ber is uncoded coherent BPSK, Q(sqrt(2 Eb/N0)).  ber counts the bit errors
of the delivered frames; frames the receiver did not find at all are
``frames_lost`` (they count as frame errors in ``fer``, and ``ber_with_lost`` counts
their bits as half wrong).

coding_gain_db (--coded): the Eb/N0 at which uncoded BPSK theory has the measured
coded BER, minus the Eb/N0 of the run.  With no bit errors the measured BER is
replaced by its 95 % upper bound 3/bits and the gain is a lower bound
(``coding_gain_is_lower_bound``).

examples:
  rigloop link ber --ebn0 6 --bits 400000 --seed 7 --json
  rigloop link ber --ebn0 4.5 --coded --bits 1000000
  rigloop link ber --ebn0 5 --coded --imp-rate 20 --am-depth 0.3 --rpm 180
"""
from __future__ import annotations

import math
import sys
import time
from array import array

import numpy as np

from rigloop.firmware_tools import paths

BLOCK_BITS = 320
GAP_SAMPLES = 32          # idle samples between bursts (plus 0..3 at random)
CHUNK_FRAMES = 32
# K=7 (171,133) information-weight spectrum for the union bound (d = 10, 12, ...)
_BETA = ((10, 36), (12, 211), (14, 1404), (16, 11633), (18, 77433))


def qfunc(x: float) -> float:
    return 0.5 * math.erfc(x / math.sqrt(2.0))


def bpsk_ber(ebn0_db: float) -> float:
    """Coherent BPSK in AWGN: Q(sqrt(2 Eb/N0))."""
    return qfunc(math.sqrt(2.0 * 10.0 ** (ebn0_db / 10.0)))


def coded_union_bound(ebn0_db: float) -> float:
    """Soft-decision union bound of the K=7 r=1/2 code: sum beta_d Q(sqrt(2 d R Eb/N0))."""
    g = 10.0 ** (ebn0_db / 10.0)
    return min(0.5, sum(b * qfunc(math.sqrt(2.0 * d * 0.5 * g)) for d, b in _BETA))


def bpsk_ebn0_for_ber(ber: float) -> float:
    """Inverse of :func:`bpsk_ber` (dB)."""
    from scipy.special import erfcinv
    x = float(erfcinv(2.0 * ber))
    return 10.0 * math.log10(x * x)


def run_ber(ebn0_db: float, coded: bool, bits: int, seed: int, imp_rate_hz: float = 0.0,
            imp_rel: float = 10.0, am_depth: float = 0.0, rpm: float = 0.0, delay: int = 0,
            progress: bool = True) -> dict:
    """Run the link; returns the report dictionary (see the module doc)."""
    from rigloop_hil.emchannel import EmChannel, EmChannelParams

    rng = np.random.default_rng(seed)
    prm = EmChannelParams(ebn0_db=ebn0_db, code_rate=0.5 if coded else 1.0, imp_rate_hz=imp_rate_hz,
                          imp_rel=imp_rel, am_depth=am_depth, delay_samples=delay)
    ch = EmChannel(prm, seed=seed + 1)
    nfr = (bits + BLOCK_BITS - 1) // BLOCK_BITS
    t0 = time.perf_counter()
    sent, got, samples, dem = _transmit_and_receive(ch, coded, nfr, delay, rpm, rng, progress,
                                                    f"link ber {ebn0_db:g} dB")
    elapsed = time.perf_counter() - t0
    m = _match_frames(sent, got)
    return _report(ebn0_db, coded, nfr, m, dem, ch, imp_rate_hz, imp_rel, am_depth, rpm, delay, seed,
                   elapsed, samples)


def _transmit_and_receive(ch, coded: bool, nfr: int, delay: int, rpm: float, rng, progress: bool,
                          desc: str) -> tuple:
    """Send ``nfr`` random 40-byte blocks through the firmware modulator, the channel and
    the firmware demodulator, CHUNK_FRAMES at a time.  Returns ``(sent, got, samples,
    demodulator)``: ``sent`` maps the RX sample index at which each block should complete
    to the block, ``got`` lists ``(sample index, block, FEC corrections, Es/N0 dB)`` of
    every block the demodulator delivered, ``samples`` the ADC samples received."""
    from tqdm import tqdm

    tx = paths.firmware_module("tx_modem", "shorthop_tx")
    rx = paths.firmware_module("rx_demod", "shorthop_rx")
    phy = paths.firmware_module("sh_phy", "shorthop_rx")
    mod = tx.Modulator()
    dem = rx.Demodulator(coded)
    burst = 4 * (phy.BURST_SYMS_CODED if coded else phy.BURST_SYMS_UNCODED)
    dac = array("h", [0] * (burst + GAP_SAMPLES + 4))
    sent: dict[int, bytes] = {}      # expected completing sample (global, RX side) -> block
    got: list[tuple[int, bytes, int, float]] = []
    t_tx = 0                         # global sample index of the DAC stream
    t_rx = 0
    lead = 200
    bar = tqdm(total=nfr, unit="frame", file=sys.stderr, disable=not progress or None, desc=desc)
    done = 0
    first = True
    while done < nfr:
        k = min(CHUNK_FRAMES, nfr - done)
        parts = []
        if first:
            parts.append(np.zeros(lead, np.int16))
            t_tx += lead
            first = False
        blocks = rng.integers(0, 256, (k, 40), dtype=np.uint8)
        for f in range(k):
            blk = blocks[f].tobytes()
            mod.send(blk, coded)
            gap = GAP_SAMPLES + int(rng.integers(0, 4))
            n = burst + gap
            mod.fill(dac, n)
            parts.append(np.frombuffer(dac, dtype=np.int16, count=n).copy())
            sent[t_tx + burst - 1 + delay] = blk
            t_tx += n
        done += k
        if done >= nfr:
            parts.append(np.zeros(400, np.int16))
            t_tx += 400
        adc = ch.process(np.concatenate(parts), rpm).tolist()
        i = 0
        m = len(adc)
        while i < m:
            i += dem.push_block(adc, i, m - i)
            if dem.ready:
                got.append((t_rx + i - 1, bytes(dem.block), dem.corrections, dem.esn0_db()))
                dem.ack()
        t_rx += m
        bar.update(k)
    bar.close()
    return sent, got, t_rx, dem


def _match_frames(sent: dict, got: list) -> dict:
    """Pair each delivered block with the sent block completing within 6 samples of it
    (each sent block at most once) and count the bit errors.  A delivered block with no
    partner is a false frame."""
    bit_err = 0
    frame_bad = 0
    delivered = 0
    false_frames = 0
    corr = []
    esn0 = []
    matched = set()
    for t, blk, c, es in got:
        key = None
        for dt in range(-6, 7):
            if t + dt in sent and t + dt not in matched:
                key = t + dt
                break
        if key is None:
            false_frames += 1
            continue
        matched.add(key)
        e = int(np.unpackbits(np.frombuffer(blk, np.uint8) ^ np.frombuffer(sent[key], np.uint8)).sum())
        bit_err += e
        frame_bad += e > 0
        delivered += 1
        corr.append(c)
        esn0.append(es)
    return {"bit_errors": bit_err, "frame_bad": frame_bad, "delivered": delivered,
            "false_frames": false_frames, "corrections": corr, "esn0": esn0}


def _report(ebn0_db: float, coded: bool, nfr: int, m: dict, dem, ch, imp_rate_hz: float, imp_rel: float,
            am_depth: float, rpm: float, delay: int, seed: int, elapsed: float, samples: int) -> dict:
    """The report dictionary of the module doc from the matched frames."""
    bit_err, frame_bad, delivered = m["bit_errors"], m["frame_bad"], m["delivered"]
    corr, esn0 = m["corrections"], m["esn0"]
    lost = nfr - delivered
    bits_sent = nfr * BLOCK_BITS
    bits_del = delivered * BLOCK_BITS
    ber = bit_err / bits_del if bits_del else 0.5
    rep = {
        "ebn0_db": ebn0_db,
        "coded": coded,
        "bits": bits_sent,
        "bits_delivered": bits_del,
        "bit_errors": bit_err,
        "ber": ber,
        "ber_with_lost": (bit_err + 0.5 * lost * BLOCK_BITS) / bits_sent,
        "theory_ber": bpsk_ber(ebn0_db),
        "frames": nfr,
        "frame_errors": frame_bad + lost,
        "fer": (frame_bad + lost) / nfr,
        "frames_lost": lost,
        "false_frames": m["false_frames"],
        "syncs": dem.syncs,
        "lost_lock": dem.lost_lock,
        "esn0_db_theory": ebn0_db + (10 * math.log10(0.5) if coded else 0.0),
        "esn0_db_estimated": float(np.mean(esn0)) if esn0 else None,
        "modulation": "BPSK, fs/4 carrier (2 kHz) at 8 kHz, 2000 baud, 4 samples/symbol, rectangular; "
                      "32-symbol preamble + 32-bit sync; " +
                      ("K=7 r=1/2 (171,133) soft Viterbi" if coded else "uncoded"),
        "channel": {"awgn": True, "imp_rate_hz": imp_rate_hz, "imp_rel": imp_rel, "am_depth": am_depth,
                    "rpm_bit": rpm, "delay_samples": delay,
                    "adc_amplitude_counts": round(ch.amplitude_counts(), 1),
                    "adc_sigma_counts": round(ch.sigma_counts(), 1)},
        "seed": seed,
        "elapsed_s": round(elapsed, 2),
        "samples": samples,
    }
    if coded:
        rep["theory_ber_uncoded"] = rep["theory_ber"]
        rep["theory_ber_coded_union_bound"] = coded_union_bound(ebn0_db)
        rep["fec_corrections_mean"] = float(np.mean(corr)) if corr else None
        lb = bit_err == 0
        b = ber if not lb else (3.0 / bits_del if bits_del else 0.5)
        rep["coding_gain_db"] = round(bpsk_ebn0_for_ber(min(b, 0.49)) - ebn0_db, 2)
        rep["coding_gain_is_lower_bound"] = lb
    return rep
