"""``rigloop decode``: the golden captures of each layer, bad input, and a fuzz campaign
(random and mutated captures) in which no check-failing frame may be emitted."""
import binascii
import json
import random
import subprocess
import sys
from pathlib import Path

import can
import pytest

from rigloop.downhole import decode
from rigloop.firmware_tools import paths
from vectors.gen_shorthop_vectors import crc6 as crc6_ref

VEC = Path(__file__).parent / "vectors"
BLOCKS = json.loads((VEC / "shorthop_blocks.json").read_text())
WORDS = json.loads((VEC / "uplink_frames.json").read_text())
SYNC = bytes.fromhex(BLOCKS["sync"])


def rigloop(*args):
    return subprocess.run([sys.executable, "-m", "rigloop.cli", *map(str, args)], capture_output=True, text=True)


def lines(stdout):
    return [json.loads(ln) for ln in stdout.splitlines() if ln.strip()]


def test_bytes_layer_decodes_the_golden_stream(tmp_path):
    f = tmp_path / "uart.bin"
    f.write_bytes(bytes.fromhex(BLOCKS["stream"]))
    p = rigloop("decode", f, "--json")
    assert p.returncode == 0, p.stderr
    recs = lines(p.stdout)
    stats = recs.pop()["stats"]
    assert [r["seq"] for r in recs] == [b["seq"] for b in BLOCKS["blocks"]]
    for r, b in zip(recs, BLOCKS["blocks"]):
        assert r["type"] == b["type"]
        for k, v in b["signals"].items():
            got = r["signals"][k]
            assert (got == pytest.approx(v, abs=1e-6)) if isinstance(got, (int, float)) else got
    assert stats["frames_valid"] == 3 and stats["crc_failures"] == 0
    assert stats["bytes_skipped"] == 3 + 3                 # junk before, cut sync after
    assert [r["seq_status"] for r in recs] == ["first", "next", "gap"]   # 65535 -> 0 wraps, 0 -> 3
    assert stats["lost_seq"] == 2


def test_bytes_layer_csv_output(tmp_path):
    f = tmp_path / "uart.bin"
    f.write_bytes(bytes.fromhex(BLOCKS["stream"]))
    out = tmp_path / "p.csv"
    p = rigloop("decode", f, "--format", "csv", "--out", out)
    assert p.returncode == 0, p.stderr
    rows = out.read_text().splitlines()
    assert rows[0].startswith("layer,t,type,seq,seq_status,offset,")
    assert len(rows) == 1 + 3


def test_uplink_layer_text_bits(tmp_path):
    bits = ""
    for w in WORDS["words"]:
        bits += "0" * 5 + format(w["frame"], "028b")
    f = tmp_path / "u.bits"
    f.write_text(bits[:40] + "\n" + bits[40:])
    p = rigloop("decode", f, "--json")
    recs = lines(p.stdout)
    stats = recs.pop()["stats"]
    assert [(r["word"], r["payload"]) for r in recs] == [
        (decode.UplinkDecoder().U.WORD_NAMES[w["type"]], w["payload"]) for w in WORDS["words"]]
    assert stats["frames_valid"] == len(WORDS["words"])
    sev = recs[1]["value"]
    assert sev == {"stick_slip": "mild", "whirl": "severe", "bounce": "mild", "shock": "severe"}
    assert recs[3]["value"] == pytest.approx(45 * 4.0)     # WOB word, lab scale


def test_can_layer_through_the_toolbus_dbc(tmp_path):
    import cantools
    db = cantools.database.load_file(str(paths.firmware_root() / "lib" / "toolbus.dbc"))
    m = db.get_message_by_name("DhSeverity")
    data = m.encode({"DhSevStickSlip": 2, "DhSevWhirl": 0, "DhSevBounce": 1, "DhSevShock": 0, "DhSsi": 1.5,
                     "DhShSeq": 77, "DhChangedMask": 1, "DhLinkUp": 1, "DhSevSeq": 4})
    f = tmp_path / "tool.asc"
    with can.ASCWriter(str(f)) as w:
        w.on_message_received(can.Message(timestamp=1.0, arbitration_id=0x210, data=data, is_extended_id=False))
        w.on_message_received(can.Message(timestamp=1.1, arbitration_id=0x7AB, data=b"\1\2", is_extended_id=False))
        w.on_message_received(can.Message(timestamp=1.2, arbitration_id=0x210, data=data[:5], is_extended_id=False))
    p = rigloop("decode", f, "--json")
    assert p.returncode == 0, p.stderr
    recs = lines(p.stdout)
    stats = recs.pop()["stats"]
    assert len(recs) == 1 and recs[0]["name"] == "DhSeverity"
    assert recs[0]["signals"]["DhSevStickSlip"] == "severe" and recs[0]["signals"]["DhSsi"] == 1.5
    assert stats == {**stats, "frames_total": 3, "frames_valid": 1, "unknown_ids": 1, "bad_length": 1}


@pytest.mark.parametrize("args,msg", [
    (["/nonexistent.bin"], "no such file"),
    ([], "give a capture file"),
    (["--follow"], "--follow needs"),
])
def test_bad_invocations_exit_2_with_a_message(args, msg):
    p = rigloop("decode", *args)
    assert p.returncode == 2 and msg in p.stderr and "Traceback" not in p.stderr


def test_garbage_csv_and_text_are_clear_errors(tmp_path):
    f = tmp_path / "x.csv"
    f.write_text("a,b\n1,2\n3,4\n")
    p = rigloop("decode", f)
    assert p.returncode == 2 and "--column" in p.stderr
    f2 = tmp_path / "x.bits"
    f2.write_text("0101xx")
    p = rigloop("decode", f2)
    assert p.returncode == 2 and "0/1" in p.stderr


def _independent_ok(capture: bytes, offset: int) -> bool:
    """Re-check an emitted block with binascii's CRC, not the firmware's."""
    blk = capture[offset + 4:offset + 44]
    return (capture[offset:offset + 4] == SYNC and len(blk) == 40
            and int.from_bytes(blk[38:40], "big") == binascii.crc_hqx(blk[:38], 0xFFFF))


@pytest.mark.slow
def test_fuzz_100k_captures_no_crash_no_bad_frame():
    """100,000 random and mutated captures through the bytes and uplink decoders."""
    rng = random.Random(2026)
    good = bytes.fromhex(BLOCKS["stream"])
    good_bits = "".join(format(w["frame"], "028b") for w in WORDS["words"])
    emitted = 0
    for i in range(100_000):
        kind = i % 4
        if kind == 0:                                   # pure random bytes
            cap = rng.randbytes(rng.randrange(0, 200))
        elif kind == 1:                                 # golden stream with flipped bits
            b = bytearray(good)
            for _ in range(rng.randrange(1, 6)):
                j = rng.randrange(len(b) * 8)
                b[j // 8] ^= 1 << (j % 8)
            cap = bytes(b)
        elif kind == 2:                                 # cut, spliced, duplicated pieces
            a, c = sorted(rng.randrange(len(good)) for _ in range(2))
            cap = good[a:] + good[:c] + SYNC + rng.randbytes(rng.randrange(0, 50))
        else:                                           # uplink bits: random or mutated
            if rng.random() < 0.5:
                bits = [rng.randrange(2) for _ in range(rng.randrange(0, 120))]
            else:
                bits = [int(c) for c in good_bits]
                for _ in range(rng.randrange(1, 4)):
                    j = rng.randrange(len(bits))
                    bits[j] ^= 1
            d = decode.UplinkDecoder()
            for r in d.feed_bits(bits):
                # every word emitted re-checks with the independent CRC of the vector generator
                pos = r["bit"] - 28
                v = int("".join(map(str, bits[pos:pos + 28])), 2)
                assert v >> 17 == 0b11100010010
                assert crc6_ref((v >> 6) & 0x7FF) == v & 0x3F
                emitted += 1
            continue
        dec = decode.BytesDecoder()
        recs = dec.feed(cap[: len(cap) // 2]) + dec.feed(cap[len(cap) // 2:], final=True)
        for r in recs:
            assert _independent_ok(cap, r["offset"]), (i, r)
            emitted += 1
        st = dec.stats()
        assert st["frames_valid"] == len(recs)
    assert emitted > 10_000          # the mutated captures still carry many good frames


def test_block_layer_records_and_counts_are_the_declarations_and_the_firmwares():
    """Seeded valid and mutated blocks through decode's BlockLayer (the codec's fast
    path): a record exactly for the blocks the construct declaration accepts, the same
    record as one built from the declaration's fields, and the reason counts of the
    declaration and of the firmware's sh_packet.check."""
    from rigloop.codecs import sh_packet as shp
    P = paths.firmware_module("sh_packet", "shorthop_rx")
    rng = random.Random(19)
    layer, db, seq = decode.BlockLayer(), decode._sh_db(), P.SeqTracker()
    want, fw = dict.fromkeys(P.REASONS, 0), dict.fromkeys(P.REASONS, 0)
    blk, pl = bytearray(40), bytearray(32)
    s, statuses = 0, set()
    for i in range(2000):
        pl[:] = rng.randbytes(32)
        pl[0] &= 0x0F
        s = (s + rng.choice([1, 1, 1, 0, 3, -2])) & 0xFFFF
        P.build(blk, rng.choice([P.TYPE_INFO, P.TYPE_TX_STATUS]), s, pl)
        b = bytearray(blk)
        k = i % 6
        if k == 1:
            b[rng.randrange(40)] ^= 1 << rng.randrange(8)
        elif k in (2, 3):
            b[rng.choice([0, 1, 36, 37])] = rng.randrange(256)
            b[38:40] = binascii.crc_hqx(bytes(b[:38]), 0xFFFF).to_bytes(2, "big")
        elif k == 4 and i % 4 == 0:
            b = b[:rng.randrange(40)]                       # a cut block
        fw["bad_len" if len(b) != 40 else P.REASONS[P.check(b)]] += 1
        rec = layer.block(b, 0.5, {"offset": i})
        try:
            ok = shp.parse(b)
        except shp.BlockError as e:
            assert rec is None, (i, b.hex())
            want[e.reason] += 1
            continue
        want["ok"] += 1
        status = decode.SEQ_NAMES[seq.update(ok.seq)]
        statuses.add(status)
        msg = db.get_message_by_frame_id(ok.type_id)
        assert rec == {"layer": "shorthop", "t": 0.5, "type": ok.type, "seq": ok.seq, "seq_status": status,
                       "offset": i, "signals": decode._clean(msg.decode(ok.payload))}
        assert list(rec) == ["layer", "t", "type", "seq", "seq_status", "offset", "signals"]
    assert layer.counts == want == fw
    assert all(want.values()) and statuses == set(decode.SEQ_NAMES)
    assert (layer.seq.lost, layer.seq.duplicated, layer.seq.reordered) == (seq.lost, seq.duplicated, seq.reordered)


def _pre_codec_value(U, wt, payload, field):
    """An uplink word's value as decode computed it before the codecs (75b6265~1)."""
    if wt == U.WORD_SEV:
        names = ("none", "mild", "severe", "unknown")
        return {k: names[(payload >> (2 * i)) & 3] for i, k in enumerate(("stick_slip", "whirl", "bounce", "shock"))}
    if wt == U.WORD_FORMATION:
        fid = payload & 15
        return {"formation": None if fid == 15 else fid, "confidence": round((payload >> 4) / 15, 3)}
    if wt == U.WORD_LINK:
        return {"frames_ok_of_16": payload & 15, "snr_db": 3 * (payload >> 4)}
    return round(payload * U.SCALES[wt][1 if field else 0], 6)


def test_uplink_values_of_every_word_are_the_pre_codec_values():
    for field in (False, True):
        d = decode.UplinkDecoder(field=field)
        for wt in range(8):
            for p in range(256):
                got, want = d.value(wt, p), _pre_codec_value(d.U, wt, p, field)
                assert got == want and type(got) is type(want), (field, wt, p)
                if isinstance(want, dict):
                    assert list(got) == list(want)


# ---------------------------------------------------------------- samples layer
def _capture(blocks, gap=500, amp=3000, noise=300, seed=1):
    """ADC samples of bursts of ``blocks`` from the firmware modulator, with noise."""
    import array

    import numpy as np
    M = paths.firmware_module("tx_modem", "shorthop_tx")
    mod = M.Modulator(amp)
    rng = np.random.default_rng(seed)
    out = [np.zeros(gap)]
    buf = array.array("h", [0] * 4096)
    for b in blocks:
        assert mod.send(bytearray(b))
        while mod.busy():
            mod.fill(buf, 4096)
            out.append(np.frombuffer(buf, dtype=np.int16).astype(float).copy())
        out.append(np.zeros(gap))
    x = np.concatenate(out)
    return np.clip(np.round(x + rng.normal(0, noise, len(x))), -32768, 32767).astype(np.int16)


GOLD = [bytes.fromhex(b["block"]) for b in BLOCKS["blocks"]]


@pytest.mark.slow
def test_samples_layer_wav_npy_csv_and_mid_frame_start(tmp_path):
    import numpy as np
    from scipy.io import wavfile
    x = _capture(GOLD)
    wavfile.write(str(tmp_path / "c.wav"), 8000, x)
    np.save(tmp_path / "c.npy", x[1500:])                 # starts inside the first burst
    (tmp_path / "c.csv").write_text("adc\n" + "\n".join(map(str, x)) + "\n")
    recs, st = lines_stats(rigloop("decode", tmp_path / "c.wav", "--json"))
    assert [r["seq"] for r in recs] == [65535, 0, 3] and st["frames_valid"] == 3 and st["crc_failures"] == 0
    assert recs[0]["signals"]["DhWob"] == pytest.approx(180.5)
    recs, st = lines_stats(rigloop("decode", tmp_path / "c.npy", "--json"))
    assert [r["seq"] for r in recs] == [0, 3]             # the cut first burst is simply not there
    recs, st = lines_stats(rigloop("decode", tmp_path / "c.csv", "--json"))
    assert st["frames_valid"] == 3


@pytest.mark.slow
def test_samples_at_the_wrong_rate_are_detected_and_recovered(tmp_path):
    import numpy as np
    from scipy.signal import resample_poly
    x = _capture(GOLD, noise=100)
    x16 = np.round(resample_poly(x.astype(float), 2, 1)).astype(np.int16)
    np.save(tmp_path / "c16.npy", x16)                    # 16 kHz capture, no rate given
    p = rigloop("decode", tmp_path / "c16.npy", "--json")
    recs, st = lines_stats(p)
    assert "16000 Hz" in st["rate_note"] and "warning" in p.stderr
    assert st["frames_valid"] == 3
    recs, st = lines_stats(rigloop("decode", tmp_path / "c16.npy", "--rate", "16000", "--json"))
    assert st["frames_valid"] == 3 and "rate_note" not in st


def test_samples_with_nan_are_refused(tmp_path):
    import numpy as np
    np.save(tmp_path / "n.npy", np.array([0.0, float("nan"), 1.0] * 1000))
    p = rigloop("decode", tmp_path / "n.npy")
    assert p.returncode == 2 and "NaN" in p.stderr


def lines_stats(p):
    assert p.returncode == 0, p.stderr
    recs = lines(p.stdout)
    return recs[:-1], recs[-1]["stats"]


@pytest.mark.slow
def test_fuzz_sample_captures_never_emit_a_bad_block():
    """500 short sample captures (random, bursts with flipped samples, cut, scaled, clipped)
    through the receiver firmware's demodulator: no crash, only CRC-true blocks."""
    import numpy as np
    rng = np.random.default_rng(5)
    good = _capture(GOLD[:1], gap=200, noise=200)
    n_ok = 0
    for i in range(500):
        kind = i % 4
        if kind == 0:
            x = rng.integers(-32768, 32767, rng.integers(0, 6000)).astype(float)
        elif kind == 1:
            x = good.astype(float).copy()
            idx = rng.integers(0, len(x), rng.integers(1, 200))
            x[idx] = -x[idx]
        elif kind == 2:
            a, b = sorted(rng.integers(0, len(good), 2))
            x = np.concatenate([good[a:], good[:b]]).astype(float)
        else:
            x = np.clip(good * rng.uniform(0.01, 30.0), -32768, 32767)
        dec = decode.SamplesDecoder()
        recs = dec.feed(x, 8000.0)
        for r in recs:
            # the only block ever sent: anything else would be a corrupt block let through
            assert r["type"] == "ShInfo" and r["seq"] == 65535
            for k, v in BLOCKS["blocks"][0]["signals"].items():
                got = r["signals"][k]
                assert got == pytest.approx(v, abs=1e-6) if isinstance(got, (int, float)) else got
        assert dec.stats()["frames_valid"] == len(recs)
        n_ok += len(recs)
    assert n_ok > 100


# ---------------------------------------------------------------- live (--follow)
@pytest.mark.slow
def test_follow_a_serial_port_over_a_socket():
    """--follow --port with a pyserial URL: a TCP server plays the golden stream."""
    import socket
    import threading
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]

    def serve():
        c, _ = srv.accept()
        # pyserial flushes the input when it opens the port: send once the decoder reads
        threading.Event().wait(0.8)
        data = bytes.fromhex(BLOCKS["stream"])
        for i in range(0, len(data), 7):            # dribbled in small pieces
            c.sendall(data[i:i + 7])
        threading.Event().wait(0.5)
        c.close()
    th = threading.Thread(target=serve, daemon=True)
    th.start()
    p = rigloop("decode", "--follow", "--port", f"socket://127.0.0.1:{port}", "--duration", "4", "--json")
    th.join(5)
    srv.close()
    recs, st = lines_stats(p)
    assert [r["seq"] for r in recs] == [65535, 0, 3] and st["frames_valid"] == 3, (st, p.stderr)
    # the server hung up before --duration: reported, the frames kept, no traceback
    assert "disconnected" in st["read_error"] and "Traceback" not in p.stderr


def test_follow_a_can_bus(capsys):
    """--follow --interface virtual: frames sent on the bus while decode listens."""
    import threading
    import time

    import cantools
    from rigloop.cli import main
    db = cantools.database.load_file(str(paths.firmware_root() / "lib" / "toolbus.dbc"))
    m = db.get_message_by_name("DhDrilling")
    chan = "rigloop-test-follow"

    def send():
        time.sleep(0.5)
        with can.Bus(interface="virtual", channel=chan) as bus:
            for i in range(5):
                bus.send(can.Message(arbitration_id=m.frame_id, is_extended_id=False,
                                     data=m.encode({"DhWobN": 100.0 + i, "DhTorqueNm": 1.5, "DhBitRpm": 300.0})))
            bus.send(can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b"\0"))
    th = threading.Thread(target=send, daemon=True)
    th.start()
    rc = main(["decode", "--follow", "--interface", "virtual", "--channel", chan, "--duration", "1.5", "--json"])
    th.join(5)
    out = capsys.readouterr().out
    assert rc == 0
    recs = lines(out)
    st = recs.pop()["stats"]
    assert [r["signals"]["DhWobN"] for r in recs] == [100.0, 101.0, 102.0, 103.0, 104.0]
    assert st["frames_valid"] == 5 and st["unknown_ids"] == 1
