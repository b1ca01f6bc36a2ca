"""The WOB gain-schedule file (``/wob_schedule.json``): its canonical bytes and CRC,
declared with construct.

The format is defined in ``firmware/rig_controller/rc_schedule.py`` (its docstring;
the board validates a file with that module's ``validate``).  The file is a JSON
object; what its ``crc16`` certifies is the *canonical bytes* of its integers,
declared here as :data:`CANONICAL` (every integer 4 bytes little-endian two's
complement)::

    version      Const 1
    dt_us        control period the gains were computed for, us
    variable     Enum: depth = 0, wob_sp = 1
    n            number of breakpoints (built from len(x))
    x[n]         breakpoints, 0.1 mm (depth) or 0.1 N (WOB set point)
    kp[n], kp_shift, ki[n], ki_shift, kd[n], kd_shift
                 per-step gains, mantissa * 2**-shift, 0.1 N -> um/s
    d_alpha_q14[n]  derivative filter weight, Q14

:data:`SEALED` is those bytes followed by their CRC-16/CCITT-FALSE (u16 big-endian):
the binary image of a file's checked content (not stored anywhere; the file keeps
the CRC as its ``crc16`` key).  ``tests/test_codecs.py`` checks the CRC against the
firmware's ``rc_schedule.crc_of`` on random schedules, and the files written by
``rigloop.control.schedule`` against the firmware validator.

Errors (:class:`ScheduleError`, a ``ValueError``): :class:`ScheduleFormatError`
(``reason`` ``format``: not a rigloop WOB schedule, or another version),
:class:`ScheduleFieldError` (``field``: a key missing, not an integer or a list of
the wrong length, an integer outside 32 bits, an unknown variable),
:class:`ScheduleCrcError` (``crc``: ``crc16`` does not match).  These check the
file's structure only; the gains' ranges are the firmware validator's business.
"""
from __future__ import annotations

from construct import (Array, Checksum, ChecksumError, Const, ConstructError, Enum, Int16ub, Int32sl,
                       RawCopy, Rebuild, Struct, len_, this)

from .common import CodecError, crc16

FORMAT = "rigloop-wob-schedule"
VERSION = 1
VARIABLES = ("depth", "wob_sp")      # the firmware's gainsched names, in code order
#: the document's keys in the order a file has them (informational keys such as
#: ``source`` may follow ``crc16``)
KEYS = ("format", "version", "dt_us", "variable", "x", "kp", "kp_shift", "ki", "ki_shift",
        "kd", "kd_shift", "d_alpha_q14", "crc16")
_COLUMNS = ("x", "kp", "ki", "kd", "d_alpha_q14")
_SCALARS = ("dt_us", "kp_shift", "ki_shift", "kd_shift")


class ScheduleError(CodecError):
    """Not a well-formed WOB gain-schedule document."""


class ScheduleFormatError(ScheduleError):
    """``format`` is not FORMAT or ``version`` is not VERSION."""
    reason = "format"


class ScheduleFieldError(ScheduleError):
    """A key missing or of the wrong type or length, or an integer outside 32 bits."""
    reason = "field"


class ScheduleCrcError(ScheduleError):
    """``crc16`` does not match the canonical bytes."""
    reason = "crc"


def _column(name):
    return name / Array(this.n, Int32sl)


#: The canonical bytes the CRC covers.  Build from the document (extra keys ignored).
CANONICAL = Struct(
    "version" / Const(VERSION, Int32sl),
    "dt_us" / Int32sl,
    "variable" / Enum(Int32sl, **{v: i for i, v in enumerate(VARIABLES)}),
    "n" / Rebuild(Int32sl, len_(this.x)),
    _column("x"),
    _column("kp"), "kp_shift" / Int32sl,
    _column("ki"), "ki_shift" / Int32sl,
    _column("kd"), "kd_shift" / Int32sl,
    _column("d_alpha_q14"),
)

#: Canonical bytes + their CRC-16 (big-endian).  Build from ``{"canonical": {"value": doc}}``.
SEALED = Struct(
    "canonical" / RawCopy(CANONICAL),
    "crc16" / Checksum(Int16ub, crc16, this.canonical.data),
)


def _fields(doc: dict) -> dict:
    """The document's canonical fields, checked for presence and type."""
    if not isinstance(doc, dict):
        raise ScheduleFieldError(f"a schedule is a JSON object, got {type(doc).__name__}")
    if doc.get("format") != FORMAT:
        raise ScheduleFormatError(f"not a rigloop WOB schedule (format must be {FORMAT!r})")
    if doc.get("version") != VERSION:
        raise ScheduleFormatError(f"schedule version must be {VERSION}, got {doc.get('version')!r}")
    if doc.get("variable") not in VARIABLES:
        raise ScheduleFieldError(f"variable must be one of {VARIABLES}, got {doc.get('variable')!r}")
    for k in _SCALARS:
        if not isinstance(doc.get(k), int) or isinstance(doc.get(k), bool):
            raise ScheduleFieldError(f"{k} must be an integer, got {doc.get(k)!r}")
    n = len(doc["x"]) if isinstance(doc.get("x"), list) else -1
    for k in _COLUMNS:
        col = doc.get(k)
        if not isinstance(col, list) or len(col) != n:
            raise ScheduleFieldError(f"{k} must be a list of {n} integers")
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in col):
            raise ScheduleFieldError(f"{k} must hold integers")
    return {k: doc[k] for k in KEYS[2:-1]}


def canonical_bytes(doc: dict) -> bytes:
    """The canonical bytes of a schedule document (the ``crc16`` key, if any, and
    informational keys are ignored).  Raises :class:`ScheduleFormatError` or
    :class:`ScheduleFieldError`."""
    f = _fields(doc)
    try:
        return CANONICAL.build(f)
    except ConstructError as e:       # an integer outside 32 bits
        raise ScheduleFieldError(f"a value does not fit 32 bits: {e}") from e


def crc_of(doc: dict) -> int:
    """CRC-16/CCITT-FALSE of the document's canonical bytes (what its ``crc16`` key
    must hold); errors as :func:`canonical_bytes`."""
    return crc16(canonical_bytes(doc))


def seal(section: dict, dt_us: int, **info) -> dict:
    """The schedule file document of a controller schedule section (``variable``,
    ``x``, ``kp``, ``kp_shift``, ``ki``, ``ki_shift``, ``kd``, ``kd_shift``,
    ``d_alpha_q14``; e.g. ``fwconfig.schedule_to_firmware``'s output) computed for
    ``dt_us``: format, version and dt_us first, then the section in its own key
    order, then ``crc16``, then ``info`` (informational keys such as ``source``)."""
    doc = {"format": FORMAT, "version": VERSION, "dt_us": dt_us, **section}
    doc["crc16"] = crc_of(doc)
    doc.update(info)
    return doc


def check(doc: dict) -> dict:
    """The canonical fields of a document whose ``crc16`` matches (a dict in KEYS
    order, without format and crc16); raises :class:`ScheduleFormatError`,
    :class:`ScheduleFieldError` or :class:`ScheduleCrcError`."""
    data = canonical_bytes(doc)
    crc = doc.get("crc16")
    if not isinstance(crc, int) or not 0 <= crc <= 0xFFFF:
        raise ScheduleFieldError(f"crc16 must be an integer 0..65535, got {crc!r}")
    try:
        c = SEALED.parse(data + crc.to_bytes(2, "big")).canonical.value
    except ChecksumError as e:
        raise ScheduleCrcError(f"checksum mismatch (file corrupted or edited): {e}") from e
    return {k: (str(c[k]) if k == "variable" else list(c[k]) if k in _COLUMNS else c[k]) for k in KEYS[1:-1]}
