"""Serial framing of rig CAN messages: COBS + CRC-16, 0x00-delimited.

This module is the single definition of the serial wire format (docs in
firmware/README.md, golden vectors in tests/vectors/serial_frames.json, which the
host codecs are tested against too: the construct declaration rigloop.codecs.serial_frame
and the HIL's streaming decoder in rigloop.boards.serial_link).

Frame before stuffing (``raw``)::

    id_lo  id_hi  dlc  data[dlc]  crc_hi  crc_lo
    - id: 11-bit CAN identifier, little-endian u16 (bits 11..15 zero)
    - dlc: 0..8, and the raw length must be exactly 5 + dlc
    - crc: CRC-16/CCITT-FALSE over id_lo..data[dlc-1], big-endian

On the wire: ``COBS(raw)`` followed by one 0x00 delimiter; at most 15 bytes.

Errors are counted, never raised: ``bad_crc``, ``bad_len`` (size does not match
dlc, dlc > 8, id > 0x7FF), ``bad_cobs`` (a code byte pointing past the end),
``overrun`` (no delimiter within MAX_ENCODED bytes).  A bad frame is dropped and
the decoder resynchronises on the next 0x00.
"""
from crc16 import crc16

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

MAX_RAW = const(13)      # 2 id + 1 dlc + 8 data + 2 crc
MAX_ENCODED = const(15)  # 1 COBS code byte + 13 raw bytes (+1 spare), delimiter excluded


class FrameCodec:
    """Allocation-free encoder/decoder.  Buffers are allocated once here.

    After :meth:`feed` returns True, the message is in ``can_id``, ``dlc`` and
    ``data[0:dlc]`` until the next call.
    """

    def __init__(self):
        self.raw = bytearray(MAX_RAW)
        self.rx = bytearray(MAX_ENCODED + 1)
        self.rx_n = 0
        self.data = bytearray(8)
        self.can_id = 0
        self.dlc = 0
        self.frames_ok = 0
        self.bad_crc = 0
        self.bad_len = 0
        self.bad_cobs = 0
        self.overrun = 0
        self._skip = False  # discarding bytes until the next delimiter after an overrun

    def errors(self):
        return self.bad_crc + self.bad_len + self.bad_cobs + self.overrun

    def encode(self, can_id, data, dlc, out):
        """Write the wire bytes of one message into ``out`` (>= 16 bytes);
        returns the count including the delimiter."""
        raw = self.raw
        raw[0] = can_id & 0xFF
        raw[1] = (can_id >> 8) & 0x07
        raw[2] = dlc
        i = 0
        while i < dlc:
            raw[3 + i] = data[i]
            i += 1
        c = crc16(raw, 0, 3 + dlc)
        raw[3 + dlc] = (c >> 8) & 0xFF
        raw[4 + dlc] = c & 0xFF
        n_raw = 5 + dlc
        # COBS (frames are < 254 bytes, so one code byte per zero run)
        code_pos = 0
        n = 1
        code = 1
        i = 0
        while i < n_raw:
            b = raw[i]
            if b == 0:
                out[code_pos] = code
                code_pos = n
                n += 1
                code = 1
            else:
                out[n] = b
                n += 1
                code += 1
            i += 1
        out[code_pos] = code
        out[n] = 0
        return n + 1

    def feed(self, b):
        """Feed one received byte; True when a valid frame has just completed."""
        if b != 0:
            if self._skip:
                return False
            if self.rx_n >= MAX_ENCODED:
                self.overrun += 1
                self.rx_n = 0
                self._skip = True
                return False
            self.rx[self.rx_n] = b
            self.rx_n += 1
            return False
        # delimiter
        n = self.rx_n
        self.rx_n = 0
        if self._skip:
            self._skip = False
            return False
        if n == 0:
            return False  # idle delimiter, not an error
        return self._decode(n)

    def _decode(self, n):
        rx = self.rx
        raw = self.raw
        i = 0
        m = 0
        while i < n:
            code = rx[i]
            if i + code > n:
                self.bad_cobs += 1
                return False
            j = 1
            while j < code:
                if m >= MAX_RAW:
                    self.bad_len += 1
                    return False
                raw[m] = rx[i + j]
                m += 1
                j += 1
            i += code
            if code < 0xFF and i < n:
                if m >= MAX_RAW:
                    self.bad_len += 1
                    return False
                raw[m] = 0
                m += 1
        if m < 5:
            self.bad_len += 1
            return False
        dlc = raw[2]
        if dlc > 8 or m != 5 + dlc or raw[1] > 0x07:
            self.bad_len += 1
            return False
        c = crc16(raw, 0, 3 + dlc)
        if raw[3 + dlc] != ((c >> 8) & 0xFF) or raw[4 + dlc] != (c & 0xFF):
            self.bad_crc += 1
            return False
        self.can_id = raw[0] | (raw[1] << 8)
        self.dlc = dlc
        d = self.data
        i = 0
        while i < dlc:
            d[i] = raw[3 + i]
            i += 1
        while i < 8:
            d[i] = 0
            i += 1
        self.frames_ok += 1
        return True
