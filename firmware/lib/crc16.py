"""CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0).

Check value: crc16(b"123456789") == 0x29B1.  Table-driven because MicroPython has
no ``binascii.crc_hqx``; the CRC-32 of ``binascii`` would return values >= 2**30,
i.e. heap-allocated big ints on 32-bit boards, so the frames use this 16-bit CRC.
"""
import array


def _make_table():
    t = array.array("H", [0] * 256)
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) if c & 0x8000 else (c << 1)
        t[i] = c & 0xFFFF
    return t


TABLE = _make_table()


def crc16(buf, start=0, end=-1, crc=0xFFFF):
    """CRC of ``buf[start:end]`` (``end=-1`` means ``len(buf)``); allocation-free."""
    if end < 0:
        end = len(buf)
    t = TABLE
    i = start
    while i < end:
        crc = ((crc << 8) & 0xFF00) ^ t[((crc >> 8) ^ buf[i]) & 0xFF]
        i += 1
    return crc
