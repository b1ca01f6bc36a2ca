"""``rigloop train``: train and evaluate the on-bit classifiers."""
from __future__ import annotations

from pathlib import Path
import argparse
import json
import sys

from rigloop.classifier import train
from rigloop.classifier.train import FOREST_DEFAULT, InputError, SEED, TASKS, TrainSettings, run_train


def _human(rep):
    d = rep["dataset"]
    print(f"{d['path']}: {d['n_windows']} windows, {d['n_runs']['train']} training runs, "
          f"{d['n_runs']['test']} held-out runs, {d['n_features']} features")
    for task in TASKS:
        if task not in rep:
            continue
        r = rep[task]
        print(f"{task}: {r['model']} on {r['feature_set']} ({r['n_features']} features), "
              f"test accuracy {r['accuracy']:.4f}, macro-F1 {r['macro_f1']:.4f}")
        if task == "formation":
            print(f"  {r['decision']}")
            print(f"  within +-{r['boundary_s']:g} s of a boundary: accuracy {r['boundary_accuracy']} over "
                  f"{r['boundary_n_windows']} windows; latency median {r['latency_s_median']} s, p95 "
                  f"{r['latency_s_p95']} s, {r['n_missed']} of {r['n_changes']} changes missed")
        print("  recall: " + ", ".join(f"{k} {v}" for k, v in r["per_class_recall"].items()))
        cv = rep["cv"][task]
        for c in cv["candidates"]:
            print(f"  cv {c['model']}/{c['features']}: macro-F1 {c['mean'].get('macro_f1')}")
    for q in rep["require"]:
        print(f"{'ok  ' if q['ok'] else 'FAIL'} {q['require']} (got {q['value']})")
    if rep.get("out"):
        print(f"wrote {rep['out']['dir']}: {', '.join(rep['out']['files'])}")


def add_subparser(sub):
    p = sub.add_parser(
        "train", help="train and evaluate the on-bit formation and dysfunction classifiers (split by run)",
        description=train.__doc__.split("\n\n")[0] + "\n\nexamples:\n"
        "  rigloop train --json                                  the default campaign, forest on all features\n"
        "  rigloop train runs/ds --model all --features all,dynamic,topk:20 --cv 5 --out runs/model\n"
        "  rigloop train lab.csv --task formation --model tree --features topk:12:perm --smooth 3\n"
        "  rigloop train runs/ds --require 'formation.accuracy>=0.97' --require 'dysfunction.macro_f1>=0.9'\n"
        "  rigloop train runs/ds --out runs/model --plot --export firmware_models/",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset", nargs="?", default=None, metavar="DATASET",
                   help="dataset directory (windows.parquet + meta.json), .parquet or .csv; "
                        "omitted: the default campaign")
    p.add_argument("--model", default="forest", help="forest|tree|mlp|lda|logreg|all, or a comma list "
                   "(candidates chosen by grouped CV; default forest)")
    p.add_argument("--features", default="all", help="all|dynamic|topk:K|topk:K:perm, or a comma list "
                   "(default all)")
    p.add_argument("--task", choices=["formation", "dysfunction", "both", "severity", "all"], default="both",
                   help="both = formation + dysfunction; all adds severity (default both)")
    p.add_argument("--cv", type=int, default=5, help="grouped CV folds over the training runs (default 5; "
                   "< 2: none, single candidate only)")
    p.add_argument("--boundary-s", type=float, default=1.0, help="boundary accuracy within +-N s of a "
                   "formation change (default 1.0)")
    p.add_argument("--smooth", type=int, default=1, help="causal majority vote over the last N formation "
                   "decisions of a run (default 1: none); the top-level formation metrics are the smoothed ones "
                   "when N > 1")
    p.add_argument("--stable", type=int, default=1, help="a change counts as detected when N consecutive "
                   "decisions equal the new formation (default 1)")
    p.add_argument("--trees", type=int, default=FOREST_DEFAULT["n_estimators"], help="forest: number of trees "
                   "(default %(default)s; the exported tables grow with trees x 2**depth)")
    p.add_argument("--depth", type=int, default=FOREST_DEFAULT["max_depth"], help="forest: maximum depth (default %(default)s)")
    p.add_argument("--max-features", default=str(FOREST_DEFAULT["max_features"]), help="forest: features tried per split, "
                   "'sqrt' or a fraction in (0, 1] (default %(default)s)")
    p.add_argument("--min-leaf", type=int, default=FOREST_DEFAULT["min_samples_leaf"], help="forest: minimum windows "
                   "per leaf (default %(default)s; larger leaves, smaller tables)")
    p.add_argument("--seed", type=int, default=SEED, help="random_state of models and folds (default 0)")
    p.add_argument("--no-sev-features", action="store_true", help="do not use the firmware severities sev_* "
                   "as dysfunction/severity features (never used for formation)")
    p.add_argument("--out", type=Path, default=None, help="write model_<task>.joblib, confusion_<task>.png "
                   "and report.json here")
    p.add_argument("--plot", action="store_true", help="also a timeline of the test runs' formation "
                   "(truth, raw, smoothed) into --out")
    p.add_argument("--export", type=Path, default=None, metavar="DIR", help="export the formation and "
                   "dysfunction models for the firmware (rigloop.classifier.export): DIR/tx_model_<task>.bin")
    p.add_argument("--require", action="append", default=[], metavar="KEY>=X",
                   help="exit 1 unless the report meets it, e.g. 'formation.accuracy>=0.97' (quote it in a shell; "
                        "repeatable)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=_do_train)


def settings_from(args) -> TrainSettings:
    """The command line's options as ``TrainSettings``."""
    return TrainSettings(
        dataset=args.dataset, model=args.model, features=args.features, task=args.task, cv=args.cv,
        boundary_s=args.boundary_s, smooth=args.smooth, stable=args.stable, trees=args.trees, depth=args.depth,
        max_features=args.max_features, min_leaf=args.min_leaf, seed=args.seed,
        sev_features=not args.no_sev_features, out=args.out, plot=args.plot, export=args.export,
        require=list(args.require or []))


def _do_train(args) -> int:
    def log(msg):
        if not args.quiet:
            print(f"rigloop train: {msg}", file=sys.stderr, flush=True)
    try:
        rep, code = run_train(settings_from(args), log)
    except InputError as e:
        print(f"rigloop train: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(rep))
    else:
        _human(rep)
    return code
