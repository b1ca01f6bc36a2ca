"""Host side of the serial link: COBS + CRC-16 framing of rig CAN messages.

The wire format is defined once, in ``firmware/lib/serial_frame.py`` (see its
docstring); the host's codec is the construct declaration in
:mod:`rigloop.codecs.serial_frame`, checked against the firmware codec and the
golden vectors in ``tests/vectors/serial_frames.json``.  This module streams with
that module's fast paths (``build_fast``, ``decode_fast``: the same bytes and the
same errors as the declaration, tested; construct itself is ~20 times slower per
frame than the HIL's serial transport can afford).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from rigloop.codecs import serial_frame as codec


def encode_frame(can_id: int, data: bytes) -> bytes:
    """Wire bytes (COBS + delimiter) of one message.  Raises ValueError
    (``codec.LengthError``) for an id outside 11 bits or more than 8 data bytes."""
    codec.check_message(can_id, data)
    return codec.build_fast(can_id, data)


@dataclass
class FrameDecoder:
    """Stream decoder; errors are counted (same counters as the firmware codec:
    ``bad_crc``, ``bad_len``, ``bad_cobs``, ``overrun``), never raised."""
    max_encoded: int = codec.MAX_ENCODED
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
        """Decode ``data`` (any chunk of the byte stream); returns the complete valid
        frames ``(can_id, payload)`` in it, in order.  A partial frame is kept for
        the next call; a bad frame is counted and dropped."""
        out = []
        decode = codec.decode_fast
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
            got = decode(enc)
            if isinstance(got, str):
                setattr(self, got, getattr(self, got) + 1)
                continue
            self.frames_ok += 1
            out.append(got)
        return out
