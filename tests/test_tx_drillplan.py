"""End to end: a drill plan (rigloop_hil.drillplan) drives the transmitter sub's 13
channels; the information packages it sends carry inclination and toolface that match
the plan's truth, and they decode through shorthop.dbc like every other package."""
from __future__ import annotations

import array

import cantools
import numpy as np
import pytest

from rigloop.firmware_tools import paths
from rigloop_hil import drillplan as D

A = paths.firmware_module("tx_app", "shorthop_tx")
P = paths.firmware_module("sh_packet", "shorthop_tx")
S = paths.firmware_module("tx_sensors", "shorthop_tx")
DB = cantools.database.load_file(str(paths.firmware_root() / "lib" / "shorthop.dbc"))


def counts(x: np.ndarray, full_scale) -> np.ndarray:
    """Engineering values (n, 13) -> int16 ADC counts with the sub's full scales."""
    return np.clip(np.round(x / np.asarray(full_scale) * 32768.0), -32768, 32767).astype(np.int16)


@pytest.fixture(scope="module")
def run():
    plan = D.DrillPlan(azimuth_deg=45.0, inclination_deg=30.0, toolface_deg=0.0, stand_m=0.0) \
        .rotate(length_m=0.1, rpm=60.0)
    rec = plan.simulate(duration_s=12.0, fs_hz=float(S.FS_HZ), sensors="default", seed=4)
    raw = counts(rec.channels13(), S.FULL_SCALE_FIELD)
    tx = A.TxSub({"sub": "field", "wob_on_bottom_dn": 20000})
    buf = array.array("h", [0] * 13)
    dac = array.array("h", [0] * 4)
    pkgs = []
    for k in range(len(raw)):
        buf[:] = array.array("h", raw[k].tobytes())
        sent = tx.sent
        tx.step(buf)
        tx.fill(dac, 4)
        if tx.sent != sent:
            blk = bytes(tx.block)
            assert P.check(blk) == P.OK
            if blk[0] == P.TYPE_INFO:
                sig = DB.get_message_by_frame_id(blk[0]).decode(blk[4:4 + blk[1]], decode_choices=False)
                pkgs.append((k, sig))
    return rec, pkgs


def test_packages_carry_inclination_and_toolface_of_the_plan(run):
    rec, pkgs = run
    assert len(pkgs) >= 15
    inc_err, tf_err = [], []
    for k, sig in pkgs[4:]:                        # after the filter has settled
        assert sig["Inclination"] != 655.35 and sig["Toolface"] != 655.35
        assert sig["InfoStatus"] & 0x20 == 0       # orientation valid
        inc_err.append(sig["Inclination"] - rec.inclination_deg[k])
        tf_err.append((sig["Toolface"] - rec.toolface_deg[k] + 180.0) % 360.0 - 180.0)
    inc_err, tf_err = np.array(inc_err), np.array(tf_err)
    # the 0.01 deg package resolution, the 8-sample update and sensor noise: well under a degree
    assert np.sqrt(np.mean(inc_err ** 2)) < 0.5, inc_err
    # the toolface turns 360 deg/s at 60 rpm: the package holds the last update's angle
    assert np.sqrt(np.mean(tf_err ** 2)) < 5.0, tf_err


def test_first_package_says_no_orientation_until_initialised(run):
    _, pkgs = run
    first = pkgs[0][1]
    assert first["InfoStatus"] & 0x80                # first after boot
