"""Host side of the serial link: COBS + CRC-16 framing of rig CAN messages.

The wire format is defined once, in ``firmware/lib/serial_frame.py`` (see its
docstring); this is an independent host implementation (stdlib ``binascii.crc_hqx``)
that the tests check against the firmware codec and the golden vectors in
``tests/vectors/serial_frames.json``.
"""
from __future__ import annotations

import binascii
from dataclasses import dataclass, field


def crc16_ccitt_false(data: bytes) -> int:
    return binascii.crc_hqx(data, 0xFFFF)


def cobs_encode(raw: bytes) -> bytes:
    out = bytearray()
    for chunk in raw.split(b"\x00"):
        while len(chunk) >= 254:
            out += bytes([255]) + chunk[:254]
            chunk = chunk[254:]
        out += bytes([len(chunk) + 1]) + chunk
    return bytes(out)


def cobs_decode(enc: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(enc):
        code = enc[i]
        if code == 0 or i + code > len(enc):
            raise ValueError("bad COBS code byte")
        out += enc[i + 1:i + code]
        i += code
        if code < 0xFF and i < len(enc):
            out.append(0)
    return bytes(out)


def encode_frame(can_id: int, data: bytes) -> bytes:
    """Wire bytes (COBS + delimiter) of one message.  Raises ValueError for an id
    outside 11 bits or more than 8 data bytes."""
    if not 0 <= can_id <= 0x7FF:
        raise ValueError(f"CAN id 0x{can_id:X} is not an 11-bit id")
    if len(data) > 8:
        raise ValueError(f"{len(data)} data bytes > 8")
    raw = bytes([can_id & 0xFF, can_id >> 8, len(data)]) + bytes(data)
    c = crc16_ccitt_false(raw)
    return cobs_encode(raw + bytes([c >> 8, c & 0xFF])) + b"\x00"


@dataclass
class FrameDecoder:
    """Stream decoder; errors are counted (same counters as the firmware codec)."""
    max_encoded: int = 15
    buf: bytearray = field(default_factory=bytearray)
    frames_ok: int = 0
    bad_crc: int = 0
    bad_len: int = 0
    bad_cobs: int = 0
    overrun: int = 0
    _skip: bool = False

    @property
    def errors(self) -> int:
        return self.bad_crc + self.bad_len + self.bad_cobs + self.overrun

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        out = []
        for b in data:
            if b != 0:
                if self._skip:
                    continue
                if len(self.buf) >= self.max_encoded:
                    self.overrun += 1
                    self.buf.clear()
                    self._skip = True
                    continue
                self.buf.append(b)
                continue
            enc = bytes(self.buf)
            self.buf.clear()
            if self._skip:
                self._skip = False
                continue
            if not enc:
                continue
            try:
                raw = cobs_decode(enc)
            except ValueError:
                self.bad_cobs += 1
                continue
            if len(raw) < 5 or raw[2] > 8 or len(raw) != 5 + raw[2] or raw[1] > 7:
                self.bad_len += 1
                continue
            c = crc16_ccitt_false(raw[:-2])
            if raw[-2:] != bytes([c >> 8, c & 0xFF]):
                self.bad_crc += 1
                continue
            self.frames_ok += 1
            out.append((raw[0] | raw[1] << 8, raw[3:-2]))
        return out
