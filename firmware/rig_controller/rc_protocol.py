"""Rig controller <-> bus: decode received frames into the controller, validate set
points, and pack the controller's commands and status.

Message layouts come from ``rig_msgs`` (generated from rig.dbc).  Transport-neutral:
the board layer (CAN) and the serial link both call :meth:`on_frame` with
``(can_id, data, dlc)`` and send what :meth:`collect` queues.

Bad input: a known id with the wrong length is counted in ``bad_frames`` and dropped;
an unknown id is counted in ``unknown_ids``; a set point or limit out of range is
refused with CtrlAck OUT_OF_RANGE (the previous value stays - never clamped) and
counted in ``rejected``.

Authentication (``secoc``, docs/security.md): every frame that can move or stop the
rig or feeds its safety logic - the console's commands, set points, limits, plans,
identification and auto-driller settings, heartbeats, the RigIO E-stop frame and the
surface decoder's DownholeResult - takes effect only after its auth frame verified.
Extended-id, remote, FD/error frames and frames whose DLC is not their data length
(``flags``) are dropped before anything else.  The controller signs its drive
commands (the drives obey only those) and its SecStatus/SecFresh frames.
Sequence checks: the four sensor frames' counters must advance (a repeat is stale
and ignored, so a replayed or hung sensor times out; a repeat with other data means
two nodes claim the sensor: counted in ``conflicts``, BUS_CONFLICT when it repeats), the Heartbeat counter must change, and a
Command whose CmdSeq repeats the last one is acknowledged DUPLICATE and not applied.
"""
import rig_msgs as M
from canpack import getsig, setsig
from rc_codes import ACK_OK, ACK_OUT_OF_RANGE, ACK_BAD_STATE, ACK_DUPLICATE, ARMED, DRILLING, F_NO_KEY, F_BUS_CONFLICT
from rc_autodrill import R_RESTART
import secoc

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

STATUS_EVERY = const(10)  # status frames every 10th step (10 Hz at 100 Hz control)
AD_STATUS_EVERY = const(100)  # auto-driller status every 100th step (1 Hz at 100 Hz control)
ACK_SLOTS = const(4)
MAX_TX = const(3 + 4 + 1 + 3 + 4 + ACK_SLOTS)   # drives + their auth, status, ident, AD, sec (+auth), acks
NO_KEY_BIT = 1 << (F_NO_KEY - 1)
SEC_EVERY = const(100)   # SecStatus and SecFresh at 1 Hz (offset by half a second)
SENSOR_IDS = (M.ID_HOOK_LOAD, M.ID_BLOCK_POSITION, M.ID_TACHO, M.ID_TOP_DRIVE_FB)


class RigProtocol:
    def __init__(self, ctrl):
        self.c = ctrl
        self.bad_frames = 0
        self.io_seq = -1          # RigIOSeq of the last RigIO frame accepted
        self.stale_io = 0         # RigIO frames older than (or a repeat of) the last one: ignored
        self.stale_run = 0        # ... in a row (3 resynchronise: a node restart, a corrupted counter)
        self.unknown_ids = 0
        self.rejected = 0
        self.sec = secoc.SecBus()
        # sensor sequence counters (HookLoad, BlockPosition, Tacho, TopDriveFb): last
        # accepted counter (-1 none), and the frame, to tell a repeat from a conflict
        self.sn_seq = [-1] * 4
        self.sn_last = [bytearray(8) for _ in range(4)]
        self.sn_run = [0] * 4             # stale frames in a row
        self.sn_score = [0] * 4           # conflict score: +10 per conflict, -1 per fresh frame
        self.stale_sensor = 0
        self.conflicts = 0
        self.hb_last = -1
        self.cmd_seq = -1
        self.sec_sent = False          # SecStatus goes out on the first step too (nodes learn the epoch)
        self.b_ca = bytearray(M.DLC_CTRL_AUTH)      # CtrlAuth of the drive pair
        self.b_ss = bytearray(M.DLC_SEC_STATUS)
        self.b_ca_ss = bytearray(M.DLC_CTRL_STATUS_AUTH)
        self.b_sf = bytearray(M.DLC_SEC_FRESH)
        self.b_ca_sf = bytearray(M.DLC_CTRL_STATUS_AUTH)
        self.sec_ph = 0                # step phase of SecStatus/SecFresh (0..SEC_EVERY*N_RX-1, wraps)
        self.status_counter = 0
        self.b_dw = bytearray(M.DLC_DRAWWORKS_CMD)
        self.b_td = bytearray(M.DLC_TOP_DRIVE_CMD)
        self.b_st = bytearray(M.DLC_CTRL_STATUS)
        self.b_m1 = bytearray(M.DLC_CTRL_MEAS)
        self.b_m2 = bytearray(M.DLC_CTRL_MEAS2)
        self.b_dg = bytearray(M.DLC_CTRL_DIAG)
        self.b_il = bytearray(M.DLC_IDENT_LOG)
        self.b_as = bytearray(M.DLC_AUTO_DRILL_STATUS)
        self.b_am = bytearray(M.DLC_AUTO_DRILL_MSE)
        self.b_ai = bytearray(M.DLC_AUTO_DRILL_INFO)
        self.b_ack = [bytearray(M.DLC_CTRL_ACK) for _ in range(ACK_SLOTS)]
        self.n_ack = 0
        self.ack_count = 0
        # transmit queue filled by collect(): q_id[i], q_buf[i], q_dlc[i] for i < n
        self.q_id = [0] * MAX_TX
        self.q_buf = [self.b_dw] * MAX_TX
        self.q_dlc = [0] * MAX_TX

    # ------------------------------------------------------------------ receive
    def on_frame(self, can_id, d, dlc, flags=0):
        """One received frame: ``d[:dlc]`` its data; ``flags`` (secoc.F_*) from the
        link layer: extended id, remote frame, DLC not the data length, FD/error."""
        if flags:
            self.sec.receive(can_id, d, dlc, flags)      # counted as HYGIENE, dropped
            return
        exp = M.DLC.get(can_id, -1)
        if exp < 0:
            self.unknown_ids += 1
            return
        if dlc != exp:
            self.bad_frames += 1
            return
        r = self.sec.receive(can_id, d, dlc, 0)
        if r == 0:
            self._dispatch(can_id, d)
        elif r == 2:
            sc = self.sec
            self.c.keyed = True              # verified: a key is provisioned
            self._dispatch(sc.out_id, sc.out_buf)

    def _sensor_fresh(self, i, d, seq_spec, dlc):
        """Sensor ``i``'s frame ``d``: True when its counter advanced by 1..127 (use
        it).  A repeat of the last frame is stale (a replay or a hung node: the sensor
        then times out); a frame older than the last is stale (delayed); three stale
        in a row, or the first after a silence longer than the sensor timeout,
        resynchronise (a restarted node).  The same counter with other data means two
        nodes send this sensor (a spoofer, or miswiring), and so does a frame
        behind the last while the sensor is alive (a spoofer running ahead of the
        real node): ``conflicts``; BUS_CONFLICT when they keep coming (score +10 per
        same-counter conflict, +5 per frame behind, -1 per fresh frame, fault at 30)."""
        s = getsig(d, seq_spec)
        last = self.sn_seq[i]
        c = self.c
        if last >= 0 and c.age_us[i] <= c.sensor_timeout_us:
            delta = (s - last) & 0xFF
            if delta == 0 or (delta >= 128 and self.sn_run[i] < 2):
                b = self.sn_last[i]
                same = True
                j = 0
                while j < dlc:
                    if b[j] != d[j]:
                        same = False
                    j += 1
                if delta == 0 and same:
                    if self.stale_sensor < 0x3FFFFFFF:
                        self.stale_sensor += 1       # a repeat (a retransmission, a hung node)
                else:
                    # the same counter with other data, or a frame behind the last one
                    # while the sensor is alive: one node does not send its frames out
                    # of order, so a second node sends this sensor (its frames running
                    # ahead make the real ones look old)
                    if self.conflicts < 0x3FFFFFFF:
                        self.conflicts += 1
                    self.sn_score[i] += 10 if delta == 0 else 5
                    if self.sn_score[i] >= 30:
                        self.sn_score[i] = 30
                        c.raise_fault(F_BUS_CONFLICT)
                self.sn_run[i] += 1
                return False
        self.sn_run[i] = 0
        if self.sn_score[i] > 0:
            self.sn_score[i] -= 1
        self.sn_seq[i] = s
        b = self.sn_last[i]
        j = 0
        while j < dlc:
            b[j] = d[j]
            j += 1
        return True

    def _dispatch(self, can_id, d):
        c = self.c
        a = c.age_us
        if can_id == M.ID_HOOK_LOAD:
            if not self._sensor_fresh(0, d, M.HOOK_LOAD_SEQ, M.DLC_HOOK_LOAD):
                return
            c.hook_counts = getsig(d, M.HOOK_LOAD_COUNTS)
            c.hook_status = getsig(d, M.HOOK_LOAD_ADC_STATUS)
            c.new_hook = True
            a[0] = 0
        elif can_id == M.ID_BLOCK_POSITION:
            if not self._sensor_fresh(1, d, M.BLOCK_SEQ, M.DLC_BLOCK_POSITION):
                return
            c.travel_dmm = getsig(d, M.BLOCK_TRAVEL)
            c.limit_top = getsig(d, M.LIMIT_TOP)
            c.limit_bottom = getsig(d, M.LIMIT_BOTTOM)
            c.laser_valid = getsig(d, M.LASER_VALID)
            c.new_block = True
            a[1] = 0
        elif can_id == M.ID_TACHO:
            if not self._sensor_fresh(2, d, M.TACHO_SEQ, M.DLC_TACHO):
                return
            c.pulse_count = getsig(d, M.PULSE_COUNT)
            c.period_us = getsig(d, M.PULSE_PERIOD)
            a[2] = 0
        elif can_id == M.ID_TOP_DRIVE_FB:
            if not self._sensor_fresh(3, d, M.TOP_DRIVE_SEQ, M.DLC_TOP_DRIVE_FB):
                return
            c.torque_cnm = getsig(d, M.SURFACE_TORQUE)
            c.drive_fault = getsig(d, M.DRIVE_FAULT)
            c.new_torque = True
            a[3] = 0
        elif can_id == M.ID_RIG_IO:
            # a delayed older frame must not undo a newer one (the E-stop debounce counts
            # frames): RigIOSeq must advance by 1..127 (mod 256).  Three stale frames in a
            # row resynchronise (a restarted node, or a corrupted counter that jumped ahead)
            s = getsig(d, M.RIG_IOSEQ)
            # a repeat is never fresh (a hung node resending its last frame times out);
            # after a gap longer than the sensor timeout the old count means nothing: resync
            if self.io_seq >= 0 and (s == self.io_seq or (
                    a[4] <= c.sensor_timeout_us and not ((s - self.io_seq) & 0xFF) < 128 and self.stale_run < 2)):
                if self.stale_io < 0x3FFFFFFF:
                    self.stale_io += 1
                self.stale_run += 1
                return
            self.stale_run = 0
            self.io_seq = s
            c.estop_raw = getsig(d, M.ESTOP)
            c.new_io = True
            a[4] = 0
        elif can_id == M.ID_HEARTBEAT:
            h = getsig(d, M.HEARTBEAT_COUNTER)
            if h != self.hb_last:            # a heartbeat that does not count is no sign of life
                self.hb_last = h
                c.host_seen()
        elif can_id == M.ID_COMMAND:
            c.host_seen()
            q = getsig(d, M.CMD_SEQ)
            if self.cmd_seq >= 0 and ((q - self.cmd_seq) & 0xFF) >= 128 or q == self.cmd_seq:
                self._ack(can_id, ACK_DUPLICATE)   # the same or an older CmdSeq: already applied
                return
            self.cmd_seq = q
            self._ack(can_id, c.command(getsig(d, M.CMD)))
        elif can_id == M.ID_SET_POINTS:
            c.host_seen()
            w = getsig(d, M.WOB_SP)
            r = getsig(d, M.RPM_SP)
            q = getsig(d, M.ROP_LIMIT)
            if w > c.wob_max or w > c.wob_limit or r > c.rpm_max or q > c.rop_max:
                self._reject(can_id)
            else:
                c.wob_sp = w
                c.rpm_sp = r
                c.rop_limit = q
                if c.state == DRILLING:
                    c.ad.driller_override()     # the driller's set points win
                self._ack(can_id, ACK_OK)
        elif can_id == M.ID_DOWNHOLE_RESULT:
            c.ad.on_downhole(getsig(d, M.DH_FORMATION), getsig(d, M.DH_FORMATION_CONF),
                             getsig(d, M.DH_SEV_STICK_SLIP), getsig(d, M.DH_SEV_WHIRL),
                             getsig(d, M.DH_SEV_BOUNCE), getsig(d, M.DH_SEV_SHOCK))
            c.on_dh_wob(getsig(d, M.DH_WOB), getsig(d, M.DH_WOB_SEQ))
        elif can_id == M.ID_AUTO_DRILL_CMD:
            c.host_seen()
            m = getsig(d, M.AD_MODE_CMD)
            if m > 2:
                self._reject(can_id)
            else:
                c.ad.mode = m
                c.ad.use_dh = getsig(d, M.AD_USE_DOWNHOLE)
                if getsig(d, M.AD_RESTART):
                    c.ad.restart(R_RESTART)
                self._ack(can_id, ACK_OK)
        elif can_id == M.ID_AUTO_DRILL_WOB_ENV:
            c.host_seen()
            hi = getsig(d, M.ENV_WOB_MAX)
            if hi > c.wob_limit or not c.ad.set_wob_env(getsig(d, M.ENV_WOB_MIN), hi, getsig(d, M.ENV_WOB_STEP)):
                self._reject(can_id)
            else:
                self._ack(can_id, ACK_OK)
        elif can_id == M.ID_AUTO_DRILL_RPM_ENV:
            c.host_seen()
            if not c.ad.set_rpm_env(getsig(d, M.ENV_RPM_MIN), getsig(d, M.ENV_RPM_MAX), getsig(d, M.ENV_RPM_STEP),
                                    getsig(d, M.ENV_DWELL), getsig(d, M.ENV_MAX_STEPS)):
                self._reject(can_id)
            else:
                self._ack(can_id, ACK_OK)
        elif can_id == M.ID_LIMITS:
            c.host_seen()
            t = getsig(d, M.TORQUE_LIMIT)
            w = getsig(d, M.WOB_LIMIT)
            if t > c.torque_op_max or w > c.wob_max or w < c.wob_sp:
                self._reject(can_id)
            else:
                c.torque_limit = t
                c.wob_limit = w
                self._ack(can_id, ACK_OK)
        elif can_id == M.ID_DRILL_PLAN:
            c.host_seen()
            t = getsig(d, M.TARGET_DEPTH)
            if t <= 0 or t > c.depth_max:
                self._reject(can_id)
            else:
                c.target_depth = t
                self._ack(can_id, ACK_OK)
        elif can_id == M.ID_IDENT_CONFIG:
            c.host_seen()
            r = c.set_ident(getsig(d, M.IDENT_SIGNAL), getsig(d, M.IDENT_LOOP), getsig(d, M.IDENT_AMP),
                            getsig(d, M.IDENT_DURATION) * 10000 // c.dt_nom, getsig(d, M.IDENT_PARAM),
                            getsig(d, M.IDENT_KP))
            if r == ACK_OUT_OF_RANGE:
                self._reject(can_id)
            else:
                self._ack(can_id, r)
        elif can_id == M.ID_MANUAL_CMD:
            c.host_seen()
            v = getsig(d, M.MANUAL_VELOCITY)
            r = getsig(d, M.MANUAL_RPM)
            if v > c.vel_max or -v > c.vel_max or r > c.rpm_max:
                self._reject(can_id)
            elif c.state == ARMED:
                c.manual_vel_umps = v
                c.manual_drpm = r
            # outside ARMED the stream is ignored: the driller takes over with MANUAL
        # our own outputs echoed on the bus: nothing to do

    def _reject(self, can_id):
        self.rejected += 1
        self._ack(can_id, ACK_OUT_OF_RANGE)

    def _ack(self, can_id, result):
        if result == ACK_BAD_STATE:
            self.rejected += 1
        if self.n_ack >= ACK_SLOTS:
            return  # more than ACK_SLOTS commands in one step: later acks dropped
        b = self.b_ack[self.n_ack]
        self.ack_count = (self.ack_count + 1) & 0xFF
        setsig(b, M.ACK_ID, can_id)
        setsig(b, M.ACK_RESULT, result)
        setsig(b, M.ACK_COUNT, self.ack_count)
        self.n_ack += 1

    # ----------------------------------------------------------------- transmit
    def _q(self, i, can_id, buf):
        self.q_id[i] = can_id
        self.q_buf[i] = buf
        self.q_dlc[i] = len(buf)
        return i + 1

    def collect(self):
        """Pack this step's frames; returns how many are queued in q_*."""
        c = self.c
        b = self.b_dw
        setsig(b, M.VELOCITY_CMD, c.vel_cmd_umps)
        setsig(b, M.DRAWWORKS_ENABLE, c.dw_enable)
        setsig(b, M.BRAKE, c.brake)
        b = self.b_td
        setsig(b, M.DUTY_CMD, c.duty_q14)
        setsig(b, M.TOP_DRIVE_ENABLE, c.td_enable)
        n = self._q(0, M.ID_DRAWWORKS_CMD, self.b_dw)
        n = self._q(n, M.ID_TOP_DRIVE_CMD, self.b_td)
        sc = self.sec
        sc.sign(secoc.LINK_DRIVES, M.ID_DRAWWORKS_CMD, self.b_dw, M.DLC_DRAWWORKS_CMD,
                M.ID_TOP_DRIVE_CMD, self.b_td, M.DLC_TOP_DRIVE_CMD, self.b_ca)
        n = self._q(n, M.ID_CTRL_AUTH, self.b_ca)
        sc.end_step()
        c.keyed = sc.mac.keyed
        if not c.keyed and not (c.fault_mask & NO_KEY_BIT):
            c.raise_fault(F_NO_KEY)         # says why nothing the console sends is obeyed
        self.sec_ph = (self.sec_ph + 1) % (SEC_EVERY * secoc.N_RX)
        ph = self.sec_ph % SEC_EVERY
        if ph == 0 or not self.sec_sent:
            self.sec_sent = True
            sc.fill_status(self.b_ss)
            sc.sign(secoc.LINK_SEC_STATUS, M.ID_SEC_STATUS, self.b_ss, M.DLC_SEC_STATUS, -1, self.b_ss, 0,
                    self.b_ca_ss)
            n = self._q(n, M.ID_SEC_STATUS, self.b_ss)
            n = self._q(n, M.ID_CTRL_STATUS_AUTH, self.b_ca_ss)
        elif ph == SEC_EVERY // 2:
            sc.fill_fresh(self.b_sf, self.sec_ph // SEC_EVERY)
            sc.sign(secoc.LINK_SEC_FRESH, M.ID_SEC_FRESH, self.b_sf, M.DLC_SEC_FRESH, -1, self.b_sf, 0,
                    self.b_ca_sf)
            n = self._q(n, M.ID_SEC_FRESH, self.b_sf)
            n = self._q(n, M.ID_CTRL_STATUS_AUTH, self.b_ca_sf)
        i = 0
        while i < self.n_ack:
            n = self._q(n, M.ID_CTRL_ACK, self.b_ack[i])
            i += 1
        self.n_ack = 0
        if c.id_log:                       # an identification sample was taken this step
            c.id_log = False
            b = self.b_il
            setsig(b, M.IDENT_U, c.id_u)
            setsig(b, M.IDENT_Y, c.wob_dn)
            setsig(b, M.IDENT_STEP, c.id_step & 0xFFFF)
            n = self._q(n, M.ID_IDENT_LOG, b)
        if c.steps % STATUS_EVERY == 0:
            self.status_counter = (self.status_counter + 1) & 0xFF
            b = self.b_st
            setsig(b, M.STATE, c.state)
            setsig(b, M.SEQ_STEP, c.seq)
            setsig(b, M.MODE, 1 if c.auto else 0)
            setsig(b, M.SELECTED_LOOP, c.selected)
            setsig(b, M.FAULT_CODE, c.fault_code)
            setsig(b, M.FAULT_MASK, c.fault_mask & 0xFFFF)
            setsig(b, M.FAULT_MASK_HI, c.fault_mask >> 16)
            setsig(b, M.STATUS_COUNTER, self.status_counter)
            setsig(b, M.CONFIG_SOURCE, c.config_source)
            b = self.b_m1
            setsig(b, M.WOB, c.wob_dn)
            setsig(b, M.BIT_RPM, c.drpm)
            setsig(b, M.BIT_DEPTH, c.depth_dmm)
            b = self.b_m2
            setsig(b, M.TORQUE_MEAS, c.torque_cnm)
            setsig(b, M.BLOCK_VELOCITY, c.vel_umps)
            setsig(b, M.HOOK_LOAD_N, c.hook_dn // 100)
            b = self.b_dg
            setsig(b, M.BAD_FRAMES, self.bad_frames)
            setsig(b, M.UNKNOWN_IDS, self.unknown_ids)
            setsig(b, M.REJECTED, self.rejected)
            setsig(b, M.LOOP_EXCEPTIONS, c.loop_exceptions)
            setsig(b, M.STALE_INPUTS, (c.tacho.bad_jumps + self.stale_io + self.stale_sensor + self.conflicts) & 0xFF)
            n = self._q(n, M.ID_CTRL_STATUS, self.b_st)
            n = self._q(n, M.ID_CTRL_MEAS, self.b_m1)
            n = self._q(n, M.ID_CTRL_MEAS2, self.b_m2)
            n = self._q(n, M.ID_CTRL_DIAG, self.b_dg)
        if c.steps % AD_STATUS_EVERY == 0:
            a = c.ad
            b = self.b_as
            setsig(b, M.AD_MODE, a.mode)
            setsig(b, M.AD_PHASE, a.phase)
            setsig(b, M.AD_REASON, a.reason)
            setsig(b, M.AD_DOWNHOLE, a.dh_state)
            setsig(b, M.AD_STEPS, a.steps & 0xFF)
            setsig(b, M.REC_WOB, a.rec_wob)
            setsig(b, M.REC_RPM, a.rec_rpm)
            b = self.b_am
            setsig(b, M.AD_MSE, a.mse if a.mse < 0xFFFFFF else 0xFFFFFF)
            setsig(b, M.AD_MSE_PRED, a.mse_pred if a.mse_pred < 0xFFFFFF else 0xFFFFFF)
            setsig(b, M.AD_MSE_BAND, a.mse_band // 10 if a.mse_band < 655350 else 0xFFFF)
            b = self.b_ai
            setsig(b, M.AD_FOUNDER_WOB, a.founder_wob)
            setsig(b, M.AD_FORMATION, a.formation)
            setsig(b, M.AD_MITIGATING, a.mitigating)
            setsig(b, M.AD_SEARCHES, a.searches & 0xFFFF)
            setsig(b, M.AD_RESTARTS, a.restarts & 0xFFFF)
            n = self._q(n, M.ID_AUTO_DRILL_STATUS, self.b_as)
            n = self._q(n, M.ID_AUTO_DRILL_MSE, self.b_am)
            n = self._q(n, M.ID_AUTO_DRILL_INFO, self.b_ai)
        return n
