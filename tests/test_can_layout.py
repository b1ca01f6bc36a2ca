"""The DBC is the single source of truth: the generated firmware layout is up to date,
and firmware packing/unpacking gives the same bytes/values as cantools."""
import json
import random
from pathlib import Path

import cantools

import rig_msgs as M
import rc_autodrill as A
import rc_codes as C
from canpack import getsig, setsig
from rigloop.firmware_tools import codegen as gen_msgs
from rigloop.firmware_tools import paths

DB = cantools.database.load_file(str(paths.dbc_path()))
GOLDEN = Path(__file__).parent / "vectors" / "can_frames.json"


def _spec(sig):
    return getattr(M, gen_msgs._snake(sig.name))


def test_generated_layout_matches_dbc():
    assert gen_msgs.target_file().read_text() == gen_msgs.render(paths.dbc_path()), \
        "run `rigloop gen msgs`"


def test_firmware_codes_match_dbc_value_tables():
    st = DB.get_message_by_name("CtrlStatus").get_signal_by_name("State").choices
    assert {str(v): k for k, v in st.items()} == {"IDLE": C.IDLE, "ARMED": C.ARMED, "DRILLING": C.DRILLING,
                                                 "HOLD": C.HOLD, "FAULT": C.FAULT, "ESTOP": C.ESTOP}
    cmds = DB.get_message_by_name("Command").get_signal_by_name("Cmd").choices
    for k, v in cmds.items():
        assert getattr(C, "CMD_" + str(v)) == k
    acks = DB.get_message_by_name("CtrlAck").get_signal_by_name("AckResult").choices
    for k, v in acks.items():
        assert getattr(C, "ACK_" + str(v)) == k
    seq = DB.get_message_by_name("CtrlStatus").get_signal_by_name("SeqStep").choices
    for k, v in seq.items():
        assert getattr(C, "SEQ_" + str(v)) == k


def test_pack_unpack_agree_with_cantools_random():
    rnd = random.Random(5)
    for msg in DB.messages:
        for _ in range(200):
            raw = {}
            for s in msg.signals:
                lo = -(1 << (s.length - 1)) if s.is_signed else 0
                hi = (1 << (s.length - 1)) - 1 if s.is_signed else (1 << s.length) - 1
                raw[s.name] = rnd.choice([lo, hi, 0, rnd.randint(lo, hi)])
            ref = msg.encode(raw, scaling=False, strict=False)
            buf = bytearray(msg.length)
            for s in msg.signals:
                setsig(buf, _spec(s), raw[s.name])
            assert bytes(buf) == ref, msg.name
            for s in msg.signals:
                assert getsig(bytearray(ref), _spec(s)) == raw[s.name], (msg.name, s.name)


def test_setsig_saturates_instead_of_wrapping():
    buf = bytearray(8)
    setsig(buf, M.VELOCITY_CMD, 1 << 26)
    assert getsig(buf, M.VELOCITY_CMD) == (1 << 23) - 1
    setsig(buf, M.VELOCITY_CMD, -(1 << 26))
    assert getsig(buf, M.VELOCITY_CMD) == -(1 << 23)


def test_golden_can_frames():
    """Fixed byte vectors shared by firmware and host (decoded physically by cantools)."""
    vecs = json.loads(GOLDEN.read_text())
    assert len(vecs) >= 5
    for v in vecs:
        msg = DB.get_message_by_name(v["message"])
        data = bytes.fromhex(v["data"])
        dec = msg.decode(data, decode_choices=False)
        for k, val in v["physical"].items():
            assert abs(dec[k] - val) < 1e-9, (v["message"], k)
        buf = bytearray(msg.length)
        for s in msg.signals:
            setsig(buf, _spec(s), v["raw"][s.name])
        assert bytes(buf) == data


def test_auto_driller_codes_match_dbc_value_tables():
    """rc_autodrill's modes, phases, reasons and downhole states, and the host's mode
    names (fwconfig / the HIL console), are the values rig.dbc gives them."""
    from rigloop.firmware_tools.fwconfig import AUTODRILL_MODES
    st = DB.get_message_by_name("AutoDrillStatus")
    for sig, prefix in (("AdMode", "MODE_"), ("AdPhase", "PH_"), ("AdReason", "R_"), ("AdDownhole", "DH_")):
        choices = {k: str(v) for k, v in st.get_signal_by_name(sig).choices.items()}
        assert len(choices) >= 3
        names = {"SETTLE": "SETTLE", "SEARCH_WOB": "WOB", "SEARCH_RPM": "RPM", "MSE_CHANGE": "MSE",
                 "DYSFUNCTION": "DYS", "DOWNHOLE_STALE": "STALE", "FRESH": "FRESH", "STALE": "STALE",
                 "NOT_USED": "NOT_USED"}
        for k, v in choices.items():
            assert getattr(A, prefix + names.get(v, v)) == k, (sig, v)
    cmd = DB.get_message_by_name("AutoDrillCmd").get_signal_by_name("AdModeCmd").choices
    assert {str(v).lower(): k for k, v in cmd.items()} == AUTODRILL_MODES
