"""``rigloop dataset``: labelled feature windows from HIL campaigns."""
from __future__ import annotations

from pathlib import Path
import argparse
import inspect
import json
import sys

from rigloop.classifier import dataset
from rigloop.classifier.dataset import DatasetError, default_campaign, generate


# ---------------------------------------------------------------- CLI
def add_subparser(sub):
    # the campaign's defaults are default_campaign's own (one place to change them)
    d = {k: v.default for k, v in inspect.signature(default_campaign).parameters.items()}
    p = sub.add_parser("dataset", help="generate labelled feature windows with the HIL (classifier data)",
                       description=dataset.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n"
                              "  rigloop dataset --out data/campaign1\n"
                              "  rigloop dataset --out data/small --train-runs 6 --test-runs 2 --workers 2\n"
                              "  rigloop dataset --out data/big --train-runs 400 --scheduler tcp://10.0.0.5:8786\n")
    p.add_argument("--out", type=Path, required=True, help="output directory (windows.parquet, meta.json)")
    p.add_argument("--train-runs", type=int, default=d["n_train"], help="training runs (default %(default)s)")
    p.add_argument("--test-runs", type=int, default=d["n_test"], help="held-out runs (default %(default)s)")
    p.add_argument("--seed", type=int, default=d["seed"],
                   help="campaign seed (columns, set points, events, run seeds; default %(default)s)")
    p.add_argument("--max-run-s", type=float, default=d["max_run_s"],
                   help="longest simulated run (s, default %(default)s)")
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
