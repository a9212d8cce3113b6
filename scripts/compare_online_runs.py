#!/usr/bin/env python3
"""Paired comparison of two online entries' test AUROC (and AUPRC), run by run.

For each (fold, seed) that both entries trained (the same test stays and label rows: the
folds are the data's), the difference of the runs' test AUROC over all test label rows; the
mean difference with a 95% t interval over the pairs. This is the runs-level reading (the
stay-level study's secondary test); each run's numbers are its committed summary.json.

Usage: scripts/compare_online_runs.py PROBLEM ENTRY BASELINE [RUNS_DIR]
       (RUNS_DIR default results/online/runs: PROBLEM/ENTRY/fold{K}-seed{S}/summary.json)
Writes one markdown table row to stdout.
"""
import glob
import json
import math
import os
import statistics
import sys

from check_online_hour48 import T_975  # two-sided 95% t quantiles by degrees of freedom


def metrics(runs_dir, problem, entry):
    """(fold-seed name) -> (AUROC, AUPRC) of the first task over all test label rows."""
    out = {}
    for path in sorted(glob.glob(os.path.join(runs_dir, problem, entry, "fold*-seed*", "summary.json"))):
        summary = json.load(open(path))
        task = next(iter(summary["test"]["tasks"].values()))
        out[os.path.basename(os.path.dirname(path))] = (task["auroc"], task["auprc"])
    return out


def interval(diffs):
    mean = statistics.mean(diffs)
    if len(diffs) < 2:
        return mean, math.nan, math.nan
    half = T_975.get(len(diffs) - 1, 1.96) * statistics.stdev(diffs) / math.sqrt(len(diffs))
    return mean, mean - half, mean + half


def main(problem, entry, baseline, runs_dir="results/online/runs"):
    a, b = metrics(runs_dir, problem, entry), metrics(runs_dir, problem, baseline)
    pairs = sorted(set(a) & set(b))
    if not pairs:
        sys.exit(f"no (fold, seed) trained by both {entry} and {baseline} in {runs_dir}/{problem}")
    d_auroc = interval([a[k][0] - b[k][0] for k in pairs])
    d_auprc = interval([a[k][1] - b[k][1] for k in pairs])
    print(f"| {problem} | {entry} | {baseline} | {len(pairs)} | {d_auroc[0]:+.4f} [{d_auroc[1]:+.4f}, {d_auroc[2]:+.4f}] "
          f"| {d_auprc[0]:+.4f} [{d_auprc[1]:+.4f}, {d_auprc[2]:+.4f}] |")


if __name__ == "__main__":
    if len(sys.argv) not in (4, 5):
        sys.exit(__doc__)
    main(*sys.argv[1:])
