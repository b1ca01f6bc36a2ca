"""What the construct codecs share: the error base, the CRC-16, a validator that raises
a named error.

Every codec module in :mod:`rigloop.codecs` declares one wire format with
`construct <https://construct.readthedocs.io>`_ and wraps it in a small API whose
errors are subclasses of :class:`CodecError`, each with a ``reason`` string named
like the firmware's counter or reason code for the same failure (``"bad_crc"``,
``"bad_len"``...), so a host count and a firmware count can be compared key by key.
"""
from __future__ import annotations

import binascii
from typing import Callable

from construct import Construct, Validator
from construct.core import stream_size, stream_tell


class CodecError(ValueError):
    """A byte string (or integer) that is not a valid instance of its format.

    ``reason`` names the failure like the firmware does (subclasses set it);
    the message says what was wrong, with the offending value."""
    reason = "invalid"


def crc16(data: bytes | bytearray) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, not reflected, xorout 0) of
    ``data``; ``crc16(b"123456789") == 0x29B1``.  (``binascii.crc_hqx``: the stdlib's
    C implementation, the same CRC as ``firmware/lib/crc16.py``.)"""
    return binascii.crc_hqx(data, 0xFFFF)


class Expect(Validator):
    """``Expect(subcon, ok, error, what)``: like construct's ``ExprValidator``, but
    a value for which ``ok(value, context)`` is false raises ``error(message)`` (a
    :class:`CodecError` subclass) instead of construct's generic ValidationError, on
    parsing and on building alike.  ``what`` says what was expected, for the message."""

    def __init__(self, subcon, ok: Callable, error: type[CodecError], what: str):
        super().__init__(subcon)
        self.ok = ok
        self.error = error
        self.what = what

    def _validate(self, obj, context, path):
        return self.ok(obj, context)

    def _decode(self, obj, context, path):
        if not self.ok(obj, context):
            raise self.error(f"{self.what}, got {obj!r} ({path})")
        return obj


class Remaining(Construct):
    """``Remaining(n, error)``: on parsing, the stream must hold exactly ``n`` more
    bytes, else ``error`` is raised (a length check placed before a checksum, so a
    frame of the wrong size is a length error whatever its CRC); builds nothing."""

    def __init__(self, n: int, error: type[CodecError]):
        super().__init__()
        self.n = n
        self.error = error
        self.flagbuildnone = True

    def _parse(self, stream, context, path):
        left = stream_size(stream) - stream_tell(stream, path)
        if left != self.n:
            raise self.error(f"{left} bytes where {self.n} should remain ({path})")
        return left

    def _build(self, obj, stream, context, path):
        return obj

    def _sizeof(self, context, path):
        return 0
