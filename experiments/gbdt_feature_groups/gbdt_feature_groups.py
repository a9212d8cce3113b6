#!/usr/bin/env python3
"""Why do the trees win? LightGBM (odegrud's gbdt settings) on groups of odegrud's summary
features, on the study's folds: which statistics carry the trees' advantage over GRU-D.

Reads the feature tables `odegrud features` wrote (scripts/gbdt_reference.sh leaves them in
/tmp/gbdt_reference/features-<problem>-fold<k>.csv) and the resolved config of one of
odegrud's gbdt runs for the parameters; trains on split=train, stops early on split=val
(AUC, the config's patience), scores split=test. Exploration, not a study row: every group
is scored on the test folds, so no choice is made from these numbers.

Usage (after scripts/gbdt_reference.sh PROBLEM, which makes the venv and the tables):
  .venv-gbdt/bin/python experiments/gbdt_feature_groups/gbdt_feature_groups.py [DIR] [PROBLEM] > experiments/gbdt_feature_groups/gbdt_feature_groups_PROBLEM.md
"""
import sys, time
import numpy as np, pandas as pd, lightgbm as lgb, yaml
from sklearn.metrics import roc_auc_score

DIR = sys.argv[1] if len(sys.argv) > 1 else "/tmp/gbdt_reference"
PROBLEM = sys.argv[2] if len(sys.argv) > 2 else "mortality"
cfg = yaml.safe_load(open(f"{DIR}/{PROBLEM}-gbdt-fold0-seed0/config.yaml"))
model = {k: v for k, v in cfg["model"].items() if k != "kind"}
rounds, patience = model.pop("num_iterations"), model.pop("early_stopping_rounds")
params = dict(model, objective="binary", metric="auc", seed=0, deterministic=True, force_row_wise=True, num_threads=1, verbosity=-1)

SERIES = ["count", "first", "last", "min", "max", "mean", "std", "last_hours"]
STAY = ["steps", "observations", "span_hours"]

def stat(c):
    return c.rsplit(".", 1)[1] if "." in c else ("stay" if c in STAY else "static")

GROUPS = {
    "all features": lambda s: True,
    "without the missingness features (count, last_hours, steps, observations, span)": lambda s: s not in ("count", "last_hours", "stay"),
    "missingness only (count, last_hours, the stay's 3) + statics": lambda s: s in ("count", "last_hours", "stay", "static"),
    "last value only + statics (what GRU-D's imputation carries)": lambda s: s in ("last", "static"),
    "first and last + statics": lambda s: s in ("first", "last", "static"),
    "min and max + statics (the window's extremes)": lambda s: s in ("min", "max", "static"),
    "mean and std + statics": lambda s: s in ("mean", "std", "static"),
}

rows = []
t0 = time.time()
for k in range(5):
    df = pd.read_csv(f"{DIR}/features-{PROBLEM}-fold{k}.csv")
    labels = [c for c in df.columns if c.startswith("label_")]
    feats = [c for c in df.columns[2 + len(labels):]]
    for name, keep in GROUPS.items():
        cols = [c for c in feats if keep(stat(c))]
        x = df[cols].to_numpy(np.float32)
        aucs = []
        for lab in labels:
            y = df[lab].to_numpy(np.float32)
            tr, va, te = (df.split == s for s in ("train", "val", "test"))
            dtr = lgb.Dataset(x[tr], y[tr], params=params)
            dva = lgb.Dataset(x[va], y[va], reference=dtr, params=params)
            b = lgb.train(params, dtr, rounds, valid_sets=[dva], callbacks=[lgb.early_stopping(patience, first_metric_only=True, verbose=False)])
            aucs.append(roc_auc_score(y[te], b.predict(x[te], num_iteration=b.best_iteration)))
        rows.append((name, k, len(cols), float(np.mean(aucs))))

r = pd.DataFrame(rows, columns=["group", "fold", "features", "auroc"])
allf = r[r.group == "all features"].set_index("fold").auroc
print(f"# Which summary features carry the trees ({PROBLEM}, 5 folds, seed 0)\n")
print(f"`experiments/gbdt_feature_groups/gbdt_feature_groups.py {DIR} {PROBLEM}` on the feature tables of `odegrud features` (LightGBM 4.7.0, odegrud's gbdt "
      f"settings, train split, early stopping on val, test AUROC{' mean over the 4 tasks' if PROBLEM == 'multitask' else ''}; {time.time() - t0:.0f} s). "
      "Exploration: every group is scored on the test folds, so nothing is chosen by it.\n")
print("| feature group | features | mean test AUROC | difference from all (mean over folds) | folds 0-4 |")
print("|---|---|---|---|---|")
for name in GROUPS:
    g = r[r.group == name].set_index("fold")
    d = (g.auroc - allf).mean()
    print(f"| {name} | {g.features.iloc[0]} | {g.auroc.mean():.4f} | {d:+.4f} | {' '.join(f'{v:.4f}' for v in g.auroc)} |")
