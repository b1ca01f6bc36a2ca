"""The serial frame of rig CAN messages (COBS + CRC-16, 0x00-delimited), declared
with construct.

The format is defined in ``firmware/lib/serial_frame.py`` (its docstring; the
firmware keeps its own allocation-free codec); this declaration is checked against
it and against the golden vectors ``tests/vectors/serial_frames.json`` in
``tests/test_codecs.py``.

Frame before stuffing (:data:`RAW_FRAME`)::

    can_id  u16 little-endian, 0..0x7FF (11-bit CAN id)
    dlc     u8  0..8 (built from len(data))
    data    dlc bytes
    crc     u16 big-endian, CRC-16/CCITT-FALSE over can_id..data
    (nothing after: the raw length is exactly 5 + dlc)

On the wire (:data:`WIRE_FRAME`): ``COBS(raw)`` then one 0x00 delimiter, at most
:data:`MAX_ENCODED` bytes before the delimiter.

Errors (all :class:`FrameError`, a ``ValueError``), checked in the firmware's order
so that their ``reason`` is the firmware counter that the same bytes would bump:
:class:`OverrunError` (``overrun``: more than MAX_ENCODED bytes before the
delimiter), :class:`CobsError` (``bad_cobs``: a COBS code byte pointing past the
end), :class:`LengthError` (``bad_len``: raw size not 5 + dlc, dlc > 8, id > 0x7FF),
:class:`CrcError` (``bad_crc``), and :class:`DelimiterError` (no 0x00 at the end:
a cut frame, which the firmware would simply wait on).

``rigloop.boards.serial_link`` uses this module through its fast paths,
:func:`build_fast` and :func:`decode_fast`, which ``tests/test_codecs.py`` holds
to this declaration byte for byte and error for error: construct builds a frame
in ~70 us and parses one in ~85 us (compiled: ~45 and ~80 us), against ~4 us for
the fast paths, and the HIL's serial transport moves thousands of frames per
second.
"""
from __future__ import annotations

from construct import (Bytes, Checksum, ChecksumError, ConstructError, Int8ul, Int16ub, Int16ul, NullTerminated,
                       RawCopy, Rebuild, StreamError, Struct, Terminated, TerminatedError, Tunnel, len_,
                       this)

from .common import CodecError, Expect, Remaining, crc16

MAX_ID = 0x7FF
MAX_DLC = 8
MAX_RAW = 13       # 2 id + 1 dlc + 8 data + 2 crc
MAX_ENCODED = 15   # bytes before the delimiter (1 COBS code byte + 13 raw + 1 spare)
DELIMITER = b"\x00"


class FrameError(CodecError):
    """Bytes that are not one valid serial frame."""


class OverrunError(FrameError):
    """More than :data:`MAX_ENCODED` bytes before the delimiter."""
    reason = "overrun"


class CobsError(FrameError):
    """A COBS code byte that is 0 or points past the end of the frame."""
    reason = "bad_cobs"


class LengthError(FrameError):
    """Raw frame size not 5 + dlc (too short, too long, cut), dlc > 8 or id > 0x7FF."""
    reason = "bad_len"


class CrcError(FrameError):
    """The CRC-16 does not match the id, dlc and data bytes."""
    reason = "bad_crc"


class DelimiterError(FrameError):
    """No 0x00 delimiter at the end of the wire bytes (a cut frame)."""
    reason = "no_delimiter"


class Cobs(Tunnel):
    """Consistent-overhead byte stuffing of the whole ``subcon`` (no 0x00 in the
    output).  Parsing follows the firmware's decoder: more than ``max_encoded``
    bytes is an :class:`OverrunError`, a code byte past the end a
    :class:`CobsError`, and output beyond ``max_decoded`` bytes a
    :class:`LengthError` as soon as it is exceeded (the firmware's fixed buffer)."""

    def __init__(self, subcon, max_encoded: int, max_decoded: int):
        super().__init__(subcon)
        self.max_encoded = max_encoded
        self.max_decoded = max_decoded

    def _decode(self, data, context, path):
        n = len(data)
        if n > self.max_encoded:
            raise OverrunError(f"{n} bytes before the delimiter, at most {self.max_encoded}")
        out = bytearray()
        i = 0
        while i < n:
            code = data[i]
            if code == 0 or i + code > n:
                raise CobsError(f"COBS code byte {code} at {i} points past the end ({n} bytes)")
            out += data[i + 1:i + code]
            i += code
            if code < 0xFF and i < n:
                out.append(0)
            if len(out) > self.max_decoded:
                raise LengthError(f"more than {self.max_decoded} bytes after COBS decoding")
        return bytes(out)

    def _encode(self, data, context, path):
        out = bytearray()
        for chunk in bytes(data).split(b"\x00"):
            while len(chunk) >= 254:
                out.append(255)
                out += chunk[:254]
                chunk = chunk[254:]
            out.append(len(chunk) + 1)
            out += chunk
        return bytes(out)


#: The frame before stuffing.  Build from ``{"fields": {"value": {"can_id": .., "data": ..}}}``.
RAW_FRAME = Struct(
    "fields" / RawCopy(Struct(
        "can_id" / Expect(Int16ul, lambda v, _: v <= MAX_ID, LengthError, "an 11-bit CAN id (<= 0x7FF)"),
        "dlc" / Rebuild(Expect(Int8ul, lambda v, _: v <= MAX_DLC, LengthError, "dlc 0..8"), len_(this.data)),
        "data" / Bytes(this.dlc),
    )),
    Remaining(2, LengthError),      # the size is checked before the CRC, as in the firmware
    "crc" / Checksum(Int16ub, crc16, this.fields.data),
    Terminated,
)

#: One frame on the wire: COBS(raw) + 0x00.
WIRE_FRAME = NullTerminated(Cobs(RAW_FRAME, MAX_ENCODED, MAX_RAW), term=DELIMITER)

# construct's own errors, and what they mean in this format
_ERRORS = ((ChecksumError, CrcError), (StreamError, LengthError), (TerminatedError, LengthError))


def _named(e: ConstructError) -> FrameError:
    for kind, named in _ERRORS:
        if isinstance(e, kind):
            return named(str(e))
    return FrameError(str(e))


def check_message(can_id: int, data: bytes) -> None:
    """Raise :class:`LengthError` (a ValueError) for an id outside 0..0x7FF or more
    than 8 data bytes: what a frame can carry."""
    if not 0 <= can_id <= MAX_ID:
        raise LengthError(f"CAN id 0x{can_id:X} is not an 11-bit id")
    if len(data) > MAX_DLC:
        raise LengthError(f"{len(data)} data bytes > {MAX_DLC}")


def build(can_id: int, data: bytes) -> bytes:
    """Wire bytes (COBS + delimiter) of one message.

    Raises :class:`LengthError` (a ValueError) for an id outside 0..0x7FF or more
    than 8 data bytes."""
    check_message(can_id, data)
    return WIRE_FRAME.build({"fields": {"value": {"can_id": can_id, "data": bytes(data)}}})


def parse(wire: bytes) -> tuple[int, bytes]:
    """``(can_id, data)`` of one frame's wire bytes (COBS bytes, then the 0x00
    delimiter as the last byte).

    Raises a :class:`FrameError` subclass naming the failure; its ``reason`` is the
    firmware counter the same bytes would increment."""
    wire = bytes(wire)
    i = wire.find(0)
    if i < 0:
        if len(wire) > MAX_ENCODED:
            raise OverrunError(f"{len(wire)} bytes and no delimiter")
        raise DelimiterError(f"no 0x00 delimiter in {len(wire)} bytes (cut frame?)")
    if i != len(wire) - 1:
        raise DelimiterError(f"delimiter at {i}, not at the end ({len(wire)} bytes): more than one frame")
    return parse_encoded(wire[:-1])


def parse_encoded(enc: bytes) -> tuple[int, bytes]:
    """``(can_id, data)`` of the COBS bytes of one frame (without the delimiter);
    errors as :func:`parse`."""
    try:
        f = WIRE_FRAME.parse(bytes(enc) + DELIMITER).fields.value
    except FrameError:
        raise
    except ConstructError as e:
        raise _named(e) from e
    return f.can_id, f.data


def build_fast(can_id: int, data: bytes) -> bytes:
    """The fast path of :func:`build` for streaming encoders: the same wire bytes
    (tested), about 10 times faster.  The caller guarantees ``0 <= can_id <= 0x7FF``
    and ``len(data) <= 8`` (not checked here)."""
    raw = bytes((can_id & 0xFF, can_id >> 8, len(data))) + bytes(data)
    c = crc16(raw)
    out = bytearray()
    for chunk in (raw + bytes((c >> 8, c & 0xFF))).split(b"\x00"):   # raw < 254 bytes: one code per run
        out.append(len(chunk) + 1)
        out += chunk
    out.append(0)
    return bytes(out)


def decode_fast(enc: bytes) -> tuple[int, bytes] | str:
    """The fast path of :func:`parse_encoded` for streaming decoders: ``(can_id,
    data)``, or the failure's reason (``"overrun"``, ``"bad_cobs"``, ``"bad_len"``,
    ``"bad_crc"``) as a string instead of an exception.  Same result as the
    declaration on every input (tested); about 20 times faster."""
    n = len(enc)
    if n > MAX_ENCODED:
        return "overrun"
    raw = bytearray()
    i = 0
    while i < n:
        code = enc[i]
        if code == 0 or i + code > n:
            return "bad_cobs"
        raw += enc[i + 1:i + code]
        i += code
        if code < 0xFF and i < n:
            raw.append(0)
        if len(raw) > MAX_RAW:
            return "bad_len"
    m = len(raw)
    if m < 5 or raw[1] > 7 or raw[2] > MAX_DLC or m != 5 + raw[2]:
        return "bad_len"
    if crc16(raw[:-2]) != (raw[-2] << 8 | raw[-1]):
        return "bad_crc"
    return raw[0] | raw[1] << 8, bytes(raw[3:-2])
