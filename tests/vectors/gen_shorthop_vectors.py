"""Write tests/vectors/shorthop_blocks.json and uplink_frames.json from an independent
path: cantools encodes the payload from shorthop.dbc, binascii.crc_hqx computes the
CRC-16/CCITT-FALSE, the uplink CRC-6 is a polynomial division written here.  The
firmware (CPython and MicroPython) and the host decoders are tested against these files.

Run from the repository root: python tests/vectors/gen_shorthop_vectors.py
"""
import binascii
import json
import struct
from pathlib import Path

import cantools

HERE = Path(__file__).parent
DB = cantools.database.load_file(str(HERE.parents[1] / "firmware" / "lib" / "shorthop.dbc"))
SYNC = bytes.fromhex("1acffc1d")

INFO_CASES = [
    ("quiet drilling", 65535, {"InfoTime": 12.3, "InfoStatus": 0x10 | 0x20, "SevStickSlip": 0, "SevWhirl": 0,
                          "SevBounce": 0, "SevShock": 0, "StickSlipIndex": 0.0625, "DhWob": 180.5,
                          "DhTorque": 1.23, "BitRpm": 300.0, "LatAccRms": 2.5, "AxAccRms": 1.25,
                          "WhirlFraction": 0.05078125, "WobMinRatio": 0.8984375, "Formation": 255,
                          "FormationConf": 0.0, "DysClass": 255, "DysConf": 0.0, "Inclination": 655.35,
                          "Toolface": 655.35, "OrientStatus": 0}),
    ("severe whirl, negative values", 0, {"InfoTime": 1677721.5, "InfoStatus": 0x01, "SevStickSlip": 1,
                          "SevWhirl": 2, "SevBounce": 0, "SevShock": 2, "StickSlipIndex": 255.99609375,
                          "DhWob": -838860.8, "DhTorque": -83886.08, "BitRpm": -3276.8, "LatAccRms": 655.35,
                          "AxAccRms": 0.0, "WhirlFraction": 0.99609375, "WobMinRatio": 0.0, "Formation": 3,
                          "FormationConf": 0.5, "DysClass": 2, "DysConf": 0.99609375, "Inclination": 12.34,
                          "Toolface": 359.99, "OrientStatus": -201}),
]
STATUS_CASES = [
    ("boot status", 3, {"StatusTime": 0.0, "BootCount": 7, "ConfigCrc": 0x29B1, "PackagesSent": 0,
                        "PackagesDropped": 0, "SaturatedMask": 0x1FFF, "StepOverruns": 3, "WindowMs": 512}),
]


def crc6(v11):
    """x^6 + x + 1 over 11 bits, MSB first: remainder of v11 * x^6 divided by the polynomial."""
    r = v11 << 6
    for i in range(16, 5, -1):
        if r >> i & 1:
            r ^= 0b1000011 << (i - 6)
    return r & 0x3F


def block(msg_name, seq, sig):
    m = DB.get_message_by_name(msg_name)
    payload = m.encode(sig)
    body = bytes([m.frame_id, m.length]) + struct.pack("<H", seq) + payload.ljust(32, b"\0") + b"\0\0"
    return body + struct.pack(">H", binascii.crc_hqx(body, 0xFFFF))


def main():
    blocks = []
    for note, seq, sig in INFO_CASES:
        blocks.append({"note": note, "type": "ShInfo", "seq": seq, "signals": sig, "block": block("ShInfo", seq, sig).hex()})
    for note, seq, sig in STATUS_CASES:
        blocks.append({"note": note, "type": "ShTxStatus", "seq": seq, "signals": sig,
                       "block": block("ShTxStatus", seq, sig).hex()})
    stream = b"\x00\x1a\xcf" + b"".join(SYNC + bytes.fromhex(b["block"]) for b in blocks) + b"\x1a\xcf\xfc"
    (HERE / "shorthop_blocks.json").write_text(json.dumps(
        {"sync": SYNC.hex(), "blocks": blocks, "stream": stream.hex(),
         "stream_note": "junk, the blocks each behind the sync, a cut sync at the end"}, indent=1) + "\n")
    words = []
    for t, p in [(0, 0), (0, 0b10011001), (1, 0x53), (2, 45), (6, 255), (7, 0xA3), (5, 1)]:
        v = t << 8 | p
        words.append({"type": t, "payload": p, "frame": (0b11100010010 << 17) | (v << 6) | crc6(v)})
    (HERE / "uplink_frames.json").write_text(json.dumps({"frame_bits": 28, "words": words}, indent=1) + "\n")


if __name__ == "__main__":
    main()
