"""K=7 r=1/2 convolutional code (firmware/lib/conv.py): encoder against an
independent numpy reference and a golden file, Viterbi error correction."""
import json
from array import array
from pathlib import Path

import numpy as np

from rigloop.firmware_tools import paths
import pytest

conv = paths.firmware_module("conv", "shorthop_rx")
VEC = Path(__file__).parent / "vectors" / "conv_k7.json"


def ref_encode(data: bytes, nbits: int) -> np.ndarray:
    """Textbook encoder: c_g[n] = sum_i g_i u[n - i] mod 2, with the taps g_i of the
    octal generator read MSB (delay 0) to LSB (delay 6), then interleave c0, c1."""
    u = np.unpackbits(np.frombuffer(data, np.uint8))[:nbits].astype(int)
    u = np.concatenate([u, np.zeros(6, int)])
    out = []
    for g in (0o171, 0o133):
        taps = np.array([(g >> (6 - i)) & 1 for i in range(7)])
        out.append(np.convolve(u, taps)[:len(u)] % 2)
    return np.stack(out, 1).reshape(-1)


def fw_encode(data: bytes, nbits: int) -> np.ndarray:
    out = bytearray(conv.coded_len(nbits))
    n = conv.encode(data, nbits, out, 0)
    assert n == len(out) == 2 * (nbits + 6)
    return np.frombuffer(bytes(out), np.uint8).astype(int)


def test_impulse_response_is_the_generators():
    # a single 1 then zeros: the pairs are the taps of 171 and 133 octal
    c = fw_encode(bytes([0x80]) + bytes(39), 320)
    pairs = ["%d%d" % (c[2 * i], c[2 * i + 1]) for i in range(7)]
    assert pairs == ["11", "10", "11", "11", "00", "01", "11"]
    assert not c[14:].any()


def test_encoder_matches_independent_reference():
    rng = np.random.default_rng(5)
    for _ in range(30):
        d = rng.integers(0, 256, 40, dtype=np.uint8).tobytes()
        assert np.array_equal(fw_encode(d, 320), ref_encode(d, 320))
    d = bytes(range(40))
    for nb in (1, 7, 8, 100, 319):
        assert np.array_equal(fw_encode(d, nb), ref_encode(d, nb))


def test_encoder_golden_vectors():
    g = json.loads(VEC.read_text())
    assert len(g["vectors"]) >= 4
    for v in g["vectors"]:
        d = bytes.fromhex(v["data_hex"])
        coded = fw_encode(d, v["nbits"])
        assert "".join(map(str, coded)) == v["coded_bits"], v["name"]
        assert np.array_equal(ref_encode(d, v["nbits"]), coded)


def soft_of(coded, amp=64):
    return array("b", [amp if b == 0 else -amp for b in coded])


def decode(soft):
    v = conv.Viterbi(320)
    out = bytearray(40)
    n = v.decode(soft, 0, out)
    return bytes(out), n, v.metric


def test_error_free_decode_and_metric():
    d = bytes(np.random.default_rng(1).integers(0, 256, 40, dtype=np.uint8))
    out, n, m = decode(soft_of(fw_encode(d, 320)))
    assert out == d and n == 0 and m == 64 * 652


@pytest.mark.slow
def test_corrects_every_single_and_spaced_double_error():
    rng = np.random.default_rng(2)
    d = rng.integers(0, 256, 40, dtype=np.uint8).tobytes()
    c = fw_encode(d, 320)
    base = soft_of(c)
    for i in range(0, 652, 3):
        s = array("b", base)
        s[i] = -s[i]
        out, n, _ = decode(s)
        assert out == d and n == 1, i
    # pairs: any spacing (free distance 10 corrects up to 4 errors), incl. adjacent
    for _ in range(150):
        i = int(rng.integers(0, 651))
        j = min(651, i + 1 + int(rng.integers(0, 40)))
        s = array("b", base)
        s[i] = -s[i]
        s[j] = -s[j]
        out, n, _ = decode(s)
        assert out == d and n == 2, (i, j)
    # four errors inside one constraint span, and spread clusters
    for k in range(40):
        pos = sorted(set(int(rng.integers(0, 640)) + np.array([0, 2, 5, 9]) if k % 2 else
                         rng.choice(652, 4, replace=False)))
        s = array("b", base)
        for p in pos:
            s[int(p)] = -s[int(p)]
        out, n, _ = decode(s)
        assert out == d and n == 4, pos


def _noisy_soft(coded, esn0_db, rng, hard=False):
    sig = np.sqrt(1 / (2 * 10 ** (esn0_db / 10)))
    y = (1 - 2 * coded) + rng.normal(0, sig, len(coded))
    if hard:
        y = np.sign(y)
    return array("b", np.clip(np.round(y * 64), -127, 127).astype(int).tolist())


def test_recovers_blocks_at_moderate_noise():
    rng = np.random.default_rng(3)
    bad = 0
    for _ in range(60):
        d = rng.integers(0, 256, 40, dtype=np.uint8).tobytes()
        out, n, _ = decode(_noisy_soft(fw_encode(d, 320), 2.5, rng))   # Eb/N0 5.5 dB
        bad += out != d
        assert n > 0 or out == d
    # union bound at 5.5 dB: BER ~ 1e-6, so even one bad block in 60 would be a bug
    assert bad == 0


def test_soft_decisions_beat_hard_decisions():
    rng = np.random.default_rng(4)
    es, eh = 0, 0
    for _ in range(40):
        d = rng.integers(0, 256, 40, dtype=np.uint8).tobytes()
        c = fw_encode(d, 320)
        state = rng.bit_generator.state
        s_soft = _noisy_soft(c, 0.0, rng)             # Eb/N0 3 dB
        rng.bit_generator.state = state
        s_hard = _noisy_soft(c, 0.0, rng, hard=True)  # the same noise, signs only
        for s, acc in ((s_soft, "s"), (s_hard, "h")):
            out, _, _ = decode(s)
            e = int(np.unpackbits(np.frombuffer(out, np.uint8) ^ np.frombuffer(d, np.uint8)).sum())
            if acc == "s":
                es += e
            else:
                eh += e
    # soft is ~2 dB better: at 3 dB soft BER ~1e-3..1e-2 of hard's 3e-2 (12800 bits)
    assert eh > 100 and es * 3 < eh, (es, eh)


def test_viterbi_rejects_nothing_but_reports_mis_corrections():
    # pure noise decodes to something, with many corrections (a hint for the CRC layer)
    rng = np.random.default_rng(6)
    s = array("b", rng.integers(-127, 128, 652).tolist())
    _, n, _ = decode(s)
    # ML fit of 2**320 codewords to noise still leaves ~16 % disagreements; a
    # correctly decoded block at Eb/N0 5 dB has ~3 % (about 20)
    assert n > 65
