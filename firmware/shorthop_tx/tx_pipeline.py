"""The transmitter sub's front end as the tx application calls it at 2 kHz:
conditioning (``tx_filters.Conditioner``) then, at the end of every window, the
features and dysfunction indicators (``tx_features.Features``).

    fe = TxFrontEnd({"window_n": 512})
    ...
    if fe.step(raw13):          # raw13: 13 ints (array('h') / list), tx_sensors order
        feat = fe.feat          # array('i'), index table in tx_features (F_*, ST_*)
        sev = fe.sev            # bytearray(4): SEV_STICKSLIP, SEV_WHIRL, SEV_BOUNCE, SEV_SHOCK

``step`` allocates nothing, also on the window-end sample.  The window-end sample
costs the whole feature computation (see tests/benchmarks/bench_tx_dsp.py); the
board layer must buffer raw samples (ADC DMA ring) for that long.
"""
import tx_features as TF
import tx_sensors as S
from tx_filters import Conditioner

_NEED = (S.ACC_X, S.ACC_Y, S.ACC_Z, S.GYRO_Z, S.WOB, S.TORQUE)


class TxFrontEnd:
    """``config``: dict of ``tx_features.DEFAULTS`` overrides (or None)."""

    def __init__(self, config=None):
        cfg = dict(TF.DEFAULTS)
        if config:
            for k in config:
                if k not in TF.DEFAULTS:
                    raise ValueError("unknown tx front-end config key: " + str(k))
                cfg[k] = config[k]
        names = [c[0] for c in S.CHANNELS]
        chans = list(_NEED)
        for nm in cfg["slots"]:
            if nm != "lat":
                if nm not in names:
                    raise ValueError("unknown feature slot channel: " + str(nm))
                c = names.index(nm)
                if c not in chans:
                    chans.append(c)
        self.cond = Conditioner(cfg["window_n"], chans)
        self.features = TF.Features(self.cond, cfg)
        self.feat = self.features.feat
        self.sev = self.features.sev
        self.names = self.features.names
        self.windows = 0

    def step(self, raw13):
        """One raw sample of the 13 channels; True when a feature window completed
        (``feat`` / ``sev`` then hold it until the next window)."""
        if self.cond.step(raw13):
            self.features.compute()
            self.windows += 1
            return True
        return False
