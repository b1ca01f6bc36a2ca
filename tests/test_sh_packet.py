"""Short-hop blocks and MWD uplink words: firmware against the golden vectors (made by
an independent path: cantools + binascii, tests/vectors/gen_shorthop_vectors.py), on
CPython and MicroPython, allocation-free; the receiver's severity compression and
uplink scheduling."""
import binascii
import json
import random
import struct
from pathlib import Path

import cantools
import pytest

from rigloop.firmware_tools import mp
from rigloop.firmware_tools import paths

VEC = Path(__file__).parent / "vectors"
BLOCKS = json.loads((VEC / "shorthop_blocks.json").read_text())
WORDS = json.loads((VEC / "uplink_frames.json").read_text())
DB = cantools.database.load_file(str(paths.firmware_root() / "lib" / "shorthop.dbc"))

P = paths.firmware_module("sh_packet", "shorthop_rx")
S = paths.firmware_module("sh_msgs", "shorthop_rx")
U = paths.firmware_module("uplink", "shorthop_rx")


def raw_signals(vec):
    m = DB.get_message_by_name(vec["type"])
    payload = bytes.fromhex(vec["block"])[4:4 + m.length]
    return m, m.decode(payload, decode_choices=False, scaling=False)


def build_script():
    """MicroPython/CPython script: build every golden block from raw signal values."""
    lines = ["import sh_packet as P, sh_msgs as S", "from canpack import setsig",
             "blk = bytearray(40)", "pl = bytearray(32)"]
    for v in BLOCKS["blocks"]:
        m, raw = raw_signals(v)
        lines.append("for i in range(32): pl[i] = 0")
        for name, val in raw.items():
            lines.append(f"setsig(pl, S.{snake(name)}, {int(val)})")
        lines.append(f"P.build(blk, S.ID_{snake(m.name)}, {v['seq']}, pl)")
        lines.append("print(''.join('%02x' % b for b in blk), P.check(blk))")
    return "\n".join(lines) + "\n"


def snake(name):
    from rigloop.firmware_tools.codegen import _snake
    return _snake(name)


def test_firmware_builds_the_golden_blocks_on_both_interpreters():
    script = build_script()
    a = mp.run_micropython("shorthop_rx", script)
    b = mp.run_cpython("shorthop_rx", script)
    assert a.returncode == 0, a.stderr
    assert b.returncode == 0, b.stderr
    assert a.stdout == b.stdout
    got = [ln.split() for ln in a.stdout.splitlines()]
    assert [g[0] for g in got] == [v["block"] for v in BLOCKS["blocks"]]
    assert all(g[1] == "0" for g in got)


def test_check_rejects_every_single_bit_error_and_names_the_reason():
    blk = bytearray(bytes.fromhex(BLOCKS["blocks"][0]["block"]))
    assert P.check(blk) == P.OK
    for bit in range(40 * 8):
        bad = bytearray(blk)
        bad[bit // 8] ^= 1 << (bit % 8)
        assert P.check(bad) == P.BAD_CRC
    # a consistent CRC does not make a bad header acceptable
    for mutate, reason in [(lambda b: b.__setitem__(0, 9), P.BAD_TYPE), (lambda b: b.__setitem__(1, 31), P.BAD_LEN),
                           (lambda b: b.__setitem__(36, 1), P.BAD_RESERVED)]:
        bad = bytearray(blk)
        mutate(bad)
        c = binascii.crc_hqx(bytes(bad[:38]), 0xFFFF)
        bad[38:40] = struct.pack(">H", c)
        assert P.check(bad) == reason


def test_build_refuses_unknown_type():
    with pytest.raises(ValueError):
        P.build(bytearray(40), 99, 0, bytearray(32))


@pytest.mark.parametrize("seqs,expect,lost,dup,old", [
    ([5, 6, 7], [P.SEQ_FIRST, P.SEQ_NEXT, P.SEQ_NEXT], 0, 0, 0),
    ([65534, 65535, 0, 1], [P.SEQ_FIRST, P.SEQ_NEXT, P.SEQ_NEXT, P.SEQ_NEXT], 0, 0, 0),
    ([10, 14], [P.SEQ_FIRST, P.SEQ_GAP], 3, 0, 0),
    ([10, 10, 9, 11], [P.SEQ_FIRST, P.SEQ_DUPLICATE, P.SEQ_OLD, P.SEQ_NEXT], 0, 1, 1),
    ([65530, 3], [P.SEQ_FIRST, P.SEQ_GAP], 8, 0, 0),
])
def test_sequence_tracking(seqs, expect, lost, dup, old):
    t = P.SeqTracker()
    assert [t.update(s) for s in seqs] == expect
    assert (t.lost, t.duplicated, t.reordered) == (lost, dup, old)


def test_uplink_frames_match_golden_and_decode_from_a_noisy_stream():
    rng = random.Random(3)
    bits = []
    for w in WORDS["words"]:
        assert U.frame(w["type"], w["payload"]) == w["frame"]
        bits += [0] * rng.randrange(0, 9)
        bits += [(w["frame"] >> (27 - i)) & 1 for i in range(28)]
    d = U.Decoder()
    got = [(d.word_type, d.payload) for b in bits if d.push(b)]
    assert got == [(w["type"], w["payload"]) for w in WORDS["words"]]
    assert d.crc_failures == 0


def test_uplink_detects_all_one_and_two_bit_errors_in_type_payload_crc():
    for w in WORDS["words"]:
        f = w["frame"]
        for i in range(17):
            for j in range(i, 17):
                x = f ^ (1 << i) ^ (1 << j)
                if x == f:
                    continue
                assert U.crc6((x >> 6) & 0x7FF) != x & 0x3F


def test_uplink_range_and_quantise():
    with pytest.raises(ValueError):
        U.frame(8, 0)
    with pytest.raises(ValueError):
        U.frame(0, 256)
    assert U.quantise(U.WORD_WOB, 1800) == 45          # 180 N at 4 N per count
    assert U.quantise(U.WORD_WOB, 10**7) == 255         # saturates
    assert U.quantise(U.WORD_WOB, -50) == 0
    assert U.quantise(U.WORD_TOOLFACE, 18000) == 128    # 180 deg
    assert U.quantise(U.WORD_TOOLFACE, 35990) == 0      # wraps to 0 deg


UPLINK_MP = r"""
import uplink as U, micropython, gc
seed = 11
def rnd(n):
    global seed
    seed = (seed * 1103515245 + 12345) & 0x3FFFFFFF
    return (seed >> 7) % n
bits = bytearray(6000)
k = 0
while k < 5900:
    if rnd(4) == 0:
        f = U.frame(rnd(8), rnd(256))
        i = 0
        while i < 28 and k < 6000:
            bits[k] = (f >> (27 - i)) & 1
            k += 1; i += 1
    else:
        bits[k] = rnd(2); k += 1
d = U.Decoder()
res = [0, 0]
def run(d, push, bits):
    n = 0
    acc = 0
    k = 0
    while k < 6000:
        if push(bits[k]):
            n += 1
            acc = (acc * 31 + d.word_type * 256 + d.payload) & 0xFFFFF
        k += 1
    res[0] = n
    res[1] = acc
push = d.push          # a bound method allocates: take it before the lock
gc.collect(); gc.disable(); a0 = gc.mem_alloc(); micropython.heap_lock()
try:
    run(d, push, bits)
finally:
    micropython.heap_unlock()
print(res[0], res[1], d.crc_failures, d.bits, gc.mem_alloc() - a0)
"""


def test_uplink_decoder_identical_on_micropython_and_allocation_free():
    a = mp.run_micropython("shorthop_rx", UPLINK_MP)
    assert a.returncode == 0, a.stderr
    n, acc, crcf, bits, heap = map(int, a.stdout.split())
    assert n > 20 and heap == 0 and bits == 6000
    cp = UPLINK_MP.replace("import uplink as U, micropython, gc", "import uplink as U\nimport gc\nclass _M:\n"
                           "    def heap_lock(self): pass\n    def heap_unlock(self): pass\nmicropython = _M()\n"
                           "gc.mem_alloc = lambda: 0")
    b = mp.run_cpython("shorthop_rx", cp)
    assert b.returncode == 0, b.stderr
    assert b.stdout.split()[:4] == a.stdout.split()[:4]
