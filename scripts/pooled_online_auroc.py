#!/usr/bin/env python3
"""Pooled test AUROC and AUPRC of an online entry: over every test label row of its five
folds (YAIB's convention, and experiments/online_trees/online_trees.py's), per seed, then the
mean over seeds; plus, for an onset task, the mean share of onsets alarmed (each run's
summary.json `online.onset_alarms`, alarmed / onsets). Pure Python (no numpy): mid-rank AUROC, AUPRC as the mean
precision at the positives, as online_trees.py computes them.

Usage: scripts/pooled_online_auroc.py PROBLEM ENTRY [RUNS_DIR]
       (RUNS_DIR default results/online/runs: PROBLEM/ENTRY/fold{K}-seed{S}/predictions.csv.gz)
Writes one markdown table row to stdout.
"""
import csv
import glob
import gzip
import json
import os
import sys


def auroc(y, p):
    order = sorted(range(len(p)), key=lambda i: p[i])
    ranks = [0.0] * len(p)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and p[order[j + 1]] == p[order[i]]:
            j += 1
        mid = (i + j) / 2.0 + 1.0
        for k in range(i, j + 1):
            ranks[order[k]] = mid
        i = j + 1
    n_pos = sum(y)
    n_neg = len(y) - n_pos
    return (sum(r for r, t in zip(ranks, y) if t) - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg)


def auprc(y, p):
    order = sorted(range(len(p)), key=lambda i: -p[i])
    tp, total = 0, 0.0
    for n, i in enumerate(order, 1):
        if y[i]:
            tp += 1
            total += tp / n
    return total / sum(y)


def main(problem, entry, runs_dir="results/online/runs"):
    by_seed = {}
    alarms = []
    for path in sorted(glob.glob(os.path.join(runs_dir, problem, entry, "fold*-seed*", "predictions.csv.gz"))):
        seed = os.path.basename(os.path.dirname(path)).split("-seed")[1]
        with gzip.open(path, "rt", newline="") as f:
            rows = list(csv.reader(f))
        header, body = rows[0], rows[1:]
        label, prob = header.index(next(h for h in header if h.startswith("label_"))), header.index(next(h for h in header if h.startswith("prob_")))
        ys, ps, folds = by_seed.setdefault(seed, ([], [], set()))
        ys.extend(int(float(r[label])) for r in body)
        ps.extend(float(r[prob]) for r in body)
        folds.add(os.path.basename(os.path.dirname(path)).split("-")[0])
        summary = json.load(open(os.path.join(os.path.dirname(path), "summary.json")))
        a = (summary.get("online") or {}).get("onset_alarms")
        if a and a.get("onsets"):
            alarms.append(a["alarmed"] / a["onsets"])
    if not by_seed:
        sys.exit(f"no {runs_dir}/{problem}/{entry}/fold*-seed*/predictions.csv.gz")
    scores = {s: (auroc(y, p), auprc(y, p), len(y), sum(y), len(f)) for s, (y, p, f) in by_seed.items()}
    mean = lambda xs: sum(xs) / len(xs)
    per_seed = ", ".join(f"seed {s}: {a:.4f} ({f} folds, {n} rows, {pos} positive)" for s, (a, _, n, pos, f) in sorted(scores.items()))
    share = f"{100 * mean(alarms):.1f}%" if alarms else "-"
    print(f"| {problem} | {entry} | {mean([v[0] for v in scores.values()]):.4f} | {mean([v[1] for v in scores.values()]):.4f} | {share} | {per_seed} |")


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    main(*sys.argv[1:])
