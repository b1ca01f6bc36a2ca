"""Load and validate the rig controller configuration.

The file (``/rig_config.json`` on the board) holds integers only; the host writes it
with ``rigloop config`` (module rigloop.fwconfig, which also generates the built-in
default ``rc_defaults.BUILTIN``).  Format version 1; units in the key suffixes:
_dn 0.1 N, _dmm 0.1 mm, _umps µm/s, _drpm 0.1 rpm, _cnm 0.01 N·m, _q14 per-unit
Q14, _ms milliseconds, _us microseconds; gains are [mantissa, shift] pairs.

``load(path)`` never raises: a missing file gives the built-in default
(SOURCE_BUILTIN); a file that cannot be parsed or fails validation gives the
built-in default too, with SOURCE_INVALID and the reason in ``error`` so the
controller raises warning F_CONFIG and reports it.
"""
from rc_defaults import BUILTIN

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

SOURCE_BUILTIN = const(0)
SOURCE_FILE = const(1)
SOURCE_INVALID = const(2)

# section -> keys that must be integers (ranges checked where they matter)
_INT_KEYS = {
    "limits": ("wob_max_dn", "rpm_max_drpm", "rop_max_umps", "torque_trip_cnm", "torque_op_max_cnm",
               "vel_max_umps", "vel_slew_umps", "target_depth_max_dmm", "duty_max_q14", "travel_max_dmm"),
    "safety": ("watchdog_ms", "sensor_timeout_ms", "stuck_ms", "hook_spike_dn", "hook_spike_samples",
               "tach_missing_ms", "hook_min_dn", "hook_max_dn", "backoff_dmm", "lift_umps",
               "rotate_duty_min_q14"),
    "sequence": ("settle_ms", "tag_wob_dn", "approach_umps", "pulloff_umps", "pulloff_dmm",
                 "wob_ramp_dn", "rpm_ramp_drpm", "rpm_ok_pct", "stop_drpm"),
    "defaults": ("wob_sp_dn", "rpm_sp_drpm", "rop_limit_umps", "torque_limit_cnm", "wob_limit_dn",
                 "target_depth_dmm"),
    "filters": ("hook_alpha_q14", "vel_alpha_q14"),
}


def _gain(v, where):
    if not isinstance(v, list) or len(v) != 2 or not isinstance(v[0], int) or not isinstance(v[1], int):
        raise ValueError("%s must be [mantissa, shift] integers" % where)
    if not (-16384 < v[0] < 16384) or not (0 <= v[1] <= 44):
        raise ValueError("%s = %r out of range (|mantissa| < 16384, 0 <= shift <= 44)" % (where, v))


def validate(cfg):
    """Raise ValueError naming the first bad key; return cfg when valid."""
    if not isinstance(cfg, dict):
        raise ValueError("config must be a JSON object")
    if cfg.get("version") != 1:
        raise ValueError("version must be 1, got %r" % (cfg.get("version"),))
    dt = cfg.get("dt_us")
    if not isinstance(dt, int) or not (500 <= dt <= 100000):
        raise ValueError("dt_us must be an integer in 500..100000")
    for sec, keys in _INT_KEYS.items():
        s = cfg.get(sec)
        if not isinstance(s, dict):
            raise ValueError("section %r missing" % sec)
        for k in keys:
            v = s.get(k)
            if not isinstance(v, int) or not (-(1 << 28) < v < (1 << 28)):
                raise ValueError("%s.%s must be an integer within +-2**28, got %r" % (sec, k, v))
    lim = cfg["limits"]
    if lim["vel_max_umps"] <= 0 or lim["vel_max_umps"] >= (1 << 21):
        raise ValueError("limits.vel_max_umps must be in 1..2**21")
    if not (0 < lim["duty_max_q14"] <= 16384):
        raise ValueError("limits.duty_max_q14 must be in 1..16384")
    if lim["torque_op_max_cnm"] > lim["torque_trip_cnm"]:
        raise ValueError("limits.torque_op_max_cnm must not exceed limits.torque_trip_cnm")
    d = cfg["defaults"]
    for k, lk in (("wob_sp_dn", "wob_max_dn"), ("rpm_sp_drpm", "rpm_max_drpm"), ("rop_limit_umps", "rop_max_umps"),
                  ("torque_limit_cnm", "torque_op_max_cnm"), ("wob_limit_dn", "wob_max_dn"),
                  ("target_depth_dmm", "target_depth_max_dmm")):
        if not (0 <= d[k] <= lim[lk]):
            raise ValueError("defaults.%s = %d outside 0..limits.%s" % (k, d[k], lk))
    f = cfg["filters"]
    for k in ("hook_alpha_q14", "vel_alpha_q14"):
        if not (0 < f[k] <= 16384):
            raise ValueError("filters.%s must be in 1..16384" % k)
    hl = cfg.get("hookload")
    if not isinstance(hl, dict) or not isinstance(hl.get("offset_counts"), int):
        raise ValueError("hookload.offset_counts must be an integer")
    _gain(hl.get("gain"), "hookload.gain")
    wc = cfg.get("wob_correction")
    if not isinstance(wc, dict):
        raise ValueError("section 'wob_correction' missing")
    t, c = wc.get("travel_dmm"), wc.get("corr_dn")
    if not isinstance(t, list) or not isinstance(c, list) or len(t) != len(c) or not (1 <= len(t) <= 16):
        raise ValueError("wob_correction.travel_dmm and corr_dn must be lists of equal length 1..16")
    for i in range(len(t)):
        if not isinstance(t[i], int) or not isinstance(c[i], int) or abs(c[i]) >= (1 << 15):
            raise ValueError("wob_correction[%d] must be integers, |corr_dn| < 32768" % i)
        if i and t[i] <= t[i - 1]:
            raise ValueError("wob_correction.travel_dmm must increase strictly")
    for name in ("rop_pid", "torque_pid", "rpm_pid"):
        p = cfg.get(name)
        if not isinstance(p, dict):
            raise ValueError("section %r missing" % name)
        _gain(p.get("kp"), name + ".kp")
        _gain(p.get("ki"), name + ".ki")
        if p["ki"][1] < 8:
            raise ValueError("%s.ki shift must be >= 8" % name)
    _gain(cfg["rpm_pid"].get("ff"), "rpm_pid.ff")
    if not isinstance(cfg.get("schedule"), dict):
        raise ValueError("section 'schedule' missing")
    return cfg


class Loaded:
    def __init__(self, cfg, source, error):
        self.cfg = cfg
        self.source = source
        self.error = error


def load(path):
    """Read ``path``; fall back to BUILTIN on any problem (never raises)."""
    try:
        f = open(path)
    except OSError:
        return Loaded(BUILTIN, SOURCE_BUILTIN, None)
    try:
        import json
        try:
            cfg = json.load(f)
        finally:
            f.close()
        validate(cfg)
        # the gain schedule is validated when it is built
        from gainsched import GainSchedule
        GainSchedule(cfg["schedule"])
        return Loaded(cfg, SOURCE_FILE, None)
    except Exception as e:  # noqa: BLE001 - any problem means: use the safe default
        return Loaded(BUILTIN, SOURCE_INVALID, "%s: %s" % (path, e))
