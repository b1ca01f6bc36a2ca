"""The reader registry (rigloop.io.tables): every suffix, sniffing, and the errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rigloop.io import tables as T


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_every_registered_suffix_has_a_reader_of_a_known_format():
    assert set(T.READERS.values()) <= set(T.FORMATS.values())
    for suffix in (".csv", ".parquet", ".npy", ".wav", ".log", ".asc", ".blf", ".trc"):
        assert suffix in T.READERS, suffix
    assert T.detect_format(Path("x.pq")) == "parquet" and T.detect_format(Path("x.BLF")) == "can"
    with pytest.raises(T.TableError, match="unknown table format 'xls'"):
        T.detect_format(Path("x.csv"), "xls")


def test_csv_columns_lines_and_null_tokens(tmp_path):
    p = write(tmp_path / "a.csv", "t,u,y\n0,1,2\n1,2,nan\n\n2,3,\n3,4,None\n")
    tab = T.read_table(p, ["t", "y"])
    assert tab.format == "csv" and tab.available == ["t", "u", "y"] and list(tab.columns) == ["t", "y"]
    assert np.array_equal(tab.columns["t"], [0, 1, 2, 3])
    assert np.isnan(tab.columns["y"][1:]).all() and tab.columns["y"][0] == 2.0
    assert tab.row_word == "line" and tab.row_labels().tolist() == [2, 3, 5, 6]     # the blank line 4 skipped


def test_csv_fast_and_exact_paths_agree(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(200, 3))
    body = "\n".join(",".join(f"{v:.17g}" for v in row) for row in x)
    fast = T.read_table(write(tmp_path / "f.csv", "a,b,c\n" + body + "\n"), ["a", "c"])
    # spaces around the numbers: pyarrow refuses them, the exact parser reads them
    spaced = T.read_table(write(tmp_path / "s.csv", "a, b, c\n" + body.replace(",", ", ") + "\n"), ["a", "c"])
    for tab in (fast, spaced):
        assert np.array_equal(tab.columns["a"], x[:, 0]) and np.array_equal(tab.columns["c"], x[:, 2])
        assert tab.row_labels().tolist() == list(range(2, 202))


def test_csv_delimiter_from_the_header(tmp_path):
    tab = T.read_table(write(tmp_path / "s.csv", "t;u\n0;1,5\n1;2\n".replace("1,5", "1.5")), ["u"])
    assert tab.columns["u"].tolist() == [1.5, 2.0]
    tab = T.read_table(write(tmp_path / "t.tsv", "t\tu\n0\t7\n"))
    assert tab.columns["u"].tolist() == [7.0]


def test_csv_all_columns_leaves_text_columns_out_and_names_them(tmp_path):
    tab = T.read_table(write(tmp_path / "l.csv", "run,label,x\n1,rock,0.5\n2,sand,1.5\n"))
    assert list(tab.columns) == ["run", "x"] and tab.non_numeric == ["label"]


def test_csv_errors_name_the_file_line_and_column(tmp_path):
    p = write(tmp_path / "e.csv", "t,u\n0,1\n1,abc\n")
    with pytest.raises(T.TableError, match=r"e\.csv: line 3, column 'u': 'abc' is not a number") as e:
        T.read_table(p, ["u"])
    assert e.value.column == "u" and e.value.path == p
    with pytest.raises(T.TableError, match="line 3 has 1 fields, the header has 2"):
        T.read_table(write(tmp_path / "r.csv", "t,u\n0,1\n1\n"), ["u"])
    with pytest.raises(T.TableError, match="header row but no data rows"):
        T.read_table(write(tmp_path / "h.csv", "t,u\n"), ["u"])
    with pytest.raises(T.TableError, match="empty file"):
        T.read_table(write(tmp_path / "z.csv", "\n\n"), ["u"])


def test_a_missing_column_lists_the_available_ones(tmp_path):
    p = write(tmp_path / "m.csv", "time,u,y\n0,1,2\n")
    with pytest.raises(T.TableError) as e:
        T.read_table(p, ["u", "vel"])
    msg = str(e.value)
    assert msg.startswith(str(p)) and "no column 'vel'" in msg and "columns are time, u, y" in msg
    assert e.value.column == "vel"
    tab = T.read_table(p, ["u"])
    with pytest.raises(T.TableError, match="no column 'y'; columns are time, u, y"):
        tab.column("y")


def test_parquet_numbers_timestamps_and_errors(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq
    p = tmp_path / "a.parquet"
    pq.write_table(pa.table({"t": pa.array([0, 1500], type=pa.timestamp("ms")), "x": [1, None],
                             "name": ["a", "b"]}), p)
    tab = T.read_table(p, ["t", "x"])
    assert tab.format == "parquet" and tab.columns["t"].tolist() == [0.0, 1.5]
    assert tab.columns["x"][0] == 1.0 and np.isnan(tab.columns["x"][1])
    assert list(T.read_table(p).columns) == ["t", "x"] and T.read_table(p).non_numeric == ["name"]
    with pytest.raises(T.TableError, match="column 'name' has type string, not numbers"):
        T.read_table(p, ["name"])
    with pytest.raises(T.TableError, match="no column 'nope'; columns are t, x, name"):
        T.read_table(p, ["nope"])


def test_npy_by_index_and_by_field_name(tmp_path):
    a = np.arange(12.0).reshape(4, 3)
    np.save(tmp_path / "a.npy", a)
    tab = T.read_table(tmp_path / "a.npy", ["0", "-1"])
    assert tab.format == "npy" and tab.columns["0"].tolist() == [0, 3, 6, 9] and tab.columns["-1"].tolist() == [2, 5, 8, 11]
    with pytest.raises(T.TableError, match="given by index, got 'x'"):
        T.read_table(tmp_path / "a.npy", ["x"])
    with pytest.raises(T.TableError, match="column index 3 out of range"):
        T.read_table(tmp_path / "a.npy", ["3"])
    s = np.zeros(3, dtype=[("t", "f8"), ("rpm", "i2")])
    s["rpm"] = [1, 2, 3]
    np.save(tmp_path / "s.npy", s)
    assert T.read_table(tmp_path / "s.npy", ["rpm"]).columns["rpm"].dtype == np.float64
    with pytest.raises(T.TableError, match="no column 'wob'; columns are t, rpm"):
        T.read_table(tmp_path / "s.npy", ["wob"])
    np.save(tmp_path / "c.npy", np.zeros((2, 2, 2)))
    with pytest.raises(T.TableError, match="got shape"):
        T.read_table(tmp_path / "c.npy")


def test_wav_channels_in_int16_counts_and_the_header_rate(tmp_path):
    from scipy.io import wavfile
    wavfile.write(str(tmp_path / "f.wav"), 16000, np.array([[0.5, -1.0], [0.25, 0.0]], dtype=np.float32))
    tab = T.read_table(tmp_path / "f.wav")
    assert tab.format == "wav" and tab.sample_rate_hz == 16000.0
    assert tab.columns["0"].tolist() == pytest.approx([0.5 * 32767, 0.25 * 32767])
    assert tab.columns["1"].tolist() == pytest.approx([-32767.0, 0.0])
    wavfile.write(str(tmp_path / "u.wav"), 8000, np.array([128, 255, 0], dtype=np.uint8))
    assert T.read_table(tmp_path / "u.wav").columns["0"].tolist() == [0.0, 127 * 256.0, -128 * 256.0]


def _candump(path: Path, n: int = 50) -> None:
    import can
    import cantools
    from rigloop.firmware_tools import paths
    db = cantools.database.load_file(str(paths.dbc_path()))
    cmd, meas = db.get_message_by_name("DrawworksCmd"), db.get_message_by_name("CtrlMeas")
    with can.io.CanutilsLogWriter(str(path), channel="rig") as wr:
        for i in range(n):
            t = 10.0 + 0.01 * i
            wr.on_message_received(can.Message(timestamp=t, arbitration_id=cmd.frame_id, is_extended_id=False,
                                               data=cmd.encode({"VelocityCmd": 1e-3 * (i % 2), "DrawworksEnable": 1,
                                                                "Brake": 0})))
            wr.on_message_received(can.Message(timestamp=t + 0.005, arbitration_id=meas.frame_id,
                                               is_extended_id=False,
                                               data=meas.encode({"Wob": 10.0 * i, "BitRpm": 0.0, "BitDepth": 0.0})))


def test_can_log_signals_through_the_dbc_on_a_uniform_grid(tmp_path):
    _candump(tmp_path / "bus.log")
    tab = T.read_table(tmp_path / "bus.log", ["DrawworksCmd.VelocityCmd", "CtrlMeas.Wob"])
    assert tab.format == "can" and tab.ts == pytest.approx(0.01) and tab.sample_rate_hz == pytest.approx(100.0)
    assert tab.resampling["t0_s"] == pytest.approx(10.005)     # the later first frame; ends at the earlier last
    wob = tab.columns["CtrlMeas.Wob"]
    assert len(wob) == 49 and wob[:3].tolist() == pytest.approx([0.0, 10.0, 20.0], abs=0.5)
    assert tab.columns["DrawworksCmd.VelocityCmd"][:2].tolist() == pytest.approx([0.0, 1e-3], abs=1e-5)
    assert tab.units["CtrlMeas.Wob"] is not None
    every = T.read_table(tmp_path / "bus.log")
    assert {"DrawworksCmd.VelocityCmd", "CtrlMeas.Wob", "CtrlMeas.BitRpm"} <= set(every.columns)
    with pytest.raises(T.TableError, match="no signal 'CtrlMeas.Nope'.*available in this log: .*CtrlMeas.Wob"):
        T.read_table(tmp_path / "bus.log", ["CtrlMeas.Nope"])


@pytest.mark.filterwarnings("ignore:cantools.database.diagnostics.Database is deprecated:DeprecationWarning")
def test_a_diagnostics_database_instead_of_a_dbc_is_named(tmp_path, monkeypatch):
    # cantools reads a .cdd file as a diagnostics database, which has no CAN messages
    import cantools
    _candump(tmp_path / "bus.log")
    monkeypatch.setattr(cantools.database, "load_file", lambda *a, **k: cantools.database.diagnostics.Database())
    with pytest.raises(T.TableError, match=r"x\.cdd: a diagnostics \(CDD\) database, not a CAN one; pass a DBC"):
        T.read_table(tmp_path / "bus.log", ["CtrlMeas.Wob"], dbc=tmp_path / "x.cdd")


def test_unknown_suffix_is_sniffed_or_refused(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq
    pq.write_table(pa.table({"x": [1.0, 2.0]}), tmp_path / "data.bin")
    assert T.read_table(tmp_path / "data.bin").format == "parquet"
    np.save(tmp_path / "a.npy", np.ones(3))
    (tmp_path / "a.npy").rename(tmp_path / "a.raw")
    assert T.read_table(tmp_path / "a.raw").columns["0"].tolist() == [1.0, 1.0, 1.0]
    assert T.read_table(write(tmp_path / "log.dat", "x\n1\n")).format == "csv"
    (tmp_path / "noise.xyz").write_bytes(bytes(range(256)) * 4)
    with pytest.raises(T.TableError, match=r"noise\.xyz: unknown file type \(suffix '\.xyz', binary content\)"):
        T.read_table(tmp_path / "noise.xyz")


@pytest.mark.parametrize("name,content,words", [
    ("bin.csv", bytes(range(256)) * 8, "not a text CSV file"),
    ("bad.parquet", b"PAR1 not really", "not a readable Parquet file"),
    ("bad.npy", b"\x93NUMPY garbage", "cannot read"),
    ("bad.wav", b"RIFF1234WAVEjunk", "not a readable WAV file"),
    ("bad.log", b"hello world\nnot a candump\n", "not a readable CAN log"),
    ("bad.blf", bytes(range(256)) * 8, "not a readable CAN log"),
])
def test_garbage_files_give_one_clear_error(tmp_path, name, content, words):
    p = tmp_path / name
    p.write_bytes(content)
    with pytest.raises(T.TableError) as e:
        T.read_table(p, ["a"])
    assert str(e.value).startswith(str(p)) and words in str(e.value)


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(T.TableError, match=r"none\.csv: no such file"):
        T.read_table(tmp_path / "none.csv", ["a"])


def test_read_arrow_keeps_text_columns(tmp_path):
    tab = T.read_arrow(write(tmp_path / "d.csv", "run,label\n1,rock\n"))
    assert tab.column("label").to_pylist() == ["rock"]
    with pytest.raises(T.TableError, match="cannot read"):
        T.read_arrow(write(tmp_path / "bad.csv", "a,b\n1\n"))
