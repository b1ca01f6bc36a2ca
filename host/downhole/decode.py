"""``rigloop decode``: decode any layer of the downhole link from a capture, or live.

Layers (``--layer``; ``auto`` picks by file extension):

| layer | input | decoded with |
|---|---|---|
| ``samples`` | short-hop sample capture: WAV, NPY, or CSV (one column, or ``--column``) | the receiver firmware's demodulator and Viterbi decoder, then ``sh_packet`` and shorthop.dbc |
| ``bytes`` | serial byte capture of short-hop blocks (any other extension, e.g. ``.bin``) | ``sh_packet`` (sync, CRC, type, length) and shorthop.dbc |
| ``can`` | tool-bus CAN log in any python-can format (``.asc .blf .log .csv .trc .mf4 .db``) | cantools with toolbus.dbc |
| ``uplink`` | MWD uplink bit stream: text of 0/1 with ``.`` for no signal (``.bits``), or packed bytes MSB first (``--layer uplink --packed``) | the firmware's ``uplink.Decoder`` |

Live: ``--follow`` with ``--port URL`` (pyserial, bytes layer) or ``--interface I
--channel C`` (python-can, can layer) runs until Ctrl-C or ``--duration``.

Output: one record per decoded frame, as JSON Lines (default) or CSV (``--format
csv``), on stdout or in ``--out``. ``--json`` then prints the statistics summary
(``{"stats": {...}}``) as the last line on stdout. Without it, the summary goes to
stderr.

A frame that fails its check (CRC, sync, length, type) is never emitted. It is
counted, and the decoder resynchronises on the next sync. Exit codes: 0 on success,
even if nothing valid was found (the statistics say so); 2 for a missing or
unreadable file, bad options, or an unknown format.
"""
from __future__ import annotations

import csv
import functools
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from rigloop.firmware_tools import paths
from rigloop.io import tables

CAN_EXT = {".asc", ".blf", ".log", ".trc", ".mf4", ".db"}
SAMPLE_EXT = {".wav", ".npy"}
FS_MODEM = 8000
SEQ_NAMES = ("first", "next", "gap", "duplicate", "old")


class InputError(Exception):
    """Bad input: message says what to do; exit 2."""


def _fw(name: str, target: str = "shorthop_rx"):
    return paths.firmware_module(name, target)


def _sh_db():
    """shorthop.dbc, loaded once by the host codec."""
    from rigloop.codecs import sh_packet
    return sh_packet.database()


@functools.lru_cache(maxsize=None)
def _tool_db():
    import cantools
    return cantools.database.load_file(str(paths.firmware_root() / "lib" / "toolbus.dbc"))


def _clean(d: dict) -> dict:
    """cantools NamedSignalValue -> str, floats rounded for output."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if hasattr(v, "name") and hasattr(v, "value"):
            out[k] = str(v.name)
        elif isinstance(v, float):
            out[k] = round(v, 6)
        else:
            out[k] = v
    return out


# ---------------------------------------------------------------- short-hop blocks
class BlockLayer:
    """Checks 40-byte short-hop blocks and tracks their sequence numbers; shared by the
    bytes and samples layers.  Blocks are parsed by the host codec's fast path
    (``rigloop.codecs.sh_packet.parse_fast``, held by the tests to the construct
    declaration and to the firmware's ``sh_packet.check``: same checks, same order,
    same reason names); records are emitted only for blocks that pass."""

    def __init__(self) -> None:
        from rigloop.codecs import sh_packet as codec   # here: it loads the DBC (cantools)
        self.P = _fw("sh_packet")
        self._parse = codec.parse_fast
        self.db = _sh_db()
        self.seq = self.P.SeqTracker()
        self.counts = {r: 0 for r in self.P.REASONS}

    def block(self, blk: bytes | bytearray, t: float | None, where: dict) -> dict | None:
        b = self._parse(blk)
        if isinstance(b, str):              # the failed check's reason
            self.counts[b] += 1
            return None
        self.counts["ok"] += 1
        seq = b.seq
        kind = self.seq.update(seq)
        msg = self.db.get_message_by_frame_id(b.type_id)
        sig = msg.decode(b.payload)
        # duplicates and older blocks are valid frames too: emitted, marked, counted
        rec = {"layer": "shorthop", "t": t, "type": msg.name, "seq": seq, "seq_status": SEQ_NAMES[kind]}
        rec.update(where)
        rec["signals"] = _clean(sig)
        return rec

    def stats(self) -> dict:
        c = self.counts
        return {"frames_valid": c["ok"], "crc_failures": c["bad_crc"], "bad_type": c["bad_type"],
                "bad_len": c["bad_len"], "bad_reserved": c["bad_reserved"],
                "lost_seq": self.seq.lost, "duplicated": self.seq.duplicated,
                "reordered": self.seq.reordered}


class BytesDecoder:
    """Sync-delimited blocks in a byte stream (``sh_packet.SYNC_BYTES`` + 40 bytes)."""

    def __init__(self) -> None:
        self.blocks = BlockLayer()
        self.buf = bytearray()
        self.offset = 0          # stream offset of buf[0]
        self.syncs = 0
        self.skipped = 0

    def feed(self, data: bytes, final: bool = False) -> list[dict]:
        P = self.blocks.P
        sync = P.SYNC_BYTES
        need = len(sync) + P.BLOCK_BYTES
        self.buf += data
        out, pos = [], 0
        while True:
            i = self.buf.find(sync, pos)
            if i < 0:
                # keep a possible partial sync at the end
                keep = len(sync) - 1
                cut = max(pos, len(self.buf) - keep) if not final else len(self.buf)
                self.skipped += cut - pos
                pos = cut
                break
            if len(self.buf) - i < need:
                self.skipped += i - pos
                pos = i
                if final:
                    self.skipped += len(self.buf) - i
                    self.blocks.counts["bad_len"] += 1     # truncated block at the end
                    pos = len(self.buf)
                break
            self.skipped += i - pos
            self.syncs += 1
            blk = self.buf[i + len(sync):i + need]
            rec = self.blocks.block(blk, None, {"offset": self.offset + i})
            if rec is None:
                pos = i + 1                   # a sync may hide inside a bad block
            else:
                out.append(rec)
                pos = i + need
        del self.buf[:pos]
        self.offset += pos
        return out

    def stats(self) -> dict:
        s = {"layer": "bytes", "bytes": self.offset + len(self.buf), "syncs": self.syncs,
             "bytes_skipped": self.skipped}
        s.update(self.blocks.stats())
        return s


# ---------------------------------------------------------------- uplink bits
class UplinkDecoder:
    def __init__(self, bit_rate: float = 10.0, field: bool = False):
        from rigloop.codecs import uplink as codec
        self.U = _fw("uplink")
        self.codec = codec
        self.d = self.U.Decoder()
        self.bit_rate = bit_rate
        self.field = field

    def value(self, wt: int, payload: int):
        """The word's value: a dict for the structured payloads (fields from
        ``rigloop.codecs.uplink.payload_fields_fast``, the tested fast path of
        ``payload_fields``), else payload * scale (lab/field)."""
        U = self.U
        f = self.codec.payload_fields_fast(wt, payload) or {}   # None: a linear word type
        if wt == U.WORD_SEV:
            return f
        if wt == U.WORD_FORMATION:
            fid = f["formation"]
            return {"formation": None if fid == self.codec.NO_FORMATION else fid,
                    "confidence": round(f["confidence"] / 15, 3)}
        if wt == U.WORD_LINK:
            return {"frames_ok_of_16": f["frames_ok_of_16"], "snr_db": 3 * f["snr_3db"]}
        scale = U.SCALES[wt][1 if self.field else 0]
        return round(payload * scale, 6)

    def feed_bits(self, bits) -> list[dict]:
        out = []
        d = self.d
        for b in bits:
            if b == GAP:
                d.gap()
                continue
            if d.push(int(b)):
                wt = d.word_type
                out.append({"layer": "uplink", "t": round(d.bits / self.bit_rate, 3), "bit": d.bits,
                            "word": self.U.WORD_NAMES[wt], "payload": d.payload,
                            "value": self.value(wt, d.payload)})
        return out

    def stats(self) -> dict:
        d = self.d
        return {"layer": "uplink", "bits": d.bits, "frames_valid": d.frames,
                "crc_failures": d.crc_failures, "gaps": d.gaps, "bit_rate": self.bit_rate}


GAP = 2          # a bit time without signal ('.' in a text capture)


def read_bits(path: Path, packed: bool) -> np.ndarray:
    """0, 1 and GAP (no signal) per bit time."""
    raw = path.read_bytes()
    if not packed:
        txt = raw.decode("ascii", errors="replace")
        bad = set(txt) - set("01. \t\r\n")
        if bad:
            raise InputError(f"{path}: not a 0/1 text bit stream (found {sorted(bad)[:5]}); "
                             "give --layer uplink --packed for packed bytes")
        a = np.frombuffer("".join(txt.split()).encode(), dtype=np.uint8)
        return np.where(a == ord("."), GAP, a - ord("0")).astype(np.uint8)
    return np.unpackbits(np.frombuffer(raw, dtype=np.uint8))


# ---------------------------------------------------------------- tool-bus CAN
class CanDecoder:
    def __init__(self) -> None:
        self.db = _tool_db()
        self.total = self.valid = self.unknown = self.bad_len = self.errors = 0

    def message(self, msg) -> dict | None:
        self.total += 1
        if getattr(msg, "is_error_frame", False) or getattr(msg, "is_remote_frame", False):
            self.errors += 1
            return None
        try:
            m = self.db.get_message_by_frame_id(msg.arbitration_id)
        except KeyError:
            self.unknown += 1
            return None
        if len(msg.data) != m.length:
            self.bad_len += 1
            return None
        try:
            sig = m.decode(bytes(msg.data))
        except Exception:           # noqa: BLE001 - cantools raises several types on bad data
            self.errors += 1
            return None
        self.valid += 1
        return {"layer": "toolbus", "t": round(float(msg.timestamp), 6), "id": f"0x{m.frame_id:03X}",
                "name": m.name, "signals": _clean(sig)}

    def stats(self) -> dict:
        return {"layer": "can", "frames_total": self.total, "frames_valid": self.valid,
                "unknown_ids": self.unknown, "bad_length": self.bad_len, "error_frames": self.errors}


# ---------------------------------------------------------------- samples
def read_samples(path: Path, rate: float | None, column: str | None) -> tuple[np.ndarray, float, str]:
    """A sample capture as float ADC counts (int16 scale), its rate (Hz) and where the rate
    came from (``how``), read through ``rigloop.io.tables``.

    WAV: the first channel, the header's rate unless ``rate`` is given.  NPY: the whole
    array, row-major.  Any other file is CSV with a header row: ``column``, or its only
    numeric column.  The rate defaults to ``FS_MODEM``.

    Raises InputError: unreadable file, a CSV with no or several numeric columns and no
    ``column`` (names them), a missing or non-numeric column, NaN or infinite samples.
    """
    fmt = {".wav": "wav", ".npy": "npy"}.get(path.suffix.lower(), "csv")
    try:
        tab = tables.read_table(path, [column] if (column and fmt == "csv") else None, format=fmt)
    except tables.TableError as e:
        raise InputError(str(e)) from e
    if fmt == "wav":
        x = tab.columns["0"]
        fs = tab.sample_rate_hz
        assert fs is not None                # a WAV table carries its header's rate
        fs_txt = int(fs) if float(fs).is_integer() else fs
        how = "WAV header"
        if rate and rate != fs:
            how = f"--rate (the WAV header says {fs_txt} Hz)"
            fs = rate
        return np.asarray(x, dtype=float), float(fs), how
    if fmt == "npy":
        x = np.column_stack(list(tab.columns.values())).ravel() if tab.columns else np.zeros(0)
    elif column is None and len(tab.columns) != 1:
        num = list(tab.columns)
        raise InputError(f"{path}: {len(num)} numeric columns ({', '.join(num[:6])}); choose one with --column")
    else:
        x = next(iter(tab.columns.values()))
    x = np.asarray(x, dtype=float).ravel()
    if not np.all(np.isfinite(x)):
        n = int(np.sum(~np.isfinite(x)))
        raise InputError(f"{path}: {n} samples are NaN or infinite (or empty cells); clean the capture first")
    return x, float(rate or FS_MODEM), ("--rate" if rate else f"assumed {FS_MODEM} Hz (give --rate)")


def carrier_rate_check(x: np.ndarray, fs: float) -> float | None:
    """The sample rate implied by the carrier's spectral peak (the carrier is at
    FS_MODEM/4), or None when the capture is too weak or short to tell."""
    n = min(len(x), 1 << 16)
    if n < 1024:
        return None
    seg = x[:n] - np.mean(x[:n])
    spec = np.abs(np.fft.rfft(seg * np.hanning(n)))
    if spec.max() <= 0 or spec.max() < 8 * np.median(spec):
        return None
    f_peak = np.argmax(spec) * fs / n
    # the carrier is at FS_MODEM/4 = 2 kHz in truth; seen at f_peak at the assumed rate
    return fs * (FS_MODEM / 4.0) / f_peak if f_peak > 0 else None


class SamplesDecoder:
    """The receiver firmware's demodulator on a capture, then the block checks."""

    def __init__(self) -> None:
        self.blocks = BlockLayer()
        D = _fw("rx_demod")
        self.sh_phy = _fw("sh_phy")
        self.dem = D.Demodulator()
        self.samples = 0
        self.corrections = 0
        self.rate_note: str | None = None

    def feed(self, x: np.ndarray, fs: float) -> list[dict]:
        import array
        if abs(fs - FS_MODEM) > 1e-6:
            from fractions import Fraction
            from scipy.signal import resample_poly
            fr = Fraction(FS_MODEM / fs).limit_denominator(1000)
            x = resample_poly(x, fr.numerator, fr.denominator)
        xi = np.clip(np.round(x), -32768, 32767).astype(np.int16)
        out = []
        dem = self.dem
        chunk = 4096
        buf = array.array("h", bytes(2 * chunk))
        for i0 in range(0, len(xi), chunk):
            part = xi[i0:i0 + chunk]
            n = len(part)
            buf[:n] = array.array("h", part.tobytes())
            j = 0
            while j < n:
                j += dem.push_block(buf, j, n - j)
                if dem.ready:
                    t = (self.samples + j) / FS_MODEM
                    rec = self.blocks.block(dem.block, round(t, 4), {"sample": self.samples + j})
                    if rec is not None:
                        rec["fec_corrections"] = dem.corrections
                        rec["esn0_db"] = dem.esn0_half_db() / 2.0
                        out.append(rec)
                    self.corrections += dem.corrections
                    dem.ack()
            self.samples += n
        return out

    def stats(self) -> dict:
        d = self.dem
        s = {"layer": "samples", "samples": self.samples, "seconds": round(self.samples / FS_MODEM, 3),
             "syncs": d.syncs, "frames_demodulated": d.frames, "lost_lock": d.lost_lock,
             "samples_blanked": d.blanked, "fec_corrections": self.corrections}
        s.update(self.blocks.stats())
        # channel BER estimate: corrected coded symbols over the coded symbols of the good frames
        coded = s["frames_valid"] * self.sh_phy.CODED_SYMS if d.coded else 0
        s["estimated_ber"] = round(self.corrections / coded, 6) if coded else None
        if self.rate_note:
            s["rate_note"] = self.rate_note
        return s


# ---------------------------------------------------------------- CLI
def detect_layer(path: Path) -> str:
    ext = path.suffix.lower()
    if ext in CAN_EXT:
        return "can"
    if ext in SAMPLE_EXT:
        return "samples"
    if ext == ".bits":
        return "uplink"
    if ext == ".csv":
        head = path.open("r", errors="replace").readline().lower()
        # python-can's CSV log has this header
        return "can" if "arbitration_id" in head else "samples"
    return "bytes"


class Output:
    def __init__(self, fmt: str, out: Path | None):
        self.fmt = fmt
        self.fh = out.open("w", newline="") if out else sys.stdout
        self.writer: csv.DictWriter[str] | None = None   # CSV: made with the first record's columns
        self.n = 0

    def write(self, recs: list[dict]) -> None:
        for r in recs:
            self.n += 1
            if self.fmt == "jsonl":
                self.fh.write(json.dumps(r) + "\n")
            else:
                flat = {k: v for k, v in r.items() if k != "signals" and k != "value"}
                if isinstance(r.get("value"), dict):
                    flat.update(r["value"])
                elif "value" in r:
                    flat["value"] = r["value"]
                flat.update(r.get("signals", {}))
                if self.writer is None:
                    self.writer = csv.DictWriter(self.fh, fieldnames=list(flat), extrasaction="ignore")
                    self.writer.writeheader()
                self.writer.writerow(flat)
        self.fh.flush()

    def close(self):
        if self.fh is not sys.stdout:
            self.fh.close()


def decode_file(path: Path, layer: str, emit, *, rate: float | None = None, column: str | None = None,
                bit_rate: float = 10.0, packed: bool = False, rig: str = "lab") -> dict:
    """Decode one capture file and return its statistics.

    ``layer``: samples, bytes, can or uplink (``detect_layer``).  ``emit(records)`` is
    called with each batch of decoded records (dicts).  samples: ``rate`` Hz (None: the
    WAV header, else ``FS_MODEM`` with a carrier check) and the CSV ``column``.  uplink:
    ``bit_rate`` bit/s for timestamps, ``packed`` bits (also for any suffix but .bits/.txt),
    ``rig`` lab|field value scales.  Raises InputError (unreadable input, unknown layer).
    """
    if layer == "bytes":
        bdec = BytesDecoder()
        with path.open("rb") as fh:
            while True:
                chunk = fh.read(1 << 16)
                if not chunk:
                    break
                emit(bdec.feed(chunk))
        emit(bdec.feed(b"", final=True))
        return bdec.stats()
    if layer == "uplink":
        udec = UplinkDecoder(bit_rate, rig == "field")
        emit(udec.feed_bits(read_bits(path, packed or path.suffix.lower() not in (".bits", ".txt"))))
        return udec.stats()
    if layer == "can":
        import can
        cdec = CanDecoder()
        try:
            reader = can.LogReader(str(path))
            for msg in reader:
                emit([r for r in [cdec.message(msg)] if r])
        except (ValueError, OSError, UnicodeDecodeError, IndexError, KeyError) as e:
            st = cdec.stats()
            st["read_error"] = f"{type(e).__name__}: {e}"
            print(f"rigloop decode: {path}: log reading stopped: {e} (frames so far were kept)",
                  file=sys.stderr)
            return st
        return cdec.stats()
    if layer == "samples":
        x, fs, how = read_samples(path, rate, column)
        sdec = SamplesDecoder()
        implied = carrier_rate_check(x, fs)
        if implied is not None and abs(implied - FS_MODEM * 1.0) / FS_MODEM > 0.03 and not rate:
            # the carrier is not where it should be at this rate: the capture is at another rate
            sdec.rate_note = (f"carrier implies a sample rate of {implied:.0f} Hz, not {fs:.0f} Hz ({how}); "
                              f"decoded as {implied:.0f} Hz - give --rate to override")
            print(f"rigloop decode: warning: {path}: {sdec.rate_note}", file=sys.stderr)
            fs = implied
        emit(sdec.feed(x, fs))
        st = sdec.stats()
        st["sample_rate_hz"] = fs
        return st
    raise InputError(f"unknown layer {layer!r}")


def follow(emit, *, port: str | None = None, baud: int = 115200, interface: str | None = None,
           channel: str | None = None, duration: float | None = None) -> dict:
    """Decode live until Ctrl-C or ``duration`` s: bytes from the pyserial URL ``port`` at
    ``baud``, else CAN frames from python-can ``interface``/``channel``.  ``emit`` as in
    ``decode_file``; returns the statistics (``read_error`` when the source went away).
    Raises InputError when the port or bus cannot be opened."""
    t_end = time.monotonic() + duration if duration else math.inf
    if port:
        import serial
        bdec = BytesDecoder()
        try:
            ser = serial.serial_for_url(port, baudrate=baud, timeout=0.2)
        except (serial.SerialException, ValueError) as e:
            raise InputError(f"cannot open {port}: {e}") from e
        err = None
        try:
            while time.monotonic() < t_end:
                # what is waiting, or wait for one byte: a read that spans a disconnect
                # would lose what it had already got (pyserial raises, dropping it)
                n = ser.in_waiting
                emit(bdec.feed(ser.read(min(n, 4096) if n else 1)))
        except KeyboardInterrupt:
            pass
        except (serial.SerialException, OSError) as e:
            err = f"{type(e).__name__}: {e}"      # the port went away: keep what was decoded
            print(f"rigloop decode: {port}: {e}; stopped (frames so far were kept)", file=sys.stderr)
        finally:
            ser.close()
        emit(bdec.feed(b"", final=True))
        st = bdec.stats()
        if err:
            st["read_error"] = err
        return st
    import can
    cdec = CanDecoder()
    try:
        bus = can.Bus(interface=interface, channel=channel)
    except (can.CanError, ValueError, OSError, ImportError) as e:
        raise InputError(f"cannot open CAN {interface}:{channel}: {e}") from e
    err = None
    try:
        while time.monotonic() < t_end:
            m = bus.recv(0.2)
            if m is not None:
                emit([r for r in [cdec.message(m)] if r])
    except KeyboardInterrupt:
        pass
    except (can.CanError, OSError) as e:
        err = f"{type(e).__name__}: {e}"
        print(f"rigloop decode: CAN {interface}:{channel}: {e}; stopped (frames so far were kept)",
              file=sys.stderr)
    finally:
        bus.shutdown()
    st = cdec.stats()
    if err:
        st["read_error"] = err
    return st
