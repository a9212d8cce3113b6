#!/usr/bin/env python3
"""Would stacking on out-of-fold predictions beat the trees? (issue 24, part 2) An estimate.

`stack_grud` fits its weight on each fold's validation split (about 440 records). Issue 24
also names stacking fitted on out-of-fold predictions, and a hybrid whose trees read the
neural model's output. Both are estimated here from the committed predictions alone
(results/runs/PROBLEM/), for each of the study's 15 (fold k, seed s) test sets:

- `oof weight`: the mix weight w of `w logit p_grud + (1 - w) logit p_gbdt`, fitted (grid 0,
  0.05, ..., 1, best AUROC) on the other four folds' test predictions of seed s: about 3200
  out-of-fold records instead of 440, then scored on fold k;
- `trees + grud logit`: LightGBM with the `gbdt` config's settings on the fold's feature table
  (`odegrud features`) plus one more feature, GRU-D's out-of-fold logit of each record (its
  own fold's committed test prediction of seed s), early stopping on the validation split;
- `trees + grud rank`: the same, with each fold model's logits replaced by their quantile
  among that model's own test records (the five GRU-D models' logits are on scales of their
  own, which a tree's thresholds would mix up; their ranks are not);
- `trees (python)`: the same LightGBM without that feature, the control (it should equal
  the committed `gbdt` runs: the same library, settings and feature values).

This is optimistic, not a result: the out-of-fold GRU-D predictions of the training records
come from models that were trained on fold k's labels too (a proper version would cross-fit
GRU-D inside each training split, 5 more GRU-D runs per test set). If even this estimate
stays below the target (+0.005 over `gbdt` with the paired interval above 0), building the
proper version cannot be expected to reach it.

Usage (experiments/blend_ceiling/blend_ceiling.sh makes the venv and the feature tables):
  experiments/blend_ceiling/blend_ceiling.sh PROBLEM oof_stack_estimate > experiments/blend_ceiling/oof_stack_estimate_PROBLEM.md
  python experiments/blend_ceiling/oof_stack_estimate.py FEATURES [PROBLEM]   (FEATURES: features-PROBLEM-fold<k>.csv)
"""
import statistics
import sys

import lightgbm as lgb
import numpy as np
import pandas as pd
from sklearn.metrics import roc_auc_score

from committed_predictions import FOLDS, GRID, SEEDS, interval, labels, logits

FEATURES = sys.argv[1]
PROBLEM = sys.argv[2] if len(sys.argv) > 2 else "mortality"
PARAMS = dict(objective="binary", learning_rate=0.03, num_leaves=15, max_depth=4, min_data_in_leaf=20,
              min_sum_hessian_in_leaf=3.0, feature_fraction=0.6, bagging_fraction=0.8, bagging_freq=1,
              lambda_l2=0.0, metric="auc", num_threads=1, deterministic=True, verbose=-1)


def oof_logits(model: str, seed: int, task: str) -> pd.Series:
    """Every record's logit from the fold model that held it out (seed `seed`)."""
    return pd.concat([logits(PROBLEM, model, k, seed)[task] for k in FOLDS])


def oof_ranks(model: str, seed: int, task: str) -> pd.Series:
    """As `oof_logits`, each fold model's logits as their quantile among its own test records."""
    return pd.concat([logits(PROBLEM, model, k, seed)[task].rank(pct=True) for k in FOLDS])


def oof_labels(task: str) -> pd.Series:
    return pd.concat([labels(PROBLEM, k)[task] for k in FOLDS])


def fit_weight(zn, zt, y) -> float:
    """The grid weight with the best AUROC; ties to the one nearest 0.5 (as the trainer)."""
    best = None
    for w in GRID:
        s = roc_auc_score(y, w * zn + (1 - w) * zt)
        if best is None or s > best[1] + 1e-12 or (abs(s - best[1]) <= 1e-12 and abs(w - 0.5) < abs(best[0] - 0.5)):
            best = (w, s)
    return best[0]


def trees(table: pd.DataFrame, task: str, seed: int, extra: pd.Series | None) -> pd.Series:
    """LightGBM trained on split=train, stopped on split=val, test-fold probabilities."""
    x = table.drop(columns=[c for c in table if c == "split" or c.startswith("label_")])
    if extra is not None:
        x = pd.concat([x, extra.loc[x.index].rename("grud_logit")], axis=1)
    y = table[f"label_{task}"]
    tr, va, te = (table["split"] == s for s in ("train", "val", "test"))
    params = dict(PARAMS, seed=seed)
    dtrain = lgb.Dataset(x[tr].astype(np.float32), y[tr], params=params)
    dval = lgb.Dataset(x[va].astype(np.float32), y[va], reference=dtrain, params=params)
    booster = lgb.train(params, dtrain, num_boost_round=1000, valid_sets=[dval],
                        callbacks=[lgb.early_stopping(50, verbose=False)])
    return pd.Series(booster.predict(x[te].astype(np.float32), num_iteration=booster.best_iteration), index=x[te].index)


def main():
    names = list(labels(PROBLEM, 0).columns)
    rows = {name: [] for name in ("stack_grud (committed, validation weight)", "oof weight", "trees (python)", "trees + grud logit", "trees + grud rank")}
    weights = []
    for k in FOLDS:
        table = pd.read_csv(f"{FEATURES}/features-{PROBLEM}-fold{k}.csv").set_index("record_id")
        y_fold = labels(PROBLEM, k)
        for s in SEEDS:
            gbdt, grud, stack = (logits(PROBLEM, m, k, s) for m in ("gbdt", "grud", "stack_grud"))
            scores = {name: [] for name in rows}
            base = []
            for t in names:
                y = y_fold[t]
                zn, zt = grud.loc[y.index, t], gbdt.loc[y.index, t]
                base.append(roc_auc_score(y, zt))
                scores["stack_grud (committed, validation weight)"].append(roc_auc_score(y, stack.loc[y.index, t]))
                zn_all, zt_all, y_all = oof_logits("grud", s, t), oof_logits("gbdt", s, t), oof_labels(t)
                others = ~zn_all.index.isin(y.index)
                w = fit_weight(zn_all[others], zt_all[others], y_all[others])
                weights.append(w)
                scores["oof weight"].append(roc_auc_score(y, w * zn + (1 - w) * zt))
                scores["trees (python)"].append(roc_auc_score(y, trees(table, t, s, None).loc[y.index]))
                scores["trees + grud logit"].append(roc_auc_score(y, trees(table, t, s, zn_all).loc[y.index]))
                scores["trees + grud rank"].append(roc_auc_score(y, trees(table, t, s, oof_ranks("grud", s, t)).loc[y.index]))
            for name in rows:
                rows[name].append(float(np.mean(scores[name]) - np.mean(base)))
            print(f"fold {k} seed {s}: " + ", ".join(f"{n} {rows[n][-1]:+.4f}" for n in rows), file=sys.stderr)
    print(f"# Stacking on out-of-fold predictions, {PROBLEM}: an optimistic estimate (experiments/blend_ceiling/oof_stack_estimate.py)\n")
    print("Paired difference of mean test AUROC from the committed `gbdt` runs over the 15 (fold, seed) test sets;")
    print("95% t interval over the 5 folds' seed means. The script's docstring says what each row is and why")
    print("the estimates are optimistic (the training records' GRU-D predictions come from models that saw the test fold).\n")
    print("| stack | difference from gbdt [95%] | test sets above gbdt |")
    print("|---|---|---|")
    for name, diffs in rows.items():
        print(f"| {name} | {interval(diffs)} |")
    print(f"\nOut-of-fold weights w of GRU-D: mean {statistics.mean(weights):.3f}, range {min(weights):.2f} to {max(weights):.2f}.")


if __name__ == "__main__":
    main()
