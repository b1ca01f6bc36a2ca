"""The construct codecs in rigloop.codecs: every golden vector parses and rebuilds to
the same bytes, mutated bytes are refused with the named error (whose reason is the
firmware's own counter or reason code for them), and the codec agrees with the
firmware module on seeded random inputs; the host's fast paths agree with the
declarations."""
import json
import random
from pathlib import Path

import pytest

from serial_frame import FrameCodec
from rigloop.boards import serial_link
from rigloop.codecs import common
from rigloop.codecs import serial_frame as sf

VEC = Path(__file__).parent / "vectors"
SERIAL = json.loads((VEC / "serial_frames.json").read_text())


def test_crc16_check_value():
    assert common.crc16(b"123456789") == 0x29B1


# ------------------------------------------------------------------ serial frame
def fw_encode(can_id, data):
    out = bytearray(16)
    n = FrameCodec().encode(can_id, bytearray(data) + bytearray(8 - len(data)), len(data), out)
    return bytes(out[:n])


def fw_verdict(enc):
    """What the firmware decoder makes of the encoded bytes ``enc`` followed by a
    delimiter: (can_id, data) or the name of the counter that went up."""
    c = FrameCodec()
    ok = False
    for b in enc + b"\x00":
        ok = c.feed(b) or ok
    if ok:
        return c.can_id, bytes(c.data[:c.dlc])
    bumped = [k for k in ("bad_crc", "bad_len", "bad_cobs", "overrun") if getattr(c, k)]
    assert len(bumped) == 1, bumped
    return bumped[0]


def codec_verdict(enc):
    try:
        return sf.parse_encoded(enc)
    except sf.FrameError as e:
        return e.reason


def test_every_serial_golden_vector_parses_and_rebuilds():
    assert len(SERIAL) >= 6
    for v in SERIAL:
        data, wire = bytes.fromhex(v["data"]), bytes.fromhex(v["wire"])
        assert sf.parse(wire) == (v["id"], data), v
        assert sf.build(v["id"], data) == wire, v
        assert sf.build_fast(v["id"], data) == wire, v
        assert sf.decode_fast(wire[:-1]) == (v["id"], data), v
        c = sf.WIRE_FRAME.parse(wire)
        assert sf.WIRE_FRAME.build(c) == wire


def _raw_wire(raw):
    """Wire bytes of arbitrary raw bytes (no checks): COBS + delimiter."""
    return sf.Cobs(sf.RAW_FRAME, 99, 99)._encode(raw, None, None) + b"\x00"


@pytest.mark.parametrize("mutate, error", [
    (lambda raw: raw[:-1] + bytes([raw[-1] ^ 0x01]), sf.CrcError),        # CRC low byte
    (lambda raw: raw[:3] + bytes([raw[3] ^ 0x80]) + raw[4:], sf.CrcError),  # a data bit
    (lambda raw: raw[:2] + bytes([raw[2] + 1]) + raw[3:], sf.LengthError),  # dlc one too many
    (lambda raw: raw[:2] + bytes([9]) + raw[3:], sf.LengthError),           # dlc > 8
    (lambda raw: raw[:1] + bytes([0x08]) + raw[2:], sf.LengthError),        # id > 0x7FF
    (lambda raw: raw[:-3] + raw[-2:], sf.LengthError),                      # a data byte cut out
    (lambda raw: raw + b"\x55", sf.LengthError),                            # one byte too many
    (lambda raw: raw[:4], sf.LengthError),                                  # shorter than a header + CRC
])
def test_mutated_serial_frames_are_refused_with_the_named_error(mutate, error):
    good = sf.build(0x305, b"\x07\x11\x22")
    raw = sf.Cobs(sf.RAW_FRAME, 99, 99)._decode(good[:-1], None, None)
    wire = _raw_wire(mutate(raw))
    with pytest.raises(error):
        sf.parse(wire)
    assert sf.decode_fast(wire[:-1]) == error.reason
    assert fw_verdict(wire[:-1]) == error.reason       # the firmware counts the same


def test_cut_and_stuffed_serial_wire_bytes_are_refused():
    good = sf.build(0x305, b"\x07\x11\x22")
    with pytest.raises(sf.DelimiterError):
        sf.parse(good[:-1])                  # delimiter cut off
    with pytest.raises(sf.DelimiterError):
        sf.parse(good + good)                # two frames
    with pytest.raises(sf.CobsError):
        sf.parse(bytes([9, 1, 2, 0]))        # code byte past the end
    with pytest.raises(sf.OverrunError):
        sf.parse(bytes(range(1, 17)) + b"\x00")
    with pytest.raises(sf.OverrunError):
        sf.parse(bytes(range(1, 17)))        # no delimiter within MAX_ENCODED
    with pytest.raises(sf.LengthError):
        sf.build(0x800, b"")
    with pytest.raises(sf.LengthError):
        sf.build(1, bytes(9))


def test_serial_codec_agrees_with_the_firmware_on_random_valid_frames():
    rnd = random.Random(11)
    for _ in range(400):
        cid = rnd.randrange(0x800)
        data = bytes(rnd.choice([0, 0, 0xFF, rnd.randrange(256)]) for _ in range(rnd.randrange(9)))
        wire = fw_encode(cid, data)
        assert sf.build(cid, data) == wire
        assert sf.build_fast(cid, data) == wire
        assert serial_link.encode_frame(cid, data) == wire
        assert sf.parse(wire) == (cid, data) == fw_verdict(wire[:-1])


def test_serial_codec_fast_path_and_firmware_give_the_same_verdict_on_random_bytes():
    """Random and mutated encoded frames: the declaration, the fast path and the
    firmware decoder accept the same frames and name the same error."""
    rnd = random.Random(12)
    seen = set()
    for i in range(3000):
        if i % 2:
            enc = bytes(rnd.randrange(1, 256) if rnd.random() < 0.7 else rnd.randrange(1, 6)
                        for _ in range(rnd.randrange(1, 18)))
        else:
            enc = bytearray(sf.build_fast(rnd.randrange(0x800), bytes(rnd.randrange(3) for _ in range(rnd.randrange(9))))[:-1])
            for _ in range(rnd.randrange(1, 3)):
                j = rnd.randrange(len(enc))
                enc[j] = (enc[j] ^ (1 << rnd.randrange(8))) or 1
            enc = bytes(enc)
        want = fw_verdict(enc)
        assert codec_verdict(enc) == want, enc.hex()
        assert sf.decode_fast(enc) == want, enc.hex()
        seen.add(want if isinstance(want, str) else "ok")
    assert seen == {"ok", "bad_crc", "bad_len", "bad_cobs", "overrun"}


def test_frame_decoder_counts_like_the_firmware_on_a_noisy_stream():
    rnd = random.Random(13)
    stream = bytearray()
    for _ in range(500):
        stream += fw_encode(rnd.randrange(0x800), bytes(rnd.randrange(256) for _ in range(rnd.randrange(9))))
    for _ in range(300):
        stream[rnd.randrange(len(stream))] ^= 1 << rnd.randrange(8)
    c = FrameCodec()
    got_fw = []
    for b in stream:
        if c.feed(b):
            got_fw.append((c.can_id, bytes(c.data[:c.dlc])))
    dec = serial_link.FrameDecoder()
    got = []
    for i in range(0, len(stream), 7):        # chunked like a serial port
        got += dec.feed(bytes(stream[i:i + 7]))
    assert got == got_fw and len(got) > 100
    assert (dec.frames_ok, dec.bad_crc, dec.bad_len, dec.bad_cobs, dec.overrun) == \
           (c.frames_ok, c.bad_crc, c.bad_len, c.bad_cobs, c.overrun)
    assert dec.errors > 50
