"""The study's committed test predictions (results/runs/PROBLEM/) as the blending analyses read
them, and the interval they report: shared by experiments/blend_ceiling/blend_ceiling.py and
experiments/blend_ceiling/oof_stack_estimate.py."""
import functools
import math
import os
import statistics

import numpy as np
import pandas as pd

FOLDS, SEEDS = range(5), range(3)
GRID = [i / 20 for i in range(21)]
# Two-sided 95% t quantile with 4 degrees of freedom: the interval is over the 5 folds'
# seed-mean differences (the 3 seeds of a fold share its test set, so they are not 15
# independent draws).
T4 = 2.776


def runs(problem: str) -> str:
    return os.path.join(os.path.dirname(__file__), "..", "..", "results", "runs", problem)


@functools.lru_cache(maxsize=None)
def logits(problem: str, model: str, fold: int, seed: int) -> pd.DataFrame:
    """Test-fold logits per task (columns), indexed by record id (read once; do not modify)."""
    df = pd.read_csv(f"{runs(problem)}/{model}/fold{fold}-seed{seed}/predictions.csv").set_index("record_id")
    p = df[[c for c in df if c.startswith("prob_")]].clip(1e-12, 1 - 1e-12)
    return np.log(p / (1 - p)).rename(columns=lambda c: c[len("prob_"):])


def labels(problem: str, fold: int) -> pd.DataFrame:
    """The test fold's labels per task (columns), indexed by record id."""
    df = pd.read_csv(f"{runs(problem)}/gbdt/fold{fold}-seed0/predictions.csv").set_index("record_id")
    return df[[c for c in df if c.startswith("label_")]].rename(columns=lambda c: c[len("label_"):])


def interval(d: list) -> str:
    """`mean [lo, hi] | above/n` of the 15 differences `d`, fold-major (3 seeds a fold)."""
    per_fold = [statistics.mean(d[3 * f : 3 * f + 3]) for f in range(len(d) // 3)]
    m, half = statistics.mean(d), T4 * statistics.stdev(per_fold) / math.sqrt(len(per_fold))
    return f"{m:+.4f} [{m - half:+.4f}, {m + half:+.4f}] | {sum(x > 0 for x in d)}/{len(d)}"
