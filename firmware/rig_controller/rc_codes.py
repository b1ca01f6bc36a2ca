"""States, sequencer steps, fault codes and command results of the rig controller.

The numeric values are the DBC's value tables (CtrlStatus.State, .SeqStep,
.SelectedLoop, CtrlAck.AckResult, Command.Cmd);
``tests/test_can_layout.py::test_firmware_codes_match_dbc_value_tables`` checks the
states, steps, commands and results against rig.dbc (the loop selection is not
checked there).  Fault codes are reported in CtrlStatus.FaultCode (most recent) and
CtrlStatus.FaultMask (bit n = code n+1 active, codes 1..16) and CtrlStatus.FaultMaskHi
(bit n = code n+17 active, codes 17..24).
"""
try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

# supervisor states
IDLE = const(0)
ARMED = const(1)
DRILLING = const(2)
HOLD = const(3)
FAULT = const(4)
ESTOP = const(5)

# sequencer steps (auto mode, state DRILLING)
SEQ_NONE = const(0)
SEQ_SETTLE = const(1)
SEQ_TARE = const(2)
SEQ_SPIN_UP = const(3)
SEQ_LOWER = const(4)
SEQ_DRILL = const(5)
SEQ_PULL_OFF = const(6)
SEQ_DONE = const(7)
SEQ_IDENT = const(8)         # identification run (on bottom, replaces DRILL until it ends)
SEQ_CHECK = const(9)         # drill-off check: off bottom, hook load against the tare, then re-tag

# auto-driller loop selection
SEL_NONE = const(0)
SEL_WOB = const(1)
SEL_ROP = const(2)
SEL_TORQUE = const(3)

# commands (Command.Cmd)
CMD_NONE = const(0)
CMD_ARM = const(1)
CMD_DISARM = const(2)
CMD_START_AUTO = const(3)
CMD_HOLD = const(4)
CMD_RESUME = const(5)
CMD_ABORT = const(6)
CMD_RESET = const(7)
CMD_TARE = const(8)
CMD_MANUAL = const(9)
CMD_IDENT = const(10)        # start the identification run configured by IdentConfig
CMD_IDENT_STOP = const(11)   # end it early

# acknowledgement results (CtrlAck.AckResult)
ACK_OK = const(0)            # DBC: ACCEPTED
ACK_ACCEPTED = ACK_OK
ACK_OUT_OF_RANGE = const(1)
ACK_BAD_STATE = const(2)
ACK_UNKNOWN_COMMAND = const(3)
ACK_BAD_LENGTH = const(4)
ACK_NO_KEY = const(5)        # no rig key provisioned: the controller cannot arm
ACK_DUPLICATE = const(6)     # CmdSeq not new: the command was already applied

# fault codes: what happened -> where the rig goes
F_NONE = const(0)
F_ESTOP = const(1)            # E-stop input -> ESTOP (latched until released + RESET)
F_WATCHDOG = const(2)         # no valid host frame within watchdog_ms -> FAULT
F_SENSOR_TIMEOUT = const(3)   # a sensor message older than sensor_timeout_ms -> FAULT
F_HOOK_RANGE = const(4)       # load-cell status/code/value out of range -> FAULT
F_HOOK_STUCK = const(5)       # load-cell counts identical for stuck_ms -> FAULT
F_HOOK_SPIKE = const(6)       # rate-of-change limit broken on consecutive samples -> FAULT
F_BLOCK_POS = const(7)        # laser invalid or travel outside its range -> FAULT
F_TACH_MISSING = const(8)     # commanded to rotate but no tachometer pulses -> FAULT
F_TORQUE_LIMIT = const(9)     # surface torque above twist-off protection -> HOLD (back off)
F_WOB_LIMIT = const(10)       # WOB above the WOB limit -> HOLD (back off)
F_DRIVE = const(11)           # top drive reports a fault -> FAULT
F_LIMIT_SWITCH = const(12)    # bottom limit switch while lowering -> FAULT
F_LOOP_EXCEPTION = const(13)  # unexpected exception in the control step -> FAULT
F_CONFIG = const(14)          # config file invalid, built-in default used (warning only)
F_TORQUE_RANGE = const(15)    # torque reading outside the sensor range -> FAULT
F_BAD_DT = const(16)          # control step dt outside 0.5..2x nominal -> FAULT
F_STALL = const(17)           # bit loaded, no depth progress for stall_ms -> HOLD (pick up, wait for the driller)
F_WOB_IMPLAUSIBLE = const(18) # WOB estimate below -wob_neg_dn or above the tared hanging weight -> FAULT
F_TAG_TIMEOUT = const(19)     # lowering for tag_timeout_ms without tagging bottom -> FAULT
F_HOOK_DRIFT = const(20)      # off bottom, hook load differs from the tare by more than drift_tol_dn -> FAULT
F_WOB_MISMATCH = const(21)    # near-bit WOB (short hop + uplink) outside the surface WOB's range +- wob_mismatch_dn
F_NO_KEY = const(22)          # no rig key provisioned: secured frames refused, cannot arm (warning)
F_BUS_CONFLICT = const(23)    # two nodes send the same sensor frame (a spoofer or miswiring) -> FAULT
                              # on DH_MISMATCH_WORDS words in a row -> FAULT

# faults that stop the rig (FAULT state) vs hold it (HOLD state); others are warnings
FAULT_MASK_STOP = const((1 << (F_WATCHDOG - 1)) | (1 << (F_SENSOR_TIMEOUT - 1)) | (1 << (F_HOOK_RANGE - 1))
                        | (1 << (F_HOOK_STUCK - 1)) | (1 << (F_HOOK_SPIKE - 1)) | (1 << (F_BLOCK_POS - 1))
                        | (1 << (F_TACH_MISSING - 1)) | (1 << (F_DRIVE - 1)) | (1 << (F_LIMIT_SWITCH - 1))
                        | (1 << (F_LOOP_EXCEPTION - 1)) | (1 << (F_TORQUE_RANGE - 1)) | (1 << (F_BAD_DT - 1))
                        | (1 << (F_WOB_IMPLAUSIBLE - 1)) | (1 << (F_TAG_TIMEOUT - 1)) | (1 << (F_HOOK_DRIFT - 1))
                        | (1 << (F_WOB_MISMATCH - 1)) | (1 << (F_BUS_CONFLICT - 1)))
FAULT_MASK_HOLD = const((1 << (F_TORQUE_LIMIT - 1)) | (1 << (F_WOB_LIMIT - 1)) | (1 << (F_STALL - 1)))
