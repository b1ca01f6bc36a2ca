"""Write tests/vectors/secoc.json: golden auth frames of the authenticated rig bus.

Made with the host's implementation (Python's ``hmac``, ``rigloop.codecs.secoc``);
tests/test_secoc.py holds the firmware (``firmware/lib/secoc.py``, its small-int
HMAC-SHA-256) to every frame on CPython and on MicroPython.  Run it only when the
layout changes on purpose: ``python tests/vectors/gen_secoc_vectors.py``.
"""
from __future__ import annotations

import json
import random
from pathlib import Path

from rigloop.codecs import secoc as S

OUT = Path(__file__).with_name("secoc.json")


def vectors() -> dict:
    r = random.Random(20261222)
    keys = [S.TEST_KEY, bytes(range(32)), bytes(r.randrange(256) for _ in range(32))]
    cases = []
    # one of each secured frame, edge counters (1, 0xFFFF, 0x10000, 2**32-1), epochs 1 and 65535
    secured = sorted(S.SECURED)
    for i, fid in enumerate(secured):
        dlc = {0x104: 2, 0x302: 4, 0x303: 2, 0x305: 1, 0x307: 1, 0x30A: 7}.get(fid, 8)
        data = bytes(r.randrange(256) for _ in range(dlc))
        key = keys[i % 3]
        epoch = (1, 2, 65535)[i % 3]
        counter = (1, 0xFFFF, 0x10000, 0x12345678, 0xFFFFFFFF)[i % 5]
        auth = S.SECURED[fid]
        cases.append({"key": key.hex(), "epoch": epoch, "counter": counter, "auth_id": auth,
                      "frames": [[fid, data.hex()]],
                      "auth": S.auth_frame(key, fid & 0xFF, [(fid, data)], epoch, counter).hex()})
    for i in range(3):                    # the controller's drive pair, and its SecStatus
        dw = bytes(r.randrange(256) for _ in range(4))
        td = bytes(r.randrange(256) for _ in range(4))
        key, epoch, counter = keys[i], (1, 7, 65535)[i], (1, 0x1FFFF, 0xFFFFFFFF)[i]
        cases.append({"key": key.hex(), "epoch": epoch, "counter": counter, "auth_id": S.CTRL_AUTH,
                      "frames": [[0x200, dw.hex()], [0x201, td.hex()]],
                      "auth": S.auth_frame(key, 0, [(0x200, dw), (0x201, td)], epoch, counter).hex()})
    st = bytes(r.randrange(256) for _ in range(8))
    cases.append({"key": keys[0].hex(), "epoch": 3, "counter": 9, "auth_id": S.CTRL_STATUS_AUTH,
                  "frames": [[S.SEC_STATUS, st.hex()]],
                  "auth": S.auth_frame(keys[0], S.SEC_STATUS & 0xFF, [(S.SEC_STATUS, st)], 3, 9).hex()})
    return {"doc": "auth frames (AuthLink, AuthFresh LE, 40-bit MAC) of firmware/lib/secoc.py's layout; "
                   "made by tests/vectors/gen_secoc_vectors.py with Python's hmac",
            "cases": cases}


if __name__ == "__main__":
    OUT.write_text(json.dumps(vectors(), indent=1) + "\n")
    print(f"wrote {OUT}")
