"""WOB gain-schedule file (``/wob_schedule.json``): the output of ``rigloop tune``,
loaded at boot in place of the config's ``schedule`` section.

Format (JSON object, integers only; the one definition - rigloop.control.schedule writes it
through the host codec rigloop.codecs.gain_schedule and tests it against this module)::

    {"format": "rigloop-wob-schedule", "version": 1,
     "dt_us": 10000,                  # control period the gains were computed for
     "variable": "depth" | "wob_sp",  # scheduling variable (bit depth / WOB set point)
     "x": [...],                      # breakpoints, 0.1 mm (depth) or 0.1 N (WOB set point)
     "kp": [...], "kp_shift": s,      # per-step gains, mantissa * 2**-shift, 0.1 N -> µm/s
     "ki": [...], "ki_shift": s,
     "kd": [...], "kd_shift": s,
     "d_alpha_q14": [...],            # derivative filter weight, Q14
     "crc16": c,                      # CRC-16/CCITT-FALSE of the canonical bytes below
     ...}                             # other keys (e.g. "source") are informational

Canonical bytes: version, dt_us, variable (0 depth, 1 wob_sp), n, then x, kp, kp_shift,
ki, ki_shift, kd, kd_shift, d_alpha_q14 - each integer as 4 bytes little-endian
two's complement.  A file that fails any check is refused with the reason; the board
then keeps the config's own schedule and raises the F_CONFIG warning.
"""
from crc16 import crc16

SCHEDULE_PATH = "/wob_schedule.json"
FORMAT = "rigloop-wob-schedule"
_VARS = ("depth", "wob_sp")     # gainsched's names


def _ints(s):
    v = [s["version"], s["dt_us"], _VARS.index(s["variable"]), len(s["x"])]
    v.extend(s["x"])
    v.extend(s["kp"])
    v.append(s["kp_shift"])
    v.extend(s["ki"])
    v.append(s["ki_shift"])
    v.extend(s["kd"])
    v.append(s["kd_shift"])
    v.extend(s["d_alpha_q14"])
    return v


def crc_of(s):
    """CRC-16 of the schedule's canonical bytes (load time only: allocates)."""
    b = bytearray(4)
    c = 0xFFFF
    for x in _ints(s):
        x &= 0xFFFFFFFF
        b[0] = x & 0xFF
        b[1] = (x >> 8) & 0xFF
        b[2] = (x >> 16) & 0xFF
        b[3] = (x >> 24) & 0xFF
        c = crc16(b, 0, 4, c)
    return c


def validate(s, dt_us):
    """Raise ValueError naming the problem; return the schedule section for the
    controller (the keys GainSchedule reads)."""
    if not isinstance(s, dict) or s.get("format") != FORMAT:
        raise ValueError("not a rigloop WOB schedule (format must be %r)" % FORMAT)
    if s.get("version") != 1:
        raise ValueError("schedule version must be 1")
    if s.get("dt_us") != dt_us:
        raise ValueError("schedule computed for dt_us=%r, the controller runs %d: re-run rigloop tune"
                         % (s.get("dt_us"), dt_us))
    if s.get("variable") not in _VARS:
        raise ValueError("variable must be 'depth' or 'wob_sp'")
    n = len(s.get("x", ()))
    for k in ("x", "kp", "ki", "kd", "d_alpha_q14"):
        col = s.get(k)
        if not isinstance(col, list) or len(col) != n or n < 2:
            raise ValueError("%s must be a list of %d integers (n >= 2)" % (k, n))
        for v in col:
            if not isinstance(v, int):
                raise ValueError("%s must hold integers" % k)
    for k in ("kp", "ki", "kd"):
        for v in s[k]:
            if not -16384 < v < 16384:
                raise ValueError("%s mantissa %d out of range" % (k, v))
        sh = s.get(k + "_shift")
        if not isinstance(sh, int) or not 0 <= sh <= 44:
            raise ValueError("%s_shift must be an integer 0..44" % k)
    if s["ki_shift"] < 8:
        raise ValueError("ki_shift must be >= 8")
    i = 1
    while i < n:
        if s["x"][i] <= s["x"][i - 1]:
            raise ValueError("breakpoints x must increase")
        i += 1
    if s.get("crc16") != crc_of(s):
        raise ValueError("checksum mismatch (file corrupted or edited): re-run rigloop tune")
    out = {"variable": s["variable"], "x": s["x"], "kp": s["kp"], "kp_shift": s["kp_shift"],
            "ki": s["ki"], "ki_shift": s["ki_shift"], "kd": s["kd"], "kd_shift": s["kd_shift"],
            "d_alpha_q14": s["d_alpha_q14"]}
    # the controller's own checks (table size, breakpoint range and spacing, filter
    # weights): a file that passes here can never stop the board from booting
    from gainsched import GainSchedule
    GainSchedule(out)
    return out


def load(path, dt_us):
    """(schedule section or None, error text or None); never raises.  A missing
    file is not an error: (None, None)."""
    try:
        f = open(path)
    except OSError:
        return None, None
    try:
        import json
        try:
            s = json.load(f)
        finally:
            f.close()
        return validate(s, dt_us), None
    except Exception as e:  # noqa: BLE001 - a bad file must never stop the board booting
        return None, "%s: %s" % (path, e)


def apply(cfg, path=SCHEDULE_PATH):
    """The config to run with: ``cfg`` with its schedule replaced by the file's, if
    there is a valid one.  Returns (cfg, error text or None)."""
    s, err = load(path, cfg["dt_us"])
    if s is None:
        return cfg, err
    out = {}
    for k in cfg:
        out[k] = cfg[k]
    out["schedule"] = s
    return out, None
