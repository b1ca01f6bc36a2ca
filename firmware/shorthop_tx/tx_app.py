"""The near-bit transmitter sub's application: sensing front end -> information
package -> short-hop block -> modulator.  Pure logic; the board layer (or the HIL)
calls :meth:`TxSub.step` with each 2 kHz sample of the 13 channels and
:meth:`TxSub.fill` for every DAC buffer at 8 kHz (4 DAC samples per sensor sample).

Per feature window (``window_n`` decimated samples, default 512 = 0.512 s) the sub
builds one ``ShInfo`` package (shorthop.dbc) from the front end's feature vector
(``tx_features``).  One coded burst (0.36 s) fits a window, so every
``status_every`` windows a ``ShTxStatus`` package takes the place of the information
package: at the first window after that whose severities are unchanged, so no
dysfunction news waits for it.

- **Link full.** A package that finds the modulator still busy with the previous
  burst is dropped. ``dropped`` counts it, and the next package carries status bit 6.
- **Status bits.** ``InfoStatus`` = the front end's status bits (0 saturated, 3 bit
  stopped) | 4 no classifier | 5 no orientation | 6 dropped before | 7 first after
  boot | 2 built-in config used.
- **Classifier.** When the exported model tables ``tx_model_formation.bin`` and
  ``tx_model_dysfunction.bin`` (``rigloop train --export firmware/shorthop_tx``) are on
  the board (``MODEL_FILES``, loaded by ``tx_model.load_model`` when the sub starts),
  intact, and were trained on this feature layout (``tx_layout.SCHEMA_HASH``), each
  window's features go through them (``tx_model``); the decisions are smoothed by a
  majority over the last ``smooth_n`` windows (formation; ``dys_smooth_n`` for the
  dysfunction class) and ``Formation`` / ``FormationConf`` / ``DysClass`` /
  ``DysConf`` carry them.  Otherwise (no model, another layout, front-end config
  changed, a missing, corrupt or truncated file) they hold 255 / 0 and status bit 4
  is set; ``classifier_error`` says why.
- **Orientation** (``tx_orient``, config ``orient_nsum``, default 8: one filter update
  per 8 samples = 250 Hz on the block sums).  ``Inclination`` / ``Toolface`` (0.01 deg)
  are the filter's angles at the window end; 65535 and status bit 5 while the filter
  is not initialised.  ``OrientStatus`` is the last non-zero status code of the
  filter during the window (0 when every update was ok).

Time: ``InfoTime`` is the sample count / 200, i.e. 0.1 s, modulo 2**24.
Allocation-free per step, including the window-end step that builds the package
(CPython and MicroPython parity in ``tx_conformance``).
"""
import sh_msgs as S
import sh_packet as P
import tx_features as TF
from canpack import setsig
from tx_modem import Modulator
from tx_orient import Orient
from tx_pipeline import TxFrontEnd
import tx_layout
from tx_model import Model, Smoother, load_model  # noqa: F401 - Model: the type comments below

# the exported model tables (formation, dysfunction): beside tx_model or on sys.path
MODEL_FILES = ("tx_model_formation.bin", "tx_model_dysfunction.bin")

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

ST_CONFIG_DEFAULT = const(1 << 2)
ST_NO_CLASSIFIER = const(1 << 4)
ST_NO_ORIENTATION = const(1 << 5)
ST_DROPPED = const(1 << 6)
ST_FIRST = const(1 << 7)
SAMPLES_PER_DS = const(200)       # 2 kHz samples per 0.1 s

TX_DEFAULTS = {  # type: dict
    "coded": True,
    "amp": 16384,                 # DAC counts, peak
    "status_every": 16,           # windows between ShTxStatus packages
    "boot_count": 0,
    "config_crc": 0,
    "config_default": False,
    "orient_nsum": 8,             # 2 kHz samples per orientation update (1..16, power of 2)
    "sensor_radius_um": 0,        # accelerometer off the tool axis (centripetal compensation)
    "classifier": True,           # run the exported models when they fit this layout
    "smooth_n": 1,                # formation: majority over the last n windows (1: each window's own;
                                  # on the HIL campaigns n = 3 costs 0.5 s of latency and boundary
                                  # accuracy and gains nothing: errors come in runs, not flickers)
    "dys_smooth_n": 1,            # dysfunction class: 1 = no smoothing (severities must not wait)
}


class TxSub:
    """``config``: ``TX_DEFAULTS`` keys plus any ``tx_features.DEFAULTS`` key (front end)."""

    def __init__(self, config=None):
        cfg = dict(TX_DEFAULTS)
        fe_cfg = {}
        if config:
            for k in config:
                if k in TX_DEFAULTS:
                    cfg[k] = config[k]
                elif k in TF.DEFAULTS:
                    fe_cfg[k] = config[k]
                else:
                    raise ValueError("unknown tx config key: " + str(k))
        if cfg["status_every"] < 1:
            raise ValueError("status_every >= 1")
        self.cfg = cfg
        self.coded = bool(cfg["coded"])
        self.fe = TxFrontEnd(fe_cfg)
        self.orient = Orient({"nsum": cfg["orient_nsum"], "sensor_radius_um": cfg["sensor_radius_um"]})
        self.orient_add = self.orient.add           # bound once (a bound method allocates)
        self.orient_code = 0
        self.mod = Modulator(cfg["amp"])
        self.window_ms = self.fe.cond.n             # decimated samples at 1 kHz: 1 ms each
        self.block = bytearray(P.BLOCK_BYTES)
        self.pl_info = bytearray(P.PAYLOAD_BYTES)
        self.pl_status = bytearray(P.PAYLOAD_BYTES)
        self.status_pending = False
        self.last_sev = bytearray(4)
        self.seq = 0
        self.samples = 0
        self.sent = 0
        self.dropped = 0
        self.drop_flag = 0
        self.first = ST_FIRST
        self.windows = 0
        self.sat_mask = 0
        self.classifier_error = ""
        self.m_form = None  # type: Model | None
        self.m_dys = None  # type: Model | None
        mf = md = None
        if not cfg["classifier"]:
            self.classifier_error = "classifier off in the config"
        elif fe_cfg:
            self.classifier_error = "front-end config changed: the models' feature layout does not apply"
        else:
            try:   # every unusable file (missing, corrupt, other layout) is a ValueError
                mf = load_model(MODEL_FILES[0], tx_layout.SCHEMA_HASH, tx_layout.N_FEATURES)
                md = load_model(MODEL_FILES[1], tx_layout.SCHEMA_HASH, tx_layout.N_FEATURES)
            except ValueError as e:
                mf = md = None
                self.classifier_error = str(e)
        if mf is not None and md is not None:
            self.m_form = mf
            self.m_dys = md
            self.s_form = Smoother(cfg["smooth_n"], mf.n_classes)
            self.s_dys = Smoother(cfg["dys_smooth_n"], md.n_classes)
            # bound once (a bound method allocates)
            self.form_predict = mf.predict
            self.dys_predict = md.predict
            self.form_push = self.s_form.push
            self.dys_push = self.s_dys.push

    # ---------------------------------------------------------------- 2 kHz
    def step(self, raw13):
        """One sample of the 13 channels (tx_sensors order, int16 counts).  Returns True
        when a feature window completed (and a package was queued or dropped)."""
        self.samples += 1
        cond = self.fe.cond
        nsat = cond.satcount
        win = self.fe.step(raw13)
        # the conditioner counted the rail samples of this sample: only then test them
        if self.orient_add(raw13, cond.satcount != nsat or win):
            c = self.orient.status
            if c:
                self.orient_code = c
        if not win:
            return False
        self.windows += 1
        f = self.fe.feat
        self.sat_mask |= f[TF.F_SAT_MASK]
        mf = self.m_form
        md = self.m_dys
        if mf is not None and md is not None:
            self.form_push(self.form_predict(f), mf.conf)
            self.dys_push(self.dys_predict(f), md.conf)
        if self.windows % self.cfg["status_every"] == 0:
            self._status()
        ls = self.last_sev
        same = (ls[0] == f[TF.F_SEV_STICKSLIP] and ls[1] == f[TF.F_SEV_WHIRL]
                and ls[2] == f[TF.F_SEV_BOUNCE] and ls[3] == f[TF.F_SEV_SHOCK])
        if self.status_pending and same and not self.first:
            # one burst per window fits the link: the status takes this window's slot,
            # but only when the severities have not changed (no news is lost)
            self.status_pending = False
            self._send(self.pl_status, P.TYPE_TX_STATUS)
            return True
        ls[0] = f[TF.F_SEV_STICKSLIP]
        ls[1] = f[TF.F_SEV_WHIRL]
        ls[2] = f[TF.F_SEV_BOUNCE]
        ls[3] = f[TF.F_SEV_SHOCK]
        self._info(f)
        self._send(self.pl_info, P.TYPE_INFO)
        return True

    def _time_ds(self):
        return (self.samples // SAMPLES_PER_DS) & 0xFFFFFF

    def _info(self, f):
        b = self.pl_info
        o = self.orient
        st = f[TF.F_STATUS] & 0x0B | self.drop_flag | self.first
        if o.init:
            o.angles()
            inc = o.inc_cd
            tf = o.tf_cd
        else:
            st |= ST_NO_ORIENTATION
            inc = 65535
            tf = 65535
        if self.cfg["config_default"]:
            st |= ST_CONFIG_DEFAULT
        if self.m_form is None:
            st |= ST_NO_CLASSIFIER
        setsig(b, S.INFO_TIME, self._time_ds())
        setsig(b, S.INFO_STATUS, st)
        setsig(b, S.SEV_STICK_SLIP, f[TF.F_SEV_STICKSLIP])
        setsig(b, S.SEV_WHIRL, f[TF.F_SEV_WHIRL])
        setsig(b, S.SEV_BOUNCE, f[TF.F_SEV_BOUNCE])
        setsig(b, S.SEV_SHOCK, f[TF.F_SEV_SHOCK])
        setsig(b, S.STICK_SLIP_INDEX, f[TF.F_SSI])
        setsig(b, S.DH_WOB, f[TF.F_WOB_MEAN])
        setsig(b, S.DH_TORQUE, f[TF.F_TORQUE_MEAN])
        setsig(b, S.BIT_RPM, f[TF.F_RPM_MEAN])
        setsig(b, S.LAT_ACC_RMS, f[TF.F_LAT_RMS])
        setsig(b, S.AX_ACC_RMS, f[TF.F_AX_RMS])
        setsig(b, S.WHIRL_FRACTION, f[TF.F_WHIRL_FRAC])
        setsig(b, S.WOB_MIN_RATIO, f[TF.F_WOB_MIN_RATIO])
        if self.m_form is not None:
            setsig(b, S.FORMATION, self.s_form.cls)
            setsig(b, S.FORMATION_CONF, self.s_form.conf)
            setsig(b, S.DYS_CLASS, self.s_dys.cls)
            setsig(b, S.DYS_CONF, self.s_dys.conf)
        else:
            setsig(b, S.FORMATION, 255)
            setsig(b, S.FORMATION_CONF, 0)
            setsig(b, S.DYS_CLASS, 255)
            setsig(b, S.DYS_CONF, 0)
        setsig(b, S.INCLINATION, inc)
        setsig(b, S.TOOLFACE, tf)
        setsig(b, S.ORIENT_STATUS, self.orient_code)
        self.orient_code = 0

    def _status(self):
        b = self.pl_status
        setsig(b, S.STATUS_TIME, self._time_ds())
        setsig(b, S.BOOT_COUNT, self.cfg["boot_count"])
        setsig(b, S.CONFIG_CRC, self.cfg["config_crc"])
        setsig(b, S.PACKAGES_SENT, self.sent)
        setsig(b, S.PACKAGES_DROPPED, self.dropped)
        setsig(b, S.SATURATED_MASK, self.sat_mask)
        setsig(b, S.STEP_OVERRUNS, 0)
        setsig(b, S.WINDOW_MS, self.window_ms)
        self.sat_mask = 0
        self.status_pending = True

    def _send(self, payload, msg_type):
        if self.mod.busy():
            self.dropped += 1
            self.drop_flag = ST_DROPPED
            return False
        P.build(self.block, msg_type, self.seq, payload)
        self.mod.send(self.block, self.coded)
        self.seq = (self.seq + 1) & 0xFFFF
        self.sent += 1
        self.drop_flag = 0
        self.first = 0
        return True

    # ---------------------------------------------------------------- 8 kHz
    def fill(self, dac, n):
        """``n`` DAC samples into ``dac``.  Returns the samples that carried signal."""
        return self.mod.fill(dac, n)
