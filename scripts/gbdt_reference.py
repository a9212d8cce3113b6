#!/usr/bin/env python3
"""Reference check of odegrud's GBDT (LightGBM 4.7.0 through its C API (lightgbm3-sys;
prediction through lightgbm3)) against Python's lightgbm 4.7.0 and an untuned XGBoost; called
by scripts/gbdt_reference.sh, which makes the venv (lightgbm==4.7.0 xgboost==3.2.0 numpy
pandas scikit-learn pyyaml).

    gbdt_reference.py --problem P --seed S --md OUT.md [--tol 0.005] [--dtype float32]
                      [--commit C] [--command CMD]
                      --case FOLD RUN_DIR FEATURES_CSV [--case ...]

Per case (a fold) and per task (`label_<task>` columns; one booster per task):
  * RUN_DIR/config.yaml: the resolved config; every `model:` key but `kind` goes to LightGBM
    unchanged (null values are left out, as lightgbm leaves out None), plus objective=binary,
    metric=auc, seed=training.seed, deterministic=true, force_row_wise=true,
    num_threads=training.threads, verbosity=-1;
  * FEATURES_CSV: `record_id,split,label_<task>...,<features...>` as `odegrud features`
    writes it; split is train/val/test, empty fields are NaN; the rows of each split are
    used in file order (LightGBM's bagging and histogram sums see row order);
  * Python LightGBM: lgb.train on split=train for num_iterations rounds, early stopping on
    split=val (lgb.early_stopping(early_stopping_rounds, first_metric_only=True), AUC),
    split=test predicted with the best iteration;
  * odegrud: RUN_DIR/predictions.csv (`prob_<task>` per record_id) and the test AUROC of
    RUN_DIR/summary.json (`test.tasks.<task>.auroc`); compared per record (max |dp|) and by
    AUROC (scikit-learn's roc_auc_score on the Python side); the trees it kept per task are
    summary.json's `boosting_rounds` (a list in task order), shown beside Python's best
    iteration;
  * XGBoost: 400 trees, max_depth 4, learning_rate 0.03, subsample 0.8, colsample_bytree
    0.6, min_child_weight 3, tree_method hist, missing NaN, seed S, trained on every
    non-test record (train + val), scored on the test split.
Writes a markdown table (per fold and task, then means) to --md with a header naming the
command, date, versions and commit, prints it and the verdict, and exits 1 when any fold's
(and task's) odegrud and Python test AUROC differ by more than --tol, 2 on bad inputs.
"""
import argparse
import datetime
import json
import math
import os
import platform
import sys

import lightgbm as lgb
import numpy as np
import pandas as pd
import sklearn
import xgboost as xgb
import yaml
from sklearn.metrics import roc_auc_score

XGB_SETTINGS = dict(n_estimators=400, max_depth=4, learning_rate=0.03, subsample=0.8,
                    colsample_bytree=0.6, min_child_weight=3, tree_method="hist")


class InputError(Exception):
    """A file that is not what odegrud should have written (exit status 2)."""


def aliases(name):
    """LightGBM's names for one parameter (main name first in the set's meaning)."""
    return set(lgb.basic._ConfigAliases.get(name)) | {name}


def lightgbm_params(config, where):
    """The parameters odegrud hands LightGBM: `model:` minus `kind`, plus the fixed ones."""
    model = config.get("model")
    if not isinstance(model, dict) or model.get("kind") != "gbdt":
        raise InputError(f"{where}: model.kind is {None if not isinstance(model, dict) else model.get('kind')!r}, not 'gbdt'")
    training = config.get("training") or {}
    for key in ("seed", "threads"):
        if not isinstance(training.get(key), int):
            raise InputError(f"{where}: training.{key} is {training.get(key)!r}, expected an integer")
    params, left_out = {}, []
    for key, value in model.items():
        if key == "kind":
            continue
        if value is None:
            left_out.append(key)
            continue
        if isinstance(value, (dict, list)):
            raise InputError(f"{where}: model.{key} = {value!r}: a LightGBM parameter must be a scalar")
        params[key] = value
    fixed = dict(objective="binary", metric="auc", seed=training["seed"], deterministic=True,
                 force_row_wise=True, num_threads=training["threads"], verbosity=-1)
    for key, value in fixed.items():
        clash = [k for k in params if k in aliases(key)]
        if any(params[k] != value for k in clash):
            raise InputError(f"{where}: model.{clash[0]} = {params[clash[0]]!r}, but odegrud sets {key}={value!r}")
        for k in clash:
            del params[k]
        params[key] = value
    return params, left_out


def split_rounds(params):
    """(params for lgb.train, num_iterations, early_stopping_rounds or None)."""
    params = dict(params)
    n_iter = [params.pop(k) for k in list(params) if k in aliases("num_iterations")]
    stop = [params.pop(k) for k in list(params) if k in aliases("early_stopping_round")]
    if len(set(n_iter)) > 1 or len(set(stop)) > 1:
        raise InputError(f"conflicting aliases: num_iterations {n_iter}, early_stopping_rounds {stop}")
    n_iter = int(n_iter[0]) if n_iter else 100  # LightGBM's default
    stop = int(stop[0]) if stop and int(stop[0]) > 0 else None
    return params, n_iter, stop


def read_features(path, dtype):
    df = pd.read_csv(path)
    cols = list(df.columns)
    if cols[:2] != ["record_id", "split"]:
        raise InputError(f"{path}: header starts {cols[:2]}, expected record_id,split")
    n_labels = 0
    while 2 + n_labels < len(cols) and cols[2 + n_labels].startswith("label_"):
        n_labels += 1
    labels, features = cols[2:2 + n_labels], cols[2 + n_labels:]
    if not labels or not features:
        raise InputError(f"{path}: {len(labels)} label_ column(s) and {len(features)} feature column(s) after record_id,split")
    stray = [c for c in features if c.startswith("label_")]
    if stray:
        raise InputError(f"{path}: label columns {stray} after the first feature column")
    bad = sorted(set(df["split"]) - {"train", "val", "test"})
    if bad:
        raise InputError(f"{path}: split values {bad}, expected train / val / test")
    for c in features + labels:
        if not pd.api.types.is_numeric_dtype(df[c]):
            raise InputError(f"{path}: column {c} is not numeric (e.g. {df[c][pd.to_numeric(df[c], errors='coerce').isna() & df[c].notna()].iloc[0]!r})")
    if df["record_id"].duplicated().any():
        raise InputError(f"{path}: record_id {df['record_id'][df['record_id'].duplicated()].iloc[0]} appears twice")
    for c in labels:
        values = set(df[c].dropna().unique())
        if not values <= {0.0, 1.0}:
            raise InputError(f"{path}: {c} holds {sorted(values - {0.0, 1.0})[:3]}, expected 0 / 1")
    x = df[features].to_numpy(dtype=dtype)
    return df, [c[len("label_"):] for c in labels], features, x


def read_predictions(path):
    df = pd.read_csv(path)
    probs = [c[len("prob_"):] for c in df.columns if c.startswith("prob_")]
    labels = [c[len("label_"):] for c in df.columns if c.startswith("label_")]
    if "record_id" not in df.columns or not probs or probs != labels:
        raise InputError(f"{path}: header {list(df.columns)} is not record_id,fold[,seed],label_<task>...,prob_<task>...")
    if df["record_id"].duplicated().any():
        raise InputError(f"{path}: a record_id appears twice")
    return df.set_index("record_id"), probs


def odegrud_best_iteration(summary, task, tasks):
    """The trees odegrud kept for a task (its best iteration, 1-based as LightGBM's), or None.

    Read from summary.json's `boosting_rounds`: a list, trees kept per task in task order.
    """
    v = summary.get("boosting_rounds")
    if isinstance(v, list) and len(v) == len(tasks) and isinstance(v[tasks.index(task)], int):
        return v[tasks.index(task)]
    return None


# ---- one fold ---------------------------------------------------------------------------------

def check_case(fold, run_dir, features_csv, args):
    where = os.path.join(run_dir, "config.yaml")
    with open(where) as f:
        config = yaml.safe_load(f)
    with open(os.path.join(run_dir, "summary.json")) as f:
        summary = json.load(f)
    training = config.get("training") or {}
    notes = []
    if training.get("fold") is not None and training.get("fold") != fold:
        raise InputError(f"{where}: training.fold = {training.get('fold')}, but this is fold {fold}")
    if training.get("seed") != args.seed:
        notes.append(f"fold {fold}: training.seed = {training.get('seed')} in {where}, the script was given seed {args.seed}; LightGBM uses the config's")
    params, left_out = lightgbm_params(config, where)
    if left_out:
        notes.append(f"fold {fold}: null model keys left out: {', '.join(left_out)}")
    py_params, n_iter, stop = split_rounds(params)

    df, tasks, features, x = read_features(features_csv, np.dtype(args.dtype))
    preds, pred_tasks = read_predictions(os.path.join(run_dir, "predictions.csv"))
    if tasks != pred_tasks:
        raise InputError(f"tasks differ: {features_csv} has {tasks}, {run_dir}/predictions.csv has {pred_tasks}")
    split = df["split"].to_numpy()
    ids = df["record_id"].to_numpy()
    test_ids = set(ids[split == "test"].tolist())
    if set(preds.index.tolist()) != test_ids:
        only_p, only_f = set(preds.index) - test_ids, test_ids - set(preds.index)
        raise InputError(f"fold {fold}: predictions.csv has {len(preds)} records, the features' test split {len(test_ids)}; "
                         f"{len(only_p)} only in predictions (e.g. {sorted(only_p)[:3]}), {len(only_f)} only in the test split (e.g. {sorted(only_f)[:3]})")
    if "fold" in preds.columns and preds["fold"].notna().any() and (preds["fold"].dropna() != fold).any():
        notes.append(f"fold {fold}: predictions.csv's fold column holds {sorted(preds['fold'].dropna().unique().tolist())}")

    rows = []
    threads = training["threads"]
    for task in tasks:
        y = df[f"label_{task}"].to_numpy(dtype=np.float64)
        has = ~np.isnan(y)
        if (~has).any():
            notes.append(f"fold {fold}, {task}: {int((~has).sum())} record(s) without a label left out")
        tr, va, te = (has & (split == "train")), (has & (split == "val")), (has & (split == "test"))
        # Python LightGBM, as odegrud is meant to run it.
        dtr = lgb.Dataset(x[tr], label=y[tr], free_raw_data=False)
        dva = lgb.Dataset(x[va], label=y[va], reference=dtr, free_raw_data=False)
        callbacks = [lgb.early_stopping(stop, first_metric_only=True, verbose=False)] if stop else []
        booster = lgb.train(py_params, dtr, num_boost_round=n_iter, valid_sets=[dva], valid_names=["val"], callbacks=callbacks)
        best = booster.best_iteration if stop and booster.best_iteration > 0 else booster.current_iteration()
        p_py = booster.predict(x[te], num_iteration=best)
        y_te = y[te]
        auc_py = roc_auc_score(y_te, p_py)
        # odegrud's predictions, record by record.
        te_ids = ids[te]
        p_od = preds.loc[te_ids, f"prob_{task}"].to_numpy(dtype=np.float64)
        l_od = preds.loc[te_ids, f"label_{task}"].to_numpy(dtype=np.float64)
        if (l_od != y_te).any():
            raise InputError(f"fold {fold}, {task}: {int((l_od != y_te).sum())} test label(s) differ between predictions.csv and the features")
        dp = np.abs(p_py - p_od)
        worst = int(np.argmax(dp))
        try:
            auc_od = float(summary["test"]["tasks"][task]["auroc"])
        except (KeyError, TypeError):
            raise InputError(f"{run_dir}/summary.json: no test.tasks.{task}.auroc")
        auc_od_csv = roc_auc_score(y_te, p_od)
        if abs(auc_od_csv - auc_od) > 1e-6:
            notes.append(f"fold {fold}, {task}: summary.json's AUROC {auc_od:.6f}, predictions.csv's {auc_od_csv:.6f}")
        best_od = odegrud_best_iteration(summary, task, tasks)
        # XGBoost on every non-test record.
        fit = has & (split != "test")
        clf = xgb.XGBClassifier(**XGB_SETTINGS, missing=np.nan, random_state=args.seed, n_jobs=threads)
        clf.fit(x[fit], y[fit])
        auc_xgb = roc_auc_score(y_te, clf.predict_proba(x[te])[:, 1])
        row = dict(fold=fold, task=task, auc_od=auc_od, auc_py=auc_py, dp=float(dp[worst]), dp_record=int(te_ids[worst]),
                   best_od=best_od, best_py=best, auc_xgb=auc_xgb,
                   n=(int(tr.sum()), int(va.sum()), int(te.sum())), n_features=len(features))
        rows.append(row)
        print(f"fold {fold} {task}: odegrud {auc_od:.4f}, Python LightGBM {auc_py:.4f} (best iteration {best_od} / {best}), "
              f"max |dp| {dp[worst]:.3g} (record {te_ids[worst]}), XGBoost {auc_xgb:.4f}", file=sys.stderr)
    return rows, params, notes


# ---- the report -------------------------------------------------------------------------------

def fmt_iter(v):
    return "—" if v is None else (f"{v:.1f}" if isinstance(v, float) and not float(v).is_integer() else f"{int(v)}")


def table(rows):
    head = ["fold", "task", "odegrud LightGBM AUROC", "Python LightGBM AUROC", "Δ AUROC", "max \\|Δp\\|",
            "best iteration odegrud / Python", "XGBoost AUROC"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def line(r, fold, task):
        cells = [fold, task, f"{r['auc_od']:.4f}", f"{r['auc_py']:.4f}", f"{r['auc_od'] - r['auc_py']:+.4f}",
                 f"{r['dp']:.2g}", f"{fmt_iter(r['best_od'])} / {fmt_iter(r['best_py'])}", f"{r['auc_xgb']:.4f}"]
        out.append("| " + " | ".join(cells) + " |")

    for r in rows:
        line(r, str(r["fold"]), r["task"])
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    groups = [(t, [r for r in rows if r["task"] == t]) for t in tasks]
    if len(tasks) > 1:
        groups.append(("all tasks", rows))
    for name, rs in groups:
        def mean(key):
            vs = [r[key] for r in rs]
            return None if any(v is None for v in vs) else float(np.mean(vs))
        m = dict(auc_od=mean("auc_od"), auc_py=mean("auc_py"), dp=max(r["dp"] for r in rs), best_od=mean("best_od"),
                 best_py=mean("best_py"), auc_xgb=mean("auc_xgb"))
        folds = len({r["fold"] for r in rs})
        line(m, f"**mean of {folds}**", f"**{name}**")
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problem", required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--case", nargs=3, action="append", metavar=("FOLD", "RUN_DIR", "FEATURES_CSV"), required=True)
    ap.add_argument("--md", required=True, help="markdown file to write")
    ap.add_argument("--tol", type=float, default=0.005, help="largest |AUROC odegrud - AUROC Python| that passes")
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float32",
                    help="dtype of the feature matrix handed to LightGBM (odegrud's f32, to match it bit for bit)")
    ap.add_argument("--commit", default=None, help="odegrud's commit (default: git rev-parse --short HEAD)")
    ap.add_argument("--odegrud-version", default="unknown")
    ap.add_argument("--command", default=None)
    args = ap.parse_args()
    if args.commit is None:
        args.commit = os.popen("git rev-parse --short HEAD 2>/dev/null").read().strip() or "unknown"

    rows, notes, param_sets = [], [], []
    try:
        for fold, run_dir, features_csv in args.case:
            r, params, n = check_case(int(fold), run_dir, features_csv, args)
            rows += r
            notes += n
            param_sets.append((int(fold), params))
    except (InputError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    bad = [r for r in rows if not abs(r["auc_od"] - r["auc_py"]) <= args.tol]
    worst = max(rows, key=lambda r: abs(r["auc_od"] - r["auc_py"]))
    dp = max(r["dp"] for r in rows)
    if bad:
        which = ", ".join(f"fold {r['fold']} {r['task']}: {r['auc_od'] - r['auc_py']:+.4f}" for r in bad)
        verdict = (f"**FAIL**: {len(bad)} of {len(rows)} fold/task AUROCs differ by more than {args.tol} between odegrud and Python "
                   f"LightGBM ({which}).")
    else:
        verdict = (f"**PASS**: every fold's odegrud and Python LightGBM test AUROC agree within {args.tol} "
                   f"(largest difference {abs(worst['auc_od'] - worst['auc_py']):.2g}, fold {worst['fold']} {worst['task']}).")
    if dp <= 1e-9:
        verdict += " The predictions agree record for record to the 9 decimals of predictions.csv."
    else:
        verdict += f" The predictions are not identical: max |Δp| {dp:.2g}."

    first = param_sets[0][1]
    differing = [f for f, p in param_sets if p != first]
    params_text = ", ".join(f"{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in first.items())
    if differing:
        params_text += f" (folds {differing} differ: see their config.yaml)"
    n = rows[0]["n"]
    when = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    versions = (f"LightGBM {lgb.__version__}, XGBoost {xgb.__version__}, numpy {np.__version__}, pandas {pd.__version__}, "
                f"scikit-learn {sklearn.__version__}, Python {platform.python_version()}")
    md = "\n".join([
        f"# {args.problem}: odegrud's GBDT against Python LightGBM and XGBoost",
        "",
        f"Made by `{args.command or ' '.join(sys.argv)}` on {when}, odegrud {args.commit} ({args.odegrud_version}); "
        f"{versions}. Seed {args.seed}; features from `odegrud features` ({rows[0]['n_features']} columns; "
        f"fold {rows[0]['fold']}: {n[0]} train, {n[1]} val, {n[2]} test records), dtype {args.dtype}.",
        "",
        f"LightGBM, both sides: {params_text}; trained on the train split, early stopping on the val split "
        "(first metric, AUC), the test split predicted with the best iteration. odegrud's AUROC and best iteration are "
        "summary.json's (`test.tasks.<task>.auroc`, `boosting_rounds`), Python's AUROC scikit-learn's `roc_auc_score`; max |Δp| is over the test records (predictions.csv holds 9 decimals). "
        f"XGBoost: {', '.join(f'{k}={v}' for k, v in XGB_SETTINGS.items())}, missing NaN, seed {args.seed}, "
        "trained on train + val, untuned.",
        "",
        table(rows),
        "",
        verdict,
        *(["", "Notes: " + "; ".join(notes) + "."] if notes else []),
        "",
    ])
    os.makedirs(os.path.dirname(os.path.abspath(args.md)), exist_ok=True)
    with open(args.md, "w") as f:
        f.write(md)
    print(md)
    print(f"wrote {args.md}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
