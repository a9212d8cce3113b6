#!/usr/bin/env python3
"""How far can blending the study's members go above the trees? (issue 24, part 2)

An upper bound, not a study row: for each family of members, the logits
`(1 - w) * logit p_trees + w * mean(logit p_member)` are scored on the study's 15
(fold, seed) test sets of the committed predictions (results/runs/PROBLEM/), for every w in
0, 0.05, ..., 1, and the family's row is its best w **chosen on the test folds**: no
fitted stack of these members can expect more. If the best row stays below the target
(+0.005 over `gbdt` with the paired interval above 0), weighting these members cannot
reach it, however the weight is fitted.

Members: the committed test predictions of gbdt (the seed of the row), grud, ode_grud and
ext_ode_grud (their own seed, or the mean of the three seeds' logits), and, when FEATURES
holds `odegrud features` tables (features-PROBLEM-fold<k>.csv), an L2 logistic regression on
them fitted here: quantile-normal transform and median fill fitted on split=train, missing
indicators, C chosen on split=val from a grid.

Usage (experiments/blend_ceiling/blend_ceiling.sh makes the venv and the feature tables):
  python experiments/blend_ceiling/blend_ceiling.py [FEATURES] [PROBLEM] > experiments/blend_ceiling/blend_ceiling_PROBLEM.md
"""
import os
import statistics
import sys

import numpy as np
import pandas as pd
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import roc_auc_score
from sklearn.preprocessing import QuantileTransformer, StandardScaler

import committed_predictions as cp
from committed_predictions import FOLDS, GRID, SEEDS

FEATURES = sys.argv[1] if len(sys.argv) > 1 else ""
PROBLEM = sys.argv[2] if len(sys.argv) > 2 else "mortality"


def logits(model: str, fold: int, seed: int) -> pd.DataFrame:
    return cp.logits(PROBLEM, model, fold, seed)


def labels(fold: int) -> pd.DataFrame:
    return cp.labels(PROBLEM, fold)


def mean_auroc(y: pd.DataFrame, z: pd.DataFrame) -> float:
    return float(np.mean([roc_auc_score(y[t], z.loc[y.index, t]) for t in y]))


def logistic_regression(fold: int) -> pd.DataFrame:
    """An L2 logistic regression per task on the fold's feature table; test-fold logits."""
    f = pd.read_csv(f"{FEATURES}/features-{PROBLEM}-fold{fold}.csv").set_index("record_id")
    ys = f[[c for c in f if c.startswith("label_")]].rename(columns=lambda c: c[len("label_"):])
    split = f["split"]
    x = f.drop(columns=["split", *[c for c in f if c.startswith("label_")]]).to_numpy(float)
    tr, va, te = (split == "train").to_numpy(), (split == "val").to_numpy(), (split == "test").to_numpy()
    missing = np.isnan(x)
    q = QuantileTransformer(n_quantiles=200, output_distribution="normal", random_state=0).fit(x[tr])
    xq = q.transform(x)
    fill = np.nan_to_num(np.nanmedian(xq[tr], axis=0))
    xq = np.where(np.isnan(xq), fill, xq)
    sometimes = (missing[tr].mean(0) > 0) & (missing[tr].mean(0) < 1)
    z = StandardScaler().fit(np.hstack([xq, missing[:, sometimes]])[tr]).transform(np.hstack([xq, missing[:, sometimes]]))
    out = {}
    for task in ys:
        y = ys[task].to_numpy()
        fits = [LogisticRegression(C=c, max_iter=5000).fit(z[tr], y[tr]) for c in (0.001, 0.003, 0.01, 0.03, 0.1)]
        best = max(fits, key=lambda m: roc_auc_score(y[va], m.decision_function(z[va])))
        out[task] = best.decision_function(z[te])
    return pd.DataFrame(out, index=f.index[te])


def families(fold: int, seed: int, lr: pd.DataFrame | None) -> dict:
    grud = [logits("grud", fold, s) for s in SEEDS]
    neural = [logits(m, fold, s) for m in ("grud", "ode_grud", "ext_ode_grud") for s in SEEDS]
    out = {
        "trees + GRU-D (the run's seed; what stack_grud weighs)": [grud[seed]],
        "trees + GRU-D, mean of its 3 seeds": grud,
        "trees + GRU-D, ODE-GRU-D, Extended ODE-GRU-D, 3 seeds each": neural,
    }
    if lr is not None:
        out["trees + logistic regression on the same features"] = [lr]
        out["trees + (logistic regression and GRU-D's 3 seeds, equal parts)"] = [lr, sum(grud) / len(grud)]
    return out


def main() -> None:
    use_lr = bool(FEATURES) and os.path.exists(f"{FEATURES}/features-{PROBLEM}-fold0.csv")
    diffs: dict[str, dict[float, list[float]]] = {}
    stack = []
    for fold in FOLDS:
        y = labels(fold)
        lr = logistic_regression(fold) if use_lr else None
        for seed in SEEDS:
            trees = logits("gbdt", fold, seed)
            base = mean_auroc(y, trees)
            stack.append(mean_auroc(y, logits("stack_grud", fold, seed)) - base)
            for name, members in families(fold, seed, lr).items():
                member = sum(m.loc[y.index] for m in members) / len(members)
                for w in GRID:
                    blend = (1 - w) * trees.loc[y.index] + w * member
                    diffs.setdefault(name, {}).setdefault(w, []).append(mean_auroc(y, blend) - base)

    def row(name: str, d: list[float], w: str) -> str:
        return f"| {name} | {w} | {cp.interval(d)} |"

    print(f"# Blending ceiling over the trees, {PROBLEM} (experiments/blend_ceiling/blend_ceiling.py)\n")
    print("Paired difference of mean test AUROC from `gbdt` over the 15 (fold, seed) test sets; 95% t interval over")
    print("the 5 folds' seed means.")
    print("Each family's weight w of the members' mean logit is **chosen on the test folds** (the")
    print("best of 0, 0.05, ..., 1): an upper bound for any stack of these members, not a result.")
    print("`stack_grud` (weight fitted on each validation split) is the fitted row for comparison.\n")
    print("| members | w (best on test) | difference from gbdt [95%] | test sets above gbdt |")
    print("|---|---|---|---|")
    print(row("stack_grud, as committed (w fitted on validation)", stack, "fitted"))
    for name, by_w in diffs.items():
        w = max(by_w, key=lambda w: statistics.mean(by_w[w]))
        print(row(name, by_w[w], f"{w:.2f}"))
    if not use_lr:
        print("\n(no feature tables given: the logistic-regression rows are left out)")


if __name__ == "__main__":
    main()
