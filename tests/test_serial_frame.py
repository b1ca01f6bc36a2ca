"""Serial framing: the firmware codec, the independent host codec and the golden
byte vectors agree; corrupt input is counted and dropped, never raised."""
import json
import random
from pathlib import Path

from serial_frame import FrameCodec
from rigloop.boards import serial_link

GOLDEN = Path(__file__).parent / "vectors" / "serial_frames.json"


def fw_encode(can_id, data):
    c = FrameCodec()
    out = bytearray(16)
    n = c.encode(can_id, bytearray(data) + bytearray(8 - len(data)), len(data), out)
    return bytes(out[:n])


def fw_decode_stream(stream):
    c = FrameCodec()
    got = []
    for b in stream:
        if c.feed(b):
            got.append((c.can_id, bytes(c.data[:c.dlc])))
    return c, got


def test_golden_vectors_both_codecs():
    vecs = json.loads(GOLDEN.read_text())
    assert len(vecs) >= 6
    for v in vecs:
        data = bytes.fromhex(v["data"])
        wire = bytes.fromhex(v["wire"])
        assert fw_encode(v["id"], data) == wire, v
        assert serial_link.encode_frame(v["id"], data) == wire, v
        _, got = fw_decode_stream(wire)
        assert got == [(v["id"], data)]


def test_random_roundtrip_and_cross_decoding():
    rnd = random.Random(3)
    stream = b""
    sent = []
    for _ in range(300):
        cid = rnd.randrange(0x800)
        data = bytes(rnd.choice([0, 0, rnd.randrange(256)]) for _ in range(rnd.randrange(9)))
        sent.append((cid, data))
        stream += fw_encode(cid, data)
    c, got = fw_decode_stream(stream)
    assert got == sent and c.errors() == 0
    dec = serial_link.FrameDecoder()
    assert dec.feed(stream) == sent


def test_corruption_is_counted_and_decoder_resyncs():
    good = serial_link.encode_frame(0x305, b"\x07")
    bad_crc = bytearray(good)
    bad_crc[3] ^= 0x01
    truncated = good[:4] + b"\x00"
    noise = bytes(range(1, 40)) + b"\x00"   # no delimiter for 39 bytes: overrun
    stream = bytes(bad_crc) + truncated + noise + good
    c, got = fw_decode_stream(stream)
    assert got == [(0x305, b"\x07")]
    assert c.bad_crc + c.bad_len + c.bad_cobs >= 2
    assert c.overrun == 1
    dec = serial_link.FrameDecoder()
    assert dec.feed(stream) == [(0x305, b"\x07")]
    assert dec.errors == c.errors()


def test_random_garbage_never_raises():
    rnd = random.Random(4)
    c = FrameCodec()
    for _ in range(20000):
        c.feed(rnd.randrange(256))
    assert c.errors() > 0
