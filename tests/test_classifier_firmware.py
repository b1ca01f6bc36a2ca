"""The exported classifiers in the transmitter firmware (committed model table files
firmware/shorthop_tx/tx_model_formation.bin and tx_model_dysfunction.bin, written by
`rigloop train --export firmware/shorthop_tx` from the default campaign):

- they were exported for the firmware's current feature layout (tx_layout);
- tx_app runs them on every window and puts the smoothed decisions into ShInfo;
- the integer tables decide exactly as the float forest on the held-out windows
  (when the training joblib is at hand) and on every threshold probe;
- a model for another layout, or a missing, truncated or corrupt file, is refused,
  and the sub says why (and keeps transmitting, status bit 4 set).
"""
from __future__ import annotations

import array

import numpy as np
import pytest

from rigloop.firmware_tools import paths
from rigloop.classifier.export import load_params, predict_int, table_file_bytes
from rigloop_hil.fwimport import module

TX = module("tx_app", "shorthop_tx")
LAYOUT = module("tx_layout", "shorthop_tx")
SH = module("sh_msgs", "shorthop_tx")
CP = module("canpack", "shorthop_tx")
TF = module("tx_features", "shorthop_tx")
DIR = paths.firmware_root() / "shorthop_tx"


@pytest.fixture(scope="module")
def models():
    f, d = DIR / "tx_model_formation.bin", DIR / "tx_model_dysfunction.bin"
    if not (f.exists() and d.exists()):
        pytest.fail("no exported models in firmware/shorthop_tx: run "
                    "`rigloop train --export firmware/shorthop_tx` (docs/classifier.md)")
    return load_params(f, LAYOUT.SCHEMA_HASH), load_params(d, LAYOUT.SCHEMA_HASH)


def test_models_fit_the_current_feature_layout(models):
    mf, md = models
    assert mf.SCHEMA_HASH == md.SCHEMA_HASH == LAYOUT.SCHEMA_HASH
    assert max(mf.FEATURES) < LAYOUT.N_FEATURES and max(md.FEATURES) < LAYOUT.N_FEATURES
    assert {"none", "stick_slip", "whirl", "bounce"} == set(md.CLASSES)
    assert "sandstone" in mf.CLASSES and "above_rock" not in mf.CLASSES


def _drive(tx, seconds, rng, wob=6000, rpm_counts=9800):
    """Feed the sub synthetic drilling samples; returns the ShInfo payloads it built."""
    infos = []
    S = module("tx_sensors", "shorthop_tx")
    dac = array.array("h", [0] * 4)
    for _ in range(int(seconds * 2000)):
        row = [int(x) for x in rng.normal(0, 200, 13)]
        row[S.ACC_Z] -= 512          # gravity (1 g = 512 counts at +-64 g)
        row[S.WOB] = int(wob + rng.normal(0, 300))
        row[S.TORQUE] = int(8000 + rng.normal(0, 400))
        row[S.GYRO_Z] = rpm_counts
        if tx.step(row):
            infos.append(bytes(tx.pl_info))
        tx.fill(dac, 4)
    return infos


def test_tx_runs_the_models_into_the_information_package(models):
    tx = TX.TxSub()
    assert tx.m_form is not None, tx.classifier_error
    infos = _drive(tx, 3.0, np.random.default_rng(1))
    assert len(infos) >= 5
    last = infos[-1]
    form = CP.getsig(last, SH.FORMATION)
    dys = CP.getsig(last, SH.DYS_CLASS)
    st = CP.getsig(last, SH.INFO_STATUS)
    mf, md = models
    assert form < len(mf.CLASSES) and dys < len(md.CLASSES)
    assert not st & TX.ST_NO_CLASSIFIER
    assert 0 < CP.getsig(last, SH.FORMATION_CONF) <= 255
    # the package carries the smoother's decision over the model's raw ones
    assert form == tx.s_form.cls and dys == tx.s_dys.cls


def test_the_committed_files_record_where_they_came_from(models):
    for m in models:
        assert m.FORMAT == 1 and len(m.GIT_COMMIT) == 40     # the commit that brought the export
        assert m.DATASET_HASH == ""                         # not recorded by the .py tables they came from


def test_a_model_for_another_layout_is_refused(monkeypatch, tmp_path):
    mf = load_params(DIR / "tx_model_formation.bin")     # a fresh copy: the fixture's stays as it is
    mf.SCHEMA_HASH = "0000000000000000"
    raw, _ = table_file_bytes(mf, mf.DATASET_HASH, mf.GIT_COMMIT)
    (tmp_path / "other.bin").write_bytes(raw)
    monkeypatch.setattr(TX, "MODEL_FILES", (str(tmp_path / "other.bin"), TX.MODEL_FILES[1]))
    tx = TX.TxSub()
    assert tx.m_form is None and "0000000000000000" in tx.classifier_error
    assert "retrain or export" in tx.classifier_error
    infos = _drive(tx, 0.6, np.random.default_rng(2))
    assert CP.getsig(infos[-1], SH.INFO_STATUS) & TX.ST_NO_CLASSIFIER
    assert CP.getsig(infos[-1], SH.FORMATION) == 255


@pytest.mark.parametrize("damage", ["missing", "truncated", "corrupt"])
def test_a_missing_or_damaged_file_disables_the_classifier_not_the_sub(damage, monkeypatch, tmp_path):
    raw = (DIR / "tx_model_dysfunction.bin").read_bytes()
    f = tmp_path / "tx_model_dysfunction.bin"
    if damage == "truncated":
        f.write_bytes(raw[:len(raw) // 2])
    elif damage == "corrupt":
        b = bytearray(raw)
        b[len(b) // 2] ^= 0x40
        f.write_bytes(bytes(b))
    monkeypatch.setattr(TX, "MODEL_FILES", (TX.MODEL_FILES[0], str(f)))
    tx = TX.TxSub()
    want = {"missing": "no such model table file", "truncated": "truncated", "corrupt": "CRC mismatch"}[damage]
    assert tx.m_form is None and tx.m_dys is None and want in tx.classifier_error, tx.classifier_error
    assert str(f) in tx.classifier_error
    infos = _drive(tx, 0.6, np.random.default_rng(4))
    assert infos and CP.getsig(infos[-1], SH.INFO_STATUS) & TX.ST_NO_CLASSIFIER
    assert CP.getsig(infos[-1], SH.DYS_CLASS) == 255


def test_no_classifier_when_the_front_end_layout_changes():
    tx = TX.TxSub({"slots": ("acc_x", "acc_y", "acc_z", "gyro_z")})
    assert tx.m_form is None and "layout" in tx.classifier_error
    tx = TX.TxSub({"classifier": False})
    assert tx.m_form is None and "off" in tx.classifier_error


def test_the_committed_tables_run_on_any_feature_vector(models):
    """Whatever the features, the tables give a class of CLASSES and a Q8 confidence."""
    rng = np.random.default_rng(3)
    X = rng.integers(-2 ** 29, 2 ** 29, size=(300, LAYOUT.N_FEATURES))
    for mod in models:
        c, conf = predict_int(mod, X, full=True)
        assert c.min() >= 0 and c.max() < len(mod.CLASSES) and conf.min() >= 0 and conf.max() <= 255


@pytest.mark.slow
def test_train_export_checks_parity_on_held_out_windows_and_every_threshold(tmp_path, capsys):
    """`rigloop train --export` runs the exported tables through the firmware runtime on
    the held-out windows and probes both sides of every node threshold."""
    import json
    from rigloop.classifier import dataset as D
    from rigloop.cli import main as cli
    D.generate(D.default_campaign(3, 1, seed=5, max_run_s=30.0), tmp_path / "ds", workers=2, progress=False)
    assert cli(["train", str(tmp_path / "ds"), "--cv", "2", "--trees", "8", "--depth", "6", "--export",
                str(tmp_path / "fw"), "--json", "-q"]) in (0, 1)
    rep = json.loads(capsys.readouterr().out)
    for task in ("formation", "dysfunction"):
        par = rep["export"][task]["parity"]
        assert par["test_windows"] > 0 and par["test_agreement"] == 1.0
        # windows where the float forest's classes tie are counted apart; a few at most
        assert par["test_ties"] <= 0.1 * par["test_windows"]
        assert par["threshold_probes"] == 2 * rep["export"][task]["n_nodes"] and par["probe_failures"] == 0
        assert load_params(tmp_path / "fw" / f"tx_model_{task}.bin").N_TREES == 8
    # a small forest on little data can have a 1/3-1/3-1/3 window, where scikit-learn
    # takes the first class and the Q15 sums another: such windows are counted apart
    # (test_ties) and never counted as disagreements.  Whether this dataset has one
    # depends on the HIL runs (the drill-off checks of issue 20 removed the one it had)
    par = rep["export"]["formation"]["parity"]
    assert 0 <= par["test_ties"] <= 0.1 * par["test_windows"] and par["test_agreement"] == 1.0


def test_the_table_files_ship_with_the_firmware(tmp_path):
    """build bundles them into /lib as they are (flash copies the manifest's files), the
    MicroPython runners and fw check carry them, the HIL config reads the classes from them."""
    from rigloop.firmware_tools import mp
    from rigloop.firmware_tools import build, fwcheck, fwconfig
    man = build.build("shorthop_tx", out=tmp_path / "b")
    files = {e["path"]: e for e in man["files"]}
    for task in ("formation", "dysfunction"):
        src = DIR / f"tx_model_{task}.bin"
        e = files[f"/lib/tx_model_{task}.bin"]
        assert e["bytes"] == src.stat().st_size and e["sha256"] == build.sha256(src)
        assert (tmp_path / "b" / "lib" / src.name).read_bytes() == src.read_bytes()
        assert f"/lib/tx_model_{task}.py" not in files and f"/lib/tx_model_{task}.mpy" not in files
        assert mp.firmware_files("shorthop_tx")[f"/lib/{src.name}"] == src
    c = fwcheck.compile_target("shorthop_tx")
    assert c["data_bytes"] == sum(c["data_files"].values()) == sum(
        (DIR / f"tx_model_{t}.bin").stat().st_size for t in ("formation", "dysfunction"))
    assert not c["compile_errors"] and all(p.endswith(".py") for p in c["modules"])
    assert fwconfig.formation_classes() == load_params(DIR / "tx_model_formation.bin").CLASSES
