"""RPM from tachometer pulses and WOB from the hook load."""
import copy

from rc_rpm import Tacho
from rc_wob import WobEstimator

DT = 10000


def feed(t, pulses_at_us, t_end_us):
    """Simulate the I/O node: pulse times -> (count, period) per control step."""
    count, last, period, out, i = 0, None, 0, [], 0
    for k in range(t_end_us // DT):
        now = (k + 1) * DT
        while i < len(pulses_at_us) and pulses_at_us[i] <= now:
            if last is not None:
                period = pulses_at_us[i] - last
            last = pulses_at_us[i]
            count = (count + 1) & 0xFFFF
            i += 1
        out.append(t.update(count, period, DT))
    return out


def test_rpm_from_steady_pulses():
    t = Tacho(2000000)
    rpm = feed(t, [i * 100000 for i in range(1, 40)], 3900000)   # 600 rpm
    assert rpm[-1] == 6000


def test_one_missing_pulse_does_not_halve_the_speed():
    t = Tacho(2000000)
    times = [i * 100000 for i in range(1, 40) if i != 20]           # pulse 20 lost
    rpm = feed(t, times, 3900000)
    assert min(rpm[300:]) >= 5900 and rpm[-1] == 6000


def test_speed_decays_and_reaches_zero_when_the_string_stops():
    t = Tacho(2000000)
    rpm = feed(t, [i * 100000 for i in range(1, 11)], 4000000)      # stops after 1 s
    assert rpm[120] < 6000            # bounded by 60e6/age once a pulse is overdue
    assert rpm[-1] == 0


def test_counter_garbage_is_ignored_and_counted():
    t = Tacho(2000000)
    t.update(0, 0, DT)
    t.update(5000, 100000, DT)        # a jump of 5000 pulses in 10 ms: not real
    assert t.bad_jumps == 1 and t.drpm == 0


def test_invalid_period_code_is_no_pulse():
    """The sensor's 'no valid period' code (0xFFFFFF) with the count advancing must not
    read as 3.5 rpm (the loop would drive the top drive to full duty): it is no pulse,
    the estimate decays and the missing-pulse check takes over."""
    t = Tacho(2000000)
    feed(t, [i * 100000 for i in range(1, 20)], 2000000)
    assert t.drpm == 6000
    count = t.last_count
    for k in range(200):                      # 2 s of pulses whose period is the invalid code
        if k % 10 == 0:
            count += 1
        t.update(count & 0xFFFF, 0xFFFFFF, DT)
    assert t.age_us > 1000000 and t.drpm == 0


def test_wob_tare_and_depth_correction(builtin_cfg):
    cfg = copy.deepcopy(builtin_cfg)
    cfg["wob_correction"] = {"travel_dmm": [0, 1000, 2000], "corr_dn": [0, 100, 300]}
    w = WobEstimator(cfg)
    w.update(4000, 500)
    w.tare()
    assert w.update(4000, 500) == 0                     # tare gives zero WOB where taken
    assert w.update(3000, 500) == 1000                  # 100 N off the hook = 100 N WOB
    # correction relative to the tare point; interpolation floors, so within 1 LSB (0.1 N)
    assert abs(w.update(3000, 1500) - (1000 + 200 - 50)) <= 1
    assert abs(w.update(3000, 5000) - (1000 + 300 - 50)) <= 1    # held beyond the table
