"""rigloop dataset: the rock's cutting texture in the near-bit sensors, the
transmitter's texture features against a float reference, and campaigns that give
the same windows whichever runs them (one process, local workers, a Dask cluster)."""
from __future__ import annotations

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest

from rigloop.classifier import dataset as D
from rigloop.cli import main as cli
from rigloop_hil.fwimport import module
from rigloop_hil.rock import TEXTURES

TF = module("tx_features", "shorthop_tx")
FE = module("tx_pipeline", "shorthop_tx")


def _one_layer_run(material: str, seconds: float = 28.0, seed: int = 3) -> tuple[dict, list]:
    spec = D.RunSpec(run=0, seed=seed, split="train", column=material, layers=[(material, 0.2)], wob_n=200.0,
                     rpm=600.0, duration_s=seconds)
    tb = D.run_one(spec)
    return tb, tb["names"]


@pytest.mark.slow
def test_texture_force_has_the_layers_cv_and_the_firmware_sees_it():
    """The firmware's wob_cv orders the materials as their textures do, and comes near
    the texture's force CV (strain noise adds to it, the 300 Hz low-pass takes some)."""
    tb_r, names = _one_layer_run("rubber")
    tb_p, _ = _one_layer_run("porcelain")
    j = names.index("wob_cv")

    def settled(tb):        # the later half of the drilling windows: past the spud-in transient
        x = tb["features"][tb["drilling"], j]
        return np.median(x[len(x) // 2:]) / 4096
    r, p = settled(tb_r), settled(tb_p)
    assert p > 2.5 * r
    # rubber flows: the CV is its texture's plus the bridge noise, never less
    assert TEXTURES["rubber"].force_cv <= r <= 2.5 * TEXTURES["rubber"].force_cv


def test_texture_features_match_a_float_reference():
    """wob_cv, torque_cv (std/mean of the conditioned window), bit_mu (3 T/(W D)), the
    axial spectral centroid (and per revolution) and the texture ratios against numpy
    on the very window buffers the firmware used."""
    rng = np.random.default_rng(4)
    fe = FE.TxFrontEnd()
    S = module("tx_sensors", "shorthop_tx")
    n = 0
    checked = 0
    while checked < 4 and n < 20000:
        row = [int(x) for x in rng.normal(0, 300, 13)]
        row[S.WOB] = int(6000 + rng.normal(0, 400 + 50 * checked))
        row[S.TORQUE] = int(9000 + rng.normal(0, 900))
        row[S.GYRO_Z] = 9800
        row[S.ACC_Z] = int(800 * math.sin(2 * math.pi * 60 * n / 2000) + rng.normal(0, 300))
        n += 1
        if fe.step(row):
            c = fe.cond
            w = np.asarray(c.win[c.woff[S.WOB]:c.woff[S.WOB] + c.n], dtype=float)
            t = np.asarray(c.win[c.woff[S.TORQUE]:c.woff[S.TORQUE] + c.n], dtype=float)
            f = fe.feat
            assert f[TF.F_WOB_CV] / 4096 == pytest.approx(w.std() / w.mean(), rel=0.01, abs=2 / 4096)
            assert f[TF.F_TORQUE_CV] / 4096 == pytest.approx(t.std() / t.mean(), rel=0.01, abs=2 / 4096)
            mu = 3 * (f[TF.F_TORQUE_MEAN] / 100) / ((f[TF.F_WOB_MEAN] / 10) * (TF.DEFAULTS["bit_d_dmm"] / 1e4))
            assert f[TF.F_BIT_MU] / 4096 == pytest.approx(mu, rel=0.01)
            # acc_z spectral centroid: rectangular segments of fft_n, mean removed, bins 1..fft_n/2-1
            z = np.asarray(c.win[c.woff[S.ACC_Z]:c.woff[S.ACC_Z] + c.n], dtype=float)
            m = TF.DEFAULTS["fft_n"]
            pw = sum(np.abs(np.fft.fft(seg - seg.mean())) ** 2 for seg in z.reshape(-1, m))[1:m // 2]
            k = np.arange(1, m // 2)
            cent = float((pw * k).sum() / pw.sum()) * 1000 / m
            assert f[TF.F_AX_FMEAN] / 16 == pytest.approx(cent, rel=0.02)
            rot_hz = f[TF.F_RPM_MEAN] / 600
            assert f[TF.F_AX_FPERREV] / 16 == pytest.approx(f[TF.F_AX_FMEAN] / 16 / rot_hz, rel=0.01)
            # the texture ratios: torque CV over WOB CV, axial rms per unit WOB
            assert f[TF.F_CV_RATIO] / 4096 == pytest.approx((t.std() / t.mean()) / (w.std() / w.mean()), rel=0.02)
            assert f[TF.F_AX_PER_WOB] / 4096 == pytest.approx(f[TF.F_AX_RMS] / f[TF.F_WOB_MEAN], rel=0.01)
            assert f[TF.F_AX_RMS] > 0 and f[TF.F_CV_RATIO] > 0
            checked += 1
    assert checked == 4


def test_ratio_is_saturated_and_never_big():
    assert TF._ratio_q12(0, 5) == 0 and TF._ratio_q12(5, 0) == 0
    assert TF._ratio_q12(2 ** 29, 1) == 65535
    assert TF._ratio_q12(3 * 2 ** 20, 2 ** 20) == 3 * 4096


def _small(max_run_s=25.0):
    return D.default_campaign(2, 1, seed=7, max_run_s=max_run_s)


def _table(path):
    return pq.read_table(path / "windows.parquet")


def _same(a, b) -> bool:
    """Tables equal column by column (NaN equal to NaN: boundary_dt_s of runs without a change)."""
    if a.column_names != b.column_names or a.num_rows != b.num_rows:
        return False
    for k in a.column_names:
        x, y = np.asarray(a[k].to_pylist()), np.asarray(b[k].to_pylist())
        if not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            return False
    return True


@pytest.mark.slow
def test_a_campaign_gives_the_same_windows_in_one_process_and_on_local_workers(tmp_path):
    specs = _small()
    m1 = D.generate(specs, tmp_path / "a", workers=1, progress=False)
    m2 = D.generate(specs, tmp_path / "b", workers=2, progress=False)
    assert _same(_table(tmp_path / "a"), _table(tmp_path / "b"))
    assert m1["schema_hash"] == m2["schema_hash"] and m1["feature_names"] == m2["feature_names"]
    t = _table(tmp_path / "a").to_pydict()
    assert set(D.META_COLS) <= set(t) and all("f_" + n in t for n in m1["feature_names"])
    assert set(t["split"]) == {"train", "test"}
    assert {r["column"] for r in m1["runs"] if r["split"] == "test"} == {"thesis"}
    # boundary_dt_s: signed distance to the nearest change; the windows around it are close
    b = np.asarray(t["boundary_dt_s"], dtype=float)
    assert np.isfinite(b).any() and np.nanmin(np.abs(b)) < D.WINDOW_S
    assert set(t["dysfunction"]) <= {"none", "stick_slip", "whirl", "bounce"}


@pytest.mark.slow
def test_a_dask_cluster_gives_the_same_windows(tmp_path):
    from distributed import LocalCluster
    specs = _small(8.0)[:2]
    D.generate(specs, tmp_path / "local", workers=1, progress=False)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        meta = D.generate(specs, tmp_path / "dask", scheduler=cl.scheduler_address, progress=False)
    assert meta["generator"]["where"].startswith("dask tcp://")
    assert _same(_table(tmp_path / "local"), _table(tmp_path / "dask"))


@pytest.mark.slow
def test_an_unreachable_scheduler_is_a_clear_error(tmp_path, capsys):
    rc = cli(["dataset", "--out", str(tmp_path / "x"), "--train-runs", "1", "--test-runs", "1",
              "--scheduler", "tcp://127.0.0.1:1", "--no-progress"])
    assert rc == 2
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err
    assert not (tmp_path / "x" / "windows.parquet").exists()


def test_bad_campaign_arguments_exit_2(tmp_path, capsys):
    assert cli(["dataset", "--out", str(tmp_path / "x"), "--train-runs", "0", "--no-progress"]) == 2
    assert "at least one training" in capsys.readouterr().err
    assert cli(["dataset", "--out", str(tmp_path / "x"), "--workers", "0", "--no-progress"]) == 2


def test_schema_hash_follows_the_layout():
    names = list(FE.TxFrontEnd().names)
    h = D.schema_hash(names)
    assert h == D.schema_hash(list(names))
    assert h != D.schema_hash(names[:-1])
    assert h != D.schema_hash(names, {"slots": ("acc_x", "acc_y", "acc_z", "gyro_z")})
    assert len(h) == 16 and int(h, 16) >= 0


def test_campaign_is_deterministic_and_holds_out_columns_and_seeds():
    a = D.default_campaign(6, 3, seed=11)
    b = D.default_campaign(6, 3, seed=11)
    assert [json.dumps(x.__dict__, sort_keys=True) for x in a] == [json.dumps(x.__dict__, sort_keys=True) for x in b]
    train = [s for s in a if s.split == "train"]
    test = [s for s in a if s.split == "test"]
    assert not {s.seed for s in train} & {s.seed for s in test}
    assert not {json.dumps(s.layers) for s in train} & {json.dumps(s.layers) for s in test}
    assert all(math.isfinite(s.duration_s) and 5 <= s.duration_s <= 120 for s in a)


def test_the_firmware_layout_file_is_current():
    """tx_layout.py (what the firmware checks a model's SCHEMA_HASH against) matches the
    front end's features: `rigloop gen layout --check`."""
    assert cli(["gen", "layout", "--check"]) == 0
    from rigloop.firmware_tools import paths
    assert (paths.firmware_root() / "shorthop_tx" / "tx_layout.py").read_text() == D.render_layout()


def test_a_scenario_layer_can_set_its_texture():
    from rigloop_hil import scenario as S
    sc = S.parse({"rock": [{"name": "sandstone", "thickness_m": 0.05, "force_cv": 0.2},
                           {"name": "granite", "thickness_m": 0.05}]})
    t0, t1 = (lay.cutting_texture() for lay in sc.rock.layers)
    assert t0.force_cv == 0.2 and t0.chip_mm == TEXTURES["sandstone"].chip_mm     # the rest: the material's
    assert t1 == TEXTURES["granite"]
    with pytest.raises(S.ScenarioError, match=r"#1: texture chip_mm"):
        S.parse({"rock": [{"name": "sandstone", "thickness_m": 0.05, "chip_mm": 0.0}]})
