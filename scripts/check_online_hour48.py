#!/usr/bin/env python3
"""mortality_online at hour 48 against the stay-level task (issue 36's consistency target).

The online prediction at hour 48 reads every event before 48:00; the stay-level model reads
the whole 48-hour window. For each (fold, seed) with both an online run folder and a
committed stay-level study record of the same model, this compares the test AUROC of the
hour-48 rows with the stay-level test AUROC on the same stays, and reports the mean
difference with a t interval over the pairs. Target: within 0.01.

Usage: scripts/check_online_hour48.py [ENTRY] [RUNS_DIR] [RECORDS_DIR]
       (defaults: grud, results/online/runs, results/runs; RUNS_DIR may also be a folder of
       run folders such as checkpoints/)
Writes markdown to stdout.
"""
import csv
import gzip
import math
import os
import statistics
import subprocess
import sys


def auroc(labels, probs):
    """Mann-Whitney AUROC with ties counted half."""
    pairs = sorted(zip(probs, labels))
    n_pos = sum(labels)
    n_neg = len(labels) - n_pos
    if n_pos == 0 or n_neg == 0:
        raise ValueError("AUROC needs both classes")
    rank_sum, i = 0.0, 0
    while i < len(pairs):
        j = i
        while j < len(pairs) and pairs[j][0] == pairs[i][0]:
            j += 1
        mid_rank = (i + j + 1) / 2.0  # ranks are 1-based
        rank_sum += mid_rank * sum(l for _, l in pairs[i:j])
        i = j
    return (rank_sum - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg)


def online_predictions(runs_dir, entry, fold, seed):
    """A run folder's predictions.csv (checkpoints/ layout), or the committed copy
    (results/online/runs/ layout: PROBLEM/ENTRY/foldK-seedS/predictions.csv.gz); None if neither."""
    for path in (os.path.join(runs_dir, f"mortality_online-{entry}-fold{fold}-seed{seed}", "predictions.csv"),
                 os.path.join(runs_dir, "mortality_online", entry, f"fold{fold}-seed{seed}", "predictions.csv.gz")):
        if os.path.exists(path):
            return path
    return None


def read_rows(path, want_time=None):
    """{record_id: (label, prob)} of a predictions.csv[.gz] (one task), at `want_time` if online."""
    with (gzip.open(path, "rt", newline="") if path.endswith(".gz") else open(path, newline="")) as f:
        reader = csv.DictReader(f)
        label_col = next(c for c in reader.fieldnames if c.startswith("label_"))
        prob_col = "prob_" + label_col[len("label_"):]
        out = {}
        for row in reader:
            if want_time is not None and abs(float(row["time"]) - want_time) > 1e-6:
                continue
            out[int(row["record_id"])] = (int(float(row[label_col])), float(row[prob_col]))
    return out


T_975 = {1: 12.71, 2: 4.30, 3: 3.18, 4: 2.78, 5: 2.57, 6: 2.45, 7: 2.36, 8: 2.31, 9: 2.26, 10: 2.23,
         11: 2.20, 12: 2.18, 13: 2.16, 14: 2.14, 15: 2.13, 16: 2.12, 17: 2.11, 18: 2.10, 19: 2.09}


def main():
    entry = sys.argv[1] if len(sys.argv) > 1 else "grud"
    runs_dir = sys.argv[2] if len(sys.argv) > 2 else "results/online/runs"
    records = sys.argv[3] if len(sys.argv) > 3 else "results/runs"
    rows = []
    for fold in range(5):
        for seed in range(3):
            online = online_predictions(runs_dir, entry, fold, seed)
            stay = os.path.join(records, "mortality", entry, f"fold{fold}-seed{seed}", "predictions.csv")
            if online is None or not os.path.exists(stay):
                continue
            at48, whole = read_rows(online, 48.0), read_rows(stay)
            if set(at48) != set(whole):
                sys.exit(f"{online} and {stay} hold different test stays ({len(at48)} and {len(whole)})")
            ids = sorted(whole)
            if any(at48[i][0] != whole[i][0] for i in ids):
                sys.exit(f"{online} and {stay} disagree on a stay's label")
            labels = [whole[i][0] for i in ids]
            a_online = auroc(labels, [at48[i][1] for i in ids])
            a_stay = auroc(labels, [whole[i][1] for i in ids])
            rows.append((fold, seed, len(ids), a_online, a_stay))
    if not rows:
        sys.exit(f"no (fold, seed) has both {runs_dir}/mortality_online-{entry}-foldK-seedS/ and {records}/mortality/{entry}/foldK-seedS/")
    diffs = [r[3] - r[4] for r in rows]
    mean = statistics.mean(diffs)
    half = T_975.get(len(diffs) - 1, 1.96) * statistics.stdev(diffs) / math.sqrt(len(diffs)) if len(diffs) > 1 else float("nan")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    print(f"# mortality_online at hour 48 against the stay-level task: {entry}\n")
    print(f"Made by `scripts/check_online_hour48.py {entry} {runs_dir} {records}` at {commit}: the online runs'")
    print("test AUROC over the hour-48 rows (events before 48:00) beside the committed stay-level study record")
    print("of the same model, fold and seed (the whole window), on the same test stays.\n")
    print("| fold | seed | test stays | online at 48 h | stay-level | difference |")
    print("|---|---|---|---|---|---|")
    for fold, seed, n, a, b in rows:
        print(f"| {fold} | {seed} | {n} | {a:.4f} | {b:.4f} | {a - b:+.4f} |")
    within = abs(mean) + (half if half == half else 0.0) <= 0.01
    print(f"\nMean difference over {len(rows)} pairs: {mean:+.4f} [{mean - half:+.4f}, {mean + half:+.4f}] (95% t interval);")
    print(f"mean AUROC online at 48 h {statistics.mean(r[3] for r in rows):.4f}, stay-level {statistics.mean(r[4] for r in rows):.4f}.")
    print(f"Target (within 0.01, interval included): {'met' if within else 'not met'}.")


if __name__ == "__main__":
    main()
