"""The MWD uplink word (a 28-bit frame) and its structured payloads, declared with
construct.

The format is defined in ``firmware/lib/uplink.py`` (its docstring; the firmware
keeps its bit-serial decoder); ``tests/test_codecs.py`` checks this declaration
against it and the golden vectors ``tests/vectors/uplink_frames.json``.

Frame (:data:`FRAME`): the 28 bits sent MSB first, held in 4 bytes big-endian (the
top 4 bits zero), i.e. ``int.from_bytes(FRAME.build(...), "big")`` is the frame as
the firmware's ``uplink.frame`` returns it::

    sync     11 bits  Const 0b11100010010 (Barker-11)
    type      3 bits  Enum WORD_NAMES: sev formation wob torque rpm incl toolface link
    payload   8 bits
    crc       6 bits  CRC-6 (x^6 + x + 1, init 0, MSB first) over type << 8 | payload

Payloads with fields (:data:`PAYLOADS`; the others are one unsigned count):

    sev        shock | bounce | whirl | stick_slip, 2 bits each, MSB first
               (Enum none mild severe unknown); stick-slip is the low 2 bits
    formation  confidence (high 4 bits, /15) | formation id (low 4 bits, 15 = none)
    link       snr (high 4 bits, 3 dB steps) | frames ok of the last 16 (low 4 bits)

Errors (:class:`UplinkError`, a ``ValueError``): :class:`UplinkSyncError`
(``reason`` ``bad_sync``: the 11 high bits are not the sync; the firmware's decoder
skips such a bit position), :class:`UplinkCrcError` (``bad_crc``: the firmware
counts ``crc_failures``), :class:`UplinkRangeError` (``out_of_range``: a frame
outside 28 bits, a type outside 0..7 or a payload outside 0..255).

``rigloop.downhole.decode`` takes the payload fields from the fast path
:func:`payload_fields_fast` (shifts and masks), which ``tests/test_codecs.py`` holds
to :func:`payload_fields` (the BitStructs) on every word type and payload: construct
parses a payload in ~16-28 us, the fast path in ~0.3 us.
"""
from __future__ import annotations

from typing import NamedTuple

from construct import (BitsInteger, BitStruct, Checksum, ChecksumError, Const, ConstError, ConstructError,
                       Enum, EnumIntegerString)

from .common import CodecError

FRAME_BITS = 28
SYNC = 0b11100010010
SYNC_BITS = 11
CRC_BITS = 6
WORD_NAMES = ("sev", "formation", "wob", "torque", "rpm", "incl", "toolface", "link")
SEVERITY_NAMES = ("none", "mild", "severe", "unknown")
NO_FORMATION = 15


class UplinkError(CodecError):
    """Not a valid uplink frame or word."""


class UplinkSyncError(UplinkError):
    """The frame's 11 high bits are not the Barker-11 sync."""
    reason = "bad_sync"


class UplinkCrcError(UplinkError):
    """The CRC-6 does not match the type and payload."""
    reason = "bad_crc"


class UplinkRangeError(UplinkError):
    """A frame of more than 28 bits, a type outside 0..7 or a payload outside 0..255."""
    reason = "out_of_range"


def crc6(v11: int) -> int:
    """CRC-6 (polynomial x^6 + x + 1, init 0, MSB first, not reflected) of the 11-bit
    value ``type << 8 | payload``."""
    crc = 0
    for i in range(10, -1, -1):
        fb = ((v11 >> i) & 1) ^ (crc >> 5)
        crc = ((crc << 1) & 0x3F) ^ (0x03 if fb else 0)
    return crc


def _type_id(t) -> int:
    if isinstance(t, EnumIntegerString):
        return t.intvalue
    return WORD_NAMES.index(t) if isinstance(t, str) else int(t)


WORD_TYPE = Enum(BitsInteger(3), **{n: i for i, n in enumerate(WORD_NAMES)})

#: The 28-bit frame in 4 bytes, big-endian.  Build from ``{"type", "payload"}``.
FRAME = BitStruct(
    "spare" / Const(0, BitsInteger(32 - FRAME_BITS)),
    "sync" / Const(SYNC, BitsInteger(SYNC_BITS)),
    "type" / WORD_TYPE,
    "payload" / BitsInteger(8),
    "crc" / Checksum(BitsInteger(CRC_BITS), crc6, lambda c: _type_id(c.type) << 8 | c.payload),
)

SEVERITY = Enum(BitsInteger(2), **{n: i for i, n in enumerate(SEVERITY_NAMES)})

#: The word types whose payload has fields (one byte each).
PAYLOADS = {
    "sev": BitStruct("shock" / SEVERITY, "bounce" / SEVERITY, "whirl" / SEVERITY, "stick_slip" / SEVERITY),
    "formation": BitStruct("confidence" / BitsInteger(4), "formation" / BitsInteger(4)),
    "link": BitStruct("snr_3db" / BitsInteger(4), "frames_ok_of_16" / BitsInteger(4)),
}


class Word(NamedTuple):
    """A checked uplink word: type name (WORD_NAMES), type id 0..7, payload 0..255."""
    type: str
    type_id: int
    payload: int


def build_frame(word_type: str | int, payload: int) -> int:
    """The 28-bit frame (an int, MSB sent first) of a word; ``word_type`` a name
    or 0..7.  Raises :class:`UplinkRangeError` outside the ranges."""
    if not (word_type in WORD_NAMES if isinstance(word_type, str) else 0 <= word_type <= 7):
        raise UplinkRangeError(f"word type {word_type!r} is not one of {WORD_NAMES} or 0..7")
    if not 0 <= payload <= 255:
        raise UplinkRangeError(f"payload {payload} outside 0..255")
    return int.from_bytes(FRAME.build({"type": word_type, "payload": payload}), "big")


def parse_frame(frame: int) -> Word:
    """The word in a 28-bit frame; raises :class:`UplinkSyncError`,
    :class:`UplinkCrcError` or :class:`UplinkRangeError`."""
    if not 0 <= frame < 1 << FRAME_BITS:
        raise UplinkRangeError(f"frame 0x{frame:X} is not a {FRAME_BITS}-bit value")
    try:
        c = FRAME.parse(frame.to_bytes(4, "big"))
    except ChecksumError as e:
        raise UplinkCrcError(str(e)) from e
    except ConstError as e:
        raise UplinkSyncError(f"frame 0x{frame:07X}: {e}") from e
    except ConstructError as e:       # pragma: no cover - every 28-bit value parses or fails above
        raise UplinkError(str(e)) from e
    return Word(str(c.type), _type_id(c.type), c.payload)


def frame_bits(frame: int) -> list[int]:
    """The frame's 28 bits in the order they are sent (MSB first)."""
    return [(frame >> (FRAME_BITS - 1 - k)) & 1 for k in range(FRAME_BITS)]


def payload_fields(word_type: str | int, payload: int) -> dict | None:
    """The named fields of a structured payload (``sev``: severity names per
    dysfunction, stick_slip first; ``formation``: ``formation`` and ``confidence``
    counts; ``link``: ``frames_ok_of_16`` and ``snr_3db``), or None for the linear
    word types (the payload is then a count, see ``uplink.SCALES``)."""
    name = WORD_NAMES[word_type] if isinstance(word_type, int) else word_type
    p = PAYLOADS.get(name)
    if p is None:
        return None
    if not 0 <= payload <= 255:
        raise UplinkRangeError(f"payload {payload} outside 0..255")
    c = p.parse(bytes((payload,)))
    if name == "sev":
        return {k: str(c[k]) for k in ("stick_slip", "whirl", "bounce", "shock")}
    return {k: v for k, v in c.items() if not k.startswith("_")}


def payload_fields_fast(word_type: str | int, payload: int) -> dict | None:
    """The fast path of :func:`payload_fields` for streaming decoders: the same dict
    (same keys in the same order) or None, and the same :class:`UplinkRangeError`
    for a structured payload outside 0..255, by shifts and masks instead of the
    BitStructs (tested equal on every word type and payload)."""
    name = WORD_NAMES[word_type] if isinstance(word_type, int) else word_type
    if name not in PAYLOADS:
        return None
    if not 0 <= payload <= 255:
        raise UplinkRangeError(f"payload {payload} outside 0..255")
    if name == "sev":
        n = SEVERITY_NAMES
        return {"stick_slip": n[payload & 3], "whirl": n[payload >> 2 & 3], "bounce": n[payload >> 4 & 3],
                "shock": n[payload >> 6]}
    if name == "formation":
        return {"confidence": payload >> 4, "formation": payload & 15}
    return {"snr_3db": payload >> 4, "frames_ok_of_16": payload & 15}
