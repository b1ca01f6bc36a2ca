"""The downhole data path in one HIL run: the bit's sensors -> the transmitter sub's
firmware -> the short-hop EM channel -> the receiver sub's firmware -> the tool bus
(python-can) -> the MWD's uplink -> the surface decoder.

Each piece is its own module: ``downhole`` (sensors, dysfunction physics),
``emchannel``, ``mwd``, and the firmware's ``tx_app`` / ``rx_app``, run here under
CPython with the board layers replaced by this orchestration. The tool bus is a real
python-can bus (``virtual`` interface, a channel per run). Frames are packed with the
firmware's generated ``tool_msgs`` and decoded on the MWD side with cantools from
toolbus.dbc.

Per control period the runner calls :meth:`DownLink.before` (the dysfunction drives)
before ``plant.step`` and :meth:`DownLink.after` after it. That moves the period's
2 kHz sensor samples through the transmitter, the matching 8 kHz DAC samples through
the channel into the receiver, and the tool bus frames, and then runs the MWD and the
surface decoder up to the period's end.

Latency of dysfunction state changes: for each dysfunction (stick-slip, whirl,
bounce), the truth state is *present* when the physics label (``downhole`` truth) is
mild or severe. A change of that state is delivered when the first surface SEV word
after it shows the same presence for that dysfunction. The delay between the two is
the surface latency. A change that was not delivered before the run ended, or before
the truth changed again, is counted as missed.

Outputs (with ``--out``):

- ``downhole.npy``: the sensor log
- ``shorthop.wav``: the receiver's ADC samples at 8 kHz, int16
- ``toolbus.asc``: the tool bus in python-can ASC format
- ``uplink.bits``: the MWD bit stream, 0/1 text with ``.`` for no signal
- ``surface.jsonl``: the surface words

``rigloop decode`` decodes each of these files.
"""
from __future__ import annotations

import array
import json
import uuid
from dataclasses import dataclass, field, fields
from pathlib import Path

import can
import numpy as np

from .downhole import DownholeConfig, DownholeLog, DownholeSensors
from .emchannel import EmChannel, EmChannelParams
from .fwimport import module
from .mwd import Mwd, MwdParams, Surface
from .rigio import FORM_UNKNOWN, M as RM, setsig

TX = module("tx_app", "shorthop_tx")
RX = module("rx_app", "shorthop_rx")
T = module("tool_msgs", "shorthop_rx")
U = module("uplink", "shorthop_rx")
P = module("sh_packet", "shorthop_rx")
SEV = module("rx_compress", "shorthop_rx")           # severity slots (SS, WHIRL, BOUNCE, SHOCK) and UNKNOWN

KINDS = ("stick_slip", "whirl", "bounce")          # truth label keys, SEV word slots 0, 1, 2
SEV_SLOT = {"stick_slip": SEV.SS, "whirl": SEV.WHIRL, "bounce": SEV.BOUNCE}
DAC_PER_SAMPLE = 4                                 # 8 kHz modem / 2 kHz sensors
MIN_STATE_S = 1.0        # truth states shorter than this (two feature windows) are not expected at surface


@dataclass
class ShortHopConfig:
    """The ``[shorthop]`` scenario table: the channel (EmChannelParams fields), the link's
    coding, and tx/rx firmware config overrides."""
    channel: dict = field(default_factory=dict)
    coded: bool = True
    tx: dict = field(default_factory=dict)
    rx: dict = field(default_factory=dict)
    capture: bool = True          # write shorthop.wav with --out


def parse_shorthop(table: dict, where: str = "[shorthop]") -> ShortHopConfig:
    """Check a ``[shorthop]`` table; ValueError names ``where`` and the key.

    Layout::

        [shorthop]
        coded = true                 # K=7 rate-1/2 FEC (false: uncoded)
        capture = true               # keep the receiver's samples (shorthop.wav)
        ebn0_db = 8.0                # any EmChannelParams field (rho_ohm_m, spacing_m, am_depth, ...)
        [shorthop.tx]                # tx_app.TX_DEFAULTS / tx_features.DEFAULTS keys
        status_every = 16
        [shorthop.rx]                # rx_app.RX_DEFAULTS keys
        fall_packages = 2
    """
    if not isinstance(table, dict):
        raise ValueError(f"{where}: must be a table")
    cfg = ShortHopConfig()
    chan = {f.name: f for f in fields(EmChannelParams)}
    for k, v in table.items():
        if k in ("coded", "capture"):
            if not isinstance(v, bool):
                raise ValueError(f"{where}: key '{k}' must be true or false")
            setattr(cfg, k, v)
        elif k in ("tx", "rx"):
            if not isinstance(v, dict):
                raise ValueError(f"{where}: key '{k}' must be a table")
            setattr(cfg, k, dict(v))
        elif k in chan and k not in ("fs_hz", "code_rate"):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{where}: key '{k}' must be a number, got {v!r}")
            cfg.channel[k] = int(v) if k in ("imp_len", "delay_samples") else float(v)
        else:
            raise ValueError(f"{where}: unknown key '{k}' (allowed: coded, capture, tx, rx, or an "
                             f"EmChannelParams field: {', '.join(sorted(set(chan) - {'fs_hz', 'code_rate'}))})")
    try:
        EmChannelParams(**cfg.channel).check()
        TX.TxSub(dict(cfg.tx, coded=cfg.coded))
        RX.RxSub(dict(cfg.rx, coded=cfg.coded))
    except (ValueError, TypeError) as e:
        raise ValueError(f"{where}: {e}") from e
    return cfg


def parse_mwd(table: dict, where: str = "[mwd]") -> MwdParams:
    if not isinstance(table, dict):
        raise ValueError(f"{where}: must be a table")
    known = {f.name for f in fields(MwdParams)}
    for k, v in table.items():
        if k not in known:
            raise ValueError(f"{where}: unknown key '{k}' (allowed: {', '.join(sorted(known))})")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"{where}: key '{k}' must be a number")
    p = MwdParams(**{k: float(v) for k, v in table.items()})
    p.validate(where)
    return p


class DownLink:
    def __init__(self, dh: DownholeConfig, sh: ShortHopConfig, mwd: MwdParams, plant_set: str, seed: int,
                 field_rig: bool = False, duration_s: float = 60.0):
        self.params = dh.params(plant_set)
        self.chain = dh.chain           # False: sensors and truth only
        self.sensors = DownholeSensors(self.params, seed + 101, dh.events)
        self.plan_att = None            # (update_hz, inclination (n,), azimuth (n,)) of a drill plan
        if dh.plan is not None:
            from .drillplan import NO_VIBRATION, plan_from_table
            plan, hz = plan_from_table(dh.plan)
            rec = plan.simulate(duration_s=duration_s, fs_hz=hz, sensors="ideal", vibration=NO_VIBRATION, seed=seed)
            self.plan_att = (hz, np.asarray(rec.inclination_deg), np.asarray(rec.azimuth_deg))
        self.log = DownholeLog() if dh.log else None
        ch = dict(sh.channel)
        if "ebn0_db" in ch:
            ch["code_rate"] = 0.5 if sh.coded else 1.0
        self.channel = EmChannel(EmChannelParams(**ch), seed + 202)
        # the sub knows where its accelerometer sits: centripetal compensation
        self.tx = TX.TxSub(dict({"sensor_radius_um": int(round(self.params.sensor_radius_m * 1e6))},
                                **sh.tx, coded=sh.coded))
        self.rx = RX.RxSub(dict({"field": field_rig}, **sh.rx, coded=sh.coded))
        self.mwd = Mwd(mwd, seed + 303)
        self.surface = Surface()
        self.capture = sh.capture
        chan = f"rigloop-toolbus-{uuid.uuid4().hex[:8]}"
        self.bus_rx = can.Bus(interface="virtual", channel=chan, receive_own_messages=False)
        self.bus_mwd = can.Bus(interface="virtual", channel=chan, receive_own_messages=False)
        import cantools
        from rigloop.firmware_tools import paths
        db = cantools.database.load_file(str(paths.firmware_root() / "lib" / "toolbus.dbc"))
        assert isinstance(db, cantools.database.can.Database)     # a .dbc file loads as a CAN database
        self.db = db
        self.m_status = db.get_message_by_name("MwdStatus")
        self.m_dh_class = db.get_message_by_frame_id(T.ID_DH_CLASS)
        self.m_uplink_word = db.get_message_by_frame_id(T.ID_UPLINK_WORD)
        self.dac = array.array("h", [0] * 4096)
        self.adc = array.array("h", [0] * 4096)
        self.tmp = array.array("h", [0] * DAC_PER_SAMPLE)
        self.samples: list[np.ndarray] = []
        self.bus_log: list[can.Message] = []
        self.bits: list[int | None] = []          # None: a bit time without signal
        # truth and surface state for the latency measurement
        self.truth_state = {k: False for k in KINDS}
        self.pending: dict[str, tuple[float, bool] | None] = {k: None for k in KINDS}
        self.latencies: list[dict] = []
        self.missed: list[dict] = []
        self.too_short: list[dict] = []
        self.surface_sev: list[dict] = []
        self.last_sev: list[int] | None = None
        self.toolbus_frames = 0
        self.toolbus_bad = 0
        self.dh_orient: tuple[float, float, float] | None = None   # (t, inclination, toolface) of the last
                                                                   # DhClass with angles
        self.cls_stats = {"windows": 0, "formation_windows": 0, "formation_agree": 0, "dysfunction_agree": 0}
        # the surface end on the rig bus: DownholeResult frames for the rig controller
        self.rig_form = FORM_UNKNOWN    # formation index (15 unknown) and confidence 0..15
        self.rig_conf = 0
        self.rig_sev = [3, 3, 3, 3]     # stick-slip, whirl, bounce, shock (3 unknown)
        self.rig_seq = 0
        self.rig_wob_dn = 0xFFFFFF      # near-bit WOB of the last uplink WOB word (0.1 N), none yet
        self.rig_wob_seq = 0
        self.wob_fw_scale = (U.FW_SCALES_FIELD if field_rig else U.FW_SCALES_LAB)[U.WORD_WOB]
        self.rig_next_t: float | None = None      # next periodic repeat
        self.rig_out: list[tuple[int, bytes]] = []
        self.rig_sent = 0

    def attach(self, plant) -> None:
        self.sensors.attach(plant)

    def before(self, plant, t: float) -> None:
        if self.plan_att is not None:
            hz, inc, az = self.plan_att
            i = min(int(t * hz), len(inc) - 1)
            if (inc[i], az[i]) != self.sensors.attitude:
                self.sensors.set_attitude(inc[i], az[i])
        self.sensors.drive(plant, t)

    # ------------------------------------------------------------ per period
    def after(self, plant, t_end: float) -> None:
        counts = self.sensors.block(plant)
        n = counts.shape[0]
        if self.log is not None and n:
            self.log.add(self.sensors.times, counts, self.sensors.labels)
        self._truth(t_end)
        if not self.chain:
            return
        tx, dac, tmp = self.tx, self.dac, self.tmp
        nd = n * DAC_PER_SAMPLE
        if nd > len(dac):
            self.dac = dac = array.array("h", [0] * nd)
            self.adc = array.array("h", [0] * nd)
        for i, row in enumerate(counts.tolist()):    # Python ints: what the firmware indexes
            if tx.step(row) and tx.m_form is not None:
                self._classified(tx)
            # the DAC runs 4 samples per sensor sample, in step with the sensing
            tx.fill(tmp, DAC_PER_SAMPLE)
            off = i * DAC_PER_SAMPLE
            dac[off:off + DAC_PER_SAMPLE] = tmp
        if nd:
            y = self.channel.process(np.frombuffer(dac, dtype=np.int16, count=nd), abs(plant.rpm_bit))
            if self.capture:
                self.samples.append(y.copy())
            adc = self.adc
            adc[:nd] = array.array("h", y.tobytes())
            self.rx.push(adc, 0, nd)
        self._toolbus(t_end)
        for tb, bit in self.mwd.step(t_end):
            if self.capture:
                self.bits.append(bit)
            w = self.surface.push(tb, bit)
            if w is not None and w.word_type == U.WORD_SEV:
                self.rig_sev = self._surface_sev(tb, w.payload)
                self._rig_frame(tb)
            elif w is not None and w.word_type == U.WORD_FORMATION:
                self.rig_form = w.payload & 15
                self.rig_conf = w.payload >> 4
                self._rig_frame(tb)
            elif w is not None and w.word_type == U.WORD_WOB:
                # the near-bit WOB for the controller's cross-check with its surface estimate
                self.rig_wob_dn = w.payload * self.wob_fw_scale
                self.rig_wob_seq = (self.rig_wob_seq + 1) & 0xFF
                self._rig_frame(tb)
        if self.rig_next_t is not None and t_end >= self.rig_next_t:
            self._rig_frame(t_end)

    def _rig_frame(self, t: float) -> None:
        """Queue a DownholeResult (rig.dbc) with the latest decoded results; repeated
        every second so the controller can tell a quiet link from a dead one."""
        b = bytearray(RM.DLC_DOWNHOLE_RESULT)
        setsig(b, RM.DH_FORMATION, self.rig_form)
        setsig(b, RM.DH_FORMATION_CONF, self.rig_conf)
        setsig(b, RM.DH_SEV_STICK_SLIP, self.rig_sev[0])
        setsig(b, RM.DH_SEV_WHIRL, self.rig_sev[1])
        setsig(b, RM.DH_SEV_BOUNCE, self.rig_sev[2])
        setsig(b, RM.DH_SEV_SHOCK, self.rig_sev[3])
        self.rig_seq = (self.rig_seq + 1) & 0xFF
        setsig(b, RM.DH_SEQ, self.rig_seq)
        setsig(b, RM.DH_WOB, self.rig_wob_dn)
        setsig(b, RM.DH_WOB_SEQ, self.rig_wob_seq)
        self.rig_out.append((RM.ID_DOWNHOLE_RESULT, bytes(b)))
        self.rig_sent += 1
        self.rig_next_t = t + 1.0

    def rig_frames(self) -> list[tuple[int, bytes]]:
        """The DownholeResult frames decoded since the last call (for the rig bus)."""
        out, self.rig_out = self.rig_out, []
        return out

    def _classified(self, tx) -> None:
        """The transmitter's smoothed decisions of the window just completed, against the
        truth of the block (formation while drilling in rock; the dysfunction class)."""
        lab = self.sensors.labels
        c = self.cls_stats
        names_f, names_d = tx.m_form.classes, tx.m_dys.classes
        c["windows"] += 1
        if lab.get("drilling") and lab.get("layer", -1) >= 0:
            c["formation_windows"] += 1
            c["formation_agree"] += names_f[tx.s_form.cls] == lab["formation"]
        c["dysfunction_agree"] += names_d[tx.s_dys.cls] == lab["dysfunction"]

    def _toolbus(self, t: float) -> None:
        rx = self.rx
        n = rx.collect()
        for i in range(n):
            msg = can.Message(timestamp=t, arbitration_id=rx.q_id[i], data=bytes(rx.q_buf[i][:rx.q_dlc[i]]),
                              is_extended_id=False, channel="tool")
            self.bus_rx.send(msg)
        # the MWD side: words in, status out
        while True:
            m = self.bus_mwd.recv(0.0)
            if m is None:
                break
            m.timestamp = t
            self.bus_log.append(m)
            self.toolbus_frames += 1
            # toolbus.dbc gives these signals no value tables: they decode to numbers
            if m.arbitration_id == T.ID_DH_CLASS:
                sig = self.m_dh_class.decode_simple(bytes(m.data))
                inc, tf = sig["DhInclination"], sig["DhToolface"]
                assert isinstance(inc, (int, float)) and isinstance(tf, (int, float))
                if inc < 655.35:
                    self.dh_orient = (t, inc, tf)
            if m.arbitration_id == T.ID_UPLINK_WORD:
                try:
                    sig = self.m_uplink_word.decode_simple(bytes(m.data))
                except Exception:       # noqa: BLE001 - a bad frame on the bus is counted
                    self.toolbus_bad += 1
                    continue
                typ, payload, seq = sig["UlType"], sig["UlPayload"], sig["UlWordSeq"]
                assert isinstance(typ, int) and isinstance(payload, int) and isinstance(seq, int)
                self.mwd.on_word(t, typ, payload, bool(sig["UlPreempt"]), seq)
        st = self.mwd.take_status()
        if st is not None:
            msg = can.Message(timestamp=t, arbitration_id=self.m_status.frame_id,
                              data=self.m_status.encode(st), is_extended_id=False, channel="tool")
            self.bus_mwd.send(msg)
            self.bus_log.append(msg)
        while True:
            m = self.bus_rx.recv(0.0)
            if m is None:
                break
            rx.on_can(m.arbitration_id, m.data, len(m.data))

    # ------------------------------------------------------------ latency
    def _truth(self, t: float) -> None:
        lab = self.sensors.labels
        if not lab:
            return
        for k in KINDS:
            present = int(lab.get(k, 0)) > 0
            if present != self.truth_state[k]:
                self.truth_state[k] = present
                old = self.pending[k]
                if old is not None and t - old[0] < MIN_STATE_S:
                    # a blip shorter than two feature windows, never shown: the truth is
                    # back where the surface is
                    self.too_short.append({"kind": k, "t_s": round(old[0], 3), "present": old[1],
                                           "lasted_s": round(t - old[0], 3)})
                    self.pending[k] = None
                    continue
                if old is not None:
                    self.missed.append({"kind": k, "t_s": round(old[0], 3), "present": old[1],
                                        "why": "the truth changed again before the surface showed it"})
                self.pending[k] = (t, present)

    def _surface_sev(self, t: float, payload: int) -> list[int]:
        """A SEV word at the surface: flag changes and latencies; returns the four
        severities (stick-slip, whirl, bounce, shock)."""
        sev = [(payload >> (2 * i)) & 3 for i in range(4)]
        if sev != self.last_sev:
            self.surface_sev.append({"t_s": round(t, 3), "stick_slip": sev[0], "whirl": sev[1], "bounce": sev[2],
                                     "shock": sev[3]})
            self.last_sev = sev
        for k in KINDS:
            p = self.pending[k]
            if p is None:
                continue
            s = sev[SEV_SLOT[k]]
            if s == SEV.UNKNOWN:
                continue                       # unknown says nothing about presence
            if (s > 0) == p[1]:
                self.latencies.append({"kind": k, "t_s": round(p[0], 3), "present": p[1],
                                       "latency_s": round(t - p[0], 3)})
                self.pending[k] = None
        return sev

    # ------------------------------------------------------------ results
    def summary(self) -> dict:
        if not self.chain:
            return {"chain": False, "why": "[downhole] chain = false: sensors and truth labels only"}
        rx, tx, d = self.rx, self.tx, self.rx.dem
        lat = sorted(x["latency_s"] for x in self.latencies)
        missed = list(self.missed) + [{"kind": k, "t_s": round(p[0], 3), "present": p[1],
                                       "why": "not shown at the surface before the run ended"}
                                      for k, p in self.pending.items() if p is not None]

        def pct(q):
            return lat[min(len(lat) - 1, int(round(q * (len(lat) - 1))))] if lat else None
        return {
            "shorthop": {"coded": tx.coded, "packages_sent": tx.sent, "packages_dropped": tx.dropped,
                         "syncs": d.syncs, "frames_ok": rx.frames_ok,
                         **{f"blocks_{r}": rx.bad[i] for i, r in enumerate(P.REASONS) if i},
                         "lost_seq": rx.seq.lost, "duplicated": rx.seq.duplicated, "reordered": rx.seq.reordered,
                         "fec_corrections": rx.fec_corrections, "lost_lock": d.lost_lock,
                         "esn0_db_last": rx.esn0_hdb / 2.0,
                         "channel_ebn0_db": self.channel.p.ebn0_db},
            "toolbus": {"frames": self.toolbus_frames, "bad": self.toolbus_bad},
            "uplink": {"bit_rate": self.mwd.p.bit_rate, "words_sent": self.mwd.words_sent,
                       "words_aborted": self.mwd.aborted, "bits": self.mwd.bits_sent,
                       "bit_errors_applied": self.mwd.errors_applied, "preempts": rx.sched.preempts},
            "surface": self.surface.stats(),
            "rig_bus": {"downhole_results_sent": self.rig_sent},
            "orientation": {"hole_inclination_deg": round(self.sensors.attitude[0], 3),
                            "hole_azimuth_deg": round(self.sensors.attitude[1], 3),
                            "followed_plan": self.plan_att is not None,
                            "toolbus_t_s": None if self.dh_orient is None else round(self.dh_orient[0], 3),
                            "toolbus_inclination_deg": None if self.dh_orient is None else self.dh_orient[1],
                            "toolbus_toolface_deg": None if self.dh_orient is None else self.dh_orient[2]},
            "classifier": self._classifier_summary(),
            "surface_flags": self.surface_sev,
            "latency": {"changes": len(lat) + len(missed), "delivered": len(lat), "missed": missed,
                        "p50_s": pct(0.5), "p95_s": pct(0.95), "max_s": lat[-1] if lat else None,
                        "events": self.latencies, "too_short": self.too_short,
                        "min_state_s": MIN_STATE_S},
        }

    def _classifier_summary(self) -> dict:
        tx, c = self.tx, self.cls_stats
        if tx.m_form is None:
            return {"running": False, "why": tx.classifier_error}
        return {"running": True, "formations": list(tx.m_form.classes), "dysfunctions": list(tx.m_dys.classes),
                "windows": c["windows"], "formation_windows": c["formation_windows"],
                "formation_accuracy": (round(c["formation_agree"] / c["formation_windows"], 4)
                                       if c["formation_windows"] else None),
                "dysfunction_accuracy": round(c["dysfunction_agree"] / c["windows"], 4) if c["windows"] else None}

    def write(self, out: Path) -> None:
        if self.log is not None:
            self.log.write(out / "downhole.npy")
        if self.capture and self.samples:
            from scipy.io import wavfile
            wavfile.write(str(out / "shorthop.wav"), 8000, np.concatenate(self.samples))
        if self.bus_log:
            with can.ASCWriter(str(out / "toolbus.asc")) as asc:
                for m in self.bus_log:
                    asc.on_message_received(m)
        if self.capture:
            (out / "uplink.bits").write_text("".join("." if b is None else str(b) for b in self.bits) + "\n")
        with open(out / "surface.jsonl", "w") as fh:
            for w in self.surface.words:
                fh.write(json.dumps({"t_s": round(w.t, 3), "word": U.WORD_NAMES[w.word_type],
                                     "payload": w.payload}) + "\n")

    def close(self) -> None:
        for b in (self.bus_rx, self.bus_mwd):
            try:
                b.shutdown()
            except Exception:  # noqa: BLE001 - closing a virtual bus twice is harmless
                pass
