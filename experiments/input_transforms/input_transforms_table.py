#!/usr/bin/env python3
"""The paired table of experiments/input_transforms/input_transforms.sh: GRU-D on z-scored values against GRU-D on
transformed values, the same 15 (fold, seed) runs; with --title and --baseline, any variants of
one row against the row (experiments/residual_lr/residual_lr.sh).

    experiments/input_transforms/input_transforms_table.py [--title T] [--baseline NAME] PLAIN_RUNS NAME=RUNS...
"""
import argparse
import glob
import os
import json
import math
import statistics
import sys

T4 = 2.776  # two-sided 95% t quantile, 4 degrees of freedom: the interval is over the 5 folds' seed means
METRICS = (("validation", lambda s: s["best_val_auroc"]), ("test", lambda s: s["test"]["mean_auroc"]))


def runs(folder):
    out = {}
    for f in glob.glob(f"{folder}/*/summary.json"):
        s = json.load(open(f))
        # A stack's run is one "epoch"; its neural member's folder, where kept, has the epochs.
        member = os.path.join(os.path.dirname(f), "neural", "summary.json")
        s["epoch_of_best"] = json.load(open(member))["best_epoch"] if os.path.isfile(member) else (None if s["model"].startswith(("stack_", "residual_")) else s["best_epoch"])
        out[(s["fold"], s["seed"])] = s
    return out


def mean_best_epoch(r):
    epochs = [s["epoch_of_best"] for s in r.values()]
    return "—" if None in epochs else f"{statistics.mean(epochs):.1f}"


def paired(plain, other, get):
    keys = sorted(set(plain) & set(other))
    d = [get(other[k]) - get(plain[k]) for k in keys]
    per_fold = [statistics.mean(x for k, x in zip(keys, d) if k[0] == f) for f in sorted({k[0] for k in keys})]
    m, half = statistics.mean(d), T4 * statistics.stdev(per_fold) / math.sqrt(len(per_fold))
    return f"{statistics.mean(get(other[k]) for k in keys):.4f} ({m:+.4f} [{m - half:+.4f}, {m + half:+.4f}], {sum(x > 0 for x in d)}/{len(d)} better)"


def main(plain_dir, variants, title, baseline, row_label):
    plain = runs(plain_dir)
    named = [(v.split("=", 1)[0], runs(v.split("=", 1)[1])) for v in variants]
    commits = sorted({s["git_commit"][:7] for r in [plain, *(r for _, r in named)] for s in r.values()})
    short = baseline.split(" (")[0]
    print(f"# {title}\n")
    print(f"{len(plain)} (fold, seed) runs per row, trained at {', '.join(commits)}. Each cell: mean AUROC (paired")
    print(f"difference from {short} [95% t interval over the folds' seed means], runs better than {short}).")
    print("Validation is the best epoch's, what selection sees.\n")
    print(f"| {row_label} | validation AUROC | test AUROC | best epoch (mean) |")
    print("|---|---|---|---|")
    cells = [f"{statistics.mean(get(s) for s in plain.values()):.4f}" for _, get in METRICS]
    print(f"| {baseline} | {cells[0]} | {cells[1]} | {mean_best_epoch(plain)} |")
    for name, other in named:
        cells = [paired(plain, other, get) for _, get in METRICS]
        print(f"| {name} | {cells[0]} | {cells[1]} | {mean_best_epoch(other)} |")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--title", default="GRU-D on transformed inputs, mortality (experiments/input_transforms/input_transforms.sh)")
    parser.add_argument("--baseline", default="z-scores (the study's GRU-D inputs)")
    parser.add_argument("--row-label", default="inputs", help="the heading of the rows' column")
    parser.add_argument("plain")
    parser.add_argument("variants", nargs="*")
    args = parser.parse_args()
    main(args.plain, args.variants, args.title, args.baseline, args.row_label)
