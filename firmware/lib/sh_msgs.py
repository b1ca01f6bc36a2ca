"""GENERATED from shorthop.dbc by `rigloop gen msgs` - do not edit.

Message ids (ID_*), lengths (DLC_*), signal specs for canpack.getsig/setsig
(0x8000 | start | length << 9 | signed << 14) and the DBC value tables.
"""
try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

# ShInfo (SH_TX -> SH_RX)
ID_SH_INFO = const(0x001)
DLC_SH_INFO = const(32)
INFO_TIME = const(45056)  # bits 0+24, unsigned, scale 0.1 s
INFO_STATUS = const(40984)  # bits 24+16, unsigned, scale 1
SEV_STICK_SLIP = const(33832)  # bits 40+2, unsigned, scale 1
SEV_STICK_SLIP_NONE = const(0)
SEV_STICK_SLIP_MILD = const(1)
SEV_STICK_SLIP_SEVERE = const(2)
SEV_STICK_SLIP_UNKNOWN = const(3)
SEV_WHIRL = const(33834)  # bits 42+2, unsigned, scale 1
SEV_WHIRL_NONE = const(0)
SEV_WHIRL_MILD = const(1)
SEV_WHIRL_SEVERE = const(2)
SEV_WHIRL_UNKNOWN = const(3)
SEV_BOUNCE = const(33836)  # bits 44+2, unsigned, scale 1
SEV_BOUNCE_NONE = const(0)
SEV_BOUNCE_MILD = const(1)
SEV_BOUNCE_SEVERE = const(2)
SEV_BOUNCE_UNKNOWN = const(3)
SEV_SHOCK = const(33838)  # bits 46+2, unsigned, scale 1
SEV_SHOCK_NONE = const(0)
SEV_SHOCK_MILD = const(1)
SEV_SHOCK_SEVERE = const(2)
SEV_SHOCK_UNKNOWN = const(3)
STICK_SLIP_INDEX = const(41008)  # bits 48+16, unsigned, scale 0.00390625
DH_WOB = const(61504)  # bits 64+24, signed, scale 0.1 N
DH_TORQUE = const(61528)  # bits 88+24, signed, scale 0.01 N.m
BIT_RPM = const(57456)  # bits 112+16, signed, scale 0.1 rpm
LAT_ACC_RMS = const(41088)  # bits 128+16, unsigned, scale 0.01 m/s2
AX_ACC_RMS = const(41104)  # bits 144+16, unsigned, scale 0.01 m/s2
WHIRL_FRACTION = const(37024)  # bits 160+8, unsigned, scale 0.00390625
WOB_MIN_RATIO = const(37032)  # bits 168+8, unsigned, scale 0.00390625
FORMATION = const(37040)  # bits 176+8, unsigned, scale 1
FORMATION_CONF = const(37048)  # bits 184+8, unsigned, scale 0.00390625
DYS_CLASS = const(37056)  # bits 192+8, unsigned, scale 1
DYS_CONF = const(37064)  # bits 200+8, unsigned, scale 0.00390625
INCLINATION = const(41168)  # bits 208+16, unsigned, scale 0.01 deg
TOOLFACE = const(41184)  # bits 224+16, unsigned, scale 0.01 deg
ORIENT_STATUS = const(57584)  # bits 240+16, signed, scale 1

# ShTxStatus (SH_TX -> SH_RX)
ID_SH_TX_STATUS = const(0x002)
DLC_SH_TX_STATUS = const(32)
STATUS_TIME = const(45056)  # bits 0+24, unsigned, scale 0.1 s
BOOT_COUNT = const(40984)  # bits 24+16, unsigned, scale 1
CONFIG_CRC = const(41000)  # bits 40+16, unsigned, scale 1
PACKAGES_SENT = const(45112)  # bits 56+24, unsigned, scale 1
PACKAGES_DROPPED = const(41040)  # bits 80+16, unsigned, scale 1
SATURATED_MASK = const(41056)  # bits 96+16, unsigned, scale 1
STEP_OVERRUNS = const(41072)  # bits 112+16, unsigned, scale 1
WINDOW_MS = const(41088)  # bits 128+16, unsigned, scale 1 ms

# id -> expected data length, for rejecting frames of the wrong size
DLC = {ID_SH_INFO: DLC_SH_INFO, ID_SH_TX_STATUS: DLC_SH_TX_STATUS}
