"""Rig controller behaviour through its real protocol (cantools-encoded frames in,
cantools-decoded frames out): sequencer, min-select, bumpless transfers, safety
transitions and bad input."""
import copy
import json

import pytest

import rc_codes as C
import rc_config
import rc_defaults
from helpers import RigHarness
from rc_app import RigController

DT = 0.01


def drill_until(rig, seq, limit_s=60.0, **kw):
    t = 0.0
    while rig.ctrl.seq != seq and t < limit_s:
        rig.run(DT, **kw)
        t += DT
    assert rig.ctrl.seq == seq, f"sequencer stuck in step {rig.ctrl.seq}"


def start_auto(rig, target_m=0.2):
    rig.send("DrillPlan", TargetDepth=target_m)
    assert rig.command("ARM")["AckResult"] == C.ACK_OK
    assert rig.command("START_AUTO")["AckResult"] == C.ACK_OK


@pytest.mark.slow
def test_auto_sequence_tags_drills_to_target_and_pulls_off(rig):
    start_auto(rig, 0.01)
    seen = []
    rec = rig.run(90.0)
    for r in rec:
        if not seen or seen[-1] != r["seq"]:
            seen.append(r["seq"])
    assert seen[:7] == [C.SEQ_SETTLE, C.SEQ_TARE, C.SEQ_SPIN_UP, C.SEQ_LOWER, C.SEQ_DRILL, C.SEQ_PULL_OFF,
                        C.SEQ_DONE]
    assert rig.ctrl.state == C.ARMED and rig.ctrl.fault_mask == 0
    drilling = [r for r in rec if r["seq"] == C.SEQ_DRILL]
    assert max(r["depth"] for r in rec) >= 100
    # WOB regulated to the 150 N set point once the ramp is done (last third of drilling)
    tail = drilling[2 * len(drilling) // 3:]
    mean_wob = sum(r["wob_true"] for r in tail) / len(tail)
    assert abs(mean_wob - 150.0) < 15.0, mean_wob
    # the measured WOB (firmware) matches the true WOB within 2 N
    assert all(abs(r["wob"] / 10 - r["wob_true"]) < 2.0 for r in tail)


def test_velocity_command_never_jumps_more_than_one_slew_step(rig):
    slew = rig.cfg["limits"]["vel_slew_umps"]
    start_auto(rig)
    rec = rig.run(40.0)
    jumps = [abs(b["vel"] - a["vel"]) for a, b in zip(rec, rec[1:])]
    assert max(jumps) <= slew


def test_manual_to_auto_on_bottom_is_bumpless(rig):
    rig.command("ARM")
    rig.run(1.0)
    assert rig.command("TARE")["AckResult"] == C.ACK_OK
    rig.send("ManualCmd", ManualVelocity=0.001, ManualRpm=600)
    rig.run(15.0)           # the driller lowers onto bottom and drills by hand
    assert rig.ctrl.wob_dn > 300 and rig.ctrl.drpm > 0
    before = rig.ctrl.vel_cmd_umps
    assert rig.command("START_AUTO")["AckResult"] == C.ACK_OK
    rec = rig.run(0.05)
    assert rig.ctrl.seq == C.SEQ_DRILL
    assert abs(rec[0]["vel"] - before) <= rig.cfg["limits"]["vel_slew_umps"]
    # and the WOB loop then takes the WOB to its set point
    rec = rig.run(20.0)
    assert abs(rec[-1]["wob_true"] - 150.0) < 10.0


def test_auto_to_manual_starts_the_stick_where_auto_was(rig):
    start_auto(rig)
    drill_until(rig, C.SEQ_DRILL)
    rig.run(3.0)
    before = rig.ctrl.vel_cmd_umps
    assert rig.command("MANUAL")["AckResult"] == C.ACK_OK
    rec = rig.run(0.05)
    assert rig.ctrl.state == C.ARMED
    assert abs(rec[0]["vel"] - before) <= rig.cfg["limits"]["vel_slew_umps"]


@pytest.mark.slow
def test_min_select_hands_over_to_torque_loop_and_back(rig):
    start_auto(rig)
    drill_until(rig, C.SEQ_DRILL)
    rec = rig.run(10.0)
    assert rec[-1]["sel"] == C.SEL_WOB
    tq_now = rig.torque_nm
    # operating torque limit below the present torque: the torque loop must take over
    assert rig.send("Limits", TorqueLimit=round(tq_now * 0.6, 2), WobLimit=300.0) is None
    rec = rig.run(20.0)
    assert rec[-1]["sel"] == C.SEL_TORQUE
    assert rig.out["CtrlStatus"]["SelectedLoop"] == C.SEL_TORQUE
    assert abs(rig.torque_nm - tq_now * 0.6) < 0.1 * tq_now, (rig.torque_nm, tq_now)
    # raise it again: WOB loop back in charge, and no velocity jump beyond a slew step
    rig.send("Limits", TorqueLimit=2.5, WobLimit=300.0)
    rec = rig.run(15.0)
    assert rec[-1]["sel"] == C.SEL_WOB
    slew = rig.cfg["limits"]["vel_slew_umps"]
    assert max(abs(b["vel"] - a["vel"]) for a, b in zip(rec, rec[1:])) <= slew


def test_rop_limit_loop_caps_block_speed(rig):
    rig.send("SetPoints", WobSp=250.0, RpmSp=600.0, RopLimit=0.0002)
    start_auto(rig)
    drill_until(rig, C.SEQ_DRILL)
    rec = rig.run(15.0)
    assert rec[-1]["sel"] == C.SEL_ROP
    # the laser's 0.1 mm steps make the speed estimate spiky: judge the mean command
    tail = rec[-500:]
    mean_vel = sum(r["vel"] for r in tail) / len(tail)
    assert abs(mean_vel - 200) < 30, mean_vel
    assert rig.wob_n < 250.0


# ---------------------------------------------------------------- safety
def _drilling(rig):
    start_auto(rig)
    drill_until(rig, C.SEQ_DRILL)
    rig.run(2.0)
    assert not rig.safe()


def test_estop_reaches_safe_state_in_one_period_and_latches(rig):
    """Pressed in two RigIO frames in a row (the drives' hardwired interlock has cut
    them at once; the controller's input is debounced so one corrupt frame cannot
    trip it): ESTOP and safe outputs one control period after the press."""
    _drilling(rig)
    rig.estop = 1
    rig.step()
    assert rig.ctrl.state == C.DRILLING      # one frame: not yet
    rig.step()
    assert rig.ctrl.state == C.ESTOP and rig.safe()
    assert rig.out["DrawworksCmd"]["VelocityCmd"] == 0
    assert rig.command("RESET")["AckResult"] == C.ACK_BAD_STATE   # still pressed
    rig.estop = 0
    release = rig.cfg["safety"]["estop_release_ms"] / 1000.0
    rig.run(release - 0.1, physics=False)
    assert rig.ctrl.state == C.ESTOP                               # latched
    # released, but not yet for estop_release_ms: RESET is refused
    assert rig.command("RESET")["AckResult"] == C.ACK_BAD_STATE
    assert rig.ctrl.state == C.ESTOP and rig.safe()
    rig.run(0.15, physics=False)
    assert rig.ctrl.state == C.ESTOP and rig.safe()                # released long enough, still latched
    assert rig.command("RESET")["AckResult"] == C.ACK_OK
    rig.step()
    assert rig.ctrl.state == C.IDLE and rig.safe()


def test_a_single_pressed_estop_frame_does_not_trip(rig):
    _drilling(rig)
    rig.estop = 1
    rig.step()
    rig.estop = 0
    rig.run(0.2)
    assert rig.ctrl.state == C.DRILLING and rig.ctrl.fault_mask == 0


def test_estop_release_timer_restarts_on_a_bounce(rig):
    """A contact bounce (pressed again for one period) restarts the release time."""
    _drilling(rig)
    rig.estop = 1
    rig.step()
    rig.step()
    rig.estop = 0
    release = rig.cfg["safety"]["estop_release_ms"] / 1000.0
    rig.run(release - 0.05, physics=False)
    rig.estop = 1
    rig.step()
    rig.step()
    rig.estop = 0
    rig.run(0.1, physics=False)
    assert rig.command("RESET")["AckResult"] == C.ACK_BAD_STATE
    assert rig.ctrl.state == C.ESTOP and rig.safe()


def test_watchdog_on_silent_host_link(rig):
    """The step in which the host has been silent longer than watchdog_ms is already safe."""
    _drilling(rig)
    rig.silent = True
    wd_us = rig.cfg["safety"]["watchdog_ms"] * 1000
    for _ in range(200):
        rig.step()
        if rig.ctrl.host_age_us > wd_us:
            break
        assert rig.ctrl.state == C.DRILLING
    assert rig.ctrl.state == C.FAULT and rig.ctrl.fault_code == C.F_WATCHDOG and rig.safe()


def test_stuck_load_cell_faults_in_the_period_it_is_detected(rig):
    _drilling(rig)
    rig.hook_counts_override = int(rig.hook_n * rig.counts_per_n)
    stuck_us = rig.cfg["safety"]["stuck_ms"] * 1000
    for _ in range(300):
        rig.step()
        if rig.ctrl.stuck_us_acc > stuck_us:
            break
        assert rig.ctrl.state == C.DRILLING
    assert rig.ctrl.state == C.FAULT and rig.ctrl.fault_mask & (1 << (C.F_HOOK_STUCK - 1)) and rig.safe()


def test_torque_trip_removes_rotation_and_backs_off_on_the_second_sample(rig):
    """Two torque samples in a row above the trip (one corrupt frame never trips; the
    margin for the extra period is in docs/safety.md): HOLD with the top drive
    disabled in that period, the bit lifted, never lowering."""
    _drilling(rig)
    rig.torque_nm = 3.2   # above the 3.0 N·m twist-off protection
    rig.step()
    assert rig.ctrl.state == C.DRILLING and rig.out["TopDriveCmd"]["TopDriveEnable"] == 1   # one sample: not yet
    rig.step()
    assert rig.ctrl.state == C.HOLD and rig.ctrl.fault_code == C.F_TORQUE_LIMIT
    assert rig.out["DrawworksCmd"]["VelocityCmd"] <= 0   # lowering stopped in the same period
    assert rig.out["TopDriveCmd"]["TopDriveEnable"] == 0 and rig.out["TopDriveCmd"]["DutyCmd"] == 0   # rotation torque off
    rec = rig.run(1.0, physics=False)
    assert all(r["vel"] <= 0 for r in rec[1:])        # never lowering while held
    assert min(r["vel"] for r in rec) < 0             # backing off
    assert rig.out["TopDriveCmd"]["TopDriveEnable"] == 0      # and the top drive stays off
    # resume once the torque is gone
    rig.torque_nm = 0.5
    assert rig.command("RESUME")["AckResult"] == C.ACK_OK
    assert rig.ctrl.state == C.DRILLING


def test_wob_limit_holds(rig):
    _drilling(rig)
    # WOB creeping past the 300 N limit (a ramp, not a spike)
    while rig.ctrl.state == C.DRILLING and rig.hook_n > 400.0 - 320.0:
        rig.hook_n -= 2.0
        rig.step()
    assert rig.ctrl.wob_dn <= 3020
    assert rig.ctrl.state == C.HOLD and rig.ctrl.fault_code == C.F_WOB_LIMIT


def test_missing_tachometer_pulses_while_rotating_fault(rig):
    _drilling(rig)
    miss = rig.cfg["safety"]["tach_missing_ms"] / 1000.0
    rig.tach_dead = True
    for _ in range(int((miss + 0.3) / DT)):
        rig.step()
        if rig.ctrl.state == C.FAULT:
            break
    assert rig.ctrl.fault_mask & (1 << (C.F_TACH_MISSING - 1)) and rig.safe()


@pytest.mark.parametrize("what,code", [("nan_code", C.F_HOOK_RANGE), ("adc_fault", C.F_HOOK_RANGE),
                                       ("laser", C.F_BLOCK_POS)])
def test_invalid_sensor_codes_fault(rig, what, code):
    _drilling(rig)
    if what == "nan_code":
        rig.hook_counts_override = 8388607
    elif what == "adc_fault":
        rig.adc_status = 3
    else:
        rig.laser_valid = 0
    rig.step()
    assert rig.ctrl.state == C.FAULT and rig.ctrl.fault_mask & (1 << (code - 1)) and rig.safe()


def test_sensor_frames_stopping_faults(rig):
    _drilling(rig)
    to = rig.cfg["safety"]["sensor_timeout_ms"] / 1000.0
    for _ in range(int(to / DT) + 2):
        rig.send("Heartbeat", HeartbeatCounter=1)
        rig.ctrl.step(rig.dt_us)       # no sensor frames at all
    assert rig.ctrl.state == C.FAULT and rig.ctrl.fault_mask & (1 << (C.F_SENSOR_TIMEOUT - 1))


def test_hook_spike_single_sample_rejected_persistent_faults(rig):
    _drilling(rig)
    wob = rig.ctrl.wob_dn
    rig.hook_counts_override = int((rig.hook_n - 300.0) * rig.counts_per_n)   # +300 N jump
    rig.step()
    assert rig.ctrl.state == C.DRILLING and abs(rig.ctrl.wob_dn - wob) < 200   # rejected
    rig.step(3)
    assert rig.ctrl.fault_mask & (1 << (C.F_HOOK_SPIKE - 1)) and rig.ctrl.state == C.FAULT


def test_exception_in_loop_drives_safe_state(rig):
    _drilling(rig)

    def boom(*a):
        raise RuntimeError("injected")
    rig.ctrl.sched.apply = boom
    rig.step()
    assert rig.ctrl.state == C.FAULT and rig.ctrl.fault_code == C.F_LOOP_EXCEPTION and rig.safe()
    assert rig.ctrl.loop_exceptions == 1


def test_bad_control_period_faults(rig):
    _drilling(rig)
    rig.sensors()
    rig.ctrl.step(rig.dt_us * 5)
    assert rig.ctrl.state == C.FAULT and rig.ctrl.fault_mask & (1 << (C.F_BAD_DT - 1))


# ------------------------------------------------------------- bad input
def test_out_of_range_set_points_are_refused_not_clamped(rig):
    before = (rig.ctrl.wob_sp, rig.ctrl.rpm_sp, rig.ctrl.rop_limit)
    rig.send("SetPoints", WobSp=5000.0, RpmSp=600.0, RopLimit=0.001)
    assert rig._collect_acks()["AckResult"] == C.ACK_OUT_OF_RANGE
    assert (rig.ctrl.wob_sp, rig.ctrl.rpm_sp, rig.ctrl.rop_limit) == before
    rig.send("Limits", TorqueLimit=10.0, WobLimit=300.0)           # beyond torque_op_max
    assert rig._collect_acks()["AckResult"] == C.ACK_OUT_OF_RANGE
    rig.send("DrillPlan", TargetDepth=5.0)
    assert rig._collect_acks()["AckResult"] == C.ACK_OUT_OF_RANGE
    rig.send("SetPoints", WobSp=200.0, RpmSp=800.0, RopLimit=0.001)
    assert rig._collect_acks()["AckResult"] == C.ACK_OK
    assert rig.ctrl.wob_sp == 2000 and rig.ctrl.rpm_sp == 8000
    assert rig.proto.rejected == 3


def test_malformed_and_unknown_frames_are_counted_and_dropped(rig):
    rig.proto.on_frame(0x300, bytearray(3), 3)     # SetPoints with the wrong length
    rig.proto.on_frame(0x7AB, bytearray(8), 8)     # nobody's id
    assert rig.proto.bad_frames == 1 and rig.proto.unknown_ids == 1
    assert rig.ctrl.wob_sp == rig.cfg["defaults"]["wob_sp_dn"]
    rig.step(10)
    assert rig.out["CtrlDiag"]["BadFrames"] == 1 and rig.out["CtrlDiag"]["UnknownIds"] == 1


def test_commands_outside_their_states_are_refused(rig):
    assert rig.command("START_AUTO")["AckResult"] == C.ACK_BAD_STATE   # IDLE
    assert rig.command("RESUME")["AckResult"] == C.ACK_BAD_STATE
    rig.cmd_seq += 1                   # a new CmdSeq (an old one is acknowledged DUPLICATE)
    rig.send("Command", Cmd=200, CmdSeq=rig.cmd_seq)
    assert rig._collect_acks()["AckResult"] == C.ACK_UNKNOWN_COMMAND
    rig.step()
    assert rig.ctrl.state == C.IDLE and rig.safe()


def test_arm_refused_while_fault_present(rig):
    rig.command("ARM")
    rig.silent = True
    rig.run(1.0, physics=False)
    assert rig.ctrl.state == C.FAULT
    assert rig.command("ARM")["AckResult"] == C.ACK_BAD_STATE
    assert rig.command("RESET")["AckResult"] == C.ACK_OK
    assert rig.ctrl.state == C.IDLE


def test_invalid_config_file_falls_back_to_builtin(tmp_path, builtin_cfg):
    bad = tmp_path / "rig_config.json"
    bad.write_text("{ not json")
    ld = rc_config.load(str(bad))
    assert ld.source == rc_config.SOURCE_INVALID and ld.cfg is rc_config.BUILTIN and ld.error
    cfg = json.loads(json.dumps(builtin_cfg))
    cfg["limits"]["vel_max_umps"] = -5
    bad.write_text(json.dumps(cfg))
    ld = rc_config.load(str(bad))
    assert ld.source == rc_config.SOURCE_INVALID and "vel_max_umps" in ld.error
    ctrl = RigController(ld.cfg, ld.source, ld.error)
    assert ctrl.fault_code == C.F_CONFIG and ctrl.state == C.IDLE
    good = tmp_path / "good.json"
    good.write_text(json.dumps(builtin_cfg))
    assert rc_config.load(str(good)).source == rc_config.SOURCE_FILE
    assert rc_config.load(str(tmp_path / "missing.json")).source == rc_config.SOURCE_BUILTIN


# ------------------------------------------------- near-bit WOB cross-check
def _dh(rig, wob_n, seq):
    rig.send("DownholeResult", DhFormation=15, DhFormationConf=0, DhSevStickSlip=3, DhSevWhirl=3,
             DhSevBounce=3, DhSevShock=3, DhSeq=seq, DhWob=wob_n, DhWobSeq=seq)


def test_near_bit_wob_disagreeing_on_three_words_in_a_row_faults(rig):
    _drilling(rig)
    rig.run(10.0)                                 # the surface WOB ring fills on bottom
    assert rig.ctrl.state == C.DRILLING
    surface = rig.ctrl.wob_dn / 10.0
    tol = rig.cfg["safety"]["wob_mismatch_dn"] / 10.0
    for seq in (1, 2):
        _dh(rig, surface + tol + 60.0, seq)       # the near-bit says much more than the surface
        rig.run(1.0)
        assert rig.ctrl.state == C.DRILLING       # not yet: one or two words
    _dh(rig, surface + tol + 60.0, 2)             # a repeat of the same word does not count
    rig.step()
    assert rig.ctrl.state == C.DRILLING
    _dh(rig, surface + tol + 60.0, 3)
    rig.step()
    assert rig.ctrl.state == C.FAULT and rig.ctrl.fault_code == C.F_WOB_MISMATCH and rig.safe()


def test_near_bit_wob_within_tolerance_or_one_odd_word_does_not_fault(rig):
    _drilling(rig)
    rig.run(10.0)
    surface = rig.ctrl.wob_dn / 10.0
    tol = rig.cfg["safety"]["wob_mismatch_dn"] / 10.0
    for seq, w in enumerate([surface + tol - 5, surface - tol + 5, surface + 3 * tol, surface,
                             surface + 3 * tol, surface + 3 * tol, surface], start=1):
        _dh(rig, max(w, 0.0), seq)
        rig.run(1.0)
    assert rig.ctrl.state == C.DRILLING and rig.ctrl.fault_mask == 0
    assert rig.ctrl.dh_checked == 7


def test_a_delayed_older_rigio_frame_is_ignored_and_counted(rig):
    """RigIOSeq must advance: a released frame delayed past a newer pressed one cannot
    reset the E-stop debounce (campaign seed 1071270072)."""
    _drilling(rig)
    rig.estop = 1
    rig.step()                                           # pressed, frame k
    stale = (rig.k - 2) & 0xFF
    rig.send("RigIO", EStop=0, RigIOSeq=stale)           # an older released frame arrives late
    assert rig.proto.stale_io == 1
    rig.step()
    assert rig.ctrl.state == C.ESTOP and rig.safe()


def test_stall_timer_ignores_laser_flicker_and_alarms_on_time(rig):
    """Loaded, no progress, the laser flickering by one count: STALL after stall_s."""
    _drilling(rig)
    stall_s = rig.cfg["safety"]["stall_ms"] / 1000.0
    base = rig.travel_m
    t0 = rig.t
    while rig.ctrl.state == C.DRILLING and rig.t - t0 < stall_s + 5.0:
        rig.travel_m = base + (0.0001 if rig.k % 2 else 0.0)   # ±0.1 mm of noise, no progress
        rig.hook_n = 400.0 - 150.0                                # 150 N on the bit
        rig.step()
    assert rig.ctrl.state == C.HOLD and rig.ctrl.fault_code == C.F_STALL
    # the window's first samples still see the smoothed travel (1.28 s) catching up
    # with the drilling before the stop
    assert stall_s - 0.1 <= rig.t - t0 <= stall_s + 5.0


def test_rigio_sequence_resynchronises_after_three_stale_frames(rig):
    """A corrupted RigIOSeq that jumped ahead (or a restarted node) must not blind the
    controller to the E-stop: the third stale frame in a row is taken as the new count."""
    _drilling(rig)
    rig.send("RigIO", EStop=0, RigIOSeq=(rig.k + 100) & 0xFF)    # a counter jumping ahead
    rig.estop = 1
    for _ in range(4):                                           # frames now look 'older'
        rig.step()
    assert rig.proto.stale_io == 2
    assert rig.ctrl.state == C.ESTOP and rig.safe()


# ------------------------------------------------- review findings (issue 20)
def _until(rig, pred, limit_s=120.0):
    t = 0.0
    while not pred() and t < limit_s:
        rig.run(0.01)
        t += 0.01
    return pred()


@pytest.mark.parametrize("where", ["pull_off", "check"])
def test_a_stuck_bit_is_not_pulled_up_to_the_load_cell_limit(where):
    """Lifting to prove the bit off bottom (pull-off, drill-off check) with the bit
    wedged: the hook load keeps rising past the WOB the bit carried, which is an
    overpull (WOB_IMPLAUSIBLE) within tens of N, not a lift until the cell's range."""
    cfg = copy.deepcopy(rc_defaults.BUILTIN)
    cfg["safety"]["drift_check_ms"] = 5000
    rig = RigHarness(cfg)
    c = rig.ctrl
    stuck = {"on": False}
    phys = rig.physics

    def physics(**kw):
        phys(**kw)
        if stuck["on"]:                  # the line stretches, the bit does not come up
            rig.wob_n = 2.0e4 * (rig.travel_m - 0.06 - rig._drilled)
            rig.hook_n = 400.0 - rig.wob_n
    rig.physics = physics
    rig.send("DrillPlan", TargetDepth=0.01 if where == "pull_off" else 0.2)
    assert rig.command("ARM")["AckResult"] == C.ACK_OK and rig.command("START_AUTO")["AckResult"] == C.ACK_OK
    want = C.SEQ_PULL_OFF if where == "pull_off" else C.SEQ_CHECK
    assert _until(rig, lambda: c.seq == want)
    stuck["on"] = True
    pull = 0.0
    t0 = rig.t
    while c.state not in (C.FAULT, C.ESTOP) and rig.t - t0 < 30:
        rig.run(0.01)
        pull = max(pull, -rig.wob_n)
    assert c.state == C.FAULT and c.fault_code == C.F_WOB_IMPLAUSIBLE and rig.safe()
    assert pull < 100.0                  # N of overpull; the cell's range is 990 N


def test_a_hung_rigio_node_repeating_its_last_frame_times_out(rig):
    _drilling(rig)
    frozen = (rig.k - 1) & 0xFF
    send = rig.send

    def hung(name, **s):
        send(name, **(dict(EStop=0, RigIOSeq=frozen) if name == "RigIO" else s))
    rig.send = hung
    rig.estop = 1                        # pressed: the hung node never says so
    rig.run(1.0)
    assert rig.ctrl.state == C.FAULT and rig.ctrl.fault_code == C.F_SENSOR_TIMEOUT and rig.safe()


def test_a_chattering_estop_contact_still_latches(rig):
    _drilling(rig)
    for k in range(6):                   # pressed, released, pressed, ...
        rig.estop = 1 - (k & 1)
        rig.step()
    assert rig.ctrl.state == C.ESTOP and rig.safe()


def test_a_drill_off_check_that_never_proves_off_bottom_faults_instead_of_lifting_for_ever():
    """The hook load never steadies (a noisy or broken cell): the lift is bounded by
    the time of 10 pull-off distances, and the top limit is no proof either."""
    cfg = copy.deepcopy(rc_defaults.BUILTIN)
    cfg["safety"]["drift_check_ms"] = 5000
    rig = RigHarness(cfg)
    c = rig.ctrl
    rig.send("DrillPlan", TargetDepth=0.2)
    assert rig.command("ARM")["AckResult"] == C.ACK_OK and rig.command("START_AUTO")["AckResult"] == C.ACK_OK
    assert _until(rig, lambda: c.seq == C.SEQ_CHECK)
    phys = rig.physics

    def noisy(**kw):
        phys(**kw)
        rig.hook_n += 40.0 if rig.k % 50 < 25 else -40.0      # a square wave on the cell
    rig.physics = noisy
    t0 = rig.t
    while c.state == C.DRILLING and rig.t - t0 < 60:
        rig.run(0.01)
    assert c.state == C.FAULT and c.fault_code in (C.F_HOOK_DRIFT, C.F_WOB_IMPLAUSIBLE, C.F_HOOK_SPIKE)
    assert rig.t - t0 < 15.0


def test_rigio_after_a_long_gap_resynchronises_at_once(rig):
    """After RigIO has been silent past the sensor timeout, the old sequence count
    means nothing: the first frames are taken whatever their count (campaign seed
    37945237: a bus silence, then an E-stop seen two frames late)."""
    _drilling(rig)
    send = rig.send
    rig.send = lambda name, **s: None if name == "RigIO" else send(name, **s)
    rig.run(1.5, physics=False)                          # 150 frames lost: the count jumps past 127
    assert rig.ctrl.state == C.FAULT and rig.ctrl.fault_code == C.F_SENSOR_TIMEOUT
    rig.send = send
    rig.estop = 1
    rig.step(2)
    assert rig.ctrl.state == C.ESTOP and rig.proto.stale_io == 0
