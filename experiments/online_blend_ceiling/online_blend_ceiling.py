#!/usr/bin/env python3
"""How far any mix of a sequence model with the online trees could go above the trees
alone: an upper bound, the weight chosen on the test rows themselves.

For each (fold, seed) that both entries trained, every test label row's logits are mixed
as the stack mixes them (w * logit p_model + (1 - w) * logit p_trees, w on the stack's
grid 0, 0.05, ..., 1) and the AUROC over the run's test rows is taken at the best w for
that run (the oracle; a stack fits w on validation rows instead, so it can only do worse on
average). Prints the mean over runs of (oracle mix - trees) with a 95% t interval, and the
same for the one w that is best over all runs. Pure Python (no numpy).

Usage: experiments/online_blend_ceiling/online_blend_ceiling.py PROBLEM ENTRY [TREES] [RUNS_DIR]
       (TREES default gbdt; RUNS_DIR default results/online/runs)
"""
import csv
import glob
import gzip
import math
import os
import statistics
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "scripts"))
from check_online_hour48 import T_975  # noqa: E402
from pooled_online_auroc import auroc  # noqa: E402

GRID = [i / 20 for i in range(21)]


def rows(path):
    with gzip.open(path, "rt") as f:
        r = csv.reader(f)
        next(r)
        return {(row[0], row[2]): (int(row[3]), float(row[4])) for row in r}


def logit(p):
    p = min(max(p, 1e-12), 1 - 1e-12)
    return math.log(p / (1 - p))


def main():
    problem, entry = sys.argv[1], sys.argv[2]
    trees = sys.argv[3] if len(sys.argv) > 3 else "gbdt"
    runs_dir = sys.argv[4] if len(sys.argv) > 4 else "results/online/runs"
    per_run = {}
    for path in sorted(glob.glob(os.path.join(runs_dir, problem, entry, "fold*-seed*", "predictions.csv.gz"))):
        name = os.path.basename(os.path.dirname(path))
        other = os.path.join(runs_dir, problem, trees, name, "predictions.csv.gz")
        if not os.path.exists(other):
            continue
        a, b = rows(path), rows(other)
        if a.keys() != b.keys():
            sys.exit(f"{name}: the two runs' test rows differ")
        keys = sorted(a)
        y = [a[k][0] for k in keys]
        la, lb = [logit(a[k][1]) for k in keys], [logit(b[k][1]) for k in keys]
        per_run[name] = [auroc(y, [w * u + (1 - w) * v for u, v in zip(la, lb)]) for w in GRID]
    if len(per_run) < 2:
        sys.exit(f"fewer than two (fold, seed) pairs of {entry} and {trees} in {runs_dir}/{problem}")
    n = len(per_run)

    def interval(diffs):
        m, s = statistics.mean(diffs), statistics.stdev(diffs)
        h = T_975[len(diffs) - 1] * s / math.sqrt(len(diffs))
        return f"{m:+.4f} [{m - h:+.4f}, {m + h:+.4f}]"

    oracle = [max(scores) - scores[0] for scores in per_run.values()]
    best_w = max(range(len(GRID)), key=lambda i: sum(s[i] for s in per_run.values()))
    common = [s[best_w] - s[0] for s in per_run.values()]
    weights = [GRID[max(range(len(GRID)), key=lambda i: s[i])] for s in per_run.values()]
    print(f"| {problem} | {entry} + {trees} | {n} | {interval(oracle)} | {GRID[best_w]:.2f}: {interval(common)} | {min(weights):.2f}-{max(weights):.2f} |")


if __name__ == "__main__":
    main()
