"""WOB loop behaviour on a simple plant model: step response targets, anti-windup,
bumpless gain changes.

Plant (lab rig, per control step of 10 ms): drawworks velocity follows the command
with a 50 ms lag; WOB rises with the axial stiffness of the line/string (2e4 N/m,
i.e. 0.2 dN/s per µm/s of block speed) and is relieved by drilling (ROP = WOB/3 µm/s
per 0.1 N: 0.5 mm/s at 150 N).
"""
import fx
from pid import PID
from gainsched import GainSchedule

DT = 0.01
STIFF = 0.2        # dN/s per µm/s
ROP_PER_DN = 1 / 3  # µm/s per dN


class WobPlant:
    def __init__(self):
        self.v = 0.0
        self.w = 0.0

    def step(self, u):
        self.v += (u - self.v) * DT / 0.05
        self.w += STIFF * (self.v - ROP_PER_DN * max(self.w, 0.0)) * DT
        self.w = max(self.w, 0.0)
        return int(round(self.w))


def wob_loop(cfg, sp_profile, steps, slew=500, vel_max=20000, disturb=None):
    sched = GainSchedule(cfg["schedule"])
    pid = PID(-vel_max, vel_max)
    sched.apply(0, pid)
    plant = WobPlant()
    y, u_prev, ys, us = 0, 0, [], []
    for k in range(steps):
        u = pid.step(sp_profile(k), y, True)
        applied = fx.slew(u, u_prev, slew)
        pid.note_limited(applied)
        u_prev = applied
        y = plant.step(applied)
        if disturb:
            plant.w += disturb(k)
        ys.append(y)
        us.append(applied)
    return ys, us


def settle_time(ys, sp, band):
    for k in range(len(ys) - 1, -1, -1):
        if abs(ys[k] - sp) > band * sp:
            return (k + 1) * DT
    return 0.0


def test_step_response_meets_targets(builtin_cfg):
    """150 N step: overshoot <= 10 %, settles within +-5 % in <= 4 s, no steady error."""
    sp = 1500
    ys, _ = wob_loop(builtin_cfg, lambda k: sp, 1500)
    overshoot = (max(ys) - sp) / sp * 100
    assert overshoot <= 10.0, overshoot
    assert settle_time(ys, sp, 0.05) <= 4.0, settle_time(ys, sp, 0.05)
    assert abs(ys[-1] - sp) <= 0.01 * sp


def _tag_run(cfg, wind):
    """Lower in the air (saturated at 2 mm/s for ~5 s), tag, regulate 150 N."""
    sched = GainSchedule(cfg["schedule"])
    pid = PID(-2000, 2000)
    sched.apply(0, pid)
    plant = WobPlant()
    z, y, u_prev, ys, sat_seen = 0.0, 0, 0, [], False
    for _ in range(2000):
        if wind:   # defeat the anti-windup: the integrator never hears of saturation
            pid.sat_hi = pid.sat_lo = False
            pid.out_max = 1 << 20
        u = pid.step(1500, y, True)
        applied = fx.slew(fx.sat(u, -2000, 2000), u_prev, 500)
        sat_seen |= applied == 2000
        if not wind:
            pid.note_limited(applied)
        u_prev = applied
        z += plant.v * DT
        if z < 10000:              # 10 mm of air gap
            plant.v += (applied - plant.v) * DT / 0.05
            y = 0
        else:
            y = plant.step(applied)
        ys.append(y)
    assert sat_seen
    return ys


def test_anti_windup_limits_overshoot_after_saturation(builtin_cfg):
    ys = _tag_run(builtin_cfg, wind=False)
    overshoot = (max(ys) - 1500) / 1500 * 100
    assert overshoot <= 15.0, overshoot
    assert abs(ys[-1] - 1500) <= 30


def test_without_anti_windup_the_same_run_overshoots(builtin_cfg):
    """Control experiment: with the integrator allowed to wind, the same tag overshoots
    far more - so the test above measures the anti-windup, not luck."""
    ok = max(_tag_run(builtin_cfg, wind=False))
    wound = max(_tag_run(builtin_cfg, wind=True))
    assert wound > ok * 1.3, (ok, wound)


def test_gain_change_is_bumpless(builtin_cfg):
    """Installing very different gains mid-run moves the output by at most one LSB
    (the integrator absorbs the P-term change)."""
    sched = GainSchedule(builtin_cfg["schedule"])
    pid = PID(-20000, 20000)
    sched.apply(0, pid)
    u_before = None
    for k in range(200):
        u_before = pid.step(1500, 900 + k, True)
    pid.set_gains(pid.kp_m // 2, pid.kp_s, pid.ki_m * 2, pid.ki_s, 0, 0, 0)
    # same measurement, same set point: only the integrator's own increment may move it
    u_after = pid.step(1500, 900 + 199, True)
    inc = fx.mulsh(1500 - 1099, pid.ki_m, pid.ki_s - 8) >> 8
    assert abs(u_after - u_before - inc) <= 2


def test_schedule_interpolates_and_holds_ends(builtin_cfg):
    sc = builtin_cfg["schedule"]
    sched = GainSchedule(sc)
    pid = PID(-1000, 1000)
    sched.apply(sc["x"][0] - 100, pid)
    assert pid.kp_m == sc["kp"][0]
    sched.apply(sc["x"][-1] + 10 ** 6, pid)
    assert pid.kp_m == sc["kp"][-1]
    mid = (sc["x"][0] + sc["x"][1]) // 2
    sched.apply(mid, pid)
    assert abs(pid.kp_m - (sc["kp"][0] + sc["kp"][1]) / 2) <= 1


def test_schedule_rejects_bad_tables(builtin_cfg):
    import copy
    import pytest
    for key, val in (("variable", "rpm"), ("x", [0, 0, 10]), ("kp", [1, 2]), ("ki_shift", 3),
                     ("d_alpha_q14", [0, 0, 20000])):
        sc = copy.deepcopy(builtin_cfg["schedule"])
        sc[key] = val
        with pytest.raises(ValueError):
            GainSchedule(sc)
