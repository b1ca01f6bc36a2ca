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


# ------------------------------------------------------------------ short-hop block
import binascii  # noqa: E402
import struct  # noqa: E402

from rigloop.codecs import gain_schedule as gs  # noqa: E402
from rigloop.codecs import sh_packet as shp  # noqa: E402
from rigloop.codecs import uplink as up  # noqa: E402
from rigloop.firmware_tools import paths  # noqa: E402

P = paths.firmware_module("sh_packet", "shorthop_rx")
S = paths.firmware_module("sh_msgs", "shorthop_rx")
U = paths.firmware_module("uplink", "shorthop_rx")
BLOCKS = json.loads((VEC / "shorthop_blocks.json").read_text())
WORDS = json.loads((VEC / "uplink_frames.json").read_text())


def recrc(b):
    b = bytearray(b)
    b[38:40] = struct.pack(">H", binascii.crc_hqx(bytes(b[:38]), 0xFFFF))
    return bytes(b)


def test_block_types_and_lengths_come_from_the_dbc_and_match_the_firmware():
    assert shp.dbc_path() == paths.firmware_root() / "lib" / "shorthop.dbc"
    assert shp.TYPES == {"ShInfo": S.ID_SH_INFO, "ShTxStatus": S.ID_SH_TX_STATUS}
    assert {shp.TYPES[n]: d for n, d in shp.DLC.items()} == S.DLC
    assert shp.SYNC_BYTES == P.SYNC_BYTES == bytes.fromhex(BLOCKS["sync"])
    assert (shp.BLOCK_BYTES, shp.PAYLOAD_BYTES) == (P.BLOCK_BYTES, P.PAYLOAD_BYTES)
    assert {c.reason for c in (shp.BlockCrcError, shp.BlockTypeError, shp.BlockLengthError,
                               shp.BlockReservedError)} == set(P.REASONS[1:])


def test_every_shorthop_golden_block_parses_and_rebuilds():
    assert len(BLOCKS["blocks"]) >= 3
    for v in BLOCKS["blocks"]:
        raw = bytes.fromhex(v["block"])
        b = shp.parse(raw)
        assert (b.type, b.seq, b.type_id) == (v["type"], v["seq"], raw[0])
        assert b.payload == raw[4:4 + shp.DLC[v["type"]]]
        assert shp.build(b.type, b.seq, b.payload) == raw
        assert shp.build(b.type_id, b.seq + 0x10000, b.payload + b"\xff") == raw   # seq wraps, extra ignored
        assert shp.BLOCK.build(shp.BLOCK.parse(raw)) == raw
        assert shp.parse_synced(shp.build_synced(b.type, b.seq, b.payload)) == b
        assert shp.check(raw) == "ok"
        assert shp.parse_fast(raw) == b and shp.parse_fast(bytearray(raw)) == b
        assert isinstance(shp.parse_fast(raw).payload, bytes)
    # the golden stream: every sync-framed unit in it parses
    stream = bytes.fromhex(BLOCKS["stream"])
    units = stream.split(shp.SYNC_BYTES)[1:]
    got = [shp.parse(u[:40]).seq for u in units if len(u) >= 40]
    assert got == [v["seq"] for v in BLOCKS["blocks"]]
    assert [shp.parse_fast(u[:40]) for u in units if len(u) >= 40] == [shp.parse(u[:40]) for u in units
                                                                       if len(u) >= 40]


@pytest.mark.parametrize("mutate, error", [
    (lambda b: b[:10] + bytes([b[10] ^ 4]) + b[11:], shp.BlockCrcError),
    (lambda b: b[:39] + bytes([b[39] ^ 1]), shp.BlockCrcError),
    (lambda b: b[:1] + bytes([9]) + b[2:], shp.BlockCrcError),        # CRC first, like the firmware
    (lambda b: recrc(bytes([9]) + b[1:]), shp.BlockTypeError),
    (lambda b: recrc(b[:1] + bytes([31]) + b[2:]), shp.BlockLengthError),
    (lambda b: recrc(b[:36] + b"\x01\x00" + b[38:]), shp.BlockReservedError),
    (lambda b: recrc(bytes([9, 31]) + b[2:36] + b"\x00\x01" + b[38:]), shp.BlockTypeError),   # type before len
    (lambda b: b[:39], shp.BlockSizeError),
    (lambda b: b + b"\x00", shp.BlockSizeError),
])
def test_mutated_blocks_are_refused_with_the_named_error(mutate, error):
    bad = mutate(bytes.fromhex(BLOCKS["blocks"][0]["block"]))
    with pytest.raises(error):
        shp.parse(bad)
    assert shp.check(bad) == error.reason
    assert shp.parse_fast(bad) == error.reason          # the fast path names the same check
    if len(bad) == 40:
        assert P.REASONS[P.check(bytearray(bad))] == error.reason


def test_bad_builds_and_syncs_are_refused():
    with pytest.raises(shp.BlockTypeError):
        shp.build(9, 0, bytes(32))
    with pytest.raises(shp.BlockTypeError):
        shp.build("ShNothing", 0, bytes(32))
    with pytest.raises(shp.BlockLengthError):
        shp.build("ShInfo", 0, bytes(31))
    good = shp.build_synced("ShInfo", 1, bytes(32))
    with pytest.raises(shp.SyncError):
        shp.parse_synced(b"\x1a\xcf\xfc\x1e" + good[4:])
    with pytest.raises(shp.BlockSizeError):
        shp.parse_synced(good[:-1])


def test_block_codec_agrees_with_the_firmware_on_random_blocks():
    rnd = random.Random(21)
    blk, pl = bytearray(40), bytearray(32)
    reasons = set()
    for i in range(600):
        t = rnd.choice(sorted(shp.TYPES.values()))
        seq = rnd.randrange(0x10000)
        pl[:] = bytes(rnd.randrange(256) for _ in range(32))
        P.build(blk, t, seq, pl)
        assert shp.build(t, seq, bytes(pl)) == bytes(blk)
        b = shp.parse(blk)
        assert (b.type_id, b.seq, b.payload) == (t, P.seq_of(blk), bytes(pl[:S.DLC[t]]))
        bad = bytearray(blk)          # and a mutated copy: same verdict
        for _ in range(rnd.randrange(1, 3)):
            bad[rnd.choice([0, 1, 36, 37, rnd.randrange(40)])] ^= 1 << rnd.randrange(8)
        if i % 2:
            bad = bytearray(recrc(bad))
        reasons.add(shp.check(bad))
        assert shp.check(bad) == P.REASONS[P.check(bad)]
    assert reasons == set(P.REASONS)


def block_verdict(b):
    """What the declaration makes of ``b``: the Block, or (reason, error class)."""
    try:
        return shp.parse(b)
    except shp.BlockError as e:
        return e.reason, type(e)


def _mutated_block(rnd, blk):
    """A copy of the 40-byte ``blk`` changed one of the ways a link or a capture
    changes it (the CRC fixed up half of the time, so the later checks are reached)."""
    b = bytearray(blk)
    k = rnd.randrange(9)
    if k == 0:
        return bytes(b)                                     # valid
    if k == 1:
        return bytes(b[:rnd.randrange(40)])                 # cut
    if k == 2:
        return bytes(b) + rnd.randbytes(rnd.randrange(1, 5))    # one block and more
    if k == 3:
        return rnd.randbytes(40)                            # noise
    if k == 4:
        b[0] = rnd.randrange(256)                           # type
    elif k == 5:
        b[1] = rnd.randrange(256)                           # len
    elif k == 6:
        b[36 + rnd.randrange(2)] = rnd.randrange(256)       # reserved
    else:
        for _ in range(rnd.randrange(1, 4)):                # bit flips anywhere
            b[rnd.randrange(40)] ^= 1 << rnd.randrange(8)
    return recrc(b) if rnd.random() < 0.5 else bytes(b)


def test_block_fast_path_gives_the_declarations_result_and_the_firmwares_verdict():
    """Seeded random valid, mutated, cut, extended and noise blocks: parse_fast returns
    the declaration's Block or the reason of its named error, and the firmware's
    check() agrees on every 40-byte one; every refusal is hit."""
    rnd = random.Random(22)
    blk, pl = bytearray(40), bytearray(32)
    seen = set()
    for _ in range(4000):
        t = rnd.choice(sorted(shp.TYPES.values()))
        pl[:] = rnd.randbytes(32)
        P.build(blk, t, rnd.randrange(0x10000), pl)
        b = _mutated_block(rnd, blk)
        want = block_verdict(b)
        if isinstance(want, shp.Block):
            assert shp.parse_fast(b) == want
            seen.add("ok")
        else:
            assert shp.parse_fast(b) == want[0], (b.hex(), want)
            seen.add(want[1])
        assert shp.parse_fast(bytearray(b)) == shp.parse_fast(memoryview(b)) == shp.parse_fast(b)
        if len(b) == 40:
            fw = bytearray(b)
            r = P.REASONS[P.check(fw)]
            assert r == ("ok" if isinstance(want, shp.Block) else want[0]), b.hex()
            if r == "ok":
                out = bytearray(32)
                P.payload_into(fw, out)
                got = shp.parse_fast(b)
                assert (got.type_id, got.seq, got.payload) == (fw[0], P.seq_of(fw), bytes(out[:S.DLC[fw[0]]]))
    assert seen == {"ok", shp.BlockSizeError, shp.BlockCrcError, shp.BlockTypeError, shp.BlockLengthError,
                    shp.BlockReservedError}


def test_block_fast_path_copies_the_payload_out_of_a_reused_buffer():
    raw = bytes.fromhex(BLOCKS["blocks"][0]["block"])
    buf = bytearray(raw)
    got = [shp.parse_fast(buf), shp.parse_fast(memoryview(buf))]
    buf[4:36] = bytes(32)                  # the demodulator reuses its block buffer
    assert got == [shp.parse(raw)] * 2
    assert [type(b.payload) for b in got] == [bytes, bytes]


# ------------------------------------------------------------------ uplink
def test_every_uplink_golden_word_parses_and_rebuilds():
    assert WORDS["frame_bits"] == up.FRAME_BITS == U.FRAME_BITS
    assert up.WORD_NAMES == U.WORD_NAMES and (up.SYNC, up.SYNC_BITS) == (U.SYNC, U.SYNC_BITS)
    assert len(WORDS["words"]) >= 6
    for w in WORDS["words"]:
        assert up.build_frame(w["type"], w["payload"]) == w["frame"]
        assert up.build_frame(U.WORD_NAMES[w["type"]], w["payload"]) == w["frame"]
        assert up.parse_frame(w["frame"]) == (U.WORD_NAMES[w["type"]], w["type"], w["payload"])
        raw = w["frame"].to_bytes(4, "big")
        assert up.FRAME.build(up.FRAME.parse(raw)) == raw


def test_uplink_codec_agrees_with_the_firmware_on_every_word():
    for v in range(1 << 11):
        assert up.crc6(v) == U.crc6(v)
        f = up.build_frame(v >> 8, v & 0xFF)
        assert f == U.frame(v >> 8, v & 0xFF)
        d = U.Decoder()
        assert [d.push(b) for b in up.frame_bits(f)][-1] and (d.word_type, d.payload) == (v >> 8, v & 0xFF)


def test_mutated_uplink_frames_are_refused_with_the_named_error():
    f = WORDS["words"][1]["frame"]
    for bit in range(28):
        bad = f ^ (1 << bit)
        want = up.UplinkSyncError if bit >= 17 else up.UplinkCrcError
        with pytest.raises(want):
            up.parse_frame(bad)
        d = U.Decoder()                # the firmware rejects it too, counting a CRC failure past the sync
        assert not [d.push(b) for b in up.frame_bits(bad)][-1]
        assert d.crc_failures == (1 if want is up.UplinkCrcError else 0)
    for bad in (-1, 1 << 28):
        with pytest.raises(up.UplinkRangeError):
            up.parse_frame(bad)
    for args in ((8, 0), (0, 256), ("nope", 1)):
        with pytest.raises(up.UplinkRangeError):
            up.build_frame(*args)


def test_uplink_payload_fields_match_the_firmware_layout():
    assert up.payload_fields("wob", 45) is None
    sev = up.payload_fields(U.WORD_SEV, 0b10_01_11_00)   # shock severe, bounce mild, whirl unknown, ss none
    assert list(sev.items()) == [("stick_slip", "none"), ("whirl", "unknown"), ("bounce", "mild"),
                                 ("shock", "severe")]
    assert up.payload_fields("formation", 0x5F) == {"confidence": 5, "formation": 15}
    assert up.payload_fields(U.WORD_LINK, 0xA3) == {"snr_3db": 10, "frames_ok_of_16": 3}
    assert up.PAYLOADS["sev"].build(up.PAYLOADS["sev"].parse(b"\x99")) == b"\x99"


def fields_verdict(fields, word_type, payload):
    """``fields(word_type, payload)`` as a value: the dict's items in order, None, or
    the error's class and reason."""
    try:
        f = fields(word_type, payload)
    except up.UplinkError as e:
        return type(e), e.reason
    return None if f is None else list(f.items())


def test_uplink_payload_fast_path_gives_the_declarations_fields_for_every_word():
    """Every word type (id and name, and an unknown name) with every payload and
    payloads out of range: the same fields in the same order, None or the same error."""
    n = 0
    for wt in [*range(8), *up.WORD_NAMES, "nope"]:
        for p in [*range(256), -1, 256, 1000]:
            want = fields_verdict(up.payload_fields, wt, p)
            assert fields_verdict(up.payload_fields_fast, wt, p) == want, (wt, p)
            n += isinstance(want, tuple)
    assert n == 2 * 3 * 3              # sev, formation, link by id and by name, 3 bad payloads each
    for w in WORDS["words"]:           # the golden words
        assert up.payload_fields_fast(w["type"], w["payload"]) == up.payload_fields(w["type"], w["payload"])


def test_uplink_payload_fast_path_reads_what_the_firmware_packs():
    """sev: the receiver firmware's SeverityCompressor.sev_word() for every severity
    combination; formation and link: the layouts of firmware/lib/uplink.py."""
    import itertools
    C = paths.firmware_module("rx_compress", "shorthop_rx")
    for s in itertools.product(range(4), repeat=4):        # stick-slip, whirl, bounce, shock
        comp = C.SeverityCompressor()
        comp.package(*s)
        f = up.payload_fields_fast(U.WORD_SEV, comp.sev_word())
        assert list(f.items()) == [(k, up.SEVERITY_NAMES[v]) for k, v in
                                   zip(("stick_slip", "whirl", "bounce", "shock"), s)]
    for lo, hi in itertools.product(range(16), repeat=2):
        assert up.payload_fields_fast(U.WORD_FORMATION, lo | hi << 4) == {"formation": lo, "confidence": hi}
        assert up.payload_fields_fast(U.WORD_LINK, lo | hi << 4) == {"frames_ok_of_16": lo, "snr_3db": hi}
    for wt in (U.WORD_WOB, U.WORD_TORQUE, U.WORD_RPM, U.WORD_INCL, U.WORD_TOOLFACE):
        assert U.SCALES[wt][0] is not None and up.payload_fields_fast(wt, 7) is None


# ------------------------------------------------------------------ gain schedule
RS = paths.firmware_module("rc_schedule", "rig_controller")


def _random_schedule(rnd, n=None):
    n = n or rnd.randrange(2, 9)
    x = sorted(rnd.sample(range(-10_000, 2_000_000), n))
    col = lambda: [rnd.randrange(-16383, 16384) for _ in range(n)]   # noqa: E731
    sec = {"variable": rnd.choice(gs.VARIABLES), "x": x, "kp": col(), "kp_shift": rnd.randrange(45),
           "ki": col(), "ki_shift": rnd.randrange(8, 45), "kd": col(), "kd_shift": rnd.randrange(45),
           "d_alpha_q14": [rnd.randrange(16385) for _ in range(n)]}
    return gs.seal(sec, rnd.choice([5000, 10000, 20000]))


def test_schedule_canonical_bytes_and_crc_agree_with_the_firmware():
    rnd = random.Random(31)
    for _ in range(200):
        doc = _random_schedule(rnd)
        assert doc["crc16"] == RS.crc_of(doc) == gs.crc_of(doc)
        data = gs.canonical_bytes(doc)
        assert len(data) == 4 * (7 + 5 * len(doc["x"]))
        assert list(struct.unpack(f"<{len(data) // 4}i", data)) == RS._ints(doc)
        assert gs.check(doc) == {k: doc[k] for k in gs.KEYS[1:-1]}
        sealed = gs.SEALED.build({"canonical": {"value": doc}})
        assert sealed == data + doc["crc16"].to_bytes(2, "big")
        assert gs.SEALED.parse(sealed).canonical.value.x == doc["x"]


def test_schedule_files_of_the_host_are_the_documents_the_firmware_accepts(tmp_path):
    from rigloop.control import schedule
    from rigloop.firmware_tools import fwconfig
    e = dict(fwconfig.lab_rig()["wob_pid"])
    doc = schedule.make(e, 0.01, {"rule": "test"})
    fw = fwconfig.schedule_to_firmware(e, 0.01)
    assert list(doc) == list(gs.KEYS) + ["source"]
    # the document as it was built before the codec: firmware CRC, same key order
    old = {"format": "rigloop-wob-schedule", "version": 1, "dt_us": 10000, **fw}
    old["crc16"] = RS.crc_of(old)
    old["source"] = {"rule": "test"}
    assert json.dumps(doc, indent=1) == json.dumps(old, indent=1)
    assert RS.validate(doc, 10000) == fw


@pytest.mark.parametrize("edit, error, firmware_says", [
    (lambda d: d["kp"].__setitem__(0, d["kp"][0] + 1), gs.ScheduleCrcError, "checksum mismatch"),
    (lambda d: d.__setitem__("crc16", d["crc16"] ^ 0x8000), gs.ScheduleCrcError, "checksum mismatch"),
    (lambda d: d.__setitem__("format", "other"), gs.ScheduleFormatError, "not a rigloop WOB schedule"),
    (lambda d: d.__setitem__("version", 2), gs.ScheduleFormatError, "version must be 1"),
    (lambda d: d.__setitem__("kp", d["kp"][:-1]), gs.ScheduleFieldError, "kp must be a list"),
    (lambda d: d.__setitem__("variable", "rpm"), gs.ScheduleFieldError, "variable must be"),
    (lambda d: d["ki"].__setitem__(0, 1.5), gs.ScheduleFieldError, "ki must hold integers"),
    (lambda d: d.pop("kd_shift"), gs.ScheduleFieldError, "kd_shift must be an integer"),
])
def test_edited_schedules_are_refused_with_the_named_error(edit, error, firmware_says):
    doc = _random_schedule(random.Random(32), n=4)
    edit(doc)
    with pytest.raises(error):
        gs.check(doc)
    with pytest.raises(ValueError, match=firmware_says):      # the board refuses it as well
        RS.validate(doc, doc["dt_us"])


def test_schedule_values_outside_32_bits_are_refused():
    doc = _random_schedule(random.Random(33), n=3)
    doc["x"][-1] = 1 << 31
    with pytest.raises(gs.ScheduleFieldError, match="32 bits"):
        gs.crc_of(doc)
