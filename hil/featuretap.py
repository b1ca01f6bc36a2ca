"""The near-bit sensors straight into the transmitter firmware's front end, without
the link: labelled feature windows for the classifier's data sets (``rigloop
dataset``).

It takes the place of :class:`rigloop_hil.downlink.DownLink` in a run (the runner
calls the same ``attach`` / ``before`` / ``after`` / ``close`` / ``summary``), feeds
every 2 kHz sample of the 13 channels to ``tx_pipeline.TxFrontEnd`` (the firmware's
own conditioning and features, under CPython) and keeps, per completed window:

- the feature vector (``fe.names`` order, integers as the firmware computed them);
- the truth at the window's end: dysfunction class and severities (the sensors'
  labels, which look back over the same half second as the window);
- the formation under the bit for most of the window's samples, the depth in rock,
  whether the rig was drilling, and the time from the window's centre to the nearest
  formation change of the run (a change between two rock layers; entering the rock
  from above is not one).
"""
from __future__ import annotations

import numpy as np

from .downhole import DownholeConfig, DownholeSensors, SEVERITIES
from .fwimport import module

FE = module("tx_pipeline", "shorthop_tx")
SENS = module("tx_sensors", "shorthop_tx")


class FeatureTap:
    def __init__(self, dh: DownholeConfig, plant_set: str, seed: int, tx_config: dict | None = None):
        self.params = dh.params(plant_set)
        self.sensors = DownholeSensors(self.params, seed + 101, dh.events)
        self.fe = FE.TxFrontEnd(tx_config)
        self.names = tuple(self.fe.names)
        if len(set(self.names)) != len(self.names):
            dup = sorted({n for n in self.names if self.names.count(n) > 1})
            raise ValueError(f"the front end's feature names repeat ({', '.join(dup)}): choose other slots")
        self.rows: list[list[int]] = []
        self.end_sample: list[int] = []
        self.end_labels: list[tuple] = []
        # per raw sample: layer index (-1 above rock) and time; per block, appended
        self._layer: list[np.ndarray] = []
        self._t: list[np.ndarray] = []
        self.n = 0
        self.formations: dict[int, str] = {-1: "above_rock"}

    def attach(self, plant) -> None:
        self.sensors.attach(plant)

    def before(self, plant, t: float) -> None:
        self.sensors.drive(plant, t)

    def after(self, plant, t_end: float) -> None:
        counts = self.sensors.block(plant)
        n = counts.shape[0]
        if n == 0:
            return
        lab = self.sensors.labels
        layer = int(lab["layer"])
        self.formations[layer] = lab["formation"]
        self._layer.append(np.full(n, layer, dtype=np.int16))
        self._t.append(self.sensors.times)
        truth = (lab["dysfunction"], int(lab["stick_slip"]), int(lab["whirl"]), int(lab["bounce"]),
                 bool(lab["drilling"]), float(plant.depth_in_rock))
        fe = self.fe
        feat = fe.feat
        for i, row in enumerate(counts.tolist()):    # Python ints: what the firmware indexes
            if fe.step(row):
                self.rows.append(list(feat))
                self.end_sample.append(self.n + i)
                self.end_labels.append(truth)
        self.n += n

    def close(self) -> None:
        pass

    def write(self, out) -> None:
        pass

    def summary(self) -> dict:
        return {"windows": len(self.rows), "samples": self.n}

    # ------------------------------------------------------------------ result
    def table(self, window_s: float) -> dict:
        """The windows as columns (numpy arrays; ``features`` (n, n_features) int64)."""
        nw = len(self.rows)
        layer = np.concatenate(self._layer) if self._layer else np.zeros(0, np.int16)
        t = np.concatenate(self._t) if self._t else np.zeros(0)
        ends = np.asarray(self.end_sample, dtype=np.int64)
        span = int(round(window_s * SENS.FS_HZ))
        form_idx = np.empty(nw, dtype=np.int16)
        for j, e in enumerate(ends):
            seg = layer[max(0, e - span + 1):e + 1]
            vals, cnt = np.unique(seg, return_counts=True)
            form_idx[j] = vals[np.argmax(cnt)]          # most of the window (ties: the lower index)
        # formation changes between rock layers, at the first sample of the new layer
        ch = np.nonzero((layer[1:] != layer[:-1]) & (layer[1:] >= 0) & (layer[:-1] >= 0))[0] + 1
        t_change = t[ch]
        t_end = t[ends] if nw else np.zeros(0)
        centre = t_end - window_s / 2
        if t_change.size:
            d = centre[:, None] - t_change[None, :]
            k = np.argmin(np.abs(d), axis=1)
            bdt = d[np.arange(nw), k]
        else:
            bdt = np.full(nw, np.nan)
        lab = self.end_labels
        sev = np.asarray([[x[1], x[2], x[3]] for x in lab], dtype=np.int8).reshape(nw, 3)
        dys = [x[0] for x in lab]
        top = sev.max(axis=1) if nw else np.zeros(0, np.int8)
        return {
            "window": np.arange(nw, dtype=np.int32),
            "t_s": t_end,
            "depth_m": np.asarray([x[5] for x in lab], dtype=float),
            "formation": [self.formations.get(int(i), "?") for i in form_idx],
            "dysfunction": dys,
            "severity": [SEVERITIES[int(s)] for s in top],
            "sev_stick_slip": sev[:, 0], "sev_whirl": sev[:, 1], "sev_bounce": sev[:, 2],
            "drilling": np.asarray([x[4] for x in lab], dtype=bool),
            "boundary_dt_s": bdt,
            "features": np.asarray(self.rows, dtype=np.int64).reshape(nw, len(self.names)),
            "formation_changes_s": t_change,
        }
