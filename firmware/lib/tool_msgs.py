"""GENERATED from toolbus.dbc by `rigloop gen msgs` - do not edit.

Message ids (ID_*), lengths (DLC_*), signal specs for canpack.getsig/setsig
(start | length << 6 | signed << 11) and the DBC value tables.
"""
try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

# DhSeverity (SH_RX -> MWD)
ID_DH_SEVERITY = const(0x210)
DLC_DH_SEVERITY = const(8)
DH_SEV_STICK_SLIP = const(128)  # bits 0+2, unsigned, scale 1
DH_SEV_STICK_SLIP_NONE = const(0)
DH_SEV_STICK_SLIP_MILD = const(1)
DH_SEV_STICK_SLIP_SEVERE = const(2)
DH_SEV_STICK_SLIP_UNKNOWN = const(3)
DH_SEV_WHIRL = const(130)  # bits 2+2, unsigned, scale 1
DH_SEV_WHIRL_NONE = const(0)
DH_SEV_WHIRL_MILD = const(1)
DH_SEV_WHIRL_SEVERE = const(2)
DH_SEV_WHIRL_UNKNOWN = const(3)
DH_SEV_BOUNCE = const(132)  # bits 4+2, unsigned, scale 1
DH_SEV_BOUNCE_NONE = const(0)
DH_SEV_BOUNCE_MILD = const(1)
DH_SEV_BOUNCE_SEVERE = const(2)
DH_SEV_BOUNCE_UNKNOWN = const(3)
DH_SEV_SHOCK = const(134)  # bits 6+2, unsigned, scale 1
DH_SEV_SHOCK_NONE = const(0)
DH_SEV_SHOCK_MILD = const(1)
DH_SEV_SHOCK_SEVERE = const(2)
DH_SEV_SHOCK_UNKNOWN = const(3)
DH_SSI = const(1032)  # bits 8+16, unsigned, scale 0.00390625
DH_SH_SEQ = const(1048)  # bits 24+16, unsigned, scale 1
DH_CHANGED_MASK = const(296)  # bits 40+4, unsigned, scale 1
DH_LINK_UP = const(108)  # bits 44+1, unsigned, scale 1
DH_SEV_SEQ = const(560)  # bits 48+8, unsigned, scale 1

# DhDrilling (SH_RX -> MWD)
ID_DH_DRILLING = const(0x211)
DLC_DH_DRILLING = const(8)
DH_WOB_N = const(3584)  # bits 0+24, signed, scale 0.1 N
DH_TORQUE_NM = const(3608)  # bits 24+24, signed, scale 0.01 N.m
DH_BIT_RPM = const(3120)  # bits 48+16, signed, scale 0.1 rpm

# DhClass (SH_RX -> MWD)
ID_DH_CLASS = const(0x212)
DLC_DH_CLASS = const(8)
DH_FORMATION = const(512)  # bits 0+8, unsigned, scale 1
DH_FORMATION_CONF = const(520)  # bits 8+8, unsigned, scale 0.00390625
DH_DYS_CLASS = const(528)  # bits 16+8, unsigned, scale 1
DH_DYS_CONF = const(536)  # bits 24+8, unsigned, scale 0.00390625
DH_INCLINATION = const(1056)  # bits 32+16, unsigned, scale 0.01 deg
DH_TOOLFACE = const(1072)  # bits 48+16, unsigned, scale 0.01 deg

# ShLinkStats (SH_RX -> MWD)
ID_SH_LINK_STATS = const(0x213)
DLC_SH_LINK_STATS = const(8)
SH_FRAMES_OK = const(1024)  # bits 0+16, unsigned, scale 1
SH_CRC_FAIL = const(784)  # bits 16+12, unsigned, scale 1
SH_SEQ_LOST = const(796)  # bits 28+12, unsigned, scale 1
SH_FEC_CORR = const(1064)  # bits 40+16, unsigned, scale 1
SH_SNR_DB = const(2616)  # bits 56+8, signed, scale 0.5 dB

# UplinkWord (SH_RX -> MWD)
ID_UPLINK_WORD = const(0x220)
DLC_UPLINK_WORD = const(8)
UL_TYPE = const(192)  # bits 0+3, unsigned, scale 1
UL_PAYLOAD = const(515)  # bits 3+8, unsigned, scale 1
UL_PREEMPT = const(75)  # bits 11+1, unsigned, scale 1
UL_PRIORITY = const(268)  # bits 12+4, unsigned, scale 1
UL_WORD_SEQ = const(528)  # bits 16+8, unsigned, scale 1

# MwdStatus (MWD -> SH_RX)
ID_MWD_STATUS = const(0x221)
DLC_MWD_STATUS = const(8)
MWD_READY = const(64)  # bits 0+1, unsigned, scale 1
MWD_BIT_RATE = const(520)  # bits 8+8, unsigned, scale 0.1 bit/s
MWD_WORDS_SENT = const(1040)  # bits 16+16, unsigned, scale 1
MWD_LAST_SEQ = const(544)  # bits 32+8, unsigned, scale 1
MWD_ABORTED = const(1064)  # bits 40+16, unsigned, scale 1

# id -> expected data length, for rejecting frames of the wrong size
DLC = {ID_DH_SEVERITY: DLC_DH_SEVERITY, ID_DH_DRILLING: DLC_DH_DRILLING, ID_DH_CLASS: DLC_DH_CLASS, ID_SH_LINK_STATS: DLC_SH_LINK_STATS, ID_UPLINK_WORD: DLC_UPLINK_WORD, ID_MWD_STATUS: DLC_MWD_STATUS}
