"""``rigloop dataset``: labelled feature windows for the on-bit classifier, generated
with the HIL.

Each run of a campaign is one closed-loop HIL drill run (plant, rig controller
firmware under CPython, near-bit sensors) over its own rock column, set points, noise
level and injected dysfunctions; the sensors' 2 kHz samples go through the
transmitter firmware's own front end (``hil/featuretap.py``: ``tx_pipeline``, the
code that runs on the bit), one row per 0.512 s window.  Runs are independent, so
they run in parallel: local worker processes (``--workers``, default: the CPU count)
or a Dask cluster (``--scheduler tcp://HOST:PORT``).  A run's result depends only on
its spec (seeded), so the data set is the same whichever runs it.

Output directory::

    windows.parquet   one row per window (columns below)
    meta.json         feature names, schema hash, formations, runs, the campaign

Columns: ``run``, ``seed``, ``column`` (rock column name), ``split`` (train | test),
``window``, ``t_s`` (window end, s), ``depth_m`` (bit depth in rock), ``formation``
(the layer under the bit for most of the window; ``above_rock`` before the bit
reaches the rock), ``dysfunction`` (none | stick_slip | whirl | bounce, the most
severe), ``severity`` (none | mild | severe of that class), ``sev_stick_slip``,
``sev_whirl``, ``sev_bounce`` (0-2), ``drilling``, ``boundary_dt_s`` (signed time from
the window's centre to the nearest change between two rock layers, NaN when the run
has none), then ``f_<name>`` for every firmware feature (int64, the firmware's units
and Q formats, see tx_features).

The default campaign (:func:`default_campaign`): 60 training runs over random
columns of the library's nine materials and 15 held-out runs: the thesis sample and
random columns drawn from another stream, with seeds never used in training.

Also accepted as a data set: a labelled CSV with these columns (e.g. lab data with
the thesis's table-3.2 features): ``rigloop train FILE.csv``.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

MATERIALS = ("soft_cement", "sandstone", "granular_cement", "limestone_tiles", "asphalt", "porcelain", "rubber",
             "granite", "shale")
# the transmitter's feature layout for the classifier: the front end's defaults (the
# strain channels' texture is in the drilling block: wob_cv, torque_cv, bit_mu)
TX_CONFIG = {"slots": ("acc_x", "acc_y", "acc_z", "gyro_z", "lat")}
WINDOW_S = 0.512
KINDS = ("stick_slip", "whirl", "bounce")
META_COLS = ("run", "seed", "column", "split", "window", "t_s", "depth_m", "formation", "dysfunction", "severity",
             "sev_stick_slip", "sev_whirl", "sev_bounce", "drilling", "boundary_dt_s")


class DatasetError(Exception):
    """Bad campaign or bad data set file; the message says what to do."""


@dataclass
class RunSpec:
    """One HIL run of a campaign (everything its result depends on)."""
    run: int
    seed: int
    split: str                          # train | test
    column: str                         # the rock column's name
    layers: list                        # [(material, thickness_m), ...]
    wob_n: float
    rpm: float
    duration_s: float
    noise_scale: float = 1.0
    changes: list = field(default_factory=list)        # [{t, wob_n, rpm}]
    dysfunctions: list = field(default_factory=list)   # [{kind, t, until, severity}]


def schema_hash(feature_names, tx_config: dict | None = None) -> str:
    """Hash of the feature layout a model is trained on: the names in order and the
    front end's configuration (window, FFT, slots).  A model exported for another
    layout is refused by it."""
    from rigloop_hil.fwimport import module
    tf = module("tx_features", "shorthop_tx")
    cfg = dict(tf.DEFAULTS)
    cfg.update(tx_config or TX_CONFIG)
    doc = {"names": list(feature_names), "window_n": cfg["window_n"], "fft_n": cfg["fft_n"],
           "slots": list(cfg["slots"]), "sub": cfg["sub"]}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


# ---------------------------------------------------------------- campaigns
def _rop_estimate(material: str, wob_n: float, rpm: float, rop_limit: float) -> float:
    """Steady ROP (m/s) of the lab bit in ``material`` at this WOB and RPM (bitrock)."""
    from rigloop_hil import bitrock, params
    from rigloop_hil.rock import LIBRARY
    ccs, _mu = LIBRARY[material]
    p = params.lab()
    founder = 0.3e-3 if material == "asphalt" else None
    d, _ = bitrock.depth_of_cut(wob_n, ccs, p, founder, 0.0)
    return min(rop_limit, d * rpm / 60.0)


def _random_column(rng: np.random.Generator, n_layers: int, wob_n: float, rpm: float, rop_limit: float,
                   min_s: float, max_s: float) -> list:
    """Layers of random materials (no two neighbours alike), each thick enough to be
    drilled for ``min_s``..``max_s`` seconds at the run's set points."""
    out, prev = [], None
    for _ in range(n_layers):
        m = prev
        while m == prev:
            m = MATERIALS[int(rng.integers(len(MATERIALS)))]
        rop = max(_rop_estimate(m, wob_n, rpm, rop_limit), 0.2e-3)   # hard rock at low WOB: a thin layer
        out.append((m, round(float(rop * rng.uniform(min_s, max_s)), 5)))
        prev = m
    return out


def _runs(rng: np.random.Generator, n: int, split: str, run0: int, seed0: int, prefix: str,
          max_run_s: float = 120.0) -> list:
    specs = []
    for i in range(n):
        wob = float(rng.uniform(150.0, 280.0))
        rpm = float(rng.uniform(350.0, 900.0))
        layers = _random_column(rng, int(rng.integers(4, 7)), wob, rpm, 0.005, 6.0, 12.0)
        drill_s = sum(th / max(_rop_estimate(m, wob, rpm, 0.005), 0.2e-3) for m, th in layers)
        dur = float(min(max_run_s, 4.0 + drill_s * 1.1))
        changes = []
        if rng.random() < 0.5:        # one set-point change mid-run
            changes.append({"t": round(float(rng.uniform(0.3, 0.7) * dur), 2),
                            "wob_n": round(wob * float(rng.uniform(0.85, 1.15)), 1),
                            "rpm": round(rpm * float(rng.uniform(0.8, 1.2)), 1)})
        dys = []
        for _ in range(int(rng.integers(0, 3))):
            t0 = float(rng.uniform(6.0, max(7.0, dur - 8.0)))
            dys.append({"kind": KINDS[int(rng.integers(3))], "t": round(t0, 2),
                        "until": round(t0 + float(rng.uniform(4.0, 10.0)), 2),
                        "severity": ("mild", "severe")[int(rng.integers(2))]})
        specs.append(RunSpec(run=run0 + i, seed=seed0 + i, split=split, column=f"{prefix}{i:03d}",
                             layers=layers, wob_n=round(wob, 1), rpm=round(rpm, 1), duration_s=round(dur, 1),
                             noise_scale=round(float(rng.uniform(0.5, 2.0)), 2), changes=changes,
                             dysfunctions=dys))
    return specs


def default_campaign(n_train: int = 60, n_test: int = 15, seed: int = 2026, max_run_s: float = 120.0) -> list:
    """The documented campaign: ``n_train`` training runs and ``n_test`` held-out runs
    (the thesis sample first, then columns from a separate random stream; all seeds
    distinct from the training seeds).  Runs end at the bottom of their column or
    after ``max_run_s``."""
    if n_train < 1 or n_test < 1:
        raise DatasetError("a campaign needs at least one training and one test run")
    if not max_run_s >= 5.0:
        raise DatasetError("runs need at least 5 s (--max-run-s)")
    train = _runs(np.random.default_rng([seed, 1]), n_train, "train", 0, 10_000, "train_", max_run_s)
    test = _runs(np.random.default_rng([seed, 2]), n_test, "test", n_train, 50_000, "test_", max_run_s)
    from rigloop_hil.rock import thesis_sample
    th = test[0]
    th.column = "thesis"
    th.layers = [(lay.name, round(lay.thickness_m / 4, 5)) for lay in thesis_sample().layers]
    drill_s = sum(t / max(_rop_estimate(m, th.wob_n, th.rpm, 0.005), 0.2e-3) for m, t in th.layers)
    th.duration_s = round(min(max_run_s, 4.0 + drill_s * 1.1), 1)
    return train + test


# ---------------------------------------------------------------- one run
def run_one(spec: RunSpec | dict) -> dict:
    """Run one campaign entry; returns its windows as columns (numpy arrays / lists),
    ``features`` (n, n_features) int64, and ``names``."""
    if isinstance(spec, dict):
        spec = RunSpec(**spec)
    from rigloop_hil import runner as R
    from rigloop_hil import scenario as S
    from rigloop_hil.downhole import Dysfunction, DownholeConfig, DownholeParams, lab_downhole
    from rigloop_hil.featuretap import FeatureTap
    from rigloop_hil.rock import LIBRARY, Layer, RockColumn
    layers = [Layer(m, th, *LIBRARY[m], founder_doc_m=0.3e-3 if m == "asphalt" else None) for m, th in spec.layers]
    sc = S.Scenario(name=f"dataset-{spec.run}", seed=spec.seed, duration_s=spec.duration_s)
    sc.rock = RockColumn(layers)
    sc.program.wob_n = spec.wob_n
    sc.program.rpm = spec.rpm
    sc.program.rop_limit_m_s = 0.005
    sc.program.target_depth_m = round(sc.rock.total_m - 0.0005, 5)
    sc.program.changes = [dict(c) for c in spec.changes]
    sc.stop_on_done = True
    noise = tuple(x * spec.noise_scale for x in lab_downhole().noise)
    ev = [Dysfunction(d["kind"], d["t"], d["until"], d["severity"]) for d in spec.dysfunctions]
    dh = DownholeConfig(overrides={"noise": noise}, events=ev, log=False)
    assert isinstance(dh.params("lab"), DownholeParams)
    run = R.Run(sc, R.Options(progress=False))
    tap = FeatureTap(dh, "lab", spec.seed, TX_CONFIG)
    run.down = tap
    summ = run.run()
    tb = tap.table(WINDOW_S)
    tb["names"] = list(tap.names)
    tb["summary"] = {k: summ.get(k) for k in ("final_depth_m", "sim_time_s", "end_reason", "twist_off")}
    return tb


# ---------------------------------------------------------------- campaign run
def generate(specs: list, out: Path, workers: int | None = None, scheduler: str | None = None,
             progress: bool = True) -> dict:
    """Run every spec (local processes, or a Dask cluster at ``scheduler``) and write
    ``out/windows.parquet`` and ``out/meta.json``; returns the meta dict."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plain = [asdict(s) for s in specs]
    t0 = time.perf_counter()
    results: list = [None] * len(plain)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(plain), unit="run", desc="dataset", file=sys.stderr, disable=None)
    if scheduler:
        try:
            from distributed import Client, as_completed
        except ImportError as e:      # pinned in pyproject; a broken install
            raise DatasetError(f"--scheduler needs dask.distributed ({e})") from e
        try:
            client = Client(scheduler, timeout=10)
        except (OSError, TimeoutError) as e:
            raise DatasetError(f"cannot reach the Dask scheduler at {scheduler}: {e}. Start one "
                               "(dask scheduler; dask worker ADDRESS) or leave --scheduler out") from e
        try:
            futs = client.map(run_one, plain, pure=True, key=[f"rigloop-run-{s['run']}-{s['seed']}" for s in plain])
            index = {f.key: i for i, f in enumerate(futs)}
            for f in as_completed(futs):
                results[index[f.key]] = f.result()
                if bar is not None:
                    bar.update(1)
        finally:
            client.close()
    elif workers == 1:
        for i, s in enumerate(plain):
            results[i] = run_one(s)
            if bar is not None:
                bar.update(1)
    else:
        n = workers or os.cpu_count() or 1
        with ProcessPoolExecutor(max_workers=n) as ex:
            futs = {ex.submit(run_one, s): i for i, s in enumerate(plain)}
            from concurrent.futures import as_completed as done
            for f in done(futs):
                results[futs[f]] = f.result()
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    names = results[0]["names"]
    cols: dict[str, list] = {c: [] for c in META_COLS}
    feats = []
    runs_meta = []
    for s, r in zip(plain, results):
        n = len(r["window"])
        cols["run"].append(np.full(n, s["run"], np.int32))
        cols["seed"].append(np.full(n, s["seed"], np.int64))
        cols["column"].extend([s["column"]] * n)
        cols["split"].extend([s["split"]] * n)
        for c in ("window", "t_s", "depth_m", "sev_stick_slip", "sev_whirl", "sev_bounce", "drilling",
                  "boundary_dt_s"):
            cols[c].append(np.asarray(r[c]))
        for c in ("formation", "dysfunction", "severity"):
            cols[c].extend(r[c])
        feats.append(r["features"])
        runs_meta.append({"run": s["run"], "seed": s["seed"], "column": s["column"], "split": s["split"],
                          "windows": n, "layers": s["layers"], **r["summary"]})
    arrays = {}
    for c in META_COLS:
        v = cols[c]
        arrays[c] = pa.array(np.concatenate(v) if v and isinstance(v[0], np.ndarray) else v)
    X = np.concatenate(feats) if feats else np.zeros((0, len(names)), np.int64)
    for j, nm in enumerate(names):
        arrays["f_" + nm] = pa.array(X[:, j])
    table = pa.table(arrays)
    pq.write_table(table, out / "windows.parquet")
    forms = sorted({f for r in results for f in r["formation"]} - {"above_rock"})
    meta = {"feature_names": names, "schema_hash": schema_hash(names), "window_s": WINDOW_S,
            "tx_config": {k: list(v) if isinstance(v, tuple) else v for k, v in TX_CONFIG.items()},
            "formations": forms, "dysfunctions": ["none", *KINDS], "runs": runs_meta,
            "generator": {"runs": len(plain), "windows": int(X.shape[0]),
                          "wall_s": round(time.perf_counter() - t0, 1),
                          "where": f"dask {scheduler}" if scheduler else f"{workers or os.cpu_count()} local workers",
                          "campaign": plain}}
    (out / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    return meta


def _source_digest() -> str:
    """Digest of the code a data set depends on (HIL physics, firmware front end)."""
    from rigloop import paths
    h = hashlib.sha256()
    roots = [Path(__file__).resolve().parent.parent / "hil", paths.firmware_root() / "shorthop_tx",
             paths.firmware_root() / "lib"]
    for r in roots:
        for f in sorted(r.glob("*.py")):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    h.update(Path(__file__).read_bytes())
    return h.hexdigest()[:12]


def default_dataset(progress: bool = True, root: Path | None = None) -> Path:
    """The default campaign's data set: reused from ``build/datasets/`` when the code
    and the campaign are unchanged, generated otherwise."""
    specs = default_campaign()
    key = hashlib.sha256(json.dumps([asdict(s) for s in specs], sort_keys=True).encode()).hexdigest()[:8]
    base = root or Path(os.environ.get("RIGLOOP_DATASETS", Path.cwd() / "build" / "datasets"))
    out = base / f"default-{key}-{_source_digest()}"
    if (out / "meta.json").exists() and (out / "windows.parquet").exists():
        return out
    if progress:
        print(f"rigloop: generating the default data set ({len(specs)} HIL runs) into {out}", file=sys.stderr)
    generate(specs, out, progress=progress)
    return out


# ---------------------------------------------------------------- CLI
def add_subparser(sub):
    p = sub.add_parser("dataset", help="generate labelled feature windows with the HIL (classifier data)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n"
                              "  rigloop dataset --out data/campaign1\n"
                              "  rigloop dataset --out data/small --train-runs 6 --test-runs 2 --workers 2\n"
                              "  rigloop dataset --out data/big --train-runs 400 --scheduler tcp://10.0.0.5:8786\n")
    p.add_argument("--out", type=Path, required=True, help="output directory (windows.parquet, meta.json)")
    p.add_argument("--train-runs", type=int, default=60)
    p.add_argument("--test-runs", type=int, default=15)
    p.add_argument("--seed", type=int, default=2026, help="campaign seed (columns, set points, events, run seeds)")
    p.add_argument("--max-run-s", type=float, default=120.0, help="longest simulated run (s)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: CPU count)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://HOST:8786")
    p.add_argument("--json", action="store_true", help="print the meta summary as JSON")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_do_dataset)


def _do_dataset(args) -> int:
    try:
        if args.workers is not None and args.workers < 1:
            raise DatasetError("--workers must be >= 1")
        specs = default_campaign(args.train_runs, args.test_runs, args.seed, args.max_run_s)
        meta = generate(specs, args.out, args.workers, args.scheduler, progress=not args.no_progress)
    except DatasetError as e:
        print(f"rigloop dataset: {e}", file=sys.stderr)
        return 2
    g = meta["generator"]
    summary = {"out": str(args.out), "runs": g["runs"], "windows": g["windows"], "wall_s": g["wall_s"],
               "where": g["where"], "schema_hash": meta["schema_hash"], "formations": meta["formations"],
               "features": len(meta["feature_names"])}
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(f"{g['runs']} runs, {g['windows']} windows in {g['wall_s']} s ({g['where']}) -> {args.out}")
    return 0
