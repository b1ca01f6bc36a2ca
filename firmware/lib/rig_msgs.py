"""GENERATED from rig.dbc by `rigloop gen msgs` - do not edit.

Message ids (ID_*), lengths (DLC_*), signal specs for canpack.getsig/setsig
(start | length << 6 | signed << 11) and the DBC value tables.
"""
try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

# HookLoad (RIG_IO -> CTRL)
ID_HOOK_LOAD = const(0x100)
DLC_HOOK_LOAD = const(8)
HOOK_LOAD_COUNTS = const(3584)  # bits 0+24, signed, scale 1 counts
HOOK_LOAD_ADC_STATUS = const(536)  # bits 24+8, unsigned, scale 1
HOOK_LOAD_ADC_STATUS_OK = const(0)
HOOK_LOAD_ADC_STATUS_OVER_RANGE = const(1)
HOOK_LOAD_ADC_STATUS_UNDER_RANGE = const(2)
HOOK_LOAD_ADC_STATUS_ADC_FAULT = const(3)
HOOK_LOAD_SEQ = const(544)  # bits 32+8, unsigned, scale 1

# BlockPosition (RIG_IO -> CTRL)
ID_BLOCK_POSITION = const(0x101)
DLC_BLOCK_POSITION = const(8)
BLOCK_TRAVEL = const(1536)  # bits 0+24, unsigned, scale 0.0001 m
LIMIT_TOP = const(88)  # bits 24+1, unsigned, scale 1
LIMIT_BOTTOM = const(89)  # bits 25+1, unsigned, scale 1
LASER_VALID = const(90)  # bits 26+1, unsigned, scale 1
BLOCK_SEQ = const(544)  # bits 32+8, unsigned, scale 1

# Tacho (RIG_IO -> CTRL)
ID_TACHO = const(0x102)
DLC_TACHO = const(8)
PULSE_COUNT = const(1024)  # bits 0+16, unsigned, scale 1 pulses
PULSE_PERIOD = const(1552)  # bits 16+24, unsigned, scale 1e-06 s
TACHO_SEQ = const(552)  # bits 40+8, unsigned, scale 1

# TopDriveFb (DRIVES -> CTRL)
ID_TOP_DRIVE_FB = const(0x103)
DLC_TOP_DRIVE_FB = const(8)
SURFACE_TORQUE = const(3584)  # bits 0+24, signed, scale 0.01 N.m
MOTOR_CURRENT = const(3096)  # bits 24+16, signed, scale 0.1 A
DRIVE_FAULT = const(104)  # bits 40+1, unsigned, scale 1
TOP_DRIVE_SEQ = const(560)  # bits 48+8, unsigned, scale 1

# RigIO (RIG_IO -> CTRL)
ID_RIG_IO = const(0x104)
DLC_RIG_IO = const(2)
ESTOP = const(64)  # bits 0+1, unsigned, scale 1
RIG_IOSEQ = const(520)  # bits 8+8, unsigned, scale 1

# RigIOAuth (RIG_IO -> CTRL)
ID_RIG_IOAUTH = const(0x10F)
DLC_RIG_IOAUTH = const(8)
AUTH_LINK = const(512)  # bits 0+8, unsigned, scale 1
AUTH_FRESH = const(1032)  # bits 8+16, unsigned, scale 1
AUTH_MAC_LO = const(1304)  # bits 24+20, unsigned, scale 1
AUTH_MAC_HI = const(1324)  # bits 44+20, unsigned, scale 1

# DrawworksCmd (CTRL -> RIG_IO)
ID_DRAWWORKS_CMD = const(0x200)
DLC_DRAWWORKS_CMD = const(4)
VELOCITY_CMD = const(3584)  # bits 0+24, signed, scale 1e-06 m/s
DRAWWORKS_ENABLE = const(88)  # bits 24+1, unsigned, scale 1
BRAKE = const(89)  # bits 25+1, unsigned, scale 1

# TopDriveCmd (CTRL -> DRIVES)
ID_TOP_DRIVE_CMD = const(0x201)
DLC_TOP_DRIVE_CMD = const(4)
DUTY_CMD = const(3072)  # bits 0+16, signed, scale 6.10352e-05
TOP_DRIVE_ENABLE = const(80)  # bits 16+1, unsigned, scale 1

# CtrlAuth (CTRL -> DRIVES, RIG_IO)
ID_CTRL_AUTH = const(0x20F)
DLC_CTRL_AUTH = const(8)
# AUTH_LINK: as above
# AUTH_FRESH: as above
# AUTH_MAC_LO: as above
# AUTH_MAC_HI: as above

# SetPoints (HMI -> CTRL)
ID_SET_POINTS = const(0x300)
DLC_SET_POINTS = const(8)
WOB_SP = const(1536)  # bits 0+24, unsigned, scale 0.1 N
RPM_SP = const(1048)  # bits 24+16, unsigned, scale 0.1 rpm
ROP_LIMIT = const(1576)  # bits 40+24, unsigned, scale 1e-06 m/s

# Limits (HMI -> CTRL)
ID_LIMITS = const(0x301)
DLC_LIMITS = const(8)
TORQUE_LIMIT = const(1536)  # bits 0+24, unsigned, scale 0.01 N.m
WOB_LIMIT = const(1560)  # bits 24+24, unsigned, scale 0.1 N

# DrillPlan (HMI -> CTRL)
ID_DRILL_PLAN = const(0x302)
DLC_DRILL_PLAN = const(4)
TARGET_DEPTH = const(1536)  # bits 0+24, unsigned, scale 0.0001 m

# Command (HMI -> CTRL)
ID_COMMAND = const(0x303)
DLC_COMMAND = const(2)
CMD = const(512)  # bits 0+8, unsigned, scale 1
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
CMD_IDENT = const(10)
CMD_IDENT_STOP = const(11)
CMD_SEQ = const(520)  # bits 8+8, unsigned, scale 1

# ManualCmd (HMI -> CTRL)
ID_MANUAL_CMD = const(0x304)
DLC_MANUAL_CMD = const(8)
MANUAL_VELOCITY = const(3584)  # bits 0+24, signed, scale 1e-06 m/s
MANUAL_RPM = const(1048)  # bits 24+16, unsigned, scale 0.1 rpm

# Heartbeat (HMI -> CTRL)
ID_HEARTBEAT = const(0x305)
DLC_HEARTBEAT = const(1)
HEARTBEAT_COUNTER = const(512)  # bits 0+8, unsigned, scale 1

# IdentConfig (HMI -> CTRL)
ID_IDENT_CONFIG = const(0x306)
DLC_IDENT_CONFIG = const(8)
IDENT_SIGNAL = const(128)  # bits 0+2, unsigned, scale 1
IDENT_SIGNAL_STEP = const(0)
IDENT_SIGNAL_PRBS = const(1)
IDENT_SIGNAL_CHIRP = const(2)
IDENT_LOOP = const(66)  # bits 2+1, unsigned, scale 1
IDENT_LOOP_OPEN = const(0)
IDENT_LOOP_P_WOB = const(1)
IDENT_AMP = const(1032)  # bits 8+16, unsigned, scale 1e-06 m/s
IDENT_DURATION = const(1048)  # bits 24+16, unsigned, scale 0.01 s
IDENT_PARAM = const(552)  # bits 40+8, unsigned, scale 1
IDENT_KP = const(1072)  # bits 48+16, unsigned, scale 3.90625e-08 m/s/N

# AutoDrillCmd (HMI -> CTRL)
ID_AUTO_DRILL_CMD = const(0x307)
DLC_AUTO_DRILL_CMD = const(1)
AD_MODE_CMD = const(128)  # bits 0+2, unsigned, scale 1
AD_MODE_CMD_OFF = const(0)
AD_MODE_CMD_ADVISORY = const(1)
AD_MODE_CMD_AUTONOMOUS = const(2)
AD_USE_DOWNHOLE = const(66)  # bits 2+1, unsigned, scale 1
AD_RESTART = const(67)  # bits 3+1, unsigned, scale 1

# AutoDrillWobEnv (HMI -> CTRL)
ID_AUTO_DRILL_WOB_ENV = const(0x308)
DLC_AUTO_DRILL_WOB_ENV = const(8)
ENV_WOB_MIN = const(1536)  # bits 0+24, unsigned, scale 0.1 N
ENV_WOB_MAX = const(1560)  # bits 24+24, unsigned, scale 0.1 N
ENV_WOB_STEP = const(1072)  # bits 48+16, unsigned, scale 0.1 N

# AutoDrillRpmEnv (HMI -> CTRL)
ID_AUTO_DRILL_RPM_ENV = const(0x309)
DLC_AUTO_DRILL_RPM_ENV = const(8)
ENV_RPM_MIN = const(1024)  # bits 0+16, unsigned, scale 0.1 rpm
ENV_RPM_MAX = const(1040)  # bits 16+16, unsigned, scale 0.1 rpm
ENV_RPM_STEP = const(1056)  # bits 32+16, unsigned, scale 0.1 rpm
ENV_DWELL = const(560)  # bits 48+8, unsigned, scale 1 s
ENV_MAX_STEPS = const(568)  # bits 56+8, unsigned, scale 1

# DownholeResult (SURFACE -> CTRL)
ID_DOWNHOLE_RESULT = const(0x30A)
DLC_DOWNHOLE_RESULT = const(7)
DH_FORMATION = const(256)  # bits 0+4, unsigned, scale 1
DH_FORMATION_CONF = const(260)  # bits 4+4, unsigned, scale 0.0666667
DH_SEV_STICK_SLIP = const(136)  # bits 8+2, unsigned, scale 1
DH_SEV_WHIRL = const(138)  # bits 10+2, unsigned, scale 1
DH_SEV_BOUNCE = const(140)  # bits 12+2, unsigned, scale 1
DH_SEV_SHOCK = const(142)  # bits 14+2, unsigned, scale 1
DH_SEQ = const(528)  # bits 16+8, unsigned, scale 1
DH_WOB = const(1560)  # bits 24+24, unsigned, scale 0.1 N
DH_WOB_SEQ = const(560)  # bits 48+8, unsigned, scale 1

# HmiAuth (HMI -> CTRL)
ID_HMI_AUTH = const(0x30F)
DLC_HMI_AUTH = const(8)
# AUTH_LINK: as above
# AUTH_FRESH: as above
# AUTH_MAC_LO: as above
# AUTH_MAC_HI: as above

# SurfaceAuth (SURFACE -> CTRL)
ID_SURFACE_AUTH = const(0x31F)
DLC_SURFACE_AUTH = const(8)
# AUTH_LINK: as above
# AUTH_FRESH: as above
# AUTH_MAC_LO: as above
# AUTH_MAC_HI: as above

# CtrlStatus (CTRL -> HMI)
ID_CTRL_STATUS = const(0x400)
DLC_CTRL_STATUS = const(8)
STATE = const(256)  # bits 0+4, unsigned, scale 1
STATE_IDLE = const(0)
STATE_ARMED = const(1)
STATE_DRILLING = const(2)
STATE_HOLD = const(3)
STATE_FAULT = const(4)
STATE_ESTOP = const(5)
SEQ_STEP = const(260)  # bits 4+4, unsigned, scale 1
SEQ_STEP_NONE = const(0)
SEQ_STEP_SETTLE = const(1)
SEQ_STEP_TARE = const(2)
SEQ_STEP_SPIN_UP = const(3)
SEQ_STEP_LOWER = const(4)
SEQ_STEP_DRILL = const(5)
SEQ_STEP_PULL_OFF = const(6)
SEQ_STEP_DONE = const(7)
SEQ_STEP_IDENT = const(8)
SEQ_STEP_CHECK = const(9)
MODE = const(136)  # bits 8+2, unsigned, scale 1
MODE_MANUAL = const(0)
MODE_AUTO = const(1)
SELECTED_LOOP = const(138)  # bits 10+2, unsigned, scale 1
SELECTED_LOOP_NONE = const(0)
SELECTED_LOOP_WOB = const(1)
SELECTED_LOOP_ROP = const(2)
SELECTED_LOOP_TORQUE = const(3)
FAULT_CODE = const(528)  # bits 16+8, unsigned, scale 1
FAULT_MASK = const(1048)  # bits 24+16, unsigned, scale 1
STATUS_COUNTER = const(552)  # bits 40+8, unsigned, scale 1
CONFIG_SOURCE = const(176)  # bits 48+2, unsigned, scale 1
CONFIG_SOURCE_BUILTIN = const(0)
CONFIG_SOURCE_FILE = const(1)
CONFIG_SOURCE_FILE_INVALID_BUILTIN_USED = const(2)
FAULT_MASK_HI = const(568)  # bits 56+8, unsigned, scale 1

# CtrlMeas (CTRL -> HMI)
ID_CTRL_MEAS = const(0x401)
DLC_CTRL_MEAS = const(8)
WOB = const(3584)  # bits 0+24, signed, scale 0.1 N
BIT_RPM = const(3096)  # bits 24+16, signed, scale 0.1 rpm
BIT_DEPTH = const(3624)  # bits 40+24, signed, scale 0.0001 m

# CtrlMeas2 (CTRL -> HMI)
ID_CTRL_MEAS2 = const(0x402)
DLC_CTRL_MEAS2 = const(8)
TORQUE_MEAS = const(3584)  # bits 0+24, signed, scale 0.01 N.m
BLOCK_VELOCITY = const(3352)  # bits 24+20, signed, scale 1e-06 m/s
HOOK_LOAD_N = const(3372)  # bits 44+20, signed, scale 10 N

# CtrlAck (CTRL -> HMI)
ID_CTRL_ACK = const(0x403)
DLC_CTRL_ACK = const(4)
ACK_ID = const(704)  # bits 0+11, unsigned, scale 1
ACK_RESULT = const(528)  # bits 16+8, unsigned, scale 1
ACK_RESULT_ACCEPTED = const(0)
ACK_RESULT_OUT_OF_RANGE = const(1)
ACK_RESULT_BAD_STATE = const(2)
ACK_RESULT_UNKNOWN_COMMAND = const(3)
ACK_RESULT_BAD_LENGTH = const(4)
ACK_RESULT_NO_KEY = const(5)
ACK_RESULT_DUPLICATE = const(6)
ACK_COUNT = const(536)  # bits 24+8, unsigned, scale 1

# CtrlDiag (CTRL -> HMI)
ID_CTRL_DIAG = const(0x404)
DLC_CTRL_DIAG = const(8)
BAD_FRAMES = const(1024)  # bits 0+16, unsigned, scale 1
UNKNOWN_IDS = const(1040)  # bits 16+16, unsigned, scale 1
REJECTED = const(1056)  # bits 32+16, unsigned, scale 1
LOOP_EXCEPTIONS = const(560)  # bits 48+8, unsigned, scale 1
STALE_INPUTS = const(568)  # bits 56+8, unsigned, scale 1

# IdentLog (CTRL -> HMI)
ID_IDENT_LOG = const(0x405)
DLC_IDENT_LOG = const(8)
IDENT_U = const(3584)  # bits 0+24, signed, scale 1e-06 m/s
IDENT_Y = const(3608)  # bits 24+24, signed, scale 0.1 N
IDENT_STEP = const(1072)  # bits 48+16, unsigned, scale 1

# AutoDrillStatus (CTRL -> HMI)
ID_AUTO_DRILL_STATUS = const(0x406)
DLC_AUTO_DRILL_STATUS = const(8)
AD_MODE = const(128)  # bits 0+2, unsigned, scale 1
AD_MODE_OFF = const(0)
AD_MODE_ADVISORY = const(1)
AD_MODE_AUTONOMOUS = const(2)
AD_PHASE = const(258)  # bits 2+4, unsigned, scale 1
AD_PHASE_IDLE = const(0)
AD_PHASE_SETTLE = const(1)
AD_PHASE_SEARCH_WOB = const(2)
AD_PHASE_SEARCH_RPM = const(3)
AD_PHASE_HOLD = const(4)
AD_PHASE_MITIGATE = const(5)
AD_REASON = const(262)  # bits 6+4, unsigned, scale 1
AD_REASON_NONE = const(0)
AD_REASON_START = const(1)
AD_REASON_MSE_CHANGE = const(2)
AD_REASON_FORMATION = const(3)
AD_REASON_DYSFUNCTION = const(4)
AD_REASON_TORQUE = const(5)
AD_REASON_FOUNDER = const(6)
AD_REASON_ENVELOPE = const(7)
AD_REASON_DRILLER = const(8)
AD_REASON_DOWNHOLE_STALE = const(9)
AD_REASON_RESTART = const(10)
AD_REASON_MAX_STEPS = const(11)
AD_REASON_ROP_LIMIT = const(12)
AD_DOWNHOLE = const(138)  # bits 10+2, unsigned, scale 1
AD_DOWNHOLE_NOT_USED = const(0)
AD_DOWNHOLE_FRESH = const(1)
AD_DOWNHOLE_STALE = const(2)
AD_STEPS = const(524)  # bits 12+8, unsigned, scale 1
REC_WOB = const(1556)  # bits 20+24, unsigned, scale 0.1 N
REC_RPM = const(1068)  # bits 44+16, unsigned, scale 0.1 rpm

# AutoDrillMse (CTRL -> HMI)
ID_AUTO_DRILL_MSE = const(0x407)
DLC_AUTO_DRILL_MSE = const(8)
AD_MSE = const(1536)  # bits 0+24, unsigned, scale 1000 Pa
AD_MSE_PRED = const(1560)  # bits 24+24, unsigned, scale 1000 Pa
AD_MSE_BAND = const(1072)  # bits 48+16, unsigned, scale 10000 Pa

# AutoDrillInfo (CTRL -> HMI)
ID_AUTO_DRILL_INFO = const(0x408)
DLC_AUTO_DRILL_INFO = const(8)
AD_FOUNDER_WOB = const(1536)  # bits 0+24, unsigned, scale 0.1 N
AD_FORMATION = const(280)  # bits 24+4, unsigned, scale 1
AD_MITIGATING = const(284)  # bits 28+4, unsigned, scale 1
AD_SEARCHES = const(1056)  # bits 32+16, unsigned, scale 1
AD_RESTARTS = const(1072)  # bits 48+16, unsigned, scale 1

# SecStatus (CTRL -> HMI)
ID_SEC_STATUS = const(0x409)
DLC_SEC_STATUS = const(8)
SEC_EPOCH = const(1024)  # bits 0+16, unsigned, scale 1
SEC_KEY_ID = const(400)  # bits 16+6, unsigned, scale 1
SEC_KEYED = const(86)  # bits 22+1, unsigned, scale 1
REJ_BAD_MAC = const(536)  # bits 24+8, unsigned, scale 1
REJ_REPLAY = const(544)  # bits 32+8, unsigned, scale 1
REJ_UNAUTH = const(552)  # bits 40+8, unsigned, scale 1
REJ_HYGIENE = const(560)  # bits 48+8, unsigned, scale 1
REJ_NO_KEY = const(568)  # bits 56+8, unsigned, scale 1

# SecFresh (CTRL -> HMI)
ID_SEC_FRESH = const(0x40A)
DLC_SEC_FRESH = const(8)
FRESH_STREAM = const(512)  # bits 0+8, unsigned, scale 1
FRESH_EPOCH = const(1032)  # bits 8+16, unsigned, scale 1
FRESH_HI = const(1048)  # bits 24+16, unsigned, scale 1
FRESH_LO = const(1064)  # bits 40+16, unsigned, scale 1

# CtrlStatusAuth (CTRL -> DRIVES, HMI, RIG_IO, SURFACE)
ID_CTRL_STATUS_AUTH = const(0x40F)
DLC_CTRL_STATUS_AUTH = const(8)
# AUTH_LINK: as above
# AUTH_FRESH: as above
# AUTH_MAC_LO: as above
# AUTH_MAC_HI: as above

# HilSync (HIL -> CTRL)
ID_HIL_SYNC = const(0x700)
DLC_HIL_SYNC = const(4)
SYNC_STEP = const(1024)  # bits 0+16, unsigned, scale 1
SYNC_DT = const(1040)  # bits 16+16, unsigned, scale 1e-06 s

# HilSyncDone (CTRL -> HIL)
ID_HIL_SYNC_DONE = const(0x701)
DLC_HIL_SYNC_DONE = const(4)
DONE_STEP = const(1024)  # bits 0+16, unsigned, scale 1
DONE_FRAMES = const(528)  # bits 16+8, unsigned, scale 1

# id -> expected data length, for rejecting frames of the wrong size
DLC = {ID_HOOK_LOAD: DLC_HOOK_LOAD, ID_BLOCK_POSITION: DLC_BLOCK_POSITION, ID_TACHO: DLC_TACHO, ID_TOP_DRIVE_FB: DLC_TOP_DRIVE_FB, ID_RIG_IO: DLC_RIG_IO, ID_RIG_IOAUTH: DLC_RIG_IOAUTH, ID_DRAWWORKS_CMD: DLC_DRAWWORKS_CMD, ID_TOP_DRIVE_CMD: DLC_TOP_DRIVE_CMD, ID_CTRL_AUTH: DLC_CTRL_AUTH, ID_SET_POINTS: DLC_SET_POINTS, ID_LIMITS: DLC_LIMITS, ID_DRILL_PLAN: DLC_DRILL_PLAN, ID_COMMAND: DLC_COMMAND, ID_MANUAL_CMD: DLC_MANUAL_CMD, ID_HEARTBEAT: DLC_HEARTBEAT, ID_IDENT_CONFIG: DLC_IDENT_CONFIG, ID_AUTO_DRILL_CMD: DLC_AUTO_DRILL_CMD, ID_AUTO_DRILL_WOB_ENV: DLC_AUTO_DRILL_WOB_ENV, ID_AUTO_DRILL_RPM_ENV: DLC_AUTO_DRILL_RPM_ENV, ID_DOWNHOLE_RESULT: DLC_DOWNHOLE_RESULT, ID_HMI_AUTH: DLC_HMI_AUTH, ID_SURFACE_AUTH: DLC_SURFACE_AUTH, ID_CTRL_STATUS: DLC_CTRL_STATUS, ID_CTRL_MEAS: DLC_CTRL_MEAS, ID_CTRL_MEAS2: DLC_CTRL_MEAS2, ID_CTRL_ACK: DLC_CTRL_ACK, ID_CTRL_DIAG: DLC_CTRL_DIAG, ID_IDENT_LOG: DLC_IDENT_LOG, ID_AUTO_DRILL_STATUS: DLC_AUTO_DRILL_STATUS, ID_AUTO_DRILL_MSE: DLC_AUTO_DRILL_MSE, ID_AUTO_DRILL_INFO: DLC_AUTO_DRILL_INFO, ID_SEC_STATUS: DLC_SEC_STATUS, ID_SEC_FRESH: DLC_SEC_FRESH, ID_CTRL_STATUS_AUTH: DLC_CTRL_STATUS_AUTH, ID_HIL_SYNC: DLC_HIL_SYNC, ID_HIL_SYNC_DONE: DLC_HIL_SYNC_DONE}
